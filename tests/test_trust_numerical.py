"""Numerical verification as a step of the trust driver (trust/numerical.py, trust/assess.py).

Known answers: a manufactured error ``f(h) = f0 + C h^p`` (observed order p, Richardson value
f0), the worked example of Celik et al. (2008, ASME J. Fluids Eng. 130, 078001, Table 1),
oscillatory convergence, differences within the solver noise, conservation residuals; then the
whole chain on the toy model of trust/examples/refined.py, whose error at ``n_intervals`` is
``amplitude (h/3 deg)^order`` relative by construction.  Every asserted number carries the
reason for its value and tolerance.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from seatwin.trust import SpecError, load_spec, parse_spec
from seatwin.trust.assess import AssessError, assess, numerical_file
from seatwin.trust.assess_numerical import _production_level
from seatwin.trust.examples import EXAMPLES
from seatwin.trust.examples.counting import counted
from seatwin.trust.numerical import conservation_check, grid_checks, numerical_verdict
from seatwin.trust.solution_verification import grid_convergence
from seatwin.trust_commands import MODELS_DIR

# The differences eps between levels are 1e-3..1e-4 of the values, so about 4 of the 16 digits
# of a double cancel: 1e-9 relative is far above that rounding and far below any real error.
ROUND = 1e-9
REFINED = "seatwin.trust.examples.refined:make_evaluator"


def _results(fun, levels, conditions=(100,)) -> pd.DataFrame:
    return pd.DataFrame(
        [{"level": n, "condition": c, "y": fun(n, c)} for c in conditions for n in levels]
    )


# --------------------------------------------------------------------------------------------
# Known answers of the arithmetic
def test_manufactured_second_order_gives_order_2_and_richardson_f0():
    # f(h) = f0 + C h^2, h = 1/n: eps32/eps21 = r^2 exactly, so p = ln(eps32/eps21)/ln 2 = 2
    # and f_ext = (r^p f1 - f2)/(r^p - 1) = f0 up to rounding
    f0, C = 2.5, -0.8e4
    levels = [120, 240, 480]
    res = _results(lambda n, c: f0 + C / n**2, levels)
    g = grid_checks(res, levels, ["y"], production=480, gci_max_pct=10.0)
    row = g.iloc[0]
    assert row["convergence"] == "monotone"
    assert row["p"] == pytest.approx(2.0, rel=ROUND)
    assert row["f_ext"] == pytest.approx(f0, rel=ROUND)
    # at the finest level the production GCI is Celik's GCI_fine21 = 1.25 |f1 - f2|/(r^2 - 1)
    # = 1.25 |C| / 480^2 (since f1 - f_ext = C h1^2), and u_num = GCI/Fs = |C| / 480^2
    f1 = f0 + C / 480**2
    assert row["gci_prod_abs"] == pytest.approx(1.25 * abs(C) / 480**2, rel=ROUND)
    assert row["gci_prod_abs"] == pytest.approx(row["gci_fine_abs"], rel=ROUND)
    assert row["gci_prod_pct"] == pytest.approx(100 * 1.25 * abs(C) / 480**2 / abs(f1), rel=ROUND)
    assert row["u_num"] == pytest.approx(abs(C) / 480**2, rel=ROUND)
    assert row["verdict"] == "pass"  # 100 * 1.25 * 0.0347 / 2.47 = 1.76 % <= 10 %
    # production at the middle level (240): u_num = |f(240) - f_ext| = |C| / 240^2, Roache's
    # GCI_coarse = Fs |f2 - f_ext|
    g2 = grid_checks(res, levels, ["y"], production=240, gci_max_pct=10.0).iloc[0]
    assert g2["u_num"] == pytest.approx(abs(C) / 240**2, rel=ROUND)
    assert g2["gci_prod_abs"] == pytest.approx(1.25 * abs(C) / 240**2, rel=ROUND)


def test_celik_2008_worked_example():
    # Celik et al. (2008), Table 1, first column: 2-D grids of N = 18000, 8000, 4500 cells
    # (h = N^(-1/2): r21 = 1.5, r32 = 1.333), phi = 6.063, 5.972, 5.863.  Published (rounded
    # as printed): p = 1.53, phi_ext21 = 6.1685, e_a21 = 1.5 %, e_ext21 = 1.7 %,
    # GCI_fine21 = 2.2 %; the tolerances are half a unit of the last printed digit.
    h = np.array([18000.0, 8000.0, 4500.0]) ** -0.5
    g = grid_convergence(h, [6.063, 5.972, 5.863]).iloc[0]
    assert g["convergence"] == "monotone"
    assert g["r21"] == pytest.approx(1.5, rel=ROUND)
    assert g["p"] == pytest.approx(1.53, abs=0.005)
    assert g["f_ext"] == pytest.approx(6.1685, abs=0.00005)
    assert 100 * g["e_a21"] == pytest.approx(1.5, abs=0.05)
    assert 100 * g["e_ext21"] == pytest.approx(1.7, abs=0.05)
    assert 100 * g["gci_fine"] == pytest.approx(2.2, abs=0.05)


def test_oscillatory_convergence_detected():
    # f = 1 + (-1)^k 1e-3 h^2 on h = 1/480, 1/240, 1/120 (k = 0, 1, 2): the differences change
    # sign (R = eps21/eps32 < 0) and shrink by r^2 = 4, so a positive order exists: oscillatory.
    # Its uncertainty is half the range of the three values (Stern et al. 2001), for any level.
    levels = [480, 240, 120]
    vals = {480: 1 + 1e-3 * 480.0**-2, 240: 1 - 1e-3 * 240.0**-2, 120: 1 + 1e-3 * 120.0**-2}
    res = _results(lambda n, c: vals[n], levels)
    row = grid_checks(res, levels, ["y"], production=240, gci_max_pct=1.0).iloc[0]
    assert row["convergence"] == "oscillatory"
    assert row["R"] < 0
    half = 0.5 * (vals[120] - vals[240])
    assert row["gci_prod_abs"] == pytest.approx(half, rel=ROUND)
    assert row["u_num"] == pytest.approx(half / 1.25, rel=ROUND)  # u_num = GCI / Fs
    assert "oscillatory convergence" in row["note"]
    assert row["verdict"] == "pass"  # 100 * 3.5e-8 / 1 is far below 1 %


def test_zero_differences_are_stated_and_judged():
    levels = [120, 240, 480]
    # identical values: "exact", GCI 0 and u_num 0, passes
    same = grid_checks(_results(lambda n, c: 7.0, levels), levels, ["y"], 240, 0.1).iloc[0]
    assert same["convergence"] == "exact" and same["u_num"] == 0.0 and same["verdict"] == "pass"
    assert "no change between the levels" in same["note"]
    # solver scatter of 1e-9 below the output's resolution 1e-6 also counts as no change
    noise = {120: 7.0 + 0.5e-9, 240: 7.0 + 1e-9, 480: 7.0 + 2e-9}
    r = _results(lambda n, c: noise[n], levels)
    g = grid_checks(r, levels, ["y"], 240, 0.1, zero_atol={"y": 1e-6}).iloc[0]
    assert g["convergence"] == "exact" and g["verdict"] == "pass"
    # without the resolution the same scatter is read as a trend: eps21 = f(240) - f(480) =
    # -1e-9 and eps32 = -0.5e-9 have one sign but grow with refinement, so no positive order
    # exists: divergent, and the check fails
    g = grid_checks(r, levels, ["y"], 240, 0.1).iloc[0]
    assert g["convergence"] == "divergent" and g["verdict"] == "fail"
    # fine pair equal, coarse differs: eps21 = 0 only -> order undefined ("indeterminate")
    ind = {120: 7.1, 240: 7.0, 480: 7.0}
    g = grid_checks(_results(lambda n, c: ind[n], levels), levels, ["y"], 240, 0.1).iloc[0]
    assert g["convergence"] == "indeterminate" and g["verdict"] == "fail"
    assert "eps21 = 0" in g["note"]
    # a point that did not converge (NaN) makes the check not assessable, naming the level
    nan = {120: 7.1, 240: np.nan, 480: 7.0}
    g = grid_checks(_results(lambda n, c: nan[n], levels), levels, ["y"], 240, 0.1).iloc[0]
    assert g["verdict"] == "not assessable" and "did not converge" in g["note"]


def test_conservation_and_verdict_rule():
    res = pd.DataFrame(
        {
            "level": [120, 240, 480],
            "condition": [75, 75, 75],
            "mass_balance_error": [2e-4, -1e-4, 5e-5],
            "energy_balance_error": [0.03, 0.001, -0.002],
        }
    )
    c = conservation_check(res, {"mass_balance_error": 1e-3, "energy_balance_error": 1e-2}, "n")
    c = c.set_index("output")
    # mass: max |r| = 2e-4 at n = 120, within 1e-3; energy: 0.03 at n = 120 exceeds 1e-2
    assert c.loc["mass_balance_error", "passed"]
    assert c.loc["mass_balance_error", "max_abs"] == pytest.approx(2e-4, rel=ROUND)
    assert not c.loc["energy_balance_error", "passed"]
    assert c.loc["energy_balance_error", "reason"] == (
        "energy_balance_error: max |r| 0.03 > tol 0.01 (at n = 120, condition 75)"
    )
    # one of two checks passes: "partial" (the paper's rule for a step met by some parameters)
    v, reason = numerical_verdict(None, c.reset_index())
    assert v == "partial" and "energy_balance_error: max |r| 0.03 > tol 0.01" in reason
    assert numerical_verdict(None, None)[0] == "not assessed"


# --------------------------------------------------------------------------------------------
# The spec section
def _toy(numerical: str, kwargs: str = "{}", factory: str = REFINED) -> str:
    text = (EXAMPLES / "analytic.toml").read_text()
    text = text.replace(
        'factory = "seatwin.trust.examples.analytic:make_evaluator"',
        f'factory = "{factory}"\nkwargs = {kwargs}',
    )
    return text + "\n" + numerical


NUMERICAL = """
[verification.numerical]
keyword = "n_intervals"
levels = [120, 240, 480]
ratio = 2.0
gci_max_pct = 0.2
conditions = [100, 50]

[verification.numerical.conservation]
mass_balance_error = 1e-9
energy_balance_error = { tol = 1e-6, description = "relative energy balance" }
"""


def _issues(text: str) -> dict:
    with pytest.raises(SpecError) as exc:
        parse_spec(text, source="bad.toml")
    return {i.key: i for i in exc.value.issues}


def test_spec_section_and_its_errors():
    s = parse_spec(_toy(NUMERICAL), "toy.toml").numerical
    assert s.keyword == "n_intervals" and s.levels == (120, 240, 480)
    assert isinstance(s.levels[0], int)  # the factory gets the TOML integer, not a float
    assert [c[0] for c in s.conditions] == [100, 50]
    assert s.conditions[0][1] == {"load_pct": 100.0}
    assert s.outputs == ("speed", "t_exh", "p_max")  # default: every declared output
    assert [c.name for c in s.conservation] == ["mass_balance_error", "energy_balance_error"]
    levels, h = s.sorted_levels()
    assert levels == [480, 240, 120] and h.tolist() == [1 / 480, 1 / 240, 1 / 120]
    pre = "verification.numerical"
    iss = _issues(_toy(NUMERICAL.replace("[120, 240, 480]", "[240, 480]")))
    assert "at least three levels" in iss[f"{pre}.levels"].message
    iss = _issues(_toy(NUMERICAL.replace("[120, 240, 480]", "[100, 240, 480]")))
    # 240/100 = 2.4 is not the declared ratio 2
    assert "refinement ratios 2, 2.4, not 2" in iss[f"{pre}.ratio"].message
    iss = _issues(_toy(NUMERICAL.replace("gci_max_pct = 0.2\n", "")))
    assert "missing" in iss[f"{pre}.gci_max_pct"].message
    iss = _issues(_toy(NUMERICAL.replace("conditions = [100, 50]", "conditions = [{T = 1}]")))
    assert "'T' is not a declared input" in iss[f"{pre}.conditions[0].T"].message
    iss = _issues(_toy(NUMERICAL.replace("mass_balance_error = 1e-9", "mass_balance_error = -1")))
    assert ">= 0" in iss[f"{pre}.conservation.mass_balance_error.tol"].message
    iss = _issues(_toy("[verification.numerical]\ndescription = 'x'\n"))
    assert "nothing to check" in iss[pre].message
    iss = _issues(_toy(NUMERICAL.replace("ratio = 2.0", "ratio = 2.0\nproduction = 300")))
    assert "expected one of levels" in iss[f"{pre}.production"].message


def test_engine_study_declares_numerical_verification():
    # models/w8l50df/trust.toml: 120/240/480 collocation intervals at 75 %, GCI within issue
    # 4's 0.2 %, and the two balance residuals with the tolerances of issue 7 (not run here)
    spec = load_spec(MODELS_DIR / "w8l50df" / "trust.toml")
    n = spec.numerical
    assert (n.keyword, n.levels, n.gci_max_pct, n.ratio) == ("n_intervals", (120, 240, 480), 0.2, 2)
    assert {c.name: c.tol for c in n.conservation} == {
        "mass_balance_error": 1e-3,
        "energy_balance_error": 1e-2,
    }
    # the other steps run at engine_evaluator's default n_intervals = 240, one of the levels
    from seatwin.trust.assess import model_from_spec

    assert _production_level(spec, model_from_spec(spec))[0] == 240


# --------------------------------------------------------------------------------------------
# The driver
@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    out = tmp_path_factory.mktemp("numerical")
    spec = parse_spec(_toy(NUMERICAL), "toy.toml")
    return assess(spec, None, out, progress=False), out


def test_driver_runs_every_level_and_feeds_vv20(toy):
    a, out = toy
    for n in (120, 240, 480):  # one resumable step file per level
        assert (out / numerical_file("n_intervals", n)).exists()
    g = a.grid.set_index("quantity")
    # the toy's error is exactly 1e-3 (h/3)^2 relative: order 2, f_ext = the toy's value
    # (speed 16000 rpm at 100 % load, 25 degC, no leak), u_num at 240 intervals = 1e-3 * 16000
    assert (g["convergence"] == "monotone").all() and len(g) == 6  # 3 outputs x 2 conditions
    assert g.loc["speed@100", "p"] == pytest.approx(2.0, rel=ROUND)
    assert g.loc["speed@100", "f_ext"] == pytest.approx(16000.0, rel=ROUND)
    assert g.loc["speed@100", "u_num"] == pytest.approx(16.0, rel=ROUND)
    # GCI at 240 = 1.25 * 1e-3 / (1 + 1e-3) = 0.1249 % <= 0.2 %: every check passes
    assert g["gci_prod_pct"].to_numpy() == pytest.approx(0.125 / 1.001, rel=ROUND)
    num = a.to_json_dict()["verification"]["numerical"]
    assert num["verdict"] == "pass"
    assert num["production_level"] == 240
    assert num["production_source"] == f"default of {REFINED}"
    assert num["levels"] == [480, 240, 120] and num["ratios"] == pytest.approx([2.0, 2.0])
    assert len(num["grid"]) == 6 and len(num["conservation"]) == 2
    # V&V 20 takes the computed u_num where it was computed, and the largest of the output's
    # computed values at the other reference conditions (75 and 25 %: speed at 100 %, 16 rpm)
    vv = a.vv20.set_index(["output", "condition"])
    assert vv.loc[("speed", 100), "u_num"] == pytest.approx(16.0, rel=ROUND)
    assert vv.loc[("speed", 100), "u_num_source"] == "numerical verification"
    assert vv.loc[("speed", 75), "u_num"] == pytest.approx(16.0, rel=ROUND)
    assert vv.loc[("speed", 75), "u_num_source"].startswith("numerical verification (largest")
    assert (
        "V&V 20 u_num from numerical verification"
        in a.table.cell("Validation", "environment").reason
    )
    # numerical verification passes, so both verification cells keep the trade-off verdict
    for scope in ("environment", "anomaly"):
        cell = a.table.cell("Verification", scope)
        assert cell.verdict == "pass" and "numerical verification: pass" in cell.reason


def test_report_has_the_numerical_tables(toy, tmp_path):
    a, _ = toy
    files = a.write_report(tmp_path / "report")
    md = files["report.md"].read_text()
    assert "## Numerical verification — grid convergence" in md
    assert "## Numerical verification — conservation residuals" in md
    html = files["report.html"].read_text()
    assert "Numerical verification — grid convergence" in html
    d = json.loads(files["trust.json"].read_text())
    assert d["schema"] == "seatwin.trust.assessment/1"
    assert d["verification"]["numerical"]["verdict"] == "pass"


def test_residual_above_tolerance_fails_naming_the_output(tmp_path):
    # the evaluator returns energy_balance_error = 0.05 at every point, the study allows 1e-6
    spec = parse_spec(_toy(NUMERICAL, kwargs="{ energy_balance_error = 0.05 }"), "toy.toml")
    a = assess(spec, None, tmp_path, progress=False)
    c = a.conservation.set_index("output")
    assert not c.loc["energy_balance_error", "passed"]
    assert c.loc["mass_balance_error", "passed"]
    # 6 grid checks and 1 residual pass, 1 residual fails: numerical "partial", which caps
    # both verification cells at partial (the worse of trade-off and numerical verdicts)
    for scope in ("environment", "anomaly"):
        cell = a.table.cell("Verification", scope)
        assert cell.verdict == "partial"
        assert "energy_balance_error: max |r| 0.05 > tol 1e-06" in cell.reason


def test_failed_numerical_verification_fails_verification(tmp_path):
    # error 3e-2 (h/3)^2 with alternating sign: f/f0 = 1 - 0.0075, 1 + 0.03, 1 - 0.12 at 480,
    # 240, 120 intervals, so GCI = half range = 0.075 f0, 7.3 % of f(240), far above 0.2 %, at
    # every point; no residuals: every numerical check fails -> "fail"
    text = _toy(
        NUMERICAL.split("[verification.numerical.conservation]")[0],
        kwargs="{ amplitude = 3e-2, oscillate = true }",
    )
    a = assess(parse_spec(text, "toy.toml"), None, tmp_path, progress=False)
    assert (a.grid["convergence"] == "oscillatory").all()
    assert a.grid["gci_prod_pct"].to_numpy() == pytest.approx(100 * 0.075 / 1.03, rel=ROUND)
    assert not a.grid["passed"].any()
    assert a.table.cell("Verification", "environment").verdict == "fail"
    assert a.verdict == "not trustworthy"


def test_dotted_keyword_production_key_and_resume(tmp_path):
    # the counting wrapper passes inner_kwargs to the refined toy: the keyword is nested, so the
    # production level is read from the study's `production` (no factory default reaches it)
    log = tmp_path / "log.txt"
    kwargs = f'{{ log = "{log}", inner = "{REFINED}", inner_kwargs = {{}} }}'
    num = NUMERICAL.replace('keyword = "n_intervals"', 'keyword = "inner_kwargs.n_intervals"')
    text = _toy(num, kwargs=kwargs, factory="seatwin.trust.examples.counting:make_evaluator")
    with pytest.raises(AssessError, match="set \\[verification.numerical\\] production"):
        assess(parse_spec(text, "toy.toml"), None, tmp_path / "a", progress=False)
    text = text.replace("ratio = 2.0", "ratio = 2.0\nproduction = 240")
    a = assess(parse_spec(text, "toy.toml"), None, tmp_path / "b", progress=False)
    assert a.numerical["production_source"].startswith("study file")
    assert a.numerical["verdict"] == "pass"
    n_first = counted(log)
    assert n_first > 0
    assess(parse_spec(text, "toy.toml"), None, tmp_path / "b", progress=False)
    assert counted(log) == n_first  # every step file is complete: nothing evaluated again


def test_driver_errors_name_the_problem(tmp_path):
    bad = _toy(NUMERICAL.replace('keyword = "n_intervals"', 'keyword = "n_cells"'))
    with pytest.raises(AssessError, match="keyword 'n_cells' is not a keyword argument"):
        assess(parse_spec(bad, "toy.toml"), None, tmp_path, progress=False)
    bad = _toy(NUMERICAL.replace("mass_balance_error = 1e-9", "mass_balance_eror = 1e-9"))
    with pytest.raises(
        AssessError,
        match="'mass_balance_eror' is not an output of the model "
        "\\(did you mean mass_balance_error",
    ):
        assess(parse_spec(bad, "toy.toml"), None, tmp_path, progress=False)
    bad = _toy(NUMERICAL, kwargs="{ n_intervals = 360 }")
    with pytest.raises(AssessError, match="production level n_intervals = 360 .* not among"):
        assess(parse_spec(bad, "toy.toml"), None, tmp_path, progress=False)
