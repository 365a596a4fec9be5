"""The schema of a study file (``seatwin.trust.study/1``): every key, and its reference page.

:data:`FIELDS` holds every key of a study file with its type, default and meaning, section by
section; the parser (:mod:`seatwin.trust.spec_parse`) takes its allowed keys from here
(:func:`_allowed`) and :func:`study_reference` generates ``docs/trust_study.md`` from it. The
choices of the enumerated values (input kinds, distributions, case kinds, scopes, designs) are
the constants below.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["FIELDS", "SCHEMA", "Field", "study_reference"]

SCHEMA = "seatwin.trust.study/1"
INPUT_KINDS = ("environment", "anomaly", "operating")
DISTRIBUTIONS = ("uniform", "normal", "triangular")
CASE_KINDS = ("validation", "verification", "robustness")
SCOPES = ("environment", "anomaly")
DESIGNS = ("grid", "lhs", "mc", "sobol")
DEFAULT_DESIGN = {"validation": "grid", "verification": "lhs", "robustness": "mc"}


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
