"""``seatwin study``: run a batch study from the command line.

::

    seatwin study (MODEL | --model PKG.MOD:CALLABLE)
                  (--design FILE.csv | --lhs N --vary NAME=LOW:HIGH ...) [--load PCT ...]
                  [--outputs NAME ...] --out FILE.parquet [--workers N | --scheduler ADDRESS]
                  [--chunk-size N] [--seed N] [--kind steady]

``MODEL`` is a name known to :func:`seatwin.models.registry.model_spec`; a Python factory is
imported and run only when given explicitly as ``--model "package.module:callable"`` (keyword
arguments with ``--model-arg KEY=VALUE``).  The CLI is
wired into ``seatwin`` by :func:`register`; ``python -m seatwin.study_commands study ...``
runs it standalone.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from seatwin.studies import (
    KINDS,
    ModelSpec,
    StudyError,
    cross_design,
    lhs_design,
    read_design_csv,
    run_study,
    sobol_design,
)

from ._common import EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_OK, EXIT_PARTIAL

__all__ = ["main", "register", "resolve_model"]

#: failed points whose reasons are printed
FIRST_REASONS = 3


def resolve_model(name: str) -> ModelSpec:
    """Model spec of the registered model ``name`` (no code is imported from a name: a Python
    factory is given as ``--model PKG.MOD:CALLABLE``, see :func:`run_cli`).

    Parameters
    ----------
    name:
        Registered model name (see ``seatwin.models.registry.model_spec``).

    Returns
    -------
    ModelSpec

    Raises
    ------
    StudyError
        If the name is unknown (or a factory path), or the registry is not available.
    """
    if ":" in name:
        raise StudyError(
            f"MODEL {name!r} is not a registered model; a Python factory is imported and run "
            f"only when given explicitly: --model {name}"
        )
    try:
        from seatwin.models.registry import model_spec
    except ModuleNotFoundError as exc:
        if exc.name not in ("seatwin.models.registry", "seatwin.models"):
            raise
        raise StudyError(
            f"unknown model {name!r}: the model registry (seatwin.models.registry) is not "
            "available; give MODEL as 'package.module:callable'"
        ) from None
    try:
        spec = model_spec(name)
    except LookupError as exc:
        raise StudyError(f"unknown model {name!r}: {exc.args[0] if exc.args else ''}") from None
    if not isinstance(spec, ModelSpec):
        raise StudyError(f"registry returned {type(spec).__name__} for {name!r}, not a ModelSpec")
    return spec


def _parse_vary(items: list[str]) -> dict[str, tuple[float, float]]:
    ranges: dict[str, tuple[float, float]] = {}
    for item in items:
        name, sep, rng = item.partition("=")
        name = name.strip()
        lo, sep2, hi = rng.partition(":")
        if name in ranges:
            raise StudyError(f"--vary gives {name!r} twice")
        try:
            if not (sep and sep2 and name):
                raise ValueError
            ranges[name] = (float(lo), float(hi))
        except ValueError:
            raise StudyError(
                f"--vary {item!r}: expected NAME=LOW:HIGH with numbers, e.g. --vary x=0.5:2"
            ) from None
    return ranges


def _parse_model_args(items: list[str]) -> dict:
    kwargs = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise StudyError(f"--model-arg {item!r}: expected KEY=VALUE (VALUE as JSON or text)")
        try:
            kwargs[key.strip()] = json.loads(value)
        except ValueError:
            kwargs[key.strip()] = value
    return kwargs


def _split_names(items: list[str] | None) -> list[str] | None:
    if not items:
        return None
    return [n for item in items for n in item.split(",") if n]


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``study`` sub-command to an ``argparse`` sub-parsers object.

    Parameters
    ----------
    subparsers:
        The object returned by ``parser.add_subparsers()``.

    Returns
    -------
    argparse.ArgumentParser
        The new sub-parser; its default ``func`` is :func:`run_cli` (call ``args.func(args)``,
        it returns the exit code).
    """
    p = subparsers.add_parser(
        "study",
        help="evaluate a model over a design of parameter sets (parallel, resumable)",
        description=(
            "Evaluate MODEL at every point of a design, in chunks, in this process or on Dask "
            "workers. Finished chunks are kept in OUT.parts/, so a killed run started again with "
            "the same arguments resumes. Results: one Parquet file with inputs, outputs, status, "
            "message, seed and the run's metadata."
        ),
    )
    p.add_argument(
        "model", metavar="MODEL", nargs="?", help="registered model name (seatwin models)"
    )
    p.add_argument(
        "--model",
        dest="factory",
        metavar="PKG.MOD:CALLABLE",
        help="IMPORTS AND RUNS this Python callable: an evaluator factory (instead of MODEL)",
    )
    p.add_argument(
        "--model-arg",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="keyword argument for the model factory (VALUE parsed as JSON, else text)",
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--design", metavar="FILE.csv", help="design table: one point per row")
    src.add_argument("--lhs", type=int, metavar="N", help="Latin hypercube of N points (--vary)")
    src.add_argument("--sobol", type=int, metavar="N", help="Sobol' design of N points (--vary)")
    p.add_argument(
        "--vary",
        action="append",
        default=[],
        metavar="NAME=LOW:HIGH",
        help="range of an input for --lhs/--sobol (repeat for each input)",
    )
    p.add_argument(
        "--load",
        type=float,
        nargs="+",
        metavar="PCT",
        help="engine loads in %%, added as column load_pct and crossed with the design",
    )
    p.add_argument(
        "--outputs",
        nargs="+",
        metavar="NAME",
        help="outputs to compute (default: the model's default outputs, else all)",
    )
    p.add_argument("--out", required=True, metavar="FILE.parquet", help="result file")
    ex = p.add_mutually_exclusive_group()
    ex.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="0: in this process; N: local Dask cluster of N processes (default: one per core)",
    )
    ex.add_argument(
        "--scheduler", metavar="ADDRESS", help="running Dask scheduler, e.g. tcp://host:8786"
    )
    p.add_argument("--chunk-size", type=int, metavar="N", help="points per chunk")
    p.add_argument("--seed", type=int, default=0, help="run seed (per-point seeds derive from it)")
    p.add_argument(
        "--design-seed", type=int, default=None, help="seed of --lhs/--sobol (default: --seed)"
    )
    p.add_argument("--kind", choices=KINDS, default="steady", help="kind of evaluation")
    p.add_argument("--retries", type=int, default=2, help="extra attempts for a crashing chunk")
    p.add_argument(
        "--overwrite", action="store_true", help="discard an existing result/partial run at --out"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress line on stderr")
    p.set_defaults(func=run_cli)
    return p


def build_design(args: argparse.Namespace):
    """The design table described by parsed ``study`` arguments (``--design``/``--lhs``/...)."""
    if args.design is not None:
        if args.vary:
            raise StudyError("--vary is for --lhs/--sobol; with --design the CSV gives the inputs")
        design = read_design_csv(args.design)
    else:
        if not args.vary:
            flag = "--lhs" if args.lhs is not None else "--sobol"
            raise StudyError(f"{flag} needs at least one --vary NAME=LOW:HIGH")
        ranges = _parse_vary(args.vary)
        dseed = args.seed if args.design_seed is None else args.design_seed
        if args.lhs is not None:
            design = lhs_design(args.lhs, ranges, seed=dseed)
        else:
            design = sobol_design(args.sobol, ranges, seed=dseed)
    if args.load:
        design = cross_design(design, {"load_pct": list(args.load)})
    return design


def run_cli(args: argparse.Namespace) -> int:
    """Run the ``study`` sub-command; returns the exit code: 0 every point converged, 2 bad
    arguments or design (nothing run), 4 some points failed or stopped (their count and first
    reasons on stderr; every row is in the result file), 130 interrupted."""
    try:
        if (args.model is None) == (args.factory is None):
            raise StudyError("give MODEL (a registered model) or --model PKG.MOD:CALLABLE")
        spec = resolve_model(args.model) if args.factory is None else ModelSpec(args.factory, {})
        extra = _parse_model_args(args.model_arg)
        if extra:
            spec = ModelSpec(spec.factory, {**spec.kwargs, **extra}, spec.model_hash)
        design = build_design(args)
        t0 = time.monotonic()
        df, meta = run_study(
            spec,
            design,
            kind=args.kind,
            outputs=_split_names(args.outputs),
            out=args.out,
            chunk_size=args.chunk_size,
            workers=args.workers,
            scheduler=args.scheduler,
            seed=args.seed,
            progress=not args.no_progress,
            retries=args.retries,
            overwrite=args.overwrite,
        )
    except StudyError as exc:
        print(f"seatwin study: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(
            "seatwin study: interrupted; finished chunks are kept, run the same command to resume",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    c = meta["counts"]
    print(
        f"{args.out}: {meta['n_points']} points, {c['converged']} converged, {c['failed']} failed, "
        f"{c['stopped']} stopped ({time.monotonic() - t0:.1f} s)"
    )
    bad = df[df["status"] != "converged"]
    if len(bad) == 0:
        return EXIT_OK
    print(
        f"seatwin study: {len(bad)} of {meta['n_points']} points did not converge (status and "
        f"message in {args.out}; the converged rows are kept); first reasons:",
        file=sys.stderr,
    )
    for point, row in bad.head(FIRST_REASONS).iterrows():
        reason = str(row["message"]).strip().splitlines()[0] if row["message"] else row["status"]
        print(f"  point {point}: {reason[:300]}", file=sys.stderr)
    return EXIT_PARTIAL


def main(argv: list[str] | None = None) -> int:
    """Standalone entry point: ``python -m seatwin.study_commands study ...``."""
    parser = argparse.ArgumentParser(prog="seatwin")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
