"""The batch bookkeeping every calibration algorithm shares.

An algorithm asks for the model's predictions at a batch of parameter vectors; :class:`Batches`
runs each batch as one study (:meth:`~seatwin.calibration.problem.CalibrationProblem.evaluate`),
names its result file ``<prefix>-<tag>-<name>`` under ``out`` (so a calibration started again
with the same problem and settings reads its finished batches back), runs every batch on one
executor (this process, one local Dask cluster for the whole calibration, or a given
scheduler), counts the model points and the reused ones, keeps the history rows and makes the
:class:`~seatwin.calibration.result.CalibrationResult`. The algorithms themselves
(:mod:`.least_squares`, :mod:`.nsga3`) only decide which vectors to evaluate next.
"""

from __future__ import annotations

import os
import tempfile
import time
from contextlib import ExitStack, contextmanager
from pathlib import Path

import numpy as np

from .problem import CalibrationError, CalibrationProblem, Evaluation
from .result import CalibrationResult, make_result

__all__ = ["Batches", "at_bounds"]


@contextmanager
def _executor(workers: int | None, scheduler):
    """One Dask cluster for all the batches of a calibration (workers keep the built model)."""
    if scheduler is not None or not workers:
        yield scheduler
        return
    if not isinstance(workers, int) or workers < 0:
        raise CalibrationError(f"workers must be an integer >= 0, got {workers!r}")
    from seatwin.studies import local_cluster

    cluster, client = local_cluster(workers)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


class Batches:
    """Evaluations of one calibration run (use as a context manager).

    Parameters
    ----------
    problem:
        The calibration problem.
    method:
        The method's name in the result (``"least_squares"``, ``"nsga3"``).
    prefix:
        Prefix of the batch files and of the temporary directory.
    tag:
        Hash of the problem and the algorithm's settings (:meth:`CalibrationProblem.key`).
    out:
        Directory of the batch files; ``None``: a temporary directory.
    workers, scheduler, chunk_size:
        How batches run (see :func:`~seatwin.studies.run_study`).
    progress:
        The study runner's progress lines.
    points:
        Model points already spent before the first batch (e.g. a probe).
    """

    def __init__(
        self,
        problem: CalibrationProblem,
        method: str,
        prefix: str,
        tag: str,
        out: str | os.PathLike | None = None,
        *,
        workers: int | None = 0,
        scheduler=None,
        chunk_size: int | None = None,
        progress: bool = True,
        points: int = 0,
    ):
        self.problem, self.method, self.prefix, self.tag = problem, method, prefix, tag
        self.out = out
        self.workers, self.scheduler, self.chunk_size = workers, scheduler, chunk_size
        self.progress = progress
        #: model points evaluated (or read back) so far
        self.n_points = int(points)
        #: model points read back from finished batches of an earlier run
        self.n_reused = 0
        #: one row per step of the algorithm (its own keys)
        self.history: list[dict] = []
        self.t_start = time.monotonic()
        self._stack: ExitStack | None = None

    def __enter__(self) -> Batches:
        self._stack = ExitStack()
        tmp = self._stack.enter_context(
            tempfile.TemporaryDirectory(prefix=f"seatwin-{self.prefix}-")
        )
        self._executor = self._stack.enter_context(_executor(self.workers, self.scheduler))
        self.directory = Path(self.out) if self.out is not None else Path(tmp)
        return self

    def __exit__(self, *exc) -> bool | None:
        return self._stack.__exit__(*exc)

    def evaluate(
        self,
        X: np.ndarray,
        name: str,
        *,
        sensitivities: bool = False,
        require_success: bool = False,
        progress: bool | None = None,
    ) -> Evaluation:
        """Predictions at the parameter vectors ``X`` (m, p): one study, file ``name``."""
        if self._stack is None:
            raise CalibrationError("Batches.evaluate needs the context: `with Batches(...) as b:`")
        ev = self.problem.evaluate(
            X,
            sensitivities=sensitivities,
            out=self.directory,
            label=f"{self.prefix}-{self.tag}-{name}",
            workers=None if self._executor is not None else 0,
            scheduler=self._executor,
            chunk_size=self.chunk_size,
            progress=self.progress if progress is None else progress,
            require_success=require_success,
        )
        self.n_points += ev.n_points
        self.n_reused += ev.n_points if ev.reused else 0
        return ev

    def result(self, x, r, pred, **kw) -> CalibrationResult:
        """The result at parameters ``x`` with residuals ``r`` and predictions ``pred``, with
        this run's evaluation counts, time and history."""
        return make_result(
            self.problem,
            self.method,
            x,
            r,
            pred,
            n_evaluations=self.n_points,
            n_reused=self.n_reused,
            seconds=time.monotonic() - self.t_start,
            history=self.history,
            **kw,
        )


def at_bounds(
    problem: CalibrationProblem, x: np.ndarray, rel: float = 1e-6
) -> list[tuple[str, str]]:
    """``(name, "lower" | "upper")`` of the parameters within ``rel`` of the bound span from a
    bound at ``x``."""
    out = []
    for n, v, lo, hi in zip(problem.names, x, problem.lower, problem.upper, strict=True):
        z = (v - lo) / (hi - lo)
        if z <= rel or z >= 1.0 - rel:
            out.append((n, "lower" if z <= 0.5 else "upper"))
    return out
