"""Calibration cases as data files (seatwin.calibration.cases): the engine's cases read from
models/w8l50df/calibration.toml, and malformed case files refused naming the file, the case
and the key."""

from __future__ import annotations

import pytest
from seatwin.calibration import CalibrationError, read_calibration_cases
from seatwin.calibration.testing import DEFAULTS
from seatwin.models.engine_model import W8L50DF

TOY = "seatwin.calibration.testing:make_toy"

GOOD = """
schema = "seatwin.calibration.cases/1"
targets = "targets.csv"
conditions = ["load_pct"]

[cases.ab]
description = "a and b at two loads"
outputs = ["y1", "y2"]
where = { load_pct = [50, 100] }

[[cases.ab.parameters]]
name = "toy.a"
lower = 1.0
upper = 3.0
unit = "1"

[[cases.ab.parameters]]
name = "toy.b"
lower = 0.1
upper = 0.9
"""

TARGETS = """output,load_pct,value,uncertainty,status
y1,50,2.6,0.05,synthetic
y1,100,3.3,0.05,synthetic
y2,50,2.25,0.05,synthetic
y2,100,2.5,0.05,synthetic
y1,75,2.9,0.05,synthetic
"""


def _files(tmp_path, text=GOOD):
    (tmp_path / "targets.csv").write_text(TARGETS)
    path = tmp_path / "cases.toml"
    path.write_text(text)
    return path


def test_the_engines_cases_are_the_papers_table4_and_the_wide_set():
    cases = read_calibration_cases(W8L50DF / "calibration.toml")
    assert set(cases) == {"table4", "wide"}
    t4 = cases["table4"]
    # seed paper Table 4: the turbine's two scale factors at 75 % against TC speed and the
    # turbine inlet and outlet temperatures
    assert [p[0] for p in t4.parameters] == ["turb.flow_scale", "turb.eff_scale"]
    assert t4.outputs == ("TC_RPM", "Exh_T", "Exh_T_after_turbine")
    assert t4.where == {"load_pct": (75,)}
    wide = cases["wide"]
    # the calibration loads; 75 % (the published point) validates
    assert wide.where == {"load_pct": (100.0, 50.0, 25.0)}
    assert len(wide.parameters) == 11
    assert all(lo < hi for _, lo, hi, _ in wide.parameters)


def test_a_case_makes_the_problem_started_inside_the_bounds(tmp_path):
    from seatwin.studies import ModelSpec

    case = read_calibration_cases(_files(tmp_path))["ab"]
    # toy.a starts at its value (inside the bounds); toy.b's value 0.95 lies outside, so it
    # starts at the middle of its bounds
    problem = case.problem(ModelSpec(TOY, {}), {"toy.a": DEFAULTS["toy.a"], "toy.b": 0.95})
    assert [p.start for p in problem.parameters] == [2.0, pytest.approx(0.5)]
    # 2 outputs x 2 loads; the 75 % row is not selected
    assert len(problem.targets) == 4
    other = case.problem(ModelSpec(TOY, {}), where={"load_pct": [75]}, outputs=["y1"])
    assert [(t.output, t.conditions["load_pct"]) for t in other.targets] == [("y1", 75)]


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ('schema = "seatwin.calibration.cases/1"', 'schema = "x/1"', "schema"),
        ("lower = 1.0", "lowr = 1.0", "did you mean 'lower'"),
        ("lower = 1.0", 'lower = "one"', "lower must be a finite number"),
        ("upper = 3.0", "upper = 0.5", "must be below upper"),
        ('name = "toy.b"', 'name = "toy.a"', "given twice"),
        ("where = { load_pct = [50, 100] }", "where = { amb = [1] }", "'amb' is not a condition"),
        ('outputs = ["y1", "y2"]', "outputs = []", "outputs must be a non-empty list"),
        ("[cases.ab]", "[cases.ab]\nweight = 2", "unknown key(s) 'weight'"),
        ('targets = "targets.csv"', "", "targets"),
    ],
)
def test_malformed_case_files_are_refused_naming_the_key(tmp_path, old, new, message):
    path = _files(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(CalibrationError, match="cases.toml") as err:
        read_calibration_cases(path)
    assert message in str(err.value)


def test_a_missing_or_invalid_case_file_is_named(tmp_path):
    with pytest.raises(CalibrationError, match="none.toml"):
        read_calibration_cases(tmp_path / "none.toml")
    with pytest.raises(CalibrationError, match="not valid TOML"):
        read_calibration_cases(_files(tmp_path, "schema = "))
