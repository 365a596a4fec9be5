"""Errors raised by assembly and solvers. Each names the component, port, variable or equation."""

from __future__ import annotations

# defined with the components (which declare and connect them), raised here too
from seatwin.components.errors import AssemblyError, ConnectionError_, ModelDefinitionError

__all__ = [
    "AssemblyError",
    "ConnectionError_",
    "ConvergenceError",
    "InitializationError",
    "ModelDefinitionError",
    "ParameterError",
    "SolverError",
    "StructuralError",
]


class StructuralError(AssemblyError):
    """The equations are structurally singular, over- or under-determined, or of high index."""


class ParameterError(ModelDefinitionError, KeyError):
    """Unknown parameter name, or a value outside its bounds."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class SolverError(RuntimeError):
    """A solve failed. ``partial`` holds what was computed before the failure (or None)."""

    def __init__(self, message: str, partial=None):
        super().__init__(message)
        self.partial = partial


class InitializationError(SolverError):
    """No consistent initial state could be found."""


class ConvergenceError(SolverError):
    """A Newton solve (steady state, initialisation, periodic state) did not converge."""
