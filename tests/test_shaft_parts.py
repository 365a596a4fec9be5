"""Shaft-line parts of components/mechanics.py against analytic solutions."""

import numpy as np
import pytest
from seatwin.assembly import System
from seatwin.components.mechanics import (
    BearingFriction,
    Clutch,
    Inertia,
    QuadraticSpeedDependentTorque,
    SpeedSensor,
    Torque,
    TorqueSensor,
)
from seatwin.components.signals import Constant


def test_quadratic_load_spin_down():
    """J dw/dt = -k w^2: w(t) = w0 / (1 + k w0 t / J). The regularisation w sqrt(w^2 + w_s^2)
    changes the torque by (w_s/w)^2/2 < 1e-8 here (w >= 14 rad/s, w_s = 1e-3); rtol 1e-10 of
    the run: 1e-7 relative."""
    s = System("spin_down")
    j = s.add(Inertia("j", J=10.0, w_start=50.0, w_fixed=True, phi_fixed=True))
    load = s.add(QuadraticSpeedDependentTorque("load", k=0.5))
    s.connect(j.flange_b, load.flange)
    t = np.linspace(0.0, 1.0, 11)
    df = s.build().simulate(t, variables=["j.w", "load.tau"], rtol=1e-10, atol=1e-12)
    expected = 50.0 / (1 + 0.5 * 50.0 * t / 10.0)
    np.testing.assert_allclose(df["j.w"], expected, rtol=1e-7)
    np.testing.assert_allclose(df["load.tau"], 0.5 * expected**2, rtol=1e-7)


def test_viscous_bearing_spin_down():
    """tau = d w (no Coulomb part): w(t) = w0 exp(-d t / J) to the run's 1e-10 tolerance."""
    s = System("bearing")
    j = s.add(Inertia("j", J=2.0, w_start=10.0, w_fixed=True, phi_fixed=True))
    b = s.add(BearingFriction("b", tau_coulomb=0.0, d=0.4))
    s.connect(j.flange_a, b.flange)
    t = np.linspace(0.0, 5.0, 6)
    df = s.build().simulate(t, variables=["j.w"], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(df["j.w"], 10.0 * np.exp(-0.4 * t / 2.0), rtol=1e-8)


def _clutch(engaged):
    s = System("clutch")
    a = s.add(Inertia("a", J=1.0, w_start=10.0, w_fixed=True, phi_fixed=True))
    b = s.add(Inertia("b", J=3.0, w_start=0.0, w_fixed=True, phi_fixed=True))
    c = s.add(Clutch("c", tau_max=50.0, w_s=1e-2))
    f = s.add(Constant("f", k=1.0 if engaged else 0.0))
    s.connect(a.flange_b, c.flange_a)
    s.connect(c.flange_b, b.flange_a)
    s.connect(f.y, c.engagement)
    return s.build()


def test_clutch_engaged_conserves_momentum_and_locks():
    """Engaged: the clutch torque is internal, J_a w_a + J_b w_b = 10 N m s stays (rtol 1e-8 of
    the run), and the speeds meet at 10/4 = 2.5 rad/s (tau_max 50 N m locks them in ~0.15 s)."""
    df = _clutch(True).simulate(np.linspace(0.0, 1.0, 11), variables=["a.w", "b.w"])
    np.testing.assert_allclose(df["a.w"] + 3.0 * df["b.w"], 10.0, rtol=1e-7)
    assert df["a.w"].iloc[-1] == pytest.approx(2.5, abs=1e-6)
    assert df["b.w"].iloc[-1] == pytest.approx(2.5, abs=1e-6)


def test_clutch_disengaged_transmits_nothing():
    df = _clutch(False).simulate(np.linspace(0.0, 1.0, 3), variables=["a.w", "b.w"])
    assert np.allclose(df["a.w"], 10.0) and np.allclose(df["b.w"], 0.0)


def test_torque_and_speed_sensors():
    """A constant torque through a torque sensor accelerates an inertia: the sensor reads the
    torque, the speed sensor the speed w = tau t / J (exact for this linear system)."""
    s = System("sensors")
    src = s.add(Torque("src"))
    k = s.add(Constant("k", k=6.0, unit="N.m"))
    ts = s.add(TorqueSensor("ts"))
    j = s.add(Inertia("j", J=2.0, w_fixed=True, phi_fixed=True))
    ws = s.add(SpeedSensor("ws"))
    s.connect(k.y, src.tau)
    s.connect(src.flange, ts.flange_a)
    s.connect(ts.flange_b, j.flange_a)
    s.connect(j.flange_b, ws.flange)
    df = s.build().simulate(np.linspace(0.0, 2.0, 5), variables=["ts.tau", "ws.w"])
    np.testing.assert_allclose(df["ts.tau"], 6.0, rtol=1e-12)
    np.testing.assert_allclose(df["ws.w"], 3.0 * df["time"], rtol=1e-9, atol=1e-12)
