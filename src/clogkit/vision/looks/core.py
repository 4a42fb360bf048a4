"""The ``core`` look: ringed droplets (grey emulsion videos, clogkit's renderer) found and
fitted on the inner edge of their dark rim; the outer radius is that edge times the
per-video :func:`outer_fraction`.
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
    above_noise,
    candidates,
    interior_mean,
    ray_sigma,
    refine,
    to_channel_from_raw,
)
from clogkit.vision.evidence import noise_map

#: Smallest median edge drop of a core-look particle, normalised intensity per px.
MIN_CORE_CONTRAST = 0.15


#: Largest inner-edge circle residual of a detected core-look droplet, in units of the
#: inner radius (at least 0.4 px).
CORE_RMS_FRACTION = 0.12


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
        # ... and stands above the noise (on a noise-only frame the 1-99 % range is the
        # noise's, and its wiggles pass the floor above)
        ok &= above_noise(ref, noise_map(channel), ray_sigma(inner))
    ref["interior"] = interior_mean(smooth, ref["x"], ref["y"], np.where(ok, r, 0.0))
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

    # writable copies: numba compiles again for read-only arrays (docs/architecture.md)
    x = np.array(x, dtype=np.float64)
    y = np.array(y, dtype=np.float64)
    inner = np.array(inner, dtype=np.float64)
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


def calibrate(image, *, diameter=None, polarity="auto", n_rays=N_RAYS):
    """Settings of the ``core`` look (:func:`calibrate_core`)."""
    return calibrate_core(image, diameter=diameter, polarity=polarity, n_rays=n_rays)


def detect(channel, settings, frame, *, n_rays=N_RAYS, region=None):
    """Detections of one particles-bright channel (``region`` is not used)."""
    return _detect_core(channel, settings, frame, n_rays=n_rays)
