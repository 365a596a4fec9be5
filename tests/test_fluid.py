"""Physics tests of the fluid components (seatwin.components.fluid) and the chain model.

Each tolerance has its reason next to it. "Round-off" tolerances are for algebraic identities;
"solver" tolerances follow from the Newton tolerance (abstol 1e-10 on residuals) or from the
integrator tolerances passed to simulate.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import brentq
from seatwin.assembly import System
from seatwin.components.base import ModelDefinitionError
from seatwin.components.fluid import (
    Ambient,
    ConstantPropertyLiquid,
    FluidMassFlowSensor,
    FluidTemperatureSensor,
    HeatExchanger,
    MassFlowSource,
    Pipe,
    QuadraticLoss,
    Restriction,
    Volume,
    counterflow_effectiveness,
    counterflow_heat_rate,
    critical_pressure_ratio,
    nozzle_mass_flow,
)
from seatwin.components.media import AirBurntGas, constant_property_medium
from seatwin.components.signals import Constant
from seatwin.components.thermal import HeatCapacitor, ThermalConductor
from seatwin.models.chain import build_chain

R_AIR, CP_AIR = 287.05, 1005.0
COLD_AIR = constant_property_medium(R_AIR, CP_AIR)
AIR = AirBurntGas()
WATER = ConstantPropertyLiquid(4185.0, 983.0)


def choked_flow(Cd, A, p0, T0, R, g):
    """Analytic choked mass flow Cd A p0 sqrt(g / (R T0)) (2 / (g + 1))^((g + 1) / (2 (g - 1)))."""
    return (
        Cd * A * p0 * np.sqrt(g / (R * T0)) * (2.0 / (g + 1.0)) ** ((g + 1.0) / (2.0 * (g - 1.0)))
    )


# ------------------------------------------------------------------------------- nozzle function
def test_nozzle_choked_equals_analytic_value():
    g = CP_AIR / (CP_AIR - R_AIR)
    for p_down in (1e5, 2e5, 0.5 * critical_pressure_ratio(g) * 4e5):
        m = nozzle_mass_flow(4e5, 500.0, p_down, 300.0, 0.7 * 2e-4, R_AIR, g)
        # algebraic identity of the choked branch: round-off only
        assert m == pytest.approx(choked_flow(0.7, 2e-4, 4e5, 500.0, R_AIR, g), rel=1e-12)


def test_nozzle_subcritical_matches_heywood_c8_and_is_antisymmetric():
    g, R = 1.38, 290.0
    p0, T0, pT = 1.5e5, 400.0, 1.2e5
    r = pT / p0
    heywood = (
        1e-4 * p0 / np.sqrt(R * T0) * r ** (1 / g)
        * np.sqrt(2 * g / (g - 1) * (1 - r ** ((g - 1) / g)))
    )  # fmt: skip
    # same formula rearranged (r^(1/g) sqrt(1 - r^((g-1)/g)) = sqrt(r^(2/g) - r^((g+1)/g))):
    # round-off only
    assert nozzle_mass_flow(p0, T0, pT, 300.0, 1e-4, R, g) == pytest.approx(heywood, rel=1e-12)
    # reverse flow takes the state of side b: exact mirror image
    assert nozzle_mass_flow(pT, 300.0, p0, T0, 1e-4, R, g) == pytest.approx(-heywood, rel=1e-12)


def test_nozzle_flow_reversal_is_smooth():
    """Value and derivative continuous through dp = 0 and at |dp| = dp_linear, zero at dp = 0."""
    x = ca.SX.sym("x", 4)  # p_a, T_a, p_b, T_b
    m = nozzle_mass_flow(x[0], x[1], x[2], x[3], 1e-4, R_AIR, 1.4, 100.0)
    f = ca.Function("f", [x], [m, ca.jacobian(m, x)])

    def at(dp, p_m=1e5, T_a=300.0, T_b=420.0):
        v, J = f([p_m + dp / 2, T_a, p_m - dp / 2, T_b])
        return float(v), np.asarray(J).ravel()

    v0, J0 = at(0.0)
    assert v0 == 0.0  # exactly zero flow at zero pressure difference (by construction)
    assert J0[0] > 0 and J0[2] < 0  # finite, positive conductance at dp = 0
    for dp in (0.0, 100.0, -100.0):
        (vl, Jl), (vr, Jr) = at(dp - 1e-6), at(dp + 1e-6)
        scale = np.abs(Jl).max()
        # C1: a jump in the derivative would show at O(1) relative; across 2e-6 Pa the smooth
        # change of the gradient is ~1e-8 relative (second derivative ~ slope / dp_linear)
        assert np.abs(Jl - Jr).max() < 1e-6 * scale
        # value continuous: the change over 2e-6 Pa is slope * 2e-6
        assert abs(vr - vl) < 1.01 * 2e-6 * abs(Jl[0] - Jl[2]) / 2 + 1e-18
    # strictly increasing in dp through the whole reversal region (different temperatures)
    dps = np.linspace(-300.0, 300.0, 601)
    ms = nozzle_mass_flow(1e5 + dps / 2, 300.0, 1e5 - dps / 2, 420.0, 1e-4, R_AIR, 1.4, 100.0)
    assert np.all(np.diff(ms) > 0)
    # AD derivative equals a central finite difference inside the laminar region: truncation
    # error of a 1e-3 Pa step is ~(1e-3/100)^2 relative, round-off ~1e-16 * m / 1e-3
    h = 1e-3
    fd = (at(30.0 + h)[0] - at(30.0 - h)[0]) / (2 * h)
    ad = (at(30.0)[1][0] - at(30.0)[1][2]) / 2
    assert fd == pytest.approx(ad, rel=1e-7)


def test_nozzle_works_on_numpy_arrays_and_floats():
    p_b = np.array([1e5, 1.99e5, 2e5, 2.01e5, 3e5])
    m = nozzle_mass_flow(2e5, 300.0, p_b, 300.0, 1e-4, R_AIR, 1.4)
    assert isinstance(m, np.ndarray) and m.shape == (5,)
    assert m[2] == 0.0 and m[0] > m[1] > 0 > m[3] > m[4]
    assert isinstance(nozzle_mass_flow(2e5, 300.0, 1e5, 300.0, 1e-4, R_AIR, 1.4), float)


# ------------------------------------------------------------------------------- restriction
def _orifice_system(medium, p_a, T_a, p_b, T_b, Cd=0.8, A=1e-4):
    s = System("orifice_test")
    a = s.add(Ambient("a", medium, p=p_a, T=T_a))
    b = s.add(Ambient("b", medium, p=p_b, T=T_b))
    r = s.add(Restriction("r", medium, Cd=Cd, A=A, T_start=T_a))
    s.connect(a.port, r.port_a)
    s.connect(r.port_b, b.port)
    return s.build()


@pytest.mark.parametrize("medium", [COLD_AIR, AIR], ids=["constant_cp", "AirBurntGas"])
def test_choked_restriction_equals_analytic_value(medium):
    model = _orifice_system(medium, 5e5, 450.0, 1e5, 300.0)
    op = model.steady_state()
    g = float(medium.gamma(450.0))
    R = float(medium.R(0.0))
    # algebraic identity: the restriction evaluates exactly this formula at the upstream state
    # (T_a from h(T_a) = h(450 K) by Newton to ~1e-13 relative), so round-off only
    assert op["r.m_flow"] == pytest.approx(choked_flow(0.8, 1e-4, 5e5, 450.0, R, g), rel=1e-9)
    # isenthalpic: gas leaves at b with the enthalpy of a (alias equations, exact)
    assert op["r.port_b.h_outflow"] == pytest.approx(float(medium.h(450.0)), rel=1e-12)


def test_restriction_reverse_flow_and_opening_signal():
    fwd = _orifice_system(COLD_AIR, 1.2e5, 300.0, 1.0e5, 300.0).steady_state()
    rev = _orifice_system(COLD_AIR, 1.0e5, 300.0, 1.2e5, 300.0).steady_state()
    # same upstream state and pressure ratio, mirrored: exact antisymmetry up to round-off
    assert rev["r.m_flow"] == pytest.approx(-fwd["r.m_flow"], rel=1e-12)
    s = System("throttle")
    a = s.add(Ambient("a", COLD_AIR, p=1.2e5, T=300.0))
    b = s.add(Ambient("b", COLD_AIR, p=1.0e5, T=300.0))
    r = s.add(Restriction("r", COLD_AIR, Cd=0.8, A=2e-4, use_opening_in=True, T_start=300.0))
    k = s.add(Constant("opening", k=0.5))
    s.connect(a.port, r.port_a)
    s.connect(r.port_b, b.port)
    s.connect(k.y, r.opening)
    # half of twice the area is the same effective area: identical formula, round-off only
    assert s.build().steady_state()["r.m_flow"] == pytest.approx(fwd["r.m_flow"], rel=1e-12)


# ------------------------------------------------------------------------------- quadratic loss
@pytest.mark.parametrize("medium", [AIR, WATER], ids=["gas", "liquid"])
def test_quadratic_loss_reproduces_nominal_point(medium):
    p_a, T = 1.1e5, 310.0
    rho = p_a / (float(medium.R(0.0)) * T) if medium is AIR else medium.rho
    s = System("loss")
    a = s.add(Ambient("a", medium, p=p_a, T=T))
    b = s.add(Ambient("b", medium, p=p_a - 2500.0, T=T))
    loss = s.add(
        QuadraticLoss("filter", medium, dp_nominal=2500.0, m_flow_nominal=0.8, rho_nominal=rho)
    )
    s.connect(a.port, loss.port_a)
    s.connect(loss.port_b, b.port)
    model = s.build()
    op = model.steady_state()
    # k is scaled so that the regularised law passes exactly through the nominal point and the
    # direction weight is 1 to double precision at m = 100 m_small: Newton tolerance only
    assert op["filter.m_flow"] == pytest.approx(0.8, rel=1e-9)
    # quadratic law: a quarter of the pressure drop gives half the flow (same upstream density);
    # the regularisation changes this by 0.5 (m_small/m)^2 = 2e-4 relative at m = 0.4
    op2 = model.steady_state(params={"b.p": p_a - 625.0})
    assert op2["filter.m_flow"] == pytest.approx(0.4, rel=3e-4)
    # reversed pressure difference: flow reverses (with the density of side b)
    op3 = model.steady_state(params={"b.p": p_a + 2500.0}, guess=op)
    assert op3["filter.m_flow"] < 0


# ------------------------------------------------------------------------------- heat exchanger
def test_counterflow_effectiveness_limits_and_textbook_formula():
    def textbook(ntu, cr):
        e = np.exp(-ntu * (1 - cr))
        return (1 - e) / (1 - cr * e)

    for ntu in (0.1, 1.0, 3.0, 10.0):
        for cr in (0.0, 0.25, 0.5, 0.9):
            # same formula rearranged: round-off only
            assert counterflow_effectiveness(ntu, cr) == pytest.approx(textbook(ntu, cr), 1e-12)
        # Cr = 1 (balanced exchanger): eps = NTU / (1 + NTU), no 0/0
        assert counterflow_effectiveness(ntu, 1.0) == pytest.approx(ntu / (1 + ntu), rel=1e-14)
        # Cr = 0: eps = 1 - exp(-NTU)
        assert counterflow_effectiveness(ntu, 0.0) == pytest.approx(-np.expm1(-ntu), rel=1e-14)
        # continuity at Cr -> 1 (series branch of phi): change is O(NTU^2 (1 - Cr)) at most
        near = counterflow_effectiveness(ntu, 1.0 - 1e-7)
        assert near == pytest.approx(ntu / (1 + ntu), rel=1e-5)
    # NTU -> 0: eps -> NTU (first order; relative error NTU (1 + Cr) / 2 = 7.5e-9)
    assert counterflow_effectiveness(1e-8, 0.5) == pytest.approx(1e-8, rel=1e-7)
    # NTU -> infinity: eps -> 1 for Cr < 1 (exp(-50 * 0.5) ~ 1e-11), and NTU / (1+NTU) for Cr = 1
    assert counterflow_effectiveness(50.0, 0.5) == pytest.approx(1.0, rel=1e-10)
    assert counterflow_effectiveness(1e6, 1.0) == pytest.approx(1.0, rel=2e-6)
    # the heat rate is symmetric in the two streams (counter-flow): round-off only
    assert counterflow_heat_rate(800.0, 500.0, 2000.0) == pytest.approx(
        counterflow_heat_rate(800.0, 2000.0, 500.0), rel=1e-14
    )
    # and smooth where C_1 = C_2 (fmax/fmin switch): derivative from both sides agrees
    c = ca.SX.sym("c", 2)
    j = ca.Function("j", [c], [ca.jacobian(counterflow_heat_rate(800.0, c[0], c[1]), c)])
    jl = np.asarray(j([1000.0 - 1e-6, 1000.0])).ravel()
    jr = np.asarray(j([1000.0 + 1e-6, 1000.0])).ravel()
    assert np.allclose(jl, jr, rtol=1e-6)  # 2e-6 W/K apart: the gradient changes ~1e-9


def _cooler_system(coolant_ports=True):
    s = System("cooler")
    gas_in = s.add(MassFlowSource("gas_in", AIR, m_flow=1.2, T=450.0))
    gas_out = s.add(Ambient("gas_out", AIR, p=2.5e5, T=300.0))
    kw = dict(UA_nominal=3000.0, m_flow_nominal=1.2, UA_exponent=0.7, dp_nominal=3e3)
    if coolant_ports:
        hx = s.add(HeatExchanger("cac", AIR, WATER, rho_nominal=2.5, **kw))
        cw_in = s.add(MassFlowSource("cw_in", WATER, m_flow=2.0, T=305.0))
        cw_out = s.add(Ambient("cw_out", WATER, p=2e5, T=305.0))
        s.connect(cw_in.port, hx.coolant_a)
        s.connect(hx.coolant_b, cw_out.port)
    else:
        hx = s.add(HeatExchanger("cac", AIR, None, T_coolant_in=305.0, C_coolant=8370.0, **kw))
    s.connect(gas_in.port, hx.port_a)
    s.connect(hx.port_b, gas_out.port)
    return s.build()


def test_cooler_energy_balance_between_streams():
    op = _cooler_system().steady_state()
    q_gas = 1.2 * (float(AIR.h(450.0)) - op["cac.port_b.h_outflow"])
    q_water = 2.0 * (op["cac.coolant_b.h_outflow"] - float(WATER.h(305.0)))
    # each stream's enthalpy change is Q / sqrt(m^2 + m_small^2) per kg: the balance holds to
    # 0.5 (m_small / m)^2 = 3.5e-11 relative (m_small = 1e-5 kg/s), plus Newton tolerance
    assert q_gas == pytest.approx(q_water, rel=1e-9)
    assert q_gas == pytest.approx(op["cac.Q_flow"], rel=1e-9)
    # effectiveness-NTU: Q = eps C_min (T_gas,in - T_water,in) with C_min the gas side
    c_gas = 1.2 * float(AIR.cp(450.0))
    c_w = 2.0 * WATER.cp_value
    eps = counterflow_effectiveness(3000.0 / c_gas, c_gas / c_w)
    # same formula, capacity rates regularised by (m_small/m)^2 ~ 1e-11: solver tolerance
    assert op["cac.Q_flow"] == pytest.approx(eps * c_gas * 145.0, rel=1e-9)
    assert op["cac.effectiveness"] == pytest.approx(eps, rel=1e-9)
    # pressure loss on each side follows the quadratic law at the inlet density
    rho_in = op["cac.port_a.p"] / (float(AIR.R()) * 450.0)
    assert op["cac.port_a.p"] - 2.5e5 == pytest.approx(3e3 * 2.5 / rho_in, rel=1e-9)
    # coolant (liquid, constant density): the regularised law k m sqrt(m^2 + m_small^2),
    # m_small = 0.01 kg/s, scaled through the nominal point 1e4 Pa at 1 kg/s; Newton tolerance
    dp_c = 1e4 * 2.0 * np.sqrt(4.0 + 1e-4) / np.sqrt(1.0 + 1e-4)
    assert op["cac.coolant_a.p"] - 2e5 == pytest.approx(dp_c, rel=1e-9)


def test_cooler_with_given_coolant_inlet():
    a = _cooler_system(coolant_ports=True).steady_state()
    b = _cooler_system(coolant_ports=False).steady_state()
    # the coolant side given by its inlet temperature and capacity rate 2 kg/s * 4185 J/(kg K)
    # is the same exchanger: only the (m_small/m)^2 regularisation of C_2 differs (~1e-11)
    assert b["cac.Q_flow"] == pytest.approx(a["cac.Q_flow"], rel=1e-9)
    assert b["cac.T_coolant_out"] == pytest.approx(305.0 + b["cac.Q_flow"] / 8370.0, rel=1e-12)


def test_cooler_coolant_fraction_scales_the_capacity_rate():
    # a thermostatic valve sending 30 % of the LT water through the cooler is the same exchanger
    # with C_2 = 0.3 C_coolant (effectiveness-NTU, Incropera & DeWitt sec. 11.4)
    def cooler(fraction_input, C):
        s = System("cooler")
        gas_in = s.add(MassFlowSource("gas_in", AIR, m_flow=1.2, T=450.0))
        gas_out = s.add(Ambient("gas_out", AIR, p=2.5e5, T=300.0))
        hx = s.add(
            HeatExchanger(
                "cac",
                AIR,
                None,
                UA_nominal=3000.0,
                m_flow_nominal=1.2,
                T_coolant_in=305.0,
                C_coolant=C,
                coolant_fraction_input=fraction_input,
            )
        )
        if fraction_input:
            share = s.add(Constant("share", 0.3))
            s.connect(share.y, hx.coolant_fraction)
        s.connect(gas_in.port, hx.port_a)
        s.connect(hx.port_b, gas_out.port)
        return s.build().steady_state()

    a = cooler(True, 8370.0)
    b = cooler(False, 0.3 * 8370.0)
    assert a["cac.Q_flow"] == pytest.approx(b["cac.Q_flow"], rel=1e-12)  # same equations
    c_gas = 1.2 * float(AIR.cp(450.0))
    c_w = 0.3 * 8370.0
    c_min, c_max = min(c_gas, c_w), max(c_gas, c_w)
    eps = counterflow_effectiveness(3000.0 / c_min, c_min / c_max)
    assert a["cac.Q_flow"] == pytest.approx(eps * c_min * 145.0, rel=1e-9)  # regularisation 1e-11
    with pytest.raises(ModelDefinitionError, match="coolant_fraction_input"):
        HeatExchanger("cac", AIR, WATER, coolant_fraction_input=True)


def test_temperature_sensor_reads_the_volume_temperature():
    # a sensor on a mixing volume's spare port reads the volume's temperature (h(T) inverted)
    # and takes no flow, so the volume's steady state is unchanged
    s = System("sensed")
    src = s.add(MassFlowSource("src", AIR, m_flow=1.0, T=420.0, xb=0.2))
    v = s.add(Volume("v", AIR, V=0.1, p_start=1.5e5, T_start=400.0, xb_start=0.2, n_ports=3))
    r = s.add(Restriction("r", AIR, Cd=0.8, A=5e-3, T_start=400.0))
    out = s.add(Ambient("out", AIR, p=1e5))
    ts = s.add(FluidTemperatureSensor("ts", AIR, T_start=350.0))
    s.connect(src.port, v.port_1)
    s.connect(v.port_2, r.port_a)
    s.connect(r.port_b, out.port)
    s.connect(v.port_3, ts.port)
    op = s.build().steady_state()
    # adiabatic volume fed at 420 K: it holds 420 K; Newton tolerance on h(T) = h_in
    assert op["ts.T.y"] == pytest.approx(420.0, rel=1e-10)
    assert op["ts.T.y"] == pytest.approx(op["v.T"], rel=1e-10)
    assert op["ts.port.m_flow"] == 0.0


def test_mass_flow_sensor_in_line_reads_the_flow_and_changes_nothing():
    # an ideal in-line sensor between a volume and its outlet orifice: it reads the orifice's
    # flow, and the system solves to the same state as without it (no drop, no storage)
    def line(with_sensor):
        s = System("metered")
        src = s.add(MassFlowSource("src", AIR, m_flow=0.6, T=420.0, xb=0.2))
        v = s.add(Volume("v", AIR, V=0.1, p_start=1.5e5, T_start=400.0, xb_start=0.2))
        r = s.add(Restriction("r", AIR, Cd=0.8, A=5e-3, T_start=400.0))
        out = s.add(Ambient("out", AIR, p=1e5))
        s.connect(src.port, v.port_1)
        if with_sensor:
            fs = s.add(FluidMassFlowSensor("fs"))
            s.connect(v.port_2, fs.port_a)
            s.connect(fs.port_b, r.port_a)
        else:
            s.connect(v.port_2, r.port_a)
        s.connect(r.port_b, out.port)
        return s.build().steady_state()

    op, bare = line(True), line(False)
    # steady state: what the source feeds leaves through the orifice (Newton tolerance)
    assert op["fs.m_flow.y"] == pytest.approx(0.6, rel=1e-9)
    assert op["fs.m_flow.y"] == pytest.approx(op["r.m_flow"], rel=1e-12)  # alias: round-off
    # the volume's pressure and temperature as without the sensor (Newton tolerance)
    assert op["v.p"] == pytest.approx(bare["v.p"], rel=1e-9)
    assert op["v.T"] == pytest.approx(bare["v.T"], rel=1e-9)


# ------------------------------------------------------------------------------- volume
def test_volume_mixing_of_mass_energy_and_burnt_fraction():
    s = System("mix")
    fresh = s.add(MassFlowSource("fresh", AIR, m_flow=1.0, T=300.0, xb=0.0))
    burnt = s.add(MassFlowSource("burnt", AIR, m_flow=0.5, T=600.0, xb=1.0))
    v = s.add(Volume("v", AIR, V=0.1, p_start=1.5e5, T_start=400.0, xb_start=0.3, n_ports=3))
    r = s.add(Restriction("r", AIR, Cd=0.8, A=5e-3, T_start=400.0))
    out = s.add(Ambient("out", AIR, p=1e5))
    s.connect(fresh.port, v.port_1)
    s.connect(burnt.port, v.port_2)
    s.connect(v.port_3, r.port_a)
    s.connect(r.port_b, out.port)
    op = s.build().steady_state()
    # steady mass balance: Newton tolerance
    assert op["r.m_flow"] == pytest.approx(1.5, rel=1e-9)
    # mixing: xb = 0.5 / 1.5 and h = mass-weighted mean; the smooth stream switch lets
    # (m_small / 2 m)^2 ~ 1e-11 of the downstream state back in
    assert op["v.xb"] == pytest.approx(1.0 / 3.0, rel=1e-9)
    h_mix = (1.0 * float(AIR.h(300.0, 0.0)) + 0.5 * float(AIR.h(600.0, 1.0))) / 1.5
    assert float(AIR.h(op["v.T"], op["v.xb"])) == pytest.approx(h_mix, rel=1e-9)


def test_volume_rejects_liquid_medium():
    with pytest.raises(ValueError, match="needs a gas medium"):
        Volume("tank", WATER)


def _two_volumes(medium, C_wall=500.0, G=5.0):
    """Issue-2 gas system: two air volumes, an orifice, wall heat exchange to a common mass."""
    s = System("two_volumes")
    v1 = s.add(Volume("v1", medium, V=0.01, p_start=5e5, T_start=400.0, n_ports=1))
    v2 = s.add(Volume("v2", medium, V=0.02, p_start=1e5, T_start=300.0, n_ports=1))
    r = s.add(Restriction("orifice", medium, Cd=0.8, A=1e-5, T_start=350.0))
    wall = s.add(HeatCapacitor("wall", C=C_wall, T_start=350.0))
    g1 = s.add(ThermalConductor("g1", G=G))
    g2 = s.add(ThermalConductor("g2", G=G))
    s.connect(v1.port_1, r.port_a)
    s.connect(r.port_b, v2.port_1)
    s.connect(v1.heat_port, g1.port_a)
    s.connect(g1.port_b, wall.port)
    s.connect(v2.heat_port, g2.port_a)
    s.connect(g2.port_b, wall.port)
    return s.build()


@pytest.mark.parametrize("medium", [COLD_AIR, AIR], ids=["constant_cv", "T_dependent_cv"])
def test_gas_system_conservation_choking_and_equilibrium(medium):
    C_wall = 500.0
    model = _two_volumes(medium, C_wall)
    names = ["v1.m", "v2.m", "v1.U", "v2.U", "wall.T", "v1.p", "v2.p", "v1.T", "v2.T"]
    names += ["orifice.m_flow"]
    # tight tolerances: rtol 1e-10 on states of order m ~ 0.04 kg, U ~ 1e3 J, T ~ 350 K, and
    # atol 1e-12, far below each state's nominal, so that the final state is accurate to ~1e-9;
    # conservation itself does not depend on them (see below)
    df = model.simulate(np.linspace(0.0, 300.0, 61), rtol=1e-10, atol=1e-12, variables=names)
    mass = df["v1.m"] + df["v2.m"]
    energy = df["v1.U"] + df["v2.U"] + C_wall * df["wall.T"]
    # Mass and energy are linear invariants of the DAE (the orifice and conductor terms cancel
    # exactly between the balances, module doc of fluid.py), which BDF integrators preserve up
    # to round-off whatever the step error: 1e-9 relative is the acceptance criterion and the
    # observed drift is ~1e-15. Energy is relative to its magnitude |U1 + U2 + C T_wall|, and
    # also checked against the heat moved to the wall (a much smaller, stricter scale).
    assert np.max(np.abs(mass - mass[0])) / mass[0] < 1e-9
    assert np.max(np.abs(energy - energy[0])) / abs(energy[0]) < 1e-9
    heat_to_wall = C_wall * abs(df["wall.T"].iloc[-1] - df["wall.T"].iloc[0])
    assert np.max(np.abs(energy - energy[0])) < 1e-9 * heat_to_wall

    # initial flow is choked (5 bar -> 1 bar): analytic value at the initial state of v1; the
    # initial state is imposed exactly (Newton to 1e-10 absolute on p, T), so round-off only
    g = float(medium.gamma(400.0))
    R = float(medium.R(0.0))
    assert df["orifice.m_flow"].iloc[0] == pytest.approx(
        choked_flow(0.8, 1e-5, 5e5, 400.0, R, g), rel=1e-9
    )

    # analytic equilibrium: equal T (gas and wall) from energy conservation, equal p from the
    # ideal gas with the total mass in the total volume
    M, E = mass[0], energy[0]
    T_f = brentq(lambda T: M * float(medium.u(T)) + C_wall * T - E, 250.0, 500.0, xtol=1e-13)
    if medium is COLD_AIR:  # constant cv: closed form u = cv T - cp T_ref
        cv = CP_AIR - R_AIR
        assert T_f == pytest.approx((E + M * CP_AIR * 298.15) / (M * cv + C_wall), rel=1e-12)
    p_f = M * R * T_f / 0.03
    final = df.iloc[-1]
    # after 300 s (> 50 time constants of ~5 s) the remaining transient is < 1e-20; the
    # integration error at rtol 1e-10 is ~1e-13 here: 1e-9 leaves ample margin
    for name in ("v1.T", "v2.T", "wall.T"):
        assert final[name] == pytest.approx(T_f, rel=1e-9)
    for name in ("v1.p", "v2.p"):
        assert final[name] == pytest.approx(p_f, rel=1e-9)
    assert final["v1.m"] == pytest.approx(p_f * 0.01 / (R * T_f), rel=1e-9)


# ------------------------------------------------------------------------------- composition
def test_pipe_and_signal_boundary():
    s = System("pipe_test")
    a = s.add(Ambient("a", AIR, p=2e5, T=350.0))
    b = s.add(Ambient("b", AIR, use_p_in=True, T=300.0))
    pb = s.add(Constant("pb", k=1.5e5, unit="Pa"))
    pipe = s.add(Pipe("pipe", AIR, n_segments=5, V=5e-3, A=5e-4, p_start=1.7e5, T_start=350.0))
    s.connect(pb.y, b.p_in)
    s.connect(a.port, pipe.port_a)
    s.connect(pipe.port_b, b.port)
    op = s.build().steady_state()
    flows = np.array([op[f"pipe.r_{i}.m_flow"] for i in range(6)])
    # steady: the same flow through every segment (Newton tolerance 1e-10 on kg/s residuals)
    assert np.max(np.abs(flows - flows[0])) < 1e-10 * abs(flows[0]) + 1e-12
    pressures = [op[f"pipe.v_{i}.p"] for i in range(1, 6)]
    assert 2e5 > pressures[0] > pressures[-1] > 1.5e5 and np.all(np.diff(pressures) < 0)
    assert op["b.port.p"] == pytest.approx(1.5e5, rel=1e-14)  # from the signal input, exact


def test_chain_steady_state_n10():
    n = 10
    model = build_chain(n).build()
    assert model.n_states == 3 * n
    op = model.steady_state()
    flows = np.array([op[f"restriction{i}.m_flow"] for i in range(n)])
    # every restriction carries the source flow 0.05 kg/s: Newton abstol 1e-10 on the mass
    # balances (kg/s) bounds the differences
    assert np.max(np.abs(flows - 0.05)) < 1e-10
    pressures = np.array([op[f"volume{i}.p"] for i in range(n)])
    assert np.all(np.diff(pressures) < 0) and pressures[-1] > 1e5
    # isenthalpic restrictions and adiabatic volumes: every volume at the source temperature;
    # the smooth stream switch leaks (m_small / 2 m)^2 ~ 1e-14 of the downstream state
    for i in range(n):
        assert op[f"volume{i}.T"] == pytest.approx(300.0, rel=1e-9)


def test_jacket_water_cooler_liquid_to_sea_water():
    """The same HeatExchanger serves a liquid-liquid marine cooler (fresh water to sea water)."""
    sea = ConstantPropertyLiquid(3993.0, 1025.0, name="sea water")
    s = System("jw_cooler")
    jw_in = s.add(MassFlowSource("jw_in", WATER, m_flow=8.0, T=358.15))
    jw_out = s.add(Ambient("jw_out", WATER, p=3e5))
    sw_in = s.add(MassFlowSource("sw_in", sea, m_flow=10.0, T=305.15))
    sw_out = s.add(Ambient("sw_out", sea, p=1.5e5))
    hx = s.add(
        HeatExchanger(
            "jwc", WATER, sea, UA_nominal=6e4, m_flow_nominal=8.0, dp_nominal=4e4,
            rho_nominal=WATER.rho, coolant_dp_nominal=5e4, coolant_m_flow_nominal=10.0,
        )
    )  # fmt: skip
    s.connect(jw_in.port, hx.port_a)
    s.connect(hx.port_b, jw_out.port)
    s.connect(sw_in.port, hx.coolant_a)
    s.connect(hx.coolant_b, sw_out.port)
    op = s.build().steady_state()
    T_jw_out = WATER.T_from_h(op["jwc.port_b.h_outflow"])
    T_sw_out = sea.T_from_h(op["jwc.coolant_b.h_outflow"])
    q_jw = 8.0 * WATER.cp_value * (358.15 - T_jw_out)
    q_sw = 10.0 * sea.cp_value * (T_sw_out - 305.15)
    # energy balance between the streams: 0.5 (m_small/m)^2 ~ 1e-12 plus Newton tolerance
    assert q_jw == pytest.approx(q_sw, rel=1e-9)
    c_jw, c_sw = 8.0 * 4185.0, 10.0 * 3993.0
    eps = counterflow_effectiveness(6e4 / c_jw, c_jw / c_sw)
    assert q_jw == pytest.approx(eps * c_jw * 53.0, rel=1e-9)  # same formula: solver tolerance
    # nominal pressure losses reproduced exactly on both sides (nominal flows, fixed densities)
    assert op["jwc.port_a.p"] - 3e5 == pytest.approx(4e4, rel=1e-9)
    assert op["jwc.coolant_a.p"] - 1.5e5 == pytest.approx(5e4, rel=1e-9)
