"""Connector types and ports, with Modelica connection semantics.

A connector type lists its variables, each with a role:

- ``potential``: equal across a connection (pressure, temperature, angle);
- ``flow``: sums to zero across a connection, positive into the component (mass flow, heat flow,
  torque);
- ``stream``: a quantity carried by the flow (specific enthalpy, composition). Each port carries the
  value the quantity would have if the flow left the component through it (``h_outflow``); the
  value arriving through the port is ``port.in_stream("h_outflow")``, defined by the connection
  (Modelica Language Specification 3.5, section 15.2: mixing of the outflows of the other ports
  weighted by their outgoing mass flow, regularised so that it is defined at zero flow);
- ``input`` / ``output``: causal real signals (controllers, sensors).

Domains defined here: rotational and translational mechanics, heat transfer, real signals, and a
fluid port (pressure; mass flow; specific enthalpy and burnt-gas fraction as stream variables).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca

from .errors import ModelDefinitionError

if TYPE_CHECKING:  # pragma: no cover - typing only
    from .base import Component

ROLES = ("potential", "flow", "stream", "input", "output")


@dataclass(frozen=True)
class ConnectorVariable:
    """One variable of a connector type: ``name``, ``role`` (see module doc), ``unit``, meaning."""

    name: str
    role: str
    unit: str
    description: str
    nominal: float = 1.0
    start: float = 0.0


class Connector:
    """Base of connector types. Subclasses set ``domain`` and ``variables``.

    Two ports can be connected when their connector types have the same ``domain``. Signal
    connectors (``RealInput``/``RealOutput``) share the domain ``signal``; a connection set of
    signals holds exactly one output.
    """

    domain: str = ""
    variables: tuple[ConnectorVariable, ...] = ()
    #: ports of this type must be connected unless the component says otherwise
    required_by_default: bool = False

    @classmethod
    def variable(cls, name: str) -> ConnectorVariable:
        for v in cls.variables:
            if v.name == name:
                return v
        raise KeyError(f"connector {cls.__name__} has no variable {name!r}")


class Flange(Connector):
    """Rotational flange: angle ``phi`` [rad] (potential), cut torque ``tau`` [N m] (flow)."""

    domain = "rotational"
    variables = (
        ConnectorVariable("phi", "potential", "rad", "absolute rotation angle of the flange"),
        ConnectorVariable("tau", "flow", "N.m", "cut torque in the flange, positive into it"),
    )


class TranslationalFlange(Connector):
    """Translational flange: position ``s`` [m] (potential), cut force ``f`` [N] (flow)."""

    domain = "translational"
    variables = (
        ConnectorVariable("s", "potential", "m", "absolute position of the flange"),
        ConnectorVariable("f", "flow", "N", "cut force in the flange, positive into it"),
    )


class HeatPort(Connector):
    """Heat port: temperature ``T`` [K] (potential), heat flow ``Q_flow`` [W] (flow, into it)."""

    domain = "thermal"
    variables = (
        ConnectorVariable("T", "potential", "K", "port temperature", nominal=300.0, start=300.0),
        ConnectorVariable("Q_flow", "flow", "W", "heat flow rate into the component"),
    )


class RealInput(Connector):
    """Real signal input ``u`` [unit of the signal]."""

    domain = "signal"
    required_by_default = True
    variables = (ConnectorVariable("u", "input", "1", "input signal"),)


class RealOutput(Connector):
    """Real signal output ``y`` [unit of the signal]."""

    domain = "signal"
    variables = (ConnectorVariable("y", "output", "1", "output signal"),)


class FluidPort(Connector):
    """Fluid port of a gas system.

    ``p`` [Pa] pressure (potential); ``m_flow`` [kg/s] mass flow into the component (flow);
    ``h_outflow`` [J/kg] specific enthalpy of the gas leaving through the port (stream);
    ``xb_outflow`` [kg/kg] burnt-gas mass fraction of the gas leaving through the port (stream).
    """

    domain = "fluid"
    variables = (
        ConnectorVariable("p", "potential", "Pa", "pressure", nominal=1e5, start=1e5),
        ConnectorVariable("m_flow", "flow", "kg/s", "mass flow rate into the component"),
        ConnectorVariable(
            "h_outflow", "stream", "J/kg", "specific enthalpy of outflowing gas", 1e5, 0.0
        ),
        ConnectorVariable(
            "xb_outflow", "stream", "kg/kg", "burnt-gas mass fraction of outflowing gas"
        ),
    )


class Port:
    """A port instance: a connector type attached to a component.

    Each connector variable becomes an attribute holding its symbol (``port.p``, ``port.m_flow``).
    For stream variables, :meth:`in_stream` gives the value arriving through the port.
    """

    def __init__(
        self, owner: Component, name: str, connector: type[Connector], required: bool | None
    ):
        if not (isinstance(connector, type) and issubclass(connector, Connector)):
            raise ModelDefinitionError(
                f"port {owner.name}.{name}: {connector!r} is not a Connector type"
            )
        self.owner = owner
        self.name = name
        self.connector = connector
        self.required = connector.required_by_default if required is None else bool(required)
        self.symbols: dict[str, ca.SX] = {}
        self.in_streams: dict[str, ca.SX] = {}
        for v in connector.variables:
            sym = ca.SX.sym(f"{owner.name}.{name}.{v.name}")
            self.symbols[v.name] = sym
            if v.role == "stream":
                self.in_streams[v.name] = ca.SX.sym(f"inStream({owner.name}.{name}.{v.name})")

    def __getattr__(self, item):
        symbols = self.__dict__.get("symbols", {})
        if item in symbols:
            return symbols[item]
        raise AttributeError(
            f"port {self.__dict__.get('name')!r} of connector "
            f"{getattr(self.__dict__.get('connector'), '__name__', '?')} has no variable {item!r}"
        )

    def in_stream(self, name: str) -> ca.SX:
        """Value of stream variable ``name`` flowing *into* the component through this port."""
        if name not in self.in_streams:
            raise ModelDefinitionError(
                f"in_stream({self.owner.name}.{self.name}.{name}): {name!r} is not a stream "
                f"variable of {self.connector.__name__}"
            )
        return self.in_streams[name]

    @property
    def path(self) -> str:
        """Dotted name of the port, relative to the top-level system once assembled."""
        names = []
        c = self.owner
        while c is not None and c.parent is not None:
            names.append(c.name)
            c = c.parent
        return (
            ".".join([*reversed(names), self.name]) if names else f"{self.owner.name}.{self.name}"
        )

    def __repr__(self) -> str:
        return f"<Port {self.owner.name}.{self.name}: {self.connector.__name__}>"


def compatible(a: type[Connector], b: type[Connector]) -> bool:
    """True when two connector types may be connected (same domain)."""
    return a.domain == b.domain and a.domain != ""
