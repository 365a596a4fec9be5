"""The periodic operating-point service on a small periodic model (a forced RC wall): nearest
points, warm starts, feedback parameters, mapped starts of an edited model, declared outputs."""

import math

import numpy as np
import pytest
from seatwin.assembly import System
from seatwin.assembly.operating_points import Feedback, OperatingPointService
from seatwin.assembly.periodic_outputs import (
    Mean,
    Minimum,
    Peak,
    WeightedMean,
    evaluate_outputs,
    parse_output,
    stage_sensitivities,
)
from seatwin.components.sensors import Sensor
from seatwin.components.signals import Sine
from seatwin.components.thermal import HeatCapacitor, PrescribedTemperature, ThermalConductor

F, AMP, C = 2.0, 10.0, 1.0  # Hz, K, J/K


def forced_rc(sensor: bool = False) -> System:
    s = System("rc")
    src = s.add(Sine("src", amplitude=AMP, f=F, offset=300.0))
    bound = s.add(PrescribedTemperature("bound"))
    g = s.add(ThermalConductor("g", G=2.0))
    c = s.add(HeatCapacitor("c", C=C, T_start=300.0))
    s.connect(src.y, bound.T)
    s.connect(bound.port, g.port_a)
    s.connect(g.port_b, c.port)
    if sensor:  # an edit: a lagged thermometer on the wall (its output feeds nothing)
        from seatwin.components.thermal import TemperatureSensor

        th = s.add(TemperatureSensor("th"))
        s.connect(c.port, th.port)
        lag = s.add(Sensor("lag", tau=0.05, unit="K"))
        s.connect(th.T, lag.u)
    return s


def amplitude(G: float) -> float:
    """Amplitude of the periodic response of C dT/dt = G (T_b - T) [K]."""
    return AMP / math.sqrt(1 + (2 * math.pi * F * C / G) ** 2)


@pytest.fixture(scope="module")
def model():
    return forced_rc().build()


def test_warm_starts_from_the_nearest_point_by_chord_steps(model):
    service = OperatingPointService(model, 1 / F, 40)
    a = service.solve({"g.G": 2.0})
    service.solve({"g.G": 4.0})
    assert a.solution.lu_exact and a.meta == {}
    # distance: the relative change |a - b| / (|a| + |b|); 2.1 is nearer 2.0 than 4.0
    near = service.nearest({"g.G": 2.1})
    assert near is a
    warm = service.solve({"g.G": 2.1})
    assert not warm.solution.lu_exact  # tangent predictor and chord steps with a's factors
    # the answer is the analytic one to the collocation error of 40 intervals of order 3
    # (about 1e-3 K of a 3 K amplitude; measured below 2e-3 relative)
    peak = evaluate_outputs(warm.solution, {"p": Peak("c.T")})["p"]
    assert peak - 300.0 == pytest.approx(amplitude(2.1), rel=5e-3)
    # a change scale makes a small absolute change small
    service.change_scale["g.G"] = 100.0
    dist = service.distance_to({"g.G": 2.1}, ())
    assert dist(a) == pytest.approx(0.1 / 100.0)


def test_feedback_parameter_reaches_its_fixed_point(model):
    # the source's offset set from the solved cycle: offset = 300 + 0.01 (peak - 300), a
    # contraction (factor 0.01): at the fixed point offset - 300 = 0.01 A / 0.99 with A the
    # response amplitude, and the offset settles to the tolerance 1e-9 K
    def measure(sol):
        return 300.0 + 0.01 * (Peak("c.T").reduce(sol, {"c.T": sol.columns(["c.T"])[0]}) - 300.0)

    service = OperatingPointService(model, 1 / F, 40, feedback=[Feedback("src.offset", measure,
                                                                         1e-9)])  # fmt: skip
    pt = service.solve({"g.G": 2.0}, max_feedback_iterations=10)
    offset = pt.params["src.offset"]
    peak = evaluate_outputs(pt.solution, {"p": Peak("c.T")})["p"]
    assert offset - 300.0 == pytest.approx(0.01 * (peak - offset) / 0.99, abs=1e-8)
    assert pt.feedback_iterations >= 2
    # given in params, a feedback parameter is held
    held = service.solve({"g.G": 2.0, "src.offset": 310.0})
    assert held.params["src.offset"] == 310.0


def test_an_edited_model_starts_from_its_parents_point_by_variable_names(model):
    # the edited model has the parent's variables plus a thermometer and a lag state: a start
    # from the parent's cycle (mapped by name) is the solution but for the new lag state, so
    # Newton needs few steps; the lag passes the cycle mean unchanged (tau x' = u - x over a
    # period: mean x = mean u), the wall's mean being the source's 300 K
    parent = OperatingPointService(model, 1 / F, 40)
    parent.solve({"g.G": 2.0})
    edited = OperatingPointService(forced_rc(sensor=True).build(), 1 / F, 40, parent=parent)
    guess = edited.nearest({"g.G": 2.0})
    assert guess.meta["mapped_from"] == "rc"
    shared, total = map(int, guess.meta["shared_variables"].split("/"))
    assert 0 < shared < total
    pt = edited.solve({"g.G": 2.0})
    assert pt.meta["mapped_from"] == "rc" and pt.iterations <= 3
    means = evaluate_outputs(pt.solution, {"lag": Mean("lag.y.y"), "wall": Mean("c.T")})
    assert means["lag"] == pytest.approx(300.0, rel=1e-9)
    assert means["wall"] == pytest.approx(300.0, rel=1e-9)


def test_declared_reductions_and_their_sensitivities(model):
    service = OperatingPointService(model, 1 / F, 80)
    pt = service.solve({"g.G": 2.0}, chord=False)
    sol = pt.solution
    out = evaluate_outputs(
        sol,
        {
            "mean": parse_output("mean(c.T)"),
            "peak": parse_output("peak(c.T)"),
            "min": parse_output("min(c.T)"),
            "heat_in": WeightedMean("c.T", "g.Q_flow"),  # T weighted by the heat flowing in
            "kelvin_scaled": Mean("c.T", scale=1e-3),
        },
    )
    # the response is a sine about 300 K: peak and trough symmetric to the grid error of 80
    # intervals (order 3: about 1e-4 of the amplitude), the mean the offset (quadrature of a
    # sine over whole periods: exact to round-off)
    a = amplitude(2.0)
    assert out["mean"] == pytest.approx(300.0, abs=1e-9)
    assert out["peak"] - 300.0 == pytest.approx(a, rel=1e-3)
    assert 300.0 - out["min"] == pytest.approx(a, rel=1e-3)
    assert out["kelvin_scaled"] == pytest.approx(0.3, rel=1e-12)
    # heat flows in while the wall warms, Q = C dT/dt > 0: the heat-weighted temperature is
    # int T dT / int dT over the rise = (T_max + T_min) / 2 (to the grid error, 1e-3 of A)
    assert out["heat_in"] == pytest.approx((out["peak"] + out["min"]) / 2, abs=1e-3 * a)
    with pytest.raises(ValueError, match="unknown reduction"):
        parse_output("median(c.T)")
    # d peak / d G by the stage sensitivities and the vertex weights against the analytic
    # d A / d G = A (w C / G)^2 / (G (1 + (w C / G)^2)); 1e-3: the grid error of the peak
    dy = stage_sensitivities(sol, ["c.T"], ["g.G"])[0, :, 0]
    from seatwin.assembly.periodic_outputs import peak_of_samples

    _, at, w = peak_of_samples(sol.t, sol.columns(["c.T"])[0], sol.period)
    r = (2 * math.pi * F * C / 2.0) ** 2
    assert sum(wj * dy[i] for i, wj in zip(at, w, strict=True)) == pytest.approx(
        a * r / (2.0 * (1 + r)), rel=1e-3
    )
    assert isinstance(parse_output("c.T"), Mean) and isinstance(parse_output("min(c.T)"), Minimum)
    assert np.isfinite(out["heat_in"])


def pulsed_air_line():
    """The charge-air line (models/air_line.py) fed at a supply pressure pulsing at F:
    2.0 +- 0.2 bar, so that its cycle is periodic."""
    from seatwin.components.fluid import Ambient
    from seatwin.models.air_line import build_air_line

    s = build_air_line()
    gas = s["supply"].medium
    s.replace("supply", Ambient("supply", gas, T=420.0, use_p_in=True), carry_parameters=False)
    pulse = s.add(Sine("pulse", amplitude=0.2e5, f=F, offset=2.0e5))
    s.connect(pulse.y, s["supply"].p_in)
    return s


def test_unknowns_an_insertion_adds_are_completed_from_the_parents_cycle():
    # a pressure loss of zero strength (dp_nominal = 0) inserted between the cooler and the
    # receiver, as discovery inserts its hypotheses: the loss element's inflow temperatures
    # and the re-formed connection's unknowns are not variables of the parent by any name.
    # Completed by least squares on the algebraic equations with the parent's cycle held, the
    # start is the edited model's solution (the insertion changes nothing at zero strength)
    from seatwin.components.fluid import QuadraticLoss

    parent = OperatingPointService(pulsed_air_line().build(), 1 / F, 40)
    parent.solve({})
    s = pulsed_air_line()
    loss = QuadraticLoss("extra", s["cooler"].medium, dp_nominal=0.0, m_flow_nominal=0.25)
    s.insert(loss, between=(s["cooler"].port_b, s["receiver"].port_1))
    edited = OperatingPointService(s.build(), 1 / F, 40, parent=parent)
    guess = edited.nearest({})
    assert guess.meta["completed_unknowns"] >= 2  # at least the loss element's T_a and T_b
    # the parent's own collocation residual is of order 1e-6 (Newton's tolerance on rows
    # of order 1e5 W and Pa): the completed rows are as consistent
    assert guess.meta["completion_residual"] < 1e-3
    pt = edited.solve({})
    # measured: 0 Newton iterations (the start is converged); 3 from uncompleted guesses
    assert pt.iterations <= 1
    free = [i for i, n in enumerate(edited.model.z_names) if n.startswith("extra.")]
    assert free  # the inserted element's own unknowns were among the completed ones
    # temperatures in K: equal to the solver's tolerance
    np.testing.assert_allclose(guess.solution.Z[:, free], pt.solution.Z[:, free], atol=1e-6)


def test_first_point_of_a_broken_symmetry_starts_from_the_full_cycle(monkeypatch):
    """One copy's parameter changed breaks the symmetry of three branches on a shared node: the
    service starts that point from the symmetric solution with every branch solved for (an
    exact solution of the full equations at the old parameters), factorised once, by a tangent
    predictor and chord steps with that factorisation (the point keeps it: not its own), and,
    converged fully (``chord=False``), reaches the direct solve's answer to the Newton tolerance
    (1e-8 K of 300 K; measured 6e-14)."""
    import importlib.util
    from pathlib import Path

    import seatwin.assembly.periodic as periodic
    from seatwin.assembly.periodic import Symmetry, periodic_steady_state

    # the three-branch model of test_periodic.py (tests are not a package)
    spec = importlib.util.spec_from_file_location(
        "_periodic_models", Path(__file__).with_name("test_periodic.py")
    )
    models = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(models)
    period, n = 1 / models.F, 48
    model = models.symmetric_system([0.0, -2 * math.pi / 3, -4 * math.pi / 3]).build()
    sym = [Symmetry("b1", {"b2": period / 3, "b3": 2 * period / 3}, ("src.phase",))]
    names = ["b1.mass.T", "b2.mass.T", "b3.mass.T", "node.T"]
    direct = periodic_steady_state(model, period, n, stages=2, params={"b3.mass.C": 1.2})
    factorisations = []
    real_lu = periodic.sparse_lu
    for chord in (True, False):
        service = OperatingPointService(model, period, n, symmetry=sym)
        assert service.solve({}).solution.solver.copy_prefixes  # copies not solved for
        factorisations.clear()
        monkeypatch.setattr(
            periodic, "sparse_lu", lambda *a, **k: factorisations.append(1) or real_lu(*a, **k)
        )
        broken = service.solve({"b3.mass.C": 1.2}, chord=chord)
        monkeypatch.setattr(periodic, "sparse_lu", real_lu)
        assert not broken.solution.solver.copy_prefixes and not broken.solution.lu_exact
        if chord:
            assert len(factorisations) == 1  # the full cycle's, then chord steps only
        else:
            np.testing.assert_allclose(
                broken.solution.values(names)[names].to_numpy(),
                direct.values(names)[names].to_numpy(),
                atol=1e-8,
            )
