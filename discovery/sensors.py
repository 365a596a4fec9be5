"""Which sensor would tell two hypotheses apart: candidate model variables, ranked.

When the recorded channels cannot separate the best hypothesis ``a`` from its rival ``b``
(aliased or nearly tied, :mod:`seatwin.discovery.locate`), a variable of the model that is not
recorded may. The candidates are the set-up's declared ``[sensors.X]`` (each with its own
``sigma``), else every pressure [Pa], temperature [K] and mass flow [kg/s] that is a component's
own variable of a plant component (one with a fluid or heat port: a Volume's ``p`` and ``T``,
a flow element's ``m_flow``, ``T_a``, ``T_b``, ...; not port variables, inputs, derivatives,
signal blocks such as sensor models and controllers, or elements the hypotheses insert), less
the recorded channels and any candidate that reads the same as a recorded channel or an earlier
candidate at every training point (same values and sensitivities: one measurement).

When a or b is a sensor fault of a recorded channel, a second, independent sensor of that
channel (at its sigma) is a candidate too: it reads the physics the faulty one misreads.

The criterion, at the located state (the augmented model at the commissioning parameters with
every strength at zero, where the score tests are taken), at the training conditions. Each
hypothesis' signature is the secant ``(y(beta) - y(0)) / beta`` through the augmented model at
its fitted strength beta (the score test's), on the recorded channels (with the measurement
model) and on every candidate (the physics): for a smooth response it is the derivative at zero,
and it is free of what a linearisation at zero strength can carry that the model at the fitted
strength does not (a leak's derivative at zero area carries the flow-direction smoothing of an
orifice that passes no flow). The calibration parameters enter by their derivatives. Whitened,
the recorded rows are ``R = [J, g_a, g_b]`` (points x channels, each row divided by its
channel's sigma) and the candidate's ``N = [K, h_a, h_b]`` (points, divided by the candidate's
sigma). If ``b`` is true, the readings move by ``d = (g_b, h_b) beta_b``; ``a`` (strength free,
linearised, either sign) and the calibration parameters (within their priors) are fitted to
it, first on the recorded rows alone, then with the candidate's rows added. The candidate's
gain is

    Delta(a | b) = min ||(d_R, d_N) - [R_a; N_a] phi||^2 + prior
                   - min ||d_R - R_a phi||^2 + prior

(``R_a``, ``N_a``: the columns of a and of the calibration parameters; ``prior = sum (theta /
prior_sigma)^2``): the expected (noise-free) chi-square separation the new sensor adds, i.e. the
part of b's signature on it that a's best fit to the recorded channels does not reproduce, less
what a refit with the sensor could still absorb. The same with the roles swapped gives
``Delta(b | a)``; a candidate is ranked by the smaller of the two (the separation whichever of
the two is true). A sensor fault acts on its recorded channel only: its signature on any new
sensor is zero.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from seatwin.components.connectors import FluidPort, HeatPort

from .hypotheses import _walk
from .setup import SetupError

#: default standard uncertainties of a candidate sensor by unit: (relative to the reading,
#: absolute floor [unit]); sigma = max(relative * |reading|, floor). Estimates, not data of a
#: particular instrument:
#:
#: - Pa: 0.5 % of reading, at least 10 Pa: an installed industrial pressure transmitter
#:   (reference accuracy of 0.1 % of span or better, plus span choice, temperature and drift);
#: - K: 1 K: a thermocouple or resistance thermometer in a gas stream (IEC 60584-1 class 1
#:   type K: 1.5 K; IEC 60751 class B Pt100: 0.3 K + 0.5 % of |t| in degC; plus installation);
#: - kg/s: 1 % of reading, at least 1e-4 kg/s: a differential-pressure or thermal flow meter
#:   (ISO 5167 orifice discharge coefficients are known to about 0.5 %; Coriolis meters 0.1 %).
DEFAULT_SIGMA: dict[str, tuple[float, float]] = {
    "Pa": (0.005, 10.0),
    "K": (0.0, 1.0),
    "kg/s": (0.01, 1e-4),
}

#: how many candidates the result lists
TOP = 3


@dataclass(frozen=True)
class Candidate:
    """A sensor that could be added: the model ``variable`` it reads, ``unit`` and uncertainty
    ``sigma = max(relative * |reading|, floor)`` [unit]; ``declared``: from the set-up."""

    variable: str
    unit: str
    relative: float
    floor: float
    declared: bool = False
    channel: str | None = None

    def sigma_at(self, y: np.ndarray) -> np.ndarray:
        return np.maximum(self.relative * np.abs(np.asarray(y, float)), self.floor)

    @property
    def rule(self) -> str:
        if self.channel is not None:
            return f"as channel {self.channel} (a second, independent sensor)"
        if self.declared:
            return "declared"
        if self.relative:
            return f"{100 * self.relative:g} % of reading, at least {self.floor:g} {self.unit}"
        return f"{self.floor:g} {self.unit}"


def candidates(system, setup, model=None) -> list[Candidate]:
    """The candidate sensors of ``system`` (the unedited model; see the module docstring).
    ``model``: a built model to check declared variables against (a declared variable it does
    not have is a set-up error naming the table)."""
    recorded = {c.variable for c in setup.channels}
    if setup.sensors:
        out = []
        for s in setup.sensors:
            if model is not None:
                try:
                    model.expr(s.variable)
                except KeyError as err:
                    raise SetupError(
                        f"{setup.source} [sensors.{s.name}]: variable {s.variable!r}: {err}"
                    ) from None
            if s.variable not in recorded:
                out.append(Candidate(s.variable, s.unit, 0.0, s.sigma, declared=True))
        return out
    out = []
    for path, comp in _walk(system):
        if not any(port.connector in (FluidPort, HeatPort) for port in comp.ports.values()):
            continue  # a signal block (a sensor's or a controller's internals) is no plant
        for local, var in comp.variables.items():
            name = f"{path}.{local}"
            if var.kind == "input" or var.unit not in DEFAULT_SIGMA or name in recorded:
                continue
            rel, floor = DEFAULT_SIGMA[var.unit]
            out.append(Candidate(name, var.unit, rel, floor))
    # a volume's own state first, then flows, then the rest (of two that read the same, the
    # first is kept)
    order = {"p": 0, "T": 0, "m_flow": 1}
    return sorted(out, key=lambda c: order.get(c.variable.rsplit(".", 1)[1], 2))


def gains(R: np.ndarray, N: np.ndarray, beta, n_cal: int, prior_sigma=None):
    """``(Delta(a | b), Delta(b | a), S(a | b), S(b | a))``: the chi-square separations a sensor
    adds (module docstring) and the separations on the recorded rows alone. ``R`` (n x p+2),
    ``N`` (m x p+2): whitened rows, columns the ``n_cal`` calibration parameters, then a and
    b; ``beta``: (beta_a, beta_b); ``prior_sigma``: the calibration priors (None: flat)."""
    R, N = np.asarray(R, float), np.asarray(N, float)
    ps = np.full(n_cal, np.inf) if prior_sigma is None else np.asarray(prior_sigma, float)
    P = np.zeros((n_cal, n_cal + 1))
    P[:, :n_cal] = np.diag(1.0 / ps)
    out = []
    for true, fitted in ((n_cal + 1, n_cal), (n_cal, n_cal + 1)):
        b = beta[true - n_cal]
        cols = [*range(n_cal), fitted]
        sep = []
        for rows in ((R,), (R, N)):
            X = np.vstack([m[:, cols] for m in rows] + [P])
            d = np.concatenate([m[:, true] * b for m in rows] + [np.zeros(n_cal)])
            phi = np.linalg.lstsq(X, d, rcond=None)[0]
            e = d - X @ phi
            sep.append(float(e @ e))
        out.append((max(sep[1] - sep[0], 0.0), sep[0]))
    (g_ab, s_ab), (g_ba, s_ba) = out
    return g_ab, g_ba, s_ab, s_ba


def _redundant(setup, scores) -> list[Candidate]:
    """A second, independent sensor of each recorded channel that one of the hypotheses
    (``scores``) says is faulty, at that channel's uncertainty."""
    out = []
    for sc in scores:
        h = sc.hypothesis
        if h.is_sensor and h.edit[:1] == ("sensor",):
            ch = setup.channel(h.edit[1])
            if all(c.channel != ch.name for c in out):
                out.append(Candidate(ch.variable, ch.unit, 0.0, ch.sigma, channel=ch.name))
    return out


def signatures(evaluator, setup, conditions, variables, score):
    """Hypothesis ``score``'s signature on the recorded channels (with the measurement model)
    and on ``variables`` (physics only) at the conditions: the secant ``(y(beta) - y(0)) /
    beta`` at its fitted strength beta through ``evaluator``; the derivative at zero strength
    when beta is zero or the model cannot be solved there. Returns (points x channels, points
    x variables)."""
    h, beta = score.hypothesis, float(score.beta)
    chans = setup.channel_names
    if beta != 0.0 and np.isfinite(beta):
        try:
            r0 = evaluator.predict(conditions, chans).to_numpy()
            v0, _ = evaluator.measure(conditions, variables)
            r1 = evaluator.predict(conditions, chans, {h.strength: beta}).to_numpy()
            v1, _ = evaluator.measure(conditions, variables, (), {h.strength: beta})
            return (r1 - r0) / beta, (v1 - v0) / beta
        except Exception:  # a strength the model cannot be solved at: the derivative at zero
            pass
    _, dr = evaluator.predict(conditions, chans, {}, [h.strength])
    _, dv = evaluator.measure(conditions, variables, [h.strength])
    return dr[:, :, 0], dv[:, :, 0]


def rank_sensors(evaluator, system, setup, conditions, a, b, top=TOP):
    """The candidate sensors ranked by the chi-square separation between the scores ``a`` and
    ``b`` they add (module docstring), best first.

    ``evaluator``: the augmented model at the located state (its parameters as given, every
    strength zero); ``system``: the unedited model (:func:`candidates`); ``conditions``: the
    training points. The candidates are :func:`candidates` plus, when a or b is a sensor fault,
    a second sensor of that channel. Returns ``(rows, recorded)``: the best ``top`` as
    ``{"variable", "unit", "sigma", "sigma_rule", "expected_chi2_separation", "by_truth"}``
    (sigma: the median over the points [unit]; ``by_truth``: the separation if a, if b is
    true; ``"channel"`` for a second sensor of a recorded channel) and the separation on the
    recorded channels alone (the smaller direction)."""
    cal = [p.name for p in setup.calibration]
    prior_sigma = np.array([p.prior_sigma for p in setup.calibration])
    cands = _redundant(setup, (a, b)) + candidates(system, setup, evaluator.model)
    chans = setup.channel_names
    rec_vars = [setup.channel(c).variable for c in chans]
    cvars = [c.variable for c in cands]
    # the located state: readings and calibration sensitivities of channels and candidates
    Y, K = evaluator.measure(conditions, rec_vars + cvars, cal)
    sa_r, sa_v = signatures(evaluator, setup, conditions, cvars, a)
    sb_r, sb_v = signatures(evaluator, setup, conditions, cvars, b)
    nc = len(chans)
    sig = np.array([c.sigma for c in setup.channels])
    R = np.concatenate([K[:, :nc, :], sa_r[:, :, None], sb_r[:, :, None]], axis=2)
    R = (R / sig[None, :, None]).reshape(-1, len(cal) + 2)
    beta = (float(a.beta), float(b.beta))
    _, _, s_ab, s_ba = gains(R, np.zeros((0, R.shape[1])), beta, len(cal), prior_sigma)
    recorded = min(s_ab, s_ba)
    if not cands:
        return [], recorded
    # per variable (channels, then candidates): readings, calibration sensitivities, signatures
    fp = np.concatenate(
        [
            Y[:, :, None],
            K,
            np.concatenate([sa_r, sa_v], axis=1)[:, :, None],
            np.concatenate([sb_r, sb_v], axis=1)[:, :, None],
        ],
        axis=2,
    )
    scale = np.max(np.abs(np.nan_to_num(fp)), axis=(0, 1)) + 1e-300

    def same(k, j):
        return np.allclose(fp[:, k], fp[:, j], rtol=1e-9, atol=1e-12 * scale)

    # one measurement under two names (the same readings, sensitivities and signatures at
    # every point) counts once: the first of them, a recorded channel before any candidate
    kept: list[int] = []
    for i, c in enumerate(cands):
        k = nc + i
        if not np.all(np.isfinite(fp[:, k])):
            continue
        if any(same(k, j) for j in kept):
            continue
        if c.channel is None and any(same(k, j) for j in range(nc)):
            continue
        kept.append(k)
    rows = []
    ha, hb = a.hypothesis, b.hypothesis
    for k in kept:
        c = cands[k - nc]
        s = c.sigma_at(Y[:, k])
        N = np.column_stack([K[:, k, :], sa_v[:, k - nc], sb_v[:, k - nc]]) / s[:, None]
        d_ab, d_ba, _, _ = gains(R, N, beta, len(cal), prior_sigma)
        row = {
            "variable": c.variable,
            "unit": c.unit,
            "sigma": float(np.median(s)),
            "sigma_rule": c.rule,
            "expected_chi2_separation": min(d_ab, d_ba),
            "by_truth": {ha.key: d_ba, hb.key: d_ab},
        }
        if c.channel is not None:
            row["channel"] = c.channel
        rows.append(row)
    rows.sort(key=lambda r: -r["expected_chi2_separation"])
    return rows[:top], recorded
