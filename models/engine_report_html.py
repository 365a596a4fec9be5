"""The HTML of the engine report: its tables, figure blocks and style.

Tables of the engine's particulars (:func:`_engine_table`), the operating points
(:func:`_points_table`), the validation in the layout of the seed paper's Table 10
(:func:`_validation_html`), the calibration (:func:`_calibration_html`) and the trust
assessment (:func:`_trust_html`); a figure block per plot, or the reason it was omitted
(:func:`_figure`).  Every text is HTML-escaped (:func:`_e`); cells show numbers to four
significant digits (:func:`_fmt`).
"""

from __future__ import annotations

import html
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from .engine_model import OUTPUTS
from .engine_report_data import _method_name, compressor_operating_point

__all__: list[str] = []

_CAPTIONS = {
    "cylinder_pressure": "Cylinder pressure against crank angle",
    "log_pv": "log p – log V diagram",
    "compressor_map": "Compressor map and engine operating line",
    "validation_errors": "Validation errors against the acceptance limits",
    "calibration_convergence": "Calibration convergence",
}

_VALIDATION_COLUMNS = (
    "parameter",
    "load_pct",
    "reference",
    "predicted",
    "error_pct",
    "limit_pct",
    "pass",
    "status",
    "role",
)


@dataclass
class _Section:
    key: str
    file: str | None  # PNG written, or None
    reason: str = ""  # why it was omitted


# ------------------------------------------------------------------ HTML
def _e(v) -> str:
    return html.escape(str(v), quote=True)


def _fmt(v, digits: int = 4) -> str:
    """A value for a table cell (numbers to ``digits`` significant digits, lists joined)."""
    if v is None:
        return "—"
    if isinstance(v, bool | np.bool_):
        return "yes" if v else "no"
    if isinstance(v, list | tuple | np.ndarray):
        return ", ".join(_fmt(x, digits) for x in v)
    if isinstance(v, int | np.integer):
        return str(int(v))
    if isinstance(v, float | np.floating):
        if not math.isfinite(float(v)):
            return "—" if math.isnan(float(v)) else ("∞" if v > 0 else "−∞")
        x = float(v)
        if x == 0.0 or not 1e-3 <= abs(x) < 1e7:
            return f"{x:.{digits}g}"
        decimals = max(0, digits - 1 - math.floor(math.log10(abs(x))))
        text = f"{x:.{decimals}f}"  # no exponent in the usual range (18495, not 1.85e+04)
        return text.rstrip("0").rstrip(".") if "." in text else text
    if isinstance(v, dict):
        return "; ".join(f"{k}: {_fmt(x, digits)}" for k, x in v.items())
    return str(v)


def _table(header, rows, cls: str = "") -> str:
    """An HTML table; header and cells are plain text (escaped here) unless given as
    ``("html", markup)`` tuples."""

    def cell(tag, v):
        if isinstance(v, tuple) and len(v) == 2 and v[0] == "html":
            return f"<{tag}>{v[1]}</{tag}>"
        return f"<{tag}>{_e(v)}</{tag}>"

    head = "".join(cell("th", h) for h in header)
    body = "\n".join("<tr>" + "".join(cell("td", v) for v in r) + "</tr>" for r in rows)
    c = f' class="{_e(cls)}"' if cls else ""
    return f"<table{c}>\n<thead><tr>{head}</tr></thead>\n<tbody>\n{body}\n</tbody>\n</table>"


def _records_table(records, skip=()) -> str:
    if not records:
        return "<p>(empty)</p>"
    cols = list(dict.fromkeys(k for r in records for k in r if k not in skip))
    return _table(cols, [[_fmt(r.get(c)) for c in cols] for r in records])


def _figure(section: _Section) -> str:
    cap = _CAPTIONS[section.key]
    if section.file is None:
        return (
            f'<div class="figure" id="{_e(section.key)}"><h3>{_e(cap)}</h3>'
            f'<p class="omitted">Plot omitted: {_e(section.reason)}</p></div>'
        )
    return (
        f'<div class="figure" id="{_e(section.key)}"><h3>{_e(cap)}</h3>'
        f'<img src="{_e(section.file)}" alt="{_e(cap)}"></div>'
    )


def _engine_table(engine) -> str:
    s = engine.spec
    rows = [
        ("name", s.name, ""),
        ("description", s.description, ""),
        ("cylinders", s.cylinders, "-"),
        ("firing order", "-".join(str(c) for c in s.firing_order), ""),
        ("bore", _fmt(s.bore * 1e3), "mm"),
        ("stroke", _fmt(s.stroke * 1e3), "mm"),
        ("rated speed", _fmt(s.speed_rpm), "rev/min"),
        ("rated power", _fmt(s.rated_power / 1e3), "kW"),
        ("cycle period at rated speed", _fmt(s.period * 1e3), "ms"),
    ]
    return _table(("particular", "value", "unit"), rows)


def _points_table(engine, points) -> str:
    pts = sorted(points or [], key=lambda p: -float(p.load_pct))
    if not pts:
        return "<p>No operating points were given.</p>"
    header = ["output", "unit", *[f"{p.load_pct:g} % load" for p in pts], "description"]
    rows = [["ambient temperature", "K", *[_fmt(p.ambient_temperature) for p in pts], "inlet air"]]
    keys = list(OUTPUTS) + sorted({k for p in pts for k in p.outputs if k not in OUTPUTS})
    for k in keys:
        unit, desc = OUTPUTS.get(k, ("", ""))
        rows.append([k, unit, *[_fmt(p.outputs.get(k)) for p in pts], desc])
    ops = []
    for p in pts:
        try:
            ops.append(compressor_operating_point(engine, p) if p.solution is not None else {})
        except KeyError:  # an engine without these variables: leave them out
            ops.append({})
    extra = (
        ("m_corr", "kg/s", "compressor corrected mass flow, cycle mean (map reference state)"),
        ("PR", "-", "compressor total pressure ratio, cycle mean"),
        ("surge_margin", "-", "compressor surge margin PR_surge/PR - 1, cycle mean"),
    )
    for k, unit, desc in extra:
        if any(k in op for op in ops):
            rows.append([f"compressor {k}", unit, *[_fmt(op.get(k)) for op in ops], desc])
    rows.append(["solve time", "s", *[_fmt(getattr(p, "seconds", None), 3) for p in pts], ""])
    return _table(header, rows)


def _validation_html(df: pd.DataFrame | None) -> str:
    if df is None:
        return "<p>No validation table was given.</p>"
    loads = sorted(set(df["load_pct"]), reverse=True)
    header = [
        "parameter",
        "unit",
        *[f"{load:g} % load" for load in loads],
        "limit [%]",
        "reference status",
    ]
    rows = []
    for par, g in df.groupby("parameter", sort=False):
        cells = []
        for load in loads:
            r = g[g["load_pct"] == load]
            if r.empty:
                cells.append("—")
                continue
            r = r.iloc[0]
            verdict = "pass" if r["pass"] else "FAIL"
            cls = "pass" if r["pass"] else "fail"
            tags = [str(r["status"]) or "status not given"]
            if r["role"]:
                tags.append(str(r["role"]))
            cells.append(
                (
                    "html",
                    f'<span class="{cls}">{_e(_signed(r["error_pct"]))} % {_e(verdict)}</span>'
                    f'<br><span class="tag">{_e(", ".join(tags))}</span>',
                )
            )
        limits = sorted({float(v) for v in g["limit_pct"] if math.isfinite(float(v))})
        statuses = {}
        for _, r in g.iterrows():
            statuses.setdefault(r["status"] or "not given", []).append(f"{r['load_pct']:g}")
        status_text = "; ".join(f"{s} at {', '.join(ls)} %" for s, ls in statuses.items())
        rows.append(
            [
                par,
                OUTPUTS.get(par, ("",))[0],
                *cells,
                " / ".join(f"±{v:g}" for v in limits) or "—",
                status_text,
            ]
        )
    n_pass = int(df["pass"].sum())
    n_est = int((df["status"].str.lower() != "published").sum())
    summary = (
        f"<p>{n_pass} of {len(df)} rows within their limit. Cell: prediction error "
        "100 (predicted - reference) / reference [%], its verdict, and the reference status "
        f"and role. {n_est} of {len(df)} references are not published values (estimated, "
        "derived or synthetic): a pass against them shows consistency with the estimate, "
        "not agreement with a measurement.</p>"
    )
    long = _table(
        _VALIDATION_COLUMNS,
        [
            [_fmt(r[c]) if c != "pass" else _fmt(bool(r[c])) for c in _VALIDATION_COLUMNS]
            for _, r in df.iterrows()
        ],
    )
    return (
        summary
        + _table(header, rows, "table10")
        + f"<details><summary>All validation rows</summary>{long}</details>"
    )


def _signed(v) -> str:
    v = float(v)
    return f"{v:+.2f}" if math.isfinite(v) else "—"


def _calibration_html(cals: list[dict]) -> str:
    if not cals:
        return "<p>No calibration result was given.</p>"
    parts = []
    for cal in cals:
        method = cal.get("label") or _method_name(cal.get("method", ""))
        obj = cal.get("objective") or {}
        ok = cal.get("success", True)
        summary = [
            ("method", method),
            ("converged", _fmt(bool(ok)) + (f" ({cal['message']})" if cal.get("message") else "")),
            ("objective: weighted SSE", _fmt(obj.get("sse"))),
            ("objective: RMS weighted residual", _fmt(obj.get("rms"))),
            (
                "targets / parameters",
                f"{_fmt(obj.get('n_targets'))} / {_fmt(obj.get('n_parameters'))}",
            ),
            ("reduced chi²", _fmt(obj.get("reduced_chi2"))),
            ("model evaluations", _fmt(cal.get("n_evaluations"))),
            ("wall time [s]", _fmt(cal.get("seconds"), 3)),
        ]
        if cal.get("jacobian"):
            summary.append(("Jacobian", cal["jacobian"]))
        parts.append(f"<h3>{_e(method)}</h3>" + _table(("item", "value"), summary))
        params = cal.get("parameters") or {}
        bounds = cal.get("bounds") or {}
        units = cal.get("units") or {}
        unc = cal.get("uncertainties") or {}
        if params:
            rows = []
            for n, v in params.items():
                b = bounds.get(n) or (None, None)
                rows.append(
                    [
                        n,
                        _fmt(v, 6),
                        units.get(n, ""),
                        _fmt(unc.get(n)) if unc else "—",
                        f"{_fmt(b[0])} … {_fmt(b[1])}",
                    ]
                )
            parts.append(
                _table(("parameter", "value", "unit", "standard uncertainty", "bounds"), rows)
            )
        warns = cal.get("warnings") or []
        if warns:
            parts.append("<ul>" + "".join(f"<li>{_e(w)}</li>" for w in warns) + "</ul>")
    return "\n".join(parts)


def _trust_html(trust: dict | None, out: Path) -> str:
    if not trust:
        return "<p>No trust assessment was given.</p>"
    parts = [
        f'<p class="verdict">Verdict: <strong>{_e(trust.get("verdict", "not given"))}</strong>'
        + (f" — {_e(trust['reason'])}" if trust.get("reason") else "")
        + "</p>"
    ]
    cv = trust.get("condition_verdicts")
    if cv:
        parts.append(_table(("condition", "verdict"), [(k, v) for k, v in cv.items()]))
    if trust.get("table"):
        parts.append("<h3>Trust table</h3>" + _records_table(trust["table"]))
    val = (trust.get("validation") or {}).get("percentage")
    if val:
        parts.append("<h3>Validation (percentage criterion)</h3>" + _records_table(val))
    report = trust.get("report")
    if report:
        target = Path(report)
        if target.is_dir() and (target / "report.html").exists():
            target = target / "report.html"
        try:
            href = os.path.relpath(target, out)
        except ValueError:  # another drive
            href = str(target)
        href = href.replace(os.sep, "/")
        parts.append(f'<p>Full trust report: <a href="{_e(href)}">{_e(href)}</a></p>')
    return "\n".join(parts)


_STYLE = """
body { font-family: sans-serif; margin: 1.5em auto; max-width: 72em; color: #222; }
table { border-collapse: collapse; margin: 0.6em 0 1.2em; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: left; vertical-align: top; }
th { background: #eee; }
.pass { color: #176117; font-weight: bold; }
.fail { color: #b00020; font-weight: bold; }
.tag { color: #666; font-size: 0.85em; }
.omitted { font-style: italic; color: #8a5a00; }
.figure img { max-width: 100%; border: 1px solid #ddd; }
.verdict { font-size: 1.1em; }
"""
