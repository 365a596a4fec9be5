"""Batch studies: one model evaluated over a design table, in parallel (Dask) and resumable
(finished chunks kept on disk), results in one Parquet file.

Outputs are numbers, or arrays when the evaluator declares them (``output_shapes``: one value
per cylinder, or a time series with its time vector named in ``output_axes``); an array output
is a ``list<double>`` column of the result file, read back as one numpy array per point
(:func:`load_study`; :func:`stack_output` for one ``(n_points, *shape)`` array).

Modules: :mod:`.runner` (:func:`run_study`), :mod:`.design` (designs, their reading and
checks, seeds and continuation order), :mod:`.protocol` (the :class:`Evaluator` protocol,
array outputs, kinds, statuses, errors), :mod:`.workers` (what runs in each worker),
:mod:`.executors` (in process, local Dask cluster, running scheduler), :mod:`.storage` (chunk
files, :func:`load_study`, :func:`stack_output`) and :mod:`.testing` (analytic models, scalar
and array-valued). Import from the package.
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
from .protocol import (
    KINDS,
    STATUSES,
    ArrayOutput,
    Evaluator,
    EvaluatorContractError,
    RunMismatchError,
    array_outputs,
)
from .runner import default_chunk_size, run_study
from .storage import load_study, stack_output
from .workers import as_spec, get_evaluator

__all__ = [
    "KINDS",
    "STATUSES",
    "ArrayOutput",
    "DesignError",
    "Evaluator",
    "EvaluatorContractError",
    "ModelSpec",
    "RunMismatchError",
    "StudyError",
    "array_outputs",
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
    "stack_output",
    "validate_design",
]
