"""Calibration of the W8L50DF engine on synthetic data (issue 6): targets made by the engine at
known turbine scale factors, plus noise of the published uncertainties, are fitted by weighted
least squares with the engine's exact sensitivities; the known values must be recovered within
the reported uncertainty."""

from __future__ import annotations

import numpy as np
import pytest
from seatwin.calibration import (
    CalibrationProblem,
    Target,
    TunedParameter,
    calibrate_least_squares,
)
from seatwin.models.engine_model import Engine
from seatwin.models.engine_study import engine_spec

# a least-squares calibration of the engine (a dozen engine points with sensitivities): 96 s on
# the shared 2-core machine (pytest --durations), so it runs with `pytest -m slow`
pytestmark = pytest.mark.slow

#: the "true" engine: turbine flow and efficiency scale factors away from the file's 0.41, 1.0
TRUE = {"turb.flow_scale": 0.395, "turb.eff_scale": 0.965}
#: the Table 4 outputs at 75 % load with the standard uncertainties of shop_trial.csv
OUTPUTS = {"TC_RPM": 85.0, "Exh_T": 5.0, "Exh_T_after_turbine": 5.0}


def test_least_squares_recovers_known_turbine_factors_from_noisy_engine_data():
    truth = Engine().steady(75.0, overrides=TRUE, chord=False).outputs
    rng = np.random.default_rng(7)
    targets = [
        Target(o, truth[o] + rng.normal(0.0, u), u, {"load_pct": 75.0}, "synthetic")
        for o, u in OUTPUTS.items()
    ]
    params = [
        TunedParameter("turb.flow_scale", 0.33, 0.49, initial=0.41, unit="1"),
        TunedParameter("turb.eff_scale", 0.85, 1.10, initial=1.0, unit="1"),
    ]
    res = calibrate_least_squares(
        CalibrationProblem(engine_spec(), params, targets), progress=False
    )
    assert res.success, res.message
    assert res.jacobian == "exact sensitivities"
    for name, value in TRUE.items():
        sigma = res.uncertainties[name]
        # recovered within 3 reported standard uncertainties (a Gaussian estimate misses by more
        # with probability 0.27 %; the noise is seeded, so the check is deterministic), and the
        # uncertainty is informative: under 5 % of the value (three outputs at the published
        # uncertainties fix the flow factor to about 2.7 %, as in the real Table 4 calibration,
        # 0.3895 +- 0.0104, and the efficiency factor to about 1 %)
        assert abs(res.parameters[name] - value) < 3 * sigma, (name, res.parameters[name], sigma)
        assert sigma < 0.05 * value, (name, sigma)
