"""Property-based tests (hypothesis) of every file input of the CLI but the rheometer/AFM
readers (tests/test_rheo_fuzz.py): videos, images, TIFF, image folders, mask images,
trials and P_clog tables, a run's ``speeds.csv``, metadata files (``analyze --metadata``,
a run's ``trial.json``, a sweep's ``sweep.json`` and results log).

Each input is damaged the ways files get damaged: random bytes, truncations of real files,
a few bytes overwritten, the right bytes under the wrong extension, another text
encoding, NaN and infinite values, an empty file. Whatever the damage, the command either
works (exit 0, complete outputs) or answers with ONE line on stderr naming the file and
the problem, exit status 2, and nothing half-written in its output folder. Nothing else
may reach the console: no traceback, no decoder's own message (stderr is captured at the
file-descriptor level).

The examples are bounded and derandomized (the same examples on every run), so the whole
file runs in seconds.
"""

from __future__ import annotations

import json
import math
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from clogkit import tables
from clogkit.cli.main import main
from clogkit.io.video import write_image, write_tiff_stack, write_video

REPO = Path(__file__).resolve().parents[1]
TRIALS = REPO / "results" / "paper_fig3c" / "g0.1" / "trials.csv"
PCLOG = REPO / "sample_data" / "paper_table1_emulsion_pclog.csv"
METADATA = REPO / "sample_data" / "metadata.csv"
SIM_RUN = REPO / "sample_data" / "sim_run"

FUZZ = settings(
    max_examples=25,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)

FRAME_EXTS = (".png", ".jpg", ".bmp", ".tif", ".avi", ".mp4", ".mov")
TABLE_EXTS = (".csv", ".parquet")


def _frames(n=4, seed=0):
    """Small synthetic frames: two bright disks on a dark ground (known content)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:48, 0:64]
    out = []
    for k in range(n):
        grey = np.full((48, 64), 30, np.uint8)
        for cx, cy in ((14 + 4 * k, 16), (44 - 3 * k, 32)):
            grey[(xx - cx) ** 2 + (yy - cy) ** 2 <= 49] = 220
        out.append(np.clip(grey + rng.integers(0, 4, grey.shape), 0, 255).astype(np.uint8))
    return out


class _Originals(dict):
    def __repr__(self) -> str:  # short, for hypothesis' reports
        return f"<valid files: {', '.join(self)}>"


@pytest.fixture(scope="module")
def originals(tmp_path_factory):
    """Valid files of every frame format, as bytes (written by clogkit's own writers)."""
    folder = tmp_path_factory.mktemp("originals")
    frames = _frames()
    data = _Originals()
    for ext in (".png", ".jpg", ".bmp"):
        write_image(folder / f"a{ext}", frames[0])
    write_image(folder / "page.tif", frames[0])  # one page: an image, not a stack
    data["page.tif"] = (folder / "page.tif").read_bytes()
    write_tiff_stack(folder / "a.tif", frames)
    for ext in (".avi", ".mp4", ".mov"):
        write_video(folder / f"a{ext}", frames, fps=10)
    for ext in FRAME_EXTS:
        data[ext] = (folder / f"a{ext}").read_bytes()
    return data


#: How a file is damaged: ("random", bytes) | ("empty",) | ("truncated", fraction) |
#: ("overwritten", [(fraction, byte), ...]).
DAMAGE = st.one_of(
    st.tuples(st.just("random"), st.binary(min_size=1, max_size=2000)),
    st.just(("empty",)),
    st.tuples(st.just("truncated"), st.floats(0.0, 1.0, exclude_max=True)),
    st.tuples(
        st.just("overwritten"),
        st.lists(
            st.tuples(st.floats(0.0, 1.0, exclude_max=True), st.integers(0, 255)),
            min_size=1,
            max_size=20,
        ),
    ),
)


def damaged(original: bytes, damage: tuple) -> bytes:
    """``original`` damaged as ``damage`` (a draw of :data:`DAMAGE`) says."""
    kind = damage[0]
    if kind == "random":
        return damage[1]
    if kind == "empty":
        return b""
    if kind == "truncated":
        return original[: max(1, int(damage[1] * len(original)))]
    out = bytearray(original)
    for where, value in damage[1]:
        out[int(where * len(out))] = value
    return bytes(out)


def run_cli(capfd, args) -> tuple[int, str]:
    """``clogkit ARGS`` in this process; (exit status, everything written to fd 1 and 2)."""
    capfd.readouterr()
    status = main([str(a) for a in args])
    captured = capfd.readouterr()
    return status, captured.err, captured.out


def assert_refused(status, err, named, out_dir=None):
    """Exit 2, one error line on stderr naming one of ``named`` (besides clogkit's own
    one-line notes, e.g. on images ignored beside an unreadable stack), nothing left in
    ``out_dir``."""
    lines = [line for line in err.strip().splitlines() if not line.startswith("clogkit: note:")]
    assert status == 2, (status, err)
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert any(str(path) in lines[0] for path in named), (lines[0], named)
    if out_dir is not None and Path(out_dir).exists():
        leftovers = [p for p in Path(out_dir).rglob("*") if p.is_file()]
        assert leftovers == [], leftovers


def assert_no_partials(folder):
    assert [p for p in Path(folder).rglob("*partial*")] == []


# --------------------------------------------------------------- frames: detect --------
@FUZZ
@given(
    ext=st.sampled_from(FRAME_EXTS),
    damage=st.one_of(DAMAGE, st.tuples(st.just("other-format"), st.sampled_from(FRAME_EXTS))),
)
@pytest.mark.xdist_group("fuzz_inputs_originals")
def test_detect_on_damaged_videos_images_and_tiffs(originals, capfd, ext, damage):
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if damage[0] == "other-format":  # valid bytes of a format under another extension
            content = originals[damage[1]]
        else:
            content = damaged(originals[ext], damage)
        path = tmp / f"input{ext}"
        path.write_bytes(content)
        out = tmp / "out"
        status, err, _ = run_cli(capfd, ["detect", path, "--out", out, "--diameter", "14"])
        assert_no_partials(tmp)
        if status == 0:  # the file was readable after all: complete outputs
            assert err == ""
            tables.read_table(out / "input" / "detections.parquet", "detections")
            assert (out / "input" / "overlay.png").stat().st_size > 0
        else:
            assert_refused(status, err, [path], out)


@settings(FUZZ, max_examples=8)
@given(
    ext=st.sampled_from((".png", ".jpg", ".bmp", ".tif")),
    bad_index=st.integers(0, 2),
    damage=DAMAGE.filter(lambda d: d[0] != "overwritten"),
)
@pytest.mark.xdist_group("fuzz_inputs_originals")
def test_detect_on_an_image_folder_with_a_damaged_frame(originals, capfd, ext, bad_index, damage):
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        folder = tmp / "frames"
        folder.mkdir()
        original = originals["page.tif" if ext == ".tif" else ext]
        for k in range(3):
            (folder / f"frame{k}{ext}").write_bytes(original)
        bad = folder / f"frame{bad_index}{ext}"
        bad.write_bytes(damaged(original, damage))
        out = tmp / "out"
        status, err, _ = run_cli(capfd, ["detect", folder, "--out", out, "--diameter", "14"])
        assert_no_partials(tmp)
        if status == 0:
            tables.read_table(out / "frames" / "detections.parquet", "detections")
        else:
            assert_refused(status, err, [bad, folder], out)


# --------------------------------------------------------------- tables: pclog ---------
#: Cells set to non-finite or impossible values: (row fraction, column, value).
BAD_CELLS = st.lists(
    st.tuples(
        st.floats(0.0, 1.0, exclude_max=True),
        st.sampled_from(
            [
                "w_over_d",
                "n_trials",
                "n_clogged",
                "n_initial",
                "n_remaining",
                "g_over_f0",
                "p_clog",
                "t",
                "max_speed",
            ]
        ),
        st.sampled_from([math.nan, math.inf, -math.inf, -1.0, 1e300, 0.0, 0.5]),
    ),
    min_size=1,
    max_size=4,
)

TABLE_DAMAGE = st.one_of(
    DAMAGE,
    st.tuples(st.just("encoding"), st.sampled_from(["utf-16", "utf-32", "cp500"])),
    st.tuples(st.just("cells"), BAD_CELLS),
    st.just(("other-format",)),
)


def table_bytes(source: Path, ext: str, damage: tuple) -> bytes:
    """The bytes of table ``source`` saved as ``ext``, damaged as ``damage`` says."""
    text = source.read_bytes()
    kind = damage[0]
    if kind == "encoding":
        return text.decode().encode(damage[1])
    if kind == "cells":
        df = pd.read_csv(source)
        for where, column, value in damage[1]:
            if column in df.columns:
                df[column] = df[column].astype(float)
                df.loc[int(where * len(df)), column] = value
        return df.to_csv(index=False).encode()
    if kind == "other-format":  # CSV text as .parquet, Parquet bytes as .csv
        if ext == ".parquet":
            return text
        with tempfile.TemporaryDirectory() as tmp:
            pd.read_csv(source).to_parquet(Path(tmp) / "t.parquet")
            return (Path(tmp) / "t.parquet").read_bytes()
    return damaged(text, damage)


def _check_pclog_outputs(out: Path):
    """An accepted table gave finite, consistent P_clog points."""
    points = tables.read_table(out / "pclog.csv", "pclog")
    assert np.isfinite(points["w_over_d"]).all()
    assert ((points["p_clog"] >= 0) & (points["p_clog"] <= 1)).all()
    assert (points["n_clogged"] <= points["n_trials"]).all()


@FUZZ
@given(
    source=st.sampled_from([TRIALS, PCLOG]), ext=st.sampled_from(TABLE_EXTS), damage=TABLE_DAMAGE
)
def test_pclog_on_damaged_trials_and_pclog_tables(capfd, source, ext, damage):
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        path = tmp / f"input{ext}"
        path.write_bytes(table_bytes(source, ext, damage))
        out = tmp / "out"
        status, err, _ = run_cli(capfd, ["pclog", path, "--n-boot", "20", "--out", out])
        assert_no_partials(tmp)
        if status == 0:
            _check_pclog_outputs(out)
        elif (out / "pclog.csv").exists():
            # counts were fine, a fit was not: that is said in one line, not about the file
            _check_pclog_outputs(out)
            assert status == 2 and len(err.strip().splitlines()) == 1, err
        else:
            assert_refused(status, err, [path], out)


@FUZZ
@given(ext=st.sampled_from(TABLE_EXTS), damage=TABLE_DAMAGE)
def test_plot_pclog_on_damaged_pclog_tables(capfd, ext, damage):
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        path = tmp / f"input{ext}"
        path.write_bytes(table_bytes(PCLOG, ext, damage))
        figure = tmp / "out" / "figure.png"
        status, err, _ = run_cli(capfd, ["plot", "pclog", path, "--out", figure])
        assert_no_partials(tmp)
        if status == 0:
            assert figure.stat().st_size > 0
        else:
            assert_refused(status, err, [path], tmp / "out")


# --------------------------------------------------------------- metadata files --------
@FUZZ
@given(
    ext=st.sampled_from([".csv", ".toml"]),
    damage=st.one_of(
        DAMAGE, st.tuples(st.just("encoding"), st.sampled_from(["utf-16", "utf-32"]))
    ),
)
@pytest.mark.xdist_group("fuzz_inputs_originals")
def test_analyze_with_a_damaged_metadata_file(originals, capfd, ext, damage):
    source = METADATA.read_bytes()
    if ext == ".toml":
        source = b'[defaults]\nmaterial = "emulsion"\n["a.avi"]\ntilt_deg = 90.0\n'
    if damage[0] == "encoding":
        content = source.decode().encode(damage[1])
    else:
        content = damaged(source, damage)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        meta = tmp / f"metadata{ext}"
        meta.write_bytes(content)
        video = tmp / "a.avi"
        video.write_bytes(originals[".avi"][:300])  # truncated: fails fast if reached
        out = tmp / "out"
        status, err, _ = run_cli(
            capfd, ["analyze", video, "--metadata", meta, "--out", out, "--workers", "1"]
        )
        assert_no_partials(tmp)
        assert_refused(status, err, [meta, video], out)


def _run_folder(tmp: Path) -> Path:
    run = tmp / "run"
    shutil.copytree(SIM_RUN, run)
    return run


PARAMETER_VALUES = st.tuples(
    st.just("values"),
    st.sampled_from(["g", "f0", "n", "w_over_d", "dt", "seed", "rho", "radius_mean"]),
    st.sampled_from([math.nan, math.inf, -1.0, 0, "x", None, [1], 1e300]),
)


@settings(FUZZ, max_examples=12)
@given(
    damage=st.one_of(DAMAGE, st.just(("encoding", "utf-16")), PARAMETER_VALUES),
)
def test_plot_forces_with_a_damaged_trial_json(capfd, damage):
    original = (SIM_RUN / "trial.json").read_bytes()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        run = _run_folder(tmp)
        if damage[0] == "encoding":
            content = original.decode().encode(damage[1])
        elif damage[0] == "values":  # valid JSON, impossible parameter values
            record = json.loads(original)
            record["parameters"][damage[1]] = damage[2]
            content = json.dumps(record).encode()
        else:
            content = damaged(original, damage)
        (run / "trial.json").write_bytes(content)
        figure = tmp / "out" / "forces.png"
        status, err, _ = run_cli(capfd, ["plot", "forces", run, "--out", figure])
        assert_no_partials(tmp)
        if status == 0:
            assert figure.stat().st_size > 0
        else:
            assert_refused(status, err, [run / "trial.json", run], tmp / "out")


SWEEP_ARGS = ["--g", "0.1", "--w-over-d", "3.0", "--runs", "1", "--n", "20", "--workers", "1"]


@pytest.fixture(scope="module")
def sweep_folder(tmp_path_factory):
    """A finished one-run sweep (its sweep.json and trials.csv are the originals)."""
    folder = tmp_path_factory.mktemp("sweep") / "s"
    assert main(["sweep", *SWEEP_ARGS, "--out", str(folder)]) == 0
    return folder


@FUZZ
@given(
    target=st.sampled_from(["sweep.json", "trials.log.jsonl"]),
    damage=DAMAGE.filter(lambda d: d[0] != "truncated"),
)
@pytest.mark.xdist_group("fuzz_inputs_sweep_folder")
def test_sweep_resumed_on_a_damaged_sweep_json_or_results_log(sweep_folder, capfd, target, damage):
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "s"
        shutil.copytree(sweep_folder, folder)
        if target == "sweep.json":
            original = (folder / "sweep.json").read_bytes()
        else:
            row = tables.read_table(folder / "trials.csv").iloc[0].to_dict()
            original = (json.dumps(row, default=str) + "\n").encode()
        (folder / target).write_bytes(damaged(original, damage))
        before = (folder / "trials.csv").read_bytes()
        status, err, _ = run_cli(capfd, ["sweep", *SWEEP_ARGS, "--out", folder])
        assert_no_partials(folder)
        if status == 0:
            assert len(tables.read_table(folder / "trials.csv", "trials")) == 1
        else:
            assert_refused(status, err, [folder / target, folder])
            assert (folder / "trials.csv").read_bytes() == before


@settings(FUZZ, max_examples=15)
@given(
    ext=st.sampled_from((".png", ".jpg", ".bmp")),
    damage=st.one_of(DAMAGE, st.tuples(st.just("other-format"), st.sampled_from(FRAME_EXTS))),
)
@pytest.mark.xdist_group("fuzz_inputs_originals")
def test_detect_with_a_damaged_mask_image(originals, capfd, ext, damage):
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        image = tmp / "image.png"
        image.write_bytes(originals[".png"])
        mask = tmp / f"mask{ext}"
        if damage[0] == "other-format":
            mask.write_bytes(originals[damage[1]])
        else:
            mask.write_bytes(damaged(originals[ext], damage))
        out = tmp / "out"
        args = ["detect", image, "--mask", mask, "--out", out, "--diameter", "14"]
        status, err, _ = run_cli(capfd, args)
        assert_no_partials(tmp)
        if status == 0:
            tables.read_table(out / "image" / "detections.parquet", "detections")
        else:
            assert_refused(status, err, [mask, image], out)


@settings(FUZZ, max_examples=15)
@given(damage=TABLE_DAMAGE)
def test_plot_speeds_with_a_damaged_speeds_table(capfd, damage):
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        run = _run_folder(tmp)
        (run / "speeds.csv").write_bytes(table_bytes(SIM_RUN / "speeds.csv", ".csv", damage))
        figure = tmp / "out" / "speeds.png"
        status, err, _ = run_cli(capfd, ["plot", "speeds", run, "--out", figure])
        assert_no_partials(tmp)
        if status == 0:
            assert figure.stat().st_size > 0
        else:
            assert_refused(status, err, [run / "speeds.csv"], tmp / "out")
