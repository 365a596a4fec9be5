"""The in-line engine as a :class:`~seatwin.diagnosis.model_based.FaultModel`.

The engine supplies what the generic diagnosis needs: predictions of the recording channels at
a load [% of rated power], an ambient temperature [K] and parameter changes (periodic steady
states, :meth:`seatwin.models.engine_model.Engine.steady`), their exact sensitivities
(:meth:`~seatwin.models.engine_model.Engine.sensitivity`; the per-cylinder exhaust
temperatures, brake power, fuel per cycle and crank speed have none, and the fit finds their
columns from its evaluations), the recording schema of the model folder and the fault
hypotheses:

- ``ev_leak`` / ``iv_leak`` on cylinder k: exhaust / intake valve leakage, the valve's residual
  lift ``unit<k>.ev.leak_lift`` / ``unit<k>.iv.leak_lift`` [m] grows by 1e-3 m per mm of
  severity (0 to ``max_leak_mm``);
- ``ev_iv_leak`` on cylinder k: both valves of one cylinder, two severity components
  (exhaust, intake) [mm].

How the points are solved (docs/diagnosis.md, Speed):

- **rotation**: while the cylinders are alike (:func:`~seatwin.scenarios.evaluate.
  cylinders_alike`), a leak on cylinder k is solved on the first cylinder of the firing order
  and its outputs relabelled by k's firing position
  (:func:`~seatwin.scenarios.evaluate.relabelled_outputs`), so the eight hypotheses of a
  failure mode share their solves, and the healthy point's sensitivities to the eight
  cylinders' leaks are those to the first cylinder's, relabelled (two directions instead of
  sixteen);
- **starts**: every solve starts, with a tangent predictor and chord steps, from a factorised
  point: a leak point solved before at the row's own load and ambient temperature, or the
  row's healthy cycle with the cylinders apart (its Jacobian, for the sensitivities, solved
  through the factors of the anchor's ladder seed), when
  its leaks are within :data:`OWN_MARGIN_MM` as near as the nearest ladder step's; otherwise
  the scenarios' anchor (:class:`~seatwin.scenarios.evaluate.Anchors`, solved on demand and
  kept across rows) at the anchor load nearest to the row's (:data:`ANCHOR_LOADS`), the middle
  ambient level and the 0.1 mm ladder steps nearest to the leaks (the healthy point: the
  healthy anchor). A row whose leak lies beyond the ladder solved so far at its anchor load
  solves the ladder steps up to it (0.8 s each at 75 %, 2-4 s for intake leaks at 50 %);
  the rows after it start a few hundredths of a mm from a factorised point;
- **fit starts**: a one-valve leak's nonlinear fit starts where the anchor's ladder fits the
  row best (:meth:`EngineFaultModel.nonlinear_start`), not at the linear estimate.
"""

from __future__ import annotations

import math
import re
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
from seatwin.models.engine_recordings import engine_recording_schema
from seatwin.models.recordings import flatten_outputs
from seatwin.scenarios.evaluate import (
    AMBIENT_MID,
    LADDER_MM,
    LOAD_PARENT,
    PER_CYLINDER,
    Anchors,
    cylinders_alike,
    relabelled_outputs,
)

from .model_based import FaultHypothesis

#: failure modes of the valves: fault id -> (parameter suffixes of ``unit<k>.``)
VALVE_FAULTS = {
    "ev_leak": ("ev.leak_lift",),
    "iv_leak": ("iv.leak_lift",),
    "ev_iv_leak": ("ev.leak_lift", "iv.leak_lift"),
}

#: loads [%] of the anchors a point starts from (the scenarios' load chain: 25, 50, 75, 100)
ANCHOR_LOADS = tuple(sorted(LOAD_PARENT))

#: a leak point solved before at a row's own load and ambient temperature is the start of a
#: new one when its leaks [mm] are no more than this farther from the new one's than the
#: nearest ladder step's: chord steps cover leak changes of a few hundredths of a mm (W8L50DF,
#: 75 %: 0.06-0.2 s), a change of 0.2 mm needs a new factorisation and 0.3 mm Newton (4-6 s),
#: while the load and temperature between an anchor and the row cost at most one factorisation
OWN_MARGIN_MM = 0.05

_UNIT = re.compile(r"unit(\d+)\.(.+)")


def _anchor_load(load: float) -> float:
    """The anchor load [%] nearest to ``load`` (ties to the lower one)."""
    return float(min(ANCHOR_LOADS, key=lambda a: (abs(a - load), a)))


class EngineFaultModel:
    """An :class:`~seatwin.models.engine_model.Engine` with its valve-leak hypotheses.

    ``engine``: a built engine (default: the reference engine of ``folder``); ``faults``: the
    failure modes of :data:`VALVE_FAULTS` to consider; ``max_leak_mm``: the largest leak lift
    a fit may return [mm]. Solved points are cached by conditions and changes (``cache``
    entries), so the healthy point and its sensitivities are computed once per row.
    ``anchors``: the :class:`~seatwin.scenarios.evaluate.Anchors` of ``engine`` to start from
    (default: new ones, solved on demand and kept: the first rows at an anchor load and
    ambient level solve them). ``rotate``: solve leaks on the first cylinder and relabel (the
    module docstring; default: when the cylinders are alike, the engine rotates anomalies and
    no declared output reads a cylinder's variables). The engine's ``change_scale`` of the
    leak parameters is set to the span of the severities (``max_leak_mm``), as a study sets
    it for its design columns.
    """

    location_name = "cylinder"
    severity_unit = "mm"

    def __init__(
        self,
        engine=None,
        folder: str | Path | None = None,
        faults: Sequence[str] = ("ev_leak", "iv_leak", "ev_iv_leak"),
        max_leak_mm: float = 2.0,
        cache: int = 64,
        anchors: Anchors | None = None,
        rotate: bool | None = None,
    ):
        from seatwin.models.engine_model import W8L50DF, Engine

        folder = Path(folder) if folder is not None else W8L50DF
        self.engine = engine if engine is not None else Engine(folder)
        self.schema = engine_recording_schema(folder)
        unknown = [f for f in faults if f not in VALVE_FAULTS]
        if unknown:
            raise ValueError(f"unknown failure mode(s) {unknown}; known: {list(VALVE_FAULTS)}")
        n = self.engine.spec.cylinders
        hyps = []
        for fault in faults:
            for k in range(1, n + 1):
                params = tuple(f"unit{k}.{s}" for s in VALVE_FAULTS[fault])
                hyps.append(
                    FaultHypothesis(
                        fault, k, params, (1e-3,) * len(params), (0.0, max_leak_mm), "mm"
                    )
                )
        self.hypotheses = hyps
        self.max_leak_mm = float(max_leak_mm)
        self._cache: OrderedDict = OrderedDict()
        self._cache_size = int(cache)
        m = self.engine.model
        where = {name: i for i, name in enumerate(m.param_names)}
        self._base = {p: float(m.default_p[where[p]]) for h in hyps for p in h.parameters}
        # a leak's change counts by the span of the severities (as a study's design columns),
        # not relative to its size: otherwise any change from a zero leak counts as large, and
        # a warm start from a chord solution refactorises it first (0.4-0.7 s)
        span = 1e-3 * self.max_leak_mm
        for p in self._base:
            self.engine.change_scale[p] = max(self.engine.change_scale.get(p, 0.0), span)
        if anchors is not None and anchors.engine is not self.engine:
            raise ValueError("EngineFaultModel: the anchors are of another engine")
        # a row touches a few anchors (its healthy one, a ladder step or two per fitted fault)
        # and the rows of a recording share them: more factorisations kept than a dataset's
        # (32 of at most 48 MB each; with 12 the ladders of a few loads pushed out the steps
        # the next rows started from, each refactorised in 0.4-0.8 s)
        self.anchors = anchors if anchors is not None else Anchors(self.engine, 32, 128)
        self.order = list(self.engine.spec.firing_order)
        self.rep = self.order[0]
        self._rep_leaks = (f"unit{self.rep}.ev.leak_lift", f"unit{self.rep}.iv.leak_lift")
        self.rotate = self._can_rotate() if rotate is None else bool(rotate)
        #: leak points solved on the first cylinder, (load, ambient, ev mm, iv mm, point), and
        #: the healthy cycles with the cylinders apart (factorised): starts at a row's own
        #: conditions
        self._starts: list[tuple[float, float, float, float, object]] = []
        self._full: OrderedDict = OrderedDict()

    def _can_rotate(self) -> bool:
        eng = self.engine
        if not eng.rotate_anomalies or not cylinders_alike(eng):
            return False
        unit_of = eng.service.unit_of
        for d in eng.declared_outputs.values():
            for v in (getattr(d, "variable", None), getattr(d, "weight", None)):
                if v and unit_of(v) is not None:
                    return False
        return True

    # ------------------------------------------------------------------ starts
    @staticmethod
    def _ladder(mm: float) -> float:
        """The leak ladder step nearest to ``mm`` (an anchor's leak, 6 decimals as its key)."""
        return round(max(int(round(mm / LADDER_MM)), 0) * LADDER_MM, 6)

    def _anchor_key(self, load: float, ev: float, iv: float) -> tuple:
        """The anchor a point at ``load`` [%] with leaks [mm] on the first cylinder starts
        from: the nearest anchor load, the middle ambient level (the tangent predictor takes
        the temperature; the other levels' anchors would save a few chord steps of the first
        solve of each row only) and the nearest ladder steps."""
        grid = _anchor_load(load)
        if ev == 0 and iv == 0:
            return ("healthy", grid, 0.0, 0.0, AMBIENT_MID)
        top = self._ladder(self.max_leak_mm)
        return ("leak", grid, min(self._ladder(ev), top), min(self._ladder(iv), top), AMBIENT_MID)

    def _start(self, load: float, ambient_T: float, ev: float, iv: float):
        """The factorised point a solve at these conditions and leaks [mm] on the first
        cylinder starts from (the module docstring): a leak point solved before at the same
        conditions, the row's healthy cycle with the cylinders apart, or the anchor."""
        key = self._anchor_key(load, ev, iv)
        if key[0] == "healthy":
            return self.anchors.get(key)
        limit = abs(ev - key[2]) + abs(iv - key[3]) + OWN_MARGIN_MM
        best, best_d = None, math.inf
        own = [*self._starts, *((*c, 0.0, 0.0, pt) for c, pt in self._full.items())]
        for L, T, e, i, pt in own:
            d = abs(ev - e) + abs(iv - i)
            if L == load and T == ambient_T and d <= limit and d < best_d:
                if pt.solution.factorised:
                    best, best_d = pt, d
        return best if best is not None else self.anchors.get(key)

    # ------------------------------------------------------------------ fit starts
    def nonlinear_start(self, h: FaultHypothesis, conditions, channels, r, sigma):
        """Start of the nonlinear fit of a leak of one valve: ``(severity [mm], scaled
        Jacobian)`` where the leak ladder of the row's anchor fits the residual best; None for
        the other hypotheses (or without the rotation).

        ``r = (y - y_healthy) / sigma`` is the row's scaled residual over ``channels``. Along
        the ladder ``s_j = j LADDER_MM`` of the anchor (the anchor load nearest to the row's,
        the middle ambient level, the leak on the first cylinder relabelled to h's), the
        response ``D_j = f_a(s_j) - f_a(0)`` gives ``chi2_j = |r - D_j / sigma|^2``; the walk
        stops one step past the first minimum (three steps at least). The parabola through the
        minimum and its neighbours gives the severity, the slope of D there the Jacobian. The
        signature (the tangent at zero) underrates the response of an intake leak by about
        half, so its linear estimate is twice the severity and its first evaluation would
        solve the ladder to there (2-4 s a step at 50 % load); the ladder start solves the
        steps to one past the severity, which the rows after it share.
        """
        if not self.rotate or h.n_components != 1 or h.fault not in ("ev_leak", "iv_leak"):
            return None
        grid = _anchor_load(float(conditions["load_pct"]))
        m = self.order.index(h.location)
        top = int(round(self._ladder(self.max_leak_mm) / LADDER_MM))

        def response(key) -> np.ndarray | None:
            pt = self.anchors.points.get(key)  # solved anchors: their outputs, no factorising
            pt = pt if pt is not None else self.anchors.get(key)
            out = flatten_outputs(relabelled_outputs(pt.outputs, self.order, m))
            if any(c not in out for c in channels):
                return None
            return np.array([out[c] for c in channels], float)

        base = response(("healthy", grid, 0.0, 0.0, AMBIENT_MID))
        if base is None:
            return None
        r = np.asarray(r, float)
        s_mm, D, chi2 = [0.0], [np.zeros(len(channels))], [float(r @ r)]
        for j in range(1, top + 1):
            mm = round(j * LADDER_MM, 6)
            ev, iv = (mm, 0.0) if h.fault == "ev_leak" else (0.0, mm)
            y = response(("leak", grid, ev, iv, AMBIENT_MID))
            if y is None:
                return None
            s_mm.append(mm)
            D.append(y - base)
            e = r - D[-1] / sigma
            chi2.append(float(e @ e))
            if j >= 2 and chi2[-1] > chi2[-2]:
                break
        if len(s_mm) < 3:
            return None
        k = int(np.argmin(chi2))
        k = min(max(k, 1), len(s_mm) - 2)  # the minimum and its two neighbours
        s3 = np.array(s_mm[k - 1 : k + 2])
        c = np.polyfit(s3, chi2[k - 1 : k + 2], 2)
        s0 = -c[1] / (2 * c[0]) if c[0] > 0 else s3[int(np.argmin(chi2[k - 1 : k + 2]))]
        lo, hi = h.bounds
        s0 = float(np.clip(s0, max(s3[0], lo), min(s3[-1], hi)))
        # slope of each channel's quadratic through the three ladder points, at s0
        q = np.polyfit(s3, np.vstack(D[k - 1 : k + 2]), 2)  # (3, channels)
        slope = 2 * q[0] * s0 + q[1]
        return np.array([s0]), (slope / sigma)[:, None]

    # ------------------------------------------------------------------ points
    def _on_first_cylinder(self, overrides: Mapping[str, float]):
        """``(m, moved)`` when the overrides are valve leaks of one cylinder k: k's firing
        position m and the same leaks on the first cylinder; None otherwise."""
        if not self.rotate or not overrides:
            return None
        cyls = set()
        rests = {}
        for p, v in overrides.items():
            found = _UNIT.fullmatch(p)
            if found is None or found.group(2) not in ("ev.leak_lift", "iv.leak_lift"):
                return None
            cyls.add(int(found.group(1)))
            rests[found.group(2)] = v
        if len(cyls) != 1:
            return None
        m = self.order.index(cyls.pop())
        return m, {f"unit{self.rep}.{r}": v for r, v in rests.items()}

    def _solve(self, load: float, ambient_T: float, overrides: dict):
        """The point at these conditions and overrides (absolute [SI]): from :meth:`_start`
        when the overrides are valve leaks of the first cylinder (or none), else from the
        engine's nearest solved point."""
        key = (
            round(load, 9),
            round(ambient_T, 9),
            tuple(sorted((p, round(v, 15)) for p, v in overrides.items())),
        )
        if key in self._cache:
            self._cache.move_to_end(key)
            return self._cache[key]
        names = self._rep_leaks
        ev = float(overrides.get(names[0], 0.0)) * 1e3
        iv = float(overrides.get(names[1], 0.0)) * 1e3
        anchored = all(p in names for p in overrides)
        guess = self._start(load, ambient_T, ev, iv) if anchored else "nearest"
        pt = self.engine.steady(load, ambient_T, overrides, guess=guess)
        self._cache[key] = pt
        if len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        if overrides and anchored:
            self._starts.append((load, ambient_T, ev, iv, pt))
            del self._starts[:-16]
        return pt

    def _overrides(self, changes: Mapping[str, float]) -> dict:
        return {p: self._base.get(p, 0.0) + float(v) for p, v in changes.items() if float(v) != 0.0}

    def _point(self, conditions: Mapping[str, float], changes: Mapping[str, float]):
        """The solved point of these conditions and changes, and the firing positions its
        outputs are to be moved by (0: the point itself)."""
        load, amb = float(conditions["load_pct"]), float(conditions["ambient_T"])
        overrides = self._overrides(changes)
        rot = self._on_first_cylinder(overrides)
        if rot is not None:
            m, moved = rot
            return self._solve(load, amb, moved), m
        return self._solve(load, amb, overrides), 0

    def predict(self, conditions: Mapping[str, float], changes: Mapping[str, float]) -> dict:
        """The recording channels at these conditions and parameter changes [SI]."""
        pt, m = self._point(conditions, changes)
        out = pt.outputs if m == 0 else relabelled_outputs(pt.outputs, self.order, m)
        return flatten_outputs(out)

    # ------------------------------------------------------------------ sensitivities
    def _healthy_full(self, load: float, ambient_T: float):
        """The healthy point at these conditions as a cycle with the cylinders apart, with
        its own Jacobian (the sensitivities to one cylinder's parameters need it; kept for the
        next two rows as a start for small leaks), solved through the factors of the anchor's
        leak-ladder seed (:meth:`~seatwin.assembly.periodic.PeriodicSolution.factorise_near`)."""
        key = (load, ambient_T)
        if key in self._full:
            self._full.move_to_end(key)
            return self._full[key]
        pt = self._solve(load, ambient_T, {})
        sol = pt.solution.without_symmetry()
        # the Jacobian solved through the factors of the leak ladder's seed at the anchor
        # (the same equations, the cylinders apart, a leak of 1e-7 m): iterative refinement
        # instead of a factorisation of its own, 0.1-0.2 s less per row (docs/diagnosis.md,
        # Speed)
        seed = self.anchors.get(("leak", _anchor_load(load), 0.0, 0.0, AMBIENT_MID)).solution
        if seed.key == sol.key:
            sol.factorise_near(seed)
        else:
            sol.factorise()
        full = replace(pt, solution=sol, meta={"cylinders_apart": True})
        self._full[key] = full
        while len(self._full) > 2:  # memory: 24-48 MB of factors each
            self._full.popitem(last=False)
        return full

    def sensitivity(
        self,
        conditions: Mapping[str, float],
        changes: Mapping[str, float],
        parameters: Sequence[str],
    ) -> dict:
        """Exact d channel / d parameter there (the channels the engine differentiates);
        kept with the point (one full-cycle factorisation per point and parameter set). At
        the healthy point with the cylinders alike, a cylinder's valve leaks are the first
        cylinder's, relabelled by its firing position."""
        parameters = list(parameters)
        overrides = self._overrides(changes)
        if overrides or not self.rotate:
            rot = self._on_first_cylinder(overrides)
            if rot is not None and rot[0] != 0:
                # the point itself, not the first cylinder's (whose derivatives by another
                # cylinder's parameters are not the relabelled ones)
                pt = self.engine.steady(
                    float(conditions["load_pct"]), float(conditions["ambient_T"]), overrides
                )
            else:
                pt, _ = self._point(conditions, changes)
            return self._cached_sensitivity(pt, parameters)
        full = self._healthy_full(float(conditions["load_pct"]), float(conditions["ambient_T"]))
        moved: dict[str, tuple[str, int]] = {}  # parameter -> (first cylinder's, positions)
        for p in parameters:
            found = _UNIT.fullmatch(p)
            if found and found.group(2) in ("ev.leak_lift", "iv.leak_lift"):
                k = int(found.group(1))
                moved[p] = (f"unit{self.rep}.{found.group(2)}", self.order.index(k))
            else:
                moved[p] = (p, 0)
        wrt = list(dict.fromkeys(q for q, _ in moved.values()))
        base = self._cached_sensitivity(full, wrt)
        # the highest peak pressure is a kink where the cylinders are alike: its derivative
        # is that of the cylinder with the highest peak (as Engine.sensitivity takes it)
        top = int(np.argmax(full.outputs["Pmax_cyl"])) + 1 if "Pmax_cyl" in full.outputs else None
        out: dict[str, dict[str, float]] = {}
        for p, (q, m) in moved.items():
            column = {c: row[q] for c, row in base.items()}
            if m:
                column = flatten_outputs(relabelled_outputs(_nested(column), self.order, m))
                if top is not None and "Pmax" in column:
                    column["Pmax"] = column[f"Pmax_cyl{top}"]
            for c, v in column.items():
                out.setdefault(c, {})[p] = float(v)
        return out

    def _cached_sensitivity(self, pt, parameters: list[str]) -> dict:
        key = tuple(parameters)
        cache = pt.meta.setdefault("diagnosis_sensitivity", {})
        if key not in cache:
            cache[key] = self.engine.sensitivity(pt, list(parameters))
        return cache[key]


def _nested(flat: Mapping[str, float]) -> dict:
    """Flat channel values with the per-cylinder ones (``Pmax_cyl1`` ...) gathered into lists
    (``Pmax_cyl``), as the engine's outputs (what :func:`relabelled_outputs` moves)."""
    out = dict(flat)
    for name in PER_CYLINDER:
        tail = {c: c[len(name) :] for c in flat if c.startswith(name)}
        ks = sorted((int(t), c) for c, t in tail.items() if t.isdigit())
        if ks and [k for k, _ in ks] == list(range(1, len(ks) + 1)):
            out[name] = [flat[c] for _, c in ks]
            for _, c in ks:
                del out[c]
    return out
