"""A naive O(N^2) NumPy version of the bubble-model forces and RK4 step.

It implements the same equations as :mod:`clogkit.sim.kernels` with all-pairs matrices
and no neighbour lists, written for clarity rather than speed. The tests use it as an
independent check of the kernel; ``benchmarks/bench_simulator.py`` uses it as the
baseline the kernel's speed is compared with.
"""

from __future__ import annotations

import numpy as np


def velocities(
    x: np.ndarray,
    y: np.ndarray,
    r: np.ndarray,
    vx_prev: np.ndarray,
    vy_prev: np.ndarray,
    segs: np.ndarray,
    normals: np.ndarray,
    *,
    wall_mode: str = "corner",
    exit_y: float = -np.inf,
    f0: float = 1.0,
    gravity: float = -1.0,
    b: float = 1.0,
    c: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Velocities of all droplets from the overdamped force balance.

    ``(c R_i^2 + b n_i) v_i = F_contact + F_wall + gravity R_i^2 y_hat + b sum_j v_j_prev``.

    Parameters
    ----------
    x, y, r, vx_prev, vy_prev : ndarray (N,)
    segs, normals : ndarray (M, 4), (M, 2)
        Wall segments and inward normals (``Hopper.segments``, ``Hopper.inward_normals``).
    wall_mode : {"corner", "normal"}
    exit_y : float
        Height of the exit line: below it the normal reading gives way to the corner's
        (default: no exit line, the normal reading everywhere).
    f0, gravity, b, c : float
        ``gravity`` is the signed ``-rho g`` (toward -y).

    Returns
    -------
    vx, vy : ndarray (N,)
    """
    dx = x[:, None] - x[None, :]
    dy = y[:, None] - y[None, :]
    d = np.hypot(dx, dy)
    s = r[:, None] + r[None, :]
    overlap = (d < s) & (d > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        coef = np.where(overlap, f0 * (1.0 / d - 1.0 / s), 0.0)
    fx = (coef * dx).sum(axis=1)
    fy = (coef * dy).sum(axis=1) + gravity * r**2
    n_nb = overlap.sum(axis=1)
    svx = (overlap * vx_prev[None, :]).sum(axis=1)
    svy = (overlap * vy_prev[None, :]).sum(axis=1)
    for k in range(segs.shape[0]):
        x0, y0, x1, y1 = segs[k]
        ex, ey = x1 - x0, y1 - y0
        t = np.clip(((x - x0) * ex + (y - y0) * ey) / (ex * ex + ey * ey), 0.0, 1.0)
        qx, qy = x0 + t * ex, y0 + t * ey
        h = np.hypot(x - qx, y - qy)
        touching = (h < r) & (h > 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            mag = np.where(touching, f0 * (1.0 / h - 1.0 / r), 0.0)
            ux = np.where(touching, (x - qx) / h, 0.0)
            uy = np.where(touching, (y - qy) / h, 0.0)
            if wall_mode != "corner":
                # the normal reading, for droplets above the exit line only
                ux = np.where(y < exit_y, ux, normals[k, 0])
                uy = np.where(y < exit_y, uy, normals[k, 1])
        fx = fx + mag * ux
        fy = fy + mag * uy
    denom = c * r**2 + b * n_nb
    return (fx + b * svx) / denom, (fy + b * svy) / denom


def rk4_step(
    x: np.ndarray,
    y: np.ndarray,
    r: np.ndarray,
    vx: np.ndarray,
    vy: np.ndarray,
    segs: np.ndarray,
    normals: np.ndarray,
    dt: float,
    **model,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One RK4 step; returns new ``x, y`` and the step's mean velocity ``vx, vy``.

    The neighbours' velocities in the pair viscosity are ``vx, vy`` (the previous step's)
    in all four stages, as in the kernel. ``model`` are the keywords of
    :func:`velocities`.
    """
    k1 = velocities(x, y, r, vx, vy, segs, normals, **model)
    k2 = velocities(x + 0.5 * dt * k1[0], y + 0.5 * dt * k1[1], r, vx, vy, segs, normals, **model)
    k3 = velocities(x + 0.5 * dt * k2[0], y + 0.5 * dt * k2[1], r, vx, vy, segs, normals, **model)
    k4 = velocities(x + dt * k3[0], y + dt * k3[1], r, vx, vy, segs, normals, **model)
    ux = (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]) / 6.0
    uy = (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]) / 6.0
    return x + dt * ux, y + dt * uy, ux, uy
