"""Where the closure goes: several candidate locations, each fitted, the best by likelihood.

When the refit of the best library hypotheses leaves the residual above noise, a sparse closure
(:mod:`seatwin.discovery.closure`) lets one hypothesis' strength vary with the state of its
location. The score tests rank what the existing calibration parameters (the priors) cannot
absorb, so a hypothesis whose constant form *is* a prior's signature (an efficiency loss of a
component whose efficiency scale is a prior) scores nothing, although a state-dependent
version of it may be exactly what the recordings hold: the re-tune then moves that prior
(the constant part of the effect) and what is left looks like physics elsewhere. The location
of the closure is therefore not taken from the ranking alone. The candidates are

* the ``n_top`` best physical hypotheses by the two-sided score (a closure may change sign),
  as ranked by the score tests; and
* for every prior the re-tune moved by at least ``z_min`` posterior standard deviations, the
  hypotheses at that prior's component (the name before its last dot) whose whitened
  signature is parallel to the prior's (``|cos| >= ALIAS_COS`` before any projection: the
  prior absorbs their constant form): the prior's drift and the new physics may be one effect
  there.

Each candidate is refit with a constant strength of free sign (the existing parameters within
their priors), its sparse closure is regressed on the location's state, and where the closure
can be written into the model (:func:`seatwin.discovery.hypotheses.closure_insertable`) it is
inserted and its coefficients refit with the parameters. A candidate's version is the closure
version when inserted, else its constant-strength refit. The versions are compared by their
refit objective (data and prior chi-square) penalised by ``chi2_{1 - alpha}(1)`` per new
parameter (the strength, or the closure's terms): the likelihood-ratio level at which the chain
accepts one more parameter elsewhere. The smallest is adopted; the others are reported with
their chi-square.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy import stats

from .closure import sparse_closure
from .evaluate import evaluator
from .fit import fit
from .hypotheses import apply_closure, closure_insertable
from .locate import ALIAS_COS
from .refits import physical_evaluator, prior_params, strength_param
from .version import base_system


def moved_priors(rt, theta0, names, z_min=2.0) -> dict:
    """The priors the re-tune ``rt`` moved by at least ``z_min`` posterior standard deviations
    from ``theta0``: ``{name: z}``."""
    out = {}
    for k in names:
        u = rt.uncertainties.get(k, np.nan)
        if not (np.isfinite(u) and u > 0):
            continue
        z = (rt.values[k] - theta0[k]) / u
        if abs(z) >= z_min:
            out[k] = float(z)
    return out


def _cos(a, b) -> float:
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    if na == 0.0 or nb == 0.0:
        return 0.0
    return float(a @ b) / (na * nb)


def candidates(scores, hypotheses, J, G, cal_names, rt, theta0, n_top=2, z_min=2.0) -> list:
    """The closure's candidate locations (module docstring): a list of dicts ``{"hypothesis",
    "reason", "beta", "scale", "start"}``, without repeats: the constant refit starts from the
    strength ``beta`` (of scale ``scale``) with the priors at ``start`` (None: their
    commissioning values). A hypothesis a moved prior absorbs has no score estimate (the prior
    takes its constant form): it starts from the re-tune's optimum with that prior's shift
    handed to the strength (``beta = g.j / g.g * shift``, g and j the whitened signatures of
    the strength and the prior) and the prior at its commissioning value. ``J`` (n x p) and
    ``G`` (n x h) are the whitened signatures of the priors ``cal_names`` and of
    ``hypotheses`` at zero strength."""
    out: dict = {}

    def eligible(h, beta):
        # a parameter modification may change sign; an inserted element (a loss, a leak) only
        # with a positive strength
        return not h.is_sensor and (h.edit[:1] == ("modify",) or beta > 0)

    ranked = sorted(
        (s for s in scores if eligible(s.hypothesis, s.beta)), key=lambda s: -s.two_sided
    )
    for s in ranked[:n_top]:
        out[s.hypothesis.key] = {
            "hypothesis": s.hypothesis,
            "reason": f"two-sided score {s.two_sided:.1f}",
            "beta": s.beta,
            "scale": s.uncertainty,
            "start": None,
        }
    if rt is None:
        return list(out.values())
    moved = moved_priors(rt, theta0, cal_names, z_min)
    for p, z in sorted(moved.items(), key=lambda kv: -abs(kv[1])):
        comp = p.rsplit(".", 1)[0]
        jp = J[:, cal_names.index(p)]
        for k, h in enumerate(hypotheses):
            if h.key in out or comp not in (h.location, *h.components):
                continue
            g = G[:, k]
            c = _cos(g, jp)
            gg = float(g @ g)
            # an inserted element needs a positive strength: the one along the prior's shift
            if abs(c) < ALIAS_COS or gg <= 0.0 or not eligible(h, np.sign(c) * z):
                continue
            # the start: the re-tune's optimum with the prior's shift handed to the strength
            # (whose signature is the prior's), the prior back at its commissioning value
            beta = float(g @ jp) / gg * (rt.values[p] - theta0[p])
            out[h.key] = {
                "hypothesis": h,
                "reason": f"re-tune moved {p} by {z:+.1f} posterior sigma (signature cos {c:+.3f})",
                "beta": beta,
                "scale": 1.0 / np.sqrt(gg),
                "start": {**rt.values, p: theta0[p]},
            }
    return list(out.values())


def _interior(fr, h) -> bool:
    """Whether the strength of the refit ``fr`` of ``h`` is off the bounds of a one-sided
    hypothesis (:func:`seatwin.discovery.refits.strength_param`: 0, and 0.99 for a
    fraction); then the free-sign refit has the same optimum."""
    if h.sign <= 0:
        return True
    v, u = fr.values[h.strength], fr.uncertainties.get(h.strength, np.nan)
    tol = 1e-3 * (u if np.isfinite(u) and u > 0 else max(abs(v), 1e-300))
    return v > tol and not (h.unit == "1" and 0.99 - v <= tol)


def select(ctx, cands, confirmed, alpha, say) -> tuple[dict | None, list[dict]]:
    """Fit every candidate of :func:`candidates` (module docstring) and return ``(best,
    reports)``. ``ctx``: the chain's context (``setup``, ``parameter_file``, ``base``, ``aug``,
    ``train``, ``seed``, ``alpha`` and the function ``whitened``). ``confirmed``:
    ``{hypothesis key: (h, fit, evaluator)}`` of the refits done, reused when their strength is
    off its bounds. ``best`` holds ``h``,
    ``fit``, ``evaluator``, ``closure`` (the sparse closure's dict) and ``version`` (``(evc,
    values, names, used)`` of the inserted closure, or None)."""
    setup, train = ctx["setup"], ctx["train"]
    channels = train.channels
    n = len(train) * len(channels)
    penalty = float(stats.chi2.ppf(1.0 - alpha, 1))
    reports, best = [], None
    for c in cands:
        h = dataclasses.replace(c["hypothesis"], sign=0)
        rep = {"hypothesis": h.kind, "location": h.location, "reason": c["reason"]}
        reports.append(rep)
        try:
            done = confirmed.get(h.key)
            if done is not None and _interior(done[1], done[0]):
                _, fr, ev = done
            else:
                ev = physical_evaluator(setup, h, ctx["parameter_file"], ctx["base"], ctx["aug"])
                pars = prior_params(setup, ev, c["start"]) + [
                    strength_param(h, c["beta"], c["scale"])
                ]
                fr = fit(ev, train, pars)
        except Exception as err:  # a version that cannot be solved is not a candidate
            rep["error"] = f"constant refit: {err}"
            say(f"  closure candidate {h.key}: refit failed ({err})")
            continue
        rep.update(
            chi2_constant=fr.chi2, strength=fr.values[h.strength], evaluations=fr.n_evaluations
        )
        entry = {"h": h, "fit": fr, "evaluator": ev, "closure": None, "version": None}
        chi2, k = fr.chi2, 1
        try:
            cl = sparse_closure(
                setup, ev, train, h, fr.values[h.strength], fr.values, seed=ctx["seed"]
            )
        except Exception as err:  # reported, the constant version stands
            cl = {"location": h.location, "error": str(err)}
        entry["closure"] = cl
        rep["closure_regression"] = cl.get("form", cl.get("error"))
        used = {f: v for f, v in (cl.get("coefficients") or {}).items() if v != 0.0}
        # a closure of the constant alone is the constant-strength version (nothing to insert)
        if used and set(used) != {"1"} and closure_insertable(h, used):
            try:
                entry["version"] = _insert(ctx, h, fr, cl, used, ev)
            except Exception as err:
                rep["error"] = f"closure refit: {err}"
        if entry["version"] is not None:
            frc = entry["version"][4]
            chi2, k = frc.chi2, len(entry["version"][3])
            rep.update(
                closure=cl["form"], chi2_closure=frc.chi2, evaluations_closure=frc.n_evaluations
            )
        rep.update(chi2=chi2, new_parameters=k, criterion=chi2 + penalty * k)
        rep["threshold"] = float(stats.chi2.ppf(1.0 - alpha, n - k))
        say(
            f"  closure candidate {h.key} ({c['reason']}): constant chi2 {fr.chi2:.1f}"
            + (f", closure {cl['form']} chi2 {chi2:.1f}" if entry["version"] else "")
            + f"; criterion {rep['criterion']:.1f}"
        )
        if best is None or rep["criterion"] < best["report"]["criterion"]:
            best = {**entry, "report": rep}
    for rep in reports:
        rep["adopted"] = best is not None and rep is best["report"]
    return best, reports


def _insert(ctx, h, fr, cl, used, ev):
    """The closure ``used`` (feature -> coefficient) of ``h`` written into the model and its
    coefficients refit (free) with the existing parameters (priors), started from the
    regression's values. On an engine each condition starts from the constant-strength
    version's point there (``ev``, the evaluator of the refit ``fr``): the closure with its
    constant term at that strength and the others at zero is that version, so the engine solves
    there first (the mapped point a solution) and continues to the regression's coefficients
    (:meth:`seatwin.discovery.engine.EngineEvaluator._continuation_start`). Returns
    ``(evaluator, values, names, used, fit)`` and completes ``cl`` (its ``form``, ``refit``,
    training chi-square and whether it explains the data)."""
    setup, train = ctx["setup"], ctx["train"]
    channels = train.channels
    sysc = base_system(setup, ctx["parameter_file"])
    names = apply_closure(sysc, h, used, cl["m_ref"])
    evc = evaluator(sysc, setup, {}, reference=ctx["base"])
    if hasattr(evc, "starts"):  # an engine evaluator, and so is the candidate's ev
        evc.starts = ev
        evc.start_map = {
            nm: (h.strength, 0.0) if f == "1" else (None, 0.0)
            for f, nm in zip(used, names, strict=True)
        }
    pars = prior_params(setup, evc, fr.values) + [
        {
            "name": nm,
            "start": xi,
            "lower": None,
            "upper": None,
            "prior": None,
            "scale": max(abs(xi), 1e-3),
        }
        for nm, xi in zip(names, used.values(), strict=True)
    ]
    frc = fit(evc, train, pars)
    vals = dict(frc.values)
    used = {f: vals[nm] for f, nm in zip(used, names, strict=True)}
    rc = ctx["whitened"](train, evc.predict(train.conditions, channels, vals))
    n = len(train) * len(channels)
    thr_c = float(stats.chi2.ppf(1.0 - ctx["alpha"], n - len(used)))
    cl["refit"] = frc.as_dict()
    cl.update(
        inserted=True,
        parameters=names,
        chi2_train=float(np.sum(rc**2)),
        threshold=thr_c,
        explained=bool(np.sum(rc**2) <= thr_c),
    )
    cl["form_regression"] = cl["form"]
    cl["form"] = f"{h.strength} = " + " + ".join(
        f"{v:.4g}" + ("" if f == "1" else f" {f}") for f, v in used.items()
    )
    return evc, vals, names, used, frc
