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
"""

from __future__ import annotations

import difflib
import inspect
import json
import math
import os
import re
import sys
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from itertools import product
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from seatwin.studies import (
    ModelSpec,
    RunMismatchError,
    StudyError,
    default_chunk_size,
    get_evaluator,
    run_study,
)

from ._util import FAIL, NOT_ASSESSED, PARTIAL, PASS, fmt_num, frame_to_html, frame_to_markdown
from .compare import ASSESSMENT_SCHEMA
from .numerical import conservation_check, grid_checks, numerical_verdict
from .robustness import (
    elasticity_regression,
    robustness_verdict,
    sobol_from_design,
    uncertainty_ratios,
    uncertainty_ratios_separate,
)
from .spec import CaseSpec, StudySpec, load_spec
from .table import (
    CONDITIONS,
    Assessment,
    Cell,
    TrustTable,
    envelope_status,
    plot_histograms,
    write_report,
)
from .tradeoffs import tradeoff_checks, tradeoff_verdict
from .validation import (
    REFERENCE_STATUSES,
    input_uncertainty,
    percentage_validation,
    validation_verdict,
    vv20_validation,
)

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

#: Result file of the validation step (model at the reference operating points).
VALIDATION_FILE = "validation.parquet"
#: Result file of the sensitivities at the reference points (V&V 20 input uncertainty).
SENSITIVITY_FILE = "validation_sensitivity.parquet"
#: Result file of numerical verification without a resolution keyword (conservation only).
NUMERICAL_FILE = "numerical.parquet"
_PREFIX = {"verification": "doe", "robustness": "mc"}
#: Group label of the results of a case without multi-valued ``levels``.
ALL = "all"
#: Smallest number of converged points of a group for the bootstrap (see bootstrap_ci).
_MIN_POINTS = 3


class AssessError(StudyError):
    """The assessment cannot run as asked (model/study mismatch, bad reference data, ...)."""


def step_file(case: CaseSpec) -> str:
    """File name of a case's results: ``doe_<code>.parquet`` (verification) or ``mc_<code>...``."""
    return f"{_PREFIX.get(case.kind, case.kind)}_{case.code}.parquet"


def numerical_file(keyword: str, level: Any) -> str:
    """File name of one resolution level: ``numerical_<keyword>_<level>.parquet``."""
    slug = re.sub(r"[^\w.-]", "_", f"{keyword}_{level}")
    return f"numerical_{slug}.parquet"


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
# The result
@dataclass(frozen=True)
class TrustAssessment(Assessment):
    """An :class:`~seatwin.trust.table.Assessment` with what the driver adds.

    Extra fields: ``study`` (name, version, source, description), ``model``
    (:meth:`ModelSpec.to_dict`), ``envelope`` (:func:`~seatwin.trust.table.envelope_status` of
    every case), ``convergence`` (uncertainty ratio over growing sample prefixes), ``cases``
    (per case: kind, scope, design, points, failed points, file, verdict, reason),
    ``validation_info`` (verdict, reason, points, V&V 20 skip reason), ``samples`` (the
    Monte Carlo results per robustness case, input and output columns by the study's names,
    with ``group``), ``numerical`` (settings, verdict and reason of numerical verification;
    empty when the study has none; its tables are ``grid`` and ``conservation``), ``files``
    (step name -> Parquet path), ``notes``, ``elapsed_s`` [s].
    """

    study: Mapping[str, Any] = field(default_factory=dict)
    model: Mapping[str, Any] = field(default_factory=dict)
    envelope: pd.DataFrame | None = None
    convergence: pd.DataFrame | None = None
    cases: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    validation_info: Mapping[str, Any] = field(default_factory=dict)
    samples: Mapping[str, pd.DataFrame] = field(default_factory=dict)
    numerical: Mapping[str, Any] = field(default_factory=dict)
    files: Mapping[str, str] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    elapsed_s: float = 0.0

    @property
    def verdict(self) -> str:
        """``"trustworthy"``, ``"partial"`` or ``"not trustworthy"``."""
        return self.table.verdict()

    def to_json_dict(self) -> dict[str, Any]:
        """JSON-safe summary (NaN -> None).

        Keys: ``schema`` (:data:`ASSESSMENT_SCHEMA`), ``validation`` (``percentage``,
        ``vv20``, ``vv20_skipped``, ``verdict``, ``reason``, ``points``, ``failed``),
        ``verification`` (``tradeoffs``, ``grid``, ``conservation``, ``numerical``, ``cases``),
        ``robustness`` (``ratios``, ``sobol``, ``elasticities``, ``convergence``, ``cases``),
        ``table`` (one record per step: ``step``, ``criterion``, ``environment``, ``anomaly``
        and the reasons), ``verdict``, ``condition_verdicts``, ``reason``, ``envelope``,
        ``study``, ``model``, ``files``, ``notes``, ``elapsed_s``, ``label``.
        ``verification.numerical`` is None without numerical verification, else the settings
        (``keyword``, ``levels`` fine to coarse, ``level_kind``, ``h``, ``ratios``,
        ``production_level``, ``production_source``, ``fs``, ``gci_max_pct``, ``p_formal``,
        ``conditions``, ``outputs``, ``conservation_tol``), ``points``, ``failed``,
        ``verdict``, ``reason``, ``notes`` and the records ``grid`` (the same as
        ``verification.grid``) and ``conservation``.
        """
        d = {"schema": ASSESSMENT_SCHEMA, **super().to_json_dict()}

        def recs(df: pd.DataFrame | None) -> list | None:
            if df is None:
                return None
            return json.loads(df.to_json(orient="records", double_precision=15))

        d["validation"].update(_jsonable(dict(self.validation_info)))
        for kind, key in (("verification", "verification"), ("robustness", "robustness")):
            d[key]["cases"] = _jsonable(
                {c: info for c, info in self.cases.items() if info.get("kind") == kind}
            )
        if self.numerical:
            num = _jsonable({k: v for k, v in self.numerical.items()})
            num["grid"] = recs(self.grid)
            num["conservation"] = recs(self.conservation)
            d["verification"]["numerical"] = num
        else:
            d["verification"]["numerical"] = None
        d["robustness"]["convergence"] = recs(self.convergence)
        d["reason"] = self.table.verdict_reason()
        d["envelope"] = recs(self.envelope)
        d["study"] = _jsonable(dict(self.study))
        d["model"] = _jsonable(dict(self.model))
        d["files"] = {k: str(v) for k, v in self.files.items()}
        d["notes"] = list(self.notes)
        d["elapsed_s"] = round(float(self.elapsed_s), 3)
        return d

    def write_report(self, outdir: str | os.PathLike, title: str | None = None) -> dict[str, Path]:
        """Markdown/HTML report with PNG plots (:func:`seatwin.trust.table.write_report`).

        Adds to the standard files one histogram per robustness case (``mc_<case>.png``,
        outputs overlaid per group) and sections for the ratio convergence and the runs.
        Returns ``{file name: path}`` of everything written; every PNG the report links is
        among them.
        """
        out = Path(outdir)
        title = title or f"Trustworthiness assessment: {self.study.get('name', '')}".rstrip(": ")
        mc = None
        if self.samples:
            outs = list(self.study.get("outputs", []))
            frames = [
                df[[c for c in outs if c in df.columns]].assign(case=code)
                for code, df in self.samples.items()
            ]
            mc = pd.concat(frames, ignore_index=True)
        files = write_report(
            out, self, samples=mc, samples_by="case" if mc is not None else None, title=title
        )
        extra: list[tuple[str, pd.DataFrame | None, str | None]] = []
        for code, df in self.samples.items():
            cols = [
                c
                for c in (*self.cases[code].get("vary", ()), *self.study.get("outputs", ()))
                if c in df.columns
            ]
            name = f"mc_{code}.png"
            by = "group" if "group" in df.columns and df["group"].nunique() > 1 else None
            files[name] = plot_histograms(
                df, out / name, columns=cols, by=by, title=f"Monte Carlo case {code}"
            )
            extra.append((f"Robustness — Monte Carlo histograms of case {code}", None, name))
        if self.convergence is not None and len(self.convergence):
            extra.append(
                (
                    "Robustness — convergence of the uncertainty ratios (R at half the sample "
                    "relative to R at the full sample)",
                    _convergence_summary(self.convergence),
                    None,
                )
            )
        recs = [
            {
                "case": code,
                "kind": info.get("kind", ""),
                "scope": info.get("scope", ""),
                "points": info.get("points", 0),
                "failed": info.get("failed", 0),
                "file": info.get("file", ""),
                "verdict": info.get("verdict", ""),
            }
            for code, info in self.cases.items()
        ]
        if self.numerical:
            n = self.numerical
            recs.append(
                {
                    "case": "numerical",
                    "kind": "verification (numerical)",
                    "scope": "environment, anomaly",
                    "points": n.get("points", 0),
                    "failed": n.get("failed", 0),
                    "file": ", ".join(Path(f).name for f in n.get("files", [])),
                    "verdict": n.get("verdict", ""),
                }
            )
        runs = pd.DataFrame(recs)
        if len(runs):
            extra.append(("Assessment runs", runs, None))
        if self.notes:
            extra.append(("Notes", pd.DataFrame({"note": list(self.notes)}), None))
        md = [(out / "report.md").read_text(encoding="utf-8")]
        ht = (out / "report.html").read_text(encoding="utf-8").rsplit("</body></html>", 1)[0]
        parts = [ht]
        for head, df, img in extra:
            md.append(f"\n## {head}\n")
            parts.append(f"<h2>{_esc(head)}</h2>")
            if df is not None:
                md.append(frame_to_markdown(df))
                parts.append(frame_to_html(df))
            if img:
                md.append(f"\n![{head}]({img})\n")
                parts.append(f"<img src='{_esc(img)}' alt='{_esc(head)}'>")
        parts.append("</body></html>")
        (out / "report.md").write_text("\n".join(md), encoding="utf-8")
        (out / "report.html").write_text("\n".join(parts), encoding="utf-8")
        return files


def _esc(text: str) -> str:
    import html

    return html.escape(str(text))


def _jsonable(obj: Any) -> Any:
    """Plain JSON types (numpy scalars -> Python, NaN -> None, tuples -> lists)."""
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def _convergence_summary(conv: pd.DataFrame) -> pd.DataFrame:
    keys = [k for k in ("case", "group", "input", "output") if k in conv.columns]
    recs = []
    for key, g in conv.groupby(keys, sort=False, dropna=False):
        g = g.sort_values("n")
        n_full = int(g["n"].iloc[-1])
        half = g[g["n"] <= n_full / 2]
        r_half = float(half["ratio"].iloc[-1]) if len(half) else np.nan
        r_full = float(g["ratio"].iloc[-1])
        rec = dict(zip(keys, key if isinstance(key, tuple) else (key,), strict=True))
        rec.update(
            {
                "n": n_full,
                "ratio": r_full,
                "n_half": int(half["n"].iloc[-1]) if len(half) else 0,
                "ratio_half": r_half,
                "rel_change": r_half / r_full - 1.0 if r_full else np.nan,
            }
        )
        recs.append(rec)
    return pd.DataFrame(recs)


# --------------------------------------------------------------------------------------------
# Running the steps
def model_from_spec(spec: StudySpec) -> ModelSpec | None:
    """The :class:`ModelSpec` of the study's ``[model]`` table, or None when it names none.

    ``[model] name`` is a registered model or an installed ``seatwin.models`` entry point
    (:func:`seatwin.trust.models.model_from_name`); ``factory`` only one of seatwin's own
    evaluator factories (:data:`seatwin.trust.models.FILE_FACTORIES`). Checked as text before
    anything is imported: a file never makes code run.
    """
    from .models import UnsafeModelError, check_file_model, model_from_name

    m = spec.model or {}
    problems = check_file_model(m, spec.source)
    if problems:
        raise UnsafeModelError(f"{spec.source}: [model] " + "; ".join(problems))
    if "name" in m:
        try:
            return model_from_name(m["name"], m.get("kwargs", {}), m.get("model_hash"))
        except LookupError as exc:
            raise AssessError(f"{spec.source}: [model] name: {exc.args[0]}") from None
    if "factory" not in m:
        return None
    return ModelSpec(m["factory"], dict(m.get("kwargs", {})), m.get("model_hash"))


def _as_model(spec: StudySpec, model: Any) -> ModelSpec:
    from .models import model_for

    if model is None:
        m = model_from_spec(spec)
        if m is None:
            raise AssessError(
                f"no model: {spec.source} has no [model] name and none was given (pass "
                "model= a System, a built model, a builder function, a model name or "
                "'package.module:callable')"
            )
        return m
    try:
        return model_for(model)
    except LookupError as exc:
        raise AssessError(str(exc.args[0])) from None


def _set_nominals(
    spec: StudySpec, fixed: Mapping[str, float] | None
) -> tuple[StudySpec, dict[str, float]]:
    """``--set`` values: a study input's (by study or model name) becomes its ``nominal``;
    the others stay model parameters held at every point."""
    from dataclasses import replace

    rest: dict[str, float] = {}
    inputs = dict(spec.inputs)
    by_model = {i.model_key: n for n, i in spec.inputs.items()}
    for name, value in (fixed or {}).items():
        study = name if name in inputs else by_model.get(name)
        if study is None:
            rest[name] = float(value)
        else:
            inputs[study] = replace(inputs[study], nominal=float(value))
    if len(inputs) and inputs != dict(spec.inputs):
        spec = replace(spec, inputs=inputs)
    return spec, rest


def _offer_outputs(spec: StudySpec, model: ModelSpec) -> ModelSpec:
    """The model offering every study output that is a variable of it (``model_name``).

    The generic model evaluator offers declared outputs and states by default; any other
    variable (``cooler.Q_flow``, an eliminated connector variable) named in the study is added
    to its outputs. A name that is no variable of the model is an error listing close names.
    """
    from .models import with_outputs

    ev = get_evaluator(model)
    built = getattr(ev, "model", None)
    if built is None or not hasattr(built, "expr"):
        return model
    offered = list(getattr(ev, "output_names", []) or [])
    wanted = [(n, o.model_key) for n, o in spec.outputs.items()]
    if spec.numerical is not None:
        wanted += [
            (c.name, c.name) for c in spec.numerical.conservation if c.name not in spec.outputs
        ]
    extra, problems = [], []
    for study_name, name in wanted:
        if name in offered or name in extra:
            continue
        try:
            built.expr(name)
        except KeyError as exc:
            alias = f" (model_name {name!r})" if name != study_name else ""
            problems.append(f"output {study_name!r}{alias}: {exc.args[0]}")
            continue
        extra.append(name)
    if problems:
        raise AssessError(
            f"study {spec.source} does not fit the model: "
            + "; ".join(problems)
            + ". Set model_name in [outputs.<name>] to a variable of the model "
            "(`seatwin trust init MODEL` lists them)"
        )
    return with_outputs(model, offered + extra) if extra else model


def condition_chunk_size(design: pd.DataFrame, condition: str | None) -> int | None:
    """Chunk size that gives each chunk the rows of one condition (an operating load).

    A case's design holds its sample once per level combination, in contiguous blocks
    (:meth:`~seatwin.trust.spec.StudySpec.case_design`). Chunks are the unit a worker takes, and
    every chunk starts from what that worker solved before: a chunk that straddles two loads, or
    a worker that changes load from one chunk to the next, pays a warm start across the load
    change (W8L50DF: 2-10 s with a valve leak, against 0.1-0.3 s for a neighbouring point). With
    one chunk per condition each chunk changes condition once. Returns the length of the
    condition's contiguous blocks when they are all equal (at most 512 rows), else None (the
    runner's default).
    """
    if condition is None or condition not in design.columns or len(design) < 2:
        return None
    values = design[condition].to_numpy()
    starts = np.flatnonzero(np.r_[True, values[1:] != values[:-1]])
    lengths = np.diff(np.r_[starts, len(values)])
    if len(lengths) < 2 or np.any(lengths != lengths[0]) or lengths[0] > 512:
        return None
    if len(set(values.tolist())) != len(lengths):  # a condition comes back: not one block each
        return None
    return int(lengths[0])


class _Runner:
    """Runs the designs of the steps through run_study; one Dask cluster for all of them."""

    def __init__(
        self,
        model: ModelSpec,
        spec: StudySpec,
        out_dir: Path,
        workers: int | None,
        scheduler: Any,
        progress: bool,
        overwrite: bool,
        fixed: Mapping[str, float] | None = None,
    ):
        self.model = model
        self.fixed = {str(k): float(v) for k, v in (fixed or {}).items()}
        self.spec = spec
        self.out_dir = out_dir
        self.workers = workers
        self.scheduler = scheduler
        self.progress = progress
        self.overwrite = overwrite
        self.client = None
        self.cluster = None
        self.files: dict[str, str] = {}
        self.in_map = {n: i.model_key for n, i in spec.inputs.items()}
        self.out_map = {n: o.model_key for n, o in spec.outputs.items()}
        self.evaluator = get_evaluator(model)
        self._check_names()

    def _check_names(self) -> None:
        ev = self.evaluator
        problems = []
        for what, mapping, names in (
            ("input", self.in_map, list(getattr(ev, "input_names", []) or [])),
            ("output", self.out_map, list(getattr(ev, "output_names", []) or [])),
        ):
            if not names:
                continue
            for study_name, model_name in mapping.items():
                if model_name not in names:
                    close = difflib.get_close_matches(model_name, names, n=3)
                    hint = f" (did you mean {', '.join(close)}?)" if close else ""
                    alias = f" (model_name {model_name!r})" if model_name != study_name else ""
                    problems.append(
                        f"{what} {study_name!r}{alias} is not an {what} of the model{hint}"
                    )
        names = list(getattr(ev, "input_names", []) or [])
        for name in self.fixed:
            if names and name not in names:
                close = difflib.get_close_matches(name, names, n=3)
                hint = f" (did you mean {', '.join(close)}?)" if close else ""
                problems.append(f"--set {name}: not a parameter or input of the model{hint}")
        if problems:
            raise AssessError(
                f"study {self.spec.source} does not fit model {self.model.factory!r}: "
                + "; ".join(problems)
                + ". Set model_name in [inputs.<name>]/[outputs.<name>] to the model's names."
            )

    def note(self, text: str) -> None:
        if self.progress:
            print(f"trust: {text}", file=sys.stderr, flush=True)

    def _executor(self, path: Path, fresh: bool = False) -> dict:
        """run_study arguments: a finished step (``path`` exists) needs no cluster."""
        if self.scheduler is not None:
            return {"scheduler": self.scheduler}
        if self.workers == 0 or (path.exists() and not fresh):
            return {"workers": 0}
        if self.client is None:
            from seatwin.studies import local_cluster

            n = self.workers or os.cpu_count() or 1
            self.note(f"starting a local Dask cluster of {n} worker process(es)")
            try:
                self.cluster, self.client = local_cluster(n)
            except Exception as exc:
                raise AssessError(
                    f"cannot start a local Dask cluster of {n} worker(s): {exc}. Worker "
                    "processes are spawned: in a script call assess() under "
                    "`if __name__ == '__main__':`, or use workers=0"
                ) from exc
        return {"scheduler": self.client}

    def run(
        self,
        file: str,
        design: pd.DataFrame,
        outputs: Sequence[str],
        label: str,
        seed: int = 0,
        model: ModelSpec | None = None,
        rename_out: Mapping[str, str] | None = None,
        in_process: bool = False,
    ) -> pd.DataFrame:
        """Evaluate ``design`` (study names) into ``out_dir/file``; results by study names.
        ``in_process``: in this process even when there are workers (for a step that is one
        chunk, so workers could not share it, and whose models should meet in one process)."""
        model = model or self.model
        cols = [c for c in design.columns if c in self.in_map]
        d = design[cols].rename(columns=self.in_map).reset_index(drop=True)
        for name, value in self.fixed.items():
            d[name] = value
        d.index.name = "point"
        out_map = dict(rename_out) if rename_out is not None else self.out_map
        model_outs = [out_map[o] for o in outputs]
        path = self.out_dir / file
        self.note(f"{label}: {len(d)} point(s) -> {path}")
        kwargs = {
            "kind": "steady",
            "outputs": model_outs,
            "out": path,
            "seed": int(seed),
            "progress": self.progress,
            "chunk_size": condition_chunk_size(design, self.spec.condition_input),
        }
        local = in_process and self.scheduler is None
        executor = {"workers": 0} if local else self._executor(path)
        try:
            df, _ = run_study(model, d, **kwargs, **executor)
        except RunMismatchError as exc:
            if not self.overwrite:
                raise AssessError(
                    f"{label}: {exc} (the study file or model changed since these results were "
                    "made; pass overwrite=True / --overwrite to recompute this step)"
                ) from exc
            self.note(f"{label}: results in {path} are stale; recomputing")
            if not local:
                executor = self._executor(path, True)
            df, _ = run_study(model, d, **kwargs, overwrite=True, **executor)
        self.files[label] = str(path)
        back_in = {v: k for k, v in self.in_map.items()}
        back_out = {v: k for k, v in out_map.items()}
        df = df.rename(columns={**back_in, **back_out})
        df.index = design.index
        return df

    def close(self) -> None:
        if self.client is not None:
            self.client.close()
            self.client = None
        if self.cluster is not None:
            self.cluster.close()
            self.cluster = None


def _label_group(df: pd.DataFrame, groups: np.ndarray | None) -> None:
    """Give results of an ungrouped case the group label :data:`ALL` (uniform columns)."""
    if groups is None and "group" not in df.columns:
        df.insert(0, "group", ALL)


def _group_labels(design: pd.DataFrame, case: CaseSpec) -> np.ndarray | None:
    """``"name=value"`` label of each row's combination of the case's multi-valued levels."""
    names = [n for n, v in case.levels.items() if len(v) > 1]
    if not names:
        return None
    cols = [design[n].to_numpy(dtype=float) for n in names]
    rows = zip(*cols, strict=True)
    labels = [",".join(f"{n}={v:g}" for n, v in zip(names, r, strict=True)) for r in rows]
    return np.array(labels, dtype=object)


def _hold_constant(
    Y: pd.DataFrame, groups: np.ndarray | None, spec: StudySpec
) -> tuple[pd.DataFrame, list[str]]:
    """Outputs whose spread in a group is below their ``resolution`` are held at the group mean.

    A steady state is converged to the solver tolerance only, so an output that the model
    holds constant (e.g. a controlled temperature) scatters at that level; ranks and min-max
    normalised variances of that scatter would be noise.  Returns the new frame and
    ``"output@group"`` of every output held.
    """
    Y = Y.copy()
    held = []
    labels = np.zeros(len(Y), dtype=object) if groups is None else np.asarray(groups)
    for o in Y.columns:
        res = spec.outputs[o].resolution if o in spec.outputs else 0.0
        if not res:
            continue
        v = Y[o].to_numpy(dtype=float)
        for lab in dict.fromkeys(labels.tolist()):
            m = labels == lab
            vm = v[m]
            finite = vm[np.isfinite(vm)]
            if finite.size and finite.max() - finite.min() < res:
                v = v.copy()
                v[m & np.isfinite(v)] = finite.mean()
                held.append(o if groups is None else f"{o}@{lab}")
        Y[o] = v
    return Y, held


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


# --------------------------------------------------------------------------------------------
# Steps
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


def _points(spec: StudySpec, conditions: Sequence[tuple[Any, Mapping[str, float]]]):
    """Operating points of ``(label, {input: value})`` conditions (see :func:`_base_point`)."""
    base = _base_point(spec)
    return pd.DataFrame([{"condition": label, **base, **at} for label, at in conditions])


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


def _subsets(design: pd.DataFrame, case: CaseSpec) -> list[tuple[list[str], np.ndarray]]:
    """(inputs, row mask) pairs: one per varied input for ``separate`` cases, else one."""
    vary = list(case.vary) or [n for n, v in case.levels.items() if len(v) > 1]
    if case.separate and "varied" in design.columns:
        return [([n], (design["varied"] == n).to_numpy()) for n in case.vary]
    return [(vary, np.ones(len(design), dtype=bool))]


def _verification_case(
    spec: StudySpec, case: CaseSpec, res: pd.DataFrame, design: pd.DataFrame
) -> tuple[pd.DataFrame | None, list[str]]:
    acc = spec.acceptance
    ok = (res["status"] == "converged").to_numpy()
    groups = _group_labels(design, case)
    if not case.vary:
        groups = None
    Y, held = _hold_constant(res[list(spec.outputs)], groups, spec)
    frames = []
    for names, m in _subsets(design, case):
        use = m & ok
        if groups is not None:
            counts = pd.Series(groups[use]).value_counts()
            use &= np.isin(groups, counts.index[counts >= _MIN_POINTS].to_numpy())
        if use.sum() < _MIN_POINTS:
            continue
        expected = {i: dict(spec.tradeoffs[i]) for i in names if i in spec.tradeoffs}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            checks = tradeoff_checks(
                design.loc[use, names].reset_index(drop=True),
                Y.loc[use].reset_index(drop=True),
                expected,
                n_boot=acc.n_boot,
                level=acc.ci_level,
                method=acc.ci_method,
                seed=case.seed,
                groups=None if groups is None else groups[use],
                sources=spec.tradeoff_sources,
            )
        _label_group(checks, groups)
        checks.insert(0, "case", case.code)
        frames.append(checks)
    if not frames:
        return None, held
    return pd.concat(frames, ignore_index=True), held


def _ratios(
    spec: StudySpec,
    case: CaseSpec,
    X: pd.DataFrame,
    Y: pd.DataFrame,
    groups: np.ndarray | None,
    n_boot: int,
    seed: int,
) -> pd.DataFrame:
    acc = spec.acceptance
    kw = {
        "threshold": acc.uncertainty_ratio_max,
        "normalise": acc.ratio_normalisation,
        "n_boot": n_boot,
        "level": acc.ci_level,
        "seed": seed,
    }
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        if case.separate and "varied" in X.columns:
            return uncertainty_ratios_separate(
                X.assign(group=groups) if groups is not None else X,
                Y,
                varied="varied",
                groups="group" if groups is not None else None,
                **kw,
            )
        return uncertainty_ratios(X, Y, groups=groups, **kw)


def _robustness_case(
    spec: StudySpec, case: CaseSpec, res: pd.DataFrame, design: pd.DataFrame
) -> dict:
    acc = spec.acceptance
    outs = list(spec.outputs)
    ok = (res["status"] == "converged").to_numpy()
    groups_all = _group_labels(design, case)
    out: dict[str, Any] = {"ratios": None, "sobol": None, "elasticities": None, "conv": None}
    sobol_frames = []
    sample = np.ones(len(design), dtype=bool)
    if case.design == "sobol":
        labels = np.zeros(len(design), dtype=object) if groups_all is None else groups_all
        Ys, _ = _hold_constant(res[outs], groups_all, spec)
        for lab in dict.fromkeys(labels.tolist()):
            m = labels == lab
            if not ok[m].all():
                continue  # a Saltelli design needs every point of its blocks
            for o in outs:
                s = sobol_from_design(
                    design.loc[m].reset_index(drop=True),
                    Ys.loc[m, o].to_numpy(dtype=float),
                    names=list(case.vary),
                    n_boot=min(acc.n_boot, 500),
                    level=acc.ci_level,
                    seed=case.seed,
                )
                s.insert(0, "output", o)
                s.insert(0, "group", ALL if groups_all is None else lab)
                s.insert(0, "case", case.code)
                sobol_frames.append(s)
        sample = (design["block"] == "A").to_numpy()
    use = ok & sample
    groups = None if groups_all is None else groups_all[use]
    d = design.loc[use].reset_index(drop=True)
    Y, held = _hold_constant(res.loc[use, outs].reset_index(drop=True), groups, spec)
    out["held"] = held
    if sobol_frames:
        out["sobol"] = pd.concat(sobol_frames, ignore_index=True)
    if len(d) < _MIN_POINTS:
        return out
    Xcols = [*case.vary, *(["varied"] if case.separate and "varied" in d.columns else [])]
    X = d[Xcols]
    ratios = _ratios(spec, case, X, Y, groups, acc.n_boot, case.seed)
    _label_group(ratios, groups)
    ratios.insert(0, "case", case.code)
    out["ratios"] = ratios
    # elasticities d ln y / d ln x of a linear surrogate, per varied subset and group
    el = []
    labels = np.zeros(len(d), dtype=object) if groups is None else groups
    for names, m in _subsets(d, case):
        for lab in dict.fromkeys(labels.tolist()):
            mm = m & (labels == lab)
            if mm.sum() < _MIN_POINTS:
                continue
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                e = elasticity_regression(
                    d.loc[mm, names].reset_index(drop=True), Y.loc[mm].reset_index(drop=True)
                )
            e.insert(0, "group", ALL if groups is None else lab)
            e.insert(0, "case", case.code)
            el.append(e)
    if el:
        out["elasticities"] = pd.concat(el, ignore_index=True)
    # convergence: R on the first n points of every group (and varied input), n growing
    keys = [labels]
    if case.separate and "varied" in d.columns:
        keys.append(d["varied"].to_numpy())
    sidx = (
        pd.DataFrame({f"k{j}": k for j, k in enumerate(keys)})
        .groupby([f"k{j}" for j in range(len(keys))], sort=False)
        .cumcount()
        .to_numpy()
    )
    n_max = int(sidx.max()) + 1
    ns = np.unique(np.geomspace(min(10, n_max), n_max, 6).round().astype(int))
    conv = []
    for n in ns:
        m = sidx < n
        if m.sum() < _MIN_POINTS:
            continue
        r = _ratios(
            spec,
            case,
            X.loc[m].reset_index(drop=True),
            Y.loc[m].reset_index(drop=True),
            None if groups is None else groups[m],
            0,
            case.seed,
        )
        _label_group(r, groups)
        r = r[["group", "input", "output", "ratio"]].assign(n=int(n))
        r.insert(0, "case", case.code)
        conv.append(r)
    if conv:
        out["conv"] = pd.concat(conv, ignore_index=True)
    return out


# --------------------------------------------------------------------------------------------
# The trust table
def _envelope_text(env: pd.DataFrame | None, codes: Sequence[str]) -> str:
    if env is None:
        return "no validated envelope declared"
    e = env.set_index("case")
    inside = [c for c in codes if c in e.index and bool(e.loc[c, "inside"])]
    outside = [c for c in codes if c in e.index and not bool(e.loc[c, "inside"])]
    parts = []
    if inside:
        parts.append(f"{', '.join(inside)} inside the validated envelope")
    for c in outside:
        parts.append(f"{c} outside the validated envelope ({e.loc[c, 'outside']})")
    return "; ".join(parts)


def _case_suffix(cases: Mapping[str, Mapping[str, Any]], codes: Sequence[str], env) -> str:
    bits = []
    for c in codes:
        info = cases[c]
        txt = f"{c}: {info['points']} points"
        if info.get("failed"):
            txt += f", {info['failed']} not converged (excluded)"
        if info.get("held"):
            outs = [h.split("@")[0] for h in info["held"]]
            counts = {o: outs.count(o) for o in dict.fromkeys(outs)}
            txt += ", constant within resolution: " + ", ".join(
                o if n == 1 else f"{o} ({n} groups)" for o, n in counts.items()
            )
        bits.append(txt)
    return f" [cases {'; '.join(bits)}; {_envelope_text(env, codes)}]"


#: Order of cell verdicts for "the worse of two" (numerical and trade-off verification).
_ORDER = {FAIL: 0, PARTIAL: 1, NOT_ASSESSED: 1, PASS: 2}


def _cell(verdict: str, reason: str, failed: int) -> Cell:
    if failed and verdict == PASS:
        return Cell(
            PARTIAL,
            reason + f"; {failed} point(s) did not converge, so the criterion is not shown "
            "over the whole case",
        )
    return Cell(verdict, reason)


def _trust_table(
    spec: StudySpec,
    val: dict,
    checks: dict[str, pd.DataFrame | None],
    ratios: dict[str, pd.DataFrame | None],
    cases: dict[str, dict],
    env: pd.DataFrame | None,
    notes: Sequence[str],
    num: dict | None = None,
) -> TrustTable:
    cells: dict[tuple[str, str], Cell] = {}
    if val.get("rows") is not None:
        v, r = validation_verdict(val["rows"], val.get("vv20"))
        if val.get("skipped"):
            r += f"; {val['skipped']}"
        if val.get("u_num_note"):
            r += f"; {val['u_num_note']}"
        if val.get("failed"):
            r += f"; {val['failed']} reference point(s) did not converge"
        for note in [*val.get("extrapolation", []), *val.get("off_levels", [])]:
            r += f"; {note}"
        vcodes = [c for c, k in spec.cases.items() if k.kind == "validation"]
        if vcodes:
            r += f" [{_envelope_text(env, vcodes)}]"
        cells[("Validation", "environment")] = Cell(v, r)
    for step, results, verdict_of in (
        ("Verification", checks, tradeoff_verdict),
        ("Robustness", ratios, robustness_verdict),
    ):
        kind = step.lower()
        for scope in CONDITIONS:
            codes = [c for c, k in spec.cases.items() if k.kind == kind and k.scope == scope]
            if not codes:
                cells[(step, scope)] = Cell(
                    NOT_ASSESSED, f"no {kind} case with scope {scope!r} in the study"
                )
                continue
            frames = [results[c] for c in codes if results.get(c) is not None]
            failed = sum(int(cases[c].get("failed", 0)) for c in codes)
            suffix = _case_suffix(cases, codes, env)
            if not frames:
                cells[(step, scope)] = Cell(
                    FAIL, f"no case gave enough converged points for the statistics{suffix}"
                )
                continue
            df = pd.concat(frames, ignore_index=True)
            v, r = verdict_of(df)
            cells[(step, scope)] = _cell(v, r + suffix, failed)
    if num is not None:
        nv, nr = num["info"]["verdict"], num["info"]["reason"]
        for scope in CONDITIONS:
            cell = cells[("Verification", scope)]
            text = f"{cell.reason}; numerical verification: {nv} ({nr})"
            if cell.verdict == NOT_ASSESSED:
                cells[("Verification", scope)] = Cell(NOT_ASSESSED, text)
            else:
                worse = min(cell.verdict, nv, key=lambda x: _ORDER.get(x, 1))
                cells[("Verification", scope)] = Cell(worse, text)
    return TrustTable(
        cells=cells,
        label=spec.version or spec.name,
        envelope=env,
        notes=tuple(notes),
    )


# --------------------------------------------------------------------------------------------
# The driver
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
