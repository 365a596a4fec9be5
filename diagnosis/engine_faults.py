"""The in-line engine as a :class:`~seatwin.diagnosis.model_based.FaultModel`.

The engine supplies what the generic diagnosis needs: predictions of the recording channels at
a load [% of rated power], an ambient temperature [K] and parameter changes (periodic steady
states, :meth:`seatwin.models.engine_model.Engine.steady`), their exact sensitivities
(:meth:`~seatwin.models.engine_model.Engine.sensitivity`; the per-cylinder exhaust
temperatures, brake power, fuel per cycle and crank speed have none, and the fit finds their
columns from its evaluations), the recording schema of the model folder and the fault
hypotheses:

- ``ev_leak`` / ``iv_leak`` on cylinder k: exhaust / intake valve leakage, the valve's residual
  lift ``unit<k>.ev.leak_lift`` / ``unit<k>.iv.leak_lift`` [m] grows by 1e-3 m per mm of
  severity (0 to ``max_leak_mm``);
- ``ev_iv_leak`` on cylinder k: both valves of one cylinder, two severity components
  (exhaust, intake) [mm].
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Mapping, Sequence
from pathlib import Path

from seatwin.models.engine_recordings import engine_recording_schema
from seatwin.models.recordings import flatten_outputs

from .model_based import FaultHypothesis

#: failure modes of the valves: fault id -> (parameter suffixes of ``unit<k>.``)
VALVE_FAULTS = {
    "ev_leak": ("ev.leak_lift",),
    "iv_leak": ("iv.leak_lift",),
    "ev_iv_leak": ("ev.leak_lift", "iv.leak_lift"),
}


class EngineFaultModel:
    """An :class:`~seatwin.models.engine_model.Engine` with its valve-leak hypotheses.

    ``engine``: a built engine (default: the reference engine of ``folder``); ``faults``: the
    failure modes of :data:`VALVE_FAULTS` to consider; ``max_leak_mm``: the largest leak lift
    a fit may return [mm]. Solved points are cached by conditions and changes (``cache``
    entries), so the healthy point and its sensitivities are computed once per row.
    """

    location_name = "cylinder"
    severity_unit = "mm"

    def __init__(
        self,
        engine=None,
        folder: str | Path | None = None,
        faults: Sequence[str] = ("ev_leak", "iv_leak", "ev_iv_leak"),
        max_leak_mm: float = 2.0,
        cache: int = 64,
    ):
        from seatwin.models.engine_model import W8L50DF, Engine

        folder = Path(folder) if folder is not None else W8L50DF
        self.engine = engine if engine is not None else Engine(folder)
        self.schema = engine_recording_schema(folder)
        unknown = [f for f in faults if f not in VALVE_FAULTS]
        if unknown:
            raise ValueError(f"unknown failure mode(s) {unknown}; known: {list(VALVE_FAULTS)}")
        n = self.engine.spec.cylinders
        hyps = []
        for fault in faults:
            for k in range(1, n + 1):
                params = tuple(f"unit{k}.{s}" for s in VALVE_FAULTS[fault])
                hyps.append(
                    FaultHypothesis(
                        fault, k, params, (1e-3,) * len(params), (0.0, max_leak_mm), "mm"
                    )
                )
        self.hypotheses = hyps
        self._cache: OrderedDict = OrderedDict()
        self._cache_size = int(cache)
        m = self.engine.model
        where = {name: i for i, name in enumerate(m.param_names)}
        self._base = {p: float(m.default_p[where[p]]) for h in hyps for p in h.parameters}

    def _point(self, conditions: Mapping[str, float], changes: Mapping[str, float]):
        overrides = {
            p: self._base.get(p, 0.0) + float(v) for p, v in changes.items() if float(v) != 0.0
        }
        key = (
            round(float(conditions["load_pct"]), 9),
            round(float(conditions["ambient_T"]), 9),
            tuple(sorted((p, round(v, 15)) for p, v in overrides.items())),
        )
        if key in self._cache:
            self._cache.move_to_end(key)
            return self._cache[key]
        pt = self.engine.steady(
            float(conditions["load_pct"]), float(conditions["ambient_T"]), overrides
        )
        self._cache[key] = pt
        if len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return pt

    def predict(self, conditions: Mapping[str, float], changes: Mapping[str, float]) -> dict:
        """The recording channels at these conditions and parameter changes [SI]."""
        return flatten_outputs(self._point(conditions, changes).outputs)

    def sensitivity(
        self,
        conditions: Mapping[str, float],
        changes: Mapping[str, float],
        parameters: Sequence[str],
    ) -> dict:
        """Exact d channel / d parameter there (the channels the engine differentiates);
        kept with the point (one full-cycle factorisation per point and parameter set)."""
        pt = self._point(conditions, changes)
        key = tuple(parameters)
        cache = pt.meta.setdefault("diagnosis_sensitivity", {})
        if key not in cache:
            cache[key] = self.engine.sensitivity(pt, list(parameters))
        return cache[key]
