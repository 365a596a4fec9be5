"""Calibration of model parameters against reference measurements, for any model.

Any model exposed to the batch-study runner (:mod:`seatwin.studies`, a
:class:`~seatwin.studies.ModelSpec` whose evaluator takes parameters by dotted name as
design columns) can be calibrated.  A :class:`CalibrationProblem` names the tuned parameters
(:class:`TunedParameter`, with bounds) and the reference measurements (:class:`Target`: one
output at one operating point, with its standard uncertainty).  Every evaluation is one
:func:`~seatwin.studies.run_study` call over the design *parameter vectors x distinct
operating points*, so it runs in this process or on Dask and resumes after an interruption.

With predictions ``y_i(theta)``, reference values ``m_i`` and standard uncertainties ``u_i`` of
the ``n`` targets, the weighted residuals and the objective are (Bard 1974, ch. 4; Seber & Wild
1989, ch. 2)::

    r_i(theta) = (y_i(theta) - m_i) / u_i,         S(theta) = sum_i r_i**2   (weighted SSE)

Two methods:

* :func:`calibrate_nsga3`: the multi-objective form of Jeon & Theotokatos (NSGA-III, Deb & Jain
  2014, via pymoo), one objective per target group ``g``: ``f_g = sqrt(mean_{i in g} r_i**2)``
  (``|r_i|`` for one target per group).  The compromise solution is the member of the final
  non-dominated set with the smallest ``S``.
* :func:`calibrate_least_squares`: trust-region Gauss-Newton (``scipy.optimize.least_squares``,
  ``method="trf"``) on ``r`` with the parameters scaled to ``z = (theta - lower) / (upper -
  lower)`` in ``[0, 1]``, and the Jacobian from the model's exact sensitivities (``kind=
  "sensitivity"`` columns ``d(OUT)/d(PARAM)``) or finite differences.  At the optimum::

      J_ij = d y_i / d theta_j,   W = diag(1 / u_i**2),   F = J^T W J   (Fisher information)
      cov(theta) = F^-1 (pseudo-inverse when singular),   u(theta_j) = sqrt(cov_jj)
      rho_jk = cov_jk / (u_j u_k)

  Identifiability: the singular values ``s_k`` of the scaled Jacobian ``J_z = W^(1/2) J
  diag(upper - lower)``; a combination ``v_k`` (right singular vector) with ``s_k < 1e-6 max(s)``
  or a pair with ``|rho| > 0.99`` is reported (:class:`IdentifiabilityWarning`).

Modules, in the problem / algorithm / result style of pymoo: :mod:`.problem` (what to tune
against what), :mod:`.batches` (the batch bookkeeping both algorithms share), :mod:`.least_squares`
and :mod:`.nsga3` (the algorithms), :mod:`.result` (the result and parameter files) and
:mod:`.cases` (cases as data files). See ``docs/calibration.md`` for the equations, their
sources and examples.
"""

from .batches import Batches
from .cases import CalibrationCase, read_calibration_cases
from .least_squares import calibrate_least_squares
from .nsga3 import calibrate_nsga3
from .problem import (
    CalibrationError,
    CalibrationProblem,
    Evaluation,
    IdentifiabilityWarning,
    SensitivityColumns,
    Target,
    TunedParameter,
    read_targets,
    sensitivity_evaluator,
    sensitivity_spec,
)
from .result import (
    CORRELATION_LIMIT,
    SINGULAR_RATIO,
    CalibrationResult,
    predict_targets,
    save_parameter_file,
)

__all__ = [
    "CORRELATION_LIMIT",
    "SINGULAR_RATIO",
    "Batches",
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
