"""Synthetic hopper frames and trial videos with known truth, for testing the analysis.

In the spirit of trackpy's ``artificial`` module: draw what the lab's camera would see,
keep the truth beside it, and let the tests (and anyone tuning the detector) compare.
This module is independent of the simulator's renderer (:mod:`clogkit.sim.render`): the
particle motion here is a cheap kinematic model (gravity steps plus overlap projection),
not the bubble model, and the drawing code is its own.

Two materials, after the paper's two experiments:

``"emulsion"``
    grey-scale, back-lit oil droplets: a bright disk with a dark rim on a grey
    background, the parafilm spacer that forms the hopper walls darker still; droplets
    rise, so the flow goes **up** the image.
``"hydrogel"``
    colour (RGB): green translucent beads, darker at their edge, on a light background,
    acrylic hopper blocks grey-blue; flow **down** the image.

Both take ``noise`` (Gaussian, in units of the full intensity range), ``blur`` (Gaussian
sigma, px) and ``illumination`` (relative amplitude of a smooth brightness gradient and
vignette).

Geometry: a :class:`clogkit.hopper.Hopper` in pixel lengths (exit centre at the
hopper-frame origin, ``y`` upstream), inclined walls that run to near the image sides and
vertical box walls above them, and the :class:`clogkit.hopper.PixelFrame` that maps it
into the image. The *walls* are everything upstream of the exit line and outside
the chamber; downstream of the exit line the view is open (where drained particles fall).

Coordinates of the truth tables are image pixels (x right, y down), pixel centres at
integer coordinates, like trackpy.

Examples
--------
>>> from clogkit.artificial import synthetic_frame
>>> sf = synthetic_frame((256, 256), material="hydrogel", diameter=24.0, seed=1)
>>> sf.image.shape, sf.image.dtype.name
((256, 256, 3), 'uint8')
>>> bool(sf.truth["in_view"].sum() > 20)
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

# the one scorer of detections against this package's truth (see scoring.py)
from clogkit.artificial.scoring import fully_in_view, score_detections, summary_line  # noqa: F401
from clogkit.errors import ParameterError, renamed_keywords
from clogkit.hopper import Hopper, PixelFrame
from clogkit.tables import MATERIALS

#: Packing fraction the pile reaches after settling (hexagonal order with defects).
_PACKING = 0.84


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


# ---------------------------------------------------------------------------------------
# geometry
# ---------------------------------------------------------------------------------------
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


# ---------------------------------------------------------------------------------------
# packing and motion
# ---------------------------------------------------------------------------------------
def _fill_height(hopper: Hopper, n: int, mean_r: float, poly: float) -> float:
    """Height above the exit that n disks fill at the settled packing fraction."""
    area = n * math.pi * mean_r**2 * (1 + poly**2) / _PACKING
    lo, hi = 0.0, hopper.funnel_height + hopper.box_height
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        ys = np.linspace(0.0, mid, 200)
        left, right = hopper.x_limits_at(ys)
        if np.trapezoid(right - left, ys) < area:
            lo = mid
        else:
            hi = mid
    return hi


def _walls_project(x, y, r, mobile, hopper: Hopper, closed_exit: bool) -> None:
    """Push disks out of the walls (in place). Material: upstream of the exit, outside."""
    pts = np.column_stack([x, y])
    closest, dist = hopper.closest_points(pts)
    left, right = hopper.x_limits_at(y)
    inside = (y < hopper.exit_y) | ((x > left) & (x < right))
    for k in range(closest.shape[1]):
        cx, cy, dk = closest[:, k, 0], closest[:, k, 1], dist[:, k]
        hit = mobile & (dk < r)
        if not hit.any():
            continue
        with np.errstate(invalid="ignore", divide="ignore"):
            ux = (x - cx) / dk
            uy = (y - cy) / dk
        bad = ~inside | (dk < 1e-9)
        if bad.any():
            normal = hopper.inward_normals[k]
            ux = np.where(bad, normal[0], ux)
            uy = np.where(bad, normal[1], uy)
        push = np.where(hit, np.where(inside, r - dk, r + dk), 0.0)
        x += push * ux
        y += push * uy
    if closed_exit:
        low = mobile & (y < hopper.exit_y + r)
        y[low] = hopper.exit_y + r[low]


def _pairs_project(x, y, r, mobile, relax: float = 1.0) -> int:
    """One Jacobi sweep removing pair overlaps (in place); returns the overlap count."""
    from scipy.spatial import cKDTree

    pts = np.column_stack([x, y])
    pairs = cKDTree(pts).query_pairs(2.0 * float(r.max()), output_type="ndarray")
    if len(pairs) == 0:
        return 0
    i, j = pairs[:, 0], pairs[:, 1]
    dx = x[j] - x[i]
    dy = y[j] - y[i]
    dist = np.hypot(dx, dy)
    overlap = r[i] + r[j] - dist
    keep = overlap > 0
    if not keep.any():
        return 0
    i, j, dx, dy, dist, overlap = i[keep], j[keep], dx[keep], dy[keep], dist[keep], overlap[keep]
    dist = np.maximum(dist, 1e-9)
    ux, uy = dx / dist, dy / dist
    mi = mobile[i].astype(float)
    mj = mobile[j].astype(float)
    share = mi + mj
    share[share == 0] = 1.0
    wi = relax * overlap * mi / share
    wj = relax * overlap * mj / share
    ddx = np.zeros_like(x)
    ddy = np.zeros_like(y)
    np.add.at(ddx, i, -wi * ux)
    np.add.at(ddy, i, -wi * uy)
    np.add.at(ddx, j, wj * ux)
    np.add.at(ddy, j, wj * uy)
    # Jacobi: a disk pushed by several neighbours moves by their mean, not their sum.
    count = np.bincount(np.concatenate([i, j]), minlength=x.size).astype(float)
    count = np.maximum(count, 1.0) ** 0.35
    x += ddx / count
    y += ddy / count
    return int(keep.sum())


def _fixed_project(x, y, r, mobile) -> None:
    """Push free disks fully out of the fixed ones (in place): a scripted arch is hard."""
    fixed = np.flatnonzero(~mobile)
    if fixed.size == 0:
        return
    free = np.flatnonzero(mobile)
    for _ in range(2):
        dx = x[free][:, None] - x[fixed][None, :]
        dy = y[free][:, None] - y[fixed][None, :]
        dist = np.maximum(np.hypot(dx, dy), 1e-9)
        overlap = r[free][:, None] + r[fixed][None, :] - dist
        hit = overlap > 0
        if not hit.any():
            return
        push = np.where(hit, overlap, 0.0)
        x[free] += np.sum(push * dx / dist, axis=1)
        y[free] += np.sum(push * dy / dist, axis=1)


def _relax(
    x,
    y,
    r,
    mobile,
    hopper,
    *,
    sweeps,
    gravity_step,
    rng,
    jitter=0.0,
    closed_exit=False,
    lower_bound=None,
):
    for _ in range(sweeps):
        if gravity_step:
            y[mobile] -= gravity_step
        if jitter:
            x[mobile] += rng.normal(0.0, jitter, mobile.sum())
            y[mobile] += rng.normal(0.0, jitter, mobile.sum())
        _pairs_project(x, y, r, mobile)
        _walls_project(x, y, r, mobile, hopper, closed_exit)
        if lower_bound is not None:
            np.maximum(y, lower_bound, out=y)


def pack_disks(
    hopper: Hopper,
    n: int,
    *,
    mean_radius: float,
    polydispersity: float = 0.03,
    seed: int | None = 0,
    disorder: float = 0.15,
    sweeps: int = 40,
    big: float | None = None,
) -> pd.DataFrame:
    """A dense, settled pile of ``n`` polydisperse disks in the hopper (exit closed).

    Disks are put on a randomly rotated and shifted hexagonal lattice filling the chamber
    from the exit up, given Gaussian radii, jittered by ``disorder`` × radius, and then
    settled under gravity by overlap projection (a few Jacobi sweeps with a closed exit,
    then sweeps without gravity to remove the overlaps it leaves). Seeded and fast
    (~0.1 s for 800 disks).

    Parameters
    ----------
    hopper : Hopper
        Geometry (lengths in px or any unit; the returned positions are in its frame).
    n : int
        Number of disks.
    mean_radius : float
        Mean radius.
    polydispersity : float
        Standard deviation of the radii over their mean (radii clipped to ±3 sigma).
    seed : int or None
    disorder : float
        Jitter of the lattice, in radii, before settling.
    sweeps : int
        Settling sweeps.
    big : float, optional
        Make one disk (the lowest one near the axis) this many times the mean radius.

    Returns
    -------
    pandas.DataFrame
        ``x, y, r`` in the hopper frame, ordered from the exit upward.
    """
    if n < 1:
        raise ParameterError(f"n must be >= 1, got {n}")
    rng = np.random.default_rng(seed)
    spacing = 2.0 * mean_radius * (1.0 + 1.5 * polydispersity)
    top = _fill_height(hopper, int(n * 1.5) + 10, mean_radius, polydispersity) + 4 * mean_radius
    # lattice in a square that covers the chamber up to `top`
    left0, right0 = hopper.x_limits_at(np.array([0.0, top]))
    half = max(abs(left0).max(), abs(right0).max()) + top
    rows = int(2 * half / (spacing * math.sqrt(3) / 2)) + 2
    cols = int(2 * half / spacing) + 2
    jj, ii = np.meshgrid(np.arange(cols), np.arange(rows))
    lx = (jj + 0.5 * (ii % 2)) * spacing - half
    ly = ii * spacing * math.sqrt(3) / 2 - half
    angle = rng.uniform(0, math.pi / 3)
    c, s = math.cos(angle), math.sin(angle)
    off = rng.uniform(0, spacing, 2)
    px = c * lx.ravel() - s * ly.ravel() + off[0] + hopper.exit_x
    py = s * lx.ravel() + c * ly.ravel() + off[1] + hopper.exit_y + half
    pts = np.column_stack([px, py])
    ok = hopper.contains(pts, radius=mean_radius * 1.02) & (py > hopper.exit_y + mean_radius)
    pts = pts[ok]
    if len(pts) < n:
        raise ParameterError(f"the hopper holds only {len(pts)} disks of this size, not {n}")
    pts = pts[np.argsort(pts[:, 1] + 1e-6 * np.abs(pts[:, 0]))][:n]
    radii = mean_radius * (1.0 + polydispersity * np.clip(rng.standard_normal(n), -3, 3))
    x = pts[:, 0] + rng.normal(0.0, disorder * mean_radius, n)
    y = pts[:, 1] + rng.normal(0.0, disorder * mean_radius, n)
    if big is not None:
        lowness = np.abs(x - hopper.exit_x) + 0.5 * np.abs(y - hopper.exit_y - 6 * mean_radius)
        k = int(np.argmin(lowness))
        radii[k] = big * mean_radius
    mobile = np.ones(n, dtype=bool)
    _relax(
        x,
        y,
        radii,
        mobile,
        hopper,
        sweeps=sweeps,
        gravity_step=0.05 * mean_radius,
        rng=rng,
        closed_exit=True,
    )
    _relax(
        x, y, radii, mobile, hopper, sweeps=6 * sweeps, gravity_step=0.0, rng=rng, closed_exit=True
    )
    order = np.argsort(y)
    return pd.DataFrame({"x": x[order], "y": y[order], "r": radii[order]})


# ---------------------------------------------------------------------------------------
# drawing
# ---------------------------------------------------------------------------------------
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
        Standard deviation of additive Gaussian noise, fraction of the intensity range.
    blur : float
        Gaussian blur sigma, px (0: none).
    illumination : float
        Amplitude of a smooth brightness gradient and vignette (0: even lighting).
    seed : int or None

    Returns
    -------
    ndarray, uint8: (H, W) for emulsion, (H, W, 3) for hydrogel.
    """
    import cv2

    from clogkit.artificial.kernels import nearest_disk_map

    _check_material(material)
    height, width = int(shape[0]), int(shape[1])
    x = np.ascontiguousarray(x, dtype=np.float64)
    y = np.ascontiguousarray(y, dtype=np.float64)
    r = np.ascontiguousarray(r, dtype=np.float64)
    owner, dist = nearest_disk_map(height, width, x, y, r, 1.0)
    has = owner >= 0
    rr = np.where(has, r[np.maximum(owner, 0)], 1.0)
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
        img = img[..., None]
    else:
        p = _HYDROGEL
        t = np.clip((rho - p["rim_start"]) / 0.06, 0.0, 1.0)[..., None]
        bead = p["centre"] * (1 - t) + p["edge"] * t
        img = p["background"] * (1 - cover[..., None]) + bead * cover[..., None]
        if hopper is not None:
            mat = _wall_mask(hopper, pixel_frame, (height, width))[..., None]
            img = img * (1 - mat) + p["wall"] * mat
    if illumination:
        jj, ii = np.meshgrid(np.linspace(-0.5, 0.5, width), np.linspace(-0.5, 0.5, height))
        field_ = 1.0 + illumination * (0.6 * jj + 0.4 * ii - 0.8 * (jj**2 + ii**2))
        img = img * field_[..., None]
    img = img.astype(np.float32)
    if blur and blur > 0:
        img = cv2.GaussianBlur(img, (0, 0), float(blur), borderType=cv2.BORDER_REFLECT)
        if img.ndim == 2:
            img = img[..., None]
    if noise and noise > 0:
        rng = np.random.default_rng(seed)
        img = img + rng.normal(0.0, noise, img.shape).astype(np.float32)
    out = np.clip(np.rint(img * 255.0), 0, 255).astype(np.uint8)
    return out[..., 0] if material == "emulsion" else out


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


# ---------------------------------------------------------------------------------------
# videos
# ---------------------------------------------------------------------------------------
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
    for o in outcomes:
        if o not in ("drained", "clogged"):
            raise ParameterError(f"outcome must be drained or clogged, got {o!r}")
    if exit_width is None:
        exit_width = (2.2 if all(o == "drained" for o in outcomes) else 1.3) * diameter
    hopper, frame = make_hopper(
        shape, exit_width=exit_width, wall_angle_deg=wall_angle_deg, flow=flow
    )
    rng = np.random.default_rng(seed)
    r0 = diameter / 2
    step = speed * diameter
    n_clogged = sum(o == "clogged" for o in outcomes)
    if arch_sizes is None:
        arch_sizes = tuple(1 if exit_width / diameter < 1.1 else 2 for _ in range(n_clogged))
    if len(arch_sizes) != n_clogged:
        raise ParameterError("give one arch size per clogged trial")
    # image-bottom (downstream) limit in the hopper frame: particles below it are gone
    corners = frame.from_pixels(np.array([[0, 0], [0, shape[0] - 1]], dtype=float))
    gone_y = corners[:, 1].min() - diameter
    apex = _apex(hopper)

    frames_truth: list[pd.DataFrame] = []
    trial_rows = []
    images = []
    next_id = 0
    frame_index = 0
    clog_counter = 0
    for trial_no, outcome in enumerate(outcomes):
        sub = rng.integers(0, 2**31)
        pile = pack_disks(hopper, n, mean_radius=r0, polydispersity=polydispersity, seed=sub)
        x = pile["x"].to_numpy().copy()
        y = pile["y"].to_numpy().copy()
        r = pile["r"].to_numpy().copy()
        ids = np.arange(next_id, next_id + n)
        next_id += n
        mobile = np.ones(n, dtype=bool)
        arch_ids: tuple[int, ...] = ()
        arch_final = None
        if outcome == "clogged":
            k = int(arch_sizes[clog_counter])
            clog_counter += 1
            # choose k disks from the middle of the pile to become the arch
            mid = np.argsort(np.abs(y - np.median(y)) + 0.3 * np.abs(x - hopper.exit_x))[: 4 * k]
            chosen = np.sort(rng.choice(mid, size=k, replace=False))
            if k == 1:
                r[chosen] = max(r[chosen][0], 0.625 * exit_width)
            arch_final = arch_positions(hopper, r[chosen])  # left to right, as chosen
            mobile[chosen] = False
            arch_idx = chosen
            arch_ids = tuple(int(ids[c]) for c in chosen)
            # start far up: scale about the apex
            start = apex + 3.0 * (arch_final - apex)
            x[arch_idx], y[arch_idx] = start[:, 0], start[:, 1]
            # make room for them in the pile
            for _ in range(15):
                _pairs_project(x, y, r, mobile)
                _walls_project(x, y, r, mobile, hopper, closed_exit=True)
        start_frame = frame_index
        n_initial = None
        last_cross = -1
        drain_frame = -1
        t = 0
        still = 0
        active = np.ones(n, dtype=bool)
        while True:
            hxy = np.column_stack([x[active], y[active]])
            in_h = hopper.contains(hxy)
            count = int(in_h.sum())
            if n_initial is None:
                n_initial = count
            # record and draw this frame
            pix = frame.to_pixels(hxy)
            vis = (
                (pix[:, 0] >= 0)
                & (pix[:, 0] <= shape[1] - 1)
                & (pix[:, 1] >= 0)
                & (pix[:, 1] <= shape[0] - 1)
            )
            frames_truth.append(
                pd.DataFrame(
                    {
                        "frame": frame_index,
                        "particle": ids[active][vis],
                        "trial": trial_no,
                        "x": pix[vis, 0],
                        "y": pix[vis, 1],
                        "r": r[active][vis],
                        "in_hopper": in_h[vis],
                    }
                )
            )
            images.append(
                draw_frame(
                    pix[vis, 0],
                    pix[vis, 1],
                    r[active][vis],
                    shape,
                    material=material,
                    hopper=hopper,
                    pixel_frame=frame,
                    noise=noise,
                    blur=blur,
                    illumination=illumination,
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
            if outcome == "clogged" and t > closing_frames:
                # finished once nobody has left for settle_frames after the arch closed
                since = frame_index - 1 - max(last_cross, start_frame + closing_frames)
                if since > settle_frames:
                    break
            if t > max_frames:
                raise ParameterError("synthetic trial did not finish within max_frames")
            # move
            was_in = y > hopper.exit_y
            if arch_final is not None:
                s = max(1.0, 3.0 - 2.0 * t / closing_frames)
                pos = apex + s * (arch_final - apex)
                x[arch_idx], y[arch_idx] = pos[:, 0], pos[:, 1]
            substeps = 3
            for _ in range(substeps):
                moving = mobile & active
                y[moving] -= step / substeps
                jit = 0.02 * r0
                x[moving] += rng.normal(0.0, jit, moving.sum())
                for _ in range(5):
                    _pairs_project(x, y, r, mobile & active)
                    _walls_project(x, y, r, moving, hopper, closed_exit=False)
                    _fixed_project(x, y, r, mobile)
            crossed = active & was_in & (y <= hopper.exit_y)
            if crossed.any():
                last_cross = frame_index  # the frame about to be drawn shows it crossed
            elif outcome == "drained" and count > 0 and frame_index - last_cross > 4:
                # a drained trial must not jam: shake the particles near the exit
                near = (
                    active
                    & mobile
                    & (np.hypot(x - hopper.exit_x, y - hopper.exit_y) < 3 * diameter)
                )
                x[near] += rng.normal(0.0, 0.3 * r0, near.sum())
                y[near] += rng.normal(0.0, 0.3 * r0, near.sum())
                _walls_project(x, y, r, near, hopper, closed_exit=False)
            active &= y > gone_y
        # settle bookkeeping: particles in the hopper at the end
        hxy = np.column_stack([x[active], y[active]])
        n_remaining = int(hopper.contains(hxy).sum())
        end_frame = frame_index - 1
        trial_rows.append(
            {
                "trial": trial_no,
                "start_frame": start_frame,
                "end_frame": end_frame,
                "outcome": outcome,
                "clog_frame": last_cross if outcome == "clogged" else -1,
                "drain_frame": drain_frame,
                "n_initial": n_initial,
                "n_remaining": 0 if outcome == "drained" else n_remaining,
                "arch_size": len(arch_ids),
                "arch": arch_ids,
            }
        )
        # gap before the next refill (the hopper as it is)
        if trial_no < len(outcomes) - 1:
            for _ in range(gap_frames):
                images.append(images[-1].copy())
                last = frames_truth[-1].copy()
                last["frame"] = frame_index
                frames_truth.append(last)
                frame_index += 1
    truth = pd.concat(frames_truth, ignore_index=True)
    return SyntheticVideo(
        frames=np.stack(images),
        truth=truth,
        trials=pd.DataFrame(trial_rows),
        hopper=hopper,
        pixel_frame=frame,
        material=material,
        fps=fps,
        params={"diameter": diameter, "n": n, "exit_width": exit_width, "seed": seed},
    )
