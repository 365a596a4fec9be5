"""Admissible parameter ranges, checked before any solve, and complete parameter files.

Each impossible value (G = inf on a thermal conductor, C = 0 on a heat capacitor,
V = 0 on a volume, an ambient of 0 K on the engine) is refused with a message naming the
component, the parameter, the value, its unit and the range. Parameter files must set every
parameter unless the defaults are asked for.
"""

from __future__ import annotations

import math

import pytest
from seatwin.assembly import System
from seatwin.assembly.errors import AssemblyError, ParameterError
from seatwin.components.base import Component, ModelDefinitionError, parse_bounds
from seatwin.components.fluid import Ambient, Restriction, Volume
from seatwin.components.media import AirBurntGas
from seatwin.components.thermal import FixedTemperature, HeatCapacitor, ThermalConductor
from seatwin.models.engine_model import W8L50DF
from seatwin.models.inline_engine import build_engine
from seatwin.models.parameters import ParameterFileError

GAS = AirBurntGas()


def test_bounds_in_interval_notation_open_and_closed_ends():
    assert parse_bounds("(0, inf)") == (0.0, None, True, True)
    assert parse_bounds("[0, 1]") == (0.0, 1.0, False, False)
    assert parse_bounds("(0, 1]") == (0.0, 1.0, True, False)
    assert parse_bounds((None, 5.0)) == (None, 5.0, True, False)  # a tuple is closed
    for bad in ("0, 1", "[1, 0]", "(1, 1]", "[a, 1]", (1,)):
        with pytest.raises(ModelDefinitionError, match="bounds"):
            parse_bounds(bad)


def test_open_and_closed_ends_and_finiteness_decide_admissibility():
    c = Component("c")
    c.parameter("x", 1.0, "1", "open at 0", "(0, 1]")
    par = c.parameters["x"]
    assert not par.in_bounds(0.0) and par.in_bounds(1e-300) and par.in_bounds(1.0)
    assert not par.in_bounds(1.0 + 1e-15)
    c.parameter("y", 0.0, "1", "any finite value")
    assert not c.parameters["y"].in_bounds(math.inf) and not c.parameters["y"].in_bounds(math.nan)


def _two_masses(G=10.0, C=15.0):
    s = System("two_masses")
    m1 = s.add(HeatCapacitor("mass1", C=C, T_start=373.15))
    m2 = s.add(HeatCapacitor("mass2", C=15.0, T_start=273.15))
    wall = s.add(ThermalConductor("wall", G=G))
    s.connect(m1.port, wall.port_a)
    s.connect(wall.port_b, m2.port)
    return s


def test_infinite_conductance_is_refused_at_assembly_naming_the_parameter():
    with pytest.raises(
        AssemblyError,
        match=r"wall\.G \(ThermalConductor\) = inf W/K is outside its admissible range \[0, inf\)",
    ):
        _two_masses(G=math.inf).build()


def test_zero_heat_capacity_is_refused_before_a_simulation_runs():
    with pytest.raises(AssemblyError, match=r"mass1\.C \(HeatCapacitor\) = 0 J/K .* \(0, inf\)"):
        _two_masses(C=0.0).build()
    model = _two_masses().build()
    with pytest.raises(ParameterError, match=r"mass1\.C \(HeatCapacitor\) = 0 J/K .* \(0, inf\)"):
        model.simulate([0.0, 1.0], params={"mass1.C": 0.0})
    with pytest.raises(ParameterError, match=r"wall\.G .* = inf W/K"):
        model.steady_state(params={"wall.G": math.inf})
    with pytest.raises(ParameterError, match=r"mass1\.C of model 'two_masses': 'warm' is not"):
        model.simulate([0.0, 1.0], params={"mass1.C": "warm"})


def test_zero_volume_and_zero_kelvin_boundaries_are_refused():
    s = System("vessel")
    src = s.add(Ambient("src", GAS, p=2e5, T=0.0))
    vol = s.add(Volume("vol", GAS, V=0.0))
    out = s.add(Restriction("out", GAS))
    sink = s.add(Ambient("sink", GAS, p=1e5))
    room = s.add(FixedTemperature("room", T=-1.0))
    s.connect(src.port, vol.port_1)
    s.connect(vol.port_2, out.port_a)
    s.connect(out.port_b, sink.port)
    s.connect(vol.heat_port, room.port)
    problems = "\n".join(s.check())
    assert "vol.V (Volume) = 0 m3 is outside its admissible range (0, inf)" in problems
    assert "src.T (Ambient) = 0 K is outside its admissible range (0, inf)" in problems
    assert "room.T (FixedTemperature) = -1 K" in problems


@pytest.fixture(scope="module")
def engine():
    from seatwin.models.engine_model import Engine

    return Engine()


def test_engine_at_zero_kelvin_ambient_is_refused_before_the_solver(engine):
    # refused by the range check on amb.T, not by CVODES or Newton ("did not converge")
    with pytest.raises(ParameterError, match=r"amb\.T \(Ambient\) = 0 K is outside .* \(0, inf\)"):
        engine.steady(75.0, ambient_temperature=0.0)


# ------------------------------------------------------------------------------ parameter files
def _without(tmp_path, *names):
    """The reference parameter file without the rows of ``names``."""
    lines = (W8L50DF / "parameters.csv").read_text().splitlines()
    kept = [ln for ln in lines if ln.split(",")[0] not in names]
    path = tmp_path / "parameters.csv"
    path.write_text("\n".join(kept) + "\n")
    return path


def test_a_missing_row_is_an_error_naming_it(tmp_path):
    path = _without(tmp_path, "cac.UA_nominal", "unit*.cyl.T_wall")
    # one cooler parameter and the wall temperature of each of the eight cylinders: 9
    with pytest.raises(ParameterFileError, match=r"9 parameter\(s\) .* cac\.UA_nominal") as err:
        build_engine(W8L50DF, path)
    assert "unit*.cyl.T_wall" in str(err.value)  # the eight cylinders' rows, folded
    assert "defaults_for_missing" in str(err.value)  # and how to ask for the defaults


def test_defaults_for_missing_uses_and_lists_the_constructor_values(tmp_path):
    path = _without(tmp_path, "cac.UA_nominal")
    s = build_engine(W8L50DF, path, defaults_for_missing=True)
    assert s.parameter_defaults == ["cac.UA_nominal"]
    par = s["cac"].parameters["UA_nominal"]
    assert par.value == 1e3  # HeatExchanger's constructor default, not the file's 36000 W/K
    assert par.provenance.startswith("default: constructor value of HeatExchanger")


def test_the_shipped_parameter_files_are_complete():
    for name in ("parameters.csv", "parameters_calibrated.csv", "table4_nsga3.csv"):
        s = build_engine(W8L50DF, W8L50DF / name)
        assert s.parameter_defaults == [], name
    # the layout's own values (geometry, firing offsets) say where they come from
    assert s["unit3.cyl"].parameters["firing_offset"].provenance.startswith("layout:")


def test_a_row_outside_the_range_names_file_line_parameter_and_range(tmp_path):
    text = (W8L50DF / "parameters.csv").read_text().replace("rec.V,1.2,", "rec.V,0.0,")
    path = tmp_path / "parameters.csv"
    path.write_text(text)
    with pytest.raises(
        ParameterFileError,
        match=r"parameters\.csv, line \d+: parameter rec\.V \(Volume\) = 0 m3 .* \(0, inf\)",
    ):
        build_engine(W8L50DF, path)
