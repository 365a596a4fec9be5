"""The result of an assessment: the trust table from the steps, and :class:`TrustAssessment`.

:func:`_trust_table` fills the trust table (Tables 5/15) from the results of the steps: one
column per case ``scope``, each cell with its reason, the cases' points and the
validated-envelope status; numerical verification enters both verification cells (the worse of
the two verdicts).  :class:`TrustAssessment` is the
:class:`~seatwin.trust.table_assessment.Assessment` with what the driver adds, its JSON summary
and its report.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ._util import FAIL, NOT_ASSESSED, PARTIAL, PASS, frame_to_html, frame_to_markdown
from .compare import ASSESSMENT_SCHEMA
from .robustness import robustness_verdict
from .spec_types import StudySpec
from .table_assessment import Assessment
from .table_model import CONDITIONS, Cell, TrustTable
from .table_plots import plot_histograms
from .table_report import write_report
from .tradeoffs import tradeoff_verdict
from .validation import validation_verdict

__all__ = ["TrustAssessment"]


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
