"""Errors of model definition: a component or system declared or connected wrongly.

Each message names the component, port, parameter or equation at fault. The assembly layer's
errors (:mod:`seatwin.assembly.errors`) extend these; they are defined here so that the
component library (which declares and connects components) needs nothing from the layers above.
"""

from __future__ import annotations


class ModelDefinitionError(ValueError):
    """A component or system is declared wrongly (bad name, duplicate, bad bounds...)."""


class AssemblyError(ModelDefinitionError):
    """A system cannot be assembled. ``problems`` lists every issue found, one line each."""

    def __init__(self, title: str, problems: list[str]):
        self.problems = list(problems)
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"{title}:\n{lines}")


class ConnectionError_(AssemblyError):
    """Incompatible or malformed connections (also raised by ``connect``)."""
