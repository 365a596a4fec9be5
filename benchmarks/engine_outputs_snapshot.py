"""The reference engine's outputs at the four shop-trial loads and one leak point, written to or
compared against a JSON snapshot (a refactoring of the solve path must leave them unchanged).

Run: ``python benchmarks/engine_outputs_snapshot.py --write FILE`` on one tree, then
``python benchmarks/engine_outputs_snapshot.py --compare FILE`` on the other. Two kinds of
points: ``cold`` (a new :class:`Engine` per point: a cold start converged by Newton to the
solver tolerance) and ``warm`` (one engine solving 100, 75, 50, 25 % and the leak in turn: warm
starts with chord steps, converged to the chord tolerance). Prints the largest relative
difference of every output per point, and the seconds each point took.
"""

from __future__ import annotations

import argparse
import json
import math
import time

from seatwin.models.engine_model import Engine

LOADS = (25.0, 50.0, 75.0, 100.0)
LEAK = {"unit3.ev.leak_lift": 2e-4}  # [m] exhaust-valve leak lift on cylinder 3


def _flat(outputs: dict) -> dict[str, float]:
    out = {}
    for k, v in outputs.items():
        if isinstance(v, list):
            out.update({f"{k}[{i}]": float(x) for i, x in enumerate(v)})
        else:
            out[k] = float(v)
    return out


def snapshot() -> dict:
    points = {}
    keep = []  # engines alive as in the original sequence
    for load in LOADS:
        t0 = time.perf_counter()
        e = Engine()
        keep.append(e)
        points[f"cold {load:g}"] = (
            _flat(e.outputs(e.steady(load).solution)),
            time.perf_counter() - t0,
        )
    e = Engine()
    keep.append(e)
    t0 = time.perf_counter()
    points["cold 75 leak"] = (
        _flat(e.steady(75.0, overrides=LEAK).outputs),
        time.perf_counter() - t0,
    )
    e = Engine()
    keep.append(e)
    for load in sorted(LOADS, reverse=True):
        t0 = time.perf_counter()
        points[f"warm {load:g}"] = (_flat(e.steady(load).outputs), time.perf_counter() - t0)
    t0 = time.perf_counter()
    points["warm 75 leak"] = (
        _flat(e.steady(75.0, overrides=LEAK).outputs),
        time.perf_counter() - t0,
    )
    return points


def main(argv=None):
    ap = argparse.ArgumentParser()
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--write", metavar="FILE")
    g.add_argument("--compare", metavar="FILE")
    args = ap.parse_args(argv)
    points = snapshot()
    if args.write:
        with open(args.write, "w") as fh:
            json.dump(
                {k: {"outputs": v, "seconds": s} for k, (v, s) in points.items()}, fh, indent=1
            )
        for k, (_, s) in points.items():
            print(f"{k}: {s:.2f} s")
        return
    with open(args.compare) as fh:
        ref = json.load(fh)
    for k, (v, s) in points.items():
        r = ref[k]["outputs"]
        worst, name = 0.0, ""
        for n, x in v.items():
            y = r[n]
            d = 0.0 if x == y else abs(x - y) / max(abs(y), 1e-300)
            if math.isnan(x) != math.isnan(y):
                d = math.inf
            if d > worst:
                worst, name = d, n
        print(
            f"{k}: largest relative difference {worst:.3g} ({name or '-'}); "
            f"{s:.2f} s now, {ref[k]['seconds']:.2f} s before"
        )


if __name__ == "__main__":
    main()
