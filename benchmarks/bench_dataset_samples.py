"""Per-sample cost of a dataset design slice, in this process: how often a sample factorises.

    python benchmarks/bench_dataset_samples.py [--case DG3] [--loads 75 25] [--samples 200]
                                               [--csv FILE]

Builds the scenario design (``seatwin.scenarios.build_design``) of one case scaled to
``--samples`` at ``--loads``, solves each row's anchor first (timed apart) and then the sample
itself (:meth:`seatwin.scenarios.evaluate.DatasetEvaluator.solve`), counting the sparse LU
factorisations (``seatwin.assembly.periodic.sparse_lu``) and chord iterations of the sample's
own solve. Prints per load and leak setting the mean cost, the share of samples that factorise
and the mean chord iterations, and overall mean / median cost and factorising share. A sample
that chord steps from its anchor's factorisation cannot converge fast enough factorises again
(0.5-1 s): that share drives the mean.
"""

from __future__ import annotations

import argparse
import collections
import os
import time

os.environ.setdefault("SEATWIN_COMPILE_MAX_OPS", "100000")


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", default="DG3")
    ap.add_argument("--loads", type=float, nargs="+", default=[75.0, 25.0])
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--csv", help="write the per-sample table here")
    args = ap.parse_args()

    import pandas as pd
    from seatwin.assembly import periodic
    from seatwin.models.engine_model import W8L50DF
    from seatwin.scenarios.design import build_design
    from seatwin.scenarios.evaluate import DatasetEvaluator
    from seatwin.scenarios.fmeca import load_fmeca

    design = build_design(
        load_fmeca(W8L50DF / "fmeca.csv"), cases=(args.case,), samples=args.samples,
        loads=args.loads,
    )[args.case]  # fmt: skip
    ev = DatasetEvaluator(str(W8L50DF), str(W8L50DF / "parameters_calibrated.csv"))
    calls = collections.Counter()
    sparse_lu, chord = periodic.sparse_lu, periodic.PeriodicSolver.chord

    def counted_lu(*a, **k):
        calls["lu"] += 1
        return sparse_lu(*a, **k)

    def counted_chord(self, *a, **k):
        out = chord(self, *a, **k)
        if out is not None:
            calls["iterations"] += out[2]
        return out

    periodic.sparse_lu = counted_lu
    periodic.PeriodicSolver.chord = counted_chord
    rows = []
    t_anchors = time.perf_counter()
    anchor_s = 0.0
    for _, row in design.iterrows():
        t0 = time.perf_counter()
        ev.anchors.get(ev.anchors.key(row.load_pct, row.ev_leak_mm, row.iv_leak_mm, row.ambient_T))
        anchor_s += time.perf_counter() - t0
        before = dict(calls)
        t0 = time.perf_counter()
        ev.solve(row)
        rows.append({
            "load_pct": row.load_pct, "ev_leak_mm": row.ev_leak_mm, "iv_leak_mm": row.iv_leak_mm,
            "ms": 1e3 * (time.perf_counter() - t0),
            "factorisations": calls["lu"] - before.get("lu", 0),
            "chord_iterations": calls["iterations"] - before.get("iterations", 0),
        })  # fmt: skip
    wall = time.perf_counter() - t_anchors
    df = pd.DataFrame(rows)
    if args.csv:
        df.to_csv(args.csv, index=False)
    by = df.groupby(["load_pct", "ev_leak_mm", "iv_leak_mm"]).agg(
        samples=("ms", "size"),
        mean_ms=("ms", "mean"),
        factorising=("factorisations", lambda s: float((s > 0).mean())),
        chord_iterations=("chord_iterations", "mean"),
    )
    print(by.round(2).to_string())
    print(
        f"{len(df)} samples of {args.case} at {args.loads} %: mean {df.ms.mean():.1f} ms, median "
        f"{df.ms.median():.1f} ms, {100 * (df.factorisations > 0).mean():.1f} % factorise; "
        f"anchors {ev.anchors.solved} in {anchor_s:.1f} s; wall {wall:.1f} s"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
