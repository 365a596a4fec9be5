"""The calibration problem: tuned parameters with bounds, reference targets with their
uncertainties, and the batched evaluation of the model at parameter vectors (one
:func:`~seatwin.studies.run_study` per batch). The algorithms are :mod:`.least_squares` and
:mod:`.nsga3`, their result :mod:`.result`; the overview and equations are in the package
docstring and ``docs/calibration.md``.
"""

from __future__ import annotations

import difflib
import hashlib
import math
import os
import sys
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from seatwin.assembly.evaluation import canonical_json
from seatwin.studies import (
    EvaluatorContractError,
    ModelSpec,
    as_spec,
    get_evaluator,
    point_seeds,
    run_study,
)

__all__ = [
    "CalibrationError",
    "CalibrationProblem",
    "Evaluation",
    "IdentifiabilityWarning",
    "SensitivityColumns",
    "Target",
    "TunedParameter",
    "read_targets",
    "sensitivity_evaluator",
    "sensitivity_spec",
]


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
