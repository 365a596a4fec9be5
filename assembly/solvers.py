"""Solvers on an assembled :class:`~seatwin.assembly.model.Model`.

- :func:`initialize`: consistent initial values of states and unknowns (Newton, with a Newton
  homotopy fallback), from fixed start values, invariants of index reduction and the equations;
- :func:`simulate`: transient with CasADi's IDAS (BDF, variable order and step), results as a
  DataFrame with units; trajectory sensitivities by forward AD through the integrator;
- :func:`steady_state`: Newton (CasADi rootfinder) on ``xdot = 0, alg = 0`` with a Newton
  homotopy ``G(w) - (1 - lambda) G(w0) = 0`` for hard starts; sensitivities by the implicit
  function theorem ``dw/dp = -G_w^-1 G_p``;
- :func:`linearize`: (A, B, C, D) of the index-1 DAE at an operating point.

Switching is written with smooth formulations inside components (regularised ``abs``/``max``,
smooth flow reversal), so no state events are needed; this keeps every solve differentiable, which
sensitivities and Newton-based periodic and steady solves require.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import pandas as pd
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .errors import ConvergenceError, InitializationError, SolverError
from .structure import _fmt_list, dulmage_mendelsohn


# ---------------------------------------------------------------------- operating points
@dataclass
class OperatingPoint:
    """A solved point of a model: time, states, unknowns, inputs and parameters (SI units)."""

    model: object
    t: float
    x: np.ndarray
    z: np.ndarray
    u: np.ndarray
    p: np.ndarray
    kind: str = "initial"
    iterations: int = 0

    def __getitem__(self, name: str) -> float:
        return float(self.values([name]).iloc[0])

    def values(self, names: list[str]) -> pd.Series:
        """Values of the named variables at this point."""
        f = self.model.function(list(names))
        y = np.asarray(f(self.t, self.x, self.z, self.u, self.p)).ravel()
        return pd.Series(y, index=list(names))

    def sensitivity(self, outputs: list[str], wrt: list[str]) -> pd.DataFrame:
        """d output / d parameter at this steady state (implicit function theorem), exact."""
        if self.kind != "steady":
            raise SolverError("sensitivity() applies to steady states; use simulate_sensitivity")
        return steady_state_sensitivity(self, outputs, wrt)


# ---------------------------------------------------------------------- Newton with homotopy
class _RootSolver:
    """Damped Newton on G(w, q) = 0 (sparse LU), with a Newton-homotopy fallback.

    Convergence is judged on the *scaled* residual ``|r_i| / sum_j |J_ij| nominal_j``: the
    residual of each equation relative to how much it changes when its unknowns change by their
    nominal values, so equations in Pa, W or K are judged alike.
    """

    def __init__(self, w, q, G, labels: list[str], names: list[str], nominal=None):
        self.labels, self.names = labels, names
        self.n = w.numel()
        self.G = ca.Function("G", [w, q], [G])
        self.GJ = ca.Function("GJ", [w, q], [G, ca.jacobian(G, w)])
        self.nominal = np.ones(self.n) if nominal is None else np.maximum(np.abs(nominal), 1e-12)

    def residual(self, w, q) -> np.ndarray:
        return np.asarray(self.G(w, q)).ravel()

    def rootfinder(self) -> ca.Function:
        """CasADi rootfinder (w_guess, q) -> w, for use inside symbolic graphs (its derivatives
        follow the implicit function theorem)."""
        if not hasattr(self, "_rf"):
            self._rf = ca.rootfinder("newton_solve", "newton", self.G, {"abstol": 1e-10})
        return self._rf

    def _scaled(self, r, J):
        scale = np.asarray(abs(J) @ self.nominal).ravel()
        scale = np.where(scale > 0, scale, 1.0)
        return np.abs(r) / scale, scale

    def _newton(self, w0, q, offset, tol, max_iter=50, damped=False):
        w = np.asarray(w0, float).copy()
        for it in range(max_iter + 1):
            r, J = self.GJ(w, q)
            r = np.asarray(r).ravel() - offset
            if not np.all(np.isfinite(r)):
                return w, False, it
            J = _csc(J)
            rel, scale = self._scaled(r, J)
            if rel.size == 0 or rel.max() < tol:
                return w, True, it
            if it == max_iter:
                break
            try:
                dw = spla.splu(J).solve(-r)
            except RuntimeError:  # singular Jacobian
                return w, False, it
            if not np.all(np.isfinite(dw)):
                return w, False, it
            norm = np.linalg.norm(r / scale)
            alpha = 1.0
            while True:
                wt = w + alpha * dw
                rt = self.residual(wt, q) - offset
                nt = np.linalg.norm(rt / scale) if np.all(np.isfinite(rt)) else np.inf
                # undamped: any finite full step; damped: sufficient decrease of the scaled
                # residual (Armijo) with step halving
                if (not damped and np.isfinite(nt)) or nt < (1 - 1e-4 * alpha) * norm:
                    break
                alpha *= 0.5
                if alpha < 1e-4:
                    return w, False, it
            w = wt
        return w, False, max_iter

    def solve(self, w0, q, what: str, homotopy: bool = True, tol: float = 1e-9):
        w0 = np.asarray(w0, float)
        # plain Newton first (fast when the start is good), then damped Newton
        w, ok, it = self._newton(w0, q, 0.0, tol, max_iter=25)
        if ok:
            return w, it
        w, ok, it2 = self._newton(w0, q, 0.0, tol, damped=True)
        if ok:
            return w, it + it2
        g0 = self.residual(w0, q)
        if homotopy and np.all(np.isfinite(g0)):
            # Newton homotopy H(w, lam) = G(w) - (1 - lam) G(w0), lam from 0 to 1
            lam, step, w_cur, total = 0.0, 0.25, w0.copy(), it
            while lam < 1.0:
                trial = min(1.0, lam + step)
                w_new, ok, it = self._newton(
                    w_cur,
                    q,
                    (1 - trial) * g0,
                    max(tol, 1e-7) if trial < 1 else tol,
                    damped=True,
                )
                total += it
                if ok:
                    lam, w_cur = trial, w_new
                    step = min(0.5, step * 1.5)
                else:
                    step *= 0.5
                    if step < 1e-4:
                        break
            if lam >= 1.0:
                return w_cur, total
            w = w_cur
        r = self.residual(w, q) if np.all(np.isfinite(w)) else g0
        order = np.argsort(-np.abs(np.nan_to_num(r, nan=np.inf)))[:5]
        worst = [f"{self.labels[i]} (residual {r[i]:.3g})" for i in order]
        raise ConvergenceError(
            f"{what} did not converge (Newton, then homotopy). Largest residuals: "
            + "; ".join(worst)
            + ". Check the start values and parameters of the components named, or give a "
            "better guess.",
            partial=w,
        )


def _csc(M) -> sp.csc_matrix:
    """CasADi sparse matrix -> scipy CSC."""
    M = ca.DM(M)
    rows, cols = M.sparsity().get_triplet()
    return sp.csc_matrix((np.asarray(M.nonzeros()).ravel(), (rows, cols)), shape=M.shape)


# ---------------------------------------------------------------------- initialisation
def _init_solver(model):
    if "init" in model._cache:
        return model._cache["init"]
    st = model.structure
    w = ca.vertcat(model.x, model.z)
    n_x, n_z = model.n_states, model.n_unknowns
    conds, cond_labels, starts = [], [], []
    for name, v in model.flat.variables.items():
        if v.fixed and v.kind != "input":
            conds.append(model.expr(name))
            cond_labels.append(f"initial condition {name} = start")
            starts.append(v.start)
    inv = list(st.invariants)
    inv_labels = [f"invariant: {lbl}" for lbl in st.invariant_labels]
    eqs = list(st.alg) + inv
    labels = list(st.alg_labels) + inv_labels
    n_free = n_x - len(inv) - len(conds)
    w_names = model.x_names + model.z_names
    hw = {w[i].element_hash(): i for i in range(w.numel())}

    def rows_of(exprs):
        return [
            sorted({hw[s.element_hash()] for s in ca.symvar(e) if s.element_hash() in hw})
            for e in exprs
        ]

    rows = rows_of(eqs) + rows_of(conds)
    extra = []
    if n_free > 0:
        # fix further states at their start values where the equations leave them free. The
        # start values a user wrote come first: declared states with a nonzero start (an
        # inertia's w_start), then other declared states, then the derivatives index reduction
        # turned into states (der(phi) of a geared inertia, whose start is only 0)
        def preference(c):
            v = model.flat.variables.get(model.x_names[c])
            if v is None:
                return (2, c)
            return (0 if v.start != 0.0 else 1, c)

        for _ in range(n_free):
            _, over, under, _, _ = dulmage_mendelsohn(rows, n_x + n_z)
            cand = sorted((c for c in under if c < n_x), key=preference)
            if not cand:
                break
            c = cand[0]
            extra.append(c)
            rows.append([c])
    _, over, under, _, _ = dulmage_mendelsohn(rows, n_x + n_z)
    all_labels = labels + cond_labels + [f"start value of {w_names[c]}" for c in extra]
    if over or under or len(rows) != n_x + n_z:
        problems = []
        if over:
            problems.append(
                "conflicting initial conditions among: " + _fmt_list([all_labels[r] for r in over])
            )
        if under:
            problems.append(
                "no initial value determined for: " + _fmt_list([w_names[c] for c in under])
            )
        raise InitializationError(
            f"model {model.name!r}: the initialisation problem is not square: "
            + "; ".join(problems)
            + ". Set fixed=False on some start values, or fix more states."
        )
    s = ca.SX.sym("start", len(starts) + len(extra))
    G = ca.vertcat(
        *eqs,
        *[c - s[i] for i, c in enumerate(conds)],
        *[w[c] - s[len(starts) + k] for k, c in enumerate(extra)],
    )
    q = ca.vertcat(model.t, model.u, model.p, s)
    xn, zn = model.nominal_values()
    solver = _RootSolver(w, q, G, all_labels, w_names, np.concatenate([xn, zn]))
    model._cache["init"] = (solver, np.array(starts), extra)
    return model._cache["init"]


def initialize(model, t0=0.0, params=None, inputs=None, guess=None, homotopy=True):
    """Consistent initial values at ``t0``.

    Fixed start values (``fixed=True``) are imposed; states left free by them and by the
    invariants of index reduction take their start values; the equations determine the rest.
    Returns an :class:`OperatingPoint`. Raises :class:`InitializationError` naming the
    conflicting conditions, or :class:`ConvergenceError` naming the worst equations.
    """
    solver, starts, extra = _init_solver(model)
    p = model.parameter_vector(params)
    u = model.input_vector(inputs)
    x0, z0 = model.start_values()
    w0 = np.concatenate([x0, z0]) if guess is None else np.asarray(guess, float)
    s = np.concatenate([starts, w0[extra]]) if extra else starts
    q = np.concatenate([[t0], u, p, s])
    w, it = solver.solve(w0, q, f"initialisation of model {model.name!r}", homotopy)
    n = model.n_states
    return OperatingPoint(model, float(t0), w[:n], w[n:], u, p, "initial", it)


# ---------------------------------------------------------------------- steady state
def _invariant_states(model) -> list[list[int]]:
    """For each invariant of index reduction, the states it involves (indices into x)."""
    if "inv_states" not in model._cache:
        hx = {model.x[i].element_hash(): i for i in range(model.n_states)}
        model._cache["inv_states"] = [
            sorted({hx[s.element_hash()] for s in ca.symvar(e) if s.element_hash() in hx})
            for e in model.structure.invariants
        ]
    return model._cache["inv_states"]


def _match_invariants(model, user_hold: set[int]) -> tuple[list[int], list[int]]:
    """Assign each invariant a state it determines at a steady state (augmenting paths).

    An index-reduced model keeps every state of the original equations (an angle and a speed of
    each of two geared inertias) tied by the invariants (the gear's angle and speed relations and
    ``der(phi) = w``); the states move on the manifold the invariants define. At a steady state
    the invariants are imposed, each solved for one state matched to it, and ``der(x) = 0`` is
    written for the other states only: the invariants' time derivatives are among the algebraic
    equations, so the derivatives of the matched states vanish with the others. States nothing
    depends on (a free angle) are preferred as matches, so that an angle follows its gear
    partner instead of being held. Returns (matched state of each invariant, unmatched rows).
    """
    inv_states = _invariant_states(model)
    dead = set(model.dead_states)
    order = {i: (0 if i in dead else 1, i) for i in range(model.n_states)}
    cols = [sorted((c for c in row if c not in user_hold), key=order.get) for row in inv_states]
    match_col: dict[int, int] = {}

    def augment(r, seen):
        for c in cols[r]:
            if c in seen:
                continue
            seen.add(c)
            if c not in match_col or augment(match_col[c], seen):
                match_col[c] = r
                return True
        return False

    unmatched = [r for r in range(len(cols)) if not augment(r, set())]
    matched = [-1] * len(cols)
    for c, r in match_col.items():
        matched[r] = c
    return matched, unmatched


def _steady_solver(model, hold: tuple[int, ...], dummy: tuple[int, ...] = ()):
    """Newton system of a steady state.

    Unknowns: the states not held and the algebraic unknowns. Equations: ``der(x_i) = 0`` for
    the free states not matched to an invariant, the algebraic equations, and the invariants of
    index reduction (each matched to one of the ``dummy`` states, see :func:`_match_invariants`).
    """
    key = ("steady", hold, dummy)
    if key in model._cache:
        return model._cache[key]
    n_x = model.n_states
    hold_set, dummy_set = set(hold), set(dummy)
    free = [i for i in range(n_x) if i not in hold_set]
    xs = [model.x[i] for i in free]
    w = ca.vertcat(*xs, model.z)
    held = ca.vertcat(*[model.x[i] for i in hold]) if hold else ca.SX(0, 1)
    st = model.structure
    still = [i for i in free if i not in dummy_set]
    inv = list(st.invariants) if dummy else []
    G = ca.vertcat(*[model.xdot[i] for i in still], model.alg, *inv)
    labels = (
        [f"der({model.x_names[i]}) = 0" for i in still]
        + list(st.alg_labels)
        + ([f"invariant: {lbl}" for lbl in st.invariant_labels] if dummy else [])
    )
    names = [model.x_names[i] for i in free] + model.z_names
    q = ca.vertcat(model.t, model.u, model.p, held)
    xn, zn = model.nominal_values()
    solver = _RootSolver(w, q, G, labels, names, np.concatenate([xn[free], zn]))
    model._cache[key] = (solver, free, w, q, G)
    return model._cache[key]


def _steady_plan(model, user_hold: set[int]) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """(held states, states matched to invariants) of a steady state with ``user_hold`` held."""
    key = ("steady_plan", tuple(sorted(user_hold)))
    if key in model._cache:
        return model._cache[key]
    matched, unmatched = _match_invariants(model, user_hold)
    if unmatched:
        labels = model.structure.invariant_labels
        raise SolverError(
            f"steady state of model {model.name!r}: the invariants of index reduction "
            + _fmt_list([labels[r] for r in unmatched])
            + " involve only held states: hold fewer of the states "
            + _fmt_list(
                sorted({model.x_names[c] for r in unmatched for c in _invariant_states(model)[r]})
            )
        )
    dummy = tuple(sorted(matched))
    held = set(user_hold) | (set(model.dead_states) - set(dummy))
    model._cache[key] = (tuple(sorted(held)), dummy)
    return model._cache[key]


def steady_state(
    model,
    params=None,
    inputs=None,
    guess: OperatingPoint | None = None,
    hold=None,
    homotopy=True,
    t=0.0,
):
    """Steady state: all time derivatives zero, by Newton with homotopy fallback.

    ``hold`` maps state names to values kept fixed (their derivative equation is dropped), for
    states that cannot be steady (e.g. the angle of a shaft turning at constant speed).
    ``guess`` (a previous :class:`OperatingPoint`) warm-starts the solve.

    States that nothing depends on (a free angle) are held at their guess (or start) value. The
    invariants of index reduction hold at the result: each is solved for one state (a geared
    angle follows its partner, a speed duplicated by index reduction equals the other), see
    :func:`_match_invariants`.
    """
    hold = dict(hold or {})
    idx = {n: i for i, n in enumerate(model.x_names)}
    for n in hold:
        if n not in idx:
            raise KeyError(f"hold: {n!r} is not a state of model {model.name!r}")
    x_start, _ = model.start_values()
    hold_idx, dummy = _steady_plan(model, {idx[n] for n in hold})
    for i in hold_idx:  # states nothing depends on: held at their guess or start
        n = model.x_names[i]
        hold.setdefault(n, float(guess.x[i]) if guess is not None else float(x_start[i]))
    solver, free, *_ = _steady_solver(model, hold_idx, dummy)
    p = model.parameter_vector(params)
    u = model.input_vector(inputs)
    if guess is None:
        x0, z0 = model.start_values()
    else:
        x0, z0 = np.asarray(guess.x, float), np.asarray(guess.z, float)
    x_hold = np.array([hold[model.x_names[i]] for i in hold_idx])
    w0 = np.concatenate([x0[free], z0])
    q = np.concatenate([[t], u, p, x_hold])
    w, it = solver.solve(w0, q, f"steady state of model {model.name!r}", homotopy)
    x = np.empty(model.n_states)
    x[list(free)] = w[: len(free)]
    if hold_idx:
        x[list(hold_idx)] = x_hold
    op = OperatingPoint(model, float(t), x, w[len(free) :], u, p, "steady", it)
    op._hold = hold_idx
    op._dummy = dummy
    return op


def steady_state_sensitivity(op: OperatingPoint, outputs: list[str], wrt: list[str]):
    """Exact d outputs / d parameters at a steady state, by the implicit function theorem."""
    model = op.model
    hold = getattr(op, "_hold", ())
    dummy = getattr(op, "_dummy", ())
    key = ("steady_sens", hold, dummy, tuple(outputs), tuple(wrt))
    if key not in model._cache:
        _, free, w, q, G = _steady_solver(model, hold, dummy)
        pidx = [model._pindex[n] if n in model._pindex else _bad_param(model, n) for n in wrt]
        pw = ca.vertcat(*[model.p[i] for i in pidx])
        y = model.function(outputs)(model.t, model.x, model.z, model.u, model.p)
        f = ca.Function(
            "ift",
            [w, q],
            [ca.jacobian(G, w), ca.jacobian(G, pw), ca.jacobian(y, w), ca.jacobian(y, pw)],
        )
        model._cache[key] = (f, free)
    f, free = model._cache[key]
    x_hold = op.x[list(hold)] if hold else np.zeros(0)
    w = np.concatenate([op.x[free], op.z])
    q = np.concatenate([[op.t], op.u, op.p, x_hold])
    Gw, Gp, Yw, Yp = (m.sparse() if hasattr(m, "sparse") else m for m in f(w, q))
    Gw = sp.csc_matrix(Gw)
    dw = -spla.splu(Gw).solve(np.asarray(Gp.toarray() if sp.issparse(Gp) else Gp))
    Yw = Yw.toarray() if sp.issparse(Yw) else np.asarray(Yw)
    Yp = Yp.toarray() if sp.issparse(Yp) else np.asarray(Yp)
    return pd.DataFrame(Yw @ dw + Yp, index=list(outputs), columns=list(wrt))


def _bad_param(model, name):
    model.parameter_vector({name: 0.0})  # raises the helpful error
    raise AssertionError  # pragma: no cover


# ---------------------------------------------------------------------- transient
def _integrator(model, grid_rel: tuple[float, ...], rtol, atol, max_step, init_xdot=None):
    """IDAS (CVODES without unknowns) on a grid relative to a time offset given as a parameter.

    Cached per grid and tolerances. With ``init_xdot`` (consistent derivatives of the states at
    the start) IDACalcIC is skipped: used to restart where IDACalcIC's line search fails on an
    ill-conditioned algebraic part.
    """
    key = ("idas", grid_rel, rtol, atol, max_step)
    if init_xdot is None and key in model._cache:
        return model._cache[key]
    tau = ca.SX.sym("tau")
    t_off = ca.SX.sym("t_offset")
    pu = ca.vertcat(model.p, model.u, t_off)
    subst = lambda e: ca.substitute(e, model.t, t_off + tau)  # noqa: E731
    dae = {
        "t": tau,
        "x": model.x,
        "z": model.z,
        "p": pu,
        "ode": subst(model.xdot),
        "alg": subst(model.alg),
    }
    # error control on the differential states only: the unknowns z include highest derivatives
    # of index-reduced systems, which are exact functions of the states (IDAS "suppressalg")
    opts = {
        "abstol": atol,
        "reltol": rtol,
        "calc_ic": True,
        "suppress_algebraic": True,
        "max_num_steps": 100000,
    }
    if max_step:
        opts["max_step_size"] = max_step
    if init_xdot is not None:
        opts["calc_ic"] = False
        opts["init_xdot"] = [float(v) for v in init_xdot]
    if model.n_unknowns == 0:
        del dae["z"], dae["alg"]
        opts = {"abstol": atol, "reltol": rtol, "max_num_steps": 100000}
        plugin = "cvodes"
    else:
        plugin = "idas"
    f = ca.integrator("simulation", plugin, dae, 0.0, list(grid_rel), opts)
    if init_xdot is None:
        model._cache[key] = f
    return f


def simulate(
    model,
    t,
    params=None,
    inputs=None,
    variables=None,
    rtol=1e-8,
    atol=1e-10,
    initial: OperatingPoint | None = None,
    chunk=1000,
    max_step=None,
    monitor=None,
    return_point: bool = False,
):
    """Transient simulation on the output grid ``t`` [s].

    Returns a DataFrame indexed by time with one column per variable (``variables``, default:
    every declared variable and connector variable); ``df.attrs["units"]`` gives units. The run
    is integrated in chunks of ``chunk`` grid intervals; if the integrator fails, the error
    (:class:`SolverError`) carries the rows computed so far in ``err.partial``. ``monitor`` is a
    callable ``(frame_chunk) -> str | None`` called after each chunk (e.g. a safety monitor); a
    returned message stops the run with a :class:`SolverError` carrying the partial results.
    With ``return_point=True`` returns ``(frame, final OperatingPoint)`` (a warm start for
    :func:`steady_state` or a following run).
    """
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or len(t) < 2 or np.any(np.diff(t) <= 0):
        raise ValueError("simulate: t must be a strictly increasing grid of at least 2 times [s]")
    if initial is None:
        initial = initialize(model, float(t[0]), params, inputs)
    p = initial.p if params is None else model.parameter_vector(params)
    u = initial.u if inputs is None else model.input_vector(inputs)
    names = list(variables) if variables is not None else default_variables(model)
    fvars = model.function(names)
    x, z = initial.x.copy(), initial.z.copy()
    rows = [np.asarray(fvars(t[0], x, z, u, p)).ravel()]
    done = [t[0]]
    uniform = np.allclose(np.diff(t), t[1] - t[0], rtol=1e-12, atol=0)
    i = 0
    while i < len(t) - 1:
        j = min(i + chunk, len(t) - 1)
        rel = (
            tuple(t[i + 1 : j + 1] - t[i])
            if not uniform
            else tuple((t[1] - t[0]) * np.arange(1, j - i + 1))
        )
        args = {"x0": x, "p": np.concatenate([p, u, [t[i]]])}
        if model.n_unknowns:
            args["z0"] = z
        try:
            try:
                res = _integrator(model, rel, rtol, atol, max_step)(**args)
            except RuntimeError:
                if not model.n_unknowns:
                    raise
                # restart with consistent derivatives instead of IDACalcIC
                xdot0 = np.asarray(model.dae_function(t[i], x, z, u, p)[0]).ravel()
                res = _integrator(model, rel, rtol, atol, max_step, init_xdot=xdot0)(**args)
        except RuntimeError as err:
            partial = _frame(model, names, np.array(done), np.array(rows))
            raise SolverError(
                f"simulation of model {model.name!r} failed between t = {t[i]:g} s and "
                f"{t[j]:g} s: {str(err).splitlines()[-1]}; the rows up to t = {t[i]:g} s are in "
                "err.partial",
                partial=partial,
            ) from err
        xf = np.asarray(res["xf"]).reshape(model.n_states, -1)
        zf = np.asarray(res["zf"]).reshape(model.n_unknowns, -1) if model.n_unknowns else None
        block = []
        for k in range(j - i):
            zk = zf[:, k] if zf is not None else np.zeros(0)
            block.append(np.asarray(fvars(t[i + 1 + k], xf[:, k], zk, u, p)).ravel())
        rows.extend(block)
        done.extend(t[i + 1 : j + 1])
        x = xf[:, -1]
        z = zf[:, -1] if zf is not None else z
        if monitor is not None:
            msg = monitor(_frame(model, names, np.array(t[i + 1 : j + 1]), np.array(block)))
            if msg:
                raise SolverError(msg, partial=_frame(model, names, np.array(done), np.array(rows)))
        i = j
    df = _frame(model, names, np.array(done), np.array(rows))
    if return_point:
        return df, OperatingPoint(model, float(t[-1]), x, z, u, p, "transient", 0)
    return df


def default_variables(model) -> list[str]:
    """Names reported by default: every non-input variable except inStream helpers."""
    return [
        n
        for n, v in model.flat.variables.items()
        if v.kind != "input" and not n.startswith("inStream(")
    ]


def _frame(model, names, t, rows) -> pd.DataFrame:
    df = pd.DataFrame(np.asarray(rows).reshape(len(t), len(names)), columns=names)
    df.insert(0, "time", t)
    df.attrs["units"] = {"time": "s", **{n: model.unit(n) for n in names}}
    return df


def _alg_solver(model) -> _RootSolver:
    """Newton on ``alg(t, x, z, u, p) = 0`` for z at given states (consistent unknowns)."""
    if "alg_solver" not in model._cache:
        q = ca.vertcat(model.t, model.x, model.u, model.p)
        _, zn = model.nominal_values()
        model._cache["alg_solver"] = _RootSolver(
            model.z, q, model.alg, list(model.structure.alg_labels), model.z_names, zn
        )
    return model._cache["alg_solver"]


def simulate_sensitivity(
    model,
    t,
    outputs: list[str],
    wrt: list[str],
    params=None,
    inputs=None,
    rtol=1e-10,
    atol=1e-12,
    initial: OperatingPoint | None = None,
):
    """Outputs on the grid ``t`` and their exact derivatives with respect to parameters ``wrt``.

    Forward AD through IDAS. The initial state's dependence on the parameters is included
    through the implicit function theorem:

    - ``initial=None``: the run starts from :func:`initialize` (start values, invariants);
    - ``initial`` a steady :class:`OperatingPoint` (from :func:`steady_state`): the run starts
      at the steady state *of the perturbed parameters* (its held states stay at their values),
      so the derivatives are those of ``simulate(t, initial=steady_state(p))``;
    - any other :class:`OperatingPoint` (a transient's end): its states are the initial
      condition, independent of the parameters; the algebraic unknowns follow them.

    ``params`` default to those of ``initial`` when it is given. Returns ``(values, jac)`` with
    ``values[k, i]`` output i at t[k] and ``jac[k, i, j]`` its derivative with respect to wrt[j].
    """
    t = np.asarray(t, float)
    if initial is not None and params is None:
        p0 = np.asarray(initial.p, float)
    else:
        p0 = model.parameter_vector(params)
    if initial is not None and inputs is None:
        u = np.asarray(initial.u, float)
    else:
        u = model.input_vector(inputs)
    pidx = [model._pindex[n] if n in model._pindex else _bad_param(model, n) for n in wrt]
    n = model.n_states
    if initial is None:
        mode = ("init",)
    elif initial.kind == "steady":
        mode = ("steady", getattr(initial, "_hold", ()), getattr(initial, "_dummy", ()))
    else:
        mode = ("given",)
    key = ("simsens", tuple(t), tuple(outputs), tuple(pidx), rtol, atol, mode)
    if key not in model._cache:
        P = ca.MX.sym("P", len(pidx))
        pbase = ca.MX.sym("pbase", model.p.numel())
        mask = np.zeros(model.p.numel())
        mask[pidx] = 1
        sel = np.zeros((model.p.numel(), len(pidx)))
        for j, i in enumerate(pidx):
            sel[i, j] = 1.0
        pfull = pbase * (1 - mask) + ca.mtimes(ca.DM(sel), P)
        w0g = ca.MX.sym("w0", n + model.n_unknowns)
        if mode[0] == "init":
            solver, starts, extra = _init_solver(model)
            s = ca.MX.sym("s", len(starts) + len(extra))
            w0 = solver.rootfinder()(w0g, ca.vertcat(t[0], ca.DM(u), pfull, s))
            x0, z0 = w0[:n], w0[n:]
        elif mode[0] == "steady":
            hold, dummy = mode[1], mode[2]
            solver, free, *_ = _steady_solver(model, hold, dummy)
            s = ca.MX.sym("s", 1 + len(hold))  # steady time, held values
            ws = solver.rootfinder()(
                ca.vertcat(w0g[list(free)], w0g[n:]), ca.vertcat(s[0], ca.DM(u), pfull, s[1:])
            )
            parts = [None] * n
            for k, i in enumerate(free):
                parts[i] = ws[k]
            for k, i in enumerate(hold):
                parts[i] = s[1 + k]
            x0, z0 = ca.vertcat(*parts), ws[len(free) :]
        else:
            s = ca.MX.sym("s", 0)
            x0 = w0g[:n]
            z0 = (
                _alg_solver(model).rootfinder()(w0g[n:], ca.vertcat(t[0], x0, ca.DM(u), pfull))
                if model.n_unknowns
                else ca.MX(0, 1)
            )
        integ = _integrator(model, tuple(t[1:] - t[0]), rtol, atol, None)
        args = {"x0": x0, "p": ca.vertcat(pfull, ca.DM(u), t[0])}
        if model.n_unknowns:
            args["z0"] = z0
        res = integ(**args)
        fy = model.function(outputs)
        ys = [fy(t[0], x0, z0, ca.DM(u), pfull)]
        for k in range(len(t) - 1):
            zk = res["zf"][:, k] if model.n_unknowns else ca.MX(0, 1)
            ys.append(fy(t[k + 1], res["xf"][:, k], zk, ca.DM(u), pfull))
        Y = ca.vertcat(*ys)
        model._cache[key] = ca.Function("simsens", [P, pbase, w0g, s], [Y, ca.jacobian(Y, P)])
    f = model._cache[key]
    if mode[0] == "init":
        _, starts, extra = _init_solver(model)
        x0, z0 = model.start_values()
        w0 = np.concatenate([x0, z0])
        s = np.concatenate([starts, w0[extra]]) if extra else starts
    elif mode[0] == "steady":
        w0 = np.concatenate([initial.x, initial.z])
        s = np.concatenate([[initial.t], initial.x[list(mode[1])]])
    else:
        w0 = np.concatenate([initial.x, initial.z])
        s = np.zeros(0)
    Y, J = f(p0[pidx], p0, w0, s)
    ny = len(outputs)
    return np.asarray(Y).reshape(len(t), ny), np.asarray(J).reshape(len(t), ny, len(pidx))


# ---------------------------------------------------------------------- linearisation
def linearize(model, point: OperatingPoint, outputs: list[str], inputs=None, params=None):
    """(A, B, C, D) of ``dx = A dx + B du, dy = C dx + D du`` at ``point``.

    From the index-1 DAE: ``dz = -alg_z^-1 (alg_x dx + alg_u du)``, then ``A = xdot_x + xdot_z
    dz/dx``, and likewise for B, C, D. Returns a dict of DataFrames labelled with names.
    """
    key = ("lin", tuple(outputs))
    if key not in model._cache:
        y = model.function(outputs)(model.t, model.x, model.z, model.u, model.p)
        mats = []
        for e in (model.xdot, model.alg, y):
            mats += [ca.jacobian(e, v) for v in (model.x, model.z, model.u)]
        model._cache[key] = ca.Function("lin", [model.t, model.x, model.z, model.u, model.p], mats)
    vals = [
        np.asarray(ca.DM(m)) for m in model._cache[key](point.t, point.x, point.z, point.u, point.p)
    ]
    fx, fz, fu, gx, gz, gu, hx, hz, hu = vals
    nz = model.n_unknowns
    if nz:
        dzdx = -np.linalg.solve(gz, gx) if gx.size else np.zeros((nz, 0))
        dzdu = -np.linalg.solve(gz, gu) if gu.size else np.zeros((nz, 0))
    else:
        dzdx = np.zeros((0, model.n_states))
        dzdu = np.zeros((0, len(model.input_names)))
    A = fx + fz @ dzdx
    B = fu + fz @ dzdu
    C = hx + hz @ dzdx
    D = hu + hz @ dzdu
    xn, un = model.x_names, model.input_names
    return {
        "A": pd.DataFrame(A, index=xn, columns=xn),
        "B": pd.DataFrame(B, index=xn, columns=un),
        "C": pd.DataFrame(C, index=list(outputs), columns=xn),
        "D": pd.DataFrame(D, index=list(outputs), columns=un),
    }
