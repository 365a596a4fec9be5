"""Composite components: components made of child components joined by connections.

A :class:`Composite` adds ``connect`` (Modelica ``connect(a, b)``) to the component base, so a
library component built from other components (a finite-volume pipe of volumes and
restrictions, a cylinder unit) is declared in the component layer.  The assembly layer's
:class:`~seatwin.assembly.system.System` is a Composite that can also be edited and built.
"""

from __future__ import annotations

from .base import Component
from .connectors import Port, compatible
from .errors import ConnectionError_

__all__ = ["Composite", "PortRef"]

PortRef = tuple[tuple[str, ...], str]  # (path of the owning component below the system, port name)


class Composite(Component):
    """A component made of child components (:meth:`add`) joined by connections
    (:meth:`connect`); :meth:`expose` makes a child's port one of its own."""

    # ------------------------------------------------------------------ connections
    def _ref(self, port: Port) -> PortRef:
        if not isinstance(port, Port):
            raise ConnectionError_(
                f"connect() in system {self.name!r}", [f"{port!r} is not a port"]
            )
        if port.owner is self:
            return ((), port.name)
        path = self._path_to(port.owner)
        if path is None:
            raise ConnectionError_(
                f"connect() in system {self.name!r}",
                [
                    f"port {port.owner.name}.{port.name} belongs to a component that is not part "
                    f"of this system: add {port.owner.name!r} first"
                ],
            )
        # name the port as seen from the owner (an exposed port keeps its inner owner)
        return (path, port.name)

    def resolve(self, ref: PortRef) -> Port:
        """The Port object a reference points to (raises naming the missing piece)."""
        path, port_name = ref
        comp: Component = self
        for name in path:
            if name not in comp._children:
                raise ConnectionError_(
                    f"system {self.name!r}",
                    [f"no component {'.'.join(path)!r} (missing {name!r})"],
                )
            comp = comp._children[name]
        if port_name not in comp._ports:
            raise ConnectionError_(
                f"system {self.name!r}",
                [
                    f"component {'.'.join(path) or self.name!r} ({type(comp).__name__}) has no "
                    f"port {port_name!r}; its ports are {sorted(comp._ports)}"
                ],
            )
        return comp._ports[port_name]

    @staticmethod
    def _name(ref: PortRef) -> str:
        return ".".join([*ref[0], ref[1]])

    def _check_compatible(self, a: Port, b: Port, ra: PortRef, rb: PortRef) -> None:
        if not compatible(a.connector, b.connector):
            raise ConnectionError_(
                f"cannot connect in system {self.name!r}",
                [
                    f"{self._name(ra)} is a {a.connector.__name__} ({a.connector.domain}) port and "
                    f"{self._name(rb)} a {b.connector.__name__} ({b.connector.domain}) port: "
                    "only ports of the same domain can be connected"
                ],
            )
        roles = {v.role for v in a.connector.variables} | {v.role for v in b.connector.variables}
        if a.connector is b.connector and "output" in roles:
            raise ConnectionError_(
                f"cannot connect in system {self.name!r}",
                [
                    f"{self._name(ra)} and {self._name(rb)} are both signal outputs: connect an "
                    "output to inputs"
                ],
            )

    def connect(self, a: Port, b: Port) -> None:
        """Connect two ports (Modelica ``connect(a, b)``)."""
        ra, rb = self._ref(a), self._ref(b)
        if ra == rb:
            raise ConnectionError_(
                f"cannot connect in system {self.name!r}",
                [f"port {self._name(ra)} connected to itself"],
            )
        self._check_compatible(a, b, ra, rb)
        if (ra, rb) in self._connections or (rb, ra) in self._connections:
            return
        self._connections.append((ra, rb))

    @property
    def connections(self) -> list[tuple[str, str]]:
        """Connections of this level as pairs of dotted port names."""
        return [(self._name(a), self._name(b)) for a, b in self._connections]

    @property
    def connection_refs(self) -> list[tuple[PortRef, PortRef]]:
        """Connections of this level as pairs of port references ``((path...), port)``, the form
        :meth:`resolve` takes (a copy)."""
        return list(self._connections)

    @staticmethod
    def ref_name(ref: PortRef) -> str:
        """Dotted name of a port reference ``((path...), port)``."""
        return ".".join([*ref[0], ref[1]])

    def is_connected(self, port: Port) -> bool:
        """True when ``port`` appears in a connection of this system."""
        r = self._ref(port)
        return any(r in pair for pair in self._connections)
