"""In-line and V four-stroke turbocharged engines assembled from the component library.

The layout is a function of the engine's particulars (layout, cylinder count, firing order,
bank angle, speed, turbocharger maps), read from a model folder (``engine.toml`` for the
structure, ``parameters.csv`` for every component parameter with its unit and provenance). The
same builder assembles the W8L50DF reference engine and any other in-line or V four-stroke
engine from another folder (``models/w6l50df``, ``models/w12v50df``). :func:`build_engine`
returns the **unassembled** System, so a user can edit it (replace, insert, remove components)
before ``build()``.

Layout (names are the dotted prefixes of the parameters)::

    amb -> filter -> comp -> cac -> rec -> unit<k>.iv -> unit<k>.cyl -> unit<k>.ev -> exh
    exh -> turb -> stack_t;  exh -> wg (waste gate) -> stack_wg;   comp, turb on shaft
    unit<k>.cyl.flange -> crank;  inj (rack -> fuel per cycle) -> unit<k>.cyl
    gov: PI on crank speed -> inj.rack;  wgc: PI on receiver pressure -> wg.opening
    vic (with [valve_timing] variable_intake_closing): inj fuel per cycle -> schedule ->
        the intake valves' closing shift (variable inlet valve closing)
    catc: P (thermostatic band) on the receiver temperature seen through the thermostat
        element's first-order lag cat_lag -> share of LT water through cac

A V engine (``layout = "V"``) has this air and exhaust path once per bank, one turbocharger per
bank: bank A's components keep the names above (``comp``, ``turb``, ``rec``, ``exh``...), bank
B's carry the suffix ``_b`` (``comp_b``, ``turb_b``, ``rec_b``, ``exh_b``...); the two filters
draw from the one ambient ``amb`` (one port each, ``amb.port`` and ``amb.port_2``), and every
cylinder drives the one crankshaft. Cylinders
1..n/2 are bank A, n/2+1..n bank B.

Each ``unit<k>`` is a subsystem (cylinder with its intake and exhaust valves), so the cylinders
are copies of one another apart from their firing offset and their own lash and leakage
parameters: the periodic steady-state solver computes identical cylinders once, one symmetry
group per bank (:func:`layout_symmetry`).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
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
from seatwin.components.signals import Constant, FirstOrder, SmoothSchedule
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


LAYOUTS = ("inline", "V")


@dataclass(frozen=True)
class EngineSpec:
    """Structural particulars of a four-stroke engine (from ``engine.toml``).

    ``layout``: ``"inline"`` (one bank, one turbocharger) or ``"V"`` (two banks of n/2
    cylinders at ``bank_angle`` [rad], one turbocharger and air path per bank). Cylinders are
    numbered 1..n; in a V engine cylinders 1..n/2 are bank A (A1..A<n/2>) and n/2+1..n bank B.
    """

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
    layout: str = "inline"
    bank_angle: float = 0.0  # [rad] angle between the banks of a V engine

    @property
    def omega(self) -> float:
        """Rated crank speed [rad/s]."""
        return self.speed_rpm * math.pi / 30.0

    @property
    def period(self) -> float:
        """Duration of one four-stroke cycle [s] at rated speed."""
        return CYCLE / self.omega

    @property
    def banks(self) -> list[list[int]]:
        """Cylinder numbers of each bank: one bank in line, A = 1..n/2 and B = n/2+1..n in a V."""
        n = self.cylinders
        if self.layout == "V":
            return [list(range(1, n // 2 + 1)), list(range(n // 2 + 1, n + 1))]
        return [list(range(1, n + 1))]

    def firing_offset(self, cylinder: int) -> float:
        """Crank angle of cylinder ``cylinder``'s firing TDC after the first in the firing
        order [rad].

        In line: equal intervals 4 pi / n. V engine (the firing order alternates the banks,
        each B cylinder firing after the A cylinder on the same crank throw): the crank turns
        the bank angle theta_V from an A firing to the next B firing and 4 pi / (n/2) - theta_V
        from a B firing to the next A firing (the 12V at 45 deg: 45 and 75 deg alternately).
        """
        pos = self.firing_order.index(cylinder)
        if self.layout != "V":
            return pos * CYCLE / self.cylinders
        pair = CYCLE / (self.cylinders // 2)
        return (pos // 2) * pair + (pos % 2) * self.bank_angle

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
    layout = str(data.get("engine", {}).get("layout", "inline"))
    if layout not in LAYOUTS:
        raise ParameterFileError(f"{path}: [engine] layout {layout!r} is not one of {LAYOUTS}")
    if layout == "V" and (n < 2 or n % 2):
        raise ParameterFileError(f"{path}: [engine] a V engine needs an even cylinder count")
    raw = data.get("engine", {}).get("firing_order", list(range(1, n + 1)))
    try:
        order = tuple(_cylinder_number(c, n, layout) for c in raw)
    except (TypeError, ValueError) as err:
        raise ParameterFileError(f"{path}: [engine] firing_order: {err}") from None
    if sorted(order) != list(range(1, n + 1)):
        raise ParameterFileError(
            f"{path}: [engine] firing_order {list(raw)} must list cylinders 1..{n} once each"
        )
    bank_angle = 0.0
    if layout == "V":
        bank_angle = math.radians(get("engine", "bank_angle_deg"))
        half = n // 2
        banks = ["A" if c <= half else "B" for c in order]
        if banks != ["A", "B"] * half:
            raise ParameterFileError(
                f"{path}: [engine] firing_order of a V engine must alternate the banks starting "
                f"with bank A (A1..A{half} = 1..{half}, B1..B{half} = {half + 1}..{n})"
            )
        if not 0.0 < bank_angle < CYCLE / half:
            raise ParameterFileError(
                f"{path}: [engine] bank_angle_deg must lie in (0, {720 / half:g}) deg"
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
        layout=layout,
        bank_angle=bank_angle,
    )


def _cylinder_number(c, n: int, layout: str) -> int:
    """Cylinder number of a firing-order entry: an integer 1..n, or in a V engine a bank
    letter and the cylinder's number in its bank ("A3" = 3, "B3" = n/2 + 3)."""
    if isinstance(c, str) and layout == "V" and c[:1].upper() in ("A", "B"):
        k = int(c[1:])
        if not 1 <= k <= n // 2:
            raise ValueError(f"{c!r}: a bank has cylinders 1..{n // 2}")
        return k if c[:1].upper() == "A" else n // 2 + k
    if isinstance(c, bool) or not isinstance(c, (int, str)):
        raise ValueError(f"{c!r} is not a cylinder number")
    return int(c)


def bank_suffix(bank: int) -> str:
    """Suffix of a bank's component names: "" for the first (``comp``, ``turb``, ``rec``...),
    ``_b`` for the second bank of a V engine (``comp_b``, ``turb_b``, ``rec_b``...)."""
    return "" if bank == 0 else "_" + "abcdefgh"[bank]


def layout_symmetry(spec: EngineSpec) -> list:
    """The cylinder symmetry groups of the periodic solve: one per bank.

    Each group is the bank's first cylinder in the firing order with the bank's other
    cylinders as copies shifted by their firing offsets (phase parameter
    ``cyl.firing_offset``). The cylinders of a bank share its manifolds and turbocharger, so
    they repeat one another also when the other bank differs (a fouled turbine on bank B). In
    line with equal intervals the group has ``shared_period`` (manifolds, turbocharger and
    crankshaft repeat every firing interval); the banks of a V engine fire at unequal
    intervals into one crankshaft, so there the whole period is solved.
    """
    from seatwin.assembly.periodic import Symmetry

    w = spec.omega
    groups = []
    for bank in spec.banks:
        rep = next(c for c in spec.firing_order if c in bank)  # the bank's first to fire
        copies = {
            f"unit{k}": (spec.firing_offset(k) - spec.firing_offset(rep)) / w
            for k in bank
            if k != rep
        }
        even = False
        if spec.layout != "V":
            interval = spec.period / spec.cylinders
            phases = sorted(round((v % spec.period) / interval, 9) for v in copies.values())
            even = phases == [float(k) for k in range(1, spec.cylinders)]
        groups.append(Symmetry(f"unit{rep}", copies, ("cyl.firing_offset",), shared_period=even))
    return groups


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
    n = spec.cylinders
    s = System(spec.name)
    amb = s.add(
        Ambient(
            "amb", gas, p=spec.ambient_pressure, T=spec.ambient_temperature,
            n_ports=len(spec.banks),
        )
    )  # fmt: skip
    banks = []
    for b, members in enumerate(spec.banks):
        banks.append(_air_path(s, gas, spec, bank_suffix(b), len(members), controllers))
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
    for path, port in zip(banks, amb.fluid_ports, strict=True):  # one ambient port per bank
        s.connect(port, path["filter"].port_a)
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
    for path, members in zip(banks, spec.banks, strict=True):
        rec, exh = path["rec"], path["exh"]
        for j, k in enumerate(members, start=1):
            unit = s.add(
                CylinderUnit(f"unit{k}", gas, spec.firing_offset(k), spec.bore, spec.stroke, vic)
            )
            s.connect(rec[f"port_{j + 1}"], unit["intake"])
            s.connect(unit["exhaust"], exh[f"port_{j}"])
            s.connect(unit["flange"], crank.flange)
            s.connect(inj.fuel_mass, unit["fuel"])
            if vic:
                s.connect(sched.y, unit["intake_closing_shift"])
    for b, (path, members) in enumerate(zip(banks, spec.banks, strict=True)):
        m, sfx = len(members), bank_suffix(b)
        path["pca"] = s.add(FluidPressureSensor(f"pca{sfx}"))
        s.connect(path["rec"][f"port_{m + 2}"], path["pca"].port)
        path["tca"] = s.add(FluidTemperatureSensor(f"tca{sfx}", gas, T_start=320.0))
        s.connect(path["rec"][f"port_{m + 3}"], path["tca"].port)
    if controllers:
        speed_set = s.add(Constant("speed_set", k=spec.omega, unit="rad/s"))
        gov = s.add(PID("gov", k=0.05, Ti=2.0, y_min=0.0, y_max=1.0, unit_u="rad/s", I_start=0.5))
        s.connect(speed_set.y, gov.u_s)
        s.connect(crank.speed, gov.u_m)
        s.connect(gov.y, inj.rack)
        for b, path in enumerate(banks):
            sfx = bank_suffix(b)
            wg_set = s.add(Constant(f"wg_set{sfx}", k=4.6e5, unit="Pa"))
            wgc = s.add(
                PID(f"wgc{sfx}", k=-2e-6, Ti=1.0, y_min=0.0, y_max=1.0, unit_u="Pa", I_start=0.0)
            )
            s.connect(wg_set.y, wgc.u_s)
            s.connect(path["pca"].p, wgc.u_m)
            s.connect(wgc.y, path["wg"].opening)
            # charge-air temperature: a proportional thermostatic LT valve; the share of LT
            # water through the cooler rises from catc.y_min to 1 over the proportional band
            # 1/|catc.k| above the set point (no integral action: the temperature keeps a load
            # and ambient dependence inside the band, as with a wax-element or P-band valve).
            # The valve responds to the temperature through its element's lag (cat_lag.T, many
            # seconds): it sees the cycle-mean receiver temperature. A valve without it would
            # follow the receiver's in-cycle pulses, and where the share sits near the knee of
            # the cooler's heat rate (coolant capacity C_coolant y about the air's m cp, as at
            # 25 % load) the periodic solve's Newton steps would overshoot Q_flow by more than
            # Q itself (docs/engine.md, the charge-air thermostat)
            cat_set = s.add(Constant(f"cat_set{sfx}", k=313.0, unit="K"))
            catc = s.add(
                PID(f"catc{sfx}", k=-1.0 / 8.0, controller_type="P", y_min=0.02, y_max=1.0,
                    unit_u="K")
            )  # fmt: skip
            cat_lag = s.add(FirstOrder(f"cat_lag{sfx}", T=10.0, y_start=320.0))
            s.connect(cat_set.y, catc.u_s)
            s.connect(path["tca"].T, cat_lag.u)
            s.connect(cat_lag.y, catc.u_m)
            s.connect(catc.y, path["cac"].coolant_fraction)
    else:
        rack = s.add(Constant("rack", k=0.5))
        s.connect(rack.y, inj.rack)
        for b, path in enumerate(banks):
            wgo = s.add(Constant(f"wg_opening{bank_suffix(b)}", k=0.0))
            s.connect(wgo.y, path["wg"].opening)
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


def _air_path(s: System, gas, spec: EngineSpec, sfx: str, m: int, controllers: bool) -> dict:
    """One bank's air and exhaust path for ``m`` cylinders, names suffixed ``sfx``:
    filter -> comp -> cac -> rec (m cylinder ports) and exh -> turb / wg -> stacks, the
    turbocharger shaft between comp and turb. Returns the components by their bank-free name."""
    cmap, tmap, losses = spec.maps
    filt = s.add(
        QuadraticLoss(f"filter{sfx}", gas, dp_nominal=1e3, m_flow_nominal=15.0, rho_nominal=1.17)
    )
    comp = s.add(Compressor(f"comp{sfx}", gas, cmap, T_start=spec.ambient_temperature))
    cac = s.add(
        HeatExchanger(f"cac{sfx}", gas, None, T_start=400.0, coolant_fraction_input=controllers)
    )
    # the last port of each manifold is spare (closed while unconnected): a free port where a
    # leak or an extra flow path is joined without mixing it into an existing connection
    rec = s.add(Volume(f"rec{sfx}", gas, V=1.0, p_start=3e5, T_start=320.0, n_ports=m + 4))
    exh = s.add(Volume(f"exh{sfx}", gas, V=1.0, p_start=2.8e5, T_start=750.0, n_ports=m + 3))
    turb = s.add(Turbine(f"turb{sfx}", gas, tmap, T_start=750.0))
    wg = s.add(Restriction(f"wg{sfx}", gas, use_opening_in=True, T_start=750.0))
    p_stack = spec.ambient_pressure + 5e3
    stack_t = s.add(Ambient(f"stack_t{sfx}", gas, p=p_stack, T=600.0))
    stack_wg = s.add(Ambient(f"stack_wg{sfx}", gas, p=p_stack, T=600.0))
    shaft = s.add(TurbochargerShaft(f"shaft{sfx}", J=2.0, losses=losses, w_start=1500.0))
    s.connect(filt.port_b, comp.port_a)
    s.connect(comp.port_b, cac.port_a)
    s.connect(cac.port_b, rec["port_1"])
    s.connect(exh[f"port_{m + 1}"], turb.port_a)
    s.connect(turb.port_b, stack_t.port)
    s.connect(exh[f"port_{m + 2}"], wg.port_a)
    s.connect(wg.port_b, stack_wg.port)
    s.connect(comp.flange, shaft.flange_a)
    s.connect(turb.flange, shaft.flange_b)
    return {"filter": filt, "comp": comp, "cac": cac, "rec": rec, "exh": exh, "turb": turb,
            "wg": wg, "stack_t": stack_t, "stack_wg": stack_wg, "shaft": shaft}  # fmt: skip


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


def cycle_balances(system: System, solution) -> dict[str, float]:
    """Whole-engine mass and energy balances of a solved periodic cycle, for any layout built
    here (in line or V, any number of banks), found from the component types [kg/s, W, -].

    Control volume: every :class:`Ambient` is a boundary (the ambient air in, the stacks
    out). Over a periodic cycle every volume, cylinder and shaft returns to its state, so::

        mass:    sum_in m + sum_k m_fb,k = sum_out m
        energy:  LHV sum_k m_fb,k + H_in = H_out + P_pistons + Q_wall - Q_port + Q_coolers
                 + (P_turbines - P_compressors) + Q_manifolds

    with H = mean(m_flow h) of the boundary streams (upwind), P_pistons = sum_k mean(p dV/dt),
    Q_wall the cylinders' gas-to-wall heat, Q_port the heat into the gas through the cylinders'
    ``heat_port``, Q_coolers the heat exchangers' heat, the turbochargers' bearing losses and
    the heat out of the volumes' heat ports. Cycle means by the collocation quadrature of
    ``solution`` (a :class:`~seatwin.assembly.periodic.PeriodicSolution`). Returns every term
    and the relative residuals ``mass_balance_error`` (of the outflow) and
    ``energy_balance_error`` (of the fuel energy). The same balance as the reference engine's
    ``Engine.balances``, summed over what the layout has.
    """
    kids = system.children
    cyls = [f"{n}.cyl" for n, c in kids.items() if isinstance(c, CylinderUnit)]
    ambients = [f"{n}.{q.name}" for n, c in kids.items() if isinstance(c, Ambient)
                for q in c.fluid_ports]  # fmt: skip
    coolers = [n for n, c in kids.items() if isinstance(c, HeatExchanger)]
    turbines = [n for n, c in kids.items() if isinstance(c, Turbine)]
    compressors = [n for n, c in kids.items() if isinstance(c, Compressor)]
    volumes = [n for n, c in kids.items() if isinstance(c, Volume)]
    cranks = [n for n, c in kids.items() if isinstance(c, Crankshaft)]
    names = [f"{c}.{v}" for c in cyls for v in ("fuel_burn_rate", "Q_wall", "flange.tau")]
    names += [f"{c}.heat_port.Q_flow" for c in cyls]
    names += [f"{b}.{v}" for b in ambients for v in ("m_flow", "h_outflow")]
    names += [f"inStream({b}.h_outflow)" for b in ambients]
    names += [f"{c}.Q_flow" for c in coolers] + [f"{t}.power" for t in turbines + compressors]
    names += [f"{v}.heat_port.Q_flow" for v in volumes]
    names += [f"{c}.{v}" for c in cranks for v in ("w", "tau_friction")]
    df = solution.values(names)
    w = solution.weights / solution.period
    pnames = list(solution.model.param_names)

    def mean(a) -> float:
        return float(w @ np.asarray(a, float))

    def par(name: str) -> float:
        return float(solution.p[pnames.index(name)])

    m_in = h_in = m_out = h_out = 0.0
    for b in ambients:  # flow into boundary b, positive: the engine's outflow
        mf = df[f"{b}.m_flow"].to_numpy()
        h = np.where(mf > 0, df[f"inStream({b}.h_outflow)"], df[f"{b}.h_outflow"])
        m, H = mean(mf), mean(mf * h)
        if m < 0:
            m_in, h_in = m_in - m, h_in - H
        else:
            m_out, h_out = m_out + m, h_out + H
    burnt = np.array([mean(df[f"{c}.fuel_burn_rate"]) for c in cyls])
    lhv = np.array([par(f"{c}.lower_heating_value") for c in cyls])
    omega = df[f"{cranks[0]}.w"].to_numpy()
    t = {
        "air_mass_flow": m_in,
        "fuel_burn_rate": float(burnt.sum()),
        "exhaust_mass_flow": m_out,
        "fuel_energy": float(lhv @ burnt),
        "air_enthalpy": h_in,
        "exhaust_enthalpy": h_out,
        "piston_work": sum(mean(-df[f"{c}.flange.tau"].to_numpy() * omega) for c in cyls),
        "brake_power": sum(par(f"{c}.load_torque") * mean(omega) for c in cranks),
        "friction_power": sum(mean(df[f"{c}.tau_friction"].to_numpy() * omega) for c in cranks),
        "wall_heat": sum(mean(df[f"{c}.Q_wall"]) for c in cyls),
        "port_heat_in": sum(mean(df[f"{c}.heat_port.Q_flow"]) for c in cyls),
        "charge_air_cooler_heat": sum(mean(df[f"{c}.Q_flow"]) for c in coolers),
        "turbocharger_losses": -sum(mean(df[f"{x}.power"]) for x in turbines + compressors),
        "manifold_heat": -sum(mean(df[f"{v}.heat_port.Q_flow"]) for v in volumes),
    }
    mass_res = t["air_mass_flow"] + t["fuel_burn_rate"] - t["exhaust_mass_flow"]
    energy_res = (
        t["fuel_energy"] + t["air_enthalpy"] + t["port_heat_in"] - t["exhaust_enthalpy"]
        - t["piston_work"] - t["wall_heat"] - t["charge_air_cooler_heat"]
        - t["turbocharger_losses"] - t["manifold_heat"]
    )  # fmt: skip
    t["mass_balance_error"] = mass_res / t["exhaust_mass_flow"]
    t["energy_balance_error"] = energy_res / t["fuel_energy"]
    t["crank_work_error"] = (t["piston_work"] - t["brake_power"] - t["friction_power"]) / t[
        "piston_work"
    ]
    return {k: float(v) for k, v in t.items()}
