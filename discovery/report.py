"""The discovery report: an HTML page with PNG plots, next to the JSON result.

Plots: whitened residuals by channel x held-out point before and after (heat maps), the
hypothesis ranking with its scores, parity of measured against predicted (held out, before and
after), and the sparse closure's inclusion probabilities when one was fitted. Tables: the
ranking, the sensors that would separate the two best hypotheses (when they are aliased or
nearly tied), and the closure's candidate locations with their chi-square (when a closure was
fitted).
"""

from __future__ import annotations

import html
import json
from pathlib import Path

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _heat(ax, table, title, lim):
    r = np.asarray(table["residuals"], float)
    im = ax.imshow(r.T, cmap="RdBu_r", vmin=-lim, vmax=lim, aspect="auto")
    ax.set_yticks(range(len(table["channels"])), table["channels"], fontsize=7)
    ax.set_xticks(range(len(table["ids"])), table["ids"], fontsize=7, rotation=90)
    ax.set_title(f"{title}: chi2 {table['chi2']:.1f}, RMS {table['rms']:.2f}", fontsize=9)
    return im


def _sensor_table(exp: dict) -> str:
    """The sensors that would separate the experiment's two hypotheses, as an HTML table."""
    a, b = exp["between"]
    rows = "".join(
        f"<tr><td>{html.escape(s['variable'])}</td><td>{html.escape(s['unit'])}</td>"
        f"<td>{s['sigma']:.3g} ({html.escape(s['sigma_rule'])})</td>"
        f"<td>{s['expected_chi2_separation']:.3g}</td></tr>"
        for s in exp["sensors"]
    )
    rec = exp.get("recorded_chi2_separation")
    told = f" (the recorded channels give {rec:.3g})" if rec is not None else ""
    return (
        f"<h2>Which sensor would tell {html.escape(a)} from {html.escape(b)}</h2>"
        f"<p>Expected chi-square separation a sensor adds at the training conditions{told}.</p>"
        "<table border=1 cellpadding=3><tr><th>variable</th><th>unit</th><th>sigma</th>"
        f"<th>expected chi2 separation</th></tr>{rows}</table>"
    )


def write_report(result: dict, out: str | Path) -> Path:
    """Write ``index.html`` and its PNGs into ``out`` (the JSON is :func:`pipeline.save`'s)."""
    plt = _plt()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    figs = []
    ho = result.get("holdout")
    if ho:
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.2), constrained_layout=True)
        both = np.abs(np.concatenate([np.ravel(ho[k]["residuals"]) for k in ("before", "after")]))
        lim = max(3.0, float(np.nanmax(both)) if both.size else 3.0)  # one scale for both
        im = _heat(axes[0], ho["before"], "held out, before", lim)
        _heat(axes[1], ho["after"], "held out, after", lim)
        fig.colorbar(im, ax=axes, label="(measured - predicted) / sigma")
        fig.savefig(out / "residuals.png", dpi=110)
        plt.close(fig)
        figs.append(("residuals.png", "Whitened residuals by channel and held-out point"))
        fig, ax = plt.subplots(figsize=(4.5, 4.2), constrained_layout=True)
        for key, mk in (("before", "o"), ("after", "x")):
            m = np.asarray(ho[key]["measured"], float)
            p = np.asarray(ho[key]["predicted"], float)
            s = np.asarray(ho[key]["sigma"], float)
            ax.scatter(
                ((p - m) / s).ravel(),
                np.repeat([range(m.shape[1])], m.shape[0], 0).ravel()
                + (0.15 if key == "after" else -0.15),
                marker=mk,
                label=key,
                s=14,
            )
        ax.axvline(0, color="k", lw=0.6)
        ax.set_yticks(range(len(ho["before"]["channels"])), ho["before"]["channels"], fontsize=7)
        ax.set_xlabel("(predicted - measured) / sigma")
        ax.set_title("parity (held out), in sensor uncertainties", fontsize=9)
        ax.legend(fontsize=7)
        fig.savefig(out / "parity.png", dpi=110)
        plt.close(fig)
        figs.append(("parity.png", "Parity of predictions, held-out points"))
    if result.get("ranking"):
        top = result["ranking"][:12]
        fig, ax = plt.subplots(figsize=(7, 0.3 * len(top) + 1.0), constrained_layout=True)
        labels = [f"{r['hypothesis']} @ {r['location']}" for r in top][::-1]
        ax.barh(labels, [r["score"] for r in top][::-1], color="tab:blue")
        ax.set_xlabel("score (chi-square reduction, 1 dof)")
        ax.tick_params(axis="y", labelsize=7)
        fig.savefig(out / "ranking.png", dpi=110)
        plt.close(fig)
        figs.append(("ranking.png", "Hypothesis ranking (score test at zero strength)"))
    cl = result.get("closure")
    if cl and cl.get("inclusion"):
        fig, ax = plt.subplots(figsize=(6, 2.5), constrained_layout=True)
        names = list(cl["inclusion"])
        ax.bar(names, [cl["inclusion"][n] for n in names])
        ax.set_ylabel("bootstrap inclusion probability")
        ax.tick_params(axis="x", labelsize=7, rotation=30)
        fig.savefig(out / "closure.png", dpi=110)
        plt.close(fig)
        figs.append(("closure.png", f"Sparse closure at {cl.get('location')}: {cl.get('form')}"))
    summary = {k: result.get(k) for k in ("detected", "chi2", "dof", "verdict", "adopted", "drift")}
    rows = "".join(
        f"<tr><td>{i + 1}</td><td>{html.escape(r['hypothesis'])}</td>"
        f"<td>{html.escape(r['location'])}</td><td>{r['score']:.2f}</td>"
        f"<td>{r['coefficient']:.4g} ± {r['uncertainty']:.2g} {html.escape(r['unit'])}</td>"
        f"<td>{html.escape(', '.join(r['aliased_with']))}</td></tr>"
        for i, r in enumerate(result.get("ranking", [])[:20])
    )
    body = [
        f"<h1>Discovery: {html.escape(str(result.get('model')))}</h1>",
        f"<p><b>Verdict: {html.escape(result['verdict'])}</b>; chi2 = {result['chi2']:.1f} on "
        f"{result['dof']} values (threshold {result['threshold']:.1f} at alpha = "
        f"{result['alpha']}).</p>",
        "<pre>" + html.escape(json.dumps(summary, indent=1, default=str)) + "</pre>",
    ]
    if ho:
        body.append(
            f"<p>Held out ({ho['n']} values): chi2 {ho['chi2_before']:.1f} &rarr; "
            f"{ho['chi2_after']:.1f}, RMS {ho['rms_before']:.2f} &rarr; {ho['rms_after']:.2f} "
            "(whitened; 1 = noise level).</p>"
        )
    exp = result.get("experiment")
    if exp:
        point = {k: v for k, v in exp.items() if k != "sensors"}
        body.append(
            "<p>Discriminating experiment: <pre>"
            + html.escape(json.dumps(point, indent=1, default=str))
            + "</pre></p>"
        )
        if exp.get("sensors"):
            body.append(_sensor_table(exp))
    if rows:
        body.append(
            "<h2>Ranking</h2><table border=1 cellpadding=3><tr><th>#</th><th>hypothesis</th>"
            "<th>location</th><th>score</th><th>coefficient (linearised)</th><th>aliased with"
            f"</th></tr>{rows}</table>"
        )
    cands = (cl or {}).get("candidates") or []
    if cands:
        crow = "".join(
            f"<tr><td>{html.escape(c['hypothesis'])} @ {html.escape(c['location'])}</td>"
            f"<td>{html.escape(c['reason'])}</td><td>{_num(c.get('chi2_constant'))}</td>"
            f"<td>{html.escape(str(c.get('closure') or '-'))}</td><td>{_num(c.get('chi2'))}</td>"
            f"<td>{_num(c.get('criterion'))}</td><td>{'yes' if c.get('adopted') else ''}</td></tr>"
            for c in cands
        )
        body.append(
            "<h2>Closure locations</h2><p>chi-square of each location's refit (data and "
            "prior), the criterion adds chi2_{1-alpha}(1) per new parameter.</p>"
            "<table border=1 cellpadding=3><tr><th>location</th><th>candidate because</th>"
            "<th>constant chi2</th><th>closure inserted</th><th>chi2</th><th>criterion</th>"
            f"<th>adopted</th></tr>{crow}</table>"
        )
    for f, cap in figs:
        body.append(f"<figure><img src='{f}'><figcaption>{html.escape(cap)}</figcaption></figure>")
    (out / "index.html").write_text(
        "<!doctype html><meta charset='utf-8'><title>seatwin discover</title>" + "\n".join(body)
    )
    return out / "index.html"


def _num(v) -> str:
    return "-" if v is None else f"{v:.1f}"
