"""The reference engine as a batch-study evaluator (calibration, trust checks, datasets).

``ModelSpec("seatwin.models.engine_study:engine_evaluator", {...})`` builds one
:class:`~seatwin.models.engine_model.Engine` per worker and evaluates design rows with it:

- design columns: ``load_pct`` [% of rated power] (required) and any engine parameter by its
  dotted name in SI units (``amb.T`` [K], ``unit1.ev.leak_lift`` [m], ``turb.flow_scale`` [-],
  ...) or ``unit*.NAME`` for all cylinders at once (``unit*.cyl.soc`` [rad]); columns that are
  neither are an error naming them;
- outputs: :data:`~seatwin.models.engine_model.OUTPUTS` except the per-cylinder list
  (``TC_RPM`` [rev/min], ``Exh_T`` [K], ``Exh_T_after_turbine`` [K], ``Pmax`` [bar], ``CA_P``
  [bar], ``CA_T`` [K], ``FOC`` [g/kWh], ``air_mass_flow`` [kg/s], ``brake_power`` [kW],
  ``fuel_per_cycle`` [g], ``speed_rpm`` [rev/min]), ``Pmax_cyl1`` .. ``Pmax_cylN`` [bar],
  ``Exh_T_cyl1`` .. ``Exh_T_cylN`` [K] (exhaust temperature after each cylinder), a V
  engine's bank-B outputs (:attr:`Engine.bank_outputs`: ``TC_RPM_b``, ``CA_P_b`` ...) and
  the cycle's relative conservation residuals ``mass_balance_error``, ``energy_balance_error``
  [-] (:meth:`Engine.balances`, for numerical verification); these are the
  ``default_outputs``;
- array outputs ``Pmax_cyl`` [bar] and ``Exh_T_cyl`` [K], shape ``(N,)``: the same
  per-cylinder values as one array per point (cylinder 1 first), computed when asked for;
- kinds ``steady`` and ``sensitivity`` (adds exact ``d(OUT)/d(PARAM)`` columns for the
  parameter columns of the design, see :meth:`Engine.sensitivity`).

Rows are solved in the order given, each warm-started from the nearest point solved before
(the runner orders chunks for continuation), so a DOE costs a cold start per worker and
warm points after it. A point that does not converge is reported (status ``failed`` and the
solver's message); the chunk goes on.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pandas as pd
from seatwin.assembly.errors import ConvergenceError, SolverError
from seatwin.assembly.evaluation import ModelSpec, parameter_bounds

from .engine_model import OUTPUTS, W8L50DF, Engine

#: the project's calibrated parameter file (written by ``seatwin calibrate``; the default of
#: ``seatwin validate``, ``seatwin demo`` and of the study file's ``parameter_file =
#: "calibrated"``)
CALIBRATED = W8L50DF / "parameters_calibrated.csv"

#: outputs with a sensitivity (:meth:`Engine.sensitivity` rows)
SENSITIVE = (
    "TC_RPM",
    "Exh_T",
    "Exh_T_after_turbine",
    "Pmax",
    "CA_P",
    "CA_T",
    "FOC",
    "air_mass_flow",
    *(f"Pmax_cyl{k}" for k in range(1, 17)),
)


#: outputs with one value per cylinder: columns ``Pmax_cyl1`` .. and ``Exh_T_cyl1`` ..
PER_CYLINDER = ("Pmax_cyl", "Exh_T_cyl")
#: conservation residuals over the cycle, relative [-] (:meth:`Engine.balances`), computed
#: only when asked for
BALANCES = ("mass_balance_error", "energy_balance_error")


class EngineEvaluator:
    """Evaluates an :class:`Engine` over design rows (the runner's Evaluator protocol)."""

    kinds = ("steady", "sensitivity")
    required_inputs = ["load_pct"]

    def __init__(self, engine: Engine):
        self.engine = engine
        # parameters by name, and unit*.NAME for a value shared by all cylinders
        self.input_names = ["load_pct", *engine.parameter_names, *engine.shared_parameter_names]
        n = engine.spec.cylinders
        # the scalar columns (the outputs of a study that names none), then the per-cylinder
        # values as (n,) arrays
        self.default_outputs = (
            [k for k in OUTPUTS if k not in PER_CYLINDER]
            + [f"{o}{k}" for o in PER_CYLINDER for k in range(1, n + 1)]
            + list(engine.bank_outputs)
            + list(BALANCES)
            + list(engine.declared_outputs)
        )
        self.output_names = [*self.default_outputs, *PER_CYLINDER]
        self.output_shapes = {o: (n,) for o in PER_CYLINDER}
        # every input is a number; parameters within their declared bounds, a shared
        # unit*.NAME within those of its cylinders' parameter (checked before any solve)
        self.text_inputs = ()
        self.input_bounds = parameter_bounds(engine.model)
        for shared in engine.shared_parameter_names:
            first = engine.expand(shared)[0]
            if first in self.input_bounds:
                self.input_bounds[shared] = self.input_bounds[first]
        text = engine.model.describe() + repr(engine.model.default_p.tolist())
        self.model_hash = hashlib.sha256(text.encode()).hexdigest()[:16]

    def _row(self, point) -> dict:
        out = {k: v for k, v in point.outputs.items() if k not in PER_CYLINDER}
        for o in PER_CYLINDER:
            for k, v in enumerate(point.outputs[o], start=1):
                out[f"{o}{k}"] = v
        return out

    def evaluate_chunk(self, inputs: pd.DataFrame, kind: str, outputs, seeds) -> pd.DataFrame:
        outputs = list(outputs)
        arrays = [o for o in outputs if o in self.output_shapes]
        outputs = [o for o in outputs if o not in self.output_shapes]
        params = [c for c in inputs.columns if c != "load_pct"]
        self.engine.check_names(params)
        cols = list(outputs)
        wrt = [c for c in params if c != "crank.p_max"]
        if kind == "sensitivity":
            cols += [f"d({o})/d({p})" for o in outputs if o in SENSITIVE for p in wrt]
        # the engine picks the solved point nearest to each row as its warm start: design
        # spans measure the parameter changes (a first valve leak from 0 is a small step, not
        # the relative change 1)
        for c in params:
            span = float(inputs[c].max() - inputs[c].min())
            if np.isfinite(span) and span > 0:
                old = self.engine.change_scale.get(c, 0.0)
                self.engine.change_scale[c] = max(old, span)
        values = np.full((len(inputs), len(cols)), np.nan)
        cells = {o: np.full(len(inputs), None, dtype=object) for o in arrays}
        status = ["converged"] * len(inputs)
        message = [""] * len(inputs)
        for k, (_, row) in enumerate(inputs.iterrows()):
            overrides = {c: float(row[c]) for c in params}
            try:
                pt = self.engine.steady(float(row["load_pct"]), overrides=overrides)
                res = self._row(pt)
                if any(o in BALANCES for o in outputs):
                    res.update(self.engine.balances(pt))
                values[k, : len(outputs)] = [res[o] for o in outputs]
                for o in arrays:
                    cells[o][k] = np.asarray(pt.outputs[o], dtype=float)
                if kind == "sensitivity" and wrt:
                    sens = self.engine.sensitivity(pt, wrt)
                    j = len(outputs)
                    for o in outputs:
                        if o in SENSITIVE:
                            values[k, j : j + len(wrt)] = [sens[o][p] for p in wrt]
                            j += len(wrt)
            except (ConvergenceError, SolverError, ValueError, RuntimeError) as err:
                status[k] = "failed"
                message[k] = f"{type(err).__name__}: {err}"
        out = pd.DataFrame(values, index=inputs.index, columns=cols)
        for o in arrays:
            out[o] = cells[o]
        out["status"] = status
        out["message"] = message
        return out


def engine_evaluator(
    folder: str | None = None, parameter_file: str | None = None, n_intervals: int = 240
) -> EngineEvaluator:
    """Study factory: the engine of ``folder`` (default W8L50DF) with ``parameter_file``
    (a path, or ``"calibrated"``: the project's calibrated file
    ``w8l50df/parameters_calibrated.csv``)."""
    if parameter_file == "calibrated":
        if not CALIBRATED.exists():
            raise FileNotFoundError(
                f"no calibrated parameter file {CALIBRATED}; run `seatwin calibrate w8l50df "
                f"--out {CALIBRATED}` or give parameter_file"
            )
        parameter_file = str(CALIBRATED)
    engine = Engine(
        Path(folder) if folder else W8L50DF,
        parameter_file=parameter_file,
        n_intervals=int(n_intervals),
    )
    return EngineEvaluator(engine)


def engine_spec(parameter_file: str | Path | None = None) -> ModelSpec:
    """Batch-runner model of the engine with ``parameter_file`` (default: the model's own; the
    project's calibrated file is named ``"calibrated"``, as in ``w8l50df/trust.toml``, so
    that runs of the demo and of ``seatwin trust`` share their step files)."""
    if parameter_file and Path(parameter_file).resolve() == CALIBRATED.resolve():
        return ModelSpec(
            "seatwin.models.engine_study:engine_evaluator", {"parameter_file": "calibrated"}
        )
    kwargs = {"parameter_file": str(Path(parameter_file).resolve())} if parameter_file else {}
    return ModelSpec("seatwin.models.engine_study:engine_evaluator", kwargs)


def current_values(parameter_file: str | Path | None = None) -> dict:
    """{name: value} of a parameter file (default: the model's own), names as in the file
    (``unit*.cyl.soc`` stays a pattern): the start of a calibration."""
    from .parameters import read_parameter_file

    rows = read_parameter_file(parameter_file or W8L50DF / "parameters.csv")
    return {r.name: r.value for r in rows}
