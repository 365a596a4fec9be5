"""Engine relations as pure functions of CasADi expressions (or floats): slider crank, Wiebe,
cam and valve lift, Woschni, Chen-Flynn, smooth helpers. The components of
:mod:`seatwin.components.engine` and the cylinder sub-models of
:mod:`seatwin.components.cylinder_physics` are written with them.

Units are SI throughout (angles in rad, pressure in Pa, temperature in K, mass in kg).

Periodic crank angle and smoothness
-----------------------------------
The crank angle theta of a cylinder is a continuous, ever-increasing state. Each periodic event
(a valve's lift, the combustion, the gas-exchange window of the heat transfer) is evaluated on an
angle wrapped into one cycle, ``wrap(x, lo) = x - 4 pi floor((x - lo) / (4 pi))`` in
[lo, lo + 4 pi).
``floor`` jumps once per cycle, so each event places its jump where the event is inactive: with
psi = theta - start the angle since the start of an event of duration D, the cut is put in the
middle of the inactive part, lo = -(2 pi - D/2), i.e. 2 pi - D/2 (at least 180 deg for D < 360 deg)
away from both ends of the event. There the event's contribution and all its derivatives are
exactly zero (valve lift, gas-exchange window) or negligible (the Wiebe rate decays like
exp(-a (psi/D)^(m+1)) and is cut at psi/D = (2 pi + D/2)/D: >= 2.5 for the largest allowed
duration D = 180 deg, a tail below 1e-16 for a = 6.908 and m >= 0.9; for the 40-90 deg of a
diesel, psi/D > 4.5 and the tail is below 1e-40), so the equations are smooth in time along any
trajectory. Only the *reported* cumulative burnt fraction ``burn_fraction`` jumps from 1 to 0
there, once per cycle, which is its meaning. ``floor`` has a zero derivative, so sensitivities with
respect to event angles are exact.

Event onsets use the C1 smooth ramp :func:`smooth_max_zero` (exactly 0 below -width, exactly x
above +width, a quadratic between): the Wiebe angle (theta - SOC), the lash-reduced lift and the
rack-above-offset of the injection. The cam profile is C1 at its ends (zero value and slope).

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
import numpy as np

from .fluid import M_FLOW_SMALL
from .media import T_REF, ConstantPropertyMedium
from .signals import smoothstep

__all__ = [
    "CYCLE_ANGLE",
    "DEG",
    "DEFAULT_CD_TABLE",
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

CYCLE_ANGLE = 4.0 * math.pi
"""Crank angle of one four-stroke cycle [rad] (720 deg CA)."""

DEG = math.pi / 180.0
"""One degree of crank angle [rad]."""

DEFAULT_CD_TABLE = (
    (0.0, 0.05, 0.10, 0.15, 0.20, 0.25, 0.30),
    (0.70, 0.69, 0.67, 0.64, 0.61, 0.58, 0.55),
)
"""Generic discharge coefficient of a poppet valve over lift/diameter L/d [-], based on the
curtain area pi d L (estimated: trend of Heywood 1988 Fig. 6-4 and SOURCES.md sec. 7, "0.6-0.7 at
L/d >= 0.2"). A model's parameter file should give its own table."""


# ---------------------------------------------------------------------------- smooth helpers
def smooth_max_zero(x, width):
    """C1 ramp max(x, 0) [unit of x]: 0 for x <= -width, x for x >= width, (x + width)^2 / (4 width)
    between (value and slope continuous at +-width). ``width`` > 0 [unit of x]."""
    quad = (x + width) ** 2 / (4.0 * width)
    return ca.if_else(x <= -width, 0.0, ca.if_else(x >= width, x, quad))


def smooth_max_zero_slope(x, width):
    """Derivative of :func:`smooth_max_zero` with respect to x [-]."""
    return ca.if_else(x <= -width, 0.0, ca.if_else(x >= width, 1.0, (x + width) / (2.0 * width)))


def wrap_angle(angle, lower):
    """Angle [rad] wrapped into one cycle [lower, lower + 4 pi): x - 4 pi floor((x - lo) / 4 pi)."""
    return angle - CYCLE_ANGLE * ca.floor((angle - lower) / CYCLE_ANGLE)


def event_angle(theta, start, duration):
    """Angle since the start of a periodic event [rad], cut mid-way through the inactive part.

    psi = wrap(theta - start, -(2 pi - duration/2)), so psi in [-(2 pi - D/2), 2 pi + D/2): the
    event occupies [0, D] and the once-per-cycle jump of ``floor`` lies 2 pi - D/2 away from both
    of its ends (see module doc). ``theta``, ``start``, ``duration`` [rad], 0 < D < 4 pi.
    """
    return wrap_angle(theta - start, -(2.0 * math.pi - 0.5 * duration))


def smooth_table(x, xs, ys, width_fraction=0.25):
    """Smooth (C-infinity) piecewise-linear interpolation of the table (xs, ys) at x.

    f(x) = y0 + sum_i (s_i - s_(i-1)) w softplus((x - x_i) / w) over the breakpoints x_i, where s_i
    is the slope of segment i (s_(-1) = 0 and the slope after the last point is 0: constant
    extrapolation) and w = ``width_fraction`` times the smallest spacing (the kink rounding
    width). Deviation from the linear interpolant is at most ln(2) w |slope change| at a
    breakpoint. ``xs`` strictly increasing floats; works on CasADi expressions.
    """
    xs = [float(v) for v in xs]
    ys = [float(v) for v in ys]
    if len(xs) != len(ys) or len(xs) < 2 or any(b <= a for a, b in zip(xs, xs[1:], strict=False)):
        raise ValueError("smooth_table: need >= 2 points with strictly increasing x")
    w = width_fraction * min(b - a for a, b in zip(xs, xs[1:], strict=False))
    slopes = [0.0] + [(ys[i + 1] - ys[i]) / (xs[i + 1] - xs[i]) for i in range(len(xs) - 1)] + [0.0]
    # f = y0 + int_-inf^x of the smoothed slope; the exact piecewise-linear value at x0 is y0
    out = ys[0]
    for i, xi in enumerate(xs):
        dz = (x - xi) / w
        softplus = ca.fmax(dz, 0.0) + ca.log1p(ca.exp(-ca.fabs(dz)))
        out = out + (slopes[i + 1] - slopes[i]) * w * softplus
    return out


def enthalpy_flow(m_flow, stream_in, own, eps=M_FLOW_SMALL):
    """Regularised upwind transport of a stream quantity into a component [unit * kg/s].

    pos(m) stream_in + neg(m) own, pos(m) = (m + sqrt(m^2 + eps^2)) / 2, neg(m) = m - pos(m):
    the same rule as :class:`seatwin.components.fluid.Volume` (``eps`` = its ``M_FLOW_SMALL``),
    so a cylinder, its isenthalpic valve and a manifold volume exchange enthalpy and burnt mass
    conservatively to round-off (the counterpart sees -m and the two values swapped:
    pos(-m) = -neg(m)). ``m_flow`` [kg/s] into the component, ``eps`` [kg/s]. At zero flow the
    rule transports eps/2 (stream_in - own) (a few W for eps = 1e-5 kg/s), equal and opposite
    on the two sides.
    """
    pos = 0.5 * (m_flow + ca.sqrt(m_flow * m_flow + eps * eps))
    return pos * stream_in + (m_flow - pos) * own


def temperature_from_enthalpy(medium, h, xb=0.0, iterations=3, T_min=100.0):
    """Temperature [K] with medium.h(T, xb) = h [J/kg], symbolic (CasADi) or numeric.

    A calorically perfect :class:`~.media.ConstantPropertyMedium` is inverted exactly. Otherwise
    ``iterations`` explicit Newton steps T <- T - (h(T) - h)/cp(T) from T0 = T_REF + h / cp(700 K)
    (the NASA h(T) is smooth and nearly linear: three steps reach 1e-12 K over 250-3000 K and
    xb in [0, 1], checked in the tests), so no extra unknown is needed. Every iterate is kept
    above ``T_min`` [K] (inactive for physical states; it keeps the unphysical iterates of an
    outer Newton solve finite instead of NaN in log T).
    """
    if isinstance(medium, ConstantPropertyMedium):
        return medium.T_from_h(h, xb)
    symbolic = isinstance(h, (ca.SX, ca.MX)) or isinstance(xb, (ca.SX, ca.MX))
    floor = ca.fmax if symbolic else np.maximum
    T = floor(T_REF + h / medium.cp(700.0, xb), T_min)
    for _ in range(iterations):
        T = floor(T - (medium.h(T, xb) - h) / medium.cp(T, xb), T_min)
    return T


# ---------------------------------------------------------------------------- engine relations
def slider_crank_volume(theta, bore, stroke, conrod_ratio, compression_ratio):
    """Cylinder volume V [m3] and dV/dtheta [m3/rad] of a slider-crank (Heywood 1988, eq. 2.4-2.6).

    V = V_c + (V_d / 2) (R + 1 - cos(theta) - sqrt(R^2 - sin^2(theta))),
    dV/dtheta = (V_d / 2) sin(theta) (1 + cos(theta) / sqrt(R^2 - sin^2(theta))),
    V_d = pi B^2 S / 4, V_c = V_d / (r_c - 1), R = l / a = 1 / ``conrod_ratio`` (crank radius a =
    S/2 over conrod length l). theta [rad] from TDC; bore B and stroke S [m]; r_c [-].
    """
    Vd = math.pi / 4.0 * bore**2 * stroke
    Vc = Vd / (compression_ratio - 1.0)
    R = 1.0 / conrod_ratio
    root = ca.sqrt(R * R - ca.sin(theta) ** 2)
    V = Vc + 0.5 * Vd * (R + 1.0 - ca.cos(theta) - root)
    dV = 0.5 * Vd * ca.sin(theta) * (1.0 + ca.cos(theta) / root)
    return V, dV


def wiebe_function(psi, duration, m, a=6.908, width=0.25 * DEG):
    """Wiebe burnt fraction x_b [-] and its derivative dx_b/dpsi [1/rad] (Heywood 1988, eq. 9.23).

    x_b = 1 - exp(-a (psi_+ / D)^(m+1)),  psi_+ = smooth_max_zero(psi, width),
    psi [rad] the angle since the start of combustion, D [rad] the duration, m [-] the shape
    factor, a [-] the completeness (x_b(D) = 1 - exp(-a): a = 6.908 gives 99.9 %). The rate is
    the exact derivative (chain rule through the ramp), so the integral of the rate over a
    cycle is exactly x_b(end) - x_b(start). Branches are evaluated at safe arguments (no NaN in
    values or derivatives, also with respect to m).
    """
    p = smooth_max_zero(psi, width)
    active = p > 0.0
    z = ca.if_else(active, p / duration, 1.0)
    zm = z**m
    e = ca.exp(-a * zm * z)
    x = ca.if_else(active, 1.0 - e, 0.0)
    rate = ca.if_else(active, a * (m + 1.0) / duration * zm * e, 0.0)
    return x, rate * smooth_max_zero_slope(psi, width)


def cam_lift(theta, opening, closing, max_lift, ramp_fraction=0.5, dwell_extension=0.0):
    """Dwell cam lift [m]: harmonic ramps of fraction r of the event and a flat top between.

        u = clip(psi / D, 0, 1),  v = min(u, 1 - u),  L = L_max sin^2(pi/2 min(v / r, 1))

    with psi = event_angle(theta, opening, D), D = closing - opening and r = ``ramp_fraction``
    in (0, 0.5]. r = 0.5 is the harmonic cam L_max sin^2(pi u) (no dwell); a smaller r rises
    over r D, dwells at L_max for (1 - 2 r) D and falls over r D (fullness, the mean lift over
    L_max, 1 - r). The lift is zero outside [opening, closing] and C1 everywhere (zero slope at
    both ends and where the ramps meet the dwell). Angles [rad] from the cylinder's firing TDC,
    ``max_lift`` [m]. Cam form: a cosine-acceleration ramp (Heywood 1988 sec. 6.3; Norton, Cam
    Design and Manufacturing Handbook, 2009, ch. 3), the simplest C1 dwell profile.

    ``dwell_extension`` e [rad] (a number or a signal, for variable valve closing) lengthens the
    dwell and moves the closing ramp by e with both ramps unchanged (r D long each):
    psi = event_angle(theta, opening, D + e), v = clip(min(psi, D + e - psi) / D, 0, 1/2), so
    the lift is L(psi) on the opening side and L(psi - e) on the closing side. e = 0 is the
    fixed cam; -(1 - 2 r) D <= e keeps the full lift (a shorter e also shortens the ramps' top).
    """
    D = closing - opening
    De = D + dwell_extension
    psi = event_angle(theta, opening, De)
    v = ca.fmin(ca.fmax(ca.fmin(psi, De - psi) / D, 0.0), 0.5)
    return max_lift * ca.sin(0.5 * math.pi * ca.fmin(v / ramp_fraction, 1.0)) ** 2


def valve_lift(
    theta,
    opening,
    closing,
    max_lift,
    lash,
    leak_lift,
    smoothing=1.0e-5,
    ramp_fraction=0.5,
    dwell_extension=0.0,
):
    """Effective valve lift [m]: smooth_max_zero(cam_lift - lash, smoothing) + leak_lift.

    Lash [m] lowers the lift everywhere and shortens the event: the valve leaves its seat when
    the cam lift reaches the lash, :func:`lash_event_shift` after the cam opening, and returns
    to it as long before the cam closing. The leak lift [m] is a residual seat opening added
    everywhere (with the valve closed the lift is exactly leak_lift when lash >= smoothing).
    ``ramp_fraction``, ``dwell_extension``: see :func:`cam_lift`.
    """
    cam = cam_lift(theta, opening, closing, max_lift, ramp_fraction, dwell_extension)
    return smooth_max_zero(cam - lash, smoothing) + leak_lift


def lash_event_shift(duration, max_lift, lash, ramp_fraction=0.5):
    """Delay of the effective opening (and advance of the closing) due to lash [rad].

    (2 r D / pi) arcsin(sqrt(lash / L_max)) for the cam of :func:`cam_lift`, from
    L_max sin^2(pi psi / (2 r D)) = lash ((D / pi) arcsin(...) for the harmonic r = 0.5);
    numeric (floats), for documentation, parameter files and tests.
    """
    return (
        2.0 * ramp_fraction * duration / math.pi * math.asin(math.sqrt(min(lash / max_lift, 1.0)))
    )


def cam_events(effective_opening, effective_closing, max_lift, lash, ramp_fraction=0.5):
    """Cam opening and closing [rad] that give the effective valve events with this lash.

    Inverse of :func:`lash_event_shift`: D_eff = D (1 - 2 k) with k = (2 r / pi)
    arcsin(sqrt(lash / L_max)), so D = D_eff / (1 - 2 k) and the cam events lie k D outside
    the effective ones. Angles [rad] from firing TDC; floats.
    """
    if not 0.0 <= lash < max_lift or not 0.0 < ramp_fraction <= 0.5:
        raise ValueError(
            f"cam_events: lash {lash} m leaves no lift or the ramp fraction {ramp_fraction} is "
            f"outside (0, 0.5] (max_lift {max_lift} m)"
        )
    k = 2.0 * ramp_fraction / math.pi * math.asin(math.sqrt(lash / max_lift))
    D = (effective_closing - effective_opening) / (1.0 - 2.0 * k)
    return effective_opening - k * D, effective_closing + k * D


def gas_exchange_window(theta, start, end, width):
    """Smooth window [-], 1 during the gas exchange (start..end) and 0 in the closed part.

    g = smoothstep(psi / w) smoothstep((D - psi) / w), psi = event_angle(theta, start, D),
    D = end - start; ``theta``, ``start`` (e.g. exhaust valve opening), ``end`` (e.g. intake valve
    closing) and the transition ``width`` w [rad].
    """
    D = end - start
    psi = event_angle(theta, start, D)
    return smoothstep(psi / width) * smoothstep((D - psi) / width)


def woschni_coefficient(bore, p, T, w, C0=3.26):
    """Woschni heat transfer coefficient h [W/(m2 K)] (Woschni 1967; Heywood 1988, eq. 12.19).

    h = C0 B^-0.2 (p / 1 kPa)^0.8 T^-0.55 w^0.8 with bore B [m], pressure p [Pa] (converted to kPa,
    the unit of C0 = 3.26), gas temperature T [K], characteristic gas velocity w [m/s].
    """
    return C0 * bore**-0.2 * (p / 1.0e3) ** 0.8 * T**-0.55 * w**0.8


def chen_flynn_fmep(p_max, piston_speed, A, B, C, D=0.0):
    """Chen-Flynn friction mean effective pressure [Pa]: A + B p_max + C c_m + D c_m^2.

    (Chen & Flynn 1965; Heywood 1988 sec. 13.4.) p_max [Pa] peak cylinder pressure, c_m [m/s]
    mean piston speed; A [Pa], B [-], C [Pa s/m], D [Pa s2/m2].
    """
    return A + B * p_max + C * piston_speed + D * piston_speed**2
