"""What makes discovery on the engine fast keeps its answers: stored points, starts, lazy Jacobians.

:class:`seatwin.discovery.engine.EngineEvaluator` stores solved points by their conditions and
whole parameter vector and computes each parameter's sensitivity once per point; the unedited
engine starts from the folder's shipped points; an edited engine starts a condition from the
augmented model's point there (mapped by variable names). :func:`seatwin.discovery.fit.fit`
asks for sensitivities only at the points the trust region accepts. Each is checked against
the solve or the evaluation it replaces.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from seatwin.discovery import library, read_setup, setup_for
from seatwin.discovery.evaluate import evaluator
from seatwin.discovery.fit import fit
from seatwin.discovery.version import base_system, edited_system

ROW = {"load_pct": 75.0, "ambient_T": 298.0}  # a shipped point's conditions
KEY = (75.0, 298.0)

#: a warm start stops at the chord tolerance (scaled residual 1e-6), which leaves the engine's
#: outputs within about 3e-5 of the fully converged ones (PeriodicSolver.chord); every Newton
#: solve pins the crank angles on the grid's phase (PeriodicSolver.grid_phase), so two starts
#: give one discrete solution: 1.4e-6 apart between the shipped and a cold start at 75 % load
#: (Pmax), where two phases 1.3 deg CA apart left Pmax 1.7e-3 apart. 1e-4 holds the chord
#: tolerance with margin
START_RTOL = 1e-4
#: the friction law's peak pressure crank.p_max is settled to 0.2 bar (Engine.steady's
#: pmax_tol): each solve holds a value within that of its own cycle's peak, so two solves of one
#: point from different starts may hold values up to twice that apart [Pa]
PMAX_BAND = 2 * 0.2e5


def assert_same_point(a, b, engine, channels):
    """Two solves of one operating point agree within what their tolerances leave: the chord
    tolerance (START_RTOL), plus the outputs' response to the difference of
    their held crank.p_max (the exact sensitivity, times the difference, which must lie in the
    feedback's band)."""
    i = engine.model.parameter_index["crank.p_max"]
    dp = float(a.solution.p[i] - b.solution.p[i])
    assert abs(dp) <= PMAX_BAND
    S = engine.sensitivity(b, ["crank.p_max"])
    for ch in channels:
        ya, yb = a.outputs[ch], b.outputs[ch]
        # 1.5: the linearised response of a difference the feedback leaves, with margin
        bound = START_RTOL * abs(yb) + 1.5 * abs(S[ch]["crank.p_max"] * dp)
        assert abs(ya - yb) <= bound, (ch, ya, yb, dp, bound)


@pytest.fixture(scope="module")
def setup():
    return read_setup(setup_for("w8l50df"))


@pytest.fixture(scope="module")
def base(setup):
    return evaluator(base_system(setup), setup, unedited=True)


def _frame(row=ROW):
    return pd.DataFrame([row], index=["p0"])


def test_a_point_asked_again_with_the_same_parameter_vector_is_the_stored_one(setup, base):
    pt = base.solve(KEY, ROW, {})
    solves = base.n_solves
    # a calibration parameter given at its own value is the same parameter vector
    same = base.solve(KEY, ROW, {"turb.flow_scale": base.value("turb.flow_scale")})
    assert same is pt and base.n_solves == solves and base.n_cached >= 1
    # another value is another point
    other = base.solve(KEY, ROW, {"turb.flow_scale": base.value("turb.flow_scale") + 1e-3})
    assert other is not pt and base.n_solves == solves + 1


def test_the_state_of_a_point_is_its_cycle_average(setup, base):
    # what a closure regresses on, on an engine: the compressor's mass flow averaged over the
    # solved cycle is the engine's air_mass_flow output (the cycle mean of the flow into its
    # one compressor, comp.port_a.m_flow = comp.m_flow): the same quadrature, equal to rounding
    pt = base.solve(KEY, ROW, {})
    st = base.state(KEY, ROW, {}, ["comp.m_flow", "comp.no_such_variable"])
    assert list(st) == ["comp.m_flow"]  # a name the engine does not have is left out
    assert st["comp.m_flow"] == pytest.approx(pt.outputs["air_mass_flow"], rel=1e-12)


def test_a_fork_shares_the_engine_and_the_stored_points_but_starts_from_its_own(setup, base):
    pt = base.solve(KEY, ROW, {})
    f = base.fork()
    assert f.engine is base.engine and f._points is base._points
    solves = base.n_solves
    assert f.solve(KEY, ROW, {}) is pt and f.n_solves == solves  # the stored point, no solve
    assert f._history == [pt] and base._history is None  # the fork's starts: its own points
    # a point at the evaluator's own parameters stays stored however many the fits add
    base.keep_points = 1
    try:
        base.solve(KEY, ROW, {"turb.flow_scale": base.value("turb.flow_scale") + 2e-3})
        solves = base.n_solves
        assert f.solve(KEY, ROW, {}) is pt and base.solve(KEY, ROW, {}) is pt
        assert base.n_solves == solves
    finally:
        del base.keep_points  # the class's


def test_sensitivities_are_computed_once_per_parameter_and_equal_the_engines(setup, base):
    channels = setup.channel_names
    _, D1 = base.predict(_frame(), channels, {}, ["turb.flow_scale"])
    n = base.n_sensitivities
    _, D2 = base.predict(_frame(), channels, {}, ["turb.flow_scale", "turb.eff_scale"])
    assert base.n_sensitivities == n + 1  # only turb.eff_scale was computed
    _, D3 = base.predict(_frame(), channels, {}, ["turb.eff_scale", "turb.flow_scale"])
    assert base.n_sensitivities == n + 1  # both stored
    # the stored column is the one computed first, exactly
    np.testing.assert_array_equal(D2[..., 0], D1[..., 0])
    np.testing.assert_array_equal(D3[..., ::-1], D2)
    # one evaluation of both at the stored point: the same implicit-function solve with the
    # same factorisation, column by column, so equal to rounding
    pt = base.solve(KEY, ROW, {})
    S = base.engine.sensitivity(pt, ["turb.flow_scale", "turb.eff_scale"])
    outs = [setup.channel(c).variable for c in channels]
    direct = np.array([[S[o][w] for w in ("turb.flow_scale", "turb.eff_scale")] for o in outs])
    np.testing.assert_allclose(D2[0], direct, rtol=1e-9, atol=1e-12 * np.abs(direct).max())


def test_the_shipped_start_equals_a_cold_solve(setup, base):
    from seatwin.models.engine_model import Engine

    assert base.n_shipped == 4  # the folder's four loads at 298 K
    warm = base.solve(KEY, ROW, {})
    cold_engine = Engine(setup.engine_folder, system=base_system(setup))
    assert not cold_engine.service.points
    cold = cold_engine.steady(75.0, 298.0)  # from the start values: marched cycles, Newton
    assert_same_point(warm, cold, cold_engine, setup.channel_names)


def test_an_edited_engine_started_from_the_augmented_models_point_equals_its_own_start(setup):
    probe = base_system(setup)
    hyps = [h for h in library(probe, setup, setup.channel_names) if h.testable]
    blowby = next(h for h in hyps if h.kind == "blow-by")
    heat = next(h for h in hyps if h.kind == "wall heat loss")
    ref = evaluator(probe, setup, unedited=True)
    two, links2 = edited_system(setup, [blowby, heat])
    aug = evaluator(two, setup, links2, reference=ref)
    params = {blowby.strength: 1.0e-5}
    aug.solve(KEY, ROW, params)
    one, links1 = edited_system(setup, [blowby])
    started = evaluator(one, setup, links1, reference=ref)
    started.starts = aug
    a = started.solve(KEY, ROW, params)
    assert (
        a.meta.get("mapped_from")
        and a.meta["shared_variables"].split("/")[0] == (a.meta["shared_variables"].split("/")[1])
    )  # every variable of the one-edit model is the augmented model's
    plain = evaluator(*_edited(setup, blowby), reference=ref)
    b = plain.solve(KEY, ROW, params)  # mapped from the unedited engine's point, completed
    assert_same_point(a, b, plain.engine, setup.channel_names)
    # at a strength the augmented point does not hold, the edited engine first solves at the
    # point's own (1e-5, where the mapped guess is a solution) and continues from there in the
    # strength; the same point as a solve continued from the plain engine's own
    again = evaluator(one, setup, links1, reference=ref)
    again.starts = aug
    other = {blowby.strength: 1.3e-5}
    c = again.solve(KEY, ROW, other)
    held = [pt.settings.get(blowby.strength) for pt in again.engine.service.points]
    assert held == [1.0e-5, 1.3e-5]
    assert_same_point(c, plain.solve(KEY, ROW, other), plain.engine, setup.channel_names)


def test_a_fit_asks_for_sensitivities_only_where_the_trust_region_accepts():
    # the air line (steady, fast): the fit with lazy Jacobians reaches the fit of an evaluator
    # that computes them at every residual, to the fit's own tolerance
    from seatwin.discovery.synthetic import grid, make_recordings

    setup = read_setup(setup_for("seatwin.models.air_line:build_air_line"))
    levels = {"p_supply": [1.3e5, 2.0e5, 2.5e5], "T_coolant": [290.0, 320.0]}
    rec = make_recordings(setup, grid(setup, levels), params={"outlet.Cd": 0.78}, seed=3)
    ev = evaluator(base_system(setup), setup)
    calls = {"values": 0, "sensitivities": 0}
    predict = ev.predict

    def counted(cond, channels, params=None, wrt=()):
        calls["sensitivities" if wrt else "values"] += 1
        return predict(cond, channels, params, wrt)

    ev.predict = counted
    pars = [
        {"name": "outlet.Cd", "start": 0.80, "lower": 0.5, "upper": 1.0,
         "prior": (0.80, 0.03), "scale": 0.03},
    ]  # fmt: skip
    res = fit(ev, rec, pars)
    assert calls["sensitivities"] <= calls["values"]
    # every point solved once per parameter value: the Jacobian reuses the residual's points
    assert ev.n_cached == calls["sensitivities"] * len(rec.conditions.drop_duplicates())

    class Eager:  # the evaluator as the fit saw it before: sensitivities with every residual
        def __init__(self, inner):
            self.inner = inner

        def predict(self, cond, channels, params=None, wrt=()):
            Y, _ = self.inner.predict(cond, channels, params, ["outlet.Cd"])
            return (self.inner.predict(cond, channels, params, wrt)) if wrt else Y

    eager = fit(Eager(evaluator(base_system(setup), setup)), rec, pars)
    # the same trust-region path on the same residuals: equal to the steady solver's accuracy
    assert res.values["outlet.Cd"] == pytest.approx(eager.values["outlet.Cd"], rel=1e-8)
    assert res.chi2 == pytest.approx(eager.chi2, rel=1e-8)


def _edited(setup, h):
    """(system, setup, links) of a fresh copy of the model with ``h`` inserted."""
    system, links = edited_system(setup, [h])
    return system, setup, links


def test_a_parameter_the_augmented_model_lacks_starts_from_the_mapped_guess():
    """A closure's coefficients are parameters of its own version only: which values make the
    augmented model's mapped point a solution is not known, so the solve starts from the mapped
    guess itself (Newton), not from a first solve at the source's values (which would ask the
    augmented model for a parameter it does not have)."""
    from types import SimpleNamespace

    from seatwin.discovery.engine import EngineEvaluator

    class Augmented:
        def value(self, name, params=None):
            if name == "comp.disc_closure_0":
                raise KeyError(name)
            return 0.0

    ev = object.__new__(EngineEvaluator)
    ev.starts, ev.start_map = Augmented(), {}
    guess = object()
    source = SimpleNamespace(overrides={})
    over = {"comp.eff_scale": 1.0, "comp.disc_closure_0": 0.12}
    assert ev._continuation_start((guess, source), 75.0, 298.0, over) is guess


def test_a_closure_starts_from_the_constant_version_it_was_regressed_from():
    """The closure with its constant term at the constant version's strength and its other
    terms at zero is that version: with ``start_map`` saying so, the closure's engine solves
    first at those values (where the mapped point is a solution) and continues from there."""
    from types import SimpleNamespace

    from seatwin.discovery.engine import EngineEvaluator

    class Constant:  # the constant-strength version's evaluator
        def value(self, name, params=None):
            if name.startswith("comp.disc_closure"):
                raise KeyError(name)
            return float(params[name])

    calls = []

    class Engine:
        def steady(self, load, amb, over, guess=None):
            calls.append((load, amb, dict(over), guess))
            return "solved at the source"

    ev = object.__new__(EngineEvaluator)
    ev.starts, ev.engine = Constant(), Engine()
    ev.start_map = {
        "comp.disc_closure_0": ("comp.disc_eff_loss", 0.0),
        "comp.disc_closure_1": (None, 0.0),
    }
    source = SimpleNamespace(overrides={"comp.eff_scale": 1.001, "comp.disc_eff_loss": 0.05})
    over = {"comp.eff_scale": 1.0, "comp.disc_closure_0": 0.118, "comp.disc_closure_1": -0.045}
    guess = object()
    assert ev._continuation_start((guess, source), 75.0, 298.0, over) == "solved at the source"
    assert calls == [
        (75.0, 298.0, {"comp.eff_scale": 1.001, "comp.disc_closure_0": 0.05,
                       "comp.disc_closure_1": 0.0}, guess)
    ]  # fmt: skip
