"""Detections that show only the empty hopper: circles made of the background's own
structure (a plate's end beside an exit tip, a scratch, a bolt head), not particles.

A particle changes the image: where it lies the frame differs from the empty hopper. The
empty hopper at a pixel is the median of the frames in which no detected particle covers
it (:func:`clogkit.vision.hopper_fit.masked_static_image`), and its noise is the spread of
those frames about it (codec and sensor noise, larger along the background's edges). A
detection whose disk (to a pixel past its rim) differs from that background by less
than a few noise widths at nearly every pixel is refused.

The background is trusted only at pixels free of detections in a good share of the
frames: a resting particle that the detector misses in a few frames puts itself into the
median of the frames that are "free" there, and would then look like background. And
only circles found again at the same place are judged: background structure does not
move.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

#: A pixel's background is trusted where no detection covers it in at least this share
#: of the sampled frames: a resting particle found in at least 3 of every 4 frames (the
#: bead look's recall in piles is 0.9 and more) cannot pass for background.
MIN_FREE_SHARE = 0.25

#: A detection shows only the background when the 90th percentile of ``|frame -
#: background| / noise`` over its disk is below this (pure noise: 1.64). On the plates
#: world, circles at plate ends reached 4.3 and the particles 43 and more.
MAX_CHANGE = 6.0

#: ... of the pixels of its disk (radius + 1 px) at least this share must be trusted.
MIN_TRUSTED_SHARE = 0.5

#: A detection recurs when another frame holds one centred within this many px (the
#: spread of one fixed circle's fitted centre over a video's frames).
RECUR_PX = 1.0


@dataclass
class Background:
    """The empty hopper seen in a video, in grey levels (float32, ``H × W``).

    Attributes
    ----------
    level : ndarray
        Per-pixel median over the sampled frames of the pixels no detection covers.
    noise : ndarray
        Per-pixel robust spread (1.4826 × median absolute deviation) of those pixels
        about ``level``, at least the median spread of the image and the rounding
        error of its levels (1/√12 of a level for integer frames).
    trusted : ndarray of bool
        Pixels free of detections in at least ``MIN_FREE_SHARE`` of the sampled frames.
    """

    level: np.ndarray
    noise: np.ndarray
    trusted: np.ndarray


def grey(frame: np.ndarray) -> np.ndarray:
    """A frame as float32 grey levels (the mean of the colour channels)."""
    f = np.asarray(frame, dtype=np.float32)
    return f.mean(axis=2) if f.ndim == 3 else f


def background(
    frames, detections: pd.DataFrame, *, max_frames: int = 31, pad: float = 3.0
) -> Background:
    """The empty hopper of ``frames`` with its per-pixel noise (:class:`Background`).

    Parameters
    ----------
    frames : sequence of ndarray
    detections : pandas.DataFrame
        ``frame, x, y, r`` (px) of every frame's detections.
    max_frames : int
        Frames sampled evenly over the sequence.
    pad : float
        Extra radius of each detection's masked disk, px (blur and detection error).
    """
    from clogkit.vision.hopper_fit import MEDIAN_BAND_BYTES, _frame_median, particle_mask

    n = len(frames)
    idx = np.unique(np.linspace(0, n - 1, min(n, max_frames)).round().astype(int))
    images = [grey(frames[int(i)]) for i in idx]
    by_frame = dict(tuple(detections.groupby("frame")))
    shape = images[0].shape
    covers = [particle_mask(shape, by_frame.get(int(i)), pad=pad) for i in idx]
    free = len(idx) - np.sum(covers, axis=0)
    level = np.empty(shape, np.float32)
    noise = np.empty(shape, np.float32)
    band = max(1, MEDIAN_BAND_BYTES // max(4 * len(images) * shape[1], 1))
    for r0 in range(0, shape[0], band):
        rows = slice(r0, min(shape[0], r0 + band))
        stack = np.stack([im[rows] for im in images])
        for k, c in enumerate(covers):
            stack[k][c[rows]] = np.nan
        med = _frame_median(stack)
        level[rows] = med
        noise[rows] = 1.4826 * _frame_median(np.abs(stack - med[None]))
    trusted = free >= max(1, MIN_FREE_SHARE * len(idx))
    # the floor: the image's median spread, and at least the rounding of its levels
    # (identical frames, as a still copied into a video, have no spread at all)
    first = np.asarray(frames[int(idx[0])])
    if np.issubdtype(first.dtype, np.integer):
        quantum = 1.0 / np.sqrt(12.0)
    else:
        span = float(np.nanmax(images[0]) - np.nanmin(images[0]))
        quantum = 1e-6 * (span if span > 0 else 1.0)
    floor = np.nanmedian(noise[trusted]) if trusted.any() else quantum
    floor = max(float(floor) if np.isfinite(floor) else 0.0, quantum)
    noise = np.where(np.isfinite(noise), np.fmax(noise, floor), np.inf).astype(np.float32)
    return Background(level=level, noise=noise, trusted=trusted & np.isfinite(level))


def change_from_background(frame: np.ndarray, found: pd.DataFrame, bg: Background) -> np.ndarray:
    """Per detection of one frame, the 90th percentile of ``|frame - background| / noise``
    over its disk (radius + 1 px); nan where under ``MIN_TRUSTED_SHARE`` of the disk is
    trusted background (no evidence either way).

    Examples
    --------
    >>> import numpy as np, pandas as pd
    >>> rng = np.random.default_rng(0)
    >>> level = np.full((40, 40), 100.0, np.float32)
    >>> bg = Background(level, np.ones_like(level), np.ones((40, 40), bool))
    >>> frame = level + rng.normal(0, 1, level.shape)
    >>> yy, xx = np.mgrid[0:40, 0:40]
    >>> frame[(xx - 28) ** 2 + (yy - 20) ** 2 <= 25] -= 30  # a particle at (28, 20)
    >>> found = pd.DataFrame({"x": [10.0, 28.0], "y": [20.0, 20.0], "r": [5.0, 5.0]})
    >>> z = change_from_background(frame, found, bg)
    >>> bool(z[0] < MAX_CHANGE), bool(z[1] > MAX_CHANGE)
    (True, True)
    """
    from clogkit.vision.kernels import disk_change_quantile

    f = np.ascontiguousarray(grey(frame))
    xyr = found[["x", "y", "r"]].to_numpy(dtype=np.float64)
    return disk_change_quantile(
        f, bg.level, bg.noise, bg.trusted, xyr[:, 0], xyr[:, 1], xyr[:, 2] + 1.0, 0.9,
        MIN_TRUSTED_SHARE,
    )  # fmt: skip


def recurrences(detections: pd.DataFrame, *, reach: float = RECUR_PX) -> np.ndarray:
    """Per detection, how many other frames hold a detection centred within ``reach`` px.

    Examples
    --------
    >>> import pandas as pd
    >>> det = pd.DataFrame({"frame": [0, 1, 2, 2], "x": [5.0, 5.3, 5.1, 30.0],
    ...                     "y": [5.0, 4.8, 5.2, 9.0]})
    >>> recurrences(det).tolist()
    [2, 2, 2, 0]
    """
    from scipy.spatial import cKDTree

    xy = detections[["x", "y"]].to_numpy(dtype=float)
    frame = detections["frame"].to_numpy()
    out = np.zeros(len(xy), dtype=int)
    if len(xy) == 0:
        return out
    for i, near in enumerate(cKDTree(xy).query_ball_point(xy, reach)):
        out[i] = len(np.unique(frame[near])) - 1
    return out


def shows_background(frames, detections: pd.DataFrame, bg: Background) -> np.ndarray:
    """Bool per row of ``detections``: its disk shows the empty hopper (not a particle).

    Tested: detections on trusted background that recur (:func:`recurrences`: the
    background's structure is fixed, so a circle it shows is found at the same place in
    other frames; a particle passing is found there once, and a real particle is not
    refused on one frame's look). Only frames holding such a detection are read.
    """
    out = np.zeros(len(detections), dtype=bool)
    if len(detections) == 0:
        return out
    ij = np.clip(
        np.rint(detections[["y", "x"]].to_numpy()).astype(int),
        0,
        [bg.trusted.shape[0] - 1, bg.trusted.shape[1] - 1],
    )
    testable = bg.trusted[ij[:, 0], ij[:, 1]] & (recurrences(detections) >= 1)
    frame_of = detections["frame"].to_numpy()
    for f in np.unique(frame_of[testable]):
        rows = np.flatnonzero((frame_of == f) & testable)
        z = change_from_background(frames[int(f)], detections.iloc[rows], bg)
        out[rows] = z < MAX_CHANGE  # nan: no evidence, kept
    return out
