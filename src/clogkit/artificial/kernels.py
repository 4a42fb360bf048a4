"""Numba kernels of the synthetic test data (painting frames from known disks).

The test world draws its own pixels: nothing here, nor anywhere in
:mod:`clogkit.artificial`, comes from :mod:`clogkit.vision`, so the truth it makes does
not share code with the analysis it checks. Pixel ``(row i, column j)`` has its centre at
image coordinates ``x = j, y = i`` (trackpy's convention).
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True)
def nearest_disk_map(height, width, xs, ys, rs, reach):
    """For every pixel, the disk whose boundary is nearest in units of its radius.

    A pixel belongs to the disk with the smallest ``rho = distance / r`` among the disks
    within ``r + reach`` pixels of it; overlapping (compressed) disks therefore split their
    overlap along a curved line, as touching droplets do.

    Returns
    -------
    owner : int32 (H, W)
        Index of the owning disk, -1 where no disk is within reach.
    dist : float32 (H, W)
        Distance of the pixel centre from the owner's centre, px (inf where no owner).
    """
    owner = np.full((height, width), -1, dtype=np.int32)
    rho_map = np.full((height, width), np.inf, dtype=np.float32)
    dist = np.full((height, width), np.inf, dtype=np.float32)
    for k in range(xs.shape[0]):
        r = rs[k]
        ext = r + reach
        i0 = max(int(math.floor(ys[k] - ext)), 0)
        i1 = min(int(math.ceil(ys[k] + ext)), height - 1)
        j0 = max(int(math.floor(xs[k] - ext)), 0)
        j1 = min(int(math.ceil(xs[k] + ext)), width - 1)
        for i in range(i0, i1 + 1):
            dy = i - ys[k]
            for j in range(j0, j1 + 1):
                dx = j - xs[k]
                dd = math.sqrt(dx * dx + dy * dy)
                if dd > ext:
                    continue
                rho = dd / r
                if rho < rho_map[i, j]:
                    rho_map[i, j] = rho
                    owner[i, j] = k
                    dist[i, j] = dd
    return owner, dist
