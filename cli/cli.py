"""The ``seatwin`` command line: the command table and the entry point.

Every command lives in a module ``cli/<area>_commands.py`` (package ``seatwin``) with a
function ``register(subparsers)`` that adds its sub-commands to ``argparse`` and sets each
one's ``func`` (called with the parsed arguments, returns the exit code). The command table
:data:`COMMAND_MODULES` lists those modules, one line each; ``docs/architecture.md`` says how to
add one and ``docs/cli.md`` describes every command.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import traceback

from ._common import (
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_NOT_CONVERGED,
    EXIT_OK,
)

#: The command modules, one line each, in the order of ``seatwin --help``. A new command module
#: adds its line under the comment of its area (an own line each, so branches merge cleanly).
COMMAND_MODULES = (
    "seatwin.model_commands",  # demo, conformance, models, parameters, describe, steady, simulate
    "seatwin.engine_commands",  # calibrate, validate
    "seatwin.study_commands",  # study
    "seatwin.trust_commands",  # trust, trust-compare
    # scenarios: dataset, fmeca
    "seatwin.dataset_commands",  # fmeca, dataset
    # diagnosis: diagnose
    "seatwin.diagnose_commands",
    # discovery: discover
    "seatwin.discover_commands",  # discover
)


class Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (the option and what is wrong, and
    where the options are listed) with exit status 2, as every other bad input."""

    def error(self, message: str):
        print(
            f"{self.prog}: error: {message} (`{self.prog} --help` lists the options)",
            file=sys.stderr,
        )
        raise SystemExit(EXIT_BAD_INPUT)


def build_parser() -> argparse.ArgumentParser:
    """The ``seatwin`` argument parser with every command of :data:`COMMAND_MODULES`."""
    parser = Parser(
        prog="seatwin",
        description="equation-based modelling of marine machinery, with trust assurance",
    )
    parser.add_argument("--version", action="version", version="seatwin 0.1.0")
    parser.add_argument(
        "--debug", action="store_true", help="show the traceback of an error (or SEATWIN_DEBUG=1)"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ImportError as exc:  # a missing dependency: the other commands still work
            print(
                f"seatwin: the commands of {name} are not available: {exc} (pip install -e . "
                "installs the dependencies)",
                file=sys.stderr,
            )
            continue
        module.register(sub)
    return parser


#: at most this many lines of an error message are printed (the rest with --debug)
MAX_LINES = 6


#: the seatwin errors that mean the input is wrong: (module, class name)
BAD_INPUT_ERRORS = (
    ("seatwin.assembly.errors", "ModelDefinitionError"),  # also AssemblyError, ParameterError
    ("seatwin.assembly.evaluation", "StudyError"),  # also DesignError, RunMismatchError
    ("seatwin.calibration", "CalibrationError"),
    ("seatwin.components.turbomachinery.maps", "MapFormatError"),
    ("seatwin.models.parameters", "ParameterFileError"),
    ("seatwin.models.recordings", "RecordingsError"),
    ("seatwin.trust.compare", "AssessmentFileError"),
    ("seatwin.trust.spec", "SpecError"),
)


def _bad_input_types() -> tuple[type[BaseException], ...]:
    """The classes of :data:`BAD_INPUT_ERRORS` (imported when an error occurs; a module that
    cannot be imported is skipped), and ValueError: the library's own checks raise ValueError
    subclasses naming the culprit."""
    found: list[type[BaseException]] = []
    for module, name in BAD_INPUT_ERRORS:
        try:
            found.append(getattr(importlib.import_module(module), name))
        except (ImportError, AttributeError):
            continue
    return (*found, ValueError)


def _short(text: str) -> str:
    lines = [ln for ln in str(text).strip().splitlines() if ln.strip()] or [""]
    if len(lines) > MAX_LINES:
        more = len(lines) - MAX_LINES + 1
        lines = [*lines[: MAX_LINES - 1], f"  ... and {more} more line(s) (--debug shows all)"]
    return "\n".join(lines)


def explain(exc: BaseException) -> tuple[int, str]:
    """Exit code and message of an error escaping a command (see the EXIT_* codes)."""
    from seatwin.assembly.errors import SolverError

    if isinstance(exc, SolverError):
        return EXIT_NOT_CONVERGED, f"did not converge: {_short(exc)}"
    if isinstance(exc, OSError) and exc.filename is not None:
        what = exc.strerror or type(exc).__name__
        target = exc.filename if exc.filename2 is None else f"{exc.filename} -> {exc.filename2}"
        return EXIT_BAD_INPUT, f"error: {target}: {what}"
    if isinstance(exc, KeyError) and not isinstance(exc, _bad_input_types()):
        return EXIT_FAILED, (
            f"internal error: KeyError {exc} (run with --debug or SEATWIN_DEBUG=1 for the "
            "traceback, and report it)"
        )
    if isinstance(exc, _bad_input_types()):
        return EXIT_BAD_INPUT, f"error: {_short(exc)}"
    return EXIT_FAILED, (
        f"internal error: {type(exc).__name__}: {_short(exc)} (run with --debug or "
        "SEATWIN_DEBUG=1 for the traceback, and report it)"
    )


def debug_requested(argv: list[str]) -> bool:
    """``--debug`` anywhere on the command line, or ``SEATWIN_DEBUG`` set to a true value."""
    env = os.environ.get("SEATWIN_DEBUG", "").strip().lower()
    return "--debug" in argv or env not in ("", "0", "false", "no", "off")


def main(argv: list[str] | None = None) -> int:
    """Run ``seatwin`` with ``argv`` (default: the process arguments); returns the exit code.

    Every error of a command becomes a message of a few lines on stderr and an exit code
    (:data:`EXIT_BAD_INPUT`, :data:`EXIT_NOT_CONVERGED`, ...); ``--debug`` (anywhere on the
    line) or ``SEATWIN_DEBUG=1`` shows the traceback instead.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = debug_requested(argv)
    argv = [a for a in argv if a != "--debug"]
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version (0) or a usage error (2, already printed)
        return int(exc.code or 0) if not isinstance(exc.code, str) else EXIT_BAD_INPUT
    if args.command is None:
        parser.print_help()
        return EXIT_OK
    name = f"seatwin {args.command}"
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        if debug:
            raise
        print(f"{name}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except SystemExit as exc:  # a command's own usage message, or argparse's
        if exc.code is None or isinstance(exc.code, int):
            return int(exc.code or 0)
        print(f"{name}: error: {_short(exc.code)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Exception as exc:
        if debug:
            traceback.print_exc()
        code, text = explain(exc)
        print(f"{name}: {text}", file=sys.stderr)
        return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
