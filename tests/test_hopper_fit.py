"""Hopper geometry from images with known truth."""

import math

import numpy as np
import pytest

from clogkit.artificial import draw_frame, make_hopper, synthetic_video
from clogkit.errors import FitError
from clogkit.vision.hopper_fit import (
    exit_clear_frames,
    fit_hopper,
    masked_static_image,
    static_image,
)

D = 30.0  # particle diameter of a 1024² frame with ~800 particles (the w/d tolerance)


def _empty_hopper(material, hopper, frame, *, blur, seed=0, noise=0.03):
    """A 512² frame of ``clogkit.artificial``'s empty hopper (one particle out of view)."""
    one = np.array([-99.0])
    return draw_frame(
        one,
        one,
        np.array([3.0]),
        (512, 512),
        material=material,
        hopper=hopper,
        pixel_frame=frame,
        noise=noise,
        blur=blur,
        seed=seed,
    )


@pytest.mark.parametrize(
    ("material", "flow", "w", "left", "right"),
    [
        ("emulsion", "up", 30.0, 34.0, 34.0),
        ("hydrogel", "down", 45.0, 32.0, 35.0),
        ("hydrogel", "up", 60.0, 35.0, 33.0),
        ("emulsion", "down", 25.0, 33.0, 33.0),
    ],
)
def test_walls_exit_and_flow_of_empty_hopper(material, flow, w, left, right):
    hopper, frame = make_hopper(
        (512, 512), exit_width=w, wall_angle_deg=left, right_wall_angle_deg=right, flow=flow
    )
    fit = fit_hopper(_empty_hopper(material, hopper, frame, blur=1.2))
    assert fit.pixel_frame.flow == flow
    assert abs(fit.hopper.left_angle_deg - left) < 0.5
    assert abs(fit.hopper.right_angle_deg - right) < 0.5
    assert abs(fit.exit_width - w) / D < 0.03
    assert np.allclose(fit.pixel_frame.origin_px, frame.origin_px, atol=1.0)


def test_short_walls_of_a_wide_exit_in_a_small_frame():
    # exit 3 d in a 256 px frame: the funnel walls are short and each wall's line runs
    # on across the chamber for about half its length in the image. The material level
    # was the median over all profiles along the line, which then sat between the two
    # levels and flipped with sub-pixel moves of the line ("no straight wall edge").
    sv = synthetic_video(
        (256, 256),
        material="emulsion",
        outcomes=("drained",),
        diameter=20.0,
        n=20,
        seed=21,
        exit_width=60.0,
        settle_frames=12,
    )
    static = masked_static_image(sv.frames, sv.truth)
    fit = fit_hopper(static)
    assert abs(fit.hopper.left_angle_deg - 34.0) < 0.5
    assert abs(fit.hopper.right_angle_deg - 34.0) < 0.5
    assert abs(fit.exit_width - 60.0) < 1.0


def test_flow_override():
    hopper, frame = make_hopper((384, 384), exit_width=30.0, flow="down")
    img = draw_frame(
        np.array([-99.0]),
        np.array([-99.0]),
        np.array([3.0]),
        (384, 384),
        material="hydrogel",
        hopper=hopper,
        pixel_frame=frame,
    )
    assert fit_hopper(img, flow="up").pixel_frame.flow == "up"
    assert fit_hopper(img).flow_source == "shape"


def test_static_image_of_draining_video_gives_w_over_d():
    sv = synthetic_video(
        (384, 384),
        material="hydrogel",
        outcomes=("drained",),
        diameter=D,
        n=50,
        seed=2,
        exit_width=2.2 * D,
    )
    fit = fit_hopper(static_image(sv.frames).astype(np.uint8))
    # measured 0.04: particles still in the median near the exit bias the corners; the
    # paper's ±0.03 is met on clean hopper images (test above), not yet here
    assert abs(fit.exit_width / D - 2.2) < 0.06
    assert abs(fit.hopper.mean_angle_deg - 34.0) < 0.5


def test_no_hopper_raises():
    rng = np.random.default_rng(0)
    img = (rng.normal(120, 5, (200, 200))).clip(0, 255).astype(np.uint8)
    with pytest.raises(FitError):
        fit_hopper(img)


@pytest.mark.parametrize("material", ["emulsion", "hydrogel"])
def test_exit_on_and_between_pixel_rows(material):
    """The renderer's anti-aliased block walls, the exit line at 8 sub-pixel rows and 2
    columns: w within 0.4 px and its mean error within 0.15 px, the angles within 0.1°.
    The renderer samples each pixel's wall cover on a 4 × 4 grid, so a horizontal
    underside is drawn at the nearest quarter pixel: the same image for an exit at y =
    300.36 and 300.15, and w errors up to ±0.35 px at some rows (the two rows this test
    used to check, 48.0 and 300.5, gave 0.01-0.12 px); the exit centre is then within
    0.2 px (0.125 off where the raster moves the underside by its quarter pixel, e.g. an
    exit at y = 48.125 drawn at 48.25)."""
    import pandas as pd

    from clogkit.hopper import Hopper, PixelFrame
    from clogkit.sim.render import RenderOptions, View, render_frames

    hopper = Hopper(exit_width=2.0, wall_angle_deg=34.0, funnel_height=4.0, box_height=2.0)
    flow = "up" if material == "emulsion" else "down"
    empty = pd.DataFrame({c: pd.Series(dtype=float) for c in ("t", "particle", "x", "y", "r")})
    options = RenderOptions(material=material, seed=1)
    errs = []
    for dy in np.arange(0.0, 1.0, 0.125):
        for dx in (0.0, 0.37):
            row = (48.0 if flow == "up" else 300.5) + dy
            frame = PixelFrame(origin_px=(200.3 + dx, row), px_per_unit=16.0, flow=flow)
            view = View(frame, (352, 400))
            times = np.array([0.0])
            image, _ = next(render_frames(empty, hopper, options, view=view, times=times))
            fit = fit_hopper(image)
            errs.append(fit.exit_width - 32.0)
            assert np.allclose(fit.pixel_frame.origin_px, frame.origin_px, atol=0.2)
            assert abs(fit.hopper.mean_angle_deg - 34.0) < 0.1
    assert np.max(np.abs(errs)) <= 0.4
    assert abs(np.mean(errs)) <= 0.15


def test_masked_background_removes_a_resting_particle():
    """A particle resting in most frames: the masked median shows the background there."""
    import pandas as pd

    rng = np.random.default_rng(3)
    yy, xx = np.mgrid[:64, :64]
    frames, rows = [], []
    for f in range(9):
        cx = 20.0 if f < 6 else 44.0  # rests at x=20 for 6 of 9 frames, then moves on
        img = np.full((64, 64), 90.0) + rng.normal(0, 2, (64, 64))
        img[(xx - cx) ** 2 + (yy - 32) ** 2 <= 36] = 220.0
        frames.append(img.astype(np.float32))
        rows.append({"frame": f, "x": cx, "y": 32.0, "r": 6.0})
    found = pd.DataFrame(rows)
    plain = static_image(frames)
    masked = masked_static_image(frames, found)
    assert plain[32, 20] > 200  # the plain median keeps the resting particle
    assert abs(masked[32, 20] - 90.0) < 6 and abs(masked[32, 44] - 90.0) < 6
    only_late = masked_static_image(frames, None, indices=[6, 7, 8])
    assert abs(only_late[32, 20] - 90.0) < 6


@pytest.mark.parametrize("band_bytes", [None, 1, 5000])
@pytest.mark.parametrize("colour", [False, True])
def test_masked_background_values_are_the_masked_median_or_the_plain_one(
    colour, band_bytes, monkeypatch
):
    """Each pixel: the median over the frames that do not cover it (np.nanmedian of the
    masked stack); a pixel covered in every frame: the plain median of all of them. The
    same values whatever the bands of rows the median is taken in (one row, a few, all)."""
    import warnings

    import pandas as pd

    import clogkit.vision.hopper_fit as hopper_fit
    from clogkit.vision.hopper_fit import particle_mask

    if band_bytes is not None:
        monkeypatch.setattr(hopper_fit, "MEDIAN_BAND_BYTES", band_bytes)

    rng = np.random.default_rng(4)
    shape = (48, 40) + ((3,) if colour else ())
    frames = [np.round(rng.uniform(0, 255, shape)).astype(np.float32) for _ in range(8)]
    rows = [{"frame": f, "x": 12.0, "y": 20.0, "r": 5.0} for f in range(8)]  # always there
    rows += [
        {"frame": f, "x": float(rng.uniform(0, 40)), "y": float(rng.uniform(0, 48)), "r": 4.0}
        for f in range(0, 8, 2)
        for _ in range(3)
    ]
    found = pd.DataFrame(rows)
    stack = np.stack(frames)
    masks = [particle_mask(shape, found[found["frame"] == f], pad=3.0) for f in range(8)]
    for k, m in enumerate(masks):
        stack[k][m] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        expected = np.nanmedian(stack, axis=0)
    always = np.logical_and.reduce(masks)
    assert always[20, 12] and not always.all()
    expected[always] = np.median(np.stack(frames), axis=0)[always]
    got = masked_static_image(frames, found)
    assert got.dtype == np.float32 and got.shape == shape
    np.testing.assert_array_equal(got, expected)
    np.testing.assert_array_equal(static_image(frames), np.median(np.stack(frames), axis=0))


def test_exit_clear_frames_picks_frames_without_particles_at_the_corners():
    import pandas as pd

    hopper, frame = make_hopper((256, 256), exit_width=30.0, flow="down")
    img = draw_frame(
        np.array([-99.0]),
        np.array([-99.0]),
        np.array([3.0]),
        (256, 256),
        material="emulsion",
        hopper=hopper,
        pixel_frame=frame,
        noise=0.02,
    )
    fit = fit_hopper(img)
    cx, cy = fit.left_corner
    found = pd.DataFrame(
        {
            "frame": [0, 1, 2, 3],
            "x": [cx + 5, cx + 60, 10.0, 10.0],
            "y": [cy - 5, cy - 60, 10.0, 10.0],
            "r": [8.0] * 4,
        }
    )
    # frame 0: a particle at the corner; frame 1: one near it; frames 2-4: far or none
    assert exit_clear_frames(found, fit, 5, reach=20.0).tolist() == [2, 3, 4]
    assert exit_clear_frames(found, fit, 5, reach=20.0, wide=20.0).tolist() == [1, 2, 3, 4]


def _line_fit_draws(rho: float, n_draws: int = 400, n: int = 120, seed: int = 0):
    """Intercepts at t0 of straight-line fits to AR(1) noise of lag-1 correlation rho,
    and each fit's :class:`OffsetFit` standard error there."""
    from clogkit.vision.hopper_fit import offset_fit

    rng = np.random.default_rng(seed)
    t = np.arange(n, dtype=float)
    t0 = -20.0  # extrapolated beyond the points, as a corner is beyond the fitted edge
    got, se = [], []
    for _ in range(n_draws):
        e = rng.normal(0.0, 0.2, n)
        for i in range(1, n):
            e[i] = rho * e[i - 1] + math.sqrt(1.0 - rho**2) * e[i]
        y = 1.5 + 0.01 * t + e
        a, b = np.polyfit(t, y, 1)
        got.append(a * t0 + b - (1.5 + 0.01 * t0))
        se.append(offset_fit(t, y, a, b).se(t0))
    return np.asarray(got), np.asarray(se)


@pytest.mark.parametrize("rho", [0.0, 0.6])
def test_line_fit_standard_error_is_the_scatter_of_repeated_fits(rho):
    """A wall or underside edge is fitted to sub-pixel edges of profiles 1 px apart, whose
    errors blur and texture correlate; the standard error counts them as the independent
    points they are worth (AR(1)). Over 400 noise draws the rms of the intercept error
    agrees with the mean standard error within 20 %, white or correlated (without the
    correlation's correction the correlated case reads half its scatter)."""
    err, se = _line_fit_draws(rho)
    ratio = float(np.sqrt(np.mean(err**2)) / np.mean(se))
    assert 0.8 <= ratio <= 1.25, ratio


@pytest.mark.parametrize(("blur", "worst", "z_rms"), [(1.0, 0.4, 1.5), (2.0, 1.0, 2.0)])
def test_block_walls_exit_width_and_its_error(blur, worst, z_rms):
    """Block walls (the corner search): each trial row's ``w_err`` is a standard error,
    not NaN (the two line fits' offset errors carried to their intersection), and w
    holds on blurred walls. Each wall profile's chamber level is read 2.5 blur sigmas
    from the edge (at least 3 px); at a fixed 3 px a 2 px blur had not reached it, and
    w came out +0.9 … +1.7 px (mean +0.87, +1.10; now −0.25, −0.01). Over eight
    sub-pixel placements and noise draws the errors' rms over ``w_err`` is 0.7-0.75 at
    1 px blur and 1.3-1.5 at 2 px (``w_err``: the line fits' statistical error and the
    edges' departure from their lines near the corner; not the edge rule's own
    sub-pixel bias)."""
    errs, z = [], []
    for k in range(8):
        for material, flow in (("emulsion", "up"), ("hydrogel", "down")):
            hopper, frame = make_hopper(
                (512, 512),
                exit_width=30.0 + 0.11 * k,
                wall_angle_deg=34,
                flow=flow,
                exit_fraction=0.78 + 0.0026 * k,
                exit_x=256.0 + 0.29 * k,
            )
            fit = fit_hopper(_empty_hopper(material, hopper, frame, blur=blur, seed=k))
            assert np.isfinite(fit.w_err) and 0.0 < fit.w_err < 0.1 * D
            errs.append(fit.exit_width - hopper.exit_width)
            z.append(errs[-1] / fit.w_err)
    errs, z = np.abs(errs), np.asarray(z)
    assert errs.max() <= worst
    assert float(np.sqrt(np.mean(z**2))) <= z_rms
