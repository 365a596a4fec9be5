"""An evaluator that counts its evaluations and can stop a run midway (resume tests).

:func:`make_evaluator` wraps any evaluator factory (default: the toy of
:mod:`seatwin.trust.examples.analytic`) and appends one line ``"<kind> <points>"`` to the file
``log`` for every chunk it evaluates, so the points evaluated by all processes of a run can be
counted afterwards with :func:`counted` (appends of a short line are atomic on POSIX).

Interruption: while a file ``<log>.stop`` holding an integer ``N`` exists, a chunk that would
bring the count beyond ``N`` raises ``KeyboardInterrupt`` before evaluating anything - as if
the user pressed Ctrl-C there.  The batch runner retries ordinary exceptions and records the
chunk as failed, but lets ``KeyboardInterrupt`` through, so the run stops with the finished
chunks kept.  The stop file is outside the evaluator's keyword arguments, so removing it does
not change the model's version hash and the run resumes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["CountingEvaluator", "counted", "make_evaluator"]


def counted(log: str | Path) -> int:
    """Number of points evaluated so far according to ``log`` (0 when it does not exist)."""
    p = Path(log)
    if not p.exists():
        return 0
    return sum(int(line.split()[1]) for line in p.read_text().splitlines() if line.strip())


class CountingEvaluator:
    """Evaluator protocol of the batch runner around another evaluator, counting points."""

    def __init__(self, log: str, inner: str, inner_kwargs: dict | None = None):
        from seatwin.assembly.evaluation import resolve

        self.log = Path(log)
        self.inner = resolve(inner)(**(inner_kwargs or {}))
        self.input_names = list(self.inner.input_names)
        self.output_names = list(self.inner.output_names)
        kinds = getattr(self.inner, "kinds", None)
        if kinds is not None:
            self.kinds = tuple(kinds)

    def evaluate_chunk(
        self, inputs: pd.DataFrame, kind: str, outputs: list[str], seeds: np.ndarray
    ) -> pd.DataFrame:
        """Evaluate with the inner evaluator and log the number of points."""
        stop = self.log.with_name(self.log.name + ".stop")
        if stop.exists():
            limit = int(stop.read_text().strip() or 0)
            done = counted(self.log)
            if done + len(inputs) > limit:
                raise KeyboardInterrupt(f"stop file {stop}: interrupted after {done} points")
        out = self.inner.evaluate_chunk(inputs, kind, outputs, seeds)
        with self.log.open("a") as fh:
            fh.write(f"{kind} {len(inputs)}\n")
        return out


def make_evaluator(
    log: str,
    inner: str = "seatwin.trust.examples.analytic:make_evaluator",
    inner_kwargs: dict | None = None,
) -> CountingEvaluator:
    """Factory for ``ModelSpec("seatwin.trust.examples.counting:make_evaluator", {"log": ...})``.

    ``inner`` is the wrapped factory (``"package.module:callable"``), ``inner_kwargs`` its
    keyword arguments.
    """
    return CountingEvaluator(log, inner, inner_kwargs)
