"""``seatwin fmeca`` and ``seatwin dataset``: the anomaly summary table and the labelled datasets
of the seed paper's data generation (Sections 5.2 and 7.2; ``docs/scenarios.md``).

::

    seatwin fmeca w8l50df [--json]
    seatwin dataset w8l50df --case DG1|DG2|DG3|all [--samples N] --out DIR
                            [--workers N | --scheduler ADDRESS] [--seed S] [--loads L ...]
                            [--params FILE] [--design-only] [--directions] [--no-progress]

``fmeca`` prints the engine's FMECA table (``models/<engine>/fmeca.csv``) ranked by the risk
priority number RPN = O S D; ``--json`` prints ``{"engine", "failure_modes": [{..., "rpn"}]}``
in that order. ``dataset`` writes the design (``DIR/design/<case>.csv``, the composition table)
first, then evaluates it (resumable: run the same command again after an interruption) and
writes the dataset (``DIR/dataset/case=<case>/part-0.parquet``, ``DIR/metadata.json``); it
prints the summary as JSON on stdout; ``--directions`` adds the dataset's Spearman checks
against the engine's trust study (``DIR/directions.csv``, :mod:`seatwin.scenarios.directions`)
under ``"directions"``. Exit code 0 when every sample converged, 4 when some
did not (they are counted in the summary and kept in ``DIR/failed.parquet``), 2 on bad input
(a malformed FMECA table, another design in DIR, ...), as every command (``docs/cli.md``).
"""

from __future__ import annotations

import json
import sys

from ._common import EXIT_OK, EXIT_PARTIAL

ENGINES = ("w8l50df",)


def _folder(name: str):
    from seatwin.models.registry import engine_folder

    try:
        return engine_folder(name)
    except KeyError as err:
        raise SystemExit(str(err.args[0])) from None


def cmd_fmeca(args) -> int:
    from seatwin.scenarios.fmeca import fmeca_table_text, load_fmeca, ranked

    modes = load_fmeca(_folder(args.engine) / "fmeca.csv")  # FmecaError: bad input (exit 2)
    if args.json:
        doc = {"engine": args.engine, "failure_modes": [m.as_dict() for m in ranked(modes)]}
        print(json.dumps(doc, indent=1))
    else:
        print(fmeca_table_text(modes))
        est = [m.id for m in modes if m.osd_status == "estimated"]
        if est:
            print(f"\nO/S/D estimated (not published) for: {', '.join(est)}; see osd_source")
    return EXIT_OK


def cmd_dataset(args) -> int:
    from seatwin.scenarios.dataset import CASES, generate_dataset

    cases = list(CASES) if args.case == "all" else [args.case]
    summary = generate_dataset(
        _folder(args.engine),
        cases=cases,
        out=args.out,
        samples=args.samples,
        seed=args.seed,
        workers=args.workers,
        scheduler=args.scheduler,
        parameter_file=args.params,
        progress=not args.no_progress,
        design_only=args.design_only,
        loads=args.loads,
    )
    if args.directions and not args.design_only:
        summary["directions"] = _directions(args)
    print(json.dumps(summary, indent=1))
    failed = summary.get("totals", {}).get("failed", 0)
    if failed:
        print(
            f"seatwin dataset: {failed} sample(s) did not converge; they are counted in "
            f"{args.out}/metadata.json and kept in {args.out}/failed.parquet",
            file=sys.stderr,
        )
        return EXIT_PARTIAL
    return EXIT_OK


def _directions(args) -> dict:
    """The dataset's Spearman checks against the engine's trust study (Tables 12-13), written
    to ``DIR/directions.csv``; their summary."""
    from pathlib import Path

    from seatwin.scenarios import read_dataset
    from seatwin.scenarios.directions import dataset_directions, directions_summary

    checks = dataset_directions(read_dataset(args.out), _folder(args.engine) / "trust.toml")
    path = Path(args.out) / "directions.csv"
    checks.to_csv(path, index=False)
    return {"file": str(path), **directions_summary(checks)}


def register(subparsers) -> None:
    """Add ``fmeca`` and ``dataset`` to the ``seatwin`` command's subparsers."""
    p = subparsers.add_parser("fmeca", help="an engine's FMECA anomaly table, ranked by RPN")
    p.add_argument("engine", choices=ENGINES)
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=cmd_fmeca)

    p = subparsers.add_parser(
        "dataset", help="labelled datasets of the DG1-DG3 designs (recordings format, Parquet)"
    )
    p.add_argument("engine", choices=ENGINES)
    p.add_argument("--case", required=True, choices=["DG1", "DG2", "DG3", "all"])
    p.add_argument("--samples", type=int, help="scale the design down to N samples in all")
    p.add_argument("--out", required=True, help="output folder")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, help="Dask worker processes (0: this process)")
    g.add_argument("--scheduler", help="address of a running Dask scheduler (tcp://host:port)")
    p.add_argument("--seed", type=int, default=0, help="design and sensor-noise seed")
    p.add_argument("--loads", type=float, nargs="+", help="only these loads [%%] (quick runs)")
    p.add_argument(
        "--params",
        default="calibrated",
        help="parameter file (default: the engine's calibrated one, parameters_calibrated.csv)",
    )
    p.add_argument("--design-only", action="store_true", help="write the design and stop")
    p.add_argument(
        "--directions",
        action="store_true",
        help="then check the dataset's trade-off directions (Spearman, noise-free values) "
        "against the engine's trust study (Tables 12-13): DIR/directions.csv",
    )
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=cmd_dataset)
