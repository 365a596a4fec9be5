"""The trust table (Tables 5 and 15), the validated envelope, non-regression, reports and plots.

The trust table of Jeon & Theotokatos (2024, Section 5.4.4, Table 5) has one row per step
(Validation, Verification, Robustness) and one column per condition (Environment, Anomaly);
every cell is ``"pass"``, ``"fail"``, ``"partial"`` or ``"not assessed"``, here always with the
reason.  Validation under anomaly conditions is blank in the paper (no measured data with
faults): that cell is *not required* by default.

Overall verdict (:meth:`TrustTable.verdict`), over the required cells and any other assessed
cell:

* ``"trustworthy"`` - every such cell passes (paper Section 4.1: "Completing these three steps
  assures the DT's trustworthiness for the considered operating envelope");
* ``"not trustworthy"`` - any cell fails (a step whose criterion is met by no parameter under
  a condition calls for re-calibration or redesign, Section 4.1), or nothing is assessed;
* ``"partial"`` - otherwise: some cell is partial or not assessed ("partial assurance of the
  trustworthiness should be indicated", Section 4.1).

:meth:`TrustTable.condition_verdicts` gives the same rule per column, so a model trustworthy
under environment variations but not under anomalies says so.

Non-regression (Phase 2 of the framework): :func:`compare_assessments` lists what changed in
every check between two :class:`Assessment` objects, and :func:`carry_over_validation` applies
the paper's rule "In cases where the DT version (Phase 1) fulfils all steps criteria, the
operating envelope extension option (Phase 2-A) does not require repetition of the validation
step (Phase 3-A)" - the validation cells are carried over and marked so; after a modification
(2-B) or addition (2-C) of sub-models, or from a version that was not fully assured, validation
must be repeated.
"""

from __future__ import annotations

import html
import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ._util import (
    CELL_VERDICTS,
    FAIL,
    NOT_ASSESSED,
    PARTIAL,
    PASS,
    frame_to_html,
    frame_to_markdown,
)
from .robustness import ratio_table, robustness_verdict
from .tradeoffs import tradeoff_table, tradeoff_verdict
from .validation import table10, validation_verdict

__all__ = [
    "CONDITIONS",
    "CRITERIA",
    "STEPS",
    "Assessment",
    "Cell",
    "TrustTable",
    "build_trust_table",
    "carry_over_validation",
    "compare_assessments",
    "envelope_status",
    "plot_histograms",
    "plot_spearman",
    "plot_validation",
    "write_report",
]

STEPS = ("Validation", "Verification", "Robustness")
CONDITIONS = ("environment", "anomaly")
CRITERIA = {
    "Validation": "Acceptable Errors",
    "Verification": "Trade-off Soundness",
    "Robustness": "Uncertainty Ratio",
}
#: Cells required for an overall verdict (Table 5: validation only under environment conditions).
DEFAULT_REQUIRED = frozenset(
    {(s, c) for s in STEPS for c in CONDITIONS} - {("Validation", "anomaly")}
)
TRUSTWORTHY, PARTIAL_TRUST, NOT_TRUSTWORTHY = "trustworthy", "partial", "not trustworthy"

_CHANGE_ALIASES = {
    "envelope extension": "envelope extension",
    "envelope_extension": "envelope extension",
    "extension": "envelope extension",
    "2-a": "envelope extension",
    "modification": "modification",
    "replacement": "modification",
    "2-b": "modification",
    "addition": "addition",
    "2-c": "addition",
}


# --------------------------------------------------------------------------------------------
# Cells and the table
@dataclass(frozen=True)
class Cell:
    """One trust-table cell: ``verdict`` (pass/fail/partial/not assessed) and its ``reason``.

    ``carried_over`` marks a verdict taken from a previous version (envelope-extension rule);
    ``source`` names that version.
    """

    verdict: str = NOT_ASSESSED
    reason: str = ""
    carried_over: bool = False
    source: str = ""

    def __post_init__(self) -> None:
        if self.verdict not in CELL_VERDICTS:
            raise ValueError(f"cell verdict must be one of {CELL_VERDICTS}, got {self.verdict!r}")

    @property
    def display(self) -> str:
        """Text shown in the table (``Pass``, ``Partial``...; ``(carried over)`` appended)."""
        txt = self.verdict.capitalize() if self.verdict != NOT_ASSESSED else "Not assessed"
        return txt + (" (carried over)" if self.carried_over else "")


def _overall(cells: Sequence[Cell]) -> str:
    if not cells:
        return NOT_TRUSTWORTHY
    v = [c.verdict for c in cells]
    if FAIL in v:
        return NOT_TRUSTWORTHY
    if all(x == PASS for x in v):
        return TRUSTWORTHY
    if all(x == NOT_ASSESSED for x in v):
        return NOT_TRUSTWORTHY
    return PARTIAL_TRUST


@dataclass(frozen=True)
class TrustTable:
    """Tables 5/15: cells keyed by ``(step, condition)``.

    Parameters
    ----------
    cells:
        ``{(step, condition): Cell}``; missing cells are "not assessed".
    label:
        Model version / assessment label.
    required:
        Cells that must be assessed (default :data:`DEFAULT_REQUIRED`).
    envelope:
        Optional result of :func:`envelope_status` (which case lies inside the validated
        envelope).
    notes:
        Free text lines shown under the table.
    """

    cells: Mapping[tuple[str, str], Cell] = field(default_factory=dict)
    label: str = ""
    required: frozenset = DEFAULT_REQUIRED
    envelope: pd.DataFrame | None = None
    notes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for s, c in self.cells:
            if s not in STEPS or c not in CONDITIONS:
                raise ValueError(
                    f"unknown cell ({s!r}, {c!r}); steps {STEPS}, conditions {CONDITIONS}"
                )

    def cell(self, step: str, condition: str) -> Cell:
        """The cell, or a "not assessed" one."""
        c = self.cells.get((step, condition))
        if c is not None:
            return c
        if (step, condition) in self.required:
            return Cell(NOT_ASSESSED, "not assessed")
        return Cell(NOT_ASSESSED, "not required (Table 5)")

    def _counted(self, condition: str | None = None) -> list[tuple[tuple[str, str], Cell]]:
        out = []
        for s in STEPS:
            for c in CONDITIONS:
                if condition is not None and c != condition:
                    continue
                cell = self.cell(s, c)
                if (s, c) in self.required or cell.verdict != NOT_ASSESSED:
                    out.append(((s, c), cell))
        return out

    def verdict(self) -> str:
        """``"trustworthy"``, ``"partial"`` or ``"not trustworthy"`` (rule in the module doc)."""
        return _overall([c for _, c in self._counted()])

    def condition_verdicts(self) -> dict[str, str]:
        """The overall rule applied to each column separately."""
        return {c: _overall([x for _, x in self._counted(c)]) for c in CONDITIONS}

    def verdict_reason(self) -> str:
        """Why the overall verdict is what it is (the cells that are not "pass")."""
        bad = [
            f"{s}/{c}: {cell.verdict}" for (s, c), cell in self._counted() if cell.verdict != PASS
        ]
        if not bad:
            return "every required step passes under every condition"
        return "; ".join(bad)

    def with_cell(self, step: str, condition: str, cell: Cell) -> TrustTable:
        """A copy with one cell replaced."""
        cells = dict(self.cells)
        cells[(step, condition)] = cell
        return replace(self, cells=cells)

    def to_frame(self) -> pd.DataFrame:
        """Columns ``step``, ``criterion``, ``environment``, ``anomaly`` (verdicts),
        ``environment_reason``, ``anomaly_reason``, ``environment_carried_over``,
        ``anomaly_carried_over``."""
        recs = []
        for s in STEPS:
            rec: dict[str, Any] = {"step": s, "criterion": CRITERIA[s]}
            for c in CONDITIONS:
                cell = self.cell(s, c)
                rec[c] = cell.verdict
                rec[f"{c}_reason"] = cell.reason
                rec[f"{c}_carried_over"] = cell.carried_over
            recs.append(rec)
        return pd.DataFrame(recs)

    def to_records(self) -> list[dict[str, Any]]:
        """JSON-ready rows ``{"step", "criterion", "environment", "anomaly", ...reasons}``."""
        return self.to_frame().to_dict(orient="records")

    def _display_frame(self) -> pd.DataFrame:
        recs = []
        for s in STEPS:
            rec = {"Steps": s, "Acceptance Criteria": CRITERIA[s]}
            for c, title in zip(
                CONDITIONS, ("Environment Conditions", "Anomaly Conditions"), strict=True
            ):
                cell = self.cell(s, c)
                shown = (
                    "—"
                    if cell.verdict == NOT_ASSESSED and (s, c) not in self.required
                    else cell.display
                )
                rec[title] = shown
            recs.append(rec)
        return pd.DataFrame(recs)

    def _reasons(self) -> list[str]:
        out = []
        for s in STEPS:
            for c in CONDITIONS:
                cell = self.cell(s, c)
                if cell.verdict == NOT_ASSESSED and (s, c) not in self.required:
                    continue
                out.append(f"{s} / {c}: {cell.verdict} — {cell.reason}")
        return out

    def to_markdown(self) -> str:
        """Table 15 layout in Markdown, then the overall verdict and every cell's reason."""
        lines = []
        if self.label:
            lines.append(f"Model version: **{self.label}**\n")
        lines.append(frame_to_markdown(self._display_frame()))
        cv = self.condition_verdicts()
        lines.append(
            f"\n**Overall: {self.verdict()}** (environment: {cv['environment']}, anomaly: "
            f"{cv['anomaly']}) — {self.verdict_reason()}\n"
        )
        lines.extend(f"- {r}" for r in self._reasons())
        lines.extend(f"- {n}" for n in self.notes)
        if self.envelope is not None and len(self.envelope):
            lines.append("\nValidated envelope:\n")
            lines.append(frame_to_markdown(self.envelope))
        return "\n".join(lines) + "\n"

    def to_html(self) -> str:
        """Table 15 layout in HTML, then the verdict and the reasons."""
        parts = []
        if self.label:
            parts.append(f"<p>Model version: <b>{html.escape(self.label)}</b></p>")
        parts.append(frame_to_html(self._display_frame()))
        cv = self.condition_verdicts()
        parts.append(
            f"<p><b>Overall: {html.escape(self.verdict())}</b> (environment: "
            f"{html.escape(cv['environment'])}, anomaly: {html.escape(cv['anomaly'])}) — "
            f"{html.escape(self.verdict_reason())}</p>"
        )
        items = [*self._reasons(), *self.notes]
        parts.append("<ul>" + "".join(f"<li>{html.escape(r)}</li>" for r in items) + "</ul>")
        if self.envelope is not None and len(self.envelope):
            parts.append("<p>Validated envelope:</p>" + frame_to_html(self.envelope))
        return "\n".join(parts)


def build_trust_table(
    input_kinds: Mapping[str, str],
    validation: pd.DataFrame | None = None,
    tradeoffs: pd.DataFrame | None = None,
    ratios: pd.DataFrame | None = None,
    vv20: pd.DataFrame | None = None,
    label: str = "",
    envelope: pd.DataFrame | None = None,
    required: frozenset = DEFAULT_REQUIRED,
) -> TrustTable:
    """Fill the trust table from the step results.

    * Validation / environment: :func:`seatwin.trust.validation.validation_verdict` of the
      percentage-error rows (the V&V 20 rows, if given, only enrich the reason).
    * Verification / condition: :func:`seatwin.trust.verification.tradeoff_verdict` of the
      checks whose input is of that kind.
    * Robustness / condition: :func:`seatwin.trust.robustness.robustness_verdict` likewise.

    Parameters
    ----------
    input_kinds:
        ``{input: "environment" | "anomaly" | "operating"}`` (e.g. from the spec's inputs).
    validation, tradeoffs, ratios, vv20:
        Results of :func:`~seatwin.trust.validation.percentage_validation`,
        :func:`~seatwin.trust.verification.tradeoff_checks`,
        :func:`~seatwin.trust.robustness.uncertainty_ratios`,
        :func:`~seatwin.trust.validation.vv20_validation`; ``None`` = not assessed.
    """
    cells: dict[tuple[str, str], Cell] = {}
    if validation is not None:
        cells[("Validation", "environment")] = Cell(*validation_verdict(validation, vv20))
    for cond in CONDITIONS:
        names = [n for n, k in input_kinds.items() if k == cond]
        if tradeoffs is not None:
            cells[("Verification", cond)] = Cell(*tradeoff_verdict(tradeoffs, inputs=names))
        if ratios is not None:
            cells[("Robustness", cond)] = Cell(*robustness_verdict(ratios, inputs=names))
    return TrustTable(cells=cells, label=label, required=required, envelope=envelope)


# --------------------------------------------------------------------------------------------
# Validated envelope
def envelope_status(
    cases: Mapping[str, Mapping[str, Any] | pd.DataFrame],
    envelope: Mapping[str, Sequence[float]],
    rtol: float = 1e-9,
) -> pd.DataFrame:
    """Whether each assessed case lies inside the validated envelope.

    A case is inside when, for every variable it sets, its range ``[lo, hi]`` lies within the
    envelope's ``[low, high]`` (with a relative slack ``rtol``).  A variable the envelope does
    not list has no validated range, so a case that sets it is *outside* (conservative).

    Parameters
    ----------
    cases:
        ``{case: {variable: value | (lo, hi)}}`` (e.g.
        :meth:`seatwin.trust.spec.StudySpec.case_ranges`) or ``{case: design DataFrame}``; with
        a design, ``fraction_inside`` is the share of its points inside.
    envelope:
        ``{variable: (low, high)}``.

    Returns
    -------
    pandas.DataFrame
        Columns ``case``, ``inside`` (bool), ``fraction_inside`` (NaN for ranges) and
        ``outside`` (the variables outside, with their ranges, ``;``-separated).
    """
    env = {k: (float(v[0]), float(v[1])) for k, v in envelope.items()}
    recs = []
    for code, c in cases.items():
        frac = np.nan
        if isinstance(c, pd.DataFrame):
            num = c.select_dtypes("number")
            num = num.drop(columns=[k for k in ("row",) if k in num.columns])
            ranges = {k: (float(num[k].min()), float(num[k].max())) for k in num.columns}
            ok = np.ones(len(c), dtype=bool)
            for k in num.columns:
                if k in env:
                    lo, hi = env[k]
                    tol = rtol * max(1.0, abs(lo), abs(hi))
                    ok &= (num[k].to_numpy() >= lo - tol) & (num[k].to_numpy() <= hi + tol)
                else:
                    ok &= False
            frac = float(ok.mean()) if len(ok) else np.nan
        else:
            ranges = {}
            for k, v in c.items():
                if isinstance(v, int | float):
                    ranges[k] = (float(v), float(v))
                else:
                    ranges[k] = (float(min(v)), float(max(v)))
        outside = []
        for k, (lo, hi) in ranges.items():
            if not (math.isfinite(lo) and math.isfinite(hi)):
                continue
            if k not in env:
                outside.append(f"{k} in [{lo:g}, {hi:g}] (no validated range)")
                continue
            elo, ehi = env[k]
            tol = rtol * max(1.0, abs(elo), abs(ehi))
            if lo < elo - tol or hi > ehi + tol:
                outside.append(f"{k} in [{lo:g}, {hi:g}] vs validated [{elo:g}, {ehi:g}]")
        recs.append(
            {
                "case": code,
                "inside": not outside,
                "fraction_inside": frac,
                "outside": "; ".join(outside),
            }
        )
    return pd.DataFrame(recs, columns=["case", "inside", "fraction_inside", "outside"])


# --------------------------------------------------------------------------------------------
# Assessments, non-regression
@dataclass(frozen=True)
class Assessment:
    """Everything one assessment of one model version produced.

    ``table`` is the trust table; the other fields are the step results (any may be
    ``None``): ``validation`` (percentage rows), ``vv20``, ``tradeoffs`` (checks),
    ``ratios`` (uncertainty ratios), ``sobol``, ``grid`` (grid convergence:
    :func:`seatwin.trust.verification.grid_convergence` or
    :func:`seatwin.trust.numerical.grid_checks` rows), ``elasticities``, ``conservation``
    (:func:`seatwin.trust.numerical.conservation_check` rows).
    """

    table: TrustTable
    label: str = ""
    validation: pd.DataFrame | None = None
    vv20: pd.DataFrame | None = None
    tradeoffs: pd.DataFrame | None = None
    ratios: pd.DataFrame | None = None
    sobol: pd.DataFrame | None = None
    grid: pd.DataFrame | None = None
    elasticities: pd.DataFrame | None = None
    conservation: pd.DataFrame | None = None

    def to_json_dict(self) -> dict[str, Any]:
        """``{"validation", "verification", "robustness", "table", "verdict", ...}``, JSON-safe
        (NaN -> None); the shape the command line prints."""

        def recs(df: pd.DataFrame | None) -> list | None:
            if df is None:
                return None
            return json.loads(df.to_json(orient="records", double_precision=15))

        return {
            "label": self.label or self.table.label,
            "validation": {"percentage": recs(self.validation), "vv20": recs(self.vv20)},
            "verification": {
                "tradeoffs": recs(self.tradeoffs),
                "grid": recs(self.grid),
                "conservation": recs(self.conservation),
            },
            "robustness": {
                "ratios": recs(self.ratios),
                "sobol": recs(self.sobol),
                "elasticities": recs(self.elasticities),
            },
            "table": self.table.to_records(),
            "verdict": self.table.verdict(),
            "condition_verdicts": self.table.condition_verdicts(),
        }


_RANK = {
    PASS: 3,
    "confirmed": 3,
    TRUSTWORTHY: 3,
    "within what the data can tell": 3,
    "exact": 3,
    "monotone": 3,
    PARTIAL: 2,
    "oscillatory": 2,
    "not significant": 1,
    NOT_ASSESSED: 1,
    "no expectation": 1,
    "not assessable": 1,
    "indeterminate": 1,
    FAIL: 0,
    "contradicted": 0,
    NOT_TRUSTWORTHY: 0,
    "error exceeds validation uncertainty (model error real)": 0,
    "divergent": 0,
    "oscillatory divergent": 0,
}


def _rank(v: Any) -> int:
    if isinstance(v, bool | np.bool_):
        return 3 if v else 0
    s = str(v)
    if s.startswith("not assessable"):
        return 1
    return _RANK.get(s, 1)


def _rows(
    df: pd.DataFrame | None,
    key_cols: Sequence[str],
    metric: str,
    verdict_col: str | Sequence[str] | None,
) -> dict[str, tuple[float, Any]]:
    """``{key: (metric, verdict)}``; ``verdict_col`` may list fallbacks (the first present)."""
    if df is None or len(df) == 0:
        return {}
    keys = [k for k in key_cols if k in df.columns]
    cands = [verdict_col] if isinstance(verdict_col, str) else list(verdict_col or ())
    vcol = next((c for c in cands if c in df.columns), None)
    out = {}
    for r in df.to_dict(orient="records"):
        key = "|".join(str(r[k]) for k in keys)
        verdict = r[vcol] if vcol is not None else ""
        if isinstance(verdict, bool | np.bool_):
            verdict = PASS if verdict else FAIL
        elif verdict is None or (isinstance(verdict, float) and np.isnan(verdict)):
            verdict = ""
        m = r.get(metric)
        out[key] = (float(m) if m is not None else np.nan, verdict)
    return out


def compare_assessments(
    old: Assessment, new: Assessment, rtol: float = 1e-9, atol: float = 1e-12
) -> pd.DataFrame:
    """What changed in every check between two assessments (non-regression, Phase 2).

    Compared: every trust-table cell and the overall verdict; every validation row
    (``error_pct``, pass/fail); every V&V 20 row (``E``, verdict); every trade-off check
    (``rho``, verdict; keyed by case, input, output and group); every uncertainty ratio
    (``ratio``, pass/fail); every Sobol total index (``ST``); every grid-convergence quantity
    (``gci_fine``; its ``verdict`` when it has one, else the convergence class); every
    conservation residual (``max_abs``, pass/fail).

    ``change`` is ``"added"`` / ``"removed"`` (the check exists in one version only),
    ``"improved"`` / ``"regressed"`` (the verdict moved up or down the order
    fail < not assessed / not significant < partial < pass), ``"changed"`` (same verdict,
    value differs beyond ``rtol``/``atol``), ``"carried over"`` (a trust-table cell taken from
    the previous version) or ``"unchanged"``.

    Returns
    -------
    pandas.DataFrame
        Columns ``step``, ``check``, ``key``, ``metric``, ``old``, ``new``, ``delta``,
        ``old_verdict``, ``new_verdict``, ``change``.
    """
    recs = []

    def add(step, check, key, metric, o, n):
        ov, overd = o if o is not None else (np.nan, None)
        nv, nverd = n if n is not None else (np.nan, None)
        if o is None:
            change = "added"
        elif n is None:
            change = "removed"
        elif _rank(nverd) > _rank(overd):
            change = "improved"
        elif _rank(nverd) < _rank(overd):
            change = "regressed"
        elif (np.isnan(ov) and np.isnan(nv)) or (
            np.isfinite(ov) and np.isfinite(nv) and abs(nv - ov) <= atol + rtol * abs(ov)
        ):
            change = "unchanged"
        else:
            change = "changed"
        recs.append(
            {
                "step": step,
                "check": check,
                "key": key,
                "metric": metric,
                "old": ov,
                "new": nv,
                "delta": nv - ov if np.isfinite(ov) and np.isfinite(nv) else np.nan,
                "old_verdict": overd,
                "new_verdict": nverd,
                "change": change,
            }
        )

    for s in STEPS:
        for c in CONDITIONS:
            oc, nc = old.table.cell(s, c), new.table.cell(s, c)
            add(s, "cell", c, "verdict", (np.nan, oc.verdict), (np.nan, nc.verdict))
            if nc.carried_over and recs[-1]["change"] == "unchanged":
                recs[-1]["change"] = "carried over"
    add(
        "Overall",
        "verdict",
        "",
        "verdict",
        (np.nan, old.table.verdict()),
        (np.nan, new.table.verdict()),
    )
    specs = [
        (
            "Validation",
            "percentage error",
            "validation",
            ["output", "condition"],
            "error_pct",
            "passed",
        ),
        ("Validation", "V&V 20", "vv20", ["output", "condition"], "E", "verdict"),
        (
            "Verification",
            "trade-off",
            "tradeoffs",
            ["case", "input", "output", "group"],
            "rho",
            "verdict",
        ),
        (
            "Verification",
            "grid convergence",
            "grid",
            ["quantity", "triplet"],
            "gci_fine",
            ("verdict", "convergence"),
        ),
        ("Verification", "conservation", "conservation", ["output"], "max_abs", "passed"),
        (
            "Robustness",
            "uncertainty ratio",
            "ratios",
            ["case", "input", "output", "group"],
            "ratio",
            "passed",
        ),
        (
            "Robustness",
            "Sobol total index",
            "sobol",
            ["case", "group", "output", "input"],
            "ST",
            None,
        ),
    ]
    for step, check, attr, keys, metric, vcol in specs:
        o = _rows(getattr(old, attr, None), keys, metric, vcol)
        n = _rows(getattr(new, attr, None), keys, metric, vcol)
        for k in list(dict.fromkeys([*o, *n])):
            add(step, check, k, metric, o.get(k), n.get(k))
    return pd.DataFrame(recs)


def carry_over_validation(
    previous: Assessment | TrustTable, new: TrustTable, change: str
) -> TrustTable:
    """Apply the paper's rule on validation after a Phase-2 change of the model.

    Jeon & Theotokatos (2024), Section 4.1: "In cases where the DT version (Phase 1) fulfils all
    steps criteria, the operating envelope extension option (Phase 2-A) does not require
    repetition of the validation step (Phase 3-A)."

    * ``change`` = envelope extension (``"envelope extension"``, ``"extension"``, ``"2-A"``)
      **and** the previous version is ``"trustworthy"``: every validation cell of ``new`` that
      is not assessed is replaced by the previous one, marked ``carried_over`` with the reason;
      a validation the new assessment did repeat is kept (a note says it was not required).
    * Otherwise (modification/replacement ``"2-B"``, addition ``"2-C"``, or a previous version
      not fully assured): validation is required; a not-assessed validation cell says why.

    Returns
    -------
    TrustTable
        A copy of ``new`` with the validation cells resolved.
    """
    prev = previous.table if isinstance(previous, Assessment) else previous
    kind = _CHANGE_ALIASES.get(str(change).strip().lower())
    if kind is None:
        raise ValueError(
            f"unknown change {change!r}; expected envelope extension (2-A), modification (2-B) "
            "or addition (2-C)"
        )
    label = prev.label or "previous version"
    out = new
    notes = list(new.notes)
    fully = prev.verdict() == TRUSTWORTHY
    for c in CONDITIONS:
        cur = new.cell("Validation", c)
        assessed = cur.verdict != NOT_ASSESSED
        required = ("Validation", c) in new.required
        if kind == "envelope extension" and fully:
            if assessed:
                notes.append(
                    f"Validation/{c} repeated although not required (envelope extension of the "
                    f"fully assured {label})"
                )
                continue
            old = prev.cell("Validation", c)
            if old.verdict == NOT_ASSESSED and ("Validation", c) not in prev.required:
                continue
            out = out.with_cell(
                "Validation",
                c,
                Cell(
                    old.verdict,
                    f"carried over from {label}: envelope extension (Phase 2-A) of a fully "
                    f"assured version needs no new validation (paper Sec. 4.1); was: {old.reason}",
                    carried_over=True,
                    source=label,
                ),
            )
        elif not assessed and required:
            why = (
                f"sub-model {kind} (Phase 2-{'B' if kind == 'modification' else 'C'}) requires "
                "re-calibration and new validation"
                if kind != "envelope extension"
                else f"{label} was not fully assured ({prev.verdict()}), so the envelope "
                "extension cannot carry its validation over"
            )
            out = out.with_cell("Validation", c, Cell(NOT_ASSESSED, f"validation required: {why}"))
    return replace(out, notes=tuple(notes))


# --------------------------------------------------------------------------------------------
# Plots
def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


_VCOLOR = {
    "confirmed": "tab:green",
    "not significant": "tab:gray",
    "contradicted": "tab:red",
    "no expectation": "tab:blue",
    "not assessable": "black",
}


def plot_spearman(checks: pd.DataFrame, path: str | os.PathLike, title: str = "") -> Path:
    """Spearman coefficients as bars with their bootstrap-CI whiskers, one panel per input.

    Bars are coloured by verdict (green confirmed, grey not significant, red contradicted,
    blue no expectation); the expected direction is shown as ``(+)``/``(-)`` after the output
    name.  With groups, one bar per group side by side.  Saved as PNG.
    """
    plt = _plt()
    inputs = list(dict.fromkeys(checks["input"]))
    outs = list(dict.fromkeys(checks["output"]))
    groups = list(dict.fromkeys(checks["group"])) if "group" in checks.columns else [None]
    fig, axes = plt.subplots(
        1,
        len(inputs),
        figsize=(3.2 * len(inputs) + 1, 0.45 * len(outs) * max(1, len(groups)) + 1.5),
        squeeze=False,
        sharey=True,
    )
    height = 0.8 / len(groups)
    for ax, inp in zip(axes[0], inputs, strict=True):
        ci = checks[checks["input"] == inp]
        for gi, g in enumerate(groups):
            cg = ci if g is None else ci[ci["group"] == g]
            for oi, out in enumerate(outs):
                r = cg[cg["output"] == out]
                if len(r) == 0:
                    continue
                r = r.iloc[0]
                y = oi + (gi - (len(groups) - 1) / 2) * height
                err = np.array(
                    [[max(r["rho"] - r["ci_low"], 0)], [max(r["ci_high"] - r["rho"], 0)]]
                )
                ax.barh(
                    y,
                    r["rho"],
                    height=height * 0.9,
                    color=_VCOLOR.get(r["verdict"], "k"),
                    xerr=err if np.all(np.isfinite(err)) else None,
                    capsize=2,
                    alpha=0.85,
                )
        ax.axvline(0, color="k", lw=0.8)
        ax.set_xlim(-1.05, 1.05)
        ax.set_title(str(inp))
        ax.set_xlabel("Spearman ρ")
    labels = []
    for out in outs:
        e = checks.loc[(checks["output"] == out) & checks["expected"].notna(), "expected"]
        sgn = "" if e.empty else (" (+)" if e.iloc[0] > 0 else " (−)")
        labels.append(f"{out}{sgn}")
    axes[0][0].set_yticks(range(len(outs)), labels)
    axes[0][0].invert_yaxis()
    handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in _VCOLOR.values()]
    fig.legend(
        handles, list(_VCOLOR), loc="lower center", ncol=len(_VCOLOR), fontsize=7, frameon=False
    )
    if title:
        fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    p = Path(path)
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p


def plot_histograms(
    samples: pd.DataFrame,
    path: str | os.PathLike,
    columns: Sequence[str] | None = None,
    by: str | None = None,
    bins: int = 30,
    normalise: bool = False,
    title: str = "",
) -> Path:
    """Monte Carlo histograms, one panel per column (optionally overlaid per group ``by``).

    ``normalise=True`` applies the min-max normalisation of Eq. 4 first, so the panels show
    the distributions whose variances enter the uncertainty ratio.  Saved as PNG.
    """
    from .robustness import minmax

    plt = _plt()
    cols = (
        list(columns)
        if columns is not None
        else [c for c in samples.select_dtypes("number").columns if c != by]
    )
    ncol = min(3, len(cols))
    nrow = math.ceil(len(cols) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.4 * ncol, 2.6 * nrow), squeeze=False)
    groups = [None] if by is None else list(dict.fromkeys(samples[by]))
    for k, c in enumerate(cols):
        ax = axes[k // ncol][k % ncol]
        allv = samples[c].to_numpy(dtype=float)
        finite = allv[np.isfinite(allv)]
        lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
        if normalise:
            edges = np.linspace(0.0, 1.0, bins + 1)
        elif hi > lo:
            edges = np.linspace(lo, hi, bins + 1)
        else:
            edges = np.linspace(lo - 0.5, lo + 0.5, bins + 1)
        for g in groups:
            v = samples[c] if g is None else samples.loc[samples[by] == g, c]
            v = v.to_numpy(dtype=float)
            v = v[np.isfinite(v)]
            if normalise:
                v = minmax(v)
            ax.hist(v, bins=edges, alpha=0.6 if by else 0.9, label=None if g is None else str(g))
        ax.set_title(str(c), fontsize=9)
        if by and k == 0:
            ax.legend(fontsize=7, title=by, title_fontsize=7)
    for k in range(len(cols), nrow * ncol):
        axes[k // ncol][k % ncol].set_visible(False)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    p = Path(path)
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p


def plot_validation(rows: pd.DataFrame, path: str | os.PathLike, title: str = "") -> Path:
    """Validation errors (Eq. 2) against their acceptance limits, one panel per output.

    The shaded band is the effective limit ``+-limit_eff_pct`` at every condition; markers are
    green when the row passes and red when it fails, shaped by the reference status
    (o published, s derived, ^ estimated, D synthetic).  Saved as PNG.
    """
    plt = _plt()
    outs = list(dict.fromkeys(rows["output"]))
    ncol = min(3, len(outs))
    nrow = math.ceil(len(outs) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.4 * ncol, 2.6 * nrow), squeeze=False)
    marker = {"published": "o", "derived": "s", "estimated": "^", "synthetic": "D"}
    for k, out in enumerate(outs):
        ax = axes[k // ncol][k % ncol]
        r = rows[rows["output"] == out].reset_index(drop=True)
        x = np.arange(len(r))
        lim = r["limit_eff_pct"].to_numpy(dtype=float)
        ax.fill_between(x, -lim, lim, step="mid", color="tab:green", alpha=0.15, lw=0)
        ax.step(x, lim, where="mid", color="tab:green", lw=0.8)
        ax.step(x, -lim, where="mid", color="tab:green", lw=0.8)
        for i, rr in r.iterrows():
            ax.plot(
                i,
                rr["error_pct"],
                marker.get(rr["status"], "x"),
                color="tab:green" if rr["passed"] else "tab:red",
            )
        ax.axhline(0, color="k", lw=0.6)
        if k == 0:
            for st in dict.fromkeys(rows["status"]):
                ax.plot([], [], marker.get(st, "x"), color="0.4", label=str(st))
            ax.legend(fontsize=7, loc="best")
        ax.set_xticks(x, [str(c) for c in r["condition"]], fontsize=8)
        ax.set_title(f"{out} [{r['limit_text'].iloc[0]}]", fontsize=9)
        ax.set_ylabel("E [%]")
    for k in range(len(outs), nrow * ncol):
        axes[k // ncol][k % ncol].set_visible(False)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    p = Path(path)
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p


# --------------------------------------------------------------------------------------------
# Report
def _spearman_wide(checks: pd.DataFrame) -> pd.DataFrame:
    idx = ["input", "group"] if "group" in checks.columns else ["input"]
    outs = list(dict.fromkeys(checks["output"]))
    w = checks.pivot_table(index=idx, columns="output", values="rho", sort=False)
    return w.reindex(columns=outs).round(2)


def _grid_report(grid: pd.DataFrame) -> pd.DataFrame:
    """Columns of a grid-convergence table for the report (those present, in this order)."""
    want = [
        "quantity",
        "triplet",
        "level1",
        "level2",
        "level3",
        "f1",
        "f2",
        "f3",
        "R",
        "convergence",
        "p",
        "f_ext",
        "gci_fine_pct",
        "production",
        "gci_prod_pct",
        "u_num",
        "gci_max_pct",
        "verdict",
        "note",
    ]
    if "gci_fine_pct" not in grid.columns:
        want = [c if c != "gci_fine_pct" else "gci_fine" for c in want]
    g = grid[[c for c in want if c in grid.columns]].copy()
    if "triplet" in g.columns and g["triplet"].nunique() == 1:
        g = g.drop(columns=["triplet"])
    for c in ("f1", "f2", "f3", "f_ext"):  # the differences matter: 7 significant digits
        if c in g.columns:
            g[c] = [format(float(v), ".7g") if pd.notna(v) else "" for v in g[c]]
    return g


def write_report(
    outdir: str | os.PathLike,
    assessment: Assessment,
    samples: pd.DataFrame | None = None,
    samples_by: str | None = None,
    title: str = "Trustworthiness assessment",
) -> dict[str, Path]:
    """Write the tables in the paper's formats as Markdown and HTML, with PNG plots.

    Files in ``outdir``: ``report.md``, ``report.html``, ``trust.json``
    (:meth:`Assessment.to_json_dict`), ``validation_errors.png`` (when validation rows exist),
    ``spearman.png`` (trade-off checks), ``mc_histograms.png`` (when ``samples`` is given,
    grouped by ``samples_by``).

    Returns
    -------
    dict
        ``{name: path}`` of the files written.
    """
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    a = assessment
    files: dict[str, Path] = {}
    sections: list[tuple[str, pd.DataFrame | None, str | None, bool]] = []
    if a.validation is not None and len(a.validation):
        files["validation_errors.png"] = plot_validation(
            a.validation, out / "validation_errors.png"
        )
        sections.append(
            (
                "Validation — percentage errors (Table 10)",
                table10(a.validation),
                "validation_errors.png",
                True,
            )
        )
    if a.vv20 is not None and len(a.vv20):
        cols = [
            "output",
            "condition",
            "status",
            "E",
            "u_num",
            "u_num_source",
            "u_input",
            "u_D",
            "u_val",
            "U_val",
            "E_over_U",
            "verdict",
        ]
        cols = [c for c in cols if c in a.vv20.columns]
        sections.append(("Validation — ASME V&V 20 comparison", a.vv20[cols], None, False))
    if a.grid is not None and len(a.grid):
        sections.append(
            (
                "Numerical verification — grid convergence (Celik et al. 2008; f1 finest)",
                _grid_report(a.grid),
                None,
                False,
            )
        )
    if a.conservation is not None and len(a.conservation):
        cols = [c for c in ("output", "tol", "n", "max_abs", "verdict", "reason")]
        sections.append(
            ("Numerical verification — conservation residuals", a.conservation[cols], None, False)
        )
    if a.tradeoffs is not None and len(a.tradeoffs):
        files["spearman.png"] = plot_spearman(a.tradeoffs, out / "spearman.png")
        sections.append(
            (
                "Verification — Spearman coefficients (Table 11)",
                _spearman_wide(a.tradeoffs),
                "spearman.png",
                True,
            )
        )
        sections.append(
            ("Verification — trade-offs (Tables 12–13)", tradeoff_table(a.tradeoffs), None, True)
        )
        cols = [
            c
            for c in (
                "group",
                "input",
                "output",
                "rho",
                "ci_low",
                "ci_high",
                "ci_method",
                "expected",
                "verdict",
            )
            if c in a.tradeoffs.columns
        ]
        sections.append(
            ("Verification — checks with confidence intervals", a.tradeoffs[cols], None, False)
        )
    if a.ratios is not None and len(a.ratios):
        sections.append(
            ("Robustness — uncertainty ratios (Table 14)", ratio_table(a.ratios), None, True)
        )
    if samples is not None and len(samples):
        files["mc_histograms.png"] = plot_histograms(
            samples, out / "mc_histograms.png", by=samples_by
        )
        sections.append(("Robustness — Monte Carlo histograms", None, "mc_histograms.png", False))
    if a.elasticities is not None and len(a.elasticities):
        sections.append(("Robustness — elasticities", a.elasticities, None, False))
    if a.sobol is not None and len(a.sobol):
        sections.append(("Robustness — Sobol indices", a.sobol, None, False))

    md = [f"# {title}\n", "## Trustworthiness decision (Table 15)\n", a.table.to_markdown()]
    ht = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'>",
        f"<title>{html.escape(title)}</title>",
        "<style>body{font-family:sans-serif;max-width:70em;margin:auto}"
        "table{border-collapse:collapse;font-size:90%}td,th{padding:2px 6px}</style>",
        f"</head><body><h1>{html.escape(title)}</h1>",
        "<h2>Trustworthiness decision (Table 15)</h2>",
        a.table.to_html(),
    ]
    for head, df, img, index in sections:
        md.append(f"\n## {head}\n")
        ht.append(f"<h2>{html.escape(head)}</h2>")
        if df is not None:
            md.append(frame_to_markdown(df, index=index))
            ht.append(frame_to_html(df, index=index))
        if img:
            md.append(f"\n![{head}]({img})\n")
            ht.append(f"<img src='{html.escape(img)}' alt='{html.escape(head)}'>")
    ht.append("</body></html>")
    (out / "report.md").write_text("\n".join(md), encoding="utf-8")
    (out / "report.html").write_text("\n".join(ht), encoding="utf-8")
    (out / "trust.json").write_text(json.dumps(a.to_json_dict(), indent=1), encoding="utf-8")
    files.update({k: out / k for k in ("report.md", "report.html", "trust.json")})
    return files
