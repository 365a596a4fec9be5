"""Batch studies: one model evaluated over a design table, in parallel (Dask) and resumable
(finished chunks kept on disk), results in one Parquet file. The runner is
:func:`run_study`; the model side is the :class:`Evaluator` protocol. See :mod:`.runner`.
"""

from .runner import (
    KINDS,
    STATUSES,
    DesignError,
    Evaluator,
    EvaluatorContractError,
    ModelSpec,
    RunMismatchError,
    StudyError,
    as_spec,
    continuation_order,
    cross_design,
    default_chunk_size,
    full_factorial,
    get_evaluator,
    lhs_design,
    load_study,
    local_cluster,
    point_seeds,
    read_design_csv,
    run_study,
    sobol_design,
    validate_design,
)

__all__ = [
    "as_spec",
    "KINDS",
    "STATUSES",
    "DesignError",
    "Evaluator",
    "EvaluatorContractError",
    "ModelSpec",
    "RunMismatchError",
    "StudyError",
    "continuation_order",
    "cross_design",
    "default_chunk_size",
    "full_factorial",
    "get_evaluator",
    "lhs_design",
    "load_study",
    "point_seeds",
    "read_design_csv",
    "run_study",
    "sobol_design",
    "validate_design",
    "local_cluster",
]
