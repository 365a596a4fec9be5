"""The model an assessment evaluates, fitted to the study.

:func:`model_from_spec` reads the study's ``[model]`` table (checked as text before anything is
imported); :func:`_as_model` takes the model given by the caller instead (any form
:func:`seatwin.trust.models.model_for` accepts).  :func:`_offer_outputs` makes the model offer
every study output that is a variable of it, and :func:`_set_nominals` turns ``--set`` values of
study inputs into their nominal values.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from seatwin.studies import ModelSpec, get_evaluator

from .assess_run import AssessError
from .spec_types import StudySpec

__all__ = ["model_from_spec"]


def model_from_spec(spec: StudySpec) -> ModelSpec | None:
    """The :class:`ModelSpec` of the study's ``[model]`` table, or None when it names none.

    ``[model] name`` is a registered model or an installed ``seatwin.models`` entry point
    (:func:`seatwin.trust.models.model_from_name`); ``factory`` only one of seatwin's own
    evaluator factories (:data:`seatwin.trust.models.FILE_FACTORIES`). Checked as text before
    anything is imported: a file never makes code run.
    """
    from .models import UnsafeModelError, check_file_model, model_from_name

    m = spec.model or {}
    problems = check_file_model(m, spec.source)
    if problems:
        raise UnsafeModelError(f"{spec.source}: [model] " + "; ".join(problems))
    if "name" in m:
        try:
            return model_from_name(m["name"], m.get("kwargs", {}), m.get("model_hash"))
        except LookupError as exc:
            raise AssessError(f"{spec.source}: [model] name: {exc.args[0]}") from None
    if "factory" not in m:
        return None
    return ModelSpec(m["factory"], dict(m.get("kwargs", {})), m.get("model_hash"))


def _as_model(spec: StudySpec, model: Any) -> ModelSpec:
    from .models import model_for

    if model is None:
        m = model_from_spec(spec)
        if m is None:
            raise AssessError(
                f"no model: {spec.source} has no [model] name and none was given (pass "
                "model= a System, a built model, a builder function, a model name or "
                "'package.module:callable')"
            )
        return m
    try:
        return model_for(model)
    except LookupError as exc:
        raise AssessError(str(exc.args[0])) from None


def _set_nominals(
    spec: StudySpec, fixed: Mapping[str, float] | None
) -> tuple[StudySpec, dict[str, float]]:
    """``--set`` values: a study input's (by study or model name) becomes its ``nominal``;
    the others stay model parameters held at every point."""
    from dataclasses import replace

    rest: dict[str, float] = {}
    inputs = dict(spec.inputs)
    by_model = {i.model_key: n for n, i in spec.inputs.items()}
    for name, value in (fixed or {}).items():
        study = name if name in inputs else by_model.get(name)
        if study is None:
            rest[name] = float(value)
        else:
            inputs[study] = replace(inputs[study], nominal=float(value))
    if len(inputs) and inputs != dict(spec.inputs):
        spec = replace(spec, inputs=inputs)
    return spec, rest


def _offer_outputs(spec: StudySpec, model: ModelSpec) -> ModelSpec:
    """The model offering every study output that is a variable of it (``model_name``).

    The generic model evaluator offers declared outputs and states by default; any other
    variable (``cooler.Q_flow``, an eliminated connector variable) named in the study is added
    to its outputs. A name that is no variable of the model is an error listing close names.
    """
    from .models import with_outputs

    ev = get_evaluator(model)
    built = getattr(ev, "model", None)
    if built is None or not hasattr(built, "expr"):
        return model
    offered = list(getattr(ev, "output_names", []) or [])
    wanted = [(n, o.model_key) for n, o in spec.outputs.items()]
    if spec.numerical is not None:
        wanted += [
            (c.name, c.name) for c in spec.numerical.conservation if c.name not in spec.outputs
        ]
    extra, problems = [], []
    for study_name, name in wanted:
        if name in offered or name in extra:
            continue
        try:
            built.expr(name)
        except KeyError as exc:
            alias = f" (model_name {name!r})" if name != study_name else ""
            problems.append(f"output {study_name!r}{alias}: {exc.args[0]}")
            continue
        extra.append(name)
    if problems:
        raise AssessError(
            f"study {spec.source} does not fit the model: "
            + "; ".join(problems)
            + ". Set model_name in [outputs.<name>] to a variable of the model "
            "(`seatwin trust init MODEL` lists them)"
        )
    return with_outputs(model, offered + extra) if extra else model
