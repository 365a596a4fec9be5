"""A discovered model version: the base model plus graph edits, rebuilt from a JSON file.

``version.json`` (schema ``seatwin.discovery.version/1``) holds the base builder and its keyword
arguments, the base parameter file, the edits (hypotheses by kind and location, as
:mod:`seatwin.discovery.hypotheses` applies them) and the parameter values of the new version.
:func:`build_version` rebuilds the edited System from it, so a discovered version is an ordinary
builder (``seatwin.discovery.version:build_version`` with ``version=FILE``) for the batch runner
and the trust assessment.
"""

from __future__ import annotations

import fnmatch
import json
from pathlib import Path

from seatwin.assembly.evaluation import resolve
from seatwin.models.parameters import apply_parameters, read_parameter_file

from .hypotheses import Hypothesis, apply, apply_closure
from .setup import registered_builder

SCHEMA = "seatwin.discovery.version/1"


def base_system(setup, parameter_file=None):
    """The set-up's model as a System, with the parameter file applied (if any)."""
    system = resolve(setup.builder)(**setup.builder_kwargs)
    if parameter_file is not None:
        # a partial file (the commissioning values of some parameters) keeps the defaults
        apply_parameters(
            system,
            read_parameter_file(parameter_file),
            str(parameter_file),
            defaults_for_missing=True,
        )
    return system


def edited_system(setup, hypotheses, parameter_file=None, typical_flow=1.0):
    """The base system with every hypothesis of ``hypotheses`` inserted at zero strength;
    returns (system, links)."""
    system = base_system(setup, parameter_file)
    links = {}
    for h in hypotheses:
        links.update(apply(system, h, 0.0, typical_flow))
    return system, links


def version_dict(setup, parameter_file, hypotheses, values, uncertainties, note="") -> dict:
    return {
        "schema": SCHEMA,
        "model": setup.name,
        "builder": setup.builder,
        "builder_kwargs": setup.builder_kwargs,
        "base_parameter_file": str(parameter_file) if parameter_file else None,
        "edits": [
            {
                "kind": h.kind,
                "location": h.location,
                "strength": h.strength,
                "unit": h.unit,
                "edit": list(h.edit),
                "components": list(h.components),
                "verdict": h.verdict,
                "sign": h.sign,
                "description": h.description,
            }
            for h in hypotheses
        ],
        "parameters": {k: float(v) for k, v in values.items()},
        "uncertainties": {k: float(v) for k, v in uncertainties.items()},
        "note": note,
    }


def hypotheses_of(version: dict) -> list[Hypothesis]:
    return [
        Hypothesis(
            e["kind"],
            e["location"],
            e["strength"],
            e["unit"],
            e.get("description", ""),
            tuple(e.get("components", ())),
            int(e.get("sign", 1)),
            e.get("verdict", "missing physics"),
            edit=tuple(e["edit"]),
        )
        for e in version["edits"]
    ]


def build_version(version: str | Path, **_ignored):
    """The System of a discovered version file (base model, edits, the version's values of the
    physical parameters; sensor corrections are not part of the physics)."""
    return version_system(version)[0]


def version_system(version: str | Path) -> tuple:
    """``(system, links, data)`` of a discovered version file: the System of
    :func:`build_version`, the links ``{parameter: environment key}`` of the elements the edits
    inserted (a wall's or an ambient's temperature, which discovery set at each point from the
    set-up's ``[environment]``; here left at their constructor values) and the file's data."""
    path = Path(version)
    data = json.loads(path.read_text())
    if data.get("schema") != SCHEMA:
        raise ValueError(f"{path}: not a discovered version (schema {data.get('schema')!r})")
    builder = registered_builder(str(data.get("builder")), f"{path}: builder")
    system = resolve(builder)(**data.get("builder_kwargs", {}))
    if data.get("base_parameter_file"):
        f = data["base_parameter_file"]
        apply_parameters(system, read_parameter_file(f), f, defaults_for_missing=True)
    links: dict = {}
    for h in hypotheses_of(data):
        links.update(apply(system, h, 0.0))
    for c in data.get("closures", []):
        h = hypotheses_of({"edits": [c["hypothesis"]]})[0]
        apply_closure(system, h, c["coefficients"], c["m_ref"])
    from seatwin.models.parameters import system_parameters

    params = system_parameters(system)
    for name, value in data["parameters"].items():
        # a * pattern (a strength shared by repeated units) sets every match
        for match in [n for n in params if fnmatch.fnmatchcase(n, name)] if "*" in name else [name]:
            if match in params:
                params[match].value = float(value)
                params[match].provenance = "discovered"
    return system, links, data
