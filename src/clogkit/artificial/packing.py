"""Dense piles of polydisperse disks in a hopper, and the overlap projection that moves them.

The kinematic model of the synthetic frames and videos (not the simulator's bubble
model): disks on a jittered hexagonal lattice settled under gravity by Jacobi sweeps that
project pair overlaps and wall overlaps out. Lengths in the hopper's frame (px for the
synthetic data).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from clogkit.errors import ParameterError
from clogkit.hopper import Hopper

#: Packing fraction the pile reaches after settling (hexagonal order with defects).
_PACKING = 0.84


def _fill_height(hopper: Hopper, n: int, mean_r: float, poly: float) -> float:
    """Height above the exit that n disks fill at the settled packing fraction."""
    area = n * math.pi * mean_r**2 * (1 + poly**2) / _PACKING
    lo, hi = 0.0, hopper.funnel_height + hopper.box_height
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        ys = np.linspace(0.0, mid, 200)
        left, right = hopper.x_limits_at(ys)
        if np.trapezoid(right - left, ys) < area:
            lo = mid
        else:
            hi = mid
    return hi


def _walls_project(x, y, r, mobile, hopper: Hopper, closed_exit: bool) -> None:
    """Push disks out of the walls (in place). Material: upstream of the exit, outside."""
    pts = np.column_stack([x, y])
    closest, dist = hopper.closest_points(pts)
    left, right = hopper.x_limits_at(y)
    inside = (y < hopper.exit_y) | ((x > left) & (x < right))
    for k in range(closest.shape[1]):
        cx, cy, dk = closest[:, k, 0], closest[:, k, 1], dist[:, k]
        hit = mobile & (dk < r)
        if not hit.any():
            continue
        with np.errstate(invalid="ignore", divide="ignore"):
            ux = (x - cx) / dk
            uy = (y - cy) / dk
        bad = ~inside | (dk < 1e-9)
        if bad.any():
            normal = hopper.inward_normals[k]
            ux = np.where(bad, normal[0], ux)
            uy = np.where(bad, normal[1], uy)
        push = np.where(hit, np.where(inside, r - dk, r + dk), 0.0)
        x += push * ux
        y += push * uy
    if closed_exit:
        low = mobile & (y < hopper.exit_y + r)
        y[low] = hopper.exit_y + r[low]


def _pairs_project(x, y, r, mobile, relax: float = 1.0) -> int:
    """One Jacobi sweep removing pair overlaps (in place); returns the overlap count."""
    from scipy.spatial import cKDTree

    pts = np.column_stack([x, y])
    pairs = cKDTree(pts).query_pairs(2.0 * float(r.max()), output_type="ndarray")
    if len(pairs) == 0:
        return 0
    i, j = pairs[:, 0], pairs[:, 1]
    dx = x[j] - x[i]
    dy = y[j] - y[i]
    dist = np.hypot(dx, dy)
    overlap = r[i] + r[j] - dist
    keep = overlap > 0
    if not keep.any():
        return 0
    i, j, dx, dy, dist, overlap = i[keep], j[keep], dx[keep], dy[keep], dist[keep], overlap[keep]
    dist = np.maximum(dist, 1e-9)
    ux, uy = dx / dist, dy / dist
    mi = mobile[i].astype(float)
    mj = mobile[j].astype(float)
    share = mi + mj
    share[share == 0] = 1.0
    wi = relax * overlap * mi / share
    wj = relax * overlap * mj / share
    ddx = np.zeros_like(x)
    ddy = np.zeros_like(y)
    np.add.at(ddx, i, -wi * ux)
    np.add.at(ddy, i, -wi * uy)
    np.add.at(ddx, j, wj * ux)
    np.add.at(ddy, j, wj * uy)
    # Jacobi: a disk pushed by several neighbours moves by their mean, not their sum.
    count = np.bincount(np.concatenate([i, j]), minlength=x.size).astype(float)
    count = np.maximum(count, 1.0) ** 0.35
    x += ddx / count
    y += ddy / count
    return int(keep.sum())


def _fixed_project(x, y, r, mobile) -> None:
    """Push free disks fully out of the fixed ones (in place): a scripted arch is hard."""
    fixed = np.flatnonzero(~mobile)
    if fixed.size == 0:
        return
    free = np.flatnonzero(mobile)
    for _ in range(2):
        dx = x[free][:, None] - x[fixed][None, :]
        dy = y[free][:, None] - y[fixed][None, :]
        dist = np.maximum(np.hypot(dx, dy), 1e-9)
        overlap = r[free][:, None] + r[fixed][None, :] - dist
        hit = overlap > 0
        if not hit.any():
            return
        push = np.where(hit, overlap, 0.0)
        x[free] += np.sum(push * dx / dist, axis=1)
        y[free] += np.sum(push * dy / dist, axis=1)


def _relax(
    x,
    y,
    r,
    mobile,
    hopper,
    *,
    sweeps,
    gravity_step,
    rng,
    jitter=0.0,
    closed_exit=False,
    lower_bound=None,
):
    for _ in range(sweeps):
        if gravity_step:
            y[mobile] -= gravity_step
        if jitter:
            x[mobile] += rng.normal(0.0, jitter, mobile.sum())
            y[mobile] += rng.normal(0.0, jitter, mobile.sum())
        _pairs_project(x, y, r, mobile)
        _walls_project(x, y, r, mobile, hopper, closed_exit)
        if lower_bound is not None:
            np.maximum(y, lower_bound, out=y)


def pack_disks(
    hopper: Hopper,
    n: int,
    *,
    mean_radius: float,
    polydispersity: float = 0.03,
    seed: int | None = 0,
    disorder: float = 0.15,
    sweeps: int = 40,
    big: float | None = None,
) -> pd.DataFrame:
    """A dense, settled pile of ``n`` polydisperse disks in the hopper (exit closed).

    Disks are put on a randomly rotated and shifted hexagonal lattice filling the chamber
    from the exit up, given Gaussian radii, jittered by ``disorder`` × radius, and then
    settled under gravity by overlap projection (a few Jacobi sweeps with a closed exit,
    then sweeps without gravity to remove the overlaps it leaves). Seeded and fast
    (~0.1 s for 800 disks).

    Parameters
    ----------
    hopper : Hopper
        Geometry (lengths in px or any unit; the returned positions are in its frame).
    n : int
        Number of disks.
    mean_radius : float
        Mean radius.
    polydispersity : float
        Standard deviation of the radii over their mean (radii clipped to ±3 sigma).
    seed : int or None
    disorder : float
        Jitter of the lattice, in radii, before settling.
    sweeps : int
        Settling sweeps.
    big : float, optional
        Make one disk (the lowest one near the axis) this many times the mean radius.

    Returns
    -------
    pandas.DataFrame
        ``x, y, r`` in the hopper frame, ordered from the exit upward.
    """
    if n < 1:
        raise ParameterError(f"n must be >= 1, got {n}")
    rng = np.random.default_rng(seed)
    spacing = 2.0 * mean_radius * (1.0 + 1.5 * polydispersity)
    top = _fill_height(hopper, int(n * 1.5) + 10, mean_radius, polydispersity) + 4 * mean_radius
    # lattice in a square that covers the chamber up to `top`
    left0, right0 = hopper.x_limits_at(np.array([0.0, top]))
    half = max(abs(left0).max(), abs(right0).max()) + top
    rows = int(2 * half / (spacing * math.sqrt(3) / 2)) + 2
    cols = int(2 * half / spacing) + 2
    jj, ii = np.meshgrid(np.arange(cols), np.arange(rows))
    lx = (jj + 0.5 * (ii % 2)) * spacing - half
    ly = ii * spacing * math.sqrt(3) / 2 - half
    angle = rng.uniform(0, math.pi / 3)
    c, s = math.cos(angle), math.sin(angle)
    off = rng.uniform(0, spacing, 2)
    px = c * lx.ravel() - s * ly.ravel() + off[0] + hopper.exit_x
    py = s * lx.ravel() + c * ly.ravel() + off[1] + hopper.exit_y + half
    pts = np.column_stack([px, py])
    ok = hopper.contains(pts, radius=mean_radius * 1.02) & (py > hopper.exit_y + mean_radius)
    pts = pts[ok]
    if len(pts) < n:
        raise ParameterError(f"the hopper holds only {len(pts)} disks of this size, not {n}")
    pts = pts[np.argsort(pts[:, 1] + 1e-6 * np.abs(pts[:, 0]))][:n]
    radii = mean_radius * (1.0 + polydispersity * np.clip(rng.standard_normal(n), -3, 3))
    x = pts[:, 0] + rng.normal(0.0, disorder * mean_radius, n)
    y = pts[:, 1] + rng.normal(0.0, disorder * mean_radius, n)
    if big is not None:
        lowness = np.abs(x - hopper.exit_x) + 0.5 * np.abs(y - hopper.exit_y - 6 * mean_radius)
        k = int(np.argmin(lowness))
        radii[k] = big * mean_radius
    mobile = np.ones(n, dtype=bool)
    _relax(
        x,
        y,
        radii,
        mobile,
        hopper,
        sweeps=sweeps,
        gravity_step=0.05 * mean_radius,
        rng=rng,
        closed_exit=True,
    )
    _relax(
        x, y, radii, mobile, hopper, sweeps=6 * sweeps, gravity_step=0.0, rng=rng, closed_exit=True
    )
    order = np.argsort(y)
    return pd.DataFrame({"x": x[order], "y": y[order], "r": radii[order]})
