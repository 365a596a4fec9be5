"""Discrepancy discovery: locate a mismatch between a model and recordings, name the missing
physics from a typed hypothesis library, insert it by graph editing, refit, show the fit improve.

Entry points: :func:`discover` (the chain, :mod:`seatwin.discovery.pipeline`),
:func:`read_setup` (a model's discovery set-up), :func:`library` (the hypotheses),
:func:`make_recordings` (synthetic recordings with a concealed effect). See docs/discovery.md.
"""

from .hypotheses import Hypothesis, apply, library, modify_parameter
from .pipeline import discover, save, split_holdout
from .setup import DiscoverySetup, SetupError, read_setup, setup_for
from .synthetic import grid, make_recordings

__all__ = [
    "DiscoverySetup",
    "Hypothesis",
    "SetupError",
    "apply",
    "discover",
    "grid",
    "library",
    "make_recordings",
    "modify_parameter",
    "read_setup",
    "save",
    "setup_for",
    "split_holdout",
]
