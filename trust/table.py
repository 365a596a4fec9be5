"""The trust table (Tables 5 and 15), the validated envelope, non-regression, reports and plots.

This module gives them under one name; its parts are, from the bottom up:

:mod:`seatwin.trust.table_model`
    The cells and the table (:class:`Cell`, :class:`TrustTable`), the overall verdict rule,
    :func:`build_trust_table` and :func:`envelope_status`.
:mod:`seatwin.trust.table_assessment`
    :class:`Assessment` (one version's results) and non-regression between two
    (:func:`compare_assessments`, :func:`carry_over_validation`, the paper's Phase 2 rule).
:mod:`seatwin.trust.table_plots`
    :func:`plot_spearman`, :func:`plot_histograms`, :func:`plot_validation` (PNG).
:mod:`seatwin.trust.table_report`
    :func:`write_report`: Markdown, HTML and JSON with the tables in the paper's formats.
"""

from __future__ import annotations

# the names outside __all__ (DEFAULT_REQUIRED, TRUSTWORTHY, ...) are re-exported as `X as X`
from .table_assessment import Assessment, carry_over_validation, compare_assessments
from .table_model import (
    CONDITIONS,
    CRITERIA,
    STEPS,
    Cell,
    TrustTable,
    build_trust_table,
    envelope_status,
)
from .table_model import DEFAULT_REQUIRED as DEFAULT_REQUIRED
from .table_model import NOT_TRUSTWORTHY as NOT_TRUSTWORTHY
from .table_model import PARTIAL_TRUST as PARTIAL_TRUST
from .table_model import TRUSTWORTHY as TRUSTWORTHY
from .table_plots import plot_histograms, plot_spearman, plot_validation
from .table_report import write_report

__all__ = [
    "CONDITIONS",
    "CRITERIA",
    "STEPS",
    "Assessment",
    "Cell",
    "TrustTable",
    "build_trust_table",
    "carry_over_validation",
    "compare_assessments",
    "envelope_status",
    "plot_histograms",
    "plot_spearman",
    "plot_validation",
    "write_report",
]
