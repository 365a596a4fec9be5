"""Tests of the batch-study runner (seatwin.studies) on a real Dask cluster on loopback."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from seatwin import study_commands as study_cli
from seatwin.studies import (
    DesignError,
    ModelSpec,
    RunMismatchError,
    StudyError,
    continuation_order,
    cross_design,
    full_factorial,
    lhs_design,
    load_study,
    point_seeds,
    read_design_csv,
    run_study,
    sobol_design,
)

FACTORY = "seatwin.studies.testing:make_evaluator"
DATA_COLUMNS = ["seed", "x", "y", "load_pct", "f", "g", "noisy", "status", "message"]


def spec(**kwargs) -> ModelSpec:
    return ModelSpec(FACTORY, kwargs)


def design(n: int = 120, seed: int = 3) -> pd.DataFrame:
    d = lhs_design(n, {"x": (0.0, 2.0), "y": (-1.0, 1.0)}, seed=seed)
    return cross_design(d, {"load_pct": [50, 100]})


#: seconds to wait for a killed worker to be back (a wait, not a measured speed)
WORKER_RESTART_S = 180

REGIONS = {"fail_region": {"x": [0.0, 0.25]}, "stop_region": {"x": [1.9, 2.0], "y": [0.0, 1.0]}}


@pytest.fixture(scope="module")
def client():
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        # a chunk whose worker dies twice is given up (default: 3 times, slower to test)
        scheduler_kwargs={"dashboard_address": "127.0.0.1:0", "allowed_failures": 1},
        silence_logs=50,
    )
    client = distributed.Client(cluster)
    client.wait_for_workers(2)
    yield client
    client.close()
    cluster.close()


def assert_same(a: pd.DataFrame, b: pd.DataFrame) -> None:
    """Bit-for-bit equality of the data columns (floats compared by their bytes)."""
    assert a.index.equals(b.index)
    cols = [c for c in DATA_COLUMNS if c in a.columns]
    pd.testing.assert_frame_equal(a[cols], b[cols], check_exact=True)
    for c in ("f", "g", "noisy"):
        assert a[c].to_numpy().tobytes() == b[c].to_numpy().tobytes(), c


# ------------------------------------------------------------------------------------ designs


def test_designs():
    ranges = {"a": (1.0, 3.0), "b": (-5.0, -4.0)}
    d = lhs_design(16, ranges, seed=1)
    assert list(d.columns) == ["a", "b"] and len(d) == 16
    assert d["a"].between(1, 3).all() and d["b"].between(-5, -4).all()
    # Latin property: one point per stratum in every column
    assert sorted(np.floor((d["a"] - 1) / 2 * 16).astype(int)) == list(range(16))
    pd.testing.assert_frame_equal(d, lhs_design(16, ranges, seed=1))
    assert not d.equals(lhs_design(16, ranges, seed=2))
    s = sobol_design(8, ranges, seed=0)
    assert len(s) == 8 and s["a"].between(1, 3).all()
    f = full_factorial({"a": [1, 2], "b": [10, 20, 30]})
    assert f.to_numpy().tolist() == [[1, 10], [1, 20], [1, 30], [2, 10], [2, 20], [2, 30]]
    c = cross_design(f.iloc[:2], {"load_pct": [25, 100]})
    assert c["load_pct"].tolist() == [25, 100, 25, 100] and c["b"].tolist() == [10, 10, 20, 20]
    with pytest.raises(StudyError, match="low <= high"):
        lhs_design(4, {"a": (2, 1)})
    with pytest.raises(DesignError, match="load_pct"):
        cross_design(c, {"load_pct": [50]})


def test_seeds_and_continuation_order():
    seeds = point_seeds(7, [0, 5, 9])
    children = np.random.SeedSequence(7).spawn(10)
    expected = [children[i].generate_state(1, np.uint64)[0] for i in (0, 5, 9)]
    assert seeds.tolist() == expected
    d = design(40)
    for order in (True, False, ["load_pct", "x"]):
        pos = continuation_order(d, order)
        assert sorted(pos.tolist()) == list(range(len(d)))
    pos = continuation_order(d, ["load_pct", "x"])
    assert d["load_pct"].to_numpy()[pos].tolist() == sorted(d["load_pct"])


# ------------------------------------------------------------------- results, bit for bit


def test_dask_equals_in_process_bit_for_bit(client, tmp_path):
    d = design(120)
    s = spec(**REGIONS)
    ref, meta = run_study(s, d, out=tmp_path / "ref.parquet", workers=0, chunk_size=50)
    assert meta["executor"]["kind"] == "in-process"
    assert ref.index.tolist() == list(range(len(d)))
    assert set(ref["status"]) == {"converged", "failed", "stopped"}

    # 2 workers (shared cluster), two chunk sizes
    for cs in (16, 37):
        res, m = run_study(
            s,
            d,
            out=tmp_path / f"dask{cs}.parquet",
            scheduler=client.scheduler.address,
            chunk_size=cs,
            progress=False,
        )
        assert m["executor"] == {
            "kind": "scheduler",
            "workers": 2,
            "address": client.scheduler.address,
        }
        assert_same(res, ref)
    # 1 worker: a LocalCluster started and closed by the runner
    res1, m1 = run_study(
        s, d, out=tmp_path / "one.parquet", workers=1, chunk_size=16, progress=False
    )
    assert m1["executor"]["kind"] == "local-cluster" and m1["executor"]["workers"] == 1
    assert_same(res1, ref)
    # evaluation order inside chunks does not change what is keyed to each point
    res2, _ = run_study(
        s,
        d,
        out=tmp_path / "noorder.parquet",
        workers=0,
        chunk_size=50,
        order_for_continuation=False,
        progress=False,
    )
    assert_same(res2, ref)
    # inputs are the design's, seeds are the documented per-point seeds
    pd.testing.assert_frame_equal(ref[list(d.columns)], d.rename_axis("point"))
    assert ref["seed"].tolist() == point_seeds(0, ref.index.to_numpy()).tolist()


def test_failed_points_recorded_with_messages(client, tmp_path):
    d = design(60)
    res, meta = run_study(
        spec(**REGIONS),
        d,
        out=tmp_path / "r.parquet",
        scheduler=client.scheduler.address,
        chunk_size=20,
        progress=False,
    )
    assert len(res) == len(d)
    failed = res[res["status"] == "failed"]
    assert len(failed) == int((d["x"] <= 0.25).sum()) > 0
    assert failed["message"].str.contains("did not converge").all()
    assert failed[["f", "g", "noisy"]].isna().all().all()
    stopped = res[res["status"] == "stopped"]
    assert stopped["message"].str.startswith("stopped by safety monitor").all()
    assert (res.loc[res["status"] == "converged", "message"] == "").all()
    assert meta["counts"] == {
        "converged": int((res["status"] == "converged").sum()),
        "failed": len(failed),
        "stopped": len(stopped),
    }
    # the file itself carries the metadata
    df, meta2 = load_study(tmp_path / "r.parquet")
    assert meta2 == meta and list(df.columns) == DATA_COLUMNS
    assert meta["model"]["factory"] == FACTORY and len(meta["model"]["version_hash"]) == 16
    assert meta["settings"]["chunk_size"] == 20 and meta["seed"] == 0


def test_crashing_chunk_retried_then_recorded(client, tmp_path):
    d = design(40)
    ref, _ = run_study(spec(), d, out=tmp_path / "ref.parquet", workers=0, progress=False)
    # raises once: the retry succeeds
    once = spec(raise_once_file=str(tmp_path / "raised"))
    res, meta = run_study(
        once,
        d,
        out=tmp_path / "once.parquet",
        chunk_size=10,
        scheduler=client.scheduler.address,
        progress=False,
    )
    assert (tmp_path / "raised").exists()
    assert_same(res, ref)
    assert meta["chunks"]["failed"] == []
    # raises every time for chunks holding a point with x < 0.3: every point of them failed
    bad = spec(raise_region={"x": [0.0, 0.3]})
    res, meta = run_study(
        bad,
        d,
        out=tmp_path / "bad.parquet",
        chunk_size=10,
        retries=1,
        scheduler=client.scheduler.address,
        progress=False,
    )
    assert len(res) == len(d)
    chunk_of = res.index.to_numpy() // 10
    bad_chunks = sorted(set(chunk_of[(d["x"] <= 0.3).to_numpy()]))
    assert meta["chunks"]["failed"] == bad_chunks
    in_bad = np.isin(chunk_of, bad_chunks)
    assert (res.loc[in_bad, "status"] == "failed").all()
    assert res.loc[in_bad, "message"].str.contains("after 2 attempt").all()
    assert res.loc[in_bad, "message"].str.contains("RuntimeError: evaluator crashed").all()
    assert_same(res[~in_bad], ref[~in_bad])
    # same in process
    res_ip, _ = run_study(
        bad, d, out=tmp_path / "bad_ip.parquet", chunk_size=10, retries=1, workers=0, progress=False
    )
    assert_same(res_ip, res)


def _worker_pids(client) -> list[int]:
    return sorted(client.run(os.getpid).values())


def test_neighbouring_chunks_run_on_one_worker(client, tmp_path):
    """Each worker takes the chunks of one contiguous segment (a warm-starting model then
    solves what neighbouring points share once per segment, not once per worker); a worker
    done with its own takes the last chunks of the other's. So each worker's chunks form at
    most two runs of consecutive chunk numbers: its segment and what it took from the end of
    the other, and both workers take part."""
    d = design(200)  # 400 points, 20 chunks of 20 points, 10 ms each: ~2 s on 2 workers
    res, meta = run_study(spec(cost=0.01), d, out=tmp_path / "n.parquet", chunk_size=20,
                          scheduler=client.scheduler.address, progress=False)  # fmt: skip
    pids = meta["chunks"]["pids"]
    assert len(pids) == 20 and None not in pids
    runs = {pid: sum(1 for k, q in enumerate(pids) if q == pid and (k == 0 or pids[k - 1] != pid))
            for pid in set(pids)}  # fmt: skip
    assert len(runs) == 2, pids
    assert max(runs.values()) <= 2, pids
    ref, _ = run_study(spec(cost=0.01), d, out=tmp_path / "ref.parquet", workers=0, progress=False)
    assert_same(res, ref)


def test_worker_killed_mid_run_loses_no_points(client, tmp_path):
    d = design(100)  # 200 points, 20 chunks of 10 points, 10 ms each: ~1 s on 2 workers
    out = tmp_path / "k.parquet"
    parts = out.with_name(out.name + ".parts")
    pids = _worker_pids(client)
    killed = []

    def killer():
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            if parts.exists() and len(list(parts.glob("chunk-*.parquet"))) >= 3:
                os.kill(pids[0], signal.SIGKILL)  # a worker of our test cluster
                killed.append(pids[0])
                return
            time.sleep(0.01)

    t = threading.Thread(target=killer)
    t.start()
    try:
        res, meta = run_study(
            spec(cost=0.01),
            d,
            out=out,
            chunk_size=10,
            scheduler=client.scheduler.address,
            progress=False,
        )
    finally:
        t.join()
    # the nanny restarts the killed worker; a new worker process imports numpy, pandas and
    # pyarrow, which took over 30 s on the shared 2-core machine under load
    client.wait_for_workers(2, timeout=WORKER_RESTART_S)
    assert killed, "the run finished before a worker could be killed"
    assert pids[0] not in _worker_pids(client)
    ref, _ = run_study(spec(), d, out=tmp_path / "ref.parquet", workers=0, progress=False)
    assert_same(res, ref)
    assert meta["chunks"]["failed"] == [] and meta["counts"]["converged"] == len(d)


def test_chunk_killing_its_worker_recorded_as_failed(client, tmp_path):
    d = design(20)  # 40 points, 4 chunks; one holds the point that kills its worker
    x = d["x"].to_numpy()
    target = float(x[15])
    killer = spec(exit_region={"x": [target, target]})
    res, meta = run_study(
        killer,
        d,
        out=tmp_path / "x.parquet",
        chunk_size=10,
        scheduler=client.scheduler.address,
        progress=False,
    )
    # the nanny restarts the killed worker; a new worker process imports numpy, pandas and
    # pyarrow, which took over 30 s on the shared 2-core machine under load
    client.wait_for_workers(2, timeout=WORKER_RESTART_S)
    assert meta["chunks"]["failed"] == [1]
    lost = res.iloc[10:20]
    assert (lost["status"] == "failed").all()
    assert lost["message"].str.contains("worker process evaluating it died").all()
    ref, _ = run_study(spec(), d, out=tmp_path / "ref.parquet", workers=0, progress=False)
    keep = np.r_[0:10, 20:40]
    assert_same(res.iloc[keep], ref.iloc[keep])


def _cli(out: Path, *extra: str) -> list[str]:
    args = "--lhs 150 --vary x=0:2 --vary y=-1:1 --load 50 100 --model-arg cost=0.005"
    args += " --chunk-size 10 --seed 5 --workers 2"
    return [
        *(sys.executable, "-m", "seatwin.study_commands", "study", "--model", FACTORY),
        *args.split(),
        *("--model-arg", 'fail_region={"x": [0, 0.2]}', "--out", str(out), *extra),
    ]


def test_sigkill_whole_run_then_restart_every_point_once(tmp_path):
    """Kill the whole CLI run (driver and its local cluster) with SIGKILL, twice, then finish."""
    out = tmp_path / "s.parquet"
    parts = out.with_name(out.name + ".parts")
    rnd = random.Random()
    delays = []
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    # 1st: killed at a random moment after the first chunk has been written
    p = subprocess.Popen(_cli(out), env=env, stderr=subprocess.PIPE, stdout=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while not list(parts.glob("chunk-*.parquet")) and time.monotonic() < deadline:
        assert p.poll() is None, p.communicate()[1].decode()
        time.sleep(0.01)
    delays.append(rnd.uniform(0.0, 0.4))
    time.sleep(delays[-1])
    p.send_signal(signal.SIGKILL)
    p.communicate()
    assert not out.exists(), f"run finished before the kill (delay {delays})"
    n_first = len(list(parts.glob("chunk-*.parquet")))

    # a restart with other settings is refused, naming what differs
    d = cross_design(
        lhs_design(150, {"x": (0, 2), "y": (-1, 1)}, seed=5), {"load_pct": [50.0, 100.0]}
    )
    kwargs = {"cost": 0.005, "fail_region": {"x": [0, 0.2]}}
    with pytest.raises(RunMismatchError, match=r"seed: 5 there, 6 now.*--overwrite") as e:
        run_study(spec(**kwargs), d, out=out, chunk_size=10, seed=6, workers=0)
    assert "design" not in str(e.value) and "model" not in str(e.value)
    with pytest.raises(RunMismatchError, match="chunk_size: 10 there, 20 now"):
        run_study(spec(**kwargs), d, out=out, chunk_size=20, seed=5, workers=0)
    with pytest.raises(RunMismatchError, match="design"):
        run_study(spec(**kwargs), d.iloc[:-1], out=out, chunk_size=10, seed=5, workers=0)
    with pytest.raises(RunMismatchError, match="model kwargs"):
        run_study(spec(cost=0.005), d, out=out, chunk_size=10, seed=5, workers=0)

    # 2nd: killed at a random moment from its start (start-up, evaluation or consolidation)
    p = subprocess.Popen(_cli(out), env=env, stderr=subprocess.PIPE, stdout=subprocess.PIPE)
    delays.append(rnd.uniform(0.5, 3.0))
    try:
        p.wait(timeout=delays[-1])
    except subprocess.TimeoutExpired:
        p.send_signal(signal.SIGKILL)
    p.communicate()

    # 3rd: to the end
    r = subprocess.run(_cli(out), env=env, capture_output=True, text=True, timeout=120)
    # 4: the fail_region points did not converge; every row is in the file (below)
    assert r.returncode == 4, r.stderr
    assert not parts.exists()
    res, meta = load_study(out)
    ref, _ = run_study(
        spec(fail_region={"x": [0, 0.2]}),
        d,
        out=tmp_path / "ref.parquet",
        workers=0,
        seed=5,
        progress=False,
    )
    assert res.index.is_unique and res.index.tolist() == list(range(len(d))), delays
    assert_same(res, ref)
    assert meta["sessions"] >= 2 and n_first >= 1, delays
    assert meta["counts"]["failed"] == int((d["x"] <= 0.2).sum())
    # started again when already complete: nothing to do, same file
    r = subprocess.run(
        _cli(out, "--no-progress"), env=env, capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 4, r.stderr
    assert load_study(out)[1] == meta


def test_mismatch_on_finished_file_and_overwrite(tmp_path):
    d = design(10)
    out = tmp_path / "m.parquet"
    run_study(spec(), d, out=out, workers=0, progress=False)
    with pytest.raises(RunMismatchError, match=r"kind: 'steady' there, 'transient' now"):
        run_study(spec(), d, out=out, kind="transient", workers=0)
    res, meta = run_study(
        spec(), d, out=out, kind="transient", workers=0, overwrite=True, progress=False
    )
    assert meta["settings"]["kind"] == "transient" and len(res) == len(d)
    (tmp_path / "junk.parquet").write_text("not parquet")
    with pytest.raises(RunMismatchError, match="not a readable seatwin study"):
        run_study(spec(), d, out=tmp_path / "junk.parquet", workers=0)


# ------------------------------------------------------------------------ malformed inputs


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        ("x,load_pct\n1,50\n", r"missing required input column\(s\) \['y'\]"),
        ("x,y\n1,2\n3,\n", r"column 'y' has no value on line\(s\) \[3\]"),
        ("x,y\n1,2\n3,NaN\n", r"column 'y' has NaN/missing value\(s\) on line\(s\) \[3\]"),
        ("x,y\n1,2\n3,4,5\n", r"malformed.*line 3"),
        ("x,y\n1,2\n3,abc\n", r"column 'y' line 3: 'abc' is not a number"),
        ("x,y,x\n1,2,3\n", r"duplicate column name\(s\) \['x'\]"),
        ("x,,y\n1,2,3\n", r"column 2 of the header has no name"),
        ("x,y,z\n1,2,3\n", r"column\(s\) \['z'\] are not inputs"),
        ("x,y\n", r"no points"),
    ],
)
def test_malformed_design_csv(tmp_path, text, pattern):
    path = tmp_path / "d.csv"
    path.write_text(text)
    with pytest.raises(DesignError, match=pattern):
        run_study(spec(), read_design_csv(path), out=tmp_path / "o.parquet", workers=0)


def test_malformed_design_frame(tmp_path):
    d = design(5)
    d.loc[3, "y"] = np.nan
    with pytest.raises(
        DesignError, match=r"column 'y' has NaN/infinite value\(s\) at point\(s\) \[3\]"
    ):
        run_study(spec(), d, out=tmp_path / "o.parquet", workers=0)
    with pytest.raises(DesignError, match="point ids"):
        run_study(
            spec(),
            design(5).set_axis([f"p{i}" for i in range(10)]),
            out=tmp_path / "o.parquet",
            workers=0,
        )
    with pytest.raises(StudyError, match=r"output\(s\) \['h'\] are not outputs"):
        run_study(spec(), design(5), outputs=["h"], out=tmp_path / "o.parquet", workers=0)
    with pytest.raises(StudyError, match="cannot import module 'no_such_module'"):
        run_study("no_such_module:make", design(5), out=tmp_path / "o.parquet", workers=0)


def test_cli_in_process_and_errors(tmp_path, capsys):
    csv = tmp_path / "d.csv"
    csv.write_text("point,x,y\n10,0.5,0.1\n11,1.5,-0.2\n12,0.1,0.3\n")
    out = tmp_path / "c.parquet"
    args = [
        "study",
        "--model",
        FACTORY,
        "--design",
        str(csv),
        "--load",
        "25",
        "100",
        "--workers",
        "0",
        "--outputs",
        "f,g",
        "--out",
        str(out),
        "--kind",
        "transient",
    ]
    assert study_cli.main(args) == 0
    assert "6 points, 6 converged" in capsys.readouterr().out
    res, meta = load_study(out)
    assert list(res.columns) == ["seed", "x", "y", "load_pct", "f", "g", "status", "message"]
    assert res["load_pct"].tolist() == [25.0, 100.0] * 3 and meta["settings"]["kind"] == "transient"
    assert study_cli.main(["study", "--model", FACTORY, "--lhs", "4", "--out", str(out)]) == 2
    assert "--lhs needs at least one --vary" in capsys.readouterr().err
    assert (
        study_cli.main(
            ["study", "nonexistent-model", "--lhs", "4", "--vary", "x=0:1", "--out", str(out)]
        )
        == 2
    )
    assert "unknown model 'nonexistent-model'" in capsys.readouterr().err
    with pytest.raises(StudyError, match="NAME=LOW:HIGH"):
        study_cli._parse_vary(["x=1"])
    assert json.loads(json.dumps(meta)) == meta
