"""Measurement sensors (first-order lag, seeded Gaussian noise, bias, drift) and a safety monitor.

:class:`Sensor` is a signal block: connect the true quantity to ``u`` (for a temperature, the
``T`` output of :class:`~seatwin.components.thermal.TemperatureSensor`) and read the measurement
at ``y``. Its equations::

    tau dx/dt = u - x                                  first-order lag (sensor dynamics)
    n(t)  = sigma * w[k(t)],  k(t) = floor((t - t_noise) / Ts + 1e-9) mod N_w   sampled noise, held
    y     = x + bias + drift * max(t - t_drift, 0) + n(t)

``x`` is the lagged true value, ``bias`` a constant offset, ``drift`` a linear drift rate
[unit/s] starting at ``t_drift``, ``sigma`` the noise standard deviation and ``Ts`` the noise
sample period. The lag step response is ``y = 1 - exp(-t/tau)``; the lag models the response of
the sensing element (a thermowell, a pressure line), the noise and the offsets the electronics,
so the noise is not filtered by the lag.

How the noise is made (and why)
-------------------------------
``w`` is a table of ``N_w = ceil(horizon / Ts)`` independent standard normal numbers drawn once,
when the sensor is built, from ``numpy.random.default_rng(SeedSequence([seed, stream]))``.
The model looks the entry up in plain CasADi SX as ``sum_i w_i [k(t) == i]`` (exactly one
nonzero term, so the lookup returns the table entry bit for bit, and its derivative with
respect to t is zero): the noise is a deterministic, piecewise-constant function of time,
zero-order-held over each sample period ``[t_noise + k Ts, t_noise + (k + 1) Ts)`` (the 1e-9 of a
sample period lets a time that rounding put just below a boundary, 0.3 / 0.1 = 2.9999999999999996,
take the new sample). After
``horizon`` seconds the sequence repeats (choose ``horizon`` at least the length of the runs).
The lookup costs O(N_w) operations per model evaluation (about 30 µs for the default 3600
samples); a CasADi ``interpolant`` call would be O(log N_w) but its call node is duplicated by
the core's explicit elimination (expression growth exponential in the number of eliminated
blocks downstream), so plain SX is used.

This was chosen over adding noise to the trajectory after the run because the measurement is a
model signal: a controller connected to ``y`` must see the same noisy value that is reported
(a post-processed column would disagree with what the loop saw). Being a fixed function of time,
the noise is identical for every integrator step size, for sensitivities (AD sees a zero time
derivative) and for repeated runs; with ``sigma = 0`` (a symbolic parameter) it vanishes, so
steady-state and Newton solves are unaffected (a steady state with ``sigma > 0`` holds the
noise sample of its time ``t``). Cost: when nothing dynamic depends on ``y``, the noise is an
explicit output expression (the core solves such blocks explicitly) evaluated at the output
times only, at no cost to the integrator; when a controller integrates the noisy signal, the
integrator steps over one discontinuity per sample period (600 s of
:mod:`seatwin.models.cooling_circuit` with Ts = 1 s: about 1.4 s of wall time).

Reproducibility and independence: the table depends only on ``(seed, stream)``. ``stream``
defaults to the sensor's name (CRC-32 of it), so sensors of one system built with the same seed
still draw independent sequences; the same ``(seed, name)`` always gives the same noise. The seed
is structural (it fills the table at build time): a new seed needs a new component (a rebuild).
``noise=None`` includes the noise only when ``sigma > 0`` at construction (no table otherwise);
pass ``noise=True`` to be able to switch it on later through the parameter ``sigma``.

:class:`SafetyMonitor` is not a component: it is a callable for ``model.simulate(monitor=...)``
that stops a run when a watched variable leaves its limits. :func:`signals_to_record` lists the
variable names a run should record (every sensor's measurement and what monitors watch).
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pandas as pd

from .base import TIME, Component
from .connectors import RealInput, RealOutput

__all__ = [
    "SafetyMonitor",
    "Sensor",
    "Trip",
    "noise_table",
    "sensor_signals",
    "signals_to_record",
]


#: fraction of a noise sample period by which a time below a hold boundary still takes the next
#: sample (absorbs the rounding of times meant to lie on the boundary)
HOLD_ROUNDING = 1e-9


def _u(unit: str) -> str:
    """Unit string safe to put before a '/' (compound units in parentheses)."""
    return f"({unit})" if any(c in unit for c in "/. ") else unit


def noise_table(seed: int, stream: int | str, n: int) -> np.ndarray:
    """``n`` independent standard normal numbers for ``(seed, stream)`` (reproducible).

    ``stream`` as a string is reduced to its CRC-32. Uses ``numpy.random.SeedSequence`` so
    streams of different ``(seed, stream)`` pairs are statistically independent.
    """
    if isinstance(stream, str):
        stream = zlib.crc32(stream.encode("utf-8"))
    ss = np.random.SeedSequence([int(seed), int(stream)])
    return np.random.default_rng(ss).standard_normal(int(n))


class Sensor(Component):
    """Measurement: first-order lag, additive seeded Gaussian noise, bias and linear drift.

    ``y = x + bias + drift max(t - t_drift, 0) + sigma w[k(t)]``, ``tau dx/dt = u - x``; see the
    module docstring for the noise construction.

    Arguments: ``tau`` [s] lag time constant (> 0; ``lag=False`` for an ideal sensor, x = u);
    ``sigma`` [unit] noise standard deviation; ``bias`` [unit]; ``drift`` [unit/s] drift rate;
    ``t_drift`` [s] start of the drift; ``sample_period`` [s] noise sample (hold) period Ts
    (structural); ``t_noise`` [s] time of the first noise sample (structural); ``horizon`` [s]
    length of the noise table before it repeats (structural); ``seed`` and ``stream`` (default:
    the name) select the noise sequence (structural); ``noise`` include the noise (structural,
    default: when ``sigma > 0``); ``x_start`` [unit] initial lagged value when ``x_fixed``,
    otherwise only a guess for Newton solves (give the order of the measured value);
    ``x_fixed=False`` (default)
    starts the lag in equilibrium with its input (dx/dt(0) = 0, so x(0) = u(0));
    ``unit`` the unit of the measured quantity.

    Ports: ``u`` true value (RealInput), ``y`` measurement (RealOutput). Variables: ``x`` lagged
    value [unit], ``noise`` n(t) [unit], ``offset`` bias + drift part [unit].
    """

    def __init__(
        self,
        name: str,
        tau: float = 1.0,
        sigma: float = 0.0,
        bias: float = 0.0,
        drift: float = 0.0,
        t_drift: float = 0.0,
        sample_period: float = 1.0,
        t_noise: float = 0.0,
        horizon: float = 3600.0,
        seed: int = 0,
        stream: int | str | None = None,
        noise: bool | None = None,
        lag: bool = True,
        x_start: float = 0.0,
        x_fixed: bool = False,
        unit: str = "1",
    ):
        super().__init__(name)
        if noise is None:
            noise = sigma > 0
        if not sample_period > 0 or not horizon > 0:
            raise ValueError(f"Sensor {name!r}: sample_period and horizon must be positive")
        self.unit = unit
        self.seed = int(seed)
        self.stream = name if stream is None else stream
        self.sample_period = float(sample_period)
        self.t_noise = float(t_noise)
        self.has_noise = bool(noise)
        self.lag = bool(lag)
        #: the constructor's parameter values (those :meth:`measure` applies)
        self.values = {"tau": float(tau), "sigma": float(sigma), "bias": float(bias),
                       "drift": float(drift), "t_drift": float(t_drift)}  # fmt: skip
        self.u = self.add_port("u", RealInput)
        self.y = self.add_port("y", RealOutput)

        sigma_ = self.parameter("sigma", sigma, unit, "noise standard deviation", (0.0, None))
        bias_ = self.parameter("bias", bias, unit, "constant measurement offset")
        drift_ = self.parameter("drift", drift, f"{_u(unit)}/s", "linear drift rate")
        t_d = self.parameter("t_drift", t_drift, "s", "time the drift starts")

        if lag:
            tau_ = self.parameter("tau", tau, "s", "lag time constant", bounds=(1e-12, None))
            x = self.state(
                "x",
                x_start,
                unit,
                "lagged true value",
                fixed=x_fixed,
                nominal=abs(x_start) or 1.0,
            )
            if not x_fixed:  # start in equilibrium: dx/dt(0) = 0
                dx = self.algebraic(
                    "dx", f"{_u(unit)}/s", "rate of the lagged value", start=0.0, fixed=True
                )
                self.equation(dx, self.der(x), "dx = dx/dt")
                self.equation(tau_ * dx, self.u.u - x, "tau dx/dt = u - x")
            else:
                self.equation(tau_ * self.der(x), self.u.u - x, "tau dx/dt = u - x")
        else:
            x = self.algebraic("x", unit, "true value (ideal sensor)", start=x_start)
            self.equation(x, self.u.u, "x = u")

        n = self.output("noise", unit, "additive noise sigma w[k(t)]")
        if self.has_noise:
            n_w = max(1, math.ceil(horizon / sample_period))
            self.noise_table = noise_table(self.seed, self.stream, n_w)
            kk = ca.floor((TIME - self.t_noise) / self.sample_period + HOLD_ROUNDING)
            kk = kk - n_w * ca.floor(kk / n_w)  # index modulo n_w, in [0, n_w - 1]
            # exact table lookup in plain SX: sum_i w_i [k == i] (one nonzero term)
            w_k = ca.dot(ca.DM(self.noise_table), kk == ca.DM(np.arange(n_w, dtype=float)))
            self.equation(n, sigma_ * w_k, "noise = sigma w[k(t)] (sample and hold)")
        else:
            self.noise_table = np.zeros(0)
            self.equation(n, 0.0, "no noise")
        off = self.output("offset", unit, "bias + drift part of the error")
        self.equation(off, bias_ + drift_ * ca.fmax(TIME - t_d, 0.0), "offset = bias + drift t")
        self.equation(self.y.y, x + off + n, "y = x + bias + drift (t - t_drift)+ + noise")

    def noise_index(self, t) -> np.ndarray:
        """Index k(t) of the noise sample held at time(s) ``t`` [s] (numpy)."""
        k = np.floor((np.asarray(t, float) - self.t_noise) / self.sample_period + HOLD_ROUNDING)
        return np.mod(k, max(len(self.noise_table), 1)).astype(int)

    def standard_noise(self, t) -> np.ndarray:
        """w[k(t)]: the standard normal noise held at time(s) ``t`` (multiply by sigma)."""
        if not self.has_noise:
            return np.zeros(np.shape(t))
        return self.noise_table[self.noise_index(t)]

    def measure(self, t, u, **values) -> np.ndarray:
        """The measurement ``y`` of this sensor for a true signal ``u`` sampled at the times
        ``t`` [s], by the component's own equations outside a model (for signals recorded by a
        solver, e.g. a transient's output grid): the lag ``tau dx/dt = u - x`` from equilibrium
        (x(t_0) = u(t_0)) solved exactly for u linear between samples, with
        a = exp(-dt / tau) and slope s = (u_k+1 - u_k) / dt::

            x_k+1 = u_k+1 - s tau + a (x_k - u_k + s tau)

        then ``y = x + bias + drift max(t - t_drift, 0) + sigma w[k(t)]``, the same noise table
        and hold as in a model. ``values`` override the constructor's parameter values by
        name (``tau``, ``sigma``, ``bias``, ``drift``, ``t_drift``). Units: those of ``u``.
        """
        unknown = sorted(set(values) - set(self.values))
        if unknown:
            raise KeyError(f"Sensor {self.name!r} has no parameter {', '.join(unknown)}; "
                           f"known: {', '.join(self.values)}")  # fmt: skip
        v = {**self.values, **values}
        t = np.asarray(t, float)
        u = np.asarray(u, float)
        if t.shape != u.shape or t.ndim != 1:
            raise ValueError(f"Sensor {self.name!r}: t and u must be 1-D arrays of one length")
        x = u.copy()
        if self.lag and len(t) > 1:
            tau = v["tau"]
            for k in range(len(t) - 1):
                dt = t[k + 1] - t[k]
                a = math.exp(-dt / tau)
                slope = (u[k + 1] - u[k]) / dt
                # exact solution of tau x' = u - x with u = u_k + slope (t - t_k)
                x[k + 1] = u[k + 1] - slope * tau + a * (x[k] - u[k] + slope * tau)
        y = x + v["bias"] + v["drift"] * np.maximum(t - v["t_drift"], 0.0)
        if self.has_noise and v["sigma"] > 0:
            y = y + v["sigma"] * self.standard_noise(t)
        return y


# ---------------------------------------------------------------------- recording
def _walk(comp: Component, prefix: str):
    for name, child in comp.children.items():
        yield prefix + name, child
        yield from _walk(child, f"{prefix}{name}.")


def sensor_signals(system: Component) -> dict[str, str]:
    """Measurement variable of every :class:`Sensor` in ``system``: ``{dotted name: unit}``.

    The names (``"<path>.y.y"``) are those of the assembled model, ready for
    ``model.simulate(t, variables=list(...))``.
    """
    return {f"{path}.y.y": c.unit for path, c in _walk(system, "") if isinstance(c, Sensor)}


def signals_to_record(system: Component, *monitors: SafetyMonitor, extra: Iterable[str] = ()):
    """Names to pass as ``variables=`` to ``simulate``: sensors, monitored variables, ``extra``.

    Order: sensor measurements, then the variables watched by ``monitors``, then ``extra``;
    duplicates removed.
    """
    names = list(sensor_signals(system))
    for mon in monitors:
        names += mon.variables
    names += list(extra)
    return list(dict.fromkeys(names))


# ---------------------------------------------------------------------- safety monitor
@dataclass(frozen=True)
class Trip:
    """A limit violation: ``variable`` was ``value`` [unit] beyond ``limit`` (``side``) at ``time``.

    ``side`` is ``"upper"``, ``"lower"`` or ``"finite"`` (a NaN or infinite value); ``time`` [s].
    """

    variable: str
    side: str  # "upper", "lower" or "finite"
    limit: float
    value: float
    time: float
    unit: str = ""

    @property
    def message(self) -> str:
        u = f" {self.unit}" if self.unit and self.unit != "1" else ""
        if self.side == "finite":
            what = "is not finite"
        else:
            rel = "above" if self.side == "upper" else "below"
            what = f"{rel} its {self.side} limit {self.limit:.6g}{u}"
        return (
            f"safety monitor: {self.variable} = {self.value:.6g}{u} {what} at t = "
            f"{self.time:.6g} s; run stopped"
        )


class SafetyMonitor:
    """Stops a simulation when a watched variable leaves its limits.

    ``limits`` maps variable names to ``(lower, upper)`` [unit of the variable], ``None`` for no
    limit on that side; a non-finite value always trips. Use as
    ``model.simulate(t, variables=..., monitor=SafetyMonitor({...}))``: ``simulate`` calls the
    monitor with each integrated chunk (a DataFrame with a ``time`` column); the monitor returns
    the message of the earliest violation in the chunk (naming the variable, the limit, the value
    and the time), which stops the run with a :class:`~seatwin.assembly.errors.SolverError` whose
    ``partial`` holds every row computed so far (up to the end of that chunk; pass a smaller
    ``chunk`` to ``simulate`` to stop sooner). The violation is checked on the output grid only.

    After a trip, :attr:`trip` holds the :class:`Trip`; :meth:`reset` clears it. The watched
    variables must be recorded: include :attr:`variables` in ``variables=`` (see
    :func:`signals_to_record`).
    """

    def __init__(self, limits: Mapping[str, tuple[float | None, float | None]]):
        self.limits: dict[str, tuple[float | None, float | None]] = {}
        for name, lim in limits.items():
            lo, hi = lim
            if lo is not None and hi is not None and lo > hi:
                raise ValueError(f"SafetyMonitor: {name}: lower limit {lo} exceeds upper {hi}")
            self.limits[str(name)] = (lo, hi)
        self.trip: Trip | None = None

    @property
    def variables(self) -> list[str]:
        """Names of the watched variables."""
        return list(self.limits)

    def reset(self) -> None:
        """Forget a previous trip."""
        self.trip = None

    def check(self, frame: pd.DataFrame) -> Trip | None:
        """Earliest limit violation in ``frame`` (ties: first variable listed), else ``None``."""
        missing = [n for n in self.limits if n not in frame.columns]
        if missing:
            raise KeyError(
                f"SafetyMonitor: variables {missing} are not recorded; add them to "
                "simulate(variables=...) (SafetyMonitor.variables lists them)"
            )
        t = frame["time"].to_numpy(float)
        units = frame.attrs.get("units", {})
        best: Trip | None = None
        for name, (lo, hi) in self.limits.items():
            v = frame[name].to_numpy(float)
            checks = [("finite", np.nan, ~np.isfinite(v))]
            if hi is not None:
                checks.append(("upper", hi, v > hi))
            if lo is not None:
                checks.append(("lower", lo, v < lo))
            for side, limit, bad in checks:
                if bad.any():
                    i = int(np.argmax(bad))
                    if best is None or t[i] < best.time:
                        best = Trip(
                            name, side, float(limit), float(v[i]), float(t[i]), units.get(name, "")
                        )
        return best

    def __call__(self, frame: pd.DataFrame) -> str | None:
        trip = self.check(frame)
        if trip is None:
            return None
        self.trip = trip
        return trip.message
