"""Non-regression between saved assessments: trust/compare.py and `seatwin trust-compare`.

Three small assessments of the cooling circuit (models/cooling_circuit_trust.toml cut to two
heat loads and 8 samples per case, ~1 s each, in this process): the model as built; the same
study on a modified model (pump flow 15 instead of 20 kg/s: a Phase 2-B change); and the same
model on an extended study (sea down to 2 degC, no reference data: a Phase 2-A envelope
extension that does not validate again).  Each is saved as trust.json and compared as a user
would.  Every asserted number carries the reason for its value and tolerance.
"""

from __future__ import annotations

import argparse
import json
import re

import pytest
from seatwin.models.cooling_circuit import CP_WATER, analytic_steady_state
from seatwin.models.registry import model_spec
from seatwin.studies import ModelSpec
from seatwin.trust import parse_spec
from seatwin.trust.assess import assess
from seatwin.trust.compare import (
    AssessmentFileError,
    compare_files,
    load_assessment,
    non_regression,
)
from seatwin.trust.examples import EXAMPLES
from seatwin.trust_commands import MODELS_DIR, add_trust_parser

STUDY = MODELS_DIR / "cooling_circuit_trust.toml"
M_PUMP_NEW = 15.0  # [kg/s], the modified pump flow (build default 20 kg/s)


def _small(text: str) -> str:
    text = re.sub(r"samples = \d+", "samples = 8", text)
    text = text.replace("n_boot = 1000", "n_boot = 200")
    return text.replace(
        "levels = { Q_load = [300.0e3, 400.0e3, 500.0e3, 600.0e3] }",
        "levels = { Q_load = [300.0e3, 600.0e3] }",
    )


def _extension(text: str) -> str:
    """No reference data (so no validation) and the sea range extended down to 2 degC."""
    text = re.sub(r"\[\[reference\]\]\n(?:(?!\[).*\n)*", "", text)
    return text.replace("low = 278.15                         # 5 degC", "low = 275.15  # 2 degC")


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    root = tmp_path_factory.mktemp("compare")
    base = model_spec("cooling_circuit")
    spec = parse_spec(_small(STUDY.read_text()), "small.toml")
    kw = json.loads(json.dumps(base.kwargs))
    kw["builder_kwargs"] = {"m_pump": M_PUMP_NEW}
    ext = parse_spec(_extension(_small(STUDY.read_text())), "extension.toml")
    assert ext.inputs["T_sea"].low == 275.15 and not ext.reference  # the extension is real
    runs = {
        "old": assess(spec, base, root / "old", progress=False),
        "new": assess(spec, ModelSpec(base.factory, kw), root / "new", progress=False),
        "ext": assess(ext, base, root / "ext", progress=False),
    }
    files = {}
    for name, a in runs.items():
        files[name] = root / f"{name}.json"
        files[name].write_text(json.dumps(a.to_json_dict(), indent=1))
    return files, runs, spec


def test_modified_model_regresses_where_the_physics_says(saved):
    files, runs, spec = saved
    assert runs["old"].verdict == "trustworthy"  # the version before the change: fully assured
    res = compare_files(files["old"], files["new"])
    assert res.change == "modification" and res.change_inferred
    assert "model.kwargs.builder_kwargs.m_pump: '<absent>' -> 15.0" in res.change_reason
    assert res.validation_required and "new validation" in res.validation_rule
    c = res.checks.set_index(["check", "key"])
    limits = spec.limits
    ref = spec.reference_frame().set_index(["output", "condition"])["value"]
    for q in (300000, 600000):
        # jacket balance T_jw_in = T_set - Q/(m cp): the V&V 20 comparison error E = S - D
        # moves by -Q/cp (1/15 - 1/20) exactly; each S is a Newton solution to 1e-9 relative
        # of ~350 K (tests/test_trust_assess.py), so 1e-6 K bounds the difference
        dT = -q / CP_WATER * (1 / M_PUMP_NEW - 1 / 20.0)
        assert c.loc[("V&V 20", f"T_jw_in|{q}"), "delta"] == pytest.approx(dT, abs=1e-6)
    for q in (300000, 400000, 500000, 600000):
        for out, key in (("x_valve", "x"), ("T_jw_in", "T_mixer")):
            # the new prediction is the closed form with the new pump flow (x to 1e-6
            # relative: the cooler's heat balance closes to ~4e-7, tests/test_trust_assess.py)
            closed = analytic_steady_state(Q_load=q, m_pump=M_PUMP_NEW, T_sea=298.15)[key]
            row = c.loc[("percentage error", f"{out}|{q}")]
            predicted = ref[(out, q)] * (1 + row["new"] / 100)
            assert predicted == pytest.approx(closed, rel=1e-6)
            # ... so a row regresses exactly when the closed form leaves the absolute limit
            within = abs(closed - ref[(out, q)]) <= limits[out].abs
            assert row["new_verdict"] == ("pass" if within else "fail")
            if not within:  # every old row passed (the old version is trustworthy)
                assert row["change"] == "regressed"
    # the sea side does not see the pump flow: T_sw_out = T_sea + Q/(m_sea cp_sea) unchanged
    # within the Newton tolerance (1e-9 relative of the ~1 % error, so below rtol 1e-9 + atol)
    t = res.checks[(res.checks["check"] == "percentage error")]
    t = t[t["key"].str.startswith("T_sw_out")]
    assert (t["delta"].abs() < 1e-6).all()
    cells = res.table_changes().set_index(["step", "condition"])
    assert cells.loc[("Validation", "environment"), "change"] == "regressed"
    assert cells.loc[("Verification", "environment"), "change"] == "unchanged"
    assert res.verdict == "fail" and "Validation percentage error x_valve|600000" in res.reason
    assert res.table.verdict() == "partial"


def test_envelope_extension_of_an_assured_version_needs_no_validation(saved):
    files, runs, _ = saved
    assert runs["ext"].table.cell("Validation", "environment").verdict == "not assessed"
    res = compare_files(files["old"], files["ext"])
    # same factory, kwargs and equations: only the study changed
    assert res.change == "envelope extension" and res.change_inferred
    assert not res.validation_required
    cell = res.table.cell("Validation", "environment")
    assert cell.carried_over and cell.verdict == "pass"
    assert cell.reason.startswith("carried over from")
    val = res.checks[(res.checks["step"] == "Validation") & (res.checks["check"] != "cell")]
    assert len(val) and (val["change"] == "carried over").all()
    assert res.table.verdict() == "trustworthy"
    assert res.verdict == "pass", res.reason
    # called a modification instead, the same files need a validation the new one lacks
    strict = compare_files(files["old"], files["ext"], change="modification")
    assert strict.validation_required and "has no validation" in strict.validation_rule
    assert strict.verdict == "fail"
    assert strict.table.cell("Validation", "environment").reason.startswith("validation required")


def _cli(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="seatwin")
    add_trust_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return args.func(args)


def test_cli_text_json_and_exit_codes(saved, capsys):
    files, _, _ = saved
    old, new = str(files["old"]), str(files["new"])
    assert _cli(["trust-compare", old, new]) == 0  # ran: exit 0 whatever the verdict
    text = capsys.readouterr().out
    assert "**Non-regression: fail**" in text and "Change: **modification** (inferred" in text
    assert "| Validation | environment | pass | partial | regressed |" in text
    assert _cli(["trust-compare", old, new, "--json", "--change", "modification"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["schema"] == "seatwin.trust.compare/1"
    keys = {"old", "new", "change", "change_inferred", "change_reason", "validation"}
    keys |= {"verdict", "reason", "counts", "table", "checks"}
    assert keys <= set(d)
    assert d["change"] == "modification" and d["change_inferred"] is False
    assert d["old"]["verdict"] == "trustworthy" and d["new"]["verdict_after_rule"] == "partial"
    assert sum(d["counts"].values()) == len(d["checks"])
    assert _cli(["trust-compare", old, new, "--fail-on-regression"]) == 1  # check failed
    capsys.readouterr()
    assert _cli(["trust-compare", old, old, "--fail-on-regression"]) == 0  # nothing regressed
    assert "**Non-regression: pass**" in capsys.readouterr().out


def test_malformed_and_mismatched_files_name_file_and_field(saved, tmp_path, capsys):
    files, _, _ = saved
    d = json.loads(files["old"].read_text())
    bad = tmp_path / "broken.json"
    bad.write_text("{ not json")
    assert _cli(["trust-compare", str(files["old"]), str(bad)]) == 2  # bad input
    err = capsys.readouterr().err
    assert f"seatwin trust-compare: error: {bad}: not JSON" in err

    def broken(change) -> str:
        e = json.loads(json.dumps(d))
        change(e)
        p = tmp_path / "edited.json"
        p.write_text(json.dumps(e))
        with pytest.raises(AssessmentFileError) as exc:
            compare_files(files["old"], p)
        assert exc.value.source == str(p)
        return exc.value.field

    def verdict(e):
        e["table"][1]["environment"] = "maybe"

    assert broken(verdict) == "table[1].environment"
    assert broken(lambda e: e.pop("table")) == "table"
    assert broken(lambda e: e["verification"]["tradeoffs"][0].pop("rho")) == (
        "verification.tradeoffs[0]"
    )
    assert broken(lambda e: e.update(schema="seatwin.trust.study/1")) == "schema"

    def rename(e):
        e["study"]["name"] = "another-study"

    assert broken(rename) == "study.name"
    with pytest.raises(AssessmentFileError, match="--any-study"):
        compare_files(files["old"], tmp_path / "edited.json")
    assert compare_files(files["old"], tmp_path / "edited.json", same_study=False).verdict
    # the loader gives the same trust table as the run it was saved from
    a, _ = load_assessment(files["old"])
    assert a.table.verdict() == d["verdict"]


def test_numerical_checks_are_compared(tmp_path):
    # the refined toy (trust/examples/refined.py) with its grid error tripled: GCI at 240
    # intervals goes from 1.25e-3/1.001 = 0.125 % to 3.75e-3/1.003 = 0.374 %, above 0.2 %
    base = (EXAMPLES / "analytic.toml").read_text() + (
        "\n[verification.numerical]\nkeyword = 'n_intervals'\nlevels = [120, 240, 480]\n"
        "gci_max_pct = 0.2\nconditions = [100]\n"
    )
    out = {}
    for amp in (1e-3, 3e-3):
        text = base.replace(
            'factory = "seatwin.trust.examples.analytic:make_evaluator"',
            f'factory = "seatwin.trust.examples.refined:make_evaluator"\n'
            f"kwargs = {{ amplitude = {amp} }}",
        )
        a = assess(parse_spec(text, "toy.toml"), None, tmp_path / str(amp), progress=False)
        out[amp] = (a, a.to_json_dict())
    res = non_regression(out[1e-3][0], out[3e-3][0], old_json=out[1e-3][1], new_json=out[3e-3][1])
    g = res.checks[res.checks["check"] == "grid convergence"]
    assert len(g) == 3  # speed, t_exh, p_max at 100 %
    assert (g["old_verdict"] == "pass").all() and (g["new_verdict"] == "fail").all()
    assert (g["change"] == "regressed").all()
    # gci_fine is the relative GCI of the finest level: 1.25 a (1/4) / (1 + a/4) at 480
    assert g["new"].to_numpy() == pytest.approx(1.25 * 0.75e-3 / 1.00075, rel=1e-9)
    assert "model.kwargs.amplitude: 0.001 -> 0.003" in res.change_reason
