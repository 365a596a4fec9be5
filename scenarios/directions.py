"""The trade-off directions of a generated dataset against the expected ones (seed paper
Tables 12-13), with the trust module's Spearman checks.

A trust study file states the expected directions (``[tradeoffs.<input>]``: +1 when the output
rises with the input, -1 when it falls; the reference engine's ``models/w8l50df/trust.toml``
holds Tables 12-13). :func:`dataset_directions` computes, on the rows of a dataset
(:func:`seatwin.scenarios.dataset.read_dataset`), Spearman's rank correlation of every such
input-output pair within each load, its bootstrap confidence interval and the verdict of
:func:`seatwin.trust.verification.tradeoff_checks` (``confirmed`` only when the interval
excludes zero with the expected sign). Which rows serve which input (:data:`DATASET_INPUTS`):

- the **ambient temperature** ``ambient_T`` [K]: the healthy samples (only the ambient
  temperature varies among them at one load);
- the **exhaust-valve leak** ``ev_leak_mm`` [mm]: the samples with an exhaust leak only, on the
  cylinder the study's outputs watch (:data:`LEAK_CYLINDER`: the study's ``Pmax`` is cylinder
  1's peak), and the healthy samples (leak 0);
- the **intake-valve leak** ``iv_leak_mm`` [mm]: likewise with an intake leak only.

The ambient temperature also varies among the leak samples (Latin hypercube over 25-35 degC):
it is noise to the leak's Spearman coefficient, as the sensor noise is when ``noise_free`` is
False (the default uses the noise-free ``<channel>_true`` values, the model's own directions).
Outputs are the study's, mapped to the dataset's channels by their ``model_name``.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd
from seatwin.models.recordings import Recordings
from seatwin.trust.spec import StudySpec, load_spec
from seatwin.trust.verification import tradeoff_checks

#: study input -> (dataset column, rows it is varied in: "healthy" or the leak's fault label)
DATASET_INPUTS = {
    "amb_T": ("ambient_T", "healthy"),
    "EV_leak": ("ev_leak_mm", "ev_leak"),
    "IV_leak": ("iv_leak_mm", "iv_leak"),
}
#: the cylinder whose leaks are compared (the study's anomaly cases and its Pmax are cylinder 1's)
LEAK_CYLINDER = 1


def _columns(rec: Recordings) -> pd.DataFrame:
    """Conditions, channels (measured and ``_true``) and labels of ``rec`` in one frame."""
    return pd.concat([rec.conditions, rec.values, rec.labels], axis=1)


def dataset_directions(
    rec: Recordings,
    study: str | Path | StudySpec,
    noise_free: bool = True,
    n_boot: int = 1000,
    seed: int = 0,
    inputs: Mapping[str, tuple[str, str]] = DATASET_INPUTS,
) -> pd.DataFrame:
    """Spearman checks of the dataset ``rec`` against the expected directions of ``study``.

    Returns one row per (load, input, output) as :func:`~seatwin.trust.verification.
    tradeoff_checks` does (columns ``group`` = load [%], ``input``, ``output``, ``n``, ``rho``,
    ``ci_low``, ``ci_high``, ``expected``, ``observed``, ``verdict``, ...), plus ``channel`` (the
    dataset column used). Raises ValueError when a study output has no channel in the dataset
    or an input of the study's trade-offs has no rows.
    """
    spec = study if isinstance(study, StudySpec) else load_spec(study)
    df = _columns(rec)
    suffix = "_true" if noise_free else ""
    channel = {}
    for name, out in spec.outputs.items():
        col = (out.model_name or name) + suffix
        if col not in df.columns:
            raise ValueError(
                f"study output {name!r} ({out.model_name or name}): no column {col!r} in the "
                f"dataset {rec.source or ''}"
            )
        channel[name] = col
    frames = []
    for inp, expected in spec.tradeoffs.items():
        if inp not in inputs:
            continue  # an input the dataset does not vary (reported by the caller)
        column, fault = inputs[inp]
        healthy = df["condition"].astype(str) == "healthy"
        if fault == "healthy":
            rows = healthy
        else:
            cyl = pd.to_numeric(df["cylinder"], errors="coerce")
            rows = healthy | ((df["fault"].astype(str) == fault) & (cyl == LEAK_CYLINDER))
        sub = df[rows]
        if sub.empty:
            raise ValueError(f"the dataset has no rows that vary {inp} ({column})")
        outs = [o for o in expected if o in channel]
        X = pd.DataFrame({inp: sub[column].to_numpy(float), "load": sub["load_pct"].to_numpy()})
        Y = pd.DataFrame({o: sub[channel[o]].to_numpy(float) for o in outs})
        res = tradeoff_checks(
            X,
            Y,
            {inp: {o: expected[o] for o in outs}},
            n_boot=n_boot,
            level=spec.acceptance.ci_level,
            method=spec.acceptance.ci_method,
            seed=seed,
            groups="load",
            sources=spec.tradeoff_sources,
        )
        res = res[res["input"] == inp].copy()
        res["channel"] = res["output"].map(channel)
        frames.append(res)
    if not frames:
        raise ValueError(f"none of the study's trade-off inputs {list(spec.tradeoffs)} vary here")
    return pd.concat(frames, ignore_index=True)


def directions_summary(checks: pd.DataFrame) -> dict:
    """Counts of the verdicts and the pairs that are not confirmed (JSON-ready)."""
    counts = {str(k): int(v) for k, v in checks["verdict"].value_counts().items()}
    judged = checks[np.isfinite(checks["expected"].to_numpy(float))]
    not_ok = judged[judged["verdict"] != "confirmed"]
    return {
        "checks": int(len(judged)),
        "confirmed": int((judged["verdict"] == "confirmed").sum()),
        "verdicts": counts,
        "not_confirmed": [
            {
                "load_pct": float(r.group),
                "input": r.input,
                "output": r.output,
                "rho": float(r.rho),
                "ci": [float(r.ci_low), float(r.ci_high)],
                "verdict": r.verdict,
            }
            for r in not_ok.itertuples()
        ],
    }
