"""Discovery on an in-line engine: its operating points are periodic steady states.

:class:`EngineEvaluator` has the interface of :class:`~seatwin.discovery.evaluate.
SteadyEvaluator` (``solve``, ``predict``, ``value``, ``model``) over
:class:`seatwin.models.engine_model.Engine`: a point is ``Engine.steady(load_pct,
ambient_temperature, overrides)`` (collocation over one cycle), its channels the engine's
outputs (array outputs numbered, :func:`seatwin.models.recordings.flatten_outputs`), its
sensitivities ``Engine.sensitivity`` (implicit function theorem on the collocation equations).
An edited engine (hypotheses inserted) is started from the unedited one's solved points
(``Engine(system=..., parent=...)``): its first point from the unedited engine's solution at
the same conditions, every later one from its own nearest solved point, or, with
:attr:`EngineEvaluator.starts` (an evaluator of a model holding every variable of this one: the
augmented model), a condition it has not solved from that evaluator's stored point there.

Solved points are remembered by their conditions and their whole parameter vector: a point
asked for again with the same values (a fit's Jacobian at the residual's point, a refit
starting where another did) is the stored one, and its sensitivities are computed once per
parameter (:meth:`EngineEvaluator.point`, :meth:`EngineEvaluator.sensitivities`).

The set-up (``[model] kind = "engine"``, ``folder``) names the conditions ``load_pct`` [%] and
``ambient_T`` [K] (``parameter = "@load_pct"`` and ``"amb.T"``); channels are engine outputs
(``variable`` = the output's name, e.g. ``TC_RPM``). A parameter or strength may be a ``*``
pattern (``unit*.disc_blowby_cyl.A``): ``Engine.steady`` sets every match to its value and
``Engine.sensitivity`` differentiates along the direction that moves them all alike.
"""

from __future__ import annotations

import copy
import logging
import time
from collections import OrderedDict

import numpy as np
import pandas as pd

from .hypotheses import is_sensor

_log = logging.getLogger("seatwin.discovery.engine")


class EngineEvaluator:
    """Engine operating points of the recorded conditions (see the module docstring).

    Counters: ``n_solves`` (engine steady solves), ``n_cached`` (points served from the
    store), ``n_sensitivities`` (sensitivity evaluations, each one factorisation at most)."""

    #: solved points kept (each holds its cycle, a few MB; the 9-12 conditions of a design
    #: times the few parameter sets a fit's step compares)
    keep_points = 48

    def __init__(
        self, system, setup, links=None, params=None, reference=None, parameter_file=None,
        shipped_points=False,
    ):  # fmt: skip
        from seatwin.models.engine_model import Engine

        self.system = system
        self.setup = setup
        self.links = dict(links or {})
        self.params = dict(params or {})
        self.reference = reference
        parent = reference.engine if reference is not None else None
        self.engine = Engine(
            setup.engine_folder, parameter_file=parameter_file, system=system, parent=parent
        )
        self.model = self.engine.model
        #: an evaluator of a model holding this one's elements (the augmented model): a
        #: condition this one has not solved starts from its stored point there, mapped by
        #: variable names (:meth:`OperatingPointService.mapped_guess`), instead of from another
        #: condition of this one
        self.starts = None
        #: ``{parameter: (parameter of the starts' model or None, value)}``: what a parameter of
        #: this model that the starts' model lacks stands for there (a closure coefficient: the
        #: constant term is the constant strength, the others 0), for
        #: :meth:`_continuation_start`
        self.start_map: dict = {}
        #: shipped solved points imported as warm starts (``shipped_points``)
        self.n_shipped = 0
        if shipped_points:
            # another parameter file or model: quietly a cold start, as without them
            self.n_shipped = self.engine.import_reference_points(warn_stale=False)
        self.n_solves = 0
        self.n_cached = 0
        self.n_sensitivities = 0
        self._ops: dict = {}
        # (conditions key, parameter vector bytes) -> (point, {parameter: {output: value}})
        self._points: OrderedDict = OrderedDict()
        # the same for the points at the evaluator's own parameters (where every fit of it
        # starts: the commissioning values), kept whatever the fits solve after them
        self._anchors: dict = {}
        # a fork's own solved points, its only warm starts (None: the engine's nearest)
        self._history: list | None = None

    def fork(self) -> EngineEvaluator:
        """An evaluator of the same engine and stored points whose solves start only from the
        points it solved itself (one fit's path, as an engine of its own would: another fit's
        points, at parameters far along another direction, are no start for it), a condition
        it has not solved from :attr:`starts`. Saves building the engine again."""
        other = copy.copy(self)
        other._ops = {}
        other._history = []
        return other

    def _load_ambient(self, row):
        load = amb = None
        for c in self.setup.conditions:
            if c.parameter == "@load_pct":
                load = float(row[c.name])
            elif c.parameter == "amb.T":
                amb = float(row[c.name])
        return load, amb

    def point_parameters(self, row: dict, params: dict) -> dict:
        p = {k: v for k, v in {**self.params, **params}.items() if not is_sensor(k)}
        for c in self.setup.conditions:
            if not c.parameter.startswith("@") and c.parameter != "amb.T":
                p[c.parameter] = float(row[c.name])
        for par, key in self.links.items():
            p[par] = self.setup.environment_value(key, row)
        return p

    def solve(self, key, row: dict, params: dict):
        """The engine's steady state at the conditions ``row`` with ``params``: the stored
        point when these conditions were solved with the same parameter vector, else a solve
        (see the module docstring for where it starts)."""
        return self.point(key, row, params)[0]

    def point(self, key, row: dict, params: dict):
        """``(point, store key)``: see :meth:`solve`."""
        load, amb = self._load_ambient(row)
        over = self.point_parameters(row, params)
        # the whole parameter vector: an override at its default value is the same point
        vec = self.model.parameter_vector(self.engine.operating_parameters(load, amb, over))
        store = (key, vec.tobytes())
        if store not in self._points and store in self._anchors:
            self._points[store] = self._anchors[store]
        if store in self._points:
            self._points.move_to_end(store)
            self.n_cached += 1
            pt = self._points[store][0]
            self._remember(key, pt)
            return pt, store
        guess = self._mapped_start(key, load, amb, over) if key not in self._ops else None
        if guess is not None:
            guess = self._continuation_start(guess, load, amb, over)
        if guess is None and self._history:
            # a fork: the nearest of its own points (the service's distance)
            service = self.engine.service
            params = self.engine.operating_parameters(load, amb, over)
            dist = service.distance_to(
                self.engine.settings(load, amb, over), service.structure(params)
            )
            guess = min(self._history, key=dist)
        if guess is None and self.reference is not None and not self.engine.service.points:
            # the unedited engine solved at this point first: the edited one starts from it
            # (later points start from this engine's own nearest solved point)
            self.reference.solve(key, row, {})
        t0 = time.perf_counter()
        pt = None
        if guess is not None:
            from seatwin.assembly.errors import ConvergenceError

            try:
                pt = self.engine.steady(load, amb, over, guess=guess)
            except ConvergenceError as err:
                _log.debug("start at %s failed (%s): the nearest solved point", key, err)
        if pt is None:
            pt = self.engine.steady(load, amb, over)
        _log.debug(
            "%s at %g %%, %g K: %.2f s, %d iterations, %s",
            f"{self.system.name}#{id(self) % 997}",
            load,
            amb,
            time.perf_counter() - t0,
            pt.iterations,
            pt.meta,
        )
        self._remember(key, pt)
        self.n_solves += 1
        self._points[store] = (pt, {})
        own = self.engine.operating_parameters(load, amb, self.point_parameters(row, {}))
        if np.array_equal(self.model.parameter_vector(own), vec):
            self._anchors[store] = self._points[store]  # the same entry: sensitivities too
        while len(self._points) > self.keep_points:
            self._points.popitem(last=False)
        return pt, store

    def _remember(self, key, pt) -> None:
        self._ops[key] = pt
        if self._history is not None:
            self._history.append(pt)
            del self._history[: -self.engine.service.keep_points]

    def _mapped_start(self, key, load, amb, over):
        """The start at conditions ``key`` from :attr:`starts`' stored points there (the
        nearest in its settings), mapped onto this model, with that point as ``source``
        (``(guess, source)``); None when it has none."""
        if self.starts is None:
            return None
        found = [pt for (k, _), (pt, _) in self.starts._points.items() if k == key]
        if not found:
            return None
        settings = self.engine.settings(load, amb, over)
        dist = self.starts.engine.service.distance_to(settings, ())
        source = min(found, key=dist)
        return self.engine.service.mapped_guess(source, settings), source

    def _continuation_start(self, mapped, load, amb, over):
        """The start of a solve at ``over`` from a mapped point ``(guess, source)``: this
        engine solved first at the source's own values of ``over``'s parameters (a strength at
        zero where the augmented point holds it so), where the mapped guess is already a
        solution (a Newton step or two), and that point returned: a solved point of this engine,
        from which the solve at ``over`` continues in the parameters with a tangent predictor and
        chord steps (a Newton solve from the mapped guess at a new strength took up to 18 s at
        25 % load). A parameter the source's model lacks takes the value :attr:`start_map`
        gives it (a closure's coefficients: the constant strength of the version the closure
        was regressed from, and zeros). The mapped guess itself when the values are the same,
        when the source's model lacks a parameter :attr:`start_map` does not name (which values
        make the guess a solution is not known) or when that solve fails."""
        guess, source = mapped

        def at_source_of(k):
            if k in self.start_map:
                name, value = self.start_map[k]
                return value if name is None else self.starts.value(name, source.overrides)
            return self.starts.value(k, source.overrides)

        try:
            at_source = {k: at_source_of(k) for k in over}
        except KeyError:
            return guess
        if all(np.isclose(at_source[k], v, rtol=1e-12, atol=0.0) for k, v in over.items()):
            return guess
        from seatwin.assembly.errors import ConvergenceError

        try:
            return self.engine.steady(load, amb, at_source, guess=guess)
        except ConvergenceError as err:
            _log.debug("mapped point not solved at its own parameters (%s): Newton from it", err)
            return guess

    def sensitivities(self, store, names) -> dict:
        """``{parameter: {output: d output / d parameter}}`` of the stored point ``store`` for
        ``names`` (physical parameters or patterns), each computed once per point."""
        pt, known = self._points[store]
        missing = [n for n in dict.fromkeys(names) if n not in known]
        if missing:
            S = self.engine.sensitivity(pt, missing)
            self.n_sensitivities += 1
            for n in missing:
                known[n] = {o: v[n] for o, v in S.items()}
        return known

    def _plausible(self, op) -> bool:  # the engine's solver checks its own convergence
        return True

    def predict(self, conditions: pd.DataFrame, channels, params=None, wrt=()):
        from seatwin.models.recordings import flatten_outputs

        params = dict(params or {})
        wrt = list(wrt)
        outs = [self.setup.channel(c).variable for c in channels]
        phys = [w for w in wrt if not is_sensor(w)]
        Y = np.empty((len(conditions), len(channels)))
        D = np.zeros((len(conditions), len(channels), len(wrt)))
        done: dict = {}
        for i, (_, row) in enumerate(conditions.iterrows()):
            key = tuple(round(float(row[c]), 9) for c in self.setup.condition_names)
            if key not in done:
                pt, store = self.point(key, row.to_dict(), params)
                flat = flatten_outputs(pt.outputs)
                y = np.array([flat[o] for o in outs])
                S = self.sensitivities(store, phys) if phys else {}
                done[key] = (y, S)
            y, S = done[key]
            Y[i] = y
            for j, w in enumerate(wrt):
                if not is_sensor(w):
                    D[i, :, j] = [S[w][o] for o in outs]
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
        """The named model variables at one point (``{name: value}``; names the engine does not
        have are left out): their averages over the solved cycle (the collocation
        quadrature), what a steady reading of a pulsating flow or temperature gives."""
        known = []
        for n in names:
            try:
                self.model.expr(n)
            except KeyError:
                continue
            known.append(n)
        # one evaluation of every variable the solution does not hold
        return self.solve(key, row, params).solution.means(known) if known else {}

    def value(self, name: str, params=None) -> float:
        """A parameter's current value; a ``*`` pattern (a strength shared by repeated units,
        every match set alike) gives its first match's."""
        if params and name in params:
            return float(params[name])
        if name in self.params:
            return float(self.params[name])
        if "*" in name:
            members = self.engine.expand(name)
            if not members:
                raise KeyError(f"engine {self.setup.name!r}: no parameter matches {name!r}")
            name = members[0]
        return float(self.model.default_p[self.model.parameter_index[name]])
