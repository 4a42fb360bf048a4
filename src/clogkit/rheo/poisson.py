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
    convention : str
        How the strains were read: ``"signed"`` (compression negative) or
        ``"magnitudes"`` (both given as positive magnitudes under compression); see
        :func:`strain_convention`.
    convention_reason : str
        Why that convention was used (column names, signs of the data, or asked for).
    vertical_strain, horizontal_strain, residuals : numpy.ndarray
        The fitted points (signed engineering strains) and ε_h − line.
    """

    nu: float
    nu_err: float
    intercept: float
    n_points: int
    r_squared: float
    rms_residual: float
    max_strain: float
    source: str = ""
    convention: str = "signed"
    convention_reason: str = ""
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
            "convention": self.convention,
            "convention_reason": self.convention_reason,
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


#: Strain sign conventions :func:`strain_convention` can choose or be told.
STRAIN_CONVENTIONS = ("auto", "signed", "magnitudes")

#: Words in a column name that say the strains are given as magnitudes.
MAGNITUDE_WORDS = ("compressive", "compression", "magnitude", "absolute", "abs")


def _majority_sign(values: np.ndarray) -> float:
    values = values[np.isfinite(values) & (values != 0)]
    if values.size == 0:
        return 0.0
    return 1.0 if np.sum(values > 0) >= np.sum(values < 0) else -1.0


def strain_convention(
    vertical_strain,
    horizontal_strain,
    *,
    names: tuple[str, str] = ("", ""),
    convention: str = "auto",
) -> tuple[str, str]:
    """Decide how a strain table gives its strains: signed, or as magnitudes.

    Under compression the signed (engineering) strains are ε_v < 0 and, for ν > 0,
    ε_h > 0; many people record both as positive magnitudes instead. Fitting magnitudes
    as signed strains turns ν = 0.31 into −0.31, so the convention is decided and stated:

    1. ``convention`` other than ``"auto"``: that one (the user said so).
    2. A column name containing one of :data:`MAGNITUDE_WORDS` (``"compressive strain"``,
       ``"lateral strain magnitude"``): magnitudes.
    3. The signs of the data (the majority sign of each column): vertical negative →
       signed (compression negative); vertical and horizontal both positive →
       magnitudes of a compression; vertical positive, horizontal negative → signed
       strains of a stretched sample.

    Both columns negative stays signed, which makes ν negative: an auxetic reading that
    :func:`check_poisson_range` refuses unless allowed.

    Parameters
    ----------
    vertical_strain, horizontal_strain : array_like
        The two columns as written.
    names : (str, str)
        Their header names.
    convention : {"auto", "signed", "magnitudes"}

    Returns
    -------
    convention : str
        ``"signed"`` or ``"magnitudes"``.
    reason : str
        One phrase saying why.
    """
    from clogkit.errors import ParameterError

    if convention not in STRAIN_CONVENTIONS:
        raise ParameterError(
            f"unknown strain convention {convention!r}; "
            f"choose from {', '.join(STRAIN_CONVENTIONS)}"
        )
    if convention != "auto":
        return convention, f"as asked (strain_convention={convention})"
    for name in names:
        words = name.lower().replace("_", " ").replace("(", " ").replace(")", " ").split()
        hit = next((w for w in MAGNITUDE_WORDS if w in words), None)
        if hit:
            return "magnitudes", f"column name {name!r} says {hit!r}"
    sv = _majority_sign(np.asarray(vertical_strain, dtype=float))
    sh = _majority_sign(np.asarray(horizontal_strain, dtype=float))
    if sv < 0:
        return "signed", "vertical strain negative: compression negative"
    if sv > 0 and sh > 0:
        return "magnitudes", "both strains positive: magnitudes of a compression"
    if sv > 0 and sh < 0:
        return "signed", "vertical strain positive, horizontal negative: a stretched sample"
    return "signed", "no sign to go by"


def signed_strains(vertical_strain, horizontal_strain, convention: str):
    """Signed engineering strains (compression negative) from a table's columns.

    Magnitudes of a compression become ``(−|ε_v|, ε_h)``: the height shrinks, the width
    grows by the given amount.
    """
    ev = np.asarray(vertical_strain, dtype=float)
    eh = np.asarray(horizontal_strain, dtype=float)
    if convention == "magnitudes":
        return -ev, eh
    return ev, eh


def check_poisson_range(fit: PoissonFit, *, allow_auxetic: bool = False) -> PoissonFit:
    """Refuse a ν that no isotropic elastic solid has, or an auxetic one unless allowed.

    An isotropic elastic solid has −1 ≤ ν ≤ 0.5 (outside, its bulk or shear modulus is
    negative), and the particles clogkit studies (hydrogels, emulsion droplets) have
    0 ≤ ν ≤ 0.5: a negative ν nearly always means the strain convention or the columns
    were read wrong. ν is refused when it lies outside the allowed range by more than
    twice its standard error (so that a near-incompressible gel measured at
    0.51 ± 0.01 is kept).

    Parameters
    ----------
    fit : PoissonFit
    allow_auxetic : bool
        Allow −1 ≤ ν < 0 (an auxetic material, e.g. a re-entrant foam).

    Returns
    -------
    PoissonFit
        ``fit`` itself, when accepted.

    Raises
    ------
    FitError
        Naming the source, the value, the bound and the convention used.
    """
    prefix = f"{fit.source}: " if fit.source else ""
    margin = 2.0 * (fit.nu_err if np.isfinite(fit.nu_err) else 0.0)
    read = f"strains read as {fit.convention} ({fit.convention_reason})"
    value = f"nu = {fit.nu:.3g} ± {fit.nu_err:.2g}"
    if fit.nu - margin > 0.5:
        raise FitError(
            f"{prefix}{value} is above 0.5, which no isotropic elastic solid has (its "
            f"bulk modulus would be negative); {read}: check the columns"
        )
    lower = -1.0 if allow_auxetic else 0.0
    if fit.nu + margin < lower:
        if allow_auxetic:
            raise FitError(
                f"{prefix}{value} is below -1, which no isotropic elastic solid has (its "
                f"shear modulus would be negative); {read}"
            )
        raise FitError(
            f"{prefix}{value} is negative (auxetic) with {read}; hydrogels and droplets "
            "are not auxetic, so the strain convention is likely wrong: give "
            "strain_convention=signed|magnitudes, or allow_auxetic=True if the material "
            "really is auxetic"
        )
    return fit


def fit_poisson_table(
    table: pd.DataFrame,
    *,
    source: str | None = None,
    convention: str = "auto",
    allow_auxetic: bool | None = None,
) -> PoissonFit:
    """Fit ν from a table with ``vertical_strain, horizontal_strain`` or ``height, width``.

    Strain columns are read in the convention :func:`strain_convention` decides (from
    ``convention``, the header names in ``table.attrs["columns"]`` and the signs);
    heights and widths are turned into signed strains relative to the first row.

    Parameters
    ----------
    table : pandas.DataFrame
        From :func:`clogkit.io.rheometer.read_strain_table`, or any table with those
        columns.
    source : str, optional
        Name for messages; default ``table.attrs["source"]``.
    convention : {"auto", "signed", "magnitudes"}
        See :func:`strain_convention`.
    allow_auxetic : bool, optional
        None (default): no range check. Otherwise :func:`check_poisson_range` with it.
    """
    from dataclasses import replace

    source = source or table.attrs.get("source")
    if {"vertical_strain", "horizontal_strain"} <= set(table.columns):
        names = table.attrs.get("columns", {})
        chosen, reason = strain_convention(
            table["vertical_strain"],
            table["horizontal_strain"],
            names=(names.get("vertical_strain", ""), names.get("horizontal_strain", "")),
            convention=convention,
        )
        ev, eh = signed_strains(table["vertical_strain"], table["horizontal_strain"], chosen)
        fit = fit_poisson(ev, eh, source=source)
        fit = replace(fit, convention=chosen, convention_reason=reason)
    elif {"height", "width"} <= set(table.columns):
        ev, eh = strains_from_dimensions(table["height"], table["width"])
        fit = fit_poisson(ev, eh, source=source)
        fit = replace(fit, convention="signed", convention_reason="from heights and widths")
    else:
        raise TableError(
            "a Poisson table needs vertical_strain and horizontal_strain, or "
            f"height and width; it has {', '.join(map(str, table.columns))}"
        )
    if allow_auxetic is not None:
        check_poisson_range(fit, allow_auxetic=allow_auxetic)
    return fit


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
    fit = fit_poisson(ev, eh, source=source)
    from dataclasses import replace

    return replace(
        fit, convention="signed", convention_reason="from image heights and widths"
    ), table
