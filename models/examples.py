"""Small example systems built only from library components.

The Modelica Standard Library examples reproduced here double as conformance tests of the core
against the Modelica Association's reference results (``shared/conformance/msl``).
"""

from __future__ import annotations

from seatwin.assembly import System
from seatwin.components.mechanics import Damper, Fixed, IdealGear, Inertia, Spring, Torque
from seatwin.components.signals import Sine
from seatwin.components.thermal import HeatCapacitor, TemperatureSensor, ThermalConductor

from .msl_liquid import MSL_LIQUID_CASES


def build_first() -> System:
    """Modelica.Mechanics.Rotational.Examples.First: a driven drive train with an ideal gear.

    A sine torque (10 N m, 5 Hz) drives inertia1 (0.1 kg m2) through an ideal gear (ratio 10) into
    inertia2 (2 kg m2) and, through a spring (1e4 N m/rad), inertia3 (2 kg m2); a damper (10 N m s/
    rad) ties inertia2 to the housing. The gear couples two inertias rigidly: the DAE has index 3
    and is solved after Pantelides index reduction.
    """
    s = System("First")
    fixed = s.add(Fixed("fixed"))
    sine = s.add(Sine("sine", amplitude=10.0, f=5.0))
    torque = s.add(Torque("torque"))
    inertia1 = s.add(Inertia("inertia1", J=0.1))
    gear = s.add(IdealGear("idealGear", ratio=10.0))
    inertia2 = s.add(Inertia("inertia2", J=2.0, phi_fixed=True, w_fixed=True))
    spring = s.add(Spring("spring", c=1e4, phi_rel_fixed=True))
    inertia3 = s.add(Inertia("inertia3", J=2.0, w_fixed=True))
    damper = s.add(Damper("damper", d=10.0))
    s.connect(sine.y, torque.tau)
    s.connect(torque.flange, inertia1.flange_a)
    s.connect(inertia1.flange_b, gear.flange_a)
    s.connect(gear.flange_b, inertia2.flange_a)
    s.connect(inertia2.flange_b, spring.flange_a)
    s.connect(spring.flange_b, inertia3.flange_a)
    s.connect(damper.flange_a, inertia2.flange_b)
    s.connect(damper.flange_b, fixed.flange)
    return s


def build_two_masses() -> System:
    """Modelica.Thermal.HeatTransfer.Examples.TwoMasses: two capacities equalising through G.

    C = 15 J/K each, T(0) = 373.15 K and 273.15 K, conductance G = 10 W/K; two ideal temperature
    sensors. Analytic solution: T1 - T2 = (T1(0) - T2(0)) exp(-2 G t / C).
    """
    s = System("TwoMasses")
    m1 = s.add(HeatCapacitor("mass1", C=15.0, T_start=373.15))
    m2 = s.add(HeatCapacitor("mass2", C=15.0, T_start=273.15))
    g = s.add(ThermalConductor("conduction", G=10.0))
    t1 = s.add(TemperatureSensor("Tsensor1"))
    t2 = s.add(TemperatureSensor("Tsensor2"))
    s.connect(m1.port, g.port_a)
    s.connect(g.port_b, m2.port)
    s.connect(m1.port, t1.port)
    s.connect(m2.port, t2.port)
    return s


#: conformance cases: name (the reference file shared/conformance/msl/<name>.csv) -> builder and
#: compared columns (reference column names, or a mapping reference column -> model variable)
MSL_CASES = {
    "Modelica.Mechanics.Rotational.Examples.First": (
        build_first,
        ["damper.phi_rel", "damper.w_rel", "inertia3.phi", "inertia3.w"],
    ),
    "Modelica.Thermal.HeatTransfer.Examples.TwoMasses": (
        build_two_masses,
        ["mass1.T", "mass2.T"],
    ),
}

MSL_CASES.update(MSL_LIQUID_CASES)


def run_msl_case(case: str, **simulate_options):
    """Simulate one conformance case on its reference's time grid and compare it.

    Returns ``(comparisons, seconds)``: one
    :class:`~seatwin.assembly.conformance.ColumnComparison` per compared column (error relative
    to the reference column's range, the MSL tolerance 2e-3) and the wall time of build and run.
    """
    import time

    from seatwin.assembly.conformance import compare, read_reference, shared_dir

    builder, columns = MSL_CASES[case]
    t0 = time.perf_counter()
    ref = read_reference(shared_dir() / "conformance" / "msl" / f"{case}.csv")
    variables = list(columns.values()) if isinstance(columns, dict) else list(columns)
    sim = (
        builder().build().simulate(ref["time"].to_numpy(), variables=variables, **simulate_options)
    )
    return compare(sim, ref, columns), time.perf_counter() - t0
