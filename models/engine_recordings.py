"""The recording schema of an in-line engine model folder (conditions, channels, sensors).

Conditions: ``load_pct`` [%] of rated power, ``ambient_T`` [K]. Channels: every output of
:data:`seatwin.models.engine_model.OUTPUTS`, the per-cylinder ones numbered
(``Pmax_cyl1`` ... ``Pmax_cyl<n>``, ``Exh_T_cyl1`` ...), with the steady-state sensor
uncertainties of the folder's ``sensors.csv`` (``shop_trial`` there: the ``u_meas`` of
``shop_trial.csv`` interpolated linearly in load, held constant beyond the table;
``shop_trial:X``: the u_meas of X).
Labels a generated dataset carries: ``condition``, ``fault``, ``cylinder``, ``ev_leak_mm``,
``iv_leak_mm``, ``case``, ``class``, ``sample``, ``seed``, ``converged``.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pandas as pd

from .recordings import Channel, Condition, RecordingSchema

#: label columns of an engine dataset (see seatwin.scenarios)
ENGINE_LABELS = (
    "condition",
    "fault",
    "cylinder",
    "ev_leak_mm",
    "iv_leak_mm",
    "severity",
    "case",
    "class",
    "sample",
    "seed",
    "converged",
    "message",
)


def _interp_in_load(table: pd.DataFrame, column: str):
    rows = table[table["parameter"] == column].sort_values("load_pct")
    if rows.empty:
        raise ValueError(f"sensors.csv refers to {column!r}, which shop_trial.csv does not list")
    loads = rows["load_pct"].to_numpy(float)
    u = rows["u_meas"].to_numpy(float)

    def sigma(conditions: pd.DataFrame) -> np.ndarray:
        """u_meas interpolated linearly in load_pct, constant beyond the table."""
        return np.interp(conditions["load_pct"].to_numpy(float), loads, u)

    return sigma


def engine_recording_schema(folder: str | Path) -> RecordingSchema:
    """The recordings schema of the engine whose model folder is ``folder``."""
    folder = Path(folder)
    with open(folder / "engine.toml", "rb") as f:
        spec = tomllib.load(f)
    n = int(spec["engine"]["cylinders"])
    name = spec.get("name", folder.name)
    shop = pd.read_csv(folder / "shop_trial.csv")
    sensors = pd.read_csv(folder / "sensors.csv")
    channels: list[Channel] = []
    for row in sensors.itertuples(index=False):
        src = str(row.sigma)
        if src.startswith("shop_trial"):
            ref = src.split(":", 1)[1] if ":" in src else row.channel
            sigma = _interp_in_load(shop, ref)
        else:
            sigma = float(src)
        lo, hi = float(row.plausible_low), float(row.plausible_high)
        names = (
            [f"{row.channel}{k}" for k in range(1, n + 1)]
            if row.channel.endswith("_cyl")
            else [row.channel]
        )
        for ch in names:
            channels.append(
                Channel(ch, row.unit, sigma, (lo, hi), description=row.source, status=row.status)
            )
    conditions = (
        Condition("load_pct", "%", 0.0, 110.0, "engine load, % of rated power"),
        Condition("ambient_T", "K", 250.0, 330.0, "ambient (compressor inlet) temperature"),
    )
    return RecordingSchema(conditions, tuple(channels), ENGINE_LABELS, name=name)
