"""Trial outcome from tracked detections: splitting, drained or clogged, and the arch.

Definitions (all on particles whose centre is upstream of the exit line, inside the
chamber: "in the hopper"):

- ``counts[f]``: particles in the hopper in frame f (median of 3 frames against
  single-frame detection dropouts).
- **Trials** are split where the count jumps *up* sharply (the lab refills the hopper):
  a rise of at least ``max(5, 20 %)`` of the peak count within ``rise_frames`` frames,
  held for 3 frames, so detection flicker near the exit never splits a trial. A trial
  starts where the count reaches its plateau after the rise and ends the frame before
  the next rise begins.
- The outcome is read from the trial's **final state**, its last ``still_frames``
  frames (a rendered or recorded trial ends on the pile at rest or on the empty hopper):
  **drained** if the hopper is empty there (``end_frame``: first frame of the final
  empty stretch), or holds only one or two detections (at most 2 % of the initial
  count) that form no arch (a particle crossing the exit line, a stray detection);
  **clogged** if particles remain, their count holds and the particles
  near the exit are still (90th percentile speed below ``0.05 d`` per frame;
  ``clog_frame``: the frame after the count was last above its final level);
  otherwise **unfinished** if the count still falls (the video ended while flowing),
  else **ambiguous**; neither is guessed.

The arch is :func:`clogkit.arch.find_arch` on that frame's detections and the detected
walls, in the hopper frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from clogkit.arch import find_arch

#: Relative contact slack for arches found on detections: detected radii err by a few
#: per cent and soft particles in an arch are pressed together, so contacts are
#: judged with 15 % slack.
ARCH_CONTACT_TOLERANCE = 0.15

#: Largest spread of the (3-frame median) count over a clog's final state, as a fraction
#: of the count (at least 2): false and missed detections in a dense resting pile.
FLICKER_FRACTION = 0.05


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


def exits_per_frame(tracks: pd.DataFrame, start: int, last: int) -> np.ndarray:
    """Particles that left the hopper, per frame of ``start..last`` (tracks).

    A track leaves once, at the first frame after its last one in the hopper, when it is
    seen past the exit line (``in_hopper`` False) after having been in the hopper in the
    segment; a track that ends in the hopper (an arch particle jittering across the exit
    line and back, a track lost in the pile) has not left (unlike
    :func:`clogkit.vision.track.exit_crossings`, every crossing of the line). Needs
    ``frame, particle, in_hopper``; an empty array of zeros without them.

    Returns
    -------
    ndarray of int, ``(last - start + 1,)``
    """
    n = int(last) - int(start) + 1
    out = np.zeros(max(n, 0), dtype=np.int64)
    need = {"frame", "particle", "in_hopper"}
    if n <= 0 or tracks is None or not need.issubset(tracks.columns):
        return out
    seg = tracks[(tracks["frame"] >= start) & (tracks["frame"] <= last)]
    if len(seg) == 0:
        return out
    seg = seg.sort_values(["particle", "frame"], kind="stable")
    pid = seg["particle"].to_numpy()
    frame = seg["frame"].to_numpy(dtype=np.int64)
    inside = seg["in_hopper"].to_numpy(dtype=bool)
    bounds = np.flatnonzero(np.diff(pid)) + 1
    for lo, hi in zip(np.r_[0, bounds], np.r_[bounds, len(pid)]):
        ins = inside[lo:hi]
        if ins.any() and not ins[-1]:
            k = lo + int(np.flatnonzero(ins)[-1]) + 1
            out[frame[k] - start] += 1
    return out


def _smooth(counts: np.ndarray) -> np.ndarray:
    from scipy.ndimage import median_filter

    if len(counts) < 3:
        return counts.copy()
    return median_filter(counts, size=3, mode="nearest")


def split_trials(
    counts: np.ndarray,
    *,
    rise_min: float | None = None,
    rise_frames: int = 5,
    hold_frames: int = 3,
    plateau_window: int = 10,
) -> list[tuple[int, int]]:
    """Split a video's count series into trials at refills; ``[(start, last), ...]``.

    A refill is a rise of the (3-frame median) count by at least ``rise_min`` (default
    ``max(5, 20 %)`` of the peak count) above the lowest count of the preceding
    ``rise_frames`` frames, still that high ``hold_frames`` frames later: large, sharp
    and lasting, unlike the flicker of detections near the exit.
    """
    c = _smooth(np.asarray(counts))
    n = len(c)
    if n == 0:
        return []
    peak = int(c.max())
    rise = max(5.0, 0.2 * peak) if rise_min is None else float(rise_min)
    segments = []
    seg_start = 0
    t = 1
    while t < n:
        lo_from = max(seg_start, t - rise_frames)
        window = c[lo_from:t]
        if window.size == 0:
            t += 1
            continue
        low = window.min()
        later = c[t : min(n, t + hold_frames)]
        if c[t] - low >= rise and later.min() - low >= rise:
            # the refill started just after the last frame at the minimum
            low_at = lo_from + int(np.flatnonzero(window == low)[-1])
            segments.append((seg_start, low_at))
            seg_start = low_at + 1
            # skip the rest of the rise
            while t + 1 < n and c[t + 1] >= c[t]:
                t += 1
        t += 1
    segments.append((seg_start, n - 1))
    segments = [(a, _end_before_unclog(c, a, b, peak)) for a, b in segments]
    out = []
    for a, b in segments:
        # a trial starts once the count has reached its plateau after filling
        window = c[a : min(b + 1, a + plateau_window + 1)]
        top = window.max()
        tol = max(1, int(0.01 * top))
        start = a + int(np.argmax(window >= top - tol))
        if b - start >= 1:
            out.append((start, b))
    return out


def _end_before_unclog(c: np.ndarray, a: int, b: int, peak: float, *, drop_frames: int = 2) -> int:
    """Last frame of a trial that the lab ended by unclogging the hopper.

    To restart after a clog the lab opens the hopper and the pile vanishes within a
    frame or two, which no outflow through the exit does (a draining hopper loses its
    last particles a few at a time). A collapse from a substantial count (at least
    ``max(5, 20 %)`` of the peak) to at most 2 % of the peak within ``drop_frames``
    frames ends the trial just before it, so its final state is the clogged pile.
    """
    substantial = np.flatnonzero(c[a : b + 1] >= max(5.0, 0.2 * peak))
    if substantial.size == 0:
        return b
    k = a + int(substantial[-1])
    if k < b and c[min(b, k + drop_frames)] <= max(1.0, 0.02 * peak):
        return k
    return b


def _tail_speed(
    tracks: pd.DataFrame, f0: int, f1: int, *, hopper, pixel_frame, d: float, near: float = 3.0
) -> float:
    """90th percentile of the speed (px/frame) of the particles near the exit, f0..f1.

    "Near the exit": in the hopper, centre within ``near`` diameters of the exit centre
    (where a still-flowing trial moves fastest); all in-hopper particles if none are.
    NaN when no tracked particle is in the hopper then.
    """
    sel = tracks[(tracks["frame"] >= f0) & (tracks["frame"] <= f1)]
    if "in_hopper" in sel.columns:
        sel = sel[sel["in_hopper"].to_numpy(dtype=bool)]
    speed = np.hypot(sel["vx"].to_numpy(dtype=float), sel["vy"].to_numpy(dtype=float))
    ok = np.isfinite(speed)
    if not ok.any():
        return float("nan")
    hxy = pixel_frame.from_pixels(sel[["x", "y"]].to_numpy(dtype=float))
    dist = np.hypot(hxy[:, 0] - hopper.exit_x, hxy[:, 1] - hopper.exit_y)
    close = ok & (dist < near * d + 0.5 * hopper.exit_width)
    use = close if close.any() else ok
    return float(np.percentile(speed[use], 90))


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
    max_move: float = 0.05,
    count_tolerance: int | None = None,
    contact_tolerance: float = ARCH_CONTACT_TOLERANCE,
) -> TrialResult:
    """Outcome of the trial occupying frames ``start..last`` from its final state.

    The final state is the last ``still_frames`` frames of the segment (at least 3):

    - hopper empty there (median count 0): **drained**, ``end_frame`` the first frame of
      the final empty stretch;
    - particles remain, the count holds (the medians of the two halves of the final
      state differ by at most ``count_tolerance``, and single frames flicker by at most
      ``FLICKER_FRACTION`` of the count, at least 2) and the
      particles near the exit are still (90th percentile speed below ``max_move`` d per
      frame): **clogged**, ``clog_frame`` the frame after the count was last above its final
      level (the last particle had left), the arch searched on the last frame;
    - otherwise **unfinished** when the count still falls over the tail (the video ended
      while flowing), else **ambiguous**.

    Parameters
    ----------
    counts : ndarray
        Raw particles-in-hopper count per frame of the video.
    tracks : pandas.DataFrame
        Linked detections of the video with ``frame, x, y, r, vx, vy, particle,
        in_hopper`` (px; velocities in px per frame).
    d : float
        Mean particle diameter, px.
    hopper, pixel_frame :
        The detected geometry (:class:`clogkit.vision.hopper_fit.HopperFit` parts).
    still_frames : int
        Length of the final state looked at, frames.
    max_move : float
        Largest 90th-percentile speed near the exit of a clog, diameters per frame.
    count_tolerance : int, optional
        Allowed change of the median count between the two halves of the final state
        (default: 2 %
        of the final count, at least 1: detection flicker in dense piles).
    contact_tolerance : float
        Relative contact slack of the arch search on detections.
    """
    raw = np.asarray(counts)[start : last + 1]
    seg = _smooth(raw)
    # dropouts only lower a frame's count: the initial count is the largest of the
    # first frames, or of the count at any later frame (3-frame median) plus the
    # particles tracked out of the hopper before it (particles are conserved within a
    # trial; a pile that hides some beads at the start has fewer, leaving one by one)
    n_initial = 0
    if len(raw):
        left = np.cumsum(exits_per_frame(tracks, start, last))
        n_initial = max(int(raw[:3].max()), int((seg + left).max()))
    base = {
        "start_frame": int(start),
        "last_frame": int(last),
        "n_initial": n_initial,
        "counts": raw.copy(),
    }
    n_tail = min(len(seg), max(3, int(still_frames)))
    tail = seg[-n_tail:]
    level = int(np.median(tail)) if len(tail) else 0
    if level == 0:
        nonzero = np.flatnonzero(seg > 0)
        end = int(nonzero[-1]) + 1 if nonzero.size else 0
        return TrialResult(
            outcome="drained",
            end_frame=start + min(end, len(seg) - 1),
            clog_frame=None,
            n_remaining=0,
            **base,
        )
    stray = max(1, int(0.02 * n_initial))
    if level <= stray:
        arch, _ = _arch_on_frame(tracks, int(last), hopper, pixel_frame, contact_tolerance)
        if not arch:
            # a detection or two left without an arch cannot hold: a particle leaving
            # across the exit line, or a stray detection; the hopper was seen empty at
            # the first frame without any (else when the count fell to this level)
            above = np.flatnonzero(seg > level)
            fell = int(above[-1]) + 1 if above.size else 0
            zero = np.flatnonzero(raw[fell:] == 0)
            end = fell + int(zero[0]) if zero.size else fell
            return TrialResult(
                outcome="drained",
                end_frame=start + min(end, len(seg) - 1),
                clog_frame=None,
                n_remaining=0,
                note=f"{level} detection(s) without an arch left at the end, "
                "taken as leaving or stray",
                **base,
            )
    tol = max(1, int(0.02 * level)) if count_tolerance is None else int(count_tolerance)
    # detection flicker in a dense pile moves single frames by a few particles, but the
    # median count of each half of the final state does not; a trend (particles still
    # leaving) moves the second half's median below the first's
    half = max(1, n_tail // 2)
    trend = float(np.median(raw[-n_tail:][:half]) - np.median(raw[-n_tail:][-half:]))
    flicker = max(2, int(round(FLICKER_FRACTION * level)))
    holds = abs(trend) <= tol and int(tail.max() - tail.min()) <= flicker
    speed = _tail_speed(
        tracks, start + len(seg) - n_tail, last, hopper=hopper, pixel_frame=pixel_frame, d=d
    )
    still = bool(np.isfinite(speed) and speed < max_move * d)
    if holds and still and n_tail >= 3:
        # the clog: the frame after the count was last above the final level (missed
        # detections only lower a count, so a higher one is a particle still to leave)
        away = np.flatnonzero(seg > level)
        clog_at = int(away[-1]) + 1 if away.size else 0
        arch, note = _arch_on_frame(tracks, int(last), hopper, pixel_frame, contact_tolerance)
        return TrialResult(
            outcome="clogged",
            end_frame=start + clog_at,
            clog_frame=start + clog_at,
            n_remaining=level,
            arch=arch,
            arch_frame=int(last),
            note=note,
            **base,
        )
    if trend > tol:
        return TrialResult(
            outcome="unfinished",
            end_frame=int(last),
            clog_frame=None,
            n_remaining=int(seg[-1]),
            note="the video ends while particles are still leaving",
            **base,
        )
    arch, _ = _arch_on_frame(tracks, int(last), hopper, pixel_frame, contact_tolerance)
    why = (
        ("particles near the exit still move" if holds else "the count fluctuates")
        if n_tail >= 3
        else "too short to tell"
    )
    return TrialResult(
        outcome="ambiguous",
        end_frame=int(last),
        clog_frame=None,
        n_remaining=int(seg[-1]),
        arch=arch,
        arch_frame=int(last),
        note=f"particles remain at the end but {why}",
        **base,
    )


def _arch_on_frame(tracks, frame, hopper, pixel_frame, contact_tolerance):
    rows = tracks[(tracks["frame"] == frame)]
    if "in_material" in rows.columns:
        rows = rows[~rows["in_material"].to_numpy(dtype=bool)]
    arch = arch_of(rows, hopper, pixel_frame, contact_tolerance=contact_tolerance)
    note = "" if arch else "clogged, but no arch spanning the exit was found"
    return arch, note


def arch_of(
    detections: pd.DataFrame,
    hopper,
    pixel_frame,
    *,
    contact_tolerance: float = ARCH_CONTACT_TOLERANCE,
) -> tuple[int, ...]:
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
    found = find_arch(
        hxy[idx, 0], hxy[idx, 1], np.asarray(r)[idx], hopper, contact_tolerance=contact_tolerance
    )
    labels = detections.index.to_numpy()[idx[found]]
    return tuple(int(v) for v in labels)


def analyse_trials(
    counts, tracks, *, d, hopper, pixel_frame, still_frames=10, max_move=0.05
) -> list[TrialResult]:
    """Split the video's count series into trials and classify each."""
    results = []
    for start, last in split_trials(counts):
        results.append(
            classify_trial(
                counts,
                tracks,
                start,
                last,
                d=d,
                hopper=hopper,
                pixel_frame=pixel_frame,
                still_frames=still_frames,
                max_move=max_move,
            )
        )
    return results
