"""The ship shaft line (models/shaft_line.py): torque and power balances, propeller law."""

import math

import numpy as np
import pytest
from seatwin.models.registry import build
from seatwin.models.shaft_line import RPM, wageningen_b_series


@pytest.fixture(scope="module")
def model():
    return build("shaft_line").build()


@pytest.fixture(scope="module")
def op(model):
    return model.steady_state()


def _K(rows, J, P_D=1.0, A=0.7, Z=4):
    return sum(c * J**s * P_D**t * A**u * Z**v for c, s, t, u, v in rows)


def test_b_series_table():
    """39 Kt and 47 Kq terms with the published first and last coefficients (Oosterveld & van
    Oossanen 1975, Table 1), and a B4-70 P/D = 1 whose open-water efficiency peaks near 0.69 at
    J ~ 0.8 as in the published charts (Carlton, Fig. 6.11: 0.65-0.72)."""
    kt, kq = wageningen_b_series()
    assert len(kt) == 39 and len(kq) == 47
    assert kt[0] == (0.00880496, 0, 0, 0, 0) and kt[-1][0] == -0.00146564
    assert kq[0] == (0.00379368, 0, 0, 0, 0) and kq[-1][0] == 0.0000554194
    J = np.linspace(0.05, 1.0, 96)
    eta = J * _K(kt, J) / (2 * math.pi * _K(kq, J))
    assert 0.65 < eta.max() < 0.72
    assert 0.7 < J[np.argmax(eta)] < 0.9


def test_governed_speed_and_torque_balance(op):
    """PI governor: the engine runs at its set point; the engine torque through the gear equals
    the propeller's plus the bearings'. Newton stops at 1e-9 of each scaled residual, which
    leaves the engine's J dw/dt = 0 at ~5e-3 N m of 1.6e5: the balances close to 1e-7."""
    assert op["engine.w"] == pytest.approx(500 * RPM, rel=1e-9)
    ratio = 4.0
    engine_torque = op["combustion.y"]
    assert engine_torque * ratio == pytest.approx(
        op["propeller.tau"] + op["bearings.tau"], rel=1e-7
    )
    assert op["shaft_torque.tau"] == pytest.approx(engine_torque * ratio, rel=1e-7)
    # the clutch's torque acts on its flange_b: negative while flange_b is driven (w_rel < 0)
    assert -op["clutch.tau"] == pytest.approx(engine_torque, rel=1e-7)


def test_power_balance(op):
    """Engine power = propeller power + bearing loss + clutch slip loss (666 W at 4e-3 rad/s of
    slip), to the 1e-7 of the torque balance."""
    P_engine = op["combustion.y"] * op["engine.w"]
    w_p = op["propeller_inertia.w"]
    P_out = (op["propeller.tau"] + op["bearings.tau"]) * w_p
    P_slip = op["clutch.tau"] * op["clutch.w_rel"]
    assert P_slip > 0.0
    assert P_engine == pytest.approx(P_out + P_slip, rel=1e-7)
    assert 7e6 < P_out < 9e6  # an 8 MW class engine at its rated speed


def test_propeller_law(op):
    """T = Kt rho n^2 D^4 and Q = Kq rho n^2 D^5 at J = (1 - w) V / (n D), with Kt, Kq summed
    here from the table. The component regularises n^2 as n sqrt(n^2 + n_s^2) and J as
    V_a n / ((n^2 + n_s^2) D), n_s = 0.01 rev/s: with the same forms the agreement is exact
    (1e-12); the plain forms differ by (n_s/n)^2 ~ 2e-5, which bounds the regularisation."""
    kt, kq = wageningen_b_series()
    n = op["propeller_inertia.w"] / (2 * math.pi)
    D, rho, ns, Va = 5.2, 1025.0, 0.01, 0.8 * op["ship_speed.k"]
    J = Va * n / ((n * n + ns * ns) * D)
    n2 = n * math.sqrt(n * n + ns * ns)
    assert op["propeller.J"] == pytest.approx(J, rel=1e-12)
    assert op["propeller.thrust"] == pytest.approx(_K(kt, J) * rho * n2 * D**4, rel=1e-12)
    assert op["propeller.tau"] == pytest.approx(_K(kq, J) * rho * n2 * D**5, rel=1e-12)
    assert J == pytest.approx(Va / (n * D), rel=(ns / n) ** 2)


def test_slower_ship_loads_the_propeller(model, op):
    slow = model.steady_state(params={"ship_speed.k": 7.0}, guess=op)
    assert slow["propeller.J"] < op["propeller.J"]
    assert slow["governor.y"] > op["governor.y"]
    assert slow["propeller.thrust"] > op["propeller.thrust"]


def test_load_step_recovers_the_set_speed(model, op):
    """A slower ship (more load) from the steady point: the speed dips and the governor brings
    it back (integral action) within 60 s (to 1e-3 rad/s of 52.4)."""
    df = model.simulate(
        np.linspace(0.0, 60.0, 31), initial=op, params={"ship_speed.k": 7.0},
        variables=["engine.w", "governor.y"],
    )  # fmt: skip
    assert df["engine.w"].min() < 500 * RPM - 0.05
    assert df["engine.w"].iloc[-1] == pytest.approx(500 * RPM, abs=1e-3)
