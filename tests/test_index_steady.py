"""Steady states, start values, names and sensitivities of index-reduced systems.

The shaft line: a governor (PI on the propeller speed) sets the torque on the engine inertia,
which drives the propeller inertia through a 5:1 ideal gear against a quadratic load
Q = k w |w|. The gear makes the DAE index 3; index reduction keeps the angle and speed of both
inertias as states, tied by invariants.
"""

import numpy as np
import pytest
from seatwin.assembly import System, simulate_sensitivity
from seatwin.components.control import PID
from seatwin.components.mechanics import (
    IdealGear,
    Inertia,
    QuadraticSpeedDependentTorque,
    SpeedSensor,
    Torque,
)
from seatwin.components.signals import Constant, Sine
from seatwin.models.examples import MSL_CASES

K, RATIO, W_REF, W_SMALL = 16.0, 5.0, 24.0, 1e-4


def shaft_line(w_start=True, ramp=False):
    s = System("shaft")
    if ramp:  # the set point rises smoothly, by 2 sin(2 pi 0.25 t) rad/s
        ref = s.add(Sine("ref", amplitude=2.0, f=0.25, offset=W_REF))
    else:
        ref = s.add(Constant("ref", k=W_REF, unit="rad/s"))
    gov = s.add(PID("governor", k=200.0, Ti=0.5, y_min=0.0, y_max=5000.0, I_start=1500.0))
    src = s.add(Torque("torque"))
    eng = s.add(Inertia("engine", J=10.0, w_start=RATIO * W_REF if w_start else 0.0))
    gear = s.add(IdealGear("gear", ratio=RATIO))
    prop = s.add(Inertia("propeller", J=50.0, w_start=W_REF if w_start else 0.0))
    load = s.add(QuadraticSpeedDependentTorque("load", k=K, w_small=W_SMALL))
    sensor = s.add(SpeedSensor("speed"))
    s.connect(ref.y, gov.u_s)
    s.connect(sensor.w, gov.u_m)
    s.connect(gov.y, src.tau)
    s.connect(src.flange, eng.flange_a)
    s.connect(eng.flange_b, gear.flange_a)
    s.connect(gear.flange_b, prop.flange_a)
    s.connect(prop.flange_b, load.flange)
    s.connect(prop.flange_b, sensor.flange)
    return s.build()


@pytest.fixture(scope="module")
def model():
    return shaft_line()


def test_steady_state_equals_the_analytic_one(model):
    """PI action: the propeller runs at the set point, the torque balances the load.

    Governor torque = k w_p^2 / ratio = 1843.2 N m. The load's regularisation w sqrt(w^2 + w_s^2)
    differs from w^2 by (w_s/w)^2 / 2 = 8.7e-12 relative, so 1e-9 relative is a real check of the
    solve (Newton converges to 1e-9 of the scaled residual and then much further in one step).
    """
    op = model.steady_state()
    assert op["propeller.w"] == pytest.approx(W_REF, rel=1e-9, abs=0)
    assert op["governor.y"] == pytest.approx(K * W_REF**2 / RATIO, rel=1e-9, abs=0)
    # the invariants hold: the engine speed state, der(engine.phi) and the gear relation agree
    for name in ("engine.w", "der(engine.phi)"):
        assert op[name] == pytest.approx(RATIO * W_REF, rel=1e-12)
    assert op["engine.phi"] == pytest.approx(RATIO * op["propeller.phi"], abs=1e-9)


def test_warm_start_from_a_transient_finds_the_same_point(model):
    """A guess that violates nothing structural must lead to the same point (it did not: 1743 N m
    with zero sensitivities when the invariants were left out)."""
    _, end = model.simulate(np.linspace(0.0, 2.0, 5), return_point=True)
    op = model.steady_state(guess=end)
    assert op["governor.y"] == pytest.approx(K * W_REF**2 / RATIO, rel=1e-9, abs=0)
    assert op["propeller.w"] == pytest.approx(W_REF, rel=1e-9, abs=0)


def test_steady_sensitivities_match_finite_differences(model):
    """Implicit-function-theorem sensitivities against central differences.

    Analytic: dQ/dk = w^2/r = 115.2, dQ/dr = -k w^2/r^2 = -368.64, dQ/dw_ref = 2 k w / r = 153.6.
    Central differences with h = 1e-4 relative have a truncation error h^2 ~ 1e-8 relative and
    round-off 1e-12/1e-4, well under the 1e-6 required.
    """
    op = model.steady_state()
    wrt = ["load.k", "gear.ratio", "ref.k"]
    outs = ["governor.y", "propeller.w", "engine.w"]
    sens = op.sensitivity(outs, wrt)
    assert sens.loc["governor.y", "load.k"] == pytest.approx(W_REF**2 / RATIO, rel=1e-6)
    assert sens.loc["governor.y", "gear.ratio"] == pytest.approx(-K * W_REF**2 / RATIO**2, rel=1e-6)
    assert sens.loc["governor.y", "ref.k"] == pytest.approx(2 * K * W_REF / RATIO, rel=1e-6)
    base = dict(zip(wrt, (K, RATIO, W_REF), strict=True))
    for name, value in base.items():
        h = 1e-4 * value
        up = model.steady_state(params={name: value + h}, guess=op).values(outs)
        dn = model.steady_state(params={name: value - h}, guess=op).values(outs)
        fd = (up - dn) / (2 * h)
        for out in outs:
            assert sens.loc[out, name] == pytest.approx(fd[out], rel=1e-6, abs=1e-9), (out, name)


def test_no_stale_duplicate_speeds_in_a_run_from_the_steady_point(model):
    """engine.w and der(engine.phi) are one speed: they agree through a set-point change.

    The relation der(phi) = w is linear, so BDF keeps it to its Newton tolerance; 1e-7 rad/s
    (1e-9 relative) is far above that and far below the 0.29 rad/s seen before.
    """
    op = model.steady_state()
    df = model.simulate(
        np.linspace(0.0, 3.0, 31),
        initial=op,
        params={"ref.k": 26.0},
        variables=["engine.w", "der(engine.phi)", "propeller.w"],
    )
    assert np.max(np.abs(df["engine.w"] - df["der(engine.phi)"])) < 1e-7
    assert np.max(np.abs(df["engine.w"] - RATIO * df["propeller.w"])) < 1e-7
    assert df["propeller.w"].iloc[-1] > W_REF + 1.0  # it moved towards the new set point


def test_start_values_are_honoured_without_fixed(model):
    """Inertia(w_start=120) with w_fixed=False: the initial speed is 120 rad/s (a guess that no
    equation overrides becomes the initial value, as core.md says), not 0."""
    op = model.initialize()
    assert op["engine.w"] == pytest.approx(RATIO * W_REF, rel=1e-12)
    assert op["propeller.w"] == pytest.approx(W_REF, rel=1e-12)
    assert op["der(engine.phi)"] == pytest.approx(RATIO * W_REF, rel=1e-12)


def test_signal_outputs_by_their_port_names(model):
    op = model.steady_state()
    assert op["governor.y"] == op["governor.y.y"]
    assert op["governor.u_m"] == pytest.approx(W_REF, rel=1e-9)  # the input port carries u
    df = model.simulate([0.0, 0.1], variables=["governor.y", "speed.w"])
    assert list(df.columns) == ["time", "governor.y", "speed.w"]
    with pytest.raises(KeyError, match="governor.yy"):
        op["governor.yy"]


def test_trajectory_sensitivities_from_a_steady_point():
    """simulate_sensitivity(initial=steady point): the run starts at the steady state of the
    perturbed parameters, then the set point rises (a smooth sine). Against central differences of
    simulate(initial=steady_state(p + s h)), s = ±1, ±2 (fourth-order stencil): with
    h = 1e-3 relative its truncation is ~1e-12, and the runs are integrated at rtol 1e-11 (at
    1e-10, the integration error divided by h gave finite differences 4e-6 of the scale off,
    while the forward sensitivities already agreed with the tighter runs)."""
    model = shaft_line(ramp=True)
    op = model.steady_state()
    t = np.linspace(0.0, 1.5, 7)
    outs = ["governor.y", "propeller.w"]
    wrt = ["load.k", "governor.k", "propeller.J"]
    values, jac = simulate_sensitivity(model, t, outs, wrt, initial=op)
    assert values[0, 1] == pytest.approx(W_REF, rel=1e-9)
    assert values[-1, 1] > W_REF + 1.0  # the run follows the set point: not a trivial steady run
    nominal = dict(zip(model.param_names, op.p, strict=True))
    for j, name in enumerate(wrt):
        h = 1e-3 * nominal[name]
        runs = {}
        for sign in (2, 1, -1, -2):
            p = {name: nominal[name] + sign * h}
            start = model.steady_state(params=p, guess=op)
            runs[sign] = model.simulate(
                t, params=p, initial=start, variables=outs, rtol=1e-11, atol=1e-13
            )[outs].to_numpy()
        fd = (-runs[2] + 8 * runs[1] - 8 * runs[-1] + runs[-2]) / (12 * h)
        scale = np.max(np.abs(fd), axis=0)
        assert np.all(scale > 0), name  # every sensitivity is nonzero somewhere on the run
        assert np.all(np.abs(jac[:, :, j] - fd) <= 1e-6 * scale), name


def test_trajectory_sensitivities_from_a_transient_point_on_first():
    """MSL First (index 3): sensitivities from a given transient state (independent of the
    parameters) against central differences of simulate(initial=that point)."""
    model = MSL_CASES["Modelica.Mechanics.Rotational.Examples.First"][0]().build()
    _, end = model.simulate(np.linspace(0.0, 0.2, 3), return_point=True)
    t = np.linspace(0.2, 0.4, 5)
    outs = ["inertia3.w", "damper.phi_rel"]
    wrt = ["spring.c", "damper.d"]
    _, jac = simulate_sensitivity(model, t, outs, wrt, initial=end, rtol=1e-11, atol=1e-13)

    def fd(name, base, h):
        runs = {
            k: model.simulate(
                t, params={name: base + k * h}, initial=end, variables=outs, rtol=1e-11, atol=1e-13
            )[outs].to_numpy()
            for k in (2, 1, -1, -2)
        }
        return (-runs[2] + 8 * runs[1] - 8 * runs[-1] + runs[-2]) / (12 * h)

    for j, name in enumerate(wrt):
        base = model.parameter_vector()[model.param_names.index(name)]
        coarse, fine = fd(name, base, 1e-2 * base), fd(name, base, 5e-3 * base)
        scale = np.max(np.abs(fine), axis=0)
        # the states are the given ones and the algebraic unknowns follow them: exactly what
        # simulate(initial=end) does. Fourth-order stencils at h = 1e-2 and 5e-3 relative,
        # rtol 1e-11; their difference bounds the error of the finer one (the stiff spring,
        # 70 rad/s, makes the truncation ~1e-6 of the scale): 1e-6 of the scale beyond it
        bound = 1e-6 * scale + np.abs(coarse - fine)
        assert np.all(np.abs(jac[:, :, j] - fine) <= bound), name
