"""A second, independent hopper-video world: plates, optics, lighting, tilt and codecs.

Why a second world: an analysis checked only on the renderer it was tuned on
(:mod:`clogkit.sim.render`) can fit that renderer rather than hoppers. This module draws
hopper videos with choices unlike the renderer's and unlike
:mod:`clogkit.artificial`'s:

- **walls are plates** of a given thickness (a 2 px line up to plates tens of px thick)
  whose end at the exit is cut ``"square"`` (perpendicular to the wall),
  ``"horizontal"``, ``"bevelled"`` (a knife edge rising outward at ``bevel_deg``) or
  ``"rounded"`` (a circular arc from the tip); beyond a plate the view is open again
  (thin lines: open on both sides). Plates carry a fixed texture (fine grain plus
  streaks along the wall), optionally a glare line along their inner face and a shadow
  cast into the chamber beside them;
- the **exit tips are the inner corners** of the plates, exactly the simulation's exit
  corners: every end shape keeps all wall material outward of the inner face line, so
  the truth w is the simulated w whatever the shape;
- **droplet optics** (grey, back-lit oil droplets: a transmission profile with a bright
  lensing core and a dark refracting band that reaches the boundary, a faint halo
  outside it) or **bead optics** (colour: Beer-Lambert absorption through the bead's
  thickness, a dark refracting edge and an off-centre specular highlight);
- **lighting**: a tilted gradient, vignetting and a per-frame flicker, applied to the
  light field (particles and plates alike);
- **camera tilt** (a rotation of the whole view about the exit, up to a degree), any
  frame size (the hopper is centred in it), both flow directions;
- **codecs**: FFV1 and MJPG through OpenCV (:func:`clogkit.io.video.write_video`), H.264
  through PyAV (``libx264``, yuv420p, CRF given), PNG/TIFF stills.

Particle motion is a clogkit bubble-model run (:func:`clogkit.sim.run.run_simulation`,
walls of zero thickness ending at the exit corners), so outcome and arch are exact:
the truth is the run's, mapped into the image. Coordinates of the truth are image
pixels (x right, y down), pixel centres at integers. Wall angles are to the image
horizontal (a tilted camera moves them by the tilt, as it does for a real camera).

This module must not import :mod:`clogkit.vision` (it is the analysis's test data).
"""

from __future__ import annotations

import itertools
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from clogkit.errors import ParameterError
from clogkit.hopper import Hopper
from clogkit.tables import MATERIALS

WALL_ENDS = ("square", "horizontal", "bevelled", "rounded")
CODECS = ("FFV1", "MJPG", "H264", "PNG")

#: A plate this thin or thinner is drawn as a line with the open view on both sides.
THIN_LINE = 3.0


@dataclass(frozen=True)
class WallStyle:
    """How the hopper walls look.

    Parameters
    ----------
    thickness : float
        Plate thickness perpendicular to the wall, px (at most :data:`THIN_LINE`: a line).
    end : {"square", "horizontal", "bevelled", "rounded"}
        Shape of the plate's end at the exit.
    bevel_deg : float
        ``"bevelled"``: angle of the end face above the horizontal, degrees, below the
        wall angle (a knife edge at the tip).
    level : float
        Plate transmission relative to the open view (0 black .. 1 as bright).
    texture : float
        Relative amplitude of the plate's grain and streaks.
    glare : float
        Brightness added along the plate's inner face (relative to the open view).
    shadow : float
        Relative darkening of the chamber beside the inclined walls (decays over
        ``shadow_px``).
    shadow_px : float
    """

    thickness: float = 12.0
    end: str = "horizontal"
    bevel_deg: float = 12.0
    level: float = 0.35
    texture: float = 0.08
    glare: float = 0.0
    shadow: float = 0.0
    shadow_px: float = 4.0

    def __post_init__(self):
        if self.end not in WALL_ENDS:
            raise ParameterError(f"end must be one of {', '.join(WALL_ENDS)}, got {self.end!r}")
        if not self.thickness >= 1.0:
            raise ParameterError(f"wall thickness must be at least 1 px, got {self.thickness}")
        if not 0.0 <= self.level <= 1.5:
            raise ParameterError(f"wall level must be in [0, 1.5], got {self.level}")


@dataclass(frozen=True)
class WorldSpec:
    """One video of the world.

    Parameters
    ----------
    material : {"emulsion", "hydrogel"}
        Emulsion droplets (grey, back-lit: lensing core, dark refracting band) or hydrogel
        beads (colour, Beer-Lambert absorption, dark edge, highlight).
    flow : {"down", "up"}
        Direction of the flow in the image.
    wall : WallStyle
    px_per_d : float
        Pixels per mean particle diameter.
    shape : (int, int), optional
        Frame ``(height, width)``, px; default: the chamber plus margins. The exit is
        centred horizontally, ``margin_d`` diameters (times 2) inside the downstream edge.
    tilt_deg : float
        Camera rotation (counter-clockwise in the image), |tilt| <= 1.
    lighting : float
        Amplitude of the light gradient and vignette.
    flicker : float
        Per-frame relative change of the exposure (standard deviation).
    noise : float
        Sensor noise, grey levels (0-255).
    blur : float
        Optical blur sigma, px.
    codec : {"FFV1", "MJPG", "H264", "PNG"}
    quality : int
        MJPG quality (1-100) or H.264 CRF (0-51).
    frames_moving, frames_still : int
        Frames spread over the flow, and frames of the final state.
    fps : float
    seed : int
    """

    material: str = "emulsion"
    flow: str = "down"
    wall: WallStyle = field(default_factory=WallStyle)
    px_per_d: float = 16.0
    shape: tuple[int, int] | None = None
    tilt_deg: float = 0.0
    lighting: float = 0.15
    flicker: float = 0.005
    noise: float = 2.0
    blur: float = 0.7
    codec: str = "FFV1"
    quality: int = 90
    frames_moving: int = 26
    frames_still: int = 14
    fps: float = 10.0
    margin_d: float = 1.5
    seed: int = 0

    def __post_init__(self):
        if self.material not in MATERIALS:
            raise ParameterError(
                f"material must be one of {', '.join(MATERIALS)}, got {self.material!r}"
            )
        if self.flow not in ("down", "up"):
            raise ParameterError(f"flow must be 'down' or 'up', got {self.flow!r}")
        if abs(self.tilt_deg) > 1.0:
            raise ParameterError(f"tilt must be within 1 degree, got {self.tilt_deg}")
        if self.codec not in CODECS:
            raise ParameterError(f"codec must be one of {', '.join(CODECS)}, got {self.codec!r}")
        if not self.px_per_d >= 6:
            raise ParameterError(f"px_per_d must be at least 6, got {self.px_per_d}")
        if self.frames_moving < 2 or self.frames_still < 3:
            raise ParameterError("frames_moving must be >= 2 and frames_still >= 3")

    def to_dict(self) -> dict:
        """Plain values."""
        return asdict(self)


# ---------------------------------------------------------------------------------------
# geometry: hopper frame (simulation units) -> image, and the wall plates
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class View:
    """Affine map from the hopper frame to image pixels (scale, flip, tilt, shift)."""

    scale: float
    flow: str
    tilt_deg: float
    exit_px: tuple[float, float]
    size: tuple[int, int]

    def to_image(self, pts) -> np.ndarray:
        """Hopper-frame points ``(N, 2)`` to image ``(x, y)`` px."""
        p = np.atleast_2d(np.asarray(pts, dtype=float)) * self.scale
        # image axes before tilt: x right, y down; upstream is image-up for flow "down"
        q = np.column_stack([p[:, 0], -p[:, 1] if self.flow == "down" else p[:, 1]])
        a = math.radians(self.tilt_deg)
        c, s = math.cos(a), math.sin(a)
        # counter-clockwise on screen (y down): x' = c x + s y, y' = -s x + c y
        rot = np.column_stack([c * q[:, 0] + s * q[:, 1], -s * q[:, 0] + c * q[:, 1]])
        return rot + np.asarray(self.exit_px)

    def direction(self, u) -> np.ndarray:
        """A hopper-frame direction as a unit image direction."""
        p = self.to_image(np.array([[0.0, 0.0], u])) - self.to_image([[0.0, 0.0]])
        return p[1] / np.linalg.norm(p[1])


def _wall_chains(hopper: Hopper, top: float):
    """Inner wall polylines of each side, from the exit corner up to height ``top``.

    Returns ``(left, right)``, each an ``(K, 2)`` array in the hopper frame; they meet
    the lid when the hopper has one and ``top`` reaches it.
    """
    segs = hopper.segments
    names = hopper.segment_names
    by = dict(zip(names, segs))
    chains = []
    for wall, box in (("left_wall", "left_box"), ("right_wall", "right_box")):
        pts = [by[wall][:2], by[wall][2:]]
        if box in by:
            pts.append(by[box][2:])
        chains.append(np.asarray(pts, dtype=float))
    return chains


def _offset_chain(chain: np.ndarray, dist: float, outward: float) -> np.ndarray:
    """The polyline offset by ``dist`` to its outer side (miter joins)."""
    out = []
    normals = []
    for a, b in itertools.pairwise(chain):
        d = (b - a) / np.linalg.norm(b - a)
        # outward: left chain goes up-left, its outside is to the left of travel for
        # outward=-1 ... choose the normal whose x has the sign of `outward`
        n = np.array([-d[1], d[0]])
        if np.sign(n[0]) != np.sign(outward) and abs(n[0]) > 1e-12:
            n = -n
        normals.append(n)
    out.append(chain[0] + dist * normals[0])
    for k in range(1, len(chain) - 1):
        n = normals[k - 1] + normals[k]
        n /= np.linalg.norm(n)
        cos_half = float(np.dot(n, normals[k]))
        out.append(chain[k] + dist / cos_half * n)
    out.append(chain[-1] + dist * normals[-1])
    return np.asarray(out)


def _line_hit(p, e, q, u) -> np.ndarray:
    """Intersection of the lines p + s e and q + t u."""
    a = np.array([[e[0], -u[0]], [e[1], -u[1]]])
    s, _ = np.linalg.solve(a, np.asarray(q) - np.asarray(p))
    return np.asarray(p) + s * np.asarray(e)


def _end_points(tip, wall_dir, outer_point, outward: float, style: WallStyle, scale: float):
    """Points of the plate's end face from the tip to the outer face (hopper frame)."""
    alpha = math.atan2(wall_dir[1], abs(wall_dir[0]))
    if style.end == "square":
        n = np.array([outward * math.sin(alpha), -math.cos(alpha)])
        return [tip, _line_hit(tip, n, outer_point, wall_dir)]
    if style.end == "horizontal":
        return [tip, _line_hit(tip, np.array([outward, 0.0]), outer_point, wall_dir)]
    if style.end == "bevelled":
        b = math.radians(min(style.bevel_deg, math.degrees(alpha) - 5.0))
        e = np.array([outward * math.cos(b), math.sin(b)])
        return [tip, _line_hit(tip, e, outer_point, wall_dir)]
    # rounded: an arc from the tip, tangent to the horizontal there, bending upstream
    t = style.thickness / scale
    # the arc's sagitta over the wall's chord, rho (1 - cos alpha), must exceed t
    rho = 1.3 * t / max(1.0 - math.cos(alpha), 0.05)
    centre = np.asarray(tip) + np.array([0.0, rho])
    # outer face: points q with (q - outer_point) x wall_dir = 0
    nrm = np.array([-wall_dir[1], wall_dir[0]])
    pts = [np.asarray(tip, dtype=float)]
    prev = float(np.dot(pts[0] - outer_point, nrm))
    for phi in np.linspace(0.0, math.pi * 0.95, 181)[1:]:
        p = centre + rho * np.array([outward * math.sin(phi), -math.cos(phi)])
        side = float(np.dot(p - outer_point, nrm))
        if np.sign(side) != np.sign(prev):
            f = prev / (prev - side)
            pts.append(pts[-1] + f * (p - pts[-1]))
            return pts
        pts.append(p)
        prev = side
    return [tip, _line_hit(tip, np.array([outward, 0.0]), outer_point, wall_dir)]


def plate_polygons(hopper: Hopper, style: WallStyle, scale: float, top: float):
    """The two wall plates as polygons in the hopper frame, and the chamber polygon.

    Returns
    -------
    plates : list of ndarray
        One ``(K, 2)`` polygon per plate (left, right); with a lid and ``top`` above it,
        one polygon holding both plates and the lid.
    """
    t = style.thickness / scale
    left, right = _wall_chains(hopper, top)
    plates = []
    for chain, outward in ((left, -1.0), (right, 1.0)):
        outer = _offset_chain(chain, t, outward)
        wall_dir = (chain[1] - chain[0]) / np.linalg.norm(chain[1] - chain[0])
        end = _end_points(chain[0], wall_dir, outer[0], outward, style, scale)
        # the outer face starts where the end face meets it
        poly = [*chain, *outer[::-1][:-1], *end[::-1]]
        plates.append(np.asarray(poly, dtype=float))
    if hopper.lid and top > hopper.top_y:
        yl = hopper.top_y
        xl, xr = left[-1, 0], right[-1, 0]
        plates.append(np.array([[xl - t, yl], [xr + t, yl], [xr + t, yl + t], [xl - t, yl + t]]))
    return plates


def _coverage(polys_px, size, ss: int) -> np.ndarray:
    """Area coverage of image pixels by polygons (image px), supersampled ``ss``×.

    Sub-pixels count when their centre lies inside a polygon (scikit-image's scan
    conversion; OpenCV's ``fillPoly`` also fills boundary sub-pixels, which grows every
    polygon by about half a sub-pixel).
    """
    import cv2
    from skimage.draw import polygon

    width, height = size
    mask = np.zeros((height * ss, width * ss), dtype=np.float32)
    for poly in polys_px:
        p = (np.asarray(poly) + 0.5) * ss - 0.5
        rr, cc = polygon(p[:, 1], p[:, 0], mask.shape)
        mask[rr, cc] = 1.0
    return cv2.resize(mask, (width, height), interpolation=cv2.INTER_AREA)


def _smooth_noise(shape, sigma, rng, *, along=None) -> np.ndarray:
    import cv2

    f = rng.standard_normal(shape).astype(np.float32)
    f = cv2.GaussianBlur(f, (0, 0), sigma)
    if along is not None:
        # streaks along the wall: blur hard along the wall direction
        angle = math.degrees(math.atan2(along[1], along[0]))
        k = int(6 * sigma) | 1
        kernel = np.zeros((k * 4 + 1, k * 4 + 1), np.float32)
        kernel[k * 2, :] = 1.0
        rot = cv2.getRotationMatrix2D((k * 2, k * 2), -angle, 1.0)
        kernel = cv2.warpAffine(kernel, rot, kernel.shape)
        kernel /= kernel.sum()
        f = cv2.filter2D(f, -1, kernel)
    f -= f.mean()
    return f / (f.std() + 1e-9)


# ---------------------------------------------------------------------------------------
# particle optics
# ---------------------------------------------------------------------------------------
def _droplet_transmission(rho: np.ndarray) -> np.ndarray:
    """Grey back-lit oil droplet: relative transmission against radius fraction ``rho``."""
    core = 1.28 - 0.18 * rho**2
    band = 0.28
    t = np.clip((rho - 0.66) / 0.12, 0.0, 1.0)
    w = 0.5 - 0.5 * np.cos(math.pi * t)  # smooth core -> band
    inside = core * (1 - w) + band * w
    halo = 1.0 + 0.07 * np.exp(-(((rho - 1.04) / 0.03) ** 2))
    return np.where(rho < 1.0, inside, halo)


def _bead_transmission(rho: np.ndarray, dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
    """Colour hydrogel bead: ``(..., 3)`` RGB transmission (absorption, edge, highlight)."""
    thick = np.sqrt(np.clip(1.0 - rho**2, 0.0, 1.0))
    k = np.array([0.75, 0.18, 0.65], dtype=np.float32)  # absorbs red and blue: green bead
    trans = np.exp(-k * thick[..., None] * 1.2)
    edge = 1.0 - 0.55 * np.clip((rho - 0.82) / 0.18, 0.0, 1.0) ** 1.5
    spec = 0.35 * np.exp(-((dx + 0.35) ** 2 + (dy + 0.35) ** 2) / 0.02)
    out = trans * edge[..., None] + spec[..., None]
    return np.where((rho < 1.0)[..., None], out, 1.0)


def _draw_particles(light, xs, ys, rs, material):
    """Multiply the light field by each particle's transmission (painter's order)."""
    height, width = light.shape[:2]
    for x, y, r in zip(xs, ys, rs):
        x0, x1 = int(math.floor(x - r - 3)), int(math.ceil(x + r + 3)) + 1
        y0, y1 = int(math.floor(y - r - 3)), int(math.ceil(y + r + 3)) + 1
        x0c, x1c, y0c, y1c = max(x0, 0), min(x1, width), max(y0, 0), min(y1, height)
        if x0c >= x1c or y0c >= y1c:
            continue
        jj, ii = np.meshgrid(np.arange(x0c, x1c) - x, np.arange(y0c, y1c) - y)
        dist = np.hypot(jj, ii)
        cover = np.clip(r - dist + 0.5, 0.0, 1.0)
        # sample the profile at the pixel's own radius (anti-aliased at the boundary)
        rho = dist / r
        patch = light[y0c:y1c, x0c:x1c]
        if material == "emulsion":
            inner = _droplet_transmission(np.minimum(rho, 0.999))
            outside = _droplet_transmission(np.maximum(rho, 1.0))
            trans = inner * cover + outside * (1 - cover)
            patch *= trans[..., None]
        else:
            inner = _bead_transmission(np.minimum(rho, 0.999), jj / r, ii / r)
            patch *= inner * cover[..., None] + (1 - cover[..., None])


# ---------------------------------------------------------------------------------------
# scenes and videos
# ---------------------------------------------------------------------------------------
def make_view(hopper: Hopper, spec: WorldSpec, *, content_top: float, radius: float) -> View:
    """Where the hopper lands in the frame, and the frame size."""
    scale = spec.px_per_d / (2.0 * radius)
    margin = spec.margin_d * 2.0 * radius
    top = min(content_top, hopper.top_y) + margin
    left, right = hopper.x_limits_at(top)
    t = spec.wall.thickness / scale
    x_half = max(abs(float(left)), abs(float(right))) + t + margin
    below = 2.0 * margin
    if spec.shape is None:
        width = 2 * math.ceil(2 * x_half * scale / 2)
        height = 2 * math.ceil((top + below) * scale / 2)
    else:
        height, width = (int(v) for v in spec.shape)
    # the exit near the downstream edge, horizontally centred; off pixel centres
    ex = width / 2.0 + 0.37
    ey = height - below * scale + 0.21 if spec.flow == "down" else below * scale + 0.21
    return View(
        scale=scale, flow=spec.flow, tilt_deg=spec.tilt_deg, exit_px=(ex, ey), size=(width, height)
    )


@dataclass
class Scene:
    """What every frame of a world video shares: the view, the plates and the light."""

    view: View
    hopper: Hopper
    spec: WorldSpec
    plate_cover: np.ndarray
    plate_look: np.ndarray
    light: np.ndarray
    polygons_px: list

    @property
    def size(self):
        return self.view.size


def make_scene(hopper: Hopper, spec: WorldSpec, *, content_top: float, radius: float) -> Scene:
    """The view, plate coverage and texture, and the light field of a world video."""
    view = make_view(hopper, spec, content_top=content_top, radius=radius)
    width, height = view.size
    rng = np.random.default_rng(spec.seed + 7919)
    # plates drawn up to (past) the top of the frame
    reach = (height + width) / view.scale
    plates = plate_polygons(hopper, spec.wall, view.scale, top=reach)
    polys = [view.to_image(p) for p in plates]
    ss = 4 if width * height <= 4_000_000 else 2
    cover = _coverage(polys, view.size, ss)
    # thin lines: open on both sides; thick plates: open beyond too (the polygons end)
    along = view.direction(
        (hopper.segments[1, 2:] - hopper.segments[1, :2])
        / np.linalg.norm(hopper.segments[1, 2:] - hopper.segments[1, :2])
    )
    grain = _smooth_noise((height, width), 0.8, rng)
    streak = _smooth_noise((height, width), 1.5, rng, along=along)
    plate = spec.wall.level * (1.0 + spec.wall.texture * (0.6 * grain + 0.8 * streak))
    # lighting: gradient and vignette over the frame (the plates are back-lit too)
    x = (np.arange(width) - width / 2) / max(width, height)
    y = (np.arange(height) - height / 2) / max(width, height)
    xx, yy = np.meshgrid(x, y)
    g = rng.uniform(-1, 1, 2)
    field_ = 1.0 + spec.lighting * (0.8 * g[0] * xx + 0.8 * g[1] * yy - 1.6 * (xx**2 + yy**2))
    field_ = field_.astype(np.float32)
    # glare along the inner faces of the inclined walls, shadow beside them in the chamber
    light = field_.copy()
    if spec.wall.glare or spec.wall.shadow:
        jj, ii = np.meshgrid(
            np.arange(width, dtype=np.float32), np.arange(height, dtype=np.float32)
        )
        segs = hopper.segments[:2]
        for seg in segs:
            a, b = view.to_image(seg[:2].reshape(1, 2))[0], view.to_image(seg[2:].reshape(1, 2))[0]
            u = (b - a) / np.linalg.norm(b - a)
            n = np.array([-u[1], u[0]])
            # n points outward (into the plate) for the side whose outside it faces
            centre = view.to_image([[0.0, hopper.funnel_height * 0.5]])[0]
            if np.dot(centre - a, n) > 0:
                n = -n
            s = (jj - a[0]) * u[0] + (ii - a[1]) * u[1]
            o = (jj - a[0]) * n[0] + (ii - a[1]) * n[1]
            on_wall = (s > 0) & (s < np.linalg.norm(b - a))
            if spec.wall.glare:
                band = np.exp(-(((o - 1.2) / 1.0) ** 2)) * (o > 0) * on_wall
                plate = plate + spec.wall.glare * band.astype(np.float32)
            if spec.wall.shadow:
                sh = np.exp(np.minimum(o, 0.0) / spec.wall.shadow_px) * (o <= 0) * on_wall
                light *= (1.0 - spec.wall.shadow * sh).astype(np.float32)
    if spec.material == "emulsion":
        base = np.full((height, width, 1), 200.0, np.float32)
        plate_rgb = (plate * field_)[..., None] * 200.0
    else:
        colour = np.array([232.0, 226.0, 214.0], np.float32)  # warm light table
        base = np.broadcast_to(colour, (height, width, 3)).astype(np.float32)
        tint = np.array([0.80, 0.90, 1.0], np.float32)  # blue-grey acrylic
        plate_rgb = (plate * field_)[..., None] * colour * tint
    return Scene(
        view=view,
        hopper=hopper,
        spec=spec,
        plate_cover=cover.astype(np.float32),
        plate_look=plate_rgb.astype(np.float32),
        light=(base * light[..., None]).astype(np.float32),
        polygons_px=polys,
    )


def render_frame(scene: Scene, particles: pd.DataFrame, rng: np.random.Generator) -> np.ndarray:
    """One uint8 frame of ``particles`` (hopper frame ``x, y, r``, simulation units)."""
    import cv2

    spec = scene.spec
    img = scene.light.copy()
    if len(particles):
        xy = scene.view.to_image(particles[["x", "y"]].to_numpy(float))
        r = particles["r"].to_numpy(float) * scene.view.scale
        _draw_particles(img, xy[:, 0], xy[:, 1], r, spec.material)
    c = scene.plate_cover[..., None]
    img = img * (1 - c) + scene.plate_look * c
    img *= 1.0 + spec.flicker * float(rng.standard_normal())
    if spec.blur > 0:
        img = cv2.GaussianBlur(img, (0, 0), spec.blur)
        if img.ndim == 2:
            img = img[..., None]
    if spec.noise > 0:
        img = img + rng.normal(0.0, spec.noise, img.shape).astype(np.float32)
    out = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    return out[..., 0] if spec.material == "emulsion" else out


def _frame_samples(trajectory: pd.DataFrame, hopper: Hopper, spec: WorldSpec):
    """Sample times: ``frames_moving`` over the flow, then ``frames_still`` of the end."""
    times = np.sort(trajectory["t"].unique())
    counts = np.array(
        [
            int(hopper.contains(g[["x", "y"]].to_numpy(float)).sum())
            for _, g in trajectory.groupby("t", sort=True)
        ]
    )
    change = np.flatnonzero(np.diff(counts) != 0)
    k_last = int(change[-1]) + 1 if change.size else 0
    moving = np.unique(np.linspace(0, k_last, spec.frames_moving).round().astype(int))
    rest = np.arange(k_last + 1, len(times))
    if counts[-1] == 0:
        # drained: the last particles were removed below the exit; the end is empty
        return times, np.concatenate([moving, np.full(spec.frames_still, -1)]).astype(int)
    if rest.size >= spec.frames_still:
        # the final state at rest: the last third of the settling after the last count
        # change, where the run's speeds have decayed to its arch criterion
        stride = max(1, rest.size // (3 * spec.frames_still))
        still = rest[::-1][::stride][: spec.frames_still][::-1]
    else:
        still = np.concatenate([rest, np.full(spec.frames_still - rest.size, len(times) - 1)])
    return times, np.concatenate([moving, still]).astype(int)


def _truth_frame(scene: Scene, parts: pd.DataFrame, frame: int) -> pd.DataFrame:
    """Per-particle truth of one frame in image px, with the ``in_view``/``wall`` flags."""
    view, hopper = scene.view, scene.hopper
    width, height = view.size
    xy = view.to_image(parts[["x", "y"]].to_numpy(float)) if len(parts) else np.zeros((0, 2))
    r = parts["r"].to_numpy(float) * view.scale
    pts = parts[["x", "y"]].to_numpy(float)
    edge = (
        (xy[:, 0] - r < 0)
        | (xy[:, 1] - r < 0)
        | (xy[:, 0] + r > width - 1)
        | (xy[:, 1] + r > height - 1)
    )
    # cut by a plate: any of its disk covered by plate material (exact, from the drawn cover)
    wall = np.zeros(len(parts), dtype=bool)
    cover = scene.plate_cover
    for k, (x, y, rr) in enumerate(zip(xy[:, 0], xy[:, 1], r)):
        x0, x1 = max(int(x - rr), 0), min(int(x + rr) + 2, width)
        y0, y1 = max(int(y - rr), 0), min(int(y + rr) + 2, height)
        if x0 >= x1 or y0 >= y1:
            continue
        jj, ii = np.meshgrid(np.arange(x0, x1) - x, np.arange(y0, y1) - y)
        inside = np.hypot(jj, ii) < rr - 0.5
        wall[k] = bool((cover[y0:y1, x0:x1][inside] > 0.5).any())
    in_hopper = hopper.contains(pts) if len(parts) else np.zeros(0, bool)
    return pd.DataFrame(
        {
            "frame": frame,
            "particle": parts["particle"].to_numpy(int),
            "x": xy[:, 0],
            "y": xy[:, 1],
            "r": r,
            "edge": edge,
            "wall": wall,
            "in_view": ~(edge | wall),
            "in_hopper": in_hopper,
        }
    )


def write_frames(path: str | os.PathLike, frames: list[np.ndarray], spec: WorldSpec) -> Path:
    """Write frames with the world's codec (H.264 through PyAV)."""
    from clogkit.io.atomic import atomic_path
    from clogkit.io.video import write_image, write_video

    path = Path(path)
    if spec.codec in ("FFV1", "MJPG"):
        return write_video(path, frames, fps=spec.fps, codec=spec.codec)
    if spec.codec == "PNG":
        path.mkdir(parents=True, exist_ok=True)
        for k, f in enumerate(frames):
            write_image(path / f"frame_{k:04d}.png", f)
        return path
    import av

    with atomic_path(path) as tmp:
        with av.open(os.fspath(tmp), mode="w", format="mp4") as container:
            stream = container.add_stream("libx264", rate=int(round(spec.fps)))
            stream.width, stream.height = frames[0].shape[1], frames[0].shape[0]
            stream.pix_fmt = "yuv420p"
            # the same frames must give the same bytes: one encoder thread (x264's frame
            # threads gave different videos of the same frames on a loaded machine), and
            # x264's plain C code (asm=0): with its SIMD kernels the same frames, written
            # several times in one process, gave up to 7 different files of 8; plain C
            # gave one, and the same one on any CPU
            stream.options = {
                "crf": str(int(spec.quality)),
                "preset": "veryfast",
                "threads": "1",
                "x264-params": "asm=0",
            }
            for f in frames:
                rgb = f if f.ndim == 3 else np.repeat(f[..., None], 3, axis=2)
                container.mux(stream.encode(av.VideoFrame.from_ndarray(rgb, format="rgb24")))
            container.mux(stream.encode())
    return path


@dataclass
class WorldVideo:
    """A rendered world trial: frames, truth and where it was written."""

    frames: list
    truth: dict
    particles: pd.DataFrame
    path: Path | None = None
    empty_frame: np.ndarray | None = None


def simulate_trial(
    w_over_d: float, *, n: int = 70, g: float = 0.1, angle_deg: float = 34.0, seed: int = 0
):
    """A bubble-model trial to draw (clogkit.sim, walls of zero thickness)."""
    from clogkit.sim.model import SimParams
    from clogkit.sim.run import run_simulation

    params = SimParams(
        g=g,
        w_over_d=w_over_d,
        n=n,
        seed=seed,
        trajectory_every=20,
        stop="arch",
        wall_angle_deg=angle_deg,
    )
    return run_simulation(params)


def render_trial(run, spec: WorldSpec, path: str | os.PathLike | None = None) -> WorldVideo:
    """Draw a simulated run in this world; write it to ``path`` (+ ``.truth.json``) if given.

    Returns
    -------
    WorldVideo
        ``truth["trial"]``: ``outcome, clogged, arch_size, n_initial, d, w, w_over_d,
        left_angle_deg, right_angle_deg, hopper_angle_deg, exit_left_px,
        exit_right_px, flow, tilt_deg, n_frames`` (lengths in px); ``truth["world"]``:
        the spec.
    """
    from clogkit.io.atomic import atomic_write_json, provenance

    hopper = run.hopper
    traj = run.trajectory
    radius = float(run.params.radius_mean)
    times, picks = _frame_samples(traj, hopper, spec)
    by_t = dict(tuple(traj.groupby("t", sort=True)))
    content_top = float(traj["y"].max() + traj["r"].max())
    scene = make_scene(hopper, spec, content_top=content_top, radius=radius)
    rng = np.random.default_rng(spec.seed)
    frames, truths = [], []
    empty = traj.iloc[:0]
    for k, i in enumerate(picks):
        parts = by_t[times[i]] if i >= 0 else empty
        frames.append(render_frame(scene, parts, rng))
        truths.append(_truth_frame(scene, parts, k))
    truth_tab = pd.concat(truths, ignore_index=True)
    row = run.trial_row
    view = scene.view
    tips = view.to_image(np.array(hopper.exit_corners))
    segs = hopper.segments
    angles = []
    for seg in segs[:2]:
        u = view.direction((seg[2:] - seg[:2]) / np.linalg.norm(seg[2:] - seg[:2]))
        angles.append(math.degrees(math.atan2(abs(u[1]), abs(u[0]))))
    left_idx = 0 if tips[0, 0] < tips[1, 0] else 1
    d_px = float(row["d"]) * view.scale
    w_px = float(hopper.exit_width) * view.scale
    first = truth_tab[truth_tab["frame"] == 0]
    last = truth_tab[truth_tab["frame"] == len(frames) - 1]
    arch_ids = (
        [int(p) for p in run.final.loc[run.final["in_arch"], "particle"]]
        if "in_arch" in run.final
        else []
    )
    trial = {
        "outcome": row["outcome"],
        "clogged": bool(row["clogged"]),
        "arch_size": int(row["arch_size"]) if row["clogged"] else 0,
        "arch_particles": arch_ids,
        "n_initial": int(first["in_hopper"].sum()),
        "n_remaining": int(last["in_hopper"].sum()),
        "d": d_px,
        "w": w_px,
        "w_over_d": w_px / d_px,
        "left_angle_deg": angles[left_idx],
        "right_angle_deg": angles[1 - left_idx],
        "hopper_angle_deg": 0.5 * sum(angles),
        "exit_left_px": tips[left_idx].tolist(),
        "exit_right_px": tips[1 - left_idx].tolist(),
        "flow": spec.flow,
        "tilt_deg": spec.tilt_deg,
        "n_frames": len(frames),
        "shape": [int(view.size[1]), int(view.size[0])],
        "material": spec.material,
    }
    truth = {"trial": trial, "world": spec.to_dict()}
    # the same view with the hopper empty (for the calibration path, clogkit hopper)
    empty_frame = render_frame(scene, traj.iloc[:0], np.random.default_rng(spec.seed + 1))
    video = WorldVideo(frames=frames, truth=truth, particles=truth_tab, empty_frame=empty_frame)
    if path is not None:
        path = write_frames(path, frames, spec)
        trial["source"] = Path(path).name
        record = {
            **truth,
            "particles": {k: truth_tab[k].tolist() for k in truth_tab.columns},
            "provenance": provenance({"world": spec.to_dict(), "sim": run.params.to_dict()}),
        }
        atomic_write_json(truth_path(path), record)
        video.path = Path(path)
    return video


def truth_path(video: str | os.PathLike) -> Path:
    """``FILE.truth.json`` beside a world video."""
    video = Path(video)
    return video.with_name(video.name + ".truth.json")


def empty_hopper_image(
    spec: WorldSpec, *, w_over_d: float = 1.5, angle_deg: float = 34.0, height_d: float = 12.0
):
    """A still of the empty hopper (for the calibration path): ``(image, truth)``.

    The hopper is a :class:`clogkit.hopper.Hopper` in units of the particle radius; the
    frame shows ``height_d`` diameters of funnel.
    """
    hopper = Hopper(
        exit_width=2.0 * w_over_d, wall_angle_deg=angle_deg, funnel_height=2.0 * height_d
    )
    scene = make_scene(hopper, spec, content_top=2.0 * height_d, radius=1.0)
    rng = np.random.default_rng(spec.seed)
    empty = pd.DataFrame({"x": [], "y": [], "r": [], "particle": []})
    image = render_frame(scene, empty, rng)
    view = scene.view
    tips = view.to_image(np.array(hopper.exit_corners))
    angles = []
    for seg in hopper.segments[:2]:
        u = view.direction((seg[2:] - seg[:2]) / np.linalg.norm(seg[2:] - seg[:2]))
        angles.append(math.degrees(math.atan2(abs(u[1]), abs(u[0]))))
    truth = {
        "w": float(hopper.exit_width * view.scale),
        "left_angle_deg": angles[0],
        "right_angle_deg": angles[1],
        "exit_left_px": tips[0].tolist(),
        "exit_right_px": tips[1].tolist(),
        "flow": spec.flow,
        "d": spec.px_per_d,
    }
    return image, truth


__all__ = [
    "CODECS",
    "WALL_ENDS",
    "Scene",
    "View",
    "WallStyle",
    "WorldSpec",
    "WorldVideo",
    "empty_hopper_image",
    "make_scene",
    "plate_polygons",
    "render_frame",
    "render_trial",
    "simulate_trial",
    "truth_path",
    "write_frames",
]
