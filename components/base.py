"""Component base: parameters, variables, ports and equations declared as CasADi expressions.

A component knows its parameters, variables, ports and equations, and nothing about solvers. It is
written the way Modelica or ModelingToolkit components are::

    class HeatCapacitor(Component):
        def __init__(self, name, C=15.0, T_start=293.15):
            super().__init__(name)
            C = self.parameter("C", C, "J/K", "heat capacity", bounds=(0.0, None))
            T = self.state("T", T_start, "K", "temperature of the lumped mass")
            port = self.add_port("port", HeatPort)
            self.equation(port.T, T, "port temperature")
            self.equation(C * self.der(T), port.Q_flow, "energy balance C dT/dt = Q_flow")

Symbols are CasADi ``SX`` scalars. Every parameter stays symbolic, so one assembled model serves a
whole study with new parameter values and no rebuild. ``time`` (the global simulation time, s) is
available to every component as :data:`TIME`.
"""

from __future__ import annotations

import keyword
import math
import re
from dataclasses import dataclass, field

import casadi as ca

from .connectors import Connector, Port
from .errors import ModelDefinitionError

#: Global simulation time [s], shared by all components.
TIME = ca.SX.sym("time")

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")

VARIABLE_KINDS = ("state", "algebraic", "input", "output")


def check_name(name: str, what: str, where: str = "") -> str:
    """Return ``name`` if it is a valid identifier, else raise naming ``what`` and ``where``."""
    if not isinstance(name, str) or not _NAME.match(name) or keyword.iskeyword(name):
        loc = f" in {where}" if where else ""
        raise ModelDefinitionError(
            f"invalid {what} name {name!r}{loc}: use letters, digits and underscores, "
            "starting with a letter (dots separate hierarchy levels and are added by seatwin)"
        )
    return name


def parse_bounds(bounds, where: str = "") -> tuple[float | None, float | None, bool, bool]:
    """``(lower, upper, lower_open, upper_open)`` of an admissible range.

    ``bounds`` is a pair ``(lower, upper)`` of a closed interval (``None``: unbounded), or an
    interval in mathematical notation, ``"(0, inf)"``, ``"[0, 1]"``, ``"(0, 1]"``, ``"[-inf, 5)"``
    (a bracket includes its end, a parenthesis excludes it; an infinite end is always open:
    every parameter value must be finite).
    """
    where = f" of {where}" if where else ""
    if isinstance(bounds, str):
        text = bounds.strip()
        m = re.fullmatch(r"([\[(])\s*([^,]+?)\s*,\s*([^,]+?)\s*([\])])", text)
        if not m:
            raise ModelDefinitionError(
                f"bounds{where} {bounds!r}: write an interval such as '(0, inf)' or '[0, 1]'"
            )
        try:
            lo, hi = float(m.group(2)), float(m.group(3))
        except ValueError:
            raise ModelDefinitionError(
                f"bounds{where} {bounds!r}: the ends must be numbers"
            ) from None
        lo_open, hi_open = m.group(1) == "(", m.group(4) == ")"
    else:
        try:
            lo, hi = bounds
        except (TypeError, ValueError):
            raise ModelDefinitionError(
                f"bounds{where} {bounds!r}: give (lower, upper) or an interval such as '(0, inf)'"
            ) from None
        lo = -math.inf if lo is None else float(lo)
        hi = math.inf if hi is None else float(hi)
        lo_open = hi_open = False
    if math.isnan(lo) or math.isnan(hi) or lo == math.inf or hi == -math.inf:
        raise ModelDefinitionError(f"bounds{where} {bounds!r}: not an interval of real numbers")
    if lo > hi or (lo == hi and (lo_open or hi_open)):
        raise ModelDefinitionError(f"bounds{where} {bounds!r}: the interval is empty")
    return (
        None if lo == -math.inf else lo,
        None if hi == math.inf else hi,
        lo_open or lo == -math.inf,
        hi_open or hi == math.inf,
    )


def format_range(lo, hi, lo_open, hi_open) -> str:
    """The interval in mathematical notation, e.g. ``(0, inf)``, ``[0, 1]``."""
    a = "-inf" if lo is None else f"{lo:g}"
    b = "inf" if hi is None else f"{hi:g}"
    return f"{'(' if lo_open or lo is None else '['}{a}, {b}{')' if hi_open or hi is None else ']'}"


@dataclass
class Parameter:
    """A real, symbolic model parameter.

    Attributes: ``name`` local name; ``value`` default value in SI units; ``unit``; ``description``;
    ``bounds`` (lower, upper), ``None`` meaning unbounded, with ``open_bounds`` (lower open,
    upper open) saying whether each end is excluded (the admissible range, :attr:`range_text`);
    ``provenance`` where the value comes from (e.g. "estimated: typical medium-speed engine");
    ``sym`` its CasADi symbol. Every admissible value is finite.
    """

    name: str
    value: float
    unit: str
    description: str
    bounds: tuple[float | None, float | None] = (None, None)
    provenance: str = ""
    sym: ca.SX = field(default=None, repr=False)
    owner: Component | None = field(default=None, repr=False)
    open_bounds: tuple[bool, bool] = (True, True)

    def in_bounds(self, value: float) -> bool:
        """True when ``value`` is finite and lies inside the admissible range."""
        try:
            value = float(value)
        except (TypeError, ValueError):
            return False
        if not math.isfinite(value):
            return False
        lo, hi = self.bounds
        lo_open, hi_open = self.open_bounds
        if lo is not None and (value < lo or (lo_open and value == lo)):
            return False
        return not (hi is not None and (value > hi or (hi_open and value == hi)))

    @property
    def range_text(self) -> str:
        """The admissible range in mathematical notation, e.g. ``(0, inf)``."""
        return format_range(*self.bounds, *self.open_bounds)

    def range_error(self, name: str, value, where: str = "") -> str:
        """The message for an inadmissible ``value`` of this parameter (full dotted ``name``)."""
        owner = f" ({type(self.owner).__name__})" if self.owner is not None else ""
        try:
            shown = f"{float(value):g}"
        except (TypeError, ValueError):
            shown = repr(value)
        return (
            f"{where}parameter {name}{owner} = {shown} {self.unit} is outside its admissible "
            f"range {self.range_text} ({self.description}): give a value in that range"
        )


@dataclass
class Variable:
    """A time-dependent model variable.

    ``kind`` is one of ``state`` (its time derivative appears through :meth:`Component.der`),
    ``algebraic``, ``input`` (given from outside the system at run time) or ``output`` (an
    algebraic variable reported as a model output). ``start`` is the start value (initial value of
    a state when ``fixed``, otherwise a guess for the solver); ``nominal`` its order of magnitude
    (used for scaling and tolerances).
    """

    name: str
    kind: str
    unit: str
    description: str
    start: float = 0.0
    fixed: bool = False
    nominal: float = 1.0
    sym: ca.SX = field(default=None, repr=False)
    owner: Component | None = field(default=None, repr=False)


@dataclass
class Equation:
    """A residual ``lhs - rhs`` that must vanish, with a label naming it in error messages."""

    residual: ca.SX
    label: str
    owner: Component | None = field(default=None, repr=False)


class Component:
    """Base of every model component and of hierarchical subsystems.

    Subclasses declare parameters, variables, ports and equations in ``__init__`` with the
    methods below. A component may also contain child components and connections (a subsystem);
    :meth:`expose` makes an inner port one of its own.
    """

    def __init__(self, name: str):
        self.name = check_name(name, "component")
        self._parameters: dict[str, Parameter] = {}
        self._variables: dict[str, Variable] = {}
        self._ports: dict[str, Port] = {}
        self._equations: list[Equation] = []
        self._der: dict[int, ca.SX] = {}  # hash of state symbol -> derivative symbol
        self._children: dict[str, Component] = {}
        self._connections: list[tuple[tuple[str, ...], tuple[str, ...]]] = []
        self._exposed: dict[str, tuple[tuple[str, ...], str]] = {}  # port -> (child path, port)
        self.substitutions: list[str] = []  # what :meth:`substitute` changed, for reports
        self.parent: Component | None = None
        self.description: str = (type(self).__doc__ or "").strip().split("\n")[0]

    # ------------------------------------------------------------------ declarations
    def _check_new(self, name: str, what: str) -> None:
        check_name(name, what, f"component {self.name!r}")
        for table, kind in (
            (self._parameters, "parameter"),
            (self._variables, "variable"),
            (self._ports, "port"),
            (self._children, "subcomponent"),
        ):
            if name in table:
                raise ModelDefinitionError(
                    f"component {self.name!r} ({type(self).__name__}) declares {what} {name!r} "
                    f"but already has a {kind} of that name: choose another name"
                )

    def parameter(
        self,
        name: str,
        value: float,
        unit: str,
        description: str,
        bounds: tuple[float | None, float | None] | str = (None, None),
        provenance: str = "",
    ) -> ca.SX:
        """Declare a real parameter [unit] and return its symbol.

        ``bounds`` is its admissible range: ``(lower, upper)``, a closed interval with ``None``
        unbounded, or an interval such as ``"(0, inf)"`` (excluding 0) or ``"[0, 1]"``
        (:func:`parse_bounds`). Every value must be finite and inside the range; values are
        checked when the system is assembled and whenever a solve is given new values.
        """
        self._check_new(name, "parameter")
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise ModelDefinitionError(
                f"parameter {self.name}.{name} must be a real number, got {value!r}"
            ) from None
        lo, hi, lo_open, hi_open = parse_bounds(bounds, f"parameter {self.name}.{name}")
        sym = ca.SX.sym(f"{self.name}.{name}")
        self._parameters[name] = Parameter(
            name, value, unit, description, (lo, hi), provenance, sym, self, (lo_open, hi_open)
        )
        return sym

    def _variable(self, name, kind, unit, description, start, fixed, nominal) -> ca.SX:
        self._check_new(name, "variable")
        if not math.isfinite(float(start)):
            raise ModelDefinitionError(f"variable {self.name}.{name}: start value must be finite")
        sym = ca.SX.sym(f"{self.name}.{name}")
        self._variables[name] = Variable(
            name, kind, unit, description, float(start), bool(fixed), float(nominal), sym, self
        )
        return sym

    def state(
        self,
        name: str,
        start: float,
        unit: str,
        description: str,
        fixed: bool = True,
        nominal: float | None = None,
    ) -> ca.SX:
        """Declare a differential state [unit] with its start value; return its symbol.

        With ``fixed=True`` (default) the start value is the initial condition; with
        ``fixed=False`` it is only a guess and the initial value follows from the equations.
        """
        nom = abs(start) if nominal is None and start != 0 else (nominal or 1.0)
        return self._variable(name, "state", unit, description, start, fixed, nom)

    def algebraic(
        self,
        name: str,
        unit: str,
        description: str,
        start: float = 0.0,
        nominal: float | None = None,
        fixed: bool = False,
    ) -> ca.SX:
        """Declare an algebraic variable [unit]; ``start`` is a guess for the solvers.

        ``fixed=True`` makes ``start`` an initial condition on this variable (as in Modelica).
        """
        nom = abs(start) if nominal is None and start != 0 else (nominal or 1.0)
        return self._variable(name, "algebraic", unit, description, start, fixed, nom)

    def output(
        self, name: str, unit: str, description: str, start: float = 0.0, nominal=None
    ) -> ca.SX:
        """Declare an output variable [unit]: an algebraic variable reported as a model output."""
        nom = abs(start) if nominal is None and start != 0 else (nominal or 1.0)
        return self._variable(name, "output", unit, description, start, False, nom)

    def input(self, name: str, unit: str, description: str, default: float = 0.0) -> ca.SX:
        """Declare an external input [unit], given at run time; ``default`` if not given."""
        return self._variable(name, "input", unit, description, default, False, 1.0)

    def add_port(self, name: str, connector: type[Connector], required: bool | None = None) -> Port:
        """Declare a port of the given connector type and return it.

        ``required`` ports must be connected (signal inputs always are). An unconnected optional
        physical port has zero flow (a free end), as in Modelica.
        """
        self._check_new(name, "port")
        port = Port(self, name, connector, required)
        self._ports[name] = port
        return port

    def der(self, sym: ca.SX) -> ca.SX:
        """Time derivative d/dt [unit/s] of a variable of this component or of its ports.

        For a state it is the state's derivative. For an algebraic or port variable (a speed
        ``w = der(flange.phi)``), the variable becomes differentiated: the assembly then treats
        it (or the variable it is an alias of) as a state, as Modelica tools do.
        """
        key = _sym_key(sym)
        label = None
        for var in self._variables.values():
            if _sym_key(var.sym) == key:
                if var.kind == "input":
                    raise ModelDefinitionError(
                        f"der({self.name}.{var.name}): inputs cannot be differentiated"
                    )
                label = var.name
                break
        if label is None:
            for port in self._ports.values():
                if port.owner is not self:
                    continue
                for vname, psym in port.symbols.items():
                    if _sym_key(psym) == key:
                        label = f"{port.name}.{vname}"
        if label is None:
            raise ModelDefinitionError(
                f"der(...) in component {self.name!r}: the argument is not a variable of this "
                "component or of its own ports (differentiate a symbol, not an expression)"
            )
        if key not in self._der:
            self._der[key] = ca.SX.sym(f"der({self.name}.{label})")
        return self._der[key]

    def equation(self, lhs, rhs=0.0, label: str = "") -> None:
        """Declare the equation ``lhs = rhs`` (CasADi expressions or numbers).

        ``label`` says what the equation is (e.g. "energy balance"); it names the equation in
        structural and convergence error messages.
        """
        residual = ca.SX(lhs) - ca.SX(rhs)
        if residual.numel() != 1:
            raise ModelDefinitionError(
                f"equation {label!r} in {self.name!r} must be scalar, got shape {residual.shape}"
            )
        n = len(self._equations) + 1
        self._equations.append(Equation(residual, label or f"equation {n}", self))

    # ------------------------------------------------------------------ hierarchy
    def add(self, component: Component) -> Component:
        """Add a child component (this component becomes a subsystem) and return it."""
        if not isinstance(component, Component):
            raise ModelDefinitionError(
                f"{self.name}.add(): expected a Component, got {component!r}"
            )
        self._check_new(component.name, "subcomponent")
        if component.parent is not None and component.parent is not self:
            raise ModelDefinitionError(
                f"component {component.name!r} already belongs to {component.parent.name!r}"
            )
        component.parent = self
        self._children[component.name] = component
        return component

    def expose(self, name: str, inner_port: Port) -> Port:
        """Make a port of a child component a port of this subsystem, under ``name``.

        The exposure is kept by name (child path and port name), so when the child is replaced
        (:meth:`seatwin.assembly.System.replace`) the port follows to the replacement.
        """
        self._check_new(name, "port")
        path = self._path_to(inner_port.owner)
        if path is None:
            raise ModelDefinitionError(
                f"{self.name}.expose({name!r}): port {inner_port.owner.name}.{inner_port.name} "
                "does not belong to a child of this subsystem"
            )
        # the port's name on its owner (an exposed port is itself exposed under its own name)
        local = next(n for n, q in inner_port.owner._ports.items() if q is inner_port)
        self._ports[name] = inner_port
        self._exposed[name] = (path, local)
        return inner_port

    def _repoint_exposed(self) -> list[str]:
        """Point every exposed port at the port its (child path, port name) names now; return
        the problems (an exposed port the current children do not have)."""
        problems = []
        for name, (path, local) in self._exposed.items():
            comp = self
            for part in path:
                comp = comp._children.get(part)
                if comp is None:
                    break
            port = None if comp is None else comp._ports.get(local)
            if port is None:
                problems.append(
                    f"{self.name}: exposed port {name!r} names {'.'.join([*path, local])}, "
                    "which no longer exists"
                )
            else:
                self._ports[name] = port
        return problems

    def substitute(self, target, expression, note: str = "") -> None:
        """Replace a parameter or variable of this component by an expression in every one of
        its equations: extend a component's physics without editing its class.

        ``target``: a local name (``"UA_nominal"``, ``"eff_scale"``) or the symbol
        (``comp["UA_nominal"]``) of one of this component's own parameters, algebraic or output
        variables or port variables. ``expression``: a CasADi expression of this component's
        own symbols (declare new parameters first with :meth:`parameter`); it may contain the
        target itself, which then means its original value. Example, a fouling resistance
        R_f [K/W] in series with a heat exchanger's conductance (1/UA' = 1/UA + R_f)::

            Rf = cac.parameter("fouling_resistance", 0.0, "K/W", "fouling", bounds="[0, inf)")
            UA = cac["UA_nominal"]
            cac.substitute(UA, UA / (1 + Rf * UA), "fouling resistance in series")

        The substitution applies to the equations already declared (call it after
        construction); ``note`` says what it models (kept in :attr:`substitutions`).
        """
        own = self._own_symbols()
        if isinstance(target, str):
            if target in self._parameters:
                sym = self._parameters[target].sym
            elif target in self._variables:
                sym = self._variables[target].sym
            else:
                try:
                    sym = self[target]
                except (KeyError, AttributeError):
                    sym = None
            label = target
        else:
            sym = target
            label = own.get(_sym_key(sym), "?") if _is_symbol(sym) else "?"
        if sym is None or not _is_symbol(sym) or _sym_key(sym) not in own:
            raise ModelDefinitionError(
                f"{self.name}.substitute({target!r}): not a parameter, variable or port variable "
                f"of component {self.name!r} ({type(self).__name__}); its parameters are "
                f"{sorted(self._parameters)}"
            )
        key = _sym_key(sym)
        for var in self._variables.values():
            if _sym_key(var.sym) == key and (var.kind in ("state", "input") or key in self._der):
                raise ModelDefinitionError(
                    f"{self.name}.substitute({label!r}): {var.kind} {label!r} cannot be "
                    "substituted (its derivative or value is given from outside); substitute "
                    "a parameter or an algebraic variable"
                )
        expr = ca.SX(expression)
        if expr.numel() != 1:
            raise ModelDefinitionError(f"{self.name}.substitute({label!r}): expression not scalar")
        foreign = [str(v) for v in ca.symvar(expr) if _sym_key(v) not in own]
        if foreign:
            raise ModelDefinitionError(
                f"{self.name}.substitute({label!r}): the expression uses {foreign}, which are not "
                f"symbols of component {self.name!r}: declare them on it first "
                f"({self.name}.parameter(...))"
            )
        for eq in self._equations:
            eq.residual = ca.substitute(eq.residual, sym, expr)
        self.substitutions.append(f"{label} -> {expr}" + (f" ({note})" if note else ""))

    def _own_symbols(self) -> dict[int, str]:
        """Identity keys of this component's own symbols -> local names (time included)."""
        out = {_sym_key(TIME): "time"}
        for n, par in self._parameters.items():
            out[_sym_key(par.sym)] = n
        for n, var in self._variables.items():
            out[_sym_key(var.sym)] = n
        for pname, port in self._ports.items():
            if port.owner is not self:
                continue
            for vname, psym in port.symbols.items():
                out[_sym_key(psym)] = f"{pname}.{vname}"
            for vname, psym in port.in_streams.items():
                out[_sym_key(psym)] = f"inStream({pname}.{vname})"
        return out

    def _path_to(self, comp: Component) -> tuple[str, ...] | None:
        chain = []
        c = comp
        while c is not None and c is not self:
            chain.append(c.name)
            c = c.parent
        return tuple(reversed(chain)) if c is self else None

    # ------------------------------------------------------------------ introspection
    @property
    def parameters(self) -> dict[str, Parameter]:
        """Own parameters by local name."""
        return dict(self._parameters)

    @property
    def variables(self) -> dict[str, Variable]:
        """Own variables by local name."""
        return dict(self._variables)

    @property
    def ports(self) -> dict[str, Port]:
        """Ports by local name (own and exposed)."""
        return dict(self._ports)

    @property
    def children(self) -> dict[str, Component]:
        """Child components by name."""
        return dict(self._children)

    def __getitem__(self, name: str):
        """Child component, port, variable symbol or parameter symbol by (dotted) name."""
        head, _, rest = name.partition(".")
        if head in self._children:
            return self._children[head][rest] if rest else self._children[head]
        if rest:
            if head in self._ports:
                return getattr(self._ports[head], rest)
            raise KeyError(f"{self.name!r} has no subcomponent or port {head!r}")
        if head in self._ports:
            return self._ports[head]
        if head in self._variables:
            return self._variables[head].sym
        if head in self._parameters:
            return self._parameters[head].sym
        raise KeyError(f"{self.name!r} has no subcomponent, port, variable or parameter {head!r}")

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name!r}>"


def _is_symbol(x) -> bool:
    """True for a scalar symbolic CasADi SX."""
    return isinstance(x, ca.SX) and x.numel() == 1 and x.is_symbolic()


def _sym_key(sym) -> int:
    """Identity key of a scalar SX symbol."""
    return ca.SX(sym).element_hash()
