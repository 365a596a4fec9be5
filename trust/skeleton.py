"""A complete, commented study file for a model: ``seatwin trust init MODEL --out study.toml``.

:func:`study_skeleton` reads the model's parameters (value, unit, bounds, description) and its
outputs (declared outputs and states) and writes every section of a study file
(``docs/trust_study.md``): inputs with ranges of +-10 % around nominal (within the parameter's
bounds), outputs, reference rows at nominal holding the model's own steady state (status
``"synthetic"``: to be replaced by measurements), an empty table of expected directions per
input for the user to state, acceptance limits, the validated envelope at nominal and one
validation, one verification and one robustness case.  The file parses as it is; a study that
``extend``\\ s it needs only the measurements and the directions.
"""

from __future__ import annotations

import math
import re
from typing import Any

from .spec_schema import SCHEMA

__all__ = ["study_skeleton"]

#: Half-width of the generated input ranges, relative to the nominal value.
RANGE = 0.10


def _key(name: str) -> str:
    """A TOML bare key from a dotted model name (``sea.T`` -> ``sea_T``)."""
    return re.sub(r"[^A-Za-z0-9_-]", "_", name)


def _num(x: float) -> str:
    """Shortest text of ``x`` to 12 significant digits (``55000.0``, not ``55000.00000000001``)."""
    return repr(float(f"{float(x):.12g}"))


def _text(s: Any) -> str:
    return str(s).replace("\\", "\\\\").replace('"', '\\"')


def study_skeleton(model: Any, name: str | None = None, model_option: str | None = None) -> str:
    """The TOML text of a study skeleton for ``model``.

    Parameters
    ----------
    model:
        A model name (registry or ``seatwin.models`` entry point), ``"pkg.mod:build"``, a
        ``System``, a built model or a builder function (see
        :func:`seatwin.trust.models.model_for`).
    name:
        The study's name (default: the model name or ``"study"``).
    model_option:
        How the command line names a model that is not registered (``--model pkg.mod:build``);
        written as a comment instead of a ``[model]`` table.
    """
    from seatwin.studies import get_evaluator

    from .models import model_for

    spec = model_for(model)
    ev = get_evaluator(spec)
    built = getattr(ev, "model", None)
    is_name = isinstance(model, str) and ":" not in model
    study_name = name or (model if is_name else "study")
    out: list[str] = [
        f"# Trust study of {study_name!s}: a skeleton written by `seatwin trust init`.",
        "# Replace the reference rows by measurements, state the expected directions with their",
        "# physical reason, set the limits and ranges, delete the inputs you do not study.",
        "# Every key: docs/trust_study.md. Loading this file never executes anything.",
        "",
        f'schema = "{SCHEMA}"',
        "",
        "[study]",
        f'name = "{_text(study_name)}"',
        'description = ""',
        'version = "1"',
        "",
    ]
    if is_name:
        out += ["[model]", f'name = "{_text(model)}"', "kwargs = {}", ""]
    else:
        how = model_option or "assess(study, model=...) from Python, or --model pkg.mod:build"
        out += [f"# [model]: none; the model is given as {how}", ""]

    if built is None:
        return "\n".join(out + _evaluator_only(ev))

    params = built.parameters()
    inputs = []
    for p in params.itertuples():
        nominal = float(p.value)
        low = high = None
        if nominal != 0.0 and math.isfinite(nominal):
            low, high = sorted((nominal * (1 - RANGE), nominal * (1 + RANGE)))
            lo_b = p.lower if p.lower is not None and math.isfinite(float(p.lower)) else None
            hi_b = p.upper if p.upper is not None and math.isfinite(float(p.upper)) else None
            if lo_b is not None:
                low = max(low, float(lo_b))
            if hi_b is not None:
                high = min(high, float(hi_b))
            if not low < high:
                low = high = None
        inputs.append((_key(p.name), p.name, p.unit, p.description, nominal, low, high))
    out.append(
        "# Inputs: every parameter of the model (kind: environment | anomaly | operating; the"
    )
    out.append("# range is +-10 % of nominal within the parameter's bounds: set your own).")
    for key, mname, unit, desc, nominal, low, high in inputs:
        out += [
            f"[inputs.{key}]",
            'kind = "environment"',
            f'model_name = "{_text(mname)}"',
            f'unit = "{_text(unit)}"',
            f'description = "{_text(desc)}"',
            f"nominal = {_num(nominal)}",
        ]
        if low is not None:
            out += [f"low = {_num(low)}", f"high = {_num(high)}"]
        else:
            out.append("# low = ..., high = ...   (no range: nominal 0 or outside its bounds)")
        out.append("# u = ...                  (standard uncertainty, for V&V 20)")
        out.append("")

    states = [n for n in built.x_names if not n.startswith("der")]
    declared = [n for n, v in built.flat.variables.items() if v.kind == "output"]
    names = list(dict.fromkeys([*declared, *states]))
    others = [
        n
        for n, v in built.flat.variables.items()
        if n not in names and v.kind not in ("input", "output")
    ]
    out.append("# Outputs: the declared outputs and states. Any other variable can be an output")
    out.append(
        "# too (set model_name), e.g. "
        + ", ".join(others[:12])
        + ("" if len(others) <= 12 else ", ...")
    )
    for n in names:
        out += [
            f"[outputs.{_key(n)}]",
            f'model_name = "{_text(n)}"',
            f'unit = "{_text(built.unit(n))}"',
            f'description = "{_text(_description(built, n))}"',
            "# resolution = 0.0        (spread below it within a group is solver noise)",
            "",
        ]

    try:
        op = built.steady_state()
        values = {n: float(op[n]) for n in names}
        where = "the model's own steady state at nominal"
    except Exception as exc:  # a model without a steady state at its defaults
        values = {}
        where = f"no steady state at nominal ({type(exc).__name__}): fill the values"
    first = inputs[0] if inputs else None
    cond = f"{{ {first[0]} = {_num(first[4])} }}" if first else "{}"
    out.append(f"# Reference data: REPLACE with measurements. These rows hold {where},")
    out.append('# so they are "synthetic" (produced by a model, not measured).')
    for n in names:
        v = values.get(n)
        out += [
            "[[reference]]",
            f'output = "{_key(n)}"',
            f"condition = {cond}",
            f"value = {_num(v) if v is not None and math.isfinite(v) else '0.0  # FILL'}",
            "# u_meas = ...             (standard measurement uncertainty)",
            'status = "synthetic"',
            'source = "seatwin trust init: model at nominal"',
            "",
        ]

    out.append("# Expected directions: <output> = +1 or -1 when the input increases, with the")
    out.append("# physical reason in a comment. Left for you to state; none is checked until then.")
    ranged = [i for i in inputs if i[5] is not None]
    for key, *_ in ranged:
        out.append(f"[tradeoffs.{key}]")
        for n in names[:3]:
            out.append(f"# {_key(n)} = +1   # because ...")
        out.append("")
    out += ["[tradeoff_sources]", ""]
    for key, *_ in ranged:
        out.append(f'# {key} = "citation of the directions"')
    out += [
        "",
        "[acceptance]",
        'combine = "both"',
        "ci_level = 0.95",
        'ci_method = "bca"',
        "n_boot = 1000",
        "uncertainty_ratio_max = 1.0",
        "k = 2.0",
        'ratio_normalisation = "pooled"   # see docs/trust_study.md',
        "",
        "[acceptance.limits]   # one per output with reference data: pct and/or abs",
    ]
    for n in names:
        out.append(f"{_key(n)} = {{ pct = 5.0 }}")
    out += [
        "",
        "# Validated envelope: where the reference data were taken (nominal here).",
        "[envelope]",
    ]
    for key, _, _, _, nominal, _, _ in inputs:
        out.append(f"{key} = [{_num(nominal)}, {_num(nominal)}]")
    vary = ", ".join(f'"{i[0]}"' for i in ranged)
    out += [
        "",
        "# The cases of Table 8 (seed paper): validation at the reference points, a Latin",
        "# hypercube of every ranged input for the directions, Monte Carlo for robustness.",
        "[cases.V1]",
        'kind = "validation"',
        'description = "the reference points"',
        'design = "grid"',
        "",
    ]
    if ranged:
        out += [
            "[cases.T1]",
            'kind = "verification"',
            'description = "directions: Latin hypercube of each input"',
            'design = "lhs"',
            "samples = 20                      # per input",
            f"vary = [{vary}]",
            "separate = true                   # each input on its own, the others at nominal",
            "seed = 1",
            "",
            "[cases.R1]",
            'kind = "robustness"',
            'description = "uncertainty ratios: each input on its own (Table 14)"',
            'design = "mc"',
            "samples = 50                      # per input; raise it for a final assessment",
            f"vary = [{vary}]",
            "separate = true",
            "seed = 2",
            "",
        ]
    out += [
        "# Numerical verification, for a model with a resolution keyword (intervals, cells) or",
        "# balance residuals among its outputs (docs/trust_study.md, [verification.numerical]):",
        "# [verification.numerical]",
        '# keyword = "n"              # the builder keyword that sets the resolution',
        "# levels = [10, 20, 40]",
        "# gci_max_pct = 0.5",
        "# [verification.numerical.conservation]",
        "# energy_balance_error = 1.0e-6",
        "",
    ]
    return "\n".join(out)


def _description(built: Any, name: str) -> str:
    v = built.flat.variables.get(name)
    return v.description if v is not None else ""


def _evaluator_only(ev: Any) -> list[str]:
    """Sections for an evaluator that is not a built model: names only, to complete by hand."""
    out = ["# The model's evaluator gives names only (no units, values or bounds): complete them."]
    for n in ev.input_names:
        out += [f"[inputs.{_key(n)}]", 'kind = "environment"', f'model_name = "{_text(n)}"', ""]
    from seatwin.studies import array_outputs

    arrays = array_outputs(ev)  # the assessment compares scalars: arrays are left out
    if arrays:
        out.append(
            f"# Array-valued outputs left out (the assessment compares scalars): "
            f"{', '.join(arrays)}; their elements are outputs of their own where the model has "
            "them (e.g. Pmax_cyl1)."
        )
    for n in ev.output_names:
        if n not in arrays:
            out += [f"[outputs.{_key(n)}]", f'model_name = "{_text(n)}"', ""]
    return out
