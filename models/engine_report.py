"""HTML report of an engine's solved operating points, its validation and calibration.

:func:`write_engine_report` writes into one folder a self-contained ``index.html`` (inline
style, no scripts, no external resources) with relative links to PNG plots:

1. ``cylinder_pressure.png`` — cylinder pressure [bar] against crank angle [deg] from firing
   TDC (-360 ... 360 deg), one line per load;
2. ``log_pv.png`` — the same cycles as log p against log V;
3. ``compressor_map.png`` — the compressor map in the engine's scaled corrected coordinates
   (speed lines, surge line) with the operating line (cycle means at each load);
4. ``validation_errors.png`` — prediction errors [%] per parameter and load against the
   ± acceptance limits, the reference status shown by the bar's hatching;
5. ``calibration_convergence.png`` — calibration objective (weighted SSE) against model
   evaluations, log scale.

A plot whose input is missing is not drawn; the report says why in its place. Tables: the
engine's particulars, the operating points (the :data:`OUTPUTS` with units), the validation
in the layout of the seed paper's Table 10 (rows parameters, columns loads), the calibration
summary and the trust table. Every text is HTML-escaped. The PNGs are written first (each to a
temporary name, then renamed), ``index.html`` last, so a reader never finds a page that links
missing images.

Units: SI inside; the report shows pressures in bar, angles in degrees and speeds in rev/min,
as the labels say.
"""

from __future__ import annotations

import html
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from .engine_model import OUTPUTS
from .inline_engine import CYCLE

__all__ = ["PLOT_FILES", "write_engine_report", "cycle_data", "compressor_operating_point"]

#: resolution of the PNG plots [dots per inch]
DPI = 120

#: plot key -> PNG file name (in report order)
PLOT_FILES = {
    "cylinder_pressure": "cylinder_pressure.png",
    "log_pv": "log_pv.png",
    "compressor_map": "compressor_map.png",
    "validation_errors": "validation_errors.png",
    "calibration_convergence": "calibration_convergence.png",
}

_CAPTIONS = {
    "cylinder_pressure": "Cylinder pressure against crank angle",
    "log_pv": "log p – log V diagram",
    "compressor_map": "Compressor map and engine operating line",
    "validation_errors": "Validation errors against the acceptance limits",
    "calibration_convergence": "Calibration convergence",
}

#: hatching of a validation bar by reference status (published references are solid)
_HATCH = {"published": "", "derived": "..", "estimated": "///", "synthetic": "xx"}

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


class _Omitted(Exception):
    """A plot cannot be drawn; the message says why (shown in the report instead)."""


@dataclass
class _Section:
    key: str
    file: str | None  # PNG written, or None
    reason: str = ""  # why it was omitted


# ------------------------------------------------------------------ data from solved points
def _solved(points) -> list:
    """The points that carry a periodic solution, by decreasing load."""
    pts = [p for p in (points or []) if getattr(p, "solution", None) is not None]
    return sorted(pts, key=lambda p: -float(p.load_pct))


def cycle_data(engine, point, cylinder: int = 1) -> pd.DataFrame:
    """One cylinder's cycle at a solved point, sorted by crank angle.

    Columns: ``crank_angle_deg`` [deg] from firing TDC in [-360, 360), ``p_bar`` [bar],
    ``V`` [m3], ``time`` [s] (stage times of the collocation grid).
    """
    pre = f"unit{int(cylinder)}.cyl"
    v = point.solution.values([f"{pre}.theta", f"{pre}.p", f"{pre}.V"])
    theta = v[f"{pre}.theta"].to_numpy()
    # the crank angle grows by one cycle per period; theta = 0 (mod 4 pi) is the firing TDC
    angle = np.mod(theta + 0.5 * CYCLE, CYCLE) - 0.5 * CYCLE
    df = pd.DataFrame(
        {
            "crank_angle_deg": np.degrees(angle),
            "p_bar": v[f"{pre}.p"].to_numpy() / 1e5,
            "V": v[f"{pre}.V"].to_numpy(),
            "time": v["time"].to_numpy(),
        }
    )
    return df.sort_values("crank_angle_deg", kind="stable").reset_index(drop=True)


def _compressor_map(engine):
    """The engine's (unscaled) compressor map, a ``CompressorMap``."""
    return engine.spec.maps[0]


def _parameter(engine, point, name: str) -> float:
    return float(point.solution.p[engine.model.parameter_index[name]])


def compressor_operating_point(engine, point) -> dict:
    """Cycle-mean compressor operating point of a solved point.

    ``m_corr`` [kg/s] the mean corrected mass flow ``m sqrt(T_in/T_ref) / (p_in/p_ref)`` (the
    map's reference state), ``m_flow`` [kg/s] the mean actual flow, ``PR`` [-] the mean total
    pressure ratio, ``N_corr_rpm`` [rev/min] the mean corrected speed, ``surge_margin`` [-] the
    mean of PR_surge(m_corr)/PR - 1.
    """
    cmap = _compressor_map(engine)
    names = ["comp.m_flow", "comp.T_in", "comp.port_a.p", "comp.PR", "comp.N_corr"]
    sol = point.solution
    v = sol.values(names)
    w = np.asarray(sol.weights, dtype=float) / float(sol.period)
    m_corr = v["comp.m_flow"] * np.sqrt(v["comp.T_in"] / cmap.T_ref) * cmap.p_ref
    m_corr = m_corr / v["comp.port_a.p"]
    out = {
        "m_corr": float(w @ m_corr.to_numpy()),
        "m_flow": float(w @ v["comp.m_flow"].to_numpy()),
        "PR": float(w @ v["comp.PR"].to_numpy()),
        "N_corr_rpm": float(w @ v["comp.N_corr"].to_numpy()) * 30.0 / math.pi,
    }
    try:
        sm = sol.values(["comp.surge_margin"])["comp.surge_margin"].to_numpy()
        out["surge_margin"] = float(w @ sm)
    except KeyError:  # an engine without the variable: leave it out
        pass
    return out


# ------------------------------------------------------------------ plots
def _save(fig: Figure, out: Path, name: str) -> str:
    """Save ``fig`` as ``out/name`` (temporary file, then rename); returns ``name``."""
    tmp = out / f".{name}.tmp"
    fig.savefig(tmp, dpi=DPI, format="png", bbox_inches="tight")
    os.replace(tmp, out / name)
    return name


def _load_colors(n: int):
    from matplotlib import colormaps

    cm = colormaps["viridis"]
    return [cm(0.05 + 0.85 * i / max(n - 1, 1)) for i in range(n)]


def _cycles(engine, pts, cylinder) -> list[pd.DataFrame]:
    try:
        return [cycle_data(engine, pt, cylinder) for pt in pts]
    except KeyError as err:
        raise _Omitted(f"the engine has no cylinder {cylinder} variables ({err}).") from None


def _need_points(engine, points) -> list:
    pts = _solved(points)
    if not pts:
        if points:
            raise _Omitted("none of the operating points given carries a periodic solution.")
        raise _Omitted("no solved operating points were given.")
    return pts


def _plot_pressure(out, engine, points, cylinder):
    pts = _need_points(engine, points)
    fig = Figure(figsize=(8.0, 4.8))
    ax = fig.add_subplot()
    for pt, d, c in zip(pts, _cycles(engine, pts, cylinder), _load_colors(len(pts)), strict=True):
        ax.plot(d["crank_angle_deg"], d["p_bar"], color=c, lw=1.4, label=f"{pt.load_pct:g} %")
    ax.set_xlim(-360.0, 360.0)
    ax.set_xticks(np.arange(-360, 361, 90))
    ax.set_xlabel("crank angle from firing TDC [deg]")
    ax.set_ylabel("cylinder pressure [bar]")
    ax.set_title(f"{engine.spec.name}: cylinder {cylinder} pressure at each load")
    ax.grid(alpha=0.3)
    ax.legend(title="load", loc="upper left")
    fig.tight_layout()
    return _save(fig, out, PLOT_FILES["cylinder_pressure"])


def _plot_log_pv(out, engine, points, cylinder):
    pts = _need_points(engine, points)
    fig = Figure(figsize=(6.4, 4.8))
    ax = fig.add_subplot()
    for pt, d, c in zip(pts, _cycles(engine, pts, cylinder), _load_colors(len(pts)), strict=True):
        V = np.append(d["V"].to_numpy(), d["V"].iloc[0])  # close the loop
        p = np.append(d["p_bar"].to_numpy(), d["p_bar"].iloc[0])
        ax.plot(V, p, color=c, lw=1.2, label=f"{pt.load_pct:g} %")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("cylinder volume V [m³]")
    ax.set_ylabel("cylinder pressure p [bar]")
    ax.set_title(f"{engine.spec.name}: cylinder {cylinder}, log p – log V")
    ax.grid(alpha=0.3, which="both")
    ax.legend(title="load")
    fig.tight_layout()
    return _save(fig, out, PLOT_FILES["log_pv"])


def _plot_compressor(out, engine, points):
    pts = _need_points(engine, points)
    known = engine.model.parameter_index
    scales = ("comp.flow_scale", "comp.pr_scale", "comp.speed_scale")
    missing = [n for n in scales if n not in known]
    if missing:
        raise _Omitted(f"the engine has no compressor map parameters ({', '.join(missing)}).")
    cmap = _compressor_map(engine)
    data = cmap.data
    fs, ps, ss = (_parameter(engine, pts[0], n) for n in scales)
    ops = sorted(
        ((pt.load_pct, compressor_operating_point(engine, pt)) for pt in pts),
        key=lambda r: r[0],
    )
    fig = Figure(figsize=(8.0, 5.6))
    ax = fig.add_subplot()
    speeds = data.line_speeds
    label_every = max(1, data.n_lines // 6)
    for j in range(data.n_lines):
        sl = data.line(j)
        m = fs * np.asarray(data.mass_flow[sl])
        pr = 1.0 + ps * (np.asarray(data.pressure_ratio[sl]) - 1.0)
        ax.plot(m, pr, color="0.55", lw=0.8, label="speed lines" if j == 0 else None)
        if j % label_every == 0 or j == data.n_lines - 1:
            k = int(np.argmax(pr))
            rpm = ss * speeds[j] * 30.0 / math.pi
            ax.annotate(
                f"{rpm:,.0f}",
                (m[k], pr[k]),
                textcoords="offset points",
                xytext=(-4, 3),
                fontsize=7,
                color="0.35",
                ha="right",
            )
    ax.plot(
        fs * np.asarray(data.surge_mass_flow),
        1.0 + ps * (np.asarray(data.surge_pressure_ratio) - 1.0),
        color="tab:red",
        lw=1.8,
        label="surge line",
    )
    m_op = [op["m_corr"] for _, op in ops]
    pr_op = [op["PR"] for _, op in ops]
    ax.plot(m_op, pr_op, "o-", color="tab:blue", lw=1.8, ms=6, label="engine operating line")
    for (load, op), m, pr in zip(ops, m_op, pr_op, strict=True):
        ax.annotate(
            f"{load:g} %\n{op['N_corr_rpm']:,.0f} rev/min",
            (m, pr),
            textcoords="offset points",
            xytext=(6, -14),
            fontsize=7.5,
            color="tab:blue",
        )
    ax.set_xlabel(
        "corrected mass flow m·√(T_in/T_ref)/(p_in/p_ref) [kg/s] "
        f"(T_ref = {cmap.T_ref:g} K, p_ref = {cmap.p_ref / 1e3:g} kPa)"
    )
    ax.set_ylabel("total pressure ratio [-]")
    ax.set_title(
        f"{engine.spec.name}: compressor map scaled by flow {fs:.4g}, (PR - 1) {ps:.4g}, "
        f"speed {ss:.4g}\nspeed lines labelled with corrected speed [rev/min]",
        fontsize=9.5,
    )
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    return _save(fig, out, PLOT_FILES["compressor_map"])


def _plot_validation(out, rows: pd.DataFrame | None):
    if rows is None:
        raise _Omitted("no validation table was given.")
    rows = rows[np.isfinite(rows["error_pct"].to_numpy(dtype=float))]
    if rows.empty:
        raise _Omitted("the validation table has no finite prediction error.")
    params = list(dict.fromkeys(rows["parameter"]))
    loads = sorted(set(rows["load_pct"]), reverse=True)
    colors = dict(zip(loads, _load_colors(len(loads)), strict=True))
    width = 0.8 / len(loads)
    fig = Figure(figsize=(max(7.0, 1.2 * len(params) + 2.5), 5.0))
    ax = fig.add_subplot()
    for _, r in rows.iterrows():
        i = params.index(r["parameter"])
        k = loads.index(r["load_pct"])
        x = i - 0.4 + (k + 0.5) * width
        lim = float(r["limit_pct"])
        if math.isfinite(lim):
            ax.fill_between(
                [x - 0.5 * width, x + 0.5 * width], -lim, lim, color="0.88", lw=0, zorder=0
            )
            ax.hlines([-lim, lim], x - 0.5 * width, x + 0.5 * width, colors="0.4", lw=0.8)
        status = str(r["status"]).lower()
        ok = bool(r["pass"])
        ax.bar(
            x,
            float(r["error_pct"]),
            width=0.85 * width,
            color=colors[r["load_pct"]],
            hatch=_HATCH.get(status, "//"),
            edgecolor="black" if ok else "tab:red",
            linewidth=0.6 if ok else 1.8,
            alpha=1.0 if status == "published" else 0.75,
            zorder=2,
        )
        if r["role"] == "calibration":
            err = float(r["error_pct"])
            ax.annotate(
                "C",
                (x, err),
                textcoords="offset points",
                xytext=(0, 3 if err >= 0 else -10),
                ha="center",
                fontsize=7,
            )
    ax.axhline(0.0, color="black", lw=0.8)
    ax.set_xticks(range(len(params)))
    ax.set_xticklabels(params)
    ax.set_xlim(-0.6, len(params) - 0.4)
    ax.set_ylabel("prediction error 100 (predicted - reference) / reference [%]")
    ax.set_title("Validation errors; grey bands: ± acceptance limit of each row", fontsize=10)
    ax.grid(axis="y", alpha=0.3)
    from matplotlib.patches import Patch

    handles = [Patch(facecolor=colors[load], label=f"{load:g} % load") for load in loads]
    statuses = list(dict.fromkeys(str(s).lower() for s in rows["status"]))
    handles += [
        Patch(
            facecolor="white",
            edgecolor="black",
            hatch=_HATCH.get(s, "//"),
            label=f"{s or 'unknown'} reference",
        )
        for s in statuses
    ]
    handles.append(Patch(facecolor="white", edgecolor="tab:red", lw=1.8, label="fails its limit"))
    if (rows["role"] == "calibration").any():
        handles.append(Patch(facecolor="white", edgecolor="white", label="C: calibration target"))
    ax.legend(
        handles=handles,
        fontsize=8,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.09),
        ncol=min(len(handles), 5),
        frameon=False,
    )
    fig.tight_layout()
    return _save(fig, out, PLOT_FILES["validation_errors"])


def _history_curve(cal: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(evaluations, objective of each history entry, best objective so far) of one
    calibration, finite positive values only (a log axis)."""
    xs, ys, best = [], [], []
    for h in cal.get("history") or []:
        if not isinstance(h, dict):
            continue
        try:
            n = float(h.get("n_evaluations"))
            y = float(h.get("best_sse", h.get("sse")))
        except (TypeError, ValueError):
            continue  # e.g. a finite-difference entry of least squares (no objective value)
        if not (math.isfinite(y) and y > 0 and math.isfinite(n)):
            continue
        b = h.get("best_sse_so_far")
        b = float(b) if isinstance(b, int | float) and math.isfinite(b) and b > 0 else y
        xs.append(n)
        ys.append(y)
        best.append(min(b, best[-1]) if best else b)
    return np.array(xs), np.array(ys), np.array(best)


def _plot_convergence(out, cals: list[dict]):
    if not cals:
        raise _Omitted("no calibration result was given.")
    curves = [(c, *_history_curve(c)) for c in cals]
    curves = [c for c in curves if len(c[1])]
    if not curves:
        raise _Omitted(
            "the calibration result(s) hold no history of objective values against model "
            "evaluations."
        )
    fig = Figure(figsize=(7.0, 4.6))
    ax = fig.add_subplot()
    for (cal, x, y, best), color in zip(
        curves, ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown"), strict=False
    ):
        method = cal.get("label") or _method_name(cal.get("method", ""))
        each = "generation's best" if cal.get("method") == "nsga3" else "each call"
        ax.plot(x, y, "o", ms=3.5, color=color, alpha=0.6, label=f"{method}: {each}")
        ax.step(x, best, where="post", lw=1.6, color=color, label=f"{method}: best so far")
    ax.set_yscale("log")
    ax.set_xlabel("model evaluations [-]")
    ax.set_ylabel("objective: weighted sum of squared residuals [-]")
    ax.set_title("Calibration convergence")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, out, PLOT_FILES["calibration_convergence"])


# ------------------------------------------------------------------ inputs
def _validation_frame(rows) -> pd.DataFrame | None:
    """The validation rows as a DataFrame with every column of the layout (or None)."""
    if rows is None:
        return None
    df = pd.DataFrame(rows).copy() if not isinstance(rows, pd.DataFrame) else rows.copy()
    if df.empty:
        return None
    for col in ("parameter", "load_pct", "error_pct"):
        if col not in df.columns:
            raise ValueError(f"validation_rows: missing column {col!r}")
    df["load_pct"] = df["load_pct"].astype(float)
    for col in ("reference", "predicted", "error_pct", "limit_pct"):
        df[col] = pd.to_numeric(df[col], errors="coerce") if col in df.columns else math.nan
    if "pass" not in df.columns:
        df["pass"] = df["error_pct"].abs() <= df["limit_pct"]
    df["pass"] = df["pass"].map(_truth)
    for col in ("status", "role"):
        df[col] = df[col].fillna("").astype(str) if col in df.columns else ""
    return df


def _truth(v) -> bool:
    if isinstance(v, str):
        return v.strip().lower() in ("true", "pass", "yes", "1")
    try:
        return bool(v) and not (isinstance(v, float) and math.isnan(v))
    except (TypeError, ValueError):
        return False


def _calibrations(calibration) -> list[dict]:
    """Calibration input as a list of dicts (dict, result object, JSON path, or a list)."""
    if calibration is None:
        return []
    items = calibration if isinstance(calibration, list | tuple) else [calibration]
    out = []
    for c in items:
        if c is None:
            continue
        if isinstance(c, str | os.PathLike):
            c = json.loads(Path(c).read_text(encoding="utf-8"))
        elif hasattr(c, "to_dict") and not isinstance(c, dict):
            c = c.to_dict()
        out.append(dict(c))
    return out


def _method_name(method: str) -> str:
    return {"least_squares": "least squares", "nsga3": "NSGA-III"}.get(method, method or "?")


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


# ------------------------------------------------------------------ entry point
def write_engine_report(
    out_dir,
    engine,
    points,
    validation_rows=None,
    calibration=None,
    trust=None,
    title: str = "W8L50DF reference engine",
    cylinder: int = 1,
) -> Path:
    """Write ``out_dir/index.html`` and its PNG plots; returns the path of ``index.html``.

    ``engine``: the :class:`~seatwin.models.engine_model.Engine` the points were solved with;
    ``points``: its :class:`~seatwin.models.engine_model.EnginePoint` list; ``validation_rows``:
    DataFrame or list of dicts with ``parameter, load_pct, reference, predicted, error_pct,
    limit_pct, pass, status, role``; ``calibration``: a ``CalibrationResult.to_dict()`` dict
    (or the result, its JSON file, or a list of them); ``trust``: the dict of
    ``TrustAssessment.to_json_dict()``, optionally with ``"report"`` (a trust report folder or
    file to link); ``cylinder``: the cylinder whose cycle is plotted.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    points = list(points or [])
    val = _validation_frame(validation_rows)
    cals = _calibrations(calibration)
    makers = {
        "cylinder_pressure": lambda: _plot_pressure(out, engine, points, cylinder),
        "log_pv": lambda: _plot_log_pv(out, engine, points, cylinder),
        "compressor_map": lambda: _plot_compressor(out, engine, points),
        "validation_errors": lambda: _plot_validation(out, val),
        "calibration_convergence": lambda: _plot_convergence(out, cals),
    }
    sections = []
    for key, make in makers.items():
        try:
            sections.append(_Section(key, make()))
        except _Omitted as why:
            stale = out / PLOT_FILES[key]
            if stale.exists():  # a plot of an earlier report that this one does not have
                stale.unlink()
            sections.append(_Section(key, None, str(why)))
    sec = {s.key: s for s in sections}
    body = [
        f"<h1>{_e(title)}</h1>",
        "<h2>Engine</h2>",
        _engine_table(engine),
        "<h2>Operating points</h2>",
        _points_table(engine, points),
        _figure(sec["cylinder_pressure"]),
        _figure(sec["log_pv"]),
        _figure(sec["compressor_map"]),
        "<h2>Validation</h2>",
        _validation_html(val),
        _figure(sec["validation_errors"]),
        "<h2>Calibration</h2>",
        _calibration_html(cals),
        _figure(sec["calibration_convergence"]),
        "<h2>Trust assessment</h2>",
        _trust_html(trust, out),
    ]
    page = (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        f"<title>{_e(title)}</title>\n<style>{_STYLE}</style>\n</head>\n<body>\n"
        + "\n".join(body)
        + "\n</body>\n</html>\n"
    )
    index = out / "index.html"
    tmp = out / ".index.html.tmp"
    tmp.write_text(page, encoding="utf-8")
    os.replace(tmp, index)
    return index
