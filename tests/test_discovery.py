"""Discrepancy discovery (seatwin.discovery) on the small gas system models/air_line.py.

The recordings are synthetic with a concealed effect made here by graph editing; the chain
never sees it (only the recordings go in)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pandas as pd
import pytest
from scipy import stats
from seatwin.discovery import discover, grid, library, make_recordings, read_setup, setup_for
from seatwin.discovery.closure import stlsq
from seatwin.discovery.evaluate import SteadyEvaluator
from seatwin.discovery.locate import score_tests
from seatwin.discovery.pipeline import detect, split_holdout
from seatwin.discovery.version import base_system, edited_system

MODEL = "seatwin.models.air_line:build_air_line"
LEVELS = {"p_supply": [1.3e5, 1.6e5, 2.0e5, 2.5e5], "T_coolant": [290.0, 305.0, 320.0]}


@pytest.fixture(scope="module")
def setup():
    return read_setup(setup_for(MODEL))


def test_false_alarm_rate_at_the_chosen_level(setup):
    # noise-only recordings: the model's own predictions plus Gaussian noise of the stated
    # sigmas; the chi-square test must fire in a fraction alpha of them
    cond = grid(setup, LEVELS)
    clean = make_recordings(setup, cond, noise=False)
    pred = clean.values.copy()  # the model's exact predictions (noise-free truth = model)
    rng = np.random.default_rng(7)
    alpha, trials = 0.05, 1000
    truth, sig = clean.values.to_numpy(), clean.sigma.to_numpy()
    fired = 0
    for _ in range(trials):
        noisy = truth + rng.normal(0.0, 1.0, truth.shape) * sig
        fired += detect((noisy - pred.to_numpy()) / sig, alpha)["detected"]
    # binomial(1000, 0.05): mean 50, sd 6.9; 3.5 sd either side
    assert 26 <= fired <= 74, fired


def test_detect_dof_and_threshold():
    r = np.zeros((9, 6))
    d = detect(r, 0.01)
    assert d["dof"] == 54 and not d["detected"]
    # the 0.99 quantile of chi-square with 54 dof (scipy), exceeded by 54 values of 1.5 sigma
    assert d["threshold"] == pytest.approx(stats.chi2.ppf(0.99, 54))
    assert detect(np.full((9, 6), 1.5), 0.01)["detected"]


def test_holdout_split_is_a_quarter_of_the_conditions_and_fixed_by_seed(setup):
    rec = make_recordings(setup, grid(setup, LEVELS), noise=False)
    train, hold = split_holdout(rec, 0.25, seed=0)
    assert len(hold) == 3 and len(train) == 9  # 12 conditions, a quarter held out
    assert split_holdout(rec, 0.25, seed=0) == (train, hold)
    assert not set(train) & set(hold)


def test_every_hypothesis_at_zero_strength_equals_the_original(setup):
    cond = pd.DataFrame({"p_supply": [1.6e5], "T_coolant": [305.0]})
    base = SteadyEvaluator(base_system(setup), setup)
    y0 = base.predict(cond, setup.channel_names)
    sig = np.array([c.sigma for c in setup.channels])
    hyps = [h for h in library(base.system, setup, setup.channel_names) if not h.is_sensor]
    kinds = {h.kind for h in hyps}
    assert {"wall heat loss", "leakage orifice", "fouling: UA loss", "extra pressure loss"} <= kinds
    # the augmented model: every hypothesis of the library inserted at once, at zero strength
    s, links = edited_system(setup, hyps)
    y = SteadyEvaluator(s, setup, links, reference=base).predict(cond, setup.channel_names)
    dev = np.abs((y - y0).to_numpy()[0]) / sig
    # exact for the parameter edits, conductors and inserted losses; a leak orifice at zero
    # area adds a connected port whose smooth stream weights carry m_flow_small / 2 (1e-5
    # kg/s) of enthalpy difference: below 1 % of a sensor sigma
    assert dev.max() < 0.01, dev


def test_strength_sensitivity_matches_finite_differences(setup):
    # d outputs / d G of the wall heat loss at zero, by the implicit function theorem and by
    # a second-order one-sided difference (G >= 0: G = 0, 0.5, 1 W/K; linear enough, far above
    # Newton's tolerance)
    cond = pd.DataFrame({"p_supply": [2.0e5], "T_coolant": [290.0]})
    base = SteadyEvaluator(base_system(setup), setup)
    hyps = library(base.system, setup, setup.channel_names)
    h = next(x for x in hyps if x.kind == "wall heat loss" and x.location == "plenum")
    s, links = edited_system(setup, [h])
    ev = SteadyEvaluator(s, setup, links, reference=base)
    _, D = ev.predict(cond, setup.channel_names, {}, [h.strength])
    y0, y1, y2 = (
        ev.predict(cond, setup.channel_names, {h.strength: g}).to_numpy()[0] for g in (0, 0.5, 1)
    )
    fd = (-3.0 * y0 + 4.0 * y1 - y2) / (2.0 * 0.5)
    sig = np.array([c.sigma for c in setup.channels])
    assert np.allclose(D[0, :, 0], fd, atol=1e-4 * sig, rtol=1e-3)
    # physics: a heat loss from the hot plenum cools it (dT/dG < 0)
    assert D[0, setup.channel_names.index("T_plenum"), 0] < 0


def test_score_test_recovers_a_strength_and_ignores_what_parameters_absorb():
    rng = np.random.default_rng(3)
    n = 40
    J = rng.normal(size=(n, 2))
    g_free = rng.normal(size=n)
    g_absorbed = J @ np.array([0.7, -0.2])  # exactly what the parameters can absorb
    r = 2.5 * g_free + J @ np.array([1.0, 3.0])

    class H:
        def __init__(self, key, sign=0):
            self.key, self.sign = key, sign

    hs = [H("free"), H("absorbed"), H("wrong sign", sign=1)]
    G = np.column_stack([g_free, g_absorbed, -g_free])
    sc = {s.hypothesis.key: s for s in score_tests(r, J, G, hs)}
    # flat priors: the projection removes J exactly, so the free strength is recovered exactly
    assert sc["free"].beta == pytest.approx(2.5, rel=1e-10)
    assert sc["absorbed"].score == 0.0
    # a one-sided hypothesis whose best strength is negative scores zero
    assert sc["wrong sign"].score == 0.0


def test_closure_candidates_include_what_a_moved_prior_absorbs():
    """A hypothesis whose signature is a prior's scores nothing (the prior absorbs it) but is a
    closure candidate when the re-tune moved that prior, at the prior's component only."""
    from seatwin.discovery.closure_location import candidates
    from seatwin.discovery.hypotheses import Hypothesis

    rng = np.random.default_rng(5)
    n = 40
    # two priors with orthogonal whitened signatures (so the start strength below is exact)
    J, _ = np.linalg.qr(rng.normal(size=(n, 2)))
    J = J * np.array([30.0, 20.0])

    def hyp(kind, comp, sign=1):
        edit = ("modify", comp, "x", "loss", "f")
        return Hypothesis(kind, comp, f"{comp}.f_{kind}", "1", kind, (comp,), sign, edit=edit)

    hs = [
        hyp("loss", "a"),  # the signature of prior a.x (opposite sign: a loss lowers x)
        hyp("loss", "b"),  # the signature of prior b.y, which did not move significantly
        hyp("loss", "c"),  # the signature of a.x, at another component
        hyp("free1", "d"),
        hyp("free2", "e"),
        hyp("free3", "f"),
    ]
    g_free = rng.normal(size=(n, 3))
    G = np.column_stack([-0.9 * J[:, 0], -1.1 * J[:, 1], -0.5 * J[:, 0], g_free])
    r = g_free @ np.array([3.0, 2.0, 0.5]) + J @ np.array([0.1, 0.01])
    scores = score_tests(r, J, G, hs, prior_sigma=np.array([0.02, 0.02]))

    class Retune:  # the re-tune's result: a.x moved by 5 and b.y by 0.5 posterior sigma
        values = {"a.x": 1.0 + 5 * 0.004, "b.y": 2.0 + 0.5 * 0.004}
        uncertainties = {"a.x": 0.004, "b.y": 0.004}

    theta0 = {"a.x": 1.0, "b.y": 2.0}
    cands = candidates(scores, hs, J, G, ["a.x", "b.y"], Retune, theta0, n_top=2)
    keys = [c["hypothesis"].key for c in cands]
    # the two best by the two-sided score (the free signatures with the largest strengths),
    # then the hypothesis at a.x's component; b's (prior not moved) and c's (another
    # component) are no candidates
    assert keys == ["free1 @ d", "free2 @ e", "loss @ a"]
    assert "a.x" in cands[2]["reason"]
    # it starts from the re-tune with a.x's shift (+0.02) handed to its strength: its
    # signature is -0.9 times a.x's, so the strength is -0.02 / 0.9, and a.x is back at its
    # commissioning value (b.y stays re-tuned); the ranked ones start at the commissioning
    # values with their score test's estimate
    assert cands[2]["beta"] == pytest.approx(-0.02 / 0.9, rel=1e-12)
    assert cands[2]["start"] == {"a.x": 1.0, "b.y": Retune.values["b.y"]}
    first = next(s for s in scores if s.hypothesis.key == "free1 @ d")
    assert cands[0]["start"] is None and cands[0]["beta"] == first.beta


def test_stlsq_recovers_a_sparse_form():
    x = np.linspace(0.5, 1.5, 12)
    X = np.column_stack([np.ones_like(x), x, x**2])
    y = 0.2 + 0.3 * x
    xi = stlsq(X, y, np.ones_like(x), threshold=0.02)
    assert xi[2] == 0.0 and xi[0] == pytest.approx(0.2) and xi[1] == pytest.approx(0.3)


def _fouled(s):
    s["cooler"]._parameters["UA_nominal"].value *= 0.75  # 25 % UA loss, concealed
    return {}


def test_clean_recordings_discover_nothing(setup):
    rec = make_recordings(setup, grid(setup, LEVELS), seed=11)
    res = discover(setup, rec)
    assert res["verdict"] == "consistent" and not res["detected"]
    assert res["holdout"]["chi2_after"] == res["holdout"]["chi2_before"]


@pytest.mark.slow
def test_concealed_cooler_fouling_is_located_named_and_recovered(setup, tmp_path):
    rec = make_recordings(setup, grid(setup, LEVELS), _fouled, seed=5)
    res = discover(setup, rec)
    assert res["detected"] and res["verdict"] == "missing physics"
    a = res["adopted"]
    assert (a["hypothesis"], a["location"]) == ("fouling: UA loss", "cooler")
    assert a["explained"]
    # the UA prior (4 %) holds the commissioning value, so the 25 % loss is the new term;
    # recovered within 3 standard uncertainties of the truth
    assert abs(a["coefficient"] - 0.25) < 3 * a["uncertainty"]
    ho = res["holdout"]
    assert ho["chi2_after"] < 0.1 * ho["chi2_before"]
    assert res["nonregression"]["verdict"] == "pass"
    from seatwin.discovery import save
    from seatwin.models.parameters import read_parameter_file

    out = save(res, tmp_path / "out")
    rows = {r.name: r for r in read_parameter_file(out / "parameters.csv")}
    assert rows["cooler.disc_UA_loss"].status == "discovered"
    from seatwin.discovery.version import build_version

    system = build_version(out / "version.json")
    assert "disc_UA_loss" in system["cooler"]._parameters


@pytest.mark.slow
def test_concealed_sensor_bias_is_a_sensor_fault(setup):
    # +2 K on a 0.5 K thermometer (4 sigma at every point); at 3 sigma the re-tuned
    # parameters absorb enough of it on some noise draws that drift is not rejected
    rec = make_recordings(setup, grid(setup, LEVELS), sensor={"T_receiver": (2.0, 0.0)}, seed=106)
    res = discover(setup, rec)
    assert res["verdict"] == "sensor fault"
    assert res["adopted"]["location"] == "T_receiver"


@pytest.mark.slow
def test_drift_within_the_prior_is_parameter_drift(setup):
    rec = make_recordings(setup, grid(setup, LEVELS), params={"outlet.Cd": 0.77}, seed=9)
    res = discover(setup, rec)
    assert res["verdict"] == "parameter drift"
    assert res["drift"]["parameters"] == ["outlet.Cd"]


def test_cli_discover_json(setup, tmp_path, capsys):
    from seatwin.cli import main
    from seatwin.models.recordings import write_recordings

    rec = make_recordings(
        setup, grid(setup, {"p_supply": [1.3e5, 2.0e5], "T_coolant": [290.0, 320.0]}), seed=2
    )
    path = write_recordings(rec, tmp_path / "rec.csv")
    assert (
        main(["discover", MODEL, "--recordings", str(path), "--out", str(tmp_path / "o"), "--json"])
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert set(out) >= {
        "detected",
        "chi2",
        "dof",
        "verdict",
        "ranking",
        "adopted",
        "holdout",
        "nonregression",
    }
    assert (tmp_path / "o" / "index.html").exists()


def test_cli_discover_runs_a_users_own_builder_given_explicitly(setup, tmp_path, capsys):
    # a builder outside the registry runs from the command line behind --model: the user's
    # module wraps the air line, and its set-up file names no builder at all
    import sys

    from seatwin.cli import main
    from seatwin.models.recordings import write_recordings

    pkg = tmp_path / "userpkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "lines.py").write_text(
        "from seatwin.models.air_line import build_air_line\n\n"
        "CALLS = []\n\n\n"
        "def my_line(**kw):\n    CALLS.append(kw)\n    return build_air_line(**kw)\n"
    )
    text = setup_for(MODEL).read_text()
    line = next(ln for ln in text.splitlines() if ln.strip().startswith("builder"))
    (tmp_path / "mine.toml").write_text(text.replace(line, ""))
    rec = make_recordings(
        setup, grid(setup, {"p_supply": [1.3e5, 2.0e5], "T_coolant": [290.0, 320.0]}), seed=2
    )
    path = write_recordings(rec, tmp_path / "rec.csv")
    sys.path.insert(0, str(tmp_path))
    try:
        argv = ["discover", "--model", "userpkg.lines:my_line", "--setup"]
        argv += [str(tmp_path / "mine.toml"), "--recordings", str(path)]
        argv += ["--out", str(tmp_path / "o"), "--json"]
        assert main(argv) == 0
        assert sys.modules["userpkg.lines"].CALLS  # the user's builder built the model
    finally:
        sys.path.remove(str(tmp_path))
        for name in [m for m in sys.modules if m.startswith("userpkg")]:
            del sys.modules[name]
    assert json.loads(capsys.readouterr().out)["verdict"] == "consistent"  # clean recordings


def test_a_constant_closure_is_the_constant_hypothesis(setup):
    # s = xi_0 (m/m_ref)^0 written into the cooler's equations equals the UA loss xi_0 itself
    from seatwin.discovery.hypotheses import apply_closure

    cond = pd.DataFrame({"p_supply": [1.6e5], "T_coolant": [305.0]})
    base = SteadyEvaluator(base_system(setup), setup)
    h = next(
        x for x in library(base.system, setup, setup.channel_names) if x.kind == "fouling: UA loss"
    )
    s1, links = edited_system(setup, [h])
    y1 = SteadyEvaluator(s1, setup, links, reference=base).predict(
        cond, setup.channel_names, {h.strength: 0.1}
    )
    s2 = base_system(setup)
    names = apply_closure(s2, h, {"1": 0.1, "m^": 0.0}, m_ref=0.3)
    assert names == ["cooler.disc_closure_0"]  # a zero coefficient adds no parameter
    y2 = SteadyEvaluator(s2, setup, {}, reference=base).predict(cond, setup.channel_names)
    assert np.allclose(y1.to_numpy(), y2.to_numpy(), rtol=1e-12, atol=0.0)


def test_holdout_recordings_as_trust_reference():
    # the cooling circuit's channels and conditions map onto its trust study's outputs and
    # inputs by model variable names
    from seatwin.discovery.trust_check import holdout_reference
    from seatwin.models.registry import MODELS

    cs = read_setup(setup_for("cooling_circuit"))
    cond = pd.DataFrame({"Q_load": [6.0e5], "T_sea": [293.15]})
    rec = make_recordings(cs, cond, noise=False)
    ref = holdout_reference(MODELS["cooling_circuit"].study, cs, rec)
    assert set(ref["output"]) == {"x_valve", "T_cooler_out", "T_jw_in", "T_sw_out"}
    assert set(ref["condition"]) == {"Q_load=600000,T_sea=293.15"}
    assert set(ref["status"]) == {"synthetic"}  # generated recordings carry their truth


def test_engine_holdout_recordings_as_trust_reference():
    # the engine's load condition sets the design column load_pct (set-up parameter
    # "@load_pct", study input load with model_name load_pct) and its outputs without a
    # model_name are the engine's by their own names; Pmax (the engine's highest cylinder) is
    # not the study's Pmax (cylinder 1, model_name Pmax_cyl1), and Exh_T_after_turbine and
    # air_mass_flow are no study outputs, so 5 of the 8 channels map
    from seatwin.discovery.trust_check import holdout_reference
    from seatwin.models.recordings import recordings_from_frame
    from seatwin.models.registry import MODELS

    es = read_setup(setup_for("w8l50df"))
    row = {"id": "p00", "load_pct": 75.0, "ambient_T": 298.15}
    row.update({c.name: 0.5 * sum(c.plausible) for c in es.channels})
    rec = recordings_from_frame(pd.DataFrame([row]), es.schema(), source="hand-made")
    ref = holdout_reference(MODELS["w8l50df"].study, es, rec)
    assert set(ref["output"]) == {"TC_RPM", "Exh_T", "CA_P", "CA_T", "FOC"}
    assert set(ref["condition"]) == {"load=75,amb_T=298.15"}
    # no <channel>_true columns: recorded data, the trust module's "published" status
    assert set(ref["status"]) == {"published"}
    # the channel's sigma of the set-up (no <channel>_sigma column) is the reference's u_meas
    assert ref.set_index("output").at["TC_RPM", "u_meas"] == es.channel("TC_RPM").sigma
    # two recordings of one condition are one reference (the trust module refuses two per
    # output and condition): their mean, with the uncertainty of a mean of two, sigma / sqrt 2
    second = {**row, "id": "p01", "TC_RPM": row["TC_RPM"] + 100.0}
    rec2 = recordings_from_frame(pd.DataFrame([row, second]), es.schema(), source="hand-made")
    ref2 = holdout_reference(MODELS["w8l50df"].study, es, rec2).set_index("output")
    assert len(ref2) == 5
    assert ref2.at["TC_RPM", "value"] == pytest.approx(row["TC_RPM"] + 50.0, rel=1e-12)
    assert ref2.at["TC_RPM", "u_meas"] == pytest.approx(es.channel("TC_RPM").sigma / np.sqrt(2))


def test_engine_trust_models_of_a_version(tmp_path):
    # the engine's non-regression assesses the engine study evaluator, not the generic DAE one:
    # the original with the version's base parameter file ("calibrated" by name, the study's
    # own [model]), the version by the discovery factory with the version file's hash
    import hashlib

    from seatwin.discovery.engine_version import FACTORY
    from seatwin.discovery.trust_check import engine_models
    from seatwin.models.engine_study import CALIBRATED
    from seatwin.models.registry import MODELS

    es = read_setup(setup_for("w8l50df"))
    study = MODELS["w8l50df"].study
    v = {
        "schema": "seatwin.discovery.version/1",
        "model": "w8l50df",
        "builder": es.builder,
        "builder_kwargs": es.builder_kwargs,
        "base_parameter_file": str(CALIBRATED),
        "edits": [],
        "parameters": {"turb.flow_scale": 0.43},
        "uncertainties": {},
    }
    f = tmp_path / "version.json"
    f.write_text(json.dumps(v))
    old, new, note = engine_models(study, f, es)
    assert old.factory == "seatwin.models.engine_study:engine_evaluator"
    assert old.kwargs == {"parameter_file": "calibrated"} and note == ""
    assert new.factory == FACTORY
    assert new.kwargs == {"version": str(f.resolve()), "setup": str(setup_for("w8l50df"))}
    assert new.model_hash == hashlib.sha256(f.read_bytes()).hexdigest()[:16]
    # a version discovered on the folder's parameters.csv: both assessments use that file (the
    # original is the model discovery started from), and the result says so
    v["base_parameter_file"] = None
    f.write_text(json.dumps(v))
    old, new2, note = engine_models(study, f, es)
    assert old.kwargs == {} and "calibrated" in note
    assert new2.model_hash != new.model_hash  # a rewritten version is another model


@pytest.mark.parametrize("target", ["os:system", "subprocess:run", "seatwin.models.air_line:other"])
def test_setup_file_naming_code_is_refused_before_any_import(tmp_path, monkeypatch, target):
    # a set-up file is data: it may name a registered model's builder only;
    # the check runs before anything is imported, so an import attempt fails the test
    import importlib

    from seatwin.discovery import SetupError

    text = setup_for("air_line").read_text()
    line = next(ln for ln in text.splitlines() if ln.strip().startswith("builder"))
    f = tmp_path / "evil_discovery.toml"
    f.write_text(text.replace(line, f'builder = "{target}"'))

    def no_import(name, *a, **k):
        raise AssertionError(f"imported {name!r} while reading a set-up file")

    monkeypatch.setattr(importlib, "import_module", no_import)
    with pytest.raises(SetupError, match="not a registered model"):
        read_setup(f)


def test_priors_whose_bounds_exclude_the_models_value_are_refused_before_any_solve(
    setup, tmp_path, monkeypatch
):
    # outlet.Cd is 0.8 in the air line: bounds [0.9, 1.0] would start every refit clamped at
    # 0.9, far from the commissioning value, and the refit would end worse than no fit
    from seatwin.discovery import SetupError, pipeline

    text = setup_for(MODEL).read_text()
    start = text.index('name = "outlet.Cd"')
    end = text.index("lower = 0.5", start)
    bad = text[:end] + "lower = 0.9" + text[end + len("lower = 0.5") :]
    f = tmp_path / "air_line_discovery.toml"
    f.write_text(bad)
    rec = make_recordings(setup, grid(setup, LEVELS), seed=11)
    solves = []
    original = pipeline.evaluator

    def counting(*a, **k):
        ev = original(*a, **k)
        solve = ev.solve
        ev.solve = lambda *x, **y: solves.append(1) or solve(*x, **y)
        return ev

    monkeypatch.setattr(pipeline, "evaluator", counting)
    with pytest.raises(SetupError, match=r"outlet.Cd: its commissioning value 0.8 is outside"):
        discover(read_setup(f), rec)
    assert not solves


# ------------------------------------------------------------------ which sensor separates them
def _plenum_leak(s):
    # a 50 mm2 leak from the plenum to the room, concealed (5 % of the inflow: 0.010 of 0.210
    # kg/s at 1.3 bar, 0.024 of 0.492 kg/s at 2.5 bar)
    from seatwin.components.fluid import Ambient, Restriction

    vol = s["plenum"]
    leak = s.add(Restriction("truth_leak", vol.medium, Cd=1.0, A=5.0e-5))
    env = s.add(Ambient("truth_env", vol.medium, p=1.0e5, T=300.0))
    s.connect(vol.port_3, leak.port_a)
    s.connect(leak.port_b, env.port)
    return {"truth_env.T": "temperature"}


def _reduced_setup_file(folder):
    """The air line's set-up without the plenum and coolant-outlet thermometers, and without
    the supply's flow path: a leak at the plenum and an extra pressure loss ahead of it then
    read alike (both lower the outlet flow and the pressures), and the loss between supply and
    filter (the same pressure drop ahead of the filter instead of behind it, which no sensor of
    the model tells from the filter-plenum loss) is not tested."""
    text = setup_for(MODEL).read_text()
    for ch in ("T_plenum", "T_coolant_out"):
        start = text.index(f"[channels.{ch}]")
        end = text.index("\n\n", start)
        text = text[:start] + text[end + 2 :]
    text = text.replace("exclude = []", 'exclude = ["supply"]')
    path = folder / "air_line_discovery.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def aliased(tmp_path_factory):
    path = _reduced_setup_file(tmp_path_factory.mktemp("aliased"))
    reduced = read_setup(path)
    rec = make_recordings(reduced, grid(reduced, LEVELS), _plenum_leak, seed=6)
    return path, reduced, rec, discover(reduced, rec, closure=False)


def test_aliased_hypotheses_get_the_sensor_that_separates_them(aliased):
    _, _, _, res = aliased
    top, second = (f"{r['hypothesis']} @ {r['location']}" for r in res["ranking"][:2])
    pair = {"leakage orifice @ plenum", "extra pressure loss @ filter.port_b -- plenum.port_1"}
    assert {top, second} == pair  # the concealed leak and the loss ahead of the plenum lead
    assert second in res["ranking"][0]["aliased_with"]  # |cos| >= 0.98 on the recorded channels
    exp = res["experiment"]
    assert set(exp["between"]) == pair
    assert {"operating_point", "expected_chi2_separation"} <= set(exp)  # the point stays
    # the recorded channels give them less than one unit of chi-square apart: within noise
    assert exp["recorded_chi2_separation"] < 1.0
    best = exp["sensors"][0]
    # a flow meter ahead of the plenum: the leak makes the inflow exceed the outlet flow, a
    # loss does not (the one candidate upstream of the leak; cooler.m_flow reads the outlet's)
    assert best["variable"] == "filter.m_flow" and best["unit"] == "kg/s"
    # default sigma: 1 % of the reading, the median over the training points of inflows of
    # 0.21 to 0.49 kg/s (1.3 to 2.5 bar)
    assert 0.0021 < best["sigma"] < 0.0049
    # far above chi2_0.99(1) = 6.6, the level at which one more value tells them apart
    assert best["expected_chi2_separation"] > 10 * stats.chi2.ppf(0.99, 1)
    assert min(best["by_truth"].values()) == best["expected_chi2_separation"]
    # a sensor known not to help: the adiabatic plenum is fed at the supply temperature, and
    # at steady state neither a leak from it nor an isenthalpic loss ahead of it changes its
    # temperature (the secant signatures vanish to the solver's tolerance)
    plenum_t = next(s for s in exp["sensors"] if s["variable"] == "plenum.T")
    assert plenum_t["sigma_rule"] == "1 K"
    assert plenum_t["expected_chi2_separation"] < 1e-3 * best["expected_chi2_separation"]


def test_recording_the_suggested_sensor_locates_the_concealed_leak(aliased):
    # the same recordings with the suggested variable recorded too (its noise drawn after the
    # others', so theirs are unchanged) at the suggested sensor's sigma
    from seatwin.discovery.setup import ChannelSpec

    _, reduced, _, res = aliased
    best = res["experiment"]["sensors"][0]
    extra = ChannelSpec("m_filter", best["variable"], best["unit"], best["sigma"], (0.0, 5.0))
    more = dataclasses.replace(reduced, channels=[*reduced.channels, extra])
    rec = make_recordings(more, grid(more, LEVELS), _plenum_leak, seed=6)
    res2 = discover(more, rec, closure=False)
    a = res2["adopted"]
    top = res2["ranking"][0]
    assert (top["hypothesis"], top["location"]) == ("leakage orifice", "plenum")
    assert (a["hypothesis"], a["location"]) == ("leakage orifice", "plenum")
    assert a["explained"]
    # the concealed area (50 mm2) within 3 standard uncertainties
    assert abs(a["coefficient"] - 5.0e-5) < 3 * a["uncertainty"]
    # the loss is no longer aliased with the leak
    assert not res2["ranking"][0]["aliased_with"]


def test_cli_json_and_report_list_the_sensors(aliased, tmp_path, capsys, monkeypatch):
    # the command line's short JSON and the HTML page carry the suggestion (the chain's result
    # is the fixture's: discover itself is not run again)
    import seatwin.discovery as disc
    from seatwin.cli import main
    from seatwin.models.recordings import write_recordings

    path, _, rec, res = aliased
    monkeypatch.setattr(disc, "discover", lambda *a, **k: res)
    csv = write_recordings(rec, tmp_path / "rec.csv")
    argv = ["discover", MODEL, "--setup", str(path), "--recordings", str(csv)]
    assert main([*argv, "--out", str(tmp_path / "o"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["experiment"]["sensors"][0]["variable"] == "filter.m_flow"
    assert set(out["experiment"]["sensors"][0]) >= {
        "variable",
        "unit",
        "sigma",
        "expected_chi2_separation",
    }
    page = (tmp_path / "o" / "index.html").read_text()
    assert "Which sensor would tell" in page and "<td>filter.m_flow</td>" in page
    assert main([*argv, "--out", str(tmp_path / "o2")]) == 0
    assert ": record filter.m_flow (sigma " in capsys.readouterr().out


def test_sensor_gain_is_what_the_recorded_fit_cannot_reproduce():
    # two hypotheses with the same signature g on the recorded rows, told apart by a new
    # sensor that reads only b (u): the closed forms of the two linear least-squares fits
    from seatwin.discovery.sensors import gains

    rng = np.random.default_rng(1)
    g, u = rng.normal(size=30), rng.normal(size=5)
    R = np.column_stack([g, g])
    N = np.column_stack([np.zeros(5), u])
    ba, bb = 0.7, 1.3
    d_ab, d_ba, s_ab, s_ba = gains(R, N, (ba, bb), 0)
    assert s_ab == pytest.approx(0.0, abs=1e-20) and s_ba == pytest.approx(0.0, abs=1e-20)
    # b true, a fitted: a reproduces g exactly and reads nothing on the sensor: |u|^2 beta_b^2
    assert d_ab == pytest.approx(bb**2 * (u @ u), rel=1e-10)
    # a true, b fitted: b's strength trades the recorded rows against the sensor's
    gg, uu = g @ g, u @ u
    assert d_ba == pytest.approx(ba**2 * gg * uu / (gg + uu), rel=1e-10)
    # a calibration parameter (flat prior) that moves the sensor alone absorbs it all
    R1 = np.column_stack([np.zeros(30), g, g])
    N1 = np.column_stack([u, np.zeros(5), u])
    assert max(gains(R1, N1, (ba, bb), 1)[:2]) == pytest.approx(0.0, abs=1e-18)
    # with a prior of sigma 0.1 it absorbs only part: (1/0.1)^2 = 100 per unit^2 of the shift
    partial = gains(R1, N1, (ba, bb), 1, prior_sigma=[0.1])[0]
    assert 0.0 < partial < bb**2 * uu


def test_candidate_sensors_and_declared_ones(setup, tmp_path):
    from seatwin.discovery import SetupError
    from seatwin.discovery.sensors import candidates

    base = base_system(setup)
    names = [c.variable for c in candidates(base, setup)]
    # the components' own pressures, temperatures and mass flows less the six recorded ones
    # (plenum.p/T, receiver.p/T, outlet.m_flow, cooler.T_coolant_out); no port variables, no
    # boundary (an Ambient declares none), no inserted element
    assert set(names) == {
        "filter.m_flow",
        "filter.T_a",
        "filter.T_b",
        "cooler.m_flow",
        "cooler.T_a",
        "cooler.T_b",
        "outlet.T_a",
        "outlet.T_b",
    }
    text = setup_for(MODEL).read_text()
    table = '\n[sensors.m_filter]\nvariable = "filter.m_flow"\nunit = "kg/s"\nsigma = 0.003\n'
    f = tmp_path / "air_line_discovery.toml"
    f.write_text(text + table)
    declared = read_setup(f)
    assert [(s.name, s.variable, s.sigma) for s in declared.sensors] == [
        ("m_filter", "filter.m_flow", 0.003)
    ]
    (c,) = candidates(base, declared)
    assert (c.variable, c.sigma_at(np.array([0.3]))[0], c.rule) == (
        "filter.m_flow",
        0.003,
        "declared",
    )
    f.write_text(text + table.replace("filter.m_flow", "filter.nothing"))
    model = base.build()
    with pytest.raises(SetupError, match=r"\[sensors.m_filter\]: variable 'filter.nothing'"):
        candidates(base, read_setup(f), model)
    f.write_text(text + table.replace("0.003", "0.0"))
    with pytest.raises(SetupError, match="sigma must be positive"):
        read_setup(f)


# ------------------------------------------------------------------ patterns and secants
def test_a_pattern_parameter_moves_every_match_alike(setup):
    # a strength shared by repeated units is a * pattern: setting it sets every match, its
    # sensitivity is the sum of the matches' (here filter.dp_nominal and cooler.dp_nominal)
    ev = SteadyEvaluator(base_system(setup), setup)
    cond = pd.DataFrame({"p_supply": [1.6e5, 2.5e5], "T_coolant": [305.0, 290.0]})
    ch = setup.channel_names
    wrt = ["*.dp_nominal", "filter.dp_nominal", "cooler.dp_nominal"]
    _, D = ev.predict(cond, ch, {}, wrt)
    # the same two columns of one sensitivity evaluation, added: exact to rounding
    assert np.allclose(D[:, :, 0], D[:, :, 1] + D[:, :, 2], rtol=1e-12, atol=0.0)
    y = ev.predict(cond, ch, {"*.dp_nominal": 5.0e3}).to_numpy()
    y2 = ev.predict(cond, ch, {"filter.dp_nominal": 5.0e3, "cooler.dp_nominal": 5.0e3})
    # the same point solved twice from different starts: equal to Newton's tolerance
    assert np.allclose(y, y2.to_numpy(), rtol=1e-8, atol=0.0)
    assert ev.value("*.dp_nominal", {}) == ev.value("filter.dp_nominal", {})
    with pytest.raises(KeyError, match=r"no parameter matches '\*\.nothing'"):
        ev.predict(cond, ch, {"*.nothing": 1.0})


def _plenum_orifice(setup):
    """The plenum leak (50 mm2) noise-free and the library's leakage orifice at the plenum
    marked for a secant signature: its evaluator, recordings, channels, healthy prediction,
    whitened residuals, calibration and hypothesis columns, hypothesis and prior sigmas."""
    from seatwin.discovery.pipeline import whitened

    rec = make_recordings(setup, grid(setup, LEVELS), _plenum_leak, noise=False)
    base = SteadyEvaluator(base_system(setup), setup)
    hyps = library(base.system, setup, setup.channel_names)
    h = next(x for x in hyps if x.kind == "leakage orifice" and x.location == "plenum")
    h = dataclasses.replace(h, signature="secant")
    s, links = edited_system(setup, [h])
    ev = SteadyEvaluator(s, setup, links, reference=base)
    ch, cal = setup.channel_names, [p.name for p in setup.calibration]
    Y0, D = ev.predict(rec.conditions, ch, {}, [*cal, h.strength])
    r0 = whitened(rec, Y0)
    Dw = D / rec.sigma[ch].to_numpy()[:, :, None]
    J = Dw[:, :, : len(cal)].reshape(r0.size, -1)
    G = Dw[:, :, len(cal) :].reshape(r0.size, -1)
    lam = np.array([p.prior_sigma for p in setup.calibration])
    return ev, rec, ch, Y0, r0, J, G, h, lam


def test_secant_signature_recovers_an_orifice_the_derivative_underrates(setup):
    # the plenum leak (50 mm2) noise-free; the library's leakage orifice at the plenum scored
    # on its secant signature instead of its derivative at zero area
    from seatwin.discovery.pipeline import secant_signatures

    ev, rec, ch, Y0, r0, J, G, h, lam = _plenum_orifice(setup)
    (by_derivative,) = score_tests(r0.ravel(), J, G, [h], prior_sigma=lam)
    G2, info = secant_signatures(ev, rec, ch, Y0, r0, J, G, [h], lam)
    (by_secant,) = score_tests(r0.ravel(), J, G2, [h], prior_sigma=lam)
    # at zero flow the smoothed upwind transport of the leak port mixes the room's enthalpy
    # into what leaves: the temperatures' derivatives at zero area have the wrong sign
    # (T_receiver +9e3 K/m2 at 1.3 bar, 290 K; the secant to 1e-6 m2 and beyond about -2e3),
    # and the derivative's estimate is 1.53e-5 m2 against the concealed 5e-5 (measured)
    assert by_derivative.beta < 0.5 * 5.0e-5
    # so the first secant (at 1.53e-5) estimates 5.06e-5, outside [trial / 2, 2 trial], and
    # the secant is taken again there: noise-free, near linear, 5.0e-5 to 0.02 % (measured)
    assert info[h.key]["trial"] > 2.0 * by_derivative.beta
    assert by_secant.beta == pytest.approx(5.0e-5, rel=0.01)
    # and the score (the chi-square reduction) is the larger one: 188 against 56 (measured)
    assert by_secant.score > 3.0 * by_derivative.score


def test_secant_taken_at_a_quarter_when_the_model_fails_at_the_trial(setup):
    # the same orifice; the model "fails" above 1e-5 m2 (a stand-in for a point the solver does
    # not reach): the secant is taken at a quarter of the trial instead of keeping the derivative
    from seatwin.assembly.errors import ConvergenceError
    from seatwin.discovery.pipeline import secant_signatures

    ev, rec, ch, Y0, r0, J, G, h, lam = _plenum_orifice(setup)

    class FailsAbove:
        def __init__(self, limit):
            self.limit, self.asked = limit, []

        def predict(self, conditions, channels, params):
            self.asked.append(params[h.strength])
            if params[h.strength] > self.limit:
                raise ConvergenceError("not solved (test stand-in)")
            return ev.predict(conditions, channels, params)

    # the first trial is the derivative's estimate, 1.53e-5 m2 (test above): above 1e-5
    failing = FailsAbove(1.0e-5)
    G2, info = secant_signatures(failing, rec, ch, Y0, r0, J, G, [h], lam)
    assert failing.asked[1] == pytest.approx(failing.asked[0] / 4.0)  # retried at a quarter
    # the secant at the quarter (3.8e-6 m2) is the column kept: its re-estimate (about 5e-5 m2)
    # fails again, and a second failure leaves the secant taken before
    assert info[h.key]["trial"] == pytest.approx(failing.asked[1]) and "error" in info[h.key]
    assert not np.array_equal(G2, G)  # a secant replaced the derivative's column
    # a model that fails everywhere: two tries, the derivative stays, the error is reported
    never = FailsAbove(0.0)
    G3, info3 = secant_signatures(never, rec, ch, Y0, r0, J, G, [h], lam)
    assert len(never.asked) == 2 and np.array_equal(G3, G) and "error" in info3[h.key]
