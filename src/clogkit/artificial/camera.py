"""The one camera model of clogkit's synthetic images: radiance in, an 8-bit frame out.

Every synthetic frame of :mod:`clogkit.artificial` (:func:`~clogkit.artificial.draw_frame`,
the photographs of :mod:`clogkit.artificial.photos`) and of the simulator's renderer
(:mod:`clogkit.sim.render`) is exposed here; they paint *radiance* (relative, 0..1, grey
``(H, W)`` or RGB ``(H, W, 3)``, possibly supersampled) and nothing else. The second,
independent hopper world (:mod:`clogkit.artificial.hopper_world`) keeps its own camera on
purpose (its choices are meant to be unlike these).

:func:`expose` applies, in the physical order of the light path:

1. the illumination field (:func:`illumination_field`): a linear ``gradient`` of the
   back-light across the frame's diagonal and the lens's ``vignetting`` (the cos**4 law),
   times the radiance;
2. the optics' point-spread function: a Gaussian of sigma ``blur`` image px;
3. the sensor's pixel integration: area-averaging of ``supersample`` x ``supersample``
   blocks (exact in the limit of fine sampling);
4. shot noise: Poisson counts of ``photons`` photo-electrons at full scale;
5. read noise: Gaussian, standard deviation ``noise`` of the full range;
6. 8-bit quantisation (round, clip to 0..255);
7. with ``jpeg_quality``, JPEG compression (OpenCV's encoder: the 8x8 DCT blocks of MJPG
   and intra-coded H.264 frames; inter-frame artefacts are not modelled).

Coordinates: image pixels, x right, y down, pixel centres at integers; fine sample
``(i, j)`` of a supersampled radiance lies at image coordinate ``(j + 0.5) / s - 0.5``.

Examples
--------
>>> import numpy as np
>>> from clogkit.artificial.camera import Camera, expose
>>> flat = np.full((64, 64), 0.4)
>>> image = expose(flat, Camera(noise=0.01), np.random.default_rng(0))
>>> image.dtype.name, round(float(image.mean()))
('uint8', 102)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from clogkit.errors import ParameterError

#: Grey levels of the full range of an 8-bit frame (radiance 1).
FULL_RANGE = 255.0


def _check_range(name: str, value, lo: float, hi: float) -> None:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name}: expected a number, got {value!r}") from None
    if not (math.isfinite(v) and lo <= v <= hi):
        raise ParameterError(f"{name}: {value!r} is outside [{lo}, {hi}]")


@dataclass(frozen=True)
class Camera:
    """A camera: optics, illumination, sensor and compression.

    The defaults are an ideal camera (no blur, even light, no noise, no compression).

    Parameters
    ----------
    blur : float
        Gaussian point-spread function, sigma in image px (0: none), 0-20.
    gradient : float
        Relative change of the illumination across the frame, linear along the diagonal
        from the top-left corner (``1 - gradient/2``) to the bottom-right one
        (``1 + gradient/2``), 0-1.
    vignetting : float
        Relative loss of light at the frame's corners (cos**4 law: ``tan theta = R / f``
        with ``f`` such that the corners fall to ``1 - vignetting``), 0-0.9.
    photons : float
        Photo-electrons at full scale: Poisson shot noise, variance ``signal / photons``
        (signal as a fraction of full scale); ``inf`` for none.
    noise : float
        Read noise: standard deviation of additive Gaussian noise, a fraction of the full
        intensity range (3/255: 3 grey levels of an 8-bit frame), 0-1.
    jpeg_quality : int, optional
        JPEG quality 1-100 (OpenCV's encoder); None: no compression.
    supersample : int
        The radiance is given at this many times the image's resolution (1-16): blurred
        at ``blur * supersample`` fine px and area-averaged onto the image grid.
    """

    blur: float = 0.0
    gradient: float = 0.0
    vignetting: float = 0.0
    photons: float = math.inf
    noise: float = 0.0
    jpeg_quality: int | None = None
    supersample: int = 1

    def __post_init__(self):
        _check_range("blur", self.blur, 0.0, 20.0)
        _check_range("gradient", self.gradient, 0.0, 1.0)
        _check_range("vignetting", self.vignetting, 0.0, 0.9)
        _check_range("noise", self.noise, 0.0, 1.0)
        try:
            photons = float(self.photons)
        except (TypeError, ValueError):
            photons = math.nan
        if not photons > 0:
            raise ParameterError(
                f"photons: must be > 0 (inf: no shot noise), got {self.photons!r}"
            )
        if self.jpeg_quality is not None and (
            isinstance(self.jpeg_quality, bool)
            or not float(self.jpeg_quality).is_integer()
            or not 1 <= self.jpeg_quality <= 100
        ):
            raise ParameterError(
                f"jpeg_quality: must be an integer 1-100 or None, got {self.jpeg_quality!r}"
            )
        if (
            isinstance(self.supersample, bool)
            or not float(self.supersample).is_integer()
            or not 1 <= self.supersample <= 16
        ):
            raise ParameterError(f"supersample: must be an integer 1-16, got {self.supersample!r}")

    @classmethod
    def from_illumination(cls, illumination: float = 0.0, **fields) -> Camera:
        """A camera whose uneven lighting has one relative amplitude ``illumination``:
        a linear ``gradient`` of ``illumination`` across the frame and a ``vignetting`` of
        ``illumination / 2`` at its corners (0-1; 0: even light). ``fields`` are the other
        :class:`Camera` parameters."""
        _check_range("illumination", illumination, 0.0, 1.0)
        return cls(gradient=float(illumination), vignetting=0.5 * float(illumination), **fields)

    def replace(self, **fields) -> Camera:
        """A copy with ``fields`` changed (checked again)."""
        return replace(self, **fields)


def illumination_field(shape: tuple[int, int], camera: Camera) -> np.ndarray:
    """Relative illumination (float32, ``shape``) of a frame, or of a fine grid.

    ``shape`` is the radiance's ``(height, width)``: the image's shape times
    ``camera.supersample``. The field is the linear ``gradient`` (mean 1 along the
    diagonal) divided by the cos**4 vignetting ``(1 + k rho**2)**2``, ``rho`` the distance
    from the frame's centre over that of its corners, ``(1 + k)**-2 = 1 - vignetting``.
    """
    s = camera.supersample
    fine_h, fine_w = int(shape[0]), int(shape[1])
    h, w = fine_h / s, fine_w / s
    # image coordinates of the (fine) samples: pixel centres at integers
    x = ((np.arange(fine_w, dtype=np.float64) + 0.5) / s - 0.5)[None, :]
    y = ((np.arange(fine_h, dtype=np.float64) + 0.5) / s - 0.5)[:, None]
    cx, cy = (w - 1) / 2, (h - 1) / 2
    light = 1.0 + camera.gradient * ((x / max(w - 1, 1) + y / max(h - 1, 1)) / 2 - 0.5)
    if camera.vignetting > 0:
        rho2 = ((x - cx) ** 2 + (y - cy) ** 2) / max(cx**2 + cy**2, 1e-12)
        k = (1.0 - camera.vignetting) ** -0.5 - 1.0
        light = light / (1.0 + k * rho2) ** 2
    return np.broadcast_to(light, (fine_h, fine_w)).astype(np.float32)


def expose(radiance: np.ndarray, camera: Camera, rng: np.random.Generator) -> np.ndarray:
    """An 8-bit frame of ``radiance`` through ``camera`` (steps in the module's docstring).

    Parameters
    ----------
    radiance : ndarray
        Relative radiance at the sensor, 1 = full scale: ``(s H, s W)`` grey or
        ``(s H, s W, 3)`` RGB, ``s = camera.supersample``; values above 1 saturate.
    camera : Camera
    rng : numpy.random.Generator
        The noise's random numbers (shot noise first, then read noise).

    Returns
    -------
    ndarray, uint8
        ``(H, W)`` or ``(H, W, 3)``.
    """
    import cv2

    radiance = np.asarray(radiance)
    if radiance.ndim not in (2, 3) or (radiance.ndim == 3 and radiance.shape[2] != 3):
        raise ParameterError(
            f"radiance: expected (H, W) grey or (H, W, 3) RGB, got shape {radiance.shape}"
        )
    s = camera.supersample
    if radiance.shape[0] % s or radiance.shape[1] % s or radiance.shape[0] < s:
        raise ParameterError(
            f"radiance: shape {radiance.shape[:2]} is not a multiple of supersample = {s}"
        )
    img = radiance.astype(np.float32)
    if camera.gradient > 0 or camera.vignetting > 0:
        light = illumination_field(img.shape[:2], camera)
        img = img * (light if img.ndim == 2 else light[..., None])
    if camera.blur > 0:
        img = cv2.GaussianBlur(img, (0, 0), camera.blur * s, borderType=cv2.BORDER_REFLECT)
    if s > 1:
        h, w = img.shape[0] // s, img.shape[1] // s
        img = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
    if math.isfinite(camera.photons):
        counts = rng.poisson(np.clip(img, 0.0, None) * camera.photons)
        img = counts.astype(np.float32) / np.float32(camera.photons)
    if camera.noise > 0:
        img = img + rng.normal(0.0, camera.noise, img.shape).astype(np.float32)
    out = np.clip(np.rint(img * np.float32(FULL_RANGE)), 0, 255).astype(np.uint8)
    if camera.jpeg_quality is not None:
        out = _jpeg(out, int(camera.jpeg_quality))
    return out


def _jpeg(image: np.ndarray, quality: int) -> np.ndarray:
    """``image`` (uint8 grey or RGB) encoded as JPEG at ``quality`` and decoded."""
    import cv2

    code = np.ascontiguousarray(image[..., ::-1] if image.ndim == 3 else image)
    ok, buf = cv2.imencode(".jpg", code, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise ParameterError(f"jpeg_quality: OpenCV could not encode a {image.shape} frame")
    decoded = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    return np.ascontiguousarray(decoded[..., ::-1]) if image.ndim == 3 else decoded
