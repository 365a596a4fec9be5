"""Argument helpers shared by the command modules of ``seatwin`` (`cli/*_commands.py`)."""

from __future__ import annotations

#: exit codes of every command (docs/cli.md)
EXIT_OK = 0
#: the command ran and its check failed (conformance, trust-compare --fail-on-regression), or
#: an unexpected internal error (a bug: the message says how to see the traceback)
EXIT_FAILED = 1
#: usage or bad input: unknown model or parameter, malformed file, value out of range, ...
EXIT_BAD_INPUT = 2
#: a solve did not converge (steady state, transient, calibration)
EXIT_NOT_CONVERGED = 3
#: a study or batch finished with some points failed (the converged rows are kept)
EXIT_PARTIAL = 4
#: interrupted (Ctrl-C); finished work is kept where the command says
EXIT_INTERRUPTED = 130


def parse_sets(items: list[str] | None) -> dict[str, float]:
    """``["NAME=VALUE", ...]`` (``--set``) -> ``{NAME: float(VALUE)}``; a malformed item is a
    usage error naming it."""
    out = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"--set expects NAME=VALUE (SI units), got {item!r}")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise SystemExit(f"--set {name}: {value!r} is not a number") from None
    return out


def build_model(name: str):
    """The assembled model of registered model ``name`` (unknown: a usage error listing the
    known models)."""
    from seatwin.models.registry import build

    try:
        return build(name).build()
    except KeyError as err:
        raise SystemExit(str(err.args[0])) from None
