"""The rotation of one-unit anomalies: a periodic model with evenly spaced alike units (the
cylinders of an engine) with an anomaly on one unit is the model with it on the representative,
relabelled and shifted in time (part of :class:`~seatwin.assembly.operating_points.
OperatingPointService`, kept apart for size)."""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import replace

import numpy as np

from .periodic import strip_prefix

_log = logging.getLogger("seatwin.operating_points")


class UnitRotation:
    """The ring of units of the first symmetry group and the rotation of one-unit anomalies.
    A mixin of :class:`~seatwin.assembly.operating_points.OperatingPointService` (uses its
    ``model``, ``symmetry``, ``period``, ``feedback``, ``structure``, ``solve`` and
    ``point_class``)."""

    def ring(self) -> list[str]:
        """The prefixes of the first symmetry group in the order of their time shifts: the
        representative, then its copies by increasing shift (an engine's firing order)."""
        if not self.symmetry:
            return []
        sym = self.symmetry[0]
        order = sorted(sym.copies, key=lambda c: sym.copies[c] % self.period)
        return [sym.representative, *order]

    def unit_of(self, name: str) -> tuple[str, str] | None:
        """``(prefix, rest)`` for a parameter or variable of a unit of the ring, else None."""
        for prefix in self.ring():
            rest = strip_prefix(name, prefix)
            if rest is not None and name.startswith(f"{prefix}."):
                return prefix, rest
        return None

    def rotated_name(self, name: str, m: int) -> str:
        """The name whose value ``name`` takes in a rotation by m positions of the ring: a
        unit's variable or parameter from the unit m positions before it; anything else is its
        own."""
        unit = self.unit_of(name)
        if unit is None:
            return name
        ring = self.ring()
        return f"{ring[(ring.index(unit[0]) - m) % len(ring)]}.{unit[1]}"

    def rotation(self, params: Mapping[str, float]) -> tuple[int, dict] | None:
        """``(m, moved)`` when ``params`` set parameters of one unit c of the ring other than
        the representative (and any shared ones): m is c's position, ``moved`` the parameters
        with c's given to the representative instead. None otherwise."""
        ring = self.ring()
        if not ring:
            return None
        units = {u[0] for n in params if (u := self.unit_of(n))}
        if len(units) != 1 or units == {ring[0]}:
            return None
        m = ring.index(units.pop())
        return m, {self.rotated_name(n, m): v for n, v in params.items()}

    def rotation_maps(self, solver, m: int):
        """Index maps of a rotation by m ring positions (cached per solver): the unit at ring
        position q takes the values of the one at q - m of the rotated solution, m intervals of
        the ring earlier; shared variables are shifted in time only. Returns ``(point,
        variable, offset, row_gather)``: gathers for the full (stage points x variables)
        arrays, the additive offsets of shifted states, and the gather of the residual rows."""
        key = ("rotation_maps", id(solver), m)  # the solver lives in the same cache
        cache = self.model._cache
        if key in cache:
            return cache[key]
        names = self.model.x_names + self.model.z_names
        where = {v: i for i, v in enumerate(names)}
        var = np.array([where[self.rotated_name(v, m)] for v in names])
        n = len(self.ring())
        npts = solver.N * solver.s
        shift = m * (solver.N // n) * solver.s  # stage points of m ring intervals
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

    def rotated_parameters(self, p_base: np.ndarray, m: int) -> np.ndarray:
        """The parameter vector rotated by m ring positions from ``p_base``: each unit's
        parameters from the unit m positions before it, its phase parameters its own."""
        key = ("rotated_parameter_index", tuple(self.ring()), m)
        mp = self.model
        if key not in mp._cache:
            phase = self.symmetry[0].phase_parameters
            idx = np.arange(len(mp.param_names))
            for i, name in enumerate(mp.param_names):
                unit = self.unit_of(name)
                if unit is not None and unit[1] not in phase:
                    idx[i] = mp.parameter_index[self.rotated_name(name, m)]
            mp._cache[key] = idx
        return p_base[mp._cache[key]]

    def rotated(self, params, settings, chord=True, feedback=None, max_feedback=4, label=None):
        """The point whose only own parameters are one unit's (a leaking valve on one
        cylinder) as the rotated copy of the same anomaly on the representative.

        The units are alike and spaced evenly in time, coupled alike to the rest, so the model
        with the anomaly on the unit at ring position m is the one with it on the
        representative, every unit relabelled m positions on and time shifted by m ring
        intervals (whole intervals of the grid). That point is solved (or reused), rotated,
        and checked: the rotated unknowns' scaled residual must not exceed the solved one's
        (1.5 times, or 1e-10). It differs from a direct solve only by the phase of the time
        grid against the shifted states, which the pinned phase of any guess sets. None when
        the parameters are not of one unit, the model's other parameters differ between units,
        or the check fails (the caller then solves the point directly).
        """
        rot = self.rotation(params)
        if rot is None or self.structure(params):  # only a solve without symmetric copies
            return None
        m, moved = rot
        mp = self.model
        p_vec = mp.parameter_vector(params)
        fb = self.feedback if feedback is None else feedback
        base = self.solve(
            moved,
            {self.rotated_name(k, m): v for k, v in settings.items()},
            chord=chord,
            feedback=fb,
            max_feedback_iterations=max_feedback,
            label=label,
        )
        sol_b = base.solution
        solver = sol_b._solver
        if sol_b.key[4] or sol_b.scale is None:  # the representative's point: no copies either
            return None
        point, var, offset, row_gather = self.rotation_maps(solver, m)
        # the parameters must be the rotated ones too (cylinder-to-cylinder differences are not
        # symmetric under rotation): compare by the same relabelling
        for f in fb:
            if f.name not in params:
                i = mp.parameter_index[f.name]
                p_vec[i] = sol_b.p[i]
        if not np.array_equal(self.rotated_parameters(sol_b.p, m), p_vec):
            return None
        full = np.concatenate([sol_b.X, sol_b.Z], axis=1)[point][:, var] + offset
        nx = mp.n_states
        W = solver.guess_from_trajectory(full[:, :nx], full[:, nx:])
        solver.pin_values = solver.start_phase(W)
        r = solver.R(W, p_vec, sol_b.u)
        scale = sol_b.scale[row_gather]
        rel = float(np.max(np.abs(r) / scale)) if r.size else 0.0
        if not rel <= max(1.5 * sol_b.residual, 1e-10):
            _log.info("rotation by %d positions: residual %.3g, solved instead", m, rel)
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
        out = dict(params)
        out.update({f.name: float(p_vec[mp.parameter_index[f.name]]) for f in fb})
        return self.point_class(out, dict(settings), sol, 0, 0.0, 0,
                             {"rotated_from": self.ring()[0], "firing_positions": m})  # fmt: skip
