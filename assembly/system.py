"""Systems: a networkx graph of component instances and connections, editable before assembly.

A :class:`System` is itself a :class:`~seatwin.components.base.Component`, so systems nest. Build
one by adding components and connecting their ports, then call :meth:`System.build` to obtain the
flattened, structurally analysed DAE (:class:`~seatwin.assembly.model.Model`).

Editing before assembly (the seed paper's Phase 2, and what discrepancy discovery uses to add
physics): :meth:`System.replace` a component, :meth:`System.insert` one into an existing
connection, :meth:`System.remove` one.
"""

from __future__ import annotations

import networkx as nx
from seatwin.components.base import Component, ModelDefinitionError
from seatwin.components.composite import Composite, PortRef
from seatwin.components.connectors import Port, compatible

from .errors import ConnectionError_

__all__ = ["PortRef", "System"]


class System(Composite):
    """A composition of components joined by connections (an acausal model), editable and
    buildable: :class:`~seatwin.components.composite.Composite` (``connect``) plus the graph
    view, editing and :meth:`build`.

    Example::

        sys = System("two_masses")
        m1 = sys.add(HeatCapacitor("mass1", C=15, T_start=373.15))
        m2 = sys.add(HeatCapacitor("mass2", C=15, T_start=273.15))
        g = sys.add(ThermalConductor("conduction", G=10))
        sys.connect(m1.port, g.port_a)
        sys.connect(g.port_b, m2.port)
        model = sys.build()
    """

    # ------------------------------------------------------------------ graph view
    @property
    def graph(self) -> nx.MultiGraph:
        """networkx view: nodes are child components, edges connections (``ports`` attribute)."""
        g = nx.MultiGraph(name=self.name)
        for name, comp in self._children.items():
            g.add_node(name, component=comp, type=type(comp).__name__)
        for ra, rb in self._connections:
            na = ra[0][0] if ra[0] else self.name
            nb = rb[0][0] if rb[0] else self.name
            for n in (na, nb):
                if n not in g:
                    g.add_node(n, component=self, type=type(self).__name__)
            g.add_edge(na, nb, ports=(self._name(ra), self._name(rb)))
        return g

    # ------------------------------------------------------------------ editing
    def remove(self, name: str) -> Component:
        """Remove a child component and every connection touching it; return it."""
        if name not in self._children:
            raise ModelDefinitionError(
                f"system {self.name!r} has no component {name!r} to remove; it has "
                f"{sorted(self._children)}"
            )
        comp = self._children.pop(name)
        comp.parent = None
        self._connections = [
            (a, b) for a, b in self._connections if not (a[0][:1] == (name,) or b[0][:1] == (name,))
        ]
        return comp

    def replace(self, name: str, component: Component) -> Component:
        """Replace child ``name`` by ``component``, keeping its connections (by port name).

        The replacement takes the name ``name``. Every port used by a connection must exist on the
        replacement with a compatible connector, or nothing is changed and the error lists them.
        """
        if name not in self._children:
            raise ModelDefinitionError(
                f"system {self.name!r} has no component {name!r} to replace; it has "
                f"{sorted(self._children)}"
            )
        old = self._children[name]
        problems = []
        for ra, rb in self._connections:
            for r in (ra, rb):
                if r[0][:1] != (name,):
                    continue
                if len(r[0]) > 1:
                    problems.append(
                        f"connection to inner port {self._name(r)} cannot be carried over"
                    )
                    continue
                old_port = old._ports[r[1]]
                new_port = component._ports.get(r[1])
                if new_port is None:
                    problems.append(
                        f"replacement {type(component).__name__} has no port {r[1]!r} used by "
                        f"connection {self._name(ra)} -- {self._name(rb)}; its ports are "
                        f"{sorted(component._ports)}"
                    )
                elif not compatible(old_port.connector, new_port.connector):
                    problems.append(
                        f"port {r[1]!r}: replacement has {new_port.connector.__name__}, the "
                        f"connection needs {old_port.connector.__name__}"
                    )
        if problems:
            raise ConnectionError_(f"cannot replace {self.name}.{name}", problems)
        old.parent = None
        component.name = name
        component.parent = self
        self._children[name] = component
        return component

    def insert(
        self,
        component: Component,
        between: tuple[Port, Port],
        ports: tuple[str, str] = ("port_a", "port_b"),
    ) -> Component:
        """Insert ``component`` into the existing connection ``between`` = (a, b).

        The connection a -- b becomes a -- component.ports[0] and component.ports[1] -- b. With
        ``ports=(name, None)`` the component is attached to the connection by one port (a sensor,
        or a heat loss on a manifold port), keeping a -- b.
        """
        a, b = between
        ra, rb = self._ref(a), self._ref(b)
        pair = (ra, rb) if (ra, rb) in self._connections else (rb, ra)
        if pair not in self._connections:
            raise ConnectionError_(
                f"cannot insert {component.name!r} in system {self.name!r}",
                [f"there is no connection {self._name(ra)} -- {self._name(rb)}"],
            )
        first, second = ports
        for pname in (p for p in ports if p is not None):
            if pname not in component._ports:
                raise ConnectionError_(
                    f"cannot insert {component.name!r}",
                    [f"it has no port {pname!r}; its ports are {sorted(component._ports)}"],
                )
        self.add(component)
        try:
            if second is None:
                self.connect(a, component._ports[first])
            else:
                self._connections.remove(pair)
                self.connect(a, component._ports[first])
                self.connect(component._ports[second], b)
        except Exception:
            self.remove(component.name)
            if pair not in self._connections:
                self._connections.append(pair)
            raise
        return component

    # ------------------------------------------------------------------ assembly
    def check(self) -> list[str]:
        """Every problem found before any solve, as a list of messages (empty if none)."""
        from .flatten import flatten

        try:
            flatten(self, check_only=True)
        except ConnectionError_ as err:
            return err.problems
        return []

    def build(self, **options):
        """Flatten, check and analyse the system; return the assembled :class:`Model`."""
        from .model import Model

        return Model(self, **options)
