"""``clogkit rheo``: hertz, poisson and friction on files in several layouts."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import tifffile

from clogkit.cli.main import main
from clogkit.rheo import synthetic
from clogkit.rheo.repeats import summarize

DATA = Path(__file__).parent / "data" / "rheo"


@pytest.fixture()
def spheres(tmp_path):
    """Three noisy paper-particle curves, each in another layout, with known E."""
    moduli = [120e3, 140e3, 160e3]
    layouts = [
        ("trios-lims", {}),
        ("trios-text", {"delimiter": ","}),
        ("anton-paar", {"language": "fr"}),
    ]
    paths = []
    for k, (E, (layout, options)) in enumerate(zip(moduli, layouts)):
        curve = synthetic.hertz_curve(
            E=E,
            nu=0.27,
            diameter=13.1e-3,
            n_points=400,
            noise=1e-3,
            seed=k,
            unloading=True,
            force_sign=-1.0 if k == 1 else 1.0,
        )
        paths.append(
            synthetic.write_export(curve, tmp_path / f"sphere{k}.txt", layout=layout, **options)
        )
    return paths, moduli


def test_hertz_json_lines_and_summary(json_lines, spheres, capsys, tmp_path):
    paths, moduli = spheres
    out = tmp_path / "out"
    status = main(
        [
            "rheo",
            "hertz",
            *map(str, paths),
            "--nu",
            "0.27",
            "--diameter",
            "13.1mm",
            "--json",
            "--out",
            str(out),
        ]
    )
    assert status == 0
    lines = json_lines(capsys.readouterr().out)
    assert len(lines) == 4
    for line, path, E in zip(lines[:3], paths, moduli):
        assert line["file"] == str(path)
        assert line["E"] == pytest.approx(E, rel=0.02)
        for key in ("E_err", "contact_point", "n_points", "max_strain", "rms_residual"):
            assert key in line
        assert line["contact_gap"] == pytest.approx(13.1e-3, abs=2e-5)
    summary = lines[3]
    expected = summarize([line["E"] for line in lines[:3]])
    assert summary["summary"] == "E"
    assert (summary["mean"], summary["sd"], summary["n"]) == pytest.approx(tuple(expected))
    assert (out / "sphere0_hertz.png").stat().st_size > 0
    assert (out / "sphere2_plateau.csv").read_text().startswith("strain_cap,max_strain,E")
    record = json.loads((out / "hertz.json").read_text())
    assert record["summary"]["n"] == 3 and "provenance" in record


def test_hertz_text_output_and_geometry_options(spheres, capsys):
    paths, _ = spheres
    status = main(
        [
            "rheo",
            "hertz",
            str(paths[0]),
            "--nu",
            "0.27",
            "--radius",
            "6.55mm",
            "--geometry",
            "sphere-on-flat",
            "--max-strain",
            "0.05",
        ]
    )
    assert status == 0
    text = capsys.readouterr().out.strip().splitlines()
    assert text[0].startswith(f"{paths[0]}: E = ")
    # The one-contact law on two-plate data: E × 2^{-3/2} ≈ 42 kPa.
    value = float(text[0].split("E = ")[1].split(" ")[0])
    assert value == pytest.approx(120 * 2**-1.5, rel=0.03)
    assert "mean ± sample sd over files" in text[-1]


def test_hertz_step_option_and_user_errors(capsys):
    status = main(
        [
            "rheo",
            "hertz",
            str(DATA / "trios_text_ar2000.txt"),
            "--nu",
            "0.27",
            "--diameter",
            "13.1mm",
        ]
    )
    assert status == 2
    assert "choose one by name or index" in capsys.readouterr().err
    status = main(
        ["rheo", "hertz", str(DATA / "no_force.csv"), "--nu", "0.27", "--diameter", "13.1mm"]
    )
    err = capsys.readouterr().err
    assert status == 2 and "no_force.csv" in err and "normal_force" in err
    assert len(err.strip().splitlines()) == 1
    status = main(
        ["rheo", "hertz", str(DATA / "generic_mm_N.csv"), "--nu", "0.27", "--diameter", "13.1"]
    )
    assert status == 2 and "has no unit" in capsys.readouterr().err
    status = main(["rheo", "hertz", str(DATA / "generic_mm_N.csv"), "--nu", "0.27"])
    assert status == 2 and "--diameter or --radius" in capsys.readouterr().err
    # the diameter given as the radius: the contact gap says otherwise
    bead = Path(__file__).parents[1] / "sample_data" / "rheometer" / "hertz_bead4.csv"
    status = main(["rheo", "hertz", str(bead), "--nu", "0.27", "--radius", "13.1mm"])
    err = capsys.readouterr().err
    assert status == 2 and len(err.strip().splitlines()) == 1
    assert "--diameter 26.2 mm disagrees with" in err and "hertz_bead4.csv" in err


def test_poisson_on_tables_tiff_stack_and_image_folder(json_lines, tmp_path, capsys):
    frames, _truth = synthetic.cube_frames(nu=0.27, n_frames=12, seed=2)
    stack = tmp_path / "cube.tif"
    tifffile.imwrite(stack, np.stack(frames))
    folder = tmp_path / "cube_frames"
    folder.mkdir()
    for k, frame in enumerate(frames):
        tifffile.imwrite(folder / f"frame{k}.tif", frame)
    status = main(
        ["rheo", "poisson", str(DATA / "strains.csv"), str(stack), str(folder), "--json"]
    )
    assert status == 0
    lines = json_lines(capsys.readouterr().out)
    assert [line["input"] for line in lines[:3]] == ["table", "images", "images"]
    assert lines[0]["nu"] == pytest.approx(0.27)
    assert lines[1]["nu"] == pytest.approx(0.27, abs=0.01)
    assert lines[2]["nu"] == pytest.approx(lines[1]["nu"])
    assert lines[3]["summary"] == "nu" and lines[3]["n"] == 3


def test_friction_cli(json_lines, tmp_path, capsys):
    paths = []
    for k, mu in enumerate([0.004, 0.008]):
        record = synthetic.friction_record(
            mu=mu, radius=0.02, normal_force=2.0, torque_noise=2e-6, seed=k
        )
        paths.append(
            synthetic.write_export(record, tmp_path / f"fric{k}.csv", layout="trios-text")
        )
    status = main(
        [
            "rheo",
            "friction",
            *map(str, paths),
            "--radius",
            "20mm",
            "--json",
            "--out",
            str(tmp_path / "out"),
        ]
    )
    assert status == 0
    lines = json_lines(capsys.readouterr().out)
    assert lines[0]["mu"] == pytest.approx(0.004, rel=0.02)
    assert lines[1]["mu"] == pytest.approx(0.008, rel=0.02)
    assert lines[2]["mean"] == pytest.approx(0.006, rel=0.02)
    assert lines[2]["sd"] == pytest.approx(np.std([0.004, 0.008], ddof=1), rel=0.05)
    assert (tmp_path / "out" / "fric0_friction.png").is_file()
    status = main(["rheo", "friction", str(DATA / "generic_mm_N.csv"), "--radius", "20mm"])
    assert status == 2 and "torque" in capsys.readouterr().err
