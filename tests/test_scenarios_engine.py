"""The dataset evaluator on the W8L50DF engine (seatwin.scenarios.evaluate): rotated samples
against direct solves, samples that do not depend on what their process solved before, and a
killed and resumed run in new processes that writes the same values as an uninterrupted one.

Each needs the engine's cold start and its anchor ladder (tens of seconds to minutes on the
2-core machine): marked slow (``pytest -m slow tests/test_scenarios_engine.py``).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest
from seatwin.models.engine_model import W8L50DF

pytestmark = pytest.mark.slow

CALIBRATED = W8L50DF / "parameters_calibrated.csv"


def _row(cyl, ev, T, load=75.0, iv=0.0):
    return pd.Series(
        {"load_pct": load, "ambient_T": T, "ev_leak_mm": ev, "iv_leak_mm": iv, "cylinder": cyl}
    )


@pytest.fixture(scope="module")
def evaluator():
    from seatwin.scenarios.evaluate import DatasetEvaluator

    return DatasetEvaluator(str(W8L50DF), str(CALIBRATED))


def test_rotated_sample_equals_direct_solve(evaluator):
    from seatwin.models.recordings import flatten_outputs

    row = _row(3, 0.1, 303.9)
    pt = evaluator.solve(row)
    assert pt.meta.get("relabelled_from") == "unit1"  # cylinder 3 is solved on cylinder 1
    anchor = evaluator.anchors.get(evaluator.anchors.key(75.0, 0.1, 0.0, 303.9))
    engine = evaluator.engine
    a = flatten_outputs(pt.outputs)
    # the engine's own rotation (the rotated cycle built, checked by a residual, evaluated),
    # of the first cylinder's point it solves from its nearest point
    rotated = engine.steady(75.0, 303.9, {"unit3.ev.leak_lift": 1e-4})
    assert rotated.meta.get("rotated_from") == "unit1"
    r = flatten_outputs(rotated.outputs)
    for k in a:
        # both are the first cylinder's chord solution (outputs within 3e-5 of full
        # convergence) from different starts, relabelled
        assert a[k] == pytest.approx(r[k], rel=6e-5), k
    # a direct solve of the leak on cylinder 3 (all cylinders solved, no rotation)
    direct = engine.steady(75.0, 303.9, {"unit3.ev.leak_lift": 1e-4}, guess=anchor)
    assert not direct.meta.get("rotated_from")
    b = flatten_outputs(direct.outputs)
    for k in a:
        # both stop at the chord tolerance (outputs within 3e-5 of full convergence) and are
        # two discrete cycles of one engine: the relabelled one's crank angles start where
        # cylinder 1's cycle is m firing intervals on (0.006 deg CA off the 3 deg grid phase
        # the direct solve pins, from the speed ripple). Fully converged, with the same
        # friction peak pressure, they differ by 2.5e-4 in every Pmax and 2.9e-5 in TC speed
        # (measured; Pmax's sensor uncertainty is 1-2 %); 3.2e-4 at the chord tolerance
        tol = 5e-4 if k.startswith("Pmax") else 1e-4
        assert a[k] == pytest.approx(b[k], rel=tol), k
    # the leak is where the labels say: cylinder 3's peak pressure is the lowest
    assert int(np.argmin(pt.outputs["Pmax_cyl"])) + 1 == 3


def test_a_sample_does_not_depend_on_what_was_solved_before(evaluator):
    from seatwin.models.recordings import flatten_outputs

    row = _row(1, 0.1, 302.6)
    first = flatten_outputs(evaluator.solve(row).outputs)
    # other points in between: another ambient level, a healthy point, another cylinder
    for other in (_row(5, 0.1, 305.8), _row(0, 0.0, 301.0), _row(2, 0.1, 303.0)):
        evaluator.solve(other)
    again = flatten_outputs(evaluator.solve(row).outputs)
    assert again == first  # bit for bit: the start is the anchor, not the last point


_RUN = """
import sys
from seatwin.scenarios import generate_dataset
from seatwin.models.engine_model import W8L50DF
generate_dataset(W8L50DF, cases=["DG3"], out=sys.argv[1], samples=6, seed=2, workers=0,
                 loads=[75.0], chunk_size=2, progress=False)
"""


def _run(out, wait=True):
    env = {
        **os.environ,
        "SEATWIN_COMPILE_MAX_OPS": os.environ.get("SEATWIN_COMPILE_MAX_OPS", "100000"),
    }
    proc = subprocess.Popen([sys.executable, "-c", _RUN, str(out)], env=env)
    if wait:
        assert proc.wait(timeout=1800) == 0
    return proc


def test_killed_and_resumed_in_new_processes_writes_the_same_values(tmp_path):
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    _run(whole)
    proc = _run(killed, wait=False)
    parts = killed / "runs" / "DG3.parquet.parts"
    deadline = time.monotonic() + 1800
    while time.monotonic() < deadline and proc.poll() is None:
        if len(list(parts.glob("chunk-*.parquet"))) >= 1:
            break
        time.sleep(0.5)
    assert proc.poll() is None, "the run ended before it could be killed"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = len(list(parts.glob("chunk-*.parquet")))
    assert 1 <= done < 3  # killed in the middle: 6 samples in chunks of 2
    _run(killed)
    a = pd.read_parquet(whole / "dataset")
    b = pd.read_parquet(killed / "dataset")
    assert len(a) == len(b) == 6 and b["id"].is_unique
    pd.testing.assert_frame_equal(a, b, check_exact=True)
