"""Renderer: disks land where the truth says, both looks, options behave."""

import json

import numpy as np
import pandas as pd
import pytest

from clogkit.errors import ParameterError
from clogkit.io.video import open_video
from clogkit.sim.model import SimParams
from clogkit.sim.render import RenderOptions, render_frames, render_run, truth_path
from clogkit.sim.run import SimResult


def fake_run(n_frames=6):
    """Three droplets falling down a w/d = 0.6 hopper, then stuck; a fourth leaves at once."""
    params = SimParams(g=0.1, w_over_d=0.6, n=3, seed=0)
    hopper = params.hopper()
    rows = []
    for k in range(n_frames):
        t = 10.0 * k
        drop = max(0.0, 6.0 - 1.5 * k)
        for p, (x, y) in enumerate([(0.0, 1.0 + drop), (-2.5, 3.5 + drop), (2.5, 3.5 + drop)]):
            rows.append({"t": t, "particle": p, "x": x, "y": y, "vx": 0.0, "vy": 0.0, "r": 1.0})
        if k < 2:  # passes the exit between frames 0 and 1, then is removed
            rows.append(
                {
                    "t": t,
                    "particle": 3,
                    "x": 0.0,
                    "y": 0.5 - 1.5 * k,
                    "vx": 0.0,
                    "vy": 0.0,
                    "r": 0.5,
                }
            )
    trajectory = pd.DataFrame(rows)
    last = trajectory[trajectory["t"] == trajectory["t"].max()]
    final = last.assign(in_hopper=True, in_arch=last["particle"] == 0)[
        ["particle", "x", "y", "r", "vx", "vy", "in_hopper", "in_arch"]
    ]
    row = {
        "trial": "fake",
        "outcome": "clogged",
        "clogged": True,
        "arch_size": 1,
        "n_initial": 3,
        "d": 2.0,
        "d_std": 0.0,
        "w": 1.2,
        "hopper_angle_deg": 34.0,
    }
    return SimResult(
        params=params,
        hopper=hopper,
        trial_row=row,
        final=final,
        contacts=pd.DataFrame(),
        speeds=pd.DataFrame(),
        trajectory=trajectory,
    )


@pytest.mark.parametrize("material", ["emulsion", "hydrogel"])
@pytest.mark.parametrize("flow", ["up", "down"])
def test_disks_are_drawn_at_the_true_positions(material, flow):
    run = fake_run()
    options = RenderOptions(
        material=material, flow=flow, noise=0, blur=0, illumination=0, px_per_d=20
    )
    frames = list(render_frames(run.trajectory, run.hopper, options))
    assert len(frames) == 6
    image, truth = frames[-1]
    assert len(frames[0][1]) == 4
    assert image.ndim == (2 if material == "emulsion" else 3)
    assert image.shape[0] % 2 == 0 and image.shape[1] % 2 == 0
    assert len(truth) == 3 and truth["in_view"].all() and not truth["wall"].any()
    np.testing.assert_allclose(truth["r"], 10.0)
    grey = image if image.ndim == 2 else image[..., 1]
    background = np.median(grey)
    for x, y, r in truth[["x", "y", "r"]].to_numpy():
        centre = grey[int(round(y)), int(round(x))]
        outside = grey[int(round(y)), int(round(x + r + 3))]
        if material == "emulsion":
            assert centre > background + 50  # bright lens
            rim = grey[int(round(y)), int(round(x + r - 1))]
            assert rim < centre - 80  # dark rim
        else:
            assert abs(int(centre) - int(outside)) > 15  # tinted bead vs open chamber
    # Flow up: the exit (and the stuck droplet) is near the top of the image.
    stuck = truth.loc[truth["particle"] == 0, "y"].item()
    assert (stuck < image.shape[0] / 2) == (flow == "up")


def test_render_run_writes_video_and_truth(tmp_path):
    out = tmp_path / "trial.avi"
    truth = render_run(fake_run(), out, RenderOptions(material="emulsion", seed=3, tail_frames=2))
    with open_video(out) as video:
        # The hopper's count last changes at frame 1; two tail frames are kept.
        assert len(video) == truth["trial"]["n_frames"] == 4
        assert video.frame_shape == tuple(truth["render"]["shape"])
    saved = json.loads(truth_path(out).read_text())
    trial = saved["trial"]
    assert trial["clogged"] is True and trial["arch_size"] == 1
    assert trial["d"] == pytest.approx(16.0) and trial["w_over_d"] == pytest.approx(0.6)
    assert trial["n_initial"] == 4 and trial["n_remaining"] == 3
    assert trial["clog_frame"] == 1
    assert trial["source"] == "trial.avi"  # the video beside it, not this machine's path
    assert len(saved["frames"]) == 4 and saved["provenance"]["clogkit_version"]


def test_same_seed_same_video_and_options_change_it():
    run = fake_run(2)
    base = RenderOptions(material="hydrogel", seed=5)
    a = [f for f, _ in render_frames(run.trajectory, run.hopper, base)]
    b = [f for f, _ in render_frames(run.trajectory, run.hopper, base)]
    np.testing.assert_array_equal(a[1], b[1])
    other = RenderOptions(material="hydrogel", seed=6)
    c = [f for f, _ in render_frames(run.trajectory, run.hopper, other)]
    assert not np.array_equal(a[1], c[1])
    jpeg = RenderOptions(material="hydrogel", seed=5, jpeg_quality=30)
    d = [f for f, _ in render_frames(run.trajectory, run.hopper, jpeg)]
    assert 0 < np.abs(a[1].astype(int) - d[1].astype(int)).mean() < 10


@pytest.mark.parametrize(
    "kwargs",
    [
        {"material": "foam"},
        {"px_per_d": 1},
        {"noise": -1},
        {"noise": 3.0},  # grey levels, not a fraction of the range
        {"jpeg_quality": 0},
        {"flow": "left"},
        {"shape": (8, 8)},
    ],
)
def test_bad_options(kwargs):
    with pytest.raises(ParameterError):
        RenderOptions(**kwargs)


def test_the_old_option_names_still_work_with_a_warning():
    """style, size (W, H), noise_sd (grey levels), blur_sigma: one release, deprecated."""
    with pytest.warns(DeprecationWarning) as record:
        old = RenderOptions(style="hydrogel", size=(64, 48), noise_sd=6.0, blur_sigma=0.5)
    assert sorted(str(w.message).split()[0] for w in record) == [
        "blur_sigma",
        "noise_sd",
        "size",
        "style",
    ]
    assert old == RenderOptions(material="hydrogel", shape=(48, 64), noise=6 / 255, blur=0.5)
    with pytest.raises(ParameterError, match="style is the old name of material"):
        RenderOptions(style="hydrogel", material="emulsion")


def test_shape_is_the_frame_shape():
    run = fake_run()
    options = RenderOptions(shape=(48, 64), noise=0)
    image, _ = next(render_frames(run.trajectory, run.hopper, options))
    assert image.shape == (48, 64)


def test_a_view_is_a_frame_and_a_shape_and_the_old_tuple_still_works():
    from clogkit.sim.render import View, view_for

    run = fake_run()
    options = RenderOptions(noise=0)
    view = view_for(run.trajectory, run.hopper, options)
    assert isinstance(view, View) and len(view.shape) == 2
    new, _ = next(render_frames(run.trajectory, run.hopper, options, view=view))
    assert new.shape[:2] == view.shape
    height, width = view.shape
    with pytest.warns(DeprecationWarning, match="view=View"):
        old, _ = next(
            render_frames(run.trajectory, run.hopper, options, view=(view.frame, (width, height)))
        )
    np.testing.assert_array_equal(old, new)


def test_walls_are_drawn_at_their_true_positions():
    """Walls are area-weighted: a pixel row's summed openness is the chamber's width there."""
    from clogkit.sim.render import view_for

    run = fake_run(1)
    options = RenderOptions(
        material="emulsion", noise=0, blur=0, illumination=0, px_per_d=20, flow="down"
    )
    frame_map, _ = view_for(run.trajectory, run.hopper, options)
    empty = run.trajectory.iloc[:0]
    image, _ = next(
        render_frames(
            empty,
            run.hopper,
            options,
            times=[0.0],
            view=view_for(run.trajectory, run.hopper, options),
        )
    )
    scale = frame_map.px_per_unit
    exit_y_px = frame_map.origin_px[1]
    cot = 1.0 / np.tan(np.radians(run.hopper.wall_angle_deg))
    for k in (2, 3, 7):
        row_index = int(np.floor(exit_y_px)) - k
        height_px = exit_y_px - row_index  # row centre above the exit line, px
        openness = (image[row_index].astype(float) - 45.0) / (128.0 - 45.0)
        expected = run.hopper.exit_width * scale + 2.0 * height_px * cot
        # 4x4 subsampling and 8-bit grey levels: within 0.15 px (the old bug was 1.5 px).
        assert openness.sum() == pytest.approx(expected, abs=0.15)


def test_tail_frames_show_the_final_state():
    """A clogged run stopped at the clog ends on the pile at rest; a drained one on an
    empty hopper."""
    from clogkit.hopper import Hopper
    from clogkit.sim.render import frame_times

    hopper = Hopper(exit_width=1.2, wall_angle_deg=34.0, funnel_height=6.0)

    def trajectory(final_count):
        rows = []
        for k, t in enumerate(np.arange(0.0, 2.01, 0.1)):
            for p in range(max(final_count, 20 - k)):
                rows.append(
                    {
                        "t": t,
                        "particle": p,
                        "x": 0.0,
                        "y": 0.5 + 0.25 * p,
                        "vx": 0.0,
                        "vy": -0.1,
                        "r": 0.5,
                    }
                )
        return pd.DataFrame(rows)

    clogged = trajectory(5)  # the count stops at 5 at t = 1.5; the run ends at t = 2
    times = frame_times(clogged, hopper, tail_frames=15, max_frames=30, clogged=True)
    assert set(times[-15:]) <= set(clogged["t"])  # real samples: the pile is drawn
    counts = clogged.groupby("t").size()
    assert all(counts[t] == 5 for t in times[-15:])
    drained = trajectory(0)[lambda df: df["t"] < 2.0 - 1e-9]  # none left after the end
    times = frame_times(drained, hopper, tail_frames=15, max_frames=30, clogged=False)
    assert any(t > drained["t"].max() for t in times[-15:])  # empty-chamber frames


def test_particle_squeezed_into_a_wall_is_not_in_view():
    # a disk whose centre sits 0.2 R from the left wall reaches 0.8 R into it
    run = fake_run()
    hopper = run.hopper
    left = hopper.segments[0]
    mid = 0.5 * (left[:2] + left[2:])
    inward = hopper.inward_normals[0]
    snap = pd.DataFrame(
        {
            "t": [0.0, 0.0],
            "particle": [0, 1],
            "x": [mid[0] + 0.2 * inward[0], 0.0],
            "y": [mid[1] + 0.2 * inward[1], 0.5 * hopper.funnel_height],
            "vx": 0.0,
            "vy": 0.0,
            "r": [1.0, 0.5],
        }
    )
    options = RenderOptions(material="hydrogel", noise=0, blur=0, px_per_d=20)
    _, truth = next(render_frames(snap, hopper, options))
    assert truth["wall"].tolist() == [True, False]
    assert truth["in_view"].tolist() == [False, True]


def test_render_and_validate_take_material_and_the_old_style_flag(tmp_path, capsys):
    from clogkit.cli._material import resolve_material
    from clogkit.cli.main import main
    from clogkit.errors import ClogkitWarning, ParameterError

    for command in ("render", "validate"):
        assert main([command, "--help"]) == 0
        shown = capsys.readouterr().out
        assert "--material [emulsion|hydrogel]" in shown and "--style" not in shown
    assert resolve_material("hydrogel", None) == "hydrogel"
    assert resolve_material(None, None) is None
    with pytest.warns(ClogkitWarning, match="--style is deprecated"):
        assert resolve_material(None, "hydrogel") == "hydrogel"
    with pytest.warns(ClogkitWarning):
        assert resolve_material((), ("emulsion", "hydrogel")) == ("emulsion", "hydrogel")
    with pytest.raises(ParameterError, match="--material hydrogel and --style emulsion"):
        resolve_material("hydrogel", "emulsion")
    args = ["render", str(tmp_path), "--material", "hydrogel", "--style", "emulsion"]
    assert main([*args, "--out", str(tmp_path / "v.avi")]) == 2
    assert "old name of --material" in capsys.readouterr().err
    assert not (tmp_path / "v.avi").exists()


def test_a_run_without_trajectory_is_refused_by_the_parameter_name(tmp_path):
    from dataclasses import replace

    from clogkit.errors import InputError

    run = replace(fake_run(), trajectory=None)
    with pytest.raises(InputError, match="trajectory_every") as caught:
        render_run(run, tmp_path / "x.avi", RenderOptions())
    assert "--" not in str(caught.value)


def test_the_render_noise_is_a_fraction_of_the_intensity_range():
    """Through RenderOptions.camera (clogkit.artificial.camera), noise alone adds its sd,
    a fraction of the full range, to the frame an ideal camera makes."""
    run = fake_run(2)
    ideal = RenderOptions(noise=0, blur=0, illumination=0, seed=1)
    noisy = RenderOptions(noise=0.02, blur=0, illumination=0, seed=1)
    a = next(render_frames(run.trajectory, run.hopper, ideal))[0].astype(float)
    b = next(render_frames(run.trajectory, run.hopper, noisy))[0].astype(float)
    interior = (a > 5) & (a < 250)  # where clipping cannot hide the noise
    assert np.std((b - a)[interior]) / 255 == pytest.approx(0.02, rel=0.05)
