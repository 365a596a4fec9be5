"""Scenario design and dataset generation: the FMECA anomaly table, the DG1-DG3 designs and
labelled datasets in the recordings format (:mod:`seatwin.models.recordings`); see
``docs/scenarios.md``.

- :func:`load_fmeca` (:mod:`.fmeca`): an engine's anomaly summary table, RPN = O S D;
- :func:`build_design` (:mod:`.design`): the DG1-DG3 design tables and their composition;
- :func:`generate_dataset` (:mod:`.dataset`): design, evaluate (batch runner) and write;
- :func:`read_dataset`: a generated dataset as validated recordings with its labels.
"""

from .dataset import generate_dataset, measure, read_dataset
from .design import CASES, build_design, composition
from .fmeca import FailureMode, FmecaError, load_fmeca, ranked

__all__ = [
    "CASES",
    "FailureMode",
    "FmecaError",
    "build_design",
    "composition",
    "generate_dataset",
    "load_fmeca",
    "measure",
    "ranked",
    "read_dataset",
]
