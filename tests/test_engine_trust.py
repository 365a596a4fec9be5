"""The trust assessment on the reference engine, end to end, on a reduced study.

The engine's own study (models/w8l50df/trust.toml: four loads, the paper's 524 Monte Carlo
points) takes minutes and is run by ``seatwin trust w8l50df`` and
benchmarks/bench_trust_engine.py. Here the same file is cut down to the 75 % load and a few
samples per case (about 30 engine points, all warm-started after one cold start), so the whole
chain runs in the default test run: study file -> batch runner -> validation (Eq. 2 and V&V 20)
-> Spearman trade-offs -> uncertainty ratios -> trust table and report.
"""

from __future__ import annotations

import re

import pandas as pd
import pytest
from seatwin.models.engine_model import W8L50DF
from seatwin.trust.assess import assess
from seatwin.trust.spec import parse_spec

# a study of about 30 engine points after a cold start: 212 s of fixture on the shared 2-core
# machine (pytest --durations), so it runs with `pytest -m slow`, not in the default run
pytestmark = pytest.mark.slow


def _reduced_study() -> str:
    text = (W8L50DF / "trust.toml").read_text()
    text = text.replace(
        "levels = { load = [100.0, 75.0, 50.0, 25.0] }", "levels = { load = [75.0] }"
    )
    # 5 LHS samples per varied input (Spearman needs a few distinct ranks), 6 Monte Carlo
    text = re.sub(r"samples = (10|8)\n", "samples = 5\n", text)
    return re.sub(r"samples = (43|44)\n", "samples = 6\n", text)


@pytest.fixture(scope="module")
def assessment(tmp_path_factory):
    spec = parse_spec(_reduced_study(), "reduced trust.toml")
    ref = spec.reference_frame()
    ref = ref[ref["condition"].astype(float) == 75.0]
    out = tmp_path_factory.mktemp("engine_trust")
    return assess(spec, None, out, workers=0, progress=False, reference_override=ref), out


def test_engine_assessment_has_the_papers_structure(assessment):
    result, out = assessment
    d = result.to_json_dict()
    assert set(("validation", "verification", "robustness", "table", "verdict")) <= set(d)
    assert d["verdict"] in ("trustworthy", "partial", "not trustworthy")
    steps = {row["step"] for row in d["table"]}
    assert {"validation", "verification", "robustness"} <= {s.lower() for s in steps}
    # every evaluated engine point converged (a failed point would make cells partial)
    assert not d["validation"]["failed"]


def test_engine_tradeoffs_confirmed_at_75_percent(assessment):
    result, _ = assessment
    checks = pd.DataFrame(result.to_json_dict()["verification"]["tradeoffs"])
    judged = checks[checks["verdict"] != "no expectation"]
    # Table 12 (ambient) and Table 13 (either leak) at 75 %: 3 inputs x 6 outputs with an
    # expected direction. tests/test_engine.py finds every one of these signs pointwise at
    # 75 % (288 vs 318 K, 0 vs 0.3 mm), and the five LHS samples are monotone in the model,
    # so Spearman is +-1, its bootstrap interval excludes zero and the direction is confirmed
    assert len(judged) == 18, judged.to_string()
    assert (judged["verdict"] == "confirmed").all(), judged.to_string()


def test_engine_uncertainty_ratios_follow_eq6(assessment):
    result, _ = assessment
    ratios = pd.DataFrame(result.to_json_dict()["robustness"]["ratios"])
    # one ratio per varied input and output (3 x 6 at one load), each a ratio of variances of
    # min-max normalised samples (Eqs. 4-6), so non-negative; the pass flag is Eq. 6's R < 1.
    # (At a single load the pooled and the per-load normalisation coincide, under which a
    # nearly affine response gives R close to 1; the four-load study pools the loads.)
    assert len(ratios) == 18, ratios.to_string()
    r = ratios["ratio"].dropna()
    assert (r >= 0).all() and r.map(float).notna().all()
    assert (ratios.dropna(subset=["ratio"])["passed"] == (r < 1.0 - 1e-9)).all()


def test_engine_trust_report_written(assessment, tmp_path):
    result, _ = assessment
    files = result.write_report(tmp_path / "report")
    for name, path in files.items():
        assert path.exists(), name
