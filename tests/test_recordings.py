"""The recordings format (docs/recordings.md): round trips and every error class."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from seatwin.models.engine_model import W8L50DF
from seatwin.models.engine_recordings import ENGINE_LABELS, engine_recording_schema
from seatwin.models.recordings import (
    RecordingsError,
    flatten_outputs,
    read_recordings,
    recordings_from_frame,
    write_recordings,
)


@pytest.fixture(scope="module")
def schema():
    return engine_recording_schema(W8L50DF)


def _table(n=3) -> pd.DataFrame:
    # plausible values near the 75 % point of the reference engine (their size only matters
    # against the plausible ranges of sensors.csv)
    return pd.DataFrame(
        {
            "id": [f"p{k}" for k in range(n)],
            "load_pct": np.linspace(50.0, 100.0, n),
            "ambient_T": np.full(n, 303.15),
            "TC_RPM": np.linspace(15000.0, 21000.0, n),
            "Exh_T": np.full(n, 710.0),
            "Pmax_cyl3": np.full(n, 160.0),
            "CA_P": np.linspace(2.4, 4.3, n),
        }
    )


def _error(df, schema, *fragments):
    with pytest.raises(RecordingsError) as info:
        recordings_from_frame(df, schema, source="rec.csv")
    msg = str(info.value)
    for f in fragments:
        assert f in msg, msg
    return msg


def test_engine_schema_has_every_output_channel(schema):
    names = schema.channel_names
    # the 13 outputs of OUTPUTS, the two per-cylinder ones numbered for the 8 cylinders
    assert len(names) == 11 + 2 * 8
    assert {"Pmax_cyl1", "Pmax_cyl8", "Exh_T_cyl8", "CA_P", "speed_rpm"} <= set(names)
    assert schema.condition_names == ["load_pct", "ambient_T"]
    assert set(ENGINE_LABELS) == set(schema.labels)


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_round_trip(tmp_path, schema, suffix):
    df = _table()
    df["TC_RPM_sigma"] = [30.0, 40.0, 50.0]
    df["fault"] = ["ev_leak", None, "iv_leak"]
    df["cylinder"] = [3, None, 5]
    df["TC_RPM_true"] = df["TC_RPM"] + 1.0
    df["time"] = ["2026-12-23T10:00:00", "2026-12-23T10:05:00", "2026-12-23T10:10:00"]
    rec = recordings_from_frame(df, schema)
    path = write_recordings(rec, tmp_path / f"rec{suffix}")
    back = read_recordings(path, schema)
    assert list(back.ids) == ["p0", "p1", "p2"]
    pd.testing.assert_frame_equal(back.conditions, rec.conditions)
    pd.testing.assert_frame_equal(back.values, rec.values)
    pd.testing.assert_frame_equal(back.sigma, rec.sigma)
    assert back.channels == ["TC_RPM", "Exh_T", "Pmax_cyl3", "CA_P"]  # schema order
    assert list(back.labels["fault"].fillna("")) == ["ev_leak", "", "iv_leak"]
    assert back.labels["time"].iloc[2] == "2026-12-23T10:10:00"
    np.testing.assert_allclose(back.labels["TC_RPM_true"], df["TC_RPM"] + 1.0)


def test_declared_sigma_when_no_sigma_column(schema):
    rec = recordings_from_frame(_table(), schema)
    # sensors.csv: Exh_T_cyl has a constant 8 K; TC_RPM's follows shop_trial.csv's u_meas
    shop = pd.read_csv(W8L50DF / "shop_trial.csv")
    tc = shop[shop["parameter"] == "TC_RPM"].sort_values("load_pct")
    expected = np.interp(rec.conditions["load_pct"], tc["load_pct"], tc["u_meas"])
    np.testing.assert_allclose(rec.sigma["TC_RPM"], expected)
    assert (rec.sigma["TC_RPM"] > 0).all()
    df = _table()
    df["Exh_T_cyl2"] = 700.0
    assert (recordings_from_frame(df, schema).sigma["Exh_T_cyl2"] == 8.0).all()


def test_rows_numbered_without_id(schema):
    rec = recordings_from_frame(_table().drop(columns="id"), schema)
    assert list(rec.ids) == [0, 1, 2]


def test_scaled_residuals(schema):
    df = _table()
    df["CA_P_sigma"] = 0.05
    rec = recordings_from_frame(df, schema)
    pred = rec.values.copy()
    pred["CA_P"] -= 0.1
    r = rec.scaled_residuals(pred)
    np.testing.assert_allclose(r["CA_P"], 2.0)  # 0.1 bar over 0.05 bar
    np.testing.assert_allclose(r["TC_RPM"], 0.0)
    with pytest.raises(RecordingsError, match="lack the recorded channels"):
        rec.scaled_residuals(pred.drop(columns="Exh_T"))


def test_flatten_outputs_numbers_arrays():
    flat = flatten_outputs({"TC_RPM": 19000.0, "Pmax_cyl": [150.0, 151.0]})
    assert flat == {"TC_RPM": 19000.0, "Pmax_cyl1": 150.0, "Pmax_cyl2": 151.0}


# ------------------------------------------------------------------------------ errors
def test_unknown_column_did_you_mean(schema):
    df = _table().rename(columns={"TC_RPM": "TC_rpm"})
    _error(df, schema, "'TC_rpm'", "did you mean", "TC_RPM")


def test_sigma_without_its_channel(schema):
    df = _table()
    df["FOC_sigma"] = 1.0
    _error(df, schema, "FOC_sigma", "add the channel")


def test_missing_condition(schema):
    _error(_table().drop(columns="ambient_T"), schema, "missing condition", "ambient_T [K]")


def test_no_channel(schema):
    df = _table()[["id", "load_pct", "ambient_T"]]
    _error(df, schema, "no output channel")


def test_nan_names_column_and_row(schema):
    df = _table()
    df.loc[1, "Exh_T"] = np.nan
    _error(df, schema, "'Exh_T'", "row 2", "NaN")
    df = _table()
    df.loc[0, "load_pct"] = np.inf
    _error(df, schema, "'load_pct'", "row 1")


def test_wrong_type(schema):
    df = _table()
    df["Exh_T"] = df["Exh_T"].astype(object)
    df.loc[2, "Exh_T"] = "hot"
    _error(df, schema, "'Exh_T'", "row 3", "'hot'", "not a number")


def test_wrong_type_from_csv(tmp_path, schema):
    df = _table()
    df["CA_P"] = ["2.4", "3,5", "4.3"]  # a decimal comma
    path = tmp_path / "comma.csv"
    df.to_csv(path, index=False)
    with pytest.raises(RecordingsError, match=r"'CA_P' row 2 holds '3,5'"):
        read_recordings(path, schema)


def test_duplicate_id(schema):
    df = _table()
    df.loc[2, "id"] = "p0"
    _error(df, schema, "'id' repeats 'p0'")


def test_empty_id(schema):
    df = _table()
    df.loc[1, "id"] = None
    _error(df, schema, "'id' is empty in row 2")


def test_duplicate_time(schema):
    df = _table()
    df["time"] = [0.0, 60.0, 60.0]
    _error(df, schema, "'time' repeats", "[2, 3]")


def test_condition_out_of_range(schema):
    df = _table()
    df.loc[1, "ambient_T"] = 30.0  # degrees Celsius where kelvin is expected
    _error(df, schema, "'ambient_T' row 2", "outside its admissible range", "[250, 330] K")


def test_implausible_value_is_a_unit_mistake(schema):
    df = _table()
    df["CA_P"] = df["CA_P"] * 1e5  # Pa where bar is expected
    _error(df, schema, "'CA_P' row 1", "plausible range", "is the column in bar?")


def test_sigma_must_be_positive(schema):
    df = _table()
    df["TC_RPM_sigma"] = [10.0, 0.0, 10.0]
    _error(df, schema, "'TC_RPM_sigma' row 2", "positive")


def test_empty_files(tmp_path, schema):
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    with pytest.raises(RecordingsError, match="is empty"):
        read_recordings(empty, schema)
    header = tmp_path / "header.csv"
    header.write_text("load_pct,ambient_T,TC_RPM\n")
    with pytest.raises(RecordingsError, match="holds no rows"):
        read_recordings(header, schema)
    with pytest.raises(RecordingsError, match="holds no rows"):
        recordings_from_frame(_table().iloc[:0], schema)


def test_file_errors(tmp_path, schema):
    with pytest.raises(RecordingsError, match="does not exist"):
        read_recordings(tmp_path / "none.csv", schema)
    other = tmp_path / "rec.xlsx"
    other.write_text("x")
    with pytest.raises(RecordingsError, match="unknown format '.xlsx'"):
        read_recordings(other, schema)
    bad = tmp_path / "bad.parquet"
    bad.write_text("not parquet")
    with pytest.raises(RecordingsError, match="not valid Parquet"):
        read_recordings(bad, schema)
    with pytest.raises(RecordingsError, match="unknown format"):
        write_recordings(_table(), tmp_path / "rec.json")


def test_column_named_twice(schema):
    df = _table()
    df.insert(4, "Exh_T_x", 1.0)
    df.columns = [*df.columns[:4], "Exh_T", *df.columns[5:]]
    _error(df, schema, "columns named twice", "Exh_T")


def test_docs_example_runs(tmp_path, monkeypatch, capsys):
    import re
    from pathlib import Path

    doc = Path(__file__).resolve().parents[1] / "docs" / "recordings.md"
    code = "\n".join(re.findall(r"```python\n(.*?)```", doc.read_text(), flags=re.S))
    monkeypatch.chdir(tmp_path)  # the example writes points.csv
    exec(compile(code, str(doc), "exec"), {"__name__": "__doc_example__"})
    assert (tmp_path / "points.csv").exists()
