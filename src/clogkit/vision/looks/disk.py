"""The single-scale ``disk`` look: plain disks at one size per video (and the shared code
of the ``ring`` look, :mod:`.ring`).

Calibration scans sizes on the first frame (the size whose well-fitted circles explain the
most edge contrast times area), fixes polarity and thresholds; detection finds Laplacian of
Gaussian peaks at that size and refines them by the shared ray edges and circle fit.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd

from clogkit.errors import ParameterError
from clogkit.vision.detect import (
    DETECTION_COLUMNS,
    N_RAYS,
    DetectorSettings,
    _calibration_input,
    _channel_levels,
    _dedupe,
    _smooth_for_rays,
    _unique_points,
    _validate,
    candidates,
    interior_mean,
    ray_sigma,
    refine,
    to_channel_from_raw,
)
from clogkit.vision.evidence import noise_map
from clogkit.vision.looks.core import outer_fraction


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
        noise=noise_map(channel),
        sigma_s=ray_sigma(radius),
    )
    ref["interior"] = interior_mean(smooth, ref["x"], ref["y"], ref["r"])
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
    uniq = np.flatnonzero(good)[
        _unique_points(np.column_stack([ref["x"][good], ref["y"][good]]), 0.5 * inner)
    ]
    level = ref["interior"][uniq]
    med = float(np.median(level))
    spread = 1.4826 * float(np.median(np.abs(level - med)))
    tol = max(5.0 * spread, 0.05)
    width = 0.0
    if look == "ring":
        width = contact_rim_width(ref["x"][good], ref["y"][good], ref["r"][good])
        if not np.isfinite(width):
            # too few touching pairs: the rim from the free edges, where the rise after
            # the rim lies (rays cast out to 2.2 inner radii, as the core look measures
            # its droplets' rims; the detection rays' 1.3 inner radii end inside a wide
            # rim, and only circles that were not particles showed a rise there)
            fraction = outer_fraction(
                channel,
                ref["x"][uniq],
                ref["y"][uniq],
                ref["r"][uniq],
                interior=med,
                interior_tol=tol,
                n_rays=n_rays,
            )
            width = (
                (fraction - 1.0) * inner
                if np.isfinite(fraction)
                else rim_width({k: v[good] for k, v in ref.items()})
            )
    settings = replace(
        settings,
        diameter=2.0 * (inner + width) if diameter is None else float(diameter),
        rim_width=width,
        peak_threshold=float(0.25 * np.median(cand["peak"].to_numpy()[good])),
        min_contrast=float(0.35 * np.median(ref["contrast"][good])),
    )
    settings = replace(settings, interior_level=med, interior_tol=tol)
    return settings, area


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
    ``min_pairs`` touch (then the calibration measures the rise after the rim on free
    edges, :func:`~clogkit.vision.looks.core.outer_fraction`, and only where that fails
    :func:`rim_width`, which blur narrows: 20 beads of ``clogkit.artificial``'s hydrogel
    look came out 22 % small when 20 pairs were asked for).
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


def calibrate(image, *, diameter=None, polarity="auto", n_rays=N_RAYS):
    """Settings of the ``disk`` look (see :func:`clogkit.vision.detect.calibrate`)."""
    return calibrate_single_scale(
        image, diameter=diameter, polarity=polarity, look="disk", n_rays=n_rays
    )


def detect(channel, settings, frame, *, n_rays=N_RAYS, region=None):
    """Detections of one particles-bright channel (``region`` is not used)."""
    return _detect_channel(channel, settings, frame, n_rays=n_rays)
