"""Detection of densely packed, touching, polydisperse disks: sub-pixel centre and radius.

Method (why: see ``docs/video_analysis.md``):

1. **One channel, particles bright.** Grey frames are used as they are; colour frames
   are projected on the first principal component of their pixel colours (the direction
   that best separates particles from background, whatever the colours). The sign is
   chosen so particles are bright (``polarity``: ``"bright"`` particles on a darker
   background, ``"dark"`` on a lighter one, or ``"auto"``).
2. **Candidates** are the local maxima of a scale-normalised Laplacian of Gaussian at
   sigma = r/√2, computed on a block-averaged copy of the frame (2–4× fewer pixels, same
   maxima) with OpenCV. Touching disks give separate maxima because each disk is its own
   bright blob at that scale.
3. **Refinement**: from each candidate, 32 rays sample the (lightly smoothed) frame; on
   each ray the particle edge is the steepest intensity drop (sub-pixel by a parabola);
   a robust algebraic circle fit to those edge points gives the centre and the radius.
   Rays that run into a neighbour, a wall or off the frame are the fit's outliers, so a
   particle cut by the frame edge is still sized from its visible arc (and flagged).
   The fit is repeated from the refined centre.
4. **Ring look** (back-lit emulsion droplets, translucent beads: a disk with a dark rim):
   the steepest drop is only the *inner* edge of the rim. On a ray into free space the
   boundary is where the intensity rises again after the rim; where two particles touch,
   their rims merge into one band twice as wide whose darkest line is the boundary. The
   rim width (measured once per video) tells the two kinds of ray apart.
5. **Validation**: a candidate is kept if enough rays agree on one circle, the circle
   is near the expected size and its edge contrast is real; duplicates are merged.

:class:`Detector` fixes the automatic choices (diameter, polarity, colour projection,
contrast threshold, rim width) on a first frame and then runs fast on every frame of a
video (about 20–40 ms for a 1024² frame with 800 particles on one core).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numpy as np
import pandas as pd

from clogkit.errors import InputError, ParameterError

#: Columns of a detections table written by :func:`locate` (``frame, x, y, r`` first).
DETECTION_COLUMNS = ("frame", "x", "y", "r", "score", "contrast", "rms", "edge")

N_RAYS = 32

#: Particle looks (:mod:`clogkit.vision.looks`): ``auto`` (any round particle, each at its
#: own scale), plain disks, ringed disks (outer edge), ringed disks sized from the rim's
#: inner edge (grey emulsion videos), translucent coloured beads (hydrogel videos).
LOOKS = ("auto", "disk", "ring", "core", "bead")

#: Smallest median edge drop of a core-look particle, normalised intensity per px.
MIN_CORE_CONTRAST = 0.15

#: Largest inner-edge circle residual of a detected core-look droplet, in units of the
#: inner radius (at least 0.4 px).
CORE_RMS_FRACTION = 0.12

#: Closest centre distance of two bead-look detections, in units of the larger radius.
#: The renderer's densest piles (g/F0 = 0.1) put centres at least 1.5 radii apart; a
#: phantom circle fitted across two touching beads sits about one radius from each
#: (at 1.0 some survived, 6 per 350 beads on validate's hydrogel s12; 1.25 starts to
#: merge real overlapping beads).
BEAD_MIN_SEPARATION = 1.15

#: Largest circle-fit residual of a bead-look detection, in units of its radius. Beads
#: in an overlapping pile have rays that pick a neighbour's rim (residual up to ~0.15 r);
#: phantom circles across two overlapping beads, which also fit that loosely, are removed
#: by the separation rule (``BEAD_MIN_SEPARATION``) instead.
BEAD_RMS_FRACTION = 0.18

#: Gaussian smoothing of the bead look's ray profiles when detecting (sigma in units of
#: the radius; calibration keeps r/12, whose scale search is the more stable). In an
#: overlapping pile a ray leaves its bead from the narrow, doubly tinted lens it shares
#: with a neighbour, and blurring that lens pushes the steepest drop outward: renderer
#: piles came out +3.3 % in radius at r/12, +2.3 % at r/20.
BEAD_RAY_SMOOTHING = 1.0 / 20.0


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
        ``look="auto"``: the radius range searched, px (``diameter`` is then the median
        diameter found on the calibration frame).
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
    if img.dtype == np.uint8:
        return img.astype(np.float32) / 255.0
    if img.dtype == np.uint16:
        return img.astype(np.float32) / 65535.0
    if img.dtype == bool:
        return img.astype(np.float32)
    out = img.astype(np.float32)
    if np.issubdtype(img.dtype, np.integer):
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
    img = _as_float(image)
    pixels = img.reshape(-1, 3)
    rng = np.random.default_rng(seed)
    if len(pixels) > 50_000:
        pixels = pixels[rng.choice(len(pixels), 50_000, replace=False)]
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
    return img.astype(np.float32)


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
    lo, hi = np.percentile(raw, [1.0, 99.0])
    return float(lo), float(1.0 / max(hi - lo, 1e-6))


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

    size = max(3, int(round(1.0 * radius_ds)) | 1)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))
    dil = cv2.dilate(response, kernel)
    mask = (response >= dil) & (response > threshold)
    mask[0, :] = mask[-1, :] = False
    mask[:, 0] = mask[:, -1] = False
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
def _smooth_for_rays(
    channel: np.ndarray, radius: float, *, per_radius: float = 1.0 / 12.0, floor: float = 0.6
) -> np.ndarray:
    import cv2

    sigma = float(np.clip(radius * per_radius, floor, 2.0))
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
    dict with ``x, y, r, inliers, rms, contrast`` (P,) and ``edge, rise`` (P, n_rays).
    """
    from clogkit.vision.kernels import fit_circles, ray_edges

    x = np.ascontiguousarray(x, dtype=np.float64)
    y = np.ascontiguousarray(y, dtype=np.float64)
    r0 = np.broadcast_to(np.asarray(radius, dtype=np.float64), x.shape).copy()
    lo, hi = span
    out = {}
    for k in range(passes):
        step = float(np.clip(np.median(r0) / 16.0, 0.25, 1.0)) if len(r0) else 0.5
        edge, strength, rise, minimum = ray_edges(
            smooth, x, y, lo * r0, hi * r0, n_rays, step, ring
        )
        fx, fy, fr, inl, rms = fit_circles(x, y, edge, 3, max(0.6, 0.5 * step))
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
        }
        strength = np.where(np.isfinite(edge), strength, np.nan)
        rows = np.isfinite(strength).any(axis=1)
        contrast = np.zeros(len(x))
        if rows.any():
            contrast[rows] = np.nanmedian(strength[rows], axis=1)
        out["contrast"] = contrast
    return out


def interior_level(smooth: np.ndarray, x, y, r) -> np.ndarray:
    """Mean intensity at 9 points within 0.35 r of each centre."""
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


def rim_width(refined: dict[str, np.ndarray]) -> float:
    """Width of the dark rim of ring-look particles, px (0 if it cannot be seen).

    On a free edge the band between the steepest drop (inner rim edge) and the steepest
    rise after the rim is one rim wide; where two droplets touch it is two rims wide, so
    the lower quartile of the band widths over all rays is the rim width.
    """
    band = refined["rise"] - refined["edge"]
    band = band[np.isfinite(band) & (band > 0)]
    if band.size < 10:
        return 0.0
    return float(np.percentile(band, 25))


def contact_rim_width(x, y, r_inner, *, min_pairs: int = 12) -> float:
    """Rim width of ring-look particles from the spacing of touching neighbours, px.

    In a pile, a particle's nearest neighbour touches it: their centre distance is
    ``r_i + r_j``, the sum of the *outer* radii, while the steepest drop gives the inner
    radii ``e_i, e_j``; half the difference is one rim (plus the blur's shift of the
    inner edge, which this corrects too). Median over particles; nan if fewer than
    ``min_pairs`` touch (then use :func:`rim_width`, which blur narrows: 20 beads of
    ``clogkit.artificial``'s hydrogel look came out 22 % small when 20 pairs were asked
    for).
    """
    from scipy.spatial import cKDTree

    pts = np.column_stack([x, y])
    keep = _unique_points(pts, 0.5 * np.median(r_inner)) if len(pts) else np.zeros(0, bool)
    pts, r_inner = pts[keep], np.asarray(r_inner)[keep]
    if len(pts) < min_pairs + 1:
        return float("nan")
    dist, idx = cKDTree(pts).query(pts, k=2)
    gap = 0.5 * (dist[:, 1] - r_inner - r_inner[idx[:, 1]])
    ratio = dist[:, 1] / (r_inner + r_inner[idx[:, 1]])
    # touching neighbours make the sharp peak of the spacing distribution (closer points
    # are spurious detections in gaps, farther ones neighbours that do not touch)
    hist, bins = np.histogram(ratio, bins=np.arange(0.8, 2.0, 0.02))
    if hist.max() < min_pairs / 4:
        return float("nan")
    mode = 0.5 * (bins[np.argmax(hist)] + bins[np.argmax(hist) + 1])
    touching = np.abs(ratio - mode) < 0.05 * mode
    if touching.sum() < min_pairs or mode > 1.6:
        return float("nan")
    return float(max(np.median(gap[touching]), 0.0))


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
    tree = cKDTree(pts)
    keep = np.ones(len(df), dtype=bool)
    for i in range(len(df)):
        if not keep[i]:
            continue
        for j in tree.query_ball_point(pts[i], reach * max(r[i], r_max)):
            if j > i and keep[j] and math.dist(pts[i], pts[j]) < reach * max(r[i], r[j]):
                keep[j] = False
    return df[keep]


def _validate(ref, x0, y0, r_nominal, settings_min_contrast, n_rays, shape, rms_frac=0.06):
    r = ref["r"]
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(r)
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


def _detect_channel(
    channel, settings: DetectorSettings, frame: int, *, n_rays=N_RAYS, return_all=False
):
    radius = settings.diameter / 2.0
    ring = settings.look == "ring"
    rim = max(settings.rim_width, 0.15 * radius) if ring else 0.0
    cand = candidates(channel, radius - rim if ring else radius, settings.peak_threshold, rim=rim)
    smooth = _smooth_for_rays(channel, radius)
    x0 = cand["x"].to_numpy()
    y0 = cand["y"].to_numpy()
    inner = max(radius - settings.rim_width, 1.0) if ring else radius
    ref = refine(smooth, x0, y0, inner, ring=ring, n_rays=n_rays)
    ok = _validate(
        ref,
        x0,
        y0,
        inner,
        settings.min_contrast,
        n_rays,
        channel.shape,
        rms_frac=0.06 if ring else 0.12,
    )
    ref["interior"] = interior_level(smooth, ref["x"], ref["y"], ref["r"])
    if settings.interior_tol > 0:
        ok &= np.abs(ref["interior"] - settings.interior_level) <= settings.interior_tol
    if return_all:
        return cand, ref, ok
    r = ref["r"][ok] + (settings.rim_width if ring else 0.0)
    df = pd.DataFrame(
        {
            "frame": np.full(int(ok.sum()), int(frame), dtype=np.int64),
            "x": ref["x"][ok],
            "y": ref["y"][ok],
            "r": r,
            "score": ref["inliers"][ok] / n_rays,
            "contrast": ref["contrast"][ok],
            "rms": ref["rms"][ok],
        }
    )
    df = _dedupe(df)
    h, w = channel.shape
    xr, yr, rr = df["x"].to_numpy(), df["y"].to_numpy(), df["r"].to_numpy()
    df["edge"] = (xr - rr < -0.5) | (yr - rr < -0.5) | (xr + rr > w - 0.5) | (yr + rr > h - 0.5)
    return df.sort_values(["y", "x"]).reset_index(drop=True)[list(DETECTION_COLUMNS)]


# ---------------------------------------------------------------------------------------
# automatic choices
# ---------------------------------------------------------------------------------------
def estimate_radius(channel: np.ndarray) -> float:
    """Typical radius of the bright blobs of ``channel``, px, by scale-space LoG.

    The scale-normalised LoG response at the blobs' centres peaks at sigma = r/√2; the
    smallest scale whose high-percentile response is a local maximum (and within half of
    the best) is taken, so the scale of a whole pile does not win over its particles.
    """
    import cv2

    h, w = channel.shape
    factor = max(1, int(math.ceil(max(h, w) / 512)))
    img = channel
    if factor > 1:
        img = cv2.resize(channel, (w // factor, h // factor), interpolation=cv2.INTER_AREA)
    sigmas = np.geomspace(1.0, max(min(img.shape) / 12.0, 2.0), 28)
    scores = np.empty(len(sigmas))
    for k, s in enumerate(sigmas):
        blurred = cv2.GaussianBlur(img, (0, 0), float(s), borderType=cv2.BORDER_REPLICATE)
        resp = -(s**2) * cv2.Laplacian(blurred, cv2.CV_32F, ksize=3)
        scores[k] = np.percentile(resp, 99.5)
    best = scores.max()
    if not best > 0:
        raise ParameterError("no bright blobs in the image")
    pick = int(np.argmax(scores))
    for k in range(1, len(sigmas) - 1):
        if scores[k] >= scores[k - 1] and scores[k] >= scores[k + 1] and scores[k] >= 0.5 * best:
            pick = k
            break
    s = sigmas[pick]
    if 0 < pick < len(sigmas) - 1:  # parabola in log sigma
        a, b, c = scores[pick - 1], scores[pick], scores[pick + 1]
        denom = a - 2 * b + c
        if denom < 0:
            off = 0.5 * (a - c) / denom
            s = float(np.exp(np.log(s) + off * np.log(sigmas[1] / sigmas[0])))
    return float(s * math.sqrt(2.0) * factor)


def _evidence(channel: np.ndarray, settings: DetectorSettings, radius: float, n_rays: int):
    """Image area covered by well-fitted circles near ``radius`` (inner radius for rings)."""
    probe = replace(
        settings,
        peak_threshold=0.0,
        min_contrast=0.0,
        rim_width=0.0,
        interior_tol=0.0,
        diameter=2.0 * radius,
    )
    cand, ref, ok = _detect_channel(channel, probe, 0, n_rays=n_rays, return_all=True)
    with np.errstate(invalid="ignore"):
        good = ok & (ref["inliers"] >= 0.75 * n_rays)
        good &= (ref["r"] > 0.7 * radius) & (ref["r"] < 1.45 * radius)
    if not good.any():
        return 0.0, cand, ref, good
    df = pd.DataFrame(
        {
            "x": ref["x"][good],
            "y": ref["y"][good],
            "r": ref["r"][good],
            "score": ref["inliers"][good],
            "contrast": ref["contrast"][good],
        }
    )
    df = _dedupe(df)
    # edge contrast times area: circles at the wrong scale are faint or few
    evidence = np.sum(df["contrast"].to_numpy() * np.pi * df["r"].to_numpy() ** 2)
    return float(evidence), cand, ref, good


def _calibrate_polarity(
    raw: np.ndarray, polarity: str, look: str, diameter: float | None, projection, n_rays: int
) -> tuple[DetectorSettings, float]:
    offset, gain = _channel_levels(raw)
    settings = DetectorSettings(
        diameter=diameter or 0.0,
        polarity=polarity,
        look=look,
        projection=projection,
        offset=offset,
        gain=gain,
    )
    channel = to_channel_from_raw(raw, settings)
    if diameter is None:
        # scan sizes: the right one explains the most image area with good circles
        h, w = channel.shape
        guesses = np.geomspace(3.0, max(min(h, w) / 6.0, 4.0), 14)
        areas = [_evidence(channel, settings, g, n_rays)[0] for g in guesses]
        k = int(np.argmax(areas))
        if areas[k] <= 0:
            return settings, 0.0
        inner = float(guesses[k])
    else:
        inner = diameter / 2.0 * (0.82 if look == "ring" else 1.0)
    area = 0.0
    for _ in range(4):
        area, cand, ref, good = _evidence(channel, settings, inner, n_rays)
        if not good.any():
            return settings, 0.0
        new_inner = float(np.median(ref["r"][good]))
        converged = abs(new_inner - inner) < 0.01 * inner
        inner = new_inner
        if converged:
            break
    area, cand, ref, good = _evidence(channel, settings, inner, n_rays)
    if not good.any():
        return settings, 0.0
    width = 0.0
    if look == "ring":
        width = contact_rim_width(ref["x"][good], ref["y"][good], ref["r"][good])
        if not np.isfinite(width):
            width = rim_width({k: v[good] for k, v in ref.items()})
    settings = replace(
        settings,
        diameter=2.0 * (inner + width) if diameter is None else float(diameter),
        rim_width=width,
        peak_threshold=float(0.25 * np.median(cand["peak"].to_numpy()[good])),
        min_contrast=float(0.35 * np.median(ref["contrast"][good])),
    )
    uniq = np.flatnonzero(good)[
        _unique_points(np.column_stack([ref["x"][good], ref["y"][good]]), 0.5 * inner)
    ]
    level = ref["interior"][uniq]
    med = float(np.median(level))
    spread = 1.4826 * float(np.median(np.abs(level - med)))
    settings = replace(settings, interior_level=med, interior_tol=max(5.0 * spread, 0.05))
    return settings, area


def to_channel_from_raw(raw: np.ndarray, settings: DetectorSettings) -> np.ndarray:
    """Normalise and orient a raw single channel (see :func:`to_channel`)."""
    img = (raw - settings.offset) * settings.gain
    if settings.polarity == "dark":
        img = -img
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


def calibrate_single_scale(
    image: np.ndarray,
    *,
    diameter: float | None = None,
    polarity: str = "auto",
    look: str = "disk",
    n_rays: int = N_RAYS,
) -> DetectorSettings:
    """Settings of the single-scale ``disk`` and ``ring`` looks (see :func:`calibrate`)."""
    if diameter is not None and not diameter > 2:
        raise ParameterError(f"diameter must be > 2 px, got {diameter!r}")
    projection, raw = _calibration_input(image)
    tries = ("bright", "dark") if polarity == "auto" else (polarity,)
    best = None
    for pol in tries:
        try:
            settings, quality = _calibrate_polarity(raw, pol, look, diameter, projection, n_rays)
        except ParameterError:
            continue
        if best is None or quality > best[1]:
            best = (settings, quality)
    if best is None or best[1] <= 0:
        raise ParameterError("no particles found in the image")
    return best[0]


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
    >>> sf = synthetic_frame((256, 256), look="hydrogel", diameter=24.0, seed=2)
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

    def __call__(self, image: np.ndarray, frame: int = 0) -> pd.DataFrame:
        """Detections of one frame: ``frame, x, y, r, score, contrast, rms, edge``.

        ``x, y, r`` in px (image coordinates, pixel centres at integers); ``score``: the
        fraction of rays on the fitted circle; ``contrast``: median edge drop; ``rms``:
        circle-fit residual, px; ``edge``: the circle is cut by the image border.
        """
        from clogkit.vision.looks import get_look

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
        return module.detect(channel, self.settings, frame, n_rays=self.n_rays)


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


def check_image(image: np.ndarray, path) -> None:
    """Raise InputError if ``image`` cannot be analysed (empty, blank)."""
    arr = np.asarray(image)
    if arr.size == 0 or arr.ndim < 2 or min(arr.shape[:2]) < 8:
        raise InputError(path, f"image too small to analyse ({arr.shape})")


# ---------------------------------------------------------------------------------------
# ring look measured from the inner rim edge (lab videos, clogkit's renderer)
# ---------------------------------------------------------------------------------------
def _core_probe(
    channel: np.ndarray,
    inner: float,
    *,
    threshold: float = 0.0,
    n_rays: int = N_RAYS,
    rms_frac: float = 0.08,
):
    """Candidates at the scale of a particle's bright interior, refined on its inner edge.

    ``channel`` is oriented so that the rim is dark (the interior is brighter than its
    rim whatever the background). Returns ``(cand, ref, ok)`` as the refinement arrays
    and the mask of well-fitted circles.
    """
    rim = max(0.45 * inner, 1.0)
    cand = candidates(channel, inner, threshold, rim=rim)
    smooth = _smooth_for_rays(channel, inner)
    x0 = cand["x"].to_numpy()
    y0 = cand["y"].to_numpy()
    ref = refine(smooth, x0, y0, inner, ring=False, n_rays=n_rays)
    r = ref["r"]
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(r)
        ok &= ref["inliers"] >= 0.55 * n_rays
        ok &= ref["rms"] <= np.maximum(rms_frac * r, 0.4)
        ok &= (r > 0.6 * inner) & (r < 1.6 * inner)
        ok &= np.hypot(ref["x"] - x0, ref["y"] - y0) < 0.6 * inner
        ok &= (ref["x"] >= -0.5) & (ref["x"] <= channel.shape[1] - 0.5)
        ok &= (ref["y"] >= -0.5) & (ref["y"] <= channel.shape[0] - 0.5)
        # a real edge drops by a sizeable part of the image's range per px (the channel
        # is normalised to its 1-99 % range); noise in flat regions does not
        ok &= ref["contrast"] >= MIN_CORE_CONTRAST
    ref["interior"] = interior_level(smooth, ref["x"], ref["y"], np.where(ok, r, 0.0))
    ref["peak"] = cand["peak"].to_numpy()
    return cand, ref, ok


def outer_fraction(
    channel: np.ndarray, x, y, inner, *, interior: float, interior_tol: float, n_rays: int = N_RAYS
) -> float:
    """Ratio of a ring-look particle's outer radius to the radius of its inner rim edge.

    On a ray from the centre into free space (background, not a neighbour), the rim ends
    where the intensity rises steeply again: that is the particle's outer edge. Rays into
    neighbours rise only at the neighbour's interior, much farther out, so the mode of
    the per-ray ratio ``rise / inner edge`` over many particles is the free-edge ratio.
    ``interior, interior_tol``: the particles' interior level and its spread. nan if
    too few free rays are seen (then the inner edge is the outer edge).
    """
    from clogkit.vision.kernels import ray_edges

    x = np.ascontiguousarray(x, dtype=np.float64)
    y = np.ascontiguousarray(y, dtype=np.float64)
    inner = np.ascontiguousarray(inner, dtype=np.float64)
    if x.size == 0:
        return float("nan")
    smooth = _smooth_for_rays(channel, float(np.median(inner)))
    step = float(np.clip(np.median(inner) / 16.0, 0.2, 0.5))
    from clogkit.vision.kernels import sample_points

    # the rise is located on the unsmoothed channel: the rim is a band only ~2 px wide,
    # and smoothing it pushes the steepest points of its two edges apart (measured on the
    # renderer's droplets: the rise at 1.018 r with the ray smoothing, 1.005 r without)
    channel = np.ascontiguousarray(channel, dtype=np.float32)
    _, _, rise, _ = ray_edges(channel, x, y, 0.75 * inner, 2.2 * inner, n_rays, step, True)
    theta = 2.0 * np.pi * np.arange(n_rays) / n_rays
    beyond = np.where(np.isfinite(rise), rise, 0.0) + 0.25 * inner[:, None]
    bx = (x[:, None] + beyond * np.cos(theta)[None, :]).ravel()
    by = (y[:, None] + beyond * np.sin(theta)[None, :]).ravel()
    after = sample_points(smooth, np.ascontiguousarray(bx), np.ascontiguousarray(by))
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = (rise / inner[:, None]).ravel()
        # a free edge rises into background; a ray whose rise leads into something that
        # looks like a particle's interior has met a neighbour
        free = np.abs(after - interior) > interior_tol
    ratio = ratio[np.isfinite(ratio) & free & (ratio > 1.0) & (ratio < 2.0)]
    if ratio.size < 30:
        return float("nan")
    hist, bins = np.histogram(ratio, bins=np.arange(1.0, 2.0 + 1e-9, 0.01))
    from scipy.ndimage import uniform_filter1d

    smooth_hist = uniform_filter1d(hist.astype(float), 5)
    k = int(np.argmax(smooth_hist))
    centre = 0.5 * (bins[k] + bins[k + 1])
    near = ratio[np.abs(ratio - centre) < 0.04]
    return float(np.median(near)) if near.size >= 10 else float("nan")


def _core_quality(ref, ok) -> float:
    if not ok.any():
        return 0.0
    return float(np.sum(ref["contrast"][ok] * ref["r"][ok] ** 2))


def calibrate_core(
    image: np.ndarray,
    *,
    diameter: float | None = None,
    polarity: str = "auto",
    n_rays: int = N_RAYS,
) -> DetectorSettings:
    """Settings for ring-look particles sized from the inner edge of their dark rim.

    Both lab looks (back-lit emulsion droplets: bright interior, dark rim, grey
    background; translucent beads: tinted interior, darker rim, light background) have
    an interior brighter than its rim. The interior's edge is sharp and seen all round
    even in a dense pile, where the outer edge is hidden by touching or overlapping
    neighbours; the outer radius is the inner one times :func:`outer_fraction`, measured
    on free edges of the same image. ``polarity`` here is the orientation in which the rim
    is dark ("bright": as recorded); ``"auto"`` keeps the orientation that explains more
    image with good circles.
    """
    projection, raw = _calibration_input(image)
    offset, gain = _channel_levels(raw)
    tries = ("bright", "dark") if polarity == "auto" else (polarity,)
    best = None
    for pol in tries:
        settings = DetectorSettings(
            diameter=0.0,
            polarity=pol,
            look="core",
            projection=projection,
            offset=offset,
            gain=gain,
        )
        channel = to_channel_from_raw(raw, settings)
        h, w = channel.shape
        if diameter is None:
            guesses = np.geomspace(2.0, max(min(h, w) / 8.0, 3.0), 16)
            scores = [_core_quality(*_core_probe(channel, g, n_rays=n_rays)[1:]) for g in guesses]
            if max(scores) <= 0:
                continue
            # parts of a particle (highlights, pieces of the interior) also fit small
            # circles; the particle scale is the largest that explains nearly as much
            k = int(np.flatnonzero(np.asarray(scores) >= 0.8 * max(scores))[-1])
            inner = float(guesses[k])
        else:
            inner = 0.35 * diameter
        ref = ok = None
        for _ in range(5):
            _, ref, ok = _core_probe(channel, inner, n_rays=n_rays)
            if not ok.any():
                break
            new = float(np.median(ref["r"][ok]))
            done = abs(new - inner) < 0.01 * inner
            inner = new
            if done:
                break
        if ref is None or not ok.any():
            continue
        quality = _core_quality(ref, ok)
        if best is None or quality > best[0]:
            best = (quality, settings, channel, inner, ref, ok)
    if best is None:
        raise ParameterError("no particles found in the image")
    quality, settings, channel, inner, ref, ok = best
    # keep circles whose interior looks like the typical particle's (gaps between
    # particles are ringed by rims too, but their "interior" is background)
    level = ref["interior"][ok]
    med = float(np.median(level))
    spread = 1.4826 * float(np.median(np.abs(level - med)))
    tol = max(4.0 * spread, 0.15)
    good = ok & (np.abs(ref["interior"] - med) <= tol)
    uniq = np.flatnonzero(good)[
        _unique_points(np.column_stack([ref["x"][good], ref["y"][good]]), 0.5 * inner)
    ]
    if uniq.size == 0:
        raise ParameterError("no particles found in the image")
    fraction = outer_fraction(
        channel,
        ref["x"][uniq],
        ref["y"][uniq],
        ref["r"][uniq],
        interior=med,
        interior_tol=tol,
        n_rays=n_rays,
    )
    if not np.isfinite(fraction):
        fraction = 1.0 if diameter is None else diameter / (2.0 * inner)
    if diameter is not None:
        fraction = diameter / (2.0 * inner)
    return replace(
        settings,
        diameter=float(2.0 * inner * fraction),
        rim_width=float(inner * (fraction - 1.0)),
        outer_fraction=float(fraction),
        inner_radius=float(inner),
        peak_threshold=float(0.3 * np.median(ref["peak"][uniq])),
        min_contrast=float(0.3 * np.median(ref["contrast"][uniq])),
        interior_level=med,
        interior_tol=tol,
    )


def _detect_core(channel, settings: DetectorSettings, frame: int, *, n_rays=N_RAYS):
    inner = settings.inner_radius
    # calibration (scale search) keeps the tight residual limit, so that clusters never
    # pass for particles; detection accepts droplets pressed against the lid or a
    # neighbour, whose inner edge fits a circle less well
    _, ref, ok = _core_probe(
        channel,
        inner,
        threshold=settings.peak_threshold,
        n_rays=n_rays,
        rms_frac=CORE_RMS_FRACTION,
    )
    ok &= ref["contrast"] >= settings.min_contrast
    ok &= np.abs(ref["interior"] - settings.interior_level) <= settings.interior_tol
    df = pd.DataFrame(
        {
            "frame": np.full(int(ok.sum()), int(frame), dtype=np.int64),
            "x": ref["x"][ok],
            "y": ref["y"][ok],
            "r": ref["r"][ok] * settings.outer_fraction,
            "score": ref["inliers"][ok] / n_rays,
            "contrast": ref["contrast"][ok],
            "rms": ref["rms"][ok],
        }
    )
    df = _dedupe(df)
    h, w = channel.shape
    xr, yr, rr = df["x"].to_numpy(), df["y"].to_numpy(), df["r"].to_numpy()
    df["edge"] = (xr - rr < -0.5) | (yr - rr < -0.5) | (xr + rr > w - 0.5) | (yr + rr > h - 0.5)
    return df.sort_values(["y", "x"]).reset_index(drop=True)[list(DETECTION_COLUMNS)]


# ---------------------------------------------------------------------------------------
# bead look: translucent coloured beads (hydrogel videos, clogkit's renderer)
# ---------------------------------------------------------------------------------------
def bead_votes(smooth: np.ndarray, radius: float, *, min_gradient: float = 0.0) -> np.ndarray:
    """Gradient-directed circular Hough votes at radii 0.7–1.3 ``radius``, per px of rim.

    ``smooth`` is the particles-bright channel, lightly smoothed. The value at a
    particle's centre is about the mean edge slope along its boundary (intensity per px).
    A translucent bead darkens whatever lies under it, so its whole boundary is an edge
    whose inside is the bead's side, even across overlapping neighbours: every bead, on
    top or underneath, collects its own votes.
    """
    import cv2

    from clogkit.vision.kernels import gradient_votes

    gx = cv2.Sobel(smooth, cv2.CV_32F, 1, 0, ksize=3, borderType=cv2.BORDER_REPLICATE) / 8.0
    gy = cv2.Sobel(smooth, cv2.CV_32F, 0, 1, ksize=3, borderType=cv2.BORDER_REPLICATE) / 8.0
    step = 0.5
    acc = gradient_votes(gx, gy, float(min_gradient), 0.65 * radius, 1.3 * radius, step, True)
    acc = cv2.GaussianBlur(acc, (0, 0), max(0.08 * radius, 0.7))
    # one edge px casts ~1/step votes near the centre (then spread by the blur)
    return acc * (step / (2.0 * math.pi * radius))


def _bead_probe(
    channel: np.ndarray,
    radius: float,
    *,
    threshold: float = 0.0,
    min_contrast: float = MIN_CORE_CONTRAST,
    n_rays: int = N_RAYS,
):
    smooth = _smooth_for_rays(channel, radius)
    acc = bead_votes(smooth, radius, min_gradient=0.25 * min_contrast)
    xs, ys, vals = _peaks(acc, 0.9 * radius, threshold)
    # the vote peaks are within a pixel or two of the centres: search near the radius only
    ref = refine(smooth, xs, ys, radius, ring=False, n_rays=n_rays, span=(0.7, 1.3))
    ok = _validate(
        ref, xs, ys, radius, min_contrast, n_rays, channel.shape, rms_frac=BEAD_RMS_FRACTION
    )
    ref["peak"] = vals
    return ref, ok


def _bead_quality(ref, ok, radius) -> float:
    with np.errstate(invalid="ignore"):
        good = ok & (ref["inliers"] >= 0.75 * len(ref["edge"][0] if len(ref["edge"]) else 1))
    if not good.any():
        return 0.0
    pts = np.column_stack([ref["x"][good], ref["y"][good]])
    keep = _unique_points(pts, 0.6 * radius)
    return float(np.sum(ref["contrast"][good][keep] * ref["r"][good][keep] ** 2))


def calibrate_bead(
    image: np.ndarray,
    *,
    diameter: float | None = None,
    polarity: str = "auto",
    n_rays: int = N_RAYS,
) -> DetectorSettings:
    """Settings for translucent beads (``look="bead"``), decided on one frame.

    The channel is the colour frame's first principal component oriented so that beads
    are bright (they darken the background: ``polarity="dark"``); candidates are the peaks
    of :func:`bead_votes`; each is sized by the ray edges and circle fit of the disk look.
    Without ``diameter`` the radius is the scale whose well-fitted circles explain the
    most edge contrast times area, then iterated to the median fitted radius.
    """
    projection, raw = _calibration_input(image)
    if diameter is not None and not diameter > 2:
        raise ParameterError(f"diameter must be > 2 px, got {diameter!r}")
    offset, gain = _channel_levels(raw)
    tries = ("bright", "dark") if polarity == "auto" else (polarity,)
    best = None
    for pol in tries:
        settings = DetectorSettings(
            diameter=0.0,
            polarity=pol,
            look="bead",
            projection=projection,
            offset=offset,
            gain=gain,
        )
        channel = to_channel_from_raw(raw, settings)
        h, w = channel.shape
        if diameter is None:
            guesses = np.geomspace(3.0, max(min(h, w) / 8.0, 4.0), 16)
            scores = [_bead_quality(*_bead_probe(channel, g, n_rays=n_rays), g) for g in guesses]
            if max(scores) <= 0:
                continue
            radius = float(guesses[int(np.argmax(scores))])
        else:
            radius = 0.5 * float(diameter)
        ref = ok = None
        for _ in range(5):
            ref, ok = _bead_probe(channel, radius, n_rays=n_rays)
            if not ok.any():
                break
            new = float(np.median(ref["r"][ok]))
            done = abs(new - radius) < 0.005 * radius
            if diameter is None:
                radius = new
            if done or diameter is not None:
                break
        if ref is None or not ok.any():
            continue
        quality = _bead_quality(ref, ok, radius)
        if best is None or quality > best[0]:
            best = (quality, settings, radius, ref, ok)
    if best is None or best[0] <= 0:
        raise ParameterError("no particles found in the image")
    _, settings, radius, ref, ok = best
    uniq = np.flatnonzero(ok)[
        _unique_points(np.column_stack([ref["x"][ok], ref["y"][ok]]), 0.6 * radius)
    ]
    return replace(
        settings,
        diameter=float(2.0 * radius),
        peak_threshold=float(0.15 * np.median(ref["peak"][uniq])),
        min_contrast=float(0.3 * np.median(ref["contrast"][uniq])),
    )


def _detect_bead(channel, settings: DetectorSettings, frame: int, *, n_rays=N_RAYS):
    radius = settings.diameter / 2.0
    ref, ok = _bead_probe(
        channel,
        radius,
        threshold=settings.peak_threshold,
        min_contrast=settings.min_contrast,
        n_rays=n_rays,
    )
    # which candidates are beads is decided on the usual smoothing (lighter smoothing
    # lets phantoms in the tinted gaps of a pile pass); their size, on the lighter one
    light = _smooth_for_rays(channel, radius, per_radius=BEAD_RAY_SMOOTHING, floor=0.4)
    x, y, r = ref["x"][ok], ref["y"][ok], ref["r"][ok]
    sized = refine(light, x, y, r, ring=False, n_rays=n_rays, passes=1, span=(0.85, 1.15))
    resized = np.isfinite(sized["r"]) & (sized["inliers"] >= 0.5 * n_rays)
    x = np.where(resized, sized["x"], x)
    y = np.where(resized, sized["y"], y)
    r = np.where(resized, sized["r"], r)
    df = pd.DataFrame(
        {
            "frame": np.full(int(ok.sum()), int(frame), dtype=np.int64),
            "x": x,
            "y": y,
            "r": r,
            "score": ref["inliers"][ok] / n_rays,
            "contrast": ref["contrast"][ok],
            "rms": ref["rms"][ok],
        }
    )
    # a circle whose centre lies about within another's (closer than
    # BEAD_MIN_SEPARATION larger radii) is not a second bead: beads pressed together
    # overlap far less; it is a phantom fitted across the overlap or contact of two
    # beads, with less edge evidence than the bead it sits in
    df = _dedupe(df, reach=BEAD_MIN_SEPARATION, by_evidence=True)
    h, w = channel.shape
    xr, yr, rr = df["x"].to_numpy(), df["y"].to_numpy(), df["r"].to_numpy()
    df["edge"] = (xr - rr < -0.5) | (yr - rr < -0.5) | (xr + rr > w - 0.5) | (yr + rr > h - 0.5)
    return df.sort_values(["y", "x"]).reset_index(drop=True)[list(DETECTION_COLUMNS)]


# ---------------------------------------------------------------------------------------
# region of interest, mask and diameter hint (CLI options, provenance)
# ---------------------------------------------------------------------------------------
def parse_diameter(text: str | None):
    """A ``--diameter`` hint: ``"28"`` (a value) or ``"20-40"`` (a range), px; None."""
    if text is None:
        return None
    parts = str(text).replace(":", "-").split("-")
    try:
        vals = [float(p) for p in parts if p.strip() != ""]
    except ValueError:
        vals = []
    if (
        len(vals) not in (1, 2)
        or not all(v > 2 for v in vals)
        or (len(vals) == 2 and vals[1] < vals[0])
    ):
        raise ParameterError(
            f"--diameter must be a value or a range MIN-MAX in px, each > 2, got {text!r}"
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
            f"--roi must be x0,y0,x1,y1 in px with x1 > x0 and y1 > y0, got {text!r}"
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
    coordinates shifted back to the full frame; detections whose centre lies outside the
    mask are dropped.
    """
    img = np.asarray(image)
    h, w = img.shape[:2]
    if mask is not None and mask.shape != (h, w):
        raise ParameterError(f"the mask is {mask.shape[1]}x{mask.shape[0]} px, the frames {w}x{h}")
    x0 = y0 = 0
    if roi is not None:
        x0, y0, x1, y1 = roi
        if x1 > w or y1 > h:
            raise ParameterError(f"--roi {x0},{y0},{x1},{y1} lies outside the {w}x{h} frame")
        img = img[y0:y1, x0:x1]
    found = detector(img, frame=frame)
    found = found.assign(x=found["x"] + x0, y=found["y"] + y0)
    if mask is not None and len(found):
        i = np.clip(np.round(found["y"].to_numpy()).astype(int), 0, h - 1)
        j = np.clip(np.round(found["x"].to_numpy()).astype(int), 0, w - 1)
        found = found[mask[i, j]].reset_index(drop=True)
    return found
