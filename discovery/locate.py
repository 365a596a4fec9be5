"""Locate the mismatch: score tests of every hypothesis at zero strength, aliasing, experiments.

At the recorded points, with the whitened residuals ``r`` (n) of the model at its commissioning
parameters, the whitened sensitivities ``J`` (n x p) of the existing calibration parameters and
``g_h`` (n) of hypothesis h's strength at zero (all from one sensitivity evaluation per point of
the augmented model), the part of ``g_h`` the existing parameters cannot absorb is

    g~_h = P g_h,     r~ = P r,     P = I - Q Q^T     (Q: orthonormal basis of range(J))

and the score statistic (Rao 1948; the Lagrange-multiplier test of strength = 0)

    T_h = (g~_h^T r~)^2 / (g~_h^T g~_h)

is the chi-square reduction a (linearised) fit of that strength would bring after re-tuning the
existing parameters; under "h absent" it is chi-square with one degree of freedom. A one-sided
hypothesis (a loss cannot be negative) whose best strength ``beta_h = g~^T r~ / g~^T g~`` has the
wrong sign scores 0. Hypotheses whose projected signatures are nearly parallel
(``|cos(g~_a, g~_b)| >= ALIAS_COS``) cannot be told apart by these recordings: they are reported
as aliased, with a discriminating experiment: the operating point where the expected signature
difference ``sum ((g_a beta_a - g_b beta_b) / s)^2`` is largest (:func:`discriminating_point`),
and the sensors that would separate them (:mod:`seatwin.discovery.sensors`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: signatures this parallel are not distinguishable by the recordings (cos 0.98: the two
#: explain the same residual within 4 % of its chi-square, 1 - cos^2)
ALIAS_COS = 0.98


@dataclass
class Score:
    hypothesis: object
    score: float
    beta: float
    uncertainty: float
    chi2_left: float
    two_sided: float = 0.0
    cosines: dict = field(default_factory=dict)
    aliased_with: list = field(default_factory=list)


def projector(J: np.ndarray, rtol: float = 1e-8) -> np.ndarray:
    """``I - Q Q^T`` with Q an orthonormal basis of the column space of J (SVD, directions
    below ``rtol`` of the largest singular value dropped: they absorb nothing)."""
    n = J.shape[0]
    if J.size == 0:
        return np.eye(n)
    U, s, _ = np.linalg.svd(J, full_matrices=False)
    keep = s > rtol * (s.max() if s.size else 0.0)
    Q = U[:, keep]
    return np.eye(n) - Q @ Q.T


def absorber(J: np.ndarray, prior_sigma=None) -> np.ndarray:
    """The metric ``M`` of what the existing parameters cannot absorb: ``I - Q Q^T`` without
    priors (:func:`projector`); with Gaussian priors of standard deviations ``prior_sigma``
    (the parameters' units; J is per parameter unit) the parameters absorb only within them:
    ``M = (I + J L^-1 J^T)^-1 = I - J (L + J^T J)^-1 J^T`` with ``L = diag(1 / prior_sigma^2)``
    (Woodbury): the inverse covariance of the residual once the parameters are marginalised."""
    if prior_sigma is None or J.size == 0:
        return projector(J)
    L = np.diag(1.0 / np.asarray(prior_sigma, float) ** 2)
    return np.eye(J.shape[0]) - J @ np.linalg.solve(L + J.T @ J, J.T)


def score_tests(r, J, G, hypotheses, prior_sigma=None) -> list[Score]:
    """Scores of every hypothesis (columns of ``G``, whitened sensitivities at zero strength),
    best first; see the module docstring. With ``prior_sigma`` the projector becomes the
    prior-aware metric of :func:`absorber` (the generalised score ``(g^T M r)^2 / g^T M g``)."""
    M = absorber(J, prior_sigma)
    # symmetric square root of M (positive semi-definite) makes the inner products plain
    w, V = np.linalg.eigh(0.5 * (M + M.T))
    Mh = (V * np.sqrt(np.clip(w, 0.0, None))) @ V.T
    rt = Mh @ r
    Gt = Mh @ G
    norms = np.sqrt(np.sum(Gt**2, axis=0))
    raw = np.sqrt(np.sum(np.asarray(G, float) ** 2, axis=0))
    base = float(rt @ rt)
    scores = []
    for k, h in enumerate(hypotheses):
        nk = norms[k]
        # absorbed: what is left after the projection is rounding (the square root of M by
        # an eigendecomposition is exact to about sqrt(machine epsilon) of the raw norm)
        if nk <= 1e-6 * max(raw[k], 1e-300):
            scores.append(Score(h, 0.0, 0.0, np.inf, base, 0.0))
            continue
        beta = float(Gt[:, k] @ rt) / nk**2
        T2 = T = float(Gt[:, k] @ rt) ** 2 / nk**2
        if h.sign > 0 and beta < 0:
            T = 0.0
        scores.append(Score(h, T, beta, 1.0 / nk, base - T, T2))
    # aliasing among the hypotheses that score
    for k, sk in enumerate(scores):
        if not np.isfinite(sk.uncertainty):
            continue
        for j, sj in enumerate(scores):
            if j == k or not np.isfinite(sj.uncertainty):
                continue
            c = float(Gt[:, k] @ Gt[:, j]) / (norms[k] * norms[j])
            sk.cosines[sj.hypothesis.key] = c
            if abs(c) >= ALIAS_COS and sj.score > 0:
                sk.aliased_with.append(sj.hypothesis.key)
    return sorted(scores, key=lambda s: -s.score)


def discriminating_point(evaluator, channels, sigma_of, candidates, a: Score, b: Score):
    """The candidate operating point (a frame of condition rows) where hypotheses a and b at
    their fitted strengths differ most: ``sum_c ((dy_a - dy_b) / s_c)^2`` (expected chi-square
    between the two). Returns (row label, conditions dict, value)."""
    names = [a.hypothesis.strength, b.hypothesis.strength]
    _, D = evaluator.predict(candidates, channels, {}, names)
    diff = D[:, :, 0] * a.beta - D[:, :, 1] * b.beta
    s = sigma_of(candidates)
    val = np.sum((diff / s) ** 2, axis=1)
    i = int(np.argmax(val))
    return candidates.index[i], candidates.iloc[i].to_dict(), float(val[i])
