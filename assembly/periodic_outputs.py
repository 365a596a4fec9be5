"""Outputs of a periodic solution declared by the user: any variable, reduced over the cycle.

A declared output is a reduction of one variable (a state, an unknown, an eliminated variable, a
sensor's measurement ``<sensor>.y.y``, a parameter) over the solved period, times a ``scale``
(a unit conversion: ``1e-5`` for Pa -> bar):

- :class:`Mean`: the cycle mean ``(1/T) int y dt`` by the collocation quadrature (order 2s - 1);
- :class:`Peak`: the peak of the sampled signal, the vertex of the parabola through its largest
  stage sample and the two neighbours (:func:`peak_of_samples`);
- :class:`Minimum`: the same for the lowest value (the peak of ``-y``);
- :class:`WeightedMean`: ``int w+ y dt / int w+ dt`` with ``w+ = max(sign w, 0)``: a flow-averaged
  temperature (what leaves through a port, backflow excluded).

:func:`parse_output` reads the same from text (``"mean(exh.p)"``, ``"peak(unit1.cyl.p)"``,
``"min(rec.p)"``, ``"weighted_mean(unit1.cyl.T, -unit1.cyl.exhaust.m_flow)"``, a bare name is
its mean), and :func:`evaluate_outputs` evaluates a set of them on a solution in one pass (every
variable they need in one mapped evaluation).
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

__all__ = [
    "Mean",
    "Minimum",
    "Peak",
    "WeightedMean",
    "check_outputs",
    "evaluate_outputs",
    "parse_output",
    "peak_of_samples",
    "peak_values",
]


def _vertices(t, Y, period):
    """The parabola through each column's largest sample of ``Y`` (n samples x k signals) and
    its two neighbours (wrapping around the period): ``(i, idx, w, bends)``, the largest
    sample's index (k,), the three samples' indices (k, 3), their Lagrange weights at the
    vertex (k, 3), and whether the three bend downwards (k,)."""
    t = np.asarray(t, float)
    Y = np.asarray(Y, float)
    n = Y.shape[0]
    cols = np.arange(Y.shape[1])
    i = np.argmax(Y, axis=0)
    idx = np.stack([(i - 1) % n, i, (i + 1) % n], axis=1)
    y0, y1, y2 = (Y[idx[:, j], cols] for j in range(3))
    # the parabola y1 + b x + a x^2 through (d0, y0), (0, y1), (d2, y2), x = t - t_i (closed form)
    d0 = t[idx[:, 0]] - np.where(i == 0, period, 0.0) - t[i]
    d2 = t[idx[:, 2]] + np.where(i == n - 1, period, 0.0) - t[i]
    det = d0 * d2 * (d0 - d2)
    a = ((y0 - y1) * d2 - (y2 - y1) * d0) / det
    b = ((y2 - y1) * d0 * d0 - (y0 - y1) * d2 * d2) / det
    bends = a < 0.0
    tv = np.clip(-b / (2.0 * np.where(bends, a, -1.0)), d0, d2)  # vertex, relative to t_i
    # the Lagrange basis of (d0, 0, d2) at the vertex
    w0 = tv * (tv - d2) / (d0 * (d0 - d2))
    w1 = (tv - d0) * (tv - d2) / (d0 * d2)
    w2 = (tv - d0) * tv / (d2 * (d2 - d0))
    return i, idx, np.stack([w0, w1, w2], axis=1), bends


def peak_of_samples(t, y, period):
    """Peak of a periodic signal sampled at times ``t`` (one period [s]): the vertex of the
    parabola through the largest sample and its two neighbours (wrapping around the period).

    Returns ``(value, indices, weights)`` with value = sum_j weights[j] y[indices[j]]: the
    Lagrange basis of the three points at the vertex time, which is also the derivative of the
    value with respect to the three samples (the parabola's slope vanishes at the vertex). The
    largest sample alone is off by the signal's curvature times the squared distance to the
    true peak (0.1-0.3 % of a cylinder's peak pressure on a 3 deg CA grid) and does not
    converge smoothly with the grid; the vertex does (error of third order in the spacing).
    Falls back to the largest sample when the three points do not bend downwards.
    """
    y = np.asarray(y, float)
    i, idx, w, bends = _vertices(t, y[:, None], period)
    if not bends[0]:
        return float(y[i[0]]), [int(i[0])], [1.0]
    return float(w[0] @ y[idx[0]]), idx[0].tolist(), w[0].tolist()


def peak_values(t, Y, period) -> np.ndarray:
    """:func:`peak_of_samples` of every column of ``Y`` (n samples x k signals) at once, the
    values only (k,) (one cycle's eight cylinder pressures in one vectorised pass)."""
    Y = np.asarray(Y, float)
    i, idx, w, bends = _vertices(t, Y, period)
    cols = np.arange(Y.shape[1])
    vertex = np.einsum("kj,kj->k", w, Y[idx, cols[:, None]])
    return np.where(bends, vertex, Y[i, cols])


@dataclass(frozen=True)
class Mean:
    """Cycle mean of ``variable`` times ``scale``: ``scale (1/T) int y dt`` [``unit``]."""

    variable: str
    scale: float = 1.0
    unit: str = ""
    description: str = ""

    @property
    def variables(self) -> tuple[str, ...]:
        return (self.variable,)

    def reduce(self, sol, values: Mapping[str, np.ndarray]) -> float:
        return self.scale * float(sol.weights @ values[self.variable]) / sol.period


@dataclass(frozen=True)
class Peak:
    """Peak of ``variable`` over the cycle times ``scale`` (:func:`peak_of_samples`)."""

    variable: str
    scale: float = 1.0
    unit: str = ""
    description: str = ""

    @property
    def variables(self) -> tuple[str, ...]:
        return (self.variable,)

    def reduce(self, sol, values: Mapping[str, np.ndarray]) -> float:
        y = values[self.variable]
        return self.scale * float(peak_values(sol.t, y[:, None], sol.period)[0])


@dataclass(frozen=True)
class Minimum:
    """Lowest value of ``variable`` over the cycle times ``scale`` (the peak of ``-y``)."""

    variable: str
    scale: float = 1.0
    unit: str = ""
    description: str = ""

    @property
    def variables(self) -> tuple[str, ...]:
        return (self.variable,)

    def reduce(self, sol, values: Mapping[str, np.ndarray]) -> float:
        y = values[self.variable]
        return -self.scale * float(peak_values(sol.t, -y[:, None], sol.period)[0])


@dataclass(frozen=True)
class WeightedMean:
    """``scale int w+ y dt / int w+ dt`` with ``w+ = max(sign weight, 0)``: ``variable``
    averaged over what the ``weight`` (a mass flow [kg/s]) carries in its positive direction;
    NaN when nothing flows that way. ``sign=-1`` for a port's flow out of its component."""

    variable: str
    weight: str
    sign: float = 1.0
    scale: float = 1.0
    unit: str = ""
    description: str = ""

    @property
    def variables(self) -> tuple[str, ...]:
        return (self.variable, self.weight)

    def reduce(self, sol, values: Mapping[str, np.ndarray]) -> float:
        flow = np.maximum(self.sign * values[self.weight], 0.0)
        total = float(sol.weights @ flow)
        if total <= 0:
            return float("nan")
        return self.scale * float(sol.weights @ (flow * values[self.variable]) / total)


REDUCTIONS = {"mean": Mean, "peak": Peak, "max": Peak, "min": Minimum}
_CALL = re.compile(r"^\s*(\w+)\s*\((.*)\)\s*$")


def parse_output(text: str, scale: float = 1.0, unit: str = ""):
    """A declared output from text: ``mean(NAME)``, ``peak(NAME)`` (or ``max``), ``min(NAME)``,
    ``weighted_mean(NAME, WEIGHT)`` (``-WEIGHT`` for the negative direction), or a bare
    ``NAME`` (its mean). Raises ValueError naming the text and the forms it accepts."""
    found = _CALL.match(text)
    if found is None:
        name = text.strip()
        if not name or any(c in name for c in " ,"):
            raise ValueError(
                f"output {text!r}: give a variable name or a reduction such as mean(exh.p), "
                "peak(unit1.cyl.p), min(rec.p), weighted_mean(T, -m)"
            )
        return Mean(name, scale, unit)
    kind, args = found.group(1).lower(), [a.strip() for a in found.group(2).split(",")]
    if kind in REDUCTIONS and len(args) == 1 and args[0]:
        return REDUCTIONS[kind](args[0], scale, unit)
    if kind == "weighted_mean" and len(args) == 2 and all(args):
        weight, sign = args[1], 1.0
        if weight.startswith("-"):
            weight, sign = weight[1:].strip(), -1.0
        return WeightedMean(args[0], weight, sign, scale, unit)
    raise ValueError(
        f"output {text!r}: unknown reduction {kind!r} or wrong number of arguments; use "
        f"{', '.join(f'{k}(NAME)' for k in REDUCTIONS)} or weighted_mean(NAME, [-]WEIGHT)"
    )


def check_outputs(model, outputs: Mapping[str, object]) -> None:
    """Raise KeyError for a declared output whose variable the model lacks (naming the output,
    the variable and close matches)."""
    for name, out in outputs.items():
        for v in out.variables:
            try:
                model.expr(v)
            except KeyError as err:
                raise KeyError(f"output {name!r}: {err.args[0]}") from None


def evaluate_outputs(sol, outputs: Mapping[str, object]) -> dict[str, float]:
    """The declared ``outputs`` {name: reduction} of the periodic solution ``sol``, every
    variable they need in one evaluation (the solution keeps them)."""
    names = list(dict.fromkeys(v for out in outputs.values() for v in out.variables))
    values = dict(zip(names, sol.columns(names), strict=True))
    return {k: out.reduce(sol, values) for k, out in outputs.items()}


def close_output_names(name: str, known) -> str:
    """``"; close matches: ..."`` for an unknown output name, or ``""``."""
    close = difflib.get_close_matches(name, list(known), n=5, cutoff=0.6)
    return f"; close matches: {', '.join(close)}" if close else ""


def _variable_jacobians(sol, names, pidx) -> tuple[np.ndarray, np.ndarray]:
    """d ``names`` / d (x, z) and d ``names`` / d p[``pidx``] at every stage point of ``sol``:
    arrays (ny, npts, nx + nz) and (ny, npts, len(pidx)).

    One mapped call through the function buffers, scattered from the nonzeros: the
    Jacobian in all 384 parameters of the W8L50DF engine converted to a dense array cost 0.46 s
    a call (4.8 M elements), that in the listed ones alone a few ms. Cached per parameter set
    (at most 8).
    """
    import casadi as ca

    from .compiled import Tiered, parallel_map

    m = sol.model
    npts = len(sol.t)
    key = ("output_jac", tuple(names), tuple(pidx), npts)
    cache = m._cache.setdefault("output_jacs", {})
    if key not in cache:
        if len(cache) >= 8:
            cache.pop(next(iter(cache)))
        t = ca.SX.sym("t")
        x = ca.SX.sym("x", m.n_states)
        z = ca.SX.sym("z", m.n_unknowns)
        u = ca.SX.sym("u", m.u.numel())
        p = ca.SX.sym("p", m.p.numel())
        y = m.function(names)(t, x, z, u, p)
        psel = ca.vertcat(*[p[i] for i in pidx])
        base = ca.Function(
            "y_jac", [t, x, z, u, p], [ca.jacobian(y, ca.vertcat(x, z)), ca.jacobian(y, psel)]
        )
        fm = Tiered(base, lambda f: parallel_map(f, npts))
        # nonzero k of mapped output i (column-major, column = point * width + variable)
        # -> flat position in the (ny, npts, width) array
        where = []
        for i, width in ((0, m.n_states + m.n_unknowns), (1, len(pidx))):
            rows, cols = (
                np.asarray(a, dtype=np.int64) for a in fm.get().sparsity_out(i).get_triplet()
            )
            where.append((rows * npts * width + cols, width))
        cache[key] = (fm, where)
    fm, where = cache[key]
    P = np.tile(np.asarray(sol.p, float), (npts, 1))
    U = np.tile(np.asarray(sol.u, float).ravel(), (npts, 1))
    vals = fm.evaluate(sol.t, sol.X, sol.Z, U, P, copy=False)
    out = []
    for v, (flat, width) in zip(vals, where, strict=True):
        a = np.zeros(len(names) * npts * width)
        a[flat] = v
        out.append(a.reshape(len(names), npts, width))
    return out[0], out[1]


def stage_sensitivities(sol, names, wrt, directions=None) -> np.ndarray:
    """Exact d y / d p of the variables ``names`` at every stage point of the solved cycle
    ``sol`` for the parameters ``wrt``: an array (len(names), stage points, len(wrt)) [unit of
    y per unit of p]. With ``directions`` (a (len(wrt), n) matrix V), the derivatives along
    its columns, d y / d p V: (len(names), stage points, n).

    The implicit function theorem on the collocation equations (dW/dp = -R_W^-1 R_p with the
    cycle's factorisation, :meth:`~seatwin.assembly.periodic.PeriodicSolver.sensitivity`)
    chained with each variable's derivatives in the states, unknowns and parameters. Reductions
    follow by the chain rule: a cycle mean's derivative is the quadrature of these, a peak's
    the Lagrange weights of :func:`peak_of_samples` on its three points.
    """
    m = sol.model
    solver = sol.solver
    nv, npts = m.n_states + m.n_unknowns, len(sol.t)
    pidx = [m.parameter_index[w] for w in wrt]
    Jv, Jp = _variable_jacobians(sol, list(names), pidx)
    dW = solver.sensitivity(sol, list(wrt), directions)  # (n_w, n_dir)
    dWext = np.vstack([dW, np.zeros((len(solver.dead), dW.shape[1]))])  # dead states: fixed
    idx = solver.idx.reshape(npts, nv)
    if directions is not None:
        Jp = Jp @ np.asarray(directions, float)
    return np.einsum("yiv,ivk->yik", Jv, dWext[idx]) + Jp
