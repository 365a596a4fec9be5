"""An analytic stand-in for the engine in the dataset pipeline's own tests (resumption, seeds,
files): smooth functions of the design row with the engine's channel names and plausible
values, in milliseconds. Not a model of anything; the engine evaluator is
:mod:`seatwin.scenarios.evaluate`."""

from __future__ import annotations

import numpy as np
import pandas as pd
from seatwin.models.engine_recordings import engine_recording_schema

from .design import DESIGN_COLUMNS


class AnalyticEvaluator:
    """Channel c = its plausible range's mid point (1 + 0.001 load + 0.002 (T - 300) + 0.01
    leaks + 0.001 k) for the k-th channel; a sample with ``ambient_T`` in ``fail_between``
    reports ``failed``."""

    kinds = ("steady",)

    def __init__(self, folder: str, parameter_file: str | None = None, fail_between=None):
        self.schema = engine_recording_schema(folder)
        self.input_names = list(DESIGN_COLUMNS)
        self.required_inputs = list(DESIGN_COLUMNS)
        self.output_names = list(self.schema.channel_names)
        self.fail_between = fail_between
        self.model_hash = "analytic"
        self.chunks = 0

    def evaluate_chunk(self, inputs: pd.DataFrame, kind, outputs, seeds) -> pd.DataFrame:
        self.chunks += 1
        x = (
            1.0
            + 1e-3 * inputs["load_pct"].to_numpy(float)
            + 2e-3 * (inputs["ambient_T"].to_numpy(float) - 300.0)
            + 1e-2 * (inputs["ev_leak_mm"].to_numpy(float) + inputs["iv_leak_mm"].to_numpy(float))
        )
        out = pd.DataFrame(index=inputs.index)
        for k, name in enumerate(outputs):
            lo, hi = self.schema.channel(name).plausible
            out[name] = 0.5 * (lo + hi) * (x + 1e-3 * k)
        status = np.array(["converged"] * len(inputs), dtype=object)
        message = np.array([""] * len(inputs), dtype=object)
        if self.fail_between is not None:
            T = inputs["ambient_T"].to_numpy(float)
            bad = (T >= self.fail_between[0]) & (T <= self.fail_between[1])
            status[bad], message[bad] = "failed", "ConvergenceError: analytic stand-in failure"
            out.loc[bad, list(outputs)] = np.nan
        out["status"], out["message"] = status, message
        return out


def analytic_evaluator(folder: str, parameter_file: str | None = None, fail_between=None):
    """Study factory (``seatwin.scenarios.testing:analytic_evaluator``)."""
    return AnalyticEvaluator(folder, parameter_file, fail_between)
