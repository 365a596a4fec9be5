"""Verification: trade-off soundness by rank correlation, and numerical (solution) verification.

Two meanings of "verification" meet here; each has its module, and this one gives both under
one name.

1. **The paper's verification** (Jeon & Theotokatos 2024, Section 5.4.2, Eq. 3, Tables 11-13):
   a sensitivity study over a Latin-hypercube design; Spearman's rank correlation between every
   varied input and every output; the sign of each coefficient compared with the trade-off
   direction reported in the literature.  Here every coefficient gets a bootstrap confidence
   interval, and a direction counts as **confirmed only when its interval excludes zero and its
   sign matches** the expected one (the paper compares point estimates only).  See
   :func:`spearman`, :func:`spearman_matrix`, :func:`bootstrap_ci`, :func:`tradeoff_checks`,
   :func:`tradeoff_table`, :func:`tradeoff_verdict` (:mod:`seatwin.trust.tradeoffs`; the
   bootstrap in :mod:`seatwin.trust.bootstrap`, which says why it is not
   ``scipy.stats.bootstrap``).

2. **Solution verification** in the sense of Roache (1998), Oberkampf & Roy (2010, Ch. 8) and
   ASME V&V 20-2009 Section 2: results on three systematically refined grids (or time steps,
   or tolerances) give the observed order of accuracy, a Richardson-extrapolated value and the
   grid convergence index (GCI) of Celik et al. (2008), whose standard-uncertainty form is the
   ``u_num`` of the V&V 20 validation comparison.  See :func:`grid_convergence`,
   :func:`observed_order`, :func:`richardson_extrapolation`, :func:`gci_two_grids`,
   :func:`u_num_from_gci` and :func:`residual_check`
   (:mod:`seatwin.trust.solution_verification`).
"""

from __future__ import annotations

from .bootstrap import BootstrapResult, bootstrap_ci
from .solution_verification import (
    gci_two_grids,
    grid_convergence,
    observed_order,
    residual_check,
    richardson_extrapolation,
    u_num_from_gci,
)
from .tradeoffs import (
    CONFIRMED,
    CONTRADICTED,
    NOT_SIGNIFICANT,
    bootstrap_spearman,
    spearman,
    spearman_eq3,
    spearman_matrix,
    tradeoff_checks,
    tradeoff_table,
    tradeoff_verdict,
)
from .tradeoffs import NO_EXPECTATION as NO_EXPECTATION  # public constants outside __all__
from .tradeoffs import NOT_ASSESSABLE as NOT_ASSESSABLE

__all__ = [
    "CONFIRMED",
    "CONTRADICTED",
    "NOT_SIGNIFICANT",
    "BootstrapResult",
    "bootstrap_ci",
    "bootstrap_spearman",
    "gci_two_grids",
    "grid_convergence",
    "observed_order",
    "residual_check",
    "richardson_extrapolation",
    "spearman",
    "spearman_eq3",
    "spearman_matrix",
    "tradeoff_checks",
    "tradeoff_table",
    "tradeoff_verdict",
    "u_num_from_gci",
]
