"""SVM diagnosis as the seed paper (seatwin.diagnosis.svm) on a small synthetic dataset."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from seatwin.diagnosis import service
from seatwin.diagnosis.svm import (
    Task,
    evaluate_task,
    load_dataset,
    load_model,
    save_model,
    task_frame,
    train_task,
)
from seatwin.models.recordings import (
    Channel,
    Condition,
    RecordingSchema,
    recordings_from_frame,
    write_recordings,
)

SCHEMA = RecordingSchema(
    (Condition("load_pct", "%", 0, 110),),
    tuple(Channel(f"c{k}", "1", 1.0) for k in range(1, 5)),
    ("condition", "fault", "cylinder", "case"),
)
FEATURES = ("load_pct", "c1", "c2", "c3", "c4")
#: fault signatures per unit severity (channels c1..c4); cylinder k adds k to c4's shift
SIG = {"a": np.array([3.0, 0.0, 1.0, 0.0]), "b": np.array([0.0, 3.0, -1.0, 0.0])}
SMALL_GRID = {"svc__C": [1.0, 10.0], "svc__gamma": ["scale"]}


def _dataset(n=240, seed=0) -> pd.DataFrame:
    """Healthy and faulty rows: channels linear in load plus a fault's signature and noise of
    standard deviation 0.3 (faults shift the channels by 2-3 units: separable but not
    trivially)."""
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(n):
        load = rng.uniform(25, 100)
        base = np.array([load, 2 * load, 100 - load, 0.5 * load])
        kind = ["healthy", "a", "b"][i % 3]
        cyl = 1 + (i // 3) % 2
        y = base.copy()
        if kind != "healthy":
            y += SIG[kind] + np.array([0, 0, 0, 3.0 * cyl])
        y += rng.normal(0, 0.3, 4)
        rows.append(
            {
                "id": f"s{i}",
                "load_pct": load,
                **{f"c{k + 1}": v for k, v in enumerate(y)},
                "condition": "healthy" if kind == "healthy" else "anomalous",
                "fault": None if kind == "healthy" else kind,
                "cylinder": None if kind == "healthy" else cyl,
                "case": "DG1",
            }
        )
    return pd.DataFrame(rows)


TASKS = {
    "detection": Task(
        "detection", "condition", FEATURES, design="DG1", test_size=60, paper_accuracy=0.988
    ),
    "identification": Task(
        "identification", "fault", FEATURES, design="DG1", fill="healthy", test_size=60
    ),
    "isolation_a": Task("isolation_a", "cylinder", FEATURES, where={"fault": ["a"]}, test_size=20),
}


def test_task_frame_selects_rows_and_fills_labels():
    rec = recordings_from_frame(_dataset(), SCHEMA)
    X, y, missing = task_frame(rec, TASKS["identification"])
    assert list(X.columns) == list(FEATURES) and not missing
    assert set(y) == {"healthy", "a", "b"}  # empty faults read as healthy
    X, y, _ = task_frame(rec, TASKS["isolation_a"])
    assert len(y) == 80 and set(y) == {"1", "2"}  # cylinder 1.0 -> "1"
    other = Task("t", "condition", FEATURES, design="DG2")
    assert len(task_frame(rec, other)[1]) == 0  # no DG2 rows in this table


def test_train_evaluate_save_load(tmp_path):
    rec = recordings_from_frame(_dataset(), SCHEMA)
    pipe, result, (X_te, y_te) = train_task(rec, TASKS["detection"], param_grid=SMALL_GRID)
    # the paper's 2000 test rows do not fit 240: the test size is given
    assert result.n_test == 60 and result.n_train == 180
    # faults move the channels by 3 units against noise of 0.3: the classes are separable
    assert result.accuracy >= 0.95
    assert np.sum(result.confusion) == 60
    assert set(result.precision) == {"anomalous", "healthy"}
    path = save_model(pipe, result, tmp_path, "v-test")
    assert path.suffix == ".skops"
    loaded, meta = load_model(tmp_path, "detection")
    assert meta["dataset_version"] == "v-test" and meta["features"] == list(FEATURES)
    np.testing.assert_array_equal(loaded.predict(X_te), pipe.predict(X_te))
    # a dataset the classifier has not seen (another seed)
    other = recordings_from_frame(_dataset(seed=5), SCHEMA)
    ev = evaluate_task(loaded, other, TASKS["detection"], meta["features"])
    assert ev.n_test == 240 and ev.accuracy >= 0.95


def test_grid_search_on_a_sample_then_fitted_on_every_training_row():
    rec = recordings_from_frame(_dataset(), SCHEMA)
    task = TASKS["detection"]
    pipe, result, (X_te, _) = train_task(rec, task, param_grid=SMALL_GRID, search_rows=90)
    assert result.n_train == 180  # 240 rows less the 60 test rows, all of them in the fit
    assert "grid search on 90 of the 180 training rows" in result.test_size_note
    # the final pipeline holds every training row: its support vectors come from all 180, and
    # it is the chosen C and gamma fitted on them, which an independent fit reproduces
    assert pipe.named_steps["scale"].n_samples_seen_ == 180
    from seatwin.diagnosis.svm import _pipeline, split

    X, y, _ = task_frame(rec, task)
    X_tr, _, y_tr, _, _ = split(X, y, task.test_size, 0)
    again = _pipeline().set_params(**result.best_params).fit(X_tr, y_tr)
    np.testing.assert_array_equal(again.predict(X_te), pipe.predict(X_te))
    assert result.accuracy >= 0.95  # separable classes (test above)
    # with Platt probabilities the same fit gives the same classes (predict is the decision
    # function's) and a probability per class
    platt, _, _ = train_task(
        rec, task, param_grid=SMALL_GRID, search_rows=90, probabilities=True
    )  # fmt: skip
    np.testing.assert_array_equal(platt.predict(X_te), pipe.predict(X_te))
    assert platt.predict_proba(X_te).shape == (len(X_te), 2)


def test_a_table_without_case_column_says_every_row_was_used():
    schema = RecordingSchema(SCHEMA.conditions, SCHEMA.channels, ("condition", "fault", "cylinder"))
    rec = recordings_from_frame(_dataset().drop(columns="case"), schema)
    _, result, _ = train_task(rec, TASKS["detection"], param_grid=SMALL_GRID)
    assert result.n_train + result.n_test == 240  # no row selected away
    assert "no case column: every row used, not only DG1's" in result.test_size_note


def test_load_refuses_foreign_types(tmp_path, monkeypatch):
    rec = recordings_from_frame(_dataset(), SCHEMA)
    pipe, result, _ = train_task(rec, TASKS["detection"], param_grid=SMALL_GRID)
    save_model(pipe, result, tmp_path, "v")
    import skops.io as sio

    monkeypatch.setattr(sio, "get_untrusted_types", lambda file: ["os.system"])
    with pytest.raises(ValueError, match="os.system"):
        load_model(tmp_path, "detection")
    with pytest.raises(FileNotFoundError, match="seatwin diagnose train"):
        load_model(tmp_path, "identification")


def test_train_all_and_diagnose_rows(tmp_path):
    data = tmp_path / "data"
    write_recordings(_dataset(), data / "part.parquet")
    (data / "metadata.json").write_text(json.dumps({"version": "synthetic-1"}))
    rec, version = load_dataset(data, SCHEMA)
    assert version == "synthetic-1" and len(rec) == 240
    out = tmp_path / "models"
    summary = service.train_all(
        rec, version, TASKS, out, param_grid=SMALL_GRID, progress=lambda s: None
    )
    assert [s["task"] for s in summary] == list(TASKS)
    assert all((out / f"{t}_confusion.png").stat().st_size > 1000 for t in TASKS)
    test = recordings_from_frame(_dataset(n=30, seed=9), SCHEMA)
    rows = service.diagnose_svm(test, out, TASKS, isolation={"a": "isolation_a"})
    truth = _dataset(n=30, seed=9)
    cond = [r["condition"] for r in rows]
    assert np.mean(np.array(cond) == truth["condition"].to_numpy()) >= 0.9
    for r, t in zip(rows, truth.itertuples(), strict=True):
        assert 0.0 <= r["confidence"] <= 1.0
        if r["fault"] == "a" and t.fault == "a":
            assert r["cylinder"] in (1, 2)
        if r["fault"] == "b":
            assert r["cylinder"] is None  # no isolation task for b


def test_dataset_generator_folder_and_labels(tmp_path):
    """A `seatwin dataset` folder: DIR/dataset/case=<case>/part-0.parquet, DIR/metadata.json
    (model_version a dict), DIR/design/*.csv (not recordings); labels EV / IV / none."""
    from seatwin.diagnosis.engine_tasks import LABEL_ALIASES

    df = _dataset()
    df["fault"] = df["fault"].map({"a": "EV", "b": "IV"}).fillna("none")
    df["condition"] = df["condition"].replace({"anomalous": "anomaly"})
    df["cylinder"] = df["cylinder"].fillna(0).astype(int)
    part = tmp_path / "dataset" / "case=DG1"
    part.mkdir(parents=True)
    df.drop(columns="case").to_parquet(part / "part-0.parquet", index=False)
    (tmp_path / "design").mkdir()
    (tmp_path / "design" / "DG1.csv").write_text("load_pct,unit1.ev.leak_lift\n75,0\n")
    (tmp_path / "metadata.json").write_text(
        json.dumps({"model_version": {"files_sha256_16": "abc", "code": "1"}})
    )
    rec, version = load_dataset(tmp_path, SCHEMA)
    assert version == '{"code":"1","files_sha256_16":"abc"}' and len(rec) == 240
    task = Task(
        "isolation_ev",
        "cylinder",
        FEATURES,
        where={"fault": ["ev_leak"]},
        design="DG1",
        aliases=LABEL_ALIASES,
    )
    X, y, _ = task_frame(rec, task)
    assert len(y) == 80 and set(y) == {"1", "2"}
    ident = Task(
        "identification", "fault", FEATURES, design="DG1", fill="healthy", aliases=LABEL_ALIASES
    )
    assert set(task_frame(rec, ident)[1]) == {"healthy", "ev_leak", "iv_leak"}
    det = Task("detection", "condition", FEATURES, design="DG1", aliases=LABEL_ALIASES)
    assert set(task_frame(rec, det)[1]) == {"healthy", "anomalous"}


def test_engine_sensor_sets():
    from seatwin.diagnosis.engine_tasks import engine_tasks

    paper = engine_tasks(8)["identification"].features
    engine = engine_tasks(8, "engine")["identification"].features
    # the paper's 13 channels and the two conditions; the engine's set adds the exhaust
    # thermocouple after each of the 8 cylinders and after the turbine
    assert len(paper) == 15 and "Exh_T_cyl1" not in paper
    assert engine[: len(paper)] == paper
    assert set(engine) - set(paper) == {
        *(f"Exh_T_cyl{k}" for k in range(1, 9)),
        "Exh_T_after_turbine",
    }
    with pytest.raises(ValueError, match="unknown sensor set 'all'"):
        engine_tasks(8, "all")


def test_evaluated_on_the_classifiers_own_inputs():
    """A classifier trained on more inputs than the task lists (the engine's sensor set against
    the paper's) is scored on the inputs it was trained on, from its metadata."""
    from dataclasses import replace

    rec = recordings_from_frame(_dataset(), SCHEMA)
    pipe, _, _ = train_task(rec, TASKS["detection"], param_grid=SMALL_GRID)
    fewer = replace(TASKS["detection"], features=("load_pct", "c1", "c2"))
    other = recordings_from_frame(_dataset(seed=5), SCHEMA)
    ev = evaluate_task(pipe, other, fewer, list(FEATURES))
    # as test_train_evaluate_save_load: the faults move the channels by 3 units against 0.3
    assert ev.n_test == 240 and ev.accuracy >= 0.95 and ev.features == list(FEATURES)
