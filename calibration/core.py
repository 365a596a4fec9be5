"""Model-agnostic calibration of parameters against reference measurements.

Any model exposed to the batch-study runner (:mod:`seatwin.studies`, a
:class:`~seatwin.studies.ModelSpec` whose evaluator takes parameters by dotted name as
design columns) can be calibrated.  A :class:`CalibrationProblem` names the tuned parameters
(:class:`TunedParameter`, with bounds) and the reference measurements (:class:`Target`: one
output at one operating point, with its standard uncertainty).  Every evaluation is one
:func:`~seatwin.studies.run_study` call over the design *parameter vectors x distinct
operating points*, so it runs in this process or on Dask and resumes after an interruption.

With predictions ``y_i(theta)``, reference values ``m_i`` and standard uncertainties ``u_i`` of
the ``n`` targets, the weighted residuals and the objective are (Bard 1974, ch. 4; Seber & Wild
1989, ch. 2)::

    r_i(theta) = (y_i(theta) - m_i) / u_i,         S(theta) = sum_i r_i**2   (weighted SSE)

Two methods:

* :func:`calibrate_nsga3`: the multi-objective form of Jeon & Theotokatos (NSGA-III, Deb & Jain
  2014, via pymoo), one objective per target group ``g``: ``f_g = sqrt(mean_{i in g} r_i**2)``
  (``|r_i|`` for one target per group).  The compromise solution is the member of the final
  non-dominated set with the smallest ``S``.
* :func:`calibrate_least_squares`: trust-region Gauss-Newton (``scipy.optimize.least_squares``,
  ``method="trf"``) on ``r`` with the parameters scaled to ``z = (theta - lower) / (upper -
  lower)`` in ``[0, 1]``, and the Jacobian from the model's exact sensitivities (``kind=
  "sensitivity"`` columns ``d(OUT)/d(PARAM)``) or finite differences.  At the optimum::

      J_ij = d y_i / d theta_j,   W = diag(1 / u_i**2),   F = J^T W J   (Fisher information)
      cov(theta) = F^-1 (pseudo-inverse when singular),   u(theta_j) = sqrt(cov_jj)
      rho_jk = cov_jk / (u_j u_k)

  Identifiability: the singular values ``s_k`` of the scaled Jacobian ``J_z = W^(1/2) J
  diag(upper - lower)``; a combination ``v_k`` (right singular vector) with ``s_k < 1e-6 max(s)``
  or a pair with ``|rho| > 0.99`` is reported (:class:`IdentifiabilityWarning`).

See ``docs/calibration.md`` for the equations, their sources and examples.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import math
import os
import sys
import tempfile
import time
import warnings
from collections.abc import Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from seatwin.assembly.evaluation import canonical_json
from seatwin.studies.runner import (
    EvaluatorContractError,
    ModelSpec,
    as_spec,
    get_evaluator,
    lhs_design,
    point_seeds,
    run_study,
)

__all__ = [
    "CORRELATION_LIMIT",
    "SINGULAR_RATIO",
    "CalibrationError",
    "CalibrationProblem",
    "CalibrationResult",
    "Evaluation",
    "IdentifiabilityWarning",
    "SensitivityColumns",
    "Target",
    "TunedParameter",
    "calibrate_least_squares",
    "calibrate_nsga3",
    "predict_targets",
    "read_targets",
    "save_parameter_file",
    "sensitivity_evaluator",
    "sensitivity_spec",
]

#: A combination of (bound-scaled) parameters with singular value below this fraction of the
#: largest singular value of the scaled Jacobian is not identifiable from the targets.
SINGULAR_RATIO = 1e-6
#: Pairs of parameters with larger absolute correlation are reported as poorly identifiable.
CORRELATION_LIMIT = 0.99
#: Objective value given to parameter vectors whose model evaluation failed (NSGA-III).
FAILED_OBJECTIVE = 1e12


class CalibrationError(ValueError):
    """A calibration cannot run as asked; the message names the offending item."""


class IdentifiabilityWarning(UserWarning):
    """Some parameters (or a combination of them) are not determined by the targets."""


def _derivative_name(output: str, parameter: str) -> str:
    return f"d({output})/d({parameter})"


def _fmt_conditions(conditions: Mapping[str, Any]) -> str:
    return (
        ", ".join(
            f"{k}={v:g}" if isinstance(v, float | int) else f"{k}={v}"
            for k, v in conditions.items()
        )
        or "(no conditions)"
    )


def _note(enabled: bool, text: str) -> None:
    if enabled:
        print(f"calibration: {text}", file=sys.stderr, flush=True)


def _close(name: str, names: Sequence[str]) -> str:
    close = difflib.get_close_matches(name, list(names), n=3, cutoff=0.6)
    return f" (close matches: {', '.join(close)})" if close else ""


# --------------------------------------------------------------------------------------------
# Problem definition
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TunedParameter:
    """A parameter to calibrate, by its dotted design-column name.

    Parameters
    ----------
    name:
        Design column of the model (e.g. ``"turb.flow_scale"``).
    lower, upper:
        Bounds, in the parameter's unit, ``lower < upper`` (both finite).
    initial:
        Starting value (least squares; first member of the NSGA-III population); default the
        middle of the bounds.
    unit:
        Unit of the parameter (SI; ``"1"`` for a dimensionless factor), for reports and files.
    """

    name: str
    lower: float
    upper: float
    initial: float | None = None
    unit: str = ""

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise CalibrationError(f"a tuned parameter needs a name, got {self.name!r}")
        try:
            lo, hi = float(self.lower), float(self.upper)
        except (TypeError, ValueError):
            raise CalibrationError(
                f"bounds of {self.name!r} must be numbers, got ({self.lower!r}, {self.upper!r})"
            ) from None
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo >= hi:
            raise CalibrationError(
                f"bounds of {self.name!r} must be finite with lower < upper, got "
                f"lower={self.lower!r}, upper={self.upper!r}"
            )
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)
        if self.initial is not None:
            x0 = float(self.initial)
            if not (lo <= x0 <= hi):
                raise CalibrationError(
                    f"initial value {x0:g} of {self.name!r} is outside its bounds [{lo:g}, {hi:g}]"
                )
            object.__setattr__(self, "initial", x0)

    @property
    def start(self) -> float:
        """``initial``, or the middle of the bounds."""
        return self.initial if self.initial is not None else 0.5 * (self.lower + self.upper)


@dataclass(frozen=True)
class Target:
    """One reference measurement: ``output`` = ``value`` +- ``uncertainty`` at ``conditions``.

    Parameters
    ----------
    output:
        Model output name (e.g. ``"TC_RPM"``).
    value:
        Reference value, in the output's unit.
    uncertainty:
        Standard uncertainty of the reference (> 0), same unit.
    conditions:
        The operating point as design columns, e.g. ``{"load_pct": 75}`` [%].
    status:
        Provenance of the reference (``"published"``, ``"estimated"``, ...).
    """

    output: str
    value: float
    uncertainty: float
    conditions: dict = field(default_factory=dict)
    status: str = ""

    def __post_init__(self):
        if not isinstance(self.output, str) or not self.output:
            raise CalibrationError(f"a target needs an output name, got {self.output!r}")
        if not isinstance(self.conditions, Mapping):
            raise CalibrationError(
                f"conditions of target {self.output!r} must be a dict of design columns, got "
                f"{type(self.conditions).__name__}"
            )
        object.__setattr__(self, "conditions", dict(self.conditions))
        where = f"target {self.output} @ {_fmt_conditions(self.conditions)}"
        try:
            value, u = float(self.value), float(self.uncertainty)
        except (TypeError, ValueError):
            raise CalibrationError(
                f"{where}: value and uncertainty must be numbers, got {self.value!r} and "
                f"{self.uncertainty!r}"
            ) from None
        if not math.isfinite(value):
            raise CalibrationError(f"{where}: value {self.value!r} is not finite")
        if not (math.isfinite(u) and u > 0):
            raise CalibrationError(
                f"{where}: uncertainty must be a positive finite number (the weight is 1/u^2), "
                f"got {self.uncertainty!r}"
            )
        object.__setattr__(self, "value", value)
        object.__setattr__(self, "uncertainty", u)

    @property
    def label(self) -> str:
        """``"OUTPUT @ col=value, ..."``."""
        return f"{self.output} @ {_fmt_conditions(self.conditions)}"


def read_targets(
    path: str | os.PathLike,
    conditions: Sequence[str] = ("load_pct",),
    outputs: Sequence[str] | None = None,
    where: Mapping[str, Sequence] | None = None,
) -> list[Target]:
    """Targets from a CSV table such as ``models/w8l50df/shop_trial.csv``.

    Columns: the output name (``parameter`` or ``output``), ``value``, the standard uncertainty
    (``u_meas`` or ``uncertainty``), optional ``status``, and the condition columns.

    Parameters
    ----------
    path:
        CSV file (``#`` comment lines allowed).
    conditions:
        Columns holding the operating point (become :attr:`Target.conditions`).
    outputs:
        Keep only these outputs (default all).
    where:
        Keep only rows whose condition columns take the listed values, e.g.
        ``{"load_pct": [75]}``.
    """
    path = Path(path)
    try:
        table = pd.read_csv(path, comment="#", skipinitialspace=True)
    except (OSError, ValueError) as exc:
        raise CalibrationError(f"cannot read targets from {str(path)!r}: {exc}") from None
    name_col = next((c for c in ("output", "parameter") if c in table.columns), None)
    u_col = next((c for c in ("uncertainty", "u_meas") if c in table.columns), None)
    missing = [c for c in conditions if c not in table.columns]
    if name_col is None or u_col is None or "value" not in table.columns or missing:
        raise CalibrationError(
            f"{str(path)!r} needs columns output (or parameter), value, uncertainty (or u_meas) "
            f"and the condition columns {list(conditions)}; it has {list(table.columns)}"
            + (f" (missing conditions {missing})" if missing else "")
        )
    if outputs is not None:
        unknown = [o for o in outputs if o not in set(table[name_col])]
        if unknown:
            raise CalibrationError(f"{str(path)!r} has no rows for output(s) {unknown}")
        table = table[table[name_col].isin(list(outputs))]
    for col, allowed in (where or {}).items():
        if col not in table.columns:
            raise CalibrationError(f"{str(path)!r} has no column {col!r} (where=)")
        table = table[table[col].isin(list(allowed))]
    out = []
    for rec in table.to_dict("records"):
        cond = {
            c: (v.item() if isinstance(v, np.generic) else v)
            for c, v in ((c, rec[c]) for c in conditions)
        }
        out.append(
            Target(str(rec[name_col]), rec["value"], rec[u_col], cond, str(rec.get("status", "")))
        )
    if not out:
        raise CalibrationError(f"no targets selected from {str(path)!r}")
    return out


@dataclass
class Evaluation:
    """Model predictions for ``m`` parameter vectors at every target (one :func:`run_study`).

    Attributes: ``parameters`` (m, p) [parameter units]; ``predicted`` (m, n) [output units],
    NaN where the point failed; ``residuals`` (m, n) weighted residuals ``(y - value) / u``;
    ``jacobian`` (m, n, p) ``d y_i / d theta_j`` or ``None``; ``ok`` (m,) every target of the
    vector is finite; ``failures`` one dict per failed model point (vector, conditions,
    status, message); ``n_points`` model points in the batch; ``reused`` the batch was read
    from a finished result file; ``path`` that file (``None`` for a temporary one).
    """

    parameters: np.ndarray
    predicted: np.ndarray
    residuals: np.ndarray
    jacobian: np.ndarray | None
    ok: np.ndarray
    failures: list[dict]
    n_points: int
    reused: bool
    path: Path | None


class CalibrationProblem:
    """Tuned parameters, targets and the model that predicts them.

    Parameters
    ----------
    spec:
        The model, as for :func:`~seatwin.studies.run_study`.
    parameters:
        The tuned parameters (design columns of the model).
    targets:
        Reference measurements.  Every distinct ``conditions`` dict is one operating point.
    fixed:
        Design columns set at every point (e.g. other parameters, or a default ``amb.T`` [K]);
        a target's conditions override them.
    kind:
        Evaluation kind of the model for predictions (``"steady"``).

    Raises
    ------
    CalibrationError
        Unknown output or design column, duplicate parameter or target, a condition that is
        also a tuned parameter, targets with different condition columns.
    """

    def __init__(
        self,
        spec: ModelSpec | str,
        parameters: Sequence[TunedParameter],
        targets: Sequence[Target],
        fixed: Mapping[str, Any] | None = None,
        *,
        kind: str = "steady",
    ):
        self.spec = as_spec(spec)
        self.parameters = list(parameters)
        self.targets = list(targets)
        self.fixed = dict(fixed or {})
        self.kind = kind
        for p in self.parameters:
            if not isinstance(p, TunedParameter):
                raise CalibrationError(f"parameters must be TunedParameter, got {p!r}")
        for t in self.targets:
            if not isinstance(t, Target):
                raise CalibrationError(f"targets must be Target, got {t!r}")
        if not self.targets:
            raise CalibrationError("a calibration needs at least one target")
        self.names = [p.name for p in self.parameters]
        dup = sorted({n for n in self.names if self.names.count(n) > 1})
        if dup:
            raise CalibrationError(f"parameter(s) {dup} are listed more than once")
        self.lower = np.array([p.lower for p in self.parameters], dtype=float)
        self.upper = np.array([p.upper for p in self.parameters], dtype=float)
        self.units = {p.name: p.unit for p in self.parameters}
        self.values = np.array([t.value for t in self.targets])
        self.uncertainties = np.array([t.uncertainty for t in self.targets])

        ev = get_evaluator(self.spec)
        self.evaluator = ev
        outputs = list(ev.output_names)
        inputs = list(ev.input_names or [])
        for t in self.targets:
            if t.output not in outputs:
                raise CalibrationError(
                    f"target {t.label}: {t.output!r} is not an output of {self.spec.factory!r}"
                    f"{_close(t.output, outputs)}; its outputs are: {', '.join(outputs)}"
                )
        if inputs:
            for what, names in (
                ("tuned parameter", self.names),
                ("fixed column", list(self.fixed)),
                ("condition column", sorted({c for t in self.targets for c in t.conditions})),
            ):
                for n in names:
                    if n not in inputs:
                        raise CalibrationError(
                            f"{what} {n!r} is not a design column (input) of "
                            f"{self.spec.factory!r}{_close(n, inputs)}"
                        )
        clash = [n for n in self.names if n in self.fixed]
        if clash:
            raise CalibrationError(f"parameter(s) {clash} are both tuned and fixed")

        # operating points: distinct condition sets, fixed columns as defaults
        cond_cols: list[str] = []
        for t in self.targets:
            for c in t.conditions:
                if c in self.names:
                    raise CalibrationError(
                        f"target {t.label}: condition {c!r} is a tuned parameter"
                    )
                if c not in cond_cols:
                    cond_cols.append(c)
        self.conditions: list[dict] = []
        index: list[int] = []
        seen: dict[str, int] = {}
        for t in self.targets:
            missing = [c for c in cond_cols if c not in t.conditions and c not in self.fixed]
            if missing:
                raise CalibrationError(
                    f"target {t.label} gives no value for condition column(s) {missing} that "
                    "other targets set; give them in its conditions or in fixed"
                )
            point = {c: t.conditions.get(c, self.fixed.get(c)) for c in cond_cols}
            key = canonical_json(  # 75 and 75.0 are the same operating point
                {
                    c: float(v) if isinstance(v, int | float | np.number) else v
                    for c, v in point.items()
                }
            )
            if key not in seen:
                seen[key] = len(self.conditions)
                self.conditions.append(point)
            index.append(seen[key])
        self.target_point = np.array(index, dtype=int)
        labels = [(t.output, self.target_point[i]) for i, t in enumerate(self.targets)]
        for i, lab in enumerate(labels):
            if labels.index(lab) != i:
                raise CalibrationError(
                    f"target {self.targets[i].label} is given twice; combine the two "
                    "measurements into one value with its uncertainty"
                )
        self.outputs = list(dict.fromkeys(t.output for t in self.targets))
        self._sensitive: bool | None = None
        #: model points evaluated in this process by :meth:`offers_sensitivities` (the probe)
        self.probe_points = 0

    # ----------------------------------------------------------------------------------------

    @property
    def n_parameters(self) -> int:
        return len(self.parameters)

    @property
    def n_targets(self) -> int:
        return len(self.targets)

    def vector(self, values: Mapping[str, float] | Sequence[float] | None = None) -> np.ndarray:
        """Parameter vector from ``{name: value}`` (missing names: start values) or a sequence."""
        start = np.array([p.start for p in self.parameters], dtype=float)
        if values is None:
            return start
        if isinstance(values, Mapping):
            unknown = [k for k in values if k not in self.names]
            if unknown:
                raise CalibrationError(
                    f"{unknown} are not tuned parameters; these are: {', '.join(self.names)}"
                )
            x = np.array([float(values.get(n, s)) for n, s in zip(self.names, start, strict=True)])
        else:
            x = np.asarray(values, dtype=float).ravel()
            if len(x) != self.n_parameters:
                raise CalibrationError(
                    f"expected {self.n_parameters} parameter values ({', '.join(self.names)}), "
                    f"got {len(x)}"
                )
        for n, v, lo, hi in zip(self.names, x, self.lower, self.upper, strict=True):
            if not (lo <= v <= hi):
                raise CalibrationError(f"{n} = {v:g} is outside its bounds [{lo:g}, {hi:g}]")
        return x

    def to_dict(self) -> dict:
        """JSON-serialisable description (model, parameters, targets, fixed, kind)."""
        return {
            "model": self.spec.to_dict(),
            "parameters": [
                {
                    "name": p.name,
                    "lower": p.lower,
                    "upper": p.upper,
                    "initial": p.initial,
                    "unit": p.unit,
                }
                for p in self.parameters
            ],
            "targets": [
                {
                    "output": t.output,
                    "value": t.value,
                    "uncertainty": t.uncertainty,
                    "conditions": t.conditions,
                    "status": t.status,
                }
                for t in self.targets
            ],
            "fixed": self.fixed,
            "kind": self.kind,
        }

    def key(self, **settings) -> str:
        """Short hash of the problem and ``settings`` (names the result files of a run)."""
        text = canonical_json({"problem": self.to_dict(), "settings": settings})
        return hashlib.sha256(text.encode()).hexdigest()[:10]

    def design(self, X: np.ndarray) -> pd.DataFrame:
        """Design rows for parameter vectors ``X`` (m, p): vector ``i`` at operating point ``j``
        is point ``i * n_points + j`` with columns fixed, conditions, parameters."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        if X.shape[1] != self.n_parameters:
            raise CalibrationError(f"X must have {self.n_parameters} columns, got {X.shape}")
        m, k = len(X), len(self.conditions)
        base = pd.DataFrame([{**self.fixed, **c} for c in self.conditions])
        if base.shape[1] == 0:
            base = pd.DataFrame(index=range(k))
        rows = base.loc[np.tile(np.arange(k), m)].reset_index(drop=True)
        for j, n in enumerate(self.names):
            rows[n] = np.repeat(X[:, j], k)
        rows.index = pd.RangeIndex(m * k, name="point")
        return rows

    def offers_sensitivities(self) -> bool:
        """Whether the model returns ``d(OUT)/d(PARAM)`` columns for ``kind="sensitivity"``.

        Checks the evaluator's ``kinds`` and then evaluates one point (the start vector at the
        first operating point) in this process.
        """
        if self._sensitive is None:
            ev = self.evaluator
            kinds = getattr(ev, "kinds", None)
            ok = False
            if kinds is None or "sensitivity" in kinds:
                row = self.design(self.vector()[None]).iloc[:1]
                self.probe_points += 1
                try:
                    raw = ev.evaluate_chunk(row, "sensitivity", self.outputs, point_seeds(0, [0]))
                    need = [_derivative_name(o, n) for o in self.outputs for n in self.names]
                    ok = isinstance(raw, pd.DataFrame) and all(c in raw.columns for c in need)
                except Exception:
                    ok = False
            self._sensitive = ok
        return self._sensitive

    def evaluate(
        self,
        X: np.ndarray,
        *,
        sensitivities: bool = False,
        out: str | os.PathLike | None = None,
        label: str = "points",
        workers: int | None = 0,
        scheduler=None,
        chunk_size: int | None = None,
        progress: bool = False,
        require_success: bool = False,
    ) -> Evaluation:
        """Predict every target for the parameter vectors ``X`` (m, p) in one study.

        Parameters
        ----------
        X:
            Parameter vectors, one per row, in the order of :attr:`names`.
        sensitivities:
            Also return ``d y / d theta`` from the model's ``kind="sensitivity"`` columns.
        out:
            Directory for the result file ``<label>.parquet`` (a finished file with the same
            design is reused; a partial one resumes).  ``None``: a temporary directory.
        label:
            File name stem of the batch.
        workers, scheduler, chunk_size, progress:
            Passed to :func:`~seatwin.studies.run_study`.
        require_success:
            Raise :class:`CalibrationError` (naming the failed points and their messages) when
            no vector has every target evaluated.
        """
        X = np.atleast_2d(np.asarray(X, dtype=float))
        design = self.design(X)
        m, k, n, p = len(X), len(self.conditions), self.n_targets, self.n_parameters
        outputs = list(self.outputs)
        if sensitivities:
            spec = sensitivity_spec(self.spec, self.names)
            kind = "sensitivity"
            outputs += [_derivative_name(o, q) for o in self.outputs for q in self.names]
        else:
            spec, kind = self.spec, self.kind
        with tempfile.TemporaryDirectory(prefix="seatwin-calibration-") as tmp:
            directory = Path(out) if out is not None else Path(tmp)
            directory.mkdir(parents=True, exist_ok=True)
            path = directory / f"{label}.parquet"
            reused = path.exists()
            df, _ = run_study(
                spec,
                design,
                kind=kind,
                outputs=outputs,
                out=path,
                chunk_size=chunk_size,
                workers=None if scheduler is not None else workers,
                scheduler=scheduler,
                progress=progress,
            )
        df = df.loc[design.index]
        status = df["status"].to_numpy(dtype=object).reshape(m, k)
        message = df["message"].to_numpy(dtype=object).reshape(m, k)
        pred = np.empty((m, n))
        jac = np.empty((m, n, p)) if sensitivities else None
        for i, t in enumerate(self.targets):
            j = self.target_point[i]
            pred[:, i] = df[t.output].to_numpy(dtype=float).reshape(m, k)[:, j]
            if jac is not None:
                for q, name in enumerate(self.names):
                    col = df[_derivative_name(t.output, name)].to_numpy(dtype=float)
                    jac[:, i, q] = col.reshape(m, k)[:, j]
        bad_point = status != "converged"
        pred[bad_point[:, self.target_point]] = np.nan
        finite = np.isfinite(pred)
        if jac is not None:
            finite &= np.isfinite(jac).all(axis=2)
            jac[~finite] = np.nan
        pred[~finite] = np.nan
        failures = []
        for i in range(m):
            for j in range(k):
                tj = np.flatnonzero(self.target_point == j)
                if bad_point[i, j] or not finite[i, tj].all():
                    msg = message[i, j] if bad_point[i, j] else "non-finite output or derivative"
                    failures.append(
                        {
                            "vector": i,
                            "parameters": dict(zip(self.names, X[i].tolist(), strict=True)),
                            "conditions": self.conditions[j],
                            "status": str(status[i, j]) if bad_point[i, j] else "converged",
                            "message": str(msg),
                        }
                    )
        ok = finite.all(axis=1)
        if require_success and not ok.any():
            raise CalibrationError(_no_success_text(self.spec.factory, failures, m, k))
        resid = (pred - self.values) / self.uncertainties
        return Evaluation(
            parameters=X,
            predicted=pred,
            residuals=resid,
            jacobian=jac,
            ok=ok,
            failures=failures,
            n_points=m * k,
            reused=reused,
            path=path if out is not None else None,
        )

    def target_table(self, predicted: np.ndarray, role: str = "calibration") -> pd.DataFrame:
        """Per-target table: output, conditions, reference, uncertainty, predicted, error_pct
        ``= 100 (y - m) / m``, weighted_residual ``(y - m) / u``, status, role."""
        pred = np.asarray(predicted, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            err = 100.0 * (pred - self.values) / np.abs(self.values)
        return pd.DataFrame(
            {
                "output": [t.output for t in self.targets],
                "conditions": [_fmt_conditions(t.conditions) for t in self.targets],
                "reference": self.values,
                "uncertainty": self.uncertainties,
                "predicted": pred,
                "error_pct": err,
                "weighted_residual": (pred - self.values) / self.uncertainties,
                "status": [t.status for t in self.targets],
                "role": role,
            }
        )


def _no_success_text(factory: str, failures: list[dict], m: int, k: int, where="") -> str:
    """Message for a batch in which no parameter vector gave every target."""
    if len(failures) == m * k:
        head = (
            f"all {m * k} model points of {factory!r} failed{where} ({m} parameter vector(s) "
            f"x {k} operating point(s))"
        )
    else:
        head = (
            f"no parameter vector gave every target{where}: {len(failures)} of {m * k} model "
            f"points of {factory!r} failed"
        )
    return f"{head}: {_failure_text(failures)}"


def _failure_text(failures: list[dict], limit: int = 5) -> str:
    parts = []
    for f in failures[:limit]:
        pars = ", ".join(f"{k}={v:.6g}" for k, v in f["parameters"].items())
        parts.append(
            f"[{pars}] at {_fmt_conditions(f['conditions'])}: {f['status']}: {f['message']}"
        )
    more = f" (and {len(failures) - limit} more)" if len(failures) > limit else ""
    return "; ".join(parts) + more


# --------------------------------------------------------------------------------------------
# Sensitivity columns through the study runner
# --------------------------------------------------------------------------------------------


class SensitivityColumns:
    """Evaluator wrapper that offers ``d(OUT)/d(PARAM)`` columns as outputs to the study runner.

    The runner keeps only the outputs it is asked for, which must be ``output_names`` of the
    evaluator; this wrapper (built in every worker from its JSON spec) lists the derivative
    columns of the wrapped evaluator's ``kind="sensitivity"`` as outputs.

    Parameters
    ----------
    model:
        The wrapped model, as ``ModelSpec.to_dict()``.
    wrt:
        Parameter names (design columns) of the derivative columns.
    """

    kinds = ("sensitivity",)

    def __init__(self, model: dict, wrt: Sequence[str]):
        self.spec = ModelSpec(model["factory"], model.get("kwargs", {}), model.get("model_hash"))
        self.inner = get_evaluator(self.spec)
        self.wrt = list(wrt)
        self.input_names = list(self.inner.input_names)
        if getattr(self.inner, "required_inputs", None):
            self.required_inputs = list(self.inner.required_inputs)
        base = list(self.inner.output_names)
        self._derivs = {_derivative_name(o, p): o for o in base for p in self.wrt}
        self.output_names = base + list(self._derivs)
        inner_hash = getattr(self.inner, "model_hash", None)
        text = canonical_json(
            {
                "inner": self.spec.version_hash(None if inner_hash is None else str(inner_hash)),
                "wrt": self.wrt,
            }
        )
        self.model_hash = hashlib.sha256(text.encode()).hexdigest()[:16]

    def evaluate_chunk(self, inputs: pd.DataFrame, kind: str, outputs, seeds) -> pd.DataFrame:
        """Evaluate the wrapped model with ``kind="sensitivity"``; return the asked columns."""
        outputs = list(outputs)
        base = list(dict.fromkeys(self._derivs.get(o, o) for o in outputs))
        raw = self.inner.evaluate_chunk(inputs, "sensitivity", base, seeds)
        missing = [o for o in outputs if o not in raw.columns]
        if missing:
            raise EvaluatorContractError(
                f"evaluator of {self.spec.factory!r} returned no sensitivity column(s) "
                f"{missing[:4]} for kind='sensitivity'"
            )
        res = raw[[*outputs, "status"]].copy()
        res["message"] = raw["message"] if "message" in raw.columns else ""
        return res


def sensitivity_evaluator(model: dict, wrt: Sequence[str]) -> SensitivityColumns:
    """Study factory of :class:`SensitivityColumns` (``"seatwin.calibration:..."``)."""
    return SensitivityColumns(model, wrt)


def sensitivity_spec(spec: ModelSpec, wrt: Sequence[str]) -> ModelSpec:
    """The :class:`~seatwin.studies.ModelSpec` of ``spec`` wrapped by
    :class:`SensitivityColumns` for the parameters ``wrt``."""
    return ModelSpec(
        "seatwin.calibration:sensitivity_evaluator",
        {"model": spec.to_dict(), "wrt": list(wrt)},
    )


@contextmanager
def _executor(workers: int | None, scheduler):
    """One Dask cluster for all the batches of a calibration (workers keep the built model)."""
    if scheduler is not None or not workers:
        yield scheduler
        return
    if not isinstance(workers, int) or workers < 0:
        raise CalibrationError(f"workers must be an integer >= 0, got {workers!r}")
    from seatwin.studies.runner import local_cluster

    cluster, client = local_cluster(workers)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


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


def _result(problem, method, x, r, pred, **kw) -> CalibrationResult:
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
# Least squares
# --------------------------------------------------------------------------------------------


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

    t_start = time.monotonic()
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
    state = {"f": 0, "j": 0, "points": n_probe, "reused": 0}
    cache: dict[bytes, list] = {}  # z bytes -> [r, Jz or None]
    history: list[dict] = []

    with (
        tempfile.TemporaryDirectory(prefix="seatwin-lsq-") as tmp,
        _executor(workers, scheduler) as sched,
    ):
        directory = Path(out) if out is not None else Path(tmp)
        wk = None if sched is not None else 0

        def batch(Z: np.ndarray, sens: bool, label: str) -> Evaluation:
            ev = problem.evaluate(
                lb + np.atleast_2d(Z) * span,
                sensitivities=sens,
                out=directory,
                label=f"lsq-{tag}-{label}",
                workers=wk,
                scheduler=sched,
                chunk_size=chunk_size,
                progress=progress,
            )
            state["points"] += ev.n_points
            state["reused"] += ev.n_points if ev.reused else 0
            return ev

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
                    "n_evaluations": state["points"],
                    "sse": sse,
                    "parameters": dict(zip(problem.names, (lb + z * span).tolist(), strict=True)),
                    "failed": not bool(ev.ok[0]),
                }
            )
            _note(
                progress,
                f"least squares call {state['f']}: S = {sse:.6g}, {state['points']} model points",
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
                        "n_evaluations": state["points"],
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
    for n, zj in zip(problem.names, z, strict=True):
        if zj <= 1e-6 or zj >= 1.0 - 1e-6:
            side = "lower" if zj <= 0.5 else "upper"
            notes.append(
                f"{n} ended at its {side} bound; the optimum may lie outside the bounds and the "
                "uncertainty assumes an interior optimum"
            )
    if not res.success:
        notes.append(f"least squares did not converge: {res.message}")
    return _result(
        problem,
        "least_squares",
        theta,
        r,
        pred,
        uncertainties=fish["uncertainties"],
        covariance=fish["covariance"],
        correlation=fish["correlation"],
        n_evaluations=state["points"],
        n_reused=state["reused"],
        seconds=time.monotonic() - t_start,
        history=history,
        warnings=notes,
        jacobian=how,
        identifiability=fish["identifiability"],
        success=bool(res.success),
        message=str(res.message),
    )


# --------------------------------------------------------------------------------------------
# NSGA-III
# --------------------------------------------------------------------------------------------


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

    t_start = time.monotonic()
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
    state = {"gen": 0, "points": 0, "reused": 0, "best": math.inf, "failed": 0}
    cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}  # x bytes -> (r, y)
    history: list[dict] = []

    def objectives(r: np.ndarray, ok: np.ndarray) -> np.ndarray:
        sq = np.zeros((len(r), n_obj))
        np.add.at(sq.T, group_of, (r**2).T)
        f = np.sqrt(sq / counts)
        f[~ok] = FAILED_OBJECTIVE
        return f

    with (
        tempfile.TemporaryDirectory(prefix="seatwin-nsga3-") as tmp,
        _executor(workers, scheduler) as sched,
    ):
        directory = Path(out) if out is not None else Path(tmp)
        wk = None if sched is not None else 0

        def evaluate(X: np.ndarray) -> np.ndarray:
            if len(X) == 0:
                return np.zeros((0, n_obj))
            state["gen"] += 1
            ev = problem.evaluate(
                X,
                out=directory,
                label=f"nsga3-{tag}-g{state['gen']:04d}",
                workers=wk,
                scheduler=sched,
                chunk_size=chunk_size,
                progress=progress,
                require_success=state["gen"] == 1,
            )
            state["points"] += ev.n_points
            state["reused"] += ev.n_points if ev.reused else 0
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
                    "n_evaluations": state["points"],
                    "best_sse": float(sse.min()),
                    "best_sse_so_far": state["best"],
                    "n_failed": state["failed"],
                }
            )
            _note(
                progress,
                f"NSGA-III generation {algorithm.n_gen}/{n_gen}: best S of the population "
                f"{sse.min():.6g} (of all evaluated {state['best']:.6g}), {state['points']} "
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
                ev = problem.evaluate(
                    x[None],
                    out=directory,
                    label=f"nsga3-{tag}-extra",
                    workers=wk,
                    scheduler=sched,
                    chunk_size=chunk_size,
                )
                state["points"] += ev.n_points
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
    for n, x, lo, hi in zip(problem.names, X[best], lb, ub, strict=True):
        if (x - lo) <= 1e-6 * (hi - lo) or (hi - x) <= 1e-6 * (hi - lo):
            notes.append(f"{n} ended at a bound; the optimum may lie outside the bounds")
    return _result(
        problem,
        "nsga3",
        X[best],
        R[best],
        np.array(ys[best]),
        uncertainties=None,
        covariance=None,
        correlation=None,
        n_evaluations=state["points"],
        n_reused=state["reused"],
        seconds=time.monotonic() - t_start,
        history=history,
        warnings=notes,
        pareto=pareto,
        success=bool(np.isfinite(sse[best])),
        message=(
            f"{n_gen} generations of {pop_size}, {n_obj} objectives, {len(ref_dirs)} reference "
            f"directions; compromise = least weighted SSE of {len(X)} non-dominated solutions"
        ),
    )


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
