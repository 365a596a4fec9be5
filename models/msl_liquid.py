"""Modelica Standard Library liquid examples built from the seatwin liquid library.

Each builder reproduces one MSL 4.0 example (``shared/conformance/msl/README.md`` describes
them) from :mod:`seatwin.components.liquid` parts only; the conformance test compares the runs
with the Modelica Association's reference results at the MSL tolerance 2e-3.
"""

from __future__ import annotations

import math

from seatwin.assembly import System
from seatwin.components.liquid import (
    Boundary,
    CheckValve,
    FlowSource,
    OpenTank,
    Pipe,
    PressureReference,
    PressureSensor,
    Pump,
    Valve,
    VolumeFlowSensor,
)
from seatwin.components.liquid_media import ConstantLiquid
from seatwin.components.mechanics import Speed
from seatwin.components.signals import Add, Constant, Gain, Ramp
from seatwin.components.thermal import (
    Convection,
    FixedHeatFlow,
    HeatCapacitor,
    ThermalConductor,
)

#: Modelica.Thermal.FluidHeatFlow.Media.Medium(): rho = cp = cv = 1, h = cp T
FHF_DEFAULT = ConstantLiquid(cp=1.0, rho=1.0, cv=1.0, T_ref=0.0, name="FluidHeatFlow default")
#: Modelica.Thermal.FluidHeatFlow.Media.Water()
FHF_WATER = ConstantLiquid(cp=4177.0, rho=995.6, cv=4177.0, T_ref=0.0, name="FluidHeatFlow water")
#: Modelica.Media.Water.ConstantPropertyLiquidWater (Modelica.Fluid examples): h = cp (T - 273.15)
MSL_WATER = ConstantLiquid(cp=4184.0, rho=995.586, mu=1e-3, T_ref=273.15, name="MSL water")

T_AMB = 293.15


def build_pump_and_valve() -> System:
    """Modelica.Thermal.FluidHeatFlow.Examples.PumpAndValve: an ideal pump driven by a speed
    ramp, an equal-percentage valve and a heated pipe in series between two ambients."""
    med = FHF_DEFAULT
    s = System("PumpAndValve")
    amb1 = s.add(Boundary("ambient1", med, p=0.0, T=T_AMB))
    pump = s.add(Pump("idealPump", med, c0=2.0, c1=-1.0, c2=0.0, w_nominal=1.0))
    valve = s.add(
        Valve("valve", med, Kv1=1.0, dp_nominal=1.0, rho_nominal=10.0, kv0=0.01,
              characteristic="exponential")
    )  # fmt: skip
    pipe = s.add(
        Pipe("pipe", med, M=0.1, dp_laminar=0.1, V_flow_laminar=0.1, dp_nominal=1.0,
             V_flow_nominal=1.0, T_start=T_AMB)
    )  # fmt: skip
    amb2 = s.add(Boundary("ambient2", med, p=0.0, T=T_AMB))
    speed = s.add(Speed("speed"))
    w_ref = s.add(Ramp("speedRef", height=0.5, duration=0.1, offset=0.5, start_time=0.4))
    y = s.add(Ramp("valveOpening", height=0.5, duration=0.1, offset=0.5, start_time=0.9))
    heat = s.add(FixedHeatFlow("heatFlow", Q_flow=10.0))
    cap = s.add(HeatCapacitor("heatCapacitor", C=0.1, T_start=T_AMB))
    conv = s.add(Convection("convection"))
    gc = s.add(Constant("Gc", k=1.0, unit="W/K"))
    s.connect(amb1.port, pump.port_a)
    s.connect(pump.port_b, valve.port_a)
    s.connect(valve.port_b, pipe.port_a)
    s.connect(pipe.port_b, amb2.port)
    s.connect(w_ref.y, speed.w_ref)
    s.connect(speed.flange, pump.flange)
    s.connect(y.y, valve.opening)
    s.connect(heat.port, cap.port)
    s.connect(cap.port, conv.solid)
    s.connect(conv.fluid, pipe.heat_port)
    s.connect(gc.y, conv.Gc)
    return s


def build_indirect_cooling() -> System:
    """Modelica.Thermal.FluidHeatFlow.Examples.IndirectCooling: a closed inner loop cooled
    through a wall by an open outer circuit."""
    med = FHF_DEFAULT
    s = System("IndirectCooling")
    amb1 = s.add(Boundary("ambient1", med, p=0.0, T=T_AMB))
    outer_pump = s.add(FlowSource("outerPump", med, V_flow=1.0))
    outer = s.add(
        Pipe("outerPipe", med, M=0.1, dp_laminar=0.1, V_flow_laminar=0.1, dp_nominal=1.0,
             V_flow_nominal=1.0, T_start=T_AMB)
    )  # fmt: skip
    amb2 = s.add(Boundary("ambient2", med, p=0.0, T=T_AMB))
    inner_pump = s.add(FlowSource("innerPump", med, V_flow=1.0))
    inner = s.add(
        Pipe("innerPipe", med, M=0.1, dp_laminar=0.1, V_flow_laminar=0.1, dp_nominal=1.0,
             V_flow_nominal=1.0, T_start=T_AMB)
    )  # fmt: skip
    pipe1 = s.add(
        Pipe("pipe1", med, M=0.1, dp_laminar=1000.0, V_flow_laminar=1.0, dp_nominal=2000.0,
             V_flow_nominal=2.0, T_start=T_AMB)
    )  # fmt: skip
    ref = s.add(PressureReference("absolutePressure", med, p=10000.0))
    heat = s.add(FixedHeatFlow("heatFlow", Q_flow=10.0))
    cap = s.add(HeatCapacitor("heatCapacitor", C=0.05, T_start=T_AMB))
    cond = s.add(ThermalConductor("thermalConductor", G=1.0))
    conv_in = s.add(Convection("innerConvection"))
    conv_out = s.add(Convection("outerConvection"))
    gc = s.add(Constant("Gc", k=2.0, unit="W/K"))
    s.connect(amb1.port, outer_pump.port_a)
    s.connect(outer_pump.port_b, outer.port_a)
    s.connect(outer.port_b, amb2.port)
    s.connect(inner_pump.port_b, inner.port_a)
    s.connect(inner.port_b, pipe1.port_a)
    s.connect(pipe1.port_a, ref.port)
    s.connect(pipe1.port_b, inner_pump.port_a)
    s.connect(heat.port, cap.port)
    s.connect(cap.port, cond.port_a)
    s.connect(cond.port_b, pipe1.heat_port)
    # the wall node is massless: the two convections meet at it
    s.connect(inner.heat_port, conv_in.fluid)
    s.connect(conv_in.solid, conv_out.solid)
    s.connect(conv_out.fluid, outer.heat_port)
    s.connect(gc.y, conv_in.Gc)
    s.connect(gc.y, conv_out.Gc)
    return s


def build_water_pump() -> System:
    """Modelica.Thermal.FluidHeatFlow.Examples.WaterPump: a pump driven by a speed trapezoid
    lifts water 25 m through a one-way valve and a pipe."""
    med = FHF_WATER
    wN = 1000.0 * 2 * math.pi / 60
    s = System("WaterPump")
    amb1 = s.add(Boundary("ambient1", med, p=1e5, T=T_AMB))
    pump = s.add(Pump("idealPump", med, c0=5e5, c1=-5e5 / 0.18, c2=0.0, w_nominal=wN))
    vsens = s.add(VolumeFlowSensor("volumeFlowSensor", med))
    psens = s.add(PressureSensor("pressureSensor", med))
    # the one-way valve: V = dp 0.18 / 1e4 forward, a leakage dp 1e-6 / 5e5 backward
    check = s.add(CheckValve("oneWayValve", med, G=0.18 / 1e4, G_leak=1e-6 / 5e5, dp_small=1.0))
    pipe = s.add(
        Pipe("pipe", med, V=0.0, dp_laminar=1e4, V_flow_laminar=0.09, dp_nominal=3e4,
             V_flow_nominal=0.18, h_g=25.0)
    )  # fmt: skip
    amb2 = s.add(Boundary("ambient2", med, p=1e5, T=T_AMB))
    up = s.add(Ramp("rampUp", height=1.2, duration=0.6, start_time=0.1))
    down = s.add(Ramp("rampDown", height=-1.2, duration=0.6, start_time=1.3))
    trap = s.add(Add("trapezoid"))
    gain = s.add(Gain("gain", k=wN))
    speed = s.add(Speed("speed"))
    s.connect(amb1.port, pump.port_a)
    s.connect(pump.port_b, vsens.port_a)
    s.connect(vsens.port_b, check.port_a)
    s.connect(vsens.port_b, psens.port)
    s.connect(check.port_b, pipe.port_a)
    s.connect(pipe.port_b, amb2.port)
    s.connect(up.y, trap.u1)
    s.connect(down.y, trap.u2)
    s.connect(trap.y, gain.u)
    s.connect(gain.y, speed.w_ref)
    s.connect(speed.flange, pump.flange)
    return s


def build_two_tanks() -> System:
    """Modelica.Thermal.FluidHeatFlow.Examples.TwoTanks: two open tanks at different levels and
    temperatures equalising through a pipe."""
    med = FHF_DEFAULT
    s = System("TwoTanks")
    t1 = s.add(
        OpenTank("openTank1", med, A=1.0, height=1.0, level_start=0.9, T_start=313.15,
                 p_ambient=1e5, g=10.0)
    )  # fmt: skip
    t2 = s.add(
        OpenTank("openTank2", med, A=1.0, height=1.0, level_start=0.1, T_start=T_AMB,
                 p_ambient=1e5, g=10.0)
    )  # fmt: skip
    pipe = s.add(
        Pipe("pipe", med, V=0.0, dp_laminar=10.0, V_flow_laminar=2.0, dp_nominal=30.0,
             V_flow_nominal=4.0)
    )  # fmt: skip
    s.connect(t1.port_1, pipe.port_a)
    s.connect(pipe.port_b, t2.port_1)
    return s


def build_three_tanks() -> System:
    """Modelica.Fluid.Examples.Tanks.ThreeTanks: three open tanks joined at one junction by
    static pipes with detailed wall friction."""
    med = MSL_WATER
    s = System("ThreeTanks")
    tanks = []
    for name, level in (("tank1", 8.0), ("tank2", 3.0), ("tank3", 3.0)):
        tanks.append(
            s.add(
                OpenTank(name, med, A=1.0, height=12.0, level_start=level, T_start=T_AMB,
                         p_ambient=101325.0, port_diameters=[0.1], m_flow_small=0.01)
            )
        )  # fmt: skip
    pipes = []
    for name, hg in (("pipe1", 2.0), ("pipe2", 2.0), ("pipe3", -1.0)):
        pipes.append(
            s.add(
                Pipe(name, med, V=0.0, friction="darcy", length=2.0, diameter=0.1,
                     roughness=2.5e-5, h_g=hg, m_flow_small=0.01, dp_small=1.0)
            )
        )  # fmt: skip
    for pipe, tank in zip(pipes, tanks, strict=True):
        s.connect(pipe.port_b, tank.port_1)
    s.connect(pipes[0].port_a, pipes[1].port_a)
    s.connect(pipes[0].port_a, pipes[2].port_a)
    return s


def build_empty_tanks() -> System:
    """Modelica.Fluid.Examples.Tanks.EmptyTanks: a full tank empties through a pipe into a
    second one whose port, 0.5 m above its bottom, is dry at the start and covered later."""
    med = MSL_WATER
    s = System("EmptyTanks")
    t1 = s.add(
        OpenTank("tank1", med, A=1.0, height=1.1, level_start=1.0, T_start=T_AMB,
                 p_ambient=101325.0, port_diameters=[0.1], m_flow_small=0.01)
    )  # fmt: skip
    t2 = s.add(
        OpenTank("tank2", med, A=1.0, height=1.1, level_start=1e-10, T_start=T_AMB,
                 p_ambient=101325.0, port_diameters=[0.1], port_heights=[0.5],
                 m_flow_small=0.01)
    )  # fmt: skip
    pipe = s.add(
        Pipe("pipe", med, V=0.0, friction="darcy", length=1.0, diameter=0.1, roughness=2.5e-5,
             h_g=-1.0, m_flow_small=0.01, dp_small=1.0, m_flow_start=38.0)
    )  # fmt: skip
    s.connect(t1.port_1, pipe.port_a)
    s.connect(pipe.port_b, t2.port_1)
    return s


#: builder and compared columns of each example (reference: shared/conformance/msl/<name>.csv)
MSL_LIQUID_CASES = {
    "Modelica.Fluid.Examples.Tanks.EmptyTanks": (
        build_empty_tanks,
        {
            "tank1.level": "tank1.level",
            "tank2.level": "tank2.level",
            "tank2.ports[1].m_flow": "tank2.port_1.m_flow",
        },
    ),
    "Modelica.Thermal.FluidHeatFlow.Examples.PumpAndValve": (
        build_pump_and_valve,
        ["heatCapacitor.T", "pipe.T", "speed.phi"],
    ),
    "Modelica.Thermal.FluidHeatFlow.Examples.IndirectCooling": (
        build_indirect_cooling,
        ["heatCapacitor.T", "innerPipe.T", "outerPipe.T", "pipe1.T"],
    ),
    "Modelica.Thermal.FluidHeatFlow.Examples.WaterPump": (build_water_pump, ["speed.phi"]),
    "Modelica.Thermal.FluidHeatFlow.Examples.TwoTanks": (
        build_two_tanks,
        ["openTank1.H", "openTank1.m", "openTank2.H", "openTank2.m"],
    ),
    "Modelica.Fluid.Examples.Tanks.ThreeTanks": (
        build_three_tanks,
        {
            "tank1.level": "tank1.level",
            "tank2.level": "tank2.level",
            "tank3.level": "tank3.level",
            # the temperatures move by millikelvin (port kinetic energy, pipes' potential
            # energy): judged on that range, as the MSL tube does
            "tank1.medium.T": "tank1.T",
            "tank2.medium.T": "tank2.T",
            "tank3.medium.T": "tank3.T",
        },
    ),
}
