"""A small analytic model for the study runner: tests, benchmarks and examples.

It follows the :class:`seatwin.studies.Evaluator` protocol without any solver, so it is
importable in every Dask worker and cheap to build.  Outputs (``x``, ``y`` required, ``load_pct``
optional, default 100)::

    f     = sin(x) + y**2 * load_pct / 100
    g     = exp(-x * y)
    noisy = f + noise * N(0, 1)          # normal draw from numpy.random.default_rng(point seed)

``kind="transient"`` scales ``f`` and ``noisy`` by ``1 - exp(-1)`` (a first-order step response
at one time constant) and ``kind="sensitivity"`` returns ``f = df/dx = cos(x)`` and
``g = dg/dx = -y exp(-x y)``.

Points inside ``fail_region`` are reported as not converged and points inside ``stop_region`` as
stopped by the safety monitor, each with a message.  ``cost`` seconds are spent per point
(``sleep`` or busy ``compute``).  For fault-injection tests, ``raise_once_file`` makes
``evaluate_chunk`` raise once (the first call that manages to create that file),
``raise_region`` makes every chunk containing such a point raise, and ``exit_region`` makes the
process evaluating such a chunk die at once (``os._exit``, like a solver crashing the worker).

:class:`ArrayEvaluator` (factory ``make_array_evaluator``) has array-valued outputs: one value
per unit, a two-dimensional table and a time series with its time vector (see its docstring).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time

import numpy as np
import pandas as pd

__all__ = ["AnalyticEvaluator", "ArrayEvaluator", "make_array_evaluator", "make_evaluator"]


def _in_region(row: dict, region: dict | None) -> bool:
    if not region:
        return False
    for name, (lo, hi) in region.items():
        v = row.get(name)
        if v is None or not (lo <= v <= hi):
            return False
    return True


def _region_text(region: dict) -> str:
    return ", ".join(f"{k} in [{lo:g}, {hi:g}]" for k, (lo, hi) in region.items())


class AnalyticEvaluator:
    """Closed-form evaluator with seeded noise, configurable failures and per-point cost.

    Parameters
    ----------
    noise:
        Standard deviation of the noise added to ``noisy``.
    fail_region, stop_region:
        ``{input: [low, high]}``; a point inside every interval is ``failed`` / ``stopped``.
    cost:
        Seconds spent per point.
    cost_mode:
        ``"sleep"`` (no CPU) or ``"compute"`` (busy loop, like a real solver).
    raise_once_file:
        Path; the first chunk evaluation that creates this file raises ``RuntimeError``.
    raise_region:
        ``{input: [low, high]}``; a chunk containing a point inside raises ``RuntimeError``.
    exit_region:
        ``{input: [low, high]}``; the process evaluating a chunk with a point inside exits
        (``os._exit(70)``).  Only sensible in Dask workers.
    """

    input_names = ["x", "y", "load_pct"]
    required_inputs = ["x", "y"]
    output_names = ["f", "g", "noisy"]
    kinds = ("steady", "transient", "sensitivity")
    text_inputs = ()  # every input is a number
    input_bounds = {"load_pct": (0.0, 110.0)}  # [%]: the design check refuses other loads

    def __init__(
        self,
        noise: float = 0.01,
        fail_region: dict | None = None,
        stop_region: dict | None = None,
        cost: float = 0.0,
        cost_mode: str = "sleep",
        raise_once_file: str | None = None,
        raise_region: dict | None = None,
        exit_region: dict | None = None,
    ):
        if cost_mode not in ("sleep", "compute"):
            raise ValueError(f"cost_mode must be 'sleep' or 'compute', got {cost_mode!r}")
        self.noise = float(noise)
        self.fail_region = fail_region
        self.stop_region = stop_region
        self.cost = float(cost)
        self.cost_mode = cost_mode
        self.raise_once_file = raise_once_file
        self.raise_region = raise_region
        self.exit_region = exit_region
        self.model_hash = hashlib.sha256(
            json.dumps(
                {"class": "AnalyticEvaluator/1", "noise": self.noise}, sort_keys=True
            ).encode()
        ).hexdigest()[:16]

    def _spend(self) -> None:
        if self.cost <= 0:
            return
        if self.cost_mode == "sleep":
            time.sleep(self.cost)
            return
        end = time.perf_counter() + self.cost
        acc = 0.0
        while time.perf_counter() < end:
            for i in range(200):
                acc += math.sin(i)

    def evaluate_point(self, row: dict, kind: str, seed: int) -> dict:
        """Evaluate one point (``row`` maps input names to values); returns outputs and status."""
        self._spend()
        x, y = float(row["x"]), float(row["y"])
        load = float(row.get("load_pct", 100.0))
        if _in_region(row, self.fail_region):
            return {
                "status": "failed",
                "message": f"did not converge: point inside failure region "
                f"{_region_text(self.fail_region)} (x={x:g}, y={y:g})",
            }
        if _in_region(row, self.stop_region):
            return {
                "status": "stopped",
                "message": f"stopped by safety monitor: {_region_text(self.stop_region)}",
            }
        rng = np.random.default_rng(int(seed))
        f = math.sin(x) + y * y * load / 100.0
        g = math.exp(-x * y)
        if kind == "transient":
            f *= 1.0 - math.exp(-1.0)
        elif kind == "sensitivity":
            f, g = math.cos(x), -y * math.exp(-x * y)
        noisy = f + self.noise * float(rng.standard_normal())
        return {"f": f, "g": g, "noisy": noisy, "status": "converged", "message": ""}

    def evaluate_chunk(
        self, inputs: pd.DataFrame, kind: str, outputs: list[str], seeds: np.ndarray
    ) -> pd.DataFrame:
        """Evaluate the rows of ``inputs`` in order (see ``seatwin.studies.Evaluator``)."""
        rows = inputs.to_dict("records")
        if self.exit_region and any(_in_region(r, self.exit_region) for r in rows):
            os._exit(70)
        if self.raise_region and any(_in_region(r, self.raise_region) for r in rows):
            raise RuntimeError(
                f"evaluator crashed: chunk contains a point in {_region_text(self.raise_region)}"
            )
        if self.raise_once_file:
            try:
                fd = os.open(self.raise_once_file, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                pass
            else:
                os.close(fd)
                raise RuntimeError("evaluator crashed once (injected fault)")
        recs = [self.evaluate_point(r, kind, s) for r, s in zip(rows, seeds, strict=True)]
        out = pd.DataFrame(recs, index=inputs.index)
        for c in outputs:
            if c not in out.columns:
                out[c] = np.nan
        return out[[*outputs, "status", "message"]]


def make_evaluator(**kwargs) -> AnalyticEvaluator:
    """Build an :class:`AnalyticEvaluator` (factory of ``study_testing:make_evaluator`` specs)."""
    return AnalyticEvaluator(**kwargs)


class ArrayEvaluator:
    """Closed-form evaluator with array-valued outputs (inputs ``a``, ``b``, ``tau`` [s] and
    ``n_t`` [-], all required)::

        line[k]    = a * k + b                  k = 0 .. 3       shape (4,): one value per unit
        grid[i, j] = a * i + b * j              i < 2, j < 3     shape (2, 3)
        t[m]       = DT * m                     m < n_t          shape (n,): time [s]
        step[m]    = 1 - exp(-t[m] / tau)                        shape (n,), axis t
        final      = step[n_t - 1]  (NaN when n_t = 0)           a scalar

    ``step`` is the unit-step response of a first-order lag of time constant ``tau`` sampled at
    ``n_t`` times ``DT`` apart (``n_t = 0``: empty series).

    Parameters
    ----------
    fail_region:
        ``{input: [low, high]}``; a point inside is ``failed`` and gives no arrays (``None``).
    stop_region:
        A point inside is ``stopped`` (the safety monitor ended the run at half of its
        samples): ``t`` and ``step`` hold the first ``n_t // 2`` samples, ``line`` and ``grid``
        no value.
    bad_shape_region:
        A point inside returns a ``line`` of 3 values instead of 4 (a contract violation, for
        tests).
    """

    #: sample spacing of ``t`` [s]
    DT = 0.5
    input_names = ["a", "b", "tau", "n_t"]
    required_inputs = ["a", "b", "tau", "n_t"]
    output_names = ["line", "grid", "t", "step", "final"]
    output_shapes = {"line": (4,), "grid": (2, 3), "t": (None,), "step": (None,)}
    output_axes = {"step": "t"}
    kinds = ("steady", "transient")
    text_inputs = ()
    input_bounds = {"tau": (1e-3, None), "n_t": (0.0, 10_000.0)}

    def __init__(
        self,
        fail_region: dict | None = None,
        stop_region: dict | None = None,
        bad_shape_region: dict | None = None,
    ):
        self.fail_region = fail_region
        self.stop_region = stop_region
        self.bad_shape_region = bad_shape_region
        self.model_hash = hashlib.sha256(b"ArrayEvaluator/1").hexdigest()[:16]

    def evaluate_point(self, row: dict) -> dict:
        """Outputs, ``status`` and ``message`` of one point (``row``: input name -> value)."""
        a, b, tau = float(row["a"]), float(row["b"]), float(row["tau"])
        n_t = int(row["n_t"])
        if n_t != row["n_t"]:
            return {"status": "failed", "message": f"n_t = {row['n_t']!r} is not a whole number"}
        if _in_region(row, self.fail_region):
            return {
                "status": "failed",
                "message": f"did not converge: inside {_region_text(self.fail_region)}",
            }
        t = self.DT * np.arange(n_t, dtype=float)
        step = 1.0 - np.exp(-t / tau)
        if _in_region(row, self.stop_region):
            half = n_t // 2
            return {
                "t": t[:half],
                "step": step[:half],
                "status": "stopped",
                "message": f"stopped by safety monitor at t = {self.DT * half:g} s",
            }
        line = a * np.arange(4.0) + b
        if _in_region(row, self.bad_shape_region):
            line = line[:3]
        grid = a * np.arange(2.0)[:, None] + b * np.arange(3.0)[None, :]
        final = float(step[-1]) if n_t else math.nan
        return {
            "line": line,
            "grid": grid,
            "t": t,
            "step": step,
            "final": final,
            "status": "converged",
            "message": "",
        }

    def evaluate_chunk(
        self, inputs: pd.DataFrame, kind: str, outputs: list[str], seeds: np.ndarray
    ) -> pd.DataFrame:
        """Evaluate the rows of ``inputs`` in order (see ``seatwin.studies.Evaluator``)."""
        recs = [self.evaluate_point(r) for r in inputs.to_dict("records")]
        cols = {}
        for c in [*outputs, "status", "message"]:
            cells = np.empty(len(recs), dtype=object)  # one array (or None) per row
            for i, r in enumerate(recs):
                cells[i] = r.get(c, math.nan if c == "final" else None)
            cols[c] = cells
        return pd.DataFrame(cols, index=inputs.index)


def make_array_evaluator(**kwargs) -> ArrayEvaluator:
    """Build an :class:`ArrayEvaluator` (``seatwin.studies.testing:make_array_evaluator``)."""
    return ArrayEvaluator(**kwargs)
