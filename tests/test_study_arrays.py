"""Array-valued and time-series outputs of the batch runner (seatwin.studies).

The evaluator is ``seatwin.studies.testing.ArrayEvaluator``: closed-form per-unit values
``line[k] = a k + b``, a table ``grid[i, j] = a i + b j`` and the unit-step response of a
first-order lag ``step(t) = 1 - exp(-t / tau)`` sampled at ``n_t`` times ``DT`` apart, with its
time vector ``t`` as the series' axis.
"""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from seatwin.studies import (
    EvaluatorContractError,
    ModelSpec,
    RunMismatchError,
    StudyError,
    array_outputs,
    load_study,
    run_study,
    stack_output,
)
from seatwin.studies import workers as study_workers
from seatwin.studies.testing import ArrayEvaluator

FACTORY = "seatwin.studies.testing:make_array_evaluator"
DT = ArrayEvaluator.DT
#: the values read back are the evaluator's float64 values stored as Parquet doubles and read
#: again (exact), computed here with the same formulas; 1e-12 leaves room only for a libm that
#: rounds exp differently in a worker process
TOL = 1e-12


def spec(**kwargs) -> ModelSpec:
    return ModelSpec(FACTORY, kwargs)


def design(n: int = 12) -> pd.DataFrame:
    """``n`` points: a, b on a grid, tau from 0.5 to 3 s, n_t cycling 0 .. 6 samples (0: an
    empty series, 1: the sample at t = 0 only)."""
    k = np.arange(n, dtype=float)
    return pd.DataFrame(
        {"a": 0.5 * k - 1.0, "b": 2.0 - 0.25 * k, "tau": 0.5 + k / 4, "n_t": k % 7},
        index=pd.Index(np.arange(n) * 10, name="point"),  # point ids are not row numbers
    )


def expected(row) -> dict:
    """The analytic outputs of one design row (the formulas of ArrayEvaluator's docstring)."""
    t = DT * np.arange(int(row["n_t"]))
    step = 1.0 - np.exp(-t / row["tau"])
    return {
        "line": row["a"] * np.arange(4) + row["b"],
        "grid": row["a"] * np.arange(2)[:, None] + row["b"] * np.arange(3)[None, :],
        "t": t,
        "step": step,
        "final": step[-1] if len(t) else math.nan,
    }


def assert_cells_equal(a: pd.DataFrame, b: pd.DataFrame, names) -> None:
    """The same arrays (shapes and float bytes) or the same missing values, cell by cell."""
    for name in names:
        for p in a.index:
            x, y = a.at[p, name], b.at[p, name]
            if x is None or y is None:
                assert x is None and y is None, (name, p)
            else:
                assert x.shape == y.shape and x.tobytes() == y.tobytes(), (name, p)


# ------------------------------------------------------------------------ values read back


def test_array_and_series_outputs_read_back_analytic(tmp_path):
    d = design(14)
    fail = {"a": [1.4, 1.6]}  # the point a = 1.5 (k = 5)
    stop = {"a": [2.9, 3.1]}  # the point a = 3.0 (k = 8)
    out = tmp_path / "arrays.parquet"
    res, meta = run_study(
        spec(fail_region=fail, stop_region=stop),
        d,
        out=out,
        workers=0,
        chunk_size=4,
        progress=False,
    )
    # every output of ArrayEvaluator, the four array ones declared in the metadata
    assert meta["format"] == "seatwin.study/2"
    assert meta["outputs"] == ["line", "grid", "t", "step", "final"]
    assert meta["arrays"] == {
        "line": {"shape": [4]},
        "grid": {"shape": [2, 3]},
        "t": {"shape": [None]},
        "step": {"shape": [None], "axis": "t"},
    }
    # the one point in each region (k = 5 and 8), the 12 others converged
    assert meta["counts"] == {"converged": 12, "failed": 1, "stopped": 1}
    # array outputs are list<double> columns on disk, the scalar one a double column
    schema = pq.read_schema(out)
    assert all(schema.field(c).type == pa.list_(pa.float64()) for c in meta["arrays"])
    assert schema.field("final").type == pa.float64()
    assert res["final"].dtype == np.float64

    for p, row in d.iterrows():
        st = res.at[p, "status"]
        want = expected(row)
        if st == "failed":
            # no array from the evaluator: NaN arrays of the declared shapes, no series
            assert res.at[p, "line"].shape == (4,) and np.isnan(res.at[p, "line"]).all()
            assert res.at[p, "grid"].shape == (2, 3) and np.isnan(res.at[p, "grid"]).all()
            assert res.at[p, "t"] is None and res.at[p, "step"] is None
            assert math.isnan(res.at[p, "final"])
            continue
        if st == "stopped":
            # stopped at half of its n_t = 8 % 7 = 1 samples: 0 samples kept, the fixed-shape
            # outputs NaN (no value from the evaluator)
            half = int(row["n_t"]) // 2
            assert len(res.at[p, "t"]) == half and len(res.at[p, "step"]) == half
            assert np.isnan(res.at[p, "line"]).all()
            continue
        # converged: the analytic values, shapes as declared, series as long as n_t
        for name in ("line", "grid", "t", "step"):
            got = res.at[p, name]
            assert isinstance(got, np.ndarray) and got.dtype == np.float64, name
            assert got.shape == want[name].shape, (p, name)
            np.testing.assert_allclose(got, want[name], rtol=0, atol=TOL, err_msg=f"{p} {name}")
        assert len(res.at[p, "t"]) == row["n_t"]
        if row["n_t"]:
            assert res.at[p, "final"] == pytest.approx(want["final"], abs=TOL)
        else:
            assert res.at[p, "t"].shape == (0,)  # an empty series is a value, not None
            assert math.isnan(res.at[p, "final"])

    # stacked: one (points, 4) array in design order; NaN rows at the two points that did
    # not give a line (k = 5 failed, k = 8 stopped)
    lines = stack_output(res, "line", meta)
    assert lines.shape == (14, 4)
    ok = (res["status"] == "converged").to_numpy()
    want_lines = d["a"].to_numpy()[:, None] * np.arange(4) + d["b"].to_numpy()[:, None]
    np.testing.assert_allclose(lines[ok], want_lines[ok], rtol=0, atol=TOL)
    assert np.isnan(lines[~ok]).all() and (~ok).sum() == 2
    # (points, 2, 3) for the table; no rows: the declared shape with 0 points
    assert stack_output(res, "grid", meta).shape == (14, 2, 3)
    assert stack_output(res.iloc[:0], "grid", meta).shape == (0, 2, 3)
    with pytest.raises(StudyError, match=r"'t' has shape \(n,\), a length that varies"):
        stack_output(res, "t", meta)
    with pytest.raises(StudyError, match="'final' of the study is not an array output"):
        stack_output(res, "final", meta)
    with pytest.raises(StudyError, match="arrays of different shapes"):
        stack_output(res[res["status"] == "converged"], "t")  # n_t varies: 0 .. 6

    # read again: the same cells and metadata; a second run of the finished study is a no-op
    again, meta2 = load_study(out)
    assert meta2 == meta
    assert_cells_equal(again, res, meta["arrays"])
    done, meta3 = run_study(
        spec(fail_region=fail, stop_region=stop),
        d,
        out=out,
        workers=0,
        chunk_size=4,
        progress=False,
    )
    assert meta3 == meta


def test_scalar_studies_keep_the_first_format(tmp_path):
    out = tmp_path / "s.parquet"
    d = pd.DataFrame({"x": [0.1, 0.2, 0.3], "y": [1.0, 0.5, -0.5]})
    res, meta = run_study(
        "seatwin.studies.testing:make_evaluator", d, out=out, workers=0, progress=False
    )
    # no array output: format 1, no "arrays" entry, float64 output columns as before
    assert meta["format"] == "seatwin.study/1" and "arrays" not in meta
    assert all(pq.read_schema(out).field(c).type == pa.float64() for c in ("f", "g", "noisy"))
    # f = sin(x) + y^2 (load_pct defaults to 100 %), the testing model's formula
    np.testing.assert_allclose(res["f"], np.sin(d["x"]) + d["y"] ** 2, rtol=0, atol=1e-15)
    # a file of a format this code does not know is refused, naming the format
    table = pq.read_table(out)
    md = dict(table.schema.metadata)
    md[b"seatwin.study"] = json.dumps({**meta, "format": "seatwin.study/9"}).encode()
    pq.write_table(table.replace_schema_metadata(md), tmp_path / "new.parquet")
    with pytest.raises(StudyError, match=r"format 'seatwin.study/9'"):
        load_study(tmp_path / "new.parquet")


# ------------------------------------------------------------------------ contract


def _check(frame: pd.DataFrame, outputs):
    ev = ArrayEvaluator()
    return study_workers._check_result(
        frame, frame.index, outputs, "test", array_outputs(ev, outputs)
    )


def _frame(points, **cols) -> pd.DataFrame:
    data = {}
    for c, vals in cols.items():
        cells = np.empty(len(points), dtype=object)
        for i, v in enumerate(vals):
            cells[i] = v
        data[c] = cells
    return pd.DataFrame({**data, "status": ["converged"] * len(points)}, index=points)


def test_contract_violations_name_output_point_and_shapes(tmp_path):
    ok4 = np.arange(4.0)
    # a line of 3 values at point 8, the second row of the chunk
    with pytest.raises(
        EvaluatorContractError,
        match=r"output 'line' at point 8 \(row 1 of the chunk\): shape \(3,\), expected \(4,\)",
    ):
        _check(_frame([7, 8], line=[ok4, ok4[:3]]), ["line"])
    # a 2-D table given flat
    with pytest.raises(EvaluatorContractError, match=r"'grid' at point 7 .*shape \(6,\).*\(2, 3\)"):
        _check(_frame([7], grid=[np.zeros(6)]), ["grid"])
    # a series must be one-dimensional (any length)
    with pytest.raises(EvaluatorContractError, match=r"'t' .*shape \(2, 2\), expected \(n,\)"):
        _check(_frame([7], t=[np.zeros((2, 2))]), ["t"])
    # a converged point without an array
    with pytest.raises(EvaluatorContractError, match=r"'line' at point 7 .*no value \(None\)"):
        _check(_frame([7], line=[None]), ["line"])
    # text, infinite values
    with pytest.raises(EvaluatorContractError, match="'line' .*not an array of numbers"):
        _check(_frame([7], line=[["a", "b", "c", "d"]]), ["line"])
    with pytest.raises(EvaluatorContractError, match="'line' at point 7 .*infinite"):
        _check(_frame([7], line=[[0.0, math.inf, 1.0, 2.0]]), ["line"])
    # a series and its axis of different lengths (3 samples, 4 times)
    with pytest.raises(
        EvaluatorContractError, match=r"'step' at point 7 .*has 3 samples, its axis 't' 4"
    ):
        _check(_frame([7], step=[np.zeros(3)], t=[np.zeros(4)]), ["step", "t"])
    # lists are arrays too; NaN is a value; cells come back flat (row-major)
    cols = _check(_frame([7], grid=[[[0, 1, 2], [3, math.nan, 5]]]), ["grid"])
    assert cols["grid"][0].tolist()[:3] == [0.0, 1.0, 2.0] and math.isnan(cols["grid"][0][4])

    # in a run: the chunk is retried, then every point of it recorded as failed with the
    # message (the point a = 0.5 is k = 3, in the first chunk of 4: points 0, 10, 20, 30)
    res, meta = run_study(
        spec(bad_shape_region={"a": [0.4, 0.6]}),
        design(8),
        out=tmp_path / "bad.parquet",
        workers=0,
        chunk_size=4,
        retries=0,
        order_for_continuation=False,  # rows in design order: point 30 is row 3
        progress=False,
    )
    bad = res[res["status"] == "failed"]
    assert bad.index.tolist() == [0, 10, 20, 30] and meta["chunks"]["failed"] == [0]
    assert (
        bad["message"]
        .str.contains(
            r"EvaluatorContractError: .*output 'line' at point 30 \(row 3 of the chunk\): shape "
            r"\(3,\), expected \(4,\)"
        )
        .all()
    )
    # the failed chunk's points carry NaN arrays of the declared shapes, no series
    assert all(np.isnan(v).all() and v.shape == (4,) for v in bad["line"])
    assert all(v is None for v in bad["step"])
    # the other chunk converged with the analytic line (a = 1, b = 1 at k = 4, point 40)
    np.testing.assert_allclose(res.at[40, "line"], [1.0, 2.0, 3.0, 4.0], rtol=0, atol=TOL)


def test_declarations_are_checked(tmp_path):
    def ev(**kw):
        return SimpleNamespace(output_names=["y", "t", "s"], **kw)

    # a well-formed declaration: an int is a 1-D shape, None a length that varies
    got = array_outputs(ev(output_shapes={"y": 3, "t": (None,), "s": [None, 2]}))
    assert got["y"].shape == (3,) and got["s"].shape == (None, 2) and not got["t"].fixed
    for kw, pattern in [
        ({"output_shapes": {"z": (2,)}}, r"output_shapes names \['z'\]"),
        ({"output_shapes": {"y": ()}}, r"output_shapes\['y'\] = \(\)"),
        ({"output_shapes": {"y": (2, None)}}, r"None as the first dimension"),
        ({"output_shapes": {"y": (0,)}}, r"positive integers"),
        ({"output_shapes": ["y"]}, "must be a mapping"),
        ({"output_shapes": {"y": (2,)}, "output_axes": {"y": "t"}}, "output_axes.*'t'"),
        (
            {"output_shapes": {"y": (None,), "t": (3,)}, "output_axes": {"y": "t"}},
            "first dimensions must be the same",
        ),
        (
            {"output_shapes": {"y": (None,), "t": (None, 2)}, "output_axes": {"y": "t"}},
            "one-dimensional",
        ),
    ]:
        with pytest.raises(EvaluatorContractError, match=pattern):
            array_outputs(ev(**kw))

    # a series without its axis is refused before any point is evaluated
    with pytest.raises(StudyError, match="output 'step' is sampled over 't': ask for 't' too"):
        run_study(spec(), design(3), outputs=["step"], out=tmp_path / "o.parquet", workers=0)
    assert not (tmp_path / "o.parquet.parts").exists()


# ------------------------------------------------------------------------ resumption


def test_interrupted_array_study_resumes_keeping_rows(tmp_path, monkeypatch):
    d = design(12)
    kwargs = {"fail_region": {"a": [1.4, 1.6]}}
    ref, _ = run_study(
        spec(**kwargs), d, out=tmp_path / "ref.parquet", workers=0, chunk_size=3, progress=False
    )

    out = tmp_path / "killed.parquet"
    calls = {"n": 0}
    original = ArrayEvaluator.evaluate_chunk

    def dies_at_third_chunk(self, *args):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt  # as a kill: nothing after it runs
        return original(self, *args)

    monkeypatch.setattr(ArrayEvaluator, "evaluate_chunk", dies_at_third_chunk)
    with pytest.raises(KeyboardInterrupt):
        run_study(spec(**kwargs), d, out=out, workers=0, chunk_size=3, progress=False)
    parts = sorted(out.with_name(out.name + ".parts").glob("chunk-*.parquet"))
    # two of the four chunks of 3 points were written before the interruption, with their
    # array columns
    assert [p.name for p in parts] == ["chunk-000000.parquet", "chunk-000001.parquet"]
    assert pq.read_schema(parts[0]).field("step").type == pa.list_(pa.float64())
    # another declaration of the outputs would not resume this run
    with pytest.raises(RunMismatchError, match="outputs"):
        run_study(spec(**kwargs), d, outputs=["line"], out=out, workers=0, chunk_size=3)

    monkeypatch.setattr(ArrayEvaluator, "evaluate_chunk", original)
    res, meta = run_study(spec(**kwargs), d, out=out, workers=0, chunk_size=3, progress=False)
    # the second session evaluated only the 2 chunks left; every point once, in design order
    assert meta["sessions"] == 2 and meta["chunks"]["evaluated_last_session"] == 2
    assert res.index.tolist() == d.index.tolist()
    # the rows kept from the first session and the new ones: those of an uninterrupted run
    assert_cells_equal(res, ref, ["line", "grid", "t", "step"])
    assert res["status"].tolist() == ref["status"].tolist()
    # and the analytic values (point 50 is the failed a = 1.5: NaN line)
    for p, row in d.iterrows():
        if p == 50:
            assert np.isnan(res.at[p, "line"]).all() and res.at[p, "step"] is None
            continue
        want = expected(row)
        np.testing.assert_allclose(res.at[p, "step"], want["step"], rtol=0, atol=TOL)
        np.testing.assert_allclose(res.at[p, "line"], want["line"], rtol=0, atol=TOL)


def test_local_cluster_gives_the_in_process_arrays(tmp_path):
    pytest.importorskip("distributed")
    d = design(10)
    a, _ = run_study(spec(), d, out=tmp_path / "a.parquet", workers=0, chunk_size=3, progress=False)
    # 2 worker processes: the cells travel pickled from the workers, the same bytes arrive
    b, meta = run_study(
        spec(), d, out=tmp_path / "b.parquet", workers=2, chunk_size=3, progress=False
    )
    assert meta["executor"]["kind"] == "local-cluster"
    assert_cells_equal(a, b, ["line", "grid", "t", "step"])


# ------------------------------------------------------------------------ the engine


def test_engine_study_gives_per_cylinder_arrays(tmp_path):
    from seatwin.models.engine_study import engine_spec

    spec_ = engine_spec()
    n = 8  # the W8L50DF has eight cylinders
    flat = [f"{o}{k}" for o in ("Pmax_cyl", "Exh_T_cyl") for k in range(1, n + 1)]
    res, meta = run_study(
        spec_,
        pd.DataFrame({"load_pct": [75.0]}),
        outputs=["Pmax_cyl", "Exh_T_cyl", *flat],
        out=tmp_path / "engine.parquet",
        workers=0,
        progress=False,
    )
    assert res.at[0, "status"] == "converged", res.at[0, "message"]
    assert meta["arrays"] == {"Pmax_cyl": {"shape": [n]}, "Exh_T_cyl": {"shape": [n]}}
    for o in ("Pmax_cyl", "Exh_T_cyl"):
        cells = stack_output(res, o, meta)
        assert cells.shape == (1, n)
        # the same solved point in two layouts: the array is the flattened columns, exactly
        cols = res[[f"{o}{k}" for k in range(1, n + 1)]].to_numpy()
        assert cells.tobytes() == cols.tobytes(), o
    # a study that names no outputs computes the scalar columns only (its outputs as before)
    ev = study_workers.get_evaluator(spec_)
    assert "Pmax_cyl" not in ev.default_outputs and "Pmax_cyl1" in ev.default_outputs
    assert ev.output_names == [*ev.default_outputs, "Pmax_cyl", "Exh_T_cyl"]
