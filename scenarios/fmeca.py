"""The FMECA anomaly summary table (seed paper Section 5.2, Table 3 format, Table 9 rows) as data.

An engine's table is ``fmeca.csv`` in its model folder (``models/w8l50df/fmeca.csv``), one
failure mode per row, ``#`` comment lines allowed. Columns:

- identification (FMECA): ``id`` (unique, e.g. ``EV_LEAK``), ``component``, ``function``,
  ``failure_mode``, ``causes``, ``effects``, ``detection``;
- criticality: ``O`` (occurrence), ``S`` (severity), ``D`` (detectability), integers 1-10;
  ``osd_status`` (``published`` or ``estimated``) and ``osd_source`` (where the three come from,
  or the reasoning of an estimate). The risk priority number is **not** stored: it is computed
  as ``RPN = O S D`` (Eq. 1, :attr:`FailureMode.rpn`);
- simulation design: ``location`` (``cylinder``: one cylinder at a time, ``{cyl}`` in the
  parameter name stands for its number; ``engine``), ``parameter`` (the model parameter that
  carries the anomaly), ``value_kind`` (``absolute``: the parameter's value [``unit``];
  ``factor``: times the parameter file's value; ``offset``: added to it), ``unit``,
  ``manufacturer_limit`` (text), ``input_low``/``input_high`` (the input range, in the unit of
  ``value_kind``), ``steps`` and ``step_labels`` (``;``-separated simulation steps from healthy
  to severe, inside the range; the first is the healthy value), ``outputs`` (``;``-separated
  output channels of the recordings schema; ``Pmax_cyl`` stands for every cylinder's), ``notes``.

Loading reads text only (the csv module); every error names the file, the line and the column.
"""

from __future__ import annotations

import csv
import io
import math
import re
from dataclasses import asdict, dataclass
from pathlib import Path

COLUMNS = (
    "id",
    "component",
    "function",
    "failure_mode",
    "causes",
    "effects",
    "detection",
    "O",
    "S",
    "D",
    "osd_status",
    "osd_source",
    "location",
    "parameter",
    "value_kind",
    "unit",
    "manufacturer_limit",
    "input_low",
    "input_high",
    "steps",
    "step_labels",
    "outputs",
    "notes",
)
VALUE_KINDS = ("absolute", "factor", "offset")
LOCATIONS = ("cylinder", "engine")
OSD_STATUSES = ("published", "estimated")


class FmecaError(ValueError):
    """A malformed FMECA table; the message names the file, line and column."""


@dataclass(frozen=True)
class FailureMode:
    """One row of the anomaly summary table (see the module docstring for the fields)."""

    id: str
    component: str
    function: str
    failure_mode: str
    causes: str
    effects: str
    detection: str
    O: int  # noqa: E741 - the paper's symbol
    S: int
    D: int
    osd_status: str
    osd_source: str
    location: str
    parameter: str
    value_kind: str
    unit: str
    manufacturer_limit: str
    input_low: float
    input_high: float
    steps: tuple[float, ...]
    step_labels: tuple[str, ...]
    outputs: tuple[str, ...]
    notes: str = ""
    line: int = 0  # line of the file the row came from (messages)

    @property
    def rpn(self) -> int:
        """Risk priority number, Eq. 1 of the seed paper: RPN = O S D."""
        return self.O * self.S * self.D

    def parameter_for(self, cylinder: int | None = None) -> str:
        """The parameter name, with ``{cyl}`` replaced by ``cylinder`` for a cylinder anomaly."""
        if self.location == "cylinder":
            if cylinder is None:
                raise ValueError(f"failure mode {self.id}: give the cylinder of the anomaly")
            return self.parameter.replace("{cyl}", str(int(cylinder)))
        return self.parameter

    def value(self, step_value: float, file_value: float) -> float:
        """The parameter's SI value at ``step_value`` (in the row's ``value_kind``) for the
        parameter file's value ``file_value``."""
        if self.value_kind == "absolute":
            return float(step_value)
        if self.value_kind == "factor":
            return float(step_value) * float(file_value)
        return float(file_value) + float(step_value)

    def as_dict(self) -> dict:
        d = asdict(self)
        d.pop("line")
        d["steps"], d["step_labels"], d["outputs"] = (
            list(self.steps),
            list(self.step_labels),
            list(self.outputs),
        )
        d["rpn"] = self.rpn
        return d


def _rows(path: Path) -> tuple[list[str], list[tuple[int, list[str]]]]:
    """Header and (line number, cells) of a CSV file with ``#`` comment lines."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise FmecaError(f"FMECA table {str(path)!r} cannot be read: {exc}") from None
    except UnicodeDecodeError as exc:
        raise FmecaError(f"FMECA table {str(path)!r} is not UTF-8 text: {exc}") from None
    header, rows = None, []
    reader = csv.reader(io.StringIO(text))
    for cells in reader:
        line = reader.line_num
        if not cells or not "".join(cells).strip() or cells[0].lstrip().startswith("#"):
            continue
        if header is None:
            header = [c.strip() for c in cells]
        else:
            rows.append((line, cells))
    if header is None:
        raise FmecaError(f"FMECA table {str(path)!r} is empty (expected a header line)")
    return header, rows


def load_fmeca(path: str | Path) -> list[FailureMode]:
    """Read and check an FMECA table (see the module docstring); rows in file order."""
    path = Path(path)
    if path.is_dir():
        path = path / "fmeca.csv"
    if not path.exists():
        raise FmecaError(f"FMECA table {str(path)!r} does not exist")
    header, rows = _rows(path)
    missing = [c for c in COLUMNS if c not in header and c != "notes"]
    if missing:
        raise FmecaError(f"{path}: header lacks the column(s) {missing}; expected {list(COLUMNS)}")
    unknown = [c for c in header if c not in COLUMNS]
    if unknown:
        raise FmecaError(f"{path}: unknown column(s) {unknown}; expected {list(COLUMNS)}")
    if not rows:
        raise FmecaError(f"{path}: no failure modes (only a header)")
    out: list[FailureMode] = []
    seen: dict[str, int] = {}
    for line, cells in rows:
        if len(cells) != len(header):
            raise FmecaError(
                f"{path} line {line}: {len(cells)} fields for {len(header)} columns "
                "(quote a field that holds a comma)"
            )
        rec = {h: c.strip() for h, c in zip(header, cells, strict=True)}

        def where(col: str, _line=line) -> str:
            return f"{path} line {_line}, column {col!r}"

        for col in COLUMNS:
            if col != "notes" and not rec.get(col, ""):
                raise FmecaError(f"{where(col)}: empty; every failure mode needs it")

        def integer(col: str, rec=rec) -> int:
            try:
                v = int(rec[col])
            except ValueError:
                raise FmecaError(f"{where(col)}: {rec[col]!r} is not an integer") from None
            if not 1 <= v <= 10:
                raise FmecaError(f"{where(col)}: {v} is outside the FMECA scale 1-10")
            return v

        def number(col: str, text: str | None = None, rec=rec) -> float:
            text = rec[col] if text is None else text
            try:
                v = float(text)
            except ValueError:
                raise FmecaError(f"{where(col)}: {text!r} is not a number") from None
            if not math.isfinite(v):
                raise FmecaError(f"{where(col)}: {text!r} is not finite")
            return v

        def choice(col: str, allowed, rec=rec) -> str:
            if rec[col] not in allowed:
                raise FmecaError(f"{where(col)}: {rec[col]!r} is not one of {list(allowed)}")
            return rec[col]

        fid = rec["id"]
        if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", fid):
            raise FmecaError(f"{where('id')}: {fid!r} must be a name (letters, digits, _)")
        if fid in seen:
            raise FmecaError(f"{where('id')}: {fid!r} repeats the failure mode of line {seen[fid]}")
        seen[fid] = line
        location = choice("location", LOCATIONS)
        if (location == "cylinder") != ("{cyl}" in rec["parameter"]):
            raise FmecaError(
                f"{where('parameter')}: {rec['parameter']!r}: a cylinder anomaly's parameter "
                "holds {cyl} (e.g. unit{cyl}.ev.leak_lift), an engine anomaly's does not"
            )
        low, high = number("input_low"), number("input_high")
        if low > high:
            raise FmecaError(f"{where('input_low')}: {low:g} is above input_high {high:g}")
        steps = tuple(number("steps", s) for s in rec["steps"].split(";"))
        labels = tuple(s.strip() for s in rec["step_labels"].split(";"))
        if len(labels) != len(steps):
            raise FmecaError(f"{where('step_labels')}: {len(labels)} labels for {len(steps)} steps")
        for s in steps:
            if not low <= s <= high:
                raise FmecaError(
                    f"{where('steps')}: step {s:g} is outside the input range [{low:g}, {high:g}]"
                )
        outputs = tuple(s.strip() for s in rec["outputs"].split(";") if s.strip())
        out.append(
            FailureMode(
                id=fid,
                component=rec["component"],
                function=rec["function"],
                failure_mode=rec["failure_mode"],
                causes=rec["causes"],
                effects=rec["effects"],
                detection=rec["detection"],
                O=integer("O"),
                S=integer("S"),
                D=integer("D"),
                osd_status=choice("osd_status", OSD_STATUSES),
                osd_source=rec["osd_source"],
                location=location,
                parameter=rec["parameter"],
                value_kind=choice("value_kind", VALUE_KINDS),
                unit=rec["unit"],
                manufacturer_limit=rec["manufacturer_limit"],
                input_low=low,
                input_high=high,
                steps=steps,
                step_labels=labels,
                outputs=outputs,
                notes=rec.get("notes", ""),
                line=line,
            )
        )
    return out


def check_fmeca(modes: list[FailureMode], parameter_names, channel_names, source="") -> None:
    """Check that every row's parameter is a model parameter and every output a recordings
    channel (``Pmax_cyl`` stands for ``Pmax_cyl1`` ...); raises :class:`FmecaError`."""
    params = set(parameter_names)
    channels = set(channel_names)
    for m in modes:
        name = m.parameter_for(1) if m.location == "cylinder" else m.parameter
        if name not in params:
            raise FmecaError(
                f"{source} line {m.line}, column 'parameter': {m.parameter!r} is not a "
                "parameter of the model (list them with `seatwin parameters MODEL`)"
            )
        for o in m.outputs:
            if o not in channels and f"{o}1" not in channels:
                raise FmecaError(
                    f"{source} line {m.line}, column 'outputs': {o!r} is not a recordings "
                    f"channel; channels: {sorted(channels)}"
                )


def ranked(modes: list[FailureMode]) -> list[FailureMode]:
    """Failure modes by descending RPN (ties in file order)."""
    return sorted(modes, key=lambda m: -m.rpn)


def fmeca_table_text(modes: list[FailureMode]) -> str:
    """A plain-text table of the failure modes ranked by RPN."""
    head = f"{'rank':>4} {'id':24s} {'component':24s} {'O':>2} {'S':>2} {'D':>2} {'RPN':>4} "
    head += f"{'O/S/D':9s} {'parameter':22s} steps"
    lines = [head, "-" * len(head)]
    for k, m in enumerate(ranked(modes), start=1):
        steps = ", ".join(f"{s:g}" for s in m.steps)
        kind = {"absolute": m.unit, "factor": "x file", "offset": f"+{m.unit}"}[m.value_kind]
        lines.append(
            f"{k:>4} {m.id:24s} {m.component[:24]:24s} {m.O:>2} {m.S:>2} {m.D:>2} {m.rpn:>4} "
            f"{m.osd_status:9s} {m.parameter:22s} {steps} [{kind}]"
        )
    return "\n".join(lines)
