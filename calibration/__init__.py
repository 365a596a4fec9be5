"""Calibration of model parameters against reference measurements (any model of the batch
runner, :mod:`seatwin.studies`): the problem (tuned parameters with bounds, targets with
uncertainties), the methods (weighted least squares with exact sensitivities, NSGA-III) and the
result with its identifiability report, and the cases as data files (:mod:`.cases`). See
``docs/calibration.md``.
"""

from .cases import CalibrationCase, read_calibration_cases
from .core import (
    CORRELATION_LIMIT,
    SINGULAR_RATIO,
    CalibrationError,
    CalibrationProblem,
    CalibrationResult,
    Evaluation,
    IdentifiabilityWarning,
    SensitivityColumns,
    Target,
    TunedParameter,
    calibrate_least_squares,
    calibrate_nsga3,
    predict_targets,
    read_targets,
    save_parameter_file,
    sensitivity_evaluator,
    sensitivity_spec,
)

__all__ = [
    "CORRELATION_LIMIT",
    "SINGULAR_RATIO",
    "CalibrationCase",
    "CalibrationError",
    "CalibrationProblem",
    "CalibrationResult",
    "Evaluation",
    "IdentifiabilityWarning",
    "SensitivityColumns",
    "Target",
    "TunedParameter",
    "calibrate_least_squares",
    "calibrate_nsga3",
    "predict_targets",
    "read_calibration_cases",
    "read_targets",
    "save_parameter_file",
    "sensitivity_evaluator",
    "sensitivity_spec",
]
