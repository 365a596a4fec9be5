"""Solution verification of the engine's crank-angle resolution (issue 4: "results do not change by
more than 0.2 % when the crank-angle resolution is doubled"; issue 7: numerical verification).

Run: ``python benchmarks/bench_engine_resolution.py [--load 75]``. Solves the periodic steady
state with 120, 240 and 480 collocation intervals per cycle (6, 3 and 1.5 deg CA; Radau IIA,
2 stages, formal order 3), fully converged, prints every output per grid, the change from 240
to 480 intervals in percent, and the three-grid observed order, Richardson extrapolation and
GCI (Celik et al. 2008) from :func:`seatwin.trust.verification.grid_convergence`.
"""

from __future__ import annotations

import argparse
import time

from seatwin.models.engine_model import Engine
from seatwin.trust.solution_verification import grid_convergence

OUTS = ("TC_RPM", "Exh_T", "Exh_T_after_turbine", "Pmax", "CA_P", "CA_T", "FOC", "air_mass_flow")


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--load", type=float, default=75.0)
    args = ap.parse_args(argv)
    res = {}
    for n in (120, 240, 480):
        t0 = time.perf_counter()
        e = Engine(n_intervals=n)
        pt = e.steady(args.load, chord=False)
        res[n] = pt.outputs
        print(f"{n} intervals ({720 / n:g} deg CA): solved in {time.perf_counter() - t0:.0f} s")
    print(f"{'output':22s} {'120':>12s} {'240':>12s} {'480':>12s} {'240->480 %':>11s}")
    for k in OUTS:
        a, b, c = (res[n][k] for n in (120, 240, 480))
        print(f"{k:22s} {a:12.6g} {b:12.6g} {c:12.6g} {100 * (c - b) / b:11.4f}")
    h = [720 / 480, 720 / 240, 720 / 120]
    gci = grid_convergence(h, [[res[n][k] for k in OUTS] for n in (480, 240, 120)], names=OUTS)
    print(gci.to_string())


if __name__ == "__main__":
    main()
