"""Rheometer readers: each layout's quirks, unit conversions, steps, and clear errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from clogkit.errors import InputError
from clogkit.io.rheometer import (
    detect_layout,
    list_steps,
    read_rheometer,
    read_strain_table,
)
from clogkit.rheo import synthetic

DATA = Path(__file__).parent / "data" / "rheo"
GF = 9.80665e-3  # N per gram-force


def test_trios_lims_layout_units_and_quirks():
    path = DATA / "trios_lims_ares.txt"
    assert detect_layout(path) == "trios-lims"
    table = read_rheometer(path, step="Axial compression (25.0 °C)")
    # Torque in g.cm, force in g (gram-force), gap in mm; the "Displacement" column is in
    # rad (an angle) and must not be taken for a length.
    assert "displacement" not in table.columns
    np.testing.assert_allclose(table["gap"], [13.5e-3, 13.0e-3, 12.5e-3, 12.0e-3])
    np.testing.assert_allclose(table["normal_force"], np.array([0, 10, 25.5, 50]) * GF)
    np.testing.assert_allclose(table["torque"], np.array([1.0, np.nan, 2.5, -4.0]) * GF * 1e-2)
    # Step time preferred over run time.
    np.testing.assert_allclose(table["time"], [0, 10, 20, 30])
    assert set(table["step_index"]) == {1}
    assert table.attrs["columns"]["normal_force"] == ("Axial force", "g")
    assert table.attrs["metadata"]["Instrument name"] == "4010-0000"


def test_trios_lims_picks_the_only_step_with_the_required_columns():
    table = read_rheometer(
        DATA / "trios_lims_ares.txt", require=("normal_force", "gap|displacement")
    )
    assert list(table["step"].unique()) == ["Axial compression (25.0 °C)"]


def test_trios_text_tab_export_with_minutes_micrometres_millinewtons():
    path = DATA / "trios_text_ar2000.txt"
    assert detect_layout(path) == "trios-text"
    assert list_steps(path) == ["Conditioning - 1", "Squeeze - 2", "Squeeze - 3"]
    table = read_rheometer(path, step="Squeeze - 2")
    np.testing.assert_allclose(table["time"], [0.0, 6.0, 12.0, 18.0])  # 0.1 min = 6 s
    np.testing.assert_allclose(table["gap"], [13.5e-3, 13.25e-3, 13.0e-3, 12.75e-3])
    np.testing.assert_allclose(table["normal_force"], [0.0, 1.5e-3, 12e-3, 40.5e-3])
    np.testing.assert_allclose(table["torque"], [12.5e-6, np.nan, 13e-6, 13.5e-6])
    assert (table["step_index"] == 1).all()


def test_step_selection_by_index_digits_and_ambiguous_base_name():
    path = DATA / "trios_text_ar2000.txt"
    assert read_rheometer(path, step=2)["step"].iloc[0] == "Squeeze - 3"
    assert read_rheometer(path, step="2")["step"].iloc[0] == "Squeeze - 3"
    assert read_rheometer(path, step="squeeze - 3")["step"].iloc[0] == "Squeeze - 3"
    assert read_rheometer(path, step="Conditioning")["step"].iloc[0] == "Conditioning - 1"
    with pytest.raises(InputError, match=r"ambiguous.*1: 'Squeeze - 2', 2: 'Squeeze - 3'"):
        read_rheometer(path, step="Squeeze")
    with pytest.raises(InputError, match=r"trios_text_ar2000.txt: no step named 'Nope'"):
        read_rheometer(path, step="Nope")
    with pytest.raises(InputError, match="out of range"):
        read_rheometer(path, step=7)
    with pytest.raises(InputError, match="2 steps have the columns needed"):
        read_rheometer(path, require=("normal_force", "gap"))


def test_trios_csv_export_comma_quoted_preamble_and_two_steps():
    path = DATA / "trios_hr30.csv"
    assert detect_layout(path) == "trios-text"
    squeeze = read_rheometer(path, step="Axial")
    np.testing.assert_allclose(squeeze["time"], [0.0, 1.0, 2.0], atol=1e-5)
    np.testing.assert_allclose(squeeze["gap"], [13.5e-3, 13.25e-3, 13.0e-3])
    hold = read_rheometer(path, require=("torque", "normal_force"))
    assert hold["step"].iloc[0] == "Peak hold - 2"
    np.testing.assert_allclose(hold["torque"], [480e-6, 470e-6, 475e-6])
    np.testing.assert_allclose(hold["time"], [0.6, 1.2, 1.8])
    assert squeeze.attrs["metadata"]["Sample name"] == "sphere 5, batch B"


def test_anton_paar_utf16_french_decimal_commas_invalid_and_waveform_rows():
    path = DATA / "anton_paar_fr.csv"
    assert path.read_bytes()[:2] == b"\xff\xfe"
    assert detect_layout(path) == "anton-paar"
    table = read_rheometer(path)
    assert list(dict.fromkeys(table["step"])) == [
        "Compression 1, interval 1",
        "Frottement 1, interval 1",
    ]
    squeeze = read_rheometer(path, step="Compression 1")
    # Two "(invalide)" points dropped; interval time, not test time; mN·m to N·m.
    np.testing.assert_allclose(squeeze["time"], [0.0, 10.0, 20.0])
    np.testing.assert_allclose(squeeze["gap"], [13.5e-3, 13.25e-3, 13.0e-3])
    np.testing.assert_allclose(squeeze["normal_force"], [0.0, 0.015, 0.12])
    np.testing.assert_allclose(squeeze["torque"], [12e-6, 13e-6, np.nan])
    friction = read_rheometer(path, step=1)
    # Waveform continuation rows (no point number) are not data points.
    np.testing.assert_allclose(friction["torque"], [0.48e-3, 0.47e-3])
    np.testing.assert_allclose(friction["normal_force"], [2.0, 2.01])
    assert table.attrs["metadata"]["Projet"] == "Hydrogel spheres 2024"


@pytest.mark.parametrize(
    ("name", "column", "expected"),
    [
        ("generic_mm_N.csv", "gap", [13.5e-3, 13.4e-3, 13.3e-3]),
        ("generic_mm_N.csv", "normal_force", [1e-3, 2e-3, 50e-3]),
        ("generic_um_nN.csv", "displacement", [0.0, -20e-6, -40e-6]),
        ("generic_um_nN.csv", "normal_force", [0.0, 150e-9, 425e-9]),
        ("generic_semicolon.csv", "time", [30.0, 60.0]),
        ("generic_semicolon.csv", "gap", [13.1e-3, 13.0e-3]),
        ("generic_semicolon.csv", "normal_force", [1.5e-3, 2.5e-3]),
        ("generic_semicolon.csv", "torque", [0.25e-3, 0.5e-3]),
    ],
)
def test_generic_csv_header_units(name, column, expected):
    table = read_rheometer(DATA / name)
    assert table.attrs["layout"] == "generic"
    np.testing.assert_allclose(table[column], expected)


def test_error_no_force_column_names_file_and_expectation():
    with pytest.raises(InputError) as info:
        read_rheometer(DATA / "no_force.csv", require=("normal_force", "gap|displacement"))
    message = str(info.value)
    assert message.startswith(str(DATA / "no_force.csv"))
    assert "normal_force" in message and "'normal force'" in message
    assert "columns found: 'Time', 'Gap'" in message


def test_error_all_nan_force_column():
    with pytest.raises(
        InputError,
        match=r"all_nan_force.csv: column 'Normal force' "
        r"\(normal_force\) has no numeric values",
    ):
        read_rheometer(DATA / "all_nan_force.csv", require=("normal_force",))


def test_error_unitless_column_and_unknown_layout_and_missing_file():
    with pytest.raises(InputError, match=r"'Normal force' has no unit.*'Normal force \(N\)'"):
        read_rheometer(DATA / "unitless_force.csv", require=("normal_force",))
    with pytest.raises(
        InputError,
        match=r"unknown_layout.txt: unrecognised rheometer export "
        r"layout; expected a TA TRIOS export",
    ):
        read_rheometer(DATA / "unknown_layout.txt")
    with pytest.raises(InputError, match="no such file"):
        read_rheometer(DATA / "not_there.csv")


@pytest.mark.parametrize(
    ("layout", "options"),
    [
        ("trios-lims", {}),
        ("trios-lims", {"units": {"normal_force": "g", "gap": "µm", "time": "min"}}),
        ("trios-text", {}),
        ("trios-text", {"delimiter": ",", "units": {"normal_force": "mN", "time": "min"}}),
        ("anton-paar", {"language": "fr"}),
        ("anton-paar", {"language": "de", "units": {"gap": "µm", "torque": "µN·m"}}),
        ("anton-paar", {"language": "en"}),
        ("generic", {"units": {"gap": "um", "normal_force": "mN"}}),
    ],
)
def test_synthetic_exports_round_trip(tmp_path, layout, options):
    curve = synthetic.hertz_curve(
        E=140e3, nu=0.27, diameter=13.1e-3, n_points=30, seed=3, noise=1e-3
    )
    hold = synthetic.friction_record(mu=0.006, radius=0.02, n_points=20, seed=4, step="Peak hold")
    both = pd.concat([curve, hold], ignore_index=True)
    path = tmp_path / "export.txt"
    synthetic.write_export(curve if layout == "generic" else both, path, layout=layout, **options)
    assert detect_layout(path) == layout
    squeeze = read_rheometer(path, require=("normal_force", "gap"))
    for column in ("time", "gap", "normal_force"):
        np.testing.assert_allclose(squeeze[column], curve[column], rtol=1e-6, atol=1e-12)
    if layout != "generic":
        sliding = read_rheometer(path, require=("torque", "normal_force"))
        np.testing.assert_allclose(sliding["torque"], hold["torque"], rtol=1e-6)


def test_generic_writer_custom_names_reads_back_displacement(tmp_path):
    table = pd.DataFrame({"displacement": [0.0, -1e-6, -2e-6], "normal_force": [0.0, 1e-9, 3e-9]})
    path = synthetic.write_generic_csv(
        table,
        tmp_path / "afm.csv",
        units={"displacement": "um", "normal_force": "nN"},
        names={"displacement": "displacement", "normal_force": "force"},
    )
    assert path.read_text().splitlines()[0] == "displacement (um),force (nN)"
    back = read_rheometer(path)
    np.testing.assert_allclose(back["displacement"], table["displacement"])
    np.testing.assert_allclose(back["normal_force"], table["normal_force"])


def test_strain_tables():
    strains = read_strain_table(DATA / "strains.csv")
    np.testing.assert_allclose(strains["horizontal_strain"], [0.0, 0.0054, 0.0108, 0.0162])
    percent = read_strain_table(DATA / "strains_percent.csv")
    np.testing.assert_allclose(percent["vertical_strain"], [0.0, -0.02, -0.04])
    np.testing.assert_allclose(percent["horizontal_strain"], [0.0, 0.0056, 0.0112])
    dims = read_strain_table(DATA / "cube_dims_mm.csv")
    np.testing.assert_allclose(dims["height"], [10e-3, 9.5e-3, 9e-3, 8.5e-3])
    with pytest.raises(InputError, match="expected vertical and horizontal strain"):
        read_strain_table(DATA / "generic_mm_N.csv")
