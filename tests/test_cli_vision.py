"""The detect and analyze commands, including bad input next to good input."""

import json

import numpy as np
import pandas as pd
import pytest

from clogkit.artificial import scatter_frame
from clogkit.cli.main import main
from clogkit.io.video import write_image, write_video
from clogkit.tables import read_table


def test_detect_real_photograph_and_bad_file(tmp_path, capsys):
    from skimage import data

    write_image(tmp_path / "coins.png", data.coins())
    (tmp_path / "broken.png").write_bytes(b"this is not an image")
    rc = main(
        [
            "detect",
            str(tmp_path / "coins.png"),
            str(tmp_path / "broken.png"),
            "--out",
            str(tmp_path / "out"),
            "--json",
            "--scale",
            "0.1mm",
        ]
    )
    out, err = capsys.readouterr()
    assert rc == 2
    assert "broken.png" in err
    record = json.loads(out.strip().splitlines()[0])
    assert record["n"] == 24 and record["length_unit"] == "mm"
    assert abs(record["d"] - 0.1 * record["d_px"]) < 1e-9
    det = read_table(tmp_path / "out" / "coins" / "detections.parquet", "detections")
    assert len(det) == 24
    assert (tmp_path / "out" / "coins" / "overlay.png").exists()


@pytest.mark.slow
def test_analyze_folder_with_bad_files(drained_hydrogel_frames, tmp_path, capsys):
    videos = tmp_path / "videos"
    write_video(videos / "good.avi", list(drained_hydrogel_frames), fps=10.0)
    (videos / "corrupt.avi").write_bytes(b"RIFF" + b"\0" * 200)
    image, _ = scatter_frame((200, 200), n=12, seed=1)
    write_video(videos / "nohopper.avi", [image] * 4, fps=10.0)
    write_video(videos / "empty.avi", [np.full((120, 120), 90, np.uint8)] * 4, fps=10.0)
    meta = tmp_path / "meta.csv"
    meta.write_text("source,tilt_deg,chamber\ngood.avi,10,A\n")
    rc = main(
        ["analyze", str(videos), "--out", str(tmp_path / "out"), "--metadata", str(meta), "--json"]
    )
    out, err = capsys.readouterr()
    assert rc == 2
    for name in ("corrupt.avi", "nohopper.avi", "empty.avi"):
        assert name in err
    rows = [json.loads(line) for line in out.strip().splitlines()]
    assert len(rows) == 1 and rows[0]["outcome"] == "drained"
    trials = read_table(tmp_path / "out" / "trials.csv", "trials")
    assert trials["tilt_deg"].iloc[0] == 10 and trials["chamber"].iloc[0] == "A"
    assert abs(trials["w_over_d"].iloc[0] - 2.4) < 0.1
    trial_dir = tmp_path / "out" / "good" / "trial_01"
    for f in ("detections.parquet", "tracks.parquet", "overlay.png", "particles_left.png"):
        assert (trial_dir / f).exists()
    tracks = pd.read_parquet(trial_dir / "tracks.parquet")
    assert {"particle", "vx", "vy"} <= set(tracks.columns)
