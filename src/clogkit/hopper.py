"""Hopper geometry shared by the simulator, the renderer and the video analysis.

Coordinates (the *hopper frame*): the exit is centred at ``(exit_x, exit_y)``
(``(0, 0)`` by default), ``y`` points upstream (against the flow, i.e. up for a hopper
draining under gravity along -y) and ``x`` to the right. The two inclined walls start at
the exit corners ``(exit_x ∓ exit_width/2, exit_y)`` and rise outward at
``wall_angle_deg`` **to the horizontal** (the usual hopper convention; 90° would be a
vertical channel, 34° is To et al.'s and the paper's hopper). Above the funnel an optional
box of vertical walls and an optional lid close the chamber; the simulator uses them to
hold the pile while it settles.

Images use a different frame (x right, y down, pixels); :class:`PixelFrame` converts.

Signed distances are positive on the inside of a wall (the side the particles are on).
The closest-point computation is a numba kernel so the simulator's force loop calls the
very same code as the Python API.
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass, replace

import numba
import numpy as np

from clogkit.errors import ParameterError

#: Names of the wall segments, in the order of :attr:`Hopper.segments`.
LEFT_WALL, RIGHT_WALL, LEFT_BOX, RIGHT_BOX, LID = range(5)
SEGMENT_NAMES = ("left_wall", "right_wall", "left_box", "right_box", "lid")


@numba.njit(cache=True, inline="always")
def closest_point_on_segment(px, py, x0, y0, x1, y1):
    """Closest point of segment (x0, y0)-(x1, y1) to (px, py), and its distance.

    Returns ``(cx, cy, distance)``. At the end points the closest point is the end point
    itself (the "corner reading" of the paper's wall force uses exactly this).
    """
    dx = x1 - x0
    dy = y1 - y0
    length2 = dx * dx + dy * dy
    if length2 == 0.0:
        t = 0.0
    else:
        t = ((px - x0) * dx + (py - y0) * dy) / length2
        if t < 0.0:
            t = 0.0
        elif t > 1.0:
            t = 1.0
    cx = x0 + t * dx
    cy = y0 + t * dy
    return cx, cy, math.sqrt((px - cx) ** 2 + (py - cy) ** 2)


@numba.njit(cache=True)
def _closest_points(points, segments):
    n = points.shape[0]
    m = segments.shape[0]
    closest = np.empty((n, m, 2))
    distance = np.empty((n, m))
    for i in range(n):
        for k in range(m):
            cx, cy, dist = closest_point_on_segment(
                points[i, 0],
                points[i, 1],
                segments[k, 0],
                segments[k, 1],
                segments[k, 2],
                segments[k, 3],
            )
            closest[i, k, 0] = cx
            closest[i, k, 1] = cy
            distance[i, k] = dist
    return closest, distance


@dataclass(frozen=True)
class Hopper:
    """A quasi-2D hopper: two inclined walls meeting an exit, optionally a box and lid.

    Parameters
    ----------
    exit_width : float
        Width w of the exit (length units of the frame: simulation units R, px, mm...).
    wall_angle_deg : float
        Angle of the left wall to the horizontal, in degrees, in (0, 90]. Default 34.
    right_wall_angle_deg : float, optional
        Angle of the right wall; defaults to ``wall_angle_deg`` (a symmetric hopper).
    funnel_height : float
        Vertical extent of the inclined walls above the exit.
    box_height : float
        Height of vertical side walls standing on top of the funnel (0: none).
    lid : bool
        Close the chamber with a horizontal lid at the top.
    exit_x, exit_y : float
        Position of the exit centre.

    Examples
    --------
    >>> h = Hopper(exit_width=2.0, wall_angle_deg=45.0, funnel_height=10.0)
    >>> h.exit_corners
    ((-1.0, 0.0), (1.0, 0.0))
    >>> round(h.width_at(1.0), 6)
    4.0
    """

    exit_width: float
    wall_angle_deg: float = 34.0
    right_wall_angle_deg: float | None = None
    funnel_height: float = 60.0
    box_height: float = 0.0
    lid: bool = False
    exit_x: float = 0.0
    exit_y: float = 0.0

    def __post_init__(self):
        if not (self.exit_width > 0 and math.isfinite(self.exit_width)):
            raise ParameterError(f"exit width must be positive, got {self.exit_width!r}")
        for name in ("wall_angle_deg", "right_wall_angle_deg"):
            angle = getattr(self, name)
            if angle is not None and not (0.0 < angle <= 90.0):
                raise ParameterError(f"{name} must be in (0, 90] degrees, got {angle!r}")
        if not self.funnel_height > 0:
            raise ParameterError(f"funnel height must be positive, got {self.funnel_height!r}")
        if self.box_height < 0:
            raise ParameterError(f"box height must be >= 0, got {self.box_height!r}")

    # -- basic geometry -------------------------------------------------------------------
    @property
    def left_angle_deg(self) -> float:
        """Left wall angle to the horizontal (degrees)."""
        return float(self.wall_angle_deg)

    @property
    def right_angle_deg(self) -> float:
        """Right wall angle to the horizontal (degrees)."""
        angle = (
            self.wall_angle_deg if self.right_wall_angle_deg is None else self.right_wall_angle_deg
        )
        return float(angle)

    @property
    def mean_angle_deg(self) -> float:
        """Mean of the two wall angles (degrees): the trial row's ``hopper_angle_deg``."""
        return 0.5 * (self.left_angle_deg + self.right_angle_deg)

    @property
    def exit_corners(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """``((x_left, y), (x_right, y))`` of the two exit corners."""
        half = 0.5 * self.exit_width
        return (self.exit_x - half, self.exit_y), (self.exit_x + half, self.exit_y)

    def _run(self, angle_deg: float) -> float:
        # Horizontal run of an inclined wall over the funnel height.
        return self.funnel_height / math.tan(math.radians(angle_deg))

    @property
    def top_y(self) -> float:
        """Height of the top of the chamber (funnel plus box)."""
        return self.exit_y + self.funnel_height + self.box_height

    def width_at(self, height: float) -> float:
        """Inner width of the chamber at ``height`` above the exit (clipped to the funnel)."""
        h = min(max(height, 0.0), self.funnel_height)
        return (
            self.exit_width
            + h / math.tan(math.radians(self.left_angle_deg))
            + h / math.tan(math.radians(self.right_angle_deg))
        )

    def x_limits_at(self, y: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Left and right inner wall x at height(s) ``y`` (funnel walls, then box walls)."""
        h = np.clip(np.asarray(y, dtype=float) - self.exit_y, 0.0, self.funnel_height)
        (xl, _), (xr, _) = self.exit_corners
        left = xl - h / math.tan(math.radians(self.left_angle_deg))
        right = xr + h / math.tan(math.radians(self.right_angle_deg))
        return left, right

    @property
    def segments(self) -> np.ndarray:
        """Wall segments as a ``(M, 4)`` float array of ``x0, y0, x1, y1``.

        Order: left wall, right wall (each from its exit corner upward), then, when
        present, the left and right box walls and the lid; names in :attr:`segment_names`.
        """
        return self._segments.copy()

    @functools.cached_property
    def _segments(self) -> np.ndarray:
        # computed once per hopper (a run checks its invariants against them per chunk)
        (xl, y0), (xr, _) = self.exit_corners
        top = y0 + self.funnel_height
        xl_top = xl - self._run(self.left_angle_deg)
        xr_top = xr + self._run(self.right_angle_deg)
        segs = [(xl, y0, xl_top, top), (xr, y0, xr_top, top)]
        if self.box_height > 0:
            segs.append((xl_top, top, xl_top, top + self.box_height))
            segs.append((xr_top, top, xr_top, top + self.box_height))
        if self.lid:
            segs.append((xl_top, self.top_y, xr_top, self.top_y))
        return np.asarray(segs, dtype=np.float64)

    @property
    def segment_names(self) -> tuple[str, ...]:
        """Names of :attr:`segments`, row by row."""
        names = ["left_wall", "right_wall"]
        if self.box_height > 0:
            names += ["left_box", "right_box"]
        if self.lid:
            names.append("lid")
        return tuple(names)

    @property
    def inward_normals(self) -> np.ndarray:
        """Unit normals of :attr:`segments` pointing into the chamber, ``(M, 2)``."""
        return self._inward_normals.copy()

    @functools.cached_property
    def _inward_normals(self) -> np.ndarray:
        segs = self.segments
        direction = segs[:, 2:] - segs[:, :2]
        direction /= np.linalg.norm(direction, axis=1)[:, None]
        # Left-hand normal of the direction vector; fix the sign per wall below.
        normals = np.column_stack([-direction[:, 1], direction[:, 0]])
        centre = np.array(
            [self.exit_x, self.exit_y + 0.5 * (self.funnel_height + self.box_height)]
        )
        midpoints = 0.5 * (segs[:, :2] + segs[:, 2:])
        flip = np.einsum("ij,ij->i", centre - midpoints, normals) < 0
        normals[flip] *= -1
        return normals

    # -- distances ------------------------------------------------------------------------
    def closest_points(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Closest point on every wall segment to every point.

        Parameters
        ----------
        points : array_like, shape (N, 2)
            Points in the hopper frame.

        Returns
        -------
        closest : ndarray, shape (N, M, 2)
            Closest point on each of the M segments (an exit corner when the point lies
            beyond the segment's end).
        distance : ndarray, shape (N, M)
            Unsigned distance to it.
        """
        pts = np.ascontiguousarray(np.atleast_2d(np.asarray(points, dtype=np.float64)))
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise ValueError(f"points must have shape (N, 2), got {pts.shape}")
        return _closest_points(pts, self.segments)

    def signed_distances(self, points: np.ndarray) -> np.ndarray:
        """Distance to each wall segment, positive on the chamber side, ``(N, M)``.

        The sign is that of the side of the wall's line the point is on; the magnitude is
        the distance to the segment itself (so near an exit corner it is the distance to
        the corner).
        """
        pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
        _, distance = self.closest_points(pts)
        segs = self.segments
        side = np.einsum("nmk,mk->nm", pts[:, None, :] - segs[None, :, :2], self.inward_normals)
        return np.where(side < 0, -distance, distance)

    def contains(self, points: np.ndarray, radius: np.ndarray | float = 0.0) -> np.ndarray:
        """Whether each point lies inside the chamber, above the exit line.

        Parameters
        ----------
        points : array_like, shape (N, 2)
        radius : float or array_like, shape (N,)
            Require at least this clearance from every wall (0: the centre is inside).

        Returns
        -------
        ndarray of bool, shape (N,)
        """
        pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
        left, right = self.x_limits_at(pts[:, 1])
        inside = (pts[:, 1] > self.exit_y) & (pts[:, 0] > left) & (pts[:, 0] < right)
        if self.lid:
            inside &= pts[:, 1] < self.top_y
        r = np.broadcast_to(np.asarray(radius, dtype=float), (pts.shape[0],))
        if np.any(r > 0):
            inside &= np.all(self.signed_distances(pts) > r[:, None], axis=1)
        return inside

    def cut_by_wall(
        self, points: np.ndarray, radius: np.ndarray | float, tolerance: float = 0.0
    ) -> np.ndarray:
        """Whether each disk upstream of the exit reaches into a wall (or lies outside).

        A disk of radius ``radius`` centred at ``points`` is cut when its centre is
        upstream of the exit line and either outside the chamber or closer than
        ``radius - tolerance`` to a wall: its image is partly hidden by the wall
        material, so it is not "fully in view". Disks past the exit are never cut.

        Parameters
        ----------
        points : array_like, shape (N, 2)
        radius : float or array_like, shape (N,)
        tolerance : float
            Penetration allowed before a disk counts as cut (same units).

        Returns
        -------
        ndarray of bool, shape (N,)
        """
        pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
        r = np.broadcast_to(np.asarray(radius, dtype=float), (pts.shape[0],))
        upstream = ~self.passed_exit(pts)
        if len(pts) == 0:
            return np.zeros(0, dtype=bool)
        signed = self.signed_distances(pts)
        return upstream & ((signed.min(axis=1) < r - tolerance) | ~self.contains(pts))

    def passed_exit(self, points: np.ndarray) -> np.ndarray:
        """Whether each point is downstream of the exit line (has left the hopper)."""
        pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
        return pts[:, 1] < self.exit_y

    # -- conversions ----------------------------------------------------------------------
    def scaled(self, factor: float) -> Hopper:
        """The same hopper with every length multiplied by ``factor`` (angles unchanged)."""
        if not factor > 0:
            raise ParameterError(f"scale factor must be positive, got {factor!r}")
        return replace(
            self,
            exit_width=self.exit_width * factor,
            funnel_height=self.funnel_height * factor,
            box_height=self.box_height * factor,
            exit_x=self.exit_x * factor,
            exit_y=self.exit_y * factor,
        )

    def to_dict(self) -> dict:
        """Plain-dict form (for JSON provenance)."""
        return asdict(self)


@dataclass(frozen=True)
class PixelFrame:
    """Conversion between the hopper frame and image pixels.

    Parameters
    ----------
    origin_px : (float, float)
        Image position ``(x, y)`` in pixels of the hopper-frame origin (the exit centre).
    px_per_unit : float
        Pixels per hopper-frame length unit (e.g. per simulation unit R, or per mm).
    flow : {"down", "up"}
        Direction the particles move in the image. ``"down"``: the pile is above the exit
        in the image (gravity-driven beads). ``"up"``: the pile is below the exit (buoyant
        oil droplets in raw emulsion videos). The image is a reflection of the hopper frame
        in y for ``"up"``, so left and right are kept.

    Examples
    --------
    >>> f = PixelFrame(origin_px=(100.0, 50.0), px_per_unit=10.0, flow="down")
    >>> f.to_pixels([[1.0, 2.0]])
    array([[110.,  30.]])
    >>> f.from_pixels(f.to_pixels([[1.0, 2.0]]))
    array([[1., 2.]])
    """

    origin_px: tuple[float, float]
    px_per_unit: float
    flow: str = "down"

    def __post_init__(self):
        if self.flow not in ("down", "up"):
            raise ParameterError(f"flow must be 'down' or 'up', got {self.flow!r}")
        if not self.px_per_unit > 0:
            raise ParameterError(f"px_per_unit must be positive, got {self.px_per_unit!r}")

    @property
    def _y_sign(self) -> float:
        # Image y grows downward; with flow "down" hopper-upstream (+y) is image-up (-y).
        return -1.0 if self.flow == "down" else 1.0

    def to_pixels(self, points: np.ndarray) -> np.ndarray:
        """Hopper-frame points ``(N, 2)`` to image pixels ``(N, 2)``."""
        pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
        ox, oy = self.origin_px
        return np.column_stack(
            [ox + pts[:, 0] * self.px_per_unit, oy + self._y_sign * pts[:, 1] * self.px_per_unit]
        )

    def from_pixels(self, points_px: np.ndarray) -> np.ndarray:
        """Image pixels ``(N, 2)`` to hopper-frame points ``(N, 2)``."""
        pts = np.atleast_2d(np.asarray(points_px, dtype=np.float64))
        ox, oy = self.origin_px
        return np.column_stack(
            [
                (pts[:, 0] - ox) / self.px_per_unit,
                self._y_sign * (pts[:, 1] - oy) / self.px_per_unit,
            ]
        )

    def length_to_pixels(self, length: np.ndarray | float) -> np.ndarray | float:
        """A length (or radii) in hopper units to pixels."""
        return np.asarray(length) * self.px_per_unit

    def length_from_pixels(self, length_px: np.ndarray | float) -> np.ndarray | float:
        """A length in pixels to hopper units."""
        return np.asarray(length_px) / self.px_per_unit
