"""From a hopper video (or still image) to trial rows: the per-file pipeline and batch.

Pipeline of :func:`analyze_frames`:

1. particles are only in the chamber: a first geometry (the ``--hopper`` file's, or
   :func:`~clogkit.vision.hopper_fit.fit_hopper` on the plain median of the frames)
   gives the chamber region (:func:`~clogkit.vision.hopper_fit.chamber_mask`, with the
   box walls of :func:`~clogkit.vision.hopper_fit.fit_box_walls`, and any ``--mask``);
   outside it the frames are set to the walls' level. A
   :class:`~clogkit.vision.detect.Detector` is calibrated there on the first frame
   (the second try is the middle frame) and detects every frame; detections centred
   outside the region are dropped;
2. a background with every frame's detected particles masked out
   (:func:`~clogkit.vision.hopper_fit.masked_static_image`) gives the hopper
   (:func:`~clogkit.vision.hopper_fit.fit_hopper`), refitted on the frames whose exit
   corners are free of particles (:func:`~clogkit.vision.hopper_fit.exit_clear_frames`);
   its chamber region replaces the first (where it takes in more than 1 % more chamber,
   the detector is calibrated and run once more in it); detections inside the wall
   material are dropped, those cut by a wall or the frame are flagged;
3. detections are linked (:func:`~clogkit.vision.track.link`) with velocities;
4. the count of particles in the hopper per frame is split into trials at refills and
   each is classified from its final state (:mod:`clogkit.vision.trial`).

A still image is one frame: count, d, w, angles and the arch (if one spans the exit),
with outcome ``ambiguous`` and ``clogged`` empty.

``t_end`` is seconds from the trial's first frame when the video has a frame rate,
frames otherwise (the ``time_unit`` column says which); ``start_frame``, ``end_frame``,
``clog_frame`` are video frame indices.
"""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd

from clogkit.errors import ClogkitError, FitError, InputError, ParameterError

MATERIALS = ("emulsion", "hydrogel", "auto")
_UNIT_NAMES = {"mm": "mm", "um": "um", "µm": "um", "μm": "um", "m": "m", "cm": "cm"}


@dataclass(frozen=True)
class AnalyzeOptions:
    """Options of an analysis run (all plain values, so they pickle to Dask workers).

    Attributes
    ----------
    material : {"auto", "emulsion", "hydrogel"}
        ``auto``: colour video -> hydrogel, grey -> emulsion (the lab's two set-ups).
    scale : str, optional
        Length per pixel with its unit, e.g. ``"10.2um"``; lengths are then reported in
        that unit (``mm`` or ``um``), else in px.
    flow : {"auto", "up", "down"}
    diameter : float or (float, float), optional
        Particle diameter in px, or a (min, max) range (default: estimated).
    look : str
        The detector's look: ``"material"`` (default) the material's own looks (grey
        back-lit droplets: ``core``; colour beads: ``bead`` or ``ring``, chosen from the
        data); or a name of
        :data:`clogkit.vision.looks.LOOKS` (``auto``: any round particle, each kept on its
        own evidence; slower).
    roi : (int, int, int, int), optional
        Detect particles only in ``x0, y0, x1, y1`` (px; the hopper is fitted on the
        whole frame).
    mask : str, optional
        Path of a mask image (non-zero: analysed); detections centred elsewhere dropped.
    still_seconds : float
        Still time that makes a clog (frames when the frame rate is unknown: 10).
    hopper_file : str, optional
        A hopper.toml (:func:`clogkit.config.read_hopper_file`): the geometry is taken
        from it (``geometry = "file"``) instead of fitted.
    frames : str, optional
        ``"START:STOP"``: analyse only these frames (row frame numbers stay the video's).
    config : str, optional
        The folder ``clogkit.toml`` that set some of these options (recorded in the rows).
    metadata : dict
        Extra columns for this source's rows.
    """

    material: str = "auto"
    scale: str | None = None
    flow: str = "auto"
    diameter: float | tuple[float, float] | None = None
    look: str = "material"
    roi: tuple[int, int, int, int] | None = None
    mask: str | None = None
    still_seconds: float = 1.0
    hopper_file: str | None = None
    frames: str | None = None
    config: str | None = None
    metadata: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """Plain dict."""
        return asdict(self)


@dataclass
class VideoAnalysis:
    """Everything one source's analysis produced."""

    detections: pd.DataFrame
    tracks: pd.DataFrame
    fit: object
    trials: list
    counts: np.ndarray
    settings: object
    material: str
    fps: float | None
    n_frames: int
    d_px: float
    d_std_px: float
    chamber: dict = field(default_factory=dict)


def parse_scale(scale: str | None) -> tuple[float, str]:
    """``(factor, unit)`` turning px into the unit of ``scale`` (``(1, "px")`` if None)."""
    from clogkit.units import parse_quantity, unit_factor

    if scale is None:
        return 1.0, "px"
    text = str(scale).strip()
    unit = text.lstrip("0123456789.eE+- ").strip() or ""
    if unit not in _UNIT_NAMES or _UNIT_NAMES[unit] not in ("mm", "um"):
        raise ParameterError(
            f"scale needs a length per pixel in mm or um, e.g. 10.2um, got {scale!r}"
        )
    metres = parse_quantity(text, "length")
    if not metres > 0:
        raise ParameterError(f"scale must be positive, got {scale!r}")
    name = _UNIT_NAMES[unit]
    return metres / unit_factor(name, "length"), name


def _material(material: str, is_color: bool) -> str:
    if material not in MATERIALS:
        raise ParameterError(f"material must be one of {', '.join(MATERIALS)}, got {material!r}")
    if material == "auto":
        return "hydrogel" if is_color else "emulsion"
    return material


#: A colour look whose circles leave this much more room between nearest neighbours
#: (median centre distance over the sum of radii) than the ring look's has sized an inner
#: edge (see :func:`_colour_detector`).
LOOK_GAP_MARGIN = 0.15
#: The two colour looks agree on what the particles are when their diameters and counts
#: differ by less than this factor; beyond it the ring look has calibrated on something
#: else (texture or noise of an almost empty chamber) and cannot be compared.
LOOK_AGREEMENT = 1.4


def _colour_detector(frame, diameter):
    """The calibrated bead-look detector, or the ring look's where beads are mis-sized.

    The bead look (translucent beads whose whole boundary is an edge) finds beads in
    overlapping piles where the ring look misses half; but on beads with a wide dark rim
    (``clogkit.artificial``'s hydrogel look) its steepest edge is the rim's inner edge.
    The data tell which: neighbours in a pile touch or overlap, so the median of
    (nearest-neighbour centre distance) / (sum of the two radii) is about 1 or below for
    circles on the outer edge, and about 1 + 2 rim / d for circles on the inner edge. The
    ring look adds the rim measured from touching neighbours, so its ratio is about 1 in
    a pile; the bead look is kept unless its ratio exceeds the ring look's by more than
    ``LOOK_GAP_MARGIN`` (a rim-wide gap between every pair of neighbours). The
    comparison needs both looks to have found the same particles. Where their diameters
    differ by ``LOOK_AGREEMENT`` or more, the look with the larger diameter is taken:
    the smaller circles are parts of the particles or of the background (on a blurred
    crystal of overlapping beads the bead look calibrated on the highlights, d 6.6 px
    for 24; before the single-scale looks' edge-noise test the ring look calibrated on
    pixel noise in an almost empty chamber). Where only their counts differ that much,
    the bead look is kept (the ring look misses half of an overlapping pile).
    """
    from clogkit.vision.detect import Detector, contact_ratio

    bead = Detector(diameter=diameter, look="bead")
    bead.calibrate(frame)
    try:
        ring = Detector(diameter=diameter, look="ring")
        ring.calibrate(frame)
    except ParameterError:
        return bead
    bead_found, ring_found = bead(frame), ring(frame)

    def ratio(a, b):
        return max(a, b) / max(min(a, b), 1e-9)

    if ratio(bead.settings.diameter, ring.settings.diameter) >= LOOK_AGREEMENT:
        # the looks sized different things; circles much smaller than the particles are
        # parts of them or of the background (a bead's highlight, a rim's inner edge,
        # pixel noise), so the larger circles are the particles
        return bead if bead.settings.diameter > ring.settings.diameter else ring
    if ratio(len(bead_found), len(ring_found)) >= LOOK_AGREEMENT:
        return bead
    bead_gap, ring_gap = contact_ratio(bead_found), contact_ratio(ring_found)
    if np.isfinite(bead_gap) and np.isfinite(ring_gap) and (bead_gap > ring_gap + LOOK_GAP_MARGIN):
        return ring
    return bead


#: The looks of ``look="material"``: each material's own.
MATERIAL_LOOKS = {"emulsion": "core", "hydrogel": "colour"}


def check_look(look: str) -> str:
    """``look`` if it is ``"material"`` or a detector look, else a ParameterError."""
    from clogkit.vision.looks import LOOKS

    if look != "material" and look not in LOOKS:
        raise ParameterError(f"look must be material or one of {', '.join(LOOKS)}, got {look!r}")
    return look


def _calibrated_detector(frames, options: AnalyzeOptions, path, *, material: str, region=None):
    """The detector of ``options.look`` for ``material``, calibrated on the first frame it
    finds particles in (first, middle, last).

    Where the material's own looks find no particle the error says so and names the
    general look to try (``look=auto``): switching looks silently would give numbers of
    a look nobody chose (on clogkit's own hopper videos the auto look sizes back-lit
    droplets on their core, d about 30 % small).
    """
    from clogkit.vision.detect import Detector

    look = check_look(options.look)
    chosen = MATERIAL_LOOKS[material] if look == "material" else look
    n = len(frames)
    last_error = None
    for i in sorted({0, n // 2, n - 1}):
        try:
            frame = _in_region(frames[i], region)
            if options.roi is not None:  # calibrate on what will be analysed
                x0, y0, x1, y1 = options.roi
                frame = frame[y0:y1, x0:x1]
            if chosen == "colour":
                return _colour_detector(frame, options.diameter)
            det = Detector(diameter=options.diameter, look=chosen)
            det.calibrate(frame)
            return det
        except ParameterError as exc:
            last_error = exc
    hint = f"; the {material} looks found none, try look=auto" if look == "material" else ""
    raise InputError(path, f"no particles found ({last_error}){hint}")


@dataclass(frozen=True)
class ChamberRegion:
    """Where particles are looked for: the chamber of a hopper geometry.

    Attributes
    ----------
    mask : ndarray of bool
        ``(H, W)``: :func:`~clogkit.vision.hopper_fit.chamber_mask` of the geometry (box
        walls included), and the user's ``--mask`` where given.
    fill : ndarray
        The frames' shape: what every pixel outside ``mask`` is set to before
        calibration and detection (the wall material's level, see
        :func:`_chamber_region`), so wall texture holds no edge.
    walls : int
        Walls beyond the two funnel walls that bound it (box side walls, lid).
    fit : HopperFit, optional
        The geometry it was made from.
    """

    mask: np.ndarray
    fill: np.ndarray
    walls: int = 0
    fit: object = None


def _in_region(frame, region: ChamberRegion | None) -> np.ndarray:
    """``frame`` with every pixel outside the region set to the region's fill."""
    img = np.asarray(frame)
    if region is None:
        return img
    out = img.copy()
    out[~region.mask] = region.fill[~region.mask]
    return out


def _chamber_region(static, fit, user_mask) -> ChamberRegion:
    """The chamber region of ``fit`` in the static image ``static`` (see ChamberRegion).

    Outside it, every pixel is set to the wall material's level: of the bands 1, 2, 3
    and 4 px behind the walls' inner faces, the median of ``static`` over the one that
    departs most from the chamber's median (the material proper, beyond the face's
    blur; the line itself behind a line thinner than that; as the plate fit takes a
    plate's level). The walls then look like plain blocks whose one edge is their inner
    face, where the video has it too; their texture, their outer faces and the view
    beyond them are gone (a plate thinner than a particle, seen against the open view,
    passes for a row of particles). A level from a band nearer the face (its blur: a
    step a pixel behind a wall that hid a particle touching it) or from the chamber's
    (the kept pixel of wall then a thin line whose corners passed for beads) was tried
    and not kept.
    """
    from clogkit.vision.hopper_fit import CHAMBER_MARGIN, chamber_depth, fit_box_walls

    img = np.asarray(static)
    shape = img.shape
    if user_mask is not None and user_mask.shape != shape[:2]:
        h, w = shape[:2]
        raise ParameterError(
            f"the mask is {user_mask.shape[1]}x{user_mask.shape[0]} px, the frames {w}x{h}"
        )
    box = fit_box_walls(img, fit)
    depth = chamber_depth(shape, fit, box=box)
    kept = depth > -CHAMBER_MARGIN
    mask = kept if user_mask is None else kept & user_mask
    if not mask.any():
        mask = np.ones(shape[:2], dtype=bool) if user_mask is None else user_mask
    inner = depth > 0.0
    chamber_level = np.median(img[inner if inner.any() else mask], axis=0).astype(float)
    level, departure = chamber_level, -1.0
    for behind in (1.0, 2.0, 3.0, 4.0):
        band = (depth <= -(behind - 0.5)) & (depth > -(behind + 0.5))
        if band.sum() < 16:
            continue
        band_level = np.median(img[band], axis=0).astype(float)
        off = float(np.linalg.norm(np.atleast_1d(band_level - chamber_level)))
        if off > departure:
            level, departure = band_level, off
    if np.issubdtype(img.dtype, np.integer):
        level = np.clip(np.rint(level), 0, np.iinfo(img.dtype).max)
    fill = np.broadcast_to(np.asarray(level, dtype=img.dtype), shape)
    return ChamberRegion(mask=mask, fill=fill, walls=len(box), fit=fit)


def _detect_one(detector, frame, index, options, region, mask=None):
    """Detections of one frame in the region (and ``options.roi``; ``mask`` without one)."""
    from clogkit.vision.detect import detect_in_region

    region_mask = mask if region is None else region.mask
    return detect_in_region(
        detector, _in_region(frame, region), index, roi=options.roi, mask=region_mask
    )


def _without_background(frames, detections: pd.DataFrame) -> pd.DataFrame:
    """``detections`` less those whose disks show the empty hopper
    (:func:`clogkit.vision.background.shows_background`); a video only."""
    if len(frames) < 2 or len(detections) == 0:
        return detections
    from clogkit.vision.background import background, shows_background

    shown = shows_background(frames, detections, background(frames, detections))
    return detections[~shown].reset_index(drop=True)


def _static_circles(detector, static, options, region):
    """Circles found in a static image, with their distances to the wall lines (extended
    past the tips) and the exit line (:func:`~clogkit.vision.hopper_fit.wall_side_distances`):
    ``(found, sides)``; ``found`` None where detection fails, ``sides`` None without a
    geometry or a circle."""
    from clogkit.vision.hopper_fit import wall_side_distances

    try:
        found = _detect_one(detector, static, -1, options, region)
    except ClogkitError:
        return None, None
    if region is None or region.fit is None or len(found) == 0:
        return found, None
    return found, wall_side_distances(found[["x", "y"]].to_numpy(), region.fit)


#: A circle of the static image is a resting particle when the frames' detections hold it
#: (centred within this fraction of its radius) in at least half of the final frames.
RESTING_REACH = 0.5


def still_frames(options: AnalyzeOptions, fps: float | None) -> int:
    """Length of a trial's final state, frames: ``options.still_seconds`` (at least 5
    frames), or 10 frames without a frame rate."""
    return max(5, int(round(options.still_seconds * fps))) if fps else 10


def held_in_final_frames(
    found: pd.DataFrame, detections: pd.DataFrame, n: int, still: int
) -> np.ndarray:
    """Bool per circle of ``found`` (x, y, r px): a detection of the video's final state
    (its last ``still`` of ``n`` frames) lies within ``RESTING_REACH`` of its radius in
    at least half of those frames."""
    last = np.arange(max(0, n - int(still)), n)
    tail = detections[detections["frame"].isin(last)]
    if len(found) == 0 or len(tail) == 0:
        return np.zeros(len(found), dtype=bool)
    from scipy.spatial import cKDTree

    tree = cKDTree(tail[["x", "y"]].to_numpy(float))
    frame = tail["frame"].to_numpy()
    xy, r = found[["x", "y"]].to_numpy(float), found["r"].to_numpy(float)
    held = [len(np.unique(frame[k])) for k in tree.query_ball_point(xy, RESTING_REACH * r)]
    return np.asarray(held) >= 0.5 * len(last)


def _static_detections(detector, static, options, region, detections, n_frames, still):
    """Particles resting in a static image, to be masked out of the hopper fit.

    Only circles centred on the chamber side of both wall lines (extended past the
    tips) are particles: one centred in a plate's end beside a tip is the plate, and
    masking it would hide the very pixels the tip is fitted to. Of a video's
    ``detections`` (``n_frames`` > 1, ``still`` of them its final state), a circle is a
    resting particle only if the final frames hold it (:func:`held_in_final_frames`): a
    plate's rounded or bevelled end beside a tip can pass for a circle on the chamber
    side, and is found in few frames or none.
    """
    found, sides = _static_circles(detector, static, options, region)
    if found is None or sides is None:
        return found
    d_left, d_right, _ = sides
    keep = (d_left > 0) & (d_right > 0) & held_in_final_frames(found, detections, n_frames, still)
    return found[keep].reset_index(drop=True)


def _plate_end_circles(detector, static, options, region) -> np.ndarray:
    """Circles the background shows past the exit line, behind a wall line: the plates'
    ends, ``(k, 3)`` array of x, y, r px.

    Downstream of the exit nothing holds a particle, so nothing rests there; a circle
    that the particle-free background (``static``) has there, centred behind one of the
    wall lines extended past the tips, is the end of that wall's plate (a square or
    bevelled end reaches past the exit line beside its tip, and its corner passes for a
    particle in every frame). Falling particles behind those lines are kept: only the
    circles the background holds are refused.
    """
    found, sides = _static_circles(detector, static, options, region)
    if found is None or sides is None:
        return np.empty((0, 3))
    d_left, d_right, upstream = sides
    plate = (upstream < 0) & ((d_left <= 0) | (d_right <= 0))
    return found.loc[plate, ["x", "y", "r"]].to_numpy(dtype=float)


def _drop_plate_circles(detections: pd.DataFrame, circles: np.ndarray) -> pd.DataFrame:
    """``detections`` less those centred within half a radius of one of ``circles``."""
    if len(circles) == 0 or len(detections) == 0:
        return detections
    xy = detections[["x", "y"]].to_numpy()
    dist = np.hypot(xy[:, None, 0] - circles[None, :, 0], xy[:, None, 1] - circles[None, :, 1])
    on_plate = (dist < 0.5 * circles[None, :, 2]).any(axis=1)
    return detections[~on_plate].reset_index(drop=True)


def _detect_all(frames, detector, options, mask, region, *, progress=False, path="<frames>"):
    from tqdm import tqdm

    name = Path(str(path)).name
    parts = [
        _detect_one(detector, frames[i], i, options, region, mask)
        for i in tqdm(range(len(frames)), disable=not progress, desc=name, leave=False)
    ]
    return pd.concat(parts, ignore_index=True)


def _static_u8(static, dtype):
    return np.clip(static, 0, 255).astype(np.uint8) if dtype == np.uint8 else static


def _refit_on_clear_frames(frames, detections, fit, detector, options, dtype, region, still):
    """The hopper refitted on the frames whose exit corners no particle is near.

    A pile resting on the exit covers its corners in most frames, and particles the
    detector misses there survive the masked median; the frames in which no detection
    is within two diameters of a corner (the pile still high up, or the hopper drained)
    show the corners free. Keeps ``fit`` when there is no such frame, the refit fails,
    it finds a different hopper (exit moved or resized by a diameter or more, a wall
    turned by 2° or more), or its ``w_err`` is the larger.
    """
    from clogkit.vision.hopper_fit import exit_clear_frames, fit_hopper, masked_static_image

    d = 2.0 * float(np.median(detections["r"]))
    clear = exit_clear_frames(detections, fit, len(frames), reach=2.0 * d)
    if len(clear) == 0 or len(clear) == len(frames):
        return fit
    static = masked_static_image(frames, detections, indices=clear)
    static_u8 = _static_u8(static, dtype)
    static_dets = _static_detections(
        detector, static_u8, options, region, detections, n_frames=len(frames), still=still
    )
    try:
        refit = fit_hopper(static_u8, detections=static_dets, flow=options.flow)
    except FitError:
        return fit
    # the same hopper, only sharper: else (few clear frames, other lines) keep the first
    moved = np.hypot(*np.subtract(refit.pixel_frame.origin_px, fit.pixel_frame.origin_px))
    turned = max(
        abs(refit.hopper.left_angle_deg - fit.hopper.left_angle_deg),
        abs(refit.hopper.right_angle_deg - fit.hopper.right_angle_deg),
    )
    same = (
        moved < d
        and turned < 2.0
        and refit.pixel_frame.flow == fit.pixel_frame.flow
        and abs(refit.exit_width - fit.exit_width) < d
    )
    # and no less certain: fewer frames can leave a tip to a circle the background
    # holds at a plate's end (masked as a resting particle), whose fit says so in w_err
    worse = bool(refit.w_err > fit.w_err)  # False where either has no error model (NaN)
    return refit if same and not worse else fit


def _fitted_hopper(frames, detections, detector, options, dtype, region, path, still):
    """The hopper fitted to the background with every frame's particles masked out."""
    from clogkit.vision.hopper_fit import fit_hopper, masked_static_image

    n = len(frames)
    if n > 1:
        static_u8 = _static_u8(masked_static_image(frames, detections), dtype)
        static_dets = _static_detections(
            detector, static_u8, options, region, detections, n_frames=n, still=still
        )
    else:
        static_u8, static_dets = np.asarray(frames[0]), detections
    try:
        fit = fit_hopper(static_u8, detections=static_dets, flow=options.flow)
    except FitError as exc:
        reason = str(exc) if "no hopper" in str(exc) else f"no hopper in view ({exc})"
        raise InputError(path, reason) from None
    if n > 1:
        fit = _refit_on_clear_frames(
            frames, detections, fit, detector, options, dtype, region, still=still
        )
    return fit, static_u8


def analyze_frames(
    frames,
    *,
    fps: float | None = None,
    options: AnalyzeOptions | None = None,
    path: str | os.PathLike = "<frames>",
    progress: bool = False,
) -> VideoAnalysis:
    """Run the whole analysis on a frame sequence (see the module doc).

    Parameters
    ----------
    frames : sequence of ndarray
        Frames (a FrameSequence, a list, or a (T, H, W[, 3]) array).
    fps : float, optional
        Frame rate; None if unknown.
    options : AnalyzeOptions, optional
    path : str
        Name used in error messages.

    Raises
    ------
    InputError
        No particles found, or no hopper in view.
    """
    from clogkit.vision.detect import read_mask, size_summary
    from clogkit.vision.hopper_fit import CHAMBER_MARGIN, chamber_flags, fit_hopper, static_image
    from clogkit.vision.track import link, velocities
    from clogkit.vision.trial import analyse_trials, hopper_counts

    options = options or AnalyzeOptions()
    n = len(frames)
    if n == 0:
        raise InputError(path, "no frames")
    first = np.asarray(frames[0])
    material = _material(options.material, first.ndim == 3)
    # look="material": grey back-lit droplets sized on the inner edge of the rim (the
    # core look; measured on the renderer's videos: recall 0.95 and d within 1 % where the
    # ring look found nothing); colour videos: bead or ring look, chosen from the data
    # (_colour_detector)
    check_look(options.look)
    user_mask = read_mask(options.mask) if options.mask is not None else None
    # particles are only in the chamber: a first geometry (the hopper file's, or a fit to
    # the plain median of the frames, before any detection) gives the chamber region,
    # and the detector is calibrated and run there only (wall material and the view
    # outside the hopper are set to the chamber's background)
    plain = static_image(frames) if n > 1 else np.asarray(first, dtype=np.float32)
    plain_u8 = _static_u8(plain, first.dtype)
    file_fit = None
    if options.hopper_file is not None:
        from clogkit.config import read_hopper_file

        file_fit = read_hopper_file(
            options.hopper_file, frame_size=(first.shape[1], first.shape[0])
        )
    first_fit = file_fit
    if first_fit is None:
        try:
            first_fit = fit_hopper(plain_u8, flow=options.flow)
        except FitError:
            first_fit = None
    region = None if first_fit is None else _chamber_region(plain_u8, first_fit, user_mask)
    detector = _calibrated_detector(frames, options, path, material=material, region=region)
    detections = _detect_all(
        frames, detector, options, user_mask, region, progress=progress, path=path
    )
    if len(detections) == 0:
        raise InputError(path, "no particles found in any frame")
    passes = 1
    static = None
    n_background = None  # detections refused as the empty hopper's, once they are
    if file_fit is not None:
        fit = file_fit
        if n > 1:
            from clogkit.vision.hopper_fit import masked_static_image

            static = _static_u8(masked_static_image(frames, detections), first.dtype)
    else:
        # circles the empty hopper shows (a plate's end beside a tip) are no particles to
        # mask out of the background, nor resting ones to mask out of the fit
        clean = _without_background(frames, detections)
        fit, static = _fitted_hopper(
            frames, clean, detector, options, first.dtype, region, path,
            still=still_frames(options, fps),
        )  # fmt: skip
        # the region of the final geometry (box walls found on the particle-free
        # background); where it takes in chamber the first region left out (its fit
        # failed, or was off), calibrate and detect once more in it
        final = _chamber_region(static, fit, user_mask)
        missed = final.mask & ~(region.mask if region is not None else False)
        if region is None or missed.sum() > 0.01 * final.mask.sum():
            detector = _calibrated_detector(frames, options, path, material=material, region=final)
            detections = _detect_all(
                frames, detector, options, user_mask, final, progress=progress, path=path
            )
            passes = 2
        else:
            n_background, detections = len(detections) - len(clean), clean
        region = final
        if len(detections) == 0:
            raise InputError(path, "no particles found in any frame")
    # the plates' ends past the exit line, which the background holds (a video only:
    # one frame cannot tell a resting circle from a falling particle)
    plate = (
        _plate_end_circles(detector, static, options, region)
        if static is not None and n > 1
        else np.empty((0, 3))
    )
    detections = _drop_plate_circles(detections, plate)
    # circles the empty hopper itself shows (a plate's end beside a tip): where the
    # frame does not differ from the background, there is no particle (a video only;
    # refused before the fit already unless a second detection pass ran)
    if n_background is None:
        n_before = len(detections)
        if static is not None and n > 1:
            detections = _without_background(frames, detections)
        n_background = n_before - len(detections)
    chamber = {
        "mask": "hopper chamber" + (" and --mask" if user_mask is not None else ""),
        "box_walls": int(region.walls),
        "margin_px": float(CHAMBER_MARGIN),
        "detection_passes": passes,
        "plate_end_circles": int(len(plate)),
        "background_detections": int(n_background),
    }
    # detections whose centre is outside the chamber region (wall material, box walls)
    ij = np.clip(
        np.rint(detections[["y", "x"]].to_numpy()).astype(int),
        0,
        [region.mask.shape[0] - 1, region.mask.shape[1] - 1],
    )
    detections = detections[region.mask[ij[:, 0], ij[:, 1]]].reset_index(drop=True)
    in_material, wall, in_hopper = chamber_flags(detections, fit)
    detections = detections[~in_material].reset_index(drop=True)
    detections["wall"] = wall[~in_material]
    detections["in_hopper"] = in_hopper[~in_material]
    ok = ~(detections["edge"] | detections["wall"])
    n_ok, d_px, d_std_px = size_summary(detections[ok])
    if n_ok == 0:
        raise InputError(path, "no particle fully in view")
    tracks = velocities(link(detections, 0.6 * d_px, memory=2, predict=False))
    counts = hopper_counts(detections, n)
    still = still_frames(options, fps)
    if n > 1:
        trials = analyse_trials(
            counts,
            tracks,
            d=d_px,
            hopper=fit.hopper,
            pixel_frame=fit.pixel_frame,
            still_frames=still,
        )
    else:
        from clogkit.vision.trial import TrialResult, arch_of

        arch = arch_of(detections, fit.hopper, fit.pixel_frame)
        trials = [
            TrialResult(
                start_frame=0,
                end_frame=0,
                last_frame=0,
                outcome="ambiguous",
                clog_frame=None,
                n_initial=int(counts[0]),
                n_remaining=int(counts[0]),
                arch=arch,
                arch_frame=0,
                note="still image: one frame cannot tell a clog from a pause",
                counts=counts.copy(),
            )
        ]
    return VideoAnalysis(
        detections=detections,
        tracks=tracks,
        fit=fit,
        trials=trials,
        counts=counts,
        settings=detector.settings,
        material=material,
        fps=fps,
        n_frames=n,
        d_px=d_px,
        d_std_px=d_std_px,
        chamber=chamber,
    )


def _trial_sizes(result: VideoAnalysis, trial) -> tuple[float, float]:
    """Mean and spread of diameters of the trial's particles, px (per-track medians)."""
    tr = result.tracks
    sel = tr[(tr["frame"] >= trial.start_frame) & (tr["frame"] <= trial.last_frame)]
    sel = sel[~(sel["edge"] | sel["wall"]) & sel["in_hopper"]]
    if len(sel) == 0:
        return result.d_px, result.d_std_px
    per = 2.0 * sel.groupby("particle")["r"].median()
    return float(per.mean()), float(per.std(ddof=1)) if len(per) > 1 else 0.0


def trial_rows(
    result: VideoAnalysis, source: str, *, options: AnalyzeOptions, trial_prefix: str
) -> list[dict]:
    """One trials-contract row per trial of ``result``."""
    factor, unit = parse_scale(options.scale)
    fps = result.fps
    rows = []
    w_px = result.fit.exit_width
    for k, tr in enumerate(result.trials, start=1):
        d_px, d_std_px = _trial_sizes(result, tr)
        clogged = {"clogged": True, "drained": False}.get(tr.outcome, pd.NA)
        if result.n_frames == 1:
            clogged = pd.NA
        if tr.outcome == "drained":
            arch_size = 0
        elif tr.arch:
            arch_size = tr.arch_size
        else:
            arch_size = pd.NA
        span = tr.end_frame - tr.start_frame
        row = {
            "trial": f"{trial_prefix}#{k}",
            "source": source,
            "kind": "experiment",
            "material": result.material,
            "outcome": tr.outcome,
            "n_initial": tr.n_initial,
            "n_remaining": tr.n_remaining,
            "clogged": clogged,
            "arch_size": arch_size,
            "t_end": float(span / fps) if fps else float(span),
            "d": d_px * factor,
            "d_std": d_std_px * factor,
            "w": w_px * factor,
            "w_over_d": w_px / d_px,
            "hopper_angle_deg": result.fit.hopper.mean_angle_deg,
            "length_unit": unit,
            "left_angle_deg": result.fit.hopper.left_angle_deg,
            "right_angle_deg": result.fit.hopper.right_angle_deg,
            "flow": result.fit.pixel_frame.flow,
            "start_frame": tr.start_frame,
            "end_frame": tr.end_frame,
            "clog_frame": tr.clog_frame if tr.clog_frame is not None else pd.NA,
            "fps": fps if fps else np.nan,
            "time_unit": "s" if fps else "frame",
            "note": tr.note,
            "w_err": float(result.fit.w_err),
            "geometry": result.fit.geometry,
            "axis_tilt_deg": result.fit.axis_tilt_deg,
            "hopper_file": options.hopper_file or "",
            "frames": options.frames or "",
            "config": options.config or "",
            "look": result.settings.look,
        }
        for key, value in options.metadata.items():
            row.setdefault(key, value)
        rows.append(row)
    return rows


def write_trial_outputs(
    result: VideoAnalysis,
    frames,
    trial_dir_base: Path,
    rows: list[dict],
    *,
    parameters: dict | None = None,
) -> None:
    """Per trial: detections.parquet, tracks.parquet, overlay.png, particles_left.png."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from clogkit.io.video import write_image
    from clogkit.tables import write_table
    from clogkit.vision.overlay import draw_overlay, plot_particles_left

    for k, (tr, row) in enumerate(zip(result.trials, rows), start=1):
        out = trial_dir_base / f"trial_{k:02d}"
        out.mkdir(parents=True, exist_ok=True)
        in_trial = (result.detections["frame"] >= tr.start_frame) & (
            result.detections["frame"] <= tr.last_frame
        )
        det = result.detections[in_trial]
        write_table(
            det.reset_index(drop=True),
            out / "detections.parquet",
            kind="detections",
            parameters=parameters,
        )
        trk = result.tracks[
            (result.tracks["frame"] >= tr.start_frame) & (result.tracks["frame"] <= tr.last_frame)
        ]
        write_table(
            trk.reset_index(drop=True),
            out / "tracks.parquet",
            kind="tracks",
            parameters=parameters,
        )
        frame_no = tr.arch_frame if tr.arch_frame is not None else tr.last_frame
        shown = result.tracks[result.tracks["frame"] == frame_no]
        image = draw_overlay(
            np.asarray(frames[frame_no]),
            shown,
            fit=result.fit,
            arch=[a for a in tr.arch if a in shown.index],
        )
        write_image(out / "overlay.png", image)
        fig, ax = plt.subplots(figsize=(5, 3.2))
        plot_particles_left(
            tr.counts,
            fps=result.fps,
            start=tr.start_frame,
            ax=ax,
            events={
                "clog": tr.clog_frame,
                "drained": tr.end_frame if tr.outcome == "drained" else None,
            },
        )
        ax.set_title(f"{row['trial']}: {tr.outcome}", fontsize=9)
        fig.tight_layout()
        from clogkit.io.atomic import save_figure

        save_figure(fig, out / "particles_left.png")


def read_metadata(path: str | os.PathLike) -> dict[str, dict]:
    """Condition columns per video from a CSV or TOML file.

    CSV: one row per video, a column ``source`` (or ``video``/``file``) holding the file
    name (or its stem, or a path), other columns pass through. TOML: one table per video
    named by its file name (``["trial01.avi"]``), keys pass through; an optional
    ``[defaults]`` table applies to every video.

    Returns
    -------
    dict
        ``{key: {column: value}}`` with keys as written; matched by :func:`metadata_for`.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(path, "no such metadata file")
    suffix = path.suffix.lower()
    if suffix == ".toml":
        try:
            import tomllib
        except ModuleNotFoundError:  # pragma: no cover - Python 3.10
            import tomli as tomllib
        try:
            data = tomllib.loads(path.read_text())
        except Exception as exc:
            raise InputError(path, f"cannot be read as TOML ({exc})") from None
        out = {}
        for key, value in data.items():
            if not isinstance(value, dict):
                raise InputError(path, f"entry {key!r} should be a table of columns")
            out[str(key)] = dict(value)
        return out
    if suffix == ".csv":
        try:
            df = pd.read_csv(path)
        except Exception as exc:
            raise InputError(path, f"cannot be read as CSV ({exc})") from None
        key = next((c for c in ("source", "video", "file") if c in df.columns), None)
        if key is None:
            raise InputError(path, "needs a column 'source' (or 'video'/'file') naming videos")
        out = {}
        for _, row in df.iterrows():
            values = {c: (None if pd.isna(v) else v) for c, v in row.items() if c != key}
            out[str(row[key])] = {
                c: (v.item() if hasattr(v, "item") else v) for c, v in values.items()
            }
        return out
    raise InputError(path, "metadata must be a .csv or .toml file")


def metadata_for(metadata: dict[str, dict], source: Path) -> dict:
    """The metadata columns for ``source`` (by path, file name or stem; defaults first)."""
    out = dict(metadata.get("defaults", {}))
    for key in (str(source), source.name, source.stem):
        if key in metadata:
            out.update(metadata[key])
            break
    return out


def analyze_video(frames, source: Path, *, options: AnalyzeOptions, trial_prefix: str):
    """Analyse an opened video: ``(frame_list, VideoAnalysis, trial rows)``.

    The one path from frames to trial rows, shared by :func:`analyze_source` (the
    ``clogkit analyze`` command) and :mod:`clogkit.validate`.
    """
    fps = getattr(frames, "fps", None)
    fps = float(fps) if fps and math.isfinite(fps) and fps > 0 else None
    if len(frames) == 1:
        fps = None
    from clogkit.config import parse_frames

    span = parse_frames(options.frames, len(frames))
    start, stop = span if span is not None else (0, len(frames))
    if span is not None or len(frames) <= 400:
        frame_list = [frames[i] for i in range(start, stop)]
    else:
        frame_list = frames
    result = analyze_frames(frame_list, fps=fps, options=options, path=source)
    rows = trial_rows(result, str(source), options=options, trial_prefix=trial_prefix)
    for row in rows:  # frame numbers of the video, not of the analysed stretch
        for key in ("start_frame", "end_frame", "clog_frame"):
            if row[key] is not pd.NA:
                row[key] = int(row[key]) + start
    return frame_list, result, rows


@dataclass(frozen=True)
class SourceTask:
    """One source of a batch: what a worker receives and runs (:func:`analyze_source`).

    Plain values only (paths as strings, options as a dict), so a task pickles to a Dask
    worker unchanged.

    Parameters
    ----------
    source : str
        Path of the video, stack or image folder.
    out_dir : str
        Folder of the batch's outputs (the source's go to ``out_dir/prefix``).
    prefix : str
        The source's unique name (:func:`unique_prefixes`), also its trials' prefix.
    options : dict
        :meth:`AnalyzeOptions.to_dict` of the options for this source.
    """

    source: str
    out_dir: str
    prefix: str
    options: dict


def analyze_source(task: SourceTask) -> list[dict]:
    """Analyse one source and write its per-trial outputs; returns its trial rows."""
    from clogkit.io.video import open_video

    options = AnalyzeOptions(**task.options)
    source, out_dir, prefix = Path(task.source), task.out_dir, task.prefix
    with open_video(source) as frames:
        frame_list, result, rows = analyze_video(
            frames, source, options=options, trial_prefix=prefix
        )
        params = {
            "source": str(source),
            "options": options.to_dict(),
            "detector": result.settings.to_dict(),
            "hopper": result.fit.to_dict(),
            "chamber": result.chamber,
        }
        write_trial_outputs(result, frame_list, Path(out_dir) / prefix, rows, parameters=params)
    return rows


def unique_prefixes(sources: list[Path]) -> list[str]:
    """Short, unique names for sources (stems, made unique with their parent folders)."""
    names = [s.stem or s.name for s in sources]
    seen: dict[str, int] = {}
    out = []
    for s, name in zip(sources, names):
        if names.count(name) > 1:
            name = f"{s.parent.name}_{name}"
        k = seen.get(name, 0)
        seen[name] = k + 1
        out.append(name if k == 0 else f"{name}_{k + 1}")
    return out


def with_folder_config(options: AnalyzeOptions, source: Path) -> AnalyzeOptions:
    """``options`` with what a ``clogkit.toml`` beside ``source`` sets for it.

    Options given on the command line (anything not at its default) win over the file;
    the file's other keys become condition columns.
    """
    from clogkit.config import OPTION_KEYS, folder_config

    path, values = folder_config(Path(source))
    if path is None:
        return options
    default = AnalyzeOptions()
    changes: dict = {"config": str(path)}
    names = {"hopper": "hopper_file"}
    for key in OPTION_KEYS:
        if key not in values:
            continue
        name = names.get(key, key)
        if getattr(options, name) == getattr(default, name):
            changes[name] = values[key]
    if "material" in changes:
        try:
            _material(changes["material"], False)
        except ParameterError as exc:
            raise InputError(path, str(exc)) from None
    if "diameter" in changes:
        from clogkit.vision.detect import parse_diameter

        try:
            changes["diameter"] = parse_diameter(str(changes["diameter"]))
        except ParameterError as exc:
            raise InputError(path, str(exc)) from None
    if "look" in changes:
        try:
            check_look(str(changes["look"]))
        except ParameterError as exc:
            raise InputError(path, str(exc)) from None
    if changes.get("flow") not in (None, "auto", "up", "down"):
        raise InputError(path, f"flow must be auto, up or down, got {changes['flow']!r}")
    if "scale" in changes:
        try:
            parse_scale(changes["scale"])
        except ParameterError as exc:
            raise InputError(path, str(exc)) from None
    columns = {k: v for k, v in values.items() if k not in OPTION_KEYS}
    return replace(options, metadata={**columns, **options.metadata}, **changes)


def run_batch(
    paths,
    out_dir,
    *,
    options: AnalyzeOptions,
    metadata_path=None,
    workers: int | None = 1,
    scheduler: str | None = None,
    progress: bool = False,
):
    """Analyse every source under ``paths``; yields ``(source, rows or None, error)``.

    Sources come from :func:`clogkit.io.video.discover_sources`; they run through
    :func:`clogkit.parallel.run_tasks` (Dask), so one failing file never stops the others.
    They are yielded as they finish (in any order with several workers).
    """
    items = _source_tasks(paths, out_dir, options, metadata_path)
    yield from _run_source_tasks(items, workers, scheduler, progress)


def _source_tasks(paths, out_dir, options: AnalyzeOptions, metadata_path) -> list[SourceTask]:
    """One :class:`SourceTask` per source under ``paths``, in the sources' order."""
    from clogkit.io.video import discover_sources

    sources = discover_sources(paths)
    metadata = read_metadata(metadata_path) if metadata_path else {}
    prefixes = unique_prefixes(sources)
    items = []
    for src, prefix in zip(sources, prefixes):
        opts = replace(options, metadata={**options.metadata, **metadata_for(metadata, src)})
        opts = with_folder_config(opts, src)
        items.append(SourceTask(str(src), str(out_dir), prefix, opts.to_dict()))
    return items


def _run_source_tasks(items, workers, scheduler, progress):
    """Run the tasks; yield ``(source, rows or None, error)`` as each finishes."""
    from clogkit.parallel import run_tasks
    from clogkit.progress import Progress

    failed = 0
    with Progress(len(items), desc="analyze", unit="file", enabled=progress) as bar:
        for item, rows, error in run_tasks(
            analyze_source, items, workers=workers, scheduler=scheduler
        ):
            failed += error is not None
            bar.update(1, failed=failed)
            yield Path(item.source), rows, error


def analyze_paths(
    paths,
    out_dir,
    *,
    options: AnalyzeOptions,
    metadata_path=None,
    workers: int | None = 1,
    scheduler: str | None = None,
    progress: bool = False,
    on_source=None,
):
    """Analyse every source under ``paths`` and write ``out_dir/trials.csv``.

    The whole of ``clogkit analyze`` (the demo uses it too): the sources of
    :func:`run_batch`, then the trial rows of those that succeeded as one trials table in
    the sources' order (whatever the number of workers), written atomically with
    provenance.

    Parameters
    ----------
    on_source : callable, optional
        ``on_source(source, rows, error)`` after each source (for per-file messages).

    Returns
    -------
    table : pandas.DataFrame or None
        The trials table (None if no source gave a trial).
    failures : list of (Path, Exception)
    """
    import pandas as pd

    from clogkit.tables import coerce, write_table

    items = _source_tasks(paths, out_dir, options, metadata_path)
    done = []
    for source, result, error in _run_source_tasks(items, workers, scheduler, progress):
        if on_source is not None:
            on_source(source, result, error)
        done.append((source, result, error))
    # workers finish in any order: the table keeps the sources' order, so 1 worker or
    # many write the same rows in the same order
    order = {item.source: i for i, item in enumerate(items)}
    done.sort(key=lambda item: order[str(item[0])])
    rows = [row for _, result, error in done if error is None for row in result]
    failures = [(source, error) for source, _, error in done if error is not None]
    if not rows:
        return None, failures
    table = coerce(pd.DataFrame(rows), "trials")
    write_table(
        table,
        Path(out_dir) / "trials.csv",
        kind="trials",
        parameters={
            "options": options.to_dict(),
            "metadata": None if metadata_path is None else str(metadata_path),
        },
    )
    return table, failures
