"""One way to score detections against truth (tests, benchmarks, ``clogkit validate``).

Detections and truth are matched one to one (minimum total centre distance, SciPy's
``linear_sum_assignment``) within ``gate`` truth diameters. Only truth particles *fully
in view* (the whole circle inside the image, or inside ``region``) count toward recall;
a detection counts against precision only if it is not flagged ``edge`` and is not
matched to a truth particle cut by the border (that one was seen correctly, just not
scored).
"""

from __future__ import annotations

import numpy as np
import pandas as pd


def fully_in_view(truth: pd.DataFrame, shape: tuple[int, int]) -> np.ndarray:
    """Mask of truth circles that lie entirely inside an image of ``shape`` (H, W).

    Pixel centres are at integers, so the image spans -0.5 .. W - 0.5.
    """
    h, w = shape[:2]
    x, y, r = (truth[c].to_numpy(float) for c in ("x", "y", "r"))
    return (x - r >= -0.5) & (y - r >= -0.5) & (x + r <= w - 0.5) & (y + r <= h - 0.5)


def match_detections(
    found: pd.DataFrame,
    truth: pd.DataFrame,
    shape: tuple[int, int],
    *,
    gate: float = 0.25,
) -> dict:
    """Recall, precision, centre and size errors of ``found`` against ``truth``.

    Parameters
    ----------
    found : DataFrame
        Detections: ``x, y, r`` px, optionally ``edge`` (bool).
    truth : DataFrame
        ``x, y, r`` px.
    shape : (H, W)
        Image shape (decides which truth particles are fully in view).
    gate : float
        Largest centre distance of a match, in truth diameters.

    Returns
    -------
    dict
        ``n_truth`` (fully in view), ``n_found`` (scored detections), ``recall``,
        ``precision``, ``centre_error`` (median matched centre distance / true d),
        ``d_error`` (mean matched detected d / mean matched true d - 1), ``r_mad``
        (median |r_found / r_true - 1|), ``false`` (unmatched scored detections) and
        ``missed`` (unmatched in-view truth), the last two as DataFrames.
    """
    from scipy.optimize import linear_sum_assignment
    from scipy.spatial.distance import cdist

    t = truth[["x", "y", "r"]].to_numpy(float)
    f = found[["x", "y", "r"]].to_numpy(float) if len(found) else np.zeros((0, 3))
    inview = fully_in_view(truth, shape)
    edge = found["edge"].to_numpy(bool) if "edge" in found.columns else np.zeros(len(f), bool)
    ti = np.full(len(t), -1)
    fi = np.full(len(f), -1)
    if len(t) and len(f):
        dist = cdist(t[:, :2], f[:, :2])
        limit = gate * 2.0 * t[:, 2:3]
        cost = np.where(dist <= limit, dist, 1e9)
        rows, cols = linear_sum_assignment(cost)
        ok = cost[rows, cols] < 1e9
        ti[rows[ok]] = cols[ok]
        fi[cols[ok]] = rows[ok]
    matched_t = (ti >= 0) & inview
    scored_f = ~edge & ~((fi >= 0) & ~inview[np.maximum(fi, 0)])
    n_truth = int(inview.sum())
    n_found = int(scored_f.sum())
    out = {
        "n_truth": n_truth,
        "n_found": n_found,
        "recall": float(matched_t.sum() / n_truth) if n_truth else float("nan"),
        "precision": float(((fi >= 0) & scored_f).sum() / n_found) if n_found else float("nan"),
        "centre_error": float("nan"),
        "d_error": float("nan"),
        "r_mad": float("nan"),
    }
    if matched_t.any():
        tt = t[matched_t]
        ff = f[ti[matched_t]]
        out["centre_error"] = float(
            np.median(np.hypot(*(ff[:, :2] - tt[:, :2]).T) / (2.0 * tt[:, 2]))
        )
        out["d_error"] = float(ff[:, 2].mean() / tt[:, 2].mean() - 1.0)
        out["r_mad"] = float(np.median(np.abs(ff[:, 2] / tt[:, 2] - 1.0)))
    out["false"] = found[scored_f & (fi < 0)] if len(found) else found
    out["missed"] = truth[inview & (ti < 0)]
    return out


def summary_line(name: str, scores: dict) -> str:
    """One printable line of the numbers of :func:`match_detections`."""
    return (
        f"{name}: truth {scores['n_truth']} found {scores['n_found']} "
        f"recall {scores['recall']:.3f} precision {scores['precision']:.3f} "
        f"centre {scores['centre_error']:.3f} d  d_err {100 * scores['d_error']:+.1f} % "
        f"r_mad {100 * scores['r_mad']:.1f} %"
    )
