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
``output_names`` and ``evaluate_chunk``.  An output is one number per point unless the
evaluator declares it array-valued (``output_shapes``: one value per cylinder, a time series
with its time vector named in ``output_axes``); such an output is a ``list<double>`` column of
the result file and comes back as one numpy array per point (see :func:`load_study` and
:func:`stack_output`).  :mod:`seatwin.studies.testing` has analytic examples of both.  The
designs, the protocol, the worker side, the executors and the files are the package's other
modules (see :mod:`seatwin.studies`).
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import sys
import time
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from seatwin.assembly.evaluation import ModelSpec, StudyError, canonical_json

from .design import (
    RESERVED,
    DesignError,
    continuation_order,
    cross_design,
    full_factorial,
    lhs_design,
    point_seeds,
    read_design_csv,
    sobol_design,
    validate_design,
)
from .executors import _Dask, _InProcess, _Progress, local_cluster
from .protocol import (
    CHUNK_META_KEY,
    FORMAT,
    FORMAT_ARRAYS,
    KINDS,
    META_KEY,
    RUN_FILE,
    STATUSES,
    Evaluator,
    EvaluatorContractError,
    RunMismatchError,
    array_outputs,
)
from .storage import (
    _atomic_write_table,
    _atomic_write_text,
    _chunk_path,
    _part_is_valid,
    _part_schema,
    _parts_dir,
    _remove_parts_dir,
    _write_part,
    load_study,
    stack_output,
)
from .workers import _failed_chunk, _model_hash_of, as_spec, get_evaluator

# the package API is also importable from here (seatwin.studies.runner was the whole runner)
__all__ = [
    "KINDS",
    "STATUSES",
    "DesignError",
    "Evaluator",
    "EvaluatorContractError",
    "ModelSpec",
    "RunMismatchError",
    "StudyError",
    "as_spec",
    "continuation_order",
    "cross_design",
    "default_chunk_size",
    "full_factorial",
    "get_evaluator",
    "lhs_design",
    "load_study",
    "local_cluster",
    "point_seeds",
    "read_design_csv",
    "run_study",
    "sobol_design",
    "stack_output",
    "validate_design",
]

log = logging.getLogger("seatwin.study")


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
# The runner
# --------------------------------------------------------------------------------------------


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def _compare_run(old: dict, new: dict, where: str) -> None:
    diffs = []
    for key in ("format", "version_hash", "design_hash", "n_points", "settings", "arrays"):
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
                what = {
                    "design_hash": "design (hash of inputs and point ids)",
                    "arrays": "array outputs (shapes, axes)",
                }.get(key, key)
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
        Outputs to compute (default: the model's ``default_outputs``, else all its
        ``output_names``).  An array output whose samples have an axis (``output_axes``) needs
        that axis among them.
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
    arrays = array_outputs(ev)  # checked when the model was built
    if outputs is None:
        outputs = list(getattr(ev, "default_outputs", None) or output_names)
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
    arrays = {o: arrays[o] for o in outputs if o in arrays}
    no_axis = [
        (o, a.axis) for o, a in arrays.items() if a.axis is not None and a.axis not in outputs
    ]
    if no_axis:
        raise StudyError(
            "; ".join(
                f"output {o!r} is sampled over {ax!r}: ask for {ax!r} too" for o, ax in no_axis
            )
        )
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
    if arrays:  # a study with scalar outputs only keeps the first format, unchanged
        run_meta["format"] = FORMAT_ARRAYS
        run_meta["arrays"] = {o: a.to_json() for o, a in arrays.items()}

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

    schema = _part_schema(outputs, arrays)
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
            result = _failed_chunk(design.index.to_numpy()[a:b], seed, outputs, error, arrays)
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
        _write_part(parts, k, result, outputs, info, arrays)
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
    pids = []
    for k in range(n_chunks):
        t = pq.read_table(_chunk_path(parts, k))
        info = json.loads((t.schema.metadata or {}).get(CHUNK_META_KEY, b"{}"))
        if "error" in info and k not in failed_chunks:
            failed_chunks.append(k)
        model_s += float(info.get("model_s", 0.0))
        pids.append(info.get("pid"))
        tables.append(t.replace_schema_metadata(None))
    whole = pa.concat_tables(tables)
    res = whole.to_pandas().set_index("point")
    if not res.index.equals(design.index):
        raise StudyError(  # cannot happen unless someone edits the parts directory
            f"chunk files in {str(parts)!r} do not hold exactly the design's points; "
            "rerun with --overwrite"
        )
    df = pd.concat([res[["seed"]], design, res[[*outputs, "status", "message"]]], axis=1)
    counts = {s: int((df["status"] == s).sum()) for s in STATUSES}
    meta = {
        "format": run_meta["format"],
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
            # the process that evaluated each chunk (None: a failed chunk)
            "pids": pids,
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
    if arrays:
        meta["arrays"] = run_meta["arrays"]
    table = pa.Table.from_pandas(df.reset_index(), preserve_index=False)
    for o in arrays:  # the chunks' list<double> columns as they are (points in design order)
        i = table.schema.get_field_index(o)
        table = table.set_column(i, pa.field(o, whole.schema.field(o).type), whole.column(o))
    table = table.replace_schema_metadata(
        {**(table.schema.metadata or {}), META_KEY: json.dumps(meta).encode()}
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    _atomic_write_table(table, out)
    _remove_parts_dir(parts)
    return load_study(out)
