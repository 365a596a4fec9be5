"""Batch studies: evaluate one model over a table of parameter sets, in parallel and resumable.

A *study* evaluates a model, described by a :class:`ModelSpec`, at every row (*point*) of a design
table.  The runner :func:`run_study`

* splits the design into chunks of consecutive points and orders each chunk for continuation
  (warm starts between neighbouring points);
* evaluates the chunks in this process, on a Dask ``LocalCluster`` that it starts and closes, or on
  any running Dask scheduler; every worker builds the model once (module-level cache);
* writes every finished chunk atomically into ``<out>.parts/``, so a run killed at any moment and
  started again with the same arguments skips the finished chunks;
* consolidates everything into one Parquet file with inputs, outputs, per-point status, message
  and seed, and the run's metadata (JSON in the Parquet schema metadata, see :func:`load_study`).

Per-point random seeds come from ``numpy.random.SeedSequence(seed, spawn_key=(point,))``, so the
results do not depend on the number of workers or the chunk size.

The model side is a small protocol (:class:`Evaluator`) so the runner knows nothing about the
acausal core: a factory ``"package.module:callable"`` returns an object with ``input_names``,
``output_names`` and ``evaluate_chunk``.  :mod:`seatwin.studies.testing` has an analytic
example.
"""

from __future__ import annotations

import csv
import hashlib
import importlib
import importlib.metadata
import json
import logging
import math
import os
import sys
import threading
import time
import uuid
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime
from itertools import product
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from seatwin.assembly.evaluation import ModelSpec, StudyError, canonical_json

__all__ = [
    "as_spec",
    "KINDS",
    "STATUSES",
    "DesignError",
    "Evaluator",
    "EvaluatorContractError",
    "ModelSpec",
    "RunMismatchError",
    "StudyError",
    "continuation_order",
    "cross_design",
    "default_chunk_size",
    "full_factorial",
    "get_evaluator",
    "lhs_design",
    "load_study",
    "point_seeds",
    "read_design_csv",
    "run_study",
    "sobol_design",
    "validate_design",
]

log = logging.getLogger("seatwin.study")

#: Kinds of evaluation the runner passes to :meth:`Evaluator.evaluate_chunk`.
KINDS = ("steady", "transient", "sensitivity")
#: Allowed values of the per-point ``status`` column.
STATUSES = ("converged", "failed", "stopped")
#: Columns the runner adds; a design or model may not use these names.
RESERVED = ("point", "seed", "status", "message")

FORMAT = "seatwin.study/1"
META_KEY = b"seatwin.study"
CHUNK_META_KEY = b"seatwin.study.chunk"
RUN_FILE = "run.json"


# --------------------------------------------------------------------------------------------
# Errors
# --------------------------------------------------------------------------------------------


# StudyError and ModelSpec are defined with the evaluation contract (seatwin.assembly.evaluation)
# so that models can describe themselves for batch runs; they are part of this module's API.


class DesignError(StudyError):
    """The design table is malformed; the message names the column and row/point."""


class RunMismatchError(StudyError):
    """The output path holds a run made with a different model, design or settings."""


class EvaluatorContractError(RuntimeError):
    """An evaluator returned something that does not follow the :class:`Evaluator` protocol."""


# --------------------------------------------------------------------------------------------
# Model spec and evaluator protocol
# --------------------------------------------------------------------------------------------


@runtime_checkable
class Evaluator(Protocol):
    """What a :class:`ModelSpec` factory returns.

    Required attributes: ``input_names`` (the design columns it accepts: parameters by dotted
    name, operating conditions) and ``output_names``.  Optional attributes, used when present:
    ``required_inputs`` (columns a design must have), ``kinds`` (supported kinds, subset of
    :data:`KINDS`), ``model_hash`` (a string identifying the built model, recorded in the
    metadata and checked to be the same on every worker), ``text_inputs`` (the inputs that may
    hold text; when given, every other input must be a number) and ``input_bounds``
    (``{input: (lower, upper)}``, admissible closed ranges in the input's unit, ``None`` for an
    open side). The runner checks the design against them before any point is evaluated.
    """

    input_names: list[str]
    output_names: list[str]

    def evaluate_chunk(
        self, inputs: pd.DataFrame, kind: str, outputs: list[str], seeds: np.ndarray
    ) -> pd.DataFrame:
        """Evaluate the rows of ``inputs`` in order (warm starts allowed within the chunk).

        Parameters
        ----------
        inputs:
            One row per point, index = point ids, columns = design columns.
        kind:
            One of :data:`KINDS`.
        outputs:
            Names of the outputs to return.
        seeds:
            One ``uint64`` seed per row, for any randomness of the point.

        Returns
        -------
        pandas.DataFrame
            Same index as ``inputs``; one column per requested output, ``status`` (one of
            :data:`STATUSES`) and ``message`` (``""`` when converged).  A failing point must not
            raise: it is reported in ``status``/``message``.
        """
        ...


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
# Seeds and continuation order
# --------------------------------------------------------------------------------------------


def point_seeds(seed: int, points: Sequence[int] | np.ndarray) -> np.ndarray:
    """Per-point seeds: ``SeedSequence(seed, spawn_key=(point,))`` reduced to one ``uint64``.

    This is the seed of child ``point`` of ``SeedSequence(seed).spawn(...)``, so it depends only
    on the run seed and the point id (not on chunks or workers).

    Parameters
    ----------
    seed:
        Run seed (non-negative integer).
    points:
        Point ids (non-negative integers).

    Returns
    -------
    numpy.ndarray
        ``uint64`` array, one seed per point.
    """
    out = np.empty(len(points), dtype=np.uint64)
    for i, p in enumerate(points):
        out[i] = np.random.SeedSequence(seed, spawn_key=(int(p),)).generate_state(1, np.uint64)[0]
    return out


def continuation_order(inputs: pd.DataFrame, order: bool | Sequence[str] = True) -> np.ndarray:
    """Order in which to evaluate the rows of one chunk so that neighbours are close.

    Parameters
    ----------
    inputs:
        The chunk's design rows.
    order:
        ``True``: greedy nearest-neighbour chain over the numeric columns scaled to ``[0, 1]``
        within the chunk, starting at the lexicographically smallest row (deterministic, ties to
        the earlier row).  A sequence of column names: lexicographic sort by those columns
        (first = slowest).  ``False``: design order.

    Returns
    -------
    numpy.ndarray
        Positions (``iloc``) of the rows in evaluation order.
    """
    n = len(inputs)
    if order is False or n <= 2:
        return np.arange(n)
    if order is True:
        cols = [c for c in inputs.columns if pd.api.types.is_numeric_dtype(inputs[c])]
        if not cols:
            return np.arange(n)
        x = inputs[cols].to_numpy(dtype=np.float64)
        lo, hi = x.min(axis=0), x.max(axis=0)
        span = np.where(hi > lo, hi - lo, 1.0)
        x = (x - lo) / span
        start = int(np.lexsort(x.T[::-1])[0])
        path = np.empty(n, dtype=np.int64)
        left = np.ones(n, dtype=bool)
        cur = start
        for i in range(n):
            path[i] = cur
            left[cur] = False
            if i == n - 1:
                break
            d = ((x - x[cur]) ** 2).sum(axis=1)
            d[~left] = np.inf
            cur = int(np.argmin(d))
        return path
    cols = list(order)
    unknown = [c for c in cols if c not in inputs.columns]
    if unknown:
        raise StudyError(
            f"order_for_continuation names columns {unknown} that are not in the design "
            f"(design columns: {list(inputs.columns)})"
        )
    keys = [inputs[c].to_numpy() for c in reversed(cols)]
    return np.lexsort(keys)


# --------------------------------------------------------------------------------------------
# Designs
# --------------------------------------------------------------------------------------------


def _check_ranges(ranges: Mapping[str, tuple[float, float]]) -> tuple[list[str], np.ndarray]:
    if not ranges:
        raise StudyError("ranges must name at least one input, as {name: (low, high)}")
    names, bounds = [], []
    for name, rng in ranges.items():
        try:
            lo, hi = (float(v) for v in rng)
        except (TypeError, ValueError):
            raise StudyError(f"range of {name!r} must be (low, high), got {rng!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
            raise StudyError(f"range of {name!r} must be finite with low <= high, got {rng!r}")
        names.append(str(name))
        bounds.append((lo, hi))
    return names, np.array(bounds)


def _scale(u: np.ndarray, names: list[str], bounds: np.ndarray) -> pd.DataFrame:
    lo, hi = bounds[:, 0], bounds[:, 1]
    return pd.DataFrame(lo + u * (hi - lo), columns=names)


def lhs_design(
    n: int, ranges: Mapping[str, tuple[float, float]], seed: int = 0, *, scramble: bool = True
) -> pd.DataFrame:
    """Latin hypercube design (``scipy.stats.qmc.LatinHypercube``).

    Parameters
    ----------
    n:
        Number of points.
    ranges:
        ``{name: (low, high)}``, one uniform range per column (in this order).
    seed:
        Seed of the design (independent of the run seed).
    scramble:
        Random positions inside the cells (``False``: cell centres).

    Returns
    -------
    pandas.DataFrame
        ``n`` rows, index ``0..n-1``.
    """
    from scipy.stats import qmc

    names, bounds = _check_ranges(ranges)
    if int(n) < 1:
        raise StudyError(f"number of points must be >= 1, got {n}")
    sampler = qmc.LatinHypercube(d=len(names), scramble=scramble, rng=np.random.default_rng(seed))
    return _scale(sampler.random(int(n)), names, bounds)


def sobol_design(
    n: int, ranges: Mapping[str, tuple[float, float]], seed: int = 0, *, scramble: bool = True
) -> pd.DataFrame:
    """Sobol' design (``scipy.stats.qmc.Sobol``); ``n`` should be a power of 2 for balance.

    Parameters
    ----------
    n:
        Number of points (scipy warns when it is not a power of 2).
    ranges:
        ``{name: (low, high)}``, one range per column.
    seed:
        Seed of the scrambling.
    scramble:
        Owen scrambling (``False``: the plain sequence, starting at the origin).

    Returns
    -------
    pandas.DataFrame
        ``n`` rows, index ``0..n-1``.
    """
    from scipy.stats import qmc

    names, bounds = _check_ranges(ranges)
    if int(n) < 1:
        raise StudyError(f"number of points must be >= 1, got {n}")
    sampler = qmc.Sobol(d=len(names), scramble=scramble, rng=np.random.default_rng(seed))
    return _scale(sampler.random(int(n)), names, bounds)


def full_factorial(levels: Mapping[str, Sequence]) -> pd.DataFrame:
    """All combinations of the given levels; the last name varies fastest.

    Parameters
    ----------
    levels:
        ``{name: [level, ...]}``.

    Returns
    -------
    pandas.DataFrame
        ``prod(len(levels))`` rows, index ``0..n-1``.
    """
    if not levels:
        raise StudyError("levels must name at least one input, as {name: [values...]}")
    for name, vals in levels.items():
        if len(vals) == 0:
            raise StudyError(f"levels of {name!r} are empty")
    names = [str(k) for k in levels]
    rows = list(product(*[list(v) for v in levels.values()]))
    return pd.DataFrame(rows, columns=names)


def cross_design(design: pd.DataFrame, levels: Mapping[str, Sequence]) -> pd.DataFrame:
    """Combine every design row with every combination of ``levels`` (levels vary fastest).

    Used for operating conditions, e.g. ``cross_design(d, {"load_pct": [25, 50, 75, 100]})``
    evaluates every parameter set at four loads, consecutively (good for continuation).

    Parameters
    ----------
    design:
        Base design.
    levels:
        ``{name: [level, ...]}``; names must not already be design columns.

    Returns
    -------
    pandas.DataFrame
        ``len(design) * prod(len(levels))`` rows, index ``0..n-1`` (new point ids).
    """
    if not levels:
        return design
    clash = [k for k in levels if k in design.columns]
    if clash:
        raise DesignError(
            f"column(s) {clash} are both in the design and given as levels to cross with; "
            "remove them from one of the two"
        )
    grid = full_factorial(levels)
    base = design.reset_index(drop=True)
    left = base.loc[base.index.repeat(len(grid))].reset_index(drop=True)
    right = pd.concat([grid] * len(base), ignore_index=True)
    return pd.concat([left, right], axis=1)


def read_design_csv(path: str | os.PathLike) -> pd.DataFrame:
    """Read a design table from CSV, checking it thoroughly.

    One header line with unique, non-empty column names, then one point per line.  Columns whose
    every value is numeric become numbers; columns with no numeric value stay text (e.g. modes).
    An optional ``point`` column gives the point ids (default ``0..n-1``).

    Parameters
    ----------
    path:
        CSV file.

    Returns
    -------
    pandas.DataFrame
        The design, indexed by point id.

    Raises
    ------
    DesignError
        Naming the file, column and line of the first problem (missing file, empty header
        cell, duplicate column, wrong number of fields, empty or non-numeric cell).
    """
    path = Path(path)
    if not path.is_file():
        raise DesignError(f"design file {str(path)!r} does not exist")
    with path.open(newline="") as fh:
        header = next(csv.reader(fh), None)
    if not header or all(not h.strip() for h in header):
        raise DesignError(f"design file {str(path)!r} is empty (expected a header line)")
    names = [h.strip() for h in header]
    for i, h in enumerate(names):
        if not h:
            raise DesignError(
                f"design file {str(path)!r}: column {i + 1} of the header has no name"
            )
    dupes = sorted({h for h in names if names.count(h) > 1})
    if dupes:
        raise DesignError(f"design file {str(path)!r}: duplicate column name(s) {dupes}")
    try:
        raw = pd.read_csv(
            path, dtype=str, keep_default_na=False, skip_blank_lines=False, skipinitialspace=True
        )
    except pd.errors.ParserError as exc:
        raise DesignError(f"design file {str(path)!r} is malformed: {exc}") from None
    raw.columns = names
    # drop trailing empty lines
    blank = (raw.apply(lambda c: c.str.strip()) == "").all(axis=1).to_numpy()
    n = len(raw)
    while n and blank[n - 1]:
        n -= 1
    raw = raw.iloc[:n]
    if n == 0:
        raise DesignError(f"design file {str(path)!r} has a header but no points")
    out = {}
    for col in names:
        s = raw[col].str.strip()
        empty = np.flatnonzero((s == "").to_numpy())
        if len(empty):
            lines = [int(i) + 2 for i in empty[:5]]
            raise DesignError(
                f"design file {str(path)!r}: column {col!r} has no value on line(s) {lines} "
                f"({len(empty)} empty cell(s) in all); every point needs every column"
            )
        nan_text = s.str.lower().str.lstrip("+-").isin(("nan", "na", "n/a", "null", "none"))
        if nan_text.any():
            lines = [int(i) + 2 for i in np.flatnonzero(nan_text.to_numpy())[:5]]
            raise DesignError(
                f"design file {str(path)!r}: column {col!r} has NaN/missing value(s) on "
                f"line(s) {lines}; every point needs a value in every column"
            )
        num = pd.to_numeric(s, errors="coerce")
        bad = np.flatnonzero(num.isna().to_numpy())
        if len(bad) == 0:
            out[col] = num
        elif len(bad) == n:
            out[col] = s.astype(str)
        else:
            i = int(bad[0])
            raise DesignError(
                f"design file {str(path)!r}: column {col!r} line {i + 2}: {s.iloc[i]!r} is not "
                "a number (the column's other values are numbers; use nan-free numbers only)"
            )
    design = pd.DataFrame(out)
    for col in design.columns:
        if pd.api.types.is_float_dtype(design[col]):
            nonfinite = np.flatnonzero(~np.isfinite(design[col].to_numpy()))
            if len(nonfinite):
                lines = [int(i) + 2 for i in nonfinite[:5]]
                raise DesignError(
                    f"design file {str(path)!r}: column {col!r} has NaN/infinite value(s) on "
                    f"line(s) {lines}"
                )
    if "point" in design.columns:
        ids = design.pop("point")
        if not pd.api.types.is_integer_dtype(ids) or (ids < 0).any() or ids.duplicated().any():
            raise DesignError(
                f"design file {str(path)!r}: column 'point' (point ids) must hold unique "
                "non-negative integers"
            )
        design.index = pd.Index(ids.to_numpy(np.int64), name="point")
    else:
        design.index = pd.RangeIndex(n, name="point")
    return design


def validate_design(
    design: pd.DataFrame,
    input_names: Sequence[str] | None = None,
    required: Sequence[str] = (),
    model: str = "the model",
    text_inputs: Sequence[str] | None = None,
    bounds: Mapping[str, tuple[float | None, float | None]] | None = None,
) -> pd.DataFrame:
    """Check a design table and return it with an ``int64`` index named ``point``.

    Parameters
    ----------
    design:
        One row per point; the index holds the point ids (unique non-negative integers).
    input_names:
        Columns the model accepts (``None`` or empty: anything).
    required:
        Columns the design must have.
    model:
        Model name for messages.
    text_inputs:
        Columns that may hold text (modes, labels); when given, every other column must be
        numeric (a word such as ``warm`` in a load column is refused).  ``None``: any type.
    bounds:
        ``{column: (lower, upper)}`` admissible closed ranges (``None``: open side); a value
        outside is refused naming the column, the points, the value and the range.

    Returns
    -------
    pandas.DataFrame
        A copy with a clean index.

    Raises
    ------
    DesignError
        Naming the offending column and points.
    """
    if not isinstance(design, pd.DataFrame):
        raise DesignError(f"design must be a pandas DataFrame, got {type(design).__name__}")
    if len(design) == 0:
        raise DesignError("design has no points (0 rows)")
    cols = list(design.columns)
    nonstr = [c for c in cols if not isinstance(c, str)]
    if nonstr:
        raise DesignError(f"design column names must be strings, got {nonstr}")
    dupes = sorted({c for c in cols if cols.count(c) > 1})
    if dupes:
        raise DesignError(f"design has duplicate column(s) {dupes}")
    reserved = [c for c in cols if c in RESERVED]
    if reserved:
        raise DesignError(
            f"design column(s) {reserved} use names reserved for the results {list(RESERVED)}; "
            "(point ids belong in the index)"
        )
    if input_names:
        unknown = [c for c in cols if c not in input_names]
        if unknown:
            raise DesignError(
                f"design column(s) {unknown} are not inputs of {model} (check the spelling); "
                f"its inputs are: {', '.join(input_names)}"
            )
    missing = [c for c in required if c not in cols]
    if missing:
        raise DesignError(f"design is missing required input column(s) {missing} of {model}")
    idx = design.index
    if not pd.api.types.is_integer_dtype(idx) or (len(idx) and idx.min() < 0):
        raise DesignError(
            "design index must hold the point ids as non-negative integers "
            f"(got dtype {idx.dtype}); use design.reset_index(drop=True) for ids 0..n-1"
        )
    if idx.has_duplicates:
        dup = idx[idx.duplicated()].unique()[:5].tolist()
        raise DesignError(f"design index (point ids) has duplicates, e.g. {dup}")
    for c in cols:
        s = design[c]
        if pd.api.types.is_bool_dtype(s) or pd.api.types.is_integer_dtype(s):
            if s.isna().any():
                bad = idx[s.isna().to_numpy()][:5].tolist()
                raise DesignError(f"design column {c!r} has missing values at point(s) {bad}")
            continue
        if pd.api.types.is_numeric_dtype(s):
            bad_mask = ~np.isfinite(s.to_numpy(dtype=np.float64, na_value=np.nan))
            if bad_mask.any():
                bad = idx[bad_mask][:5].tolist()
                raise DesignError(
                    f"design column {c!r} has NaN/infinite value(s) at point(s) {bad} "
                    f"({int(bad_mask.sum())} in all)"
                )
            continue
        if s.isna().any():
            bad = idx[s.isna().to_numpy()][:5].tolist()
            raise DesignError(f"design column {c!r} has missing values at point(s) {bad}")
        if not all(isinstance(v, str) for v in s):
            raise DesignError(
                f"design column {c!r} has dtype {s.dtype} with mixed values; design columns "
                "must be numbers, booleans or text"
            )
    if text_inputs is not None:
        allowed = set(text_inputs)
        for c in cols:
            s = design[c]
            if c in allowed or pd.api.types.is_numeric_dtype(s) or pd.api.types.is_bool_dtype(s):
                continue
            bad = [(p, v) for p, v in zip(idx, s, strict=True) if not _is_number(v)][:3]
            said = ", ".join(f"{v!r} at point {p}" for p, v in bad)
            raise DesignError(
                f"design column {c!r} of {model} must hold numbers, got {said}; give the "
                "value in the input's SI unit"
            )
    for c, (lo, hi) in (bounds or {}).items():
        if c not in cols:
            continue
        v = pd.to_numeric(design[c], errors="coerce").to_numpy(np.float64)
        mask = np.zeros(len(v), bool)
        if lo is not None:
            mask |= v < lo
        if hi is not None:
            mask |= v > hi
        if mask.any():
            k = np.flatnonzero(mask)
            rng = f"[{'-inf' if lo is None else f'{lo:g}'}, {'inf' if hi is None else f'{hi:g}'}]"
            said = ", ".join(f"{v[i]:g} at point {idx[i]}" for i in k[:3])
            raise DesignError(
                f"design column {c!r}: {said} outside its admissible range {rng} "
                f"({len(k)} point(s) in all) of {model}"
            )
    out = design.copy()
    out.index = pd.Index(idx.to_numpy(np.int64), name="point")
    return out


def _is_number(v) -> bool:
    if isinstance(v, bool):
        return False
    if isinstance(v, int | float | np.integer | np.floating):
        return True
    try:
        float(v)
    except (TypeError, ValueError):
        return False
    return True


def _design_hash(design: pd.DataFrame) -> str:
    h = hashlib.sha256()
    h.update(canonical_json([[c, str(design[c].dtype)] for c in design.columns]).encode())
    h.update(np.ascontiguousarray(design.index.to_numpy(np.int64)).tobytes())
    for c in design.columns:
        s = design[c]
        if pd.api.types.is_numeric_dtype(s) or pd.api.types.is_bool_dtype(s):
            h.update(np.ascontiguousarray(s.to_numpy()).tobytes())
        else:
            h.update("\x00".join(s.astype(str)).encode())
    return h.hexdigest()[:16]


def default_chunk_size(n_points: int) -> int:
    """Default chunk size: about ``sqrt(n_points)``, at least 16 and at most 512 points.

    Balances the fixed cost per chunk (a few ms on Dask) against idle workers at the end of the
    run and the work lost when a run is killed.  It depends only on the number of points (never
    on the workers), so a run restarted with other workers still matches its finished chunks.
    """
    return int(min(512, max(16, math.ceil(math.sqrt(n_points)))))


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


# --------------------------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------------------------


def _part_schema(outputs: list[str]) -> pa.Schema:
    fields = [pa.field("point", pa.int64()), pa.field("seed", pa.uint64())]
    fields += [pa.field(c, pa.float64()) for c in outputs]
    fields += [pa.field("status", pa.string()), pa.field("message", pa.string())]
    return pa.schema(fields)


def _chunk_path(parts: Path, k: int) -> Path:
    return parts / f"chunk-{k:06d}.parquet"


def _atomic_write_table(table: pa.Table, path: Path) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}")
    try:
        pq.write_table(table, tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _atomic_write_text(text: str, path: Path) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _write_part(parts: Path, k: int, result: dict, outputs: list[str], info: dict) -> None:
    schema = _part_schema(outputs)
    table = pa.table({f.name: result[f.name] for f in schema}, schema=schema)
    table = table.replace_schema_metadata({CHUNK_META_KEY: canonical_json(info).encode()})
    _atomic_write_table(table, _chunk_path(parts, k))


def _part_is_valid(path: Path, expected_rows: int, schema: pa.Schema) -> bool:
    try:
        md = pq.read_metadata(path)
        return (
            md.num_rows == expected_rows
            and md.schema.to_arrow_schema().remove_metadata().equals(schema)
        )
    except Exception:
        return False


def _remove_parts_dir(parts: Path) -> None:
    if not parts.exists():
        return
    for p in parts.iterdir():
        if p.name == RUN_FILE or p.name.startswith(("chunk-", ".chunk-", f".{RUN_FILE}")):
            p.unlink()
        else:
            raise StudyError(
                f"{str(parts)!r} holds a file {p.name!r} that the study runner did not write; "
                "remove it by hand"
            )
    parts.rmdir()


def load_study(path: str | os.PathLike) -> tuple[pd.DataFrame, dict]:
    """Read a finished study.

    Parameters
    ----------
    path:
        The ``.parquet`` file written by :func:`run_study`.

    Returns
    -------
    (pandas.DataFrame, dict)
        The results indexed by ``point`` (columns ``seed``, inputs, outputs, ``status``,
        ``message``) and the run's metadata: ``model`` (factory, kwargs, version_hash,
        model_hash, versions), ``design_hash``, ``settings`` (kind, outputs, seed, chunk_size,
        order_for_continuation), ``seed``, ``inputs``, ``outputs``, ``counts`` per status,
        ``chunks`` (total, failed, evaluated_last_session), ``sessions``, ``started_at``,
        ``finished_at``, ``elapsed_s`` (wall time of all sessions), ``model_s`` (time spent
        inside ``evaluate_chunk``, summed over chunks and workers), ``executor`` of the last
        session.
    """
    path = Path(path)
    if not path.exists():
        parts = _parts_dir(path)
        if parts.exists():
            raise StudyError(
                f"study {str(path)!r} is not finished (partial results in {str(parts)!r}); "
                "run the same command again to resume it"
            )
        raise StudyError(f"study file {str(path)!r} does not exist")
    table = pq.read_table(path)
    md = table.schema.metadata or {}
    if META_KEY not in md:
        raise StudyError(f"{str(path)!r} is a Parquet file but not a seatwin study (no metadata)")
    meta = json.loads(md[META_KEY])
    df = table.to_pandas().set_index("point")
    return df, meta


def _parts_dir(out: Path) -> Path:
    return out.with_name(out.name + ".parts")


# --------------------------------------------------------------------------------------------
# Progress
# --------------------------------------------------------------------------------------------


def _fmt_duration(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = int(round(s))
    if s < 60:
        return f"{s}s"
    if s < 3600:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s // 3600}h{(s % 3600) // 60:02d}m"


class _Progress:
    """One status line on stderr: points done, rate, time left (rewritten in place on a TTY)."""

    def __init__(self, total: int, done: int, enabled: bool, stream=None):
        self.total, self.done, self.enabled = total, done, enabled
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.interval = 0.25 if self.tty else 10.0
        self.t0 = time.monotonic()
        self.session_done = 0
        self.failed = 0
        self.last = -math.inf
        self.width = 0

    def add(self, n: int, failed: int) -> None:
        self.done += n
        self.session_done += n
        self.failed += failed
        if time.monotonic() - self.last >= self.interval:
            self._show()

    def _line(self) -> str:
        el = time.monotonic() - self.t0
        rate = self.session_done / el if el > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else math.inf
        pct = 100.0 * self.done / self.total if self.total else 100.0
        return (
            f"study: {self.done}/{self.total} points ({pct:.0f}%), {rate:.1f} points/s, "
            f"ETA {_fmt_duration(eta)}, {self.failed} not converged"
        )

    def _show(self, final: bool = False) -> None:
        if not self.enabled:
            return
        self.last = time.monotonic()
        line = self._line()
        if self.tty:
            self.stream.write("\r" + line.ljust(self.width) + ("\n" if final else ""))
            self.width = len(line)
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def note(self, text: str) -> None:
        if self.enabled:
            self.stream.write(f"study: {text}\n")
            self.stream.flush()

    def close(self) -> None:
        self._show(final=True)


# --------------------------------------------------------------------------------------------
# Executors
# --------------------------------------------------------------------------------------------


class _InProcess:
    name = "in-process"

    def __init__(self):
        self.address = None
        self.n_workers = 0

    def run(self, tasks, retries, on_done):
        for k, args in tasks:
            exc = None
            for _ in range(retries + 1):
                try:
                    res = _evaluate_chunk(*args)
                    exc = None
                    break
                except Exception as e:  # a crashing chunk is retried, then recorded as failed
                    exc = e
            if exc is None:
                on_done(k, res, None)
            else:
                on_done(k, None, f"chunk failed after {retries + 1} attempt(s): {_exc_text(exc)}")

    def close(self):
        pass


def local_cluster(workers: int):
    """A Dask ``LocalCluster`` of ``workers`` single-threaded worker processes on 127.0.0.1 and
    its ``Client``: ``(cluster, client)``; close both when done. No dashboard: the scheduler's
    small HTTP server (health, metrics) goes to a free loopback port instead of 8787, which
    another cluster may hold."""
    from distributed import Client, LocalCluster

    cluster = LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
        silence_logs=logging.ERROR,
    )
    return cluster, Client(cluster)


class _Dask:
    def __init__(self, workers: int | None, scheduler):
        from distributed import Client

        self.cluster = None
        self.own_client = True
        if scheduler is not None:
            if isinstance(scheduler, Client):
                self.client, self.own_client = scheduler, False
            else:
                try:
                    self.client = Client(scheduler, timeout="20s")
                except OSError as exc:
                    raise StudyError(
                        f"cannot connect to the Dask scheduler at {scheduler!r}: {exc}; check the "
                        "address (tcp://host:port) and that the scheduler is running"
                    ) from exc
            self.name = "scheduler"
        else:
            self.cluster, self.client = local_cluster(workers)
            self.name = "local-cluster"
        self.address = self.client.scheduler.address
        self.n_workers = len(self.client.scheduler_info(n_workers=-1).get("workers", {}))

    def run(self, tasks, retries, on_done):
        """Evaluate all chunks; chunks whose workers died are run again alone at the end.

        When a worker dies, Dask counts a failure against every task assigned to it, also the
        ones only queued behind the crashing chunk; so a chunk given up with ``KilledWorker`` is
        not necessarily guilty.  Those chunks are submitted again one at a time after the rest
        (a quarantine), and only a chunk that still kills its worker when running alone is
        recorded as failed.
        """
        token = uuid.uuid4().hex[:8]
        args_of = dict(tasks)
        killed = self._run_batch(list(args_of.items()), retries, on_done, token, True)
        for k in killed:
            self._run_batch([(k, args_of[k])], retries, on_done, f"{token}-alone", False)

    def _run_batch(self, tasks, retries, on_done, token, defer_killed) -> list[int]:
        from distributed import as_completed

        futures = {}
        for k, args in tasks:
            fut = self.client.submit(
                _evaluate_chunk,
                *args,
                key=f"seatwin-study-{token}-chunk-{k}",
                retries=retries,
                pure=False,
            )
            futures[fut] = k
        killed = []
        try:
            done = as_completed(list(futures), with_results=True, raise_errors=False)
            for fut, res in done:
                k = futures.pop(fut)
                if fut.status == "finished":
                    on_done(k, res, None)
                elif fut.status == "error":
                    exc = res if isinstance(res, BaseException) else fut.exception()
                    if type(exc).__name__ == "KilledWorker":
                        if defer_killed:
                            killed.append(k)
                        else:
                            msg = (
                                "chunk lost: the worker process evaluating it died each time it "
                                f"was tried, also when run alone (crash or out of memory): {exc}"
                            )
                            on_done(k, None, msg)
                    else:
                        msg = f"chunk failed after {retries + 1} attempt(s): {_exc_text(exc)}"
                        on_done(k, None, msg)
                else:
                    raise StudyError(
                        f"chunk {k} was {fut.status} (lost connection to the Dask scheduler?); "
                        "finished chunks are kept: run the same command again to resume"
                    )
                fut.release()
        finally:
            if futures:
                self.client.cancel(list(futures))
        return sorted(killed)

    def close(self):
        if self.own_client:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def _exc_text(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


# --------------------------------------------------------------------------------------------
# The runner
# --------------------------------------------------------------------------------------------


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def _compare_run(old: dict, new: dict, where: str) -> None:
    diffs = []
    for key in ("format", "version_hash", "design_hash", "n_points", "settings"):
        if old.get(key) != new.get(key):
            if key == "settings":
                for sk in sorted(set(old.get(key, {})) | set(new.get(key, {}))):
                    a, b = old.get(key, {}).get(sk), new.get(key, {}).get(sk)
                    if a != b:
                        diffs.append(f"{sk}: {a!r} there, {b!r} now")
            elif key == "version_hash":
                om, nm = old.get("model", {}), new.get("model", {})
                sub = [
                    f"model {mk} {om.get(mk)!r} there, {nm.get(mk)!r} now"
                    for mk in ("factory", "kwargs", "model_hash", "versions", "evaluator_hash")
                    if om.get(mk) != nm.get(mk)
                ]
                diffs += sub or [f"model version hash {old.get(key)!r} there, {new.get(key)!r} now"]
            else:
                what = {"design_hash": "design (hash of inputs and point ids)"}.get(key, key)
                diffs.append(f"{what}: {old.get(key)!r} there, {new.get(key)!r} now")
    if diffs:
        raise RunMismatchError(
            f"{where} holds a run of a different study ({'; '.join(diffs)}). "
            "Choose another output file (--out) or pass --overwrite (overwrite=True) to discard it."
        )


def run_study(
    spec: ModelSpec | str,
    design: pd.DataFrame,
    kind: str = "steady",
    outputs: Sequence[str] | None = None,
    out: str | os.PathLike = "study.parquet",
    chunk_size: int | None = None,
    workers: int | None = None,
    scheduler=None,
    seed: int = 0,
    progress: bool = True,
    order_for_continuation: bool | Sequence[str] = True,
    *,
    retries: int = 2,
    overwrite: bool = False,
) -> tuple[pd.DataFrame, dict]:
    """Evaluate a model at every point of a design; resumable, in-process or on Dask.

    Parameters
    ----------
    spec:
        The model, as a :class:`ModelSpec` or ``"module:callable"`` (no kwargs).
    design:
        One row per point; columns are model inputs (see :func:`validate_design`), the index
        holds point ids (unique non-negative integers; results and seeds are keyed by them).
    kind:
        One of :data:`KINDS`.
    outputs:
        Outputs to compute (default: all ``output_names`` of the model).
    out:
        Result Parquet file.  Finished chunks go to ``<out>.parts/`` until the end.
    chunk_size:
        Points per chunk (default :func:`default_chunk_size`).  Chunks are the unit of work, of
        warm starting and of resumption.
    workers:
        ``0``: evaluate in this process.  ``N > 0``: start a Dask ``LocalCluster`` with ``N``
        single-threaded worker processes on 127.0.0.1 and close it at the end.  ``None``
        (default): in-process when the remaining work is a single chunk, otherwise a local
        cluster with one worker per core.
    scheduler:
        Address (``"tcp://host:port"``) of a running Dask scheduler, or a ``distributed.Client``;
        excludes ``workers``.  Its workers must be able to import the model factory.
    seed:
        Run seed; point ``p`` gets seed ``SeedSequence(seed, spawn_key=(p,))`` (see
        :func:`point_seeds`).
    progress:
        Show points done, rate and time left on stderr.
    order_for_continuation:
        How each chunk is ordered for warm starts (see :func:`continuation_order`).
    retries:
        Extra attempts for a chunk whose evaluation raises (worker deaths are retried by Dask
        independently); after that every point of the chunk is recorded as failed.
    overwrite:
        Discard an existing result or partial run at ``out`` instead of resuming/refusing.

    Returns
    -------
    (pandas.DataFrame, dict)
        As :func:`load_study` of ``out``.

    Raises
    ------
    DesignError
        Malformed design.
    RunMismatchError
        ``out`` holds a (partial) run of another model, design or settings.
    StudyError
        Other invalid arguments, a model that cannot be built, a lost scheduler.
    """
    t_start = time.monotonic()
    spec = as_spec(spec)
    if kind not in KINDS:
        raise StudyError(f"kind must be one of {list(KINDS)}, got {kind!r}")
    if workers is not None and scheduler is not None:
        raise StudyError("give either workers (local cluster) or scheduler (existing), not both")
    if workers is not None and (not isinstance(workers, int) or workers < 0):
        raise StudyError(f"workers must be an integer >= 0, got {workers!r}")
    if not isinstance(seed, int | np.integer) or seed < 0:
        raise StudyError(f"seed must be a non-negative integer, got {seed!r}")
    seed = int(seed)
    if not isinstance(retries, int) or retries < 0:
        raise StudyError(f"retries must be an integer >= 0, got {retries!r}")
    if not isinstance(order_for_continuation, bool):
        order_for_continuation = [str(c) for c in order_for_continuation]

    # Build the model here once: validates the factory and the design before any work.
    ev = get_evaluator(spec)
    model_name = spec.factory
    input_names = list(ev.input_names)
    output_names = list(ev.output_names)
    kinds = getattr(ev, "kinds", None)
    if kinds is not None and kind not in kinds:
        raise StudyError(
            f"model {model_name!r} does not support kind {kind!r}; it supports {kinds}"
        )
    design = validate_design(
        design,
        input_names,
        list(getattr(ev, "required_inputs", ()) or ()),
        model_name,
        text_inputs=getattr(ev, "text_inputs", None),
        bounds=getattr(ev, "input_bounds", None),
    )
    if outputs is None:
        outputs = output_names
    outputs = [str(o) for o in ([outputs] if isinstance(outputs, str) else outputs)]
    if not outputs:
        raise StudyError("no outputs requested")
    unknown = [o for o in outputs if o not in output_names]
    if unknown:
        raise StudyError(
            f"output(s) {unknown} are not outputs of {model_name!r}; "
            f"its outputs are: {', '.join(output_names)}"
        )
    dup = sorted({o for o in outputs if outputs.count(o) > 1})
    clash = [o for o in outputs if o in design.columns or o in RESERVED]
    if dup or clash:
        raise StudyError(f"outputs {dup + clash} are repeated or clash with input/result columns")
    if isinstance(order_for_continuation, list):
        continuation_order(design.iloc[:0], order_for_continuation)  # validates the names

    n = len(design)
    if chunk_size is None:
        chunk_size = default_chunk_size(n)
    if not isinstance(chunk_size, int | np.integer) or chunk_size < 1:
        raise StudyError(f"chunk_size must be an integer >= 1, got {chunk_size!r}")
    chunk_size = int(chunk_size)
    n_chunks = math.ceil(n / chunk_size)

    model_hash = _model_hash_of(ev)
    run_meta = {
        "format": FORMAT,
        "version_hash": spec.version_hash(model_hash),
        "design_hash": _design_hash(design),
        "n_points": n,
        "settings": {
            "kind": kind,
            "outputs": outputs,
            "seed": seed,
            "chunk_size": chunk_size,
            "order_for_continuation": order_for_continuation,
        },
        "model": {**spec.to_dict(), "versions": spec.versions(), "evaluator_hash": model_hash},
        "inputs": list(design.columns),
        "started_at": _now(),
        "sessions": 1,
        "elapsed_s": 0.0,
    }

    out = Path(out)
    parts = _parts_dir(out)
    if overwrite:
        if out.exists():
            out.unlink()
        _remove_parts_dir(parts)
    if out.exists():
        try:
            _, old = load_study(out)
        except Exception as exc:
            raise RunMismatchError(
                f"{str(out)!r} exists and is not a readable seatwin study ({exc}); choose another "
                "output file (--out) or pass --overwrite (overwrite=True) to replace it"
            ) from None
        old_cmp = {**old, "version_hash": old.get("model", {}).get("version_hash")}
        _compare_run(old_cmp, run_meta, repr(str(out)))
        if parts.exists():
            _remove_parts_dir(parts)  # left over from a run killed after consolidating
        if progress:
            print(f"study: {str(out)!r} is already complete", file=sys.stderr)
        return load_study(out)

    parts.mkdir(parents=True, exist_ok=True)
    run_file = parts / RUN_FILE
    if run_file.exists():
        try:
            old = json.loads(run_file.read_text())
        except ValueError:
            raise RunMismatchError(
                f"{str(run_file)!r} is unreadable; pass --overwrite (overwrite=True) to restart"
            ) from None
        _compare_run(old, run_meta, repr(str(parts)))
        run_meta["started_at"] = old.get("started_at", run_meta["started_at"])
        run_meta["sessions"] = int(old.get("sessions", 0)) + 1
        run_meta["elapsed_s"] = float(old.get("elapsed_s", 0.0))
    _atomic_write_text(json.dumps(run_meta, indent=1), run_file)
    stale = [*parts.iterdir(), *out.parent.glob(f".{out.name}.tmp-*")]
    for p in stale:  # temporary files of a killed session
        if p.name.startswith(".") and ".tmp-" in p.name:
            p.unlink(missing_ok=True)

    schema = _part_schema(outputs)
    bounds = [(k * chunk_size, min(n, (k + 1) * chunk_size)) for k in range(n_chunks)]
    todo = []
    for k, (a, b) in enumerate(bounds):
        path = _chunk_path(parts, k)
        if path.exists() and _part_is_valid(path, b - a, schema):
            continue
        if path.exists():
            log.warning("recomputing unreadable chunk file %s", path)
            path.unlink()
        todo.append(k)
    done_points = n - sum(bounds[k][1] - bounds[k][0] for k in todo)

    if scheduler is not None:
        executor = _Dask(None, scheduler)
    elif workers == 0 or (workers is None and len(todo) <= 1):
        executor = _InProcess()
    else:
        n_workers = workers or min(os.cpu_count() or 1, len(todo))
        executor = _Dask(n_workers, None)

    prog = _Progress(n, done_points, progress)
    if executor.name == "scheduler" and executor.n_workers == 0 and todo:
        prog.note(f"the scheduler at {executor.address} has no workers yet; waiting for some")
    if done_points:
        prog.note(f"resuming {str(out)!r}: {n_chunks - len(todo)}/{n_chunks} chunks already done")

    spec_key = spec.cache_key()
    tasks = (
        (
            k,
            (
                spec_key,
                design.iloc[bounds[k][0] : bounds[k][1]],
                kind,
                outputs,
                seed,
                order_for_continuation,
            ),
        )
        for k in todo
    )
    failed_chunks: list[int] = []

    def on_done(k: int, res, error: str | None) -> None:
        a, b = bounds[k]
        if error is not None:
            result = _failed_chunk(design.index.to_numpy()[a:b], seed, outputs, error)
            info = {"error": error}
            failed_chunks.append(k)
            log.warning("chunk %d: %s", k, error)
        else:
            result, info = res
            if info.get("model_hash") != model_hash:
                raise StudyError(
                    f"a worker (pid {info.get('pid')}) built model {model_name!r} with model "
                    f"hash {info.get('model_hash')!r}, this process with {model_hash!r}: the "
                    "workers' software differs from this process's; update them and rerun"
                )
        _write_part(parts, k, result, outputs, info)
        prog.add(b - a, int((result["status"] != "converged").sum()))

    try:
        executor.run(tasks, retries, on_done)
    finally:
        executor.close()
        elapsed = run_meta["elapsed_s"] + time.monotonic() - t_start
        if run_file.exists():
            _atomic_write_text(json.dumps({**run_meta, "elapsed_s": elapsed}, indent=1), run_file)
    prog.close()

    # Consolidate
    tables = []
    model_s = 0.0
    for k in range(n_chunks):
        t = pq.read_table(_chunk_path(parts, k))
        info = json.loads((t.schema.metadata or {}).get(CHUNK_META_KEY, b"{}"))
        if "error" in info and k not in failed_chunks:
            failed_chunks.append(k)
        model_s += float(info.get("model_s", 0.0))
        tables.append(t.replace_schema_metadata(None))
    res = pa.concat_tables(tables).to_pandas().set_index("point")
    if not res.index.equals(design.index):
        raise StudyError(  # cannot happen unless someone edits the parts directory
            f"chunk files in {str(parts)!r} do not hold exactly the design's points; "
            "rerun with --overwrite"
        )
    df = pd.concat([res[["seed"]], design, res[[*outputs, "status", "message"]]], axis=1)
    counts = {s: int((df["status"] == s).sum()) for s in STATUSES}
    meta = {
        "format": FORMAT,
        "model": {**run_meta["model"], "version_hash": run_meta["version_hash"]},
        "design_hash": run_meta["design_hash"],
        "n_points": n,
        "inputs": run_meta["inputs"],
        "outputs": outputs,
        "seed": seed,
        "settings": run_meta["settings"],
        "counts": counts,
        "chunks": {
            "total": n_chunks,
            "evaluated_last_session": len(todo),
            "failed": sorted(failed_chunks),
        },
        "executor": {
            "kind": executor.name,
            "workers": executor.n_workers,
            "address": executor.address,
        },
        "sessions": run_meta["sessions"],
        "started_at": run_meta["started_at"],
        "finished_at": _now(),
        "elapsed_s": round(run_meta["elapsed_s"] + time.monotonic() - t_start, 3),
        "model_s": round(model_s, 3),
        "python": sys.version.split()[0],
    }
    table = pa.Table.from_pandas(df.reset_index(), preserve_index=False)
    table = table.replace_schema_metadata(
        {**(table.schema.metadata or {}), META_KEY: json.dumps(meta).encode()}
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    _atomic_write_table(table, out)
    _remove_parts_dir(parts)
    return load_study(out)
