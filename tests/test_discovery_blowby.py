"""The blow-by hypothesis of seatwin.discovery on the in-line reference engine (W8L50DF).

Blow-by is keyed to the component types: a gas chamber with a free ``leak`` FluidPort (the
cylinder) inside repeated units of one type. The fast tests edit the engine's System only (no
solve); the slow one solves the edited engine at 75 % load: the zero-strength model equals the
original, the units stay copies (one cylinder solved for all), and the secant signature the
score test uses is checked against the derivative at zero and at a finite area.
"""

from __future__ import annotations

import dataclasses
import json

import pytest
from seatwin.discovery import library, read_setup, setup_for
from seatwin.discovery.version import base_system, build_version, edited_system, version_dict
from seatwin.models.parameters import system_parameters


@pytest.fixture(scope="module")
def setup():
    return read_setup(setup_for("w8l50df"))


@pytest.fixture(scope="module")
def engine_system(setup):
    return base_system(setup)


def _blowby(system, setup):
    return [h for h in library(system, setup, setup.channel_names) if h.kind == "blow-by"]


def _unit_view(system, unit):
    """A unit's parameters (local name -> value), children's types and connections."""
    u = system[unit]
    params = {
        k: float(p.value) for k, p in system_parameters(u).items() if k != "cyl.firing_offset"
    }
    kinds = {k: type(c).__name__ for k, c in u.children.items()}
    return params, kinds, sorted(u.connections)


def test_blowby_is_one_hypothesis_over_the_eight_cylinders(setup, engine_system):
    found = _blowby(engine_system, setup)
    # one hypothesis for the whole group, not one per cylinder: the engine has 8 units
    assert len(found) == 1
    h = found[0]
    assert h.location == "unit*.cyl"
    assert h.components == tuple(f"unit{k}.cyl" for k in range(1, 9))
    assert h.strength == "unit*.disc_blowby_cyl.A" and h.unit == "m2" and h.sign == 1
    assert h.signature == "secant"
    # the set-up's include takes the cylinders back from exclude = ["unit*", ...]; without it
    # the units are excluded whole and blow-by is not tested
    assert _blowby(engine_system, dataclasses.replace(setup, include=[])) == []


def test_blowby_edit_keeps_the_units_copies_at_zero_area(setup, engine_system):
    (h,) = _blowby(engine_system, setup)
    edited, links = edited_system(setup, [h])
    # the crankcase follows the set-up's environment (a pattern over the units)
    assert links == {
        "unit*.disc_blowby_cyl_env.p": "pressure",
        "unit*.disc_blowby_cyl_env.T": "temperature",
    }
    ref = _unit_view(edited, "unit1")
    for k in range(1, 9):
        unit = edited[f"unit{k}"]
        assert ("cyl.leak", "disc_blowby_cyl.port_a") in unit.connections
        assert ("disc_blowby_cyl.port_b", "disc_blowby_cyl_env.port") in unit.connections
        # zero area: the orifice passes no flow, the model is the original
        assert unit["disc_blowby_cyl"].parameters["A"].value == 0.0
        # every unit the same parameters (but its firing offset), elements and connections
        assert _unit_view(edited, f"unit{k}") == ref
    # the leak port is now taken: the library does not offer blow-by on the edited engine
    assert _blowby(edited, setup) == []


def test_blowby_version_sets_every_unit(setup, engine_system, tmp_path):
    (h,) = _blowby(engine_system, setup)
    v = version_dict(setup, None, [h], {h.strength: 1.0e-5}, {h.strength: 1.0e-6})
    f = tmp_path / "version.json"
    f.write_text(json.dumps(v))
    system = build_version(f)
    areas = {k: system[f"unit{k}"]["disc_blowby_cyl"].parameters["A"].value for k in range(1, 9)}
    # the version's one strength, a pattern, reaches all eight orifices
    assert areas == dict.fromkeys(range(1, 9), 1.0e-5)


@pytest.mark.slow
def test_blowby_on_the_engine_zero_area_symmetry_and_secant(setup, engine_system):
    from seatwin.models.engine_model import Engine

    (h,) = _blowby(engine_system, setup)
    edited, links = edited_system(setup, [h])
    plain = Engine(setup.engine_folder)
    eng = Engine(setup.engine_folder, system=edited, parent=plain)
    base = plain.steady(75.0, 298.15, chord=False)
    env = {"unit*.disc_blowby_cyl_env.p": 1.01325e5, "unit*.disc_blowby_cyl_env.T": 298.15}
    p0 = eng.steady(75.0, 298.15, {h.strength: 0.0, **env}, chord=False)
    # the units stay copies: the cylinders are solved once (the solution's key holds the
    # active copies: all seven of the first cylinder), with and without the edit
    assert len(p0.solution.key[4]) == len(base.solution.key[4]) == 7
    outs = ["TC_RPM", "Exh_T", "Exh_T_after_turbine", "Pmax", "CA_P", "CA_T", "FOC"]
    for o in outs + ["air_mass_flow"]:
        # at zero area the orifice passes no flow; the regularised upwind transport of the
        # leak port still carries eps/2 (h_crankcase - h_cylinder) (eps = 1e-5 kg/s: a few W
        # against MW; measured at most 1.9e-6, CA_P): 1e-5, as tests/test_graph_editing.py's
        # neutral edits
        assert p0.outputs[o] == pytest.approx(base.outputs[o], rel=1e-5), o
    S0 = eng.sensitivity(p0, [h.strength])
    sec = {}
    for A in (1.0e-5, 3.0e-5):
        p1 = eng.steady(75.0, 298.15, {h.strength: A, **env}, guess=p0, chord=False)
        # a blow-by area on every cylinder keeps the symmetry as well
        assert len(p1.solution.key[4]) == 7
        sec[A] = {o: (p1.outputs[o] - p0.outputs[o]) / A for o in outs}
    for o in outs:
        # the response is near linear in the area: the secants to 1e-5 and 3e-5 m2 agree
        # (measured within 3.1 %, CA_T), so one secant is the signature; 5 %
        assert sec[3.0e-5][o] == pytest.approx(sec[1.0e-5][o], rel=0.05), o
    # the derivative at zero area is not: the smoothed upwind transport at zero flow carries
    # the mean of the cylinder's and the crankcase's enthalpy out instead of the cylinder's,
    # so the fuel consumption's derivative is 28 % below the secant (measured); more than 20 %
    d0 = S0["FOC"][h.strength]
    assert abs(d0 - sec[1.0e-5]["FOC"]) > 0.2 * abs(sec[1.0e-5]["FOC"])
    # at a finite area the exact sensitivity along the pattern (every unit alike) is the
    # central finite difference's (+-5 % of the area, second order, each point converged to
    # Newton's tolerance: measured at most 3.3e-5, air_mass_flow): 1e-3
    A, dA = 1.0e-5, 5.0e-7
    pa = eng.steady(75.0, 298.15, {h.strength: A, **env}, guess=p0, chord=False)
    Sa = eng.sensitivity(pa, [h.strength])
    lo = eng.steady(75.0, 298.15, {h.strength: A - dA, **env}, guess=pa, chord=False)
    hi = eng.steady(75.0, 298.15, {h.strength: A + dA, **env}, guess=pa, chord=False)
    for o in outs:
        fd = (hi.outputs[o] - lo.outputs[o]) / (2 * dA)
        assert Sa[o][h.strength] == pytest.approx(fd, rel=1e-3), o
