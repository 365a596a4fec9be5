"""Known-answer tests of the model-agnostic trust core (seatwin.trust).

Every tolerance states its reason.  "Rounding" tolerances (1e-12 and tighter) are for results
that are exact in real arithmetic and differ only by floating-point rounding of O(n) sums;
statistical tolerances are derived from the estimator's standard error.
"""

from __future__ import annotations

import json
import math
from fractions import Fraction

import numpy as np
import pandas as pd
import pytest
from scipy import stats
from seatwin.trust import robustness as rob
from seatwin.trust import table as tt
from seatwin.trust import validation as val
from seatwin.trust import verification as ver
from seatwin.trust.examples import EXAMPLES
from seatwin.trust.examples.analytic import sensitivities, toy_model
from seatwin.trust.spec import SpecError, SpecIssue, load_spec, parse_spec

ROUND = 1e-12  # rounding-level tolerance for quantities exact in real arithmetic


# --------------------------------------------------------------------------------------------
# Spearman (Eq. 3) and bootstrap
def test_spearman_equals_scipy_without_ties_and_eq3():
    rng = np.random.default_rng(11)
    x = rng.normal(size=200)
    y = x**3 + rng.normal(size=200)
    r = ver.spearman(x, y)
    # Both are Pearson on the ranks 1..n: equal to rounding.
    assert r == pytest.approx(stats.spearmanr(x, y).statistic, abs=ROUND)
    # Without ties Eq. 3 is algebraically identical to Pearson on ranks.
    assert ver.spearman_eq3(x, y) == pytest.approx(r, abs=ROUND)


def test_spearman_equals_scipy_with_ties_but_eq3_does_not():
    rng = np.random.default_rng(12)
    x = rng.integers(0, 5, size=60).astype(float)  # heavy ties
    y = x + rng.integers(0, 3, size=60)
    r = ver.spearman(x, y)
    assert r == pytest.approx(stats.spearmanr(x, y).statistic, abs=ROUND)
    # Eq. 3 assumes untied ranks; with this many ties it is visibly off (documented caveat).
    assert abs(ver.spearman_eq3(x, y) - r) > 1e-3
    # Hand-checkable case: x = [1,2,2,3], y = [1,3,2,4]; mid-ranks x: [1,2.5,2.5,4],
    # y: [1,3,2,4]; Pearson of those = 4.5 / sqrt(4.5 * 5) = 0.948683...
    assert ver.spearman([1, 2, 2, 3], [1, 3, 2, 4]) == pytest.approx(
        4.5 / math.sqrt(4.5 * 5), abs=ROUND
    )


def test_spearman_of_monotone_data_is_one():
    x = np.linspace(0.1, 3.0, 50)
    assert ver.spearman(x, np.exp(x)) == 1.0  # identical ranks: exactly 1
    assert ver.spearman(x, -np.log(x)) == -1.0
    X = pd.DataFrame({"a": x, "b": x[::-1]})
    Y = pd.DataFrame({"u": x**2, "v": 1 / x})
    m = ver.spearman_matrix(X, Y)
    assert m.loc["a", "u"] == 1.0 and m.loc["a", "v"] == -1.0 and m.loc["b", "u"] == -1.0


@pytest.mark.parametrize("method", ["percentile", "bca"])
def test_bootstrap_ci_strong_correlation_excludes_zero_noise_includes_zero(method):
    rng = np.random.default_rng(2025)
    x = rng.normal(size=60)
    y = x + 0.3 * rng.normal(size=60)  # population rho_s about 0.95
    z = rng.normal(size=60)  # independent of x
    strong = ver.bootstrap_spearman(x, y, n_boot=2000, method=method, seed=1)
    noise = ver.bootstrap_spearman(x, z, n_boot=2000, method=method, seed=1)
    assert strong.low > 0.8 and strong.high <= 1.0
    # With fixed seeds the outcome is deterministic.  A 95 % CI of an independent pair
    # misses 0 for about 5 % of samples (those that look correlated by chance), so first
    # check this sample is a typical null one by scipy's test, then that the CI contains 0.
    assert stats.spearmanr(x, z).pvalue > 0.2
    assert noise.low < 0 < noise.high
    assert str(strong.method_used) == method
    again = ver.bootstrap_spearman(x, y, n_boot=2000, method=method, seed=1)
    assert (again.low, again.high) == (strong.low, strong.high)  # seeded: reproducible


def test_bca_agrees_with_scipy_bootstrap():
    # Same method, independent resamples: the CI limits differ only by Monte Carlo error of
    # the bootstrap quantiles.  With B = 20000 the standard error of a 2.5 % quantile is about
    # sqrt(0.025*0.975/B) / phi(1.96) * se = 0.019 se; 0.12 se is about 6 such errors.
    rng = np.random.default_rng(5)
    data = rng.exponential(size=80)  # skewed: BCa and percentile differ
    ours = ver.bootstrap_ci(lambda a: a.mean(axis=1), [data], n_boot=20000, method="bca", seed=3)
    ref = stats.bootstrap(
        (data,), np.mean, n_resamples=20000, method="BCa", rng=np.random.default_rng(4)
    )
    se = ref.standard_error
    assert ours.low == pytest.approx(ref.confidence_interval.low, abs=0.12 * se)
    assert ours.high == pytest.approx(ref.confidence_interval.high, abs=0.12 * se)


def test_percentile_agrees_with_scipy_bootstrap_and_degenerate_bca_is_a_point():
    # independent resamples of the same method: the limits differ by the Monte Carlo error of
    # the 2.5/97.5 % quantiles, about 0.019 se for B = 20000 (see above); 0.12 se is 6 of them
    rng = np.random.default_rng(6)
    data = rng.exponential(size=80)
    ours = ver.bootstrap_ci(
        lambda a: a.mean(axis=1), [data], n_boot=20000, method="percentile", seed=3
    )
    ref = stats.bootstrap(
        (data,), np.mean, n_resamples=20000, method="percentile", rng=np.random.default_rng(4)
    )
    se = ref.standard_error
    assert ours.low == pytest.approx(ref.confidence_interval.low, abs=0.12 * se)
    assert ours.high == pytest.approx(ref.confidence_interval.high, abs=0.12 * se)
    # a monotone response: every resampled rho is 1; scipy's BCa has no interval (NaN), ours
    # is the point 1 (why trust/bootstrap.py keeps its own bootstrap)
    x = np.arange(20.0)
    res = ver.bootstrap_spearman(x, x**3, n_boot=500, method="bca", seed=0)
    # (1 to rounding of the rank correlation: 1e-12)
    assert float(res.low) == pytest.approx(1.0, abs=1e-12)
    assert float(res.high) == pytest.approx(1.0, abs=1e-12)


def test_tradeoff_checks_verdicts():
    rng = np.random.default_rng(7)
    n = 80
    X = pd.DataFrame({"T": rng.uniform(15, 45, n), "leak": rng.uniform(0, 0.5, n)})
    Y = pd.DataFrame(
        {
            "up": 2 * X["T"] + rng.normal(0, 1, n),  # increasing in T
            "down": -X["T"] + rng.normal(0, 1, n),  # decreasing in T
            "flat": rng.normal(size=n),  # independent of T
        }
    )
    expected = {"T": {"up": 1, "down": 1, "flat": 1}}
    c = ver.tradeoff_checks(X, Y, expected, n_boot=1000, seed=0)
    v = c.set_index(["input", "output"])["verdict"]
    assert v[("T", "up")] == "confirmed"
    assert v[("T", "down")] == "contradicted"  # significant, wrong sign
    assert v[("T", "flat")] == "not significant"
    assert v[("leak", "up")] == "no expectation"
    verdict, reason = ver.tradeoff_verdict(c)
    assert verdict == "partial" and "contradicted: T->down" in reason
    table = ver.tradeoff_table(c)
    assert table.loc["up", "T DT"] == "↑" and table.loc["down", "T Reference"] == "↑"
    assert table.loc["down", "T DT"] == "↓" and table.loc["flat", "T DT"] == "n.s."


# --------------------------------------------------------------------------------------------
# Uncertainty ratio (Eqs. 4-6)
@pytest.mark.parametrize("a", [3.7, -0.2, 1e6, -1e-6])
def test_uncertainty_ratio_of_linear_map_is_one(a):
    rng = np.random.default_rng(3)
    x = rng.uniform(15, 45, 524)
    # minmax(a x + b) = minmax(x) (a > 0) or 1 - minmax(x) (a < 0): same variance exactly.
    # The offset b = 5a keeps the rounding of a x + b at the relative level of x itself.
    assert rob.uncertainty_ratio(x, a * x + 5.0 * a) == pytest.approx(1.0, abs=ROUND)


def test_uncertainty_ratio_of_square_on_unit_interval_exact():
    # x_i = i/m on [0, 1]: min-max normalisation leaves x and y = x^2 unchanged (min 0, max 1),
    # so R = [sum y^2 - (sum y)^2/n] / [sum x^2 - (sum x)^2/n] (the n-1 cancels), computed
    # here in exact rational arithmetic.  As m -> infinity it tends to
    # Var(U^2)/Var(U) = (1/5 - 1/9) / (1/12) = 16/15.
    m = 100
    xs = [Fraction(i, m) for i in range(m + 1)]
    n = len(xs)

    def ss(v):
        return sum(t * t for t in v) - sum(v) ** 2 / n

    exact = ss([t * t for t in xs]) / ss(xs)
    x = np.arange(m + 1) / m
    assert rob.uncertainty_ratio(x, x**2) == pytest.approx(float(exact), rel=ROUND)
    assert float(exact) == pytest.approx(16 / 15, abs=0.02)  # O(1/m) from the limit
    assert float(exact) > 1  # y = x^2 fails the paper's criterion on [0, 1]
    # ...but is ~1 on [10, 11], where x^2 is nearly affine: R depends on the chosen range.
    x2 = 10 + x
    assert rob.uncertainty_ratio(x2, x2**2) == pytest.approx(1.0, abs=5e-3)


def test_ratio_table_normalisation_and_convergence():
    rng = np.random.default_rng(9)
    X = pd.DataFrame({"T": np.tile(rng.uniform(0, 1, 100), 2)})
    load = np.repeat([50, 100], 100)
    Y = pd.DataFrame({"y": 3 * X["T"] + 10 * load})  # affine per load, load-dominated
    per = rob.uncertainty_ratios(X, Y, groups=load)
    assert np.allclose(per["ratio"], 1.0, atol=ROUND) and not per["passed"].any()
    pooled = rob.uncertainty_ratios(X, Y, groups=load, normalise="pooled")
    # Pooled range of y: 3*T + 10*load spans ~ 503 (0..3 at 500 and 1000): per-load spread 3,
    # so R = (3/503)^2 * Var(T)/Var(T) ~ 3.6e-5 up to the sample min/max of T.
    assert np.all(pooled["ratio"] < 1e-4) and pooled["passed"].all()
    boot = rob.uncertainty_ratios(X, Y, groups=load, normalise="pooled", n_boot=200, seed=1)
    assert np.all((boot["ci_low"] <= boot["ratio"]) & (boot["ratio"] <= boot["ci_high"]))
    conv = rob.ratio_convergence(X["T"][:100], Y["y"][:100], n_points=5)
    assert conv["n"].iloc[-1] == 100 and conv["ratio"].iloc[-1] == pytest.approx(1.0, abs=ROUND)


def test_elasticity_of_power_law():
    # y = c x^b: d ln y / d ln x = b everywhere; the linear-regression surrogate at the mean
    # of a narrow range approximates it to O((range/mean)^2): 2 % of x -> 1e-3 tolerance.
    x = np.linspace(99, 101, 50)
    e = rob.elasticity_regression(pd.DataFrame({"x": x}), pd.DataFrame({"y": 2 * x**1.7}))
    assert e["elasticity"].iloc[0] == pytest.approx(1.7, abs=1e-3)
    assert rob.elasticity(3.0, 2.0, 4.0) == 1.5


# --------------------------------------------------------------------------------------------
# Validation: percentage errors (Eq. 2) and ASME V&V 20
def test_vv20_textbook_example():
    # Hand arithmetic:
    #   row A: S = 130, D = 100 -> E = 30.  u_num = 3.
    #          u_input^2 = (dS/dx1 u1)^2 + (dS/dx2 u2)^2 = (2*1.2)^2 + (-1.6*2.0)^2
    #                    = 5.76 + 10.24 = 16 -> u_input = 4.
    #          u_D = 12.  u_val = sqrt(3^2 + 4^2 + 12^2) = sqrt(169) = 13; U = 2*13 = 26.
    #          |E| = 30 > 26 -> model error real; delta_model in [30-26, 30+26] = [4, 56].
    #   row B: S = 80 -> E = -20, same u: |E| = 20 <= 26 -> within; [-46, 6].
    #   correlated inputs rho12 = 0.5: u_input^2 = 16 + 2*0.5*(2.4)*(-3.2) = 16 - 7.68 = 8.32.
    ref = pd.DataFrame(
        {
            "output": ["y", "y"],
            "condition": ["A", "B"],
            "value": [100.0, 100.0],
            "u_meas": [12.0, 12.0],
            "status": ["published", "derived"],
        }
    )
    sens = pd.DataFrame({"x1": [2.0, 2.0], "x2": [-1.6, -1.6]})
    u_in = val.input_uncertainty(sens, {"x1": 1.2, "x2": 2.0})
    assert u_in.tolist() == pytest.approx([4.0, 4.0], abs=ROUND)
    rho = pd.DataFrame([[1, 0.5], [0.5, 1]], index=["x1", "x2"], columns=["x1", "x2"])
    u_corr = val.input_uncertainty(sens, {"x1": 1.2, "x2": 2.0}, correlation=rho)
    assert u_corr.iloc[0] ** 2 == pytest.approx(8.32, abs=ROUND)
    pred = {("y", "A"): 130.0, ("y", "B"): 80.0}
    r = val.vv20_validation(ref, pred, u_num=3.0, u_input=u_in.to_numpy(), k=2.0)
    a, b = r.iloc[0], r.iloc[1]
    assert (a["E"], a["u_val"], a["U_val"]) == pytest.approx((30.0, 13.0, 26.0), abs=ROUND)
    assert (a["delta_model_low"], a["delta_model_high"]) == pytest.approx((4.0, 56.0), abs=ROUND)
    assert a["verdict"] == val.VV20_EXCEEDS and bool(a["model_error_real"])
    assert a["E_pct"] == pytest.approx(30.0, abs=ROUND) and a["dominant"] == "u_D"
    assert b["verdict"] == val.VV20_WITHIN and not bool(b["model_error_real"])
    assert b["status"] == "derived"  # the reference status is carried to the row
    # Unknown u_D: within k*sqrt(3^2+4^2) = 10 is still "within" (u_D can only widen u_val);
    # beyond it the verdict cannot be given.
    ref2 = ref.assign(u_meas=np.nan)
    r2 = val.vv20_validation(ref2, {("y", "A"): 130.0, ("y", "B"): 95.0}, u_num=3.0, u_input=4.0)
    assert r2["verdict"].iloc[0] == "not assessable (u_D unknown)"
    assert r2["verdict"].iloc[1] == val.VV20_WITHIN


def test_percentage_validation_limits_combination_and_verdicts():
    ref = pd.DataFrame(
        {
            "output": ["Exh_T", "Exh_T", "FOC", "FOC"],
            "condition": [100, 25, 100, 25],
            "value": [750.0, 400.0, 190.0, 200.0],
            "status": ["published", "published", "derived", "estimated"],
        }
    )
    # Exh_T +4 % at 750 K = +30 K; FOC -3.0 % exactly on the +-3 % limit (paper's Table 10).
    pred = {
        ("Exh_T", 100): 780.0,
        ("Exh_T", 25): 404.0,
        ("FOC", 100): 190.0 * 0.97,
        ("FOC", 25): 201.0,
    }
    limits = {"Exh_T": {"pct": 5.0, "abs": 25.0, "unit": "K"}, "FOC": 3.0}
    both = val.percentage_validation(ref, pred, limits, combine="both")
    # "both": effective limit min(5 % * 750, 25) = 25 K -> 30 K fails; at 400 K min(20, 25) = 20.
    assert both["limit_eff_abs"].tolist()[:2] == pytest.approx([25.0, 20.0])
    assert both["governing"].tolist()[:2] == ["abs", "pct"]
    assert both["passed"].tolist() == [False, True, True, True]
    assert both["error_pct"].iloc[2] == pytest.approx(-3.0, abs=ROUND)
    assert both["status"].tolist() == ref["status"].tolist()
    assert val.validation_verdict(both)[0] == "partial"  # FOC passes, Exh_T does not
    either = val.percentage_validation(ref, pred, limits, combine="either")
    assert either["passed"].all() and val.validation_verdict(either)[0] == "pass"
    worse = {k: v * 1.2 for k, v in pred.items()}
    assert val.validation_verdict(val.percentage_validation(ref, worse, limits))[0] == "fail"
    t10 = val.table10(both)
    assert t10.loc["Exh_T", "Acceptable Error"] == "±5 (±25 K)"
    assert t10.loc["Exh_T", "100"] == 4.0


# --------------------------------------------------------------------------------------------
# Solution verification
@pytest.mark.parametrize(
    "h,p", [([0.1, 0.2, 0.4], 2.0), ([0.1, 0.15, 0.3], 2.0), ([0.02, 0.05, 0.07], 1.3)]
)
def test_gci_recovers_manufactured_order(h, p):
    # f_h = f0 + C h^p: eps32/eps21 = r21^p (r32^p - 1)/(r21^p - 1), so Celik's equation holds
    # exactly at the true p; f_ext = f0 exactly and, since f_ext - f1 = (f1 - f2)/(r21^p - 1),
    # GCI_fine = 1.25 |f1 - f_ext| / |f1| = 1.25 |C| h1^p / |f1|.  Tolerance 1e-9: the
    # differences eps are O(1e-2..1e-3) of f, losing about 3 digits to cancellation.
    f0, C = 2.5, -0.8
    f = [f0 + C * hh**p for hh in h]
    g = ver.grid_convergence(h[::-1], f[::-1], p_formal=p).iloc[0]  # any input order
    assert g["convergence"] == "monotone"
    assert g["p"] == pytest.approx(p, rel=1e-9)
    assert g["f_ext"] == pytest.approx(f0, rel=1e-9)
    f1 = f0 + C * h[0] ** p
    assert g["gci_fine"] == pytest.approx(1.25 * abs(C) * h[0] ** p / abs(f1), rel=1e-9)
    assert g["gci_fine_abs"] == pytest.approx(1.25 * abs(C) * h[0] ** p, rel=1e-9)
    assert g["note"] == ""


def test_gci_oscillatory_divergent_exact():
    # Oscillatory: eps21 = -0.03, eps32 = 0.06 -> R = -0.5; U = (1.04 - 0.98)/2 = 0.03.
    osc = ver.grid_convergence([1, 2, 4], [1.01, 0.98, 1.04]).iloc[0]
    assert osc["convergence"] == "oscillatory"
    assert osc["gci_fine_abs"] == pytest.approx(0.03, abs=ROUND)
    # Divergent: eps21 = 0.1, eps32 = 0.05 -> R = 2: no order, no GCI.
    div = ver.grid_convergence([1, 2, 4], [1.0, 1.1, 1.15]).iloc[0]
    assert div["convergence"] == "divergent" and np.isnan(div["gci_fine"])
    assert np.isnan(div["u_num"])
    ex = ver.grid_convergence([1, 2, 4], [3.0, 3.0, 3.0]).iloc[0]
    assert ex["convergence"] == "exact" and ex["gci_fine"] == 0.0
    # Two grids with the formal order: Fs = 3.
    assert ver.gci_two_grids(1.0, 1.04, 2.0, 2.0) == pytest.approx(3 * 0.04 / 3, abs=ROUND)
    assert ver.richardson_extrapolation(1.01, 1.04, 2.0, 2.0) == pytest.approx(1.0, abs=ROUND)


# --------------------------------------------------------------------------------------------
# Sobol indices
def _ishigami(d: pd.DataFrame, a: float = 7.0, b: float = 0.1) -> np.ndarray:
    return np.sin(d["x1"]) + a * np.sin(d["x2"]) ** 2 + b * d["x3"] ** 4 * np.sin(d["x1"])


@pytest.mark.parametrize("method", ["random", "sobol"])
def test_sobol_ishigami(method):
    # Analytic (Ishigami & Homma 1990; a = 7, b = 0.1): V = a^2/8 + b pi^4/5 + b^2 pi^8/18 + 1/2,
    # V1 = (1 + b pi^4/5)^2 / 2, V2 = a^2/8, V3 = 0, V13 = b^2 pi^8 (1/18 - 1/50).
    a, b, pi = 7.0, 0.1, math.pi
    V = a**2 / 8 + b * pi**4 / 5 + b**2 * pi**8 / 18 + 0.5
    V1, V2, V13 = 0.5 * (1 + b * pi**4 / 5) ** 2, a**2 / 8, b**2 * pi**8 * (1 / 18 - 1 / 50)
    S = {"S1": [V1 / V, V2 / V, 0.0], "ST": [(V1 + V13) / V, V2 / V, V13 / V]}
    assert np.round(S["S1"], 4).tolist() == [0.3139, 0.4424, 0.0]
    assert np.round(S["ST"], 4).tolist() == [0.5576, 0.4424, 0.2437]
    res = rob.sobol_analyze(
        _ishigami,
        {k: (-pi, pi) for k in ("x1", "x2", "x3")},
        n=8192,
        method=method,
        n_boot=400,
        seed=42,
    )
    # Tolerance: 4 bootstrap standard errors per index (two-sided normal tail 6e-5, so the
    # six comparisons fail by chance with probability < 4e-4).  For iid sampling the bootstrap
    # SE is consistent; for the Sobol' sequence it overstates the (smaller) QMC error, so the
    # same bound is conservative.  The SEs themselves must be small for the test to mean
    # something.
    for key in ("S1", "ST"):
        se = res[f"{key}_se"].to_numpy()
        assert np.all(se < 0.025)
        assert np.all(np.abs(res[key].to_numpy() - S[key]) <= 4 * se), (key, res)


def test_sobol_estimators_equal_salib_analyze_on_the_same_sample():
    from SALib.analyze import sobol as salib_sobol

    pi = math.pi
    problem = {"num_vars": 3, "names": ["x1", "x2", "x3"], "bounds": [[-pi, pi]] * 3}
    design = rob.saltelli_design({k: (-pi, pi) for k in problem["names"]}, 1024, seed=5)
    y = _ishigami(design[problem["names"]]).to_numpy()
    # SALib's analyze standardises Y first; Saltelli's first-order estimator is not invariant
    # to a shift of the output (the others are), so compare on the standardised output
    y = (y - y.mean()) / y.std()
    ours = rob.sobol_from_design(design, y, first_order="saltelli", n_boot=0)
    # SALib's layout: per base row j, [A_j, AB_1j, AB_2j, AB_3j, B_j]
    order = ["A", "x1", "x2", "x3", "B"]
    Y = np.stack([y[(design["block"] == b).to_numpy()] for b in order], axis=1).ravel()
    ref = salib_sobol.analyze(problem, Y, calc_second_order=False, print_to_console=False)
    # the same estimators (Saltelli 2010 first order, Jansen total) on the same numbers:
    # equal to rounding of O(n) sums
    assert np.allclose(ours["S1"], ref["S1"], rtol=0, atol=1e-12)
    assert np.allclose(ours["ST"], ref["ST"], rtol=0, atol=1e-12)


# --------------------------------------------------------------------------------------------
# Trust table, envelope, non-regression
def _table(**cells):
    c = {}
    for key, v in cells.items():
        step, cond = key.split("_")
        c[(step.capitalize(), cond)] = tt.Cell(v, f"{v} by construction")
    return tt.TrustTable(cells=c, label="v1")


ALL_PASS = dict(
    validation_environment="pass",
    verification_environment="pass",
    verification_anomaly="pass",
    robustness_environment="pass",
    robustness_anomaly="pass",
)


def test_trust_table_verdict_rules():
    assert _table(**ALL_PASS).verdict() == "trustworthy"
    assert _table(**{**ALL_PASS, "robustness_anomaly": "partial"}).verdict() == "partial"
    assert _table(**{**ALL_PASS, "verification_anomaly": "fail"}).verdict() == "not trustworthy"
    missing = dict(ALL_PASS)
    del missing["robustness_environment"]
    t = _table(**missing)
    assert t.verdict() == "partial" and "Robustness/environment: not assessed" in t.verdict_reason()
    assert tt.TrustTable().verdict() == "not trustworthy"  # nothing assessed
    # Validation under anomalies is not required (blank in Table 5), but counts when assessed.
    assert _table(**ALL_PASS, validation_anomaly="fail").verdict() == "not trustworthy"
    cv = _table(**{**ALL_PASS, "robustness_anomaly": "fail"}).condition_verdicts()
    assert cv == {"environment": "trustworthy", "anomaly": "not trustworthy"}
    md = _table(**ALL_PASS).to_markdown()
    assert "| Validation | Acceptable Errors | Pass | — |" in md
    assert "<table" in _table(**ALL_PASS).to_html()


def test_envelope_extension_rule_and_non_regression():
    prev_ok = tt.Assessment(_table(**ALL_PASS), label="v1")
    no_val = {k: v for k, v in ALL_PASS.items() if not k.startswith("validation")}
    new = _table(**no_val)
    assert new.verdict() == "partial"  # validation missing
    ext = tt.carry_over_validation(prev_ok, new, "2-A")
    cell = ext.cell("Validation", "environment")
    assert cell.verdict == "pass" and cell.carried_over and "Phase 2-A" in cell.reason
    assert ext.verdict() == "trustworthy"
    # A previous version that was only partially assured cannot pass validation on.
    prev_partial = _table(**{**ALL_PASS, "robustness_anomaly": "partial"})
    ext2 = tt.carry_over_validation(prev_partial, new, "envelope extension")
    assert ext2.cell("Validation", "environment").verdict == "not assessed"
    assert "not fully assured" in ext2.cell("Validation", "environment").reason
    # A sub-model modification always needs new validation.
    mod = tt.carry_over_validation(prev_ok, new, "modification")
    assert "re-calibration" in mod.cell("Validation", "environment").reason
    assert mod.verdict() == "partial"
    # Non-regression report.
    r_old = pd.DataFrame({"input": ["T"], "output": ["y"], "ratio": [0.2], "passed": [True]})
    r_new = pd.DataFrame(
        {"input": ["T", "T"], "output": ["y", "z"], "ratio": [1.3, 0.1], "passed": [False, True]}
    )
    a_old = tt.Assessment(prev_ok.table, ratios=r_old)
    a_new = tt.Assessment(
        ext.with_cell("Robustness", "environment", tt.Cell("partial", "y fails")), ratios=r_new
    )
    diff = tt.compare_assessments(a_old, a_new).set_index(["step", "check", "key"])
    assert diff.loc[("Validation", "cell", "environment"), "change"] == "carried over"
    assert diff.loc[("Robustness", "cell", "environment"), "change"] == "regressed"
    assert diff.loc[("Robustness", "uncertainty ratio", "T|y"), "delta"] == pytest.approx(1.1)
    assert diff.loc[("Robustness", "uncertainty ratio", "T|z"), "change"] == "added"
    assert diff.loc[("Overall", "verdict", ""), "change"] == "regressed"


# --------------------------------------------------------------------------------------------
# Study specification
EXAMPLE = EXAMPLES / "analytic.toml"


def _issues(text: str) -> dict[str, SpecIssue]:
    with pytest.raises(SpecError) as exc:
        parse_spec(text, source="bad.toml")
    return {i.key: i for i in exc.value.issues}


def _edit(old: str, new: str) -> str:
    text = EXAMPLE.read_text()
    assert old in text
    return text.replace(old, new, 1)


def test_spec_example_loads():
    s = load_spec(EXAMPLE)
    assert list(s.inputs) == ["T_amb", "leak", "load_pct"]
    assert s.inputs_of("anomaly") == ["leak"]
    assert s.limits["t_exh"].text() == "±5 (±25 K)"
    assert set(s.cases) == {"H1", "H2", "A1", "A2"}
    assert s.cases["A2"].n_points == 131 * 2 * 4 and len(s.case_design("A2")) == 1048
    ref = s.reference_frame()
    assert len(ref) == 12 and set(ref["status"]) == {"estimated"}
    assert ref.loc[4, "u_meas"] == pytest.approx(735.0 * 0.005)  # u_meas_pct = 0.5


def test_spec_errors_name_key_and_line():
    text = _edit('kind = "environment"\nunit = "degC"', 'kindd = "environment"\nunit = "degC"')
    iss = _issues(text)
    assert "inputs.T_amb.kindd" in iss and "unknown key" in iss["inputs.T_amb.kindd"].message
    line = text.splitlines()[iss["inputs.T_amb.kindd"].line - 1]
    assert line.startswith("kindd")  # the line number points at the offending key
    assert "inputs.T_amb.kind" in iss  # ... and the now missing required key is reported

    iss = _issues(
        _edit(
            'status = "estimated"\nsource = "synthetic"\n\n[[reference]]\noutput = '
            '"speed"\ncondition = 75',
            'status = "measured"\nsource = "synthetic"\n\n'
            '[[reference]]\noutput = "speed"\ncondition = 75',
        )
    )
    assert "reference[0].status" in iss and "'published'" in iss["reference[0].status"].message

    iss = _issues(_edit("[tradeoffs.T_amb]\nspeed = 1", "[tradeoffs.T_amb]\nspeed = 2"))
    assert "+1 or -1" in iss["tradeoffs.T_amb.speed"].message

    iss = _issues(_edit("p_max = { pct = 5.0 }\n", ""))
    assert "acceptance.limits.p_max" in iss and "no limit" in iss["acceptance.limits.p_max"].message

    iss = _issues(_edit('vary = ["T_amb"]', 'vary = ["T_ambient"]'))
    assert "cases.H2.vary" in iss and "not a declared input" in iss["cases.H2.vary"].message

    iss = _issues(
        _edit(
            "samples = 40\n",
            "",
        )
    )
    assert "cases.H2.samples" in iss

    with pytest.raises(SpecError) as exc:
        parse_spec("[inputs.x\nkind = 1", source="syntax.toml")
    assert exc.value.issues[0].line == 1 and "TOML syntax" in str(exc.value)


# --------------------------------------------------------------------------------------------
# End to end on the toy analytic model (no runner: evaluations in-process)
def test_toy_assessment_end_to_end(tmp_path):
    s = load_spec(EXAMPLE)
    kinds = {n: i.kind for n, i in s.inputs.items()}
    # Validation (H1) at the reference points, with V&V 20 (u_num = 0: closed form).
    pts = s.reference_points()
    Yv = toy_model(pts)
    pred = pd.DataFrame(
        [
            {"output": o, "condition": c, "predicted": Yv.loc[i, o]}
            for i, c in enumerate(pts["condition"])
            for o in s.outputs
        ]
    )
    ref = s.reference_frame()
    rows = val.percentage_validation(ref, pred, s.limits, combine=s.acceptance.combine)
    assert rows["passed"].all()
    u_x = {n: i.u for n, i in s.inputs.items() if i.u is not None}
    u_in = {}
    for o in s.outputs:
        sens = sensitivities(pts, o)
        sens["load_pct"] = (
            0.6 * Yv[o] / pts["load_pct"]
            if o == "speed"
            else (160.0 / 100 if o == "t_exh" else 180 * 0.7 / 100)
        )
        u = val.input_uncertainty(sens[["T_amb", "load_pct"]], u_x)
        u_in.update({(o, c): v for c, v in zip(pts["condition"], u, strict=True)})
    vv = val.vv20_validation(ref, pred, u_num=0.0, u_input=u_in, k=s.acceptance.k)
    real = vv[vv["verdict"] == val.VV20_EXCEEDS]
    assert ("speed", 75) in set(zip(real["output"], real["condition"], strict=True))
    # Verification (H2, A1): deterministic monotone responses -> rho = +-1, confirmed.
    checks = []
    for code in ("H2", "A1"):
        d = s.case_design(code)
        c = s.cases[code]
        X = d[[*c.vary, "load_pct"]]
        checks.append(
            ver.tradeoff_checks(
                X,
                toy_model(d),
                {k: s.tradeoffs[k] for k in c.vary},
                n_boot=300,
                groups="load_pct",
                seed=0,
            )
        )
    checks = pd.concat(checks, ignore_index=True)
    assert (checks["verdict"] == "confirmed").all()
    # Robustness (A2): one input at a time, four loads.
    d = s.case_design("A2")
    Y = toy_model(d)
    lit = rob.uncertainty_ratios_separate(d, Y, groups="load_pct", normalise="group")
    tex = lit[(lit["input"] == "T_amb") & (lit["output"] == "t_exh")]
    # t_exh is affine in T_amb at fixed load and leak: R = 1 exactly with per-load Eq. 4.
    assert np.allclose(tex["ratio"], 1.0, atol=ROUND) and not tex["passed"].any()
    ratios = rob.uncertainty_ratios_separate(d, Y, groups="load_pct", normalise="pooled")
    assert ratios["passed"].all()
    env = tt.envelope_status({c: s.case_ranges(c) for c in s.cases}, s.envelope)
    assert env.set_index("case")["inside"].to_dict() == {
        "H1": True,
        "H2": False,
        "A1": False,
        "A2": False,
    }
    table = tt.build_trust_table(
        kinds, rows, checks, ratios, vv20=vv, label=s.version, envelope=env
    )
    assert table.verdict() == "trustworthy"
    reason = table.cell("Validation", "environment").reason
    assert "V&V 20: 9/12 rows within" in reason and "model error real for 3: speed@75" in reason
    literal = tt.build_trust_table(kinds, rows, checks, lit, label=s.version)
    # under per-load Eq. 4 the affine responses give R = 1 whatever the slope: those rows are
    # flagged and not judged (before, they failed robustness by construction)
    assert tex["by_construction"].all()
    env_cell = literal.cell("Robustness", "environment")
    assert "R = 1 by construction" in env_cell.reason and "T_amb->t_exh@" in env_cell.reason
    # every output of the toy is affine in the leak at fixed load: nothing left to judge
    assert literal.cell("Robustness", "anomaly").verdict == "not assessed"
    # no failing cell, one not assessed: partial (it was "not trustworthy" by construction)
    assert literal.verdict() == "partial"
    a = tt.Assessment(
        table, label=s.version, validation=rows, vv20=vv, tradeoffs=checks, ratios=ratios
    )
    files = tt.write_report(tmp_path, a, samples=Y.assign(load=d["load_pct"]), samples_by="load")
    for name in (
        "report.md",
        "report.html",
        "trust.json",
        "spearman.png",
        "validation_errors.png",
        "mc_histograms.png",
    ):
        assert files[name].exists() and files[name].stat().st_size > 0
    assert files["spearman.png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    doc = json.loads(files["trust.json"].read_text())
    assert doc["verdict"] == "trustworthy"
    assert {"step", "criterion", "environment", "anomaly"} <= set(doc["table"][0])
