"""Diagnosis benchmark: the model-based method's time per recording, and both methods'
accuracies in distribution and on shifted data.

    python benchmarks/bench_diagnosis.py [--work DIR] [--draws K] [--model-rows N]
                                         [--dataset DIR] [--json]
    python benchmarks/bench_diagnosis.py --quick [--work DIR] [--json]
    python benchmarks/bench_diagnosis.py --model-dataset DIR [--model-case DG3|DG2]
                                         [--model-rows N] [--seed S]

``--quick`` times the model-based method alone: the 10 rows of :data:`QUICK` (every set:
loads 50-100 %, ambient 298-313 K, healthy and exhaust / intake leaks of 0.1-0.7 mm; their
noise-free points solved into ``WORK/points_quick.csv``), diagnosed in a new engine with the
default options (as ``seatwin diagnose``), twice: the first noise draw of every row, then the
second. It prints the seconds of every row and their median and range per pass (the first
pass solves the anchors its rows start from, the second meets them solved).

Without ``--dataset`` it generates a REDUCED engine dataset itself (resumable: the solved
noise-free points are appended to ``WORK/points.csv`` as they come):

- in distribution: loads 50 / 75 / 100 %, ambient 298.15 / 308.15 K (25 / 35 degC), healthy
  and exhaust / intake valve leaks of 0.1 / 0.3 / 0.5 mm on each of the 8 cylinders (the leak
  of cylinder k is the rotated leak of the first cylinder in the firing order:
  ``Engine.steady``);
- shifted: ambient 313.15 and 318.15 K (40 and 45 degC) at 75 % with 0.3 mm leaks; severities
  0.2 / 0.4 / 0.7 mm
  at 75 % and 303.15 K; loads 60 and 90 % at 303.15 K with 0.3 mm leaks;

then ``K`` noise draws per point at each sensor's declared uncertainty (healthy points get
more draws so that the detection classes are balanced). The 25 % load (the slow case of
docs/engine.md), the combined leak and the paper's Latin hypercube in ambient temperature are
left out: the full dataset of ``seatwin dataset`` (``--dataset DIR``) replaces it for the SVM
part. The classifiers are trained on the in-distribution rows (the paper's tasks with a
quarter of the rows as test set, reduced) and evaluated on the held-out rows and on each
shifted set; the model-based method diagnoses ``N`` rows of each set (isolation: fault and
cylinder right; severity error for leaks of 0.3 mm and more).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

os.environ.setdefault("SEATWIN_COMPILE_MAX_OPS", "100000")

CHANNELS = [
    "TC_RPM",
    "Exh_T",
    "Exh_T_after_turbine",
    "CA_P",
    "CA_T",
    "FOC",
    *(f"Pmax_cyl{k}" for k in range(1, 9)),
    *(f"Exh_T_cyl{k}" for k in range(1, 9)),
]
IN_LOADS, IN_AMB, IN_SEV = (50.0, 75.0, 100.0), (298.15, 308.15), (0.1, 0.3, 0.5)
SHIFTS = {
    "ambient_40C": [(75.0, 313.15, (0.3,))],
    "ambient_45C": [(75.0, 318.15, (0.3,))],
    "severity_0.2_0.4_0.7": [(75.0, 303.15, (0.2, 0.4, 0.7))],
    "load_60_90": [(60.0, 303.15, (0.3,)), (90.0, 303.15, (0.3,))],
}
VALVES = {"ev_leak": "ev.leak_lift", "iv_leak": "iv.leak_lift"}


def design() -> list[dict]:
    """Every noise-free point: set, load, ambient, fault, cylinder, severity [mm]."""
    pts = []
    blocks = [("in", load, amb, IN_SEV) for load in IN_LOADS for amb in IN_AMB]
    blocks += [(name, *b) for name, bs in SHIFTS.items() for b in bs]
    for set_name, load, amb, sevs in blocks:
        pts.append(dict(set=set_name, load_pct=load, ambient_T=amb, fault="", cylinder=0, mm=0.0))
        for fault in VALVES:
            for mm in sevs:
                for k in range(1, 9):
                    pts.append(
                        dict(
                            set=set_name,
                            load_pct=load,
                            ambient_T=amb,
                            fault=fault,
                            cylinder=k,
                            mm=mm,
                        )
                    )
    return pts


def key(p) -> str:
    return f"{p['set']}|{p['load_pct']}|{p['ambient_T']}|{p['fault']}|{p['cylinder']}|{p['mm']}"


#: the rows of ``--quick``, in this order: (set, load [%], ambient [K], fault, cylinder, leak [mm])
#: of every set, one noise draw each
QUICK = [
    ("in", 75.0, 308.15, "ev_leak", 5, 0.3),
    ("in", 50.0, 298.15, "iv_leak", 2, 0.5),
    ("in", 75.0, 298.15, "", 0, 0.0),
    ("severity_0.2_0.4_0.7", 75.0, 303.15, "ev_leak", 3, 0.7),
    ("load_60_90", 60.0, 303.15, "ev_leak", 1, 0.3),
    ("in", 100.0, 308.15, "iv_leak", 8, 0.3),
    ("ambient_40C", 75.0, 313.15, "iv_leak", 6, 0.3),
    ("in", 50.0, 308.15, "ev_leak", 4, 0.1),
    ("load_60_90", 90.0, 303.15, "", 0, 0.0),
    ("in", 75.0, 298.15, "iv_leak", 7, 0.3),
]


def quick_design() -> list[dict]:
    names = ("set", "load_pct", "ambient_T", "fault", "cylinder", "mm")
    return [dict(zip(names, q, strict=True)) for q in QUICK]


def generate(engine, work: Path, points=None, name: str = "points.csv") -> pd.DataFrame:
    """Solve every design point (default: :func:`design`) not yet in ``work/<name>``
    (appended one by one)."""
    from seatwin.models.recordings import flatten_outputs
    from tqdm import tqdm

    path = work / name
    done = pd.read_csv(path) if path.exists() else pd.DataFrame()
    have = set(done["key"]) if len(done) else set()
    todo = [p for p in (design() if points is None else points) if key(p) not in have]
    t0 = time.perf_counter()
    for p in tqdm(todo, desc="engine points", file=sys.stderr):
        over = {f"unit{p['cylinder']}.{VALVES[p['fault']]}": p["mm"] * 1e-3} if p["fault"] else {}
        t = time.perf_counter()
        pt = engine.steady(p["load_pct"], p["ambient_T"], over)
        out = flatten_outputs(pt.outputs)
        row = {
            "key": key(p),
            **p,
            "seconds": time.perf_counter() - t,
            **{c: out[c] for c in CHANNELS},
        }
        pd.DataFrame([row]).to_csv(path, mode="a", header=not path.exists(), index=False)
    if todo:
        print(f"solved {len(todo)} points in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return pd.read_csv(path)


def noisy(points: pd.DataFrame, schema, draws: int, seed: int) -> pd.DataFrame:
    """Recordings rows: ``draws`` noise draws per point (healthy: 16 x as many, the leaks of
    one condition being 2 valves x 8 cylinders x the severities), seeded by the point's key."""
    rows = []
    for p in points.itertuples(index=False):
        n = draws * (16 if not isinstance(p.fault, str) or not p.fault else 1)
        h = int(hashlib.sha256(f"{seed}|{p.key}".encode()).hexdigest()[:12], 16)
        rng = np.random.default_rng(h)
        cond = pd.DataFrame({"load_pct": [p.load_pct]})
        sig = np.array([schema.channel(c).sigma_for(cond)[0] for c in CHANNELS])
        true = np.array([getattr(p, c) for c in CHANNELS])
        healthy = not isinstance(p.fault, str) or not p.fault
        for d in range(n):
            y = true + rng.normal(0.0, sig)
            for case in ("DG1", "DG2", "DG3"):
                if case == "DG3" and healthy:
                    continue
                rows.append(
                    {
                        "id": f"{p.key}|{d}|{case}",
                        "load_pct": p.load_pct,
                        "ambient_T": p.ambient_T,
                        **dict(zip(CHANNELS, y, strict=True)),
                        "condition": "healthy" if healthy else "anomalous",
                        "fault": None if healthy else p.fault,
                        "cylinder": None if healthy else int(p.cylinder),
                        "ev_leak_mm": p.mm if p.fault == "ev_leak" else 0.0,
                        "iv_leak_mm": p.mm if p.fault == "iv_leak" else 0.0,
                        "case": case,
                        "class": "healthy" if healthy else f"{p.fault}@{int(p.cylinder)}",
                        "sample": d,
                        "seed": seed,
                        "converged": True,
                        "message": p.set,  # which set the row belongs to (reduced dataset)
                    }
                )
    return pd.DataFrame(rows)


PAPER_CHANNELS = ["TC_RPM", "Exh_T", "CA_P", "CA_T", "FOC", *(f"Pmax_cyl{k}" for k in range(1, 9))]


def isolability_report(fm, work: Path, as_json: bool) -> int:
    """Which valve leaks of 0.3 mm the paper's channels tell apart at 75 % and 308.15 K, and
    which further channel separates the pairs they cannot (threshold 3: a 3-sigma residual)."""
    from seatwin.diagnosis.model_based import ModelDiagnoser, isolability_table

    diag = ModelDiagnoser(fm)
    t = time.perf_counter()
    cands = [c for c in CHANNELS if c not in PAPER_CHANNELS] + ["air_mass_flow", "Pmax"]
    table = isolability_table(
        diag,
        {"load_pct": 75.0, "ambient_T": 308.15},
        PAPER_CHANNELS,
        cands,
        0.3,
        3.0,
        secant=True,
    )
    table.to_csv(work / "isolability_75pct.csv", index=False)
    bad = table[~table["isolable"]]
    out = {
        "pairs": len(table),
        "not_isolable": len(bad),
        "seconds": time.perf_counter() - t,
        "not_isolable_pairs": bad[
            ["a", "b", "cos", "distance", "extra_channel", "distance_with_extra"]
        ].to_dict(orient="records"),
        "closest_isolable": table[table["isolable"]]
        .nsmallest(5, "distance")[["a", "b", "distance"]]
        .to_dict(orient="records"),
    }
    print(json.dumps(out, indent=None if as_json else 2, default=float))
    return 0


def quick_report(params, work: Path, seed: int, as_json: bool) -> int:
    """The model-based method on the :data:`QUICK` rows in a new engine (as ``seatwin
    diagnose`` in a new process, default options), twice: the first noise draw of every row,
    then the second (the points its first pass solved are there: what the rows of a longer
    recording meet). Seconds per row, median and range of each pass."""
    import gc

    from seatwin.diagnosis.engine_faults import EngineFaultModel
    from seatwin.diagnosis.model_based import ModelDiagnoser
    from seatwin.models.engine_model import W8L50DF, Engine
    from seatwin.models.recordings import recordings_from_frame

    gen = Engine(W8L50DF, parameter_file=params)
    points = generate(gen, work, quick_design(), "points_quick.csv")
    schema = EngineFaultModel(gen, W8L50DF).schema
    del gen  # its solved points must not start the diagnosis
    gc.collect()
    order = {key(p): i for i, p in enumerate(quick_design())}
    frame = noisy(points[points["key"].isin(order)], schema, 2, seed)
    healthy = frame["condition"] == "healthy"
    case = frame["case"].where(~healthy, frame["case"].replace({"DG1": "DG3", "DG3": "-"}))
    frame = frame[(frame["sample"] <= 1) & (case == "DG3")]  # DG1 of a healthy point
    ids = zip(frame["sample"], frame["id"], strict=True)
    rank = [(s, order[i.rsplit("|", 2)[0]]) for s, i in ids]
    frame = frame.iloc[sorted(range(len(frame)), key=lambda i: rank[i])].reset_index(drop=True)
    rec = recordings_from_frame(frame, schema, "quick rows")
    t = time.perf_counter()
    fm = EngineFaultModel(Engine(W8L50DF, parameter_file=params), W8L50DF)
    print(f"engine built in {time.perf_counter() - t:.1f} s", file=sys.stderr)
    diag = ModelDiagnoser(fm)
    rows = []
    for i, row in enumerate(frame.itertuples(index=False)):
        cond = {"load_pct": float(row.load_pct), "ambient_T": float(row.ambient_T)}
        d = diag.diagnose_row(
            cond, rec.values.iloc[i][CHANNELS], rec.sigma.iloc[i][CHANNELS], row.id
        )
        js = d.as_dict("cylinder", "mm")
        leak = row.condition != "healthy"
        out = {
            "id": row.id,
            "pass": int(row.sample) + 1,
            "set": row.message,
            "true": f"{row.fault}@{int(row.cylinder)}" if leak else "healthy",
            "true_mm": row.ev_leak_mm + row.iv_leak_mm,
            "diagnosis": f"{js['fault']}@{js['cylinder']}" if js["fault"] else js["condition"],
            "severity_mm": js["severity_mm"],
            "severity_sigma_mm": js["severity_sigma_mm"],
            "confidence": js["confidence"],
            "chi2_best": float(d.best.chi2),
            "alternatives": js["alternatives"],
            "evaluations": sum(f.evaluations for f in d.fits),
            "seconds": d.seconds,
        }
        rows.append(out)
        print(f"row {i + 1}: {out['seconds']:.2f} s  {out}", file=sys.stderr)
    pd.DataFrame(rows).to_csv(work / "model_based_quick.csv", index=False)

    def spread(x):
        x = np.asarray(x, float)
        return {"median": float(np.median(x)), "min": float(np.min(x)), "max": float(np.max(x))}

    report: dict = {"rows": len(rows)}
    for k in (1, 2):
        sec = [r["seconds"] for r in rows if r["pass"] == k]
        report[f"pass{k}_seconds_per_row"] = [round(float(v), 2) for v in sec]
        report[f"pass{k}"] = spread(sec)
    report["all_rows"] = spread([r["seconds"] for r in rows])
    report["isolated"] = (
        f"{sum(r['diagnosis'] == r['true'] for r in rows)}/{len(rows)} (fault and cylinder, "
        "or healthy)"
    )
    (work / "report_quick.json").write_text(json.dumps({**report, "diagnoses": rows}, indent=2))
    print(json.dumps(report, indent=None if as_json else 2, default=float))
    return 0


def dataset_report(
    params, dataset: Path, work: Path, n_rows: int, seed: int, as_json, case: str = "DG3"
) -> int:
    """The model-based method on rows of a full dataset, drawn with ``seed`` and diagnosed in
    one new engine in the drawn order (a recording of mixed loads: the anchors of every load
    are solved as the rows need them) from the measured (noisy) :data:`CHANNELS`:

    - ``case`` DG3: ``n_rows`` DG3 rows (exhaust and intake leaks of 0.3 and 0.5 mm on every
      cylinder, the four loads, ambient 25-35 degC) and ``n_rows // 4`` healthy DG1 rows;
    - ``case`` DG2: ``n_rows`` DG2 rows (healthy, exhaust, intake and combined leaks of
      0.1-0.6 mm on cylinder 1: the identification task's rows).

    Isolation accuracy (fault and cylinder), the fault alone (identification), healthy rows
    right, severity errors, seconds per row; each row is appended to
    ``WORK/model_dataset_<case>.csv`` as it is diagnosed, and a rerun skips the rows there."""
    from seatwin.diagnosis.engine_faults import EngineFaultModel
    from seatwin.diagnosis.model_based import ModelDiagnoser
    from seatwin.models.engine_model import W8L50DF, Engine

    root = dataset / "dataset" if (dataset / "dataset").is_dir() else dataset
    labels = ["id", "load_pct", "ambient_T", "condition", "fault", "cylinder"]
    labels += ["ev_leak_mm", "iv_leak_mm"]

    def read(case):
        files = sorted((root / f"case={case}").rglob("*.parquet"))
        if not files:
            raise SystemExit(f"no Parquet files under {root / f'case={case}'}")
        return pd.concat([pd.read_parquet(f, columns=labels + CHANNELS) for f in files])

    rng = np.random.default_rng(seed)
    if case == "DG2":
        rows = read("DG2")
        pick = rows.iloc[rng.choice(len(rows), size=min(n_rows, len(rows)), replace=False)]
    elif case == "DG3":
        dg3, dg1 = read("DG3"), read("DG1")
        leaks = dg3[dg3["condition"] != "healthy"]
        healthy = dg1[dg1["condition"] == "healthy"]
        pick = pd.concat(
            [
                leaks.iloc[rng.choice(len(leaks), size=min(n_rows, len(leaks)), replace=False)],
                healthy.iloc[
                    rng.choice(len(healthy), size=min(n_rows // 4, len(healthy)), replace=False)
                ],
            ]
        )
    else:
        raise SystemExit(f"--model-case must be DG2 or DG3, got {case!r}")
    pick = pick.iloc[rng.permutation(len(pick))].reset_index(drop=True)
    out_path = work / ("model_dataset.csv" if case == "DG3" else f"model_dataset_{case}.csv")
    done = pd.read_csv(out_path) if out_path.exists() else pd.DataFrame()
    done_ids = set(done["id"]) if len(done) else set()
    t = time.perf_counter()
    fm = EngineFaultModel(Engine(W8L50DF, parameter_file=params), W8L50DF)
    print(f"engine built in {time.perf_counter() - t:.1f} s", file=sys.stderr)
    diag = ModelDiagnoser(fm)
    for i, row in enumerate(pick.itertuples(index=False)):
        if row.id in done_ids:
            continue
        cond = {"load_pct": float(row.load_pct), "ambient_T": float(row.ambient_T)}
        frame = pd.DataFrame({"load_pct": [row.load_pct]})
        sigma = pd.Series({c: fm.schema.channel(c).sigma_for(frame)[0] for c in CHANNELS})
        values = pd.Series({c: float(getattr(row, c)) for c in CHANNELS})
        d = diag.diagnose_row(cond, values, sigma, row.id)
        js = d.as_dict("cylinder", "mm")
        leak = row.condition != "healthy"
        out = {
            "order": i,
            "id": row.id,
            "load_pct": row.load_pct,
            "ambient_T": row.ambient_T,
            "true": f"{row.fault}@{int(row.cylinder)}" if leak else "healthy",
            "true_mm": row.ev_leak_mm + row.iv_leak_mm,
            "diagnosis": f"{js['fault']}@{js['cylinder']}" if js["fault"] else js["condition"],
            "severity_mm": js["severity_mm"] if not isinstance(js["severity_mm"], list) else None,
            "severity_sigma_mm": (
                js["severity_sigma_mm"] if not isinstance(js["severity_sigma_mm"], list) else None
            ),
            "confidence": js["confidence"],
            "seconds": d.seconds,
        }
        pd.DataFrame([out]).to_csv(out_path, mode="a", header=not out_path.exists(), index=False)
        print(f"row {i + 1}/{len(pick)}: {out}", file=sys.stderr)
    res = pd.read_csv(out_path).sort_values("order")
    anom = res[res["true"] != "healthy"]
    # the isolated one-valve leaks of 0.3 mm and more (a combined leak's two severities are
    # not in the table)
    big = anom[(anom["diagnosis"] == anom["true"]) & (anom["true_mm"] >= 0.3)]
    err = (big["severity_mm"].astype(float) - big["true_mm"]).abs().dropna()
    sec = res["seconds"].to_numpy(float)
    later = sec[len(sec) // 4 :]
    report = {
        "rows": len(res),
        "case": case,
        "isolation_accuracy": float((anom["diagnosis"] == anom["true"]).mean()),
        "fault_accuracy": float(
            (res["diagnosis"].str.split("@").str[0] == res["true"].str.split("@").str[0]).mean()
        ),
        "isolation_by_load": {
            float(k): float((g["diagnosis"] == g["true"]).mean())
            for k, g in anom.groupby("load_pct")
        },
        "healthy_right": f"{int((res[res['true'] == 'healthy']['diagnosis'] == 'healthy').sum())}"
        f"/{int((res['true'] == 'healthy').sum())}",
        "severity_abs_error_max_mm": float(err.max()) if len(err) else None,
        "severity_within_0.05mm": float((err <= 0.05).mean()) if len(err) else None,
        "seconds_per_row": {
            "median": float(np.median(sec)),
            "mean": float(np.mean(sec)),
            "max": float(np.max(sec)),
            "median_after_first_quarter": float(np.median(later)),
            "mean_after_first_quarter": float(np.mean(later)),
        },
        "misses": anom[anom["diagnosis"] != anom["true"]][
            ["id", "true", "diagnosis", "confidence"]
        ].to_dict("records"),
    }
    out_json = work / f"report_model_dataset_{case}.json"
    out_json.write_text(json.dumps(report, indent=2, default=float))
    print(json.dumps(report, indent=None if as_json else 2, default=float))
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--work", default="benchmarks/out/diagnosis")
    ap.add_argument("--draws", type=int, default=3)
    ap.add_argument("--model-rows", type=int, default=12, help="rows per set, model-based")
    ap.add_argument("--dataset", help="a full dataset for the SVM part (seatwin dataset)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--skip-model", action="store_true", help="the classifiers only")
    ap.add_argument("--skip-svm", action="store_true", help="the model-based method only")
    ap.add_argument(
        "--model-sets", nargs="*", help="sets the model-based method diagnoses (default: all)"
    )
    ap.add_argument(
        "--isolability",
        action="store_true",
        help="only the isolability table at 75 %% and 308.15 K (the paper's channels; the "
        "per-cylinder exhaust temperatures and the rest as candidate channels)",
    )
    ap.add_argument(
        "--model-dataset",
        metavar="DIR",
        help="only the model-based method on rows of a full dataset (seatwin dataset): "
        "--model-rows DG3 leak rows and a quarter as many healthy DG1 rows, drawn with --seed, "
        "diagnosed in one new engine in the drawn order (resumable: WORK/model_dataset.csv)",
    )
    ap.add_argument(
        "--model-case",
        default="DG3",
        choices=("DG2", "DG3"),
        help="--model-dataset: the isolation rows (DG3 and healthy DG1) or the identification "
        "rows (DG2)",
    )
    ap.add_argument(
        "--quick",
        action="store_true",
        help="only the model-based method on the 10 rows of QUICK, two noise draws each "
        "(their points solved into WORK/points_quick.csv), in a new engine: seconds per row, "
        "median and range",
    )
    args = ap.parse_args(argv)
    from seatwin.diagnosis.engine_faults import EngineFaultModel
    from seatwin.diagnosis.engine_tasks import engine_tasks
    from seatwin.diagnosis.model_based import ModelDiagnoser
    from seatwin.diagnosis.service import train_all
    from seatwin.diagnosis.svm import confusion_png, evaluate_task, load_model
    from seatwin.models.engine_model import W8L50DF, Engine
    from seatwin.models.recordings import recordings_from_frame

    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    params = W8L50DF / "parameters_calibrated.csv"
    if args.quick:
        return quick_report(params if params.exists() else None, work, args.seed, args.json)
    if args.model_dataset:
        return dataset_report(
            params if params.exists() else None,
            Path(args.model_dataset),
            work,
            args.model_rows,
            args.seed,
            args.json,
            args.model_case,
        )
    t = time.perf_counter()
    engine = Engine(W8L50DF, parameter_file=params if params.exists() else None)
    print(f"engine built in {time.perf_counter() - t:.1f} s", file=sys.stderr)
    fm = EngineFaultModel(engine, W8L50DF)
    schema = fm.schema
    if args.isolability:
        return isolability_report(fm, work, args.json)
    points = generate(engine, work)
    report: dict = {"reduced": args.dataset is None, "points": len(points)}
    leak_pts = points[points["fault"].fillna("") != ""]
    report["seconds_per_point_median"] = float(np.median(points["seconds"]))
    report["seconds_per_leak_point_median"] = float(np.median(leak_pts["seconds"]))
    frame = noisy(points, schema, args.draws, args.seed)
    rec_all = recordings_from_frame(frame, schema, "reduced dataset")
    sets = frame["message"]
    for name in ("in", *SHIFTS):  # each set as a dataset (seatwin diagnose evaluate --dataset)
        target = work / f"rows_{name}.parquet"
        if not target.exists():
            frame[sets == name].to_parquet(target, index=False)

    # ---------------------------------------------------------------- SVM
    tasks = engine_tasks(8)
    models = work / "classifiers"
    if args.skip_svm:
        pass
    elif args.dataset:
        from seatwin.diagnosis.svm import load_dataset

        train_rec, version = load_dataset(args.dataset, schema)
    else:
        train_rec, version = rec_all.subset((sets == "in").to_numpy()), "reduced-bench"
    if not args.skip_svm:
        t = time.perf_counter()
        summary = train_all(
            train_rec,
            version,
            tasks,
            models,
            seed=args.seed,
            progress=lambda s: print(s, file=sys.stderr),
        )
        report["svm_train_seconds"] = time.perf_counter() - t
        report["svm"] = {"in_distribution": {s["task"]: s.get("accuracy") for s in summary}}
        report["svm_paper"] = {n: t.paper_accuracy for n, t in tasks.items()}
        report["svm_test_rows"] = {s["task"]: s.get("n_test") for s in summary}
        for name in SHIFTS:
            sub = rec_all.subset((sets == name).to_numpy())
            accs = {}
            for tname, task in tasks.items():
                try:
                    pipe, meta = load_model(models, tname)
                    r = evaluate_task(pipe, sub, task, meta["features"])
                except (FileNotFoundError, KeyError, ValueError) as err:
                    accs[tname] = f"skipped: {err}"
                    continue
                accs[tname] = r.accuracy
                confusion_png(r, work / f"shift_{name}_{tname}.png")
            report["svm"][name] = accs

    # ---------------------------------------------------------------- model-based
    if args.skip_model:
        (work / "report_svm.json").write_text(json.dumps(report, indent=2, default=float))
        print(json.dumps(report, indent=None if args.json else 2, default=float))
        return 0
    diag = ModelDiagnoser(fm)  # the default options, as `seatwin diagnose`
    rng = np.random.default_rng(args.seed)
    mb = {}
    times = []
    res_path = work / "model_based.csv"
    done = pd.read_csv(res_path) if res_path.exists() else pd.DataFrame()
    done_ids = set(done["id"]) if len(done) else set()
    for name in args.model_sets or ("in", *SHIFTS):
        ids = frame.index[(sets == name) & (frame["case"] == "DG3")].to_numpy()
        pick = rng.choice(ids, size=min(args.model_rows, len(ids)), replace=False)
        healthy_ids = frame.index[
            (sets == name) & (frame["case"] == "DG1") & (frame["condition"] == "healthy")
        ].to_numpy()
        pick = np.concatenate(
            [pick, rng.choice(healthy_ids, size=min(2, len(healthy_ids)), replace=False)]
        )
        for i in pick:
            row = frame.loc[i]
            if row["id"] in done_ids:
                continue
            cond = {"load_pct": float(row.load_pct), "ambient_T": float(row.ambient_T)}
            d = diag.diagnose_row(
                cond, row[CHANNELS].astype(float), rec_all.sigma.loc[row["id"], CHANNELS], row["id"]
            )
            js = d.as_dict("cylinder", "mm")
            true_mm = row.ev_leak_mm + row.iv_leak_mm
            out = {
                "id": row["id"],
                "set": name,
                "true_fault": row["fault"] or "",
                "true_cylinder": row["cylinder"],
                "true_mm": true_mm,
                "condition": js["condition"],
                "fault": js["fault"] or "",
                "cylinder": js["cylinder"],
                "severity_mm": js["severity_mm"],
                "severity_sigma_mm": js["severity_sigma_mm"],
                "confidence": js["confidence"],
                "seconds": d.seconds,
            }
            pd.DataFrame([out]).to_csv(
                res_path, mode="a", header=not res_path.exists(), index=False
            )
            print(f"{name}: {out}", file=sys.stderr)
    res = pd.read_csv(res_path)
    for name, g in res.groupby("set"):
        anom = g[g["true_fault"].fillna("") != ""]
        ok = (anom["fault"].fillna("") == anom["true_fault"]) & (
            anom["cylinder"] == anom["true_cylinder"]
        )
        # severities of the isolated leaks of 0.3 mm and more (a combined-fault verdict has
        # two severities and no error against one)
        big = anom[ok & (anom["true_mm"] >= 0.3)]
        err = (big["severity_mm"].astype(float) - big["true_mm"]).abs()
        healthy = g[g["true_fault"].fillna("") == ""]
        mb[name] = {
            "rows": len(g),
            "isolation_accuracy": float(ok.mean()) if len(anom) else None,
            "healthy_correct": f"{int((healthy['condition'] == 'healthy').sum())}/{len(healthy)}",
            "severity_abs_error_max_mm": float(err.max()) if len(err) else None,
            "severity_within_0.05mm": float((err <= 0.05).mean()) if len(err) else None,
            "misses": [
                f"{r.true_fault}@{int(r.true_cylinder)} {r.true_mm:g} mm -> "
                f"{r.fault or r.condition}@{r.cylinder}"
                for r in anom[~ok].fillna({"fault": ""}).itertuples(index=False)
            ],
        }
        times.extend(g["seconds"].tolist())
    report["model_based"] = mb
    report["model_seconds_per_row"] = {
        "median": float(np.median(times)),
        "min": float(np.min(times)),
        "max": float(np.max(times)),
    }
    (work / "report.json").write_text(json.dumps(report, indent=2, default=float))
    if args.json:
        print(json.dumps(report, default=float))
    else:
        print(json.dumps(report, indent=2, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
