"""The seed paper's Table 4 calibration by NSGA-III and by least squares: optimum, model
evaluations, wall time and their ratio (issue 6).

Run: ``python benchmarks/bench_calibration_engine.py [--pop-size 12] [--generations 6]``.
Both methods run on the engine's ``table4`` case (``models/w8l50df/calibration.toml``: turbine
mass-flow and efficiency scale factors at 75 % load against the published TC speed and turbine
inlet and outlet temperatures). Prints each result's parameters with the least-squares standard
uncertainties, the distance between the two optima in those uncertainties, and the ratio of
model evaluations. Evaluations go to ``--out`` (resumable).
"""

from __future__ import annotations

import argparse

from seatwin.calibration import calibrate_least_squares, calibrate_nsga3
from seatwin.engine_commands import calibration_problem


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--pop-size", type=int, default=12)
    ap.add_argument("--generations", type=int, default=6)
    ap.add_argument("--out", default="out/bench_calibration_engine")
    args = ap.parse_args(argv)
    problem = calibration_problem("table4")
    lsq = calibrate_least_squares(problem, out=args.out, progress=False)
    ga = calibrate_nsga3(
        problem, pop_size=args.pop_size, n_gen=args.generations, out=args.out, progress=False
    )
    for r in (lsq, ga):
        print(r.summary())
    for name, v in lsq.parameters.items():
        u = lsq.uncertainties[name]
        d = (ga.parameters[name] - v) / u
        print(
            f"{name}: least squares {v:.5g} +- {u:.3g}, "
            f"NSGA-III {ga.parameters[name]:.5g} ({d:+.2f} u)"
        )
    print(
        f"model evaluations: NSGA-III {ga.n_evaluations} ({ga.seconds:.0f} s), least squares "
        f"{lsq.n_evaluations} ({lsq.seconds:.0f} s): "
        f"ratio {ga.n_evaluations / lsq.n_evaluations:.1f}"
    )


if __name__ == "__main__":
    main()
