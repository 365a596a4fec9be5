"""Warm points and leak points of the reference engine: the operating-point service's speed.

Run: ``python benchmarks/bench_operating_points.py``. Prints, after a cold 75 % point:

- a warm point: six ambient temperatures 1-3.5 K from the 75 % point (after one untimed), as
  in ``bench_engine.py``;
- a leak point: an exhaust-valve leak of 0.2 mm on cylinder 1 (the first point of another
  symmetry pattern, from the 75 % point), then six ambient temperatures from it;
- an exhaust leak on each cylinder in turn (rotated from cylinder 1's point).

Only the public ``Engine`` API is used, so the same script times an older tree (put its package
first on ``PYTHONPATH``) back to back with this one.
"""

from __future__ import annotations

import time

import numpy as np
from seatwin.models.engine_model import Engine


def timed(f, *a, **k):
    t0 = time.perf_counter()
    out = f(*a, **k)
    return out, time.perf_counter() - t0


def main():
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
