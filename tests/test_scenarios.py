"""The FMECA table, the DG1-DG3 designs and the dataset pipeline (seatwin.scenarios).

Engine-free tests run in well under a second each; the engine tests share one small
evaluation (module fixture) and mark the longer ones slow.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from seatwin.models.engine_model import W8L50DF
from seatwin.models.engine_recordings import engine_recording_schema
from seatwin.scenarios.design import (
    CASES,
    COUNTS,
    DG2_EV_MM,
    DG2_IV_MM,
    LOADS,
    build_design,
    composition,
)
from seatwin.scenarios.evaluate import row_overrides
from seatwin.scenarios.fmeca import FmecaError, load_fmeca, ranked

FMECA = W8L50DF / "fmeca.csv"


@pytest.fixture(scope="module")
def modes():
    return load_fmeca(FMECA)


# ---------------------------------------------------------------------------- FMECA


def test_rpn_is_the_product_of_o_s_d(modes):
    # Eq. 1 of the seed paper; Table 9 gives O 4, S 5, D 6 and RPN 120 for both valve rows
    by_id = {m.id: m for m in modes}
    for fid in ("EV_LEAK", "IV_LEAK"):
        m = by_id[fid]
        assert (m.O, m.S, m.D, m.rpn) == (4, 5, 6, 120)
        assert m.osd_status == "published"
    for m in modes:
        assert m.rpn == m.O * m.S * m.D
    # at least four more failure modes, their O/S/D marked as estimates with a source
    others = [m for m in modes if m.id not in ("EV_LEAK", "IV_LEAK")]
    assert len(others) >= 4
    assert all(m.osd_status == "estimated" and m.osd_source for m in others)
    rpns = [m.rpn for m in ranked(modes)]
    assert rpns == sorted(rpns, reverse=True)


def test_fmeca_parameters_are_engine_parameters(modes):
    from seatwin.scenarios.dataset import _parameter_names
    from seatwin.scenarios.fmeca import check_fmeca

    schema = engine_recording_schema(W8L50DF)
    check_fmeca(modes, _parameter_names(W8L50DF), schema.channel_names, str(FMECA))
    with pytest.raises(FmecaError, match="line .*column 'parameter'"):
        check_fmeca(modes, ["amb.T"], schema.channel_names, str(FMECA))


def test_fmeca_errors_name_file_line_and_column(tmp_path):
    text = FMECA.read_text().splitlines()
    header_line = next(i for i, t in enumerate(text) if t.startswith("id,"))
    row = text[header_line + 1].replace(",4,5,6,", ",4,five,6,", 1)
    bad = tmp_path / "fmeca.csv"
    bad.write_text("\n".join([*text[: header_line + 1], row]) + "\n")
    with pytest.raises(FmecaError, match=r"fmeca\.csv line \d+, column 'S': 'five' is not an"):
        load_fmeca(bad)
    row = text[header_line + 1].replace(",4,5,6,", ",4,5,11,", 1)
    bad.write_text("\n".join([*text[: header_line + 1], row]) + "\n")
    with pytest.raises(FmecaError, match="column 'D': 11 is outside the FMECA scale"):
        load_fmeca(bad)
    bad.write_text("\n".join([*text[: header_line + 1], "IV_LEAK,only,three"]) + "\n")
    with pytest.raises(FmecaError, match="3 fields for"):
        load_fmeca(bad)
    with pytest.raises(FmecaError, match="does not exist"):
        load_fmeca(tmp_path / "none.csv")


def test_fmeca_cli_json_is_ranked(capsys):
    from seatwin.cli import main

    assert main(["fmeca", "w8l50df", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    rpn = [m["rpn"] for m in doc["failure_modes"]]
    assert rpn == sorted(rpn, reverse=True) and len(rpn) >= 6


# ---------------------------------------------------------------------------- designs


def test_full_design_counts_match_the_composition(modes):
    designs = build_design(modes)
    comp = composition(designs)
    # the paper's total (Section 7.2)
    assert int(comp.loc[comp["case"] == "all", "count"].iloc[0]) == 79980
    for case, d in designs.items():
        rows = comp[(comp["case"] == case) & (comp["class"] != "total")]
        counted = d.groupby("class").size()
        assert dict(zip(rows["class"], rows["count"], strict=True)) == counted.to_dict()
        # every group at the four loads, ambient within 25-35 degC
        assert sorted(d["load_pct"].unique()) == list(LOADS)
        assert d["ambient_T"].between(298.15, 308.15).all()
    dg1, dg2, dg3 = (designs[c] for c in CASES)
    # DG1: each class 1,665 per load; leaks at the three FMECA steps
    assert (dg1.groupby(["load_pct", "class"]).size() == COUNTS["DG1"]["healthy"]).all()
    assert sorted(dg1.loc[dg1["fault"] == "ev_leak", "ev_leak_mm"].unique()) == [0.1, 0.3, 0.5]
    # DG2: 42 severity combinations (healthy included), 175 per load each
    combos = dg2.groupby(["ev_leak_mm", "iv_leak_mm"]).size()
    assert len(combos) == 42 == len(DG2_EV_MM) * len(DG2_IV_MM)
    assert (combos == 4 * COUNTS["DG2"]["per_combination"]).all()
    # DG3: 8 cylinders x 2 severities x 2 faults, 450 per class and load
    leaks = dg3[dg3["fault"] != "none"]
    assert sorted(leaks["cylinder"].unique()) == list(range(1, 9))
    assert sorted(leaks[["ev_leak_mm", "iv_leak_mm"]].max(axis=1).unique()) == [0.3, 0.5]
    assert (dg3.groupby(["load_pct", "class"]).size() == 450).all()


def test_scaled_design_adds_up_and_keeps_ambient_strata(modes):
    d = build_design(modes, ["DG1", "DG3"], samples=300, seed=3)
    assert sum(len(x) for x in d.values()) == 300
    # the same seed gives the same design, another seed another one
    again = build_design(modes, ["DG1", "DG3"], samples=300, seed=3)
    other = build_design(modes, ["DG1", "DG3"], samples=300, seed=4)
    pd.testing.assert_frame_equal(d["DG1"], again["DG1"])
    assert not d["DG1"]["ambient_T"].equals(other["DG1"]["ambient_T"])
    # a Latin hypercube per group: n samples of a group fall one in each of n equal strata
    full = build_design(modes, ["DG1"], seed=0)["DG1"]
    grp = full[(full["class"] == "healthy") & (full["load_pct"] == 75.0)]["ambient_T"]
    strata = np.floor((grp.to_numpy() - 298.15) / 10.0 * len(grp)).astype(int)
    assert sorted(strata) == list(range(len(grp)))


def test_labels_match_the_applied_overrides(modes):
    designs = build_design(modes, samples=600, seed=1)
    for d in designs.values():
        for _, row in d.iterrows():
            ov = row_overrides(row)
            cyl = int(row["cylinder"])
            want = {}
            if row["ev_leak_mm"] > 0:
                want[f"unit{cyl}.ev.leak_lift"] = row["ev_leak_mm"] / 1000.0
            if row["iv_leak_mm"] > 0:
                want[f"unit{cyl}.iv.leak_lift"] = row["iv_leak_mm"] / 1000.0
            assert ov == pytest.approx(want)
            assert (row["fault"] == "none") == (not ov) == (row["condition"] == "healthy")
            fault = {"ev_leak": (1, 0), "iv_leak": (0, 1), "ev_iv_leak": (1, 1), "none": (0, 0)}[
                row["fault"]
            ]
            assert fault == (int(row["ev_leak_mm"] > 0), int(row["iv_leak_mm"] > 0))
            if row["case"] == "DG3" and cyl:
                assert row["class"] == f"{row['fault']}_cyl{cyl}"  # e.g. ev_leak_cyl3


# ---------------------------------------------------------------------------- sensor model


def test_noise_has_zero_mean_and_the_declared_sigma():
    from seatwin.scenarios.dataset import measure

    schema = engine_recording_schema(W8L50DF)
    n = 4000
    channels = ["TC_RPM", "Exh_T", "CA_P", "Pmax_cyl3"]
    true = pd.DataFrame({c: np.full(n, 100.0 + k) for k, c in enumerate(channels)})
    cond = pd.DataFrame({"load_pct": np.full(n, 75.0), "ambient_T": np.full(n, 303.15)})
    from seatwin.studies import point_seeds

    seeds = point_seeds(7, np.arange(n))
    meas = measure(true, cond, seeds, schema)
    for c in channels:
        sigma = schema.channel(c).sigma_for(cond)[0]
        z = (meas[c] - true[c]).to_numpy() / sigma
        # mean of n standard normals: sd 1/sqrt(n) = 0.016; 4 sd (false alarm 6e-5)
        assert abs(z.mean()) < 4 / np.sqrt(n)
        # sample sd: sd about 1/sqrt(2n) = 0.011; 4 of them
        assert abs(z.std(ddof=1) - 1.0) < 4 / np.sqrt(2 * n)
    # a sample's noise depends on its seed only, bias shifts it
    again = measure(true.iloc[::-1], cond.iloc[::-1], seeds[::-1], schema)
    pd.testing.assert_frame_equal(again.iloc[::-1], meas)
    biased = measure(true, cond, seeds, schema, bias={"TC_RPM": 50.0})
    assert np.allclose(biased["TC_RPM"] - meas["TC_RPM"], 50.0)
    with pytest.raises(ValueError, match="not measured channels"):
        measure(true, cond, seeds, schema, bias={"nope": 1.0})


# ---------------------------------------------------------------------------- pipeline
# (the analytic stand-in of seatwin.scenarios.testing: resumption, seeds and files, fast)

ANALYTIC = "seatwin.scenarios.testing:analytic_evaluator"


def _generate(out, **kw):
    from seatwin.scenarios import generate_dataset

    args = dict(cases=["DG1", "DG3"], out=out, samples=60, seed=5, workers=0, progress=False,
                chunk_size=8, factory=ANALYTIC)  # fmt: skip
    args.update(kw)
    return generate_dataset(W8L50DF, **args)


def _part_bytes(out):
    return {
        p.relative_to(out).as_posix(): p.read_bytes()
        for p in sorted((out / "dataset").rglob("*.parquet"))
    }


def test_dataset_is_recordings_and_same_seed_gives_identical_files(tmp_path):
    from seatwin.models.recordings import read_recordings
    from seatwin.scenarios import read_dataset

    a, b = tmp_path / "a", tmp_path / "b"
    summary = _generate(a)
    _generate(b)
    assert summary["totals"] == {"samples": 60, "converged": 60, "failed": 0}
    assert _part_bytes(a) == _part_bytes(b) and len(_part_bytes(a)) == 2
    rec = read_dataset(a)
    assert len(rec) == 60 and set(rec.labels["case"]) == {"DG1", "DG3"}
    assert rec.ids.is_unique
    # measured beside true: the difference is the noise (nonzero), the labels come along
    assert (rec.values["TC_RPM"] != rec.labels["TC_RPM_true"]).all()
    design = pd.read_csv(a / "design" / "DG3.csv")
    got = rec.labels[rec.labels["case"] == "DG3"].set_index("sample")
    for col in ("class", "ev_leak_mm", "iv_leak_mm"):
        assert (got.loc[design["point"], col].to_numpy() == design[col].to_numpy()).all()
    # docs/recordings.md: a healthy row's cylinder and fault are empty
    cyl = got.loc[design["point"], "cylinder"]
    assert (cyl.fillna(0).to_numpy() == design["cylinder"].to_numpy()).all()
    healthy = (design["fault"] == "none").to_numpy()
    assert cyl[healthy].isna().all() and (got.loc[design["point"], "fault"][healthy] == "").all()
    assert set(got["condition"]) <= {"healthy", "anomalous"}
    # any slice is itself a recordings file: one partition file as it is
    part = a / "dataset" / "case=DG1" / "part-0.parquet"
    assert (
        len(read_recordings(part, engine_recording_schema(W8L50DF))) == 24
    )  # 60 x 19,980 / 50,580
    dg3 = read_dataset(a, cases=["DG3"])
    assert len(dg3) == 36 and set(dg3.labels["case"]) == {"DG3"}  # 60 - 24
    # another seed: other noise, other design
    c = tmp_path / "c"
    _generate(c, seed=6)
    assert _part_bytes(a) != _part_bytes(c)


def test_killed_run_resumes_without_loss_or_duplicates(tmp_path, monkeypatch):
    from seatwin.scenarios.testing import AnalyticEvaluator
    from seatwin.studies import workers as study

    whole = tmp_path / "whole"
    _generate(whole)
    killed = tmp_path / "killed"
    calls = {"n": 0}
    original = AnalyticEvaluator.evaluate_chunk

    def dies_at_third_chunk(self, *args):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt  # as a kill: nothing after it runs
        return original(self, *args)

    monkeypatch.setattr(AnalyticEvaluator, "evaluate_chunk", dies_at_third_chunk)
    monkeypatch.setattr(study, "_CACHE", type(study._CACHE)())  # a fresh process's cache
    with pytest.raises(KeyboardInterrupt):
        _generate(killed)
    parts = sorted((killed / "runs" / "DG1.parquet.parts").glob("chunk-*.parquet"))
    assert len(parts) == 2  # two chunks were finished before the kill
    assert not (killed / "dataset").exists()
    monkeypatch.setattr(AnalyticEvaluator, "evaluate_chunk", original)
    monkeypatch.setattr(study, "_CACHE", type(study._CACHE)())
    summary = _generate(killed)
    assert summary["runs"]["DG1"]["sessions"] == 2
    assert summary["totals"]["samples"] == 60
    assert _part_bytes(killed) == _part_bytes(whole)


def test_failed_samples_are_counted_and_kept(tmp_path):
    from seatwin.scenarios import read_dataset

    out = tmp_path / "f"
    summary = _generate(out, factory_kwargs={"fail_between": [300.0, 301.0]})
    failed = read_dataset(out, failed=True)
    assert summary["totals"]["failed"] == len(failed) > 0
    assert summary["totals"]["converged"] + len(failed) == 60
    assert (~failed["converged"]).all() and failed["message"].str.contains("stand-in").all()
    assert len(read_dataset(out)) == summary["totals"]["converged"]
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["counts"]["DG1"]["failed"] + meta["counts"]["DG3"]["failed"] == len(failed)


def test_other_design_in_the_folder_is_refused(tmp_path):
    out = tmp_path / "d"
    _generate(out, design_only=True)
    with pytest.raises(ValueError, match="holds another design"):
        _generate(out, design_only=True, samples=61)


def test_dataset_cli_writes_the_design_first(tmp_path, capsys):
    from seatwin.cli import main

    out = tmp_path / "cli"
    argv = ["dataset", "w8l50df", "--case", "DG2", "--samples", "84", "--out", str(out)]
    assert main([*argv, "--design-only", "--no-progress"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["parameter_file"].endswith("parameters_calibrated.csv")  # the trusted model
    comp = pd.read_csv(out / "design" / "composition.csv")
    assert int(comp.loc[comp["class"] == "total", "count"].iloc[0]) == 84
    # 84 samples over the 168 groups of DG2 (42 combinations x 4 loads): half of them get one
    assert len(pd.read_csv(out / "design" / "DG2.csv")) == 84


def test_every_anchor_chain_ends_at_the_one_cold_start(modes):
    from seatwin.scenarios.evaluate import AMBIENT_LEVELS, AMBIENT_MID, Anchors, anchor_plan

    designs = build_design(modes, samples=2000, seed=2)
    plan = anchor_plan(pd.concat(designs.values()))
    roots = [k for k in plan if Anchors.parent(k) is None]
    assert roots == [("healthy", 75.0, 0.0, 0.0, AMBIENT_MID)]  # one cold start per process
    assert all(Anchors.parent(k) in plan for k in plan if k not in roots)
    for _, row in designs["DG2"].iterrows():
        key = Anchors.key(row["load_pct"], row["ev_leak_mm"], row["iv_leak_mm"], row["ambient_T"])
        # the anchor a sample starts from is at most half a level spacing away (1.25 K)
        assert abs(key[4] - row["ambient_T"]) <= (AMBIENT_LEVELS[1] - AMBIENT_LEVELS[0]) / 2
        assert (key[2], key[3]) == (row["ev_leak_mm"], row["iv_leak_mm"]) and key in plan


def test_relabelled_outputs_move_the_leak_with_the_firing_order():
    from seatwin.scenarios.evaluate import relabelled_outputs

    order = [1, 6, 2, 5, 8, 3, 7, 4]  # models/w8l50df/engine.toml
    base = {"TC_RPM": 17000.0, "Pmax_cyl": [140.0 - (k == 1) * 9 for k in range(1, 9)]}
    base["Exh_T_cyl"] = [700.0 + k for k in range(1, 9)]
    for m, cyl in enumerate(order):
        out = relabelled_outputs(base, order, m)
        # the leaking cylinder's low peak pressure moves to the cylinder at firing position m
        assert int(np.argmin(out["Pmax_cyl"])) + 1 == cyl
        assert out["TC_RPM"] == base["TC_RPM"]  # cycle means do not move
        # a relabelling: the same values, cylinder q's from the one m positions before it
        assert sorted(out["Exh_T_cyl"]) == sorted(base["Exh_T_cyl"])
        for q, c in enumerate(order):
            assert out["Exh_T_cyl"][c - 1] == base["Exh_T_cyl"][order[(q - m) % 8] - 1]


def test_dataset_directions_judge_the_analytic_trends_against_tables_12_13(tmp_path):
    # the analytic stand-in makes every channel rise with the ambient temperature and the leaks
    # (scenarios/testing.py), so against the reference engine's Tables 12-13 every expected +1
    # is confirmed and every expected -1 contradicted
    from seatwin.scenarios import read_dataset
    from seatwin.scenarios.directions import dataset_directions, directions_summary

    _generate(tmp_path, cases=["DG1"], samples=240, loads=[75.0])
    checks = dataset_directions(read_dataset(tmp_path), W8L50DF / "trust.toml", n_boot=200)
    assert set(checks["input"]) == {"amb_T", "EV_leak", "IV_leak"}
    assert set(checks["group"]) == {75.0}
    amb = checks["input"] == "amb_T"
    assert np.allclose(checks.loc[amb, "rho"], 1.0)  # only T varies among the healthy rows
    # the leak rows' ambient temperatures (25-35 degC) weigh 0.02 against the leaks' 0.005 at
    # most: a positive coefficient well below 1, still resolved by the interval
    assert ((checks.loc[~amb, "rho"] > 0.1) & (checks.loc[~amb, "rho"] < 0.9)).all()
    want = np.where(checks["expected"] > 0, "confirmed", "contradicted")
    assert (checks["verdict"].to_numpy() == want).all()
    # the study's Pmax is cylinder 1's peak: its channel, noise-free
    assert set(checks.loc[checks["output"] == "Pmax", "channel"]) == {"Pmax_cyl1_true"}
    s = directions_summary(checks)
    assert s["checks"] == len(checks) == 18  # 3 inputs x 6 outputs at one load
    # Tables 12-13 expect Pmax down with each of the three inputs and CA_P down with ambient
    # temperature: four contradicted by the stand-in's rising trends
    assert s["confirmed"] == 14 and len(s["not_confirmed"]) == 4
