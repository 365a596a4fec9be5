"""The study specification objects: inputs, outputs, reference rows, cases, the study.

A :class:`StudySpec` is what :func:`seatwin.trust.spec.load_spec` returns: frozen dataclasses
holding the validated content of a study file (the keys of each are in
:data:`seatwin.trust.spec_schema.FIELDS`).  The study expands its cases into design tables
(:meth:`StudySpec.case_design`: LHS, Monte Carlo or Saltelli samples crossed with the levels),
gives their covered ranges (:meth:`StudySpec.case_ranges`) and its reference data in the form
:mod:`seatwin.trust.validation` expects (:meth:`StudySpec.reference_frame`,
:meth:`StudySpec.reference_points`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from itertools import product
from typing import Any

import numpy as np
import pandas as pd

from .validation import AcceptanceLimit

__all__ = [
    "Acceptance",
    "CaseSpec",
    "ConservationSpec",
    "InputSpec",
    "NumericalSpec",
    "OutputSpec",
    "ReferenceRow",
    "StudySpec",
]


@dataclass(frozen=True)
class InputSpec:
    """One input of the study (see the module docstring for the keys)."""

    name: str
    kind: str = "environment"
    unit: str = ""
    description: str = ""
    distribution: str | None = None
    low: float | None = None
    high: float | None = None
    mean: float | None = None
    sd: float | None = None
    mode: float | None = None
    nominal: float | None = None
    u: float | None = None
    model_name: str | None = None

    @property
    def model_key(self) -> str:
        """Name of the input in the model (``model_name``, else ``name``)."""
        return self.model_name or self.name

    def _frozen(self):
        from scipy import stats

        if self.distribution == "normal":
            if self.low is None and self.high is None:
                return stats.norm(self.mean, self.sd)
            a = -np.inf if self.low is None else (self.low - self.mean) / self.sd
            b = np.inf if self.high is None else (self.high - self.mean) / self.sd
            return stats.truncnorm(a, b, loc=self.mean, scale=self.sd)
        if self.distribution == "triangular":
            w = self.high - self.low
            return stats.triang((self.mode - self.low) / w, loc=self.low, scale=w)
        if self.distribution == "uniform":
            return stats.uniform(self.low, self.high - self.low)
        raise ValueError(f"input {self.name!r} has no range or distribution")

    def ppf(self, u: Any) -> np.ndarray:
        """Inverse CDF: maps uniforms in [0, 1] to this input's distribution."""
        u = np.asarray(u, dtype=float)
        if self.distribution == "uniform":
            return self.low + u * (self.high - self.low)
        return self._frozen().ppf(u)

    def support(self) -> tuple[float, float]:
        """Range covered: ``(low, high)``; an untruncated normal side uses ``mean -+ 3 sd``."""
        if self.distribution == "normal":
            lo = self.mean - 3 * self.sd if self.low is None else self.low
            hi = self.mean + 3 * self.sd if self.high is None else self.high
            return float(lo), float(hi)
        if self.distribution is None:
            v = self.nominal
            return (np.nan, np.nan) if v is None else (float(v), float(v))
        return float(self.low), float(self.high)


@dataclass(frozen=True)
class OutputSpec:
    """One output: ``name``, ``unit``, ``description``, ``model_name``, ``resolution``, ``u_num``.

    ``resolution`` [output unit]: spreads below it within one group of a sampled case are
    solver noise (the output is then held constant there); ``u_num`` [output unit]: standard
    numerical uncertainty for the V&V 20 comparison (None: unknown).
    """

    name: str
    unit: str = ""
    description: str = ""
    model_name: str | None = None
    resolution: float = 0.0
    u_num: float | None = None

    @property
    def model_key(self) -> str:
        """Name of the output in the model (``model_name``, else ``name``)."""
        return self.model_name or self.name


@dataclass(frozen=True)
class ReferenceRow:
    """One reference value: ``condition`` label, ``at`` (input values of the operating point)."""

    output: str
    condition: Any
    at: Mapping[str, float]
    value: float
    u_meas: float | None
    status: str
    source: str = ""


@dataclass(frozen=True)
class CaseSpec:
    """One study case (Table 8 row)."""

    code: str
    kind: str
    scope: str
    design: str
    samples: int | None = None
    vary: tuple[str, ...] = ()
    separate: bool = False
    fixed: Mapping[str, float] = field(default_factory=dict)
    levels: Mapping[str, tuple[float, ...]] = field(default_factory=dict)
    seed: int = 0
    description: str = ""

    @property
    def n_points(self) -> int:
        """Number of model evaluations of the case's design."""
        combos = math.prod(len(v) for v in self.levels.values()) if self.levels else 1
        if self.design == "grid":
            return combos
        per = int(self.samples or 0)
        if self.design == "sobol":
            per *= len(self.vary) + 2
        elif self.separate:
            per *= len(self.vary)
        return per * combos


@dataclass(frozen=True)
class ConservationSpec:
    """A balance residual of the model: ``name`` (model output), ``tol`` (absolute, its unit)."""

    name: str
    tol: float
    unit: str = ""
    description: str = ""


@dataclass(frozen=True)
class NumericalSpec:
    """``[verification.numerical]``: resolution refinement and conservation residuals.

    ``conditions`` holds ``(label, {input: value})`` pairs; ``levels`` keep their TOML types
    (an integer keyword stays an integer for the factory).
    """

    keyword: str | None = None
    levels: tuple = ()
    level_kind: str = "count"
    ratio: float | None = None
    production: Any = None
    gci_max_pct: float | None = None
    fs: float = 1.25
    p_formal: float | None = None
    conditions: tuple[tuple[Any, Mapping[str, float]], ...] = ()
    outputs: tuple[str, ...] = ()
    conservation: tuple[ConservationSpec, ...] = ()
    description: str = ""

    def sorted_levels(self) -> tuple[list, np.ndarray]:
        """Levels fine to coarse and their representative sizes ``h`` (increasing)."""
        from .numerical import level_sizes

        return level_sizes(self.levels, self.level_kind)


@dataclass(frozen=True)
class Acceptance:
    """Acceptance criteria."""

    limits: Mapping[str, AcceptanceLimit] = field(default_factory=dict)
    combine: str = "both"
    ci_level: float = 0.95
    ci_method: str = "bca"
    n_boot: int = 2000
    uncertainty_ratio_max: float = 1.0
    k: float = 2.0
    ratio_normalisation: str = "pooled"


@dataclass(frozen=True)
class StudySpec:
    """A validated study specification (built by :func:`parse_spec` / :func:`load_spec`)."""

    name: str
    description: str
    version: str
    condition_input: str | None
    model: Mapping[str, Any]
    inputs: Mapping[str, InputSpec]
    outputs: Mapping[str, OutputSpec]
    reference: tuple[ReferenceRow, ...]
    tradeoffs: Mapping[str, Mapping[str, int]]
    tradeoff_sources: Mapping[str, str]
    acceptance: Acceptance
    envelope: Mapping[str, tuple[float, float]]
    cases: Mapping[str, CaseSpec]
    source: str = "<string>"
    numerical: NumericalSpec | None = None

    def inputs_of(self, kind: str) -> list[str]:
        """Names of the inputs of one kind (``environment``, ``anomaly``, ``operating``)."""
        return [n for n, i in self.inputs.items() if i.kind == kind]

    def reference_frame(self) -> pd.DataFrame:
        """Reference data in the form :mod:`seatwin.trust.validation` expects.

        Columns ``output``, ``condition``, ``value``, ``u_meas`` (NaN when not given),
        ``status``, ``unit``, ``source``.
        """
        cols = ["output", "condition", "value", "u_meas", "status", "unit", "source"]
        return pd.DataFrame(
            [
                {
                    "output": r.output,
                    "condition": r.condition,
                    "value": r.value,
                    "u_meas": np.nan if r.u_meas is None else r.u_meas,
                    "status": r.status,
                    "unit": self.outputs[r.output].unit,
                    "source": r.source,
                }
                for r in self.reference
            ],
            columns=cols,
        )

    def reference_points(self) -> pd.DataFrame:
        """The distinct operating points of the reference data: ``condition`` + input columns.

        Inputs not set by the condition take their ``nominal`` value (when declared); this is
        the design on which to evaluate the model for validation.
        """
        recs, seen = [], set()
        for r in self.reference:
            key = repr(r.condition)
            if key in seen:
                continue
            seen.add(key)
            row = {n: i.nominal for n, i in self.inputs.items() if i.nominal is not None}
            row.update(r.at)
            recs.append({"condition": r.condition, **row})
        return pd.DataFrame(recs)

    @property
    def limits(self) -> dict[str, AcceptanceLimit]:
        """``{output: AcceptanceLimit}``."""
        return dict(self.acceptance.limits)

    def case(self, code: str) -> CaseSpec:
        """The case ``code``; KeyError naming the known codes otherwise."""
        try:
            return self.cases[code]
        except KeyError:
            raise KeyError(f"no case {code!r}; cases: {', '.join(self.cases)}") from None

    def case_ranges(self, code: str) -> dict[str, tuple[float, float]]:
        """Range of every input the case covers: varied (support), levels (min, max), fixed."""
        c = self.case(code)
        out: dict[str, tuple[float, float]] = {}
        for n, i in self.inputs.items():
            if i.nominal is not None:
                out[n] = (i.nominal, i.nominal)
        for n in c.vary:
            out[n] = self.inputs[n].support()
        for n, v in c.levels.items():
            out[n] = (min(v), max(v))
        for n, v in c.fixed.items():
            out[n] = (v, v)
        return out

    def case_design(self, code: str, seed: int | None = None) -> pd.DataFrame:
        """The design table of case ``code`` (model-agnostic, for any batch runner).

        Sampled points of the ``vary`` inputs (LHS, Monte Carlo or Saltelli; drawn through each
        input's inverse CDF) crossed with the full factorial of ``levels``; ``fixed`` inputs
        and the ``nominal`` of every other input as constant columns.  The same sample is used
        at every level combination (common random numbers).  Extra columns: ``case``; with
        ``separate = true`` also ``varied`` (the input sampled in that row); with
        ``design = "sobol"`` also ``block`` and ``row`` (see
        :func:`seatwin.trust.robustness.saltelli_design`).

        Parameters
        ----------
        code:
            Case code.
        seed:
            Overrides the case's ``seed``.
        """
        from scipy.stats import qmc

        from .robustness import saltelli_design

        c = self.case(code)
        s = c.seed if seed is None else int(seed)
        rng = np.random.default_rng(s)
        vary = list(c.vary)
        if c.design == "grid" or not vary:
            sample = pd.DataFrame(index=range(1))
        elif c.design == "sobol":
            sample = saltelli_design({n: self.inputs[n] for n in vary}, c.samples, seed=rng)
        else:
            groups = [[n] for n in vary] if c.separate else [vary]
            frames = []
            for grp in groups:
                if c.design == "lhs":
                    U = qmc.LatinHypercube(d=len(grp), rng=rng).random(c.samples)
                else:
                    U = rng.random((c.samples, len(grp)))
                f = pd.DataFrame({n: self.inputs[n].ppf(U[:, j]) for j, n in enumerate(grp)})
                if c.separate:
                    for other in vary:
                        if other not in grp:
                            nom = self.inputs[other].nominal
                            f[other] = np.nan if nom is None else nom
                    f["varied"] = grp[0]
                frames.append(f)
            sample = pd.concat(frames, ignore_index=True)
        names = list(c.levels)
        combos = list(product(*[c.levels[n] for n in names])) if names else [()]
        parts = []
        for combo in combos:
            f = sample.copy()
            for n, v in zip(names, combo, strict=True):
                f[n] = v
            parts.append(f)
        design = pd.concat(parts, ignore_index=True)
        for n, v in c.fixed.items():
            design[n] = v
        for n, i in self.inputs.items():
            if n not in design.columns and i.nominal is not None:
                design[n] = i.nominal
        ordered = [n for n in self.inputs if n in design.columns]
        extra = [k for k in ("varied", "block", "row") if k in design.columns]
        design = design[ordered + extra]
        design.insert(0, "case", c.code)
        return design
