"""The ``auto`` look: any round particle, each sized at its own scale.

1. Candidates: maxima of the scale-normalised LoG at every scale of a scale space over the
   radius range (:func:`clogkit.vision.scale_space.scale_space_candidates`), bright and
   dark blobs alike; each carries its own first radius.
2. Each candidate is refined in both orientations of the channel (edge = the centroid of
   the drop outward, or of the rise) on its own pyramid level by the shared ray edges and
   robust circle fit, and given its evidence (:func:`clogkit.vision.evidence.refine_at_scale`).
3. A circle is a particle candidate if its evidence passes three tests, each with a
   reason: the rays seen on the circle are significant (:func:`rim_significant`: more of
   the rim is an edge on the circle, above the local noise, than chance would put there),
   ``rms`` ≤ ``MAX_RMS`` (circular), ``snr`` ≥ ``MIN_SNR``.
4. Circles compete as particles of a monolayer do: a circle enclosing two or more
   passing circles that fill much of it is a cluster outline (dropped); a circle inside a
   larger passing one is that particle's core, fringe or highlight (dropped: a
   particle's boundary is its outermost closed edge); of two that still overlap by more
   than ``MAX_OVERLAP`` of the smaller radius, the one with more evidence stays.
5. The survivors' radii are measured once more on less smoothed rays (:func:`sharpen`).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from clogkit.vision.detect import N_RAYS, _neighbours
from clogkit.vision.evidence import Pyramid, refine_at_scale, region_contrast
from clogkit.vision.scale_space import scale_space_candidates

#: Rim significance (:func:`rim_significant`): the rays seen on a circle must be less
#: probable than 10^-3 if each ray's edge fell anywhere in its search span.
MIN_RIM_LOG10P = 3.0
MAX_RMS = 0.06
MIN_SNR = 6.0
#: Floor of the circularity test, px (0: none; a floor of 0.4 px let small texture
#: circles through on brick, grass and gravel).
MIN_RMS_PX = 0.0
#: A video's later frames search the radii of its calibration frame's particles, widened
#: by this factor either side.
VIDEO_SIZE_MARGIN = 1.3
#: Least :func:`~clogkit.vision.evidence.region_contrast` of a particle: its interior's
#: median differs from its surroundings' by 0.7 of their combined robust spread.
MIN_REGION_CONTRAST = 0.7
#: A diameter range hint is widened by this factor either side.
HINT_MARGIN = 1.1
#: Without a hint, a circle whose radius is under the frame's particle radius (the
#: area-weighted median, :func:`population_radius`) divided by this factor is not one of
#: the frame's particles: the particles of one frame span a size ratio of at most 2
#: (bidisperse packings), and this leaves that much again; the parts of a particle
#: (highlights, fringes, texture inside it) and specks of dirt fit circles far smaller.
SIZE_SPREAD = 4.0
MAX_OVERLAP = 0.5
#: A circle enclosing passing circles that fill this fraction of its area is a cluster.
CLUSTER_FILL = 0.4
#: Radius ratio above which an enclosed circle is another edge of the same particle.
NEST_RATIO = 1.15


#: Radius range searched without a hint, px: the diameters labs film, about 8 to 400 px
#: (and at most a quarter of the frame's shorter side).
DEFAULT_RADIUS_RANGE = (4.0, 200.0)


def default_range(shape) -> tuple[float, float]:
    """Radius range (px) searched in a frame of ``shape`` without a diameter hint."""
    lo, hi = DEFAULT_RADIUS_RANGE
    return lo, max(min(hi, min(shape[:2]) / 4.0), lo + 1.0)


def circles(
    channel,
    r_range,
    noise=None,
    signs=(1.0, -1.0),
    quantum=0.0,
    pyramids=None,
    cands=None,
    spare=None,
):
    """All passing circles (in the orientations ``signs``), before competition.

    ``pyramids``: a dict that receives the :class:`Pyramid` of each sign (for
    :func:`polish`). ``cands``: the scale-space candidates of both polarities
    (:func:`scale_space_candidates` with ``polarity="both"``), if already computed.
    ``spare``: a list of float32 arrays the scale space and the pyramids may reuse."""
    h, w = channel.shape
    spare = [] if spare is None else spare
    if cands is None:
        pol = "both" if len(signs) > 1 else ("bright" if signs[0] > 0 else "dark")
        cands = scale_space_candidates(channel, r_range, noise=noise, polarity=pol, spare=spare)
    parts = []
    for sign in signs:
        cand = cands[cands["sign"] == sign]
        if pyramids is not None and -sign in pyramids:
            pyr = pyramids[-sign].negated()
        else:
            pyr = Pyramid(
                channel if sign > 0 else -channel, 1.5 * r_range[1], quantum=quantum, spare=spare
            )
        if pyramids is not None:
            pyramids[sign] = pyr
        x0, y0, r0 = (cand[c].to_numpy() for c in ("x", "y", "r"))
        ev = refine_at_scale(pyr, x0, y0, r0)
        with np.errstate(invalid="ignore"):
            # circular: residual within MAX_RMS of the radius, or within the sub-pixel
            # precision of an edge (MIN_RMS_PX) for small particles
            round_ = ev["rms"] * ev["r"] <= np.maximum(MAX_RMS * ev["r"], MIN_RMS_PX)
            ok = rim_significant(ev) & round_ & (ev["snr"] >= MIN_SNR)
            ok &= ev["moved"] < 0.5
            ok &= (ev["r"] >= r_range[0]) & (ev["r"] <= r_range[1])
            ok &= (ev["x"] >= -0.5) & (ev["x"] <= w - 0.5)
            ok &= (ev["y"] >= -0.5) & (ev["y"] <= h - 0.5)
        df = pd.DataFrame(
            {k: ev[k][ok] for k in ("x", "y", "r", "seen", "snr", "contrast", "rms", "chance")}
        )
        df["sign"] = sign
        parts.append(df)
    df = pd.concat(parts, ignore_index=True)
    return _merge_same(df)


def rim_significant(ev, n_rays: int = N_RAYS) -> np.ndarray:
    """Whether the rays seen on each circle are more than chance would put there.

    A ray whose edge fell anywhere in the search span would be "on" the circle with
    probability ``chance`` (the tolerance band over the span); ``seen`` × ``n_rays`` rays
    on it is significant if the binomial tail probability of that many or more is below
    10^-``MIN_RIM_LOG10P``. The tolerance is at least 0.08 r and the span 0.45 r
    (``chance`` ≥ 0.36), so a sharp rim needs 21 rays of 32 (0.66) and a small or blurred
    one, whose tolerance band fills more of its span, more (26 at ``chance`` 0.5): a fixed
    least ``seen`` let small texture circles through at chance level and held back
    blurred rims that are far above it.

    Parameters
    ----------
    ev : dict of arrays
        ``seen`` and ``chance`` of each circle (:func:`~clogkit.vision.evidence.refine_at_scale`).

    Returns
    -------
    ndarray of bool
    """
    from scipy.special import bdtrc

    k = np.round(np.nan_to_num(ev["seen"]) * n_rays)
    p0 = np.clip(np.nan_to_num(ev["chance"], nan=1.0), 1e-6, 1.0)
    # P(X >= k) = P(X > k - 1) (bdtrc: the binomial survival function; 1 for k <= 0),
    # without scipy.stats (its import costs a second on the first frame)
    with np.errstate(divide="ignore"):
        sf = np.where(k >= 1, bdtrc(np.maximum(k - 1.0, 0.0), n_rays, p0), 1.0)
        lp = -np.log(sf) / np.log(10.0)
    return lp >= MIN_RIM_LOG10P


def _merge_same(df):
    """One row per circle found from several candidates (centres and radii within 10 %)."""
    from itertools import chain

    from scipy.spatial import cKDTree

    from clogkit.vision.kernels import drop_later_of_pairs

    if len(df) < 2:
        return df
    df = df.iloc[np.argsort(-(df["seen"] * df["snr"]).to_numpy(), kind="stable")].reset_index(
        drop=True
    )
    xy = df[["x", "y"]].to_numpy()
    r = df["r"].to_numpy()
    keep = np.ones(len(df), bool)
    # the pairs in the order the tree's set gives them (the greedy pass below depends on
    # it); the geometric test at once for all of them, the greedy pass only over those
    # passing
    found = cKDTree(xy).query_pairs(0.1 * r.max())
    pairs = np.fromiter(chain.from_iterable(found), np.intp, 2 * len(found)).reshape(-1, 2)
    if len(pairs):
        a, b = pairs.min(axis=1), pairs.max(axis=1)
        rmin = 0.1 * np.minimum(r[a], r[b])
        same = (np.hypot(xy[a, 0] - xy[b, 0], xy[a, 1] - xy[b, 1]) < rmin) & (
            np.abs(r[a] - r[b]) < rmin
        )
        keep = drop_later_of_pairs(a[same], b[same], len(df))
    return df[keep].reset_index(drop=True)


def compete(df: pd.DataFrame) -> pd.DataFrame:
    from scipy.spatial import cKDTree

    from clogkit.vision.kernels import greedy_no_clash

    if len(df) < 2:
        return df.reset_index(drop=True)
    xy = df[["x", "y"]].to_numpy()
    r = df["r"].to_numpy()
    ev = (df["seen"] * df["snr"]).to_numpy()
    tree = cKDTree(xy)
    n = len(df)
    inside = [[] for _ in range(n)]  # circles enclosed by i
    oi, oj = _neighbours(tree, xy, r)
    d = np.hypot(xy[oi, 0] - xy[oj, 0], xy[oi, 1] - xy[oj, 1])
    enc = (oj != oi) & (r[oi] >= NEST_RATIO * r[oj]) & (d + r[oj] <= r[oi] * 1.05)
    for i, j in zip(oi[enc].tolist(), oj[enc].tolist()):
        inside[i].append(j)
    alive = np.ones(n, bool)
    multi = np.zeros(n, bool)  # encloses two or more circles that do not overlap
    # clusters: enclosing several non-overlapping circles that fill much of it
    for i in np.argsort(-r):
        js = [j for j in inside[i] if alive[j]]
        if len(js) < 2:
            continue
        js = sorted(js, key=lambda j: -ev[j])
        chosen = []
        for j in js:
            if all(np.hypot(*(xy[j] - xy[k])) >= 0.8 * (r[j] + r[k]) for k in chosen):
                chosen.append(j)
        multi[i] = len(chosen) >= 2
        if multi[i] and np.sum(r[chosen] ** 2) >= CLUSTER_FILL * r[i] ** 2:
            alive[i] = False
    # of two that overlap by more than MAX_OVERLAP of the smaller radius, the first in
    # order (more evidence) stays
    oi, oj = _neighbours(tree, xy, r + r.max())
    overlap = r[oi] + r[oj] - np.hypot(xy[oi, 0] - xy[oj, 0], xy[oi, 1] - xy[oj, 1])
    clash = overlap > MAX_OVERLAP * np.minimum(r[oi], r[oj])
    # cores: inside a larger surviving circle. The enclosed circles are a core only if
    # the encloser is a particle: one that holds two or more separate circles (more than
    # one particle's core) and then loses the overlap pass was a cluster outline too
    # sparse for the cluster test, and gives its enclosed circles back
    lost = np.zeros(n, bool)
    while True:
        live = alive & ~lost
        for i in range(n):
            if live[i]:
                for j in inside[i]:
                    live[j] = False
        order = np.array([i for i in np.argsort(-ev, kind="stable") if live[i]], dtype=np.intp)
        keep = greedy_no_clash(order, oi[clash], oj[clash], n)
        new = live & multi & ~keep
        if not new.any():
            break
        lost |= new
    return df[keep].reset_index(drop=True)


# ---------------------------------------------------------------------------------------
# the look's two entry points (see clogkit.vision.looks)
# ---------------------------------------------------------------------------------------
def polish(pyr: Pyramid, df: pd.DataFrame) -> pd.DataFrame:
    """Each particle refined once more from its own circle (span 0.85-1.15 r, then the
    narrow passes of :func:`~clogkit.vision.evidence.refine_at_scale`).

    Near-duplicate candidates of one particle converge to circles a few per cent apart;
    which of them wins depends on which candidates a frame happens to produce (a crop,
    a neighbour). Refining the winner from its own circle makes the result a property of
    the particle. Rows whose polished circle fails are kept as they were.
    """
    if len(df) == 0:
        return df
    ev = refine_at_scale(
        pyr, df["x"].to_numpy(), df["y"].to_numpy(), df["r"].to_numpy(), span=(0.85, 1.15)
    )
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(ev["r"]) & rim_significant(ev) & (ev["moved"] < 0.1)
    out = df.copy()
    for k in ("x", "y", "r", "seen", "snr", "contrast", "rms", "chance"):
        out[k] = np.where(ok, ev[k], out[k].to_numpy())
    return out


def sharpen(pyr: Pyramid, df: pd.DataFrame) -> pd.DataFrame:
    """Each particle's radius measured once more on less smoothed rays.

    The ray smoothing that finds and tests a particle (σ = ``RAY_SMOOTHING`` r, which
    holds a blurred edge's location against the noise) biases its radius inward: it
    merges the drop with what lies either side of it (a darkening shoulder inside the
    rim, the rise of a neighbour across a narrow gap), which moves the drop's centroid,
    and the disk's curvature adds σ²/2r. On the PeGS2 photograph (σ 5.6 px at r 50 px)
    the rays' median edge moved from 50.6 to 49.2 px and from 51.4 to 49.3 px between
    σ 1.4 and 5.6 px, and the radii came out 4 % small (the half-maximum of the mean
    radial profile is within 1 % of the truth). The centre is not biased (the shift is
    along each ray, alike round a particle) and keeps the smoothed fit's lower noise;
    the radius is refit from the circle (span 0.85-1.15 r, two passes) at
    ``SHARP_SMOOTHING`` r (still a fraction of the radius, so that a particle keeps its
    radius at 0.5x; at 0.25x the PeGS2 disks, r 12-18 px, reach the 0.7 px floor and
    agree within 1.7 %) and kept where that circle's rim is significant and its centre
    stays within 0.1 r. Particles whose smoothing is already that small, and rows whose
    sharp circle fails, keep their radius.
    """
    from clogkit.vision.evidence import SHARP_SMOOTHING

    if len(df) == 0:
        return df
    x, y, r = (df[c].to_numpy() for c in ("x", "y", "r"))
    r_level = r / 2.0 ** pyr.level_of(r)
    sigma = pyr.smoothing_of(r_level, SHARP_SMOOTHING)
    sel = np.flatnonzero(sigma < pyr.smoothing_of(r_level))
    if len(sel) == 0:
        return df
    ev = refine_at_scale(
        pyr, x[sel], y[sel], r[sel], span=(0.85, 1.15), passes=2, sigma=sigma[sel]
    )
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(ev["r"]) & rim_significant(ev) & (ev["moved"] < 0.1)
    out = df.copy()
    r_new = r.copy()
    r_new[sel[ok]] = ev["r"][ok]
    out["r"] = r_new
    return out


def _found(channel, r_range, quantum, sign, cands=None, pyramids=None, spare=None):
    """Particles of one orientation: passing circles, competition, polish, region test.
    ``pyramids``: a dict of the :class:`Pyramid` of each sign, shared between calls on
    the same channel; ``spare``: float32 arrays they may reuse (:func:`circles`)."""
    pyramids = {} if pyramids is None else pyramids
    found = compete(
        circles(
            channel,
            r_range,
            signs=(sign,),
            quantum=quantum,
            pyramids=pyramids,
            cands=cands,
            spare=spare,
        )
    )
    found = polish(pyramids[sign], found)
    if len(found):
        # a region of its own: interior unlike its surroundings (texture circles are not)
        t = region_contrast(pyramids[sign], found["x"], found["y"], found["r"])
        found = found[t >= MIN_REGION_CONTRAST].reset_index(drop=True)
    # the evidence tests judged the smoothed circle; its radius is measured sharp
    return sharpen(pyramids[sign], found)


def calibrate(image, *, diameter=None, polarity="auto", n_rays=None):
    """Settings (see :func:`calibrate_detect`)."""
    return calibrate_detect(image, diameter=diameter, polarity=polarity)[0]


def calibrate_detect(image, *, diameter=None, polarity="auto", frame=0):
    """Settings of the ``auto`` look from one frame: the channel, the polarity and the
    radius range that later frames search.

    ``diameter`` is a hint: a float (searched within a factor 1.5 either side) or a
    ``(d_min, d_max)`` range, px. ``polarity="auto"`` keeps the orientation whose
    particles explain the most image area with rim seen (Σ seen × r²).

    Returns
    -------
    (DetectorSettings, DataFrame)
        The settings and the detections of this frame.
    """
    from dataclasses import replace

    from clogkit.errors import ParameterError
    from clogkit.vision.detect import (
        DetectorSettings,
        _calibration_input,
        _channel_levels,
        to_channel_from_raw,
    )

    projection, raw = _calibration_input(image)
    offset, gain = _channel_levels(raw)
    r_range = radius_range(diameter, raw.shape)
    base = DetectorSettings(
        diameter=0.0,
        polarity="bright",
        look="auto",
        projection=projection,
        offset=offset,
        gain=gain,
        r_min=r_range[0],
        r_max=r_range[1],
        quantum=_quantum(image, gain),
    )
    channel = to_channel_from_raw(raw, base)
    tries = {"bright": (1.0,), "dark": (-1.0,), "auto": (1.0, -1.0)}[polarity]
    pol = "both" if len(tries) > 1 else polarity
    spare = []  # the scale space's buffers, for the pyramid's smoothed levels
    cands = scale_space_candidates(channel, r_range, polarity=pol, spare=spare)
    best = None
    pyramids = {}
    for sign in tries:
        found = _found(channel, r_range, base.quantum, sign, cands, pyramids, spare)
        area = float(np.sum(found["seen"] * found["r"] ** 2)) if len(found) else 0.0
        if best is None or area > best[0]:
            best = (area, sign, found)
    area, sign, found = best
    if area <= 0:
        raise ParameterError("no particles found in the image")
    if diameter is None:
        found = found[found["r"] >= population_radius(found["r"]) / SIZE_SPREAD]
        found = found.reset_index(drop=True)
    d = float(2.0 * np.median(found["r"]))
    # later frames of a video search the sizes this frame showed (±VIDEO_SIZE_MARGIN):
    # particles keep their size from frame to frame, and the search is then a few scales
    # instead of the whole range; this frame's own detections come from the whole range
    r_lo = max(r_range[0], float(found["r"].min()) / VIDEO_SIZE_MARGIN)
    r_hi = min(r_range[1], float(found["r"].max()) * VIDEO_SIZE_MARGIN)
    settings = replace(
        base, polarity="bright" if sign > 0 else "dark", diameter=d, r_min=r_lo, r_max=r_hi
    )
    return settings, _table(found, channel.shape, frame)


def population_radius(r) -> float:
    """The radius that holds half the particle area: the area-weighted median of ``r``.

    Small circles are many where a frame has specks or a particle's parts; weighting by
    area lets the particles that fill the frame decide.

    Examples
    --------
    >>> population_radius([50.0, 52.0, 70.0, 4.0, 4.5, 5.0, 5.5, 6.0])
    52.0
    """
    r = np.sort(np.asarray(r, dtype=float))
    if r.size == 0:
        return float("nan")
    cum = np.cumsum(r**2)
    return float(r[np.searchsorted(cum, 0.5 * cum[-1])])


def radius_range(diameter, shape) -> tuple[float, float]:
    """Radius range (px) searched for a diameter hint (None, a float or a pair)."""
    from clogkit.errors import ParameterError

    if diameter is None:
        return default_range(shape)
    if np.ndim(diameter) == 0:
        d = float(diameter)
        if not (math.isfinite(d) and d > 3.0):
            raise ParameterError(
                f"diameter must be > 3 px for the auto look (a value d is searched from "
                f"d/1.5 to 1.5 d, and d/1.5 must exceed 2 px), got {diameter!r}"
            )
        lo, hi = d / 1.5, d * 1.5
    else:
        lo, hi = (float(v) for v in diameter)
    if not (math.isfinite(hi) and lo > 2.0 and hi >= lo):
        raise ParameterError(
            f"diameter must be a range MIN-MAX with 2 px < MIN <= MAX, got {diameter!r}"
        )
    # a hint, not a bound: particles a little outside it (a lab's range is rounded) are kept
    return max(lo / 2.0 / HINT_MARGIN, 1.5), hi / 2.0 * HINT_MARGIN


def _quantum(image, gain) -> float:
    dt = np.asarray(image).dtype
    if dt == np.uint8:
        return gain / 255.0
    if dt == np.uint16:
        return gain / 65535.0
    return 0.0


def detect(channel, settings, frame: int, *, n_rays=None, region=None) -> pd.DataFrame:
    """Detections of one frame (particles-bright ``channel``) with ``settings``
    (``region`` is not used: each circle stands on its own evidence)."""

    found = _found(channel, (settings.r_min, settings.r_max), settings.quantum, 1.0)
    return _table(found, channel.shape, frame)


def _table(found, shape, frame):
    from clogkit.vision.detect import DETECTION_COLUMNS

    h, w = shape
    x, y, r = found["x"].to_numpy(), found["y"].to_numpy(), found["r"].to_numpy()
    df = pd.DataFrame(
        {
            "frame": np.full(len(found), int(frame), dtype=np.int64),
            "x": x,
            "y": y,
            "r": r,
            "score": found["seen"].to_numpy(),
            "contrast": found["contrast"].to_numpy(),
            "rms": found["rms"].to_numpy() * r,
            "edge": (x - r < -0.5) | (y - r < -0.5) | (x + r > w - 0.5) | (y + r > h - 0.5),
            "snr": found["snr"].to_numpy(),
        }
    )
    return df.sort_values(["y", "x"]).reset_index(drop=True)[[*DETECTION_COLUMNS, "snr"]]
