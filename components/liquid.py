"""Incompressible thermo-fluid library: liquid circuits (cooling water, sea water, lube oil).

Modelled on Modelica.Thermal.FluidHeatFlow (MSL 4.0) and the liquid parts of Modelica.Fluid:

- connector :class:`LiquidPort`: pressure ``p`` [Pa] (potential), mass flow ``m_flow`` [kg/s]
  into the component (flow), ``h_outflow`` [J/kg] enthalpy of the liquid leaving (stream);
- public partial models in the style of Modelica's Interfaces packages:
  :class:`PartialLiquid` (medium and helpers), :class:`TwoPort` (two ports, one mass flow from
  a to b, dp = p_a - p_b, the medium temperature T, and the energy treatment: static
  (isenthalpic) or a lumped mass of liquid), :class:`PartialVolume` (ports at one pressure,
  storage of energy);
- parts: :class:`Boundary`, :class:`MassFlowSource`, :class:`PressureReference`,
  :class:`MixingVolume`, :class:`OpenTank`, :class:`Pipe` (simple or Darcy-Weisbach friction,
  static head, heat port), :class:`Pump` (head-flow curve, affinity laws, speed from a flange or a
  signal), :class:`FlowSource` (imposed volume flow), :class:`Valve` (opening signal, linear or
  equal-percentage), :class:`CheckValve`, :class:`ThreeWayValve`, :class:`ThermostaticValve`,
  :class:`HeatExchanger` (liquid-liquid, counter-flow epsilon-NTU), :class:`PressureSensor`,
  :class:`TemperatureSensor`, :class:`MassFlowSensor`, :class:`VolumeFlowSensor`.

Conventions. The liquid is incompressible: every two-port passes the mass flow it receives
(port_a.m_flow + port_b.m_flow = 0), and a volume flow is V = m_flow / rho(T) with the medium
temperature T of the element. Enthalpy flows through a port are upwind, with the smooth positive
and negative parts of the port flow (pos(m) = (m + sqrt(m^2 + m_small^2)) / 2, neg = m - pos) as
in :mod:`seatwin.components.fluid`, so energy is conserved to round-off across every connection
in either flow direction. Media: :mod:`seatwin.components.liquid_media`.

Size (about 1,000 lines): the incompressible component library, one class per part, all built on
the public partial models above (PartialLiquid, TwoPort, PartialVolume), as
Modelica.Thermal.FluidHeatFlow keeps its parts in one package.
"""

from __future__ import annotations

import math

import casadi as ca

from .base import Component
from .connectors import Connector, ConnectorVariable, Flange, HeatPort, RealInput, RealOutput
from .liquid_media import LiquidMedium

G_N = 9.80665  #: standard gravity [m/s2]
M_FLOW_SMALL = 1e-5  #: default regularisation mass flow [kg/s]


class LiquidPort(Connector):
    """Port of a liquid circuit.

    ``p`` [Pa] pressure (potential); ``m_flow`` [kg/s] mass flow into the component (flow);
    ``h_outflow`` [J/kg] specific enthalpy of the liquid leaving through the port (stream).
    """

    domain = "liquid"
    variables = (
        ConnectorVariable("p", "potential", "Pa", "pressure", nominal=1e5, start=1e5),
        ConnectorVariable("m_flow", "flow", "kg/s", "mass flow rate into the component"),
        ConnectorVariable("h_outflow", "stream", "J/kg", "enthalpy of outflowing liquid", 1e5),
    )


def pos(m, eps):
    """Smooth positive part (m + sqrt(m^2 + eps^2)) / 2 [kg/s]."""
    return 0.5 * (m + ca.sqrt(m * m + eps * eps))


def neg(m, eps):
    """Smooth negative part m - pos(m) [kg/s]."""
    return 0.5 * (m - ca.sqrt(m * m + eps * eps))


def forward_weight(m, eps):
    """Smooth direction weight (1 + tanh(m / eps)) / 2 [-]: 1 for forward flow, 0 for reverse."""
    return 0.5 * (1.0 + ca.tanh(m / eps))


def signed_square(x, eps):
    """x |x| regularised as x sqrt(x^2 + eps^2): odd, C-infinity, within (eps/x)^2/2 of x|x|."""
    return x * ca.sqrt(x * x + eps * eps)


def smooth_abs(x, eps):
    """|x| regularised as sqrt(x^2 + eps^2) - eps (0 at x = 0, C-infinity)."""
    return ca.sqrt(x * x + eps * eps) - eps


def _check_medium(medium, where):
    if not isinstance(medium, LiquidMedium):
        raise TypeError(
            f"{where}: the medium must be a liquid from seatwin.components.liquid_media "
            f"(FreshWater, SeaWater, LubricatingOil, ConstantLiquid), got {medium!r}"
        )
    return medium


# ---------------------------------------------------------------------- partial models
class PartialLiquid(Component):
    """Partial: a component holding a liquid ``medium`` (an
    :class:`~seatwin.components.liquid_media.LiquidMedium`) and the regularisation flow
    ``m_flow_small`` [kg/s] of its upwind weights."""

    def __init__(self, name, medium, m_flow_small=M_FLOW_SMALL):
        super().__init__(name)
        self.medium = _check_medium(medium, f"{type(self).__name__} {name!r}")
        self.m_small = self.parameter(
            "m_flow_small", m_flow_small, "kg/s", "regularisation of flow reversal", (1e-300, None)
        )

    def _temperature_of(self, name, h, T_start, description, output=False):
        """Temperature [K] defined by medium.h(T) = h (explicit for cp constant); an algebraic
        variable, or a reported output with ``output=True``."""
        if output:
            T = self.output(name, "K", description, T_start, 300.0)
        else:
            T = self.algebraic(name, "K", description, T_start, 300.0)
        self.equation(self.medium.h(T), h, f"h({name}) = h")
        return T

    def _enthalpy_flow(self, port, h_own):
        """Upwind enthalpy flow into the component through ``port`` [W]."""
        m = port.m_flow
        return pos(m, self.m_small) * port.in_stream("h_outflow") + neg(m, self.m_small) * h_own


class TwoPort(PartialLiquid):
    """Partial: two liquid ports and one mass flow (Modelica.Thermal.FluidHeatFlow.Interfaces.
    Partials.TwoPort).

        m_flow = port_a.m_flow = -port_b.m_flow   [kg/s], from a to b
        dp = port_a.p - port_b.p                  [Pa]
        V_flow = m_flow / rho(T)                  [m3/s]

    ``T`` [K] is the medium temperature. Subclasses write the momentum relation (dp as a function
    of the flow) and call one of:

    - :meth:`static_energy` (no storage, ``m = 0`` in FluidHeatFlow): the liquid passes
      unchanged, port_b.h_outflow = inStream(port_a.h) + dh and
      port_a.h_outflow = inStream(port_b.h) - dh (dh a potential-energy change, 0 by default);
      T is the temperature of the liquid arriving from upstream (smooth blend of both sides);
    - :meth:`lumped_energy` (mass ``M`` > 0 of liquid at one temperature T, a state):
      M cv(T) dT/dt = H_a + H_b + Q, both ports leave at h(T) (T is also the outlet temperature).
    """

    def __init__(
        self,
        name,
        medium,
        m_flow_small=M_FLOW_SMALL,
        T_start=293.15,
        m_flow_start=0.0,
        dp_start=0.0,
    ):
        super().__init__(name, medium, m_flow_small)
        self.T_start = T_start
        self.port_a = self.add_port("port_a", LiquidPort, required=True)
        self.port_b = self.add_port("port_b", LiquidPort, required=True)
        self.m_flow = self.algebraic(
            "m_flow",
            "kg/s",
            "mass flow from port_a to port_b",
            m_flow_start,
            abs(m_flow_start) or 1,
        )
        self.dp = self.algebraic(
            "dp", "Pa", "pressure difference port_a.p - port_b.p", dp_start, abs(dp_start) or 1e5
        )
        self.equation(self.m_flow, self.port_a.m_flow, "m_flow = port_a.m_flow")
        self.equation(self.port_a.m_flow + self.port_b.m_flow, 0.0, "mass balance (no storage)")
        self.equation(self.dp, self.port_a.p - self.port_b.p, "dp = p_a - p_b")

    def static_energy(self, dh=0.0):
        """No storage: isenthalpic transport (plus ``dh`` [J/kg] from a to b)."""
        ha, hb = self.port_a.in_stream("h_outflow"), self.port_b.in_stream("h_outflow")
        self.equation(self.port_b.h_outflow, ha + dh, "port_b.h_outflow = inStream(h_a) + dh")
        self.equation(self.port_a.h_outflow, hb - dh, "port_a.h_outflow = inStream(h_b) - dh")
        w = forward_weight(self.m_flow, self.m_small)
        T = self._temperature_of(
            "T", w * ha + (1 - w) * hb, self.T_start, "temperature of the liquid flowing"
        )
        self.T = T
        self._volume_flow()
        return T

    def lumped_energy(self, M, Q=0.0, T_fixed=True):
        """Liquid mass ``M`` [kg] (an expression) at one temperature T; ``Q`` [W] heat into it."""
        T = self.state("T", self.T_start, "K", "medium temperature", fixed=T_fixed, nominal=300.0)
        self.T = T
        h = self.medium.h(T)
        self.equation(self.port_a.h_outflow, h, "port_a.h_outflow = h(T)")
        self.equation(self.port_b.h_outflow, h, "port_b.h_outflow = h(T)")
        H = self._enthalpy_flow(self.port_a, h) + self._enthalpy_flow(self.port_b, h)
        self.equation(M * self.medium.cv(T) * self.der(T), H + Q, "M cv dT/dt = H_a + H_b + Q")
        self._volume_flow()
        return T

    def _volume_flow(self):
        V = self.algebraic("V_flow", "m3/s", "volume flow from port_a to port_b")
        self.equation(V * self.medium.density(self.T), self.m_flow, "V_flow rho = m_flow")
        self.V_flow = V


class PartialVolume(PartialLiquid):
    """Partial: ``n_ports`` liquid ports ``port_1 … port_n`` at the pressure ``p`` of the volume
    (plus per-port pressure terms of subclasses) and the energy of the stored liquid, with an
    optional ``heat_port`` (unconnected: adiabatic). Subclasses give the mass balance.

        H = sum_i pos(m_i) inStream(h_i) + neg(m_i) h(T),  every port leaves at h(T)
    """

    def __init__(self, name, medium, n_ports=2, m_flow_small=M_FLOW_SMALL, T_start=293.15):
        super().__init__(name, medium, m_flow_small)
        if n_ports < 1:
            raise ValueError(f"{type(self).__name__} {name!r}: n_ports must be >= 1")
        self.liquid_ports = [self.add_port(f"port_{i + 1}", LiquidPort) for i in range(n_ports)]
        for i, port in enumerate(self.liquid_ports):
            setattr(self, f"port_{i + 1}", port)
        self.heat_port = self.add_port("heat_port", HeatPort)
        self.T_start = T_start

    def _enthalpy_in(self, h_own):
        return sum(self._enthalpy_flow(p, h_own) for p in self.liquid_ports)

    def _mass_in(self):
        return sum(p.m_flow for p in self.liquid_ports)


# ---------------------------------------------------------------------- boundaries
class Boundary(PartialLiquid):
    """Pressure-temperature boundary (an ambient, a sea chest): port.p = p, leaving at h(T)
    (Modelica.Thermal.FluidHeatFlow.Sources.Ambient, Modelica.Fluid.Sources.Boundary_pT)."""

    def __init__(self, name, medium, p=1.01325e5, T=293.15):
        super().__init__(name, medium)
        p_ = self.parameter("p", p, "Pa", "boundary pressure")
        T_ = self.parameter("T", T, "K", "temperature of the liquid leaving", (0.0, None))
        self.port = self.add_port("port", LiquidPort, required=True)
        self.equation(self.port.p, p_, "port.p = p")
        self.equation(self.port.h_outflow, self.medium.h(T_), "port.h_outflow = h(T)")


class MassFlowSource(PartialLiquid):
    """Prescribed mass flow into the circuit: port.m_flow = -m_flow [kg/s], leaving at h(T).

    With ``use_input=True`` the flow is the RealInput ``m_flow_in`` [kg/s]."""

    def __init__(self, name, medium, m_flow=0.0, T=293.15, use_input=False):
        super().__init__(name, medium)
        if use_input:
            self.m_flow_in = self.add_port("m_flow_in", RealInput)
            m = self.m_flow_in.u
        else:
            m = self.parameter("m_flow", m_flow, "kg/s", "mass flow delivered")
        T_ = self.parameter("T", T, "K", "temperature of the liquid delivered", (0.0, None))
        self.port = self.add_port("port", LiquidPort, required=True)
        self.equation(self.port.m_flow, -m, "port.m_flow = -m_flow")
        self.equation(self.port.h_outflow, self.medium.h(T_), "port.h_outflow = h(T)")


class PressureReference(PartialLiquid):
    """Sets the pressure of a closed circuit at its node (an expansion tank's static pressure;
    Modelica.Thermal.FluidHeatFlow.Sources.AbsolutePressure): port.p = p. It takes part in no
    balance: the liquid leaving through it is the liquid arriving (h_outflow = inStream(h)),
    and its flow is zero wherever the circuit's own mass balances determine the flows (in a
    closed incompressible loop they leave exactly the pressure level free)."""

    def __init__(self, name, medium, p=2e5):
        super().__init__(name, medium)
        p_ = self.parameter("p", p, "Pa", "pressure at the node")
        self.port = self.add_port("port", LiquidPort, required=True)
        self.equation(self.port.p, p_, "port.p = p")
        self.equation(self.port.h_outflow, self.port.in_stream("h_outflow"), "passes the node's h")


# ---------------------------------------------------------------------- volumes
class MixingVolume(PartialVolume):
    """Rigid volume ``V`` [m3] full of liquid, ports at one pressure (a mixing node with storage,
    a jacket, a header):

        0 = sum_i m_i                        (incompressible, rigid: mass M = rho(T_start) V)
        M cv(T) dT/dt = H + Q
        port_i.p = p,   port_i.h_outflow = h(T)

    The pressure ``p`` is an unknown fixed by the circuit (one :class:`PressureReference` per
    closed circuit). State ``T`` [K] (``T_fixed`` start). Variables ``p`` [Pa], ``M`` (parameter
    ``M`` [kg] computed from V and the start temperature's density).
    """

    def __init__(
        self, name, medium, V=1e-3, n_ports=2, T_start=293.15, T_fixed=True, m_flow_small=1e-5
    ):
        super().__init__(name, medium, n_ports, m_flow_small, T_start)
        M = self.parameter(
            "M", float(medium.density(T_start)) * V, "kg", "liquid mass (rho(T_start) V)", (0, None)
        )
        p = self.algebraic("p", "Pa", "pressure of the volume", 2e5, 1e5)
        T = self.state("T", T_start, "K", "temperature of the liquid", fixed=T_fixed, nominal=300.0)
        h = self.medium.h(T)
        for port in self.liquid_ports:
            self.equation(port.p, p, f"{port.name}.p = p")
            self.equation(port.h_outflow, h, f"{port.name}.h_outflow = h(T)")
        self.equation(self._mass_in(), 0.0, "mass balance: sum of port flows = 0")
        self.equation(
            M * self.medium.cv(T) * self.der(T),
            self._enthalpy_in(h) + self.heat_port.Q_flow,
            "energy balance M cv dT/dt = H + Q",
        )
        self.equation(self.heat_port.T, T, "heat_port.T = T")


class OpenTank(PartialVolume):
    """Open tank of cross area ``A`` [m2] under ``p_ambient`` [Pa], ports at the bottom
    (Modelica.Thermal.FluidHeatFlow.Components.OpenTank; with ``port_diameters`` the port model of
    Modelica.Fluid.Vessels.OpenTank):

        dm/dt = sum_i m_i,   dU/dt = H + Q,   U = m u(T),   level = m / (rho(T) A)
        port_i.p = p_ambient + m g / A  [+ k_i m_i |m_i| / (2 A_i^2)]

    States ``m`` [kg] and ``U`` [J]; variables ``level`` [m], ``T`` [K]. With port diameters d_i
    the port pressure has the Modelica.Fluid loss terms: A_i = pi d_i^2 / 4, k = (zeta_in - 1 +
    (A_i/A)^2) pen / rho into the tank and (zeta_out + 1 - (A_i/A)^2) / (pen rho) out of it
    (blended over ``m_flow_small``), and the enthalpy flow carries the kinetic energy
    m_i v_i^2 / 2, v_i = m_i / (rho A_i). A port at ``port_heights[i]`` h_i sees the static
    pressure p_ambient + rho g max(level - h_i, 0); the penetration pen = regStep(level - h_i -
    0.1 d_i, 1, 1e-3, 0.1 d_i) throttles the outflow as the level reaches the port; a port above
    the surface is a check valve (inflow at the surface pressure, outflow closed), blended in by a
    smooth step of width 3e-7 m just above the port (Modelica.Fluid.Vessels.BaseClasses.
    PartialLumpedVessel's port model, with its events made smooth).
    ``height`` [m] is the tank height (a parameter for reference; the level is not limited).
    """

    def __init__(
        self,
        name,
        medium,
        A=1.0,
        height=1.0,
        level_start=0.5,
        T_start=293.15,
        p_ambient=1.01325e5,
        g=G_N,
        n_ports=1,
        port_diameters=None,
        zeta_in=1.04,
        zeta_out=0.5,
        m_flow_small=1e-5,
        port_heights=None,
    ):
        super().__init__(name, medium, n_ports, m_flow_small, T_start)
        A_ = self.parameter("A", A, "m2", "cross area", (1e-12, None))
        self.parameter("height", height, "m", "tank height", (0.0, None))
        pa = self.parameter("p_ambient", p_ambient, "Pa", "pressure above the surface")
        g_ = self.parameter("g", g, "m/s2", "gravity", (0.0, None))
        rho0 = float(medium.density(T_start))
        m = self.state("m", rho0 * A * level_start, "kg", "liquid mass", nominal=max(rho0 * A, 1.0))
        U = self.state(
            "U",
            rho0 * A * level_start * float(medium.u(T_start)),
            "J",
            "internal energy of the liquid",
            nominal=max(abs(rho0 * A * level_start * float(medium.u(T_start))), 1.0),
        )
        T = self.algebraic("T", "K", "temperature of the liquid", T_start, 300.0)
        level = self.output("level", "m", "liquid level", level_start, max(level_start, 1.0))
        # U = m u(T), with the mass bounded below by m_s = 1e-6 kg (smoothly, exact to
        # (m_s/m)^2) so that T stays defined as a tank runs empty
        m_pos = 0.5 * (m + ca.sqrt(m * m + 1e-12))
        self.equation(U, m_pos * self.medium.u(T), "U = m u(T)")
        H_c = self.output("H", "J", "enthalpy of the liquid, m h(T) (equal to U for a liquid)")
        self.equation(H_c, m * self.medium.h(T), "H = m h(T)")
        self.equation(level * self.medium.density(T) * A_, m, "level = m / (rho A)")
        p_static = pa + m * g_ / A_
        h = self.medium.h(T)
        H = 0.0  # enthalpy flow into the tank [W]
        for i, port in enumerate(self.liquid_ports):
            mi = port.m_flow
            self.equation(port.h_outflow, h, f"{port.name}.h_outflow = h(T)")
            if port_diameters is None:
                self.equation(port.p, p_static, f"{port.name}.p = p_ambient + m g / A")
                H = H + self._enthalpy_flow(port, h)
                continue
            d = self.parameter(
                f"port_diameter_{i + 1}", port_diameters[i], "m", "port diameter", (1e-9, None)
            )
            zi = self.parameter(f"zeta_in_{i + 1}", zeta_in, "1", "loss coefficient into tank")
            zo = self.parameter(f"zeta_out_{i + 1}", zeta_out, "1", "loss coefficient out of tank")
            Ai = math.pi / 4 * d * d
            rho = self.medium.density(T)
            r2 = (Ai / A_) ** 2
            hi = self.parameter(
                f"port_height_{i + 1}", (port_heights or [0.0] * n_ports)[i], "m",
                "port height above the bottom", (0.0, None),
            )  # fmt: skip
            # static pressure at the port (the surface's when the port is above it)
            ps = pa + rho * g_ * ca.fmax(level - hi, 0.0)
            # Modelica.Fluid's penetration: the outflow is throttled as the level reaches the
            # port (regStep over 0.1 d above it), so that a vessel can run empty
            x = (level - hi - 0.1 * d) / (0.1 * d)
            xc = ca.fmin(ca.fmax(x, -1.0), 1.0)
            pen = (1 + 1e-3) / 2 + (1 - 1e-3) / 4 * xc * (3 - xc * xc)
            w = forward_weight(mi, self.m_small)
            k = (w * (zi - 1 + r2) * pen + (1 - w) * (zo + 1 - r2) / pen) / rho
            p_regular = ps + k * signed_square(mi, self.m_small) / (2 * Ai * Ai)
            # a port above the surface takes inflow at the surface pressure and lets (almost)
            # nothing out: a check valve, conductance G_in = 100 kg/(s Pa) inwards (0.4 Pa at
            # 40 kg/s) and G_out = 1e-7 kg/(s Pa) outwards (5e-4 kg/s at 5 kPa)
            p_dry = ps + mi * (w / 100.0 + (1 - w) / 1e-7)
            # submerged: 1 above the port; the smooth step lies just above the port (centre
            # 1e-6 m, width 3e-7 m) so that the port is closed (to 0.5 %) when the level
            # reaches it, as Modelica.Fluid's switch at level = port height
            sub = forward_weight(level - hi - 1e-6, 3e-7)
            self.equation(port.p, sub * p_regular + (1 - sub) * p_dry, f"{port.name}.p: port")
            v = mi / (rho * Ai)
            H = H + self._enthalpy_flow(port, h) + mi * v * v / 2
        self.equation(self.der(m), self._mass_in(), "mass balance dm/dt = sum m_i")
        self.equation(self.der(U), H + self.heat_port.Q_flow, "energy balance dU/dt = H + Q")
        self.equation(self.heat_port.T, T, "heat_port.T = T")


# ---------------------------------------------------------------------- pipes and valves
def simple_friction(V, dp_laminar, V_laminar, dp_nominal, V_nominal):
    """Pressure drop [Pa] of Modelica.Thermal.FluidHeatFlow's simple friction, V [m3/s]:

        dp = (dp_lam / V_lam) V + k sign(V) max(|V| - V_lam, 0)^2,
        k = (dp_nom - dp_lam V_nom / V_lam) / (V_nom - V_lam)^2

    linear below V_lam, quadratic above it; C1 everywhere.
    """
    k = (dp_nominal - dp_laminar * V_nominal / V_laminar) / (V_nominal - V_laminar) ** 2
    excess = ca.fmax(ca.fabs(V) - V_laminar, 0.0)
    return dp_laminar / V_laminar * V + k * ca.sign(V) * excess * excess


def colebrook_reynolds(lambda2, roughness_ratio):
    """Re [-] from lambda2 = lambda Re^2 [-] by Colebrook-White, explicit in this form:
    Re = -2 sqrt(lambda2) log10(2.51 / sqrt(lambda2) + 0.27 roughness / D)."""
    s = ca.sqrt(lambda2)
    return -2.0 * s * ca.log10(2.51 / s + 0.27 * roughness_ratio)


def darcy_mass_flow(dp, rho, mu, L, D, roughness, dp_small=1.0):
    """Mass flow [kg/s] through a straight pipe for the friction pressure drop ``dp`` [Pa].

    The wall friction of Modelica.Fluid.Pipes.BaseClasses.WallFriction.Detailed, written as m(dp):
    lambda2 = |dp| 2 D^3 rho / (L mu^2); laminar Re = lambda2 / 64 up to Re1 =
    (745 exp(1 if roughness/D <= 0.0065 else 0.0065/(roughness/D)))^0.97, turbulent
    Re from Colebrook-White (:func:`colebrook_reynolds`) from Re2 = 4000; between them a cubic
    Hermite in (log10 lambda2, log10 Re) with the slopes of both laws; m = sign(dp) (pi D/4) mu Re.
    Within ``dp_small`` [Pa] of zero the relation is replaced by the C1 cubic through the origin
    with the value and slope at dp_small (regularised flow reversal).
    """
    Delta = roughness / D
    Re1 = (745.0 * math.exp(1.0 if Delta <= 0.0065 else 0.0065 / Delta)) ** 0.97
    Re2 = 4000.0
    lam2_1 = 64.0 * Re1
    # lambda2 at Re2 on the turbulent branch: invert Colebrook for lambda at Re2 (numerically,
    # once, at build time: it does not depend on the state)
    lam = 0.03
    for _ in range(60):
        lam = (-2.0 * math.log10(2.51 / (Re2 * math.sqrt(lam)) + Delta / 3.7)) ** -2
    lam2_2 = lam * Re2 * Re2
    x1, x2 = math.log10(lam2_1), math.log10(lam2_2)
    y1, y2 = math.log10(Re1), math.log10(Re2)
    # slope of the turbulent branch dlogRe/dlogLambda2 at lam2_2
    eps = 1e-6
    re_p = float(colebrook_reynolds(lam2_2 * (1 + eps), Delta))
    re_m = float(colebrook_reynolds(lam2_2 * (1 - eps), Delta))
    d2 = (math.log10(re_p) - math.log10(re_m)) / (math.log10(1 + eps) - math.log10(1 - eps))

    def reynolds(lambda2):
        x = ca.log10(lambda2)
        t = (x - x1) / (x2 - x1)
        hx = x2 - x1
        h00, h10 = 2 * t**3 - 3 * t**2 + 1, t**3 - 2 * t**2 + t
        h01, h11 = -2 * t**3 + 3 * t**2, t**3 - t**2
        y_tr = h00 * y1 + h10 * hx * 1.0 + h01 * y2 + h11 * hx * d2
        re_tr = 10.0**y_tr
        lam_re = lambda2 / 64.0
        turb = colebrook_reynolds(lambda2, Delta)
        return ca.if_else(lambda2 <= lam2_1, lam_re, ca.if_else(lambda2 >= lam2_2, turb, re_tr))

    c = 2.0 * D**3 * rho / (L * mu * mu)
    area_mu = math.pi * D / 4.0 * mu

    def m_of(dp_abs):
        return area_mu * reynolds(c * dp_abs)

    # C1 cubic m = a dp + b dp^3 for |dp| < dp_small, matching value and slope at dp_small
    m_s = m_of(dp_small)
    hh = 1e-6 * dp_small
    slope = (m_of(dp_small + hh) - m_of(dp_small - hh)) / (2 * hh)
    a = (3 * m_s - slope * dp_small) / (2 * dp_small)
    b = (slope * dp_small - m_s) / (2 * dp_small**3)
    small = a * dp + b * dp**3
    big = ca.sign(dp) * m_of(ca.fmax(ca.fabs(dp), dp_small))
    return ca.if_else(ca.fabs(dp) < dp_small, small, big)


class Pipe(TwoPort):
    """Pipe with friction, static head and (with a stored mass) a heat port.

        dp = dp_friction(V_flow) + rho g h_g        (h_g: outlet height above the inlet [m])

    Friction, by ``friction``:

    - ``"simple"`` (Modelica.Thermal.FluidHeatFlow's): :func:`simple_friction` with
      ``dp_laminar`` [Pa] at ``V_flow_laminar`` [m3/s] and ``dp_nominal`` at ``V_flow_nominal``;
    - ``"darcy"`` (Modelica.Fluid's detailed wall friction): :func:`darcy_mass_flow` with
      ``length``, ``diameter``, ``roughness`` [m] and the medium's viscosity at T.

    Energy: with ``V`` [m3] > 0 the pipe holds M = rho(T_start) V of liquid at the medium
    temperature T (a state, ``T_start``; the heat port, when connected, is at T and its heat goes
    into the liquid: M cv dT/dt = H_a + H_b + Q); with V = 0 it is static (isenthalpic plus the
    potential energy -g h_g from a to b, as Modelica.Fluid's static pipe) and has no heat port.
    ``M`` can be given directly instead of V (FluidHeatFlow's parameter m [kg]).
    """

    def __init__(
        self,
        name,
        medium,
        V=0.0,
        M=None,
        friction="simple",
        dp_laminar=0.1,
        V_flow_laminar=0.1,
        dp_nominal=1.0,
        V_flow_nominal=1.0,
        length=1.0,
        diameter=0.1,
        roughness=2.5e-5,
        h_g=0.0,
        g=G_N,
        T_start=293.15,
        T_fixed=True,
        m_flow_small=M_FLOW_SMALL,
        dp_small=1.0,
        m_flow_start=0.0,
    ):
        super().__init__(name, medium, m_flow_small, T_start, m_flow_start)
        mass = float(M) if M is not None else float(medium.density(T_start)) * V
        hg = self.parameter("h_g", h_g, "m", "height of port_b above port_a")
        g_ = self.parameter("g", g, "m/s2", "gravity", (0.0, None))
        if mass > 0:
            M_ = self.parameter("M", mass, "kg", "liquid mass in the pipe", (1e-300, None))
            self.heat_port = self.add_port("heat_port", HeatPort)
            T = self.lumped_energy(M_, self.heat_port.Q_flow, T_fixed)
            self.equation(self.heat_port.T, T, "heat_port.T = T")
        else:
            T = self.static_energy(-g_ * hg)
        rho = self.medium.density(T)
        static = rho * g_ * hg
        if friction == "simple":
            dpl = self.parameter("dp_laminar", dp_laminar, "Pa", "laminar pressure drop", (0, None))
            Vl = self.parameter("V_flow_laminar", V_flow_laminar, "m3/s", "laminar flow", (0, None))
            dpn = self.parameter("dp_nominal", dp_nominal, "Pa", "nominal pressure drop", (0, None))
            Vn = self.parameter("V_flow_nominal", V_flow_nominal, "m3/s", "nominal flow", (0, None))
            self.equation(
                self.dp, simple_friction(self.V_flow, dpl, Vl, dpn, Vn) + static, "dp = friction"
            )
        elif friction == "darcy":
            # geometry as constructor options: the Colebrook transition is built from them
            self.length, self.diameter, self.roughness = length, diameter, roughness
            m = darcy_mass_flow(
                self.dp - static, rho, self.medium.viscosity(T), length, diameter, roughness,
                dp_small,
            )  # fmt: skip
            self.equation(self.m_flow, m, "m_flow = detailed wall friction(dp - rho g h_g)")
        else:
            raise ValueError(f"Pipe {name!r}: friction must be 'simple' or 'darcy'")


class Valve(TwoPort):
    """Control valve with an opening signal y in [0, 1] (Modelica.Thermal.FluidHeatFlow.
    Components.Valve):

        dp = dp_nominal (rho / rho_nominal) (V / Kv(y)) |V / Kv(y)|
        Kv(y) = Kv1 (kv0 + (1 - kv0) y)          linear
        Kv(y) = Kv1 kv0^(1 - y)                  equal percentage ("exponential")

    ``Kv1`` [m3/s] the flow at dp_nominal [Pa] fully open, ``kv0`` [-] the leakage ratio
    (Kv(0)/Kv1), y clipped to [0, 1]. Static (isenthalpic). Port ``opening`` (RealInput).
    """

    def __init__(
        self,
        name,
        medium,
        Kv1=1.0,
        dp_nominal=1e5,
        rho_nominal=None,
        kv0=0.01,
        characteristic="linear",
        m_flow_small=M_FLOW_SMALL,
        T_start=293.15,
        m_flow_start=0.0,
    ):
        super().__init__(name, medium, m_flow_small, T_start, m_flow_start)
        if characteristic not in ("linear", "exponential"):
            raise ValueError(f"Valve {name!r}: characteristic must be 'linear' or 'exponential'")
        rho_n = float(medium.density(T_start)) if rho_nominal is None else rho_nominal
        K = self.parameter("Kv1", Kv1, "m3/s", "flow fully open at dp_nominal", (1e-300, None))
        dpn = self.parameter("dp_nominal", dp_nominal, "Pa", "nominal pressure drop", (0, None))
        rn = self.parameter("rho_nominal", rho_n, "kg/m3", "nominal density", (1e-300, None))
        k0 = self.parameter("kv0", kv0, "1", "leakage ratio Kv(0)/Kv1", (1e-12, 1.0))
        self.opening = self.add_port("opening", RealInput)
        T = self.static_energy()
        y = ca.fmin(ca.fmax(self.opening.u, 0.0), 1.0)
        Kv = K * (k0 + (1 - k0) * y) if characteristic == "linear" else K * k0 ** (1 - y)
        x = self.V_flow / Kv
        V_small = self.m_small / rn / K
        self.equation(
            self.dp,
            dpn * self.medium.density(T) / rn * signed_square(x, V_small),
            "dp = dp_n rho/rho_n (V/Kv)|V/Kv|",
        )


class CheckValve(TwoPort):
    """One-way valve: V = G dp for dp > 0, a leakage V = G_leak dp for dp < 0, blended over
    ``dp_small`` [Pa]: V = ((G + G_leak) dp + (G - G_leak) (sqrt(dp^2 + dp_s^2) - dp_s)) / 2.

    ``G`` [m3/(s Pa)] forward conductance, ``G_leak`` [m3/(s Pa)] backward (Modelica.Thermal.
    FluidHeatFlow.Components.OneWayValve's piecewise-linear curve, without its event). Static.
    """

    def __init__(
        self, name, medium, G=1.8e-5, G_leak=2e-12, dp_small=1.0, m_flow_small=M_FLOW_SMALL
    ):
        super().__init__(name, medium, m_flow_small)
        G_ = self.parameter("G", G, "m3/(s.Pa)", "forward conductance", (0.0, None))
        Gl = self.parameter("G_leak", G_leak, "m3/(s.Pa)", "backward leakage", (0.0, None))
        ds = self.parameter("dp_small", dp_small, "Pa", "width of the blend", (1e-300, None))
        self.static_energy()
        dp = self.dp
        self.equation(
            self.V_flow,
            0.5 * ((G_ + Gl) * dp + (G_ - Gl) * smooth_abs(dp, ds)),
            "V = G dp forward, G_leak dp backward",
        )


class ThreeWayValve(PartialLiquid):
    """Three-way valve: from the common port ``port_1`` to ``port_2`` with opening y and to
    ``port_3`` with 1 - y (a diverting valve; with the flows reversed, a mixing valve):

        p_1 - p_k = dp_nominal (rho / rho_nominal) (V_k / Kv_k) |V_k / Kv_k|,  k = 2, 3
        Kv_2 = Kv1 (kv0 + (1 - kv0) y),   Kv_3 = Kv1 (kv0 + (1 - kv0)(1 - y))
        m_1 + m_2 + m_3 = 0,   h_out,k = sum_(j != k) pos(m_j) inStream(h_j) / sum_(j != k) pos(m_j)

    (the stream mixing of a connection; ideal mixing, no storage). V_k = -m_k / rho(T) with T the
    temperature of the mixture. ``opening`` is a RealInput unless a subclass sets y.
    """

    def __init__(
        self,
        name,
        medium,
        Kv1=0.1,
        dp_nominal=1e4,
        rho_nominal=None,
        kv0=0.01,
        m_flow_small=M_FLOW_SMALL,
        T_start=293.15,
        opening_input=True,
    ):
        super().__init__(name, medium, m_flow_small)
        rho_n = float(medium.density(T_start)) if rho_nominal is None else rho_nominal
        self._K = self.parameter(
            "Kv1", Kv1, "m3/s", "flow of an open path at dp_nominal", (0, None)
        )
        self._dpn = self.parameter(
            "dp_nominal", dp_nominal, "Pa", "nominal pressure drop", (0, None)
        )
        self._rn = self.parameter("rho_nominal", rho_n, "kg/m3", "nominal density", (1e-300, None))
        self._k0 = self.parameter("kv0", kv0, "1", "leakage ratio", (1e-12, 1.0))
        self.port_1 = self.add_port("port_1", LiquidPort, required=True)
        self.port_2 = self.add_port("port_2", LiquidPort, required=True)
        self.port_3 = self.add_port("port_3", LiquidPort, required=True)
        ports = (self.port_1, self.port_2, self.port_3)
        self.equation(sum(p.m_flow for p in ports), 0.0, "mass balance")
        ms = self.m_small
        for k, out in enumerate(ports):
            others = [p for j, p in enumerate(ports) if j != k]
            w = [pos(p.m_flow, ms) for p in others]
            mix = sum(wi * p.in_stream("h_outflow") for wi, p in zip(w, others, strict=True))
            self.equation(out.h_outflow, mix / sum(w), f"{out.name}.h_outflow = mixing")
        wall = [pos(p.m_flow, ms) for p in ports]
        h_mix = sum(wi * p.in_stream("h_outflow") for wi, p in zip(wall, ports, strict=True))
        self.T = self._temperature_of(
            "T", h_mix / sum(wall), T_start, "temperature of the mixture", output=True
        )
        if opening_input:
            self.opening = self.add_port("opening", RealInput)
            self._paths(self.opening.u)

    def _paths(self, opening):
        """The two valve paths for the opening signal ``opening`` [-] (clipped to [0, 1])."""
        y = self.output("y", "1", "opening towards port_2")
        self.equation(y, ca.fmin(ca.fmax(opening, 0.0), 1.0), "y = clip(opening, 0, 1)")
        K, k0, rn = self._K, self._k0, self._rn
        rho = self.medium.density(self.T)
        for port, frac in ((self.port_2, y), (self.port_3, 1 - y)):
            Kv = K * (k0 + (1 - k0) * frac)
            x = -port.m_flow / rho / Kv
            self.equation(
                self.port_1.p - port.p,
                self._dpn * rho / rn * signed_square(x, self.m_small / rn / K),
                f"p_1 - {port.name}.p = valve law",
            )


class ThermostaticValve(ThreeWayValve):
    """Thermostatic three-way valve with a wax element sensing the liquid at ``port_1``
    (a mixing valve: port_2 from the cooler, port_3 from the bypass, port_1 to the consumers;
    or a diverting valve sensing its inlet):

        tau dT_e/dt = T_1 - T_e,   y = s((T_e - T_low) / (T_high - T_low))

    T_1 the temperature of the liquid at port_1 (leaving it as a mixer, arriving as a diverter),
    s the C1 smoothstep 3x^2 - 2x^3 on x clipped to [0, 1]: fully to port_3 (bypass) below
    ``T_low`` [K], fully to port_2 (cooler) above ``T_high`` [K], proportional between (the
    characteristic of a wax thermostat, e.g. a 10 K band). ``tau`` [s] the element's time
    constant. State ``T_element`` [K], starting at ``T_start``.
    """

    def __init__(
        self,
        name,
        medium,
        T_low=305.15,
        T_high=315.15,
        tau=10.0,
        Kv1=0.1,
        dp_nominal=1e4,
        rho_nominal=None,
        kv0=0.01,
        m_flow_small=M_FLOW_SMALL,
        T_start=310.15,
    ):
        super().__init__(
            name, medium, Kv1, dp_nominal, rho_nominal, kv0, m_flow_small, T_start, False
        )
        lo = self.parameter("T_low", T_low, "K", "element temperature: all to port_3", (0, None))
        hi = self.parameter("T_high", T_high, "K", "element temperature: all to port_2", (0, None))
        tau_ = self.parameter("tau", tau, "s", "element time constant", (1e-300, None))
        Te = self.state("T_element", T_start, "K", "wax element temperature", nominal=300.0)
        # the mixture of the entering streams is the liquid at port_1 (leaving it as a mixer,
        # arriving through it as a diverter)
        self.equation(tau_ * self.der(Te), self.T - Te, "tau dT_e/dt = T_1 - T_e")
        x = ca.fmin(ca.fmax((Te - lo) / (hi - lo), 0.0), 1.0)
        self._paths(x * x * (3 - 2 * x))


# ---------------------------------------------------------------------- pumps
class Pump(TwoPort):
    """Centrifugal pump: pressure rise from a head-flow curve and the affinity laws.

        r = w / w_nominal,   V = V_flow (from a to b)
        dp_pump = p_b - p_a = c0 r |r| + c1 |r| V + c2 V |V|       [Pa]
        tau w = dp_pump V / eta                                    (shaft torque from the flange)

    The curve at nominal speed is dp(V) = c0 + c1 V + c2 V^2; the affinity laws (Gülich,
    *Centrifugal Pumps*, 3rd ed. 2014, §3.4: V ∝ n, dp ∝ n^2) scale it to any speed.
    :meth:`curve_from_points` gives (c0, c1, c2) through the shut-off, nominal and maximum-flow
    points of a data sheet; Modelica.Thermal.FluidHeatFlow.Sources.IdealPump is c0 = dp0,
    c1 = -dp0/V0, c2 = 0. The speed comes from the ``flange`` (w = dphi/dt) or, with
    ``speed_input=True``, from the RealInput ``speed`` [rad/s]. |r| and V|V| are regularised
    (``r_small``, ``m_flow_small``). Static: the liquid passes at unchanged enthalpy (the
    hydraulic power is taken as lost to the circuit, as in FluidHeatFlow). ``eta`` [-] the
    pump efficiency for the shaft power. Outputs ``dp_pump`` [Pa], ``power`` [W] (shaft).
    ``m_flow_start`` [kg/s] the flow guess, by default where the curve gives half its shut-off
    rise (a circuit in series with the pump shares the guess).
    """

    def __init__(
        self,
        name,
        medium,
        c0=2.0,
        c1=-1.0,
        c2=0.0,
        w_nominal=1.0,
        eta=1.0,
        speed_input=False,
        r_small=1e-6,
        m_flow_small=M_FLOW_SMALL,
        T_start=293.15,
        m_flow_start=None,
    ):
        if m_flow_start is None:
            m_flow_start = float(medium.density(T_start)) * _mid_curve_flow(c0, c1, c2)
        super().__init__(name, medium, m_flow_small, T_start, m_flow_start)
        c0_ = self.parameter("c0", c0, "Pa", "shut-off pressure rise at nominal speed")
        c1_ = self.parameter("c1", c1, "Pa.s/m3", "linear coefficient of the curve")
        c2_ = self.parameter("c2", c2, "Pa.s2/m6", "quadratic coefficient of the curve")
        wn = self.parameter("w_nominal", w_nominal, "rad/s", "nominal speed", (1e-300, None))
        eta_ = self.parameter("eta", eta, "1", "pump efficiency", (1e-6, 1.0))
        rs = self.parameter("r_small", r_small, "1", "speed-ratio regularisation", (1e-300, None))
        w = self.algebraic("w", "rad/s", "pump speed")
        if speed_input:
            self.speed = self.add_port("speed", RealInput)
            self.equation(w, self.speed.u, "w = speed")
        else:
            self.flange = self.add_port("flange", Flange, required=True)
            self.equation(w, self.der(self.flange.phi), "w = dphi/dt")
        self.static_energy()
        r = w / wn
        V = self.V_flow
        Vs = self.m_small / float(medium.density(T_start))
        dpp = self.output("dp_pump", "Pa", "pressure rise p_b - p_a")
        absr = ca.sqrt(r * r + rs * rs)
        self.equation(
            dpp, c0_ * r * absr + c1_ * absr * V + c2_ * signed_square(V, Vs), "pump curve"
        )
        self.equation(self.dp, -dpp, "dp = -dp_pump")
        P = self.output("power", "W", "shaft power dp_pump V / eta")
        self.equation(P, dpp * V / eta_, "P = dp V / eta")
        if not speed_input:
            wsm = rs * wn
            self.equation(self.flange.tau, P * w / (w * w + wsm * wsm), "tau w = P")

    @staticmethod
    def curve_from_points(dp_shutoff, V_nominal, dp_nominal, V_max):
        """(c0, c1, c2) of dp(V) = c0 + c1 V + c2 V^2 through (0, dp_shutoff),
        (V_nominal, dp_nominal) and (V_max, 0) [Pa, m3/s]."""
        import numpy as np

        A = np.array([[V_nominal, V_nominal**2], [V_max, V_max**2]])
        b = np.array([dp_nominal - dp_shutoff, -dp_shutoff])
        c1, c2 = np.linalg.solve(A, b)
        return float(dp_shutoff), float(c1), float(c2)


def _mid_curve_flow(c0, c1, c2) -> float:
    """Volume flow [m3/s] where the curve c0 + c1 V + c2 V^2 gives half the shut-off rise (the
    pump's default flow guess: its connected circuit starts from a flow, not from rest, where
    the quadratic losses have no slope); 0 when the curve has no such point."""
    import numpy as np

    roots = np.roots([c2, c1, 0.5 * c0]) if c2 != 0.0 else ([-0.5 * c0 / c1] if c1 else [])
    positive = [float(r.real) for r in np.atleast_1d(roots) if abs(r.imag) < 1e-12 and r.real > 0]
    return min(positive) if positive else 0.0


class FlowSource(TwoPort):
    """Imposed volume flow from a to b (a positive-displacement pump or
    Modelica.Thermal.FluidHeatFlow.Sources.VolumeFlow): V_flow = V [m3/s], from the parameter
    ``V_flow_set`` or, with ``use_input=True``, the RealInput ``V_flow_in``; the pressure rise is
    whatever the circuit needs (output ``dp_pump`` = p_b - p_a [Pa]). Static."""

    def __init__(self, name, medium, V_flow=1e-3, use_input=False, m_flow_small=M_FLOW_SMALL):
        super().__init__(name, medium, m_flow_small)
        if use_input:
            self.V_flow_in = self.add_port("V_flow_in", RealInput)
            Vset = self.V_flow_in.u
        else:
            Vset = self.parameter("V_flow_set", V_flow, "m3/s", "volume flow delivered")
        self.static_energy()
        self.equation(self.V_flow, Vset, "V_flow = V_set")
        dpp = self.output("dp_pump", "Pa", "pressure rise p_b - p_a")
        self.equation(dpp, -self.dp, "dp_pump = p_b - p_a")


# ---------------------------------------------------------------------- heat exchanger
def counterflow_heat_rate(UA, C1, C2):
    """eps C_min [W/K] of a counter-flow exchanger (Incropera & DeWitt, Table 11.3; see
    :func:`seatwin.components.fluid.counterflow_heat_rate`, used here)."""
    from .fluid import counterflow_heat_rate as _q

    return _q(UA, C1, C2)


class HeatExchanger(PartialLiquid):
    """Liquid-liquid counter-flow heat exchanger (a plate or shell-and-tube cooler), no storage:

        Q = eps(NTU, Cr) C_min (T_1,in - T_2,in)      (from stream 1 to stream 2) [W]
        C_i = cp_i(T_i,in) sqrt(m_i^2 + m_s^2),   UA = UA_nominal (C-weighted flow ratio)^n
        h_out,1 = h_in,1 - Q m_1 / (m_1^2 + m_s^2),   h_out,2 = h_in,2 + Q m_2 / (m_2^2 + m_s^2)
        dp_i = dp_nominal,i (m_i / m_nominal,i) sqrt(m_i^2 + m_s^2) / m_nominal,i  (quadratic)

    Stream 1: ``port_a1`` → ``port_b1`` (``medium_1``), stream 2: ``port_a2`` → ``port_b2``
    (``medium_2``). The inlet temperatures are those of the liquid arriving upstream (blended
    smoothly over the flow direction). UA varies with the flows as
    UA = UA_nominal ((m_1/m_n1)^(-n) + (m_2/m_n2)^(-n))^-1 · 2 with exponent n = ``UA_exponent``
    (0.65-0.8 for plate exchangers; 0 gives a constant UA); Incropera & DeWitt, *Fundamentals of
    Heat and Mass Transfer*, 6th ed., §11.4 (epsilon-NTU). Energy is conserved exactly up to
    (m_s/m)^2. Outputs ``Q_flow`` [W], ``T_in_1``, ``T_in_2`` [K], ``effectiveness`` [-].
    """

    def __init__(
        self,
        name,
        medium_1,
        medium_2=None,
        UA_nominal=1e4,
        m_flow_nominal_1=1.0,
        m_flow_nominal_2=1.0,
        dp_nominal_1=2e4,
        dp_nominal_2=2e4,
        UA_exponent=0.0,
        m_flow_small=M_FLOW_SMALL,
        T_start_1=320.0,
        T_start_2=300.0,
    ):
        super().__init__(name, medium_1, m_flow_small)
        medium_2 = _check_medium(medium_2 or medium_1, f"HeatExchanger {name!r}")
        self.medium_2 = medium_2
        UA = self.parameter(
            "UA_nominal", UA_nominal, "W/K", "conductance at nominal flows", (0, None)
        )
        mn1 = self.parameter(
            "m_flow_nominal_1", m_flow_nominal_1, "kg/s", "stream 1 nominal", (1e-300, None)
        )
        mn2 = self.parameter(
            "m_flow_nominal_2", m_flow_nominal_2, "kg/s", "stream 2 nominal", (1e-300, None)
        )
        dp1 = self.parameter(
            "dp_nominal_1", dp_nominal_1, "Pa", "stream 1 drop at nominal", (0, None)
        )
        dp2 = self.parameter(
            "dp_nominal_2", dp_nominal_2, "Pa", "stream 2 drop at nominal", (0, None)
        )
        n = self.parameter("UA_exponent", UA_exponent, "1", "flow exponent of UA", (0.0, 2.0))
        ms = self.m_small
        self.port_a1 = self.add_port("port_a1", LiquidPort, required=True)
        self.port_b1 = self.add_port("port_b1", LiquidPort, required=True)
        self.port_a2 = self.add_port("port_a2", LiquidPort, required=True)
        self.port_b2 = self.add_port("port_b2", LiquidPort, required=True)
        Q = self.output("Q_flow", "W", "heat from stream 1 to stream 2")
        eff = self.output("effectiveness", "1", "Q / (C_min (T_1,in - T_2,in))")
        streams = []
        for i, (a, b, med, T0_, mn, dpn) in enumerate(
            (
                (self.port_a1, self.port_b1, medium_1, T_start_1, mn1, dp1),
                (self.port_a2, self.port_b2, medium_2, T_start_2, mn2, dp2),
            ),
            start=1,
        ):
            m = self.algebraic(
                f"m_flow_{i}",
                "kg/s",
                f"stream {i} flow from a to b",
                (m_flow_nominal_1, m_flow_nominal_2)[i - 1],
            )
            self.equation(m, a.m_flow, f"m_flow_{i} = port_a{i}.m_flow")
            self.equation(a.m_flow + b.m_flow, 0.0, f"stream {i} mass balance")
            self.equation(
                a.p - b.p, dpn * signed_square(m / mn, ms / mn), f"stream {i} quadratic loss"
            )
            wf = forward_weight(m, ms)
            h_in = wf * a.in_stream("h_outflow") + (1 - wf) * b.in_stream("h_outflow")
            T_in = self.algebraic(f"T_in_{i}", "K", f"inlet temperature of stream {i}", T0_, 300.0)
            self.equation(med.h(T_in), h_in, f"h(T_in_{i}) = inlet enthalpy")
            C = med.cp(T_in) * ca.sqrt(m * m + ms * ms)
            streams.append((a, b, m, T_in, C, mn))
        (a1, b1, m1, T1, C1, _), (a2, b2, m2, T2, C2, _) = streams
        r1 = ca.sqrt(m1 * m1 + ms * ms) / mn1
        r2 = ca.sqrt(m2 * m2 + ms * ms) / mn2
        UA_eff = UA * 2.0 / (ca.exp(-n * ca.log(r1)) + ca.exp(-n * ca.log(r2)))
        rate = counterflow_heat_rate(UA_eff, C1, C2)
        self.equation(Q, rate * (T1 - T2), "Q = eps C_min (T_1,in - T_2,in)")
        self.equation(eff, rate / ca.fmin(C1, C2), "effectiveness")
        g1 = Q * m1 / (m1 * m1 + ms * ms)
        g2 = Q * m2 / (m2 * m2 + ms * ms)
        self.equation(b1.h_outflow, a1.in_stream("h_outflow") - g1, "port_b1.h_outflow")
        self.equation(a1.h_outflow, b1.in_stream("h_outflow") + g1, "port_a1.h_outflow")
        self.equation(b2.h_outflow, a2.in_stream("h_outflow") + g2, "port_b2.h_outflow")
        self.equation(a2.h_outflow, b2.in_stream("h_outflow") - g2, "port_a2.h_outflow")


# ---------------------------------------------------------------------- sensors
class PressureSensor(PartialLiquid):
    """Ideal pressure sensor: p = port.p [Pa] on the RealOutput ``p``; no flow."""

    def __init__(self, name, medium):
        super().__init__(name, medium)
        self.port = self.add_port("port", LiquidPort, required=True)
        self.p = self.add_port("p", RealOutput)
        self.equation(self.port.m_flow, 0.0, "no flow")
        self.equation(self.port.h_outflow, self.port.in_stream("h_outflow"), "no effect on h")
        self.equation(self.p.y, self.port.p, "p = port.p")


class TemperatureSensor(PartialLiquid):
    """Ideal temperature sensor: T [K] of the liquid arriving at the port, medium.h(T) =
    inStream(h), on the RealOutput ``T``; no flow."""

    def __init__(self, name, medium, T_start=300.0):
        super().__init__(name, medium)
        self.port = self.add_port("port", LiquidPort, required=True)
        self.T = self.add_port("T", RealOutput)
        self.equation(self.port.m_flow, 0.0, "no flow")
        self.equation(self.port.h_outflow, self.port.in_stream("h_outflow"), "no effect on h")
        T = self._temperature_of("T_liquid", self.port.in_stream("h_outflow"), T_start, "T")
        self.equation(self.T.y, T, "T = T(inStream(h))")


class MassFlowSensor(TwoPort):
    """Ideal mass-flow sensor in line (no pressure drop, isenthalpic): m_flow [kg/s] from a to b
    on the RealOutput ``m_flow_out``."""

    def __init__(self, name, medium, m_flow_small=M_FLOW_SMALL):
        super().__init__(name, medium, m_flow_small)
        self.static_energy()
        self.equation(self.dp, 0.0, "no pressure drop")
        self.m_flow_out = self.add_port("m_flow_out", RealOutput)
        self.equation(self.m_flow_out.y, self.m_flow, "output = m_flow")


class VolumeFlowSensor(TwoPort):
    """Ideal volume-flow sensor in line: V_flow = m_flow / rho(T) [m3/s] on ``V_flow_out``."""

    def __init__(self, name, medium, m_flow_small=M_FLOW_SMALL):
        super().__init__(name, medium, m_flow_small)
        self.static_energy()
        self.equation(self.dp, 0.0, "no pressure drop")
        self.V_flow_out = self.add_port("V_flow_out", RealOutput)
        self.equation(self.V_flow_out.y, self.V_flow, "output = V_flow")
