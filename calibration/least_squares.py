"""Weighted least squares ``min S(theta)`` by trust-region Gauss-Newton
(``scipy.optimize.least_squares``, ``method="trf"``) on the bound-scaled parameters, with the
Jacobian from the model's exact sensitivities or forward finite differences, and the
uncertainties, covariance and identifiability from the Fisher information at the optimum
(equations in the package docstring and ``docs/calibration.md``).
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Mapping, Sequence

import numpy as np

from .batches import Batches, at_bounds
from .problem import (
    CalibrationError,
    CalibrationProblem,
    Evaluation,
    IdentifiabilityWarning,
    _failure_text,
    _no_success_text,
    _note,
)
from .result import CalibrationResult, _fisher

__all__ = ["calibrate_least_squares"]


def calibrate_least_squares(
    problem: CalibrationProblem,
    x0: Mapping[str, float] | Sequence[float] | None = None,
    *,
    jacobian: str = "auto",
    out: str | os.PathLike | None = None,
    workers: int | None = 0,
    scheduler=None,
    chunk_size: int | None = None,
    progress: bool = True,
    max_nfev: int | None = None,
    ftol: float = 1e-8,
    xtol: float = 1e-8,
    gtol: float = 1e-8,
    fd_step: float = 1e-6,
) -> CalibrationResult:
    """Weighted least squares ``min S(theta)`` by trust-region Gauss-Newton, with uncertainties.

    Parameters
    ----------
    problem:
        The calibration problem.
    x0:
        Start (``{name: value}`` or a vector); default the parameters' ``initial``/mid-bounds.
    jacobian:
        ``"auto"``: exact sensitivities when the model offers them (one probe point), else
        finite differences; ``"exact"`` (error if not offered) or ``"fd"``.
    out:
        Directory for the result file of every batch (``lsq-<hash>-f0001.parquet`` ...); a run
        started again with the same problem and settings reads the finished batches back and
        resumes the interrupted one.  ``None``: a temporary directory.
    workers, scheduler, chunk_size:
        How batches run (see :func:`~seatwin.studies.run_study`); ``workers > 0`` starts
        one local Dask cluster for the whole calibration.
    progress:
        One line per model evaluation on stderr (and the study runner's progress).
    max_nfev, ftol, xtol, gtol:
        ``scipy.optimize.least_squares`` stopping criteria (on the scaled problem).
    fd_step:
        Forward-difference step in bound-scaled units (fraction of ``upper - lower``); for a
        model solved iteratively choose it well above the solver's relative tolerance.

    Returns
    -------
    CalibrationResult
        With uncertainties, covariance and correlation from ``F = J^T W J`` at the optimum.
    """
    from scipy.optimize import least_squares

    if problem.n_parameters == 0:
        raise CalibrationError("no parameters to calibrate")
    if jacobian not in ("auto", "exact", "fd"):
        raise CalibrationError(f"jacobian must be 'auto', 'exact' or 'fd', got {jacobian!r}")
    if not (0 < fd_step < 0.5):
        raise CalibrationError(f"fd_step must be in (0, 0.5) (scaled units), got {fd_step!r}")
    lb, span = problem.lower, problem.upper - problem.lower
    u = problem.uncertainties
    theta0 = problem.vector(x0)
    z0 = (theta0 - lb) / span
    notes: list[str] = []
    n_probe = 0
    if jacobian == "fd":
        exact = False
    elif problem.kind != "steady":
        if jacobian == "exact":
            raise CalibrationError(
                f"exact sensitivities are steady-state sensitivities; the problem's kind is "
                f"{problem.kind!r}: use jacobian='fd'"
            )
        exact = False
        notes.append(f"kind {problem.kind!r}: Jacobian by forward finite differences")
    else:
        before = problem.probe_points
        exact = problem.offers_sensitivities()
        n_probe = problem.probe_points - before
        if not exact and jacobian == "exact":
            raise CalibrationError(
                f"model {problem.spec.factory!r} does not offer kind='sensitivity' columns "
                f"d(OUT)/d(PARAM) for {problem.names}; use jacobian='fd' or 'auto'"
            )
        if not exact:
            notes.append(
                f"model {problem.spec.factory!r} offers no sensitivity columns: Jacobian by "
                f"forward finite differences (step {fd_step:g} of the bounds)"
            )
    how = "exact sensitivities" if exact else "finite differences"
    tag = problem.key(
        method="least_squares",
        x0=theta0.tolist(),
        jacobian=how,
        fd_step=fd_step,
        ftol=ftol,
        xtol=xtol,
        gtol=gtol,
        max_nfev=max_nfev,
    )
    state = {"f": 0, "j": 0}
    cache: dict[bytes, list] = {}  # z bytes -> [r, Jz or None]
    batches = Batches(
        problem,
        "least_squares",
        "lsq",
        tag,
        out,
        workers=workers,
        scheduler=scheduler,
        chunk_size=chunk_size,
        progress=progress,
        points=n_probe,
    )
    history = batches.history

    with batches:

        def batch(Z: np.ndarray, sens: bool, label: str) -> Evaluation:
            return batches.evaluate(lb + np.atleast_2d(Z) * span, label, sensitivities=sens)

        def fun(z: np.ndarray) -> np.ndarray:
            key = z.tobytes()
            if key in cache:
                return cache[key][0]
            state["f"] += 1
            first = state["f"] == 1
            ev = batch(z, exact, f"f{state['f']:04d}")
            if first and not ev.ok[0]:
                k = len(problem.conditions)
                where = " at the start parameters (least squares cannot start)"
                raise CalibrationError(
                    _no_success_text(problem.spec.factory, ev.failures, 1, k, where)
                )
            r = ev.residuals[0]
            jz = ev.jacobian[0] * span / u[:, None] if exact and ev.ok[0] else None
            cache[key] = [r, jz]
            sse = float(np.sum(r**2)) if ev.ok[0] else math.nan
            history.append(
                {
                    "call": state["f"],
                    "kind": "residuals" + (" + sensitivities" if exact else ""),
                    "n_evaluations": batches.n_points,
                    "sse": sse,
                    "parameters": dict(zip(problem.names, (lb + z * span).tolist(), strict=True)),
                    "failed": not bool(ev.ok[0]),
                }
            )
            _note(
                progress,
                f"least squares call {state['f']}: S = {sse:.6g}, {batches.n_points} model points",
            )
            return r

        def jac(z: np.ndarray) -> np.ndarray:
            key = z.tobytes()
            if key not in cache:
                fun(z)
            if cache[key][1] is not None:
                return cache[key][1]
            state["j"] += 1
            if exact:
                ev = batch(z, True, f"j{state['j']:04d}")
                if not ev.ok[0]:
                    raise CalibrationError("sensitivities failed at " + _failure_text(ev.failures))
                jz = ev.jacobian[0] * span / u[:, None]
            else:
                p = len(z)
                steps = np.where(z + fd_step <= 1.0, fd_step, -fd_step)
                Z = np.repeat(z[None], p, axis=0) + np.diag(steps)
                ev = batch(Z, False, f"j{state['j']:04d}")
                if not ev.ok.all():
                    raise CalibrationError(
                        "a finite-difference point failed: " + _failure_text(ev.failures)
                    )
                jz = (ev.residuals - cache[key][0][None]).T / steps[None]
                history.append(
                    {
                        "call": state["f"],
                        "kind": "finite differences",
                        "n_evaluations": batches.n_points,
                    }
                )
            cache[key][1] = jz
            return jz

        res = least_squares(
            fun,
            z0,
            jac=jac,
            bounds=(0.0, 1.0),
            method="trf",
            x_scale=1.0,
            ftol=ftol,
            xtol=xtol,
            gtol=gtol,
            max_nfev=max_nfev,
        )
        z = res.x
        r = fun(z)
        jz = jac(z)

    theta = lb + z * span
    pred = problem.values + r * u
    fish = _fisher(jz, span, problem.names)
    issues = fish["identifiability"]["issues"]
    for issue in issues:
        warnings.warn(issue["message"], IdentifiabilityWarning, stacklevel=2)
    notes += [i["message"] for i in issues]
    for n, side in at_bounds(problem, theta):
        notes.append(
            f"{n} ended at its {side} bound; the optimum may lie outside the bounds and the "
            "uncertainty assumes an interior optimum"
        )
    if not res.success:
        notes.append(f"least squares did not converge: {res.message}")
    return batches.result(
        theta,
        r,
        pred,
        uncertainties=fish["uncertainties"],
        covariance=fish["covariance"],
        correlation=fish["correlation"],
        warnings=notes,
        jacobian=how,
        identifiability=fish["identifiability"],
        success=bool(res.success),
        message=str(res.message),
    )
