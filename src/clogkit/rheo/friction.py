"""Friction coefficient from a torque / normal-force record of two sliding particles.

Two particles sit at distance R from the rheometer axis and the top plate turns against
them with normal force N. The paper defines μ = τ / (2 N R), and that is what is computed
here, point by point. Note what N means in that formula: with one sliding contact per
particle, each carrying a force N₁, the torque is τ = 2 μ N₁ R, so the formula reads N as
the force *on each particle*. If the instrument's total normal force (N = 2 N₁) is used,
as here, μ = τ / (2 N R) is half of τ / (N R) = μ per contact; that is the paper's
convention, kept so results compare with its μ = 0.006 ± 0.004; multiply by 2 for the
per-contact coefficient with a total force.

The steady-sliding part is found from the end of the record: the torque, smoothed by a
running median, must stay within a band around the median of the record's second half
(``band`` robust standard deviations, or ``rel_tol`` of the level, whichever is wider).
Everything up to the last excursion outside the band is excluded, which removes the
static peak and the start-up transient; so are points where the normal force has dropped
below ``min_normal_fraction`` of its median (no contact).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from clogkit.errors import FitError, InputError, ParameterError

#: Fewest steady points for a friction estimate.
MIN_STEADY_POINTS = 10


@dataclass(frozen=True)
class FrictionFit:
    """Friction coefficient over the steady-sliding part of a record.

    Attributes
    ----------
    mu : float
        Mean of τ / (2 N R) over the steady part.
    mu_sd : float
        Its sample standard deviation over the steady points (the spread).
    mu_sem : float
        Standard error of the mean (sd / √n; points are not independent if the noise is
        correlated, so read it as a lower bound).
    static_mu : float
        Largest smoothed τ / (2 N R) before the steady part (the static peak); NaN if the
        record starts steady.
    n_points : int
        Steady points used.
    t_start, t_end : float
        Time span of the steady part (s).
    radius : float
        Distance of the particles from the axis (m).
    normal_force : float
        Mean normal force over the steady part (N).
    source : str
        File the record came from.
    time, mu_series, steady : numpy.ndarray
        All times (s), τ / (2 N R) at each, and the steady mask.
    """

    mu: float
    mu_sd: float
    mu_sem: float
    static_mu: float
    n_points: int
    t_start: float
    t_end: float
    radius: float
    normal_force: float
    source: str = ""
    time: np.ndarray = field(default_factory=lambda: np.empty(0), repr=False, compare=False)
    mu_series: np.ndarray = field(default_factory=lambda: np.empty(0), repr=False, compare=False)
    steady: np.ndarray = field(
        default_factory=lambda: np.empty(0, bool), repr=False, compare=False
    )

    def to_dict(self) -> dict:
        """Scalar results as a plain dict (SI units; arrays left out)."""
        return {
            "file": self.source,
            "mu": self.mu,
            "mu_sd": self.mu_sd,
            "mu_sem": self.mu_sem,
            "static_mu": self.static_mu,
            "n_points": self.n_points,
            "t_start": self.t_start,
            "t_end": self.t_end,
            "radius": self.radius,
            "normal_force": self.normal_force,
        }

    def plot(self, ax=None):
        """μ(t) with the steady part marked; see :func:`clogkit.rheo.plots`."""
        from clogkit.rheo.plots import plot_friction_fit

        return plot_friction_fit(self, ax=ax)


def _running_median(values: np.ndarray, window: int) -> np.ndarray:
    from scipy.ndimage import median_filter

    return median_filter(values, size=window, mode="reflect")


def fit_friction(
    time,
    torque,
    normal_force,
    *,
    radius: float,
    band: float = 4.0,
    rel_tol: float = 0.01,
    window: int | None = None,
    min_normal_fraction: float = 0.1,
    steady_start: float | None = None,
    source: str | None = None,
) -> FrictionFit:
    """μ = τ / (2 N R) on the steady-sliding part of a record.

    Parameters
    ----------
    time : array_like
        Time (s); any increasing sequence (sample index works too).
    torque : array_like
        Torque (N·m). Its sign follows the direction of rotation; it is flipped if its
        median is negative.
    normal_force : array_like
        Normal force (N), flipped if its median is negative (compression reported
        negative).
    radius : float
        Distance R of each particle from the axis (m).
    band : float
        Width of the steady band in robust standard deviations of the smoothed torque.
    rel_tol : float
        Smallest band half-width, as a fraction of the steady torque (so that noise-free
        data still have a band).
    window : int, optional
        Running-median window (points); default max(5, n/50), odd.
    min_normal_fraction : float
        Points with N below this fraction of its median are not in contact and excluded.
    steady_start : float, optional
        Start of the steady part (s), overriding the detection.
    source : str, optional
        File name for messages and the result.

    Returns
    -------
    FrictionFit

    Raises
    ------
    InputError
        Arrays of unequal length or without finite points.
    FitError
        No steady part with at least :data:`MIN_STEADY_POINTS` points, or no normal force.

    Examples
    --------
    >>> from clogkit.rheo.synthetic import friction_record
    >>> rec = friction_record(mu=0.006, radius=0.02, seed=0)
    >>> fit = fit_friction(rec["time"], rec["torque"], rec["normal_force"], radius=0.02)
    >>> round(fit.mu, 4)
    0.006
    """
    prefix = f"{source}: " if source else ""
    label = source or "record"
    if not radius > 0:
        raise ParameterError(f"radius must be a positive length, got {radius}")
    t = np.asarray(time, dtype=float).ravel()
    tau = np.asarray(torque, dtype=float).ravel()
    force = np.asarray(normal_force, dtype=float).ravel()
    if not t.size == tau.size == force.size:
        raise InputError(
            label,
            f"time, torque and normal force differ in length ({t.size}, {tau.size}, {force.size})",
        )
    finite = np.isfinite(t) & np.isfinite(tau) & np.isfinite(force)
    if not finite.any():
        raise InputError(label, "no point has finite time, torque and normal force (all NaN)")
    t, tau, force = t[finite], tau[finite], force[finite]
    if np.median(force) < 0:
        force = -force
    if np.median(tau) < 0:
        tau = -tau
    median_force = float(np.median(force))
    if not median_force > 0:
        raise FitError(f"{prefix}no normal force: the particles are not loaded")
    loaded = force > min_normal_fraction * median_force
    mu_series = np.full(t.size, np.nan)
    mu_series[loaded] = tau[loaded] / (2.0 * force[loaded] * radius)

    if steady_start is not None:
        steady = loaded & (t >= steady_start)
    else:
        n = t.size
        width = window or max(5, n // 50)
        width += 1 - width % 2
        smooth = _running_median(tau, width)
        tail = smooth[n // 2 :]
        level = float(np.median(tail))
        spread = 1.4826 * float(np.median(np.abs(tail - level)))
        half_width = max(band * spread, rel_tol * abs(level))
        outside = np.flatnonzero((np.abs(smooth - level) > half_width) | ~loaded)
        start = int(outside[-1]) + 1 if outside.size else 0
        steady = np.zeros(n, dtype=bool)
        steady[start:] = True
        steady &= loaded
    n_steady = int(steady.sum())
    if n_steady < MIN_STEADY_POINTS:
        raise FitError(
            f"{prefix}no steady sliding part: only {n_steady} steady points "
            f"(need {MIN_STEADY_POINTS}); the record may end before sliding "
            "settles"
        )
    values = mu_series[steady]
    first = int(np.flatnonzero(steady)[0])
    before = mu_series[:first]
    if before.size and np.isfinite(before).any():
        # A 3-point median removes single-sample spikes but keeps a sharp static peak.
        smooth_mu = _running_median(np.nan_to_num(before, nan=0.0), min(3, before.size))
        static_mu = float(np.max(smooth_mu))
    else:
        static_mu = math.nan
    sd = float(np.std(values, ddof=1))
    return FrictionFit(
        mu=float(np.mean(values)),
        mu_sd=sd,
        mu_sem=sd / math.sqrt(n_steady),
        static_mu=static_mu,
        n_points=n_steady,
        t_start=float(t[steady][0]),
        t_end=float(t[steady][-1]),
        radius=float(radius),
        normal_force=float(np.mean(force[steady])),
        source=source or "",
        time=t,
        mu_series=mu_series,
        steady=steady,
    )


def fit_friction_table(table: pd.DataFrame, *, radius: float, **options) -> FrictionFit:
    """:func:`fit_friction` on a reader table with ``torque`` and ``normal_force``.

    Uses the ``time`` column if present, else the sample index.
    """
    source = options.pop("source", None) or table.attrs.get("source")
    for column in ("torque", "normal_force"):
        if column not in table.columns:
            raise InputError(source or "table", f"no {column} column")
    time = table["time"].to_numpy(float) if "time" in table else np.arange(len(table), dtype=float)
    return fit_friction(
        time,
        table["torque"].to_numpy(float),
        table["normal_force"].to_numpy(float),
        radius=radius,
        source=source,
        **options,
    )
