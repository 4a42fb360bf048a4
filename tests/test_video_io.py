"""Tests of clogkit.io.video: round trips in every format, natural order, verified frame
counts, and one clear InputError for each kind of bad input."""

from __future__ import annotations

import numpy as np
import pytest
import tifffile

from clogkit.errors import ClogkitWarning, InputError, ParameterError
from clogkit.io.video import (
    discover_sources,
    natural_sort_key,
    open_video,
    write_image,
    write_tiff_stack,
    write_video,
)

HEIGHT, WIDTH, N_FRAMES = 48, 64, 5


def moving_disks(n_frames=N_FRAMES, *, color=False, dtype=np.uint8, seed=0):
    """Synthetic clip: two disks moving right on a dark background (known truth)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:HEIGHT, 0:WIDTH]
    top = np.iinfo(dtype).max
    frames = []
    for index in range(n_frames):
        grey = np.full((HEIGHT, WIDTH), top // 8, dtype=dtype)
        for cx, cy, radius, level in ((12 + 6 * index, 16, 7, 0.9), (40 - 4 * index, 32, 9, 0.6)):
            grey[(xx - cx) ** 2 + (yy - cy) ** 2 <= radius**2] = int(level * top)
        # A little noise so that no two frames and no two channels coincide by accident.
        grey = np.clip(grey + rng.integers(0, 3, grey.shape), 0, top).astype(dtype)
        if color:
            frame = np.stack([grey, (grey // 2), (top - grey)], axis=-1).astype(dtype)
        else:
            frame = grey
        frames.append(frame)
    return frames


def mean_abs_error(a, b):
    return float(np.mean(np.abs(np.asarray(a, float) - np.asarray(b, float))))


VIDEO_CASES = [
    # (extension, codec, expected format, lossless)
    (".avi", None, "avi", True),  # FFV1 is the .avi default
    (".avi", "FFV1", "avi", True),
    (".avi", "MJPG", "avi", False),
    (".mp4", None, "mp4", False),
    (".mov", "mp4v", "mov", False),
]


@pytest.mark.parametrize("color", [False, True], ids=["grey", "colour"])
@pytest.mark.parametrize(("ext", "codec", "fmt", "lossless"), VIDEO_CASES)
def test_video_round_trip(tmp_path, ext, codec, fmt, lossless, color):
    frames = moving_disks(color=color)
    path = write_video(tmp_path / f"clip{ext}", frames, fps=25.0, codec=codec)
    with open_video(path) as seq:
        assert len(seq) == N_FRAMES
        assert seq.declared_frame_count == N_FRAMES
        assert seq.frame_shape == (HEIGHT, WIDTH)
        assert seq.is_color is color
        assert seq.format == fmt
        assert seq.fps == pytest.approx(25.0)
        assert seq.dtype == np.uint8
        read = list(seq)
        assert len(read) == N_FRAMES
        for index, (got, want) in enumerate(zip(read, frames)):
            assert got.shape == want.shape
            if lossless:
                np.testing.assert_array_equal(got, want)
            else:
                # Close to its own frame (a few grey levels of 255), and closer to it
                # than to the neighbouring frame: the right frame, not just any frame.
                error = mean_abs_error(got, want)
                assert error < 8.0
                assert error < mean_abs_error(got, frames[(index + 1) % N_FRAMES])
        # Random access (seeking) returns the same frames as sequential decoding.
        np.testing.assert_array_equal(seq[3], read[3])
        np.testing.assert_array_equal(seq[-1], read[-1])
        np.testing.assert_array_equal(seq[0], read[0])
        sliced = seq[1:4]
        assert isinstance(sliced, list) and len(sliced) == 3
        np.testing.assert_array_equal(sliced[2], read[3])
        with pytest.raises(IndexError):
            seq[N_FRAMES]


def test_colour_is_judged_beyond_the_first_frame(tmp_path):
    # First frame grey (equal channels), later frames coloured: still a colour video.
    frames = moving_disks(color=True)
    frames[0] = np.repeat(frames[0][..., :1], 3, axis=-1)
    with open_video(write_video(tmp_path / "c.avi", frames)) as seq:
        assert seq.is_color
        np.testing.assert_array_equal(seq[-1], frames[-1])


@pytest.mark.parametrize("color", [False, True], ids=["grey", "colour"])
def test_tiff_stack_round_trip_keeps_dtype(tmp_path, color):
    frames = moving_disks(color=color, dtype=np.uint16)
    path = write_tiff_stack(tmp_path / "stack.tif", iter(frames), fps=12.5)
    with open_video(path) as seq:
        assert seq.format == "tiff-stack"
        assert len(seq) == N_FRAMES
        assert seq.frame_shape == (HEIGHT, WIDTH)
        assert seq.is_color is color
        assert seq.dtype == np.uint16
        assert seq.fps == pytest.approx(12.5)
        for got, want in zip(seq, frames):
            np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(seq[-2], frames[-2])


def test_tiff_without_fps_reports_none(tmp_path):
    path = write_tiff_stack(tmp_path / "stack.tiff", moving_disks())
    with open_video(path) as seq:
        assert seq.fps is None


@pytest.mark.parametrize("color", [False, True], ids=["grey", "colour"])
def test_image_folder_round_trip_in_natural_order(tmp_path, color):
    frames = moving_disks(12, color=color)
    folder = tmp_path / "frames"
    # Written in a scrambled order: a plain string sort would put frame10 before frame2.
    for index in (10, 2, 0, 11, 1, 5, 3, 4, 9, 6, 7, 8):
        write_image(folder / f"frame{index}.png", frames[index])
    with open_video(folder) as seq:
        assert seq.format == "image-folder"
        assert len(seq) == 12
        assert seq.is_color is color
        assert seq.fps is None
        assert [f.name for f in seq.files][:4] == [
            "frame0.png",
            "frame1.png",
            "frame2.png",
            "frame3.png",
        ]
        for got, want in zip(seq, frames):
            np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(seq[-1], frames[11])


def test_single_png_is_one_frame_and_keeps_uint16(tmp_path):
    frame = moving_disks(1, dtype=np.uint16)[0]
    with open_video(write_image(tmp_path / "one.png", frame)) as seq:
        assert seq.format == "image"
        assert len(seq) == 1
        assert not seq.is_color
        assert seq.dtype == np.uint16
        np.testing.assert_array_equal(seq[0], frame)
        np.testing.assert_array_equal(seq[-1], frame)


def test_single_colour_png_and_single_page_tiff(tmp_path):
    frame = moving_disks(1, color=True)[0]
    with open_video(write_image(tmp_path / "one.PNG", frame)) as seq:
        assert (seq.format, len(seq), seq.is_color) == ("image", 1, True)
        np.testing.assert_array_equal(seq[0], frame)
    with open_video(write_image(tmp_path / "one.tif", frame)) as seq:
        assert (seq.format, len(seq), seq.is_color) == ("image", 1, True)
        np.testing.assert_array_equal(seq[0], frame)


def test_natural_sort_key():
    names = ["frame10.png", "frame2.png", "Frame1.png", "frame2b.png", "frame100.png", "a.png"]
    assert sorted(names, key=natural_sort_key) == [
        "a.png",
        "Frame1.png",
        "frame2.png",
        "frame2b.png",
        "frame10.png",
        "frame100.png",
    ]


def test_closed_sequence_refuses_reads(tmp_path):
    seq = open_video(write_video(tmp_path / "c.avi", moving_disks()))
    seq.close()
    with pytest.raises(ValueError, match="closed"):
        seq[0]


# ----------------------------------------------------------------------------- truncation


def _truncated(tmp_path, codec, keep=0.7, n_frames=20):
    frames = moving_disks(n_frames)
    path = write_video(tmp_path / f"{codec}.avi", frames, codec=codec)
    data = path.read_bytes()
    cut = tmp_path / f"cut_{codec}.avi"
    cut.write_bytes(data[: int(len(data) * keep)])
    return cut, frames


@pytest.mark.parametrize("codec", ["FFV1", "MJPG"])
def test_truncated_avi_raises_at_open(tmp_path, codec):
    cut, _ = _truncated(tmp_path, codec)
    with pytest.raises(InputError, match=r"truncated: header says 20 frames, only \d+ readable"):
        open_video(cut)


@pytest.mark.parametrize("codec", ["FFV1", "MJPG"])
def test_truncated_avi_allowed_gives_the_readable_frames(tmp_path, codec):
    cut, frames = _truncated(tmp_path, codec)
    with open_video(cut, allow_truncated=True) as seq:
        assert seq.declared_frame_count == 20
        assert 0 < len(seq) < 20
        read = list(seq)
        assert len(read) == len(seq)
        for got, want in zip(read, frames):
            if codec == "FFV1":
                np.testing.assert_array_equal(got, want)
            else:
                assert mean_abs_error(got, want) < 8.0
        # Random access on a file whose seeking could not be verified still agrees.
        np.testing.assert_array_equal(seq[-1], read[-1])
        np.testing.assert_array_equal(seq[0], read[0])


def test_truncated_avi_header_gone(tmp_path):
    cut, _ = _truncated(tmp_path, "FFV1", keep=0.02)
    with pytest.raises(InputError, match="cannot be opened"):
        open_video(cut, allow_truncated=True)


def test_truncated_tiff(tmp_path):
    frames = moving_disks(6, dtype=np.uint16)
    path = write_tiff_stack(tmp_path / "s.tif", frames)
    data = path.read_bytes()
    cut = tmp_path / "cut.tif"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match=r"truncated|corrupt") as info:
        open_video(cut)
    assert str(cut) in str(info.value)
    with open_video(cut, allow_truncated=True) as seq:
        assert 0 < len(seq) < 6
        for got, want in zip(seq, frames):
            np.testing.assert_array_equal(got, want)


# ----------------------------------------------------------------------------- bad inputs


def _text_file(path):
    path.write_text("this is a lab notebook entry, not a video\n" * 20)
    return path


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda d: d / "missing.avi", "no such file"),
        (lambda d: (d / "empty").mkdir() or d / "empty", "empty folder"),
        (lambda d: (d / "notes").mkdir() or _text_file(d / "notes" / "a.txt").parent, "no images"),
        (lambda d: _text_file(d / "fake.avi"), "not a video file"),
        (lambda d: _text_file(d / "fake.mp4"), "not a video file"),
        (lambda d: (d / "zero.avi").touch() or d / "zero.avi", r"empty file \(0 bytes\)"),
        (lambda d: (d / "zero.png").touch() or d / "zero.png", r"empty file \(0 bytes\)"),
        (lambda d: _text_file(d / "clip.mkv2"), "unsupported file type"),
        (lambda d: _text_file(d / "stack.tif"), "not a readable TIFF"),
        (lambda d: _text_file(d / "frame.png"), "not a readable PNG"),
    ],
    ids=[
        "missing",
        "empty-folder",
        "folder-without-images",
        "text-as-avi",
        "text-as-mp4",
        "zero-byte-avi",
        "zero-byte-png",
        "unsupported-extension",
        "corrupt-tiff",
        "corrupt-png",
    ],
)
def test_bad_inputs_raise_input_error_naming_the_path(tmp_path, make, message):
    path = make(tmp_path)
    with pytest.raises(InputError, match=message) as info:
        open_video(path)
    assert info.value.path == str(path)
    assert "\n" not in str(info.value)


def test_image_folder_with_a_frame_of_another_size(tmp_path):
    frames = moving_disks(3)
    write_image(tmp_path / "f1.png", frames[0])
    write_image(tmp_path / "f2.png", frames[1])
    write_image(tmp_path / "f3.png", frames[2][:40, :60])
    with open_video(tmp_path) as seq:
        np.testing.assert_array_equal(seq[1], frames[1])
        with pytest.raises(InputError, match="60x40") as info:
            seq[2]
    assert info.value.path.endswith("f3.png")


def test_folder_of_videos_is_not_an_image_folder(tmp_path):
    write_video(tmp_path / "a.avi", moving_disks())
    with pytest.raises(InputError, match="holds videos"):
        open_video(tmp_path)


# ----------------------------------------------------------------------------- discovery


def test_discover_sources(tmp_path):
    clip = moving_disks()
    # A folder of videos and TIFF stacks (plus a background snapshot, ignored).
    trials = tmp_path / "trials"
    for name in ("trial10.avi", "trial2.mp4", "trial1.avi"):
        write_video(trials / name, clip)
    write_tiff_stack(trials / "trial3.tif", clip)
    write_image(trials / "background.png", clip[0])
    with pytest.warns(
        ClogkitWarning,
        match=r"trials: 1 single image\(s\) beside the videos ignored \(background.png\)",
    ):
        found = discover_sources(trials)
    assert found == [
        trials / "trial1.avi",
        trials / "trial2.mp4",
        trials / "trial3.tif",
        trials / "trial10.avi",
    ]
    # A folder of images (single-page TIFFs count as images) is one source.
    images = tmp_path / "images"
    write_image(images / "f1.tif", clip[0])
    write_image(images / "f2.png", clip[1])
    assert discover_sources([images]) == [images]
    # Per-chamber folders one level down.
    root = tmp_path / "experiment"
    write_video(root / "chamber10" / "t1.avi", clip)
    write_video(root / "chamber2" / "t2.avi", clip)
    write_video(root / "chamber2" / "t1.avi", clip)
    write_image(root / "chamber3" / "frames" / "f1.png", clip[0])  # two levels: not found
    write_image(root / "chamber4" / "f1.png", clip[0])
    assert discover_sources([root, root / "chamber2" / "t1.avi"]) == [
        root / "chamber2" / "t1.avi",
        root / "chamber2" / "t2.avi",
        root / "chamber4",
        root / "chamber10" / "t1.avi",
    ]
    # A file is itself; each discovered source opens.
    assert discover_sources(str(trials / "trial2.mp4")) == [trials / "trial2.mp4"]
    with pytest.warns(ClogkitWarning):
        found = discover_sources([trials, images, root])
    for source in found:
        with open_video(source) as seq:
            assert len(seq) >= 1


def test_discover_sources_errors(tmp_path):
    (tmp_path / "empty").mkdir()
    (tmp_path / "notes").mkdir()
    _text_file(tmp_path / "notes" / "readme.txt")
    for folder in (tmp_path / "empty", tmp_path / "notes"):
        with pytest.raises(InputError, match="no videos") as info:
            discover_sources([folder])
        assert info.value.path == str(folder)
    with pytest.raises(InputError, match="no such file"):
        discover_sources([tmp_path / "nope"])
    with pytest.raises(InputError, match="unsupported"):
        discover_sources([tmp_path / "notes" / "readme.txt"])


# ----------------------------------------------------------------------------- writers


def _failing_after(frames, n_good):
    for index, frame in enumerate(frames):
        if index == n_good:
            raise RuntimeError("camera unplugged")
        yield frame


@pytest.mark.parametrize(
    "write",
    [
        lambda p, f: write_video(p / "out.avi", f),
        lambda p, f: write_video(p / "out.mp4", f),
        lambda p, f: write_tiff_stack(p / "out.tif", f),
    ],
    ids=["ffv1", "mp4v", "tiff"],
)
def test_writers_are_atomic(tmp_path, write):
    with pytest.raises(RuntimeError, match="camera unplugged"):
        write(tmp_path, _failing_after(moving_disks(), 3))
    assert list(tmp_path.iterdir()) == []


def test_write_video_overwrite_keeps_old_file_on_failure(tmp_path):
    path = write_video(tmp_path / "out.avi", moving_disks(3))
    with pytest.raises(RuntimeError):
        write_video(path, _failing_after(moving_disks(), 2))
    with open_video(path) as seq:
        assert len(seq) == 3
    assert [p.name for p in tmp_path.iterdir()] == ["out.avi"]


def test_write_video_refuses_bad_requests(tmp_path):
    clip = moving_disks()
    with pytest.raises(ParameterError, match="avc1"):
        write_video(tmp_path / "a.mp4", clip, codec="avc1")
    with pytest.raises(ParameterError, match="extension"):
        write_video(tmp_path / "a.mkv", clip)
    with pytest.raises(ParameterError, match="even"):
        write_video(tmp_path / "a.avi", [f[:47, :63] for f in clip])
    with pytest.raises(ParameterError, match="uint8"):
        write_video(tmp_path / "a.avi", [f.astype(np.uint16) for f in clip])
    with pytest.raises(ParameterError, match="no frames"):
        write_video(tmp_path / "a.avi", [])
    with pytest.raises(ParameterError, match="frame 2"):
        write_video(tmp_path / "a.avi", [clip[0], clip[1], clip[2][:, :32]])
    with pytest.raises(ParameterError, match="fps"):
        write_video(tmp_path / "a.avi", clip, fps=0)
    assert list(tmp_path.iterdir()) == []
    # codec names are case-insensitive
    assert write_video(tmp_path / "m.avi", clip, codec="mjpg").is_file()


def test_write_video_reports_a_writer_that_does_not_open(tmp_path, monkeypatch):
    import cv2

    class ClosedWriter:
        def __init__(self, *args):
            pass

        def isOpened(self):
            return False

        def release(self):
            pass

    monkeypatch.setattr(cv2, "VideoWriter", ClosedWriter)
    with pytest.raises(InputError, match="cannot open a FFV1 video writer"):
        write_video(tmp_path / "a.avi", moving_disks())
    assert list(tmp_path.iterdir()) == []


def test_imagej_stack_with_one_ifd_is_read_by_memory_map(tmp_path):
    # Large ImageJ stacks store one IFD and the frames' data back to back after it.
    frames = moving_disks(5, dtype=np.uint16)
    path = tmp_path / "imagej.tif"
    description = "ImageJ=1.11a\nimages=5\nframes=5\nfinterval=0.5\n"
    tifffile.imwrite(path, frames[0], description=description, metadata=None)
    with open(path, "ab") as handle:
        handle.write(np.stack(frames[1:]).astype("<u2").tobytes())
    with open_video(path) as seq:
        assert (seq.format, len(seq), seq.fps) == ("tiff-stack", 5, 2.0)
        for got, want in zip(seq, frames):
            np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(seq[-2], frames[-2])


def _damaged(data: bytes, seed: int) -> bytes:
    """``data`` with a few bytes past its header overwritten (seeded)."""
    rng = np.random.default_rng(seed)
    out = bytearray(data)
    for index in rng.integers(64, len(out), size=12):
        out[index] = int(rng.integers(0, 256))
    return bytes(out)


@pytest.mark.parametrize("ext", [".png", ".jpg", ".bmp", ".avi", ".mp4"])
def test_decoders_print_nothing_on_the_console_for_damaged_files(tmp_path, capfd, ext):
    # libpng, libjpeg, OpenCV's logger and FFmpeg all print on file descriptor 2 by
    # themselves ("libpng error: IDAT: incorrect data check", "[mpeg4 @ 0x...] Error at
    # MB"); a reader must let none of it through, whatever it makes of the file.
    frames = moving_disks(6)
    source = tmp_path / f"clip{ext}"
    if ext in (".avi", ".mp4"):
        write_video(source, frames, fps=10)
    else:
        write_image(source, frames[0])
    data = source.read_bytes()
    capfd.readouterr()
    outcomes = set()
    for seed in range(12):
        path = tmp_path / f"bad{seed}{ext}"
        path.write_bytes(_damaged(data, seed) if seed % 2 else data[: len(data) * seed // 12])
        try:
            with open_video(path) as seq:
                for _ in seq:
                    pass
            outcomes.add("read")
        except InputError as exc:
            assert str(exc).startswith(str(path)) and "\n" not in str(exc)
            outcomes.add("error")
    captured = capfd.readouterr()
    assert captured.err == "" and captured.out == ""
    assert "error" in outcomes


def test_a_jpeg_with_corrupt_data_is_an_error_not_a_grey_frame(tmp_path, capfd):
    # libjpeg decodes a damaged JPEG into a picture (grey where the data are bad) and only
    # says so on stderr: OpenCV hands back the picture. clogkit must refuse it.
    import cv2

    write_image(tmp_path / "ok.jpg", moving_disks(1)[0])
    data = (tmp_path / "ok.jpg").read_bytes()
    for seed in range(40):
        damaged = _damaged(data, seed)
        capfd.readouterr()
        decoded = cv2.imdecode(np.frombuffer(damaged, np.uint8), cv2.IMREAD_UNCHANGED)
        if decoded is not None and "Corrupt JPEG data" in capfd.readouterr().err:
            break
    else:  # pragma: no cover - the damage always hits the entropy-coded data
        pytest.fail("no damaged JPEG that OpenCV still decodes")
    path = tmp_path / "damaged.jpg"
    path.write_bytes(damaged)
    with pytest.raises(InputError, match=r"damaged.jpg: corrupt JPG image \(Corrupt JPEG data"):
        open_video(path)
    assert capfd.readouterr().err == ""
