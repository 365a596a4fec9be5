"""Plots of the trust steps' results (PNG): Spearman coefficients, histograms, validation errors.

:func:`plot_spearman` draws the trade-off checks with their bootstrap intervals,
:func:`plot_histograms` the Monte Carlo samples (optionally min-max normalised as in Eq. 4) and
:func:`plot_validation` the percentage errors against their acceptance limits.  Matplotlib
runs with the ``Agg`` backend (no display needed).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["plot_histograms", "plot_spearman", "plot_validation"]


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


_VCOLOR = {
    "confirmed": "tab:green",
    "not significant": "tab:gray",
    "contradicted": "tab:red",
    "no expectation": "tab:blue",
    "not assessable": "black",
}


def plot_spearman(checks: pd.DataFrame, path: str | os.PathLike, title: str = "") -> Path:
    """Spearman coefficients as bars with their bootstrap-CI whiskers, one panel per input.

    Bars are coloured by verdict (green confirmed, grey not significant, red contradicted,
    blue no expectation); the expected direction is shown as ``(+)``/``(-)`` after the output
    name.  With groups, one bar per group side by side.  Saved as PNG.
    """
    plt = _plt()
    inputs = list(dict.fromkeys(checks["input"]))
    outs = list(dict.fromkeys(checks["output"]))
    groups = list(dict.fromkeys(checks["group"])) if "group" in checks.columns else [None]
    fig, axes = plt.subplots(
        1,
        len(inputs),
        figsize=(3.2 * len(inputs) + 1, 0.45 * len(outs) * max(1, len(groups)) + 1.5),
        squeeze=False,
        sharey=True,
    )
    height = 0.8 / len(groups)
    for ax, inp in zip(axes[0], inputs, strict=True):
        ci = checks[checks["input"] == inp]
        for gi, g in enumerate(groups):
            cg = ci if g is None else ci[ci["group"] == g]
            for oi, out in enumerate(outs):
                r = cg[cg["output"] == out]
                if len(r) == 0:
                    continue
                r = r.iloc[0]
                y = oi + (gi - (len(groups) - 1) / 2) * height
                err = np.array(
                    [[max(r["rho"] - r["ci_low"], 0)], [max(r["ci_high"] - r["rho"], 0)]]
                )
                ax.barh(
                    y,
                    r["rho"],
                    height=height * 0.9,
                    color=_VCOLOR.get(r["verdict"], "k"),
                    xerr=err if np.all(np.isfinite(err)) else None,
                    capsize=2,
                    alpha=0.85,
                )
        ax.axvline(0, color="k", lw=0.8)
        ax.set_xlim(-1.05, 1.05)
        ax.set_title(str(inp))
        ax.set_xlabel("Spearman ρ")
    labels = []
    for out in outs:
        e = checks.loc[(checks["output"] == out) & checks["expected"].notna(), "expected"]
        sgn = "" if e.empty else (" (+)" if e.iloc[0] > 0 else " (−)")
        labels.append(f"{out}{sgn}")
    axes[0][0].set_yticks(range(len(outs)), labels)
    axes[0][0].invert_yaxis()
    handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in _VCOLOR.values()]
    fig.legend(
        handles, list(_VCOLOR), loc="lower center", ncol=len(_VCOLOR), fontsize=7, frameon=False
    )
    if title:
        fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    p = Path(path)
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p


def plot_histograms(
    samples: pd.DataFrame,
    path: str | os.PathLike,
    columns: Sequence[str] | None = None,
    by: str | None = None,
    bins: int = 30,
    normalise: bool = False,
    title: str = "",
) -> Path:
    """Monte Carlo histograms, one panel per column (optionally overlaid per group ``by``).

    ``normalise=True`` applies the min-max normalisation of Eq. 4 first, so the panels show
    the distributions whose variances enter the uncertainty ratio.  Saved as PNG.
    """
    from .robustness import minmax

    plt = _plt()
    cols = (
        list(columns)
        if columns is not None
        else [c for c in samples.select_dtypes("number").columns if c != by]
    )
    ncol = min(3, len(cols))
    nrow = math.ceil(len(cols) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.4 * ncol, 2.6 * nrow), squeeze=False)
    groups = [None] if by is None else list(dict.fromkeys(samples[by]))
    for k, c in enumerate(cols):
        ax = axes[k // ncol][k % ncol]
        allv = samples[c].to_numpy(dtype=float)
        finite = allv[np.isfinite(allv)]
        lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
        if normalise:
            edges = np.linspace(0.0, 1.0, bins + 1)
        elif hi > lo:
            edges = np.linspace(lo, hi, bins + 1)
        else:
            edges = np.linspace(lo - 0.5, lo + 0.5, bins + 1)
        for g in groups:
            v = samples[c] if g is None else samples.loc[samples[by] == g, c]
            v = v.to_numpy(dtype=float)
            v = v[np.isfinite(v)]
            if normalise:
                v = minmax(v)
            ax.hist(v, bins=edges, alpha=0.6 if by else 0.9, label=None if g is None else str(g))
        ax.set_title(str(c), fontsize=9)
        if by and k == 0:
            ax.legend(fontsize=7, title=by, title_fontsize=7)
    for k in range(len(cols), nrow * ncol):
        axes[k // ncol][k % ncol].set_visible(False)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    p = Path(path)
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p


def plot_validation(rows: pd.DataFrame, path: str | os.PathLike, title: str = "") -> Path:
    """Validation errors (Eq. 2) against their acceptance limits, one panel per output.

    The shaded band is the effective limit ``+-limit_eff_pct`` at every condition; markers are
    green when the row passes and red when it fails, shaped by the reference status
    (o published, s derived, ^ estimated, D synthetic).  Saved as PNG.
    """
    plt = _plt()
    outs = list(dict.fromkeys(rows["output"]))
    ncol = min(3, len(outs))
    nrow = math.ceil(len(outs) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.4 * ncol, 2.6 * nrow), squeeze=False)
    marker = {"published": "o", "derived": "s", "estimated": "^", "synthetic": "D"}
    for k, out in enumerate(outs):
        ax = axes[k // ncol][k % ncol]
        r = rows[rows["output"] == out].reset_index(drop=True)
        x = np.arange(len(r))
        lim = r["limit_eff_pct"].to_numpy(dtype=float)
        ax.fill_between(x, -lim, lim, step="mid", color="tab:green", alpha=0.15, lw=0)
        ax.step(x, lim, where="mid", color="tab:green", lw=0.8)
        ax.step(x, -lim, where="mid", color="tab:green", lw=0.8)
        for i, rr in r.iterrows():
            ax.plot(
                i,
                rr["error_pct"],
                marker.get(rr["status"], "x"),
                color="tab:green" if rr["passed"] else "tab:red",
            )
        ax.axhline(0, color="k", lw=0.6)
        if k == 0:
            for st in dict.fromkeys(rows["status"]):
                ax.plot([], [], marker.get(st, "x"), color="0.4", label=str(st))
            ax.legend(fontsize=7, loc="best")
        ax.set_xticks(x, [str(c) for c in r["condition"]], fontsize=8)
        ax.set_title(f"{out} [{r['limit_text'].iloc[0]}]", fontsize=9)
        ax.set_ylabel("E [%]")
    for k in range(len(outs), nrow * ncol):
        axes[k // ncol][k % ncol].set_visible(False)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    p = Path(path)
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p
