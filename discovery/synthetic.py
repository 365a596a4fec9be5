"""Synthetic recordings with a concealed effect, for benchmarks and tests.

:func:`make_recordings` edits a fresh copy of the set-up's model with ``conceal`` (a function
of the System that inserts the effect by graph editing and returns the links of inserted
elements to the environment), solves it at the given conditions and adds Gaussian sensor noise
of the set-up's uncertainties. The truth is written only into label columns (``case``,
``hypothesis``, ``location``, ``strength``) and ``<channel>_true``; :func:`seatwin.discovery.
discover` never reads labels.
"""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd

from .evaluate import evaluator
from .version import base_system


def grid(setup, levels: dict) -> pd.DataFrame:
    """Every combination of the condition levels ``{condition: [values]}``."""
    names = setup.condition_names
    rows = list(itertools.product(*[levels[n] for n in names]))
    return pd.DataFrame(rows, columns=names)


def make_recordings(
    setup,
    conditions: pd.DataFrame,
    conceal=None,
    params=None,
    sensor=None,
    seed: int = 0,
    case: str = "",
    noise: bool = True,
    parameter_file=None,
):
    """Recordings (a :class:`~seatwin.models.recordings.Recordings`) of the model with the
    concealed effect. ``params``: parameter values of the truth (a drift); ``sensor``:
    ``{channel: (bias, gain)}`` applied to the readings."""
    from seatwin.models.recordings import recordings_from_frame

    ref = evaluator(
        base_system(setup, parameter_file), setup, parameter_file=parameter_file, unedited=True
    )
    system = base_system(setup, parameter_file)
    links = conceal(system) if conceal is not None else {}
    ev = evaluator(system, setup, links or {}, reference=ref)
    channels = setup.channel_names
    true = ev.predict(conditions, channels, dict(params or {}))
    for ch, (bias, gain) in (sensor or {}).items():
        true[ch] = (1.0 + gain) * true[ch] + bias
    rng = np.random.default_rng(seed)
    df = conditions.copy()
    for ch in channels:
        s = setup.channel(ch).sigma
        df[ch] = true[ch].to_numpy() + (rng.normal(0.0, s, len(df)) if noise else 0.0)
        df[f"{ch}_true"] = true[ch].to_numpy()
    df["case"] = case
    df["seed"] = seed
    df.insert(0, "id", [f"p{i:02d}" for i in range(len(df))])
    return recordings_from_frame(df, setup.schema(), source=f"synthetic {case or 'recordings'}")
