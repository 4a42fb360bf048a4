"""Poisson ratio of compressed cubes: from strain tables or side-view image sequences.

A cube compressed by a flat plate shortens by the vertical (engineering) strain
ε_v = (h − h₀)/h₀ < 0 and widens by the horizontal strain ε_h = (w − w₀)/w₀ > 0. For a
linear material ε_h = −ν ε_v, so ν = −slope of ε_h against ε_v (a straight-line fit with
an intercept, so that a small offset in the reference frame does not bias ν).

From images, :func:`measure_cube` finds the cube's height and width in one side view by
edge detection: the positions of the strongest intensity gradients, located to a fraction
of a pixel, along profiles averaged across the cube's middle; :func:`measure_cube_sequence`
does that frame by frame.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from clogkit.errors import FitError, InputError, TableError


@dataclass(frozen=True)
class PoissonFit:
    """Result of a Poisson-ratio fit.

    Attributes
    ----------
    nu, nu_err : float
        Poisson ratio (−slope of ε_h against ε_v) and its standard error.
    intercept : float
        ε_h at ε_v = 0.
    n_points : int
        Points fitted.
    r_squared : float
        Coefficient of determination of the line.
    rms_residual : float
        Root-mean-square residual of ε_h.
    max_strain : float
        Largest |ε_v| fitted.
    source : str
        File or folder the data came from.
    vertical_strain, horizontal_strain, residuals : numpy.ndarray
        The fitted points and ε_h − line.
    """

    nu: float
    nu_err: float
    intercept: float
    n_points: int
    r_squared: float
    rms_residual: float
    max_strain: float
    source: str = ""
    vertical_strain: np.ndarray = field(
        default_factory=lambda: np.empty(0), repr=False, compare=False
    )
    horizontal_strain: np.ndarray = field(
        default_factory=lambda: np.empty(0), repr=False, compare=False
    )
    residuals: np.ndarray = field(default_factory=lambda: np.empty(0), repr=False, compare=False)

    def to_dict(self) -> dict:
        """Scalar results as a plain dict (arrays left out)."""
        return {
            "file": self.source,
            "nu": self.nu,
            "nu_err": self.nu_err,
            "intercept": self.intercept,
            "n_points": self.n_points,
            "r_squared": self.r_squared,
            "rms_residual": self.rms_residual,
            "max_strain": self.max_strain,
        }

    def plot(self, ax=None):
        """ε_h against ε_v with the fitted line; see :func:`clogkit.rheo.plots`."""
        from clogkit.rheo.plots import plot_poisson_fit

        return plot_poisson_fit(self, ax=ax)


def fit_poisson(vertical_strain, horizontal_strain, *, source: str | None = None) -> PoissonFit:
    """Poisson ratio ν = −slope of horizontal against vertical strain.

    Parameters
    ----------
    vertical_strain, horizontal_strain : array_like
        Engineering strains (dimensionless), same sign convention for both
        (compression negative). Pairs with a NaN are dropped.
    source : str, optional
        Name for error messages and the result.

    Returns
    -------
    PoissonFit

    Raises
    ------
    FitError
        Fewer than three points, or the vertical strain does not vary.

    Examples
    --------
    >>> import numpy as np
    >>> ev = np.linspace(0, -0.1, 11)
    >>> round(fit_poisson(ev, -0.27 * ev).nu, 6)
    0.27
    """
    prefix = f"{source}: " if source else ""
    ev = np.asarray(vertical_strain, dtype=float).ravel()
    eh = np.asarray(horizontal_strain, dtype=float).ravel()
    if ev.shape != eh.shape:
        raise InputError(
            source or "strains", f"{ev.size} vertical but {eh.size} horizontal strains"
        )
    keep = np.isfinite(ev) & np.isfinite(eh)
    ev, eh = ev[keep], eh[keep]
    if ev.size < 3:
        raise FitError(f"{prefix}only {ev.size} strain pairs; a Poisson fit needs 3")
    spread = float(np.ptp(ev))
    if spread <= 1e-12:
        raise FitError(f"{prefix}the vertical strain does not vary; nothing to fit")
    design = np.column_stack([ev, np.ones_like(ev)])
    (slope, intercept), *_ = np.linalg.lstsq(design, eh, rcond=None)
    residuals = eh - (slope * ev + intercept)
    dof = ev.size - 2
    sxx = float(np.sum((ev - ev.mean()) ** 2))
    slope_err = math.sqrt(float(residuals @ residuals) / dof / sxx) if dof > 0 else math.nan
    total = float(np.sum((eh - eh.mean()) ** 2))
    r_squared = 1.0 - float(residuals @ residuals) / total if total > 0 else math.nan
    return PoissonFit(
        nu=float(-slope),
        nu_err=slope_err,
        intercept=float(intercept),
        n_points=int(ev.size),
        r_squared=r_squared,
        rms_residual=float(np.sqrt(np.mean(residuals**2))),
        max_strain=float(np.max(np.abs(ev))),
        source=source or "",
        vertical_strain=ev,
        horizontal_strain=eh,
        residuals=residuals,
    )


def strains_from_dimensions(height, width, *, reference: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Engineering strains from heights and widths, relative to frame ``reference``.

    Returns ``(vertical_strain, horizontal_strain)`` = ``(h/h_ref − 1, w/w_ref − 1)``.
    """
    h = np.asarray(height, dtype=float)
    w = np.asarray(width, dtype=float)
    if not (h[reference] > 0 and w[reference] > 0):
        raise FitError("reference height and width must be positive")
    return h / h[reference] - 1.0, w / w[reference] - 1.0


def fit_poisson_table(table: pd.DataFrame, *, source: str | None = None) -> PoissonFit:
    """Fit ν from a table with ``vertical_strain, horizontal_strain`` or ``height, width``.

    Heights and widths are turned into strains relative to the first row.
    """
    source = source or table.attrs.get("source")
    if {"vertical_strain", "horizontal_strain"} <= set(table.columns):
        return fit_poisson(table["vertical_strain"], table["horizontal_strain"], source=source)
    if {"height", "width"} <= set(table.columns):
        ev, eh = strains_from_dimensions(table["height"], table["width"])
        return fit_poisson(ev, eh, source=source)
    raise TableError(
        "a Poisson table needs vertical_strain and horizontal_strain, or "
        f"height and width; it has {', '.join(map(str, table.columns))}"
    )


def _subpixel_peak(values: np.ndarray, index: int) -> float:
    """Peak position refined by a parabola through log values (exact for a Gaussian)."""
    if index <= 0 or index >= values.size - 1:
        return float(index)
    a, b, c = values[index - 1], values[index], values[index + 1]
    if a > 0 and b > 0 and c > 0:
        a, b, c = math.log(a), math.log(b), math.log(c)
    denominator = a - 2.0 * b + c
    if denominator >= 0:
        return float(index)
    return float(index) + 0.5 * (a - c) / denominator


def _edge_pair(profile: np.ndarray) -> tuple[float, float, float]:
    """Positions of the two strongest opposite-signed edges, and their weaker strength."""
    gradient = np.gradient(profile)
    first = int(np.argmax(np.abs(gradient)))
    sign = math.copysign(1.0, gradient[first])
    opposite = -sign * gradient
    # Keep the second edge off the first one's flank.
    guard = slice(max(first - 2, 0), first + 3)
    opposite[guard] = -np.inf
    second = int(np.argmax(opposite))
    strength = min(abs(gradient[first]), float(opposite[second]))
    e1 = _subpixel_peak(np.abs(gradient), first)
    e2 = _subpixel_peak(np.maximum(-sign * gradient, 0.0), second)
    lo, hi = sorted((e1, e2))
    return lo, hi, strength


def _grey(image) -> np.ndarray:
    array = np.asarray(image, dtype=float)
    if array.ndim == 3:
        array = array[..., :3].mean(axis=2)
    if array.ndim != 2:
        raise InputError(
            "frame", f"expected a grey H×W or RGB H×W×3 image, got shape {np.shape(image)}"
        )
    return array


def measure_cube(
    image, *, smoothing: float = 1.0, min_contrast: float = 5.0
) -> tuple[float, float]:
    """Height and width (px) of a cube in a side view between two plates.

    The cube's left and right edges are the strongest opposite-signed gradients of the
    intensity profile averaged down the image (the plates span the width and add no
    horizontal edge), then refined on rows through the cube's middle half; its top and
    bottom (where it meets the plates) are those of the profile averaged across the cube's
    middle half of columns. Edge positions are located to a fraction of a pixel.

    Parameters
    ----------
    image : array_like
        Grey H×W or RGB H×W×3 frame. The cube must differ in brightness from both the
        background beside it and the plates.
    smoothing : float
        Gaussian smoothing σ (px) before differentiating.
    min_contrast : float
        Smallest accepted edge strength (grey levels per px after averaging).

    Returns
    -------
    height, width : float
        In pixels.

    Raises
    ------
    InputError
        If no pair of edges is strong enough (no cube in the frame).
    """
    from scipy.ndimage import gaussian_filter

    grey = _grey(image)
    smooth = gaussian_filter(grey, smoothing) if smoothing > 0 else grey
    rows, cols = smooth.shape
    left, right, strength = _edge_pair(smooth.mean(axis=0))
    top = bottom = None
    for _ in range(2):
        mid, quarter = (left + right) / 2, (right - left) / 4
        c0, c1 = max(int(round(mid - quarter)), 0), min(int(round(mid + quarter)) + 1, cols)
        top, bottom, strength_v = _edge_pair(smooth[:, c0:c1].mean(axis=1))
        mid, quarter = (top + bottom) / 2, (bottom - top) / 4
        r0, r1 = max(int(round(mid - quarter)), 0), min(int(round(mid + quarter)) + 1, rows)
        left, right, strength = _edge_pair(smooth[r0:r1, :].mean(axis=0))
        strength = min(strength, strength_v)
    if not strength >= min_contrast or right - left < 3 or bottom - top < 3:
        raise InputError("frame", "no cube found: no pair of strong opposite edges")
    return float(bottom - top), float(right - left)


def measure_cube_sequence(
    frames: Iterable,
    *,
    smoothing: float = 1.0,
    min_contrast: float = 5.0,
    progress: bool = False,
    source: str | None = None,
) -> pd.DataFrame:
    """Measure the cube in every frame.

    Parameters
    ----------
    frames : iterable of array_like
        Grey or RGB frames (e.g. :func:`clogkit.io.video.open_video` or a list).
    smoothing, min_contrast : float
        See :func:`measure_cube`.
    progress : bool
        Show a progress bar on stderr.
    source : str, optional
        Name for error messages.

    Returns
    -------
    pandas.DataFrame
        ``frame, height, width`` (px).
    """
    from tqdm import tqdm

    total = len(frames) if hasattr(frames, "__len__") else None
    rows = []
    for index, frame in enumerate(
        tqdm(frames, total=total, disable=not progress or None, desc="cube", unit="frame")
    ):
        try:
            height, width = measure_cube(frame, smoothing=smoothing, min_contrast=min_contrast)
        except InputError as exc:
            raise InputError(source or "frames", f"frame {index}: {exc.problem}") from None
        rows.append((index, height, width))
    if not rows:
        raise InputError(source or "frames", "no frames")
    return pd.DataFrame(rows, columns=["frame", "height", "width"])


def poisson_from_frames(
    frames: Iterable, *, smoothing: float = 1.0, progress: bool = False, source: str | None = None
) -> tuple[PoissonFit, pd.DataFrame]:
    """ν from a side-view sequence of a compressed cube (first frame = reference).

    Returns the fit and the measurement table ``frame, height, width, vertical_strain,
    horizontal_strain``.
    """
    table = measure_cube_sequence(frames, smoothing=smoothing, progress=progress, source=source)
    ev, eh = strains_from_dimensions(table["height"], table["width"])
    table["vertical_strain"] = ev
    table["horizontal_strain"] = eh
    return fit_poisson(ev, eh, source=source), table
