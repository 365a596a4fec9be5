"""The study's files: the finished chunks (``OUT.parts/chunk-*.parquet``, written atomically so
a killed run loses nothing it finished) and the consolidated Parquet file with its metadata
(:func:`load_study`).
"""

from __future__ import annotations

import json
import os
import uuid
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from seatwin.assembly.evaluation import StudyError, canonical_json

from .protocol import CHUNK_META_KEY, META_KEY, RUN_FILE

__all__ = [
    "load_study",
]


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
