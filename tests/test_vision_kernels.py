"""The numba kernels that replace OpenCV/NumPy steps of the ``auto`` look (issue #13,
speed) give the same values as the steps they replace."""

from __future__ import annotations

import warnings

import cv2
import numpy as np
import pytest

from clogkit.vision.kernels import (
    _bilinear,
    edge_widths,
    greedy_no_clash,
    layer_maxima,
    ray_edges,
    row_nanmedian,
)


def _morphology_extrema(layer, thr, sign):
    """The scale space's former extrema: 3×3 dilate (erode), comparison, border off."""
    k = np.ones((3, 3), np.uint8)
    if sign > 0:
        m = (layer >= cv2.dilate(layer, k)) & (layer > thr)
    else:
        m = (layer <= cv2.erode(layer, k)) & (layer < -thr)
    m[0, :] = m[-1, :] = False
    m[:, 0] = m[:, -1] = False
    return np.nonzero(m)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_layer_maxima_is_the_morphological_extrema(seed, sign):
    rng = np.random.default_rng(seed)
    h, w = rng.integers(3, 120, 2)
    layer = cv2.GaussianBlur(rng.normal(size=(h, w)).astype(np.float32), (0, 0), 1.0)
    if seed % 2:
        layer = np.round(layer * 4) / 4  # plateaus: ties with neighbours
    thr = float(rng.uniform(0.0, 0.3))
    ii, jj = layer_maxima(layer, thr, sign)
    ri, rj = _morphology_extrema(layer, thr, sign)
    assert len(ri) > 0 or h < 8 or w < 8
    np.testing.assert_array_equal(ii, ri)
    np.testing.assert_array_equal(jj, rj)


@pytest.mark.parametrize("seed", range(8))
def test_row_nanmedian_is_numpy_nanmedian(seed):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(int(rng.integers(0, 30)), int(rng.integers(1, 40))))
    a[rng.random(a.shape) < rng.random()] = np.nan
    if seed % 2:
        a = np.round(a, 1)  # ties
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        ref = np.nanmedian(a, axis=1)
    np.testing.assert_array_equal(row_nanmedian(np.ascontiguousarray(a)), ref)


def _ray_edges_reference(img, xc, yc, r_lo, r_hi, n_rays, step):
    """Steepest drop along each ray, sampled sample by sample with the bounds-checked
    bilinear interpolation (the kernel samples rays inside the image without the checks)."""
    import math

    edge = np.full((len(xc), n_rays), np.nan)
    for p in range(len(xc)):
        m = int((r_hi[p] - r_lo[p]) / step) + 3
        for k in range(n_rays):
            theta = 2.0 * math.pi * k / n_rays
            c, s = math.cos(theta), math.sin(theta)
            prof = []
            for t in range(m):
                rad = r_lo[p] + (t - 1) * step
                prof.append(_bilinear.py_func(img, xc[p] + rad * c, yc[p] + rad * s))
            prof = np.array(prof)
            if np.isnan(prof).any():
                continue
            der = (prof[2:] - prof[:-2]) / (2.0 * step)
            ib = int(np.argmin(der)) + 1
            if der[ib - 1] >= 0.0 or ib < 2 or ib > m - 3:
                continue
            a, b, cc = der[ib - 2], der[ib - 1], der[ib]
            den = a - 2.0 * b + cc
            off = 0.0 if den == 0.0 else min(max(0.5 * (a - cc) / den, -0.5), 0.5)
            edge[p, k] = r_lo[p] + (ib + off - 1) * step
    return edge


def test_ray_edges_inside_and_across_the_border():
    """Rays wholly inside the frame and rays that leave it (nan) give the reference's
    edges exactly."""
    rng = np.random.default_rng(3)
    img = cv2.GaussianBlur(rng.random((90, 120)).astype(np.float32), (0, 0), 1.5)
    n = 40
    xc, yc = rng.uniform(-5, 125, n), rng.uniform(-5, 95, n)
    r_lo, r_hi = rng.uniform(2, 6, n), rng.uniform(8, 20, n)
    edge = ray_edges(img, xc, yc, r_lo, r_hi, 16, 0.5, False, 1.0)[0]
    ref = _ray_edges_reference(img, xc, yc, r_lo, r_hi, 16, 0.5)
    assert np.isnan(ref).any() and np.isfinite(ref).any()
    np.testing.assert_array_equal(edge, ref)
    # edge widths: every ray that leaves the frame is nan, the others finite or nan alike
    width = edge_widths(img, xc, yc, edge, 0.5, np.full(n, 3.0), 1.0)
    assert np.isnan(width[np.isnan(edge)]).all()


def test_greedy_no_clash_keeps_the_first_of_each_clash():
    # 0 clashes with 1, 1 with 2: in order 0, 1, 2 -> 0 and 2 kept; in order 1, 0, 2 -> 1
    owner = np.array([0, 1, 1, 2])
    other = np.array([1, 0, 2, 1])
    np.testing.assert_array_equal(
        greedy_no_clash(np.array([0, 1, 2]), owner, other, 3), [True, False, True]
    )
    np.testing.assert_array_equal(
        greedy_no_clash(np.array([1, 0, 2]), owner, other, 3), [False, True, False]
    )


@pytest.mark.parametrize("seed", range(6))
def test_median_nonnegative_is_numpy_median(seed):
    from clogkit.vision.kernels import median_nonnegative

    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 5000))
    a = np.abs(rng.normal(size=n) * 10.0 ** rng.uniform(-6, 3)).astype(np.float32)
    if seed % 2:
        a = np.round(a, 1).astype(np.float32)  # ties
        a[: n // 3] = 0.0
    ref = np.median(a)
    assert np.float32(median_nonnegative(a)) == ref
    a[n // 2] = np.nan
    assert np.isnan(median_nonnegative(a))


def test_noise_level_is_immerkaer_median():
    """noise_level (radix-select median) equals the Immerkær estimate with np.median,
    on a frame small enough for every response and one subsampled (> 4 M responses)."""
    from clogkit.vision.scale_space import noise_level

    k = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)
    rng = np.random.default_rng(1)
    for shape in ((300, 411), (2100, 2050)):
        img = rng.normal(0.5, 0.05, shape).astype(np.float32)
        core = np.abs(cv2.filter2D(img, cv2.CV_32F, k)[1:-1, 1:-1])
        if core.size > 4_000_000:
            core = core[::2, ::2]
        assert noise_level(img) == float(np.median(core) / (0.6745 * 6.0))
