"""Non-regression between two saved assessments of a model (Phase 2 of the framework).

Jeon & Theotokatos (2024, Section 4.1, Fig. 3): a digital twin changes in Phase 2 by an
operating-envelope extension (2-A), a modification or replacement of sub-models (2-B) or an
addition of sub-models (2-C), and is assessed again.  :func:`non_regression` takes the two
assessments (``trust.json`` files of ``seatwin trust --json`` / ``--report``, read by
:func:`load_assessment`), applies the paper's rule on validation
(:func:`seatwin.trust.table.carry_over_validation`: "In cases where the DT version (Phase 1)
fulfils all steps criteria, the operating envelope extension option (Phase 2-A) does not
require repetition of the validation step") and lists what changed in every check
(:func:`seatwin.trust.table.compare_assessments`).

Non-regression verdict: ``"pass"`` when no check of the old assessment regressed (its verdict
moved down the order fail < not assessed < partial < pass) or disappeared; ``"fail"``
otherwise, with the checks named.  A validation that the rule requires but the new assessment
lacks shows as a regressed validation cell (pass -> not assessed, "validation required").

The change is inferred when not given (``change="auto"``): the same model (factory, keyword
arguments, the evaluator's model hash) is an envelope extension - only the study changed; any
difference is a modification (2-B).  An addition (2-C) cannot be told from a modification by
the files; give it explicitly (the rule is the same: validate again).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from ._util import CELL_VERDICTS, NOT_ASSESSED, frame_to_markdown
from .table_assessment import (
    _CHANGE_ALIASES,
    Assessment,
    carry_over_validation,
    compare_assessments,
)
from .table_model import CONDITIONS, STEPS, TRUSTWORTHY, Cell, TrustTable

__all__ = [
    "ASSESSMENT_SCHEMA",
    "CHANGES",
    "COMPARE_SCHEMA",
    "AssessmentFileError",
    "NonRegression",
    "assessment_from_json",
    "compare_files",
    "infer_change",
    "load_assessment",
    "non_regression",
]

#: ``schema`` of an assessment file (:meth:`seatwin.trust.assess.TrustAssessment.to_json_dict`).
ASSESSMENT_SCHEMA = "seatwin.trust.assessment/1"
#: ``schema`` of :meth:`NonRegression.to_json_dict`.
COMPARE_SCHEMA = "seatwin.trust.compare/1"
#: Canonical names of the Phase-2 changes.
CHANGES = ("envelope extension", "modification", "addition")

_HINT = "give a trust.json written by `seatwin trust MODEL --json` or `--report DIR`"
#: (section, key) of the JSON -> (Assessment field, columns every record needs)
_FRAMES = {
    ("validation", "percentage"): ("validation", ("output", "condition", "error_pct", "passed")),
    ("validation", "vv20"): ("vv20", ("output", "condition", "E", "verdict")),
    ("verification", "tradeoffs"): ("tradeoffs", ("input", "output", "rho", "verdict")),
    ("verification", "grid"): ("grid", ("quantity", "gci_fine")),
    ("verification", "conservation"): ("conservation", ("output", "max_abs", "passed")),
    ("robustness", "ratios"): ("ratios", ("input", "output", "ratio", "passed")),
    ("robustness", "sobol"): ("sobol", ("input", "ST")),
    ("robustness", "elasticities"): ("elasticities", ()),
}


class AssessmentFileError(ValueError):
    """A saved assessment is unreadable, malformed, or does not fit the other one.

    ``source`` is the file, ``field`` the JSON field at fault (dotted, ``[i]`` for records).
    """

    def __init__(self, source: str, field: str, message: str):
        self.source, self.field = source, field
        where = f"field {field!r}: " if field else ""
        super().__init__(f"{source}: {where}{message}")


def load_assessment(path: str | os.PathLike) -> tuple[Assessment, dict]:
    """Read a saved assessment: ``(Assessment, the JSON dict)``.

    Raises
    ------
    AssessmentFileError
        The file cannot be read, is not JSON, or a field is missing or malformed (the message
        names the file and the field).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise AssessmentFileError(str(p), "", f"cannot read: {exc}") from exc
    try:
        d = json.loads(text)
    except json.JSONDecodeError as exc:
        raise AssessmentFileError(
            str(p), "", f"not JSON ({exc.msg} at line {exc.lineno} column {exc.colno}); {_HINT}"
        ) from exc
    return assessment_from_json(d, str(p)), d


def assessment_from_json(d: Any, source: str = "<json>") -> Assessment:
    """Rebuild an :class:`~seatwin.trust.table.Assessment` from its JSON summary (checked)."""
    if not isinstance(d, dict):
        raise AssessmentFileError(source, "", f"expected a JSON object, got {_tname(d)}; {_HINT}")
    if "schema" in d and d["schema"] != ASSESSMENT_SCHEMA:
        raise AssessmentFileError(
            source, "schema", f"expected {ASSESSMENT_SCHEMA!r}, got {d['schema']!r}; {_HINT}"
        )
    table = _table(d, source)
    frames: dict[str, pd.DataFrame | None] = {}
    for (section, key), (attr, cols) in _FRAMES.items():
        sec = d.get(section)
        if sec is None:
            continue
        if not isinstance(sec, dict):
            raise AssessmentFileError(source, section, f"expected an object, got {_tname(sec)}")
        recs = sec.get(key)
        if recs is None:
            continue
        where = f"{section}.{key}"
        if not isinstance(recs, list):
            raise AssessmentFileError(
                source, where, f"expected a list of records, got {_tname(recs)}"
            )
        for i, r in enumerate(recs):
            if not isinstance(r, dict):
                raise AssessmentFileError(
                    source, f"{where}[{i}]", f"expected a record (object), got {_tname(r)}"
                )
            missing = [c for c in cols if c not in r]
            if missing:
                raise AssessmentFileError(
                    source, f"{where}[{i}]", f"missing {', '.join(missing)}; {_HINT}"
                )
        frames[attr] = pd.DataFrame(recs) if recs else None
    label = d.get("label", table.label)
    if not isinstance(label, str):
        raise AssessmentFileError(source, "label", f"expected a string, got {_tname(label)}")
    return Assessment(table=table, label=label, **frames)


def _tname(v: Any) -> str:
    return {dict: "an object", list: "a list", str: "a string", bool: "a boolean"}.get(
        type(v), "null" if v is None else f"a {type(v).__name__}"
    )


def _table(d: dict, source: str) -> TrustTable:
    recs = d.get("table")
    if recs is None:
        raise AssessmentFileError(source, "table", f"missing (the trust table); {_HINT}")
    if not isinstance(recs, list):
        raise AssessmentFileError(source, "table", f"expected a list of rows, got {_tname(recs)}")
    cells: dict[tuple[str, str], Cell] = {}
    seen = set()
    for i, r in enumerate(recs):
        where = f"table[{i}]"
        if not isinstance(r, dict):
            raise AssessmentFileError(source, where, f"expected a row (object), got {_tname(r)}")
        step = r.get("step")
        if step not in STEPS:
            raise AssessmentFileError(
                source, f"{where}.step", f"expected one of {', '.join(STEPS)}, got {step!r}"
            )
        if step in seen:
            raise AssessmentFileError(source, f"{where}.step", f"{step!r} appears twice")
        seen.add(step)
        for c in CONDITIONS:
            v = r.get(c)
            if v not in CELL_VERDICTS:
                raise AssessmentFileError(
                    source,
                    f"{where}.{c}",
                    f"expected one of {', '.join(repr(x) for x in CELL_VERDICTS)}, got {v!r}",
                )
            reason = r.get(f"{c}_reason", "")
            if not isinstance(reason, str):
                raise AssessmentFileError(
                    source, f"{where}.{c}_reason", f"expected a string, got {_tname(reason)}"
                )
            carried = r.get(f"{c}_carried_over", False)
            if not isinstance(carried, bool):
                raise AssessmentFileError(
                    source, f"{where}.{c}_carried_over", f"expected true/false, got {carried!r}"
                )
            cells[(step, c)] = Cell(v, reason, carried_over=carried)
    absent = [s for s in STEPS if s not in seen]
    if absent:
        raise AssessmentFileError(source, "table", f"no row for {', '.join(absent)}; {_HINT}")
    return TrustTable(cells=cells, label=str(d.get("label", "")))


# --------------------------------------------------------------------------------------------
# The change between the versions
def _flat(obj: Any, prefix: str = "") -> dict[str, Any]:
    """``{"a.b": leaf}`` of nested tables (an empty table adds nothing: same as absent)."""
    if isinstance(obj, Mapping):
        out: dict[str, Any] = {}
        for k, v in obj.items():
            out.update(_flat(v, f"{prefix}.{k}" if prefix else str(k)))
        return out
    return {prefix: obj}


def infer_change(old: Mapping[str, Any], new: Mapping[str, Any]) -> tuple[str, str]:
    """``(change, reason)`` from the ``model`` fields of two assessment JSON dicts.

    Same factory, keyword arguments, ``model_hash`` and ``evaluator_model_hash``: an envelope
    extension (only the study changed); otherwise a modification, the reason listing what
    differs.  A field missing on both sides is not a difference; missing on one side is.
    """
    om, nm = old.get("model"), new.get("model")
    if not isinstance(om, Mapping) or not isinstance(nm, Mapping):
        return "modification", (
            "the files do not both describe their model (field 'model'), so the change cannot be "
            "shown to be an envelope extension; validation is required"
        )
    diffs = []
    fo, fn = _flat(om), _flat(nm)
    for k in dict.fromkeys([*fo, *fn]):
        a, b = fo.get(k, "<absent>"), fn.get(k, "<absent>")
        if a != b:
            if k == "evaluator_model_hash":
                diffs.append("the model's equations differ (evaluator_model_hash)")
            else:
                diffs.append(f"model.{k}: {a!r} -> {b!r}")
    if not diffs:
        return "envelope extension", (
            "same model (factory, keyword arguments and model hashes); only the study changed"
        )
    return "modification", "; ".join(diffs) + (
        " (an addition of sub-models (2-C) cannot be told apart: pass change='addition')"
    )


def _canonical_change(change: str) -> str:
    kind = _CHANGE_ALIASES.get(str(change).strip().lower())
    if kind is None:
        raise ValueError(
            f"unknown change {change!r}; expected 'auto', 'extension' (2-A), 'modification' "
            "(2-B) or 'addition' (2-C)"
        )
    return kind


# --------------------------------------------------------------------------------------------
# The comparison
@dataclass(frozen=True)
class NonRegression:
    """Result of :func:`non_regression` (see the module docstring for the rule)."""

    old_file: str
    new_file: str
    old_label: str
    new_label: str
    change: str
    change_inferred: bool
    change_reason: str
    validation_required: bool
    validation_rule: str
    old_table: TrustTable
    new_table: TrustTable
    table: TrustTable
    checks: pd.DataFrame
    verdict: str
    reason: str
    old_study: Mapping[str, Any]
    new_study: Mapping[str, Any]

    @property
    def counts(self) -> dict[str, int]:
        """Number of checks per ``change`` class."""
        return {str(k): int(v) for k, v in self.checks["change"].value_counts().items()}

    def table_changes(self) -> pd.DataFrame:
        """One row per trust-table cell and the overall verdict: old, new (after the rule)."""
        c = self.checks[self.checks["check"].isin(["cell", "verdict"])]
        rows = []
        for r in c.itertuples():
            reason = ""
            if r.check == "cell":
                reason = self.table.cell(r.step, r.key).reason
            rows.append(
                {
                    "step": r.step,
                    "condition": r.key or "overall",
                    "old": r.old_verdict,
                    "new": r.new_verdict,
                    "change": r.change,
                    "new_reason": reason,
                }
            )
        return pd.DataFrame(rows)

    def to_json_dict(self) -> dict[str, Any]:
        """JSON-safe result (schema :data:`COMPARE_SCHEMA`, keys documented in docs/trust.md)."""
        checks = json.loads(self.checks.to_json(orient="records", double_precision=15))
        carried = [c for c in CONDITIONS if self.table.cell("Validation", c).carried_over]
        return {
            "schema": COMPARE_SCHEMA,
            "old": {
                "file": self.old_file,
                "label": self.old_label,
                "study": dict(self.old_study),
                "verdict": self.old_table.verdict(),
            },
            "new": {
                "file": self.new_file,
                "label": self.new_label,
                "study": dict(self.new_study),
                "verdict": self.new_table.verdict(),
                "verdict_after_rule": self.table.verdict(),
            },
            "change": self.change,
            "change_inferred": self.change_inferred,
            "change_reason": self.change_reason,
            "validation": {
                "required": self.validation_required,
                "rule": self.validation_rule,
                "carried_over": carried,
            },
            "verdict": self.verdict,
            "reason": self.reason,
            "counts": self.counts,
            "table": self.table_changes().to_dict(orient="records"),
            "checks": checks,
        }

    def to_markdown(self, all_checks: bool = False) -> str:
        """Text report: the change, the rule, the verdict, the trust table, changed checks."""
        how = "inferred" if self.change_inferred else "given"
        lines = [
            f"# Non-regression: {self.old_label} ({self.old_file}) -> {self.new_label} "
            f"({self.new_file})\n",
            f"Change: **{self.change}** ({how}: {self.change_reason})\n",
            f"Validation: {self.validation_rule}\n",
            f"**Non-regression: {self.verdict}** — {self.reason}\n",
            f"Trust verdict: {self.old_table.verdict()} -> {self.table.verdict()}\n",
            "## Trust table\n",
            frame_to_markdown(self.table_changes()),
        ]
        rest = self.checks[~self.checks["check"].isin(["cell", "verdict"])]
        shown = rest if all_checks else rest[rest["change"] != "unchanged"]
        cols = [
            "step",
            "check",
            "key",
            "metric",
            "old",
            "new",
            "delta",
            "old_verdict",
            "new_verdict",
            "change",
        ]
        what = "every check" if all_checks else "checks that changed"
        lines.append(f"\n## {what.capitalize()} ({len(shown)} of {len(rest)})\n")
        if len(shown):
            lines.append(frame_to_markdown(shown[cols], floatfmt=".6g"))
        else:
            lines.append("(none)\n")
        counts = ", ".join(f"{k} {v}" for k, v in self.counts.items())
        lines.append(f"\nAll checks: {counts}\n")
        return "\n".join(lines)


def non_regression(
    old: Assessment,
    new: Assessment,
    change: str = "auto",
    *,
    old_json: Mapping[str, Any] | None = None,
    new_json: Mapping[str, Any] | None = None,
    old_file: str = "old",
    new_file: str = "new",
    same_study: bool = True,
) -> NonRegression:
    """Compare two assessments of one model after a Phase-2 change and apply the rule.

    Parameters
    ----------
    old, new:
        The assessment of the previous version and of the changed one.
    change:
        ``"auto"`` (inferred from the ``model`` fields of ``old_json``/``new_json``, see
        :func:`infer_change`), ``"extension"``/``"2-A"``, ``"modification"``/``"2-B"`` or
        ``"addition"``/``"2-C"``.
    old_json, new_json:
        The JSON dicts of the two assessments (their ``model`` and ``study`` fields).
    old_file, new_file:
        Names shown in the report and in errors.
    same_study:
        Require the same ``study.name`` in both files (two versions of one study).

    Raises
    ------
    AssessmentFileError
        ``same_study`` and the study names differ (naming both files and the field).
    ValueError
        Unknown ``change``.
    """
    oj, nj = dict(old_json or {}), dict(new_json or {})
    os_, ns_ = dict(oj.get("study") or {}), dict(nj.get("study") or {})
    if same_study and os_.get("name") != ns_.get("name"):
        raise AssessmentFileError(
            new_file,
            "study.name",
            f"{ns_.get('name')!r} differs from {os_.get('name')!r} in {old_file}: these assess "
            "different studies, not two versions of one; compare them anyway with "
            "same_study=False (--any-study)",
        )
    if str(change).strip().lower() == "auto":
        kind, why = infer_change(oj, nj)
        inferred = True
    else:
        kind, why, inferred = _canonical_change(change), "as given", False
    table = carry_over_validation(old.table, new.table, kind)
    fully = old.table.verdict() == TRUSTWORTHY
    required = not (kind == "envelope extension" and fully)
    new_val = new.table.cell("Validation", "environment")
    if not required:
        rule = (
            f"envelope extension (Phase 2-A) of the fully assured {old_file}: validation need "
            "not be repeated (Jeon & Theotokatos 2024, Sec. 4.1); "
            + (
                "the new assessment repeated it anyway"
                if new_val.verdict != NOT_ASSESSED
                else "its validation cells are carried over"
            )
        )
    else:
        why_req = (
            f"{old_file} was not fully assured ({old.table.verdict()})"
            if kind == "envelope extension"
            else f"sub-model {kind} (Phase 2-{'B' if kind == 'modification' else 'C'}) needs "
            "re-calibration and new validation"
        )
        have = (
            f"the new assessment validates: {new_val.verdict}"
            if new_val.verdict != NOT_ASSESSED
            else "the new assessment has no validation"
        )
        rule = f"required ({why_req}, Jeon & Theotokatos 2024, Sec. 4.1); {have}"
    # validation carried over: its rows are the old ones (shown as "carried over" below)
    carried = any(table.cell("Validation", c).carried_over for c in CONDITIONS)
    with_rule = Assessment(
        table=table,
        label=new.label,
        validation=old.validation if carried else new.validation,
        vv20=old.vv20 if carried else new.vv20,
        tradeoffs=new.tradeoffs,
        ratios=new.ratios,
        sobol=new.sobol,
        grid=new.grid,
        elasticities=new.elasticities,
        conservation=new.conservation,
    )
    checks = compare_assessments(old, with_rule)
    if carried:
        rows = (checks["step"] == "Validation") & (checks["check"] != "cell")
        checks.loc[rows & (checks["change"] == "unchanged"), "change"] = "carried over"
    bad = checks[checks["change"].isin(["regressed", "removed"])]
    if len(bad):
        verdict = "fail"
        items = [
            f"{r.step} {r.check} {r.key}".strip()
            + (
                f" ({r.old_verdict} -> {r.new_verdict})"
                if r.change == "regressed"
                else " (removed)"
            )
            for r in bad.itertuples()
        ]
        shown = "; ".join(items[:8]) + (f"; ... {len(items) - 8} more" if len(items) > 8 else "")
        reason = f"{len(bad)} check(s) regressed or missing: {shown}"
    else:
        verdict = "pass"
        n_imp = int((checks["change"] == "improved").sum())
        n_chg = int((checks["change"] == "changed").sum())
        reason = (
            f"no check regressed ({n_imp} improved, {n_chg} changed value with the same verdict)"
        )
    return NonRegression(
        old_file=old_file,
        new_file=new_file,
        old_label=old.label or old.table.label or old_file,
        new_label=new.label or new.table.label or new_file,
        change=kind,
        change_inferred=inferred,
        change_reason=why,
        validation_required=required,
        validation_rule=rule,
        old_table=old.table,
        new_table=new.table,
        table=table,
        checks=checks,
        verdict=verdict,
        reason=reason,
        old_study=os_,
        new_study=ns_,
    )


def compare_files(
    old: str | os.PathLike,
    new: str | os.PathLike,
    change: str = "auto",
    same_study: bool = True,
) -> NonRegression:
    """:func:`non_regression` of two ``trust.json`` files."""
    oa, oj = load_assessment(old)
    na, nj = load_assessment(new)
    return non_regression(
        oa,
        na,
        change,
        old_json=oj,
        new_json=nj,
        old_file=str(old),
        new_file=str(new),
        same_study=same_study,
    )
