"""The report of an assessment: Markdown, HTML and JSON with the tables in the paper's formats.

:func:`write_report` writes ``report.md``, ``report.html`` and ``trust.json`` of an
:class:`~seatwin.trust.table_assessment.Assessment`, with the PNG plots of
:mod:`seatwin.trust.table_plots` linked from its sections.
"""

from __future__ import annotations

import html
import json
import os
from pathlib import Path

import pandas as pd

from ._util import frame_to_html, frame_to_markdown
from .robustness import ratio_table
from .table_assessment import Assessment
from .table_plots import plot_histograms, plot_spearman, plot_validation
from .tradeoffs import tradeoff_table
from .validation import table10

__all__ = ["write_report"]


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
