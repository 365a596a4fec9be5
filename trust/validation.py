"""Validation: the paper's percentage errors against acceptance limits, and the ASME V&V 20 view.

Two complementary answers to "does the model agree with the reference data?"

1. **Paper view** (Jeon & Theotokatos 2024, Section 5.4.1, Eq. 2, Table 10): the percentage
   error ``E = (OP - RD) / RD * 100`` of every predicted output against its reference value, a
   pass/fail per row against the acceptance limit of that output, and a verdict ``"pass"``
   (every parameter passes), ``"partial"`` (only some parameters pass) or ``"fail"``.
   See :func:`percentage_validation`, :func:`validation_summary`, :func:`validation_verdict`
   and :func:`table10`.

2. **ASME V&V 20-2009 view** (Standard for Verification and Validation in Computational Fluid
   Dynamics and Heat Transfer, Sections 1-5 and 2): the comparison error ``E = S - D``, the
   validation uncertainty ``u_val = sqrt(u_num^2 + u_input^2 + u_D^2)`` and a second verdict per
   row that says whether ``|E|`` exceeds what the uncertainties can explain (the model error is
   real) or is within what the data can tell.  See :func:`vv20_validation` and
   :func:`input_uncertainty`.

Rows are identified by ``(output, condition)``; ``condition`` is the label of the operating
point (for an engine, the load).  The reference table is the one produced by
:meth:`seatwin.trust.spec.StudySpec.reference_frame`: columns ``output``, ``condition``,
``value``, ``u_meas``, ``status`` (``published`` / ``derived`` / ``estimated`` /
``synthetic``), optionally
``unit`` and ``source``.  The status of each reference value is carried into every result row.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from ._util import NOT_ASSESSED, fmt_num, keyed_values, verdict_from_flags

__all__ = [
    "REFERENCE_STATUSES",
    "VV20_EXCEEDS",
    "VV20_WITHIN",
    "AcceptanceLimit",
    "input_uncertainty",
    "percentage_error",
    "percentage_validation",
    "table10",
    "validation_summary",
    "validation_verdict",
    "vv20_summary",
    "vv20_validation",
]

#: Allowed provenance of a reference value (``"synthetic"``: produced by a model, not measured).
REFERENCE_STATUSES = ("published", "derived", "estimated", "synthetic")

#: V&V 20 verdict texts.
VV20_EXCEEDS = "error exceeds validation uncertainty (model error real)"
VV20_WITHIN = "within what the data can tell"

#: Relative slack when comparing an error with its limit, so that an error equal to the limit
#: up to floating-point rounding (e.g. the paper's FOC error of -3.0 % against +-3 %) passes.
_LIMIT_RTOL = 1e-12


def percentage_error(op: Any, rd: Any) -> np.ndarray:
    """Percentage error of a prediction against a reference value.

    ``E = (OP - RD) / RD * 100``  (Jeon & Theotokatos 2024, Eq. 2), where ``OP`` is the output
    parameter predicted by the model and ``RD`` the reference (measured) value.  A reference of
    exactly zero gives NaN (the relative error is undefined; use an absolute limit instead).

    Parameters
    ----------
    op, rd:
        Array-likes broadcastable to a common shape.

    Returns
    -------
    numpy.ndarray
        ``E`` in percent, with the sign of ``OP - RD``.
    """
    op = np.asarray(op, dtype=float)
    rd = np.asarray(rd, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        e = (op - rd) / rd * 100.0
    return np.where(rd == 0.0, np.nan, e)


@dataclass(frozen=True)
class AcceptanceLimit:
    """Symmetric acceptance limit of one output: ``|E| <= pct`` [%] and/or ``|OP - RD| <= abs``.

    The paper's Table 10 (right column) gives some limits in both forms, e.g. exhaust gas
    temperature ``+-5 (+-25 K)`` and charge-air temperature ``+-1.2 (+-4 K)``: the percentage and
    the absolute allowance, the latter being the ISO engine-test tolerance in the parameter's
    unit and the former its equivalent at a typical value (25 K is 5 % of 500 K, 4 K is 1.2 % of
    333 K).  The two agree only at that typical value, so they must be combined by a rule:

    ``combine="both"`` (default, conservative)
        The error must satisfy both limits; the effective absolute limit at reference value
        ``RD`` is ``min(pct/100 * |RD|, abs)``.
    ``combine="either"``
        Satisfying one of them suffices; effective limit ``max(pct/100 * |RD|, abs)``.

    With only one of ``pct``/``abs`` given, that one is the limit.  The paper's published errors
    (Table 10) pass under both rules (e.g. Exh_T at 100 % load: -2.9 % of about 750 K is about
    22 K < 25 K).

    Parameters
    ----------
    pct:
        Allowed ``|E|`` in percent (Eq. 2), or ``None``.
    abs:
        Allowed ``|OP - RD|`` in the output's unit, or ``None``.
    unit:
        Unit of ``abs``, for display.
    """

    pct: float | None = None
    abs: float | None = None
    unit: str = ""

    def __post_init__(self) -> None:
        if self.pct is None and self.abs is None:
            raise ValueError("an acceptance limit needs pct and/or abs")
        for name in ("pct", "abs"):
            v = getattr(self, name)
            if v is not None and not (np.isfinite(v) and v > 0):
                raise ValueError(f"acceptance limit {name} must be a positive number, got {v!r}")

    @classmethod
    def coerce(cls, value: AcceptanceLimit | Mapping | float | int) -> AcceptanceLimit:
        """From an ``AcceptanceLimit``, a number (percent) or a mapping ``{pct, abs, unit}``."""
        if isinstance(value, AcceptanceLimit):
            return value
        if isinstance(value, int | float) and not isinstance(value, bool):
            return cls(pct=float(value))
        if isinstance(value, Mapping):
            unknown = set(value) - {"pct", "abs", "unit"}
            if unknown:
                raise ValueError(f"unknown acceptance-limit keys {sorted(unknown)}")
            return cls(
                pct=None if value.get("pct") is None else float(value["pct"]),
                abs=None if value.get("abs") is None else float(value["abs"]),
                unit=str(value.get("unit", "")),
            )
        raise TypeError(f"cannot make an acceptance limit from {value!r}")

    def effective_abs(self, rd: Any, combine: str = "both") -> np.ndarray:
        """Effective absolute limit at reference value(s) ``rd`` (see the class docstring)."""
        rd = np.abs(np.asarray(rd, dtype=float))
        parts = []
        if self.pct is not None:
            parts.append(self.pct / 100.0 * rd)
        if self.abs is not None:
            parts.append(np.full_like(rd, self.abs))
        if len(parts) == 1:
            return parts[0]
        if combine == "both":
            return np.minimum(*parts)
        if combine == "either":
            return np.maximum(*parts)
        raise ValueError(f"combine must be 'both' or 'either', got {combine!r}")

    def text(self) -> str:
        """Display form as in Table 10: ``+-5``, ``+-5 (+-25 K)`` or ``+-25 K``."""
        unit = f" {self.unit}" if self.unit else ""
        if self.pct is not None and self.abs is not None:
            return f"±{self.pct:g} (±{self.abs:g}{unit})"
        if self.pct is not None:
            return f"±{self.pct:g}"
        return f"±{self.abs:g}{unit}"


def _predictions(predicted: Any, rows: pd.DataFrame) -> np.ndarray:
    if isinstance(predicted, pd.DataFrame):
        col = "predicted" if "predicted" in predicted.columns else "value"
        return keyed_values(predicted, rows, col)
    return keyed_values(predicted, rows, "predicted")


def _check_reference(reference: pd.DataFrame) -> pd.DataFrame:
    need = {"output", "condition", "value"}
    missing = need - set(reference.columns)
    if missing:
        raise ValueError(f"reference table lacks columns {sorted(missing)}")
    ref = reference.reset_index(drop=True).copy()
    if "status" not in ref.columns:
        ref["status"] = "unknown"
    bad = sorted(set(ref["status"]) - set(REFERENCE_STATUSES) - {"unknown"})
    if bad:
        raise ValueError(f"reference status must be one of {REFERENCE_STATUSES}, got {bad}")
    if ref.duplicated(["output", "condition"]).any():
        dup = ref.loc[ref.duplicated(["output", "condition"]), ["output", "condition"]]
        raise ValueError(f"duplicate reference rows (output, condition): {dup.values.tolist()}")
    return ref


def percentage_validation(
    reference: pd.DataFrame,
    predicted: Any,
    limits: Mapping[str, AcceptanceLimit | Mapping | float],
    combine: str = "both",
) -> pd.DataFrame:
    """Percentage error of every reference row and its pass/fail against the acceptance limit.

    ``E = (OP - RD)/RD * 100`` (Eq. 2 of Jeon & Theotokatos 2024); a row passes when
    ``|OP - RD| <= L_eff(RD)`` with the effective limit of :meth:`AcceptanceLimit.effective_abs`
    (equivalently ``|E| <= 100 L_eff / |RD|``), up to a relative slack of 1e-12 for rounding.

    Parameters
    ----------
    reference:
        Reference table (columns ``output``, ``condition``, ``value``, optional ``status``,
        ``unit``, ``source``).
    predicted:
        Model predictions: a DataFrame with ``output``, ``condition`` and ``predicted`` (or
        ``value``), or a mapping ``{(output, condition): value}``.
    limits:
        ``{output: AcceptanceLimit | {"pct": .., "abs": .., "unit": ..} | pct}``.
    combine:
        ``"both"`` or ``"either"``, how a limit given in percent and in absolute units is
        combined (see :class:`AcceptanceLimit`).

    Returns
    -------
    pandas.DataFrame
        One row per reference row, columns:

        ``output``, ``condition``, ``status`` (of the reference value), ``reference`` (RD),
        ``predicted`` (OP), ``error_pct`` (E, Eq. 2), ``error_abs`` (OP - RD), ``limit_pct``,
        ``limit_abs`` (as given, NaN when absent), ``limit_text`` (Table 10 form),
        ``limit_eff_abs`` and ``limit_eff_pct`` (the limit applied at this RD),
        ``governing`` (``"pct"`` or ``"abs"``: which limit is the effective one),
        ``margin_pct`` (``limit_eff_pct - |E|``, negative when failing), ``passed`` (bool) and
        ``note`` (why a row could not be judged, else empty).  Rows without a prediction or
        without a limit fail with a note.
    """
    ref = _check_reference(reference)
    lim = {k: AcceptanceLimit.coerce(v) for k, v in limits.items()}
    op = _predictions(predicted, ref)
    rd = ref["value"].to_numpy(dtype=float)
    e_pct = percentage_error(op, rd)
    e_abs = op - rd
    n = len(ref)
    lim_pct = np.full(n, np.nan)
    lim_abs = np.full(n, np.nan)
    eff = np.full(n, np.nan)
    governing = np.full(n, "", dtype=object)
    texts = np.full(n, "", dtype=object)
    notes = np.full(n, "", dtype=object)
    for i, out in enumerate(ref["output"]):
        if out not in lim:
            notes[i] = f"no acceptance limit for {out!r}"
            continue
        L = lim[out]
        lim_pct[i] = np.nan if L.pct is None else L.pct
        lim_abs[i] = np.nan if L.abs is None else L.abs
        texts[i] = L.text()
        eff[i] = L.effective_abs(rd[i], combine)
        if L.pct is not None and L.abs is not None:
            from_pct = L.pct / 100.0 * abs(rd[i])
            pick_pct = from_pct <= L.abs if combine == "both" else from_pct >= L.abs
            governing[i] = "pct" if pick_pct else "abs"
        else:
            governing[i] = "pct" if L.pct is not None else "abs"
        if not np.isfinite(op[i]):
            notes[i] = "no prediction"
    with np.errstate(divide="ignore", invalid="ignore"):
        eff_pct = np.where(rd != 0, eff / np.abs(rd) * 100.0, np.nan)
    passed = np.isfinite(e_abs) & np.isfinite(eff) & (np.abs(e_abs) <= eff * (1 + _LIMIT_RTOL))
    out = pd.DataFrame(
        {
            "output": ref["output"].to_numpy(),
            "condition": ref["condition"].to_numpy(),
            "status": ref["status"].to_numpy(),
            "reference": rd,
            "predicted": op,
            "error_pct": e_pct,
            "error_abs": e_abs,
            "limit_pct": lim_pct,
            "limit_abs": lim_abs,
            "limit_text": texts,
            "limit_eff_abs": eff,
            "limit_eff_pct": eff_pct,
            "governing": governing,
            "margin_pct": eff_pct - np.abs(e_pct),
            "passed": passed,
            "note": notes,
        }
    )
    if "unit" in ref.columns:
        out.insert(3, "unit", ref["unit"].to_numpy())
    return out


def validation_summary(rows: pd.DataFrame) -> pd.DataFrame:
    """Per-parameter summary of :func:`percentage_validation` rows.

    A parameter (output) passes when every one of its rows (every condition) passes; this is
    the unit of the paper's "partial validation" (Section 5.4.1: "validation of only specific
    parameters").

    Returns
    -------
    pandas.DataFrame
        Index ``output``; columns ``n_rows``, ``n_passed``, ``max_abs_error_pct``,
        ``worst_condition`` (condition of the largest ``|E|``), ``statuses`` (the distinct
        reference statuses, comma-separated) and ``passed`` (bool).
    """
    recs = []
    for out, g in rows.groupby("output", sort=False):
        ae = g["error_pct"].abs()
        worst = g["condition"].iloc[int(np.nanargmax(ae.to_numpy()))] if ae.notna().any() else None
        recs.append(
            {
                "output": out,
                "n_rows": len(g),
                "n_passed": int(g["passed"].sum()),
                "max_abs_error_pct": float(ae.max()) if ae.notna().any() else np.nan,
                "worst_condition": worst,
                "statuses": ",".join(sorted(set(map(str, g["status"])))),
                "passed": bool(g["passed"].all()),
            }
        )
    return pd.DataFrame(recs).set_index("output")


def validation_verdict(rows: pd.DataFrame, vv20: pd.DataFrame | None = None) -> tuple[str, str]:
    """Verdict and reason of the validation step from :func:`percentage_validation` rows.

    ``"pass"`` when every parameter passes at every condition, ``"fail"`` when no parameter
    passes, ``"partial"`` otherwise (paper Section 5.4.1: "For cases where validation of only
    specific parameters is achieved, the DT is considered partially validated").  No rows gives
    ``"not assessed"``.  The reason names the failing parameters, the worst error, how many rows
    rest on ``derived``, ``estimated`` or ``synthetic`` reference values and, when ``vv20`` rows
    are given, the rows whose error V&V 20 finds real.

    Returns
    -------
    (verdict, reason)
    """
    if rows is None or len(rows) == 0:
        return NOT_ASSESSED, "no reference data"
    summ = validation_summary(rows)
    verdict = verdict_from_flags(summ["passed"])
    parts = [f"{int(summ['passed'].sum())}/{len(summ)} parameters within limits"]
    failing = summ.index[~summ["passed"]].tolist()
    if failing:
        bits = [
            f"{o} (max |E| {fmt_num(summ.loc[o, 'max_abs_error_pct'])} % at "
            f"{summ.loc[o, 'worst_condition']})"
            for o in failing
        ]
        parts.append("outside: " + ", ".join(bits))
    ae = rows["error_pct"].abs()
    if ae.notna().any():
        i = int(np.nanargmax(ae.to_numpy()))
        parts.append(
            f"max |E| {fmt_num(ae.iloc[i])} % ({rows['output'].iloc[i]} at "
            f"{rows['condition'].iloc[i]})"
        )
    soft = rows["status"].isin(["derived", "estimated", "synthetic"])
    if soft.any():
        counts = rows.loc[soft, "status"].value_counts()
        parts.append(
            "reference not measured for "
            + ", ".join(f"{int(c)} row(s) {s}" for s, c in counts.items())
        )
    notes = rows.loc[rows["note"].astype(str) != "", "note"]
    if len(notes):
        parts.append("; ".join(sorted(set(notes))))
    if vv20 is not None and len(vv20):
        parts.append(vv20_summary(vv20))
    return verdict, "; ".join(parts)


def vv20_summary(vv20: pd.DataFrame) -> str:
    """One sentence on :func:`vv20_validation` rows that counts every verdict.

    Rows whose error is real are named; rows that are *not assessable* (an uncertainty term
    unknown while ``|E|`` exceeds the known part of ``U_val``, or no prediction) are counted and
    named with ``|E| / U_val(known)`` and the missing terms, so that they are never read as
    "within the uncertainty". "No row shows an error beyond the validation uncertainty" is said
    only when every row is within it.
    """
    n = len(vv20)
    verdicts = vv20["verdict"].astype(str)
    real = vv20[verdicts == VV20_EXCEEDS]
    unknown = vv20[verdicts.str.startswith("not assessable")]
    within = int((verdicts == VV20_WITHIN).sum())
    if within == n:
        return f"V&V 20: no row shows an error beyond the validation uncertainty ({n}/{n} within)"
    bits = [f"{within}/{n} rows within the validation uncertainty"]
    if len(real):
        bits.append(
            f"model error real for {len(real)}: "
            + ", ".join(f"{o}@{c}" for o, c in zip(real["output"], real["condition"], strict=True))
        )
    if len(unknown):
        named = []
        for r in unknown.itertuples():
            ratio = getattr(r, "E_over_U", np.nan)
            miss = getattr(r, "missing", "") or "prediction"
            what = f"{fmt_num(ratio, 2)}x U_val of the known terms" if np.isfinite(ratio) else ""
            named.append(
                f"{r.output}@{r.condition} ({', '.join(x for x in (what, f'{miss} unknown') if x)})"
            )
        bits.append(
            f"{len(unknown)} not assessable (the error exceeds the known uncertainty and a term "
            "is unknown, so V&V 20 cannot tell model error from that term): " + ", ".join(named)
        )
    return "V&V 20: " + "; ".join(bits)


def table10(rows: pd.DataFrame, digits: int = 1) -> pd.DataFrame:
    """Table 10 layout: percentage errors, outputs × conditions, plus "Acceptable Error".

    Returns
    -------
    pandas.DataFrame
        Index ``output`` (in first-appearance order), one column per condition (in
        first-appearance order) holding ``error_pct`` rounded to ``digits``, and a last column
        ``Acceptable Error`` with the limit text (e.g. ``±5 (±25 K)``).
    """
    outputs = list(dict.fromkeys(rows["output"]))
    conds = list(dict.fromkeys(rows["condition"]))
    wide = rows.pivot(index="output", columns="condition", values="error_pct")
    wide = wide.reindex(index=outputs, columns=conds).round(digits)
    wide.columns = [str(c) for c in wide.columns]
    lim = rows.drop_duplicates("output").set_index("output")["limit_text"]
    wide["Acceptable Error"] = lim.reindex(outputs).to_numpy()
    return wide


def input_uncertainty(
    sensitivities: pd.DataFrame,
    u_x: Mapping[str, float],
    correlation: pd.DataFrame | None = None,
) -> pd.Series:
    """Input uncertainty of the simulation result propagated by sensitivity coefficients.

    ``u_input^2 = sum_i (dS/dx_i * u_xi)^2`` for independent inputs (ASME V&V 20-2009,
    Section 5, sensitivity-coefficient (local) method; first-order Taylor series as in the
    GUM).  With a correlation matrix ``rho`` the full form
    ``u_input^2 = sum_i sum_j (dS/dx_i)(dS/dx_j) rho_ij u_xi u_xj`` is used.

    Parameters
    ----------
    sensitivities:
        One row per result (any index, e.g. a MultiIndex ``(output, condition)``), one column
        per input ``x_i`` holding ``dS/dx_i`` in output units per input unit.
    u_x:
        ``{input: standard uncertainty}`` in input units; every sensitivity column needs one.
    correlation:
        Optional correlation matrix (DataFrame indexed and labelled by input names, unit
        diagonal); inputs missing from it are taken as uncorrelated.

    Returns
    -------
    pandas.Series
        ``u_input`` per row, same index as ``sensitivities``.
    """
    cols = list(sensitivities.columns)
    missing = [c for c in cols if c not in u_x]
    if missing:
        raise ValueError(f"no standard uncertainty u_x for inputs {missing}")
    s = sensitivities.to_numpy(dtype=float) * np.array([float(u_x[c]) for c in cols])
    if correlation is None:
        var = np.sum(s**2, axis=1)
    else:
        rho = np.eye(len(cols))
        for i, a in enumerate(cols):
            for j, b in enumerate(cols):
                if i != j and a in correlation.index and b in correlation.columns:
                    rho[i, j] = float(correlation.loc[a, b])
        if not np.allclose(rho, rho.T):
            raise ValueError("correlation matrix must be symmetric")
        var = np.einsum("ri,ij,rj->r", s, rho, s)
    if np.any(var < -1e-12 * np.max(np.abs(var), initial=1.0)):
        raise ValueError(
            "negative propagated variance: correlation matrix not positive semidefinite"
        )
    return pd.Series(np.sqrt(np.maximum(var, 0.0)), index=sensitivities.index, name="u_input")


def vv20_validation(
    reference: pd.DataFrame,
    predicted: Any,
    u_num: Any = None,
    u_input: Any = None,
    u_D: Any = None,
    k: float = 2.0,
) -> pd.DataFrame:
    """ASME V&V 20 validation comparison of every reference row.

    Following ASME V&V 20-2009 (Sections 1-5 and 2-2 to 2-5):

    * comparison error ``E = S - D`` (simulation minus experimental/reference value);
    * ``E = delta_model + (delta_num + delta_input - delta_D)``, so the model error lies in
      ``delta_model in [E - k u_val, E + k u_val]`` at the coverage implied by ``k``;
    * validation uncertainty ``u_val = sqrt(u_num^2 + u_input^2 + u_D^2)`` (independent
      sources), with ``u_num`` from solution verification (e.g.
      :func:`seatwin.trust.verification.u_num_from_gci`), ``u_input`` propagated from the input
      uncertainties (:func:`input_uncertainty`) and ``u_D`` the reference's standard
      measurement uncertainty;
    * expanded ``U_val = k u_val``, default ``k = 2`` (about 95 % if the combined error were
      normal; V&V 20 makes no distributional assumption, so ``k`` is the user's choice).

    Verdict per row: ``|E| > U_val`` means the error exceeds what the uncertainties can
    explain, "error exceeds validation uncertainty (model error real)"; ``|E| <= U_val`` means
    "within what the data can tell" (the model error, if any, is not resolved by these data).

    Missing uncertainty terms (NaN) are treated as follows: ``u_val`` is computed from the known
    terms; because unknown terms can only enlarge ``u_val``, ``|E| <= k u_val(known)`` still
    gives "within what the data can tell", while ``|E| > k u_val(known)`` with missing terms
    gives ``"not assessable (... unknown)"``.  Pass zero explicitly for a term known to vanish
    (e.g. ``u_num = 0`` for a closed-form model).

    Parameters
    ----------
    reference:
        Reference table (``output``, ``condition``, ``value`` and optionally ``u_meas`` and
        ``status``).
    predicted:
        Predictions, as for :func:`percentage_validation`.
    u_num, u_input:
        Per-row standard uncertainties: scalar, mapping ``{(output, condition): u}`` or
        ``{output: u}``, Series or DataFrame (see :func:`seatwin.trust._util.keyed_values`).
    u_D:
        Overrides the reference's ``u_meas`` column when given.
    k:
        Coverage factor of the expanded uncertainty.

    Returns
    -------
    pandas.DataFrame
        Columns ``output``, ``condition``, ``status``, ``S``, ``D``, ``E`` (S - D), ``E_pct``
        (Eq. 2), ``u_num``, ``u_input``, ``u_D``, ``u_val``, ``k``, ``U_val`` (k u_val),
        ``E_over_U`` (|E| / U_val), ``delta_model_low``, ``delta_model_high`` (E -+ U_val),
        ``dominant`` (largest of the three terms), ``missing`` (unknown terms, comma-separated),
        ``model_error_real`` (bool, or ``pd.NA`` when not assessable) and ``verdict``.
    """
    if not (np.isfinite(k) and k > 0):
        raise ValueError(f"coverage factor k must be positive, got {k!r}")
    ref = _check_reference(reference)
    S = _predictions(predicted, ref)
    D = ref["value"].to_numpy(dtype=float)
    if u_D is None:
        u_D = ref["u_meas"] if "u_meas" in ref.columns else None
        uD = np.full(len(ref), np.nan) if u_D is None else np.asarray(u_D, dtype=float)
    else:
        uD = keyed_values(u_D, ref, "u_D")
    un = keyed_values(u_num, ref, "u_num")
    ui = keyed_values(u_input, ref, "u_input")
    terms = np.vstack([un, ui, uD])
    if np.any(terms[np.isfinite(terms)] < 0):
        raise ValueError("standard uncertainties must be >= 0")
    known = np.where(np.isfinite(terms), terms, 0.0)
    u_val = np.sqrt(np.sum(known**2, axis=0))
    U = k * u_val
    E = S - D
    names = np.array(["u_num", "u_input", "u_D"])
    verdicts, real, missing_txt, dominant = [], [], [], []
    for j in range(len(ref)):
        miss = names[~np.isfinite(terms[:, j])]
        missing_txt.append(",".join(miss))
        dominant.append(names[int(np.argmax(known[:, j]))] if u_val[j] > 0 else "")
        if not np.isfinite(E[j]):
            verdicts.append("not assessable (no prediction)")
            real.append(pd.NA)
        elif abs(E[j]) <= U[j] * (1 + _LIMIT_RTOL):
            verdicts.append(VV20_WITHIN)
            real.append(False)
        elif len(miss):
            verdicts.append(f"not assessable ({', '.join(miss)} unknown)")
            real.append(pd.NA)
        else:
            verdicts.append(VV20_EXCEEDS)
            real.append(True)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.abs(E) / U
    return pd.DataFrame(
        {
            "output": ref["output"].to_numpy(),
            "condition": ref["condition"].to_numpy(),
            "status": ref["status"].to_numpy(),
            "S": S,
            "D": D,
            "E": E,
            "E_pct": percentage_error(S, D),
            "u_num": un,
            "u_input": ui,
            "u_D": uD,
            "u_val": u_val,
            "k": float(k),
            "U_val": U,
            "E_over_U": ratio,
            "delta_model_low": E - U,
            "delta_model_high": E + U,
            "dominant": dominant,
            "missing": missing_txt,
            "model_error_real": pd.array(real, dtype="boolean"),
            "verdict": verdicts,
        }
    )
