"""Discovery benchmark: recordings with one concealed effect each, the chain run blind on them.

Each case edits a fresh copy of the model by graph editing (its own code here; the discovery
code never sees it), solves it at 4 loads x 3 ambient (coolant) temperatures, adds sensor noise
of the set-up's uncertainties (seed per case), and runs :func:`seatwin.discovery.discover` on
the recordings (a quarter of the conditions held out, seed 0). Printed per case: whether the
location is top-1, the physics named, the verdict, the recovered coefficient's relative error
and the held-out chi-square and RMS (whitened) before and after.

    python benchmarks/bench_discovery.py                 # the small gas system (air_line)
    python benchmarks/bench_discovery.py --cases "cooler fouling" clean --json out.json
    python benchmarks/bench_discovery.py --model cooling_circuit   # the cooling circuit
    python benchmarks/bench_discovery.py --model w8l50df   # the in-line reference engine
    python benchmarks/bench_discovery.py --cases "cooler fouling" --repeats 4   # 48 recordings
    python benchmarks/bench_discovery.py --model w8l50df --repeats 2 \
        --cases "engine: charge-air cooler fouling" \
        --params models/w8l50df/parameters_calibrated.csv --write-recordings rec.csv
        # the recordings only, for `seatwin discover w8l50df --recordings rec.csv --params ...`
    python benchmarks/bench_discovery.py --model w8l50df --repeats 4 --cases "engine: blow-by" \
        --log        # with the chain's progress (detection, secant signatures, ranking, refits)

Targets: location top-1 >= 90 %, named >= 80 %, no discovery on the clean case,
the sensor bias called a sensor fault, held-out RMS after <= 1.2 (noise level), coefficient
within 10 % for the library cases.
"""

from __future__ import annotations

import argparse
import json
import time

import pandas as pd
from seatwin.components.fluid import Ambient, Restriction
from seatwin.components.thermal import FixedTemperature, ThermalConductor
from seatwin.discovery import discover, grid, make_recordings, read_setup, setup_for
from seatwin.models.recordings import write_recordings

LEVELS = {"p_supply": [1.3e5, 1.6e5, 2.0e5, 2.5e5], "T_coolant": [290.0, 305.0, 320.0]}


def _wall(volume, G):
    def edit(s):
        wall = s.add(FixedTemperature("truth_wall", T=300.0))
        g = s.add(ThermalConductor("truth_conductor", G=G))
        s.connect(s[volume].heat_port, g.port_a)
        s.connect(g.port_b, wall.port)
        return {"truth_wall.T": "temperature"}

    return edit


def _leak(volume, area):
    def edit(s):
        vol = s[volume]
        leak = s.add(Restriction("truth_leak", vol.medium, Cd=1.0, A=area))
        env = s.add(Ambient("truth_env", vol.medium, p=1.0e5, T=300.0))
        s.connect(vol.port_3, leak.port_a)
        s.connect(leak.port_b, env.port)
        return {"truth_env.T": "temperature"}

    return edit


def _blowby(area, Cd=0.7, p_crankcase=1.02e5, T_crankcase=330.0):
    """Blow-by past the rings of every cylinder: an orifice of geometric area ``area`` [m2] and
    discharge coefficient ``Cd`` from each unit's cylinder leak port to its own crankcase at
    ``p_crankcase`` [Pa], ``T_crankcase`` [K] (a vented, warm crankcase), added inside every unit
    so that the units stay copies of each other. The effective area is ``Cd area``."""

    def edit(s):
        units = sorted(n for n in s.children if n.startswith("unit"))
        for u in units:
            unit = s[u]
            cyl = unit["cyl"]
            leak = unit.add(Restriction("truth_blowby", cyl.medium, Cd=Cd, A=area, T_start=700.0))
            case = unit.add(Ambient("truth_crankcase", cyl.medium, p=p_crankcase, T=T_crankcase))
            unit.connect(cyl.leak, leak.port_a)
            unit.connect(leak.port_b, case.port)
        return {}

    return edit


def _scale(component, parameter, factor):
    def edit(s):
        s[component]._parameters[parameter].value *= factor
        return {}

    return edit


def _set(component, parameter, value):
    def edit(s):
        s[component]._parameters[parameter].value = value
        return {}

    return edit


def _flow_dependent_loss(component, parameter, a, m_ref):
    """``parameter`` -> ``parameter (1 - a (1 - m_flow / m_ref))`` in ``component``'s equations:
    a loss that grows as the flow falls (none at m_ref), which no constant strength fits."""

    def edit(s):
        c = s[component]
        p, m = c[parameter], c["m_flow"]
        c.substitute(p, p * (1.0 - a * (1.0 - m / m_ref)), "concealed flow-dependent loss")
        return {}

    return edit


def _filter_k(dp=4.0e3, m=0.25, rho=1.5, frac=0.01):
    return dp * rho / (m * (m * m + (frac * m) ** 2) ** 0.5)


#: case -> (concealment, truth: kind, location component, coefficient, verdict), extra kwargs
CASES = {
    "clean": (None, (None, None, None, "consistent"), {}),
    "cooler fouling": (
        _scale("cooler", "UA_nominal", 0.75),
        ("fouling: UA loss", "cooler", 0.25, "missing physics"),
        {},
    ),
    "plenum heat loss": (
        _wall("plenum", 8.0),
        ("wall heat loss", "plenum", 8.0, "missing physics"),
        {},
    ),
    "filter clogging": (
        _scale("filter", "dp_nominal", 1.6),
        ("extra pressure loss", "filter", 0.6 * _filter_k(), "missing physics"),
        {},
    ),
    "receiver leak": (
        _leak("receiver", 3.0e-5),
        ("leakage orifice", "receiver", 3.0e-5, "missing physics"),
        {},
    ),
    "orifice Cd drift": (
        None,
        ("parameter drift", "outlet", 0.77, "parameter drift"),
        {"params": {"outlet.Cd": 0.77}},
    ),
    "T_receiver sensor bias": (
        None,
        ("sensor bias", "T_receiver", 2.0, "sensor fault"),
        {"sensor": {"T_receiver": (2.0, 0.0)}},
    ),
    "outside library: UA exponent": (
        _set("cooler", "UA_exponent", 1.0),
        ("(outside the library)", "cooler", None, "missing physics"),
        {},
    ),
}


#: the jacket-water cooling circuit (models/cooling_circuit.py): 4 heat loads x 3 sea temperatures
COOLING_LEVELS = {"Q_load": [3.0e5, 4.5e5, 6.0e5, 7.5e5], "T_sea": [283.15, 293.15, 303.15]}
COOLING_CASES = {
    "cooling: clean": (None, (None, None, None, "consistent"), {}),
    "cooling: cooler fouling": (
        _scale("cooler", "UA", 0.8),
        ("fouling: UA loss", "cooler", 0.2, "missing physics"),
        {},
    ),
}
#: the in-line reference engine (models/w8l50df, set-up models/inline_engine_discovery.toml):
#: the four shop-trial loads x 3 ambient temperatures; every engine value an estimate
ENGINE_LEVELS = {"load_pct": [100.0, 75.0, 50.0, 25.0], "ambient_T": [288.15, 298.15, 308.15]}
ENGINE_CASES = {
    "engine: clean": (None, (None, None, None, "consistent"), {}),
    "engine: charge-air cooler fouling": (
        _scale("cac", "UA_nominal", 0.7),
        ("fouling: UA loss", "cac", 0.3, "missing physics"),
        {},
    ),
    # 500 W/K from the manifold (about 750 K) to a 300 K wall: 0.2 MW at 100 % load
    "engine: exhaust manifold heat loss": (
        _wall("exh", 500.0),
        ("wall heat loss", "exh", 500.0, "missing physics"),
        {},
    ),
    # filter loss x4: the extra loss is 3 k_filter, in the inserted element's units (nominal
    # point 1 kg/s at 1 kg/m3: its dp_nominal is k)
    "engine: air filter clogging": (
        _scale("filter", "dp_nominal", 4.0),
        ("extra pressure loss", "filter", 3.0 * _filter_k(1.0e3, 15.0, 1.17), "missing physics"),
        {},
    ),
    # the turbine's flow scale is a calibration parameter of the set-up (prior sigma 0.02): a
    # 5 % capacity loss is a drift of it, 0.41 -> 0.3895
    "engine: turbine flow-capacity loss": (
        None,
        ("parameter drift", "turb", ("turb.flow_scale", 0.3895), "parameter drift"),
        {"params": {"turb.flow_scale": 0.3895}},
    ),
    # blow-by past worn rings: a geometric 14.3 mm2 per cylinder at Cd 0.7 (effective area
    # 1.0e-5 m2, a 3.6 mm hole) to a vented crankcase at 1.02 bar, 330 K; measured 1.2 % of the
    # charge air at 100 % load (0.023 kg/s per cylinder against 15.5 kg/s of air), 1.3 % at 25 %;
    # at 298 K: TC speed -36 rev/min at 100 %, -175 at 25 % (sigma 85), Exh_T +7 and +11 K
    # (sigma 5), FOC +2.1 and +3.0 g/kWh (sigma 1.9). The library's orifice has Cd = 1: its area
    # is the effective one
    "engine: blow-by": (
        _blowby(1.0e-5 / 0.7),
        ("blow-by", "unit*.cyl", 1.0e-5, "missing physics"),
        {},
    ),
    # the compressor's efficiency scale 1.0 -> 0.97 (a 3 % drift of an existing parameter, a
    # calibration prior of the set-up, sigma 0.02)
    "engine: compressor efficiency drift": (
        None,
        ("parameter drift", "comp", ("comp.eff_scale", 0.97), "parameter drift"),
        {"params": {"comp.eff_scale": 0.97}},
    ),
    "engine: CA_T sensor bias": (
        None,
        ("sensor bias", "CA_T", 8.0, "sensor fault"),
        {"sensor": {"CA_T": (8.0, 0.0)}},
    ),
    # the compressor's efficiency falling with its flow: 2.4 % loss at 16 kg/s (about 100 %
    # load), 9 % at 5 kg/s; the library's efficiency loss is one constant
    "engine: outside library: compressor loss growing at low flow": (
        _flow_dependent_loss("comp", "eff_scale", 0.12, 20.0),
        ("(outside the library)", "comp", None, "missing physics"),
        {},
    ),
    # the cooler's fouling growing as its flow falls: UA loss 8 % at 16 kg/s, 30 % at 5 kg/s;
    # the library's UA loss is one constant
    "engine: outside library: cooler fouling growing at low flow": (
        _flow_dependent_loss("cac", "UA_nominal", 0.4, 20.0),
        ("(outside the library)", "cac", None, "missing physics"),
        {},
    ),
    # the cooler's UA exponent 0.6 -> 1.0 (UA falling faster at part load): below what the
    # channels can see (measured at 298 K: CA_T -0.40 K at 100 %, +0.06 K at 25 % against a
    # 2 K sigma; TC speed -6 and +3 rev/min against 85), so nothing is to be discovered
    "engine: cooler UA exponent (below the noise)": (
        _set("cac", "UA_exponent", 1.0),
        (None, None, None, "consistent"),
        {},
    ),
}
MODELS = {
    "seatwin.models.air_line:build_air_line": (CASES, LEVELS),
    "cooling_circuit": (COOLING_CASES, COOLING_LEVELS),
    "w8l50df": (ENGINE_CASES, ENGINE_LEVELS),
}


def case_recordings(setup, name, seed, cases=None, levels=None, repeats=1, params=None):
    """The recordings of one case (its concealed effect, noise of seed ``seed``) on the model
    with parameter file ``params`` (default: the model's own)."""
    cases, levels = cases or CASES, levels or LEVELS
    conceal, _, kw = cases[name]
    cond = grid(setup, levels)
    cond = pd.concat([cond] * repeats, ignore_index=True)  # repeated recordings of each point
    return make_recordings(setup, cond, conceal, seed=seed, case=name, parameter_file=params, **kw)


def run_case(setup, name, seed, cases=None, levels=None, repeats=1, params=None, log=None):
    cases, levels = cases or CASES, levels or LEVELS
    _, (kind, loc, coef, verdict), _ = cases[name]
    rec = case_recordings(setup, name, seed, cases, levels, repeats, params)
    if hasattr(log, "start"):
        log.start()
    t0 = time.perf_counter()
    res = discover(setup, rec, parameter_file=params, holdout=0.25, seed=0, log=log)
    secs = time.perf_counter() - t0
    top = res["ranking"][0] if res["ranking"] else None
    adopted = res.get("adopted")
    located = named = None
    err = z = None
    aliased = None
    shift_err = None
    if verdict == "parameter drift":
        drift = res["drift"] or {}
        named_params = drift.get("parameters", [])
        named = located = bool(drift) and any(p.startswith(loc + ".") for p in named_params)
        # the truth as (parameter, value), or the value of <location>.Cd
        p, value = coef if isinstance(coef, tuple) else (f"{loc}.Cd", coef)
        if drift and not named:
            # the truth's parameter reported as aliased with a named one: the recordings fix
            # their combination, and the report says so
            aliased = any(p in drift.get("aliased_with", {}).get(q, []) for q in named_params)
            named = located = aliased
        if drift:
            err = abs(drift["values"].get(p, float("nan")) - value) / abs(value)
            shifts = drift.get("shifts") or {}
            group = [p] + [q for q in named_params if p in drift.get("aliased_with", {}).get(q, [])]
            if p in drift.get("aliased_with", {}):
                group += drift["aliased_with"][p]
            group = list(dict.fromkeys(g for g in group if g in shifts))
            refit = res["retune"]["parameters"]
            if group and p in shifts:
                # the aliased group's summed relative shift against the truth's (a product
                # of efficiencies moves by the sum of the relative shifts, to first order)
                rel = sum(shifts[g] / (refit[g] - shifts[g]) for g in group)
                truth0 = refit[p] - shifts[p]  # the commissioning value
                true_rel = (value - truth0) / truth0
                shift_err = abs(rel - true_rel) / abs(true_rel)
    elif kind is not None and top is not None:
        where = adopted or top
        comps = where.get("components") or [where["location"]]
        located = loc in comps or loc == where["location"]
        named = (
            where["hypothesis"] == kind
            or any(a.startswith(f"{kind} @ ") for a in (top.get("aliased_with") or []))
            and where is top
        )
        if kind == "sensor bias" and res["verdict"] == "sensor fault" and located:
            # bias and gain of one sensor are aliased over a narrow range: both name it
            named = where["hypothesis"] in ("sensor bias", "sensor gain")
        if coef is not None and adopted and where["hypothesis"] == kind:
            err = abs(adopted["coefficient"] - coef) / abs(coef)
            u = adopted.get("uncertainty")
            z = (adopted["coefficient"] - coef) / u if u else None
    ho = res.get("holdout") or {}
    return {
        "case": name,
        "detected": res["detected"],
        "verdict": res["verdict"],
        "expected_verdict": verdict,
        "top": f"{top['hypothesis']} @ {top['location']}" if top else "",
        "adopted": f"{adopted['hypothesis']} @ {adopted['location']}" if adopted else "",
        "located": located,
        "named": named,
        "coefficient_error": err,
        "coefficient_z": z,
        "drift": res.get("drift"),
        "drift_aliased": aliased,
        "drift_combined_shift_error": shift_err,
        "chi2_before": ho.get("chi2_before"),
        "chi2_after": ho.get("chi2_after"),
        "rms_before": ho.get("rms_before"),
        "rms_after": ho.get("rms_after"),
        "n_holdout": ho.get("n"),
        "adopted_parameters": res.get("adopted_parameters"),
        "closure": (res.get("closure") or {}).get("form"),
        "closure_explained": (res.get("closure") or {}).get("explained"),
        # every location the closure was fitted at, with its chi-square and criterion
        "closure_candidates": (res.get("closure") or {}).get("candidates"),
        "seconds": secs,
        "timings": res.get("timings"),
        "n_points": len(rec),
    }


class _Progress:
    """A log that prints each message of the chain with the seconds since discovery started
    (:meth:`start`, called once the recordings are made)."""

    def __init__(self):
        self.t0 = time.perf_counter()

    def start(self):
        self.t0 = time.perf_counter()

    def __call__(self, msg):
        print(f"  [{time.perf_counter() - self.t0:6.1f} s] {msg}", flush=True)


def _fmt(v, f="{:.3g}"):
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    return f.format(v) if isinstance(v, float) else str(v)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", default="seatwin.models.air_line:build_air_line")
    ap.add_argument("--cases", nargs="*", help="case names (default: all of the model's)")
    ap.add_argument("--json")
    ap.add_argument("--repeats", type=int, default=1, help="recordings per operating point")
    ap.add_argument("--params", help="parameter file of the model (recordings and discovery)")
    ap.add_argument("--log", action="store_true", help="print the chain's progress")
    ap.add_argument(
        "--write-recordings",
        metavar="FILE",
        help="write the recordings of the one case given (.csv or .parquet) instead of running "
        "discovery on them (for `seatwin discover MODEL --recordings FILE`)",
    )
    args = ap.parse_args(argv)
    setup = read_setup(setup_for(args.model))
    cases, levels = MODELS[args.model]
    if args.write_recordings:
        if not args.cases or len(args.cases) != 1:
            ap.error("--write-recordings needs exactly one case (--cases NAME)")
        name = args.cases[0]
        seed = 100 + list(cases).index(name)
        rec = case_recordings(setup, name, seed, cases, levels, args.repeats, args.params)
        print(f"{write_recordings(rec, args.write_recordings)}: {len(rec)} recordings of {name!r}")
        return
    rows = []
    for name in args.cases or list(cases):
        seed = 100 + list(cases).index(name)
        log = _Progress() if args.log else None
        rows.append(run_case(setup, name, seed, cases, levels, args.repeats, args.params, log))
        r = rows[-1]
        print(
            f"{r['case']:32s} verdict={r['verdict']:16s} top={r['top']:45s} "
            f"located={_fmt(r['located'])} named={_fmt(r['named'])} "
            f"coef_err={_fmt(r['coefficient_error'])} (z {_fmt(r['coefficient_z'])}) "
            f"holdout chi2 {_fmt(r['chi2_before'])} -> "
            f"{_fmt(r['chi2_after'])} (n={r['n_holdout']}), rms {_fmt(r['rms_before'])} -> "
            f"{_fmt(r['rms_after'])}  [{r['seconds']:.1f} s, {r['n_points']} recordings]",
            flush=True,
        )
        if args.log and r["timings"]:
            print("  stages: " + ", ".join(f"{k} {v:.1f} s" for k, v in r["timings"].items()))
    lib = [r for r in rows if r["expected_verdict"] != "consistent"]
    print(
        f"\nlocated top-1: {sum(bool(r['located']) for r in lib)}/{len(lib)}, named: "
        f"{sum(bool(r['named']) for r in lib)}/{len(lib)}, verdict as expected: "
        f"{sum(r['verdict'] == r['expected_verdict'] for r in rows)}/{len(rows)}"
    )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
