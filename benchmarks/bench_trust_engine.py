"""Wall time of the full trust assessment of the reference engine, and its parallel speed-up.

Run: ``python benchmarks/bench_trust_engine.py [--workers 2] [--out DIR] [--speedup]``.

Runs :func:`seatwin.trust.assess.assess` on ``models/w8l50df/trust.toml`` (H1 validation at four
loads with V&V 20 sensitivities, H2 ambient DOE, A1 valve-leak DOE, H3 and A2 Monte Carlo of the
paper's 524 points) with the calibrated engine, and prints each step's points, chunk size, wall
time and time spent in the model (from the step files' run metadata) and the total; issue 7's
target is 5 minutes on this machine. ``--speedup`` also times the H2 case alone in one process
and on the workers (fresh folders), the ratio being the parallel speed-up. An interrupted run
started again with the same ``--out`` resumes.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from seatwin.models.engine_model import W8L50DF
from seatwin.studies import load_study
from seatwin.trust.assess import assess
from seatwin.trust.spec import load_spec, parse_spec


def _h2_only() -> str:
    text = (W8L50DF / "trust.toml").read_text()
    head, _, rest = text.partition("[cases.H1]")
    h2 = "[cases.H2]" + rest.split("[cases.H2]")[1].split("[cases.A1]")[0]
    h1 = "[cases.H1]" + rest.split("[cases.H2]")[0]
    return head + h1 + h2


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="out/bench_trust_engine")
    ap.add_argument("--speedup", action="store_true")
    args = ap.parse_args(argv)
    spec = load_spec(W8L50DF / "trust.toml")
    t0 = time.perf_counter()
    result = assess(spec, None, args.out, workers=args.workers, progress=True)
    wall = time.perf_counter() - t0
    d = result.to_json_dict()
    print(f"{'step':42s} {'points':>6s} {'chunk':>5s} {'wall [s]':>8s} {'model [s]':>9s}")
    for label, path in result.files.items():
        _, meta = load_study(path)
        print(
            f"{label:42s} {meta['n_points']:6d} {meta['settings']['chunk_size']:5d} "
            f"{meta['elapsed_s']:8.1f} {meta['model_s']:9.1f}"
        )
    print(f"full engine assessment: {wall:.0f} s on {args.workers} workers (target 300 s)")
    print(f"verdict: {d['verdict']} - {d.get('reason', '')}")
    for row in d["table"]:
        print(
            f"  {row['step']:14s} environment: {row['environment']:10s} anomaly: {row['anomaly']}"
        )
    if args.speedup:
        times = {}
        for w in (0, args.workers):
            tmp = Path(tempfile.mkdtemp(prefix="bench_trust_"))
            t0 = time.perf_counter()
            assess(parse_spec(_h2_only(), "H1+H2"), None, tmp, workers=w, progress=False)
            times[w] = time.perf_counter() - t0
            shutil.rmtree(tmp, ignore_errors=True)
        print(
            f"H1+H2 alone: {times[0]:.0f} s in one process, {times[args.workers]:.0f} s on "
            f"{args.workers} workers: speed-up {times[0] / times[args.workers]:.2f}"
        )


if __name__ == "__main__":
    main()
