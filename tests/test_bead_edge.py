"""The bead look's edge on analytic blurred beads of known radius (issue #14).

A flat bead (one level inside, another outside) seen through a Gaussian blur of sigma
``s`` is a blurred disk. Along a radius its profile is, to first order, the blurred
step, whose steepest drop (like its half-level crossing) is the true edge, moved inward
by the rim's curvature by ``s**2 / (2 r)``. ``s`` is every blur the rays see: the
optics, the look's ray smoothing (:data:`~clogkit.vision.looks.bead.BEAD_RAY_SMOOTHING`),
the pixel's box (1/12 px², the anti-aliased drawing) and the bilinear sampling of the
rays (1/12 px²).

So an isolated bead is sized ``s**2 / (2 r)`` inside its radius, whatever its size,
contrast or blur: that is the first test, and the steepest-drop edge meets it (the mean
of 9 beads within 0.01 px of the prediction, which ranges from -0.03 to -0.15 px here).

The second is what issue #14 left open: a neighbour's edge of the opposite sense within
about two ``s`` (the dark gap of two beads nearly touching, the bright lens of two
overlapping) adds its own blurred slope to the bead's, and the steepest drop moves by
about ``w exp(-w**2 / (2 s**2))`` for a gap or lens ``w`` px wide (inward beside a gap,
outward beside a lens). A bead ringed by six others 0.8 px away is sized 0.38 px small
(0.06 px of it the curvature term); one ringed by six that overlap it by 1.6 px is not
found. The bead look does not model its neighbours' edges yet, so those cases fail
today (``xfail``, strict: a fix makes them pass and must remove the mark).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from clogkit.vision.detect import Detector
from clogkit.vision.looks.bead import BEAD_RAY_SMOOTHING

#: Allowance of the mean over a few beads, px: the parabolic vertex of a derivative sampled
#: every 0.5 px on a noise-free float image, and the second-order curvature term.
MEAN_TOLERANCE = 0.02
#: Allowance of one bead, px: the anti-aliased drawing (coverage ``r - d + 1/2``) is exact
#: only for a straight edge, so each bead's rim is off by a pixel-phase term of its own.
BEAD_TOLERANCE = 0.1


def _beads(xs, ys, r, *, transmission, blur, shape):
    """Float grey image of flat beads (multiplicative, as absorbing beads) on 1.0; ``r``
    one radius or one per bead."""
    import cv2

    h, w = shape
    jj, ii = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    img = np.ones(shape)
    for x, y, rk in zip(xs, ys, np.broadcast_to(np.asarray(r, dtype=float), np.shape(xs))):
        cover = np.clip(rk - np.hypot(jj - x, ii - y) + 0.5, 0.0, 1.0)
        img *= 1.0 - (1.0 - transmission) * cover
    img = img.astype(np.float32)
    return cv2.GaussianBlur(img, (0, 0), blur) if blur > 0 else img


def _total_blur2(blur: float, r: float) -> float:
    ray = float(np.clip(r * BEAD_RAY_SMOOTHING, 0.4, 2.0))
    return blur**2 + ray**2 + 1.0 / 12.0 + 1.0 / 12.0


def _sized(img, r, xs, ys):
    found = Detector(look="bead", diameter=2.0 * r)(img)
    out = []
    for x, y in zip(xs, ys):
        d = np.hypot(found["x"] - x, found["y"] - y)
        k = int(np.argmin(d.to_numpy())) if len(found) else -1
        out.append(float(found["r"].iloc[k]) if k >= 0 and d.iloc[k] < 0.25 * r else np.nan)
    return np.array(out)


@pytest.mark.parametrize("r", [6.0, 8.0, 12.0])
@pytest.mark.parametrize("blur", [0.5, 0.8, 1.2])
@pytest.mark.parametrize("transmission", [0.4, 0.75])
def test_isolated_bead_edge_within_curvature_bias(r, blur, transmission):
    rng = np.random.default_rng(int(10 * r + 100 * blur))
    pitch = 3.2 * r
    xs, ys = np.meshgrid(np.arange(3) * pitch + 2 * r, np.arange(3) * pitch + 2 * r)
    xs = xs.ravel() + rng.uniform(-0.5, 0.5, 9)
    ys = ys.ravel() + rng.uniform(-0.5, 0.5, 9)
    size = int(math.ceil(2 * pitch + 4 * r))
    img = _beads(xs, ys, r, transmission=transmission, blur=blur, shape=(size, size))
    bias = _sized(img, r, xs, ys) - r
    curvature = -_total_blur2(blur, r) / (2.0 * r)
    assert np.isfinite(bias).all()
    assert abs(bias.mean() - curvature) <= MEAN_TOLERANCE
    assert np.abs(bias - curvature).max() <= BEAD_TOLERANCE


@pytest.mark.xfail(
    strict=True,
    raises=AssertionError,
    reason="issue #14: a neighbour's blurred edge within ~2 sigma (gap or lens) moves the "
    "steepest drop; the bead look does not model its neighbours' edges",
)
@pytest.mark.parametrize("contact", [1.05, 0.9])
def test_surrounded_bead_edge_within_curvature_bias(contact):
    r, blur = 8.0, 0.8
    step = contact * 2.0 * r
    angles = np.arange(6) * math.pi / 3
    cx = cy = 40.0
    # the surrounded bead and its six neighbours, and four free beads beside them
    xs = np.concatenate([[cx], cx + step * np.cos(angles), [100.0, 130.0, 100.0, 130.0]])
    ys = np.concatenate([[cy], cy + step * np.sin(angles), [25.0, 25.0, 55.0, 55.0]])
    img = _beads(xs, ys, r, transmission=0.6, blur=blur, shape=(80, 150))
    bias = _sized(img, r, xs[:1], ys[:1])[0] - r  # nan: the surrounded bead not found
    curvature = -_total_blur2(blur, r) / (2.0 * r)
    assert abs(bias - curvature) <= BEAD_TOLERANCE
