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
blow-by                a gas chamber with a free   a Restriction (Cd = 1, area A [m2]) from the
                       ``leak`` FluidPort (a       chamber's leak port to a crankcase at the
                       cylinder: own states m, T)  environment's pressure and temperature, inserted
                       in every copy of a repeated into every unit of the group with one shared
                       unit                        A (a ``*`` pattern over the units, so the units
                                                   stay copies of each other)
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

**Repeated units** (blow-by). Chambers that sit at the same local path (``cyl``) inside sibling
subsystems of one type (the units ``unit1`` ... ``unit8`` of an engine, all ``CylinderUnit``)
form one group, named by the ``*`` pattern of the units' names (``unit*.cyl``: the names'
common prefix and suffix around ``*``, used only when it matches exactly the group's units).
The edit adds the same elements to every unit and the strength is the pattern
``unit*.disc_blowby_cyl.A``: the evaluator sets every unit's area to the one value and
differentiates along the direction that moves them all alike, so the units keep equal
parameters (a periodic solver that solves one cylinder for all keeps doing so). A chamber not in
repeated units is a group of one. An orifice's response at zero area is not its derivative
there: the upwind enthalpy transport of a port is smoothed over the flow reversal
(:func:`seatwin.components.engine_functions.enthalpy_flow`), so at zero flow the derivative
carries half the chamber's and half the crankcase's enthalpy out, where any real leak carries
the chamber's. Blow-by is therefore scored on its secant signature ``(y(A) - y(0)) / A``
(``signature = "secant"``, :mod:`seatwin.discovery.pipeline`).

A set-up's ``[hypotheses] exclude`` patterns leave components out; ``include`` patterns take
components back in although an ``exclude`` pattern matches them (``exclude = ["unit*"]`` with
``include = ["unit*.cyl"]``: of the units only their cylinders are tested).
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


def is_sensor(name: str) -> bool:
    """Whether a hypothesis or channel name is a sensor fault (``sensor:<kind>:<channel>``)."""
    return name.startswith("sensor:")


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
    # / ("blowby", local tag, chamber, chamber, ...) (one chamber per unit of the group)
    edit: tuple = ()
    #: how the score test takes the signature: "derivative" (at zero strength) or "secant"
    #: ((y(beta) - y(0)) / beta at a trial strength: for an orifice, module docstring)
    signature: str = "derivative"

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
            "signature": self.signature,
        }


def _tag(name: str) -> str:
    return name.replace(".", "_")


def _component(system: System, dotted: str) -> Component:
    comp: Component = system
    for part in dotted.split("."):
        comp = comp.children[part]
    return comp


def _walk(comp: Component, prefix: str = ""):
    for name, child in comp.children.items():
        yield prefix + name, child
        yield from _walk(child, f"{prefix}{name}.")


def _has_param(comp, *names) -> str | None:
    for n in names:
        if n in comp.parameters:
            return n
    return None


def _is_gas_volume(comp) -> bool:
    return type(comp).__name__ == "Volume" and "heat_port" in comp.ports


def _is_heat_lump(comp) -> bool:
    return type(comp).__name__ == "HeatCapacitor" and "port" in comp.ports


def _is_leaky_chamber(comp) -> bool:
    """A gas chamber with a spare leak path: a component with a medium, its own states ``m``
    (gas mass [kg]) and ``T`` [K] (a control volume such as an engine cylinder) and an optional
    FluidPort named ``leak`` (unconnected: closed)."""
    port = comp.ports.get("leak")
    if port is None or port.connector is not FluidPort or port.required:
        return False
    v = comp.variables
    return getattr(comp, "medium", None) is not None and all(
        k in v and v[k].kind == "state" for k in ("m", "T")
    )


def _port_free(system: System, dotted: str, port: str) -> bool:
    """Whether the port ``port`` of the component ``dotted`` is connected at no level from its
    parent subsystem up to ``system``."""
    parts = dotted.split(".")
    target = _component(system, dotted).ports[port]
    for k in range(len(parts) - 1, -1, -1):
        level = _component(system, ".".join(parts[:k])) if k else system
        if isinstance(level, System) and level.is_connected(target):
            return False
    return True


def _name_pattern(names: list[str]) -> str:
    """``prefix*suffix`` of names (their common prefix and suffix around one ``*``)."""
    import os

    prefix = os.path.commonprefix(names)
    suffix = os.path.commonprefix([n[len(prefix) :][::-1] for n in names])[::-1]
    return f"{prefix}*{suffix}"


def _chamber_groups(system: System, chambers: list[str]) -> list[tuple[str, str, list[str]]]:
    """The chambers grouped by repeated unit: ``(location, tag, members)``. Chambers at the
    same local name inside sibling subsystems of one type (with the same component type) form
    one group located at ``<units pattern>.<local>`` when the pattern of the units' names
    matches exactly those siblings; any other chamber is a group of one."""
    groups: dict[tuple, list[str]] = {}
    for name in chambers:
        parts = name.split(".")
        if len(parts) < 2:
            groups[(name,)] = [name]
            continue
        unit = _component(system, ".".join(parts[:-1]))
        key = (".".join(parts[:-2]), type(unit), parts[-1], type(_component(system, name)))
        groups.setdefault(key, []).append(name)
    out = []
    for key, members in groups.items():
        if len(key) == 1 or len(members) < 2:
            out.extend((m, _tag(m.split(".")[-1]), [m]) for m in members)
            continue
        outer, _, local, _ = key
        holder = _component(system, outer) if outer else system
        units = [m.split(".")[-2] for m in members]
        pattern = _name_pattern(units)
        matched = [c for c in holder.children if fnmatch.fnmatchcase(c, pattern)]
        if sorted(matched) != sorted(units):  # the pattern would reach other subsystems
            out.extend((m, _tag(local), [m]) for m in members)
            continue
        where = f"{outer}.{pattern}" if outer else pattern
        out.append((f"{where}.{local}", _tag(local), sorted(members)))
    return out


def library(system: System, setup, channels: list[str]) -> list[Hypothesis]:
    """Every hypothesis of the library that applies to ``system`` (top level and nested
    components) and to the recorded ``channels``, at zero strength (nothing is edited)."""
    out: list[Hypothesis] = []
    exclude = set(setup.exclude)
    include = set(setup.include)

    def excluded(name: str) -> bool:
        if any(fnmatch.fnmatchcase(name, i) for i in include):
            return False
        top = name.split(".")[0]
        return any(fnmatch.fnmatchcase(n, e) for e in exclude for n in (name, top))

    chambers = [
        name
        for name, comp in _walk(system)
        if not excluded(name) and _is_leaky_chamber(comp) and _port_free(system, name, "leak")
    ]
    for location, tag, members in _chamber_groups(system, chambers):
        unit = location.rpartition(".")[0]
        prefix = f"{unit}." if unit else ""
        kind = type(_component(system, members[0])).__name__
        n = len(members)
        out.append(
            Hypothesis(
                "blow-by",
                location,
                f"{prefix}{PREFIX}blowby_{tag}.A",
                "m2",
                f"blow-by: gas leaking from {location} ({n} {kind}"
                + (" chambers, the same orifice area A in every unit" if n > 1 else "")
                + ") through its leak port and an orifice of area A (Cd = 1) to a crankcase "
                "at the environment pressure and temperature",
                tuple(members),
                edit=("blowby", tag, *members),
                signature="secant",
            )
        )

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
            if "dp_nominal" in comp.parameters:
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
        if "flow_scale" in comp.parameters and "eff_scale" in comp.parameters:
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
        for pname, par in comp.parameters.items():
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
    for ra, rb in system.connection_refs:
        pa, pb = system.resolve(ra), system.resolve(rb)
        if pa.connector is not FluidPort or pb.connector is not FluidPort:
            continue
        a, b = System.ref_name(ra), System.ref_name(rb)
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
    par = comp.parameters[parameter]
    if mode == "shift":
        unit, desc, bounds = par.unit, f"shift of {parameter} (discovered)", (None, None)
    else:
        unit, bounds = "1", ((None, 1.0) if mode == "loss" else (-1.0, None))
        desc = f"relative {'loss' if mode == 'loss' else 'increase'} of {parameter} (discovered)"
    s = comp.parameter(new, value, unit, desc, bounds=bounds, provenance="discovered")
    p = par.sym
    expr = {"loss": p * (1.0 - s), "gain": p * (1.0 + s), "shift": p + s}[mode]
    comp.substitute(p, expr, desc)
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
    return _component(system, cname).ports[pname]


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
        g.parameters["G"].provenance = "discovered"
        wall, links = _environment_components(system, hyp)
        system.connect(vol.ports[port], g.port_a)
        system.connect(g.port_b, wall.port)
        return links
    if kind == "leak":
        _, vname = hyp.edit
        vol = _component(system, vname)
        tag = hyp.strength.split(".")[0]
        free = [p for p in getattr(vol, "fluid_ports", []) if not _connected(system, vol, p.name)]
        port = free[0] if free else vol.fluid_ports[0]
        leak = system.add(Restriction(tag, vol.medium, Cd=1.0, A=value))
        leak.parameters["A"].provenance = "discovered"
        env, links = _environment_components(system, hyp, vol.medium)
        system.connect(port, leak.port_a)
        system.connect(leak.port_b, env.port)
        return links
    if kind == "blowby":
        from seatwin.components.fluid import Ambient

        _, tag, *members = hyp.edit
        links = {}
        unit_pattern = hyp.strength.rsplit(".", 2)[0] if hyp.strength.count(".") > 1 else ""
        for cname in members:
            chamber = _component(system, cname)
            parent = cname.rpartition(".")[0]
            holder = _component(system, parent) if parent else system
            el = f"{PREFIX}blowby_{tag}"
            leak = holder.add(Restriction(el, chamber.medium, Cd=1.0, A=value))
            leak.parameters["A"].provenance = "discovered"
            env = holder.add(Ambient(f"{el}_env", chamber.medium, p=1.01325e5, T=293.15))
            holder.connect(chamber.ports["leak"], leak.port_a)
            holder.connect(leak.port_b, env.port)
            where = f"{unit_pattern}." if unit_pattern else ""
            links.update({f"{where}{el}_env.p": "pressure", f"{where}{el}_env.T": "temperature"})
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
        loss.parameters["dp_nominal"].provenance = "discovered"
        system.insert(loss, between=(pa, pb))
        return {}
    raise ValueError(f"hypothesis {hyp.key}: unknown edit {kind!r}")


def _connected(system: System, comp: Component, port: str) -> bool:
    return system.is_connected(comp.ports[port])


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
    if "m_flow" not in comp.variables:
        raise ValueError(f"closure at {cname}: the component has no own m_flow variable")
    s_sym = comp.parameters[PREFIX + new].sym
    m = comp.variables["m_flow"].sym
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
    comp.substitute(s_sym, ca.SX(expr), f"closure of {new} in the component's mass flow")
    return names
