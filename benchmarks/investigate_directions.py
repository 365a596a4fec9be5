"""Why the trust study contradicts three expected directions: the engine's
answers, printed.

    python benchmarks/investigate_directions.py [--out FILE.json]

1. Ambient temperature -> TC speed (expected up, Table 12): at each load the calibrated engine
   at 298.15 and 308.15 K, (a) as it is (charge-air thermostat active), (b) with the
   thermostat's LT valve held fully open (``cat_set.k`` = 250 K: the receiver is always above
   the band, the cooler gets all the LT water, as a cooler without a thermostat), (c) with the
   LT water entering the cooler 1 K warmer per K of ambient (``cac.T_coolant_in``; the
   parameter file holds it at 298 K): the change per K of TC speed, charge-air temperature and
   pressure, exhaust temperature, FOC, air flow and Pmax.
2. Exhaust-valve leak -> Exh_T (expected up, Table 13): at 75, 50 and 25 % load, leaks of 0,
   0.1, 0.3 and 0.5 mm on cylinder 1 at 303.15 K: the manifold temperature Exh_T, cylinder 1's
   outflow temperature, and where in the cycle cylinder 1's exhaust port passes gas (crank
   angle windows after firing TDC: closed cycle 0-130 deg, exhaust stroke 130-410, intake
   410-570, compression 570-720) with the mass-averaged temperature of each window.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

os.environ.setdefault("SEATWIN_COMPILE_MAX_OPS", "100000")

WINDOWS = {
    "closed_0_130": (0, 130),
    "exhaust_130_410": (130, 410),
    "intake_410_570": (410, 570),
    "compression_570_720": (570, 720),
}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="benchmarks/out/directions.json")
    ap.add_argument("--loads", type=float, nargs="+", default=[100.0, 75.0, 50.0, 25.0])
    ap.add_argument("--no-leaks", action="store_true", help="only the ambient part")
    args = ap.parse_args()
    import numpy as np
    from seatwin.models.engine_model import W8L50DF, Engine

    e = Engine(W8L50DF, parameter_file=W8L50DF / "parameters_calibrated.csv")
    known = set(e.model.x_names) | set(e.model.z_names)
    valve = [n for n in ("catc.y", "catc.y.y", "cac.coolant_fraction", "catc.v") if n in known]
    keys = ["TC_RPM", "Exh_T", "CA_P", "CA_T", "FOC", "air_mass_flow", "Pmax"]
    out: dict = {"thermostat_variable": valve[:1]}
    for load in args.loads:
        res = {}
        variants = {
            "thermostat": lambda T: {},
            "valve_open": lambda T: {"cat_set.k": 250.0},
            # the LT water entering the charge-air cooler 1 K warmer per K of ambient (a
            # seawater-cooled LT circuit), instead of the fixed 298 K of the parameter file
            "coolant_tracks_ambient": lambda T: {"cac.T_coolant_in": 298.0 + (T - 298.15)},
        }
        for label, ov in variants.items():
            pts = [e.steady(load, T, ov(T)) for T in (298.15, 308.15)]
            d = {k: (pts[1].outputs[k] - pts[0].outputs[k]) / 10.0 for k in keys}
            if valve:
                d["valve_share"] = [float(p.solution.means(valve[:1])[valve[0]]) for p in pts]
            res[label] = d
            print(f"{load:5.0f} % {label:10s} per K:",
                  {k: (round(v, 4) if isinstance(v, float) else v) for k, v in d.items()},
                  flush=True)  # fmt: skip
        out[f"ambient_{load:g}"] = res
    for load in () if args.no_leaks else (75.0, 50.0, 25.0):
        row = {}
        for mm in (0.0, 0.1, 0.3, 0.5):
            pt = e.steady(load, 303.15, {"unit1.ev.leak_lift": mm * 1e-3} if mm else {})
            sol = pt.solution
            f, T, theta = sol.columns(
                ["unit1.cyl.exhaust.m_flow", "unit1.cyl.T", "unit1.cyl.theta"]
            )
            w = sol.weights
            outflow = np.maximum(-f, 0.0)  # out of the cylinder into the exhaust manifold
            th = np.degrees(np.mod(theta, 4 * np.pi))
            others = pt.outputs["Exh_T_cyl"][1:]
            r = {"Exh_T": pt.outputs["Exh_T"], "Exh_T_cyl1": pt.outputs["Exh_T_cyl"][0],
                 "Exh_T_cyl2_8_mean": sum(others) / len(others),
                 "air_mass_flow": pt.outputs["air_mass_flow"],
                 "TC_RPM": pt.outputs["TC_RPM"], "CA_P": pt.outputs["CA_P"],
                 "outflow_g_per_cycle": 1e3 * float(w @ outflow),
                 "backflow_g": 1e3 * float(w @ np.maximum(f, 0.0))}  # fmt: skip
            for lab, (a, b) in WINDOWS.items():
                sel = (th >= a) & (th < b)
                m = float(w[sel] @ outflow[sel])
                r[f"out_g_{lab}"] = 1e3 * m
                r[f"out_T_{lab}"] = float(w[sel] @ (outflow[sel] * T[sel])) / m if m > 0 else None
            row[f"{mm:g}mm"] = r
            shown = {k: (round(v, 3) if isinstance(v, float) else v) for k, v in r.items()}
            print(f"{load:5.0f} % EV leak {mm:g} mm:", json.dumps(shown), flush=True)
        out[f"ev_leak_{load:g}"] = row
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    with open(args.out, "w") as fh:
        json.dump(out, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
