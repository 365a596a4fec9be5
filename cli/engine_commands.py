"""``seatwin calibrate`` and ``seatwin validate``: the reference engine's calibration and its
Table 10 validation (seed paper Sections 5.3 and 5.4.1).

::

    seatwin calibrate w8l50df [--method nsga3|least-squares] [--loads L ...] [--params BASE]
                              --out PARAMS_FILE [--workers N] [--pop-size N] [--generations N]
    seatwin validate w8l50df [--params PARAMS_FILE] [--json]

``calibrate`` writes a NEW parameter file (never the base file) whose calibrated rows carry
status ``calibrated`` and their method, date, targets and uncertainty, and beside it
``PARAMS_FILE.json`` with the whole result (objective, parameters with bounds, evaluations,
time, history). ``validate`` solves the four shop-trial loads with a parameter file (default:
the project's calibrated file ``models/w8l50df/parameters_calibrated.csv`` when it exists) and
prints ``{"rows": [{"parameter", "load_pct", "reference", "predicted", "error_pct",
"limit_pct", "pass", "status", "role"}...], "verdict": "pass" | "partial" | "fail"}``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ._common import EXIT_NOT_CONVERGED


def engine_folder(name: str) -> Path:
    """The model folder of engine ``name`` (parameters, shop trial, study and case files)."""
    from seatwin.models.registry import engine_folder as folder

    try:
        return folder(name)
    except KeyError as err:
        raise SystemExit(str(err.args[0])) from None


def calibration_cases(name: str = "w8l50df") -> dict:
    """The engine's calibration cases (``calibration.toml`` of its folder), by name."""
    from seatwin.calibration.cases import read_calibration_cases

    return read_calibration_cases(engine_folder(name) / "calibration.toml")


def default_calibration_loads(name: str = "w8l50df") -> tuple[float, ...]:
    """Loads [%] whose shop-trial values the least-squares (``wide``) case fits; the other
    shop-trial loads validate."""
    return tuple(float(v) for v in calibration_cases(name)["wide"].where["load_pct"])


def calibration_problem(case: str, parameter_file=None, loads=None, name: str = "w8l50df"):
    """The engine's calibration problem ``case`` (``table4`` or ``wide``) started from
    ``parameter_file``'s values (default: the model's own), at ``loads`` [%] when given."""
    from seatwin.models.engine_study import current_values, engine_spec

    where = {"load_pct": [float(v) for v in loads]} if loads else None
    return calibration_cases(name)[case].problem(
        engine_spec(parameter_file), current_values(parameter_file), where=where
    )


def acceptance_limits(name: str = "w8l50df") -> dict:
    """Table 10's acceptable errors, from the engine's study file: {output: AcceptanceLimit}."""
    from seatwin.trust.spec import load_spec

    return dict(load_spec(engine_folder(name) / "trust.toml").acceptance.limits)


def validation_table(points, calibration_loads=None, name: str = "w8l50df"):
    """Table 10 rows of solved ``points`` (EnginePoints) and the verdict.

    The outputs are those with an acceptance limit in the engine's study file (Table 10's six),
    judged by :func:`seatwin.trust.validation.percentage_validation` as in ``seatwin trust``.
    Rows: ``parameter, load_pct, reference, predicted, error_pct`` (Eq. 2: (OP - RD)/RD 100),
    ``limit_pct, pass, status`` (of the reference: published / estimated) and ``role``
    (``calibration`` when the load's values were calibration targets, else ``validation``).
    Verdict: ``pass`` (every row), ``partial`` (some) or ``fail`` (none).
    """
    import pandas as pd
    from seatwin.trust.validation import percentage_validation

    if calibration_loads is None:
        calibration_loads = default_calibration_loads(name)
    limits = acceptance_limits(name)
    ref = pd.read_csv(engine_folder(name) / "shop_trial.csv", comment="#")
    loads = {float(pt.load_pct): pt for pt in points}
    ref = ref[ref.load_pct.isin(list(loads)) & ref.parameter.isin(list(limits))]
    ref = ref.assign(output=ref.parameter, condition=ref.load_pct.astype(float))
    pairs = zip(ref.output, ref.condition, strict=True)
    predicted = {(o, c): float(loads[c].outputs[o]) for o, c in pairs}
    judged = percentage_validation(ref, predicted, limits)
    cal = {float(v) for v in calibration_loads}
    rows = {
        "parameter": judged.output,
        "load_pct": judged.condition.astype(float),
        "reference": judged.reference,
        "predicted": judged.predicted,
        "error_pct": judged.error_pct,
        "limit_pct": judged.limit_eff_pct,
        "pass": judged.passed.astype(bool),
        "status": judged.status,
        "role": ["calibration" if c in cal else "validation" for c in judged.condition],
    }
    table = pd.DataFrame(rows)
    n_pass = int(table["pass"].sum()) if len(table) else 0
    verdict = "pass" if n_pass == len(table) and n_pass else ("partial" if n_pass else "fail")
    return table, verdict


def _check_engine(name: str) -> Path:
    """The folder of engine ``name``, which must have calibration cases (``calibration.toml``)."""
    from seatwin.models.registry import ENGINES

    calibrated = sorted(n for n, f in ENGINES.items() if (f / "calibration.toml").exists())
    if name not in calibrated:
        raise SystemExit(
            f"calibration and validation exist for the engines {', '.join(calibrated)}; "
            f"got {name!r}"
        )
    return ENGINES[name]


def calibration_loads_of(params_file: Path | None) -> tuple[float, ...]:
    """Loads [%] a calibrated parameter file was fitted at (from its ``.json`` result)."""
    if params_file is None:
        return ()
    side = Path(str(params_file) + ".json")
    if not side.exists():
        return default_calibration_loads()
    data = json.loads(side.read_text())
    loads = set()
    for row in data.get("targets", []):
        cond = row.get("conditions") or {}
        if isinstance(cond, str):  # "load_pct=100" or "load_pct=100, amb.T=298"
            cond = dict(part.strip().split("=", 1) for part in cond.split(",") if "=" in part)
        if "load_pct" in cond:
            loads.add(float(cond["load_pct"]))
    return tuple(sorted(loads))


def cmd_calibrate(args) -> int:
    from seatwin.calibration import (
        calibrate_least_squares,
        calibrate_nsga3,
        save_parameter_file,
    )

    folder = _check_engine(args.model)
    base = Path(args.params) if args.params else folder / "parameters.csv"
    out = Path(args.out)
    if out.resolve() == base.resolve():
        raise SystemExit(f"--out {out} is the base parameter file; give a new file name")
    case = args.case or ("table4" if args.method == "nsga3" else "wide")
    work = Path(args.work or f"out/calibration/{args.model}-{args.method}-{case}")
    if case == "table4":
        problem = calibration_problem("table4", args.params, name=args.model)
    else:
        problem = calibration_problem("wide", args.params, args.loads or None, args.model)
    if args.method == "nsga3":
        result = calibrate_nsga3(
            problem,
            pop_size=args.pop_size,
            n_gen=args.generations,
            out=work,
            workers=args.workers,
            progress=True,
        )
    else:
        result = calibrate_least_squares(problem, out=work, workers=args.workers, progress=True)
    save_parameter_file(result, base, out, f"seatwin calibrate --method {args.method}")
    result.to_json(Path(str(out) + ".json"))
    print(result.summary())
    print(f"calibrated parameters written to {out} (result: {out}.json)")
    return 0 if result.success else EXIT_NOT_CONVERGED


def validate(params_file: Path | None, progress: bool = True, name: str = "w8l50df"):
    """Solve the four shop-trial loads of engine ``name`` with ``params_file``; (table,
    verdict, points, failed loads, engine)."""
    from seatwin.assembly.errors import SolverError
    from seatwin.models.engine_model import Engine

    engine = Engine(engine_folder(name), parameter_file=params_file)
    points, failed = [], []
    for load in (100.0, 75.0, 50.0, 25.0):
        try:
            points.append(engine.steady(load))
        except SolverError as err:
            failed.append({"load_pct": load, "error": str(err)})
        if progress:
            print(f"validate: {load:g} % load solved", file=sys.stderr)
    table, verdict = validation_table(points, calibration_loads_of(params_file), name)
    if failed:
        verdict = "partial" if verdict != "fail" else "fail"
    return table, verdict, points, failed, engine


def cmd_validate(args) -> int:
    from seatwin.models.engine_study import CALIBRATED

    _check_engine(args.model)
    if args.params:
        params = Path(args.params)
    elif CALIBRATED.exists():
        params = CALIBRATED
    else:
        params = None
        print("validate: no calibrated parameter file; using the estimated one", file=sys.stderr)
    table, verdict, _, failed, _ = validate(params, progress=not args.json, name=args.model)
    if args.json:
        rows = table.to_dict(orient="records")
        print(json.dumps({"rows": rows, "verdict": verdict, "failed": failed}))
    else:
        print(f"parameters: {params or 'estimated (model default)'}")
        print(table.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
        for f in failed:
            print(f"{f['load_pct']:g} % did not converge: {f['error'][:300]}")
        print(f"verdict: {verdict}")
    return EXIT_NOT_CONVERGED if failed else 0


def parse_load_steps(texts) -> tuple[float, list[tuple[float, float]]]:
    """``["50:75@2", "75:100@10"]`` -> (start load 50, [(2.0, 75.0), (10.0, 100.0)])."""
    steps, start = [], None
    for text in texts:
        try:
            loads, at = text.split("@")
            a, b = (float(v) for v in loads.split(":"))
            t = float(at)
        except ValueError:
            raise SystemExit(
                f"--load-step {text!r}: expected FROM:TO@TIME, e.g. 50:75@2 (loads in %, time in s)"
            ) from None
        if start is None:
            start = a
        elif steps and abs(steps[-1][1] - a) > 1e-9:
            raise SystemExit(
                f"--load-step {text!r} starts at {a:g} %, the previous step ends at "
                f"{steps[-1][1]:g} %"
            )
        steps.append((t, b))
    return start, steps


def cmd_simulate_engine(args) -> int:
    """``seatwin simulate ENGINE --load-step 50:75@2 --duration 20 --out FILE.csv``."""
    import time

    from seatwin.assembly.errors import SolverError
    from seatwin.models.engine_model import Engine

    if not args.load_step:
        raise SystemExit("engines: give --load-step FROM:TO@TIME (e.g. 50:75@2)")
    start, steps = parse_load_steps(args.load_step)
    from ._common import parse_sets

    sets = parse_sets(args.set)
    engine = Engine(engine_folder(args.model), parameter_file=args.params)
    try:
        engine.check_names(sets)
    except KeyError as err:
        raise SystemExit(str(err.args[0])) from None
    t0 = time.perf_counter()
    status = 0
    try:
        df = engine.transient(
            steps, args.duration, start, args.ambient_temperature, sets, output_step=0.01
        )
    except SolverError as err:
        df = err.partial
        status = EXIT_NOT_CONVERGED
        print(f"transient stopped: {err}", file=sys.stderr)
    wall = time.perf_counter() - t0
    if df is not None and args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        df.to_csv(args.out, index=False)
        print(f"wrote {len(df)} rows x {df.shape[1]} columns to {args.out}")
    elif df is not None:
        print(df.to_string(index=False, max_rows=40))
    print(f"simulated {args.duration:g} s in {wall:.1f} s wall time", file=sys.stderr)
    return status


def register(sub) -> None:
    """``calibrate`` and ``validate`` sub-commands."""
    p = sub.add_parser(
        "calibrate", help="calibrate the reference engine (NSGA-III or least squares)"
    )
    p.add_argument("model")
    p.add_argument("--method", choices=("nsga3", "least-squares"), default="least-squares")
    p.add_argument(
        "--case",
        choices=("table4", "wide"),
        help="table4: the paper's 2 turbine factors at 75 %%; wide: the wider set at --loads "
        "(default: table4 for nsga3, wide for least squares)",
    )
    p.add_argument("--loads", nargs="*", type=float, help="calibration loads [%%] (wide case)")
    p.add_argument("--params", help="base parameter file (default: the model's own)")
    p.add_argument("--out", required=True, help="new parameter file to write")
    p.add_argument("--work", help="folder of the evaluations (resumable)")
    p.add_argument("--workers", type=int, default=0, help="Dask workers (0: this process)")
    p.add_argument("--pop-size", type=int, default=12, help="NSGA-III population")
    p.add_argument("--generations", type=int, default=8, help="NSGA-III generations")
    p.set_defaults(func=cmd_calibrate)

    p = sub.add_parser("validate", help="Table 10 validation of the reference engine")
    p.add_argument("model")
    p.add_argument("--params", help="parameter file (default: the calibrated one)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_validate)


def demo_engine(out: Path, trust: bool = True, workers: int = 2) -> Path:
    """The demo's engine part: load the saved calibration (or calibrate by least squares when
    there is none), validate at the four loads (Table 10), assess trust (resumable under
    ``out/trust``) and write the HTML report ``out/index.html``. Returns its path."""
    import pandas as pd
    from seatwin.models.engine_report import write_engine_report
    from seatwin.models.engine_study import CALIBRATED

    out = Path(out)
    if not CALIBRATED.exists():
        print("demo: no saved calibration; calibrating by least squares (a few minutes)")
        from types import SimpleNamespace

        cmd_calibrate(
            SimpleNamespace(
                model="w8l50df",
                method="least-squares",
                loads=None,
                params=None,
                out=str(out / "parameters_calibrated.csv"),
                work=str(out / "calibration"),
                workers=0,
                case=None,
                pop_size=0,
                generations=0,
            )
        )
        params = out / "parameters_calibrated.csv"
    else:
        params = CALIBRATED
    print(f"demo: engine parameters {params}")
    table, verdict, points, failed, engine = validate(params)
    table.to_csv(out / "validation.csv", index=False)
    records = [pt.as_dict() for pt in points] + failed
    (out / "engine_points.json").write_text(json.dumps(records, indent=2))
    print("W8L50DF validation (Table 10; 'estimated' references are not measurements):")
    print(table.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    print(f"validation verdict: {verdict}")
    calibrations = []
    for f, label in (
        (Path(str(params) + ".json"), "wide least squares (engine parameters)"),
        (CALIBRATED.with_name("table4_least_squares.csv.json"), "Table 4 case, least squares"),
        (CALIBRATED.with_name("table4_nsga3.csv.json"), "Table 4 case, NSGA-III"),
    ):
        if f.exists():
            calibrations.append({**json.loads(f.read_text()), "label": label})
    summary = None
    if trust:
        from seatwin.models.engine_model import W8L50DF
        from seatwin.models.engine_study import engine_spec
        from seatwin.trust.assess import assess
        from seatwin.trust.spec import load_spec

        spec = load_spec(W8L50DF / "trust.toml")
        result = assess(spec, engine_spec(params), out / "trust", workers=workers)
        result.write_report(out / "trust" / "report")
        summary = result.to_json_dict()
        summary["report"] = "trust/report"
        (out / "trust.json").write_text(json.dumps(summary, indent=1, default=str))
        print(f"trust verdict: {summary['verdict']}")
    index = write_engine_report(out, engine, points, table, calibrations or None, summary)
    pd.DataFrame(records).to_csv(out / "engine_points.csv", index=False)
    print(f"report: {index.resolve()}")
    return index
