"""Particle detection: the shared parts, and the public entry points.

Each particle *look* is one module of :mod:`clogkit.vision.looks` (``auto``, ``disk``,
``ring``, ``core``, ``bead``) behind the table :data:`clogkit.vision.looks.LOOKS`; this
module holds what they share and the API callers use (:func:`locate`, :class:`Detector`,
:func:`calibrate`, :class:`DetectorSettings`, the ROI/mask helpers). Why and how: see
``docs/video_analysis.md``.

Shared here:

1. **One channel, particles bright.** Grey frames are used as they are; colour frames
   are projected on the first principal component of their pixel colours (the direction
   that best separates particles from background, whatever the colours). The sign is
   chosen so particles are bright (``polarity``: ``"bright"`` particles on a darker
   background, ``"dark"`` on a lighter one, or ``"auto"``).
2. **Single-scale candidates** (the ``disk``/``ring``/``core`` looks): local maxima of a
   scale-normalised Laplacian of Gaussian at sigma = r/√2 (or of a disk-minus-rim matched
   filter), on a block-averaged copy of the frame, with OpenCV.
3. **Refinement**: from each candidate, 32 rays sample the (lightly smoothed) frame; on
   each ray the particle edge is the steepest intensity drop (sub-pixel by a parabola);
   a robust algebraic circle fit to those edge points gives the centre and the radius
   (:mod:`clogkit.vision.kernels`). Rays that run into a neighbour, a wall or off the
   frame are the fit's outliers, so a particle cut by the frame edge is still sized from
   its visible arc (and flagged). The ``auto`` look runs the same kernels at each
   particle's own scale (:mod:`clogkit.vision.evidence`).

:class:`Detector` fixes the automatic choices (polarity, colour projection, and for the
single-scale looks diameter, thresholds, rim width) on a first frame and then runs on
every frame of a video.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd

from clogkit.errors import InputError, ParameterError
from clogkit.vision.looks import LOOKS as _LOOK_TABLE

#: Columns of a detections table written by :func:`locate` (``frame, x, y, r`` first).
DETECTION_COLUMNS = ("frame", "x", "y", "r", "score", "contrast", "rms", "edge")

N_RAYS = 32

#: Particle looks, by name (the table: :data:`clogkit.vision.looks.LOOKS`): ``auto`` (any
#: round particle, each at its own scale), plain disks, ringed disks (outer edge), ringed
#: disks sized from the rim's inner edge (grey emulsion videos), translucent coloured
#: beads (hydrogel videos).
LOOKS = tuple(_LOOK_TABLE)


@dataclass(frozen=True)
class DetectorSettings:
    """Everything :class:`Detector` decided about a video, to reuse on each frame.

    Attributes
    ----------
    diameter : float
        Nominal particle diameter, px.
    polarity : {"bright", "dark"}
        Whether particles are brighter or darker than what surrounds them.
    look : {"disk", "ring"}
        ``"ring"`` for a bright disk with a dark rim (emulsion droplets).
    projection : tuple of 3 floats or None
        Weights turning an RGB frame into one channel (None for grey frames).
    offset, gain : float
        Intensity normalisation of that channel (value = (raw - offset) * gain).
    peak_threshold : float
        Minimum Laplacian-of-Gaussian response of a candidate.
    min_contrast : float
        Minimum median edge drop (normalised intensity per px) of a kept particle.
    rim_width : float
        Width of the dark rim of ring-look particles, px, added to the inner radius.
    interior_level, interior_tol : float
        Typical intensity inside a particle and the accepted deviation from it (0: no
        check); rejects look-alike gaps between particles.
    outer_fraction, inner_radius : float
        ``look="core"``: particles are found and fitted on the inner edge of their dark
        rim (typical radius ``inner_radius``, px) and the outer radius is that edge's
        radius times ``outer_fraction`` (see :func:`calibrate_core`).
    r_min, r_max : float
        ``look="auto"``: the radius range searched in a video's later frames, px: the
        radii found on the calibration frame ±30 % (that frame itself is searched over
        the whole range or the hint); ``diameter`` is then the median diameter found.
    quantum : float
        ``look="auto"``: quantisation step of the channel (floor of the noise estimate).
    """

    diameter: float
    polarity: str = "bright"
    look: str = "disk"
    projection: tuple[float, float, float] | None = None
    offset: float = 0.0
    gain: float = 1.0
    peak_threshold: float = 0.0
    min_contrast: float = 0.0
    rim_width: float = 0.0
    interior_level: float = 0.0
    interior_tol: float = 0.0
    outer_fraction: float = 0.0
    inner_radius: float = 0.0
    r_min: float = 0.0
    r_max: float = 0.0
    quantum: float = 0.0

    def to_dict(self) -> dict:
        """Plain-dict form (for provenance)."""
        return asdict(self)


# ---------------------------------------------------------------------------------------
# channel handling
# ---------------------------------------------------------------------------------------
def _as_float(image: np.ndarray) -> np.ndarray:
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] == 4:
        img = img[..., :3]
    if img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] != 3):
        raise ParameterError(f"expected a grey (H, W) or RGB (H, W, 3) image, got {img.shape}")
    out = img.astype(np.float32)
    if np.issubdtype(img.dtype, np.integer):  # bool is not an integer dtype here
        # divided in place: one new array (a frame of 21 MP is 84 MB of float32)
        out /= float(np.iinfo(img.dtype).max)
    return out


def colour_projection(image: np.ndarray, *, seed: int = 0) -> tuple[float, float, float]:
    """Unit RGB weights of the first principal component of the pixel colours.

    Parameters
    ----------
    image : ndarray (H, W, 3)

    Returns
    -------
    tuple of 3 floats, with a non-negative sum (sign convention; polarity fixes the rest).
    """
    raw = np.asarray(image)
    rng = np.random.default_rng(seed)
    if raw.ndim == 3 and raw.shape[2] in (3, 4) and raw.shape[0] * raw.shape[1] > 50_000:
        # only the sampled pixels converted (the conversion is per value: the same floats)
        flat = raw.reshape(-1, raw.shape[2])
        sample = flat[rng.choice(len(flat), 50_000, replace=False), :3]
        pixels = _as_float(sample[:, None, :]).reshape(-1, 3)
    else:
        pixels = _as_float(image).reshape(-1, 3)
    centred = pixels - pixels.mean(axis=0)
    cov = centred.T @ centred / max(len(centred) - 1, 1)
    values, vectors = np.linalg.eigh(cov)
    v = vectors[:, -1]
    if values[-1] <= 1e-12:
        v = np.array([0.299, 0.587, 0.114])
    if v.sum() < 0:
        v = -v
    v = v / np.linalg.norm(v)
    return float(v[0]), float(v[1]), float(v[2])


def to_channel(image: np.ndarray, settings: DetectorSettings) -> np.ndarray:
    """The single normalised float32 channel in which particles are bright."""
    img = _as_float(image)
    if img.ndim == 3:
        w = settings.projection or (0.299, 0.587, 0.114)
        img = img[..., 0] * w[0] + img[..., 1] * w[1] + img[..., 2] * w[2]
    img = (img - settings.offset) * settings.gain
    if settings.polarity == "dark":
        img = -img
    return np.ascontiguousarray(img, dtype=np.float32)


def _raw_channel(image: np.ndarray, projection) -> np.ndarray:
    img = _as_float(image)
    if img.ndim == 3:
        w = projection or (0.299, 0.587, 0.114)
        img = img[..., 0] * w[0] + img[..., 1] * w[1] + img[..., 2] * w[2]
    # _as_float's array is a new one: no second copy when it is float32 already
    return img.astype(np.float32, copy=False)


def _calibration_input(image) -> tuple[tuple | None, np.ndarray]:
    """The colour projection (None for grey) and the raw channel a calibration works on.

    Raises :class:`~clogkit.errors.ParameterError` for a frame without contrast.
    """
    img = np.asarray(image)
    projection = colour_projection(img) if img.ndim == 3 and img.shape[2] >= 3 else None
    raw = _raw_channel(img, projection)
    if float(raw.std()) < 1e-4:
        raise ParameterError("the image is blank (no contrast)")
    return projection, raw


def _channel_levels(raw: np.ndarray) -> tuple[float, float]:
    """Offset and gain that map the raw channel's 1st..99th percentile onto 0..1."""
    lo, hi = _percentiles(raw, (1.0, 99.0))
    return float(lo), float(1.0 / max(hi - lo, 1e-6))


def _percentiles(raw: np.ndarray, qs) -> np.ndarray:
    """``np.percentile(raw, qs)`` (its default linear method, the same float64 values)
    of a float32 channel: the order statistics by a radix select
    (:func:`clogkit.vision.kernels.order_statistics`) instead of a partition of a copy,
    then NumPy's interpolation step by step. Other dtypes, and a channel holding a nan,
    go to ``np.percentile`` itself."""
    from clogkit.vision.kernels import order_statistics

    a = np.asarray(raw)
    n = a.size
    if a.dtype != np.float32 or n == 0:
        return np.percentile(a, list(qs))
    # numpy's _quantile / _get_indexes / _lerp (method="linear")
    q = np.true_divide(np.asarray(qs, float), 100)
    virtual = (n - 1) * q
    prev = np.floor(virtual)
    nxt = prev + 1
    top = virtual >= n - 1
    prev[top] = n - 1
    nxt[top] = n - 1
    prev, nxt = prev.astype(np.intp), nxt.astype(np.intp)
    stats, has_nan = order_statistics(np.ascontiguousarray(a).ravel(), np.concatenate([prev, nxt]))
    if has_nan:
        return np.percentile(a, list(qs))
    below, above = stats[: len(q)], stats[len(q) :]
    gamma = np.asanyarray(virtual - prev, dtype=virtual.dtype)
    diff = above - below
    out = np.add(below, diff * gamma)
    np.subtract(above, diff * (1 - gamma), out=out, where=gamma >= 0.5, casting="unsafe")
    return out


# ---------------------------------------------------------------------------------------
# candidates
# ---------------------------------------------------------------------------------------
def _downsample_factor(radius: float) -> int:
    # keep at least ~5 px of radius after block averaging
    return max(1, int(radius // 5))


def log_response(channel: np.ndarray, radius: float, factor: int) -> np.ndarray:
    """Scale-normalised -LoG at sigma = radius/√2 on a ``factor``-block-averaged copy."""
    import cv2

    img = channel
    if factor > 1:
        h, w = img.shape
        img = cv2.resize(img, (w // factor, h // factor), interpolation=cv2.INTER_AREA)
    sigma = max(radius / factor / math.sqrt(2.0), 0.8)
    blurred = cv2.GaussianBlur(img, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)
    lap = cv2.Laplacian(blurred, cv2.CV_32F, ksize=3, borderType=cv2.BORDER_REPLICATE)
    return -(sigma**2) * lap


def ring_response(channel: np.ndarray, inner: float, rim: float, factor: int) -> np.ndarray:
    """Matched filter of a ring-look particle: mean of a disk minus mean of its rim.

    The response does not depend on what lies outside the rim (background or neighbours),
    so a particle whose interior is darker than the background still peaks at its centre.
    """
    import cv2

    img = channel
    if factor > 1:
        h, w = img.shape
        img = cv2.resize(img, (w // factor, h // factor), interpolation=cv2.INTER_AREA)
    ri = max(inner / factor, 1.5)
    ro = ri + max(rim / factor, 1.0)
    half = int(math.ceil(ro)) + 1
    yy, xx = np.mgrid[-half : half + 1, -half : half + 1]
    rr = np.hypot(xx, yy)
    disk = np.clip(0.7 * ri - rr + 0.5, 0.0, 1.0)
    ring = np.clip(ro - rr + 0.5, 0.0, 1.0) - np.clip(ri - rr + 0.5, 0.0, 1.0)
    kernel = disk / disk.sum() - ring / max(ring.sum(), 1e-9)
    out = cv2.filter2D(img, cv2.CV_32F, kernel.astype(np.float32), borderType=cv2.BORDER_REPLICATE)
    return cv2.GaussianBlur(out, (0, 0), max(0.15 * ri, 0.7))


def _peaks(response: np.ndarray, radius_ds: float, threshold: float):
    import cv2

    from clogkit.vision.kernels import footprint_maxima

    # maxima of the response over an elliptical footprint of the radius (the pixels that
    # equal their cv2.dilate, found from the pixels above threshold only), border excluded
    size = max(3, int(round(1.0 * radius_ds)) | 1)
    ky, kx = np.nonzero(cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size)))
    dy, dx = (ky - size // 2).astype(np.int64), (kx - size // 2).astype(np.int64)
    nearest = np.argsort(dy * dy + dx * dx, kind="stable")
    # the comparison in NumPy's type of `response > threshold`
    level = np.result_type(response, threshold).type(threshold)
    mask = footprint_maxima(response, level, dy[nearest], dx[nearest])
    ii, jj = np.nonzero(mask)
    if len(ii) == 0:
        return np.empty(0), np.empty(0), np.empty(0)
    # quadratic sub-pixel refinement in the block-averaged image
    c = response[ii, jj]
    dx = 0.5 * (response[ii, jj + 1] - response[ii, jj - 1])
    dy = 0.5 * (response[ii + 1, jj] - response[ii - 1, jj])
    dxx = response[ii, jj + 1] - 2 * c + response[ii, jj - 1]
    dyy = response[ii + 1, jj] - 2 * c + response[ii - 1, jj]
    with np.errstate(divide="ignore", invalid="ignore"):
        ox = np.where(dxx < 0, -dx / dxx, 0.0)
        oy = np.where(dyy < 0, -dy / dyy, 0.0)
    ox = np.clip(np.nan_to_num(ox), -0.5, 0.5)
    oy = np.clip(np.nan_to_num(oy), -0.5, 0.5)
    return jj + ox, ii + oy, c


def candidates(
    channel: np.ndarray, radius: float, threshold: float, *, rim: float = 0.0
) -> pd.DataFrame:
    """Candidate centres (full-resolution px) and their filter response.

    ``radius`` is the inner radius for ring looks (``rim > 0``: ring matched filter),
    the particle radius otherwise (Laplacian of Gaussian).
    """
    factor = _downsample_factor(radius)
    resp = (
        ring_response(channel, radius, rim, factor)
        if rim > 0
        else log_response(channel, radius, factor)
    )
    xs, ys, vals = _peaks(resp, radius / factor, threshold)
    # block (i, j) of a factor-f average covers pixels f*i .. f*i + f - 1
    return pd.DataFrame(
        {"x": (xs + 0.5) * factor - 0.5, "y": (ys + 0.5) * factor - 0.5, "peak": vals}
    )


# ---------------------------------------------------------------------------------------
# refinement
# ---------------------------------------------------------------------------------------
def ray_sigma(radius: float, *, per_radius: float = 1.0 / 12.0, floor: float = 0.6) -> float:
    """Gaussian smoothing (σ, px) of the single-scale looks' ray profiles at ``radius``."""
    return float(np.clip(radius * per_radius, floor, 2.0))


def _smooth_for_rays(channel: np.ndarray, radius: float, **smoothing) -> np.ndarray:
    """``channel`` smoothed for rays at ``radius`` (:func:`ray_sigma`, with ``smoothing``:
    ``per_radius``, ``floor``)."""
    import cv2

    sigma = ray_sigma(radius, **smoothing)
    return cv2.GaussianBlur(channel, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)


def refine(
    smooth: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    radius: np.ndarray | float,
    *,
    ring: bool = False,
    n_rays: int = N_RAYS,
    passes: int = 2,
    width: float | None = None,
    span: tuple[float, float] = (0.45, 1.55),
) -> dict[str, np.ndarray]:
    """Refine centres and radii by ray edges and a robust circle fit.

    Parameters
    ----------
    smooth : ndarray (H, W), float32
        The particles-bright channel, lightly smoothed.
    x, y : ndarray
        Initial centres, px.
    radius : float or ndarray
        Expected radius (of the inner edge, for ``ring``), px.
    ring : bool
        Also measure where the intensity rises after the rim (``rise`` rays).
    span : (float, float)
        First-pass search range along each ray, in units of ``radius`` (the second pass
        searches 0.7–1.3 of the first pass's radius).

    Returns
    -------
    dict with ``x, y, r, inliers, rms, contrast`` (P,) and ``edge, rise`` (P, n_rays):
    each ray's edge distance from ``ray_x, ray_y`` (P,), the centres the last pass cast
    its rays from (ray ``k`` at angle 2πk / n_rays); ``tolerance`` (P,): the distance
    from the fitted circle within which a ray's edge counts as an inlier, px.
    """
    from clogkit.vision.kernels import fit_circles, ray_edges, row_nanmedian

    # writable copies: numba compiles again for read-only arrays (docs/architecture.md)
    x = np.array(x, dtype=np.float64)
    y = np.array(y, dtype=np.float64)
    r0 = np.broadcast_to(np.asarray(radius, dtype=np.float64), x.shape).copy()
    lo, hi = span
    out = {}
    for k in range(passes):
        step = float(np.clip(np.median(r0) / 16.0, 0.25, 1.0)) if len(r0) else 0.5
        edge, strength, rise, minimum = ray_edges(
            smooth, x, y, lo * r0, hi * r0, n_rays, step, ring
        )
        fx, fy, fr, inl, rms = fit_circles(x, y, edge, 3, max(0.6, 0.5 * step))
        ray_x, ray_y = x, y
        good = np.isfinite(fr)
        # keep the previous estimate where the fit failed
        x = np.where(good, fx, x)
        y = np.where(good, fy, y)
        if k < passes - 1:
            r0 = np.where(good & (fr > 0.4 * r0) & (fr < 1.8 * r0), fr, r0)
            lo, hi = 0.7, 1.3
        out = {
            "x": x,
            "y": y,
            "r": np.where(good, fr, np.nan),
            "inliers": inl,
            "rms": rms,
            "edge": edge,
            "rise": rise,
            "minimum": minimum,
            "ray_x": ray_x,
            "ray_y": ray_y,
            "tolerance": np.full(len(x), max(0.6, 0.5 * step)),
        }
        strength = np.where(np.isfinite(edge), strength, np.nan)
        rows = np.isfinite(strength).any(axis=1)
        contrast = np.zeros(len(x))
        if rows.any():
            # np.nanmedian(..., axis=1)'s values, without its masked-array overhead
            contrast[rows] = row_nanmedian(strength[rows])
        out["contrast"] = contrast
    return out


def interior_mean(smooth: np.ndarray, x, y, r) -> np.ndarray:
    """Mean intensity at 9 points within 0.35 r of each centre (compared with
    :attr:`DetectorSettings.interior_level`, the typical value a look calibrated)."""
    from clogkit.vision.kernels import sample_points

    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    rr = np.where(np.isfinite(r), r, 0.0) * 0.35
    offsets = [(0, 0)] + [(math.cos(a), math.sin(a)) for a in np.arange(8) * math.pi / 4]
    total = np.zeros(len(x))
    for ox, oy in offsets:
        v = sample_points(
            smooth, np.ascontiguousarray(x + ox * rr), np.ascontiguousarray(y + oy * rr)
        )
        total += np.nan_to_num(v, nan=0.0)
    return total / len(offsets)


def _neighbours(tree, xy, radius):
    """Each point of ``xy`` with the tree's points within its ``radius`` (a value or one
    per point), flattened: owner index, neighbour index, in the tree's order for each
    point."""
    lists = tree.query_ball_point(xy, radius, return_sorted=False)
    counts = np.fromiter((len(v) for v in lists), np.intp, len(lists))
    owner = np.repeat(np.arange(len(lists)), counts)
    nbr = np.fromiter((j for v in lists for j in v), np.intp, int(counts.sum()))
    return owner, nbr


def _unique_points(pts: np.ndarray, radius: float) -> np.ndarray:
    """Mask keeping the first of every group of points closer than ``radius``."""
    from scipy.spatial import cKDTree

    keep = np.ones(len(pts), dtype=bool)
    for i, j in sorted(cKDTree(pts).query_pairs(radius)):
        if keep[i] and keep[j]:
            keep[j] = False
    return keep


def _dedupe(df: pd.DataFrame, *, reach: float = 0.6, by_evidence: bool = False) -> pd.DataFrame:
    """Drop detections within ``reach`` radii (of the larger one) of a better one.

    Better: more rays on the circle, then more contrast; with ``by_evidence``, the larger
    product of the two (the edge evidence), which a phantom circle fitted across parts of
    two overlapping beads has less of than the bead it overlaps.
    """
    from scipy.spatial import cKDTree

    if len(df) < 2:
        return df
    if by_evidence:
        order = np.argsort(-(df["score"].to_numpy() * df["contrast"].to_numpy()), kind="stable")
    else:
        order = np.lexsort((-df["contrast"].to_numpy(), -df["score"].to_numpy()))
    df = df.iloc[order].reset_index(drop=True)
    pts = df[["x", "y"]].to_numpy()
    r = df["r"].to_numpy()
    r_max = float(np.nanmax(r))
    keep = np.ones(len(df), dtype=bool)
    # greedy in order of merit: the pairs sorted by (better, worse) visit a row's own
    # suppressors (better rows) before it suppresses any worse one
    pairs = cKDTree(pts).query_pairs(reach * r_max, output_type="ndarray")
    if len(pairs):
        i, j = pairs.min(axis=1), pairs.max(axis=1)
        close = np.hypot(*(pts[i] - pts[j]).T) < reach * np.maximum(r[i], r[j])
        i, j = i[close], j[close]
        order = np.lexsort((j, i))
        for a, b in zip(i[order].tolist(), j[order].tolist()):
            if keep[a] and keep[b]:
                keep[b] = False
    return df[keep]


def above_noise(ref: dict, noise: np.ndarray, sigma_s: float) -> np.ndarray:
    """Circles of :func:`refine` whose median edge drop is significant against the noise.

    The median edge drop (``ref["contrast"]``, channel units per px) must reach
    ``RAY_SIGMAS`` standard deviations of the slope of the channel's noise smoothed by
    ``sigma_s`` (px): each ray's edge is the steepest of its samples, and on pure noise
    that rarely reaches 3.5 σ, so circles fitted to noise or texture fail the test
    whatever a calibration's floors are.

    Parameters
    ----------
    ref : dict
        :func:`refine` output (``x, y, contrast``).
    noise : ndarray
        The channel's pixel-noise map (:func:`~clogkit.vision.evidence.noise_map`).
    sigma_s : float
        Smoothing of the channel ``ref``'s rays were cast on, px (:func:`ray_sigma`).

    Returns
    -------
    ndarray of bool, ``(P,)``
    """
    from clogkit.vision.evidence import RAY_SIGMAS, edge_noise

    slope_sd = edge_noise(noise, ref["x"], ref["y"], sigma_s)
    with np.errstate(invalid="ignore"):
        return ref["contrast"] >= RAY_SIGMAS * slope_sd


def _validate(
    ref, x0, y0, r_nominal, settings_min_contrast, n_rays, shape, rms_frac=0.06, *, noise, sigma_s
):
    """Candidates of :func:`refine` that are particles at ``r_nominal``: the fit's own
    tests (inliers, residual, radius, centre), the calibrated contrast floor, and an edge
    drop above the noise (:func:`above_noise` with ``noise``, ``sigma_s``)."""
    r = ref["r"]
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(r)
        ok &= above_noise(ref, noise, sigma_s)
        ok &= ref["inliers"] >= 0.5 * n_rays
        # textured plain disks (coins) fit less tightly than synthetic or ringed ones
        ok &= ref["rms"] <= np.maximum(rms_frac * r, 0.5)
        ok &= (r > 0.55 * r_nominal) & (r < 1.7 * r_nominal)
        ok &= ref["contrast"] >= settings_min_contrast
        # a real particle keeps its centre near the candidate
        ok &= np.hypot(ref["x"] - x0, ref["y"] - y0) < 0.6 * r_nominal
        # centre inside the image
        ok &= (ref["x"] >= -0.5) & (ref["x"] <= shape[1] - 0.5)
        ok &= (ref["y"] >= -0.5) & (ref["y"] <= shape[0] - 0.5)
    return ok


def to_channel_from_raw(raw: np.ndarray, settings: DetectorSettings) -> np.ndarray:
    """Normalise and orient a raw single channel (see :func:`to_channel`)."""
    # the same float32 operations as (raw - offset) * gain, in place on one new array
    img = raw - settings.offset
    img *= settings.gain
    if settings.polarity == "dark":
        np.negative(img, out=img)
    return np.ascontiguousarray(img, dtype=np.float32)


def calibrate(
    image: np.ndarray,
    *,
    diameter: float | tuple[float, float] | None = None,
    polarity: str = "auto",
    look: str = "auto",
    n_rays: int = N_RAYS,
) -> DetectorSettings:
    """Decide the detector's settings from one representative frame.

    Parameters
    ----------
    image : ndarray
        Grey (H, W) or RGB (H, W, 3) frame showing particles.
    diameter : float or (float, float), optional
        Particle diameter, px (default: estimated). For ``look="auto"`` a hint: a value
        (searched within a factor 1.5) or a ``(d_min, d_max)`` range; the single-scale
        looks take a range's geometric mean.
    polarity : {"auto", "bright", "dark"}
        ``"auto"`` tries both and keeps the one that finds more well-fitted circles.
    look : str
        One of :data:`LOOKS` (see :mod:`clogkit.vision.looks`).

    Raises
    ------
    ParameterError
        If no particle can be found.
    """
    from clogkit.vision.looks import get_look

    if polarity not in ("auto", "bright", "dark"):
        raise ParameterError(f"polarity must be auto, bright or dark, got {polarity!r}")
    module = get_look(look)
    if look != "auto" and diameter is not None and np.ndim(diameter) == 1:
        lo, hi = (float(v) for v in diameter)
        diameter = math.sqrt(lo * hi) if lo > 0 and hi > 0 else lo
    return module.calibrate(image, diameter=diameter, polarity=polarity, n_rays=n_rays)


class Detector:
    """Particle detector for one video: calibrated once, then applied to every frame.

    Parameters
    ----------
    diameter, polarity, look :
        As for :func:`calibrate`; ``None``/``"auto"`` are decided on the first frame.
    settings : DetectorSettings, optional
        Use these instead of calibrating.

    Examples
    --------
    >>> from clogkit.artificial import synthetic_frame
    >>> sf = synthetic_frame((256, 256), material="hydrogel", diameter=24.0, seed=2)
    >>> det = Detector(look="ring")
    >>> found = det(sf.image)
    >>> abs(len(found) - len(sf.truth)) <= 2
    True
    """

    def __init__(
        self,
        *,
        diameter: float | tuple[float, float] | None = None,
        polarity: str = "auto",
        look: str = "auto",
        settings: DetectorSettings | None = None,
        n_rays: int = N_RAYS,
    ):
        self.diameter = diameter
        self.polarity = polarity
        self.look = look
        self.settings = settings
        self.n_rays = n_rays

    def calibrate(self, image: np.ndarray) -> DetectorSettings:
        """Fix the settings from ``image`` and return them."""
        self.settings = calibrate(
            image,
            diameter=self.diameter,
            polarity=self.polarity,
            look=self.look,
            n_rays=self.n_rays,
        )
        return self.settings

    def __call__(self, image: np.ndarray, frame: int = 0, *, region=None) -> pd.DataFrame:
        """Detections of one frame: ``frame, x, y, r, score, contrast, rms, edge``.

        ``region`` (bool, the image's height × width, optional): where particles can be
        (the hopper chamber, a user's mask), for the looks that use it (the ``bead``
        look's hole search takes the rest as occupied). It does not drop detections:
        :func:`detect_in_region` does.

        ``x, y, r`` in px (image coordinates, pixel centres at integers); ``score``: the
        fraction of rays on the fitted circle (``auto``: of rays whose edge is on the
        circle *and* above 4 σ of the local noise, the rim seen); ``contrast``: median
        edge drop (channel units per px); ``rms``: circle-fit residual, px; ``edge``: the
        circle is cut by the image border. The ``auto`` look adds ``snr``: the median
        edge drop of the rim seen, in standard deviations of the local noise's derivative.
        """
        from clogkit.vision.looks import get_look

        if region is not None and np.shape(region) != np.shape(image)[:2]:
            h, w = np.shape(image)[:2]
            rh, rw = np.shape(region)[:2]
            raise ParameterError(f"the region is {rw}x{rh} px, the image {w}x{h}")
        if self.settings is None:
            module = get_look(self.look)
            both = getattr(module, "calibrate_detect", None)
            if both is not None:
                # a look that finds the particles while calibrating returns them too
                self.settings, found = both(
                    image, diameter=self.diameter, polarity=self.polarity, frame=frame
                )
                return found
            self.calibrate(image)
        channel = to_channel(image, self.settings)
        module = get_look(self.settings.look)
        return module.detect(channel, self.settings, frame, n_rays=self.n_rays, region=region)


def locate(
    image: np.ndarray,
    *,
    diameter: float | tuple[float, float] | None = None,
    polarity: str = "auto",
    look: str = "auto",
    frame: int = 0,
    settings: DetectorSettings | None = None,
) -> pd.DataFrame:
    """Detect every disk in one image (calibrating on that image unless ``settings``).

    Parameters
    ----------
    image : ndarray
        Grey (H, W) or RGB (H, W, 3).
    diameter : float or (float, float), optional
        Particle diameter or range, px (estimated when omitted; see :func:`calibrate`).
    polarity : {"auto", "bright", "dark"}
    look : str
        One of :data:`LOOKS`; ``"auto"`` (default) for any round particle.
    frame : int
        Frame number written in the ``frame`` column.
    settings : DetectorSettings, optional

    Returns
    -------
    pandas.DataFrame
        The detections table (see :meth:`Detector.__call__`).
    """
    det = Detector(diameter=diameter, polarity=polarity, look=look, settings=settings)
    return det(image, frame=frame)


def contact_ratio(detections: pd.DataFrame) -> float:
    """Median of (nearest-neighbour centre distance) / (sum of the two radii).

    About 1 (or below, for overlapping beads) when the circles lie on the particles'
    outer edges in a pile; larger by about 2 rim / d when they lie on an inner edge.
    NaN with fewer than 3 detections.
    """
    from scipy.spatial import cKDTree

    if len(detections) < 3:
        return float("nan")
    xy = detections[["x", "y"]].to_numpy(dtype=float)
    r = detections["r"].to_numpy(dtype=float)
    dist, idx = cKDTree(xy).query(xy, k=2)
    return float(np.median(dist[:, 1] / (r + r[idx[:, 1]])))


def size_summary(detections: pd.DataFrame, *, exclude: tuple[str, ...] = ("edge", "wall")):
    """Mean diameter, its standard deviation and the count of unflagged detections.

    Returns
    -------
    (n, d, d_std) : (int, float, float), px
    """
    ok = np.ones(len(detections), dtype=bool)
    for flag in exclude:
        if flag in detections.columns:
            ok &= ~detections[flag].to_numpy(dtype=bool)
    d = 2.0 * detections["r"].to_numpy()[ok]
    if d.size == 0:
        return 0, float("nan"), float("nan")
    return int(d.size), float(d.mean()), float(d.std(ddof=1)) if d.size > 1 else 0.0


# ---------------------------------------------------------------------------------------
# region of interest, mask and diameter hint (CLI options, provenance)
# ---------------------------------------------------------------------------------------
def parse_diameter(text: str | None):
    """A ``--diameter`` hint: ``"28"`` (a value) or ``"20-40"`` (a range), px; None."""
    if text is None:
        return None
    parts = str(text).replace(":", "-").split("-")
    try:
        # an empty part ("-3", "20--40") is a minus sign, not a separator: refused
        vals = [float(p) for p in parts]
    except ValueError:
        vals = []
    if (
        len(vals) not in (1, 2)
        or not all(math.isfinite(v) and v > 2 for v in vals)
        or (len(vals) == 2 and vals[1] < vals[0])
    ):
        raise ParameterError(
            f"diameter must be a value or a range MIN-MAX in px, each > 2, got {text!r}"
        )
    return vals[0] if len(vals) == 1 else (vals[0], vals[1])


def parse_roi(text: str | None):
    """A ``--roi x0,y0,x1,y1`` (px, x1 > x0, y1 > y0; x1, y1 exclusive) or None."""
    if text is None:
        return None
    try:
        vals = [int(round(float(v))) for v in str(text).split(",")]
    except ValueError:
        vals = []
    if (
        len(vals) != 4
        or vals[0] < 0
        or vals[1] < 0
        or vals[2] <= vals[0] + 8
        or vals[3] <= vals[1] + 8
    ):
        raise ParameterError(
            f"roi must be x0,y0,x1,y1 in px with x1 > x0 and y1 > y0, got {text!r}"
        )
    return tuple(vals)


def read_mask(path) -> np.ndarray:
    """A mask image (non-zero: analysed) as a bool array; InputError naming the file."""
    import cv2

    from clogkit.io.video import quiet_native_output

    with quiet_native_output():  # libpng/libjpeg complaints become the one error below
        img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise InputError(path, "not a readable image (the mask: non-zero pixels are analysed)")
    mask = img > 0
    if not mask.any():
        raise InputError(path, "the mask is empty (no non-zero pixel)")
    return mask


def detect_in_region(detector, image, frame: int = 0, *, roi=None, mask=None) -> pd.DataFrame:
    """Detections of ``image`` inside ``roi`` (x0, y0, x1, y1) and ``mask`` (bool, H × W).

    The frame is cropped to the ROI (particles cut by it are flagged ``edge``) and the
    coordinates shifted back to the full frame; the detector is told the mask (its
    ``region``: where particles can be) and detections whose centre lies outside it are
    dropped.
    """
    img = np.asarray(image)
    h, w = img.shape[:2]
    if mask is not None and mask.shape != (h, w):
        raise ParameterError(f"the mask is {mask.shape[1]}x{mask.shape[0]} px, the frames {w}x{h}")
    x0 = y0 = 0
    if roi is not None:
        x0, y0, x1, y1 = roi
        if x1 > w or y1 > h:
            raise ParameterError(
                f"roi {x0},{y0},{x1},{y1} reaches past the {w}x{h} frame (x1 <= {w}, y1 <= {h})"
            )
        img = img[y0:y1, x0:x1]
    region = (
        None
        if mask is None
        else np.asarray(mask, dtype=bool)[y0 : y0 + img.shape[0], x0 : x0 + img.shape[1]]
    )
    found = detector(img, frame=frame, region=region)
    found = found.assign(x=found["x"] + x0, y=found["y"] + y0)
    if mask is not None and len(found):
        i = np.clip(np.round(found["y"].to_numpy()).astype(int), 0, h - 1)
        j = np.clip(np.round(found["x"].to_numpy()).astype(int), 0, w - 1)
        found = found[mask[i, j]].reset_index(drop=True)
    return found
