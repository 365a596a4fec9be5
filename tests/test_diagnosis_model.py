"""Model-based diagnosis on synthetic models with known answers (seatwin.diagnosis.model_based)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from seatwin.diagnosis.model_based import FaultHypothesis, ModelDiagnoser, isolability
from seatwin.models.recordings import Channel, Condition, RecordingSchema, recordings_from_frame

CHANNELS = ["y1", "y2", "y3", "y4", "y5"]
SIGMA = np.array([1.0, 2.0, 0.5, 1.0, 4.0])


class LinearModel:
    """y = b(load) + D dp (+ q * dp^2 on every channel if ``quadratic``): known signatures.

    ``hidden``: channels whose sensitivity the model does not report (the fit must find their
    column from the evaluations).
    """

    location_name = "location"

    def __init__(self, D: dict[str, np.ndarray], quadratic=0.0, hidden=()):
        self.D = {k: np.asarray(v, float) for k, v in D.items()}
        self.quadratic = quadratic
        self.hidden = set(hidden)
        self.schema = RecordingSchema(
            (Condition("load_pct", "%", 0, 110),),
            tuple(Channel(c, "1", float(s)) for c, s in zip(CHANNELS, SIGMA, strict=True)),
            ("fault", "location", "severity"),
        )
        self.hypotheses = [
            FaultHypothesis("leak", int(k[1:]), (k,), (1e-3,), (0.0, 2.0), "mm") for k in self.D
        ]
        self.calls = 0

    def base(self, cond):
        return np.array([10.0, 20.0, 30.0, 40.0, 50.0]) * (1 + cond["load_pct"] / 100)

    def predict(self, cond, changes):
        self.calls += 1
        y = self.base(cond).copy()
        for p, v in changes.items():
            y += self.D[p] * v + self.quadratic * self.D[p] * v**2 * 1e3
        return dict(zip(CHANNELS, y, strict=True))

    def sensitivity(self, cond, changes, parameters):
        self.sensitivity_calls = getattr(self, "sensitivity_calls", 0) + 1
        out = {}
        for i, c in enumerate(CHANNELS):
            if c in self.hidden:
                continue
            out[c] = {
                p: self.D[p][i] * (1 + 2 * self.quadratic * changes.get(p, 0.0) * 1e3)
                for p in parameters
            }
        return out


# signatures per metre of leak (scaled by SIGMA they are far apart: |S_a - S_b| >> 1 at 0.3 mm)
SEPARATE = {
    "p1": [40000.0, 0.0, 10000.0, 0.0, 0.0],
    "p2": [0.0, 60000.0, 0.0, -30000.0, 0.0],
    "p3": [-20000.0, 20000.0, 0.0, 0.0, 200000.0],
}


def _row(model, cond, fault=None, mm=0.0, rng=None):
    changes = {fault: mm * 1e-3} if fault else {}
    y = np.array(list(model.predict(cond, changes).values()))
    if rng is not None:
        y = y + rng.normal(0.0, SIGMA)
    return pd.Series(y, index=CHANNELS), pd.Series(SIGMA, index=CHANNELS)


def test_exact_isolation_and_severity_noise_free():
    model = LinearModel(SEPARATE)
    diag = ModelDiagnoser(model)
    cond = {"load_pct": 75.0}
    for fault, loc in (("p1", 1), ("p2", 2), ("p3", 3)):
        y, s = _row(model, cond, fault, 0.4)
        d = diag.diagnose_row(cond, y, s)
        assert d.condition == "anomalous"
        assert d.best.hypothesis.location == loc
        # linear model, exact data: the fit returns the severity itself
        assert d.best.severity[0] == pytest.approx(0.4, abs=1e-9)
        assert d.confidence > 0.999
    y, s = _row(model, cond)
    d = diag.diagnose_row(cond, y, s)
    assert d.condition == "healthy" and d.best.hypothesis is None
    assert d.chi2_healthy == pytest.approx(0.0, abs=1e-18)


def test_severity_sigma_is_the_linear_covariance_and_matches_the_scatter():
    model = LinearModel(SEPARATE)
    diag = ModelDiagnoser(model)
    cond = {"load_pct": 50.0}
    rng = np.random.default_rng(1)
    est, sig = [], []
    for _ in range(150):
        y, s = _row(model, cond, "p2", 0.5, rng)
        d = diag.diagnose_row(cond, y, s)
        assert d.best.hypothesis.location == 2
        est.append(d.best.severity[0])
        sig.append(d.best.severity_sigma[0])
    S = np.array(SEPARATE["p2"]) * 1e-3 / SIGMA
    expected = 1 / np.linalg.norm(S)  # (S^T S)^-1/2 of the one-component fit [mm]
    np.testing.assert_allclose(sig, expected, rtol=1e-6)
    # 150 samples: the sample standard deviation scatters by 1 / sqrt(2 n) = 5.8 % of the true
    # one; 20 % is 3.5 of those (unbiased linear estimator, mean within 4 standard errors)
    assert np.std(est) == pytest.approx(expected, rel=0.2)
    assert np.mean(est) == pytest.approx(0.5, abs=4 * expected / np.sqrt(150))


def test_false_alarms_at_most_alpha():
    model = LinearModel(SEPARATE)
    diag = ModelDiagnoser(model, alpha=0.01)
    cond = {"load_pct": 60.0}
    rng = np.random.default_rng(2)
    alarms = sum(
        diag.diagnose_row(cond, *_row(model, cond, rng=rng)).condition == "anomalous"
        for _ in range(200)
    )
    # Bonferroni keeps the rate at or below alpha = 1 %: 2 expected; P(>= 8 | 200, 1 %) < 1e-3
    assert alarms < 8


def test_isolation_with_noise_on_recordings():
    model = LinearModel(SEPARATE)
    diag = ModelDiagnoser(model)
    rng = np.random.default_rng(3)
    rows, truth = [], []
    for i in range(60):
        fault = ["p1", "p2", "p3"][i % 3]
        cond = {"load_pct": 40.0 + i}
        y, _ = _row(model, cond, fault, 0.3, rng)
        rows.append({"id": f"r{i}", **cond, **y.to_dict()})
        truth.append(int(fault[1:]))
    rec = recordings_from_frame(pd.DataFrame(rows), model.schema)
    out = diag.diagnose(rec)
    # at 0.3 mm the closest pair of responses is 12.6 scaled units apart (isolability): a
    # misplaced row needs noise of 6.3 standard deviations along their difference (p ~ 1e-10)
    assert [d.best.hypothesis.location for d in out] == truth
    js = out[0].as_dict("location", "mm")
    assert set(js) >= {"id", "condition", "fault", "location", "severity_mm", "confidence"}
    assert js["id"] == "r0" and js["fault"] == "leak" and js["location"] == 1


def test_parallel_signatures_not_isolable_and_extra_channel_named():
    D = {"p1": SEPARATE["p1"], "p2": [2 * v for v in SEPARATE["p1"]], "p3": SEPARATE["p3"]}
    model = LinearModel(D)
    diag = ModelDiagnoser(model)
    cond = {"load_pct": 75.0}
    y0 = np.array(list(model.predict(cond, {}).values()))
    _, sig = diag.signatures(cond, CHANNELS, SIGMA)
    # a channel the recordings lack, on which p1 and p2 differ (p1 moves it, p2 does not)
    candidates = {"y6": {"leak@1": [3.0], "leak@2": [0.0], "leak@3": [0.0]}}
    table = isolability(sig, CHANNELS, severity=0.3, threshold=3.0, candidates=candidates)
    pair = table[(table.a == "leak@1") & (table.b == "leak@2")].iloc[0]
    assert pair.cos == pytest.approx(1.0)  # parallel
    assert pair.distance == pytest.approx(0.0, abs=1e-9)
    assert not pair.isolable
    assert pair.extra_channel == "y6" and pair.distance_with_extra > 0.8  # 3 x 0.3 mm
    other = table[(table.a == "leak@1") & (table.b == "leak@3")].iloc[0]
    assert other.isolable and pd.isna(other.extra_channel)
    assert not pair.nested  # parallel: each explains the other
    # a combined fault contains its parts: only the combined response is told apart
    model.hypotheses.append(FaultHypothesis("both", 13, ("p1", "p3"), (1e-3, 1e-3), (0, 2)))
    _, sig = ModelDiagnoser(model).signatures(cond, CHANNELS, SIGMA)
    table = isolability(sig, CHANNELS, severity=0.3, threshold=3.0)
    pair = table[(table.a == "leak@1") & (table.b == "both@13")].iloc[0]
    assert pair.nested and pair.distance_a_by_b == pytest.approx(0.0, abs=1e-9)
    # p1 alone leaves p3's 0.3 mm response (scaled) unexplained, less its projection on p1
    S1, S3 = (np.array(D[k]) * 1e-3 / SIGMA for k in ("p1", "p3"))
    left = 0.3 * np.linalg.norm(S3 - (S3 @ S1) / (S1 @ S1) * S1)
    assert pair.distance == pytest.approx(left, rel=1e-9) and pair.isolable
    model.hypotheses.pop()
    # diagnosis of a p1 leak cannot prefer either: 0.4 mm on p1 is 0.2 mm on p2
    y, s = _row(model, cond, "p1", 0.4)
    d = diag.diagnose_row(cond, y, s)
    assert d.condition == "anomalous"
    probs = {f.hypothesis.location: f.probability for f in d.fits if f.hypothesis}
    assert probs[1] == pytest.approx(probs[2], rel=1e-6)
    assert probs[1] == pytest.approx(0.5, abs=1e-6)
    assert y0.shape == (5,)


def test_nonlinear_fit_and_channels_without_sensitivity():
    # a quadratic response (10 % more than linear at 0.1 mm... 60 % at 0.6 mm) and two
    # channels the model cannot differentiate: the linear start is off, the fit is not
    model = LinearModel(SEPARATE, quadratic=1.0, hidden=("y2", "y5"))
    diag = ModelDiagnoser(model, tol=1e-6, chi2_tol=0.0, max_iterations=20)
    cond = {"load_pct": 75.0}
    for fault, loc in (("p1", 1), ("p2", 2), ("p3", 3)):
        y, s = _row(model, cond, fault, 0.6)
        d = diag.diagnose_row(cond, y, s)
        assert d.best.hypothesis.location == loc
        lin = [f for f in d.fits if f.hypothesis and f.hypothesis.location == loc][0]
        assert lin.nonlinear and lin.evaluations >= 2
        # noise-free: the fitted severity converges to the true one (Broyden, tol 1e-6 mm)
        assert d.best.severity[0] == pytest.approx(0.6, abs=1e-4)
        assert d.best.chi2 < 1e-4


def test_combined_fault_needs_both_components():
    model = LinearModel(SEPARATE)
    model.hypotheses.append(
        FaultHypothesis("both", 12, ("p1", "p2"), (1e-3, 1e-3), (0.0, 2.0), "mm")
    )
    diag = ModelDiagnoser(model)
    cond = {"load_pct": 75.0}
    y = pd.Series(list(model.predict(cond, {"p1": 3e-4, "p2": 2e-4}).values()), index=CHANNELS)
    d = diag.diagnose_row(cond, y, pd.Series(SIGMA, index=CHANNELS))
    assert d.best.hypothesis.fault == "both"
    np.testing.assert_allclose(d.best.severity, [0.3, 0.2], atol=1e-9)
    # a single fault is not taken for the combined one (the extra component costs c_extra)
    y, s = _row(model, cond, "p1", 0.4)
    assert diag.diagnose_row(cond, y, s).best.hypothesis.fault == "leak"


def test_reused_signatures_start_the_fit_only():
    model = LinearModel(SEPARATE, quadratic=1.0)
    diag = ModelDiagnoser(
        model, tol=1e-6, chi2_tol=0.0, max_iterations=20, reuse_signatures={"load_pct": 10}
    )
    for load in (50.0, 55.0, 70.0):  # 55 reuses 50's signatures, 70 is too far
        cond = {"load_pct": load}
        y, s = _row(model, cond, "p2", 0.5)
        d = diag.diagnose_row(cond, y, s)
        # the healthy point and the fit are the row's own: the severity is still exact
        assert d.best.hypothesis.location == 2
        assert d.best.severity[0] == pytest.approx(0.5, abs=1e-4)
    assert model.sensitivity_calls == 2


def test_isolability_table_names_the_channel_that_separates():
    from seatwin.diagnosis.model_based import isolability_table

    # p1 and p2 differ only on y5, which is not recorded and has no exact sensitivity
    D = {"p1": [40000.0, 0, 0, 0, 0], "p2": [40000.0, 0, 0, 0, 80000.0], "p3": SEPARATE["p3"]}
    model = LinearModel(D, hidden=("y5",))
    diag = ModelDiagnoser(model)
    cond = {"load_pct": 75.0}
    rec = ["y1", "y2", "y3", "y4"]
    left = isolability_table(diag, cond, rec, candidates=["y5"], severity=0.3)
    assert left.attrs["left_out"] == ["y5"]  # no sensitivity and no secant asked for
    row = left[(left.a == "leak@1") & (left.b == "leak@2")].iloc[0]
    assert not row.isolable and pd.isna(row.extra_channel)
    table = isolability_table(diag, cond, rec, candidates=["y5"], severity=0.3, secant=True)
    row = table[(table.a == "leak@1") & (table.b == "leak@2")].iloc[0]
    # the secant gives y5's exact column (linear model, scaled: p1 (40, 0), p2 (40, 20) per
    # mm on y1, y5); p2 explaining p1's 0.3 mm response leaves 0.3 x 40 x 20 / |(40, 20)| =
    # 5.367 (the smaller direction; p1 explaining p2's leaves 0.3 x 20 = 6)
    assert not row.isolable and row.extra_channel == "y5"
    assert row.distance_with_extra == pytest.approx(0.3 * 40 * 20 / np.hypot(40, 20), rel=1e-9)


def test_combined_fault_fit_starts_from_its_part():
    """The nonlinear fit of a combined fault starts from the fitted part (the same minimum from
    a closer start: its first evaluation is the part's optimum, already evaluated)."""
    model = LinearModel(SEPARATE, quadratic=1.0)
    model.hypotheses.append(
        FaultHypothesis("both", 12, ("p1", "p2"), (1e-3, 1e-3), (0.0, 2.0), "mm")
    )
    evaluated = []
    predict = model.predict

    def recording(cond, changes):
        evaluated.append(dict(changes))
        return predict(cond, changes)

    cond = {"load_pct": 75.0}
    y, s = _row(model, cond, "p1", 0.5)
    model.predict = recording
    diag = ModelDiagnoser(model, tol=1e-6, chi2_tol=0.0, max_iterations=20)
    d = diag.diagnose_row(cond, y, s)
    part = next(f for f in d.fits if f.hypothesis and f.hypothesis.id == "leak@1")
    both = next(f for f in d.fits if f.hypothesis and f.hypothesis.id == "both@12")
    assert part.nonlinear and both.nonlinear
    assert part.severity[0] == pytest.approx(0.5, abs=1e-4)
    # after the part's evaluations, the combined fit's first is at (part, 0)
    first = evaluated[part.evaluations + 1]  # after the healthy point and the part's
    assert first == {"p1": pytest.approx(part.severity[0] * 1e-3, rel=1e-12), "p2": 0.0}
    np.testing.assert_allclose(both.severity, [0.5, 0.0], atol=1e-4)
    assert d.best.hypothesis.id == "leak@1"
