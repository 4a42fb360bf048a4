"""Drawing: detected particles, walls, exit and arch on a frame; particles-left plots."""

from __future__ import annotations

import numpy as np
import pandas as pd


def _rgb(image: np.ndarray) -> np.ndarray:
    img = np.asarray(image)
    if img.dtype != np.uint8:
        img = np.clip(img.astype(float) * (255.0 if img.max() <= 1.5 else 1.0), 0, 255)
        img = img.astype(np.uint8)
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    return np.ascontiguousarray(img[..., :3]).copy()


def draw_overlay(
    image: np.ndarray,
    detections: pd.DataFrame | None = None,
    *,
    fit=None,
    arch: tuple | list | None = None,
) -> np.ndarray:
    """An RGB copy of ``image`` with the analysis drawn on it.

    Parameters
    ----------
    image : ndarray
        Grey or RGB frame.
    detections : pandas.DataFrame, optional
        ``x, y, r`` (and optional ``edge``/``wall`` flags: drawn in orange).
    fit : clogkit.vision.hopper_fit.HopperFit, optional
        Walls (cyan lines), exit (magenta, with its corners).
    arch : sequence of row labels of ``detections``, optional
        Arch particles (red, filled outline, joined left to right).

    Returns
    -------
    ndarray (H, W, 3) uint8
    """
    import cv2

    img = _rgb(image)
    shift = 4
    scale = 1 << shift

    def pt(x, y):
        return int(round(x * scale)), int(round(y * scale))

    if detections is not None and len(detections):
        flagged = np.zeros(len(detections), dtype=bool)
        for col in ("edge", "wall"):
            if col in detections.columns:
                flagged |= detections[col].to_numpy(dtype=bool)
        for (x, y, r), bad in zip(detections[["x", "y", "r"]].to_numpy(), flagged):
            colour = (255, 160, 0) if bad else (0, 200, 0)
            cv2.circle(img, pt(x, y), int(round(r * scale)), colour, 1, cv2.LINE_AA, shift)
    if fit is not None:
        for wall, corner in ((fit.left_wall, fit.left_corner), (fit.right_wall, fit.right_corner)):
            far = np.array(corner) + 4000 * np.sign(
                np.dot([wall.ux, wall.uy], np.array([wall.x0, wall.y0]) - np.array(corner)) or 1
            ) * np.array([wall.ux, wall.uy])
            cv2.line(img, pt(*corner), pt(*far), (0, 220, 255), 1, cv2.LINE_AA, shift)
        cv2.line(
            img, pt(*fit.left_corner), pt(*fit.right_corner), (255, 0, 255), 1, cv2.LINE_AA, shift
        )
        for c in (fit.left_corner, fit.right_corner):
            cv2.circle(img, pt(*c), 3 * scale, (255, 0, 255), -1, cv2.LINE_AA, shift)
    if arch and detections is not None:
        rows = detections.loc[list(arch)]
        pts = rows[["x", "y"]].to_numpy()
        for (x, y), r in zip(pts, rows["r"].to_numpy()):
            cv2.circle(img, pt(x, y), int(round(r * scale)), (255, 0, 0), 2, cv2.LINE_AA, shift)
        for a, b in zip(pts[:-1], pts[1:]):  # noqa: RUF007 - py3.10 support
            cv2.line(img, pt(*a), pt(*b), (255, 0, 0), 2, cv2.LINE_AA, shift)
    return img


def plot_particles_left(
    counts: np.ndarray,
    *,
    fps: float | None = None,
    start: int = 0,
    events: dict | None = None,
    ax=None,
    label: str | None = None,
):
    """Particles left in the hopper versus time (s if ``fps`` else frames).

    Parameters
    ----------
    counts : ndarray
        Count per frame of the trial, from its first frame.
    fps : float, optional
    start : int
        Video frame of ``counts[0]`` (used for the frame axis).
    events : dict, optional
        ``{"clog": frame, "drain": frame}`` video frames to mark.
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib.axes.Axes
    """
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(5, 3.2))
    frames = np.arange(len(counts))
    t = frames / fps if fps else frames + start
    ax.step(t, counts, where="post", label=label)
    for name, f in (events or {}).items():
        if f is None:
            continue
        tf = (f - start) / fps if fps else f
        ax.axvline(tf, ls="--", lw=0.8, color="k")
        ax.annotate(name, (tf, ax.get_ylim()[1]), ha="left", va="top", fontsize=8)
    ax.set_xlabel("time since trial start (s)" if fps else "frame")
    ax.set_ylabel("particles left in hopper")
    return ax
