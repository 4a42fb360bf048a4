"""Trial outcome from tracked detections: splitting, drained or clogged, and the arch.

Definitions (all on particles whose centre is upstream of the exit line, inside the
chamber: "in the hopper"):

- ``counts[f]``: particles in the hopper in frame f (median of 3 frames against
  single-frame detection dropouts).
- **Trials** are split where the count jumps *up* (the lab refills the hopper): a rise
  of at least ``max(5, 5 %)`` of the peak count. A trial starts where the count reaches
  its plateau after the rise and ends the frame before the next rise begins.
- **Drained**: the count reaches 0; ``end_frame`` is the first empty frame.
- **Clogged**: particles remain, the count stays constant and nothing moves (90th
  percentile of the displacement of tracked particles below ``0.1 d``) for
  ``still_frames``; ``clog_frame`` is the frame the count last dropped (the last
  particle left), the arch is searched on the last frame of the still stretch.
- Otherwise **unfinished** if particles were still leaving in the last ``still_frames``
  (the video ended while flowing), else **ambiguous** (e.g. no outflow but motion, or a
  fluctuating count); neither is guessed.

The arch is :func:`clogkit.arch.find_arch` on that frame's detections and the detected
walls, in the hopper frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from clogkit.arch import find_arch

#: Relative contact slack for arches found on detections (detection radii err by ~2 %).
ARCH_CONTACT_TOLERANCE = 0.08


@dataclass(frozen=True)
class TrialResult:
    """Outcome of one trial.

    Attributes
    ----------
    start_frame, end_frame : int
        First frame of the trial, and the frame it ended (drain / clog / last frame).
    last_frame : int
        Last frame of the trial's segment of the video.
    outcome : str
        drained | clogged | unfinished | ambiguous
    clog_frame : int or None
        Frame the last particle left before a clog.
    n_initial, n_remaining : int
    arch : tuple of int
        Row labels (in the detections table) of the arch particles, left to right.
    arch_frame : int or None
        Frame the arch was searched on.
    note : str
        Why an outcome is unfinished or ambiguous, or other remarks.
    """

    start_frame: int
    end_frame: int
    last_frame: int
    outcome: str
    clog_frame: int | None
    n_initial: int
    n_remaining: int
    arch: tuple[int, ...] = ()
    arch_frame: int | None = None
    note: str = ""
    counts: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int), repr=False)

    @property
    def arch_size(self) -> int:
        """Number of particles in the arch."""
        return len(self.arch)

    def to_dict(self) -> dict:
        """Plain values (no counts array)."""
        return {
            "start_frame": self.start_frame,
            "end_frame": self.end_frame,
            "last_frame": self.last_frame,
            "outcome": self.outcome,
            "clog_frame": self.clog_frame,
            "n_initial": self.n_initial,
            "n_remaining": self.n_remaining,
            "arch_size": self.arch_size,
            "arch_frame": self.arch_frame,
            "note": self.note,
        }


def hopper_counts(detections: pd.DataFrame, n_frames: int) -> np.ndarray:
    """Particles in the hopper per frame (raw), from an ``in_hopper`` column."""
    inside = detections[detections["in_hopper"].to_numpy(dtype=bool)]
    return np.bincount(inside["frame"].to_numpy(dtype=np.int64), minlength=n_frames)[:n_frames]


def _smooth(counts: np.ndarray) -> np.ndarray:
    from scipy.ndimage import median_filter

    if len(counts) < 3:
        return counts.copy()
    return median_filter(counts, size=3, mode="nearest")


def split_trials(counts: np.ndarray, *, rise_min: float | None = None,
                 plateau_window: int = 10) -> list[tuple[int, int]]:
    """Split a video's count series into trials at refills; ``[(start, last), ...]``."""
    c = _smooth(np.asarray(counts))
    n = len(c)
    if n == 0:
        return []
    peak = int(c.max())
    rise = max(5.0, 0.05 * peak) if rise_min is None else float(rise_min)
    segments = []
    seg_start = 0
    low = c[0]
    low_at = 0
    t = 1
    while t < n:
        if c[t] <= low:  # the last frame at the minimum: the refill starts after it
            low, low_at = c[t], t
        if c[t] - low >= rise:
            # the refill started just after the last frame at the minimum
            segments.append((seg_start, low_at))
            seg_start = low_at + 1
            low, low_at = c[t], t
        t += 1
    segments.append((seg_start, n - 1))
    out = []
    for a, b in segments:
        # a trial starts once the count has reached its plateau after filling
        window = c[a:min(b + 1, a + plateau_window + 1)]
        top = window.max()
        tol = max(1, int(0.01 * top))
        start = a + int(np.argmax(window >= top - tol))
        if b - start >= 1:
            out.append((start, b))
    return out


def _positions(tracks: pd.DataFrame, frame: int) -> pd.DataFrame:
    return tracks[tracks["frame"] == frame].set_index("particle")[["x", "y"]]


def _still(tracks: pd.DataFrame, f0: int, f1: int, d: float, max_move: float) -> bool:
    a = _positions(tracks, f0)
    b = _positions(tracks, f1)
    common = a.index.intersection(b.index)
    if len(common) < max(1, 0.5 * min(len(a), len(b))):
        return False
    move = np.hypot(*(b.loc[common].to_numpy() - a.loc[common].to_numpy()).T)
    return bool(np.percentile(move, 90) < max_move * d)


def classify_trial(
    counts: np.ndarray,
    tracks: pd.DataFrame,
    start: int,
    last: int,
    *,
    d: float,
    hopper,
    pixel_frame,
    still_frames: int = 10,
    max_move: float = 0.1,
    count_tolerance: int | None = None,
    contact_tolerance: float = ARCH_CONTACT_TOLERANCE,
) -> TrialResult:
    """Outcome of the trial occupying frames ``start..last`` (see the module doc).

    Parameters
    ----------
    counts : ndarray
        Raw particles-in-hopper count per frame of the video.
    tracks : pandas.DataFrame
        Linked detections of the video with ``frame, x, y, r, particle, in_hopper``.
    d : float
        Mean particle diameter, px.
    hopper, pixel_frame :
        The detected geometry (:class:`clogkit.vision.hopper_fit.HopperFit` parts).
    still_frames : int
        Frames without outflow or motion that make a clog.
    max_move : float
        Largest 90th-percentile displacement over ``still_frames``, in diameters.
    count_tolerance : int, optional
        Allowed spread of the count over a still stretch (default: 0.5 % of the initial
        count, at least 0).
    """
    c = _smooth(np.asarray(counts))
    seg = c[start:last + 1]
    n_initial = int(seg[:3].max()) if len(seg) else 0
    tol = max(1, int(0.005 * n_initial)) if count_tolerance is None else int(count_tolerance)
    base = {"start_frame": int(start), "last_frame": int(last), "n_initial": n_initial,
            "counts": np.asarray(counts)[start:last + 1].copy()}
    empty = np.flatnonzero(seg == 0)
    # candidate clog: first frame after which the count stays put for still_frames
    for t in range(len(seg) - still_frames):
        if empty.size and t >= empty[0]:
            break
        window = seg[t:t + still_frames + 1]
        if seg[t] == 0 or window.max() - window.min() > tol:
            continue
        if not _still(tracks, start + t, start + t + still_frames, d, max_move):
            continue
        # extend the still stretch as long as the count holds
        end = t + still_frames
        while end + 1 < len(seg) and abs(seg[end + 1] - seg[t]) <= tol:
            end += 1
        drops = np.flatnonzero(np.diff(seg[:t + 1]) < 0)
        clog_frame = start + (int(drops[-1]) + 1 if drops.size else 0)
        arch_frame = start + end
        arch, note = _arch_on_frame(tracks, arch_frame, hopper, pixel_frame, contact_tolerance)
        return TrialResult(outcome="clogged", end_frame=clog_frame, clog_frame=clog_frame,
                           n_remaining=int(seg[t]), arch=arch, arch_frame=arch_frame,
                           note=note, **base)
    if empty.size:
        return TrialResult(outcome="drained", end_frame=start + int(empty[0]), clog_frame=None,
                           n_remaining=0, **base)
    tail = seg[-(still_frames + 1):]
    if len(tail) > 1 and tail[0] - tail[-1] > tol:
        return TrialResult(outcome="unfinished", end_frame=int(last), clog_frame=None,
                           n_remaining=int(seg[-1]),
                           note="the video ends while particles are still leaving", **base)
    arch, _ = _arch_on_frame(tracks, int(last), hopper, pixel_frame, contact_tolerance)
    return TrialResult(outcome="ambiguous", end_frame=int(last), clog_frame=None,
                       n_remaining=int(seg[-1]), arch=arch, arch_frame=int(last),
                       note=f"no outflow at the end, but no {still_frames}-frame still stretch "
                            "either (motion, or too short to tell)", **base)


def _arch_on_frame(tracks, frame, hopper, pixel_frame, contact_tolerance):
    rows = tracks[(tracks["frame"] == frame)]
    if "in_material" in rows.columns:
        rows = rows[~rows["in_material"].to_numpy(dtype=bool)]
    arch = arch_of(rows, hopper, pixel_frame, contact_tolerance=contact_tolerance)
    note = "" if arch else "clogged, but no arch spanning the exit was found"
    return arch, note


def arch_of(detections: pd.DataFrame, hopper, pixel_frame, *,
            contact_tolerance: float = ARCH_CONTACT_TOLERANCE) -> tuple[int, ...]:
    """Row labels of the arch in one frame's detections (empty tuple if none).

    Only particles upstream of the exit line count (those already leaving are not part
    of a clog).
    """
    if len(detections) == 0:
        return ()
    hxy = pixel_frame.from_pixels(detections[["x", "y"]].to_numpy())
    r = pixel_frame.length_from_pixels(detections["r"].to_numpy())
    up = hxy[:, 1] > hopper.exit_y - 0.5 * np.asarray(r)
    idx = np.flatnonzero(up)
    found = find_arch(hxy[idx, 0], hxy[idx, 1], np.asarray(r)[idx], hopper,
                      contact_tolerance=contact_tolerance)
    labels = detections.index.to_numpy()[idx[found]]
    return tuple(int(v) for v in labels)


def analyse_trials(counts, tracks, *, d, hopper, pixel_frame, still_frames=10,
                   max_move=0.1) -> list[TrialResult]:
    """Split the video's count series into trials and classify each."""
    results = []
    for start, last in split_trials(counts):
        results.append(classify_trial(counts, tracks, start, last, d=d, hopper=hopper,
                                      pixel_frame=pixel_frame, still_frames=still_frames,
                                      max_move=max_move))
    return results
