"""Turbocharger components: map-driven compressor and turbine, the shaft with its bearing losses.

The maps (:mod:`seatwin.components.turbomachinery.maps`) are structural (a map object is a
constructor argument, like a medium); their multipliers for flow, pressure ratio, efficiency and
speed are symbolic parameters, the calibration knobs of the seed paper (Table 4). Shaft speed is
``w = der(flange.phi)`` of the rotational flange (the flange carries angle and torque, as in
Modelica). Flow is taken as forward (inlet ``port_a`` to outlet ``port_b``): the maps extrapolate
smoothly to small and reversed flows, which transients do not reach in normal operation.

Thermodynamics (Watson & Janota, *Turbocharging the Internal Combustion Engine*, 1982, ch. 3–4)::

    compressor:  T_out,s = T_in PR^((g-1)/g),   h_out = h_in + (h(T_out,s) - h_in) / eta
    turbine:     T_out,s = T_in PR^(-(g-1)/g),  h_out = h_in - eta (h_in - h(T_out,s))
    power P = m (h_out - h_in),  flange torque tau = P w / (w^2 + w_small^2 exp(-(w/w_small)^2))

with g = gamma(T_in, xb) of the medium at the inlet (the isentropic exponent over the process is
taken at the inlet temperature: documented approximation, below 0.3 % on the temperature rise of
a compressor at PR 4 with the NASA air properties).

The torque regularisation only acts near standstill: the denominator is at least w_small^2
(so tau is finite and smooth through w = 0, tau = 0 there), and its correction term
w_small^2 exp(-(w/w_small)^2) falls below 1e-16 w^2 for |w| > 6 w_small, so tau w = P to
round-off at every running speed and the shaft conserves energy exactly. (A plain
P w / (w^2 + w_small^2) would lose the fraction w_small^2 / w^2 of the power at all speeds.)
"""

from __future__ import annotations

import casadi as ca

from ..base import Component
from ..connectors import Flange, FluidPort
from ..fluid import _FluidComponent, _require_gas, _sym_medium
from .maps import P_REF, T_REF, CompressorMap, MechanicalLosses, TurbineMap

#: regularisation speed of torque = power / speed [rad/s] (acts only for |w| < ~6 W_SMALL)
W_SMALL = 1.0


def _torque_from_power(P, w):
    """tau = P w / (w^2 + W_SMALL^2 exp(-(w/W_SMALL)^2)): P / w for |w| >> W_SMALL, 0 at w = 0.

    C-infinity; the denominator is >= W_SMALL^2 (u + exp(-u) >= 1), so tau is bounded for any w;
    tau w = P to round-off for |w| > 6 W_SMALL (exp(-36) < 1e-15).
    """
    x = w / W_SMALL
    return P * w / (w * w + W_SMALL**2 * ca.exp(-x * x))


class _Turbomachine(_FluidComponent):
    def _machine_ports(self, T_start):
        self.port_a = self.add_port("port_a", FluidPort, required=True)
        self.port_b = self.add_port("port_b", FluidPort, required=True)
        self.flange = self.add_port("flange", Flange, required=True)
        m = self.algebraic(
            "m_flow", "kg/s", "mass flow from inlet port_a to outlet port_b", 1.0, 1.0
        )
        w = self.algebraic("w", "rad/s", "shaft speed", 1000.0, 1000.0)
        self.equation(w, self.der(self.flange.phi), "w = der(flange.phi)")
        self.equation(self.port_a.m_flow, m, "port_a.m_flow = m_flow")
        self.equation(self.port_b.m_flow, -m, "port_b.m_flow = -m_flow")
        xb = self.port_a.in_stream("xb_outflow")
        self.equation(self.port_b.xb_outflow, xb, "composition passed on")
        self.equation(
            self.port_a.xb_outflow, self.port_b.in_stream("xb_outflow"), "reverse composition"
        )
        self.equation(
            self.port_a.h_outflow, self.port_b.in_stream("h_outflow"), "reverse flow enthalpy"
        )
        h_in = self.port_a.in_stream("h_outflow")
        T_in = self._inflow_temperature("T_in", self.port_a, T_start, xb)
        return m, w, xb, h_in, T_in

    def _power(self, m, w, xb, h_in, T_in, h_out):
        P = self.algebraic("power", "W", "power absorbed by the gas, m (h_out - h_in)", 0.0, 1e5)
        T_out = self.algebraic("T_out", "K", "outlet total temperature", 400.0, 400.0)
        sm = _sym_medium(self.medium)
        self.equation(self.port_b.h_outflow, h_out, "outlet enthalpy")
        self.equation(sm.h(T_out, xb), h_out, "outlet temperature from h")
        self.equation(P, m * (h_out - h_in), "power P = m (h_out - h_in)")
        self.equation(self.flange.tau, _torque_from_power(P, w), "flange torque = P / w")
        return P, T_out


class Compressor(_Turbomachine):
    """Map-driven centrifugal compressor (beta-line map, corrected quantities).

    Unknown ``beta`` [-] (position on the speed line) follows from the outlet pressure::

        N_corr = w / sqrt(T_in / T_ref);   (m_corr, PR, eta) = map(N_corr, beta, multipliers)
        m_flow = m_corr (p_in / p_ref) / sqrt(T_in / T_ref);   p_out = PR p_in

    Parameters: ``flow_scale``, ``pr_scale``, ``eff_scale``, ``speed_scale`` [-] map multipliers.
    Variables: ``beta``, ``PR``, ``eta``, ``N_corr`` [rad/s], ``surge_margin`` [-]
    (PR_surge(m_corr)/PR - 1), ``power`` [W], ``T_out`` [K].
    """

    def __init__(
        self,
        name,
        medium,
        cmap: CompressorMap,
        flow_scale=1.0,
        pr_scale=1.0,
        eff_scale=1.0,
        speed_scale=1.0,
        T_start=300.0,
        beta_start=0.5,
    ):
        super().__init__(name)
        _require_gas(medium, name)
        self.medium, self.map = medium, cmap
        fs = self.parameter(
            "flow_scale", flow_scale, "1", "compressor mass-flow multiplier", (0.1, 10.0)
        )
        ps = self.parameter(
            "pr_scale", pr_scale, "1", "compressor (PR - 1) multiplier", (0.1, 10.0)
        )
        es = self.parameter(
            "eff_scale", eff_scale, "1", "compressor efficiency multiplier", (0.1, 2.0)
        )
        ss = self.parameter(
            "speed_scale", speed_scale, "1", "compressor speed multiplier", (0.1, 10.0)
        )
        m, w, xb, h_in, T_in = self._machine_ports(T_start)
        beta = self.algebraic("beta", "1", "beta-line coordinate on the map", beta_start, 1.0)
        N_corr = self.algebraic("N_corr", "rad/s", "corrected speed", 1000.0, 1000.0)
        PR = self.algebraic("PR", "1", "total pressure ratio", 2.0, 1.0)
        eta = self.algebraic("eta", "1", "isentropic efficiency", 0.8, 1.0)
        theta = T_in / T_REF
        self.equation(N_corr, w / ca.sqrt(theta), "corrected speed")
        m_corr, PR_map, eta_map = cmap.evaluate(N_corr, beta, fs, ps, es, ss)
        self.equation(PR, PR_map, "map pressure ratio")
        self.equation(eta, eta_map, "map efficiency")
        self.equation(m * ca.sqrt(theta), m_corr * self.port_a.p / P_REF, "map corrected flow")
        self.equation(self.port_b.p, PR * self.port_a.p, "p_out = PR p_in")
        sm = _sym_medium(medium)
        g = sm.gamma(T_in, xb)
        T_s = T_in * PR ** ((g - 1.0) / g)
        h_out = h_in + (sm.h(T_s, xb) - h_in) / eta
        self._power(m, w, xb, h_in, T_in, h_out)
        sml = self.algebraic("surge_margin", "1", "PR_surge(m_corr) / PR - 1", 0.2)
        self.equation(
            sml,
            cmap.surge_pressure_ratio(m * ca.sqrt(theta) * P_REF / self.port_a.p, fs, ps) / PR
            - 1.0,
            "surge margin",
        )


class Turbine(_Turbomachine):
    """Map-driven radial/axial turbine (flow and efficiency against speed parameter and PR).

    Equations (total-to-static pressure ratio PR = p_in / p_out)::

        phi, eta = map(w / sqrt(T_in), PR, multipliers);  m_flow = phi p_in / sqrt(T_in)

    Parameters: ``flow_scale``, ``eff_scale``, ``speed_scale`` [-]. Variables ``PR``, ``eta``,
    ``power`` [W] (negative: delivered by the gas), ``T_out`` [K].
    """

    def __init__(
        self,
        name,
        medium,
        tmap: TurbineMap,
        flow_scale=1.0,
        eff_scale=1.0,
        speed_scale=1.0,
        T_start=700.0,
    ):
        super().__init__(name)
        _require_gas(medium, name)
        self.medium, self.map = medium, tmap
        fs = self.parameter(
            "flow_scale", flow_scale, "1", "turbine mass-flow multiplier", (0.1, 10.0)
        )
        es = self.parameter(
            "eff_scale", eff_scale, "1", "turbine efficiency multiplier", (0.1, 2.0)
        )
        ss = self.parameter(
            "speed_scale", speed_scale, "1", "turbine speed multiplier", (0.1, 10.0)
        )
        m, w, xb, h_in, T_in = self._machine_ports(T_start)
        PR = self.algebraic("PR", "1", "total-to-static pressure ratio", 2.0, 1.0)
        eta = self.algebraic("eta", "1", "total-to-static efficiency", 0.8, 1.0)
        self.equation(PR, self.port_a.p / self.port_b.p, "PR = p_in / p_out")
        phi, eta_map = tmap.evaluate(w / ca.sqrt(T_in), PR, fs, es, ss)
        self.equation(eta, eta_map, "map efficiency")
        self.equation(m * ca.sqrt(T_in), phi * self.port_a.p, "map flow parameter")
        sm = _sym_medium(medium)
        g = sm.gamma(T_in, xb)
        T_s = T_in * PR ** (-(g - 1.0) / g)
        h_out = h_in - eta * (h_in - sm.h(T_s, xb))
        self._power(m, w, xb, h_in, T_in, h_out)


class TurbochargerShaft(Component):
    """Turbocharger rotor: J dw/dt = tau_a + tau_b - tau_loss(w), dphi/dt = w.

    ``tau_loss`` from the bearing-loss table (:class:`MechanicalLosses`) scaled by ``loss_scale``.
    Flanges ``flange_a`` (compressor side) and ``flange_b`` (turbine side).
    """

    def __init__(
        self,
        name,
        J=1.0,
        losses: MechanicalLosses | None = None,
        loss_scale=1.0,
        w_start=1000.0,
        w_fixed=False,
    ):
        super().__init__(name)
        J_ = self.parameter("J", J, "kg.m2", "rotor moment of inertia", "(0, inf)")
        ls = self.parameter("loss_scale", loss_scale, "1", "bearing-loss multiplier", (0.0, 10.0))
        self.flange_a = self.add_port("flange_a", Flange, required=True)
        self.flange_b = self.add_port("flange_b", Flange, required=True)
        phi = self.state("phi", 0.0, "rad", "rotor angle", fixed=False)
        w = self.state("w", w_start, "rad/s", "rotor speed", fixed=w_fixed, nominal=1000.0)
        loss = self.algebraic("tau_loss", "N.m", "bearing loss torque", 10.0)
        rpm = self.algebraic("rpm", "rev/min", "rotor speed in rev/min", 10000.0, 10000.0)
        self.equation(self.flange_a.phi, phi, "flange_a.phi = phi")
        self.equation(self.flange_b.phi, phi, "flange_b.phi = phi")
        self.equation(self.der(phi), w, "dphi/dt = w")
        self.equation(
            loss, losses.torque(w, ls) if losses is not None else 0.0 * w, "bearing loss torque"
        )
        self.equation(
            J_ * self.der(w),
            self.flange_a.tau + self.flange_b.tau - loss,
            "J dw/dt = sum of torques - losses",
        )
        self.equation(rpm, w * 30.0 / 3.141592653589793, "rpm = w 60 / (2 pi)")
