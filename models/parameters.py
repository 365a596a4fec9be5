"""Parameter files: CSV tables of parameter values with units and provenance.

Format (header required, one parameter per row; ``#`` starts a comment line)::

    name,value,unit,status,source
    cyl1.bore,0.500,m,published,seed paper Table 1

- ``name``: dotted parameter name in the assembled system (``seatwin parameters MODEL`` lists
  them); a name may use ``*`` as a wildcard for one level (``cyl*.bore``) to set every match;
- ``value``: a number in SI units (checked against ``unit``, which must match the component's);
- ``status``: ``published``, ``derived``, ``estimated``, ``calibrated``, ``assumed`` or
  ``discovered`` (found by ``seatwin discover``); ``source``: free text.

A file is complete: every parameter of the system has a row (or is set by the layout), unless
the defaults are asked for (:func:`apply_parameters`).

Files are parsed as data only (the csv module): nothing in a file is ever executed.
"""

from __future__ import annotations

import csv
import difflib
import fnmatch
import math
import re
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

STATUSES = ("published", "derived", "estimated", "calibrated", "assumed", "discovered")
REQUIRED = ("name", "value", "unit", "status", "source")


class ParameterFileError(ValueError):
    """A malformed parameter file: the message names the file, line and column."""


@dataclass(frozen=True)
class ParameterRow:
    name: str
    value: float
    unit: str
    status: str
    source: str
    line: int


def read_parameter_file(path: str | Path) -> list[ParameterRow]:
    """Read a parameter CSV file; raise :class:`ParameterFileError` naming the line at fault."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise ParameterFileError(f"cannot read parameter file {path}: {err}") from err
    lines = [ln for ln in text.splitlines()]
    body = [
        (i + 1, ln) for i, ln in enumerate(lines) if ln.strip() and not ln.lstrip().startswith("#")
    ]
    if not body:
        raise ParameterFileError(f"{path}: empty parameter file (expected a header {REQUIRED})")
    reader = csv.reader([ln for _, ln in body])
    rows = list(reader)
    header = [h.strip() for h in rows[0]]
    missing = [c for c in REQUIRED if c not in header]
    if missing:
        raise ParameterFileError(
            f"{path}, line {body[0][0]}: header lacks column(s) {missing}; expected {REQUIRED}"
        )
    col = {h: i for i, h in enumerate(header)}
    out, seen = [], {}
    for (lineno, _), row in zip(body[1:], rows[1:], strict=True):
        if len(row) != len(header):
            raise ParameterFileError(
                f"{path}, line {lineno}: {len(row)} fields, the header has {len(header)} "
                "(quote text containing commas)"
            )
        name = row[col["name"]].strip()
        try:
            value = float(row[col["value"]])
        except ValueError:
            raise ParameterFileError(
                f"{path}, line {lineno}: value {row[col['value']]!r} of {name!r} is not a number"
            ) from None
        if not math.isfinite(value):
            raise ParameterFileError(f"{path}, line {lineno}: value of {name!r} is not finite")
        status = row[col["status"]].strip()
        if status not in STATUSES:
            raise ParameterFileError(
                f"{path}, line {lineno}: status {status!r} of {name!r} is not one of {STATUSES}"
            )
        if name in seen:
            raise ParameterFileError(
                f"{path}, line {lineno}: {name!r} already set on line {seen[name]}"
            )
        seen[name] = lineno
        out.append(
            ParameterRow(
                name, value, row[col["unit"]].strip(), status, row[col["source"]].strip(), lineno
            )
        )
    return out


def write_parameter_file(path: str | Path, rows: list[ParameterRow], header_comment: str = ""):
    """Write rows in the format :func:`read_parameter_file` reads (never overwrites silently)."""
    path = Path(path)
    with path.open("w", newline="", encoding="utf-8") as fh:
        for line in header_comment.splitlines():
            fh.write(f"# {line}\n")
        w = csv.writer(fh)
        w.writerow(REQUIRED)
        for r in rows:
            w.writerow([r.name, repr(float(r.value)), r.unit, r.status, r.source])


def system_parameters(system) -> dict:
    """Every parameter of an unassembled system by dotted name -> Parameter object."""
    out = {}

    def walk(comp, prefix):
        for n, par in comp.parameters.items():
            out[prefix + n] = par
        for n, child in comp.children.items():
            walk(child, f"{prefix}{n}.")

    walk(system, "")
    return out


def apply_parameters(
    system,
    rows: list[ParameterRow],
    source_file: str = "",
    defaults_for_missing: bool = False,
    exempt: Iterable[str] = (),
) -> int:
    """Set parameter values (and provenance) of an unassembled system from file rows.

    Returns the number of parameters set. Unknown names, unit mismatches and values outside
    the admissible ranges raise :class:`ParameterFileError` naming the row.

    The file must be **complete**: every parameter of the system is set by a row, except those
    in ``exempt`` (values the layout sets, such as the bore from the engine's particulars). A
    missing parameter is an error naming it, unless ``defaults_for_missing=True``: then it keeps
    its component's constructor value, its provenance says so (``"default: ..."``) and its name
    is listed in ``system.parameter_defaults`` (the report of what was not in the file).
    """
    params = system_parameters(system)
    where = source_file or "parameters"
    count = 0
    covered: set[str] = set()
    for r in rows:
        targets = (
            [n for n in params if fnmatch.fnmatchcase(n, r.name)]
            if "*" in r.name
            else ([r.name] if r.name in params else [])
        )
        if not targets:
            close = difflib.get_close_matches(r.name, list(params), n=4, cutoff=0.6)
            raise ParameterFileError(
                f"{where}, line {r.line}: no parameter {r.name!r} in system "
                f"{system.name!r}" + (f"; close matches: {', '.join(close)}" if close else "")
            )
        for n in targets:
            par = params[n]
            if r.unit != par.unit:
                raise ParameterFileError(
                    f"{where}, line {r.line}: {n} is in {par.unit!r}, the file gives {r.unit!r}"
                )
            if not par.in_bounds(r.value):
                raise ParameterFileError(par.range_error(n, r.value, f"{where}, line {r.line}: "))
            par.value = r.value
            par.provenance = f"{r.status}: {r.source}"
            covered.add(n)
            count += 1
    exempt = set(exempt)
    missing = [n for n in params if n not in covered and n not in exempt]
    if missing and not defaults_for_missing:
        shown = _patterns(missing)
        raise ParameterFileError(
            f"{where}: {len(missing)} parameter(s) of system {system.name!r} have no row: "
            f"{', '.join(shown[:12])}{' ...' if len(shown) > 12 else ''}. Add a row for each "
            "(name,value,unit,status,source; `seatwin parameters MODEL` lists them with their "
            "units), or ask for the components' defaults (defaults_for_missing=True, "
            "--defaults-for-missing)"
        )
    for n in missing:
        par = params[n]
        par.provenance = (
            f"default: constructor value of {type(par.owner).__name__} (no row in {where})"
        )
    system.parameter_defaults = missing
    return count


def _patterns(names: list[str]) -> list[str]:
    """Names with the cylinder index folded (``unit*.cyl.C2`` for unit1..unit8), in order."""
    out: dict[str, None] = {}
    for n in names:
        out[re.sub(r"^unit\d+\.", "unit*.", n)] = None
    return list(out)
