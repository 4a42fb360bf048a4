"""The softness collapse: sigmoid centres against δ/d, with error bars on both axes.

One point per fitted series (a gravity of the bubble model, a tilt of a hydrogel
chamber): ``a`` (w/d at P_clog = 1/2) with its confidence interval on the y axis, δ/d
with its spread on the x axis:

- **simulations**: δ/d from g/F0 in the chosen convention
  (:func:`clogkit.analysis.softness.bubble_delta_over_d`); g/F0 is a model parameter, so
  there is no x error bar;
- **experiments**: δ/d from the series' own ``delta_over_d`` (with ``delta_over_d_lo``,
  ``delta_over_d_hi`` where the table has them), or from Hertz with the beads' modulus
  E ± its spread σ_E (:func:`hertz_softness`): δ ∝ E*^(−2/3), so the bar runs from δ/d at
  E + σ_E to δ/d at E − σ_E.

:func:`collapse_points` returns the points table (``collapse`` columns below) that
:func:`clogkit.analysis.plots.plot_collapse` draws and ``clogkit collapse`` writes.

Columns: ``origin`` (``clogkit``: fitted here from trials; ``fits table``: a fits table
given as input; ``quoted``: published fits shown for comparison, e.g. the paper's),
``kind`` (simulation | experiment), ``source`` (the folder or file the point came
from), the series columns (``g_over_f0``, ``tilt_deg``, ...), ``delta_over_d,
delta_over_d_lo, delta_over_d_hi``, ``softness`` (the rule that gave δ/d), ``a, a_lo,
a_hi, b, b_lo, b_hi, method``, ``ci_level``, ``n_trials``.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from clogkit.analysis.softness import STANDARD_GRAVITY, hertz_delta_over_d, with_delta_over_d
from clogkit.errors import ParameterError, TableError

#: Columns of the points table, in order (series columns follow ``source``).
POINT_COLUMNS = (
    "delta_over_d",
    "delta_over_d_lo",
    "delta_over_d_hi",
    "softness",
    "a",
    "a_lo",
    "a_hi",
    "b",
    "b_lo",
    "b_hi",
    "method",
    "ci_level",
    "n_trials",
)
_SERIES = ("g_over_f0", "f0", "tilt_deg", "material")


def hertz_softness(
    young_modulus: float,
    young_modulus_sd: float,
    poisson_ratio: float,
    diameter: float,
    density: float,
    tilt_deg,
    *,
    g0: float = STANDARD_GRAVITY,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hertz δ/d of beads with modulus E ± σ_E: (centre, low, high) at each tilt.

    Parameters
    ----------
    young_modulus, young_modulus_sd : float
        E and the spread σ_E of the beads' moduli (e.g. the sample sd of ``clogkit rheo
        hertz`` over beads), Pa. σ_E = 0 gives no bar.
    poisson_ratio, diameter, density : float
        ν, d (m), ρ (kg/m³).
    tilt_deg : float or array_like
        Chamber tilt to the horizontal, degrees.
    g0 : float
        Gravity, m/s².

    Returns
    -------
    centre, low, high : ndarray
        δ/d at E, at E + σ_E (softer bound: smaller δ) and at E − σ_E (inf if σ_E >= E).
    """
    if not young_modulus_sd >= 0:
        raise ParameterError(f"the modulus spread must be >= 0, got {young_modulus_sd!r}")
    tilt = np.atleast_1d(np.asarray(tilt_deg, dtype=float))

    def at(e):
        return np.atleast_1d(
            hertz_delta_over_d(e, poisson_ratio, diameter, density, g0=g0, tilt_deg=tilt)
        )

    centre = at(young_modulus)
    low = at(young_modulus + young_modulus_sd)
    if young_modulus_sd < young_modulus:
        high = at(young_modulus - young_modulus_sd)
    else:
        high = np.full_like(centre, np.inf)
    return centre, low, high


def collapse_points(
    fits: pd.DataFrame,
    *,
    kind: str,
    origin: str,
    source: str,
    convention: str = "paper",
    hertz: dict | None = None,
) -> pd.DataFrame:
    """The collapse points of one fits table.

    Parameters
    ----------
    fits : pandas.DataFrame
        A fits table (one row per series): ``a, a_lo, a_hi, b, ...`` and the series
        columns; simulations carry ``g_over_f0``, experiments ``delta_over_d`` or (with
        ``hertz``) ``tilt_deg``.
    kind : {"simulation", "experiment"}
    origin : str
        ``"clogkit"`` (fitted here) or ``"quoted"`` (a table of fits as published).
    source : str
        The folder or file the fits came from (kept in the ``source`` column).
    convention : {"paper", "model"}
        Bubble-model softness convention (simulations).
    hertz : dict, optional
        Experiments without a ``delta_over_d`` column: keyword arguments of
        :func:`hertz_softness` except ``tilt_deg`` (taken from the ``tilt_deg`` column,
        90° where absent).

    Returns
    -------
    pandas.DataFrame
        The points (module docstring).
    """
    if kind not in ("simulation", "experiment"):
        raise ValueError(f"kind must be 'simulation' or 'experiment', got {kind!r}")
    if kind == "experiment" and hertz is not None and "delta_over_d" not in fits.columns:
        tilt = (
            fits["tilt_deg"].to_numpy(float)
            if "tilt_deg" in fits.columns
            else np.full(len(fits), 90.0)
        )
        centre, low, high = hertz_softness(tilt_deg=tilt, **hertz)
        out = fits.assign(
            delta_over_d=centre,
            delta_over_d_lo=low,
            delta_over_d_hi=high,
            softness=(
                f"Hertz self-weight, E = {hertz['young_modulus'] / 1e3:.4g} ± "
                f"{hertz['young_modulus_sd'] / 1e3:.3g} kPa (bar: E ∓ σ_E), "
                f"ν = {hertz['poisson_ratio']:g}, d = {hertz['diameter'] * 1e3:.4g} mm, "
                f"ρ = {hertz['density']:g} kg/m³"
            ),
        )
    else:
        out = with_delta_over_d(fits, kind=kind, convention=convention, name=source)
        for column in ("delta_over_d_lo", "delta_over_d_hi"):
            if column not in out.columns:
                out[column] = out["delta_over_d"]
    out = out.assign(origin=origin, kind=kind, source=source)
    for column in ("a_lo", "a_hi", "b", "b_lo", "b_hi", "ci_level", "n_trials"):
        if column not in out.columns:
            out[column] = np.nan
    bad = ~(out["delta_over_d_lo"] <= out["delta_over_d"]) | ~(
        out["delta_over_d"] <= out["delta_over_d_hi"]
    )
    if bad.any():
        raise TableError(f"{source}: delta_over_d_lo <= delta_over_d <= delta_over_d_hi fails")
    series = [c for c in _SERIES if c in out.columns]
    return out[["origin", "kind", "source", *series, *POINT_COLUMNS]].reset_index(drop=True)


def _reach(values, lo, hi):
    """Signed distances from each value down to ``lo`` and up to ``hi`` (nan if open)."""
    values = np.asarray(values, dtype=float)
    return values - np.asarray(lo, dtype=float), np.asarray(hi, dtype=float) - values


def excludes_estimate(values, lo, hi) -> np.ndarray:
    """Whether each interval has a finite limit on the wrong side of its value.

    A percentile bootstrap whose replicates all separate (a step fitted to P_clog that
    goes 1, 0, 2/3, 0) can give an interval that excludes its own estimate: no interval
    to compare anything with. An open (nan) limit excludes nothing.
    """
    below, above = _reach(values, lo, hi)
    return (below < 0) | (above < 0)


def error_bars(values, lo, hi) -> np.ndarray:
    """Asymmetric error bars (2, n) from limits; an open or missing limit draws none,
    and neither does a limit on the wrong side of its value (:func:`excludes_estimate`).
    """
    below, above = _reach(values, lo, hi)
    below = np.where(np.isfinite(below) & (below >= 0), below, 0.0)
    above = np.where(np.isfinite(above) & (above >= 0), above, 0.0)
    return np.vstack([below, above])


__all__ = [
    "POINT_COLUMNS",
    "collapse_points",
    "error_bars",
    "excludes_estimate",
    "hertz_softness",
]
