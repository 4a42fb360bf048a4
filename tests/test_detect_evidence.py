"""The auto look's radius is measured sharp (:func:`clogkit.vision.looks.auto.sharpen`).

The rays that find and test a particle are smoothed in proportion to its radius; that
smoothing merges the edge's drop with a darkening shoulder inside the rim (and with a
neighbour's rise across a narrow gap) and pulls the edge inward. A synthetic row of
nearly touching disks (exact radii, anti-aliased, lightly blurred, noisy) shows the bias
and that the sharp measurement takes most of it away, without moving the centres.
"""

from __future__ import annotations

import numpy as np

from clogkit.vision.evidence import Pyramid, refine_at_scale
from clogkit.vision.looks.auto import sharpen


def _disk_row(radius: float, gap: float, n: int, *, seed: int, shoulder: float = 0.0):
    """Bright disks of ``radius`` px in a row, ``gap`` px apart, on a dark ground, each
    darkening by ``shoulder`` (a fraction of its brightness) over the outer 12 % of its
    radius, as a photoelastic disk's bevelled rim does: (image, centres x, centre y)."""
    import cv2

    rng = np.random.default_rng(seed)
    h = int(4 * radius)
    w = int(n * (2 * radius + gap) + 2 * radius)
    ss = 4  # supersampling of the rendering
    yy, xx = np.mgrid[0 : h * ss, 0 : w * ss]
    xx = (xx + 0.5) / ss - 0.5
    yy = (yy + 0.5) / ss - 0.5
    xs = radius + gap + radius + np.arange(n) * (2 * radius + gap) + rng.uniform(-0.5, 0.5, n)
    y0 = h / 2.0 - 0.3
    img = np.zeros(xx.shape, np.float32)
    for x0 in xs:
        rho = np.hypot(xx - x0, yy - y0)
        inside = rho <= radius
        fall = np.clip((rho[inside] / radius - 0.88) / 0.12, 0.0, 1.0)
        img[inside] = 1.0 - shoulder * fall
    img = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
    img = cv2.GaussianBlur(img, (0, 0), 1.0)
    img = img + rng.normal(0.0, 0.02, img.shape).astype(np.float32)
    return img.astype(np.float32), xs, y0


def test_sharp_radius_next_to_narrow_gaps():
    """Radius 50 px, gaps of 3 px, rims darkening by 25 %: the smoothed rays (σ 5.6 px)
    find the radii 2.5 % small; measured sharp (σ 2.0 px, ``SHARP_SMOOTHING`` r) 1.3 %
    small, the centres unchanged."""
    import pandas as pd

    radius = 50.0
    img, xs, y0 = _disk_row(radius, 3.0, 5, seed=3, shoulder=0.25)
    pyr = Pyramid(img, 1.5 * radius)
    start = np.full(len(xs), radius * 0.97)
    ev = refine_at_scale(pyr, xs + 0.8, np.full(len(xs), y0 - 0.6), start)
    inner = ev["r"][1:-1]  # the disks with a neighbour on both sides
    assert np.all(inner / radius - 1 < -0.02)  # the bias the sharp measurement removes
    df = pd.DataFrame({k: ev[k] for k in ("x", "y", "r", "seen", "snr")})
    out = sharpen(pyr, df)
    sharp = out["r"].to_numpy()[1:-1] / radius - 1
    assert np.all(np.abs(sharp) <= 0.015)
    assert np.all(np.abs(sharp) <= 0.6 * np.abs(inner / radius - 1))
    np.testing.assert_array_equal(out["x"].to_numpy(), df["x"].to_numpy())
    np.testing.assert_array_equal(out["y"].to_numpy(), df["y"].to_numpy())


def test_sharpen_leaves_circles_refined_at_least_smoothing():
    """A particle small enough to be refined at the least smoothing keeps its circle."""
    import pandas as pd

    img, xs, y0 = _disk_row(6.0, 3.0, 4, seed=4)
    pyr = Pyramid(img, 9.0)
    ev = refine_at_scale(pyr, xs, np.full(len(xs), y0), np.full(len(xs), 6.0))
    df = pd.DataFrame({k: ev[k] for k in ("x", "y", "r", "seen", "snr")})
    out = sharpen(pyr, df)
    np.testing.assert_array_equal(out["r"].to_numpy(), df["r"].to_numpy())


def test_spare_buffers_are_reused_and_change_nothing():
    """The scale space leaves its buffers for the pyramid's smoothed levels (memory
    already written, no page faults on a large frame): the candidates and the smoothed
    levels are the same values with and without them, and the pyramid writes into
    them."""
    from clogkit.vision.scale_space import scale_space_candidates

    img, _, _ = _disk_row(8.0, 3.0, 6, seed=4)
    plain = scale_space_candidates(img, (4.0, 16.0), polarity="both")
    spare = []
    reused = scale_space_candidates(img, (4.0, 16.0), polarity="both", spare=spare)
    assert plain.equals(reused)
    assert len(spare) == 4 and all(a.dtype == np.float32 and a.ndim == 1 for a in spare)
    buffers = list(spare)
    pyr = Pyramid(img, 24.0, spare=spare)
    ref = Pyramid(img, 24.0)
    for sigma in (0.7, 1.4, 2.8):
        got = pyr.smoothed(0, sigma)
        assert np.array_equal(got, ref.smoothed(0, sigma))
        assert any(np.shares_memory(got, b) for b in buffers)
    assert len(spare) == 1  # three of the four taken
