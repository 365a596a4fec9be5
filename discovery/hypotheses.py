"""The typed hypothesis library: physics a model may have left out, inserted by graph editing.

Each :class:`Hypothesis` names a kind, a location (a component, a connection or a recording
channel) and one **strength** parameter; at zero strength the edited model equals the original
exactly (the inserted element carries no flow, the modified parameter is unchanged). Kinds and
the component types they are keyed to:

=====================  ==========================  =================================================
kind                   keyed to                    what is inserted (strength [unit])
=====================  ==========================  =================================================
wall heat loss         any gas Volume, heat lump   a ThermalConductor from the heat port to a wall
                       (HeatCapacitor)             at the environment temperature: Q = G (T - T_env)
                                                   (G [W/K])
fouling: UA loss       any heat exchanger (a       UA -> UA (1 - f) in its equations (f [-])
                       component with UA_nominal
                       or UA)
fouling: pressure      a heat exchanger with a     dp_nominal -> dp_nominal (1 + f) (f [-])
drop                   primary pressure loss
extra pressure loss    any fluid connection        a QuadraticLoss inserted into the connection:
                       (a flow path)               dp = k m |m| / rho (k [1/m4], i.e. Pa per
                                                   (kg/s)^2/(kg/m3))
leakage orifice        any gas Volume              a Restriction (Cd = 1, area A [m2]) from a port
                                                   of the volume to the environment (pressure and
                                                   temperature of [environment])
flow-capacity loss     any turbomachine (a         flow_scale -> flow_scale (1 - f) (f [-])
                       component with flow_scale)
efficiency loss        a turbomachine (eff_scale)  eff_scale -> eff_scale (1 - f) (f [-])
schedule shift         timing parameters listed    theta -> theta + d (d [parameter unit])
                       in the set-up
sensor bias            every recorded channel      y_meas = y + b (b [channel unit])
sensor gain            every recorded channel      y_meas = (1 + g) y (g [-])
sensor lag             every recorded channel      not testable on steady recordings (a lag does
                                                   not change a steady value): listed, not scored
=====================  ==========================  =================================================

The parameter modifications (fouling, turbomachine losses, schedule shifts) add a parameter to
the named component and substitute ``p -> p (1 - f)`` (or ``p + d``) in that component's own
equations (:func:`modify_parameter`): a local graph edit that extends a component's equations
without touching the assembly layer. Connected and inserted elements use
:meth:`System.connect` / :meth:`System.insert`.
"""

from __future__ import annotations

import fnmatch
from dataclasses import dataclass, field

import casadi as ca
from seatwin.assembly import System
from seatwin.components.base import Component
from seatwin.components.connectors import FluidPort

#: verdict class of each kind
PHYSICS = "missing physics"
SENSOR = "sensor fault"

#: a hypothesis strength's prefix: "disc_" + kind tag (parameters added to the model)
PREFIX = "disc_"


@dataclass
class Hypothesis:
    """One candidate: ``kind`` at ``location``, with the strength parameter ``strength``.

    ``components``: the component names the location touches (for reporting and for scoring a
    location). ``sign``: +1 when only non-negative strengths are physical, 0 when both signs are
    (sensors, schedule shifts). ``unit``: the strength's unit. ``links``: parameters of the
    inserted elements that follow a condition (the wall / environment temperature) as
    ``{parameter: environment key}``. ``testable``: False with ``reason`` when steady recordings
    cannot show it.
    """

    kind: str
    location: str
    strength: str
    unit: str
    description: str
    components: tuple[str, ...] = ()
    sign: int = 1
    verdict: str = PHYSICS
    links: dict = field(default_factory=dict)
    testable: bool = True
    reason: str = ""
    # how to apply: ("conduct", volume, port) / ("leak", volume, port) / ("loss", a, b)
    # / ("modify", component, parameter, mode) / ("sensor", channel, mode)
    edit: tuple = ()

    @property
    def key(self) -> str:
        return f"{self.kind} @ {self.location}"

    @property
    def is_sensor(self) -> bool:
        return self.verdict == SENSOR

    def as_dict(self) -> dict:
        return {
            "hypothesis": self.kind,
            "location": self.location,
            "strength": self.strength,
            "unit": self.unit,
            "components": list(self.components),
            "verdict": self.verdict,
            "description": self.description,
            "edit": [str(e) for e in self.edit],
        }


def _tag(name: str) -> str:
    return name.replace(".", "_")


def _component(system: System, dotted: str) -> Component:
    comp: Component = system
    for part in dotted.split("."):
        comp = comp._children[part]
    return comp


def _walk(comp: Component, prefix: str = ""):
    for name, child in comp._children.items():
        yield prefix + name, child
        yield from _walk(child, f"{prefix}{name}.")


def _has_param(comp, *names) -> str | None:
    for n in names:
        if n in comp._parameters:
            return n
    return None


def _is_gas_volume(comp) -> bool:
    return type(comp).__name__ == "Volume" and "heat_port" in comp._ports


def _is_heat_lump(comp) -> bool:
    return type(comp).__name__ == "HeatCapacitor" and "port" in comp._ports


def library(system: System, setup, channels: list[str]) -> list[Hypothesis]:
    """Every hypothesis of the library that applies to ``system`` (top level and nested
    components) and to the recorded ``channels``, at zero strength (nothing is edited)."""
    out: list[Hypothesis] = []
    exclude = set(setup.exclude)

    def excluded(name: str) -> bool:
        top = name.split(".")[0]
        return any(fnmatch.fnmatchcase(n, e) for e in exclude for n in (name, top))

    for name, comp in _walk(system):
        if excluded(name):
            continue
        tname = type(comp).__name__
        if _is_gas_volume(comp) or _is_heat_lump(comp):
            port = "heat_port" if _is_gas_volume(comp) else "port"
            out.append(
                Hypothesis(
                    "wall heat loss",
                    name,
                    f"{PREFIX}wall_{_tag(name)}.G",
                    "W/K",
                    f"heat loss Q = G (T - T_env) from {name} ({tname}) to a wall at the "
                    "environment temperature",
                    (name,),
                    edit=("conduct", name, port),
                )
            )
        if _is_gas_volume(comp):
            out.append(
                Hypothesis(
                    "leakage orifice",
                    name,
                    f"{PREFIX}leak_{_tag(name)}.A",
                    "m2",
                    f"leak from {name} to the environment through an orifice of area A (Cd = 1)",
                    (name,),
                    edit=("leak", name),
                )
            )
        ua = _has_param(comp, "UA_nominal", "UA")
        if ua is not None:
            out.append(
                Hypothesis(
                    "fouling: UA loss",
                    name,
                    f"{name}.{PREFIX}UA_loss",
                    "1",
                    f"fouling of heat exchanger {name}: {ua} -> {ua} (1 - f)",
                    (name,),
                    edit=("modify", name, ua, "loss", "UA_loss"),
                )
            )
            if "dp_nominal" in comp._parameters:
                out.append(
                    Hypothesis(
                        "fouling: pressure drop",
                        name,
                        f"{name}.{PREFIX}dp_increase",
                        "1",
                        f"fouling of heat exchanger {name}: dp_nominal -> dp_nominal (1 + f)",
                        (name,),
                        edit=("modify", name, "dp_nominal", "gain", "dp_increase"),
                    )
                )
        if "flow_scale" in comp._parameters and "eff_scale" in comp._parameters:
            out.append(
                Hypothesis(
                    "flow-capacity loss",
                    name,
                    f"{name}.{PREFIX}flow_loss",
                    "1",
                    f"turbomachine {name}: flow_scale -> flow_scale (1 - f)",
                    (name,),
                    edit=("modify", name, "flow_scale", "loss", "flow_loss"),
                )
            )
            out.append(
                Hypothesis(
                    "efficiency loss",
                    name,
                    f"{name}.{PREFIX}eff_loss",
                    "1",
                    f"turbomachine {name}: eff_scale -> eff_scale (1 - f)",
                    (name,),
                    edit=("modify", name, "eff_scale", "loss", "eff_loss"),
                )
            )
    # schedules named in the set-up (timing parameters, possibly with * patterns)
    params = {}
    for cname, comp in [("", system), *_walk(system)]:
        for pname, par in comp._parameters.items():
            params[f"{cname}.{pname}" if cname else pname] = par
    for pattern in setup.schedules:
        for full in sorted(n for n in params if fnmatch.fnmatchcase(n, pattern)):
            cname, _, pname = full.rpartition(".")
            out.append(
                Hypothesis(
                    "schedule shift",
                    full,
                    f"{cname}.{PREFIX}shift_{pname}",
                    params[full].unit,
                    f"schedule {full} shifted: {pname} -> {pname} + d",
                    (cname,),
                    sign=0,
                    edit=("modify", cname, pname, "shift", f"shift_{pname}"),
                )
            )
    # flow paths: every connection between two fluid ports of this level
    for ra, rb in system._connections:
        pa, pb = system.resolve(ra), system.resolve(rb)
        if pa.connector is not FluidPort or pb.connector is not FluidPort:
            continue
        a, b = System._name(ra), System._name(rb)
        ca_, cb_ = ra[0][0] if ra[0] else system.name, rb[0][0] if rb[0] else system.name
        if excluded(ca_) or excluded(cb_):
            continue
        out.append(
            Hypothesis(
                "extra pressure loss",
                f"{a} -- {b}",
                f"{PREFIX}loss_{_tag(ca_)}_{_tag(cb_)}.dp_nominal",
                "1/m4",
                f"extra pressure loss dp = k m|m|/rho in the flow path {a} -- {b}",
                (ca_, cb_),
                edit=("loss", a, b),
            )
        )
    for ch in channels:
        unit = setup.channel(ch).unit
        out.append(
            Hypothesis(
                "sensor bias",
                ch,
                f"sensor:bias:{ch}",
                unit,
                f"the {ch} sensor reads y + b",
                (),
                sign=0,
                verdict=SENSOR,
                edit=("sensor", ch, "bias"),
            )
        )
        out.append(
            Hypothesis(
                "sensor gain",
                ch,
                f"sensor:gain:{ch}",
                "1",
                f"the {ch} sensor reads (1 + g) y",
                (),
                sign=0,
                verdict=SENSOR,
                edit=("sensor", ch, "gain"),
            )
        )
        out.append(
            Hypothesis(
                "sensor lag",
                ch,
                f"sensor:lag:{ch}",
                "s",
                f"the {ch} sensor lags (first order)",
                (),
                sign=1,
                verdict=SENSOR,
                testable=False,
                reason="a first-order lag does not change a steady value: record transients",
                edit=("sensor", ch, "lag"),
            )
        )
    return out


# ---------------------------------------------------------------------------------- editing
def modify_parameter(comp: Component, parameter: str, new: str, mode: str, value=0.0) -> str:
    """Add the parameter ``new`` to ``comp`` and substitute ``parameter`` in its equations:

    ``mode="loss"``: p -> p (1 - new); ``"gain"``: p -> p (1 + new); ``"shift"``: p -> p + new.
    At ``new = 0`` the equations are unchanged. Returns the new parameter's local name.
    (A local edit of one component's equations; children are not touched.)
    """
    par = comp._parameters[parameter]
    if mode == "shift":
        unit, desc, bounds = par.unit, f"shift of {parameter} (discovered)", (None, None)
    else:
        unit, bounds = "1", ((None, 1.0) if mode == "loss" else (-1.0, None))
        desc = f"relative {'loss' if mode == 'loss' else 'increase'} of {parameter} (discovered)"
    s = comp.parameter(new, value, unit, desc, bounds=bounds, provenance="discovered")
    p = par.sym
    expr = {"loss": p * (1.0 - s), "gain": p * (1.0 + s), "shift": p + s}[mode]
    for eq in comp._equations:
        eq.residual = ca.substitute(eq.residual, p, expr)
    return new


def _environment_components(system: System, hyp: Hypothesis, medium=None):
    from seatwin.components.thermal import FixedTemperature

    tag = hyp.strength.split(".")[0]
    if medium is None:
        wall = system.add(FixedTemperature(f"{tag}_env", T=293.15))
        return wall, {f"{tag}_env.T": "temperature"}
    from seatwin.components.fluid import Ambient

    env = system.add(Ambient(f"{tag}_env", medium, p=1.01325e5, T=293.15))
    return env, {f"{tag}_env.p": "pressure", f"{tag}_env.T": "temperature"}


def _port_by_name(system: System, dotted: str):
    cname, _, pname = dotted.rpartition(".")
    return _component(system, cname)._ports[pname]


def apply(system: System, hyp: Hypothesis, value: float = 0.0, typical_flow: float = 1.0) -> dict:
    """Insert ``hyp`` into ``system`` (edited in place) with strength ``value``.

    Returns the links ``{parameter: environment key}`` of the inserted elements (set at each
    point from the set-up's environment). Sensor hypotheses edit nothing (they act on the
    measurement, :mod:`seatwin.discovery.evaluate`).
    """
    from seatwin.components.fluid import QuadraticLoss, Restriction
    from seatwin.components.thermal import ThermalConductor

    kind = hyp.edit[0]
    if kind == "sensor":
        return {}
    if kind == "modify":
        _, cname, pname, mode, new = hyp.edit
        modify_parameter(_component(system, cname), pname, PREFIX + new, mode, value)
        return {}
    if kind == "conduct":
        _, vname, port = hyp.edit
        vol = _component(system, vname)
        tag = hyp.strength.split(".")[0]
        g = system.add(ThermalConductor(tag, G=value))
        g._parameters["G"].provenance = "discovered"
        wall, links = _environment_components(system, hyp)
        system.connect(vol._ports[port], g.port_a)
        system.connect(g.port_b, wall.port)
        return links
    if kind == "leak":
        _, vname = hyp.edit
        vol = _component(system, vname)
        tag = hyp.strength.split(".")[0]
        free = [p for p in getattr(vol, "fluid_ports", []) if not _connected(system, vol, p.name)]
        port = free[0] if free else vol.fluid_ports[0]
        leak = system.add(Restriction(tag, vol.medium, Cd=1.0, A=value))
        leak._parameters["A"].provenance = "discovered"
        env, links = _environment_components(system, hyp, vol.medium)
        system.connect(port, leak.port_a)
        system.connect(leak.port_b, env.port)
        return links
    if kind == "loss":
        _, a, b = hyp.edit
        pa, pb = _port_by_name(system, a), _port_by_name(system, b)
        medium = getattr(pa.owner, "medium", None) or getattr(pb.owner, "medium", None)
        tag = hyp.strength.split(".")[0]
        # dp = k m sqrt(m^2 + m_small^2) / rho with k = dp_nominal: nominal point 1 kg/s at
        # 1 kg/m3 and m_small = 1e-3 typical_flow (so k = dp_nominal / sqrt(1 + m_small^2))
        loss = QuadraticLoss(
            tag,
            medium,
            dp_nominal=value,
            m_flow_nominal=1.0,
            rho_nominal=1.0,
            m_small_fraction=1e-3 * typical_flow,
        )
        loss._parameters["dp_nominal"].provenance = "discovered"
        system.insert(loss, between=(pa, pb))
        return {}
    raise ValueError(f"hypothesis {hyp.key}: unknown edit {kind!r}")


def _connected(system: System, comp: Component, port: str) -> bool:
    path = system._path_to(comp)
    ref = (path, port)
    return any(ref in pair for pair in system._connections)


#: closure features that can be written with a component's own mass flow m_flow [kg/s]
FLOW_FEATURES = {"1": 0, "m^": 1, "m^^2": 2}


def closure_insertable(hyp: Hypothesis, features) -> bool:
    """Whether a closure of ``hyp``'s strength in ``features`` can be written into the model:
    a parameter modification on a component with its own ``m_flow``, features of m only."""
    return hyp.edit[:1] == ("modify",) and set(features) <= set(FLOW_FEATURES)


def apply_closure(system: System, hyp: Hypothesis, coefficients: dict, m_ref: float) -> list[str]:
    """Insert ``hyp`` with its strength replaced by the closure
    ``s = sum_k xi_k (m_flow / m_ref)^p_k`` (features of :data:`FLOW_FEATURES`), in the named
    component's own equations; the coefficients become parameters ``disc_closure_<p>``
    (status discovered). Returns their dotted names."""
    apply(system, hyp, 0.0)
    _, cname, _, _, new = hyp.edit
    comp = _component(system, cname)
    if "m_flow" not in comp._variables:
        raise ValueError(f"closure at {cname}: the component has no own m_flow variable")
    s_sym = comp._parameters[PREFIX + new].sym
    m = comp._variables["m_flow"].sym
    expr = 0.0
    names = []
    for feat, xi in coefficients.items():
        if xi == 0.0:
            continue
        p = FLOW_FEATURES[feat]
        unit = hyp.unit
        sym = comp.parameter(
            f"{PREFIX}closure_{p}",
            xi,
            unit,
            f"closure coefficient of (m_flow / {m_ref:.6g} kg/s)^{p} (discovered)",
            provenance="discovered",
        )
        expr = expr + sym * (m / m_ref) ** p
        names.append(f"{cname}.{PREFIX}closure_{p}")
    for eq in comp._equations:
        eq.residual = ca.substitute(eq.residual, s_sym, ca.SX(expr))
    return names
