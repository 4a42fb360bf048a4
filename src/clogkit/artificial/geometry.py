"""Hopper geometry of the synthetic frames and videos: placement in the image, arches.

A :class:`clogkit.hopper.Hopper` in pixel lengths (exit centre at the hopper-frame origin,
``y`` upstream), inclined walls that run to near the image sides and vertical box walls
above them, and the :class:`clogkit.hopper.PixelFrame` that maps it into the image; the
materials' default flow direction and size spread; the centres of a scripted arch.
"""

from __future__ import annotations

import math

import numpy as np

from clogkit.errors import ParameterError
from clogkit.hopper import Hopper, PixelFrame
from clogkit.tables import MATERIALS


def default_flow(material: str) -> str:
    """Flow direction in the image for a material: ``"up"`` (emulsion) or ``"down"``."""
    _check_material(material)
    return "up" if material == "emulsion" else "down"


def default_polydispersity(material: str) -> float:
    """Relative size spread σ_d/d of a material: 0.03 (emulsion) or 0.04 (hydrogel), the
    paper's values."""
    _check_material(material)
    return 0.03 if material == "emulsion" else 0.04


def _check_material(material: str) -> None:
    if material not in MATERIALS:
        raise ParameterError(f"material must be one of {', '.join(MATERIALS)}, got {material!r}")


def make_hopper(
    shape: tuple[int, int],
    *,
    exit_width: float,
    wall_angle_deg: float = 34.0,
    right_wall_angle_deg: float | None = None,
    flow: str = "down",
    exit_fraction: float = 0.78,
    exit_x: float | None = None,
    side_margin: float = 0.06,
) -> tuple[Hopper, PixelFrame]:
    """A hopper placed in an image of ``shape``, lengths in px.

    Parameters
    ----------
    shape : (H, W)
    exit_width : float
        Exit width w, px.
    wall_angle_deg, right_wall_angle_deg : float
        Wall angles to the horizontal, degrees.
    flow : {"down", "up"}
        Image direction of the flow; the exit sits at ``exit_fraction`` of the height from
        the upstream side.
    exit_fraction : float
        Where the exit line lies, as a fraction of the image height from the pile's side.
    exit_x : float, optional
        Image x of the exit centre (default: the middle).
    side_margin : float
        Gap between the top of the inclined walls and the image sides, fraction of W.

    Returns
    -------
    hopper, pixel_frame
    """
    height, width = int(shape[0]), int(shape[1])
    ex = 0.5 * (width - 1) if exit_x is None else float(exit_x)
    ey = exit_fraction * (height - 1) if flow == "down" else (1 - exit_fraction) * (height - 1)
    right = wall_angle_deg if right_wall_angle_deg is None else right_wall_angle_deg
    # The funnel rises until the nearer wall is side_margin*W from the image side.
    room_left = ex - exit_width / 2 - side_margin * width
    room_right = (width - 1) - ex - exit_width / 2 - side_margin * width
    if room_left <= 0 or room_right <= 0:
        raise ParameterError("exit too wide for the image")
    funnel = min(
        room_left * math.tan(math.radians(wall_angle_deg)),
        room_right * math.tan(math.radians(right)),
    )
    upstream_room = ey if flow == "down" else (height - 1) - ey
    funnel = min(funnel, 0.95 * upstream_room)
    box = max(upstream_room - funnel + 4.0 * exit_width, 1.0)
    hopper = Hopper(
        exit_width=float(exit_width),
        wall_angle_deg=float(wall_angle_deg),
        right_wall_angle_deg=None if right_wall_angle_deg is None else float(right),
        funnel_height=float(funnel),
        box_height=float(box),
    )
    return hopper, PixelFrame(origin_px=(ex, ey), px_per_unit=1.0, flow=flow)


def arch_positions(hopper: Hopper, radii: np.ndarray) -> np.ndarray:
    """Centres (hopper frame) of a straight chain of touching disks spanning the exit.

    The chain is horizontal, its end disks touch the two inclined walls and neighbours
    touch each other. For one disk, it rests on the walls (or on the exit corners when it
    is too small to reach the wall faces).

    Returns
    -------
    ndarray (k, 2)
    """
    radii = np.asarray(radii, dtype=float)
    k = radii.size
    ta = math.tan(math.radians(hopper.left_angle_deg))
    tb = math.tan(math.radians(hopper.right_angle_deg))
    sa = math.sin(math.radians(hopper.left_angle_deg))
    sb = math.sin(math.radians(hopper.right_angle_deg))
    (xl, y0), (xr, _) = hopper.exit_corners
    chain = float(np.sum(radii[:-1] + radii[1:])) if k > 1 else 0.0
    # x_left(h) = xl - h/ta ; x_right(h) = xr + h/tb ; ends at r/sin from the walls
    # (xr + h/tb - r_last/sb) - (xl - h/ta + r_first/sa) = chain
    need = chain + radii[0] / sa + radii[-1] / sb - (xr - xl)
    h = need / (1.0 / ta + 1.0 / tb)
    x_first = xl - h / ta + radii[0] / sa
    # the contact point on each wall must lie above the exit corner
    foot_l = h - radii[0] * math.cos(math.radians(hopper.left_angle_deg))
    if k == 1 and foot_l < 0:
        # resting on the two corners instead
        half = 0.5 * (xr - xl)
        if radii[0] <= half:
            raise ParameterError("a single-disk arch needs a disk wider than the exit")
        return np.array([[0.5 * (xl + xr), y0 + math.sqrt(radii[0] ** 2 - half**2)]])
    if h < 0:
        raise ParameterError("the exit is too narrow for an arch of this many disks")
    offsets = np.concatenate([[0.0], np.cumsum(radii[:-1] + radii[1:])])
    foot_r = h - radii[-1] * math.cos(math.radians(hopper.right_angle_deg))
    if k > 1 and (foot_l < 0 or foot_r < 0):
        # the end disks rest on the exit corners: xr - xl = chain + both corner offsets
        def excess(hh):
            return (
                (xr - xl)
                - chain
                - math.sqrt(max(radii[0] ** 2 - hh**2, 0.0))
                - math.sqrt(max(radii[-1] ** 2 - hh**2, 0.0))
            )

        top = min(radii[0], radii[-1])
        if excess(0.0) > 0:
            raise ParameterError("the exit is too wide for an arch of this many disks")
        lo_h, hi_h = 0.0, top
        for _ in range(60):
            mid = 0.5 * (lo_h + hi_h)
            lo_h, hi_h = (mid, hi_h) if excess(mid) < 0 else (lo_h, mid)
        h = 0.5 * (lo_h + hi_h)
        x_first = xl + math.sqrt(max(radii[0] ** 2 - h**2, 0.0))
    xs = x_first + offsets
    return np.column_stack([xs, np.full(k, y0 + h)])


def _apex(hopper: Hopper) -> np.ndarray:
    (xl, y0), (xr, _) = hopper.exit_corners
    ta = math.tan(math.radians(hopper.left_angle_deg))
    tb = math.tan(math.radians(hopper.right_angle_deg))
    # walls: x = xl - h/ta, x = xr + h/tb  -> meet at h = -(xr - xl)/(1/ta + 1/tb)
    h = -(xr - xl) / (1.0 / ta + 1.0 / tb)
    return np.array([xl - h / ta, y0 + h])
