"""Engine layouts from a model folder: the 6-cylinder in-line and 12-cylinder V variants of
the 50DF (models/w6l50df, models/w12v50df) beside the W8L50DF.

The structural checks assemble nothing (seconds); the steady 75 % points are solved from a
cold start and run behind the slow marker (measured in the report: minutes each on the shared
2-core machine).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from seatwin.models.inline_engine import (
    build_engine,
    cycle_balances,
    layout_symmetry,
    read_engine_spec,
)
from seatwin.models.parameters import ParameterFileError

MODELS = Path(__file__).resolve().parents[1] / "models"
W6L = MODELS / "w6l50df"
W12V = MODELS / "w12v50df"


def test_v_engine_fires_at_the_bank_angle_and_the_rest_of_the_pair_interval():
    spec = read_engine_spec(W12V)
    assert spec.layout == "V" and spec.banks == [list(range(1, 7)), list(range(7, 13))]
    offsets = [math.degrees(spec.firing_offset(k)) for k in spec.firing_order]
    # six crank throws 120 deg apart; B fires 45 deg (the bank angle) after its A partner:
    # intervals alternate 45 and 75 deg and sum to the 720 deg cycle
    steps = np.diff([*offsets, 720.0])
    assert np.allclose(steps, [45.0, 75.0] * 6, atol=1e-12)
    assert spec.rated_power == pytest.approx(12 * 975e3)  # 975 kW per cylinder


def test_in_line_six_fires_at_equal_intervals():
    spec = read_engine_spec(W6L)
    offsets = sorted(math.degrees(spec.firing_offset(k)) for k in range(1, 7))
    assert np.allclose(offsets, [0, 120, 240, 360, 480, 600], atol=1e-12)  # 720 / 6


def test_symmetry_groups_per_bank():
    v = layout_symmetry(read_engine_spec(W12V))
    # one group per bank (a bank-level anomaly, e.g. bank B's turbine, keeps each bank's
    # cylinders copies of one another); unequal V intervals: the whole period is solved
    assert [g.representative for g in v] == ["unit1", "unit7"]
    assert [sorted(g.copies) for g in v] == [
        sorted(f"unit{k}" for k in range(2, 7)),
        sorted(f"unit{k}" for k in range(8, 13)),
    ]
    assert not any(g.shared_period for g in v)
    # shifts are whole numbers of the 240-interval grid (3 deg CA): the solver needs that
    period = read_engine_spec(W12V).period
    for g in v:
        for shift in g.copies.values():
            steps = shift / (period / 240)
            assert abs(steps - round(steps)) < 1e-9
    (six,) = layout_symmetry(read_engine_spec(W6L))
    assert six.shared_period and len(six.copies) == 5  # equal intervals: one firing interval


def test_v_engine_has_one_turbocharger_and_air_path_per_bank():
    s = build_engine(W12V)
    names = set(s.children)
    for part in ("filter", "comp", "cac", "rec", "exh", "turb", "wg", "shaft", "wgc", "catc"):
        assert {part, f"{part}_b"} <= names
    assert sum(n.startswith("unit") for n in names) == 12
    # bank B's cylinders breathe from bank B's receiver and exhaust into its manifold
    assert ("rec_b.port_2", "unit7.iv.port_b") in s.connections
    assert ("unit12.ev.port_b", "exh_b.port_6") in s.connections
    assert s.check() == [] and s.parameter_defaults == []


def test_v_firing_order_must_alternate_the_banks(tmp_path):
    text = (W12V / "engine.toml").read_text()
    bad = text.replace('["A1", "B1", "A5", "B5"', '["A1", "A5", "B1", "B5"')
    (tmp_path / "engine.toml").write_text(bad)
    with pytest.raises(ParameterFileError, match="must alternate the banks"):
        read_engine_spec(tmp_path)


def _steady(folder):
    from seatwin.models.engine_model import Engine

    engine = Engine(folder)
    assert engine.symmetry == layout_symmetry(engine.spec)  # one group per bank
    return engine, engine.steady(75.0, chord=False)


def _check_balances(b):
    # as for the W8L50DF (tests/test_engine.py): the mass balance closes to the Newton
    # tolerance (1e-7 relative), the energy balance below 1e-3 of the fuel energy (tighter
    # than its smallest term, the bearing losses), the crankshaft passes the pistons' work on
    assert abs(b["mass_balance_error"]) < 1e-7
    assert abs(b["energy_balance_error"]) < 1e-3
    assert b["turbocharger_losses"] / b["fuel_energy"] > 1e-3
    assert abs(b["crank_work_error"]) < 1e-6
    # brake thermal efficiency of a large four-stroke engine: 40-50 % (Heywood 1988 ch. 1)
    assert 0.40 < b["brake_power"] / b["fuel_energy"] < 0.50


@pytest.mark.slow
def test_w6l50df_steady_75_percent_balances():
    engine, pt = _steady(W6L)
    assert pt.outputs["brake_power"] == pytest.approx(0.75 * 5850.0, rel=1e-9)
    assert pt.outputs["speed_rpm"] == pytest.approx(514.0, rel=1e-4)  # the governor's set point
    _check_balances(engine.balances(pt))


@pytest.mark.slow
def test_w12v50df_steady_75_percent_balances_and_bank_symmetry():
    engine, pt = _steady(W12V)
    assert pt.outputs["brake_power"] == pytest.approx(0.75 * 11700.0, rel=1e-9)
    assert not engine.rotate_anomalies  # the rotation of one-cylinder anomalies is in line only
    b = cycle_balances(engine.system, pt.solution)
    _check_balances(b)
    # both banks are in the balance: the two charge-air coolers' heat (quadrature: round-off)
    coolers = pt.solution.mean(["cac.Q_flow", "cac_b.Q_flow"])
    assert b["charge_air_cooler_heat"] == pytest.approx(float(coolers.sum()), rel=1e-12)
    # identical banks, but not identical cycles: the banks fire 45 deg apart into one
    # crankshaft, the governor's rack follows the crank-speed ripple within the cycle and the
    # cylinders read it continuously (no sample-and-hold, docs/engine.md: FOC), so the two banks
    # take slightly different fuel per cycle and their turbochargers turn at slightly different
    # speeds (measured 0.43 %: 2030.6 against 2039.5 rad/s). Within 1 %, and the bank that burns
    # more fuel has the faster turbocharger
    mean = pt.solution.mean(["shaft.w", "shaft_b.w", "rec.p", "rec_b.p"])
    assert mean["shaft_b.w"] == pytest.approx(mean["shaft.w"], rel=1e-2)
    assert mean["rec_b.p"] == pytest.approx(mean["rec.p"], rel=1e-2)
    fuel = pt.solution.mean([f"unit{k}.cyl.fuel_burn_rate" for k in range(1, 13)]).to_numpy()
    more_a = fuel[:6].sum() > fuel[6:].sum()
    assert (mean["shaft.w"] > mean["shaft_b.w"]) == more_a
    # bank B reports its own turbocharger, receiver and exhaust (the outputs' definitions on
    # bank B's components: equal to the solution's means up to round-off), and the engine's air
    # flow is both compressors'
    out = pt.outputs
    assert out["TC_RPM_b"] == pytest.approx(mean["shaft_b.w"] * 30.0 / math.pi, rel=1e-12)
    assert out["CA_P_b"] == pytest.approx(mean["rec_b.p"] / 1e5, rel=1e-12)
    assert {"Exh_T_b", "Exh_T_after_turbine_b", "CA_T_b", "air_mass_flow_b"} <= set(out)
    flows = pt.solution.mean(["comp.port_a.m_flow", "comp_b.port_a.m_flow"])
    assert out["air_mass_flow"] == pytest.approx(float(flows.sum()), rel=1e-12)
    assert out["air_mass_flow_b"] == pytest.approx(float(flows["comp_b.port_a.m_flow"]), rel=1e-12)
    assert engine.output_units["CA_P_b"] == "bar"
    with pytest.raises(ValueError, match="default outputs"):
        engine.declare_output("TC_RPM_b", "mean(shaft_b.w)")
    # the exact sensitivity of the bank outputs to bank B's turbine flow capacity: a larger
    # turbine passes the exhaust at a lower expansion ratio, so bank B's turbocharger slows,
    # and more than bank A's (which feels it only through the shared crankshaft and fuel)
    d = engine.sensitivity(pt, ["turb_b.flow_scale"])
    d_b, d_a = d["TC_RPM_b"]["turb_b.flow_scale"], d["TC_RPM"]["turb_b.flow_scale"]
    assert d_b < 0.0
    assert abs(d_b) > abs(d_a)
