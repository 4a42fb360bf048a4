"""A clogging measure free of the number of particles: the per-particle clog rate.

In a hopper that clogs at random, each particle that leaves is followed by a clog with a
probability p that depends on w/d (Thomas & Durian, PRL 114, 178001 (2015); Zuriguel
et al.), so the number s of particles that pass before the clog is geometric,
P(s = m) = p (1 − p)^m, with mean ⟨s⟩ = (1 − p)/p (the discrete form of the exponential
avalanche-size law), and a trial of N particles clogs with

    P_clog(N) = 1 − (1 − p)^N  ≈  1 − exp(−N/⟨s⟩).

**Data.** A clogged trial gives s = n_initial − n_remaining (the particles that left); a
drained trial is censored at s ≥ n_initial. With k clogged trials and total exposure
T = Σ s (censored trials counting n_initial), the log-likelihood is

    ℓ(p) = k log p + T log(1 − p),   maximised at p̂ = k / (k + T).

**Interval.** The likelihood-ratio interval {p : 2 (ℓ(p̂) − ℓ(p)) ≤ χ²₁(level)}. Why not
the "exact" χ² interval 2T/⟨s⟩ ~ χ²(2k): that is exact for type-II censoring (observation
stopped after the k-th event), while hopper trials are type-I censored (each trial stops
at its own n_initial, and k is random); the Poisson (Garwood) variant is conservative.
Measured over 300 seeded synthetic data sets in each of three regimes (⟨s⟩ = 100, 800,
5000; N = 200 to 800; 20 to 50 trials; tests/test_survival.py): likelihood ratio
94.7–95.7 %, χ²(2k) 93.7–96.0 %, Garwood 96.3–97.3 %. The likelihood-ratio interval is
also invariant under p ↔ ⟨s⟩ ↔ P_clog(N) (all monotone), stays inside [0, 1], and is
defined when no trial clogged (p̂ = 0, upper limit 1 − exp(−χ²₁/(2T))) or every trial
clogged at once (T = 0). Predictions at another N map the limits of p.

**The model is an assumption.** A hopper that drains a finite pile changes its driving as
it empties, so p need not be constant along a trial; compare predictions with trials at
another N before relying on them (``results/n_dependence``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd
from scipy.optimize import brentq
from scipy.stats import chi2

from clogkit.analysis.pclog import _finished_trials, _groups, series_conditions
from clogkit.errors import ParameterError, TableError

#: Columns a per-trial table needs for the per-particle measure (with w/d and outcome).
NEEDED = ("n_initial", "n_remaining")


def loglik(p, k: float, exposure: float):
    """ℓ(p) = k log p + T log(1 − p) (0·log 0 taken as 0)."""
    p = np.asarray(p, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.where(k > 0, k * np.log(p), 0.0)
        b = np.where(exposure > 0, exposure * np.log1p(-p), 0.0)
    return a + b


def clog_rate(k: int, exposure: float, *, level: float = 0.95) -> tuple[float, float, float]:
    """Per-particle clog probability p̂ and its likelihood-ratio interval.

    Parameters
    ----------
    k : int
        Clogged trials.
    exposure : float
        T: particles that left, summed over all trials (a drained trial counts its
        n_initial, a clogged one n_initial − n_remaining).
    level : float
        Confidence level.

    Returns
    -------
    p, p_lo, p_hi : float

    Examples
    --------
    >>> p, lo, hi = clog_rate(10, 9990)
    >>> round(p, 6), lo < p < hi
    (0.001, True)
    """
    if not 0.0 < level < 1.0:
        raise ParameterError(f"confidence level must be in (0, 1), got {level!r}")
    if k < 0 or exposure < 0:
        raise ParameterError("clogged trials and exposure must be >= 0")
    if k == 0 and exposure == 0:
        raise TableError("no particle left and no trial clogged: nothing to estimate")
    drop = 0.5 * chi2.ppf(level, 1)
    p_hat = k / (k + exposure)
    top = float(loglik(p_hat, k, exposure))

    def excess(logit):
        p = 1.0 / (1.0 + np.exp(-logit))
        return float(loglik(p, k, exposure)) - (top - drop)

    if k == 0:
        return 0.0, 0.0, float(-np.expm1(-drop / exposure))
    if exposure == 0:
        return 1.0, float(np.exp(-drop / k)), 1.0
    centre = np.log(p_hat) - np.log1p(-p_hat)
    limits = []
    for direction in (-1.0, 1.0):
        step = 1.0
        while excess(centre + direction * step) > 0:
            step *= 2.0
        root = brentq(excess, *sorted((centre, centre + direction * step)), xtol=1e-12)
        limits.append(1.0 / (1.0 + np.exp(-root)))
    return float(p_hat), float(limits[0]), float(limits[1])


def pclog_at(p, n_particles):
    """P_clog of a trial of ``n_particles`` under the model: 1 − (1 − p)^N."""
    p = np.asarray(p, dtype=float)
    return -np.expm1(n_particles * np.log1p(-np.minimum(p, 1.0 - 1e-300)))


def passed(trials: pd.DataFrame) -> np.ndarray:
    """s per finished trial: n_initial − n_remaining (clogged) or n_initial (drained)."""
    clogged = (trials["outcome"].astype(str) == "clogged").to_numpy()
    n0 = trials["n_initial"].to_numpy(dtype=float)
    left = trials["n_remaining"].to_numpy(dtype=float)
    return np.where(clogged, n0 - left, n0)


def per_particle_table(
    trials: pd.DataFrame,
    *,
    by: Sequence[str] = (),
    at_n: Sequence[int] = (),
    level: float = 0.95,
    name: str = "trials table",
) -> pd.DataFrame:
    """The per-particle clog rate per series and w/d, with predictions at other N.

    Parameters
    ----------
    trials : pandas.DataFrame
        One row per trial with ``w_over_d``, the outcome (``outcome`` or ``clogged``),
        ``n_initial`` and ``n_remaining`` and the ``by`` columns.
    by : sequence of str
        Series columns.
    at_n : sequence of int
        Numbers of particles at which to predict P_clog.
    level : float
        Confidence level.

    Returns
    -------
    pandas.DataFrame
        Series columns, ``w_over_d, n_trials, n_clogged, n_initial`` (the median),
        ``exposure`` (T), ``p_particle, p_particle_lo, p_particle_hi``, ``mean_s,
        mean_s_lo, mean_s_hi`` (⟨s⟩ = (1 − p)/p, inf when nothing clogged), ``ci_level``
        and, per N in ``at_n``, ``p_clog_n{N}, p_clog_n{N}_lo, p_clog_n{N}_hi``.
    """
    at_n = [int(v) for v in at_n]
    if any(v < 1 for v in at_n):
        raise ParameterError(f"at_n must be a positive number of particles, got {at_n}")
    done = _finished_trials(trials, name, columns=[*by, *NEEDED])
    if done.empty:
        raise TableError(f"{name}: no finished trials (outcome drained or clogged)")
    missing = done[list(NEEDED)].isna().any(axis=1)
    if missing.any():
        raise TableError(f"{name}: finished trials without n_initial or n_remaining")
    columns = series_conditions(done, by, name=name)
    carried = columns[len(list(dict.fromkeys(by))) :]
    done = done.assign(_s=passed(done), _w=done["w_over_d"].map(lambda v: float(f"{v:.10g}")))
    rows = []
    for key, sub in _groups(done, list(dict.fromkeys(by))):
        known = {c: sub[c].dropna().iloc[0] for c in carried if sub[c].notna().any()}
        condition = {**key, **known}
        for w, point in sub.groupby("_w", sort=True):
            k = int(point["_clogged"].sum())
            exposure = float(point["_s"].sum())
            p, lo, hi = clog_rate(k, exposure, level=level)
            with np.errstate(divide="ignore"):
                mean = (1.0 - np.array([p, hi, lo])) / np.array([p, hi, lo])
            row = {
                **condition,
                "w_over_d": float(w),
                "n_trials": len(point),
                "n_clogged": k,
                "n_initial": float(point["n_initial"].median()),
                "exposure": exposure,
                "p_particle": p,
                "p_particle_lo": lo,
                "p_particle_hi": hi,
                "mean_s": float(mean[0]),
                "mean_s_lo": float(mean[1]),
                "mean_s_hi": float(mean[2]),
                "ci_level": float(level),
            }
            for n in at_n:
                row[f"p_clog_n{n}"] = float(pclog_at(p, n))
                row[f"p_clog_n{n}_lo"] = float(pclog_at(lo, n))
                row[f"p_clog_n{n}_hi"] = float(pclog_at(hi, n))
            rows.append(row)
    return pd.DataFrame(rows)


__all__ = ["clog_rate", "loglik", "passed", "pclog_at", "per_particle_table"]
