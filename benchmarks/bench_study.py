"""Benchmark of the study runner: points/s against workers, and overhead per point.

Run ``python benchmarks/bench_study.py [--points N] [--cost SECONDS] [--cost-mode sleep|compute]``.

Model: the analytic evaluator of ``seatwin.studies.testing`` with a per-point cost
(default 5 ms, ``sleep``: the cost does not compete for CPU, so the figures show the runner rather
than how busy the machine is; ``compute`` spins the CPU like a solver).

Reported:

* ``direct``: one ``evaluate_chunk`` call over the whole design in this process (the floor);
* ``runner, in-process``: ``run_study(workers=0)``;
* ``runner, Dask N worker(s)``: ``run_study`` on an already running ``LocalCluster`` of ``N``
  processes (``scheduler=``, model already built on the workers: the steady state), and the
  extra fixed cost when the runner starts and closes the cluster itself (``workers=N``);
* overhead per point, in worker time: against the direct loop,
  ``(time * N - direct time) / points``, and against the time measured inside
  ``evaluate_chunk`` (``model_s`` in the study metadata), ``(time * N - model_s) / points``; the
  second is immune to the per-point cost being slightly different in a worker process
  (sleep/GIL wake-up latency).  Target: <= 10 % of the per-point cost.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from seatwin.studies import (
    ModelSpec,
    cross_design,
    get_evaluator,
    lhs_design,
    local_cluster,
    point_seeds,
    run_study,
)

FACTORY = "seatwin.studies.testing:make_evaluator"


def _time_run(**kwargs) -> tuple[float, dict]:
    t0 = time.perf_counter()
    _, meta = run_study(progress=False, **kwargs)
    return time.perf_counter() - t0, meta


def _warm(spec: ModelSpec) -> None:
    get_evaluator(spec)


def main() -> None:
    """Run the benchmark and print a table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=800, help="points in the design")
    ap.add_argument("--cost", type=float, default=0.005, help="seconds per point")
    ap.add_argument("--cost-mode", choices=("sleep", "compute"), default="sleep")
    ap.add_argument("--chunk-size", type=int, default=None, help="default: the runner's")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = ap.parse_args()

    spec = ModelSpec(FACTORY, {"cost": args.cost, "cost_mode": args.cost_mode})
    base = lhs_design(args.points // 2, {"x": (0.0, 2.0), "y": (-1.0, 1.0)}, seed=1)
    design = cross_design(base, {"load_pct": [50.0, 100.0]}).rename_axis("point")
    n = len(design)
    print(f"study benchmark: {n} points, {args.cost * 1e3:.1f} ms/point ({args.cost_mode})")

    ev = get_evaluator(spec)
    seeds = point_seeds(0, design.index.to_numpy())
    t0 = time.perf_counter()
    ev.evaluate_chunk(design, "steady", list(ev.output_names), seeds)
    t_direct = time.perf_counter() - t0

    rows = [("direct evaluate_chunk, 1 process", 1, t_direct, t_direct)]
    startup = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        common = dict(spec=spec, design=design, chunk_size=args.chunk_size, overwrite=True)
        t, meta = _time_run(out=out / "ip.parquet", workers=0, **common)
        rows.append(("runner, in-process", 1, t, meta["model_s"]))
        chunk_size = meta["settings"]["chunk_size"]
        for w in args.workers:
            cluster, client = local_cluster(w)
            with cluster, client:
                client.wait_for_workers(w)
                client.run(_warm, spec)  # model built on every worker (as after its 1st chunk)
                t_running, m = _time_run(out=out / f"s{w}.parquet", scheduler=client, **common)
            rows.append(
                (f"runner, Dask {w} worker(s) (running cluster)", w, t_running, m["model_s"])
            )
            t, _ = _time_run(out=out / f"w{w}.parquet", workers=w, **common)
            startup.append((w, t, t - t_running))

    print(f"chunk size {chunk_size} ({int(np.ceil(n / chunk_size))} chunks)\n")
    print(f"{'':46s} {'time s':>7s} {'points/s':>9s} {'speed-up':>9s} {'overhead/point':>27s}")
    print(f"{'':46s} {'':7s} {'':9s} {'':9s} {'vs direct':>13s} {'vs model time':>13s}")
    for name, w, t, model_s in rows:
        extra = ""
        if not name.startswith("direct"):
            over = (t * w - t_direct) / n  # worker time per point beyond the direct loop
            own = (t * w - model_s) / n  # worker time per point not spent in the model
            extra = (
                f"{over * 1e3:6.3f} ms {100 * over * n / t_direct:4.1f}%"
                f" {own * 1e3:6.3f} ms {100 * own * n / model_s:4.1f}%"
            )
        print(f"{name:46s} {t:7.2f} {n / t:9.1f} {t_direct / t:8.2f}x {extra}")
    print()
    for w, t, extra in startup:
        print(
            f"runner starting its own LocalCluster of {w}: {t:.2f} s in all, "
            f"{extra:.2f} s more than on a running cluster (fixed start/stop cost)"
        )
    print(
        "\noverhead/point (worker time per point): vs direct = (time * workers - direct time) / "
        "points;\nvs model time = (time * workers - time inside evaluate_chunk) / points, which "
        "does not\ndepend on how exactly sleep/compute costs match between processes. "
        "Target <= 10 %."
    )


if __name__ == "__main__":
    main()
