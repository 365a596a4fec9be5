"""The trust-assessment driver: the whole framework of the paper for any model, from a study file.

:func:`assess` reads a :class:`~seatwin.trust.spec.StudySpec` (TOML, see
:mod:`seatwin.trust.spec`) and a model (a :class:`~seatwin.studies.ModelSpec`: an
importable factory returning an evaluator of the batch runner) and runs the three steps of
Jeon & Theotokatos (2024, Section 4.1, Fig. 3, Table 5):

1. **Validation** (Section 5.4.1, Eq. 2, Table 10): the model at the operating points of the
   reference data; percentage errors ``E = (OP - RD) / RD * 100`` against the acceptance limits
   (:func:`~seatwin.trust.validation.percentage_validation`; partial validation when only some
   parameters pass).  When the study gives input standard uncertainties ``u``, also the
   ASME V&V 20-2009 comparison (:func:`~seatwin.trust.validation.vv20_validation`) with
   ``u_input^2 = sum_i (dS/dx_i u_xi)^2`` from the evaluator's ``sensitivity`` kind
   (``d(OUT)/d(PARAM)`` columns, :func:`~seatwin.trust.validation.input_uncertainty`); skipped,
   with the reason, when the evaluator offers no sensitivities.
2. **Verification** (Section 5.4.2, Eq. 3, Tables 11-13): every ``kind = "verification"`` case
   (Latin hypercube of its ``vary`` inputs at every combination of its ``levels``, Table 8
   H2/A1); Spearman coefficients with bootstrap CIs per group; a trade-off direction is
   confirmed only when its CI excludes zero and its sign matches
   (:func:`~seatwin.trust.verification.tradeoff_checks`).
3. **Robustness** (Section 5.4.3, Eqs. 4-6, Table 14): every ``kind = "robustness"`` case
   (Monte Carlo of ``samples`` points per group, or a Saltelli design); min-max normalised
   uncertainty ratios ``R = S_out^2 / S_in^2`` per input and per group, pass below
   ``uncertainty_ratio_max`` (:func:`~seatwin.trust.robustness.uncertainty_ratios`), with
   bootstrap CIs, the convergence of R with the sample size, elasticities
   ``d ln y / d ln x`` (:func:`~seatwin.trust.robustness.elasticity_regression`) and, for
   ``design = "sobol"`` cases, Sobol indices (:func:`~seatwin.trust.robustness.sobol_from_design`).

Numerical verification (optional, ``[verification.numerical]`` of the study; Roache 1998, Celik
et al. 2008, Oberkampf & Roy 2010 Ch. 8; :mod:`seatwin.trust.numerical`) runs first: the model
at the study's operating points once per resolution level (the factory keyword, e.g.
``n_intervals``), then the observed order, Richardson extrapolation and GCI of every output
at every point, and the conservation residuals against their tolerances.  Its ``u_num =
GCI/Fs`` at the production level replaces the study's fixed ``[outputs.Y] u_num`` in the
V&V 20 comparison, and its verdict enters both verification cells of the trust table: each
cell takes the worse of its trade-off verdict and the numerical verdict (fail < partial <
pass).

The trust table (Tables 5/15) has one column per case ``scope`` (environment, anomaly): a cell
collects the results of the cases of that scope, with a reason and the validated-envelope status
of its cases (:func:`~seatwin.trust.table.envelope_status`); overall verdict ``"trustworthy"``,
``"partial"`` or ``"not trustworthy"`` (:meth:`~seatwin.trust.table.TrustTable.verdict`).

Every model evaluation goes through :func:`seatwin.studies.run_study`: in this process
(``workers=0``) or on one local Dask cluster shared by all steps (``workers=N``), with a
progress line, and resumable: each step writes one Parquet file in ``out_dir``
(``numerical_<keyword>_<level>.parquet`` or ``numerical.parquet``, ``validation.parquet``,
``validation_sensitivity.parquet``, ``doe_<case>.parquet``, ``mc_<case>.parquet``) and keeps
finished chunks of an interrupted step in ``<file>.parts/``, so running the same assessment
again evaluates only what is missing.

Nothing here knows a particular model; the statistics are those of :mod:`seatwin.trust`.

Modules
-------
:func:`assess` (here) runs the steps in turn; their parts are, from the bottom up:

:mod:`seatwin.trust.assess_run`
    :class:`AssessError`; the runner of the steps' designs (one Dask cluster for all steps).
:mod:`seatwin.trust.assess_model`
    The model: from the study's ``[model]`` table or the caller, fitted to the study.
:mod:`seatwin.trust.assess_points`
    The reference data and the operating points of conditions.
:mod:`seatwin.trust.assess_numerical`
    The numerical-verification step: the resolution levels and the production level.
:mod:`seatwin.trust.assess_validation`
    The validation step: percentage errors and V&V 20 (sensitivities through the runner).
:mod:`seatwin.trust.assess_cases`
    The verification and robustness cases.
:mod:`seatwin.trust.assess_result`
    The trust table from the steps' results; :class:`TrustAssessment`.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pandas as pd
from seatwin.studies import ModelSpec

# the names outside __all__ (ALL, condition_chunk_size, ...) are re-exported as `X as X`
from .assess_cases import ALL as ALL
from .assess_cases import _group_labels, _robustness_case, _verification_case, step_file
from .assess_model import _as_model, _offer_outputs, _set_nominals, model_from_spec
from .assess_numerical import NUMERICAL_FILE, _builder_path, _numerical_step, numerical_file
from .assess_points import _reference_frame
from .assess_result import TrustAssessment, _trust_table
from .assess_run import AssessError, _Runner
from .assess_run import condition_chunk_size as condition_chunk_size
from .assess_validation import (
    SENSITIVITY_FILE,
    VALIDATION_FILE,
    SensitivityEvaluator,
    _validation_step,
    sensitivity_evaluator,
    sensitivity_name,
)
from .assess_validation import envelope_extrapolation as envelope_extrapolation
from .assess_validation import points_off_levels as points_off_levels
from .compare import ASSESSMENT_SCHEMA
from .robustness import robustness_verdict
from .spec_parse import load_spec
from .spec_types import StudySpec
from .table_model import envelope_status
from .tradeoffs import tradeoff_verdict

__all__ = [
    "ASSESSMENT_SCHEMA",
    "NUMERICAL_FILE",
    "SENSITIVITY_FILE",
    "VALIDATION_FILE",
    "AssessError",
    "SensitivityEvaluator",
    "TrustAssessment",
    "assess",
    "model_from_spec",
    "numerical_file",
    "sensitivity_evaluator",
    "sensitivity_name",
    "step_file",
]


def assess(
    spec: StudySpec | str | os.PathLike,
    model: ModelSpec | str | None = None,
    out_dir: str | os.PathLike = "trust_out",
    workers: int | None = 0,
    progress: bool = True,
    reference_override: pd.DataFrame | str | os.PathLike | None = None,
    *,
    scheduler: Any = None,
    overwrite: bool = False,
    fixed: Mapping[str, float] | None = None,
) -> TrustAssessment:
    """Assess the trustworthiness of a model from a study file (see the module docstring).

    Parameters
    ----------
    spec:
        The study (a :class:`StudySpec` or the path of its TOML file).
    model:
        The model: an assembled ``System``, a built model (``System.build()``), a builder
        function returning either, a model name (registry or installed ``seatwin.models``
        entry point), ``"package.module:callable"``, a :class:`ModelSpec`, or None (the
        study's ``[model]`` table).  Every output and input the study names (``model_name``)
        may be any variable or parameter of the model.
    out_dir:
        Folder of the step results (one Parquet file per step; created).  Running again with
        the same folder reuses finished points.
    workers:
        ``0``: every evaluation in this process; ``N > 0``: one local Dask cluster of ``N``
        single-threaded processes for all steps (started only if something is left to
        evaluate); None: one worker per core.
    progress:
        Step lines and the runner's progress on stderr.
    reference_override:
        Reference data replacing the study's ``[[reference]]``: a DataFrame or CSV file with
        columns ``output``, ``condition``, ``value``, ``status`` and optionally ``u_meas``
        (standard uncertainty, output unit) and ``source``.  A condition is one of the study's
        reference conditions, a number for ``study.condition_input`` or ``"input=value,..."``.
    scheduler:
        Address or ``distributed.Client`` of a running Dask scheduler (instead of ``workers``).
    overwrite:
        Recompute a step whose file holds results of another design or model (after the study
        file changed) instead of raising :class:`AssessError`.
    fixed:
        ``{name: value}`` (``seatwin trust --set NAME=VALUE``): a study input's (by its study
        or model name) nominal value; any other model parameter held at every point.

    Returns
    -------
    TrustAssessment
        The :class:`~seatwin.trust.table.Assessment` with the trust table (``.table``,
        ``.verdict``), every step's results, ``to_json_dict()`` and ``write_report(dir)``.

    Raises
    ------
    SpecError
        The study file is malformed (every problem with its key and line).
    AssessError
        The study does not fit the model, bad reference data, stale step results.
    StudyError
        The model cannot be built or evaluated.
    """
    t0 = time.monotonic()
    if not isinstance(spec, StudySpec):
        spec = load_spec(spec)
    model = _as_model(spec, model)
    from .models import is_local

    if is_local(model) and workers != 0:
        raise AssessError(
            "a model given as a Python object (a System, a built model or a function that is "
            "not importable) is evaluated in this process: use workers=0, or pass an "
            "importable builder function (defined at module level, not in __main__)"
        )
    model = _offer_outputs(spec, model)
    spec = _builder_path(spec, model)
    fixed_all = dict(fixed or {})
    spec, fixed = _set_nominals(spec, fixed)
    if workers is not None and (not isinstance(workers, int) or workers < 0):
        raise AssessError(f"workers must be an integer >= 0 or None, got {workers!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ref = _reference_frame(spec, reference_override)
    runner = _Runner(model, spec, out, workers, scheduler, progress, overwrite, fixed)
    notes: list[str] = []
    cases: dict[str, dict] = {}
    checks: dict[str, pd.DataFrame | None] = {}
    ratio_frames: dict[str, pd.DataFrame | None] = {}
    sobol, elast, conv = [], [], []
    samples: dict[str, pd.DataFrame] = {}
    num = None
    try:
        num = _numerical_step(spec, runner)
        if num is not None:
            notes.extend(num["info"]["notes"])
        val = _validation_step(spec, runner, ref, num)
        notes.extend(f"validation: {n}" for n in val.get("extrapolation", []))
        notes.extend(f"validation: {n}" for n in val.get("off_levels", []))
        for code, case in spec.cases.items():
            if case.kind not in ("verification", "robustness"):
                continue
            design = spec.case_design(code)
            res = runner.run(
                step_file(case), design, list(spec.outputs), f"{case.kind} {code}", case.seed
            )
            n_failed = int((res["status"] != "converged").sum())
            info: dict[str, Any] = {
                "kind": case.kind,
                "scope": case.scope,
                "design": case.design,
                "vary": list(case.vary),
                "points": len(design),
                "failed": n_failed,
                "file": str(out / step_file(case)),
                "description": case.description,
            }
            if case.kind == "verification":
                c, held = _verification_case(spec, case, res, design)
                checks[code] = c
                info["held"] = held
                if c is not None:
                    info["verdict"], info["reason"] = tradeoff_verdict(c)
            else:
                r = _robustness_case(spec, case, res, design)
                ratio_frames[code] = r["ratios"]
                info["held"] = r.get("held", [])
                for lst, key in ((sobol, "sobol"), (elast, "elasticities"), (conv, "conv")):
                    if r.get(key) is not None:
                        lst.append(r[key])
                if r["ratios"] is not None:
                    info["verdict"], info["reason"] = robustness_verdict(r["ratios"])
                groups = _group_labels(design, case)
                keep = [*case.vary, *spec.outputs]
                s = res.loc[res["status"] == "converged", keep].copy()
                if groups is not None:
                    s["group"] = groups[(res["status"] == "converged").to_numpy()]
                samples[code] = s.reset_index(drop=True)
            if n_failed:
                msgs = sorted(set(res.loc[res["status"] != "converged", "message"].astype(str)))
                notes.append(
                    f"case {code}: {n_failed}/{len(design)} points not converged, e.g. "
                    f"{msgs[0][:200]}"
                )
            cases[code] = info
    finally:
        runner.close()
    env = None
    if spec.envelope:
        env = envelope_status({c: spec.case_ranges(c) for c in spec.cases}, spec.envelope)
    table = _trust_table(spec, val, checks, ratio_frames, cases, env, notes, num)

    def cat(frames: list) -> pd.DataFrame | None:
        frames = [f for f in frames if f is not None and len(f)]
        return pd.concat(frames, ignore_index=True) if frames else None

    vinfo = {
        "verdict": table.cell("Validation", "environment").verdict,
        "reason": table.cell("Validation", "environment").reason,
        "vv20_skipped": val.get("skipped"),
        "vv20_not_assessable": (
            []
            if val.get("vv20") is None
            else [
                f"{o}@{c}"
                for o, c, v in zip(
                    val["vv20"]["output"],
                    val["vv20"]["condition"],
                    val["vv20"]["verdict"],
                    strict=True,
                )
                if str(v).startswith("not assessable")
            ]
        ),
        "extrapolation": list(val.get("extrapolation", [])),
        "off_levels": list(val.get("off_levels", [])),
        "points": val.get("points", 0),
        "failed": val.get("failed", 0),
    }
    result = TrustAssessment(
        table=table,
        label=spec.version or spec.name,
        validation=val.get("rows"),
        vv20=val.get("vv20"),
        tradeoffs=cat(list(checks.values())),
        ratios=cat(list(ratio_frames.values())),
        sobol=cat(sobol),
        grid=None if num is None else num["grid"],
        conservation=None if num is None else num["conservation"],
        elasticities=cat(elast),
        study={
            "name": spec.name,
            "version": spec.version,
            "description": spec.description,
            "source": spec.source,
            "inputs": list(spec.inputs),
            "outputs": list(spec.outputs),
        },
        model={
            **model.to_dict(),
            **({"set": {k: float(v) for k, v in fixed_all.items()}} if fixed_all else {}),
            "evaluator_model_hash": getattr(runner.evaluator, "model_hash", None),
        },
        envelope=env,
        convergence=cat(conv),
        cases=cases,
        validation_info=vinfo,
        samples=samples,
        numerical={} if num is None else num["info"],
        files=dict(runner.files),
        notes=tuple(notes),
        elapsed_s=time.monotonic() - t0,
    )
    runner.note(f"verdict: {table.verdict()} ({time.monotonic() - t0:.1f} s)")
    return result
