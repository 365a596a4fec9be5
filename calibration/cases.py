"""Calibration cases as data files: which parameters to tune, within which bounds, against which
reference measurements.

A case file (TOML; reading it runs nothing) describes one or more named cases of one model::

    schema = "seatwin.calibration.cases/1"
    targets = "shop_trial.csv"      # reference table beside this file (format of read_targets)
    conditions = ["load_pct"]       # its operating-condition columns

    [cases.table4]
    description = "turbine scale factors at 75 % load"
    outputs = ["TC_RPM", "Exh_T"]   # reference outputs used as targets
    where = { load_pct = [75] }     # rows selected by condition

    [[cases.table4.parameters]]
    name = "turb.flow_scale"        # design column of the model
    lower = 0.25                    # bounds in the parameter's (SI) unit
    upper = 0.49
    unit = "1"

:meth:`CalibrationCase.problem` makes the :class:`~seatwin.calibration.problem.CalibrationProblem`
of a case for a model (a :class:`~seatwin.assembly.evaluation.ModelSpec`) and a start: each
tuned parameter starts at its current value when that lies strictly inside the bounds, else at
the middle of the bounds.
"""

from __future__ import annotations

import difflib
import math
import os
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from seatwin.assembly.evaluation import ModelSpec

from .problem import CalibrationError, CalibrationProblem, TunedParameter, read_targets

__all__ = ["SCHEMA", "CalibrationCase", "read_calibration_cases"]

#: schema name of a case file
SCHEMA = "seatwin.calibration.cases/1"

_TOP_KEYS = {"schema", "targets", "conditions", "cases"}
_CASE_KEYS = {"description", "outputs", "where", "parameters"}
_PARAM_KEYS = {"name", "lower", "upper", "unit"}


@dataclass(frozen=True)
class CalibrationCase:
    """One named case of a case file.

    Attributes: ``name``; ``description``; ``parameters`` (name, lower, upper, unit) of each
    tuned parameter; ``targets`` the reference file; ``conditions`` its condition columns;
    ``outputs`` the outputs used as targets; ``where`` the reference rows selected by
    condition (``{column: [values]}``).
    """

    name: str
    description: str
    parameters: tuple[tuple[str, float, float, str], ...]
    targets: Path
    conditions: tuple[str, ...]
    outputs: tuple[str, ...]
    where: Mapping[str, tuple] = field(default_factory=dict)

    def problem(
        self,
        model: ModelSpec,
        start: Mapping[str, float] | None = None,
        where: Mapping[str, Sequence] | None = None,
        outputs: Sequence[str] | None = None,
    ) -> CalibrationProblem:
        """The calibration problem of this case for ``model``.

        Parameters
        ----------
        model:
            The model to evaluate (its evaluator takes the tuned parameters as design columns).
        start:
            Current parameter values by name; a value strictly inside the bounds is the start,
            otherwise the middle of the bounds is.
        where:
            Replaces the case's selection of reference rows for the listed condition columns
            (e.g. other loads ``{"load_pct": [100, 50]}``).
        outputs:
            Replaces the case's outputs.
        """
        start = dict(start or {})
        tuned = []
        for name, lower, upper, unit in self.parameters:
            value = start.get(name)
            inside = value is not None and lower < value < upper
            tuned.append(
                TunedParameter(name, lower, upper, initial=value if inside else None, unit=unit)
            )
        selection = {k: list(v) for k, v in self.where.items()}
        selection.update({k: [float(x) for x in v] for k, v in (where or {}).items()})
        targets = read_targets(
            self.targets,
            conditions=self.conditions,
            outputs=tuple(outputs or self.outputs),
            where=selection,
        )
        return CalibrationProblem(model, tuned, targets)


def _fail(path: Path, where: str, text: str) -> CalibrationError:
    return CalibrationError(f"{path}: {where}: {text}")


def _unknown(path: Path, where: str, keys, allowed: set[str]) -> None:
    extra = sorted(set(keys) - allowed)
    if extra:
        hints = [difflib.get_close_matches(k, sorted(allowed), n=1) for k in extra]
        said = ", ".join(
            f"{k!r}" + (f" (did you mean {h[0]!r}?)" if h else "")
            for k, h in zip(extra, hints, strict=True)
        )
        raise _fail(path, where, f"unknown key(s) {said}; known: {', '.join(sorted(allowed))}")


def _strings(path: Path, where: str, value, what: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise _fail(path, where, f"{what} must be a non-empty list of names, got {value!r}")
    return tuple(value)


def _parameter(path: Path, where: str, item) -> tuple[str, float, float, str]:
    if not isinstance(item, Mapping):
        raise _fail(
            path, where, f"each parameter is a table (name, lower, upper, unit), got {item!r}"
        )
    _unknown(path, where, item, _PARAM_KEYS)
    missing = [k for k in ("name", "lower", "upper") if k not in item]
    if missing:
        raise _fail(path, where, f"missing {', '.join(missing)}")
    name = item["name"]
    if not isinstance(name, str) or not name:
        raise _fail(path, where, f"name must be a text, got {name!r}")
    bounds = []
    for key in ("lower", "upper"):
        v = item[key]
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise _fail(path, f"{where} {name}", f"{key} must be a finite number, got {v!r}")
        bounds.append(float(v))
    if bounds[0] >= bounds[1]:
        raise _fail(
            path, f"{where} {name}", f"lower {bounds[0]:g} must be below upper {bounds[1]:g}"
        )
    unit = item.get("unit", "")
    if not isinstance(unit, str):
        raise _fail(path, f"{where} {name}", f"unit must be a text, got {unit!r}")
    return name, bounds[0], bounds[1], unit


def read_calibration_cases(path: str | os.PathLike) -> dict[str, CalibrationCase]:
    """The cases of a case file, by name (see the module docstring for the format).

    Raises
    ------
    CalibrationError
        The file is missing, not TOML, or malformed; the message names the file, the case and
        the key.
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as exc:
        raise CalibrationError(f"cannot read calibration cases {path}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise CalibrationError(f"{path}: not valid TOML: {exc}") from None
    _unknown(path, "top level", data, _TOP_KEYS)
    if data.get("schema") != SCHEMA:
        raise _fail(path, "schema", f"expected {SCHEMA!r}, got {data.get('schema')!r}")
    if not isinstance(data.get("targets"), str):
        raise _fail(path, "targets", "give the reference table's file name (beside this file)")
    targets = (path.parent / data["targets"]).resolve()
    conditions = _strings(path, "conditions", data.get("conditions", ["load_pct"]), "conditions")
    cases = data.get("cases")
    if not isinstance(cases, Mapping) or not cases:
        raise _fail(path, "cases", "no [cases.NAME] table")
    out = {}
    for name, case in cases.items():
        where = f"case {name!r}"
        if not isinstance(case, Mapping):
            raise _fail(path, where, "must be a table")
        _unknown(path, where, case, _CASE_KEYS)
        params = case.get("parameters")
        if not isinstance(params, list) or not params:
            raise _fail(path, where, "no [[cases.NAME.parameters]]")
        parsed = tuple(
            _parameter(path, f"{where} parameter {k + 1}", p) for k, p in enumerate(params)
        )
        names = [p[0] for p in parsed]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise _fail(path, where, f"parameter(s) {twice} given twice")
        selection = case.get("where", {})
        if not isinstance(selection, Mapping):
            raise _fail(path, where, f"where must be a table of lists, got {selection!r}")
        for col, values in selection.items():
            if col not in conditions:
                raise _fail(
                    path, f"{where} where", f"{col!r} is not a condition {list(conditions)}"
                )
            if not isinstance(values, list) or not values:
                raise _fail(path, f"{where} where", f"{col} must be a non-empty list")
        out[name] = CalibrationCase(
            name=name,
            description=str(case.get("description", "")),
            parameters=parsed,
            targets=targets,
            conditions=conditions,
            outputs=_strings(path, f"{where} outputs", case.get("outputs"), "outputs"),
            where={c: tuple(v) for c, v in selection.items()},
        )
    return out
