"""The discovery chain: detect, re-tune, locate, name, model, show the fit improve.

:func:`discover` takes a model's set-up (:mod:`seatwin.discovery.setup`) and recordings in the
one recordings format (:mod:`seatwin.models.recordings`) and never sees how they were made.

1. **Split**: a fraction ``holdout`` of the distinct operating conditions (fixed ``seed``) is
   held out of every fit and used only for the before/after comparison.
2. **Detect**: whitened residuals ``r = (m - y(theta0)) / s`` of the model at its commissioning
   parameters; ``chi2 = sum r^2`` against the chi-square distribution with ``dof = n`` (the
   number of recorded values): detected when ``chi2 > chi2_{1-alpha}(n)``. On recordings that
   hold only noise of the stated uncertainties this fires with probability alpha.
3. **Re-tune**: the existing calibration parameters refit within their priors
   (:mod:`seatwin.discovery.fit`); if the refit leaves ``chi2 <= chi2_{1-alpha}(n)`` (data plus
   prior terms) the verdict is "parameter drift", naming the parameters that moved by more
   than twice their posterior uncertainty, each with the parameters it is aliased with
   (posterior correlation of magnitude at least ``ALIAS_COS``: the recordings fix only their
   combination).
4. **Locate and name**: score tests of every library hypothesis at zero strength on one
   augmented model holding them all (:mod:`seatwin.discovery.locate`), aliased hypotheses and a
   discriminating experiment: an operating point, and the sensors not recorded that would
   separate the two best (:mod:`seatwin.discovery.sensors`). A hypothesis whose derivative
   at zero strength misleads (an orifice, ``signature = "secant"``) is scored on its secant
   signature instead (:func:`secant_signatures`).
5. **Model it**: the best ``confirm`` hypotheses are each inserted alone as a new model version
   and refit (strength free, existing parameters held near their commissioning values by their
   priors); the one with the smallest chi-square is adopted. Explained when ``chi2 <=
   chi2_{1-alpha}(n - 1)``; the verdict is "sensor fault" for a sensor hypothesis, "missing
   physics" otherwise. When nothing explains the residual, a sparse closure
   (:mod:`seatwin.discovery.closure`) is fitted at each of several candidate locations (the
   best by the two-sided score, and the hypotheses a significantly moved prior absorbs) and the
   one of the best penalised likelihood adopted (:mod:`seatwin.discovery.closure_location`).
6. **Show the fit improve**: chi-square and RMS of the whitened residuals on the held-out
   points, before (commissioning model) and after (new version), per channel and per point.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from . import closure_location as cloc
from .evaluate import evaluator
from .fit import fit
from .hypotheses import is_sensor, library
from .locate import ALIAS_COS, discriminating_point, score_tests
from .refits import confirm_refits, prior_params, typical_flow
from .sensors import rank_sensors
from .setup import SetupError
from .version import base_system, edited_system, version_dict

ALPHA = 0.01


def split_holdout(rec, fraction: float = 0.25, seed: int = 0):
    """Row labels (train, holdout): ``round(fraction * k)`` of the k distinct operating
    conditions (at least one when fraction > 0 and k > 1) chosen with ``seed``."""
    cond = rec.conditions.round(9)
    keys = [tuple(r) for r in cond.to_numpy()]
    distinct = sorted(set(keys))
    k = len(distinct)
    n_hold = int(round(fraction * k))
    if fraction > 0 and k > 1:
        n_hold = min(max(n_hold, 1), k - 1)
    else:
        n_hold = 0
    rng = np.random.default_rng(seed)
    held = {distinct[i] for i in rng.choice(k, size=n_hold, replace=False)} if n_hold else set()
    hold = [i for i, key in zip(rec.ids, keys, strict=True) if key in held]
    train = [i for i, key in zip(rec.ids, keys, strict=True) if key not in held]
    return train, hold


def whitened(rec, pred: pd.DataFrame) -> np.ndarray:
    ch = rec.channels
    return (rec.values[ch].to_numpy() - pred[ch].to_numpy()) / rec.sigma[ch].to_numpy()


def fit_table(rec, pred) -> dict:
    """chi2 and RMS of the whitened residuals, overall, per channel and per point."""
    r = whitened(rec, pred)
    return {
        "chi2": float(np.sum(r**2)),
        "rms": float(np.sqrt(np.mean(r**2))),
        "n": int(r.size),
        "per_channel": {
            c: {"chi2": float(np.sum(r[:, j] ** 2)), "rms": float(np.sqrt(np.mean(r[:, j] ** 2)))}
            for j, c in enumerate(rec.channels)
        },
        "per_point": {
            str(i): {"chi2": float(np.sum(r[k] ** 2)), "rms": float(np.sqrt(np.mean(r[k] ** 2)))}
            for k, i in enumerate(rec.ids)
        },
        "residuals": r.tolist(),
        "channels": list(rec.channels),
        "ids": [str(i) for i in rec.ids],
        "measured": rec.values[rec.channels].to_numpy().tolist(),
        "predicted": pred[rec.channels].to_numpy().tolist(),
        "sigma": rec.sigma[rec.channels].to_numpy().tolist(),
    }


def detect(r: np.ndarray, alpha: float = ALPHA) -> dict:
    """Chi-square test of whitened residuals ``r`` (any shape): ``chi2 = sum r^2`` against
    ``chi2_{1-alpha}(dof)`` with ``dof = r.size`` (the model at its commissioning values, no
    parameter fitted). Under noise of the stated uncertainties it fires with probability
    ``alpha``."""
    r = np.asarray(r, float)
    chi2 = float(np.sum(r**2))
    dof = int(r.size)
    thr = float(stats.chi2.ppf(1.0 - alpha, dof))
    return {
        "detected": chi2 > thr,
        "chi2": chi2,
        "dof": dof,
        "threshold": thr,
        "p_value": float(stats.chi2.sf(chi2, dof)),
    }


def secant_signatures(aug, rec, channels, Y0, r0, J, G, hypotheses, prior_sigma, say=None):
    """The whitened signature columns of ``G`` with the derivative at zero strength replaced by
    the secant ``(y(beta) - y(0)) / beta`` for every hypothesis whose ``signature`` is
    ``"secant"`` (an orifice: :mod:`seatwin.discovery.hypotheses`). The trial strength beta is
    first the score test's estimate from the derivative (when it is not positive: the strength
    whose derivative moves the whitened residuals by a norm of 1), at most the strength whose
    derivative alone moves them by twice the residual's norm; when the estimate from the
    secant lies outside ``[beta / 2, 2 beta]``, the secant is taken once more at it (within the
    same limit). When the model does not solve a point at the trial, the secant is taken at a
    quarter of it, and when not there either, the derivative stays. Returns
    ``(G, {hypothesis key: {"trial", "limit", "beta_derivative", "beta"}})`` (one evaluation of
    the augmented model at ``rec``'s points per secant)."""
    idx = [k for k, h in enumerate(hypotheses) if getattr(h, "signature", "") == "secant"]
    if not idx:
        return G, {}
    G = np.array(G, float, copy=True)
    r = r0.ravel()
    sig = rec.sigma[channels].to_numpy()
    y0 = Y0[channels].to_numpy()
    info = {}
    for k in idx:
        h = hypotheses[k]
        (first,) = score_tests(r, J, G[:, [k]], [h], prior_sigma=prior_sigma)
        b0 = first.beta
        norm = max(float(np.linalg.norm(G[:, k])), 1e-300)
        # at most the strength whose linearised effect alone is twice the whole residual: a
        # hypothesis the parameters nearly absorb has an estimate far beyond anything the
        # recordings show, where the model may have no solution
        cap = 2.0 * max(float(np.linalg.norm(r)), 1.0) / norm
        trial = min(b0, cap) if np.isfinite(b0) and b0 > 0 else 1.0 / norm
        evaluations, retried = 0, False
        while evaluations < 2:
            try:
                y1 = aug.predict(rec.conditions, channels, {h.strength: trial})
            except (RuntimeError, ValueError, ArithmeticError) as err:
                # the model not solved there (a solver error, an implausible root): once more
                # at a quarter of the strength, else the derivative stays
                if say:
                    say(f"secant signature of {h.key} at {trial:.4g} {h.unit} failed ({err})")
                if not retried:
                    retried, trial = True, trial / 4.0
                    continue
                if evaluations == 0:  # no secant taken: the derivative's column stays
                    info[h.key] = {"trial": trial, "beta_derivative": b0, "error": str(err)}
                else:  # the column of the secant before
                    info[h.key]["error"] = f"at {trial:.4g}: {err}"
                break
            evaluations += 1
            G[:, k] = ((y1[channels].to_numpy() - y0) / trial / sig).ravel()
            (sk,) = score_tests(r, J, G[:, [k]], [h], prior_sigma=prior_sigma)
            info[h.key] = {"trial": trial, "limit": cap, "beta_derivative": b0, "beta": sk.beta}
            if say:
                say(
                    f"secant signature of {h.key} at {trial:.4g} {h.unit}: strength estimate "
                    f"{sk.beta:.4g} (derivative at zero: {b0:.4g})"
                )
            if not (np.isfinite(sk.beta) and sk.beta > 0) or 0.5 <= sk.beta / trial <= 2.0:
                break
            if min(sk.beta, cap) == trial:
                break
            trial = min(sk.beta, cap)
    return G, info


def discover(
    setup,
    rec,
    parameter_file=None,
    holdout: float = 0.25,
    seed: int = 0,
    alpha: float = ALPHA,
    confirm: int = 2,
    closure: bool = True,
    experiments: bool = True,
    log=None,
) -> dict:
    """Run the discovery chain (module docstring) and return the result as a JSON-ready dict
    (the keys of ``seatwin discover --json`` and the details the report uses)."""
    t0 = time.perf_counter()
    say = log or (lambda msg: None)
    # wall time per stage of the chain [s] (result["timings"])
    timings: dict = {}
    mark = [t0]

    def lap(stage):
        now = time.perf_counter()
        timings[stage] = timings.get(stage, 0.0) + now - mark[0]
        mark[0] = now

    train_ids, hold_ids = split_holdout(rec, holdout, seed)
    train, hold = rec.subset(train_ids), rec.subset(hold_ids) if hold_ids else None
    channels = rec.channels
    n = len(train) * len(channels)

    # the augmented model: every testable hypothesis at zero strength
    probe = base_system(setup, parameter_file)
    hyps = library(probe, setup, channels)
    testable = [h for h in hyps if h.testable]
    physical = [h for h in testable if not h.is_sensor]
    aug_sys, links = edited_system(setup, physical, parameter_file, typical_flow(setup))
    base = evaluator(probe, setup, parameter_file=parameter_file, unedited=True)
    aug = evaluator(aug_sys, setup, links, reference=base)
    prior_params(setup, aug)  # the priors' bounds checked before any solve
    theta0 = {p.name: aug.value(p.name) for p in setup.calibration}
    cal_names = [p.name for p in setup.calibration]
    strengths = [h.strength for h in testable]
    say(
        f"augmented model: {len(physical)} physical and {len(testable) - len(physical)} sensor "
        f"hypotheses at zero strength; {len(train)} training, {len(hold_ids)} held-out points"
    )
    lap("models")
    Y0, D = aug.predict(train.conditions, channels, {}, cal_names + strengths)
    lap("detection")
    if hasattr(base, "starts"):
        # the unedited engine's further conditions (the sensor refits') start from the
        # augmented model's points there, which hold every one of its variables
        base.starts = aug
    r0 = whitened(train, Y0)
    det = detect(r0, alpha)
    chi2_0, threshold, detected = det["chi2"], det["threshold"], det["detected"]
    result = {
        "model": setup.name,
        "detected": bool(detected),
        "chi2": chi2_0,
        "dof": n,
        "alpha": alpha,
        "threshold": threshold,
        "p_value": det["p_value"],
        "verdict": "consistent",
        "ranking": [],
        "adopted": None,
        "drift": None,
        "retune": None,
        "experiment": None,
        "signatures": {},
        "closure": None,
        "train_ids": [str(i) for i in train_ids],
        "holdout_ids": [str(i) for i in hold_ids],
        "untestable": [
            {"hypothesis": h.kind, "location": h.location, "reason": h.reason}
            for h in hyps
            if not h.testable
        ],
    }
    new_values: dict = {}
    closure_version = None
    adopted_ev = None
    adopted_h = []
    adopted_fit = None

    if detected:
        say(f"detected: chi2 = {chi2_0:.1f} > {threshold:.1f} (dof {n})")
        # 2. re-tune the existing parameters within their priors
        rt = fit(aug, train, prior_params(setup, aug)) if cal_names else None
        if rt is not None:
            result["retune"] = rt.as_dict()
            say(f"re-tune: chi2 = {rt.chi2:.1f} ({rt.n_evaluations} point evaluations)")
        lap("re-tune")
        # "within their priors": every shift inside the prior's two-sided 1 - alpha range
        # (Bonferroni over the p parameters), and the whole residual down to noise
        z_prior = (
            {
                p.name: abs(rt.values[p.name] - theta0[p.name]) / p.prior_sigma
                for p in setup.calibration
            }
            if rt is not None
            else {}
        )
        z_max = float(stats.norm.ppf(1.0 - alpha / (2.0 * max(len(cal_names), 1))))
        if rt is not None:
            result["retune"]["prior_z"] = z_prior
            result["retune"]["prior_z_limit"] = z_max
        # 3-4. locate and name: score tests on the augmented model (before the drift verdict:
        # a drift explains the residual only if no hypothesis beats it significantly)
        sig = train.sigma[channels].to_numpy()
        Dw = D / sig[:, :, None]
        J = Dw[:, :, : len(cal_names)].reshape(n, -1)
        G = Dw[:, :, len(cal_names) :].reshape(n, -1)
        Lam = np.array([p.prior_sigma for p in setup.calibration])
        G, result["signatures"] = secant_signatures(
            aug, train, channels, Y0, r0, J, G, testable, Lam, say
        )
        lap("secant signatures")
        scores = score_tests(r0.ravel(), J, G, testable, prior_sigma=Lam)
        result["ranking"] = [
            {
                "hypothesis": s.hypothesis.kind,
                "location": s.hypothesis.location,
                "score": s.score,
                "aliased_with": s.aliased_with,
                "coefficient": s.beta,
                "uncertainty": s.uncertainty,
                "unit": s.hypothesis.unit,
                "verdict_class": s.hypothesis.verdict,
                "components": list(s.hypothesis.components),
                "chi2_left": s.chi2_left,
            }
            for s in scores
        ]
        drift_ok = rt is not None and rt.chi2 <= threshold and max(z_prior.values()) <= z_max
        say("ranking: " + "; ".join(f"{s.hypothesis.key} {s.score:.1f}" for s in scores[:5]))
        # 5. model it: confirm the best few by a nonlinear refit of each alone
        # the best few physical and the best few sensor hypotheses (a sensor signature is
        # simple and often scores high on a residual it cannot explain)
        pos = [s for s in scores if s.score > 0]
        picks = [s for s in pos if not s.hypothesis.is_sensor][:confirm] + [
            s for s in pos if s.hypothesis.is_sensor
        ][:confirm]
        confirmed, result["refits_skipped"] = confirm_refits(
            setup, train, picks, rt, aug, base, parameter_file, say
        )
        lap("refits")
        confirmed.sort(key=lambda c: c[1].chi2)
        best = confirmed[0] if confirmed else None
        thr1 = float(stats.chi2.ppf(1.0 - alpha, n - 1))
        # drift or new term: the likelihood-ratio test of one more parameter (chi-square with
        # one dof at level alpha) between the re-tuned model and the best new version
        lr_thr = float(stats.chi2.ppf(1.0 - alpha, 1))
        if drift_ok and (best is None or rt.chi2 - best[1].chi2 < lr_thr):
            moved = {
                k: (rt.values[k] - theta0[k]) / max(rt.uncertainties[k], 1e-300) for k in cal_names
            }
            named = [k for k, z in moved.items() if abs(z) >= 2.0] or [
                max(moved, key=lambda k: abs(moved[k]))
            ]
            # parameters the recordings cannot tell apart: posterior correlation |rho| >=
            # ALIAS_COS (the score tests' aliasing level); a drift of one of them is
            # reported with the others (the recordings fix only their combination)
            cov = np.asarray(rt.covariance, float)
            sd = np.sqrt(np.maximum(np.diag(cov), 1e-300))
            rho = cov / np.outer(sd, sd)
            idx = {k: rt.names.index(k) for k in cal_names}
            aliased = {
                k: [j for j in cal_names if j != k and abs(rho[idx[k], idx[j]]) >= ALIAS_COS]
                for k in named
            }
            result["verdict"] = "parameter drift"
            result["drift"] = {
                "parameters": named,
                "values": {k: rt.values[k] for k in named},
                "commissioning": {k: theta0[k] for k in named},
                "uncertainties": {k: rt.uncertainties[k] for k in named},
                "z": {k: moved[k] for k in named},
                "aliased_with": aliased,
                "correlation": {
                    a: {b: float(rho[idx[a], idx[b]]) for b in cal_names if b != a}
                    for a in cal_names
                },
                "shifts": {k: rt.values[k] - theta0[k] for k in cal_names},
            }
            new_values = dict(rt.values)
            adopted_fit = rt
            say(f"parameter drift: {named}")
        elif best is not None:
            h, fr, ev = best
            adopted_ev = ev
            explained = fr.chi2 <= thr1
            top = scores[0]
            rivals = [s for s in scores[1:] if s.hypothesis.key in top.aliased_with] or [
                s for s in scores[1:2] if s.score > 0.5 * top.score
            ]
            lap("refits")
            if experiments and rivals:
                result["experiment"] = _experiment(aug, setup, channels, train, top, rivals[0])
                result["experiment"].update(_sensors(aug, probe, setup, train, top, rivals[0]))
                lap("experiment")
            if not explained and closure:
                # no single library term explains the residual: a sparse closure at the best
                # of several candidate locations by penalised likelihood (a closure may change
                # sign; a sensor fault is a simple, constant signature)
                cands = cloc.candidates(scores, testable, J, G, cal_names, rt, theta0)
                say(
                    "not explained to noise: closure candidates "
                    + "; ".join(f"{c['hypothesis'].key} ({c['reason']})" for c in cands)
                )
                ctx = {
                    "setup": setup,
                    "parameter_file": parameter_file,
                    "base": base,
                    "aug": aug,
                    "train": train,
                    "seed": seed,
                    "alpha": alpha,
                    "whitened": whitened,
                }
                chosen, reports = cloc.select(
                    ctx, cands, {c[0].key: c for c in confirmed}, alpha, say
                )
                if chosen is not None:
                    h, fr, ev = chosen["h"], chosen["fit"], chosen["evaluator"]
                    adopted_ev = ev
                    result["closure"] = dict(chosen["closure"], candidates=reports)
                    if chosen["version"] is not None:
                        closure_version = chosen["version"][:4]
                lap("closure")
            adopted_h = [h]
            adopted_fit = fr
            # the adopted version's parameters: the inserted closure's, else the refit's
            new_values = dict(closure_version[1] if closure_version else fr.values)
            result["verdict"] = h.verdict if explained else "missing physics"
            result["adopted"] = {
                "hypothesis": h.kind,
                "location": h.location,
                "components": list(h.components),
                "strength": h.strength,
                "coefficient": fr.values[h.strength],
                "uncertainty": fr.uncertainties[h.strength],
                "unit": h.unit,
                "chi2": fr.chi2,
                "threshold": thr1,
                "explained": bool(explained),
                "parameters": fr.values,
                "parameter_uncertainties": fr.uncertainties,
            }
            if closure_version is not None:
                cl = result["closure"]
                frc = chosen["version"][4]
                result["adopted"].update(
                    closure=cl["form"],
                    explained=cl["explained"],
                    chi2=cl["chi2_train"],
                    threshold=cl["threshold"],
                    parameters=closure_version[1],
                    parameter_uncertainties=frc.uncertainties,
                )
                say(
                    f"closure inserted at {h.key}: train chi2 {cl['chi2_train']:.1f} "
                    f"(limit {cl['threshold']:.1f})"
                )
    result["adopted_parameters"] = new_values
    # 6. held-out comparison
    if hold is not None and len(hold):
        before = aug.predict(hold.conditions, channels, {})
        if closure_version is not None:
            evc, vals, _, _ = closure_version
            after = evc.predict(hold.conditions, channels, vals)
        elif adopted_h or new_values:
            if adopted_h and not adopted_h[0].is_sensor:
                # the adopted version's evaluator of its refit (its points start these)
                ev = adopted_ev
                if ev is None:
                    vs_sys, vs_links = edited_system(
                        setup, adopted_h, parameter_file, typical_flow(setup)
                    )
                    ev = evaluator(vs_sys, setup, vs_links, reference=base)
            else:
                ev = aug
            after = ev.predict(hold.conditions, channels, new_values)
        else:
            after = before
        fb, fa = fit_table(hold, before), fit_table(hold, after)
        result["holdout"] = {
            "chi2_before": fb["chi2"],
            "chi2_after": fa["chi2"],
            "rms_before": fb["rms"],
            "rms_after": fa["rms"],
            "n": fb["n"],
            "before": fb,
            "after": fa,
        }
        # non-regression on the held-out checks: no channel's chi-square may get worse
        # beyond what noise allows (a chi-square with k values varies by sqrt(2 k))
        worse = [
            c
            for c in channels
            if fa["per_channel"][c]["chi2"]
            > fb["per_channel"][c]["chi2"] + 2.0 * np.sqrt(2.0 * len(hold))
        ]
        result["nonregression"] = {
            "verdict": "pass" if not worse else "fail",
            "kind": "held-out chi-square per channel",
            "regressed": worse,
        }
    else:
        result["holdout"] = None
        result["nonregression"] = None
    if adopted_fit is not None:
        result["version"] = version_dict(
            setup,
            parameter_file,
            adopted_h,
            adopted_fit.values,
            adopted_fit.uncertainties,
            note=f"seatwin discover: {result['verdict']}",
        )
    if closure_version is not None and "version" in result:
        _, vals, names, used = closure_version
        h = adopted_h[0]
        v = result["version"]
        v["edits"] = []  # the closure replaces the constant strength
        v["closures"] = [
            {
                "hypothesis": version_dict(setup, None, [h], {}, {})["edits"][0],
                "coefficients": used,
                "m_ref": result["closure"]["m_ref"],
                "parameters": names,
            }
        ]
        v["parameters"] = dict(vals)
        v["uncertainties"] = dict(result["closure"]["refit"]["uncertainties"])
        v["discovered"] = names
    if "version" in result:
        units = {}
        for k in result["version"]["parameters"]:
            # a sensor strength is not a model parameter: its unit is its hypothesis'
            units[k] = aug.model.unit(k) or next((h.unit for h in adopted_h if h.strength == k), "")
        result["version"]["units"] = units
    lap("held-out")
    result["seconds"] = time.perf_counter() - t0
    result["n_solves"] = aug.n_solves
    result["timings"] = timings
    return result


def _experiment(aug, setup, channels, train, a, b) -> dict:
    """A discriminating operating point among the corners and centre of the conditions' ranges
    (each at the low, middle and high end), for the two hypotheses a and b."""
    import itertools

    levels = [(c.low, 0.5 * (c.low + c.high), c.high) for c in setup.conditions]
    rows = [dict(zip(setup.condition_names, v, strict=True)) for v in itertools.product(*levels)]
    cand = pd.DataFrame(rows, index=[f"candidate{i}" for i in range(len(rows))])
    sig = np.array([setup.channel(c).sigma for c in channels])
    try:
        _, row, val = discriminating_point(
            aug, channels, lambda df: np.broadcast_to(sig, (len(df), len(sig))), cand, a, b
        )
    except Exception as err:  # an operating point the model cannot solve is no suggestion
        return {"between": [a.hypothesis.key, b.hypothesis.key], "error": str(err)}
    return {
        "between": [a.hypothesis.key, b.hypothesis.key],
        "operating_point": row,
        "expected_chi2_separation": val,
    }


def _sensors(aug, probe, setup, train, a, b) -> dict:
    """The sensors that would separate a and b (:mod:`seatwin.discovery.sensors`): ``sensors``
    (best first) and ``recorded_chi2_separation`` (what the recorded channels give alone)."""
    if not hasattr(aug, "measure"):  # the engine evaluator reads its outputs only
        return {"sensors": [], "sensors_note": "the evaluator reads no variables but its outputs"}
    try:
        rows, recorded = rank_sensors(aug, probe, setup, train.conditions, a, b)
    except SetupError:
        raise
    except Exception as err:  # a variable the model cannot differentiate is no suggestion
        return {"sensors": [], "sensors_note": str(err)}
    return {"sensors": rows, "recorded_chi2_separation": recorded}


def save(result: dict, out: str | Path, parameter_file=None) -> Path:
    """Write ``result.json``, the new version (``version.json``) and its parameter file
    (``parameters.csv``: the base file's rows, refit ones as ``calibrated``, new strengths as
    ``discovered`` with their provenance)."""
    from seatwin.models.parameters import ParameterRow, read_parameter_file, write_parameter_file

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "result.json").write_text(json.dumps(jsonable(result), indent=1, default=_json))
    version = result.get("version")
    if version:
        (out / "version.json").write_text(json.dumps(jsonable(version), indent=1, default=_json))
        rows = list(read_parameter_file(parameter_file)) if parameter_file else []
        by_name = {r.name: r for r in rows}
        strengths = {e["strength"] for e in version["edits"]} | set(version.get("discovered", []))
        for k, v in version["parameters"].items():
            u = version["uncertainties"].get(k, float("nan"))
            if k in strengths:
                status = "discovered"
                what = next(
                    (
                        f"{e['kind']} at {e['location']}"
                        for e in version["edits"]
                        if e["strength"] == k
                    ),
                    f"sparse closure at {(result.get('closure') or {}).get('location')}",
                )
                src = (
                    f"seatwin discover ({result['verdict']}): {what}, least squares on "
                    f"{len(result['train_ids'])} points, u = {u:.3g}"
                )
            else:
                status = "calibrated"
                src = f"seatwin discover refit with prior, u = {u:.3g}"
            unit = version.get("units", {}).get(k) or _unit_of(k, version)
            if k in by_name:
                unit = by_name[k].unit
            by_name[k] = ParameterRow(k, float(v), unit, status, src, 0)
        write_parameter_file(
            out / "parameters.csv",
            list(by_name.values()),
            f"parameters of the discovered version {result['model']} ({result['verdict']})",
        )
    return out


def _unit_of(name, version):
    for e in version["edits"]:
        if e["strength"] == name:
            return e["unit"]
    return ""


def jsonable(o):
    """``o`` with non-finite floats as None and numpy values as Python ones (strict JSON)."""
    if isinstance(o, dict):
        return {str(k): jsonable(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return jsonable(o.tolist())
    if isinstance(o, np.generic):
        o = o.item()
    if isinstance(o, float) and not np.isfinite(o):
        return None
    return o


def _json(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, float) and not np.isfinite(o):
        return None
    return str(o)


__all__ = [
    "discover",
    "save",
    "secant_signatures",
    "split_holdout",
    "fit_table",
    "is_sensor",
    "jsonable",
]
