"""The second test world (clogkit.artificial.hopper_world) and the hopper fit on it.

Truth is exact: the plates' inner corners are the simulated exit corners, the angles
and tips are mapped into the image by the world's own view. Tolerances are the issue's
(w/d within 0.03, angles within 0.5°), on the variants where the fit reaches them; the
variants it does not yet reach are listed in docs/video_analysis.md (known limits).
"""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from clogkit.artificial.hopper_world import (
    WallStyle,
    WorldSpec,
    empty_hopper_image,
    render_trial,
    simulate_trial,
)
from clogkit.cli.main import main
from clogkit.vision.hopper_fit import fit_hopper

REAL = Path(__file__).resolve().parents[1] / ".." / "shared" / "realdata" / "granular_discs_box"


def _fit_errors(spec, **kw):
    img, truth = empty_hopper_image(spec, **kw)
    fit = fit_hopper(img)
    return fit, truth, fit.exit_width - truth["w"]


@pytest.mark.parametrize(
    ("material", "thickness", "end", "flow", "tilt"),
    [
        ("emulsion", 2.5, "square", "down", 0.0),
        ("hydrogel", 2.5, "square", "up", 0.7),
        ("emulsion", 8.0, "square", "up", -0.5),
        ("hydrogel", 30.0, "square", "down", 1.0),
        ("emulsion", 30.0, "horizontal", "down", 0.0),
        ("emulsion", 30.0, "horizontal", "up", 0.7),
    ],
)
def test_plate_walls_exit_and_angles(material, thickness, end, flow, tilt):
    spec = WorldSpec(
        material=material,
        flow=flow,
        tilt_deg=tilt,
        px_per_d=24.0,
        wall=WallStyle(
            thickness=thickness, end=end, level=0.35 if material == "emulsion" else 0.6
        ),
        seed=1,
    )
    fit, truth, dw = _fit_errors(spec, w_over_d=1.2, angle_deg=40.0)
    assert fit.pixel_frame.flow == flow
    assert abs(fit.hopper.left_angle_deg - truth["left_angle_deg"]) < 0.2
    assert abs(fit.hopper.right_angle_deg - truth["right_angle_deg"]) < 0.2
    assert abs(dw) / truth["d"] <= 0.03
    # the fit's own uncertainty is finite and small against d
    assert 0 < fit.w_err < 0.1 * truth["d"]


def test_plate_end_model_is_the_blurred_polygon():
    """plate_end_cover equals a supersampled, Gaussian-blurred drawing of the plate end."""
    import cv2
    from skimage.draw import polygon

    from clogkit.vision.hopper_fit import plate_end_cover

    ss, half = 8, 24.0  # sub-pixels per px, half-size of the patch (px)
    n = int(2 * half * ss)
    for theta_deg, thickness, sigma in ((90.0, 50.0, 0.8), (34.0, 50.0, 1.2), (22.0, 2.5, 0.7)):
        th = math.radians(theta_deg)
        # local frame: a along the edge (beyond the tip > 0), b into the plate
        far = 200.0
        end_dir = np.array([-math.cos(th), math.sin(th)])
        # the band 0 < b < thickness, cut by the end line through the tip
        hit = end_dir * (thickness / math.sin(th))
        poly = np.array([[0.0, 0.0], [-far, 0.0], [-far, thickness], hit])
        img = np.zeros((n, n), np.float32)
        p = (poly + half) * ss - 0.5
        rr, cc = polygon(p[:, 1], p[:, 0], img.shape)
        img[rr, cc] = 1.0
        img = cv2.GaussianBlur(img, (0, 0), sigma * ss)
        cover = cv2.resize(img, (int(2 * half), int(2 * half)), interpolation=cv2.INTER_AREA)
        centres = np.arange(int(2 * half)) + 0.5 - half
        bb, aa = np.meshgrid(centres, centres, indexing="ij")
        # pixel area adds a box of 1 px: variance 1/12 on top of the blur
        model = plate_end_cover(aa, bb, th, math.sqrt(sigma**2 + 1 / 12), thickness)
        inner = (np.abs(aa) < 12) & (np.abs(bb) < 12)
        assert np.max(np.abs(model - cover)[inner]) < 0.01, theta_deg


@pytest.mark.parametrize("end", ["square", "horizontal", "bevelled", "rounded"])
@pytest.mark.parametrize("thickness", [2.5, 20.0])
def test_exit_tips_of_every_end_shape(end, thickness):
    """Each tip where the wall's inner edge ends: w/d within 0.03 and each tip within
    0.5 px, on every end shape, thin lines and plates (d = 16 px, an empty still)."""
    spec = WorldSpec(
        material="emulsion",
        flow="down" if thickness > 5 else "up",
        px_per_d=16.0,
        wall=WallStyle(thickness=thickness, end=end, level=0.35),
        seed=7,
    )
    fit, truth, dw = _fit_errors(spec, w_over_d=1.5, angle_deg=34.0)
    assert abs(dw) / truth["d"] <= 0.03
    for got, want in (
        (fit.left_corner, truth["exit_left_px"]),
        (fit.right_corner, truth["exit_right_px"]),
    ):
        assert math.dist(got, want) < 0.5


@pytest.mark.parametrize(
    ("r", "dx", "dy"), [(2.0, 0.0, 0.0), (3.0, -2.0, -2.0), (3.0, -1.0, -3.0)]
)
def test_a_particle_on_the_tip_does_not_abort_the_plate_fit(r, dx, dy):
    """A particle resting on a tip leaves the 5.5 px check window of the tip fit too few
    clean pixels, but not the 8 px window the tip is fitted on: the check is skipped and
    the tip still found (it raised "too few clean pixels around a wall tip" before,
    which a video's analysis reported as "no hopper in view")."""
    import pandas as pd

    from clogkit.vision.hopper_fit import fit_plate_walls

    spec = WorldSpec(
        material="emulsion",
        flow="down",
        px_per_d=16.0,
        wall=WallStyle(thickness=14.0, end="square", level=0.35),
        seed=3,
    )
    img, truth = empty_hopper_image(spec, w_over_d=1.5, angle_deg=34.0)
    x, y = truth["exit_right_px"]
    bead = pd.DataFrame({"frame": [0], "x": [x + dx], "y": [y + dy], "r": [r]})
    fit = fit_plate_walls(img, detections=bead)
    assert abs(fit.exit_width - truth["w"]) < 0.5
    assert math.dist(fit.right_corner, truth["exit_right_px"]) < 0.5
    assert np.isfinite(fit.w_err) and fit.w_err > 0


@pytest.mark.parametrize(
    ("w_err", "kept"), [(5.0, "first"), (0.01, "refit"), (float("nan"), "refit")]
)
def test_refit_on_clear_frames_is_kept_only_if_no_less_certain(monkeypatch, w_err, kept):
    """The hopper refitted on the frames whose exit is clear replaces the first fit only
    if it is the same hopper and its w_err is not larger (fewer frames can leave a tip
    to a circle the background holds at a plate's end, which the fit's w_err shows); a
    fit without an error model (NaN) does not block it."""
    import dataclasses

    import pandas as pd

    import clogkit.vision.analyze as analyze
    import clogkit.vision.hopper_fit as hopper_fit

    spec = WorldSpec(
        material="emulsion", px_per_d=16.0, wall=WallStyle(thickness=14.0, level=0.35), seed=3
    )
    img, _ = empty_hopper_image(spec, w_over_d=1.5, angle_deg=34.0)
    first = fit_hopper(img)
    refit = dataclasses.replace(first, w_err=w_err)
    monkeypatch.setattr(hopper_fit, "exit_clear_frames", lambda *a, **k: np.array([1]))
    monkeypatch.setattr(hopper_fit, "masked_static_image", lambda frames, *a, **k: frames[1])
    monkeypatch.setattr(hopper_fit, "fit_hopper", lambda *a, **k: refit)
    monkeypatch.setattr(analyze, "_static_detections", lambda *a, **k: None)
    dets = pd.DataFrame({"frame": [0, 1], "x": [10.0, 12.0], "y": [10.0, 12.0], "r": [8.0, 8.0]})
    options = analyze.AnalyzeOptions()
    still = analyze.still_frames(options, None)
    out = analyze._refit_on_clear_frames(
        [img, img], dets, first, None, options, img.dtype, None, still
    )
    assert out is (first if kept == "first" else refit)


@pytest.mark.parametrize(
    ("end", "glare", "shadow", "flow"),
    [("rounded", 0.3, 0.0, "up"), ("horizontal", 0.3, 0.0, "down"), ("square", 0.0, 0.25, "up")],
)
def test_w_err_covers_glare_and_shadow(end, glare, shadow, flow):
    """Light along the wall face moves the tips; w_err (fit + model check) says so."""
    spec = WorldSpec(
        material="hydrogel",
        flow=flow,
        px_per_d=16.0,
        wall=WallStyle(thickness=8.0, end=end, level=0.6, glare=glare, shadow=shadow),
        seed=6,
    )
    fit, truth, dw = _fit_errors(spec, w_over_d=2.5, angle_deg=45.0)
    assert abs(dw) <= 3.0 * fit.w_err
    assert fit.w_err < 0.15 * truth["d"]


@pytest.mark.parametrize(("flow", "tilt"), [("down", 0.7), ("up", -1.0)])
def test_camera_tilt_is_the_funnel_axis_tilt(flow, tilt):
    """A symmetric hopper seen by a tilted camera: the walls' bisector gives the tilt."""
    spec = WorldSpec(
        material="emulsion",
        flow=flow,
        tilt_deg=tilt,
        wall=WallStyle(thickness=8.0, end="horizontal"),
        seed=2,
    )
    fit, _, _ = _fit_errors(spec, w_over_d=1.5, angle_deg=40.0)
    assert abs(fit.axis_tilt_deg - tilt) < 0.05
    assert abs(fit.exit_tilt_deg - tilt) < 1.0
    # to the hopper's own horizontal both walls are at the design angle again
    sign = 1.0 if flow == "down" else -1.0
    assert abs(fit.hopper.left_angle_deg + sign * fit.axis_tilt_deg - 40.0) < 0.05
    assert abs(fit.hopper.right_angle_deg - sign * fit.axis_tilt_deg - 40.0) < 0.05


@pytest.mark.slow
def test_every_end_shape_keeps_the_angles():
    """Whatever the end shape, glare or shadow, both wall angles within 0.2 degrees."""
    for end in ("square", "horizontal", "bevelled", "rounded"):
        for glare, shadow in ((0.3, 0.0), (0.0, 0.25)):
            spec = WorldSpec(
                material="hydrogel",
                wall=WallStyle(thickness=20.0, end=end, level=0.6, glare=glare, shadow=shadow),
                seed=3,
            )
            fit, truth, _ = _fit_errors(spec, w_over_d=1.5, angle_deg=34.0)
            assert abs(fit.hopper.left_angle_deg - truth["left_angle_deg"]) < 0.2, end
            assert abs(fit.hopper.right_angle_deg - truth["right_angle_deg"]) < 0.2, end


def test_world_truth_is_exact_geometry():
    """The world's truth: tips at the view's image of the exit corners, w = their gap."""
    spec = WorldSpec(tilt_deg=0.8, wall=WallStyle(thickness=10.0, end="bevelled"), seed=0)
    _, truth = empty_hopper_image(spec, w_over_d=1.0, angle_deg=45.0)
    (xl, yl), (xr, yr) = truth["exit_left_px"], truth["exit_right_px"]
    assert math.hypot(xr - xl, yr - yl) == pytest.approx(truth["w"], abs=1e-9)
    # a counter-clockwise tilt raises the right tip and turns both walls with it
    assert yr < yl
    assert truth["left_angle_deg"] == pytest.approx(44.2, abs=1e-9)
    assert truth["right_angle_deg"] == pytest.approx(45.8, abs=1e-9)


@pytest.fixture(scope="module")
def square_run():
    return simulate_trial(0.8, n=60, g=0.1, angle_deg=34.0, seed=5)


def _analyse(path):
    from clogkit.io.video import open_video
    from clogkit.vision.analyze import AnalyzeOptions, analyze_video

    with open_video(path) as frames:
        _, result, rows = analyze_video(frames, path, options=AnalyzeOptions(), trial_prefix="t")
    return result, max(rows, key=lambda r: r["n_initial"])


@pytest.mark.xdist_group("hopper_world_square_run")
def test_ffv1_and_h264_copies_agree(square_run, tmp_path):
    """The same trial as FFV1 and as H.264: w/d within 0.01, angles within 0.2 deg."""
    rows = {}
    for codec, name in (("FFV1", "t.avi"), ("H264", "t.mp4")):
        spec = WorldSpec(
            material="emulsion",
            flow="down",
            wall=WallStyle(thickness=3.0, end="square", level=0.25),
            codec=codec,
            quality=20,
            seed=4,
        )
        video = render_trial(square_run, spec, tmp_path / name)
        _, rows[codec] = _analyse(video.path)
    a, b = rows["FFV1"], rows["H264"]
    assert abs(a["w_over_d"] - b["w_over_d"]) <= 0.01
    assert abs(a["left_angle_deg"] - b["left_angle_deg"]) <= 0.2
    assert abs(a["right_angle_deg"] - b["right_angle_deg"]) <= 0.2
    truth = video.truth["trial"]
    assert a["outcome"] == truth["outcome"] == b["outcome"]
    assert a["geometry"] == "auto" and np.isfinite(a["w_err"])


def test_hopper_on_a_flowing_video_masks_its_particles(tmp_path, capsys):
    """``clogkit hopper VIDEO`` fits the geometry as ``analyze`` does, on the frames with
    their detected particles masked out. The plain median of a flowing video keeps a
    trace of the particles that pass the exit: on the sample ``emulsion_drained.mp4``
    (w 32.00 px) it gave 31.70 px (and ± 0.07 px, which does not cover it); masked,
    31.96 ± 0.10. A video without particles is fitted on its median, as before."""
    import tomllib

    import clogkit as ck
    from clogkit.io.video import open_video, write_video

    video = ck.data.video_path("emulsion_drained")
    truth_w = ck.data.truth("emulsion_drained")["trial"]["w"]
    out = tmp_path / "hopper.toml"
    assert main(["hopper", str(video), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "particles masked out" in printed
    stored = tomllib.loads(out.read_text())["hopper"]
    assert abs(stored["exit_width_px"] - truth_w) <= 0.15
    assert abs(stored["exit_width_px"] - truth_w) <= 3.0 * stored["w_err_px"]
    with open_video(video) as frames:
        last = np.asarray(frames[len(frames) - 1])  # the drained, empty hopper
    write_video(tmp_path / "empty.avi", [last] * 5, fps=10.0, codec="FFV1")
    assert main(["hopper", str(tmp_path / "empty.avi"), "--out", str(out)]) == 0
    assert "the median of 5 frames (no particles found in any frame)" in capsys.readouterr().out
    assert abs(tomllib.loads(out.read_text())["hopper"]["exit_width_px"] - truth_w) <= 0.15


@pytest.mark.xdist_group("hopper_world_square_run")
def test_hopper_file_round_trip(square_run, tmp_path, capsys):
    """clogkit hopper on the empty view -> hopper.toml -> clogkit analyze --hopper."""
    from clogkit.io.video import write_image

    spec = WorldSpec(material="emulsion", wall=WallStyle(thickness=3.0, end="square"), seed=6)
    video = render_trial(square_run, spec, tmp_path / "trial.avi")
    write_image(tmp_path / "empty.png", video.empty_frame)
    assert (
        main(["hopper", str(tmp_path / "empty.png"), "--out", str(tmp_path / "hopper.toml")]) == 0
    )
    printed = capsys.readouterr().out
    assert "left wall" in printed and "exit" in printed
    assert (tmp_path / "hopper.png").is_file()
    import tomllib

    stored = tomllib.loads((tmp_path / "hopper.toml").read_text())["hopper"]
    truth = video.truth["trial"]
    assert abs(stored["exit_width_px"] - truth["w"]) / truth["d"] <= 0.03
    out = tmp_path / "out"
    status = main(
        [
            "analyze",
            str(video.path),
            "--hopper",
            str(tmp_path / "hopper.toml"),
            "--frames",
            "0:40",
            "--out",
            str(out),
            "--json",
        ],
    )
    assert status == 0
    row = json.loads(capsys.readouterr().out.strip().splitlines()[0])
    assert row["geometry"] == "file"
    assert row["hopper_file"].endswith("hopper.toml")
    assert row["frames"] == "0:40"
    assert row["w"] == pytest.approx(stored["exit_width_px"], abs=1e-3)
    assert row["outcome"] == truth["outcome"]
    meta = json.loads((out / "trials.csv.meta.json").read_text())
    assert "hopper.toml" in json.dumps(meta)
    # the per-trial files record that detection looked in the file geometry's chamber
    from clogkit.tables import read_provenance

    prov = read_provenance(next(out.rglob("detections.parquet")))
    chamber = json.dumps(prov)
    assert '"mask": "hopper chamber"' in chamber and '"detection_passes": 1' in chamber


@pytest.mark.xdist_group("hopper_world_square_run")
def test_folder_config_sets_hopper_frames_and_columns(square_run, tmp_path, capsys):
    from clogkit.io.video import write_image

    spec = WorldSpec(material="emulsion", wall=WallStyle(thickness=3.0, end="square"), seed=7)
    folder = tmp_path / "videos"
    folder.mkdir()
    video = render_trial(square_run, spec, folder / "run1.avi")
    write_image(tmp_path / "empty.png", video.empty_frame)
    overlay = str(tmp_path / "overlay.png")
    out = str(folder / "hopper.toml")
    assert main(["hopper", str(tmp_path / "empty.png"), "--out", out, "--overlay", overlay]) == 0
    capsys.readouterr()
    (folder / "clogkit.toml").write_text(
        '[defaults]\nfluid = "water"\n\n["run1.avi"]\nhopper = "hopper.toml"\n'
        'frames = "2:40"\ntilt_deg = 3.0\n'
    )
    assert main(["analyze", str(folder), "--out", str(tmp_path / "o"), "--json"]) == 0
    row = json.loads(capsys.readouterr().out.strip().splitlines()[0])
    assert row["geometry"] == "file"
    assert row["frames"] == "2:40"
    assert row["config"].endswith("clogkit.toml")
    assert row["tilt_deg"] == 3.0 and row["fluid"] == "water"
    assert row["start_frame"] >= 2


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("[hopper]\nleft_tip = [1, 2]\n", "right_tip"),
        ("not toml [[[", "cannot be read as TOML"),
        (
            "[hopper]\nleft_tip = [10, 20]\nright_tip = [30, 20]\nleft_angle_deg = 34\n"
            'right_angle_deg = 34\nflow = "down"\nexit_width_px = 25\n',
            "disagrees with the tips",
        ),
        (
            "[hopper]\nleft_tip = [30, 20]\nright_tip = [10, 20]\nleft_angle_deg = 34\n"
            'right_angle_deg = 34\nflow = "down"\n',
            "right of left_tip",
        ),
        (
            "[hopper]\nleft_tip = [10, 20]\nright_tip = [30, 20]\nleft_angle_deg = 95\n"
            'right_angle_deg = 34\nflow = "down"\n',
            "left_angle_deg",
        ),
    ],
)
def test_bad_hopper_file_is_one_line_naming_it(tmp_path, capsys, text, words):
    bad = tmp_path / "hopper.toml"
    bad.write_text(text)
    still = tmp_path / "x.png"
    from clogkit.io.video import write_image

    write_image(still, np.full((64, 64), 128, np.uint8))
    status = main(["analyze", str(still), "--hopper", str(bad), "--out", str(tmp_path / "o")])
    assert status == 2
    err = capsys.readouterr().err
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert len(lines) == 1 and str(bad) in lines[0] and words in lines[0]
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_real_disc_video_is_tracked_and_has_no_hopper(tmp_path, capsys):
    """The real 60-frame disc packing: read, detected, linked; analyze says no hopper."""
    video = REAL / "discs.mp4"
    if not video.is_file():
        pytest.skip(f"real data not present: {video}")
    import pandas as pd

    from clogkit.io.video import open_video
    from clogkit.vision.detect import Detector
    from clogkit.vision.track import link

    with open_video(video) as frames:
        assert len(frames) == 60
        det = Detector(look="disk")
        det.calibrate(np.asarray(frames[0]))
        found = pd.concat([det(np.asarray(frames[i]), frame=i) for i in range(60)])
    assert found.groupby("frame").size().min() > 10
    tracks = link(found, 0.3 * det.settings.diameter, memory=2, predict=False)
    lengths = tracks.groupby("particle").size()
    # a dense packing barely moves: particles are followed through most of the video
    assert (lengths >= 40).sum() >= 10
    # analyze with the look that tracked them (the default picks the slower bead look
    # for colour video; the verdict is the hopper fit's, which masks either look's finds)
    assert main(["analyze", str(video), "--look", "disk", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "no hopper in view" in err and "discs.mp4" in err
    assert not (tmp_path / "o" / "trials.csv").exists()


# ---------------------------------------------------------------------------------------
# particles are looked for in the chamber only (the chamber mask of the fitted geometry)
# ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def bead_plate_video(tmp_path_factory):
    """validate's hydrogel_bevelled8_H264_up_w1.6_s16, shortened (FFV1, 10 frames): beads on
    textured 8 px plates whose box walls (side walls, lid) are in view."""
    run = simulate_trial(1.6, n=70, g=0.1, angle_deg=34.0, seed=16)
    spec = WorldSpec(
        material="hydrogel",
        flow="up",
        wall=WallStyle(thickness=8.0, end="bevelled", level=0.6, shadow=0.2),
        frames_moving=6,
        frames_still=4,
        seed=16,
    )
    return render_trial(run, spec, tmp_path_factory.mktemp("beads") / "beads.avi")


@pytest.mark.xdist_group("hopper_world_bead_plate_video")
def test_chamber_mask_keeps_every_particle_and_no_plate(bead_plate_video):
    from clogkit.vision.hopper_fit import chamber_mask, fit_box_walls, static_image

    frames = [np.asarray(f) for f in bead_plate_video.frames]
    static = np.clip(static_image(frames), 0, 255).astype(np.uint8)
    fit = fit_hopper(static)
    box = fit_box_walls(static, fit)
    assert len(box) == 3  # both side walls and the lid
    mask = chamber_mask(static.shape, fit, box=box)
    p = bead_plate_video.particles
    ij = np.rint(p[["y", "x"]].to_numpy()).astype(int)
    assert mask[ij[:, 0], ij[:, 1]].all()
    # of the plates (pixels darker than 80 % of the open view, 8 px thick), only the
    # pixel or two along the inner faces (the margin and the face's blur)
    grey = np.asarray(bead_plate_video.empty_frame, dtype=float).mean(axis=2)
    plate = grey < 0.8 * np.median(grey)
    assert (mask & plate).sum() < 0.2 * plate.sum()
    # without the box walls the side walls and lid stay in
    assert (chamber_mask(static.shape, fit) & plate).sum() > 0.5 * plate.sum()


@pytest.mark.xdist_group("hopper_world_bead_plate_video")
def test_bead_look_on_textured_plates_needs_the_chamber_mask(bead_plate_video):
    """Calibrated and run in the chamber region, the bead look sizes the first frame's
    beads (d within 5 %: -4 % on this one frame of an overlapping pile, the look's own
    limit, as is its recall ~0.9 here) and finds almost nothing but beads (>= 97 % of
    the detections within d/2 of a true centre);
    calibrated on the whole frame it sizes the 8 px box walls (d ~ 9 px for 16) and
    counts them."""
    from scipy.spatial import cKDTree

    from clogkit.vision.analyze import AnalyzeOptions, _chamber_region, _detect_one, _in_region
    from clogkit.vision.detect import Detector
    from clogkit.vision.hopper_fit import static_image

    frames = [np.asarray(f) for f in bead_plate_video.frames]
    static = np.clip(static_image(frames), 0, 255).astype(np.uint8)
    region = _chamber_region(static, fit_hopper(static), None)
    assert region.walls == 3
    truth = bead_plate_video.particles
    truth = truth[truth["frame"] == 0]
    d_true = bead_plate_video.truth["trial"]["d"]
    options = AnalyzeOptions()
    results = {}
    for name, reg in (("chamber", region), ("whole frame", None)):
        det = Detector(look="bead")
        det.calibrate(_in_region(frames[0], reg))
        found = _detect_one(det, frames[0], 0, options, reg)
        dist, _ = cKDTree(truth[["x", "y"]].to_numpy()).query(found[["x", "y"]].to_numpy())
        d = 2.0 * float(found.loc[~found["edge"], "r"].mean())
        results[name] = (len(found), d, float((dist < 0.5 * d_true).mean()))
    n, d, precision = results["chamber"]
    assert abs(d / d_true - 1) <= 0.05
    assert precision >= 0.97
    assert n >= 0.85 * len(truth)
    n, d, precision = results["whole frame"]
    assert abs(d / d_true - 1) > 0.2
    assert precision < 0.8


def test_h264_video_of_one_seed_is_the_same_bytes(tmp_path):
    """Every random thing takes a seed: the same frames written several times as H.264
    give the same file, as FFV1 and MJPG do, whatever the process's heap held before.

    Frames with structure (a lighting gradient, moving blobs, noise), and freed memory full
    of random bytes before each write: with x264's SIMD kernels this gave 5 different files
    of 6 (one encoder thread, 3 to 6 in each of four runs); the world writes with x264's
    plain C code.
    """
    import hashlib

    from clogkit.artificial.hopper_world import write_frames

    rng = np.random.default_rng(3)
    yy, xx = np.mgrid[0:160, 0:208]
    frames = []
    for k in range(10):
        img = 80 + 0.3 * xx + 0.2 * yy
        for j in range(12):
            cx, cy = (20 + 15 * j) % 190, (10 + 7 * k + 11 * j) % 150
            img = img + 90 * np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / 40.0)
        img = img + rng.normal(0, 3, img.shape)
        frames.append(np.clip(img, 0, 255).astype(np.uint8))
    spec = WorldSpec(codec="H264", quality=20, seed=1)
    digests = set()
    rng = np.random.default_rng(0)
    for k in range(6):
        junk = [
            rng.integers(0, 255, (160 + 16 * j, 208), dtype=np.uint8).copy() for j in range(40)
        ]
        del junk
        path = write_frames(tmp_path / f"v{k}.mp4", frames, spec)
        digests.add(hashlib.sha256(path.read_bytes()).hexdigest())
    assert len(digests) == 1


@pytest.mark.parametrize(
    ("thickness", "end", "free_angle"), [(3.0, "square", False), (20.0, "bevelled", True)]
)
def test_tip_takes_the_simplest_end_model_the_pixels_support(
    thickness, end, free_angle, monkeypatch
):
    """The end model of each tip (BIC): a square 3 px line keeps the square end (its free
    angle is not measured on an end face as short as the blur), a bevel needs its angle;
    either way each tip lies within 0.3 px of the true one."""
    import clogkit.vision.hopper_fit as hf

    chosen = []
    fit_tip = hf._fit_tip

    def spy(*args, **kwargs):
        out = fit_tip(*args, **kwargs)
        chosen.append(out[1])
        return out

    spec = WorldSpec(
        material="emulsion",
        px_per_d=16.0,
        wall=WallStyle(thickness=thickness, end=end, level=0.25),
        seed=2,
    )
    img, truth = empty_hopper_image(spec, w_over_d=1.3, angle_deg=34.0)
    monkeypatch.setattr(hf, "_fit_tip", spy)
    fit = fit_hopper(img)
    assert len(chosen) == 2
    for end_model in chosen:
        if free_angle:
            assert end_model["end_angle"] is None
        else:
            assert end_model["end_angle"] == pytest.approx(math.pi / 2)
    for got, want in (
        (fit.left_corner, truth["exit_left_px"]),
        (fit.right_corner, truth["exit_right_px"]),
    ):
        assert math.dist(got, want) < 0.3


@pytest.mark.slow
def test_w_err_covers_a_tip_that_a_masked_circle_hides(tmp_path):
    """validate's hydrogel_rounded16_MJPG_down_w1_s18 drawn with 80 moving frames instead
    of 26: a circle on the right plate's rounded end, found in most frames, is masked
    out of the fit as a resting particle and hides the true tip. The fit put the tip
    3.7 px off (w/d 0.748 for 0.997) with w_err 0.64 px. The covered stretch of the edge
    now counts in w_err (a tip anywhere in it), and w_err covers the error."""
    from clogkit.validate import PLATE_EXTRA, _plate_case

    case = next(c for c in PLATE_EXTRA if c[-1] == 18)
    _, path, truth, _ = _plate_case(case, tmp_path, seed=0, frames_moving=80)
    _, row = _analyse(path)
    w_true = truth["trial"]["w"]
    w = row["w_over_d"] * row["d"]
    assert abs(w - w_true) <= 2.0 * row["w_err"]
