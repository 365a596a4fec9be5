"""Dataset generation speed (seatwin.scenarios): per-sample cost, per case, parallel speed-up,
peak memory, and the extrapolated time of the full ~80,000-sample dataset.

    python benchmarks/bench_dataset.py [--samples 300] [--loads 75 25] [--workers 2]
                                       [--parallel-samples 96] [--out benchmarks/out/dataset]

1. **One-leak point from its ambient neighbour**: an exhaust-valve leak of 0.3 mm at 75 % load,
   started from its anchor (the same leak at the nearest ambient level, at most 1.25 K away),
   on cylinder 1 (solved) and on the other cylinders (solved on cylinder 1, relabelled): median
   and range of the wall time per sample (target: 50 ms or less).
2. **Reduced dataset, in this process**: ``--samples`` samples of all three cases at ``--loads``
   (the design scaled down, every group in proportion), through the batch runner with
   ``workers=0``: per-case median per-sample cost (the sample's own solve, its anchor ready) and
   the anchors' cost by kind (solved once per process), wall time.
3. **Parallel speed-up**: a DG1 design at 75 % (``--parallel-samples``) on a local Dask cluster
   of 1 and of ``--workers`` worker processes (each builds its engine and solves its anchors,
   as in a real run): wall times and their ratio.
4. Peak resident memory of this process and of the largest worker, and the full dataset's time
   extrapolated from the per-sample costs of 2 (per case, 79,980 samples) divided by the
   measured speed-up, plus the anchors of the busiest worker (each worker takes one contiguous
   segment of every case's design and solves the anchors of its segments).

The figures are of this machine at the time of the run (shared, 2 cores): the extrapolation is
an estimate, not a measured full run.

    python benchmarks/bench_dataset.py --full DIR [--workers 2]

generates the full dataset instead (``seatwin.scenarios.generate_dataset``, the calibrated
engine, seed 0; resumable: the same command again continues a killed run) and prints, from its
``metadata.json`` and the runner's files: wall time, samples and failures per case, the
per-sample cost of each case (the runner's model time per sample, summed over the workers),
the parallel speed-up (model time over wall time) and the peak resident memory of this process
and of the largest worker.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("SEATWIN_COMPILE_MAX_OPS", "100000")


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def one_leak(ev, n: int = 12) -> dict:
    """Part 1: one-leak samples from their ambient anchor."""
    import numpy as np
    import pandas as pd
    from seatwin.scenarios.evaluate import AMBIENT_MID

    rows = []
    rng = np.random.default_rng(0)
    for k in range(n):
        cyl = 1 if k < n // 2 else int(2 + k % 7)
        T = AMBIENT_MID + float(rng.uniform(-1.2, 1.2))
        rows.append({"load_pct": 75.0, "ambient_T": T, "ev_leak_mm": 0.3, "iv_leak_mm": 0.0,
                     "cylinder": cyl})  # fmt: skip
    # the anchor first (solved once per process, timed apart)
    t0 = time.perf_counter()
    ev.anchors.get(ev.anchors.key(75.0, 0.3, 0.0, AMBIENT_MID))
    anchor_s = time.perf_counter() - t0
    direct, rotated = [], []
    for row in rows:
        pt = ev.solve(pd.Series(row))
        dt = ev.sample_seconds[-1]  # the sample's own solve (a new ambient level's anchor apart)
        (rotated if pt.meta.get("relabelled_from") else direct).append(dt)
    return {
        "anchor_chain_s": round(anchor_s, 2),
        "cylinder1_median_ms": round(1e3 * statistics.median(direct), 1),
        "cylinder1_range_ms": [round(1e3 * min(direct), 1), round(1e3 * max(direct), 1)],
        "rotated_median_ms": round(1e3 * statistics.median(rotated), 1),
        "rotated_range_ms": [round(1e3 * min(rotated), 1), round(1e3 * max(rotated), 1)],
    }


def full_dataset(out: str, workers: int) -> int:
    """Part 5 (``--full``): the full dataset generated, its figures printed."""
    from seatwin.models.engine_model import W8L50DF
    from seatwin.scenarios import generate_dataset

    t0 = time.perf_counter()
    summary = generate_dataset(W8L50DF, out=out, workers=workers, seed=0, progress=True)
    wall = time.perf_counter() - t0
    report = {"out": out, "wall_s_this_session": round(wall, 1), "totals": summary["totals"]}
    cases = {}
    for case, run in summary["runs"].items():
        n = summary["counts"][case]["samples"]
        model_s = float(run.get("model_s") or 0.0)
        cases[case] = {
            "samples": n,
            "failed": summary["counts"][case]["failed"],
            "wall_s": run.get("elapsed_s"),
            "model_s_per_sample_ms": round(1e3 * model_s / max(n, 1), 1),
            "speedup": round(model_s / run["elapsed_s"], 2) if run.get("elapsed_s") else None,
        }
    report["cases"] = cases
    report["peak_rss_mb"] = {
        "this_process": round(_rss_mb(), 0),
        "largest_child": round(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0, 0),
    }
    print(json.dumps(report, indent=1))
    Path(out, "bench_report.json").write_text(json.dumps(report, indent=1))
    return 0


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=300)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="benchmarks/out/dataset")
    ap.add_argument("--skip-parallel", action="store_true")
    ap.add_argument("--parallel-samples", type=int, default=96)
    ap.add_argument(
        "--loads", type=float, nargs="+", default=[75.0, 25.0], help="loads of the reduced design"
    )
    ap.add_argument("--full", metavar="DIR", help="generate the full dataset into DIR")
    args = ap.parse_args()
    if args.full:
        return full_dataset(args.full, args.workers)

    from seatwin.models.engine_model import W8L50DF
    from seatwin.scenarios.design import CASES, build_design
    from seatwin.scenarios.evaluate import AMBIENT_MID, anchor_plan
    from seatwin.scenarios.fmeca import load_fmeca
    from seatwin.studies import ModelSpec, get_evaluator, run_study

    out = Path(args.out)
    shutil.rmtree(out, ignore_errors=True)
    params = str(W8L50DF / "parameters_calibrated.csv")
    spec = ModelSpec(
        "seatwin.scenarios.evaluate:dataset_evaluator",
        {"folder": str(W8L50DF.resolve()), "parameter_file": params},
    )
    t0 = time.perf_counter()
    ev = get_evaluator(spec)
    build_s = time.perf_counter() - t0
    print(f"engine built in {build_s:.1f} s", flush=True)

    report: dict = {"samples": args.samples, "build_s": round(build_s, 2)}
    report["one_leak_from_ambient_neighbour"] = one_leak(ev)
    print(json.dumps(report["one_leak_from_ambient_neighbour"]), flush=True)

    modes = load_fmeca(W8L50DF / "fmeca.csv")
    designs = build_design(modes, CASES, args.samples, seed=0, loads=args.loads)
    per_case = {}
    wall_serial = 0.0
    for case in CASES:
        ev.sample_seconds.clear()
        a0 = (ev.anchors.solved, ev.anchors.solve_seconds)
        t0 = time.perf_counter()
        res, meta = run_study(spec, designs[case], out=out / "serial" / f"{case}.parquet",
                              workers=0, order_for_continuation=False, progress=True)  # fmt: skip
        wall = time.perf_counter() - t0
        wall_serial += wall
        anchors_n = ev.anchors.solved - a0[0]
        anchors_s = ev.anchors.solve_seconds - a0[1]
        samples_s = sum(ev.sample_seconds)  # the samples' own solves, anchors ready
        n = len(designs[case])
        per = sorted(ev.sample_seconds)
        per_case[case] = {
            "samples": n,
            "failed": int((res["status"] != "converged").sum()),
            "wall_s": round(wall, 1),
            "anchors_solved": anchors_n,
            "anchors_s": round(anchors_s, 1),
            "per_sample_mean_ms": round(1e3 * samples_s / n, 1),
            "per_sample_median_ms": round(1e3 * per[len(per) // 2], 1),
        }
        print(case, json.dumps(per_case[case]), flush=True)
    report["per_case_in_process"] = per_case
    kinds = ev.anchors.by_kind
    mean_anchor = {k: v[1] / max(v[0], 1) for k, v in kinds.items()}
    report["anchors_in_process"] = {
        k: {"solved": v[0], "mean_s": round(mean_anchor[k], 2)} for k, v in kinds.items()
    }
    report["wall_in_process_s"] = round(wall_serial, 1)

    # parallel speed-up: the same DG1 design at 75 % on a local cluster of 1 and of N worker
    # processes (each builds its engine and solves its anchors, as in a real run)
    speedup = 1.0
    if not args.skip_parallel and args.workers > 1:
        par = build_design(modes, ["DG1"], args.parallel_samples, seed=1, loads=[75.0])["DG1"]
        walls = {}
        for w in (1, args.workers):
            t0 = time.perf_counter()
            run_study(spec, par, out=out / f"parallel-{w}" / "DG1.parquet", workers=w,
                      order_for_continuation=False, progress=True, chunk_size=8)  # fmt: skip
            walls[w] = time.perf_counter() - t0
            print(f"{w} worker(s): {walls[w]:.1f} s for {len(par)} samples", flush=True)
        speedup = walls[1] / walls[args.workers]
        report["parallel"] = {
            "samples": len(par),
            "wall_s": {str(k): round(v, 1) for k, v in walls.items()},
            "speedup": round(speedup, 2),
            "workers": args.workers,
        }

    # the full design: every case's samples at its mean cost, over the speed-up, plus the
    # anchors (anchor_plan) at the mean cost of their kind: each worker takes one contiguous
    # segment of every case's design (docs/studies.md, Where chunks run) and solves the anchors
    # of its segments; the busiest worker's anchors are counted
    full_designs = build_design(modes, CASES, None, seed=0)
    workers = args.workers if speedup > 1 else 1

    def anchor_cost(keys) -> tuple[int, int, float]:
        mid = sum(1 for k in keys if k[4] == AMBIENT_MID)
        return (
            mid,
            len(keys) - mid,
            mid * mean_anchor["middle"] + (len(keys) - mid) * mean_anchor["level"],
        )

    per_worker = []
    for w in range(workers):
        keys = set()
        for d in full_designs.values():
            n = len(d)
            keys |= anchor_plan(d.iloc[w * n // workers : (w + 1) * n // workers])
        per_worker.append(anchor_cost(keys))
    n_mid, n_level, anchors_s = max(per_worker, key=lambda c: c[2])
    full = {c: len(d) for c, d in full_designs.items()}
    # the mean, not the median: the samples that factorise again (0.5-1 s) are the tail
    samples_s = sum(full[c] * per_case[c]["per_sample_mean_ms"] / 1e3 for c in CASES)
    est = samples_s / speedup + anchors_s
    report["extrapolated_full_dataset"] = {
        "samples": sum(full.values()),
        "sample_cost_s": round(samples_s, 0),
        "anchors": {"middle": n_mid, "level": n_level, "cost_s_per_worker": round(anchors_s, 0)},
        "workers": workers,
        "estimated_wall_min": round(est / 60.0, 1),
        "note": "estimate from the reduced run (per-case mean sample cost at the measured "
        "loads, the busiest worker's anchors at their measured mean cost), not a full "
        "run: --full DIR generates the dataset",
    }
    report["peak_rss_mb"] = {
        "this_process": round(_rss_mb(), 0),
        "largest_child": round(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0, 0),
    }
    print(json.dumps(report, indent=1))
    (out / "report.json").write_text(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
