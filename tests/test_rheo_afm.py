"""AFM indentation from the instruments' own files (real curves shipped by afmformats 0.18.7,
MIT; see tests/data/afm/README.md): separation, approach, Hertz, force maps, errors.

The oracle for the JPK curve is nanite's test suite (tests/test_indentation.py::test_fitting
and PyJibe's tests/test_basic.py): on ``fmt-jpk-fd_spot3-0192.jpk-force`` with only
``compute_tip_position`` as preprocessing, the ``hertz_para`` model (R = 10 µm, ν = 0.5),
the whole approach segment, baseline fitted and no contact-point weighting, it asserts
E = 14741.958242422093 Pa, contact point 1.8029310201193193e-05 m and (PyJibe) baseline
-480.67 pN. Only those asserted numbers are used here, not nanite's code.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from clogkit.cli.main import main
from clogkit.errors import InputError
from clogkit.io.afm import is_afm_file, read_afm
from clogkit.rheo.afm import approach_curve, fit_afm_curve, fit_afm_curves, tip_sample_separation

AFM = Path(__file__).parent / "data" / "afm"
JPK = AFM / "fmt-jpk-fd_spot3-0192.jpk-force"
QI = AFM / "fmt-jpk-fd_2020.02.07-16.29.05.036.jpk-qi-data"
TAB = AFM / "afmformats-export_jpk-qi-data-curve0.tab"
WORKSHOP = AFM / "fmt-afm-workshop-fd_single_2018-08-01_13.06.09.csv"
WORKSHOP_MAP = AFM / "fmt-afm-workshop-fd_mapping_16_2018-08-01_13.07.zip"
NTMDT = AFM / "fmt-ntmdt-txt-fd_2015_01_17_gel4-0.1_mQ_adh_6B_Curve_DFL_Height_51.txt"
NANITE_E = 14741.958242422093
HERTZ = ["--nu", "0.5", "--geometry", "sphere-on-flat", "--radius", "10um"]


def test_tip_sample_separation_is_nanites_tip_position():
    curve = read_afm(JPK)[0]
    separation = tip_sample_separation(
        curve["height"], curve["force"], curve.attrs["spring_constant"]
    )
    # nanite test_indentation.py::test_basic and ::test_export
    assert separation[0] == pytest.approx(2.2803841798545836e-05, rel=1e-12)
    assert separation[100] == pytest.approx(2.255675939721752e-05, rel=1e-12)
    assert curve["force"].iloc[100] == pytest.approx(-4.853736717639109e-10, rel=1e-9)


def test_jpk_curve_agrees_with_nanites_asserted_modulus(json_lines, capsys):
    assert main(["rheo", "hertz", str(JPK), *HERTZ, "--json"]) == 0
    record = json_lines(capsys.readouterr().out)[0]
    # Within 1 % as the issue asks; in fact within 1e-5 (see docs/rheometer.md).
    assert record["E"] == pytest.approx(NANITE_E, rel=1e-2)
    assert record["E"] == pytest.approx(NANITE_E, rel=1e-5)
    assert record["contact_separation"] == pytest.approx(1.8029310201193193e-05, abs=1e-12)
    assert record["baseline"] == pytest.approx(-480.67e-12, abs=0.01e-12)
    assert record["n_points"] == 2000  # the whole approach segment
    assert record["geometry"] == "sphere-on-flat" and record["diameter"] == pytest.approx(20e-6)


def test_jpk_curve_in_a_separation_window_agrees_with_nanite(json_lines, capsys):
    # nanite test_fitting, "absolute short": range_x=(17e-6, 19e-6) on the tip position,
    # asserting E = 14838.89245576058 (atol 3 Pa) and contact 1.8028461828272924e-05 m.
    argv = ["rheo", "hertz", str(JPK), *HERTZ, "--separation-range", "17um", "19um", "--json"]
    assert main(argv) == 0
    record = json_lines(capsys.readouterr().out)[0]
    assert record["E"] == pytest.approx(14838.89245576058, abs=3.0)
    assert record["contact_separation"] == pytest.approx(1.8028461828272924e-05, abs=1e-10)
    assert record["n_points"] == 476


@pytest.mark.parametrize(
    "path, options",
    [
        (WORKSHOP, ["--spring-constant", "20", "--sensitivity", "1e-8"]),
        (NTMDT, ["--spring-constant", "0.055", "--sensitivity", "61"]),
        (TAB, []),
    ],
    ids=["afm-workshop-csv", "ntmdt-txt", "tab"],
)
def test_other_formats_give_a_fit(json_lines, path, options, capsys):
    assert is_afm_file(path)
    assert main(["rheo", "hertz", str(path), *HERTZ, *options, "--json"]) == 0
    record = json_lines(capsys.readouterr().out)[0]
    assert np.isfinite(record["E"]) and record["E"] > 0
    assert 0 < record["E_err"] < 0.5 * record["E"]
    assert record["n_contact"] >= 10  # a QI curve is short: 15 points past contact


def test_tab_export_fits_like_the_jpk_file_it_came_from():
    from_tab = fit_afm_curve(read_afm(TAB)[0], nu=0.5, radius=10e-6)[0]
    from_qi = fit_afm_curve(read_afm(QI)[0], nu=0.5, radius=10e-6)[0]
    # The .tab keeps 8 significant digits.
    assert from_tab.E == pytest.approx(from_qi.E, rel=1e-4)


def test_force_map_table_and_figure(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["rheo", "hertz", str(QI), *HERTZ, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "force map of 4 curves, 4 fitted" in text
    table = pd.read_csv(out / f"{QI.stem}_map.csv")
    assert list(table["grid_index_x"]) == [0, 1, 2, 3]
    assert set(table["grid_index_y"]) == {0}
    assert table["E"].notna().all() and (table["E"] > 0).all()
    # each row is that curve's own fit
    single = fit_afm_curve(read_afm(QI)[2], nu=0.5, radius=10e-6)[0]
    assert table["E"].iloc[2] == pytest.approx(single.E, rel=1e-9)
    assert (out / f"{QI.stem}_map.png").stat().st_size > 1000
    record = json.loads((out / "hertz.json").read_text())
    assert record["summary"]["n"] == 4


def test_workshop_map_is_a_4_by_4_grid():
    curves = read_afm(WORKSHOP_MAP, spring_constant=20, sensitivity=1e-8)
    table = fit_afm_curves(curves, nu=0.5, radius=10e-6)
    assert len(table) == 16
    assert sorted(zip(table["grid_index_x"], table["grid_index_y"])) == [
        (x, y) for x in range(4) for y in range(4)
    ]
    assert table["error"].eq("").all()


def test_missing_metadata_is_one_line_naming_the_options(capsys, tmp_path):
    out = tmp_path / "out"
    assert main(["rheo", "hertz", str(WORKSHOP), *HERTZ, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and str(WORKSHOP) in err and "--spring-constant" in err
    assert not out.exists()


def test_retract_only_curve_is_refused(tmp_path, capsys):
    lines = TAB.read_text().splitlines()
    kept = [line for line in lines if line.startswith("#") or line.split("\t")[3] == "1"]
    path = tmp_path / "retract_only.tab"
    path.write_text("\n".join(kept) + "\n")
    with pytest.raises(InputError, match="no approach segment"):
        approach_curve(read_afm(path)[0])
    assert main(["rheo", "hertz", str(path), *HERTZ]) == 2
    assert "no approach segment" in capsys.readouterr().err


def test_two_plates_geometry_on_an_afm_file_is_refused(capsys):
    assert main(["rheo", "hertz", str(JPK), "--nu", "0.5", "--radius", "10um"]) == 2
    assert "sphere-on-flat" in capsys.readouterr().err


def test_zip_that_is_not_jpk(tmp_path):
    import zipfile

    path = tmp_path / "notes.jpk-force"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("readme.txt", "hello")
    with pytest.raises(InputError, match="not a JPK file"):
        read_afm(path)


def test_wrong_force_unit_in_a_csv_is_one_line(tmp_path, capsys):
    path = tmp_path / "curve.csv"
    path.write_text(
        "Gap (mm),Normal force (mm)\n" + "".join(f"{5 - i / 10},{i}\n" for i in range(20))
    )
    assert main(["rheo", "hertz", str(path), "--nu", "0.5", "--diameter", "1mm"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and str(path) in err and "Normal force" in err
