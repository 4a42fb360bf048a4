"""Synthetic stills: painting disks and hopper walls in a material's look, and their truth.

:func:`draw_frame` paints disks (image px) and the walls; :func:`truth_table` flags each
disk (cut by the frame, cut by a wall, in view, in the hopper); :func:`synthetic_frame`
draws a settled pile in a hopper and :func:`scatter_frame` isolated disks on a plain
background (a calibration image). The painting gives radiance (0..1); the one camera
model, :func:`clogkit.artificial.camera.expose`, turns it into the 8-bit frame.
Coordinates are image pixels (x right, y down), pixel centres at integer coordinates,
like trackpy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from clogkit.artificial.camera import Camera, expose
from clogkit.artificial.geometry import (
    _check_material,
    default_flow,
    default_polydispersity,
    make_hopper,
)
from clogkit.artificial.packing import _PACKING, pack_disks
from clogkit.errors import renamed_keywords
from clogkit.hopper import Hopper, PixelFrame


@dataclass(frozen=True)
class SyntheticFrame:
    """One synthetic frame and its truth.

    Attributes
    ----------
    image : ndarray, uint8
        (H, W) grey (emulsion) or (H, W, 3) RGB (hydrogel).
    truth : pandas.DataFrame
        One row per particle with its centre inside the image: ``x, y, r`` (px, image
        coordinates), ``edge`` (cut by the image border), ``wall`` (cut by a wall),
        ``in_view`` (neither), ``in_hopper`` (centre upstream of the exit, in the chamber).
    hopper : Hopper
        The true geometry, lengths in px.
    pixel_frame : PixelFrame
        Hopper frame to image (``px_per_unit = 1``).
    material : {"emulsion", "hydrogel"}
    """

    image: np.ndarray
    truth: pd.DataFrame
    hopper: Hopper
    pixel_frame: PixelFrame
    material: str


def _wall_mask(hopper: Hopper, pixel_frame: PixelFrame, shape) -> np.ndarray:
    """Coverage (0..1, anti-aliased) of the walls at every pixel."""
    height, width = shape
    jj, ii = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    pts = pixel_frame.from_pixels(np.column_stack([jj.ravel(), ii.ravel()]))
    hx, hy = pts[:, 0], pts[:, 1]
    left, right = hopper.x_limits_at(hy)
    # signed distance (px) into the wall, for each side, approximated through the
    # wall normal: horizontal gap times sin(angle) on the funnel, plain gap on the box.
    height_in = np.clip(hy - hopper.exit_y, 0.0, None)
    on_funnel = height_in < hopper.funnel_height
    sl = np.where(on_funnel, math.sin(math.radians(hopper.left_angle_deg)), 1.0)
    sr = np.where(on_funnel, math.sin(math.radians(hopper.right_angle_deg)), 1.0)
    depth = np.maximum((left - hx) * sl, (hx - right) * sr)
    # walls only upstream of the exit line; anti-alias that edge too
    depth = np.minimum(depth, hy - hopper.exit_y)
    return np.clip(depth + 0.5, 0.0, 1.0).reshape(height, width)


_EMULSION = {
    "background": 0.55,
    "wall": 0.30,
    "interior": 0.86,
    "centre_boost": 0.04,
    "rim": 0.14,
    "rim_width": 0.18,  # fraction of the radius, just inside the boundary
}
_HYDROGEL = {
    "background": np.array([0.70, 0.74, 0.70]),
    "wall": np.array([0.45, 0.50, 0.60]),
    "centre": np.array([0.80, 0.98, 0.70]),
    "edge": np.array([0.10, 0.40, 0.14]),
    "rim_start": 0.78,  # the refracting rim of the bead starts here (fraction of r)
}


@renamed_keywords(look="material")
def draw_frame(
    x: np.ndarray,
    y: np.ndarray,
    r: np.ndarray,
    shape: tuple[int, int],
    *,
    material: str = "emulsion",
    hopper: Hopper | None = None,
    pixel_frame: PixelFrame | None = None,
    noise: float = 0.02,
    blur: float = 1.0,
    illumination: float = 0.1,
    seed: int | None = 0,
) -> np.ndarray:
    """Draw disks (image px) and, if given, the hopper walls in one of the two materials.

    Parameters
    ----------
    x, y, r : array_like
        Disk centres and radii in image pixels.
    shape : (H, W)
    material : {"emulsion", "hydrogel"}
    hopper, pixel_frame : optional
        Walls to draw (drawn over the disks).
    noise : float
        Read noise: standard deviation of additive Gaussian noise, a fraction of the
        intensity range.
    blur : float
        Gaussian blur of the optics, sigma in px (0: none).
    illumination : float
        Relative amplitude of uneven lighting: a linear gradient of ``illumination``
        across the frame and a vignette losing ``illumination / 2`` at the corners
        (:meth:`clogkit.artificial.camera.Camera.from_illumination`; 0: even lighting).
    seed : int or None
        Seed of the noise.

    Returns
    -------
    ndarray, uint8: (H, W) for emulsion, (H, W, 3) for hydrogel.
    """
    from clogkit.artificial.kernels import nearest_disk_map

    _check_material(material)
    height, width = int(shape[0]), int(shape[1])
    # writable copies: numba compiles again for read-only arrays (docs/architecture.md)
    x = np.array(x, dtype=np.float64)
    y = np.array(y, dtype=np.float64)
    r = np.array(r, dtype=np.float64)
    owner, dist = nearest_disk_map(height, width, x, y, r, 1.0)
    has = owner >= 0
    rr = np.where(has, r[np.maximum(owner, 0)], 1.0) if len(r) else np.ones(owner.shape)
    dd = np.where(has, dist, np.inf)
    cover = np.clip(rr - dd + 0.5, 0.0, 1.0)  # anti-aliased disk coverage
    rho = np.where(has, dd / rr, 2.0)
    if material == "emulsion":
        p = _EMULSION
        inner = rr * (1.0 - p["rim_width"])
        cover_in = np.clip(inner - dd + 0.5, 0.0, 1.0)
        interior = p["interior"] + p["centre_boost"] * (1 - np.clip(rho, 0, 1) ** 2)
        img = p["background"] * (1 - cover) + p["rim"] * (cover - cover_in) + interior * cover_in
        if hopper is not None:
            mat = _wall_mask(hopper, pixel_frame, (height, width))
            img = img * (1 - mat) + p["wall"] * mat
    else:
        p = _HYDROGEL
        t = np.clip((rho - p["rim_start"]) / 0.06, 0.0, 1.0)[..., None]
        bead = p["centre"] * (1 - t) + p["edge"] * t
        img = p["background"] * (1 - cover[..., None]) + bead * cover[..., None]
        if hopper is not None:
            mat = _wall_mask(hopper, pixel_frame, (height, width))[..., None]
            img = img * (1 - mat) + p["wall"] * mat
    camera = Camera.from_illumination(illumination, blur=blur, noise=noise)
    return expose(img, camera, np.random.default_rng(seed))


def truth_table(x, y, r, shape, hopper, pixel_frame, *, wall_tol=0.0) -> pd.DataFrame:
    """Truth flags of disks drawn at (x, y, r) px in a frame of ``shape`` with ``hopper``.

    Returns a table ``x, y, r, edge, wall, in_view, in_hopper``: ``edge`` cut by the
    frame, ``wall`` upstream of the exit and cut by (closer than r - ``wall_tol`` to) or
    outside a wall, ``in_view`` neither, ``in_hopper`` inside the hopper upstream of the
    exit. ``pixel_frame`` maps the hopper's units to pixels.
    """
    height, width = shape
    hxy = pixel_frame.from_pixels(np.column_stack([x, y]))
    edge = (x - r < -0.5) | (y - r < -0.5) | (x + r > width - 0.5) | (y + r > height - 0.5)
    inside = hopper.contains(hxy)
    upstream = hxy[:, 1] > hopper.exit_y
    # disk radii and the 0.5 px allowance are in px; the hopper is in its own units
    scale = pixel_frame.px_per_unit
    wall = hopper.cut_by_wall(hxy, np.asarray(r) / scale, (wall_tol + 0.5) / scale)
    return pd.DataFrame(
        {
            "x": x,
            "y": y,
            "r": r,
            "edge": edge,
            "wall": wall,
            "in_view": ~(edge | wall),
            "in_hopper": inside & upstream,
        }
    )


@renamed_keywords(look="material")
def synthetic_frame(
    shape: tuple[int, int] = (512, 512),
    *,
    material: str = "emulsion",
    diameter: float = 24.0,
    polydispersity: float | None = None,
    n: int | None = None,
    exit_width: float | None = None,
    wall_angle_deg: float = 34.0,
    right_wall_angle_deg: float | None = None,
    flow: str | None = None,
    noise: float = 0.02,
    blur: float = 1.0,
    illumination: float = 0.1,
    fill: float = 0.85,
    seed: int | None = 0,
) -> SyntheticFrame:
    """A still of a dense pile in a hopper, with its truth.

    Parameters
    ----------
    shape : (H, W)
    material : {"emulsion", "hydrogel"}
    diameter : float
        Mean particle diameter, px.
    polydispersity : float, optional
        Default :func:`default_polydispersity` of the material.
    n : int, optional
        Number of particles; default: enough to fill ``fill`` of the chamber in view.
    exit_width : float, optional
        Exit width, px; default 1.5 × diameter.
    wall_angle_deg, right_wall_angle_deg : float
        Wall angles to the horizontal.
    flow : {"up", "down"}, optional
        Default :func:`default_flow` of the material.
    noise, blur, illumination : float
        See :func:`draw_frame`.
    fill : float
        Fraction of the chamber's in-view height the default ``n`` fills.
    seed : int or None

    Returns
    -------
    SyntheticFrame
    """
    _check_material(material)
    flow = default_flow(material) if flow is None else flow
    if polydispersity is None:
        polydispersity = default_polydispersity(material)
    exit_width = 1.5 * diameter if exit_width is None else exit_width
    hopper, frame = make_hopper(
        shape,
        exit_width=exit_width,
        wall_angle_deg=wall_angle_deg,
        right_wall_angle_deg=right_wall_angle_deg,
        flow=flow,
    )
    r0 = diameter / 2
    if n is None:
        upstream_room = frame.origin_px[1] if flow == "down" else shape[0] - 1 - frame.origin_px[1]
        target = fill * upstream_room
        ys = np.linspace(0.0, target, 300)
        left, right = hopper.x_limits_at(ys)
        area = np.trapezoid(right - left, ys)
        n = max(1, int(area * _PACKING / (math.pi * r0**2 * (1 + polydispersity**2))))
    pile = pack_disks(hopper, n, mean_radius=r0, polydispersity=polydispersity, seed=seed)
    pix = frame.to_pixels(pile[["x", "y"]].to_numpy())
    x, y, r = pix[:, 0], pix[:, 1], pile["r"].to_numpy()
    visible = (x >= 0) & (x <= shape[1] - 1) & (y >= 0) & (y <= shape[0] - 1)
    x, y, r = x[visible], y[visible], r[visible]
    image = draw_frame(
        x,
        y,
        r,
        shape,
        material=material,
        hopper=hopper,
        pixel_frame=frame,
        noise=noise,
        blur=blur,
        illumination=illumination,
        seed=seed,
    )
    truth = truth_table(x, y, r, shape, hopper, frame)
    return SyntheticFrame(
        image=image, truth=truth, hopper=hopper, pixel_frame=frame, material=material
    )


@renamed_keywords(look="material")
def scatter_frame(
    shape: tuple[int, int] = (256, 256),
    *,
    material: str = "emulsion",
    diameter: float = 24.0,
    polydispersity: float = 0.05,
    n: int = 30,
    noise: float = 0.02,
    blur: float = 1.0,
    illumination: float = 0.1,
    seed: int | None = 0,
) -> tuple[np.ndarray, pd.DataFrame]:
    """Isolated, non-touching particles on plain background (a calibration image).

    Returns
    -------
    image : ndarray, uint8
    truth : pandas.DataFrame with ``x, y, r, edge``
    """
    rng = np.random.default_rng(seed)
    xs, ys, rs = [], [], []
    tries = 0
    while len(xs) < n and tries < 100 * n:
        tries += 1
        rr = diameter / 2 * (1 + polydispersity * rng.standard_normal())
        cx = rng.uniform(rr, shape[1] - 1 - rr)
        cy = rng.uniform(rr, shape[0] - 1 - rr)
        if all(
            (cx - a) ** 2 + (cy - b) ** 2 > (rr + c + 0.3 * diameter) ** 2
            for a, b, c in zip(xs, ys, rs)
        ):
            xs.append(cx)
            ys.append(cy)
            rs.append(rr)
    x, y, r = np.array(xs), np.array(ys), np.array(rs)
    image = draw_frame(
        x,
        y,
        r,
        shape,
        material=material,
        noise=noise,
        blur=blur,
        illumination=illumination,
        seed=seed,
    )
    edge = (x - r < -0.5) | (y - r < -0.5) | (x + r > shape[1] - 0.5) | (y + r > shape[0] - 0.5)
    return image, pd.DataFrame({"x": x, "y": y, "r": r, "edge": edge})
