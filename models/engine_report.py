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

import os
from pathlib import Path

# the name outside __all__ (DPI) is re-exported as `DPI as DPI`
from .engine_report_data import (
    _calibrations,
    _validation_frame,
    compressor_operating_point,
    cycle_data,
)
from .engine_report_html import (
    _STYLE,
    _calibration_html,
    _e,
    _engine_table,
    _figure,
    _points_table,
    _Section,
    _trust_html,
    _validation_html,
)
from .engine_report_plots import DPI as DPI
from .engine_report_plots import (
    PLOT_FILES,
    _Omitted,
    _plot_compressor,
    _plot_convergence,
    _plot_log_pv,
    _plot_pressure,
    _plot_validation,
)

__all__ = ["PLOT_FILES", "write_engine_report", "cycle_data", "compressor_operating_point"]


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
