"""Trust assurance for any model: validation, verification, robustness, the trust table.

Model-agnostic statistical core after Jeon & Theotokatos (2024), *A framework to assure the
trustworthiness of physical model-based digital twins for marine engines* (Sections 4.1, 5.4,
Tables 5, 8, 10-15), extended with ASME V&V 20 validation uncertainty, bootstrap confidence
intervals, solution verification (Roache / Celik et al. GCI), range-independent robustness
measures and Sobol indices.

Modules
-------
:mod:`seatwin.trust.spec`
    The study specification (TOML) and its validation (its parts: ``spec_schema``,
    ``spec_toml``, ``spec_types``, ``spec_parse``).
:mod:`seatwin.trust.validation`
    Percentage errors against acceptance limits (Eq. 2, Table 10); the V&V 20 comparison.
:mod:`seatwin.trust.verification`
    Both kinds of verification under one name: Spearman coefficients with bootstrap CIs,
    trade-off checks (Tables 11-13; :mod:`seatwin.trust.tradeoffs`, the bootstrap in
    :mod:`seatwin.trust.bootstrap`); grid convergence (observed order, Richardson, GCI;
    :mod:`seatwin.trust.solution_verification`).
:mod:`seatwin.trust.robustness`
    Uncertainty ratios (Eqs. 4-6, Table 14), elasticities, ratio convergence, Sobol indices.
:mod:`seatwin.trust.numerical`
    Numerical verification of a model: three-level GCI checks at a production level,
    conservation residuals, their verdict.
:mod:`seatwin.trust.table`
    The trust table (Tables 5/15), envelope status, non-regression, reports and plots (its
    parts: ``table_model``, ``table_assessment``, ``table_plots``, ``table_report``).
:mod:`seatwin.trust.compare`
    Non-regression between two saved assessments (``seatwin trust-compare``).
:mod:`seatwin.trust.assess`
    The driver: :func:`~seatwin.trust.assess.assess` runs validation, verification, robustness
    and the trust table of any model from a study file, every evaluation through the batch
    runner (parallel, resumable); not imported here (it needs :mod:`seatwin.assembly`).
:mod:`seatwin.trust.models`
    Which model an assessment evaluates: a model name (registry or ``seatwin.models`` entry
    point), a System, a built model, a builder function; study files never name code.
:mod:`seatwin.trust.skeleton`
    A complete, commented study file for a model (``seatwin trust init``).

The ``seatwin trust``, ``seatwin trust init`` and ``seatwin trust-compare OLD NEW`` commands are
in the command line's package (``cli/trust_commands.py``, module ``seatwin.trust_commands``).

Nothing here knows about a particular model: results come in as DataFrames of inputs and
outputs (from any batch runner) and go out as DataFrames and tables.  See ``docs/trust.md``.
"""

# from the facades (spec, table, verification), so that importing the package binds them
from .robustness import (
    elasticity,
    elasticity_regression,
    minmax,
    ratio_convergence,
    sample_variance,
    sobol_indices,
    uncertainty_ratio,
    uncertainty_ratios,
)
from .spec import SpecError, StudySpec, load_spec, parse_spec
from .table import (
    Assessment,
    Cell,
    TrustTable,
    build_trust_table,
    carry_over_validation,
    compare_assessments,
    envelope_status,
    write_report,
)
from .validation import AcceptanceLimit, percentage_validation, vv20_validation
from .verification import bootstrap_ci, grid_convergence, spearman, tradeoff_checks

__all__ = [
    "AcceptanceLimit",
    "Assessment",
    "Cell",
    "SpecError",
    "StudySpec",
    "TrustTable",
    "bootstrap_ci",
    "build_trust_table",
    "carry_over_validation",
    "compare_assessments",
    "elasticity",
    "elasticity_regression",
    "envelope_status",
    "grid_convergence",
    "load_spec",
    "minmax",
    "parse_spec",
    "percentage_validation",
    "ratio_convergence",
    "sample_variance",
    "sobol_indices",
    "spearman",
    "tradeoff_checks",
    "uncertainty_ratio",
    "uncertainty_ratios",
    "vv20_validation",
    "write_report",
]
