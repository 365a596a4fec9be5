"""Reciprocating-engine components: crank-angle resolved cylinder, valves, injection, crankshaft.

Units are SI throughout: angles in rad, angular speed in rad/s, pressure in Pa, temperature in K,
mass in kg, energy in J, power and heat flow in W, lengths in m. Crank angles of a cylinder are
measured from *its own firing TDC* (theta = 0 at firing top dead centre, positive after TDC, one
four-stroke cycle = 4 pi rad = 720 deg CA); the gas-exchange TDC is at theta = 2 pi (= -2 pi).
Every engine-specific number is a parameter (symbolic, so one built model serves every operating
point and anomaly level); the constructor defaults are generic placeholders of a large four-stroke
engine, to be replaced by a model's parameter file.

Components
----------
- :class:`Cylinder`: single-zone cylinder: slider-crank volume, mass / energy / burnt-fraction
  balances with the flows through an intake and an exhaust :class:`~.connectors.FluidPort`,
  single or double Wiebe heat release with the fuel per cycle from a signal, Woschni heat
  transfer to a wall temperature (parameter or :class:`~.connectors.HeatPort`), piston torque on
  a :class:`~.connectors.Flange`.
- :class:`Valve`: intake or exhaust poppet valve(s): cam lift over crank angle, valve lash, seat
  leakage ("valve remained lift"), discharge coefficient over lift, compressible nozzle flow.
- :class:`FuelInjection`: fuel rack position to fuel mass per cycle and cylinder, and the engine's
  fuel mass flow.
- :class:`Crankshaft`: engine inertia, Chen-Flynn friction and the generator load torque.
- :class:`CrankDrive`: prescribed constant crank speed (a test and motoring rig).

Sign conventions (as in :mod:`seatwin.components.mechanics` and the fluid ports): a flange's torque
and a port's mass flow are positive *into* the component. A cylinder delivers the gas torque
p dV/dtheta to the crankshaft, so its own flange carries ``flange.tau = -p dV/dtheta``.

The relations (slider crank, Wiebe, cam lift, Woschni, Chen-Flynn) are the pure functions of
:mod:`seatwin.components.engine_functions` (re-exported here); the crank angle wrapping and the
smoothness of every periodic event are described there.

Sources
-------
- J. B. Heywood, *Internal Combustion Engine Fundamentals*, McGraw-Hill 1988: slider-crank volume
  eq. 2.4-2.6; Wiebe function sec. 9.2.3 (eq. 9.23), a = 6.908 for 99.9 % burnt; valve curtain area
  and discharge coefficient sec. 6.3; compressible flow App. C; Woschni correlation eq. 12.19;
  friction sec. 13.4.
- G. Woschni, "A universally applicable equation for the instantaneous heat transfer coefficient in
  the internal combustion engine", SAE 670931, 1967.
- S. K. Chen, P. F. Flynn, "Development of a single cylinder compression ignition research
  engine", SAE 650733, 1965 (FMEP = A + B p_max + C c_m).
- I. I. Vibe (Wiebe), *Brennverlauf und Kreisprozess von Verbrennungsmotoren*, VEB Verlag Technik,
  1970; double Wiebe (premixed + diffusion): N. Miyamoto et al., SAE 850107, 1985.
- Seed paper: Jeon & Theotokatos 2024, Table 9: valve lash and "valve remained lift" as the
  anomaly parameters of intake / exhaust valve leakage.
"""

from __future__ import annotations

import math

import casadi as ca

from .base import TIME, Component
from .connectors import Flange, FluidPort, HeatPort, RealInput, RealOutput
from .cylinder_physics import (
    ChenFlynn,
    Combustion,
    CylinderGas,
    DoubleWiebe,
    Friction,
    SingleWiebe,
    WallHeatTransfer,
    Woschni,
)
from .engine_functions import (
    CYCLE_ANGLE,
    DEFAULT_CD_TABLE,
    DEG,
    cam_events,
    cam_lift,
    chen_flynn_fmep,
    enthalpy_flow,
    event_angle,
    gas_exchange_window,
    lash_event_shift,
    slider_crank_volume,
    smooth_max_zero,
    smooth_max_zero_slope,
    smooth_table,
    smoothstep,
    temperature_from_enthalpy,
    valve_lift,
    wiebe_function,
    woschni_coefficient,
    wrap_angle,
)
from .fluid import DP_LINEAR_DEFAULT, M_FLOW_SMALL, nozzle_mass_flow
from .media import AirBurntGas, Fuel

__all__ = [
    "CYCLE_ANGLE",
    "DEFAULT_CD_TABLE",
    "DEG",
    "ChenFlynn",
    "Combustion",
    "CrankDrive",
    "Crankshaft",
    "Cylinder",
    "CylinderGas",
    "DoubleWiebe",
    "Friction",
    "FuelInjection",
    "SingleWiebe",
    "Valve",
    "WallHeatTransfer",
    "Woschni",
    "cam_events",
    "cam_lift",
    "chen_flynn_fmep",
    "enthalpy_flow",
    "event_angle",
    "gas_exchange_window",
    "lash_event_shift",
    "slider_crank_volume",
    "smooth_max_zero",
    "smooth_max_zero_slope",
    "smooth_table",
    "smoothstep",
    "temperature_from_enthalpy",
    "valve_lift",
    "wiebe_function",
    "woschni_coefficient",
    "wrap_angle",
]


# ---------------------------------------------------------------------------- components
class CrankDrive(Component):
    """Prescribed constant crank speed: flange.phi = phi_start + w t (motoring rig, tests).

    Ports: ``flange`` (Flange, takes whatever torque the driven components need, read as
    ``flange.tau``), ``speed`` (RealOutput, w [rad/s]). Parameters: ``w`` [rad/s], ``phi_start``
    [rad].
    """

    def __init__(self, name, w=100.0, phi_start=0.0):
        super().__init__(name)
        w_ = self.parameter("w", w, "rad/s", "prescribed angular speed")
        phi0 = self.parameter("phi_start", phi_start, "rad", "angle at t = 0")
        self.flange = self.add_port("flange", Flange)
        self.speed = self.add_port("speed", RealOutput)
        self.equation(self.flange.phi, phi0 + w_ * TIME, "phi = phi_start + w t")
        self.equation(self.speed.y, w_, "speed signal = w")


#: constructor keywords of the default sub-models (before sub-models were objects, the cylinder
#: took them directly; they still build the default SingleWiebe / DoubleWiebe / Woschni)
_COMBUSTION_KEYS = {
    "soc": "soc",
    "duration": "duration",
    "wiebe_m": "wiebe_m",
    "wiebe_a": "wiebe_a",
    "duration_fuel_exponent": "duration_fuel_exponent",
    "duration_reference_fuel": "duration_reference_fuel",
    "premixed_fraction": "premixed_fraction",
    "premixed_duration": "premixed_duration",
    "premixed_m": "premixed_m",
    "diffusion_delay": "diffusion_delay",
    "diffusion_duration": "diffusion_duration",
    "diffusion_m": "diffusion_m",
    "combustion_smoothing": "smoothing",
}
_WALL_KEYS = {
    "woschni_C0": "woschni_C0",
    "C1_closed": "C1_closed",
    "C1_gas_exchange": "C1_gas_exchange",
    "C2": "C2",
    "heat_transfer_multiplier": "heat_transfer_multiplier",
    "gas_exchange_start": "gas_exchange_start",
    "gas_exchange_end": "gas_exchange_end",
    "T_wall": "T_wall",
    "wall_heat_port": "wall_port",
    "woschni_combustion_term": "combustion_term",
    "window_width": "window_width",
    "theta_reset": "theta_reset",
}
_DOUBLE_ONLY = {"premixed_fraction", "premixed_duration", "premixed_m", "diffusion_delay",
                "diffusion_duration", "diffusion_m"}  # fmt: skip
_SINGLE_ONLY = {"duration", "wiebe_m"}


def _default_submodels(name: str, wiebe, combustion, wall_heat, options: dict):
    """The combustion and wall-heat sub-models from the cylinder's keyword options."""
    comb_kw = {_COMBUSTION_KEYS[k]: v for k, v in options.items() if k in _COMBUSTION_KEYS}
    wall_kw = {_WALL_KEYS[k]: v for k, v in options.items() if k in _WALL_KEYS}
    unknown = sorted(set(options) - set(_COMBUSTION_KEYS) - set(_WALL_KEYS))
    if unknown:
        raise TypeError(f"Cylinder {name!r}: unexpected keyword argument(s) {unknown}")
    if combustion is None:
        if wiebe not in ("single", "double"):
            raise ValueError(
                f"Cylinder {name!r}: wiebe must be 'single' or 'double', not {wiebe!r}"
            )
        wrong = sorted(set(comb_kw) & (_DOUBLE_ONLY if wiebe == "single" else _SINGLE_ONLY))
        if wrong:
            raise TypeError(f"Cylinder {name!r}: {wrong} are not options of a {wiebe} Wiebe")
        combustion = (SingleWiebe if wiebe == "single" else DoubleWiebe)(**comb_kw)
    elif comb_kw or wiebe != "single":
        raise TypeError(
            f"Cylinder {name!r}: give the combustion options {sorted(comb_kw)} to the "
            f"combustion sub-model {type(combustion).__name__}, not to the cylinder"
        )
    if wall_heat is None:
        wall_heat = Woschni(**wall_kw)
    elif wall_kw:
        raise TypeError(
            f"Cylinder {name!r}: give the wall heat options {sorted(wall_kw)} to the "
            f"wall heat sub-model {type(wall_heat).__name__}, not to the cylinder"
        )
    for slot, model, base in (
        ("combustion", combustion, Combustion),
        ("wall_heat", wall_heat, WallHeatTransfer),
    ):
        if not isinstance(model, base):
            raise TypeError(
                f"Cylinder {name!r}: {slot} must be a {base.__name__} sub-model "
                f"(seatwin.components.cylinder_physics), got {model!r}"
            )
    return combustion, wall_heat


class Cylinder(Component):
    """Crank-angle resolved single-zone cylinder of a four-stroke engine, with replaceable
    combustion and wall heat transfer sub-models (:mod:`seatwin.components.cylinder_physics`).

    Ports
        ``flange`` (Flange): crankshaft angle phi [rad] and the torque; ``intake``, ``exhaust``
        (FluidPort): flows through the valves (m_flow > 0 into the cylinder); ``leak``
        (FluidPort, optional: unconnected = closed): a third flow path for a leakage orifice or
        blow-by, joined without mixing it into the valves' connections; ``heat_port``
        (HeatPort, optional: unconnected = adiabatic): heat into the gas at the gas
        temperature, an extra heat path beside the wall heat transfer; ``fuel_mass``
        (RealInput): fuel injected per cycle [kg/cycle]; ``crank_angle`` (RealOutput): theta
        [rad], the crank angle since this cylinder's firing TDC (feeds its valves); ``wall``
        (HeatPort, only with ``Woschni(wall_port=True)``): wall temperature and heat flow.

    States
        theta [rad] (crank angle, tied to the flange: phi = theta + firing_offset, omega =
        dtheta/dt), m [kg], T [K], xb [kg/kg] (burnt-gas mass fraction), and those of the
        sub-models (:class:`~.cylinder_physics.Woschni`: the combustion pressure rise dp_comb
        [Pa]); with ``energy_accounting`` the cumulative indicated work W_ind, wall heat
        Q_wall_total and fuel energy E_fuel [J], and the net mass [kg] and enthalpy [J] in
        through each port, M_intake, M_exhaust, M_leak, H_intake, H_exhaust, H_leak
        (per-cycle balances: difference over 4 pi).

    Equations (per unit time, omega = dtheta/dt)::

        V, dV/dtheta   slider crank (Heywood eq. 2.5), see slider_crank_volume
        p = m R(xb) T / V
        dm/dt              = sum_j m_j + m_fb
        d(m xb)/dt         = sum_j m_j xb_j + (1 + AFR_st) m_fb
        d(m u(T, xb))/dt   = sum_j m_j h_j + LHV m_fb - p dV/dtheta omega - Q_wall + Q_port
        flange.tau         = -p dV/dtheta
        m_fb = m_f dx_b/dtheta omega,   (x_b, dx_b/dtheta) = combustion.burn(...)
        (h_wall, Q_wall)   = wall_heat.heat(...)

    where j runs over intake, exhaust and leak, m_j h_j and m_j xb_j are upwind stream
    transports (:func:`enthalpy_flow`), Q_port = heat_port.Q_flow, u = h - R T with the
    medium's sensible enthalpy (zero at 298.15 K), so the chemical energy enters only as
    LHV m_fb. Burning m_fb of fuel turns AFR_st m_fb of air into (1 + AFR_st) m_fb of
    stoichiometric products (hence the composition source); rich mixtures (xb > 1) are outside
    the medium's range. The fuel's own sensible enthalpy and evaporation are neglected.

    Sub-models: ``combustion`` (default :class:`~.cylinder_physics.SingleWiebe`, or
    :class:`~.cylinder_physics.DoubleWiebe` with ``wiebe="double"``) and ``wall_heat``
    (default :class:`~.cylinder_physics.Woschni`). Their options may also be given to the
    cylinder as keywords when the sub-model is the default (``soc``, ``duration``,
    ``wiebe_m``, ``wiebe_a``, ``duration_fuel_exponent``, ``duration_reference_fuel``, the
    double-Wiebe ``premixed_*`` and ``diffusion_*``, ``combustion_smoothing``; ``woschni_C0``,
    ``C1_closed``, ``C1_gas_exchange``, ``C2``, ``heat_transfer_multiplier``,
    ``gas_exchange_start``, ``gas_exchange_end``, ``T_wall``, ``wall_heat_port``,
    ``woschni_combustion_term``, ``window_width``, ``theta_reset``). Every sub-model
    parameter is a parameter of the cylinder (``unit3.cyl.soc``). :meth:`with_submodels`
    rebuilds the cylinder with other sub-models; ``System.replace("unit3.cyl.combustion",
    DoubleWiebe())`` does it inside an engine.

    ``medium``: an engine-gas medium (default :class:`~.media.AirBurntGas`); a
    :class:`~.media.ConstantPropertyMedium` makes analytic checks exact. ``p_start``,
    ``T_start``, ``xb_start``: initial pressure [Pa] (fixed; the mass follows from it),
    temperature [K], burnt fraction. All angle parameters are crank angles [rad] from this
    cylinder's firing TDC.

    Parameters of the cylinder itself (symbolic; defaults generic): ``bore``, ``stroke`` [m],
    ``conrod_ratio``, ``compression_ratio`` [-], ``firing_offset`` [rad],
    ``lower_heating_value`` [J/kg] and ``stoichiometric_air_fuel_ratio`` [-] (defaults from the
    medium's fuel). Structural options: ``energy_accounting`` (flag), ``flow_eps`` [kg/s]
    (stream regularisation, the fluid library's ``M_FLOW_SMALL``).

    The crank angle theta is a state of the cylinder tied to the flange angle: the structural
    analysis differentiates phi = theta + firing_offset once (omega = der(theta) = der(phi)),
    and theta's value follows at initialisation from the crankshaft's angle.
    """

    submodels = ("combustion", "wall_heat")

    def __init__(
        self,
        name,
        medium=None,
        bore=0.5,
        stroke=0.6,
        conrod_ratio=0.25,
        compression_ratio=14.0,
        firing_offset=0.0,
        wiebe="single",
        lower_heating_value=None,
        stoichiometric_air_fuel_ratio=None,
        combustion: Combustion | None = None,
        wall_heat: WallHeatTransfer | None = None,
        energy_accounting=False,
        p_start=1.0e5,
        T_start=300.0,
        xb_start=0.0,
        flow_eps=M_FLOW_SMALL,
        **submodel_options,
    ):
        super().__init__(name)
        combustion, wall_heat = _default_submodels(
            name, wiebe, combustion, wall_heat, submodel_options
        )
        self.combustion, self.wall_heat = combustion, wall_heat
        med = AirBurntGas() if medium is None else medium
        self.medium = med
        self._arguments = dict(
            medium=medium, bore=bore, stroke=stroke, conrod_ratio=conrod_ratio,
            compression_ratio=compression_ratio, firing_offset=firing_offset,
            lower_heating_value=lower_heating_value,
            stoichiometric_air_fuel_ratio=stoichiometric_air_fuel_ratio,
            energy_accounting=energy_accounting, p_start=p_start, T_start=T_start,
            xb_start=xb_start, flow_eps=flow_eps,
        )  # fmt: skip
        fuel = getattr(med, "fuel", None) or Fuel()
        if lower_heating_value is None:
            lower_heating_value = fuel.lower_heating_value
        if stoichiometric_air_fuel_ratio is None:
            stoichiometric_air_fuel_ratio = getattr(
                med, "air_fuel_ratio_stoichiometric", fuel.stoichiometric_air_fuel_ratio()
            )
        # ---- parameters
        B = self.parameter("bore", bore, "m", "cylinder bore", bounds=(1e-3, None))
        S = self.parameter("stroke", stroke, "m", "piston stroke", bounds=(1e-3, None))
        lam = self.parameter(
            "conrod_ratio", conrod_ratio, "1", "crank radius / connecting-rod length", (1e-3, 0.9)
        )
        rc = self.parameter(
            "compression_ratio", compression_ratio, "1", "geometric compression ratio", (1.01, None)
        )
        offset = self.parameter(
            "firing_offset", firing_offset, "rad", "crankshaft angle of this cylinder's firing TDC"
        )
        lhv = self.parameter(
            "lower_heating_value", lower_heating_value, "J/kg", "fuel lower heating value",
            "(0, inf)",
        )  # fmt: skip
        afr = self.parameter(
            "stoichiometric_air_fuel_ratio",
            stoichiometric_air_fuel_ratio,
            "1",
            "stoichiometric air/fuel mass ratio of the fuel",
            "(0, inf)",
        )
        # ---- ports
        self.flange = self.add_port("flange", Flange, required=True)
        self.intake = self.add_port("intake", FluidPort)
        self.exhaust = self.add_port("exhaust", FluidPort)
        self.leak = self.add_port("leak", FluidPort)
        self.heat_port = self.add_port("heat_port", HeatPort)
        self.fuel_mass = self.add_port("fuel_mass", RealInput)
        self.crank_angle = self.add_port("crank_angle", RealOutput)
        # ---- states and variables
        Vd_num = math.pi / 4 * bore**2 * stroke
        V_guess = Vd_num * (0.5 + 1.0 / (compression_ratio - 1.0))
        m_guess = p_start * V_guess / (float(med.R(xb_start)) * T_start)
        theta = self.state("theta", 0.0, "rad", "crank angle since firing TDC", fixed=False)
        m = self.state("m", m_guess, "kg", "gas mass in the cylinder", fixed=False)
        T = self.state("T", T_start, "K", "gas temperature", nominal=1000.0)
        xb = self.state("xb", xb_start, "kg/kg", "burnt-gas mass fraction", nominal=1.0)
        p = self.algebraic("p", "Pa", "cylinder pressure", start=p_start, nominal=1e6, fixed=True)
        V = self.output("V", "m3", "cylinder volume", start=V_guess, nominal=V_guess)
        xcomb = self.output("burn_fraction", "1", "burnt fraction of this cycle's fuel")
        Qc = self.output("heat_release_rate", "W", "combustion heat release rate", nominal=1e6)
        fb = self.output(
            "fuel_burn_rate", "kg/s", "fuel burning rate m_f dx_b/dtheta omega", nominal=0.1
        )
        hw = self.output("h_wall", "W/(m2.K)", "wall heat transfer coefficient", nominal=1e3)
        Qw = self.output("Q_wall", "W", "heat flow from the gas to the walls", nominal=1e5)
        omega = self.der(theta)
        # ---- geometry
        Vgeo, dV = slider_crank_volume(theta, B, S, lam, rc)
        Vd = math.pi / 4.0 * B**2 * S
        self.equation(V, Vgeo, "slider-crank volume (Heywood eq. 2.5)")
        self.equation(self.flange.phi, theta + offset, "phi = theta + firing_offset")
        self.equation(self.flange.tau, -p * dV, "piston torque tau = -p dV/dtheta")
        self.equation(self.crank_angle.y, theta, "crank angle signal")
        R = med.R(xb)
        gas = CylinderGas(
            med, theta, omega, m, T, xb, p, V, dV, R, B, S, Vd, self.fuel_mass.u, None
        )
        # ---- combustion (sub-model)
        x_b, dx = combustion.burn(self, gas)
        m_fb = gas.fuel_mass * dx * omega  # fuel burning rate [kg/s]
        self.equation(xcomb, x_b, "burnt fraction (combustion sub-model)")
        self.equation(fb, m_fb, "fuel burning rate = m_f dx_b/dtheta omega")
        self.equation(Qc, lhv * fb, "heat release rate = LHV m_fb")
        gas.heat_release_rate = Qc
        # ---- thermodynamics
        u = med.u(T, xb)
        h = med.h(T, xb)
        cv = med.cv(T, xb)
        u_xb = ca.jacobian(u, xb)
        self.equation(p * V, m * R * T, "ideal gas p V = m R T")
        # ---- wall heat transfer (sub-model)
        h_wall, Q_wall = wall_heat.heat(self, gas)
        self.equation(hw, h_wall, "wall heat transfer coefficient (wall heat sub-model)")
        self.equation(Qw, Q_wall, "wall heat flow (wall heat sub-model)")
        if "wall" in self._ports:
            self.equation(self.wall.Q_flow, -Qw, "wall.Q_flow = -Q_wall")
        self.equation(self.heat_port.T, T, "heat_port.T = T")
        # ---- ports and balances
        mdot, Hdot, Xdot = 0.0, 0.0, 0.0
        H_port = {}
        for port in (self.intake, self.exhaust, self.leak):
            self.equation(port.p, p, f"{port.name}.p = p")
            self.equation(port.h_outflow, h, f"{port.name}.h_outflow = h(T, xb)")
            self.equation(port.xb_outflow, xb, f"{port.name}.xb_outflow = xb")
            H_port[port.name] = enthalpy_flow(port.m_flow, port.in_stream("h_outflow"), h, flow_eps)
            mdot = mdot + port.m_flow
            Hdot = Hdot + H_port[port.name]
            Xdot = Xdot + enthalpy_flow(port.m_flow, port.in_stream("xb_outflow"), xb, flow_eps)
        dm = self.der(m)
        self.equation(dm, mdot + m_fb, "mass balance")
        self.equation(m * self.der(xb) + xb * dm, Xdot + (1.0 + afr) * m_fb, "burnt-gas balance")
        self.equation(
            m * (cv * self.der(T) + u_xb * self.der(xb)) + u * dm,
            Hdot + Qc - p * dV * omega - Qw + self.heat_port.Q_flow,
            "energy balance d(m u)/dt = H_in + Q_comb - p dV/dt - Q_wall + heat_port.Q_flow",
        )
        if energy_accounting:
            W = self.state("W_ind", 0.0, "J", "cumulative indicated work (integral of p dV)")
            Qt = self.state("Q_wall_total", 0.0, "J", "cumulative heat from gas to walls")
            Ef = self.state("E_fuel", 0.0, "J", "cumulative fuel energy released")
            self.equation(self.der(W), p * dV * omega, "dW/dt = p dV/dt")
            self.equation(self.der(Qt), Qw, "dQ/dt = Q_wall")
            self.equation(self.der(Ef), Qc, "dE/dt = Q_comb")
            for port in (self.intake, self.exhaust, self.leak):
                M = self.state(
                    f"M_{port.name}", 0.0, "kg", f"cumulative mass in through {port.name}"
                )
                H = self.state(
                    f"H_{port.name}", 0.0, "J", f"cumulative enthalpy in through {port.name}"
                )
                self.equation(self.der(M), port.m_flow, f"dM/dt = {port.name}.m_flow")
                self.equation(self.der(H), H_port[port.name], f"dH/dt = {port.name} enthalpy flow")

    def with_submodels(self, **submodels) -> Cylinder:
        """A new cylinder like this one (same constructor arguments and sub-models) with the
        given sub-models replaced (``combustion=DoubleWiebe()``, ``wall_heat=Woschni(...)``),
        and every parameter it shares with this one at this one's value and provenance.

        Within a system use ``System.replace("unit3.cyl.combustion", DoubleWiebe())``, which
        calls this and puts the new cylinder in place (connections and exposed ports kept).
        The new cylinder is built from its constructor: equations changed on this one with
        :meth:`~seatwin.components.base.Component.substitute` are not carried over (swap the
        sub-models first, then substitute).
        """
        unknown = sorted(set(submodels) - set(self.submodels))
        if unknown:
            raise ValueError(
                f"cylinder {self.name!r} has no sub-model slot(s) {unknown}; its slots are "
                f"{list(self.submodels)}"
            )
        chosen = {slot: getattr(self, slot) for slot in self.submodels}
        chosen.update(submodels)
        new = type(self)(self.name, **self._arguments, **chosen)
        for pname, par in new._parameters.items():
            old = self._parameters.get(pname)
            if old is not None and old.unit == par.unit:
                par.value, par.provenance = old.value, old.provenance
        return new


class Valve(Component):
    """Poppet valve(s) of a cylinder: cam lift with lash and seat leakage, nozzle flow.

    Ports: ``port_a`` (cylinder side) and ``port_b`` (manifold side) FluidPorts; ``crank_angle``
    (RealInput): theta [rad] since the cylinder's firing TDC (connect the cylinder's output).

    Lift and area::

        psi     = event_angle(theta, opening, D),   D = closing - opening
        u       = clip(psi / D, 0, 1),  v = min(u, 1 - u)
        L_cam   = L_max sin^2(pi/2 min(v / r, 1))          (dwell cam, C1; r = 0.5: harmonic)
        L       = smooth_max_zero(L_cam - lash, delta) + leak_lift  (effective lift)
        A       = n_valves pi d L                                   (curtain area)
        A_eff   = Cd(L / d) A                                       (Cd over L/d, smooth table)

    **Lash** (valve clearance) is taken up by the cam before the valve moves: it lowers the lift
    by ``lash`` everywhere, so the peak lift is L_max - lash and the valve opens later and closes
    earlier than the cam events, each by  dpsi = (2 r D / pi) arcsin(sqrt(lash / L_max))  (from
    L_cam = lash; :func:`lash_event_shift`, inverse :func:`cam_events`); lash >= L_max keeps
    the valve shut (L = leak_lift). **Leakage** ("valve
    remained lift", seed paper Table 9) is a residual seat opening: with the valve closed
    L = leak_lift exactly (for lash >= delta) and the leak area is n_valves pi d leak_lift. Both
    are symbolic parameters, so one built engine serves every anomaly level. ``opening`` and
    ``closing`` are the cam events (zero cam lift) [rad from firing TDC]; give them so that with
    the nominal lash the effective events are the engine's valve timing.

    Flow: m_flow (a to b) = nozzle_mass_flow(p_a, T_a, p_b, T_b, A_eff, R, gamma, dp_linear)
    (:func:`seatwin.components.fluid.nozzle_mass_flow`: isentropic, choked, smooth reversal),
    with T on each side from the arriving enthalpy (:func:`temperature_from_enthalpy`) and R,
    gamma of the upstream side (C1 blend across |dp| < dp_linear). Isenthalpic: the enthalpy and
    burnt fraction leaving through one port are those arriving through the other.

    **Variable closing** (``closing_shift_input=True``): a RealInput ``closing_shift`` e [rad]
    lengthens the cam's dwell by e, so the closing ramp, and with it the seat closing, comes e
    later (e < 0: earlier) with the opening side and both ramps unchanged (:func:`cam_lift`).
    This is the lift of a variable inlet valve closing (VIC) system, which keeps the valve open
    longer at low load and closes it early (Miller timing) at high load (variable valve
    actuation: Heywood, Internal Combustion Engine Fundamentals, 2nd ed. 2018, ch. 6). Connect it
    to a schedule such as :class:`seatwin.components.signals.SmoothSchedule`.

    Constructor: ``medium``; ``cd_table`` = (L/d points, Cd values), default
    :data:`DEFAULT_CD_TABLE`; ``lift_smoothing`` delta [m] of the lash ramp;
    ``closing_shift_input`` adds the ``closing_shift`` port.
    """

    def __init__(
        self,
        name,
        medium=None,
        diameter=0.15,
        max_lift=0.04,
        opening=140.0 * DEG,
        closing=380.0 * DEG,
        lash=0.5e-3,
        leak_lift=0.0,
        n_valves=2.0,
        dp_linear=DP_LINEAR_DEFAULT,
        cd_table=DEFAULT_CD_TABLE,
        lift_smoothing=1.0e-5,
        ramp_fraction=0.5,
        closing_shift_input=False,
    ):
        super().__init__(name)
        med = AirBurntGas() if medium is None else medium
        self.medium = med
        d = self.parameter("diameter", diameter, "m", "valve (inner seat) diameter", (1e-4, None))
        Lmax = self.parameter("max_lift", max_lift, "m", "maximum cam lift", (0.0, None))
        th_o = self.parameter("opening", opening, "rad", "cam opening angle (from firing TDC)")
        th_c = self.parameter("closing", closing, "rad", "cam closing angle (from firing TDC)")
        lash_ = self.parameter(
            "lash", lash, "m", "valve lash (clearance) taken up by the cam", (0, None)
        )
        leak = self.parameter(
            "leak_lift", leak_lift, "m", "residual seat opening (leakage)", (0, None)
        )
        n = self.parameter("n_valves", n_valves, "1", "number of valves in parallel", (0.0, None))
        ramp = self.parameter(
            "ramp_fraction",
            ramp_fraction,
            "1",
            "share of the cam event in each lift ramp (0.5: harmonic cam, no dwell)",
            (1e-3, 0.5),
        )
        dl = self.parameter("dp_linear", dp_linear, "Pa", "laminarised flow region", (1e-6, None))
        self.port_a = self.add_port("port_a", FluidPort)
        self.port_b = self.add_port("port_b", FluidPort)
        self.crank_angle = self.add_port("crank_angle", RealInput)
        shift = 0.0
        if closing_shift_input:
            self.closing_shift = self.add_port("closing_shift", RealInput)
            shift = self.closing_shift.u
        L = self.output("lift", "m", "effective valve lift", nominal=max_lift)
        A = self.output("area", "m2", "geometric flow (curtain) area of all valves", nominal=1e-2)
        Ae = self.output("effective_area", "m2", "Cd times curtain area", nominal=1e-2)
        mf = self.output("m_flow", "kg/s", "mass flow from port_a to port_b")
        # ---- lift
        lift = valve_lift(
            self.crank_angle.u, th_o, th_c, Lmax, lash_, leak, lift_smoothing, ramp, shift
        )
        self.equation(L, lift, "effective lift (cam - lash, + leak)")
        self.equation(A, n * math.pi * d * L, "curtain area n pi d L")
        cd = smooth_table(L / d, cd_table[0], cd_table[1])
        self.equation(Ae, cd * A, "effective area Cd(L/d) A")
        # ---- flow
        pa, pb = self.port_a.p, self.port_b.p
        h_a, x_a = self.port_a.in_stream("h_outflow"), self.port_a.in_stream("xb_outflow")
        h_b, x_b = self.port_b.in_stream("h_outflow"), self.port_b.in_stream("xb_outflow")
        T_a = temperature_from_enthalpy(med, h_a, x_a)
        T_b = temperature_from_enthalpy(med, h_b, x_b)
        wa = smoothstep(0.5 * ((pa - pb) / dl + 1.0))  # 1: a upstream, 0: b upstream
        R_up = wa * med.R(x_a) + (1.0 - wa) * med.R(x_b)
        g_up = wa * med.gamma(T_a, x_a) + (1.0 - wa) * med.gamma(T_b, x_b)
        self.equation(mf, nozzle_mass_flow(pa, T_a, pb, T_b, Ae, R_up, g_up, dl), "nozzle flow")
        self.equation(self.port_a.m_flow, mf, "port_a.m_flow = m_flow")
        self.equation(self.port_a.m_flow + self.port_b.m_flow, 0.0, "mass conservation")
        self.equation(self.port_a.h_outflow, h_b, "isenthalpic a")
        self.equation(self.port_b.h_outflow, h_a, "isenthalpic b")
        self.equation(self.port_a.xb_outflow, x_b, "composition a")
        self.equation(self.port_b.xb_outflow, x_a, "composition b")


class FuelInjection(Component):
    """Fuel rack position to fuel mass per cycle and cylinder, and the engine fuel flow.

    m_f = k_f smooth_max_zero(rack - rack_offset, delta)  [kg/cycle per cylinder]
    m_dot_fuel = n_cyl m_f |omega| / (4 pi)               [kg/s] (one injection per 720 deg)

    Ports: ``rack`` (RealInput, 0-1), ``fuel_mass`` (RealOutput, kg/cycle); with
    ``with_flow=True`` also ``speed`` (RealInput, crank speed omega [rad/s]) and ``fuel_flow``
    (RealOutput, kg/s, the FOC numerator). Parameters: ``rack_gain`` k_f [kg/cycle per unit rack],
    ``rack_offset`` [-] (rack position of zero delivery), ``n_cylinders`` [-]. ``smoothing``
    delta [-] of the zero-delivery corner.
    """

    def __init__(
        self, name, rack_gain=3.0e-3, rack_offset=0.0, n_cylinders=1.0, with_flow=True,
        smoothing=1.0e-3,
    ):  # fmt: skip
        super().__init__(name)
        kf = self.parameter("rack_gain", rack_gain, "kg", "fuel per cycle per unit rack", (0, None))
        r0 = self.parameter("rack_offset", rack_offset, "1", "rack position of zero delivery")
        self.rack = self.add_port("rack", RealInput)
        self.fuel_mass = self.add_port("fuel_mass", RealOutput)
        mf = self.output("m_fuel", "kg", "fuel mass per cycle and cylinder", nominal=rack_gain)
        self.equation(mf, kf * smooth_max_zero(self.rack.u - r0, smoothing), "rack to fuel map")
        self.equation(self.fuel_mass.y, mf, "fuel mass signal")
        if with_flow:
            nc = self.parameter("n_cylinders", n_cylinders, "1", "number of cylinders", (0, None))
            self.speed = self.add_port("speed", RealInput)
            self.fuel_flow = self.add_port("fuel_flow", RealOutput)
            w = self.speed.u
            self.equation(
                self.fuel_flow.y,
                nc * mf * ca.sqrt(w * w + 1e-6) / CYCLE_ANGLE,
                "fuel flow = n_cyl m_f omega / (4 pi)",
            )


class Crankshaft(Component):
    """Engine crankshaft: inertia, friction (a replaceable sub-model) and the generator load.

    J domega/dt = flange.tau + flange_b.tau - tau_friction - tau_load,  dphi/dt = omega
    tau_friction = FMEP V_d n_cyl / (4 pi) tanh(omega / omega_s)  (friction work FMEP V_d n_cyl
    per 720 deg, opposing the rotation, smooth at rest)
    FMEP = friction.fmep(crank, p_max, c_m),  c_m = S |omega| / pi
    (default :class:`~.cylinder_physics.ChenFlynn`: A + B p_max + C c_m + D c_m^2, Chen & Flynn
    1965; its ``fmep_A`` ... ``fmep_D`` may be given to the crankshaft as keywords)

    Ports: ``flange`` (to the cylinders: their torques sum in the connection), ``flange_b``
    (optional, e.g. a flexible coupling to a generator inertia), ``speed`` (RealOutput, omega
    [rad/s]); ``load_torque`` (RealInput [N m]) with ``load_input=True``, else the parameter
    ``load_torque``; ``p_max`` (RealInput [Pa]) with ``pmax_input=True``, else the parameter
    ``p_max`` (peak pressure is a per-cycle quantity: feed a measured or previous-cycle value).
    ``omega_s`` [rad/s]: regularisation speed of the friction sign. ``friction``: the friction
    sub-model (:class:`~.cylinder_physics.Friction`); :meth:`with_submodels` rebuilds the
    crankshaft with another, ``System.replace("crank.friction", ...)`` does it in a system.
    """

    submodels = ("friction",)

    def __init__(
        self,
        name,
        J=1000.0,
        n_cylinders=1.0,
        bore=0.5,
        stroke=0.6,
        fmep_A=None,
        fmep_B=None,
        fmep_C=None,
        fmep_D=None,
        p_max=150e5,
        load_torque=0.0,
        load_input=False,
        pmax_input=False,
        w_start=50.0,
        phi_start=0.0,
        w_fixed=True,
        omega_s=1.0,
        friction: Friction | None = None,
    ):
        super().__init__(name)
        chen = {
            k: v
            for k, v in (("fmep_A", fmep_A), ("fmep_B", fmep_B), ("fmep_C", fmep_C),
                         ("fmep_D", fmep_D))
            if v is not None
        }  # fmt: skip
        if friction is None:
            friction = ChenFlynn(**chen)
        elif chen:
            raise TypeError(
                f"Crankshaft {name!r}: give {sorted(chen)} to the friction sub-model "
                f"{type(friction).__name__}, not to the crankshaft"
            )
        if not isinstance(friction, Friction):
            raise TypeError(f"Crankshaft {name!r}: friction must be a Friction, got {friction!r}")
        self.friction = friction
        self._arguments = dict(
            J=J, n_cylinders=n_cylinders, bore=bore, stroke=stroke, p_max=p_max,
            load_torque=load_torque, load_input=load_input, pmax_input=pmax_input,
            w_start=w_start, phi_start=phi_start, w_fixed=w_fixed, omega_s=omega_s,
        )  # fmt: skip
        J_ = self.parameter("J", J, "kg.m2", "moment of inertia of the engine", "(0, inf)")
        nc = self.parameter("n_cylinders", n_cylinders, "1", "number of cylinders", (0.0, None))
        B = self.parameter("bore", bore, "m", "cylinder bore", (1e-3, None))
        S = self.parameter("stroke", stroke, "m", "piston stroke", (1e-3, None))
        self.flange = self.add_port("flange", Flange)
        self.flange_b = self.add_port("flange_b", Flange)
        self.speed = self.add_port("speed", RealOutput)
        if load_input:
            self.load_torque = self.add_port("load_torque", RealInput)
            tl = self.load_torque.u
        else:
            tl = self.parameter("load_torque", load_torque, "N.m", "generator load torque")
        if pmax_input:
            self.p_max = self.add_port("p_max", RealInput)
            pm = self.p_max.u
        else:
            pm = self.parameter(
                "p_max", p_max, "Pa", "peak cylinder pressure for friction", (0, None)
            )
        phi = self.state("phi", phi_start, "rad", "crankshaft angle", fixed=True)
        w = self.state("w", w_start, "rad/s", "crankshaft angular speed", fixed=w_fixed)
        fm = self.output("fmep", "Pa", "friction mean effective pressure", nominal=1e5)
        tf = self.output("tau_friction", "N.m", "friction torque", nominal=1e3)
        c_m = S * ca.sqrt(w * w + 1e-6) / math.pi
        self.equation(fm, friction.fmep(self, pm, c_m), "FMEP (friction sub-model)")
        Vd = math.pi / 4.0 * B**2 * S
        self.equation(tf, fm * Vd * nc / CYCLE_ANGLE * ca.tanh(w / omega_s), "friction torque")
        self.equation(self.flange.phi, phi, "flange.phi = phi")
        self.equation(self.flange_b.phi, phi, "flange_b.phi = phi")
        self.equation(self.der(phi), w, "dphi/dt = w")
        self.equation(
            J_ * self.der(w),
            self.flange.tau + self.flange_b.tau - tf - tl,
            "J dw/dt = sum of torques",
        )
        self.equation(self.speed.y, w, "speed signal")

    def with_submodels(self, friction: Friction) -> Crankshaft:
        """A new crankshaft like this one with another friction sub-model; parameters it shares
        with this one keep this one's values and provenance."""
        new = type(self)(self.name, **self._arguments, friction=friction)
        for pname, par in new._parameters.items():
            old = self._parameters.get(pname)
            if old is not None and old.unit == par.unit:
                par.value, par.provenance = old.value, old.provenance
        return new
