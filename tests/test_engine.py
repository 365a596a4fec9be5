"""The W8L50DF reference engine: assembly, periodic steady state, balances, sensitivities.

One 75 % load point is solved once per module (about 40 s from a cold start) and reused. The
shop-trial targets are in models/w8l50df/shop_trial.csv; the 75 % TC speed and turbine
temperatures are published (seed paper Table 4), the other values are estimates. The engine is
not calibrated yet (issue 6): the checks below hold for the uncalibrated parameter file, and
the one that does not (peak pressure, 23 % below its estimated 140 bar) is reported in the
issue notes rather than tested with a loosened tolerance.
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


def test_cycle_mass_balance(point75):
    # over a periodic cycle every volume returns to its state, so what enters (air + fuel
    # burnt) leaves (turbine + waste gate). Radau quadrature of a collocation solution
    # integrates the state derivatives exactly, so the balance closes to the Newton tolerance
    # (1e-9 scaled residual; 1e-7 relative leaves room for the flows' magnitudes).
    sol = point75.solution
    lhv = float(sol.p[sol.model._pindex["unit1.cyl.lower_heating_value"]])
    burn = [f"unit{k}.cyl.heat_release_rate" for k in range(1, 9)]
    mean = sol.mean(["comp.port_a.m_flow", "turb.m_flow", "wg.port_a.m_flow", *burn])
    fuel_burnt = sum(mean[b] for b in burn) / lhv
    inflow = mean["comp.port_a.m_flow"] + fuel_burnt
    outflow = mean["turb.m_flow"] + mean["wg.port_a.m_flow"]
    assert outflow == pytest.approx(inflow, rel=1e-7)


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
    p0 = float(point75.solution.p[engine.model._pindex[name]])
    h = 1e-4 * p0  # central difference: truncation O(h^2), well below the 2 % band
    over = {"crank.p_max": float(point75.solution.p[engine.model._pindex["crank.p_max"]])}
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

    with pytest.raises(SystemExit, match="close matches: unit3.ev.leak_lift"):
        main(["steady", "w8l50df", "--load", "75", "--set", "unit3.ev.leak_lft=1e-4"])


def test_chord_warm_start_agrees_with_full_newton(engine, point75):
    # a warm point from the chord iteration (stale Jacobian, scaled residual <= 1e-5) against
    # the same point converged by full Newton: 1e-4 relative is 1/20 of the collocation error
    # (about 2e-3 between 240 and 480 intervals) and 1/100 of the shop-trial uncertainties
    ambient = 308.0
    fast = engine.steady(75.0, ambient, guess=point75)
    full = engine.steady(75.0, ambient, guess=point75, chord=False)
    assert not fast.solution.lu_exact  # the chord path was taken
    for k in ("TC_RPM", "Exh_T", "Exh_T_after_turbine", "Pmax", "CA_P", "CA_T", "FOC"):
        assert fast.outputs[k] == pytest.approx(full.outputs[k], rel=1e-4), k
