"""Lumped heat transfer (Modelica.Thermal.HeatTransfer analogues). Temperatures in K, heat in W."""

from __future__ import annotations

from .base import Component
from .connectors import HeatPort, RealInput, RealOutput


class HeatCapacitor(Component):
    """Lumped thermal capacity: C dT/dt = port.Q_flow, port.T = T."""

    def __init__(self, name, C=1.0, T_start=293.15, T_fixed=True):
        super().__init__(name)
        C_ = self.parameter("C", C, "J/K", "heat capacity", bounds="(0, inf)")
        self.port = self.add_port("port", HeatPort)
        T = self.state("T", T_start, "K", "temperature of the mass", fixed=T_fixed, nominal=300.0)
        self.equation(self.port.T, T, "port.T = T")
        self.equation(C_ * self.der(T), self.port.Q_flow, "C dT/dt = Q_flow")


class ThermalConductor(Component):
    """Lumped conduction: Q_flow = G (port_a.T - port_b.T), from a to b."""

    def __init__(self, name, G=1.0):
        super().__init__(name)
        G_ = self.parameter("G", G, "W/K", "thermal conductance", bounds=(0.0, None))
        self.port_a = self.add_port("port_a", HeatPort, required=True)
        self.port_b = self.add_port("port_b", HeatPort, required=True)
        Q = self.algebraic("Q_flow", "W", "heat flow from port_a to port_b")
        self.equation(Q, G_ * (self.port_a.T - self.port_b.T), "Q_flow = G dT")
        self.equation(self.port_a.Q_flow, Q, "port_a.Q_flow = Q_flow")
        self.equation(self.port_b.Q_flow, -Q, "port_b.Q_flow = -Q_flow")


class FixedTemperature(Component):
    """Fixed temperature boundary: port.T = T."""

    def __init__(self, name, T=293.15):
        super().__init__(name)
        T_ = self.parameter("T", T, "K", "fixed temperature", bounds="(0, inf)")
        self.port = self.add_port("port", HeatPort, required=True)
        self.equation(self.port.T, T_, "port.T = T")


class FixedHeatFlow(Component):
    """Fixed heat flow into the connected component: port.Q_flow = -Q_flow."""

    def __init__(self, name, Q_flow=0.0):
        super().__init__(name)
        Q = self.parameter("Q_flow", Q_flow, "W", "heat flow delivered to the connected port")
        self.port = self.add_port("port", HeatPort, required=True)
        self.equation(self.port.Q_flow, -Q, "port.Q_flow = -Q_flow")


class PrescribedHeatFlow(Component):
    """Heat flow from a signal [W] into the connected component."""

    def __init__(self, name):
        super().__init__(name)
        self.Q_flow = self.add_port("Q_flow", RealInput)
        self.port = self.add_port("port", HeatPort, required=True)
        self.equation(self.port.Q_flow, -self.Q_flow.u, "port.Q_flow = -Q_flow")


class TemperatureSensor(Component):
    """Ideal temperature sensor: T = port.T [K], no heat flow through the sensor."""

    def __init__(self, name):
        super().__init__(name)
        self.port = self.add_port("port", HeatPort, required=True)
        self.T = self.add_port("T", RealOutput)
        self.equation(self.port.Q_flow, 0.0, "port.Q_flow = 0")
        self.equation(self.T.y, self.port.T, "T = port.T")


class PrescribedTemperature(Component):
    """Temperature boundary from a signal [K]: port.T = T."""

    def __init__(self, name):
        super().__init__(name)
        self.T = self.add_port("T", RealInput)
        self.port = self.add_port("port", HeatPort, required=True)
        self.equation(self.port.T, self.T.u, "port.T = T")


class Convection(Component):
    """Convective heat transfer with the conductance from a signal (Modelica.Thermal.
    HeatTransfer.Components.Convection): Q_flow = Gc (solid.T - fluid.T) [W], from ``solid`` to
    ``fluid``; ``Gc`` [W/K] a RealInput."""

    def __init__(self, name):
        super().__init__(name)
        self.Gc = self.add_port("Gc", RealInput)
        self.solid = self.add_port("solid", HeatPort, required=True)
        self.fluid = self.add_port("fluid", HeatPort, required=True)
        Q = self.algebraic("Q_flow", "W", "heat flow from solid to fluid")
        self.equation(Q, self.Gc.u * (self.solid.T - self.fluid.T), "Q_flow = Gc dT")
        self.equation(self.solid.Q_flow, Q, "solid.Q_flow = Q_flow")
        self.equation(self.fluid.Q_flow, -Q, "fluid.Q_flow = -Q_flow")
