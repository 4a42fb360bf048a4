"""Numba kernels of the bubble-model hopper simulator (no Python objects, no I/O).

Everything here works on flat float64 arrays: positions ``x, y``, radii ``r``, the
previous step's velocities ``vx, vy``, an ``alive`` mask of droplets still in the hopper
and the wall segments ``segs`` (``(M, 4)``: ``x0, y0, x1, y1``) with their inward
normals ``normals`` (``(M, 2)``). Orchestration (protocol, outputs) lives in
:mod:`clogkit.sim.run`.

The force on droplet i (sign conventions: y up; ``r_i - r_j`` points from j to i):

* contact with each overlapping j (``d = |r_i - r_j| < R_i + R_j``):
  ``F0 (1 - d/(R_i + R_j)) (r_i - r_j)/d`` (repulsive),
* wall, for each segment within ``h < R_i``: ``F0 (1/h - 1/R_i) u`` with ``u`` the unit
  vector from the closest point of the segment to the centre (``WALL_CORNER``) or the
  segment's inward normal (``WALL_NORMAL``; for a droplet whose centre is below the exit
  line, where only an exit corner can touch it, the normal reading does not act and the
  force points away from the closest point, as in the corner reading),
* gravity ``gravity * R_i**2`` along +y (``gravity = -rho*g`` normally, ``+rho*g`` while it
  is reversed),
* pair viscosity ``b (v_j - v_i)`` with v_j from the previous step, plate drag
  ``-c R_i**2 v_i``.

Setting the sum to zero and solving for v_i gives the velocity the RK4 integrator uses::

    v_i = (F_contact + F_wall + F_gravity + b * sum_j v_j_prev) / (c R_i**2 + b n_i)

with n_i the number of overlapping neighbours at the stage's positions.

Neighbours come from a Verlet pair list with a skin, built through a cell grid (O(N)),
and rebuilt when any droplet has moved more than half the skin (with a margin for the RK4
stage offsets) or a droplet has left. Wall candidates are listed the same way.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from clogkit.hopper import closest_point_on_segment

#: Wall-force readings (see :mod:`clogkit.sim.model`).
WALL_CORNER = 0
WALL_NORMAL = 1

#: Return codes of :func:`advance`.
STEPS_DONE = 0  # ran the requested number of steps
EMPTY = 1  # no droplet left in the hopper
STILL = 2  # max speed of the droplets left fell below the threshold

_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}


@numba.njit(**_JIT)
def active_indices(alive):
    """Indices of the ``True`` entries of ``alive`` (int64 array)."""
    n = 0
    for i in range(alive.shape[0]):
        if alive[i]:
            n += 1
    act = np.empty(n, dtype=np.int64)
    k = 0
    for i in range(alive.shape[0]):
        if alive[i]:
            act[k] = i
            k += 1
    return act


@numba.njit(**_JIT)
def _doubled(first, second):
    """Copies of two full int32 lists with twice the room (the contents kept in front)."""
    n = first.shape[0]
    grown_first = np.empty(2 * n, dtype=np.int32)
    grown_second = np.empty(2 * n, dtype=np.int32)
    grown_first[:n] = first
    grown_second[:n] = second
    return grown_first, grown_second


@numba.njit(**_JIT)
def build_lists(x, y, r, act, segs, reach):
    """Verlet pair list and wall-candidate list, through a cell grid.

    Parameters
    ----------
    x, y, r : ndarray (N,)
    act : ndarray of int (K,)
        Droplets to include.
    segs : ndarray (M, 4)
    reach : float
        Skin: pairs with ``d < R_i + R_j + reach`` and walls with ``h < R_i + reach``
        are listed.

    Returns
    -------
    pair_i, pair_j : ndarray of int32 (P,)
        Each pair once.
    wall_i, wall_k : ndarray of int32 (Q,)
        Droplet and segment index of each wall candidate.
    """
    n_act = act.shape[0]
    if n_act == 0:
        empty = np.empty(0, dtype=np.int32)
        return empty, empty.copy(), empty.copy(), empty.copy()
    xmin = x[act[0]]
    xmax = xmin
    ymin = y[act[0]]
    ymax = ymin
    rmax = 0.0
    for k in range(n_act):
        i = act[k]
        xmin = min(xmin, x[i])
        xmax = max(xmax, x[i])
        ymin = min(ymin, y[i])
        ymax = max(ymax, y[i])
        rmax = max(rmax, r[i])
    cell = 2.0 * rmax + reach
    # A stray droplet far from the pile must not blow the grid up: coarsen if needed.
    while True:
        nx = int((xmax - xmin) / cell) + 1
        ny = int((ymax - ymin) / cell) + 1
        if nx * ny <= 4 * n_act + 64:
            break
        cell *= 1.5
    head = -np.ones(nx * ny, dtype=np.int64)
    nxt = np.empty(n_act, dtype=np.int64)
    cx = np.empty(n_act, dtype=np.int64)
    cy = np.empty(n_act, dtype=np.int64)
    # Insert in reverse so each cell's chain lists droplets in increasing act order.
    for k in range(n_act - 1, -1, -1):
        i = act[k]
        ix = min(int((x[i] - xmin) / cell), nx - 1)
        iy = min(int((y[i] - ymin) / cell), ny - 1)
        cx[k] = ix
        cy[k] = iy
        c = iy * nx + ix
        nxt[k] = head[c]
        head[c] = k
    cap = 8 * n_act + 16
    pair_i = np.empty(cap, dtype=np.int32)
    pair_j = np.empty(cap, dtype=np.int32)
    n_pairs = 0
    # Half of the 8 neighbouring cells (plus the own cell) so every pair is seen once.
    offx = (1, -1, 0, 1)
    offy = (0, 1, 1, 1)
    for k in range(n_act):
        i = act[k]
        xi = x[i]
        yi = y[i]
        ri = r[i]
        for o in range(5):
            if o == 0:
                ix = cx[k]
                iy = cy[k]
                m = nxt[k]
            else:
                ix = cx[k] + offx[o - 1]
                iy = cy[k] + offy[o - 1]
                if ix < 0 or ix >= nx or iy >= ny:
                    continue
                m = head[iy * nx + ix]
            while m >= 0:
                j = act[m]
                dx = xi - x[j]
                dy = yi - y[j]
                s = ri + r[j] + reach
                if dx * dx + dy * dy < s * s:
                    if n_pairs == pair_i.shape[0]:
                        pair_i, pair_j = _doubled(pair_i, pair_j)
                    pair_i[n_pairs] = i
                    pair_j[n_pairs] = j
                    n_pairs += 1
                m = nxt[m]
    n_segs = segs.shape[0]
    wcap = n_act + 16
    wall_i = np.empty(wcap, dtype=np.int32)
    wall_k = np.empty(wcap, dtype=np.int32)
    n_walls = 0
    for k in range(n_act):
        i = act[k]
        for s_ in range(n_segs):
            _, _, h = closest_point_on_segment(
                x[i], y[i], segs[s_, 0], segs[s_, 1], segs[s_, 2], segs[s_, 3]
            )
            if h < r[i] + reach:
                if n_walls == wall_i.shape[0]:
                    wall_i, wall_k = _doubled(wall_i, wall_k)
                wall_i[n_walls] = i
                wall_k[n_walls] = s_
                n_walls += 1
    return (
        pair_i[:n_pairs].copy(),
        pair_j[:n_pairs].copy(),
        wall_i[:n_walls].copy(),
        wall_k[:n_walls].copy(),
    )


@numba.njit(**_JIT)
def velocities(
    px,
    py,
    r,
    vx_prev,
    vy_prev,
    act,
    pair_i,
    pair_j,
    wall_i,
    wall_k,
    segs,
    normals,
    wall_mode,
    exit_y,
    f0,
    gravity,
    b,
    c,
    out_vx,
    out_vy,
    fx,
    fy,
    nb,
    svx,
    svy,
):
    """Velocities of the droplets ``act`` at positions ``px, py`` (the model's balance).

    ``out_vx, out_vy`` receive the velocities; ``fx, fy, nb, svx, svy`` are work arrays
    (length N) for the force, neighbour count and neighbour-velocity sums. Only pairs and
    walls in the candidate lists are considered; those that overlap act. ``exit_y`` is the
    height of the exit line (below it the normal reading gives way to the corner's).
    """
    n_act = act.shape[0]
    for k in range(n_act):
        i = act[k]
        fx[i] = 0.0
        fy[i] = gravity * r[i] * r[i]
        nb[i] = 0.0
        svx[i] = 0.0
        svy[i] = 0.0
    for p in range(pair_i.shape[0]):
        i = pair_i[p]
        j = pair_j[p]
        dx = px[i] - px[j]
        dy = py[i] - py[j]
        s = r[i] + r[j]
        d2 = dx * dx + dy * dy
        if d2 < s * s and d2 > 0.0:
            # F0 (1 - d/s) (r_i - r_j)/d  ==  F0 (1/d - 1/s) (r_i - r_j)
            f = f0 * (1.0 / math.sqrt(d2) - 1.0 / s)
            fx[i] += f * dx
            fy[i] += f * dy
            fx[j] -= f * dx
            fy[j] -= f * dy
            nb[i] += 1.0
            nb[j] += 1.0
            svx[i] += vx_prev[j]
            svy[i] += vy_prev[j]
            svx[j] += vx_prev[i]
            svy[j] += vy_prev[i]
    for q in range(wall_i.shape[0]):
        i = wall_i[q]
        k = wall_k[q]
        qx, qy, h = closest_point_on_segment(
            px[i], py[i], segs[k, 0], segs[k, 1], segs[k, 2], segs[k, 3]
        )
        if h < r[i] and h > 0.0:
            mag = f0 * (1.0 / h - 1.0 / r[i])
            if wall_mode == WALL_CORNER or py[i] < exit_y:
                fx[i] += mag * (px[i] - qx) / h
                fy[i] += mag * (py[i] - qy) / h
            else:
                fx[i] += mag * normals[k, 0]
                fy[i] += mag * normals[k, 1]
    for k in range(n_act):
        i = act[k]
        denom = c * r[i] * r[i] + b * nb[i]
        out_vx[i] = (fx[i] + b * svx[i]) / denom
        out_vy[i] = (fy[i] + b * svy[i]) / denom


@numba.njit(**_JIT)
def advance(
    x,
    y,
    r,
    vx,
    vy,
    alive,
    segs,
    normals,
    wall_mode,
    f0,
    gravity,
    b,
    c,
    dt,
    exit_y,
    remove,
    n_steps,
    still_speed,
    skin,
    speed_every,
    step0,
    speed_log,
):
    """Advance the system by up to ``n_steps`` RK4 steps, in place.

    Parameters
    ----------
    x, y, vx, vy : ndarray (N,)
        Positions and the previous step's velocities; updated in place (velocities become
        the step's RK4-weighted mean velocity, which the next step's pair viscosity uses).
    r : ndarray (N,)
    alive : ndarray of bool (N,)
        Droplets still in the hopper; updated in place.
    segs, normals : ndarray (M, 4), (M, 2)
    wall_mode : int
        :data:`WALL_CORNER` or :data:`WALL_NORMAL`.
    f0, gravity, b, c, dt : float
        Model constants; ``gravity`` is the signed ``±rho*g`` (force per R**2 along +y).
    exit_y : float
        Height of the exit line.
    remove : bool
        Remove droplets once wholly below the exit line (``y < exit_y - R``).
    n_steps : int
        Most steps to take.
    still_speed : float
        Stop (code :data:`STILL`) after a step whose max speed is below this (<= 0: never).
    skin : float
        Verlet skin.
    speed_every : int
        Log ``(t, max speed, mean speed, n left)`` every this many steps (global count).
    step0 : int
        Global index of the first step of this call (times are ``(step0 + s + 1) * dt``).
    speed_log : ndarray (L, 4)
        Receives the log rows; needs ``n_steps // speed_every + 1`` rows.

    Returns
    -------
    code : int
        :data:`STEPS_DONE`, :data:`EMPTY` or :data:`STILL`.
    steps : int
        Steps taken.
    n_logged : int
        Rows written to ``speed_log``.
    max_speed, mean_speed : float
        Of the last step (over droplets left after it; 0 when none).
    """
    n = x.shape[0]
    # Stage velocities k1..k4 (rows); stage q > 0 is evaluated at x + offset[q] * k_(q-1).
    kx = np.zeros((4, n))
    ky = np.zeros((4, n))
    sx = x.copy()
    sy = y.copy()
    fx = np.zeros(n)
    fy = np.zeros(n)
    nb = np.zeros(n)
    svx = np.zeros(n)
    svy = np.zeros(n)
    xb = x.copy()
    yb = y.copy()
    act = active_indices(alive)
    pair_i, pair_j, wall_i, wall_k = build_lists(x, y, r, act, segs, skin)
    max_speed = 0.0
    mean_speed = 0.0
    if act.shape[0] > 0:
        for k in range(act.shape[0]):
            i = act[k]
            s2 = vx[i] * vx[i] + vy[i] * vy[i]
            if s2 > max_speed:
                max_speed = s2
        max_speed = math.sqrt(max_speed)
    disp2 = 0.0
    rebuild = False
    n_logged = 0
    half = 0.5 * dt
    sixth = dt / 6.0
    offsets = np.array([0.0, half, half, dt])
    for s in range(n_steps):
        if act.shape[0] == 0:
            return EMPTY, s, n_logged, 0.0, 0.0
        # RK4 stage positions lie up to ~dt*|v| from the step's start: keep that margin
        # inside half the skin so no pair can come into contact unlisted.
        margin = 2.0 * dt * max_speed
        if rebuild or 2.0 * (math.sqrt(disp2) + margin) > skin:
            pair_i, pair_j, wall_i, wall_k = build_lists(x, y, r, act, segs, skin)
            for k in range(act.shape[0]):
                i = act[k]
                xb[i] = x[i]
                yb[i] = y[i]
            disp2 = 0.0
            rebuild = False
        for q in range(4):
            if q == 0:
                px = x
                py = y
            else:
                for k in range(act.shape[0]):
                    i = act[k]
                    sx[i] = x[i] + offsets[q] * kx[q - 1, i]
                    sy[i] = y[i] + offsets[q] * ky[q - 1, i]
                px = sx
                py = sy
            velocities(
                px,
                py,
                r,
                vx,
                vy,
                act,
                pair_i,
                pair_j,
                wall_i,
                wall_k,
                segs,
                normals,
                wall_mode,
                exit_y,
                f0,
                gravity,
                b,
                c,
                kx[q],
                ky[q],
                fx,
                fy,
                nb,
                svx,
                svy,
            )
        max2 = 0.0
        sum_speed = 0.0
        n_left = 0
        for k in range(act.shape[0]):
            i = act[k]
            sum_x = kx[0, i] + 2.0 * kx[1, i] + 2.0 * kx[2, i] + kx[3, i]
            sum_y = ky[0, i] + 2.0 * ky[1, i] + 2.0 * ky[2, i] + ky[3, i]
            ux = sum_x / 6.0
            uy = sum_y / 6.0
            x[i] += sixth * sum_x
            y[i] += sixth * sum_y
            vx[i] = ux
            vy[i] = uy
            if remove and y[i] < exit_y - r[i]:
                alive[i] = False
                rebuild = True
                continue
            ddx = x[i] - xb[i]
            ddy = y[i] - yb[i]
            d2 = ddx * ddx + ddy * ddy
            if d2 > disp2:
                disp2 = d2
            u2 = ux * ux + uy * uy
            if u2 > max2:
                max2 = u2
            sum_speed += math.sqrt(u2)
            n_left += 1
        max_speed = math.sqrt(max2)
        mean_speed = sum_speed / n_left if n_left > 0 else 0.0
        if rebuild:
            act = active_indices(alive)
        step = step0 + s + 1
        if step % speed_every == 0:
            speed_log[n_logged, 0] = step * dt
            speed_log[n_logged, 1] = max_speed
            speed_log[n_logged, 2] = mean_speed
            speed_log[n_logged, 3] = n_left
            n_logged += 1
        if n_left == 0:
            return EMPTY, s + 1, n_logged, 0.0, 0.0
        if max_speed < still_speed:
            return STILL, s + 1, n_logged, max_speed, mean_speed
    return STEPS_DONE, n_steps, n_logged, max_speed, mean_speed


@numba.njit(**_JIT)
def contact_forces(x, y, r, alive, segs, normals, wall_mode, exit_y, f0):
    """Every active contact of a configuration and its force (the wall force as in
    :func:`velocities`, ``exit_y`` the height of the exit line).

    Returns
    -------
    pairs : ndarray (P, 5)
        ``i, j, fx, fy, magnitude`` of the contact force on i from j (i < j).
    walls : ndarray (Q, 6)
        ``i, k, qx, qy, fx, fy`` and, in column 6, the magnitude: droplet, segment, the
        segment's closest point and the wall force on the droplet.
    """
    act = active_indices(alive)
    pair_i, pair_j, wall_i, wall_k = build_lists(x, y, r, act, segs, 0.0)
    pairs = np.empty((pair_i.shape[0], 5))
    n_pairs = 0
    for p in range(pair_i.shape[0]):
        i = min(pair_i[p], pair_j[p])
        j = max(pair_i[p], pair_j[p])
        dx = x[i] - x[j]
        dy = y[i] - y[j]
        s = r[i] + r[j]
        d2 = dx * dx + dy * dy
        if d2 < s * s and d2 > 0.0:
            f = f0 * (1.0 / math.sqrt(d2) - 1.0 / s)
            pairs[n_pairs, 0] = i
            pairs[n_pairs, 1] = j
            pairs[n_pairs, 2] = f * dx
            pairs[n_pairs, 3] = f * dy
            pairs[n_pairs, 4] = f0 * (1.0 - math.sqrt(d2) / s)
            n_pairs += 1
    walls = np.empty((wall_i.shape[0], 7))
    n_walls = 0
    for q in range(wall_i.shape[0]):
        i = wall_i[q]
        k = wall_k[q]
        qx, qy, h = closest_point_on_segment(
            x[i], y[i], segs[k, 0], segs[k, 1], segs[k, 2], segs[k, 3]
        )
        if h < r[i] and h > 0.0:
            mag = f0 * (1.0 / h - 1.0 / r[i])
            if wall_mode == WALL_CORNER or y[i] < exit_y:
                ux = (x[i] - qx) / h
                uy = (y[i] - qy) / h
            else:
                ux = normals[k, 0]
                uy = normals[k, 1]
            walls[n_walls, 0] = i
            walls[n_walls, 1] = k
            walls[n_walls, 2] = qx
            walls[n_walls, 3] = qy
            walls[n_walls, 4] = mag * ux
            walls[n_walls, 5] = mag * uy
            walls[n_walls, 6] = mag
            n_walls += 1
    return pairs[:n_pairs].copy(), walls[:n_walls].copy()


@numba.njit(**_JIT)
def place_sequentially(cand_x, cand_y, r, min_gap_fraction, xmin, xmax, ymin, ymax):
    """Random sequential placement: accept candidates that overlap no droplet placed so far.

    Candidate k is tried for the next unplaced droplet i; it is accepted when its distance
    to every placed droplet j is at least ``(1 - min_gap_fraction) (R_i + R_j)``
    (``min_gap_fraction = 0``: no overlap at all). A cell grid over the box
    ``[xmin, xmax] x [ymin, ymax]`` (holding every candidate) keeps this O(1) per
    candidate.

    Returns
    -------
    x, y : ndarray (N,)
        Positions of the droplets placed (the first ``n_placed`` entries are valid).
    n_placed : int
    """
    n = r.shape[0]
    rmax = 0.0
    for i in range(n):
        rmax = max(rmax, r[i])
    cell = 2.0 * rmax
    nx = int((xmax - xmin) / cell) + 1
    ny = int((ymax - ymin) / cell) + 1
    head = -np.ones(nx * ny, dtype=np.int64)
    nxt = -np.ones(n, dtype=np.int64)
    x = np.zeros(n)
    y = np.zeros(n)
    placed = 0
    factor = 1.0 - min_gap_fraction
    for k in range(cand_x.shape[0]):
        if placed == n:
            break
        px = cand_x[k]
        py = cand_y[k]
        ix = min(max(int((px - xmin) / cell), 0), nx - 1)
        iy = min(max(int((py - ymin) / cell), 0), ny - 1)
        ok = True
        for ox in range(-1, 2):
            for oy in range(-1, 2):
                jx = ix + ox
                jy = iy + oy
                if jx < 0 or jx >= nx or jy < 0 or jy >= ny:
                    continue
                m = head[jy * nx + jx]
                while m >= 0:
                    s = factor * (r[placed] + r[m])
                    dx = px - x[m]
                    dy = py - y[m]
                    if dx * dx + dy * dy < s * s:
                        ok = False
                        break
                    m = nxt[m]
                if not ok:
                    break
            if not ok:
                break
        if ok:
            x[placed] = px
            y[placed] = py
            c = iy * nx + ix
            nxt[placed] = head[c]
            head[c] = placed
            placed += 1
    return x, y, placed
