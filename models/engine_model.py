"""A built in-line engine with its operating points: periodic steady states, outputs, transients.

:class:`Engine` wraps one assembled engine model (``build_engine``) and answers what the
command line, the trust checks and the dataset generator ask of it:

- :meth:`Engine.steady` — the periodic steady state at a load [% of rated power], an ambient
  temperature and any parameter overrides, by the generic operating-point service
  (:class:`~seatwin.assembly.operating_points.OperatingPointService`: collocation over one
  cycle, the cylinders as one symmetry group computed once while their parameters are equal,
  warm starts from the nearest solved point, rotation of one-cylinder anomalies); the engine
  gives it the layout's symmetry, the crank angles' growth per cycle and the friction law's
  peak pressure as a feedback parameter;
- :meth:`Engine.outputs` — the seed paper's six parameters (TC_RPM, Exh_T, Pmax, CA_P, CA_T,
  FOC) and more from a solved cycle (:data:`OUTPUTS`), plus the outputs the user declares
  (:meth:`Engine.declare_output`: a mean, peak, minimum or flow-weighted mean of any variable);
- :meth:`Engine.transient` — a load change with the governor and the waste-gate controller,
  measured by :class:`~seatwin.components.sensors.Sensor` models.

An edited engine (a System from :func:`~seatwin.models.inline_engine.build_engine` changed by
``replace`` / ``insert``) is ``Engine(system=edited, parent=plain)``: its first point starts from
the plain engine's nearest point, the variables they share mapped by name.

The generator load is a torque on the crankshaft, ``tau_load = (load_pct / 100) P_rated /
omega_rated`` [N m], held by the PI speed governor at the rated speed (a generator set runs at
constant speed). The Chen–Flynn friction law needs the cycle's peak pressure ``crank.p_max``;
it is found by fixed-point iteration on the periodic solution (the friction changes the fuel by
about 1 % per 10 bar, so two or three solves reach 0.1 bar).

Size (about 900 lines): Engine is the facade that the command line, trust checks, dataset and
diagnosis use. The solve strategy lives in assembly/operating_points.py, the output reductions
in assembly/periodic_outputs.py and the cylinder rotation in assembly/unit_rotation.py. What
remains here is engine-specific: the outputs and their sensitivities by the chain rule,
transients and reference points.
"""

from __future__ import annotations

import difflib
import fnmatch
import hashlib
import json
import math
import re
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from seatwin.assembly.errors import ParameterError, SolverError
from seatwin.assembly.operating_points import Feedback, OperatingPointService
from seatwin.assembly.periodic import PeriodicSolution, Symmetry
from seatwin.assembly.periodic_outputs import (
    Mean,
    Minimum,
    Peak,
    check_outputs,
    evaluate_outputs,
    parse_output,
    peak_of_samples,
    peak_values,
    stage_sensitivities,
)
from seatwin.components.sensors import Sensor

from .inline_engine import (
    CYCLE,
    EngineSpec,
    bank_suffix,
    build_engine,
    cycle_balances,
    layout_symmetry,
    read_engine_spec,
)

W8L50DF = Path(__file__).parent / "w8l50df"

#: Output name -> (unit, description). The keys of :meth:`Engine.outputs` (JSON-stable).
OUTPUTS = {
    "TC_RPM": ("rev/min", "turbocharger speed, cycle mean"),
    "Exh_T": ("K", "exhaust gas temperature upstream of the turbine (manifold), cycle mean"),
    "Exh_T_after_turbine": ("K", "exhaust gas temperature after the turbine, cycle mean"),
    "Pmax": ("bar", "highest peak cylinder pressure of all cylinders"),
    "Pmax_cyl": ("bar", "peak cylinder pressure of cylinders 1..n"),
    "Exh_T_cyl": ("K", "exhaust gas temperature after cylinders 1..n (mass-averaged outflow)"),
    "CA_P": ("bar", "charge air (intake receiver) pressure, absolute, cycle mean"),
    "CA_T": ("K", "charge air (intake receiver) temperature, cycle mean"),
    "FOC": ("g/kWh", "brake specific fuel oil consumption"),
    "air_mass_flow": ("kg/s", "air mass flow into the compressors (all banks), cycle mean"),
    "brake_power": ("kW", "brake power (generator load torque times mean speed)"),
    "fuel_per_cycle": ("g", "fuel burnt per cylinder and cycle"),
    "speed_rpm": ("rev/min", "mean crank speed"),
}


#: true signals a transient records: name -> unit
TRANSIENT_SIGNALS = {
    "crank.w": "rad/s",
    "shaft.w": "rad/s",
    "exh.T": "K",
    "turb.T_out": "K",
    "rec.p": "Pa",
    "rec.T": "K",
    "inj.fuel_flow.y": "kg/s",
    "unit1.cyl.p": "Pa",
}
#: transient sensors: signal -> (lag tau [s], noise sigma [signal unit], noise hold [s]);
#: estimates for engine instrumentation (thermocouples lag seconds, pressure transmitters
#: tens of milliseconds, the pick-ups of the speeds none to speak of)
SENSORS = {
    "TC_RPM": (0.05, 20.0, 0.1),
    "speed_rpm": (0.02, 0.5, 0.1),
    "exh.T": (3.0, 2.0, 0.1),
    "turb.T_out": (3.0, 2.0, 0.1),
    "rec.p": (0.05, 500.0, 0.1),
    "rec.T": (2.0, 0.5, 0.1),
}
#: safety monitor on the true signals: overspeed trip at 115 % of rated (generator sets),
#: turbocharger overspeed, exhaust temperature before the turbine (estimated limits)
SAFETY_LIMITS = {
    "crank.w": (None, 1.15 * 514.0 * math.pi / 30.0),
    "shaft.w": (None, 24000.0 * math.pi / 30.0),
    "exh.T": (None, 900.0),
}


#: cycle-mean variables the outputs (and their sensitivities) are made from, with the
#: cylinders' fuel burning rates ``unit<k>.cyl.fuel_burn_rate`` (:meth:`Engine.fuel_names`)
CYCLE_MEANS = (
    "shaft.w",
    "exh.T",
    "turb.T_out",
    "rec.p",
    "rec.T",
    "crank.w",
    "comp.port_a.m_flow",
)

#: outputs of each further bank of a V engine: name -> (variable of bank A, scale to the output's
#: unit). Bank B's are ``<name>_b`` of bank B's components (``mean(shaft_b.w)`` ...), in the
#: units of :data:`OUTPUTS`; ``air_mass_flow`` is then the engine's total (all compressors).
BANK_OUTPUTS = {
    "TC_RPM": ("shaft.w", 30.0 / math.pi),
    "Exh_T": ("exh.T", 1.0),
    "Exh_T_after_turbine": ("turb.T_out", 1.0),
    "CA_P": ("rec.p", 1e-5),
    "CA_T": ("rec.T", 1.0),
    "air_mass_flow": ("comp.port_a.m_flow", 1.0),
}


def bank_variable(variable: str, suffix: str) -> str:
    """Bank A's ``variable`` on the bank whose components carry ``suffix``
    (``bank_variable("shaft.w", "_b") == "shaft_b.w"``)."""
    component, _, rest = variable.partition(".")
    return f"{component}{suffix}.{rest}"


@dataclass
class EnginePoint:
    """One solved operating point: its inputs, outputs and the periodic solution."""

    load_pct: float
    ambient_temperature: float
    overrides: dict
    outputs: dict
    solution: PeriodicSolution
    iterations: int = 0
    seconds: float = 0.0
    pmax_iterations: int = 0
    meta: dict = field(default_factory=dict)

    @property
    def settings(self) -> dict:
        """What distances to this point are measured in (:meth:`Engine.settings`)."""
        return {
            "load_pct": self.load_pct,
            "ambient_temperature": self.ambient_temperature,
            **self.overrides,
        }

    def as_dict(self) -> dict:
        """JSON-ready record: ``load_pct`` then every output of :data:`OUTPUTS`."""
        out = {"load_pct": self.load_pct, "ambient_temperature": self.ambient_temperature}
        out.update(self.outputs)
        return out


#: assembled engines of this process by the content of their files (:func:`_assembled`)
_ASSEMBLED: dict[str, tuple] = {}


def _delegate(name: str) -> property:
    """An attribute of the engine's operating-point service, read and set on the engine."""
    return property(
        lambda self: getattr(self.service, name),
        lambda self, value: setattr(self.service, name, value),
        doc=f"The operating-point service's ``{name}`` (OperatingPointService).",
    )


def _assembled(spec: EngineSpec, folder, parameter_file) -> tuple:
    """``(system, model)`` of the engine of ``folder`` with ``parameter_file``, assembled once
    per process for the same file contents (every file of the folder and the parameter file):
    engines that differ only in their solver settings (the grid levels of numerical
    verification, 3-4 s of assembly each) share them, and with them the compiled functions.
    Both are read-only; to edit the layout, build a System with
    :func:`~seatwin.models.inline_engine.build_engine` and pass it as ``Engine(system=...)``.
    """
    h = hashlib.sha256()
    files = sorted(p for p in Path(folder).iterdir() if p.is_file())
    if parameter_file is not None:
        files.append(Path(parameter_file))
    for path in files:
        h.update(str(path.resolve()).encode() + b"\0")
        try:
            h.update(path.read_bytes())
        except OSError:
            pass  # build_engine names the unreadable file
        h.update(b"\0")
    key = h.hexdigest()
    if key not in _ASSEMBLED:
        system = build_engine(spec, parameter_file)
        if len(_ASSEMBLED) >= 4:  # a few models (each holds its compiled functions)
            _ASSEMBLED.pop(next(iter(_ASSEMBLED)))
        _ASSEMBLED[key] = (system, system.build())
    return _ASSEMBLED[key]


class Engine:
    """An assembled in-line engine (default: the W8L50DF reference engine) and its solves.

    ``folder``: model folder (``engine.toml``, ``parameters.csv``, maps); ``parameter_file``:
    another parameter file (e.g. a calibration); ``n_intervals``: collocation intervals per cycle
    (a multiple of the cylinder count, so that each firing interval holds a whole number of
    intervals); ``stages``: Radau IIA stages (2: order 3); ``system``: an edited System (from
    :func:`~seatwin.models.inline_engine.build_engine`) instead of the folder's, with
    ``parent``: the engine it was edited from (warm starts mapped by variable name). Without a
    system, engines of the same files share one assembled model (read-only,
    :func:`_assembled`). ``outputs``: declared outputs {name: reduction or its text}
    (:meth:`declare_output`). Anything per cylinder must sit inside its ``unit<k>`` subsystem
    for the cylinder symmetry to hold.
    """

    def __init__(
        self,
        folder: str | Path = W8L50DF,
        parameter_file: str | Path | None = None,
        n_intervals: int = 240,
        stages: int = 2,
        system=None,
        parent: Engine | None = None,
        outputs: dict | None = None,
        reference_points: bool = False,
    ):
        self.spec: EngineSpec = read_engine_spec(folder)
        self.parameter_file = parameter_file
        if system is not None:
            self.system, self.model = system, system.build()
        else:
            self.system, self.model = _assembled(self.spec, folder, parameter_file)
        n = self.spec.cylinders
        if (n_intervals % n) != 0:
            raise ValueError(
                f"n_intervals = {n_intervals} must be a multiple of the {n} cylinders so that "
                "each firing interval holds a whole number of collocation intervals"
            )
        self.n_intervals, self.stages = int(n_intervals), int(stages)
        # the layout's cylinder symmetry: one group per bank, with the shared firing interval
        # of equal intervals (inline_engine.layout_symmetry)
        symmetry = layout_symmetry(self.spec)
        # every cylinder's crank angle grows by one cycle per period (copies and solved alike)
        shift = {
            f"unit{k}.cyl.theta": CYCLE
            for k in range(1, n + 1)
            if f"unit{k}.cyl.theta" in self.model.x_names
        }
        self.service = OperatingPointService(
            self.model,
            self.spec.period,
            self.n_intervals,
            self.stages,
            symmetry,
            shift,
            pin_phase=True,
            feedback=[Feedback("crank.p_max", self.peak_pressure, 0.2e5)],
            # the parameter file's own values at 75 % load: the published point, whose cold
            # start is tested (the last resort of a point whose cold transient fails)
            home={"crank.load_torque": self.load_torque(75.0)},
            parent=None if parent is None else parent.service,
        )
        if len(self.spec.banks) > 1:  # the rotation of one-cylinder anomalies is in line only
            self.rotate_anomalies = False
        # the distance between operating points counts 25 % of load and 30 K of ambient
        # temperature as one (the tangent predictor covers about that much)
        self.change_scale.update({"load_pct": 25.0, "ambient_temperature": 30.0})
        #: outputs declared by the user {name: reduction} (:meth:`declare_output`)
        self.declared_outputs: dict = {}
        for name, definition in (outputs or {}).items():
            self.declare_output(name, definition)
        self.folder = Path(folder)
        if reference_points and system is None:
            self.import_reference_points()

    # ------------------------------------------------------------------ shipped points
    @property
    def reference_points_file(self) -> Path:
        """Where the solved reference points of this engine's parameter file are shipped:
        ``<folder>/reference_points/<parameter file stem>.json``."""
        pfile = Path(self.parameter_file) if self.parameter_file else self.spec.parameter_file
        return self.folder / "reference_points" / f"{pfile.stem}.json"

    def import_reference_points(self, warn_stale: bool = True) -> int:
        """Add the solved points shipped for this parameter file (:attr:`reference_points_file`)
        as warm starts; returns how many. Points of another parameter file or model structure
        are ignored (a cold start, as without them), with a warning naming the file when
        ``warn_stale`` (:meth:`OperatingPointService.import_points`)."""
        path = self.reference_points_file
        if not path.exists():
            return 0
        data = json.loads(path.read_text())
        key = self.reference_key()
        if not warn_stale and data.get("key") != key:
            return 0
        return self.service.import_points(data, key, source=str(path))

    def reference_key(self) -> dict[str, str]:
        """What shipped points are valid for: the SHA-256 of the parameter file and of the
        model's structure (its sizes and the names of its parameters, states and unknowns, which
        fix the layout of the solved unknowns)."""
        pfile = Path(self.parameter_file) if self.parameter_file else self.spec.parameter_file
        m = self.model
        structure = m.describe() + repr((m.param_names, m.x_names, m.z_names))
        return {
            "parameter_file_sha256": hashlib.sha256(pfile.read_bytes()).hexdigest(),
            "model_sha256": hashlib.sha256(structure.encode()).hexdigest(),
        }

    def save_reference_points(self, path: str | Path | None = None) -> Path:
        """Write the points solved so far (fully converged ones first: solve them with
        ``chord=False``) as the shipped cold-start points of this parameter file
        (:attr:`reference_points_file`, or ``path``); ``Engine(reference_points=True)`` starts
        from the nearest of them. Returns the path written."""
        path = Path(path) if path is not None else self.reference_points_file
        path.parent.mkdir(parents=True, exist_ok=True)
        data = self.service.export_points(self.reference_key())
        path.write_text(json.dumps(data, separators=(",", ":")) + "\n")
        return path

    # ------------------------------------------------------------------ parameters
    @property
    def parameter_names(self) -> list[str]:
        return list(self.model.param_names)

    def expand(self, name: str) -> list[str]:
        """Parameter names a name stands for: itself, or every match of a ``*`` pattern
        (``unit*.cyl.soc``: the start of combustion of every cylinder)."""
        if "*" not in name:
            return [name]
        return [n for n in self.model.param_names if fnmatch.fnmatchcase(n, name)]

    @property
    def shared_parameter_names(self) -> list[str]:
        """``unit*.NAME`` for every parameter all cylinders have (one value for the engine)."""
        n = self.spec.cylinders
        unit_params = [k for k in self.model.param_names if k.startswith("unit")]
        names = dict.fromkeys(re.sub(r"^unit\d+\.", "unit*.", k) for k in unit_params)
        return [k for k in names if len(self.expand(k)) == n]

    def check_names(self, names) -> None:
        """Raise KeyError for unknown parameter names (or patterns matching none), listing close
        matches."""
        known = self.model.parameter_index
        for n in names:
            if n not in known and not ("*" in n and self.expand(n)):
                close = difflib.get_close_matches(n, list(known), n=5, cutoff=0.6)
                raise KeyError(
                    f"engine {self.spec.name!r} has no parameter {n!r}"
                    + (f"; close matches: {', '.join(close)}" if close else "")
                    + " (list them with `seatwin parameters "
                    + self.spec.name
                    + "`)"
                )

    #: admissible generator load [% of rated power]: from no load to the 10 % overload of
    #: ISO 3046-1 (the model absorbs power; motoring, a negative load, is not modelled)
    load_range = (0.0, 110.0)

    def load_torque(self, load_pct: float) -> float:
        """Generator load torque [N m] at ``load_pct`` % of rated power and rated speed; a load
        outside :attr:`load_range` is refused before any solve."""
        lo, hi = self.load_range
        try:
            value = float(load_pct)
        except (TypeError, ValueError):
            value = math.nan
        if not lo <= value <= hi:  # NaN fails too
            raise ParameterError(
                f"engine {self.spec.name!r}: load {load_pct!r} % is outside the admissible range "
                f"[{lo:g}, {hi:g}] % of rated power (crank.load_torque = load / 100 x "
                f"{self.spec.rated_power:g} W / {self.spec.omega:.4g} rad/s); give a load in that "
                "range"
            )
        return value / 100.0 * self.spec.rated_power / self.spec.omega

    def operating_parameters(
        self, load_pct: float, ambient_temperature: float | None = None, overrides=None
    ) -> dict:
        """Parameter values of an operating point (load, ambient temperature, overrides)."""
        values = {"crank.load_torque": self.load_torque(load_pct)}
        if ambient_temperature is not None:
            values["amb.T"] = float(ambient_temperature)
        self.check_names(list(overrides or {}))
        for k, v in (overrides or {}).items():
            for name in self.expand(k):
                values[name] = v
        self.check_names(values)
        return values

    # ------------------------------------------------------------------ steady state
    @property
    def symmetry(self) -> list[Symmetry]:
        """The cylinder symmetry group(s) of the periodic solve (the service's)."""
        return self.service.symmetry

    @symmetry.setter
    def symmetry(self, groups) -> None:
        self.service.symmetry = list(groups)

    @property
    def shift(self) -> dict[str, float]:
        """Per-cycle growth of the crank angles {state: rad} (the service's)."""
        return self.service.shift

    # the service's tuning, by the engine's names (see OperatingPointService)
    change_scale = property(lambda self: self.service.change_scale)
    keep_factorisations = _delegate("keep_factorisations")
    borrow_distance = _delegate("borrow_distance")
    structure_penalty = _delegate("structure_penalty")
    rotate_anomalies = _delegate("rotate_anomalies")

    def settings(self, load_pct, ambient_temperature, overrides) -> dict:
        """What the distance between operating points is measured in: load [%], ambient
        temperature [K] (scales 25 % and 30 K, :attr:`change_scale`) and every override."""
        return {
            "load_pct": float(load_pct),
            "ambient_temperature": float(ambient_temperature),
            **dict(overrides or {}),
        }

    def _ambient(self, ambient_temperature, overrides) -> float:
        if ambient_temperature is not None:
            return float(ambient_temperature)
        m = self.model
        return float(overrides.get("amb.T", m.default_p[m.parameter_index["amb.T"]]))

    def structure(self, load_pct, ambient_temperature=None, overrides=None) -> tuple[str, ...]:
        """The cylinders solved as symmetric copies at these settings (none when a cylinder's
        parameters differ from the others')."""
        amb = self._ambient(ambient_temperature, dict(overrides or {}))
        return self.service.structure(self.operating_parameters(load_pct, amb, overrides))

    def peak_pressure(self, sol: PeriodicSolution) -> float:
        """The highest peak cylinder pressure of a cycle [Pa] (the Chen-Flynn friction law's
        ``crank.p_max``, a :class:`~seatwin.assembly.operating_points.Feedback`)."""
        return float(np.max(self._pmax_cyl(sol))) * 1e5

    def steady(
        self,
        load_pct: float,
        ambient_temperature: float | None = None,
        overrides: dict | None = None,
        guess: EnginePoint | str | None = "nearest",
        pmax_tol: float = 0.2e5,
        max_pmax_iterations: int = 4,
        chord: bool = True,
    ) -> EnginePoint:
        """Periodic steady state at ``load_pct`` [%], ``ambient_temperature`` [K] (default: the
        parameter file's), ``overrides`` {parameter: SI value}, by the operating-point service
        (:class:`~seatwin.assembly.operating_points.OperatingPointService`: warm starts,
        continuation, rotation of one-cylinder anomalies), with the friction law's peak
        pressure ``crank.p_max`` iterated to ``pmax_tol`` [Pa] (kept when given in overrides).

        ``guess``: ``"nearest"`` (the closest point solved so far, else a cold start), an
        :class:`EnginePoint`, or ``"transient"``. ``chord``: warm starts may stop at the chord
        tolerance (scaled residual 1e-6, outputs within about 3e-5 of full convergence; see
        :func:`~seatwin.assembly.periodic.periodic_steady_state`); False converges every point
        fully (finite-difference checks). Raises
        :class:`~seatwin.assembly.errors.ConvergenceError` saying why a point did not converge.
        """
        t_start = time.perf_counter()
        overrides = dict(overrides or {})
        amb_T = self._ambient(ambient_temperature, overrides)
        params = self.operating_parameters(load_pct, amb_T, overrides)
        pt = self.service.solve(
            params,
            self.settings(load_pct, amb_T, overrides),
            guess=guess,
            chord=chord,
            feedback=[Feedback("crank.p_max", self.peak_pressure, pmax_tol)],
            max_feedback_iterations=max_pmax_iterations,
            label=f"engine {self.spec.name!r} at {load_pct:g} % load, ambient {amb_T:g} K",
        )
        sol = pt.solution
        return EnginePoint(
            float(load_pct),
            amb_T,
            overrides,
            self.outputs(sol),
            sol,
            pt.iterations,
            time.perf_counter() - t_start,
            pt.feedback_iterations,
            dict(pt.meta),
        )

    def sweep(self, loads, ambient_temperature=None, overrides=None) -> list[EnginePoint]:
        """Steady states along ``loads`` (solved from the highest load down, warm-started)."""
        order = sorted(range(len(loads)), key=lambda i: -loads[i])
        points = [None] * len(loads)
        for i in order:
            points[i] = self.steady(loads[i], ambient_temperature, overrides)
        return points

    # ------------------------------------------------------------------ transient
    def start_point(self, point: EnginePoint):
        """The state at the start of a solved cycle as an OperatingPoint (a transient's start):
        the periodic solution's last stage values (t = T) with the crank angles brought back
        by one cycle."""
        return self.service.start_state(point)

    def transient(
        self,
        load_steps: list[tuple[float, float]],
        duration: float,
        start_load: float | None = None,
        ambient_temperature: float | None = None,
        overrides: dict | None = None,
        output_step: float = 0.01,
        sensors: dict | None = None,
        limits: dict | None = None,
        seed: int = 0,
        rtol: float = 1e-7,
        method: str = "radau",
    ):
        """Load steps from the periodic steady state at ``start_load`` [%], with the governor and
        the waste-gate controller acting.

        ``method``: ``"radau"`` (default) marches the periodic solver's Radau IIA collocation
        step by step (:class:`~seatwin.assembly.marching.RadauMarcher`, the step of the cycle
        grid, 3 deg CA; load steps take effect at the first step boundary at or after their
        time, within 1 ms); the periodic steady state is a periodic orbit of this integrator.
        ``"idas"``: the variable-step DAE solver (``rtol``), which fails on some load steps
        (corrector convergence at the crank-angle events).

        ``load_steps``: [(time [s], load [%]), ...] in time order; ``duration`` [s]; output
        every ``output_step`` [s]. Returns a DataFrame (``time`` and every true signal of
        :data:`TRANSIENT_SIGNALS`, then the sensor signals ``<name>_meas``): each is measured by
        a :class:`~seatwin.components.sensors.Sensor` (:meth:`Sensor.measure
        <seatwin.components.sensors.Sensor.measure>`: the first-order lag ``tau dx/dt = u - x``
        from equilibrium, exact for piecewise-linear u between output samples, plus held
        Gaussian noise ``sigma w[k]``, the noise sequence ``(seed, signal)``). ``sensors``:
        {signal: (tau [s], sigma [unit], hold [s])} (:meth:`transient_sensor`) or {signal:
        Sensor}, default :data:`SENSORS`. ``limits``: the safety monitor's {signal: (low,
        high)} on the true signals, default :data:`SAFETY_LIMITS`; a trip stops the run and raises
        :class:`~seatwin.assembly.errors.SolverError` with the rows so far in ``partial``.
        ``rtol``: IDAS relative tolerance (1e-7: at 1e-5 the corrector fails right after a
        load step of 5 % and more).
        """
        import pandas as pd
        from seatwin.components.sensors import SafetyMonitor

        steps = sorted((float(t), float(v)) for t, v in load_steps)
        if start_load is None:
            raise ValueError("transient: give start_load, the load [%] before the first step")
        if method not in ("radau", "idas"):
            raise ValueError(f"transient: method must be 'radau' or 'idas', not {method!r}")
        point = self.steady(start_load, ambient_temperature, overrides)
        op = self.start_point(point)
        names = list(TRANSIENT_SIGNALS)
        monitor = SafetyMonitor(SAFETY_LIMITS if limits is None else limits)
        if method == "radau":
            out = self._march(point, steps, duration, output_step, monitor, names,
                              ambient_temperature, overrides)  # fmt: skip
            return self._with_sensors(out, sensors, seed)
        bounds = [0.0] + [t for t, _ in steps if 0.0 < t < duration] + [float(duration)]
        loads = [start_load] + [v for t, v in steps if 0.0 < t < duration]
        frames = []
        for (t0, t1), load in zip(zip(bounds[:-1], bounds[1:], strict=True), loads, strict=True):
            n = max(int(round((t1 - t0) / output_step)), 1)
            grid = np.linspace(t0, t1, n + 1)
            params = self.operating_parameters(load, ambient_temperature, overrides)
            params["crank.p_max"] = point.solution.parameter("crank.p_max")
            try:
                df, op = self.model.simulate(
                    grid,
                    params=params,
                    variables=names,
                    initial=op,
                    rtol=rtol,
                    atol=1e-6,
                    monitor=monitor,
                    return_point=True,
                )
            except SolverError as err:
                done = pd.concat([*frames, err.partial]) if err.partial is not None else None
                raise SolverError(
                    f"engine {self.spec.name!r} transient stopped at load {load:g} %: {err}",
                    partial=done,
                ) from err
            df = df.reset_index() if "time" not in df.columns else df
            df["load_pct"] = load
            frames.append(df if not frames else df.iloc[1:])
        return self._with_sensors(pd.concat(frames, ignore_index=True), sensors, seed)

    @staticmethod
    def transient_sensor(signal: str, tau: float, sigma: float, hold: float, seed: int,
                         duration: float) -> Sensor:  # fmt: skip
        """The :class:`~seatwin.components.sensors.Sensor` that measures ``signal`` in a
        transient: lag ``tau`` [s], held noise ``sigma`` [signal unit] every ``hold`` [s], the
        noise sequence ``(seed, signal)``, a table covering ``duration`` [s]."""
        holds = int(math.floor(duration / hold + 1e-9)) + 2
        return Sensor("sensor", tau=tau, sigma=sigma, sample_period=hold, horizon=holds * hold,
                      seed=seed, stream=signal)  # fmt: skip

    @classmethod
    def _with_sensors(cls, out, sensors, seed):
        out["TC_RPM"] = out["shaft.w"] * 30.0 / math.pi
        out["speed_rpm"] = out["crank.w"] * 30.0 / math.pi
        t = out["time"].to_numpy()
        for name, sensor in (SENSORS if sensors is None else sensors).items():
            if not isinstance(sensor, Sensor):
                sensor = cls.transient_sensor(name, *sensor, seed, float(t[-1] - t[0]))
            out[f"{name}_meas"] = sensor.measure(t, out[name].to_numpy())
        return out

    def _march(self, point, steps, duration, output_step, monitor, names, amb_T, overrides):
        """The Radau transient of :meth:`transient` (the service's march): frame of ``names``
        and ``load_pct`` on the output grid."""
        p_max = point.solution.parameter("crank.p_max")
        changes, loads = [], [point.load_pct]
        for t, load in steps:
            if 0.0 < t < duration:
                params = self.operating_parameters(load, amb_T, overrides)
                params["crank.p_max"] = p_max
                changes.append((t, params))
                loads.append(load)
        out = self.service.march(point, changes, duration, names, output_step, monitor,
                                 label=f"engine {self.spec.name!r} transient")  # fmt: skip
        out["load_pct"] = np.asarray(loads, float)[out.pop("segment").to_numpy()]
        return out

    # ------------------------------------------------------------------ outputs
    def _pmax_cyl(self, sol) -> np.ndarray:
        """Peak pressure of each cylinder [bar]: the vertex of the parabola through the highest
        stage point and its two neighbours (:func:`peak_of_samples`)."""
        P = np.column_stack(sol.columns(self._pressure_names))
        return peak_values(sol.t, P, sol.period) / 1e5

    @property
    def _pressure_names(self) -> list[str]:
        return [f"unit{k}.cyl.p" for k in range(1, self.spec.cylinders + 1)]

    @staticmethod
    def _exhaust_names(k: int) -> tuple[str, str]:
        return f"unit{k}.cyl.exhaust.m_flow", f"unit{k}.cyl.T"

    @property
    def bank_outputs(self) -> dict[str, tuple[str, float, str]]:
        """The default outputs of the further banks of a V engine (none in line): output name
        (``TC_RPM_b``, ``CA_P_b`` ...) -> (variable, scale, unit), from :data:`BANK_OUTPUTS` on
        each bank's components, in the units of :data:`OUTPUTS`."""
        out = {}
        for b in range(1, len(self.spec.banks)):
            suffix = bank_suffix(b)
            for name, (variable, scale) in BANK_OUTPUTS.items():
                out[name + suffix] = (bank_variable(variable, suffix), scale, OUTPUTS[name][0])
        return out

    @property
    def _cycle_means(self) -> list[str]:
        """Every cycle-mean variable the default outputs are made from, all banks."""
        return [*CYCLE_MEANS, *(v for v, _, _ in self.bank_outputs.values()), *self.fuel_names]

    @property
    def _compressor_flows(self) -> list[str]:
        """Mass flow into every compressor of the layout [kg/s] (one per bank)."""
        flow = BANK_OUTPUTS["air_mass_flow"][0]
        return [bank_variable(flow, bank_suffix(b)) for b in range(len(self.spec.banks))]

    @property
    def fuel_names(self) -> list[str]:
        """The cylinders' fuel burning rates [kg/s]; their cycle means sum to the engine's fuel
        consumption."""
        return [f"unit{k}.cyl.fuel_burn_rate" for k in range(1, self.spec.cylinders + 1)]

    def outputs(self, sol: PeriodicSolution) -> dict:
        """The :data:`OUTPUTS` of a solved cycle (units as listed there).

        Fuel consumption (FOC, fuel per cycle) is the fuel the cylinders burn, the cycle mean of
        their burning rates m_f dx_b/dtheta omega. The injection system's flow n m_f omega /
        (4 pi) differs from it by the fuel rack's movement within the cycle (the governor acts
        on the crank-speed ripple, about +0.9 % at 75 % load): the cylinders read the rack
        continuously, there is no sample-and-hold of the injected mass.
        """
        n = self.spec.cylinders
        gas_names = [v for k in range(1, n + 1) for v in self._exhaust_names(k)]
        # every variable below in one evaluation (the solution keeps them)
        sol.columns([*self._cycle_means, *self._pressure_names, *gas_names])
        means = sol.means(self._cycle_means)
        pcyl = self._pmax_cyl(sol)
        p = sol.p
        tau = float(p[self.model.parameter_index["crank.load_torque"]])
        power = tau * float(means["crank.w"])  # [W]
        mdot_f = float(sum(means[f] for f in self.fuel_names))
        fuel = mdot_f * sol.period / n  # [kg] per cylinder and cycle
        # exhaust temperature after each cylinder: the gas temperature averaged over what leaves
        # through the exhaust valve, int m_out T dt / int m_out dt (m_out = -m_flow of the port,
        # positive out of the cylinder; backflow excluded)
        gas = dict(zip(gas_names, sol.columns(gas_names), strict=True))
        w = sol.weights
        exh_cyl = []
        for k in range(1, n + 1):
            flow_name, temp_name = self._exhaust_names(k)
            out_flow = np.maximum(-gas[flow_name], 0.0)
            total = float(w @ out_flow)
            exh_cyl.append(float(w @ (out_flow * gas[temp_name]) / total) if total > 0 else np.nan)
        out = {
            "TC_RPM": float(means["shaft.w"]) * 30.0 / math.pi,
            "Exh_T": float(means["exh.T"]),
            "Exh_T_after_turbine": float(means["turb.T_out"]),
            "Pmax": float(np.max(pcyl)),
            "Pmax_cyl": [float(v) for v in pcyl[:n]],
            "Exh_T_cyl": exh_cyl,
            "CA_P": float(means["rec.p"]) / 1e5,
            "CA_T": float(means["rec.T"]),
            "FOC": mdot_f * 3.6e9 / power if power > 0 else float("nan"),
            "air_mass_flow": float(sum(means[v] for v in self._compressor_flows)),
            "brake_power": power / 1e3,
            "fuel_per_cycle": float(fuel) * 1e3,
            "speed_rpm": float(means["crank.w"]) * 30.0 / math.pi,
        }
        out.update({k: float(means[v]) * c for k, (v, c, _) in self.bank_outputs.items()})
        if self.declared_outputs:
            out.update(evaluate_outputs(sol, self.declared_outputs))
        return out

    def declare_output(self, name: str, definition, scale: float = 1.0, unit: str = "") -> None:
        """Add an output to :meth:`outputs` (and to the points solved from now on):
        ``definition`` is a reduction of any variable of the model over the cycle
        (:class:`~seatwin.assembly.periodic_outputs.Mean`, ``Peak``, ``Minimum``,
        ``WeightedMean``) or its text (``"mean(exh.p)"``, ``"peak(unit1.cyl.p)"``, a bare
        variable name for its mean; ``scale`` and ``unit`` then convert it, e.g. ``1e-5``,
        ``"bar"``). A sensor's measurement is the variable ``<sensor>.y.y``
        (:func:`~seatwin.components.sensors.sensor_signals` lists them). Raises ValueError for a
        name the default outputs use and KeyError for a variable the model lacks.

        Example: the exhaust manifold pressure [bar] and the compressor outlet temperature [K]::

            engine.declare_output("Exh_P", "mean(exh.p)", scale=1e-5, unit="bar")
            engine.declare_output("Comp_T_out", "mean(comp.T_out)", unit="K")
        """
        if isinstance(definition, str):
            definition = parse_output(definition, scale, unit or "")
        n = self.spec.cylinders
        taken = {*OUTPUTS, *(f"{o}{k}" for o in ("Pmax_cyl", "Exh_T_cyl") for k in range(1, n + 1))}
        taken |= set(self.bank_outputs)
        if name in taken:
            raise ValueError(
                f"output {name!r} is one of the engine's default outputs; choose another name"
            )
        check_outputs(self.model, {name: definition})
        if not definition.unit and definition.scale == 1.0:
            # the variable's own unit when no scale converts it
            definition = replace(definition, unit=self.model.unit(definition.variable))
        self.declared_outputs[name] = definition

    @property
    def output_units(self) -> dict[str, str]:
        """Unit of every output of :meth:`outputs`: the defaults (:data:`OUTPUTS`) and the
        declared ones."""
        units = {k: u for k, (u, _) in OUTPUTS.items()}
        units.update({k: unit for k, (_, _, unit) in self.bank_outputs.items()})
        units.update({k: d.unit for k, d in self.declared_outputs.items()})
        return units

    def balances(self, point: EnginePoint) -> dict[str, float]:
        """Whole-engine mass and energy balances over the solved cycle [W, kg/s and -].

        Control volume: ambient air in, exhaust out (every ``Ambient`` of the layout is a
        boundary); over a periodic cycle every volume, cylinder and shaft returns to its state,
        so

            mass:    m_air + sum_k m_fb,k = m_exhaust
            energy:  LHV sum_k m_fb,k + H_air = H_exhaust + P_brake + P_friction + Q_wall
                     + Q_cac + (P_turbine - P_compressor) + Q_manifolds

        summed over the banks of the layout (:func:`~seatwin.models.inline_engine.cycle_balances`,
        which finds the terms from the component types, so an edited engine's added boundaries
        and heat paths are counted too). Returns every term and the relative residuals
        ``mass_balance_error`` (of the exhaust flow) and ``energy_balance_error`` (of the fuel
        energy).
        """
        return cycle_balances(self.system, point.solution)

    def sensitivity(self, point: EnginePoint, wrt: list[str]) -> dict[str, dict[str, float]]:
        """Exact derivatives d output / d parameter at a solved point, {output: {param: value}}.

        Implicit function theorem on the collocation equations (dW/dp = -R_W^-1 R_p, with the
        Newton factorisation) chained with the outputs' derivatives at every stage point:
        cycle means by the same quadrature as :meth:`outputs`, peak pressures at their stage
        point (the derivative of the discrete maximum). Units: output unit per parameter unit
        (SI). ``crank.p_max`` (the friction law's peak pressure) is held at its solved value.

        At a point solved with symmetric cylinders, a parameter of some cylinders only (a leak
        on cylinder 1) is differentiated on the full cycle (:meth:`PeriodicSolution.
        without_symmetry`: one more factorisation, about 0.4 s); a pattern over every cylinder
        (``unit*.cyl.soc``) moves them alike and keeps the symmetric cycle.
        """

        self.check_names(wrt)
        sol = point.solution
        if sol.solver.copy_prefixes and self._tells_cylinders_apart(wrt):
            sol = sol.without_symmetry()
        if any("*" in w for w in wrt):
            # d/d(pattern) = the derivative along the direction that moves every matching
            # parameter alike (one column, not one per parameter)
            members = {w: self.expand(w) for w in wrt}
            names = list(dict.fromkeys(n for w in wrt for n in members[w]))
            row = {n: i for i, n in enumerate(names)}
            V = np.zeros((len(names), len(wrt)))
            for j, w in enumerate(wrt):
                V[[row[n] for n in members[w]], j] = 1.0
            return self._sensitivity(sol, names, V, list(wrt))
        return self._sensitivity(sol, list(wrt))

    def _tells_cylinders_apart(self, wrt) -> bool:
        """Whether some name or pattern of ``wrt`` moves cylinder parameters other than on every
        cylinder alike (the derivative then needs the full cycle)."""
        for w in wrt:
            own = [c for x in self.expand(w) if (c := self.service.unit_of(x))]
            suffixes = {rest for _, rest in own}
            if own and len(own) != self.spec.cylinders * len(suffixes):
                return True
        return False

    def _sensitivity(
        self, sol: PeriodicSolution, wrt: list[str], directions=None, labels=None
    ) -> dict[str, dict[str, float]]:
        """:meth:`sensitivity` of the solution ``sol`` for parameter names (no patterns), or
        along the columns of ``directions`` (a (len(wrt), n) matrix) named ``labels``."""
        if directions is None:
            directions, labels = np.eye(len(wrt)), list(wrt)
        n = self.spec.cylinders
        mean_names = self._cycle_means
        p_names = self._pressure_names
        # declared outputs that are means, peaks or minima of a variable (a flow-weighted mean
        # has no derivative here)
        declared = {
            k: d for k, d in self.declared_outputs.items() if isinstance(d, Mean | Peak | Minimum)
        }
        names = mean_names + p_names
        names += [v for v in dict.fromkeys(d.variable for d in declared.values()) if v not in names]
        dy = stage_sensitivities(sol, names, wrt, directions)  # (ny, npts, n_directions)
        wts = sol.weights / sol.period
        dmean = {nm: wts @ dy[j] for j, nm in enumerate(mean_names)}
        vals = sol.values(names)
        means = {nm: float(wts @ vals[nm].to_numpy()) for nm in mean_names}
        P = vals[p_names].to_numpy()
        # the peak is the parabola vertex through three stage points (peak_of_samples): its
        # derivative is the Lagrange weights at the vertex times the points' derivatives
        peaks = [peak_of_samples(sol.t, P[:, c], sol.period) for c in range(n)]
        dPcyl = [
            sum(wj * dy[len(mean_names) + c, j] for j, wj in zip(idx, w, strict=True)) / 1e5
            for c, (_, idx, w) in enumerate(peaks)
        ]
        dPmax = dPcyl[int(np.argmax([pk[0] for pk in peaks]))]
        tau = sol.parameter("crank.load_torque")
        dtau = np.array([1.0 if w == "crank.load_torque" else 0.0 for w in wrt]) @ directions
        mdot = sum(means[f] for f in self.fuel_names)
        dmdot = sum(dmean[f] for f in self.fuel_names)
        wbar = means["crank.w"]
        foc = mdot * 3.6e9 / (tau * wbar)
        dfoc = foc * (dmdot / mdot - dmean["crank.w"] / wbar - dtau / tau)
        rows = {
            "TC_RPM": dmean["shaft.w"] * 30.0 / math.pi,
            "Exh_T": dmean["exh.T"],
            "Exh_T_after_turbine": dmean["turb.T_out"],
            "Pmax": dPmax,
            "CA_P": dmean["rec.p"] / 1e5,
            "CA_T": dmean["rec.T"],
            "FOC": dfoc,
            "air_mass_flow": sum(dmean[v] for v in self._compressor_flows),
        }
        rows.update({k: dmean[v] * c for k, (v, c, _) in self.bank_outputs.items()})
        rows.update({f"Pmax_cyl{c + 1}": dPcyl[c] for c in range(n)})
        row_of = {nm: j for j, nm in enumerate(names)}
        for k, d in declared.items():
            j = row_of[d.variable]
            if isinstance(d, Mean):
                rows[k] = d.scale * (wts @ dy[j])
                continue
            # a peak (minimum: the peak of -y) is the vertex through three stage points
            sign = 1.0 if isinstance(d, Peak) else -1.0
            _, at, lw = peak_of_samples(sol.t, sign * vals[d.variable].to_numpy(), sol.period)
            rows[k] = d.scale * sum(wj * dy[j, i] for i, wj in zip(at, lw, strict=True))
        return {k: dict(zip(labels, map(float, v), strict=True)) for k, v in rows.items()}
