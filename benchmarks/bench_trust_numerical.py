"""Numerical verification in the calling process against on the workers (A/B).

Run: ``python benchmarks/bench_trust_numerical.py [--repeat 2]``.

Runs the reference engine's ``trust.toml`` without its Monte Carlo and valve-leak cases
(numerical verification at 240, 480 and 120 intervals, validation at four loads, its V&V 20
sensitivities, the H2 ambient DOE) on 2 workers, alternately as :func:`seatwin.trust.assess.
assess` does it (each one-chunk resolution level in the calling process, where the engines of
all levels meet and the other grids warm-start from the production level) and with every level
on the workers, and prints each step's wall and model time. Alternating the variants keeps the
machine's drifting speed out of the ratio.
"""

from __future__ import annotations

import argparse
import tempfile
import time

from seatwin.models.engine_model import W8L50DF
from seatwin.studies import load_study
from seatwin.trust.assess import assess
from seatwin.trust.assess_run import _Runner
from seatwin.trust.spec import parse_spec


def _study_without(cases=("A1", "H3", "A2")) -> str:
    text = (W8L50DF / "trust.toml").read_text()
    for case in cases:
        i = text.index(f"[cases.{case}]")
        j = text.index("\n[", i + 5)
        text = text[:i] + text[j + 1 :]
    return text


def run(variant: str) -> float:
    original = _Runner.run
    if variant == "workers":

        def on_workers(self, *args, in_process=False, **kwargs):
            return original(self, *args, in_process=False, **kwargs)

        _Runner.run = on_workers
    try:
        t0 = time.perf_counter()
        result = assess(
            parse_spec(_study_without(), "trust.toml without A1, H3, A2"),
            None,
            tempfile.mkdtemp(prefix="bench_trust_numerical_"),
            workers=2,
            progress=False,
        )
        wall = time.perf_counter() - t0
    finally:
        _Runner.run = original
    print(f"{variant}: {wall:.1f} s")
    for label, path in result.files.items():
        _, meta = load_study(path)
        print(f"  {label:42s} wall {meta['elapsed_s']:6.1f} s  model {meta['model_s']:6.1f} s")
    return wall


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args(argv)
    times = {"in process": [], "workers": []}
    for _ in range(args.repeat):
        for variant in times:
            times[variant].append(run(variant))
    a, b = (min(v) for v in times.values())
    print(f"best of {args.repeat}: in process {a:.1f} s, on workers {b:.1f} s, ratio {b / a:.2f}")


if __name__ == "__main__":
    main()
