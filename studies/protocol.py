"""The batch runner's contract: the evaluator protocol every model factory returns, the kinds
and statuses of an evaluation, the array-valued outputs an evaluator may declare, the study
file formats and the runner's errors.

An output is a scalar (one float per point) unless the evaluator lists it in
``output_shapes``: then every point's cell holds an array of that shape, e.g. one value per
cylinder, ``{"Pmax_cyl": (8,)}``.  A ``None`` first dimension is a length that may change from
point to point (a time series): ``{"y": (None,), "t": (None,)}``.  ``output_axes`` names the
output holding the samples' coordinates, ``{"y": "t"}``: ``y``'s cells are the series, ``t``'s
its time vector, of the same length at every point.  :func:`array_outputs` reads and checks
these declarations.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import pandas as pd
from seatwin.assembly.evaluation import StudyError

__all__ = [
    "CHUNK_META_KEY",
    "ArrayOutput",
    "Evaluator",
    "EvaluatorContractError",
    "FORMAT",
    "FORMATS",
    "FORMAT_ARRAYS",
    "KINDS",
    "META_KEY",
    "RUN_FILE",
    "RunMismatchError",
    "STATUSES",
    "array_outputs",
]


#: Kinds of evaluation the runner passes to :meth:`Evaluator.evaluate_chunk`.
KINDS = ("steady", "transient", "sensitivity")
#: Allowed values of the per-point ``status`` column.
STATUSES = ("converged", "failed", "stopped")

#: format of a study whose outputs are all scalars (one float64 column per output)
FORMAT = "seatwin.study/1"
#: format of a study with array-valued outputs: ``list<double>`` columns and the ``arrays``
#: entry of the metadata (see :func:`~seatwin.studies.load_study`)
FORMAT_ARRAYS = "seatwin.study/2"
#: the formats :func:`~seatwin.studies.load_study` reads
FORMATS = (FORMAT, FORMAT_ARRAYS)
META_KEY = b"seatwin.study"
CHUNK_META_KEY = b"seatwin.study.chunk"
RUN_FILE = "run.json"


# --------------------------------------------------------------------------------------------
# Errors
# --------------------------------------------------------------------------------------------


# StudyError and ModelSpec are defined with the evaluation contract (seatwin.assembly.evaluation)
# so that models can describe themselves for batch runs; they are part of this module's API.


class RunMismatchError(StudyError):
    """The output path holds a run made with a different model, design or settings."""


class EvaluatorContractError(RuntimeError):
    """An evaluator returned something that does not follow the :class:`Evaluator` protocol."""


# --------------------------------------------------------------------------------------------
# Model spec and evaluator protocol
# --------------------------------------------------------------------------------------------


@runtime_checkable
class Evaluator(Protocol):
    """What a :class:`ModelSpec` factory returns.

    Required attributes: ``input_names`` (the design columns it accepts: parameters by dotted
    name, operating conditions) and ``output_names``.  Optional attributes, used when present:
    ``required_inputs`` (columns a design must have), ``kinds`` (supported kinds, subset of
    :data:`KINDS`), ``model_hash`` (a string identifying the built model, recorded in the
    metadata and checked to be the same on every worker), ``text_inputs`` (the inputs that may
    hold text; when given, every other input must be a number) and ``input_bounds``
    (``{input: (lower, upper)}``, admissible closed ranges in the input's unit, ``None`` for an
    open side). The runner checks the design against them before any point is evaluated.

    Array-valued outputs (optional attributes, see :func:`array_outputs`):

    ``output_shapes``
        ``{output: shape}``; the output's cell at every point is an array of ``shape`` (a tuple
        of positive integers, e.g. ``(8,)`` for one value per cylinder).  ``None`` as the first
        dimension is a length that may differ between points (a time series, ``(None,)``, or
        ``(None, 8)`` for eight values per sample).  Outputs not listed are scalars.
    ``output_axes``
        ``{output: axis output}``: the samples of ``output`` (first dimension) are at the
        coordinates held by the one-dimensional array output ``axis output`` (typically the time
        vector ``"t"``), which has the same length at every point.  Asking for an output without
        its axis is an error.
    ``default_outputs``
        The outputs computed when the caller names none (default: every ``output_names``).
    """

    input_names: list[str]
    output_names: list[str]

    def evaluate_chunk(
        self, inputs: pd.DataFrame, kind: str, outputs: list[str], seeds: np.ndarray
    ) -> pd.DataFrame:
        """Evaluate the rows of ``inputs`` in order (warm starts allowed within the chunk).

        Parameters
        ----------
        inputs:
            One row per point, index = point ids, columns = design columns.
        kind:
            One of :data:`KINDS`.
        outputs:
            Names of the outputs to return.
        seeds:
            One ``uint64`` seed per row, for any randomness of the point.

        Returns
        -------
        pandas.DataFrame
            Same index as ``inputs``; one column per requested output, ``status`` (one of
            :data:`STATUSES`) and ``message`` (``""`` when converged).  A failing point must not
            raise: it is reported in ``status``/``message``.  A scalar output's column holds
            numbers; an array output's column holds one array (numpy array or nested lists) per
            row, of the declared shape, with finite or NaN values.  A point that did not
            converge may give ``None`` (or NaN) for an array output: the runner stores an
            all-NaN array of the declared shape, or no value (``None``) for an output whose
            length varies.
        """
        ...


# --------------------------------------------------------------------------------------------
# Array-valued outputs
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ArrayOutput:
    """How an array-valued output is declared: its ``shape`` (``None`` first for a length that
    varies per point) and the ``axis`` output holding its samples' coordinates (or ``None``)."""

    shape: tuple[int | None, ...]
    axis: str | None = None

    @property
    def fixed(self) -> bool:
        """Whether every point's array has the same shape (no ``None`` dimension)."""
        return self.shape[0] is not None

    @property
    def size(self) -> int | None:
        """Number of values of a fixed-shape array (``None`` when the length varies)."""
        return int(np.prod(self.shape)) if self.fixed else None

    def text(self) -> str:
        """The shape as written in messages: ``(8,)``, ``(n,)`` (``n`` varies per point)."""
        dims = ["n" if d is None else str(d) for d in self.shape]
        return "(" + ", ".join(dims) + ("," if len(dims) == 1 else "") + ")"

    def to_json(self) -> dict:
        """``{"shape": [...], "axis": name}`` (``axis`` only when there is one), as stored in
        the study metadata."""
        out: dict = {"shape": list(self.shape)}
        if self.axis is not None:
            out["axis"] = self.axis
        return out

    @classmethod
    def from_json(cls, d: Mapping) -> ArrayOutput:
        """The inverse of :meth:`to_json`."""
        shape = tuple(None if v is None else int(v) for v in d["shape"])
        return cls(shape, d.get("axis"))


def array_outputs(ev, outputs=None) -> dict[str, ArrayOutput]:
    """The array-valued outputs an evaluator declares (``output_shapes``, ``output_axes``).

    Parameters
    ----------
    ev:
        The evaluator.
    outputs:
        When given, only these outputs are returned (the others are still checked).

    Returns
    -------
    dict
        ``{output: ArrayOutput}``; outputs not in it are scalars.

    Raises
    ------
    EvaluatorContractError
        A declaration that is not a mapping, names an output the evaluator does not have, or
        gives an invalid shape or axis.
    """
    shapes = getattr(ev, "output_shapes", None) or {}
    axes = getattr(ev, "output_axes", None) or {}
    names = set(getattr(ev, "output_names", ()) or ())
    for attr, value in (("output_shapes", shapes), ("output_axes", axes)):
        if not isinstance(value, Mapping):
            raise EvaluatorContractError(
                f"{attr} must be a mapping {{output: ...}}, got {type(value).__name__}"
            )
        unknown = [k for k in value if k not in names]
        if unknown:
            raise EvaluatorContractError(f"{attr} names {unknown}, which are not output_names")
    decl: dict[str, tuple] = {}
    for name, shape in shapes.items():
        if isinstance(shape, int | np.integer):
            shape = (shape,)
        ok = isinstance(shape, tuple | list) and len(shape) > 0
        if ok:
            shape = tuple(shape)
            first, rest = shape[0], shape[1:]
            ok = all(_positive_int(d) for d in rest) and (first is None or _positive_int(first))
        if not ok:
            raise EvaluatorContractError(
                f"output_shapes[{name!r}] = {shape!r}: a shape is a non-empty tuple of positive "
                "integers, with None as the first dimension for a length that varies per point"
            )
        decl[name] = tuple(None if d is None else int(d) for d in shape)
    result = {}
    for name, shape in decl.items():
        axis = axes.get(name)
        if axis is not None:
            ax = decl.get(axis)
            if ax is None or len(ax) != 1 or axis == name or axis in axes:
                raise EvaluatorContractError(
                    f"output_axes[{name!r}] = {axis!r}: an axis is a one-dimensional array "
                    "output (in output_shapes) without an axis of its own"
                )
            if ax[0] != shape[0]:
                raise EvaluatorContractError(
                    f"output_axes[{name!r}] = {axis!r}: {name!r} has shape {shape!r}, its axis "
                    f"{ax!r}; their first dimensions must be the same"
                )
        result[name] = ArrayOutput(shape, axis)
    missing = [k for k in axes if k not in decl]
    if missing:
        raise EvaluatorContractError(
            f"output_axes names {missing}, which have no shape in output_shapes"
        )
    if outputs is not None:
        result = {o: result[o] for o in outputs if o in result}
    return result


def _positive_int(d) -> bool:
    return isinstance(d, int | np.integer) and not isinstance(d, bool) and d >= 1
