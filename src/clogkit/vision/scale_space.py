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
    core = np.abs(resp, out=resp)[1:-1, 1:-1]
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
    """Reusable float32 images (the first octave's size; later octaves use their start):
    the scale space is built layer by layer, three layers at a time, into the same memory.

    ``spare``: a list of 1-D float32 arrays that may be overwritten; the buffers are taken
    from it where large enough (a new array's first writes cost page faults: about a
    tenth of a second per 84 MB, a 21 MP float image)."""

    def __init__(self, shape, count: int, spare: list | None = None):
        n = shape[0] * shape[1]
        self._flat = [take_buffer(spare, n) for _ in range(count)]

    def get(self, k: int, shape) -> np.ndarray:
        return self._flat[k][: shape[0] * shape[1]].reshape(shape)


def take_buffer(spare: list | None, n: int) -> np.ndarray:
    """A 1-D float32 array of at least ``n`` values: one of ``spare`` (removed from it)
    when one is large enough, else a new one."""
    for k, a in enumerate(spare or ()):
        if a.size >= n:
            return spare.pop(k)
    return np.empty(n, np.float32)


def _layer(img: np.ndarray, sigma: float, blurred: np.ndarray, out: np.ndarray) -> np.ndarray:
    """``-σ² ∇² (G_σ * img)`` into ``out`` (``blurred``: scratch of the same shape)."""
    import cv2

    from clogkit.vision.kernels import scaled_laplacian

    cv2.GaussianBlur(img, (0, 0), float(sigma), dst=blurred, borderType=cv2.BORDER_REPLICATE)
    # cv2.Laplacian (ksize=1, replicated border) times -σ², in one pass
    return scaled_laplacian(blurred, -(float(sigma) ** 2), out)


def _octave_extrema(img, local, thr, signs, buffers):
    """Local extrema of each inner layer of one octave's scale space (layers at the blurs
    ``local``, level px), above ``thr[k]`` in the orientations ``signs``.

    Yields ``(k, sign, ii, jj, (prev, cur, next))`` layer by layer; only three layers are
    held at a time. The extrema of a layer are those over its 3×3 neighbours, both
    orientations in one pass (:func:`clogkit.vision.kernels.layer_extrema`; border
    pixels never)."""
    from clogkit.vision.kernels import layer_extrema

    shape = img.shape
    blurred = buffers.get(3, shape)
    ring = [buffers.get(q, shape) for q in range(3)]
    _layer(img, local[0], blurred, ring[0])
    _layer(img, local[1], blurred, ring[1])
    for k in range(1, len(local) - 1):
        prev, cur, nxt = ring[(k - 1) % 3], ring[k % 3], ring[(k + 1) % 3]
        _layer(img, local[k + 1], blurred, nxt)
        imax, jmax, imin, jmin = layer_extrema(cur, float(thr[k]))
        ext = {1.0: (imax, jmax), -1.0: (imin, jmin)}
        for sg in signs:
            ii, jj = ext[float(sg)]
            yield k, sg, ii, jj, (prev, cur, nxt)


def _peaks(layers, sign, thr_k, ii, jj, full_k, ratio, s_lo, s_hi, factor, n_sigmas):
    """Candidates (dict of columns) at the extrema (i, j) of ``sign * cur`` in the layers
    ``(prev, cur, next)`` of blur ``full_k`` (full-res px) and threshold ``thr_k``, refined
    in scale and position, Lowe's edge test applied."""
    from clogkit.vision.kernels import NEIGHBOUR_OFFSETS, layer_neighbours

    got = layer_neighbours(*layers, ii, jj)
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
    spare: list | None = None,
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
    spare : list, optional
        1-D float32 arrays the scale space may use as its buffers; it leaves its buffers
        in the list when done (for :class:`~clogkit.vision.evidence.Pyramid`'s smoothed
        levels: memory already written is reused without page faults).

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
            buffers = _Buffers(img.shape, 4, spare)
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
    if spare is not None and buffers is not None:
        spare.extend(buffers._flat)
    if not rows:
        return pd.DataFrame({c: np.zeros(0) for c in _COLUMNS})
    return pd.concat(rows, ignore_index=True)
