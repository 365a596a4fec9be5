"""The result of a calibration: parameters with uncertainties, covariance and correlation from
the Fisher information, the identifiability report, the targets' table, the history, and the
parameter file written from it.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from seatwin.studies import (
    ModelSpec,
)

from .problem import CalibrationError, CalibrationProblem, Target

__all__ = [
    "CORRELATION_LIMIT",
    "SINGULAR_RATIO",
    "CalibrationResult",
    "make_result",
    "predict_targets",
    "save_parameter_file",
]

#: A combination of (bound-scaled) parameters with singular value below this fraction of the
#: largest singular value of the scaled Jacobian is not identifiable from the targets.
SINGULAR_RATIO = 1e-6
#: Pairs of parameters with larger absolute correlation are reported as poorly identifiable.
CORRELATION_LIMIT = 0.99


# --------------------------------------------------------------------------------------------
# Result
# --------------------------------------------------------------------------------------------


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, pd.DataFrame):
        return (
            [_jsonable(r) for r in obj.reset_index().to_dict("records")]
            if (obj.index.name is not None)
            else [_jsonable(r) for r in obj.to_dict("records")]
        )
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None if math.isnan(obj) else ("inf" if obj > 0 else "-inf")
    if isinstance(obj, Path):
        return str(obj)
    return obj


@dataclass
class CalibrationResult:
    """Outcome of a calibration.

    Attributes
    ----------
    method:
        ``"least_squares"`` or ``"nsga3"``.
    parameters:
        ``{name: calibrated value}`` [parameter units].
    bounds, units:
        ``{name: (lower, upper)}`` and ``{name: unit}``.
    uncertainties:
        ``{name: standard uncertainty}`` from ``F^-1`` (least squares; ``inf`` for parameters
        in a combination that is not identifiable), else ``None``.
    covariance, correlation:
        ``F^-1`` [units_j units_k] and the correlation matrix (least squares), else ``None``.
    objective:
        ``sse`` (weighted SSE), ``rms`` (``sqrt(sse / n)``), ``n_targets``, ``n_parameters``,
        ``reduced_chi2`` (``sse / (n - p)`` when ``n > p``).
    targets:
        Per-target table (see :meth:`CalibrationProblem.target_table`).
    n_evaluations:
        Model points evaluated (including any probe and those found finished on disk).
    n_reused:
        Of those, points read from finished result files of an earlier run.
    seconds:
        Wall time.
    history:
        One dict per batch: ``n_evaluations`` so far, ``sse`` (least squares) or
        ``best_sse``/``best_sse_so_far`` (NSGA-III), ...
    warnings:
        Identifiability and other warnings, as text.
    jacobian:
        ``"exact sensitivities"`` or ``"finite differences"`` (least squares).
    identifiability:
        Singular values of the scaled Jacobian, their ratios and the issues found.
    pareto:
        The final non-dominated set (NSGA-III): parameters, objectives, ``sse``.
    success, message:
        Optimiser status.
    """

    method: str
    parameters: dict[str, float]
    bounds: dict[str, tuple[float, float]]
    units: dict[str, str]
    uncertainties: dict[str, float] | None
    covariance: pd.DataFrame | None
    correlation: pd.DataFrame | None
    objective: dict
    targets: pd.DataFrame
    n_evaluations: int
    n_reused: int
    seconds: float
    history: list[dict]
    warnings: list[str]
    jacobian: str | None = None
    identifiability: dict | None = None
    pareto: pd.DataFrame | None = None
    success: bool = True
    message: str = ""
    model: dict = field(default_factory=dict)
    created: str = field(default_factory=lambda: datetime.now(UTC).isoformat(timespec="seconds"))

    def to_dict(self) -> dict:
        """JSON-serialisable form (non-finite numbers as ``null``/``"inf"``)."""
        d = {}
        for k in self.__dataclass_fields__:
            v = getattr(self, k)
            if isinstance(v, pd.DataFrame) and k in ("covariance", "correlation"):
                v = {
                    str(r): dict(zip(v.columns, row, strict=True))
                    for r, row in zip(v.index, v.to_numpy().tolist(), strict=True)
                }
            d[k] = _jsonable(v)
        return d

    def to_json(self, path: str | os.PathLike) -> Path:
        """Write :meth:`to_dict` as JSON to ``path``; returns the path."""
        path = Path(path)
        path.write_text(json.dumps(self.to_dict(), indent=1, allow_nan=False) + "\n")
        return path

    def summary(self) -> str:
        """A short text report: parameters (+- u), objective, targets, warnings."""
        how = {"least_squares": "least squares (trust region)", "nsga3": "NSGA-III"}.get(
            self.method, self.method
        )
        extra = f", {self.jacobian}" if self.jacobian else ""
        lines = [
            f"Calibration by {how}{extra}: {'converged' if self.success else 'NOT converged'}"
            + (f" ({self.message})" if self.message else "")
        ]
        for n, v in self.parameters.items():
            lo, hi = self.bounds[n]
            u = (self.uncertainties or {}).get(n)
            pm = f" +- {u:.3g}" if u is not None else ""
            unit = f" [{self.units.get(n) or '-'}]"
            lines.append(f"  {n} = {v:.6g}{pm}{unit}  (bounds {lo:g} .. {hi:g})")
        o = self.objective
        lines.append(
            f"Weighted SSE {o['sse']:.4g}, RMS weighted residual {o['rms']:.3g} over "
            f"{o['n_targets']} targets; {self.n_evaluations} model points"
            + (f" ({self.n_reused} reused)" if self.n_reused else "")
            + f" in {self.seconds:.1f} s"
        )
        for r in self.targets.itertuples():
            st = f", {r.status}" if r.status else ""
            lines.append(
                f"  {r.output} @ {r.conditions}: reference {r.reference:.6g} +- "
                f"{r.uncertainty:.3g}{st}; predicted {r.predicted:.6g} ({r.error_pct:+.2f} %), "
                f"r = {r.weighted_residual:+.2f} [{r.role}]"
            )
        for w in self.warnings:
            lines.append(f"Warning: {w}")
        return "\n".join(lines)


def _objective(r: np.ndarray, p: int) -> dict:
    n = len(r)
    sse = float(np.sum(r**2))
    return {
        "sse": sse,
        "rms": math.sqrt(sse / n),
        "n_targets": n,
        "n_parameters": p,
        "reduced_chi2": sse / (n - p) if n > p else None,
    }


def make_result(problem, method, x, r, pred, **kw) -> CalibrationResult:
    """A :class:`CalibrationResult` of ``problem`` at ``x`` (residuals ``r``, predictions
    ``pred``); ``kw``: the method's fields."""
    return CalibrationResult(
        method=method,
        parameters={n: float(v) for n, v in zip(problem.names, x, strict=True)},
        bounds={p.name: (p.lower, p.upper) for p in problem.parameters},
        units=dict(problem.units),
        objective=_objective(r, problem.n_parameters),
        targets=problem.target_table(pred),
        model=problem.spec.to_dict(),
        **kw,
    )


# --------------------------------------------------------------------------------------------
# Fisher information and identifiability
# --------------------------------------------------------------------------------------------


def _fisher(Jz: np.ndarray, span: np.ndarray, names: list[str]) -> dict:
    """Covariance, uncertainties, correlation and identifiability from the scaled Jacobian.

    ``Jz`` (n, p) is ``d r_i / d z_j`` (weighted residuals, bound-scaled parameters), so
    ``F_z = Jz^T Jz`` and ``cov(theta) = D F_z^+ D`` with ``D = diag(upper - lower)``.
    """
    n, p = Jz.shape
    _, s, vt = np.linalg.svd(Jz, full_matrices=True)
    s_full = np.zeros(p)
    s_full[: len(s)] = s
    smax = float(s_full.max()) if p else 0.0
    ratio = s_full / smax if smax > 0 else np.zeros(p)
    cov_z = np.linalg.pinv(Jz.T @ Jz, rcond=SINGULAR_RATIO**2, hermitian=True)
    cov = cov_z * np.outer(span, span)
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(divide="ignore", invalid="ignore"):
        corr = cov / np.outer(sd, sd)
    corr[~np.isfinite(corr)] = np.nan
    np.fill_diagonal(corr, 1.0)
    issues = []
    unidentified: set[str] = set()
    for k in np.flatnonzero(ratio < SINGULAR_RATIO):
        v = vt[k]
        big = np.abs(v) >= 0.1 * np.abs(v).max()
        involved = [names[j] for j in np.flatnonzero(big)]
        unidentified.update(involved)
        combo = " ".join(f"{v[j]:+.3g}*z[{names[j]}]" for j in np.flatnonzero(big))
        if len(involved) == 1:
            what = f"{involved[0]} has no effect on the targets"
        else:
            what = (
                f"parameters {', '.join(involved)} are not identifiable from the targets: "
                f"only a combination of them is determined"
            )
        issues.append(
            {
                "kind": "singular",
                "parameters": involved,
                "singular_value_ratio": float(ratio[k]),
                "combination": combo,
                "message": (
                    f"{what} (the direction {combo} of the bound-scaled parameters z has "
                    f"singular value ratio {ratio[k]:.2g} < {SINGULAR_RATIO:g}); their "
                    "uncertainties are reported as inf: add targets that separate them or fix "
                    "all but one"
                ),
            }
        )
    for a in range(p):
        for b in range(a + 1, p):
            rho = corr[a, b]
            if not (np.isfinite(rho) and abs(rho) > CORRELATION_LIMIT):
                continue
            if names[a] in unidentified and names[b] in unidentified:
                continue
            issues.append(
                {
                    "kind": "correlation",
                    "parameters": [names[a], names[b]],
                    "rho": float(rho),
                    "message": (
                        f"parameters {names[a]} and {names[b]} are strongly correlated "
                        f"(rho = {rho:+.4f}, |rho| > {CORRELATION_LIMIT}): the targets determine "
                        "mainly a combination of them"
                    ),
                }
            )
    unc = {n: (math.inf if n in unidentified else float(u)) for n, u in zip(names, sd, strict=True)}
    return {
        "covariance": pd.DataFrame(cov, index=names, columns=names),
        "correlation": pd.DataFrame(corr, index=names, columns=names),
        "uncertainties": unc,
        "identifiability": {
            "singular_values": s_full.tolist(),
            "singular_value_ratios": ratio.tolist(),
            "threshold": SINGULAR_RATIO,
            "correlation_limit": CORRELATION_LIMIT,
            "issues": issues,
        },
    }


# --------------------------------------------------------------------------------------------
# Validation and parameter files
# --------------------------------------------------------------------------------------------


def predict_targets(
    spec: ModelSpec | str,
    parameters: Mapping[str, float],
    targets: Sequence[Target],
    fixed: Mapping[str, Any] | None = None,
    *,
    role: str = "validation",
    out: str | os.PathLike | None = None,
    workers: int | None = 0,
) -> pd.DataFrame:
    """Per-target table for given parameter values, e.g. to validate a calibration on targets
    not used in it (``role="validation"``); columns as :meth:`CalibrationProblem.target_table`.

    ``parameters`` (e.g. ``result.parameters``) and ``fixed`` are set at every point.
    """
    problem = CalibrationProblem(spec, [], targets, {**dict(fixed or {}), **dict(parameters)})
    ev = problem.evaluate(np.zeros((1, 0)), out=out, label="predict", workers=workers)
    return problem.target_table(ev.predicted[0], role=role)


def save_parameter_file(
    result: CalibrationResult,
    base_file: str | os.PathLike,
    out_file: str | os.PathLike,
    source_note: str = "",
    *,
    overwrite: bool = False,
) -> Path:
    """Write a NEW parameter file: ``base_file``'s rows with the calibrated values.

    Rows of calibrated parameters are replaced (or appended when absent) with status
    ``calibrated`` and a source naming the method, date, targets, the standard uncertainty and
    ``source_note``.  The format is that of :mod:`seatwin.models.parameters`.

    Parameters
    ----------
    result:
        A calibration result.
    base_file:
        Parameter CSV file to copy (never modified).
    out_file:
        The new file.
    source_note:
        Free text appended to the source of the calibrated rows.
    overwrite:
        Replace an existing ``out_file`` (never the base file).

    Raises
    ------
    CalibrationError
        ``out_file`` is the base file, or exists and ``overwrite`` is false, or a calibrated
        parameter's unit differs from the base file's.
    """
    from seatwin.models.parameters import ParameterRow, read_parameter_file, write_parameter_file

    base, target = Path(base_file), Path(out_file)
    if target.resolve() == base.resolve() or (
        target.exists() and base.exists() and os.path.samefile(target, base)
    ):
        raise CalibrationError(
            f"refusing to overwrite the base parameter file {str(base)!r}: write the calibrated "
            "parameters to a new file (out_file)"
        )
    if target.exists() and not overwrite:
        raise CalibrationError(
            f"{str(target)!r} exists; choose another out_file or pass overwrite=True"
        )
    rows = read_parameter_file(base)
    comments = []
    for line in base.read_text(encoding="utf-8").splitlines():
        s = line.strip()
        if not s:
            continue
        if not s.startswith("#"):
            break
        comments.append(s[1:].strip())
    date = result.created[:10]
    t = result.targets
    used = "; ".join(
        f"{o} @ {c} = {v:.6g} +- {u:.3g}" + (f" ({st})" if st else "")
        for o, c, v, u, st in zip(
            t["output"], t["conditions"], t["reference"], t["uncertainty"], t["status"], strict=True
        )
    )
    how = {"least_squares": "weighted least squares", "nsga3": "NSGA-III"}.get(
        result.method, result.method
    )
    by_name = {r.name: i for i, r in enumerate(rows)}
    new_rows = list(rows)
    for name, value in result.parameters.items():
        unc = (result.uncertainties or {}).get(name)
        pm = f"; standard uncertainty +- {unc:.3g}" if unc is not None else ""
        source = f"{how} calibration {date} against {used}{pm}"
        if source_note:
            source += f"; {source_note}"
        unit = result.units.get(name, "")
        if name in by_name:
            old = rows[by_name[name]]
            if unit and old.unit and unit != old.unit:
                raise CalibrationError(
                    f"{name} is in {old.unit!r} in {str(base)!r} but was calibrated in {unit!r}"
                )
            new_rows[by_name[name]] = ParameterRow(
                name, float(value), old.unit or unit, "calibrated", source, old.line
            )
        else:
            new_rows.append(ParameterRow(name, float(value), unit, "calibrated", source, 0))
    comments.append(
        f"Calibrated copy of {base.name} ({date}): {', '.join(result.parameters)} by {how}."
    )
    target.parent.mkdir(parents=True, exist_ok=True)
    write_parameter_file(target, new_rows, header_comment="\n".join(comments))
    return target
