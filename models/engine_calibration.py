"""Calibration and validation of the W8L50DF reference engine (seed paper Sections 5.3, 5.4.1).

The calibration machinery is generic (:mod:`seatwin.assembly.calibration`); this module holds
the engine's cases:

- :func:`table4_problem`: the paper's Table 4 case, turbine mass-flow and efficiency scale
  factors at 75 % load against the TC speed and the turbine inlet and outlet temperatures
  (16,690 rev/min, 749 K, 594 K: published);
- :func:`wide_problem`: weighted least squares over a wider set (turbine and compressor map
  multipliers, combustion timing and duration, compression ratio, charge-air cooler water
  temperature, friction) against all six outputs and the air flow at the calibration loads;
- :func:`validation_table`: the paper's Table 10 (Eq. 2 percentage errors per parameter and
  load against the acceptable errors), each row marked as a calibration or validation point
  and with its reference's status (published / estimated).

The acceptable errors are read from the engine's study file (``w8l50df/trust.toml``,
``[acceptance.limits]``: the paper's Table 10 right column), so validation and the trust
assessment use one set of limits.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
from seatwin.assembly.calibration import CalibrationProblem, TunedParameter, read_targets
from seatwin.assembly.study import ModelSpec

from .engine_model import W8L50DF

#: the project's calibrated parameter file (written by ``seatwin calibrate``; the default of
#: ``seatwin validate`` and ``seatwin demo``)
CALIBRATED = W8L50DF / "parameters_calibrated.csv"
#: loads [%] whose shop-trial values the least-squares calibration uses; the others validate
CALIBRATION_LOADS = (100.0, 50.0, 25.0)
#: the outputs of the paper's Table 10
TABLE10 = ("TC_RPM", "Exh_T", "Pmax", "CA_P", "CA_T", "FOC")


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


def current_values(parameter_file=None) -> dict:
    """{name: value} of a parameter file (default: the model's own), names as in the file
    (``unit*.cyl.soc`` stays a pattern): the start of a calibration."""
    from .parameters import read_parameter_file

    rows = read_parameter_file(parameter_file or W8L50DF / "parameters.csv")
    return {r.name: r.value for r in rows}


def _tuned(name, lower, upper, unit, start) -> TunedParameter:
    value = start.get(name)
    inside = value is not None and lower < value < upper
    return TunedParameter(name, lower, upper, initial=value if inside else None, unit=unit)


def table4_problem(parameter_file=None) -> CalibrationProblem:
    """Seed paper Table 4: ``turb.flow_scale`` [-] and ``turb.eff_scale`` [-] at 75 % load,
    starting from the parameter file's values."""
    start = current_values(parameter_file)
    params = [
        # the lower bound reaches below the wide case's 0.33: with the estimated dwell cams the
        # 75 % engine passes about 8 % more air than estimated, and the published temperatures
        # ask for a turbine about 20 % smaller than the map's estimate (optimum 0.334, 1 % above
        # 0.33, where NSGA-III's population closed in from one side only)
        _tuned("turb.flow_scale", 0.25, 0.49, "1", start),
        _tuned("turb.eff_scale", 0.85, 1.10, "1", start),
    ]
    targets = read_targets(
        W8L50DF / "shop_trial.csv",
        outputs=("TC_RPM", "Exh_T", "Exh_T_after_turbine"),
        where={"load_pct": [75]},
    )
    return CalibrationProblem(engine_spec(parameter_file), params, targets)


#: the wider least-squares set: name, lower, upper, unit (bounds: physically plausible ranges)
WIDE_PARAMETERS = (
    ("turb.flow_scale", 0.33, 0.49, "1"),
    # the turbocharger's efficiency: the compressor's and turbine's scale factors are not
    # separately identifiable from these targets (correlation -0.999 when both were tuned), so
    # only the turbine's is, and it stands for the product
    ("turb.eff_scale", 0.85, 1.10, "1"),
    # combustion: with the Woschni multiplier and the compression ratio also free, Pmax and
    # FOC at two loads cannot tell them apart (correlations of +-1.000 between all seven); the
    # multiplier stays 1 and the compression ratio 12 (estimates, SOURCES.md 7)
    ("unit*.cyl.soc", -0.35, 0.05, "rad"),  # start of combustion, -20..+3 deg CA
    ("unit*.cyl.duration", 0.6, 1.75, "rad"),  # Wiebe duration (99.9 %) 34..100 deg CA
    # Wiebe shape m >= 0.8: below it the burn rate rises as (theta - soc)^m with an unbounded
    # slope at the start, and the peak pressure stops converging with the grid (m = 0.3: GCI
    # 1.5 % between 120, 240 and 480 intervals)
    ("unit*.cyl.wiebe_m", 0.8, 2.5, "1"),
    ("unit*.cyl.duration_fuel_exponent", 0.0, 1.2, "1"),  # duration ~ fuel^k (0: fixed)
    # intake cam closing 470-516 deg from firing TDC: seat closing (0.5 mm lash, 30 % ramps)
    # from about 74 to 28 deg before BDC, strong to mild Miller (SOURCES.md 3 and 7)
    ("unit*.iv.closing", 8.20, 9.00, "rad"),
    # exhaust cam closing 404-430 deg: seat closing (0.8 mm lash) 36-62 deg after the gas-exchange
    # TDC, the valve overlap and with it the scavenging air (SOURCES.md 7: EVC about 50 deg ATDC)
    ("unit*.ev.closing", 7.05, 7.50, "rad"),
    # variable inlet valve closing (engine.toml [valve_timing]): the delay of the intake closing
    # at low load, 0-52 deg CA (the 25 % point tells it; at 50 % and above it is inactive)
    ("vic.y_low", 0.0, 0.9, "rad"),
    ("cat_set.k", 305.0, 322.0, "K"),  # charge-air thermostat set point
    ("crank.fmep_A", 1.5e4, 1.0e5, "Pa"),  # Chen-Flynn constant friction term
)


def wide_problem(loads=CALIBRATION_LOADS, parameter_file=None, outputs=None) -> CalibrationProblem:
    """Weighted least squares over :data:`WIDE_PARAMETERS` against the shop-trial values of
    ``outputs`` (default: Table 10's six and the air flow) at ``loads`` [%], starting from the
    parameter file's values."""
    start = current_values(parameter_file)
    params = [_tuned(n, lo, hi, u, start) for n, lo, hi, u in WIDE_PARAMETERS]
    outputs = tuple(outputs or (*TABLE10, "air_mass_flow"))
    targets = read_targets(
        W8L50DF / "shop_trial.csv",
        outputs=outputs,
        where={"load_pct": [float(v) for v in loads]},
    )
    return CalibrationProblem(engine_spec(parameter_file), params, targets)


def acceptance_limits() -> dict:
    """Table 10's acceptable errors, from the engine's study file: {output: AcceptanceLimit}."""
    from seatwin.trust.spec import load_spec

    return dict(load_spec(W8L50DF / "trust.toml").acceptance.limits)


def validation_table(points, calibration_loads=CALIBRATION_LOADS) -> tuple[pd.DataFrame, str]:
    """Table 10 rows of solved ``points`` (EnginePoints) and the verdict.

    Rows: ``parameter, load_pct, reference, predicted, error_pct`` (Eq. 2: (OP - RD)/RD 100),
    ``limit_pct, pass, status`` (of the reference: published / estimated) and ``role``
    (``calibration`` when the load's values were calibration targets, else ``validation``).
    Verdict: ``pass`` (every row), ``partial`` (some) or ``fail`` (none).
    """
    from seatwin.trust.validation import percentage_validation

    ref = pd.read_csv(W8L50DF / "shop_trial.csv", comment="#")
    loads = {float(pt.load_pct): pt for pt in points}
    ref = ref[ref.load_pct.isin(list(loads)) & ref.parameter.isin(TABLE10)]
    ref = ref.assign(output=ref.parameter, condition=ref.load_pct.astype(float))
    pairs = zip(ref.output, ref.condition, strict=True)
    predicted = {(o, c): float(loads[c].outputs[o]) for o, c in pairs}
    judged = percentage_validation(ref, predicted, acceptance_limits())
    cal = {float(v) for v in calibration_loads}
    rows = {
        "parameter": judged.output,
        "load_pct": judged.condition.astype(float),
        "reference": judged.reference,
        "predicted": judged.predicted,
        "error_pct": judged.error_pct,
        "limit_pct": judged.limit_eff_pct,
        "pass": judged.passed.astype(bool),
        "status": judged.status,
        "role": ["calibration" if c in cal else "validation" for c in judged.condition],
    }
    table = pd.DataFrame(rows)
    n_pass = int(table["pass"].sum()) if len(table) else 0
    verdict = "pass" if n_pass == len(table) and n_pass else ("partial" if n_pass else "fail")
    return table, verdict
