"""Rotational and translational mechanics (Modelica.Mechanics analogues).

Sign convention: a flange's cut torque (force) is positive when it acts *into* the component.
Angles in rad, speeds in rad/s, torques in N m; positions in m, forces in N.
"""

from __future__ import annotations

import math

import casadi as ca

from .base import Component
from .connectors import Flange, RealInput, RealOutput, TranslationalFlange


class Fixed(Component):
    """Fixed flange (housing): flange.phi = phi0."""

    def __init__(self, name, phi0=0.0):
        super().__init__(name)
        phi0_ = self.parameter("phi0", phi0, "rad", "fixed angle of the housing")
        self.flange = self.add_port("flange", Flange)
        self.equation(self.flange.phi, phi0_, "flange.phi = phi0")


class Inertia(Component):
    """Rotating mass: J dw/dt = flange_a.tau + flange_b.tau, dphi/dt = w."""

    def __init__(self, name, J=1.0, phi_start=0.0, w_start=0.0, phi_fixed=False, w_fixed=False):
        super().__init__(name)
        J_ = self.parameter("J", J, "kg.m2", "moment of inertia", bounds="(0, inf)")
        self.flange_a = self.add_port("flange_a", Flange)
        self.flange_b = self.add_port("flange_b", Flange)
        phi = self.state("phi", phi_start, "rad", "absolute rotation angle", fixed=phi_fixed)
        w = self.state("w", w_start, "rad/s", "absolute angular velocity", fixed=w_fixed)
        self.algebraic("a", "rad/s2", "absolute angular acceleration")
        a = self["a"]
        self.equation(self.flange_a.phi, phi, "flange_a.phi = phi")
        self.equation(self.flange_b.phi, phi, "flange_b.phi = phi")
        self.equation(self.der(phi), w, "dphi/dt = w")
        self.equation(a, self.der(w), "a = dw/dt")
        self.equation(J_ * a, self.flange_a.tau + self.flange_b.tau, "J a = sum of torques")


class _Compliant(Component):
    """Two flanges with relative angle phi_rel = flange_b.phi - flange_a.phi and torque tau."""

    def __init__(self, name, relative_states: bool, phi_rel_start=0.0, phi_rel_fixed=False):
        super().__init__(name)
        self.flange_a = self.add_port("flange_a", Flange)
        self.flange_b = self.add_port("flange_b", Flange)
        if relative_states:
            phi_rel = self.state(
                "phi_rel", phi_rel_start, "rad", "relative rotation angle", fixed=phi_rel_fixed
            )
            w_rel = self.algebraic("w_rel", "rad/s", "relative angular velocity")
            self.equation(w_rel, self.der(phi_rel), "w_rel = dphi_rel/dt")
        else:
            phi_rel = self.algebraic(
                "phi_rel", "rad", "relative rotation angle", phi_rel_start, fixed=phi_rel_fixed
            )
        tau = self.algebraic("tau", "N.m", "torque between the flanges")
        self.equation(phi_rel, self.flange_b.phi - self.flange_a.phi, "phi_rel definition")
        self.equation(self.flange_b.tau, tau, "flange_b.tau = tau")
        self.equation(self.flange_a.tau, -tau, "flange_a.tau = -tau")
        self.phi_rel, self.tau = phi_rel, tau


class Spring(_Compliant):
    """Linear torsional spring: tau = c (phi_rel - phi_rel0)."""

    def __init__(self, name, c=1.0, phi_rel0=0.0, phi_rel_start=0.0, phi_rel_fixed=False):
        super().__init__(name, False, phi_rel_start, phi_rel_fixed)
        c_ = self.parameter("c", c, "N.m/rad", "spring constant", bounds=(0.0, None))
        p0 = self.parameter("phi_rel0", phi_rel0, "rad", "unstretched spring angle")
        self.equation(self.tau, c_ * (self.phi_rel - p0), "tau = c (phi_rel - phi_rel0)")


class Damper(_Compliant):
    """Linear torsional damper: tau = d w_rel, with phi_rel and w_rel as states (as in MSL)."""

    def __init__(self, name, d=1.0, phi_rel_start=0.0, phi_rel_fixed=False):
        super().__init__(name, True, phi_rel_start, phi_rel_fixed)
        d_ = self.parameter("d", d, "N.m.s/rad", "damping constant", bounds=(0.0, None))
        self.equation(self.tau, d_ * self["w_rel"], "tau = d w_rel")


class IdealGear(Component):
    """Ideal gear without inertia, support fixed: phi_a = ratio phi_b, 0 = ratio tau_a + tau_b."""

    def __init__(self, name, ratio=1.0):
        super().__init__(name)
        r = self.parameter("ratio", ratio, "1", "transmission ratio flange_a.phi/flange_b.phi")
        self.flange_a = self.add_port("flange_a", Flange)
        self.flange_b = self.add_port("flange_b", Flange)
        self.equation(self.flange_a.phi, r * self.flange_b.phi, "phi_a = ratio phi_b")
        self.equation(0.0, r * self.flange_a.tau + self.flange_b.tau, "0 = ratio tau_a + tau_b")


class Torque(Component):
    """Torque source driven by a signal (support fixed): flange.tau = -tau [N m]."""

    def __init__(self, name):
        super().__init__(name)
        self.tau = self.add_port("tau", RealInput)
        self.flange = self.add_port("flange", Flange, required=True)
        self.equation(self.flange.tau, -self.tau.u, "flange.tau = -tau")


class ConstantTorque(Component):
    """Constant torque acting on the flange: flange.tau = -tau_nominal [N m]."""

    def __init__(self, name, tau_nominal=0.0):
        super().__init__(name)
        t = self.parameter("tau_nominal", tau_nominal, "N.m", "torque applied to the flange")
        self.flange = self.add_port("flange", Flange, required=True)
        self.equation(self.flange.tau, -t, "flange.tau = -tau_nominal")


# ---------------------------------------------------------------------- translational
class FixedPosition(Component):
    """Fixed translational flange: flange.s = s0."""

    def __init__(self, name, s0=0.0):
        super().__init__(name)
        s0_ = self.parameter("s0", s0, "m", "fixed position")
        self.flange = self.add_port("flange", TranslationalFlange)
        self.equation(self.flange.s, s0_, "flange.s = s0")


class Mass(Component):
    """Sliding mass: m dv/dt = flange_a.f + flange_b.f, ds/dt = v."""

    def __init__(self, name, m=1.0, s_start=0.0, v_start=0.0, s_fixed=False, v_fixed=False):
        super().__init__(name)
        m_ = self.parameter("m", m, "kg", "mass", bounds="(0, inf)")
        self.flange_a = self.add_port("flange_a", TranslationalFlange)
        self.flange_b = self.add_port("flange_b", TranslationalFlange)
        s = self.state("s", s_start, "m", "absolute position", fixed=s_fixed)
        v = self.state("v", v_start, "m/s", "absolute velocity", fixed=v_fixed)
        self.equation(self.flange_a.s, s, "flange_a.s = s")
        self.equation(self.flange_b.s, s, "flange_b.s = s")
        self.equation(self.der(s), v, "ds/dt = v")
        self.equation(
            m_ * self.der(v), self.flange_a.f + self.flange_b.f, "m dv/dt = sum of forces"
        )


class TranslationalSpringDamper(Component):
    """Linear spring and damper in parallel: f = c (s_rel - s_rel0) + d v_rel."""

    def __init__(self, name, c=1.0, d=0.0, s_rel0=0.0):
        super().__init__(name)
        c_ = self.parameter("c", c, "N/m", "spring constant", bounds=(0.0, None))
        d_ = self.parameter("d", d, "N.s/m", "damping constant", bounds=(0.0, None))
        s0 = self.parameter("s_rel0", s_rel0, "m", "unstretched length")
        self.flange_a = self.add_port("flange_a", TranslationalFlange)
        self.flange_b = self.add_port("flange_b", TranslationalFlange)
        s_rel = self.state("s_rel", 0.0, "m", "relative position", fixed=False)
        f = self.algebraic("f", "N", "force between the flanges")
        self.equation(s_rel, self.flange_b.s - self.flange_a.s, "s_rel definition")
        self.equation(f, c_ * (s_rel - s0) + d_ * self.der(s_rel), "f = c (s_rel - s0) + d v_rel")
        self.equation(self.flange_b.f, f, "flange_b.f = f")
        self.equation(self.flange_a.f, -f, "flange_a.f = -f")


class Force(Component):
    """Force source driven by a signal: flange.f = -f [N]."""

    def __init__(self, name):
        super().__init__(name)
        self.f = self.add_port("f", RealInput)
        self.flange = self.add_port("flange", TranslationalFlange, required=True)
        self.equation(self.flange.f, -self.f.u, "flange.f = -f")


# ---------------------------------------------------------------------- shaft-line parts
def smooth_abs(x, eps):
    """C-infinity |x| [unit of x]: sqrt(x^2 + eps^2) - eps, exact to eps at |x| >> eps."""
    return ca.sqrt(x * x + eps * eps) - eps


def signed_square(w, w_small):
    """w |w| regularised as w sqrt(w^2 + w_small^2) [unit of w squared]: odd, C-infinity, and
    within (w_small/w)^2 / 2 relative of w |w| (a propeller load that reverses with the speed)."""
    return w * ca.sqrt(w * w + w_small * w_small)


class QuadraticSpeedDependentTorque(Component):
    """Load torque growing with the square of the speed: Q = k w |w| against the rotation [N m].

    Modelica.Mechanics.Rotational.Sources.QuadraticSpeedDependentTorque with the load acting
    against the motion in both directions; the propeller law of a fixed-pitch propeller at a
    constant advance ratio (Carlton, *Marine Propellers and Propulsion*, 4th ed. 2019, §6.2:
    Q = K_Q rho n^2 D^5, so k = K_Q rho D^5 / (2 pi)^2 with n = w / 2 pi). The product w |w| is
    regularised as w sqrt(w^2 + w_small^2) (smooth through standstill); the support is fixed.

        flange.tau = k w sqrt(w^2 + w_small^2),   w = d flange.phi / dt
    """

    def __init__(self, name, k=1.0, w_small=1e-3):
        super().__init__(name)
        k_ = self.parameter("k", k, "N.m.s2/rad2", "torque coefficient Q / w^2", (0.0, None))
        ws = self.parameter("w_small", w_small, "rad/s", "regularisation speed", (1e-12, None))
        self.flange = self.add_port("flange", Flange, required=True)
        w = self.algebraic("w", "rad/s", "speed of the flange")
        self.equation(w, self.der(self.flange.phi), "w = dphi/dt")
        tau = self.output("tau", "N.m", "load torque against the rotation")
        self.equation(tau, k_ * signed_square(w, ws), "tau = k w |w|")
        self.equation(self.flange.tau, tau, "flange.tau = tau (the load brakes the shaft)")


#: Wageningen B-series open-water polynomials are written K = sum c J^s (P/D)^t (Ae/A0)^u Z^v
#: (Oosterveld & van Oossanen, *Further computer-analyzed data of the Wageningen B-screw series*,
#: International Shipbuilding Progress 22(251), 1975); :class:`OpenWaterPropeller` takes the
#: coefficient rows (c, s, t, u, v) of a chosen series as data.


def open_water_coefficient(rows, J, P_D, Ae_A0, Z):
    """K = sum over rows (c, s, t, u, v) of c J^s (P/D)^t (Ae/A0)^u Z^v [-] (Kt or Kq)."""
    out = 0.0
    for c, s, t, u, v in rows:
        out = out + c * J**s * P_D**t * Ae_A0**u * Z**v
    return out


class OpenWaterPropeller(Component):
    """Propeller in open water: thrust and torque from Kt(J) and Kq(J) polynomials.

        J = V_a / (n D),   n = w / 2 pi  [rev/s],   V_a = (1 - w_t) V_ship
        T = Kt(J) rho n^2 D^4,   Q = Kq(J) rho n^2 D^5 / eta_R
        K(J) = sum c J^s (P/D)^t (Ae/A0)^u Z^v

    The form of the Wageningen B-series regression (Oosterveld & van Oossanen 1975; Carlton,
    *Marine Propellers and Propulsion*, 4th ed. 2019, §6.4 and Table 6.3 for the coefficients);
    ``kt_rows`` and ``kq_rows`` are its (c, s, t, u, v) coefficient rows, given as data by the
    caller (a series, or a fit to a model-basin test). n^2 is regularised as n sqrt(n^2 + n_s^2)
    and J = V_a n / (n^2 + n_s^2) (finite at standstill). Ports: ``flange`` (the shaft; the
    torque brakes it), ``ship_speed`` (RealInput, m/s). Outputs ``thrust`` [N], ``tau`` [N m],
    ``J`` [-], ``KT``, ``KQ`` [-], ``n`` [rev/s].
    """

    def __init__(
        self,
        name,
        kt_rows,
        kq_rows,
        D=5.0,
        P_D=1.0,
        Ae_A0=0.55,
        Z=4,
        rho=1025.0,
        wake_fraction=0.2,
        eta_R=1.0,
        n_small=1e-2,
    ):
        super().__init__(name)
        D_ = self.parameter("D", D, "m", "propeller diameter", (1e-6, None))
        P_D_ = self.parameter("P_D", P_D, "1", "pitch ratio P/D", (0.0, None))
        A_ = self.parameter("Ae_A0", Ae_A0, "1", "expanded blade area ratio", (0.0, None))
        Z_ = self.parameter("Z", Z, "1", "number of blades", (1.0, None))
        rho_ = self.parameter("rho", rho, "kg/m3", "sea-water density", (0.0, None))
        wt = self.parameter("wake_fraction", wake_fraction, "1", "Taylor wake fraction", (0, 1))
        eR = self.parameter("eta_R", eta_R, "1", "relative rotative efficiency", (1e-6, None))
        ns = self.parameter("n_small", n_small, "1/s", "regularisation speed", (1e-12, None))
        self.flange = self.add_port("flange", Flange, required=True)
        self.ship_speed = self.add_port("ship_speed", RealInput)
        w = self.algebraic("w", "rad/s", "shaft speed")
        self.equation(w, self.der(self.flange.phi), "w = dphi/dt")
        n = self.output("n", "1/s", "propeller speed in revolutions per second")
        self.equation(n, w / (2 * math.pi), "n = w / 2 pi")
        Va = (1 - wt) * self.ship_speed.u
        J = self.output("J", "1", "advance ratio V_a / (n D)")
        self.equation(J, Va * n / ((n * n + ns * ns) * D_), "J = V_a / (n D), regularised")
        KT = self.output("KT", "1", "thrust coefficient")
        KQ = self.output("KQ", "1", "torque coefficient")
        self.equation(KT, open_water_coefficient(kt_rows, J, P_D_, A_, Z_), "Kt(J) polynomial")
        self.equation(KQ, open_water_coefficient(kq_rows, J, P_D_, A_, Z_), "Kq(J) polynomial")
        n2 = n * ca.sqrt(n * n + ns * ns)
        T = self.output("thrust", "N", "propeller thrust")
        self.equation(T, KT * rho_ * n2 * D_**4, "T = Kt rho n^2 D^4")
        tau = self.output("tau", "N.m", "propeller torque against the rotation")
        self.equation(tau, KQ * rho_ * n2 * D_**5 / eR, "Q = Kq rho n^2 D^5 / eta_R")
        self.equation(self.flange.tau, tau, "flange.tau = Q (the propeller brakes the shaft)")


class BearingFriction(Component):
    """Shaft bearing friction to the fixed housing: Coulomb plus viscous [N m].

        tau = (tau_coulomb tanh(w / w_s) + d w),   w = d flange.phi / dt

    The Coulomb part is regularised by tanh over w_s (Modelica's Rotational.Components.
    BearingFriction without stiction; a smooth Stribeck-free law, Armstrong-Hélouvry, Dupont &
    Canudas de Wit, Automatica 30(7), 1994). The torque brakes the flange.
    """

    def __init__(self, name, tau_coulomb=0.0, d=0.0, w_s=0.1):
        super().__init__(name)
        tc = self.parameter("tau_coulomb", tau_coulomb, "N.m", "Coulomb torque", (0.0, None))
        d_ = self.parameter("d", d, "N.m.s/rad", "viscous coefficient", (0.0, None))
        ws = self.parameter("w_s", w_s, "rad/s", "Coulomb regularisation speed", (1e-12, None))
        self.flange = self.add_port("flange", Flange, required=True)
        w = self.algebraic("w", "rad/s", "speed of the flange")
        self.equation(w, self.der(self.flange.phi), "w = dphi/dt")
        tau = self.output("tau", "N.m", "friction torque against the rotation")
        self.equation(tau, tc * ca.tanh(w / ws) + d_ * w, "tau = tau_c tanh(w/w_s) + d w")
        self.equation(self.flange.tau, tau, "flange.tau = tau")


class Clutch(Component):
    """Friction clutch driven by an engagement signal f in [0, 1]:

        tau = f tau_max tanh(w_rel / w_s),   w_rel = d(phi_b - phi_a)/dt

    (Modelica.Mechanics.Rotational.Components.Clutch with the friction law regularised: the
    locked phase is approximated by a slip speed of order w_s tau / tau_max, no state events).
    ``flange_b.tau = tau``, ``flange_a.tau = -tau``; ``phi_rel`` is a state as in the MSL.
    """

    def __init__(self, name, tau_max=1.0, w_s=1e-2, phi_rel_start=0.0):
        super().__init__(name)
        tm = self.parameter("tau_max", tau_max, "N.m", "torque at full engagement", (0.0, None))
        ws = self.parameter("w_s", w_s, "rad/s", "slip regularisation speed", (1e-12, None))
        self.flange_a = self.add_port("flange_a", Flange)
        self.flange_b = self.add_port("flange_b", Flange)
        self.engagement = self.add_port("engagement", RealInput)
        phi_rel = self.state("phi_rel", phi_rel_start, "rad", "relative angle", fixed=False)
        self.equation(phi_rel, self.flange_b.phi - self.flange_a.phi, "phi_rel definition")
        w_rel = self.output("w_rel", "rad/s", "slip speed")
        self.equation(w_rel, self.der(phi_rel), "w_rel = dphi_rel/dt")
        f = ca.fmin(ca.fmax(self.engagement.u, 0.0), 1.0)
        tau = self.output("tau", "N.m", "clutch torque")
        self.equation(tau, f * tm * ca.tanh(w_rel / ws), "tau = f tau_max tanh(w_rel/w_s)")
        self.equation(self.flange_b.tau, tau, "flange_b.tau = tau")
        self.equation(self.flange_a.tau, -tau, "flange_a.tau = -tau")


class SpeedSensor(Component):
    """Ideal speed sensor: w = d flange.phi / dt [rad/s] on a RealOutput; no torque."""

    def __init__(self, name):
        super().__init__(name)
        self.flange = self.add_port("flange", Flange, required=True)
        self.w = self.add_port("w", RealOutput)
        self.equation(self.w.y, self.der(self.flange.phi), "w = dphi/dt")
        self.equation(self.flange.tau, 0.0, "no torque through the sensor")


class TorqueSensor(Component):
    """Ideal torque sensor between two flanges (rigid): tau = flange_a.tau [N m] on a RealOutput.

    phi_a = phi_b, flange_a.tau + flange_b.tau = 0 (Modelica's Rotational.Sensors.TorqueSensor).
    """

    def __init__(self, name):
        super().__init__(name)
        self.flange_a = self.add_port("flange_a", Flange, required=True)
        self.flange_b = self.add_port("flange_b", Flange, required=True)
        self.tau = self.add_port("tau", RealOutput)
        self.equation(self.flange_a.phi, self.flange_b.phi, "rigid: phi_a = phi_b")
        self.equation(self.flange_a.tau + self.flange_b.tau, 0.0, "no inertia")
        self.equation(self.tau.y, self.flange_a.tau, "tau = flange_a.tau")


class Speed(Component):
    """Speed source (Modelica.Mechanics.Rotational.Sources.Speed with exact = true), support
    fixed: the flange turns at the speed of the signal ``w_ref`` [rad/s]:

        d phi / dt = w_ref,   flange.phi = phi,   phi(0) = phi_start (fixed)
    """

    def __init__(self, name, phi_start=0.0):
        super().__init__(name)
        self.w_ref = self.add_port("w_ref", RealInput)
        self.flange = self.add_port("flange", Flange, required=True)
        phi = self.state("phi", phi_start, "rad", "angle of the flange")
        self.equation(self.der(phi), self.w_ref.u, "dphi/dt = w_ref")
        self.equation(self.flange.phi, phi, "flange.phi = phi")
        w = self.output("w", "rad/s", "speed of the flange")
        self.equation(w, self.w_ref.u, "w = w_ref")
