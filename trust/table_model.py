"""The trust table (Tables 5 and 15): its cells, its verdict, the validated envelope.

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
under environment variations but not under anomalies says so.  :func:`build_trust_table` fills
the table from the step results; :func:`envelope_status` tells which case lies inside the
validated envelope.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pandas as pd

from ._util import (
    CELL_VERDICTS,
    FAIL,
    NOT_ASSESSED,
    PASS,
    frame_to_html,
    frame_to_markdown,
)
from .robustness import robustness_verdict
from .tradeoffs import tradeoff_verdict
from .validation import validation_verdict

__all__ = [
    "CONDITIONS",
    "CRITERIA",
    "STEPS",
    "Cell",
    "TrustTable",
    "build_trust_table",
    "envelope_status",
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
