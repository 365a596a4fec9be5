"""Periodic operating points of any assembled model: warm starts, continuation, symmetry.

:class:`OperatingPointService` solves the periodic steady states of one model on one
collocation grid (:func:`~seatwin.assembly.periodic.periodic_steady_state`) and remembers them,
so that each new point starts from the best one available:

- **nearest solved point** by a distance in the caller's *settings* (any named quantities, e.g.
  a load and an ambient temperature, or parameter names): ``sum |a - b| / change_scale[name]``,
  or the relative change ``|a - b| / (|a| + |b|)`` for a setting without a scale, plus
  ``structure_penalty`` when the symmetry pattern differs (the other solver structure cannot be
  warm-started); before this service has solved anything, the nearest point of another live
  service of the same model within ``borrow_distance`` (another grid level: its cycle is
  resampled), else the nearest point of the ``parent`` service (an edited model: the shared
  variables mapped by name, :meth:`OperatingPointService.mapped_guess`);
- from a factorised start: the **tangent predictor** and **chord** steps with its factorisation,
  one new factorisation at the chord's best iterate (a **Shamanskii** step), then the change in
  **halves** by chord steps (two levels), then full Newton, then **parameter continuation** with
  Newton (half steps, three levels), then a cold start: cycles **marched** from the start values
  with the grid's Radau steps (IDAS as a fallback), and as a last resort continuation from the
  ``home`` parameters (a point whose cold start is known to work);
- **factorisation reuse and memory limits**: the ``keep_factorisations`` most recent points keep
  their factorised cycle Jacobian (tens of MB each); a warm start from an older one borrows that
  of a recent point of the same structure within ``borrow_distance``, or refactorises it; a
  chord solution (which carries the Jacobian of its start) is refactorised at its own solution
  before a step of ``borrow_distance`` or more;
- **feedback parameters** (:class:`Feedback`): parameters that are functions of the solution (a
  friction law's peak pressure) updated during the chord steps and iterated to their tolerance;
- **symmetry groups** (:class:`~seatwin.assembly.periodic.Symmetry`): copies of a representative
  unit are solved once while their parameters are equal, and a point whose only own settings
  are one copy's (a leaking valve on one cylinder) is the **rotated** point of the same anomaly
  on the representative (:meth:`OperatingPointService.rotated`), checked by one residual; the
  first point of a broken symmetry starts from the symmetric cycle with every copy solved for.

The module is longer than the project's 800 lines because these are one strategy over one
store of solved points: each rung of the ladder above falls back on the next with the same
start, factorisation and feedback state, and splitting them would pass that state between
modules.

Nothing here knows what the model is: a periodic machine gives its model, period, grid, symmetry
groups, per-period shifts (angles) and feedback parameters; an engine wrapper adds its layout,
parameter files and output definitions (:class:`~seatwin.models.engine_model.Engine`).
"""

from __future__ import annotations

import logging
import time
import weakref
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from .consistent_guess import complete_algebraic
from .errors import ConvergenceError, SolverError
from .periodic import (
    RADAU,
    PeriodicSolution,
    Symmetry,
    active_copies,
    periodic_steady_state,
    resample_periodic,
)
from .unit_rotation import UnitRotation

_log = logging.getLogger("seatwin.operating_points")

__all__ = ["Feedback", "OperatingPointService", "PeriodicPoint"]


@dataclass(frozen=True)
class Feedback:
    """A parameter that is a function of the solved cycle, iterated to a fixed point.

    ``name``: the parameter; ``measure(solution) -> value`` [its SI unit] computes it from a
    :class:`~seatwin.assembly.periodic.PeriodicSolution` (of a solved or intermediate cycle);
    ``tol`` [its unit]: the value is settled when it moves by less than this. Example: the
    peak cylinder pressure a friction law reads (``crank.p_max``, 0.2 bar).
    """

    name: str
    measure: Callable[[PeriodicSolution], float]
    tol: float


@dataclass
class PeriodicPoint:
    """One solved operating point of an :class:`OperatingPointService`.

    ``params``: the parameter values set for it {name: SI value} (feedback parameters at their
    settled values); ``settings``: what the caller measures distances in; ``solution``: the
    periodic solution; ``iterations``: Newton and chord steps; ``seconds``: wall time;
    ``feedback_iterations``: passes of the feedback fixed point; ``meta``: how it was found
    (``rotated_from``, ``firing_positions`` for a rotated point; ``mapped_from`` for a start
    from a parent model's point).
    """

    params: dict
    settings: dict
    solution: PeriodicSolution
    iterations: int = 0
    seconds: float = 0.0
    feedback_iterations: int = 0
    meta: dict = field(default_factory=dict)


#: live services: one without solved points of its own warm-starts from the points of another
#: service of the same model (another grid level)
_SERVICES: weakref.WeakSet = weakref.WeakSet()


class OperatingPointService(UnitRotation):
    """Periodic steady states of ``model`` with period ``period`` [s] on ``n_intervals``
    collocation intervals of ``stages`` Radau IIA stages, warm-started (see the module doc).

    ``symmetry``: symmetry groups (:class:`~seatwin.assembly.periodic.Symmetry`); ``shift``:
    per-period increments of states {state: increment} (angles); ``pin_phase``: start the
    period of the shifted states at the guess's values (autonomous orbits); ``feedback``: the
    default :class:`Feedback` parameters; ``home``: parameters {name: value} of a point whose
    cold start works, the last resort for a point whose own cold start fails; ``parent``: the
    service of the model this one's was edited from (warm starts by variable names before this
    one has points of its own); ``cold_cycles``: cycles marched for a cold start.

    Tuning attributes: ``keep_factorisations`` (16), ``borrow_distance`` (0.4),
    ``structure_penalty`` (1.0), ``change_scale`` ({setting: typical change}),
    ``rotate_anomalies`` (True), ``keep_points`` (64).
    """

    #: the record of a solved point
    point_class = PeriodicPoint

    def __init__(
        self,
        model,
        period: float,
        n_intervals: int,
        stages: int = 2,
        symmetry: list[Symmetry] | tuple = (),
        shift: Mapping[str, float] | None = None,
        pin_phase: bool = True,
        feedback: list[Feedback] | tuple = (),
        home: Mapping[str, float] | None = None,
        parent: OperatingPointService | None = None,
        cold_cycles: int = 10,
    ):
        self.model = model
        self.period, self.n_intervals, self.stages = float(period), int(n_intervals), int(stages)
        self.symmetry = list(symmetry)
        self.shift = dict(shift or {})
        self.pin_phase = bool(pin_phase)
        self.feedback = list(feedback)
        self.home = dict(home) if home is not None else None
        self.parent = parent
        self.cold_cycles = int(cold_cycles)
        self.points: list[PeriodicPoint] = []
        self.keep_points = 64
        # solved points that keep their factorised Jacobian (24-48 MB each: the LU factors of
        # the symmetric and asymmetric W8L50DF cycles hold 2.0 M and 4.0 M nonzeros)
        self.keep_factorisations = 16
        # a solved point this close (distance) lends its factorisation to a warm start from an
        # older point that has lost its own
        self.borrow_distance = 0.4
        # typical size of a change of a setting [its unit]; settings without one count their
        # relative change (which makes any change from 0, such as a first valve leak, as large
        # as the relative change 1). A batch evaluator sets it to the span of each design column
        self.change_scale: dict[str, float] = {}
        # distance added for a solved point of another symmetry pattern
        self.structure_penalty = 1.0
        # a point whose only own parameters are one copy's is the rotated representative's
        self.rotate_anomalies = True
        _SERVICES.add(self)

    # ------------------------------------------------------------------ structure
    def structure(self, params: Mapping[str, float]) -> tuple[str, ...]:
        """The symmetric copies used at these parameters (all copies of a group whose
        parameters equal the representative's): the part of a solution's ``key`` that fixes
        its solver."""
        m = self.model
        return active_copies(m, self.symmetry, m.parameter_vector(params))

    def same_solver(self, start: PeriodicSolution, structure: tuple[str, ...]) -> bool:
        """Whether ``start`` was solved on this grid with ``structure`` and this symmetry, so
        that its factorisation applies."""
        key = start.key
        return (
            len(key) > 6
            and key[2] == self.n_intervals
            and key[3] == self.stages
            and key[4] == structure
            and key[6] == repr(self.symmetry)
        )

    def _default(self, name: str) -> float:
        """A setting's value where a point does not give it: a parameter's default, else 0."""
        m = self.model
        i = m.parameter_index.get(name)
        return float(m.default_p[i]) if i is not None else 0.0

    def distance_to(self, settings: Mapping[str, float], structure: tuple[str, ...]):
        """``dist(point)``: how far a solved point is from one at ``settings`` with the
        symmetry ``structure`` (see the module doc)."""
        new = {k: float(v) for k, v in settings.items()}

        def dist(pt) -> float:
            d = 0.0
            old = {k: float(v) for k, v in pt.settings.items()}
            for k in dict.fromkeys([*old, *new]):
                a = old.get(k, self._default(k))
                b = new.get(k, self._default(k))
                if a != b:
                    scale = self.change_scale.get(k, 0.0)
                    d += abs(a - b) / (scale if scale > 0 else abs(a) + abs(b))
            key = pt.solution.key
            return d + (0.0 if len(key) > 4 and key[4] == structure else self.structure_penalty)

        return dist

    def nearest(self, params: Mapping[str, float], settings: Mapping[str, float] | None = None):
        """The solved point closest to a new one (:meth:`distance_to`); before this service
        has solved any, the closest point of another service of the same model and period
        within ``borrow_distance``, else the nearest point of ``parent`` mapped onto this model
        (:meth:`mapped_guess`); None when there is none."""
        settings = dict(params if settings is None else settings)
        dist = self.distance_to(settings, self.structure(params))
        if self.points:
            return min(self.points, key=dist)
        # only close points: Newton from a resampled cycle has no tangent predictor, and from
        # another load it cost more than a cold start (validation at four loads: 23 s
        # against 14 s)
        peers = [
            pt
            for s in list(_SERVICES)
            if s is not self and s.model is self.model and s.period == self.period
            for pt in s.points
            if dist(pt) < self.borrow_distance
        ]
        if peers:
            return min(peers, key=dist)
        if self.parent is not None and self.parent.points:
            try:  # the parent's symmetry pattern at these parameters, if it has them all
                structure = self.parent.structure(params)
            except (KeyError, ValueError):
                structure = ()
            near = min(self.parent.points, key=self.parent.distance_to(settings, structure))
            return self.mapped_guess(near, settings)
        return None

    def mapped_guess(self, point, settings: Mapping[str, float] | None = None) -> PeriodicPoint:
        """A solved point of another model (the one this model was edited from) as a guess for
        this one: every state and unknown this model shares with it by name (its own, or that of
        an alias of it in either model) takes its trajectory (resampled when the grids differ),
        the others their start values, constant over the period, except algebraic unknowns,
        which are then completed at every stage point by least squares on the algebraic
        equations with the shared ones held (:func:`complete_algebraic`): an element inserted at
        zero strength gets the values that make the old trajectory consistent. The guess has no
        factorisation: Newton starts from it."""
        sol = point.solution
        m = self.model
        c = RADAU[self.stages][0]
        h = self.period / self.n_intervals
        t = ((np.arange(self.n_intervals)[:, None] + c[None, :]) * h).ravel()
        if len(sol.t) == len(t) and np.isclose(sol.period, self.period):
            X_old, Z_old = sol.X, sol.Z
        else:
            X_old, Z_old = resample_periodic(sol, t, self.shift)
        # the old model's trajectories by every name it can be read by: its unknowns and the
        # aliases it eliminated (a port's m_flow = -(the pipe's m_flow)), each as
        # (array, column, factor)
        old_cols = {n: (X_old, i, 1.0) for i, n in enumerate(sol.model.x_names)}
        old_cols.update({n: (Z_old, i, 1.0) for i, n in enumerate(sol.model.z_names)})
        for name, (kind, i, factor) in sol.model.alias_roots().items():
            old_cols.setdefault(name, (X_old if kind == "x" else Z_old, i, factor))
        # an unknown of this model that the old one does not have by its own name may be the
        # kept member of an alias set whose other members it had (an element inserted into a
        # connection re-forms the sets there and keeps another member's name)
        members: dict[tuple[str, int], list[tuple[str, float]]] = {}
        for name, (kind, i, factor) in m.alias_roots().items():
            members.setdefault((kind, i), []).append((name, factor))
        x0, z0 = m.start_values()

        def column(kind, j, name):
            if name in old_cols:
                A, i, f = old_cols[name]
                return f * A[:, i]
            for alias, factor in members.get((kind, j), ()):
                if alias in old_cols:  # alias = factor * unknown
                    A, i, f = old_cols[alias]
                    return f * A[:, i] / factor
            return None

        def columns(kind, names, starts) -> tuple[np.ndarray, np.ndarray]:
            out = np.empty((len(t), len(names)))
            found = np.zeros(len(names), bool)
            for j, n in enumerate(names):
                col = column(kind, j, n)
                found[j] = col is not None
                out[:, j] = starts[j] if col is None else col
            return out, found

        X, found_x = columns("x", m.x_names, x0)
        Z, found_z = columns("z", m.z_names, z0)
        names = [*m.x_names, *m.z_names]
        shared = int(found_x.sum() + found_z.sum())
        meta = {"mapped_from": sol.model.name, "shared_variables": f"{shared}/{len(names)}"}
        free = np.nonzero(~found_z)[0]
        if free.size:
            # the old point's parameters where this model has them (the operating point the
            # trajectories belong to; inserted elements keep their own, zero-strength values)
            p = m.parameter_vector(None)
            index = m.parameter_index
            for i, n in enumerate(sol.model.param_names):
                if n in index:
                    p[index[n]] = sol.p[i]
            u = sol.u if len(sol.u) == len(m.default_u) else m.default_u
            Z, rms = complete_algebraic(m, t, X, Z, p, u, free)
            meta["completed_unknowns"] = len(free)
            meta["completion_residual"] = rms
        guess = PeriodicSolution(
            m, self.period, self.n_intervals, self.stages, t, X, Z, m.parameter_vector(None),
            m.default_u, None,
        )  # fmt: skip
        return PeriodicPoint({}, dict(point.settings if settings is None else settings), guess,
                             meta=meta)  # fmt: skip

    def _in_structure(self, start: PeriodicSolution, structure) -> PeriodicSolution:
        """``start`` as a solution of the solver of ``structure`` when that solver has no
        symmetric copies and ``start``'s has: the same cycle with every copy solved for
        (:meth:`PeriodicSolution.without_symmetry`, an exact solution of the full equations at
        ``start``'s parameters), which :meth:`with_factorisation` then factorises, so that the
        first point of a broken symmetry (a valve leak on one cylinder of a symmetric engine)
        starts with a tangent predictor and chord steps instead of Newton from a trajectory
        guess (W8L50DF at 75 %: 1 factorisation and chord steps against 5-11 Newton
        factorisations). Otherwise ``start`` itself."""
        if (
            structure
            or start._solver is None
            or not start._solver.copy_prefixes
            or self.same_solver(start, structure)
        ):
            return start
        full = start.without_symmetry()
        return full if self.same_solver(full, structure) else start

    def with_factorisation(
        self, start: PeriodicSolution, dist, structure, distance: float = 0.0
    ) -> PeriodicSolution:
        """``start`` with a factorised cycle Jacobian for the tangent predictor and chord steps,
        when it has the new point's solver ``structure`` (otherwise it is only a trajectory
        guess and a factorisation would not be used).

        Old solutions lose their factorisation (``keep_factorisations``). Without one, a warm
        start is plain Newton from the old solution, which for a large change diverges into
        parameter continuation (W8L50DF, a 25 % load step: 42 s against 1.7 s with the
        predictor). A recent point of the same solver structure within ``borrow_distance``
        (``dist(point)``) lends its factorisation (chord steps converge with a nearby
        Jacobian); otherwise ``start``'s own Jacobian is factorised again.

        A chord solution keeps the factorisation it was solved with, that of the point it
        started from; for a step of ``distance`` ``borrow_distance`` or more such a ``start``
        is factorised at its own solution first (W8L50DF, a 50 -> 25 % step: 26 factorisations
        with an inherited Jacobian, 3 with its own).
        """
        if start._solver is None or not self.same_solver(start, structure):
            return start
        if start._lu is not None:
            if not start.lu_exact and distance >= self.borrow_distance:
                start._solver.factorise(start)
            return start
        lenders = [
            pt.solution
            for pt in self.points
            if pt.solution._lu is not None
            and pt.solution.key == start.key
            and pt.solution.scale is not None
            and dist(pt) < self.borrow_distance
        ]
        if lenders:
            lender = lenders[-1]  # the most recent
            return replace(start, _lu=lender._lu, scale=lender.scale, lu_exact=False)
        start._solver.factorise(start)
        return start

    # ------------------------------------------------------------------ cold starts
    def marched_guess(self, params, cycles: int) -> PeriodicSolution:
        """The last of ``cycles`` cycles marched from the consistent start values with the
        grid's Radau steps (:class:`~seatwin.assembly.marching.RadauMarcher`), as a guess on
        the stage grid (shifted states brought back to the first cycle)."""
        from .marching import RadauMarcher

        m = self.model
        op = m.initialize(0.0, params)
        N, s = self.n_intervals, self.stages
        marcher = RadauMarcher(m, self.period / N, s)
        # the step residual compiles in about 10 s and marches five times faster than the
        # virtual machine: worth waiting for on a machine whose cache does not have it yet
        marcher.R.wait(timeout=30.0)
        marcher.march(op.x, op.z, 0.0, cycles * N, op.p, op.u, keep_stages=True)
        t, X, Z = (a[-N * s :].copy() for a in marcher.stages)
        for name, v in self.shift.items():
            X[:, m.x_names.index(name)] -= (cycles - 1) * v
        return PeriodicSolution(m, self.period, N, s, t - (cycles - 1) * self.period,
                                X, Z, op.p, op.u, None)  # fmt: skip

    def transient_guess(self, params):
        """The cold-start guess: :meth:`marched_guess`, else the end state of an IDAS transient
        from the start values (the first cycles from the start values are violent, and IDAS
        occasionally fails at one tolerance and not at another; the settings are tried in turn
        and the error of the last is raised)."""
        m = self.model
        T, cycles = self.period, self.cold_cycles
        try:
            return self.marched_guess(params, cycles)
        except (ConvergenceError, SolverError) as err:
            _log.info("marched cold start failed (%s); IDAS transient", err)
        last = None
        watch = [self.model.x_names[0]] if self.model.n_states else []
        for rtol, per_cycle in ((1e-6, 8), (1e-4, 4), (1e-5, 6), (3e-4, 4), (1e-7, 8)):
            try:
                _, op = m.simulate(
                    np.linspace(0.0, cycles * T, cycles * per_cycle + 1),
                    params=params,
                    variables=watch,
                    rtol=rtol,
                    atol=1e-6,
                    return_point=True,
                )
                return op
            except SolverError as err:
                last = err
        raise ConvergenceError(
            f"model {m.name!r}: no transient start could be computed for the periodic solve "
            f"({last}); check the parameters or give a guess"
        ) from last

    # ------------------------------------------------------------------ solve paths
    def _fixed_point(self, solver, feedback):
        """``fixed_point(W, p)`` for chord solves: each feedback parameter <- its measure of
        the iterate W when it moved by its tolerance or more."""
        m = self.model
        index = [m.parameter_index[f.name] for f in feedback]

        def update(W, p):
            X, Z = solver.expand(W)
            cycle = PeriodicSolution(m, solver.T, solver.N, solver.s, solver.t, X, Z, p,
                                     m.default_u, W, weights=solver.weights,
                                     _solver=solver)  # fmt: skip
            q = p
            for f, i in zip(feedback, index, strict=True):
                value = float(f.measure(cycle))
                if abs(value - p[i]) >= f.tol:
                    q = q.copy() if q is p else q
                    q[i] = value
            return q

        return update

    def _solve(self, params, guess, fixed_point=None, chord=True, newton=True):
        return periodic_steady_state(
            self.model,
            self.period,
            self.n_intervals,
            params=params,
            guess=guess,
            stages=self.stages,
            symmetry=self.symmetry,
            shift=self.shift,
            # from a solved point Newton converges in a few steps or not at all (then
            # continuation takes over); from a transient it may need many
            max_iter=15 if isinstance(guess, PeriodicSolution) else 40,
            fixed_point=fixed_point,
            chord=chord,
            pin_phase=self.pin_phase,
            newton=newton,
        )

    def _halfway(self, params: dict, start: PeriodicSolution) -> dict:
        """``params`` with every parameter that differs from ``start``'s moved half way."""
        m = self.model
        dp = m.parameter_vector(params) - start.p
        mid = dict(params)
        for i in np.nonzero(dp)[0]:
            mid[m.param_names[i]] = float(start.p[i] + 0.5 * dp[i])
        return mid

    def _chord_continuation(self, params, start, fixed_point=None, depth=1):
        """Solve at ``params`` from the factorised solution ``start`` by chord steps only, in
        halves when a step does not converge (recursively, ``depth`` levels: steps down to 1/4
        of the change). Each half starts with a tangent predictor and a factorisation it
        inherits, so a step costs a few residuals and at most one new LU (W8L50DF, a 25 % load
        step with a leaking valve: two halves 1.2 s against 7.5 s of Newton from the start)."""
        try:
            return self._solve(params, start, fixed_point, True, newton=False)
        except (ConvergenceError, SolverError):
            if depth <= 0:
                raise
        half = self._chord_continuation(self._halfway(params, start), start, fixed_point, depth - 1)
        return self._chord_continuation(params, half, fixed_point, depth - 1)

    def _continuation(self, params, start, depth=3, chord=True):
        """Solve at ``params`` from the solution ``start`` by parameter continuation: the
        changed parameters move half way, that point is solved (recursively, ``depth`` levels:
        steps down to 1/8 of the change), then the target from it."""
        mid = self._halfway(params, start)
        try:
            half = self._solve(mid, start, chord=chord)
        except (ConvergenceError, SolverError):
            if depth <= 1:
                raise
            half = self._continuation(mid, start, depth - 1, chord)
        try:
            return self._solve(params, half, chord=chord)
        except (ConvergenceError, SolverError):
            if depth <= 1:
                raise
            return self._continuation(params, half, depth - 1, chord)

    def _solve_robust(self, params, start, fixed_point=None, chord=True):
        """Periodic solve from ``start`` (a solution) or from a transient. From a solution: a
        warm start (chord steps, then Newton), then parameter continuation from it. Otherwise,
        or when those fail: a transient guess, run on for more cycles on failure (twice)."""
        errors = []
        if (
            start is not None
            and chord
            and start._lu is not None
            and start.scale is not None
            and self.same_solver(start, self.structure(params))
        ):
            # small chord steps before Newton: far cheaper for large changes (load steps)
            try:
                return self._chord_continuation(params, start, fixed_point)
            except (ConvergenceError, SolverError) as err:
                errors.append(f"chord continuation: {err}")
        if start is not None:
            try:
                return self._solve(params, start, fixed_point, chord)
            except (ConvergenceError, SolverError) as err:
                errors.append(f"warm start: {err}")
            if start._solver is not None:  # a mapped guess has no parameters to continue from
                try:
                    return self._continuation(params, start, chord=chord)
                except (ConvergenceError, SolverError) as err:
                    errors.append(f"parameter continuation: {err}")
        try:
            op = self.transient_guess(params)
        except ConvergenceError as err:
            # the cold transient fails for these parameters: start from the home point's
            # parameters (whose cold start works), then continue in the parameters
            errors.append(str(err))
            home = self.home
            if home is None or start is not None or params == home:
                raise ConvergenceError(" | ".join(errors)) from err
            try:
                first = self._solve_robust(dict(home), None, None, chord)
                return self._continuation(params, first, chord=chord)
            except (ConvergenceError, SolverError) as err2:
                errors.append(f"continuation from the home parameters: {err2}")
                raise ConvergenceError(" | ".join(errors)) from err2
        for attempt in range(3):
            try:
                return self._solve(params, op)
            except (ConvergenceError, SolverError) as err:
                errors.append(f"after {self.cold_cycles * (attempt + 1)} cold cycles: {err}")
            if isinstance(op, PeriodicSolution):  # a marched guess: march longer
                try:
                    op = self.marched_guess(params, self.cold_cycles * (attempt + 2))
                except (ConvergenceError, SolverError) as err:
                    errors.append(f"marched transient: {err}")
                    break
                continue
            T = self.period
            try:
                _, op = self.model.simulate(
                    op.t + np.linspace(0.0, 8 * T, 33),
                    params=params,
                    variables=[self.model.x_names[0]] if self.model.n_states else [],
                    initial=op,
                    rtol=1e-5,
                    atol=1e-6,
                    return_point=True,
                )
            except SolverError as err:
                errors.append(f"transient continuation: {err}")
                break
        raise ConvergenceError(" | ".join(errors))

    # ------------------------------------------------------------------ the service
    def solve(
        self,
        params: Mapping[str, float],
        settings: Mapping[str, float] | None = None,
        guess="nearest",
        chord: bool = True,
        feedback: list[Feedback] | None = None,
        max_feedback_iterations: int = 4,
        label: str | None = None,
    ) -> PeriodicPoint:
        """The periodic steady state at ``params`` {parameter: SI value}, remembered for later
        warm starts.

        ``settings``: what distances between points are measured in (default: ``params``);
        ``guess``: ``"nearest"`` (:meth:`nearest`, and the rotation of a one-copy anomaly),
        a :class:`PeriodicPoint` (or anything with ``solution`` and ``settings``), or anything
        else for a cold start. ``chord``: warm starts may stop at the chord tolerance (scaled
        residual 1e-6); False converges fully. ``feedback``: the :class:`Feedback` parameters
        (default: the service's); a feedback parameter given in ``params`` is held at that
        value. ``label`` names the point in error messages. Raises
        :class:`~seatwin.assembly.errors.ConvergenceError` saying why a point did not converge.
        """
        t_start = time.perf_counter()
        params = dict(params)
        settings = dict(params if settings is None else settings)
        fb = [f for f in (self.feedback if feedback is None else feedback) if f.name not in params]
        if guess == "nearest" and self.rotate_anomalies:
            rotated = self.rotated(params, settings, chord, fb, max_feedback_iterations, label)
            if rotated is not None:
                rotated.seconds = time.perf_counter() - t_start
                return self._keep(rotated)
        if guess == "nearest":
            guess = self.nearest(params, settings)
        has_solution = hasattr(guess, "solution") and hasattr(guess, "settings")
        start = guess.solution if has_solution else None
        meta = dict(guess.meta) if has_solution and "mapped_from" in guess.meta else {}
        structure = self.structure(params)
        if start is not None:
            start = self._in_structure(start, structure)
            dist = self.distance_to(settings, structure)
            start = self.with_factorisation(start, dist, structure, dist(guess))
        m = self.model
        # feedback parameters start from the start's cycle (also a mapped guess's: a parent
        # model's peak pressure), else from the given or default values
        values = {
            f.name: float(f.measure(start))
            if start is not None
            else float(params.get(f.name, self._default(f.name)))
            for f in fb
        }
        sol = None
        iterations = 0
        n_fb = 0
        for n_fb in range(1, max_feedback_iterations + 1):  # noqa: B007 (used after the loop)
            params.update(values)
            fixed_point = None
            if fb and start is not None and self.same_solver(start, structure):
                fixed_point = self._fixed_point(start._solver, fb)
            try:
                sol = self._solve_robust(params, start, fixed_point, chord)
            except ConvergenceError as err:
                raise ConvergenceError(
                    f"{label or f'model {m.name!r}'} did not reach a periodic steady state: {err}",
                    partial=getattr(err, "partial", None),
                ) from err
            iterations += sol.iterations
            start = sol
            settled = True
            for f in fb:
                current = float(sol.p[m.parameter_index[f.name]])  # chord steps may update it
                new = float(f.measure(sol))
                settled = settled and abs(new - current) < f.tol
                values[f.name] = new
            if settled:
                break
        params.update({f.name: float(sol.p[m.parameter_index[f.name]]) for f in fb})
        pt = PeriodicPoint(params, settings, sol, iterations, time.perf_counter() - t_start, n_fb,
                           meta)  # fmt: skip
        return self._keep(pt)

    def _keep(self, pt: PeriodicPoint) -> PeriodicPoint:
        """Remember a solved point for warm starts (the ``keep_points`` most recent)."""
        self.points.append(pt)
        if len(self.points) > self.keep_points:
            self.points.pop(0)
        # memory: only the most recent points keep their factorisation (warm starts from older
        # points borrow one or refactorise)
        for old in self.points[: -self.keep_factorisations]:
            old.solution._lu = None
        return pt

    def start_state(self, point):
        """The state at the end of a solved cycle as an
        :class:`~seatwin.assembly.solvers.OperatingPoint` at t = 0 (a transient's start): the
        last stage values (t = T) with the shifted states brought back by one period."""
        from .solvers import OperatingPoint

        sol = point.solution
        x = sol.X[-1].copy()
        for name, v in self.shift.items():
            x[self.model.x_names.index(name)] -= v
        return OperatingPoint(self.model, 0.0, x, sol.Z[-1].copy(), sol.u, sol.p.copy(), "steady")

    def march(self, point, changes, duration, names, output_step=0.01, monitor=None, label=None):
        """A transient from the end of the solved cycle ``point``: the grid's Radau IIA steps
        (:class:`~seatwin.assembly.marching.RadauMarcher`; the periodic solution is a periodic
        orbit of this integrator) for ``duration`` [s], with the parameter ``changes``
        [(time [s], {parameter: value}), ...] taking effect at the first step boundary at or
        after their time. Returns a DataFrame on the output grid (every ``output_step`` [s],
        linear interpolation between steps): ``time``, the variables ``names`` and
        ``segment`` (0: the point's parameters, i: the i-th change in force). ``monitor``
        (e.g. a :class:`~seatwin.components.sensors.SafetyMonitor`) sees every marched chunk;
        a stop raises :class:`~seatwin.assembly.errors.SolverError` with the rows so far."""
        import math

        import pandas as pd

        from .marching import RadauMarcher
        from .periodic import evaluate_mapped

        m = self.model
        op = self.start_state(point)
        h = self.period / self.n_intervals
        marcher = RadauMarcher(m, h, self.stages)
        marcher.R.wait(timeout=30.0)  # see marched_guess
        n_steps = int(math.ceil(duration / h - 1e-9))
        # parameter vector of each segment, and the first step of each segment
        segs = [(0, point.solution.p.copy())]
        for t, params in changes:
            segs.append((int(math.ceil(t / h - 1e-9)), m.parameter_vector(params)))
        firsts = np.array([k for k, _ in segs])
        vectors = [v for _, v in segs]

        def params_at(k):
            return vectors[int(np.searchsorted(firsts, k, side="right")) - 1]

        def frame(T, X, Z):
            cols = {n: np.empty(len(T)) for n in names}
            k_of = np.rint(T / h).astype(int)
            seg = np.searchsorted(firsts, np.maximum(k_of - 1, 0), side="right") - 1
            for j in np.unique(seg):
                sel = seg == j
                Y = evaluate_mapped(m, names, T[sel], X[sel], Z[sel], op.u, vectors[j])
                for i, n in enumerate(names):
                    cols[n][sel] = Y[:, i]
            df = pd.DataFrame({"time": T, **cols})
            df["segment"] = seg
            return df

        def watch(T, X, Z):
            return monitor(frame(T, X, Z)) if monitor is not None else None

        try:
            T, X, Z = marcher.march(op.x, op.z, 0.0, n_steps, params_at, op.u, on_chunk=watch)
        except ConvergenceError as err:
            partial = frame(*err.partial) if err.partial is not None else None
            raise SolverError(
                f"{label or f'model {m.name!r}'} stopped: {err}", partial=partial
            ) from err
        full = frame(T, X, Z)
        # the output grid: linear interpolation between steps
        grid = np.arange(0.0, duration + 0.5 * output_step, output_step)
        grid = grid[grid <= T[-1] + 1e-12]
        out = pd.DataFrame({"time": grid})
        for n in names:
            out[n] = np.interp(grid, T, full[n].to_numpy())
        out["segment"] = full["segment"].to_numpy()[np.searchsorted(T, grid - 1e-12)]
        return out

    # ------------------------------------------------------------------ shipped points
    def export_points(self, key: Mapping[str, str], points=None, digits: int = 10) -> dict:
        """Solved points as JSON-ready data for a later cold start (:meth:`import_points`):
        each point's parameters, settings, symmetry pattern, pinned phase and solved unknowns
        ``W`` (``digits`` significant digits: a start, not a result). ``key`` identifies what
        they are valid for (e.g. the parameter file's hash and the model's structure)."""
        out = []
        for pt in self.points if points is None else points:
            sol = pt.solution
            if sol.solver is None or not self.same_solver(sol, sol.key[4]) or sol.W is None:
                continue
            out.append(
                {
                    "params": {k: float(v) for k, v in pt.params.items()},
                    "settings": {k: float(v) for k, v in pt.settings.items()},
                    "structure": list(sol.key[4]),
                    "pin_values": [float(v) for v in sol.pin_values],
                    "residual": float(sol.residual),
                    "W": [float(f"{v:.{digits}g}") for v in sol.W],
                }
            )
        grid = {"period": self.period, "n_intervals": self.n_intervals, "stages": self.stages,
                "symmetry": repr(self.symmetry)}  # fmt: skip
        return {"key": dict(key), "grid": grid, "points": out}

    def import_points(self, data: Mapping, key: Mapping[str, str], source: str = "") -> int:
        """Add the points of :meth:`export_points` data as warm starts (without factorisation:
        the first start from one factorises it). Data for another ``key`` (a changed parameter
        file or model) or another grid is ignored with a warning naming ``source``. Returns the
        number of points added."""
        import warnings

        from .periodic import _solver

        where = source or "reference points"
        grid = {"period": self.period, "n_intervals": self.n_intervals, "stages": self.stages,
                "symmetry": repr(self.symmetry)}  # fmt: skip
        stale = [k for k in key if data.get("key", {}).get(k) != key[k]]
        if stale or data.get("grid") != grid:
            what = f"its {', '.join(stale)} differ" if stale else "another grid or symmetry"
            warnings.warn(
                f"{where}: ignored, {what} (stale: regenerate them; the first point is then a "
                "cold start)",
                RuntimeWarning,
                stacklevel=2,
            )
            return 0
        m = self.model
        added = 0
        for rec in data.get("points", []):
            active = tuple(rec["structure"])
            skey, solver = _solver(m, self.period, self.n_intervals, self.stages, self.symmetry,
                                   active, self.shift, self.pin_phase)  # fmt: skip
            W = np.asarray(rec["W"], float)
            if W.size != solver.n_w:
                msg = f"{where}: a point of {W.size} unknowns, the model's has {solver.n_w}"
                warnings.warn(f"{msg}: ignored (stale)", RuntimeWarning, stacklevel=2)
                continue
            X, Z = solver.expand(W)
            params = dict(rec["params"])
            sol = PeriodicSolution(
                m, self.period, self.n_intervals, self.stages, solver.t, X, Z,
                m.parameter_vector(params), m.default_u, W, skey, 0, float(rec["residual"]),
                solver.weights, _solver=solver, pin_values=np.asarray(rec["pin_values"], float),
            )  # fmt: skip
            self.points.append(PeriodicPoint(params, dict(rec["settings"]), sol,
                                             meta={"shipped": where}))  # fmt: skip
            added += 1
        return added
