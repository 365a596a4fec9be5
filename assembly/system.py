"""Systems: a networkx graph of component instances and connections, editable before assembly.

A :class:`System` is itself a :class:`~seatwin.components.base.Component`, so systems nest. Build
one by adding components and connecting their ports, then call :meth:`System.build` to obtain the
flattened, structurally analysed DAE (:class:`~seatwin.assembly.model.Model`).

Editing before assembly (the seed paper's Phase 2, and what discrepancy discovery uses to add
physics): :meth:`System.replace` a component, :meth:`System.insert` one into an existing
connection, :meth:`System.remove` one.
"""

from __future__ import annotations

from collections.abc import Iterable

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
        self.edits.append(f"removed {name} ({type(comp).__name__})")
        self._connections = [
            (a, b) for a, b in self._connections if not (a[0][:1] == (name,) or b[0][:1] == (name,))
        ]
        return comp

    def _level(self, name: str) -> tuple[Component, str]:
        """The subsystem holding the dotted child ``name`` and its local name."""
        *path, last = name.split(".")
        comp: Component = self
        for i, part in enumerate(path):
            if part not in comp._children:
                raise ModelDefinitionError(
                    f"system {self.name!r} has no component {'.'.join(path[: i + 1])!r}; "
                    f"{comp.name!r} has {sorted(comp._children)}"
                )
            comp = comp._children[part]
        return comp, last

    def replace(
        self,
        name: str,
        component: Component,
        carry_parameters: bool | Iterable[str] = True,
    ) -> Component:
        """Replace the component ``name`` (dotted for a nested one: ``"unit3.cyl"``) by
        ``component``, keeping its connections and exposed ports (by port name) and its
        parameter values.

        The replacement takes the name's last part. Every port that a connection or an exposure
        (a subsystem's port such as ``unit3.flange``) uses must exist on the replacement with a
        compatible connector, or nothing is changed and the error lists them.

        ``carry_parameters``: ``True`` (default) gives every parameter the replacement shares
        by name with the replaced component the replaced one's value and provenance (the
        parameter file's values survive the edit); an iterable carries only the parameters it
        names; ``False`` keeps the replacement's own (constructor) values. A carried parameter
        must have the same unit. Parameters of the replacement that the replaced component did
        not have keep the replacement's values; :attr:`edits` records what was carried and what
        was not. A replacement at a dotted name that is a sub-model slot of a component
        (``"unit3.cyl.combustion"``, see :meth:`~seatwin.components.engine.Cylinder.with_submodels`)
        rebuilds that component with the new sub-model.
        """
        parent, local = self._level(name)
        if local not in parent._children:
            owner = parent.parent if parent is not self else None
            slots = getattr(parent, "submodels", None)
            if slots is not None and local in slots and owner is not None:
                rebuilt = parent.with_submodels(**{local: component})
                where = name.rsplit(".", 1)[0]
                return self.replace(where, rebuilt, carry_parameters)
            raise ModelDefinitionError(
                f"system {self.name!r} has no component {name!r} to replace; "
                f"{parent.name!r} has {sorted(parent._children)}"
                + (f" and the sub-models {sorted(slots)}" if slots else "")
            )
        if component.parent is not None:
            raise ModelDefinitionError(
                f"cannot replace {name}: the replacement {component.name!r} already belongs to "
                f"{component.parent.name!r}; give a new component"
            )
        old = parent._children[local]
        problems = self._replacement_problems(parent, local, old, component)
        carried, kept = [], []
        if carry_parameters is not False:
            wanted = None if carry_parameters is True else set(carry_parameters)
            if wanted is not None:
                missing = sorted(wanted - (set(old._parameters) & set(component._parameters)))
                if missing:
                    problems.append(
                        f"carry_parameters names {missing}, which the replaced and the "
                        "replacement component do not both have"
                    )
            for pname, new_par in component._parameters.items():
                old_par = old._parameters.get(pname)
                if old_par is None or (wanted is not None and pname not in wanted):
                    kept.append(pname)
                    continue
                if old_par.unit != new_par.unit:
                    problems.append(
                        f"parameter {pname!r} is in {old_par.unit!r} on the replaced component and "
                        f"in {new_par.unit!r} on the replacement: pass carry_parameters without it"
                    )
                    continue
                carried.append((new_par, old_par))
        else:
            kept = list(component._parameters)
        if problems:
            raise ConnectionError_(f"cannot replace {self.name}.{name}", problems)
        for new_par, old_par in carried:
            new_par.value = old_par.value
            new_par.provenance = old_par.provenance
        old.parent = None
        component.name = local
        component.parent = parent
        parent._children[local] = component
        level: Component | None = parent
        while level is not None:  # subsystems re-point the ports they expose
            level._repoint_exposed()
            level = level.parent
        self.edits.append(
            f"replaced {name} ({type(old).__name__}) by {type(component).__name__}: "
            f"{len(carried)} parameter values carried"
            + (f"; replacement's own values for {kept}" if kept else "")
        )
        return component

    def _replacement_problems(self, parent, local, old, component) -> list[str]:
        """Ports used by connections and exposures of every level above ``old`` that the
        replacement lacks or has with an incompatible connector."""
        problems = []
        level, rel = parent, (local,)
        while level is not None:
            used = []
            for ra, rb in level._connections:
                for r in (ra, rb):
                    if r[0][: len(rel)] == rel:
                        used.append((r, f"connection {self._name(ra)} -- {self._name(rb)}"))
            for ename, (path, port) in level._exposed.items():
                if path[: len(rel)] == rel:
                    used.append(((path, port), f"exposed port {level.name}.{ename}"))
            for (path, pname), what in used:
                if len(path) > len(rel):
                    inner = ".".join([*path[len(rel) :], pname])
                    try:
                        target = component
                        for part in path[len(rel) :]:
                            target = target._children[part]
                        target._ports[pname]
                    except KeyError:
                        problems.append(
                            f"{what} uses the inner port {inner} of {local!r}, which the "
                            f"replacement {type(component).__name__} does not have"
                        )
                    continue
                old_port = old._ports[pname]
                new_port = component._ports.get(pname)
                if new_port is None:
                    problems.append(
                        f"replacement {type(component).__name__} has no port {pname!r} used by "
                        f"{what}; its ports are {sorted(component._ports)}"
                    )
                elif not compatible(old_port.connector, new_port.connector):
                    problems.append(
                        f"port {pname!r} ({what}): the replacement has "
                        f"{new_port.connector.__name__}, the connection needs "
                        f"{old_port.connector.__name__}"
                    )
            rel = (level.name, *rel)
            level = level.parent
        return problems

    @property
    def edits(self) -> list[str]:
        """What :meth:`replace`, :meth:`insert` and :meth:`remove` changed, in order."""
        if "_edits" not in self.__dict__:
            self._edits: list[str] = []
        return self._edits

    def insert(
        self,
        component: Component,
        between: tuple[Port, Port],
        ports: tuple[str, str | None] = ("port_a", "port_b"),
    ) -> Component:
        """Insert ``component`` into the existing connection ``between`` = (a, b).

        The connection a -- b becomes a -- component.ports[0] and component.ports[1] -- b. With
        ``ports=(name, None)`` the component is attached to the connection by one port (a
        sensor, or a heat flow on a heat connection), keeping a -- b. The connection may lie in
        a subsystem (``unit3``: the cylinder's exhaust to its valve); the component is then
        added to that subsystem, so that per-cylinder physics stays inside its unit (the
        cylinder symmetry of the periodic solver needs every unit to have the same structure).

        Attaching a third *fluid* port to a fluid connection mixes the streams of three members
        (regularised upwind mixing: several more algebraic unknowns and a harder start); join
        extra flow paths at a free port instead (a cylinder's ``leak`` port, a volume's spare
        ports) and heat paths at a ``heat_port``.
        """
        a, b = between
        level = self._connection_level(a, b)
        if level is not self:
            return level.insert(component, between, ports)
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
        self.edits.append(
            f"inserted {component.name} ({type(component).__name__}) into "
            f"{self._name(ra)} -- {self._name(rb)}"
        )
        return component

    def _connection_level(self, a: Port, b: Port) -> System:
        """The (sub)system whose connections hold a -- b (this one if none does)."""
        todo: list[Component] = [self]
        while todo:
            level = todo.pop(0)
            if isinstance(level, System) and level._path_to(a.owner) is not None:
                try:
                    ra, rb = level._ref(a), level._ref(b)
                except ConnectionError_:
                    ra = rb = None
                if ra is not None and (
                    (ra, rb) in level._connections or (rb, ra) in level._connections
                ):
                    return level
            todo.extend(level._children.values())
        return self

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
