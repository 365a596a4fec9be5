"""The confirmation refits of the discovery chain: each hypothesis inserted alone and refit.

:func:`confirm_refits` refits the best few hypotheses of the score tests, physical ones first, each
with the existing calibration parameters held near their commissioning values by their priors
(:func:`prior_params`) and its strength free (:func:`strength_param`). A physical one is
refit on its one-edit version (:func:`physical_evaluator`), a sensor one on the unedited model.
Before each refit its chi-square is predicted by one Gauss-Newton step from the re-tune's
optimum (:func:`linearised_refit`), and a hypothesis whose prediction is over
:data:`REFIT_FACTOR` times the best refit's so far is not refit.
"""

from __future__ import annotations

import numpy as np

from .evaluate import evaluator
from .fit import fit
from .setup import SetupError
from .version import edited_system


def prior_params(setup, evaluator, values=None):
    out = []
    for p in setup.calibration:
        v0 = evaluator.value(p.name)
        if not p.lower <= v0 <= p.upper:
            # a refit would start clamped to the bound, far from the commissioning value
            raise SetupError(
                f"{setup.source}: calibration parameter {p.name}: its commissioning value "
                f"{v0:g} is outside the set-up's bounds [{p.lower:g}, {p.upper:g}]; give bounds "
                "around the model's value"
            )
        start = v0 if values is None else values.get(p.name, v0)
        out.append(
            {
                "name": p.name,
                "start": start,
                "lower": p.lower,
                "upper": p.upper,
                "prior": (v0, p.prior_sigma),
                "scale": p.prior_sigma,
            }
        )
    return out


def strength_param(h, beta, u):
    scale = abs(beta) if beta else (u if np.isfinite(u) else 1.0)
    lower = 0.0 if h.sign > 0 else None
    upper = 0.99 if h.unit == "1" and h.sign > 0 else None
    start = max(beta, 0.0) if h.sign > 0 else beta
    return {
        "name": h.strength,
        "start": start,
        "lower": lower,
        "upper": upper,
        "prior": None,
        "scale": scale or 1.0,
    }


def physical_evaluator(setup, h, parameter_file, base, aug):
    """The evaluator a physical hypothesis ``h`` is refit on: its one-edit version's (its own
    engine and warm starts), each condition started from the augmented model's point there."""
    sys_, links = edited_system(setup, [h], parameter_file, typical_flow(setup))
    ev = evaluator(sys_, setup, links, reference=base)
    if hasattr(ev, "starts"):
        ev.starts = aug
    return ev


#: a hypothesis is refit unless its linearised chi-square at the re-tune's optimum is over
#: this many times the best refit's so far (:func:`linearised_refit`)
REFIT_FACTOR = 2.0


def linearised_refit(g, rt):
    """A refit with one more parameter, linearised at the re-tune's optimum ``rt``
    (:class:`~seatwin.discovery.fit.FitResult`): ``(values, strength, chi2)``, the
    Gauss-Newton optimum of the new strength and the re-tuned parameters jointly from there and
    the chi-square it predicts; None when the re-tuned parameters absorb the column ``g``.

    ``g``: d r / d strength of the whitened residuals (data rows, then zeros for the prior
    rows). With the re-tune's residuals ``r`` and Jacobian ``J`` at its optimum, ``g_perp = g -
    J J^+ g`` and ``r_perp = r - J J^+ r``: strength ``beta = -g_perp^T r / |g_perp|^2``,
    parameters ``theta - J^+ (r + g beta)``, chi-square ``|r_perp|^2 - (g_perp^T r)^2 /
    |g_perp|^2``."""
    r, J = np.asarray(rt.residuals, float), np.asarray(rt.jacobian, float)
    g = np.concatenate([np.asarray(g, float).ravel(), np.zeros(r.size - np.size(g))])
    cg, *_ = np.linalg.lstsq(J, g, rcond=None)
    cr, *_ = np.linalg.lstsq(J, r, rcond=None)
    gp, rp = g - J @ cg, r - J @ cr
    gg = float(gp @ gp)
    if gg <= 1e-12 * max(float(g @ g), 1e-300):
        return None
    beta = -float(gp @ r) / gg
    shift = -(cr + cg * beta)
    values = {name: rt.values[name] + float(shift[i]) for i, name in enumerate(rt.names)}
    return values, beta, float(rp @ rp) - float(gp @ r) ** 2 / gg


def sensor_start(h, train, rt):
    """:func:`linearised_refit` of the sensor hypothesis ``h`` (a bias or a gain of one
    channel), None for another kind. Its column: ``-1 / s`` on the channel's rows for a bias b
    of ``y + b``, ``-y / s`` for a gain g of ``(1 + g) y``, ``y`` the re-tuned prediction. A
    sensor's strength enters the prediction linearly, so this is exact but for the curvature
    of the model in the re-tuned parameters' shift, which the re-tune has just walked."""
    channels = list(train.channels)
    kind, ch = h.strength.split(":")[1:3]
    if kind not in ("bias", "gain") or ch not in channels:
        return None
    n = len(train) * len(channels)
    r = np.asarray(rt.residuals, float)
    sig = train.sigma[channels].to_numpy()
    y = train.values[channels].to_numpy() - r[:n].reshape(sig.shape) * sig
    k = channels.index(ch)
    g = np.zeros(sig.shape)
    g[:, k] = -(1.0 if kind == "bias" else y[:, k]) / sig[:, k]
    return linearised_refit(g, rt)


def physical_linearised(aug, train, rt, hypotheses) -> dict:
    """``{hypothesis key: linearised_refit}`` of physical hypotheses at the re-tune's optimum,
    from the augmented model's sensitivities to their strengths there (its points at the
    re-tune's values are stored: one factorisation per point and one back substitution per
    strength). An orifice scored on its secant (``signature = "secant"``) is left out: its
    derivative at zero strength misleads
    (:func:`seatwin.discovery.pipeline.secant_signatures`)."""
    hs = [h for h in hypotheses if getattr(h, "signature", "") != "secant"]
    if not hs:
        return {}
    channels = train.channels
    _, D = aug.predict(train.conditions, channels, rt.values, [h.strength for h in hs])
    sig = train.sigma[channels].to_numpy()
    out = {}
    for k, h in enumerate(hs):
        lin = linearised_refit(-D[:, :, k] / sig, rt)
        if lin is not None:
            out[h.key] = lin
    return out


def typical_flow(setup) -> float:
    """The set-up's typical mass flow [kg/s] (``[environment] typical_flow``, default 1): the
    scale of the regularisation of inserted flow elements."""
    return float(setup.environment.get("typical_flow", 1.0))


def confirm_refits(setup, train, picks, rt, aug, base, parameter_file=None, say=None):
    """Refit the score tests' ``picks`` (:class:`~seatwin.discovery.locate.Score`) one by one
    (module docstring). ``rt``: the re-tune's :class:`~seatwin.discovery.fit.FitResult` (None:
    no calibration parameters, nothing predicted). Returns ``(confirmed, skipped)``: ``[(h,
    fit, evaluator)]`` of the refits made and the records of those skipped (``hypothesis``,
    ``location``, ``chi2_linearised``, ``best_chi2``)."""
    say = say or (lambda msg: None)
    confirmed, skipped = [], []
    # the best first, physical before sensor: a hypothesis whose chi-square linearised at
    # the re-tune's optimum is over REFIT_FACTOR times the best refit's so far is not
    # refit (it could be adopted only if the linearisation were off by that factor); a
    # sensor one starts at its linearised optimum there
    lin_phys = (
        physical_linearised(
            aug, train, rt, [s.hypothesis for s in picks if not s.hypothesis.is_sensor]
        )
        if rt is not None
        else {}
    )
    for s in sorted(picks, key=lambda s: (s.hypothesis.is_sensor, -s.score)):
        h = s.hypothesis
        start, beta = None, s.beta
        lin = (
            (sensor_start(h, train, rt) if h.is_sensor else lin_phys.get(h.key))
            if rt is not None
            else None
        )
        best_chi2 = min((c[1].chi2 for c in confirmed), default=np.inf)
        if lin is not None and lin[2] > REFIT_FACTOR * best_chi2:
            say(
                f"  {h.key}: not refit, its linearised chi2 at the re-tune {lin[2]:.1f} is "
                f"over {REFIT_FACTOR:g} x the best refit's {best_chi2:.1f}"
            )
            skipped.append(
                {
                    "hypothesis": h.kind,
                    "location": h.location,
                    "chi2_linearised": lin[2],
                    "best_chi2": best_chi2,
                }
            )
            continue
        if h.is_sensor:
            if lin is not None:
                start, beta = lin[0], lin[1]
            # a sensor fault edits no physics: the unedited model's evaluator, its engine
            # and stored points shared by the sensor hypotheses' refits, each started from
            # its own points only
            ev = base.fork() if hasattr(base, "fork") else base
        else:
            ev = physical_evaluator(setup, h, parameter_file, base, aug)
        pars = prior_params(setup, ev, start) + [strength_param(h, beta, s.uncertainty)]
        try:
            fr = fit(ev, train, pars)
        except Exception as err:  # a version that cannot be solved is not adopted
            say(f"  {h.key}: refit failed ({err})")
            continue
        say(
            f"  {h.key}: refit chi2 = {fr.chi2:.1f}, strength {fr.values[h.strength]:.4g} "
            f"({fr.n_evaluations} point evaluations)"
        )
        confirmed.append((h, fr, ev))
    return confirmed, skipped
