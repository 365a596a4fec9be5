"""Periodic steady states solved directly: Radau IIA collocation over one period with periodic
boundary conditions, solved by damped Newton on the whole cycle.

For a period ``T`` divided into ``N`` intervals of ``h = T/N`` and ``s`` Radau IIA stages
(s = 1: implicit Euler, order 1; s = 2: order 3; s = 3: order 5; all L-stable; Hairer & Wanner,
*Solving ODEs II*, IV.5), the unknowns are the stage values ``X[k, i]``, ``Z[k, i]`` and the
equations::

    X[k, i] - x[k] - h sum_j A[i, j] xdot(X[k, j], Z[k, j]) = 0
    alg(t[k] + c[i] h, X[k, i], Z[k, i]) = 0
    x[k] = X[k - 1, s]  (k >= 1),   x[0] = X[N - 1, s] - shift

``shift`` lets states grow by a fixed amount per period (a shaft angle). One compiled function,
mapped over the intervals, evaluates the residual and its sparse Jacobian; each Newton step is one
sparse LU (SuperLU).

**Symmetry**: subsystems that are copies of a representative shifted in time by a whole number of
intervals (the cylinders of an engine, firing in turn) are not solved for: their values at
interval k are the representative's at interval k - shift. The copies of a group are used only
while all their parameters equal the representative's (except the listed phase parameters);
otherwise the whole group is solved like any other part. This is how identical cylinders are
computed once.

Size (about 1,400 lines): one solver whose parts share the collocation layout. The interval
groups' row and column maps, the symmetry reduction over one firing interval, the Newton and
chord steps, the sensitivities and the solution's column evaluation all index the same cycle
vector W; split apart, each would need that private layout as a public interface.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np
import pandas as pd
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .blas import with_solver_blas
from .compiled import Tiered, parallel_map
from .errors import ConvergenceError, SolverError
from .nearby_lu import NearbyFactorisation

_log = logging.getLogger("seatwin.periodic")

_SQ6 = math.sqrt(6.0)
RADAU = {
    1: (np.array([1.0]), np.array([[1.0]])),
    2: (np.array([1 / 3, 1.0]), np.array([[5 / 12, -1 / 12], [3 / 4, 1 / 4]])),
    3: (
        np.array([(4 - _SQ6) / 10, (4 + _SQ6) / 10, 1.0]),
        np.array(
            [
                [(88 - 7 * _SQ6) / 360, (296 - 169 * _SQ6) / 1800, (-2 + 3 * _SQ6) / 225],
                [(296 + 169 * _SQ6) / 1800, (88 + 7 * _SQ6) / 360, (-2 - 3 * _SQ6) / 225],
                [(16 - _SQ6) / 36, (16 + _SQ6) / 36, 1 / 9],
            ]
        ),
    ),
}


@dataclass(frozen=True)
class Symmetry:
    """Copies of a representative subsystem, shifted in time.

    ``representative``: dotted prefix of the representative (``"cyl1"``); ``copies``: prefix ->
    time shift [s] (the copy's value at t equals the representative's at t - shift; must be a
    multiple of the interval length); ``phase_parameters``: parameter suffixes allowed to differ
    (e.g. the firing angle offset).

    ``shared_period``: the representative and its n - 1 copies are spaced evenly (shifts
    k T / n) and the rest of the system is coupled to each of them alike (the cylinders of an
    engine firing at equal intervals into common manifolds and one crankshaft), and nothing
    outside the group depends on time itself (no source of period T). Shifting time by
    T / n then only relabels the copies, so in a symmetric solution every variable outside the
    group repeats every T / n: the solver takes those as unknowns over the first n-th of the
    period only and keeps their equations there (the W8L50DF cycle: 4,380 unknowns instead of
    18,240). Exact for the discrete equations: the full-period solution with all copies equal
    is the same solution.
    """

    representative: str
    copies: dict[str, float] = field(default_factory=dict)
    phase_parameters: tuple[str, ...] = ()
    shared_period: bool = False


def mapped_function(model, names, n: int) -> Tiered:
    """``model.function(names)`` mapped over ``n`` points (:func:`parallel_map`), built once per
    model and kept in its cache (outputs of every solved cycle evaluate it; building a map costs
    more than calling it), compiled in the background (:mod:`~seatwin.assembly.compiled`)."""
    base_key = ("tiered_function", tuple(names))
    if base_key not in model._cache:  # one compilation per set of names, whatever the n
        model._cache[base_key] = Tiered(model.function(list(names)))
    key = ("mapped_function", tuple(names), int(n))
    if key not in model._cache:
        model._cache[key] = model._cache[base_key].derived(lambda f: parallel_map(f, n))
    return model._cache[key]


def _block_size(n: int) -> int:
    """Points per call of the mapped output function: blocks of 128 below 256 points, else all
    ``n`` at once. Building a map costs about 0.2 s, and a transient asks for many small
    numbers of points (every monitor chunk, split at each load step): one 128-point map serves
    them all; a periodic solution's stage points (480 for the engine) keep their own map (four
    padded blocks were never faster at a warm point: 45-53 ms against 45 ms)."""
    return 128 if n < 256 else n


def evaluate_mapped(model, names, t, X, Z, u, p) -> np.ndarray:
    """``names`` at the points ``t`` (n,) with states ``X`` (n, nx) and unknowns ``Z`` (n, nz),
    the inputs ``u`` and parameters ``p`` the same at every point: an (n, len(names)) array, by
    :func:`mapped_function` through its function buffer (C-ordered (n, k) arrays are the
    column-major data of the mapped (k x n) inputs), in blocks of :func:`_block_size` points
    (the last block padded with copies of the last point)."""
    n, k = len(t), len(names)
    B = _block_size(n)
    fm = mapped_function(model, names, B)
    P, U = _tiled(model._cache.setdefault(("tiles", B), {}), p, u, B)  # B copies of each
    t = np.asarray(t, float)
    X = np.ascontiguousarray(X, dtype=float)
    Z = np.ascontiguousarray(Z, dtype=float)
    out = np.empty((n, k))
    for lo in range(0, n, B):
        hi = min(lo + B, n)
        tb, Xb, Zb = t[lo:hi], X[lo:hi], Z[lo:hi]
        if hi - lo < B:
            pad = B - (hi - lo)
            tb = np.concatenate([tb, np.repeat(tb[-1:], pad)])
            Xb = np.concatenate([Xb, np.repeat(Xb[-1:], pad, axis=0)])
            Zb = np.concatenate([Zb, np.repeat(Zb[-1:], pad, axis=0)])
        (y,) = fm.evaluate(tb, Xb, Zb, U, P, copy=False)
        out[lo:hi] = y.reshape(B, k)[: hi - lo]
    return out


def _tiled(store: dict, p, u, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` copies of the parameters ``p`` and inputs ``u`` (C-ordered (n, len) arrays, the
    column-major data of mapped inputs), kept in ``store`` and returned again while the values
    are the same (tiling 240 x 384 parameters costs about 0.1 ms; comparing them 2 us). The
    returned arrays are shared: read them, never write to them."""
    p = np.asarray(p, float).ravel()
    u = np.asarray(u, float).ravel()
    old = store.get("values")
    if old is None or not (np.array_equal(old[0], p) and np.array_equal(old[1], u)):
        store["values"] = (p.copy(), u.copy())
        store["tiles"] = (np.tile(p, (n, 1)), np.tile(u, (n, 1)))
    return store["tiles"]


def _cyclic_shift(a: np.ndarray, m: int) -> np.ndarray:
    """``y[i] = a[i - m]`` cyclically (``np.roll(a, m)`` of a 1-D array, without its general
    axis handling: 3 us against 25 us)."""
    m %= len(a) if len(a) else 1
    return np.concatenate((a[-m:], a[:-m])) if m else a.copy()


def _variable_columns(model) -> dict[str, tuple[str, int]]:
    """Name -> ("x", column) for states and ("z", column) for unknowns (cached per model)."""
    if "variable_columns" not in model._cache:
        cols = {n: ("x", i) for i, n in enumerate(model.x_names)}
        cols.update({n: ("z", i) for i, n in enumerate(model.z_names)})
        model._cache["variable_columns"] = cols
    return model._cache["variable_columns"]


@dataclass
class PeriodicSolution:
    """A periodic steady state on the collocation grid (all stage points of one period)."""

    model: object
    period: float
    n_intervals: int
    stages: int
    t: np.ndarray  # stage times [s], length N*s
    X: np.ndarray  # states at the stage times, (N*s, nx)
    Z: np.ndarray  # unknowns at the stage times, (N*s, nz)
    p: np.ndarray
    u: np.ndarray
    W: np.ndarray  # the solved unknown vector (for warm starts)
    key: tuple = ()
    iterations: int = 0
    residual: float = 0.0
    weights: np.ndarray = None  # quadrature weights of the stage points (sum = period)
    _lu: object = None
    _solver: object = None
    scale: np.ndarray = None  # row scale of the convergence test (reused by chord warm starts)
    lu_exact: bool = True  # False: _lu factorises a nearby point's Jacobian (chord solve)
    pin_values: np.ndarray = None  # start values of phase-pinned states (crank angles) [their unit]
    _computed: dict = None  # variables evaluated by values(), by name (the solution is fixed)
    #: tangent columns dW/dp_i of :meth:`cache_tangents`, valid for this W, p and factorisation
    #: (not an init field: ``dataclasses.replace`` starts a copy without them)
    _tangents: dict = field(default=None, init=False, repr=False, compare=False)

    @property
    def solver(self):
        """The :class:`PeriodicSolver` this cycle was solved with (its grid, symmetry pattern and
        index maps), None for a guess that was never solved."""
        return self._solver

    def parameter(self, name: str) -> float:
        """The value of parameter ``name`` at this solution [its SI unit]."""
        return float(self.p[self.model.parameter_index[name]])

    def columns(self, names: list[str]) -> list[np.ndarray]:
        """The named variables at every stage time, one array each (no DataFrame: the fast
        path of :meth:`values` for solvers and outputs).

        States and unknowns are columns of the solution; other variables (eliminated ones,
        derivatives) are evaluated by one mapped function with the parameters broadcast, once
        per solution. A variable of a symmetric copy (a cylinder whose parameters equal the
        representative's, :class:`Symmetry`) is the representative's shifted by the copy's whole
        number of intervals, y_copy(t) = y_rep(t - shift): only the representative's is evaluated
        (checked once per solver and variable against the direct evaluation, to 1e-9 of its
        largest value; W8L50DF at 75 %: differences of 1e-15 to 1e-12 relative, exhaust mass
        flows 3 ms of a 3.4 ms output evaluation for all cylinders).
        """
        names = list(names)
        where = _variable_columns(self.model)
        if self._computed is None:
            self._computed = {}
        computed = self._computed  # evaluated once per solution, by name
        other = [v for v in dict.fromkeys(names) if v not in where and v not in computed]
        if other:
            solver = self._solver
            shifted = {}  # a symmetric copy's variable -> (its representative's, stage points)
            if solver is not None:
                for v in other:
                    src = solver.copy_source(v)
                    if src is not None and solver.repeats.get(v) is not False:
                        shifted[v] = src
            # the first time a copy's variable is asked for, it is evaluated directly as well and
            # compared (a variable that is not periodic, such as an unwrapped angle, does not
            # repeat its representative across the period's end)
            check = [v for v in shifted if v not in solver.repeats]
            reps = [r for r, _ in shifted.values() if r not in where and r not in computed]
            need = list(dict.fromkeys([v for v in other if v not in shifted] + check + reps))
            if need:
                y = evaluate_mapped(self.model, need, self.t, self.X, self.Z, self.u, self.p)
                computed.update(zip(need, y.T.copy(), strict=True))
            for v, (r, m) in shifted.items():
                y = _cyclic_shift(computed[r] if r in computed else self._stored(where[r]), m)
                if v in check:
                    direct = computed[v]
                    size = float(np.max(np.abs(direct), initial=0.0))
                    gap = float(np.max(np.abs(y - direct), initial=0.0))
                    solver.repeats[v] = gap <= 1e-9 * size
                    if not solver.repeats[v]:
                        continue
                computed[v] = y
        return [computed[v] if v in computed else self._stored(where[v]) for v in names]

    def _stored(self, where: tuple[str, int]) -> np.ndarray:
        """Column of a state ("x", i) or unknown ("z", i) of the solution."""
        kind, i = where
        return self.X[:, i] if kind == "x" else self.Z[:, i]

    def values(self, names: list[str]) -> pd.DataFrame:
        """The named variables at every stage time (DataFrame with a ``time`` column)."""
        names = list(names)
        data = {"time": self.t}
        data.update(zip(names, self.columns(names), strict=True))
        return pd.DataFrame(data)

    def means(self, names: list[str]) -> dict[str, float]:
        """Cycle averages {name: (1/T) integral y dt} by the collocation quadrature (order
        2s - 1); :meth:`mean` as a dictionary, without pandas."""
        names = list(names)
        w = self.weights / self.period
        return {v: float(w @ y) for v, y in zip(names, self.columns(names), strict=True)}

    def mean(self, names: list[str]) -> pd.Series:
        """Cycle averages (1/T) integral y dt by the collocation quadrature (order 2s - 1)."""
        names = list(names)
        return pd.Series(self.means(names), index=names)

    def maximum(self, names: list[str]) -> pd.Series:
        """Largest value over the stage points."""
        return self.values(names)[list(names)].max()

    def sensitivity(self, wrt: list[str], directions: np.ndarray | None = None) -> np.ndarray:
        """dW/dp of the solved unknowns (implicit function theorem with the factorised Jacobian);
        along the columns of ``directions`` when given (see :meth:`PeriodicSolver.sensitivity`)."""
        return self._solver.sensitivity(self, wrt, directions)

    @property
    def factorised(self) -> bool:
        """Whether the solution holds a factorised cycle Jacobian (its own or a nearby one's)."""
        return self._lu is not None

    def cache_tangents(self, names) -> None:
        """Compute and keep the tangents dW/dp of the parameters ``names`` with this solution's
        factorisation, so that every tangent predictor from it (:meth:`PeriodicSolver.predict`)
        that changes only those parameters costs a matrix-vector product instead of a
        directional derivative and a back substitution: for a family of points solved from one
        start (a dataset's samples around their anchor)."""
        if self._solver is not None and self._lu is not None:
            self._solver.cache_tangents(self, names)

    def factorise(self) -> None:
        """Factorise the cycle Jacobian at this solution itself (once; nothing to do when it
        holds its own already): the start of warm starts that must not depend on which
        factorisation the solution happened to inherit."""
        if self._solver is not None:
            self._solver.factorise(self)

    def factorise_near(self, near: PeriodicSolution) -> None:
        """Give this solution its own Jacobian solved through the factors of ``near`` (a
        factorised solution of the same equations nearby): iterative refinement with them
        (:class:`~seatwin.assembly.nearby_lu.NearbyFactorisation`), factorised only when that
        contracts too slowly. Its sensitivities and the chord steps from it are then its own
        Jacobian's, at the cost of one Jacobian evaluation instead of a factorisation."""
        if self._solver is None:
            raise ValueError("factorise_near: the solution has no solver")
        if near._lu is None or near.key != self.key:
            raise ValueError(
                "factorise_near: the nearby solution must be factorised and of the same "
                "equations (grid and symmetry)"
            )
        self._solver.factorise_near(self, near._lu)

    def without_factorisation(self) -> PeriodicSolution:
        """The same solution without its factorised Jacobian (memory: 24-48 MB for an engine
        cycle)."""
        return replace(self, _lu=None)

    def without_symmetry(self) -> PeriodicSolution:
        """The same cycle as a solution of the solver without symmetric copies (every subsystem
        solved for, over the whole period), its factorisation still to be made; ``self`` when it
        has no active copies.

        A symmetric solution also solves the full equations, but its sensitivities do not tell
        one copy's parameter from the others: a copy's states are the representative's, so a
        derivative with respect to one cylinder's parameter would move every cylinder's states
        while only that cylinder's own equations see the change. Derivatives with respect to
        one copy's (or the representative's) own parameters need this form."""
        solver = self._solver
        if not solver.copy_prefixes:
            return self
        key, full = _solver(
            self.model, self.period, self.n_intervals, self.stages, solver.symmetry, (),
            solver.shift_names, solver.pin_phase,
        )  # fmt: skip
        W = full.guess_from_trajectory(self.X, self.Z)
        pins = full.start_phase(W)
        return replace(
            self,
            W=W,
            key=key,
            _lu=None,
            _solver=full,
            scale=None,
            lu_exact=True,
            pin_values=pins,
            _computed=None,
        )


class PeriodicSolver:
    """Builds and caches the collocation residual of a model for one grid and symmetry pattern."""

    def __init__(
        self,
        model,
        period,
        n_intervals,
        stages=2,
        symmetry=None,
        active=None,
        shift=None,
        pin_phase=False,
    ):
        if stages not in RADAU:
            raise ValueError(f"stages must be one of {sorted(RADAU)}, got {stages}")
        self.model, self.T, self.N, self.s = model, float(period), int(n_intervals), stages
        self.symmetry, self.pin_phase = symmetry, bool(pin_phase)
        self.h = self.T / self.N
        self.nonmonotone = 3  # Newton steps allowed to raise the residual before Armijo rules
        self.last_scale = None  # row scale of the last Newton solve's convergence test
        c, A = RADAU[stages]
        self.c, self.A = c, A
        nx, nz = model.n_states, model.n_unknowns
        self.nx, self.nz = nx, nz
        self.shift_names = dict(shift or {})
        # ---- symmetry: map copy variables to representative variables and interval shifts
        self.copy_of: dict[int, tuple[int, int]] = {}  # point-variable index -> (rep index, di)
        # active copies: prefix -> (representative's prefix, shift in intervals)
        self.copy_prefixes: dict[str, tuple[str, int]] = {}
        # variable of a copy -> whether it repeats its representative's shifted (checked on first
        # use by PeriodicSolution.columns)
        self.repeats: dict[str, bool] = {}
        self._tiles: dict = {}  # the last parameters and inputs tiled over the intervals
        self._copy_source: dict[str, tuple[str, int] | None] = {}
        names = model.x_names + model.z_names
        where = {n: i for i, n in enumerate(names)}
        for sym in symmetry or []:
            for prefix, tshift in sym.copies.items():
                if active is not None and prefix not in active:
                    continue
                di = tshift / self.h
                if abs(di - round(di)) > 1e-6:
                    raise ValueError(
                        f"symmetry copy {prefix!r}: shift {tshift:g} s is not a multiple of the "
                        f"interval {self.h:g} s; choose n_intervals so that it is"
                    )
                di = int(round(di)) % self.N
                self.copy_prefixes[prefix] = (sym.representative, di)
                for i, n in enumerate(names):
                    base = strip_prefix(n, prefix)
                    if base is None:
                        continue
                    rep = _with_prefix(n, prefix, sym.representative)
                    if rep not in where:
                        raise SolverError(
                            f"symmetry: {n} has no counterpart {rep} in {sym.representative!r}"
                        )
                    self.copy_of[i] = (where[rep], di)
        nv = nx + nz
        # states nothing depends on (a free shaft angle) are held at their start value
        self.dead = [i for i in model.dead_states if i not in self.copy_of]
        x_start, _ = model.start_values()
        self.dead_values = np.array([x_start[i] for i in self.dead])
        dead_set = set(self.dead)
        self.free = [i for i in range(nv) if i not in self.copy_of and i not in dead_set]
        free_set = set(self.free)
        N, s = self.N, self.s
        # ---- evenly spaced copies: the rest of the system is solved over one n-th of the period
        self.subperiods, rep_vars = self._subperiods(symmetry, names)
        M = N // self.subperiods  # intervals over which the shared variables are unknowns
        self.M = M
        shared = [i for i in self.free if i not in rep_vars]
        shift_of = {model.x_names.index(n): v for n, v in self.shift_names.items()}
        # unknowns of each point (interval k, stage j): every free variable in the first M
        # intervals, the representative's alone after them (the shared ones repeat)
        rep_only = [i for i in self.free if i in rep_vars]
        pos = {}
        owner = []  # (point, variable) of each entry of W
        for k in range(N):
            for j in range(s):
                for i in self.free if k < M else rep_only:
                    pos[k, j, i] = len(owner)
                    owner.append(((k * s + j), i))
        self.n_w = len(owner)
        self._owner_point = np.array([o[0] for o in owner], dtype=np.int64)
        self._owner_var = np.array([o[1] for o in owner], dtype=np.int64)
        # gather index: full value of variable i at (interval k, stage j) from W
        idx = np.empty((N, s, nv), dtype=np.int64)
        dpos = {i: k for k, i in enumerate(self.dead)}
        # additive offsets: a copy taking the representative's value from the previous period
        # subtracts the representative's per-period shift (angles)
        offset = np.zeros((N, s, nv))
        shared_set = set(shared)
        grown = sorted(names[i] for i in shared_set & set(shift_of))
        if grown:
            raise ValueError(
                f"symmetry with shared_period: {', '.join(grown)} outside the group grows by a "
                "shift per period; repeating it every sub-period is not supported (leave "
                "shared_period off)"
            )
        for k in range(N):
            for j in range(s):
                for i in range(nv):
                    if i in dpos:
                        idx[k, j, i] = self.n_w + dpos[i]
                        continue
                    if i in self.copy_of:
                        r, di = self.copy_of[i]
                        if r in dpos:
                            idx[k, j, i] = self.n_w + dpos[r]
                            continue
                        idx[k, j, i] = pos[(k - di) % N, j, r]
                        if k - di < 0 and r in shift_of:
                            offset[k, j, i] = -shift_of[r]
                    elif i in shared_set:
                        idx[k, j, i] = pos[k % M, j, i]
                    else:
                        idx[k, j, i] = pos[k, j, i]
        # ---- residual rows kept: rows matched to the unknowns of the interval
        st = model.structure
        row_var = list(range(nx)) + [nx + st.alg_var[r] for r in range(nz)]
        self.idx = idx
        self.offset = offset.reshape(N * s, nv)
        self.last = np.array([((k - 1) % N) * s + (s - 1) for k in range(N)])
        shift_vec = np.zeros(nx)
        for n, v in self.shift_names.items():
            if n not in model.x_names:
                raise KeyError(f"shift: {n!r} is not a state of model {model.name!r}")
            shift_vec[model.x_names.index(n)] = v
        self.shift_vec = shift_vec
        # phase pinning: the shifted states (crank angles) start the period at fixed values (those
        # of the guess) instead of closing periodically; see periodic_steady_state
        self.pin = (
            np.array(
                [model.x_names.index(n) for n in self.shift_names if where[n] in free_set],
                dtype=int,
            )
            if pin_phase
            else np.zeros(0, dtype=int)
        )
        self.pin_values = np.zeros(len(self.pin))
        # local column c of interval k -> position in W (or -1 for dead variables)
        n_w = self.n_w
        col_of = np.empty((N, nx + s * nv), dtype=np.int64)
        for k in range(N):
            x0_cols = idx[(k - 1) % N, s - 1, :nx]
            X_cols = idx[k, :, :nx].ravel()  # stage-major, as X[j*nx + i]
            Z_cols = idx[k, :, nx:].ravel()
            if k == 0 and len(self.pin):
                x0_cols = x0_cols.copy()
                x0_cols[self.pin] = n_w  # pinned start values: constants, no Jacobian column
            col_of[k] = np.concatenate([x0_cols, X_cols, Z_cols])
        col_of[col_of >= n_w] = -1
        # ---- residual and Jacobian, evaluated numerically interval by interval: one SX function
        # of an interval per group of intervals with the same rows (only the rows of the
        # interval's unknowns, so the equations of symmetric copies and repeated sub-periods
        # drop out), mapped over the group's intervals, its sparse Jacobian scattered into the
        # global matrix. Rows: group after group, interval after interval.
        self.groups: list[_IntervalGroup] = []
        labels = [f"collocation of {n}" for n in model.x_names] + [
            model.structure.alg_labels[r] for r in range(nz)
        ]
        self.t = np.array([(k + c[j]) * self.h for k in range(N) for j in range(s)])
        row_label, row_time, row_point, row_var_of = [], [], [], []
        first_row = 0
        for lo, hi in ((0, M), (M, N)):
            if hi <= lo:
                continue
            mine = set(self.free if lo == 0 else rep_only)
            keep = [r for r in range(nv) if row_var[r] in mine]
            keep_local = np.array([j * nv + r for j in range(s) for r in keep], dtype=np.int64)
            g = _IntervalGroup(self, lo, hi, keep_local, col_of, first_row)
            self.groups.append(g)
            first_row += (hi - lo) * g.n_keep
            for k in range(lo, hi):
                for j in range(s):
                    row_label += [labels[r] for r in keep]
                    row_time += [self.t[k * s + j]] * len(keep)
                    row_point += [k * s + j] * len(keep)
                    row_var_of += [row_var[r] for r in keep]
        assert first_row == self.n_w, (first_row, self.n_w)
        self.row_label = row_label
        self.row_time = np.array(row_time)
        # the (stage point, matched variable) of each residual row, as _owner_* of each unknown
        self._row_point = np.array(row_point, dtype=np.int64)
        self._row_var = np.array(row_var_of, dtype=np.int64)
        self._g_rows = np.concatenate([g.g_rows for g in self.groups])
        self._g_cols = np.concatenate([g.g_cols for g in self.groups])
        self._sens_cache = {}
        # stage times and quadrature weights
        b = A[-1]
        self.weights = np.tile(b * self.h, N)
        xn, zn = model.nominal_values()
        nom = np.concatenate([xn, zn])
        self.nominal = nom[self._owner_var]

    def _subperiods(self, symmetry, names) -> tuple[int, set[int]]:
        """``(n, representative's variables)`` for a symmetry group with ``shared_period``
        whose copies are all active and spaced evenly (shifts k T / n, k = 1 .. n - 1): the
        variables outside the group then repeat every T / n and are solved over the first n-th
        only. ``(1, all free variables)`` otherwise."""
        groups = [g for g in symmetry or [] if any(c in self.copy_prefixes for c in g.copies)]
        if len(groups) > 1:  # the rest is not shifted by one group alone: no sub-period
            return 1, set(self.free)
        for sym in groups:
            if not sym.shared_period or any(c not in self.copy_prefixes for c in sym.copies):
                continue
            n = len(sym.copies) + 1
            shifts = sorted(self.copy_prefixes[c][1] for c in sym.copies)
            if self.N % n or shifts != [k * (self.N // n) for k in range(1, n)]:
                raise ValueError(
                    f"symmetry of {sym.representative!r} with shared_period: the {n - 1} copies "
                    f"must be shifted by k T/{n} (k = 1..{n - 1}) on a grid of a multiple of {n} "
                    f"intervals; shifts found {shifts} intervals of {self.N}"
                )
            rep = {i for i in self.free if strip_prefix(names[i], sym.representative) is not None}
            return n, rep
        return 1, set(self.free)

    def copy_source(self, name: str) -> tuple[str, int] | None:
        """``(representative's variable, shift in stage points)`` when ``name`` belongs to an
        active symmetric copy (its value at stage point i is the representative's at
        i - shift, cyclically), else None."""
        if name not in self._copy_source:
            src = None
            for prefix, (rep, di) in self.copy_prefixes.items():
                if strip_prefix(name, prefix) is not None:
                    src = (_with_prefix(name, prefix, rep), di * self.s)
                    break
            self._copy_source[name] = src
        return self._copy_source[name]

    @staticmethod
    def _over(f: ca.Function, n: int) -> ca.Function:
        """``f`` of one interval mapped over ``n`` intervals (:func:`parallel_map`: two threads
        by default). Not with ``reduce_in`` for the inputs that are the same in every interval:
        that form of ``map`` takes no thread count and ran the engine's residual in 38 ms
        against 19 ms; they are tiled instead, see :meth:`_interval_inputs`."""
        return parallel_map(f, n)

    def _interval_function(self, keep_local) -> ca.Function:
        return collocation_interval(self.model, self.h, self.s, keep_local)

    # ------------------------------------------------------------------ evaluation
    def _interval_inputs(self, W, p, u):
        nx, s, N = self.nx, self.s, self.N
        Wext = np.concatenate([W, self.dead_values]) if self.dead else np.asarray(W, float)
        full = Wext[self.idx.reshape(N * s, -1)] + self.offset  # (N*s, nv)
        x0 = full[self.last, :nx].copy()
        x0[0] -= self.shift_vec
        if len(self.pin):
            x0[0, self.pin] = self.pin_values
        pts = full.reshape(N, s, -1)
        X = pts[:, :, :nx].reshape(N, s * nx)
        Z = pts[:, :, nx:].reshape(N, -1)
        tk = np.arange(N) * self.h
        # parameters and inputs are the same in every interval: N copies (C-ordered (N, n)
        # arrays), kept while p and u stay the same (a warm point's residuals share them)
        P, U = _tiled(self._tiles, p, u, N)
        # C-ordered (N, n) arrays are the column-major data of the mapped (n x N) inputs, as
        # Tiered.evaluate takes them (no conversion through CasADi's DM)
        return [x0, X, Z, tk, P, U]

    def start_phase(self, W) -> np.ndarray:
        """Values of the pinned states at t = 0 that W implies when it closes periodically (the
        phase of a guess)."""
        if not len(self.pin):
            return np.zeros(0)
        Wext = np.concatenate([W, self.dead_values]) if self.dead else np.asarray(W, float)
        full = Wext[self.idx.reshape(self.N * self.s, -1)] + self.offset
        return full[self.last[0], self.pin] - self.shift_vec[self.pin]

    def grid_phase(self, W) -> np.ndarray:
        """The phase of the guess W (:meth:`start_phase`) moved to the nearest one at which the
        first pinned state is a whole multiple of its increment per interval (shift / N); every
        pinned state moves by the same fraction of its own increment (one time shift, so the
        angles keep their offsets).

        Where the stage points fall on the cycle moves the discrete periodic solution by its
        collocation error (the W8L50DF engine's peak cylinder pressure by 0.17 % between two
        phases at 75 % load); a Newton solve pinned on this phase gives one discrete solution
        per operating point, whatever the guess (a marched cold start, a transient's end)."""
        phase = self.start_phase(W)
        if not len(self.pin):
            return phase
        step = self.shift_vec[self.pin] / self.N
        if step[0] == 0.0:
            return phase
        k = phase[0] / step[0]
        return phase + (np.round(k) - k) * step

    def R(self, W, p, u):
        """Collocation residual at W (kept rows: group after group, interval after interval)."""
        ins = self._interval_inputs(W, p, u)
        # each group's mapped (n_keep x count) output, column-major: interval after interval
        rs = [g.R_int.evaluate(*g.inputs(ins))[0] for g in self.groups]
        return rs[0] if len(rs) == 1 else np.concatenate(rs)

    def RJ(self, W, p, u):
        """Residual and its sparse Jacobian dR/dW (scipy CSC)."""
        ins = self._interval_inputs(W, p, u)
        rs, vals = [], []
        for g in self.groups:
            r, v = g.RJ_int.evaluate(*g.inputs(ins), copy=False)
            rs.append(r.copy())
            vals.append(v[g.ok])  # nonzeros, interval after interval
        Js = sp.coo_matrix(
            (np.concatenate(vals), (self._g_rows, self._g_cols)), shape=(self.n_w, self.n_w)
        ).tocsc()
        return (rs[0] if len(rs) == 1 else np.concatenate(rs)), Js

    # ------------------------------------------------------------------ guesses
    def guess_from_trajectory(self, X: np.ndarray, Z: np.ndarray) -> np.ndarray:
        """W from full values at the stage times (arrays (N*s, nx) and (N*s, nz))."""
        full = np.concatenate([X, Z], axis=1)  # (N*s, nv)
        return full[self._owner_point, self._owner_var]

    def expand(self, W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        Wext = np.concatenate([W, self.dead_values]) if self.dead else W
        full = Wext[self.idx.reshape(self.N * self.s, -1)] + self.offset
        return full[:, : self.nx], full[:, self.nx :]

    # ------------------------------------------------------------------ Newton
    def chord(self, W0, p, u, lu, scale, tol=1e-6, max_iter=30, rate=0.5, fixed_point=None):
        """Simplified (chord) Newton with the factorised Jacobian ``lu`` of a nearby solution.

        W <- W - J0^-1 R(W, p): each step costs one residual and one back substitution (about
        1/15 of a Newton step with a fresh Jacobian). Measured on the W8L50DF valve-leak
        designs (benchmarks/bench_trust_engine.py), ``rate`` 0.5 beats 0.3 and 0.85: slower
        contraction is better handed to one new factorisation (periodic_steady_state).
        ``fixed_point(W, p) -> p`` updates parameters that depend on the solution (a friction
        law's peak pressure) at the start iterate and between steps.
        Returns ``(W, p, iterations, scaled residual, converged)``: converged when the scaled
        residual is below ``tol`` (and ``fixed_point`` has settled). As soon as a step contracts
        the residual by less than ``rate``, or the observed contraction would need more than
        ``max_iter`` steps in all to reach ``tol``, the iterate with the smallest residual so far
        is returned unconverged (the caller runs full Newton from it); None when no residual
        was finite. The default ``tol`` 1e-6 is looser than full Newton's: on the W8L50DF
        engine a scaled residual of 1e-6 leaves the outputs within 3e-5 of the fully converged
        ones, far below the collocation error, where 9e-6 left the turbocharger speed 1.1e-4
        off (1.8 rev/min, 6 % of the change that 5 K of ambient temperature makes;
        tests/test_engine.py); the achieved residual is kept in the solution.
        """
        W = np.asarray(W0, float).copy()
        p = np.asarray(p, float).copy()
        self.pin_values = self.start_phase(W)
        if fixed_point is not None:
            # the solution-dependent parameters from the start iterate (a tangent prediction)
            # before the first residual: the first step then corrects for their change too,
            # instead of the second residual meeting it
            p = np.asarray(fixed_point(W, p), float)
        prev = np.inf
        best = None
        for it in range(max_iter + 1):
            r = np.asarray(self.R(W, p, u)).ravel()
            if not np.all(np.isfinite(r)):
                return best
            rel = float(np.max(np.abs(r) / scale)) if r.size else 0.0
            _log.info("chord %d: scaled residual %.3e", it, rel)
            if best is None or rel < best[3]:
                best = (W, p, it, rel, False)
            settled = True
            if fixed_point is not None:
                p_new = fixed_point(W, p)
                settled = bool(np.all(p_new == p))
                p = p_new
            # the error left after a step contracting by `ratio` is about rel / (1 - ratio)
            # (geometric tail; RADAU5's stopping rule): a slowly contracting chord must get
            # further below tol than a fast one
            ratio = min(rel / prev, 0.9) if it > 0 else 0.0
            if rel < tol * (1.0 - ratio) and settled:
                return W, p, it, rel, True
            if it == max_iter:
                return best
            if it > 1 and rel > tol:
                # a chord step costs a residual and a back substitution, about 1/15 of a Newton
                # step with a fresh factorisation (W8L50DF: 25 against 400 ms): slow contraction
                # pays as long as the steps it predicts to reach tol fit in max_iter
                if ratio >= rate or (
                    ratio > 0 and it + math.log(tol / rel) / math.log(ratio) > max_iter
                ):
                    return best
            prev = rel
            W = W - lu.solve(r)
        return best

    def row_scale(self, J, W):
        """Row scale of the convergence test: sum_j |J_ij| max(nominal_j, |W_j|)."""
        mag = np.maximum(self.nominal, np.abs(W))
        scale = np.asarray(abs(J) @ mag).ravel()
        return np.where(scale > 0, scale, 1.0)

    def solve(self, W0, p, u, tol=1e-9, max_iter=30, what="periodic steady state"):
        """Newton on the collocation equations: plain steps while they keep the residual finite
        and decreasing on the whole, halved steps (Armijo on the scaled residual) otherwise.

        Converged when the scaled residual |r_i| / sum_j |J_ij| max(nominal_j, |W_j|) is below
        ``tol``, or below ``1000 tol`` with a Newton correction under 1e-9 of every variable's
        magnitude (the rounding floor).
        """
        W = np.asarray(W0, float).copy()
        self.pin_values = self.grid_phase(W)
        nom = self.nominal
        lu = None
        best = np.inf
        for it in range(max_iter + 1):
            R, J = self.RJ(W, p, u)
            r = np.asarray(R).ravel()
            if not np.all(np.isfinite(r)):
                break
            Js = J
            # row scale: size of the row's terms at the variables' nominal or actual magnitude
            # (whichever is larger, so a poor nominal value cannot make rounding look large)
            mag = np.maximum(nom, np.abs(W))
            scale = self.row_scale(Js, W)
            self.last_scale = scale
            rel = np.max(np.abs(r) / scale) if r.size else 0.0
            try:
                lu = sparse_lu(Js.tocsc())
            except RuntimeError as err:
                raise ConvergenceError(
                    f"{what}: the collocation Jacobian is singular ({err}); check that every "
                    "state is determined over the period",
                    partial=W,
                ) from err
            _log.info("newton %d: scaled residual %.3e", it, rel)
            if rel < tol:
                return W, it, float(rel), lu
            if it == max_iter:
                break
            dW = lu.solve(-r)
            step = float(np.max(np.abs(dW) / mag)) if dW.size else 0.0
            if rel < 1e3 * tol and step < 1e-9:
                # the residual sits at its rounding floor: the Newton correction is below 1e-9 of
                # every variable's nominal size
                return W, it, float(rel), lu
            norm = np.linalg.norm(r / scale)
            best = min(best, norm)
            alpha = 1.0
            accepted = False
            while alpha >= 1 / 256:
                Wt = W + alpha * dW
                rt = np.asarray(self.R(Wt, p, u)).ravel()
                nt = np.linalg.norm(rt / scale) if np.all(np.isfinite(rt)) else np.inf
                # full steps may raise the residual moderately (non-monotone Newton); shorter
                # steps must decrease it
                if (alpha == 1.0 and it < self.nonmonotone and nt < 10 * best) or nt < (
                    1 - 1e-4 * alpha
                ) * norm:
                    accepted = True
                    break
                alpha *= 0.5
            if not accepted:
                if rel < 1e3 * tol:
                    # stalled at a residual 1000 tol or below: the C1 switches of the model
                    # (valve-lift and flow-reversal blends) keep Newton from the last digits;
                    # the solution is returned with its achieved residual (solution.residual)
                    return W, it, float(rel), lu
                break
            W = Wt
        r = np.asarray(self.R(W, p, u)).ravel()
        order = np.argsort(-np.abs(np.nan_to_num(r, nan=np.inf)))[:5]
        worst = [
            f"{self.row_label[i]} at t = {self.row_time[i]:.4g} s (residual {r[i]:.3g})"
            for i in order
        ]
        raise ConvergenceError(
            f"{what} of model {self.model.name!r} did not converge in {it} Newton "
            "iterations; largest residuals: "
            + "; ".join(worst)
            + ". Give a better guess (e.g. guess='simulate') or refine the grid.",
            partial=W,
        )

    def factorise(self, sol: PeriodicSolution) -> None:
        """Give ``sol`` the factorised Jacobian at its own solution (after a chord solve)."""
        if not sol.lu_exact or sol._lu is None:
            self.pin_values = sol.pin_values
            _, J = self.RJ(sol.W, sol.p, sol.u)
            sol._lu = sparse_lu(J.tocsc())
            sol.lu_exact = True
            if sol.scale is None:
                sol.scale = self.row_scale(J, sol.W)

    def factorise_near(self, sol: PeriodicSolution, near_lu) -> None:
        """Give ``sol`` its own Jacobian solved by iterative refinement with ``near_lu``
        (:meth:`PeriodicSolution.factorise_near`)."""
        self.pin_values = sol.pin_values
        _, J = self.RJ(sol.W, sol.p, sol.u)
        sol._lu = NearbyFactorisation(J, near_lu, factorise=sparse_lu)
        sol.lu_exact = True
        if sol.scale is None:
            sol.scale = self.row_scale(J, sol.W)

    def predict(self, sol: PeriodicSolution, p_new) -> np.ndarray:
        """Tangent predictor W + dW/dp (p_new - p): from the tangents of
        :meth:`cache_tangents` when they cover the changed parameters, else one directional
        derivative of the residual (forward mode, dR/dp dp) and one back substitution."""
        dp = np.asarray(p_new, float) - sol.p
        if not np.any(dp):
            return sol.W.copy()
        changed = np.nonzero(dp)[0]
        cols = self._cached_tangents(sol)
        if cols is not None and all(int(i) in cols for i in changed):
            return sol.W + np.column_stack([cols[int(i)] for i in changed]) @ dp[changed]
        d = self._residual_parameter_derivative(sol, changed, dp[changed][:, None])
        return sol.W - sol._lu.solve(d[:, 0])

    @staticmethod
    def _cached_tangents(sol: PeriodicSolution) -> dict | None:
        cache = sol._tangents
        if (
            cache is None
            or cache["key"] != (id(sol._lu), id(sol.W))
            or not np.array_equal(cache["p"], sol.p)
        ):
            return None
        return cache["cols"]

    @with_solver_blas
    def cache_tangents(self, sol: PeriodicSolution, names) -> None:
        """Keep on ``sol`` the tangent dW/dp_i = -J^-1 dR/dp_i of each parameter in ``names``,
        with its factorisation (its own or a nearby one's, as the predictor uses), one
        directional derivative and one back substitution per parameter, so that each column
        is a function of ``sol`` and its parameter only, whatever other columns are kept
        (bit for bit: a resumed study predicts as an uninterrupted one)."""
        if sol._lu is None:
            raise ValueError("cache_tangents needs a factorised solution (factorise it first)")
        m = self.model
        cols = self._cached_tangents(sol)
        if cols is None:
            cols = {}
            sol._tangents = {"key": (id(sol._lu), id(sol.W)), "p": sol.p.copy(), "cols": cols}
        for name in names:
            i = int(m.parameter_index[name])
            if i not in cols:
                d = self._residual_parameter_derivative(sol, [i], np.ones((1, 1)))
                cols[i] = -sol._lu.solve(d[:, 0])

    def _residual_parameter_derivative(self, sol: PeriodicSolution, pidx, V) -> np.ndarray:
        """dR/dp[pidx] V at ``sol`` (rows of the cycle residual x columns of V; V has one row
        per parameter of ``pidx``), forward mode in those parameters along each column of V,
        broadcast to every interval (CasADi reads a matrix input column-major)."""
        V = np.asarray(V, float)
        k = V.shape[1]
        fs = self._parameter_derivative(pidx, k)
        self.pin_values = sol.pin_values
        ins = self._interval_inputs(sol.W, sol.p, sol.u)
        Vflat = V.ravel(order="F")
        blocks = []
        for g, f in zip(self.groups, fs, strict=True):
            Jp = f.evaluate(*g.inputs(ins), np.tile(Vflat, g.count))[0]
            # mapped output (n_keep x count k), column-major: interval i's block of k columns
            # is at [(i k + j) n_keep + row]
            blocks.append(
                Jp.reshape(g.count, k, g.n_keep).transpose(0, 2, 1).reshape(g.count * g.n_keep, k)
            )
        return np.vstack(blocks)

    def _parameter_derivative(self, pidx, n_dir: int = 1) -> list[Tiered]:
        """Mapped dR/dp[pidx] V for the parameters ``pidx`` (forward mode; V has len(pidx) rows
        and ``n_dir`` columns, the same in every interval), one per group of intervals, cached
        per parameter set.

        Differentiating with respect to the listed parameters only keeps the operations that
        depend on them: for an ambient temperature or a load that is a small part of the
        residual, far cheaper than a directional derivative in the space of all parameters.
        """
        key = ("dR/dp", tuple(int(i) for i in pidx), int(n_dir))
        if key not in self._sens_cache:
            if len(self._sens_cache) >= 32:  # parameter sets of a study are few; bound memory
                self._sens_cache.pop(next(iter(self._sens_cache)))
            V = ca.SX.sym("V", len(pidx), int(n_dir))
            fs = []
            for g in self.groups:
                ins, r_loc = g.sx
                sub = ca.vertcat(*[ins[4][int(i)] for i in pidx])
                jt = ca.jtimes(r_loc, sub, V)
                fs.append(Tiered(ca.Function("radau_interval_dp", [*ins, V], [jt]), g.over))
            self._sens_cache[key] = fs
        return self._sens_cache[key]

    @with_solver_blas
    def sensitivity(
        self, sol: PeriodicSolution, wrt: list[str], directions: np.ndarray | None = None
    ) -> np.ndarray:
        """dW/dp = -(dR/dW)^-1 dR/dp for the parameters ``wrt`` (implicit function theorem).

        ``directions``: a (len(wrt), n) matrix V whose columns are directions in those
        parameters; the result is then dW/dp V, n columns (one for a pattern of parameters moved
        together, instead of one per parameter). Default: the identity."""
        m = self.model
        self.factorise(sol)
        pidx = [m._pindex[n] for n in wrt]
        V = np.eye(len(pidx)) if directions is None else np.asarray(directions, float)
        if V.ndim != 2 or V.shape[0] != len(pidx):
            raise ValueError(
                f"directions must have one row per parameter of wrt ({len(pidx)}), got shape "
                f"{V.shape}"
            )
        return -sol._lu.solve(self._residual_parameter_derivative(sol, pidx, V))


class _IntervalGroup:
    """Intervals ``lo .. hi - 1`` of a :class:`PeriodicSolver` that keep the same residual rows
    (``keep_local``, of one interval's s (nx + nz) rows): their interval function mapped over
    them, with its Jacobian, and where the Jacobian's nonzeros go in the cycle's matrix (rows
    from ``first_row``; ``col_of``: W position of each interval's local columns, -1 for none)."""

    def __init__(self, solver, lo, hi, keep_local, col_of, first_row):
        self.lo, self.hi, self.count = int(lo), int(hi), int(hi) - int(lo)
        self.whole = self.lo == 0 and self.hi == solver.N
        self.n_keep = len(keep_local)
        interval = solver._interval_function(keep_local)
        ins = interval.sx_in()
        r_loc = interval.call(ins)[0]
        J_loc = ca.jacobian(r_loc, ca.vertcat(*ins[:3]))
        self.sx = (ins, r_loc)
        # evaluated in CasADi's virtual machine until the compiled versions are ready (built in
        # the background, cached on disk: assembly.compiled)
        self.R_int = Tiered(interval, self.over)
        self.RJ_int = Tiered(ca.Function("radau_interval_jac", ins, [r_loc, J_loc]), self.over)
        rows_l, cols_l = (np.asarray(a) for a in J_loc.sparsity().get_triplet())
        # nonzeros of the mapped output: the local (column-major) order, block after block
        g_rows = (
            first_row + np.arange(self.count)[:, None] * self.n_keep + rows_l[None, :]
        ).ravel()
        g_cols = col_of[lo:hi][:, cols_l].ravel()
        self.ok = g_cols >= 0
        self.g_rows, self.g_cols = g_rows[self.ok], g_cols[self.ok]

    def over(self, f: ca.Function) -> ca.Function:
        return PeriodicSolver._over(f, self.count)

    def inputs(self, ins: list[np.ndarray]) -> list[np.ndarray]:
        """This group's rows of the interval inputs (C-ordered (N, n) arrays, or (N,))."""
        return ins if self.whole else [a[self.lo : self.hi] for a in ins]


def strip_prefix(name: str, prefix: str) -> str | None:
    """``name`` without the dotted ``prefix`` (also inside ``der(``, ``der2(``, ``inStream(``:
    ``der(cyl1.x)`` -> ``x``), or None when it does not start with it."""
    for form in (f"{prefix}.", f"der({prefix}.", f"der2({prefix}.", f"inStream({prefix}."):
        if name.startswith(form):
            return name[len(form) :]
    return None


def _with_prefix(name: str, old: str, new: str) -> str:
    for head in ("", "der(", "der2(", "inStream("):
        if name.startswith(f"{head}{old}."):
            return f"{head}{new}." + name[len(head) + len(old) + 1 :]
    return name


def _to_scipy(M) -> sp.csc_matrix:
    M = ca.DM(M)
    sparsity = M.sparsity()
    rows, cols = sparsity.get_triplet()
    return sp.csc_matrix((np.asarray(M.nonzeros()), (rows, cols)), shape=M.shape)


#: fill-reducing column orderings tried by :func:`sparse_lu` (SuperLU's ``permc_spec``)
ORDERINGS = ("COLAMD", "MMD_AT_PLUS_A")
#: the ordering that factorised fastest, per sparsity pattern (shape, nnz, hash of the
#: indices); chosen once per process by timing each of :data:`ORDERINGS`
_ORDERING_BY_PATTERN: dict[tuple, str] = {}
#: how :func:`sparse_lu` chooses among :data:`ORDERINGS` for a new pattern: ``"time"`` (the
#: fastest factorisation) or ``"fill"`` (the fewest nonzeros in L + U: the same choice in every
#: process, so that runs which must agree bit for bit, such as a resumed dataset, factorise
#: alike; the dataset generator sets it)
ORDERING_CHOICE = "time"


def _pattern_key(J: sp.csc_matrix) -> tuple:
    return (J.shape, J.nnz, hash(J.indptr.tobytes()), hash(J.indices.tobytes()))


def _diagonal_lu(J: sp.csc_matrix, permc_spec: str, b: np.ndarray):
    """SuperLU with diagonal pivots and ``permc_spec``, or None when inaccurate or singular."""
    try:
        lu = spla.splu(J, permc_spec=permc_spec, diag_pivot_thresh=0.0)
        x = lu.solve(b)
        if np.all(np.isfinite(x)) and np.linalg.norm(J @ x - b) < 1e-10 * np.linalg.norm(b):
            return lu
    except RuntimeError:  # exactly singular with these pivots
        pass
    return None


def sparse_lu(J: sp.csc_matrix, permc_spec: str | None = None):
    """Sparse LU of a cycle Jacobian (SuperLU) preferring diagonal pivots.

    The rows are matched to the unknowns (structural analysis), so the diagonal is a natural
    pivot: ``diag_pivot_thresh = 0`` keeps it whenever it is nonzero. On the W8L50DF cycle that
    cuts the fill from 3.2 M to 2.0 M and the factorisation and back substitutions by about
    40 %. Checked on one solve (J x = J 1, measured residual 1e-15 relative): when the residual
    exceeds 1e-10 relative (a small pivot grew the factors), the matrix is refactorised with
    partial pivoting (SuperLU's default).

    The column ordering (``permc_spec``, default: chosen per sparsity pattern) matters as much:
    on the symmetric W8L50DF cycle COLAMD factorises in 0.33 s against 1.6 s for minimum degree
    on A^T + A, on the cycle with one cylinder solved apart (a valve leak) it is the other way
    round (0.57 s against 0.31 s, back substitution 15 against 8 ms; benchmarks/bench_engine.py).
    The first factorisation of a pattern times each of :data:`ORDERINGS` and the fastest
    accurate one is used for that pattern from then on.
    """
    b = J @ np.ones(J.shape[1])
    key = _pattern_key(J)
    spec = permc_spec or _ORDERING_BY_PATTERN.get(key)
    if spec is not None:
        lu = _diagonal_lu(J, spec, b)
    else:  # first factorisation of this pattern: time each ordering, keep the fastest
        lu, best_time = None, np.inf
        for spec in ORDERINGS:
            t0 = time.perf_counter()
            trial = _diagonal_lu(J, spec, b)
            elapsed = time.perf_counter() - t0
            if trial is not None and ORDERING_CHOICE == "fill":
                elapsed = float(trial.L.nnz + trial.U.nnz)  # deterministic: the fill
            if trial is not None and elapsed < best_time:
                lu, best_time = trial, elapsed
                _ORDERING_BY_PATTERN[key] = spec
        if lu is not None:
            _log.info("sparse LU ordering for a %d x %d pattern: %s (%.3f s)", J.shape[0],
                      J.shape[1], _ORDERING_BY_PATTERN[key], best_time)  # fmt: skip
    return lu if lu is not None else spla.splu(J)


def collocation_interval(model, h: float | None, stages: int = 2, keep=None, name="radau_interval"):
    """Radau IIA residual of one interval of length ``h`` [s] as a CasADi SX Function.

    Inputs ``(x0, X, Z, tk, p, u)``: the state at the interval start, the stage states
    ``X[j*nx + i]`` and unknowns ``Z[j*nz + i]`` (stage-major), the interval's start time, the
    parameters and inputs. Output: the rows ``keep`` (default all) of, stage after stage,
    ``X_i - x0 - h sum_j A_ij f(t_k + c_j h, X_j, Z_j)`` and ``g(t_k + c_i h, X_i, Z_i)``.

    ``h=None``: the step is an input instead, ``(x0, X, Z, tk, h, p, u)``, so one function (and
    one compiled library) serves every step length (the marcher's halved steps).
    """
    c, A = RADAU[stages]
    nx, nz = model.n_states, model.n_unknowns
    x0 = ca.SX.sym("x0", nx)
    X = ca.SX.sym("X", nx * stages)
    Z = ca.SX.sym("Z", nz * stages)
    tk = ca.SX.sym("tk")
    h_in = None
    if h is None:
        h = h_in = ca.SX.sym("h")
    p = ca.SX.sym("p", model.p.numel())
    u = ca.SX.sym("u", model.u.numel())
    dae = model.dae_function
    fs, gs = [], []
    for j in range(stages):
        f, g = dae(tk + c[j] * h, X[j * nx : (j + 1) * nx], Z[j * nz : (j + 1) * nz], u, p)
        fs.append(f)
        gs.append(g)
    res = []
    for i in range(stages):
        acc = 0
        for j in range(stages):
            acc = acc + A[i, j] * fs[j]
        res.append(X[i * nx : (i + 1) * nx] - x0 - h * acc)
        res.append(gs[i])
    r = ca.vertcat(*res)
    if keep is not None:
        r = r[list(keep)]
    ins = [x0, X, Z, tk, p, u] if h_in is None else [x0, X, Z, tk, h_in, p, u]
    return ca.Function(name, ins, [r])


def _copy_parameter_pairs(model, sym: Symmetry) -> tuple[np.ndarray, np.ndarray] | None:
    """Index arrays (copy parameters, their representative's) of a symmetry group, cached per
    model; None when a copy has a parameter the representative lacks (never symmetric)."""
    key = ("copy_parameter_pairs", repr(sym))
    if key not in model._cache:
        copy_idx, rep_idx = [], []
        ok = True
        for prefix in sym.copies:
            for name, i in model._pindex.items():
                base = strip_prefix(name, prefix)
                if base is None or base in sym.phase_parameters:
                    continue
                j = model._pindex.get(f"{sym.representative}.{base}")
                if j is None:
                    ok = False
                    break
                copy_idx.append(i)
                rep_idx.append(j)
        model._cache[key] = (
            (np.array(copy_idx, dtype=int), np.array(rep_idx, dtype=int)) if ok else None
        )
    return model._cache[key]


def active_copies(model, symmetry, p) -> tuple[str, ...]:
    """Copies used by the solve: all copies of a group, when every copy's parameters equal the
    representative's (phase parameters excepted), else none of that group.

    A single differing copy breaks the time-shift invariance of everything it is coupled to (the
    shared manifold), so the other copies no longer repeat the representative either.
    """
    active = []
    for sym in symmetry or []:
        pairs = _copy_parameter_pairs(model, sym)
        if pairs is not None and np.array_equal(p[pairs[0]], p[pairs[1]]):
            active.extend(sym.copies)
    return tuple(active)


def resample_periodic(sol: PeriodicSolution, t_new: np.ndarray, shift=None):
    """States and unknowns of the periodic solution ``sol`` at the times ``t_new`` [s] of
    another grid of the same period: ``(X, Z)``, by linear interpolation of each variable over
    the period continued periodically (a state with a per-period ``shift``, such as a crank
    angle, continued by that shift). For warm starts across grid levels: the interpolation
    error is of the order of the coarser grid's step squared, which Newton removes."""
    T = float(sol.period)
    t = np.asarray(sol.t, float)
    order = np.argsort(t)
    t = t[order]
    t_ext = np.concatenate([t - T, t, t + T])
    shifts = np.zeros(sol.X.shape[1])
    for name, v in (shift or {}).items():
        shifts[sol.model.x_names.index(name)] = v

    def sample(A, s):
        A = A[order]
        out = np.empty((len(t_new), A.shape[1]))
        for j in range(A.shape[1]):
            y = np.concatenate([A[:, j] - s[j], A[:, j], A[:, j] + s[j]])
            out[:, j] = np.interp(t_new, t_ext, y)
        return out

    return sample(sol.X, shifts), sample(sol.Z, np.zeros(sol.Z.shape[1]))


def _solver(model, period, n_intervals, stages, symmetry, active, shift, pin_phase):
    """``(key, solver)``: the :class:`PeriodicSolver` of this grid and symmetry pattern, built
    once per model (its key is the solutions' ``key``)."""
    key = (
        "periodic",
        float(period),
        int(n_intervals),
        stages,
        tuple(active),
        tuple(sorted((shift or {}).items())),
        repr(symmetry),
        bool(pin_phase),
    )
    if key not in model._cache:
        model._cache[key] = PeriodicSolver(
            model, period, n_intervals, stages, symmetry, active, shift, pin_phase
        )
    return key, model._cache[key]


@with_solver_blas
def periodic_steady_state(
    model,
    period: float,
    n_intervals: int,
    params=None,
    inputs=None,
    guess=None,
    stages=2,
    symmetry: list[Symmetry] | None = None,
    shift: dict[str, float] | None = None,
    tol=1e-9,
    max_iter=30,
    warmup_periods: int = 3,
    predictor: bool = True,
    chord: bool = True,
    fixed_point=None,
    chord_tol: float = 1e-6,
    pin_phase: bool = False,
    newton: bool = True,
) -> PeriodicSolution:
    """Periodic steady state of ``model`` with ``period`` [s], solved directly (see module doc).

    ``guess``: a previous :class:`PeriodicSolution` (warm start, with a tangent predictor when
    only parameters changed), ``"simulate"`` (run ``warmup_periods`` periods with IDAS from the
    start values and use the last one), or None (start values everywhere; falls back to
    ``"simulate"`` if Newton fails). ``shift``: per-period increments of states such as angles.

    Warm starts with ``chord`` first try simplified Newton with the guess's factorised Jacobian
    to ``chord_tol`` (:meth:`PeriodicSolver.chord`; the solution's ``lu_exact`` is then False
    and sensitivities refactorise once), then, if those contract too slowly, chord steps with
    one new factorisation at their best iterate, and only then full Newton (to ``chord_tol``);
    ``fixed_point(W, p) -> p`` updates solution-dependent parameters during those steps (the
    returned solution's ``p`` holds the settled values). ``newton=False``: when those chord steps
    were tried and did not converge, raise :class:`ConvergenceError` instead of going on with
    full Newton (for a caller that would rather take a smaller step, as parameter continuation:
    on the W8L50DF engine two 12.5 % load steps with chord steps took 1.2 s where one 25 % step
    needed 11 Newton iterations, 7.5 s).

    ``pin_phase``: the ``shift`` states (crank angles) start the period at fixed values
    instead of closing periodically: a Newton solve's at the guess's phase moved onto the grid
    (:meth:`PeriodicSolver.grid_phase`), chord steps' at their guess's. An autonomous periodic
    orbit can be moved along itself (any time shift of a solution is a solution), and each
    angle that only integrates a common speed adds one such freedom per cylinder when the
    kinematic tie between them has been differentiated away; the Jacobian is then singular.
    Pinning the angles fixes the phase; the speed's own periodicity (a governor's integral
    action) still makes every angle advance by its shift over the period.
    """
    p = model.parameter_vector(params)
    u = model.input_vector(inputs)
    active = active_copies(model, symmetry, p)
    key, solver = _solver(model, period, n_intervals, stages, symmetry, active, shift, pin_phase)
    what = f"periodic steady state (T = {period:g} s, {n_intervals} intervals)"

    def from_simulation():
        x0, _ = model.start_values()
        tt = np.concatenate(
            [np.arange(warmup_periods) * period, period * warmup_periods + solver.t]
        )
        names = model.x_names + model.z_names
        df = model.simulate(
            np.concatenate([[0.0], tt[tt > 0]]),
            params=params,
            inputs=inputs,
            variables=[n for n in names],
        )
        last = df.iloc[-len(solver.t) :]
        X = (
            np.column_stack([last[n].to_numpy() for n in model.x_names])
            if model.n_states
            else np.zeros((len(solver.t), 0))
        )
        Z = (
            np.column_stack([last[n].to_numpy() for n in model.z_names])
            if model.n_unknowns
            else np.zeros((len(solver.t), 0))
        )
        # states that grow per period: bring the last period back to the first
        for n, v in (shift or {}).items():
            X[:, model.x_names.index(n)] -= warmup_periods * v
        return solver.guess_from_trajectory(X, Z)

    def from_point(op):
        """Simulate one period from a transient end state and sample it on the stage grid."""
        names = model.x_names + model.z_names
        df = model.simulate(
            np.concatenate([[op.t], op.t + solver.t]),
            params=params,
            inputs=inputs,
            variables=names,
            initial=op,
            rtol=1e-6,
            atol=1e-6,
        )
        last = df.iloc[1:]
        X = np.column_stack([last[n].to_numpy() for n in model.x_names])
        Z = (
            np.column_stack([last[n].to_numpy() for n in model.z_names])
            if model.n_unknowns
            else np.zeros((len(solver.t), 0))
        )
        # bring growing states (angles) back by the number of whole periods elapsed
        k = round(op.t / period)
        for n, v in (shift or {}).items():
            X[:, model.x_names.index(n)] -= k * v
        return solver.guess_from_trajectory(X, Z)

    from .solvers import OperatingPoint

    def solution(W, it, norm, lu, p, exact=True, scale=None):
        X, Z = solver.expand(W)
        sol = PeriodicSolution(
            model,
            float(period),
            int(n_intervals),
            stages,
            solver.t,
            X,
            Z,
            p,
            u,
            W,
            key,
            it,
            norm,
            solver.weights,
            lu,
            solver,
        )
        sol.scale = solver.last_scale if scale is None else scale
        sol.lu_exact = exact
        sol.pin_values = solver.pin_values.copy()
        return sol

    if isinstance(guess, OperatingPoint):
        tries = [lambda: from_point(guess)]
    elif isinstance(guess, PeriodicSolution) and guess.key == key:
        W0 = guess.W
        if predictor and guess._lu is not None and np.any(guess.p != p):
            W0 = solver.predict(guess, p)
        if chord and guess._lu is not None and guess.scale is not None:
            done = solver.chord(
                W0, p, u, guess._lu, guess.scale, chord_tol, fixed_point=fixed_point
            )
            if done is not None:
                Wc, pc, it, norm, converged = done
                if converged:
                    return solution(Wc, it, norm, guess._lu, pc, exact=False, scale=guess.scale)
                # the old factorisation contracts too slowly (a strongly nonlinear change, e.g.
                # a valve leak's lift): one factorisation at the chord's best iterate, then
                # chord steps with it (a Shamanskii step: W8L50DF 1e-3 -> 1e-6 in a few steps
                # of 25 ms where Newton would factorise twice more, 0.3-0.6 s each)
                solver.pin_values = solver.start_phase(Wc)
                _, J = solver.RJ(Wc, pc, u)
                try:
                    lu_new = sparse_lu(J.tocsc())
                except RuntimeError:
                    lu_new = None
                if lu_new is not None:
                    done = solver.chord(
                        Wc, pc, u, lu_new, guess.scale, chord_tol, fixed_point=fixed_point
                    )
                    if done is not None:
                        Wd, pd_, it2, norm2, converged = done
                        if converged:
                            return solution(
                                Wd, it + 1 + it2, norm2, lu_new, pd_, exact=False,
                                scale=guess.scale,
                            )  # fmt: skip
                        if norm2 < norm:
                            Wc, pc, norm = Wd, pd_, norm2
                # Newton goes on from the best iterate (with its settled parameters)
                W0, p = Wc, pc
            if not newton:
                raise ConvergenceError(
                    f"{what}: chord steps from the warm start did not converge (scaled "
                    f"residual {norm if done is not None else float('nan'):.3g} > "
                    f"{chord_tol:g}); take a smaller step or allow Newton",
                    partial=W0,
                )
        if chord:
            # a warm start needs no more than the chord's accuracy (see PeriodicSolver.chord:
            # outputs within about 3e-5 of full convergence); Newton's factorisation at the
            # returned iterate is exact there
            tol = max(tol, chord_tol)
        tries = [W0]
    elif isinstance(guess, PeriodicSolution):
        if guess.X.shape[0] == len(solver.t):
            tries = [solver.guess_from_trajectory(guess.X, guess.Z)]
        elif np.isclose(guess.period, period) and len(guess.t) > 1:
            # another grid (a refined or coarsened one): its trajectory at this grid's times
            X, Z = resample_periodic(guess, solver.t, shift)
            tries = [solver.guess_from_trajectory(X, Z), from_simulation]
        else:
            tries = [from_simulation]
    elif isinstance(guess, str) and guess == "simulate":
        tries = [from_simulation]
    else:
        x0, z0 = model.start_values()
        X = np.tile(x0, (len(solver.t), 1))
        Z = np.tile(z0, (len(solver.t), 1))
        tries = [solver.guess_from_trajectory(X, Z), from_simulation]
    last_err = None
    for attempt in tries:
        W0 = attempt() if callable(attempt) else attempt
        try:
            W, it, norm, lu = solver.solve(W0, p, u, tol=tol, max_iter=max_iter, what=what)
        except ConvergenceError as err:
            last_err = err
            continue
        return solution(W, it, norm, lu, p)
    raise last_err
