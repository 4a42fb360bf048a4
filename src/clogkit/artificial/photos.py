"""Synthetic *photographs* of round particles with exact truth: a third test world.

The hopper worlds (:mod:`clogkit.artificial`, :mod:`clogkit.artificial.hopper_world`)
draw clogkit's own videos. This module draws the still photographs other labs take,
each look from the optics that makes it, so that the default detector
(``look="auto"``) can be measured on looks it was not built on. It shares no painting
code with the other renderers (only the camera, :mod:`clogkit.artificial.camera`) and
imports nothing from :mod:`clogkit.vision`.

Looks (one generator each; every one takes a ``seed`` and returns a :class:`Photo`):

:func:`wet_foam`
    A 2-D wet foam near its jamming point, back-lit: polydisperse bubbles (bright, gas)
    packed as disks that touch through liquid films of thickness ``film``; films,
    Plateau borders and the liquid between bubbles are dark. **Truth = the gas-liquid
    interface, i.e. the inner edge of the dark border.** Why: the film's centre line
    is shared by two neighbours and belongs to the cell of neither (in a wet foam the
    cell is no circle), while the bright gas footprint is each bubble's own and is
    what foam studies measure (bubble area ``A = pi r**2`` from the bright region);
    the film thickness sets how much darkness lies outside it, and so the liquid
    fraction, which is recorded in ``params``.
:func:`backlit_spheres`
    Spheres of index ``n_inside`` in a medium of index ``n_outside`` in collimated
    back-light, imaged by an objective of acceptance half-angle ``aperture``: a ray of
    impact parameter ``b = rho r`` is deviated by ``2 (asin rho - asin(rho / m))``
    (``m = n_inside / n_outside``), loses its Fresnel reflections at the two surfaces,
    and is totally reflected for ``rho > m`` when ``m < 1``; only rays deviated by less
    than the aperture reach the sensor. Vapour bubbles in water (``m = 0.75``): bright
    centre spot, thick dark ring, the outer edge of the ring at the silhouette. Oil
    droplets in water (``m = 1.1``): a larger bright core, thinner dark rim.
    **Truth = the sphere's silhouette** (outer edge of the dark ring).
:func:`metal_spheres`
    Specular (metal) spheres seen from above: each pixel of a sphere shows the
    environment in the mirror direction (the normal's polar angle ``asin rho``, the
    reflected ray ``2 asin rho`` from the view axis) times the metal's reflectance: a
    coaxial light of angular radius ``light_angle`` gives the bright highlight, the
    room above the dark body, and rays reflected downward (``rho > sin 45 deg``) show
    the table, bright on a back-lit diffuser (``background="bright"``), dark on a
    dark cloth (``"dark"``; then the sphere beyond ``rho = 0.71`` is as dark as the
    table and no image analysis can see its silhouette). **Truth = the silhouette.**
:func:`dyed_beads`
    Index-matched dyed beads (hydrogel in water: no refraction), bidisperse (size
    ``ratio`` up to 2) and of two dye loads (dim and strong) in one frame, in
    transmission (``mode="absorbing"``: Beer-Lambert, ``T = 10**(-A sqrt(1 - rho**2))``,
    dark on bright) or fluorescence (``"fluorescent"``: emission along the path,
    bright on dark); optionally coloured (each dye its own absorbance spectrum over
    R, G, B). **Truth = the bead's outline.**

Every look paints radiance and goes through clogkit's one camera model
(:func:`clogkit.artificial.camera.expose`, :data:`PHOTO_CAMERA` plus the look's camera
keywords): illumination ``gradient`` and ``vignetting`` (the cos**4 law, relative loss at
the frame's corner), Gaussian point-spread ``blur``, area-averaging of the
``supersample`` x ``supersample`` fine grid the looks are drawn on (exact pixel
integration in the limit), shot noise (``photons`` per full scale) and read ``noise``,
8-bit quantisation and, with ``jpeg_quality``, JPEG compression. Frames are 0.3-4 MP.

Coordinates: image pixels, x right, y down, pixel centres at integers (as trackpy).

Examples
--------
>>> from clogkit.artificial.photos import backlit_spheres
>>> p = backlit_spheres((600, 800), diameter=40.0, seed=1)
>>> p.image.shape, p.image.dtype.name
((600, 800), 'uint8')
>>> bool(len(p.truth) > 20)
True
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from clogkit.artificial.camera import Camera, expose
from clogkit.errors import ParameterError

#: Allowed frame size, pixels (0.3-4 MP, as the issue's photographs).
MIN_PIXELS, MAX_PIXELS = 300_000, 4_000_000


@dataclass(frozen=True)
class Photo:
    """One synthetic photograph and its truth.

    Attributes
    ----------
    image : ndarray, uint8
        (H, W) grey or (H, W, 3) RGB.
    truth : pandas.DataFrame
        One row per particle whose disk touches the image: ``x, y, r`` (px, image
        coordinates), ``kind`` (str: ``"small"``/``"large"``, ``"dim"``/``"bright"``
        or the look's name).
    look : str
    params : dict
        Every parameter that made the image, and derived figures (``liquid_fraction``
        of a foam).
    """

    image: np.ndarray
    truth: pd.DataFrame
    look: str
    params: dict = field(default_factory=dict)


# ---------------------------------------------------------------------------------------
# checks
# ---------------------------------------------------------------------------------------
def _check_shape(shape) -> tuple[int, int]:
    try:
        h, w = (int(v) for v in shape)
    except (TypeError, ValueError):
        raise ParameterError(f"shape: expected (height, width), got {shape!r}") from None
    if h < 1 or w < 1 or not MIN_PIXELS <= h * w <= MAX_PIXELS:
        raise ParameterError(
            f"shape: {h}x{w} = {h * w / 1e6:.2f} MP; photographs here are "
            f"{MIN_PIXELS / 1e6:.1f}-{MAX_PIXELS / 1e6:.0f} MP"
        )
    return h, w


def _check_range(name: str, value: float, lo: float, hi: float) -> float:
    v = float(value)
    if not (math.isfinite(v) and lo <= v <= hi):
        raise ParameterError(f"{name}: {value!r} is outside [{lo}, {hi}]")
    return v


def _check_diameter(diameter: float, shape: tuple[int, int]) -> float:
    d = _check_range("diameter", diameter, 8.0, 400.0)
    if d > min(shape) / 2:
        raise ParameterError(f"diameter: {d} px is over half the frame's short side {min(shape)}")
    return d


# ---------------------------------------------------------------------------------------
# layout
# ---------------------------------------------------------------------------------------
def draw_radii(
    rng: np.random.Generator, n: int, diameter: float, *, ratio: float = 1.0, spread: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Radii, px: bidisperse (half ``diameter``, half ``ratio`` times it) or lognormal.

    Returns the radii and a label per radius (``"small"``/``"large"``; all ``"small"``
    when ``ratio == 1``). ``spread`` is the lognormal sigma of the diameter (0: none).
    """
    base = np.full(n, diameter / 2.0)
    large = np.zeros(n, bool)
    if ratio != 1.0:
        large = rng.random(n) < 0.5
        base[large] *= ratio
    if spread > 0:
        base *= np.exp(rng.normal(-0.5 * spread**2, spread, n))
    return base, np.where(large, "large", "small")


def pack_disks(
    rng: np.random.Generator,
    shape: tuple[int, int],
    radii: np.ndarray,
    *,
    gap: float,
    iterations: int = 1500,
) -> tuple[np.ndarray, np.ndarray]:
    """Place disks without overlap: random start, then pairwise overlap removal.

    The box extends one largest radius beyond the frame on every side, so that the
    packing runs on past the frame's edges as in a photograph of a larger sample.
    The radii grow from 70 % to their full size over the first half of the iterations;
    each iteration moves both disks of every pair closer than ``r_i + r_j + gap`` apart
    along their line of centres, in proportion to the other's area. Disks still
    overlapping at the end are dropped (the smaller first), so the returned set is
    exactly overlap-free.

    Returns
    -------
    centres : ndarray (n, 2)
        ``x, y``, px.
    keep : ndarray of bool
        Which input radii were placed.
    """
    h, w = shape
    m = float(radii.max())
    lo = np.array([-m, -m])
    hi = np.array([w - 1 + m, h - 1 + m])
    p = lo + rng.random((len(radii), 2)) * (hi - lo)
    area = radii**2
    reach = 2 * m + gap
    for it in range(iterations):
        # inflate from 70 % of the radii over the first half, then hold (a packing
        # grown from a dilute start jams less than one pushed apart from overlap)
        grow = min(1.0, 0.7 + 0.6 * it / iterations)
        pairs = cKDTree(p).query_pairs(reach, output_type="ndarray")
        if len(pairs) == 0:
            break
        i, j = pairs[:, 0], pairs[:, 1]
        v = p[j] - p[i]
        dist = np.hypot(v[:, 0], v[:, 1])
        # a small margin once grown, so that contacts end clear of each other
        over = grow * (radii[i] + radii[j]) + gap + (2e-3 * m if grow == 1.0 else 0.0) - dist
        hit = over > 0
        if not hit.any():
            if grow == 1.0:
                break
            continue
        i, j, v, dist, over = i[hit], j[hit], v[hit], dist[hit], over[hit]
        u = v / np.maximum(dist, 1e-9)[:, None]
        wi = (area[j] / (area[i] + area[j]))[:, None]
        step = np.zeros_like(p)
        np.add.at(step, i, -u * over[:, None] * wi)
        np.add.at(step, j, u * over[:, None] * (1 - wi))
        # damped by the square root of each disk's contacts (many pushes overshoot)
        contacts = np.maximum(np.bincount(np.r_[i, j], minlength=len(p)), 1)
        p = np.clip(p + step / np.sqrt(contacts)[:, None], lo, hi)
    keep = np.ones(len(radii), bool)
    pairs = cKDTree(p).query_pairs(reach, output_type="ndarray")
    for i, j in pairs:
        if keep[i] and keep[j] and math.hypot(*(p[i] - p[j])) < radii[i] + radii[j] + gap - 1e-9:
            keep[i if radii[i] < radii[j] else j] = False
    return p, keep


def _count_for(shape, diameter, fraction, ratio=1.0, spread=0.0) -> int:
    """Disks whose mean area times the count fills ``fraction`` of the packing box."""
    h, w = shape
    m = diameter / 2 * max(ratio, 1.0) * math.exp(2 * spread)
    box = (w + 2 * m) * (h + 2 * m)
    mean_r2 = (diameter / 2) ** 2 * (1 + ratio**2) / 2
    return max(1, int(fraction * box / (math.pi * mean_r2)))


def _truth(centres, radii, kinds, shape) -> pd.DataFrame:
    h, w = shape
    x, y = centres[:, 0], centres[:, 1]
    touches = (x + radii > -0.5) & (x - radii < w - 0.5) & (y + radii > -0.5)
    touches &= y - radii < h - 0.5
    return pd.DataFrame(
        {"x": x[touches], "y": y[touches], "r": radii[touches], "kind": kinds[touches]}
    ).reset_index(drop=True)


# ---------------------------------------------------------------------------------------
# radial field: for each (supersampled) pixel, the particle it lies in
# ---------------------------------------------------------------------------------------
def radial_field(
    shape: tuple[int, int], truth: pd.DataFrame, supersample: int, reach: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Normalised radius ``rho = |x - c| / r`` and particle index per supersampled pixel.

    Pixels nearer (in signed distance ``|x - c| - r``) to one particle than to any other
    and within ``reach`` px outside it get that particle; others get ``rho = inf``,
    index -1. Sample ``(i, j)`` of the fine grid lies at image coordinate
    ``(j + 0.5) / s - 0.5`` (``s = supersample``), so area-averaging ``s x s`` blocks
    gives pixel-centred values.
    """
    h, w = shape[0] * supersample, shape[1] * supersample
    s = float(supersample)
    sd = np.full((h, w), np.inf, np.float32)
    rho = np.full((h, w), np.inf, np.float32)
    idx = np.full((h, w), -1, np.int32)
    for k, (x, y, r) in enumerate(truth[["x", "y", "r"]].to_numpy()):
        fx, fy, fr = (x + 0.5) * s - 0.5, (y + 0.5) * s - 0.5, (r + reach) * s + 1
        x0, x1 = max(int(fx - fr), 0), min(int(fx + fr) + 2, w)
        y0, y1 = max(int(fy - fr), 0), min(int(fy + fr) + 2, h)
        if x0 >= x1 or y0 >= y1:
            continue
        yy, xx = np.ogrid[y0:y1, x0:x1]
        dist = np.hypot((xx - fx) / s, (yy - fy) / s).astype(np.float32)
        d_edge = dist - np.float32(r)
        win = d_edge < sd[y0:y1, x0:x1]
        win &= d_edge <= reach
        sd[y0:y1, x0:x1][win] = d_edge[win]
        rho[y0:y1, x0:x1][win] = dist[win] / np.float32(r)
        idx[y0:y1, x0:x1][win] = k
    return rho, idx


# ---------------------------------------------------------------------------------------
# camera
# ---------------------------------------------------------------------------------------
#: The photographs' camera (before a look's own ``camera_kw``): a macro lens of PSF sigma
#: 0.8 px, 2000 photo-electrons at full scale, read noise 0.4 % of full scale.
PHOTO_CAMERA = Camera(blur=0.8, photons=2000.0, noise=0.004)

#: The camera parameters a look takes as keywords.
CAMERA_KEYWORDS = ("blur", "gradient", "vignetting", "photons", "noise", "jpeg_quality")


def _camera_kw(kw: dict, supersample: int) -> tuple[dict, Camera]:
    """A look's camera keywords, checked, and the :class:`Camera` they make."""
    if "read_noise" in kw:
        if "noise" in kw:
            raise ParameterError("read_noise is the old name of noise: give one, not both")
        warnings.warn(
            "read_noise is the old name of noise (deprecated): use noise",
            DeprecationWarning,
            stacklevel=3,
        )
        kw["noise"] = kw.pop("read_noise")
    bad = sorted(set(kw) - set(CAMERA_KEYWORDS))
    if bad:
        raise ParameterError(
            f"{bad[0]}: not a camera parameter (one of {sorted(CAMERA_KEYWORDS)})"
        )
    return kw, PHOTO_CAMERA.replace(supersample=supersample, **kw)


def _smooth(x: np.ndarray, width: float) -> np.ndarray:
    """0 for x <= -width/2, 1 for x >= width/2, linear between."""
    return np.clip(x / width + 0.5, 0.0, 1.0)


# ---------------------------------------------------------------------------------------
# looks
# ---------------------------------------------------------------------------------------
def wet_foam(
    shape=(900, 1200),
    *,
    diameter: float = 60.0,
    spread: float = 0.3,
    film: float = 3.0,
    packing: float = 0.80,
    border_level: float = 0.12,
    supersample: int = 2,
    seed: int = 0,
    **camera_kw,
) -> Photo:
    """A back-lit 2-D wet foam near jamming (bright bubbles, dark films and borders).

    Parameters
    ----------
    shape : (int, int)
        Frame height, width, px (0.3-4 MP).
    diameter : float
        Median bubble diameter (gas footprint), px, 8-400.
    spread : float
        Lognormal sigma of the diameters (polydispersity), 0-0.6.
    film : float
        Film thickness between touching bubbles, px (0.5-0.3 d).
    packing : float
        Area fraction of the bubbles grown by half a film (jamming of polydisperse
        disks: about 0.84), 0.5-0.86.
    border_level : float
        Transmission of the liquid (films, Plateau borders) relative to the gas,
        0-0.6: light entering the curved liquid is refracted out of the aperture.
    supersample : int
    seed : int
    **camera_kw
        :class:`~clogkit.artificial.camera.Camera` parameters (:data:`CAMERA_KEYWORDS`)
        over :data:`PHOTO_CAMERA`.

    Returns
    -------
    Photo
        ``truth.r`` is the gas-liquid interface (the inner edge of the dark border);
        ``params["liquid_fraction"]`` the dark area fraction of the frame.
    """
    shape = _check_shape(shape)
    d = _check_diameter(diameter, shape)
    _check_range("spread", spread, 0.0, 0.6)
    _check_range("film", film, 0.5, 0.3 * d)
    _check_range("packing", packing, 0.5, 0.86)
    _check_range("border_level", border_level, 0.0, 0.6)
    cam, cam_model = _camera_kw(dict(camera_kw), supersample)
    rng = np.random.default_rng(seed)
    n = _count_for(shape, d + film, packing, spread=spread)
    grown, _ = draw_radii(rng, n, d + film, spread=spread)
    centres, keep = pack_disks(rng, shape, grown, gap=0.0)
    r = grown[keep] - film / 2
    truth = _truth(centres[keep], r, np.full(len(r), "bubble"), shape)
    rho, _ = radial_field(shape, truth, supersample)
    gas = np.isfinite(rho) & (rho <= 1.0)
    # gas: full transmission, a weak lens term (the bubble's menisci bend light
    # near its edge a little), liquid: border_level.
    rad = np.where(gas, 0.92 - 0.06 * np.where(gas, rho, 0) ** 4, border_level)
    img = expose(rad, cam_model, rng)
    return Photo(
        img,
        truth,
        "wet_foam",
        dict(
            shape=shape,
            diameter=d,
            spread=spread,
            film=film,
            packing=packing,
            border_level=border_level,
            supersample=supersample,
            seed=seed,
            liquid_fraction=float(1.0 - gas.mean()),
            **cam,
        ),
    )


def sphere_transmission(rho: np.ndarray, m: float, aperture: float, source: float) -> np.ndarray:
    """Fraction of back-light through a sphere that reaches the sensor (geometric optics).

    Parameters
    ----------
    rho : ndarray
        Impact parameter / radius (0..1).
    m : float
        Relative index, inside / outside.
    aperture : float
        Objective's acceptance half-angle, rad.
    source : float
        Half-angle of the illumination cone, rad (softens the aperture's cut).

    Returns
    -------
    ndarray
        Fresnel transmittance of both surfaces times the accepted fraction; 0 where the
        ray is totally reflected (``rho > m`` for ``m < 1``).
    """
    rho = np.clip(np.asarray(rho, np.float64), 0.0, 1.0)
    sin_t = rho / m
    tir = sin_t >= 1.0
    sin_t = np.where(tir, 0.0, sin_t)
    ci, ct = np.sqrt(1 - rho**2), np.sqrt(1 - sin_t**2)
    rs = (ci - m * ct) / (ci + m * ct + 1e-12)
    rp = (ct - m * ci) / (ct + m * ci + 1e-12)
    t1 = 1 - (rs**2 + rp**2) / 2
    dev = np.abs(2 * (np.arcsin(rho) - np.arcsin(sin_t)))
    accept = _smooth(aperture - dev, 2 * source)
    return np.where(tir, 0.0, t1**2 * accept)


def backlit_spheres(
    shape=(900, 1200),
    *,
    diameter: float = 40.0,
    spread: float = 0.15,
    fraction: float = 0.35,
    n_inside: float = 1.0,
    n_outside: float = 1.333,
    aperture: float = 0.12,
    source: float = 0.02,
    scatter: float = 0.06,
    supersample: int = 2,
    seed: int = 0,
    **camera_kw,
) -> Photo:
    """Back-lit bubbles or droplets: bright core, dark refracting rim.

    Parameters
    ----------
    diameter, spread : float
        Median diameter, px; lognormal sigma.
    fraction : float
        Area fraction (0.05-0.55); spheres do not overlap.
    n_inside, n_outside : float
        Refractive indices (vapour bubble in water: 1.0, 1.333; oil in water: 1.47,
        1.333).
    aperture : float
        Acceptance half-angle of the objective, rad (NA of a macro lens: 0.05-0.2).
    source : float
        Half-angle of the illumination, rad.
    scatter : float
        Stray light level inside the dark ring, relative to the background.
    """
    shape = _check_shape(shape)
    d = _check_diameter(diameter, shape)
    _check_range("spread", spread, 0.0, 0.6)
    _check_range("fraction", fraction, 0.05, 0.55)
    m = _check_range("n_inside", n_inside, 1.0, 2.5) / _check_range(
        "n_outside", n_outside, 1.0, 2.5
    )
    if abs(m - 1) < 0.02:
        raise ParameterError("n_inside: within 2 % of n_outside, the spheres would be invisible")
    _check_range("aperture", aperture, 0.01, 0.5)
    _check_range("source", source, 0.001, 0.2)
    _check_range("scatter", scatter, 0.0, 0.5)
    cam, cam_model = _camera_kw(dict(camera_kw), supersample)
    rng = np.random.default_rng(seed)
    radii, _ = draw_radii(rng, _count_for(shape, d, fraction, spread=spread), d, spread=spread)
    centres, keep = pack_disks(rng, shape, radii, gap=0.1 * d)
    kind = "bubble" if m < 1 else "droplet"
    truth = _truth(centres[keep], radii[keep], np.full(keep.sum(), kind), shape)
    rho, _ = radial_field(shape, truth, supersample)
    inside = rho <= 1.0
    t = sphere_transmission(np.where(inside, rho, 0), m, aperture, source)
    rad = np.where(inside, scatter + (1 - scatter) * t, 1.0) * 0.85
    img = expose(rad, cam_model, rng)
    params = dict(
        shape=shape,
        diameter=d,
        spread=spread,
        fraction=fraction,
        n_inside=n_inside,
        n_outside=n_outside,
        aperture=aperture,
        source=source,
        scatter=scatter,
        supersample=supersample,
        seed=seed,
        **cam,
    )
    return Photo(img, truth, "backlit_" + kind, params)


def metal_spheres(
    shape=(900, 1200),
    *,
    diameter: float = 30.0,
    spread: float = 0.2,
    fraction: float = 0.4,
    background: str = "bright",
    light_angle: float = 0.5,
    light: float = 1.6,
    reflectance: float = 0.6,
    room: float = 0.08,
    roughness: float = 0.08,
    supersample: int = 2,
    seed: int = 0,
    **camera_kw,
) -> Photo:
    """Specular spheres (metal powder) under a coaxial light, from above.

    Parameters
    ----------
    background : {"bright", "dark"}
        A back-lit diffuser under the spheres (radiance 1) or a dark cloth (0.05).
    light_angle : float
        Angular radius of the coaxial light seen from a sphere, rad: the highlight
        reaches ``rho = sin(light_angle / 2)``.
    light : float
        Radiance of the light relative to the bright table (a highlight may saturate).
    reflectance : float
        Metal's specular reflectance (steel ~0.6, aluminium ~0.9).
    room : float
        Radiance of the room above the spheres (outside the light).
    roughness : float
        Angular blur of the mirror image, rad.
    """
    shape = _check_shape(shape)
    d = _check_diameter(diameter, shape)
    _check_range("spread", spread, 0.0, 0.6)
    _check_range("fraction", fraction, 0.05, 0.55)
    if background not in ("bright", "dark"):
        raise ParameterError(f"background: {background!r} is not one of 'bright', 'dark'")
    _check_range("light_angle", light_angle, 0.05, 1.5)
    _check_range("light", light, 0.1, 10.0)
    _check_range("reflectance", reflectance, 0.05, 1.0)
    _check_range("room", room, 0.0, 0.5)
    _check_range("roughness", roughness, 0.005, 0.5)
    cam, cam_model = _camera_kw(dict(camera_kw), supersample)
    rng = np.random.default_rng(seed)
    radii, _ = draw_radii(rng, _count_for(shape, d, fraction, spread=spread), d, spread=spread)
    centres, keep = pack_disks(rng, shape, radii, gap=0.05 * d)
    truth = _truth(centres[keep], radii[keep], np.full(keep.sum(), "sphere"), shape)
    table = 1.0 if background == "bright" else 0.05
    rho, _ = radial_field(shape, truth, supersample)
    inside = rho <= 1.0
    a = 2 * np.arcsin(np.clip(np.where(inside, rho, 0), 0, 1))  # mirror ray from the axis
    lit = _smooth(light_angle - a, 2 * roughness)
    down = _smooth(a - np.pi / 2, 2 * roughness)  # reflected ray below the horizon
    env = lit * light + (1 - lit) * ((1 - down) * room + down * table)
    rad = np.where(inside, reflectance * env, table) * 0.85
    img = expose(rad, cam_model, rng)
    params = dict(
        shape=shape,
        diameter=d,
        spread=spread,
        fraction=fraction,
        background=background,
        light_angle=light_angle,
        light=light,
        reflectance=reflectance,
        room=room,
        roughness=roughness,
        supersample=supersample,
        seed=seed,
        **cam,
    )
    return Photo(img, truth, "metal_" + background, params)


#: Relative absorbance (R, G, B) of the two dyes of coloured beads.
_DYES = {"dim": np.array([0.2, 1.0, 0.9]), "bright": np.array([1.0, 0.35, 0.15])}


def dyed_beads(
    shape=(900, 1200),
    *,
    diameter: float = 30.0,
    ratio: float = 2.0,
    fraction: float = 0.45,
    mode: str = "absorbing",
    strong: float = 0.6,
    dim: float = 0.25,
    colour: bool = False,
    supersample: int = 2,
    seed: int = 0,
    **camera_kw,
) -> Photo:
    """Index-matched dyed beads, two sizes and two dye loads (dim and bright).

    Parameters
    ----------
    diameter : float
        Diameter of the small beads, px.
    ratio : float
        Large / small diameter, 1-2 (half the beads each).
    mode : {"absorbing", "fluorescent"}
        Transmission (dark beads on a bright background: ``T = 10**(-A sqrt(1 - rho**2))``)
        or fluorescence (bright on dark: emission ``E sqrt(1 - rho**2)``).
    strong : float
        Peak absorbance (or emission, relative to full scale) of strongly dyed beads.
    dim : float
        Dye load of the dim beads relative to the strong ones (0.05-1); half the beads,
        drawn independently of size.
    colour : bool
        RGB, each dye with its own absorbance spectrum (``_DYES``), else grey.
    """
    shape = _check_shape(shape)
    d = _check_diameter(diameter, shape)
    ratio = _check_range("ratio", ratio, 1.0, 2.0)
    _check_range("fraction", fraction, 0.05, 0.55)
    if mode not in ("absorbing", "fluorescent"):
        raise ParameterError(f"mode: {mode!r} is not one of 'absorbing', 'fluorescent'")
    _check_range("strong", strong, 0.05, 2.0)
    _check_range("dim", dim, 0.05, 1.0)
    cam, cam_model = _camera_kw(dict(camera_kw), supersample)
    rng = np.random.default_rng(seed)
    radii, size = draw_radii(rng, _count_for(shape, d, fraction, ratio=ratio), d, ratio=ratio)
    centres, keep = pack_disks(rng, shape, radii, gap=0.05 * d)
    load = np.where(rng.random(len(radii)) < 0.5, "dim", "bright")
    kind = np.char.add(np.char.add(load, "_"), size)
    truth = _truth(centres[keep], radii[keep], kind[keep], shape)
    rho, idx = radial_field(shape, truth, supersample)
    inside = rho <= 1.0
    path = np.sqrt(np.clip(1 - np.where(inside, rho, 1) ** 2, 0, 1))  # chord / diameter
    is_dim = np.char.startswith(truth["kind"].to_numpy().astype(str), "dim")
    conc = np.where(is_dim, dim, 1.0) * strong
    c = np.where(inside, conc[np.maximum(idx, 0)] if len(truth) else 0.0, 0.0)
    if colour:
        spec = np.where(is_dim[:, None], _DYES["dim"], _DYES["bright"])
        sp = np.where(inside[..., None], spec[np.maximum(idx, 0)] if len(truth) else 0.0, 0.0)
        a = (c * path)[..., None] * sp
    else:
        a = c * path
    if mode == "absorbing":
        rad = 0.85 * 10.0 ** (-a)
    else:
        rad = 0.05 + 0.85 * np.clip(a, 0, 1)
    img = expose(rad, cam_model, rng)
    params = dict(
        shape=shape,
        diameter=d,
        ratio=ratio,
        fraction=fraction,
        mode=mode,
        strong=strong,
        dim=dim,
        colour=colour,
        supersample=supersample,
        seed=seed,
        **cam,
    )
    return Photo(img, truth, "beads_" + mode, params)


#: The generators, by name.
LOOKS = {
    "wet_foam": wet_foam,
    "backlit_spheres": backlit_spheres,
    "metal_spheres": metal_spheres,
    "dyed_beads": dyed_beads,
}
