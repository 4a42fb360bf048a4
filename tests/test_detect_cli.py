"""``clogkit detect`` options of issue #13: --diameter as a range, --roi, --mask, recorded
in the provenance; bad values give one line and exit status 2."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from clogkit.cli.main import main


@pytest.fixture
def coins_png(tmp_path):
    import cv2
    from skimage import data

    path = tmp_path / "coins.png"
    cv2.imwrite(str(path), data.coins())
    return path


class _Result:
    def __init__(self, code, out, err):
        self.exit_code, self.output = code, out + err


@pytest.fixture
def run(capsys):
    def _run(args):
        code = main(["detect", *args])
        out, err = capsys.readouterr()
        return _Result(code, out, err)

    return _run


def test_roi_mask_and_diameter_range(coins_png, tmp_path, run):
    full = run([str(coins_png), "--out", str(tmp_path / "a"), "--json"])
    assert full.exit_code == 0, full.output
    assert json.loads(full.output)["n"] == 24
    # left half only (the image is 384 px wide): fewer coins, all centres inside it
    res = run(
        [
            str(coins_png),
            "--out",
            str(tmp_path / "b"),
            "--roi",
            "0,0,192,303",
            "--diameter",
            "30-60",
            "--json",
        ]
    )
    assert res.exit_code == 0, res.output
    table = pq.read_table(tmp_path / "b" / "coins" / "detections.parquet")
    found = table.to_pandas()
    assert 6 <= len(found) < 24
    assert (found["x"] < 192).all()
    meta = json.loads(table.schema.metadata[b"clogkit"])
    assert meta["parameters"]["roi"] == [0, 0, 192, 303]
    assert meta["parameters"]["diameter_hint"] == [30.0, 60.0]
    # a mask keeping the bottom half
    import cv2

    mask = np.zeros((303, 384), np.uint8)
    mask[150:] = 255
    cv2.imwrite(str(tmp_path / "mask.png"), mask)
    res = run([str(coins_png), "--out", str(tmp_path / "c"), "--mask", str(tmp_path / "mask.png")])
    assert res.exit_code == 0, res.output
    found = pq.read_table(tmp_path / "c" / "coins" / "detections.parquet").to_pandas()
    assert len(found) > 0 and (found["y"] >= 149.5).all()


@pytest.mark.parametrize(
    ("args", "word"),
    [
        (["--roi", "1,2,3"], "--roi"),
        (["--roi", "0,0,9999,9999"], "--roi"),
        (["--diameter", "40-20"], "--diameter"),
        (["--diameter", "abc"], "--diameter"),
        (["--mask", "missing.png"], "missing.png"),
    ],
)
def test_bad_options_one_line(coins_png, tmp_path, args, word, run):
    res = run([str(coins_png), "--out", str(tmp_path / "o"), *args])
    assert res.exit_code == 2
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and word in lines[0]
    assert "Traceback" not in res.output


@pytest.mark.slow
def test_analyze_roi_mask_options(drained_hydrogel_frames, tmp_path, capsys):
    """``clogkit analyze --roi/--mask/--diameter``: detections only inside, options in the
    provenance; bad values one line, exit 2."""
    import cv2

    from clogkit.io.video import write_video

    write_video(tmp_path / "v" / "good.avi", list(drained_hydrogel_frames), fps=10.0)
    mask = np.zeros((288, 288), np.uint8)
    mask[:, :200] = 255
    cv2.imwrite(str(tmp_path / "mask.png"), mask)
    rc = main(
        [
            "analyze",
            str(tmp_path / "v"),
            "--out",
            str(tmp_path / "out"),
            "--roi",
            "0,0,288,288",
            "--mask",
            str(tmp_path / "mask.png"),
            "--diameter",
            "18-30",
        ]
    )
    capsys.readouterr()
    assert rc == 0
    det = pq.read_table(tmp_path / "out" / "good" / "trial_01" / "detections.parquet")
    found = det.to_pandas()
    assert len(found) > 0 and (found["x"] < 200.5).all()
    for bad in (["--roi", "5,5"], ["--mask", str(tmp_path / "none.png")], ["--diameter", "x"]):
        rc = main(["analyze", str(tmp_path / "v"), "--out", str(tmp_path / "o2"), *bad])
        _, err = capsys.readouterr()
        assert rc == 2
        assert len([ln for ln in err.splitlines() if ln.strip()]) == 1
