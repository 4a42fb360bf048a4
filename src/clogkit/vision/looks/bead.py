"""The ``bead`` look: translucent coloured beads (hydrogel videos, clogkit's renderer),
candidates from gradient-directed circular Hough votes, sized by the shared ray edges.
"""

from __future__ import annotations

import math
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
    _neighbours,
    _peaks,
    _smooth_for_rays,
    _unique_points,
    _validate,
    ray_sigma,
    refine,
    to_channel_from_raw,
)
from clogkit.vision.evidence import noise_map
from clogkit.vision.looks.core import MIN_CORE_CONTRAST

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


#: Second-pass candidates (beads under others in a pile, whose edges the lens between
#: them weakens) are vote peaks down to this fraction of the calibrated peak threshold;
#: each is then kept only on its own evidence (:func:`own_rim_rays`).
BEAD_WEAK_PEAK = 1.0 / 3.0

#: Fraction of the rays a second-pass candidate must have on its own rim (on its
#: circle, on no detected bead's): the half of the rays the first pass asks for, here
#: of rays that no bead found explains.
BEAD_WEAK_OWN_RAYS = 0.5

#: An edge point within this fraction of a radius of a detected bead's rim is that
#: bead's (explained): the spread of a rim's ray edges about its fitted circle in a pile.
BEAD_EXPLAINED_REACH = 0.1

#: Holes among the beads found that are searched for a bead the vote peaks missed: the
#: local maxima of the distance to the nearest found circle from 0.45 to 1.4 calibrated
#: radii. The interstice of three touching equal beads is 0.155 r (2/sqrt(3) - 1), of
#: four in a square 0.41 r (sqrt(2) - 1): neither is a candidate; a missing bead of
#: 0.5-1.5 r among found ones, pressed into them, leaves a hole about its own radius.
BEAD_HOLE_RANGE = (0.45, 1.4)

#: Rounds of the hole search: each bead found in a hole can leave room beside it.
BEAD_HOLE_ROUNDS = 4


def own_rim_rays(ref: dict, circles: np.ndarray, *, reach: float = BEAD_EXPLAINED_REACH):
    """Per candidate of ``ref`` (:func:`~clogkit.vision.detect.refine`), the rays whose
    edge is on its own fitted circle and on none of ``circles``.

    A circle fitted in the gaps of a pile of beads already found takes its edges from
    their rims; a bead lying under them has a rim of its own, which crosses theirs at
    two points only.

    Parameters
    ----------
    ref : dict
        :func:`~clogkit.vision.detect.refine` output (``x, y, r, edge, ray_x, ray_y,
        tolerance``).
    circles : ndarray, ``(k, 3)``
        x, y, r of the beads found, px.
    reach : float
        An edge point is on a found bead's rim within ``reach`` × its radius.

    Returns
    -------
    ndarray of int, ``(P,)``
    """
    edge = np.asarray(ref["edge"], dtype=float)
    n, n_rays = edge.shape if edge.ndim == 2 else (0, 0)
    if n == 0:
        return np.zeros(0, dtype=int)
    theta = 2.0 * math.pi * np.arange(n_rays) / n_rays
    px = ref["ray_x"][:, None] + edge * np.cos(theta)[None, :]
    py = ref["ray_y"][:, None] + edge * np.sin(theta)[None, :]
    with np.errstate(invalid="ignore"):
        on_own = (
            np.abs(np.hypot(px - ref["x"][:, None], py - ref["y"][:, None]) - ref["r"][:, None])
            <= ref["tolerance"][:, None]
        )
        explained = np.zeros_like(on_own)
        circles = np.asarray(circles, dtype=float).reshape(-1, 3)
        circles = circles[np.isfinite(circles).all(axis=1)]  # a nan rim explains nothing
        if len(circles):
            from scipy.spatial import cKDTree

            # a bead's rim can explain an edge only if the candidate's rays reach it:
            # the edges lie within `extent` of the ray origin, so only the beads centred
            # within extent + (1 + reach) r_max (1 px spare against rounding) are tested
            extent = np.max(np.where(np.isfinite(edge), np.abs(edge), 0.0), axis=1)
            origin = np.column_stack([ref["ray_x"], ref["ray_y"]])
            cast = np.flatnonzero(np.isfinite(origin).all(axis=1))  # no edge point else
            radius = extent[cast] + (1.0 + reach) * circles[:, 2].max() + 1.0
            rows, cols = _neighbours(cKDTree(circles[:, :2]), origin[cast], radius)
            rows = cast[rows]
            cx, cy, cr = (circles[cols, q][:, None] for q in range(3))
            hit = np.abs(np.hypot(px[rows] - cx, py[rows] - cy) - cr) <= reach * cr
            np.logical_or.at(explained, rows, hit)
    return np.sum(on_own & ~explained & np.isfinite(edge), axis=1)


def hole_centres(shape, circles: np.ndarray, radius: float, *, span=BEAD_HOLE_RANGE, free=None):
    """Centres of the bead-sized holes among ``circles``, px.

    A hole is a local maximum (over a disk of ``radius``) of the distance from the
    circles' disks, between ``span[0]`` and ``span[1]`` × ``radius`` away from all of
    them: space that a bead would fill, enclosed by the beads found and by the walls
    (outside ``free``). A pile's interstices are smaller; open space has such maxima
    only at the centres of gaps that beads enclose, where the candidate refined then
    finds no bead's edge (from outside, a bead's rim is a rise, not a drop). Without
    ``free`` a bead against a wall leaves no hole: its wall side is open.

    Parameters
    ----------
    shape : (int, int)
        Image height and width, px.
    circles : ndarray, ``(k, 3)``
        x, y, r of the beads found, px.
    radius : float
        The calibrated bead radius, px.
    span : (float, float)
        Hole sizes searched, in units of ``radius``.
    free : ndarray of bool, optional
        ``shape``: where particles can be (the hopper chamber); elsewhere is occupied.

    Returns
    -------
    x, y : ndarray
        Hole centres, px (image coordinates, pixel centres at integers).

    Examples
    --------
    >>> import numpy as np
    >>> ring = [(50 + 20 * np.cos(a), 50 + 20 * np.sin(a), 10.0)
    ...         for a in np.linspace(0, 2 * np.pi, 6, endpoint=False)]
    >>> x, y = hole_centres((100, 100), np.array(ring), 10.0)
    >>> [(float(a), float(b)) for a, b in zip(x, y)]
    [(50.0, 50.0)]
    """
    import cv2

    h, w = shape
    circles = np.asarray(circles, dtype=float).reshape(-1, 3)
    circles = circles[np.isfinite(circles).all(axis=1)]
    if len(circles) == 0:
        return np.empty(0), np.empty(0)
    room = np.full((h, w), 255, np.uint8)
    if free is not None:
        room[~np.asarray(free, dtype=bool)] = 0
    sub = 4  # cv2.circle's fixed-point centres and radii, 1/2**2 px
    fixed = np.rint(circles * sub).astype(np.int64).tolist()
    for x, y, r in fixed:
        cv2.circle(room, (x, y), r, 0, -1, lineType=cv2.LINE_8, shift=2)
    dist = cv2.distanceTransform(room, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    size = max(3, int(round(radius)) | 1)
    top = cv2.dilate(dist, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size)))
    lo, hi = span
    hole = (dist == top) & (dist >= lo * radius) & (dist <= hi * radius)
    # the border's pixels have no outside to be enclosed by
    hole[[0, -1], :] = False
    hole[:, [0, -1]] = False
    # every pixel of a flat maximum is a centre: refinement from each can differ, and
    # the beads found from them are deduplicated
    ii, jj = np.nonzero(hole)
    return jj.astype(float), ii.astype(float)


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
    second: float | None = None,
    smooth: np.ndarray | None = None,
    noise: np.ndarray | None = None,
):
    """Candidates above ``threshold``, ``(ref, ok)``.

    With ``second`` (a fraction), also the vote peaks from ``second × threshold`` up to
    ``threshold``, refined apart (the search step of refine's second pass follows the
    median radius of the candidates refined together); returns ``[(ref, ok), (weak_ref,
    weak_ok)]``, each ``ref`` with ``relaxed``: the candidates valid at the contrast
    floor lowered alike. ``smooth`` (the channel at the look's ray smoothing) and
    ``noise`` (its :func:`~clogkit.vision.evidence.noise_map`) are computed unless given.
    """
    smooth = _smooth_for_rays(channel, radius) if smooth is None else smooth
    noise = noise_map(channel) if noise is None else noise
    acc = bead_votes(smooth, radius, min_gradient=0.25 * min_contrast)
    low = threshold if second is None else second * threshold
    xs, ys, vals = _peaks(acc, 0.9 * radius, low)
    sets = [vals >= threshold] if second is None else [vals >= threshold, vals < threshold]
    out = []
    for sel in sets:
        x, y = xs[sel], ys[sel]
        # the vote peaks are within a pixel or two of the centres: search near the radius
        ref = refine(smooth, x, y, radius, ring=False, n_rays=n_rays, span=(0.7, 1.3))
        floors = [min_contrast]
        if second is not None:
            floors.append(min_contrast * second if threshold > 0 else min_contrast)
        valid = [
            _validate(
                ref,
                x,
                y,
                radius,
                f,
                n_rays,
                channel.shape,
                rms_frac=BEAD_RMS_FRACTION,
                noise=noise,
                sigma_s=ray_sigma(radius),
            )
            for f in floors
        ]
        ref["peak"] = vals[sel]
        if second is not None:
            ref["relaxed"] = valid[1]
        out.append((ref, valid[0]))
    return out[0] if second is None else out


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
        scan = None
        if diameter is None:
            guesses = np.geomspace(3.0, max(min(h, w) / 8.0, 4.0), 16)
            scores = [_bead_quality(*_bead_probe(channel, g, n_rays=n_rays), g) for g in guesses]
            if max(scores) <= 0:
                continue
            radius = float(guesses[int(np.argmax(scores))])
            scan = float(max(scores))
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
        # the polarities compare by the scan's best evidence where there is a scan: at
        # the radius iterated to, most beads of an overlapping pile can fail the probe's
        # fit (7 of 120 on validate's hydrogel_g0.1_w2_n120_s10, whose evidence then lost
        # to the other polarity's half-size circles)
        quality = _bead_quality(ref, ok, radius) if scan is None else scan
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


def _sized(light, ref, ok, frame, n_rays):
    """Detections of the candidates ``ok`` of ``ref``, sized on the lightly smoothed
    channel ``light`` (where that fit holds)."""
    x, y, r = ref["x"][ok], ref["y"][ok], ref["r"][ok]
    sized = refine(light, x, y, r, ring=False, n_rays=n_rays, passes=1, span=(0.85, 1.15))
    resized = np.isfinite(sized["r"]) & (sized["inliers"] >= 0.5 * n_rays)
    return pd.DataFrame(
        {
            "frame": np.full(int(ok.sum()), int(frame), dtype=np.int64),
            "x": np.where(resized, sized["x"], x),
            "y": np.where(resized, sized["y"], y),
            "r": np.where(resized, sized["r"], r),
            "score": ref["inliers"][ok] / n_rays,
            "contrast": ref["contrast"][ok],
            "rms": ref["rms"][ok],
        }
    )


#: The refinement arrays :func:`own_rim_rays` reads.
_RAY_KEYS = ("x", "y", "r", "edge", "ray_x", "ray_y", "tolerance")


def _overlaps_found(ref: dict, circles: np.ndarray) -> np.ndarray:
    """Per circle of ``ref``, whether it overlaps one of ``circles`` (centre distance
    below the sum of the radii; a nan circle overlaps nothing)."""
    from scipy.spatial import cKDTree

    x, y, r = (np.asarray(ref[k], dtype=float) for k in ("x", "y", "r"))
    out = np.zeros(len(x), dtype=bool)
    cand = np.flatnonzero(np.isfinite(x) & np.isfinite(y) & np.isfinite(r))
    if len(cand) == 0 or len(circles) == 0:
        return out
    pts = np.column_stack([x[cand], y[cand]])
    rows, cols = _neighbours(cKDTree(circles[:, :2]), pts, r[cand] + circles[:, 2].max())
    gap = np.hypot(pts[rows, 0] - circles[cols, 0], pts[rows, 1] - circles[cols, 1])
    hit = gap < r[cand][rows] + circles[cols, 2]
    out[cand[rows[hit]]] = True
    return out


def _holes_filled(
    channel, df, settings: DetectorSettings, frame, light, n_rays, *, smooth, noise, region
):
    """``df`` with the beads found in its holes (:func:`hole_centres`): candidates
    refined there on ``smooth`` (the look's ray smoothing of ``channel``) and kept as
    the second pass keeps its own (the contrast floor lowered by ``BEAD_WEAK_PEAK``, an
    edge above ``noise``, and ``BEAD_WEAK_OWN_RAYS`` of the rays on a rim of their
    own); outside ``region`` (bool, or None) counts as occupied."""
    radius = settings.diameter / 2.0
    circles = df[["x", "y", "r"]].to_numpy()
    x, y = hole_centres(channel.shape, circles, radius, free=region)
    if len(x) == 0:
        return df
    ref = refine(smooth, x, y, radius, ring=False, n_rays=n_rays, span=(0.7, 1.3))
    ok = _validate(
        ref,
        x,
        y,
        radius,
        settings.min_contrast * BEAD_WEAK_PEAK,
        n_rays,
        channel.shape,
        rms_frac=BEAD_RMS_FRACTION,
        noise=noise,
        sigma_s=ray_sigma(radius),
    )
    ok &= own_rim_rays(ref, circles) >= BEAD_WEAK_OWN_RAYS * n_rays
    if not ok.any():
        return df
    return _dedupe(
        pd.concat([df, _sized(light, ref, ok, frame, n_rays)], ignore_index=True),
        reach=BEAD_MIN_SEPARATION,
        by_evidence=True,
    )


def _detect_bead(channel, settings: DetectorSettings, frame: int, *, n_rays=N_RAYS, region=None):
    radius = settings.diameter / 2.0
    # the ray smoothing and the noise map, shared by the three passes
    smooth, noise = _smooth_for_rays(channel, radius), noise_map(channel)
    (ref, ok), (wref, _) = _bead_probe(
        channel,
        radius,
        smooth=smooth,
        noise=noise,
        threshold=settings.peak_threshold,
        min_contrast=settings.min_contrast,
        n_rays=n_rays,
        second=BEAD_WEAK_PEAK,
    )
    # which candidates are beads is decided on the usual smoothing (lighter smoothing
    # lets phantoms in the tinted gaps of a pile pass); their size, on the lighter one
    light = _smooth_for_rays(channel, radius, per_radius=BEAD_RAY_SMOOTHING, floor=0.4)
    df = _sized(light, ref, ok, frame, n_rays)
    # a circle whose centre lies about within another's (closer than
    # BEAD_MIN_SEPARATION larger radii) is not a second bead: beads pressed together
    # overlap far less; it is a phantom fitted across the overlap or contact of two
    # beads, with less edge evidence than the bead it sits in
    df = _dedupe(df, reach=BEAD_MIN_SEPARATION, by_evidence=True)
    # second pass: beads under others, whose edges the lens they share with a bead found
    # weakens (only a candidate overlapping one has that excuse): the strong peaks that
    # failed the contrast floor and the weaker peaks, at a third of both thresholds,
    # kept on the rim rays no bead found explains (a phantom in the gaps of the pile is
    # made of its neighbours' rims)
    if len(df):
        circles = df[["x", "y", "r"]].to_numpy()
        more = []
        for cand, keep in ((ref, ref["relaxed"] & ~ok), (wref, wref["relaxed"])):
            if not keep.any():
                continue
            keep = keep & _overlaps_found(cand, circles)
            rows = np.flatnonzero(keep)
            own = own_rim_rays({k: cand[k][rows] for k in _RAY_KEYS}, circles)
            keep[rows] = own >= BEAD_WEAK_OWN_RAYS * n_rays
            if keep.any():
                more.append(_sized(light, cand, keep, frame, n_rays))
        if more:
            df = _dedupe(
                pd.concat([df, *more], ignore_index=True),
                reach=BEAD_MIN_SEPARATION,
                by_evidence=True,
            )
        # third pass: beads whose votes made no peak of their own (their neighbours'
        # votes swamp them), searched where the beads found leave room for one, and kept
        # on the second pass's evidence
        for _ in range(BEAD_HOLE_ROUNDS):
            n_before = len(df)
            df = _holes_filled(
                channel,
                df,
                settings,
                frame,
                light,
                n_rays,
                smooth=smooth,
                noise=noise,
                region=region,
            )
            if len(df) == n_before:
                break
    h, w = channel.shape
    xr, yr, rr = df["x"].to_numpy(), df["y"].to_numpy(), df["r"].to_numpy()
    df["edge"] = (xr - rr < -0.5) | (yr - rr < -0.5) | (xr + rr > w - 0.5) | (yr + rr > h - 0.5)
    return df.sort_values(["y", "x"]).reset_index(drop=True)[list(DETECTION_COLUMNS)]


def calibrate(image, *, diameter=None, polarity="auto", n_rays=N_RAYS):
    """Settings of the ``bead`` look (:func:`calibrate_bead`)."""
    return calibrate_bead(image, diameter=diameter, polarity=polarity, n_rays=n_rays)


def detect(channel, settings, frame, *, n_rays=N_RAYS, region=None):
    """Detections of one particles-bright channel; ``region`` (bool, the channel's shape:
    where particles can be, e.g. the hopper chamber) bounds the holes searched as the
    beads found do (:func:`hole_centres`)."""
    return _detect_bead(channel, settings, frame, n_rays=n_rays, region=region)
