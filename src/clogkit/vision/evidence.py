"""Per-particle evidence shared by the looks: ray edges at each particle's own scale,
the robust circle fit, and a test of how much of the rim is seen above the local noise.

Each circle is refined on the pyramid level (``INTER_AREA`` halvings) at which its radius
is 16-32 px, so a particle's refinement costs the same at any size and does not depend on
what else is in the frame; centres and radii come back in full-resolution px.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from clogkit.vision.detect import N_RAYS

#: A ray sees the rim if its edge lies within this many px (level px) of the fitted
#: circle, or this fraction of the radius, whichever is larger.
RIM_TOLERANCE_PX = 1.0
RIM_TOLERANCE_FRACTION = 0.08
#: ... or this fraction of the edge's own width (FWHM of the drop), whichever is larger.
RIM_TOLERANCE_WIDTH = 0.2

#: ... and if its edge drop exceeds this many standard deviations of the derivative of
#: the local noise (the steepest of ~30 samples of pure noise rarely reaches 3.5 σ).
RAY_SIGMAS = 4.0

#: Least half-width of the last pass's search along each ray, level px.
SPAN_PX = 2.0

#: Refinement passes: one over the candidate's wide span, then narrow ones (0.8-1.25 r)
#: from the previous pass's circle. A blurred or lens-like particle's drop runs past the
#: end of the first narrow span when the wide pass sized it small, so its rays there
#: miss the edge or find it cut off; after two passes 16 % of the hydrogel photograph's
#: circles still moved by more than half a level pixel, and a third pass from the
#: second's circle took its recall from 0.877 to 0.958 (a fourth let a large faint
#: circle settle on a bright-field frame's background).
PASSES = 3

#: Radius (level px) above which a circle is refined on the next pyramid level.
LEVEL_RADIUS = 32.0

#: Gaussian smoothing of the ray profiles, in units of the radius on its level (an edge's
#: steepest point wanders along a blurred or block-compressed edge; smoothing in
#: proportion to the particle holds it, at a bias of about σ²/2r), at least
#: ``MIN_RAY_SMOOTHING``.
RAY_SMOOTHING = 0.1
#: Least ray smoothing, level px.
MIN_RAY_SMOOTHING = 0.7

#: Ray smoothing at which a particle's radius is measured once it has passed its tests
#: (:func:`clogkit.vision.looks.auto.sharpen`), in units of the radius on its level: the
#: least fraction that keeps every circle refined on a halved level (radius >= 16 level
#: px) at or above ``MIN_RAY_SMOOTHING``, so that the measurement, like the detection,
#: scales with the particle (the same radius at 0.5x; below 16 px the floor binds).
SHARP_SMOOTHING = MIN_RAY_SMOOTHING / (LEVEL_RADIUS / 2.0)

#: Each ray's edge is the centroid of its drop (over the run steeper than half the steepest
#: slope) rather than the steepest point (:func:`clogkit.vision.kernels.ray_edges`).
EDGE_CENTROID = True

_IMMERKAER = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)


class Pyramid:
    """A channel and its halvings, each lightly smoothed, with a local noise map.

    Parameters
    ----------
    channel : ndarray (H, W) float32
        Particles-bright channel.
    max_radius : float
        Largest radius that will be refined, full-resolution px.
    quantum : float
        Quantisation step of the channel (e.g. gain / 255 for 8-bit frames): the noise is
        never taken below a uniform quantisation error, quantum / √12 (flat, saturated or
        JPEG-flattened regions otherwise have zero noise and every wiggle is significant).
    spare : list, optional
        1-D float32 arrays the smoothed levels may be written into (and are removed from
        the list), e.g. the buffers :func:`~clogkit.vision.scale_space.scale_space_candidates`
        left.
    """

    def __init__(
        self,
        channel: np.ndarray,
        max_radius: float,
        *,
        quantum: float = 0.0,
        spare: list | None = None,
    ):
        import cv2

        self.raw = []
        self.noise = []
        self._smooth = {}
        self._spare = [] if spare is None else spare
        img = np.ascontiguousarray(channel, np.float32)
        f = 1
        img_map = None  # the halving's noise map is the next level's: computed once
        while True:
            self.raw.append(img)
            half = cv2.resize(
                img, (img.shape[1] // 2, img.shape[0] // 2), interpolation=cv2.INTER_AREA
            )
            if img_map is None:
                img_map = _noise_map(img)
            noise = np.maximum(img_map, quantum / math.sqrt(12.0) / f)
            # blurred or compressed noise is correlated and hides from the 3x3 estimate:
            # the noise is at least that of the halving scaled back as white noise would
            # be (the rule of the scale-space threshold, scale_space_candidates)
            half_map = _noise_map(half) if min(half.shape) >= 2 else None
            if half_map is not None:
                nh = cv2.resize(half_map, noise.shape[::-1], interpolation=cv2.INTER_LINEAR)
                noise = np.maximum(noise, 2.0 * nh)
            self.noise.append(noise)
            if max_radius / f < LEVEL_RADIUS or min(img.shape) < 64:
                break
            img, img_map = half, half_map
            f *= 2

    #: +1, or -1 for a pyramid that reads its levels negated (:meth:`negated`).
    sign = 1.0

    def negated(self) -> Pyramid:
        """The pyramid of the negated channel, sharing this one's levels, smoothed levels
        and noise maps: its ``sign`` is -1, and the kernels read the levels negated."""
        out = object.__new__(Pyramid)
        out.raw = self.raw
        out.noise = self.noise
        out._smooth = self._smooth
        out._spare = self._spare
        out.sign = -self.sign
        return out

    def level_of(self, r: np.ndarray) -> np.ndarray:
        """Pyramid level on which a circle of radius ``r`` (full-res px) is refined."""
        lv = np.floor(np.log2(np.maximum(np.asarray(r, float), 1e-3) / (LEVEL_RADIUS / 2.0)))
        return np.clip(lv, 0, len(self.raw) - 1).astype(int)

    def smoothing_of(self, r_level: np.ndarray, fraction: float = RAY_SMOOTHING) -> np.ndarray:
        """Ray smoothing σ (level px) for radii ``r_level`` (level px): ``fraction`` of
        the radius, at least ``MIN_RAY_SMOOTHING``, in √2 steps."""
        s0 = MIN_RAY_SMOOTHING
        s = np.maximum(fraction * np.asarray(r_level, float), s0)
        return s0 * np.sqrt(2.0) ** np.round(np.log2(s / s0) * 2.0)

    def smoothed(self, level: int, sigma: float) -> np.ndarray:
        """Level ``level`` smoothed by ``sigma`` (level px), as stored: multiply by
        :attr:`sign` for the particles-bright values."""
        import cv2

        from clogkit.vision.scale_space import take_buffer

        key = (int(level), round(float(sigma), 3))
        if key not in self._smooth:
            raw = self.raw[level]
            dst = take_buffer(self._spare, raw.size)[: raw.size].reshape(raw.shape)
            self._smooth[key] = cv2.GaussianBlur(
                raw, (0, 0), float(sigma), dst=dst, borderType=cv2.BORDER_REPLICATE
            )
        return self._smooth[key]


def noise_map(channel: np.ndarray) -> np.ndarray:
    """Pixel-noise σ of a channel per 32×32 block, from the 3×3 estimate alone.

    Unlike :class:`Pyramid`'s maps, it is not raised to the halving's estimate: in a
    dense pile the halving's 3×3 response is the particles' own structure (on a crystal
    of touching beads it read 4-6 times the added noise), and a test against this map
    must not refuse the particles that make up the frame. Correlated (blurred,
    compressed) noise reads low here, which makes a test against it permissive.

    Parameters
    ----------
    channel : ndarray (H, W) float32

    Returns
    -------
    ndarray
        One σ per block, channel units: read at a point with :func:`noise_at`.
    """
    return _noise_map(np.ascontiguousarray(channel, np.float32))


def edge_noise(noise: np.ndarray, x, y, sigma_s: float) -> np.ndarray:
    """Standard deviation of an edge slope measured at ``x, y`` on the channel smoothed
    by ``sigma_s`` (px) where the pixel noise is ``noise`` (:func:`noise_map`), channel
    units per px: the derivative of Gaussian-smoothed white noise, σ_n / (σ_s² √(8π))."""
    sigma_n = noise_at(noise, x, y)
    return np.maximum(sigma_n, 1e-6) / (float(sigma_s) ** 2 * math.sqrt(8.0 * math.pi))


def _noise_map(img: np.ndarray, tile: int = 32) -> np.ndarray:
    """Pixel-noise σ per ``tile``×``tile`` block (Immerkær, median form), smoothed."""
    import cv2

    from clogkit.vision.kernels import block_medians_nonnegative

    resp = cv2.filter2D(img, cv2.CV_32F, _IMMERKAER, borderType=cv2.BORDER_REPLICATE)
    np.abs(resp, out=resp)
    # np.median of each tile x tile block (its float32 value, by a radix select)
    med = block_medians_nonnegative(resp, tile) / (0.6745 * 6.0)
    if med.size > 1:
        med = cv2.GaussianBlur(med, (0, 0), 1.0, borderType=cv2.BORDER_REPLICATE)
    return med


def noise_at(noise: np.ndarray, x, y, tile: int = 32) -> np.ndarray:
    """The block values of a noise map (:func:`noise_map`) at the points ``x, y``, px."""
    th, tw = noise.shape
    x = np.nan_to_num(np.asarray(x, float))
    y = np.nan_to_num(np.asarray(y, float))
    i = np.clip((np.asarray(y) / tile).astype(int), 0, th - 1)
    j = np.clip((np.asarray(x) / tile).astype(int), 0, tw - 1)
    return noise[i, j]


def refine_at_scale(
    pyr: Pyramid,
    x: np.ndarray,
    y: np.ndarray,
    r: np.ndarray,
    *,
    span: tuple[float, float] = (0.6, 1.5),
    n_rays: int = N_RAYS,
    passes: int = PASSES,
    sigma: float | None = None,
) -> dict[str, np.ndarray]:
    """Refine circles (full-res px) each on its own pyramid level; measure their evidence.

    ``sigma``: the ray smoothing, level px (a value or one per circle; default
    :meth:`Pyramid.smoothing_of` the circle's radius).

    Returns
    -------
    dict of (P,) arrays: ``x, y, r`` (full-res px, nan where no fit), ``seen`` (fraction of
    rays whose edge is on the circle and above ``RAY_SIGMAS`` noise), ``snr`` (median edge
    drop of those rays / derivative noise), ``contrast`` (their median drop, channel units
    per full-res px), ``rms`` (fit residual / r), ``moved`` (centre shift / initial r).
    """
    from clogkit.vision.kernels import edge_widths, fit_circles, ray_edges, row_nanmedian

    x = np.asarray(x, float)
    y = np.asarray(y, float)
    r = np.asarray(r, float)
    n = len(x)
    out = {
        k: np.full(n, np.nan) for k in ("x", "y", "r", "seen", "snr", "contrast", "rms", "chance")
    }
    out["seen"][:] = 0.0
    lv = pyr.level_of(r)
    sm = pyr.smoothing_of(r / 2.0**lv) if sigma is None else np.broadcast_to(sigma, (n,))
    # sampling step along the rays, level px: r/16 in √2 steps, 0.25-0.5 px, a property
    # of each circle (not of the other circles refined with it)
    with np.errstate(divide="ignore"):
        q = np.round(2.0 * np.log2(np.maximum(r / 2.0**lv, 1e-3) / 16.0)) / 2.0
    st = np.where(lv > 0, 0.5, np.clip(2.0**q, 0.25, 0.5))
    theta = 2.0 * np.pi * np.arange(n_rays) / n_rays
    for level, sigma_s, step in sorted(set(zip(lv.tolist(), sm.tolist(), st.tolist()))):
        sel = np.flatnonzero((lv == level) & (sm == sigma_s) & (st == step))
        f = float(2**level)
        img = pyr.smoothed(level, sigma_s)
        cx = np.ascontiguousarray((x[sel] + 0.5) / f - 0.5)
        cy = np.ascontiguousarray((y[sel] + 0.5) / f - 0.5)
        r0 = r[sel] / f
        lo_px, hi_px = span[0] * r0, span[1] * r0
        for k in range(passes):
            edge, strength, _, _ = ray_edges(
                img,
                cx,
                cy,
                np.ascontiguousarray(lo_px),
                np.ascontiguousarray(hi_px),
                n_rays,
                step,
                False,
                pyr.sign,
                EDGE_CENTROID,
            )
            fx, fy, fr, _, _ = fit_circles(cx, cy, edge, 3, max(0.6, 0.5 * step))
            good = np.isfinite(fr) & (fr > lo_px) & (fr < hi_px)
            if k < passes - 1:
                cx = np.ascontiguousarray(np.where(good, fx, cx))
                cy = np.ascontiguousarray(np.where(good, fy, cy))
                r0 = np.where(good, fr, r0)
                # the last pass searches 0.8-1.25 r, and at least SPAN_PX either side: on a
                # span hardly wider than the rim tolerance every ray would be "on" the
                # circle by chance, and the seen test would say nothing about small circles
                lo_px = np.maximum(np.minimum(0.8 * r0, r0 - SPAN_PX), 0.3 * r0)
                hi_px = np.maximum(1.25 * r0, r0 + SPAN_PX)
        # evidence, from the last pass's rays (origin cx, cy)
        px = edge * np.cos(theta)[None, :]
        py = edge * np.sin(theta)[None, :]
        res = np.abs(np.hypot(px - (fx - cx)[:, None], py - (fy - cy)[:, None]) - fr[:, None])
        tol = np.maximum(RIM_TOLERANCE_PX, RIM_TOLERANCE_FRACTION * fr)
        if RIM_TOLERANCE_WIDTH > 0:
            # a blurred edge is located only to a fraction of its own width
            width = edge_widths(img, cx, cy, edge, step, np.ascontiguousarray(0.4 * r0), pyr.sign)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                w_med = row_nanmedian(width)
            tol = np.maximum(tol, RIM_TOLERANCE_WIDTH * np.nan_to_num(w_med))
        tol = tol[:, None]
        sigma_d = edge_noise(pyr.noise[level], fx, fy, sigma_s)
        with np.errstate(invalid="ignore"):
            snr_ray = strength / sigma_d[:, None]
            on = (res <= tol) & (snr_ray >= RAY_SIGMAS)
            resid = np.where(res <= tol, res, np.nan)
        seen = on.sum(axis=1) / n_rays
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            snr = row_nanmedian(np.where(on, snr_ray, np.nan))
            con = row_nanmedian(np.where(on, strength, np.nan))
            rms = np.sqrt(np.nanmean(resid**2, axis=1))
        good &= seen > 0
        out["x"][sel] = np.where(good, (fx + 0.5) * f - 0.5, np.nan)
        out["y"][sel] = np.where(good, (fy + 0.5) * f - 0.5, np.nan)
        out["r"][sel] = np.where(good, fr * f, np.nan)
        out["seen"][sel] = np.where(good, seen, 0.0)
        out["snr"][sel] = snr
        out["contrast"][sel] = con / f
        out["rms"][sel] = rms / fr
        # chance that a ray's edge falls on the circle when it lies anywhere in the span
        out["chance"][sel] = np.minimum(2.0 * tol[:, 0] / np.maximum(hi_px - lo_px, 1e-9), 1.0)
    out["moved"] = np.hypot(out["x"] - x, out["y"] - y) / r
    return out


def region_contrast(pyr: Pyramid, x, y, r, *, n_rays: int = N_RAYS) -> np.ndarray:
    """How much a particle's interior differs from its surroundings, in their spread.

    ``(median inside - median outside) / sqrt(s_in² + s_out²)``, with the inside sampled on
    rays at 0.2-0.75 r and the outside at 1.15-1.45 r, ``s`` their robust spreads (1.4826
    MAD), on each particle's own pyramid level (lightly smoothed). A disk is a region of
    its own: positive and of order one or more even with fringes inside; a circle drawn
    on texture has an inside and an outside alike (about 0).
    """
    x, y, r = (np.asarray(v, float) for v in (x, y, r))
    out = np.full(len(x), np.nan)
    if len(x) == 0:
        return out
    from clogkit.vision.kernels import row_nanmedian, sample_points

    lv = pyr.level_of(r)
    theta = 2.0 * np.pi * np.arange(n_rays) / n_rays
    rin = np.array([0.2, 0.4, 0.6, 0.75])
    rout = np.array([1.15, 1.3, 1.45])
    for level in np.unique(lv):
        sel = np.flatnonzero(lv == level)
        f = float(2**level)
        img = pyr.smoothed(level, 1.0)
        cx = ((x[sel] + 0.5) / f - 0.5)[:, None, None]
        cy = ((y[sel] + 0.5) / f - 0.5)[:, None, None]
        rr = (r[sel] / f)[:, None, None]

        n = len(sel)

        def ring(fr, cx=cx, cy=cy, rr=rr, img=img, n=n):
            xs = (cx + fr[None, None, :] * rr * np.cos(theta)[None, :, None]).ravel()
            ys = (cy + fr[None, None, :] * rr * np.sin(theta)[None, :, None]).ravel()
            v = pyr.sign * sample_points(img, np.ascontiguousarray(xs), np.ascontiguousarray(ys))
            return v.reshape(n, -1)

        vi, vo = ring(rin), ring(rout)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            mi, mo = row_nanmedian(vi), row_nanmedian(vo)
            si = 1.4826 * row_nanmedian(np.abs(vi - mi[:, None]))
            so = 1.4826 * row_nanmedian(np.abs(vo - mo[:, None]))
        out[sel] = (mi - mo) / np.sqrt(si**2 + so**2 + 1e-12)
    return out
