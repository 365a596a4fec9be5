"""A built in-line engine with its operating points: periodic steady states, outputs, transients.

:class:`Engine` wraps one assembled engine model (``build_engine``) and answers what the
command line, the trust checks and the dataset generator ask of it:

- :meth:`Engine.steady` — the periodic steady state at a load [% of rated power], an ambient
  temperature and any parameter overrides, solved directly by collocation over one cycle
  (:func:`~seatwin.assembly.periodic.periodic_steady_state`) with the cylinders computed once
  while their parameters are equal, warm-started from the nearest solved point with a tangent
  predictor;
- :meth:`Engine.outputs` — the seed paper's six parameters (TC_RPM, Exh_T, Pmax, CA_P, CA_T,
  FOC) and more from a solved cycle;
- :meth:`Engine.transient` — a load change with the governor and the waste-gate controller.

The generator load is a torque on the crankshaft, ``tau_load = (load_pct / 100) P_rated /
omega_rated`` [N m], held by the PI speed governor at the rated speed (a generator set runs at
constant speed). The Chen–Flynn friction law needs the cycle's peak pressure ``crank.p_max``;
it is found by fixed-point iteration on the periodic solution (the friction changes the fuel by
about 1 % per 10 bar, so two or three solves reach 0.1 bar).
"""

from __future__ import annotations

import difflib
import fnmatch
import hashlib
import logging
import math
import re
import time
import weakref
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from seatwin.assembly.errors import ConvergenceError, SolverError
from seatwin.assembly.periodic import (
    PeriodicSolution,
    Symmetry,
    evaluate_mapped,
    periodic_steady_state,
)

from .inline_engine import CYCLE, EngineSpec, build_engine, read_engine_spec

W8L50DF = Path(__file__).parent / "w8l50df"
_log = logging.getLogger("seatwin.engine")

#: Output name -> (unit, description). The keys of :meth:`Engine.outputs` (JSON-stable).
OUTPUTS = {
    "TC_RPM": ("rev/min", "turbocharger speed, cycle mean"),
    "Exh_T": ("K", "exhaust gas temperature upstream of the turbine (manifold), cycle mean"),
    "Exh_T_after_turbine": ("K", "exhaust gas temperature after the turbine, cycle mean"),
    "Pmax": ("bar", "highest peak cylinder pressure of all cylinders"),
    "Pmax_cyl": ("bar", "peak cylinder pressure of cylinders 1..n"),
    "Exh_T_cyl": ("K", "exhaust gas temperature after cylinders 1..n (mass-averaged outflow)"),
    "CA_P": ("bar", "charge air (intake receiver) pressure, absolute, cycle mean"),
    "CA_T": ("K", "charge air (intake receiver) temperature, cycle mean"),
    "FOC": ("g/kWh", "brake specific fuel oil consumption"),
    "air_mass_flow": ("kg/s", "compressor mass flow, cycle mean"),
    "brake_power": ("kW", "brake power (generator load torque times mean speed)"),
    "fuel_per_cycle": ("g", "fuel burnt per cylinder and cycle"),
    "speed_rpm": ("rev/min", "mean crank speed"),
}


#: true signals a transient records: name -> unit
TRANSIENT_SIGNALS = {
    "crank.w": "rad/s",
    "shaft.w": "rad/s",
    "exh.T": "K",
    "turb.T_out": "K",
    "rec.p": "Pa",
    "rec.T": "K",
    "inj.fuel_flow.y": "kg/s",
    "unit1.cyl.p": "Pa",
}
#: transient sensors: signal -> (lag tau [s], noise sigma [signal unit], noise hold [s]);
#: estimates for engine instrumentation (thermocouples lag seconds, pressure transmitters
#: tens of milliseconds, the pick-ups of the speeds none to speak of)
SENSORS = {
    "TC_RPM": (0.05, 20.0, 0.1),
    "speed_rpm": (0.02, 0.5, 0.1),
    "exh.T": (3.0, 2.0, 0.1),
    "turb.T_out": (3.0, 2.0, 0.1),
    "rec.p": (0.05, 500.0, 0.1),
    "rec.T": (2.0, 0.5, 0.1),
}
#: safety monitor on the true signals: overspeed trip at 115 % of rated (generator sets),
#: turbocharger overspeed, exhaust temperature before the turbine (estimated limits)
SAFETY_LIMITS = {
    "crank.w": (None, 1.15 * 514.0 * math.pi / 30.0),
    "shaft.w": (None, 24000.0 * math.pi / 30.0),
    "exh.T": (None, 900.0),
}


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


def sensor_response(t, u, tau, sigma, hold, seed, name):
    """Measured signal of a first-order lag sensor with held Gaussian noise.

    ``tau dx/dt = u - x``, x(0) = u(0), integrated exactly for u linear between samples:
    with a = exp(-dt / tau) and slope s = (u_k+1 - u_k) / dt,
    ``x_k+1 = u_k+1 - s tau + a (x_k - u_k + s tau)``;
    ``y = x + sigma w[floor(t / hold)]`` with ``w = noise_table(seed, name)`` as in
    :class:`~seatwin.components.sensors.Sensor`. Units: those of ``u``; t, tau, hold [s].
    """
    from seatwin.components.sensors import noise_table

    t = np.asarray(t, float)
    u = np.asarray(u, float)
    x = np.empty_like(u)
    x[0] = u[0]
    for k in range(len(t) - 1):
        dt = t[k + 1] - t[k]
        a = math.exp(-dt / tau)
        slope = (u[k + 1] - u[k]) / dt
        # exact solution of tau x' = u - x with u = u_k + slope (t - t_k)
        x[k + 1] = u[k + 1] - slope * tau + a * (x[k] - u[k] + slope * tau)
    if sigma > 0:
        # sample k holds on [k hold, (k + 1) hold); 1e-9 of a hold absorbs rounding of t
        idx = np.floor((t - t[0]) / hold + 1e-9).astype(int)
        w = noise_table(seed, name, int(idx.max()) + 1)
        x = x + sigma * w[idx]
    return x


#: cycle-mean variables the outputs (and their sensitivities) are made from, with the
#: cylinders' fuel burning rates ``unit<k>.cyl.fuel_burn_rate`` (:meth:`Engine.fuel_names`)
CYCLE_MEANS = (
    "shaft.w",
    "exh.T",
    "turb.T_out",
    "rec.p",
    "rec.T",
    "crank.w",
    "comp.port_a.m_flow",
)


@dataclass
class EnginePoint:
    """One solved operating point: its inputs, outputs and the periodic solution."""

    load_pct: float
    ambient_temperature: float
    overrides: dict
    outputs: dict
    solution: PeriodicSolution
    iterations: int = 0
    seconds: float = 0.0
    pmax_iterations: int = 0
    meta: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        """JSON-ready record: ``load_pct`` then every output of :data:`OUTPUTS`."""
        out = {"load_pct": self.load_pct, "ambient_temperature": self.ambient_temperature}
        out.update(self.outputs)
        return out


#: assembled engines of this process by the content of their files (:func:`_assembled`)
_ASSEMBLED: dict[str, tuple] = {}
#: live engines: one without solved points of its own warm-starts from the points of another
#: engine sharing its model (another grid level: :meth:`Engine._nearest`)
_ENGINES: weakref.WeakSet = weakref.WeakSet()


def _assembled(spec: EngineSpec, folder, parameter_file) -> tuple:
    """``(system, model)`` of the engine of ``folder`` with ``parameter_file``, assembled once
    per process for the same file contents (every file of the folder and the parameter file):
    engines that differ only in their solver settings (the grid levels of numerical
    verification, 3-4 s of assembly each) share them, and with them the compiled functions.
    Both are read-only; to edit the layout, build a System with
    :func:`~seatwin.models.inline_engine.build_engine` and pass it as ``Engine(system=...)``.
    """
    h = hashlib.sha256()
    files = sorted(p for p in Path(folder).iterdir() if p.is_file())
    if parameter_file is not None:
        files.append(Path(parameter_file))
    for path in files:
        h.update(str(path.resolve()).encode() + b"\0")
        try:
            h.update(path.read_bytes())
        except OSError:
            pass  # build_engine names the unreadable file
        h.update(b"\0")
    key = h.hexdigest()
    if key not in _ASSEMBLED:
        system = build_engine(spec, parameter_file)
        if len(_ASSEMBLED) >= 4:  # a few models (each holds its compiled functions)
            _ASSEMBLED.pop(next(iter(_ASSEMBLED)))
        _ASSEMBLED[key] = (system, system.build())
    return _ASSEMBLED[key]


class Engine:
    """An assembled in-line engine (default: the W8L50DF reference engine) and its solves.

    ``folder``: model folder (``engine.toml``, ``parameters.csv``, maps); ``parameter_file``:
    another parameter file (e.g. a calibration); ``n_intervals``: collocation intervals per cycle
    (a multiple of the cylinder count, so that each firing interval holds a whole number of
    intervals); ``stages``: Radau IIA stages (2: order 3); ``system``: an edited System (from
    :func:`~seatwin.models.inline_engine.build_engine`) instead of the folder's. Without one,
    engines of the same files share one assembled model (read-only, :func:`_assembled`).
    """

    def __init__(
        self,
        folder: str | Path = W8L50DF,
        parameter_file: str | Path | None = None,
        n_intervals: int = 240,
        stages: int = 2,
        system=None,
    ):
        self.spec: EngineSpec = read_engine_spec(folder)
        self.parameter_file = parameter_file
        if system is not None:
            self.system, self.model = system, system.build()
        else:
            self.system, self.model = _assembled(self.spec, folder, parameter_file)
        n = self.spec.cylinders
        if (n_intervals % n) != 0:
            raise ValueError(
                f"n_intervals = {n_intervals} must be a multiple of the {n} cylinders so that "
                "each firing interval holds a whole number of collocation intervals"
            )
        self.n_intervals, self.stages = int(n_intervals), int(stages)
        w = self.spec.omega
        rep = f"unit{self.spec.firing_order[0]}"
        copies = {
            f"unit{k}": (self.spec.firing_offset(k) - self.spec.firing_offset(int(rep[4:]))) / w
            for k in range(1, n + 1)
            if f"unit{k}" != rep
        }
        # equal firing intervals: the manifolds, turbocharger and crankshaft repeat every firing
        # interval in a symmetric cycle and are solved over one (Symmetry.shared_period)
        interval = self.spec.period / n
        phases = sorted(round((v % self.spec.period) / interval, 9) for v in copies.values())
        even = phases == [float(k) for k in range(1, n)]
        self.symmetry = [Symmetry(rep, copies, ("cyl.firing_offset",), shared_period=even)]
        # every cylinder's crank angle grows by one cycle per period (copies and solved alike)
        self.shift = {
            f"unit{k}.cyl.theta": CYCLE
            for k in range(1, n + 1)
            if f"unit{k}.cyl.theta" in self.model.x_names
        }
        self._solved: list[EnginePoint] = []
        _ENGINES.add(self)
        # solved points that keep their factorised Jacobian (24-48 MB each: the LU factors of
        # the symmetric and asymmetric W8L50DF cycles hold 2.0 M and 4.0 M nonzeros)
        self.keep_factorisations = 16
        # a solved point this close (:meth:`_distance_to`) lends its factorisation to a warm
        # start from an older point that has lost its own (:meth:`_with_factorisation`)
        self.borrow_distance = 0.4
        # typical size of a change of a parameter [its SI unit], by name as given in overrides,
        # for :meth:`_distance_to`; parameters without one count their relative change (which
        # makes any change from 0, such as a first valve leak, as large as a 25 % load step).
        # The batch evaluator sets it to the span of each design column.
        self.change_scale: dict[str, float] = {}
        # distance added for a solved point of another cylinder symmetry (:meth:`_distance_to`):
        # as far as a 25 % load step
        self.structure_penalty = 1.0
        # a point whose only own settings are one cylinder's (a leaking valve) is the rotated
        # copy of the same anomaly on the first cylinder in the firing order (_by_rotation)
        self.rotate_anomalies = True

    # ------------------------------------------------------------------ parameters
    @property
    def parameter_names(self) -> list[str]:
        return list(self.model.param_names)

    def expand(self, name: str) -> list[str]:
        """Parameter names a name stands for: itself, or every match of a ``*`` pattern
        (``unit*.cyl.soc``: the start of combustion of every cylinder)."""
        if "*" not in name:
            return [name]
        return [n for n in self.model.param_names if fnmatch.fnmatchcase(n, name)]

    @property
    def shared_parameter_names(self) -> list[str]:
        """``unit*.NAME`` for every parameter all cylinders have (one value for the engine)."""
        n = self.spec.cylinders
        unit_params = [k for k in self.model.param_names if k.startswith("unit")]
        names = dict.fromkeys(re.sub(r"^unit\d+\.", "unit*.", k) for k in unit_params)
        return [k for k in names if len(self.expand(k)) == n]

    def check_names(self, names) -> None:
        """Raise KeyError for unknown parameter names (or patterns matching none), listing close
        matches."""
        known = self.model._pindex
        for n in names:
            if n not in known and not ("*" in n and self.expand(n)):
                close = difflib.get_close_matches(n, list(known), n=5, cutoff=0.6)
                raise KeyError(
                    f"engine {self.spec.name!r} has no parameter {n!r}"
                    + (f"; close matches: {', '.join(close)}" if close else "")
                    + " (list them with `seatwin parameters "
                    + self.spec.name
                    + "`)"
                )

    def load_torque(self, load_pct: float) -> float:
        """Generator load torque [N m] at ``load_pct`` % of rated power and rated speed."""
        return load_pct / 100.0 * self.spec.rated_power / self.spec.omega

    def operating_parameters(
        self, load_pct: float, ambient_temperature: float | None = None, overrides=None
    ) -> dict:
        """Parameter values of an operating point (load, ambient temperature, overrides)."""
        values = {"crank.load_torque": self.load_torque(load_pct)}
        if ambient_temperature is not None:
            values["amb.T"] = float(ambient_temperature)
        self.check_names(list(overrides or {}))
        for k, v in (overrides or {}).items():
            for name in self.expand(k):
                values[name] = v
        self.check_names(values)
        return values

    # ------------------------------------------------------------------ steady state
    def _structure(self, load_pct, ambient_temperature, overrides) -> tuple[str, ...]:
        """The cylinders solved apart at these settings (those whose parameters differ from the
        representative's): the part of a periodic solution's ``key`` that fixes its solver."""
        return self._active(self.operating_parameters(load_pct, ambient_temperature, overrides))

    def _active(self, params: dict) -> tuple[str, ...]:
        """:meth:`_structure` of a parameter dictionary."""
        from seatwin.assembly.periodic import _active_copies

        m = self.model
        return _active_copies(m, self.symmetry, m.parameter_vector(params))

    def _distance_to(self, load_pct, ambient_temperature, overrides):
        """``dist(point)``: how far a solved point is from the new one: load [per 25 %], ambient
        [per 30 K], each differing override by |a - b| / ``change_scale[name]`` or, without a
        scale, by its relative change |a - b| / (|a| + |b|), and ``structure_penalty`` when the
        cylinder symmetry differs (the other solver structure cannot be warm-started)."""
        m = self.model
        active = self._structure(load_pct, ambient_temperature, overrides)
        new = {k: float(v) for k, v in (overrides or {}).items()}

        def dist(pt):
            d = (
                abs(pt.load_pct - load_pct) / 25
                + abs(pt.ambient_temperature - ambient_temperature) / 30
            )
            old = {k: float(v) for k, v in pt.overrides.items()}
            for k in set(old) | set(new):
                a = old.get(k, float(m.default_p[m._pindex[k]]) if k in m._pindex else 0.0)
                b = new.get(k, float(m.default_p[m._pindex[k]]) if k in m._pindex else 0.0)
                if a != b:
                    scale = self.change_scale.get(k, 0.0)
                    d += abs(a - b) / (scale if scale > 0 else abs(a) + abs(b))
            key = pt.solution.key
            return d + (0.0 if len(key) > 4 and key[4] == active else self.structure_penalty)

        return dist

    def _nearest(self, load_pct, ambient_temperature, overrides):
        """The solved point closest to the new one (:meth:`_distance_to`); before this engine
        has solved any, the closest point of another engine of the same model within
        ``borrow_distance`` (another grid level: its trajectory is resampled onto this grid, a
        warm start where the alternative is a cold transient)."""
        dist = self._distance_to(load_pct, ambient_temperature, overrides)
        if self._solved:
            return min(self._solved, key=dist)
        # only close points (within borrow_distance): Newton from a resampled cycle has no
        # tangent predictor, and from another load it cost more than a cold start (validation
        # at four loads: 23 s against 14 s)
        peers = [
            pt
            for e in list(_ENGINES)
            if e is not self and e.model is self.model and e.spec.period == self.spec.period
            for pt in e._solved
            if dist(pt) < self.borrow_distance
        ]
        return min(peers, key=dist) if peers else None

    def _same_solver(self, start: PeriodicSolution, structure) -> bool:
        """Whether ``start`` was solved on this engine's grid with the cylinder ``structure``
        (:meth:`_structure`) and symmetry, so that its factorisation applies."""
        key = start.key
        return (
            len(key) > 6
            and key[2] == self.n_intervals
            and key[3] == self.stages
            and key[4] == structure
            and key[6] == repr(self.symmetry)
        )

    def _with_factorisation(
        self, start: PeriodicSolution, dist, structure, distance: float = 0.0
    ) -> PeriodicSolution:
        """``start`` with a factorised cycle Jacobian for the tangent predictor and chord steps,
        when it has the new point's solver ``structure`` (:meth:`_structure`; otherwise it is
        only a trajectory guess and a factorisation would not be used).

        Old solutions lose their factorisation (memory, ``keep_factorisations``). Without one, a
        warm start is plain Newton from the old solution, which for a load change of 25 %
        diverges into parameter continuation (measured 42 s against 1.7 s with the predictor).
        A recent point of the same solver structure within ``borrow_distance`` of the new point
        lends its factorisation (chord steps converge with a nearby Jacobian; nothing to
        compute); otherwise ``start``'s own Jacobian is factorised again (one Jacobian and one
        LU: 0.25 s for the symmetric cycle, 0.6 s for an asymmetric one).

        A chord solution keeps the factorisation it was solved with, that of the point it
        started from, so along a chain of chord solutions a 50 % point may carry the Jacobian of
        100 %. For a step of ``distance`` (:meth:`_distance_to`) ``borrow_distance`` or more, such
        a ``start`` is factorised at its own solution first (H2's 50 -> 25 % step: 26
        factorisations with an inherited Jacobian, 3 with its own).
        """
        if start._solver is None or not self._same_solver(start, structure):
            return start
        if start._lu is not None:
            if not start.lu_exact and distance >= self.borrow_distance:
                start._solver.factorise(start)
            return start
        lenders = [
            pt.solution
            for pt in self._solved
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

    def _marched_guess(self, params, cycles) -> PeriodicSolution:
        """The last of ``cycles`` cycles marched from the consistent start values with the
        periodic grid's Radau steps (:class:`~seatwin.assembly.marching.RadauMarcher`), as a
        guess on the periodic solver's stage grid (crank angles brought back to the first
        cycle)."""
        from seatwin.assembly.marching import RadauMarcher

        m = self.model
        op = m.initialize(0.0, params)
        N, s = self.n_intervals, self.stages
        marcher = RadauMarcher(m, self.spec.period / N, s)
        # the step residual compiles in about 10 s and marches five times faster than the
        # virtual machine: worth waiting for on a machine whose cache does not have it yet
        marcher.R.wait(timeout=30.0)
        marcher.march(op.x, op.z, 0.0, cycles * N, op.p, op.u, keep_stages=True)
        t, X, Z = (a[-N * s :].copy() for a in marcher.stages)
        for name, v in self.shift.items():
            X[:, m.x_names.index(name)] -= (cycles - 1) * v
        return PeriodicSolution(m, self.spec.period, N, s, t - (cycles - 1) * self.spec.period,
                                X, Z, op.p, op.u, None)  # fmt: skip

    def _transient_guess(self, params, cycles=10):
        """End state of a transient run from the start values (the cold-start guess).

        The first cycles from the start values are violent (every cylinder starts from the same
        state), and IDAS occasionally fails on them at one tolerance and not at another; the
        settings are tried in turn and the error of the last is raised.
        """
        m = self.model
        T = self.spec.period
        try:
            return self._marched_guess(params, cycles)
        except (ConvergenceError, SolverError) as err:
            _log.info("marched cold start failed (%s); IDAS transient", err)
        last = None
        for rtol, per_cycle in ((1e-6, 8), (1e-4, 4), (1e-5, 6), (3e-4, 4), (1e-7, 8)):
            try:
                _, op = m.simulate(
                    np.linspace(0.0, cycles * T, cycles * per_cycle + 1),
                    params=params,
                    variables=["shaft.w"],
                    rtol=rtol,
                    atol=1e-6,
                    return_point=True,
                )
                return op
            except SolverError as err:
                last = err
        raise ConvergenceError(
            f"engine {self.spec.name!r}: no transient start could be computed for the periodic "
            f"solve ({last}); check the parameters or give a guess"
        ) from last

    def _pmax_fixed_point(self, solver, pmax_tol):
        """``fixed_point(W, p)`` for chord solves: crank.p_max <- the highest cylinder pressure of
        W when it moved by ``pmax_tol`` [Pa] or more (the friction law's input)."""
        i = self.model._pindex["crank.p_max"]
        names = [f"unit{k}.cyl.p" for k in range(1, self.spec.cylinders + 1)]

        def update(W, p):
            X, Z = solver.expand(W)
            cycle = PeriodicSolution(
                self.model, 0.0, 0, 0, solver.t, X, Z, p, self.model.default_u, W, _solver=solver
            )
            pmax = float(
                np.max(peak_values(solver.t, np.column_stack(cycle.columns(names)), solver.T))
            )
            if abs(pmax - p[i]) < pmax_tol:
                return p
            q = p.copy()
            q[i] = pmax
            return q

        return update

    def _solve(self, params, guess, fixed_point=None, chord=True, newton=True):
        return periodic_steady_state(
            self.model,
            self.spec.period,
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
            pin_phase=True,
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
            and self._same_solver(start, self._active(params))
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
            try:
                return self._continuation(params, start, chord=chord)
            except (ConvergenceError, SolverError) as err:
                errors.append(f"parameter continuation: {err}")
        try:
            op = self._transient_guess(params)
        except ConvergenceError as err:
            # the cold transient fails for these parameters: start from the parameter file's
            # own values at 75 % load (the published point, whose cold start is tested), then
            # continue in load and parameters
            errors.append(str(err))
            base = {"crank.load_torque": self.load_torque(75.0)}
            if start is not None or params == base:
                raise ConvergenceError(" | ".join(errors)) from err
            try:
                home = self._solve_robust(base, None, None, chord)
                return self._continuation(params, home, chord=chord)
            except (ConvergenceError, SolverError) as err2:
                errors.append(f"continuation from the file's parameters: {err2}")
                raise ConvergenceError(" | ".join(errors)) from err2
        for attempt in range(3):
            try:
                return self._solve(params, op)
            except (ConvergenceError, SolverError) as err:
                errors.append(f"after {10 * (attempt + 1)} transient cycles: {err}")
            if isinstance(op, PeriodicSolution):  # a marched guess: march longer
                try:
                    op = self._marched_guess(params, 10 * (attempt + 2))
                except (ConvergenceError, SolverError) as err:
                    errors.append(f"marched transient: {err}")
                    break
                continue
            T = self.spec.period
            try:
                _, op = self.model.simulate(
                    op.t + np.linspace(0.0, 8 * T, 33),
                    params=params,
                    variables=["shaft.w"],
                    initial=op,
                    rtol=1e-5,
                    atol=1e-6,
                    return_point=True,
                )
            except SolverError as err:
                errors.append(f"transient continuation: {err}")
                break
        raise ConvergenceError(" | ".join(errors))

    def steady(
        self,
        load_pct: float,
        ambient_temperature: float | None = None,
        overrides: dict | None = None,
        guess: EnginePoint | str | None = "nearest",
        pmax_tol: float = 0.2e5,
        max_pmax_iterations: int = 4,
        chord: bool = True,
    ) -> EnginePoint:
        """Periodic steady state at ``load_pct`` [%], ``ambient_temperature`` [K] (default: the
        parameter file's), ``overrides`` {parameter: SI value}.

        ``guess``: ``"nearest"`` (the closest point solved so far, else a short transient),
        an :class:`EnginePoint` (a one-cylinder anomaly is then solved on the first cylinder
        from it and rotated, as with ``"nearest"``), or ``"transient"``. ``chord``: warm starts
        may stop at the chord tolerance (scaled residual 1e-6, outputs within about 3e-5 of
        full convergence; see :func:`~seatwin.assembly.periodic.periodic_steady_state`); False
        converges every point fully (finite-difference checks). Raises
        :class:`~seatwin.assembly.errors.ConvergenceError` saying why a point did not converge.
        """
        t_start = time.perf_counter()
        overrides = dict(overrides or {})
        amb_T = (
            float(ambient_temperature)
            if ambient_temperature is not None
            else float(overrides.get("amb.T", self.model.default_p[self.model._pindex["amb.T"]]))
        )
        params = self.operating_parameters(load_pct, amb_T, overrides)
        if self.rotate_anomalies and (guess == "nearest" or isinstance(guess, EnginePoint)):
            # with a given guess, the first cylinder's point is solved from it (a start that
            # depends on the caller only: the dataset generator's reproducible warm starts)
            rotated = self._by_rotation(
                load_pct, amb_T, overrides, params, pmax_tol, max_pmax_iterations, chord, guess
            )
            if rotated is not None:
                rotated.seconds = time.perf_counter() - t_start
                return self._keep(rotated)
        if guess == "nearest":
            guess = self._nearest(load_pct, amb_T, overrides)
        start = guess.solution if isinstance(guess, EnginePoint) else None
        structure = self._active(params)
        if start is not None:
            dist = self._distance_to(load_pct, amb_T, overrides)
            start = self._with_factorisation(start, dist, structure, dist(guess))
        pmax = (
            guess.outputs["Pmax"] * 1e5
            if isinstance(guess, EnginePoint)
            else float(
                params.get("crank.p_max", self.model.default_p[self.model._pindex["crank.p_max"]])
            )
        )
        user_pmax = "crank.p_max" in overrides
        sol = None
        iterations = 0
        n_pmax = 0
        for n_pmax in range(1, max_pmax_iterations + 1):  # noqa: B007 (used after the loop)
            if not user_pmax:
                params["crank.p_max"] = pmax
            fixed_point = None
            if not user_pmax and start is not None and self._same_solver(start, structure):
                fixed_point = self._pmax_fixed_point(start._solver, pmax_tol)
            try:
                sol = self._solve_robust(params, start, fixed_point, chord)
            except ConvergenceError as err:
                raise ConvergenceError(
                    f"engine {self.spec.name!r} at {load_pct:g} % load, ambient {amb_T:g} K did "
                    f"not reach a periodic steady state: {err}",
                    partial=getattr(err, "partial", None),
                ) from err
            iterations += sol.iterations
            start = sol
            pmax = float(sol.p[self.model._pindex["crank.p_max"]])  # chord steps may update it
            new_pmax = float(np.max(self._pmax_cyl(sol))) * 1e5
            settled = user_pmax or abs(new_pmax - pmax) < pmax_tol
            pmax = new_pmax
            if settled:
                break
        outputs = self.outputs(sol)
        pt = EnginePoint(
            float(load_pct),
            amb_T,
            overrides,
            outputs,
            sol,
            iterations,
            time.perf_counter() - t_start,
            n_pmax,
        )
        return self._keep(pt)

    def _keep(self, pt: EnginePoint) -> EnginePoint:
        """Remember a solved point for warm starts (the 64 most recent)."""
        self._solved.append(pt)
        if len(self._solved) > 64:
            self._solved.pop(0)
        # memory: a factorised cycle Jacobian is 50-200 MB; only the most recent points keep
        # theirs (warm starts from older points use their solution without chord steps)
        for old in self._solved[: -self.keep_factorisations]:
            old.solution._lu = None
        return pt

    # ------------------------------------------------------------------ rotated anomalies
    @staticmethod
    def _cylinder(name: str) -> tuple[int, str] | None:
        """``(k, rest)`` for a name ``unit<k>.<rest>`` of a cylinder unit, else None."""
        found = re.fullmatch(r"unit(\d+)\.(.+)", name)
        return (int(found.group(1)), found.group(2)) if found else None

    def _rotated_name(self, name: str, m: int) -> str:
        """The name whose value ``name`` takes in a rotation by m firing positions: a cylinder's
        variable or parameter from the cylinder m positions before it in the firing order;
        anything else is its own."""
        cyl = self._cylinder(name)
        if cyl is None:
            return name
        order = self.spec.firing_order
        return f"unit{order[(order.index(cyl[0]) - m) % len(order)]}.{cyl[1]}"

    def _rotation(self, overrides: dict) -> tuple[int, dict] | None:
        """``(m, moved)`` when the overrides set parameters of one cylinder c other than the
        first in the firing order (and any shared ones): m is c's firing position, ``moved`` the
        overrides with c's parameters given to the first cylinder instead. None otherwise."""
        rep = self.spec.firing_order[0]
        expanded = {k: self.expand(k) for k in overrides}
        units = {c[0] for names in expanded.values() for n in names if (c := self._cylinder(n))}
        if len(units) != 1 or units == {rep}:
            return None
        m = self.spec.firing_order.index(units.pop())
        # the overrides of the cylinder at position m go to the cylinder m positions before it,
        # the first
        moved = {
            self._rotated_name(n, m): overrides[k] for k, names in expanded.items() for n in names
        }
        return m, moved

    def _rotation_maps(
        self, solver, m: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Index maps of a rotation by m firing positions (cached per solver): the cylinder at
        firing position q takes the values of the one at q - m of the rotated engine, m firing
        intervals earlier; shared variables are shifted in time only. Returns ``(point,
        variable, offset)`` gathers for the full (stage points x variables) arrays, and the
        gather of the residual rows (for the row scale)."""
        key = ("rotation_maps", id(solver), m)  # the solver lives in the same cache
        cache = self.model._cache
        if key in cache:
            return cache[key]
        names = self.model.x_names + self.model.z_names
        where = {v: i for i, v in enumerate(names)}
        var = np.array([where[self._rotated_name(v, m)] for v in names])
        n = self.spec.cylinders
        npts = solver.N * solver.s
        shift = m * (solver.N // n) * solver.s  # stage points of m firing intervals
        point = (np.arange(npts) - shift) % npts
        wraps = np.arange(npts) < shift
        grow = np.zeros(len(names))
        for v, inc in solver.shift_names.items():
            grow[where[v]] = inc
        offset = -np.outer(wraps, grow[var])  # a value from the previous period: one shift less
        owners = list(zip(solver._row_point.tolist(), solver._row_var.tolist(), strict=True))
        row_of = {o: r for r, o in enumerate(owners)}
        row_gather = np.array([row_of[int(point[pt]), int(var[v])] for pt, v in owners])
        cache[key] = (point, var, offset, row_gather)
        return cache[key]

    def _by_rotation(
        self, load_pct, amb_T, overrides, params, pmax_tol, max_pmax, chord, guess="nearest"
    ):
        """The point with one cylinder's own parameters (a leaking valve) as the rotated copy of
        the same anomaly on the first cylinder in the firing order.

        The cylinders are alike and fire at equal intervals into common manifolds, so an engine
        with the anomaly on the cylinder at firing position m is the engine with it on the
        first cylinder, with every cylinder relabelled m positions on and time shifted by m
        firing intervals (m (N / n) whole intervals of the grid). That point is solved (or
        reused), rotated, and checked: the rotated unknowns' scaled residual must not exceed the
        solved one's (1.5 times, or 1e-10), so it solves the discrete equations as well as the
        solved point. It differs from a direct solve only by the phase of the time grid against
        the crank angle, which the pinned crank angles of any guess set (two direct solves of
        one engine from different guesses: 1e-5 apart in TC speed, 1.4e-4 in Pmax; rotated
        against direct: 2.5e-6 and 3.5e-5). The outputs are evaluated on the rotated cycle
        (W8L50DF, 75 %, exhaust-valve leak on cylinder 3, 5 or 8: 0.07-0.25 s against 5.7-11 s
        from a transient, 2.4 s from the nearest point). None when the
        overrides are not of one cylinder, the engine's other parameters differ between
        cylinders, or the check fails (the caller then solves the point directly).
        """
        rot = self._rotation(overrides)
        if rot is None or self._active(params):  # only an engine without symmetric copies
            return None
        m, moved = rot
        mp = self.model
        p_vec = mp.parameter_vector(params)
        base = self.steady(
            load_pct,
            amb_T,
            moved,
            guess=guess,
            pmax_tol=pmax_tol,
            max_pmax_iterations=max_pmax,
            chord=chord,
        )
        sol_b = base.solution
        solver = sol_b._solver
        if sol_b.key[4] or sol_b.scale is None:  # the first cylinder's point: no copies either
            return None
        point, var, offset, row_gather = self._rotation_maps(solver, m)
        # the parameters must be the rotated ones too (a file with cylinder-to-cylinder
        # differences is not symmetric under rotation): compare by the same relabelling
        i_pmax = mp._pindex["crank.p_max"]
        if "crank.p_max" not in overrides:
            p_vec[i_pmax] = sol_b.p[i_pmax]
        if not np.array_equal(self._rotated_parameters(sol_b.p, m), p_vec):
            return None
        full = np.concatenate([sol_b.X, sol_b.Z], axis=1)[point][:, var] + offset
        nx = mp.n_states
        W = solver.guess_from_trajectory(full[:, :nx], full[:, nx:])
        solver.pin_values = solver.start_phase(W)
        r = solver.R(W, p_vec, sol_b.u)
        scale = sol_b.scale[row_gather]
        rel = float(np.max(np.abs(r) / scale)) if r.size else 0.0
        if not rel <= max(1.5 * sol_b.residual, 1e-10):
            _log.info("rotation by %d firing positions: residual %.3g, solved instead", m, rel)
            return None
        X, Z = solver.expand(W)
        sol = replace(
            sol_b,
            X=X,
            Z=Z,
            p=p_vec,
            W=W,
            iterations=0,
            residual=rel,
            _lu=None,
            lu_exact=False,
            scale=scale,
            pin_values=solver.pin_values.copy(),
            _computed=None,
        )
        return EnginePoint(
            float(load_pct),
            amb_T,
            dict(overrides),
            self.outputs(sol),
            sol,
            0,
            0.0,
            0,
            meta={"rotated_from": f"unit{self.spec.firing_order[0]}", "firing_positions": m},
        )

    def _rotated_parameters(self, p_base: np.ndarray, m: int) -> np.ndarray:
        """The parameter vector of the engine rotated by m firing positions from ``p_base``:
        each cylinder's parameters from the cylinder m positions before it in the firing order,
        its phase parameters (firing offset) its own."""
        key = ("rotated_parameter_index", m)
        mp = self.model
        if key not in mp._cache:
            phase = self.symmetry[0].phase_parameters
            idx = np.arange(len(mp.param_names))
            for i, name in enumerate(mp.param_names):
                cyl = self._cylinder(name)
                if cyl is not None and cyl[1] not in phase:
                    idx[i] = mp._pindex[self._rotated_name(name, m)]
            mp._cache[key] = idx
        return p_base[mp._cache[key]]

    def sweep(self, loads, ambient_temperature=None, overrides=None) -> list[EnginePoint]:
        """Steady states along ``loads`` (solved from the highest load down, warm-started)."""
        order = sorted(range(len(loads)), key=lambda i: -loads[i])
        points = [None] * len(loads)
        for i in order:
            points[i] = self.steady(loads[i], ambient_temperature, overrides)
        return points

    # ------------------------------------------------------------------ transient
    def start_point(self, point: EnginePoint):
        """The state at the start of a solved cycle as an OperatingPoint (a transient's start):
        the periodic solution's last stage values (t = T) with the crank angles brought back
        by one cycle."""
        from seatwin.assembly.solvers import OperatingPoint

        sol = point.solution
        x = sol.X[-1].copy()
        for name, v in self.shift.items():
            x[self.model.x_names.index(name)] -= v
        return OperatingPoint(self.model, 0.0, x, sol.Z[-1].copy(), sol.u, sol.p.copy(), "steady")

    def transient(
        self,
        load_steps: list[tuple[float, float]],
        duration: float,
        start_load: float | None = None,
        ambient_temperature: float | None = None,
        overrides: dict | None = None,
        output_step: float = 0.01,
        sensors: dict | None = None,
        limits: dict | None = None,
        seed: int = 0,
        rtol: float = 1e-7,
        method: str = "radau",
    ):
        """Load steps from the periodic steady state at ``start_load`` [%], with the governor and
        the waste-gate controller acting.

        ``method``: ``"radau"`` (default) marches the periodic solver's Radau IIA collocation
        step by step (:class:`~seatwin.assembly.marching.RadauMarcher`, the step of the cycle
        grid, 3 deg CA; load steps take effect at the first step boundary at or after their
        time, within 1 ms); the periodic steady state is a periodic orbit of this integrator.
        ``"idas"``: the variable-step DAE solver (``rtol``), which fails on some load steps
        (corrector convergence at the crank-angle events).

        ``load_steps``: [(time [s], load [%]), ...] in time order; ``duration`` [s]; output
        every ``output_step`` [s]. Returns a DataFrame (``time`` and every true signal of
        :data:`TRANSIENT_SIGNALS`, then the sensor signals ``<name>_meas``): each sensor is the
        first-order lag ``tau dx/dt = u - x`` (exact for piecewise-linear u between output
        samples) plus held Gaussian noise ``sigma w[k]`` with the noise sequence of
        :class:`~seatwin.components.sensors.Sensor` (``noise_table(seed, name)``), starting in
        equilibrium. ``sensors``: {signal: (tau [s], sigma [unit], hold [s])}, default
        :data:`SENSORS`. ``limits``: the safety monitor's {signal: (low, high)} on the true
        signals, default :data:`SAFETY_LIMITS`; a trip stops the run and raises
        :class:`~seatwin.assembly.errors.SolverError` with the rows so far in ``partial``.
        ``rtol``: IDAS relative tolerance (1e-7: at 1e-5 the corrector fails right after a
        load step of 5 % and more).
        """
        import pandas as pd
        from seatwin.components.sensors import SafetyMonitor

        steps = sorted((float(t), float(v)) for t, v in load_steps)
        if start_load is None:
            raise ValueError("transient: give start_load, the load [%] before the first step")
        if method not in ("radau", "idas"):
            raise ValueError(f"transient: method must be 'radau' or 'idas', not {method!r}")
        point = self.steady(start_load, ambient_temperature, overrides)
        op = self.start_point(point)
        names = list(TRANSIENT_SIGNALS)
        monitor = SafetyMonitor(SAFETY_LIMITS if limits is None else limits)
        if method == "radau":
            out = self._march(point, op, steps, duration, output_step, monitor, names,
                              ambient_temperature, overrides)  # fmt: skip
            return self._with_sensors(out, sensors, seed)
        bounds = [0.0] + [t for t, _ in steps if 0.0 < t < duration] + [float(duration)]
        loads = [start_load] + [v for t, v in steps if 0.0 < t < duration]
        frames = []
        for (t0, t1), load in zip(zip(bounds[:-1], bounds[1:], strict=True), loads, strict=True):
            n = max(int(round((t1 - t0) / output_step)), 1)
            grid = np.linspace(t0, t1, n + 1)
            params = self.operating_parameters(load, ambient_temperature, overrides)
            params["crank.p_max"] = float(point.solution.p[self.model._pindex["crank.p_max"]])
            try:
                df, op = self.model.simulate(
                    grid,
                    params=params,
                    variables=names,
                    initial=op,
                    rtol=rtol,
                    atol=1e-6,
                    monitor=monitor,
                    return_point=True,
                )
            except SolverError as err:
                done = pd.concat([*frames, err.partial]) if err.partial is not None else None
                raise SolverError(
                    f"engine {self.spec.name!r} transient stopped at load {load:g} %: {err}",
                    partial=done,
                ) from err
            df = df.reset_index() if "time" not in df.columns else df
            df["load_pct"] = load
            frames.append(df if not frames else df.iloc[1:])
        return self._with_sensors(pd.concat(frames, ignore_index=True), sensors, seed)

    @staticmethod
    def _with_sensors(out, sensors, seed):
        out["TC_RPM"] = out["shaft.w"] * 30.0 / math.pi
        out["speed_rpm"] = out["crank.w"] * 30.0 / math.pi
        for name, (tau, sigma, hold) in (SENSORS if sensors is None else sensors).items():
            out[f"{name}_meas"] = sensor_response(
                out["time"].to_numpy(), out[name].to_numpy(), tau, sigma, hold, seed, name
            )
        return out

    def _march(self, point, op, steps, duration, output_step, monitor, names, amb_T, overrides):
        """The Radau transient of :meth:`transient`: frame of ``names`` on the output grid."""
        import pandas as pd
        from seatwin.assembly.marching import RadauMarcher

        m = self.model
        h = self.spec.period / self.n_intervals
        marcher = RadauMarcher(m, h, self.stages)
        marcher.R.wait(timeout=30.0)  # see _marched_guess
        n_steps = int(math.ceil(duration / h - 1e-9))
        p_max = float(point.solution.p[m._pindex["crank.p_max"]])
        # parameter vector of each load segment, and the first step of each segment
        segs = [(0, point.solution.p.copy())]
        for t, load in steps:
            if 0.0 < t < duration:
                params = self.operating_parameters(load, amb_T, overrides)
                params["crank.p_max"] = p_max
                segs.append((int(math.ceil(t / h - 1e-9)), m.parameter_vector(params)))
        firsts = np.array([k for k, _ in segs])
        vectors = [v for _, v in segs]
        loads = [None] + [v for t, v in steps if 0.0 < t < duration]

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
            df["load_pct"] = [loads[j] if j else point.load_pct for j in seg]
            return df

        def watch(T, X, Z):
            return monitor(frame(T, X, Z))

        try:
            T, X, Z = marcher.march(op.x, op.z, 0.0, n_steps, params_at, op.u, on_chunk=watch)
        except ConvergenceError as err:
            partial = frame(*err.partial) if err.partial is not None else None
            raise SolverError(
                f"engine {self.spec.name!r} transient stopped: {err}", partial=partial
            ) from err
        full = frame(T, X, Z)
        # the output grid: linear interpolation between steps (the step is 1 ms; outputs 10 ms)
        grid = np.arange(0.0, duration + 0.5 * output_step, output_step)
        grid = grid[grid <= T[-1] + 1e-12]
        out = pd.DataFrame({"time": grid})
        for n in names:
            out[n] = np.interp(grid, T, full[n].to_numpy())
        out["load_pct"] = np.asarray(full["load_pct"])[np.searchsorted(T, grid - 1e-12)]
        return out

    # ------------------------------------------------------------------ outputs
    def _pmax_cyl(self, sol) -> np.ndarray:
        """Peak pressure of each cylinder [bar]: the vertex of the parabola through the highest
        stage point and its two neighbours (:func:`peak_of_samples`)."""
        P = np.column_stack(sol.columns(self._pressure_names))
        return peak_values(sol.t, P, sol.period) / 1e5

    @property
    def _pressure_names(self) -> list[str]:
        return [f"unit{k}.cyl.p" for k in range(1, self.spec.cylinders + 1)]

    @staticmethod
    def _exhaust_names(k: int) -> tuple[str, str]:
        return f"unit{k}.cyl.exhaust.m_flow", f"unit{k}.cyl.T"

    @property
    def fuel_names(self) -> list[str]:
        """The cylinders' fuel burning rates [kg/s]; their cycle means sum to the engine's fuel
        consumption."""
        return [f"unit{k}.cyl.fuel_burn_rate" for k in range(1, self.spec.cylinders + 1)]

    def outputs(self, sol: PeriodicSolution) -> dict:
        """The :data:`OUTPUTS` of a solved cycle (units as listed there).

        Fuel consumption (FOC, fuel per cycle) is the fuel the cylinders burn, the cycle mean of
        their burning rates m_f dx_b/dtheta omega. The injection system's flow n m_f omega /
        (4 pi) differs from it by the fuel rack's movement within the cycle (the governor acts
        on the crank-speed ripple, about +0.9 % at 75 % load): the cylinders read the rack
        continuously, there is no sample-and-hold of the injected mass.
        """
        n = self.spec.cylinders
        gas_names = [v for k in range(1, n + 1) for v in self._exhaust_names(k)]
        # every variable below in one evaluation (the solution keeps them)
        sol.columns([*CYCLE_MEANS, *self.fuel_names, *self._pressure_names, *gas_names])
        means = sol.means([*CYCLE_MEANS, *self.fuel_names])
        pcyl = self._pmax_cyl(sol)
        p = sol.p
        tau = float(p[self.model._pindex["crank.load_torque"]])
        power = tau * float(means["crank.w"])  # [W]
        mdot_f = float(sum(means[f] for f in self.fuel_names))
        fuel = mdot_f * sol.period / n  # [kg] per cylinder and cycle
        # exhaust temperature after each cylinder: the gas temperature averaged over what leaves
        # through the exhaust valve, int m_out T dt / int m_out dt (m_out = -m_flow of the port,
        # positive out of the cylinder; backflow excluded)
        gas = dict(zip(gas_names, sol.columns(gas_names), strict=True))
        w = sol.weights
        exh_cyl = []
        for k in range(1, n + 1):
            flow_name, temp_name = self._exhaust_names(k)
            out_flow = np.maximum(-gas[flow_name], 0.0)
            total = float(w @ out_flow)
            exh_cyl.append(float(w @ (out_flow * gas[temp_name]) / total) if total > 0 else np.nan)
        return {
            "TC_RPM": float(means["shaft.w"]) * 30.0 / math.pi,
            "Exh_T": float(means["exh.T"]),
            "Exh_T_after_turbine": float(means["turb.T_out"]),
            "Pmax": float(np.max(pcyl)),
            "Pmax_cyl": [float(v) for v in pcyl[:n]],
            "Exh_T_cyl": exh_cyl,
            "CA_P": float(means["rec.p"]) / 1e5,
            "CA_T": float(means["rec.T"]),
            "FOC": mdot_f * 3.6e9 / power if power > 0 else float("nan"),
            "air_mass_flow": float(means["comp.port_a.m_flow"]),
            "brake_power": power / 1e3,
            "fuel_per_cycle": float(fuel) * 1e3,
            "speed_rpm": float(means["crank.w"]) * 30.0 / math.pi,
        }

    def balances(self, point: EnginePoint) -> dict[str, float]:
        """Whole-engine mass and energy balances over the solved cycle [W, kg/s and -].

        Control volume: ambient air in, exhaust out (turbine and waste gate to their stacks);
        over a periodic cycle every volume, cylinder and shaft returns to its state, so

            mass:    m_air + sum_k m_fb,k = m_exhaust
            energy:  LHV sum_k m_fb,k + H_air = H_exhaust + P_brake + P_friction + Q_wall
                     + Q_cac + (P_turbine - P_compressor) + Q_manifolds

        with enthalpy flows H = mean(m_flow h) of the boundary streams (h of the medium, zero at
        its reference temperature), P_brake + P_friction = the pistons' work sum_k mean(p dV/dt),
        Q_wall the gas-to-wall heat of the cylinders (Woschni), Q_cac the charge-air cooler's
        heat, P_turbine - P_compressor the turbocharger's bearing losses. Cycle means by the
        collocation quadrature. Returns every term and the relative residuals
        ``mass_balance_error`` (of the exhaust flow) and ``energy_balance_error`` (of the fuel
        energy).
        """
        sol = point.solution
        n = self.spec.cylinders
        units = [f"unit{k}.cyl" for k in range(1, n + 1)]
        boundaries = ["amb.port", "stack_t.port", "stack_wg.port"]
        names = [*self.fuel_names, "crank.w", "cac.Q_flow", "comp.power", "turb.power"]
        names += ["rec.heat_port.Q_flow", "exh.heat_port.Q_flow", "crank.tau_friction"]
        names += [f"{u}.{v}" for u in units for v in ("Q_wall", "flange.tau")]
        for b in boundaries:
            names += [f"{b}.m_flow", f"{b}.h_outflow", f"inStream({b}.h_outflow)"]
        df = sol.values(names)
        w = sol.weights / sol.period

        def mean(a) -> float:
            return float(w @ np.asarray(a, float))

        def into(b):  # mass and enthalpy flow into boundary b (upwind enthalpy)
            mf = df[f"{b}.m_flow"].to_numpy()
            h = np.where(mf > 0, df[f"inStream({b}.h_outflow)"], df[f"{b}.h_outflow"])
            return mean(mf), mean(mf * h)

        m_in, h_in = into("amb.port")  # m_in < 0: air leaves the ambient into the engine
        m_out_t, h_out_t = into("stack_t.port")
        m_out_wg, h_out_wg = into("stack_wg.port")
        lhv = np.array(
            [float(sol.p[self.model._pindex[f"{u}.lower_heating_value"]]) for u in units]
        )
        burnt = np.array([mean(df[f]) for f in self.fuel_names])
        omega = df["crank.w"].to_numpy()
        terms = {
            "air_mass_flow": -m_in,
            "fuel_burn_rate": float(burnt.sum()),
            "exhaust_mass_flow": m_out_t + m_out_wg,
            "fuel_energy": float(lhv @ burnt),
            "air_enthalpy": -h_in,
            "exhaust_enthalpy": h_out_t + h_out_wg,
            "piston_work": sum(mean(-df[f"{u}.flange.tau"].to_numpy() * omega) for u in units),
            "brake_power": float(sol.p[self.model._pindex["crank.load_torque"]]) * mean(omega),
            "friction_power": mean(df["crank.tau_friction"].to_numpy() * omega),
            "wall_heat": sum(mean(df[f"{u}.Q_wall"]) for u in units),
            "charge_air_cooler_heat": mean(df["cac.Q_flow"]),
            "turbocharger_losses": -mean(df["turb.power"]) - mean(df["comp.power"]),
            "manifold_heat": -mean(df["rec.heat_port.Q_flow"]) - mean(df["exh.heat_port.Q_flow"]),
        }
        t = terms
        mass_res = t["air_mass_flow"] + t["fuel_burn_rate"] - t["exhaust_mass_flow"]
        energy_res = (
            t["fuel_energy"]
            + t["air_enthalpy"]
            - t["exhaust_enthalpy"]
            - t["piston_work"]
            - t["wall_heat"]
            - t["charge_air_cooler_heat"]
            - t["turbocharger_losses"]
            - t["manifold_heat"]
        )
        terms["mass_balance_error"] = mass_res / t["exhaust_mass_flow"]
        terms["energy_balance_error"] = energy_res / t["fuel_energy"]
        terms["crank_work_error"] = (t["piston_work"] - t["brake_power"] - t["friction_power"]) / t[
            "piston_work"
        ]
        return {k: float(v) for k, v in terms.items()}

    # ------------------------------------------------------------------ sensitivities
    def _output_jacobians(self, sol, names, pidx) -> tuple[np.ndarray, np.ndarray]:
        """d ``names`` / d (x, z) and d ``names`` / d p[``pidx``] at every stage point of ``sol``:
        arrays (ny, npts, nx + nz) and (ny, npts, len(pidx)).

        One mapped call through the function buffers, scattered from the nonzeros: the
        Jacobian in all 384 parameters converted to a dense array cost 0.46 s a call (4.8 M
        elements), that in the listed ones alone a few ms. Cached per parameter set (at most 8).
        """
        import casadi as ca
        from seatwin.assembly.compiled import Tiered

        m = self.model
        npts = len(sol.t)
        key = ("engine_output_jac", tuple(names), tuple(pidx), npts)
        cache = m._cache.setdefault("engine_output_jacs", {})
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
            fm = Tiered(base, lambda f: f.map(npts, "thread", 2))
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

    def sensitivity(self, point: EnginePoint, wrt: list[str]) -> dict[str, dict[str, float]]:
        """Exact derivatives d output / d parameter at a solved point, {output: {param: value}}.

        Implicit function theorem on the collocation equations (dW/dp = -R_W^-1 R_p, with the
        Newton factorisation) chained with the outputs' derivatives at every stage point:
        cycle means by the same quadrature as :meth:`outputs`, peak pressures at their stage
        point (the derivative of the discrete maximum). Units: output unit per parameter unit
        (SI). ``crank.p_max`` (the friction law's peak pressure) is held at its solved value.

        At a point solved with symmetric cylinders, a parameter of some cylinders only (a leak
        on cylinder 1) is differentiated on the full cycle (:meth:`PeriodicSolution.
        without_symmetry`: one more factorisation, about 0.4 s); a pattern over every cylinder
        (``unit*.cyl.soc``) moves them alike and keeps the symmetric cycle.
        """

        self.check_names(wrt)
        sol = point.solution
        if sol._solver.copy_prefixes and self._tells_cylinders_apart(wrt):
            sol = sol.without_symmetry()
        patterns = {w: self.expand(w) for w in wrt if "*" in w}
        if patterns:  # d/d(pattern) = sum of the derivatives by every matching parameter
            names = list(dict.fromkeys(n for w in wrt for n in self.expand(w)))
            d = self._sensitivity(sol, names)
            return {
                o: {w: sum(row[n] for n in self.expand(w)) for w in wrt} for o, row in d.items()
            }
        return self._sensitivity(sol, list(wrt))

    def _tells_cylinders_apart(self, wrt) -> bool:
        """Whether some name or pattern of ``wrt`` moves cylinder parameters other than on every
        cylinder alike (the derivative then needs the full cycle)."""
        for w in wrt:
            own = [c for x in self.expand(w) if (c := self._cylinder(x))]
            suffixes = {rest for _, rest in own}
            if own and len(own) != self.spec.cylinders * len(suffixes):
                return True
        return False

    def _sensitivity(self, sol: PeriodicSolution, wrt: list[str]) -> dict[str, dict[str, float]]:
        """:meth:`sensitivity` of the solution ``sol`` for parameter names (no patterns)."""
        m = self.model
        solver = sol._solver
        n = self.spec.cylinders
        mean_names = [*CYCLE_MEANS, *self.fuel_names]
        p_names = self._pressure_names
        names = mean_names + p_names
        nv, npts = m.n_states + m.n_unknowns, len(sol.t)
        pidx = [m._pindex[w] for w in wrt]
        Jv, Jp = self._output_jacobians(sol, names, pidx)
        dW = solver.sensitivity(sol, list(wrt))  # (n_w, n_wrt)
        dWext = np.vstack([dW, np.zeros((len(solver.dead), len(wrt)))])  # dead states: fixed
        idx = solver.idx.reshape(npts, nv)
        # dy[i]/dp for every output row and stage point
        dy = np.einsum("yiv,ivk->yik", Jv, dWext[idx]) + Jp  # (ny, npts, n_wrt)
        wts = sol.weights / sol.period
        dmean = {nm: wts @ dy[j] for j, nm in enumerate(mean_names)}
        vals = sol.values(names)
        means = {nm: float(wts @ vals[nm].to_numpy()) for nm in mean_names}
        P = vals[p_names].to_numpy()
        # the peak is the parabola vertex through three stage points (peak_of_samples): its
        # derivative is the Lagrange weights at the vertex times the points' derivatives
        peaks = [peak_of_samples(sol.t, P[:, c], sol.period) for c in range(n)]
        dPcyl = [
            sum(wj * dy[len(mean_names) + c, j] for j, wj in zip(idx, w, strict=True)) / 1e5
            for c, (_, idx, w) in enumerate(peaks)
        ]
        dPmax = dPcyl[int(np.argmax([pk[0] for pk in peaks]))]
        tau = float(sol.p[m._pindex["crank.load_torque"]])
        dtau = np.array([1.0 if w == "crank.load_torque" else 0.0 for w in wrt])
        mdot = sum(means[f] for f in self.fuel_names)
        dmdot = sum(dmean[f] for f in self.fuel_names)
        wbar = means["crank.w"]
        foc = mdot * 3.6e9 / (tau * wbar)
        dfoc = foc * (dmdot / mdot - dmean["crank.w"] / wbar - dtau / tau)
        rows = {
            "TC_RPM": dmean["shaft.w"] * 30.0 / math.pi,
            "Exh_T": dmean["exh.T"],
            "Exh_T_after_turbine": dmean["turb.T_out"],
            "Pmax": dPmax,
            "CA_P": dmean["rec.p"] / 1e5,
            "CA_T": dmean["rec.T"],
            "FOC": dfoc,
            "air_mass_flow": dmean["comp.port_a.m_flow"],
        }
        rows.update({f"Pmax_cyl{c + 1}": dPcyl[c] for c in range(n)})
        return {k: dict(zip(wrt, map(float, v), strict=True)) for k, v in rows.items()}
