"""Multi-objective calibration with NSGA-III (Deb & Jain 2014, via pymoo), one objective per
target group ``g``: ``f_g = sqrt(mean_{i in g} r_i**2)``; each generation is one batch of
:class:`~seatwin.calibration.batches.Batches`, the compromise the non-dominated member with the
least weighted SSE (equations in the package docstring and ``docs/calibration.md``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

import numpy as np
import pandas as pd
from seatwin.studies import lhs_design

from .batches import Batches, at_bounds
from .problem import CalibrationError, CalibrationProblem, _note
from .result import CalibrationResult

__all__ = ["FAILED_OBJECTIVE", "calibrate_nsga3"]

#: Objective value given to parameter vectors whose model evaluation failed (NSGA-III).
FAILED_OBJECTIVE = 1e12


def _groups(problem: CalibrationProblem, groups) -> tuple[list[str], np.ndarray]:
    """Objective labels and the objective index of every target."""
    if groups is None:
        labels = [t.label for t in problem.targets]
    elif groups == "output":
        labels = [t.output for t in problem.targets]
    else:
        labels = [str(g) for g in groups]
        if len(labels) != problem.n_targets:
            raise CalibrationError(
                f"groups must give one label per target ({problem.n_targets}), got {len(labels)}"
            )
    names = list(dict.fromkeys(labels))
    return names, np.array([names.index(g) for g in labels])


def _sse(R: np.ndarray) -> np.ndarray:
    """Weighted SSE of every row of residuals (inf where a residual is not finite)."""
    R = np.atleast_2d(R)
    ok = np.isfinite(R).all(axis=1)
    return np.where(ok, np.sum(np.where(np.isfinite(R), R, 0.0) ** 2, axis=1), np.inf)


def _n_directions(n_obj: int, n_partitions: int) -> int:
    return math.comb(n_obj + n_partitions - 1, n_partitions)


def calibrate_nsga3(
    problem: CalibrationProblem,
    pop_size: int = 40,
    n_gen: int = 40,
    seed: int = 0,
    out: str | os.PathLike | None = None,
    progress: bool = True,
    *,
    n_partitions: int | None = None,
    groups: str | Sequence[str] | None = None,
    workers: int | None = 0,
    scheduler=None,
    chunk_size: int | None = None,
) -> CalibrationResult:
    """Multi-objective calibration with NSGA-III (pymoo), one objective per target group.

    Objective of group ``g``: ``f_g = sqrt(mean_{i in g} r_i**2)``, the normalised absolute
    error (``|r_i| = |y_i - m_i| / u_i`` for single-target groups).  Each generation is one
    batch (one :func:`~seatwin.studies.run_study` over ``pop_size`` vectors x operating
    points).  Vectors whose model fails get objectives ``1e12``.  The compromise solution is
    the member of the final non-dominated set with the smallest weighted SSE ``S``.

    Parameters
    ----------
    problem:
        The calibration problem.
    pop_size:
        Population size (>= number of reference directions).
    n_gen:
        Generations (the initial population counts as the first).
    seed:
        Seed of the initial Latin hypercube and of pymoo.
    out:
        Directory for the result file of every generation (``nsga3-<hash>-g0001.parquet``...).
        A run started again with the same problem and settings reads finished generations back
        (pymoo is deterministic for a given seed) and resumes the interrupted one.
    progress:
        One line per generation on stderr (and the study runner's progress).
    n_partitions:
        Das-Dennis partitions of the reference directions (default: the largest whose number
        of directions ``C(n_obj + n_partitions - 1, n_partitions)`` is at most ``pop_size``).
    groups:
        ``None``: one objective per target; ``"output"``: one per output name; or one label per
        target.
    workers, scheduler, chunk_size:
        How generations run (see :func:`~seatwin.studies.run_study`).
    """
    from pymoo.algorithms.moo.nsga3 import NSGA3
    from pymoo.core.problem import Problem
    from pymoo.optimize import minimize
    from pymoo.util.ref_dirs import get_reference_directions

    if problem.n_parameters == 0:
        raise CalibrationError("no parameters to calibrate")
    if int(pop_size) < 2 or int(n_gen) < 1:
        raise CalibrationError(f"pop_size must be >= 2 and n_gen >= 1, got {pop_size}, {n_gen}")
    pop_size, n_gen = int(pop_size), int(n_gen)
    labels, group_of = _groups(problem, groups)
    n_obj = len(labels)
    counts = np.bincount(group_of, minlength=n_obj).astype(float)
    if n_partitions is None:
        n_partitions = 1
        while _n_directions(n_obj, n_partitions + 1) <= pop_size and n_partitions < 100:
            n_partitions += 1
    ref_dirs = get_reference_directions("das-dennis", n_obj, n_partitions=int(n_partitions))
    if len(ref_dirs) > pop_size:
        raise CalibrationError(
            f"pop_size {pop_size} is smaller than the {len(ref_dirs)} reference directions of "
            f"{n_obj} objectives with {n_partitions} partitions; raise pop_size or lower "
            "n_partitions"
        )
    lb, ub = problem.lower, problem.upper
    start = problem.vector()
    init = lhs_design(
        pop_size, {n: (lo, hi) for n, lo, hi in zip(problem.names, lb, ub, strict=True)}, seed
    ).to_numpy(copy=True)
    init[0] = start
    tag = problem.key(
        method="nsga3",
        pop_size=pop_size,
        n_gen=n_gen,
        seed=seed,
        n_partitions=int(n_partitions),
        groups=labels,
    )
    state = {"gen": 0, "best": math.inf, "failed": 0}
    cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}  # x bytes -> (r, y)
    batches = Batches(
        problem,
        "nsga3",
        "nsga3",
        tag,
        out,
        workers=workers,
        scheduler=scheduler,
        chunk_size=chunk_size,
        progress=progress,
    )
    history = batches.history

    def objectives(r: np.ndarray, ok: np.ndarray) -> np.ndarray:
        sq = np.zeros((len(r), n_obj))
        np.add.at(sq.T, group_of, (r**2).T)
        f = np.sqrt(sq / counts)
        f[~ok] = FAILED_OBJECTIVE
        return f

    with batches:

        def evaluate(X: np.ndarray) -> np.ndarray:
            if len(X) == 0:
                return np.zeros((0, n_obj))
            state["gen"] += 1
            ev = batches.evaluate(X, f"g{state['gen']:04d}", require_success=state["gen"] == 1)
            for x, r, y in zip(X, ev.residuals, ev.predicted, strict=True):
                cache[np.asarray(x, dtype=float).tobytes()] = (r, y)
            state["failed"] = int((~ev.ok).sum())
            state["best"] = min(state["best"], float(np.min(_sse(ev.residuals))))
            return objectives(ev.residuals, ev.ok)

        class _Pymoo(Problem):
            def __init__(self):
                super().__init__(n_var=len(lb), n_obj=n_obj, xl=lb, xu=ub, elementwise=False)

            def _evaluate(self, X, out, *args, **kwargs):
                out["F"] = evaluate(np.asarray(X, dtype=float))

        def after_generation(algorithm) -> None:
            pop = np.atleast_2d(np.asarray(algorithm.pop.get("X"), dtype=float))
            sse = _sse(np.array([cache[x.tobytes()][0] for x in pop]))
            history.append(
                {
                    "generation": int(algorithm.n_gen),
                    "n_evaluations": batches.n_points,
                    "best_sse": float(sse.min()),
                    "best_sse_so_far": state["best"],
                    "n_failed": state["failed"],
                }
            )
            _note(
                progress,
                f"NSGA-III generation {algorithm.n_gen}/{n_gen}: best S of the population "
                f"{sse.min():.6g} (of all evaluated {state['best']:.6g}), {batches.n_points} "
                "model points",
            )

        algorithm = NSGA3(ref_dirs=ref_dirs, pop_size=pop_size, sampling=init)
        res = minimize(
            _Pymoo(),
            algorithm,
            ("n_gen", n_gen),
            seed=seed,
            verbose=False,
            callback=after_generation,
        )

        X = np.atleast_2d(np.asarray(res.X, dtype=float))
        F = np.atleast_2d(np.asarray(res.F, dtype=float))
        rs, ys = [], []
        for x in X:
            hit = cache.get(x.tobytes())
            if hit is None:  # not expected: pymoo returns evaluated members
                ev = batches.evaluate(x[None], "extra", progress=False)
                hit = (ev.residuals[0], ev.predicted[0])
            rs.append(hit[0])
            ys.append(hit[1])
    R = np.array(rs)
    sse = _sse(R)
    best = int(np.argmin(sse))
    pareto = pd.DataFrame(X, columns=problem.names)
    for g, lab in enumerate(labels):
        pareto[f"f[{lab}]"] = F[:, g]
    pareto["sse"] = sse
    pareto["compromise"] = np.arange(len(X)) == best
    notes = []
    for n, _ in at_bounds(problem, X[best]):
        notes.append(f"{n} ended at a bound; the optimum may lie outside the bounds")
    return batches.result(
        X[best],
        R[best],
        np.array(ys[best]),
        uncertainties=None,
        covariance=None,
        correlation=None,
        warnings=notes,
        pareto=pareto,
        success=bool(np.isfinite(sse[best])),
        message=(
            f"{n_gen} generations of {pop_size}, {n_obj} objectives, {len(ref_dirs)} reference "
            f"directions; compromise = least weighted SSE of {len(X)} non-dominated solutions"
        ),
    )
