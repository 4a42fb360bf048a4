"""Run the bubble-model hopper simulation: protocol, stop rules and outputs.

The protocol (the paper's Methods, "Simulations"):

1. Radii from a Gaussian (mean ``radius_mean``, sd ``radius_sd``, redrawn while <= 0).
2. Random sequential placement without overlap in the box above the funnel
   (area fraction :data:`clogkit.sim.model.PLACEMENT_PACKING`), zero velocities.
3. Gravity reversed (toward the lid) until the max speed falls below
   ``relax_speed * rho g / c``: the droplets pack against the lid and their overlaps
   relax.
4. Gravity toward the exit; time ``t`` starts at 0 here. Droplets wholly below the exit
   line (``y < -R_i``) are removed. The run ends as ``drained`` when none are left, as
   ``clogged`` when the max speed of the droplets left is below
   ``clog_speed * rho g / c`` (or, with ``stop="arch"``, when an arch spans the exit and
   moves slower than ``arch_speed * rho g / c``), and as ``unfinished`` when ``max_time``
   is reached first.

Every run checks the model's invariants after each kernel call (:func:`check_invariants`):
droplets leave only through the exit, and none sits beyond a wall. A run that breaks them
stops with :class:`InvariantError` (it never gives a trial row).

All numerics are in :mod:`clogkit.sim.kernels`; this module calls them in chunks of
steps and assembles the tables.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from clogkit.arch import find_arch
from clogkit.errors import ClogkitError, InputError
from clogkit.hopper import Hopper
from clogkit.sim import kernels
from clogkit.sim.model import CLOG_SPEED, PLACEMENT_PACKING, SimParams, draw_radii

#: Verlet skin, in units of radius_mean (a speed/memory trade-off, no physics).
SKIN = 0.3
#: Most steps per kernel call (sets how often the progress bar moves).
CHUNK_STEPS = 2000

TRIAL_FILE = "trial.json"
FINAL_FILE = "final.parquet"
CONTACTS_FILE = "contacts.parquet"
SPEEDS_FILE = "speeds.csv"
TRAJECTORY_FILE = "trajectory.parquet"

_WALL_MODES = {"corner": kernels.WALL_CORNER, "normal": kernels.WALL_NORMAL}


class InvariantError(ClogkitError):
    """A run broke the model's invariants (a droplet through a wall, or not leaving
    through the exit): its result would be wrong, so it has none."""


# -- initial state ----------------------------------------------------------------------
def initial_positions(
    r: np.ndarray, hopper: Hopper, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Random non-overlapping positions in the box above the funnel.

    Uniform candidates in the box (at least ``max(r)`` from its walls and lid) are
    accepted in turn when they overlap no droplet already placed.
    """
    segs = hopper.segments
    xl, xr = segs[0, 2], segs[1, 2]
    y0 = hopper.exit_y + hopper.funnel_height
    y1 = hopper.top_y
    margin = float(r.max())
    xmin, xmax, ymin, ymax = xl + margin, xr - margin, y0 + margin, y1 - margin
    n = len(r)
    for factor in (20, 200):
        count = factor * n + 100
        cand_x = rng.uniform(xmin, xmax, size=count)
        cand_y = rng.uniform(ymin, ymax, size=count)
        x, y, placed = kernels.place_sequentially(cand_x, cand_y, r, 0.0, xmin, xmax, ymin, ymax)
        if placed == n:
            return x, y
    raise RuntimeError(  # pragma: no cover - the box is sized for a dilute start
        f"could only place {placed} of {n} droplets in the start box"
    )


# -- result ---------------------------------------------------------------------------
@dataclass(frozen=True)
class SimResult:
    """Everything one run produced.

    Attributes
    ----------
    params : SimParams
    hopper : Hopper
    trial_row : dict
        The trials-contract row (see :func:`trial_row`).
    final : pandas.DataFrame
        One row per droplet: ``particle, x, y, r, vx, vy, in_hopper, in_arch`` (removed
        droplets keep the position at which they were removed; ``in_arch`` marks the
        lowest chain spanning the exit in the final state, if any).
    contacts : pandas.DataFrame
        Contacts of the final state: ``kind`` ("pair" | "wall"), ``i, j`` (j = -1 for a
        wall), ``wall`` (segment name or ""), ``x_i, y_i, x_j, y_j`` (the partner's centre
        or the wall's contact point), ``force`` (magnitude).
    speeds : pandas.DataFrame
        ``t, max_speed, mean_speed, n_left`` over the droplets still in the hopper,
        every ``params.speed_interval`` steps after gravity is switched on.
    trajectory : pandas.DataFrame or None
        Trajectory contract ``t, particle, x, y, vx, vy, r`` every
        ``params.trajectory_every`` steps (droplets still present only).
    info : dict
        Run details: relaxation time and steps, how it ended, the reason for the stop.
    """

    params: SimParams
    hopper: Hopper
    trial_row: dict
    final: pd.DataFrame
    contacts: pd.DataFrame
    speeds: pd.DataFrame
    trajectory: pd.DataFrame | None = None
    info: dict = field(default_factory=dict)

    def write(self, out_dir: str | os.PathLike, *, command: str | None = None) -> Path:
        """Write ``trial.json``, ``final.parquet``, ``contacts.parquet``, ``speeds.csv``
        and (when recorded) ``trajectory.parquet`` into ``out_dir``, each atomically.

        ``trial.json`` holds ``trial_row``, ``parameters`` (the :class:`SimParams`),
        ``hopper`` (the :class:`Hopper`), ``run`` (``info``) and ``provenance``.
        """
        from clogkit.io.atomic import atomic_write_json, provenance
        from clogkit.tables import write_table

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        parameters = self.params.to_dict()
        write_table(self.final, out / FINAL_FILE, parameters=parameters, command=command)
        write_table(self.contacts, out / CONTACTS_FILE, parameters=parameters, command=command)
        write_table(self.speeds, out / SPEEDS_FILE, parameters=parameters, command=command)
        if self.trajectory is not None:
            write_table(
                self.trajectory,
                out / TRAJECTORY_FILE,
                kind="trajectory",
                parameters=parameters,
                command=command,
            )
        atomic_write_json(
            out / TRIAL_FILE,
            {
                "trial_row": self.trial_row,
                "parameters": parameters,
                "hopper": self.hopper.to_dict(),
                "run": self.info,
                "provenance": provenance(parameters, command=command),
            },
        )
        return out


def load_run(run_dir: str | os.PathLike) -> SimResult:
    """Read a run written by :meth:`SimResult.write` back into a :class:`SimResult`."""
    from clogkit.tables import read_table

    run_dir = Path(run_dir)
    path = run_dir / TRIAL_FILE
    if not path.exists():
        raise InputError(path, "no such file (not a clogkit simulation run folder?)")
    try:
        meta = json.loads(path.read_text())
        params = SimParams.from_dict(meta["parameters"])
        hopper = Hopper(**meta["hopper"])
        row = meta["trial_row"]
    except (ValueError, KeyError, TypeError) as exc:
        raise InputError(path, f"not a clogkit simulation record ({exc})") from None
    trajectory_path = run_dir / TRAJECTORY_FILE
    trajectory = (
        read_table(trajectory_path, kind="trajectory") if trajectory_path.exists() else None
    )
    contacts = read_table(run_dir / CONTACTS_FILE)
    contacts["wall"] = contacts["wall"].fillna("")
    return SimResult(
        params=params,
        hopper=hopper,
        trial_row=row,
        final=read_table(run_dir / FINAL_FILE),
        contacts=contacts,
        speeds=read_table(run_dir / SPEEDS_FILE),
        trajectory=trajectory,
        info=meta.get("run", {}),
    )


# -- outputs --------------------------------------------------------------------------
def trial_value(trial: dict, key: str):
    """``key`` from trial.json: top level, then the ``trial_row`` (or ``trial``) dict."""
    if trial.get(key) is not None:
        return trial[key]
    for section in ("trial_row", "trial"):
        if isinstance(trial.get(section), dict) and trial[section].get(key) is not None:
            return trial[section][key]
    return None


def run_reference(trial: dict) -> tuple[float | None, float | None]:
    """Weight of a droplet of the mean size, and the clog-criterion speed, of a run.

    From the run's ``parameters`` (the simulator's SimParams: ``g, rho, c, radius_mean,
    clog_speed``) when trial.json has them: weight ρ g ⟨R⟩², clog speed
    ``clog_speed`` · ρ g / c, both in the model's own units (those of contacts.force, which
    already include F0). Otherwise from the trial row's ``g_over_f0`` and ``f0`` with
    ρ = c = ⟨R⟩ = 1: weight g/F0 · F0, clog speed 1e-10 g. ``(None, None)`` if neither.

    Parameters
    ----------
    trial : dict
        The parsed trial.json.

    Returns
    -------
    weight, clog_speed : float or None
    """
    params = trial.get("parameters")
    if isinstance(params, dict) and params.get("g") is not None:
        g = float(params["g"])
        rho = float(params.get("rho", 1.0))
        c = float(params.get("c", 1.0))
        radius = float(params.get("radius_mean", 1.0))
        factor = float(params.get("clog_speed", CLOG_SPEED))
        return rho * g * radius**2, factor * rho * g / c
    g_over_f0 = trial_value(trial, "g_over_f0")
    if g_over_f0 is None:
        return None, None
    f0 = trial_value(trial, "f0")
    g = float(g_over_f0) * (1.0 if f0 is None else float(f0))
    return g, CLOG_SPEED * g


def contacts_table(
    x: np.ndarray,
    y: np.ndarray,
    r: np.ndarray,
    alive: np.ndarray,
    hopper: Hopper,
    *,
    f0: float,
    wall_force: str = "corner",
) -> pd.DataFrame:
    """Contacts of a configuration and their force magnitudes (see :class:`SimResult`)."""
    # writable copies: numba compiles again for read-only arrays (docs/architecture.md)
    x, y, r = (np.array(a, dtype=np.float64) for a in (x, y, r))
    pairs, walls = kernels.contact_forces(
        x,
        y,
        r,
        np.array(alive, dtype=bool),
        hopper.segments,
        hopper.inward_normals,
        _WALL_MODES[wall_force],
        float(hopper.exit_y),
        f0,
    )
    names = np.asarray(hopper.segment_names, dtype=object)
    pi = pairs[:, 0].astype(np.int64)
    pj = pairs[:, 1].astype(np.int64)
    wi = walls[:, 0].astype(np.int64)
    wk = walls[:, 1].astype(np.int64)
    pair_df = pd.DataFrame(
        {
            "kind": "pair",
            "i": pi,
            "j": pj,
            "wall": "",
            "x_i": x[pi],
            "y_i": y[pi],
            "x_j": x[pj],
            "y_j": y[pj],
            "force": pairs[:, 4],
        }
    )
    wall_df = pd.DataFrame(
        {
            "kind": "wall",
            "i": wi,
            "j": np.full(len(wi), -1, dtype=np.int64),
            "wall": names[wk],
            "x_i": x[wi],
            "y_i": y[wi],
            "x_j": walls[:, 2],
            "y_j": walls[:, 3],
            "force": walls[:, 6],
        }
    )
    frames = [df for df in (pair_df, wall_df) if len(df)]
    if not frames:
        return pair_df.astype({"kind": object, "wall": object})
    out = pd.concat(frames, ignore_index=True)
    return out.astype({"kind": object, "wall": object})


def trial_row(
    params: SimParams,
    hopper: Hopper,
    r: np.ndarray,
    *,
    outcome: str,
    n_remaining: int,
    arch_size: int | None,
    t_end: float,
    steps: int,
    relaxed: bool | None = None,
) -> dict:
    """The trials-contract row of a run (plus ``g_over_f0, f0, seed, dt, steps,
    wall_force, stop, relaxed``). ``d`` and ``d_std`` are of the realised radii;
    ``w_over_d`` is the requested exit width over the nominal ``2 radius_mean``;
    ``g_over_f0`` is the model's control parameter ``rho g <R>^2 / F0``; ``relaxed``
    says whether the reversed-gravity relaxation converged before its time cap (a run
    that starts unrelaxed starts from another state than the protocol's)."""
    clogged = {"clogged": True, "drained": False}.get(outcome)
    return {
        "trial": f"sim-g{params.g_over_f0:g}-w{params.w_over_d:g}-s{params.seed}",
        "source": "bubble-model",
        "kind": "simulation",
        "material": "bubble-model",
        "outcome": outcome,
        "n_initial": int(params.n),
        "n_remaining": int(n_remaining),
        "clogged": clogged,
        "arch_size": None if arch_size is None else int(arch_size),
        "t_end": float(t_end),
        "d": float(2.0 * r.mean()),
        "d_std": float(2.0 * r.std()),
        "w": float(hopper.exit_width),
        "w_over_d": float(params.w_over_d),
        "hopper_angle_deg": float(hopper.mean_angle_deg),
        "length_unit": "R",
        "g_over_f0": float(params.g_over_f0),
        "f0": float(params.f0),
        "seed": int(params.seed),
        "dt": float(params.time_step),
        "steps": int(steps),
        "wall_force": params.wall_force,
        "stop": params.stop,
        "relaxed": None if relaxed is None else bool(relaxed),
    }


# -- invariants -----------------------------------------------------------------------
def check_invariants(
    x: np.ndarray,
    y: np.ndarray,
    r: np.ndarray,
    alive: np.ndarray,
    left: np.ndarray,
    hopper: Hopper,
) -> tuple[int, str] | None:
    """The first droplet that breaks the model's invariants, and how; None if none does.

    * A droplet still in the hopper whose centre lies above the exit line must be inside
      the chamber: on the inward side of every wall segment's line (the chamber is
      convex) and below the lid. Its position must be finite.
    * A droplet that has left (``left``: removed since the last check) must have left
      through the exit: its centre, where it was removed (``R_i`` below the exit line),
      lies within ``R_i`` of the exit's span.

    Parameters
    ----------
    x, y, r : ndarray (N,)
    alive : ndarray of bool (N,)
        Droplets still in the hopper.
    left : ndarray of bool (N,)
        Droplets removed since the last check.
    hopper : Hopper
        The whole chamber (every wall, whatever exerted forces).

    Returns
    -------
    (int, str) or None
        Droplet index and a description of what it did.
    """
    idx = np.flatnonzero(alive)
    bad = ~(np.isfinite(x[idx]) & np.isfinite(y[idx]))
    if bad.any():
        i = int(idx[np.argmax(bad)])
        return i, f"has a non-finite position ({x[i]:g}, {y[i]:g})"
    above = idx[y[idx] > hopper.exit_y]
    if len(above):
        segs = hopper.segments
        normals = hopper.inward_normals
        side = (x[above, None] - segs[None, :, 0]) * normals[None, :, 0] + (
            y[above, None] - segs[None, :, 1]
        ) * normals[None, :, 1]
        outside = (side <= 0.0).any(axis=1)
        if outside.any():
            row = int(np.argmax(outside))
            i = int(above[row])
            wall = hopper.segment_names[int(np.argmax(side[row] <= 0.0))]
            return i, f"sits beyond the {wall} at ({x[i]:.4g}, {y[i]:.4g})"
    gone = np.flatnonzero(left)
    if len(gone):
        (xl, _), (xr, _) = hopper.exit_corners
        off = (x[gone] < xl - r[gone]) | (x[gone] > xr + r[gone]) | ~np.isfinite(x[gone])
        if off.any():
            i = int(gone[np.argmax(off)])
            return i, (
                f"left the hopper outside the exit, at ({x[i]:.4g}, {y[i]:.4g}) with the "
                f"exit between x = {xl:.4g} and {xr:.4g}"
            )
    return None


def _enforce(state, hopper, alive_before, params, *, t, phase):
    """Raise :class:`InvariantError` if the state breaks :func:`check_invariants`."""
    broken = check_invariants(
        state.x, state.y, state.r, state.alive, alive_before & ~state.alive, hopper
    )
    if broken is None:
        return
    i, what = broken
    raise InvariantError(
        f"simulation stopped ({phase}, t = {t:.4g}): droplet {i} (R = {state.r[i]:.3g}) "
        f"{what}; the integration broke the walls, so no result is given. Reduce dt "
        f"(now {params.time_step:g}; stability bound {params.dt_bound:.3g}) or g "
        f"(rho g <R>^2 / F0 = {params.g_over_f0:g})"
    )


# -- the run --------------------------------------------------------------------------
class _State:
    """Arrays of a run in progress (positions, radii, previous velocities, alive)."""

    def __init__(self, x, y, r):
        self.x = np.ascontiguousarray(x, dtype=np.float64)
        self.y = np.ascontiguousarray(y, dtype=np.float64)
        self.r = np.ascontiguousarray(r, dtype=np.float64)
        self.vx = np.zeros_like(self.x)
        self.vy = np.zeros_like(self.x)
        self.alive = np.ones(len(self.x), dtype=np.bool_)


def _advance(state, params, hopper, *, gravity, remove, n_steps, still_speed, step0, speed_every):
    """One kernel call; returns (code, steps, speed-log rows, max speed).

    ``hopper`` gives the walls that exert forces (the invariants are checked against the
    whole chamber by the caller)."""
    log = np.empty((n_steps // speed_every + 2, 4))
    code, steps, n_logged, max_speed, _ = kernels.advance(
        state.x,
        state.y,
        state.r,
        state.vx,
        state.vy,
        state.alive,
        hopper.segments,
        hopper.inward_normals,
        _WALL_MODES[params.wall_force],
        float(params.f0),
        float(gravity),
        float(params.b),
        float(params.c),
        float(params.time_step),
        float(hopper.exit_y),
        bool(remove),
        int(n_steps),
        float(still_speed),
        SKIN * params.radius_mean,
        int(speed_every),
        int(step0),
        log,
    )
    return code, steps, log[:n_logged], max_speed


def _snapshot(state, t):
    """The droplets still present at time ``t``: one array per trajectory column, in the
    order of the contract's (:data:`clogkit.tables.TRAJECTORY`)."""
    idx = np.flatnonzero(state.alive)
    return (
        np.full(len(idx), t),
        idx.astype(np.int64),
        state.x[idx],
        state.y[idx],
        state.vx[idx],
        state.vy[idx],
        state.r[idx],
    )


def _trajectory_table(frames) -> pd.DataFrame:
    """The snapshots as one table (built once: a table per snapshot cost more than the run)."""
    from clogkit.tables import columns

    return pd.DataFrame(
        {
            name: np.concatenate([f[i] for f in frames])
            for i, name in enumerate(columns("trajectory"))
        }
    )


def _speed_row(state, t):
    idx = np.flatnonzero(state.alive)
    speed = np.hypot(state.vx[idx], state.vy[idx])
    if len(idx) == 0:
        return [t, 0.0, 0.0, 0]
    return [t, float(speed.max()), float(speed.mean()), len(idx)]


def _without(hopper: Hopper, walls: tuple[str, ...]) -> _Walls:
    unknown = sorted(set(walls) - set(hopper.segment_names))
    if unknown:
        raise ValueError(f"no wall(s) {', '.join(unknown)} in {hopper.segment_names}")
    keep = np.array([name not in walls for name in hopper.segment_names])
    return _Walls(
        np.ascontiguousarray(hopper.segments[keep]),
        np.ascontiguousarray(hopper.inward_normals[keep]),
        hopper.exit_y,
    )


@dataclass(frozen=True)
class _Walls:
    """The wall segments that exert forces (all of the hopper's, but for the test hook)."""

    segments: np.ndarray
    inward_normals: np.ndarray
    exit_y: float


def run_simulation(
    params: SimParams,
    *,
    progress: bool = False,
    on_progress=None,
    _without_walls: tuple[str, ...] = (),
) -> SimResult:
    """Run one bubble-model hopper simulation with the paper's protocol.

    Parameters
    ----------
    params : SimParams
    progress : bool
        Show a progress bar on stderr (droplets drained; off when stderr is not a
        terminal).
    on_progress : callable, optional
        ``on_progress(t, n_left)`` after every chunk of steps of the draining phase:
        the simulated time and the droplets still in the hopper (for progress lines in
        a log file, see :class:`clogkit.progress.Progress`).
    _without_walls : tuple of str
        Test hook: these segments of the hopper (``"left_wall"``, ...) exert no force,
        while the invariants are still checked against the whole chamber; a run with a
        wall missing must stop with :class:`InvariantError`.

    Returns
    -------
    SimResult

    Raises
    ------
    InvariantError
        If a droplet went through a wall or left the hopper other than through the exit.

    Examples
    --------
    >>> res = run_simulation(SimParams(g=0.1, w_over_d=4.0, n=30, seed=1))
    >>> res.trial_row["outcome"], res.trial_row["n_remaining"]
    ('drained', 0)
    """
    hopper, walls, state = _set_up(params, tuple(_without_walls))
    relax_steps, relaxed = _relax(state, params, hopper, walls)
    drained = _drain(state, params, hopper, walls, progress=progress, on_progress=on_progress)
    return _assemble(params, hopper, state, drained, relax_steps=relax_steps, relaxed=relaxed)


def _set_up(params: SimParams, without_walls: tuple[str, ...]):
    """Protocol steps 1-2: the hopper, the walls that push, radii and placement."""
    hopper = params.hopper()
    walls = _without(hopper, without_walls)
    rng = np.random.default_rng(params.seed)
    # the same draws as params.radii() (the first of the run's random stream)
    r = draw_radii(params.n, params.radius_mean, params.radius_sd, rng)
    x, y = initial_positions(r, hopper, rng)
    return hopper, walls, _State(x, y, r)


def _relax(state: _State, params: SimParams, hopper: Hopper, walls) -> tuple[int, bool]:
    """Protocol step 3: gravity reversed, the droplets pack against the lid.

    Returns the steps taken and whether the speed fell below the relaxation threshold
    (else the relaxation time ran out)."""
    dt = params.time_step
    v_terminal = params.terminal_speed
    rise = hopper.funnel_height + hopper.box_height
    relax_max_time = (
        params.relax_max_time if params.relax_max_time is not None else 20.0 * rise / v_terminal
    )
    relax_max_steps = max(1, math.ceil(relax_max_time / dt - 1e-9))
    relax_steps = 0
    while relax_steps < relax_max_steps:
        n_steps = min(CHUNK_STEPS * 10, relax_max_steps - relax_steps)
        code, steps, _, _ = _advance(
            state,
            params,
            walls,
            gravity=+params.rho * params.g,
            remove=False,
            n_steps=n_steps,
            still_speed=params.relax_speed * v_terminal,
            step0=relax_steps,
            speed_every=n_steps + 1,
        )
        relax_steps += steps
        _enforce(state, hopper, state.alive, params, t=relax_steps * dt, phase="relaxation")
        if code == kernels.STILL:
            return relax_steps, True
    return relax_steps, False


@dataclass
class _Drained:
    """What the draining phase leaves for the tables: its end and its time series."""

    step: int
    outcome: str
    reason: str
    speed_rows: list
    frames: list


def _arch_stopped(state: _State, params: SimParams, hopper: Hopper) -> bool:
    """The ``stop="arch"`` rule: an arch spans the exit and its fastest member moves
    slower than ``arch_speed * rho g / c``."""
    idx = np.flatnonzero(state.alive)
    chain = find_arch(state.x[idx], state.y[idx], state.r[idx], hopper)
    if not len(chain):
        return False
    members = idx[chain]
    arch_speed = np.hypot(state.vx[members], state.vy[members]).max()
    return arch_speed < params.arch_speed * params.terminal_speed


def _drain(state: _State, params: SimParams, hopper: Hopper, walls, *, progress, on_progress):
    """Protocol step 4: gravity toward the exit until the run drains, clogs or runs out
    of time; the speed log and trajectory frames on the way."""
    from tqdm import tqdm

    dt = params.time_step
    v_terminal = params.terminal_speed
    max_steps = math.ceil(params.max_time / dt - 1e-9) if params.max_time is not None else None
    speed_every = params.speed_interval
    traj_every = params.trajectory_every
    check_every = None
    if params.stop == "arch":
        check_every = min(1000, max(10, math.ceil(params.radius_mean / (v_terminal * dt))))
    speed_rows = [_speed_row(state, 0.0)]
    frames = [_snapshot(state, 0.0)] if traj_every else []
    last_frame_step = 0
    step = 0
    outcome = "unfinished"
    reason = "max_time"
    bar = tqdm(
        total=params.n,
        unit="droplet",
        desc="draining",
        disable=None if progress else True,
        leave=False,
    )
    n_left = params.n
    try:
        while max_steps is None or step < max_steps:
            target = step + CHUNK_STEPS
            for every in (traj_every, check_every):
                if every:
                    target = min(target, (step // every + 1) * every)
            if max_steps is not None:
                target = min(target, max_steps)
            alive_before = state.alive.copy()
            code, steps, log, _ = _advance(
                state,
                params,
                walls,
                gravity=-params.rho * params.g,
                remove=True,
                n_steps=target - step,
                still_speed=params.clog_speed * v_terminal,
                step0=step,
                speed_every=speed_every,
            )
            step += steps
            _enforce(state, hopper, alive_before, params, t=step * dt, phase="draining")
            speed_rows.extend(log.tolist())
            now_left = int(state.alive.sum())
            bar.update(n_left - now_left)
            n_left = now_left
            bar.set_postfix(t=f"{step * dt:.4g}", refresh=False)
            if on_progress is not None:
                on_progress(step * dt, n_left)
            if traj_every and step % traj_every == 0:
                frames.append(_snapshot(state, step * dt))
                last_frame_step = step
            if code == kernels.EMPTY:
                outcome, reason = "drained", "empty"
                break
            if code == kernels.STILL:
                outcome, reason = "clogged", "exact"
                break
            if check_every and step % check_every == 0 and _arch_stopped(state, params, hopper):
                outcome, reason = "clogged", "arch"
                break
    finally:
        bar.close()
    if traj_every and last_frame_step != step:
        frames.append(_snapshot(state, step * dt))
    if not speed_rows or speed_rows[-1][0] != step * dt:
        speed_rows.append(_speed_row(state, step * dt))
    return _Drained(
        step=step, outcome=outcome, reason=reason, speed_rows=speed_rows, frames=frames
    )


def _assemble(
    params: SimParams,
    hopper: Hopper,
    state: _State,
    drained: _Drained,
    *,
    relax_steps: int,
    relaxed: bool,
) -> SimResult:
    """The run's tables: the final arch, trial row, final state, contacts, speeds,
    trajectory and the run's notes."""
    dt = params.time_step
    step, outcome = drained.step, drained.outcome
    idx = np.flatnonzero(state.alive)
    chain = find_arch(state.x[idx], state.y[idx], state.r[idx], hopper) if len(idx) else idx
    in_arch = np.zeros(params.n, dtype=bool)
    in_arch[idx[chain]] = True
    arch_size = {"clogged": len(chain), "drained": 0}.get(outcome)
    row = trial_row(
        params,
        hopper,
        state.r,
        outcome=outcome,
        n_remaining=len(idx),
        arch_size=arch_size,
        t_end=step * dt,
        steps=step,
        relaxed=relaxed,
    )
    final = pd.DataFrame(
        {
            "particle": np.arange(params.n, dtype=np.int64),
            "x": state.x,
            "y": state.y,
            "r": state.r,
            "vx": state.vx,
            "vy": state.vy,
            "in_hopper": state.alive.copy(),
            "in_arch": in_arch,
        }
    )
    contacts = contacts_table(
        state.x, state.y, state.r, state.alive, hopper, f0=params.f0, wall_force=params.wall_force
    )
    speeds = pd.DataFrame(drained.speed_rows, columns=["t", "max_speed", "mean_speed", "n_left"])
    speeds["n_left"] = speeds["n_left"].astype(np.int64)
    trajectory = _trajectory_table(drained.frames) if params.trajectory_every else None
    info = {
        "relax_steps": int(relax_steps),
        "relax_time": float(relax_steps * dt),
        "relaxed": bool(relaxed),
        "stop_reason": drained.reason,
        "arch": [int(i) for i in idx[chain]],
        "placement_packing": PLACEMENT_PACKING,
        "skin": SKIN * params.radius_mean,
    }
    return SimResult(
        params=params,
        hopper=hopper,
        trial_row=row,
        final=final,
        contacts=contacts,
        speeds=speeds,
        trajectory=trajectory,
        info=info,
    )
