"""A ship's central cooling system: sea-water, LT and HT fresh-water circuits.

Built from :mod:`seatwin.components.liquid` parts only. Arrows are the water flow::

    SW:  sea chest → SW pump → central cooler (SW side) → SW line → overboard

    LT:  LT pump → LT consumers (charge-air cooler LT stage, lube-oil cooler: heat Q_lt)
         → LT line → HT cooler (LT side) → LT header
           ─┬→ central cooler (LT side) → LT valve port_2 ─┐
            └→ LT bypass ─────────────────→ LT valve port_3 ─┴→ LT pump
    HT:  HT pump → engine (jacket and charge-air cooler HT stage: heat Q_ht)
         ─┬→ HT cooler (HT side) → HT valve port_2 ─┐
          └→ HT bypass ────────────→ HT valve port_3 ─┴→ HT pump

The two thermostatic valves are wax-element mixing valves (:class:`ThermostaticValve`) that
keep the LT supply near 36 degC and the engine's HT inlet near 80 degC: they send more water
through the coolers as the mixed temperature rises. An expansion tank
(:class:`PressureReference`) sets the static pressure of each closed circuit at its pump inlet.

The load is the engine's heat rejection: :func:`engine_heat_rejection` reads the estimated heat
balance of the W8L50DF reference engine (``heat_rejection.csv``, from the engine particulars'
SOURCES.md §4) at a load in % and gives Q_ht (jacket water + charge-air cooler HT stage) and
Q_lt (charge-air cooler LT stage + lubricating oil). Flows and conductances are estimated for
that engine (HT 35 kg/s, LT 60 kg/s, SW 80 kg/s, 32 degC tropical sea at full load).

Balances at a steady state: the sea water carries away Q_ht + Q_lt, the central cooler passes
Q_ht + Q_lt, the HT cooler Q_ht; every closed circuit's expansion tank has zero flow and the sea
inflow equals the overboard flow (tests/test_central_cooling.py).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from seatwin.assembly import System
from seatwin.components.liquid import (
    Boundary,
    HeatExchanger,
    MixingVolume,
    Pipe,
    PressureReference,
    Pump,
    ThermostaticValve,
)
from seatwin.components.liquid_media import FreshWater, SeaWater
from seatwin.components.signals import Constant
from seatwin.components.thermal import FixedHeatFlow

HEAT_REJECTION_FILE = Path(__file__).with_name("heat_rejection.csv")
C0 = 273.15


def engine_heat_rejection(load: float, path: Path = HEAT_REJECTION_FILE) -> dict[str, float]:
    """Heat [W] to the HT and LT circuits at ``load`` [% of MCR, 25-100] (linear between the
    table's loads): ``{"Q_ht": jacket + CAC HT stage, "Q_lt": CAC LT stage + lube oil}``."""
    df = pd.read_csv(path, comment="#")
    for col in ("load", "jacket_water", "cac_ht", "cac_lt", "lube_oil"):
        if col not in df.columns:
            raise ValueError(f"{path}: missing column {col!r}")
    loads = df["load"].to_numpy(float)
    if not loads.min() <= load <= loads.max():
        raise ValueError(f"engine_heat_rejection: load {load} % outside the table's {loads}")

    def at(col):
        return 1e3 * float(np.interp(load, loads, df[col].to_numpy(float)))

    return {
        "Q_ht": at("jacket_water") + at("cac_ht"),
        "Q_lt": at("cac_lt") + at("lube_oil"),
    }


def _pump(name, medium, m_nominal, dp_nominal, T):
    """Centrifugal pump whose curve passes (0, 1.5 dp_n), (V_n, dp_n), (1.8 V_n, 0)."""
    V = m_nominal / float(medium.density(T))
    c0, c1, c2 = Pump.curve_from_points(1.5 * dp_nominal, V, dp_nominal, 1.8 * V)
    return Pump(
        name, medium, c0=c0, c1=c1, c2=c2, w_nominal=1.0, speed_input=True, T_start=T,
        m_flow_start=m_nominal,
    )  # fmt: skip


def _line(name, medium, m_nominal, dp_nominal, T, V=0.2):
    """A pipe holding ``V`` [m3] of water whose (quadratic) friction is dp_nominal at m_nominal."""
    Vn = m_nominal / float(medium.density(T))
    return Pipe(
        name, medium, V=V, dp_laminar=1e-3 * dp_nominal, V_flow_laminar=1e-3 * Vn,
        dp_nominal=dp_nominal, V_flow_nominal=Vn, T_start=T, m_flow_start=m_nominal,
    )  # fmt: skip


def build_central_cooling(load: float = 100.0, T_sea: float = C0 + 32.0) -> System:
    """The central cooling system at engine ``load`` [%] (the heat loads are the parameters
    ``engine_heat.Q_flow`` and ``lt_heat.Q_flow`` [W]) and sea temperature ``T_sea`` [K]
    (parameter ``sea.T``)."""
    q = engine_heat_rejection(load)
    fw, sw = FreshWater(), SeaWater(35.0)
    T_lt, T_ht = C0 + 36.0, C0 + 80.0
    s = System("central_cooling")
    speed = s.add(Constant("pump_speed", k=1.0, unit="1"))  # all pumps at nominal speed

    # ---- sea-water circuit
    sea = s.add(Boundary("sea", sw, p=1.5e5, T=T_sea))
    sw_pump = s.add(_pump("sw_pump", sw, 80.0, 2.0e5, T_sea))
    cooler = s.add(
        HeatExchanger("central_cooler", fw, sw, UA_nominal=700e3, m_flow_nominal_1=60.0,
                      m_flow_nominal_2=80.0, dp_nominal_1=5e4, dp_nominal_2=5e4,
                      UA_exponent=0.7, T_start_1=C0 + 45.0, T_start_2=T_sea)
    )  # fmt: skip
    sw_line = s.add(_line("sw_line", sw, 80.0, 2.0e5, T_sea))
    overboard = s.add(Boundary("overboard", sw, p=1.0e5, T=T_sea))
    s.connect(sea.port, sw_pump.port_a)
    s.connect(sw_pump.port_b, cooler.port_a2)
    s.connect(cooler.port_b2, sw_line.port_a)
    s.connect(sw_line.port_b, overboard.port)

    # ---- LT circuit
    lt_pump = s.add(_pump("lt_pump", fw, 60.0, 2.5e5, T_lt))
    lt_consumers = s.add(MixingVolume("lt_consumers", fw, V=1.0, T_start=C0 + 42.0))
    lt_heat = s.add(FixedHeatFlow("lt_heat", Q_flow=q["Q_lt"]))
    lt_line = s.add(_line("lt_line", fw, 60.0, 1.0e5, C0 + 42.0))
    ht_cooler = s.add(
        HeatExchanger("ht_cooler", fw, fw, UA_nominal=150e3, m_flow_nominal_1=35.0,
                      m_flow_nominal_2=60.0, dp_nominal_1=3e4, dp_nominal_2=3e4,
                      UA_exponent=0.7, T_start_1=C0 + 95.0, T_start_2=C0 + 42.0)
    )  # fmt: skip
    # the header between the HT cooler and the split holds water (a heat exchanger's outlet
    # straight at a three-way junction made IDAS's corrector fail at the first step)
    lt_header = s.add(_line("lt_header", fw, 60.0, 1.0e4, C0 + 45.0))
    lt_bypass = s.add(_line("lt_bypass", fw, 30.0, 5e4, C0 + 50.0))
    lt_valve = s.add(
        ThermostaticValve("lt_valve", fw, T_low=C0 + 32.0, T_high=C0 + 40.0, tau=20.0,
                          Kv1=0.06, dp_nominal=5e4, T_start=T_lt)
    )  # fmt: skip
    lt_tank = s.add(PressureReference("lt_expansion", fw, p=2.0e5))
    s.connect(lt_pump.port_b, lt_consumers.port_1)
    s.connect(lt_heat.port, lt_consumers.heat_port)
    s.connect(lt_consumers.port_2, lt_line.port_a)
    s.connect(lt_line.port_b, ht_cooler.port_a2)
    s.connect(ht_cooler.port_b2, lt_header.port_a)
    s.connect(lt_header.port_b, cooler.port_a1)
    s.connect(lt_header.port_b, lt_bypass.port_a)
    s.connect(cooler.port_b1, lt_valve.port_2)
    s.connect(lt_bypass.port_b, lt_valve.port_3)
    s.connect(lt_valve.port_1, lt_pump.port_a)
    s.connect(lt_pump.port_a, lt_tank.port)

    # ---- HT circuit
    ht_pump = s.add(_pump("ht_pump", fw, 35.0, 2.5e5, T_ht))
    engine = s.add(MixingVolume("engine", fw, V=1.5, T_start=C0 + 95.0))
    engine_heat = s.add(FixedHeatFlow("engine_heat", Q_flow=q["Q_ht"]))
    ht_line = s.add(_line("ht_line", fw, 35.0, 1.0e5, C0 + 95.0))
    ht_bypass = s.add(_line("ht_bypass", fw, 20.0, 5e4, C0 + 95.0))
    ht_valve = s.add(
        ThermostaticValve("ht_valve", fw, T_low=C0 + 76.0, T_high=C0 + 84.0, tau=20.0,
                          Kv1=0.04, dp_nominal=5e4, T_start=T_ht)
    )  # fmt: skip
    ht_tank = s.add(PressureReference("ht_expansion", fw, p=2.5e5))
    s.connect(ht_pump.port_b, engine.port_1)
    s.connect(engine_heat.port, engine.heat_port)
    s.connect(engine.port_2, ht_line.port_a)
    s.connect(ht_line.port_b, ht_cooler.port_a1)
    s.connect(ht_line.port_b, ht_bypass.port_a)
    s.connect(ht_cooler.port_b1, ht_valve.port_2)
    s.connect(ht_bypass.port_b, ht_valve.port_3)
    s.connect(ht_valve.port_1, ht_pump.port_a)
    s.connect(ht_pump.port_a, ht_tank.port)

    for pump in (sw_pump, lt_pump, ht_pump):
        s.connect(speed.y, pump.speed)
    return s
