"""Numerical (solution) verification of a model: grid convergence and conservation residuals.

The model is evaluated at the same operating points with a resolution setting refined in
steps (crank-angle intervals, cells, time step, tolerance: one keyword of the model factory);
the results give, per output and operating point, the observed order, the Richardson
extrapolation and the grid convergence index (Roache 1998; Celik, Ghia, Roache, Freitas,
Coleman & Raad 2008, ASME J. Fluids Eng. 130, 078001; Oberkampf & Roy 2010, Ch. 8), computed by
:func:`seatwin.trust.verification.grid_convergence`.  Balance residuals returned by the model
(e.g. a relative mass-balance error) are checked against absolute tolerances.  This module
only does arithmetic on result tables; :func:`seatwin.trust.assess.assess` runs the model.

Levels and sizes (:func:`level_sizes`): a level is the keyword's value.  ``kind = "count"``
(a number of intervals or cells per fixed span) gives the representative size ``h = 1/level``;
``kind = "size"`` (a step or a tolerance) gives ``h = level``.  The refinement ratio between
consecutive levels is ``r = h_coarse / h_fine > 1``.

Uncertainty at the production level (the level every other step of the assessment runs at):
with ``f_ext`` the Richardson value of the triplet,

* monotone convergence: ``GCI_prod = Fs |f_prod - f_ext|`` (absolute); at the finest level this
  is Celik's ``GCI_fine21 = Fs |f1 - f2| / (r21^p - 1)``, at a coarser one Roache's
  ``GCI_coarse``;
* oscillatory convergence: ``GCI_prod = (f_max - f_min) / 2`` of the triplet (Stern, Wilson,
  Coleman & Paterson 2001);
* no change between the levels (every difference within the output's resolution): 0;
* divergent or indeterminate: no GCI, the check fails.

The standard numerical uncertainty for ASME V&V 20 is ``u_num = GCI_prod / Fs`` (for monotone
convergence ``|f_prod - f_ext|``, the Richardson error estimate itself;
:func:`seatwin.trust.verification.u_num_from_gci`).  A check passes when the relative
``GCI_prod / |f_prod|`` is at most the study's ``gci_max_pct`` (percent).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from ._util import FAIL, NOT_ASSESSED, PASS, fmt_num, verdict_from_flags
from .solution_verification import grid_convergence

__all__ = [
    "CONVERGED_CLASSES",
    "conservation_check",
    "grid_checks",
    "level_sizes",
    "numerical_verdict",
]

#: Convergence classes of :func:`~seatwin.trust.verification.grid_convergence` with a GCI.
CONVERGED_CLASSES = ("monotone", "oscillatory", "exact")
NOT_ASSESSABLE = "not assessable"
_RTOL = 1e-12  # relative slack of a threshold comparison (round-off of the arithmetic)


def level_sizes(levels: Sequence[float], kind: str = "count") -> tuple[list, np.ndarray]:
    """Levels sorted fine to coarse and their representative sizes ``h`` (increasing).

    ``kind = "count"``: ``h = 1 / level`` (more intervals is finer); ``"size"``: ``h = level``.
    """
    if kind not in ("count", "size"):
        raise ValueError(f"level kind must be 'count' or 'size', got {kind!r}")
    vals = [float(v) for v in levels]
    if len(vals) < 3 or any(not (np.isfinite(v) and v > 0) for v in vals):
        raise ValueError(f"need at least three positive levels, got {list(levels)}")
    if len(set(vals)) != len(vals):
        raise ValueError(f"levels must be distinct, got {list(levels)}")
    h = [1.0 / v if kind == "count" else v for v in vals]
    order = np.argsort(h)
    return [levels[i] for i in order], np.asarray(h, dtype=float)[order]


def _same(a: Any, b: Any) -> bool:
    try:
        return bool(np.isclose(float(a), float(b), rtol=1e-12, atol=0.0))
    except (TypeError, ValueError):
        return False


def grid_checks(
    results: pd.DataFrame,
    levels: Sequence[Any],
    outputs: Sequence[str],
    production: Any,
    gci_max_pct: float,
    kind: str = "count",
    fs: float = 1.25,
    p_formal: float | None = None,
    zero_atol: Mapping[str, float] | None = None,
) -> pd.DataFrame:
    """Three-level convergence checks of every output at every operating point.

    Parameters
    ----------
    results:
        One row per (level, operating point): columns ``level`` (the keyword's value),
        ``condition`` (label of the point) and the outputs; NaN where a point did not converge.
    levels:
        At least three levels (any order).
    outputs:
        Output columns to check.
    production:
        The level the rest of the assessment uses (one of ``levels``).
    gci_max_pct:
        Acceptance: relative ``GCI_prod / |f_prod|`` at most this [%].
    kind, fs, p_formal:
        Level kind (see :func:`level_sizes`), safety factor (1.25 for three grids, Roache
        1998), formal order of the scheme (only flags a differing observed order in ``note``).
    zero_atol:
        ``{output: resolution}``: differences up to it count as zero (solver noise).

    Returns
    -------
    pandas.DataFrame
        One row per output, point and consecutive triplet of levels (``triplet`` 1 = the finest
        three): the columns of :func:`~seatwin.trust.verification.grid_convergence` (``f1``
        finest) with its ``u_num`` renamed ``u_num_fine``, plus ``output``, ``condition``,
        ``quantity`` (``"output@condition"``), ``triplet``, ``primary`` (the finest triplet
        holding the production level: the one judged), ``level1``..``level3``,
        ``production``, ``f_prod``, ``gci_prod_abs`` (output unit), ``gci_prod_pct`` [%],
        ``u_num`` (``gci_prod_abs / fs``, output unit), ``gci_fine_pct`` [%],
        ``gci_max_pct``, ``passed`` and ``verdict`` (``pass``/``fail``/``not assessable``
        on the primary rows, empty on the others).
    """
    lv, h = level_sizes(levels, kind)
    n = len(lv)
    j_prod = next((j for j, v in enumerate(lv) if _same(v, production)), None)
    if j_prod is None:
        raise ValueError(f"production level {production!r} is not one of the levels {lv}")
    primary = max(0, j_prod - 2)  # finest triplet that holds the production level
    missing = [o for o in outputs if o not in results.columns]
    if missing:
        raise ValueError(f"results have no column(s) {missing} (outputs to check)")
    atol = dict(zero_atol or {})
    recs = []
    for cond in dict.fromkeys(results["condition"].tolist()):
        rows = results[results["condition"].map(lambda c, cond=cond: c == cond)]
        vals = {}
        for v in lv:
            r = rows[rows["level"].map(lambda x, v=v: _same(x, v))]
            vals[v] = r.iloc[0] if len(r) else None
        for o in outputs:
            f = np.array(
                [np.nan if vals[v] is None else float(vals[v][o]) for v in lv], dtype=float
            )
            for k in range(n - 2):
                sl = slice(k, k + 3)
                rec = _triplet(h[sl], f[sl], o, fs, p_formal, atol.get(o, 0.0))
                is_primary = k == primary
                m = j_prod - k  # position of the production level in this triplet
                rec.update(
                    {
                        "output": o,
                        "condition": cond,
                        "quantity": f"{o}@{cond}",
                        "triplet": k + 1,
                        "primary": is_primary,
                        "level1": lv[k],
                        "level2": lv[k + 1],
                        "level3": lv[k + 2],
                        "production": production,
                    }
                )
                rec.update(_production_uncertainty(rec, m if 0 <= m <= 2 else None, fs))
                rec["gci_fine_pct"] = 100.0 * float(rec.get("gci_fine", np.nan))
                rec["gci_max_pct"] = float(gci_max_pct)
                rec.update(_judge(rec, gci_max_pct) if is_primary else _not_judged())
                recs.append(rec)
    cols = [
        "output",
        "condition",
        "quantity",
        "triplet",
        "primary",
        "level1",
        "level2",
        "level3",
        "h1",
        "h2",
        "h3",
        "f1",
        "f2",
        "f3",
        "r21",
        "r32",
        "eps21",
        "eps32",
        "R",
        "convergence",
        "p",
        "f_ext",
        "e_a21",
        "e_ext21",
        "gci_fine",
        "gci_fine_abs",
        "gci_fine_pct",
        "u_num_fine",
        "production",
        "f_prod",
        "gci_prod_abs",
        "gci_prod_pct",
        "u_num",
        "gci_max_pct",
        "passed",
        "verdict",
        "note",
    ]
    return pd.DataFrame(recs, columns=cols)


def _triplet(h, f, name, fs, p_formal, zero_atol) -> dict:
    if not np.isfinite(f).all():
        return {
            "h1": h[0],
            "h2": h[1],
            "h3": h[2],
            "f1": f[0],
            "f2": f[1],
            "f3": f[2],
            "convergence": NOT_ASSESSABLE,
            "note": "no result at "
            + ", ".join(f"h = {hh:.4g}" for hh, ff in zip(h, f, strict=True) if not np.isfinite(ff))
            + " (the point did not converge)",
        }
    g = grid_convergence(h, f, fs=fs, p_formal=p_formal, names=[name], zero_atol=zero_atol)
    rec = g.iloc[0].to_dict()
    rec["u_num_fine"] = rec.pop("u_num")
    rec.pop("quantity")
    return rec


def _production_uncertainty(rec: dict, m: int | None, fs: float) -> dict:
    """``f_prod``, ``gci_prod_abs``, ``gci_prod_pct``, ``u_num`` (see the module docstring)."""
    nan = float("nan")
    if m is None:
        return {"f_prod": nan, "gci_prod_abs": nan, "gci_prod_pct": nan, "u_num": nan}
    f_prod = float(rec[f"f{m + 1}"])
    conv = rec.get("convergence")
    if conv == "monotone":
        gabs = fs * abs(f_prod - float(rec["f_ext"]))
    elif conv in ("oscillatory", "exact"):
        gabs = float(rec["gci_fine_abs"])  # half range / 0: the same for every level
    else:
        gabs = nan
    rel = gabs / abs(f_prod) if np.isfinite(gabs) and f_prod != 0 else nan
    if gabs == 0.0:
        rel = 0.0
    return {
        "f_prod": f_prod,
        "gci_prod_abs": gabs,
        "gci_prod_pct": 100.0 * rel,
        "u_num": gabs / fs,
    }


def _judge(rec: dict, gci_max_pct: float) -> dict:
    conv = rec.get("convergence")
    note = rec.get("note") or ""
    if conv == NOT_ASSESSABLE:
        return {"passed": False, "verdict": NOT_ASSESSABLE}
    if conv not in CONVERGED_CLASSES:
        return {"passed": False, "verdict": FAIL, "note": note or f"{conv}: no GCI"}
    g = rec["gci_prod_pct"]
    if not np.isfinite(g):
        extra = "relative GCI undefined at f_prod = 0"
        return {
            "passed": False,
            "verdict": NOT_ASSESSABLE,
            "note": f"{note}; {extra}" if note else extra,
        }
    ok = bool(g <= gci_max_pct * (1 + _RTOL))
    return {"passed": ok, "verdict": PASS if ok else FAIL}


def _not_judged() -> dict:
    return {"passed": None, "verdict": ""}


def conservation_check(
    results: pd.DataFrame, tolerances: Mapping[str, float], level_name: str = "level"
) -> pd.DataFrame:
    """Balance residuals against absolute tolerances, at every evaluated point.

    A residual output (e.g. a relative mass-balance error [-]) passes when ``max |r| <= tol``
    over every level and operating point: a conserved quantity should close to the solver
    tolerance at any resolution (iterative-error part of solution verification; Roache 1998,
    Oberkampf & Roy 2010, Ch. 7).  Points without a result (not converged) are left out and
    counted in ``missing``.

    Parameters
    ----------
    results:
        Rows with ``condition``, optionally ``level``, and one column per residual.
    tolerances:
        ``{residual column: tol}`` (residual unit).
    level_name:
        Name of the level (e.g. the resolution keyword) used in ``reason``.

    Returns
    -------
    pandas.DataFrame
        Columns ``output``, ``tol``, ``n``, ``missing``, ``max_abs``, ``worst_level``,
        ``worst_condition``, ``passed``, ``verdict``, ``reason``.
    """
    recs = []
    for name, tol in tolerances.items():
        if name not in results.columns:
            raise ValueError(f"results have no column {name!r} (conservation residual)")
        r = np.abs(results[name].to_numpy(dtype=float))
        ok = np.isfinite(r)
        tol = float(tol)
        rec: dict[str, Any] = {
            "output": name,
            "tol": tol,
            "n": int(ok.sum()),
            "missing": int((~ok).sum()),
            "max_abs": np.nan,
            "worst_level": None,
            "worst_condition": None,
        }
        if not ok.any():
            rec.update(
                passed=False,
                verdict=NOT_ASSESSABLE,
                reason=f"{name}: no converged point gave a value",
            )
            recs.append(rec)
            continue
        i = int(np.nanargmax(np.where(ok, r, -np.inf)))
        rec["max_abs"] = float(r[i])
        level = results["level"].iloc[i] if "level" in results.columns else None
        rec["worst_level"] = level.item() if isinstance(level, np.generic) else level
        cond = results["condition"].iloc[i]
        rec["worst_condition"] = cond.item() if isinstance(cond, np.generic) else cond
        where = f"condition {rec['worst_condition']}"
        if rec["worst_level"] is not None and not _isnan(rec["worst_level"]):
            where = f"{level_name} = {rec['worst_level']}, {where}"
        passed = bool(r[i] <= tol * (1 + _RTOL))
        rel = "<=" if passed else ">"
        rec.update(
            passed=passed,
            verdict=PASS if passed else FAIL,
            reason=f"{name}: max |r| {fmt_num(r[i])} {rel} tol {fmt_num(tol)} (at {where})",
        )
        recs.append(rec)
    cols = ["output", "tol", "n", "missing", "max_abs", "worst_level", "worst_condition"]
    return pd.DataFrame(recs, columns=[*cols, "passed", "verdict", "reason"])


def _isnan(v: Any) -> bool:
    return isinstance(v, float) and np.isnan(v)


def numerical_verdict(
    grid: pd.DataFrame | None, conservation: pd.DataFrame | None
) -> tuple[str, str]:
    """Verdict and reason of numerical verification from :func:`grid_checks` and
    :func:`conservation_check` rows.

    Every primary grid check (output at a point) and every conservation residual is one
    check: ``"pass"`` when all pass, ``"fail"`` when none does, ``"partial"`` otherwise (the
    rule of the other steps, :func:`seatwin.trust._util.verdict_from_flags`); a check that
    cannot be assessed (a point did not converge) counts as not passed.  Nothing to check gives
    ``"not assessed"``.
    """
    flags: list[bool] = []
    parts: list[str] = []
    if grid is not None and len(grid):
        g = grid[grid["primary"].astype(bool)]
        flags += [bool(x) for x in g["passed"]]
        thr = float(g["gci_max_pct"].iloc[0])
        prod = g["production"].iloc[0]
        n_ok = int(g["passed"].astype(bool).sum())
        txt = f"{n_ok}/{len(g)} grid-convergence checks with GCI <= {thr:g} % at level {prod}"
        gp = g["gci_prod_pct"].to_numpy(dtype=float)
        if np.isfinite(gp).any():
            i = int(np.nanargmax(gp))
            txt += f" (max GCI {fmt_num(gp[i])} % for {g['quantity'].iloc[i]})"
        parts.append(txt)
        bad = g[~g["passed"].astype(bool)]
        for verdict in (FAIL, NOT_ASSESSABLE):
            sel = bad[bad["verdict"] == verdict]
            if len(sel):
                items = [
                    f"{q} ({c}" + (f", GCI {fmt_num(x)} %" if np.isfinite(x) else "") + ")"
                    for q, c, x in zip(
                        sel["quantity"],
                        sel["convergence"],
                        sel["gci_prod_pct"].to_numpy(dtype=float),
                        strict=True,
                    )
                ]
                parts.append(f"{verdict}: " + ", ".join(items))
    if conservation is not None and len(conservation):
        flags += [bool(x) for x in conservation["passed"]]
        n_ok = int(conservation["passed"].astype(bool).sum())
        parts.append(
            f"{n_ok}/{len(conservation)} conservation residuals within tolerance: "
            + "; ".join(conservation["reason"].astype(str))
        )
    if not flags:
        return NOT_ASSESSED, "no numerical verification"
    return verdict_from_flags(flags), "; ".join(parts)
