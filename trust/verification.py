"""Verification: trade-off soundness by rank correlation, and numerical (solution) verification.

Two meanings of "verification" meet here.

1. **The paper's verification** (Jeon & Theotokatos 2024, Section 5.4.2, Eq. 3, Tables 11-13):
   a sensitivity study over a Latin-hypercube design; Spearman's rank correlation between every
   varied input and every output; the sign of each coefficient compared with the trade-off
   direction reported in the literature.  Here every coefficient gets a bootstrap confidence
   interval, and a direction counts as **confirmed only when its interval excludes zero and its
   sign matches** the expected one (the paper compares point estimates only).  See
   :func:`spearman`, :func:`spearman_matrix`, :func:`bootstrap_ci`, :func:`tradeoff_checks`,
   :func:`tradeoff_table`, :func:`tradeoff_verdict`.

2. **Solution verification** in the sense of Roache (1998), Oberkampf & Roy (2010, Ch. 8) and
   ASME V&V 20-2009 Section 2: results on three systematically refined grids (or time steps,
   or tolerances) give the observed order of accuracy, a Richardson-extrapolated value and the
   grid convergence index (GCI) of Celik et al. (2008), whose standard-uncertainty form is the
   ``u_num`` of the V&V 20 validation comparison.  See :func:`grid_convergence`,
   :func:`observed_order`, :func:`richardson_extrapolation`, :func:`gci_two_grids`,
   :func:`u_num_from_gci` and :func:`residual_check`.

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

import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from scipy import optimize, special, stats

from ._util import NOT_ASSESSED, as_rng, verdict_from_flags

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

CONFIRMED = "confirmed"
CONTRADICTED = "contradicted"
NOT_SIGNIFICANT = "not significant"
NO_EXPECTATION = "no expectation"
NOT_ASSESSABLE = "not assessable"


# --------------------------------------------------------------------------------------------
# Spearman rank correlation
def _pearson_last(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pearson correlation along the last axis (NaN where a variance is zero)."""
    a = a - a.mean(axis=-1, keepdims=True)
    b = b - b.mean(axis=-1, keepdims=True)
    num = np.sum(a * b, axis=-1)
    den = np.sqrt(np.sum(a * a, axis=-1) * np.sum(b * b, axis=-1))
    with np.errstate(invalid="ignore", divide="ignore"):
        r = num / den
    return np.where(den > 0, np.clip(r, -1.0, 1.0), np.nan)


def spearman(x: Any, y: Any) -> float:
    """Spearman's rank correlation coefficient, valid with ties.

    Computed as the Pearson correlation of the *average* ranks (mid-ranks) of ``x`` and ``y``
    (Spearman 1904; Kendall & Gibbons, *Rank Correlation Methods*, 1990, Ch. 3), which is what
    ``scipy.stats.spearmanr`` returns.  The paper's Eq. 3 (Jeon & Theotokatos 2024)

        r_s = 1 - 6 sum (R(X_i) - R(Y_i))^2 / (N (N^2 - 1))

    is algebraically identical **only when there are no ties**; with ties it is biased (see
    :func:`spearman_eq3`).  Returns NaN when ``x`` or ``y`` is constant.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"x and y must be 1-D of equal length, got {x.shape} and {y.shape}")
    if len(x) < 2:
        return float("nan")
    return float(_pearson_last(stats.rankdata(x), stats.rankdata(y)))


def spearman_eq3(x: Any, y: Any) -> float:
    """The paper's Eq. 3 literally: ``r_s = 1 - 6 sum d_i^2 / (N (N^2 - 1))``, ``d_i`` rank gaps.

    Uses average ranks for ties; equals :func:`spearman` exactly when neither sample has ties
    and differs from it otherwise (Eq. 3 assumes the ranks are a permutation of 1..N).  Kept
    for reproducing the paper; use :func:`spearman` for results.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    n = len(x)
    d = stats.rankdata(x) - stats.rankdata(y)
    return float(1.0 - 6.0 * np.sum(d**2) / (n * (n**2 - 1)))


def _spearman_block(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Spearman between every column of x and of y for a stack of samples.

    ``x``: (..., n, kx), ``y``: (..., n, ky) -> (..., kx, ky).  Ranks along the sample axis.
    """
    rx = stats.rankdata(x, axis=-2)
    ry = stats.rankdata(y, axis=-2)
    rx = rx - rx.mean(axis=-2, keepdims=True)
    ry = ry - ry.mean(axis=-2, keepdims=True)
    num = np.einsum("...ni,...nj->...ij", rx, ry)
    den = np.sqrt(np.einsum("...ni,...ni->...i", rx, rx)[..., :, None])
    den = den * np.sqrt(np.einsum("...nj,...nj->...j", ry, ry)[..., None, :])
    with np.errstate(invalid="ignore", divide="ignore"):
        r = num / den
    return np.where(den > 0, np.clip(r, -1.0, 1.0), np.nan)


def spearman_matrix(X: pd.DataFrame, Y: pd.DataFrame) -> pd.DataFrame:
    """Table 11: Spearman coefficient of every input (rows) with every output (columns).

    Each entry is :func:`spearman` of the two columns (Pearson on average ranks).
    """
    _check_xy(X, Y)
    r = _spearman_block(X.to_numpy(dtype=float), Y.to_numpy(dtype=float))
    return pd.DataFrame(r, index=list(X.columns), columns=list(Y.columns))


def _check_xy(X: pd.DataFrame, Y: pd.DataFrame) -> None:
    if len(X) != len(Y):
        raise ValueError(f"X and Y need the same number of rows, got {len(X)} and {len(Y)}")


# --------------------------------------------------------------------------------------------
# Bootstrap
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


def bootstrap_spearman(
    x: Any,
    y: Any,
    n_boot: int = 2000,
    level: float = 0.95,
    method: str = "bca",
    seed: int | np.random.Generator | None = 0,
) -> BootstrapResult:
    """Bootstrap CI of :func:`spearman` for one pair (pairs resampled jointly, then re-ranked).

    See :func:`bootstrap_ci` for the interval methods.  The ranks are recomputed on every
    resample (resampling creates ties, handled by average ranks).
    """
    x = np.asarray(x, dtype=float)[:, None]
    y = np.asarray(y, dtype=float)[:, None]
    res = bootstrap_ci(
        lambda a, b: _spearman_block(a, b)[..., 0, 0],
        [x, y],
        n_boot=n_boot,
        level=level,
        method=method,
        seed=seed,
    )
    return res


# --------------------------------------------------------------------------------------------
# Trade-off checks (Tables 11-13)
def _groups_of(X: pd.DataFrame, groups: Any) -> tuple[pd.DataFrame, np.ndarray | None, str]:
    if groups is None:
        return X, None, ""
    if isinstance(groups, str):
        if groups not in X.columns:
            raise ValueError(f"group column {groups!r} not in X")
        return X.drop(columns=[groups]), X[groups].to_numpy(), groups
    g = np.asarray(groups)
    if len(g) != len(X):
        raise ValueError("groups must have one entry per row")
    return X, g, "group"


def tradeoff_checks(
    X: pd.DataFrame,
    Y: pd.DataFrame,
    expected: Mapping[str, Mapping[str, int]],
    n_boot: int = 2000,
    level: float = 0.95,
    method: str = "bca",
    seed: int | np.random.Generator | None = 0,
    groups: Any = None,
    sources: Mapping[str, str] | None = None,
) -> pd.DataFrame:
    """Spearman coefficients with bootstrap CIs, compared with the expected trade-off directions.

    For every input column of ``X`` and output column of ``Y`` (within every group, e.g. every
    engine load): ``rho`` = :func:`spearman`, its bootstrap CI (:func:`bootstrap_ci`; all pairs
    of one group share the same resamples), and a verdict:

    ``"confirmed"``
        CI excludes zero and its sign equals the expected direction;
    ``"contradicted"``
        CI excludes zero with the opposite sign (a significant wrong trade-off);
    ``"not significant"``
        CI contains zero: the data do not resolve the direction, so it is not confirmed;
    ``"no expectation"``
        no reference direction given for this pair (reported, not judged);
    ``"not assessable"``
        ``rho`` undefined (constant input or output in the group).

    Only ``"confirmed"`` counts as a passed check; this is stricter than the paper, which
    compares the signs of the point estimates (Tables 12-13).

    Parameters
    ----------
    X, Y:
        Inputs and outputs, one row per evaluated point.
    expected:
        ``{input: {output: +1 | -1}}``, the reference trade-off directions.
    n_boot, level, method, seed:
        Bootstrap settings (see :func:`bootstrap_ci`); each group uses a child seed spawned
        from ``seed``, so results do not depend on the order of the groups.
    groups:
        ``None``, a column name of ``X`` (removed from the inputs) or one label per row.
    sources:
        Optional ``{input: citation}`` for the Reference column.

    Returns
    -------
    pandas.DataFrame
        Columns ``group`` (only with ``groups``), ``input``, ``output``, ``n``, ``rho``,
        ``ci_low``, ``ci_high``, ``ci_level``, ``ci_method`` (as used), ``expected``
        (+1/-1, NaN when none), ``observed`` (+1/-1 when the CI excludes zero, else 0),
        ``excludes_zero`` (bool), ``verdict`` and ``source``.
    """
    _check_xy(X, Y)
    X, g, gname = _groups_of(X, groups)
    inputs, outputs = list(X.columns), list(Y.columns)
    for i, outs in expected.items():
        if i not in inputs:
            raise ValueError(f"expected trade-off for unknown input {i!r}; inputs: {inputs}")
        for o, s in outs.items():
            if o not in outputs:
                raise ValueError(f"expected trade-off {i}->{o}: unknown output; {outputs}")
            if s not in (1, -1):
                raise ValueError(f"expected trade-off {i}->{o} must be +1 or -1, got {s!r}")
    xa = X.to_numpy(dtype=float)
    ya = Y.to_numpy(dtype=float)
    labels = [None] if g is None else list(dict.fromkeys(g.tolist()))
    ss = seed if isinstance(seed, np.random.SeedSequence) else None
    if ss is None:
        ss = np.random.SeedSequence(seed if isinstance(seed, int) else as_rng(seed).integers(2**63))
    children = ss.spawn(len(labels))
    recs = []
    for lab, child in zip(labels, children, strict=True):
        m = slice(None) if lab is None else (g == lab)
        xs, ys = xa[m], ya[m]
        res = bootstrap_ci(
            _spearman_block,
            [xs, ys],
            n_boot=n_boot,
            level=level,
            method=method,
            seed=np.random.default_rng(child),
        )
        for a, inp in enumerate(inputs):
            for b, out in enumerate(outputs):
                rho = float(res.estimate[a, b])
                lo, hi = float(res.low[a, b]), float(res.high[a, b])
                exp = expected.get(inp, {}).get(out)
                excl = bool(np.isfinite(lo) and np.isfinite(hi) and (lo > 0 or hi < 0))
                obs = (1 if lo > 0 else -1) if excl else 0
                if not np.isfinite(rho):
                    verdict = NOT_ASSESSABLE
                elif exp is None:
                    verdict = NO_EXPECTATION
                elif excl and obs == exp:
                    verdict = CONFIRMED
                elif excl:
                    verdict = CONTRADICTED
                else:
                    verdict = NOT_SIGNIFICANT
                rec = {
                    "input": inp,
                    "output": out,
                    "n": int(len(xs)),
                    "rho": rho,
                    "ci_low": lo,
                    "ci_high": hi,
                    "ci_level": float(level),
                    "ci_method": str(res.method_used[a, b]),
                    "expected": np.nan if exp is None else float(exp),
                    "observed": obs,
                    "excludes_zero": excl,
                    "verdict": verdict,
                    "source": (sources or {}).get(inp, ""),
                }
                if g is not None:
                    rec = {"group": lab, **rec}
                recs.append(rec)
    out = pd.DataFrame(recs)
    if g is not None and gname != "group":
        out.attrs["group_name"] = gname
    return out


def tradeoff_verdict(checks: pd.DataFrame, inputs: Sequence[str] | None = None) -> tuple[str, str]:
    """Verdict and reason of the verification step from :func:`tradeoff_checks` rows.

    Only rows with an expected direction (and, if given, whose input is in ``inputs``) count.
    A parameter (output) passes when all its checks (over inputs and groups) are
    ``"confirmed"``; verdict ``"pass"`` if every parameter passes, ``"fail"`` if none does,
    ``"partial"`` otherwise (the paper's partial assurance, Section 4.1).  No rows gives
    ``"not assessed"``.
    """
    if checks is None or len(checks) == 0:
        return NOT_ASSESSED, "no sensitivity study"
    c = checks[checks["expected"].notna()]
    if inputs is not None:
        c = c[c["input"].isin(list(inputs))]
    if len(c) == 0:
        return NOT_ASSESSED, "no expected trade-off for these inputs"
    per_out = c.groupby("output", sort=False)["verdict"].apply(
        lambda v: bool((v == CONFIRMED).all())
    )
    verdict = verdict_from_flags(per_out)
    n_ok = int((c["verdict"] == CONFIRMED).sum())
    level = float(c["ci_level"].iloc[0])
    parts = [
        f"{n_ok}/{len(c)} expected directions confirmed ({level:.0%} CI excludes 0, sign "
        f"matches); {int(per_out.sum())}/{len(per_out)} parameters sound"
    ]

    def pairs(v: str) -> str:
        sel = c[c["verdict"] == v]
        keys = [
            f"{r.input}->{r.output}" + (f"@{r.group}" if "group" in c.columns else "")
            for r in sel.itertuples()
        ]
        return ", ".join(keys)

    for v in (CONTRADICTED, NOT_SIGNIFICANT, NOT_ASSESSABLE):
        txt = pairs(v)
        if txt:
            parts.append(f"{v}: {txt}")
    return verdict, "; ".join(parts)


_ARROW = {1: "↑", -1: "↓", 0: "n.s."}


def tradeoff_table(
    checks: pd.DataFrame, style: str = "direction", inputs: Sequence[str] | None = None
) -> pd.DataFrame:
    """Tables 12-13 layout: DT direction against the reference direction for every output.

    ``style="direction"`` (Table 13): for every input two columns ``"<input> DT"`` and
    ``"<input> Reference"`` with the direction of the output when the input increases (↑/↓;
    ``n.s.`` when the CI contains zero; ``mixed`` when groups disagree; ``?`` when not
    assessable).  ``style="low_high"`` (Table 12): for every input ``"Low <input> DT"``,
    ``"Low <input> Reference"``, ``"High <input> DT"``, ``"High <input> Reference"`` where "low"
    shows the direction for a decrease of the input (arrows reversed).  A last column
    ``Verdict`` gives, per output, ``confirmed`` when all its checks are, else the worst verdict.
    """
    if style not in ("direction", "low_high"):
        raise ValueError("style must be 'direction' or 'low_high'")
    c = checks[checks["expected"].notna()]
    if inputs is not None:
        c = c[c["input"].isin(list(inputs))]
    outs = list(dict.fromkeys(c["output"]))
    ins = list(dict.fromkeys(c["input"]))
    table = pd.DataFrame(index=pd.Index(outs, name="output"))

    def dt_symbol(rows: pd.DataFrame, flip: int) -> str:
        if (rows["verdict"] == NOT_ASSESSABLE).any():
            return "?"
        syms = {_ARROW[int(o) * flip] for o in rows["observed"]}
        return syms.pop() if len(syms) == 1 else "mixed"

    for inp in ins:
        ci = c[c["input"] == inp]
        flips = [("", 1)] if style == "direction" else [("Low ", -1), ("High ", 1)]
        for prefix, flip in flips:
            dt, ref = [], []
            for out in outs:
                rows = ci[ci["output"] == out]
                if len(rows) == 0:
                    dt.append("")
                    ref.append("")
                    continue
                dt.append(dt_symbol(rows, flip))
                ref.append(_ARROW[int(rows["expected"].iloc[0]) * flip])
            table[f"{prefix}{inp} DT"] = dt
            table[f"{prefix}{inp} Reference"] = ref
    order = [CONFIRMED, NOT_SIGNIFICANT, NOT_ASSESSABLE, CONTRADICTED]
    worst = []
    for out in outs:
        v = set(c.loc[c["output"] == out, "verdict"])
        worst.append(max(v, key=order.index))
    table["Verdict"] = worst
    if "source" in c.columns:
        src = [", ".join(sorted({s for s in c.loc[c["output"] == o, "source"] if s})) for o in outs]
        if any(src):
            table["Reference"] = src
    return table


# --------------------------------------------------------------------------------------------
# Solution verification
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
