"""What discovery needs to know about a model: its conditions, channels, calibration priors.

A discovery set-up is a TOML file (data only: read with :mod:`tomllib`, nothing in it is
executed) next to the model's builder, ``<builder module>_discovery.toml``::

    [model]
    builder = "seatwin.models.air_line:build_air_line"   # "module:callable" returning a System
    name = "air_line"

    [conditions.p_supply]          # a recording condition column ...
    parameter = "supply.p"         # ... sets this parameter of the system at each point
    unit = "Pa"
    low = 1.1e5
    high = 3.0e5

    [channels.m_flow]              # a recording channel ...
    variable = "outlet.m_flow"     # ... is this variable of the solved model
    unit = "kg/s"
    sigma = 0.002                  # the sensor's standard uncertainty [unit]
    plausible = [0.0, 5.0]

    [[calibration]]                # an existing calibration parameter and its prior
    name = "outlet.Cd"
    prior_sigma = 0.04             # standard deviation of the prior [parameter unit]
    lower = 0.5                    # admissible range of the refit
    upper = 1.0

    [environment]                  # where heat and leaks go (hypotheses of the library)
    temperature = "T_coolant"      # a condition name, or a number [K]
    pressure = 1.0e5               # a condition name, or a number [Pa]

    [hypotheses]                   # optional: schedules (timing parameters) to test
    schedules = []
    exclude = []                   # locations (component names, * patterns) not to test
    include = []                   # tested although an exclude pattern matches them

    [sensors.m_filter]             # optional: the sensors a plant could add ...
    variable = "filter.m_flow"     # ... a variable of the solved model, not recorded
    unit = "kg/s"
    sigma = 0.003                  # the sensor's standard uncertainty [unit]

Without ``[sensors.X]`` tables, the candidate sensors of the discriminating experiment are the
model's own pressures, temperatures and mass flows at default uncertainties
(:mod:`seatwin.discovery.sensors`); with them, only the declared ones.

Everything is SI. :func:`read_setup` checks the file and names the key at fault.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from seatwin.models.recordings import Channel, Condition, RecordingSchema


class SetupError(ValueError):
    """A malformed discovery set-up: the message names the file and the key."""


@dataclass(frozen=True)
class ConditionSpec:
    name: str
    parameter: str
    unit: str
    low: float
    high: float
    description: str = ""


@dataclass(frozen=True)
class ChannelSpec:
    name: str
    variable: str
    unit: str
    sigma: float
    plausible: tuple[float, float]
    description: str = ""


@dataclass(frozen=True)
class PriorSpec:
    """An existing calibration parameter: refit within ``[lower, upper]`` with a Gaussian prior
    of standard deviation ``prior_sigma`` around its commissioning value."""

    name: str
    prior_sigma: float
    lower: float
    upper: float


@dataclass(frozen=True)
class SensorSpec:
    """A sensor a plant could add (a candidate of the discriminating experiment): the model
    ``variable`` it would read, its ``unit`` and standard uncertainty ``sigma`` [unit]."""

    name: str
    variable: str
    unit: str
    sigma: float
    description: str = ""


@dataclass
class DiscoverySetup:
    name: str
    builder: str
    conditions: list[ConditionSpec]
    channels: list[ChannelSpec]
    calibration: list[PriorSpec]
    environment: dict = field(default_factory=dict)
    schedules: list[str] = field(default_factory=list)
    exclude: list[str] = field(default_factory=list)
    include: list[str] = field(default_factory=list)
    builder_kwargs: dict = field(default_factory=dict)
    source: str = ""
    kind: str = "steady"
    engine_folder: str | None = None
    sensors: list[SensorSpec] = field(default_factory=list)

    @property
    def condition_names(self) -> list[str]:
        return [c.name for c in self.conditions]

    @property
    def channel_names(self) -> list[str]:
        return [c.name for c in self.channels]

    def channel(self, name: str) -> ChannelSpec:
        for c in self.channels:
            if c.name == name:
                return c
        raise SetupError(f"{self.source}: no channel {name!r}; channels: {self.channel_names}")

    def schema(self) -> RecordingSchema:
        """The recordings schema (:mod:`seatwin.models.recordings`) of this set-up."""
        return RecordingSchema(
            tuple(Condition(c.name, c.unit, c.low, c.high, c.description) for c in self.conditions),
            tuple(
                Channel(c.name, c.unit, c.sigma, c.plausible, c.description) for c in self.channels
            ),
            ("case", "hypothesis", "location", "strength", "seed"),
            name=self.name,
        )

    def environment_value(self, key: str, conditions: dict) -> float:
        """The environment's temperature [K] or pressure [Pa] at one point's conditions."""
        v = self.environment.get(key)
        if v is None:
            raise SetupError(f"{self.source}: [environment] lacks {key!r}")
        if isinstance(v, str):
            if v not in conditions:
                raise SetupError(
                    f"{self.source}: [environment] {key} = {v!r} is not a condition "
                    f"({self.condition_names})"
                )
            return float(conditions[v])
        return float(v)


def _need(table: dict, key: str, where: str, kind=None):
    if key not in table:
        raise SetupError(f"{where}: missing key {key!r}")
    v = table[key]
    if kind is float:
        try:
            return float(v)
        except (TypeError, ValueError):
            raise SetupError(f"{where}: {key} = {v!r} is not a number") from None
    return v


def read_setup(path: str | Path, builder: str | None = None) -> DiscoverySetup:
    """Read and check a discovery set-up TOML file (see the module docstring).

    The file's ``[model] builder`` must name a registered model or its builder (checked before
    anything is imported). ``builder`` (``"module:callable"``), given from Python code or the
    command line's explicit ``--model``, replaces it: the user's own builder, which is the one
    way a set-up runs code that is not registered; the file's entry is then optional and not
    used."""
    path = Path(path)
    if not path.exists():
        raise SetupError(
            f"discovery set-up {str(path)!r} does not exist: write one (see "
            "seatwin.discovery.setup) or pass --setup FILE"
        )
    try:
        with path.open("rb") as fh:
            raw = tomllib.load(fh)
    except tomllib.TOMLDecodeError as err:
        raise SetupError(f"{path}: not valid TOML: {err}") from None
    src = str(path)
    model = raw.get("model", {})
    if builder is None:
        builder = registered_builder(
            _need(model, "builder", f"{src} [model]"), f"{src} [model] builder"
        )
    elif not isinstance(builder, str) or builder.count(":") != 1:
        raise SetupError(f"builder must be 'module:callable', got {builder!r}")
    conds = []
    for name, t in raw.get("conditions", {}).items():
        w = f"{src} [conditions.{name}]"
        conds.append(
            ConditionSpec(
                name,
                _need(t, "parameter", w),
                _need(t, "unit", w),
                _need(t, "low", w, float),
                _need(t, "high", w, float),
                t.get("description", ""),
            )
        )
    chans = []
    for name, t in raw.get("channels", {}).items():
        w = f"{src} [channels.{name}]"
        sigma = _need(t, "sigma", w, float)
        if sigma <= 0:
            raise SetupError(f"{w}: sigma must be positive, got {sigma}")
        pl = t.get("plausible", [-1e300, 1e300])
        chans.append(
            ChannelSpec(
                name,
                _need(t, "variable", w),
                _need(t, "unit", w),
                sigma,
                (float(pl[0]), float(pl[1])),
                t.get("description", ""),
            )
        )
    if not conds or not chans:
        raise SetupError(f"{src}: declare at least one [conditions.X] and one [channels.Y]")
    cal = []
    for i, t in enumerate(raw.get("calibration", [])):
        w = f"{src} [[calibration]] #{i + 1}"
        p = PriorSpec(
            _need(t, "name", w),
            _need(t, "prior_sigma", w, float),
            _need(t, "lower", w, float),
            _need(t, "upper", w, float),
        )
        if not (p.prior_sigma > 0 and p.lower < p.upper):
            raise SetupError(f"{w}: need prior_sigma > 0 and lower < upper")
        cal.append(p)
    sensors = []
    for name, t in raw.get("sensors", {}).items():
        w = f"{src} [sensors.{name}]"
        sigma = _need(t, "sigma", w, float)
        if not sigma > 0:
            raise SetupError(f"{w}: sigma must be positive, got {sigma}")
        sensors.append(
            SensorSpec(
                name, _need(t, "variable", w), _need(t, "unit", w), sigma, t.get("description", "")
            )
        )
    hyp = raw.get("hypotheses", {})
    kwargs = dict(model.get("kwargs", {}))
    if model.get("kind") == "engine" and "folder" in model:
        kwargs.setdefault("spec", str((path.parent / model["folder"]).resolve()))
    return DiscoverySetup(
        name=model.get("name", path.stem.replace("_discovery", "")),
        builder=builder,
        conditions=conds,
        channels=chans,
        calibration=cal,
        environment=dict(raw.get("environment", {})),
        schedules=list(hyp.get("schedules", [])),
        exclude=list(hyp.get("exclude", [])),
        include=list(hyp.get("include", [])),
        builder_kwargs=kwargs,
        source=src,
        kind=model.get("kind", "steady"),
        engine_folder=(
            str((path.parent / model["folder"]).resolve()) if "folder" in model else None
        ),
        sensors=sensors,
    )


def _registered(name: str) -> str | None:
    """The builder ``module:callable`` of a registered model given by its name or by that
    builder itself; None for anything else (nothing is imported)."""
    from seatwin.models.registry import MODELS

    if name in MODELS:
        return MODELS[name].builder
    return name if any(e.builder == name for e in MODELS.values()) else None


def registered_builder(builder: str, where: str) -> str:
    """The builder a file names, checked before anything is imported: a registered model's name
    or its builder ``module:callable`` (a data file never names code to run). A Python builder
    of the user's own stays possible from Python code (``read_setup(path, builder=...)``) and from
    the command line's explicit ``seatwin discover --model MODULE:CALLABLE``."""
    from seatwin.models.registry import MODELS

    found = _registered(builder)
    if found:
        return found
    raise SetupError(
        f"{where}: {builder!r} is not a registered model or its builder; a file never names code "
        f"to import. Name one of {', '.join(sorted(n for n, e in MODELS.items() if e.builder))}, "
        "or register the model (seatwin.models.registry.register) and name it"
    )


def setup_for(model: str) -> Path:
    """The set-up file of a registered model (its name or its builder's ``module:callable``):
    ``<builder module>_discovery.toml`` next to the module of its builder. Nothing is imported
    for a name that is not registered (a user's own builder comes with its own ``--setup``
    file)."""
    import importlib.util

    from seatwin.models.registry import MODELS

    builder = _registered(model)
    if builder is None and model in MODELS:
        raise SetupError(f"model {model!r} has no builder of a System to edit")
    if builder is None:
        hint = (
            f"; a Python builder is imported only when given explicitly: --model {model} "
            "--setup FILE"
            if ":" in model
            else ""
        )
        raise SetupError(
            f"unknown model {model!r}: give a registered name ({', '.join(sorted(MODELS))})" + hint
        )
    module = builder.split(":", 1)[0]
    spec = importlib.util.find_spec(module)
    if spec is None or spec.origin is None:
        raise SetupError(f"cannot find the module {module!r} of model {model!r}")
    return Path(spec.origin).with_name(Path(spec.origin).stem + "_discovery.toml")
