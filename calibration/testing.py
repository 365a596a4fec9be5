"""A small nonlinear model for testing and demonstrating :mod:`seatwin.calibration`.

It follows the study runner's Evaluator protocol (:mod:`seatwin.studies`) like the engine
evaluator does: design columns are operating conditions (``load_pct`` [%], ``amb.T`` [K]) and
parameters by dotted name (``toy.a``, ``toy.b``, ``toy.c``, ``toy.d``, dimensionless), and
``kind="sensitivity"`` adds the exact derivative columns ``d(OUT)/d(PARAM)`` for every design
column that is a parameter.  With ``L = load_pct / 100`` and ``tau = amb.T / 298 K``::

    y1 = a * exp(b * L) * tau          (a turbocharger-speed-like output)
    y2 = a + 2 * b**2 * L              (a temperature-like output)
    y3 = c * d * L + 0.1 * a           (c and d only appear as a product: not identifiable)

Parameters not in the design take their defaults (``a = 2, b = 0.5, c = 1, d = 1``, ``load_pct =
100``, ``amb.T = 298``).  Points inside ``fail_region`` (``{column: [low, high]}``) fail with a
message, as a non-converging solver would; ``sensitivities=False`` builds a model without the
``sensitivity`` kind (calibration then falls back to finite differences).
"""

from __future__ import annotations

import hashlib
import json
import math

import numpy as np
import pandas as pd

__all__ = ["DEFAULTS", "ToyEvaluator", "make_toy"]

#: Default parameter and condition values of the toy model.
DEFAULTS = {
    "toy.a": 2.0,
    "toy.b": 0.5,
    "toy.c": 1.0,
    "toy.d": 1.0,
    "load_pct": 100.0,
    "amb.T": 298.0,
}
PARAMS = ("toy.a", "toy.b", "toy.c", "toy.d")


def toy_outputs(v: dict) -> dict:
    """The three outputs and their derivatives ``{(out, param): d out / d param}``."""
    a, b, c, d = (v[p] for p in PARAMS)
    L, tau = v["load_pct"] / 100.0, v["amb.T"] / 298.0
    e = math.exp(b * L)
    y = {"y1": a * e * tau, "y2": a + 2.0 * b * b * L, "y3": c * d * L + 0.1 * a}
    dy = {
        ("y1", "toy.a"): e * tau,
        ("y1", "toy.b"): a * L * e * tau,
        ("y1", "toy.c"): 0.0,
        ("y1", "toy.d"): 0.0,
        ("y2", "toy.a"): 1.0,
        ("y2", "toy.b"): 4.0 * b * L,
        ("y2", "toy.c"): 0.0,
        ("y2", "toy.d"): 0.0,
        ("y3", "toy.a"): 0.1,
        ("y3", "toy.b"): 0.0,
        ("y3", "toy.c"): d * L,
        ("y3", "toy.d"): c * L,
    }
    return y, dy


class ToyEvaluator:
    """Closed-form evaluator (see the module docstring).

    Parameters
    ----------
    sensitivities:
        Offer ``kind="sensitivity"`` with ``d(OUT)/d(PARAM)`` columns.
    fail_region:
        ``{column: [low, high]}``; a point inside every interval fails.
    """

    input_names = ["load_pct", "amb.T", *PARAMS]
    output_names = ["y1", "y2", "y3"]

    def __init__(self, sensitivities: bool = True, fail_region: dict | None = None):
        self.kinds = ("steady", "sensitivity") if sensitivities else ("steady",)
        self.fail_region = dict(fail_region or {})
        self.model_hash = hashlib.sha256(
            json.dumps({"class": "ToyEvaluator/1", "kinds": self.kinds}).encode()
        ).hexdigest()[:16]

    def _fails(self, v: dict) -> bool:
        return bool(self.fail_region) and all(
            lo <= v[k] <= hi for k, (lo, hi) in self.fail_region.items()
        )

    def evaluate_chunk(self, inputs: pd.DataFrame, kind: str, outputs, seeds) -> pd.DataFrame:
        """Evaluate rows of ``inputs`` (see :class:`seatwin.studies.Evaluator`)."""
        outputs = list(outputs)
        wrt = [c for c in inputs.columns if c in PARAMS]
        cols = list(outputs)
        if kind == "sensitivity":
            cols += [f"d({o})/d({p})" for o in outputs for p in wrt]
        values = np.full((len(inputs), len(cols)), np.nan)
        status, message = [], []
        for k, row in enumerate(inputs.to_dict("records")):
            v = {**DEFAULTS, **{n: float(x) for n, x in row.items()}}
            if self._fails(v):
                status.append("failed")
                region = ", ".join(
                    f"{n} in [{lo:g}, {hi:g}]" for n, (lo, hi) in self.fail_region.items()
                )
                message.append(f"did not converge: point inside the failure region {region}")
                continue
            y, dy = toy_outputs(v)
            vals = [y[o] for o in outputs]
            if kind == "sensitivity":
                vals += [dy[(o, p)] for o in outputs for p in wrt]
            values[k] = vals
            status.append("converged")
            message.append("")
        out = pd.DataFrame(values, index=inputs.index, columns=cols)
        out["status"] = status
        out["message"] = message
        return out


def make_toy(sensitivities: bool = True, fail_region: dict | None = None) -> ToyEvaluator:
    """Factory for ``ModelSpec("seatwin.calibration.testing:make_toy", {...})``."""
    return ToyEvaluator(sensitivities=sensitivities, fail_region=fail_region)
