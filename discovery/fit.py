"""Weighted least squares with priors and Fisher uncertainties, on exact sensitivities.

For recorded values ``m_ij`` (point i, channel j) with standard uncertainties ``s_ij``, model
predictions ``y_ij(theta)`` and Gaussian priors ``theta_k ~ N(theta0_k, u0_k^2)`` on the existing
calibration parameters (none on new strengths), the objective is

    S(theta) = sum_ij ((m_ij - y_ij(theta)) / s_ij)^2 + sum_k ((theta_k - theta0_k) / u0_k)^2

(the negative log-posterior up to constants; Bard 1974, ch. 4 and 7). It is minimised by
scipy's trust-region reflective Gauss-Newton (``least_squares(method="trf")``, Branch, Coleman &
Li 1999) within the bounds, with the Jacobian from the model's exact sensitivities. At the
optimum ``F = J^T J`` of the whitened residuals (data and prior rows) is the Fisher information
and ``cov = F^-1`` the linearised covariance; ``u(theta_k) = sqrt(cov_kk)``.

The fit stops at the first accepted point where the Gauss-Newton step within the bounds (the
linear least-squares problem ``min ||r + J d||`` over feasible ``d``) would lower S by less than
``max(DECREMENT_ABS, DECREMENT_REL * S)``: S is then that close to its linearised minimum and
every parameter within the square root of it in posterior standard deviations of the
linearised optimum (0.17 at S = 300, the engine's refits). Past that point the trust region
compares noise: two solves of one parameter vector of the engine, each to its solver's
tolerance, differ by about 0.007 in S near S = 300 and by up to 0.3 near S = 2200, and its fits
spent 10-25 evaluations there, rejecting steps until the step was below ``xtol``.

A trial point where the model has no solution (the evaluator raises a solver error or finds an
implausible root) gives non-finite residuals, which the trust region rejects like a step that
does not reduce the objective (its radius shrinks to a quarter of the step); the result's
``message`` counts such points. A start the model cannot solve is an error.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares, lsq_linear

_log = logging.getLogger("seatwin.discovery.fit")

#: the fit stops where the feasible Gauss-Newton step would lower the objective S (a
#: chi-square) by less than max(DECREMENT_ABS, DECREMENT_REL * S) (module docstring)
DECREMENT_ABS = 1e-3
DECREMENT_REL = 1e-4


@dataclass
class FitResult:
    names: list[str]
    values: dict
    uncertainties: dict
    covariance: np.ndarray
    chi2_data: float
    chi2_prior: float
    n_data: int
    n_evaluations: int
    success: bool
    message: str = ""
    start: dict = field(default_factory=dict)
    #: whitened residuals at the optimum: the data rows (point by point, channel by channel)
    #: then the prior rows [-]
    residuals: np.ndarray | None = None
    #: their derivatives d residual / d parameter, one column per name [1 / parameter unit]
    jacobian: np.ndarray | None = None

    @property
    def chi2(self) -> float:
        return self.chi2_data + self.chi2_prior

    def as_dict(self) -> dict:
        return {
            "parameters": {k: float(v) for k, v in self.values.items()},
            "uncertainties": {k: float(v) for k, v in self.uncertainties.items()},
            "chi2_data": float(self.chi2_data),
            "chi2_prior": float(self.chi2_prior),
            "n_data": int(self.n_data),
            "n_evaluations": int(self.n_evaluations),
            "success": bool(self.success),
            "message": self.message,
        }


def fit(evaluator, rec, params: list[dict], base_params=None, max_nfev: int = 30) -> FitResult:
    """Fit the parameters ``params`` (each ``{"name", "start", "lower", "upper", "prior":
    (theta0, u0) or None, "scale"}``) to the recordings ``rec`` with the evaluator.

    ``base_params``: further fixed parameter values (other adopted strengths)."""
    base = dict(base_params or {})
    names = [p["name"] for p in params]
    scale = np.array([float(p.get("scale") or 1.0) for p in params])
    x0 = np.array([float(p["start"]) for p in params]) / scale
    lo = np.array([p["lower"] if p["lower"] is not None else -np.inf for p in params]) / scale
    hi = np.array([p["upper"] if p["upper"] is not None else np.inf for p in params]) / scale
    span = np.where(np.isfinite(hi - lo), hi - lo, 1.0)
    x0 = np.minimum(np.maximum(x0, lo + 1e-9 * span), hi - 1e-9 * span)
    priors = [(k, p["prior"]) for k, p in enumerate(params) if p.get("prior") is not None]
    channels = rec.channels
    meas = rec.values[channels].to_numpy()
    sig = rec.sigma[channels].to_numpy()
    cache: dict = {}
    count = [0]
    n_bad, last_error = [0], [""]  # trial points the model could not solve
    Jp = np.zeros((len(priors), len(names)))
    for row, (k, (_, u0)) in enumerate(priors):
        Jp[row, k] = scale[k] / u0

    def theta_of(x):
        return {**base, **dict(zip(names, x * scale, strict=True))}

    def residual(x):
        # the residuals alone: the trust region's trial points that it rejects need no
        # sensitivities; the Jacobian of an accepted one is asked for next, at the same x, and
        # the evaluator solves no point twice (its points are stored by parameter values)
        key = ("r", tuple(np.round(x, 15)))
        if key not in cache:
            try:
                Y = evaluator.predict(rec.conditions, channels, theta_of(x))
            except (RuntimeError, ValueError, ArithmeticError) as err:
                if not cache:  # the start: nothing to fit from
                    raise
                # a trial point where the model has no solution (a solver error, an
                # implausible root): non-finite residuals, which the trust region rejects,
                # shrinking its radius to a quarter of the step (scipy's trf)
                n_bad[0] += 1
                last_error[0] = str(err)
                cache[key] = np.full(meas.size + len(priors), np.nan)
                return cache[key]
            count[0] += len(rec)
            r = ((meas - Y.to_numpy()) / sig).ravel()
            pr = np.array([(x[k] * scale[k] - t0) / u0 for k, (t0, u0) in priors])
            cache[key] = np.concatenate([r, pr])
        return cache[key]

    def jacobian(x):
        key = ("J", tuple(np.round(x, 15)))
        if key not in cache:
            _, D = evaluator.predict(rec.conditions, channels, theta_of(x), names)
            J = -(D / sig[:, :, None]).reshape(-1, len(names)) * scale
            cache[key] = np.vstack([J, Jp])
        return cache[key]

    def evaluate(x):
        return residual(x), jacobian(x)

    def decrement(x) -> float:
        """How much the feasible Gauss-Newton step from x would lower S."""
        r, J = evaluate(x)
        step = lsq_linear(J, -r, bounds=(lo - x, hi - x), method="bvls")
        return float(r @ r - np.sum((r + J @ step.x) ** 2))

    def stop_at_noise(intermediate_result) -> None:
        # called after every accepted step, whose Jacobian the trust region has just asked for
        # (scipy passes the OptimizeResult to a callback whose argument has this name, and
        # stops on StopIteration: status -2)
        d = decrement(intermediate_result.x)
        _log.debug(
            "accepted step %d: chi2 %.6g, Gauss-Newton decrement %.3g",
            intermediate_result.nit,
            2.0 * intermediate_result.cost,
            d,
        )
        if d < max(DECREMENT_ABS, DECREMENT_REL * 2.0 * intermediate_result.cost):
            raise StopIteration

    res = least_squares(
        residual,
        x0,
        jac=lambda x, *_: jacobian(x),
        bounds=(lo, hi),
        method="trf",
        x_scale="jac",
        max_nfev=max_nfev,
        xtol=1e-10,
        ftol=1e-10,
        gtol=1e-10,
        callback=stop_at_noise,
    )
    r, J = evaluate(res.x)
    n = meas.size
    F = J.T @ J
    cov_z = np.linalg.pinv(F, rcond=1e-12)
    cov = cov_z * np.outer(scale, scale)
    theta = res.x * scale
    return FitResult(
        names,
        dict(zip(names, map(float, theta), strict=True)),
        dict(zip(names, map(float, np.sqrt(np.maximum(np.diag(cov), 0.0))), strict=True)),
        cov,
        float(np.sum(r[:n] ** 2)),
        float(np.sum(r[n:] ** 2)),
        n,
        count[0],
        # stopped at the noise level (status -2 of the callback) is converged
        bool(res.success or res.status == -2),
        (
            "the Gauss-Newton step would lower chi2 by under "
            f"max({DECREMENT_ABS:g}, {DECREMENT_REL:g} chi2)"
            if res.status == -2
            else str(res.message)
        )
        + (f"; {n_bad[0]} trial point(s) not solved, last: {last_error[0]}" if n_bad[0] else ""),
        {p["name"]: float(p["start"]) for p in params},
        r,
        J / scale,
    )
