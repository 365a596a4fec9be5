"""The validation step of an assessment: the model at the reference operating points.

:func:`_validation_step` evaluates the model at the distinct conditions of the reference data,
compares with the percentage criterion (Eq. 2, Table 10) and, when the study gives input
standard uncertainties, with ASME V&V 20: the input uncertainty from the evaluator's
``sensitivity`` kind, evaluated through the runner by :class:`SensitivityEvaluator`, and
``u_num`` from numerical verification where it ran (:func:`_u_num`).  It also lists where the
declared validated envelope is wider than the reference data (:func:`envelope_extrapolation`)
and where the reference points differ from the validation case's levels
(:func:`points_off_levels`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from itertools import product
from typing import Any

import numpy as np
import pandas as pd
from seatwin.studies import ModelSpec, get_evaluator

from ._util import fmt_num
from .assess_points import _num_key, _reference_points
from .assess_run import _Runner
from .spec_types import StudySpec
from .validation import input_uncertainty, percentage_validation, vv20_validation

__all__ = [
    "SENSITIVITY_FILE",
    "VALIDATION_FILE",
    "SensitivityEvaluator",
    "envelope_extrapolation",
    "points_off_levels",
    "sensitivity_evaluator",
    "sensitivity_name",
]

#: Result file of the validation step (model at the reference operating points).
VALIDATION_FILE = "validation.parquet"
#: Result file of the sensitivities at the reference points (V&V 20 input uncertainty).
SENSITIVITY_FILE = "validation_sensitivity.parquet"


def sensitivity_name(output: str, wrt: str) -> str:
    """Column name of ``d output / d wrt`` in the evaluator protocol: ``"d(OUT)/d(PARAM)"``."""
    return f"d({output})/d({wrt})"


# --------------------------------------------------------------------------------------------
# Sensitivities through the runner
class SensitivityEvaluator:
    """Evaluator exposing another evaluator's ``d(OUT)/d(PARAM)`` columns as its outputs.

    The batch runner keeps only the requested outputs of an evaluator; the ``sensitivity`` kind
    of :class:`seatwin.assembly.evaluation.ModelEvaluator` returns the derivative columns
    ``d(OUT)/d(PARAM)`` beside the outputs.  This wrapper (built by
    :func:`sensitivity_evaluator` in every worker) names them as outputs so that they go
    through :func:`~seatwin.studies.run_study` (parallel, resumable).  A derivative the
    inner evaluator does not return is NaN.
    """

    kinds = ("steady", "sensitivity")

    def __init__(self, model: Mapping[str, Any], outputs: Sequence[str], wrt: Sequence[str]):
        self.inner = get_evaluator(
            ModelSpec(model["factory"], dict(model.get("kwargs", {})), model.get("model_hash"))
        )
        self.input_names = list(self.inner.input_names)
        self.required_inputs = list(getattr(self.inner, "required_inputs", ()) or ())
        self.base_outputs = list(outputs)
        self.wrt = list(wrt)
        self.output_names = [sensitivity_name(o, p) for o in self.base_outputs for p in self.wrt]
        self.model_hash = getattr(self.inner, "model_hash", None)

    def evaluate_chunk(
        self, inputs: pd.DataFrame, kind: str, outputs: list[str], seeds: np.ndarray
    ) -> pd.DataFrame:
        """The inner evaluator's ``sensitivity`` kind; returns the requested derivatives."""
        raw = self.inner.evaluate_chunk(inputs, "sensitivity", self.base_outputs, seeds)
        out = pd.DataFrame(index=raw.index)
        for c in outputs:
            out[c] = raw[c].to_numpy(dtype=float) if c in raw.columns else np.nan
        out["status"] = raw["status"].to_numpy()
        out["message"] = raw["message"].to_numpy() if "message" in raw.columns else ""
        return out


def sensitivity_evaluator(
    model: Mapping[str, Any], outputs: Sequence[str], wrt: Sequence[str]
) -> SensitivityEvaluator:
    """Factory for ``ModelSpec("seatwin.trust.assess:sensitivity_evaluator", ...)``.

    ``model`` is :meth:`ModelSpec.to_dict` of the model; ``outputs`` and ``wrt`` are the model's
    names of the outputs and of the parameters to differentiate with respect to.
    """
    return SensitivityEvaluator(model, outputs, wrt)


# --------------------------------------------------------------------------------------------
# The step
def _u_num(
    spec: StudySpec, ref: pd.DataFrame, outs: Sequence[str], num: dict | None
) -> tuple[dict, list[str], str]:
    """Per reference row ``u_num`` for V&V 20, its source, and a note for the reason.

    Preference: the ``u_num`` numerical verification computed at that condition; else the
    largest it computed for the output at other conditions (conservative stand-in); else the
    study's fixed ``[outputs.Y] u_num``; else unknown (NaN).
    """
    comp = {} if num is None else num["u_num"]
    largest: dict[str, float] = {}
    for (o, _), u in comp.items():
        if math.isfinite(u):
            largest[o] = max(u, largest.get(o, 0.0))
    u_num, src = {}, []
    used: dict[str, set] = {}
    for o, c in zip(ref["output"], ref["condition"], strict=True):
        fixed = spec.outputs[o].u_num
        v = comp.get((o, _num_key(c)))
        if o not in outs:
            u, s = np.nan, ""
        elif v is not None and math.isfinite(v):
            u, s = v, "numerical verification"
        elif o in largest:
            u, s = largest[o], "numerical verification (largest of its conditions)"
        elif fixed is not None:
            u, s = fixed, "study file"
            if o in {k[0] for k in comp}:
                s += " (numerical verification gave no GCI)"
        else:
            u, s = np.nan, "unknown"
        u_num[(o, c)] = u
        src.append(s)
        if s.startswith("numerical"):
            used.setdefault(o, set()).add(s)
    note = ""
    if used:
        note = "V&V 20 u_num from numerical verification (GCI/Fs) for " + ", ".join(used)
    return u_num, src, note


def envelope_extrapolation(spec: StudySpec, points: pd.DataFrame) -> list[str]:
    """Inputs whose declared validated ``[envelope]`` is wider than the reference data.

    The envelope should say where validation data exist; a declared range beyond the
    reference points' range is extrapolation, reported with both ranges (relative tolerance
    1e-9 of the range's magnitude for rounding).
    """
    out = []
    for name, (lo, hi) in spec.envelope.items():
        if name not in points.columns:
            out.append(
                f"{name}: declared validated envelope [{fmt_num(lo, 6)}, {fmt_num(hi, 6)}] but "
                "no reference point sets it"
            )
            continue
        v = points[name].to_numpy(dtype=float)
        v = v[np.isfinite(v)]
        if not len(v):
            continue
        dlo, dhi = float(v.min()), float(v.max())
        tol = 1e-9 * max(abs(lo), abs(hi), abs(dlo), abs(dhi), 1e-300)
        if lo < dlo - tol or hi > dhi + tol:
            out.append(
                f"{name}: declared validated envelope [{fmt_num(lo, 6)}, {fmt_num(hi, 6)}] is "
                f"wider than the reference data [{fmt_num(dlo, 6)}, {fmt_num(dhi, 6)}]: the rest "
                "is extrapolation, not validated"
            )
    return out


def points_off_levels(spec: StudySpec, points: pd.DataFrame) -> list[str]:
    """How the reference points (which validation evaluates) differ from the validation
    case's ``levels`` and ``fixed`` values: points not among the levels, levels without
    reference data. The points come from the ``[[reference]]`` rows, not from the case."""
    out = []
    for code, case in spec.cases.items():
        if case.kind != "validation":
            continue
        names = [n for n in case.levels if n in points.columns]
        if names:
            combos = {tuple(float(x) for x in c) for c in product(*[case.levels[n] for n in names])}
            have = set()
            off = []
            for cond, row in zip(
                points["condition"], points[names].to_numpy(dtype=float), strict=True
            ):
                key = tuple(float(x) for x in row)
                have.add(key)
                if not any(
                    all(
                        math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)
                        for a, b in zip(key, c, strict=True)
                    )
                    for c in combos
                ):
                    off.append(str(cond))
            if off:
                out.append(
                    f"validation points not among case {code}'s levels "
                    f"({', '.join(f'{n} = {list(case.levels[n])}' for n in names)}): "
                    + ", ".join(off)
                )
            missing = [
                ",".join(f"{n}={v:g}" for n, v in zip(names, c, strict=True))
                for c in sorted(combos)
                if not any(
                    all(
                        math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)
                        for a, b in zip(c, k, strict=True)
                    )
                    for k in have
                )
            ]
            if missing:
                out.append(
                    f"levels of case {code} without reference data (not evaluated): "
                    + ", ".join(missing)
                )
        for n, v in case.fixed.items():
            if n in points.columns and not np.allclose(
                points[n].to_numpy(dtype=float), v, rtol=1e-9
            ):
                out.append(
                    f"reference conditions set {n} away from case {code}'s fixed value {v:g}"
                )
    return out


def _validation_step(
    spec: StudySpec, runner: _Runner, ref: pd.DataFrame, num: dict | None = None
) -> dict:
    if len(ref) == 0:
        return {"rows": None, "vv20": None, "skipped": "no reference data", "points": 0}
    pts = _reference_points(spec, ref)
    design = pts.drop(columns=["condition"])
    res = runner.run(VALIDATION_FILE, design, list(spec.outputs), "validation")
    ok = (res["status"] == "converged").to_numpy()
    pred = pd.DataFrame(
        [
            {
                "output": o,
                "condition": c,
                "predicted": float(res[o].iloc[k]) if ok[k] else np.nan,
            }
            for k, c in enumerate(pts["condition"])
            for o in spec.outputs
        ]
    )
    rows = percentage_validation(ref, pred, spec.limits, combine=spec.acceptance.combine)
    info: dict[str, Any] = {
        "rows": rows,
        "vv20": None,
        "skipped": None,
        "points": len(pts),
        "failed": int((~ok).sum()),
        "design": pts,
        "extrapolation": envelope_extrapolation(spec, pts),
        "off_levels": points_off_levels(spec, pts),
    }
    u_x = {n: float(i.u) for n, i in spec.inputs.items() if i.u is not None}
    if not u_x:
        info["skipped"] = "V&V 20 skipped: the study gives no input standard uncertainty u"
        return info
    kinds = getattr(runner.evaluator, "kinds", None)
    if kinds is not None and "sensitivity" not in kinds:
        info["skipped"] = (
            f"V&V 20 skipped: the model's evaluator offers no 'sensitivity' kind (kinds: "
            f"{', '.join(kinds)}), so the input uncertainty cannot be propagated"
        )
        return info
    outs = [o for o in spec.outputs if o in set(ref["output"])]
    wrt = list(u_x)
    # the factory by its path at seatwin.trust.assess (re-exported there): the path is part of
    # the model version that step files record (seatwin.studies.runner)
    sens_model = ModelSpec(
        "seatwin.trust.assess:sensitivity_evaluator",
        {
            "model": runner.model.to_dict(),
            "outputs": [runner.out_map[o] for o in outs],
            "wrt": [runner.in_map[i] for i in wrt],
        },
    )
    names = {
        sensitivity_name(runner.out_map[o], runner.in_map[i]): sensitivity_name(o, i)
        for o in outs
        for i in wrt
    }
    sres = runner.run(
        SENSITIVITY_FILE,
        design,
        list(names.values()),
        "validation sensitivities",
        model=sens_model,
        rename_out={v: k for k, v in names.items()},
    )
    sok = (sres["status"] == "converged").to_numpy()
    cols = list(names.values())
    if not np.isfinite(sres.loc[sok, cols].to_numpy(dtype=float)).any():
        msg = "; ".join(sorted(set(sres["message"].astype(str)) - {""}))[:300]
        info["skipped"] = (
            "V&V 20 skipped: the evaluator's sensitivity kind gave no d(OUT)/d(PARAM) columns "
            f"for {', '.join(wrt)}" + (f" ({msg})" if msg else "")
        )
        return info
    u_in = {}
    partial = []
    for o in outs:
        S = sres[[sensitivity_name(o, i) for i in wrt]].copy()
        S.columns = wrt
        S.loc[~sok] = np.nan
        if S.isna().any().any():
            partial.append(o)
        u = input_uncertainty(S, u_x)
        u_in.update({(o, c): float(v) for c, v in zip(pts["condition"], u, strict=True)})
    u_num, u_src, info["u_num_note"] = _u_num(spec, ref, outs, num)
    vv = vv20_validation(ref, pred, u_num=u_num, u_input=u_in, k=spec.acceptance.k)
    vv.insert(int(vv.columns.get_loc("u_num")) + 1, "u_num_source", u_src)
    info["vv20"] = vv
    if partial:
        info["skipped"] = (
            "V&V 20: input uncertainty unknown where a sensitivity is missing (outputs "
            f"{', '.join(partial)})"
        )
    return info
