"""Simulate a (possibly edited) model at recorded conditions, with exact sensitivities.

:class:`SteadyEvaluator` builds a :class:`~seatwin.assembly.system.System` once and solves its
steady state at each recorded operating point (conditions set as parameters, see
:mod:`seatwin.discovery.setup`), warm-started from the last solution of the same point (that
solution itself when the parameters are the same).
Sensitivities ``d channel / d parameter`` come from the implicit function theorem
(:meth:`OperatingPoint.sensitivity`), exact to rounding. :meth:`SteadyEvaluator.measure`
gives values and sensitivities of any variable of the model (the candidate sensors of
:mod:`seatwin.discovery.sensors`).

The measurement model adds the sensor hypotheses on top of the physics::

    y_meas[c] = (1 + g_c) y[c] + b_c          (bias b_c [channel unit], gain g_c [-])

with ``g = b = 0`` unless a sensor hypothesis is adopted; their parameters are named
``sensor:bias:<channel>`` and ``sensor:gain:<channel>``. A parameter or strength may be a
``*`` pattern (a strength shared by repeated units): every match is set to its value, and its
sensitivity is the sum of the matches' (the direction that moves them all alike).
"""

from __future__ import annotations

import fnmatch

import numpy as np
import pandas as pd

from .hypotheses import is_sensor


class SteadyEvaluator:
    """Steady predictions of the recorded channels of ``system`` at recorded conditions.

    ``setup``: the :class:`~seatwin.discovery.setup.DiscoverySetup`; ``links``: parameters of
    inserted elements that follow the environment (``{parameter: "temperature"|"pressure"}``);
    ``params``: parameter values that differ from the system's defaults (a parameter file's,
    a refit's).
    """

    def __init__(self, system, setup, links=None, params=None, reference=None):
        self.system = system
        self.setup = setup
        self.links = dict(links or {})
        self.model = system.build()
        self.params = dict(params or {})
        self._ops: dict = {}
        self._rows: dict = {}
        self.n_solves = 0
        self.n_cached = 0
        # an evaluator of the unedited model: its solutions start this one's (by name)
        self.reference = reference
        names = set(self.model.param_names)
        for c in setup.conditions:
            if c.parameter not in names:
                raise KeyError(
                    f"{setup.source}: condition {c.name!r} sets {c.parameter!r}, which is not a "
                    f"parameter of {system.name!r}"
                )

    # ------------------------------------------------------------------ one point
    def expand(self, name: str) -> list[str]:
        """The parameters a name stands for: itself, or every match of a ``*`` pattern (a
        strength shared by repeated units); a pattern matching nothing is an error naming it."""
        if "*" not in name:
            return [name]
        found = [n for n in self.model.param_names if fnmatch.fnmatchcase(n, name)]
        if not found:
            raise KeyError(f"{self.system.name}: no parameter matches {name!r}")
        return found

    def point_parameters(self, row: dict, params: dict) -> dict:
        p = {}
        for k, v in {**self.params, **params}.items():
            if not is_sensor(k):
                p.update(dict.fromkeys(self.expand(k), v))
        for c in self.setup.conditions:
            p[c.parameter] = float(row[c.name])
        for par, key in self.links.items():
            p.update(dict.fromkeys(self.expand(par), self.setup.environment_value(key, row)))
        return p

    def solve(self, key, row: dict, params: dict):
        """The steady state at one point (``row``: its conditions), warm-started from this
        point's last solution, else from the nearest solved point; when Newton fails from
        there, by continuation: the conditions (and parameters) marched in steps from a solved
        point, or from the low end of every condition's range (solved from the start values)."""
        p = self.point_parameters(row, params)
        guess = self._ops.get(key)
        if guess is not None and np.array_equal(guess.p, self.model.parameter_vector(p)):
            # solved at these very parameters last time (a fit's Jacobian at the point of its
            # residuals): that solution
            self.n_cached += 1
            return guess
        if guess is None and self.reference is not None:
            guess = self._transfer(self.reference.solve(key, row, {}))
        if guess is None and self._ops:
            guess = self._nearest(row)
        op = None
        try:
            op = self.model.steady_state(p, guess=guess)
        except Exception:
            pass
        if op is None or not self._plausible(op):
            # Newton from that start failed or reached a root outside the channels' plausible
            # ranges (a second, unphysical solution): march from the nearest solved point of
            # this model, else from the low end of the conditions
            near = self._nearest(row) if self._ops else None
            op = self._continuation(p, near)
            if not self._plausible(op):
                raise ValueError(
                    f"{self.system.name}: the steady state at {dict(row)} has channels outside "
                    "their plausible ranges (an unphysical solution); check the parameters"
                )
        self._ops[key] = op
        self._rows[key] = dict(row)
        self.n_solves += 1
        return op

    def _plausible(self, op) -> bool:
        ch = self.setup.channels
        v = op.values([c.variable for c in ch]).to_numpy()
        return bool(
            np.all(np.isfinite(v))
            and all(c.plausible[0] <= x <= c.plausible[1] for c, x in zip(ch, v, strict=True))
        )

    def _transfer(self, op):
        """A start for this model from a solution of another (an edited model from the
        unedited one): variables of the same name take its values, new ones their starts."""
        from seatwin.assembly.solvers import OperatingPoint

        m = self.model
        x0, z0 = m.start_values()
        xs = dict(zip(op.model.x_names, op.x, strict=True))
        zs = dict(zip(op.model.z_names, op.z, strict=True))
        x = np.array([xs.get(n, v) for n, v in zip(m.x_names, x0, strict=True)])
        z = np.array([zs.get(n, v) for n, v in zip(m.z_names, z0, strict=True)])
        return OperatingPoint(m, op.t, x, z, m.input_vector(None), m.default_p.copy(), "guess")

    def _nearest(self, row):
        def dist(k):
            r = self._rows[k]
            return sum(
                ((float(r[c.name]) - float(row[c.name])) / (c.high - c.low)) ** 2
                for c in self.setup.conditions
            )

        return self._ops[min(self._rows, key=dist)]

    def _continuation(self, p: dict, guess, steps=(0.25, 0.5, 0.75, 1.0)):
        if guess is None:
            low = {c.name: c.low for c in self.setup.conditions}
            start = self.point_parameters(low, {})
            guess = self.model.steady_state(start)
        names = list(p)
        p0 = {n: float(guess.p[self.model.parameter_index[n]]) for n in names}
        op = guess
        for s in steps:
            op = self.model.steady_state({n: p0[n] + s * (p[n] - p0[n]) for n in names}, guess=op)
        return op

    # ------------------------------------------------------------------ many points
    def measure(self, conditions: pd.DataFrame, variables, wrt=(), params=None):
        """Any model ``variables`` (dotted names) at the conditions' points: the values
        (points x variables) and the sensitivities (points x variables x wrt) [variable unit /
        parameter unit], the physics only (no measurement model: a sensor strength in ``wrt``
        has zero sensitivity on a variable). Repeated recordings of one point are solved once."""
        params = dict(params or {})
        variables, wrt = list(variables), list(wrt)
        phys = [w for w in wrt if not is_sensor(w)]
        Y = np.empty((len(conditions), len(variables)))
        D = np.zeros((len(conditions), len(variables), len(wrt)))
        cols = [j for j, w in enumerate(wrt) if not is_sensor(w)]
        done: dict = {}
        for i, (_, row) in enumerate(conditions.iterrows()):
            key = tuple(round(float(row[c]), 9) for c in self.setup.condition_names)
            if key not in done:
                op = self.solve(key, row.to_dict(), params)
                y = op.values(variables).to_numpy()
                S = None
                if phys:
                    # a pattern moves all its matches alike: the sum of their columns
                    members = [self.expand(w) for w in phys]
                    flat = list(dict.fromkeys(n for m in members for n in m))
                    Sf = op.sensitivity(variables, flat).to_numpy()
                    col = {n: i for i, n in enumerate(flat)}
                    S = np.stack([Sf[:, [col[n] for n in m]].sum(axis=1) for m in members], 1)
                done[key] = (y, S)
            y, S = done[key]
            Y[i] = y
            if phys:
                D[i][:, cols] = S
        return Y, D

    def predict(self, conditions: pd.DataFrame, channels, params=None, wrt=()):
        """Predicted channels (a frame: the conditions' index x channels) and, with ``wrt``,
        the sensitivities as an array (points, channels, wrt) [channel unit / parameter unit].

        Sensor parameters in ``params`` / ``wrt`` act by the measurement model."""
        params = dict(params or {})
        wrt = list(wrt)
        variables = [self.setup.channel(c).variable for c in channels]
        Y, D = self.measure(conditions, variables, wrt, params)
        Yp = Y.copy()
        for k, ch in enumerate(channels):
            g = float(params.get(f"sensor:gain:{ch}", 0.0))
            b = float(params.get(f"sensor:bias:{ch}", 0.0))
            Yp[:, k] = (1.0 + g) * Y[:, k] + b
            D[:, k, :] *= 1.0 + g
            for j, w in enumerate(wrt):
                if w == f"sensor:bias:{ch}":
                    D[:, k, j] = 1.0
                elif w == f"sensor:gain:{ch}":
                    D[:, k, j] = Y[:, k]
        frame = pd.DataFrame(Yp, index=conditions.index, columns=list(channels))
        return (frame, D) if wrt else frame

    def state(self, key, row: dict, params: dict, names) -> dict:
        """The named model variables at one point (``{name: value}``; names the model does not
        have are left out): the steady state's values."""
        op = self.solve(key, row, params)
        out = {}
        for n in names:
            try:
                out[n] = float(op[n])
            except (KeyError, ValueError, IndexError, TypeError):
                continue
        return out

    def value(self, name: str, params=None) -> float:
        """A parameter's current value (set-up overrides, else the system's default)."""
        if params and name in params:
            return float(params[name])
        if name in self.params:
            return float(self.params[name])
        name = self.expand(name)[0]  # a pattern's matches are set alike
        return float(self.model.default_p[self.model.parameter_index[name]])


def evaluator(system, setup, links=None, params=None, reference=None, parameter_file=None,
              unedited=False):  # fmt: skip
    """The evaluator of the set-up's kind: :class:`SteadyEvaluator`, or for ``kind =
    "engine"`` :class:`seatwin.discovery.engine.EngineEvaluator`. ``unedited``: ``system`` is
    the set-up's model with ``parameter_file`` applied and nothing inserted (an engine then
    starts from the solved points shipped with that file, if any)."""
    if setup.kind == "engine":
        from .engine import EngineEvaluator

        return EngineEvaluator(
            system, setup, links, params, reference, parameter_file, shipped_points=unedited
        )
    return SteadyEvaluator(system, setup, links, params, reference)
