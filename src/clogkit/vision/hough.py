"""Peaks of a straight-line Hough transform, as :func:`skimage.transform.hough_line_peaks`.

scikit-image finds the peaks by labelling the accumulator's local maxima above the
threshold and building a :func:`skimage.measure.regionprops` object for each; on a
textured frame (many edges, no dominant line) that is tens of thousands of Python objects
and most of the hopper fit's time (4.5 s a call on a 0.7 MP photograph). This module
computes the same regions' centroids and maxima with array reductions and then runs the
same suppression loop, so it returns the same peaks in the same order (tested against
scikit-image in ``tests/test_hough.py``). The suppression loop follows scikit-image 0.26's
``skimage.feature.peak._prominent_peaks`` (BSD-3-Clause, © the scikit-image team).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage as ndi


def prominent_peaks(
    image: np.ndarray,
    min_xdistance: int = 1,
    min_ydistance: int = 1,
    threshold: float | None = None,
    num_peaks: float = np.inf,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Peaks of ``image`` with non-maximum suppression (``_prominent_peaks`` of skimage).

    Parameters
    ----------
    image : (M, N) ndarray
        The accumulator (rows: distances, columns: angles; the columns wrap around).
    min_xdistance, min_ydistance : int
        Half-sizes of the suppression window in columns and rows.
    threshold : float, optional
        Minimum peak value; default half the maximum.
    num_peaks : int, optional
        At most this many peaks, the largest.

    Returns
    -------
    intensity, xcoords, ycoords : ndarray
        Peak values and their column and row indices.
    """
    from skimage import measure

    img = image.copy()
    rows, cols = img.shape
    if threshold is None:
        threshold = 0.5 * np.max(img)
    img_max = ndi.maximum_filter1d(img, size=2 * min_ydistance + 1, axis=0, mode="constant")
    img_max = ndi.maximum_filter1d(img_max, size=2 * min_xdistance + 1, axis=1, mode="constant")
    img *= img == img_max
    label_img = measure.label(img > threshold)
    n = int(label_img.max())
    if n == 0:
        empty = np.array([])
        return empty, empty.astype(int), empty.astype(int)
    # the regions' centroids (mean row and column) and maxima of img_max, labels 1..n,
    # from the labelled pixels only (a few per region)
    where = np.flatnonzero(label_img)
    lab = label_img.ravel()[where]
    count = np.bincount(lab, minlength=n + 1)[1:]
    ii, jj = np.divmod(where, cols)
    cy = np.bincount(lab, ii.astype(float), minlength=n + 1)[1:] / count
    cx = np.bincount(lab, jj.astype(float), minlength=n + 1)[1:] / count
    by_label = np.argsort(lab, kind="stable")
    starts = np.concatenate([[0], np.cumsum(count)[:-1]])
    imax = np.maximum.reduceat(img_max.ravel()[where][by_label], starts)
    # largest first; among equal maxima the later label first (skimage: a stable
    # ascending sort, reversed)
    order = np.argsort(imax, kind="stable")[::-1]
    coords = np.column_stack([np.round(cy[order]), np.round(cx[order])]).astype(int)

    img_peaks, ycoords_peaks, xcoords_peaks = [], [], []
    ycoords_ext, xcoords_ext = np.mgrid[
        -min_ydistance : min_ydistance + 1, -min_xdistance : min_xdistance + 1
    ]
    for ycoords_idx, xcoords_idx in coords:
        accum = img_max[ycoords_idx, xcoords_idx]
        if accum > threshold:
            ycoords_nh = ycoords_idx + ycoords_ext
            xcoords_nh = xcoords_idx + xcoords_ext
            ycoords_in = np.logical_and(ycoords_nh > 0, ycoords_nh < rows)
            ycoords_nh = ycoords_nh[ycoords_in]
            xcoords_nh = xcoords_nh[ycoords_in]
            # the angle axis wraps around (a reflection of the distance axis)
            xcoords_low = xcoords_nh < 0
            ycoords_nh[xcoords_low] = rows - ycoords_nh[xcoords_low]
            xcoords_nh[xcoords_low] += cols
            xcoords_high = xcoords_nh >= cols
            ycoords_nh[xcoords_high] = rows - ycoords_nh[xcoords_high]
            xcoords_nh[xcoords_high] -= cols
            img_max[ycoords_nh, xcoords_nh] = 0
            img_peaks.append(accum)
            ycoords_peaks.append(ycoords_idx)
            xcoords_peaks.append(xcoords_idx)

    img_peaks = np.array(img_peaks)
    ycoords_peaks = np.array(ycoords_peaks)
    xcoords_peaks = np.array(xcoords_peaks)
    if num_peaks < len(img_peaks):
        idx_maxsort = np.argsort(img_peaks)[::-1][:num_peaks]
        img_peaks = img_peaks[idx_maxsort]
        ycoords_peaks = ycoords_peaks[idx_maxsort]
        xcoords_peaks = xcoords_peaks[idx_maxsort]
    return img_peaks, xcoords_peaks, ycoords_peaks


def hough_line_peaks(
    hspace: np.ndarray,
    angles: np.ndarray,
    dists: np.ndarray,
    min_distance: int = 9,
    min_angle: int = 10,
    threshold: float | None = None,
    num_peaks: float = np.inf,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Peaks of a :func:`skimage.transform.hough_line` accumulator (same arguments and
    results as :func:`skimage.transform.hough_line_peaks`).

    Returns
    -------
    accum, angles, dists : ndarray
        Peak votes, normal angles (rad) and distances (px) of the lines.

    Examples
    --------
    >>> from skimage.draw import line
    >>> from skimage.transform import hough_line
    >>> img = np.zeros((15, 15), dtype=bool)
    >>> rr, cc = line(0, 0, 14, 14)
    >>> img[rr, cc] = 1
    >>> rr, cc = line(0, 14, 14, 0)
    >>> img[cc, rr] = 1
    >>> accum, angles, dists = hough_line_peaks(*hough_line(img))
    >>> len(angles)
    2
    """
    min_angle = min(min_angle, hspace.shape[1])
    h, a, d = prominent_peaks(
        hspace,
        min_xdistance=min_angle,
        min_ydistance=min_distance,
        threshold=threshold,
        num_peaks=num_peaks,
    )
    if a.size > 0:
        return h, angles[a], dists[d]
    return h, np.array([]), np.array([])
