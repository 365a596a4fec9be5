"""Tests of the trust-assessment driver (trust/assess.py) and its command (cli/trust_commands.py).

End to end on the jacket-water cooling circuit (models/cooling_circuit_trust.toml) and, for
resumption and the Sobol path, on the toy analytic model of trust/examples.  Every asserted
number carries the reason for its value and tolerance.  The steady states of the cooling
circuit are converged by Newton to scaled residuals of 1e-10 (tests/test_cooling_circuit.py),
which sets the numerical tolerances below; the heat balances through the cooler close to
~4e-7 relative only (scaled residuals), observed and stated where it matters.
"""

from __future__ import annotations

import argparse
import json
import re

import numpy as np
import pandas as pd
import pytest
from seatwin.models.cooling_circuit import CP_SEA_WATER, analytic_steady_state
from seatwin.models.registry import model_spec
from seatwin.trust import SpecError, load_spec, parse_spec
from seatwin.trust.assess import AssessError, assess, step_file
from seatwin.trust.examples import EXAMPLES
from seatwin.trust.examples.counting import counted
from seatwin.trust_commands import (
    MODELS_DIR,
    TRUST_MODELS,
    add_trust_parser,
    cmd_trust,
    resolve_trust_model,
)

STUDY = MODELS_DIR / "cooling_circuit_trust.toml"
M_SEA = 30.0  # sea-water flow of build_cooling_circuit [kg/s]
NEWTON_REL = 1e-9  # relative error of an explicit balance at a converged steady state


@pytest.fixture(scope="module")
def cooling(tmp_path_factory):
    """The whole cooling-circuit assessment on a local Dask cluster of 2 workers."""
    out = tmp_path_factory.mktemp("cooling")
    result = assess(STUDY, model_spec("cooling_circuit"), out, workers=2, progress=False)
    return result, out


def test_cooling_circuit_tradeoffs_and_verdict(cooling):
    a, _ = cooling
    spec = load_spec(STUDY)
    # (its time is measured by benchmarks/bench_trust_engine.py-style scripts, not asserted:
    # a timed test fails whenever the shared machine is busy)
    assert a.elapsed_s > 0
    c = a.tradeoffs[a.tradeoffs["expected"].notna()]
    # every trade-off direction of the study file is checked in every heat-load group
    n_groups = {"H2": 4, "H3": 1, "A1": 4}
    n_expected = sum(n * len(spec.tradeoffs[spec.cases[k].vary[0]]) for k, n in n_groups.items())
    assert len(c) == n_expected == 4 * 3 + 1 * 4 + 4 * 2
    assert (c["verdict"] == "confirmed").all()
    # each response is a deterministic, strictly monotone function of the one varied input
    # (closed form in cooling_circuit.analytic_steady_state) at distinct LHS values, so the
    # rank correlation is exactly +-1 with the expected sign; 1e-12 is rounding of the ranks
    assert np.allclose(c["rho"], c["expected"], rtol=0, atol=1e-12)
    # ... and every bootstrap replicate as well: the CI is the single point +-1
    assert np.allclose(c["ci_low"], c["expected"], atol=1e-12)
    assert np.allclose(c["ci_high"], c["expected"], atol=1e-12)
    # the thermostat's integral action holds the engine outlet at the set point in every case:
    # held constant (solver scatter below its resolution), so no rank correlation exists
    t_out = a.tradeoffs[a.tradeoffs["output"] == "T_jw_out"]
    assert len(t_out) and t_out["rho"].isna().all()
    assert (t_out["verdict"] == "not assessable").all()
    assert a.verdict == "trustworthy"
    cells = {r["step"]: r for r in a.table.to_records()}
    assert cells["Verification"]["environment"] == cells["Verification"]["anomaly"] == "pass"
    assert "H2 outside the validated envelope" in cells["Verification"]["environment_reason"]
    env = a.envelope.set_index("case")["inside"].to_dict()
    # only the validation case and the load sweep at nominal sea/cooler stay inside the
    # validated envelope (T_sea = 298.15 K, clean cooler, 300-600 kW)
    assert env == {"H1": True, "H2": False, "H3": True, "A1": False, "R1": False, "R2": False}


def test_cooling_circuit_validation_and_vv20(cooling):
    a, _ = cooling
    rows = a.validation.set_index(["output", "condition"])
    assert rows["passed"].all() and a.validation_info["verdict"] == "pass"
    for q in (300e3, 600e3):
        ref = analytic_steady_state(Q_load=q, T_sea=298.15)
        # the model's steady state is the closed form: away from the build's design point the
        # Newton solve stops on scaled residuals with the heat balance Q_sea = Q_load closed to
        # ~4e-7 relative (observed at 300 kW), which moves x by as much; 1e-6 bounds it
        assert rows.loc[("x_valve", int(q)), "predicted"] == pytest.approx(ref["x"], rel=1e-6)
        assert rows.loc[("T_jw_in", int(q)), "predicted"] == pytest.approx(
            ref["T_mixer"], rel=NEWTON_REL
        )
    assert set(a.validation["status"]) == {"synthetic"}
    vv = a.vv20.set_index(["output", "condition"])
    # T_sw_out = T_sea + Q_load / (m_sea cp_sea): dS/dT_sea = 1, dS/dQ_load = 1/(m_sea cp_sea)
    # exactly, UA has no u -> u_input = sqrt(u_T^2 + (u_Q / (m_sea cp_sea))^2); the exact
    # steady-state sensitivities hold this identity to the Newton tolerance
    u_expected = np.hypot(0.5, 6.0e3 / (M_SEA * CP_SEA_WATER))
    u = vv.xs("T_sw_out", level="output")["u_input"]
    assert np.allclose(u, u_expected, rtol=1e-6)
    # the engine outlet is the thermostat's set point, independent of every input: u_input = 0
    # up to the Newton tolerance of the sensitivities (scaled 1e-10)
    assert vv.xs("T_jw_out", level="output")["u_input"].max() < 1e-9
    # the synthetic offsets (about one u_meas) are within the expanded uncertainty everywhere
    assert (a.vv20["verdict"] == "within what the data can tell").all()


def test_cooling_circuit_robustness(cooling):
    a, _ = cooling
    r = a.ratios
    assert r["passed"].all()
    t = r[(r["case"] == "R1") & (r["output"] == "T_sw_out")]
    # T_sw_out = T_sea + Q_load/(m_sea cp_sea) with the same T_sea sample at every load; the
    # pooled Eq. 4 range of T_sw_out is the T_sea range plus the load shift dc, so at every load
    # R = (dT / (dT + dc))^2 exactly; rel 1e-5 covers the 2e-6 K solver scatter on a 29 K span
    s = a.samples["R1"]
    dT = s["T_sea"].max() - s["T_sea"].min()
    dc = (600e3 - 300e3) / (M_SEA * CP_SEA_WATER)
    assert len(t) == 4
    assert np.allclose(t["ratio"], (dT / (dT + dc)) ** 2, rtol=1e-5)
    # outputs the model holds constant add no uncertainty: ratio 0 (up to rounding of the
    # group mean, 1e-30)
    held = r[r["output"] == "T_jw_out"]
    assert (held["ratio"] < 1e-20).all()
    # the valve responds most steeply at the highest load and the warmest sea (cooler near its
    # capacity), so its ratio grows with the load
    xv = r[(r["case"] == "R1") & (r["output"] == "x_valve")]["ratio"].to_numpy()
    assert np.all(np.diff(xv) > 0)
    # range-independent measures: the elasticity of T_sw_out to T_sea is slope * mean(T_sea) /
    # mean(T_sw_out) with slope 1 (absolute temperatures), and T_sw_out exceeds T_sea by
    # 2.5-5 K of ~290 K, so it lies between 0.98 and 1
    e = a.elasticities
    e = e[(e["case"] == "R1") & (e["output"] == "T_sw_out")]["elasticity"]
    assert ((e > 0.98) & (e < 1.0)).all()
    # convergence trace present for every (case, group, input, output), ending at the full 200
    conv = a.convergence
    assert conv.groupby(["case", "group", "input", "output"])["n"].max().eq(200).all()


def test_cooling_circuit_json_and_report(cooling, tmp_path):
    a, out = cooling
    d = json.loads(json.dumps(a.to_json_dict()))  # JSON-safe (no NaN, numpy types)
    assert {"validation", "verification", "robustness", "table", "verdict"} <= set(d)
    assert d["verdict"] == "trustworthy"
    assert [r["step"] for r in d["table"]] == ["Validation", "Verification", "Robustness"]
    assert {"step", "criterion", "environment", "anomaly"} <= set(d["table"][0])
    assert set(d["verification"]["cases"]) == {"H2", "H3", "A1"}
    assert set(d["robustness"]["cases"]) == {"R1", "R2"}
    # one Parquet file per step in the output folder
    spec = load_spec(STUDY)
    for case in spec.cases.values():
        if case.kind != "validation":
            assert (out / step_file(case)).exists()
    assert (out / "validation.parquet").exists()
    assert (out / "validation_sensitivity.parquet").exists()
    files = a.write_report(tmp_path / "report")
    md = (tmp_path / "report" / "report.md").read_text()
    html = (tmp_path / "report" / "report.html").read_text()
    linked = set(re.findall(r"\]\(([^)]+\.png)\)", md)) | set(re.findall(r"src='([^']+)'", html))
    assert {"spearman.png", "validation_errors.png", "mc_histograms.png", "mc_R1.png"} <= linked
    for name in linked:
        p = tmp_path / "report" / name
        assert p.exists() and p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
        assert name in files


def test_partial_validation_with_override_reuses_results(cooling):
    a, out = cooling
    before = {p.name: p.stat().st_mtime_ns for p in out.glob("*.parquet")}
    ref = load_spec(STUDY).reference_frame()
    # the valve "measurements" 0.1 higher than the model: beyond the +-0.03 limit
    ref.loc[ref["output"] == "x_valve", "value"] += 0.1
    b = assess(
        STUDY, model_spec("cooling_circuit"), out, workers=2, progress=False, reference_override=ref
    )
    # the same operating points: every step is read back, nothing is evaluated or rewritten
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("*.parquet")} == before
    cell = b.table.cell("Validation", "environment")
    assert cell.verdict == "partial" and "4/5 parameters within limits" in cell.reason
    assert "x_valve" in cell.reason
    # a partial cell and no failing one: partial trust
    assert b.verdict == "partial"
    # the other steps are those of the full assessment
    pd.testing.assert_frame_equal(a.tradeoffs, b.tradeoffs)


# --------------------------------------------------------------------------------------------
# Resumption: a counting evaluator on the toy model of trust/examples
TOY = EXAMPLES / "analytic.toml"


def _toy_points() -> int:
    s = load_spec(TOY)
    n = len(s.reference_points())
    return n + sum(c.n_points for c in s.cases.values() if c.kind != "validation")


def test_interrupted_assessment_resumes_without_recomputing(tmp_path):
    from seatwin.studies import ModelSpec

    log = tmp_path / "count.log"
    model = ModelSpec("seatwin.trust.examples.counting:make_evaluator", {"log": str(log)})
    out = tmp_path / "out"
    total = _toy_points()
    assert total == 4 + 160 + 160 + 1048  # 4 reference loads, H2, A1, A2 of analytic.toml
    # interrupt (as Ctrl-C) as soon as more than 54 points would have been evaluated
    stop = log.with_name(log.name + ".stop")
    stop.write_text("54")
    with pytest.raises(KeyboardInterrupt):
        assess(TOY, model, out, workers=0, progress=False)
    # validation: 4 points, one chunk per load; H2 (160 points, 40 at each of 4 loads) runs
    # in chunks of one load each (condition_chunk_size), so one chunk finished and the 2nd
    # would pass 54
    assert counted(log) == 4 + 40
    assert (out / "validation.parquet").exists() and (out / "doe_H2.parquet.parts").exists()
    stop.unlink()
    a = assess(TOY, model, out, workers=0, progress=False)
    # every point evaluated exactly once over both sessions
    assert counted(log) == total
    # again: everything is read back
    assess(TOY, model, out, workers=0, progress=False)
    assert counted(log) == total
    # one step's file deleted: only that step is evaluated again, with the same results
    (out / "doe_A1.parquet").unlink()
    b = assess(TOY, model, out, workers=0, progress=False)
    assert counted(log) == total + 160
    pd.testing.assert_frame_equal(a.tradeoffs, b.tradeoffs)
    # the toy offers no sensitivity kind: V&V 20 is skipped with the reason
    assert a.vv20 is None and "no 'sensitivity' kind" in a.validation_info["vv20_skipped"]
    # analytic.toml's only robustness case has scope "anomaly": the environment robustness
    # cell is not assessed, hence partial trust (every assessed cell passes)
    assert a.table.cell("Robustness", "environment").verdict == "not assessed"
    assert a.table.cell("Robustness", "anomaly").verdict == "pass"
    assert a.verdict == "partial"


def test_sobol_case_and_model_from_study_file(tmp_path):
    text = TOY.read_text()
    head = text.split("# The cases of Table 8.")[0]
    spec = parse_spec(
        head
        + """
[cases.S1]
kind = "robustness"
scope = "environment"
design = "sobol"
samples = 256
vary = ["T_amb", "leak"]
levels = { load_pct = [100.0, 50.0] }
seed = 7
""",
        source="sobol.toml",
    )
    # no model argument: the study's [model] factory (the toy) is used
    a = assess(spec, None, tmp_path, workers=0, progress=False)
    s = a.sobol[(a.sobol["output"] == "t_exh")].set_index(["group", "input"])
    # t_exh = ... + 1.2 dT + 60 leak is additive: S1 = ST = variance share of each input,
    # Var(1.2 T) = 1.44 * 30^2/12 = 108 K^2, Var(60 leak) = 3600 * (0.1^2 + 0.5^2 - 0.05)/18
    # = 42 K^2 (triangular 0/0.1/0.5), so ST(T_amb) = 108/150 = 0.72 at every load; Jansen's
    # estimator with n = 256 has a Monte Carlo error of a few 1e-2
    for g in ("load_pct=100", "load_pct=50"):
        assert s.loc[(g, "T_amb"), "ST"] == pytest.approx(0.72, abs=0.05)
        assert s.loc[(g, "leak"), "ST"] == pytest.approx(0.28, abs=0.05)
    # ratios from the base sample A of the Saltelli design: 256 points per load
    assert (a.ratios["n"] == 256).all()
    assert a.table.cell("Robustness", "environment").verdict != "not assessed"


# --------------------------------------------------------------------------------------------
# Study-file extensions and errors
def _issues(text: str) -> dict:
    with pytest.raises(SpecError) as exc:
        parse_spec(text, source="bad.toml")
    return {i.key: i for i in exc.value.issues}


def test_spec_extensions_and_errors():
    s = load_spec(STUDY)
    assert s.inputs["T_sea"].model_key == "sea.T" and s.outputs["x_valve"].model_key == "valve.x"
    assert s.outputs["T_jw_out"].resolution == 1e-4 and s.outputs["x_valve"].u_num == 1e-8
    assert s.model["name"] == "cooling_circuit"
    text = STUDY.read_text()
    bad = text.replace('name = "cooling_circuit" ', 'factory = "x"')
    bad = bad.replace('model_name = "mixer.T"', 'model_name = "jacket.T"')
    bad = bad.replace("resolution = 1.0e-7", "resolution = -1.0")
    bad = bad.replace('model_name = "cooler.UA"', "model_name = 3")
    iss = _issues(bad)
    assert "cannot name code to import" in iss["model.factory"].message
    assert "already used by 'T_jw_out'" in iss["outputs.T_jw_in"].message
    assert ">= 0" in iss["outputs.x_valve.resolution"].message
    assert "expected a string" in iss["inputs.UA_cooler.model_name"].message
    line = bad.splitlines()[iss["outputs.x_valve.resolution"].line - 1]
    assert line.startswith("resolution = -1.0")  # the error points at the offending line
    iss = _issues(text.replace("[model]\n", "[model]\nfactroy = 1\n"))
    assert "unknown key" in iss["model.factroy"].message


def test_study_must_fit_the_model(tmp_path):
    text = STUDY.read_text().replace('model_name = "sea.T"', 'model_name = "sea.TT"')
    spec = parse_spec(text, source="misfit.toml")
    with pytest.raises(AssessError, match=r"'T_sea' \(model_name 'sea.TT'\).*did you mean sea.T"):
        assess(spec, model_spec("cooling_circuit"), tmp_path, progress=False)


# --------------------------------------------------------------------------------------------
# Command line
def _cli(argv: list[str], registry=None) -> int:
    parser = argparse.ArgumentParser(prog="seatwin")
    add_trust_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["trust", *argv])
    return cmd_trust(args, registry)


def test_cli_unknown_model_lists_known_ones(capsys):
    assert _cli(["no_such_model"]) == 2  # bad input
    err = capsys.readouterr().err
    assert "unknown model 'no_such_model'" in err and "cooling_circuit" in err
    assert "w8l50df" in err  # registry models without a study file are listed too
    reg = {"toy": ("seatwin.trust.examples.analytic:make_evaluator", TOY)}
    assert _cli(["nope"], registry=reg) == 2
    assert "models with a study file: toy" in capsys.readouterr().err
    assert resolve_trust_model("toy", reg)[1] == TOY
    assert "cooling_circuit" in TRUST_MODELS


def test_cli_malformed_study_and_json(cooling, tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(STUDY.read_text().replace("nominal = 298.15", "nominal = '25 degC'"))
    assert _cli(["cooling_circuit", "--study", str(bad)]) == 2
    err = capsys.readouterr().err
    n = 1 + STUDY.read_text().splitlines().index(
        "nominal = 298.15                     # 25 degC (ISO 3046-1 reference coolant temperature)"
    )
    assert f"bad.toml:{n}: inputs.T_sea.nominal: expected a finite number" in err
    _, out = cooling
    # the fixture's results are reused (same model and study): only statistics are redone
    assert _cli(["cooling_circuit", "--out", str(out), "--json", "--no-progress"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["verdict"] == "trustworthy"
    assert {"validation", "verification", "robustness", "table", "verdict"} <= set(d)


def test_condition_chunk_size_gives_one_chunk_per_load():
    from seatwin.trust.assess import condition_chunk_size

    # 3 loads x 5 samples in contiguous blocks (case_design's layout): chunks of 5
    d = pd.DataFrame({"load": np.repeat([100.0, 75.0, 50.0], 5), "x": np.arange(15.0)})
    assert condition_chunk_size(d, "load") == 5
    # blocks of unequal length cannot align with fixed-size chunks: the runner's default
    assert condition_chunk_size(d.iloc[:-1], "load") is None
    # a load that comes back is not one block: default
    assert condition_chunk_size(pd.DataFrame({"load": [1.0, 2.0, 1.0, 2.0]}), "load") is None
    # no condition input, or one constant condition: default
    assert condition_chunk_size(d, None) is None
    assert condition_chunk_size(d.assign(load=1.0), "load") is None


def test_a_one_chunk_step_runs_in_process_beside_workers(tmp_path):
    # numerical verification runs each resolution level (one chunk) in the calling process,
    # where the models of all levels meet (grid-to-grid warm starts); no cluster is started
    # for it even with workers, and the results are those of the runner
    from seatwin.studies import ModelSpec
    from seatwin.trust.assess_run import _Runner

    log = tmp_path / "count.log"
    model = ModelSpec("seatwin.trust.examples.counting:make_evaluator", {"log": str(log)})
    spec = load_spec(TOY)
    runner = _Runner(model, spec, tmp_path, 2, None, False, False)
    try:
        design = pd.DataFrame([{n: i.nominal for n, i in spec.inputs.items()}] * 3)
        out = list(spec.outputs)[:2]
        res = runner.run("one.parquet", design, out, "one chunk", in_process=True)
        assert runner.client is None and runner.cluster is None
        assert (res["status"] == "converged").all() and len(res) == 3
        assert counted(log) == 3
    finally:
        runner.close()
