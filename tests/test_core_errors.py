"""Every class of structural and input error names its culprit."""

import math

import numpy as np
import pytest
from seatwin.assembly import (
    AssemblyError,
    ConvergenceError,
    InitializationError,
    ParameterError,
    StructuralError,
    System,
)
from seatwin.assembly.errors import ConnectionError_
from seatwin.components.base import Component, ModelDefinitionError
from seatwin.components.connectors import HeatPort, RealInput, RealOutput
from seatwin.components.mechanics import Inertia
from seatwin.components.signals import Constant, Gain
from seatwin.components.thermal import FixedTemperature, HeatCapacitor, ThermalConductor


def test_unconnected_required_port_is_named():
    s = System("s")
    s.add(ThermalConductor("wall", G=1.0))
    s.add(HeatCapacitor("mass", C=1.0))
    s.connect(s["mass"].port, s["wall"].port_a)
    with pytest.raises(AssemblyError, match=r"port wall\.port_b .* not connected"):
        s.build()
    assert any("wall.port_b" in p for p in s.check())


def test_incompatible_connectors_named_at_connect():
    s = System("s")
    c = s.add(HeatCapacitor("mass", C=1.0))
    j = s.add(Inertia("shaft", J=1.0))
    with pytest.raises(ConnectionError_, match=r"mass\.port is a HeatPort .* shaft\.flange_a"):
        s.connect(c.port, j.flange_a)


def test_two_signal_outputs_rejected():
    s = System("s")
    a = s.add(Constant("a"))
    b = s.add(Constant("b"))
    with pytest.raises(ConnectionError_, match="both signal outputs"):
        s.connect(a.y, b.y)


def test_signal_input_without_output():
    s = System("s")
    g1 = s.add(Gain("g1"))
    g2 = s.add(Gain("g2"))
    s.connect(g1.u, g2.u)
    with pytest.raises(AssemblyError, match=r"no output"):
        s.build()


def test_duplicate_names():
    s = System("s")
    s.add(HeatCapacitor("mass"))
    with pytest.raises(ModelDefinitionError, match="'mass'"):
        s.add(HeatCapacitor("mass"))

    class Twice(Component):
        def __init__(self):
            super().__init__("twice")
            self.parameter("k", 1.0, "1", "a")
            self.algebraic("k", "1", "b")

    with pytest.raises(ModelDefinitionError, match="already has a parameter"):
        Twice()


def test_parameter_out_of_bounds_at_build_and_at_solve():
    s = System("s")
    s.add(HeatCapacitor("mass", C=-1.0))
    with pytest.raises(
        AssemblyError,
        match=r"mass\.C \(HeatCapacitor\) = -1 J/K is outside its admissible range \(0, inf\)",
    ):
        s.build()
    s2 = System("s2")
    s2.add(HeatCapacitor("mass", C=1.0))
    model = s2.build()
    with pytest.raises(
        ParameterError, match=r"mass\.C \(HeatCapacitor\) = -2 J/K is outside its admissible range"
    ):
        model.simulate([0, 1], params={"mass.C": -2.0})
    with pytest.raises(ParameterError, match=r"close matches: mass\.C"):
        model.simulate([0, 1], params={"mass.CC": 2.0})
    with pytest.raises(ParameterError, match="outside"):
        model.simulate([0, 1], params={"mass.C": math.nan})


def test_over_determined_names_equations():
    """Two fixed temperatures on one node: one equation too many."""
    s = System("s")
    c = s.add(HeatCapacitor("mass"))
    a = s.add(FixedTemperature("a", T=300.0))
    b = s.add(FixedTemperature("b", T=310.0))
    s.connect(a.port, c.port)
    s.connect(b.port, c.port)
    with pytest.raises(StructuralError) as err:
        s.build()
    msg = str(err.value)
    assert "over-determined" in msg
    # the redundant connection equation ties one fixed source's value to the other's
    assert "ties the known value b.T to the known value a.T" in msg


class Floating(Component):
    """A component with a variable no equation determines."""

    def __init__(self, name):
        super().__init__(name)
        self.algebraic("lost", "1", "a variable without an equation")
        self.port = self.add_port("port", HeatPort)
        self.equation(self.port.Q_flow, 0.0, "no heat flow")


def test_under_determined_names_variables():
    s = System("s")
    f = s.add(Floating("float"))
    c = s.add(HeatCapacitor("mass"))
    s.connect(f.port, c.port)
    with pytest.raises(StructuralError, match=r"under-determined: the variables \[float\.lost\]"):
        s.build()


class InputConstraint(Component):
    """Forces a state to follow an external input: needs differentiating the input."""

    def __init__(self, name):
        super().__init__(name)
        self.input("target", "K", "wanted temperature")
        self.port = self.add_port("port", HeatPort)
        self.equation(self.port.T, self["target"], "port.T = target")


def test_high_index_through_input_is_named():
    s = System("s")
    c = s.add(HeatCapacitor("mass"))
    k = s.add(InputConstraint("force"))
    s.connect(c.port, k.port)
    with pytest.raises(StructuralError, match=r"involves the input force\.target"):
        s.build()


class Cubic(Component):
    """x^2 + 1 = 0 has no real root: Newton must fail and say where."""

    def __init__(self, name):
        super().__init__(name)
        x = self.algebraic("x", "1", "unknown", start=0.5)
        self.equation(x * x + 1.0, 0.0, "x^2 + 1 = 0")


def test_non_converging_solve_names_equation_and_keeps_iterate():
    s = System("s")
    s.add(Cubic("bad"))
    model = s.build()
    with pytest.raises(ConvergenceError, match=r"bad: x\^2 \+ 1 = 0") as err:
        model.steady_state()
    assert err.value.partial is not None


def test_conflicting_initial_conditions():
    """A spring between two inertias whose angles are both fixed, and phi_rel fixed too."""
    from seatwin.components.mechanics import Spring

    s = System("s")
    a = s.add(Inertia("a", J=1.0, phi_fixed=True, w_fixed=True, phi_start=0.0))
    b = s.add(Inertia("b", J=1.0, phi_fixed=True, w_fixed=True, phi_start=1.0))
    k = s.add(Spring("k", c=1.0, phi_rel_fixed=True, phi_rel_start=0.0))
    s.connect(a.flange_b, k.flange_a)
    s.connect(k.flange_b, b.flange_a)
    model = s.build()
    with pytest.raises(InitializationError, match=r"conflicting initial conditions.*k\.phi_rel"):
        model.initialize()


def test_bad_time_grid():
    s = System("s")
    s.add(HeatCapacitor("mass"))
    model = s.build()
    with pytest.raises(ValueError, match="strictly increasing"):
        model.simulate(np.array([0.0, 0.0, 1.0]))


def test_invalid_names():
    with pytest.raises(ModelDefinitionError, match="invalid component name"):
        HeatCapacitor("bad.name")


def test_unconnected_signal_input():
    s = System("s")
    s.add(Gain("g"))
    with pytest.raises(AssemblyError, match=r"port g\.u \(RealInput\)"):
        s.build()


def test_unused_output_port_is_fine():
    s = System("s")
    c = s.add(Constant("c", k=2.0))
    g = s.add(Gain("g", k=3.0))
    s.connect(c.y, g.u)
    model = s.build()
    assert model.initialize()["g.y.y"] == pytest.approx(6.0)
    assert RealInput.required_by_default and not RealOutput.required_by_default
