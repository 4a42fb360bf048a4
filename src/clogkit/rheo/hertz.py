"""Young's modulus from Hertz fits of sphere-compression curves.

Two geometries, named for what is squeezed (E* = E / (1 − ν²) throughout):

``two-plates``
    A sphere of diameter D squeezed between two parallel rigid plates. There are two
    Hertz contacts, each indented by δ, and the plate travel is W = 2δ, so
    F = (4/3) E* (D/2)^½ (W/2)^{3/2} = (1/3) E* √D W^{3/2}. This is the paper's
    measurement.
``sphere-on-flat``
    One contact of radius R indented by δ: F = (4/3) E* √R δ^{3/2}. It covers a soft
    sphere of radius R pressed on a rigid flat, and a rigid spherical indenter of radius R
    pushed into a soft flat sample.

Fitting two-plate data with the one-contact law (R = D/2, δ = W) gives an E too small by
exactly 2^{-3/2}.

The fit is F(x) = b + E k (x − x₀)₊^{3/2} on the plate travel x, with the contact point
x₀, the baseline b and E fitted jointly (k is the geometry's prefactor). For a given x₀
the model is linear in E and b, so x₀ is found by minimising the profiled sum of squares
(a grid, then Brent), and a final joint least-squares step gives the standard errors.
Strain is travel past contact over the particle diameter (W/D for two plates, δ/2R for
sphere-on-flat); the fit range can be capped by maximum strain or force above baseline.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from clogkit.errors import FitError, InputError, ParameterError

GEOMETRIES = ("two-plates", "sphere-on-flat")

#: Fewest points past the contact point for a fit to be attempted.
MIN_CONTACT_POINTS = 5

#: Largest factor between the plate gap at first contact and the diameter given
#: (``two-plates`` with a gap column). Two plates first touch a sphere at a gap equal to
#: its diameter, up to the gap-zero calibration and the spread of a batch's sizes (a few
#: per cent); a factor of 1.5 or more is a radius given for the diameter (2) or a wrong
#: unit, and the fit would return a modulus off by that factor to the 1/2 .. 3/2 power.
CONTACT_GAP_FACTOR = 1.5


def effective_modulus(E: float, nu: float) -> float:
    """Plane-strain modulus E* = E / (1 − ν²) (Pa)."""
    return E / (1.0 - nu**2)


def _check_geometry(geometry: str, nu: float, diameter: float) -> None:
    if geometry not in GEOMETRIES:
        raise ParameterError(f"unknown geometry {geometry!r}; choose from {', '.join(GEOMETRIES)}")
    if not -1.0 < nu < 0.5 + 1e-12:
        raise ParameterError(f"Poisson ratio {nu} outside (-1, 0.5]")
    if not (np.isfinite(diameter) and diameter > 0):
        raise ParameterError(f"diameter must be a positive length, got {diameter}")


def hertz_prefactor(*, nu: float, geometry: str, diameter: float) -> float:
    """The k in F = E k x^{3/2} (units m^{1/2}, so that E in Pa and x in m give N).

    Parameters
    ----------
    nu : float
        Poisson ratio.
    geometry : {"two-plates", "sphere-on-flat"}
        See the module docstring.
    diameter : float
        Particle diameter D (m); for ``sphere-on-flat`` the contact radius is R = D/2.

    Returns
    -------
    float
        ``√D / (3 (1 − ν²))`` for two plates, ``(4/3) √(D/2) / (1 − ν²)`` for one contact.
    """
    _check_geometry(geometry, nu, diameter)
    if geometry == "two-plates":
        return math.sqrt(diameter) / (3.0 * (1.0 - nu**2))
    return 4.0 / 3.0 * math.sqrt(diameter / 2.0) / (1.0 - nu**2)


def hertz_force(
    travel,
    *,
    E: float,
    nu: float,
    geometry: str = "two-plates",
    diameter: float,
    contact_point: float = 0.0,
    baseline: float = 0.0,
) -> np.ndarray:
    """Hertz force (N) at plate travel ``travel`` (m).

    Parameters
    ----------
    travel : array_like
        Plate travel (m), increasing with compression.
    E : float
        Young's modulus (Pa).
    nu : float
        Poisson ratio.
    geometry : {"two-plates", "sphere-on-flat"}
        See the module docstring.
    diameter : float
        Particle diameter D (m); R = D/2 for ``sphere-on-flat``.
    contact_point : float
        Travel at first contact (m).
    baseline : float
        Force reading before contact (N).

    Returns
    -------
    numpy.ndarray
        ``baseline + E k (travel − contact_point)₊^{3/2}``.

    Examples
    --------
    >>> round(float(hertz_force(1e-3, E=140e3, nu=0.27, diameter=13.1e-3)), 4)
    0.1822
    """
    depth = np.clip(np.asarray(travel, dtype=float) - contact_point, 0.0, None)
    k = hertz_prefactor(nu=nu, geometry=geometry, diameter=diameter)
    return baseline + E * k * depth**1.5


@dataclass(frozen=True)
class HertzFit:
    """Result of a Hertz fit.

    Attributes
    ----------
    E, E_err : float
        Young's modulus and its standard error (Pa).
    contact_point, contact_point_err : float
        Travel at contact (m) and its standard error.
    baseline, baseline_err : float
        Force before contact (N) and its standard error.
    n_points : int
        Points in the fit range (before and after contact).
    n_contact : int
        Of those, points past the contact point.
    max_strain : float
        Largest strain in the fit range (travel past contact over D).
    max_force : float
        Largest fitted force above the baseline (N).
    rms_residual : float
        Root-mean-square residual (N).
    geometry, nu, diameter : str, float, float
        The model: geometry, Poisson ratio, particle diameter D (m; 2R for
        ``sphere-on-flat``).
    strain_cap, force_cap : float or None
        The caps on the fit range that were asked for.
    contact_gap : float or None
        Plate gap at contact (m), when the curve came from a gap column.
    source : str
        File (or label) the curve came from.
    travel, force, residuals : numpy.ndarray
        The fitted points (m, N) and data − model (N).
    """

    E: float
    E_err: float
    contact_point: float
    contact_point_err: float
    baseline: float
    baseline_err: float
    n_points: int
    n_contact: int
    max_strain: float
    max_force: float
    rms_residual: float
    geometry: str
    nu: float
    diameter: float
    strain_cap: float | None = None
    force_cap: float | None = None
    contact_gap: float | None = None
    source: str = ""
    travel: np.ndarray = field(default_factory=lambda: np.empty(0), repr=False, compare=False)
    force: np.ndarray = field(default_factory=lambda: np.empty(0), repr=False, compare=False)
    residuals: np.ndarray = field(default_factory=lambda: np.empty(0), repr=False, compare=False)

    def model(self, travel) -> np.ndarray:
        """The fitted force (N) at plate travel ``travel`` (m)."""
        return hertz_force(
            travel,
            E=self.E,
            nu=self.nu,
            geometry=self.geometry,
            diameter=self.diameter,
            contact_point=self.contact_point,
            baseline=self.baseline,
        )

    def to_dict(self) -> dict:
        """Scalar results as a plain dict (SI units; arrays left out)."""
        return {
            "file": self.source,
            "E": self.E,
            "E_err": self.E_err,
            "contact_point": self.contact_point,
            "contact_point_err": self.contact_point_err,
            "contact_gap": self.contact_gap,
            "baseline": self.baseline,
            "baseline_err": self.baseline_err,
            "n_points": self.n_points,
            "n_contact": self.n_contact,
            "max_strain": self.max_strain,
            "max_force": self.max_force,
            "rms_residual": self.rms_residual,
            "geometry": self.geometry,
            "nu": self.nu,
            "diameter": self.diameter,
            "strain_cap": self.strain_cap,
            "force_cap": self.force_cap,
        }

    def plot(self, ax=None, *, residual_ax=None):
        """Data, fit and residuals; see :func:`clogkit.rheo.plots.plot_hertz_fit`."""
        from clogkit.rheo.plots import plot_hertz_fit

        return plot_hertz_fit(self, ax=ax, residual_ax=residual_ax)


def resolve_diameter(diameter: float | None, radius: float | None) -> float:
    """The particle diameter from exactly one of ``diameter`` or ``radius`` (m)."""
    if (diameter is None) == (radius is None):
        raise ParameterError("give exactly one of diameter or radius")
    return float(diameter) if diameter is not None else 2.0 * float(radius)


def _prefix(source: str | None) -> str:
    return f"{source}: " if source else ""


def fit_hertz(
    travel,
    force,
    *,
    nu: float,
    geometry: str = "two-plates",
    diameter: float | None = None,
    radius: float | None = None,
    max_strain: float | None = None,
    max_force: float | None = None,
    source: str | None = None,
    max_iterations: int = 50,
    max_evaluations: int = 1000,
    reference_gap: float | None = None,
) -> HertzFit:
    """Fit E, the contact point and the baseline to a loading curve.

    Parameters
    ----------
    travel : array_like
        Plate travel (m), increasing with compression (any zero: the contact point is
        fitted). See :func:`compression_curve` to get it from a reader table.
    force : array_like
        Normal force (N), compression positive.
    nu : float
        Poisson ratio of the particle.
    geometry : {"two-plates", "sphere-on-flat"}
        See the module docstring.
    diameter, radius : float
        Exactly one: the particle diameter D or radius R (m).
    max_strain : float, optional
        Keep only points whose strain (travel past contact over D) is at most this.
    max_force : float, optional
        Keep only points whose force above the baseline is at most this (N).
    source : str, optional
        File name, used in error messages and stored in the result.
    max_iterations : int
        Rounds allowed for the capped fit range to settle (it depends on the contact
        point and baseline, which depend on it).
    max_evaluations : int
        Function evaluations allowed to the final joint least-squares step.
    reference_gap : float, optional
        Gap (m) at zero travel, to report the gap at contact.

    Returns
    -------
    HertzFit

    Raises
    ------
    InputError
        If travel and force differ in length or have no finite points.
    FitError
        If the curve never makes contact (no significant rise above the baseline, or
        fewer than :data:`MIN_CONTACT_POINTS` points past contact), or the fit does not
        converge (the range does not settle, or least squares stops early).

    Examples
    --------
    >>> from clogkit.rheo.synthetic import hertz_curve
    >>> from clogkit.rheo.hertz import compression_curve
    >>> table = hertz_curve(E=140e3, nu=0.27, diameter=13.1e-3, seed=1)
    >>> x, f, gap0 = compression_curve(table)
    >>> fit = fit_hertz(x, f, nu=0.27, diameter=13.1e-3)
    >>> abs(fit.E / 140e3 - 1) < 0.03
    True
    """
    from scipy.optimize import least_squares, minimize_scalar

    diameter = resolve_diameter(diameter, radius)
    k = hertz_prefactor(nu=nu, geometry=geometry, diameter=diameter)
    label = source or "curve"
    x = np.asarray(travel, dtype=float).ravel()
    f = np.asarray(force, dtype=float).ravel()
    if x.shape != f.shape:
        raise InputError(label, f"travel has {x.size} points but force has {f.size}")
    finite = np.isfinite(x) & np.isfinite(f)
    if not finite.any():
        raise InputError(label, "no point has both a finite travel and a finite force (all NaN)")
    x, f = x[finite], f[finite]
    if x.size < MIN_CONTACT_POINTS + 3:
        raise FitError(
            f"{_prefix(source)}only {x.size} points; a Hertz fit needs at least "
            f"{MIN_CONTACT_POINTS + 3}"
        )
    for name, cap in (("max_strain", max_strain), ("max_force", max_force)):
        if cap is not None and not cap > 0:
            raise ParameterError(f"{name} must be positive, got {cap}")

    span = float(np.ptp(x))
    if span <= 0:
        raise FitError(f"{_prefix(source)}the plate does not move (travel is constant)")
    order = np.sort(x)
    x0_lo = order[0] - span
    x0_hi = order[-MIN_CONTACT_POINTS]

    def linear(x0: float, mask: np.ndarray) -> tuple[float, float, float]:
        g = k * np.clip(x[mask] - x0, 0.0, None) ** 1.5
        # Columns scaled to unit size, so that the rank decision of lstsq does not depend
        # on the units of force and length (g is ~1e-13 for nm and nN in SI units).
        g_scale = float(g.max()) if g.size else 0.0
        if not g_scale > 0:
            b = float(f[mask].mean())
            resid = f[mask] - b
            return 0.0, b, float(resid @ resid)
        design = np.column_stack([g / g_scale, np.ones_like(g)])
        coef, *_ = np.linalg.lstsq(design, f[mask], rcond=None)
        resid = f[mask] - design @ coef
        return float(coef[0]) / g_scale, float(coef[1]), float(resid @ resid)

    def profile_min(mask: np.ndarray) -> float:
        grid = np.linspace(x0_lo, x0_hi, 241)
        sse = np.array([linear(x0, mask)[2] for x0 in grid])
        best = int(np.argmin(sse))
        lo, hi = grid[max(best - 1, 0)], grid[min(best + 1, grid.size - 1)]
        res = minimize_scalar(
            lambda x0: linear(x0, mask)[2],
            bounds=(lo, hi),
            method="bounded",
            options={"xatol": span * 1e-12},
        )
        return float(res.x) if res.fun <= sse[best] else float(grid[best])

    def capped(x0: float, b: float) -> np.ndarray:
        mask = np.ones_like(x, dtype=bool)
        if max_strain is not None:
            mask &= (x - x0) <= max_strain * diameter
        if max_force is not None:
            mask &= (f - b) <= max_force
        return mask

    mask = np.ones_like(x, dtype=bool)
    for _ in range(max_iterations):
        x0 = profile_min(mask)
        E, b, _sse = linear(x0, mask)
        new_mask = capped(x0, b)
        if np.array_equal(new_mask, mask):
            break
        mask = new_mask
        if (x[mask] > x0).sum() < MIN_CONTACT_POINTS:
            raise FitError(
                f"{_prefix(source)}fewer than {MIN_CONTACT_POINTS} points past "
                "contact within the strain/force cap; raise the cap"
            )
    else:
        raise FitError(
            f"{_prefix(source)}Hertz fit did not converge: the capped fit range "
            f"did not settle in {max_iterations} iterations"
        )

    xm, fm = x[mask], f[mask]
    n_contact = int((xm > x0).sum())
    rise = E * k * max(float(xm.max()) - x0, 0.0) ** 1.5
    noise = math.sqrt(_sse / max(xm.size - 3, 1))
    force_scale = max(float(np.ptp(fm)), float(np.abs(fm).max()), 1e-300)
    if n_contact < MIN_CONTACT_POINTS or not E > 0 or rise <= max(5.0 * noise, 1e-9 * force_scale):
        raise FitError(
            f"{_prefix(source)}the force never rises above the baseline: the "
            "curve never makes contact"
        )

    # Joint polish in scaled parameters, for the covariance of (E, x0, b).
    e_scale, f_scale = abs(E), force_scale

    def residual(p):
        depth = np.clip(xm - p[1] * span, 0.0, None)
        return (p[2] * f_scale + p[0] * e_scale * k * depth**1.5 - fm) / f_scale

    def jacobian(p):
        depth = np.clip(xm - p[1] * span, 0.0, None)
        return np.column_stack(
            [
                e_scale * k * depth**1.5 / f_scale,
                -1.5 * p[0] * e_scale * k * np.sqrt(depth) * span / f_scale,
                np.ones_like(xm),
            ]
        )

    start = np.array([E / e_scale, x0 / span, b / f_scale])
    result = least_squares(
        residual,
        start,
        jac=jacobian,
        method="lm",
        xtol=1e-15,
        ftol=1e-15,
        gtol=1e-15,
        max_nfev=max_evaluations,
    )
    if result.status <= 0 or not np.all(np.isfinite(result.x)):
        raise FitError(f"{_prefix(source)}Hertz fit did not converge ({result.message})")
    params = _gauss_newton_polish(residual, jacobian, result.x)
    E, x0, b = (params[0] * e_scale, params[1] * span, params[2] * f_scale)
    resid = fm - hertz_force(
        xm, E=E, nu=nu, geometry=geometry, diameter=diameter, contact_point=x0, baseline=b
    )
    dof = xm.size - 3
    jac = jacobian(params)
    try:
        cov = np.linalg.inv(jac.T @ jac) * (float(resid @ resid) / f_scale**2 / dof)
    except np.linalg.LinAlgError:
        raise FitError(
            f"{_prefix(source)}E, contact point and baseline are not "
            "determined by these data (singular fit)"
        ) from None
    errs = np.sqrt(np.clip(np.diag(cov), 0.0, None)) * np.array([e_scale, span, f_scale])
    contact_gap = None if reference_gap is None else float(reference_gap - x0)
    if geometry == "two-plates" and contact_gap is not None and contact_gap > 0:
        if not 1.0 / CONTACT_GAP_FACTOR < contact_gap / diameter < CONTACT_GAP_FACTOR:
            raise ParameterError(
                f"diameter {diameter * 1e3:.4g} mm disagrees with {label}: the plates touch "
                f"the particle at a gap of {contact_gap * 1e3:.4g} mm, and two plates first "
                "touch a sphere at a gap equal to its diameter (a radius given as the "
                "diameter, or a wrong unit?)"
            )
    depth_max = max(float(xm.max()) - x0, 0.0)
    return HertzFit(
        E=float(E),
        E_err=float(errs[0]),
        contact_point=float(x0),
        contact_point_err=float(errs[1]),
        baseline=float(b),
        baseline_err=float(errs[2]),
        n_points=int(xm.size),
        n_contact=int((xm > x0).sum()),
        max_strain=depth_max / diameter,
        max_force=float(E * k * depth_max**1.5),
        rms_residual=float(np.sqrt(np.mean(resid**2))),
        geometry=geometry,
        nu=float(nu),
        diameter=float(diameter),
        strain_cap=max_strain,
        force_cap=max_force,
        contact_gap=contact_gap,
        source=source or "",
        travel=xm,
        force=fm,
        residuals=resid,
    )


def _gauss_newton_polish(residual, jacobian, start: np.ndarray, steps: int = 20) -> np.ndarray:
    """Gauss–Newton steps from a converged Levenberg–Marquardt point.

    Levenberg–Marquardt stops on a relative change of the cost, which near a flat minimum
    is at the level of rounding, so where it stops depends (at 1e-9) on the units of the
    data. Steps solved from the Jacobian pin the minimum to rounding in the parameters
    instead; a step that raises the cost beyond rounding ends the polish.
    """
    p = np.array(start, dtype=float)
    r = residual(p)
    cost = float(r @ r)
    for _ in range(steps):
        step, *_ = np.linalg.lstsq(jacobian(p), -r, rcond=None)
        if not np.all(np.isfinite(step)):
            break
        trial = p + step
        r_trial = residual(trial)
        cost_trial = float(r_trial @ r_trial)
        if not cost_trial <= cost * (1.0 + 1e-12) + 1e-300:
            break
        p, r, cost = trial, r_trial, cost_trial
        if np.all(np.abs(step) <= 1e-15 * np.maximum(np.abs(p), 1.0)):
            break
    return p


def compression_curve(
    table: pd.DataFrame, *, loading_only: bool = True
) -> tuple[np.ndarray, np.ndarray, float | None]:
    """Plate travel and compressive force from a tidy rheometer table.

    Parameters
    ----------
    table : pandas.DataFrame
        A table from :func:`clogkit.io.rheometer.read_rheometer` with ``normal_force`` and
        ``gap`` or ``displacement`` (one step).
    loading_only : bool
        Keep only the loading branch: points up to the first maximum of travel.

    Returns
    -------
    travel : numpy.ndarray
        Plate travel (m): ``gap[0] − gap`` when a gap column holds numbers, otherwise
        ``displacement − displacement[0]`` with its sign chosen so that the largest
        excursion is positive (compression).
    force : numpy.ndarray
        Normal force (N), its sign chosen so that it rises with compression: the force at
        maximum travel is at least that at the start. (Instruments differ on the sign of
        a compressive force; this makes both conventions read the same.)
    reference_gap : float or None
        The gap at zero travel (m), or None without a gap column.

    Raises
    ------
    InputError
        Naming the table's source, if the columns are missing or hold no numbers.
    """
    source = table.attrs.get("source", "table")
    if "normal_force" not in table.columns:
        raise InputError(source, "no normal force column")
    force = table["normal_force"].to_numpy(dtype=float)
    reference_gap = None
    if "gap" in table.columns and np.isfinite(table["gap"].to_numpy(dtype=float)).any():
        gap = table["gap"].to_numpy(dtype=float)
        reference_gap = float(gap[np.isfinite(gap)][0])
        travel = reference_gap - gap
    elif (
        "displacement" in table.columns
        and np.isfinite(table["displacement"].to_numpy(dtype=float)).any()
    ):
        disp = table["displacement"].to_numpy(dtype=float)
        travel = disp - disp[np.isfinite(disp)][0]
        finite = np.isfinite(travel)
        if travel[finite][np.argmax(np.abs(travel[finite]))] < 0:
            travel = -travel
    else:
        raise InputError(source, "no gap or displacement column with numbers")
    finite = np.isfinite(travel) & np.isfinite(force)
    if not finite.any():
        raise InputError(source, "no point has both a finite travel and a finite force (all NaN)")
    travel, force = travel[finite], force[finite]
    if loading_only:
        end = int(np.argmax(travel)) + 1
        travel, force = travel[:end], force[:end]
    if force[np.argmax(travel)] < force[np.argmin(travel)]:
        force = -force
    return travel, force, reference_gap


def fit_hertz_table(
    table: pd.DataFrame, *, nu: float, loading_only: bool = True, **options
) -> HertzFit:
    """:func:`fit_hertz` on a reader table (see :func:`compression_curve`).

    ``options`` are passed on to :func:`fit_hertz` (geometry, diameter or radius, caps);
    ``source`` defaults to the table's file.
    """
    travel, force, reference_gap = compression_curve(table, loading_only=loading_only)
    options.setdefault("source", table.attrs.get("source"))
    return fit_hertz(travel, force, nu=nu, reference_gap=reference_gap, **options)


def hertz_plateau(
    travel,
    force,
    *,
    nu: float,
    strains=None,
    n_strains: int = 8,
    **options,
) -> pd.DataFrame:
    """E against the maximum strain of the fit range, as a plateau check.

    A Hertz material gives the same E whatever the cap; a drift says the fit range reaches
    past the Hertz regime (large strain) or the contact point is off (small strain).

    Parameters
    ----------
    travel, force : array_like
        As for :func:`fit_hertz`.
    nu : float
        Poisson ratio.
    strains : array_like, optional
        Strain caps. Default: ``n_strains`` caps evenly spaced from 20 % to 100 % of the
        strain reached by the uncapped fit.
    n_strains : int
        Number of default caps.
    **options
        Passed to :func:`fit_hertz` (geometry, diameter or radius, max_force, source).

    Returns
    -------
    pandas.DataFrame
        One row per cap: ``strain_cap, max_strain, E, E_err, contact_point, n_points,
        rms_residual``; E and the rest are NaN where that cap leaves too few points.
    """
    options.pop("max_strain", None)
    if strains is None:
        reached = fit_hertz(travel, force, nu=nu, **options).max_strain
        strains = reached * np.linspace(0.2, 1.0, n_strains)
    rows = []
    for cap in np.asarray(strains, dtype=float):
        try:
            fit = fit_hertz(travel, force, nu=nu, max_strain=float(cap), **options)
        except FitError:
            rows.append(
                {
                    "strain_cap": float(cap),
                    "max_strain": np.nan,
                    "E": np.nan,
                    "E_err": np.nan,
                    "contact_point": np.nan,
                    "n_points": 0,
                    "rms_residual": np.nan,
                }
            )
            continue
        rows.append(
            {
                "strain_cap": float(cap),
                "max_strain": fit.max_strain,
                "E": fit.E,
                "E_err": fit.E_err,
                "contact_point": fit.contact_point,
                "n_points": fit.n_points,
                "rms_residual": fit.rms_residual,
            }
        )
    return pd.DataFrame(
        rows,
        columns=[
            "strain_cap",
            "max_strain",
            "E",
            "E_err",
            "contact_point",
            "n_points",
            "rms_residual",
        ],
    )
