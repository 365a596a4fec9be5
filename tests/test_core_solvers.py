"""Core solvers: steady state, sensitivities (against analytic values and finite differences),
linearisation, parameters without rebuild, editing a system before assembly."""

import numpy as np
import pytest
from seatwin.assembly import System, simulate_sensitivity
from seatwin.components.signals import Constant, FirstOrder
from seatwin.components.thermal import (
    FixedHeatFlow,
    FixedTemperature,
    HeatCapacitor,
    ThermalConductor,
)
from seatwin.models.examples import build_two_masses

G1, G2, T1, T2, Q = 3.0, 5.0, 350.0, 290.0, 40.0


def node_system():
    """A capacity between two fixed temperatures, with a heat input.

    Steady state: T = (G1 T1 + G2 T2 + Q) / (G1 + G2).
    """
    s = System("node")
    hot = s.add(FixedTemperature("hot", T=T1))
    cold = s.add(FixedTemperature("cold", T=T2))
    node = s.add(HeatCapacitor("node", C=100.0, T_start=300.0))
    g1 = s.add(ThermalConductor("g1", G=G1))
    g2 = s.add(ThermalConductor("g2", G=G2))
    q = s.add(FixedHeatFlow("heater", Q_flow=Q))
    s.connect(hot.port, g1.port_a)
    s.connect(g1.port_b, node.port)
    s.connect(node.port, g2.port_a)
    s.connect(g2.port_b, cold.port)
    s.connect(q.port, node.port)
    return s


def analytic_T(g1=G1, g2=G2, q=Q):
    return (g1 * T1 + g2 * T2 + q) / (g1 + g2)


def test_steady_state_matches_analytic():
    model = node_system().build()
    op = model.steady_state()
    # Newton converges to 1e-10 absolute on the residuals: 1e-9 K is a safe bound
    assert op["node.T"] == pytest.approx(analytic_T(), abs=1e-9)
    # new parameter values, same compiled model, warm start
    op2 = model.steady_state(params={"g1.G": 6.0}, guess=op)
    assert op2["node.T"] == pytest.approx(analytic_T(g1=6.0), abs=1e-9)


def test_steady_state_sensitivity_exact():
    model = node_system().build()
    op = model.steady_state()
    sens = op.sensitivity(["node.T", "g1.Q_flow"], ["g1.G", "heater.Q_flow"])
    T = analytic_T()
    # analytic: dT/dG1 = (T1 - T)/(G1 + G2), dT/dQ = 1/(G1 + G2)
    assert sens.loc["node.T", "g1.G"] == pytest.approx((T1 - T) / (G1 + G2), rel=1e-10)
    assert sens.loc["node.T", "heater.Q_flow"] == pytest.approx(1 / (G1 + G2), rel=1e-10)
    # against central finite differences, step 1e-4: truncation error O(h^2) ~ 1e-8 relative
    h = 1e-4
    for name, base in (("g1.G", G1), ("heater.Q_flow", Q)):
        up = model.steady_state(params={name: base + h}, guess=op).values(["node.T", "g1.Q_flow"])
        dn = model.steady_state(params={name: base - h}, guess=op).values(["node.T", "g1.Q_flow"])
        fd = (up - dn) / (2 * h)
        np.testing.assert_allclose(sens[name].to_numpy(), fd.to_numpy(), rtol=1e-5)


def test_trajectory_sensitivity_against_analytic_and_fd():
    model = build_two_masses().build()
    t = np.linspace(0.0, 1.0, 11)
    vals, jac = simulate_sensitivity(model, t, ["mass1.T"], ["conduction.G", "mass1.C"])
    # analytic for equal capacities: T1 = Tm + 50 exp(-2 G t / C); dT1/dG = -100 t/C exp(.)
    G, C = 10.0, 15.0
    expected = -50.0 * 2 * t / C * np.exp(-2 * G * t / C)
    np.testing.assert_allclose(jac[:, 0, 0], expected, rtol=1e-6, atol=1e-9)
    # central finite differences on mass1.C (step 1e-3 J/K; O(h^2) truncation ~1e-8)
    h = 1e-3
    up = model.simulate(t, params={"mass1.C": C + h}, variables=["mass1.T"], rtol=1e-12, atol=1e-12)
    dn = model.simulate(t, params={"mass1.C": C - h}, variables=["mass1.T"], rtol=1e-12, atol=1e-12)
    fd = (up["mass1.T"].to_numpy() - dn["mass1.T"].to_numpy()) / (2 * h)
    np.testing.assert_allclose(jac[1:, 0, 1], fd[1:], rtol=1e-5)
    # local error control at rtol 1e-10 accumulates over the steps: 1e-8 bounds the global error
    np.testing.assert_allclose(vals[:, 0], 323.15 + 50 * np.exp(-2 * G * t / C), rtol=1e-8)


def test_linearize_two_masses():
    model = build_two_masses().build()
    op = model.initialize()
    lin = model.linearize(op, ["Tsensor1.T.y"])
    A = lin["A"].loc[["mass1.T", "mass2.T"], ["mass1.T", "mass2.T"]].to_numpy()
    k = 10.0 / 15.0  # G / C [1/s]
    np.testing.assert_allclose(A, [[-k, k], [k, -k]], rtol=1e-12)
    assert lin["C"].loc["Tsensor1.T.y", "mass1.T"] == pytest.approx(1.0)


def test_first_order_lag_step():
    """RC / first-order lag: y = k (1 - exp(-t/T)); rtol 1e-10 gives 1e-8 agreement."""
    s = System("lag")
    c = s.add(Constant("one", k=1.0))
    lag = s.add(FirstOrder("lag", k=2.0, T=0.5))
    s.connect(c.y, lag.u)
    model = s.build()
    t = np.linspace(0, 3, 31)
    df = model.simulate(t, variables=["lag.y.y"], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(df["lag.y.y"], 2.0 * (1 - np.exp(-t / 0.5)), atol=1e-8)


def test_replace_insert_remove():
    s = node_system()
    # replace the heater by a stronger one, keeping the replacement's own Q_flow: connections kept
    s.replace("heater", FixedHeatFlow("other", Q_flow=80.0), carry_parameters=False)
    assert s.build().steady_state()["node.T"] == pytest.approx(analytic_T(q=80.0), abs=1e-9)
    # by default the replaced heater's Q_flow (a parameter both share) is carried over
    s1 = node_system()
    s1.replace("heater", FixedHeatFlow("other", Q_flow=80.0))
    assert s1.build().steady_state()["node.T"] == pytest.approx(analytic_T(q=Q), abs=1e-9)
    # insert a conductor (a heat loss path) into the node -- g2 connection
    s2 = node_system()
    s2.insert(
        ThermalConductor("extra", G=G2),
        between=(s2["node"].port, s2["g2"].port_a),
    )
    # two conductances G2 in series: effective G2/2
    op = s2.build().steady_state()
    assert op["node.T"] == pytest.approx((G1 * T1 + G2 / 2 * T2 + Q) / (G1 + G2 / 2), abs=1e-9)
    # remove the heater: its port connection disappears, the rest still solves
    s3 = node_system()
    s3.remove("heater")
    assert s3.build().steady_state()["node.T"] == pytest.approx(analytic_T(q=0.0), abs=1e-9)


def test_read_back_any_variable_and_aliases():
    model = node_system().build()
    op = model.steady_state()
    # connector variables eliminated as aliases are still readable by their dotted name
    for name in ("g1.port_b.T", "g2.port_a.T", "node.port.T"):
        assert op[name] == pytest.approx(op["node.T"], abs=1e-12)
    assert op["g1.port_b.Q_flow"] == pytest.approx(-op["g1.Q_flow"], abs=1e-12)
    assert model.structure.n_aliases > 0
    with pytest.raises(KeyError, match="did you mean"):
        model.expr("node.TT")


def test_blt_blocks_cover_all_unknowns():
    full = node_system().build(eliminate=False)
    blocks = full.structure.blocks
    unknowns = [u for b in blocks for u in b.unknowns]
    assert sorted(unknowns) == sorted(full.z_names)
    # this network is explicit: every block is a single equation, linear in its unknown
    assert max(len(b.equations) for b in blocks) == 1
    reduced = node_system().build()
    assert reduced.n_unknowns == 0  # an explicit ODE after elimination
    assert reduced.structure.n_eliminated == full.n_unknowns
    # same answer either way, and eliminated variables stay readable
    a, b = full.steady_state(), reduced.steady_state()
    for name in ("node.T", "g1.Q_flow", "g2.port_b.Q_flow"):
        assert a[name] == pytest.approx(b[name], abs=1e-9)
