"""The study's files: the finished chunks (``OUT.parts/chunk-*.parquet``, written atomically so
a killed run loses nothing it finished) and the consolidated Parquet file with its metadata
(:func:`load_study`).

Columns: ``point`` (int64), ``seed`` (uint64), the inputs, one column per output, ``status``
and ``message`` (strings).  A scalar output is a float64 column.  An array-valued output
(declared by the evaluator, see :func:`seatwin.studies.protocol.array_outputs`) is a
``list<double>`` column: each cell holds the point's array flattened in row-major order, or
is null (no value: a point that did not converge, of an output whose length varies).  Such a
study has the format ``seatwin.study/2`` and its metadata lists the array outputs under
``arrays`` (``{output: {"shape": [...], "axis": name}}``, ``null`` for a length that varies);
:func:`load_study` gives the cells back as numpy arrays of their shape and
:func:`stack_output` stacks a fixed-shape output into one array.  A study with scalar outputs
only has the format ``seatwin.study/1`` and no ``arrays`` entry.
"""

from __future__ import annotations

import json
import os
import uuid
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from seatwin.assembly.evaluation import StudyError, canonical_json

from .protocol import CHUNK_META_KEY, FORMATS, META_KEY, RUN_FILE, ArrayOutput

__all__ = [
    "load_study",
    "stack_output",
]

#: Arrow type of an array-valued output's column (one flattened array per point)
ARRAY_TYPE = pa.list_(pa.float64())


# --------------------------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------------------------


def _part_schema(outputs: list[str], arrays: dict | None = None) -> pa.Schema:
    arrays = arrays or {}
    fields = [pa.field("point", pa.int64()), pa.field("seed", pa.uint64())]
    fields += [pa.field(c, ARRAY_TYPE if c in arrays else pa.float64()) for c in outputs]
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


def _list_array(cells) -> pa.Array:
    """An array output's cells (flattened float64 arrays, ``None`` for no value) as an Arrow
    ``list<double>`` array."""
    lengths = np.array([0 if c is None else len(c) for c in cells], dtype=np.int64)
    offsets = np.zeros(len(cells) + 1, dtype=np.int32)
    np.cumsum(lengths, out=offsets[1:])
    filled = [c for c in cells if c is not None]
    values = np.concatenate(filled) if filled else np.empty(0)
    nulls = np.array([c is None for c in cells], dtype=bool)
    return pa.ListArray.from_arrays(
        pa.array(offsets, pa.int32()),
        pa.array(values, pa.float64()),
        type=ARRAY_TYPE,
        mask=pa.array(nulls) if nulls.any() else None,
    )


def _write_part(
    parts: Path, k: int, result: dict, outputs: list[str], info: dict, arrays: dict | None = None
) -> None:
    schema = _part_schema(outputs, arrays)
    cols = {
        f.name: _list_array(result[f.name]) if f.type == ARRAY_TYPE else result[f.name]
        for f in schema
    }
    table = pa.table(cols, schema=schema)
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
        ``message``) and the run's metadata: ``format``, ``model`` (factory, kwargs,
        version_hash, model_hash, versions), ``design_hash``, ``settings`` (kind, outputs,
        seed, chunk_size, order_for_continuation), ``seed``, ``inputs``, ``outputs``, ``counts``
        per status, ``chunks`` (total, failed, evaluated_last_session), ``sessions``,
        ``started_at``, ``finished_at``, ``elapsed_s`` (wall time of all sessions), ``model_s``
        (time spent inside ``evaluate_chunk``, summed over chunks and workers), ``executor`` of
        the most recent run of the study; with array-valued outputs, ``arrays``
        (``{output: {"shape": [...], "axis": name}}``).

        A scalar output's column is float64.  An array output's column holds one float64
        numpy array of the declared shape per point (the length of a ``None`` dimension is
        the point's own), all NaN at a point that did not converge, or ``None`` at such a point
        for an output whose length varies.  :func:`stack_output` makes one array of a
        fixed-shape output.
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
    fmt = meta.get("format", FORMATS[0])
    if fmt not in FORMATS:
        raise StudyError(
            f"{str(path)!r} is a study of format {fmt!r}; this seatwin reads {list(FORMATS)} "
            "(a newer seatwin wrote it?)"
        )
    df = table.to_pandas().set_index("point")
    for name, d in (meta.get("arrays") or {}).items():
        df[name] = _cells(df[name], ArrayOutput.from_json(d))
    return df, meta


def _cells(col: pd.Series, decl: ArrayOutput) -> pd.Series:
    """A ``list<double>`` column read back: one array of the declared shape per point."""
    shape = tuple(-1 if d is None else d for d in decl.shape)
    cells = np.empty(len(col), dtype=object)
    for i, v in enumerate(col.to_numpy(dtype=object)):
        cells[i] = None if v is None else np.array(v, dtype=np.float64).reshape(shape)
    return pd.Series(cells, index=col.index, name=col.name, dtype=object)


def stack_output(results: pd.DataFrame, name: str, meta: dict | None = None) -> np.ndarray:
    """A fixed-shape array output of a study as one ``(n_points, *shape)`` array.

    Parameters
    ----------
    results:
        The frame of :func:`load_study` (or of ``run_study``), or rows of it.
    name:
        The output.
    meta:
        The study's metadata; when given, the shape is the declared one (also for no rows) and
        an output that is not a fixed-shape array is refused.

    Returns
    -------
    numpy.ndarray
        Float64, rows in the order of ``results`` (NaN rows at points that did not converge).

    Raises
    ------
    StudyError
        ``name`` is not a column, not an array output, or its arrays differ in shape (a
        series whose length varies: read its cells instead).
    """
    if name not in results.columns:
        raise StudyError(f"the study has no column {name!r}")
    shape = None
    if meta is not None:
        d = (meta.get("arrays") or {}).get(name)
        if d is None:
            raise StudyError(f"output {name!r} of the study is not an array output")
        decl = ArrayOutput.from_json(d)
        if not decl.fixed:
            raise StudyError(
                f"output {name!r} has shape {decl.text()}, a length that varies per point: "
                f"read its cells (results[{name!r}]) instead of stacking them"
            )
        shape = decl.shape
    cells = results[name].to_numpy(dtype=object)
    if len(cells) == 0:
        return np.empty((0, *(shape or ())))
    arrays = []
    for point, v in zip(results.index, cells, strict=True):
        if not isinstance(v, np.ndarray):
            raise StudyError(
                f"output {name!r} has no array at point {point} ({v!r}); only a fixed-shape "
                "array output can be stacked"
            )
        arrays.append(v)
    shapes = sorted({a.shape for a in arrays})
    if len(shapes) > 1 or (shape is not None and shapes[0] != shape):
        raise StudyError(
            f"output {name!r} has arrays of different shapes {shapes[:4]}; only a fixed-shape "
            "array output can be stacked"
        )
    return np.stack(arrays).astype(np.float64, copy=False)


def _parts_dir(out: Path) -> Path:
    return out.with_name(out.name + ".parts")
