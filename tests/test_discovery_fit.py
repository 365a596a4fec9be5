"""The discovery chain's fits: the trust region, its stop at the noise level, and the refits
linearised at the re-tune's optimum (:mod:`seatwin.discovery.fit`,
:mod:`seatwin.discovery.refits`). Small models written here; no engine."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest


def test_a_trial_point_the_model_cannot_solve_is_a_rejected_step():
    """The fit's trust region treats a trial point where the model raises (no solution there) as
    a rejected step and still reaches the optimum; a start it cannot solve is an error."""
    from types import SimpleNamespace

    from seatwin.discovery.fit import DECREMENT_ABS, fit

    t = np.linspace(0.1, 1.0, 8)
    cond = pd.DataFrame({"t": t}, index=[f"p{i}" for i in range(len(t))])

    class Rec(SimpleNamespace):
        def __len__(self):
            return len(t)

    rec = Rec(
        channels=["y"],
        conditions=cond,
        values=pd.DataFrame({"y": 3.0 * t}, index=cond.index),
        sigma=pd.DataFrame({"y": np.full(len(t), 0.1)}, index=cond.index),
    )

    class Model:  # y = a^2 t, with no solution for a in (1.9, 2.1) (a broken region)
        def predict(self, conditions, channels, params, wrt=()):
            a = params["a"]
            if 1.9 < a < 2.1:
                raise RuntimeError(f"no solution at a = {a:g}")
            tt = conditions["t"].to_numpy()
            Y = pd.DataFrame({"y": a * a * tt}, index=conditions.index)
            return (Y, (2.0 * a * tt)[:, None, None]) if wrt else Y

    par = {"name": "a", "lower": None, "upper": None, "prior": None, "scale": 1.0}
    # from a = 1 the Gauss-Newton step (3 - a^2) / (2 a) = 1 lands on a = 2, in the broken
    # region: rejected, the radius shrinks, and the fit goes on to a = sqrt(3), where it stops
    # once the next Gauss-Newton step would lower chi2 by under DECREMENT_ABS (the noise-free
    # data fit exactly: chi2 0 there), so within sqrt(DECREMENT_ABS) posterior sigma of it
    res = fit(Model(), rec, [{**par, "start": 1.0}])
    assert "1 trial point(s) not solved" in res.message
    assert abs(res.values["a"] - np.sqrt(3.0)) <= np.sqrt(DECREMENT_ABS) * res.uncertainties["a"]
    assert res.chi2 < DECREMENT_ABS
    with pytest.raises(RuntimeError, match="no solution at a = 2"):
        fit(Model(), rec, [{**par, "start": 2.0}])


def _line_recordings(t, y, sigma):
    from types import SimpleNamespace

    cond = pd.DataFrame({"t": t}, index=[f"p{i}" for i in range(len(t))])

    class Rec(SimpleNamespace):
        def __len__(self):
            return len(t)

    return Rec(
        channels=list(y),
        conditions=cond,
        values=pd.DataFrame(y, index=cond.index),
        sigma=pd.DataFrame({c: np.full(len(t), sigma) for c in y}, index=cond.index),
    )


def test_fit_stops_where_the_gauss_newton_step_is_below_the_noise(monkeypatch):
    """A model whose every evaluation carries a solver's noise (here 1e-3 of the whitened
    residual, a deterministic function of the parameter) gives a chi-square that jitters by
    about 0.01 near the optimum: the fit stops at the first accepted point where the
    Gauss-Newton step would lower it by less than max(1e-3, 1e-4 chi2), within the square root
    of that (in posterior standard deviations) of the noise-free optimum, instead of comparing
    noise until the step is below xtol."""
    import seatwin.discovery.fit as fitmod

    rng = np.random.default_rng(2)
    t = np.linspace(0.1, 1.0, 20)
    sigma = 0.1
    rec = _line_recordings(t, {"y": 3.0 * t + rng.normal(0.0, sigma, t.size)}, sigma)

    class Noisy:  # y = a^2 t plus a jitter of 1e-4 (1e-3 sigma) that depends on a
        def predict(self, conditions, channels, params, wrt=()):
            a = params["a"]
            tt = conditions["t"].to_numpy()
            jitter = 1e-4 * np.sin(1e7 * a + np.arange(tt.size))
            Y = pd.DataFrame({"y": a * a * tt + jitter}, index=conditions.index)
            return (Y, (2.0 * a * tt)[:, None, None]) if wrt else Y

    par = {"name": "a", "start": 1.0, "lower": 0.0, "upper": None, "prior": None, "scale": 1.0}
    res = fitmod.fit(Noisy(), rec, [par])
    # the noise-free optimum of sum ((m - a^2 t) / s)^2: a^2 = t.m / t.t
    m = rec.values["y"].to_numpy()
    a_opt = np.sqrt(t @ m / (t @ t))
    tol = max(fitmod.DECREMENT_ABS, fitmod.DECREMENT_REL * res.chi2)
    assert res.success and "Gauss-Newton" in res.message
    assert abs(res.values["a"] - a_opt) <= np.sqrt(tol) * res.uncertainties["a"]
    # without the rule the same fit goes on comparing the jitter
    monkeypatch.setattr(fitmod, "DECREMENT_ABS", 0.0)
    monkeypatch.setattr(fitmod, "DECREMENT_REL", 0.0)
    longer = fitmod.fit(Noisy(), rec, [par])
    assert res.n_evaluations < longer.n_evaluations, (res.n_evaluations, longer.n_evaluations)


@pytest.mark.parametrize("kind", ["bias", "gain"])
def test_sensor_start_is_the_joint_linear_optimum(kind):
    """At the re-tune's optimum, a sensor bias or gain refit linearised: the strength, the
    parameters' shift and the chi-square equal the least-squares solution of the stacked
    columns [J, g] (the whitened residuals and Jacobian of the re-tune, the sensor's column)."""
    from types import SimpleNamespace

    from seatwin.discovery.refits import sensor_start

    rng = np.random.default_rng(7)
    t = np.linspace(0.1, 1.0, 12)
    sigma = 0.5
    rec = _line_recordings(t, {"y1": 10.0 + t, "y2": 20.0 - t}, sigma)
    n = 2 * t.size
    r = rng.normal(size=n + 2)  # data rows (point by point, then channel), two prior rows
    J = rng.normal(size=(n + 2, 2))
    rt = SimpleNamespace(names=["p", "q"], values={"p": 1.0, "q": -2.0}, residuals=r, jacobian=J)
    h = SimpleNamespace(strength=f"sensor:{kind}:y2")
    values, beta, chi2 = sensor_start(h, rec, rt)
    # the sensor's column: d r / d b = -1 / s on y2's rows, d r / d g = -y / s with the
    # prediction y = m - r s
    y = rec.values.to_numpy() - r[:n].reshape(t.size, 2) * sigma
    g = np.zeros((t.size, 2))
    g[:, 1] = -(1.0 if kind == "bias" else y[:, 1]) / sigma
    A = np.column_stack([J, np.concatenate([g.ravel(), np.zeros(2)])])
    step, *_ = np.linalg.lstsq(A, -r, rcond=None)
    assert beta == pytest.approx(step[2], rel=1e-9)
    assert values["p"] == pytest.approx(1.0 + step[0], rel=1e-9)
    assert values["q"] == pytest.approx(-2.0 + step[1], rel=1e-9)
    assert chi2 == pytest.approx(float(np.sum((r + A @ step) ** 2)), rel=1e-9)
