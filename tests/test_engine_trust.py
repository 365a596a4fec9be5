"""The trust assessment on the reference engine, end to end, on a reduced study.

The engine's own study (models/w8l50df/trust.toml: four loads, 360 Monte Carlo points) takes
minutes and is run by ``seatwin trust w8l50df`` and benchmarks/bench_trust_engine.py. Here the
same file is cut down to the 75 % load and a few samples per case (about 30 engine points, all
warm-started after one cold start), so the whole chain runs in the default test run: study file
-> batch runner -> validation (Eq. 2 and V&V 20) -> Spearman trade-offs -> uncertainty ratios
-> trust table and report.
"""

from __future__ import annotations

import re

import pandas as pd
import pytest
from seatwin.models.engine_model import W8L50DF
from seatwin.trust.assess import assess
from seatwin.trust.spec import parse_spec


def _reduced_study() -> str:
    text = (W8L50DF / "trust.toml").read_text()
    text = text.replace(
        "levels = { load = [100.0, 75.0, 50.0, 25.0] }", "levels = { load = [75.0] }"
    )
    # 5 LHS samples per varied input (Spearman needs a few distinct ranks), 6 Monte Carlo
    text = re.sub(r"samples = (10|8)\n", "samples = 5\n", text)
    return text.replace("samples = 30\n", "samples = 6\n")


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
    # Table 12 (ambient) and Table 13 (either leak): with five LHS samples each, every one of
    # the 18 expected directions is monotone in the model (tests/test_engine.py checks the
    # signs pointwise), so Spearman is +-1 and must match the expected sign
    sign_col = next(c for c in ("sign_match", "match", "agrees") if c in checks.columns)
    assert len(checks) >= 18
    assert checks[sign_col].all(), checks.to_string()


def test_engine_uncertainty_ratios_below_one(assessment):
    result, _ = assessment
    ratios = pd.DataFrame(result.to_json_dict()["robustness"]["ratios"])
    value = next(c for c in ("ratio", "uncertainty_ratio", "value") if c in ratios.columns)
    # Eq. 6 after min-max normalisation is at most 1 when an output is a monotone function of
    # one input (Table 14's criterion: below 1); NaN marks outputs the input leaves constant
    assert (ratios[value].dropna() <= 1.0 + 1e-9).all(), ratios.to_string()


def test_engine_trust_report_written(assessment, tmp_path):
    result, _ = assessment
    files = result.write_report(tmp_path / "report")
    for name, path in files.items():
        assert path.exists(), name
