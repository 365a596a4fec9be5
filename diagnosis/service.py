"""Diagnosis of recordings and training/evaluation of the classifiers, as the command line
runs them (``seatwin diagnose``); JSON-ready results (docs/diagnosis.md).

- :func:`diagnose_model_based` — every row by the model-based method;
- :func:`diagnose_svm` — every row by the trained classifiers in the paper's order: detection,
  then identification of the anomalous rows, then isolation by the identified valve;
- :func:`train_all` / :func:`evaluate_all` — the tasks of a dataset, with confusion-matrix PNGs.
"""

from __future__ import annotations

import html
import json
import time
from pathlib import Path

import numpy as np
import pandas as pd
from seatwin.models.recordings import Recordings

from .svm import Task, confusion_png, evaluate_task, load_model, save_model, train_task


def diagnose_model_based(model, rec: Recordings, progress: bool = False, **options) -> list[dict]:
    """JSON rows of the model-based diagnosis (``model``: a FaultModel)."""
    from .model_based import ModelDiagnoser

    diag = ModelDiagnoser(model, **options)
    unit = getattr(model, "severity_unit", "")
    out = []
    for d in diag.diagnose(rec, progress=progress):
        row = d.as_dict(model.location_name, unit)
        row["seconds"] = d.seconds
        out.append(row)
    return out


def _proba(pipeline, X: pd.DataFrame):
    """Predicted class and its probability (Platt scaling when the pipeline has it)."""
    pred = pipeline.predict(X)
    if hasattr(pipeline, "predict_proba"):
        try:
            p = pipeline.predict_proba(X)
            classes = list(pipeline.classes_)
            conf = np.array([p[i, classes.index(c)] for i, c in enumerate(pred)])
            return pred, conf, p, classes
        except AttributeError:  # SVC without probability=True
            pass
    return pred, np.full(len(pred), np.nan), None, list(pipeline.classes_)


def diagnose_svm(
    rec: Recordings,
    folder: str | Path,
    tasks: dict[str, Task],
    location_name: str = "cylinder",
    isolation: dict[str, str] | None = None,
    healthy: str = "healthy",
) -> list[dict]:
    """JSON rows of the classifiers' diagnosis (models of ``seatwin diagnose train`` in
    ``folder``). ``isolation``: {fault: isolation task} (the engine's ``ev_leak`` ->
    ``isolation_ev``); a fault without one (the combined leak) gets no location."""
    table = pd.concat([rec.conditions, rec.values], axis=1)

    def features(meta):
        lacking = [f for f in meta["features"] if f not in table.columns]
        if lacking:
            raise KeyError(
                f"the recordings lack {lacking}, which the classifier {meta['task']!r} was "
                "trained on: record them or train on the recorded channels"
            )
        return table[meta["features"]].astype(float)

    det, det_meta = load_model(folder, "detection")
    cond, cond_p, _, _ = _proba(det, features(det_meta))
    rows = [
        {
            "id": i.item() if hasattr(i, "item") else i,
            "condition": str(c),
            "fault": None,
            location_name: None,
            "severity_mm": None,
            "severity_sigma_mm": None,
            "confidence": float(p),
            "alternatives": [],
        }
        for i, c, p in zip(rec.ids, cond, cond_p, strict=True)
    ]
    anomalous = [k for k, r in enumerate(rows) if r["condition"] != healthy]
    if anomalous:
        ident, ident_meta = load_model(folder, "identification")
        X = features(ident_meta).iloc[anomalous]
        fault, fault_p, P, classes = _proba(ident, X)
        for j, k in enumerate(anomalous):
            rows[k]["fault"] = None if fault[j] == healthy else str(fault[j])
            rows[k]["confidence"] *= float(fault_p[j])
            if P is not None:
                rows[k]["alternatives"] = [
                    {"fault": c, location_name: None, "probability": float(P[j, m])}
                    for m, c in sorted(enumerate(classes), key=lambda t: -P[j, t[0]])
                    if c != fault[j]
                ][:3]
        for f, task_name in (isolation or {}).items():
            ks = [k for k in anomalous if rows[k]["fault"] == f]
            if not ks:
                continue
            iso, iso_meta = load_model(folder, task_name)
            loc, loc_p, _, _ = _proba(iso, features(iso_meta).iloc[ks])
            for j, k in enumerate(ks):
                rows[k][location_name] = int(float(loc[j]))
                rows[k]["confidence"] *= float(loc_p[j])
    return rows


def train_all(
    rec: Recordings,
    version: str,
    tasks: dict[str, Task],
    out: str | Path,
    seed: int = 0,
    n_jobs: int = 1,
    param_grid: dict | None = None,
    progress=print,
    search_rows: int | None = None,
) -> list[dict]:
    """Train every task, save ``<task>.skops``/``.json`` and ``<task>_confusion.png`` in
    ``out``; ``summary.json`` beside them. Tasks whose rows the dataset lacks are reported and
    skipped. ``search_rows``: the grid search's sample of the training rows
    (:func:`~seatwin.diagnosis.svm.train_task`)."""
    out = Path(out)
    summary = []
    for name, task in tasks.items():
        t0 = time.perf_counter()
        try:
            pipe, result, _ = train_task(
                rec, task, seed=seed, param_grid=param_grid, n_jobs=n_jobs,
                search_rows=search_rows, probabilities=True,
            )  # fmt: skip
        except (KeyError, ValueError) as err:
            summary.append({"task": name, "skipped": str(err)})
            progress(f"{name}: skipped ({err})")
            continue
        save_model(pipe, result, out, version)
        confusion_png(result, out / f"{name}_confusion.png")
        row = result.as_dict()
        row["seconds_total"] = time.perf_counter() - t0
        summary.append(row)
        paper = f" (paper {100 * task.paper_accuracy:.1f} %)" if task.paper_accuracy else ""
        progress(
            f"{name}: accuracy {100 * result.accuracy:.1f} %{paper} on {result.n_test} test rows, "
            f"{result.n_train} training rows, {result.train_seconds:.1f} s"
        )
    (out / "summary.json").write_text(
        json.dumps({"dataset_version": version, "tasks": summary}, indent=2, default=float)
    )
    return summary


def evaluate_all(
    rec: Recordings, folder: str | Path, tasks: dict[str, Task], report: str | Path | None = None
) -> list[dict]:
    """Scores of the saved classifiers on every row of a dataset (data they have not seen)."""
    rows = []
    for name, task in tasks.items():
        try:
            pipe, meta = load_model(folder, name)
        except FileNotFoundError as err:
            rows.append({"task": name, "skipped": str(err)})
            continue
        try:
            result = evaluate_task(pipe, rec, task, meta["features"])
        except (KeyError, ValueError) as err:
            rows.append({"task": name, "skipped": str(err)})
            continue
        row = result.as_dict()
        row["trained_on"] = meta.get("dataset_version")
        rows.append(row)
        if report is not None:
            confusion_png(result, Path(report) / f"{name}_confusion.png")
    return rows


def html_report(folder: str | Path, title: str, rows: list[dict], extra: str = "") -> Path:
    """A plain HTML page of diagnosed rows (``index.html``) and ``diagnosis.json``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "diagnosis.json").write_text(json.dumps(rows, indent=2, default=float))
    keys = [k for k in (rows[0] if rows else {}) if k != "alternatives"]
    head = "".join(f"<th>{html.escape(str(k))}</th>" for k in keys)

    def cell(v):
        if isinstance(v, float):
            return f"{v:.4g}"
        if isinstance(v, list):
            return ", ".join(f"{x:.4g}" if isinstance(x, float) else str(x) for x in v)
        return "" if v is None else str(v)

    body = "\n".join(
        "<tr>" + "".join(f"<td>{html.escape(cell(r.get(k)))}</td>" for k in keys) + "</tr>"
        for r in rows
    )
    page = (
        f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
        "<style>body{font-family:sans-serif}table{border-collapse:collapse}"
        "td,th{border:1px solid #ccc;padding:2px 6px;font-size:13px}</style></head><body>"
        f"<h1>{html.escape(title)}</h1>{extra}<table><tr>{head}</tr>\n{body}</table>"
        "</body></html>"
    )
    path = folder / "index.html"
    path.write_text(page)
    return path
