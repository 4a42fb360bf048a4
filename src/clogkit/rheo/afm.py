"""Hertz fits of AFM indentation curves: separation, approach segment, contact, E.

Preprocessing, in this order (the defaults; nanite calls the first step
``compute_tip_position``):

1. **Tip–sample separation** ``s = h + F/k`` from the measured piezo height ``h`` and the
   cantilever deflection ``d = F/k`` (force over spring constant): once the tip touches,
   the piezo goes on moving while the bent cantilever holds the tip back, and the
   indentation is the part of the piezo travel that the deflection does not take up.
2. **Approach segment** only (afmformats' segment 0); the retract segment carries
   adhesion and is not fitted. A file without an approach segment is refused.
3. **Orientation**: indentation travel ``x = s₀ − s`` (or ``s − s₀`` when the separation
   grows on the approach), so that x increases into the sample; the force is used with
   the file's sign (repulsive positive).
4. **Baseline and contact point**: fitted jointly with E by least squares of
   ``F = b + (4/3) E/(1 − ν²) √R (x − x₀)₊^{3/2}`` over the whole approach segment
   (the contact point x₀ by a profiled sum of squares: grid, Brent, then a joint
   Levenberg–Marquardt step; see :func:`clogkit.rheo.hertz.fit_hertz`). This is
   nanite's "fit the contact point as a model parameter" route with a constant baseline
   and no contact-point weighting; nanite's separate contact-point estimators
   (``deviation_from_baseline``, ``fit_constant_line``, ...) only seed its fit.
5. Optional caps of the fit range by force above the baseline or by strain δ/2R.

Every threshold is relative to the data (the force range and the residual noise), so a
curve in nN and µm fits exactly as the same curve in N and m.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pandas as pd

from clogkit.errors import ClogkitError, InputError
from clogkit.rheo.hertz import HertzFit, fit_hertz

#: Columns of the per-curve table of :func:`fit_afm_curves`.
MAP_COLUMNS = (
    "curve",
    "grid_index_x",
    "grid_index_y",
    "position_x",
    "position_y",
    "E",
    "E_err",
    "contact_separation",
    "n_points",
    "rms_residual",
    "error",
)


def tip_sample_separation(height, force, spring_constant: float) -> np.ndarray:
    """Tip–sample separation ``s = h + F/k`` (m).

    Parameters
    ----------
    height : array_like
        Measured piezo height h (m).
    force : array_like
        Cantilever force F (N), repulsive positive.
    spring_constant : float
        Cantilever spring constant k (N/m).
    """
    return np.asarray(height, dtype=float) + np.asarray(force, dtype=float) / spring_constant


def approach_curve(curve: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """Indentation travel (m) and force (N) of the approach segment of one AFM curve.

    Parameters
    ----------
    curve : pandas.DataFrame
        One table of :func:`clogkit.io.afm.read_afm` (``height, force, segment``;
        ``attrs["spring_constant"]``).

    Returns
    -------
    travel : numpy.ndarray
        ``s₀ − s`` along the approach (increasing into the sample; see the module
        docstring, step 3), non-finite points dropped.
    force : numpy.ndarray
        Force (N), repulsive positive.

    Raises
    ------
    InputError
        Naming the file and curve: no spring constant, no approach segment (a
        retract-only file), or no finite points.
    """
    travel, force, _origin, _direction = _approach(curve)
    return travel, force


def _approach(
    curve: pd.DataFrame, separation_range: tuple[float, float] | None = None
) -> tuple[np.ndarray, np.ndarray, float, float]:
    source = curve.attrs.get("source", "curve")
    label = f"curve {curve.attrs.get('curve', 0)}"
    k = curve.attrs.get("spring_constant")
    if k is None or not (np.isfinite(k) and k > 0):
        raise InputError(
            source,
            f"{label}: the file does not record the cantilever spring constant; give it "
            "(spring_constant=K, in N/m)",
        )
    approach = curve[curve["segment"] == 0]
    if approach.empty:
        segments = sorted(set(curve["segment"].tolist()))
        raise InputError(
            source,
            f"{label} has no approach segment (segments {segments}); a Hertz fit needs "
            "the approach (extend) curve, not only the retract",
        )
    separation = tip_sample_separation(approach["height"], approach["force"], float(k))
    force = approach["force"].to_numpy(dtype=float)
    finite = np.isfinite(separation) & np.isfinite(force)
    if finite.sum() < 2:
        raise InputError(source, f"{label}: the approach segment has no finite points")
    separation, force = separation[finite], force[finite]
    direction = -1.0 if separation[-1] <= separation[0] else 1.0
    if separation_range is not None:
        lo, hi = sorted(float(v) for v in separation_range)
        keep = (separation >= lo) & (separation <= hi)
        if keep.sum() < 2:
            raise InputError(
                source,
                f"{label}: no approach points with a separation in [{lo:.4g}, {hi:.4g}] m "
                f"(the approach spans [{separation.min():.4g}, {separation.max():.4g}] m)",
            )
        separation, force = separation[keep], force[keep]
    return direction * (separation - separation[0]), force, float(separation[0]), direction


def fit_afm_curve(
    curve: pd.DataFrame,
    *,
    nu: float,
    radius: float,
    separation_range: tuple[float, float] | None = None,
    **options,
) -> tuple[HertzFit, float]:
    """Hertz fit (paraboloid of radius R, one contact) of one AFM approach curve.

    Parameters
    ----------
    curve : pandas.DataFrame
        As for :func:`approach_curve`.
    nu : float
        Poisson ratio of the sample.
    radius : float
        Indenter tip radius R (m).
    separation_range : (float, float), optional
        Fit only approach points whose tip–sample separation lies in this range (m), in
        the file's height reference (nanite's ``range_x`` with ``range_type="absolute"``).
        Default: the whole approach segment.
    **options
        Passed to :func:`clogkit.rheo.hertz.fit_hertz` (``max_force``, ``max_strain``).

    Returns
    -------
    fit : HertzFit
        ``geometry="sphere-on-flat"``, ``diameter = 2R``; travel in m as
        :func:`approach_curve` gives it.
    contact_separation : float
        Tip–sample separation at contact (m), in the file's height reference.
    """
    travel, force, origin, direction = _approach(curve, separation_range)
    source = curve.attrs.get("source", "curve")
    options.setdefault("source", f"{source} (curve {curve.attrs.get('curve', 0)})")
    fit = fit_hertz(travel, force, nu=nu, geometry="sphere-on-flat", radius=radius, **options)
    return fit, float(origin + direction * fit.contact_point)


def fit_afm_curves(
    curves: list[pd.DataFrame],
    *,
    nu: float,
    radius: float,
    progress: Callable[[int, int], None] | None = None,
    **options,
) -> pd.DataFrame:
    """E of every curve of an AFM file (a single curve or a force map).

    A curve that cannot be fitted (never makes contact, too few points) gets NaN values
    and its one-line reason in ``error``; the others are still fitted. ``progress``, if
    given, is called as ``progress(done, total)`` after each curve; the other options go
    to :func:`fit_afm_curve`.

    Returns
    -------
    pandas.DataFrame
        One row per curve, columns :data:`MAP_COLUMNS`: ``curve`` (index in the file),
        ``grid_index_x/y`` (map pixel, -1 for a single curve), ``position_x/y`` (m, NaN
        when not recorded), ``E, E_err`` (Pa), ``contact_separation`` (m),
        ``n_points``, ``rms_residual`` (N), ``error`` (str, empty when fitted).
    """
    rows = []
    for curve in curves:
        attrs = curve.attrs
        row = {
            "curve": int(attrs.get("curve", len(rows))),
            "grid_index_x": _int_or(attrs.get("grid_index_x"), -1),
            "grid_index_y": _int_or(attrs.get("grid_index_y"), -1),
            "position_x": _float_or_nan(attrs.get("position_x")),
            "position_y": _float_or_nan(attrs.get("position_y")),
            "E": np.nan,
            "E_err": np.nan,
            "contact_separation": np.nan,
            "n_points": 0,
            "rms_residual": np.nan,
            "error": "",
        }
        try:
            fit, contact = fit_afm_curve(curve, nu=nu, radius=radius, **options)
        except ClogkitError as exc:
            row["error"] = str(exc)
        else:
            row.update(
                E=fit.E,
                E_err=fit.E_err,
                contact_separation=contact,
                n_points=fit.n_points,
                rms_residual=fit.rms_residual,
            )
        rows.append(row)
        if progress is not None:
            progress(len(rows), len(curves))
    return pd.DataFrame(rows, columns=list(MAP_COLUMNS))


def _int_or(value, default: int) -> int:
    try:
        return int(value)
    except (TypeError, ValueError):
        return default


def _float_or_nan(value) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return float("nan")


def modulus_grid(table: pd.DataFrame) -> tuple[np.ndarray, tuple[int, int]]:
    """E on the map grid: an array indexed ``[y, x]`` over the measured index range.

    Parameters
    ----------
    table : pandas.DataFrame
        From :func:`fit_afm_curves`, with grid indices (not -1).

    Returns
    -------
    grid : numpy.ndarray
        E (Pa), NaN where a pixel was not measured or not fitted.
    origin : (int, int)
        Grid index (x, y) of ``grid[0, 0]``.
    """
    ix = table["grid_index_x"].to_numpy(dtype=int)
    iy = table["grid_index_y"].to_numpy(dtype=int)
    if ix.size == 0 or (ix < 0).any() or (iy < 0).any():
        raise ValueError("modulus_grid needs map curves with grid indices")
    x0, y0 = int(ix.min()), int(iy.min())
    grid = np.full((int(iy.max()) - y0 + 1, int(ix.max()) - x0 + 1), np.nan)
    grid[iy - y0, ix - x0] = table["E"].to_numpy(dtype=float)
    return grid, (x0, y0)
