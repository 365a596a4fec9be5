"""Reference-engine speed: what issue 4 asks to be measured.

Run: ``python benchmarks/bench_engine.py [--quick]``. Prints

- build time; one operating point cold (transient guess + Newton) and warm-started (chord
  steps with the nearby factorisation); the cost of one residual, one residual + Jacobian and
  one sparse LU;
- the four-load sweep (100, 75, 50, 25 %) warm-started down the loads;
- a 100-point sweep over load x ambient x exhaust-valve leakage (4 x 5 x 5; ``--quick``: 2 x 2 x
  2), ordered for continuation, with the number of points solved by chord steps;
- an exhaust-valve leak on each cylinder in turn, rotated from the first cylinder's against
  solved one by one;
- the transient's speed against real time (a 50 -> 65 % load step; Radau marching and IDAS);
- exact (AD + implicit function theorem) against central finite-difference sensitivities, and
  their cost ratio.

Target of the issue: a warm point in 50 ms or less; the transient faster than real time. The
figures go into the issue notes.
"""

from __future__ import annotations

import argparse
import itertools
import time

import numpy as np
from seatwin.assembly.periodic import sparse_lu
from seatwin.models.engine_model import Engine


def timed(f, *a, **k):
    t0 = time.perf_counter()
    out = f(*a, **k)
    return out, time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="small sweep (8 points)")
    args = ap.parse_args(argv)
    e, t = timed(Engine)
    print(f"build (assemble + compile): {t:.2f} s")
    pt, t = timed(e.steady, 75.0, guess="transient", chord=False)
    print(
        f"cold point 75 %: {t:.1f} s ({pt.iterations} Newton iterations, "
        f"{pt.pmax_iterations} friction passes)"
    )
    sol = pt.solution
    solver = sol._solver
    solver.factorise(sol)
    n = 5
    _, t_r = timed(lambda: [solver.R(sol.W, sol.p, sol.u) for _ in range(n)])
    (_, J), t_rj = timed(solver.RJ, sol.W, sol.p, sol.u)
    lu, t_lu = timed(sparse_lu, J.tocsc())
    print(
        f"residual {t_r / n * 1e3:.0f} ms; residual+Jacobian {t_rj * 1e3:.0f} ms; sparse LU "
        f"{t_lu * 1e3:.0f} ms ({J.shape[0]} unknowns, {J.nnz} nonzeros, fill "
        f"{lu.L.nnz + lu.U.nnz})"
    )
    # one untimed warm point first: it creates the mapped output functions (once per engine)
    e.steady(75.0, 298.5, guess=pt)
    warm = []
    for dT in (1.0, 2.0, 3.0, 1.5, 2.5, 3.5):
        p, t = timed(e.steady, 75.0, 298.0 + dT, guess=pt)
        warm.append(t)
    print(
        f"warm point (ambient +1..3.5 K from the 75 % point, 6 points): {np.mean(warm) * 1e3:.0f} "
        f"ms per point, {min(warm) * 1e3:.0f}-{max(warm) * 1e3:.0f} ms (target 50 ms)"
    )

    t0 = time.perf_counter()
    sweep = e.sweep([100.0, 75.0, 50.0, 25.0])
    print(
        f"four-load sweep: {time.perf_counter() - t0:.1f} s "
        f"({', '.join(f'{p.load_pct:g} %: {p.seconds:.1f} s' for p in sweep)})"
    )

    loads = (100.0, 50.0) if args.quick else (100.0, 75.0, 50.0, 25.0)
    temps = (293.0, 313.0) if args.quick else (288.15, 295.65, 303.15, 310.65, 318.15)
    leaks = (0.0, 0.3e-3) if args.quick else (0.0, 0.1e-3, 0.2e-3, 0.3e-3, 0.5e-3)
    grid = list(itertools.product(leaks, loads, temps))  # leak outermost: one symmetry switch
    t0 = time.perf_counter()
    chord = failed = 0
    for leak, load, temp in grid:
        try:
            p = e.steady(load, temp, {"unit1.ev.leak_lift": leak} if leak else None)
            chord += not p.solution.lu_exact
        except Exception:  # noqa: BLE001 - counted and reported
            failed += 1
    wall = time.perf_counter() - t0
    print(
        f"{len(grid)}-point sweep load x ambient x EV leak: {wall:.1f} s, "
        f"{wall / len(grid):.2f} s per point ({chord} by chord steps, {failed} failed)"
    )

    # one exhaust-valve leak on each cylinder in turn (a dataset's anomaly axis): the leak on
    # cylinder k is the rotated leak on the first cylinder (OperatingPointService.rotated), against
    # solving each from the nearest point
    e.steady(75.0)
    lift = 0.15e-3 if not args.quick else 0.25e-3
    times = {}
    solved = list(e.service.points)
    for rotate in (True, False):
        e.service.points[:] = solved  # both runs start from the same solved points
        e.rotate_anomalies = rotate
        t0 = time.perf_counter()
        for k in range(1, e.spec.cylinders + 1):
            e.steady(75.0, None, {f"unit{k}.ev.leak_lift": lift})
        times[rotate] = time.perf_counter() - t0
    e.rotate_anomalies = True
    print(
        f"exhaust leak on each of the {e.spec.cylinders} cylinders in turn at 75 %: "
        f"{times[True]:.1f} s rotated from cylinder 1, {times[False]:.1f} s solved one by one "
        f"(ratio {times[False] / times[True]:.1f})"
    )

    e.steady(50.0)  # the start point, so the timing below is the transient alone
    duration = 4.0 if args.quick else 20.0
    for method, dur in (("radau", duration), ("idas", 0.6)):
        try:
            df, wall = timed(e.transient, [(0.2, 65.0)], dur, start_load=50.0, method=method)
            sim = float(df["time"].iloc[-1])
            print(
                f"transient ({method}) 50 -> 65 % at 0.2 s, {sim:g} s simulated: {wall:.1f} s "
                f"wall, {sim / wall:.2f} x real time"
            )
        except Exception as err:  # noqa: BLE001 - reported
            print(f"transient ({method}) 50 -> 65 %: failed: {str(err)[:160]}")

    name = "turb.flow_scale"
    d, t_ad = timed(e.sensitivity, pt, [name])
    p0 = float(pt.solution.p[e.model.parameter_index[name]])
    h = 1e-4 * p0
    over = {"crank.p_max": float(pt.solution.p[e.model.parameter_index["crank.p_max"]])}
    t0 = time.perf_counter()
    up = e.steady(75.0, overrides={**over, name: p0 + h}, guess=pt, chord=False)
    dn = e.steady(75.0, overrides={**over, name: p0 - h}, guess=pt, chord=False)
    t_fd = time.perf_counter() - t0
    for out in ("TC_RPM", "CA_P", "Exh_T", "FOC"):
        fd = (up.outputs[out] - dn.outputs[out]) / (2 * h)
        print(f"  d{out}/d{name}: AD {d[out][name]:.6g}, central FD {fd:.6g}")
    print(f"sensitivity cost: AD {t_ad:.2f} s, FD (2 converged solves) {t_fd:.2f} s")


if __name__ == "__main__":
    main()
