"""Batch studies: one model evaluated over a design table, in parallel (Dask) and resumable
(finished chunks kept on disk), results in one Parquet file.

Modules: :mod:`.runner` (:func:`run_study`), :mod:`.design` (designs, their reading and
checks, seeds and continuation order), :mod:`.protocol` (the :class:`Evaluator` protocol,
kinds, statuses, errors), :mod:`.workers` (what runs in each worker), :mod:`.executors` (in
process, local Dask cluster, running scheduler), :mod:`.storage` (chunk files and
:func:`load_study`) and :mod:`.testing` (an analytic model). Import from the package.
"""

from seatwin.assembly.evaluation import ModelSpec, StudyError

from .design import (
    DesignError,
    continuation_order,
    cross_design,
    full_factorial,
    lhs_design,
    point_seeds,
    read_design_csv,
    sobol_design,
    validate_design,
)
from .executors import local_cluster
from .protocol import KINDS, STATUSES, Evaluator, EvaluatorContractError, RunMismatchError
from .runner import default_chunk_size, run_study
from .storage import load_study
from .workers import as_spec, get_evaluator

__all__ = [
    "KINDS",
    "STATUSES",
    "DesignError",
    "Evaluator",
    "EvaluatorContractError",
    "ModelSpec",
    "RunMismatchError",
    "StudyError",
    "as_spec",
    "continuation_order",
    "cross_design",
    "default_chunk_size",
    "full_factorial",
    "get_evaluator",
    "lhs_design",
    "load_study",
    "local_cluster",
    "point_seeds",
    "read_design_csv",
    "run_study",
    "sobol_design",
    "validate_design",
]
