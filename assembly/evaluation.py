"""Evaluating an assembled model point by point: the bridge from a :class:`Model` to the
batch-study runner (:mod:`seatwin.studies`).

:class:`ModelSpec` says how to build a model's evaluator in any process (an importable factory
and its JSON keyword arguments); models describe themselves with it (the registry,
:mod:`seatwin.models.registry`) and the runner builds them. :func:`model_evaluator` is the
factory a :class:`ModelSpec` names for any assembled system: it
builds the system once per worker process and evaluates design rows (parameters by dotted name,
inputs by name) as steady states warm-started along the chunk, transients summarised by their
final values, or steady states with their exact parameter sensitivities.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.metadata
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from .errors import ModelDefinitionError, SolverError

__all__ = [
    "ModelEvaluator",
    "ModelSpec",
    "StudyError",
    "canonical_json",
    "model_evaluator",
    "resolve",
]


class StudyError(ValueError):
    """A study cannot run as asked (bad arguments, model that cannot be built, ...)."""


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"{type(obj).__name__} is not JSON-serialisable")


def canonical_json(obj: Any) -> str:
    """Compact JSON with sorted keys (numpy scalars and arrays as numbers and lists): the
    form that is hashed and sent to workers."""
    return json.dumps(
        obj, sort_keys=True, separators=(",", ":"), allow_nan=False, default=_json_default
    )


@dataclass(frozen=True)
class ModelSpec:
    """How to build a model in any process: an importable factory and its keyword arguments.

    Parameters
    ----------
    factory:
        ``"package.module:callable"`` (the callable may be a dotted attribute path, e.g.
        ``"pkg.mod:Class.build"``).  It is imported and called once per worker process (per
        worker thread when a worker runs several threads) and must return an :class:`Evaluator`.
    kwargs:
        JSON-serialisable keyword arguments for the factory.
    model_hash:
        Optional extra hash provided by whoever makes the spec (e.g. a hash of data files the
        model reads), included in :meth:`version_hash`.
    """

    factory: str
    kwargs: dict = field(default_factory=dict)
    model_hash: str | None = None

    def __post_init__(self):
        if not isinstance(self.factory, str) or ":" not in self.factory:
            raise StudyError(
                f"model factory must be a string 'package.module:callable', got {self.factory!r}"
            )
        module, _, attr = self.factory.partition(":")
        if not module or not attr:
            raise StudyError(
                f"model factory {self.factory!r} must name a module and a callable, "
                "as 'package.module:callable'"
            )
        if not isinstance(self.kwargs, Mapping):
            raise StudyError(f"model kwargs must be a dict, got {type(self.kwargs).__name__}")
        try:
            # normalised to their JSON form, so this process and the workers (which rebuild
            # the spec from JSON) call the factory with identical arguments
            kwargs = json.loads(canonical_json(dict(self.kwargs)))
        except (TypeError, ValueError) as exc:
            raise StudyError(
                f"model kwargs for {self.factory!r} must be JSON-serialisable "
                f"(numbers, strings, lists, dicts; no NaN): {exc}"
            ) from None
        object.__setattr__(self, "kwargs", kwargs)

    def __hash__(self) -> int:  # kwargs is a dict: hash the canonical form instead
        return hash(self.cache_key())

    def cache_key(self) -> str:
        """Canonical JSON of factory, kwargs and model_hash (key of the per-process cache)."""
        return canonical_json(
            {"factory": self.factory, "kwargs": dict(self.kwargs), "model_hash": self.model_hash}
        )

    @classmethod
    def from_key(cls, key: str) -> ModelSpec:
        """Inverse of :meth:`cache_key`."""
        d = json.loads(key)
        return cls(d["factory"], d["kwargs"], d.get("model_hash"))

    def versions(self) -> dict[str, str]:
        """Installed versions of ``seatwin`` and of the top-level package of the factory."""
        out = {"seatwin": _dist_version("seatwin")}
        top = self.factory.partition(":")[0].split(".")[0]
        if top != "seatwin":
            out[top] = _dist_version(top)
        return out

    def version_hash(self, model_hash: str | None = None) -> str:
        """Hash identifying the model build: factory, kwargs, package versions and model hashes.

        Parameters
        ----------
        model_hash:
            Optional hash reported by the built evaluator (its ``model_hash`` attribute, e.g. a
            hash of its equations); combined with the spec's own ``model_hash``.

        Returns
        -------
        str
            16 hexadecimal characters.
        """
        payload = {
            "factory": self.factory,
            "kwargs": dict(self.kwargs),
            "versions": self.versions(),
            "spec_model_hash": self.model_hash,
            "evaluator_model_hash": model_hash,
        }
        return hashlib.sha256(canonical_json(payload).encode()).hexdigest()[:16]

    def to_dict(self) -> dict:
        """JSON-serialisable description (for metadata)."""
        return {"factory": self.factory, "kwargs": dict(self.kwargs), "model_hash": self.model_hash}


@functools.cache
def _dist_version(name: str) -> str:
    """Version of the installed distribution ``name``, else the module's ``__version__``."""
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        pass
    try:
        return str(getattr(importlib.import_module(name), "__version__", "unknown"))
    except Exception:
        return "unknown"


def resolve(path: str):
    """Import ``"package.module:callable"`` and return the callable."""
    module_name, _, attr = path.partition(":")
    obj = importlib.import_module(module_name)
    for part in attr.split("."):
        obj = getattr(obj, part)
    return obj


class ModelEvaluator:
    """Evaluates a built model over design rows (see the study runner's Evaluator protocol).

    Parameters: ``model`` a built :class:`~seatwin.assembly.model.Model`; ``outputs`` the
    variables offered as outputs (default: every declared output and state, and every signal
    output by its port name); ``duration`` [s] of
    a transient evaluation; ``hold`` states held fixed in steady solves.
    """

    kinds = ("steady", "transient", "sensitivity")

    def __init__(self, model, outputs=None, duration: float = 1.0, hold=None):
        self.model = model
        self.input_names = list(model.param_names) + list(model.input_names)
        if outputs is None:
            outputs = [n for n, v in model.flat.variables.items() if v.kind == "output"]
            outputs += [n for n in model.x_names if not n.startswith("der")]
            # signal outputs (RealOutput ports) by their port names: governor.y for governor.y.y
            outputs += sorted(n[:-2] for n in model.flat.signal_ports if n.endswith(".y"))
        self.output_names = list(outputs)
        self.duration = float(duration)
        self.hold = dict(hold or {})
        # every input is a number; parameters within their declared bounds (checked by the
        # batch runner before any point is solved)
        self.text_inputs = ()
        self.input_bounds = parameter_bounds(model)
        text = model.describe() + repr(sorted(self.input_names)) + repr(self.output_names)
        self.model_hash = hashlib.sha256(text.encode()).hexdigest()[:16]

    def _split(self, row: pd.Series):
        params, inputs = {}, {}
        for k, v in row.items():
            if k in self.model._pindex:
                params[k] = float(v)
            elif k in self.model.input_names:
                inputs[k] = float(v)
        return params, inputs

    def evaluate_chunk(self, inputs: pd.DataFrame, kind: str, outputs, seeds) -> pd.DataFrame:
        outputs = list(outputs)
        wrt = [c for c in inputs.columns if c in self.model._pindex]
        cols = list(outputs)
        if kind == "sensitivity":
            cols += [f"d({o})/d({p})" for o in outputs for p in wrt]
        values = np.full((len(inputs), len(cols)), np.nan)
        status = ["converged"] * len(inputs)
        message = [""] * len(inputs)
        guess = None
        for k, (_, row) in enumerate(inputs.iterrows()):
            params, inp = self._split(row)
            try:
                if kind == "transient":
                    df = self.model.simulate(
                        [0.0, self.duration], params=params, inputs=inp, variables=outputs
                    )
                    values[k, : len(outputs)] = df[outputs].to_numpy()[-1]
                else:
                    op = self.model.steady_state(params, inp, guess=guess, hold=self.hold)
                    values[k, : len(outputs)] = op.values(outputs).to_numpy()
                    if kind == "sensitivity" and wrt:
                        sens = op.sensitivity(outputs, wrt).to_numpy()
                        values[k, len(outputs) :] = sens.ravel()
                    guess = op
            except (SolverError, ModelDefinitionError, ValueError, RuntimeError) as err:
                status[k] = "stopped" if "safety" in str(err).lower() else "failed"
                message[k] = f"{type(err).__name__}: {err}"
                guess = None
        out = pd.DataFrame(values, index=inputs.index, columns=cols)
        out["status"] = status
        out["message"] = message
        return out


def parameter_bounds(model, names=None) -> dict[str, tuple[float | None, float | None]]:
    """``{name: (lower, upper)}`` of the bounded parameters of a built model (``None``: open
    side), for the batch runner's design check; ``names`` limits them (default: all)."""
    out = {}
    for n in model.param_names if names is None else names:
        lo, hi = model.flat.parameters[n].bounds[:2]
        if lo is not None or hi is not None:
            out[n] = (lo, hi)
    return out


def model_evaluator(
    builder: str, builder_kwargs: dict | None = None, outputs=None, duration: float = 1.0, hold=None
) -> ModelEvaluator:
    """Study factory: build ``builder(**builder_kwargs)`` (a System) once and wrap it."""
    system = resolve(builder)(**(builder_kwargs or {}))
    return ModelEvaluator(system.build(), outputs=outputs, duration=duration, hold=hold)
