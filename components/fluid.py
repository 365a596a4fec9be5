"""Thermo-fluid components of gas (and liquid) systems: Modelica.Fluid analogues.

Conventions: pressure p [Pa], temperature T [K], mass flow m_flow [kg/s] positive *into* the
component through a port, specific enthalpy h [J/kg] (the medium's sensible enthalpy, zero at
298.15 K, see :mod:`seatwin.components.media`), burnt-gas mass fraction xb [kg/kg]. Every
component takes its medium as a constructor argument (structural, like a Modelica
``replaceable package Medium``): any object with the :class:`~seatwin.components.media.ThermoMedium`
interface (``R, cp, h, u, gamma``) for gases, or :class:`ConstantPropertyLiquid` (``cp, h,
density``) for liquids where no gas property is needed (sources, losses, heat exchangers).

Stream connectors (Modelica Language Specification 3.5, sec. 15.2): each port carries the
enthalpy and composition the fluid *would* have when leaving through it (``h_outflow``,
``xb_outflow``); ``port.in_stream(...)`` is what arrives. Storage components weight them by the
flow direction with the smooth positive / negative parts of the port mass flow::

    pos(m) = (m + sqrt(m^2 + m_small^2)) / 2,   neg(m) = m - pos(m)
    H = pos(m) inStream(h) + neg(m) h_own       (enthalpy flow into the component)

``pos(m) + neg(m) = m`` exactly and ``pos(m) + neg(-m) = 0``, so the enthalpy one component
loses through a connection is exactly what the other gains: mass, energy and burnt-gas mass are
conserved to round-off by construction, for any flow direction and at zero flow.

Size (about 1,100 lines): one library of gas components over private helpers that every one of
them uses (the symbolic medium, the regularised |m|, the stream weights, the two-port base and
its quadratic loss); split by component, those helpers would become a public interface of
their own. The liquid-side components are in :mod:`seatwin.components.liquid`.

Contents
--------
Pure functions:
  :func:`nozzle_mass_flow` (isentropic nozzle with choking and a C1 flow reversal),
  :func:`critical_pressure_ratio`, :func:`counterflow_effectiveness`,
  :func:`counterflow_heat_rate`.
Media: :class:`ConstantPropertyLiquid` (coolants: fresh water, sea water, oil).
Boundaries: :class:`Ambient` (p, T, xb given), :class:`MassFlowSource` (m_flow, T, xb given).
Storage: :class:`Volume` (plenum: mass, internal energy and burnt mass; wall heat port).
Flow elements (no storage): :class:`Restriction` (compressible orifice), :class:`QuadraticLoss`
(air filter, cooler core), :class:`HeatExchanger` (effectiveness-NTU cooler, with alias
:data:`ChargeAirCooler`).
Composite: :class:`Pipe` (finite-volume pipe, a Composite of Volumes and Restrictions).

Sources: J. B. Heywood, *Internal Combustion Engine Fundamentals*, McGraw-Hill 1988, App. C
(nozzle flow) and ch. 6; F. P. Incropera, D. P. DeWitt et al., *Fundamentals of Heat and Mass
Transfer*, 6th ed., Wiley 2007, sec. 11.4 (effectiveness-NTU); Modelica Standard Library 4.0,
``Modelica.Fluid`` (Sources.Boundary_pT, Sources.MassFlowSource_T, Vessels.ClosedVolume,
Fittings, Pipes.DynamicPipe with a staggered grid).

Size (about 1,100 lines): the gas-side component library, one class per component, all built on
the shared stream-connector helpers (the fluid component and two-port bases, the symbolic
medium, the inflow-temperature and loss equations), as Modelica.Fluid keeps its parts in one
package.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .base import Component, ModelDefinitionError
from .composite import Composite
from .connectors import FluidPort, HeatPort, RealInput, RealOutput
from .media import T_REF

__all__ = [
    "DP_LINEAR_DEFAULT",
    "M_FLOW_SMALL",
    "Ambient",
    "ChargeAirCooler",
    "ConstantPropertyLiquid",
    "FluidMassFlowSensor",
    "FluidPressureSensor",
    "FluidTemperatureSensor",
    "HeatExchanger",
    "MassFlowSource",
    "Pipe",
    "QuadraticLoss",
    "Restriction",
    "Volume",
    "counterflow_effectiveness",
    "counterflow_heat_rate",
    "critical_pressure_ratio",
    "nozzle_mass_flow",
]

M_FLOW_SMALL = 1e-5
"""Default regularisation mass flow [kg/s] of the stream switches (same as the core's mixing)."""

DP_LINEAR_DEFAULT = 100.0
"""Default half-width [Pa] of the laminarised region of :func:`nozzle_mass_flow` around dp = 0."""

_CASADI_TYPES = (ca.SX, ca.MX, ca.DM)


def _symbolic(*args) -> bool:
    return any(isinstance(a, _CASADI_TYPES) for a in args)


class _Ops:
    """Elementary operations for one backend (CasADi or numpy)."""

    def __init__(self, symbolic: bool):
        m = ca if symbolic else np
        self.sqrt = m.sqrt
        self.log = m.log
        self.exp = m.exp
        self.fmax = ca.fmax if symbolic else np.maximum
        self.fmin = ca.fmin if symbolic else np.minimum
        self.where = ca.if_else if symbolic else np.where
        self.fabs = ca.fabs if symbolic else np.abs
        self.tanh = m.tanh


def critical_pressure_ratio(gamma):
    """Critical (choking) pressure ratio p*/p0 = (2/(gamma+1))^(gamma/(gamma-1)) [-]."""
    return (2.0 / (gamma + 1.0)) ** (gamma / (gamma - 1.0))


def _psi_and_slope(r, gamma, ops: _Ops):
    """Flow function psi(r) and d(psi)/dr of an isentropic nozzle at pressure ratio r = p_down/p_up.

    psi(r) = sqrt(2 g/(g-1) (r^(2/g) - r^((g+1)/g))) for r >= r_crit and psi(r_crit) below
    (choked); psi has its maximum at r_crit, so d(psi)/dr = 0 there and psi is C1 in r.
    ``r`` must lie in (0, 1) (callers clip it).
    """
    r_c = critical_pressure_ratio(gamma)
    re = ops.fmax(r, r_c)  # choked below the critical ratio
    k = 2.0 * gamma / (gamma - 1.0)
    lr = ops.log(re)
    a = ops.exp((2.0 / gamma) * lr)  # r^(2/g)
    b = ops.exp(((gamma + 1.0) / gamma) * lr)  # r^((g+1)/g)
    psi = ops.sqrt(k * (a - b))
    dpsi = k * ((2.0 / gamma) * a / re - ((gamma + 1.0) / gamma) * b / re) / (2.0 * psi)
    return psi, dpsi


def nozzle_mass_flow(p_a, T_a, p_b, T_b, effective_area, R, gamma, dp_linear=DP_LINEAR_DEFAULT):
    """Mass flow [kg/s] from side a to side b through an isentropic nozzle, with choking.

    Arguments: ``p_a``, ``p_b`` [Pa] pressures and ``T_a``, ``T_b`` [K] (stagnation) temperatures on
    the two sides; ``effective_area`` Cd*A [m2] (discharge coefficient times reference area);
    ``R`` [J/(kg K)] specific gas constant and ``gamma`` [-] ratio of specific heats of the gas
    (taken as given: pass the upstream values, or a value common to both sides); ``dp_linear``
    [Pa] half-width of the laminarised region around dp = p_a - p_b = 0. Works on floats, numpy
    arrays (elementwise) and CasADi SX/MX expressions.

    Equation (Heywood, *Internal Combustion Engine Fundamentals*, 1988, App. C, compressible
    flow through a flow restriction), for flow from the upstream side u (higher pressure) to the
    downstream side d, r = p_d / p_u::

        m = Cd A p_u / sqrt(R T_u) * psi(r)
        psi(r) = sqrt(2 g/(g-1) * (r^(2/g) - r^((g+1)/g)))         r >= r_crit
        psi(r) = sqrt(g) * (2/(g+1))^((g+1)/(2 (g-1)))             r <  r_crit  (choked)
        r_crit = (2/(g+1))^(g/(g-1))

    The upstream state is chosen by the flow direction: side a for p_a > p_b (m > 0), side b for
    p_b > p_a (m < 0, reverse flow). psi is C1 at r_crit (its maximum) but its second derivative
    jumps there, as it does physically; finite-difference checks of sensitivities across the
    choking transition therefore show an error of first order in the step.

    Smooth flow reversal (laminarised region): psi ~ sqrt(2 (1 - r)) has an infinite slope at
    dp = 0 and the upstream temperature jumps there. For |dp| < dp_linear the flow is instead, on
    each side of dp = 0, the cubic Hermite polynomial in t = |dp| / dp_linear from
    (t = 0: m = 0, dm/dt = k0) to (t = 1: the nozzle value and slope at |dp| = dp_linear, same
    mean pressure p_m = (p_a + p_b) / 2), with the upstream state of that side (a for dp > 0, b
    for dp < 0) and the common slope k0 = (|m|(+dp_linear) + |m|(-dp_linear)) / 2 at dp = 0. So:
    m = 0 exactly at dp = 0 whatever the temperatures; value and slope are continuous at dp = 0
    and at |dp| = dp_linear, and as the end values are the nozzle formula itself at fixed p_m,
    the partial derivatives with respect to every argument are continuous too (the function is
    C1; the second derivative jumps at dp = 0 and at |dp| = dp_linear). With equal
    temperatures m is nearly linear in dp (dm/dt between 0.5 and 1.17 times the secant slope)
    and strictly increasing in dp for dp_linear << p_m. The nozzle slope at fixed p_m used
    at the joint is::

        d m / d dp = Cd A / (2 sqrt(R T_u)) * (psi(r) - psi'(r) (1 + r))

    Every branch is evaluated at clipped, well-defined arguments, so the branch that is not
    selected produces no NaN or infinity, in values or in derivatives. Keep dp_linear much
    smaller than the pressures (default 100 Pa; typically 10-1000 Pa): the region trades a
    small flow error near dp = 0 (where the flow is small anyway) for a finite conductance.
    """
    sym = _symbolic(p_a, T_a, p_b, T_b, effective_area, R, gamma, dp_linear)
    ops = _Ops(sym)
    if not sym:
        p_a, T_a, p_b, T_b = (np.asarray(x, dtype=float) for x in (p_a, T_a, p_b, T_b))
    dp = p_a - p_b
    p_m = 0.5 * (p_a + p_b)
    dl = dp_linear
    # Nozzle branch (|dp| >= dl); r is clipped to the edge of the laminar region so that the
    # branch stays finite (with finite derivatives) where it is not selected.
    r_l = (p_m - 0.5 * dl) / (p_m + 0.5 * dl)
    p_up = ops.fmax(p_a, p_b)
    r = ops.fmin(ops.fmin(p_a, p_b) / p_up, r_l)
    psi, _ = _psi_and_slope(r, gamma, ops)
    forward = dp >= 0
    T_up = ops.where(forward, T_a, T_b)
    m_nozzle = ops.where(forward, 1.0, -1.0) * effective_area * p_up / ops.sqrt(R * T_up) * psi
    # Laminarised branch (|dp| < dl): one cubic Hermite polynomial on each side of dp = 0 in
    # t = |dp|/dl, from (0, 0, slope k0) to the nozzle value and slope at |dp| = dl.
    psi_l, dpsi_l = _psi_and_slope(r_l, gamma, ops)
    p_ul = p_m + 0.5 * dl  # upstream pressure at |dp| = dl
    slope_factor = 0.5 * (psi_l - dpsi_l * (1.0 + r_l))
    c_a = effective_area / ops.sqrt(R * T_a)
    c_b = effective_area / ops.sqrt(R * T_b)
    v_a, v_b = c_a * p_ul * psi_l, c_b * p_ul * psi_l  # |m| at dp = +dl (from a), -dl (from b)
    d_a, d_b = c_a * slope_factor * dl, c_b * slope_factor * dl  # d|m|/dt there
    k0 = 0.5 * (v_a + v_b)  # common slope dm/dt at dp = 0
    s = dp / dl

    def hermite(t, v, d):
        # t = |dp|/dl on the selected side; written without abs() so that AD gives the true
        # slope k0 at dp = 0 (the derivative of |x| at 0 would be taken as 0)
        t = ops.fmin(t, 1.0)
        t2 = t * t
        t3 = t2 * t
        return (t3 - 2.0 * t2 + t) * k0 + (3.0 * t2 - 2.0 * t3) * v + (t3 - t2) * d

    m_lam = ops.where(forward, hermite(s, v_a, d_a), -hermite(-s, v_b, d_b))
    m = ops.where(ops.fabs(dp) < dl, m_lam, m_nozzle)
    if not sym:
        m = np.asarray(m, dtype=float)
        return float(m) if m.ndim == 0 else m
    return m


_NOZZLE_FUNCTION: list[ca.Function] = []


def _nozzle_sx(*args):
    """:func:`nozzle_mass_flow` on SX arguments via a Function traced once (faster assembly)."""
    if not _NOZZLE_FUNCTION:
        syms = [ca.SX.sym(n) for n in ("p_a", "T_a", "p_b", "T_b", "area", "R", "gamma", "dl")]
        _NOZZLE_FUNCTION.append(ca.Function("nozzle_mass_flow", syms, [nozzle_mass_flow(*syms)]))
    return _NOZZLE_FUNCTION[0](*[ca.SX(a) for a in args])


# --------------------------------------------------------------------------------------------------
# Heat exchanger effectiveness (counter-flow)


def _phi(x, ops: _Ops):
    """phi(x) = (1 - exp(-x)) / x for x >= 0, with phi(0) = 1 (series for x < 1e-3)."""
    small = x < 1e-3
    xs = ops.where(small, 1e-3, x)  # keeps the exact branch away from 0/0
    exact = -(ca.expm1(-xs) if isinstance(xs, _CASADI_TYPES) else np.expm1(-xs)) / xs
    series = 1.0 - x / 2.0 + x * x / 6.0 - x**3 / 24.0 + x**4 / 120.0  # error < x^5/720
    return ops.where(small, series, exact)


def counterflow_effectiveness(NTU, Cr):
    """Effectiveness [-] of a counter-flow heat exchanger, eps = Q / (C_min (T_h,in - T_c,in)).

    ``NTU`` = UA / C_min [-] (number of transfer units), ``Cr`` = C_min / C_max in [0, 1] [-].
    Incropera & DeWitt, *Fundamentals of Heat and Mass Transfer*, 6th ed., Table 11.3::

        eps = (1 - exp(-NTU (1 - Cr))) / (1 - Cr exp(-NTU (1 - Cr)))      Cr < 1
        eps = NTU / (1 + NTU)                                              Cr = 1

    evaluated in the equivalent form, free of the 0/0 at Cr = 1 and analytic in (NTU, Cr)::

        eps = NTU phi(x) / (1 + NTU Cr phi(x)),   x = NTU (1 - Cr),   phi(x) = (1 - e^-x) / x

    Limits: eps -> NTU for NTU -> 0; eps -> 1 for NTU -> inf and Cr < 1; eps = 1 - exp(-NTU) for
    Cr = 0 (evaporator/condenser or an infinite coolant flow). Floats, numpy arrays and CasADi.
    """
    ops = _Ops(_symbolic(NTU, Cr))
    phi = _phi(NTU * (1.0 - Cr), ops)
    return NTU * phi / (1.0 + NTU * Cr * phi)


def counterflow_heat_rate(UA, C_1, C_2):
    """Heat rate per unit inlet temperature difference [W/K] of a counter-flow exchanger.

    Q = counterflow_heat_rate(UA, C_1, C_2) * (T_1,in - T_2,in), with ``UA`` [W/K] the overall
    conductance and ``C_1``, ``C_2`` [W/K] the capacity rates m_flow cp of the two streams (> 0).
    Equals eps(NTU, Cr) C_min with NTU = UA / C_min and Cr = C_min / C_max. The counter-flow Q is a
    symmetric, analytic function of (C_1, C_2): (1 - E) / (1/C_1 - E / C_2) with
    E = exp(-UA (1/C_1 - 1/C_2)) is unchanged when the streams are swapped. Evaluating it with
    the ordered pair (C_min, C_max) only avoids overflow; the result stays smooth where C_1 = C_2.
    """
    ops = _Ops(_symbolic(UA, C_1, C_2))
    c_min = ops.fmin(C_1, C_2)
    c_max = ops.fmax(C_1, C_2)
    return counterflow_effectiveness(UA / c_min, c_min / c_max) * c_min


# --------------------------------------------------------------------------------------------------
# Liquid medium


@dataclass(frozen=True)
class ConstantPropertyLiquid:
    """Incompressible liquid with constant cp and density (coolants: water, sea water, oil).

    ``cp_value`` [J/(kg K)], ``rho`` [kg/m3], ``T_ref`` [K] where h = 0, ``name``.
    h = cp (T - T_ref) (the p/rho part of the enthalpy is neglected, as is usual for cooling
    circuits: 1 bar in water is 0.024 K), u = h, density(p, T) = rho. ``xb`` arguments exist
    for interface compatibility with the gas media and are ignored. Typical values: fresh
    water at 60 degC cp = 4185 J/(kg K), rho = 983 kg/m3 (IAPWS-95); sea water (35 g/kg) at
    20 degC cp = 3993 J/(kg K), rho = 1025 kg/m3 (Sharqawy, Lienhard, Zubair, *Desalination and
    Water Treatment* 16, 2010). A liquid has no gas constant, so :class:`Volume` and
    :class:`Restriction` reject it; use it with the sources, :class:`QuadraticLoss` and
    :class:`HeatExchanger`.
    """

    cp_value: float
    rho: float
    T_ref: float = T_REF
    name: str = "constant-property liquid"

    def __post_init__(self) -> None:
        if not (self.cp_value > 0 and self.rho > 0):
            raise ValueError("need cp > 0 [J/(kg K)] and rho > 0 [kg/m3]")

    def cp(self, T, xb=0.0):
        """Specific heat [J/(kg K)] (constant)."""
        return self.cp_value + 0.0 * T

    def cv(self, T, xb=0.0):
        """Specific heat [J/(kg K)], equal to cp for an incompressible liquid."""
        return self.cp(T, xb)

    def h(self, T, xb=0.0):
        """Specific enthalpy cp (T - T_ref) [J/kg]; ``T`` [K]."""
        return self.cp_value * (T - self.T_ref)

    def u(self, T, xb=0.0):
        """Specific internal energy [J/kg], equal to h."""
        return self.h(T, xb)

    def density(self, p, T, xb=0.0):
        """Density [kg/m3] (constant)."""
        return self.rho + 0.0 * T

    def T_from_h(self, h, xb=0.0):
        """Temperature T_ref + h / cp [K] (explicit, also symbolic); ``h`` [J/kg]."""
        return self.T_ref + h / self.cp_value


class _SymbolicMedium:
    """A medium's property functions traced once into CasADi Functions, then called on SX.

    Media with NASA polynomials build large expression graphs in Python (a few ms per call);
    calling the traced Function on SX arguments inlines the same expression in C++ about 50
    times faster, which keeps the construction of large systems (chains of 1000 volumes) cheap.
    The values are identical. One instance per medium object (:func:`_sym_medium`).
    """

    _ARITY = {"h": 2, "u": 2, "cp": 2, "gamma": 2, "R": 1, "density": 3}

    def __init__(self, medium):
        self.medium = medium
        self._functions: dict[str, ca.Function] = {}

    def _call(self, name: str, *args):
        f = self._functions.get(name)
        if f is None:
            syms = [ca.SX.sym(f"arg{i}") for i in range(self._ARITY[name])]
            out = ca.SX(getattr(self.medium, name)(*syms))
            f = self._functions[name] = ca.Function(f"{name}_medium", syms, [out])
        return f(*[ca.SX(a) for a in args])

    def h(self, T, xb=0.0):
        """Specific enthalpy [J/kg]."""
        return self._call("h", T, xb)

    def u(self, T, xb=0.0):
        """Specific internal energy [J/kg]."""
        return self._call("u", T, xb)

    def cp(self, T, xb=0.0):
        """Specific heat at constant pressure [J/(kg K)]."""
        return self._call("cp", T, xb)

    def gamma(self, T, xb=0.0):
        """Ratio of specific heats [-]."""
        return self._call("gamma", T, xb)

    def R(self, xb=0.0):
        """Specific gas constant [J/(kg K)]."""
        return self._call("R", xb)

    def density(self, p, T, xb=0.0):
        """Density [kg/m3]: the medium's own, else ideal gas p / (R T)."""
        if hasattr(self.medium, "density"):
            return self._call("density", p, T, xb)
        return p / (self.R(xb) * T)


_SYMBOLIC_MEDIA: dict[int, _SymbolicMedium] = {}


def _sym_medium(medium) -> _SymbolicMedium:
    """The cached :class:`_SymbolicMedium` of ``medium`` (keyed by object identity)."""
    entry = _SYMBOLIC_MEDIA.get(id(medium))
    if entry is None or entry.medium is not medium:
        entry = _SYMBOLIC_MEDIA[id(medium)] = _SymbolicMedium(medium)
    return entry


def _require_gas(medium, component: str) -> None:
    missing = [a for a in ("R", "h", "u", "cp", "gamma") if not hasattr(medium, a)]
    if missing:
        raise ModelDefinitionError(
            f"component {component!r} needs a gas medium (ideal gas with R, h, u, cp, gamma); "
            f"{type(medium).__name__} has no {', '.join(missing)}. For liquid circuits use "
            "seatwin.components.liquid (MixingVolume, OpenTank, Pipe, Pump, Valve, ...) with a "
            "medium of seatwin.components.liquid_media"
        )


# --------------------------------------------------------------------------------------------------
# Smooth stream switches (CasADi expressions)


def _regabs(x, eps):
    """Regularised |x| = sqrt(x^2 + eps^2) (C-infinity, >= eps)."""
    return ca.sqrt(x * x + eps * eps)


def _pos(x, eps):
    """Smooth positive part (x + sqrt(x^2 + eps^2)) / 2."""
    return 0.5 * (x + _regabs(x, eps))


def _neg(x, eps):
    """Smooth negative part (x - sqrt(x^2 + eps^2)) / 2 = x - _pos(x)."""
    return 0.5 * (x - _regabs(x, eps))


def _forward_weight(x, eps):
    """Smooth direction weight (1 + tanh(x / eps)) / 2: 1 for x >> eps, 0 for x << -eps.

    It equals 1 (or 0) to double precision for |x| > 19 eps.
    """
    return 0.5 * (1.0 + ca.tanh(x / eps))


class _FluidComponent(Component):
    """Shared helpers of the fluid components."""

    def _signal_or_parameter(self, name, use_input, value, unit, description, bounds=(None, None)):
        """A parameter, or (``use_input``) the value of a RealInput port ``<name>_in``."""
        if use_input:
            port = self.add_port(f"{name}_in", RealInput)
            setattr(self, f"{name}_in", port)
            return port.u
        return self.parameter(name, value, unit, description, bounds=bounds)

    def _inflow_temperature(self, name, port, T_start, xb_in):
        """Algebraic temperature [K] of the fluid arriving through ``port``.

        Defined implicitly by medium.h(T, inStream(xb)) = inStream(h), so that media without a
        symbolic inverse (NASA polynomials) work; the solver handles it.
        """
        T = self.algebraic(
            name, "K", f"temperature of the fluid arriving through {port.name}", T_start, 300.0
        )
        self.equation(
            _sym_medium(self.medium).h(T, xb_in),
            port.in_stream("h_outflow"),
            f"h({name}) = inStream(h)",
        )
        return T


# --------------------------------------------------------------------------------------------------
# Boundaries


class Ambient(_FluidComponent):
    """Pressure-temperature boundary (source or sink): port.p = p, leaving fluid at (T, xb).

    Modelica.Fluid.Sources.Boundary_pT with one port. Equations::

        port.p = p,   port.h_outflow = h(T, xb),   port.xb_outflow = xb

    The mass flow follows from the connected network (positive into the ambient when it is a
    sink). Parameters (or, with ``use_<name>_in=True``, RealInput ports ``<name>_in``):
    ``p`` [Pa] pressure, ``T`` [K] temperature, ``xb`` [kg/kg] burnt-gas mass fraction of the
    fluid that leaves the boundary (fluid entering it is absorbed whatever its state). Port:
    ``port`` (FluidPort, required); with ``n_ports`` > 1 also ``port_2`` ... ``port_<n>``
    (required), each an independent boundary at the same state, as Modelica's ``nPorts``: two
    flow paths drawing from one ambient without their streams mixed in one connection. All of
    them are in ``self.fluid_ports``.
    """

    def __init__(
        self,
        name,
        medium,
        p=1.01325e5,
        T=T_REF,
        xb=0.0,
        use_p_in=False,
        use_T_in=False,
        use_xb_in=False,
        n_ports=1,
    ):
        super().__init__(name)
        self.medium = medium
        p_ = self._signal_or_parameter("p", use_p_in, p, "Pa", "pressure", "(0, inf)")
        T_ = self._signal_or_parameter("T", use_T_in, T, "K", "temperature", "(0, inf)")
        xb_ = self._signal_or_parameter("xb", use_xb_in, xb, "kg/kg", "burnt-gas fraction", (0, 1))
        self.port = self.add_port("port", FluidPort, required=True)
        self.fluid_ports = [self.port]
        for i in range(2, int(n_ports) + 1):
            self.fluid_ports.append(self.add_port(f"port_{i}", FluidPort, required=True))
        h = _sym_medium(medium).h(T_, xb_)
        for port in self.fluid_ports:
            self.equation(port.p, p_, f"{port.name}.p = p")
            self.equation(port.h_outflow, h, f"{port.name}.h_outflow = h")
            self.equation(port.xb_outflow, xb_, f"{port.name}.xb_outflow = xb")


class MassFlowSource(_FluidComponent):
    """Prescribed mass flow source: delivers m_flow [kg/s] of fluid at (T, xb) into the network.

    Modelica.Fluid.Sources.MassFlowSource_T. Equations::

        port.m_flow = -m_flow,   port.h_outflow = h(T, xb),   port.xb_outflow = xb

    (a negative ``m_flow`` extracts fluid, which leaves the network in the state it arrives
    with). Parameters (or RealInput ports ``<name>_in`` with ``use_<name>_in=True``):
    ``m_flow`` [kg/s] mass flow delivered, ``T`` [K] temperature and ``xb`` [kg/kg] burnt-gas
    fraction of the delivered fluid. Port: ``port`` (FluidPort, required).
    """

    def __init__(
        self,
        name,
        medium,
        m_flow=0.0,
        T=T_REF,
        xb=0.0,
        use_m_flow_in=False,
        use_T_in=False,
        use_xb_in=False,
    ):
        super().__init__(name)
        self.medium = medium
        m_ = self._signal_or_parameter("m_flow", use_m_flow_in, m_flow, "kg/s", "mass flow out")
        T_ = self._signal_or_parameter("T", use_T_in, T, "K", "temperature", "(0, inf)")
        xb_ = self._signal_or_parameter("xb", use_xb_in, xb, "kg/kg", "burnt-gas fraction", (0, 1))
        self.port = self.add_port("port", FluidPort, required=True)
        self.equation(self.port.m_flow, -m_, "port.m_flow = -m_flow")
        self.equation(self.port.h_outflow, _sym_medium(medium).h(T_, xb_), "port.h_outflow = h")
        self.equation(self.port.xb_outflow, xb_, "port.xb_outflow = xb")


# --------------------------------------------------------------------------------------------------
# Storage


class Volume(_FluidComponent):
    """Gas volume (plenum, receiver, manifold): lumped mass, energy and burnt-gas balances.

    Modelica.Fluid.Vessels.ClosedVolume with ideal-gas medium; Heywood (1988) ch. 14
    (filling-and-emptying models). States m [kg] mass, U [J] internal energy m u (the
    medium's u = h - R T with the sensible h, zero at 298.15 K), mb [kg] burnt-gas mass.
    Equations, with the sums over the fluid ports::

        dm/dt  = sum m_flow_i
        dU/dt  = sum [pos(m_flow_i) inStream(h_i) + neg(m_flow_i) h] + heat_port.Q_flow
        dmb/dt = sum [pos(m_flow_i) inStream(xb_i) + neg(m_flow_i) xb]
        U = m u(T, xb),   p V = m R(xb) T,   mb = m xb
        port_i.p = p,   port_i.h_outflow = h(T, xb),   port_i.xb_outflow = xb,   heat_port.T = T

    pos/neg are the smooth positive/negative parts of width ``m_flow_small`` (module doc): the
    volume's own h leaves with outflow, the arriving inStream(h) enters with inflow; both
    parts conserve energy exactly across a connection. No kinetic energy, no p dV work (rigid).

    Parameter: ``V`` [m3] volume. Constructor: ``medium`` (gas), ``p_start`` [Pa], ``T_start``
    [K], ``xb_start`` [kg/kg] initial pressure, temperature and burnt fraction (imposed at
    initialisation as fixed start values of p, T, xb; the states m, U, mb follow from them and
    V); ``n_ports`` number of fluid ports ``port_1`` ... ``port_<n>`` (also in
    ``self.fluid_ports``; an unconnected port is closed); ``m_flow_small`` [kg/s] width of the
    stream switches. ``heat_port`` (HeatPort, optional: unconnected = adiabatic wall) exchanges
    heat at the gas temperature T. Algebraic variables p [Pa], T [K], xb [kg/kg].
    """

    def __init__(
        self,
        name,
        medium,
        V=1e-3,
        p_start=1.01325e5,
        T_start=T_REF,
        xb_start=0.0,
        n_ports=2,
        m_flow_small=M_FLOW_SMALL,
    ):
        super().__init__(name)
        _require_gas(medium, name)
        self.medium = medium
        V_ = self.parameter("V", V, "m3", "gas volume", bounds="(0, inf)")
        R0 = float(medium.R(xb_start))
        m0 = p_start * V / (R0 * T_start)
        u0 = float(medium.u(T_start, xb_start))
        e_nom = m0 * float(medium.cp(T_start, xb_start)) * T_start
        m = self.state("m", m0, "kg", "mass of gas in the volume", fixed=False, nominal=m0)
        U = self.state(
            "U",
            m0 * u0,
            "J",
            "internal energy of the gas (sensible, medium reference)",
            fixed=False,
            nominal=e_nom,
        )
        mb = self.state(
            "mb", m0 * xb_start, "kg", "mass of burnt gas in the volume", fixed=False, nominal=m0
        )
        p = self.algebraic("p", "Pa", "pressure", p_start, p_start, fixed=True)
        T = self.algebraic("T", "K", "temperature", T_start, T_start, fixed=True)
        xb = self.algebraic("xb", "kg/kg", "burnt-gas mass fraction", xb_start, 1.0, fixed=True)
        sm = _sym_medium(medium)
        h = sm.h(T, xb)
        self.fluid_ports = []
        for i in range(1, int(n_ports) + 1):
            port = self.add_port(f"port_{i}", FluidPort)
            setattr(self, f"port_{i}", port)
            self.fluid_ports.append(port)
        self.heat_port = self.add_port("heat_port", HeatPort)
        eps = m_flow_small
        dm, dU, dmb = 0.0, self.heat_port.Q_flow, 0.0
        for port in self.fluid_ports:
            mf = port.m_flow
            dm = dm + mf
            dU = dU + _pos(mf, eps) * port.in_stream("h_outflow") + _neg(mf, eps) * h
            dmb = dmb + _pos(mf, eps) * port.in_stream("xb_outflow") + _neg(mf, eps) * xb
        self.equation(self.der(m), dm, "mass balance dm/dt = sum m_flow")
        self.equation(self.der(U), dU, "energy balance dU/dt = sum H_flow + Q_flow")
        self.equation(self.der(mb), dmb, "burnt-gas balance dmb/dt = sum xb m_flow")
        self.equation(U, m * sm.u(T, xb), "U = m u(T, xb)")
        self.equation(p * V_, m * sm.R(xb) * T, "ideal gas p V = m R T")
        self.equation(mb, m * xb, "mb = m xb")
        for port in self.fluid_ports:
            self.equation(port.p, p, f"{port.name}.p = p")
            self.equation(port.h_outflow, h, f"{port.name}.h_outflow = h(T, xb)")
            self.equation(port.xb_outflow, xb, f"{port.name}.xb_outflow = xb")
        self.equation(self.heat_port.T, T, "heat_port.T = T")


# --------------------------------------------------------------------------------------------------
# Flow elements (no storage)


class _TwoPort(_FluidComponent):
    """Two fluid ports a, b; m_flow [kg/s] from a to b; isenthalpic, composition passed on."""

    def _two_ports(self, T_start, pass_through=True):
        self.port_a = self.add_port("port_a", FluidPort, required=True)
        self.port_b = self.add_port("port_b", FluidPort, required=True)
        m = self.algebraic("m_flow", "kg/s", "mass flow from port_a to port_b", 0.0, 1.0)
        self.equation(self.port_a.m_flow, m, "port_a.m_flow = m_flow")
        self.equation(self.port_b.m_flow, -m, "port_b.m_flow = -m_flow")
        xb_a = self.port_a.in_stream("xb_outflow")
        xb_b = self.port_b.in_stream("xb_outflow")
        self.equation(self.port_a.xb_outflow, xb_b, "port_a.xb_outflow = inStream(port_b.xb)")
        self.equation(self.port_b.xb_outflow, xb_a, "port_b.xb_outflow = inStream(port_a.xb)")
        if pass_through:
            self.equation(
                self.port_a.h_outflow,
                self.port_b.in_stream("h_outflow"),
                "isenthalpic: port_a.h_outflow = inStream(port_b.h)",
            )
            self.equation(
                self.port_b.h_outflow,
                self.port_a.in_stream("h_outflow"),
                "isenthalpic: port_b.h_outflow = inStream(port_a.h)",
            )
        T_a = self._inflow_temperature("T_a", self.port_a, T_start, xb_a)
        T_b = self._inflow_temperature("T_b", self.port_b, T_start, xb_b)
        return m, T_a, T_b, xb_a, xb_b


def _quadratic_loss_equation(comp, m, p_a, p_b, rho_a, rho_b, dp_nom, m_nom, rho_nom, m_small):
    """Declare p_a - p_b = k m sqrt(m^2 + m_small^2) / rho on ``comp`` (see QuadraticLoss).

    Written as dp = f(m) / rho rather than dp rho = f(m): with a gas rho_a = p_a / (R T_a), the
    product form is a quadratic in p_a with a spurious negative root that Newton can reach from
    a start below the vertex; dp - f / rho is monotone in p_a for p_a > 0.
    """
    k = dp_nom * rho_nom / (m_nom * _regabs(m_nom, m_small))
    w = _forward_weight(m, m_small)
    rho = w * rho_a + (1.0 - w) * rho_b
    comp.equation(p_a - p_b, k * m * _regabs(m, m_small) / rho, "quadratic loss dp = k m|m|/rho")


class Restriction(_TwoPort):
    """Compressible orifice (throttle, valve, nozzle): isentropic nozzle flow with choking.

    Equations (Heywood 1988, App. C; see :func:`nozzle_mass_flow`)::

        m_flow = nozzle_mass_flow(port_a.p, T_a, port_b.p, T_b, Cd A opening, R, gamma, dp_linear)
        port_a.m_flow = m_flow,   port_b.m_flow = -m_flow
        port_b.h_outflow = inStream(port_a.h_outflow)  (and a <-> b): isenthalpic (adiabatic
        throttling, kinetic energy dissipated); composition passed through likewise
        h(T_a, inStream(xb_a)) = inStream(h_a), h(T_b, ...) = inStream(h_b)

    T_a, T_b [K] are the (stagnation) temperatures of the gas arriving from each side, i.e. of
    the adjacent volumes. R and gamma are those of the upstream gas, blended smoothly over the
    flow reversal: R = w R_a + (1 - w) R_b, gamma likewise (gamma_a = gamma(T_a, xb_a)), with
    w = (1 + tanh(dp / dp_linear)) / 2 (w = 1 to double precision for dp > 19 dp_linear).

    Parameters: ``Cd`` [-] discharge coefficient, ``A`` [m2] reference (geometric) flow area,
    ``dp_linear`` [Pa] half-width of the laminarised flow-reversal region. With
    ``use_opening_in=True`` a RealInput ``opening`` [-] (0 closed ... 1 open) multiplies the
    area (throttle, waste gate). Ports ``port_a``, ``port_b`` (FluidPort, required). Variables:
    ``m_flow`` [kg/s] from a to b, ``T_a``, ``T_b`` [K]. ``T_start`` [K] is a solver guess.
    """

    def __init__(
        self,
        name,
        medium,
        Cd=0.8,
        A=1e-4,
        dp_linear=DP_LINEAR_DEFAULT,
        use_opening_in=False,
        T_start=T_REF,
    ):
        super().__init__(name)
        _require_gas(medium, name)
        self.medium = medium
        Cd_ = self.parameter("Cd", Cd, "1", "discharge coefficient", bounds=(0.0, None))
        A_ = self.parameter("A", A, "m2", "reference flow area", bounds=(0.0, None))
        dl = self.parameter(
            "dp_linear",
            dp_linear,
            "Pa",
            "half-width of the laminarised region around dp = 0",
            bounds=(1e-6, None),
        )
        area = Cd_ * A_
        if use_opening_in:
            self.opening = self.add_port("opening", RealInput)
            area = area * self.opening.u
        m, T_a, T_b, xb_a, xb_b = self._two_ports(T_start)
        p_a, p_b = self.port_a.p, self.port_b.p
        w = _forward_weight(p_a - p_b, dl)
        sm = _sym_medium(medium)
        R = w * sm.R(xb_a) + (1.0 - w) * sm.R(xb_b)
        gamma = w * sm.gamma(T_a, xb_a) + (1.0 - w) * sm.gamma(T_b, xb_b)
        self.equation(m, _nozzle_sx(p_a, T_a, p_b, T_b, area, R, gamma, dl), "nozzle mass flow")


class QuadraticLoss(_TwoPort):
    """Quadratic (turbulent) pressure loss: air filter, cooler core, pipe friction, valve.

    Equation (Idelchik, *Handbook of Hydraulic Resistance*: dp = zeta rho v^2 / 2 with
    v = m_flow / (rho A), i.e. dp = k m_flow |m_flow| / rho), regularised near zero flow::

        port_a.p - port_b.p = k m_flow sqrt(m_flow^2 + m_small^2) / rho
        k = dp_nominal rho_nominal / (m_flow_nominal sqrt(m_flow_nominal^2 + m_small^2))

    so the nominal point (dp_nominal at m_flow_nominal with upstream density rho_nominal) is
    reproduced exactly and the relation is linear (laminar-like) for |m_flow| << m_small.
    rho [kg/m3] is the upstream density, blended smoothly over the flow reversal:
    rho = w rho_a + (1 - w) rho_b, w = (1 + tanh(m_flow / m_small)) / 2, rho_x = density of the
    fluid arriving from side x at that side's pressure (p / (R T) for a gas). Isenthalpic,
    composition passed through (as :class:`Restriction`).

    Parameters: ``dp_nominal`` [Pa], ``m_flow_nominal`` [kg/s], ``rho_nominal`` [kg/m3].
    Constructor: ``m_small_fraction`` [-]: m_small = m_small_fraction * m_flow_nominal (default
    0.01). Ports ``port_a``, ``port_b``; variables ``m_flow`` [kg/s], ``T_a``, ``T_b`` [K].
    Works with gas and liquid media.
    """

    def __init__(
        self,
        name,
        medium,
        dp_nominal=1e3,
        m_flow_nominal=1.0,
        rho_nominal=1.2,
        m_small_fraction=0.01,
        T_start=T_REF,
    ):
        super().__init__(name)
        self.medium = medium
        dp_n = self.parameter(
            "dp_nominal", dp_nominal, "Pa", "pressure loss at the nominal point", (0.0, None)
        )
        m_n = self.parameter(
            "m_flow_nominal", m_flow_nominal, "kg/s", "mass flow at the nominal point", "(0, inf)"
        )
        rho_n = self.parameter(
            "rho_nominal", rho_nominal, "kg/m3", "upstream density at the nominal point", "(0, inf)"
        )
        m, T_a, T_b, xb_a, xb_b = self._two_ports(T_start)
        p_a, p_b = self.port_a.p, self.port_b.p
        rho_a = _sym_medium(medium).density(p_a, T_a, xb_a)
        rho_b = _sym_medium(medium).density(p_b, T_b, xb_b)
        _quadratic_loss_equation(
            self, m, p_a, p_b, rho_a, rho_b, dp_n, m_n, rho_n, m_small_fraction * m_n
        )


class HeatExchanger(_TwoPort):
    """Counter-flow heat exchanger by effectiveness-NTU, steady (no storage), with pressure loss.

    A primary stream (``port_a`` -> ``port_b``, medium ``medium``: charge air, jacket water,
    lube oil...) exchanges heat with a coolant, either a second stream through ``coolant_a`` ->
    ``coolant_b`` (``coolant_medium`` given: sea water, LT fresh water...) or, without coolant
    ports (``coolant_medium=None``), a coolant of given inlet temperature ``T_coolant_in`` [K]
    and capacity rate ``C_coolant`` [W/K]. Equations (Incropera & DeWitt, 6th ed., sec. 11.4)::

        C_1 = |m_1| cp_1(T_1,in),  C_2 = |m_2| cp_2(T_2,in)  (or C_coolant)    capacity rates
        UA = UA_nominal (|m_1| / m_flow_nominal)^UA_exponent
        Q_flow = counterflow_heat_rate(UA, C_1, C_2) (T_1,in - T_2,in)    (primary -> coolant)
        port_b.h_outflow = inStream(port_a.h) - Q_flow / |m_1|   (and a <-> b, reverse flow)
        coolant_b.h_outflow = inStream(coolant_a.h) + Q_flow / |m_2|          (and a <-> b)
        dp_1 = k_1 m_1 |m_1| / rho_1,  dp_2 likewise               (as :class:`QuadraticLoss`)

    T_x,in is the temperature arriving at the inlet side (blended smoothly over a flow reversal
    with w = (1 + tanh(m / m_flow_small)) / 2); cp at the inlet temperature. |m| is regularised
    as sqrt(m^2 + m_flow_small^2), so everything stays smooth and bounded at zero flow.

    Energy conservation: the primary stream loses Q_flow |m_1| / sqrt(m_1^2 + m_small^2) and
    the coolant gains Q_flow |m_2| / sqrt(m_2^2 + m_small^2), i.e. exactly Q_flow up to a
    relative 0.5 (m_small / m)^2 (5e-11 at m = 1 kg/s with the default m_small = 1e-5 kg/s).
    Connected to :class:`Volume` ports with the same ``m_flow_small``, whose smooth stream
    weights sum to sqrt(m^2 + m_small^2), the balance is exact for any flow direction.

    Parameters: ``UA_nominal`` [W/K] overall conductance at ``m_flow_nominal`` [kg/s];
    ``UA_exponent`` [-] (0: constant UA; ~0.6-0.8 for a gas-side-dominated cooler, Nusselt ~
    Re^n); ``dp_nominal`` [Pa] and ``rho_nominal`` [kg/m3] primary pressure loss at
    m_flow_nominal; with coolant ports ``coolant_dp_nominal`` [Pa], ``coolant_m_flow_nominal``
    [kg/s], ``coolant_rho_nominal`` [kg/m3] (default: the coolant medium's density, else 1000);
    without, ``T_coolant_in`` [K] and ``C_coolant`` [W/K]. Outputs: ``Q_flow`` [W] heat from
    the primary stream to the coolant, ``effectiveness`` [-]; with a fixed coolant also
    ``T_coolant_out`` [K]. Variables ``m_flow`` [kg/s] (primary, a -> b), ``T_a``, ``T_b`` [K];
    with coolant ports ``coolant_m_flow`` [kg/s], ``T_coolant_a``, ``T_coolant_b`` [K].
    Constructor only: ``medium`` and ``coolant_medium`` (gas or :class:`ConstantPropertyLiquid`),
    ``m_flow_small`` [kg/s] regularisation of |m| and of the direction weights,
    ``m_small_fraction`` [-] of the pressure losses (as :class:`QuadraticLoss`), ``T_start`` [K]
    solver guess of the temperatures; ``coolant_fraction_input`` (fixed coolant only) adds the
    RealInput ``coolant_fraction`` [-], the share of the coolant a thermostatic three-way valve
    sends through the cooler (the rest bypasses it): C_2 = coolant_fraction C_coolant.
    """

    def __init__(
        self,
        name,
        medium,
        coolant_medium=None,
        UA_nominal=1e3,
        m_flow_nominal=1.0,
        UA_exponent=0.0,
        dp_nominal=1e3,
        rho_nominal=1.2,
        coolant_dp_nominal=1e4,
        coolant_m_flow_nominal=1.0,
        coolant_rho_nominal=None,
        T_coolant_in=T_REF,
        C_coolant=4.2e3,
        m_flow_small=M_FLOW_SMALL,
        m_small_fraction=0.01,
        T_start=T_REF,
        coolant_fraction_input=False,
    ):
        super().__init__(name)
        if coolant_fraction_input and coolant_medium is not None:
            raise ModelDefinitionError(
                f"HeatExchanger {name!r}: coolant_fraction_input needs the fixed coolant "
                "(coolant_medium=None); with coolant ports, put a valve in the coolant circuit"
            )
        self.medium = medium
        self.coolant_medium = coolant_medium
        UA_n = self.parameter("UA_nominal", UA_nominal, "W/K", "UA at m_flow_nominal", (0, None))
        m_n = self.parameter(
            "m_flow_nominal", m_flow_nominal, "kg/s", "nominal primary mass flow", "(0, inf)"
        )
        n_UA = self.parameter("UA_exponent", UA_exponent, "1", "UA ~ |m_flow|^UA_exponent")
        dp_n = self.parameter(
            "dp_nominal", dp_nominal, "Pa", "primary pressure loss at m_flow_nominal", (0, None)
        )
        rho_n = self.parameter(
            "rho_nominal", rho_nominal, "kg/m3", "primary inlet density at nominal", "(0, inf)"
        )
        eps = m_flow_small
        m1, T_a, T_b, xb_a, xb_b = self._two_ports(T_start, pass_through=False)
        w1 = _forward_weight(m1, eps)
        T1_in = w1 * T_a + (1.0 - w1) * T_b
        xb1_in = w1 * xb_a + (1.0 - w1) * xb_b
        C1 = _regabs(m1, eps) * _sym_medium(medium).cp(T1_in, xb1_in)
        UA = UA_n * (_regabs(m1, eps) / m_n) ** n_UA
        p_a, p_b = self.port_a.p, self.port_b.p
        rho_a = _sym_medium(medium).density(p_a, T_a, xb_a)
        rho_b = _sym_medium(medium).density(p_b, T_b, xb_b)
        _quadratic_loss_equation(
            self, m1, p_a, p_b, rho_a, rho_b, dp_n, m_n, rho_n, m_small_fraction * m_n
        )
        if coolant_medium is None:
            T2_in = self.parameter("T_coolant_in", T_coolant_in, "K", "coolant inlet T", "(0, inf)")
            C2 = self.parameter("C_coolant", C_coolant, "W/K", "coolant capacity rate", (0, None))
            if coolant_fraction_input:
                # a thermostatic (three-way) valve sends this fraction of the coolant through
                # the cooler and bypasses the rest: C_2 = fraction C_coolant
                self.coolant_fraction = self.add_port("coolant_fraction", RealInput, required=True)
                C2 = C2 * self.coolant_fraction.u
        else:
            m2, T2_in, C2 = self._coolant_ports(
                coolant_medium,
                coolant_dp_nominal,
                coolant_m_flow_nominal,
                coolant_rho_nominal,
                eps,
                m_small_fraction,
                T_start,
            )
        Q = self.output("Q_flow", "W", "heat flow from the primary stream to the coolant")
        eff = self.output("effectiveness", "1", "effectiveness Q / (C_min (T_1,in - T_2,in))")
        # the heat per unit mass of each stream, q = eps C_min dT / |m|, is written out rather
        # than taken as Q / |m| of the unknown Q: eps C_min / |m| stays below cp as the flow
        # passes through zero, where an iterate's Q / |m| would not (Q of 1e5 W over |m| of
        # m_flow_small, 1e-5 kg/s, made an enthalpy of 1e10 J/kg in a Newton step of a cycle
        # whose compressor flow reverses during a leaking intake valve's blow-back)
        rate = counterflow_heat_rate(UA, C1, C2)  # eps C_min [W/K]
        dT_in = T1_in - T2_in  # [K]
        q1 = rate / _regabs(m1, eps) * dT_in
        self.equation(Q, rate * dT_in, "Q = eps C_min dT")
        c_min, c_max = ca.fmin(C1, C2), ca.fmax(C1, C2)
        self.equation(eff, counterflow_effectiveness(UA / c_min, c_min / c_max), "eps(NTU, Cr)")
        self.equation(
            self.port_b.h_outflow,
            self.port_a.in_stream("h_outflow") - q1,
            "port_b.h_outflow = inStream(port_a.h) - Q/|m|",
        )
        self.equation(
            self.port_a.h_outflow,
            self.port_b.in_stream("h_outflow") - q1,
            "port_a.h_outflow = inStream(port_b.h) - Q/|m|",
        )
        if coolant_medium is None:
            T2_out = self.output("T_coolant_out", "K", "coolant outlet temperature", T_coolant_in)
            self.equation(T2_out, T2_in + Q / C2, "T_coolant_out = T_coolant_in + Q / C")
        else:
            q2 = rate / _regabs(m2, eps) * dT_in
            self.equation(
                self.coolant_b.h_outflow,
                self.coolant_a.in_stream("h_outflow") + q2,
                "coolant_b.h_outflow = inStream(coolant_a.h) + Q/|m|",
            )
            self.equation(
                self.coolant_a.h_outflow,
                self.coolant_b.in_stream("h_outflow") + q2,
                "coolant_a.h_outflow = inStream(coolant_b.h) + Q/|m|",
            )

    def _coolant_ports(self, cm, dp_nominal, m_nominal, rho_nominal, eps, m_small_fraction, T0):
        if rho_nominal is None:
            rho_nominal = float(cm.density(1e5, T0)) if hasattr(cm, "density") else 1000.0
        dp_n = self.parameter(
            "coolant_dp_nominal", dp_nominal, "Pa", "coolant pressure loss at nominal", (0, None)
        )
        m_n = self.parameter(
            "coolant_m_flow_nominal", m_nominal, "kg/s", "nominal coolant mass flow", "(0, inf)"
        )
        rho_n = self.parameter(
            "coolant_rho_nominal", rho_nominal, "kg/m3", "coolant density at nominal", "(0, inf)"
        )
        self.coolant_a = self.add_port("coolant_a", FluidPort, required=True)
        self.coolant_b = self.add_port("coolant_b", FluidPort, required=True)
        m2 = self.algebraic("coolant_m_flow", "kg/s", "coolant mass flow a -> b", 0.0, 1.0)
        self.equation(self.coolant_a.m_flow, m2, "coolant_a.m_flow = coolant_m_flow")
        self.equation(self.coolant_b.m_flow, -m2, "coolant_b.m_flow = -coolant_m_flow")
        xb_a = self.coolant_a.in_stream("xb_outflow")
        xb_b = self.coolant_b.in_stream("xb_outflow")
        self.equation(self.coolant_a.xb_outflow, xb_b, "coolant_a.xb_outflow = inStream(b)")
        self.equation(self.coolant_b.xb_outflow, xb_a, "coolant_b.xb_outflow = inStream(a)")
        T_ca = self._coolant_temperature("T_coolant_a", self.coolant_a, cm, T0, xb_a)
        T_cb = self._coolant_temperature("T_coolant_b", self.coolant_b, cm, T0, xb_b)
        w2 = _forward_weight(m2, eps)
        T2_in = w2 * T_ca + (1.0 - w2) * T_cb
        xb2_in = w2 * xb_a + (1.0 - w2) * xb_b
        C2 = _regabs(m2, eps) * _sym_medium(cm).cp(T2_in, xb2_in)
        p_a, p_b = self.coolant_a.p, self.coolant_b.p
        _quadratic_loss_equation(
            self,
            m2,
            p_a,
            p_b,
            _sym_medium(cm).density(p_a, T_ca, xb_a),
            _sym_medium(cm).density(p_b, T_cb, xb_b),
            dp_n,
            m_n,
            rho_n,
            m_small_fraction * m_n,
        )
        return m2, T2_in, C2

    def _coolant_temperature(self, name, port, cm, T0, xb_in):
        T = self.algebraic(name, "K", f"temperature of coolant arriving through {port.name}", T0)
        self.equation(
            _sym_medium(cm).h(T, xb_in), port.in_stream("h_outflow"), f"h({name}) = inStream(h)"
        )
        return T


ChargeAirCooler = HeatExchanger
"""Charge-air cooler: a :class:`HeatExchanger` with charge air as primary stream."""


# --------------------------------------------------------------------------------------------------
# Composite: finite-volume pipe


class Pipe(Composite):
    """Finite-volume pipe on a staggered grid: n Volumes between n + 1 Restrictions.

    Built hierarchically (a Composite of library components, Modelica.Fluid.Pipes.DynamicPipe with
    ``modelStructure = av_vb``-like staggering, but with flow elements at both ends)::

        port_a - r_0 - v_1 - r_1 - v_2 - ... - v_n - r_n - port_b

    Each volume ``v_i`` holds V / n_segments [m3]; each restriction ``r_i`` has discharge
    coefficient ``Cd`` and area ``A`` [m2] (a lumped flow resistance per segment; fine for
    plenum chains and manifolds, not a friction-factor pipe model). Constructor: ``medium``,
    ``n_segments`` (>= 1), ``V`` [m3] total volume, ``Cd`` [-], ``A`` [m2], ``dp_linear`` [Pa],
    ``p_start`` [Pa], ``T_start`` [K], ``xb_start`` [kg/kg]. Parameters live on the children
    (``pipe.v_1.V``, ``pipe.r_0.A``...). Ports ``port_a``, ``port_b`` (exposed restriction
    ports); each volume's heat port is exposed as ``heat_port_<i>`` (unconnected: adiabatic).
    """

    def __init__(
        self,
        name,
        medium,
        n_segments=4,
        V=1e-3,
        Cd=1.0,
        A=1e-3,
        dp_linear=DP_LINEAR_DEFAULT,
        p_start=1.01325e5,
        T_start=T_REF,
        xb_start=0.0,
    ):
        super().__init__(name)
        n = int(n_segments)
        if n < 1:
            raise ModelDefinitionError(f"pipe {name!r}: n_segments must be >= 1, got {n}")
        self.medium = medium
        r = [
            self.add(Restriction(f"r_{i}", medium, Cd, A, dp_linear, T_start=T_start))
            for i in range(n + 1)
        ]
        self.volumes = []
        for i in range(1, n + 1):
            v = self.add(Volume(f"v_{i}", medium, V / n, p_start, T_start, xb_start, n_ports=2))
            self.connect(r[i - 1].port_b, v.port_1)
            self.connect(v.port_2, r[i].port_a)
            self.expose(f"heat_port_{i}", v.heat_port)
            self.volumes.append(v)
        self.restrictions = r
        self.port_a = self.expose("port_a", r[0].port_a)
        self.port_b = self.expose("port_b", r[n].port_b)


# --------------------------------------------------------------------------------------------------
# Ideal sensors: of a fluid port (no flow through them) and in line (the flow through them)


class FluidMassFlowSensor(Component):
    """Ideal mass-flow sensor in line on a gas or liquid path (Modelica.Fluid.Sensors.
    MassFlowRate): no pressure drop, no storage, enthalpy and composition pass through::

        port_a.p = port_b.p,   port_a.m_flow + port_b.m_flow = 0
        port_b.h_outflow = inStream(port_a.h_outflow)   (and a <-> b; xb likewise)
        m_flow.y = port_a.m_flow                          [kg/s], positive from a to b

    Connect ``m_flow`` (RealOutput) to a :class:`~seatwin.components.sensors.Sensor`'s ``u`` for
    a measurement with lag, noise and offsets.
    """

    def __init__(self, name):
        super().__init__(name)
        self.port_a = self.add_port("port_a", FluidPort, required=True)
        self.port_b = self.add_port("port_b", FluidPort, required=True)
        self.m_flow = self.add_port("m_flow", RealOutput)
        a, b = self.port_a, self.port_b
        self.equation(a.p, b.p, "no pressure drop: port_a.p = port_b.p")
        self.equation(a.m_flow + b.m_flow, 0.0, "no storage: port_a.m_flow + port_b.m_flow = 0")
        for var in ("h_outflow", "xb_outflow"):
            self.equation(getattr(a, var), b.in_stream(var), f"port_a.{var} = inStream(port_b)")
            self.equation(getattr(b, var), a.in_stream(var), f"port_b.{var} = inStream(port_a)")
        self.equation(self.m_flow.y, a.m_flow, "m_flow = port_a.m_flow")


class FluidPressureSensor(Component):
    """Ideal pressure sensor on a fluid port: p = port.p [Pa], port.m_flow = 0."""

    def __init__(self, name):
        super().__init__(name)
        self.port = self.add_port("port", FluidPort, required=True)
        self.p = self.add_port("p", RealOutput)
        self.equation(self.port.m_flow, 0.0, "no flow through the sensor")
        self.equation(self.port.h_outflow, self.port.in_stream("h_outflow"), "h passes")
        self.equation(self.port.xb_outflow, self.port.in_stream("xb_outflow"), "xb passes")
        self.equation(self.p.y, self.port.p, "p = port.p")


class FluidTemperatureSensor(Component):
    """Ideal temperature sensor on a fluid port: h(T, xb) = inStream(h), port.m_flow = 0.

    ``T`` [K] (RealOutput ``T``) is the temperature of the gas or liquid at the connection point
    (for a :class:`Volume` port, its mixed temperature). ``medium``: the medium at the port;
    ``T_start`` [K] the solver's guess.
    """

    def __init__(self, name, medium, T_start=T_REF):
        super().__init__(name)
        self.medium = medium
        self.port = self.add_port("port", FluidPort, required=True)
        self.T = self.add_port("T", RealOutput)
        self.equation(self.port.m_flow, 0.0, "no flow through the sensor")
        self.equation(self.port.h_outflow, self.port.in_stream("h_outflow"), "h passes")
        self.equation(self.port.xb_outflow, self.port.in_stream("xb_outflow"), "xb passes")
        T = self.algebraic("T_fluid", "K", "temperature at the port", T_start, nominal=T_start)
        self.equation(
            _sym_medium(medium).h(T, self.port.in_stream("xb_outflow")),
            self.port.in_stream("h_outflow"),
            "h(T, xb) = inStream(h)",
        )
        self.equation(self.T.y, T, "T = T_fluid")
