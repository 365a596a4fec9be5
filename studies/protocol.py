"""The batch runner's contract: the evaluator protocol every model factory returns, the kinds
and statuses of an evaluation, the study file format and the runner's errors.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
import pandas as pd
from seatwin.assembly.evaluation import StudyError

__all__ = [
    "CHUNK_META_KEY",
    "Evaluator",
    "EvaluatorContractError",
    "FORMAT",
    "KINDS",
    "META_KEY",
    "RUN_FILE",
    "RunMismatchError",
    "STATUSES",
]


#: Kinds of evaluation the runner passes to :meth:`Evaluator.evaluate_chunk`.
KINDS = ("steady", "transient", "sensitivity")
#: Allowed values of the per-point ``status`` column.
STATUSES = ("converged", "failed", "stopped")

FORMAT = "seatwin.study/1"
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
            raise: it is reported in ``status``/``message``.
        """
        ...
