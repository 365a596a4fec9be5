"""Study specification: what to vary, what to compare against, what counts as passing.

A study file is TOML, read with the standard library's ``tomllib``: loading parses data only and
never imports or executes anything (the ``[model]`` table names a model and is resolved by the
driver; a factory seatwin does not ship is refused here, before anything could import it).
:func:`load_spec` / :func:`parse_spec` return a :class:`StudySpec` or raise :class:`SpecError`,
which lists every problem with its key, its line in the file and what was expected.

Schema (``seatwin.trust.study/1``)
----------------------------------
Every key, its type, default and meaning is in :data:`FIELDS`, from which the parser takes
its allowed keys and ``docs/trust_study.md`` is generated (:func:`study_reference`).  A file
may ``extend`` another and change a few keys (:func:`load_spec`).  The ``[model]`` table
names a model, never code to import (:mod:`seatwin.trust.models`); it is checked as text here
and resolved by the driver.

Modules
-------
This module gives the study specification under one name; its parts are, from the bottom up:

:mod:`seatwin.trust.spec_schema`
    :data:`FIELDS` and the enumerated choices; :func:`study_reference`.
:mod:`seatwin.trust.spec_toml`
    Reading the TOML and its ``extend`` chain; :class:`SpecIssue`, :class:`SpecError` and the
    line numbers of keys.
:mod:`seatwin.trust.spec_types`
    The specification objects (:class:`StudySpec`, :class:`InputSpec`, :class:`CaseSpec`, ...)
    and the expansion of a case into its design table (:meth:`StudySpec.case_design`).
:mod:`seatwin.trust.spec_parse`
    :func:`load_spec`, :func:`parse_spec`: every section checked into the objects.
"""

from __future__ import annotations

# the names outside __all__ (FIELDS, study_reference, ...) are re-exported as `X as X`
from .spec_parse import load_spec, parse_spec
from .spec_schema import CASE_KINDS as CASE_KINDS
from .spec_schema import DEFAULT_DESIGN as DEFAULT_DESIGN
from .spec_schema import DESIGNS as DESIGNS
from .spec_schema import DISTRIBUTIONS as DISTRIBUTIONS
from .spec_schema import FIELDS as FIELDS
from .spec_schema import INPUT_KINDS as INPUT_KINDS
from .spec_schema import SCHEMA
from .spec_schema import SCOPES as SCOPES
from .spec_schema import Field as Field
from .spec_schema import study_reference as study_reference
from .spec_toml import SpecError, SpecIssue
from .spec_types import (
    Acceptance,
    CaseSpec,
    ConservationSpec,
    InputSpec,
    NumericalSpec,
    OutputSpec,
    ReferenceRow,
    StudySpec,
)

__all__ = [
    "SCHEMA",
    "Acceptance",
    "CaseSpec",
    "InputSpec",
    "OutputSpec",
    "ConservationSpec",
    "NumericalSpec",
    "ReferenceRow",
    "SpecError",
    "SpecIssue",
    "StudySpec",
    "load_spec",
    "parse_spec",
]
