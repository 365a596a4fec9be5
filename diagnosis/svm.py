"""Data-driven diagnosis as the seed paper (Section 5.5): support vector machines with an RBF
kernel, hyperparameters by grid search with five-fold cross-validation, one-versus-one for
several classes (scikit-learn's SVC).

A :class:`Task` says which rows of a labelled recordings table a classifier learns from and
which label column it predicts; the tasks of a machine (the engine's detection, identification
and isolation) are data (:data:`seatwin.diagnosis.engine_tasks.ENGINE_TASKS`), nothing here
names one. Features are the conditions and the recorded channels a task lists (in the
channels' units); every pipeline scales them (StandardScaler) before the SVC.

Trained models are saved with skops (``.skops``: loading checks every type against a list and
executes no code from the file; never pickle) with a JSON sidecar holding the features, the
classes, the dataset's version and the scores.
"""

from __future__ import annotations

import hashlib
import json
import time
import warnings
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd
from seatwin.models.recordings import Recordings, RecordingSchema, read_recordings

#: hyperparameter grid of the 5-fold search (C and the RBF width gamma = 1 / (2 sigma^2),
#: Eq. 7 of the paper; "scale" is 1 / (n_features var(X)) = 1 / n_features after scaling)
PARAM_GRID = {"svc__C": [1.0, 10.0, 100.0, 1000.0], "svc__gamma": ["scale", 0.01, 0.1, 1.0]}
#: a wider grid (``--grid wide``): on the full engine designs the paper's grid picks its largest
#: C for detection and identification, and the cross-validated accuracy still rises to C = 1e6
#: with gamma 3e-4 (docs/diagnosis.md)
WIDE_GRID = {
    "svc__C": [100.0, 1e3, 1e4, 1e5, 1e6],
    "svc__gamma": ["scale", 3e-4, 1e-3, 3e-3, 0.01],
}
#: one point of it, for smoke runs (``seatwin diagnose train --grid quick``)
QUICK_GRID = {"svc__C": [10.0], "svc__gamma": ["scale"]}


@dataclass(frozen=True)
class Task:
    """A classification task on labelled recordings.

    ``target``: the label column predicted (``fill``: its value where empty, e.g. the healthy
    rows' fault); ``where``: {label column: allowed values} selecting the rows;
    ``design``: the value of the ``case`` label the rows come from (all rows when the table
    has no ``case`` column); ``aliases``: {label column: {dataset value: task value}} (a
    dataset's ``EV`` -> ``ev_leak``; a value mapped to None is empty); ``features``: condition
    and channel names (those missing from a table are left out and listed in the metadata);
    ``test_size``: rows held out for the test (the paper's); ``paper_accuracy``: the paper's
    figure to compare with.
    """

    name: str
    target: str
    features: tuple[str, ...]
    where: dict = field(default_factory=dict)
    design: str | None = None
    fill: str | None = None
    test_size: int = 2000
    paper_accuracy: float | None = None
    description: str = ""
    aliases: dict = field(default_factory=dict)


def load_dataset(path: str | Path, schema: RecordingSchema) -> tuple[Recordings, str]:
    """A labelled dataset (a recordings file, a partitioned Parquet folder or a folder of
    recordings files) and its version: the ``version`` (or ``model_version``) of a
    ``metadata.json`` / ``dataset.json`` beside the data, else a hash of the data files."""
    p = Path(path)
    if p.is_dir() and (p / "dataset").is_dir():  # a `seatwin dataset` folder: its recordings
        p = p / "dataset"
    version = None
    folders = [p if p.is_dir() else p.parent]
    folders.append(folders[0].parent)  # DIR/metadata.json beside DIR/dataset/
    for folder in folders:
        for meta in ("metadata.json", "dataset.json"):
            f = folder / meta
            if version is None and f.exists():
                info = json.loads(f.read_text())
                v = info.get("version") or info.get("model_version") or info.get("dataset_version")
                if isinstance(v, dict):  # {"files_sha256_16": ..., "code": ...}
                    v = json.dumps(v, sort_keys=True, separators=(",", ":"))
                version = str(v) if v else None
    if p.is_dir():
        files = sorted(q for q in p.rglob("*") if q.suffix in (".parquet", ".pq", ".csv"))
        if not files:
            from seatwin.models.recordings import RecordingsError

            raise RecordingsError(f"dataset folder {str(p)!r} holds no .parquet or .csv files")
        if any(q.suffix == ".csv" for q in files):
            frames = [read_recordings(q, schema).frame() for q in files]
            from seatwin.models.recordings import recordings_from_frame

            rec = recordings_from_frame(pd.concat(frames, ignore_index=True), schema, str(p))
        else:
            rec = read_recordings(p, schema)
    else:
        files = [p]
        rec = read_recordings(p, schema)
    if version is None:
        h = hashlib.sha256()
        for q in files:
            h.update(q.read_bytes())
        version = "sha256:" + h.hexdigest()[:16]
    return rec, version


def task_frame(rec: Recordings, task: Task) -> tuple[pd.DataFrame, pd.Series, list[str]]:
    """Features X, target y and the features left out, for the rows of ``task``."""
    table = pd.concat([rec.conditions, rec.values, rec.labels], axis=1)
    for col, mapping in task.aliases.items():  # a dataset's own label values -> the task's
        if col in table.columns:
            table[col] = table[col].map(
                lambda v, m=mapping: m.get(v, v) if isinstance(v, str) else v
            )
    mask = pd.Series(True, index=table.index)
    if task.design is not None and "case" in table.columns:
        mask &= table["case"].astype(str).str.upper().str.startswith(task.design.upper())
    for col, allowed in task.where.items():
        if col not in table.columns:
            raise KeyError(f"task {task.name!r} selects rows by {col!r}, which the dataset lacks")
        allowed = allowed if isinstance(allowed, list | tuple | set) else [allowed]
        mask &= table[col].isin(list(allowed))
    if "converged" in table.columns:
        mask &= table["converged"].fillna(True).astype(bool)
    if task.target not in table.columns:
        raise KeyError(f"task {task.name!r} predicts {task.target!r}, which the dataset lacks")
    sub = table[mask]
    features = [f for f in task.features if f in table.columns]
    missing = [f for f in task.features if f not in table.columns]
    if not features:
        raise KeyError(f"task {task.name!r}: the dataset has none of the features {task.features}")
    y = sub[task.target]
    if task.fill is not None:
        y = y.where(y.notna() & (y.astype(str) != ""), task.fill)
    y = y.astype(str).str.replace(r"\.0$", "", regex=True)  # cylinder 3.0 -> "3"
    return sub[features].astype(float), y, missing


@dataclass
class TaskResult:
    """Scores of a trained task on its held-out test rows."""

    task: str
    n_train: int
    n_test: int
    accuracy: float
    paper_accuracy: float | None
    classes: list[str]
    precision: dict[str, float]
    recall: dict[str, float]
    confusion: list[list[int]]
    best_params: dict
    cv_accuracy: float
    train_seconds: float
    features: list[str]
    missing_features: list[str]
    test_size_note: str = ""

    def as_dict(self) -> dict:
        return asdict(self)


def _pipeline():
    from sklearn.pipeline import Pipeline
    from sklearn.preprocessing import StandardScaler
    from sklearn.svm import SVC

    return Pipeline([("scale", StandardScaler()), ("svc", SVC(kernel="rbf"))])


def split(X, y, test_size: int, seed: int):
    """The held-out test rows: ``test_size`` of them (the paper's) when the table has at least
    twice as many, else a quarter of the rows (said in the result); stratified by class."""
    from sklearn.model_selection import train_test_split

    note = ""
    n = len(y)
    if n < 2 * test_size:
        note = f"reduced: {n} rows, test set a quarter ({n // 4}) instead of {test_size}"
        test_size = max(n // 4, 1)
    strat = y if y.value_counts().min() >= 2 else None
    return (*train_test_split(X, y, test_size=test_size, random_state=seed, stratify=strat), note)


def train_task(
    rec: Recordings,
    task: Task,
    seed: int = 0,
    param_grid: dict | None = None,
    n_jobs: int = 1,
    search_rows: int | None = None,
    probabilities: bool = False,
):
    """Grid search (5-fold, stratified) and the pipeline with the chosen C and gamma fitted on
    every training row; returns ``(pipeline, TaskResult, (X_test, y_test))``.

    ``probabilities``: that fit with Platt-scaled probabilities (``SVC(probability=True)``,
    seeded; the per-row confidence of :func:`seatwin.diagnosis.service.diagnose_svm`) when
    every class has the five training rows Platt scaling's internal split needs. It changes
    the fit's cost, not its classes: ``predict`` is the decision function's either way.

    ``search_rows``: when the training rows are more, the grid search runs on a stratified
    sample of that many of them (seeded), and the pipeline with the chosen C and gamma is then
    fitted on all training rows. An RBF SVC's fit grows about as the square of the rows, so the
    paper's full grid (16 points x 5 folds) on the 29,400-row identification task would take
    hours on two cores; ``cv_accuracy`` is then the chosen point's on the sample, and the
    result's note says so. None: every training row."""
    from sklearn.metrics import accuracy_score, confusion_matrix, precision_recall_fscore_support
    from sklearn.model_selection import GridSearchCV, StratifiedKFold

    X, y, missing = task_frame(rec, task)
    if y.nunique() < 2:
        raise ValueError(
            f"task {task.name!r}: the dataset holds {len(y)} rows of one class only "
            f"({sorted(y.unique())}); it needs at least two classes"
        )
    X_tr, X_te, y_tr, y_te, note = split(X, y, task.test_size, seed)
    if task.design is not None and "case" not in rec.labels.columns:
        # a single case's file (a partition read on its own) has no case column to select by
        note += f"{'; ' if note else ''}no case column: every row used, not only {task.design}'s"
    t0 = time.perf_counter()
    X_s, y_s = X_tr, y_tr
    if search_rows is not None and len(y_tr) > search_rows:
        from sklearn.model_selection import train_test_split

        X_s, _, y_s, _ = train_test_split(
            X_tr, y_tr, train_size=int(search_rows), random_state=seed, stratify=y_tr
        )
    folds = min(5, int(y_s.value_counts().min()))
    if folds < 2:
        raise ValueError(f"task {task.name!r}: a class has fewer than two training rows")
    search = GridSearchCV(
        _pipeline(),
        param_grid or PARAM_GRID,
        cv=StratifiedKFold(folds, shuffle=True, random_state=seed),
        n_jobs=n_jobs,
        refit=False,  # the one fit on every training row is below
    )
    search.fit(X_s, y_s)
    best = _pipeline().set_params(**search.best_params_)
    if probabilities and y_tr.value_counts().min() >= 5:
        best.set_params(svc__probability=True, svc__random_state=seed)
    with warnings.catch_warnings():
        # scikit-learn 1.9 deprecates probability=True for CalibratedClassifierCV, whose
        # predict is the calibrated argmax; this keeps the SVC's own predict
        warnings.simplefilter("ignore", FutureWarning)
        best.fit(X_tr, y_tr)
    seconds = time.perf_counter() - t0
    pred = best.predict(X_te)
    classes = sorted(set(y_tr) | set(y_te), key=_class_key)
    p, r, _, _ = precision_recall_fscore_support(y_te, pred, labels=classes, zero_division=0)
    result = TaskResult(
        task.name,
        len(y_tr),
        len(y_te),
        float(accuracy_score(y_te, pred)),
        task.paper_accuracy,
        classes,
        dict(zip(classes, map(float, p), strict=True)),
        dict(zip(classes, map(float, r), strict=True)),
        confusion_matrix(y_te, pred, labels=classes).tolist(),
        {k: (v if isinstance(v, str) else float(v)) for k, v in search.best_params_.items()},
        float(search.best_score_),
        seconds,
        list(X.columns),
        missing,
        note
        + ("" if folds == 5 else f"; {folds}-fold search (a class has fewer rows)")
        + (
            ""
            if len(y_s) == len(y_tr)
            else f"; grid search on {len(y_s)} of the {len(y_tr)} training rows"
        ),
    )
    return best, result, (X_te, y_te)


def _class_key(c: str):
    try:
        return (0, float(c), "")
    except ValueError:
        return (1, 0.0, c)


def evaluate_task(pipeline, rec: Recordings, task: Task, features: Sequence[str]) -> TaskResult:
    """Scores of a trained pipeline on every row of ``task`` in ``rec`` (no split: data the
    classifier has not seen, such as a shifted dataset)."""
    from sklearn.metrics import accuracy_score, confusion_matrix, precision_recall_fscore_support

    # the classifier's own inputs (a classifier trained on another sensor set than the task's)
    X, y, _ = task_frame(rec, replace(task, features=tuple(features)))
    lacking = [f for f in features if f not in X.columns]
    if lacking:
        raise KeyError(f"task {task.name!r}: the dataset lacks the trained features {lacking}")
    pred = pipeline.predict(X[list(features)])
    classes = sorted(set(y) | set(pred), key=_class_key)
    p, r, _, _ = precision_recall_fscore_support(y, pred, labels=classes, zero_division=0)
    return TaskResult(
        task.name,
        0,
        len(y),
        float(accuracy_score(y, pred)),
        task.paper_accuracy,
        classes,
        dict(zip(classes, map(float, p), strict=True)),
        dict(zip(classes, map(float, r), strict=True)),
        confusion_matrix(y, pred, labels=classes).tolist(),
        {},
        float("nan"),
        0.0,
        list(features),
        [],
    )


def confusion_png(result: TaskResult, path: str | Path, title: str | None = None) -> Path:
    """The confusion matrix of a result as a PNG (counts, rows: true class)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cm = np.asarray(result.confusion)
    n = len(result.classes)
    fig, ax = plt.subplots(figsize=(max(4.0, 1.2 + 0.55 * n), max(3.2, 1.0 + 0.5 * n)))
    ax.imshow(cm, cmap="Blues")
    ax.set_xticks(range(n), result.classes, rotation=45, ha="right")
    ax.set_yticks(range(n), result.classes)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    for i in range(n):
        for j in range(n):
            ax.text(
                j,
                i,
                str(cm[i, j]),
                ha="center",
                va="center",
                fontsize=8,
                color="white" if cm[i, j] > cm.max() / 2 else "black",
            )
    paper = f", paper {100 * result.paper_accuracy:.1f} %" if result.paper_accuracy else ""
    ax.set_title(title or f"{result.task}: {100 * result.accuracy:.1f} %{paper}", fontsize=9)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ---------------------------------------------------------------------- saving
def save_model(pipeline, result: TaskResult, folder: str | Path, dataset_version: str) -> Path:
    """``<task>.skops`` and ``<task>.json`` (features, classes, dataset version, scores)."""
    import sklearn
    import skops.io as sio

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{result.task}.skops"
    sio.dump(pipeline, path)
    meta = {
        "task": result.task,
        "dataset_version": dataset_version,
        "features": result.features,
        "classes": result.classes,
        "scikit_learn": sklearn.__version__,
        "result": result.as_dict(),
    }
    (folder / f"{result.task}.json").write_text(json.dumps(meta, indent=2, default=float))
    return path


#: the only types a saved pipeline may hold (checked before loading)
_ALLOWED_PREFIXES = ("sklearn.", "numpy.", "builtins.")


def load_model(folder: str | Path, task: str):
    """``(pipeline, metadata)`` of a saved task; refuses a file holding types other than
    scikit-learn's and numpy's (nothing from the file is executed)."""
    import skops.io as sio

    folder = Path(folder)
    path = folder / f"{task}.skops"
    if not path.exists():
        raise FileNotFoundError(
            f"no trained model {str(path)!r}: train it with `seatwin diagnose train`"
        )
    meta_path = folder / f"{task}.json"
    if not meta_path.exists():
        raise FileNotFoundError(f"{str(path)!r} lacks its metadata {meta_path.name}")
    untrusted = sio.get_untrusted_types(file=path)
    foreign = [t for t in untrusted if not t.startswith(_ALLOWED_PREFIXES)]
    if foreign:
        raise ValueError(f"{str(path)!r} holds types outside scikit-learn and numpy: {foreign}")
    pipeline = sio.load(path, trusted=untrusted)
    return pipeline, json.loads(meta_path.read_text())
