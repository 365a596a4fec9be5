"""Bootstrap confidence intervals of vectorised statistics (percentile and BCa).

:func:`bootstrap_ci` resamples the rows of its data jointly from a seeded generator and returns
a :class:`BootstrapResult`; the trade-off checks (:mod:`seatwin.trust.tradeoffs`) and the
robustness measures (:mod:`seatwin.trust.robustness`) take their intervals from it.

Why the bootstrap is not ``scipy.stats.bootstrap`` (a missing feature, checked with scipy
1.17): the trade-off checks of a deterministic monotone response have every resampled Spearman
coefficient equal to +-1, and ``scipy.stats.bootstrap(method="BCa")`` then returns NaN with a
``DegenerateDataWarning``, where :func:`bootstrap_ci` reports the single-point interval
(``method_used = "degenerate"``) that a confirmed direction needs; it also falls back to the
percentile interval element by element where the acceleration is undefined. Percentile and
BCa intervals share one resampling path here. Both methods are tested against
``scipy.stats.bootstrap`` where it is defined (tests/test_trust_stats.py).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import special

from ._util import as_rng

__all__ = ["BootstrapResult", "bootstrap_ci"]


@dataclass(frozen=True)
class BootstrapResult:
    """Result of :func:`bootstrap_ci`; arrays have the shape of the statistic.

    Attributes
    ----------
    estimate:
        The statistic on the original sample.
    low, high:
        Confidence limits.
    se:
        Bootstrap standard error (standard deviation of the replicates, ``ddof=1``).
    method:
        Requested method (``"percentile"`` or ``"bca"``).
    method_used:
        Per element: ``"bca"``, ``"percentile"`` (requested, or BCa fell back because its bias
        or acceleration was undefined) or ``"degenerate"`` (all replicates equal).
    level, n_boot:
        Confidence level and number of resamples.
    replicates:
        The bootstrap replicates, shape ``(n_boot, *shape)``.
    """

    estimate: np.ndarray
    low: np.ndarray
    high: np.ndarray
    se: np.ndarray
    method: str
    method_used: np.ndarray
    level: float
    n_boot: int
    replicates: np.ndarray


def _apply_rows(
    statistic: Callable[..., Any],
    arrays: Sequence[np.ndarray],
    index_rows: Callable[[int, int], np.ndarray],
    n_rows: int,
    width: int,
    max_elements: int,
) -> np.ndarray:
    """Evaluate ``statistic`` on ``arrays[idx]`` for blocks of index rows (memory-bounded)."""
    block = max(1, int(max_elements // max(width, 1)))
    out = []
    for a in range(0, n_rows, block):
        b = min(n_rows, a + block)
        idx = index_rows(a, b)
        out.append(np.asarray(statistic(*[arr[idx] for arr in arrays]), dtype=float))
    return np.concatenate(out, axis=0)


def bootstrap_ci(
    statistic: Callable[..., Any],
    data: Sequence[Any],
    n_boot: int = 2000,
    level: float = 0.95,
    method: str = "bca",
    seed: int | np.random.Generator | None = 0,
    max_elements: int = 4_000_000,
) -> BootstrapResult:
    """Nonparametric (paired) bootstrap confidence interval of a vectorised statistic.

    Resamples the rows (first axis) of every array in ``data`` jointly, ``n_boot`` times with
    replacement, from a seeded ``numpy.random.Generator`` (Efron & Tibshirani, *An Introduction
    to the Bootstrap*, 1993).

    * ``method="percentile"`` (Efron & Tibshirani Ch. 13): ``[q_{a/2}, q_{1-a/2}]`` of the
      replicates, ``a = 1 - level``.
    * ``method="bca"`` (bias-corrected and accelerated, Efron 1987; Efron & Tibshirani Ch. 14):
      quantiles at ``a_1 = Phi(z0 + (z0 + z_{a/2}) / (1 - acc (z0 + z_{a/2})))`` and likewise
      ``a_2`` with ``z_{1-a/2}``, where ``z0 = Phi^-1((#{theta* < theta} + #{theta* = theta}/2)
      / B)`` and the acceleration from the jackknife values ``theta_(i)``:
      ``acc = sum (mean - theta_(i))^3 / (6 [sum (mean - theta_(i))^2]^(3/2))``.  Where ``z0``
      or ``acc`` is undefined (e.g. all replicates on one side) the element falls back to the
      percentile interval, and where all replicates are equal the interval is that value
      (``method_used`` records which).

    Parameters
    ----------
    statistic:
        ``statistic(*arrays)`` where each array has a leading *batch* axis and then the sample
        axis: shapes ``(m, n, ...)`` in, ``(m, ...)`` out.  It is called on the original sample
        (``m = 1``), on resamples and (BCa) on jackknife samples of size ``n - 1``.
    data:
        Arrays with the same length ``n`` along their first axis.
    n_boot:
        Number of bootstrap resamples (>= 100 sensible for percentile, >= 1000 for BCa).
    level:
        Confidence level in (0, 1).
    method:
        ``"bca"`` or ``"percentile"``.
    seed:
        Seed or Generator; the same seed gives the same resamples.
    max_elements:
        Bound on the number of array elements built per call of ``statistic``.

    Returns
    -------
    BootstrapResult
    """
    if method not in ("bca", "percentile"):
        raise ValueError(f"method must be 'bca' or 'percentile', got {method!r}")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    if int(n_boot) < 2:
        raise ValueError(f"n_boot must be >= 2, got {n_boot!r}")
    arrays = [np.asarray(a, dtype=float) for a in data]
    n = len(arrays[0])
    if any(len(a) != n for a in arrays):
        raise ValueError("all data arrays need the same length along axis 0")
    if n < 3:
        raise ValueError(f"bootstrap needs at least 3 samples, got {n}")
    width = sum(int(np.prod(a.shape)) for a in arrays)
    theta = np.asarray(statistic(*[a[None] for a in arrays]), dtype=float)[0]
    rng = as_rng(seed)
    idx_all = rng.integers(0, n, size=(int(n_boot), n), dtype=np.int64)
    reps = _apply_rows(
        statistic, arrays, lambda a, b: idx_all[a:b], int(n_boot), width, max_elements
    )
    alpha = 1.0 - level
    flat_reps = reps.reshape(int(n_boot), -1)
    flat_theta = theta.reshape(-1)
    k = flat_theta.size
    low = np.full(k, np.nan)
    high = np.full(k, np.nan)
    used = np.full(k, method, dtype=object)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        se = np.nanstd(flat_reps, axis=0, ddof=1)
        pct = np.nanquantile(flat_reps, [alpha / 2, 1 - alpha / 2], axis=0)
    low[:], high[:] = pct[0], pct[1]
    if method == "bca":
        base = np.arange(n - 1)
        jack = _apply_rows(
            statistic,
            arrays,
            lambda a, b: base[None, :] + (base[None, :] >= np.arange(a, b)[:, None]),
            n,
            width,
            max_elements,
        ).reshape(n, -1)
        zl, zu = special.ndtri(alpha / 2), special.ndtri(1 - alpha / 2)
        for j in range(k):
            r = flat_reps[:, j]
            r = r[np.isfinite(r)]
            t = flat_theta[j]
            if not np.isfinite(t) or len(r) < 2:
                used[j] = "percentile"
                continue
            p0 = (np.sum(r < t) + 0.5 * np.sum(r == t)) / len(r)
            z0 = special.ndtri(p0)
            jj = jack[:, j]
            d = np.nanmean(jj) - jj
            den = 6.0 * np.nansum(d**2) ** 1.5
            acc = np.nansum(d**3) / den if den > 0 else 0.0
            if not (np.isfinite(z0) and np.isfinite(acc)):
                used[j] = "percentile"
                continue
            a1 = special.ndtr(z0 + (z0 + zl) / (1 - acc * (z0 + zl)))
            a2 = special.ndtr(z0 + (z0 + zu) / (1 - acc * (z0 + zu)))
            if not (np.isfinite(a1) and np.isfinite(a2)):
                used[j] = "percentile"
                continue
            low[j], high[j] = np.quantile(r, [a1, a2])
    for j in range(k):
        r = flat_reps[:, j]
        r = r[np.isfinite(r)]
        if len(r) and np.all(r == r[0]):
            used[j] = "degenerate"
            low[j] = high[j] = r[0]
    shape = theta.shape
    return BootstrapResult(
        estimate=theta,
        low=low.reshape(shape),
        high=high.reshape(shape),
        se=se.reshape(shape),
        method=method,
        method_used=used.reshape(shape),
        level=float(level),
        n_boot=int(n_boot),
        replicates=reps,
    )
