"""``clogkit analyze --look``: the detector look, chosen by the user or by the material.

``--look material`` (the default) is the material's own look (grey droplets: ``core``;
colour beads: ``bead`` or ``ring``, chosen from the data); any look of
:data:`clogkit.vision.looks.LOOKS` can be asked for on the command line or in a folder's
``clogkit.toml``, and the look used is in each trial row. Where the material's looks find
no particle the error says so and names ``--look auto``; nothing switches silently.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from clogkit.cli.main import main

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "sample_data" / "videos" / "hydrogel_clogged.mp4"
REAL = ROOT / ".." / "shared" / "realdata" / "hydrogel_beads_monolayer"


def _rows(capsys) -> list[dict]:
    return [json.loads(line) for line in capsys.readouterr().out.strip().splitlines()]


@pytest.mark.slow
def test_the_look_used_is_in_the_row_and_a_folder_config_sets_it(tmp_path, capsys):
    folder = tmp_path / "videos"
    folder.mkdir()
    shutil.copy(SAMPLE, folder / "beads.mp4")
    args = ["analyze", str(folder), "--frames", "0:12", "--json"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    (material,) = _rows(capsys)
    assert material["look"] in ("bead", "ring")  # the colour looks, chosen from the data
    (folder / "clogkit.toml").write_text('["beads.mp4"]\nlook = "disk"\n')
    assert main([*args, "--out", str(tmp_path / "b")]) == 0
    (configured,) = _rows(capsys)
    assert configured["look"] == "disk" and configured["config"].endswith("clogkit.toml")
    from clogkit.tables import read_provenance

    prov = read_provenance(next((tmp_path / "b").rglob("detections.parquet")))
    assert prov["parameters"]["options"]["look"] == "disk"
    assert prov["parameters"]["detector"]["look"] == "disk"


def test_a_bad_look_is_one_line_naming_the_option_or_the_file(tmp_path, capsys):
    assert main(["analyze", str(SAMPLE), "--look", "blob", "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--look" in err
    folder = tmp_path / "videos"
    folder.mkdir()
    shutil.copy(SAMPLE, folder / "beads.mp4")
    toml = folder / "clogkit.toml"
    toml.write_text('[defaults]\nlook = "blob"\n')
    assert main(["analyze", str(folder), "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and str(toml) in err and "'blob'" in err
    assert not (tmp_path / "b" / "trials.csv").exists()


@pytest.mark.slow
def test_a_real_photo_the_bead_looks_miss_names_the_auto_look(tmp_path, capsys):
    """The real hydrogel monolayer (no hopper): the colour looks find no bead, and the
    error says to try ``--look auto``; with it the beads are found and the error is the
    real one, no hopper in view."""
    photo = REAL / "hydrogel_frame000_crop.png"
    if not photo.is_file():
        pytest.skip(f"{photo} absent: the real photographs live in ../shared/realdata")
    # -q: a slow machine's progress line (one a minute) is not part of the error
    assert main(["analyze", "-q", str(photo), "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and str(photo) in err
    assert "no particles found" in err and "try --look auto" in err
    assert main(["analyze", "-q", str(photo), "--look", "auto", "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "no hopper in view" in err
    assert not (tmp_path / "b" / "trials.csv").exists()
