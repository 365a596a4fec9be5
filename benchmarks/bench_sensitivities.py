"""Sensitivities of all outputs to all calibration parameters at one operating point.

Run: ``python benchmarks/bench_sensitivities.py [--load 75] [--case wide] [--step 1e-4]``.

The parameters are those of a calibration case of the reference engine
(``models/w8l50df/calibration.toml``; ``wide`` has eleven, four of them patterns over every
cylinder). Prints, at the solved point:

- the exact sensitivities (implicit function theorem: one factorisation of the cycle
  Jacobian, one forward-mode parameter Jacobian with a column per parameter, one multi-column
  solve; ``Engine.sensitivity``) and their wall time, a call at a point (the factorisation
  included) and the first call for the parameter set, which also builds its derivative
  functions;
- central differences on the same set: two fully converged solves per parameter (relative
  step ``--step``, warm-started from the point, ``crank.p_max`` held at its solved value as the
  exact sensitivity holds it), and their wall time;
- the cost ratio, and per parameter the largest relative difference between the two over the
  outputs that the parameter moves (outputs whose central difference is below 1e-6 of the
  output per unit relative step are reported as "flat").

Forward mode is the cheaper shape here: a handful of parameters against dozens of outputs
whose derivatives need the solved unknowns (cycle means and peaks at the stage points), so one
multi-right-hand-side solve with the factorisation that Newton already made.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from seatwin.calibration.cases import read_calibration_cases
from seatwin.models.engine_model import W8L50DF, Engine

OUTPUTS = ("TC_RPM", "Exh_T", "Pmax", "CA_P", "CA_T", "FOC", "air_mass_flow", "Exh_T_after_turbine")


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--load", type=float, default=75.0, help="load [%%] of the point")
    ap.add_argument("--case", default="wide", help="calibration case whose parameters are used")
    ap.add_argument("--step", type=float, default=1e-4, help="relative central-difference step")
    args = ap.parse_args(argv)

    e = Engine()
    cases = read_calibration_cases(Path(W8L50DF) / "calibration.toml")
    names = [p[0] for p in cases[args.case].parameters]
    pt = e.steady(args.load, chord=False)
    sol = pt.solution
    index = e.model.parameter_index
    outputs = [o for o in OUTPUTS if o in pt.outputs]
    print(
        f"{len(names)} parameters of case {args.case!r} at {args.load:g} %, "
        f"{len(outputs)} outputs: {', '.join(names)}"
    )
    # the first call for a parameter set builds its derivative functions (forward mode in
    # those parameters, mapped over the intervals; kept for the engine's life): timed apart
    sol._lu = None
    t0 = time.perf_counter()
    exact = e.sensitivity(pt, names)
    t_first = time.perf_counter() - t0
    repeats = 5
    t0 = time.perf_counter()
    for _ in range(repeats):
        sol._lu = None  # each call factorises the cycle Jacobian itself, as at a new point
        exact = e.sensitivity(pt, names)
    t_exact = (time.perf_counter() - t0) / repeats
    print(
        f"exact (one factorisation, one multi-column solve): {t_exact:.2f} s a call "
        f"(mean of {repeats}); the first call, building the derivative functions: {t_first:.2f} s"
    )

    hold = {"crank.p_max": float(sol.p[index["crank.p_max"]])}
    t0 = time.perf_counter()
    worst = {}
    for name in names:
        first = e.expand(name)[0]
        p0 = float(sol.p[index[first]])
        h = args.step * (abs(p0) if p0 != 0.0 else 1.0)
        up = e.steady(args.load, overrides={**hold, name: p0 + h}, guess=pt, chord=False)
        dn = e.steady(args.load, overrides={**hold, name: p0 - h}, guess=pt, chord=False)
        rel = []
        for out in outputs:
            fd = (up.outputs[out] - dn.outputs[out]) / (2 * h)
            scale = abs(pt.outputs[out]) / (abs(p0) if p0 != 0.0 else 1.0)
            if abs(fd) < 1e-6 * scale:
                continue
            rel.append((abs(exact[out][name] - fd) / abs(fd), out, exact[out][name], fd))
        worst[name] = max(rel) if rel else None
    t_fd = time.perf_counter() - t0
    print(f"central differences ({2 * len(names)} converged solves): {t_fd:.1f} s")
    print(
        f"cost ratio central differences / exact: {t_fd / t_exact:.1f} "
        f"(with the first call's function building: {t_fd / t_first:.1f})"
    )
    for name, w in worst.items():
        if w is None:
            print(f"  {name}: flat (no output moves)")
        else:
            r, out, ex, fd = w
            print(
                f"  {name}: largest relative difference {r:.2e} "
                f"({out}: exact {ex:.6g}, FD {fd:.6g})"
            )
    rels = [w[0] for w in worst.values() if w is not None]
    print(f"largest relative difference over all parameters: {max(rels):.2e}")
    return np.array(rels)


if __name__ == "__main__":
    main()
