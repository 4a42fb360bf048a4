"""Softness δ/d: how much one particle deforms under its own weight, over its diameter.

Two systems, three numbers, each named for what it is:

Hertz (hydrogel beads, glass beads...)
    The weight of a sphere balanced by one Hertz contact with a flat rigid plane,

        (1/6) π d³ ρ g = (4/3) E* (d/2)^½ δ^{3/2},   E* = E / (1 − ν²),

    so δ = [π d³ ρ g / (8 E* (d/2)^½)]^{2/3} (:func:`hertz_self_weight_deformation`).
    In a chamber tilted by θ from the horizontal the in-plane gravity is g = g0 sin θ.
Bubble model, the paper's convention (``"paper"``)
    δ/d = 2 g/F0, as stated in the paper and used for its Fig. 6. Use it to reproduce
    that collapse plot.
Bubble model, the model's own self-weight deformation (``"model"``)
    A droplet of radius R = ⟨R⟩ = 1 (ρ = 1) at rest on a flat wall, its weight ρ g R²
    balanced by the wall force F0 (1/h − 1/R): δ = R − h = R x/(1 + x) with
    x = ρ g R³/F0 = g/F0, so δ/d = (g/F0) / (2 (1 + g/F0)) ≈ g/(2 F0), a factor 4 below
    the paper's convention for small g/F0.

All inputs are SI (use :func:`clogkit.units.parse_quantity` for text with units).

Examples
--------
>>> round(hertz_delta_over_d(140e3, 0.27, 13.1e-3, 1000.0, tilt_deg=90.0), 4)
0.0061
>>> float(bubble_delta_over_d(0.01, convention="paper"))
0.02
>>> round(float(bubble_delta_over_d(0.01, convention="model")), 6)
0.00495
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from clogkit.errors import ParameterError, TableError

#: Standard gravity g0, m/s².
STANDARD_GRAVITY = 9.80665

#: Largest self-weight δ/d a Hertz estimate is given for. Hertz's solution assumes a
#: contact radius a = √(R δ) small against the sphere's radius R; at δ/d = 0.1 it is
#: already 0.45 R. A larger value is not a softness but a sign of wrong inputs (a modulus
#: in Pa for kPa, a diameter in m for mm) or of a particle Hertz does not describe.
HERTZ_MAX_DELTA_OVER_D = 0.1

#: Bubble-model softness conventions, with what each one is.
CONVENTIONS = {
    "paper": "paper's convention δ/d = 2 g/F0",
    "model": "model's self-weight deformation δ/d = (g/F0) / (2 (1 + g/F0))",
}


def inplane_gravity(g0: float | np.ndarray, tilt_deg: float | np.ndarray) -> np.ndarray:
    """In-plane gravity g0 sin θ of a chamber tilted by θ from the horizontal.

    Parameters
    ----------
    g0 : float or array_like
        Gravitational acceleration, m/s².
    tilt_deg : float or array_like
        Tilt of the chamber plane to the horizontal, degrees, in (0, 90].
    """
    tilt = np.asarray(tilt_deg, dtype=float)
    if np.any(~(tilt > 0.0)) or np.any(tilt > 90.0):
        raise ParameterError(f"tilt must be in (0, 90] degrees, got {tilt_deg!r}")
    return _scalar_or_array(np.asarray(g0, dtype=float) * np.sin(np.radians(tilt)))


def effective_modulus(young_modulus: float, poisson_ratio: float) -> float:
    """E* = E / (1 − ν²), Pa, for a soft sphere on a rigid plane."""
    if not young_modulus > 0:
        raise ParameterError(f"Young's modulus must be positive, got {young_modulus!r}")
    if not -1.0 < poisson_ratio < 0.5 + 1e-12:
        raise ParameterError(f"Poisson ratio must be in (-1, 0.5], got {poisson_ratio!r}")
    return young_modulus / (1.0 - poisson_ratio**2)


def hertz_self_weight_deformation(
    young_modulus: float,
    poisson_ratio: float,
    diameter: float,
    density: float,
    gravity: float | np.ndarray,
) -> np.ndarray:
    """Hertz indentation δ (m) of a sphere resting under its own weight on a rigid plane.

    Solves (1/6) π d³ ρ g = (4/3) E* (d/2)^½ δ^{3/2} for δ.

    Parameters
    ----------
    young_modulus : float
        E, Pa.
    poisson_ratio : float
        ν.
    diameter : float
        d, m.
    density : float
        ρ, kg/m³.
    gravity : float or array_like
        In-plane gravitational acceleration g, m/s² (see :func:`inplane_gravity`).

    Returns
    -------
    ndarray
        δ, m.

    Raises
    ------
    ParameterError
        Bad inputs, or δ/d above :data:`HERTZ_MAX_DELTA_OVER_D` (outside Hertz's
        small-deformation range).
    """
    if not diameter > 0:
        raise ParameterError(f"diameter must be positive, got {diameter!r}")
    if not density > 0:
        raise ParameterError(f"density must be positive, got {density!r}")
    g = np.asarray(gravity, dtype=float)
    if np.any(g < 0):
        raise ParameterError(f"gravity must be >= 0, got {gravity!r}")
    e_star = effective_modulus(young_modulus, poisson_ratio)
    weight = np.pi * diameter**3 * density * g / 6.0
    delta = (weight / ((4.0 / 3.0) * e_star * np.sqrt(diameter / 2.0))) ** (2.0 / 3.0)
    worst = float(np.max(delta)) / diameter
    if worst > HERTZ_MAX_DELTA_OVER_D:
        raise ParameterError(
            f"Hertz self-weight deformation δ/d = {worst:.3g} is outside Hertz's "
            f"small-deformation range (δ/d <= {HERTZ_MAX_DELTA_OVER_D:g}) for E = "
            f"{young_modulus:.4g} Pa, d = {diameter:.4g} m, ρ = {density:.4g} kg/m³, "
            f"g = {float(np.max(g)):.4g} m/s² (a unit wrong?)"
        )
    return _scalar_or_array(delta)


def hertz_delta_over_d(
    young_modulus: float,
    poisson_ratio: float,
    diameter: float,
    density: float,
    *,
    g0: float = STANDARD_GRAVITY,
    tilt_deg: float | np.ndarray = 90.0,
) -> np.ndarray:
    """Hertz self-weight softness δ/d with in-plane gravity g0 sin θ.

    Parameters
    ----------
    young_modulus, poisson_ratio, diameter, density : float
        E (Pa), ν, d (m), ρ (kg/m³).
    g0 : float
        Gravity, m/s² (default standard gravity; the paper uses 9.8).
    tilt_deg : float or array_like
        Chamber tilt θ to the horizontal (90: vertical chamber, full gravity).

    Returns
    -------
    ndarray or float
        δ/d.
    """
    g = inplane_gravity(g0, tilt_deg)
    return (
        hertz_self_weight_deformation(young_modulus, poisson_ratio, diameter, density, g)
        / diameter
    )


def bubble_delta_over_d_paper(g_over_f0: float | np.ndarray) -> np.ndarray:
    """The paper's bubble-model softness convention δ/d = 2 g/F0."""
    return _scalar_or_array(2.0 * _check_g_over_f0(g_over_f0))


def bubble_delta_over_d_model(g_over_f0: float | np.ndarray) -> np.ndarray:
    """The bubble model's own self-weight deformation δ/d = (g/F0) / (2 (1 + g/F0)).

    From the wall force F0 (1/h − 1/R) balancing the weight ρ g R² of one droplet of
    radius R = ⟨R⟩ = 1 (ρ = 1) at rest on a flat wall; d = 2R.
    """
    x = _check_g_over_f0(g_over_f0)
    return _scalar_or_array(x / (2.0 * (1.0 + x)))


def bubble_delta_over_d(g_over_f0: float | np.ndarray, *, convention: str = "paper") -> np.ndarray:
    """Bubble-model softness δ/d from g/F0, in the named ``convention`` ("paper"|"model")."""
    if convention == "paper":
        return bubble_delta_over_d_paper(g_over_f0)
    if convention == "model":
        return bubble_delta_over_d_model(g_over_f0)
    raise ParameterError(f"convention must be one of {', '.join(CONVENTIONS)}, got {convention!r}")


def _scalar_or_array(value: np.ndarray) -> np.ndarray | float:
    # Scalars in, a plain float out (so results print and compare as numbers).
    return float(value) if np.ndim(value) == 0 else value


def _check_g_over_f0(g_over_f0) -> np.ndarray:
    x = np.asarray(g_over_f0, dtype=float)
    if np.any(~(x > 0)) or np.any(~np.isfinite(x)):
        raise ParameterError(f"g/F0 must be a positive number, got {g_over_f0!r}")
    return x


def with_delta_over_d(
    fits: pd.DataFrame, *, kind: str, convention: str = "paper", name: str = "fits table"
) -> pd.DataFrame:
    """A copy of a fits table with the softness column ``delta_over_d`` filled in.

    Parameters
    ----------
    fits : pandas.DataFrame
        A ``fits`` table (one row per series).
    kind : {"experiment", "simulation"}
        Experiments must carry ``delta_over_d`` themselves (e.g. from
        ``clogkit softness hertz``). Simulations carry ``g_over_f0``, converted with
        ``convention``; a simulation table that has ``delta_over_d`` but no ``g_over_f0``
        is used as it is.
    convention : {"paper", "model"}
        Bubble-model convention (simulations only).
    name : str
        What to call the table in error messages (e.g. its file name).

    Returns
    -------
    pandas.DataFrame
        With ``delta_over_d`` and ``softness`` (the rule that gave δ/d) columns.

    Raises
    ------
    TableError
        If the softness cannot be had from the columns present.
    """
    out = fits.copy()
    if kind == "simulation" and "g_over_f0" in out.columns:
        if out["g_over_f0"].isna().any():
            raise TableError(f"{name}: g_over_f0 has missing values")
        out["delta_over_d"] = bubble_delta_over_d(
            out["g_over_f0"].to_numpy(float), convention=convention
        )
        out["softness"] = CONVENTIONS[convention]
        return out
    if "delta_over_d" in out.columns:
        if out["delta_over_d"].isna().any() or not (out["delta_over_d"].astype(float) > 0).all():
            raise TableError(f"{name}: delta_over_d must be a positive number on every row")
        out["delta_over_d"] = out["delta_over_d"].astype(float)
        if "softness" not in out.columns:
            out["softness"] = "delta_over_d column of the table"
        return out
    if kind == "simulation":
        raise TableError(
            f"{name}: no g_over_f0 or delta_over_d column, so the softness of these "
            "simulations is unknown (fit the P_clog table with by=g_over_f0)"
        )
    if kind == "experiment":
        raise TableError(
            f"{name}: no delta_over_d column; add one (e.g. from 'clogkit softness hertz') "
            "or give the trials a delta_over_d column before 'clogkit pclog'"
        )
    raise ValueError(f"kind must be 'experiment' or 'simulation', got {kind!r}")
