"""Which model a trust assessment evaluates: from a study file, the command line or Python.

A study file never makes anything importable (loading a file must not run code from
it).  Its ``[model]`` table names a model by ``name``:

1. a model of the registry :data:`seatwin.models.registry.MODELS`, evaluated as its trust
   assessment evaluates it (the reference engine's evaluator; an assembled ``System`` through
   :func:`seatwin.assembly.evaluation.model_evaluator`);
2. an installed entry point of the group ``seatwin.models`` (``pip install`` of a package
   whose ``pyproject.toml`` has ``[project.entry-points."seatwin.models"] my_model =
   "my_pkg.models:build"``): the callable returns a ``System``, a built model or an evaluator
   of the batch runner.

``factory`` is accepted from a file only for the evaluator factories seatwin ships
(:data:`FILE_FACTORIES`; the model evaluator only with a registered builder), and is checked
as text before anything is imported (:func:`check_file_model`).  Any other factory is code the
user chooses to run: from Python (``assess(study, model=build)``, a ``System``, a built model,
a :class:`~seatwin.assembly.evaluation.ModelSpec`) or from the command line behind the explicit
option ``--model pkg.mod:build``.

:func:`model_for` turns any of these into a :class:`~seatwin.assembly.evaluation.ModelSpec` for
the batch runner.  Model objects that live only in this process (a ``System``, a built model, a
function defined in ``__main__`` or inside another function) are evaluated in this process
(``workers=0``); an importable builder function also runs on workers.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.metadata
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from seatwin.assembly.evaluation import ModelSpec, StudyError

__all__ = [
    "ENTRY_POINT_GROUP",
    "FILE_FACTORIES",
    "UnsafeModelError",
    "check_file_model",
    "entry_point_names",
    "evaluator_of",
    "is_local",
    "known_model_names",
    "local_evaluator",
    "model_for",
    "model_from_name",
    "with_outputs",
]

#: Entry-point group under which installed packages offer models to ``seatwin``.
ENTRY_POINT_GROUP = "seatwin.models"

#: Evaluator factories a study file may name as ``[model] factory`` (seatwin's own code).
FILE_FACTORIES = frozenset(
    {
        "seatwin.assembly.evaluation:model_evaluator",
        "seatwin.models.engine_study:engine_evaluator",
        "seatwin.trust.examples.analytic:make_evaluator",
        "seatwin.trust.examples.counting:make_evaluator",
        "seatwin.trust.examples.refined:make_evaluator",
    }
)
_MODEL_EVALUATOR = "seatwin.assembly.evaluation:model_evaluator"
_ADAPTER = "seatwin.trust.models:evaluator_of"
_LOCAL = "seatwin.trust.models:local_evaluator"


class UnsafeModelError(StudyError):
    """A study file names code to import (a factory or builder seatwin does not ship)."""


def _registry() -> dict:
    from seatwin.models.registry import MODELS

    return dict(MODELS)


def _registered_builders() -> set[str]:
    return {e.builder for e in _registry().values() if e.builder}


def entry_point_names() -> list[str]:
    """Names of the installed ``seatwin.models`` entry points (nothing is imported)."""
    return sorted({ep.name for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)})


def known_model_names() -> list[str]:
    """Every name a study file or the command line can give as a model."""
    return sorted({*_registry(), *entry_point_names()})


def check_file_model(model: Mapping[str, Any], source: str = "study file") -> list[str]:
    """Problems of a study file's ``[model]`` table that would import code (text checks only).

    Returns one message per problem (empty when the table is safe): a ``factory`` outside
    :data:`FILE_FACTORIES`, or a model-evaluator ``builder`` that is not a registered model's.
    Nothing is imported.
    """
    problems = []
    factory = model.get("factory")
    if factory is not None and factory not in FILE_FACTORIES:
        problems.append(
            f"factory {factory!r}: a study file cannot name code to import; name the model "
            "instead ([model] name = a registered model or an installed 'seatwin.models' "
            "entry point), or give the factory from Python (assess(study, model=...)) or on "
            "the command line (--model pkg.mod:build)"
        )
    if factory == _MODEL_EVALUATOR:
        kwargs = model.get("kwargs") or {}
        builder = kwargs.get("builder") if isinstance(kwargs, Mapping) else None
        if builder is not None and builder not in _registered_builders():
            problems.append(
                f"kwargs.builder {builder!r}: not the builder of a registered model; use "
                "[model] name = MODEL, or --model pkg.mod:build on the command line"
            )
    return problems


def model_from_name(name: str, kwargs: Mapping[str, Any] | None = None, model_hash=None):
    """The :class:`ModelSpec` of a model named in a study file or on the command line.

    Looked up in the model registry (the model its trust assessment evaluates) and in the
    installed ``seatwin.models`` entry points; ``kwargs`` go to the builder (a plain system),
    to the evaluator factory (a model with its own evaluator, e.g. the engine's) or to the
    entry point's callable.

    Raises
    ------
    LookupError
        Unknown name: the message lists the known names and the closest ones.
    """
    kwargs = dict(kwargs or {})
    reg = _registry()
    if name in reg:
        e = reg[name]
        ev = e.study_evaluator or e.evaluator
        if ev is not None:
            factory, base = ev
            return ModelSpec(factory, {**dict(base), **kwargs}, model_hash)
        return ModelSpec(
            _MODEL_EVALUATOR,
            {"builder": e.builder, "builder_kwargs": {**dict(e.kwargs), **kwargs}},
            model_hash,
        )
    if name in entry_point_names():
        return ModelSpec(_ADAPTER, {"target": f"entry-point:{name}", "kwargs": kwargs}, model_hash)
    import difflib

    known = known_model_names()
    close = difflib.get_close_matches(name, known, n=3)
    raise LookupError(
        f"unknown model {name!r}; known models: {', '.join(known)}"
        + (f" (did you mean {', '.join(close)}?)" if close else "")
        + f"; a package of yours can offer one by an entry point in the {ENTRY_POINT_GROUP!r} "
        "group, or give --model pkg.mod:build"
    )


def _resolve_target(target: str) -> Callable:
    if target.startswith("entry-point:"):
        name = target.partition(":")[2]
        eps = [
            e for e in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP) if e.name == name
        ]
        if not eps:
            raise StudyError(f"no installed {ENTRY_POINT_GROUP!r} entry point named {name!r}")
        return eps[0].load()
    from seatwin.assembly.evaluation import resolve

    try:
        return resolve(target)
    except (ImportError, AttributeError) as exc:
        raise StudyError(
            f"cannot import {target!r}: {exc}. Give 'package.module:callable' of an importable "
            "module (installed, or on PYTHONPATH)"
        ) from exc


def _wrap(obj: Any, outputs: Sequence[str] | None, what: str):
    """An evaluator from a System, a built Model or an evaluator."""
    from seatwin.assembly.evaluation import ModelEvaluator

    if hasattr(obj, "evaluate_chunk") and hasattr(obj, "input_names"):
        return obj
    if hasattr(obj, "build") and hasattr(obj, "connect"):  # an assembled System
        obj = obj.build()
    if hasattr(obj, "steady_state") and hasattr(obj, "flat"):  # a built Model
        return ModelEvaluator(obj, outputs=None if outputs is None else list(outputs))
    raise StudyError(
        f"{what} returned a {type(obj).__name__}; expected a System, a built model "
        "(System.build()) or an evaluator of the batch runner (seatwin.studies.Evaluator)"
    )


def evaluator_of(target: str, kwargs: dict | None = None, outputs: list | None = None):
    """Batch-runner factory: call ``target`` (``"pkg.mod:callable"`` or ``"entry-point:NAME"``).

    The callable's result (a System, a built model or an evaluator) becomes an evaluator;
    ``outputs`` are the variables a model evaluator offers (default: declared outputs and
    states).
    """
    fn = _resolve_target(target)
    try:
        obj = fn(**(kwargs or {}))
    except Exception as exc:
        raise StudyError(f"building model {target!r} failed: {type(exc).__name__}: {exc}") from exc
    return _wrap(obj, outputs, repr(target))


#: Models given as objects from Python, by key (this process only).
_LOCAL_MODELS: dict[str, Any] = {}


def local_evaluator(key: str, outputs: list | None = None):
    """Batch-runner factory of a model object registered in this process by :func:`model_for`."""
    try:
        obj = _LOCAL_MODELS[key]
    except KeyError:
        raise StudyError(
            "this model was given as a Python object in another process; a model object can be "
            "evaluated only in the process that holds it (workers=0), or pass an importable "
            "builder function"
        ) from None
    return _wrap(obj, outputs, "the model object")


def _object_key(model: Any) -> str:
    """Stable key of a built model: structure, parameter values and variable names.

    The same model built again (in another session) gets the same key, so finished step
    results are reused; a parameter value changed gives another key.
    """
    params = model.parameters()[["name", "value"]].to_records(index=False).tolist()
    text = model.describe() + repr(params) + repr(sorted(model.flat.variables))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def is_local(spec: ModelSpec) -> bool:
    """Whether ``spec`` is a model object of this process (evaluated with ``workers=0`` only)."""
    return spec.factory == _LOCAL


def model_for(model: Any) -> ModelSpec:
    """The :class:`ModelSpec` of a model given from Python or the command line.

    ``model`` is a :class:`ModelSpec`; a model name (see :func:`model_from_name`);
    ``"pkg.mod:callable"`` (an evaluator factory, or a builder returning a System or a built
    model); a ``System``; a built model; or a builder function.  An importable builder
    function (module-level, not in ``__main__``) can run on workers; other objects run in this
    process.
    """
    if isinstance(model, ModelSpec):
        return model
    if isinstance(model, str):
        if ":" not in model:
            return model_from_name(model)
        return ModelSpec(_ADAPTER, {"target": model})
    if hasattr(model, "build") and hasattr(model, "connect"):
        model = model.build()
    if hasattr(model, "steady_state") and hasattr(model, "flat"):
        key = _object_key(model)
        _LOCAL_MODELS[key] = model
        return ModelSpec(_LOCAL, {"key": key})
    if callable(model):
        mod = getattr(model, "__module__", None)
        qual = getattr(model, "__qualname__", "")
        target = f"{mod}:{qual}"
        importable = bool(mod) and mod != "__main__" and "<" not in qual
        if importable:
            try:
                from seatwin.assembly.evaluation import resolve

                importable = resolve(target) is model
            except (ImportError, AttributeError):
                importable = False
        if importable:
            return ModelSpec(_ADAPTER, {"target": target})
        return model_for(_wrap_call(model))
    raise StudyError(
        f"model must be a System, a built model, a builder function, a model name, "
        f"'pkg.mod:callable' or a ModelSpec; got {type(model).__name__}"
    )


def _wrap_call(fn: Callable) -> Any:
    try:
        obj = fn()
    except Exception as exc:
        raise StudyError(
            f"building the model with {fn!r} failed: {type(exc).__name__}: {exc}"
        ) from exc
    if hasattr(obj, "evaluate_chunk"):
        key = hashlib.sha256(repr(fn).encode()).hexdigest()[:16]
        _LOCAL_MODELS[key] = obj
        return ModelSpec(_LOCAL, {"key": key})
    return obj


def with_outputs(spec: ModelSpec, outputs: Sequence[str]) -> ModelSpec:
    """``spec`` offering ``outputs`` as well (for the model evaluators, which take ``outputs``)."""
    if spec.factory not in (_MODEL_EVALUATOR, _ADAPTER, _LOCAL):
        return spec
    return ModelSpec(spec.factory, {**spec.kwargs, "outputs": list(outputs)}, spec.model_hash)
