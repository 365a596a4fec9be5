"""One assessment's results, and non-regression between two (Phase 2 of the framework).

An :class:`Assessment` holds the trust table and every step's results of one model version.
:func:`compare_assessments` lists what changed in every check between two of them, and
:func:`carry_over_validation` applies the paper's rule "In cases where the DT version (Phase 1)
fulfils all steps criteria, the operating envelope extension option (Phase 2-A) does not
require repetition of the validation step (Phase 3-A)" - the validation cells are carried over
and marked so; after a modification (2-B) or addition (2-C) of sub-models, or from a version
that was not fully assured, validation must be repeated.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pandas as pd

from ._util import FAIL, NOT_ASSESSED, PARTIAL, PASS
from .table_model import CONDITIONS, NOT_TRUSTWORTHY, STEPS, TRUSTWORTHY, Cell, TrustTable

__all__ = ["Assessment", "carry_over_validation", "compare_assessments"]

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
