"""Reference engine outputs at 25/50/75/100 % load as JSON, and their comparison with a recording.

Each load is solved from a cold start by full Newton (``chord=False``) on a fresh engine, so the
figures do not depend on which points were solved before. A change that must keep the engine's
physics (a refactoring of its components) is checked by recording before and comparing after::

    python benchmarks/engine_outputs.py --out before.json            # on the old tree
    python benchmarks/engine_outputs.py --compare before.json        # on the new tree

``--compare`` prints the largest relative difference of every output and exits 1 when one
exceeds ``--rtol`` (default 1e-9).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

LOADS = (25.0, 50.0, 75.0, 100.0)


def solve(loads=LOADS) -> dict:
    from seatwin.models.engine_model import Engine

    out = {}
    for load in loads:
        t0 = time.perf_counter()
        engine = Engine()
        point = engine.steady(load, guess="transient", chord=False)
        out[f"{load:g}"] = point.outputs
        print(f"{load:g} %: {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return out


def _flat(d: dict, prefix=""):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _flat(v, f"{prefix}{k}.")
        elif isinstance(v, list):
            for i, x in enumerate(v):
                yield f"{prefix}{k}[{i}]", float(x)
        else:
            yield f"{prefix}{k}", float(v)


def compare(before: dict, after: dict) -> tuple[float, list[tuple[str, float, float, float]]]:
    a, b = dict(_flat(before)), dict(_flat(after))
    rows = []
    worst = 0.0
    for name in sorted(set(a) | set(b)):
        x, y = a.get(name, math.nan), b.get(name, math.nan)
        rel = (
            abs(y - x) / max(abs(x), 1e-300) if math.isfinite(x) and math.isfinite(y) else math.inf
        )
        rows.append((name, x, y, rel))
        worst = max(worst, rel)
    return worst, rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", help="write the outputs to this JSON file")
    ap.add_argument("--compare", help="compare with the outputs recorded in this JSON file")
    ap.add_argument("--rtol", type=float, default=1e-9)
    args = ap.parse_args(argv)
    outputs = solve()
    if args.out:
        with open(args.out, "w", encoding="utf-8") as fh:
            json.dump(outputs, fh, indent=1)
    if args.compare:
        with open(args.compare, encoding="utf-8") as fh:
            before = json.load(fh)
        worst, rows = compare(before, outputs)
        for name, x, y, rel in rows:
            print(f"{name:32s} {x:16.10g} {y:16.10g} rel {rel:.2e}")
        print(f"largest relative difference {worst:.3e} (tolerance {args.rtol:g})")
        return 0 if worst <= args.rtol else 1
    if not args.out:
        print(json.dumps(outputs, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
