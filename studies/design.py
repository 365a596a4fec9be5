"""Designs of batch studies: the tables of points a study evaluates, their reading and their
checks, and the per-point seeds and continuation order.

Designs are pandas DataFrames, one row per point (index: point ids), one column per model input
(parameters by dotted name, operating conditions) in SI units: Latin hypercubes
(:func:`lhs_design`), Sobol' sequences (:func:`sobol_design`), full factorials and their
crossing with levels (:func:`cross_design`), or CSV files (:func:`read_design_csv`).
:func:`validate_design` checks a design against a model's inputs, required inputs, text inputs
and admissible ranges before any point is evaluated; every error names the column and the
points or lines.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Mapping, Sequence
from itertools import product
from pathlib import Path

import numpy as np
import pandas as pd
from seatwin.assembly.evaluation import StudyError

__all__ = [
    "RESERVED",
    "DesignError",
    "continuation_order",
    "cross_design",
    "full_factorial",
    "lhs_design",
    "point_seeds",
    "read_design_csv",
    "sobol_design",
    "validate_design",
]

#: Columns the runner adds; a design or model may not use these names.
RESERVED = ("point", "seed", "status", "message")


class DesignError(StudyError):
    """The design table is malformed; the message names the column and row/point."""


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
                f"design column {c!r} of {model} must hold numbers, got {said}; give a "
                "number in the input's unit"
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
