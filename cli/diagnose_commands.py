"""``seatwin diagnose``: anomaly diagnosis of recordings, and the classifiers' training and
evaluation (docs/diagnosis.md).

::

    seatwin diagnose w8l50df --recordings FILE [--method svm|model|both] [--json]
                             [--report DIR] [--classifiers DIR] [--params FILE]
    seatwin diagnose train w8l50df --dataset DIR --out DIR [--seed S] [--jobs N]
                           [--grid paper|wide|quick] [--search-rows N] [--sensors paper|engine]
    seatwin diagnose evaluate --model DIR --dataset DIR [--json] [--report DIR]

With ``--json`` the diagnosis prints ``{"method", "rows": [{"id", "condition", "fault",
"cylinder", "severity_mm", "severity_sigma_mm", "confidence", "alternatives": [{"fault",
"cylinder", "probability"}]}]}``; with ``--method both`` each row is the model-based one with
the classifiers' verdict under ``"svm"``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

ENGINES = ("w8l50df",)
#: training rows of the classifiers' grid search by default (seatwin.diagnosis.svm.train_task:
#: an RBF SVC's fit grows about as the square of the rows; the full tasks have 18,000-26,400)
SEARCH_ROWS = 6000


def _engine_folder(name: str) -> Path:
    from seatwin.models.registry import ENGINES as FOLDERS

    if name not in FOLDERS:
        raise SystemExit(
            f"diagnosis exists for the engines {', '.join(sorted(FOLDERS))}; got {name!r}"
        )
    return Path(FOLDERS[name])


def _default_params(folder: Path) -> Path | None:
    """The project's calibrated parameter file when it exists (as ``seatwin validate``)."""
    cal = folder / "parameters_calibrated.csv"
    return cal if cal.exists() else None


def _params_file(folder: Path, given: str | None) -> Path | None:
    """The parameter file: the given one, else the folder's calibrated file when it exists."""
    if given:
        return Path(given)
    return _default_params(folder)


def _tasks(folder: Path, sensors: str = "paper"):
    import tomllib

    from seatwin.diagnosis.engine_tasks import engine_tasks

    with open(folder / "engine.toml", "rb") as f:  # the cylinder count only
        return engine_tasks(int(tomllib.load(f)["engine"]["cylinders"]), sensors)


def _read(path: str, schema, dataset: bool = False):
    from seatwin.models.recordings import RecordingsError

    try:
        if dataset:
            from seatwin.diagnosis.svm import load_dataset

            return load_dataset(path, schema)
        from seatwin.models.recordings import read_recordings

        return read_recordings(path, schema)
    except RecordingsError as err:
        raise SystemExit(f"error: {err}") from None


def cmd_diagnose(args) -> int:
    if args.what == "train":
        return cmd_train(args)
    if args.what == "evaluate":
        return cmd_evaluate(args)
    if args.model is not None:
        raise SystemExit(
            f"seatwin diagnose {args.what} {args.model}: expected `seatwin diagnose MODEL "
            "--recordings FILE`, `diagnose train MODEL ...` or `diagnose evaluate ...`"
        )
    folder = _engine_folder(args.what)
    if not args.recordings:
        raise SystemExit("seatwin diagnose: give the recordings with --recordings FILE")
    from seatwin.diagnosis import service
    from seatwin.models.engine_recordings import engine_recording_schema

    schema = engine_recording_schema(folder)
    rec = _read(args.recordings, schema)
    out: dict = {"method": args.method, "rows": []}
    svm_rows = None
    if args.method in ("svm", "both"):
        if not args.classifiers:
            raise SystemExit(
                "--method svm needs the trained classifiers: --classifiers DIR (from "
                "`seatwin diagnose train`)"
            )
        try:
            svm_rows = service.diagnose_svm(
                rec,
                args.classifiers,
                _tasks(folder),
                isolation={"ev_leak": "isolation_ev", "iv_leak": "isolation_iv"},
            )
        except (FileNotFoundError, KeyError, ValueError) as err:
            raise SystemExit(f"error: {err}") from None
    if args.method in ("model", "both"):
        from seatwin.diagnosis.engine_faults import EngineFaultModel
        from seatwin.models.engine_model import Engine

        engine = Engine(folder, parameter_file=_params_file(folder, args.params))
        model = EngineFaultModel(engine, folder)
        rows = service.diagnose_model_based(model, rec, progress=not args.json)
        if svm_rows is not None:
            for r, s in zip(rows, svm_rows, strict=True):
                r["svm"] = {k: s[k] for k in ("condition", "fault", "cylinder", "confidence")}
        out["rows"] = rows
    else:
        out["rows"] = svm_rows
    if args.report:
        path = service.html_report(
            args.report, f"diagnosis of {args.recordings} ({args.method})", out["rows"]
        )
        if not args.json:
            print(f"report written to {path}")
    if args.json:
        print(json.dumps(out, default=float))
    else:
        for r in out["rows"]:
            where = f" cylinder {r['cylinder']}" if r.get("cylinder") is not None else ""
            sev = r.get("severity_mm")
            sev = f" {sev:.3f} +- {r['severity_sigma_mm']:.3f} mm" if isinstance(sev, float) else ""
            print(
                f"{r['id']!s:>10}  {r['condition']:9s} {r['fault'] or '':10s}{where}{sev}  "
                f"confidence {r['confidence']:.3f}"
            )
    return 0


def cmd_train(args) -> int:
    if args.model is None or not args.dataset or not args.out:
        raise SystemExit("usage: seatwin diagnose train MODEL --dataset DIR --out DIR")
    folder = _engine_folder(args.model)
    from seatwin.diagnosis import service
    from seatwin.models.engine_recordings import engine_recording_schema

    rec, version = _read(args.dataset, engine_recording_schema(folder), dataset=True)
    from seatwin.diagnosis.svm import PARAM_GRID, QUICK_GRID, WIDE_GRID

    grids = {"paper": PARAM_GRID, "wide": WIDE_GRID, "quick": QUICK_GRID}
    service.train_all(
        rec,
        version,
        _tasks(folder, args.sensors),
        args.out,
        seed=args.seed,
        n_jobs=min(args.jobs, 2),
        param_grid=grids[args.grid],
        progress=lambda s: print(s, file=sys.stderr),
        search_rows=args.search_rows or None,
    )
    print(f"classifiers written to {Path(args.out).resolve()}")
    return 0


def cmd_evaluate(args) -> int:
    if not args.model_dir or not args.dataset:
        raise SystemExit("usage: seatwin diagnose evaluate --model DIR --dataset DIR [--json]")
    summary = Path(args.model_dir) / "summary.json"
    name = args.model or "w8l50df"
    folder = _engine_folder(name)
    from seatwin.diagnosis import service
    from seatwin.models.engine_recordings import engine_recording_schema

    rec, version = _read(args.dataset, engine_recording_schema(folder), dataset=True)
    rows = service.evaluate_all(rec, args.model_dir, _tasks(folder), report=args.report)
    out = {"dataset_version": version, "models": str(args.model_dir), "tasks": rows}
    if not summary.exists():
        out["note"] = f"{summary} not found: the folder may not hold trained classifiers"
    if args.json:
        print(json.dumps(out, default=float))
    else:
        for r in rows:
            if "skipped" in r:
                print(f"{r['task']:16s} skipped: {r['skipped']}")
                continue
            paper = f"  paper {100 * r['paper_accuracy']:.1f} %" if r["paper_accuracy"] else ""
            print(f"{r['task']:16s} {100 * r['accuracy']:6.1f} % on {r['n_test']} rows{paper}")
    return 0


def register(subparsers) -> None:
    """The ``diagnose`` command."""
    p = subparsers.add_parser(
        "diagnose",
        help="anomaly diagnosis of recordings (model-based or SVM); train/evaluate classifiers",
        description="seatwin diagnose MODEL --recordings FILE | diagnose train MODEL --dataset "
        "DIR --out DIR | diagnose evaluate --model DIR --dataset DIR",
    )
    p.add_argument("what", help="the engine (w8l50df), or train / evaluate")
    p.add_argument("model", nargs="?", help="train: the engine")
    p.add_argument("--recordings", help="recordings file (CSV or Parquet, docs/recordings.md)")
    p.add_argument("--method", choices=("svm", "model", "both"), default="model")
    p.add_argument("--classifiers", help="folder of trained classifiers (--method svm|both)")
    p.add_argument("--params", help="engine parameter file (default: the calibrated one)")
    p.add_argument("--json", action="store_true")
    p.add_argument("--report", help="folder for an HTML page (diagnose) or confusion PNGs")
    p.add_argument("--dataset", help="train/evaluate: labelled dataset (file or folder)")
    p.add_argument("--out", help="train: folder for the classifiers")
    p.add_argument("--model", dest="model_dir", help="evaluate: folder of trained classifiers")
    p.add_argument("--seed", type=int, default=0, help="train: split and fold seed")
    p.add_argument("--jobs", type=int, default=1, help="train: grid-search processes (max 2)")
    p.add_argument(
        "--grid",
        choices=("paper", "wide", "quick"),
        default="paper",
        help="train: the 4 x 4 grid of C and gamma (paper), 5 x 5 from C = 100 to 1e6 and gamma "
        "3e-4 to 0.01 (wide), or C = 10, gamma = scale (quick)",
    )
    p.add_argument(
        "--sensors",
        choices=("paper", "engine"),
        default="paper",
        help="train: the paper's inputs, or those and the engine's other temperature sensors "
        "(exhaust after every cylinder and after the turbine)",
    )
    p.add_argument(
        "--search-rows",
        type=int,
        default=SEARCH_ROWS,
        metavar="N",
        help=f"train: grid search on a stratified sample of N training rows, then the chosen "
        f"C and gamma fitted on all of them (default {SEARCH_ROWS}; 0: search on all rows)",
    )
    p.set_defaults(func=cmd_diagnose)
