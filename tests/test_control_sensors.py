"""Tests of seatwin.components.control (PID) and seatwin.components.sensors (Sensor, SafetyMonitor).

Every numeric tolerance carries a comment giving its reason. Integration tolerances: simulate()
runs CVODES/IDAS with rtol = 1e-8, atol = 1e-10 by default; over the O(10) time constants of
these runs the global error stays below ~1e-7 of the signal scale (O(1) here), so analytic
comparisons use 1e-6 absolute.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from seatwin.assembly import System
from seatwin.assembly.errors import SolverError
from seatwin.components.control import PID, LimPI, soft_limit
from seatwin.components.sensors import (
    SafetyMonitor,
    Sensor,
    sensor_signals,
    signals_to_record,
)
from seatwin.components.signals import Constant, FirstOrder, Ramp, SmoothSchedule, Step

# global error of rtol=1e-8 integration over ~10 time constants, O(1) signals
INTEGRATION_TOL = 1e-6
ROUNDING = 1e-12  # explicit (non-integrated) expressions of O(1..10) values: a few ulp


# ---------------------------------------------------------------------- helpers
def pi_loop(k, Ti, K, T, r_offset=1.0, r_height=0.0, r_time=0.0, **pid_kw):
    """Set point step -> PID -> first-order plant K/(T s + 1) -> measurement."""
    s = System("loop")
    r = s.add(Step("r", height=r_height, offset=r_offset, start_time=r_time))
    pid = s.add(PID("pid", k=k, Ti=Ti, controller_type="PI", **pid_kw))
    plant = s.add(FirstOrder("plant", k=K, T=T))
    s.connect(r.y, pid.u_s)
    s.connect(plant.y, pid.u_m)
    s.connect(pid.y, plant.u)
    return s


def pi_step_closed_form(t, k, Ti, K, T):
    """Unit set-point step response of PI k(1 + 1/(Ti s)) around K/(T s + 1), zero start.

    Y(s)/R(s) = N(s)/D(s), N = k K (Ti s + 1), D = T Ti s^2 + Ti (1 + k K) s + k K. For distinct
    roots p_i of D, y(t) = N(0)/D(0) + sum_i N(p_i) / (p_i D'(p_i)) exp(p_i t) (residues of
    N/(s D)); complex-conjugate pairs give a real sum.
    """
    a2, a1, a0 = T * Ti, Ti * (1 + k * K), k * K
    disc = np.sqrt(complex(a1 * a1 - 4 * a2 * a0))
    roots = [(-a1 + disc) / (2 * a2), (-a1 - disc) / (2 * a2)]
    y = np.ones_like(t, dtype=complex)  # N(0)/D(0) = 1
    for p in roots:
        y += k * K * (Ti * p + 1) / (p * (2 * a2 * p + a1)) * np.exp(p * t)
    return y.real


# ---------------------------------------------------------------------- soft saturation
def test_soft_limit_is_exact_inside_and_outside_and_c1():
    lo, hi, d = -1.0, 2.0, 0.01
    v = np.linspace(-3.0, 4.0, 70001)
    y = soft_limit(v, lo, hi, d)
    inside = (v >= lo + d) & (v <= hi - d)
    assert np.array_equal(y[inside], v[inside])  # identity: no arithmetic besides +0
    assert np.all(np.abs(y[v >= hi + d] - hi) <= ROUNDING)  # hi + (v - hi) - (v - hi): rounding
    assert np.all(np.abs(y[v <= lo - d] - lo) <= ROUNDING)
    assert np.all(y <= hi) and np.all(y >= lo)
    # C1: the slope changes by at most O(h/delta) between neighbours (no jump); h = 1e-4
    slope = np.diff(y) / np.diff(v)
    assert np.all(np.abs(np.diff(slope)) < 2 * 1e-4 / (2 * d))  # |y"| <= 1/(2 delta), h = 1e-4
    assert np.all((slope > -1e-9) & (slope < 1 + 1e-9))  # monotone, at most the identity


# ---------------------------------------------------------------------- PI vs closed form
def test_pi_step_with_pole_cancellation_matches_first_order_closed_form():
    # Ti = T cancels the plant pole: y = 1 - exp(-kK t/T), u = 1/K + (k - 1/K) exp(-kK t/T)
    k, K, T = 2.0, 1.5, 3.0
    m = pi_loop(k, T, K, T).build()
    t = np.linspace(0.0, 10.0, 201)
    df = m.simulate(t, variables=["plant.y.y", "pid.y.y", "pid.e"])
    a = k * K / T
    assert np.max(np.abs(df["plant.y.y"] - (1 - np.exp(-a * t)))) < INTEGRATION_TOL
    u_ref = 1 / K + (k - 1 / K) * np.exp(-a * t)
    assert np.max(np.abs(df["pid.y.y"] - u_ref)) < INTEGRATION_TOL


def test_pi_step_underdamped_matches_second_order_closed_form():
    k, Ti, K, T = 2.0, 1.0, 1.5, 3.0  # D(s) = 3 s^2 + 4 s + 3: complex poles, overshoot
    m = pi_loop(k, Ti, K, T).build()
    t = np.linspace(0.0, 15.0, 301)
    df = m.simulate(t, variables=["plant.y.y"])
    ref = pi_step_closed_form(t, k, Ti, K, T)
    assert ref.max() > 1.05  # the case really overshoots
    assert np.max(np.abs(df["plant.y.y"] - ref)) < INTEGRATION_TOL


@pytest.mark.parametrize("k", [0.8, -0.8])
def test_parallel_form_and_action_sign_open_loop(k):
    # constant error e = u_s - u_m = -1: y = k (e + e t / Ti) exactly (I linear in t);
    # k > 0 reverse action (output falls when the measurement is above the set point),
    # k < 0 direct action (output rises)
    s = System("open")
    sp = s.add(Constant("sp", 1.0))
    meas = s.add(Constant("meas", 2.0))
    pid = s.add(PID("pid", k=k, Ti=4.0))
    s.connect(sp.y, pid.u_s)
    s.connect(meas.y, pid.u_m)
    t = np.linspace(0.0, 8.0, 17)
    df = s.build().simulate(t, variables=["pid.y.y"])
    e = -1.0
    ref = k * (e + e * t / 4.0)
    # linear growth is integrated exactly by BDF up to the error-control level (rtol 1e-8 of ~3)
    assert np.max(np.abs(df["pid.y.y"] - ref)) < 1e-7
    assert np.sign(df["pid.y.y"].iloc[-1]) == -np.sign(k)


def test_pi_steady_state_has_zero_error():
    m = pi_loop(2.0, 1.0, 1.5, 3.0, r_offset=0.7).build()
    op = m.steady_state()
    # dI/dt = k/Ti e = 0 is solved by Newton to |residual| < 1e-10: |e| < 1e-10 Ti/k
    assert abs(op["pid.e"]) < 1e-10 * 1.0 / 2.0
    assert op["plant.y.y"] == pytest.approx(0.7, abs=1e-10)


# ---------------------------------------------------------------------- derivative filter
def test_derivative_filter_ramp_response():
    # measurement ramp slope a, set point 0: w = -a t, D = -k Td a (1 - exp(-t N/Td)), D(0) = 0
    k, Td, N, a = 2.0, 1.0, 5.0, 1.0
    s = System("pd")
    z = s.add(Constant("z", 0.0))
    ramp = s.add(Ramp("ramp", height=10.0 * a, duration=10.0))
    pid = s.add(PID("pid", k=k, Td=Td, N=N, controller_type="PD"))
    s.connect(z.y, pid.u_s)
    s.connect(ramp.y, pid.u_m)
    t = np.linspace(0.0, 5.0, 101)
    df = s.build().simulate(t, variables=["pid.D", "pid.y.y"])
    ref = -k * Td * a * (1 - np.exp(-t * N / Td))
    assert df["pid.D"].iloc[0] == pytest.approx(0.0, abs=ROUNDING)  # filter starts at rest
    assert np.max(np.abs(df["pid.D"] - ref)) < INTEGRATION_TOL
    # total output: P + D = k (0 - a t) + D
    assert np.max(np.abs(df["pid.y.y"] - (-k * a * t + ref))) < INTEGRATION_TOL


# ---------------------------------------------------------------------- limits, anti-windup
def _windup_run(anti_windup):
    # set point 2 (unreachable: plant gain 1, output limit 1) for 20 s, then 0.5
    s = pi_loop(
        2.0,
        2.0,
        1.0,
        2.0,
        r_offset=2.0,
        r_height=-1.5,
        r_time=20.0,
        y_min=-1.0,
        y_max=1.0,
        anti_windup=anti_windup,
    )
    t = np.linspace(0.0, 80.0, 801)
    return s.build().simulate(t, variables=["plant.y.y", "pid.y.y", "pid.v", "pid.I"])


def _settling_time(df, t0, target, band):
    after = df[df["time"] >= t0]
    err = np.abs(after["plant.y.y"].to_numpy() - target)
    outside = np.nonzero(err > band)[0]
    if len(outside) == 0:
        return 0.0
    if outside[-1] == len(err) - 1:
        return np.inf
    return float(after["time"].iloc[outside[-1] + 1] - t0)


def test_output_limit_and_anti_windup_recovery():
    aw = _windup_run(True)
    no = _windup_run(False)
    sat = aw[(aw["time"] > 5.0) & (aw["time"] < 20.0)]
    # saturated output equals the limit: beyond delta the soft limit is exactly hi up to rounding
    assert np.all(np.abs(sat["pid.y.y"] - 1.0) <= ROUNDING)
    assert np.all(no.loc[(no["time"] > 5.0) & (no["time"] < 20.0), "pid.y.y"] <= 1.0)
    # just before the set-point change: without anti-windup the integrator has wound up
    # (v = k e (1 + t/Ti) ~ 22), with it v sits at the back-calculation balance
    # v - y = Tt k e / Ti (Tt = Ti here); the transients have decayed to ~exp(-19.9/2) ~ 5e-5
    # of O(1), hence 1e-3
    before_no = no[np.isclose(no["time"], 19.9)]
    before_aw = aw[np.isclose(aw["time"], 19.9)]
    assert before_no["pid.v"].item() > 15.0
    e_aw = 2.0 - before_aw["plant.y.y"].item()
    assert before_aw["pid.v"].item() - 1.0 == pytest.approx(2.0 * e_aw, abs=1e-3)
    t_aw = _settling_time(aw, 20.0, 0.5, 0.02)
    t_no = _settling_time(no, 20.0, 0.5, 0.02)
    assert np.isfinite(t_no)
    assert t_aw < 0.5 * t_no  # at least twice as fast (observed 3.3 s vs 47.9 s)


def test_saturated_steady_state_back_calculation_balance():
    # steady saturated state: dI/dt = 0 gives v - y = Tt k e / Ti, with y = y_max exactly
    k, Ti, Tt = 2.0, 2.0, 0.5
    m = pi_loop(k, Ti, 1.0, 2.0, r_offset=2.0, y_min=-1.0, y_max=1.0, Tt=Tt).build()
    op = m.steady_state()
    assert op["pid.y.y"] == pytest.approx(1.0, abs=ROUNDING)
    e = op["pid.e"]
    assert e == pytest.approx(1.0, abs=1e-9)  # plant output = limit * gain 1; Newton tol 1e-10
    assert op["pid.v"] - op["pid.y.y"] == pytest.approx(Tt * k * e / Ti, abs=1e-9)


def test_limpi_is_a_limited_pi():
    c = LimPI("c", k=1.0, Ti=2.0)
    assert c.controller_type == "PI" and c.anti_windup
    assert {"y_min", "y_max", "Tt", "Ti", "k"} <= set(c.parameters)
    with pytest.raises(ValueError, match="Td > 0"):
        PID("bad", controller_type="PID", Td=0.0)


# ---------------------------------------------------------------------- sensor lag
def test_sensor_lag_step_response():
    tau = 2.0
    s = System("lag")
    u = s.add(Step("u", height=1.0, start_time=0.0))
    sen = s.add(Sensor("sen", tau=tau, x_start=0.0, x_fixed=True))
    s.connect(u.y, sen.u)
    t = np.linspace(0.0, 10.0, 101)
    df = s.build().simulate(t, variables=["sen.y.y"])
    assert np.max(np.abs(df["sen.y.y"] - (1 - np.exp(-t / tau)))) < INTEGRATION_TOL


def test_sensor_starts_in_equilibrium_by_default():
    s = System("eq")
    u = s.add(Constant("u", 3.0))
    sen = s.add(Sensor("sen", tau=5.0, x_start=1.0))  # x_start only a guess
    s.connect(u.y, sen.u)
    df = s.build().simulate(np.linspace(0.0, 5.0, 6), variables=["sen.x"])
    assert np.max(np.abs(df["sen.x"] - 3.0)) < ROUNDING  # dx/dt(0) = 0 solved exactly (linear)


def test_bias_and_drift_add_as_documented():
    bias, drift, t_d = 0.3, 0.01, 5.0
    s = System("bd")
    u = s.add(Constant("u", 1.0))
    sen = s.add(Sensor("sen", tau=1.0, bias=bias, drift=drift, t_drift=t_d))
    s.connect(u.y, sen.u)
    t = np.linspace(0.0, 20.0, 41)
    df = s.build().simulate(t, variables=["sen.y.y", "sen.offset"])
    ref = 1.0 + bias + drift * np.maximum(t - t_d, 0.0)
    # explicit expression of time and a state held constant exactly (equilibrium start)
    assert np.max(np.abs(df["sen.y.y"] - ref)) < ROUNDING
    assert np.max(np.abs(df["sen.offset"] - (ref - 1.0))) < ROUNDING


# ---------------------------------------------------------------------- sensor noise
N_SAMPLES = 4000
TS = 0.1


def _noise_system(seeds=(7,), names=("sen",), sigma=0.5, bias=0.2):
    s = System("noise")
    u = s.add(Constant("u", 0.0))
    sensors = []
    for seed, name in zip(seeds, names, strict=True):
        sen = s.add(
            Sensor(
                name,
                tau=1.0,
                sigma=sigma,
                bias=bias,
                seed=seed,
                sample_period=TS,
                horizon=N_SAMPLES * TS,  # table just long enough: no repetition, cheap lookup
            )
        )
        s.connect(u.y, sen.u)
        sensors.append(sen)
    return s, sensors


def _sample(system, names):
    # one output per sample period, in the middle of it (away from the hold boundaries)
    t = (np.arange(N_SAMPLES) + 0.5) * TS
    df = system.build().simulate(t, variables=[f"{n}.y.y" for n in names])
    return t, df


def test_noise_mean_and_std_within_statistical_bound():
    sigma, bias = 0.5, 0.2
    s, (sen,) = _noise_system(sigma=sigma, bias=bias)
    t, df = _sample(s, ["sen"])
    y = df["sen.y.y"].to_numpy()
    n = len(y)
    # iid N(bias, sigma^2): sample mean ~ N(bias, sigma^2/n), sample std has standard error
    # sigma / sqrt(2 (n - 1)); 4-sigma bounds (false-alarm probability ~6e-5 each)
    assert abs(y.mean() - bias) < 4 * sigma / np.sqrt(n)
    assert abs(y.std(ddof=1) - sigma) < 4 * sigma / np.sqrt(2 * (n - 1))
    # the model's noise is the documented table lookup, exactly (rounding of sigma * w + bias)
    assert np.max(np.abs(y - (bias + sigma * sen.standard_noise(t)))) < ROUNDING


def test_noise_is_sampled_and_held():
    s, (sen,) = _noise_system()
    t = np.array([0.01, 0.05, 0.09, 0.11, 0.19, 0.21])  # three pairs in three sample periods
    df = s.build().simulate(t, variables=["sen.noise"])
    v = df["sen.noise"].to_numpy()
    assert v[0] == v[1] == v[2] and v[3] == v[4]  # held over [k Ts, (k + 1) Ts)
    assert v[2] != v[3] and v[4] != v[5]


def test_noise_same_seed_identical_different_seed_different():
    s1, _ = _noise_system(seeds=(7,))
    s2, _ = _noise_system(seeds=(7,))
    s3, _ = _noise_system(seeds=(8,))
    _, d1 = _sample(s1, ["sen"])
    _, d2 = _sample(s2, ["sen"])
    _, d3 = _sample(s3, ["sen"])
    y1, y2, y3 = (d["sen.y.y"].to_numpy() for d in (d1, d2, d3))
    assert np.array_equal(y1, y2)  # bitwise reproducible for a fixed seed
    assert not np.allclose(y1, y3)
    # independent: sample correlation of independent series ~ N(0, 1/n); 4-sigma bound
    r = np.corrcoef(y1, y3)[0, 1]
    assert abs(r) < 4 / np.sqrt(len(y1))


def test_noise_independent_between_sensors_with_the_same_seed():
    s, _ = _noise_system(seeds=(7, 7), names=("sen_a", "sen_b"))
    _, df = _sample(s, ["sen_a", "sen_b"])
    a, b = df["sen_a.y.y"].to_numpy(), df["sen_b.y.y"].to_numpy()
    assert not np.allclose(a, b)
    assert abs(np.corrcoef(a, b)[0, 1]) < 4 / np.sqrt(len(a))  # as above: 4-sigma bound


def test_noise_is_off_at_sigma_zero_and_steady_state_unaffected():
    s, _ = _noise_system(sigma=0.0)
    m = s.build()
    assert m.steady_state()["sen.y.y"] == pytest.approx(0.2, abs=ROUNDING)
    # noise=True keeps the table so sigma can be switched on as a parameter
    s2 = System("n2")
    u = s2.add(Constant("u", 0.0))
    sen = s2.add(Sensor("sen", sigma=0.0, noise=True))
    s2.connect(u.y, sen.u)
    m2 = s2.build()
    df = m2.simulate([0.05, 0.15], params={"sen.sigma": 2.0}, variables=["sen.noise"])
    assert np.max(np.abs(df["sen.noise"] - 2.0 * sen.standard_noise([0.05, 0.15]))) < ROUNDING


# ---------------------------------------------------------------------- recording, safety
def _ramp_system():
    s = System("ramp_sys")
    r = s.add(Ramp("ramp", height=10.0, duration=10.0))
    sen = s.add(Sensor("meas", tau=0.5, unit="K"))
    s.connect(r.y, sen.u)
    return s


def test_signals_to_record_lists_sensors_and_watched_variables():
    s = _ramp_system()
    mon = SafetyMonitor({"ramp.y.y": (None, 5.0)})
    assert sensor_signals(s) == {"meas.y.y": "K"}
    names = signals_to_record(s, mon, extra=["meas.x", "meas.y.y"])
    assert names == ["meas.y.y", "ramp.y.y", "meas.x"]
    df = s.build().simulate(np.linspace(0.0, 1.0, 3), variables=names)
    assert list(df.columns) == ["time", *names]


def test_safety_monitor_stops_run_and_keeps_partial_results():
    s = _ramp_system()
    m = s.build()
    mon = SafetyMonitor({"ramp.y.y": (None, 5.0)})
    t = np.linspace(0.0, 10.0, 101)
    with pytest.raises(SolverError) as info:
        m.simulate(t, variables=signals_to_record(s, mon), monitor=mon, chunk=10)
    msg = str(info.value)
    # the ramp is exactly 5 at t = 5; the first grid value above it is 5.1 at t = 5.1
    assert "ramp.y.y = 5.1" in msg and "upper limit 5" in msg and "t = 5.1 s" in msg
    trip = mon.trip
    assert (trip.variable, trip.side, trip.limit) == ("ramp.y.y", "upper", 5.0)
    assert trip.time == pytest.approx(5.1, abs=1e-12)  # grid time, linspace rounding
    partial = info.value.partial
    assert isinstance(partial, pd.DataFrame)
    # rows up to the end of the chunk holding the violation (chunks of 10 intervals)
    assert partial["time"].iloc[-1] == pytest.approx(6.0, abs=1e-12)
    assert len(partial) == 61
    assert np.max(np.abs(partial["ramp.y.y"] - partial["time"])) < ROUNDING


def test_safety_monitor_lower_limit_nonfinite_and_missing():
    mon = SafetyMonitor({"a": (0.0, None), "b": (None, None)})
    frame = pd.DataFrame({"time": [0.0, 1.0, 2.0], "a": [1.0, -0.5, -1.0], "b": [0.0, 0.0, np.nan]})
    frame.attrs["units"] = {"a": "bar"}
    msg = mon(frame)
    assert msg == (
        "safety monitor: a = -0.5 bar below its lower limit 0 bar at t = 1 s; run stopped"
    )
    later = pd.DataFrame({"time": [3.0], "a": [1.0], "b": [np.inf]})
    assert "b = inf is not finite at t = 3 s" in mon(later)
    assert mon(pd.DataFrame({"time": [4.0], "a": [1.0], "b": [0.0]})) is None
    with pytest.raises(KeyError, match="not recorded"):
        mon(pd.DataFrame({"time": [0.0], "a": [1.0]}))
    with pytest.raises(ValueError):
        SafetyMonitor({"a": (2.0, 1.0)})


def test_smooth_schedule_ends_midpoint_and_errors():
    """y = y_low + (y_high - y_low)(3x^2 - 2x^3), x = clip((u - u_low)/(u_high - u_low)):
    flat beyond both ends, the mean of the ends half way, 5/32 of the way at x = 1/4
    (3/16 - 2/64); solved values are explicit expressions, so equal to a few ulp."""
    s = System("rig")
    u = s.add(Constant("u", k=0.0))
    sch = s.add(SmoothSchedule("sch", u_low=2.0, u_high=6.0, y_low=0.7, y_high=-0.1))
    s.connect(u.y, sch.u)
    m = s.build()
    y = {k: m.steady_state({"u.k": k})["sch.y.y"] for k in (0.0, 2.0, 3.0, 4.0, 6.0, 9.0)}
    assert y[0.0] == pytest.approx(0.7, abs=ROUNDING) and y[2.0] == pytest.approx(0.7, abs=ROUNDING)
    assert y[6.0] == pytest.approx(-0.1, abs=ROUNDING)
    assert y[9.0] == pytest.approx(-0.1, abs=ROUNDING)
    assert y[4.0] == pytest.approx(0.3, abs=ROUNDING)  # the mean of the ends
    assert y[3.0] == pytest.approx(0.7 - 0.8 * 5 / 32, abs=ROUNDING)
    with pytest.raises(ValueError, match="'bad'.*u_high"):
        SmoothSchedule("bad", u_low=1.0, u_high=1.0)


# ---------------------------------------------------------------------- measure (outside a model)
def test_measure_is_an_exact_first_order_lag_with_held_noise():
    # step at t = 0+ from 0 to 1 sampled at 1 ms: x(t) = 1 - exp(-t/tau) (RC charging); the
    # discretisation is exact for inputs linear between samples, so a ramp held after the
    # first sample is exact to rounding
    tau, dt = 0.2, 1e-3
    sen = Sensor("s", tau=tau)
    t = np.linspace(0.0, 1.0, 1001)
    u = np.minimum(t / dt, 1.0)  # ramp over the first sample, then 1
    x = sen.measure(t, u)
    # analytic response to that ramp: for t >= dt, 1 - (tau/dt)(1 - exp(-dt/tau)) exp(-(t-dt)/tau)
    exact = 1 - (tau / dt) * (1 - np.exp(-dt / tau)) * np.exp(-(t[1:] - dt) / tau)
    assert np.max(np.abs(x[1:] - exact)) < 1e-12
    # noise: held over 0.1 s with standard deviation sigma (5000 holds: sd within 5 %, about
    # 5 standard errors of a sample sd, 1 / sqrt(2 * 5000) = 1 %)
    noisy = Sensor("noise", tau=tau, sigma=2.0, sample_period=0.1, seed=7, horizon=600.0)
    t = (np.arange(10000) + 0.25) * 0.05  # sample times never on a hold boundary
    y = noisy.measure(t, np.zeros_like(t))
    assert np.all(y[::2] == y[1::2])  # two samples per hold
    assert np.std(y[::2]) == pytest.approx(2.0, rel=0.05)
    # a time that rounding puts just below a boundary (0.3 / 0.1 < 3) takes the new sample
    assert noisy.noise_index(0.3) == 3


def test_measure_equals_the_sensor_simulated_in_a_model():
    # the same Sensor component integrated by IDAS in a system (a ramp into its input) and
    # applied to the sampled input by measure(): one model of the sensor. The ramp is linear
    # between the 1 ms samples (its kinks at 0.2 s and 0.7 s are samples), where measure's lag
    # is exact, so what is left is the integrator's error (rtol 1e-8 on a unit signal; 1e-6
    # leaves a factor 100 for the steps across the kinks); noise, bias and drift are the same
    # table lookup and expressions
    s = System("measured")
    src = s.add(Ramp("src", height=1.0, duration=0.5, start_time=0.2))
    sen = s.add(Sensor("sen", tau=0.1, sigma=0.3, bias=0.05, drift=0.01, sample_period=0.05,
                       seed=4, horizon=2.0))  # fmt: skip
    s.connect(src.y, sen.u)
    t = np.linspace(0.0, 1.0, 1001)
    df = s.build().simulate(t, variables=["src.y.y", "sen.y.y"], rtol=1e-8, atol=1e-10)
    y = sen.measure(t, df["src.y.y"].to_numpy())
    assert np.max(np.abs(y - df["sen.y.y"].to_numpy())) < 1e-6
