"""The paper's verification: trade-off soundness by rank correlation (Tables 11-13).

Jeon & Theotokatos (2024), Section 5.4.2, Eq. 3: a sensitivity study over a Latin-hypercube
design; Spearman's rank correlation between every varied input and every output; the sign of
each coefficient compared with the trade-off direction reported in the literature.  Here every
coefficient gets a bootstrap confidence interval (:func:`seatwin.trust.bootstrap.bootstrap_ci`),
and a direction counts as **confirmed only when its interval excludes zero and its sign
matches** the expected one (the paper compares point estimates only).  See :func:`spearman`,
:func:`spearman_matrix`, :func:`bootstrap_spearman`, :func:`tradeoff_checks`,
:func:`tradeoff_table`, :func:`tradeoff_verdict`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from ._util import NOT_ASSESSED, as_rng, verdict_from_flags
from .bootstrap import BootstrapResult, bootstrap_ci

__all__ = [
    "CONFIRMED",
    "CONTRADICTED",
    "NOT_SIGNIFICANT",
    "bootstrap_spearman",
    "spearman",
    "spearman_eq3",
    "spearman_matrix",
    "tradeoff_checks",
    "tradeoff_table",
    "tradeoff_verdict",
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
