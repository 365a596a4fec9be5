"""Rotational and translational mechanics (Modelica.Mechanics analogues).

Sign convention: a flange's cut torque (force) is positive when it acts *into* the component.
Angles in rad, speeds in rad/s, torques in N m; positions in m, forces in N.
"""

from __future__ import annotations

from .base import Component
from .connectors import Flange, RealInput, TranslationalFlange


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
