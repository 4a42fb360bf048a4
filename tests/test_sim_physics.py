"""Physics of the bubble-model kernel, each claim against an analytic or exact result."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from clogkit.hopper import Hopper, closest_point_on_segment
from clogkit.sim import kernels, reference

NO_WALLS = np.empty((0, 4))
NO_NORMALS = np.empty((0, 2))


def advance(
    x,
    y,
    r,
    *,
    steps,
    dt,
    gravity=0.0,
    f0=1.0,
    b=1.0,
    c=1.0,
    segs=NO_WALLS,
    normals=NO_NORMALS,
    wall_mode=kernels.WALL_CORNER,
    vx=None,
    vy=None,
    still_speed=0.0,
    remove=False,
):
    """Run the kernel on copies of the arrays; returns x, y, vx, vy, code, steps taken."""
    x = np.array(x, dtype=float)
    y = np.array(y, dtype=float)
    r = np.array(r, dtype=float)
    vx = np.zeros_like(x) if vx is None else np.array(vx, dtype=float)
    vy = np.zeros_like(x) if vy is None else np.array(vy, dtype=float)
    alive = np.ones(len(x), dtype=np.bool_)
    log = np.empty((2, 4))
    code, done, _, _, _ = kernels.advance(
        x,
        y,
        r,
        vx,
        vy,
        alive,
        np.ascontiguousarray(segs, dtype=float),
        np.ascontiguousarray(normals, dtype=float),
        wall_mode,
        f0,
        gravity,
        b,
        c,
        dt,
        -1e9,
        remove,
        steps,
        still_speed,
        0.3,
        steps + 1,
        0,
        log,
    )
    return x, y, vx, vy, code, done


def kernel_velocities(
    x, y, r, vx_prev, vy_prev, segs, normals, *, wall_mode, f0, gravity, b, c, exit_y=0.0
):
    n = len(x)
    act = np.arange(n, dtype=np.int64)
    lists = kernels.build_lists(x, y, r, act, segs, 0.3)
    out_vx, out_vy = np.zeros(n), np.zeros(n)
    work = [np.zeros(n) for _ in range(5)]
    kernels.velocities(
        x,
        y,
        r,
        vx_prev,
        vy_prev,
        act,
        *lists,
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
        *work,
    )
    return out_vx, out_vy


def dense_configuration(n=150, seed=3):
    """Random droplets in a hopper, strongly overlapping, with random previous velocities."""
    rng = np.random.default_rng(seed)
    hopper = Hopper(
        exit_width=1.8, wall_angle_deg=34.0, funnel_height=12.0, box_height=6.0, lid=True
    )
    r = rng.normal(1.0, 0.1, n)
    y = rng.uniform(-0.8, hopper.top_y - 0.2, n)
    left, right = hopper.x_limits_at(y)
    x = rng.uniform(left - 0.3, right + 0.3)
    return x, y, r, rng.normal(0, 0.05, n), rng.normal(0, 0.05, n), hopper


@pytest.mark.parametrize(
    ("rho_g", "c", "radius"), [(0.1, 1.0, 1.0), (1e-4, 1.0, 1.3), (2.5, 0.7, 0.8)]
)
def test_isolated_droplet_falls_at_terminal_velocity(rho_g, c, radius):
    dt = 0.1
    x, y, vx, vy, code, done = advance(
        [0.0], [0.0], [radius], steps=50, dt=dt, gravity=-rho_g, c=c
    )
    assert done == 50 and code == kernels.STEPS_DONE
    terminal = rho_g / c
    assert abs(vy[0] + terminal) / terminal < 1e-9
    assert abs(y[0] + terminal * 50 * dt) / (terminal * 50 * dt) < 1e-9
    assert x[0] == 0.0 and vx[0] == 0.0


@pytest.mark.parametrize("b", [0.0, 1.0])
def test_two_overlapping_droplets_separate_until_they_just_touch(b):
    r = [1.0, 1.2]
    x, y, _, _, code, _ = advance([0.0, 1.0], [0.0, 0.4], r, steps=4000, dt=0.1, b=b)
    assert code == kernels.STEPS_DONE
    distance = np.hypot(x[1] - x[0], y[1] - y[0])
    assert distance == pytest.approx(2.2, abs=1e-9)
    assert distance < 2.2  # approached from the overlapping side, never beyond contact
    # They move apart along the line of centres, and (with equal drag R^2) the
    # drag-weighted centre c R_i^2 r_i stays put.
    assert np.arctan2(y[1] - y[0], x[1] - x[0]) == pytest.approx(np.arctan2(0.4, 1.0))
    if b == 0.0:
        weights = np.square(r)
        centre = (weights * x).sum() / weights.sum(), (weights * y).sum() / weights.sum()
        expected = (weights[1] * 1.0 / weights.sum(), weights[1] * 0.4 / weights.sum())
        assert centre == pytest.approx(expected, abs=1e-12)


def test_separation_follows_the_analytic_exponential_without_pair_viscosity():
    # Equal radii R, b = 0: d(d)/dt = 2 F0 (1 - d/s) / (c R^2), so s - d decays as
    # exp(-2 F0 t / (s c R^2)).
    f0, c, radius = 1.5, 0.8, 1.1
    s = 2 * radius
    d0 = 1.4
    t_end = 3.0
    x, _, _, _, _, _ = advance(
        [0.0, d0], [0.0, 0.0], [radius, radius], steps=300, dt=0.01, b=0.0, f0=f0, c=c
    )
    expected = s - (s - d0) * np.exp(-2 * f0 * t_end / (s * c * radius**2))
    assert x[1] - x[0] == pytest.approx(expected, rel=1e-9)


def test_contact_forces_sum_to_zero_newtons_third_law():
    # b = 0, no walls, no gravity: sum_i c R_i^2 v_i is the sum of all contact forces.
    x, y, r, vx, vy, _ = dense_configuration()
    c = 1.0
    ux, uy = kernel_velocities(
        x, y, r, vx, vy, NO_WALLS, NO_NORMALS, wall_mode=0, f0=1.0, gravity=0.0, b=0.0, c=c
    )
    fx, fy = c * r**2 * ux, c * r**2 * uy
    scale = np.abs(fx).sum() + np.abs(fy).sum()
    assert scale > 10.0  # a really dense configuration
    assert abs(fx.sum()) < 1e-13 * scale and abs(fy.sum()) < 1e-13 * scale
    # And the contacts table of the same state pairs equal and opposite forces.
    pairs, _ = kernels.contact_forces(
        x, y, r, np.ones(len(x), dtype=np.bool_), NO_WALLS, NO_NORMALS, 0, 0.0, 1.0
    )
    net = np.zeros((len(x), 2))
    np.add.at(net, pairs[:, 0].astype(int), pairs[:, 2:4])
    np.add.at(net, pairs[:, 1].astype(int), -pairs[:, 2:4])
    assert np.allclose(net[:, 0], fx, atol=1e-12) and np.allclose(net[:, 1], fy, atol=1e-12)


@pytest.mark.parametrize(("n", "spread"), [(150, None), (400, 1.0)])
def test_verlet_lists_are_exactly_the_pairs_and_walls_within_reach(n, spread):
    # spread: all droplets crowded into a small square at the exit, ~400 neighbours and
    # one or two walls each, far past the lists' starting room, so both lists must grow
    # (several times) without losing entries
    x, y, r, _, _, hopper = dense_configuration(n=n)
    if spread is not None:
        rng = np.random.default_rng(1)
        x = rng.uniform(-spread, spread, n)
        y = rng.uniform(-0.5, -0.5 + 2 * spread, n)
    segs = hopper.segments
    reach = 0.3
    act = np.arange(n, dtype=np.int64)
    pair_i, pair_j, wall_i, wall_k = kernels.build_lists(x, y, r, act, segs, reach)
    got_pairs = {tuple(sorted(p)) for p in zip(pair_i.tolist(), pair_j.tolist())}
    assert len(got_pairs) == len(pair_i)  # each pair once
    dist = np.hypot(x[:, None] - x[None, :], y[:, None] - y[None, :])
    near = dist < r[:, None] + r[None, :] + reach
    want_pairs = {(i, j) for i, j in zip(*np.nonzero(np.triu(near, 1)))}
    assert got_pairs == want_pairs
    if spread is not None:
        assert len(want_pairs) > 8 * n + 16  # the starting room was exceeded
    want_walls = set()
    for i in range(n):
        for k, (x0, y0, x1, y1) in enumerate(segs):
            if closest_point_on_segment(x[i], y[i], x0, y0, x1, y1)[2] < r[i] + reach:
                want_walls.add((i, k))
    got_walls = set(zip(wall_i.tolist(), wall_k.tolist()))
    assert len(got_walls) == len(wall_i) and got_walls == want_walls
    if spread is not None:
        assert len(want_walls) > n + 16


@pytest.mark.parametrize("wall_mode", ["corner", "normal"])
def test_kernel_forces_match_the_naive_all_pairs_version(wall_mode):
    x, y, r, vx, vy, hopper = dense_configuration()
    segs, normals = hopper.segments, hopper.inward_normals
    model = {"f0": 1.3, "gravity": -0.05, "b": 0.7, "c": 1.1}
    mode = {"corner": kernels.WALL_CORNER, "normal": kernels.WALL_NORMAL}[wall_mode]
    got = kernel_velocities(x, y, r, vx, vy, segs, normals, wall_mode=mode, **model)
    want = reference.velocities(
        x, y, r, vx, vy, segs, normals, wall_mode=wall_mode, exit_y=hopper.exit_y, **model
    )
    assert (y < hopper.exit_y).sum() > 3  # some droplets below the exit line, at the corners
    assert np.allclose(got[0], want[0], rtol=1e-12, atol=1e-12)
    assert np.allclose(got[1], want[1], rtol=1e-12, atol=1e-12)


def test_kernel_trajectory_matches_the_naive_version_across_list_rebuilds():
    # A loose, fast-moving configuration forces many Verlet-list rebuilds.
    rng = np.random.default_rng(11)
    hopper = Hopper(exit_width=3.0, wall_angle_deg=34.0, funnel_height=10.0)
    n = 40
    r = rng.normal(1.0, 0.1, n)
    y = rng.uniform(2.0, 9.0, n)
    left, right = hopper.x_limits_at(y)
    x = rng.uniform(left + 1.0, right - 1.0)
    segs, normals = hopper.segments, hopper.inward_normals
    steps, dt, g = 300, 0.1, 0.3
    kx, ky, kvx, kvy, _, _ = advance(
        x, y, r, steps=steps, dt=dt, gravity=-g, segs=segs, normals=normals
    )
    nx_, ny_, nvx, nvy = x.copy(), y.copy(), np.zeros(n), np.zeros(n)
    for _ in range(steps):
        nx_, ny_, nvx, nvy = reference.rk4_step(
            nx_, ny_, r, nvx, nvy, segs, normals, dt, gravity=-g
        )
    assert np.max(np.abs(ky - y)) > 5.0  # everything really moved
    assert np.allclose(kx, nx_, atol=1e-9) and np.allclose(ky, ny_, atol=1e-9)
    assert np.allclose(kvx, nvx, atol=1e-9) and np.allclose(kvy, nvy, atol=1e-9)


@pytest.mark.parametrize(
    ("g", "f0", "radius"), [(0.1, 1.0, 1.0), (0.01, 1.0, 1.0), (10.0, 1.0, 1.0), (0.05, 2.0, 1.2)]
)
@pytest.mark.parametrize("wall_mode", [kernels.WALL_CORNER, kernels.WALL_NORMAL])
def test_droplet_resting_on_a_flat_wall(g, f0, radius, wall_mode):
    # F0 (1/h - 1/R) = g R^2 at rest, so h = 1 / (1/R + g R^2 / F0); for R = 1 the
    # overlap is delta = 1 - h = g / (F0 + g). The wall force grows without bound as
    # h -> 0, so even g/F0 = 10 leaves the droplet on the right side of the wall.
    h = 1.0 / (1.0 / radius + g * radius**2 / f0)
    stiffness = f0 / h**2 / radius**2
    dt = min(0.1, 0.5 / stiffness)
    segs = np.array([[-20.0, 0.0, 20.0, 0.0]])
    normals = np.array([[0.0, 1.0]])
    x, y, _, _, code, _ = advance(
        [0.3],
        [radius],
        [radius],
        steps=200000,
        dt=dt,
        gravity=-g,
        f0=f0,
        segs=segs,
        normals=normals,
        wall_mode=wall_mode,
        still_speed=1e-13 * g,
    )
    assert code == kernels.STILL
    assert y[0] == pytest.approx(h, rel=1e-10)
    if radius == 1.0:
        overlap = 1.0 - y[0]  # R = 1: h = R - delta
        assert overlap == pytest.approx(g / (f0 + g), rel=1e-9)
    assert x[0] == pytest.approx(0.3, abs=1e-12)


def _cluster():
    """Three overlapping droplets that stay in contact while they relax and fall."""
    x = np.array([0.0, 1.2, 0.6])
    y = np.array([0.0, 0.1, 1.0])
    r = np.array([1.0, 1.1, 0.9])
    return x, y, r


def _exact_solution(x, y, r, *, t_end, gravity, b, c, f0):
    """The model with all velocities solved simultaneously (no lag), by solve_ivp."""
    n = len(x)

    def rhs(_, state):
        px, py = state[:n], state[n:]
        dx = px[:, None] - px[None, :]
        dy = py[:, None] - py[None, :]
        d = np.hypot(dx, dy)
        s = r[:, None] + r[None, :]
        touching = (d < s) & ~np.eye(n, dtype=bool)
        coef = np.where(touching, f0 * (1 / np.where(touching, d, 1.0) - 1 / s), 0.0)
        fx = (coef * dx).sum(axis=1)
        fy = (coef * dy).sum(axis=1) + gravity * r**2
        # (c R_i^2 + b n_i) v_i - b sum_j v_j = F_i
        matrix = np.diag(c * r**2 + b * touching.sum(axis=1)) - b * touching
        return np.concatenate([np.linalg.solve(matrix, fx), np.linalg.solve(matrix, fy)])

    sol = solve_ivp(
        rhs, (0.0, t_end), np.concatenate([x, y]), method="DOP853", rtol=1e-13, atol=1e-14
    )
    return sol.y[:n, -1], sol.y[n:, -1]


def _errors(b, dts, t_end=1.2):
    x0, y0, r = _cluster()
    model = {"gravity": -0.2, "b": b, "c": 1.0, "f0": 1.0}
    ex, ey = _exact_solution(x0, y0, r, t_end=t_end, **model)
    errors = []
    for dt in dts:
        x, y, _, _, _, _ = advance(x0, y0, r, steps=round(t_end / dt), dt=dt, **model)
        # The three contacts stay open over the interval (no kink in the forces).
        assert np.all(
            np.hypot(x[:, None] - x, y[:, None] - y)[np.triu_indices(3, 1)]
            < (r[:, None] + r)[np.triu_indices(3, 1)]
        )
        errors.append(np.max(np.hypot(x - ex, y - ey)))
    return np.array(errors)


def test_rk4_is_fourth_order_without_pair_viscosity():
    errors = _errors(b=0.0, dts=[0.2, 0.1, 0.05])
    ratios = errors[:-1] / errors[1:]
    assert np.all((ratios > 14.0) & (ratios < 19.0)), ratios


def test_lagged_pair_viscosity_makes_the_scheme_first_order():
    # The neighbours' velocities come from the previous step, an O(dt) lag: halving dt
    # halves the error (instead of dividing it by 16).
    errors = _errors(b=1.0, dts=[0.1, 0.05, 0.025, 0.0125])
    ratios = errors[:-1] / errors[1:]
    assert np.all((ratios > 1.8) & (ratios < 2.2)), ratios


def test_normal_reading_does_not_push_a_droplet_below_the_exit_back_up():
    # A droplet whose centre is already below the exit line, touching the left exit corner
    # from below and inside the exit: only the corner can touch it. The normal reading
    # used to push it along the left wall's inward normal (up and right, vy > 0) back
    # into the hopper; below the exit line it must act like the corner reading (away
    # from the corner: down and right).
    hopper = Hopper(exit_width=1.8, wall_angle_deg=34.0, funnel_height=12.0)
    (xl, _), _ = hopper.exit_corners
    x, y, r = np.array([xl + 0.4]), np.array([-0.5]), np.array([1.0])
    segs, normals = hopper.segments, hopper.inward_normals
    zero = np.zeros(1)
    model = {"f0": 1.0, "gravity": -0.1, "b": 1.0, "c": 1.0}
    got = {
        mode: kernel_velocities(
            x, y, r, zero, zero, segs, normals, wall_mode=code, exit_y=hopper.exit_y, **model
        )
        for mode, code in (("corner", kernels.WALL_CORNER), ("normal", kernels.WALL_NORMAL))
    }
    assert got["corner"][1][0] < 0.0
    assert got["normal"][0][0] == pytest.approx(got["corner"][0][0], rel=1e-12)
    assert got["normal"][1][0] == pytest.approx(got["corner"][1][0], rel=1e-12)
    # Above the exit line the two readings do differ near the corner.
    y_up = np.array([0.3])
    above = [
        kernel_velocities(
            x, y_up, r, zero, zero, segs, normals, wall_mode=code, exit_y=hopper.exit_y, **model
        )
        for code in (kernels.WALL_CORNER, kernels.WALL_NORMAL)
    ]
    assert abs(above[0][1][0] - above[1][1][0]) > 0.1


def _rk4_amplification(z):
    return 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24


def test_stability_bound_is_where_rk4_stops_damping_the_wall_mode():
    # An isolated small droplet resting on a flat wall: the stiffest mode of the bound
    # (n = 0 contacts). Just below the bound a small displacement decays; just above it
    # grows, step after step (the amplification factor passes -1 at dt lam = 2.785).
    from clogkit.sim.model import RK4_STABILITY, stability_bound

    assert abs(_rk4_amplification(-RK4_STABILITY)) == pytest.approx(1.0, abs=1e-12)
    radius, g = 0.7, 1e-3
    bound = stability_bound([radius], f0=1.0, b=1.0, c=1.0, weight=g)
    h = 1.0 / (1.0 / radius + g * radius**2)  # where its weight holds it on the wall
    segs = np.array([[-20.0, 0.0, 20.0, 0.0]])
    normals = np.array([[0.0, 1.0]])
    amplitude = {}
    for factor in (0.95, 1.05):
        y = h + 1e-9
        for _ in range(60):
            _, (y,), _, _, _, _ = advance(
                [0.0],
                [y],
                [radius],
                steps=1,
                dt=factor * bound,
                gravity=-g,
                segs=segs,
                normals=normals,
            )
        amplitude[factor] = abs(y - h)
    assert amplitude[0.95] < 1e-9 * 0.5
    assert amplitude[1.05] > 1e-9 * 2.0


def test_stability_bound_is_set_by_small_droplets_at_low_g_and_large_ones_at_high_g():
    # On a wall under its own weight h = 1/(1/R + rho g R^2/F0): at low g the wall
    # stiffness F0/h^2 over the drag c R^2 falls with R, at high g it grows with R.
    from clogkit.sim.model import stability_bound

    model = {"f0": 1.0, "b": 1.0, "c": 1.0}
    low = [stability_bound([r], weight=1e-3, **model) for r in (0.7, 1.3)]
    high = [stability_bound([r], weight=10.0, **model) for r in (0.7, 1.3)]
    assert low[0] < low[1] and high[0] > high[1]
    assert stability_bound([0.7, 1.3], weight=1e-3, **model) == pytest.approx(low[0], rel=0.05)
    assert stability_bound([0.7, 1.3], weight=10.0, **model) == pytest.approx(high[1], rel=0.05)


def test_contacts_table_hands_the_kernels_writable_arrays(monkeypatch):
    """Read-only arrays (a DataFrame's columns) would make numba compile the force
    kernel once more; contacts_table copies them, and the contacts are the same."""
    import pandas as pd

    from clogkit.sim.run import contacts_table

    hopper = Hopper(exit_width=4.0, wall_angle_deg=34.0, funnel_height=10.0)
    final = pd.DataFrame({"x": [0.0, 0.9], "y": [5.0, 5.0], "r": [0.5, 0.5]})
    final["alive"] = True
    seen = []
    real = kernels.contact_forces

    def spy(*args):
        seen.extend(a.flags.writeable for a in args[:4])
        return real(*args)

    monkeypatch.setattr(kernels, "contact_forces", spy)
    cols = [final[c].to_numpy() for c in ("x", "y", "r", "alive")]
    assert not any(c.flags.writeable for c in cols)  # the premise: read-only views
    table = contacts_table(*cols, hopper, f0=1.0)
    assert seen == [True] * 4
    (pair,) = table[table["kind"] == "pair"].itertuples()
    assert pair.force == pytest.approx(1.0 - 0.9 / 1.0)
