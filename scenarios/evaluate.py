"""Evaluating a scenario design on the engine: every sample a converged operating point of its
own inputs, started from an anchor point that is a function of the design only.

The batch runner (:func:`seatwin.studies.run_study`) hands chunks of design rows to
:class:`DatasetEvaluator` in any process and in any order, and a killed run is resumed by
evaluating the unfinished chunks again, maybe in another process. So that a resumed run writes
the same values as an uninterrupted one, bit for bit, a sample's start never depends on what
its process solved before:

- **anchors**: the operating points a sample may start from, keyed by (load, EV leak, IV leak,
  ambient level). Each is solved by a fixed recipe from its parent anchor (:meth:`Anchors.parent`):
  the healthy point at 75 % load from a cold start, the other loads from it (100, 50 from 75;
  25 from 50); a leaking engine's anchors from a *seed* point with a negligible exhaust leak on
  the first cylinder in the firing order (``SEED_LEAK`` = 1e-7 m: the cylinder solved apart,
  one or two Newton steps from the healthy cycle), then up a ladder of 0.1 mm leak steps
  (first the exhaust leak, then the intake leak), at the middle ambient level; the anchors at
  the other levels from the next level towards the middle one (steps of 2.5 K). Every anchor
  is given the factorised Jacobian at its own solution (:meth:`PeriodicSolver.factorise`), so
  what a child starts from depends only on the parent's solution. A process keeps the solutions
  of the most recent anchors (``keep_points``) and the factorisations of the most recent few
  (``keep_factorisations``), and solves or factorises an anchor again when needed (the same
  parent, the same matrix, the same fill-reducing ordering: ``periodic.ORDERING_CHOICE =
  "fill"``: the same bits). Each level has a factorisation of its own, not one shared by
  the five levels of a load and leak: with a shared one, chord steps from the outer levels
  contracted too slowly for about a quarter of the leak samples, which then factorised again
  (0.5-1 s each; ``benchmarks/bench_dataset_samples.py`` counts them, docs/scenarios.md);
- **a sample** is solved from the anchor of its load and leaks at the ambient level nearest to
  its ambient temperature (:data:`AMBIENT_LEVELS`), with the anchor's factorisation (tangent
  predictor and chord steps; :meth:`Engine.steady` with ``guess=anchor``). A leak on another
  cylinder is solved on the first cylinder of the firing order and its outputs relabelled
  (:meth:`DatasetEvaluator.solve`).

The leaks of a design row are on cylinder ``cylinder`` (``ev_leak_mm``, ``iv_leak_mm``
[mm] -> ``unit<cylinder>.ev.leak_lift``, ``unit<cylinder>.iv.leak_lift`` [m]); ``load_pct``
[%] and ``ambient_T`` [K] are the conditions. The outputs are the noise-free values of every
channel of the engine's recordings schema.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import re
import time
from collections import OrderedDict
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
from seatwin.assembly import periodic
from seatwin.assembly.errors import ConvergenceError, SolverError
from seatwin.models.engine_model import Engine, EnginePoint
from seatwin.models.engine_recordings import engine_recording_schema
from seatwin.models.recordings import flatten_outputs

from .design import AMBIENT, DESIGN_COLUMNS

#: ambient temperatures [K] of the anchors: every 2.5 K over the design range, so that a sample
#: starts from at most 1.25 K away
AMBIENT_LEVELS = tuple(np.linspace(AMBIENT[0], AMBIENT[1], 5).tolist())
#: the middle level, where the load and leak ladders are solved
AMBIENT_MID = AMBIENT_LEVELS[len(AMBIENT_LEVELS) // 2]
#: leak ladder step [mm]
LADDER_MM = 0.1
#: the seed of a leaking engine's anchors: a negligible exhaust-valve leak [m] on the first
#: cylinder (0.1 um: the cylinder is solved apart, its outputs are those of the healthy engine
#: within 1e-6)
SEED_LEAK = 1e-7
#: the parameters in which a sample differs from its anchor: the ambient temperature and the
#: friction law's peak pressure (a feedback of :meth:`Engine.steady`, started from the anchor's
#: cycle); the anchor keeps their tangents (:meth:`PeriodicSolution.cache_tangents`), so a
#: sample's tangent predictor is a matrix-vector product
FAMILY_PARAMETERS = ("amb.T", "crank.p_max")
#: the load chain of the healthy anchors: load -> parent load (None: a cold start)
LOAD_PARENT = {75.0: None, 100.0: 75.0, 50.0: 75.0, 25.0: 50.0}


def _round_mm(x: float) -> float:
    return round(float(x), 6)


def code_version() -> str:
    """seatwin's version and a hash of its Python sources (16 hex digits)."""
    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for folder in ("components", "assembly", "models", "scenarios"):
        for p in sorted((root / folder).rglob("*.py")):
            h.update(p.relative_to(root).as_posix().encode() + b"\0" + p.read_bytes() + b"\0")
    try:
        version = importlib.metadata.version("seatwin")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover
        version = "unknown"
    return f"{version}+{h.hexdigest()[:16]}"


def files_hash(folder: str | Path, parameter_file: str | Path | None = None) -> str:
    """Hash of the engine folder's files and the parameter file (16 hex digits)."""
    h = hashlib.sha256()
    files = sorted(p for p in Path(folder).iterdir() if p.is_file())
    if parameter_file is not None:
        files.append(Path(parameter_file))
    for p in files:
        h.update(p.name.encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()[:16]


class Anchors:
    """The anchor points of one engine (see the module docstring), solved on demand."""

    def __init__(self, engine: Engine, keep_factorisations: int = 8, keep_points: int = 48):
        self.engine = engine
        self.rep = engine.spec.firing_order[0]
        self.points: OrderedDict[tuple, EnginePoint] = OrderedDict()
        self.keep_points = keep_points
        self.factorised: OrderedDict[tuple, None] = OrderedDict()
        self.keep_factorisations = keep_factorisations
        self.solve_seconds = 0.0
        self.solved = 0
        #: anchors solved and their seconds (solve and factorisation) by kind: "middle" (the
        #: load and leak ladders at the middle ambient level), "level" (the other levels)
        self.by_kind = {"middle": [0, 0.0], "level": [0, 0.0]}

    @staticmethod
    def level(ambient_T: float) -> float:
        """The anchor level nearest to ``ambient_T`` (ties to the lower level)."""
        lv = np.asarray(AMBIENT_LEVELS)
        return float(lv[int(np.argmin(np.abs(lv - ambient_T) + 1e-9 * lv))])

    @staticmethod
    def key(load: float, ev_mm: float, iv_mm: float, ambient_T: float) -> tuple:
        """The key of the anchor a sample starts from."""
        healthy = ev_mm == 0 and iv_mm == 0
        kind = "healthy" if healthy else "leak"
        return (kind, float(load), _round_mm(ev_mm), _round_mm(iv_mm), Anchors.level(ambient_T))

    @staticmethod
    def parent(key: tuple) -> tuple | None:
        """The anchor ``key`` is solved from (None: a cold start)."""
        kind, load, ev, iv, T = key
        if T != AMBIENT_MID:  # the next level towards the middle (2.5 K steps)
            levels = list(AMBIENT_LEVELS)
            i, mid = levels.index(T), levels.index(AMBIENT_MID)
            return (kind, load, ev, iv, levels[i + 1 if i < mid else i - 1])
        if kind == "healthy":
            parent_load = LOAD_PARENT.get(load, 75.0)
            return None if parent_load is None else ("healthy", parent_load, 0.0, 0.0, T)
        if ev == 0 and iv == 0:  # the seed of the leak ladder
            return ("healthy", load, 0.0, 0.0, T)

        def below(x: float) -> float:
            k = int(np.ceil(x / LADDER_MM - 1e-9)) - 1
            return _round_mm(max(k, 0) * LADDER_MM)

        if iv > 0:
            return ("leak", load, ev, below(iv), T)
        return ("leak", load, below(ev), 0.0, T)

    def overrides(self, key: tuple) -> dict:
        kind, _, ev, iv, _ = key
        if kind == "healthy":
            return {}
        if ev == 0 and iv == 0:
            return {f"unit{self.rep}.ev.leak_lift": SEED_LEAK}
        return leak_overrides(self.rep, ev, iv)

    def get(self, key: tuple) -> EnginePoint:
        """The anchor ``key`` with the factorised Jacobian at its own solution."""
        kind, load, ev, iv, T = key
        cost = self.by_kind["middle" if T == AMBIENT_MID else "level"]
        pt = self.points.get(key)
        if pt is None:
            parent_key = self.parent(key)
            parent = None if parent_key is None else self.get(parent_key)
            t0 = time.perf_counter()
            solved = self.engine.steady(
                load,
                T,
                self.overrides(key),
                guess="transient" if parent is None else parent,
            )
            # a copy of the solution: the engine drops the factorisations of the points it
            # keeps for its own warm starts, this one keeps its own
            pt = replace(solved, solution=replace(solved.solution))
            self.points[key] = pt
            while len(self.points) > self.keep_points:  # memory; solved again when needed
                old, _ = self.points.popitem(last=False)
                self.factorised.pop(old, None)
            dt = time.perf_counter() - t0
            self.solve_seconds += dt
            self.solved += 1
            cost[0] += 1
            cost[1] += dt
        self.points.move_to_end(key)
        sol = pt.solution
        if not sol.lu_exact or not sol.factorised:
            t0 = time.perf_counter()
            sol.lu_exact = False  # a chord solution: the factors are its start's
            sol.factorise()
            dt = time.perf_counter() - t0
            self.solve_seconds += dt
            cost[1] += dt
        # the tangents of what differs between a sample and its anchor, once per factorisation
        sol.cache_tangents(FAMILY_PARAMETERS)
        self.factorised[key] = None
        self.factorised.move_to_end(key)
        while len(self.factorised) > self.keep_factorisations:
            old, _ = self.factorised.popitem(last=False)
            # memory (24-48 MB each); factorised again when needed
            if old in self.points:
                self.points[old].solution = self.points[old].solution.without_factorisation()
        return pt


def anchor_plan(design: pd.DataFrame) -> set[tuple]:
    """Every anchor a design needs (its samples' anchors and their parents), without solving:
    the number of anchor solves per process that evaluates all of it."""
    keys = {
        Anchors.key(load, ev, iv, T)
        for load, ev, iv, T in design[["load_pct", "ev_leak_mm", "iv_leak_mm", "ambient_T"]]
        .drop_duplicates()
        .itertuples(index=False)
    }
    todo, plan = list(keys), set()
    while todo:
        k = todo.pop()
        if k not in plan:
            plan.add(k)
            parent = Anchors.parent(k)
            if parent is not None:
                todo.append(parent)
    return plan


#: outputs with one value per cylinder (lists indexed by cylinder number - 1)
PER_CYLINDER = ("Pmax_cyl", "Exh_T_cyl")


def relabelled_outputs(outputs: dict, firing_order, m: int) -> dict:
    """The outputs of the engine rotated by m firing positions: the cylinder at firing
    position q takes the per-cylinder values of the one at q - m; cycle means (and the highest
    peak pressure) are unchanged."""
    n = len(firing_order)
    out = dict(outputs)
    for name in PER_CYLINDER:
        if name in outputs:
            base = list(outputs[name])
            moved = list(base)
            for q, cyl in enumerate(firing_order):
                moved[cyl - 1] = base[firing_order[(q - m) % n] - 1]
            out[name] = moved
    return out


def cylinders_alike(engine: Engine) -> bool:
    """Whether every cylinder has the same parameters (its phase apart): the condition under
    which a one-cylinder anomaly is the rotated copy of the same anomaly on another cylinder."""
    phase = set(engine.symmetry[0].phase_parameters)
    values: dict[str, list[float]] = {}
    for name, v in zip(engine.parameter_names, engine.model.default_p, strict=True):
        found = re.fullmatch(r"unit(\d+)\.(.+)", name)
        if found and found.group(2) not in phase:
            values.setdefault(found.group(2), []).append(float(v))
    return all(len(set(v)) == 1 for v in values.values())


def leak_overrides(cylinder: int, ev_mm: float, iv_mm: float) -> dict:
    """The engine parameters [m] of valve leaks [mm] on one cylinder (none when 0)."""
    out = {}
    if ev_mm > 0:
        out[f"unit{int(cylinder)}.ev.leak_lift"] = float(ev_mm) * 1e-3
    if iv_mm > 0:
        out[f"unit{int(cylinder)}.iv.leak_lift"] = float(iv_mm) * 1e-3
    return out


def row_overrides(row) -> dict:
    """The parameter overrides of a design row (labels -> model inputs)."""
    return leak_overrides(int(row["cylinder"]), float(row["ev_leak_mm"]), float(row["iv_leak_mm"]))


class DatasetEvaluator:
    """The batch runner's evaluator of scenario designs (noise-free channel values)."""

    kinds = ("steady",)

    def __init__(self, folder: str, parameter_file: str | None = None):
        # the same fill-reducing ordering in every process (see periodic.ORDERING_CHOICE)
        periodic.ORDERING_CHOICE = "fill"
        self.folder = Path(folder)
        self.engine = Engine(self.folder, parameter_file=parameter_file)
        self.schema = engine_recording_schema(self.folder)
        self.anchors = Anchors(self.engine)
        #: one-cylinder leaks are solved on the first cylinder and relabelled (:meth:`solve`)
        self.alike = cylinders_alike(self.engine)
        self.input_names = list(DESIGN_COLUMNS)
        self.required_inputs = list(DESIGN_COLUMNS)
        self.output_names = list(self.schema.channel_names)
        self.model_hash = f"{files_hash(self.folder, parameter_file)}-{code_version()}"
        #: wall time of each sample's own solve [s] (its anchor ready; benchmarks)
        self.sample_seconds: list[float] = []

    def solve(self, row) -> EnginePoint:
        """The operating point of one design row, from its anchor.

        A leak on a cylinder other than the first in the firing order is solved on the first
        one and relabelled (:func:`relabelled_outputs`) while the engine's cylinders are alike
        (:func:`cylinders_alike`): the engine with the leak on the cylinder at firing position
        m is the engine with it on the first, every cylinder m positions on and the cycle
        shifted by m firing intervals, so its cycle means are the same and its per-cylinder
        outputs are moved by m positions (docs/engine.md, the rotation of one-cylinder
        anomalies; this skips building and evaluating the rotated cycle). The point's
        ``solution`` is then the first cylinder's cycle and ``meta["relabelled_from"]`` says so.
        """
        load, T = float(row["load_pct"]), float(row["ambient_T"])
        ev, iv, cyl = float(row["ev_leak_mm"]), float(row["iv_leak_mm"]), int(row["cylinder"])
        anchor = self.anchors.get(self.anchors.key(load, ev, iv, T))
        order = self.engine.spec.firing_order
        relabel = (ev > 0 or iv > 0) and cyl != order[0] and self.alike
        t0 = time.perf_counter()
        if relabel:
            m = order.index(cyl)
            base = self.engine.steady(load, T, leak_overrides(order[0], ev, iv), guess=anchor)
            pt = replace(
                base,
                overrides=row_overrides(row),
                outputs=relabelled_outputs(base.outputs, order, m),
                meta={"relabelled_from": f"unit{order[0]}", "firing_positions": m},
            )
        else:
            pt = self.engine.steady(load, T, row_overrides(row), guess=anchor)
        self.sample_seconds.append(time.perf_counter() - t0)  # the sample's own solve
        return pt

    def evaluate_chunk(self, inputs: pd.DataFrame, kind: str, outputs, seeds) -> pd.DataFrame:
        outputs = list(outputs)
        values = np.full((len(inputs), len(outputs)), np.nan)
        status = ["converged"] * len(inputs)
        message = [""] * len(inputs)
        for k, (_, row) in enumerate(inputs.iterrows()):
            try:
                flat = flatten_outputs(self.solve(row).outputs)
                values[k] = [flat[o] for o in outputs]
                if not np.all(np.isfinite(values[k])):
                    bad = [o for o, v in zip(outputs, values[k], strict=True) if not np.isfinite(v)]
                    raise ConvergenceError(f"non-finite outputs {bad}")
            except (ConvergenceError, SolverError, ValueError, RuntimeError) as err:
                values[k] = np.nan
                status[k] = "failed"
                message[k] = f"{type(err).__name__}: {err}"
        out = pd.DataFrame(values, index=inputs.index, columns=outputs)
        out["status"] = status
        out["message"] = message
        return out


def dataset_evaluator(folder: str, parameter_file: str | None = None) -> DatasetEvaluator:
    """Study factory (``seatwin.scenarios.evaluate:dataset_evaluator``)."""
    return DatasetEvaluator(folder, parameter_file)
