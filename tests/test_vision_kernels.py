"""The numba kernels that replace OpenCV/NumPy steps of the ``auto`` look (issue #13,
speed) give the same values as the steps they replace."""

from __future__ import annotations

import warnings

import cv2
import numpy as np
import pytest

from clogkit.vision.kernels import (
    _bilinear,
    _kasa,
    drop_later_of_pairs,
    edge_widths,
    fit_circles,
    frame_nanmedian,
    greedy_no_clash,
    layer_extrema,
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
def test_layer_extrema_are_the_morphological_extrema(seed):
    """Both orientations' extrema in one pass: the sets (row-major) of a 3×3 dilate /
    erode, a comparison and np.nonzero."""
    rng = np.random.default_rng(seed)
    h, w = rng.integers(3, 120, 2)
    layer = cv2.GaussianBlur(rng.normal(size=(h, w)).astype(np.float32), (0, 0), 1.0)
    if seed % 2:
        layer = np.round(layer * 4) / 4  # plateaus: ties with neighbours
    thr = float(rng.uniform(0.0, 0.3))
    imax, jmax, imin, jmin = layer_extrema(layer, thr)
    for sign, (ii, jj) in ((1.0, (imax, jmax)), (-1.0, (imin, jmin))):
        ri, rj = _morphology_extrema(layer, thr, sign)
        assert len(ri) > 0 or h < 8 or w < 8
        np.testing.assert_array_equal(ii, ri)
        np.testing.assert_array_equal(jj, rj)


@pytest.mark.parametrize("seed", range(8))
def test_row_nanmedian_is_numpy_nanmedian(seed):
    rng = np.random.default_rng(seed)
    # rows up to the sorting network's 32 values and longer ones (selection)
    a = rng.normal(size=(int(rng.integers(0, 30)), int(rng.integers(1, 140))))
    a[rng.random(a.shape) < rng.random()] = np.nan
    if seed % 2:
        a = np.round(a, 1)  # ties
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        ref = np.nanmedian(a, axis=1)
    np.testing.assert_array_equal(row_nanmedian(np.ascontiguousarray(a)), ref)


@pytest.mark.parametrize("seed", range(8))
def test_frame_nanmedian_is_numpy_nanmedian_over_frames(seed):
    """The background median over frames (hopper fit): the float32 values of
    np.nanmedian(axis=0), and of np.median where no frame is masked; columns covered in
    every frame are nan. Up to the sorting network's 32 frames and more (insertion)."""
    rng = np.random.default_rng(seed)
    stack = rng.uniform(0, 255, size=(int(rng.integers(1, 45)), 40)).astype(np.float32)
    if seed % 2:
        stack = np.round(stack / 16) * 16  # ties, as in 8-bit frames
    full = frame_nanmedian(stack)
    np.testing.assert_array_equal(full, np.median(stack, axis=0))
    stack[rng.random(stack.shape) < rng.random()] = np.nan
    stack[:, :3] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        ref = np.nanmedian(stack, axis=0)
    got = frame_nanmedian(stack)
    assert got.dtype == np.float32 and np.isnan(got[:3]).all()
    np.testing.assert_array_equal(got, ref)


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


@pytest.mark.parametrize("seed", range(8))
def test_block_medians_are_numpy_block_medians(seed):
    """The noise maps' block medians equal np.median over the blocks, bit for bit: odd
    and even block sizes, frames smaller than a tile, ties, tiny values and nan blocks."""
    from clogkit.vision.kernels import block_medians_nonnegative

    rng = np.random.default_rng(seed)
    h, w = (int(v) for v in rng.integers(1, 140, 2))
    tile = int(rng.choice([3, 8, 32, 33]))
    a = np.abs(rng.normal(size=(h, w)) * 10.0 ** rng.uniform(-30, 3)).astype(np.float32)
    if seed % 2:
        a = (rng.integers(0, 4, (h, w)) / 7.0).astype(np.float32)  # ties and zeros
    if seed % 4 == 3:
        a[rng.integers(0, h), rng.integers(0, w)] = np.nan
    th, tw = max(1, h // tile), max(1, w // tile)
    blocks = a[: th * tile, : tw * tile].reshape(th, min(tile, h), tw, min(tile, w))
    ref = np.median(blocks, axis=(1, 3)).astype(np.float32)
    got = block_medians_nonnegative(a, tile)
    assert got.dtype == np.float32 and got.shape == ref.shape
    np.testing.assert_array_equal(got, ref)


@pytest.mark.parametrize("seed", range(8))
def test_channel_percentiles_are_numpy_percentiles(seed):
    """The channel levels' percentiles (radix-select order statistics and NumPy's linear
    interpolation) equal np.percentile's float64 values: signed values, 8-bit levels
    (ties), subnormals, the extreme quantiles, nan (handed to NumPy)."""
    from clogkit.vision.detect import _percentiles

    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 20000))
    a = rng.normal(size=n).astype(np.float32) * np.float32(10.0 ** rng.uniform(-40, 3))
    if seed % 2:
        a = (rng.integers(0, 256, n) / 255.0).astype(np.float32) - np.float32(0.5)
    qs = (1.0, 99.0) if seed < 4 else (0.0, float(rng.uniform(0, 100)), 100.0)
    ref = np.percentile(a, list(qs))
    got = _percentiles(a, qs)
    assert got.dtype == ref.dtype
    np.testing.assert_array_equal(got, ref)
    a[n // 2] = np.nan
    assert np.isnan(_percentiles(a, qs)).all()


@pytest.mark.parametrize("seed", range(4))
def test_scaled_laplacian_is_the_five_point_laplacian(seed):
    """scaled_laplacian = (up + left - 4 centre + right + down) * scale in float32 with a
    replicated border (the scale space's -σ² ∇²), bit for bit; and cv2.Laplacian's
    (ksize=1) values times the scale, to float32 rounding."""
    from clogkit.vision.kernels import scaled_laplacian

    rng = np.random.default_rng(seed)
    h, w = (int(v) for v in rng.integers(1, 80, 2))
    img = (rng.random((h, w)) * 10.0 ** rng.uniform(-3, 3)).astype(np.float32)
    scale = -(float(rng.uniform(0.5, 30.0)) ** 2)
    p = np.pad(img, 1, mode="edge")
    up, down = p[:-2, 1:-1], p[2:, 1:-1]
    left, right = p[1:-1, :-2], p[1:-1, 2:]
    ref = (up + left + np.float32(-4.0) * img + right + down) * np.float32(scale)
    got = scaled_laplacian(img, scale, np.empty_like(img))
    np.testing.assert_array_equal(got, ref)
    lap = cv2.Laplacian(img, cv2.CV_32F, ksize=1, borderType=cv2.BORDER_REPLICATE)
    atol = 1e-5 * abs(scale) * float(np.abs(img).max())
    np.testing.assert_allclose(got, lap * np.float32(scale), rtol=1e-5, atol=atol)


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32])
def test_colour_projection_converts_only_its_sample(dtype):
    """colour_projection converts only the 50 000 pixels it samples: the weights equal
    those from converting the whole frame first (RGB and RGBA, 8/16-bit and float)."""
    from clogkit.vision.detect import _as_float, colour_projection

    rng = np.random.default_rng(1)
    top = 255 if dtype == np.uint8 else 65535 if dtype == np.uint16 else 1.0
    base = rng.random((300, 260, 1))
    img = (np.concatenate([base, 0.8 * base, 0.3 + 0.5 * base, base], axis=2) * top).astype(dtype)
    for im in (img[..., :3], img):
        pixels = _as_float(im).reshape(-1, 3)
        pixels = pixels[np.random.default_rng(0).choice(len(pixels), 50_000, replace=False)]
        centred = pixels - pixels.mean(axis=0)
        v = np.linalg.eigh(centred.T @ centred / (len(centred) - 1))[1][:, -1]
        v = (-v if v.sum() < 0 else v) / np.linalg.norm(v)
        assert colour_projection(im) == tuple(float(c) for c in v)


def _fit_circles_reference(xc, yc, edge, n_iter, clip):
    """The robust circle fit with NumPy's median for the residuals' median and MAD (the
    kernel sorts them by a sorting network), the Kåsa fit and the arithmetic as the
    kernel's."""
    import math

    n, n_rays = edge.shape
    out = np.full((n, 3), np.nan)
    inl = np.zeros(n, np.int64)
    theta = [2.0 * math.pi * k / n_rays for k in range(n_rays)]
    for p in range(n):
        has = np.isfinite(edge[p])
        px = np.array([e * math.cos(t) if h else 0.0 for e, t, h in zip(edge[p], theta, has)])
        py = np.array([e * math.sin(t) if h else 0.0 for e, t, h in zip(edge[p], theta, has)])
        use = has.copy()
        cx, cy, r = _kasa.py_func(px, py, use, n_rays)
        if math.isnan(r):
            continue

        def dist(cx, cy, r, px=px, py=py):
            return np.array(
                [
                    abs(math.sqrt((a - cx) * (a - cx) + (b - cy) * (b - cy)) - r)
                    for a, b in zip(px, py)
                ]
            )

        for _ in range(n_iter):
            d = dist(cx, cy, r)
            med = float(np.median(d[has]))
            mad = float(np.median(np.abs(d[has] - med)))
            use = has & (d <= max(clip, med + 3.0 * 1.4826 * mad))
            c2 = _kasa.py_func(px, py, use, n_rays)
            if math.isnan(c2[2]):
                break
            cx, cy, r = c2
        out[p] = xc[p] + cx, yc[p] + cy, r
        inl[p] = int(use.sum())
    return out, inl


@pytest.mark.parametrize("n_rays", [12, 32, 40])
def test_fit_circles_is_the_numpy_median_fit(n_rays):
    """Noisy rim points with outliers and missing rays: the kernel's circles and inlier
    counts are the reference's exactly (up to 32 rays by the sorting network, more by
    insertion)."""
    rng = np.random.default_rng(n_rays)
    n = 60
    r = rng.uniform(5.0, 20.0, n)
    edge = r[:, None] + rng.normal(0, 0.3, (n, n_rays))
    edge[:, 0] += 1.0  # shifts the centre: residuals differ ray by ray
    out = rng.random((n, n_rays)) < 0.15
    edge[out] += rng.uniform(-4.0, 6.0, out.sum())  # rays that ran into a neighbour
    edge[rng.random((n, n_rays)) < 0.2] = np.nan
    edge[:3, 2:] = np.nan  # fewer than 3 rays: no fit
    edge[5] = np.round(edge[5], 0)  # ties
    xc, yc = rng.uniform(0, 100, n), rng.uniform(0, 100, n)
    fx, fy, fr, inl, _ = fit_circles(xc, yc, edge, 3, 0.6)
    ref, ref_inl = _fit_circles_reference(xc, yc, edge, 3, 0.6)
    assert np.isnan(fr[:3]).all() and np.isfinite(fr[3:]).all()
    np.testing.assert_array_equal(np.column_stack([fx, fy, fr]), ref)
    np.testing.assert_array_equal(inl, ref_inl)


def _edge_widths_reference(img, xc, yc, edge, step, reach, sign):
    """FWHM of each ray's drop from its whole profile (every sample of the reach, bounds
    checked; the kernel samples only as far as the half-maximum crossings)."""
    import math

    n, n_rays = edge.shape
    out = np.full((n, n_rays), np.nan)
    for p in range(n):
        m = int(reach[p] / step)
        if m < 2:
            continue
        for k in range(n_rays):
            e = edge[p, k]
            if math.isnan(e):
                continue
            theta = 2.0 * math.pi * k / n_rays
            c, s = math.cos(theta), math.sin(theta)
            prof = []
            for t in range(2 * m + 3):
                rad = e + (t - m - 1) * step
                prof.append(sign * _bilinear.py_func(img, xc[p] + rad * c, yc[p] + rad * s))
            if np.isnan(prof).any():
                continue

            def der(t, prof=prof):
                return (prof[t + 1] - prof[t - 1]) / (2.0 * step)

            half = 0.5 * der(m + 1)
            if der(m + 1) >= 0.0:
                continue
            left = next((t for t in range(m, 0, -1) if der(t) > half), None)
            right = next((t for t in range(m + 2, 2 * m + 2) if der(t) > half), None)
            if left is None or right is None:
                continue
            dl, dn = der(left), (prof[left + 2] - prof[left]) / (2.0 * step)
            lo = left + (half - dl) / (dn - dl) if dn != dl else float(left)
            dr, dp = der(right), (prof[right] - prof[right - 2]) / (2.0 * step)
            hi = right - (half - dr) / (dp - dr) if dp != dr else float(right)
            out[p, k] = (hi - lo) * step
    return out


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_edge_widths_are_the_whole_profile_fwhm(sign):
    """Blurred disks of several widths, rays inside and across the border: the kernel's
    widths are those of the reference that samples each ray's whole reach."""
    rng = np.random.default_rng(7)
    img = np.zeros((90, 120), np.float32)
    n = 30
    xc, yc = rng.uniform(-5, 125, n), rng.uniform(-5, 95, n)
    r = rng.uniform(6, 14, n)
    yy, xx = np.mgrid[0:90, 0:120]
    for x, y, rr in zip(xc, yc, r):
        img[np.hypot(xx - x, yy - y) < rr] = 1.0
    img = cv2.GaussianBlur(img, (0, 0), 1.5) + rng.normal(0, 0.02, img.shape).astype(np.float32)
    img = np.ascontiguousarray(sign * img, np.float32)
    edge = r[:, None] + rng.normal(0, 0.5, (n, 16))
    edge[rng.random(edge.shape) < 0.1] = np.nan
    reach = 0.4 * r
    reach[0] = 0.5  # fewer than 2 samples: nan
    width = edge_widths(img, xc, yc, edge, 0.5, reach, sign)
    ref = _edge_widths_reference(img, xc, yc, edge, 0.5, reach, sign)
    assert np.isfinite(ref).sum() > 100 and np.isnan(ref[np.isfinite(edge)]).any()
    np.testing.assert_array_equal(width, ref)


def test_drop_later_of_pairs_is_the_greedy_loop():
    rng = np.random.default_rng(2)
    n = 50
    pairs = rng.integers(0, n, (300, 2))
    a, b = pairs.min(axis=1), pairs.max(axis=1)
    keep = np.ones(n, bool)
    for ai, bi in zip(a.tolist(), b.tolist()):
        if keep[ai] and keep[bi]:
            keep[bi] = False
    assert 0 < keep.sum() < n
    np.testing.assert_array_equal(drop_later_of_pairs(a, b, n), keep)


def _dilate_peaks(response, radius_ds, threshold):
    """The detector's former peak mask: an elliptical cv2.dilate, comparison, border off."""
    size = max(3, int(round(radius_ds)) | 1)
    dil = cv2.dilate(response, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size)))
    m = (response >= dil) & (response > threshold)
    m[0, :] = m[-1, :] = False
    m[:, 0] = m[:, -1] = False
    return m


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_footprint_peaks_are_the_dilate_peaks(seed, dtype):
    from clogkit.vision.detect import _peaks

    rng = np.random.default_rng(seed)
    h, w = rng.integers(6, 160, 2)
    sigma = float(rng.uniform(0.4, 4.0))
    resp = cv2.GaussianBlur(rng.normal(size=(h, w)), (0, 0), sigma).astype(dtype)
    if seed % 2:
        resp = (np.round(resp * 16) / 16).astype(dtype)  # plateaus: ties must stay peaks
    # a Python float compares in the response's type, a NumPy float64 in float64
    for threshold in (float(rng.uniform(-0.3, 0.3)), np.float64(rng.uniform(-0.3, 0.3))):
        for radius in (0.5, 2.0, float(rng.uniform(3, 30))):
            ii, jj = np.nonzero(_dilate_peaks(resp, radius, threshold))
            xs, ys, vals = _peaks(resp, radius, threshold)
            assert len(xs) == len(ii)
            if len(ii):
                # the same pixels (the sub-pixel offsets are within half a pixel)
                assert np.all(np.abs(ys - ii) <= 0.5) and np.all(np.abs(xs - jj) <= 0.5)
                assert np.array_equal(vals, resp[ii, jj])


def test_layer_neighbours_are_the_fancy_indexed_values():
    """layer_neighbours' rows are the values fancy indexing reads at each offset."""
    from clogkit.vision.kernels import NEIGHBOUR_OFFSETS, layer_neighbours

    rng = np.random.default_rng(3)
    layers = [rng.normal(size=(40, 57)).astype(np.float32) for _ in range(3)]
    ii = rng.integers(1, 39, 200)
    jj = rng.integers(1, 56, 200)
    got = layer_neighbours(*layers, ii, jj)
    assert got.dtype == np.float32
    for q, (dk, di, dj) in enumerate(NEIGHBOUR_OFFSETS):
        np.testing.assert_array_equal(got[q], layers[dk + 1][ii + di, jj + dj])


def test_refine_hands_the_kernels_writable_arrays(monkeypatch):
    """A DataFrame column's array is a read-only view (pandas' copy on write), and numba
    compiles a kernel once more for read-only arguments (3-6 s each, in every process
    with a cold cache): refine passes writable copies, with the same values."""
    import pandas as pd

    from clogkit.vision import kernels
    from clogkit.vision.detect import refine

    seen = []
    for name in ("ray_edges", "fit_circles"):
        real = getattr(kernels, name)

        def spy(*args, _real=real, _name=name):
            seen.extend((_name, a.flags.writeable) for a in args if isinstance(a, np.ndarray))
            return _real(*args)

        monkeypatch.setattr(kernels, name, spy)
    yy, xx = np.mgrid[:48, :48]
    img = (np.hypot(xx - 23.6, yy - 24.2) < 9.0).astype(np.float32)
    df = pd.DataFrame({"x": [23.0], "y": [24.0]})
    assert not df["x"].to_numpy().flags.writeable  # the premise: a read-only view
    out = refine(img, df["x"].to_numpy(), df["y"].to_numpy(), 9.0)
    assert {name for name, _ in seen} == {"ray_edges", "fit_circles"}
    assert all(writable for _, writable in seen), seen
    assert abs(out["x"][0] - 23.6) < 0.1 and abs(out["r"][0] - 9.0) < 0.2
