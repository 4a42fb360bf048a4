"""Table contracts: valid frames pass, broken ones fail naming the column; I/O is atomic."""

import json

import numpy as np
import pandas as pd
import pytest

from clogkit import tables
from clogkit.errors import InputError, TableError


def _trials_row(**overrides):
    row = {
        "trial": "t0",
        "source": "video.avi",
        "kind": "experiment",
        "material": "emulsion",
        "outcome": "clogged",
        "n_initial": 800,
        "n_remaining": 112,
        "clogged": True,
        "arch_size": 2,
        "t_end": 12.5,
        "d": 20.0,
        "d_std": 0.6,
        "w": 27.0,
        "w_over_d": 1.35,
        "hopper_angle_deg": 34.0,
        "length_unit": "px",
    }
    row.update(overrides)
    return row


def valid_frames():
    return {
        "detections": pd.DataFrame(
            {"frame": [0, 0, 1], "x": [1.0, 2.5, 3.0], "y": [4.0, 5.0, 6.0], "r": [3.0, 3.1, 2.9]}
        ),
        "tracks": pd.DataFrame(
            {
                "frame": [0, 1],
                "x": [1.0, 1.5],
                "y": [2.0, 2.5],
                "r": [3.0, 3.0],
                "particle": [7, 7],
                "vx": [np.nan, 0.5],
                "vy": [np.nan, 0.5],
            }
        ),
        "trials": pd.DataFrame(
            [
                _trials_row(),
                _trials_row(trial="t1", outcome="unfinished", clogged=None, arch_size=None),
            ]
        ),
        "pclog": pd.DataFrame(
            {
                "w_over_d": [1.0, 1.5],
                "n_trials": [50, 50],
                "n_clogged": [45, 10],
                "p_clog": [0.9, 0.2],
                "p_lo": [0.79, 0.11],
                "p_hi": [0.96, 0.33],
            }
        ),
        "fits": pd.DataFrame(
            {
                "a": [1.37],
                "a_lo": [1.3],
                "a_hi": [1.44],
                "b": [0.12],
                "b_lo": [0.08],
                "b_hi": [0.18],
                "method": ["ls"],
            }
        ),
        "trajectory": pd.DataFrame(
            {
                "t": [0.0],
                "particle": [0],
                "x": [0.0],
                "y": [5.0],
                "vx": [0.0],
                "vy": [-1.0],
                "r": [1.0],
            }
        ),
    }


@pytest.mark.parametrize("kind", list(tables.CONTRACTS))
def test_valid_frame_passes(kind):
    df = valid_frames()[kind]
    assert tables.validate(df, kind) is df


@pytest.mark.parametrize("kind", list(tables.CONTRACTS))
def test_every_missing_column_is_named(kind):
    df = valid_frames()[kind]
    for column in tables.columns(kind):
        with pytest.raises(TableError, match=rf"missing column.*\b{column}\b"):
            tables.validate(df.drop(columns=column), kind)


def test_mistyped_column_is_named():
    df = valid_frames()["detections"].assign(x=["a", "b", "c"])
    with pytest.raises(TableError, match=r"x should be float"):
        tables.validate(df, "detections")


def test_non_integer_frame_is_rejected_but_whole_floats_pass():
    df = valid_frames()["detections"]
    tables.validate(df.assign(frame=df["frame"].astype(float)), "detections")
    with pytest.raises(TableError, match=r"frame should be int"):
        tables.validate(df.assign(frame=[0.0, 0.5, 1.0]), "detections")


def test_missing_values_only_where_nullable():
    trials = valid_frames()["trials"]
    tables.validate(trials, "trials")  # clogged/arch_size empty on the unfinished row
    with pytest.raises(TableError, match=r"n_initial should be int \(has missing values\)"):
        tables.validate(trials.assign(n_initial=[800, None]), "trials")


def test_unknown_outcome_value_is_named():
    df = pd.DataFrame([_trials_row(outcome="jammed")])
    with pytest.raises(TableError, match=r"outcome has unknown value\(s\) jammed"):
        tables.validate(df, "trials")


def test_several_problems_in_one_message():
    df = valid_frames()["pclog"].drop(columns=["n_trials", "p_clog"]).assign(w_over_d="x")
    with pytest.raises(TableError) as info:
        tables.validate(df, "pclog")
    message = str(info.value)
    assert "n_trials" in message and "p_clog" in message and "w_over_d should be float" in message
    assert "\n" not in message


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
@pytest.mark.parametrize("kind", list(tables.CONTRACTS))
def test_round_trip_with_provenance(tmp_path, kind, suffix):
    df = valid_frames()[kind].assign(extra_metadata="chamber-A")
    path = tables.write_table(df, tmp_path / f"t{suffix}", kind=kind, parameters={"seed": 3})
    back = tables.read_table(path, kind)
    assert list(back.columns) == list(df.columns)  # extra columns pass through
    assert len(back) == len(df)
    for column in tables.columns(kind):
        left, right = df[column], back[column]
        if tables.CONTRACTS[kind][tables.columns(kind).index(column)].dtype in ("float", "int"):
            np.testing.assert_allclose(left.astype(float), right.astype(float))
        else:
            assert [None if pd.isna(v) else v for v in left] == [
                None if pd.isna(v) else v for v in right
            ]
    meta = tables.read_provenance(path)
    assert meta["parameters"] == {"seed": 3}
    assert meta["clogkit_version"]
    assert meta["table"] == kind


def test_failed_write_leaves_no_partial_file(tmp_path, monkeypatch):
    df = valid_frames()["trials"]
    target = tmp_path / "trials.csv"
    tables.write_table(df, target, kind="trials")
    before = target.read_bytes()

    def explode(self, path, *args, **kwargs):
        with open(path, "w") as handle:
            handle.write("trial,source\npartial")
        raise OSError("disk full")

    monkeypatch.setattr(pd.DataFrame, "to_csv", explode)
    with pytest.raises(OSError, match="disk full"):
        tables.write_table(df, target, kind="trials")
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trials.csv", "trials.csv.meta.json"]


def test_invalid_table_is_not_written(tmp_path):
    with pytest.raises(TableError):
        tables.write_table(pd.DataFrame({"x": [1]}), tmp_path / "d.csv", kind="detections")
    assert list(tmp_path.iterdir()) == []


def test_read_errors_name_the_file(tmp_path):
    with pytest.raises(InputError, match=r"nope\.csv: no such file"):
        tables.read_table(tmp_path / "nope.csv")
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    with pytest.raises(InputError, match=r"empty\.csv: the file is empty"):
        tables.read_table(empty)
    wrong = tmp_path / "wrong.csv"
    wrong.write_text("a,b\n1,2\n")
    with pytest.raises(TableError, match=r"wrong\.csv does not meet the trials contract"):
        tables.read_table(wrong, "trials")


def test_coerce_gives_nullable_bool_from_csv_text(tmp_path):
    path = tables.write_table(valid_frames()["trials"], tmp_path / "trials.csv", kind="trials")
    back = tables.read_table(path, "trials")
    assert str(back["clogged"].dtype) == "boolean"
    assert back["clogged"].iloc[0] is True or back["clogged"].iloc[0] == True  # noqa: E712
    assert pd.isna(back["clogged"].iloc[1])
    assert json.loads(tables.sidecar_path(path).read_text())["table"] == "trials"
