"""Labelled datasets of the DG1-DG3 designs in the recordings format (seed paper Section 7.2).

:func:`generate_dataset` writes, into a folder ``DIR``:

- ``DIR/design/<case>.csv`` and ``DIR/design/composition.csv``: the design, written first;
- ``DIR/runs/<case>.parquet``: the batch runner's results (noise-free values, per-sample status
  and message, seeds); while a case runs, its finished chunks are in ``<case>.parquet.parts/``,
  so a killed run started again with the same arguments resumes;
- ``DIR/dataset/case=<case>/part-0.parquet``: the dataset, partitioned by case: one row per
  converged sample in the recordings format (:mod:`seatwin.models.recordings`, the engine's
  schema :func:`~seatwin.models.engine_recordings.engine_recording_schema`): ``id``
  (``<case>-<point>``), the conditions ``load_pct`` [%] and ``ambient_T`` [K], every channel
  as **measured** (the sensor model below), ``<channel>_true`` the noise-free value, and the
  labels ``condition`` (healthy / anomalous), ``fault`` (ev_leak / iv_leak / ev_iv_leak, empty
  when healthy), ``cylinder`` (1..n, empty when healthy), ``ev_leak_mm``, ``iv_leak_mm`` [mm],
  ``severity`` (the FMECA step label of the larger leak), ``class``, ``sample`` (the point id
  in the case's design), ``seed`` (the sample's noise seed), ``converged`` (true) and
  ``message`` (empty). Any slice of it (a
  partition file, a filtered table) is a valid recordings file;
- ``DIR/failed.parquet`` (only when some sample did not converge): those samples with their
  design row, ``converged`` false and the solver's ``message``; they are counted in the summary;
- ``DIR/metadata.json``: the summary (counts per case and class, converged and failed), model
  version (hash of the engine folder's files and the parameter file; seatwin's version and a
  hash of its sources), seeds, the design files and their hashes, the sensor model, the
  runner's metadata per case, wall and model times. The same JSON is in every partition's
  Parquet schema metadata (key ``seatwin.dataset``).

**Sensor model** (:func:`measure`): each channel's measured value is the noise-free value plus
an optional bias plus Gaussian noise at the channel's declared standard uncertainty sigma
(``sensors.csv``: the shop trial's u_meas interpolated in load, or a fixed value), from
``numpy.random.default_rng(seed)`` with the sample's seed (the runner's
``SeedSequence(run seed, spawn_key=(point,))``), one standard normal draw per channel in the
schema's channel order. A sample's noise therefore depends only on the run seed and its point.

:func:`read_dataset` reads the folder back as :class:`~seatwin.models.recordings.Recordings`
(labels in ``.labels``).
"""

from __future__ import annotations

import json
import os
import time
import uuid
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from seatwin.models.engine_recordings import engine_recording_schema
from seatwin.models.recordings import Recordings, RecordingSchema, read_recordings
from seatwin.studies import ModelSpec, local_cluster, run_study

from .design import CASES, LOADS, build_design, composition, write_design
from .fmeca import check_fmeca, load_fmeca

FORMAT = "seatwin.dataset/1"
META_KEY = b"seatwin.dataset"
#: label columns in the order they are written
LABELS = (
    "condition",
    "fault",
    "cylinder",
    "ev_leak_mm",
    "iv_leak_mm",
    "severity",
    "class",
    "sample",
    "seed",
    "converged",
    "message",
)


def measure(
    true: pd.DataFrame,
    conditions: pd.DataFrame,
    seeds: np.ndarray,
    schema: RecordingSchema,
    bias: dict[str, float] | None = None,
) -> pd.DataFrame:
    """Measured values: ``true + bias + sigma z``, z ~ N(0, 1) from ``default_rng(seed)`` of
    each row, one draw per channel of ``true`` in the schema's channel order; sigma the
    channel's declared uncertainty at the row's conditions [channel unit]; ``bias``
    {channel: value [channel unit]} (default none)."""
    channels = [c for c in schema.channel_names if c in true.columns]
    extra = [c for c in true.columns if c not in channels]
    if extra:
        raise ValueError(f"measure: {extra} are not channels of {schema.name or 'the schema'}")
    unknown = [c for c in (bias or {}) if c not in channels]
    if unknown:
        raise ValueError(f"measure: bias given for {unknown}, which are not measured channels")
    n = len(true)
    z = np.empty((n, len(channels)))
    for i, s in enumerate(np.asarray(seeds, dtype=np.uint64)):
        z[i] = np.random.default_rng(int(s)).standard_normal(len(channels))
    sigma = np.column_stack([schema.channel(c).sigma_for(conditions) for c in channels])
    b = np.array([float((bias or {}).get(c, 0.0)) for c in channels])
    out = true[channels].to_numpy(float) + b + sigma * z
    return pd.DataFrame(out, index=true.index, columns=channels)


def _atomic_parquet(table: pa.Table, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}")
    try:
        pq.write_table(table, tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _atomic_text(text: str, path: Path) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def dataset_frame(
    case: str, res: pd.DataFrame, schema: RecordingSchema, bias: dict | None = None
) -> pd.DataFrame:
    """The dataset rows of one case from the runner's results (every sample; values NaN where
    it did not converge)."""
    channels = [c for c in schema.channel_names if c in res.columns]
    conv = (res["status"] == "converged").to_numpy()
    conditions = res[["load_pct", "ambient_T"]]
    true = res[channels]
    meas = measure(true, conditions, res["seed"].to_numpy(np.uint64), schema, bias)
    df = pd.DataFrame(index=res.index)
    df["id"] = [f"{case}-{int(p):06d}" for p in res.index]
    df["load_pct"] = res["load_pct"].to_numpy(float)
    df["ambient_T"] = res["ambient_T"].to_numpy(float)
    for c in channels:
        df[c] = meas[c].to_numpy()
    for c in channels:
        df[f"{c}_true"] = true[c].to_numpy(float)
    for c in ("condition", "fault", "cylinder", "ev_leak_mm", "iv_leak_mm", "severity", "class"):
        df[c] = res[c].to_numpy()
    # docs/recordings.md: a healthy row's fault and cylinder are empty
    df["fault"] = np.where(df["fault"] == "none", "", df["fault"].astype(str))
    cyl = df["cylinder"].to_numpy(np.int64)
    df["cylinder"] = pd.array(np.where(cyl > 0, cyl, 0), dtype="Int64")
    df.loc[cyl == 0, "cylinder"] = pd.NA
    df["sample"] = res.index.to_numpy(np.int64)
    df["seed"] = res["seed"].to_numpy(np.uint64)
    df["converged"] = conv
    df["message"] = res["message"].astype(str).to_numpy()
    df["case"] = case
    return df.reset_index(drop=True)


def _hash_file(path: Path) -> str:
    import hashlib

    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def generate_dataset(
    folder: str | Path,
    cases=CASES,
    out: str | Path = "out/dataset",
    samples: int | None = None,
    seed: int = 0,
    workers: int | None = None,
    scheduler=None,
    parameter_file: str | Path | None = "calibrated",
    progress: bool = True,
    design_only: bool = False,
    bias: dict[str, float] | None = None,
    chunk_size: int | None = None,
    factory: str = "seatwin.scenarios.evaluate:dataset_evaluator",
    factory_kwargs: dict | None = None,
    loads=None,
) -> dict:
    """Design, evaluate and write the datasets of ``cases`` (see the module docstring); returns
    the summary (``metadata.json``).

    ``folder``: the engine's model folder; ``parameter_file``: a parameter file, ``"calibrated"``
    (the folder's ``parameters_calibrated.csv``, the trusted model; default) or None (the
    folder's ``parameters.csv``); ``samples``: scale the design to N samples in all (None: the
    full ~80,000); ``workers``/``scheduler``: as :func:`~seatwin.studies.run_study`
    (None: this process for one chunk, else a local cluster); ``bias``: sensor bias per channel;
    ``chunk_size``: design rows per runner chunk (default: the runner's); ``factory``: the
    evaluator (default the engine's; the pipeline's tests use the analytic stand-in
    ``seatwin.scenarios.testing:analytic_evaluator``) with extra ``factory_kwargs``;
    ``loads``: only these of the four loads (quick runs).
    """
    t0 = time.monotonic()
    folder = Path(folder).resolve()
    if parameter_file == "calibrated":
        parameter_file = folder / "parameters_calibrated.csv"
    if parameter_file is not None:
        parameter_file = Path(parameter_file).resolve()
        if not parameter_file.exists():
            raise ValueError(f"parameter file {str(parameter_file)!r} does not exist")
    cases = [c for c in CASES if c in set(cases)]
    if not cases:
        raise ValueError(f"no case to generate; the cases are {', '.join(CASES)}")
    out = Path(out)
    schema = engine_recording_schema(folder)
    modes = load_fmeca(folder / "fmeca.csv")
    check_fmeca(modes, _parameter_names(folder), schema.channel_names, str(folder / "fmeca.csv"))
    designs = build_design(modes, cases, samples, seed, loads=LOADS if loads is None else loads)
    # the design first: refuse to resume over another one
    design_dir = out / "design"
    for case, d in designs.items():
        p = design_dir / f"{case}.csv"
        if p.exists():
            old = pd.read_csv(p)
            new = d.reset_index()
            same = list(old.columns) == list(new.columns) and len(old) == len(new)
            if same:
                same = all(
                    np.array_equal(old[c].to_numpy(), new[c].to_numpy())
                    if pd.api.types.is_numeric_dtype(new[c])
                    else (old[c].astype(str) == new[c].astype(str)).all()
                    for c in new.columns
                )
            if not same:
                raise ValueError(
                    f"{p} holds another design (other --samples, --seed or case); choose "
                    "another --out or remove the folder"
                )
    write_design(designs, design_dir)
    summary = {
        "format": FORMAT,
        "engine": folder.name,
        "parameter_file": None if parameter_file is None else str(parameter_file),
        "seed": int(seed),
        "samples_requested": samples,
        "loads": [float(x) for x in (LOADS if loads is None else loads)],
        "cases": cases,
        "design": {
            case: {
                "file": f"design/{case}.csv",
                "sha256_16": _hash_file(design_dir / f"{case}.csv"),
            }
            for case in designs
        },
        "composition": composition(designs).to_dict(orient="records"),
        "sensor_model": {
            "noise": "Gaussian, sigma = the channel's declared uncertainty (sensors.csv)",
            "seed": "numpy default_rng(SeedSequence(seed, spawn_key=(point,))) per sample",
            "bias": dict(bias or {}),
        },
    }
    if design_only:
        return summary
    from .evaluate import code_version, files_hash

    kwargs = {"folder": str(folder), "parameter_file": None}
    if parameter_file is not None:
        kwargs["parameter_file"] = str(parameter_file)
    spec = ModelSpec(
        factory, {**kwargs, **(factory_kwargs or {})}, model_hash=files_hash(folder, parameter_file)
    )
    summary["model_version"] = {
        "files_sha256_16": files_hash(folder, parameter_file),
        "code": code_version(),
    }
    summary["counts"], summary["runs"] = {}, {}
    failed_frames = []
    cluster = None
    if scheduler is None and workers:
        # one local cluster for every case: each worker keeps its evaluator, and with it the
        # anchors it solved, from one case to the next
        cluster, scheduler = local_cluster(int(workers))
    try:
        for case in cases:
            failed = _generate_case(
                case, designs[case], spec, out, schema, bias, summary,
                None if cluster is not None else workers, scheduler,
                seed, progress, chunk_size,
            )  # fmt: skip
            if failed is not None:
                failed_frames.append(failed)
    finally:
        if cluster is not None:
            scheduler.close()
            cluster.close()
    failed_path = out / "failed.parquet"
    if failed_frames:
        _atomic_parquet(
            pa.Table.from_pandas(pd.concat(failed_frames), preserve_index=False), failed_path
        )
    elif failed_path.exists():
        failed_path.unlink()
    summary["totals"] = {
        k: sum(c[k] for c in summary["counts"].values()) for k in ("samples", "converged", "failed")
    }
    summary["elapsed_s"] = round(time.monotonic() - t0, 3)
    _atomic_text(json.dumps(summary, indent=1), out / "metadata.json")
    return summary


def _generate_case(
    case, design, spec, out, schema, bias, summary, workers, scheduler, seed, progress, chunk_size
) -> pd.DataFrame | None:
    """Evaluate one case's design through the batch runner and write its dataset partition;
    its counts and runner metadata go into ``summary``. Returns its failed samples (or None)."""
    res, meta = run_study(
        spec,
        design,
        kind="steady",
        out=out / "runs" / f"{case}.parquet",
        workers=workers,
        scheduler=scheduler,
        seed=int(seed),
        progress=progress,
        order_for_continuation=False,
        chunk_size=chunk_size,
    )
    frame = dataset_frame(case, res, schema, bias)
    ok = frame["converged"].to_numpy()
    counts = {
        "samples": int(len(frame)),
        "converged": int(ok.sum()),
        "failed": int((~ok).sum()),
        "by_class": {
            str(k): int(v) for k, v in frame[ok].groupby("class", sort=False).size().items()
        },
    }
    summary["counts"][case] = counts
    summary["runs"][case] = {
        k: meta[k]
        for k in ("design_hash", "counts", "chunks", "sessions", "elapsed_s", "model_s")
        if k in meta
    }
    summary["runs"][case]["version_hash"] = meta["model"]["version_hash"]
    part = frame[ok].drop(columns=["case"])
    table = pa.Table.from_pandas(part, preserve_index=False)
    table = table.replace_schema_metadata(
        {META_KEY: json.dumps({"case": case, "counts": counts, "seed": int(seed)}).encode()}
    )
    _atomic_parquet(table, out / "dataset" / f"case={case}" / "part-0.parquet")
    return frame[~ok] if (~ok).any() else None


def _parameter_names(folder: Path) -> list[str]:
    """Parameter names of the engine's parameter file, with ``unit*`` expanded to unit1..n."""
    import tomllib

    with open(folder / "engine.toml", "rb") as f:
        n = int(tomllib.load(f)["engine"]["cylinders"])
    table = pd.read_csv(folder / "parameters.csv", comment="#")
    names = []
    for name in table["name"].astype(str):
        if name.startswith("unit*."):
            names += [name.replace("unit*", f"unit{k}") for k in range(1, n + 1)]
        else:
            names.append(name)
    return names


def read_dataset(path: str | Path, cases=None, failed: bool = False) -> Recordings | pd.DataFrame:
    """The dataset written by :func:`generate_dataset` as validated
    :class:`~seatwin.models.recordings.Recordings` (conditions, measured values, sigma, and in
    ``.labels`` the label and ``<channel>_true`` columns, ``case`` among them), ``ids`` as in
    the files. ``cases``: only these (e.g. ``["DG1"]``). ``failed=True``: the samples that did
    not converge instead (a DataFrame; empty when there are none)."""
    path = Path(path)
    meta_file = path / "metadata.json"
    if not meta_file.exists():
        raise ValueError(
            f"{str(path)!r} is not a dataset folder (no metadata.json); generate one with "
            "`seatwin dataset ENGINE --case ... --out DIR`"
        )
    meta = json.loads(meta_file.read_text())
    if failed:
        p = path / "failed.parquet"
        return pd.read_parquet(p) if p.exists() else pd.DataFrame()
    from seatwin.models.registry import engine_folder

    try:
        folder = engine_folder(meta.get("engine", ""))
    except KeyError:
        raise ValueError(f"{meta_file}: unknown engine {meta.get('engine')!r}") from None
    schema = engine_recording_schema(folder)
    data = path / "dataset"
    if cases is None:
        return read_recordings(data, schema)
    missing = [c for c in cases if not (data / f"case={c}").exists()]
    if missing:
        raise ValueError(f"{data}: no partition for case(s) {missing}")
    frames = []
    for c in cases:
        df = pd.read_parquet(data / f"case={c}")
        df["case"] = c
        frames.append(df)
    from seatwin.models.recordings import recordings_from_frame

    return recordings_from_frame(pd.concat(frames, ignore_index=True), schema, source=str(data))
