"""Replaceable physics of a cylinder: combustion, wall heat transfer and friction as sub-models.

A :class:`~seatwin.components.engine.Cylinder` holds the balances every single-zone cylinder
shares (slider-crank volume, ideal gas, mass, energy and burnt-gas balances over its ports, the
piston torque). What differs between engines and hypotheses is in sub-models, each a small
object with one method that declares its parameters on the cylinder and returns expressions:

- **combustion** (:class:`Combustion`): ``burn(cyl, gas) -> (x_b, dx_b/dtheta)``, the burnt
  fraction of this cycle's fuel [-] and its rate per crank angle [1/rad]. The cylinder burns
  m_fb = m_f dx_b/dtheta omega [kg/s] and releases LHV m_fb. Library: :class:`SingleWiebe`,
  :class:`DoubleWiebe`.
- **wall heat transfer** (:class:`WallHeatTransfer`): ``heat(cyl, gas) -> (h, Q_wall)``, the
  heat transfer coefficient [W/(m2 K)] and the heat flow from the gas to the walls [W].
  Library: :class:`Woschni` (to a wall temperature parameter or a ``wall`` HeatPort).
- **friction** (:class:`Friction`, on :class:`~seatwin.components.engine.Crankshaft`):
  ``fmep(crank, p_max, c_m) -> FMEP`` [Pa]. Library: :class:`ChenFlynn`.
- **gas exchange** is made of components joined by ports: the cylinder's ``intake`` and
  ``exhaust`` FluidPorts to :class:`~seatwin.components.engine.Valve` components (replace a
  valve with ``System.replace``), a free ``leak`` FluidPort for an extra flow path (blow-by, a
  leaking seat) and a ``heat_port`` HeatPort for an extra heat path into the gas.

``gas`` is a :class:`CylinderGas`: the cylinder's state, geometry and fuel as CasADi symbols
and expressions. A sub-model declares its parameters with ``cyl.parameter(...)`` (so they are
named ``<cylinder>.<name>``, e.g. ``unit3.cyl.soc``, and the parameter files set them), may
declare states with ``cyl.state(...)`` and equations with ``cyl.equation(...)``, and keeps no
symbols itself: one sub-model object can be given to any number of cylinders.

Swapping a sub-model in an assembled-to-be engine (the cylinder is rebuilt with the new
sub-model; its other parameters keep their values)::

    system.replace("unit3.cyl.combustion", DoubleWiebe(premixed_fraction=0.15))

Writing a sub-model: subclass the slot's base class and implement its method (docs/components.md
shows a double Wiebe written in a few lines).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any

import casadi as ca

from .engine_functions import (
    DEG,
    chen_flynn_fmep,
    event_angle,
    gas_exchange_window,
    wiebe_function,
    woschni_coefficient,
)

if TYPE_CHECKING:  # pragma: no cover - typing only
    from .base import Component

__all__ = [
    "ChenFlynn",
    "Combustion",
    "CylinderGas",
    "CylinderSubModel",
    "DoubleWiebe",
    "Friction",
    "SingleWiebe",
    "WallHeatTransfer",
    "Woschni",
]


@dataclass
class CylinderGas:
    """The cylinder's gas state and geometry given to its sub-models (CasADi expressions).

    ``theta`` [rad] crank angle since firing TDC; ``omega`` [rad/s] dtheta/dt; ``m`` [kg], ``T``
    [K], ``xb`` [kg/kg] the states; ``p`` [Pa] pressure; ``V`` [m3] volume and ``dV`` [m3/rad]
    dV/dtheta; ``R`` [J/(kg K)] and ``gamma`` [-] of the gas; ``bore``, ``stroke`` [m]; ``Vd``
    [m3] swept volume; ``fuel_mass`` m_f [kg] injected per cycle (the ``fuel_mass`` signal);
    ``heat_release_rate`` [W] the combustion heat release (set once combustion is declared);
    ``medium`` the gas medium.
    """

    medium: Any
    theta: Any
    omega: Any
    m: Any
    T: Any
    xb: Any
    p: Any
    V: Any
    dV: Any
    R: Any
    bore: Any
    stroke: Any
    Vd: Any
    fuel_mass: Any
    heat_release_rate: Any = None

    @property
    def gamma(self):
        """Ratio of specific heats gamma(T, xb) [-] of the gas."""
        return self.medium.gamma(self.T, self.xb)


@dataclass
class CylinderSubModel:
    """Base of the cylinder's sub-models: a dataclass of constructor values (the parameters'
    start values and structural options). ``slot`` names the cylinder attribute it fills."""

    slot = ""

    def __init_subclass__(cls, **kwargs):
        # every sub-model is a dataclass of its annotated constructor values, also when its
        # author does not write @dataclass
        super().__init_subclass__(**kwargs)
        dataclass(cls)

    def options(self) -> dict:
        """The constructor values (to rebuild or describe the sub-model)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


# ------------------------------------------------------------------------------ combustion
@dataclass
class Combustion(CylinderSubModel):
    """Combustion sub-model: ``burn(cyl, gas)`` returns (x_b [-], dx_b/dtheta [1/rad]).

    x_b is the burnt fraction of this cycle's fuel m_f (0 before the start of combustion, 1 at
    its end); dx_b/dtheta must be its exact derivative so that the fuel burnt over a cycle is
    exactly m_f. Periodic: evaluate it on an angle wrapped into one cycle
    (:func:`~seatwin.components.engine_functions.event_angle`), with its cut where the rate is
    negligible.
    """

    slot = "combustion"

    def burn(self, cyl: Component, gas: CylinderGas):  # pragma: no cover - interface
        raise NotImplementedError


@dataclass
class _WiebeCommon(Combustion):
    soc: float = -5.0 * DEG
    wiebe_a: float = 6.908
    duration_fuel_exponent: float = 0.0
    duration_reference_fuel: float = 0.01
    smoothing: float = 0.25 * DEG

    def _common(self, cyl, gas):
        """soc [rad], a [-] and the fuel-mass factor of the (diffusion) duration."""
        soc = cyl.parameter("soc", self.soc, "rad", "start of combustion (from firing TDC)")
        a = cyl.parameter(
            "wiebe_a", self.wiebe_a, "1", "Wiebe completeness a (6.908: 99.9 %)", "(0, inf)"
        )
        k = cyl.parameter(
            "duration_fuel_exponent",
            self.duration_fuel_exponent,
            "1",
            "exponent of the combustion duration's power law in the fuel mass per cycle",
        )
        m_ref = cyl.parameter(
            "duration_reference_fuel",
            self.duration_reference_fuel,
            "kg",
            "fuel mass per cycle at which the combustion duration has its nominal value",
            (1e-12, None),
        )
        factor = (ca.fmax(gas.fuel_mass, 1e-3 * m_ref) / m_ref) ** k
        return soc, a, factor


@dataclass
class SingleWiebe(_WiebeCommon):
    """Single Wiebe burnt fraction (Heywood 1988 eq. 9.23; Vibe 1970).

        x_b = 1 - exp(-a (psi_+ / D)^(m+1)),  psi = event_angle(theta, soc, D)
        D = duration (m_f / duration_reference_fuel)^duration_fuel_exponent

    Parameters on the cylinder: ``soc`` [rad], ``wiebe_a`` [-], ``duration_fuel_exponent`` [-],
    ``duration_reference_fuel`` [kg], ``duration`` [rad], ``wiebe_m`` [-]. ``smoothing`` [rad]:
    the onset ramp of the Wiebe angle (structural).
    """

    duration: float = 60.0 * DEG
    wiebe_m: float = 1.0

    def burn(self, cyl, gas):
        soc, a, factor = self._common(cyl, gas)
        D = factor * cyl.parameter(
            "duration", self.duration, "rad", "combustion duration", (1e-3, math.pi)
        )
        m = cyl.parameter("wiebe_m", self.wiebe_m, "1", "Wiebe shape factor m", (0.0, None))
        psi = event_angle(gas.theta, soc, D)
        return wiebe_function(psi, D, m, a, self.smoothing)


@dataclass
class DoubleWiebe(_WiebeCommon):
    """Double Wiebe burnt fraction, premixed + diffusion (Miyamoto et al., SAE 850107, 1985).

        x_b = beta x_p(psi) + (1 - beta) x_d(psi - delay),  psi = event_angle(theta, soc, span)

    x_p and x_d single Wiebe functions of durations D_p and D_d (D_d scaled by the fuel-mass
    power law), span = max(D_p, delay + D_d). Parameters on the cylinder: ``soc``, ``wiebe_a``,
    ``duration_fuel_exponent``, ``duration_reference_fuel`` as :class:`SingleWiebe`, and
    ``premixed_fraction`` beta [-], ``premixed_duration`` [rad], ``premixed_m`` [-],
    ``diffusion_delay`` [rad], ``diffusion_duration`` [rad], ``diffusion_m`` [-].
    """

    premixed_fraction: float = 0.1
    premixed_duration: float = 12.0 * DEG
    premixed_m: float = 2.5
    diffusion_delay: float = 0.0
    diffusion_duration: float = 60.0 * DEG
    diffusion_m: float = 0.9

    def burn(self, cyl, gas):
        soc, a, factor = self._common(cyl, gas)
        pos = (0.0, None)
        beta = cyl.parameter(
            "premixed_fraction", self.premixed_fraction, "1", "premixed fuel fraction beta", (0, 1)
        )
        Dp = cyl.parameter(
            "premixed_duration", self.premixed_duration, "rad", "premixed duration", (1e-3, math.pi)
        )
        mp = cyl.parameter("premixed_m", self.premixed_m, "1", "premixed Wiebe shape m_p", pos)
        delay = cyl.parameter(
            "diffusion_delay",
            self.diffusion_delay,
            "rad",
            "diffusion start after SOC",
            (0, 0.5 * math.pi),
        )
        Dd = factor * cyl.parameter(
            "diffusion_duration",
            self.diffusion_duration,
            "rad",
            "diffusion duration",
            (1e-3, math.pi),
        )
        md = cyl.parameter("diffusion_m", self.diffusion_m, "1", "diffusion Wiebe shape m_d", pos)
        psi = event_angle(gas.theta, soc, ca.fmax(Dp, delay + Dd))
        xp, dxp = wiebe_function(psi, Dp, mp, a, self.smoothing)
        xd, dxd = wiebe_function(psi - delay, Dd, md, a, self.smoothing)
        return beta * xp + (1.0 - beta) * xd, beta * dxp + (1.0 - beta) * dxd


# ------------------------------------------------------------------------------ wall heat
@dataclass
class WallHeatTransfer(CylinderSubModel):
    """Wall heat transfer sub-model: ``heat(cyl, gas)`` returns (h [W/(m2 K)], Q_wall [W]),
    Q_wall the heat flow from the gas to the walls (it may use ``gas.heat_release_rate``). A
    sub-model that makes the wall temperature a HeatPort declares it on the cylinder as
    ``wall`` (``cyl.add_port("wall", HeatPort, required=True)``); the cylinder then writes
    wall.Q_flow = -Q_wall."""

    slot = "wall_heat"

    def heat(self, cyl: Component, gas: CylinderGas):  # pragma: no cover - interface
        raise NotImplementedError


@dataclass
class Woschni(WallHeatTransfer):
    """Woschni heat transfer (Woschni 1967, Heywood 1988 eq. 12.19)::

        Q_wall = h A_wall (T - T_wall),  A_wall = pi B^2 / 2 + 4 V / B  (head + piston + liner)
        h = k_ht C0 B^-0.2 (p/kPa)^0.8 T^-0.55 w^0.8
        w = C1 c_m + C2 (1 - g) V_d / (m R) dp_comb,   c_m = S |omega| / pi
        C1 = g C1_gas_exchange + (1 - g) C1_closed

    g is the smooth gas-exchange window (:func:`gas_exchange_window`) from
    ``gas_exchange_start`` (exhaust opening) to ``gas_exchange_end`` (intake closing). Woschni's
    combustion term C2 (V_d T_r / (p_r V_r)) (p - p_motored) is evaluated without sampling the
    state at intake closing: p_r V_r / T_r = m R for the closed cylinder, and p - p_motored =
    dp_comb, the pressure rise due to combustion, a state of the cylinder::

        d dp_comb/dt = -gamma dp_comb / V dV/dtheta omega + (gamma - 1) Q_comb / V
                       - g omega dp_comb / theta_reset

    (the last term resets it during the gas exchange). ``combustion_term=False`` omits it
    (motored Woschni). ``wall_port=True`` takes the wall temperature from a ``wall`` HeatPort
    instead of the parameter ``T_wall``.

    Parameters on the cylinder: ``woschni_C0`` [W/(m2 K)], ``C1_closed``, ``C1_gas_exchange``
    [-], ``C2`` [m/(s K)], ``heat_transfer_multiplier`` [-], ``gas_exchange_start``,
    ``gas_exchange_end`` [rad], ``T_wall`` [K] (without ``wall_port``). Structural:
    ``window_width`` [rad] (the window's C1 transitions), ``theta_reset`` [rad].
    """

    woschni_C0: float = 3.26
    C1_closed: float = 2.28
    C1_gas_exchange: float = 6.18
    C2: float = 3.24e-3
    heat_transfer_multiplier: float = 1.0
    gas_exchange_start: float = 140.0 * DEG
    gas_exchange_end: float = 560.0 * DEG
    T_wall: float = 450.0
    wall_port: bool = False
    combustion_term: bool = True
    window_width: float = 10.0 * DEG
    theta_reset: float = 10.0 * DEG

    def heat(self, cyl, gas):
        from .connectors import HeatPort

        pos = (0.0, None)
        C0 = cyl.parameter(
            "woschni_C0", self.woschni_C0, "W/(m2.K)", "Woschni C0 (p in kPa, B in m)", pos
        )
        C1c = cyl.parameter(
            "C1_closed", self.C1_closed, "1", "Woschni C1, compression/combustion", pos
        )
        C1g = cyl.parameter(
            "C1_gas_exchange", self.C1_gas_exchange, "1", "Woschni C1, gas exchange", pos
        )
        C2 = cyl.parameter("C2", self.C2, "m/(s.K)", "Woschni C2 (combustion term)", pos)
        kht = cyl.parameter(
            "heat_transfer_multiplier",
            self.heat_transfer_multiplier,
            "1",
            "Woschni calibration factor",
            pos,
        )
        ge0 = cyl.parameter(
            "gas_exchange_start", self.gas_exchange_start, "rad", "start of gas exchange (EVO)"
        )
        ge1 = cyl.parameter(
            "gas_exchange_end", self.gas_exchange_end, "rad", "end of gas exchange (IVC)"
        )
        if self.wall_port:
            cyl.wall = cyl.add_port("wall", HeatPort, required=True)
            Tw = cyl.wall.T
        else:
            Tw = cyl.parameter(
                "T_wall", self.T_wall, "K", "mean combustion-chamber wall temperature", "(0, inf)"
            )
        theta, omega, V, dV = gas.theta, gas.omega, gas.V, gas.dV
        g = gas_exchange_window(theta, ge0, ge1, self.window_width)
        c_m = gas.stroke * ca.sqrt(omega * omega + 1e-6) / math.pi
        w_gas = (g * C1g + (1.0 - g) * C1c) * c_m
        if self.combustion_term:
            dpc = cyl.state(
                "dp_comb", 0.0, "Pa", "pressure rise due to combustion (p - p_motored)", nominal=1e6
            )
            gam = gas.gamma
            Qc = gas.heat_release_rate
            cyl.equation(
                cyl.der(dpc),
                -gam * dpc / V * dV * omega
                + (gam - 1.0) * Qc / V
                - g * omega * dpc / self.theta_reset,
                "combustion pressure rise, reset during gas exchange",
            )
            w_gas = w_gas + C2 * (1.0 - g) * gas.Vd / (gas.m * gas.R) * dpc
        w_gas = ca.sqrt(w_gas * w_gas + 1e-6)  # > 0, smooth (w^0.8 at w = 0)
        area = math.pi * gas.bore**2 / 2.0 + 4.0 * V / gas.bore
        h = kht * woschni_coefficient(gas.bore, gas.p, gas.T, w_gas, C0)
        return h, h * area * (gas.T - Tw)


# ------------------------------------------------------------------------------ friction
@dataclass
class Friction(CylinderSubModel):
    """Friction sub-model of a crankshaft: ``fmep(crank, p_max, c_m)`` returns the friction
    mean effective pressure [Pa] from the peak cylinder pressure p_max [Pa] and the mean piston
    speed c_m [m/s]; the crankshaft turns it into the friction torque."""

    slot = "friction"

    def fmep(self, crank: Component, p_max, c_m):  # pragma: no cover - interface
        raise NotImplementedError


@dataclass
class ChenFlynn(Friction):
    """Chen-Flynn friction (Chen & Flynn 1965; Heywood 1988 sec. 13.4):
    FMEP = A + B p_max + C c_m + D c_m^2. Parameters on the crankshaft: ``fmep_A`` [Pa],
    ``fmep_B`` [-], ``fmep_C`` [Pa s/m], ``fmep_D`` [Pa s2/m2]."""

    fmep_A: float = 0.35e5
    fmep_B: float = 0.005
    fmep_C: float = 0.04e5
    fmep_D: float = 0.0

    def fmep(self, crank, p_max, c_m):
        A = crank.parameter("fmep_A", self.fmep_A, "Pa", "Chen-Flynn constant term A")
        B = crank.parameter("fmep_B", self.fmep_B, "1", "Chen-Flynn peak-pressure factor B")
        C = crank.parameter("fmep_C", self.fmep_C, "Pa.s/m", "Chen-Flynn piston-speed factor C")
        D = crank.parameter("fmep_D", self.fmep_D, "Pa.s2/m2", "Chen-Flynn quadratic factor D")
        return chen_flynn_fmep(p_max, c_m, A, B, C, D)
