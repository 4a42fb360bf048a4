"""Tests of ``clogkit info``: right numbers for good sources, one stderr line and exit
status 2 for each bad one."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from clogkit.cli.main import main
from clogkit.io.video import write_image, write_tiff_stack, write_video


def clip(n_frames=7, *, color=False, height=48, width=64):
    """Synthetic frames: a bright disk moving right (known size and count)."""
    yy, xx = np.mgrid[0:height, 0:width]
    frames = []
    for index in range(n_frames):
        grey = np.full((height, width), 20, np.uint8)
        grey[(xx - 10 - 5 * index) ** 2 + (yy - height // 2) ** 2 <= 36] = 220
        frames.append(np.stack([grey, grey // 3, 255 - grey], -1) if color else grey)
    return frames


def run_info(capsys, *args):
    status = main(["info", *map(str, args)])
    captured = capsys.readouterr()
    return status, captured.out.splitlines(), captured.err.splitlines()


@pytest.fixture
def truncated_avi(tmp_path):
    path = write_video(tmp_path / "full.avi", clip(20))
    data = path.read_bytes()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(data[: int(len(data) * 0.7)])
    return cut


def test_info_good_video(tmp_path, capsys):
    path = write_video(tmp_path / "trial.avi", clip(7), fps=25.0)
    status, out, err = run_info(capsys, path)
    assert status == 0
    assert err == []
    assert out == [f"{path}: avi, 7 frames, 64x48, grey, 25 fps"]


def test_skipped_images_beside_videos_are_one_note_line(tmp_path, capsys):
    folder = tmp_path / "day1"
    write_video(folder / "trial1.avi", clip(4), fps=10.0)
    for index in range(5):
        write_image(folder / f"frame{index}.png", clip(1)[0])
    status, out, err = run_info(capsys, folder)
    assert status == 0
    assert out == [f"{folder / 'trial1.avi'}: avi, 4 frames, 64x48, grey, 10 fps"]
    assert err == [
        f"clogkit: note: {folder}: 5 single image(s) beside the videos ignored (frame0.png, "
        "frame1.png, frame2.png, ... (5 in all)); put an image sequence in a folder of its "
        "own to analyse it"
    ]


def test_info_colour_mp4_and_image_folder_and_tiff(tmp_path, capsys):
    mp4 = write_video(tmp_path / "c.mp4", clip(4, color=True, height=32, width=40), fps=10)
    folder = tmp_path / "frames"
    for index, frame in enumerate(clip(3)):
        write_image(folder / f"f{index}.png", frame)
    stack = write_tiff_stack(tmp_path / "s.tif", clip(6))
    status, out, err = run_info(capsys, mp4, folder, stack)
    assert status == 0
    assert err == []
    assert out == [
        f"{mp4}: mp4, 4 frames, 40x32, colour, 10 fps",
        f"{folder}: image-folder, 3 frames, 64x48, grey, fps unknown",
        f"{stack}: tiff-stack, 6 frames, 64x48, grey, fps unknown",
    ]


def test_info_json(tmp_path, capsys):
    path = write_video(tmp_path / "trial.avi", clip(5, color=True), codec="MJPG", fps=30)
    status, out, _ = run_info(capsys, "--json", path)
    assert status == 0
    assert [json.loads(line) for line in out] == [
        {
            "path": str(path),
            "format": "avi",
            "frames": 5,
            "width": 64,
            "height": 48,
            "color": True,
            "dtype": "uint8",
            "fps": 30.0,
        }
    ]


def test_info_folder_of_trials(tmp_path, capsys):
    write_video(tmp_path / "trial10.avi", clip(3))
    write_video(tmp_path / "trial9.avi", clip(4))
    status, out, _ = run_info(capsys, tmp_path)
    assert status == 0
    assert [line.split(":")[0] for line in out] == [
        str(tmp_path / "trial9.avi"),
        str(tmp_path / "trial10.avi"),
    ]
    assert ["4 frames" in out[0], "3 frames" in out[1]] == [True, True]


def test_info_truncated_video(truncated_avi, capsys):
    status, out, err = run_info(capsys, truncated_avi)
    assert status == 2
    assert out == []
    assert len(err) == 1
    assert str(truncated_avi) in err[0]
    assert "truncated: header says 20 frames, only" in err[0]


def test_info_text_file_renamed_avi(tmp_path, capsys):
    fake = tmp_path / "notes.avi"
    fake.write_text("not a video\n" * 50)
    status, out, err = run_info(capsys, fake)
    assert (status, out, len(err)) == (2, [], 1)
    assert str(fake) in err[0] and "not a video file" in err[0]


def test_info_empty_folder(tmp_path, capsys):
    empty = tmp_path / "chamber"
    empty.mkdir()
    status, out, err = run_info(capsys, empty)
    assert (status, out, len(err)) == (2, [], 1)
    assert str(empty) in err[0]


def test_info_reports_the_good_ones_and_one_line_per_bad_one(tmp_path, truncated_avi, capsys):
    good = write_video(tmp_path / "good.avi", clip(3))
    missing = tmp_path / "missing.mp4"
    status, out, err = run_info(capsys, truncated_avi, good, missing)
    assert status == 2
    assert out == [f"{good}: avi, 3 frames, 64x48, grey, 30 fps"]
    assert len(err) == 2
    assert str(truncated_avi) in err[0] and "truncated" in err[0]
    assert str(missing) in err[1] and "no such file" in err[1]


def test_info_process_prints_exactly_one_stderr_line(truncated_avi):
    # In a fresh process FFmpeg's own complaints would go straight to file descriptor 2;
    # the command must silence them so the user sees only clogkit's line.
    result = subprocess.run(
        [sys.executable, "-m", "clogkit.cli.main", "info", str(truncated_avi)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert result.returncode == 2
    assert result.stdout == ""
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith(f"clogkit: error: {truncated_avi}: truncated")


def test_every_command_silences_the_decoders(tmp_path):
    # the same for analyze (any subcommand): a cut MP4 makes FFmpeg print "moov atom not
    # found" on fd 2 unless the CLI silences it before the first video is opened
    from clogkit.io.video import write_video

    good = tmp_path / "good.mp4"
    rng = np.random.default_rng(0)
    write_video(good, list(rng.integers(0, 255, (20, 96, 128), dtype=np.uint8)), fps=10.0)
    cut = tmp_path / "cut.mp4"
    data = good.read_bytes()
    cut.write_bytes(data[: len(data) // 2])  # header and some frames, no index (moov)
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "clogkit.cli.main",
            "analyze",
            str(cut),
            "--out",
            str(tmp_path / "o"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert result.returncode == 2
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("clogkit analyze: error:") and "cut.mp4" in lines[0]
