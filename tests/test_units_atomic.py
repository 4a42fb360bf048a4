"""Units parsing and atomic writes."""

import json
import math
import sys

import pytest

from clogkit.errors import ParameterError
from clogkit.io.atomic import atomic_path, atomic_write_json, provenance
from clogkit.units import parse_quantity, unit_factor


@pytest.mark.parametrize(
    ("text", "quantity", "expected"),
    [
        ("13.1mm", "length", 0.0131),
        ("40nm", "length", 40e-9),
        ("400 um", "length", 4e-4),
        ("400µm", "length", 4e-4),
        ("140kPa", "pressure", 1.4e5),
        ("70GPa", "pressure", 7e10),
        ("5mN", "force", 5e-3),
        ("2 min", "time", 120.0),
        ("1.5g/cm3", "density", 1500.0),
        ("1e3kg/m3", "density", 1000.0),
        ("3µN.m", "torque", 3e-6),
        ("10 g.cm", "torque", 9.80665e-4),
    ],
)
def test_parse_quantity(text, quantity, expected):
    assert parse_quantity(text, quantity) == pytest.approx(expected, rel=1e-12)


def test_min_is_minutes_not_milli_inches():
    assert unit_factor("min", "time") == 60.0
    assert unit_factor("ms", "time") == pytest.approx(1e-3)


@pytest.mark.parametrize("text", ["13.1", "abc", "13.1 furlong", "mm"])
def test_bad_quantities(text):
    with pytest.raises(ParameterError):
        parse_quantity(text, "length")


def test_default_unit():
    assert parse_quantity("2", "length", default_unit="mm") == pytest.approx(0.002)
    assert parse_quantity(3.0, "pressure", default_unit="kPa") == pytest.approx(3000.0)


def test_atomic_path_keeps_old_file_on_failure(tmp_path):
    target = tmp_path / "out.json"
    atomic_write_json(target, {"a": 1})
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        assert tmp.suffix == ".json" and tmp.parent == tmp_path
        tmp.write_text("{partial")
        raise RuntimeError("killed")
    assert json.loads(target.read_text()) == {"a": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]


def test_json_writes_nan_as_null(tmp_path):
    path = atomic_write_json(tmp_path / "x.json", {"v": math.nan, "w": [1.0, math.inf]})
    assert json.loads(path.read_text()) == {"v": None, "w": [1.0, None]}


def test_provenance_command_names_the_entry_point_not_its_install_path(monkeypatch):
    monkeypatch.setattr(sys, "argv", ["/home/lab/venv/bin/clogkit", "sweep", "--out", "my runs"])
    assert provenance()["command"] == "clogkit sweep --out 'my runs'"
    monkeypatch.setattr(sys, "argv", ["sample_data/make_sample_data.py"])
    assert provenance()["command"] == "sample_data/make_sample_data.py"


def test_provenance_records_version_and_parameters():
    meta = provenance({"g": 0.1}, command="clogkit simulate --g 0.1")
    assert meta["parameters"] == {"g": 0.1}
    assert meta["command"] == "clogkit simulate --g 0.1"
    from clogkit import __version__

    assert meta["clogkit_version"] == __version__


def test_stale_partials_of_a_killed_write_are_removed(tmp_path):
    from clogkit.io.atomic import remove_stale_partials

    (tmp_path / ".trials.0123456789ab.partial.csv").write_text("half a row")
    (tmp_path / ".trials.csv.meta.89abcdef0123.partial.json").write_text("{")
    (tmp_path / "trials.csv").write_text("a\n1\n")
    (tmp_path / ".hidden_user_file").write_text("keep me")
    removed = remove_stale_partials(tmp_path)
    assert len(removed) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == [".hidden_user_file", "trials.csv"]
