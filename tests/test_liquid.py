"""Liquid library (components/liquid.py) and media (components/liquid_media.py): physics checks."""

import numpy as np
import pytest
from seatwin.assembly import System
from seatwin.components.liquid import (
    Boundary,
    FlowSource,
    HeatExchanger,
    LiquidPort,
    MixingVolume,
    OpenTank,
    Pipe,
    PressureReference,
    PressureSensor,
    Pump,
    TemperatureSensor,
    ThermostaticValve,
    TwoPort,
    Valve,
    VolumeFlowSensor,
    darcy_mass_flow,
    simple_friction,
)
from seatwin.components.liquid_media import (
    ConstantLiquid,
    FreshWater,
    LubricatingOil,
    SeaWater,
    kell_density,
    unesco_density,
)
from seatwin.components.signals import Constant
from seatwin.components.thermal import FixedHeatFlow

C0 = 273.15


# ---------------------------------------------------------------------- media
def test_water_properties_against_reference_values():
    """Published values (IAPWS-95 / IAPWS 2008 viscosity, UNESCO 1981 check values). Tolerances
    are the stated accuracy of each correlation (Kell 1e-3 kg/m3 to 100 degC within 0.02;
    Jamieson cp 0.3 %; Vogel 1 %)."""
    w = FreshWater()
    assert w.density(C0 + 20) == pytest.approx(998.207, abs=0.01)
    assert w.density(C0 + 100) == pytest.approx(958.35, abs=0.05)
    assert kell_density(C0 + 4) == pytest.approx(999.97, abs=0.01)  # the density maximum
    assert w.cp(C0 + 25) == pytest.approx(4181.3, rel=3e-3)
    assert w.viscosity(C0 + 20) == pytest.approx(1.0016e-3, rel=1e-2)
    assert w.conductivity(C0 + 25) == pytest.approx(0.6065, rel=1e-3)
    # UNESCO: standard sea water S = 35 at 0 degC is 1028.106 kg/m3; pure water at 4 degC 999.975
    assert unesco_density(C0, 35.0) == pytest.approx(1028.106, abs=2e-3)
    assert unesco_density(C0 + 4, 0.0) == pytest.approx(999.975, abs=2e-3)
    sw = SeaWater(35.0)
    assert sw.cp(C0 + 20) == pytest.approx(3993.0, rel=3e-3)  # Sharqawy et al. 2010, Table
    assert sw.viscosity(C0 + 20) > w.viscosity(C0 + 20)  # salt raises the viscosity


@pytest.mark.parametrize(
    "medium", [FreshWater(), SeaWater(35.0), LubricatingOil(), ConstantLiquid(4184.0, 995.6)]
)
def test_enthalpy_is_the_integral_of_cp(medium):
    """dh/dT = cp exactly (central differences, 1e-3 K: error ~1e-9 relative) and h(T_ref) = 0;
    T_from_h inverts h to 1e-9 K."""
    for T in (285.0, 320.0, 360.0):
        dh = (medium.h(T + 1e-3) - medium.h(T - 1e-3)) / 2e-3
        assert dh == pytest.approx(float(medium.cp(T)), rel=1e-7)
        assert medium.T_from_h(medium.h(T)) == pytest.approx(T, abs=1e-9)
    assert float(medium.h(medium.T_ref)) == pytest.approx(0.0, abs=1e-9)


def test_oil_viscosity_passes_its_data_sheet_points():
    """Walther's equation goes exactly through the two viscosities it is built from."""
    oil = LubricatingOil(rho_15=890.0, nu_40=100.0, nu_100=11.5)
    assert oil.kinematic_viscosity(C0 + 40) == pytest.approx(100e-6, rel=1e-12)
    assert oil.kinematic_viscosity(C0 + 100) == pytest.approx(11.5e-6, rel=1e-12)
    assert oil.kinematic_viscosity(C0 + 60) < 100e-6  # thinner when warmer
    assert oil.density(288.15) == 890.0


def test_liquid_media_are_checked():
    with pytest.raises(TypeError, match="liquid"):
        Pipe("p", object())
    with pytest.raises(ValueError, match="salinity"):
        SeaWater(60.0)


# ---------------------------------------------------------------------- laws
def test_simple_friction_is_continuous_with_its_slope():
    """Linear to V_lam, then the quadratic term added: C1 at V_lam, dp_nominal at V_nominal."""
    f = lambda V: float(simple_friction(V, 1e4, 0.09, 3e4, 0.18))  # noqa: E731
    assert f(0.18) == pytest.approx(3e4, rel=1e-12)
    assert f(0.09) == pytest.approx(1e4, rel=1e-12)
    h = 1e-7
    assert (f(0.09 + h) - f(0.09 - h)) / (2 * h) == pytest.approx(1e4 / 0.09, rel=1e-5)
    assert f(-0.18) == -f(0.18)


def test_darcy_friction_limits():
    """Laminar: m = pi D^4 rho dp / (128 mu L) (Hagen-Poiseuille); turbulent: Colebrook."""
    rho, mu, L, D, eps = 995.586, 1e-3, 2.0, 0.1, 2.5e-5
    dp = 0.01  # Pa: Re = 40, deep in the laminar range (but above the 1 Pa... regularised)
    m_lam = float(darcy_mass_flow(dp, rho, mu, L, D, eps, dp_small=1e-4))
    assert m_lam == pytest.approx(np.pi * D**4 * rho * dp / (128 * mu * L), rel=1e-9)
    dp = 2e4
    m = float(darcy_mass_flow(dp, rho, mu, L, D, eps))
    v = m / (rho * np.pi * D**2 / 4)
    Re = rho * v * D / mu
    lam = dp / (L / D * rho * v**2 / 2)
    # Colebrook-White residual at the computed point: 1/sqrt(lam) + 2 log10(eps/3.7D + 2.51/Re
    # sqrt(lam)) = 0; MSL writes 0.27 = 1/3.7 rounded, so 1e-3 of the left-hand side
    cw = 1 / np.sqrt(lam) + 2 * np.log10(0.27 * eps / D + 2.51 / (Re * np.sqrt(lam)))
    assert abs(cw) < 1e-3 * (1 / np.sqrt(lam))
    assert float(darcy_mass_flow(-dp, rho, mu, L, D, eps)) == pytest.approx(-m)


def test_pump_curve_from_points_and_affinity():
    c0, c1, c2 = Pump.curve_from_points(3e5, 0.08, 2e5, 0.12)
    dp = lambda V: c0 + c1 * V + c2 * V * V  # noqa: E731
    assert dp(0.0) == 3e5 and dp(0.08) == pytest.approx(2e5) and dp(0.12) == pytest.approx(0.0)


# ---------------------------------------------------------------------- components in circuits
def _open_circuit(medium, Q=0.0, opening=1.0, speed=1.0):
    """boundary -> pump (speed signal) -> valve -> heated pipe -> boundary."""
    s = System("open_circuit")
    src = s.add(Boundary("src", medium, p=1e5, T=300.0))
    c0, c1, c2 = Pump.curve_from_points(3e5, 0.01, 2e5, 0.015)
    # no flow guess: the pump's default (half its shut-off rise on the curve) starts the circuit
    pump = s.add(Pump("pump", medium, c0, c1, c2, speed_input=True, T_start=300))
    n = s.add(Constant("n", k=speed))
    y = s.add(Constant("y", k=opening))
    valve = s.add(Valve("valve", medium, Kv1=0.01, dp_nominal=1e5, kv0=0.01, T_start=300.0))
    pipe = s.add(
        Pipe("pipe", medium, V=0.01, dp_laminar=1e2, V_flow_laminar=1e-4, dp_nominal=1e5,
             V_flow_nominal=0.01, T_start=300.0, m_flow_start=10.0)
    )  # fmt: skip
    heat = s.add(FixedHeatFlow("heat", Q_flow=Q))
    sink = s.add(Boundary("sink", medium, p=1e5, T=300.0))
    vs = s.add(VolumeFlowSensor("flow", medium))
    ps = s.add(PressureSensor("p_out", medium))
    ts = s.add(TemperatureSensor("T_out", medium))
    s.connect(src.port, pump.port_a)
    s.connect(pump.port_b, vs.port_a)
    s.connect(vs.port_b, valve.port_a)
    s.connect(pump.port_b, ps.port)
    s.connect(valve.port_b, pipe.port_a)
    s.connect(pipe.port_b, sink.port)
    s.connect(pipe.port_b, ts.port)
    s.connect(heat.port, pipe.heat_port)
    s.connect(n.y, pump.speed)
    s.connect(y.y, valve.opening)
    return s.build()


def test_open_circuit_heat_and_pressure_balances():
    """Steady: the pump's rise equals the valve's and the pipe's drops, the flow sensor reads the
    pump's flow, and the liquid leaves warmer by Q / (m cp) (cp of fresh water varies by
    3e-4 over 5 K: the enthalpy balance m (h_out - h_in) = Q holds to the solver tolerance)."""
    w = FreshWater()
    model = _open_circuit(w, Q=2e5)
    op = model.steady_state()
    m = op["pump.m_flow"]
    assert op["pump.dp_pump"] == pytest.approx(op["valve.dp"] + op["pipe.dp"], rel=1e-9)
    assert op["flow.V_flow_out"] == pytest.approx(m / w.density(300.0), rel=1e-9)
    assert op["p_out.p"] == pytest.approx(1e5 + op["pump.dp_pump"], rel=1e-12)
    T_out = op["T_out.T"]
    # Newton stops at 1e-9 of each equation's scaled residual: the balance closes to 2e-8
    assert m * (w.h(T_out) - w.h(300.0)) == pytest.approx(2e5, rel=1e-7)
    assert op["pipe.T"] == pytest.approx(T_out, abs=1e-9)  # the pipe's T is its outlet's


def test_pump_affinity_and_valve_opening_directions():
    w = FreshWater()
    full = _open_circuit(w).steady_state()
    slow = _open_circuit(w, speed=0.5).steady_state()
    throttled = _open_circuit(w, opening=0.3).steady_state()
    assert slow["pump.m_flow"] < full["pump.m_flow"]
    assert throttled["pump.m_flow"] < full["pump.m_flow"]
    assert throttled["pump.dp_pump"] > full["pump.dp_pump"]  # further left on the curve
    # affinity: the shut-off rise scales with the square of the speed; with the system curve
    # also quadratic (valve and turbulent pipe), flow scales ~ with speed (within the laminar
    # part's effect, 10 %)
    assert slow["pump.m_flow"] / full["pump.m_flow"] == pytest.approx(0.5, rel=0.1)


def test_reversed_flow_through_a_pipe_is_symmetric():
    """Boundaries swapped: the same flow the other way (friction and upwinding are odd)."""
    w = ConstantLiquid()

    def run(pa, pb):
        s = System("rev")
        a = s.add(Boundary("a", w, p=pa, T=310.0))
        b = s.add(Boundary("b", w, p=pb, T=290.0))
        pipe = s.add(Pipe("pipe", w, V=0.01, dp_nominal=1e4, V_flow_nominal=0.01, T_start=300))
        s.connect(a.port, pipe.port_a)
        s.connect(pipe.port_b, b.port)
        return s.build().steady_state()

    fwd, rev = run(2e5, 1e5), run(1e5, 2e5)
    assert fwd["pipe.m_flow"] == pytest.approx(-rev["pipe.m_flow"], rel=1e-12)
    assert fwd["pipe.T"] == pytest.approx(310.0, abs=1e-9)  # upstream temperature
    assert rev["pipe.T"] == pytest.approx(290.0, abs=1e-9)


def test_two_tanks_conserve_mass_and_energy():
    """Two open tanks levelling through a pipe: total mass and energy constant through the run
    (to the integration tolerance, rtol 1e-8 of ~1e6 J)."""
    w = ConstantLiquid(cp=4184.0, rho=995.6, T_ref=C0)
    s = System("tanks")
    t1 = s.add(OpenTank("t1", w, A=1.0, height=2.0, level_start=1.5, T_start=330.0))
    t2 = s.add(OpenTank("t2", w, A=2.0, height=2.0, level_start=0.2, T_start=290.0))
    pipe = s.add(Pipe("pipe", w, V=0.0, dp_nominal=1e3, V_flow_nominal=0.01))
    s.connect(t1.port_1, pipe.port_a)
    s.connect(pipe.port_b, t2.port_1)
    df = s.build().simulate(np.linspace(0, 200, 21), variables=["t1.m", "t2.m", "t1.U", "t2.U"])
    M = df["t1.m"] + df["t2.m"]
    E = df["t1.U"] + df["t2.U"]
    assert np.ptp(M) < 1e-6 * M.iloc[0]
    assert np.ptp(E) < 1e-6 * E.iloc[0]
    # levels move towards equal hydrostatic pressure (m/A equal)
    assert df["t1.m"].iloc[-1] / 1.0 - df["t2.m"].iloc[-1] / 2.0 < df["t1.m"].iloc[0] - 0.2 * 995.6


def test_heat_exchanger_effectiveness_and_balance():
    """Counter-flow exchanger between two streams of the same C: eps = NTU / (1 + NTU)
    (Incropera Table 11.3 at Cr = 1), and Q leaves stream 1 and enters stream 2 exactly."""
    w = ConstantLiquid(cp=4000.0, rho=1000.0)
    s = System("hx")
    a1 = s.add(FlowSource("f1", w, V_flow=0.01))
    a2 = s.add(FlowSource("f2", w, V_flow=0.01))
    h1 = s.add(Boundary("hot", w, p=1e5, T=350.0))
    h2 = s.add(Boundary("cold", w, p=1e5, T=300.0))
    o1 = s.add(Boundary("out1", w, p=1e5, T=300.0))
    o2 = s.add(Boundary("out2", w, p=1e5, T=300.0))
    hx = s.add(HeatExchanger("hx", w, UA_nominal=8e4, m_flow_nominal_1=10, m_flow_nominal_2=10))
    t1 = s.add(TemperatureSensor("t1", w))
    t2 = s.add(TemperatureSensor("t2", w))
    s.connect(h1.port, a1.port_a)
    s.connect(a1.port_b, hx.port_a1)
    s.connect(hx.port_b1, o1.port)
    s.connect(hx.port_b1, t1.port)
    s.connect(h2.port, a2.port_a)
    s.connect(a2.port_b, hx.port_a2)
    s.connect(hx.port_b2, o2.port)
    s.connect(hx.port_b2, t2.port)
    op = s.build().steady_state()
    C, NTU = 10 * 4000.0, 8e4 / (10 * 4000.0)
    eps = NTU / (1 + NTU)
    assert op["hx.Q_flow"] == pytest.approx(eps * C * 50.0, rel=1e-9)
    assert C * (350.0 - op["t1.T"]) == pytest.approx(op["hx.Q_flow"], rel=1e-9)
    assert C * (op["t2.T"] - 300.0) == pytest.approx(op["hx.Q_flow"], rel=1e-9)


def test_closed_loop_with_thermostatic_valve():
    """Pump -> heated volume -> split (cooler / bypass) -> thermostatic mixing valve -> pump.
    Steady: the cooler removes the heat, the expansion tank carries no flow, and the valve
    holds the mixed temperature inside its band."""
    w = FreshWater()
    s = System("loop")
    n = s.add(Constant("n", k=1.0))
    c0, c1, c2 = Pump.curve_from_points(3e5, 0.02, 2e5, 0.03)
    pump = s.add(Pump("pump", w, c0, c1, c2, speed_input=True, T_start=310))
    vol = s.add(MixingVolume("load", w, V=0.5, T_start=320.0))
    heat = s.add(FixedHeatFlow("heat", Q_flow=3e5))
    line = s.add(
        Pipe("line", w, V=0.1, dp_nominal=5e4, V_flow_nominal=0.02, T_start=320, m_flow_start=20)
    )
    cooler = s.add(
        HeatExchanger("cooler", w, UA_nominal=4e4, m_flow_nominal_1=10.0, m_flow_nominal_2=20.0,
                      T_start_1=320.0, T_start_2=290.0)
    )  # fmt: skip
    bypass = s.add(
        Pipe("bypass", w, V=0.05, dp_nominal=5e4, V_flow_nominal=0.01, T_start=320, m_flow_start=10)
    )
    valve = s.add(
        ThermostaticValve("valve", w, T_low=305.0, T_high=315.0, tau=5.0, Kv1=0.02,
                          dp_nominal=5e4, T_start=310.0)
    )  # fmt: skip
    tank = s.add(PressureReference("tank", w, p=2e5))
    sea = s.add(Boundary("sea", w, p=2e5, T=290.0))
    sea_out = s.add(Boundary("sea_out", w, p=1e5, T=290.0))
    sea_pipe = s.add(Pipe("sea_pipe", w, dp_nominal=5e4, V_flow_nominal=0.02, m_flow_start=20))
    s.connect(n.y, pump.speed)
    s.connect(pump.port_b, vol.port_1)
    s.connect(heat.port, vol.heat_port)
    s.connect(vol.port_2, line.port_a)
    s.connect(line.port_b, cooler.port_a1)
    s.connect(line.port_b, bypass.port_a)
    s.connect(cooler.port_b1, valve.port_2)
    s.connect(bypass.port_b, valve.port_3)
    s.connect(valve.port_1, pump.port_a)
    s.connect(pump.port_a, tank.port)
    s.connect(sea.port, cooler.port_a2)
    s.connect(cooler.port_b2, sea_pipe.port_a)
    s.connect(sea_pipe.port_b, sea_out.port)
    model = s.build()
    op = model.steady_state()
    assert op["cooler.Q_flow"] == pytest.approx(3e5, rel=1e-9)
    assert abs(op["tank.port.m_flow"]) < 1e-9
    assert 305.0 < op["valve.T"] < 315.0 and 0.0 < op["valve.y"] < 1.0
    assert op["valve.T_element"] == pytest.approx(op["valve.T"], abs=1e-9)
    # the run from the start values settles at the same point
    df = model.simulate(np.linspace(0, 3000, 7), variables=["valve.T", "load.T"])
    assert df["valve.T"].iloc[-1] == pytest.approx(op["valve.T"], abs=1e-3)


def test_partials_are_public_for_user_components():
    """A user's two-port from the public partial: a laminar resistance in ten lines."""

    class Laminar(TwoPort):
        def __init__(self, name, medium, R=1e4):
            super().__init__(name, medium)
            R_ = self.parameter("R", R, "Pa.s/kg", "resistance", (0.0, None))
            self.static_energy()
            self.equation(self.dp, R_ * self.m_flow, "dp = R m")

    w = ConstantLiquid()
    s = System("user")
    a = s.add(Boundary("a", w, p=2e5, T=300.0))
    b = s.add(Boundary("b", w, p=1e5, T=300.0))
    r = s.add(Laminar("r", w, R=1e4))
    s.connect(a.port, r.port_a)
    s.connect(r.port_b, b.port)
    assert s.build().steady_state()["r.m_flow"] == pytest.approx(10.0, rel=1e-12)
    assert LiquidPort.domain == "liquid"
