"""The W8L50DF reference engine: assembly, periodic steady state, balances, sensitivities.

One 75 % load point is solved once per module (about 40 s from a cold start) and reused. The
shop-trial targets are in models/w8l50df/shop_trial.csv; the 75 % TC speed and turbine
temperatures are published (seed paper Table 4), the other values are estimates. The checks
below use the uncalibrated (estimated) parameter file; the calibrated file is what the trust
study of test_engine_trust.py runs on.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from seatwin.models.engine_model import W8L50DF, Engine
from seatwin.models.inline_engine import build_engine, read_engine_spec


@pytest.fixture(scope="module")
def engine():
    return Engine()


@pytest.fixture(scope="module")
def point75(engine):
    # chord=False: every friction fixed-point pass converged by full Newton (scaled residual
    # 1e-9), so the balances below are checked at the Newton tolerance
    return engine.steady(75.0, chord=False)


def test_builder_returns_an_editable_system_with_provenance():
    spec = read_engine_spec(W8L50DF)
    system = build_engine(spec)
    assert [f"unit{k}" for k in range(1, 9)] == [
        n for n in system._children if n.startswith("unit")
    ]
    model = system.build()
    table = model.parameters().set_index("name")
    # every parameter the file sets carries its status (published/derived/estimated/assumed)
    assert table.loc["unit3.ev.leak_lift", "provenance"].startswith("assumed")
    assert table.loc["turb.flow_scale", "provenance"].startswith("estimated")
    assert spec.firing_offset(6) == pytest.approx(4 * math.pi / 8)  # second in firing order


def test_unknown_parameter_lists_close_matches(engine):
    with pytest.raises(KeyError, match="unit3.ev.leak_lift"):
        engine.check_names(["unit3.ev.leak_lft"])


def test_governor_holds_rated_speed(point75):
    # PI governor: integral action makes the cycle-mean speed error exactly zero at a periodic
    # steady state; 1e-9 relative is the Newton tolerance of the collocation equations
    assert point75.outputs["speed_rpm"] == pytest.approx(514.0, rel=1e-9)
    assert point75.outputs["brake_power"] == pytest.approx(0.75 * 7800.0, rel=1e-9)


def test_identical_cylinders_have_identical_peaks(point75):
    # healthy engine: all cylinders are time-shifted copies (symmetry), so peaks are equal to
    # the precision of the stage grid sampling (the copies use exactly the same stage values)
    pc = np.array(point75.outputs["Pmax_cyl"])
    assert np.ptp(pc) < 1e-9 * pc.max()


def test_within_ten_percent_of_the_published_75_percent_point(point75):
    o = point75.outputs
    # 10 %: the acceptance band for the uncalibrated engine; targets from Table 4
    # (combustion timing set by hand, see parameters.csv; calibration is issue 6)
    assert o["TC_RPM"] == pytest.approx(16690, rel=0.10)
    assert o["Exh_T"] == pytest.approx(749, rel=0.10)
    assert o["Exh_T_after_turbine"] == pytest.approx(594, rel=0.10)
    # estimated shop-trial values (models/w8l50df/shop_trial.csv)
    assert o["FOC"] == pytest.approx(194, rel=0.10)
    assert o["CA_T"] == pytest.approx(318, rel=0.10)
    assert o["CA_P"] == pytest.approx(3.45, rel=0.10)
    assert o["air_mass_flow"] == pytest.approx(12.19, rel=0.10)


def test_uncalibrated_engine_within_ten_percent_at_every_load(engine, point75):
    # issue 4: before any calibration the six outputs of the paper's Table 10 are within 10 %
    # of the shop-trial values (models/w8l50df/shop_trial.csv; mostly estimates) at every load.
    # Measured with the estimated parameters: worst Pmax -9.1 % at 100 %, Exh_T -8.8 % at 75 %,
    # FOC -8.8 % at 50 %.
    import pandas as pd

    ref = pd.read_csv(W8L50DF / "shop_trial.csv")
    table10 = ("TC_RPM", "Exh_T", "Pmax", "CA_P", "CA_T", "FOC")
    points = {75.0: point75}
    for load in (100.0, 50.0, 25.0):
        points[load] = engine.steady(load)
    errors = {}
    for row in ref[ref.parameter.isin(table10)].itertuples():
        predicted = points[float(row.load_pct)].outputs[row.parameter]
        errors[(row.parameter, row.load_pct)] = 100.0 * (predicted - row.value) / row.value
    assert len(errors) == 24  # six outputs at four loads
    worst = max(errors, key=lambda k: abs(errors[k]))
    assert abs(errors[worst]) < 10.0, f"{worst}: {errors[worst]:+.2f} %"


def test_peak_of_samples_is_the_vertex_of_the_parabola_through_three_samples():
    """A parabola sampled unevenly is recovered exactly (vertex value and time: the weights are
    the Lagrange basis at the vertex), also across the period's wrap; a flat triple falls back
    to the largest sample."""
    from seatwin.models.engine_model import peak_of_samples

    period = 1.0
    t = np.array([0.0, 0.1, 0.25, 0.33, 0.5, 0.8])
    top, t_top = 7.0, 0.27
    y = top - 40.0 * (t - t_top) ** 2
    value, idx, w = peak_of_samples(t, y, period)
    assert value == pytest.approx(top, rel=1e-13) and idx == [1, 2, 3]
    assert sum(w) == pytest.approx(1.0, rel=1e-14)  # a Lagrange basis reproduces constants
    # the largest sample is the last one: its right neighbour is the first sample + period
    y = top - 40.0 * (((t - 0.83 + 0.5) % period) - 0.5) ** 2
    value, idx, _ = peak_of_samples(t, y, period)
    assert value == pytest.approx(top, rel=1e-13) and idx == [4, 5, 0]
    value, idx, w = peak_of_samples(t, np.full(6, 3.0), period)  # flat: a = 0
    assert (value, idx, w) == (3.0, [0], [1.0])


def test_peak_values_are_peak_of_samples_column_by_column():
    """The vectorised form gives the scalar one's value for every column: an inner peak, a peak
    at either end of the period (wrap), a flat column and random ones (same closed form, so
    agreement to rounding)."""
    from seatwin.models.engine_model import peak_of_samples, peak_values

    period = 1.0
    t = np.array([0.0, 0.1, 0.25, 0.33, 0.5, 0.8])
    rng = np.random.default_rng(3)
    cols = [7.0 - 40.0 * (t - 0.27) ** 2, 7.0 - 40.0 * (((t - 0.83 + 0.5) % period) - 0.5) ** 2]
    cols += [7.0 - 40.0 * (((t - 0.02 + 0.5) % period) - 0.5) ** 2, np.full(6, 3.0)]
    cols += [rng.normal(size=6) for _ in range(20)]
    Y = np.column_stack(cols)
    expected = [peak_of_samples(t, Y[:, c], period)[0] for c in range(Y.shape[1])]
    np.testing.assert_allclose(peak_values(t, Y, period), expected, rtol=1e-13, atol=0)


def _parameter(engine, name):
    """A parameter's value [SI] in the engine's parameter file."""
    m = engine.model
    return float(m.default_p[m.param_names.index(name)])


def test_variable_intake_closing_acts_at_low_load_only(engine):
    """The VIC schedule (engine.toml [valve_timing]) delays the intake closing by vic.y_low
    below vic.u_low of fuel per cycle and not at all above vic.u_high: at 50 % load (5.8 g of
    fuel, above u_high = 5.2 g) a delay changes nothing (the schedule output is exactly y_high,
    so the outputs agree to the chord tolerance, 3e-5); at 25 % (3.2 g) 0.3 rad (17 deg) of later
    closing traps more air: the air flow and the peak pressure rise, the exhaust temperature
    falls (measured +4 %, +6 %, -2.5 %; the test asks for the direction and 1 %)."""
    delay = {"vic.y_low": 0.3}
    base50, late50 = engine.steady(50.0), engine.steady(50.0, None, delay)
    assert base50.outputs["fuel_per_cycle"] > 1e3 * _parameter(engine, "vic.u_high")
    for k in ("TC_RPM", "Exh_T", "Pmax", "air_mass_flow"):
        assert late50.outputs[k] == pytest.approx(base50.outputs[k], rel=3e-5), k
    base25 = engine.steady(25.0)
    steps = [engine.steady(25.0, None, {"vic.y_low": y}) for y in (0.1, 0.2, 0.3)]
    late25 = steps[-1]
    assert late25.outputs["fuel_per_cycle"] < 1e3 * _parameter(engine, "vic.u_low")
    assert late25.outputs["air_mass_flow"] > 1.01 * base25.outputs["air_mass_flow"]
    assert late25.outputs["Pmax"] > 1.01 * base25.outputs["Pmax"]
    assert late25.outputs["Exh_T"] < 0.99 * base25.outputs["Exh_T"]


def test_cycle_mass_balance(point75):
    # over a periodic cycle every volume returns to its state, so what enters (air + fuel
    # burnt) leaves (turbine + waste gate). Radau quadrature of a collocation solution
    # integrates the state derivatives exactly, so the balance closes to the Newton tolerance
    # (1e-9 scaled residual; 1e-7 relative leaves room for the flows' magnitudes).
    sol = point75.solution
    lhv = float(sol.p[sol.model.parameter_index["unit1.cyl.lower_heating_value"]])
    burn = [f"unit{k}.cyl.heat_release_rate" for k in range(1, 9)]
    mean = sol.mean(["comp.port_a.m_flow", "turb.m_flow", "wg.port_a.m_flow", *burn])
    fuel_burnt = sum(mean[b] for b in burn) / lhv
    inflow = mean["comp.port_a.m_flow"] + fuel_burnt
    outflow = mean["turb.m_flow"] + mean["wg.port_a.m_flow"]
    assert outflow == pytest.approx(inflow, rel=1e-7)


def test_cycle_energy_balance(engine, point75):
    # fuel energy = exhaust enthalpy - air enthalpy + brake + friction + wall heat + charge-air
    # cooler heat + turbocharger bearing losses over a periodic cycle (Engine.balances). The
    # issue's criterion is 1 %; 1e-3 is tighter than the smallest term (the bearing losses,
    # about 4e-3 of the fuel energy), so leaving any term out fails. Measured: 3e-5.
    b = engine.balances(point75)
    assert abs(b["energy_balance_error"]) < 1e-3
    assert b["turbocharger_losses"] / b["fuel_energy"] > 1e-3  # the check above can see it
    # the mass balance through the same bookkeeping (1e-7, as test_cycle_mass_balance)
    assert abs(b["mass_balance_error"]) < 1e-7
    # the crankshaft passes the pistons' work on as brake and friction power: its speed is
    # periodic, so the kinetic energy term vanishes over the cycle (Newton tolerance)
    assert abs(b["crank_work_error"]) < 1e-6
    # brake thermal efficiency of a large four-stroke engine: 40-50 % (Heywood 1988 ch. 1;
    # the 8L50DF's estimated FOC of about 190 g/kWh at 42.7 MJ/kg is 44 %)
    assert 0.40 < b["brake_power"] / b["fuel_energy"] < 0.50


def test_fuel_consumption_is_the_fuel_the_cylinders_burn(point75):
    # FOC counts the fuel burnt (the cylinders' burning rates), the fuel that enters the mass
    # and energy balances; the injection system's n m_f omega / 4 pi differs from it by the
    # rack's movement within the cycle (Engine.outputs), below 2 % (measured 0.9 %)
    sol = point75.solution
    burnt = sum(sol.mean([f"unit{k}.cyl.fuel_burn_rate" for k in range(1, 9)]))
    rack_flow = float(sol.mean(["inj.fuel_flow.y"]).iloc[0])
    foc = burnt * 3.6e9 / (point75.outputs["brake_power"] * 1e3)
    assert point75.outputs["FOC"] == pytest.approx(foc, rel=1e-12)
    assert abs(burnt / rack_flow - 1.0) < 0.02


def test_turbocharger_energy_balance(point75):
    # periodic shaft speed: mean turbine power = mean compressor power + bearing losses; the
    # losses (loss_scale 0.5 of the TPL table) are a few per cent of the compressor power
    mean = point75.solution.mean(["comp.power", "turb.power"])
    turbine, compressor = -mean["turb.power"], mean["comp.power"]
    assert compressor > 0 and turbine > compressor
    assert (turbine - compressor) / compressor < 0.05


def test_sensitivity_matches_finite_differences(engine, point75):
    name = "turb.flow_scale"
    d = engine.sensitivity(point75, [name])
    p0 = float(point75.solution.p[engine.model.parameter_index[name]])
    h = 1e-4 * p0  # central difference: truncation O(h^2), well below the 2 % band
    over = {"crank.p_max": float(point75.solution.p[engine.model.parameter_index["crank.p_max"]])}
    # chord=False: both points fully converged (the chord tolerance's 3e-5 output error would
    # swamp a 1e-4 step)
    up = engine.steady(75.0, overrides={**over, name: p0 + h}, guess=point75, chord=False)
    dn = engine.steady(75.0, overrides={**over, name: p0 - h}, guess=point75, chord=False)
    for out in ("TC_RPM", "CA_P", "Exh_T"):
        fd = (up.outputs[out] - dn.outputs[out]) / (2 * h)
        # 2 %: the collocation solution is C1 but not C2 in the parameters (valve-lift and
        # flow-reversal blends), so the central difference carries an O(h) error there
        assert d[out][name] == pytest.approx(fd, rel=0.02), out
    # physics: a larger turbine (more flow capacity) lowers the TC speed and the boost
    assert d["TC_RPM"][name] < 0 and d["CA_P"][name] < 0


def test_cli_rejects_unknown_parameter_names(capsys):
    from seatwin.cli import main

    # 2: bad input, named with its close match, no traceback
    assert main(["steady", "w8l50df", "--load", "75", "--set", "unit3.ev.leak_lft=1e-4"]) == 2
    err = capsys.readouterr().err
    assert "close matches: unit3.ev.leak_lift" in err and "Traceback" not in err
    # a residual valve lift is not negative (admissible range [0, inf)): refused before a solve
    assert main(["steady", "w8l50df", "--set", "unit3.ev.leak_lift=-0.001"]) == 2
    err = capsys.readouterr().err
    assert "unit3.ev.leak_lift" in err and "range" in err and "Traceback" not in err


def test_chord_warm_start_agrees_with_full_newton(engine, point75):
    # a warm point from the chord iteration (stale Jacobian, scaled residual <= 1e-6) against
    # the same point converged by full Newton: 1e-4 relative is 1/20 of the collocation error
    # (about 2e-3 between 240 and 480 intervals) and 1/100 of the shop-trial uncertainties
    ambient = 308.0
    fast = engine.steady(75.0, ambient, guess=point75)
    full = engine.steady(75.0, ambient, guess=point75, chord=False)
    assert not fast.solution.lu_exact  # the chord path was taken
    for k in ("TC_RPM", "Exh_T", "Exh_T_after_turbine", "Pmax", "CA_P", "CA_T", "FOC"):
        assert fast.outputs[k] == pytest.approx(full.outputs[k], rel=1e-4), k


def test_the_firing_interval_reduction_gives_the_full_period_cycle(point75):
    """Eight cylinders firing at equal intervals: in the symmetric cycle the manifolds, the
    turbocharger and the crankshaft repeat every firing interval, so they are solved over one
    (Symmetry.shared_period: 4,380 unknowns). The same engine solved with them over the whole
    period (18,240 unknowns) gives the same outputs to the Newton tolerance (1e-9 scaled
    residual: outputs within about 1e-8; 1e-6 leaves room for the friction fixed point)."""
    import dataclasses

    other = Engine()
    other.symmetry = [dataclasses.replace(other.symmetry[0], shared_period=False)]
    full = other.steady(75.0, chord=False)
    assert point75.solution.W.size * 4 < full.solution.W.size
    for k in ("TC_RPM", "Exh_T", "Exh_T_after_turbine", "Pmax", "CA_P", "CA_T", "FOC"):
        assert point75.outputs[k] == pytest.approx(full.outputs[k], rel=1e-6), k
    np.testing.assert_allclose(point75.outputs["Exh_T_cyl"], full.outputs["Exh_T_cyl"], rtol=1e-6)


def test_a_leak_on_any_cylinder_is_the_rotated_leak_on_the_first(engine, point75):
    """Eight alike cylinders firing at equal intervals: the engine with a leaking exhaust valve
    on cylinder k is the one with the leak on the first cylinder of the firing order, every
    cylinder relabelled and the cycle shifted by whole firing intervals. Rotated (no solve,
    one residual as the check) it agrees with solving the cylinder-k engine directly: both
    fully converged (chord=False, scaled residuals about 1e-12) at the same friction peak
    pressure. What is left is the phase of the time grid against the crank angle, which the
    pinned crank angles of a guess set: the same cylinder-1 engine solved from the 75 % point
    and from a transient differed by 1.0e-5 in TC speed and 1.4e-4 in Pmax (measured), so
    3e-4; the leaking cylinder keeps its own (lowest) peak pressure."""
    over = {"crank.p_max": 140e5}
    first = engine.steady(75.0, None, {**over, "unit1.ev.leak_lift": 0.2e-3}, chord=False)
    rotated = engine.steady(75.0, None, {**over, "unit5.ev.leak_lift": 0.2e-3}, chord=False)
    # firing order 1-6-2-5-8-3-7-4: cylinder 5 fires three intervals after cylinder 1
    assert rotated.meta == {"rotated_from": "unit1", "firing_positions": 3}
    assert rotated.iterations == 0 and rotated.solution.residual <= 1e-9
    engine.rotate_anomalies = False
    try:
        direct = engine.steady(
            75.0, None, {**over, "unit5.ev.leak_lift": 0.2e-3}, guess=first, chord=False
        )
    finally:
        engine.rotate_anomalies = True
    assert not direct.meta and direct.iterations > 0
    for k in ("TC_RPM", "Exh_T", "Exh_T_after_turbine", "Pmax", "CA_P", "CA_T", "FOC"):
        assert rotated.outputs[k] == pytest.approx(direct.outputs[k], rel=3e-4), k
    np.testing.assert_allclose(rotated.outputs["Pmax_cyl"], direct.outputs["Pmax_cyl"], rtol=3e-4)
    np.testing.assert_allclose(rotated.outputs["Exh_T_cyl"], direct.outputs["Exh_T_cyl"], rtol=3e-4)
    assert int(np.argmin(rotated.outputs["Pmax_cyl"])) == 4  # cylinder 5 leaks
    # the cycle means are the first cylinder's leak's (a relabelling and a time shift)
    assert rotated.outputs["TC_RPM"] == pytest.approx(first.outputs["TC_RPM"], rel=1e-9)
    # two cylinders with their own settings: not a rotation, solved directly
    two = {**over, "unit5.ev.leak_lift": 0.2e-3, "unit2.ev.leak_lift": 0.1e-3}
    assert engine.service.rotation(two) is None


def test_one_cylinders_parameter_is_differentiated_on_the_full_cycle(engine, point75):
    """At the symmetric point a copy's states are the representative's, so a derivative by one
    cylinder's own parameter must be taken on the cycle with every cylinder solved for
    (PeriodicSolution.without_symmetry). It matches central differences of two such solves
    (cylinder 5's start of combustion +- 1e-4 rad, friction peak pressure held; rotation off so
    that both keep the start point's crank-angle phase): to 1e-5, the differences' truncation
    and Newton error being about 1e-6 (measured 4e-6). Pmax itself, the largest of eight equal
    peaks, has no derivative here; cylinder 5's own peak has. A pattern over all cylinders
    keeps the symmetric cycle and equals the sum of the eight full-cycle derivatives (1e-9:
    the same linear algebra in another order)."""
    name = "unit5.cyl.soc"
    m = engine.model
    v0 = float(m.default_p[m.parameter_index[name]])
    held = {"crank.p_max": float(point75.solution.p[m.parameter_index["crank.p_max"]])}
    d = engine.sensitivity(point75, [name])
    engine.rotate_anomalies = False
    try:
        up, dn = (
            engine.steady(75.0, None, {**held, name: v0 + s}, guess=point75, chord=False)
            for s in (1e-4, -1e-4)
        )
    finally:
        engine.rotate_anomalies = True
    for k in ("TC_RPM", "Exh_T", "CA_P", "CA_T", "FOC"):
        fd = (up.outputs[k] - dn.outputs[k]) / 2e-4
        assert d[k][name] == pytest.approx(fd, rel=1e-5), k
    fd = (up.outputs["Pmax_cyl"][4] - dn.outputs["Pmax_cyl"][4]) / 2e-4
    assert d["Pmax_cyl5"][name] == pytest.approx(fd, rel=1e-5)
    names = [f"unit{k}.cyl.soc" for k in range(1, 9)]
    each = engine.sensitivity(point75, names)
    together = engine.sensitivity(point75, ["unit*.cyl.soc"])
    for k in ("TC_RPM", "Pmax", "FOC"):
        total = sum(each[k][n] for n in names)
        assert together[k]["unit*.cyl.soc"] == pytest.approx(total, rel=1e-9), k


def test_warm_start_from_a_point_that_lost_its_factorisation(engine, point75):
    # old points drop their LU (memory); a warm start from one borrows a recent neighbour's
    # (same solver structure, within borrow_distance) or refactorises it, so the tangent
    # predictor and chord steps still apply. Checked: the result is a chord solution that
    # agrees with full Newton to the chord test's 1e-4 (see the test above)
    import dataclasses

    old = dataclasses.replace(point75, solution=dataclasses.replace(point75.solution, _lu=None))
    engine.borrow_distance = 0.0  # no lender: the old point is refactorised
    try:
        fast = engine.steady(75.0, 303.0, guess=old)
    finally:
        engine.borrow_distance = 0.4
    assert not fast.solution.lu_exact and fast.iterations <= 6  # chord steps, no Newton
    full = engine.steady(75.0, 303.0, guess=point75, chord=False)
    for k in ("TC_RPM", "Exh_T", "Pmax", "CA_P", "CA_T", "FOC"):
        assert fast.outputs[k] == pytest.approx(full.outputs[k], rel=1e-4), k
    # a lender close by: its factorisation is used as it is (nothing refactorised)
    bare = dataclasses.replace(point75.solution, _lu=None)
    healthy = engine.structure(75.0, 303.0, {})
    lent = engine.service.with_factorisation(bare, lambda pt: 0.0, healthy)
    assert bare._lu is None and lent._lu is not None and not lent.lu_exact
    # a guess of another solver structure (a leak solves cylinder 1 apart) is only a
    # trajectory: nothing is factorised for it
    leak = engine.structure(75.0, 303.0, {"unit1.ev.leak_lift": 2e-4})
    assert leak != healthy
    assert engine.service.with_factorisation(bare, lambda pt: 0.0, leak)._lu is None


# ---------------------------------------------------------------- trade-offs (Tables 12-13)
SIX = ("TC_RPM", "Exh_T", "Pmax", "CA_P", "CA_T", "FOC")
# seed paper Table 12 (warmer ambient) and Table 13 (either valve leaking): +1 up, -1 down
TABLE12_WARMER = {"TC_RPM": 1, "Exh_T": 1, "Pmax": -1, "CA_P": -1, "CA_T": 1, "FOC": 1}
TABLE13_LEAK = {"TC_RPM": 1, "Exh_T": 1, "Pmax": -1, "CA_P": 1, "CA_T": 1, "FOC": 1}


def test_ambient_temperature_tradeoffs_of_table_12(engine, point75):
    # 75 % load, 288 K and 318 K (the paper's 15-45 degC range around ISO 298 K): the sign of
    # every output's change must match Table 12
    hot = engine.steady(75.0, 318.0, guess=point75)
    cold = engine.steady(75.0, 288.0, guess=point75)
    for k in SIX:
        assert np.sign(hot.outputs[k] - cold.outputs[k]) == TABLE12_WARMER[k], k


@pytest.mark.parametrize("valve", ["ev", "iv"])
def test_valve_leakage_tradeoffs_of_table_13(engine, point75, valve):
    # 0.3 mm residual lift on cylinder 1 ("slight leakage", Table 9): the leaking cylinder's
    # peak pressure falls, the others' boost and the fuel consumption rise (Table 13). The
    # point breaks the cylinder symmetry, so all eight cylinders are solved.
    leak = engine.steady(75.0, overrides={f"unit1.{valve}.leak_lift": 0.3e-3}, guess=point75)
    base = dict(point75.outputs, Pmax=point75.outputs["Pmax_cyl"][0])
    out = dict(leak.outputs, Pmax=leak.outputs["Pmax_cyl"][0])
    for k in SIX:
        assert np.sign(out[k] - base[k]) == TABLE13_LEAK[k], k
    # cylinder 1 is the one that lost pressure: below every healthy cylinder of that point
    assert leak.outputs["Pmax_cyl"][0] < min(leak.outputs["Pmax_cyl"][1:])


def test_wildcard_parameters_set_and_differentiate_every_cylinder(engine, point75):
    # unit*.cyl.soc stands for the eight cylinders' start of combustion; its derivative is the
    # sum of the eight (chain rule on a shared value)
    d = engine.sensitivity(point75, ["unit*.cyl.soc", "unit1.cyl.soc", "unit2.cyl.soc"])
    names = [f"unit{k}.cyl.soc" for k in range(1, 9)]
    each = engine.sensitivity(point75, names)
    for out in ("TC_RPM", "Pmax"):
        assert d[out]["unit*.cyl.soc"] == pytest.approx(sum(each[out].values()), rel=1e-12)
    # earlier combustion (soc more negative) raises the peak pressure
    assert d["Pmax"]["unit*.cyl.soc"] < 0
    params = engine.operating_parameters(75.0, overrides={"unit*.cyl.soc": -0.2})
    assert all(params[n] == -0.2 for n in names)


def test_engine_evaluator_rows(engine, point75):
    from seatwin.models.engine_study import EngineEvaluator

    ev = EngineEvaluator(engine)
    import pandas as pd

    design = pd.DataFrame({"load_pct": [75.0, 75.0], "amb.T": [298.0, 303.0]}, index=[0, 1])
    res = ev.evaluate_chunk(design, "sensitivity", ["TC_RPM", "Pmax_cyl1"], np.zeros(2))
    assert list(res["status"]) == ["converged", "converged"]
    # the first row is the module's 75 % point (warm start, chord): same TC speed to 1e-4
    assert res.loc[0, "TC_RPM"] == pytest.approx(point75.outputs["TC_RPM"], rel=1e-4)
    # Table 12: warmer air speeds the turbocharger up, both as a difference and a derivative
    assert res.loc[1, "TC_RPM"] > res.loc[0, "TC_RPM"] and res.loc[0, "d(TC_RPM)/d(amb.T)"] > 0
    bad = ev.evaluate_chunk(
        pd.DataFrame({"load_pct": [75.0], "unit1.cyl.bore": [-1.0]}), "steady", ["TC_RPM"], [0]
    )
    assert bad.loc[0, "status"] == "failed" and bad.loc[0, "message"]


def test_validation_table_has_roles_limits_and_status(point75):
    from seatwin.engine_commands import validation_table

    table, verdict = validation_table([point75], calibration_loads=(100.0, 50.0))
    # six Table 10 parameters at one load, all validation rows (75 % is not a calibration load)
    assert sorted(table.parameter) == sorted(SIX) and set(table.role) == {"validation"}
    # limits of Table 10's right column (from trust.toml): TC 2 %, CA_T 1.2 %
    lim = table.set_index("parameter").limit_pct
    assert lim["TC_RPM"] == pytest.approx(2.0) and lim["CA_T"] == pytest.approx(1.2)
    # the 75 % TC speed is published (seed paper Table 4), the peak pressure estimated
    st = table.set_index("parameter").status
    assert st["TC_RPM"] == "published" and st["Pmax"] == "estimated"
    assert verdict in ("pass", "partial", "fail")


def test_transient_sensors_are_the_component_sensor():
    # one sensor model: a transient's measured columns come from components.sensors.Sensor
    # (its measure method); the (tau, sigma, hold) triple builds one with the noise stream of
    # the signal's name, so the noise is that of a Sensor built by hand with the same settings
    import pandas as pd
    from seatwin.components.sensors import Sensor

    t = np.arange(0.0, 2.0001, 0.01)
    frame = pd.DataFrame({"time": t, "shaft.w": 1000.0 + t, "crank.w": 53.8 + 0 * t})
    frame["rec.p"] = 3e5 + 1e4 * np.sin(t)
    out = Engine._with_sensors(frame.copy(), {"rec.p": (0.05, 500.0, 0.1)}, seed=3)
    hand = Sensor("p", tau=0.05, sigma=500.0, sample_period=0.1, seed=3, stream="rec.p")
    np.testing.assert_array_equal(out["rec.p_meas"], hand.measure(t, frame["rec.p"].to_numpy()))


def test_doubling_the_crank_angle_resolution_changes_outputs_by_under_0p2_percent(point75):
    # issue 4's criterion: 240 -> 480 collocation intervals (3 -> 1.5 deg CA) moves no output by
    # more than 0.2 %. Measured: 1e-4 at most (Pmax, sampled on the stage grid; see
    # benchmarks/bench_engine_resolution.py for the three-grid GCI)
    fine = Engine(n_intervals=480).steady(75.0, chord=False)
    for k in ("TC_RPM", "Exh_T", "Exh_T_after_turbine", "Pmax", "CA_P", "CA_T", "FOC"):
        assert fine.outputs[k] == pytest.approx(point75.outputs[k], rel=2e-3), k


def _marcher(engine):
    from seatwin.assembly.marching import RadauMarcher

    return RadauMarcher(engine.model, engine.spec.period / engine.n_intervals, engine.stages)


def test_radau_march_retraces_the_periodic_cycle(engine, point75):
    # the periodic solution solves the marcher's step equations (same grid, same Radau IIA
    # stages), so one cycle marched from its start retraces it: every step end within 1e-7
    # relative. Steps converged to a scaled residual of 1e-10 here (measured: 1e-9 after a
    # cycle; at 1e-8 the cylinder state drifts by 2e-6 where the intake closes, and the default
    # 1e-6 with its predicted-residual stop leaves about 1e-5: a test of the step tolerance,
    # not of the exact orbit); the periodic solve is at 1e-9
    sol = point75.solution
    op = engine.start_point(point75)
    T, X, _ = _marcher(engine).march(op.x, op.z, 0.0, engine.n_intervals, sol.p, op.u, tol=1e-10)
    ends = sol.X[engine.stages - 1 :: engine.stages]  # last stage of each interval
    m = engine.model
    for name in (
        "crank.w",
        "shaft.w",
        "rec.m",
        "rec.U",
        "exh.U",
        "unit1.cyl.T",
        "unit1.cyl.m",
        "gov.I",
    ):
        i = m.x_names.index(name)
        err = np.max(np.abs(X[1:, i] - ends[:, i])) / np.max(np.abs(ends[:, i]))
        assert err < 1e-7, name
    assert T[-1] == pytest.approx(sol.period, rel=1e-12)


def test_long_transient_settles_on_the_periodic_steady_state(engine, point75):
    # issue 4: from the 70 % point, the 75 % parameters for 51 cycles (11.9 s; the governor's
    # Ti is 2 s and the turbocharger settles in a few seconds); the last cycle's six outputs,
    # computed like the periodic ones (Radau quadrature of the stage points), within 0.5 % of
    # the periodic steady state. Measured: Pmax -0.17 %, CA_P -0.06 %, the rest below 0.05 %.
    from seatwin.assembly.periodic import PeriodicSolution

    start = engine.steady(70.0)
    op = engine.start_point(start)
    sol = point75.solution
    N, s = engine.n_intervals, engine.stages
    cycles = 51
    marcher = _marcher(engine)
    marcher.march(op.x, op.z, 0.0, cycles * N, sol.p, op.u, keep_stages=True)
    t, X, Z = (a[-N * s :] for a in marcher.stages)  # the last cycle's stage points
    last = PeriodicSolution(engine.model, sol.period, N, s, t, X, Z, sol.p, sol.u, None,
                            weights=sol.weights)  # fmt: skip
    got = engine.outputs(last)
    for name in ("TC_RPM", "Exh_T", "Pmax", "CA_P", "CA_T", "FOC"):
        assert got[name] == pytest.approx(point75.outputs[name], rel=5e-3), name


def test_exhaust_temperature_after_each_cylinder(engine, point75):
    # identical cylinders are time-shifted copies: equal exhaust temperatures (rounding only)
    t = np.array(point75.outputs["Exh_T_cyl"])
    assert np.ptp(t) < 1e-9 * t.mean()
    # the manifold mixes the cylinders' outflows adiabatically: its cycle-mean temperature is
    # close to their mass-averaged temperature (the averages differ, time vs mass, and cp
    # depends on T: measured 0.7 %)
    assert t.mean() == pytest.approx(point75.outputs["Exh_T"], rel=0.02)
    # an exhaust-valve leak lets hot gas (up to ~1800 K) through during compression and
    # combustion: the leaking cylinder's exhaust is the hottest (what isolates it in diagnosis)
    leak = engine.steady(75.0, overrides={"unit1.ev.leak_lift": 0.3e-3}, guess=point75)
    t = leak.outputs["Exh_T_cyl"]
    assert t[0] > max(t[1:]) + 20.0  # measured: 800 K against 732-746 K


def test_another_grid_shares_the_model_and_warm_starts_from_its_points(engine, point75):
    # engines of the same files share one assembled model (the grid levels of numerical
    # verification: no second 3-4 s assembly) and, before solving any point of their own,
    # start from the nearest point of such an engine, resampled onto their grid
    coarse = Engine(n_intervals=120)
    assert coarse.model is engine.model
    near = coarse.service.nearest(
        coarse.operating_parameters(75.0, 298.0), coarse.settings(75.0, 298.0, {})
    )
    assert near is not None and near.solution.n_intervals != 120  # another engine's point
    pt = coarse.steady(75.0)
    assert pt.solution.n_intervals == 120
    # a resampled converged cycle is within the 120-interval grid error of the solution:
    # Newton needs 2 steps (measured); a cold start marches 10 cycles first and then needs 4-6
    assert pt.iterations <= 3
    # and the answer is the 120-interval one, within the grid error of the 240-interval point
    # (calibrated engine, 120 against 240 intervals: at most 8e-4 relative, on FOC; 2.6e-3 on
    # Pmax, which is sampled on the stage grid and left out here)
    for k in ("TC_RPM", "Exh_T", "CA_P", "FOC"):
        assert pt.outputs[k] == pytest.approx(point75.outputs[k], rel=2e-3), k


def test_load_step_by_chord_continuation_agrees_with_full_newton(engine, point75):
    # a 25 % load step from a factorised point: chord steps in halves with the tangent
    # predictor (no new Jacobian unless a half stalls) instead of Newton from the start
    # (measured with a leaking valve: 1.2 s against 7.5 s); the result is a chord solution
    # and agrees with full Newton to the chord test's 1e-4 (test_chord_warm_start_...)
    fast = engine.steady(50.0, guess=point75)
    assert not fast.solution.lu_exact
    full = engine.steady(50.0, guess=point75, chord=False)
    for k in ("TC_RPM", "Exh_T", "Pmax", "CA_P", "CA_T", "FOC"):
        assert fast.outputs[k] == pytest.approx(full.outputs[k], rel=1e-4), k


def test_change_scale_measures_a_first_leak_as_a_small_step(engine, point75):
    # without a scale, any change from 0 counts as the relative change 1 (a 25 % load step);
    # with the design span as its scale, 0.02 mm of a 0-0.5 mm leak range counts 0.04
    leak = {"unit1.iv.leak_lift": 2e-5}
    structure = engine.structure(75.0, 298.0, leak)
    dist = engine.service.distance_to(engine.settings(75.0, 298.0, leak), structure)
    assert dist(point75) == pytest.approx(1.0 + 1.0)  # relative change 1 + structure penalty 1
    engine.change_scale["unit1.iv.leak_lift"] = 5e-4
    try:
        dist = engine.service.distance_to(engine.settings(75.0, 298.0, leak), structure)
        assert dist(point75) == pytest.approx(0.04 + 1.0)
    finally:
        engine.change_scale.pop("unit1.iv.leak_lift")


def test_a_large_step_refactorises_a_start_that_inherited_its_jacobian(engine, point75):
    # a chord solution carries the Jacobian of the point it started from; before a step of
    # borrow_distance or more it is factorised at its own solution (the predictor and chord
    # steps then use the Jacobian of where they start), a small step keeps the inherited one
    import dataclasses

    # (the fixture's point may have given up its own LU after the tests above: memory)
    base = dataclasses.replace(point75.solution, _lu=None)
    base._solver.factorise(base)
    inherited = dataclasses.replace(base, lu_exact=False)  # shares base's factorisation
    healthy = engine.structure(75.0, 298.0, {})
    engine.service.with_factorisation(inherited, lambda pt: 0.0, healthy, distance=0.1)
    assert not inherited.lu_exact and inherited._lu is base._lu
    engine.service.with_factorisation(inherited, lambda pt: 0.0, healthy, distance=1.0)
    assert inherited.lu_exact and inherited._lu is not base._lu


# ---------------------------------------------------------------- user-declared outputs, edits
def test_declared_outputs_reach_any_variable_and_a_reduction(engine, point75):
    # the exhaust manifold pressure and the compressor outlet temperature were not among the
    # fixed outputs; declared, they are cycle reductions of model variables. Checks: the
    # receiver pressure declared the same way is the default CA_P (the same cycle mean, 1e-12:
    # two quadrature sums of one array in another order), the manifold's peak pressure is at
    # least its mean, and compressing raises the temperature above the ambient's
    e = Engine(outputs={"CA_P_declared": "mean(rec.p)"})
    e.declare_output("CA_P_declared", "mean(rec.p)", scale=1e-5, unit="bar")
    e.declare_output("Exh_P", "mean(exh.p)", scale=1e-5, unit="bar")
    e.declare_output("Exh_P_peak", "peak(exh.p)", scale=1e-5, unit="bar")
    e.declare_output("Comp_T_out", "mean(comp.T_out)")
    out = e.outputs(point75.solution)
    assert out["CA_P_declared"] == pytest.approx(point75.outputs["CA_P"], rel=1e-12)
    assert out["Exh_P_peak"] > out["Exh_P"] > 1.0
    assert out["Comp_T_out"] > point75.ambient_temperature + 50.0  # 3-4 bar of boost
    assert e.output_units["Comp_T_out"] == "K" and e.output_units["Exh_P"] == "bar"
    with pytest.raises(ValueError, match="default outputs"):
        e.declare_output("TC_RPM", "mean(shaft.w)")
    with pytest.raises(KeyError, match="exh.pp"):
        e.declare_output("bad", "mean(exh.pp)")
    # the exact derivative of a declared mean is the default output's (same variable, scale)
    d = e.sensitivity(point75, ["turb.flow_scale"])
    assert d["CA_P_declared"]["turb.flow_scale"] == pytest.approx(
        d["CA_P"]["turb.flow_scale"], rel=1e-9
    )


@pytest.mark.slow  # about 35 s: assembling the edited engine's model is most of it
def test_an_edited_engine_warm_starts_from_the_engine_it_was_edited_from(engine, point75):
    """An engine edited by graph editing (here a lagged speed sensor added on the crankshaft
    speed) has another model, so none of the plain engine's solutions applies as it is; its
    first point starts from the plain engine's nearest point with every shared variable mapped
    by name (the sensor's own lag state starts at its start value) and Newton converges from
    that in a few steps instead of a cold start (10 marched cycles, then Newton).

    Physics check: a first-order lag passes a periodic signal's cycle mean unchanged
    (tau dx/dt = u - x integrated over a period: mean(u) - mean(x) = tau (x(T) - x(0)) / T = 0),
    so the sensor's declared mean is the crank speed's mean, 514 rpm (to the Newton tolerance).
    """
    from seatwin.components.sensors import Sensor

    system = build_engine(read_engine_spec(W8L50DF))
    speed = system.add(Sensor("speed_sensor", tau=0.5, unit="rad/s"))
    system.connect(system["crank"].speed, speed.u)
    edited = Engine(system=system, parent=engine)
    edited.declare_output("speed_sensor_rpm", "mean(speed_sensor.y.y)", scale=30 / math.pi)
    near = edited.service.nearest(
        edited.operating_parameters(75.0, 298.0), edited.settings(75.0, 298.0, {})
    )
    assert near.meta["mapped_from"] == engine.model.name
    pt = edited.steady(75.0, chord=False)
    assert pt.meta["mapped_from"] == engine.model.name
    # the mapped guess is the plain engine's converged cycle (the sensor does not act on the
    # engine): measured 2 Newton steps per friction pass; a cold start needs 4-6 after marching
    assert pt.iterations <= 3 * pt.pmax_iterations
    assert pt.outputs["speed_sensor_rpm"] == pytest.approx(514.0, rel=1e-8)
    for k in ("TC_RPM", "Exh_T", "Pmax", "CA_P", "FOC"):
        # the same engine: within the chord tolerance of the fixture's point (1e-4, see
        # test_chord_warm_start_agrees_with_full_newton)
        assert pt.outputs[k] == pytest.approx(point75.outputs[k], rel=1e-4), k


def test_shipped_reference_points_start_a_new_engine_and_stale_ones_are_ignored(
    engine, point75, tmp_path
):
    """Solved points written with the parameter file's and the model's hashes start a new
    engine without a cold start: the nearest one is factorised and the point follows by the
    tangent predictor and chord steps (a chord solution, within 1e-4 of full Newton as in
    test_chord_warm_start_agrees_with_full_newton); points of another parameter file are
    ignored with a warning naming the file."""
    import json

    path = engine.save_reference_points(tmp_path / "parameters.json")
    data = json.loads(path.read_text())
    assert data["key"] == engine.reference_key() and data["points"]
    fresh = Engine(n_intervals=engine.n_intervals)
    fresh.service.points.clear()
    added = fresh.service.import_points(data, fresh.reference_key(), source=str(path))
    assert added == len(data["points"])
    pt = fresh.steady(75.0, 301.0)
    assert not pt.solution.lu_exact and pt.iterations <= 6  # chord steps, no cold start
    assert pt.outputs["TC_RPM"] == pytest.approx(
        engine.steady(75.0, 301.0, guess=point75, chord=False).outputs["TC_RPM"], rel=1e-4
    )
    stale = {**data, "key": {**data["key"], "parameter_file_sha256": "0" * 64}}
    with pytest.warns(RuntimeWarning, match="parameters.json: ignored, its parameter_file"):
        assert Engine().service.import_points(stale, fresh.reference_key(), str(path)) == 0


def test_steady_command_reports_chosen_and_declared_outputs(capsys):
    # `seatwin steady w8l50df --outputs CA_P Exh_P=mean(exh.p)`: only the outputs asked for,
    # the declared one in its variable's SI unit [Pa]
    import json

    from seatwin.cli import main

    assert main(["steady", "w8l50df", "--outputs", "CA_P", "Exh_P=mean(exh.p)", "--json"]) == 0
    (record,) = json.loads(capsys.readouterr().out)
    assert set(record) == {"load_pct", "ambient_temperature", "CA_P", "Exh_P"}
    # a turbocharged four-stroke at 75 % load scavenges: the charge air stands above the exhaust
    # manifold (about 3.4 against 3.3 bar here), which stands above ambient (the turbine needs
    # an expansion ratio)
    assert 1e5 < record["Exh_P"] < record["CA_P"] * 1e5
