"""The numerical-verification step of an assessment (``[verification.numerical]``).

:func:`_numerical_step` runs the model at the study's operating points once per resolution
level (a keyword of the model factory, e.g. ``n_intervals``, or of a registry model's builder:
:func:`_builder_path`), in turn and starting with the production level, then computes the
observed order, Richardson extrapolation and GCI of every output at every point
(:func:`seatwin.trust.numerical.grid_checks`) and the conservation residuals against their
tolerances, with the verdict of both.  The production level, the one every other step uses, is
read from the model's keyword arguments, else from the study's ``production``, else from the
default of the factory or of the builder (:func:`_production_level`); its ``u_num`` per output
and condition goes to the V&V 20 comparison of the validation step.
"""

from __future__ import annotations

import difflib
import inspect
import json
import math
import re
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd
from seatwin.studies import ModelSpec, default_chunk_size

from .assess_points import _num_key, _points
from .assess_run import AssessError, _Runner, condition_chunk_size
from .numerical import conservation_check, grid_checks, numerical_verdict
from .spec_types import StudySpec

__all__ = ["NUMERICAL_FILE", "numerical_file"]

#: Result file of numerical verification without a resolution keyword (conservation only).
NUMERICAL_FILE = "numerical.parquet"


def numerical_file(keyword: str, level: Any) -> str:
    """File name of one resolution level: ``numerical_<keyword>_<level>.parquet``."""
    slug = re.sub(r"[^\w.-]", "_", f"{keyword}_{level}")
    return f"numerical_{slug}.parquet"


def _kwarg_get(kwargs: Mapping[str, Any], path: str) -> tuple[bool, Any]:
    d: Any = kwargs
    for k in path.split("."):
        if not isinstance(d, Mapping) or k not in d:
            return False, None
        d = d[k]
    return True, d


def _kwargs_with(kwargs: Mapping[str, Any], path: str, value: Any) -> dict:
    """A deep copy of ``kwargs`` with the dotted ``path`` set to ``value``."""
    out = json.loads(json.dumps(dict(kwargs)))
    keys = path.split(".")
    d = out
    for k in keys[:-1]:
        if d.get(k) is None:
            d[k] = {}
        if not isinstance(d[k], dict):
            raise AssessError(
                f"numerical verification keyword {path!r}: model kwargs {k!r} is "
                f"{type(d[k]).__name__}, not a table"
            )
        d = d[k]
    d[keys[-1]] = value
    return out


def _factory_signature(model: ModelSpec) -> inspect.Signature | None:
    from seatwin.assembly.evaluation import resolve

    try:
        return inspect.signature(resolve(model.factory))
    except (ImportError, AttributeError, TypeError, ValueError):
        return None


def _production_level(spec: StudySpec, model: ModelSpec) -> tuple[Any, str]:
    """The level the other steps run at, and where it was read (see the module docstring)."""
    ns = spec.numerical
    kw = ns.keyword
    found, v = _kwarg_get(model.kwargs, kw)
    if found:
        return v, "model kwargs"
    if ns.production is not None:
        return ns.production, "study file ([verification.numerical] production)"
    sig = _factory_signature(model) if "." not in kw else None
    if sig is not None and kw in sig.parameters:
        default = sig.parameters[kw].default
        if default is not inspect.Parameter.empty and default is not None:
            return default, f"default of {model.factory}"
    inner = _builder_keyword(model, kw)
    if inner is not None:
        builder, name = inner
        from seatwin.assembly.evaluation import resolve

        try:
            p = inspect.signature(resolve(builder)).parameters.get(name)
        except (ImportError, AttributeError, TypeError, ValueError):
            p = None
        if p is not None and p.default is not inspect.Parameter.empty and p.default is not None:
            return p.default, f"default of {builder}"
    raise AssessError(
        f"{spec.source}: numerical verification cannot tell which {kw} the other steps use "
        f"(not in the model kwargs, no default in {model.factory}); set "
        "[verification.numerical] production to it"
    )


def _builder_keyword(model: ModelSpec, kw: str) -> tuple[str, str] | None:
    """``(builder, keyword)`` when ``kw`` is ``builder_kwargs.<keyword>`` of the model
    evaluator (a registry model's builder, as ``[model] name`` makes it)."""
    head, _, name = kw.partition(".")
    if (
        model.factory == "seatwin.assembly.evaluation:model_evaluator"
        and head == "builder_kwargs"
        and name
        and "." not in name
        and isinstance(model.kwargs.get("builder"), str)
    ):
        return model.kwargs["builder"], name
    return None


def _builder_path(spec: StudySpec, model: ModelSpec) -> StudySpec:
    """A resolution keyword of a registry model's builder given by its own name (``n``) is
    the model evaluator's ``builder_kwargs.n``: the study names the model, not the
    evaluator that wraps it."""
    from dataclasses import replace

    ns = spec.numerical
    if ns is None or ns.keyword is None or "." in ns.keyword:
        return spec
    if model.factory != "seatwin.assembly.evaluation:model_evaluator":
        return spec
    sig = _factory_signature(model)
    if sig is not None and ns.keyword in sig.parameters:
        return spec
    return replace(spec, numerical=replace(ns, keyword=f"builder_kwargs.{ns.keyword}"))


def _check_keyword(spec: StudySpec, model: ModelSpec) -> None:
    top = spec.numerical.keyword.split(".")[0]
    sig = _factory_signature(model)
    if sig is None:
        return
    params = sig.parameters
    inner = _builder_keyword(model, spec.numerical.keyword)
    if inner is not None:
        from seatwin.assembly.evaluation import resolve

        builder, name = inner
        try:
            bparams = inspect.signature(resolve(builder)).parameters
        except (ImportError, AttributeError, TypeError, ValueError):
            return
        if name in bparams or any(
            q.kind == inspect.Parameter.VAR_KEYWORD for q in bparams.values()
        ):
            return
        raise AssessError(
            f"{spec.source}: [verification.numerical] keyword {name!r} is not a keyword "
            f"argument of the model's builder {builder} (its keywords: "
            f"{', '.join(bparams) or 'none'}); set keyword to the one that sets the resolution"
        )
    if top in params or any(q.kind == inspect.Parameter.VAR_KEYWORD for q in params.values()):
        return
    raise AssessError(
        f"{spec.source}: [verification.numerical] keyword {top!r} is not a keyword argument of "
        f"the model factory {model.factory} (its keywords: {', '.join(params) or 'none'}); "
        "set keyword to the factory argument that sets the resolution"
    )


def _numerical_step(spec: StudySpec, runner: _Runner) -> dict | None:
    """Numerical verification: every resolution level at every condition, then the checks."""
    ns = spec.numerical
    if ns is None:
        return None
    model = runner.model
    notes: list[str] = []
    levels: list[Any] = [None]
    h: list[float] = []
    production, psource = None, ""
    if ns.keyword is not None:
        _check_keyword(spec, model)
        lv, hh = ns.sorted_levels()
        levels, h = list(lv), [float(x) for x in hh]
        production, psource = _production_level(spec, model)
        if not any(math.isclose(float(production), float(v), rel_tol=1e-12) for v in levels):
            raise AssessError(
                f"{spec.source}: the production level {ns.keyword} = {production} ({psource}) "
                f"is not among [verification.numerical] levels {levels}; add it, so that the "
                "numerical uncertainty of the results of the other steps can be read off"
            )
        if (
            ns.production is not None
            and psource == "model kwargs"
            and not math.isclose(float(ns.production), float(production), rel_tol=1e-12)
        ):
            notes.append(
                f"numerical verification: production = {ns.production} in the study file, but "
                f"the model kwargs set {ns.keyword} = {production}; the model kwargs are used"
            )
        rs = [h[k + 1] / h[k] for k in range(len(h) - 1)]
        if min(rs) < 1.3:
            notes.append(
                f"numerical verification: refinement ratio {min(rs):.3g} < 1.3, below what "
                "Celik et al. (2008) recommend (differences may be dominated by noise)"
            )
    pts = _points(spec, ns.conditions)
    design = pts.drop(columns=["condition"])
    # columns to request: the checked outputs, then each residual (a model output name, or a
    # study output), one column per distinct model name
    req: dict[str, str] = {o: runner.out_map[o] for o in ns.outputs}
    col_of: dict[str, str] = {}
    model_outs = list(getattr(runner.evaluator, "output_names", []) or [])
    problems = []
    for c in ns.conservation:
        m = runner.out_map.get(c.name, c.name)
        if model_outs and m not in model_outs:
            close = difflib.get_close_matches(m, model_outs, n=3)
            hint = f" (did you mean {', '.join(close)}?)" if close else ""
            problems.append(f"{c.name!r} is not an output of the model{hint}")
            continue
        label = next((k for k, v in req.items() if v == m), None)
        if label is None:
            req[c.name] = label = m if c.name == m else c.name
        col_of[c.name] = label
    if problems:
        raise AssessError(
            f"{spec.source}: [verification.numerical.conservation]: {'; '.join(problems)}. A "
            "residual must be an output the model's evaluator returns (its balance error)"
        )
    frames, files = [], []
    failed = 0

    def is_production(v) -> bool:
        return (
            v is not None
            and production is not None
            and math.isclose(float(v), float(production), rel_tol=1e-12)
        )

    # levels in turn, not from threads (run_study builds each level's model in this process
    # first, to check the design, and CasADi builds from concurrent threads crashed). A level
    # that is one chunk runs in this process: workers could not share it, and here the engines
    # of all levels meet, so with the production level first the other grids warm-start from
    # its solution (W8L50DF: 480 intervals in 5 s against 12 s cold; with validation, its
    # sensitivities and H2, benchmarks/bench_trust_numerical.py: 75-80 s against 89-101 s with
    # the levels on the workers)
    size = condition_chunk_size(design, spec.condition_input) or default_chunk_size(len(design))
    one_chunk = size >= len(design)
    for v in sorted(levels, key=lambda v: not is_production(v)):
        if v is None:
            m, file, label = model, NUMERICAL_FILE, "numerical verification"
        else:
            if is_production(v):
                # the production level is the model of the other steps: the same evaluator
                m = model
            else:
                m = ModelSpec(
                    model.factory, _kwargs_with(model.kwargs, ns.keyword, v), model.model_hash
                )
            file, label = numerical_file(ns.keyword, v), f"numerical verification {ns.keyword}={v}"
        res = runner.run(
            file, design, list(req), label, model=m, rename_out=req, in_process=one_chunk
        )
        ok = (res["status"] == "converged").to_numpy()
        failed += int((~ok).sum())
        if not ok.all():
            msgs = sorted(set(res.loc[~ok, "message"].astype(str)))
            notes.append(
                f"numerical verification {label}: {int((~ok).sum())}/{len(res)} points not "
                f"converged, e.g. {msgs[0][:200]}"
            )
        f = res[list(req)].astype(float).reset_index(drop=True)
        f.loc[~ok] = np.nan
        f.insert(0, "condition", pts["condition"].to_numpy())
        f.insert(0, "level", v)
        frames.append(f)
        files.append(str(runner.out_dir / file))
    allres = pd.concat(frames, ignore_index=True)
    grid = None
    if ns.keyword is not None:
        grid = grid_checks(
            allres,
            levels,
            list(ns.outputs),
            production,
            float(ns.gci_max_pct),
            kind=ns.level_kind,
            fs=ns.fs,
            p_formal=ns.p_formal,
            zero_atol={o: spec.outputs[o].resolution for o in ns.outputs},
        )
    cons = None
    if ns.conservation:
        cf = allres[["level", "condition"]].copy()
        for c in ns.conservation:
            cf[c.name] = allres[col_of[c.name]].to_numpy()
        cons = conservation_check(
            cf, {c.name: c.tol for c in ns.conservation}, ns.keyword or "level"
        )
        if ns.keyword is None:
            cons["worst_level"] = None
    verdict, reason = numerical_verdict(grid, cons)
    u_num: dict[tuple, float] = {}
    if grid is not None:
        prim = grid[grid["primary"].astype(bool)]
        for o, c, u in zip(prim["output"], prim["condition"], prim["u_num"], strict=True):
            u_num[(o, _num_key(c))] = float(u)
    info = {
        "keyword": ns.keyword,
        "levels": levels if ns.keyword is not None else [],
        "level_kind": ns.level_kind,
        "h": h,
        "ratios": [h[k + 1] / h[k] for k in range(len(h) - 1)],
        "production_level": production,
        "production_source": psource,
        "fs": ns.fs,
        "gci_max_pct": ns.gci_max_pct,
        "p_formal": ns.p_formal,
        "conditions": [c[0] for c in ns.conditions],
        "outputs": list(ns.outputs),
        "conservation_tol": {c.name: c.tol for c in ns.conservation},
        "points": len(allres),
        "failed": failed,
        "files": files,
        "verdict": verdict,
        "reason": reason,
        "notes": notes,
    }
    return {"info": info, "grid": grid, "conservation": cons, "u_num": u_num}
