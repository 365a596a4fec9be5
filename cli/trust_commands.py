"""``seatwin trust``: assess a model's trustworthiness from a study file; ``seatwin trust init``.

::

    seatwin trust [MODEL] [--study FILE] [--model pkg.mod:build] [--set NAME=VALUE ...]
                  [--json] [--report DIR] [--workers N] [--out DIR] [--reference FILE.csv]
                  [--overwrite] [--no-progress]
    seatwin trust init MODEL --out study.toml        (or: init --model pkg.mod:build ...)

The model is, in this order: ``--model pkg.mod:build`` (an explicit import of code the user
typed: a builder returning a System or a built model, or an evaluator factory; the study's
``[model] kwargs`` go to it), ``MODEL`` (a name of the model registry
:data:`seatwin.models.registry.MODELS` or of an installed ``seatwin.models`` entry point; a
registered model with a study file is assessed with it unless ``--study`` is given), or the
study file's ``[model]`` table (``seatwin trust --study FILE``), whose name and keyword
arguments are honoured. A study file never imports code (``seatwin.trust.models``).
``--set NAME=VALUE`` (SI units) sets a study input's nominal (by its study or model name) or
holds another model parameter at every point. The assessment is
:func:`seatwin.trust.assess.assess`; step results go to ``--out`` (default
``out/trust/<MODEL or study>``), so an interrupted run started again resumes. ``--reference
FILE.csv`` replaces the study's reference data (columns ``output, condition, value, status``
and optionally ``u_meas, source``; docs/trust_study.md). ``--json`` prints the summary
(:meth:`~seatwin.trust.assess.TrustAssessment.to_json_dict`) on stdout, otherwise the trust
table is printed; progress and errors go to stderr. Exit code 0 when the assessment ran
(whatever the verdict), 2 on an error (unknown model, malformed study file, model failure),
130 when interrupted.

``seatwin trust init MODEL --out study.toml`` writes a complete, commented study skeleton from
the model's parameters and outputs (:func:`seatwin.trust.skeleton.study_skeleton`).

``seatwin trust-compare OLD.json NEW.json``: non-regression between two saved assessments
(``trust.json`` of ``--report`` or the ``--json`` output)::

    seatwin trust-compare OLD.json NEW.json [--change auto|extension|modification|addition]
                          [--json] [--all] [--any-study] [--fail-on-regression]

prints what changed in every check and the verdict of the paper's non-regression rule
(:func:`seatwin.trust.compare.non_regression`); ``--json`` prints
:meth:`~seatwin.trust.compare.NonRegression.to_json_dict` (schema
``seatwin.trust.compare/1``).  Exit code 0 when the comparison ran (whatever the verdict; 1
with ``--fail-on-regression`` when it is "fail"), 2 on an error (a malformed or mismatched
file: the message names the file and the field).

Wiring into ``seatwin``: :func:`register` (the line ``"seatwin.trust_commands"`` of
``seatwin.cli.COMMAND_MODULES``) adds both commands; their ``func`` defaults are
:func:`cmd_trust` and :func:`cmd_trust_compare`.
"""

from __future__ import annotations

import argparse
import difflib
import json
import os
import re
import sys
from collections.abc import Mapping
from pathlib import Path

from seatwin.models import registry as model_registry
from seatwin.studies import ModelSpec, StudyError
from seatwin.trust.compare import AssessmentFileError, compare_files
from seatwin.trust.spec import SpecError

from ._common import EXIT_BAD_INPUT, EXIT_FAILED, parse_sets

__all__ = [
    "TRUST_MODELS",
    "add_trust_compare_parser",
    "add_trust_parser",
    "cmd_trust",
    "cmd_trust_compare",
    "cmd_trust_init",
    "main",
    "register",
    "register_trust_model",
    "resolve_trust_model",
]

#: Folder of the built-in models and their study files.
MODELS_DIR = model_registry.HERE


class _TrustModels(Mapping):
    """model name -> (model to evaluate, default study file): the registered models with a
    study file (a view of :data:`seatwin.models.registry.MODELS`)."""

    def _table(self) -> dict[str, tuple[ModelSpec, Path]]:
        return {n: (e.trust_spec(), e.study) for n, e in model_registry.MODELS.items() if e.study}

    def __getitem__(self, name: str) -> tuple[ModelSpec, Path]:
        return self._table()[name]

    def __iter__(self):
        return iter(self._table())

    def __len__(self) -> int:
        return len(self._table())


#: model name -> (model to evaluate, default study file or folder); see register_trust_model.
TRUST_MODELS: Mapping[str, tuple[ModelSpec, Path]] = _TrustModels()


def register_trust_model(
    name: str, model: ModelSpec | str, study: str | os.PathLike, *, replace: bool = True
) -> None:
    """Make ``seatwin trust NAME`` assess ``model`` with the default study file ``study`` (an
    entry of the model registry without a system builder).

    Parameters
    ----------
    name:
        Command-line name.
    model:
        :class:`ModelSpec` (or ``"package.module:callable"``) building the model's evaluator.
    study:
        Study TOML file, or a folder holding ``trust.toml``.
    replace:
        Replace an existing entry (else ``ValueError``).
    """
    spec = model if isinstance(model, ModelSpec) else ModelSpec(str(model), {})
    entry = model_registry.ModelEntry(
        name,
        "",
        None,
        evaluator=(spec.factory, dict(spec.kwargs)),
        study=Path(study),
    )
    model_registry.register(entry, replace=replace)


def _study_file(path: Path) -> Path:
    return path / "trust.toml" if path.is_dir() else path


def resolve_trust_model(
    name: str, registry: Mapping[str, tuple[ModelSpec | str, str | os.PathLike]] | None = None
) -> tuple[ModelSpec, Path | None]:
    """``(model, default study file or None)`` of a command-line model name.

    Looked up in ``registry`` (default :data:`TRUST_MODELS`), then in the model registry
    :data:`seatwin.models.registry.MODELS` (no default study), then taken as a factory
    ``"package.module:callable"``.

    Raises
    ------
    LookupError
        Unknown name; the message lists the known models.
    """
    reg = TRUST_MODELS if registry is None else registry
    if name in reg:
        model, study = reg[name]
        spec = model if isinstance(model, ModelSpec) else ModelSpec(str(model), {})
        return spec, _study_file(Path(study))
    other = model_registry.MODELS
    if name in other:
        return model_registry.model_spec(name), None
    if ":" in name:
        return ModelSpec(name, {}), None
    known = sorted(reg)
    plain = sorted(set(other) - set(reg))
    close = difflib.get_close_matches(name, [*known, *plain], n=3)
    msg = f"unknown model {name!r}; models with a study file: {', '.join(known) or '(none)'}"
    if plain:
        msg += f"; other models (give --study FILE): {', '.join(plain)}"
    if close:
        msg += f" (did you mean {', '.join(close)}?)"
    raise LookupError(msg + "; or give a factory 'package.module:callable'")


def add_trust_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``trust`` and ``trust-compare`` sub-commands to an ``argparse`` sub-parsers object.

    Returns the ``trust`` sub-parser; its ``func`` default is :func:`cmd_trust`
    (``args.func(args)`` returns the exit code); ``trust-compare`` is added by
    :func:`add_trust_compare_parser`.
    """
    p = subparsers.add_parser(
        "trust",
        help="assess a model's trustworthiness (validation, verification, robustness)",
        description=(
            "Run the trust assessment of MODEL from a study file: validation against the "
            "reference data, verification of the trade-offs (LHS, Spearman with bootstrap CIs), "
            "robustness (Monte Carlo uncertainty ratios) and the trust table. Step results are "
            "kept in --out; running the same command again resumes."
        ),
    )
    p.add_argument(
        "model",
        metavar="MODEL",
        nargs="*",
        help="a registered model or installed 'seatwin.models' entry point (default: the "
        f"study's [model]); with a study file of its own: {', '.join(sorted(TRUST_MODELS))}. "
        "'init MODEL' writes a study skeleton to --out",
    )
    p.add_argument(
        "--model",
        dest="factory",
        metavar="PKG.MOD:BUILD",
        help="IMPORTS AND RUNS this Python callable: a builder returning a System or a built "
        "model, or an evaluator factory (the study's [model] kwargs are its arguments)",
    )
    p.add_argument(
        "--set",
        action="append",
        metavar="NAME=VALUE",
        help="NAME=VALUE (SI units; repeatable): the nominal of a study input (by its study or "
        "model name), or a model parameter held at every point",
    )
    p.add_argument("--study", metavar="FILE", help="study TOML file (default: the model's own)")
    p.add_argument("--json", action="store_true", help="print the JSON summary on stdout")
    p.add_argument("--report", metavar="DIR", help="write report.md/.html with PNG plots here")
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="0: evaluate in this process; N: local Dask cluster of N processes "
        "(default: one per core)",
    )
    p.add_argument(
        "--out",
        metavar="DIR",
        help="step results (default: out/trust/MODEL); with init: the study file to write",
    )
    p.add_argument(
        "--reference",
        metavar="FILE.csv",
        help="reference data replacing the study's own: columns output, condition, value, "
        "status (published|derived|estimated|synthetic), optional u_meas, source "
        "(docs/trust_study.md)",
    )
    p.add_argument(
        "--overwrite", action="store_true", help="recompute steps whose results are stale"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=cmd_trust)
    add_trust_compare_parser(subparsers)
    return p


def register(subparsers) -> None:
    """Add ``trust`` and ``trust-compare`` to the ``seatwin`` sub-parsers ``subparsers``."""
    add_trust_parser(subparsers)


def add_trust_compare_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``trust-compare`` sub-command; its ``func`` default is :func:`cmd_trust_compare`."""
    p = subparsers.add_parser(
        "trust-compare",
        help="non-regression: what changed between two saved trust assessments",
        description=(
            "Compare two assessments of a model (trust.json of `seatwin trust --report` or its "
            "--json output): every trust-table cell, validation row, trade-off direction, "
            "numerical check and uncertainty ratio, with the verdict of the non-regression "
            "rule (an envelope extension of a fully assured version needs no new validation; "
            "a modification or addition of sub-models does)."
        ),
    )
    p.add_argument("old", metavar="OLD.json", help="assessment of the previous version")
    p.add_argument("new", metavar="NEW.json", help="assessment of the changed version")
    p.add_argument(
        "--change",
        choices=["auto", "extension", "modification", "addition"],
        default="auto",
        help="the Phase-2 change: envelope extension (2-A), modification (2-B), addition "
        "(2-C); default auto: the same model is an extension, any model change a modification",
    )
    p.add_argument("--json", action="store_true", help="print the JSON result on stdout")
    p.add_argument("--all", action="store_true", help="list every check, not only the changed")
    p.add_argument(
        "--any-study", action="store_true", help="allow assessments of differently named studies"
    )
    p.add_argument(
        "--fail-on-regression",
        action="store_true",
        help="exit code 1 when the non-regression verdict is fail",
    )
    p.set_defaults(func=cmd_trust_compare)
    return p


def cmd_trust_compare(args: argparse.Namespace) -> int:
    """Run ``seatwin trust-compare``; returns the exit code (see the module docstring)."""
    try:
        res = compare_files(args.old, args.new, args.change, same_study=not args.any_study)
    except (AssessmentFileError, ValueError) as exc:
        return _err(str(exc), "trust-compare")
    if args.json:
        print(json.dumps(res.to_json_dict(), indent=1))
    else:
        print(res.to_markdown(all_checks=args.all))
    return EXIT_FAILED if args.fail_on_regression and res.verdict == "fail" else 0


def _err(text: str, command: str = "trust") -> int:
    print(f"seatwin {command}: error: {text}", file=sys.stderr)
    return EXIT_BAD_INPUT


def _resolve(args, registry) -> tuple[object, Path | None, str]:
    """``(model for assess or None, default study, label)`` of the command line."""
    names = list(args.model or [])
    if len(names) > 1:
        raise LookupError(f"expected one MODEL, got {' '.join(names)}")
    name = names[0] if names else None
    if args.factory:
        if name:
            raise LookupError(f"give MODEL ({name}) or --model {args.factory}, not both")
        if ":" not in args.factory:
            raise LookupError(f"--model expects 'package.module:callable', got {args.factory!r}")
        return args.factory, None, args.factory.partition(":")[0].rsplit(".", 1)[-1]
    if name is None:
        return None, None, ""
    if ":" in name:
        raise LookupError(
            f"{name!r} names Python code; to import and run it say so: --model {name}"
        )
    reg = TRUST_MODELS if registry is None else registry
    if name in reg:
        model, study = reg[name]
        spec = model if isinstance(model, ModelSpec) else ModelSpec(str(model), {})
        return spec, _study_file(Path(study)), name
    from seatwin.trust.models import model_from_name

    try:
        return model_from_name(name), None, name
    except LookupError as exc:
        with_study = ", ".join(sorted(reg)) or "(none)"
        raise LookupError(f"{exc.args[0]}; models with a study file: {with_study}") from None


def cmd_trust(
    args: argparse.Namespace,
    registry: Mapping[str, tuple[ModelSpec | str, str | os.PathLike]] | None = None,
) -> int:
    """Run ``seatwin trust`` (or ``seatwin trust init``); returns the exit code."""
    from seatwin.trust.assess import assess, model_from_spec
    from seatwin.trust.spec import load_spec

    if args.model and args.model[0] == "init":
        return cmd_trust_init(args)
    try:
        model, default_study, label = _resolve(args, registry)
        fixed = parse_sets(args.set)
    except LookupError as exc:
        return _err(str(exc.args[0]))
    study = Path(args.study) if args.study else default_study
    if study is None:
        if model is None:
            return _err("give a study file (--study FILE) or a MODEL that has one")
        return _err(f"model {label!r} has no default study file; give --study FILE")
    label = label or study.stem
    out = Path(args.out) if args.out else Path("out") / "trust" / re.sub(r"[^\w.-]", "_", label)
    if args.workers is not None and args.workers < 0:
        return _err(f"--workers must be >= 0, got {args.workers}")
    try:
        spec = load_spec(study)
        if model is None:
            model = model_from_spec(spec)
            if model is None:
                return _err(
                    f"{study}: the study names no model ([model] name); give MODEL or "
                    "--model pkg.mod:build"
                )
        elif isinstance(model, str):  # --model: an explicit import, with the study's kwargs
            model = ModelSpec(
                "seatwin.trust.models:evaluator_of",
                {"target": model, "kwargs": dict(spec.model.get("kwargs", {}))},
            )
        result = assess(
            spec,
            model,
            out_dir=out,
            workers=args.workers,
            progress=not args.no_progress,
            reference_override=args.reference,
            overwrite=args.overwrite,
            fixed=fixed,
        )
        if args.report:
            files = result.write_report(args.report)
            print(f"seatwin trust: report {files['report.html']}", file=sys.stderr)
    except SpecError as exc:
        return _err(str(exc))
    except (StudyError, OSError, ValueError) as exc:
        return _err(f"{type(exc).__name__}: {exc}")
    except KeyboardInterrupt:
        print(
            f"seatwin trust: interrupted; finished points are kept in {out}, run the same "
            "command to resume",
            file=sys.stderr,
        )
        return 130
    if args.json:
        print(json.dumps(result.to_json_dict(), indent=1))
    else:
        print(result.table.to_markdown())
    return 0


def cmd_trust_init(args: argparse.Namespace) -> int:
    """``seatwin trust init MODEL --out study.toml``: write a study skeleton."""
    from seatwin.trust.skeleton import study_skeleton

    names = list(args.model[1:])
    if args.factory and names:
        return _err("trust init: give MODEL or --model pkg.mod:build, not both")
    if not args.factory and len(names) != 1:
        return _err("trust init: expected one MODEL (or --model pkg.mod:build) and --out FILE")
    if not args.out:
        return _err("trust init: give the study file to write: --out study.toml")
    target = args.factory or names[0]
    if not args.factory and ":" in target:
        return _err(f"trust init: {target!r} names Python code; say so: --model {target}")
    try:
        text = study_skeleton(
            target, model_option=f"--model {args.factory}" if args.factory else None
        )
    except LookupError as exc:
        return _err(f"trust init: {exc.args[0]}")
    except (StudyError, ValueError) as exc:
        return _err(f"trust init: {type(exc).__name__}: {exc}")
    out = Path(args.out)
    if out.exists() and not args.overwrite:
        return _err(f"trust init: {out} exists; choose another --out or pass --overwrite")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text, encoding="utf-8")
    print(f"seatwin trust init: wrote {out}", file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Standalone entry point: ``python -m seatwin.trust_commands trust MODEL ...`` (or
    ``trust-compare OLD.json NEW.json``)."""
    parser = argparse.ArgumentParser(prog="seatwin")
    add_trust_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
