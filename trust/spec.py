"""Study specification: what to vary, what to compare against, what counts as passing.

A study file is TOML, read with the standard library's ``tomllib``: loading parses data only and
never imports or executes anything (the ``[model]`` table names a model and is resolved by the
driver; a factory seatwin does not ship is refused here, before anything could import it).
:func:`load_spec` / :func:`parse_spec` return a :class:`StudySpec` or raise :class:`SpecError`,
which lists every problem with its key, its line in the file and what was expected.

Schema (``seatwin.trust.study/1``)
----------------------------------
Every key, its type, default and meaning is in :data:`FIELDS`, from which the parser takes
its allowed keys and ``docs/trust_study.md`` is generated (:func:`study_reference`).  A file
may ``extend`` another and change a few keys (:func:`load_spec`).  The ``[model]`` table
names a model, never code to import (:mod:`seatwin.trust.models`); it is checked as text here
and resolved by the driver.
"""

from __future__ import annotations

import math
import os
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from itertools import product
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .validation import REFERENCE_STATUSES, AcceptanceLimit

__all__ = [
    "SCHEMA",
    "Acceptance",
    "CaseSpec",
    "InputSpec",
    "OutputSpec",
    "ConservationSpec",
    "NumericalSpec",
    "ReferenceRow",
    "SpecError",
    "SpecIssue",
    "StudySpec",
    "load_spec",
    "parse_spec",
]

SCHEMA = "seatwin.trust.study/1"
INPUT_KINDS = ("environment", "anomaly", "operating")
DISTRIBUTIONS = ("uniform", "normal", "triangular")
CASE_KINDS = ("validation", "verification", "robustness")
SCOPES = ("environment", "anomaly")
DESIGNS = ("grid", "lhs", "mc", "sobol")
DEFAULT_DESIGN = {"validation": "grid", "verification": "lhs", "robustness": "mc"}


# --------------------------------------------------------------------------------------------
# The schema: every key of a study file, its type, default and meaning. The parser takes its
# allowed keys from here and docs/trust_study.md is generated from it (study_reference()).
@dataclass(frozen=True)
class Field:
    """One key of a study file: ``key``, ``type`` (text), ``default`` (text), ``meaning``."""

    key: str
    type: str
    default: str
    meaning: str


#: section -> (what the section is, its keys). ``<name>`` stands for a name the user chooses.
FIELDS: dict[str, tuple[str, tuple[Field, ...]]] = {
    "": (
        "Top-level keys. Unknown keys are errors (they are usually typos).",
        (
            Field("schema", "string", "none", f"if present, must be {SCHEMA!r}"),
            Field(
                "extend",
                "string",
                "none",
                "path of another study file (relative to this one) that this file changes: "
                "tables are merged key by key, any other value (arrays, arrays of tables such "
                "as [[reference]]) replaces the base's; so a model version needs only its "
                "differences. Chains are allowed, cycles are errors",
            ),
            Field("study", "table", "{}", "the study's name and description ([study])"),
            Field("model", "table", "{}", "the model to assess ([model])"),
            Field("inputs", "table of tables", "required", "one [inputs.<name>] per input"),
            Field("outputs", "table of tables", "required", "one [outputs.<name>] per output"),
            Field("reference", "array of tables", "[]", "reference data ([[reference]])"),
            Field(
                "tradeoffs", "table of tables", "{}", "expected directions ([tradeoffs.<input>])"
            ),
            Field("tradeoff_sources", "table", "{}", "<input> = citation of its directions"),
            Field("acceptance", "table", "{}", "acceptance criteria ([acceptance])"),
            Field("envelope", "table", "{}", "the validated envelope ([envelope])"),
            Field("cases", "table of tables", "{}", "the studies of Table 8 ([cases.<code>])"),
            Field("verification", "table", "{}", "[verification.numerical]"),
        ),
    ),
    "study": (
        "What is assessed.",
        (
            Field("name", "string", '"study"', "name of the study (compared by trust-compare)"),
            Field("description", "string", '""', "one line on what is assessed"),
            Field("version", "string", '""', "label of the model version under assessment"),
            Field(
                "condition_input",
                "string",
                "none",
                "the input a scalar `condition` sets (e.g. the load); must be a declared input",
            ),
        ),
    ),
    "model": (
        "The model. A study file never names code to import: `name` is a model of the registry "
        "(`seatwin models`), a trust model of seatwin or an installed entry point of the "
        "`seatwin.models` group. Any other model is given from Python (`assess(study, "
        "model=...)`) or on the command line (`--model pkg.mod:build`). Optional: the command "
        "line and `assess` may give the model instead.",
        (
            Field("name", "string", "none", "registered model or installed entry point"),
            Field(
                "factory",
                "string",
                "none",
                "one of seatwin's own evaluator factories (seatwin.trust.models.FILE_FACTORIES), "
                "for the example studies; with seatwin.assembly.evaluation:model_evaluator "
                "only a registered model's builder. Not together with name",
            ),
            Field(
                "kwargs",
                "table",
                "{}",
                "keyword arguments: of the builder (registry models), of the evaluator factory "
                "(trust models, factory) or of the entry point's callable",
            ),
            Field("model_hash", "string", "none", "extra hash identifying the model's data"),
        ),
    ),
    "inputs.<name>": (
        "One table per input, in the order of the file. An input without a range or "
        "distribution can be fixed or take levels but cannot be sampled.",
        (
            Field(
                "kind",
                "string",
                "required",
                '"environment", "anomaly" or "operating": which trust-table column the input '
                "informs (operating conditions such as load are neither)",
            ),
            Field("unit", "string", '""', "unit of the input (SI)"),
            Field("description", "string", '""', "what the input is"),
            Field(
                "model_name",
                "string",
                "the table's name",
                "the model's name of the input: any parameter or input of the model (e.g. "
                '"sea.T")',
            ),
            Field("nominal", "number", "none", "value at every point that does not set it"),
            Field(
                "u",
                "number >= 0",
                "none",
                "standard uncertainty, for the V&V 20 input uncertainty",
            ),
            Field(
                "distribution",
                "string",
                '"uniform" when low/high are given',
                '"uniform" (low < high), "normal" (mean, sd; optional truncation low/high) or '
                '"triangular" (low <= mode <= high)',
            ),
            Field("low", "number", "none", "lower end of the range (or truncation)"),
            Field("high", "number", "none", "upper end of the range (or truncation)"),
            Field("mean", "number", "none", "mean of a normal distribution"),
            Field("sd", "number > 0", "none", "standard deviation of a normal distribution"),
            Field("mode", "number", "none", "mode of a triangular distribution"),
        ),
    ),
    "outputs.<name>": (
        "One table per output.",
        (
            Field("unit", "string", '""', "unit of the output (SI)"),
            Field("description", "string", '""', "what the output is"),
            Field(
                "model_name",
                "string",
                "the table's name",
                "the model's name of the output: any variable of the model, also eliminated "
                'connector variables (e.g. "cooler.Q_flow")',
            ),
            Field(
                "resolution",
                "number >= 0",
                "0",
                "[output unit] within one group of a sampled case, a spread max - min below it "
                "is solver noise: the output is held constant there",
            ),
            Field(
                "u_num",
                "number >= 0",
                "unknown",
                "[output unit] standard numerical uncertainty for V&V 20 (numerical "
                "verification replaces it when it runs)",
            ),
        ),
    ),
    "reference": (
        "One [[reference]] table per reference value. The validation step evaluates the model "
        "at the distinct conditions of these rows (not at the validation case's levels; "
        "conditions that are not among the levels are listed in the result).",
        (
            Field("output", "string", "required", "a declared output"),
            Field(
                "condition",
                "number or inline table",
                "required",
                "a number (the value of study.condition_input) or an inline table of input "
                "values, {load_pct = 100}",
            ),
            Field("value", "number", "required", "the reference value [output unit]"),
            Field(
                "status",
                "string",
                "required",
                '"published", "derived", "estimated" or "synthetic" (produced by a model)',
            ),
            Field("u_meas", "number >= 0", "none", "standard measurement uncertainty"),
            Field("u_meas_pct", "number >= 0", "none", "the same in percent of value"),
            Field("source", "string", '""', "where the value comes from"),
        ),
    ),
    "tradeoffs.<input>": (
        "Expected directions, one table per input.",
        (
            Field(
                "<output>",
                "+1 or -1",
                "none",
                "the direction of the output when the input increases (state the physical "
                "reason in a comment and the citation in [tradeoff_sources])",
            ),
        ),
    ),
    "tradeoff_sources": (
        "Citations of the expected directions.",
        (Field("<input>", "string", "none", "source of the input's directions"),),
    ),
    "acceptance": (
        "Acceptance criteria.",
        (
            Field(
                "combine",
                "string",
                '"both"',
                '"both" | "either": how a limit given in % and in absolute units combines',
            ),
            Field("ci_level", "number in (0, 1)", "0.95", "confidence level of every CI"),
            Field("ci_method", "string", '"bca"', '"bca" | "percentile" bootstrap intervals'),
            Field("n_boot", "integer >= 100", "2000", "bootstrap resamples"),
            Field(
                "uncertainty_ratio_max",
                "number > 0",
                "1.0",
                "robustness passes when R = S_out^2 / S_in^2 is below it (Eq. 6)",
            ),
            Field("k", "number > 0", "2.0", "V&V 20 coverage factor"),
            Field(
                "ratio_normalisation",
                "string",
                '"pooled"',
                '"pooled": the min/max of Eq. 4 over the whole sample of a case (all groups, '
                "e.g. all loads), the variances per group - the reading consistent with the "
                "paper's Table 14 (ratios down to 0.000 for outputs that vary monotonically); "
                '"group": Eq. 4 on each group\'s own sample, under which any affine response '
                "gives R = 1 exactly (flagged in the result)",
            ),
            Field("limits", "table", "{}", "[acceptance.limits]: one limit per output"),
        ),
    ),
    "acceptance.limits.<output>": (
        "A limit per output with reference data (required for those), as {pct = .., abs = .., "
        "unit = ..} or a bare number (percent).",
        (
            Field("pct", "number > 0", "none", "limit on |E| in percent of the reference"),
            Field("abs", "number > 0", "none", "limit on |S - D| in the output's unit"),
            Field("unit", "string", "the output's", "unit of abs"),
        ),
    ),
    "envelope": (
        "The validated envelope (where validation data exist). A range wider than the "
        "reference data's is reported as extrapolation.",
        (Field("<input>", "[low, high]", "none", "validated range of the input"),),
    ),
    "cases.<code>": (
        "The studies, like Table 8 of the paper (H1, H2, A1, A2). An input may appear in only "
        "one of vary/fixed/levels.",
        (
            Field("kind", "string", "required", '"validation", "verification" or "robustness"'),
            Field(
                "scope",
                "string",
                '"anomaly" if an anomaly input varies, else "environment"',
                'trust-table column: "environment" | "anomaly"',
            ),
            Field(
                "design",
                "string",
                "grid (validation), lhs (verification), mc (robustness)",
                '"grid" (full factorial of levels), "lhs" (Latin hypercube of vary), "mc" '
                '(Monte Carlo) or "sobol" (Saltelli design, samples = base N)',
            ),
            Field("samples", "integer >= 3", "required for lhs/mc/sobol", "points per group"),
            Field("vary", "array of strings", "[]", "inputs sampled (need a range)"),
            Field(
                "separate",
                "boolean",
                "false",
                "sample each varied input on its own, the others at nominal (Table 14)",
            ),
            Field("fixed", "inline table", "{}", "{input = number}: held at these values"),
            Field(
                "levels",
                "inline table",
                "{}",
                "{input = [numbers]}: crossed; each combination is one group",
            ),
            Field("seed", "integer >= 0", "0", "seed of the design and its bootstrap"),
            Field("description", "string", '""', "what the case is"),
        ),
    ),
    "verification.numerical": (
        "Optional numerical (solution) verification (seatwin.trust.numerical); keyword/levels "
        "and conservation may be given alone or together.",
        (
            Field(
                "keyword",
                "string",
                "none",
                "the model factory's keyword that sets the resolution (n_intervals), or for a "
                "registry model built by its builder the builder's keyword; a dotted path "
                "reaches into a nested table of [model] kwargs",
            ),
            Field("levels", "array of >= 3 numbers > 0", "required with keyword", "its values"),
            Field(
                "level_kind",
                "string",
                '"count"',
                '"count": h = 1/level (intervals, cells); "size": h = level (a step)',
            ),
            Field("ratio", "number > 1", "none", "refinement ratio the levels must have"),
            Field(
                "production",
                "number",
                "from [model] kwargs or the factory's default",
                "the level every other step uses; one of levels",
            ),
            Field(
                "gci_max_pct",
                "number > 0",
                "required with keyword",
                "pass: relative GCI at the production level <= this [%]",
            ),
            Field("fs", "number > 0", "1.25", "safety factor (Roache 1998)"),
            Field("p_formal", "number > 0", "none", "formal order; a differing one is noted"),
            Field(
                "conditions",
                "array",
                "the reference conditions",
                "operating points (numbers or inline tables)",
            ),
            Field("outputs", "array of strings", "every output", "outputs to check"),
            Field(
                "conservation",
                "table",
                "{}",
                "<residual> = tol or {tol, unit, description}: balance residuals of the model, "
                "pass when max |r| <= tol",
            ),
            Field("description", "string", '""', "what is checked"),
        ),
    ),
    "verification.numerical.conservation.<residual>": (
        "A balance residual (a model output), as a bare tolerance or a table.",
        (
            Field("tol", "number >= 0", "required", "absolute tolerance [residual unit]"),
            Field("unit", "string", "the output's", "unit of tol"),
            Field("description", "string", '""', "what the residual is"),
        ),
    ),
}


def _allowed(section: str) -> set[str]:
    """The keys of ``section`` of :data:`FIELDS` (the parser's allowed keys)."""
    return {f.key for f in FIELDS[section][1]}


def study_reference() -> str:
    """Markdown reference of the study file, generated from :data:`FIELDS`.

    ``python -c 'from seatwin.trust.spec import study_reference as r; print(r(), end="")' >
    docs/trust_study.md`` writes it; ``tests/test_trust_any_model.py`` keeps the file in sync.
    """
    lines = [
        "# The study file: every key",
        "",
        f"The trust study file (TOML, schema `{SCHEMA}`) of `seatwin trust` and "
        "`seatwin.trust.assess.assess`. Generated from `seatwin.trust.spec.FIELDS` by",
        "",
        "    python -c 'from seatwin.trust.spec import study_reference as r; "
        'print(r(), end="")\' \\',
        "        > docs/trust_study.md",
        "",
        "(`tests/test_trust_any_model.py` fails when this file and the parser differ). Loading "
        "a study file never executes anything: it is parsed by `tomllib` and validated; every "
        "problem is reported with its key and line. `seatwin trust init MODEL --out "
        "study.toml` writes a complete, commented skeleton for a model. `docs/trust.md` "
        "explains what the steps do with these keys.",
        "",
    ]
    for section, (what, fields) in FIELDS.items():
        head = "Top level" if not section else f"`[{section}]`"
        if section == "reference":
            head = "`[[reference]]`"
        lines += [
            f"## {head}",
            "",
            what,
            "",
            "| key | type | default | meaning |",
            "|---|---|---|---|",
        ]
        for f in fields:
            meaning = f.meaning.replace("|", "\\|")
            lines.append(f"| `{f.key}` | {f.type} | {f.default} | {meaning} |")
        lines.append("")
    lines += [
        "## Reference data from a CSV file (`--reference FILE.csv`)",
        "",
        "`seatwin trust ... --reference FILE.csv` (or `assess(..., reference_override=...)`) "
        "replaces the study's `[[reference]]` rows by a table with one row per condition and "
        "output:",
        "",
        "| column | required | meaning |",
        "|---|---|---|",
        "| `output` | yes | a declared output (the study's name) |",
        "| `condition` | yes | a number (the value of `study.condition_input`), one of the "
        "study's reference conditions, or `input=value,...` |",
        "| `value` | yes | the reference value [output unit] |",
        '| `status` | yes | "published", "derived", "estimated" or "synthetic" |',
        "| `u_meas` | no | standard measurement uncertainty [output unit] |",
        "| `source` | no | where the value comes from (default: the file name) |",
        "",
        "```csv",
        "output,condition,value,status,u_meas,source",
        "T_jw_out,600000,358.10,published,0.2,shop trial 2026",
        "```",
        "",
    ]
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# Errors with key and line
@dataclass(frozen=True)
class SpecIssue:
    """One problem in a study file: dotted ``key``, 1-based ``line`` (or None), ``message``."""

    key: str
    line: int | None
    message: str
    source: str | None = None  # the file of the line when it is not the study's own (extend)

    def __str__(self) -> str:
        where = f"line {self.line}: " if self.line else ""
        if self.source:
            where = f"{self.source}:{self.line}: " if self.line else f"{self.source}: "
        return f"{where}{self.key}: {self.message}"


class SpecError(ValueError):
    """Invalid study specification; ``issues`` lists every problem found."""

    def __init__(self, source: str, issues: Sequence[SpecIssue]):
        self.source = source
        self.issues = list(issues)
        text = "\n".join(
            f"  {i.source or source}:{i.line}: {i.key}: {i.message}"
            if i.line
            else f"  {i.source or source}: {i.key}: {i.message}"
            for i in self.issues
        )
        super().__init__(
            f"invalid study specification {source} ({len(self.issues)} problem(s)):\n{text}"
        )


_HEADER = re.compile(r"^\s*(\[\[?)\s*([^\]\[#]+?)\s*\]\]?\s*(#.*)?$")
_KEY = re.compile(
    r"""^\s*((?:[A-Za-z0-9_\-]+|"[^"]*"|'[^']*')(?:\s*\.\s*(?:[A-Za-z0-9_\-]+|"[^"]*"|'[^']*'))*)\s*="""
)


def _split_key(text: str) -> list[str]:
    parts = re.findall(r"""[A-Za-z0-9_\-]+|"[^"]*"|'[^']*'""", text)
    return [p[1:-1] if p[:1] in "\"'" else p for p in parts]


class _LineIndex:
    """Best-effort map from key paths to line numbers of a TOML text (for error messages)."""

    def __init__(self, text: str):
        self.lines: dict[tuple, int] = {}
        counts: dict[tuple, int] = {}
        current: tuple = ()
        for no, line in enumerate(text.splitlines(), start=1):
            m = _HEADER.match(line)
            if m and not _KEY.match(line):
                path = tuple(_split_key(m.group(2)))
                if m.group(1) == "[[":
                    n = counts.get(path, 0)
                    counts[path] = n + 1
                    current = (*path, n)
                else:
                    current = path
                self.lines.setdefault(current, no)
                continue
            k = _KEY.match(line)
            if k:
                self.lines.setdefault((*current, *_split_key(k.group(1))), no)

    def find(self, path: Sequence) -> int | None:
        return self.find_depth(path)[1]

    def find_depth(self, path: Sequence) -> tuple[int, int | None]:
        """``(length of the longest prefix of path with a line, that line)``."""
        path = tuple(path)
        while path:
            if path in self.lines:
                return len(path), self.lines[path]
            path = path[:-1]
        return 0, None


class _ChainIndex:
    """Line index over a file and the files it extends: the most specific match wins."""

    def __init__(self, chain: Sequence[tuple[str | None, _LineIndex]]):
        self.chain = list(chain)  # the study's own file first, with source None

    def locate(self, path: Sequence) -> tuple[int | None, str | None]:
        best = (0, None, None)
        for source, index in self.chain:
            depth, line = index.find_depth(path)
            if depth > best[0]:
                best = (depth, line, source)
        return best[1], best[2]

    def find(self, path: Sequence) -> int | None:
        return self.locate(path)[0]


def _fmt_path(path: Sequence) -> str:
    out = ""
    for p in path:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            out += ("." if out else "") + str(p)
    return out or "<top>"


def _is_num(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _tname(v: Any) -> str:
    return {dict: "table", list: "array", str: "string", bool: "boolean"}.get(
        type(v), type(v).__name__
    )


class _Checker:
    def __init__(self, index: _LineIndex):
        self.index = index
        self.issues: list[SpecIssue] = []

    def err(self, path: Sequence, msg: str) -> None:
        if isinstance(self.index, _ChainIndex):
            line, source = self.index.locate(path)
            self.issues.append(SpecIssue(_fmt_path(path), line, msg, source))
            return
        self.issues.append(SpecIssue(_fmt_path(path), self.index.find(path), msg))

    def table(
        self, v: Any, path: Sequence, allowed: set[str], required: Sequence[str] = ()
    ) -> dict:
        if not isinstance(v, dict):
            self.err(path, f"expected a table, got {_tname(v)}")
            return {}
        for k in v:
            if k not in allowed:
                self.err(
                    (*path, k),
                    f"unknown key; expected one of {', '.join(sorted(allowed))}",
                )
        for k in required:
            if k not in v:
                self.err((*path, k), "missing (required)")
        return v

    def num(
        self,
        t: dict,
        key: str,
        path: Sequence,
        *,
        required: bool = False,
        positive: bool = False,
        nonneg: bool = False,
        default: Any = None,
    ) -> float | None:
        if key not in t:
            if required:
                self.err((*path, key), "missing (required number)")
            return default
        v = t[key]
        if not _is_num(v):
            self.err((*path, key), f"expected a finite number, got {_tname(v)} {v!r}")
            return default
        if positive and not v > 0:
            self.err((*path, key), f"expected a number > 0, got {v!r}")
            return default
        if nonneg and v < 0:
            self.err((*path, key), f"expected a number >= 0, got {v!r}")
            return default
        return float(v)

    def string(
        self,
        t: dict,
        key: str,
        path: Sequence,
        *,
        required: bool = False,
        choices: Sequence[str] | None = None,
        default: Any = None,
    ) -> Any:
        if key not in t:
            if required:
                extra = f" (one of {', '.join(repr(c) for c in choices)})" if choices else ""
                self.err((*path, key), f"missing (required string{extra})")
            return default
        v = t[key]
        if not isinstance(v, str):
            self.err((*path, key), f"expected a string, got {_tname(v)} {v!r}")
            return default
        if choices is not None and v not in choices:
            self.err(
                (*path, key), f"expected one of {', '.join(repr(c) for c in choices)}; got {v!r}"
            )
            return default
        return v

    def integer(
        self,
        t: dict,
        key: str,
        path: Sequence,
        *,
        minimum: int = 0,
        required: bool = False,
        default: Any = None,
    ) -> int | None:
        if key not in t:
            if required:
                self.err((*path, key), f"missing (required integer >= {minimum})")
            return default
        v = t[key]
        if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
            self.err((*path, key), f"expected an integer >= {minimum}, got {v!r}")
            return default
        return int(v)


# --------------------------------------------------------------------------------------------
# Specification objects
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


# --------------------------------------------------------------------------------------------
# Parsing
def load_spec(path: str | os.PathLike) -> StudySpec:
    """Read and validate a TOML study file (never executes code).

    A file with ``extend = "base.toml"`` (relative to the file) is the base file changed by
    this one's keys: tables are merged key by key, any other value replaces the base's (so
    ``[[reference]]`` given here replaces the base's rows).  Bases may extend further files.

    Raises
    ------
    SpecError
        With every problem, each naming its key and line (and file, for a base's line).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise SpecError(str(p), [SpecIssue("<file>", None, f"cannot read: {exc}")]) from exc
    return parse_spec(text, source=str(p))


def _toml(text: str, source: str, main: str) -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        m = re.search(r"line (\d+)", str(exc))
        issue = SpecIssue(
            "<syntax>",
            int(m.group(1)) if m else None,
            f"TOML syntax: {exc}",
            None if source == main else source,
        )
        raise SpecError(main, [issue]) from exc


def _merge(base: dict, top: dict) -> dict:
    """``base`` changed by ``top``: tables merged recursively, other values replaced."""
    out = dict(base)
    for k, v in top.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


def _extended(raw: dict, own: str, main: str, chain: list, seen: tuple) -> dict:
    """Resolve ``extend`` of ``raw`` (read from file ``own``; ``main`` is the study's file);
    appends each base's line index to ``chain``."""
    if "extend" not in raw:
        return raw
    ext = raw.pop("extend")
    if not isinstance(ext, str) or not ext.strip():
        line = chain[-1][1].find(("extend",))
        raise SpecError(
            main,
            [
                SpecIssue(
                    "extend",
                    line,
                    f"expected the path of a study file, got {ext!r}",
                    None if own == main else own,
                )
            ],
        )
    here = Path(own).parent if own not in ("<string>", "") else Path.cwd()
    base_path = (here / ext).resolve()
    if str(base_path) in seen:
        raise SpecError(
            main,
            [
                SpecIssue(
                    "extend",
                    chain[-1][1].find(("extend",)),
                    f"{ext!r} extends back to itself ({' -> '.join([*seen, str(base_path)])})",
                    None if own == main else own,
                )
            ],
        )
    try:
        text = base_path.read_text(encoding="utf-8")
    except OSError as exc:
        raise SpecError(
            main,
            [
                SpecIssue(
                    "extend",
                    chain[-1][1].find(("extend",)),
                    f"cannot read {ext!r}: {exc}",
                    None if own == main else own,
                )
            ],
        ) from exc
    base_raw = _toml(text, str(base_path), main)
    chain.append((str(base_path), _LineIndex(text)))
    base_raw = _extended(base_raw, str(base_path), main, chain, (*seen, str(base_path)))
    return _merge(base_raw, raw)


def parse_spec(text: str, source: str = "<string>") -> StudySpec:
    """Parse and validate the TOML text of a study file; see :func:`load_spec`.

    ``extend`` paths are relative to ``source``'s folder (the working directory for a text
    without a file).
    """
    raw = _toml(text, source, source)
    index = _LineIndex(text)
    if "extend" in raw:
        chain: list = [(None, index)]
        own = str(Path(source).resolve()) if source not in ("<string>", "") else source
        raw = _extended(raw, source, source, chain, (own,))
        ck = _Checker(_ChainIndex(chain))
    else:
        ck = _Checker(index)
    spec = _build(raw, ck, source)
    if ck.issues:
        raise SpecError(source, ck.issues)
    assert spec is not None
    return spec


def _build(raw: dict, ck: _Checker, source: str) -> StudySpec | None:
    ck.table(raw, (), _allowed(""), required=("inputs", "outputs"))
    if "schema" in raw and raw["schema"] != SCHEMA:
        ck.err(("schema",), f"expected {SCHEMA!r}, got {raw['schema']!r}")

    st = ck.table(raw.get("study", {}), ("study",), _allowed("study"))
    name = ck.string(st, "name", ("study",), default="study")
    desc = ck.string(st, "description", ("study",), default="")
    version = ck.string(st, "version", ("study",), default="")
    cond_in = ck.string(st, "condition_input", ("study",))
    model = _model(raw.get("model", {}), ck)

    inputs = _inputs(raw.get("inputs", {}), ck)
    if cond_in is not None and cond_in not in inputs:
        ck.err(("study", "condition_input"), f"{cond_in!r} is not a declared input")
    outputs = _outputs(raw.get("outputs", {}), ck)
    reference = _reference(raw.get("reference", []), ck, inputs, outputs, cond_in)
    tradeoffs = _tradeoffs(raw.get("tradeoffs", {}), ck, inputs, outputs)
    tsrc = ck.table(raw.get("tradeoff_sources", {}), ("tradeoff_sources",), set(tradeoffs))
    tsrc = {k: ck.string(tsrc, k, ("tradeoff_sources",), default="") for k in tsrc}
    acceptance = _acceptance(raw.get("acceptance", {}), ck, outputs, reference)
    envelope = _envelope(raw.get("envelope", {}), ck, inputs)
    cases = _cases(raw.get("cases", {}), ck, inputs)
    vt = ck.table(raw.get("verification", {}), ("verification",), {"numerical"})
    numerical = None
    if "numerical" in vt:
        numerical = _numerical(vt["numerical"], ck, inputs, outputs, reference, cond_in)
    if ck.issues:
        return None
    return StudySpec(
        name=name,
        description=desc,
        version=version,
        condition_input=cond_in,
        model=model,
        inputs=inputs,
        outputs=outputs,
        reference=tuple(reference),
        tradeoffs=tradeoffs,
        tradeoff_sources=tsrc,
        acceptance=acceptance,
        envelope=envelope,
        cases=cases,
        source=source,
        numerical=numerical,
    )


def _model(raw: Any, ck: _Checker) -> dict:
    """``[model]``: ``name`` (registered model or entry point), ``factory`` (one of seatwin's
    own evaluator factories), ``kwargs`` (table), ``model_hash`` (str).

    Checked as text only: a factory or builder that seatwin does not ship is an error here,
    before anything could import it (:func:`seatwin.trust.models.check_file_model`).
    """
    p = ("model",)
    t = ck.table(raw, p, _allowed("model"))
    name = ck.string(t, "name", p)
    if name is not None and not re.fullmatch(r"[A-Za-z0-9_][\w.\-]*", name):
        ck.err(
            (*p, "name"),
            f"expected the name of a registered model or installed entry point, got {name!r}",
        )
    factory = ck.string(t, "factory", p)
    if name is not None and factory is not None:
        ck.err((*p, "factory"), "give name or factory, not both")
    if "kwargs" in t and not isinstance(t["kwargs"], dict):
        ck.err((*p, "kwargs"), f"expected a table of keyword arguments, got {_tname(t['kwargs'])}")
    ck.string(t, "model_hash", p)
    if factory is not None or isinstance(t.get("kwargs"), dict):
        from .models import check_file_model

        for msg in check_file_model(t):
            key = "factory" if msg.startswith("factory") else "kwargs"
            ck.err((*p, key), msg)
    return dict(t)


def _inputs(raw: Any, ck: _Checker) -> dict[str, InputSpec]:
    path = ("inputs",)
    if not isinstance(raw, dict) or not raw:
        ck.err(path, "expected at least one [inputs.<name>] table")
        return {}
    allowed = _allowed("inputs.<name>")
    out = {}
    for name, t in raw.items():
        p = (*path, name)
        t = ck.table(t, p, allowed, required=("kind",))
        kind = ck.string(t, "kind", p, choices=INPUT_KINDS, default="environment")
        low = ck.num(t, "low", p)
        high = ck.num(t, "high", p)
        mean = ck.num(t, "mean", p)
        sd = ck.num(t, "sd", p, positive=True)
        mode = ck.num(t, "mode", p)
        dist = ck.string(t, "distribution", p, choices=DISTRIBUTIONS)
        if dist is None and "distribution" not in t and (low is not None or high is not None):
            dist = "uniform"
        if dist == "uniform" or dist == "triangular":
            for k, v in (("low", low), ("high", high)):
                if v is None and k not in t:
                    ck.err((*p, k), f"missing (required for distribution {dist!r})")
            if low is not None and high is not None and not low < high:
                ck.err((*p, "high"), f"expected high > low, got low={low:g}, high={high:g}")
            for k in ("mean", "sd"):
                if k in t:
                    ck.err((*p, k), f"not used by distribution {dist!r}")
        if dist == "triangular":
            if mode is None and "mode" not in t:
                ck.err((*p, "mode"), "missing (required for distribution 'triangular')")
            elif (
                mode is not None
                and low is not None
                and high is not None
                and not (low <= mode <= high)
            ):
                ck.err((*p, "mode"), f"expected low <= mode <= high, got {mode:g}")
        elif "mode" in t:
            ck.err((*p, "mode"), "only used by distribution 'triangular'")
        if dist == "normal":
            for k in ("mean", "sd"):
                if k not in t:
                    ck.err((*p, k), "missing (required for distribution 'normal')")
            if low is not None and high is not None and not low < high:
                ck.err((*p, "high"), "expected high > low (truncation bounds)")
        if dist is None and ("mean" in t or "sd" in t):
            ck.err((*p, "distribution"), "missing: mean/sd given without distribution = 'normal'")
        nominal = ck.num(t, "nominal", p)
        u = ck.num(t, "u", p, nonneg=True)
        out[name] = InputSpec(
            name=name,
            kind=kind,
            unit=ck.string(t, "unit", p, default=""),
            description=ck.string(t, "description", p, default=""),
            distribution=dist,
            low=low,
            high=high,
            mean=mean,
            sd=sd,
            mode=mode,
            nominal=nominal,
            u=u,
            model_name=_model_name(t, p, ck),
        )
    _check_model_names(out, ("inputs",), ck)
    return out


def _model_name(t: dict, p: Sequence, ck: _Checker) -> str | None:
    v = ck.string(t, "model_name", p)
    if v is not None and not v.strip():
        ck.err((*p, "model_name"), "expected a non-empty string (the model's name)")
        return None
    return v


def _check_model_names(items: Mapping[str, Any], path: Sequence, ck: _Checker) -> None:
    seen: dict[str, str] = {}
    for name, item in items.items():
        key = item.model_key
        if key in seen:
            ck.err(
                (*path, name),
                f"maps to the model name {key!r} already used by {seen[key]!r}",
            )
        seen.setdefault(key, name)


def _outputs(raw: Any, ck: _Checker) -> dict[str, OutputSpec]:
    path = ("outputs",)
    if not isinstance(raw, dict) or not raw:
        ck.err(path, "expected at least one [outputs.<name>] table")
        return {}
    out = {}
    for name, t in raw.items():
        p = (*path, name)
        t = ck.table(t, p, _allowed("outputs.<name>"))
        out[name] = OutputSpec(
            name,
            ck.string(t, "unit", p, default=""),
            ck.string(t, "description", p, default=""),
            model_name=_model_name(t, p, ck),
            resolution=ck.num(t, "resolution", p, nonneg=True, default=0.0),
            u_num=ck.num(t, "u_num", p, nonneg=True),
        )
    _check_model_names(out, path, ck)
    return out


def _reference(raw: Any, ck: _Checker, inputs: dict, outputs: dict, cond_in: str | None) -> list:
    if not isinstance(raw, list):
        ck.err(("reference",), f"expected an array of tables [[reference]], got {_tname(raw)}")
        return []
    allowed = _allowed("reference")
    rows, seen = [], {}
    for i, t in enumerate(raw):
        p = ("reference", i)
        t = ck.table(t, p, allowed, required=("output", "condition", "value", "status"))
        out = ck.string(t, "output", p)
        if out is not None and out not in outputs:
            ck.err((*p, "output"), f"{out!r} is not a declared output ({', '.join(outputs)})")
        value = ck.num(t, "value", p)
        status = ck.string(t, "status", p, choices=REFERENCE_STATUSES)
        u = ck.num(t, "u_meas", p, nonneg=True)
        upct = ck.num(t, "u_meas_pct", p, nonneg=True)
        if "u_meas" in t and "u_meas_pct" in t:
            ck.err((*p, "u_meas_pct"), "give u_meas or u_meas_pct, not both")
        elif upct is not None and value is not None:
            u = abs(value) * upct / 100.0
        label, at = _condition(t.get("condition"), (*p, "condition"), ck, inputs, cond_in)
        key = (out, repr(label))
        if out is not None and "condition" in t:
            if key in seen:
                ck.err(
                    p,
                    f"duplicate reference for output {out!r} at condition {label!r} "
                    f"(first at reference[{seen[key]}])",
                )
            seen.setdefault(key, i)
        if out is None or out not in outputs or value is None or status is None:
            continue
        rows.append(
            ReferenceRow(out, label, at, value, u, status, ck.string(t, "source", p, default=""))
        )
    return rows


def _condition(
    cond: Any, p: Sequence, ck: _Checker, inputs: dict, cond_in: str | None
) -> tuple[Any, dict[str, float]]:
    """``(label, {input: value})`` of a condition: a scalar for ``cond_in`` or an inline table."""
    at: dict[str, float] = {}
    label: Any = cond
    if cond is None:
        return None, at
    if isinstance(cond, dict):
        for k, v in cond.items():
            if k not in inputs:
                ck.err((*p, k), f"{k!r} is not a declared input")
            elif not _is_num(v):
                ck.err((*p, k), f"expected a number, got {v!r}")
            else:
                at[k] = float(v)
        label = ",".join(f"{k}={v:g}" for k, v in at.items())
    elif _is_num(cond) or isinstance(cond, str):
        if cond_in is None:
            ck.err(
                p,
                "a scalar condition needs study.condition_input (the input it sets); "
                "or write an inline table such as {load_pct = 100}",
            )
        elif _is_num(cond):
            at[cond_in] = float(cond)
        else:
            ck.err(p, f"expected a number for {cond_in}, got {cond!r}")
    else:
        ck.err(p, f"expected a number, string or inline table, got {cond!r}")
    return label, at


def _numerical(
    raw: Any, ck: _Checker, inputs: dict, outputs: dict, reference: list, cond_in: str | None
) -> NumericalSpec | None:
    """``[verification.numerical]`` (see the module docstring)."""
    p = ("verification", "numerical")
    allowed = _allowed("verification.numerical")
    t = ck.table(raw, p, allowed)
    n_issues = len(ck.issues)
    keyword = ck.string(t, "keyword", p)
    if keyword is not None and not re.fullmatch(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*", keyword):
        ck.err((*p, "keyword"), f"expected a keyword name such as 'n_intervals', got {keyword!r}")
    kind = ck.string(t, "level_kind", p, choices=("count", "size"), default="count")
    levels: tuple = ()
    lv = t.get("levels")
    if keyword is not None and lv is None:
        ck.err((*p, "levels"), "missing: at least three values of the keyword (required)")
    if lv is not None:
        if keyword is None and "keyword" not in t:
            ck.err((*p, "keyword"), "missing: levels need the keyword they are values of")
        if not (isinstance(lv, list) and all(_is_num(x) and x > 0 for x in lv)):
            ck.err((*p, "levels"), f"expected an array of positive numbers, got {lv!r}")
        elif len(lv) < 3:
            ck.err(
                (*p, "levels"),
                f"expected at least three levels (observed order needs three), got {lv!r}",
            )
        elif len({float(x) for x in lv}) != len(lv):
            ck.err((*p, "levels"), f"expected distinct levels, got {lv!r}")
        else:
            levels = tuple(lv)
    ratio = ck.num(t, "ratio", p)
    if ratio is not None and not ratio > 1:
        ck.err((*p, "ratio"), f"expected a refinement ratio > 1, got {ratio!r}")
        ratio = None
    if levels and kind is not None:
        from .numerical import level_sizes

        lvs, h = level_sizes(levels, kind)
        rs = h[1:] / h[:-1]
        if ratio is not None and not np.allclose(rs, ratio, rtol=1e-6, atol=0):
            ck.err(
                (*p, "ratio"),
                f"levels {lvs} (fine to coarse) have refinement ratios "
                f"{', '.join(f'{r:.6g}' for r in rs)}, not {ratio:g}; fix the levels or ratio",
            )
    production = t.get("production")
    if production is not None:
        if not _is_num(production):
            ck.err((*p, "production"), f"expected a number (one of levels), got {production!r}")
        elif levels and not any(math.isclose(production, x, rel_tol=1e-12) for x in levels):
            ck.err((*p, "production"), f"expected one of levels {list(levels)}, got {production!r}")
    gmax = ck.num(t, "gci_max_pct", p, positive=True)
    if keyword is not None and "gci_max_pct" not in t:
        ck.err((*p, "gci_max_pct"), "missing: acceptance limit on the relative GCI [%] (required)")
    fs = ck.num(t, "fs", p, positive=True, default=1.25)
    p_formal = ck.num(t, "p_formal", p, positive=True)
    outs = t.get("outputs", list(outputs))
    if not (isinstance(outs, list) and all(isinstance(o, str) for o in outs)):
        ck.err((*p, "outputs"), f"expected an array of output names, got {outs!r}")
        outs = []
    for o in outs:
        if o not in outputs:
            ck.err((*p, "outputs"), f"{o!r} is not a declared output ({', '.join(outputs)})")
    conds: list[tuple[Any, dict]] = []
    if "conditions" in t:
        cv = t["conditions"]
        if not isinstance(cv, list) or not cv:
            ck.err((*p, "conditions"), f"expected a non-empty array of conditions, got {cv!r}")
            cv = []
        for i, c in enumerate(cv):
            label, at = _condition(c, (*p, "conditions", i), ck, inputs, cond_in)
            if label is not None:
                conds.append((label, at))
    else:
        seen = set()
        for r in reference:
            if repr(r.condition) not in seen:
                seen.add(repr(r.condition))
                conds.append((r.condition, dict(r.at)))
        if not conds and keyword is not None:
            ck.err((*p, "conditions"), "missing: the study has no reference data to default to")
    labels = [repr(c[0]) for c in conds]
    if len(set(labels)) != len(labels):
        ck.err((*p, "conditions"), "lists a condition twice")
    cons = []
    ct = t.get("conservation", {})
    if not isinstance(ct, dict):
        ck.err((*p, "conservation"), f"expected a table {{residual = tol}}, got {_tname(ct)}")
        ct = {}
    for name, v in ct.items():
        cp = (*p, "conservation", name)
        if _is_num(v):
            v = {"tol": v}
        if not isinstance(v, dict):
            ck.err(cp, f"expected a tolerance (number >= 0) or {{tol = ..}}, got {v!r}")
            continue
        ck.table(
            v, cp, _allowed("verification.numerical.conservation.<residual>"), required=("tol",)
        )
        tol = ck.num(v, "tol", cp, nonneg=True)
        if tol is None:
            continue
        unit = ck.string(v, "unit", cp, default=outputs[name].unit if name in outputs else "")
        desc = ck.string(v, "description", cp, default="")
        cons.append(ConservationSpec(name, tol, unit or "", desc or ""))
    if keyword is None and not ct and "keyword" not in t:
        ck.err(p, "nothing to check: give keyword and levels, or conservation residuals")
    if len(ck.issues) > n_issues:
        return None
    return NumericalSpec(
        keyword=keyword,
        levels=levels,
        level_kind=kind or "count",
        ratio=ratio,
        production=production,
        gci_max_pct=gmax,
        fs=fs or 1.25,
        p_formal=p_formal,
        conditions=tuple(conds),
        outputs=tuple(outs),
        conservation=tuple(cons),
        description=ck.string(t, "description", p, default="") or "",
    )


def _tradeoffs(raw: Any, ck: _Checker, inputs: dict, outputs: dict) -> dict:
    t = ck.table(raw, ("tradeoffs",), set(inputs) | set(raw if isinstance(raw, dict) else {}))
    out: dict[str, dict[str, int]] = {}
    for inp, d in t.items():
        p = ("tradeoffs", inp)
        if inp not in inputs:
            ck.err(p, f"{inp!r} is not a declared input ({', '.join(inputs)})")
            continue
        d = ck.table(d, p, set(outputs))
        row = {}
        for o, s in d.items():
            if o not in outputs:
                continue
            if isinstance(s, bool) or s not in (1, -1) or not isinstance(s, int):
                ck.err(
                    (*p, o), f"expected +1 or -1 (direction of {o} when {inp} increases), got {s!r}"
                )
                continue
            row[o] = int(s)
        out[inp] = row
    return out


def _acceptance(raw: Any, ck: _Checker, outputs: dict, reference: list) -> Acceptance:
    p = ("acceptance",)
    t = ck.table(raw, p, _allowed("acceptance"))
    norm = ck.string(t, "ratio_normalisation", p, choices=("group", "pooled"), default="pooled")
    combine = ck.string(t, "combine", p, choices=("both", "either"), default="both")
    level = ck.num(t, "ci_level", p, default=0.95)
    if level is not None and not 0 < level < 1:
        ck.err((*p, "ci_level"), f"expected a number in (0, 1), got {level!r}")
    method = ck.string(t, "ci_method", p, choices=("bca", "percentile"), default="bca")
    n_boot = ck.integer(t, "n_boot", p, minimum=100, default=2000)
    rmax = ck.num(t, "uncertainty_ratio_max", p, positive=True, default=1.0)
    k = ck.num(t, "k", p, positive=True, default=2.0)
    limits: dict[str, AcceptanceLimit] = {}
    lt = t.get("limits", {})
    if not isinstance(lt, dict):
        ck.err((*p, "limits"), f"expected a table, got {_tname(lt)}")
        lt = {}
    for o, v in lt.items():
        lp = (*p, "limits", o)
        if o not in outputs:
            ck.err(lp, f"{o!r} is not a declared output ({', '.join(outputs)})")
            continue
        if _is_num(v):
            v = {"pct": v}
        if not isinstance(v, dict):
            ck.err(lp, f"expected {{pct = .., abs = ..}} or a number (percent), got {v!r}")
            continue
        ck.table(v, lp, _allowed("acceptance.limits.<output>"))
        pct = ck.num(v, "pct", lp, positive=True)
        ab = ck.num(v, "abs", lp, positive=True)
        if "pct" not in v and "abs" not in v:
            ck.err(lp, "expected pct and/or abs")
            continue
        if pct is None and ab is None:
            continue
        unit = ck.string(v, "unit", lp, default=outputs[o].unit)
        limits[o] = AcceptanceLimit(pct=pct, abs=ab, unit=unit or "")
    for o in dict.fromkeys(r.output for r in reference):
        if o not in lt:
            ck.err((*p, "limits", o), f"missing: output {o!r} has reference data but no limit")
    return Acceptance(
        limits,
        combine,
        level or 0.95,
        method,
        n_boot or 2000,
        rmax or 1.0,
        k or 2.0,
        norm or "pooled",
    )


def _envelope(raw: Any, ck: _Checker, inputs: dict) -> dict[str, tuple[float, float]]:
    t = ck.table(raw, ("envelope",), set(inputs) | set(raw if isinstance(raw, dict) else {}))
    out = {}
    for k, v in t.items():
        p = ("envelope", k)
        if k not in inputs:
            ck.err(p, f"{k!r} is not a declared input ({', '.join(inputs)})")
            continue
        if not (isinstance(v, list) and len(v) == 2 and all(_is_num(x) for x in v)):
            ck.err(p, f"expected [low, high], got {v!r}")
            continue
        if v[0] > v[1]:
            ck.err(p, f"expected low <= high, got {v!r}")
            continue
        out[k] = (float(v[0]), float(v[1]))
    return out


def _cases(raw: Any, ck: _Checker, inputs: dict) -> dict[str, CaseSpec]:
    if not isinstance(raw, dict):
        ck.err(("cases",), f"expected [cases.<code>] tables, got {_tname(raw)}")
        return {}
    allowed = _allowed("cases.<code>")
    out = {}
    for code, t in raw.items():
        p = ("cases", code)
        t = ck.table(t, p, allowed, required=("kind",))
        kind = ck.string(t, "kind", p, choices=CASE_KINDS)
        design = ck.string(
            t, "design", p, choices=DESIGNS, default=DEFAULT_DESIGN.get(kind or "", "grid")
        )
        vary: list[str] = []
        v = t.get("vary", [])
        if not (isinstance(v, list) and all(isinstance(x, str) for x in v)):
            ck.err((*p, "vary"), f"expected an array of input names, got {v!r}")
        else:
            for n in v:
                if n not in inputs:
                    ck.err((*p, "vary"), f"{n!r} is not a declared input ({', '.join(inputs)})")
                elif inputs[n].distribution is None:
                    ck.err(
                        (*p, "vary"),
                        f"input {n!r} has no range or distribution to sample "
                        f"(set inputs.{n}.low/high or distribution)",
                    )
                else:
                    vary.append(n)
            if len(set(v)) != len(v):
                ck.err((*p, "vary"), "lists an input twice")
        fixed: dict[str, float] = {}
        f = t.get("fixed", {})
        if not isinstance(f, dict):
            ck.err((*p, "fixed"), f"expected a table {{input = number}}, got {_tname(f)}")
            f = {}
        for n, x in f.items():
            if n not in inputs:
                ck.err((*p, "fixed", n), f"{n!r} is not a declared input")
            elif not _is_num(x):
                ck.err((*p, "fixed", n), f"expected a number, got {x!r}")
            else:
                fixed[n] = float(x)
        levels: dict[str, tuple[float, ...]] = {}
        lv = t.get("levels", {})
        if not isinstance(lv, dict):
            ck.err((*p, "levels"), f"expected a table {{input = [numbers]}}, got {_tname(lv)}")
            lv = {}
        for n, xs in lv.items():
            if n not in inputs:
                ck.err((*p, "levels", n), f"{n!r} is not a declared input")
            elif not (isinstance(xs, list) and xs and all(_is_num(x) for x in xs)):
                ck.err((*p, "levels", n), f"expected a non-empty array of numbers, got {xs!r}")
            else:
                levels[n] = tuple(float(x) for x in xs)
        for n in set(vary) & set(fixed) | set(vary) & set(levels) | set(fixed) & set(levels):
            ck.err(p, f"input {n!r} appears in more than one of vary/fixed/levels")
        samples = ck.integer(t, "samples", p, minimum=3)
        if design in ("lhs", "mc", "sobol"):
            if "samples" not in t:
                ck.err((*p, "samples"), f"missing (required integer >= 3 for design {design!r})")
            if not v and isinstance(v, list):
                ck.err((*p, "vary"), f"missing (design {design!r} needs inputs to sample)")
        elif design == "grid":
            if "samples" in t:
                ck.err((*p, "samples"), "not used by design 'grid' (the levels define the points)")
            if vary:
                ck.err((*p, "vary"), "design 'grid' does not sample; use levels or another design")
        separate = t.get("separate", False)
        if not isinstance(separate, bool):
            ck.err((*p, "separate"), f"expected true or false, got {separate!r}")
            separate = False
        if separate and design not in ("lhs", "mc"):
            ck.err((*p, "separate"), "only for designs 'lhs' and 'mc'")
        seed = ck.integer(t, "seed", p, minimum=0, default=0)
        kinds = {inputs[n].kind for n in vary if n in inputs}
        kinds |= {inputs[n].kind for n in levels if n in inputs and inputs[n].kind != "operating"}
        default_scope = "anomaly" if "anomaly" in kinds else "environment"
        scope = ck.string(t, "scope", p, choices=SCOPES, default=default_scope)
        if kind is None:
            continue
        out[code] = CaseSpec(
            code=code,
            kind=kind,
            scope=scope,
            design=design or "grid",
            samples=samples,
            vary=tuple(vary),
            separate=bool(separate),
            fixed=fixed,
            levels=levels,
            seed=seed or 0,
            description=ck.string(t, "description", p, default=""),
        )
    return out
