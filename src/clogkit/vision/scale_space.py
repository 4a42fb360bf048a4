"""Candidates with their own scale: extrema of a scale-normalised LoG scale space.

For a flat disk of radius r the response ``-σ² ∇² (G_σ * I)`` at its centre peaks at
σ = r / √2, whatever else is in the image, so each candidate carries its own first radius
and a distant part of the frame cannot change it (a per-image size estimate can). The
scale space is built octave by octave on a pyramid (OpenCV: ``INTER_AREA`` halving,
Gaussian blurs), as in Lindeberg's blob detector and SIFT; the image noise (Immerkær's
estimate, robust form) sets the response that pure noise reaches at each scale.

Unlike SIFT, a candidate is an extremum in *position* of its own layer (3×3), not of
the 3×3×3 block across scale: real particles are not flat disks (a bright core inside a
dark rim, fringes, a pile's neighbours), their response over σ has more than one peak or
none, and requiring a maximum across scale loses them (measured: recall 1.000 → 0.828 on
the PeGS2 photograph, 0.955 → 0.381 on the hydrogel monolayer, 0.64 → 0.21 on the
granular discs). Each layer's extremum is refined in scale by a parabola in log σ; a
particle then has several candidates (about five), each refined on its own evidence, and
the look keeps one circle per particle.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

#: Scales per octave of the scale space.
SCALES_PER_OCTAVE = 4

#: Smallest blur (px of the octave's image) at which an octave's scales start; below it
#: the discrete Laplacian is no longer a good approximation of the continuous one.
OCTAVE_SIGMA0 = 1.6

#: Largest ratio of the principal curvatures of the LoG response at a candidate (Lowe's
#: edge test, his value): larger ratios are maxima along edges, not blobs.
EDGE_RATIO = 10.0

#: Columns of the candidates table.
_COLUMNS = ("x", "y", "r", "peak", "snr", "sign")

#: A candidate's LoG response must exceed this many standard deviations of the response
#: of white noise of the image's noise level at its scale.
CANDIDATE_SIGMAS = 5.0


def noise_level(channel: np.ndarray) -> float:
    """Standard deviation of the pixel noise, robustly (Immerkær 1996, median form).

    The 3×3 kernel ``[[1,-2,1],[-2,4,-2],[1,-2,1]]`` cancels smooth image structure up to
    second order; the median absolute response over the image, divided by its value for
    unit white noise (0.6745 × 6), is the noise σ. Edges occupy few pixels and do not move
    the median.
    """
    import cv2

    from clogkit.vision.kernels import median_nonnegative

    k = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)
    resp = cv2.filter2D(np.ascontiguousarray(channel, np.float32), cv2.CV_32F, k)
    core = np.abs(resp[1:-1, 1:-1])
    # a large frame: the median of every other row and column (a quarter of the
    # responses, still millions) estimates the same quantile to well under 0.1 %
    if core.size > 4_000_000:
        core = core[::2, ::2]
    if not core.size:
        return 0.0
    # np.median's float32 value, by a radix select (kernels.median_nonnegative)
    med = np.float32(median_nonnegative(np.ascontiguousarray(core).ravel()))
    return float(med / (0.6745 * 6.0))


def local_noise(channel: np.ndarray, x, y, r) -> np.ndarray:
    """Pixel-noise σ around each particle: the robust estimate of :func:`noise_level` in
    a square of half-width 2 r about its centre (at least 16 px)."""
    import cv2

    k = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)
    resp = np.abs(cv2.filter2D(np.ascontiguousarray(channel, np.float32), cv2.CV_32F, k))
    h, w = resp.shape
    out = np.empty(len(x))
    for i, (xi, yi, ri) in enumerate(zip(x, y, r)):
        half = max(2.0 * ri, 16.0)
        j0, j1 = int(max(xi - half, 1)), int(min(xi + half + 1, w - 1))
        i0, i1 = int(max(yi - half, 1)), int(min(yi + half + 1, h - 1))
        patch = resp[i0:i1, j0:j1]
        if patch.size < 16:
            patch = resp[1:-1, 1:-1]
        step = max(1, int(patch.size // 4096) // 2)
        out[i] = float(np.median(patch[::step, ::step])) / (0.6745 * 6.0)
    return out


class _Buffers:
    """Reusable float32 images (the first octave's size, padded; later octaves use their
    start): the scale space is built layer by layer, three layers at a time, into the same
    memory (a buffer grows if a later octave needs more)."""

    def __init__(self, count: int):
        self._flat = [np.empty(0, np.float32) for _ in range(count)]

    def get(self, k: int, shape) -> np.ndarray:
        n = shape[0] * shape[1]
        if self._flat[k].size < n:
            self._flat[k] = np.empty(n, np.float32)
        return self._flat[k][:n].reshape(shape)


def _log_mask(sigma_step: float, sigma: float) -> np.ndarray:
    """The 2-D mask whose sum over a window of an image blurred to ``σ_prev`` is the next
    layer, ``-σ² ∇² (G_step * blurred)``, at the window's centre: OpenCV's Gaussian kernel
    for a float image (4 ``sigma_step`` either side), outer product, under the 5-point
    Laplacian (up + left - 4 centre + right + down) times -σ², in float64."""
    import cv2

    ksize = int(round(sigma_step * 8.0 + 1.0)) | 1
    g = cv2.getGaussianKernel(ksize, sigma_step, cv2.CV_64F)[:, 0]
    gg = np.outer(g, g)
    n = ksize
    mask = np.zeros((n + 2, n + 2))
    mask[0:n, 1 : n + 1] += gg  # the tap above
    mask[1 : n + 1, 0:n] += gg  # left
    mask[1 : n + 1, 1 : n + 1] -= 4.0 * gg
    mask[1 : n + 1, 2 : n + 2] += gg  # right
    mask[2 : n + 2, 1 : n + 1] += gg  # below
    return np.ascontiguousarray(mask * -(sigma**2))


def _octave_extrema(img, local, thr, signs, buffers):
    """Local extrema of each inner layer of one octave's scale space (layers at the blurs
    ``local``, level px), above ``thr[k]`` in the orientations ``signs``.

    Each layer's blurred image is the previous one's blurred by the difference of their
    scales (√(σ_k² - σ_(k-1)²); Gaussians compose, as in SIFT's octaves): kernels about
    0.64 the width of a blur of the octave's image at σ_k. The blurs run on the image
    padded by its replicated border, wide enough for the largest σ, so that each layer is
    the blur of the replicated image a single blur gives (a blur of a blur with a
    replicated border would replicate the first blur's edge instead). The last layer is
    read only at the extrema of the one below it, and is computed only there
    (:func:`_log_mask`, :func:`clogkit.vision.kernels.window_sums_at`). Yields ``(k, sign, ii, jj,
    values)`` layer by layer, ``values`` the layers' values at and around the extrema
    (:func:`clogkit.vision.kernels.layer_neighbours`); only three layers are held at a
    time. The extrema of a layer are those over its 3×3 neighbours, both orientations in
    one pass (:func:`clogkit.vision.kernels.layer_extrema`; border pixels never)."""
    import cv2

    from clogkit.vision.kernels import (
        layer_extrema,
        layer_neighbours,
        scaled_laplacian,
        window_sums_at,
    )

    shape = img.shape
    pad = int(math.ceil(4.0 * local[-1])) + 1
    padded = (shape[0] + 2 * pad, shape[1] + 2 * pad)
    src = cv2.copyMakeBorder(img, pad, pad, pad, pad, cv2.BORDER_REPLICATE)
    blurred = [buffers.get(3, padded), buffers.get(4, padded)]
    ring = [buffers.get(q, shape) for q in range(3)]

    def step(q):
        return local[0] if q == 0 else math.sqrt(local[q] ** 2 - local[q - 1] ** 2)

    def layer(q):
        cv2.GaussianBlur(
            src if q == 0 else blurred[(q - 1) % 2],
            (0, 0),
            float(step(q)),
            dst=blurred[q % 2],
            borderType=cv2.BORDER_REPLICATE,
        )
        # cv2.Laplacian (ksize=1, replicated border) of the unpadded part times -σ²
        scaled_laplacian(blurred[q % 2], -(float(local[q]) ** 2), ring[q % 3], pad)

    top = len(local) - 1
    mask_top = _log_mask(float(step(top)), float(local[top]))
    layer(0)
    layer(1)
    for k in range(1, top):
        prev, cur, nxt = ring[(k - 1) % 3], ring[k % 3], ring[(k + 1) % 3]
        if k + 1 < top:
            layer(k + 1)
        imax, jmax, imin, jmin = layer_extrema(cur, float(thr[k]))
        ext = {1.0: (imax, jmax), -1.0: (imin, jmin)}
        for sg in signs:
            ii, jj = ext[float(sg)]
            if k + 1 < top:
                values = layer_neighbours(prev, cur, nxt, ii, jj)
            else:
                values = layer_neighbours(prev, cur, cur, ii, jj)
                values[2] = window_sums_at(blurred[k % 2], mask_top, ii + pad, jj + pad)
            yield k, sg, ii, jj, values


def _peaks(values, sign, thr_k, ii, jj, full_k, ratio, s_lo, s_hi, factor, n_sigmas):
    """Candidates (dict of columns) at the extrema (i, j) of ``sign * cur`` of blur
    ``full_k`` (full-res px) and threshold ``thr_k``, from the layers' ``values`` there
    (rows: :data:`clogkit.vision.kernels.NEIGHBOUR_OFFSETS`), refined in scale and
    position, Lowe's edge test applied."""
    from clogkit.vision.kernels import NEIGHBOUR_OFFSETS

    got = values
    row = {o: q for q, o in enumerate(NEIGHBOUR_OFFSETS)}

    def at(dk, di, dj):
        return sign * got[row[(dk, di, dj)]]

    val = at(0, 0, 0)
    a, c = at(-1, 0, 0), at(1, 0, 0)
    den = a - 2 * val + c
    with np.errstate(divide="ignore", invalid="ignore"):
        off = np.where(den < 0, 0.5 * (a - c) / den, 0.0)
    off = np.clip(np.nan_to_num(off), -0.5, 0.5)
    sig = full_k * ratio**off
    # position: parabola in the layer
    dx = 0.5 * (at(0, 0, 1) - at(0, 0, -1))
    dy = 0.5 * (at(0, 1, 0) - at(0, -1, 0))
    dxx = at(0, 0, 1) - 2 * val + at(0, 0, -1)
    dyy = at(0, 1, 0) - 2 * val + at(0, -1, 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ox = np.clip(np.nan_to_num(np.where(dxx < 0, -dx / dxx, 0.0)), -0.5, 0.5)
        oy = np.clip(np.nan_to_num(np.where(dyy < 0, -dy / dyy, 0.0)), -0.5, 0.5)
    keep = (sig >= s_lo / ratio) & (sig <= s_hi * ratio)
    # a blob, not an edge: along a straight or gently curved edge the LoG has maxima too
    # (at scales below the particle's), with one principal curvature much larger than
    # the other; Lowe's (2004) test on the Hessian of the response keeps maxima whose
    # curvatures differ by less than EDGE_RATIO
    dxy = 0.25 * (at(0, 1, 1) - at(0, 1, -1) - at(0, -1, 1) + at(0, -1, -1))
    tr = dxx + dyy
    det = dxx * dyy - dxy**2
    keep &= (det > 0) & (tr**2 * EDGE_RATIO < (EDGE_RATIO + 1.0) ** 2 * det)
    return {
        "x": ((jj + ox + 0.5) * factor - 0.5)[keep],
        "y": ((ii + oy + 0.5) * factor - 0.5)[keep],
        "r": (math.sqrt(2.0) * sig)[keep],
        "peak": val[keep],
        "snr": (val / thr_k * n_sigmas)[keep],
    }


def scale_space_candidates(
    channel: np.ndarray,
    r_range: tuple[float, float],
    *,
    noise: float | None = None,
    polarity: str = "bright",
    n_sigmas: float = CANDIDATE_SIGMAS,
) -> pd.DataFrame:
    """Blob candidates with their own radius from a scale-normalised LoG scale space.

    Parameters
    ----------
    channel : ndarray (H, W), float32
        One channel (any sign convention; ``polarity`` picks the sign).
    r_range : (float, float)
        Smallest and largest particle radius searched, px.
    noise : float, optional
        Pixel-noise σ of ``channel`` (default: :func:`noise_level`).
    polarity : {"bright", "dark", "both"}
        Look for bright blobs (maxima of the response), dark ones (minima), or both from
        one scale space.
    n_sigmas : float
        Threshold on the response, in standard deviations of white noise's response
        (``noise / (σ √(2π))`` for the σ²-normalised LoG of white noise).

    Returns
    -------
    DataFrame with ``x, y`` (px, full resolution), ``r`` (√2 σ at the maximum, refined by a
    parabola in log σ), ``peak`` (response, > 0 in the blob's own polarity), ``snr``
    (response / noise response) and ``sign`` (+1 bright blob, -1 dark).
    """
    import cv2

    r_lo, r_hi = float(r_range[0]), float(r_range[1])
    # the LoG of the negated channel is the negated LoG: one scale space serves both
    signs = {"bright": (1.0,), "dark": (-1.0,), "both": (1.0, -1.0)}[polarity]
    img = np.ascontiguousarray(channel, np.float32)
    # the noise measured here is the first octave's own when that octave is the frame
    measured = None if noise is not None else noise_level(img)
    noise = max(float(noise if measured is None else measured), 1e-4)
    s_lo, s_hi = r_lo / math.sqrt(2.0), r_hi / math.sqrt(2.0)
    ratio = 2.0 ** (1.0 / SCALES_PER_OCTAVE)
    rows = []
    factor = 1
    # start at the coarsest pyramid level whose px still resolve the smallest scale
    while s_lo / (2 * factor) >= OCTAVE_SIGMA0 and min(img.shape) > 32:
        img = cv2.resize(img, (img.shape[1] // 2, img.shape[0] // 2), interpolation=cv2.INTER_AREA)
        factor *= 2
    # block averaging by f divides white noise by f
    level_noise = noise / factor
    img_noise = half = half_noise = buffers = None
    s_start = s_lo
    while s_start <= s_hi * ratio:
        # scales (full-resolution px) of this octave, one below and one above
        n = SCALES_PER_OCTAVE
        full = s_start * ratio ** np.arange(-1, n + 1)
        local = full / factor
        if min(img.shape) < 4 * local[-1] and rows:
            break
        # blurred or compressed noise is correlated: measured on this octave's own image
        # it is larger than white noise scaled down from full resolution would be
        # (and once more on its halving, scaled back as white noise would be: noise blurred
        # over more than a pixel hides from the 3x3 estimate); the halving and its noise
        # are the next octave's image and noise when that octave is halved
        if img_noise is None:
            img_noise = measured if factor == 1 and measured is not None else noise_level(img)
        if half is None:
            half = cv2.resize(
                img, (img.shape[1] // 2, img.shape[0] // 2), interpolation=cv2.INTER_AREA
            )
            half_noise = noise_level(half)
        thr = (
            n_sigmas
            * max(level_noise, img_noise, 2.0 * half_noise)
            / (local * math.sqrt(2.0 * math.pi))
        )
        if buffers is None:
            buffers = _Buffers(5)
        # one table per orientation and octave, its rows by layer, then row-major
        cols = {sg: [] for sg in signs}
        found = dict.fromkeys(signs, 0)
        for k, sg, ii, jj, lay in _octave_extrema(img, local, thr, signs, buffers):
            found[sg] += len(ii)
            if len(ii):
                args = (ratio, s_lo, s_hi, factor, n_sigmas)
                cols[sg].append(_peaks(lay, sg, thr[k], ii, jj, full[k], *args))
        for sg in signs:
            if found[sg]:
                df = pd.DataFrame(
                    {c: np.concatenate([p[c] for p in cols[sg]]) for c in _COLUMNS[:-1]}
                )
                df["sign"] = sg
                rows.append(df)
        s_start *= 2.0
        if s_start / factor >= 2 * OCTAVE_SIGMA0 and min(img.shape) > 32:
            img, img_noise = half, half_noise
            factor *= 2
            level_noise /= 2.0
            half = None
    if not rows:
        return pd.DataFrame({c: np.zeros(0) for c in _COLUMNS})
    return pd.concat(rows, ignore_index=True)
