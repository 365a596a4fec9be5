"""The registry of the built-in models, by name: the one table the command line, the batch
runner and the trust assessment read.

Each :class:`ModelEntry` says how to build the model's system (``builder``), how the batch
runner evaluates it (``evaluator``; default: :func:`seatwin.assembly.evaluation.model_evaluator`
over the system), and, where the model has them, its engine folder (in-line engines, solved with
:class:`seatwin.models.engine_model.Engine`) and its trust study file. A model is added with one
entry in :data:`MODELS` (or :func:`register` from Python).
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

from seatwin.assembly.evaluation import ModelSpec, resolve

__all__ = [
    "ENGINES",
    "MODELS",
    "ModelEntry",
    "build",
    "engine_folder",
    "entry",
    "model_spec",
    "register",
    "trust_model",
]

#: folder of the built-in models and their data files
HERE = Path(__file__).resolve().parent


@dataclass(frozen=True)
class ModelEntry:
    """One registered model.

    Attributes
    ----------
    name:
        Command-line name.
    description:
        One line for ``seatwin models``.
    builder:
        ``"package.module:callable"`` returning the unassembled System (with ``kwargs``), or
        None for a model that is only an evaluator (then ``evaluator`` is required).
    kwargs:
        Keyword arguments of the builder (JSON values).
    engine:
        Model folder of an in-line engine (parameters, layout, shop trial, case and study
        files), or None for a plain system.
    evaluator:
        ``(factory, kwargs)`` of the batch evaluator; None: the generic evaluator of the system.
    study:
        Trust study file of ``seatwin trust NAME``, or None.
    study_evaluator:
        ``(factory, kwargs)`` the trust assessment evaluates (default: ``evaluator``).
    """

    name: str
    description: str
    builder: str | None
    kwargs: Mapping = field(default_factory=dict)
    engine: Path | None = None
    evaluator: tuple[str, Mapping] | None = None
    study: Path | None = None
    study_evaluator: tuple[str, Mapping] | None = None

    def __post_init__(self):
        if self.builder is None and self.evaluator is None:
            raise ValueError(f"model {self.name!r}: give a builder or an evaluator")

    def spec(self, **overrides) -> ModelSpec:
        """The batch-runner model (overrides: builder keyword arguments of a plain system, or
        evaluator keyword arguments of one with its own evaluator)."""
        if self.evaluator is not None:
            factory, kwargs = self.evaluator
            return ModelSpec(factory, {**kwargs, **overrides})
        return ModelSpec(
            "seatwin.assembly.evaluation:model_evaluator",
            {"builder": self.builder, "builder_kwargs": {**self.kwargs, **overrides}},
        )

    def trust_spec(self) -> ModelSpec:
        """The model the trust assessment evaluates."""
        if self.study_evaluator is not None:
            factory, kwargs = self.study_evaluator
            return ModelSpec(factory, dict(kwargs))
        return self.spec()


_ENGINE_EVALUATOR = "seatwin.models.engine_study:engine_evaluator"

_MODELS: dict[str, ModelEntry] = {}


def register(model: ModelEntry, *, replace: bool = False) -> ModelEntry:
    """Add ``model`` to the registry (``replace``: over an entry of the same name)."""
    if not replace and model.name in _MODELS:
        raise ValueError(f"model {model.name!r} is already registered")
    _MODELS[model.name] = model
    return model


for _entry in (
    ModelEntry(
        "first",
        "Modelica.Mechanics.Rotational.Examples.First (index-3 drive train)",
        "seatwin.models.examples:build_first",
    ),
    ModelEntry(
        "two_masses",
        "Modelica.Thermal.HeatTransfer.Examples.TwoMasses",
        "seatwin.models.examples:build_two_masses",
    ),
    ModelEntry(
        "chain",
        "a source, n gas volumes and restrictions, a sink (the core's scaling model)",
        "seatwin.models.chain:build_chain",
        {"n": 10},
    ),
    ModelEntry(
        "w8l50df",
        "Wärtsilä 8L50DF generator engine (seed paper reference engine; most values estimated)",
        "seatwin.models.inline_engine:build_engine",
        {"spec": str(HERE / "w8l50df")},
        engine=HERE / "w8l50df",
        evaluator=(_ENGINE_EVALUATOR, {"folder": str(HERE / "w8l50df")}),
        study=HERE / "w8l50df" / "trust.toml",
        # the study assesses the calibrated engine; "calibrated" (not a path) keeps the step
        # files of `seatwin demo` and `seatwin trust w8l50df` shared
        study_evaluator=(_ENGINE_EVALUATOR, {"parameter_file": "calibrated"}),
    ),
    ModelEntry(
        "cooling_circuit",
        "jacket-water cooling circuit with a thermostatic PID",
        "seatwin.models.cooling_circuit:build_cooling_circuit",
        study=HERE / "cooling_circuit_trust.toml",
    ),
    ModelEntry(
        "air_line",
        "charge-air line: filter, plenum, cooler, receiver, outlet orifice (a small gas "
        "system, discrepancy discovery's development model)",
        "seatwin.models.air_line:build_air_line",
    ),
    ModelEntry(
        "central_cooling",
        "ship central cooling system: SW, LT and HT circuits, central cooler, thermostatic "
        "valves, loaded by the W8L50DF heat rejection",
        "seatwin.models.central_cooling:build_central_cooling",
        {"load": 100.0},
        study=HERE / "central_cooling_trust.toml",
    ),
    ModelEntry(
        "shaft_line",
        "ship shaft line: governed engine, clutch, gear, bearings, Wageningen B4-70 propeller",
        "seatwin.models.shaft_line:build_shaft_line",
        study=HERE / "shaft_line_trust.toml",
    ),
    ModelEntry(
        "pump_and_valve",
        "Modelica.Thermal.FluidHeatFlow.Examples.PumpAndValve (liquid library)",
        "seatwin.models.msl_liquid:build_pump_and_valve",
    ),
    ModelEntry(
        "three_tanks",
        "Modelica.Fluid.Examples.Tanks.ThreeTanks (liquid library)",
        "seatwin.models.msl_liquid:build_three_tanks",
    ),
):
    register(_entry)

#: name -> ModelEntry (read-only view of the registry)
MODELS: Mapping[str, ModelEntry] = MappingProxyType(_MODELS)


class _Engines(Mapping):
    """name -> model folder of the registered in-line engines (a view of :data:`MODELS`)."""

    def _table(self) -> dict[str, Path]:
        return {n: e.engine for n, e in _MODELS.items() if e.engine is not None}

    def __getitem__(self, name: str) -> Path:
        return self._table()[name]

    def __iter__(self):
        return iter(self._table())

    def __len__(self) -> int:
        return len(self._table())


#: name -> model folder of the in-line engines (solved with seatwin.models.Engine)
ENGINES: Mapping[str, Path] = _Engines()


def entry(name: str) -> ModelEntry:
    """The entry of ``name``; ``KeyError`` names the known models and close matches."""
    if name not in _MODELS:
        close = difflib.get_close_matches(name, list(_MODELS), n=3)
        raise KeyError(
            f"unknown model {name!r}; known models: {', '.join(sorted(_MODELS))}"
            + (f" (did you mean {', '.join(close)}?)" if close else "")
        )
    return _MODELS[name]


def build(name: str, **overrides):
    """The unassembled System of a registered model (edit it, then ``.build()``)."""
    e = entry(name)
    if e.builder is None:
        raise KeyError(f"model {name!r} is an evaluator only ({e.evaluator[0]}); it has no system")
    return resolve(e.builder)(**{**e.kwargs, **overrides})


def model_spec(name: str, **overrides) -> ModelSpec:
    """The :class:`~seatwin.assembly.evaluation.ModelSpec` evaluating the model in batch
    studies (engines: :func:`seatwin.models.engine_study.engine_evaluator`)."""
    return entry(name).spec(**overrides)


def engine_folder(name: str) -> Path:
    """Model folder of the in-line engine ``name``; ``KeyError`` lists the engines."""
    e = entry(name)
    if e.engine is None:
        raise KeyError(
            f"model {name!r} is not an engine; engines: {', '.join(sorted(ENGINES)) or 'none'}"
        )
    return e.engine


def trust_model(name: str) -> tuple[ModelSpec, Path | None]:
    """``(model, default study file or None)`` of the trust assessment of ``name``."""
    e = entry(name)
    return e.trust_spec(), e.study
