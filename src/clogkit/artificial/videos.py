"""Synthetic trial videos: piles that drain or clog on a scripted arch, with their truth.

The motion is kinematic (:mod:`clogkit.artificial.packing`'s overlap projection under
gravity steps), not the simulator's bubble model. :func:`synthetic_video` runs in phases,
one small function each: the hopper (:func:`_video_hopper`), a fresh pile per trial
(:func:`_fill_trial`), the arch of a clogged trial (:func:`_script_arch`), then frame by
frame the truth of the particles in view (:func:`_snapshot`), its painting, one step of
the motion (:func:`_advance`) and, for a drained trial that stalls, a shake near the exit
(:func:`_unjam`); between trials the last frame is held (:func:`_hold`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial

import numpy as np
import pandas as pd

from clogkit.artificial.frames import draw_frame
from clogkit.artificial.geometry import (
    _apex,
    _check_material,
    arch_positions,
    default_flow,
    default_polydispersity,
    make_hopper,
)
from clogkit.artificial.packing import (
    _fixed_project,
    _pairs_project,
    _walls_project,
    pack_disks,
)
from clogkit.errors import ParameterError, renamed_keywords
from clogkit.hopper import Hopper, PixelFrame


@dataclass(frozen=True)
class SyntheticVideo:
    """A synthetic video of one or more trials and its truth.

    Attributes
    ----------
    frames : ndarray, uint8
        (T, H, W) or (T, H, W, 3).
    truth : pandas.DataFrame
        ``frame, particle, trial, x, y, r, in_hopper`` for every particle centre in view.
    trials : pandas.DataFrame
        One row per trial: ``trial, start_frame, end_frame, outcome`` (drained|clogged),
        ``clog_frame`` (last exit crossing of a clogged trial, else -1), ``drain_frame``
        (frame the hopper emptied, else -1), ``n_initial, n_remaining, arch_size,
        arch`` (particle ids of the arch, left to right, as a tuple).
    hopper, pixel_frame, material, fps : as for :class:`SyntheticFrame`; fps is nominal.
    """

    frames: np.ndarray
    truth: pd.DataFrame
    trials: pd.DataFrame
    hopper: Hopper
    pixel_frame: PixelFrame
    material: str
    fps: float = 10.0
    params: dict = field(default_factory=dict)


@dataclass
class _Trial:
    """The disks of one trial; the motion changes the arrays in place.

    ``x, y, r`` hopper frame (px); ``ids`` particle ids; ``mobile`` False for the scripted
    arch's disks; ``active`` False once a disk has left the view downstream; ``arch_idx``
    (indices), ``arch_final`` (their final centres, hopper frame) and ``arch_ids`` (their
    ids, left to right) of a clogged trial.
    """

    x: np.ndarray
    y: np.ndarray
    r: np.ndarray
    ids: np.ndarray
    mobile: np.ndarray
    active: np.ndarray
    arch_idx: np.ndarray | None = None
    arch_final: np.ndarray | None = None
    arch_ids: tuple[int, ...] = ()


@dataclass(frozen=True)
class _Scene:
    """What the camera sees: the hopper, its placement, the frame's shape, the line
    (hopper-frame y) below which a disk has left the view, and ``paint(x, y, r, seed)``
    (image px) → uint8 frame."""

    hopper: Hopper
    frame: PixelFrame
    shape: tuple[int, int]
    gone_y: float
    paint: Callable[..., np.ndarray]


@dataclass(frozen=True)
class _Motion:
    """The kinematic model's steps: ``step`` free fall per frame (px), ``r0`` and
    ``diameter`` the mean size (px), the arch's ``closing_frames`` and the funnel's
    ``apex`` (hopper frame) it converges toward."""

    step: float
    r0: float
    diameter: float
    closing_frames: int
    apex: np.ndarray


def _video_hopper(shape, outcomes, arch_sizes, *, diameter, exit_width, wall_angle_deg, flow):
    """The hopper and its placement, the exit width and one arch size per clogged trial
    (defaults resolved, checked)."""
    for o in outcomes:
        if o not in ("drained", "clogged"):
            raise ParameterError(f"outcome must be drained or clogged, got {o!r}")
    if exit_width is None:
        exit_width = (2.2 if all(o == "drained" for o in outcomes) else 1.3) * diameter
    hopper, frame = make_hopper(
        shape, exit_width=exit_width, wall_angle_deg=wall_angle_deg, flow=flow
    )
    n_clogged = sum(o == "clogged" for o in outcomes)
    if arch_sizes is None:
        arch_sizes = tuple(1 if exit_width / diameter < 1.1 else 2 for _ in range(n_clogged))
    if len(arch_sizes) != n_clogged:
        raise ParameterError("give one arch size per clogged trial")
    return hopper, frame, exit_width, arch_sizes


def _gone_y(frame: PixelFrame, shape, diameter: float) -> float:
    """Hopper-frame y of the image's downstream limit, one diameter beyond it: particles
    below it are gone."""
    corners = frame.from_pixels(np.array([[0, 0], [0, shape[0] - 1]], dtype=float))
    return corners[:, 1].min() - diameter


def _fill_trial(hopper, n, r0, polydispersity, rng, first_id) -> _Trial:
    """A fresh settled pile of ``n`` disks, ids from ``first_id``."""
    sub = rng.integers(0, 2**31)
    pile = pack_disks(hopper, n, mean_radius=r0, polydispersity=polydispersity, seed=sub)
    return _Trial(
        x=pile["x"].to_numpy().copy(),
        y=pile["y"].to_numpy().copy(),
        r=pile["r"].to_numpy().copy(),
        ids=np.arange(first_id, first_id + n),
        mobile=np.ones(n, dtype=bool),
        active=np.ones(n, dtype=bool),
    )


def _script_arch(trial: _Trial, hopper: Hopper, k: int, exit_width, apex, rng) -> None:
    """Make ``k`` disks from the middle of the pile the arch: fixed, started at 3× their
    final distance from the apex, the pile around them made room (in place)."""
    x, y, r, mobile = trial.x, trial.y, trial.r, trial.mobile
    mid = np.argsort(np.abs(y - np.median(y)) + 0.3 * np.abs(x - hopper.exit_x))[: 4 * k]
    chosen = np.sort(rng.choice(mid, size=k, replace=False))
    if k == 1:
        r[chosen] = max(r[chosen][0], 0.625 * exit_width)
    trial.arch_final = arch_positions(hopper, r[chosen])  # left to right, as chosen
    mobile[chosen] = False
    trial.arch_idx = chosen
    trial.arch_ids = tuple(int(trial.ids[c]) for c in chosen)
    # start far up: scale about the apex
    start = apex + 3.0 * (trial.arch_final - apex)
    x[chosen], y[chosen] = start[:, 0], start[:, 1]
    # make room for them in the pile
    for _ in range(15):
        _pairs_project(x, y, r, mobile)
        _walls_project(x, y, r, mobile, hopper, closed_exit=True)


def _snapshot(trial: _Trial, scene: _Scene, frame_index: int, trial_no: int):
    """The truth of the particle centres in view (image px) and the hopper's count."""
    active = trial.active
    hxy = np.column_stack([trial.x[active], trial.y[active]])
    in_h = scene.hopper.contains(hxy)
    pix = scene.frame.to_pixels(hxy)
    height, width = scene.shape
    vis = (
        (pix[:, 0] >= 0) & (pix[:, 0] <= width - 1) & (pix[:, 1] >= 0) & (pix[:, 1] <= height - 1)
    )
    truth = pd.DataFrame(
        {
            "frame": frame_index,
            "particle": trial.ids[active][vis],
            "trial": trial_no,
            "x": pix[vis, 0],
            "y": pix[vis, 1],
            "r": trial.r[active][vis],
            "in_hopper": in_h[vis],
        }
    )
    return truth, int(in_h.sum())


def _advance(trial: _Trial, hopper: Hopper, t: int, motion: _Motion, rng) -> bool:
    """One frame of motion (in place): the arch closes in, the free disks fall in three
    substeps with a little jitter and overlaps projected out. Returns whether a disk
    crossed the exit line."""
    x, y, r, mobile, active = trial.x, trial.y, trial.r, trial.mobile, trial.active
    was_in = y > hopper.exit_y
    if trial.arch_final is not None:
        s = max(1.0, 3.0 - 2.0 * t / motion.closing_frames)
        pos = motion.apex + s * (trial.arch_final - motion.apex)
        x[trial.arch_idx], y[trial.arch_idx] = pos[:, 0], pos[:, 1]
    substeps = 3
    for _ in range(substeps):
        moving = mobile & active
        y[moving] -= motion.step / substeps
        jit = 0.02 * motion.r0
        x[moving] += rng.normal(0.0, jit, moving.sum())
        for _ in range(5):
            _pairs_project(x, y, r, mobile & active)
            _walls_project(x, y, r, moving, hopper, closed_exit=False)
            _fixed_project(x, y, r, mobile)
    return bool((active & was_in & (y <= hopper.exit_y)).any())


def _unjam(trial: _Trial, hopper: Hopper, motion: _Motion, rng) -> None:
    """Shake the free disks near the exit (in place): a drained trial must not jam."""
    x, y = trial.x, trial.y
    near = (
        trial.active
        & trial.mobile
        & (np.hypot(x - hopper.exit_x, y - hopper.exit_y) < 3 * motion.diameter)
    )
    x[near] += rng.normal(0.0, 0.3 * motion.r0, near.sum())
    y[near] += rng.normal(0.0, 0.3 * motion.r0, near.sum())
    _walls_project(x, y, trial.r, near, hopper, closed_exit=False)


def _run_trial(
    trial: _Trial,
    outcome: str,
    trial_no: int,
    start_frame: int,
    scene: _Scene,
    motion: _Motion,
    rng,
    *,
    settle_frames: int,
    max_frames: int,
):
    """Frames of one trial until it has drained or its clog has held ``settle_frames``.

    Returns the per-frame truths, the frames and the trial's row.
    """
    truths, images = [], []
    frame_index = start_frame
    n_initial = None
    last_cross = -1
    drain_frame = -1
    t = 0
    still = 0
    while True:
        truth, count = _snapshot(trial, scene, frame_index, trial_no)
        if n_initial is None:
            n_initial = count
        truths.append(truth)
        images.append(
            scene.paint(
                truth["x"].to_numpy(),
                truth["y"].to_numpy(),
                truth["r"].to_numpy(),
                seed=int(rng.integers(0, 2**31)),
            )
        )
        frame_index += 1
        t += 1
        if outcome == "drained" and count == 0 and drain_frame < 0:
            drain_frame = frame_index - 1
        if outcome == "drained" and drain_frame >= 0:
            still += 1
            if still > settle_frames:
                break
        if outcome == "clogged" and t > motion.closing_frames:
            # finished once nobody has left for settle_frames after the arch closed
            since = frame_index - 1 - max(last_cross, start_frame + motion.closing_frames)
            if since > settle_frames:
                break
        if t > max_frames:
            raise ParameterError("synthetic trial did not finish within max_frames")
        if _advance(trial, scene.hopper, t, motion, rng):
            last_cross = frame_index  # the frame about to be drawn shows it crossed
        elif outcome == "drained" and count > 0 and frame_index - last_cross > 4:
            _unjam(trial, scene.hopper, motion, rng)
        trial.active &= trial.y > scene.gone_y
    # settle bookkeeping: particles in the hopper at the end
    hxy = np.column_stack([trial.x[trial.active], trial.y[trial.active]])
    n_remaining = int(scene.hopper.contains(hxy).sum())
    row = {
        "trial": trial_no,
        "start_frame": start_frame,
        "end_frame": frame_index - 1,
        "outcome": outcome,
        "clog_frame": last_cross if outcome == "clogged" else -1,
        "drain_frame": drain_frame,
        "n_initial": n_initial,
        "n_remaining": 0 if outcome == "drained" else n_remaining,
        "arch_size": len(trial.arch_ids),
        "arch": trial.arch_ids,
    }
    return truths, images, row


def _hold(truths: list, images: list, frames: int) -> None:
    """Append ``frames`` copies of the last frame and its truth (the hopper as it is)."""
    for _ in range(frames):
        images.append(images[-1].copy())
        last = truths[-1].copy()
        last["frame"] = len(images) - 1
        truths.append(last)


@renamed_keywords(look="material")
def synthetic_video(
    shape: tuple[int, int] = (320, 320),
    *,
    material: str = "hydrogel",
    outcomes: tuple[str, ...] = ("drained",),
    arch_sizes: tuple[int, ...] | None = None,
    diameter: float = 20.0,
    polydispersity: float | None = None,
    n: int = 120,
    exit_width: float | None = None,
    wall_angle_deg: float = 34.0,
    flow: str | None = None,
    speed: float = 0.25,
    closing_frames: int = 30,
    settle_frames: int = 25,
    max_frames: int = 400,
    gap_frames: int = 3,
    noise: float = 0.02,
    blur: float = 1.0,
    illumination: float = 0.1,
    fps: float = 10.0,
    seed: int | None = 0,
) -> SyntheticVideo:
    """A synthetic video of consecutive trials that drain or clog, with their truth.

    Motion is kinematic: each frame every free particle steps ``speed`` × diameter toward
    the exit and overlaps with neighbours and walls are projected out (a few sweeps, with
    a little jitter so frictionless chains do not jam by accident). A *drained* trial runs
    until the hopper is empty and ``settle_frames`` more. A *clogged* trial scripts its
    arch: ``k`` disks that converge onto the arch position spanning the exit (scaled
    toward the funnel's apex from ``3×`` its final distance over ``closing_frames``); the
    others flow through the gaps until the arch closes, then pile on it; the video then
    shows ``settle_frames`` of the still clog. Between trials the hopper is refilled
    (a cut to a fresh pile), after ``gap_frames`` of the empty or clogged hopper.

    Parameters
    ----------
    shape : (H, W)
    material : {"emulsion", "hydrogel"}
    outcomes : tuple of {"drained", "clogged"}
        One entry per trial, in order.
    arch_sizes : tuple of int, optional
        Arch size of each clogged trial (default 1 for w/d < 1.1, else 2).
    diameter, polydispersity, n :
        Mean particle diameter (px), relative spread, particles per trial.
    exit_width : float, optional
        Exit width, px (default: 2.2 d for drained-only videos, else 1.3 d); with a one-disk
        arch the arch disk is made 1.25 × the exit width.
    speed : float
        Free-fall step per frame, in diameters.
    fps : float
        Nominal frame rate recorded with the video.

    Returns
    -------
    SyntheticVideo
    """
    _check_material(material)
    flow = default_flow(material) if flow is None else flow
    if polydispersity is None:
        polydispersity = default_polydispersity(material)
    hopper, frame, exit_width, arch_sizes = _video_hopper(
        shape,
        outcomes,
        arch_sizes,
        diameter=diameter,
        exit_width=exit_width,
        wall_angle_deg=wall_angle_deg,
        flow=flow,
    )
    rng = np.random.default_rng(seed)
    r0 = diameter / 2
    paint = partial(
        draw_frame,
        shape=shape,
        material=material,
        hopper=hopper,
        pixel_frame=frame,
        noise=noise,
        blur=blur,
        illumination=illumination,
    )
    scene = _Scene(hopper, frame, shape, _gone_y(frame, shape, diameter), paint)
    motion = _Motion(speed * diameter, r0, diameter, closing_frames, _apex(hopper))
    arches = iter(arch_sizes)
    truths: list[pd.DataFrame] = []
    images: list[np.ndarray] = []
    trial_rows = []
    for trial_no, outcome in enumerate(outcomes):
        trial = _fill_trial(hopper, n, r0, polydispersity, rng, first_id=trial_no * n)
        if outcome == "clogged":
            _script_arch(trial, hopper, int(next(arches)), exit_width, motion.apex, rng)
        t_truths, t_images, row = _run_trial(
            trial,
            outcome,
            trial_no,
            len(images),
            scene,
            motion,
            rng,
            settle_frames=settle_frames,
            max_frames=max_frames,
        )
        truths += t_truths
        images += t_images
        trial_rows.append(row)
        if trial_no < len(outcomes) - 1:
            _hold(truths, images, gap_frames)  # before the next refill
    return SyntheticVideo(
        frames=np.stack(images),
        truth=pd.concat(truths, ignore_index=True),
        trials=pd.DataFrame(trial_rows),
        hopper=hopper,
        pixel_frame=frame,
        material=material,
        fps=fps,
        params={"diameter": diameter, "n": n, "exit_width": exit_width, "seed": seed},
    )
