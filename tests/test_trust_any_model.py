"""Trust checks on any assembled model and no code from study files.

A small model from library parts (a heated block, a wall, a coolant mass, a cooler to a fixed
sea temperature) is assessed from a study made by ``seatwin trust init`` with only the
references and directions filled in. Its steady state is linear in the heat and the sea
temperature: ``T_water = T_sea + Q / G_cooler``, ``T_block = T_water + Q / G_wall``, which the
tests use as the known answer.
"""

from __future__ import annotations

import importlib
import textwrap

import numpy as np
import pandas as pd
import pytest
from seatwin.assembly import System
from seatwin.components.thermal import (
    FixedHeatFlow,
    FixedTemperature,
    HeatCapacitor,
    ThermalConductor,
)
from seatwin.trust import SpecError, load_spec, parse_spec
from seatwin.trust import robustness as rob
from seatwin.trust import validation as val
from seatwin.trust.assess import AssessError, assess, envelope_extrapolation, points_off_levels
from seatwin.trust.skeleton import study_skeleton

Q, G_WALL, G_COOLER, T_SEA = 2000.0, 100.0, 200.0, 298.15
NEWTON = 1e-9  # relative error of a linear balance at a converged steady state


def build_block(loss: float = 0.0) -> System:
    """An 18-line user model (``loss``: a heat loss of the block to the sea [W/K])."""
    s = System("block")
    heater = s.add(FixedHeatFlow("heater", Q_flow=Q))
    block = s.add(HeatCapacitor("block", C=5e4, T_start=350.0))
    wall = s.add(ThermalConductor("wall", G=G_WALL))
    water = s.add(HeatCapacitor("water", C=2e5, T_start=320.0))
    cooler = s.add(ThermalConductor("cooler", G=G_COOLER))
    sea = s.add(FixedTemperature("sea", T=T_SEA))
    s.connect(heater.port, block.port)
    s.connect(block.port, wall.port_a)
    s.connect(wall.port_b, water.port)
    s.connect(water.port, cooler.port_a)
    s.connect(cooler.port_b, sea.port)
    return s


# what the user writes after `seatwin trust init`: measurements and directions, nothing else
USER_STUDY = """
extend = "study.toml"

[outputs.Q_cooler]                 # any variable of the model can be an output
model_name = "cooler.Q_flow"
unit = "W"

[tradeoffs.heater_Q_flow]
block_T = 1                        # more heat through the same conductances: hotter
water_T = 1
[tradeoffs.cooler_G]
block_T = -1                       # a better cooler brings the water closer to the sea
water_T = -1

[[reference]]
output = "block_T"
condition = { heater_Q_flow = 2000.0 }
value = 329.0
u_meas = 0.5
status = "published"

[[reference]]
output = "water_T"
condition = { heater_Q_flow = 2000.0 }
value = 308.5
u_meas = 0.5
status = "published"
"""


def test_any_model_in_ten_lines(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "my_study.toml").write_text(USER_STUDY)
    # ---- the user's code: 3 lines after the model's own definition ----
    (tmp_path / "study.toml").write_text(study_skeleton(build_block))  # = seatwin trust init
    result = assess("my_study.toml", model=build_block, out_dir="out", progress=False)
    print(result.table.to_markdown())
    # ---- checks ----
    rows = result.validation.set_index("output")
    t_water = T_SEA + Q / G_COOLER  # 308.15 K
    t_block = t_water + Q / G_WALL  # 328.15 K
    assert rows.loc["water_T", "predicted"] == pytest.approx(t_water, rel=NEWTON)
    assert rows.loc["block_T", "predicted"] == pytest.approx(t_block, rel=NEWTON)
    # |E| = 0.85 K of 329 K = 0.26 % and 0.35 K of 308.5 K = 0.11 %: inside the skeleton's 5 %
    assert result.table.cell("Validation", "environment").verdict == "pass"
    # every direction stated is confirmed: each input varies on its own (separate = true) and
    # the responses are strictly monotone, so rho = +-1 exactly
    c = result.tradeoffs[result.tradeoffs["expected"].notna()]
    assert len(c) == 4 and (c["verdict"] == "confirmed").all()
    # the cooler's heat is the heater's at steady state, whatever the parameters: read from an
    # eliminated algebraic variable that the library evaluator does not offer by default
    s = result.samples["R1"]
    assert np.allclose(s["Q_cooler"], s["heater_Q_flow"], rtol=NEWTON)
    # the responses to Q and T_sea are affine: R = 1 whatever the slope on one group, flagged
    # and not judged instead of failing robustness by construction
    r = result.ratios.set_index(["input", "output"])
    assert bool(r.loc[("heater_Q_flow", "block_T"), "by_construction"])
    assert bool(r.loc[("sea_T", "water_T"), "by_construction"])
    assert not bool(r.loc[("wall_G", "block_T"), "by_construction"])  # 1/G is not affine
    assert "R = 1 by construction" in result.table.cell("Robustness", "environment").reason
    # the study has no anomaly input: those cells are not assessed, so trust is partial
    assert result.verdict == "partial"


def test_output_that_is_no_variable_lists_close_names(tmp_path):
    text = study_skeleton(build_block).replace('model_name = "water.T"', 'model_name = "water.TT"')
    spec = parse_spec(text, source="typo.toml")
    with pytest.raises(AssessError, match=r"output 'water_T' \(model_name 'water.TT'\).*water\.T"):
        assess(spec, model=build_block(), out_dir=tmp_path, progress=False)


def test_model_objects_run_in_this_process_only(tmp_path):
    spec = parse_spec(study_skeleton(build_block), source="s.toml")
    with pytest.raises(AssessError, match="workers=0"):
        assess(spec, model=build_block().build(), out_dir=tmp_path, workers=2, progress=False)


# --------------------------------------------------------------------------------------------
# No code from study files
HEAD = """
[inputs.x]
kind = "environment"
nominal = 1.0
[outputs.y]
unit = "1"
"""


@pytest.mark.parametrize(
    "model",
    [
        'factory = "subprocess:run"',
        'factory = "os:system"\nkwargs = { command = "touch pwned" }',
        'factory = "../../outside/evil:run"',
        'factory = "seatwin_probe_never_imported:build"',
        'factory = "seatwin.assembly.evaluation:model_evaluator"\n'
        'kwargs = { builder = "os:system", builder_kwargs = { command = "touch pwned" } }',
    ],
)
def test_study_file_naming_code_is_refused_before_any_import(tmp_path, monkeypatch, model):
    imported = []
    real = importlib.import_module

    def spy(name, *args, **kwargs):
        imported.append(name)
        return real(name, *args, **kwargs)

    monkeypatch.setattr(importlib, "import_module", spy)
    path = tmp_path / "evil.toml"
    path.write_text(f"[model]\n{model}\n{HEAD}")
    with pytest.raises(SpecError) as exc:
        load_spec(path)
    assert "cannot name code" in str(exc.value) or "not the builder of a registered" in str(
        exc.value
    )
    line = 3 if "builder" in model else 2  # the line of the factory, or of the kwargs
    assert f"evil.toml:{line}: model." in str(exc.value)
    with pytest.raises(SpecError):
        assess(path, out_dir=tmp_path / "out", progress=False)
    named = {"subprocess", "os", "seatwin_probe_never_imported", "../../outside/evil"}
    assert not named & set(imported), imported
    assert not (tmp_path / "pwned").exists()


def test_study_file_names_a_registered_model():
    spec = parse_spec('[model]\nname = "cooling_circuit"\n' + HEAD, source="ok.toml")
    from seatwin.trust.assess import model_from_spec

    m = model_from_spec(spec)
    # the registry's builder through the library evaluator: the same spec as from Python
    assert m.factory == "seatwin.assembly.evaluation:model_evaluator"
    assert m.kwargs["builder"] == "seatwin.models.cooling_circuit:build_cooling_circuit"
    spec = parse_spec('[model]\nname = "no_such_model"\n' + HEAD, source="bad.toml")
    with pytest.raises(AssessError, match="unknown model 'no_such_model'.*cooling_circuit"):
        model_from_spec(spec)


# --------------------------------------------------------------------------------------------
# Honest summaries
def test_vv20_row_beyond_uncertainty_without_u_num_is_counted_and_named():
    ref = pd.DataFrame(
        {
            "output": ["T", "T"],
            "condition": [1, 2],
            "value": [300.0, 300.0],
            "u_meas": [0.5, 0.5],
            "status": ["published"] * 2,
        }
    )
    # E = 8.2 K against U_val(known) = k u_D = 2 * 0.5 = 1 K, u_num unknown; E = 0.5 K is
    # within even the known part
    pred = {("T", 1): 308.2, ("T", 2): 300.5}
    vv = val.vv20_validation(ref, pred, u_num=None, u_input=0.0, k=2.0)
    assert vv["verdict"].tolist()[0].startswith("not assessable")
    text = val.vv20_summary(vv)
    assert "no row shows" not in text
    assert "1/2 rows within" in text and "1 not assessable" in text
    assert "T@1 (8.2x U_val of the known terms, u_num unknown)" in text
    rows = val.percentage_validation(ref, pred, {"T": val.AcceptanceLimit(pct=5.0)})
    _, reason = val.validation_verdict(rows, vv)
    assert "1 not assessable" in reason and "T@1" in reason


def test_linear_model_robustness_is_not_failed_by_the_default_normalisation():
    spec = parse_spec(HEAD, source="s.toml")
    assert spec.acceptance.ratio_normalisation == "pooled"  # the default
    rng = np.random.default_rng(0)
    x = np.tile(rng.uniform(0.0, 1.0, 100), 2)
    load = np.repeat([50.0, 100.0], 100)
    Y = pd.DataFrame({"y": 3.0 * x + 0.05 * load})  # linear in x and in the load
    X = pd.DataFrame({"x": x})
    pooled = rob.uncertainty_ratios(X, Y, groups=load, normalise="pooled")
    # pooled range of y: 3 (x) + 2.5 (load shift) = 5.5, per-load spread 3: R = (3/5.5)^2
    # up to the sample's min/max of x (within 2 % of the unit interval for 100 points)
    assert np.allclose(pooled["ratio"], (3 / 5.5) ** 2, rtol=0.05) and pooled["passed"].all()
    assert not pooled["by_construction"].any()
    group = rob.uncertainty_ratios(X, Y, groups=load, normalise="group")
    # Eq. 4 per load: R = 1 exactly (rounding) for an affine map, flagged with the reason
    assert np.allclose(group["ratio"], 1.0, atol=1e-12) and group["by_construction"].all()
    verdict, reason = rob.robustness_verdict(group)
    assert verdict == "not assessed" and "R = 1 by construction" in reason and "x->y@50" in reason


def _study(envelope: str, levels: str = "[300.0, 600.0]") -> str:
    return textwrap.dedent(
        f"""
        [study]
        condition_input = "Q"
        [inputs.Q]
        kind = "operating"
        nominal = 600.0
        [inputs.T_sea]
        kind = "environment"
        nominal = 298.15
        low = 278.15
        high = 305.15
        [outputs.y]
        unit = "K"
        [[reference]]
        output = "y"
        condition = 300.0
        value = 1.0
        status = "published"
        [[reference]]
        output = "y"
        condition = 450.0
        value = 1.0
        status = "published"
        [acceptance.limits]
        y = 1.0
        [envelope]
        {envelope}
        [cases.H1]
        kind = "validation"
        fixed = {{ T_sea = 298.15 }}
        levels = {{ Q = {levels} }}
        """
    )


def test_envelope_wider_than_the_reference_data_is_extrapolation():
    from seatwin.trust.assess_points import _reference_points

    spec = parse_spec(_study("T_sea = [278.0, 305.0]\nQ = [300.0, 450.0]"), source="e.toml")
    pts = _reference_points(spec, spec.reference_frame())
    notes = envelope_extrapolation(spec, pts)
    # every reference point is at 298.15 K: the declared 278-305 K is extrapolation; the load
    # envelope is exactly the data's
    assert len(notes) == 1
    assert "T_sea: declared validated envelope [278, 305]" in notes[0]
    assert "reference data [298.15, 298.15]" in notes[0] and "extrapolation" in notes[0]


def test_validation_points_not_among_the_case_levels_are_listed():
    from seatwin.trust.assess_points import _reference_points

    spec = parse_spec(_study("Q = [300.0, 450.0]"), source="l.toml")
    notes = points_off_levels(spec, _reference_points(spec, spec.reference_frame()))
    # the reference rows are at 300 and 450; the case's levels are 300 and 600
    assert any("not among case H1's levels" in n and "450" in n for n in notes)
    assert any("without reference data" in n and "Q=600" in n for n in notes)


# --------------------------------------------------------------------------------------------
# extend: a model version is its differences
def test_a_version_extends_the_base_study_with_its_differences(tmp_path):
    base = tmp_path / "v1.toml"
    base.write_text(study_skeleton(build_block))
    v2 = tmp_path / "v2.toml"
    v2.write_text('extend = "v1.toml"\n[study]\nversion = "2"\n[inputs.sea_T]\nnominal = 290.0\n')
    a, b = load_spec(base), load_spec(v2)
    assert (a.version, b.version) == ("1", "2")
    assert b.inputs["sea_T"].nominal == 290.0 and b.inputs["sea_T"].low == a.inputs["sea_T"].low
    assert b.cases == a.cases and b.reference == a.reference
    # a problem in the base is reported with the base's file and line
    base.write_text(base.read_text().replace("n_boot = 1000", "n_boot = 3"))
    with pytest.raises(SpecError) as exc:
        load_spec(v2)
    line = 1 + base.read_text().splitlines().index("n_boot = 3")
    assert f"{base}:{line}: acceptance.n_boot" in str(exc.value)
    v2.write_text('extend = "v2.toml"\n')
    with pytest.raises(SpecError, match="extends back to itself"):
        load_spec(v2)


# --------------------------------------------------------------------------------------------
# The study-file reference is generated from the schema the parser uses
def test_study_file_reference_in_docs_is_generated_from_the_spec():
    from pathlib import Path

    from seatwin.trust.spec import FIELDS, study_reference

    doc = Path(__file__).resolve().parents[1] / "docs" / "trust_study.md"
    assert doc.read_text(encoding="utf-8") == study_reference(), (
        "docs/trust_study.md is out of date: python -c 'from seatwin.trust.spec import "
        'study_reference as r; print(r(), end="")\' > docs/trust_study.md'
    )
    # every key the parser accepts is documented (the parser takes its keys from FIELDS): an
    # unknown key is refused and the message lists exactly the documented keys
    for section in ("study", "model", "acceptance"):
        with pytest.raises(SpecError) as exc:
            parse_spec(f"[{section}]\nno_such_key = 1\n{HEAD}", source="k.toml")
        listed = str(exc.value).split("expected one of ")[1].split("\n")[0]
        assert set(listed.split(", ")) == {f.key for f in FIELDS[section][1]}


# --------------------------------------------------------------------------------------------
# The command line: init, an installed entry point, --model, --set
BLOCK_PKG = """
from seatwin.assembly import System
from seatwin.components.thermal import (
    FixedHeatFlow, FixedTemperature, HeatCapacitor, ThermalConductor,
)


def build(G_cooler=200.0):
    s = System("block")
    heater = s.add(FixedHeatFlow("heater", Q_flow=2000.0))
    block = s.add(HeatCapacitor("block", C=5e4, T_start=350.0))
    wall = s.add(ThermalConductor("wall", G=100.0))
    water = s.add(HeatCapacitor("water", C=2e5, T_start=320.0))
    cooler = s.add(ThermalConductor("cooler", G=G_cooler))
    sea = s.add(FixedTemperature("sea", T=298.15))
    s.connect(heater.port, block.port)
    s.connect(block.port, wall.port_a)
    s.connect(wall.port_b, water.port)
    s.connect(water.port, cooler.port_a)
    s.connect(cooler.port_b, sea.port)
    return s
"""


def _installed_block(tmp_path):
    """A package offering the block model by a 'seatwin.models' entry point, as `pip install`
    of a user's package would (a dist-info folder on the path)."""
    site = tmp_path / "site"
    (site / "blockpkg").mkdir(parents=True)
    (site / "blockpkg" / "__init__.py").write_text(BLOCK_PKG)
    info = site / "blockpkg-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: blockpkg\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[seatwin.models]\nblock = blockpkg:build\n")
    return site


@pytest.mark.slow  # two `seatwin` processes (~30 s on the shared machine); in-process below
def test_shell_init_and_assess_an_installed_entry_point(tmp_path):
    import json
    import os
    import subprocess
    import sys

    site = _installed_block(tmp_path)
    env = {**os.environ, "PYTHONPATH": str(site), "SEATWIN_COMPILE_MAX_OPS": "100000"}

    def seatwin(*argv):
        return subprocess.run(
            [sys.executable, "-m", "seatwin", *argv],
            cwd=tmp_path,
            env=env,
            capture_output=True,
            text=True,
            timeout=300,
        )

    r = seatwin("trust", "init", "block", "--out", "study.toml")
    assert r.returncode == 0, r.stderr
    text = (tmp_path / "study.toml").read_text()
    assert '[model]\nname = "block"' in text  # the installed model, by name: no code
    # fewer points than the skeleton's, to keep the test short
    (tmp_path / "my_study.toml").write_text(
        USER_STUDY + "[cases.T1]\nsamples = 5\n[cases.R1]\nsamples = 5\n"
    )
    r = seatwin("trust", "--study", "my_study.toml", "--workers", "0", "--json", "--no-progress")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["model"]["factory"] == "seatwin.trust.models:evaluator_of"
    assert d["model"]["kwargs"]["target"] == "entry-point:block"
    cells = {c["step"]: c for c in d["table"]}
    assert cells["Validation"]["environment"] == "pass"
    assert cells["Verification"]["environment"] == "pass"  # 4/4 directions confirmed
    # a factory typed as MODEL is refused: code runs only behind --model
    r = seatwin("trust", "blockpkg:build", "--study", "my_study.toml", "--workers", "0")
    assert r.returncode == 2 and "--model blockpkg:build" in r.stderr


def test_cli_model_option_and_set(tmp_path, monkeypatch, capsys):
    import argparse
    import json

    from seatwin.trust_commands import add_trust_parser, cmd_trust

    site = _installed_block(tmp_path)
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.chdir(tmp_path)

    def cli(*argv):
        parser = argparse.ArgumentParser(prog="seatwin")
        add_trust_parser(parser.add_subparsers(dest="command", required=True))
        args = parser.parse_args(["trust", *argv])
        return cmd_trust(args)

    # the installed entry point by name, the model named by the study file
    assert cli("init", "block", "--out", "study.toml") == 0
    (tmp_path / "my_study.toml").write_text(
        USER_STUDY + "[cases.T1]\nsamples = 5\n[cases.R1]\nsamples = 5\n"
    )
    assert cli("--study", "my_study.toml", "--workers", "0", "--json", "--no-progress") == 0
    d = json.loads(capsys.readouterr().out)
    assert d["model"]["kwargs"]["target"] == "entry-point:block"
    assert {c["step"]: c["environment"] for c in d["table"]}["Verification"] == "pass"
    assert cli("init", "--model", "blockpkg:build", "--out", "study.toml", "--overwrite") == 0
    text = (tmp_path / "study.toml").read_text()
    assert "[model]: none; the model is given as --model blockpkg:build" in text
    # the study's [model] kwargs are the builder's arguments; --set holds a parameter
    (tmp_path / "v.toml").write_text(
        'extend = "study.toml"\n[model]\nkwargs = { G_cooler = 400.0 }\n'
        "[cases.T1]\nsamples = 5\n[cases.R1]\nsamples = 5\n"
    )
    argv = ["--study", "v.toml", "--model", "blockpkg:build", "--workers", "0", "--json"]
    assert cli(*argv, "--set", "sea.T=300.0", "--no-progress") == 0
    d = json.loads(capsys.readouterr().out)
    rows = {r["output"]: r for r in d["validation"]["percentage"]}
    assert d["model"]["kwargs"]["kwargs"] == {"G_cooler": 400.0}  # passed to the builder
    # ... but the study's input cooler_G (nominal 200, from the skeleton) is set at every
    # point over the builder's value: T_water = T_sea + Q/G_cooler = 300 + 2000/200 = 310 K,
    # with T_sea's nominal 300 K from --set
    assert rows["water_T"]["predicted"] == pytest.approx(310.0, rel=NEWTON)
    assert d["model"]["set"] == {"sea.T": 300.0}
    # a name that is none of the model's says what it may have meant
    assert cli(*argv, "--set", "sea.TT=1.0", "--no-progress") == 2
    assert "did you mean sea.T" in capsys.readouterr().err


def test_resolution_keyword_of_a_named_model_is_its_builders():
    from seatwin.trust.assess import model_from_spec
    from seatwin.trust.assess_numerical import _builder_path, _check_keyword, _production_level

    text = (
        '[model]\nname = "chain"\n'
        + HEAD
        + '[verification.numerical]\nkeyword = "n"\nlevels = [5, 10, 20]\n'
        + "gci_max_pct = 1.0\nconditions = [{ x = 1.0 }]\n"
    )
    spec = parse_spec(text, source="chain.toml")
    model = model_from_spec(spec)
    spec = _builder_path(spec, model)
    # the study names the chain's own keyword; the evaluator that wraps it has it in its
    # builder_kwargs, where the registry sets the production level (chain: n = 10)
    assert spec.numerical.keyword == "builder_kwargs.n"
    _check_keyword(spec, model)
    assert _production_level(spec, model) == (10, "model kwargs")
    bad = _builder_path(parse_spec(text.replace('"n"', '"nn"'), source="c.toml"), model)
    with pytest.raises(AssessError, match="'nn' is not a keyword argument of the model's builder"):
        _check_keyword(bad, model)


def test_skeleton_of_an_evaluator_leaves_array_outputs_out():
    # the assessment compares scalar outputs: an evaluator's array outputs (per-unit values,
    # time series; studies.array_outputs) get no [outputs.X] section, only a comment. The
    # batch runner's closed-form array evaluator has four array outputs and one scalar
    from seatwin.studies.testing import make_array_evaluator

    text = study_skeleton(make_array_evaluator)
    assert "[outputs.final]" in text
    for name in ("line", "grid", "t", "step"):
        assert f"[outputs.{name}]" not in text
    assert "left out" in text and "line, grid, t, step" in text
