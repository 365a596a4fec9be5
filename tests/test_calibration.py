"""Tests of the model-agnostic calibration tool (seatwin.calibration) on the analytic
toy model of seatwin.calibration.testing (y1 = a exp(b L), y2 = a + 2 b^2 L, y3 = c d L
+ 0.1 a), evaluated through the study runner like the engine will be."""

from __future__ import annotations

import json
import re
import warnings
from pathlib import Path

import numpy as np
import pytest
from seatwin.calibration import (
    CalibrationError,
    CalibrationProblem,
    IdentifiabilityWarning,
    Target,
    TunedParameter,
    calibrate_least_squares,
    calibrate_nsga3,
    predict_targets,
    read_targets,
    save_parameter_file,
)
from seatwin.calibration.testing import DEFAULTS, toy_outputs
from seatwin.models.parameters import read_parameter_file
from seatwin.studies import ModelSpec, load_study

ROOT = Path(__file__).resolve().parents[1]
FACTORY = "seatwin.calibration.testing:make_toy"
TRUE = {"toy.a": 2.2, "toy.b": 0.6}
LOADS = (25, 50, 75, 100)


def synthetic_targets(true, loads, outputs, rel_u=0.02, rng=None, status="synthetic"):
    """Targets made from the toy model at ``true``; noise N(0, u) added when ``rng`` is given."""
    out = []
    for load in loads:
        y, _ = toy_outputs({**DEFAULTS, **true, "load_pct": load})
        for o in outputs:
            u = rel_u * abs(y[o])
            value = y[o] + (rng.normal(0.0, u) if rng is not None else 0.0)
            out.append(Target(o, value, u, {"load_pct": load}, status))
    return out


def ab_parameters():
    return [
        TunedParameter("toy.a", 1.0, 3.0, unit="1"),
        TunedParameter("toy.b", 0.1, 1.0, unit="1"),
    ]


def test_least_squares_recovers_parameters_and_its_uncertainty_matches_monte_carlo():
    rng = np.random.default_rng(20240601)
    estimates, sigmas = [], []
    for rep in range(30):
        targets = synthetic_targets(TRUE, LOADS, ["y1", "y2"], rng=rng)
        problem = CalibrationProblem(FACTORY, ab_parameters(), targets)
        res = calibrate_least_squares(problem, progress=False)
        assert res.success, res.message
        if rep == 0:
            assert res.jacobian == "exact sensitivities"
            assert not res.warnings
        estimates.append([res.parameters[n] for n in TRUE])
        sigmas.append([res.uncertainties[n] for n in TRUE])
    est, sig = np.array(estimates), np.array(sigmas)
    truth = np.array(list(TRUE.values()))
    z = np.abs(est - truth) / sig
    # Recovery within 3 reported standard uncertainties: P(|z| > 3) = 0.27 % for a Gaussian
    # estimate, so 60 estimates give 0.16 expected exceedances; allowing one keeps the chance
    # of a false failure below 2 % (deterministic here anyway: the noise is seeded).
    assert (z > 3).sum() <= 1, z
    assert z[0].max() < 3
    # The reported uncertainty (F^-1 from the linearised model) against the spread of 30 noisy
    # calibrations: the sample standard deviation of 30 draws has a relative standard error of
    # 1/sqrt(2*29) = 13 %, so a factor 1.5 is more than 3 standard errors; linearisation error
    # is negligible at 2 % measurement uncertainty.
    ratio = est.std(axis=0, ddof=1) / sig.mean(axis=0)
    assert np.all((ratio > 1 / 1.5) & (ratio < 1.5)), ratio
    # The mean of the estimates is unbiased to within 3 standard errors of the mean.
    assert np.all(np.abs(est.mean(axis=0) - truth) < 3 * sig.mean(axis=0) / np.sqrt(30))


def test_nsga3_and_least_squares_reach_the_same_optimum():
    rng = np.random.default_rng(7)
    targets = synthetic_targets(TRUE, (50, 75, 100), ["y1", "y2"], rng=rng)
    problem = CalibrationProblem(FACTORY, ab_parameters(), targets)
    lsq = calibrate_least_squares(problem, progress=False)
    ga = calibrate_nsga3(problem, pop_size=40, n_gen=40, seed=1, progress=False)
    assert ga.method == "nsga3" and ga.pareto["compromise"].sum() == 1
    assert len(ga.history) == 40 and ga.history[-1]["n_evaluations"] == ga.n_evaluations
    # convergence history: the best weighted SSE of the population never increases (elitism)
    best = [h["best_sse"] for h in ga.history]
    assert all(b2 <= b1 + 1e-12 for b1, b2 in zip(best, best[1:], strict=False))
    # Same optimum: the predictions agree within the reference uncertainty u_i of every target
    # (the data cannot tell apart predictions closer than u_i) ...
    diff = np.abs(ga.targets["predicted"] - lsq.targets["predicted"]) / lsq.targets["uncertainty"]
    assert diff.max() < 1.0, diff
    # ... and the parameters agree within one standard uncertainty of the least-squares estimate
    for n in TRUE:
        assert abs(ga.parameters[n] - lsq.parameters[n]) < lsq.uncertainties[n]
    # least squares is the minimum of S; NSGA-III's compromise lies inside the 1-sigma region
    # (Delta S < 1 for one parameter of interest)
    assert lsq.objective["sse"] <= ga.objective["sse"] + 1e-9
    assert ga.objective["sse"] - lsq.objective["sse"] < 1.0
    # Gauss-Newton with exact sensitivities needs far fewer model points
    assert ga.n_evaluations / lsq.n_evaluations > 5, (ga.n_evaluations, lsq.n_evaluations)


def test_finite_difference_fallback_gives_the_same_result():
    targets = synthetic_targets(TRUE, LOADS, ["y1", "y2"], rng=np.random.default_rng(3))
    exact = calibrate_least_squares(
        CalibrationProblem(FACTORY, ab_parameters(), targets), progress=False
    )
    spec = ModelSpec(FACTORY, {"sensitivities": False})
    fd = calibrate_least_squares(CalibrationProblem(spec, ab_parameters(), targets), progress=False)
    assert fd.jacobian == "finite differences"
    assert any("finite differences" in w for w in fd.warnings)
    for n in TRUE:
        # both converge to the same minimum; the optimum is set by gtol/xtol 1e-8
        assert fd.parameters[n] == pytest.approx(exact.parameters[n], rel=1e-6)
        # forward differences with step 1e-6 of the bounds: O(1e-6) relative error of J
        assert fd.uncertainties[n] == pytest.approx(exact.uncertainties[n], rel=1e-4)
    with pytest.raises(CalibrationError, match="does not offer kind='sensitivity'"):
        calibrate_least_squares(
            CalibrationProblem(spec, ab_parameters(), targets), jacobian="exact", progress=False
        )


def test_unidentifiable_product_warns_naming_both_parameters():
    parameters = [TunedParameter("toy.c", 0.5, 2.0), TunedParameter("toy.d", 0.5, 2.0)]
    targets = synthetic_targets({"toy.c": 1.5}, (50, 100), ["y3"], rel_u=0.01)
    problem = CalibrationProblem(FACTORY, parameters, targets)
    with pytest.warns(IdentifiabilityWarning) as record:
        res = calibrate_least_squares(problem, progress=False)
    messages = [str(w.message) for w in record if w.category is IdentifiabilityWarning]
    assert any("toy.c" in m and "toy.d" in m and "not identifiable" in m for m in messages)
    assert any("toy.c" in m and "toy.d" in m for m in res.warnings)
    issue = res.identifiability["issues"][0]
    assert issue["kind"] == "singular" and set(issue["parameters"]) == {"toy.c", "toy.d"}
    # c and d only appear as c*d: the product is fitted exactly (S at round-off level) ...
    assert res.parameters["toy.c"] * res.parameters["toy.d"] == pytest.approx(1.5, rel=1e-8)
    # ... and the individual values have no finite uncertainty
    assert res.uncertainties == {"toy.c": np.inf, "toy.d": np.inf}


def test_strong_correlation_warns():
    # y1 = a exp(b L) at two close loads: a and b are almost only determined as a combination
    targets = synthetic_targets(TRUE, (95, 100), ["y1"], rel_u=0.01)
    with pytest.warns(IdentifiabilityWarning, match=r"toy\.a and toy\.b are strongly correlated"):
        res = calibrate_least_squares(
            CalibrationProblem(FACTORY, ab_parameters(), targets), progress=False
        )
    assert abs(res.correlation.loc["toy.a", "toy.b"]) > 0.99


def test_well_posed_problem_gives_no_identifiability_warning():
    targets = synthetic_targets(TRUE, LOADS, ["y1", "y2"])
    with warnings.catch_warnings():
        warnings.simplefilter("error", IdentifiabilityWarning)
        res = calibrate_least_squares(
            CalibrationProblem(FACTORY, ab_parameters(), targets), progress=False
        )
    assert res.identifiability["issues"] == []
    # noise-free data: the known parameters are recovered to the optimiser's tolerance
    for n, v in TRUE.items():
        assert res.parameters[n] == pytest.approx(v, rel=1e-6)


def write_base_file(path: Path) -> Path:
    path.write_text(
        "# toy model parameters, SI units\n"
        "# second comment line\n"
        "name,value,unit,status,source\n"
        "toy.a,2.0,1,estimated,first guess\n"
        'toy.c,1.0,1,published,"a source, with a comma"\n'
    )
    return path


def test_save_parameter_file_writes_a_new_file_and_refuses_the_base(tmp_path):
    targets = synthetic_targets(TRUE, LOADS, ["y1", "y2"], status="published")
    res = calibrate_least_squares(
        CalibrationProblem(FACTORY, ab_parameters(), targets), progress=False
    )
    base = write_base_file(tmp_path / "base.csv")
    before = base.read_text()
    with pytest.raises(CalibrationError, match="refusing to overwrite the base parameter file"):
        save_parameter_file(res, base, base)
    with pytest.raises(CalibrationError, match="refusing to overwrite the base parameter file"):
        save_parameter_file(res, base, tmp_path / "." / "base.csv")
    assert base.read_text() == before

    new = save_parameter_file(res, base, tmp_path / "calibrated.csv", "unit test")
    rows = {r.name: r for r in read_parameter_file(new)}
    assert list(rows) == ["toy.a", "toy.c", "toy.b"]  # replaced in place, appended if absent
    for n in ("toy.a", "toy.b"):
        assert rows[n].status == "calibrated"
        assert rows[n].value == res.parameters[n]  # written with repr(): exact round trip
        assert rows[n].unit == "1"
        assert "weighted least squares calibration" in rows[n].source
        assert "y1 @ load_pct=75" in rows[n].source and "(published)" in rows[n].source
        assert f"+- {res.uncertainties[n]:.3g}" in rows[n].source
        assert rows[n].source.endswith("unit test")
    assert rows["toy.c"].status == "published" and rows["toy.c"].source == "a source, with a comma"
    text = new.read_text()
    assert text.startswith("# toy model parameters, SI units\n# second comment line\n")
    assert "Calibrated copy of base.csv" in text
    assert base.read_text() == before
    with pytest.raises(CalibrationError, match="exists"):
        save_parameter_file(res, base, new)
    save_parameter_file(res, base, new, overwrite=True)
    # a unit that contradicts the base file is an error naming the parameter
    res.units["toy.a"] = "K"
    with pytest.raises(CalibrationError, match=r"toy\.a is in '1'"):
        save_parameter_file(res, base, tmp_path / "other.csv")


def test_bad_inputs_name_the_offending_item():
    targets = synthetic_targets(TRUE, (75,), ["y1", "y2"])
    with pytest.raises(CalibrationError, match=r"bounds of 'toy\.a' .*lower < upper"):
        TunedParameter("toy.a", 3.0, 1.0)
    with pytest.raises(CalibrationError, match=r"bounds of 'toy\.a'"):
        TunedParameter("toy.a", 1.0, 1.0)
    with pytest.raises(CalibrationError, match=r"initial value 5 of 'toy\.a'"):
        TunedParameter("toy.a", 1.0, 3.0, initial=5.0)
    with pytest.raises(CalibrationError, match=r"TC_RPM @ load_pct=75: uncertainty must be"):
        Target("TC_RPM", 16690, 0.0, {"load_pct": 75})
    with pytest.raises(CalibrationError, match="uncertainty must be"):
        Target("TC_RPM", 16690, -85, {"load_pct": 75})
    with pytest.raises(
        CalibrationError,
        match=r"target y4 @ load_pct=75: 'y4' is not an output .*its outputs are: y1, y2, y3",
    ):
        CalibrationProblem(FACTORY, ab_parameters(), [Target("y4", 1.0, 0.1, {"load_pct": 75})])
    with pytest.raises(CalibrationError, match=r"tuned parameter 'toy.e' is not a design column"):
        CalibrationProblem(FACTORY, [TunedParameter("toy.e", 0, 1)], targets)
    with pytest.raises(CalibrationError, match=r"condition column 'load' is not a design column"):
        CalibrationProblem(FACTORY, ab_parameters(), [Target("y1", 1.0, 0.1, {"load": 75})])
    with pytest.raises(CalibrationError, match=r"\['toy\.a'\] are both tuned and fixed"):
        CalibrationProblem(FACTORY, ab_parameters(), targets, fixed={"toy.a": 2.0})
    with pytest.raises(CalibrationError, match=r"y1 @ load_pct=75 is given twice"):
        CalibrationProblem(FACTORY, ab_parameters(), targets + targets[:1])
    mixed = [Target("y1", 4.0, 0.1, {"load_pct": 75}), Target("y1", 4.0, 0.1, {"amb.T": 300})]
    with pytest.raises(
        CalibrationError,
        match=r"y1 @ load_pct=75 gives no value for condition column\(s\) \['amb.T'\]",
    ):
        CalibrationProblem(FACTORY, ab_parameters(), mixed)


def test_all_points_failed_names_the_points_and_messages():
    targets = synthetic_targets(TRUE, (50, 100), ["y1"])
    everywhere = ModelSpec(FACTORY, {"fail_region": {"load_pct": [0, 200]}})
    problem = CalibrationProblem(everywhere, ab_parameters(), targets)
    pattern = r"all 2 model points .* failed at the start .*load_pct=50.*failure region load_pct"
    with pytest.raises(CalibrationError, match=pattern):
        calibrate_least_squares(problem, progress=False)
    with pytest.raises(CalibrationError, match=r"all 16 model points .* failed \(8 parameter"):
        calibrate_nsga3(problem, pop_size=8, n_gen=2, progress=False)
    # a failure at one operating point of the start vector: least squares cannot start
    at_100 = ModelSpec(FACTORY, {"fail_region": {"load_pct": [90, 110]}})
    problem = CalibrationProblem(at_100, ab_parameters(), targets)
    with pytest.raises(
        CalibrationError,
        match=r"no parameter vector gave every target at the start .*1 of 2 .*load_pct=100",
    ):
        calibrate_least_squares(problem, progress=False)


def test_failures_during_the_search_are_survived():
    # the model fails for a > 2.8 (a region the search visits): NSGA-III penalises those vectors,
    # least squares shrinks its trust region; both still find the optimum
    spec = ModelSpec(FACTORY, {"fail_region": {"toy.a": [2.8, 3.0]}})
    targets = synthetic_targets(TRUE, (50, 75, 100), ["y1", "y2"])
    problem = CalibrationProblem(spec, ab_parameters(), targets)
    ga = calibrate_nsga3(problem, pop_size=20, n_gen=10, progress=False)
    assert sum(h["n_failed"] for h in ga.history) > 0
    assert ga.parameters["toy.a"] < 2.8
    start = {"toy.a": 2.79, "toy.b": 0.1}
    lsq = calibrate_least_squares(problem, x0=start, progress=False)
    # noise-free targets: the known values are recovered to the optimiser's tolerance
    assert lsq.parameters["toy.a"] == pytest.approx(TRUE["toy.a"], rel=1e-6)


def test_rerun_reuses_finished_batches(tmp_path):
    targets = synthetic_targets(TRUE, (50, 100), ["y1", "y2"], rng=np.random.default_rng(5))
    problem = CalibrationProblem(FACTORY, ab_parameters(), targets)
    out = tmp_path / "ga"
    first = calibrate_nsga3(problem, pop_size=12, n_gen=5, out=out, progress=False)
    files = sorted(out.glob("nsga3-*-g*.parquet"))
    assert len(files) == 5 and first.n_reused == 0
    # every generation is an ordinary study file: inputs, outputs, status, message
    df, meta = load_study(files[0])
    assert {"load_pct", "toy.a", "toy.b", "y1", "y2", "status"} <= set(df.columns)
    assert len(df) == 12 * 2 and meta["counts"]["converged"] == 24

    # a second identical run replays every generation from disk: same result, no model work
    again = calibrate_nsga3(problem, pop_size=12, n_gen=5, out=out, progress=False)
    assert again.n_reused == again.n_evaluations == first.n_evaluations
    assert again.parameters == first.parameters
    # an interrupted run (the last generation's file missing) recomputes only that generation
    files[-1].unlink()
    resumed = calibrate_nsga3(problem, pop_size=12, n_gen=5, out=out, progress=False)
    assert resumed.n_reused == first.n_evaluations - 12 * 2
    assert resumed.parameters == first.parameters
    # other settings do not collide with these files (names carry a hash of the settings)
    other = calibrate_nsga3(problem, pop_size=12, n_gen=5, seed=1, out=out, progress=False)
    assert other.n_reused == 0

    lsq_out = tmp_path / "lsq"
    a = calibrate_least_squares(problem, out=lsq_out, progress=False)
    fresh = CalibrationProblem(FACTORY, ab_parameters(), targets)
    b = calibrate_least_squares(fresh, out=lsq_out, progress=False)
    assert b.n_reused == b.n_evaluations - 1  # all but the in-process sensitivity probe
    assert a.parameters == b.parameters


def test_result_json_summary_and_validation_table(tmp_path):
    targets = synthetic_targets(TRUE, (50, 100), ["y1", "y2"], status="estimated")
    problem = CalibrationProblem(FACTORY, ab_parameters(), targets)
    res = calibrate_least_squares(problem, progress=False)
    d = json.loads(res.to_json(tmp_path / "result.json").read_text())
    assert d["method"] == "least_squares" and set(d["parameters"]) == set(TRUE)
    assert d["targets"][0]["role"] == "calibration" and d["targets"][0]["status"] == "estimated"
    assert d["correlation"]["toy.a"]["toy.a"] == 1.0
    assert d["history"][0]["n_evaluations"] >= 2
    text = res.summary()
    assert re.search(r"toy\.a = 2\.2 \+- [0-9.]+ \[1\]", text) and "y2 @ load_pct=100" in text
    table = res.targets
    assert list(table.columns) == [
        "output", "conditions", "reference", "uncertainty", "predicted", "error_pct",
        "weighted_residual", "status", "role",
    ]  # fmt: skip
    # validation at loads not used in the calibration (noise-free data: errors at round-off)
    held_out = synthetic_targets(TRUE, (25,), ["y1", "y3"])
    val = predict_targets(FACTORY, res.parameters, held_out)
    assert list(val["role"]) == ["validation", "validation"]
    assert np.abs(val["error_pct"]).max() < 1e-6


def test_read_targets_from_the_engine_reference_table():
    path = ROOT / "models" / "w8l50df" / "shop_trial.csv"
    wanted = ["TC_RPM", "Exh_T", "Exh_T_after_turbine"]
    targets = read_targets(path, outputs=wanted, where={"load_pct": [75]})
    assert [t.output for t in targets] == wanted
    tc = targets[0]
    assert (tc.value, tc.uncertainty, tc.conditions, tc.status) == (
        16690,
        85,
        {"load_pct": 75},
        "published",
    )
    with pytest.raises(CalibrationError, match=r"no rows for output\(s\) \['TC_rpm'\]"):
        read_targets(path, outputs=["TC_rpm"])


def test_evaluations_on_a_local_dask_cluster():
    # the wrapped sensitivity evaluator must be importable and rebuilt in worker processes
    distributed = pytest.importorskip("distributed")
    assert distributed
    targets = synthetic_targets(TRUE, LOADS, ["y1", "y2"], rng=np.random.default_rng(11))
    problem = CalibrationProblem(FACTORY, ab_parameters(), targets)
    local = calibrate_least_squares(problem, progress=False)
    # (its speed is measured by benchmarks/bench_study.py, not here: the machine is shared)
    dask = calibrate_least_squares(problem, workers=2, chunk_size=1, progress=False)
    # same points, same arithmetic: identical results
    assert dask.parameters == local.parameters
    assert dask.uncertainties == local.uncertainties


def test_docs_examples_run():
    text = (ROOT / "docs" / "calibration.md").read_text()
    code = "\n".join(re.findall(r"```python\n(.*?)```", text, flags=re.S))
    assert code.strip()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IdentifiabilityWarning)
        exec(compile(code, "docs/calibration.md", "exec"), {"__name__": "__doc_example__"})
