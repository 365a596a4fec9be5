"""The assembled model: one DAE as CasADi functions with named states, unknowns and parameters.

Semi-explicit index-1 form (after alias elimination and index reduction, see
:mod:`seatwin.assembly.structure`)::

    dx/dt = xdot(x, z)                   (each entry is a state or an unknown)
    0     = alg(t, x, z, u, p)

``x`` states, ``z`` algebraic unknowns (including the highest time derivatives), ``u`` external
inputs, ``p`` parameters (symbolic: one built model serves a whole study). Every variable of every
component, eliminated or not, can be read back by its dotted name (``model.expr("cyl3.p")``).
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping
from types import MappingProxyType

import casadi as ca
import numpy as np
import pandas as pd
from seatwin.components.base import TIME

from .errors import ParameterError
from .flatten import flatten
from .structure import analyse


def _cse(e: ca.SX) -> ca.SX:
    """``e`` with common subexpressions merged (CasADi's ``cse``; the values are the same)."""
    return ca.cse(e) if e.numel() else e


class Model:
    """A flattened, analysed system ready to solve. Build it with ``System.build()``."""

    def __init__(self, system, max_differentiations: int = 3, eliminate: bool = True):
        self.name = system.name
        self.flat = flatten(system)
        self.structure = st = analyse(
            self.flat, max_differentiations=max_differentiations, eliminate=eliminate
        )
        self.t = TIME
        self.x = ca.vertcat(*st.x) if st.x else ca.SX(0, 1)
        self.z = ca.vertcat(*st.z) if st.z else ca.SX(0, 1)
        xdot = ca.vertcat(*st.xdot) if st.xdot else ca.SX(0, 1)
        alg = ca.vertcat(*st.alg) if st.alg else ca.SX(0, 1)
        # common subexpressions: elimination substitutes the same solved variable into many
        # equations as separate copies; merging them cuts the W8L50DF engine's DAE from 78,000
        # to 36,000 operations (every residual, Jacobian and transient step gets cheaper)
        both = _cse(ca.vertcat(xdot, alg))
        self.xdot, self.alg = ca.vertsplit(both, [0, xdot.numel(), both.numel()])
        self.param_names = list(self.flat.parameters)
        self.p = ca.vertcat(*[self.flat.parameters[n].sym for n in self.param_names])
        if not self.param_names:
            self.p = ca.SX(0, 1)
        self.input_names = [n for n, v in self.flat.variables.items() if v.kind == "input"]
        self.u = ca.vertcat(*[self.flat.variables[n].sym for n in self.input_names])
        if not self.input_names:
            self.u = ca.SX(0, 1)
        self.x_names = list(st.x_names)
        self.z_names = list(st.z_names)
        self.default_p = np.array([self.flat.parameters[n].value for n in self.param_names])
        self.default_u = np.array([self.flat.variables[n].start for n in self.input_names])
        self._pindex = {n: i for i, n in enumerate(self.param_names)}
        self._cache: dict = {}

    @property
    def parameter_index(self) -> Mapping[str, int]:
        """Position of each parameter in the parameter vector ``p``, by dotted name (read-only)."""
        return MappingProxyType(self._pindex)

    @property
    def dead_states(self) -> list[int]:
        """Indices of states no equation depends on (only integrated, e.g. a free shaft angle).

        Steady and periodic solves leave them out: nothing determines their value, and they
        need not repeat.
        """
        if "dead" not in self._cache:
            if self.n_states == 0:
                self._cache["dead"] = []
            else:
                sp_ = ca.jacobian_sparsity(ca.vertcat(self.xdot, self.alg), self.x)
                used = set(sp_.get_triplet()[1])
                self._cache["dead"] = [i for i in range(self.n_states) if i not in used]
        return self._cache["dead"]

    # ------------------------------------------------------------------ description
    @property
    def n_states(self) -> int:
        return self.x.numel()

    @property
    def n_unknowns(self) -> int:
        return self.z.numel()

    def parameters(self) -> pd.DataFrame:
        """Every parameter: value, unit, bounds and admissible range (``range``, e.g. ``(0, inf)``),
        description and provenance."""
        rows = []
        for n in self.param_names:
            p = self.flat.parameters[n]
            rows.append(
                {
                    "name": n,
                    "value": p.value,
                    "unit": p.unit,
                    "lower": p.bounds[0],
                    "upper": p.bounds[1],
                    "range": p.range_text,
                    "description": p.description,
                    "provenance": p.provenance,
                }
            )
        return pd.DataFrame(rows)

    def variables(self) -> pd.DataFrame:
        """Every variable of the flattened system with kind, unit and description."""
        rows = [
            {
                "name": v.name,
                "kind": v.kind,
                "unit": v.unit,
                "description": v.description,
                "eliminated": v.name in self.structure.alias,
            }
            for v in self.flat.variables.values()
        ]
        return pd.DataFrame(rows)

    def describe(self) -> str:
        """Short text summary: sizes, aliases, index reduction and the BLT blocks."""
        st = self.structure
        big = max((len(b.equations) for b in st.blocks), default=0)
        lines = [
            f"model {self.name!r}: {self.n_states} states, {self.n_unknowns} algebraic unknowns, "
            f"{len(self.param_names)} parameters, {len(self.input_names)} inputs",
            f"  {st.n_aliases} alias equations eliminated; {len(st.blocks)} BLT blocks "
            f"(largest {big}); {st.n_eliminated} unknowns solved explicitly",
        ]
        if st.differentiated:
            lines.append(
                "  index reduction differentiated: "
                + ", ".join(f"{k} ({v}x)" for k, v in st.differentiated.items())
            )
        return "\n".join(lines)

    # ------------------------------------------------------------------ names and values
    def expr(self, name: str) -> ca.SX:
        """Expression of a variable, derivative (``der(x)``) or parameter by its dotted name."""
        st = self.structure
        if name in st.symbols:
            return st.symbols[name]
        if name in st.alias:
            return st.alias[name]
        if name in self.flat.parameters:
            return self.flat.parameters[name].sym
        if name in self.flat.variables and self.flat.variables[name].kind == "input":
            return self.flat.variables[name].sym
        signal = self._signal_name(name)
        if signal is not None:  # a signal port by its own name: governor.y for governor.y.y
            return self.expr(signal)
        if name.startswith("der(") and name.endswith(")"):
            inner = name[4:-1]
            if inner in st.alias:  # derivative of an alias of a state
                e = st.alias[inner]
                return ca.jtimes(e, self.x, self.xdot) if e.numel() else e
        candidates = list(st.symbols) + list(st.alias) + self.param_names
        close = difflib.get_close_matches(name, candidates, n=5)
        raise KeyError(
            f"model {self.name!r} has no variable or parameter {name!r}"
            + (f"; did you mean {', '.join(close)}?" if close else "")
        )

    def _signal_name(self, name: str) -> str | None:
        """``port.y`` (``port.u``) when ``name`` is a RealOutput (RealInput) port, else None.

        A signal port carries one variable, so users write the port (``governor.y``) for it.
        """
        for v in ("y", "u"):
            full = f"{name}.{v}"
            if full in self.flat.variables and full in self.flat.signal_ports:
                return full
        return None

    def unit(self, name: str) -> str:
        signal = self._signal_name(name)
        if signal is not None:
            name = signal
        if name in self.flat.variables:
            return self.flat.variables[name].unit
        if name in self.flat.parameters:
            return self.flat.parameters[name].unit
        if name.startswith("der(") and name[4:-1] in self.flat.variables:
            return f"{self.flat.variables[name[4:-1]].unit}/s"
        return ""

    def parameter_vector(self, overrides: Mapping[str, float] | None = None) -> np.ndarray:
        """Parameter values with ``overrides`` applied; checks names and bounds."""
        p = self.default_p.copy()
        for name, value in (overrides or {}).items():
            if name not in self._pindex:
                close = difflib.get_close_matches(name, self.param_names, n=5, cutoff=0.5)
                raise ParameterError(
                    f"model {self.name!r} has no parameter {name!r}"
                    + (f"; close matches: {', '.join(close)}" if close else "")
                    + " (seatwin parameters MODEL lists them all)"
                )
            par = self.flat.parameters[name]
            try:
                v = float(value)
            except (TypeError, ValueError):
                raise ParameterError(
                    f"parameter {name} of model {self.name!r}: {value!r} is not a number"
                ) from None
            if not par.in_bounds(v):
                raise ParameterError(par.range_error(name, v, f"model {self.name!r}: "))
            p[self._pindex[name]] = v
        return p

    def input_vector(self, values: Mapping[str, float] | None = None) -> np.ndarray:
        u = self.default_u.copy()
        idx = {n: i for i, n in enumerate(self.input_names)}
        for name, v in (values or {}).items():
            if name not in idx:
                close = difflib.get_close_matches(name, self.input_names, n=5)
                raise KeyError(
                    f"model {self.name!r} has no input {name!r}"
                    + (f"; close matches: {', '.join(close)}" if close else "")
                )
            u[idx[name]] = float(v)
        return u

    def start_values(self) -> tuple[np.ndarray, np.ndarray]:
        """Start values of x and guesses of z from the declarations (0 for derivatives).

        An unknown kept for a set of aliases (a pipe's ``m_flow``, its port's ``m_flow`` and the
        next component's) takes the guess of whichever member declares a nonzero one, so a guess
        written on a component is used whichever member the alias elimination kept.
        """

        def start(name):
            v = self.flat.variables.get(name)
            return v.start if v is not None else 0.0

        z = np.array([start(n) for n in self.z_names], dtype=float)
        for i, value in self._alias_guesses().items():
            if z[i] == 0.0:
                z[i] = value
        return np.array([start(n) for n in self.x_names], dtype=float), z

    def alias_roots(self) -> dict[str, tuple[str, int, float]]:
        """Every eliminated alias that is a multiple of one unknown: ``{name: (kind, index,
        factor)}`` with ``name = factor * x[index]`` (kind ``"x"``) or ``factor * z[index]``
        (``"z"``). Aliases of constants or of expressions are left out."""
        if "alias_roots" not in self._cache:
            pos = {self.x[i].element_hash(): ("x", i) for i in range(self.x.numel())}
            pos.update({self.z[i].element_hash(): ("z", i) for i in range(self.n_unknowns)})
            out: dict[str, tuple[str, int, float]] = {}
            for name, e in self.structure.alias.items():
                if e.numel() != 1:
                    continue
                factor, root = 1.0, e
                if root.is_op(ca.OP_NEG):
                    factor, root = -1.0, root.dep(0)
                elif root.is_op(ca.OP_MUL) and root.dep(0).is_constant():
                    factor, root = float(root.dep(0)), root.dep(1)
                if root.is_symbolic() and root.element_hash() in pos and factor != 0.0:
                    out[name] = (*pos[root.element_hash()], factor)
            self._cache["alias_roots"] = out
        return self._cache["alias_roots"]

    def _alias_guesses(self) -> dict[int, float]:
        """Index in z -> nonzero start value of an alias ``a = k z_i`` (first declared)."""
        if "alias_guesses" not in self._cache:
            out: dict[int, float] = {}
            for name, (kind, i, factor) in self.alias_roots().items():
                v = self.flat.variables.get(name)
                if kind == "z" and v is not None and v.start != 0.0:
                    out.setdefault(i, v.start / factor)
            self._cache["alias_guesses"] = out
        return self._cache["alias_guesses"]

    def nominal_values(self) -> tuple[np.ndarray, np.ndarray]:
        def nom(name):
            v = self.flat.variables.get(name)
            return max(abs(v.nominal), 1e-12) if v is not None else 1.0

        return (
            np.array([nom(n) for n in self.x_names], dtype=float),
            np.array([nom(n) for n in self.z_names], dtype=float),
        )

    # ------------------------------------------------------------------ functions
    def function(self, names: list[str]) -> ca.Function:
        """Cached CasADi Function (t, x, z, u, p) -> the named variables (a column vector)."""
        key = ("vars", tuple(names))
        if key not in self._cache:
            out = _cse(ca.vertcat(*[self.expr(n) for n in names])) if names else ca.SX(0, 1)
            self._cache[key] = ca.Function(
                "variables",
                [self.t, self.x, self.z, self.u, self.p],
                [out],
                ["t", "x", "z", "u", "p"],
                ["y"],
            )
        return self._cache[key]

    @property
    def dae_function(self) -> ca.Function:
        """CasADi Function (t, x, z, u, p) -> (xdot, alg residual)."""
        if "dae" not in self._cache:
            self._cache["dae"] = ca.Function(
                "dae",
                [self.t, self.x, self.z, self.u, self.p],
                [self.xdot, self.alg],
                ["t", "x", "z", "u", "p"],
                ["xdot", "alg"],
            )
        return self._cache["dae"]

    # ------------------------------------------------------------------ solvers
    def initialize(self, t0: float = 0.0, params=None, inputs=None, **kw):
        """Consistent initial state; see :func:`seatwin.assembly.solvers.initialize`."""
        from .solvers import initialize

        return initialize(self, t0, params, inputs, **kw)

    def simulate(self, t, params=None, inputs=None, **kw):
        """Transient simulation; see :func:`seatwin.assembly.solvers.simulate`."""
        from .solvers import simulate

        return simulate(self, t, params, inputs, **kw)

    def steady_state(self, params=None, inputs=None, **kw):
        """Steady state; see :func:`seatwin.assembly.solvers.steady_state`."""
        from .solvers import steady_state

        return steady_state(self, params, inputs, **kw)

    def linearize(self, point, outputs, inputs=None, params=None):
        """(A, B, C, D) at an operating point; see :func:`seatwin.assembly.solvers.linearize`."""
        from .solvers import linearize

        return linearize(self, point, outputs, inputs, params)
