"""The operating points the steps evaluate: reference data and the points of conditions.

:func:`_reference_frame` is the reference data of the validation step (the study's
``[[reference]]`` rows, or a DataFrame or CSV file replacing them, checked);
:func:`_reference_points` and :func:`_points` give the model's inputs at each condition: the
inputs' ``nominal`` values, then the ``fixed`` values of the study's validation case
(:func:`_base_point`), then the values the condition sets.  :func:`_num_key` compares condition
labels as numbers where they are numbers.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .assess_run import AssessError
from .spec_types import StudySpec
from .validation import REFERENCE_STATUSES

__all__: list[str] = []


def _num_key(c: Any) -> tuple:
    if isinstance(c, int | float | np.integer | np.floating) and not isinstance(c, bool):
        return ("num", float(c))
    try:
        return ("num", float(str(c)))
    except ValueError:
        return ("str", str(c))


def _reference_frame(spec: StudySpec, override: Any) -> pd.DataFrame:
    if override is None:
        return spec.reference_frame()
    if isinstance(override, str | os.PathLike):
        p = Path(override)
        try:
            ref = pd.read_csv(p)
        except (OSError, ValueError) as exc:
            raise AssessError(f"cannot read reference data {str(p)!r}: {exc}") from exc
        where = str(p)
    elif isinstance(override, pd.DataFrame):
        ref, where = override.copy(), "reference_override"
    else:
        raise AssessError(
            f"reference_override must be a DataFrame or a CSV path, got {type(override).__name__}"
        )
    missing = [c for c in ("output", "condition", "value", "status") if c not in ref.columns]
    if missing:
        raise AssessError(
            f"{where}: missing column(s) {missing}; expected output, condition, value, status "
            "and optionally u_meas, source"
        )
    bad = sorted(set(ref["output"]) - set(spec.outputs))
    if bad:
        raise AssessError(f"{where}: output(s) {bad} are not outputs of the study")
    bad = sorted(set(ref["status"]) - set(REFERENCE_STATUSES))
    if bad:
        raise AssessError(f"{where}: status {bad} not one of {list(REFERENCE_STATUSES)}")
    if "u_meas" not in ref.columns:
        ref["u_meas"] = np.nan
    ref["unit"] = [spec.outputs[o].unit for o in ref["output"]]
    if "source" not in ref.columns:
        ref["source"] = where
    cols = ["output", "condition", "value", "u_meas", "status", "unit", "source"]
    return ref[cols].reset_index(drop=True)


def _base_point(spec: StudySpec) -> dict[str, float]:
    """Nominal inputs, then the ``fixed`` values of the study's single validation case."""
    base = {n: i.nominal for n, i in spec.inputs.items() if i.nominal is not None}
    val_cases = [c for c in spec.cases.values() if c.kind == "validation"]
    if len(val_cases) == 1:
        base.update(val_cases[0].fixed)
    return base


def _reference_points(spec: StudySpec, ref: pd.DataFrame) -> pd.DataFrame:
    """Operating points of the reference conditions: ``condition`` + input columns.

    Inputs take their ``nominal`` values, then the ``fixed`` values of the study's validation
    case (when there is exactly one), then the values the condition sets.
    """
    base = _base_point(spec)
    known = {_num_key(r.condition): dict(r.at) for r in spec.reference}
    recs = []
    for cond in dict.fromkeys(ref["condition"].tolist()):
        key = _num_key(cond)
        if key in known:
            at = known[key]
        elif key[0] == "num" and spec.condition_input is not None:
            at = {spec.condition_input: key[1]}
        elif key[0] == "str" and "=" in key[1]:
            at = {}
            for part in key[1].split(","):
                n, _, v = part.partition("=")
                n = n.strip()
                if n not in spec.inputs:
                    raise AssessError(f"reference condition {cond!r}: {n!r} is not a study input")
                try:
                    at[n] = float(v)
                except ValueError:
                    raise AssessError(f"reference condition {cond!r}: {v!r} is no number") from None
        else:
            raise AssessError(
                f"reference condition {cond!r}: cannot tell the operating point (give a number "
                "for study.condition_input or 'input=value,...')"
            )
        recs.append({"condition": cond, **base, **at})
    return pd.DataFrame(recs)


def _points(spec: StudySpec, conditions: Sequence[tuple[Any, Mapping[str, float]]]):
    """Operating points of ``(label, {input: value})`` conditions (see :func:`_base_point`)."""
    base = _base_point(spec)
    return pd.DataFrame([{"condition": label, **base, **at} for label, at in conditions])
