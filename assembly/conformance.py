"""Comparison of simulation results with reference trajectories (Modelica conformance CSVs)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

#: the Modelica Association compares results at this relative tolerance
MSL_RELATIVE_TOLERANCE = 2e-3


def shared_dir() -> Path:
    """The read-only ``shared/`` folder: ``$SEATWIN_SHARED``, ``../shared`` beside the repo, or
    the repository's copy of the conformance cases."""
    env = os.environ.get("SEATWIN_SHARED")
    if env:
        return Path(env)
    here = Path(__file__).resolve().parents[1]
    # last: the copy of the two conformance cases kept in the repository (tests/data/shared),
    # so a clone anywhere runs the conformance tests
    for cand in (
        here.parent / "shared",
        here / "shared",
        Path.cwd().parent / "shared",
        here / "tests" / "data" / "shared",
    ):
        if cand.is_dir():
            return cand
    raise FileNotFoundError(
        "cannot find the shared/ reference folder beside the repository; set SEATWIN_SHARED to it"
    )


def read_reference(path: Path) -> pd.DataFrame:
    """Read a reference CSV; event rows repeat a time value, so duplicates are dropped."""
    df = pd.read_csv(path)
    if "time" not in df.columns:
        raise ValueError(f"{path}: reference file has no 'time' column")
    return df.drop_duplicates("time", keep="last").reset_index(drop=True)


@dataclass
class ColumnComparison:
    column: str
    max_error: float  # largest |sim - ref| in the column's unit
    scale: float  # range (max - min) of the reference column
    relative: float  # max_error / scale
    worst_time: float

    @property
    def passed(self) -> bool:
        return self.relative <= MSL_RELATIVE_TOLERANCE


def compare(sim: pd.DataFrame, ref: pd.DataFrame, columns) -> list[ColumnComparison]:
    """Compare ``sim`` (interpolated onto the reference times) with ``ref`` column by column.

    The error of each column is taken relative to the column's range (max - min), the half-height
    of the Association's csv-compare tube: a temperature that moves by millikelvin around 293 K
    is judged on its millikelvin. (A column that does not move is judged on its magnitude.)
    ``columns`` are reference columns, or a mapping of reference column to the variable of
    ``sim`` that reproduces it.
    """
    mapping = dict(columns) if isinstance(columns, dict) else {c: c for c in columns}
    out = []
    for c, v in mapping.items():
        s = np.interp(ref["time"].to_numpy(), sim["time"].to_numpy(), sim[v].to_numpy())
        r = ref[c].to_numpy()
        err = np.abs(s - r)
        scale = float(np.max(r) - np.min(r)) or float(np.max(np.abs(r))) or 1.0
        k = int(np.argmax(err))
        out.append(
            ColumnComparison(
                c, float(err[k]), scale, float(err[k]) / scale, float(ref["time"].iloc[k])
            )
        )
    return out
