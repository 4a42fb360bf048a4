"""The one scorer of detections against known truth.

Every comparison of a detector's output with the truth of a test world goes through
:func:`score_detections`: ``clogkit validate``, the tests and the benchmarks. It lives in
:mod:`clogkit.artificial`, beside the worlds that make the truth, and imports nothing of
:mod:`clogkit.vision`, the analysis it judges.

Detections and truth are paired one to one by SciPy's ``linear_sum_assignment`` (the
largest number of pairs within ``reach`` truth diameters, and among those the smallest
total centre distance), so a duplicate detection of one particle is a false positive and
one detection cannot serve two particles.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from clogkit.errors import ParameterError

#: Cost of a pair farther apart than the reach: larger than any sum of real distances.
_FORBIDDEN = 1e12


def fully_in_view(truth: pd.DataFrame, shape: tuple[int, int]) -> np.ndarray:
    """Mask of truth circles that lie entirely inside an image of ``shape`` (H, W).

    Pixel centres are at integers, so the image spans -0.5 .. W - 0.5 (px).
    """
    h, w = shape[:2]
    x, y, r = (truth[c].to_numpy(float) for c in ("x", "y", "r"))
    return (x - r >= -0.5) & (y - r >= -0.5) & (x + r <= w - 0.5) & (y + r <= h - 0.5)


def _counted(truth: pd.DataFrame, shape) -> np.ndarray:
    if shape is not None:
        return fully_in_view(truth, shape)
    if "in_view" in truth.columns:
        return truth["in_view"].to_numpy(bool)
    raise ParameterError("truth has no in_view column: give shape=(H, W) of the image")


def score_detections(
    found: pd.DataFrame,
    truth: pd.DataFrame,
    reach: float = 0.25,
    shape: tuple[int, int] | None = None,
) -> dict:
    """Recall, precision, centre and size errors of ``found`` against ``truth``.

    Parameters
    ----------
    found : DataFrame
        Detections: ``x, y`` (px, image coordinates), optionally ``r`` (px; without it
        the size errors are NaN) and ``edge`` (bool: flagged as cut by the image border,
        never counted against precision).
    truth : DataFrame
        True particles: ``x, y, r`` (px), and ``in_view`` (bool) unless ``shape`` is given.
    reach : float
        Largest centre distance of a pair, in units of that truth particle's diameter
        ``2 r`` (0.25 for the detector's targets; ``clogkit validate`` uses 0.5).
    shape : (H, W), optional
        Image shape. Given, the truth particles that count are those *fully in view*
        (:func:`fully_in_view`); otherwise those flagged ``in_view`` in ``truth``.

    Returns
    -------
    dict
        ``n_truth``
            truth particles that count.
        ``n_found``
            scored detections: not flagged ``edge`` and not paired with a truth particle
            that does not count (that one was seen, just not scored).
        ``n_matched``
            counted truth particles paired with a detection.
        ``recall``
            ``n_matched / n_truth`` (NaN when ``n_truth`` is 0).
        ``precision``
            paired scored detections / ``n_found`` (NaN when ``n_found`` is 0).
        ``centre_error``
            median over pairs of centre distance / true diameter.
        ``d_error``
            mean detected r / mean true r over the pairs, minus 1.
        ``r_mad``
            median over pairs of ``|r_found / r_true - 1|``.
        ``false``, ``missed``
            DataFrames: the unpaired scored detections and the unpaired counted truth.
        ``pairs``
            DataFrame ``truth, found``: the index labels of each counted truth particle
            and its detection (to follow identities, e.g. of tracks, through the pairs).

        The three errors are NaN when nothing was paired.
    """
    from scipy.optimize import linear_sum_assignment
    from scipy.spatial.distance import cdist

    if not np.isfinite(reach) or reach <= 0:
        raise ParameterError(f"reach must be a positive number of diameters, got {reach!r}")
    t = truth[["x", "y", "r"]].to_numpy(float)
    f = found[["x", "y"]].to_numpy(float) if len(found) else np.zeros((0, 2))
    fr = found["r"].to_numpy(float) if "r" in found.columns else np.full(len(f), np.nan)
    counted = _counted(truth, shape)
    edge = found["edge"].to_numpy(bool) if "edge" in found.columns else np.zeros(len(f), bool)
    ti = np.full(len(t), -1)  # detection paired with each truth particle
    fi = np.full(len(f), -1)  # truth particle paired with each detection
    if len(t) and len(f):
        dist = cdist(t[:, :2], f)
        cost = np.where(dist <= reach * 2.0 * t[:, 2:3], dist, _FORBIDDEN)
        rows, cols = linear_sum_assignment(cost)
        ok = cost[rows, cols] < _FORBIDDEN
        ti[rows[ok]] = cols[ok]
        fi[cols[ok]] = rows[ok]
    matched_t = (ti >= 0) & counted
    # a detection paired with a particle that is not counted (cut by the edge) is not
    # scored; with no truth at all, no detection is paired
    paired_uncounted = np.zeros(len(f), bool)
    paired = fi >= 0
    paired_uncounted[paired] = ~counted[fi[paired]]
    scored_f = ~edge & ~paired_uncounted
    n_truth = int(counted.sum())
    n_found = int(scored_f.sum())
    n_matched = int(matched_t.sum())
    out = {
        "n_truth": n_truth,
        "n_found": n_found,
        "n_matched": n_matched,
        "recall": n_matched / n_truth if n_truth else float("nan"),
        "precision": float(((fi >= 0) & scored_f).sum() / n_found) if n_found else float("nan"),
        "centre_error": float("nan"),
        "d_error": float("nan"),
        "r_mad": float("nan"),
    }
    if n_matched:
        tt = t[matched_t]
        ff = f[ti[matched_t]]
        rr = fr[ti[matched_t]]
        out["centre_error"] = float(np.median(np.hypot(*(ff - tt[:, :2]).T) / (2.0 * tt[:, 2])))
        out["d_error"] = float(rr.mean() / tt[:, 2].mean() - 1.0)
        out["r_mad"] = float(np.median(np.abs(rr / tt[:, 2] - 1.0)))
    out["false"] = found[scored_f & (fi < 0)] if len(found) else found
    out["missed"] = truth[counted & (ti < 0)]
    out["pairs"] = pd.DataFrame(
        {
            "truth": truth.index[matched_t],
            "found": found.index[ti[matched_t]] if n_matched else found.index[:0],
        }
    )
    return out


def summary_line(name: str, scores: dict) -> str:
    """One printable line of the numbers of :func:`score_detections`."""
    return (
        f"{name}: truth {scores['n_truth']} found {scores['n_found']} "
        f"recall {scores['recall']:.3f} precision {scores['precision']:.3f} "
        f"centre {scores['centre_error']:.3f} d  d_err {100 * scores['d_error']:+.1f} % "
        f"r_mad {100 * scores['r_mad']:.1f} %"
    )
