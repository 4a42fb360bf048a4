"""Hopper geometry against hand-computed cases."""

import math

import numpy as np
import pytest

from clogkit.errors import ParameterError
from clogkit.hopper import Hopper, PixelFrame, closest_point_on_segment

SQ2 = math.sqrt(2.0)


@pytest.fixture
def h45():
    # Exit from x=-1 to x=1, walls at 45° rising to y=10, box to y=15, lid.
    return Hopper(
        exit_width=2.0, wall_angle_deg=45.0, funnel_height=10.0, box_height=5.0, lid=True
    )


def test_segments_and_names(h45):
    np.testing.assert_allclose(
        h45.segments,
        [
            [-1, 0, -11, 10],
            [1, 0, 11, 10],
            [-11, 10, -11, 15],
            [11, 10, 11, 15],
            [-11, 15, 11, 15],
        ],
    )
    assert h45.segment_names == ("left_wall", "right_wall", "left_box", "right_box", "lid")
    np.testing.assert_allclose(
        h45.inward_normals,
        [[1 / SQ2, 1 / SQ2], [-1 / SQ2, 1 / SQ2], [1, 0], [-1, 0], [0, -1]],
        atol=1e-15,
    )


def test_distance_to_flat_stretch_of_both_walls(h45):
    # (0, 4): left wall line x + y + 1 = 0 -> distance 5/√2, foot at (-2.5, 1.5); mirror right.
    closest, dist = h45.closest_points([[0.0, 4.0]])
    np.testing.assert_allclose(dist[0, :2], [5 / SQ2, 5 / SQ2])
    np.testing.assert_allclose(closest[0, 0], [-2.5, 1.5])
    np.testing.assert_allclose(closest[0, 1], [2.5, 1.5])


def test_exit_corners_are_closest_below_the_wall(h45):
    # A point beside the exit, below the wall's foot: the corner (1, 0) is closest.
    closest, dist = h45.closest_points([[0.5, -0.5], [2.0, -2.0]])
    np.testing.assert_allclose(closest[0, 1], [1.0, 0.0])
    np.testing.assert_allclose(dist[0, 1], math.hypot(0.5, 0.5))
    np.testing.assert_allclose(closest[1, 1], [1.0, 0.0])
    np.testing.assert_allclose(dist[1, 1], math.hypot(1.0, 2.0))
    np.testing.assert_allclose(closest[0, 0], [-1.0, 0.0])
    np.testing.assert_allclose(dist[0, 0], math.hypot(1.5, 0.5))


def test_signed_distance_sign(h45):
    signed = h45.signed_distances([[0.0, 4.0], [-6.0, 2.0], [0.0, 16.0]])
    assert signed[0, 0] > 0 and signed[0, 1] > 0
    # (-6, 2) is outside the left wall: line x+y+1 = -3 -> distance 3/√2, negative.
    np.testing.assert_allclose(signed[1, 0], -3 / SQ2)
    assert signed[2, 4] == pytest.approx(-1.0)  # above the lid


def test_contains_and_passed_exit(h45):
    pts = [[0.0, 4.0], [-6.0, 2.0], [0.0, -0.1], [0.0, 14.9], [0.0, 15.1], [-10.5, 12.0]]
    np.testing.assert_array_equal(h45.contains(pts), [True, False, False, True, False, True])
    np.testing.assert_array_equal(h45.passed_exit(pts), [False, False, True, False, False, False])
    # With a clearance of 3 the point (0, 4) (5/√2 ≈ 3.54 from the walls) is still inside.
    np.testing.assert_array_equal(h45.contains([[0.0, 4.0]], radius=3.0), [True])
    np.testing.assert_array_equal(h45.contains([[0.0, 4.0]], radius=4.0), [False])


def test_cut_by_wall(h45):
    # (0, 4) is 5/√2 ≈ 3.54 from both walls; (-6, 2) lies outside the left wall; (0, -3)
    # is past the exit (never cut); (0, 14.5) is 0.5 below the lid.
    pts = [[0.0, 4.0], [0.0, 4.0], [-6.0, 2.0], [0.0, -3.0], [0.0, 14.5]]
    radius = [3.5, 3.6, 0.1, 5.0, 0.6]
    np.testing.assert_array_equal(h45.cut_by_wall(pts, radius), [False, True, True, False, True])
    # a tolerance lets a disk reach that far into the wall before it counts as cut
    np.testing.assert_array_equal(h45.cut_by_wall([[0.0, 4.0]], 3.6, tolerance=0.1), [False])
    assert h45.cut_by_wall(np.zeros((0, 2)), 1.0).shape == (0,)


def test_width_and_asymmetric_angles():
    h = Hopper(exit_width=3.0, wall_angle_deg=60.0, right_wall_angle_deg=30.0, funnel_height=6.0)
    expected = 3.0 + 2.0 / math.tan(math.radians(60)) + 2.0 / math.tan(math.radians(30))
    assert h.width_at(2.0) == pytest.approx(expected)
    assert h.mean_angle_deg == pytest.approx(45.0)
    left, right = h.x_limits_at(2.0)
    assert right - left == pytest.approx(expected)
    seg = h.segments
    assert math.degrees(math.atan2(seg[0, 3] - seg[0, 1], seg[0, 0] - seg[0, 2])) == pytest.approx(
        60
    )
    assert math.degrees(math.atan2(seg[1, 3] - seg[1, 1], seg[1, 2] - seg[1, 0])) == pytest.approx(
        30
    )


def test_scalar_kernel_matches_vectorised(h45):
    rng = np.random.default_rng(0)
    pts = rng.uniform(-12, 16, size=(50, 2))
    closest, dist = h45.closest_points(pts)
    for i, (px, py) in enumerate(pts):
        for k, (x0, y0, x1, y1) in enumerate(h45.segments):
            cx, cy, d = closest_point_on_segment(px, py, x0, y0, x1, y1)
            assert (cx, cy, d) == pytest.approx((*closest[i, k], dist[i, k]))


def test_scaled_keeps_angles(h45):
    s = h45.scaled(2.5)
    np.testing.assert_allclose(s.segments, h45.segments * 2.5)
    assert s.wall_angle_deg == h45.wall_angle_deg


@pytest.mark.parametrize(
    "kwargs",
    [
        {"exit_width": 0.0},
        {"exit_width": -1.0},
        {"exit_width": 1.0, "wall_angle_deg": 0.0},
        {"exit_width": 1.0, "wall_angle_deg": 95.0},
        {"exit_width": 1.0, "funnel_height": 0.0},
    ],
)
def test_bad_geometry_is_an_error(kwargs):
    with pytest.raises(ParameterError):
        Hopper(**kwargs)


@pytest.mark.parametrize("flow", ["down", "up"])
def test_pixel_frame_round_trip(flow):
    frame = PixelFrame(origin_px=(320.0, 200.0), px_per_unit=12.5, flow=flow)
    pts = np.array([[0.0, 0.0], [1.0, 2.0], [-3.0, 7.5]])
    px = frame.to_pixels(pts)
    np.testing.assert_allclose(frame.from_pixels(px), pts)
    # Upstream (+y) is image-up for flow down, image-down for flow up; x is kept.
    assert (px[1, 1] < 200.0) == (flow == "down")
    assert px[1, 0] == pytest.approx(332.5)
    assert frame.length_to_pixels(2.0) == pytest.approx(25.0)
    assert frame.length_from_pixels(25.0) == pytest.approx(2.0)


def test_pixel_frame_rejects_bad_flow():
    with pytest.raises(ParameterError, match="flow"):
        PixelFrame(origin_px=(0, 0), px_per_unit=1.0, flow="sideways")
