"""A ship's shaft line: a governed medium-speed engine driving a Wageningen B-series propeller.

    speed set point → governor (PI, fuel rack 0-1) → combustion lag → engine torque
    → engine inertia → clutch → reduction gear → shaft (bearing friction, torque sensor)
    → propeller inertia → open-water propeller (Kt, Kq of the B-series) at the ship's speed

Every part is a library component (:mod:`seatwin.components.mechanics`,
:mod:`seatwin.components.control`, :mod:`seatwin.components.signals`). The numbers are those of
a generic 8 MW, 500 rev/min four-stroke propulsion engine with a 4:1 gear and a 5.2 m B4-70
propeller at 15.8 kn (estimated, not a particular ship): at the set speed the propeller absorbs
about 8.2 MW at J = 0.6.

Steady state (the PI governor has integral action): the engine runs at the set point, and

    rack tau_max = (Q_prop(n_p) + tau_bearing(w_p)) / ratio,   n_p = w_set / (2 pi ratio)

(the clutch transmits the torque with a slip of w_s atanh(tau/tau_max), about 1e-4 rad/s).
"""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd
from seatwin.assembly import System
from seatwin.components.control import PID
from seatwin.components.mechanics import (
    BearingFriction,
    Clutch,
    IdealGear,
    Inertia,
    OpenWaterPropeller,
    SpeedSensor,
    Torque,
    TorqueSensor,
)
from seatwin.components.signals import Constant, FirstOrder, Gain

RPM = 2 * math.pi / 60
#: the Wageningen B-series open-water regression, Oosterveld & van Oossanen (1975)
B_SERIES_FILE = Path(__file__).with_name("wageningen_b_series.csv")


def wageningen_b_series(path: Path = B_SERIES_FILE) -> tuple[list, list]:
    """(Kt rows, Kq rows) of (C, s, t, u, v) from the B-series coefficient file (plain CSV)."""
    df = pd.read_csv(path, comment="#")
    expected = ["coefficient", "C", "s", "t", "u", "v"]
    if list(df.columns) != expected:
        raise ValueError(f"{path}: expected columns {expected}, got {list(df.columns)}")
    rows = {
        k: [(float(r.C), int(r.s), int(r.t), int(r.u), int(r.v)) for r in g.itertuples()]
        for k, g in df.groupby("coefficient")
    }
    if len(rows.get("KT", [])) != 39 or len(rows.get("KQ", [])) != 47:
        raise ValueError(f"{path}: the B-series has 39 KT and 47 KQ terms")
    return rows["KT"], rows["KQ"]


def build_shaft_line(
    w_set=500.0 * RPM,
    ratio=4.0,
    ship_speed=8.13,
    tau_max=200e3,
    D=5.2,
    P_D=1.0,
    Ae_A0=0.7,
    Z=4,
) -> System:
    """The shaft line (see the module docstring). Arguments: engine speed set point ``w_set``
    [rad/s], gear ``ratio`` [-], ``ship_speed`` [m/s], engine torque at full rack ``tau_max``
    [N m], propeller diameter ``D`` [m], pitch ratio ``P_D``, area ratio ``Ae_A0``, blades ``Z``
    (structural: B-series propeller geometry sets its parameters' defaults)."""
    kt, kq = wageningen_b_series()
    s = System("shaft_line")
    setpoint = s.add(Constant("speed_set", k=w_set, unit="rad/s"))
    # rack per (rad/s): a 10 rad/s (19 %) speed error gives a full rack change
    gov = s.add(PID("governor", k=0.1, Ti=2.0, y_min=0.0, y_max=1.0, I_start=0.7))
    rack_torque = s.add(Gain("rack_torque", k=tau_max))
    combustion = s.add(FirstOrder("combustion", k=1.0, T=0.1, y_start=0.7 * tau_max))
    drive = s.add(Torque("drive"))
    engine = s.add(Inertia("engine", J=3000.0, w_start=w_set))
    engine_speed = s.add(SpeedSensor("engine_speed"))
    clutch = s.add(Clutch("clutch", tau_max=2.0 * tau_max, w_s=1e-2))
    engaged = s.add(Constant("engaged", k=1.0))
    gear = s.add(IdealGear("gear", ratio=ratio))
    shaft_torque = s.add(TorqueSensor("shaft_torque"))
    bearings = s.add(BearingFriction("bearings", tau_coulomb=2e3, d=200.0, w_s=0.1))
    propeller_inertia = s.add(Inertia("propeller_inertia", J=6e4, w_start=w_set / ratio))
    propeller = s.add(
        OpenWaterPropeller(
            "propeller", kt, kq, D=D, P_D=P_D, Ae_A0=Ae_A0, Z=Z, rho=1025.0, wake_fraction=0.2
        )
    )
    ship = s.add(Constant("ship_speed", k=ship_speed, unit="m/s"))
    propeller_speed = s.add(SpeedSensor("propeller_speed"))
    s.connect(setpoint.y, gov.u_s)
    s.connect(engine_speed.w, gov.u_m)
    s.connect(gov.y, rack_torque.u)
    s.connect(rack_torque.y, combustion.u)
    s.connect(combustion.y, drive.tau)
    s.connect(drive.flange, engine.flange_a)
    s.connect(engine.flange_a, engine_speed.flange)
    s.connect(engine.flange_b, clutch.flange_a)
    s.connect(engaged.y, clutch.engagement)
    s.connect(clutch.flange_b, gear.flange_a)
    s.connect(gear.flange_b, shaft_torque.flange_a)
    s.connect(shaft_torque.flange_b, propeller_inertia.flange_a)
    s.connect(propeller_inertia.flange_a, bearings.flange)
    s.connect(propeller_inertia.flange_b, propeller.flange)
    s.connect(propeller_inertia.flange_b, propeller_speed.flange)
    s.connect(ship.y, propeller.ship_speed)
    return s
