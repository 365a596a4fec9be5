"""What runs in every worker process: the per-process (per-thread) cache of built evaluators
and the evaluation of one chunk of a design, checked against the evaluator protocol.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import os
import threading
import time

import numpy as np
import pandas as pd
from seatwin.assembly.evaluation import ModelSpec, StudyError

from .design import (
    continuation_order,
    point_seeds,
)
from .protocol import STATUSES, EvaluatorContractError

__all__ = [
    "as_spec",
    "get_evaluator",
]


_CACHE = threading.local()


def get_evaluator(spec: ModelSpec):
    """Build the evaluator of ``spec``, or return the one already built in this process/thread.

    Parameters
    ----------
    spec:
        The model to build.

    Returns
    -------
    Evaluator
        The cached evaluator.

    Raises
    ------
    StudyError
        If the factory cannot be imported or called, or returns something that is not an
        evaluator.
    """
    models = getattr(_CACHE, "models", None)
    if models is None:
        models = _CACHE.models = {}
    key = spec.cache_key()
    ev = models.get(key)
    if ev is None:
        ev = models[key] = _build_evaluator(spec)
    return ev


def _build_evaluator(spec: ModelSpec):
    module_name, _, attr = spec.factory.partition(":")
    try:
        obj = importlib.import_module(module_name)
    except ImportError as exc:
        raise StudyError(
            f"cannot import module {module_name!r} of model factory {spec.factory!r}: {exc}. "
            "The module must be importable in every worker (installed or on PYTHONPATH)."
        ) from exc
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise StudyError(
                f"model factory {spec.factory!r}: module {module_name!r} has no attribute {attr!r}"
            ) from None
    if not callable(obj):
        raise StudyError(f"model factory {spec.factory!r} is not callable")
    try:
        ev = obj(**spec.kwargs)
    except Exception as exc:
        raise StudyError(
            f"building model {spec.factory!r} with {dict(spec.kwargs)!r} failed: "
            f"{type(exc).__name__}: {exc}"
        ) from exc
    missing = [a for a in ("input_names", "output_names", "evaluate_chunk") if not hasattr(ev, a)]
    if missing:
        raise StudyError(
            f"model factory {spec.factory!r} returned a {type(ev).__name__} without "
            f"{', '.join(missing)}; it must return an Evaluator (see seatwin.studies)"
        )
    return ev


def as_spec(spec: ModelSpec | str) -> ModelSpec:
    """``spec`` as a :class:`ModelSpec` (a ``"package.module:callable"`` string has no kwargs)."""
    if isinstance(spec, ModelSpec):
        return spec
    if isinstance(spec, str):
        return ModelSpec(spec, {})
    raise StudyError(f"model must be a ModelSpec or 'module:callable', got {type(spec).__name__}")


# --------------------------------------------------------------------------------------------
# Evaluating one chunk (runs in workers)
# --------------------------------------------------------------------------------------------


def _evaluate_chunk(
    spec_key: str,
    inputs: pd.DataFrame,
    kind: str,
    outputs: list[str],
    seed: int,
    order: bool | list[str],
) -> tuple[dict[str, np.ndarray], dict]:
    """Evaluate one chunk in the current process; raises on evaluator errors (to be retried).

    Returns the chunk's result columns (``point``, ``seed``, outputs, ``status``, ``message``,
    in design order) and information about the evaluation (model hash, times, pid).
    """
    t0 = time.perf_counter()
    spec = ModelSpec.from_key(spec_key)
    ev = get_evaluator(spec)
    t1 = time.perf_counter()
    points = inputs.index.to_numpy(np.int64)
    seeds = point_seeds(seed, points)
    pos = continuation_order(inputs, order)
    ordered = inputs.iloc[pos]
    t2 = time.perf_counter()
    raw = ev.evaluate_chunk(ordered, kind, list(outputs), seeds[pos])
    t3 = time.perf_counter()
    cols = _check_result(raw, ordered.index, outputs, spec.factory)
    back = np.empty_like(pos)
    back[pos] = np.arange(len(pos))  # evaluation order -> design order
    result = {"point": points, "seed": seeds}
    result.update({c: v[back] for c, v in cols.items()})
    info = {
        "model_hash": _model_hash_of(ev),
        "build_s": t1 - t0,
        "model_s": t3 - t2,
        "chunk_s": time.perf_counter() - t1,
        "pid": os.getpid(),
    }
    return result, info


def _model_hash_of(ev) -> str | None:
    h = getattr(ev, "model_hash", None)
    return None if h is None else str(h)


def _check_result(raw, index: pd.Index, outputs: list[str], factory: str) -> dict:
    """Validate an evaluator's frame; returns its columns as arrays in the order of ``index``."""
    where = f"evaluator of {factory!r}"
    if not isinstance(raw, pd.DataFrame):
        raise EvaluatorContractError(
            f"{where} returned {type(raw).__name__} from evaluate_chunk, expected a DataFrame"
        )
    missing = [c for c in [*outputs, "status"] if c not in raw.columns]
    if missing:
        raise EvaluatorContractError(f"{where} returned no column(s) {missing}")
    if not raw.index.equals(index):
        if raw.index.has_duplicates or len(raw) != len(index) or not raw.index.isin(index).all():
            raise EvaluatorContractError(
                f"{where} returned rows with index not matching the chunk's point ids "
                f"({len(raw)} rows for {len(index)} points); keep the index of `inputs`"
            )
        raw = raw.reindex(index)
    status = raw["status"].to_numpy(dtype=object)
    for i, st in enumerate(status):
        if st not in STATUSES:
            raise EvaluatorContractError(
                f"{where} returned status {st!r} for point {index[i]}; allowed: {list(STATUSES)}"
            )
    if "message" in raw.columns:
        msg = raw["message"].to_numpy(dtype=object)
    else:
        msg = np.full(len(raw), "", dtype=object)
    for i, m in enumerate(msg):
        if not isinstance(m, str):
            msg[i] = "" if m is None or (isinstance(m, float) and m != m) else str(m)
        if msg[i] == "" and status[i] != "converged":
            msg[i] = f"{status[i]} (no message from the model)"
    out = {}
    for c in outputs:
        try:
            out[c] = np.asarray(raw[c].to_numpy(), dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise EvaluatorContractError(f"{where}: output {c!r} is not numeric: {exc}") from None
    out["status"] = status
    out["message"] = msg
    return out


def _failed_chunk(points: np.ndarray, seed: int, outputs: list[str], message: str) -> dict:
    n = len(points)
    out = {"point": np.asarray(points, np.int64), "seed": point_seeds(seed, points)}
    out.update({c: np.full(n, np.nan) for c in outputs})
    out["status"] = np.full(n, "failed", dtype=object)
    out["message"] = np.full(n, message, dtype=object)
    return out
