"""``seatwin demo``, ``conformance``, ``models``, ``parameters``, ``describe``, ``steady`` and
``simulate``: the commands that build, describe and solve a registered model.

Machine-readable output with ``--json`` is stable: keys are documented in ``docs/cli.md``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from ._common import EXIT_NOT_CONVERGED, build_model, parse_sets


def cmd_models(args) -> int:
    from seatwin.models.registry import MODELS

    for name, e in sorted(MODELS.items()):
        print(f"{name:16s} {e.description}")
    return 0


def cmd_parameters(args) -> int:
    model = build_model(args.model)
    table = model.parameters()
    table["provenance"] = (
        table["provenance"]
        .fillna("")
        .replace("", "component default (not set by the model's parameter file)")
    )
    if args.json:
        print(table.to_json(orient="records"))
    else:
        with_pd_opts = table.to_string(index=False, max_colwidth=60)
        print(with_pd_opts)
    return 0


def cmd_describe(args) -> int:
    model = build_model(args.model)
    print(model.describe())
    if args.blocks:
        for k, b in enumerate(model.structure.blocks):
            print(f"block {k}: {', '.join(b.unknowns)}  <-  {'; '.join(b.equations)}")
    return 0


def _engine(name: str, params_file=None, defaults_for_missing: bool = False):
    from seatwin.models.engine_model import Engine
    from seatwin.models.registry import ENGINES

    if not defaults_for_missing:
        return Engine(ENGINES[name], parameter_file=params_file)
    from seatwin.models.inline_engine import build_engine

    system = build_engine(ENGINES[name], params_file, defaults_for_missing=True)
    if system.parameter_defaults:  # the report of the values the file did not set
        print(
            f"{len(system.parameter_defaults)} parameter(s) at their component defaults (not in "
            f"the parameter file): {', '.join(system.parameter_defaults)}",
            file=sys.stderr,
        )
    return Engine(ENGINES[name], parameter_file=params_file, system=system)


def cmd_steady_engine(args) -> int:
    from seatwin.assembly.errors import SolverError

    engine = _engine(args.model, args.params, getattr(args, "defaults_for_missing", False))
    sets = parse_sets(args.set)
    try:
        engine.check_names(sets)
    except KeyError as err:
        raise SystemExit(str(err.args[0])) from None
    shown = _engine_outputs(engine, args.outputs or [])
    loads = args.load or [75.0]
    records, status = [], 0
    order = sorted(range(len(loads)), key=lambda i: -loads[i])
    results = [None] * len(loads)
    for i in order:
        try:
            pt = engine.steady(loads[i], args.ambient_temperature, sets)
            record = pt.as_dict()
            if shown is not None:
                keep = {"load_pct", "ambient_temperature", *shown}
                record = {k: v for k, v in record.items() if k in keep}
            results[i] = record
        except SolverError as err:  # ConvergenceError is a SolverError
            results[i] = {"load_pct": loads[i], "error": str(err)}
            status = EXIT_NOT_CONVERGED
        if args.progress:
            print(f"load {loads[i]:g} % done", file=sys.stderr)
    records = results
    if args.json:
        print(json.dumps(records))
    else:
        units = engine.output_units
        for r in records:
            print(f"load {r['load_pct']:g} %")
            if "error" in r:
                print(f"  did not converge: {r['error']}")
                continue
            for k, unit in units.items():
                if k not in r:
                    continue
                v = r[k]
                text = ", ".join(f"{x:.4g}" for x in v) if isinstance(v, list) else f"{v:.6g}"
                print(f"  {k:22s} {text} {unit}")
    return status


def _engine_outputs(engine, items: list[str]) -> list[str] | None:
    """Declare the ``NAME=REDUCTION`` items of ``--outputs`` on the engine (``Exh_P=mean(exh.p)``,
    in the variable's own SI unit) and return the output names to report: every output when
    only declarations (or nothing) are given, else the names listed and the declared ones."""
    import difflib

    chosen, declared = [], []
    for item in items:
        name, sep, definition = item.partition("=")
        name = name.strip()
        if not sep:
            chosen.append(name)
            continue
        if not name or not definition.strip():
            raise SystemExit(f"--outputs expects NAME or NAME=REDUCTION, got {item!r}")
        try:
            engine.declare_output(name, definition.strip())
        except (KeyError, ValueError) as err:
            raise SystemExit(f"--outputs {item}: {err.args[0]}") from None
        declared.append(name)
    if not chosen:
        return None
    known = list(engine.output_units)  # the defaults, a V engine's bank B, the declared ones
    for name in chosen:
        if name not in known:
            close = difflib.get_close_matches(name, known, n=3)
            hint = f" (did you mean {', '.join(close)}?)" if close else ""
            raise SystemExit(
                f"--outputs {name}: not an output of {engine.spec.name}{hint}; declare a new "
                "one as NAME=REDUCTION, e.g. Exh_P=mean(exh.p)"
            )
    return [*chosen, *declared]


def cmd_steady(args) -> int:
    from seatwin.models.registry import ENGINES

    if args.model in ENGINES:
        return cmd_steady_engine(args)
    model = build_model(args.model)
    op = model.steady_state(params=parse_sets(args.set))
    names = args.outputs or [n for n in model.x_names if not n.startswith("der")]
    vals = op.values(names)
    if args.json:
        print(json.dumps({n: float(v) for n, v in vals.items()}))
    else:
        for n, v in vals.items():
            print(f"{n:40s} {v:.6g} {model.unit(n)}")
    return 0


def cmd_simulate(args) -> int:
    from seatwin.models.registry import ENGINES

    if args.model in ENGINES:
        from .engine_commands import cmd_simulate_engine

        return cmd_simulate_engine(args)
    if args.load_step:
        raise SystemExit(f"--load-step applies to the engines ({', '.join(ENGINES)})")
    model = build_model(args.model)
    t = np.linspace(0.0, args.duration, args.points)
    df = model.simulate(t, params=parse_sets(args.set), variables=args.outputs)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        df.to_csv(args.out, index=False)
        print(f"wrote {len(df)} rows x {df.shape[1]} columns to {args.out}")
    else:
        print(df.to_string(index=False, max_rows=40))
    return 0


def run_conformance() -> list[dict]:
    from seatwin.models.examples import MSL_CASES, run_msl_case

    rows = []
    for case in sorted(MSL_CASES):
        results, seconds = run_msl_case(case)
        for r in results:
            rows.append(
                {
                    "case": case,
                    "column": r.column,
                    "max_error": r.max_error,
                    "relative": r.relative,
                    "worst_time": r.worst_time,
                    "pass": r.passed,
                    "seconds": seconds,
                }
            )
    return rows


def cmd_conformance(args) -> int:
    rows = run_conformance()
    if args.json:
        print(json.dumps(rows))
    else:
        for r in rows:
            verdict = "pass" if r["pass"] else "FAIL"
            print(f"{r['case']:52s} {r['column']:16s} {r['relative']:.2e}  {verdict}")
    return 0 if all(r["pass"] for r in rows) else 1


def cmd_demo(args) -> int:
    """Main job: the core's conformance, then the reference engine: calibrated parameters,
    Table 10 validation, trust assessment and the HTML report."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = run_conformance()
    (out / "conformance.json").write_text(json.dumps(rows, indent=2))
    print("Modelica conformance (relative tolerance 2e-3 of each column's range):")
    for r in rows:
        print(
            f"  {r['case']:52s} {r['column']:16s} {r['relative']:.2e}  "
            f"{'pass' if r['pass'] else 'FAIL'}"
        )
    from .engine_commands import demo_engine

    demo_engine(out, trust=not args.no_trust, workers=args.workers)
    from seatwin.models.examples import build_first

    model = build_first().build()
    print(model.describe())
    df = model.simulate(np.linspace(0, 1, 501))
    df.to_csv(out / "first.csv", index=False)
    print(f"results written to {out.resolve()}")
    return 0 if all(r["pass"] for r in rows) else 1


def register(sub) -> None:
    """Add ``demo``, ``conformance``, ``models``, ``parameters``, ``describe``, ``steady`` and
    ``simulate`` to the ``seatwin`` sub-parsers ``sub``."""
    p = sub.add_parser("demo", help="the main job: run the built-in example and write a report")
    p.add_argument("--out", default="out/demo", help="output folder")
    p.add_argument("--no-trust", action="store_true", help="leave out the trust assessment")
    p.add_argument("--workers", type=int, default=2, help="Dask workers of the trust assessment")
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("conformance", help="compare MSL examples with the reference results")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_conformance)

    p = sub.add_parser("models", help="list the built-in models")
    p.set_defaults(func=cmd_models)

    p = sub.add_parser("parameters", help="list a model's parameters")
    p.add_argument("model")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_parameters)

    p = sub.add_parser("describe", help="structure of a model (sizes, index reduction, BLT)")
    p.add_argument("model")
    p.add_argument("--blocks", action="store_true", help="list the BLT blocks")
    p.set_defaults(func=cmd_describe)

    p = sub.add_parser("steady", help="steady state of a model")
    p.add_argument("model")
    p.add_argument("--set", nargs="*", metavar="NAME=VALUE", help="parameter values in SI")
    p.add_argument(
        "--outputs",
        nargs="*",
        metavar="NAME[=REDUCTION]",
        help="variables to report; engines: output names to report, and new outputs declared "
        "as NAME=REDUCTION (mean(VAR), peak(VAR), min(VAR), weighted_mean(VAR, W)), SI units",
    )
    p.add_argument("--json", action="store_true")
    p.add_argument("--load", nargs="*", type=float, help="engines: loads [%% of rated power]")
    p.add_argument("--ambient-temperature", type=float, help="engines: ambient temperature [K]")
    p.add_argument("--params", help="engines: parameter file (default: the model's own)")
    p.add_argument(
        "--defaults-for-missing",
        action="store_true",
        help="engines: parameters without a row in the file keep their component defaults "
        "(listed on stderr) instead of an error",
    )
    p.add_argument("--progress", action="store_true", help="engines: report each point")
    p.set_defaults(func=cmd_steady)

    p = sub.add_parser("simulate", help="transient simulation, results to CSV")
    p.add_argument("model")
    p.add_argument("--duration", type=float, default=1.0, help="[s]")
    p.add_argument("--points", type=int, default=101)
    p.add_argument("--set", nargs="*", metavar="NAME=VALUE")
    p.add_argument("--outputs", nargs="*")
    p.add_argument("--out")
    p.add_argument(
        "--load-step",
        nargs="*",
        metavar="FROM:TO@T",
        help="engines: load steps, e.g. 50:75@2 (from 50 to 75 %% at t = 2 s)",
    )
    p.add_argument("--ambient-temperature", type=float, help="engines: ambient temperature [K]")
    p.add_argument("--params", help="engines: parameter file")
    p.set_defaults(func=cmd_simulate)
