"""Hopper geometry from the video itself: the two walls, the exit and the flow direction.

Method: on a *static* image (the median of frames spread over the video with every
frame's detected particles masked out, :func:`masked_static_image`, so neither moving
nor resting particles remain) with any particles still found in it masked, Canny edges vote in a
Hough transform for straight lines inclined 12–78° to the horizontal. The strongest line
of each slope sign is a wall; each is refined to sub-pixel precision from the steepest
intensity change across it at every pixel along it (a robust straight-line fit).
The walls meet at the funnel's apex: the flow runs from the wide side toward it (so the
direction comes from the funnel's shape). Each exit corner is where the wall material
ends along its wall line: the intensity on the material side changes from the wall's to
the open region's there; sampling it at two distances from the line and extrapolating
to the line itself removes the offset a slanted underside would cause. Where the block's
underside is found, the corner is the wall line's intersection with it, and ``w_err``
carries both lines' fit errors (:func:`offset_fit`, residuals counted as AR(1)) and
their edges' departure from them near the corner to w (:func:`corner_covariance`,
:func:`width_error`).

Walls that are *plates* (a band with a parallel outer face: spacers, plates of any
thickness, drawn lines) take the plate fit instead (:func:`fit_plate_walls`): of the
parallel edges of each plate the one nearest the chamber is its inner edge; the tip is
where the inner edge line ends: a first estimate where the plate behind it ends (found
at several depths into the plate and extrapolated to the edge, :func:`_tip`), then a
least-squares fit to the pixels around it of the blurred image of the plate's end
(:func:`plate_end_cover`: the band between the plate's faces cut by an end face of any
angle and slight curvature, through a Gaussian blur; light bands along the face for
glare and shadow), which holds for square, horizontal, bevelled and rounded ends and for
thin lines. Of its end models (square, cut along the exit line, straight at a free
angle, curved) the simplest the pixels support is taken (Bayesian information
criterion, :func:`_fit_tip`). ``w_err`` combines the fit's covariance with the tip's
shift under three model checks (no face bands; a smaller window; the free, curved end).
:func:`fit_hopper` chooses between the two methods from the walls themselves.

Angles are to the image horizontal (rotate photographs so the exit line is horizontal,
as the lab does). The result is a :class:`clogkit.hopper.Hopper` in pixel lengths, with
the exit centre at the hopper-frame origin, and the :class:`clogkit.hopper.PixelFrame`
that maps it into the image.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from clogkit.errors import FitError, ParameterError
from clogkit.hopper import Hopper, PixelFrame


@dataclass(frozen=True)
class WallLine:
    """A straight wall edge in the image: a point on it and its unit direction."""

    x0: float
    y0: float
    ux: float
    uy: float

    @property
    def angle_deg(self) -> float:
        """Angle to the image horizontal, degrees in [0, 90]."""
        return math.degrees(math.atan2(abs(self.uy), abs(self.ux)))

    def point(self, s: float) -> np.ndarray:
        """The point at signed distance ``s`` along the line."""
        return np.array([self.x0 + s * self.ux, self.y0 + s * self.uy])

    def intersect(self, other: WallLine) -> np.ndarray:
        """Intersection point with another line."""
        a = np.array([[self.ux, -other.ux], [self.uy, -other.uy]])
        b = np.array([other.x0 - self.x0, other.y0 - self.y0])
        s, _ = np.linalg.solve(a, b)
        return self.point(s)


@dataclass(frozen=True, eq=False)
class OffsetFit:
    """A straight-line fit ``offset = a t + b`` of one edge's points: their positions
    ``t`` along the line (sorted) and residuals ``res``, px (:func:`offset_fit`).

    The edge points of one line (sub-pixel edges of profiles taken 1 px apart) have
    errors correlated over a few profiles (blur, texture); :attr:`n_eff` counts them as
    the independent points an AR(1) series of the residuals' lag-1 correlation is worth.
    """

    t: np.ndarray
    res: np.ndarray

    @property
    def n(self) -> int:
        return int(self.t.size)

    @property
    def sigma(self) -> float:
        """Residual standard deviation, px (two parameters fitted)."""
        return float(math.sqrt(np.sum(self.res**2) / max(self.n - 2, 1)))

    @property
    def n_eff(self) -> float:
        """Independent points the residuals are worth: n (1 - ρ) / (1 + ρ), ρ the lag-1
        correlation of neighbouring points (a gap of masked profiles breaks it), 0-0.95."""
        n = self.n
        rho = 0.0
        if n > 2:
            step = np.diff(self.t)
            near = step <= 1.5 * float(np.median(step))
            if near.sum() >= 5:
                r0, r1 = self.res[:-1][near], self.res[1:][near]
                den = math.sqrt(float(np.sum(r0**2) * np.sum(r1**2)))
                rho = float(np.sum(r0 * r1) / den) if den > 0 else 0.0
        rho = min(max(rho, 0.0), 0.95)
        return float(min(max(n * (1.0 - rho) / (1.0 + rho), 2.0), n))

    def se(self, t: float) -> float:
        """Standard error of the fitted offset at ``t``, px."""
        n = self.n
        sxx = max(float(np.sum((self.t - self.t.mean()) ** 2)), 1e-9)
        scale = n / self.n_eff  # variance inflation of correlated residuals
        var = self.sigma**2 * scale * (1.0 / n + (t - float(self.t.mean())) ** 2 / sxx)
        return float(math.sqrt(var))

    def departure(self, t: float, half: float) -> float:
        """How far (px) the edge within ``half`` of ``t`` departs from the line fitted to
        all of it, beyond what the points' own noise explains: the mean residual there,
        less (in quadrature) its expected size for noise alone, σ² (n / n_eff) / k for
        k points (0 with fewer than 5 points, or where noise explains it)."""
        near = np.abs(self.t - t) <= half
        k = int(near.sum())
        if k < 5:
            return 0.0
        mean = float(np.mean(self.res[near]))
        noise = self.sigma**2 * (self.n / self.n_eff) / k
        return float(math.sqrt(max(mean**2 - noise, 0.0)))


def offset_fit(t, offset, a: float, b: float) -> OffsetFit:
    """:class:`OffsetFit` of the points ``(t, offset)`` about the line ``a t + b``.

    Examples
    --------
    >>> t = np.arange(100.0)
    >>> noise = np.random.default_rng(0).normal(0.0, 0.1, t.size)
    >>> f = offset_fit(t, 0.5 + noise, 0.0, 0.5)
    >>> round(f.sigma, 2), f.n, bool(f.n_eff > 50)
    (0.1, 100, True)
    """
    t = np.asarray(t, dtype=float)
    order = np.argsort(t)
    t = t[order]
    return OffsetFit(t, np.asarray(offset, dtype=float)[order] - (a * t + b))


def corner_covariance(first: WallLine, se_first: float, second: WallLine, se_second: float):
    """Covariance (2 × 2, px²) of the intersection of two lines from their offsets' errors.

    Each line is known up to a shift along its normal with standard error ``se_*`` (px,
    at the intersection), independently of the other; the intersection moves by
    ``M^-1 (δ1, δ2)`` with ``M`` the two unit normals as rows.
    """
    m = np.array([[-first.uy, first.ux], [-second.uy, second.ux]], dtype=float)
    inv = np.linalg.inv(m)
    return inv @ np.diag([se_first**2, se_second**2]) @ inv.T


def width_error(cov_left, cov_right, left, right) -> float:
    """Standard error (px) of the distance between two points with covariances ``cov_*``
    (independent), along the line joining them; NaN if either is None."""
    if cov_left is None or cov_right is None:
        return float("nan")
    e = np.subtract(right, left).astype(float)
    norm = float(np.linalg.norm(e))
    if norm <= 0:
        return float("nan")
    e /= norm
    return float(math.sqrt(e @ cov_left @ e + e @ cov_right @ e))


@dataclass(frozen=True)
class HopperFit:
    """Detected hopper geometry.

    Attributes
    ----------
    hopper : Hopper
        Lengths in px; exit centre at the origin.
    pixel_frame : PixelFrame
        ``origin_px`` = exit centre in the image, ``px_per_unit = 1``, ``flow``.
    left_corner, right_corner : (float, float)
        Exit corners in the image, px.
    left_wall, right_wall : WallLine
        The fitted wall lines.
    flow_source : str
        ``"shape"`` or ``"given"``.
    w_err : float
        Standard error of the exit width, px (NaN where the method has no error model).
    geometry : str
        ``"auto"`` (fitted to the video) or ``"file"`` (read from a hopper file).
    """

    hopper: Hopper
    pixel_frame: PixelFrame
    left_corner: tuple[float, float]
    right_corner: tuple[float, float]
    left_wall: WallLine
    right_wall: WallLine
    flow_source: str = "shape"
    w_err: float = float("nan")
    geometry: str = "auto"

    @property
    def exit_width(self) -> float:
        """Exit width w, px."""
        return float(self.hopper.exit_width)

    @property
    def axis_tilt_deg(self) -> float:
        """Tilt of the funnel's symmetry axis from the image vertical, degrees.

        The axis is the bisector of the two wall lines (each oriented toward their
        apex); positive when it is turned counter-clockwise in the image (a camera
        rotated clockwise). For a symmetric hopper this is the camera's tilt against
        gravity, to the precision of the angles (0.02°), and each wall's angle to the
        hopper's own horizontal is ``left_angle_deg + tilt`` and ``right_angle_deg -
        tilt`` (flow down; the other signs for flow up); NaN if the walls are parallel.
        """
        try:
            apex = self.left_wall.intersect(self.right_wall)
        except np.linalg.LinAlgError:
            return float("nan")
        b = np.zeros(2)
        for ln, tip in ((self.left_wall, self.left_corner), (self.right_wall, self.right_corner)):
            u = np.array([ln.ux, ln.uy])
            if np.dot(apex - np.asarray(tip), u) < 0:
                u = -u
            b += u
        return float(math.degrees(math.atan2(math.copysign(1.0, b[1]) * b[0], abs(b[1]))))

    @property
    def exit_tilt_deg(self) -> float:
        """Angle of the tip-to-tip exit line to the image horizontal, degrees.

        Counter-clockwise positive (the right tip higher in the image). Independent of
        the walls' symmetry but only as precise as the tips over w (about 1° at w = 30
        px); agreeing with :attr:`axis_tilt_deg` it says the hopper is symmetric and the
        camera tilted.
        """
        (xl, yl), (xr, yr) = self.left_corner, self.right_corner
        return float(math.degrees(math.atan2(yl - yr, xr - xl)))

    def to_dict(self) -> dict:
        """Plain numbers for reports."""
        return {
            "exit_width_px": self.exit_width,
            "left_angle_deg": self.hopper.left_angle_deg,
            "right_angle_deg": self.hopper.right_angle_deg,
            "exit_x_px": self.pixel_frame.origin_px[0],
            "exit_y_px": self.pixel_frame.origin_px[1],
            "flow": self.pixel_frame.flow,
            "flow_source": self.flow_source,
            "w_err_px": self.w_err,
            "geometry": self.geometry,
            "left_tip_px": list(self.left_corner),
            "right_tip_px": list(self.right_corner),
            "axis_tilt_deg": self.axis_tilt_deg,
            "exit_tilt_deg": self.exit_tilt_deg,
        }


def static_image(frames, *, max_frames: int = 31) -> np.ndarray:
    """Median of up to ``max_frames`` frames spread evenly over a sequence (float32)."""
    n = len(frames)
    if n == 0:
        raise ParameterError("no frames")
    idx = np.unique(np.linspace(0, n - 1, min(n, max_frames)).round().astype(int))
    return _median_over_frames([np.asarray(frames[int(i)]) for i in idx])


#: Bytes of float32 frame rows stacked at a time by :func:`_median_over_frames`: the
#: median is taken band by band, so that a background of large frames does not hold all
#: of them as float32 at once (31 frames of 4K colour would be 3 GB).
MEDIAN_BAND_BYTES = 64 * 2**20


def _frame_median(stack: np.ndarray) -> np.ndarray:
    """Per-pixel median over the frames of a float32 stack (T, H, W[, 3]), nan skipped
    (nan where every frame is nan): ``np.nanmedian(stack, axis=0)``'s values, by
    :func:`clogkit.vision.kernels.frame_nanmedian`."""
    from clogkit.vision.kernels import frame_nanmedian

    flat = np.ascontiguousarray(stack, dtype=np.float32).reshape(len(stack), -1)
    return frame_nanmedian(flat).reshape(stack.shape[1:])


def _median_over_frames(images, covers=None) -> np.ndarray:
    """Per-pixel median (float32) over ``images`` (equal shapes), leaving out of image k
    the pixels where ``covers[k]`` is true; a pixel covered in every image takes the
    median of all of them. Computed in bands of rows (:data:`MEDIAN_BAND_BYTES`)."""
    shape = images[0].shape
    out = np.empty(shape, np.float32)
    row_bytes = 4 * len(images) * int(np.prod(shape[1:]))
    band = max(1, MEDIAN_BAND_BYTES // max(row_bytes, 1))
    for r0 in range(0, shape[0], band):
        rows = slice(r0, min(shape[0], r0 + band))
        stack = np.empty((len(images), rows.stop - r0, *shape[1:]), np.float32)
        for k, im in enumerate(images):
            stack[k] = im[rows]  # one copy, converted as it is written
        if covers is None:
            out[rows] = _frame_median(stack)
            continue
        cover = [c[rows] for c in covers]
        always = np.logical_and.reduce(cover)
        plain = _frame_median(stack[:, always])
        for k, covered in enumerate(cover):
            stack[k][covered] = np.nan
        part = _frame_median(stack)
        part[always] = plain
        out[rows] = part
    return out


def masked_static_image(
    frames,
    detections: pd.DataFrame | None,
    *,
    max_frames: int = 31,
    pad: float = 3.0,
    indices=None,
) -> np.ndarray:
    """Per-pixel median over frames of only the pixels no detected particle covers.

    A clogged pile stays over the exit corners in most frames, so the plain median
    (:func:`static_image`) still shows it there; masking each frame's detected particles
    (disks of radius + ``pad`` px) first leaves, at every pixel, the frames in which it
    shows the empty chamber (the first frames show the pile high up in the box, the
    last frames of a drained trial the empty hopper). Pixels covered in every sampled
    frame keep the plain median.

    Parameters
    ----------
    frames : sequence of ndarray
    detections : pandas.DataFrame or None
        ``frame, x, y, r`` of the video's detections (px); None: the plain median.
    max_frames : int
        Frames sampled evenly over the sequence.
    pad : float
        Extra radius of each masked disk, px (blur and detection error).
    indices : sequence of int, optional
        Frames to use (default: all); at most ``max_frames`` of them, evenly spread.

    Returns
    -------
    ndarray
        float32, the frames' shape.
    """
    pool = np.arange(len(frames)) if indices is None else np.unique(np.asarray(indices, int))
    n = len(pool)
    if n == 0:
        raise ParameterError("no frames")
    idx = pool[np.unique(np.linspace(0, n - 1, min(n, max_frames)).round().astype(int))]
    images = [np.asarray(frames[int(i)]) for i in idx]
    if detections is None or len(detections) == 0:
        return _median_over_frames(images)
    by_frame = dict(tuple(detections.groupby("frame")))
    shape = images[0].shape[:2]
    covers = [particle_mask(shape, by_frame.get(int(i)), pad=pad) for i in idx]
    return _median_over_frames(images, covers)


def exit_clear_frames(
    detections: pd.DataFrame,
    fit: HopperFit,
    n_frames: int,
    *,
    reach: float,
    wide: float | None = None,
) -> np.ndarray:
    """The frames whose exit corners are freest of detected particles.

    Frames in which no detection comes within ``reach`` px of either corner, and of
    those the ones with the fewest detections within ``wide`` px (default
    ``3 * reach``): in them the corners and the walls near them show the empty chamber
    (the pile still high up, or the hopper drained), so a background of them alone is
    not biased by particles the detector missed or only partly masked.
    """
    wide = 3.0 * reach if wide is None else float(wide)
    frames = np.arange(n_frames)
    if len(detections) == 0:
        return frames
    corners = np.array([fit.left_corner, fit.right_corner])
    xy = detections[["x", "y"]].to_numpy(dtype=float)
    r = detections["r"].to_numpy(dtype=float)
    dist = (
        np.min(
            np.hypot(xy[:, None, 0] - corners[None, :, 0], xy[:, None, 1] - corners[None, :, 1]),
            axis=1,
        )
        - r
    )
    f = detections["frame"].to_numpy().astype(np.int64)
    ok = (f >= 0) & (f < n_frames)
    close = np.bincount(f[ok & (dist < reach)], minlength=n_frames)[:n_frames]
    near = np.bincount(f[ok & (dist < wide)], minlength=n_frames)[:n_frames]
    clear = frames[close == 0]
    if clear.size == 0:
        return clear
    return clear[near[clear] == near[clear].min()]


def _grey(image: np.ndarray) -> np.ndarray:
    img = np.asarray(image, dtype=np.float32)
    if img.ndim == 3:
        img = img[..., :3] @ np.array([0.299, 0.587, 0.114], dtype=np.float32)
    if img.max() > 1.5:
        img = img / 255.0
    return np.ascontiguousarray(img, dtype=np.float32)


def particle_mask(shape, detections: pd.DataFrame | None, *, pad: float = 3.0) -> np.ndarray:
    """Boolean mask of the detected particles' disks (radius + ``pad``)."""
    import cv2

    mask = np.zeros(shape[:2], dtype=np.uint8)
    if detections is not None:
        for x, y, r in detections[["x", "y", "r"]].to_numpy():
            cv2.circle(mask, (int(round(x)), int(round(y))), int(math.ceil(r + pad)), 1, -1)
    return mask.astype(bool)


def _hough_walls(edges: np.ndarray, *, num_peaks=12, min_distance=9, min_angle=8):
    from skimage.transform import hough_line

    from clogkit.vision.hough import hough_line_peaks

    # line normal angle theta: a line at angle a to the horizontal has normal a ± 90°
    thetas = np.deg2rad(np.concatenate([np.arange(-78, -11.9, 0.25), np.arange(12, 78.1, 0.25)]))
    hspace, angles, dists = hough_line(edges, theta=thetas)
    acc, ang, dist = hough_line_peaks(
        hspace, angles, dists, num_peaks=num_peaks, min_distance=min_distance, min_angle=min_angle
    )
    lines = []
    for votes, theta, rho in zip(acc, ang, dist):
        # points with x cos t + y sin t = rho; direction (-sin t, cos t)
        ux, uy = -math.sin(theta), math.cos(theta)
        x0, y0 = rho * math.cos(theta), rho * math.sin(theta)
        lines.append((int(votes), WallLine(x0, y0, ux, uy)))
    return lines


def _hopper_from_tips(tips, left, right, shape, used_flow, *, what: str):
    """The Hopper and pixel frame of two exit points (left, right) on two wall lines.

    The exit is the segment between the points; the funnel height is the farthest visible
    wall point from the exit line. ``what`` names the points in the errors ("corners" or
    "tips").
    """
    (xl, yl), (xr, yr) = tips
    if xr <= xl:
        raise FitError(f"no hopper in view: the wall {what} are crossed")
    width = float(math.hypot(xr - xl, yr - yl))
    if width > 0.6 * shape[1]:
        raise FitError("no hopper in view: the 'exit' found is most of the image wide")
    cx, cy = 0.5 * (xl + xr), 0.5 * (yl + yr)
    heights = []
    for ln in (left, right):
        lo, hi = _clip_extent(ln, shape)
        for sv in (lo, hi):
            heights.append(abs(ln.point(sv)[1] - cy))
    funnel = max(max(heights), 1.0)
    hopper = Hopper(
        exit_width=width,
        wall_angle_deg=left.angle_deg,
        right_wall_angle_deg=right.angle_deg,
        funnel_height=funnel,
    )
    frame = PixelFrame(origin_px=(float(cx), float(cy)), px_per_unit=1.0, flow=used_flow)
    return hopper, frame


def _clip_extent(line: WallLine, shape) -> tuple[float, float]:
    """Range of s for which the line lies inside the image."""
    h, w = shape
    lo, hi = -np.inf, np.inf
    for p0, u, size in ((line.x0, line.ux, w), (line.y0, line.uy, h)):
        if abs(u) < 1e-12:
            if not (0 <= p0 <= size - 1):
                return 0.0, 0.0
            continue
        a, b = (0 - p0) / u, (size - 1 - p0) / u
        lo, hi = max(lo, min(a, b)), min(hi, max(a, b))
    return float(lo), float(hi)


def _refine_line(img, line: WallLine, mask, shape, *, half_width: float = 5.0) -> WallLine:
    from clogkit.vision.kernels import line_profile_edges

    lo, hi = _clip_extent(line, shape)
    s = np.arange(lo + 2, hi - 2, 1.0)
    nx, ny = -line.uy, line.ux
    current = line
    for _ in range(3):
        off, slope = line_profile_edges(
            img,
            current.x0,
            current.y0,
            current.ux,
            current.uy,
            nx,
            ny,
            s,
            -half_width,
            half_width,
            0.25,
        )
        ok = np.isfinite(off)
        # a profile that crosses a particle is not a clean wall edge
        for o in np.linspace(-half_width, half_width, 11):
            pts = np.column_stack(
                [current.x0 + s * current.ux + o * nx, current.y0 + s * current.uy + o * ny]
            )
            ij = np.clip(np.rint(pts).astype(int), 0, [shape[1] - 1, shape[0] - 1])
            ok &= ~mask[ij[:, 1], ij[:, 0]]
        if ok.sum() < 10:
            raise FitError("a wall line has too few clean edge points")
        # keep the dominant edge sign (the wall's own edge)
        sign = np.sign(np.median(slope[ok]))
        ok &= np.sign(slope) == sign
        ok &= np.abs(slope) > 0.3 * np.median(np.abs(slope[ok]))
        for _ in range(4):
            a, b = np.polyfit(s[ok], off[ok], 1)
            res = off - (a * s + b)
            mad = 1.4826 * np.median(np.abs(res[ok])) + 1e-3
            ok &= np.abs(res) < max(3 * mad, 0.5)
        a, b = np.polyfit(s[ok], off[ok], 1)
        # new line: points (s, a s + b) in the (u, n) frame of the current line
        p0 = np.array([current.x0 + b * nx, current.y0 + b * ny])
        d = np.array([current.ux + a * nx, current.uy + a * ny])
        d /= np.linalg.norm(d)
        current = WallLine(float(p0[0]), float(p0[1]), float(d[0]), float(d[1]))
        nx, ny = -current.uy, current.ux
        if abs(a) < 1e-5 and abs(b) < 1e-3:
            break
    return current


def _refine_line_material(
    img, line: WallLine, material_normal, shape, *, reach: float = 6.0, step: float = 0.25
) -> tuple[WallLine, OffsetFit]:
    """Refine a wall line from the edge of its uniform material side.

    Along profiles across the line, going from inside the material toward the chamber,
    the wall edge is where the intensity first departs from the material's own level by
    half the typical material-to-chamber step. Particles pressed against the wall only
    change what lies beyond that point, so no masking is needed. Returns the line and
    its last fit's :class:`OffsetFit` (offsets along the normal, against s on the line).
    """
    from clogkit.vision.kernels import sample_points

    current = line
    for _ in range(3):
        n = np.asarray(material_normal, dtype=float)
        lo, hi = _clip_extent(current, shape)
        s = np.arange(lo + reach, hi - reach, 1.0)
        t = np.arange(reach, -reach - step / 2, -step)  # from material to chamber
        px = current.x0 + s[:, None] * current.ux + t[None, :] * n[0]
        py = current.y0 + s[:, None] * current.uy + t[None, :] * n[1]
        v = sample_points(
            img, np.ascontiguousarray(px.ravel()), np.ascontiguousarray(py.ravel())
        ).reshape(px.shape)
        rows = np.isfinite(v).all(axis=1)
        v, s_ok = v[rows], s[rows]
        if len(s_ok) < 20:
            raise FitError("a wall line runs out of the image")
        k = max(3, int(2.0 / step))
        material = np.median(v[:, :k], axis=1)
        chamber_end = np.median(v[:, -k:], axis=1)
        # the levels of material and chamber from the profiles that cross a clear step:
        # the candidate line runs on past the wall's ends (chamber or material on both
        # sides), and where that is half the line a median over all profiles sits
        # between the two levels and flips with sub-pixel moves of the line
        step_size = np.abs(material - chamber_end)
        crossing = step_size > 0.5 * np.percentile(step_size, 90)
        mat_level = np.median(material[crossing])
        chamber = np.median(chamber_end[crossing])
        # profiles whose material end is not material (beyond the corner, outside the wall)
        good = np.abs(material - mat_level) < 0.25 * abs(chamber - mat_level) + 0.01
        # half of each profile's own step (the chamber side differs: background, rims...),
        # read where the edge's blur has reached the chamber's level: 2.5 blur widths from
        # the edge, at least 3 px (the median profile's 25-75 % width is 1.35 sigma)
        far = v[:, int(np.argmin(np.abs(t + _chamber_reach(v[crossing], t, mat_level, chamber))))]
        local = np.abs(far - material)
        good &= local > 0.3 * abs(chamber - mat_level)
        thr = (0.5 * local)[:, None]
        dev = np.abs(v - material[:, None])
        crossed = dev > thr
        first = np.argmax(crossed, axis=1)
        good &= crossed.any(axis=1) & (first > 0)
        i = np.flatnonzero(good)
        f = first[i]
        d0, d1 = dev[i, f - 1], dev[i, f]
        frac = np.where(d1 > d0, (thr[i, 0] - d0) / np.maximum(d1 - d0, 1e-9), 0.0)
        edge_t = t[f - 1] - frac * step
        ss = s_ok[i]
        if ss.size < 20:
            raise FitError("a wall has too few clean edge points")
        ok = np.ones(ss.size, dtype=bool)
        for _ in range(5):
            a, b = np.polyfit(ss[ok], edge_t[ok], 1)
            res = edge_t - (a * ss + b)
            mad = 1.4826 * np.median(np.abs(res[ok])) + 1e-3
            ok = np.abs(res) < max(3 * mad, 0.3)
        # a wall is one straight edge: along most of the stretch where the line crosses
        # a clear material/chamber step, and along a fair part of the line in the image
        # (a pile resting on a wall in every frame hides the rest of it)
        if ok.sum() < max(20, 0.5 * crossing.sum(), 0.15 * len(s)):
            raise FitError("no straight wall edge along the candidate line")
        a, b = np.polyfit(ss[ok], edge_t[ok], 1)
        stats = offset_fit(ss[ok], edge_t[ok], a, b)
        p0 = np.array([current.x0 + b * n[0], current.y0 + b * n[1]])
        d = np.array([current.ux + a * n[0], current.uy + a * n[1]])
        d /= np.linalg.norm(d)
        current = WallLine(float(p0[0]), float(p0[1]), float(d[0]), float(d[1]))
        # keep the normal on the material side of the new direction
        nn = np.array([-current.uy, current.ux])
        material_normal = nn if np.dot(nn, n) > 0 else -nn
        if abs(a) < 1e-5 and abs(b) < 1e-3:
            break
    return current, stats


def _chamber_reach(profiles, t, material: float, chamber: float, *, floor: float = 3.0) -> float:
    """How far into the chamber (px) from the line a wall profile has reached the
    chamber's level: 2.5 blur sigmas (from the 25-75 % width of the median of
    ``profiles``, sampled at ``t``, positive into the material), at least ``floor`` and
    at most the profiles' reach less 1 px (a particle resting on the wall changes a
    profile within a few px of it: the nearer, the safer, once the blur allows)."""
    if len(profiles) < 5 or chamber == material:
        return floor
    q = (np.median(profiles, axis=0) - material) / (chamber - material)  # 0 -> 1 along t
    order = np.argsort(-t)  # material (t > 0) to chamber (t < 0)
    tt, qq = -t[order], np.maximum.accumulate(np.clip(q[order], 0.0, 1.0))
    if qq[-1] < 0.75 or qq[0] > 0.25:
        return floor
    t25, t75 = np.interp([0.25, 0.75], qq + 1e-9 * np.arange(qq.size), tt)
    sigma = (t75 - t25) / 1.349
    reach = -float(t.min()) - 1.0
    return float(min(max(floor, 2.5 * sigma), reach))


def _corner(
    img, line: WallLine, toward_apex: float, material_normal, shape, offsets=(2.5, 5.0)
) -> float:
    """Position s along ``line`` where the wall material ends (the exit corner)."""
    from clogkit.vision.kernels import sample_points

    lo, hi = _clip_extent(line, shape)
    s = np.arange(lo + 1, hi - 1, 0.25)
    ends = []
    for o in offsets:
        xs = line.x0 + s * line.ux + o * material_normal[0]
        ys = line.y0 + s * line.uy + o * material_normal[1]
        v = sample_points(img, np.ascontiguousarray(xs), np.ascontiguousarray(ys))
        ok = np.isfinite(v)
        ss, vv = s[ok], v[ok]
        if ss.size < 20:
            raise FitError("the wall runs out of the image")
        # order along the wall toward the apex
        order = np.argsort(toward_apex * ss)
        ss, vv = ss[order], vv[order]
        k = max(8, ss.size // 10)
        # material level: median of the far part; open level: beyond the corner
        material = np.median(vv[: ss.size // 3])
        # find the first place where the value departs from the material level for good
        from scipy.ndimage import median_filter

        sm = median_filter(vv, size=9, mode="nearest")
        dev = np.abs(sm - material)
        # the open region beyond the corner may hold falling particles: take a typical
        # departure of its values from the material level
        jump = float(np.percentile(np.abs(vv[-max(k, ss.size // 4) :] - material), 75))
        if jump < 0.03:
            raise FitError("no exit corner found along a wall (the wall reaches the image edge)")
        half = 0.5 * jump
        above = np.flatnonzero(dev > half)
        # first crossing after which it stays departed for a while
        crossing = None
        for i in above:
            if np.all(dev[i : min(i + 6, dev.size)] > half):
                crossing = i
                break
        if crossing is None or crossing == 0:
            raise FitError("no exit corner found along a wall")
        # sub-sample interpolation of the half-level crossing
        d0, d1 = dev[crossing - 1], dev[crossing]
        frac = (half - d0) / (d1 - d0) if d1 != d0 else 0.0
        ends.append(ss[crossing - 1] + frac * (ss[crossing] - ss[crossing - 1]))
    ends = np.asarray(ends)
    o = np.asarray(offsets)
    _, intercept = np.polyfit(o, ends, 1)
    return float(intercept)


def _underside_corner(
    img, wall: WallLine, corner: np.ndarray, outward: float, mask, shape, *, span: float = 80.0
):
    """Refine an exit corner as the wall line's intersection with the underside edge.

    The underside is the edge of the wall material that runs outward from the corner
    (near-horizontal, as hopper blocks are cut); it is fitted from vertical profiles.
    Returns ``(point, underside, stats)`` (the underside's :class:`OffsetFit`, vertical
    offsets against image x), or None.
    """
    from clogkit.vision.kernels import line_profile_edges

    s = corner[0] + outward * np.arange(6.0, span, 1.0)
    s = s[(s > 1) & (s < shape[1] - 2)]
    if s.size < 12:
        return None
    off, slope = line_profile_edges(
        img, 0.0, float(corner[1]), 1.0, 0.0, 0.0, 1.0, s, -8.0, 8.0, 0.25
    )
    ok = np.isfinite(off)
    for o in (-8.0, -4.0, 0.0, 4.0, 8.0):
        ij = np.clip(
            np.rint(np.column_stack([s, np.full(s.size, corner[1] + o)])).astype(int),
            0,
            [shape[1] - 1, shape[0] - 1],
        )
        ok &= ~mask[ij[:, 1], ij[:, 0]]
    if ok.sum() < 12:
        return None
    sign = np.sign(np.median(slope[ok]))
    ok &= (np.sign(slope) == sign) & (np.abs(slope) > 0.3 * np.median(np.abs(slope[ok])))
    for _ in range(3):
        if ok.sum() < 12:
            return None
        a, b = np.polyfit(s[ok], off[ok], 1)
        res = off - (a * s + b)
        mad = 1.4826 * np.median(np.abs(res[ok])) + 1e-3
        ok &= np.abs(res) < max(3 * mad, 0.4)
    if ok.sum() < 12 or abs(a) > 0.2:
        return None
    a, b = np.polyfit(s[ok], off[ok], 1)
    stats = offset_fit(s[ok], off[ok], a, b)
    d = np.array([1.0, a]) / math.hypot(1.0, a)
    under = WallLine(0.0, float(corner[1] + b), float(d[0]), float(d[1]))
    point = wall.intersect(under)
    if np.hypot(*(point - corner)) > 12.0:
        return None
    return point, under, stats


def _underside_line(img, edges, wall: WallLine, apex, outward: float, shape):
    """The near-horizontal edge of the wall material outward of the exit (its underside).

    Found by a Hough transform of the edges in the band of heights between the apex and
    the wall, restricted to the material's side of the exit, then refined from vertical
    profiles. Returns ``(line, stats)``: a WallLine (through x = 0) and its
    :class:`OffsetFit` (vertical offsets against image x; None where the line was not
    refined), or None.
    """
    from skimage.transform import hough_line

    from clogkit.vision.hough import hough_line_peaks

    h, w = shape
    # columns outward of the apex, beyond where falling particles pass
    x_apex = float(apex[0])
    cols = np.arange(w)
    side = (cols - x_apex) * outward > 0
    sub = edges.copy()
    sub[:, ~side] = False
    thetas = np.deg2rad(np.concatenate([np.arange(-90, -79.9, 0.25), np.arange(80, 90, 0.25)]))
    hspace, angles, dists = hough_line(sub, theta=thetas)
    acc, ang, dist = hough_line_peaks(hspace, angles, dists, num_peaks=8, min_distance=5)
    best = None
    for votes, theta, rho in zip(acc, ang, dist):
        ux, uy = -math.sin(theta), math.cos(theta)
        line = WallLine(rho * math.cos(theta), rho * math.sin(theta), ux, uy)
        try:
            corner = wall.intersect(line)
        except np.linalg.LinAlgError:
            continue
        # the underside must meet the wall near the apex end (within the image)
        if not (0 <= corner[0] < w and 0 <= corner[1] < h):
            continue
        if abs(corner[1] - apex[1]) > 0.5 * h:
            continue
        score = votes
        if best is None or score > best[0]:
            best = (score, line, corner)
    if best is None:
        return None
    _, line, corner = best
    unrefined = (line, None)
    # refine from vertical profiles outward of the corner
    xs = corner[0] + outward * np.arange(6.0, 0.45 * w, 1.0)
    xs = xs[(xs > 2) & (xs < w - 3)]
    if xs.size < 12:
        return unrefined
    y_at = corner[1] + (xs - corner[0]) * (line.uy / line.ux if abs(line.ux) > 1e-9 else 0.0)
    from clogkit.vision.kernels import sample_points

    ts = np.arange(-4.0, 4.01, 0.25)
    px = np.repeat(xs, ts.size)
    py = (y_at[:, None] + ts[None, :]).ravel()
    v = sample_points(img, np.ascontiguousarray(px), np.ascontiguousarray(py)).reshape(
        xs.size, ts.size
    )
    # the edge is where each column's profile crosses half-way between its two levels
    # (linear interpolation between samples; the peak of a derivative would snap to
    # pixel rows, a quarter pixel off when the edge lies on a row of pixel centres)
    ok = np.isfinite(v).all(axis=1)
    if ok.sum() < 12:
        return unrefined
    vv = np.where(np.isfinite(v), v, 0.0)
    k = 4
    lo_level = np.median(vv[:, :k], axis=1)
    hi_level = np.median(vv[:, -k:], axis=1)
    step = hi_level - lo_level
    ok &= np.abs(step) > 0.5 * np.median(np.abs(step[ok]))
    mid = 0.5 * (lo_level + hi_level)
    above = (vv - mid[:, None]) * np.sign(step)[:, None] > 0
    first = np.argmax(above, axis=1)
    ok &= above.any(axis=1) & (first > 0)
    rows = np.arange(xs.size)
    f = np.clip(first, 1, ts.size - 1)
    v0, v1 = vv[rows, f - 1], vv[rows, f]
    frac = np.where(v1 != v0, (mid - v0) / np.where(v1 != v0, v1 - v0, 1.0), 0.0)
    off = ts[f - 1] + np.clip(frac, 0.0, 1.0) * (ts[1] - ts[0])
    for _ in range(4):
        if ok.sum() < 12:
            return unrefined
        p1, p0 = np.polyfit(xs[ok], y_at[ok] + off[ok], 1)
        res = (y_at + off) - (p1 * xs + p0)
        mad = 1.4826 * np.median(np.abs(res[ok])) + 1e-3
        ok &= np.abs(res) < max(3 * mad, 0.4)
    p1, p0 = np.polyfit(xs[ok], (y_at + off)[ok], 1)
    stats = offset_fit(xs[ok], (y_at + off)[ok], p1, p0)
    d = np.array([1.0, p1]) / math.hypot(1.0, p1)
    return WallLine(0.0, float(p0), float(d[0]), float(d[1])), stats


def _fit_corner_search(
    image: np.ndarray,
    *,
    detections: pd.DataFrame | None = None,
    flow: str = "auto",
) -> HopperFit:
    """Find the hopper's walls, exit and flow direction in a (static) image.

    Parameters
    ----------
    image : ndarray
        Grey or RGB image of the hopper (uint8 or float), e.g. :func:`static_image`.
    detections : pandas.DataFrame, optional
        Particles visible in ``image`` (``x, y, r``), masked out before line finding.
    flow : {"auto", "up", "down"}
        Image direction of the flow; ``"auto"`` takes it from the funnel's shape.

    Returns
    -------
    HopperFit

    Raises
    ------
    FitError
        If no pair of converging walls with an exit can be found (no hopper in view).
    """
    import cv2

    if flow not in ("auto", "up", "down"):
        raise ParameterError(f"flow must be auto, up or down, got {flow!r}")
    img = _grey(image)
    shape = img.shape
    smooth = cv2.GaussianBlur(img, (0, 0), 1.0)
    mask = particle_mask(shape, detections, pad=3.0)
    u8 = np.clip(smooth * 255, 0, 255).astype(np.uint8)
    edges = cv2.Canny(u8, 20, 50, L2gradient=True) > 0
    edges &= ~mask
    lines = _hough_walls(edges)
    pos = [(v, ln) for v, ln in lines if ln.ux * ln.uy > 0]  # image slope dy/dx > 0
    neg = [(v, ln) for v, ln in lines if ln.ux * ln.uy < 0]
    if not pos or not neg:
        raise FitError("no hopper in view: two inclined walls were not found")
    min_votes = 0.06 * min(shape)
    pos = [p for p in pos if p[0] >= min_votes]
    neg = [p for p in neg if p[0] >= min_votes]
    if not pos or not neg:
        raise FitError("no hopper in view: the inclined edges are too short to be walls")
    wall_a = _refine_line(smooth, max(pos, key=lambda t: t[0])[1], mask, shape)
    wall_b = _refine_line(smooth, max(neg, key=lambda t: t[0])[1], mask, shape)
    apex = wall_a.intersect(wall_b)
    # centre of the visible part of each wall
    mids = []
    for ln in (wall_a, wall_b):
        lo, hi = _clip_extent(ln, shape)
        mids.append(ln.point(0.5 * (lo + hi)))
    mid = 0.5 * (mids[0] + mids[1])
    shape_flow = "down" if apex[1] > mid[1] else "up"
    used_flow = shape_flow if flow == "auto" else flow
    # left/right in the image: slope dy/dx > 0 is the left wall when the exit is below
    left, right = (wall_a, wall_b) if shape_flow == "down" else (wall_b, wall_a)

    def material_side(ln, other):
        n = np.array([-ln.uy, ln.ux])
        other_mid = other.point(0.5 * sum(_clip_extent(other, shape)))
        return -n if np.dot(other_mid - np.array([ln.x0, ln.y0]), n) > 0 else n

    left_n, right_n = material_side(left, right), material_side(right, left)
    left, left_stats = _refine_line_material(smooth, left, left_n, shape)
    right, right_stats = _refine_line_material(smooth, right, right_n, shape)
    apex = left.intersect(right)
    corners, covs = [], []
    for ln, other, ln_stats in ((left, right, left_stats), (right, left, right_stats)):
        lo, hi = _clip_extent(ln, shape)
        s_apex = float(np.dot(apex - np.array([ln.x0, ln.y0]), [ln.ux, ln.uy]))
        toward = 1.0 if s_apex > 0.5 * (lo + hi) else -1.0
        n = material_side(ln, other)
        outward = -1.0 if ln is left else 1.0
        found = _underside_line(smooth, edges, ln, apex, outward, shape)
        corner = under = under_stats = None
        if found is not None:
            under, under_stats = found
            corner = ln.intersect(under)
        if corner is None:
            s_c = _corner(smooth, ln, toward, n, shape)
            corner = ln.point(s_c)
            refined = _underside_corner(smooth, ln, corner, outward, mask, shape)
            if refined is not None:
                corner, under, under_stats = refined
        corners.append(corner)
        covs.append(_corner_cov(ln, ln_stats, under, under_stats, corner))
    hopper, frame = _hopper_from_tips(corners, left, right, shape, used_flow, what="corners")
    (xl, yl), (xr, yr) = corners
    return HopperFit(
        hopper=hopper,
        pixel_frame=frame,
        left_corner=(float(xl), float(yl)),
        right_corner=(float(xr), float(yr)),
        left_wall=left,
        right_wall=right,
        flow_source="shape" if flow == "auto" else "given",
        w_err=width_error(covs[0], covs[1], corners[0], corners[1]),
    )


#: Stretch of each edge either side of an exit corner (px) whose departure from its
#: line enters the corner search's ``w_err`` as a model check.
CORNER_REACH = 20.0


def _corner_cov(wall: WallLine, wall_stats, under, under_stats, corner):
    """Covariance of a corner found as ``wall`` ∩ ``under`` from the two line fits'
    offset errors at the corner; None where the corner has no such error (the underside
    not refined, or the corner found as the material's end alone)."""
    if under is None or under_stats is None or wall_stats is None:
        return None
    corner = np.asarray(corner, dtype=float)
    s_c = float(np.dot(corner - np.array([wall.x0, wall.y0]), [wall.ux, wall.uy]))
    # the line's error at the corner, and (a model check) how far the edge within
    # CORNER_REACH of the corner departs from the line fitted to the whole wall: a
    # rounded or chipped corner, or particles left in a median image near the exit
    se_wall = math.hypot(wall_stats.se(s_c), wall_stats.departure(s_c, CORNER_REACH))
    # the underside's offsets are vertical, against x: along its normal, times cos(slope)
    x_c = float(corner[0])
    se_under = math.hypot(under_stats.se(x_c), under_stats.departure(x_c, CORNER_REACH))
    return corner_covariance(wall, se_wall, under, se_under * abs(under.ux))


def _sample_grid(img, line: WallLine, normal, s, offsets) -> np.ndarray:
    """Bilinear samples at ``line(s) + offset * normal``: array ``(len(s), len(offsets))``."""
    from clogkit.vision.kernels import sample_points

    s = np.asarray(s, dtype=float)
    o = np.asarray(offsets, dtype=float)
    xs = line.x0 + s[:, None] * line.ux + o[None, :] * normal[0]
    ys = line.y0 + s[:, None] * line.uy + o[None, :] * normal[1]
    v = sample_points(img, np.ascontiguousarray(xs.ravel()), np.ascontiguousarray(ys.ravel()))
    return v.reshape(s.size, o.size)


def _robust_line_fit(s, off, *, floor: float = 0.15):
    """Straight-line fit ``off = a s + b`` with iterative 3-MAD trimming.

    Returns ``(a, b, kept, sigma_b)``: slope, intercept, mask of inliers and the
    standard error of the offset at the inliers' mean s (px).
    """
    ok = np.isfinite(off)
    a = b = 0.0
    for _ in range(6):
        if ok.sum() < 8:
            raise FitError("a wall has too few clean edge points")
        a, b = np.polyfit(s[ok], off[ok], 1)
        res = off - (a * s + b)
        mad = 1.4826 * np.median(np.abs(res[ok])) + 1e-3
        new = np.isfinite(off) & (np.abs(res) < max(3.0 * mad, floor))
        if np.array_equal(new, ok):
            break
        ok = new
    res = (off - (a * s + b))[ok]
    sigma = float(np.std(res, ddof=2) / math.sqrt(ok.sum())) if ok.sum() > 2 else float("nan")
    return float(a), float(b), ok, sigma


def _edge_offsets(img, line: WallLine, chamber_n, s, *, half: float, sign: float):
    """Per-s offset (along ``chamber_n``) of the wall's inner edge, sub-pixel.

    On each profile across the line (from the plate side, negative offsets, to the
    chamber side), the edge is the local maximum of the intensity derivative of the
    wall's sign (``sign``: +1 when the chamber is brighter than the plate) *nearest the
    chamber* among those at least half as strong as the profile's strongest: a glare
    line inside the plate or a second edge (the outer face of a thin line, which has
    the other sign) is not taken for it. NaN where the profile has no such edge.
    """
    step = 0.25
    o = np.arange(-half, half + 1e-9, step)
    v = _sample_grid(img, line, chamber_n, s, o)
    g = sign * np.gradient(v, step, axis=1)
    out = np.full(s.size, np.nan)
    strength = np.full(s.size, np.nan)
    finite = np.isfinite(g).all(axis=1)
    for i in np.flatnonzero(finite):
        gi = g[i]
        top = gi.max()
        if not top > 0:
            continue
        peaks = np.flatnonzero(
            (gi[1:-1] >= gi[:-2]) & (gi[1:-1] > gi[2:]) & (gi[1:-1] >= 0.5 * top)
        )
        if peaks.size == 0:
            continue
        k = int(peaks[-1]) + 1  # nearest the chamber (largest offset)
        y0, y1, y2 = gi[k - 1], gi[k], gi[k + 1]
        den = y0 - 2 * y1 + y2
        frac = 0.5 * (y0 - y2) / den if den < 0 else 0.0
        out[i] = o[k] + np.clip(frac, -0.5, 0.5) * step
        strength[i] = y1
    return out, strength


def _refine_wall(img, line: WallLine, chamber_n, shape, mask, *, reach: float):
    """Sub-pixel inner edge of a wall: line, chamber normal, sign and fit statistics."""
    lo, hi = _clip_extent(line, shape)
    s = np.arange(lo + 2.0, hi - 2.0, 1.0)
    if s.size < 16:
        raise FitError("a wall line runs out of the image")
    n = np.asarray(chamber_n, dtype=float)
    # the wall's sign: the plate side against the chamber side of the median profile
    prof = np.nanmedian(_sample_grid(img, line, n, s, np.arange(-6.0, 6.01, 0.5)), axis=0)
    chamber_level = np.median(prof[-4:])
    dev = prof[:13] - chamber_level  # plate side and the line itself
    sign = -1.0 if dev[np.argmax(np.abs(dev))] > 0 else 1.0  # +1: chamber brighter
    current = line
    half = reach
    sigma_b = float("nan")
    for _ in range(4):
        off, strength = _edge_offsets(img, current, n, s, half=half, sign=sign)
        # an edge point whose profile crosses a detected particle is not the wall's
        pts = np.column_stack([current.x0 + s * current.ux, current.y0 + s * current.uy])
        ij = np.clip(np.rint(pts).astype(int), 0, [shape[1] - 1, shape[0] - 1])
        off[mask[ij[:, 1], ij[:, 0]]] = np.nan
        # weak edge points (beyond the tip, across the exit) are not the wall's edge
        if np.isfinite(strength).sum() < 8:
            raise FitError("no straight wall edge along the candidate line")
        typical = np.nanmedian(strength[np.isfinite(off)])
        off[~(strength > 0.4 * typical)] = np.nan
        a, b, ok, sigma_b = _robust_line_fit(s, off)
        p0 = np.array([current.x0, current.y0]) + b * n
        d = np.array([current.ux, current.uy]) + a * n
        d /= np.linalg.norm(d)
        current = WallLine(float(p0[0]), float(p0[1]), float(d[0]), float(d[1]))
        nn = np.array([-current.uy, current.ux])
        n = nn if np.dot(nn, n) > 0 else -nn
        half = min(half, 2.5)
        if abs(a) < 1e-5 and abs(b) < 1e-3:
            break
    kept = s[ok]
    return current, n, sign, {"s_kept": kept, "sigma_offset": sigma_b, "n_edge": int(ok.sum())}


def _plate_thickness(img, line: WallLine, chamber_n, s_wall, *, reach: float = 60.0):
    """Thickness of the plate behind the inner edge, px, and whether it is a plate.

    The plate's level is the median profile's largest departure from the chamber's
    within 4 px of the edge (a glare line along the face departs less); on each profile
    the plate ends where it is back half-way to the chamber's level. A *plate* is a band
    with a parallel outer face: that end found on most profiles, at the same depth
    (robust spread under 1.5 px). A wall block's material ends where its underside or
    the image does, at a depth that changes along the wall.

    Returns
    -------
    thickness : float
        Median depth of the material's end, px (``reach`` if it reaches that far).
    is_plate : bool
    """
    o = -np.arange(0.5, reach, 0.5)
    prof = _sample_grid(img, line, chamber_n, s_wall, o)
    chamber = np.nanmedian(_sample_grid(img, line, chamber_n, s_wall, [4.0, 5.0, 6.0]))
    med = np.nanmedian(prof, axis=0)
    near = np.abs(o) <= 4.0
    k = int(np.argmax(np.abs(med[near] - chamber)))
    plate = med[k]
    half = 0.5 * (plate + chamber)
    back = (prof - half) * np.sign(plate - chamber) < 0
    back[:, : k + 1] = False
    found = back.any(axis=1)
    depth = np.where(found, -o[np.argmax(back, axis=1)], reach)
    thickness = float(np.median(depth))
    spread = (
        1.4826 * float(np.median(np.abs(depth[found] - np.median(depth[found]))))
        if (found.any())
        else np.inf
    )
    is_plate = bool(found.mean() > 0.6 and spread < 1.5 and thickness < reach)
    return thickness, is_plate


def _tip(img, line: WallLine, chamber_n, s_wall, s_apex, thickness, *, noise: float):
    """Position s of the wall tip along the inner edge, and its standard error.

    At offsets δ into the plate, the plate's level gives way to the open view where the
    plate ends; the crossing of half-way between the two levels, s_end(δ), is found along
    the line toward the apex. Every end shape (square, horizontal, bevelled, rounded)
    meets the inner edge at the tip with s_end linear in δ near it, so the intercept of a
    straight-line fit at δ = 0 is the tip; its standard error is the tip's uncertainty.
    """
    from scipy.ndimage import median_filter

    toward = 1.0 if s_apex > np.median(s_wall) else -1.0
    far = float(s_wall.min() if toward > 0 else s_wall.max())
    span = abs(s_apex - far)
    # from the far end of the visible edge to 40 px beyond the apex (the open view there:
    # an arch hanging below the exit covers only part of it)
    s = far + toward * np.arange(0.0, span + 40.0, 0.25)
    # offsets at least 2.5 px (2.5 blur sigmas) from both faces: there the blurred plate
    # level is the plate's own, not pulled by the inner face or a glare line along it,
    # and s_end(δ) follows the end face itself; thin plates have no such room (their
    # end is shorter than the blur: one offset in their middle)
    if thickness >= 6.0:
        top = min(thickness - 2.5, 40.0)
        deltas = np.arange(2.5, top + 1e-9, 1.0) if top - 2.5 >= 3.0 else np.linspace(2.5, top, 4)
    else:
        deltas = np.array([max(0.5, 0.5 * thickness)])
    v = _sample_grid(img, line, chamber_n, s, -deltas)
    ends = []
    unevenness = []
    for k in range(deltas.size):
        p = median_filter(np.nan_to_num(v[:, k], nan=np.nanmedian(v[:, k])), size=5)
        plate_part = (s - far) * toward < 0.6 * span
        open_part = (s - s_apex) * toward > 2.0
        if plate_part.sum() < 8 or open_part.sum() < 4:
            raise FitError("the wall runs out of the image before its tip")
        plate = np.median(p[plate_part])
        opened = np.median(p[open_part])
        # beyond the apex the line may run under the other plate (a wide exit) or an
        # arch: then the open view is the other of two classes (Otsu) of the values
        # between the wall's far end and the apex, the stretch from tip to apex
        before_apex = (s - s_apex) * toward <= 2.0
        if before_apex.sum() > 16:
            from skimage.filters import threshold_otsu

            vals = p[before_apex]
            cut = threshold_otsu(vals)
            other = vals[(vals > cut) != (plate > cut)]
            if other.size >= 8:
                alt = float(np.median(other))
                if abs(opened - plate) < 0.5 * abs(alt - plate):
                    opened = alt
        jump = opened - plate
        if abs(jump) < max(4.0 * noise, 0.02):
            raise FitError("no exit tip found: the plate does not end before the apex")
        # a wall plate is one material along the wall: its level varies (texture,
        # lighting) far less than it differs from the open view; the "plate" beside an
        # edge found in a packing of particles is other particles
        unevenness.append(1.4826 * float(np.median(np.abs(p[plate_part] - plate))) / abs(jump))
        q = (p - plate) / jump  # 0 on the plate, 1 in the open
        # candidate ends: upward crossings of 1/2 that hold for 3 px; the end is the
        # first whose surroundings are plate before it and open view after it (medians
        # 8-20 px either side, at least 60 % of the way): a bright streak or glare on
        # the plate, or an arch hanging below the exit beyond the tip, is not taken
        hold = 12
        past = q > 0.5
        run = np.convolve(past.astype(int), np.ones(hold, dtype=int), "full")[hold - 1 :]
        ups = np.flatnonzero((run == hold) & ~np.roll(past, 1) & ((s - far) * toward > 0.3 * span))
        end = None
        for j in ups:
            if j == 0:
                continue
            i = int(j) - 1
            f = (0.5 - q[i]) / max(q[i + 1] - q[i], 1e-9)
            cand = s[i] + toward * np.clip(f, 0.0, 1.0) * 0.25
            rel = (s - cand) * toward
            # an edge crossed obliquely is wide along the line (blur / sin of the
            # angle): the levels are taken clear of the step
            before, after = (rel > -20.0) & (rel < -8.0), (rel > 8.0) & (rel < 20.0)
            if before.sum() < 8 or after.sum() < 8:
                continue
            local_plate, local_open = np.median(p[before]), np.median(p[after])
            if (local_open - local_plate) / jump > 0.6:
                end, plate, opened = cand, local_plate, local_open
                break
        if end is None:
            raise FitError("no exit tip found along a wall")
        # the edge by the area rule: across a symmetric blurred step, the edge is where
        # the area of (1 - q) before it ends; a sum over a window holding the whole
        # step is a linear functional of the samples, so noise does not bias it (the
        # last crossing of 1/2 does: a noisy sample below 1/2 in the open moves it)
        q = (v[:, k] - plate) / (opened - plate)
        rel = (s - end) * toward
        win = (rel >= -8.0) & (rel <= 8.0) & np.isfinite(q)
        if win.sum() >= 60:
            end = end + toward * (rel[win].min() - 0.125 + 0.25 * float(np.sum(1.0 - q[win])))
        ends.append(end)
    ends = np.asarray(ends)
    if np.median(unevenness) > MAX_PLATE_UNEVENNESS:
        raise FitError(
            "no hopper in view: the material beside the inclined edges is not one plate"
        )
    if deltas.size == 1:
        return float(ends[0]), 0.25
    # s_end is linear in δ for straight ends, and near the tip for a rounded one: the
    # widest range of δ (8, 12, 20, 40 px) on which a quadratic term is not significant
    # (3 sigma) sets the straight-line fit
    use = deltas <= 8.0
    for top in (12.0, 20.0, 40.0):
        wider = deltas <= top
        if wider.sum() <= use.sum() or wider.sum() < 5:
            continue
        c2, cov2 = np.polyfit(deltas[wider], ends[wider], 2, cov=True)
        if abs(c2[0]) > 3.0 * math.sqrt(max(cov2[0, 0], 1e-30)):
            break
        use = wider
    if use.sum() < 3:
        use = np.ones(deltas.size, dtype=bool)
    deltas, ends = deltas[use], ends[use]
    coef, cov = np.polyfit(deltas, ends, 1, cov=True)
    return float(coef[1]), float(math.sqrt(max(cov[1, 1], 0.0)) + 0.02)


#: Half-size of the tip fit's window, px, and of the smaller window that checks it.
TIP_WINDOW = 8.0
TIP_WINDOW_CHECK = 5.5
#: How far along a wall, either side of a fitted tip, :func:`hidden_stretch` looks, px.
HIDDEN_REACH = 32.0

#: Width of the bands along a wall's inner face (each side) whose light the tip fit
#: takes as free: glare on the face, shadow beside it, px.
FACE_BAND = 2.0

#: Largest curvature of a plate's end face the tip fit allows, 1/px: a radius of two
#: windows, within which the second-order (parabola) end face of the model holds.
MAX_END_CURVATURE = 1.0 / (2.0 * TIP_WINDOW)


def plate_end_cover(a, b, theta: float, sigma: float, thickness: float, curvature: float = 0.0):
    """Blurred coverage of a plate's end: the model the tip fit matches to the image.

    Local frame at the tip: ``a`` along the inner edge (positive beyond the tip, toward
    the apex), ``b`` across it (positive into the plate), px. The plate is the band
    ``0 < b < thickness`` on the side of its end face away from the apex; the end face
    is a straight line through the tip at interior angle ``theta`` (radians) to the
    inner edge (π/2 a square end, the wall angle a horizontal cut, less a bevel; a
    rounded end is tangent to its cut at the tip). The image of that polygon through an
    isotropic Gaussian blur ``sigma`` (px) is a difference of two bivariate normal
    probabilities (the band's two faces, each cut by the end face): exact for every
    such end, with no free threshold. ``curvature`` (1/px, positive: a convex, rounded
    end) bends the end face into a parabola through the tip, tangent there to the
    straight face (the distance to it to second order; the pair's correlation is the
    tip's).
    """
    from clogkit.vision.plate_end import end_columns

    a, b = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    params = (0.0, theta, sigma, curvature, thickness, 0.0)
    cols, _ = end_columns(a.ravel(), b.ravel(), params, face_band=0.0)
    return cols[:, 0].reshape(a.shape)


def _fit_tip_model(
    img,
    line: WallLine,
    chamber_n,
    s0: float,
    toward: float,
    thickness,
    *,
    mask=None,
    half: float = TIP_WINDOW,
    face_bands: bool = True,
    end_angle: float | None = None,
    curved: bool = True,
):
    """Tip of a wall by fitting :func:`plate_end_cover` to the pixels around it.

    Every pixel centre within ``half`` px of the first estimate ``s0`` (along the inner
    edge and across it) enters a least-squares fit of
    ``I = c0 + c1 cover(a, b) + c2 a + c3 b (+ face bands)`` (levels and a linear light
    gradient solved linearly for each trial geometry) over the tip position along the
    line, the end's interior angle and curvature and the blur; for walls thinner than the
    window (drawn lines, whose two blurred faces pull the edge line off the inner face)
    also the thickness and the face's offset across the line, for plates the tip lies on
    the fitted edge line. ``face_bands`` adds free-amplitude bands along the face that end
    with it: one on the plate (glare, cut by the end face), two in the chamber beside it
    (shadow, cut square at the tip). Pixels inside detected particles are left out; a
    robust loss keeps a stray particle from pulling it. Starts at four end angles.
    ``end_angle`` (radians) fixes the end's interior angle, ``curved=False`` its
    curvature at zero (the simpler end models of :func:`_fit_tip`).

    Returns ``(s_tip, d_offset, sigma_s, info)``: the tip along the line and across it
    (along ``chamber_n``, px), the standard error of ``s_tip`` from the fit's
    covariance (residual variance), and the fitted end angle, blur, curvature and rms,
    the residual sum of squares ``rss``, the number of pixels ``n`` and of free
    parameters ``k`` (nonlinear and linear).
    """
    from scipy.optimize import least_squares

    from clogkit.vision.plate_end import N_PARAMS, end_columns

    h, w = img.shape
    ux, uy = line.ux, line.uy
    n = np.asarray(chamber_n, dtype=float)
    c = line.point(s0)
    reach = half + 2.0
    x0, x1 = (
        int(max(0, math.floor(c[0] - reach * 1.5))),
        int(min(w, math.ceil(c[0] + reach * 1.5))),
    )
    y0, y1 = (
        int(max(0, math.floor(c[1] - reach * 1.5))),
        int(min(h, math.ceil(c[1] + reach * 1.5))),
    )
    yy, xx = np.mgrid[y0:y1, x0:x1]
    dx, dy = xx - c[0], yy - c[1]
    a = (dx * ux + dy * uy) * toward
    b = -(dx * n[0] + dy * n[1])
    top = min(thickness + 4.0, half) if thickness < half else half
    keep = (np.abs(a) <= half) & (b >= -half) & (b <= top)
    if mask is not None:
        keep &= ~mask[y0:y1, x0:x1]
    a, b, v = a[keep].astype(float), b[keep].astype(float), img[y0:y1, x0:x1][keep].astype(float)
    if v.size < 60:
        raise FitError("too few clean pixels around a wall tip")
    thin = thickness < half
    fixed = np.column_stack([np.ones_like(v), a, b])  # levels and the light gradient
    band = FACE_BAND if face_bands else 0.0

    def model(p):
        # the columns at parameters p (da, theta, sigma, kappa[, t, db]) and their
        # derivatives: plate cover first, then (face_bands) the light along the inner
        # face that ends with it: glare on the plate's face (a band of the plate, cut by
        # its end) and shadow beside it in the chamber (cut square at the tip); free
        # amplitudes, zero where there is none
        t, db = (p[4], p[5]) if thin else (1e6, 0.0)
        cols, deriv = end_columns(a, b, (p[0], p[1], p[2], p[3], t, db), face_band=band)
        m = np.concatenate([fixed[:, :1], cols[:, :1], fixed[:, 1:], cols[:, 1:]], axis=1)
        dm = np.concatenate([deriv[:, :1], np.zeros((v.size, 2, N_PARAMS)), deriv[:, 1:]], 1)
        return m, np.concatenate([np.zeros((v.size, 1, N_PARAMS)), dm], axis=1)

    def projection(p):
        # variable projection: the linear amplitudes by least squares for each geometry;
        # the residual r = M c - v and its exact Jacobian (Golub & Pereyra 1973):
        # dr/dp = P (dM/dp c) - pinv(M)^T (dM/dp)^T r, with P the projector off M's span
        m, dm = model(p)
        u, sv, vt = np.linalg.svd(m, full_matrices=False)
        keep = sv > sv[0] * max(m.shape) * np.finfo(float).eps
        u, sv, vt = u[:, keep], sv[keep], vt[keep]
        coef = vt.T @ ((u.T @ v) / sv)
        r = m @ coef - v
        dmc = np.einsum("ijk,j->ik", dm, coef)
        jac = dmc - u @ (u.T @ dmc)
        jac -= u @ ((vt / sv[:, None]) @ np.einsum("ijk,i->jk", dm, r))
        return r, jac

    full0 = [0.0, math.radians(60.0), 1.0, 0.0] + ([max(thickness, 1.0), 0.0] if thin else [])
    lo = [-half / 2, math.radians(5.0), 0.3, -MAX_END_CURVATURE] + ([0.8, -2.0] if thin else [])
    hi = [half / 2, math.radians(175.0), 3.0, MAX_END_CURVATURE] + ([half, 2.0] if thin else [])
    # the end models: the end angle and the curvature free, or fixed (a simpler end)
    free = np.ones(len(full0), dtype=bool)
    if end_angle is not None:
        free[1], full0[1] = False, float(end_angle)
    if not curved:
        free[3], full0[3] = False, 0.0
    full0 = np.asarray(full0, dtype=float)

    def expand(q):
        p = full0.copy()
        p[free] = q
        return p

    lo, hi = np.asarray(lo)[free], np.asarray(hi)[free]
    cache = {}

    def evaluate(q):
        key = q.tobytes()
        if cache.get("key") != key:
            r, jac = projection(expand(q))
            cache.update(key=key, r=r, jac=jac[:, : free.size][:, free])
        return cache

    best = None
    for th0 in (30.0, 60.0, 90.0, 130.0) if end_angle is None else (None,):
        if th0 is not None:
            full0[1] = math.radians(th0)
        r = least_squares(
            lambda q: evaluate(q)["r"],
            full0[free],
            jac=lambda q: evaluate(q)["jac"],
            bounds=(lo, hi),
            loss="soft_l1",
            f_scale=_mad(v - np.median(v)) + 1e-3,
            x_scale="jac",
        )
        if best is None or r.cost < best.cost:
            best = r
    x = expand(best.x)
    res = projection(x)[0]
    n_linear = model(x)[0].shape[1]
    dof = max(v.size - best.x.size - 4, 1)
    rss = float(np.sum(res**2))
    s2 = rss / dof
    try:
        covm = np.linalg.inv(best.jac.T @ best.jac) * s2
        sig = float(math.sqrt(max(covm[0, 0], 0.0)))
    except np.linalg.LinAlgError:
        sig = float("nan")
    da, theta, sigma, kappa = x[:4]
    db = float(x[5]) if thin else 0.0
    info = {
        "theta_deg": math.degrees(theta),
        "sigma": float(sigma),
        "curvature": float(kappa),
        "rms": math.sqrt(s2),
        "rss": rss,
        "n": int(v.size),
        "k": int(best.x.size + n_linear),
    }
    return s0 + toward * da, -db, sig, info


def _fit_tip(img, line: WallLine, chamber_n, s0, toward, thickness, *, mask, cut_angle):
    """The tip from the simplest end model the pixels around it support.

    Candidates, simplest first: an end cut square to the wall (interior angle 90°, no
    curvature), one cut along the exit line (``cut_angle``, the hopper's own
    horizontal), a straight end at a free angle, and a curved one at a free angle
    (:func:`_fit_tip_model`). Each is scored by the Bayesian information criterion of
    its least-squares fit, ``n ln(rss / n) + k ln(n)``, and the lowest wins. Why: the
    end face of a plate thinner than a few blur widths is as short as the blur, so its
    angle and curvature are barely measured, and the tip, their extrapolation to the
    inner face, follows any small distortion of the corner (compression: an H.264 copy
    moved the tips of a 3 px square line by up to 0.3 px against its lossless
    original, through end angles of 100–108° and curvature at its bound); where the
    data need a free angle or a curvature (a bevel, a thick plate's rounded end) the
    criterion keeps it.

    Returns
    -------
    fitted : tuple
        :func:`_fit_tip_model`'s result for the chosen end model.
    end : dict
        That model's ``end_angle`` and ``curved`` keywords (for the model checks).
    richest : tuple
        The result for the free, curved end (the choice's own check in ``w_err``).
    """
    candidates = (
        {"end_angle": math.pi / 2, "curved": False},
        {"end_angle": cut_angle, "curved": False},
        {"end_angle": None, "curved": False},
        {"end_angle": None, "curved": True},
    )
    best = None
    for end in candidates:
        if end["end_angle"] is not None and not math.isfinite(end["end_angle"]):
            continue
        fitted = _fit_tip_model(img, line, chamber_n, s0, toward, thickness, mask=mask, **end)
        info = fitted[3]
        n = info["n"]
        bic = n * math.log(max(info["rss"], 1e-30) / n) + info["k"] * math.log(n)
        if best is None or bic < best[0]:
            best = (bic, fitted, end)
    # the last candidate, always fitted: the free, curved end
    return best[1], best[2], fitted


def _funnel_axis(left: WallLine, right: WallLine, apex, s_walls) -> np.ndarray:
    """Unit vector of the funnel's axis toward the apex: the bisector of the walls."""
    b = np.zeros(2)
    for ln, s_wall in zip((left, right), s_walls):
        u = np.array([ln.ux, ln.uy])
        if np.dot(apex - ln.point(float(np.median(s_wall))), u) < 0:
            u = -u
        b += u
    return b / max(float(np.hypot(*b)), 1e-12)


def _exit_cut_angle(line: WallLine, chamber_n, toward: float, axis) -> float:
    """Interior angle (radians) of an end cut along the exit line, perpendicular to the
    funnel's ``axis``, in :func:`plate_end_cover`'s frame of this wall's tip."""
    e = np.array([-axis[1], axis[0]])
    n = np.asarray(chamber_n, dtype=float)
    if np.dot(e, n) > 0:  # outward, into the plate's side
        e = -e
    a_e = toward * float(e[0] * line.ux + e[1] * line.uy)
    b_e = -float(np.dot(e, n))
    return float(math.atan2(b_e, -a_e))


def _mad(x) -> float:
    return float(1.4826 * np.median(np.abs(x - np.median(x))))


def _noise_level(img) -> float:
    """Pixel noise of a (static) image: MAD of its Laplacian, in intensity units."""
    import cv2

    lap = cv2.Laplacian(img, cv2.CV_32F)
    return float(1.4826 * np.median(np.abs(lap - np.median(lap))) / math.sqrt(20.0))


def _inner_face(candidates, other_point):
    """Of parallel edge lines (one plate's faces), the one nearest the chamber."""

    def dist(ln):
        n = np.array([-ln.uy, ln.ux])
        return abs(float(np.dot(other_point - np.array([ln.x0, ln.y0]), n)))

    return min(candidates, key=lambda t: dist(t[1]))


#: Largest robust spread of a plate's level along its wall, as a fraction of the step
#: from plate to open view (texture and lighting of real plates stay well below it).
MAX_PLATE_UNEVENNESS = 0.3

#: Material reaching this far (px) behind a wall's inner edge makes the wall a block.
PLATE_REACH = 60.0


def fit_plate_walls(
    image: np.ndarray,
    *,
    detections: pd.DataFrame | None = None,
    flow: str = "auto",
) -> HopperFit:
    """Walls and exit of a hopper whose walls are plates (see :func:`_plate_fit`)."""
    return _plate_fit(image, detections=detections, flow=flow)[0]


def _plate_fit(
    image: np.ndarray,
    *,
    detections: pd.DataFrame | None = None,
    flow: str = "auto",
):
    """Walls, exit and plate thicknesses of a hopper whose walls are plates or lines.

    Returns ``(HopperFit, (left_is_plate, right_is_plate))`` (see
    :func:`_plate_thickness`). Method: Canny edges (particles masked) vote in a Hough
    transform for lines inclined 12–78°. The strongest line of each slope sign marks a
    wall; of the lines parallel to it (within 2°, the faces of one plate or the two
    sides of a drawn line), the one nearest the other wall is its inner edge. Each inner
    edge is refined to sub-pixel precision (:func:`_edge_offsets`, a robust line fit).
    The walls meet at the apex, beyond the exit; the flow runs toward it. Each tip is
    where the inner edge ends: first where the plate behind it ends (:func:`_tip`), then
    the vertex of the blurred plate-end model fitted to the pixels around it
    (:func:`_fit_tip_model`), detected particles left out.

    Parameters
    ----------
    image : ndarray
        Grey or RGB image of the hopper (uint8 or float), e.g. :func:`masked_static_image`.
    detections : pandas.DataFrame, optional
        Particles visible in ``image`` (``x, y, r``), masked out before line finding.
    flow : {"auto", "up", "down"}
        Image direction of the flow; ``"auto"`` takes it from the funnel's shape.

    Returns
    -------
    HopperFit
        With ``w_err``: the uncertainty of w, px: per tip, the model fit's standard error,
        the tip's shift under the two model checks (the smaller window's left out where
        particles leave it too few clean pixels), the edge line's offset error and the
        stretch of edge masked particles hide at the tip (:func:`hidden_stretch`, /√12),
        added in quadrature over both tips.

    Raises
    ------
    FitError
        If no pair of converging walls with an exit can be found (no hopper in view).
    """
    import cv2

    if flow not in ("auto", "up", "down"):
        raise ParameterError(f"flow must be auto, up or down, got {flow!r}")
    img = _grey(image)
    shape = img.shape
    smooth = cv2.GaussianBlur(img, (0, 0), 0.7)
    noise = _noise_level(img)
    mask = particle_mask(shape, detections, pad=3.0)
    u8 = np.clip(cv2.GaussianBlur(img, (0, 0), 1.0) * 255, 0, 255).astype(np.uint8)
    edges = cv2.Canny(u8, 20, 50, L2gradient=True) > 0
    # particles are not masked out of the Hough votes here: their edges are circles, not
    # lines, and false detections on a textured plate would cut its edges away (the
    # refinement still drops edge points inside detected particles)
    lines = _hough_walls(edges, num_peaks=24, min_distance=2, min_angle=1)
    min_votes = 0.06 * min(shape)
    pos = [(v, ln) for v, ln in lines if ln.ux * ln.uy > 0 and v >= min_votes]
    neg = [(v, ln) for v, ln in lines if ln.ux * ln.uy < 0 and v >= min_votes]
    if not pos or not neg:
        raise FitError("no hopper in view: two inclined walls were not found")
    best_pos, best_neg = max(pos, key=lambda t: t[0]), max(neg, key=lambda t: t[0])

    def parallel(group, ref):
        return [t for t in group if abs(t[1].angle_deg - ref[1].angle_deg) < 2.0]

    def midpoint(ln):
        lo, hi = _clip_extent(ln, shape)
        return ln.point(0.5 * (lo + hi))

    # inner faces: the parallel line nearest the other wall's strongest line
    wall_a = _inner_face(parallel(pos, best_pos), midpoint(best_neg[1]))[1]
    wall_b = _inner_face(parallel(neg, best_neg), midpoint(best_pos[1]))[1]
    try:
        apex = wall_a.intersect(wall_b)
    except np.linalg.LinAlgError:
        raise FitError("no hopper in view: the inclined edges do not converge") from None
    mid = 0.5 * (midpoint(wall_a) + midpoint(wall_b))
    shape_flow = "down" if apex[1] > mid[1] else "up"
    used_flow = shape_flow if flow == "auto" else flow
    # left/right in the image: slope dy/dx > 0 is the left wall when the exit is below
    left, right = (wall_a, wall_b) if shape_flow == "down" else (wall_b, wall_a)
    reach = 4.0
    refined = []
    for ln, other in ((left, right), (right, left)):
        n = np.array([-ln.uy, ln.ux])
        if np.dot(midpoint(other) - np.array([ln.x0, ln.y0]), n) < 0:
            n = -n
        refined.append(_refine_wall(smooth, ln, n, shape, mask, reach=reach))
    (left, left_n, _, left_stats), (right, right_n, _, right_stats) = refined
    try:
        apex = left.intersect(right)
    except np.linalg.LinAlgError:
        raise FitError("no hopper in view: the walls are parallel") from None
    tips, tip_err, thicknesses = [], [], []
    axis = _funnel_axis(left, right, apex, (left_stats["s_kept"], right_stats["s_kept"]))
    for ln, n, stats in ((left, left_n, left_stats), (right, right_n, right_stats)):
        s_apex = float(np.dot(apex - np.array([ln.x0, ln.y0]), [ln.ux, ln.uy]))
        s_wall = stats["s_kept"]
        if s_wall.size < 16:
            raise FitError("no hopper in view: a wall edge is too short")
        thickness, is_plate = _plate_thickness(smooth, ln, n, s_wall, reach=PLATE_REACH)
        thicknesses.append(is_plate)
        s_tip, _ = _tip(smooth, ln, n, s_wall, s_apex, thickness, noise=noise)
        toward = 1.0 if s_apex > np.median(s_wall) else -1.0
        # the tip from the blurred plate-end model (with light bands along the face);
        # the same model without the bands, and on a smaller window, bound what light
        # along the face and a curved end (a straight end face in the model) do to it
        cut = _exit_cut_angle(ln, n, toward, axis)
        fitted, end, richest = _fit_tip(
            img, ln, n, s_tip, toward, thickness, mask=mask, cut_angle=cut
        )
        tip = ln.point(fitted[0]) + fitted[1] * n
        # the end model chosen is an assumption too: its tip against the richest end's
        model_err = float(np.hypot(*(tip - (ln.point(richest[0]) + richest[1] * n))))
        for kw in ({"face_bands": False}, {"half": TIP_WINDOW_CHECK}):
            try:
                alt = _fit_tip_model(img, ln, n, s_tip, toward, thickness, mask=mask, **end, **kw)
            except FitError:
                # particles resting on the tip leave the smaller window too few clean
                # pixels: that check cannot be made, the tip itself was fitted
                continue
            shift = float(np.hypot(*(tip - (ln.point(alt[0]) + alt[1] * n))))
            model_err = math.hypot(model_err, shift)
        tips.append(tip)
        hidden = hidden_stretch(mask, ln, n, float(fitted[0]))
        tip_err.append(
            math.sqrt(
                fitted[2] ** 2 + model_err**2 + stats["sigma_offset"] ** 2 + hidden**2 / 12.0
            )
        )
    hopper, frame = _hopper_from_tips(tips, left, right, shape, used_flow, what="tips")
    (xl, yl), (xr, yr) = tips
    fit = HopperFit(
        hopper=hopper,
        pixel_frame=frame,
        left_corner=(float(xl), float(yl)),
        right_corner=(float(xr), float(yr)),
        left_wall=left,
        right_wall=right,
        flow_source="shape" if flow == "auto" else "given",
        w_err=float(math.hypot(*tip_err)),
    )
    return fit, tuple(thicknesses)


def fit_hopper(
    image: np.ndarray,
    *,
    detections: pd.DataFrame | None = None,
    flow: str = "auto",
) -> HopperFit:
    """Find the hopper's walls, exit and flow direction in a (static) image.

    Two methods, chosen by what the walls are. The plate fit (:func:`fit_plate_walls`)
    measures where the material behind each inner edge ends: walls that are bands with
    a parallel outer face within :data:`PLATE_REACH` px (plates, spacers, drawn lines)
    keep its result. Walls that are blocks go to the corner search
    (:func:`_fit_corner_search`: each exit corner where the material ends along its wall
    or where the wall meets the block's underside); where it finds no corner, the plate
    fit's result stands. ``w_err`` is the standard error of w, px: on plates the tip
    fits' with their model checks; from the corner search the two edge lines' fit error
    at each corner and the edges' departure from them near it (NaN where a corner is the
    material's end alone).

    Parameters
    ----------
    image : ndarray
        Grey or RGB image of the hopper (uint8 or float), e.g. :func:`masked_static_image`.
    detections : pandas.DataFrame, optional
        Particles visible in ``image`` (``x, y, r``), masked out before line finding.
    flow : {"auto", "up", "down"}
        Image direction of the flow; ``"auto"`` takes it from the funnel's shape.

    Raises
    ------
    FitError
        If neither method finds two converging walls with an exit (no hopper in view).
    """
    if flow not in ("auto", "up", "down"):
        raise ParameterError(f"flow must be auto, up or down, got {flow!r}")
    try:
        plate_fit, thickness = _plate_fit(image, detections=detections, flow=flow)
    except FitError as exc:
        plate_fit, thickness, plate_error = None, None, exc
    if plate_fit is not None and all(thickness):
        return plate_fit
    try:
        return _fit_corner_search(image, detections=detections, flow=flow)
    except FitError:
        if plate_fit is not None:
            return plate_fit
        reason = str(plate_error)
        if "no hopper" not in reason:
            reason = f"no hopper in view ({reason})"
        raise FitError(reason) from None


def chamber_flags(detections: pd.DataFrame, fit: HopperFit, *, tolerance: float = 0.5):
    """Where each detection lies relative to the detected hopper.

    Returns
    -------
    in_material : ndarray of bool
        Centre inside the wall material (not a particle: drop it).
    wall : ndarray of bool
        The particle's circle crosses a wall by more than ``tolerance`` px (cut by it).
    in_hopper : ndarray of bool
        Centre upstream of the exit line, inside the chamber.
    """
    pts = fit.pixel_frame.from_pixels(detections[["x", "y"]].to_numpy())
    r = detections["r"].to_numpy()
    hop = fit.hopper
    left, right = hop.x_limits_at(pts[:, 1])
    upstream = pts[:, 1] > hop.exit_y
    inside = (pts[:, 0] > left) & (pts[:, 0] < right)
    in_material = upstream & ~inside
    signed = hop.signed_distances(pts)[:, :2]
    wall = upstream & inside & (signed.min(axis=1) < r - tolerance - 0.02 * r)
    return in_material, wall, upstream & inside


#: Width of wall material kept in :func:`chamber_mask` beyond each wall's fitted inner
#: edge, px: particles never cross the inner face, so this covers only the face's blur
#: and the fitted line's error (well under a pixel along a refined wall; a first fit on
#: a plain median can be off by a little more, which cuts a particle's rim by as much).
CHAMBER_MARGIN = 1.0
#: Largest tilt of a box wall (vertical side wall, lid) from the image axes, degrees.
BOX_MAX_TILT = 6.0
#: Fraction of a candidate box edge's length, or of a wall's stretch before a corner,
#: that must be edge pixels (and at most this much the other way for "no edge").
BOX_SUPPORT = 0.6


def hidden_stretch(
    mask: np.ndarray | None,
    line: WallLine,
    normal,
    s_tip: float,
    *,
    reach: float = HIDDEN_REACH,
    border: float = 0.5 * TIP_WINDOW,
) -> float:
    """Length of the wall's inner edge hidden by ``mask`` at a fitted tip, px.

    Where particles (masked out of the fit) cover the place a wall ends, the pixels
    cannot say where along the covered stretch the end lies: the tip the model puts at
    the mask's border may be anywhere in it. The stretch is the run of points along the
    edge (sampled 0.5 px apart, on the face and 2 px into the material, ``-normal``)
    within ``reach`` of ``s_tip`` where the mask is set, that contains the tip or comes
    within ``border`` of it (half the tip window: the blurred end model is fitted to the
    pixels around the tip, and with its end hidden it can settle in the clear a few px
    past the mask). A tip anywhere in it has a standard deviation of length / √12.

    Examples
    --------
    >>> import numpy as np
    >>> mask = np.zeros((60, 60), bool)
    >>> mask[20:40, 25:45] = True  # a particle over the end of a horizontal edge
    >>> line = WallLine(x0=0.0, y0=30.0, ux=1.0, uy=0.0)
    >>> round(hidden_stretch(mask, line, (0.0, -1.0), 24.5), 1)  # the tip at its border
    20.0
    >>> hidden_stretch(mask, line, (0.0, -1.0), 10.0)  # a tip in the clear
    0.0
    """
    if mask is None or not mask.any():
        return 0.0
    h, w = mask.shape
    s = np.arange(s_tip - reach, s_tip + reach + 0.25, 0.5)
    nx, ny = float(normal[0]), float(normal[1])
    covered = np.zeros(s.size, dtype=bool)
    for off in (0.0, -2.0):
        x = line.x0 + s * line.ux + off * nx
        y = line.y0 + s * line.uy + off * ny
        j, i = np.rint(x).astype(int), np.rint(y).astype(int)
        inside = (i >= 0) & (i < h) & (j >= 0) & (j < w)
        covered[inside] |= mask[i[inside], j[inside]]
    near = np.flatnonzero(covered & (np.abs(s - s_tip) <= border))
    if near.size == 0:
        return 0.0
    k = near[np.argmin(np.abs(s[near] - s_tip))]
    lo = k
    while lo > 0 and covered[lo - 1]:
        lo -= 1
    hi = k
    while hi < s.size - 1 and covered[hi + 1]:
        hi += 1
    return float(s[hi] - s[lo] + 0.5)


def _edge_support(edges: np.ndarray, p0, p1) -> float:
    """Fraction of the points (1 px apart) from ``p0`` to ``p1`` on an edge pixel (those
    outside the image not counted); ``edges`` dilated by a pixel."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    length = float(np.hypot(*(p1 - p0)))
    if not np.isfinite(length) or length < 4.0:
        return 0.0
    t = np.linspace(0.0, 1.0, int(length) + 1)
    pts = p0[None, :] + t[:, None] * (p1 - p0)[None, :]
    ij = np.rint(pts).astype(int)
    h, w = edges.shape
    inside = (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
    if inside.sum() < 4:
        return 0.0
    return float(edges[ij[inside, 1], ij[inside, 0]].mean())


def _image_span(line: WallLine, shape):
    lo, hi = _clip_extent(line, shape)
    return line.point(lo), line.point(hi)


def fit_box_walls(
    image: np.ndarray, fit: HopperFit, *, detections: pd.DataFrame | None = None
) -> tuple:
    """The chamber's other walls in view: vertical side walls above the funnel, a lid.

    A quasi-2D hopper's funnel walls often end in a box (vertical side walls, a lid at
    the far end) whose walls are of the same material; particles cannot be there
    either. Candidates are straight edges within :data:`BOX_MAX_TILT` of the image's
    vertical and horizontal (a Hough transform of the Canny edges of ``image``, the
    detected particles masked). A vertical line is a side wall when it meets its
    funnel wall's line upstream of the exit at a *corner*: the funnel wall's edge is
    present over the stretch below the meeting point and absent beyond it, and the
    vertical edge is present from there on upstream (each by
    :data:`BOX_SUPPORT`); of several (the faces of one plate) the one nearest the axis
    is the inner face. A horizontal line upstream of the funnel is the lid when its edge
    spans the chamber between the side limits at its height; the one nearest the exit is
    its inner face.

    Returns
    -------
    tuple of (WallLine, (float, float))
        Each found wall's inner edge and its unit normal pointing into the chamber
        (image coordinates); empty when the chamber has no other wall in view.
    """
    import cv2
    from skimage.transform import hough_line

    from clogkit.vision.hough import hough_line_peaks

    img = _grey(image)
    shape = img.shape
    u8 = np.clip(cv2.GaussianBlur(img, (0, 0), 1.0) * 255, 0, 255).astype(np.uint8)
    edges = cv2.Canny(u8, 20, 50, L2gradient=True) > 0
    if detections is not None and len(detections):
        edges &= ~particle_mask(shape, detections, pad=2.0)
    support_img = cv2.dilate(edges.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    tilt = BOX_MAX_TILT
    thetas = np.deg2rad(
        np.concatenate(
            [
                np.arange(-tilt, tilt + 0.01, 0.25),  # vertical lines (normal along x)
                np.arange(90.0 - tilt, 90.0, 0.25),  # horizontal lines
                np.arange(-90.0, -90.0 + tilt + 0.01, 0.25),
            ]
        )
    )
    hspace, angles, dists = hough_line(edges, theta=thetas)
    _, ang, dist = hough_line_peaks(
        hspace, angles, dists, num_peaks=30, min_distance=2, min_angle=1, threshold=20
    )
    vertical, horizontal = [], []
    for theta, rho in zip(ang, dist):
        ln = WallLine(
            rho * math.cos(theta), rho * math.sin(theta), -math.sin(theta), math.cos(theta)
        )
        (vertical if abs(theta) <= math.radians(tilt + 0.01) else horizontal).append(ln)
    frame = fit.pixel_frame
    exit_c = np.asarray(frame.origin_px, float)
    walls = []
    corners = []
    for wall, tip, side in (
        (fit.left_wall, fit.left_corner, -1.0),
        (fit.right_wall, fit.right_corner, 1.0),
    ):
        tip = np.asarray(tip, float)
        best = None
        for ln in vertical:
            try:
                c = wall.intersect(ln)
            except np.linalg.LinAlgError:
                continue
            hc = frame.from_pixels(c[None, :])[0]
            if not (hc[1] > 0 and side * hc[0] > 0):
                continue
            if not (0 <= c[0] < shape[1] and 0 <= c[1] < shape[0]):
                continue
            # directions away from the corner: down the funnel wall, up the box wall
            u_wall = tip - c
            u_wall /= max(np.hypot(*u_wall), 1e-9)
            u_box = np.array([ln.ux, ln.uy])
            if np.dot(frame.from_pixels((c + u_box)[None, :])[0] - hc, [0, 1]) < 0:
                u_box = -u_box
            span = min(40.0, 0.5 * float(np.hypot(*(tip - c))))
            if span < 8.0:
                continue
            far = _image_span(ln, shape)
            far = max(far, key=lambda p: np.dot(p - c, u_box))
            up = float(np.dot(far - c, u_box))
            if up < 16.0:
                continue
            ok = (
                _edge_support(support_img, c + 3 * u_wall, c + span * u_wall) >= BOX_SUPPORT
                and _edge_support(support_img, c - 3 * u_wall, c - span * u_wall)
                < 1.0 - BOX_SUPPORT
                and _edge_support(support_img, c + 3 * u_box, c + up * u_box) >= BOX_SUPPORT
            )
            if ok and (best is None or side * hc[0] < side * best[1][0]):
                best = (ln, hc, c)
        if best is not None:
            ln, hc, c = best
            walls.append((ln, _normal_towards(ln, exit_c - c)))
            corners.append(hc)
    # the lid: upstream of the funnel (and box corners), spanning the chamber
    lid = None
    for ln in horizontal:
        try:
            pl, pr = fit.left_wall.intersect(ln), fit.right_wall.intersect(ln)
        except np.linalg.LinAlgError:
            continue
        hl, hr = frame.from_pixels(np.array([pl, pr]))
        if not (hl[1] > 0 and hr[1] > 0):
            continue
        for (side_ln, _), hc in zip(walls, corners):
            if hc[1] < min(hl[1], hr[1]):
                p = side_ln.intersect(ln)
                if frame.from_pixels(p[None, :])[0][0] < 0:
                    pl = p
                else:
                    pr = p
        hl, hr = frame.from_pixels(np.array([pl, pr]))
        if min(hl[1], hr[1]) < max(float(np.max([c[1] for c in corners])) if corners else 0, 0):
            continue
        if _edge_support(support_img, pl, pr) >= BOX_SUPPORT and (lid is None or hl[1] < lid[1]):
            lid = (ln, hl[1], 0.5 * (pl + pr))
    if lid is not None:
        ln, _, mid = lid
        walls.append((ln, _normal_towards(ln, exit_c - mid)))
    return tuple(walls)


def _normal_towards(ln, direction) -> tuple[float, float]:
    """Unit normal of the line ``ln`` on the side that ``direction`` points to."""
    n = np.array([-ln.uy, ln.ux])
    if np.dot(direction, n) < 0:
        n = -n
    return float(n[0]), float(n[1])


def wall_side_distances(points_px, fit: HopperFit) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distances of image points to the two wall lines (extended past the tips) and the
    exit line, px; positive on the chamber side of each wall, and upstream of the exit.

    Returns
    -------
    d_left, d_right, upstream : ndarray
    """
    pts = fit.pixel_frame.from_pixels(np.asarray(points_px, dtype=float))
    hop = fit.hopper
    (xl, y0), (xr, _) = hop.exit_corners
    a_l, a_r = math.radians(hop.left_angle_deg), math.radians(hop.right_angle_deg)
    x, y = pts[:, 0], pts[:, 1] - y0
    scale = fit.pixel_frame.px_per_unit
    d_left = ((x - xl) * math.sin(a_l) + y * math.cos(a_l)) * scale
    d_right = ((xr - x) * math.sin(a_r) + y * math.cos(a_r)) * scale
    return d_left, d_right, y * scale


def chamber_depth(shape, fit: HopperFit, *, box: tuple = ()) -> np.ndarray:
    """Per pixel, how far inside the chamber it lies, px (negative: in the material).

    Upstream of the exit line, the smallest signed distance to the two wall lines and to
    the box walls in ``box`` (:func:`fit_box_walls`), positive on the chamber side;
    downstream of it ``+inf`` (particles leave there). :func:`chamber_mask` is this
    field above ``-margin``.

    Returns
    -------
    ndarray of float32, ``(H, W)``
    """
    h, w = shape[:2]
    yy, xx = np.mgrid[0:h, 0:w]
    pix = np.column_stack([xx.ravel(), yy.ravel()]).astype(float)
    d_left, d_right, y = wall_side_distances(pix, fit)
    depth = np.minimum(d_left, d_right)
    for ln, n in box:
        np.minimum(depth, (pix[:, 0] - ln.x0) * n[0] + (pix[:, 1] - ln.y0) * n[1], out=depth)
    depth[y <= 0.0] = np.inf
    return depth.reshape(h, w).astype(np.float32)


def chamber_mask(
    shape, fit: HopperFit, *, box: tuple = (), margin: float = CHAMBER_MARGIN
) -> np.ndarray:
    """Pixels where particles can be: between the walls' inner edges, and past the exit.

    Upstream of the exit line a pixel is kept when it lies on the chamber side of both
    wall lines and of the box walls in ``box`` (:func:`fit_box_walls`), or within
    ``margin`` px of them on the material side; downstream of it every pixel is kept:
    particles leave there. What is masked is wall material and the view outside the
    hopper.

    Parameters
    ----------
    shape : tuple
        ``(H, W)`` (or ``(H, W, C)``) of the frames.
    fit : HopperFit
    box : tuple of (WallLine, (float, float))
        Further walls (inner edge, chamber normal), image coordinates.
    margin : float
        px.

    Returns
    -------
    ndarray of bool, ``(H, W)``
    """
    return chamber_depth(shape, fit, box=box) > -float(margin)
