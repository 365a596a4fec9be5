"""Bad inputs end at the command line's error boundary: each case is a command a user
could type, and each must exit with its documented status (docs/cli.md: 2 bad input, 3 did
not converge, 4 partly failed study), print no traceback, and name the culprit (the
parameter, column, value, file or model) in its message.

Each case runs ``seatwin.cli.main`` in this process (the boundary is the same code the
``seatwin`` script runs; one case runs the real command in a subprocess). Cases that need the
engine stop at an input check before any solve; other command modules add their cases below
their section, one ``Case`` each.
"""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
from seatwin.cli import main

FACTORY = "seatwin.studies.testing:make_evaluator"  # analytic model: inputs x, y, load_pct
ROOT = Path(__file__).resolve().parents[1]
# the reference parameter file without its charge-air cooler conductance row
_W8L_WITHOUT_UA = "".join(
    ln
    for ln in (ROOT / "models" / "w8l50df" / "parameters.csv").read_text().splitlines(True)
    if not ln.startswith("cac.UA_nominal,")
)


@dataclass
class Case:
    """``argv`` (``{tmp}`` is the test's folder) must exit ``status`` naming ``culprit``."""

    id: str
    argv: list[str]
    status: int
    culprit: str
    files: dict[str, str] | None = None  # file name (in {tmp}) -> text, written first


def _study(design: str, *extra: str) -> list[str]:
    return [
        "study",
        "--model",
        FACTORY,
        "--design",
        design,
        "--workers",
        "0",
        "--no-progress",
        *extra,
    ]


CASES = [
    # ---------------------------------------------------------------- models and parameters
    Case("unknown model", ["steady", "two_mases"], 2, "two_mases"),
    Case("unknown model, parameters", ["parameters", "nosuch"], 2, "nosuch"),
    Case("unknown model, describe", ["describe", "nosuch"], 2, "nosuch"),
    Case("unknown parameter", ["steady", "two_masses", "--set", "mass1.CC=1"], 2, "mass1.CC"),
    # a heat capacity is positive (HeatCapacitor: C in (0, inf))
    Case("parameter out of bounds", ["steady", "two_masses", "--set", "mass1.C=-1"], 2, "mass1.C"),
    Case("parameter not a number", ["steady", "two_masses", "--set", "mass1.C=big"], 2, "big"),
    # zero is outside the open range too (it reached the solver before ranges were declared)
    Case("zero heat capacity", ["steady", "two_masses", "--set", "mass1.C=0"], 2, "(0, inf)"),
    Case(
        "parameter file without a row",
        ["steady", "w8l50df", "--params", "{tmp}/p.csv"],
        2,
        "cac.UA_nominal",
        {"p.csv": _W8L_WITHOUT_UA},
    ),
    Case("ambient at 0 K", ["steady", "w8l50df", "--ambient-temperature", "0"], 2, "amb.T"),
    # the generator load is admissible from 0 to the 10 % overload of ISO 3046-1: 500 % and a
    # negative load ended as solver failures before (NaN cylinder temperatures, IDAS errors)
    Case("load far above rated", ["steady", "w8l50df", "--load", "500"], 2, "[0, 110] %"),
    Case("negative load", ["steady", "w8l50df", "--load", "-20"], 2, "load -20"),
    Case("--set without =", ["steady", "two_masses", "--set", "mass1.C"], 2, "mass1.C"),
    # engine outputs: a name the engine does not report, a reduction of a missing variable (the
    # engine is assembled, then the names are checked before any solve)
    Case("engine: unknown output", ["steady", "w8l50df", "--outputs", "TC_RPMM"], 2, "TC_RPM?"),
    Case(
        "engine: output of a missing variable",
        ["steady", "w8l50df", "--outputs", "Exh_P=mean(exhh.p)"],
        2,
        "exhh.p",
    ),
    Case(
        "--load-step on a system",
        ["simulate", "two_masses", "--load-step", "50:60@1"],
        2,
        "--load-step",
    ),
    # ---------------------------------------------------------------- engine commands
    Case("malformed load step", ["simulate", "w8l50df", "--load-step", "50-75"], 2, "50-75"),
    Case(
        "load steps that do not join",
        ["simulate", "w8l50df", "--load-step", "50:75@2", "60:80@5"],
        2,
        "60:80@5",
    ),
    Case("calibrate an unknown engine", ["calibrate", "w9", "--out", "{tmp}/c.csv"], 2, "'w9'"),
    Case(
        "calibrate: missing parameter file",
        ["calibrate", "w8l50df", "--params", "{tmp}/none.csv", "--out", "{tmp}/c.csv"],
        2,
        "none.csv",
    ),
    Case(
        "calibrate: parameter file that is not one",
        ["calibrate", "w8l50df", "--params", "{tmp}/bad.csv", "--out", "{tmp}/c.csv"],
        2,
        "bad.csv",
        {"bad.csv": "this is not,a parameter file\n1,2\n"},
    ),
    Case(
        "calibrate: loads without shop-trial values",
        ["calibrate", "w8l50df", "--loads", "33", "--out", "{tmp}/c.csv"],
        2,
        "targets",
    ),
    Case("validate an unknown engine", ["validate", "two_masses"], 2, "'two_masses'"),
    # ---------------------------------------------------------------- study designs
    Case(
        "design: text in a numeric column",
        _study("{tmp}/d.csv", "--out", "{tmp}/s.parquet"),
        2,
        "'warm'",
        {"d.csv": "x,y\nwarm,0.1\nwarm,0.2\n"},
    ),
    Case(
        "design: value outside the admissible range",
        _study("{tmp}/d.csv", "--out", "{tmp}/s.parquet"),
        2,
        "load_pct",
        {"d.csv": "x,y,load_pct\n0.5,0.1,75\n0.5,0.2,500\n"},
    ),
    Case(
        "design: unknown column",
        _study("{tmp}/d.csv", "--out", "{tmp}/s.parquet"),
        2,
        "'z'",
        {"d.csv": "x,y,z\n0.5,0.1,1\n"},
    ),
    Case(
        "design: missing required column",
        _study("{tmp}/d.csv", "--out", "{tmp}/s.parquet"),
        2,
        "'y'",
        {"d.csv": "x\n0.5\n"},
    ),
    Case(
        "design: empty cell",
        _study("{tmp}/d.csv", "--out", "{tmp}/s.parquet"),
        2,
        "line(s) [3]",
        {"d.csv": "x,y\n0.5,0.1\n0.7,\n"},
    ),
    Case(
        "design: file missing", _study("{tmp}/nope.csv", "--out", "{tmp}/s.parquet"), 2, "nope.csv"
    ),
    Case(
        "design: empty file",
        _study("{tmp}/d.csv", "--out", "{tmp}/s.parquet"),
        2,
        "d.csv",
        {"d.csv": ""},
    ),
    Case(
        "study: --out under a file",
        _study("{tmp}/d.csv", "--out", "{tmp}/d.csv/s.parquet"),
        2,
        "d.csv",
        {"d.csv": "x,y\n0.5,0.1\n"},
    ),
    Case(
        "study: malformed --vary",
        ["study", "--model", FACTORY, "--lhs", "4", "--vary", "x=1", "--out", "{tmp}/s.parquet"],
        2,
        "x=1",
    ),
    # a factory typed as MODEL is refused before anything is imported (code runs
    # only behind the explicit --model option)
    Case(
        "study: factory as MODEL",
        ["study", "os:system", "--lhs", "4", "--vary", "x=0:1", "--out", "{tmp}/s.parquet"],
        2,
        "--model os:system",
    ),
    Case(
        "study: no model",
        ["study", "--lhs", "4", "--vary", "x=0:1", "--out", "{tmp}/s.parquet"],
        2,
        "MODEL",
    ),
    Case(
        "study: unknown model",
        ["study", "nosuch", "--lhs", "4", "--vary", "x=0:1", "--out", "{tmp}/s.parquet"],
        2,
        "nosuch",
    ),
    # points inside the toy's fail_region (x <= 0.2) fail, the other converge: exit 4 with
    # the count and the first reasons
    Case(
        "study: some points failed",
        [
            *_study("{tmp}/d.csv", "--out", "{tmp}/s.parquet"),
            "--model-arg",
            'fail_region={"x": [0, 0.2]}',
        ],
        4,
        "2 of 3 points",
        {"d.csv": "x,y\n0.1,0.1\n0.15,0.2\n1.0,0.3\n"},
    ),
    Case(
        "study: unknown output",
        [*_study("{tmp}/d.csv", "--out", "{tmp}/s.parquet"), "--outputs", "nosuch"],
        2,
        "'nosuch'",
        {"d.csv": "x,y\n0.5,0.1\n"},
    ),
    Case(
        "study: unknown kind",
        [*_study("{tmp}/d.csv", "--out", "{tmp}/s.parquet"), "--kind", "bogus"],
        2,
        "'bogus'",
        {"d.csv": "x,y\n0.5,0.1\n"},
    ),
    Case(
        "study: --vary with --design",
        [*_study("{tmp}/d.csv", "--out", "{tmp}/s.parquet"), "--vary", "x=0:1"],
        2,
        "--vary",
        {"d.csv": "x,y\n0.5,0.1\n"},
    ),
    Case(
        "design: duplicate column",
        _study("{tmp}/d.csv", "--out", "{tmp}/s.parquet"),
        2,
        "['x']",
        {"d.csv": "x,x\n0.5,0.1\n"},
    ),
    Case(
        "design: NaN",
        _study("{tmp}/d.csv", "--out", "{tmp}/s.parquet"),
        2,
        "'y'",
        {"d.csv": "x,y\n0.5,nan\n"},
    ),
    Case(
        "design: duplicate point ids",
        _study("{tmp}/d.csv", "--out", "{tmp}/s.parquet"),
        2,
        "'point'",
        {"d.csv": "point,x,y\n1,0.5,0.1\n1,0.6,0.2\n"},
    ),
    Case(
        "study: negative workers",
        [
            "study",
            "--model",
            FACTORY,
            "--design",
            "{tmp}/d.csv",
            "--workers",
            "-1",
            "--out",
            "{tmp}/s.parquet",
        ],
        2,
        "-1",
        {"d.csv": "x,y\n0.5,0.1\n"},
    ),
    Case(
        "study: chunk size 0",
        [*_study("{tmp}/d.csv", "--out", "{tmp}/s.parquet"), "--chunk-size", "0"],
        2,
        "chunk_size",
        {"d.csv": "x,y\n0.5,0.1\n"},
    ),
    Case(
        "study: unknown model argument",
        [*_study("{tmp}/d.csv", "--out", "{tmp}/s.parquet"), "--model-arg", "nosuch=1"],
        2,
        "nosuch",
        {"d.csv": "x,y\n0.5,0.1\n"},
    ),
    Case(
        "simulate: duration not a number", ["simulate", "two_masses", "--duration", "abc"], 2, "abc"
    ),
    Case(
        "calibrate: --out is the base file",
        ["calibrate", "w8l50df", "--out", str(ROOT / "models" / "w8l50df" / "parameters.csv")],
        2,
        "base parameter file",
    ),
    # two study designs on the engine: refused when the design is read, before any
    # solve (the evaluator is built once for both: about 9 s of CPU)
    Case(
        "engine design: text in the load column",
        ["study", "w8l50df", "--design", "{tmp}/d.csv", "--workers", "0", "--out", "{tmp}/s.pq"],
        2,
        "'warm'",
        {"d.csv": "load_pct,unit3.ev.leak_lift\nwarm,0\nwarm,0.0001\n"},
    ),
    Case(
        "engine design: leak lift out of range",
        ["study", "w8l50df", "--design", "{tmp}/d.csv", "--workers", "0", "--out", "{tmp}/s.pq"],
        2,
        "'unit3.ev.leak_lift': -0.001",
        {"d.csv": "load_pct,unit3.ev.leak_lift\n75,-0.001\n75,0.0001\n"},
    ),
    # the engine's system is assembled before its parameter file is read (about 9 s of CPU)
    Case(
        "validate: missing parameter file",
        ["validate", "w8l50df", "--params", "{tmp}/no.csv"],
        2,
        "no.csv",
    ),
    # ---------------------------------------------------------------- discover
    # a builder typed as MODEL is refused before anything is imported (user code runs only
    # behind the explicit --model option)
    Case(
        "discover: builder as MODEL",
        ["discover", "os:system", "--recordings", "{tmp}/r.csv", "--out", "{tmp}/o"],
        2,
        "--model os:system",
    ),
    Case(
        "discover: unknown model",
        ["discover", "air_lin", "--recordings", "{tmp}/r.csv", "--out", "{tmp}/o"],
        2,
        "air_lin",
    ),
    Case(
        "discover: --model without --setup",
        ["discover", "--model", "mypkg.mine:build", "--recordings", "{tmp}/r.csv", "--out", "o"],
        2,
        "--setup",
    ),
    Case(
        "discover: MODEL and --model",
        ["discover", "air_line", "--model", "a.b:c", "--recordings", "r.csv", "--out", "o"],
        2,
        "not both",
    ),
    Case(
        "discover: recordings file missing",
        ["discover", "air_line", "--recordings", "{tmp}/none.csv", "--out", "{tmp}/o"],
        2,
        "none.csv",
    ),
    Case(
        "discover: empty recordings file",
        ["discover", "air_line", "--recordings", "{tmp}/r.csv", "--out", "{tmp}/o"],
        2,
        "r.csv",
        {"r.csv": ""},
    ),
    # ---------------------------------------------------------------- trust
    Case("trust: unknown model", ["trust", "nosuch", "--workers", "0"], 2, "nosuch"),
    Case(
        "trust: missing study file",
        ["trust", "cooling_circuit", "--study", "{tmp}/none.toml", "--workers", "0"],
        2,
        "none.toml",
    ),
    Case("trust: negative workers", ["trust", "cooling_circuit", "--workers", "-1"], 2, "-1"),
    Case(
        "trust: missing reference file",
        ["trust", "cooling_circuit", "--reference", "{tmp}/none.csv", "--workers", "0"],
        2,
        "none.csv",
    ),
    Case(
        "trust-compare: not an assessment",
        ["trust-compare", "{tmp}/a.json", "{tmp}/a.json"],
        2,
        "a.json",
        {"a.json": "x,y\n"},
    ),
    Case(
        "trust-compare: missing file",
        ["trust-compare", "{tmp}/a.json", "{tmp}/b.json"],
        2,
        "a.json",
    ),
]


def _run(case: Case, tmp_path: Path, capsys) -> tuple[int, str, str]:
    for name, text in (case.files or {}).items():
        (tmp_path / name).write_text(text)
    argv = [a.replace("{tmp}", str(tmp_path)) for a in case.argv]
    status = main(argv)
    out, err = capsys.readouterr()
    return status, out, err


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input_exits_with_a_message_naming_the_culprit(case, tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("SEATWIN_DEBUG", raising=False)
    monkeypatch.chdir(tmp_path)  # default output folders stay in the test's folder
    status, _, err = _run(case, tmp_path, capsys)
    assert status == case.status, err
    assert "Traceback" not in err, err
    assert case.culprit in err, err
    # a few lines a user reads, not a dump
    assert 1 <= len(err.strip().splitlines()) <= 8, err


def test_bad_input_debug_shows_the_traceback(tmp_path, capsys, monkeypatch):
    case = Case("x", ["steady", "two_masses", "--set", "mass1.C=-1"], 2, "mass1.C")
    monkeypatch.delenv("SEATWIN_DEBUG", raising=False)
    status, _, err = _run(Case(case.id, [*case.argv, "--debug"], 2, ""), tmp_path, capsys)
    assert status == 2 and "Traceback" in err and "ParameterError" in err
    monkeypatch.setenv("SEATWIN_DEBUG", "1")
    status, _, err = _run(case, tmp_path, capsys)
    assert status == 2 and "Traceback" in err


def test_the_seatwin_command_exits_with_the_status(tmp_path):
    # the real process: exit status 2, one line on stderr, no traceback
    env = {k: v for k, v in os.environ.items() if k != "SEATWIN_DEBUG"}
    r = subprocess.run(
        [sys.executable, "-m", "seatwin", "steady", "nosuch"],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=120,
    )
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and "unknown model 'nosuch'" in r.stderr


def test_a_partly_failed_study_keeps_every_converged_row(tmp_path, capsys):
    from seatwin.studies import load_study

    case = next(c for c in CASES if c.id == "study: some points failed")
    status, _, _ = _run(case, tmp_path, capsys)
    assert status == 4
    res, _ = load_study(tmp_path / "s.parquet")
    # 3 rows: 2 failed (x in the fail region), 1 converged with its outputs
    assert res["status"].tolist() == ["failed", "failed", "converged"]
    assert res.loc[res.status == "converged", "f"].notna().all()


def test_a_builder_typed_as_model_is_never_imported(tmp_path, capsys, monkeypatch):
    """``seatwin discover pkg.mod:fn`` must refuse before importing ``pkg`` (importing runs the
    package's code): a package on the path that leaves a marker file when imported is named as
    MODEL, and the marker must not appear."""
    pkg = tmp_path / "evilpkg"
    pkg.mkdir()
    marker = tmp_path / "imported"
    (pkg / "__init__.py").write_text(f"open({str(marker)!r}, 'w').close()\n")
    (pkg / "mod.py").write_text("def build():\n    raise SystemExit('ran')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delenv("SEATWIN_DEBUG", raising=False)
    argv = ["discover", "evilpkg.mod:build", "--recordings", "r.csv", "--out", str(tmp_path / "o")]
    assert main(argv) == 2  # 2: bad input (docs/cli.md)
    assert "--model evilpkg.mod:build" in capsys.readouterr().err
    assert not marker.exists()
    assert "evilpkg" not in sys.modules
