"""The ship central cooling system (models/central_cooling.py): balances and behaviour."""

import numpy as np
import pytest
from seatwin.components.liquid_media import SeaWater
from seatwin.models.central_cooling import build_central_cooling, engine_heat_rejection
from seatwin.models.registry import build


@pytest.fixture(scope="module")
def model():
    return build("central_cooling").build()


@pytest.fixture(scope="module")
def op(model):
    return model.steady_state()


def test_heat_rejection_table():
    """Q_ht = jacket + CAC HT stage, Q_lt = CAC LT stage + lube oil (SOURCES.md §4, kW)."""
    q = engine_heat_rejection(100.0)
    assert q == {"Q_ht": (950 + 1850) * 1e3, "Q_lt": (750 + 850) * 1e3}
    half = engine_heat_rejection(87.5)  # halfway between 75 and 100 %
    assert half["Q_ht"] == pytest.approx(0.5 * (1950e3 + 2800e3))
    with pytest.raises(ValueError, match="outside"):
        engine_heat_rejection(110.0)


def test_mass_balances(op):
    """Sea water in = sea water out; the closed circuits' expansion tanks carry no flow.

    The flows are ~80 kg/s; Newton's tolerance (1e-9 of the scaled residuals) leaves them
    consistent to ~1e-9 kg/s."""
    assert op["sea.port.m_flow"] + op["overboard.port.m_flow"] == pytest.approx(0.0, abs=1e-9)
    assert abs(op["lt_expansion.port.m_flow"]) < 1e-9
    assert abs(op["ht_expansion.port.m_flow"]) < 1e-9
    # the thermostatic valves split the pump flows: cooler path + bypass = pump flow
    split = op["central_cooler.m_flow_1"] + op["lt_bypass.m_flow"]
    assert split == pytest.approx(op["lt_pump.m_flow"], rel=1e-9)


def test_energy_balances(op, model):
    """All the engine's heat goes to sea: m_sw (h(T_out) - h(T_sea)) = Q_ht + Q_lt, the central
    cooler passes Q_ht + Q_lt and the HT cooler Q_ht. Newton stops at 1e-9 of each scaled
    residual: the balances close to 1e-8 relative (4.4 MW to 0.04 W)."""
    q = engine_heat_rejection(100.0)
    total = q["Q_ht"] + q["Q_lt"]
    sw = SeaWater(35.0)
    m_sw = -op["sea.port.m_flow"]
    T_sea = op["sea.T"]
    assert m_sw * (sw.h(op["sw_line.T"]) - sw.h(T_sea)) == pytest.approx(total, rel=1e-8)
    assert op["central_cooler.Q_flow"] == pytest.approx(total, rel=1e-8)
    assert op["ht_cooler.Q_flow"] == pytest.approx(q["Q_ht"], rel=1e-8)


def test_thermostats_hold_their_bands(op):
    """Proportional wax elements: the mixed temperatures sit inside the 8 K bands, the valves
    between their stops, and each element at the temperature it senses."""
    assert 305.15 < op["lt_valve.T"] < 313.15 and 0.0 < op["lt_valve.y"] < 1.0
    assert 349.15 < op["ht_valve.T"] < 357.15 and 0.0 < op["ht_valve.y"] < 1.0
    assert op["lt_valve.T_element"] == pytest.approx(op["lt_valve.T"], abs=1e-9)
    # HT engine outlet = inlet + Q_ht / (m cp): 2.8 MW over ~40 kg/s of water is ~16 K
    assert 10.0 < op["engine.T"] - op["ht_valve.T"] < 25.0


def test_directions_and_sensitivities(model, op):
    """Warmer sea: more LT water through the cooler, a warmer LT supply. d T_sw_out / d Q_ht =
    1 / (m_sw cp_sw) ~ 3.1e-6 K/W; the exact IFT sensitivity against central differences
    (h = 1 kW: truncation ~1e-10 relative, Newton noise 1e-12 K / 1e3 W)."""
    warm = model.steady_state(params={"sea.T": op["sea.T"] + 2.0}, guess=op)
    assert warm["lt_valve.y"] > op["lt_valve.y"]
    assert warm["lt_valve.T"] > op["lt_valve.T"]
    sens = op.sensitivity(["sw_line.T", "engine.T"], ["engine_heat.Q_flow"])
    Q = op["engine_heat.Q_flow"]
    up = model.steady_state(params={"engine_heat.Q_flow": Q + 1e3}, guess=op)
    dn = model.steady_state(params={"engine_heat.Q_flow": Q - 1e3}, guess=op)
    for out in ("sw_line.T", "engine.T"):
        fd = (up[out] - dn[out]) / 2e3
        assert sens.loc[out, "engine_heat.Q_flow"] == pytest.approx(fd, rel=1e-6)
    m_sw = -op["sea.port.m_flow"]
    cp = SeaWater(35.0).cp(op["sw_line.T"])
    assert sens.loc["sw_line.T", "engine_heat.Q_flow"] == pytest.approx(1 / (m_sw * cp), rel=1e-2)


def test_a_run_from_the_start_values_settles_at_the_steady_state():
    """The transient from the start values (all valves half open) reaches the steady state of
    a 25 % load in cold sea within 20 minutes (the slowest time constant, the engine's 1.5 m3
    of water over ~37 kg/s, is ~40 s; 1e-3 K is far below the start's 15 K offset)."""
    model = build_central_cooling(load=25.0, T_sea=278.15).build()
    op = model.steady_state()
    df = model.simulate(np.linspace(0.0, 1200.0, 5), variables=["engine.T", "lt_valve.T"])
    assert df["engine.T"].iloc[-1] == pytest.approx(op["engine.T"], abs=1e-3)
    assert df["lt_valve.T"].iloc[-1] == pytest.approx(op["lt_valve.T"], abs=1e-3)
