"""The PNG plots of the engine report, one function per plot of :data:`PLOT_FILES`.

Each ``_plot_*`` function writes its file into the report folder (to a temporary name, then
renamed) and returns the file name, or raises :class:`_Omitted` saying why the plot cannot be
drawn (the report shows the reason in its place).  Figures are made without pyplot
(``matplotlib.figure.Figure``).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from .engine_report_data import (
    _compressor_map,
    _method_name,
    _parameter,
    _solved,
    compressor_operating_point,
    cycle_data,
)

__all__ = ["PLOT_FILES"]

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

#: hatching of a validation bar by reference status (published references are solid)
_HATCH = {"published": "", "derived": "..", "estimated": "///", "synthetic": "xx"}


class _Omitted(Exception):
    """A plot cannot be drawn; the message says why (shown in the report instead)."""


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
