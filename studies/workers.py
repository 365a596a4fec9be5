"""What runs in every worker process: the per-process (per-thread) cache of built evaluators
and the evaluation of one chunk of a design, checked against the evaluator protocol.

The check of a chunk's frame (:func:`_check_result`): every requested output and ``status``
present, the index of the chunk's points, statuses among :data:`STATUSES`; a scalar output's
column converted to float64; an array output's cells (see
:func:`~seatwin.studies.protocol.array_outputs`) converted to float64 arrays of the declared
shape, with no infinite value, and a series as long as its axis at every point.  A violation
raises :class:`EvaluatorContractError` naming the output, the point (and its row in the chunk)
and the shape expected and given.  The worker keeps an array cell flattened (row-major) as a
one-dimensional float64 array; a point that did not converge and gave no array gets an all-NaN
array of the declared shape, or ``None`` for an output whose length varies.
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
from .protocol import STATUSES, ArrayOutput, EvaluatorContractError, array_outputs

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
    try:
        array_outputs(ev)
    except EvaluatorContractError as exc:
        raise StudyError(
            f"model factory {spec.factory!r} returned an evaluator whose {exc}"
        ) from None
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
    cols = _check_result(raw, ordered.index, outputs, spec.factory, array_outputs(ev, outputs))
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


def _check_result(
    raw, index: pd.Index, outputs: list[str], factory: str, arrays: dict | None = None
) -> dict:
    """Validate an evaluator's frame; returns its columns as arrays in the order of ``index``.

    ``arrays`` (``{output: ArrayOutput}``) are the array-valued outputs; their columns come back
    as object arrays of flattened float64 arrays (or ``None``, see the module docstring).
    """
    arrays = arrays or {}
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
        if c in arrays:
            out[c] = _check_cells(raw[c].to_numpy(dtype=object), c, arrays[c], index, status, where)
            continue
        try:
            out[c] = np.asarray(raw[c].to_numpy(), dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise EvaluatorContractError(f"{where}: output {c!r} is not numeric: {exc}") from None
    for c, decl in arrays.items():
        if decl.axis is not None and decl.axis in out:
            for i, (v, t) in enumerate(zip(out[c], out[decl.axis], strict=True)):
                if v is not None and t is not None and len(v) // _width(decl) != len(t):
                    raise EvaluatorContractError(
                        f"{where}: output {c!r} at point {index[i]} (row {i} of the chunk) has "
                        f"{len(v) // _width(decl)} samples, its axis {decl.axis!r} {len(t)}"
                    )
    out["status"] = status
    out["message"] = msg
    return out


def _width(decl: ArrayOutput) -> int:
    """Values per sample of an array output (the product of the dimensions after the first)."""
    return int(np.prod(decl.shape[1:]))


def _missing(v) -> bool:
    return v is None or (isinstance(v, float | np.floating) and v != v)


def _check_cells(
    cells: np.ndarray, name: str, decl: ArrayOutput, index: pd.Index, status, where: str
) -> np.ndarray:
    """One array output's cells as flattened float64 arrays (``None``: no value), checked."""
    res = np.empty(len(cells), dtype=object)
    for i, v in enumerate(cells):
        at = f"{where}: output {name!r} at point {index[i]} (row {i} of the chunk)"
        if _missing(v):
            if status[i] == "converged":
                raise EvaluatorContractError(
                    f"{at}: no value ({v!r}) for a converged point, expected an array of shape "
                    f"{decl.text()}"
                )
            res[i] = _no_value(decl)
            continue
        try:
            a = np.asarray(v, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise EvaluatorContractError(
                f"{at}: not an array of numbers of shape {decl.text()}: {exc}"
            ) from None
        good = a.ndim == len(decl.shape) and all(
            d is None or d == g for d, g in zip(decl.shape, a.shape, strict=True)
        )
        if not good:
            raise EvaluatorContractError(
                f"{at}: shape {a.shape}, expected {decl.text()}"
                + ("" if decl.fixed else " (n: any length)")
            )
        if np.isinf(a).any():
            raise EvaluatorContractError(f"{at}: infinite value(s); give finite values or NaN")
        res[i] = np.ascontiguousarray(a).reshape(-1).copy()
    return res


def _no_value(decl: ArrayOutput):
    """The cell of an array output at a point without a value: NaNs of a fixed shape, or
    ``None`` when the length varies."""
    return np.full(decl.size, np.nan) if decl.fixed else None


def _failed_chunk(
    points: np.ndarray, seed: int, outputs: list[str], message: str, arrays: dict | None = None
) -> dict:
    n = len(points)
    arrays = arrays or {}
    out = {"point": np.asarray(points, np.int64), "seed": point_seeds(seed, points)}
    for c in outputs:
        if c in arrays:
            out[c] = np.empty(n, dtype=object)
            for i in range(n):
                out[c][i] = _no_value(arrays[c])
        else:
            out[c] = np.full(n, np.nan)
    out["status"] = np.full(n, "failed", dtype=object)
    out["message"] = np.full(n, message, dtype=object)
    return out
