"""clogkit.vision.hough: the peaks of a line Hough transform, as scikit-image finds them
(the same peaks in the same order), from array reductions instead of one regionprops
object per local maximum."""

from __future__ import annotations

import numpy as np
import pytest
from skimage.transform import hough_line
from skimage.transform import hough_line_peaks as skimage_peaks

from clogkit.vision.hough import hough_line_peaks

THETAS = np.deg2rad(np.concatenate([np.arange(-78, -11.9, 0.25), np.arange(12, 78.1, 0.25)]))


def _same(a, b):
    return all(np.array_equal(x, y) and x.dtype == y.dtype for x, y in zip(a, b, strict=True))


@pytest.mark.parametrize("seed", range(10))
@pytest.mark.parametrize(
    "options",
    [
        {"num_peaks": 12, "min_distance": 9, "min_angle": 8},  # the hopper fit's walls
        {"num_peaks": 8, "min_distance": 5},
        {},
        {"threshold": 3, "min_distance": 2, "min_angle": 1},  # many peaks, wrap-around
    ],
)
def test_the_peaks_are_scikit_images(seed, options):
    rng = np.random.default_rng(seed)
    h, w = rng.integers(10, 240, 2)
    edges = rng.random((h, w)) < rng.uniform(0.002, 0.2)
    # a few lines as well, so that some peaks stand out of the texture
    for _ in range(int(rng.integers(0, 4))):
        t = np.linspace(0, 1, 400)
        x0, x1 = rng.uniform(0, w, 2)
        rows = np.clip((t * (h - 1)).astype(int), 0, h - 1)
        cols = np.clip((x0 + t * (x1 - x0)).astype(int), 0, w - 1)
        edges[rows, cols] = True
    theta = THETAS if seed % 2 else None
    hspace, angles, dists = hough_line(edges, theta=theta)
    assert _same(
        hough_line_peaks(hspace, angles, dists, **options),
        skimage_peaks(hspace, angles, dists, **options),
    )


def test_an_empty_accumulator_has_no_peaks():
    hspace, angles, dists = hough_line(np.zeros((20, 30), bool), theta=THETAS)
    assert _same(hough_line_peaks(hspace, angles, dists), skimage_peaks(hspace, angles, dists))
