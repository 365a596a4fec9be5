"""Editing a system's graph before assembly, as discrepancy discovery does: replace, insert,
substitute, the cylinder's free ports and its replaceable sub-models.

Engine-level checks use the unassembled W8L50DF system (build_engine, no solve: about a second);
physics checks use one cylinder over one cycle or a small heat exchanger network, so the file
runs in seconds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from seatwin.assembly import System
from seatwin.assembly.errors import ConnectionError_
from seatwin.components.base import ModelDefinitionError
from seatwin.components.cylinder_physics import (
    ChenFlynn,
    Combustion,
    DoubleWiebe,
    Friction,
    SingleWiebe,
)
from seatwin.components.engine import CYCLE_ANGLE, CrankDrive, Crankshaft, Cylinder
from seatwin.components.fluid import Ambient, HeatExchanger, QuadraticLoss, Restriction
from seatwin.components.media import AirBurntGas, constant_property_medium
from seatwin.components.signals import Constant
from seatwin.components.thermal import FixedHeatFlow, HeatCapacitor
from seatwin.models.engine_model import W8L50DF
from seatwin.models.inline_engine import build_engine

GAS = AirBurntGas()
PERFECT = constant_property_medium(287.0, 1004.5)  # cv = 717.5 J/(kg K): u exact and linear
OMEGA = 2 * math.pi * 514 / 60  # [rad/s] 514 rev/min
CYCLE_TIME = CYCLE_ANGLE / OMEGA  # [s]


@pytest.fixture(scope="module")
def engine_system():
    # one unassembled engine for the module (building it takes seconds: the media's symbolic
    # enthalpy); each test edits its own cylinder unit, so the edits do not meet
    return build_engine(W8L50DF)


# ------------------------------------------------------------------------------ replace
def test_replace_repoints_the_subsystem_ports_exposed_from_the_replaced_cylinder(engine_system):
    s = engine_system
    old = s["unit1.cyl"]
    new = s.replace("unit1.cyl", Cylinder("cyl", bore=0.5, stroke=0.58))
    unit = s["unit1"]
    # CylinderUnit exposes the cylinder's flange and fuel input: both follow the replacement
    assert unit.ports["flange"] is new.flange and unit.ports["fuel"] is new.fuel_mass
    assert old.parent is None and new.parent is unit
    assert s.check() == []  # the edited engine still assembles


def test_replacement_gets_the_parameter_file_values_it_shares(engine_system):
    s = engine_system
    file_soc = s["unit6.cyl"]._parameters["soc"]
    offset = s["unit6.cyl"]._parameters["firing_offset"].value
    new = s.replace("unit6.cyl", Cylinder("cyl", soc=-0.3))
    # the parameter file's start of combustion and the layout's firing offset, not the
    # constructor's -0.3 rad and 0 rad
    assert new._parameters["soc"].value == file_soc.value
    assert new._parameters["soc"].provenance == file_soc.provenance
    assert new._parameters["firing_offset"].value == offset
    assert "carried" in s.edits[-1]


def test_carry_parameters_false_or_a_list_keeps_the_replacements_own_values(engine_system):
    s = engine_system
    file_soc = s["unit2.cyl"]._parameters["soc"].value
    file_T_wall = s["unit2.cyl"]._parameters["T_wall"].value
    new = s.replace("unit2.cyl", Cylinder("cyl", soc=-0.3, T_wall=500.0), carry_parameters=["soc"])
    assert new._parameters["soc"].value == file_soc
    assert new._parameters["T_wall"].value == 500.0 != file_T_wall
    mine = s.replace("unit4.cyl", Cylinder("cyl", soc=-0.3), carry_parameters=False)
    assert mine._parameters["soc"].value == -0.3
    assert "replacement's own values" in s.edits[-1]


def test_replacement_without_a_used_port_is_refused_and_nothing_changes(engine_system):
    s = engine_system
    old = s["unit7.cyl"]
    with pytest.raises(ConnectionError_, match=r"no port 'flange'.*exposed port unit7\.flange"):
        s.replace("unit7.cyl", HeatCapacitor("cyl"))
    assert s["unit7.cyl"] is old and s["unit7"].ports["flange"] is old.flange


def test_replace_names_a_missing_component(engine_system):
    with pytest.raises(ModelDefinitionError, match=r"no component 'unit3\.cly'.*'cyl'"):
        engine_system.replace("unit3.cly", Cylinder("cyl"))


def test_gas_exchange_is_replaced_as_a_valve_component(engine_system):
    # gas exchange is made of components joined by ports (docs/components.md): replacing one
    # cylinder's exhaust valve by one with another discharge-coefficient law (a flat Cd = 0.6
    # over L/d) keeps the parameter file's valve timing and lash and every connection
    from seatwin.components.engine import Valve

    s = engine_system
    old = s["unit8.ev"]
    timing = {k: old._parameters[k].value for k in ("opening", "closing", "lash", "diameter")}
    flat = ((0.0, 0.3), (0.6, 0.6))
    new = s.replace("unit8.ev", Valve("ev", diameter=0.1, lash=0.0, cd_table=flat))
    assert {k: new._parameters[k].value for k in timing} == timing  # the file's, carried
    assert new.parent is s["unit8"] and old.parent is None
    assert s.check() == []  # cylinder, manifold and crank-angle signal connected to the new one


# ------------------------------------------------------------------------------ sub-models
def test_combustion_sub_model_is_replaced_by_its_slot_name(engine_system):
    s = engine_system
    soc = s["unit5.cyl"]._parameters["soc"].value
    s.replace("unit5.cyl.combustion", DoubleWiebe(premixed_fraction=0.2))
    cyl = s["unit5.cyl"]
    assert isinstance(cyl.combustion, DoubleWiebe)
    assert cyl._parameters["premixed_fraction"].value == 0.2  # the new sub-model's value
    assert cyl._parameters["soc"].value == soc  # the parameter file's, carried
    assert "duration" not in cyl._parameters  # single-Wiebe parameters gone with it
    assert s["unit5"].ports["flange"] is cyl.flange
    assert s.check() == []


def test_crankshaft_friction_is_a_replaceable_sub_model():
    class ConstantFmep(Friction):
        """FMEP = fmep_0 [Pa], independent of load and speed."""

        fmep_0: float = 1.5e5

        def fmep(self, crank, p_max, c_m):
            return crank.parameter("fmep_0", self.fmep_0, "Pa", "constant FMEP", "[0, inf)")

    s = System("rig")
    crank = s.add(Crankshaft("crank", J=100.0, w_start=OMEGA, load_torque=0.0))
    s.replace("crank.friction", ConstantFmep(fmep_0=2.0e5))
    crank = s["crank"]
    assert isinstance(crank.friction, ConstantFmep) and "fmep_A" not in crank._parameters
    op = s.build().initialize()
    # the friction output is the sub-model's constant (an algebraic identity: round-off)
    assert op["crank.fmep"] == pytest.approx(2.0e5, rel=1e-12)


def test_a_user_combustion_model_burns_all_the_fuel_in_a_closed_cylinder():
    class Linear(Combustion):
        """x_b rises linearly from soc over duration (a test combustion law)."""

        soc: float = -5.0 * math.pi / 180
        duration: float = 40.0 * math.pi / 180

        def burn(self, cyl, gas):
            import casadi as ca
            from seatwin.components.engine_functions import event_angle

            soc = cyl.parameter("soc", self.soc, "rad", "start of combustion")
            D = cyl.parameter("duration", self.duration, "rad", "duration", "(0, 3.14]")
            psi = event_angle(gas.theta, soc, D)
            inside = ca.logic_and(psi > 0, psi < D)
            return ca.fmin(ca.fmax(psi / D, 0), 1), ca.if_else(inside, 1 / D, 0)

    m_f = 3.0e-3  # [kg] fuel per cycle
    s = System("closed")
    drive = s.add(CrankDrive("drive", w=OMEGA, phi_start=-math.pi))
    cyl = s.add(Cylinder("cyl", combustion=Linear(), energy_accounting=True, p_start=3e5,
                         T_start=330.0, heat_transfer_multiplier=0.0))  # fmt: skip
    fuel = s.add(Constant("fuel", m_f, "kg"))
    s.connect(drive.flange, cyl.flange)
    s.connect(fuel.y, cyl.fuel_mass)
    df = s.build().simulate(np.linspace(0, CYCLE_TIME, 361), variables=["cyl.E_fuel"], rtol=1e-9,
                            atol=1e-10)  # fmt: skip
    # all the fuel's energy released once per cycle (integration tolerance 1e-9 on a ramp with
    # two kinks, which the step control resolves to about 1e-7)
    assert df["cyl.E_fuel"].iloc[-1] == pytest.approx(m_f * 42.7e6, rel=1e-6)


def test_sub_model_options_given_to_the_cylinder_and_the_sub_model_are_refused():
    with pytest.raises(TypeError, match="give the combustion options"):
        Cylinder("cyl", combustion=SingleWiebe(), soc=-0.1)
    with pytest.raises(TypeError, match=r"\['premixed_fraction'\] are not options of a single"):
        Cylinder("cyl", premixed_fraction=0.2)
    with pytest.raises(TypeError, match="must be a Combustion"):
        Cylinder("cyl", combustion=ChenFlynn())


# ------------------------------------------------------------------------------ insert
def test_insert_into_a_connection_inside_a_unit_adds_the_component_to_that_unit(engine_system):
    s = engine_system
    unit = s["unit8"]
    loss = QuadraticLoss("exhaust_port_loss", GAS, dp_nominal=2e3, m_flow_nominal=2.0)
    s.insert(loss, between=(unit["cyl"].exhaust, unit["ev"].port_a))
    assert loss.parent is unit  # per-cylinder physics stays inside unit<k>
    assert ("cyl.exhaust", "exhaust_port_loss.port_a") in unit.connections
    assert ("exhaust_port_loss.port_b", "ev.port_a") in unit.connections
    assert s.check() == []


# ------------------------------------------------------------------------------ substitute
def _cooler(fouling: float | None, UA: float):
    """Hot air through a cooler with a fixed coolant, between two pressure boundaries."""
    s = System("cooler")
    hot = s.add(Ambient("hot", GAS, p=1.2e5, T=450.0))
    cac = s.add(HeatExchanger("cac", GAS, None, UA_nominal=UA, m_flow_nominal=1.0,
                              dp_nominal=2e4, rho_nominal=1.0, T_coolant_in=300.0,
                              C_coolant=5e3, T_start=350.0))  # fmt: skip
    sink = s.add(Ambient("sink", GAS, p=1.0e5, T=300.0))
    s.connect(hot.port, cac.port_a)
    s.connect(cac.port_b, sink.port)
    if fouling is not None:
        Rf = cac.parameter("fouling_resistance", fouling, "K/W", "fouling", "[0, inf)")
        UA_ = cac["UA_nominal"]
        cac.substitute(UA_, UA_ / (1.0 + Rf * UA_), "fouling resistance in series")
    return s.build()


def test_substituted_fouling_resistance_equals_the_reduced_conductance():
    UA, Rf = 2000.0, 2.0e-4  # [W/K], [K/W]: 1/UA' = 1/UA + Rf, UA' = 2000 / 1.4
    fouled = _cooler(Rf, UA).steady_state()
    reduced = _cooler(None, UA / (1.0 + Rf * UA)).steady_state()
    clean = _cooler(0.0, UA).steady_state()
    # the same equations with the conductance in series: equal to the Newton tolerance
    assert fouled["cac.Q_flow"] == pytest.approx(reduced["cac.Q_flow"], rel=1e-8)
    # fouling lowers the heat flow (the paper's direction: a fouled cooler cools less)
    assert fouled["cac.Q_flow"] < clean["cac.Q_flow"]
    assert fouled.model.param_names.count("cac.fouling_resistance") == 1


def test_substitute_refuses_foreign_symbols_and_states():
    s = System("s")
    a = s.add(HeatCapacitor("a", C=10.0))
    b = s.add(HeatCapacitor("b", C=10.0))
    with pytest.raises(ModelDefinitionError, match="not symbols of component 'a'"):
        a.substitute("C", a["C"] * b["C"])
    with pytest.raises(ModelDefinitionError, match="state 'T' cannot be substituted"):
        a.substitute("T", 2 * a["T"])
    with pytest.raises(ModelDefinitionError, match="not a parameter, variable or port variable"):
        a.substitute("CC", 1.0)


# ------------------------------------------------------------------------------ free ports
def _closed_cylinder(medium, leak_area=None, heat_flow=None):
    s = System("closed")
    drive = s.add(CrankDrive("drive", w=OMEGA, phi_start=-math.pi))
    cyl = s.add(Cylinder("cyl", medium=medium, bore=0.5, stroke=0.58, compression_ratio=12.0,
                         heat_transfer_multiplier=0.0, energy_accounting=True, p_start=3e5,
                         T_start=330.0))  # fmt: skip
    fuel = s.add(Constant("fuel", 0.0, "kg"))
    s.connect(drive.flange, cyl.flange)
    s.connect(fuel.y, cyl.fuel_mass)
    if leak_area is not None:
        orifice = s.add(Restriction("orifice", medium, Cd=0.7, A=leak_area, T_start=400.0))
        crankcase = s.add(Ambient("crankcase", medium, p=1.0e5, T=330.0))
        s.connect(cyl.leak, orifice.port_a)
        s.connect(orifice.port_b, crankcase.port)
    if heat_flow is not None:
        q = s.add(FixedHeatFlow("q", Q_flow=heat_flow))
        s.connect(q.port, cyl.heat_port)
    return s.build()


def test_leak_port_carries_the_orifice_flow_in_the_cylinder_mass_balance():
    model = _closed_cylinder(GAS, leak_area=2e-5)
    names = ["cyl.m", "cyl.M_leak", "cyl.p", "orifice.m_flow"]
    df = model.simulate(np.linspace(0, CYCLE_TIME, 361), variables=names, rtol=1e-9, atol=1e-12)
    lost = df["cyl.m"].iloc[0] - df["cyl.m"].iloc[-1]
    assert lost > 0  # gas leaves the cylinder into the crankcase over the cycle
    # mass balance: what the cylinder lost is what went out through its leak port
    # (integration tolerance 1e-9 relative on masses of about 0.3 kg)
    assert -df["cyl.M_leak"].iloc[-1] == pytest.approx(lost, rel=1e-6)
    tight = _closed_cylinder(GAS).simulate([0, CYCLE_TIME / 2], variables=["cyl.p"])
    # a leaking cylinder compresses less: lower pressure at firing TDC (half a cycle)
    assert df["cyl.p"].iloc[180] < tight["cyl.p"].iloc[-1]


def test_a_joined_leak_adds_only_the_orifice_unknowns_not_stream_mixing():
    bare = _closed_cylinder(GAS)
    leaky = _closed_cylinder(GAS, leak_area=2e-5)
    # the orifice between two free ports adds its own two upstream temperatures and nothing
    # else (measured: 0 -> 2), while the three-way mixing of a third member on a valve
    # connection grew the engine's algebraic unknowns from 23 to 95
    assert leaky.n_unknowns - bare.n_unknowns <= 2


def test_heat_port_heat_enters_the_gas_energy_balance():
    Q = 2.0e5  # [W] heat into the gas (a test value: about a tenth of the fuel power at 75 %)
    model = _closed_cylinder(PERFECT, heat_flow=Q)
    df = model.simulate(np.linspace(0, CYCLE_TIME, 361), variables=["cyl.T", "cyl.m", "cyl.W_ind"],
                        rtol=1e-10, atol=1e-10)  # fmt: skip
    cv = 1004.5 - 287.0
    dU = df["cyl.m"].iloc[0] * cv * (df["cyl.T"].iloc[-1] - df["cyl.T"].iloc[0])
    # first law over a closed cycle with constant cv: m cv dT = Q t - W (integration tolerance)
    assert dU == pytest.approx(Q * CYCLE_TIME - df["cyl.W_ind"].iloc[-1], rel=1e-6)


# ------------------------------------------------------------------------------ the hypotheses
def _every_hypothesis(eng):
    """The hypothesis kinds of docs/core.md §2a at their no-effect values, on one engine."""
    from seatwin.components.fluid import Volume  # noqa: F401 (the spare port's owner type)
    from seatwin.components.sensors import Sensor
    from seatwin.components.thermal import FixedTemperature, ThermalConductor

    n = eng.spec.cylinders
    loss = eng.add(ThermalConductor("exh_heat_loss", G=0.0))
    room = eng.add(FixedTemperature("engine_room", T=318.0))
    eng.connect(eng["exh"].heat_port, loss.port_a)
    eng.connect(loss.port_b, room.port)
    for k in range(1, n + 1):  # per cylinder, inside each unit: the units stay copies
        unit = eng[f"unit{k}"]
        g = unit.add(ThermalConductor("extra_wall_loss", G=0.0))
        jacket = unit.add(FixedTemperature("jacket", T=360.0))
        unit.connect(unit["cyl"].heat_port, g.port_a)
        unit.connect(g.port_b, jacket.port)
        blowby = unit.add(Restriction("blowby", GAS, Cd=0.7, A=0.0, T_start=700.0))
        crankcase = unit.add(Ambient("crankcase", GAS, p=1.0e5, T=330.0))
        unit.connect(unit["cyl"].leak, blowby.port_a)
        unit.connect(blowby.port_b, crankcase.port)
    cac = eng["cac"]
    Rf = cac.parameter("fouling_resistance", 0.0, "K/W", "fouling resistance", "[0, inf)")
    UA = cac["UA_nominal"]
    cac.substitute(UA, UA / (1.0 + Rf * UA))
    eng.insert(
        QuadraticLoss("filter_fouling", GAS, dp_nominal=0.0, m_flow_nominal=15.0,
                      rho_nominal=1.17),
        between=(eng["filter"].port_b, eng["comp"].port_a),
    )  # fmt: skip
    leak = eng.add(Restriction("exh_leak", GAS, Cd=0.7, A=0.0, T_start=700.0))
    room_air = eng.add(Ambient("room_air", GAS, p=1.0e5, T=318.0))
    eng.connect(eng["exh"][f"port_{n + 3}"], leak.port_a)
    eng.connect(leak.port_b, room_air.port)
    turb = eng["turb"]
    d_eta = turb.parameter("efficiency_loss", 0.0, "1", "relative efficiency loss", "[0, 0.5]")
    turb.substitute("eff_scale", turb["eff_scale"] * (1.0 - d_eta))
    vic = eng["vic"]
    du = vic.parameter("schedule_shift", 0.0, "kg", "shift of the schedule's input points")
    vic.substitute("u_low", vic["u_low"] + du)
    vic.substitute("u_high", vic["u_high"] + du)
    sensor = eng.insert(
        Sensor("pca_error", tau=0.5, unit="Pa", x_start=3e5),
        between=(eng["pca"].p, eng["wgc"].u_m),
        ports=("u", "y"),
    )
    gain = sensor.parameter("gain", 1.0, "1", "sensor gain", "(0, inf)")
    sensor.substitute(sensor.u.u, gain * sensor.u.u)
    return eng


@pytest.mark.slow
def test_every_hypothesis_at_its_no_effect_value_keeps_the_engine_and_its_symmetry():
    from seatwin.models.engine_model import Engine

    plain = Engine()
    base = plain.steady(75.0, chord=False)
    edited = Engine(system=_every_hypothesis(build_engine(W8L50DF)), parent=plain)
    pt = edited.steady(75.0, chord=False)
    # the per-cylinder hypotheses sit inside the units: the cylinders are still solved once
    # (the solution's key holds the active copies: all seven of the first cylinder)
    assert len(pt.solution.key[4]) == len(base.solution.key[4]) == 7
    b = edited.balances(pt)
    assert abs(b["mass_balance_error"]) < 1e-7  # as tests/test_engine.py (Newton tolerance)
    assert abs(b["energy_balance_error"]) < 1e-3
    for k in ("TC_RPM", "Exh_T", "Pmax", "CA_P", "CA_T", "FOC", "air_mass_flow"):
        # zero conductances, areas, losses and shifts leave the equations' values as they
        # were; the one hypothesis that is not exactly neutral is the lagged sensor: it passes
        # the receiver pressure's cycle mean unchanged (first-order lag of a periodic signal)
        # but delays the ripple the waste-gate controller sees (measured 1.1e-6 on TC_RPM): 1e-5
        assert pt.outputs[k] == pytest.approx(base.outputs[k], rel=1e-5), k
    # and the hypotheses act: a fouled cooler leaves the charge air warmer
    fouled = edited.steady(75.0, overrides={"cac.fouling_resistance": 1e-5}, guess=pt)
    assert fouled.outputs["CA_T"] > pt.outputs["CA_T"]
