"""Validating a study file into a :class:`~seatwin.trust.spec_types.StudySpec`.

:func:`load_spec` reads a file and :func:`parse_spec` a text; both read the TOML
(:mod:`seatwin.trust.spec_toml`) and check it section by section against the schema
(:data:`seatwin.trust.spec_schema.FIELDS`): :func:`_build` calls one function per section
(``[model]``, ``[inputs]``, ``[outputs]``, ``[[reference]]``, ``[tradeoffs]``,
``[acceptance]``, ``[envelope]``, ``[cases]``, ``[verification.numerical]``), each recording
every problem with its key and line, and raises :class:`~seatwin.trust.spec_toml.SpecError`
listing them all.  The ``[model]`` table is checked as text only: a factory seatwin does not
ship is refused here, before anything could import it.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .spec_schema import (
    CASE_KINDS,
    DEFAULT_DESIGN,
    DESIGNS,
    DISTRIBUTIONS,
    INPUT_KINDS,
    SCHEMA,
    SCOPES,
    _allowed,
)
from .spec_toml import (
    SpecError,
    SpecIssue,
    _ChainIndex,
    _Checker,
    _extended,
    _is_num,
    _LineIndex,
    _tname,
    _toml,
)
from .spec_types import (
    Acceptance,
    CaseSpec,
    ConservationSpec,
    InputSpec,
    NumericalSpec,
    OutputSpec,
    ReferenceRow,
    StudySpec,
)
from .validation import REFERENCE_STATUSES, AcceptanceLimit

__all__ = ["load_spec", "parse_spec"]


def load_spec(path: str | os.PathLike) -> StudySpec:
    """Read and validate a TOML study file (never executes code).

    A file with ``extend = "base.toml"`` (relative to the file) is the base file changed by
    this one's keys: tables are merged key by key, any other value replaces the base's (so
    ``[[reference]]`` given here replaces the base's rows).  Bases may extend further files.

    Raises
    ------
    SpecError
        With every problem, each naming its key and line (and file, for a base's line).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise SpecError(str(p), [SpecIssue("<file>", None, f"cannot read: {exc}")]) from exc
    return parse_spec(text, source=str(p))


def parse_spec(text: str, source: str = "<string>") -> StudySpec:
    """Parse and validate the TOML text of a study file; see :func:`load_spec`.

    ``extend`` paths are relative to ``source``'s folder (the working directory for a text
    without a file).
    """
    raw = _toml(text, source, source)
    index = _LineIndex(text)
    if "extend" in raw:
        chain: list = [(None, index)]
        own = str(Path(source).resolve()) if source not in ("<string>", "") else source
        raw = _extended(raw, source, source, chain, (own,))
        ck = _Checker(_ChainIndex(chain))
    else:
        ck = _Checker(index)
    spec = _build(raw, ck, source)
    if ck.issues:
        raise SpecError(source, ck.issues)
    assert spec is not None
    return spec


def _build(raw: dict, ck: _Checker, source: str) -> StudySpec | None:
    ck.table(raw, (), _allowed(""), required=("inputs", "outputs"))
    if "schema" in raw and raw["schema"] != SCHEMA:
        ck.err(("schema",), f"expected {SCHEMA!r}, got {raw['schema']!r}")

    st = ck.table(raw.get("study", {}), ("study",), _allowed("study"))
    name = ck.string(st, "name", ("study",), default="study")
    desc = ck.string(st, "description", ("study",), default="")
    version = ck.string(st, "version", ("study",), default="")
    cond_in = ck.string(st, "condition_input", ("study",))
    model = _model(raw.get("model", {}), ck)

    inputs = _inputs(raw.get("inputs", {}), ck)
    if cond_in is not None and cond_in not in inputs:
        ck.err(("study", "condition_input"), f"{cond_in!r} is not a declared input")
    outputs = _outputs(raw.get("outputs", {}), ck)
    reference = _reference(raw.get("reference", []), ck, inputs, outputs, cond_in)
    tradeoffs = _tradeoffs(raw.get("tradeoffs", {}), ck, inputs, outputs)
    tsrc = ck.table(raw.get("tradeoff_sources", {}), ("tradeoff_sources",), set(tradeoffs))
    tsrc = {k: ck.string(tsrc, k, ("tradeoff_sources",), default="") for k in tsrc}
    acceptance = _acceptance(raw.get("acceptance", {}), ck, outputs, reference)
    envelope = _envelope(raw.get("envelope", {}), ck, inputs)
    cases = _cases(raw.get("cases", {}), ck, inputs)
    vt = ck.table(raw.get("verification", {}), ("verification",), {"numerical"})
    numerical = None
    if "numerical" in vt:
        numerical = _numerical(vt["numerical"], ck, inputs, outputs, reference, cond_in)
    if ck.issues:
        return None
    return StudySpec(
        name=name,
        description=desc,
        version=version,
        condition_input=cond_in,
        model=model,
        inputs=inputs,
        outputs=outputs,
        reference=tuple(reference),
        tradeoffs=tradeoffs,
        tradeoff_sources=tsrc,
        acceptance=acceptance,
        envelope=envelope,
        cases=cases,
        source=source,
        numerical=numerical,
    )


def _model(raw: Any, ck: _Checker) -> dict:
    """``[model]``: ``name`` (registered model or entry point), ``factory`` (one of seatwin's
    own evaluator factories), ``kwargs`` (table), ``model_hash`` (str).

    Checked as text only: a factory or builder that seatwin does not ship is an error here,
    before anything could import it (:func:`seatwin.trust.models.check_file_model`).
    """
    p = ("model",)
    t = ck.table(raw, p, _allowed("model"))
    name = ck.string(t, "name", p)
    if name is not None and not re.fullmatch(r"[A-Za-z0-9_][\w.\-]*", name):
        ck.err(
            (*p, "name"),
            f"expected the name of a registered model or installed entry point, got {name!r}",
        )
    factory = ck.string(t, "factory", p)
    if name is not None and factory is not None:
        ck.err((*p, "factory"), "give name or factory, not both")
    if "kwargs" in t and not isinstance(t["kwargs"], dict):
        ck.err((*p, "kwargs"), f"expected a table of keyword arguments, got {_tname(t['kwargs'])}")
    ck.string(t, "model_hash", p)
    if factory is not None or isinstance(t.get("kwargs"), dict):
        from .models import check_file_model

        for msg in check_file_model(t):
            key = "factory" if msg.startswith("factory") else "kwargs"
            ck.err((*p, key), msg)
    return dict(t)


def _inputs(raw: Any, ck: _Checker) -> dict[str, InputSpec]:
    path = ("inputs",)
    if not isinstance(raw, dict) or not raw:
        ck.err(path, "expected at least one [inputs.<name>] table")
        return {}
    allowed = _allowed("inputs.<name>")
    out = {}
    for name, t in raw.items():
        p = (*path, name)
        t = ck.table(t, p, allowed, required=("kind",))
        kind = ck.string(t, "kind", p, choices=INPUT_KINDS, default="environment")
        low = ck.num(t, "low", p)
        high = ck.num(t, "high", p)
        mean = ck.num(t, "mean", p)
        sd = ck.num(t, "sd", p, positive=True)
        mode = ck.num(t, "mode", p)
        dist = ck.string(t, "distribution", p, choices=DISTRIBUTIONS)
        if dist is None and "distribution" not in t and (low is not None or high is not None):
            dist = "uniform"
        if dist == "uniform" or dist == "triangular":
            for k, v in (("low", low), ("high", high)):
                if v is None and k not in t:
                    ck.err((*p, k), f"missing (required for distribution {dist!r})")
            if low is not None and high is not None and not low < high:
                ck.err((*p, "high"), f"expected high > low, got low={low:g}, high={high:g}")
            for k in ("mean", "sd"):
                if k in t:
                    ck.err((*p, k), f"not used by distribution {dist!r}")
        if dist == "triangular":
            if mode is None and "mode" not in t:
                ck.err((*p, "mode"), "missing (required for distribution 'triangular')")
            elif (
                mode is not None
                and low is not None
                and high is not None
                and not (low <= mode <= high)
            ):
                ck.err((*p, "mode"), f"expected low <= mode <= high, got {mode:g}")
        elif "mode" in t:
            ck.err((*p, "mode"), "only used by distribution 'triangular'")
        if dist == "normal":
            for k in ("mean", "sd"):
                if k not in t:
                    ck.err((*p, k), "missing (required for distribution 'normal')")
            if low is not None and high is not None and not low < high:
                ck.err((*p, "high"), "expected high > low (truncation bounds)")
        if dist is None and ("mean" in t or "sd" in t):
            ck.err((*p, "distribution"), "missing: mean/sd given without distribution = 'normal'")
        nominal = ck.num(t, "nominal", p)
        u = ck.num(t, "u", p, nonneg=True)
        out[name] = InputSpec(
            name=name,
            kind=kind,
            unit=ck.string(t, "unit", p, default=""),
            description=ck.string(t, "description", p, default=""),
            distribution=dist,
            low=low,
            high=high,
            mean=mean,
            sd=sd,
            mode=mode,
            nominal=nominal,
            u=u,
            model_name=_model_name(t, p, ck),
        )
    _check_model_names(out, ("inputs",), ck)
    return out


def _model_name(t: dict, p: Sequence, ck: _Checker) -> str | None:
    v = ck.string(t, "model_name", p)
    if v is not None and not v.strip():
        ck.err((*p, "model_name"), "expected a non-empty string (the model's name)")
        return None
    return v


def _check_model_names(items: Mapping[str, Any], path: Sequence, ck: _Checker) -> None:
    seen: dict[str, str] = {}
    for name, item in items.items():
        key = item.model_key
        if key in seen:
            ck.err(
                (*path, name),
                f"maps to the model name {key!r} already used by {seen[key]!r}",
            )
        seen.setdefault(key, name)


def _outputs(raw: Any, ck: _Checker) -> dict[str, OutputSpec]:
    path = ("outputs",)
    if not isinstance(raw, dict) or not raw:
        ck.err(path, "expected at least one [outputs.<name>] table")
        return {}
    out = {}
    for name, t in raw.items():
        p = (*path, name)
        t = ck.table(t, p, _allowed("outputs.<name>"))
        out[name] = OutputSpec(
            name,
            ck.string(t, "unit", p, default=""),
            ck.string(t, "description", p, default=""),
            model_name=_model_name(t, p, ck),
            resolution=ck.num(t, "resolution", p, nonneg=True, default=0.0),
            u_num=ck.num(t, "u_num", p, nonneg=True),
        )
    _check_model_names(out, path, ck)
    return out


def _reference(raw: Any, ck: _Checker, inputs: dict, outputs: dict, cond_in: str | None) -> list:
    if not isinstance(raw, list):
        ck.err(("reference",), f"expected an array of tables [[reference]], got {_tname(raw)}")
        return []
    allowed = _allowed("reference")
    rows, seen = [], {}
    for i, t in enumerate(raw):
        p = ("reference", i)
        t = ck.table(t, p, allowed, required=("output", "condition", "value", "status"))
        out = ck.string(t, "output", p)
        if out is not None and out not in outputs:
            ck.err((*p, "output"), f"{out!r} is not a declared output ({', '.join(outputs)})")
        value = ck.num(t, "value", p)
        status = ck.string(t, "status", p, choices=REFERENCE_STATUSES)
        u = ck.num(t, "u_meas", p, nonneg=True)
        upct = ck.num(t, "u_meas_pct", p, nonneg=True)
        if "u_meas" in t and "u_meas_pct" in t:
            ck.err((*p, "u_meas_pct"), "give u_meas or u_meas_pct, not both")
        elif upct is not None and value is not None:
            u = abs(value) * upct / 100.0
        label, at = _condition(t.get("condition"), (*p, "condition"), ck, inputs, cond_in)
        key = (out, repr(label))
        if out is not None and "condition" in t:
            if key in seen:
                ck.err(
                    p,
                    f"duplicate reference for output {out!r} at condition {label!r} "
                    f"(first at reference[{seen[key]}])",
                )
            seen.setdefault(key, i)
        if out is None or out not in outputs or value is None or status is None:
            continue
        rows.append(
            ReferenceRow(out, label, at, value, u, status, ck.string(t, "source", p, default=""))
        )
    return rows


def _condition(
    cond: Any, p: Sequence, ck: _Checker, inputs: dict, cond_in: str | None
) -> tuple[Any, dict[str, float]]:
    """``(label, {input: value})`` of a condition: a scalar for ``cond_in`` or an inline table."""
    at: dict[str, float] = {}
    label: Any = cond
    if cond is None:
        return None, at
    if isinstance(cond, dict):
        for k, v in cond.items():
            if k not in inputs:
                ck.err((*p, k), f"{k!r} is not a declared input")
            elif not _is_num(v):
                ck.err((*p, k), f"expected a number, got {v!r}")
            else:
                at[k] = float(v)
        label = ",".join(f"{k}={v:g}" for k, v in at.items())
    elif _is_num(cond) or isinstance(cond, str):
        if cond_in is None:
            ck.err(
                p,
                "a scalar condition needs study.condition_input (the input it sets); "
                "or write an inline table such as {load_pct = 100}",
            )
        elif _is_num(cond):
            at[cond_in] = float(cond)
        else:
            ck.err(p, f"expected a number for {cond_in}, got {cond!r}")
    else:
        ck.err(p, f"expected a number, string or inline table, got {cond!r}")
    return label, at


def _numerical(
    raw: Any, ck: _Checker, inputs: dict, outputs: dict, reference: list, cond_in: str | None
) -> NumericalSpec | None:
    """``[verification.numerical]`` (see the module docstring)."""
    p = ("verification", "numerical")
    allowed = _allowed("verification.numerical")
    t = ck.table(raw, p, allowed)
    n_issues = len(ck.issues)
    keyword = ck.string(t, "keyword", p)
    if keyword is not None and not re.fullmatch(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*", keyword):
        ck.err((*p, "keyword"), f"expected a keyword name such as 'n_intervals', got {keyword!r}")
    kind = ck.string(t, "level_kind", p, choices=("count", "size"), default="count")
    levels: tuple = ()
    lv = t.get("levels")
    if keyword is not None and lv is None:
        ck.err((*p, "levels"), "missing: at least three values of the keyword (required)")
    if lv is not None:
        if keyword is None and "keyword" not in t:
            ck.err((*p, "keyword"), "missing: levels need the keyword they are values of")
        if not (isinstance(lv, list) and all(_is_num(x) and x > 0 for x in lv)):
            ck.err((*p, "levels"), f"expected an array of positive numbers, got {lv!r}")
        elif len(lv) < 3:
            ck.err(
                (*p, "levels"),
                f"expected at least three levels (observed order needs three), got {lv!r}",
            )
        elif len({float(x) for x in lv}) != len(lv):
            ck.err((*p, "levels"), f"expected distinct levels, got {lv!r}")
        else:
            levels = tuple(lv)
    ratio = ck.num(t, "ratio", p)
    if ratio is not None and not ratio > 1:
        ck.err((*p, "ratio"), f"expected a refinement ratio > 1, got {ratio!r}")
        ratio = None
    if levels and kind is not None:
        from .numerical import level_sizes

        lvs, h = level_sizes(levels, kind)
        rs = h[1:] / h[:-1]
        if ratio is not None and not np.allclose(rs, ratio, rtol=1e-6, atol=0):
            ck.err(
                (*p, "ratio"),
                f"levels {lvs} (fine to coarse) have refinement ratios "
                f"{', '.join(f'{r:.6g}' for r in rs)}, not {ratio:g}; fix the levels or ratio",
            )
    production = t.get("production")
    if production is not None:
        if not _is_num(production):
            ck.err((*p, "production"), f"expected a number (one of levels), got {production!r}")
        elif levels and not any(math.isclose(production, x, rel_tol=1e-12) for x in levels):
            ck.err((*p, "production"), f"expected one of levels {list(levels)}, got {production!r}")
    gmax = ck.num(t, "gci_max_pct", p, positive=True)
    if keyword is not None and "gci_max_pct" not in t:
        ck.err((*p, "gci_max_pct"), "missing: acceptance limit on the relative GCI [%] (required)")
    fs = ck.num(t, "fs", p, positive=True, default=1.25)
    p_formal = ck.num(t, "p_formal", p, positive=True)
    outs = t.get("outputs", list(outputs))
    if not (isinstance(outs, list) and all(isinstance(o, str) for o in outs)):
        ck.err((*p, "outputs"), f"expected an array of output names, got {outs!r}")
        outs = []
    for o in outs:
        if o not in outputs:
            ck.err((*p, "outputs"), f"{o!r} is not a declared output ({', '.join(outputs)})")
    conds: list[tuple[Any, dict]] = []
    if "conditions" in t:
        cv = t["conditions"]
        if not isinstance(cv, list) or not cv:
            ck.err((*p, "conditions"), f"expected a non-empty array of conditions, got {cv!r}")
            cv = []
        for i, c in enumerate(cv):
            label, at = _condition(c, (*p, "conditions", i), ck, inputs, cond_in)
            if label is not None:
                conds.append((label, at))
    else:
        seen = set()
        for r in reference:
            if repr(r.condition) not in seen:
                seen.add(repr(r.condition))
                conds.append((r.condition, dict(r.at)))
        if not conds and keyword is not None:
            ck.err((*p, "conditions"), "missing: the study has no reference data to default to")
    labels = [repr(c[0]) for c in conds]
    if len(set(labels)) != len(labels):
        ck.err((*p, "conditions"), "lists a condition twice")
    cons = []
    ct = t.get("conservation", {})
    if not isinstance(ct, dict):
        ck.err((*p, "conservation"), f"expected a table {{residual = tol}}, got {_tname(ct)}")
        ct = {}
    for name, v in ct.items():
        cp = (*p, "conservation", name)
        if _is_num(v):
            v = {"tol": v}
        if not isinstance(v, dict):
            ck.err(cp, f"expected a tolerance (number >= 0) or {{tol = ..}}, got {v!r}")
            continue
        ck.table(
            v, cp, _allowed("verification.numerical.conservation.<residual>"), required=("tol",)
        )
        tol = ck.num(v, "tol", cp, nonneg=True)
        if tol is None:
            continue
        unit = ck.string(v, "unit", cp, default=outputs[name].unit if name in outputs else "")
        desc = ck.string(v, "description", cp, default="")
        cons.append(ConservationSpec(name, tol, unit or "", desc or ""))
    if keyword is None and not ct and "keyword" not in t:
        ck.err(p, "nothing to check: give keyword and levels, or conservation residuals")
    if len(ck.issues) > n_issues:
        return None
    return NumericalSpec(
        keyword=keyword,
        levels=levels,
        level_kind=kind or "count",
        ratio=ratio,
        production=production,
        gci_max_pct=gmax,
        fs=fs or 1.25,
        p_formal=p_formal,
        conditions=tuple(conds),
        outputs=tuple(outs),
        conservation=tuple(cons),
        description=ck.string(t, "description", p, default="") or "",
    )


def _tradeoffs(raw: Any, ck: _Checker, inputs: dict, outputs: dict) -> dict:
    t = ck.table(raw, ("tradeoffs",), set(inputs) | set(raw if isinstance(raw, dict) else {}))
    out: dict[str, dict[str, int]] = {}
    for inp, d in t.items():
        p = ("tradeoffs", inp)
        if inp not in inputs:
            ck.err(p, f"{inp!r} is not a declared input ({', '.join(inputs)})")
            continue
        d = ck.table(d, p, set(outputs))
        row = {}
        for o, s in d.items():
            if o not in outputs:
                continue
            if isinstance(s, bool) or s not in (1, -1) or not isinstance(s, int):
                ck.err(
                    (*p, o), f"expected +1 or -1 (direction of {o} when {inp} increases), got {s!r}"
                )
                continue
            row[o] = int(s)
        out[inp] = row
    return out


def _acceptance(raw: Any, ck: _Checker, outputs: dict, reference: list) -> Acceptance:
    p = ("acceptance",)
    t = ck.table(raw, p, _allowed("acceptance"))
    norm = ck.string(t, "ratio_normalisation", p, choices=("group", "pooled"), default="pooled")
    combine = ck.string(t, "combine", p, choices=("both", "either"), default="both")
    level = ck.num(t, "ci_level", p, default=0.95)
    if level is not None and not 0 < level < 1:
        ck.err((*p, "ci_level"), f"expected a number in (0, 1), got {level!r}")
    method = ck.string(t, "ci_method", p, choices=("bca", "percentile"), default="bca")
    n_boot = ck.integer(t, "n_boot", p, minimum=100, default=2000)
    rmax = ck.num(t, "uncertainty_ratio_max", p, positive=True, default=1.0)
    k = ck.num(t, "k", p, positive=True, default=2.0)
    limits: dict[str, AcceptanceLimit] = {}
    lt = t.get("limits", {})
    if not isinstance(lt, dict):
        ck.err((*p, "limits"), f"expected a table, got {_tname(lt)}")
        lt = {}
    for o, v in lt.items():
        lp = (*p, "limits", o)
        if o not in outputs:
            ck.err(lp, f"{o!r} is not a declared output ({', '.join(outputs)})")
            continue
        if _is_num(v):
            v = {"pct": v}
        if not isinstance(v, dict):
            ck.err(lp, f"expected {{pct = .., abs = ..}} or a number (percent), got {v!r}")
            continue
        ck.table(v, lp, _allowed("acceptance.limits.<output>"))
        pct = ck.num(v, "pct", lp, positive=True)
        ab = ck.num(v, "abs", lp, positive=True)
        if "pct" not in v and "abs" not in v:
            ck.err(lp, "expected pct and/or abs")
            continue
        if pct is None and ab is None:
            continue
        unit = ck.string(v, "unit", lp, default=outputs[o].unit)
        limits[o] = AcceptanceLimit(pct=pct, abs=ab, unit=unit or "")
    for o in dict.fromkeys(r.output for r in reference):
        if o not in lt:
            ck.err((*p, "limits", o), f"missing: output {o!r} has reference data but no limit")
    return Acceptance(
        limits,
        combine,
        level or 0.95,
        method,
        n_boot or 2000,
        rmax or 1.0,
        k or 2.0,
        norm or "pooled",
    )


def _envelope(raw: Any, ck: _Checker, inputs: dict) -> dict[str, tuple[float, float]]:
    t = ck.table(raw, ("envelope",), set(inputs) | set(raw if isinstance(raw, dict) else {}))
    out = {}
    for k, v in t.items():
        p = ("envelope", k)
        if k not in inputs:
            ck.err(p, f"{k!r} is not a declared input ({', '.join(inputs)})")
            continue
        if not (isinstance(v, list) and len(v) == 2 and all(_is_num(x) for x in v)):
            ck.err(p, f"expected [low, high], got {v!r}")
            continue
        if v[0] > v[1]:
            ck.err(p, f"expected low <= high, got {v!r}")
            continue
        out[k] = (float(v[0]), float(v[1]))
    return out


def _cases(raw: Any, ck: _Checker, inputs: dict) -> dict[str, CaseSpec]:
    if not isinstance(raw, dict):
        ck.err(("cases",), f"expected [cases.<code>] tables, got {_tname(raw)}")
        return {}
    allowed = _allowed("cases.<code>")
    out = {}
    for code, t in raw.items():
        p = ("cases", code)
        t = ck.table(t, p, allowed, required=("kind",))
        kind = ck.string(t, "kind", p, choices=CASE_KINDS)
        design = ck.string(
            t, "design", p, choices=DESIGNS, default=DEFAULT_DESIGN.get(kind or "", "grid")
        )
        vary: list[str] = []
        v = t.get("vary", [])
        if not (isinstance(v, list) and all(isinstance(x, str) for x in v)):
            ck.err((*p, "vary"), f"expected an array of input names, got {v!r}")
        else:
            for n in v:
                if n not in inputs:
                    ck.err((*p, "vary"), f"{n!r} is not a declared input ({', '.join(inputs)})")
                elif inputs[n].distribution is None:
                    ck.err(
                        (*p, "vary"),
                        f"input {n!r} has no range or distribution to sample "
                        f"(set inputs.{n}.low/high or distribution)",
                    )
                else:
                    vary.append(n)
            if len(set(v)) != len(v):
                ck.err((*p, "vary"), "lists an input twice")
        fixed: dict[str, float] = {}
        f = t.get("fixed", {})
        if not isinstance(f, dict):
            ck.err((*p, "fixed"), f"expected a table {{input = number}}, got {_tname(f)}")
            f = {}
        for n, x in f.items():
            if n not in inputs:
                ck.err((*p, "fixed", n), f"{n!r} is not a declared input")
            elif not _is_num(x):
                ck.err((*p, "fixed", n), f"expected a number, got {x!r}")
            else:
                fixed[n] = float(x)
        levels: dict[str, tuple[float, ...]] = {}
        lv = t.get("levels", {})
        if not isinstance(lv, dict):
            ck.err((*p, "levels"), f"expected a table {{input = [numbers]}}, got {_tname(lv)}")
            lv = {}
        for n, xs in lv.items():
            if n not in inputs:
                ck.err((*p, "levels", n), f"{n!r} is not a declared input")
            elif not (isinstance(xs, list) and xs and all(_is_num(x) for x in xs)):
                ck.err((*p, "levels", n), f"expected a non-empty array of numbers, got {xs!r}")
            else:
                levels[n] = tuple(float(x) for x in xs)
        for n in set(vary) & set(fixed) | set(vary) & set(levels) | set(fixed) & set(levels):
            ck.err(p, f"input {n!r} appears in more than one of vary/fixed/levels")
        samples = ck.integer(t, "samples", p, minimum=3)
        if design in ("lhs", "mc", "sobol"):
            if "samples" not in t:
                ck.err((*p, "samples"), f"missing (required integer >= 3 for design {design!r})")
            if not v and isinstance(v, list):
                ck.err((*p, "vary"), f"missing (design {design!r} needs inputs to sample)")
        elif design == "grid":
            if "samples" in t:
                ck.err((*p, "samples"), "not used by design 'grid' (the levels define the points)")
            if vary:
                ck.err((*p, "vary"), "design 'grid' does not sample; use levels or another design")
        separate = t.get("separate", False)
        if not isinstance(separate, bool):
            ck.err((*p, "separate"), f"expected true or false, got {separate!r}")
            separate = False
        if separate and design not in ("lhs", "mc"):
            ck.err((*p, "separate"), "only for designs 'lhs' and 'mc'")
        seed = ck.integer(t, "seed", p, minimum=0, default=0)
        kinds = {inputs[n].kind for n in vary if n in inputs}
        kinds |= {inputs[n].kind for n in levels if n in inputs and inputs[n].kind != "operating"}
        default_scope = "anomaly" if "anomaly" in kinds else "environment"
        scope = ck.string(t, "scope", p, choices=SCOPES, default=default_scope)
        if kind is None:
            continue
        out[code] = CaseSpec(
            code=code,
            kind=kind,
            scope=scope,
            design=design or "grid",
            samples=samples,
            vary=tuple(vary),
            separate=bool(separate),
            fixed=fixed,
            levels=levels,
            seed=seed or 0,
            description=ck.string(t, "description", p, default=""),
        )
    return out
