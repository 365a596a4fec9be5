"""Robustness: the paper's uncertainty ratio, range-independent measures and Sobol indices.

1. **Paper view** (Jeon & Theotokatos 2024, Section 5.4.3, Eqs. 4-6, Table 14): inputs and
   outputs of a Monte Carlo sample are min-max normalised to [0, 1] (Eq. 4), their sample
   variances computed (Eq. 5, ``n - 1``) and the uncertainty ratio ``R = S_out^2 / S_in^2``
   (Eq. 6) of every output to every input must stay below 1 ("the DT should not introduce
   additional uncertainty").  See :func:`minmax`, :func:`sample_variance`,
   :func:`uncertainty_ratio`, :func:`uncertainty_ratios`, :func:`ratio_table`,
   :func:`robustness_verdict`.

   Two properties of Eq. 6 matter when reading it.  (a) After min-max normalisation any affine
   map ``y = a x + b`` gives ``R = 1`` exactly, whatever ``a``: R measures the *shape* of the
   output distribution relative to the input's, not the magnitude of the sensitivity.  (b) R
   depends on the chosen input range (``y = x^2`` gives 16/15 on [0, 1] but close to 1 on
   [10, 11]).  Hence the range-independent measures below.

2. **Beyond the paper**: elasticities ``d ln y / d ln x`` at the mean (:func:`elasticity`,
   :func:`elasticity_regression`), the convergence of R with the sample size
   (:func:`ratio_convergence`), and variance-based Sobol indices, first-order and total, from
   Saltelli (2010) sampling with Jansen estimators and bootstrap CIs
   (:func:`saltelli_sample`, :func:`saltelli_design`, :func:`sobol_indices`,
   :func:`sobol_analyze`).

Libraries: the Saltelli sample is SALib's (``SALib.sample.sobol``), the Saltelli first-order and
Jansen total-effect estimators are SALib's (``SALib.analyze.sobol.first_order`` /
``total_order``, applied to whole bootstrap batches at once). Kept here, because SALib lacks
them: Jansen's first-order estimator (the default: non-negative in expectation and with a
smaller error than Saltelli's for small indices, Saltelli et al. 2010, Sec. 4), percentile
bootstrap intervals (SALib gives a normal approximation, ``1.96 sd`` of its resamples, which
is symmetric where the index is near 0 or 1) and the design as a table for any batch runner.
The percentile bootstrap intervals of the ratios are ``scipy.stats.bootstrap``'s (points
resampled jointly, one vectorised call); those of the Sobol indices are
:func:`seatwin.trust.verification.bootstrap_ci`'s, whose statistic takes the three Saltelli
blocks of unequal shape in one batch (see there for why it is kept).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd
from SALib.analyze import sobol as salib_sobol
from SALib.sample import sobol as salib_sobol_sample
from scipy import stats

from ._util import NOT_ASSESSED, as_rng, fmt_num, verdict_from_flags
from .bootstrap import bootstrap_ci

#: A ratio within this relative distance below the threshold counts as equal to it (fails), so
#: that a ratio equal to 1 in exact arithmetic (any affine map) cannot pass by rounding.
_RATIO_RTOL = 1e-9

#: R within this relative distance of 1, with an affine response, is R = 1 by construction.
_AFFINE_RTOL = 1e-9

#: Why a ratio of exactly 1 says nothing (reason text of the verdict).
BY_CONSTRUCTION = (
    "R = 1 by construction: the output is an affine function of the input and is normalised "
    "over its own sample range, where Eqs. 4-6 give R = 1 whatever the slope, so the ratio "
    "cannot judge it (not counted; with several groups ratio_normalisation = 'pooled' "
    "normalises over all of them, or use a Sobol design)"
)


def _affine(x: np.ndarray, y: np.ndarray) -> bool:
    """Whether normalised ``y`` is ``x`` or ``1 - x`` to rounding (an affine response)."""
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 3:
        return False
    d = min(np.max(np.abs(y[ok] - x[ok])), np.max(np.abs(y[ok] - (1.0 - x[ok]))))
    return bool(d <= 1e-7)


__all__ = [
    "BY_CONSTRUCTION",
    "elasticity",
    "elasticity_regression",
    "minmax",
    "ratio_convergence",
    "ratio_table",
    "robustness_verdict",
    "saltelli_design",
    "saltelli_sample",
    "sample_variance",
    "sobol_analyze",
    "sobol_from_design",
    "sobol_indices",
    "uncertainty_ratio",
    "uncertainty_ratios",
    "uncertainty_ratios_separate",
]


# --------------------------------------------------------------------------------------------
# Eqs. 4-6
def minmax(x: Any, axis: int = 0) -> np.ndarray:
    """Min-max normalisation to [0, 1] along ``axis``.

    ``x~_i = (x_i - min(x)) / (max(x) - min(x))``  (Jeon & Theotokatos 2024, Eq. 4).  A constant
    sample (``max = min``) has no scale: it maps to 0 (so its variance is 0).
    """
    x = np.asarray(x, dtype=float)
    lo = np.min(x, axis=axis, keepdims=True)
    span = np.max(x, axis=axis, keepdims=True) - lo
    with np.errstate(invalid="ignore", divide="ignore"):
        z = (x - lo) / span
    return np.where(span > 0, z, 0.0)


def sample_variance(x: Any, axis: int = 0) -> np.ndarray | float:
    """Unbiased sample variance ``S^2 = sum (x_i - mean)^2 / (n - 1)`` (paper Eq. 5)."""
    v = np.var(np.asarray(x, dtype=float), axis=axis, ddof=1)
    return float(v) if np.ndim(v) == 0 else v


def uncertainty_ratio(x_in: Any, y_out: Any) -> float:
    """Uncertainty ratio of one output to one input, both min-max normalised.

    ``R = S_out^2 / S_in^2`` (paper Eq. 6) with ``S^2`` from Eq. 5 of the Eq. 4-normalised
    samples.  NaN when the input is constant; 0 when the output is constant.
    """
    v_in = sample_variance(minmax(x_in))
    v_out = sample_variance(minmax(y_out))
    return float(v_out / v_in) if v_in > 0 else float("nan")


def _normalise(
    a: np.ndarray, lo: np.ndarray | None, hi: np.ndarray | None, axis: int
) -> np.ndarray:
    if lo is None:
        return minmax(a, axis=axis)
    span = hi - lo
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(span > 0, (a - lo) / span, 0.0)


def _ratio_ci(
    xa: np.ndarray, ya: np.ndarray, ranges: tuple, n_boot: int, level: float, rng
) -> tuple[np.ndarray, np.ndarray]:
    """Percentile bootstrap CI of every ratio ``R[i, j]`` by ``scipy.stats.bootstrap`` (points
    resampled jointly; fixed ranges held, a group's own min/max recomputed per resample)."""
    xlo, xhi, ylo, yhi = ranges

    def norm(a: np.ndarray, lo, hi) -> np.ndarray:
        # a: (k, ..., n), the sample on the last axis
        if lo is None:
            return minmax(a, axis=-1)
        shape = (-1,) + (1,) * (a.ndim - 1)
        return _normalise(a, np.reshape(lo, shape), np.reshape(hi, shape), -1)

    k_in = xa.shape[1]

    def stat(z: np.ndarray, axis: int = -1) -> np.ndarray:
        # one sample of the inputs and outputs side by side (scipy broadcasts several samples
        # against each other, which k_in != k_out columns cannot): rows resampled jointly
        a, b = z[:k_in], z[k_in:]
        vi = np.var(norm(a, xlo, xhi), axis=-1, ddof=1)  # (k_in, ...)
        vo = np.var(norm(b, ylo, yhi), axis=-1, ddof=1)  # (k_out, ...)
        with np.errstate(invalid="ignore", divide="ignore"):
            return vo[None, :] / vi[:, None]  # (k_in, k_out, ...)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # constant resamples: NaN ratios, not an error
        res = stats.bootstrap(
            (np.hstack([xa, ya]),),
            stat,
            vectorized=True,
            axis=0,
            n_resamples=int(n_boot),
            confidence_level=level,
            method="percentile",
            rng=rng,
        )
    return np.asarray(res.confidence_interval.low), np.asarray(res.confidence_interval.high)


def uncertainty_ratios(
    X: pd.DataFrame,
    Y: pd.DataFrame,
    threshold: float = 1.0,
    groups: Any = None,
    normalise: str | Mapping[str, Sequence[float]] = "group",
    n_boot: int = 0,
    level: float = 0.95,
    seed: int | np.random.Generator | None = 0,
) -> pd.DataFrame:
    """Table 14 in long form: the ratio of every output to every input (per group, e.g. load).

    ``R = S_out^2 / S_in^2`` of the min-max normalised samples (Eqs. 4-6); a row passes when
    ``R < threshold`` (paper: 1).  Note the paper's setting: each input is varied in its own
    Monte Carlo sample (the output variance then comes from that input alone); when several
    inputs vary in one sample, ``S_out^2`` contains all their contributions and the ratio per
    input differs only through ``S_in^2`` - use one sample per input, or read the Sobol
    indices for attribution.

    Parameters
    ----------
    X, Y:
        Inputs and outputs of the Monte Carlo sample (one row per point).
    threshold:
        Pass limit: ``R < threshold (1 - 1e-9)``; the 1e-9 keeps ratios that equal the
        threshold up to rounding (R = 1 for an affine map) from passing.
    groups:
        ``None``, a column name of ``X`` (removed from the inputs) or one label per row.
    normalise:
        Where the min and max of Eq. 4 come from.  ``"group"`` (default): from the sample of
        the group itself - Eq. 4 literally, under which any affine input-output relation
        gives ``R = 1`` exactly.  ``"pooled"``: from the whole sample over all groups (e.g. the
        output's range over all loads), while the variances stay per group.  A mapping
        ``{name: (min, max)}``: fixed ranges (e.g. the declared input ranges); names not in it
        use the group's sample.  The paper's Table 14 values (down to 0.000 for outputs that
        vary monotonically with the input) are consistent with a normalisation range wider
        than the per-load sample, not with Eq. 4 applied per load.
    n_boot, level, seed:
        With ``n_boot > 0``, a percentile bootstrap CI of every ratio (with ``"group"``
        normalisation the min/max are recomputed on every resample; otherwise the ranges
        are held fixed).

    Returns
    -------
    pandas.DataFrame
        Columns ``group`` (only with ``groups``), ``input``, ``output``, ``n``, ``var_in``,
        ``var_out`` (normalised variances), ``ratio``, ``ci_low``/``ci_high`` (NaN without
        bootstrap), ``threshold``, ``passed``, ``normalise`` (how Eq. 4 was applied) and
        ``by_construction`` (R = 1 because the response is affine and normalised over its own
        range: not a judgement of the model, see :data:`BY_CONSTRUCTION`; ``passed`` is false
        and :func:`robustness_verdict` leaves the row out).
    """
    if len(X) != len(Y):
        raise ValueError("X and Y need the same number of rows")
    if isinstance(groups, str):
        g = X[groups].to_numpy()
        X = X.drop(columns=[groups])
    elif groups is not None:
        g = np.asarray(groups)
    else:
        g = None
    if isinstance(normalise, str) and normalise not in ("group", "pooled"):
        raise ValueError(f"normalise must be 'group', 'pooled' or a mapping, got {normalise!r}")
    X_all = X.to_numpy(dtype=float)
    Y_all = Y.to_numpy(dtype=float)

    def bounds(frame: pd.DataFrame, arr: np.ndarray, sub: np.ndarray):
        if normalise == "group":
            return None, None
        lo = np.nanmin(sub, axis=0) if len(sub) else np.full(arr.shape[1], np.nan)
        hi = np.nanmax(sub, axis=0) if len(sub) else np.full(arr.shape[1], np.nan)
        if normalise == "pooled":
            return np.nanmin(arr, axis=0), np.nanmax(arr, axis=0)
        lo, hi = lo.copy(), hi.copy()
        for j, name in enumerate(frame.columns):
            if name in normalise:
                lo[j], hi[j] = (float(v) for v in normalise[name])
        return lo, hi

    labels = [None] if g is None else list(dict.fromkeys(g.tolist()))
    recs = []
    rng = as_rng(seed)
    how = normalise if isinstance(normalise, str) else "fixed ranges"
    for lab in labels:
        m = slice(None) if lab is None else (g == lab)
        xa = X_all[m]
        ya = Y_all[m]
        xlo, xhi = bounds(X, X_all, xa)
        ylo, yhi = bounds(Y, Y_all, ya)
        xn = _normalise(xa, xlo, xhi, 0)
        yn = _normalise(ya, ylo, yhi, 0)
        vin = np.var(xn, axis=0, ddof=1)
        vout = np.var(yn, axis=0, ddof=1)
        lo = hi = None
        if n_boot > 0:
            lo, hi = _ratio_ci(xa, ya, (xlo, xhi, ylo, yhi), n_boot, level, rng)
        for i, inp in enumerate(X.columns):
            for j, out in enumerate(Y.columns):
                ratio = vout[j] / vin[i] if vin[i] > 0 else np.nan
                affine = bool(
                    np.isfinite(ratio)
                    and abs(ratio - 1.0) <= _AFFINE_RTOL
                    and _affine(xn[:, i], yn[:, j])
                )
                rec = {
                    "input": inp,
                    "output": out,
                    "n": int(len(xa)),
                    "var_in": float(vin[i]),
                    "var_out": float(vout[j]),
                    "ratio": float(ratio),
                    "ci_low": np.nan if lo is None else float(lo[i, j]),
                    "ci_high": np.nan if hi is None else float(hi[i, j]),
                    "threshold": float(threshold),
                    "passed": bool(
                        np.isfinite(ratio) and ratio < threshold * (1 - _RATIO_RTOL) and not affine
                    ),
                    "normalise": how,
                    "by_construction": affine,
                }
                if g is not None:
                    rec = {"group": lab, **rec}
                recs.append(rec)
    return pd.DataFrame(recs)


def uncertainty_ratios_separate(
    design: pd.DataFrame,
    Y: pd.DataFrame,
    varied: str = "varied",
    groups: str | None = None,
    **kwargs: Any,
) -> pd.DataFrame:
    """:func:`uncertainty_ratios` for a one-input-at-a-time design (``separate = true`` cases).

    ``design[varied]`` names the input sampled in each row; for every such input the ratio
    uses only its rows and only that input (the paper's Table 14 setting, where each input has
    its own Monte Carlo sample).  ``groups`` is a column of ``design`` (e.g. the load).
    Keyword arguments go to :func:`uncertainty_ratios`.
    """
    if len(design) != len(Y):
        raise ValueError("design and Y need the same number of rows")
    frames = []
    for name in dict.fromkeys(design[varied]):
        m = (design[varied] == name).to_numpy()
        X = design.loc[m, [name]].reset_index(drop=True)
        g = None if groups is None else design.loc[m, groups].to_numpy()
        frames.append(uncertainty_ratios(X, Y.loc[m].reset_index(drop=True), groups=g, **kwargs))
    return pd.concat(frames, ignore_index=True)


def ratio_table(ratios: pd.DataFrame, digits: int = 3) -> pd.DataFrame:
    """Table 14 layout: rows ``(input, group)``, one column per output, ratios rounded."""
    idx = ["input", "group"] if "group" in ratios.columns else ["input"]
    outs = list(dict.fromkeys(ratios["output"]))
    wide = ratios.pivot_table(index=idx, columns="output", values="ratio", sort=False)
    return wide.reindex(columns=outs).round(digits)


def robustness_verdict(
    ratios: pd.DataFrame, inputs: Sequence[str] | None = None
) -> tuple[str, str]:
    """Verdict and reason of the robustness step from :func:`uncertainty_ratios` rows.

    A parameter (output) passes when all its ratios (over the selected inputs and groups) are
    below the threshold; ``"pass"`` if all parameters pass, ``"fail"`` if none, ``"partial"``
    otherwise; no rows gives ``"not assessed"``.  Rows with ``by_construction`` (R = 1 of an
    affine response normalised over its own range) are not judged and are named with the
    reason; when no row is left the verdict is ``"not assessed"``.
    """
    if ratios is None or len(ratios) == 0:
        return NOT_ASSESSED, "no Monte Carlo study"
    r = ratios if inputs is None else ratios[ratios["input"].isin(list(inputs))]
    if len(r) == 0:
        return NOT_ASSESSED, "no Monte Carlo study for these inputs"
    has_group = "group" in r.columns

    def where(b) -> str:
        return f"{b.input}->{b.output}" + (f"@{b.group}" if has_group else "")

    flagged = (
        r["by_construction"].fillna(False).astype(bool).to_numpy()
        if "by_construction" in r.columns
        else np.zeros(len(r), dtype=bool)
    )
    judged = r[~flagged]
    notes = []
    if flagged.any():
        notes.append(f"{BY_CONSTRUCTION}: " + ", ".join(where(b) for b in r[flagged].itertuples()))
    if len(judged) == 0:
        return NOT_ASSESSED, "; ".join(notes)
    per_out = judged.groupby("output", sort=False)["passed"].all()
    verdict = verdict_from_flags(per_out)
    thr = float(judged["threshold"].iloc[0])
    i = int(np.nanargmax(judged["ratio"].to_numpy())) if judged["ratio"].notna().any() else 0
    worst = judged.iloc[i]
    parts = [
        f"{int(per_out.sum())}/{len(per_out)} parameters with all uncertainty ratios < {thr:g}",
        f"max R {fmt_num(worst['ratio'])} ({worst['input']}->{worst['output']}"
        + (f" @{worst['group']}" if has_group else "")
        + ")",
    ]
    unjudged = sorted(set(r.loc[flagged, "output"]) - set(judged["output"]))
    if unjudged:
        parts[0] += f" ({', '.join(unjudged)}: not assessable)"
    bad = judged[~judged["passed"]]
    if len(bad):
        parts.append("R >= threshold: " + ", ".join(where(b) for b in bad.itertuples()))
    return verdict, "; ".join(parts + notes)


# --------------------------------------------------------------------------------------------
# Range-independent measures
def elasticity(dydx: Any, x_mean: Any, y_mean: Any) -> np.ndarray | float:
    """Elasticity (logarithmic sensitivity) at the mean.

    ``e = d ln y / d ln x = (dy/dx) * x_mean / y_mean``: the percentage change of ``y`` per
    percent change of ``x``, independent of the width of the sampled range (Saltelli et al.,
    *Global Sensitivity Analysis: The Primer*, 2008, Sec. 1.2).  It depends on the origin of
    the scales: use absolute units (kelvin, not degrees Celsius).  NaN where ``y_mean = 0``.
    """
    with np.errstate(invalid="ignore", divide="ignore"):
        e = np.asarray(dydx, dtype=float) * np.asarray(x_mean, dtype=float)
        e = e / np.asarray(y_mean, dtype=float)
    e = np.where(np.asarray(y_mean, dtype=float) == 0, np.nan, e)
    return float(e) if e.ndim == 0 else e


def elasticity_regression(X: pd.DataFrame, Y: pd.DataFrame) -> pd.DataFrame:
    """Elasticities from a multiple linear regression of every output on all inputs.

    Fits ``y = b0 + sum_i b_i x_i`` by least squares and returns
    ``e_i = b_i * mean(x_i) / mean(y)`` (:func:`elasticity`), i.e. ``d ln y / d ln x_i`` at the
    sample mean of the linear surrogate.  ``r2`` is the fit's coefficient of determination; a
    low value means the linear surrogate, and with it the elasticity, is a poor summary.

    Returns
    -------
    pandas.DataFrame
        Columns ``input``, ``output``, ``slope`` (``b_i``), ``x_mean``, ``y_mean``,
        ``elasticity`` and ``r2``.
    """
    x = X.to_numpy(dtype=float)
    A = np.column_stack([np.ones(len(x)), x])
    recs = []
    for out in Y.columns:
        y = Y[out].to_numpy(dtype=float)
        coef, *_ = np.linalg.lstsq(A, y, rcond=None)
        resid = y - A @ coef
        ss_tot = np.sum((y - y.mean()) ** 2)
        r2 = 1.0 - np.sum(resid**2) / ss_tot if ss_tot > 0 else np.nan
        for i, inp in enumerate(X.columns):
            recs.append(
                {
                    "input": inp,
                    "output": out,
                    "slope": float(coef[i + 1]),
                    "x_mean": float(x[:, i].mean()),
                    "y_mean": float(y.mean()),
                    "elasticity": elasticity(coef[i + 1], x[:, i].mean(), y.mean()),
                    "r2": float(r2),
                }
            )
    return pd.DataFrame(recs)


def ratio_convergence(
    x: Any, y: Any, n_points: int = 20, n_min: int = 10, threshold: float = 1.0
) -> pd.DataFrame:
    """Uncertainty ratio (Eq. 6) over growing prefixes of the sample.

    For ``n`` on a geometric grid from ``n_min`` to the full size, ``R_n`` is computed on the
    first ``n`` points, with the min-max normalisation (Eq. 4) redone on that prefix.  A ratio
    whose trace still drifts near the end is not converged in the sample count (standard Monte
    Carlo practice, e.g. Oberkampf & Roy 2010, Ch. 13).  The sample must be in random (not
    sorted) order.

    Returns
    -------
    pandas.DataFrame
        Columns ``n``, ``ratio``, ``rel_change`` (``R_n / R_N - 1``) and ``passed``
        (``R_n < threshold``).
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    N = len(x)
    if N < max(3, n_min):
        raise ValueError(f"need at least {max(3, n_min)} points, got {N}")
    ns = np.unique(np.geomspace(n_min, N, n_points).round().astype(int))
    rs = np.array([uncertainty_ratio(x[:n], y[:n]) for n in ns])
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = rs / rs[-1] - 1.0
    passed = rs < threshold * (1 - _RATIO_RTOL)
    return pd.DataFrame({"n": ns, "ratio": rs, "rel_change": rel, "passed": passed})


# --------------------------------------------------------------------------------------------
# Sobol indices
def saltelli_sample(
    n: int, d: int, seed: int | np.random.Generator | None = 0, method: str = "sobol"
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Saltelli (2010) sampling matrices in the unit hypercube.

    Two independent base matrices ``A`` and ``B`` (``n x d``) - the two halves of one
    ``2d``-dimensional scrambled Sobol' sequence (``method="sobol"``, Saltelli et al. 2010,
    Sec. 3; ``n`` should be a power of 2) or plain pseudo-random numbers (``"random"``) - and
    the ``d`` matrices ``AB_i`` equal to ``A`` with column ``i`` taken from ``B``.  The model is
    then run ``n (d + 2)`` times.

    Returns
    -------
    (A, B, AB)
        Shapes ``(n, d)``, ``(n, d)``, ``(d, n, d)``.
    """
    rng = as_rng(seed)
    n, d = int(n), int(d)
    if method == "sobol":
        # SALib's Saltelli sampler (scrambled Sobol' sequence of dimension 2d, rows
        # [A_j, AB_1j, ..., AB_dj, B_j]); it warns when n is not a power of 2
        problem = {"num_vars": d, "names": [f"x{i}" for i in range(d)], "bounds": [[0.0, 1.0]] * d}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            X = salib_sobol_sample.sample(
                problem, n, calc_second_order=False, scramble=True, seed=rng
            )
        X = X.reshape(n, d + 2, d)
        A, B = X[:, 0, :].copy(), X[:, -1, :].copy()
        AB = np.ascontiguousarray(X[:, 1:-1, :].transpose(1, 0, 2))
        return A, B, AB
    if method != "random":
        raise ValueError(f"method must be 'sobol' or 'random', got {method!r}")
    base = rng.random((n, 2 * d))
    A, B = base[:, :d], base[:, d:]
    AB = np.repeat(A[None], d, axis=0)
    for i in range(d):
        AB[i, :, i] = B[:, i]
    return A, B, AB


def _ppf_of(spec: Any) -> Callable[[np.ndarray], np.ndarray]:
    if callable(spec):
        return spec
    if hasattr(spec, "ppf"):
        return spec.ppf
    lo, hi = (float(v) for v in spec)
    return lambda u: lo + u * (hi - lo)


def saltelli_design(
    inputs: Mapping[str, Any],
    n: int,
    seed: int | np.random.Generator | None = 0,
    method: str = "sobol",
) -> pd.DataFrame:
    """Design table for a Sobol study, to be evaluated by any runner.

    ``inputs`` maps each name to ``(low, high)`` (uniform), to a callable mapping uniforms in
    [0, 1] to the input's distribution (inverse CDF), or to an object with a ``ppf`` method
    (e.g. :class:`seatwin.trust.spec.InputSpec`, a frozen ``scipy.stats`` distribution).

    Returns
    -------
    pandas.DataFrame
        ``n (d + 2)`` rows: the input columns, ``block`` (``"A"``, ``"B"``, or the input name
        whose column comes from ``B``) and ``row`` (0..n-1 within the block).  Pass it with the
        model outputs to :func:`sobol_from_design`.
    """
    names = list(inputs)
    d = len(names)
    A, B, AB = saltelli_sample(n, d, seed=seed, method=method)
    ppfs = [_ppf_of(inputs[k]) for k in names]

    def scaled(U: np.ndarray) -> np.ndarray:
        return np.column_stack([ppfs[i](U[:, i]) for i in range(d)])

    blocks = [("A", A), ("B", B)] + [(names[i], AB[i]) for i in range(d)]
    frames = []
    for label, U in blocks:
        f = pd.DataFrame(scaled(U), columns=names)
        f["block"] = label
        f["row"] = np.arange(len(U))
        frames.append(f)
    return pd.concat(frames, ignore_index=True)


def _sobol_stat(first_order: str) -> Callable[..., np.ndarray]:
    def stat(fa: np.ndarray, fb: np.ndarray, fab: np.ndarray) -> np.ndarray:
        # fa, fb: (m, n); fab: (m, n, d) -> (m, 2, d): [S1, ST]. SALib's estimators take the
        # sample along axis 0: (n, m, d) here, one column per batch and input
        m, n, d = fab.shape
        A = np.broadcast_to(fa.T[:, :, None], (n, m, d))
        B = np.broadcast_to(fb.T[:, :, None], (n, m, d))
        AB = fab.transpose(1, 0, 2)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # SALib warns on a constant output (indices 0)
            st = salib_sobol.total_order(A, AB, B)
            if first_order == "saltelli":
                s1 = salib_sobol.first_order(A, AB, B)
            else:  # Jansen (1999): not in SALib
                v = np.var(np.concatenate([fa, fb], axis=1), axis=1)[:, None]
                with np.errstate(invalid="ignore", divide="ignore"):
                    s1 = (v - 0.5 * np.mean((fb[:, :, None] - fab) ** 2, axis=1)) / v
        return np.stack([s1, st], axis=1)

    return stat


def sobol_indices(
    f_A: Any,
    f_B: Any,
    f_AB: Any,
    names: Sequence[str] | None = None,
    n_boot: int = 500,
    level: float = 0.95,
    seed: int | np.random.Generator | None = 0,
    first_order: str = "jansen",
) -> pd.DataFrame:
    """First-order and total Sobol indices with bootstrap confidence intervals.

    With ``V = Var[f(A), f(B)]`` (both base samples pooled) and ``f_AB_i`` the outputs on
    ``AB_i`` (:func:`saltelli_sample`):

    * total effect, Jansen (1999) estimator (Saltelli et al. 2010, Table 2):
      ``V_Ti = 1/(2n) sum_j (f(A)_j - f(AB_i)_j)^2``, ``S_Ti = V_Ti / V`` (SALib's
      ``total_order``);
    * first order, ``first_order="jansen"`` (default; Jansen 1999, as listed in Saltelli et al.
      2010, Table 2): ``V_i = V - 1/(2n) sum_j (f(B)_j - f(AB_i)_j)^2`` (not in SALib); or
      ``first_order="saltelli"`` (Saltelli et al. 2010, Table 2):
      ``V_i = 1/n sum_j f(B)_j (f(AB_i)_j - f(A)_j)`` (SALib's ``first_order``).
      ``S_i = V_i / V``, ``V`` the variance (1/(2n)) of ``f(A)`` and ``f(B)`` pooled.

    CIs: percentile bootstrap over the ``n`` rows (``A_j``, ``B_j``, ``AB_ij`` resampled
    together; Archer, Saltelli & Sobol 1997).  With a Sobol'-sequence design the rows are not
    independent and the bootstrap overstates the error - a conservative CI.

    Parameters
    ----------
    f_A, f_B:
        Outputs on ``A`` and ``B``, shape ``(n,)``.
    f_AB:
        Outputs on ``AB_i``, shape ``(d, n)``.
    names:
        Input names (default ``x0, x1, ...``).
    n_boot, level, seed:
        Bootstrap settings; ``n_boot = 0`` skips the CIs.

    Returns
    -------
    pandas.DataFrame
        One row per input: ``input``, ``S1``, ``S1_low``, ``S1_high``, ``S1_se``, ``ST``,
        ``ST_low``, ``ST_high``, ``ST_se``.
    """
    if first_order not in ("jansen", "saltelli"):
        raise ValueError("first_order must be 'jansen' or 'saltelli'")
    fa = np.asarray(f_A, dtype=float)
    fb = np.asarray(f_B, dtype=float)
    fab = np.asarray(f_AB, dtype=float)
    if fab.ndim != 2 or fab.shape[1] != len(fa) or len(fb) != len(fa):
        raise ValueError(f"shapes: f_A {fa.shape}, f_B {fb.shape}, f_AB {fab.shape} (need (d, n))")
    d = fab.shape[0]
    names = [f"x{i}" for i in range(d)] if names is None else list(names)
    stat = _sobol_stat(first_order)
    est = stat(fa[None], fb[None], fab.T[None])[0]
    lo = hi = se = np.full((2, d), np.nan)
    if n_boot > 0:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            res = bootstrap_ci(
                stat, [fa, fb, fab.T], n_boot=n_boot, level=level, method="percentile", seed=seed
            )
        lo, hi, se = res.low, res.high, res.se
    return pd.DataFrame(
        {
            "input": names,
            "S1": est[0],
            "S1_low": lo[0],
            "S1_high": hi[0],
            "S1_se": se[0],
            "ST": est[1],
            "ST_low": lo[1],
            "ST_high": hi[1],
            "ST_se": se[1],
        }
    )


def sobol_from_design(
    design: pd.DataFrame, y: Any, names: Sequence[str] | None = None, **kwargs: Any
) -> pd.DataFrame:
    """Sobol indices from a :func:`saltelli_design` table and the model output ``y`` per row.

    ``y`` is an array (one value per design row, same order) or a column name of ``design``.
    Keyword arguments go to :func:`sobol_indices`.
    """
    yy = design[y].to_numpy(dtype=float) if isinstance(y, str) else np.asarray(y, dtype=float)
    if len(yy) != len(design):
        raise ValueError("y needs one value per design row")
    if names is None:
        names = [b for b in dict.fromkeys(design["block"]) if b not in ("A", "B")]
    blk = design["block"].to_numpy()
    row = design["row"].to_numpy()

    def block(label: str) -> np.ndarray:
        m = blk == label
        out = np.empty(int(m.sum()))
        out[row[m]] = yy[m]
        return out

    fab = np.vstack([block(nm) for nm in names])
    return sobol_indices(block("A"), block("B"), fab, names=names, **kwargs)


def sobol_analyze(
    func: Callable[[pd.DataFrame], Any],
    inputs: Mapping[str, Any],
    n: int,
    seed: int | np.random.Generator | None = 0,
    method: str = "sobol",
    **kwargs: Any,
) -> pd.DataFrame:
    """Sobol indices of a vectorised model ``func(design) -> y`` (one value per row).

    Convenience wrapper: :func:`saltelli_design` then :func:`sobol_from_design`; the design
    seed and the bootstrap seed are derived from ``seed`` independently.
    """
    ss = np.random.SeedSequence(seed if isinstance(seed, int) else None)
    s_design, s_boot = ss.spawn(2)
    design = saltelli_design(inputs, n, seed=np.random.default_rng(s_design), method=method)
    y = np.asarray(func(design[list(inputs)]), dtype=float)
    return sobol_from_design(
        design, y, names=list(inputs), seed=np.random.default_rng(s_boot), **kwargs
    )
