"""The data the engine report shows: cycles and compressor operating points; its inputs.

:func:`cycle_data` is one cylinder's pressure-volume cycle at a solved point against the crank
angle from firing TDC; :func:`compressor_operating_point` the cycle-mean compressor operating
point in the map's corrected coordinates.  :func:`_validation_frame` and :func:`_calibrations`
bring the report's validation rows and calibration results into one form.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pandas as pd

from .inline_engine import CYCLE

__all__ = ["compressor_operating_point", "cycle_data"]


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
