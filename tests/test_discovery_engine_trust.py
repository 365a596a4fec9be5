"""Trust non-regression of a discovered engine version, on a cut-down trust study.

A version of the reference engine is written by hand with one inserted hypothesis at a known
strength (a wall heat loss of the exhaust manifold, 500 W/K to the ambient: the strength of
benchmarks/bench_discovery.py's "engine: exhaust manifold heat loss"), on the calibrated
parameter file, which the engine's trust study assesses. The held-out "recordings" are the
truth itself (the same wall inserted into the calibrated engine, no noise) at the study's
validation point, 75 % load and ISO ambient. :func:`trust_nonregression` then assesses the
study on the unedited engine and on the version, through the engine's study evaluator.

The study is models/w8l50df/trust.toml cut down as in tests/test_engine_trust.py (75 % load,
5 LHS and 6 Monte Carlo samples per input) and without its numerical verification (three grid
levels, one of 480 intervals: it says nothing about the edit). About 35 engine points per
assessment, so it runs with ``pytest -m slow`` only.
"""

from __future__ import annotations

import json
import re

import pandas as pd
import pytest
from seatwin.discovery import apply, library, make_recordings, read_setup, setup_for
from seatwin.discovery.trust_check import holdout_reference, trust_nonregression
from seatwin.discovery.version import base_system, version_dict
from seatwin.models.engine_model import W8L50DF
from seatwin.models.engine_study import CALIBRATED
from seatwin.studies import ModelSpec
from seatwin.studies.workers import get_evaluator

pytestmark = pytest.mark.slow

#: the inserted wall's conductance [W/K] (bench_discovery's exhaust manifold heat loss)
G_WALL = 500.0


def _cut_down_study() -> str:
    text = (W8L50DF / "trust.toml").read_text()
    text = text.replace(
        "levels = { load = [100.0, 75.0, 50.0, 25.0] }", "levels = { load = [75.0] }"
    )
    text = re.sub(r"samples = (10|8)\n", "samples = 5\n", text)
    text = re.sub(r"samples = (43|44)\n", "samples = 6\n", text)
    return text[: text.index("# Numerical verification")]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("engine_trust_nonregression")
    study = tmp / "trust_75.toml"
    study.write_text(_cut_down_study())
    setup = read_setup(setup_for("w8l50df"))
    probe = base_system(setup, CALIBRATED)
    hyps = library(probe, setup, setup.channel_names)
    h = next(x for x in hyps if x.key == "wall heat loss @ exh")
    version = tmp / "version.json"
    v = version_dict(setup, CALIBRATED, [h], {h.strength: G_WALL}, {h.strength: 10.0})
    version.write_text(json.dumps(v))
    cond = pd.DataFrame({"load_pct": [75.0], "ambient_T": [298.0]})
    truth = make_recordings(
        setup,
        cond,
        lambda s: apply(s, h, G_WALL),
        noise=False,
        case="exhaust manifold heat loss",
        parameter_file=CALIBRATED,
    )
    ref = holdout_reference(study, setup, truth)
    res = trust_nonregression(study, version, tmp, ref, setup)
    return res, h, tmp


def _validation(tmp, which: str) -> pd.DataFrame:
    d = json.loads((tmp / f"trust_{which}" / "trust.json").read_text())
    return pd.DataFrame(d["validation"]["percentage"]).set_index("output")


def test_engine_version_trust_nonregression_passes(run):
    res, _, tmp = run
    assert res["reference"] == "held-out recordings"
    assert "note" not in res  # the version's base is the study's calibrated file
    # Validation improves (the version is the truth of the reference data); verification
    # (Tables 12-13 directions) keeps its verdicts (the wall changes no direction); robustness
    # at one load has every uncertainty ratio near 1 (tests/test_engine_trust.py says why),
    # and the wall moves them by at most 0.005, none across 1 (closest: A2 IV_leak -> Pmax,
    # 0.9982 -> 0.9990, when this test was written): nothing regresses
    assert res["verdict"] == "pass", res
    assert res["counts"].get("regressed", 0) == 0, res["counts"]
    # improved: the validation cell (partial -> pass), CA_P's Eq. 2 check (below) and the
    # V&V 20 comparisons of TC_RPM and CA_P, whose errors in the unedited engine (245 rev/min,
    # 0.094 bar) exceed twice the validation uncertainty (2 x 85 rev/min, 2 x 0.035 bar: the
    # set-up's sigmas as u_meas); Exh_T (4.3 K against 2 x 5 K), CA_T and FOC were within
    checks = json.loads((tmp / "trust_nonregression.json").read_text())["checks"]
    improved = {(c["step"], c["check"], c["key"]): c for c in checks if c["change"] == "improved"}
    point = "load=75,amb_T=298"
    expected = {
        ("Validation", "cell", "environment"),
        ("Validation", "percentage error", f"CA_P|{point}"),
        ("Validation", "V&V 20", f"TC_RPM|{point}"),
        ("Validation", "V&V 20", f"CA_P|{point}"),
    }
    assert expected <= set(improved), sorted(improved)
    # anything else improved is a robustness ratio at 1 that the wall moved across it by less
    # than the 0.005 above (A2 IV_leak -> Pmax: 1.0006 -> 0.99999 on the grid-phase rule)
    others = [c for k, c in improved.items() if k not in expected]
    assert all(c["step"] == "Robustness" and abs(c["delta"]) < 0.005 for c in others), others
    # the cut-down study's robustness at one load fails either way (R >= 1, above), so
    # neither version is trustworthy overall: the comparison, not the verdict, is the point
    assert res["old_trust"] == res["new_trust"] == "not trustworthy"


def test_both_assessments_ran_on_their_models(run):
    res, h, _ = run
    old, new = res["models"]["original"], res["models"]["discovered"]
    # the original: the engine study evaluator on the study's calibrated file, as `seatwin
    # trust w8l50df` assesses it
    assert old["factory"] == "seatwin.models.engine_study:engine_evaluator"
    assert old["kwargs"] == {"parameter_file": "calibrated"}
    assert new["factory"] == "seatwin.discovery.engine_version:version_evaluator"
    assert old["evaluator_model_hash"] != new["evaluator_model_hash"]
    # the evaluators the assessments used (the per-process cache holds them): the version's
    # engine holds the inserted wall at its strength, over the calibrated values; the
    # original has no such parameter
    ev_new = get_evaluator(ModelSpec(new["factory"], new["kwargs"], new["model_hash"]))
    ev_old = get_evaluator(ModelSpec(old["factory"], old["kwargs"], old["model_hash"]))
    assert ev_new.model_hash == new["evaluator_model_hash"]
    assert ev_old.model_hash == old["evaluator_model_hash"]
    m, m0 = ev_new.engine.model, ev_old.engine.model
    assert h.strength == "disc_wall_exh.G" and h.strength in m.parameter_index
    assert m.default_p[m.parameter_index[h.strength]] == G_WALL
    assert h.strength not in m0.parameter_index
    # the version refit nothing, so the calibrated turbine flow scale is in both, unchanged
    p = "turb.flow_scale"
    assert m.default_p[m.parameter_index[p]] == m0.default_p[m0.parameter_index[p]]


def test_validation_against_the_truth(run):
    _, _, tmp = run
    old, new = _validation(tmp, "old"), _validation(tmp, "new")
    # one reference point (75 % load, 298 K) of five study outputs (the set-up's channels
    # that are study outputs)
    assert set(old.index) == set(new.index) == {"TC_RPM", "Exh_T", "CA_P", "CA_T", "FOC"}
    # the version is the truth: its errors are the solver's (warm starts stop at the chord
    # tolerance, outputs within about 3e-5 relative, 3e-3 %)
    assert (new["error_pct"].abs() < 3e-3).all(), new["error_pct"]
    # the unedited engine: 500 W/K out of the manifold at about 715 K (0.2 MW) leaves the
    # turbine less energy, and the charge-air pressure is 2.7 % too high (0.094 bar of 3.42,
    # measured when the test was written), beyond Table 10's 2 % limit
    assert 2.0 < old.at["CA_P", "error_pct"] < 3.5, old["error_pct"]
    assert not old.at["CA_P", "passed"] and new.at["CA_P", "passed"]
