"""Modelica conformance: MSL examples built from seatwin components match the MA reference results.

Criterion: the Modelica Association's relative tolerance 2e-3 on every compared column, the error
taken relative to the column's range (the half-height of the csv-compare tube).
"""

import numpy as np
import pytest
from seatwin.assembly.conformance import MSL_RELATIVE_TOLERANCE
from seatwin.models.examples import MSL_CASES, run_msl_case


@pytest.mark.parametrize("case", sorted(MSL_CASES))
def test_msl_reference(case):
    results, _ = run_msl_case(case)
    worst = max(results, key=lambda r: r.relative)
    assert worst.passed, (
        f"{case}: worst column {worst.column} at t = {worst.worst_time:g} s, error "
        f"{worst.max_error:.3g} ({worst.relative:.2e} of its range > {MSL_RELATIVE_TOLERANCE})"
    )


def test_first_needs_index_reduction():
    """The ideal gear ties two inertias: the gear constraint is differentiated twice."""
    model = MSL_CASES["Modelica.Mechanics.Rotational.Examples.First"][0]().build()
    assert model.structure.differentiated["idealGear: phi_a = ratio phi_b"] == 2
    # the invariants (gear angle and speed relations) hold along the run: linear invariants are
    # preserved by BDF up to the Newton tolerance, so 1e-8 rad is far above what is expected
    df = model.simulate(np.linspace(0, 1, 101), variables=["inertia1.phi", "inertia2.phi"])
    drift = np.max(np.abs(df["inertia1.phi"] - 10 * df["inertia2.phi"]))
    assert drift < 1e-8


def test_two_masses_analytic():
    """T1 - T2 = dT0 exp(-2 G t / C); rtol 1e-10 of the solver gives ~1e-8 K agreement."""
    model = MSL_CASES["Modelica.Thermal.HeatTransfer.Examples.TwoMasses"][0]().build()
    t = np.linspace(0, 2, 21)
    df = model.simulate(t, variables=["mass1.T", "mass2.T"], rtol=1e-10, atol=1e-10)
    expected = 100.0 * np.exp(-2 * 10.0 * t / 15.0)
    np.testing.assert_allclose(df["mass1.T"] - df["mass2.T"], expected, atol=1e-6)
    # energy conservation: C (T1 + T2) is constant
    np.testing.assert_allclose(df["mass1.T"] + df["mass2.T"], 373.15 + 273.15, rtol=1e-12)
