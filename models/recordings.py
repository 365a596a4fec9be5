"""Recordings: the one format of measured (or generated) steady operating points.

Used alike by dataset generation (`seatwin.scenarios`), diagnosis (`seatwin.diagnosis`) and
discrepancy discovery (`seatwin.discovery`); documented in ``docs/recordings.md``.

A recordings file is CSV or Parquet (by its suffix), one row per recorded steady operating
point:

- ``id`` (optional): a unique label of the row (text or integer); rows are numbered otherwise;
- ``time`` (optional): when the point was recorded (ISO 8601 text or seconds); unique;
- the schema's **condition columns** (for an engine ``load_pct`` [%] and ``ambient_T`` [K]),
  every one required, numeric, finite and inside its admissible range;
- any of the schema's **output channels** by name (at least one), in the channel's unit;
- optional ``<channel>_sigma`` columns: the standard uncertainty of each value [channel unit],
  positive; otherwise the channel's declared sensor uncertainty;
- optional label columns the schema declares (``condition``, ``fault``, ``cylinder``, ...:
  what a generated dataset knows about each row) and ``<channel>_true`` (noise-free values);
  these and ``time`` are kept in :attr:`Recordings.labels`.

Anything else is an error that names the column. A NaN, a text value in a numeric column, a
duplicated ``id`` or ``time``, an empty file or a value far outside a channel's plausible range
(a pressure in Pa where bar is expected) is an error that names the column and the row.
Reading never executes anything from the file (pandas' CSV and Parquet readers only).

The schema is generic: a model declares its conditions and channels
(:class:`RecordingSchema`); nothing here names an engine.
"""

from __future__ import annotations

import difflib
import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd


class RecordingsError(ValueError):
    """A recordings file or table that does not follow the format; the message names the
    column (and row) at fault and what to change."""


@dataclass(frozen=True)
class Condition:
    """A condition column: an input the model is evaluated at for each row.

    ``low``/``high``: admissible range [unit], closed.
    """

    name: str
    unit: str
    low: float
    high: float
    description: str = ""


@dataclass(frozen=True)
class Channel:
    """A measured output channel.

    ``sigma``: the sensor's standard uncertainty [unit], a number or a function of the
    conditions table (one value per row). ``plausible``: a range [unit] outside which a value
    is taken for a unit mistake, not a measurement.
    """

    name: str
    unit: str
    sigma: float | Callable[[pd.DataFrame], np.ndarray]
    plausible: tuple[float, float] = (-math.inf, math.inf)
    description: str = ""
    status: str = "estimated"

    def sigma_for(self, conditions: pd.DataFrame) -> np.ndarray:
        """The declared uncertainty for each row of ``conditions`` [unit]."""
        if callable(self.sigma):
            s = np.asarray(self.sigma(conditions), float).reshape(-1)
            if s.size == 1:
                s = np.full(len(conditions), float(s[0]))
        else:
            s = np.full(len(conditions), float(self.sigma))
        return s


@dataclass(frozen=True)
class RecordingSchema:
    """The conditions, channels and label columns a model's recordings may hold."""

    conditions: tuple[Condition, ...]
    channels: tuple[Channel, ...]
    labels: tuple[str, ...] = ()
    name: str = ""

    def __post_init__(self):
        names = [c.name for c in self.conditions] + [c.name for c in self.channels]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ValueError(f"recording schema {self.name!r}: names declared twice: {sorted(dup)}")

    @property
    def condition_names(self) -> list[str]:
        return [c.name for c in self.conditions]

    @property
    def channel_names(self) -> list[str]:
        return [c.name for c in self.channels]

    def channel(self, name: str) -> Channel:
        for c in self.channels:
            if c.name == name:
                return c
        raise RecordingsError(
            f"{name!r} is not a channel of {self.name or 'the model'}"
            + _did_you_mean(name, self.channel_names)
        )

    def units(self) -> dict[str, str]:
        """Column -> unit, for every condition and channel (and their sigma/true columns)."""
        out = {c.name: c.unit for c in self.conditions}
        for c in self.channels:
            out[c.name] = out[f"{c.name}_sigma"] = out[f"{c.name}_true"] = c.unit
        return out


def _did_you_mean(name: str, known: Sequence[str]) -> str:
    """Close known names, compared without case (``TC_rpm`` -> ``TC_RPM``)."""
    by_lower: dict[str, str] = {}
    for k in known:
        by_lower.setdefault(k.lower(), k)
    close = difflib.get_close_matches(name.lower(), list(by_lower), n=3)
    return f" (did you mean {', '.join(by_lower[c] for c in close)}?)" if close else ""


@dataclass
class Recordings:
    """Validated recordings: conditions, values and uncertainties of the present channels.

    ``values`` and ``sigma`` have one column per present channel, in the channel's unit;
    ``labels`` holds the label and ``<channel>_true`` columns that were present (may be empty).
    All frames share the index ``ids``.
    """

    schema: RecordingSchema
    conditions: pd.DataFrame
    values: pd.DataFrame
    sigma: pd.DataFrame
    labels: pd.DataFrame = field(default_factory=pd.DataFrame)
    source: str = ""

    @property
    def ids(self) -> pd.Index:
        return self.conditions.index

    @property
    def channels(self) -> list[str]:
        return list(self.values.columns)

    def __len__(self) -> int:
        return len(self.conditions)

    def subset(self, rows) -> Recordings:
        """The recordings of the given row labels (an index, list or boolean mask)."""
        idx = self.conditions.index[rows] if np.asarray(rows).dtype == bool else pd.Index(rows)
        return Recordings(
            self.schema,
            self.conditions.loc[idx],
            self.values.loc[idx],
            self.sigma.loc[idx],
            self.labels.loc[idx] if len(self.labels.columns) else self.labels,
            self.source,
        )

    def frame(self, with_sigma: bool = True) -> pd.DataFrame:
        """One table in the file format (``id`` first)."""
        parts = [self.conditions, self.values]
        if with_sigma:
            parts.append(self.sigma.add_suffix("_sigma"))
        if len(self.labels.columns):
            parts.append(self.labels)
        df = pd.concat(parts, axis=1)
        df.index.name = "id"
        return df.reset_index()

    def scaled_residuals(self, predicted: pd.DataFrame) -> pd.DataFrame:
        """(measured - predicted) / sigma for every present channel (predicted: same index,
        the channels as columns, same units)."""
        missing = [c for c in self.channels if c not in predicted.columns]
        if missing:
            raise RecordingsError(f"predictions lack the recorded channels {missing}")
        pred = predicted.loc[self.ids, self.channels]
        return (self.values - pred) / self.sigma


def recordings_from_frame(
    df: pd.DataFrame, schema: RecordingSchema, source: str = "the recordings"
) -> Recordings:
    """Validate a table in the recordings format (see the module docstring)."""
    if not isinstance(df, pd.DataFrame):
        raise RecordingsError(f"{source}: expected a table, got {type(df).__name__}")
    if len(df) == 0:
        raise RecordingsError(f"{source} holds no rows: record at least one operating point")
    cols = [str(c) for c in df.columns]
    df = df.copy()
    df.columns = cols
    dup_cols = sorted({c for c in cols if cols.count(c) > 1})
    if dup_cols:
        raise RecordingsError(f"{source}: columns named twice: {dup_cols}")
    channel_names = schema.channel_names
    known = {"id", "time", *schema.condition_names, *schema.labels}
    for c in channel_names:
        known |= {c, f"{c}_sigma", f"{c}_true"}
    unknown = [c for c in cols if c not in known]
    if unknown:
        hints = "; ".join(f"{c!r}{_did_you_mean(c, sorted(known))}" for c in unknown)
        raise RecordingsError(
            f"{source}: unknown column(s) {hints}. Allowed: id, time, the conditions "
            f"{schema.condition_names}, the channels {channel_names} (with _sigma / _true), "
            f"labels {list(schema.labels)}"
        )
    missing = [c for c in schema.condition_names if c not in cols]
    if missing:
        raise RecordingsError(
            f"{source}: missing condition column(s) {missing}: every row needs "
            + ", ".join(f"{c.name} [{c.unit}]" for c in schema.conditions)
        )
    present = [c for c in channel_names if c in cols]
    orphans = [c for c in cols if c.endswith("_sigma") and c[: -len("_sigma")] not in present]
    if orphans:
        raise RecordingsError(
            f"{source}: column(s) {orphans} give uncertainties of channels the table does not "
            f"hold: add the channel column(s) {[c[: -len('_sigma')] for c in orphans]} or drop them"
        )
    if not present:
        raise RecordingsError(f"{source}: no output channel; give at least one of {channel_names}")
    # row labels
    if "id" in cols:
        ids = df["id"]
        if ids.isna().any():
            row = int(np.flatnonzero(ids.isna().to_numpy())[0])
            raise RecordingsError(f"{source}: column 'id' is empty in row {row + 1}")
        dup = ids[ids.duplicated()]
        if len(dup):
            raise RecordingsError(
                f"{source}: column 'id' repeats {dup.iloc[0]!r}; ids must be unique"
            )
        index = pd.Index(ids.to_numpy(), name="id")
    else:
        index = pd.RangeIndex(len(df), name="id")
    if "time" in cols:
        t = df["time"]
        dup = t[t.duplicated()]
        if len(dup):
            raise RecordingsError(
                f"{source}: column 'time' repeats {dup.iloc[0]!r} (rows "
                f"{[int(i) + 1 for i in np.flatnonzero(t.duplicated(keep=False).to_numpy())]})"
                ": each steady point is recorded once"
            )
    df.index = index

    def numeric(name: str) -> pd.Series:
        s = df[name]
        v = pd.to_numeric(s, errors="coerce")
        bad = v.isna() & s.notna()
        if bad.any():
            i = int(np.flatnonzero(bad.to_numpy())[0])
            raise RecordingsError(
                f"{source}: column {name!r} row {i + 1} holds {s.iloc[i]!r}, not a number"
            )
        nan = ~np.isfinite(v.to_numpy(float))
        if nan.any():
            i = int(np.flatnonzero(nan)[0])
            what = "empty (NaN)" if np.isnan(v.iloc[i]) else v.iloc[i]
            raise RecordingsError(
                f"{source}: column {name!r} row {i + 1} is {what}"
                f"; {int(nan.sum())} such row(s): drop the rows or the column"
            )
        return v.astype(float)

    conditions = pd.DataFrame(index=index)
    for c in schema.conditions:
        v = numeric(c.name)
        out = (v < c.low) | (v > c.high)
        if out.any():
            i = int(np.flatnonzero(out.to_numpy())[0])
            raise RecordingsError(
                f"{source}: condition {c.name!r} row {i + 1} is {v.iloc[i]:g} {c.unit}, outside "
                f"its admissible range [{c.low:g}, {c.high:g}] {c.unit}"
            )
        conditions[c.name] = v.to_numpy()
    values = pd.DataFrame(index=index)
    sigma = pd.DataFrame(index=index)
    for name in present:
        ch = schema.channel(name)
        v = numeric(name)
        lo, hi = ch.plausible
        out = (v < lo) | (v > hi)
        if out.any():
            i = int(np.flatnonzero(out.to_numpy())[0])
            raise RecordingsError(
                f"{source}: channel {name!r} row {i + 1} is {v.iloc[i]:g}, outside its plausible "
                f"range [{lo:g}, {hi:g}] {ch.unit}: is the column in {ch.unit}?"
            )
        values[name] = v.to_numpy()
        if f"{name}_sigma" in cols:
            s = numeric(f"{name}_sigma")
            if (s <= 0).any():
                i = int(np.flatnonzero((s <= 0).to_numpy())[0])
                raise RecordingsError(
                    f"{source}: column {name + '_sigma'!r} row {i + 1} is {s.iloc[i]:g}; an "
                    "uncertainty must be positive"
                )
            sigma[name] = s.to_numpy()
        else:
            sigma[name] = ch.sigma_for(conditions)
    # label columns, noise-free values and the recording time travel with the rows
    extra = [c for c in cols if c in schema.labels or c.endswith("_true") or c == "time"]
    labels = df[extra].copy() if extra else pd.DataFrame(index=index)
    for c in extra:
        if c.endswith("_true"):
            labels[c] = numeric(c).to_numpy()
    return Recordings(schema, conditions, values, sigma, labels, source)


def read_recordings(path: str | os.PathLike, schema: RecordingSchema) -> Recordings:
    """Read and validate a recordings file (``.csv`` or ``.parquet``)."""
    p = Path(path)
    if not p.exists():
        raise RecordingsError(f"recordings file {str(p)!r} does not exist")
    if p.is_dir():
        # a partitioned Parquet dataset (as written by seatwin dataset) is a folder
        # (its .parquet files only: metadata and design files may sit beside them)
        files = sorted(str(q) for q in p.rglob("*") if q.suffix.lower() in (".parquet", ".pq"))
        if not files:
            raise RecordingsError(f"recordings folder {str(p)!r} holds no .parquet files")
        try:
            import pyarrow.dataset as ds

            table = ds.dataset(
                files, format="parquet", partitioning="hive", partition_base_dir=str(p)
            ).to_table()
            df = table.to_pandas()
        except Exception as exc:  # pyarrow's message is kept
            raise RecordingsError(f"{p}: not a Parquet dataset ({exc})") from None
    elif p.suffix.lower() == ".csv":
        if p.stat().st_size == 0:
            raise RecordingsError(f"recordings file {str(p)!r} is empty")
        try:
            df = pd.read_csv(p, comment="#")
        except pd.errors.EmptyDataError:
            raise RecordingsError(f"recordings file {str(p)!r} holds no table") from None
        except pd.errors.ParserError as exc:
            raise RecordingsError(f"recordings file {str(p)!r} is not valid CSV: {exc}") from None
    elif p.suffix.lower() in (".parquet", ".pq"):
        try:
            df = pd.read_parquet(p)
        except Exception as exc:
            raise RecordingsError(
                f"recordings file {str(p)!r} is not valid Parquet: {exc}"
            ) from None
    else:
        raise RecordingsError(
            f"recordings file {str(p)!r}: unknown format {p.suffix!r}; use .csv or .parquet"
        )
    # partition columns come back as categories; labels stay as they are
    for c in df.columns:
        if isinstance(df[c].dtype, pd.CategoricalDtype):
            df[c] = df[c].astype(object)
    return recordings_from_frame(df, schema, source=str(p))


def write_recordings(rec: Recordings | pd.DataFrame, path: str | os.PathLike) -> Path:
    """Write recordings in the file format (``.csv`` or ``.parquet``, by suffix)."""
    df = rec.frame() if isinstance(rec, Recordings) else rec
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    if p.suffix.lower() == ".csv":
        df.to_csv(p, index=False)
    elif p.suffix.lower() in (".parquet", ".pq"):
        df.to_parquet(p, index=False)
    else:
        raise RecordingsError(f"{str(p)!r}: unknown format {p.suffix!r}; use .csv or .parquet")
    return p


def flatten_outputs(outputs: Mapping[str, object]) -> dict[str, float]:
    """A model's outputs as recording channels: array outputs ``X`` become ``X1``, ``X2``...

    (an engine's ``Pmax_cyl`` -> ``Pmax_cyl1`` ... ``Pmax_cyl8``).
    """
    flat: dict[str, float] = {}
    for k, v in outputs.items():
        if isinstance(v, list | tuple | np.ndarray):
            for i, x in enumerate(np.asarray(v, float).reshape(-1), start=1):
                flat[f"{k}{i}"] = float(x)
        else:
            flat[k] = float(v)
    return flat
