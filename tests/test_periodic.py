"""Periodic steady states by Radau collocation: analytic forced RC, convergence order, symmetry,
warm starts and sensitivities."""

import math
from dataclasses import replace

import casadi as ca
import numpy as np
import pytest
from seatwin.assembly import System
from seatwin.assembly.periodic import Symmetry, periodic_steady_state
from seatwin.components.base import Component
from seatwin.components.signals import Sine
from seatwin.components.thermal import (
    FixedTemperature,
    HeatCapacitor,
    PrescribedHeatFlow,
    PrescribedTemperature,
    ThermalConductor,
)

F, AMP, G, C = 2.0, 10.0, 2.0, 1.0  # Hz, K, W/K, J/K


def forced_rc():
    s = System("rc")
    src = s.add(Sine("src", amplitude=AMP, f=F, offset=300.0))
    pt = s.add(PrescribedTemperature("bound"))
    g = s.add(ThermalConductor("g", G=G))
    c = s.add(HeatCapacitor("c", C=C, T_start=300.0))
    s.connect(src.y, pt.T)
    s.connect(pt.port, g.port_a)
    s.connect(g.port_b, c.port)
    return s


def exact(t, g=G):
    """Periodic response of C dT/dt = G (T_b - T): amplitude / sqrt(1 + (w tau)^2), lag atan."""
    tau, w = C / g, 2 * math.pi * F
    return 300 + AMP / math.sqrt(1 + (w * tau) ** 2) * np.sin(w * t - math.atan(w * tau))


def end_error(model, n, stages=2):
    sol = periodic_steady_state(model, 1 / F, n, stages=stages)
    ends = sol.t[stages - 1 :: stages]
    vals = sol.values(["c.T"])["c.T"].to_numpy()[stages - 1 :: stages]
    return np.max(np.abs(vals - exact(ends)))


def test_forced_rc_matches_analytic_and_converges_at_order_2s_minus_1():
    model = forced_rc().build()
    for stages, order in ((1, 1), (2, 3), (3, 5)):
        e1, e2 = end_error(model, 20, stages), end_error(model, 40, stages)
        observed = math.log2(e1 / e2)
        # Radau IIA has order 2s-1 at the interval ends; 0.3 margin for the pre-asymptotic range
        assert observed == pytest.approx(order, abs=0.3), (stages, e1, e2)
    assert end_error(model, 80, 3) < 1e-7  # order 5 at h = 1/160 s: error ~1e-9 K


def test_cycle_mean_of_the_forced_rc_is_its_offset_and_columns_match_values():
    """The periodic response oscillates about the source's offset (300 K): by the collocation
    equations the quadrature mean of T is that of the source (the mean of C dT/dt is zero), and
    the quadrature of a sine over whole periods on equal intervals is exact to round-off, so
    1e-9 K is the Newton tolerance's margin. The pandas-free ``columns``/``means`` return
    exactly what ``values``/``mean`` do, also for a variable that is not a state (the
    conductor's heat flow, mean 0 W)."""
    model = forced_rc().build()
    sol = periodic_steady_state(model, 1 / F, 40, stages=2)
    names = ["c.T", "g.Q_flow"]
    means = sol.means(names)
    assert means["c.T"] == pytest.approx(300.0, abs=1e-9)
    # C dT/dt = Q: the quadrature integrates the collocation derivative exactly, so the mean heat
    # flow is C (T(end) - T(start)) / period = 0 to the Newton tolerance (1e-8 W of O(10 W) terms)
    assert means["g.Q_flow"] == pytest.approx(0.0, abs=1e-8)
    assert sol.mean(names).to_dict() == means
    frame = sol.values(names)
    for name, column in zip(names, sol.columns(names), strict=True):
        assert np.array_equal(frame[name].to_numpy(), column)


def test_warm_start_predictor_and_sensitivity():
    model = forced_rc().build()
    sol = periodic_steady_state(model, 1 / F, 40, stages=3)
    # exact sensitivity of the stage values to G against central differences (O(h^2) ~ 1e-9)
    dW = sol.sensitivity(["g.G"])[:, 0]
    h = 1e-5
    up = periodic_steady_state(model, 1 / F, 40, stages=3, params={"g.G": G + h}, guess=sol)
    dn = periodic_steady_state(model, 1 / F, 40, stages=3, params={"g.G": G - h}, guess=sol)
    np.testing.assert_allclose(dW, (up.W - dn.W) / (2 * h), rtol=1e-5, atol=1e-8)
    # the tangent predictor makes a linear problem converge without any Newton correction
    assert up.iterations == 0


def test_cached_tangents_predict_as_the_directional_derivative_and_alone_bit_for_bit():
    """cache_tangents keeps dW/dp per parameter: the predictor from them equals the one from a
    directional derivative and a back substitution (the same linear algebra in another order:
    rounding, 1e-12 of the step), each column is the same bits whatever else was cached (a
    resumed study must predict as an uninterrupted one), and a copy of the solution or a new
    factorisation does not carry stale tangents."""
    model = forced_rc().build()
    sol = periodic_steady_state(model, 1 / F, 40, stages=3)
    p_new = model.parameter_vector({"g.G": G * 1.01, "c.C": C * 0.99})
    solver = sol.solver
    direct = solver.predict(sol, p_new)
    sol.cache_tangents(["g.G", "c.C"])
    cached = solver.predict(sol, p_new)
    step = np.max(np.abs(direct - sol.W))
    assert step > 1e-3  # a real step (1 % in G and C moves the stage temperatures ~0.01 K)
    np.testing.assert_allclose(cached, direct, rtol=0, atol=1e-12 * max(step, 1.0) * 1e3)
    alone = periodic_steady_state(model, 1 / F, 40, stages=3)
    alone.cache_tangents(["c.C"])
    i = model.parameter_index["c.C"]
    assert np.array_equal(alone._tangents["cols"][i], sol._tangents["cols"][i])
    # a parameter outside the cached ones: the directional path, same answer
    p_other = model.parameter_vector({"g.G": G * 1.01, "src.amplitude": AMP * 1.01})
    before = solver.predict(replace(sol), p_other)
    assert np.allclose(solver.predict(sol, p_other), before, rtol=0, atol=1e-12)
    # copies start without tangents, and a new factorisation invalidates them
    assert replace(sol)._tangents is None
    sol.lu_exact = False  # as a chord solution: factorise() makes its own factorisation
    sol.factorise()
    assert solver._cached_tangents(sol) is None


class Branch(System):
    """A heat capacity driven by a sine heat flow, coupled to a shared node."""

    def __init__(self, name, phase):
        super().__init__(name)
        src = self.add(Sine("src", amplitude=50.0, f=F, phase=phase))
        q = self.add(PrescribedHeatFlow("heater"))
        c = self.add(HeatCapacitor("mass", C=C, T_start=300.0))
        g = self.add(ThermalConductor("link", G=G))
        self.connect(src.y, q.Q_flow)
        self.connect(q.port, c.port)
        self.connect(c.port, g.port_a)
        self.expose("port", g.port_b)


def symmetric_system(phases):
    s = System("branches")
    node = s.add(HeatCapacitor("node", C=2.0, T_start=300.0))
    amb = s.add(FixedTemperature("ambient", T=300.0))
    loss = s.add(ThermalConductor("loss", G=1.0))
    s.connect(node.port, loss.port_a)
    s.connect(loss.port_b, amb.port)
    for k, ph in enumerate(phases):
        b = s.add(Branch(f"b{k + 1}", ph))
        s.connect(b["port"], node.port)
    return s


def test_symmetric_copies_solved_once_give_the_same_answer():
    period, n = 1 / F, 48
    phases = [0.0, -2 * math.pi / 3, -4 * math.pi / 3]  # copy k lags by k/3 of a period
    model = symmetric_system(phases).build()
    sym = [Symmetry("b1", {"b2": period / 3, "b3": 2 * period / 3}, ("src.phase",))]
    full = periodic_steady_state(model, period, n, stages=2)
    reduced = periodic_steady_state(model, period, n, stages=2, symmetry=sym)
    assert reduced.W.size < full.W.size  # only one branch is solved for
    names = ["b1.mass.T", "b2.mass.T", "b3.mass.T", "node.T"]
    # same discrete equations: agreement to the Newton tolerance
    np.testing.assert_allclose(
        reduced.values(names)[names].to_numpy(), full.values(names)[names].to_numpy(), atol=1e-8
    )
    # a copy whose parameters differ breaks the symmetry of the shared node: all are solved
    changed = periodic_steady_state(
        model, period, n, stages=2, symmetry=sym, params={"b3.mass.C": 2.0}
    )
    assert changed.W.size == full.W.size
    direct = periodic_steady_state(model, period, n, stages=2, params={"b3.mass.C": 2.0})
    np.testing.assert_allclose(
        changed.values(names)[names].to_numpy(),
        direct.values(names)[names].to_numpy(),
        atol=1e-8,
    )


def test_shared_period_solves_the_rest_over_one_nth_and_gives_the_same_answer():
    """Three branches lagging by thirds of the period drive one node: with ``shared_period`` the
    node's temperature is an unknown over the first third only (it repeats every T/3 in the
    symmetric solution), and the answer is the full solve's to the Newton tolerance; its exact
    sensitivity agrees with central differences, and a warm start with the tangent predictor
    reaches the cold solve's answer."""
    period, n = 1 / F, 48
    model = symmetric_system([0.0, -2 * math.pi / 3, -4 * math.pi / 3]).build()
    copies = {"b2": period / 3, "b3": 2 * period / 3}
    full = periodic_steady_state(model, period, n, stages=2)
    sym = [Symmetry("b1", copies, ("src.phase",))]
    copies_only = periodic_steady_state(model, period, n, stages=2, symmetry=sym)
    sym = [Symmetry("b1", copies, ("src.phase",), shared_period=True)]
    reduced = periodic_steady_state(model, period, n, stages=2, symmetry=sym)
    # the node is one unknown per stage point: 2 n of them, now 2 n / 3
    points = 2 * n
    assert copies_only.W.size - reduced.W.size == points - points // 3
    names = ["b1.mass.T", "b2.mass.T", "b3.mass.T", "node.T"]
    np.testing.assert_allclose(
        reduced.values(names)[names].to_numpy(), full.values(names)[names].to_numpy(), atol=1e-8
    )
    node = reduced.values(["node.T"])["node.T"].to_numpy()
    np.testing.assert_array_equal(node, np.roll(node, points // 3))  # by construction
    # exact dW/dG of the shared conductor (keeps the symmetry) against central differences
    dW = reduced.sensitivity(["loss.G"])[:, 0]
    step = 1e-4  # of G = 1 W/K: truncation ~1e-8, rounding ~1e-9 / 1e-4 relative
    hi, lo = (
        periodic_steady_state(model, period, n, stages=2, symmetry=sym, params={"loss.G": g})
        for g in (1.0 + step, 1.0 - step)
    )
    np.testing.assert_allclose(dW, (hi.W - lo.W) / (2 * step), rtol=1e-5, atol=1e-6)
    # warm start with a tangent predictor: the cold solve's answer at the new parameter
    params = {"loss.G": 1.5}
    warm = periodic_steady_state(
        model, period, n, stages=2, symmetry=sym, guess=reduced, params=params
    )
    cold = periodic_steady_state(model, period, n, stages=2, params=params)
    np.testing.assert_allclose(
        warm.values(names)[names].to_numpy(), cold.values(names)[names].to_numpy(), atol=1e-6
    )


def test_shared_period_needs_evenly_spaced_copies():
    period = 1 / F
    model = symmetric_system([0.0, -2 * math.pi / 3, -2 * math.pi / 3 * 1.5]).build()
    sym = [Symmetry("b1", {"b2": period / 3, "b3": period / 2}, ("src.phase",), shared_period=True)]
    with pytest.raises(ValueError, match=r"shared_period: the 2 copies must be shifted by k T/3"):
        periodic_steady_state(model, period, 48, symmetry=sym)
    # a state outside the group that grows per period (an angle) cannot repeat every T/n
    model = symmetric_system([0.0, -2 * math.pi / 3, -4 * math.pi / 3]).build()
    sym = [Symmetry("b1", {"b2": period / 3, "b3": 2 * period / 3}, ("src.phase",), True)]
    with pytest.raises(ValueError, match=r"node.T outside the group grows by a shift"):
        periodic_steady_state(model, period, 48, symmetry=sym, shift={"node.T": 1.0})


def test_shift_symmetry_interval_mismatch_is_an_error():
    model = symmetric_system([0.0, -math.pi]).build()
    with pytest.raises(ValueError, match="not a multiple of the interval"):
        periodic_steady_state(
            model, 1 / F, 7, symmetry=[Symmetry("b1", {"b2": 0.5 / F}, ("src.phase",))]
        )


def test_sparse_lu_falls_back_to_partial_pivoting_on_a_tiny_diagonal():
    import scipy.sparse as sp
    from seatwin.assembly.periodic import sparse_lu

    # diagonal pivots: 1e-16 pivots make the factors grow by 1e16 and the solve useless
    # (residual 1e16 times the right-hand side); the check on J x = J 1 sees it and partial
    # pivoting solves it
    J = sp.csc_matrix(np.array([[1e-16, 1.0, 1.0], [1.0, 1e-16, 1.0], [1.0, 1.0, 1e-16]]))
    b = np.array([1.0, 2.0, 3.0])
    import scipy.sparse.linalg as spla

    naive = spla.splu(J, diag_pivot_thresh=0.0).solve(b)
    assert not np.allclose(J @ naive, b, rtol=1e-6)  # the failure the check must catch
    x = sparse_lu(J).solve(b)
    np.testing.assert_allclose(J @ x, b, rtol=1e-12)
    # a well-conditioned matrix keeps the diagonal pivots (same answer, no fallback needed)
    A = sp.csc_matrix(np.array([[4.0, 1.0], [1.0, 3.0]]))
    np.testing.assert_allclose(sparse_lu(A).solve(np.array([1.0, 2.0])), [1 / 11, 7 / 11])


def test_resample_onto_another_grid_continues_shifted_states():
    from types import SimpleNamespace

    from seatwin.assembly.periodic import resample_periodic

    T, n = 0.5, 16
    t = (np.arange(n) + 1) * T / n  # stage-end times in (0, T], as Radau's last node
    w = 2 * math.pi / T
    X = np.column_stack([np.sin(w * t), 3.0 * t])  # a periodic state and a growing angle
    Z = np.cos(w * t)[:, None]
    sol = SimpleNamespace(period=T, t=t, X=X, Z=Z, model=SimpleNamespace(x_names=["s", "theta"]))
    t_new = np.linspace(0.0, T, 41)[:-1] + 0.003  # from before the first sample to past the last
    Xn, Zn = resample_periodic(sol, t_new, {"theta": 3.0 * T})
    # the angle grows by its shift per period: continued linearly it is exact everywhere
    np.testing.assert_allclose(Xn[:, 1], 3.0 * t_new, atol=1e-12)
    # linear interpolation of a sine: error <= h^2/8 max|f''| = (T/n)^2/8 w^2
    bound = (T / n) ** 2 / 8 * w**2
    assert np.max(np.abs(Xn[:, 0] - np.sin(w * t_new))) <= bound
    assert np.max(np.abs(Zn[:, 0] - np.cos(w * t_new))) <= bound


def test_warm_start_from_a_coarser_grid():
    model = forced_rc().build()
    coarse = periodic_steady_state(model, 1 / F, 20, stages=2)
    fine = periodic_steady_state(model, 1 / F, 40, stages=2, guess=coarse)
    direct = periodic_steady_state(model, 1 / F, 40, stages=2)
    # the resampled guess converges to the same 40-interval solution (Newton tolerance 1e-9)
    np.testing.assert_allclose(fine.X, direct.X, rtol=0, atol=1e-7)
    # a linear model: one Newton step from any guess
    assert fine.iterations <= 1


class _CoggingRotor(Component):
    """An autonomous rotating orbit: a rotor with a cogging torque, held at its set speed by a
    PI governor (the engine's crank and governor in miniature)::

        d theta/dt = omega,   J d omega/dt = u - b omega - a sin(theta)
        dI/dt = omega_set - omega,   u = kp (omega_set - omega) + ki I

    theta [rad] grows by 2 pi per period 2 pi / omega_set; any time shift of the periodic orbit
    is another one (the phase is free)."""

    def __init__(self, name, omega_set=2 * math.pi * F):
        super().__init__(name)
        th = self.state("theta", 0.0, "rad", "rotor angle")
        w = self.state("omega", omega_set, "rad/s", "rotor speed")
        integ = self.state("I", 1.0, "rad", "governor integral of the speed error")
        J, b, a = 0.01, 0.002, 0.05  # kg m2, N m s/rad, N m
        kp, ki = 0.2, 1.0  # N m s/rad, N m/rad
        u = kp * (omega_set - w) + ki * integ
        self.equation(self.der(th), w, "d theta/dt = omega")
        self.equation(J * self.der(w), u - b * w - a * ca.sin(th), "rotor torque balance")
        self.equation(self.der(integ), omega_set - w, "governor integral")


def test_newton_pins_an_autonomous_orbit_on_the_grid_phase_whatever_the_guess():
    """Where the stage points fall on an autonomous orbit moves its discrete solution by the
    collocation error; a Newton solve pins the angle at a whole multiple of its increment per
    interval, so guesses of different phases give one discrete solution."""
    from dataclasses import replace

    s = System("rotor")
    s.add(_CoggingRotor("rotor"))
    model = s.build()
    period, n = 1 / F, 24
    step = 2 * math.pi / n  # the angle's increment per interval [rad]
    kw = dict(shift={"rotor.theta": 2 * math.pi}, pin_phase=True, chord=False)
    a = periodic_steady_state(model, period, n, guess="simulate", **kw)
    j = model.x_names.index("rotor.theta")
    # on the grid: a whole number of increments (to rounding)
    k = a.pin_values[0] / step
    assert abs(k - round(k)) < 1e-9
    for frac in (0.3, -0.45):  # guesses 0.3 and 0.45 of an interval off the grid's phase
        X = a.X.copy()
        X[:, j] += frac * step
        guess = replace(a, W=a._solver.guess_from_trajectory(X, a.Z))
        b = periodic_steady_state(model, period, n, guess=guess, **kw)
        assert b.pin_values[0] == pytest.approx(a.pin_values[0], abs=1e-12)
        # the same discrete solution: every value to the Newton tolerance (1e-9 scaled)
        np.testing.assert_allclose(b.X, a.X, rtol=1e-8, atol=1e-8)
