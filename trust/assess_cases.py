"""The sampled cases of an assessment: verification (trade-offs) and robustness.

:func:`_verification_case` computes the Spearman trade-off checks of a ``kind =
"verification"`` case per group of its levels; :func:`_robustness_case` the uncertainty ratios
(with bootstrap CIs), Sobol indices (``design = "sobol"``), elasticities and the convergence of
the ratios with the sample size of a ``kind = "robustness"`` case.  Outputs whose spread in a
group is below their ``resolution`` are held constant first (:func:`_hold_constant`).
:func:`step_file` names the result file of a case.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import pandas as pd

from .robustness import (
    elasticity_regression,
    sobol_from_design,
    uncertainty_ratios,
    uncertainty_ratios_separate,
)
from .spec_types import CaseSpec, StudySpec
from .tradeoffs import tradeoff_checks

__all__ = ["ALL", "step_file"]

_PREFIX = {"verification": "doe", "robustness": "mc"}
#: Group label of the results of a case without multi-valued ``levels``.
ALL = "all"
#: Smallest number of converged points of a group for the bootstrap (see bootstrap_ci).
_MIN_POINTS = 3


def step_file(case: CaseSpec) -> str:
    """File name of a case's results: ``doe_<code>.parquet`` (verification) or ``mc_<code>...``."""
    return f"{_PREFIX.get(case.kind, case.kind)}_{case.code}.parquet"


def _label_group(df: pd.DataFrame, groups: np.ndarray | None) -> None:
    """Give results of an ungrouped case the group label :data:`ALL` (uniform columns)."""
    if groups is None and "group" not in df.columns:
        df.insert(0, "group", ALL)


def _group_labels(design: pd.DataFrame, case: CaseSpec) -> np.ndarray | None:
    """``"name=value"`` label of each row's combination of the case's multi-valued levels."""
    names = [n for n, v in case.levels.items() if len(v) > 1]
    if not names:
        return None
    cols = [design[n].to_numpy(dtype=float) for n in names]
    rows = zip(*cols, strict=True)
    labels = [",".join(f"{n}={v:g}" for n, v in zip(names, r, strict=True)) for r in rows]
    return np.array(labels, dtype=object)


def _hold_constant(
    Y: pd.DataFrame, groups: np.ndarray | None, spec: StudySpec
) -> tuple[pd.DataFrame, list[str]]:
    """Outputs whose spread in a group is below their ``resolution`` are held at the group mean.

    A steady state is converged to the solver tolerance only, so an output that the model
    holds constant (e.g. a controlled temperature) scatters at that level; ranks and min-max
    normalised variances of that scatter would be noise.  Returns the new frame and
    ``"output@group"`` of every output held.
    """
    Y = Y.copy()
    held = []
    labels = np.zeros(len(Y), dtype=object) if groups is None else np.asarray(groups)
    for o in Y.columns:
        res = spec.outputs[o].resolution if o in spec.outputs else 0.0
        if not res:
            continue
        v = Y[o].to_numpy(dtype=float)
        for lab in dict.fromkeys(labels.tolist()):
            m = labels == lab
            vm = v[m]
            finite = vm[np.isfinite(vm)]
            if finite.size and finite.max() - finite.min() < res:
                v = v.copy()
                v[m & np.isfinite(v)] = finite.mean()
                held.append(o if groups is None else f"{o}@{lab}")
        Y[o] = v
    return Y, held


def _subsets(design: pd.DataFrame, case: CaseSpec) -> list[tuple[list[str], np.ndarray]]:
    """(inputs, row mask) pairs: one per varied input for ``separate`` cases, else one."""
    vary = list(case.vary) or [n for n, v in case.levels.items() if len(v) > 1]
    if case.separate and "varied" in design.columns:
        return [([n], (design["varied"] == n).to_numpy()) for n in case.vary]
    return [(vary, np.ones(len(design), dtype=bool))]


def _verification_case(
    spec: StudySpec, case: CaseSpec, res: pd.DataFrame, design: pd.DataFrame
) -> tuple[pd.DataFrame | None, list[str]]:
    acc = spec.acceptance
    ok = (res["status"] == "converged").to_numpy()
    groups = _group_labels(design, case)
    if not case.vary:
        groups = None
    Y, held = _hold_constant(res[list(spec.outputs)], groups, spec)
    frames = []
    for names, m in _subsets(design, case):
        use = m & ok
        if groups is not None:
            counts = pd.Series(groups[use]).value_counts()
            use &= np.isin(groups, counts.index[counts >= _MIN_POINTS].to_numpy())
        if use.sum() < _MIN_POINTS:
            continue
        expected = {i: dict(spec.tradeoffs[i]) for i in names if i in spec.tradeoffs}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            checks = tradeoff_checks(
                design.loc[use, names].reset_index(drop=True),
                Y.loc[use].reset_index(drop=True),
                expected,
                n_boot=acc.n_boot,
                level=acc.ci_level,
                method=acc.ci_method,
                seed=case.seed,
                groups=None if groups is None else groups[use],
                sources=spec.tradeoff_sources,
            )
        _label_group(checks, groups)
        checks.insert(0, "case", case.code)
        frames.append(checks)
    if not frames:
        return None, held
    return pd.concat(frames, ignore_index=True), held


def _ratios(
    spec: StudySpec,
    case: CaseSpec,
    X: pd.DataFrame,
    Y: pd.DataFrame,
    groups: np.ndarray | None,
    n_boot: int,
    seed: int,
) -> pd.DataFrame:
    acc = spec.acceptance
    kw = {
        "threshold": acc.uncertainty_ratio_max,
        "normalise": acc.ratio_normalisation,
        "n_boot": n_boot,
        "level": acc.ci_level,
        "seed": seed,
    }
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        if case.separate and "varied" in X.columns:
            return uncertainty_ratios_separate(
                X.assign(group=groups) if groups is not None else X,
                Y,
                varied="varied",
                groups="group" if groups is not None else None,
                **kw,
            )
        return uncertainty_ratios(X, Y, groups=groups, **kw)


def _robustness_case(
    spec: StudySpec, case: CaseSpec, res: pd.DataFrame, design: pd.DataFrame
) -> dict:
    acc = spec.acceptance
    outs = list(spec.outputs)
    ok = (res["status"] == "converged").to_numpy()
    groups_all = _group_labels(design, case)
    out: dict[str, Any] = {"ratios": None, "sobol": None, "elasticities": None, "conv": None}
    sobol_frames = []
    sample = np.ones(len(design), dtype=bool)
    if case.design == "sobol":
        labels = np.zeros(len(design), dtype=object) if groups_all is None else groups_all
        Ys, _ = _hold_constant(res[outs], groups_all, spec)
        for lab in dict.fromkeys(labels.tolist()):
            m = labels == lab
            if not ok[m].all():
                continue  # a Saltelli design needs every point of its blocks
            for o in outs:
                s = sobol_from_design(
                    design.loc[m].reset_index(drop=True),
                    Ys.loc[m, o].to_numpy(dtype=float),
                    names=list(case.vary),
                    n_boot=min(acc.n_boot, 500),
                    level=acc.ci_level,
                    seed=case.seed,
                )
                s.insert(0, "output", o)
                s.insert(0, "group", ALL if groups_all is None else lab)
                s.insert(0, "case", case.code)
                sobol_frames.append(s)
        sample = (design["block"] == "A").to_numpy()
    use = ok & sample
    groups = None if groups_all is None else groups_all[use]
    d = design.loc[use].reset_index(drop=True)
    Y, held = _hold_constant(res.loc[use, outs].reset_index(drop=True), groups, spec)
    out["held"] = held
    if sobol_frames:
        out["sobol"] = pd.concat(sobol_frames, ignore_index=True)
    if len(d) < _MIN_POINTS:
        return out
    Xcols = [*case.vary, *(["varied"] if case.separate and "varied" in d.columns else [])]
    X = d[Xcols]
    ratios = _ratios(spec, case, X, Y, groups, acc.n_boot, case.seed)
    _label_group(ratios, groups)
    ratios.insert(0, "case", case.code)
    out["ratios"] = ratios
    # elasticities d ln y / d ln x of a linear surrogate, per varied subset and group
    el = []
    labels = np.zeros(len(d), dtype=object) if groups is None else groups
    for names, m in _subsets(d, case):
        for lab in dict.fromkeys(labels.tolist()):
            mm = m & (labels == lab)
            if mm.sum() < _MIN_POINTS:
                continue
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                e = elasticity_regression(
                    d.loc[mm, names].reset_index(drop=True), Y.loc[mm].reset_index(drop=True)
                )
            e.insert(0, "group", ALL if groups is None else lab)
            e.insert(0, "case", case.code)
            el.append(e)
    if el:
        out["elasticities"] = pd.concat(el, ignore_index=True)
    # convergence: R on the first n points of every group (and varied input), n growing
    keys = [labels]
    if case.separate and "varied" in d.columns:
        keys.append(d["varied"].to_numpy())
    sidx = (
        pd.DataFrame({f"k{j}": k for j, k in enumerate(keys)})
        .groupby([f"k{j}" for j in range(len(keys))], sort=False)
        .cumcount()
        .to_numpy()
    )
    n_max = int(sidx.max()) + 1
    ns = np.unique(np.geomspace(min(10, n_max), n_max, 6).round().astype(int))
    conv = []
    for n in ns:
        m = sidx < n
        if m.sum() < _MIN_POINTS:
            continue
        r = _ratios(
            spec,
            case,
            X.loc[m].reset_index(drop=True),
            Y.loc[m].reset_index(drop=True),
            None if groups is None else groups[m],
            0,
            case.seed,
        )
        _label_group(r, groups)
        r = r[["group", "input", "output", "ratio"]].assign(n=int(n))
        r.insert(0, "case", case.code)
        conv.append(r)
    if conv:
        out["conv"] = pd.concat(conv, ignore_index=True)
    return out
