"""Render simulated hopper runs as synthetic videos that look like the lab's.

Two materials, matched to the paper's experiments:

``emulsion``
    Grey-scale, back-lit oil droplets in water: bright disks with dark refracting rims on
    a grey background, the hopper walls dark. Oil rises, so raw videos show the flow
    going *up* the image (``flow="up"``, the default for this material).
``hydrogel``
    Colour: translucent green polyacrylamide beads with a darker rim and a specular
    highlight, on a light background, acrylic walls; the beads fall, flow *down*.

Realistic imperfections, each a parameter of :class:`RenderOptions`: sensor noise
(Gaussian, a fraction of the intensity range), optical blur (Gaussian, px), uneven
illumination (a linear gradient plus a cos**4 vignette) and compression (JPEG at a given
quality, applied frame by frame, as MJPG cameras do). They are the parameters of the one
camera model of clogkit's synthetic images, :mod:`clogkit.artificial.camera`
(:attr:`RenderOptions.camera`), which exposes the painted chamber (grey levels / 255 as
radiance); this module paints and places, it has no camera of its own.

The truth written beside a video (``FILE.truth.json``) holds the trial row in pixels
(``d, w, hopper_angle_deg, n_initial, n_remaining, clogged, arch_size, clog_frame``) and
the true per-frame positions and radii of the particles in view.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from clogkit.artificial.camera import FULL_RANGE, Camera, expose
from clogkit.errors import InputError, ParameterError, renamed_keywords
from clogkit.hopper import Hopper, PixelFrame
from clogkit.io.atomic import atomic_write_json, provenance
from clogkit.sim import render_kernels
from clogkit.tables import MATERIALS


@dataclass(frozen=True)
class RenderOptions:
    """How to draw a run.

    Parameters
    ----------
    material : {"emulsion", "hydrogel"}
        The particles drawn (:data:`clogkit.tables.MATERIALS`).
    px_per_d : float
        Pixels per mean particle diameter d = 2⟨R⟩.
    fps : float
        Frame rate written into the video (one frame per trajectory sample).
    shape : (int, int), optional
        Frame ``(height, width)`` in px, as a NumPy image's shape; the view is centred on
        the exit horizontally and holds the exit near its downstream edge. Default: the
        whole chamber plus margins.
    flow : {"up", "down"}, optional
        Direction of flow in the image; default ``"up"`` for emulsion, ``"down"`` for
        hydrogel.
    noise : float
        Sensor (read) noise: standard deviation of additive Gaussian noise, a fraction
        of the full intensity range (3/255: 3 grey levels of an 8-bit frame).
    blur : float
        Gaussian blur of the optics, sigma in px (0: none).
    illumination : float
        Relative amplitude of uneven illumination, 0-1 (0: perfectly flat): a linear
        gradient of ``illumination`` across the frame and a vignette losing
        ``illumination / 2`` at the corners (:meth:`Camera.from_illumination`).
    jpeg_quality : int, optional
        Compress every frame as JPEG at this quality (1-100); None: no compression.
    margin_d : float
        Margin around the chamber and below the exit, in diameters.
    tail_frames : int, optional
        Frames kept after the last particle left the hopper (a clogged run's
        trajectory goes on while the velocities decay to the clog criterion; a video
        needs only a few static frames to show the clog). None keeps every sample.
    seed : int
        Seed of the noise.

    The old names ``style``, ``size`` (``(width, height)``), ``noise_sd`` (grey levels)
    and ``blur_sigma`` are still accepted, with a deprecation warning.
    """

    material: str = "emulsion"
    px_per_d: float = 16.0
    fps: float = 10.0
    shape: tuple[int, int] | None = None
    flow: str | None = None
    noise: float = 3.0 / FULL_RANGE
    blur: float = 0.6
    illumination: float = 0.12
    jpeg_quality: int | None = None
    margin_d: float = 1.5
    tail_frames: int | None = 10
    max_frames: int | None = None
    seed: int = 0

    def __post_init__(self):
        if self.material not in MATERIALS:
            raise ParameterError(
                f"material must be one of {', '.join(MATERIALS)}, got {self.material!r}"
            )
        if not self.px_per_d >= 4:
            raise ParameterError(f"px_per_d must be at least 4, got {self.px_per_d}")
        if not self.fps > 0:
            raise ParameterError(f"fps must be positive, got {self.fps}")
        if self.flow not in (None, "up", "down"):
            raise ParameterError(f"flow must be 'up' or 'down', got {self.flow!r}")
        _ = self.camera  # checks noise, blur, illumination, jpeg_quality
        if self.max_frames is not None and self.max_frames < 2:
            raise ParameterError(f"max_frames must be >= 2, got {self.max_frames}")
        if self.tail_frames is not None and self.tail_frames < 1:
            raise ParameterError(f"tail_frames must be >= 1, got {self.tail_frames}")
        if self.shape is not None and (len(self.shape) != 2 or min(self.shape) < 16):
            raise ParameterError(
                f"shape must be (height, width) with both at least 16 px, got {self.shape}"
            )

    @property
    def camera(self) -> Camera:
        """The camera these options describe (:mod:`clogkit.artificial.camera`, the one
        camera model of clogkit's synthetic images)."""
        return Camera.from_illumination(
            self.illumination, blur=self.blur, noise=self.noise, jpeg_quality=self.jpeg_quality
        )

    @property
    def image_flow(self) -> str:
        """The flow direction in the image."""
        if self.flow is not None:
            return self.flow
        return "up" if self.material == "emulsion" else "down"


RenderOptions.__init__ = renamed_keywords(
    style="material",
    size=("shape", lambda wh: None if wh is None else (wh[1], wh[0])),
    noise_sd=("noise", lambda grey: grey / FULL_RANGE),
    blur_sigma="blur",
)(RenderOptions.__init__)


@dataclass(frozen=True)
class View:
    """A view: where the hopper lands in the image, and the image's shape.

    Attributes
    ----------
    frame : PixelFrame
        Hopper units to image pixels.
    shape : (int, int)
        ``(height, width)`` of the frames, px.

    Unpacks as ``frame, shape = view``.
    """

    frame: PixelFrame
    shape: tuple[int, int]

    def __iter__(self):
        return iter((self.frame, self.shape))


def parse_size(text: str | None) -> tuple[int, int] | None:
    """A frame size written ``WIDTHxHEIGHT`` → its shape: ``"640x480"`` → ``(480, 640)``;
    None stays None."""
    if text is None:
        return None
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ParameterError(f"size must look like 640x480, got {text!r}") from None
    return h, w


def pixel_frame(
    hopper: Hopper, mean_radius: float, options: RenderOptions, *, content_top: float | None = None
) -> View:
    """The :class:`View`: where the hopper lands in the image, and the frame's shape.

    ``content_top`` (hopper units) limits the default view to the height the particles
    reach, so an empty settling box above the pile is not drawn.
    """
    px_per_unit = options.px_per_d / (2.0 * mean_radius)
    margin = options.margin_d * 2.0 * mean_radius
    top = hopper.top_y if content_top is None else min(hopper.top_y, content_top)
    left, right = hopper.x_limits_at(top)
    x_lo, x_hi = float(left) - margin, float(right) + margin
    y_hi = top + margin
    y_lo = hopper.exit_y - 2.0 * margin
    if options.shape is None:
        # Video encoders need even sizes.
        width = 2 * math.ceil((x_hi - x_lo) * px_per_unit / 2)
        height = 2 * math.ceil((y_hi - y_lo) * px_per_unit / 2)
    else:
        height, width = options.shape
    # The exit sits one downstream margin (2·margin) inside the downstream image edge.
    if options.shape is None:
        ox = (hopper.exit_x - x_lo) * px_per_unit
    else:
        ox = width / 2.0  # a cropped view is centred on the exit
    below = 2.0 * margin * px_per_unit
    oy = height - below if options.image_flow == "down" else below
    frame = PixelFrame(origin_px=(ox, oy), px_per_unit=px_per_unit, flow=options.image_flow)
    return View(frame, (height, width))


def _open_mask(hopper: Hopper, frame: PixelFrame, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Whether image points (xs, ys) lie in the open chamber (or below the exit line)."""
    pts = frame.from_pixels(np.column_stack([xs.ravel(), ys.ravel()]))
    inside = hopper.contains(pts) | (pts[:, 1] <= hopper.exit_y)
    # Above the funnel top, the chamber continues as the box, if any, else stays open.
    above = pts[:, 1] >= hopper.exit_y + hopper.funnel_height
    inside |= above
    if hopper.box_height > 0:
        left, right = hopper.x_limits_at(hopper.exit_y + hopper.funnel_height)
        inside &= ~above | ((pts[:, 0] > left) & (pts[:, 0] < right))
    return inside


def _background(
    hopper: Hopper,
    frame: PixelFrame,
    shape: tuple[int, int],
    options: RenderOptions,
    *,
    subsamples: int = 4,
) -> np.ndarray:
    """The empty chamber, each pixel the area-weighted mix of wall and open chamber.

    Pixel (row i, column j) covers [j - 1/2, j + 1/2] x [i - 1/2, i + 1/2] (centres on
    integers, as the particles are drawn); it is sampled on a ``subsamples`` x
    ``subsamples`` grid so wall edges and exit corners are anti-aliased and sit where the
    geometry says, not on the nearest pixel centre.
    """
    height, width = shape
    offsets = (np.arange(subsamples) + 0.5) / subsamples - 0.5
    cover = np.zeros((height, width), dtype=np.float32)
    jj, ii = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    for dy in offsets:
        for dx in offsets:
            cover += _open_mask(hopper, frame, jj + dx, ii + dy).reshape(height, width)
    cover /= subsamples * subsamples
    if options.material == "emulsion":
        return (45.0 + (128.0 - 45.0) * cover).astype(np.float32)
    open_colour = np.array([228.0, 230.0, 222.0], dtype=np.float32)
    wall_colour = np.array([150.0, 162.0, 175.0], dtype=np.float32)
    return (wall_colour + (open_colour - wall_colour) * cover[..., None]).astype(np.float32)


def frame_times(
    trajectory: pd.DataFrame,
    hopper: Hopper,
    *,
    tail_frames: int | None = 10,
    max_frames: int | None = None,
    clogged: bool | None = None,
) -> np.ndarray:
    """The trajectory times to draw as video frames.

    The flowing part (until the hopper's particle count last changes) is drawn at evenly
    spaced samples, at most ``max_frames - tail_frames`` of them when ``max_frames`` is
    given; then ``tail_frames`` more frames at the same spacing show the final state (a
    clogged pile at rest, held at the last sample if the run stopped at the clog; or an
    empty hopper after draining: times past the end of a drained trajectory draw an empty
    chamber). ``tail_frames=None`` keeps every sample as it is. ``clogged`` is the run's
    outcome (a drained run's last sample still shows its last droplet); None infers it
    from whether particles are in the hopper at the last sample.
    """
    times = np.unique(trajectory["t"].to_numpy())
    if tail_frames is None or len(times) == 0:
        if max_frames is not None and len(times) > max_frames:
            pick = np.unique(np.rint(np.linspace(0, len(times) - 1, max_frames)).astype(int))
            return times[pick]
        return times
    inside = hopper.contains(trajectory[["x", "y"]].to_numpy())
    counts = pd.Series(inside).groupby(trajectory["t"].to_numpy()).sum().to_numpy()
    changes = np.flatnonzero(np.diff(counts) != 0)
    last_change = int(changes[-1]) + 1 if len(changes) else 0
    n_active = last_change + 1
    if max_frames is not None:
        n_active = min(n_active, max(2, max_frames - tail_frames))
    picks = np.unique(np.rint(np.linspace(0, last_change, n_active)).astype(int))
    active = times[picks]
    sample_dt = float(np.median(np.diff(times))) if len(times) > 1 else 1.0
    spacing = sample_dt * (last_change / max(1, len(picks) - 1)) if len(picks) > 1 else sample_dt
    tail = times[last_change] + spacing * np.arange(1, tail_frames + 1)
    hold_final = counts[-1] > 0 if clogged is None else clogged
    if hold_final:
        # Particles remain (a clog): a run stopped at the clog keeps showing that pile at
        # rest, as a camera would, rather than an empty chamber.
        tail = np.minimum(tail, times[-1])
    # Snap tail times that fall inside the trajectory onto real samples.
    inside_run = tail <= times[-1]
    snapped = times[np.clip(np.searchsorted(times, tail[inside_run]), 0, len(times) - 1)]
    return np.concatenate([active, snapped, tail[~inside_run]])


def view_for(
    trajectory: pd.DataFrame, hopper: Hopper, options: RenderOptions, *, mean_radius: float = 1.0
) -> View:
    """The :class:`View` used to draw ``trajectory`` (up to the pile top)."""
    first = trajectory[trajectory["t"] == trajectory["t"].min()]
    content_top = float((first["y"] + first["r"]).max()) if len(first) else None
    return pixel_frame(hopper, mean_radius, options, content_top=content_top)


def render_frames(
    trajectory: pd.DataFrame,
    hopper: Hopper,
    options: RenderOptions,
    *,
    mean_radius: float = 1.0,
    view: View | None = None,
    times: np.ndarray | None = None,
) -> Iterator[tuple[np.ndarray, pd.DataFrame]]:
    """Yield ``(frame, truth)`` for every time sample of a trajectory.

    Parameters
    ----------
    trajectory : DataFrame
        ``trajectory`` contract (t, particle, x, y, vx, vy, r; simulation units).
    hopper : Hopper
        The run's hopper (simulation units).
    options : RenderOptions
    mean_radius : float
        ⟨R⟩ of the run, which ``px_per_d`` refers to.
    view : View, optional
        A fixed view (e.g. from :func:`view_for` on another run, for several trials
        in one video); default: :func:`view_for` this trajectory. The old form, a tuple
        ``(PixelFrame, (width, height))``, still works, with a deprecation warning.
    times : array, optional
        Times to draw (default: every sample); a time with no rows draws an empty chamber
        (see :func:`frame_times`).

    Yields
    ------
    frame : ndarray
        uint8, (H, W) for emulsion, (H, W, 3) RGB for hydrogel.
    truth : DataFrame
        ``frame, particle, x, y, r`` in pixels (image coordinates) of the particles whose
        disk is at least partly in view, plus ``wall`` (reaching more than 0.5 px into a
        wall, :meth:`Hopper.cut_by_wall`) and ``in_view`` (fully inside the frame and not
        cut by a wall).
    """
    if view is None:
        view = view_for(trajectory, hopper, options, mean_radius=mean_radius)
    elif not isinstance(view, View):
        warnings.warn(
            "view=(frame, (width, height)) is the old name of view=View(frame, (height, width))"
            " (deprecated): use View",
            DeprecationWarning,
            stacklevel=2,
        )
        frame_map, (width, height) = view
        view = View(frame_map, (height, width))
    frame_map, shape = view
    height, width = shape
    background = _background(hopper, frame_map, shape, options)
    camera = options.camera
    rng = np.random.default_rng(options.seed)
    scale = frame_map.px_per_unit
    groups = {t: rows for t, rows in trajectory.groupby("t", sort=True)}
    if times is None:
        times = np.array(sorted(groups))
    nothing = trajectory.iloc[:0]
    for index, t in enumerate(times):
        snap = groups.get(t, nothing)
        px = frame_map.to_pixels(snap[["x", "y"]].to_numpy())
        radius = snap["r"].to_numpy() * scale
        visible = (
            (px[:, 0] + radius > 0)
            & (px[:, 0] - radius < width)
            & (px[:, 1] + radius > 0)
            & (px[:, 1] - radius < height)
        )
        xs = np.ascontiguousarray(px[visible, 0])
        ys = np.ascontiguousarray(px[visible, 1])
        rs = np.ascontiguousarray(radius[visible])
        canvas = background.copy()
        if options.material == "emulsion":
            render_kernels.paint_emulsion(canvas, xs, ys, rs, 215.0, 40.0, 0.2, 1.0)
        else:
            render_kernels.paint_hydrogel(
                canvas,
                xs,
                ys,
                rs,
                np.array([70.0, 175.0, 80.0]),
                np.array([25.0, 100.0, 40.0]),
                0.6,
                40.0,
                1.0,
            )
        image = expose(canvas / np.float32(FULL_RANGE), camera, rng)
        inside_frame = (xs - rs >= 0) & (xs + rs <= width) & (ys - rs >= 0) & (ys + rs <= height)
        # soft particles squeezed into a wall are drawn partly under its material: not
        # fully in view (the rule of clogkit.artificial's truth, 0.5 px allowance)
        cut = hopper.cut_by_wall(snap[["x", "y"]].to_numpy()[visible], rs / scale, 0.5 / scale)
        in_view = inside_frame & ~cut
        truth = pd.DataFrame(
            {
                "frame": index,
                "particle": snap["particle"].to_numpy()[visible],
                "x": xs,
                "y": ys,
                "r": rs,
                "wall": cut,
                "in_view": in_view,
            }
        )
        yield image, truth


def clog_frame(
    truth_frames: list[pd.DataFrame], hopper: Hopper, frame_map: PixelFrame
) -> int | None:
    """First frame after which the number of particles in the hopper never changes.

    ``hopper`` is in the run's units; ``frame_map`` maps them to the frames' pixels.
    """
    counts = []
    for truth in truth_frames:
        pts = frame_map.from_pixels(truth[["x", "y"]].to_numpy())
        counts.append(int(hopper.contains(pts).sum()) if len(truth) else 0)
    if not counts:
        return None
    last = len(counts) - 1
    while last > 0 and counts[last - 1] == counts[-1]:
        last -= 1
    return last


def render_run(
    run, out_file: str | os.PathLike, options: RenderOptions, *, codec: str | None = None
) -> dict:
    """Render a simulated run to a video plus ``<out_file>.truth.json``; return the truth.

    Parameters
    ----------
    run : SimResult or path
        A result of :func:`clogkit.sim.run.run_simulation` with a trajectory (a run of
        ``SimParams(trajectory_every=...)``), or a run folder written from one.
    out_file : path
        Video file (``.avi``: lossless FFV1 unless ``codec="MJPG"``; ``.mp4``; ``.tif``).
    options : RenderOptions
    codec : str, optional
        Passed to :func:`clogkit.io.video.write_video`.

    Returns
    -------
    dict
        The truth: ``{"trial": {...}, "frames": [...], "render": {...}, "provenance"}``.
    """
    from clogkit.io.video import write_tiff_stack, write_video
    from clogkit.sim.run import SimResult, load_run

    if not isinstance(run, SimResult):
        run = load_run(run)
    if run.trajectory is None or len(run.trajectory) == 0:
        raise InputError(
            getattr(run, "source", "run"),
            "the run was simulated without a trajectory (SimParams.trajectory_every=None):"
            " give trajectory_every to render it",
        )
    mean_radius = float(run.params.radius_mean)
    trajectory = run.trajectory
    times = frame_times(
        trajectory, run.hopper, tail_frames=options.tail_frames, max_frames=options.max_frames
    )
    view = view_for(trajectory, run.hopper, options, mean_radius=mean_radius)
    frame_map, shape = view
    truths: list[pd.DataFrame] = []

    def frames():
        for image, truth in render_frames(
            trajectory,
            run.hopper,
            options,
            mean_radius=mean_radius,
            view=view,
            times=times,
        ):
            truths.append(truth)
            yield image

    out_file = Path(out_file)
    if out_file.suffix.lower() in (".tif", ".tiff"):
        write_tiff_stack(out_file, frames())
    else:
        write_video(out_file, frames(), fps=options.fps, codec=codec)

    scale = frame_map.px_per_unit
    row = run.trial_row
    settled = clog_frame(truths, run.hopper, frame_map)
    d_px = float(row["d"]) * scale
    first = truths[0]
    last = truths[-1]
    hopper_pts = [frame_map.from_pixels(t[["x", "y"]].to_numpy()) for t in (first, last)]
    n_initial = int(run.hopper.contains(hopper_pts[0]).sum()) if len(first) else 0
    n_remaining = int(run.hopper.contains(hopper_pts[1]).sum()) if len(last) else 0
    trial = {
        "trial": row["trial"],
        # the video's file name: the truth file sits beside it, wherever the pair is copied
        "source": Path(out_file).name,
        "kind": "simulation",
        "material": options.material,
        "outcome": row["outcome"],
        "clogged": row["clogged"],
        "arch_size": row["arch_size"],
        "n_initial": n_initial,
        "n_remaining": n_remaining,
        "n_initial_sim": int(row["n_initial"]),
        "d": d_px,
        "d_std": float(row["d_std"]) * scale,
        "w": float(row["w"]) * scale,
        "w_over_d": float(row["w"]) / float(row["d"]),
        "hopper_angle_deg": float(row["hopper_angle_deg"]),
        "length_unit": "px",
        "clog_frame": settled if row["clogged"] else None,
        "end_frame": settled,
        "n_frames": len(truths),
        "fps": options.fps,
        "flow": options.image_flow,
        "exit_px": list(frame_map.origin_px),
        "px_per_R": scale,
        "arch_particles": [int(p) for p in run.final.loc[run.final["in_arch"], "particle"]]
        if "in_arch" in run.final
        else [],
    }
    frames_out = [
        {
            "frame": int(t["frame"].iloc[0]) if len(t) else k,
            "particle": t["particle"].astype(int).tolist(),
            "x": np.round(t["x"].to_numpy(), 3).tolist(),
            "y": np.round(t["y"].to_numpy(), 3).tolist(),
            "r": np.round(t["r"].to_numpy(), 3).tolist(),
            "wall": t["wall"].tolist(),
            "in_view": t["in_view"].tolist(),
        }
        for k, t in enumerate(truths)
    ]
    render = {**asdict(options), "flow": options.image_flow, "shape": list(shape)}
    truth = {
        "trial": trial,
        "render": render,
        "frames": frames_out,
        "provenance": provenance({"render": render, "sim": run.params.to_dict()}),
    }
    atomic_write_json(truth_path(out_file), truth)
    return truth


def truth_path(video: str | os.PathLike) -> Path:
    """``FILE.truth.json`` beside a rendered video."""
    video = Path(video)
    return video.with_name(video.name + ".truth.json")


def truth_detections(truth: dict) -> pd.DataFrame:
    """The true per-frame particles of a truth record as a detections-like table."""
    columns = ["frame", "particle", "x", "y", "r", "wall", "in_view"]
    rows = []
    for f in truth["frames"]:
        table = pd.DataFrame({k: f[k] for k in ("particle", "x", "y", "r", "in_view")})
        # truth files written before the wall flag: no particle counted as cut
        table["wall"] = f.get("wall") or [False] * len(table)
        rows.append(table.assign(frame=f["frame"]))
    if not rows:
        return pd.DataFrame(columns=columns)
    return pd.concat(rows, ignore_index=True)[columns]


__all__ = [
    "FULL_RANGE",
    "RenderOptions",
    "View",
    "frame_times",
    "parse_size",
    "pixel_frame",
    "render_frames",
    "render_run",
    "truth_detections",
    "truth_path",
]
