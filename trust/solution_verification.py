"""Solution verification: observed order, Richardson extrapolation, GCI, residual checks.

In the sense of Roache (1998), Oberkampf & Roy (2010, Ch. 8) and ASME V&V 20-2009 Section 2:
results on three systematically refined grids (or time steps, or tolerances) give the observed
order of accuracy, a Richardson-extrapolated value and the grid convergence index (GCI) of
Celik et al. (2008), whose standard-uncertainty form is the ``u_num`` of the V&V 20 validation
comparison.  See :func:`grid_convergence`, :func:`observed_order`,
:func:`richardson_extrapolation`, :func:`gci_two_grids`, :func:`u_num_from_gci` and
:func:`residual_check`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd
from scipy import optimize

__all__ = [
    "gci_two_grids",
    "grid_convergence",
    "observed_order",
    "residual_check",
    "richardson_extrapolation",
    "u_num_from_gci",
]


def richardson_extrapolation(f1: float, f2: float, r: float, p: float) -> float:
    """Richardson-extrapolated value from a fine and a coarse solution.

    ``f_ext = (r^p f1 - f2) / (r^p - 1)`` (Richardson 1911; Roache 1998; Celik et al. 2008,
    Eq. 6), ``f1`` on the fine grid, ``f2`` on the coarse grid, ``r = h2/h1 > 1`` and
    ``p`` the order of accuracy.
    """
    rp = float(r) ** float(p)
    return (rp * float(f1) - float(f2)) / (rp - 1.0)


def gci_two_grids(f1: float, f2: float, r: float, p: float, fs: float = 3.0) -> float:
    """Relative grid convergence index of the fine solution from two grids and an assumed order.

    ``GCI = Fs |(f1 - f2)/f1| / (r^p - 1)`` (Roache 1994, 1998) with ``p`` the formal order and
    the safety factor ``Fs = 3`` that Roache recommends for two-grid studies.  Returns a
    fraction (multiply by 100 for percent).
    """
    return fs * abs((f1 - f2) / f1) / (float(r) ** float(p) - 1.0)


def observed_order(f1: float, f2: float, f3: float, r21: float, r32: float) -> float:
    """Observed order of accuracy from three solutions (Celik et al. 2008, Eqs. 3-5).

    With ``eps32 = f3 - f2``, ``eps21 = f2 - f1`` and ``s = sign(eps32/eps21)``, the order
    ``p > 0`` solves (Celik et al. 2008, Eqs. 3a-3c, without the outer absolute value)::

        p ln r21 = ln|eps32/eps21| + q(p),   q(p) = ln((r21^p - s) / (r32^p - s))

    closed form ``p = ln|eps32/eps21| / ln r`` when ``r21 = r32 = r``, otherwise by Brent's
    method.  The residual ``h(p) = ln|eps32/eps21| + q(p) - p ln r21`` is strictly decreasing
    in ``p`` (because ``ln r/(r^p - 1) < 1/p < ln r/(1 - r^-p)``), so there is at most one root
    and it exists iff ``h(0+) > 0``: for ``s = +1`` iff ``|eps21|/ln r21 < |eps32|/ln r32``
    (the change per logarithmic refinement step shrinks), for ``s = -1`` iff
    ``|eps21| < |eps32|``.  For a constant ratio both reduce to the convergence-ratio
    criterion ``|R| < 1``, ``R = eps21/eps32`` (Stern et al. 2001).  Celik's outer absolute
    value is dropped on purpose: it returns a positive "order" for divergent sequences.

    Returns
    -------
    float
        ``p``, or NaN when no positive order exists (divergence) or ``eps21``/``eps32`` is 0.
    """
    e21, e32 = f2 - f1, f3 - f2
    if e21 == 0 or e32 == 0:
        return float("nan")
    s = 1.0 if e32 / e21 > 0 else -1.0
    lnr21, lnr32 = math.log(r21), math.log(r32)
    ln_ratio = math.log(abs(e32 / e21))
    if math.isclose(r21, r32, rel_tol=1e-14):
        p = ln_ratio / lnr21
        return p if p > 0 else float("nan")

    def h(p: float) -> float:
        if s > 0:
            q = math.log(math.expm1(p * lnr21) / math.expm1(p * lnr32))
        else:
            q = math.log((r21**p + 1.0) / (r32**p + 1.0))
        return ln_ratio + q - p * lnr21

    lo = 1e-10
    if not h(lo) > 0:
        return float("nan")
    hi = 1.0
    while h(hi) > 0:
        hi *= 2.0
        if hi > 1e3:
            return float("nan")
    return float(optimize.brentq(h, lo, hi, xtol=1e-15, rtol=4 * np.finfo(float).eps))


def grid_convergence(
    h: Sequence[float],
    f: Any,
    fs: float = 1.25,
    p_formal: float | None = None,
    names: Sequence[str] | None = None,
    zero_tol: float = 1e-14,
    zero_atol: float | Sequence[float] = 0.0,
) -> pd.DataFrame:
    """Three-grid solution verification: observed order, Richardson extrapolation, GCI.

    Procedure of Celik, Ghia, Roache, Freitas, Coleman & Raad (2008), "Procedure for
    estimation and reporting of uncertainty due to discretization in CFD applications",
    ASME J. Fluids Eng. 130, 078001, with the safety factor ``Fs = 1.25`` for three grids
    (Roache 1998):

    1. sort by representative size ``h1 < h2 < h3``; ``r21 = h2/h1``, ``r32 = h3/h2``;
    2. observed order ``p`` by :func:`observed_order`;
    3. ``f_ext = (r21^p f1 - f2)/(r21^p - 1)`` (:func:`richardson_extrapolation`);
    4. ``e_a21 = |(f1 - f2)/f1|``, ``e_ext21 = |(f_ext - f1)/f_ext|``;
    5. ``GCI_fine21 = Fs e_a21 / (r21^p - 1)`` (relative) and the absolute
       ``Fs |f1 - f2| / (r21^p - 1)`` in the quantity's unit.

    The behaviour is classified by whether a positive order exists (see
    :func:`observed_order`; for a constant refinement ratio this is exactly the criterion on
    the convergence ratio ``R = eps21/eps32`` of Stern, Wilson, Coleman & Paterson 2001, ASME
    J. Fluids Eng. 123, which is reported as ``R``):

    ``"monotone"`` (``eps21``, ``eps32`` of one sign, order exists): the Celik GCI above.
    ``"oscillatory"`` (signs alternate, order exists): the order is reported for information,
        but the uncertainty is the oscillation half-range ``U = (f_max - f_min)/2`` over the
        three solutions (Stern et al. 2001), used as ``gci_fine_abs``.
    ``"divergent"`` / ``"oscillatory divergent"`` (no positive order): no GCI and no
        ``u_num`` (NaN) - refine further, or the solutions are not in the asymptotic range.
    ``"exact"`` (``eps21 = eps32 = 0``): GCI and ``u_num`` are 0.
    ``"indeterminate"`` (``eps21 = 0`` only: the fine pair agrees, the coarse does not).

    "Zero" means ``|eps| <= max(zero_tol * max(|f|), zero_atol)``: round-off, or a change below
    the quantity's solver noise ``zero_atol`` (e.g. the study's output ``resolution``), which
    would otherwise be classified at random.  With ``p_formal`` given, a
    note flags an observed order differing from it by more than 10 % (outside the
    asymptotic range the GCI is less reliable; Oberkampf & Roy 2010, Ch. 8).

    Parameters
    ----------
    h:
        Three representative grid sizes (cell size, time step, tolerance...), any order.
    f:
        The three solutions in the order of ``h``: shape ``(3,)`` or ``(3, m)`` for ``m``
        quantities, or a DataFrame with 3 rows and one column per quantity.
    fs:
        Safety factor (1.25 for three grids).
    p_formal:
        Formal order of the scheme, if known.
    names:
        Names of the quantities (default: DataFrame columns, or ``q0, q1, ...``).
    zero_tol, zero_atol:
        Relative and absolute (quantity unit; scalar or one per quantity) thresholds below
        which a difference ``eps`` counts as zero.

    Returns
    -------
    pandas.DataFrame
        One row per quantity: ``quantity``, ``h1``, ``h2``, ``h3``, ``f1``, ``f2``, ``f3``
        (fine to coarse), ``r21``, ``r32``, ``eps21``, ``eps32``, ``R``, ``convergence``,
        ``p``, ``f_ext``, ``e_a21``, ``e_ext21``, ``gci_fine`` (relative, fraction),
        ``gci_fine_abs``, ``u_num`` (``gci_fine_abs / fs`` = ``|f1 - f_ext|``, see
        :func:`u_num_from_gci`) and ``note``.
    """
    h = np.asarray(h, dtype=float)
    if h.shape != (3,) or np.any(h <= 0):
        raise ValueError(f"need three positive grid sizes, got {h}")
    if isinstance(f, pd.DataFrame):
        names = list(f.columns) if names is None else list(names)
        F = f.to_numpy(dtype=float)
    else:
        F = np.asarray(f, dtype=float)
        if F.ndim == 1:
            F = F[:, None]
    if F.shape[0] != 3:
        raise ValueError(f"need the solutions on three grids (3 rows), got shape {F.shape}")
    names = [f"q{j}" for j in range(F.shape[1])] if names is None else list(names)
    order = np.argsort(h)
    h1, h2, h3 = h[order]
    if not (h1 < h2 < h3):
        raise ValueError(f"grid sizes must be distinct, got {h}")
    r21, r32 = h2 / h1, h3 / h2
    atol = np.broadcast_to(np.asarray(zero_atol, dtype=float), (F.shape[1],))
    recs = []
    for j, name in enumerate(names):
        f1, f2, f3 = F[order, j]
        scale = max(abs(f1), abs(f2), abs(f3), np.finfo(float).tiny)
        e21, e32 = f2 - f1, f3 - f2
        zero = max(zero_tol * scale, float(atol[j]))
        z21 = abs(e21) <= zero
        z32 = abs(e32) <= zero
        p = f_ext = e_ext = gci = gci_abs = np.nan
        e_a = abs(e21 / f1) if f1 != 0 else np.nan
        note = ""
        if z21 and z32:
            conv, R = "exact", np.nan
            f_ext, e_ext, gci, gci_abs = f1, 0.0, 0.0, 0.0
            note = f"no change between the levels (|eps21|, |eps32| <= {zero:.3g})"
        elif z21:
            conv, R = "indeterminate", 0.0
            note = (
                f"eps21 = 0 (|eps21| <= {zero:.3g}) but eps32 != 0: order undefined; refine further"
            )
        elif z32:
            conv, R = "divergent", np.inf
            note = f"eps32 = 0 (|eps32| <= {zero:.3g}) but eps21 != 0: no convergence trend"
        else:
            R = e21 / e32
            p = observed_order(f1, f2, f3, r21, r32)
            if R > 0:
                conv = "monotone" if np.isfinite(p) else "divergent"
            else:
                conv = "oscillatory" if np.isfinite(p) else "oscillatory divergent"
            if conv == "monotone":
                rp = r21**p
                f_ext = richardson_extrapolation(f1, f2, r21, p)
                e_ext = abs((f_ext - f1) / f_ext) if f_ext != 0 else np.nan
                gci = fs * e_a / (rp - 1.0) if np.isfinite(e_a) else np.nan
                gci_abs = fs * abs(e21) / (rp - 1.0)
            elif conv == "oscillatory":
                gci_abs = 0.5 * (max(f1, f2, f3) - min(f1, f2, f3))
                gci = gci_abs / abs(f1) if f1 != 0 else np.nan
                note = "oscillatory convergence: uncertainty = half the oscillation range"
            else:
                note = "divergent: no GCI; refine further or check the solver"
        if p_formal is not None and np.isfinite(p) and abs(p - p_formal) > 0.1 * p_formal:
            note = (note + "; " if note else "") + (
                f"observed order {p:.3g} differs from formal {p_formal:g} by more than 10 %"
            )
        recs.append(
            {
                "quantity": name,
                "h1": h1,
                "h2": h2,
                "h3": h3,
                "f1": f1,
                "f2": f2,
                "f3": f3,
                "r21": r21,
                "r32": r32,
                "eps21": e21,
                "eps32": e32,
                "R": R,
                "convergence": conv,
                "p": p,
                "f_ext": f_ext,
                "e_a21": e_a,
                "e_ext21": e_ext,
                "gci_fine": gci,
                "gci_fine_abs": gci_abs,
                "u_num": u_num_from_gci(gci_abs, coverage=fs),
                "note": note,
            }
        )
    return pd.DataFrame(recs)


def u_num_from_gci(gci_abs: Any, coverage: float = 1.25) -> Any:
    """Standard numerical uncertainty from an absolute GCI: ``u_num = GCI / coverage``.

    With ``coverage`` the safety factor ``Fs`` the GCI was made with (default 1.25, three
    grids), ``GCI / Fs = |f1 - f_ext|`` is the Richardson estimate of the discretisation error
    itself (Celik et al. 2008, Eqs. 6 and 10), used as the standard uncertainty ``u_num`` of the
    ASME V&V 20-2009 comparison (seatwin's convention, docs/trust.md).  V&V 20 (Section 2-5)
    reads the GCI as an expanded uncertainty; other divisors (1.15 is quoted for
    ``Fs = 1.25``, 2 for a Gaussian reading; neither checked against the standard's text here)
    give a smaller ``u_num`` and hence a smaller ``u_val``, which makes the V&V 20 verdict
    "model error real" easier to reach.  NaN in, NaN out; scalars and arrays accepted.
    """
    out = np.asarray(gci_abs, dtype=float) / float(coverage)
    return float(out) if out.ndim == 0 else out


def residual_check(
    residuals: Mapping[str, Any], tol: float | Mapping[str, float], factor: float = 10.0
) -> pd.DataFrame:
    """Conservation residuals against the solver tolerance.

    A residual series (e.g. mass or energy balance error per point, in the balance's unit or
    normalised) passes when ``max |r| <= factor * tol``: a conserved quantity should be
    satisfied to the order of the solver tolerance (iterative-error part of solution
    verification, Roache 1998; Oberkampf & Roy 2010, Ch. 7); ``factor`` allows the usual
    order-of-magnitude slack between a local solver tolerance and a global balance.

    Returns
    -------
    pandas.DataFrame
        Columns ``name``, ``n``, ``max_abs``, ``rms``, ``tol``, ``factor``, ``ratio``
        (``max_abs / tol``) and ``passed``.
    """
    recs = []
    for name, r in residuals.items():
        r = np.abs(np.asarray(r, dtype=float).ravel())
        t = float(tol[name]) if isinstance(tol, Mapping) else float(tol)
        mx = float(np.max(r)) if r.size else np.nan
        recs.append(
            {
                "name": name,
                "n": int(r.size),
                "max_abs": mx,
                "rms": float(np.sqrt(np.mean(r**2))) if r.size else np.nan,
                "tol": t,
                "factor": float(factor),
                "ratio": mx / t if t > 0 else np.inf,
                "passed": bool(np.isfinite(mx) and mx <= factor * t),
            }
        )
    return pd.DataFrame(recs)
