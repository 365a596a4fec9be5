"""``seatwin diagnose``: errors, and train / evaluate / diagnose --method svm end to end on a
small synthetic table in the engine's recordings format (the classifiers' plumbing; the
engine's own physics is in test_diagnosis_engine.py)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from seatwin.cli import main


def _engine_like(n=160, seed=0) -> pd.DataFrame:
    """Rows with the engine's channel names in plausible ranges: a 0.8 mm leak lowers its
    cylinder's peak pressure by 20 bar (exhaust; 16 bar and CA_T +8 K intake), the engine's
    signs (tests/test_diagnosis_engine.py); noise at about the declared uncertainties (1.4 bar,
    0.5 K: the leaks are 11-16 standard deviations)."""
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(n):
        load = rng.choice([50.0, 75.0, 100.0])
        amb = rng.uniform(298.15, 308.15)
        kind = ["healthy", "ev_leak", "iv_leak", "ev_leak", "iv_leak"][i % 5]
        cyl = 1 + (i // 5) % 2
        mm = 0.0 if kind == "healthy" else 0.8
        pmax = np.full(8, 60.0 + 1.0 * load) + rng.normal(0, 1.4, 8)
        ca_t = 316.0 + 0.1 * (amb - 298.15) + rng.normal(0, 0.5)
        if kind == "ev_leak":
            pmax[cyl - 1] -= 25.0 * mm
        if kind == "iv_leak":
            ca_t += 10.0 * mm
            pmax[cyl - 1] -= 20.0 * mm
        rows.append(
            {
                "id": f"r{i}",
                "load_pct": load,
                "ambient_T": amb,
                "TC_RPM": 8000 + 120 * load + rng.normal(0, 85),
                "Exh_T": 690 + rng.normal(0, 5),
                "CA_P": 0.5 + 0.04 * load + rng.normal(0, 0.035),
                "CA_T": ca_t,
                "FOC": 180 + rng.normal(0, 1.9),
                **{f"Pmax_cyl{k + 1}": v for k, v in enumerate(pmax)},
                "condition": "healthy" if kind == "healthy" else "anomalous",
                "fault": None if kind == "healthy" else kind,
                "cylinder": None if kind == "healthy" else cyl,
                "case": "DG1",
            }
        )
    df = pd.DataFrame(rows)
    dg2 = df.assign(case="DG2", id=df["id"] + "b")
    dg3 = df[df["fault"].notna()].assign(case="DG3", id=lambda d: d["id"] + "c")
    return pd.concat([df, dg2, dg3], ignore_index=True)


def _fails(argv, capsys, *fragments):
    """The command exits with 2 (bad input, cli.main's error boundary) naming ``fragments``."""
    assert main(argv) == 2
    err = capsys.readouterr().err
    for f in fragments:
        assert f in err, err


def test_unknown_engine_and_bad_recordings(tmp_path, capsys):
    _fails(["diagnose", "w6l20", "--recordings", "x.csv"], capsys, "w6l20", "w8l50df")
    bad = tmp_path / "bad.csv"
    pd.DataFrame({"load_pct": [75.0], "ambient_T": [300.0], "TC_rpm": [17000.0]}).to_csv(
        bad, index=False
    )
    cmd = ["diagnose", "w8l50df", "--recordings", str(bad), "--method", "svm"]
    _fails([*cmd, "--classifiers", str(tmp_path)], capsys, "TC_rpm", "did you mean TC_RPM")
    good = tmp_path / "good.csv"
    pd.DataFrame({"load_pct": [75.0], "ambient_T": [300.0], "TC_RPM": [17000.0]}).to_csv(
        good, index=False
    )
    _fails(
        ["diagnose", "w8l50df", "--recordings", str(good), "--method", "svm"],
        capsys,
        "--classifiers",
    )
    # classifiers not trained yet: the message says how to train them
    _fails(
        [
            "diagnose",
            "w8l50df",
            "--recordings",
            str(good),
            "--method",
            "svm",
            "--classifiers",
            str(tmp_path),
        ],
        capsys,
        "seatwin diagnose train",
    )


@pytest.mark.slow  # trains four grid searches (about 20 s on a quiet machine, 2 min loaded)
def test_train_evaluate_diagnose_svm(tmp_path, capsys):
    data = tmp_path / "dataset.parquet"
    _engine_like().to_parquet(data, index=False)
    models = tmp_path / "models"
    assert (
        main(
            [
                "diagnose",
                "train",
                "w8l50df",
                "--dataset",
                str(data),
                "--out",
                str(models),
                "--grid",
                "quick",
            ]
        )
        == 0
    )
    for task in ("detection", "identification", "isolation_ev", "isolation_iv"):
        assert (models / f"{task}.skops").exists() and (models / f"{task}_confusion.png").exists()
    capsys.readouterr()
    other = tmp_path / "other.csv"
    _engine_like(seed=3).to_csv(other, index=False)
    assert (
        main(["diagnose", "evaluate", "--model", str(models), "--dataset", str(other), "--json"])
        == 0
    )
    ev = json.loads(capsys.readouterr().out)
    acc = {t["task"]: t["accuracy"] for t in ev["tasks"]}
    # the leaks move their signals by 11-16 standard deviations on one of 8 pressures (or CA_T)
    # while load moves all by 50 bar: the quick-grid SVM still separates 9 in 10 or more
    assert acc["detection"] >= 0.9
    rec = tmp_path / "rec.csv"
    _engine_like(n=10, seed=4).drop(columns=["case", "condition", "fault", "cylinder"]).iloc[
        :10
    ].to_csv(rec, index=False)
    assert (
        main(
            [
                "diagnose",
                "w8l50df",
                "--recordings",
                str(rec),
                "--method",
                "svm",
                "--classifiers",
                str(models),
                "--json",
                "--report",
                str(tmp_path / "rep"),
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["method"] == "svm" and len(out["rows"]) == 10
    keys = {
        "id",
        "condition",
        "fault",
        "cylinder",
        "severity_mm",
        "severity_sigma_mm",
        "confidence",
        "alternatives",
    }
    assert all(keys <= set(r) for r in out["rows"])
    assert (tmp_path / "rep" / "index.html").exists()
