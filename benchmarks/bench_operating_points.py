"""Warm points and leak points of the reference engine: the operating-point service's speed.

Run: ``python benchmarks/bench_operating_points.py``. Prints, after a cold 75 % point:

- a warm point: six ambient temperatures 1-3.5 K from the 75 % point (after one untimed), as
  in ``bench_engine.py``;
- a leak point: an exhaust-valve leak of 0.2 mm on cylinder 1 (the first point of another
  symmetry pattern, from the 75 % point), then six ambient temperatures from it;
- an exhaust leak on each cylinder in turn (rotated from cylinder 1's point).

Only the public ``Engine`` API is used, so the same script times an older tree (put its package
first on ``PYTHONPATH``) back to back with this one.

``--first LOAD --start shipped|cold``: the first point of a new engine at LOAD % from the shipped
reference points or from a cold start (run each in its own process, so that neither inherits
the other's solved points or functions). ``--edited``: an engine edited by graph editing (a
lagged speed sensor added on the crankshaft speed) at 75 %, warm-started from the plain engine's
point and cold.
"""

from __future__ import annotations

import time

import numpy as np
from seatwin.models.engine_model import Engine


def timed(f, *a, **k):
    t0 = time.perf_counter()
    out = f(*a, **k)
    return out, time.perf_counter() - t0


def first(load: float, start: str) -> None:
    t0 = time.perf_counter()
    e = Engine(reference_points=start == "shipped")
    t1 = time.perf_counter()
    pt = e.steady(load)
    print(f"{start}: build {t1 - t0:.1f} s, first point at {load:g} %: "
          f"{time.perf_counter() - t1:.2f} s ({pt.iterations} iterations), "
          f"TC_RPM {pt.outputs['TC_RPM']:.3f}")  # fmt: skip


def edited() -> None:
    from seatwin.components.sensors import Sensor
    from seatwin.models.engine_model import W8L50DF
    from seatwin.models.inline_engine import build_engine, read_engine_spec

    plain = Engine()
    base = plain.steady(75.0)
    system = build_engine(read_engine_spec(W8L50DF))
    speed = system.add(Sensor("speed_sensor", tau=0.5, unit="rad/s"))
    system.connect(system["crank"].speed, speed.u)
    for parent in (plain, None):
        e = Engine(system=system, parent=parent)
        pt, t = timed(e.steady, 75.0)
        print(f"edited engine at 75 %, {'from the plain engine' if parent else 'cold'}: {t:.1f} s"
              f" ({pt.iterations} iterations), TC_RPM {pt.outputs['TC_RPM']:.4f} (plain "
              f"{base.outputs['TC_RPM']:.4f})")  # fmt: skip


def main(argv=None):
    import argparse

    ap = argparse.ArgumentParser()
    ap.add_argument("--first", type=float, metavar="LOAD")
    ap.add_argument("--start", choices=("shipped", "cold"), default="cold")
    ap.add_argument("--edited", action="store_true")
    args = ap.parse_args(argv)
    if args.first is not None:
        return first(args.first, args.start)
    if args.edited:
        return edited()
    e = Engine()
    pt, t = timed(e.steady, 75.0)
    print(f"cold point 75 %: {t:.1f} s")
    e.steady(75.0, 298.5, guess=pt)  # untimed: creates the mapped output functions
    warm = [timed(e.steady, 75.0, 298.0 + dT, guess=pt)[1] for dT in (1.0, 2.0, 3.0, 1.5, 2.5, 3.5)]
    print(f"warm point: {np.mean(warm) * 1e3:.0f} ms mean, {min(warm) * 1e3:.0f}-"
          f"{max(warm) * 1e3:.0f} ms (6 points)")  # fmt: skip
    leak = {"unit1.ev.leak_lift": 2e-4}
    lp, t = timed(e.steady, 75.0, None, leak)
    print(f"leak point (first, from the 75 % point): {t:.2f} s")
    times = [timed(e.steady, 75.0, 298.0 + dT, leak, guess=lp)[1] for dT in (1.0, 2.0, 3.0, 1.5)]
    print(f"warm leak point: {np.mean(times) * 1e3:.0f} ms mean, {min(times) * 1e3:.0f}-"
          f"{max(times) * 1e3:.0f} ms (4 points)")  # fmt: skip
    t0 = time.perf_counter()
    for k in range(1, e.spec.cylinders + 1):
        e.steady(75.0, None, {f"unit{k}.ev.leak_lift": 1.5e-4})
    print(f"exhaust leak on each cylinder in turn: {time.perf_counter() - t0:.2f} s")


if __name__ == "__main__":
    main()
