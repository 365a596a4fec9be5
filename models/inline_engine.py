"""In-line four-stroke turbocharged engines assembled from the component library.

The layout is a function of the engine's particulars (cylinder count, firing order, speed,
turbocharger maps), read from a model folder (``engine.toml`` for the structure,
``parameters.csv`` for every component parameter with its unit and provenance). The same builder
assembles the W8L50DF reference engine and any other in-line four-stroke engine from another
folder. :func:`build_engine` returns the **unassembled** System, so a user can edit it (replace,
insert, remove components) before ``build()``.

Layout (names are the dotted prefixes of the parameters)::

    amb -> filter -> comp -> cac -> rec -> unit<k>.iv -> unit<k>.cyl -> unit<k>.ev -> exh
    exh -> turb -> stack_t;  exh -> wg (waste gate) -> stack_wg;   comp, turb on shaft
    unit<k>.cyl.flange -> crank;  inj (rack -> fuel per cycle) -> unit<k>.cyl
    gov: PI on crank speed -> inj.rack;  wgc: PI on receiver pressure -> wg.opening
    vic (with [valve_timing] variable_intake_closing): inj fuel per cycle -> schedule ->
        the intake valves' closing shift (variable inlet valve closing)
    catc: P (thermostatic band) on receiver temperature -> share of LT water through cac

Each ``unit<k>`` is a subsystem (cylinder with its intake and exhaust valves), so the cylinders
are copies of one another apart from their firing offset and their own lash and leakage
parameters: the periodic steady-state solver computes identical cylinders once.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

from seatwin.assembly import System
from seatwin.components.control import PID
from seatwin.components.engine import Crankshaft, Cylinder, FuelInjection, Valve
from seatwin.components.fluid import (
    Ambient,
    FluidPressureSensor,
    FluidTemperatureSensor,
    HeatExchanger,
    QuadraticLoss,
    Restriction,
    Volume,
)
from seatwin.components.media import AirBurntGas
from seatwin.components.signals import Constant, SmoothSchedule
from seatwin.components.turbomachinery.machines import Compressor, Turbine, TurbochargerShaft
from seatwin.components.turbomachinery.maps import (
    CompressorMap,
    MechanicalLosses,
    TurbineMap,
    read_compressor_map,
    read_mechanical_losses,
    read_turbine_map,
)

from .parameters import (
    ParameterFileError,
    apply_parameters,
    read_parameter_file,
    system_parameters,
)

CYCLE = 4.0 * math.pi  # crank angle of one four-stroke cycle [rad]


@dataclass(frozen=True)
class EngineSpec:
    """Structural particulars of an in-line four-stroke engine (from ``engine.toml``)."""

    name: str
    folder: Path
    cylinders: int
    firing_order: tuple[int, ...]
    speed_rpm: float
    rated_power: float  # [W]
    bore: float  # [m]
    stroke: float  # [m]
    compressor_map: Path
    turbine_map: Path
    mechanical_losses: Path
    ambient_pressure: float  # [Pa]
    ambient_temperature: float  # [K]
    description: str = ""
    variable_intake_closing: bool = False  # [valve_timing] in engine.toml
    extra: dict = field(default_factory=dict)

    @property
    def omega(self) -> float:
        """Rated crank speed [rad/s]."""
        return self.speed_rpm * math.pi / 30.0

    @property
    def period(self) -> float:
        """Duration of one four-stroke cycle [s] at rated speed."""
        return CYCLE / self.omega

    def firing_offset(self, cylinder: int) -> float:
        """Crank angle of cylinder ``cylinder``'s firing TDC after cylinder 1's [rad]."""
        pos = self.firing_order.index(cylinder)
        return pos * CYCLE / self.cylinders

    @property
    def parameter_file(self) -> Path:
        return self.folder / "parameters.csv"

    @cached_property
    def maps(self):
        return (
            CompressorMap(read_compressor_map(self.compressor_map)),
            TurbineMap(read_turbine_map(self.turbine_map)),
            MechanicalLosses(read_mechanical_losses(self.mechanical_losses)),
        )


def read_engine_spec(folder: str | Path) -> EngineSpec:
    """Read ``engine.toml`` of a model folder; errors name the file and the key."""
    folder = Path(folder)
    path = folder / "engine.toml"
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise ParameterFileError(f"cannot read engine particulars {path}: {err}") from err

    def get(section, key, kind=float):
        try:
            return kind(data[section][key])
        except KeyError:
            raise ParameterFileError(f"{path}: missing [{section}] {key}") from None
        except (TypeError, ValueError):
            raise ParameterFileError(
                f"{path}: [{section}] {key} is not a {kind.__name__}"
            ) from None

    n = get("engine", "cylinders", int)
    order = tuple(int(c) for c in data.get("engine", {}).get("firing_order", range(1, n + 1)))
    if sorted(order) != list(range(1, n + 1)):
        raise ParameterFileError(
            f"{path}: [engine] firing_order {list(order)} must list cylinders 1..{n} once each"
        )
    vic = data.get("valve_timing", {}).get("variable_intake_closing", False)
    if not isinstance(vic, bool):
        raise ParameterFileError(
            f"{path}: [valve_timing] variable_intake_closing must be true or false, not {vic!r}"
        )
    return EngineSpec(
        name=str(data.get("name", folder.name)),
        folder=folder,
        cylinders=n,
        firing_order=order,
        speed_rpm=get("engine", "speed_rpm"),
        rated_power=get("engine", "rated_power_kW") * 1e3,
        bore=get("engine", "bore_m"),
        stroke=get("engine", "stroke_m"),
        compressor_map=folder / get("turbocharger", "compressor_map", str),
        turbine_map=folder / get("turbocharger", "turbine_map", str),
        mechanical_losses=folder / get("turbocharger", "mechanical_losses", str),
        ambient_pressure=get("ambient", "pressure_Pa"),
        ambient_temperature=get("ambient", "temperature_K"),
        description=str(data.get("description", "")),
        variable_intake_closing=vic,
        extra=data,
    )


class CylinderUnit(System):
    """One cylinder with its intake and exhaust valves (ports: intake, exhaust, flange, fuel;
    with ``variable_intake_closing`` also ``intake_closing_shift``, the intake valve's
    ``closing_shift`` input [rad])."""

    def __init__(
        self,
        name: str,
        gas,
        firing_offset: float,
        bore: float,
        stroke: float,
        variable_intake_closing: bool = False,
    ):
        super().__init__(name)
        cyl = self.add(
            Cylinder(
                "cyl",
                gas,
                bore=bore,
                stroke=stroke,
                firing_offset=firing_offset,
                p_start=3e5,
                T_start=400.0,
            )
        )
        iv = self.add(Valve("iv", gas, closing_shift_input=variable_intake_closing))
        ev = self.add(Valve("ev", gas))
        self.connect(cyl.intake, iv.port_a)
        self.connect(cyl.exhaust, ev.port_a)
        self.connect(cyl.crank_angle, iv.crank_angle)
        self.connect(cyl.crank_angle, ev.crank_angle)
        self.expose("intake", iv.port_b)
        self.expose("exhaust", ev.port_b)
        self.expose("flange", cyl.flange)
        self.expose("fuel", cyl.fuel_mass)
        if variable_intake_closing:
            self.expose("intake_closing_shift", iv.closing_shift)


def build_engine(
    spec: EngineSpec | str | Path,
    parameter_file: str | Path | None = None,
    controllers: bool = True,
    defaults_for_missing: bool = False,
) -> System:
    """Assemble the engine of ``spec`` (a model folder or its :class:`EngineSpec`).

    Parameter values come from ``parameter_file`` (default: the folder's ``parameters.csv``),
    which must set every parameter the layout does not (the geometry, firing offsets, cylinder
    counts and speed set point come from ``engine.toml``): a missing row is an error naming it,
    unless ``defaults_for_missing=True`` (the components' constructor values are used and
    listed in ``system.parameter_defaults``).
    ``controllers=False`` leaves out the governor, the waste-gate controller and the charge-air
    thermostat (the rack and the waste-gate opening are then parameters ``rack.k``,
    ``wg_opening.k``; all the LT water flows through the cooler).
    """
    if not isinstance(spec, EngineSpec):
        spec = read_engine_spec(spec)
    gas = AirBurntGas()
    cmap, tmap, losses = spec.maps
    n = spec.cylinders
    s = System(spec.name)
    amb = s.add(Ambient("amb", gas, p=spec.ambient_pressure, T=spec.ambient_temperature))
    filt = s.add(
        QuadraticLoss("filter", gas, dp_nominal=1e3, m_flow_nominal=15.0, rho_nominal=1.17)
    )
    comp = s.add(Compressor("comp", gas, cmap, T_start=spec.ambient_temperature))
    cac = s.add(HeatExchanger("cac", gas, None, T_start=400.0, coolant_fraction_input=controllers))
    # the last port of each manifold is spare (closed while unconnected): a free port where a
    # leak or an extra flow path is joined without mixing it into an existing connection
    rec = s.add(Volume("rec", gas, V=1.0, p_start=3e5, T_start=320.0, n_ports=n + 4))
    exh = s.add(Volume("exh", gas, V=1.0, p_start=2.8e5, T_start=750.0, n_ports=n + 3))
    turb = s.add(Turbine("turb", gas, tmap, T_start=750.0))
    wg = s.add(Restriction("wg", gas, use_opening_in=True, T_start=750.0))
    stack_t = s.add(Ambient("stack_t", gas, p=spec.ambient_pressure + 5e3, T=600.0))
    stack_wg = s.add(Ambient("stack_wg", gas, p=spec.ambient_pressure + 5e3, T=600.0))
    shaft = s.add(TurbochargerShaft("shaft", J=2.0, losses=losses, w_start=1500.0))
    crank = s.add(
        Crankshaft(
            "crank",
            n_cylinders=n,
            bore=spec.bore,
            stroke=spec.stroke,
            w_start=spec.omega,
            w_fixed=True,
        )
    )
    inj = s.add(FuelInjection("inj", n_cylinders=n))
    s.connect(amb.port, filt.port_a)
    s.connect(filt.port_b, comp.port_a)
    s.connect(comp.port_b, cac.port_a)
    s.connect(cac.port_b, rec["port_1"])
    s.connect(exh[f"port_{n + 1}"], turb.port_a)
    s.connect(turb.port_b, stack_t.port)
    s.connect(exh[f"port_{n + 2}"], wg.port_a)
    s.connect(wg.port_b, stack_wg.port)
    s.connect(comp.flange, shaft.flange_a)
    s.connect(turb.flange, shaft.flange_b)
    s.connect(crank.speed, inj.speed)
    vic = spec.variable_intake_closing
    if vic:
        # variable inlet valve closing, scheduled on the fuel per cycle (the control system's
        # load signal): the intake closing comes vic.y_low later at low load than at high load
        sched = s.add(
            SmoothSchedule(
                "vic", u_low=4.0e-3, u_high=5.2e-3, y_low=0.0, y_high=0.0, unit_u="kg",
                unit_y="rad",
            )
        )  # fmt: skip
        s.connect(inj.fuel_mass, sched.u)
    for k in range(1, n + 1):
        unit = s.add(
            CylinderUnit(f"unit{k}", gas, spec.firing_offset(k), spec.bore, spec.stroke, vic)
        )
        s.connect(rec[f"port_{k + 1}"], unit["intake"])
        s.connect(unit["exhaust"], exh[f"port_{k}"])
        s.connect(unit["flange"], crank.flange)
        s.connect(inj.fuel_mass, unit["fuel"])
        if vic:
            s.connect(sched.y, unit["intake_closing_shift"])
    pca = s.add(FluidPressureSensor("pca"))
    s.connect(rec[f"port_{n + 2}"], pca.port)
    tca = s.add(FluidTemperatureSensor("tca", gas, T_start=320.0))
    s.connect(rec[f"port_{n + 3}"], tca.port)
    if controllers:
        speed_set = s.add(Constant("speed_set", k=spec.omega, unit="rad/s"))
        gov = s.add(PID("gov", k=0.05, Ti=2.0, y_min=0.0, y_max=1.0, unit_u="rad/s", I_start=0.5))
        s.connect(speed_set.y, gov.u_s)
        s.connect(crank.speed, gov.u_m)
        s.connect(gov.y, inj.rack)
        wg_set = s.add(Constant("wg_set", k=4.6e5, unit="Pa"))
        wgc = s.add(PID("wgc", k=-2e-6, Ti=1.0, y_min=0.0, y_max=1.0, unit_u="Pa", I_start=0.0))
        s.connect(wg_set.y, wgc.u_s)
        s.connect(pca.p, wgc.u_m)
        s.connect(wgc.y, wg.opening)
        # charge-air temperature: a proportional thermostatic LT valve; the share of LT water
        # through the cooler rises from catc.y_min to 1 over the proportional band 1/|catc.k|
        # above the set point (no integral action: the temperature keeps a load and ambient
        # dependence inside the band, as with a wax-element or P-band valve)
        cat_set = s.add(Constant("cat_set", k=313.0, unit="K"))
        catc = s.add(
            PID("catc", k=-1.0 / 8.0, controller_type="P", y_min=0.02, y_max=1.0, unit_u="K")
        )
        s.connect(cat_set.y, catc.u_s)
        s.connect(tca.T, catc.u_m)
        s.connect(catc.y, cac.coolant_fraction)
    else:
        rack = s.add(Constant("rack", k=0.5))
        s.connect(rack.y, inj.rack)
        wgo = s.add(Constant("wg_opening", k=0.0))
        s.connect(wgo.y, wg.opening)
    layout = _layout_parameters(s, spec)
    pfile = Path(parameter_file) if parameter_file is not None else spec.parameter_file
    if pfile.exists() or parameter_file is not None:
        rows = read_parameter_file(pfile)
        apply_parameters(s, rows, str(pfile), defaults_for_missing, exempt=layout)
    elif defaults_for_missing:
        apply_parameters(s, [], f"{pfile} (absent)", True, exempt=layout)
    else:
        raise ParameterFileError(
            f"engine {spec.name!r}: no parameter file {pfile}; write one (every component "
            "parameter with its unit and provenance) or ask for the components' defaults "
            "(defaults_for_missing=True, --defaults-for-missing)"
        )
    s.spec = spec
    return s


def _layout_parameters(s: System, spec: EngineSpec) -> list[str]:
    """Names of the parameters the layout sets from the particulars (no parameter-file rows:
    the geometry and the firing offsets from engine.toml, the cylinder counts, the speed set
    point, the load torque of the operating point); their provenance says where from."""
    where = f"layout: {spec.folder.name}/engine.toml"
    set_by = {
        "crank.n_cylinders": f"{where} [engine] cylinders",
        "inj.n_cylinders": f"{where} [engine] cylinders",
        "crank.bore": f"{where} [engine] bore_m",
        "crank.stroke": f"{where} [engine] stroke_m",
        "speed_set.k": f"{where} [engine] speed_rpm",
        "crank.load_torque": "operating point: set from the load by the engine's solves",
    }
    for unit in (n for n in s.children if n.startswith("unit")):
        set_by[f"{unit}.cyl.bore"] = f"{where} [engine] bore_m"
        set_by[f"{unit}.cyl.stroke"] = f"{where} [engine] stroke_m"
        set_by[f"{unit}.cyl.firing_offset"] = f"{where} [engine] firing_order"
    params = system_parameters(s)
    names = [n for n in set_by if n in params]
    for n in names:
        params[n].provenance = set_by[n]
    return names
