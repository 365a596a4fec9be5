"""Model-based diagnosis of the reference engine on a few solved points (slow: each leak point
solves the eight-cylinder cycle, and the first rows solve the anchors they start from; about a
minute on a quiet 2-core machine)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from seatwin.diagnosis.engine_faults import EngineFaultModel
from seatwin.diagnosis.model_based import ModelDiagnoser
from seatwin.models.recordings import flatten_outputs

pytestmark = pytest.mark.slow

#: the paper's inputs (Section 7.2) and the per-cylinder exhaust temperatures
CHANNELS = [
    "TC_RPM",
    "Exh_T",
    "CA_P",
    "CA_T",
    "FOC",
    *(f"Pmax_cyl{k}" for k in range(1, 9)),
    *(f"Exh_T_cyl{k}" for k in range(1, 9)),
]


@pytest.fixture(scope="module")
def model():
    return EngineFaultModel()


def _recording(model, load, amb, overrides, rng=None):
    out = flatten_outputs(model.engine.steady(load, amb, overrides).outputs)
    cond = pd.DataFrame({"load_pct": [load]})
    sigma = pd.Series({c: model.schema.channel(c).sigma_for(cond)[0] for c in CHANNELS})
    y = pd.Series({c: out[c] for c in CHANNELS})
    if rng is not None:
        y = y + rng.normal(0.0, sigma)
    return y, sigma


def test_engine_leak_isolated_with_its_severity(model):
    diag = ModelDiagnoser(model, tol=1e-4, chi2_tol=0.0)
    cond = {"load_pct": 75.0, "ambient_T": 303.15}
    y, s = _recording(model, 75.0, 303.15, {"unit5.ev.leak_lift": 3e-4})
    d = diag.diagnose_row(cond, y, s)
    assert d.condition == "anomalous"
    assert (d.best.hypothesis.fault, d.best.hypothesis.location) == ("ev_leak", 5)
    # noise-free recording of the model itself: the nonlinear fit returns the applied 0.3 mm
    # to the fit tolerance and the steady solves' agreement (3e-5 relative, docs/engine.md)
    assert d.best.severity[0] == pytest.approx(0.3, abs=2e-3)
    # the Gauss-Newton uncertainty at the paper's sensor uncertainties is a few hundredths
    assert 0.0 < d.best.severity_sigma[0] < 0.05
    js = d.as_dict("cylinder", "mm")
    assert js["cylinder"] == 5 and js["fault"] == "ev_leak"


def test_engine_intake_leak_with_noise_and_healthy_row(model):
    rng = np.random.default_rng(7)
    diag = ModelDiagnoser(model)
    cond = {"load_pct": 75.0, "ambient_T": 303.15}
    y, s = _recording(model, 75.0, 303.15, {"unit2.iv.leak_lift": 4e-4}, rng)
    d = diag.diagnose_row(cond, y, s)
    assert (d.best.hypothesis.fault, d.best.hypothesis.location) == ("iv_leak", 2)
    # within four standard uncertainties of the applied 0.4 mm
    assert abs(d.best.severity[0] - 0.4) < 4 * d.best.severity_sigma[0]
    y, s = _recording(model, 75.0, 303.15, {}, rng)
    assert diag.diagnose_row(cond, y, s).condition == "healthy"


def test_engine_rotated_predictions_and_signatures(model):
    """A leak on cylinder k is the first cylinder's relabelled (docs/diagnosis.md, Speed): the
    prediction agrees with a direct solve to the solver's tolerance, the signatures with the
    direct derivatives at the healthy point to the phase pinning of the full cycle (the direct
    ones differ from cylinder to cylinder by up to 2 % on the peak pressures, the relabelled
    ones are alike by construction)."""
    assert model.rotate
    cond = {"load_pct": 75.0, "ambient_T": 303.15}
    change = {"unit5.ev.leak_lift": 2e-4}
    pred = model.predict(cond, change)
    direct = flatten_outputs(model.engine.steady(75.0, 303.15, change).outputs)
    for c in CHANNELS:
        assert pred[c] == pytest.approx(direct[c], rel=2e-5), c
    # the per-cylinder channels moved: cylinder 5 is the one that leaks
    assert np.argmax([pred[f"Exh_T_cyl{k}"] for k in range(1, 9)]) == 4
    params = ["unit1.ev.leak_lift", "unit5.ev.leak_lift", "unit7.iv.leak_lift"]
    rotated = model.sensitivity(cond, {}, params)
    pt = model.engine.steady(75.0, 303.15, {})
    exact = model.engine.sensitivity(pt, params)
    frame = pd.DataFrame({"load_pct": [75.0]})
    for c in [c for c in CHANNELS if c in exact]:
        sigma = model.schema.channel(c).sigma_for(frame)[0]
        for p in params:
            # at 0.3 mm within 0.1 standard uncertainties of the channel
            assert abs(rotated[c][p] - exact[c][p]) * 3e-4 / sigma < 0.1, (c, p)
        # the first cylinder's own: the same derivative (the point's solve apart)
        assert rotated[c]["unit1.ev.leak_lift"] == pytest.approx(
            exact[c]["unit1.ev.leak_lift"], rel=1e-3, abs=1e-6 * sigma / 3e-4
        )


def test_engine_ladder_start_reaches_the_same_fit(model):
    """The nonlinear fit of an intake leak started from the engine's intake ladder
    (``EngineFaultModel.nonlinear_start``) ends where the start from the linear estimate ends:
    the same hypothesis, the severity within 2e-3 mm (the fit tolerance and the solves'
    agreement, as above), in no more model evaluations. The ladder start itself is within
    0.03 mm of the applied 0.3 mm (the ladder at the row's own conditions: only the parabola
    through three 0.1 mm steps between), where the linear estimate is about twice it (the
    response of an intake leak grows faster than its tangent at zero: docs/diagnosis.md)."""
    cond = {"load_pct": 75.0, "ambient_T": 303.15}
    y, s = _recording(model, 75.0, 303.15, {"unit3.iv.leak_lift": 3e-4})
    (h,) = [h for h in model.hypotheses if (h.fault, h.location) == ("iv_leak", 3)]
    y0 = model.predict(cond, {})
    sg = s.to_numpy(float)
    r = (y.to_numpy(float) - np.array([y0[c] for c in CHANNELS])) / sg
    s0, J0 = model.nonlinear_start(h, cond, CHANNELS, r, sg)
    assert s0[0] == pytest.approx(0.3, abs=0.03)
    assert J0.shape == (len(CHANNELS), 1) and np.all(np.isfinite(J0))
    _, sig = ModelDiagnoser(model).signatures(cond, CHANNELS, sg)
    S = sig[h.id][:, 0]
    ok = np.isfinite(S)  # the per-cylinder exhaust temperatures have no exact sensitivity
    assert float(S[ok] @ r[ok] / (S[ok] @ S[ok])) > 0.5  # the linear estimate [mm]
    tight = {"tol": 1e-4, "chi2_tol": 0.0}
    ladder = ModelDiagnoser(model, **tight).diagnose_row(cond, y, s)
    linear = ModelDiagnoser(model, model_starts=False, **tight).diagnose_row(cond, y, s)
    for d in (ladder, linear):
        assert (d.best.hypothesis.fault, d.best.hypothesis.location) == ("iv_leak", 3)
    assert ladder.best.severity[0] == pytest.approx(linear.best.severity[0], abs=2e-3)
    assert ladder.best.evaluations <= linear.best.evaluations
