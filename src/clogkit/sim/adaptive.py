"""Adaptive sweeps: place each batch of runs where it pins the sigmoid centre best.

A fixed sweep spends most of its runs where P_clog is 0 or 1 and tells little about the
centre ``a`` (w/d at P_clog = 1/2). An adaptive sweep at one gravity works in batches:

1. **Bracket.** While no sigmoid can be fitted (no trials, all clogged, all drained, or
   the outcomes separated), the next batch goes to the grid point nearest the prior
   centre, then outward in steps that double (all clogged: to larger w/d; all drained:
   to smaller), then to the middle of the gap between the largest clogged and the
   smallest drained w/d (half each side when no grid point lies between them).
2. **Pin the centre.** Once the outcomes overlap, the binomial maximum-likelihood fit
   gives (a, b) (:func:`clogkit.analysis.sigmoid.fit_sigmoid_mle`). Each run of the next
   batch is placed, one after the other, at the grid point that most reduces the
   asymptotic variance of â with b a nuisance parameter, ``[(I + i(x))^{-1}]_aa``,
   where ``I`` is the Fisher information of the runs so far (and of the batch's runs
   already placed) at the current fit and ``i(x)`` that of one run at w/d = x
   (sequential c-optimal design). For this sigmoid one run at x carries
   ``P(1 − P)/b² · [[1, z], [z, z²]]``, ``z = (x − a)/b``: most about ``a`` at the
   centre, about ``b`` on the flanks, and the rule trades them off so that ``b``'s
   uncertainty does not inflate ``a``'s.
3. **Stop** after the first complete batch whose profile-likelihood 95 % interval of
   ``a`` has half-width ``max(a − a_lo, a_hi − a) <= target_ci`` (or at ``max_runs``).

Guarantees, as for the fixed sweep (:mod:`clogkit.sim.sweep`):

* **The same runs as a fixed sweep.** A batch run is (w/d on the grid, run index k at
  that w/d, counting up from 0); its seed is :func:`~clogkit.sim.sweep.run_seed` of
  (sweep seed, g, F0, w/d, k) and it is run by :func:`~clogkit.sim.sweep.run_one`, so its
  row is the row a fixed sweep with the same seed, N and options records for that run.
* **Worker-count independent.** A batch is planned from complete batches only, and is
  recorded (``adaptive.json``) before it runs; the rows are kept sorted by (w/d, run).
  1 worker or 8 give identical files.
* **Resumable.** ``trials.csv`` is rewritten atomically after each run; a rerun finishes
  the recorded pending batch first, then plans on, so an interrupted sweep ends exactly
  as an uninterrupted one. ``target_ci`` and ``max_runs`` are stopping rules, not part
  of the sweep's identity: rerunning with a smaller ``target_ci`` continues the same
  sequence of batches.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from clogkit import tables
from clogkit.errors import FitError, InputError, ParameterError
from clogkit.io.atomic import (
    atomic_write_json,
    provenance,
    remove_stale_partials,
    to_jsonable,
)
from clogkit.sim.model import sim_default
from clogkit.sim.sweep import RUN_KEY, TRIALS_FILE, SweepTask, run_one

#: The adaptive sweep's record: its spec, provenance and every batch planned.
ADAPTIVE_FILE = "adaptive.json"
_DECIMALS = 10


@dataclass(frozen=True)
class AdaptiveSpec:
    """What defines an adaptive sweep (the sequence of batches it runs).

    Parameters
    ----------
    g : float
        Gravity; with ``f0`` it gives g/F0.
    grid : tuple of float
        The w/d values runs may be placed at (ascending); use the fixed sweep's grid to
        share its runs.
    start : float
        Prior guess of the centre: the first batch goes to the grid point nearest it.
    batch : int
        Runs per batch (the unit of planning; independent of the number of workers).
    f0, n, seed, sim
        As :class:`clogkit.sim.sweep.SweepSpec`.
    level : float
        Confidence level of the centre's interval used by the stopping rule.
    """

    g: float
    grid: tuple[float, ...]
    start: float
    batch: int = 4
    f0: float = sim_default("f0")
    n: int = sim_default("n")
    seed: int = 0
    sim: dict = field(default_factory=dict)
    level: float = 0.95

    def __post_init__(self):
        grid = tuple(sorted(round(float(v), _DECIMALS) for v in self.grid))
        object.__setattr__(self, "grid", grid)
        object.__setattr__(self, "g", float(self.g))
        object.__setattr__(self, "start", float(self.start))
        if not self.g > 0 or not self.f0 > 0:
            raise ParameterError(f"g and F0 must be positive, got g={self.g}, F0={self.f0}")
        if len(grid) < 3 or len(set(grid)) != len(grid) or not grid[0] > 0:
            raise ParameterError(
                "an adaptive sweep needs a grid of at least 3 distinct positive w/d values, "
                f"got {list(grid)}"
            )
        if not grid[0] <= self.start <= grid[-1]:
            raise ParameterError(
                f"start {self.start:g} (the prior centre) lies outside the w/d grid "
                f"{grid[0]:g} .. {grid[-1]:g}"
            )
        if self.batch < 1:
            raise ParameterError(f"batch must be >= 1, got {self.batch}")
        if self.n < 1:
            raise ParameterError(f"n must be >= 1, got {self.n}")
        if not 0.0 < self.level < 1.0:
            raise ParameterError(f"level must be in (0, 1), got {self.level}")

    @property
    def g_over_f0(self) -> float:
        return self.g / self.f0

    def to_dict(self) -> dict:
        return to_jsonable(asdict(self))

    @classmethod
    def from_dict(cls, d: dict) -> AdaptiveSpec:
        return cls(
            g=float(d["g"]),
            grid=tuple(d["grid"]),
            start=float(d["start"]),
            batch=int(d["batch"]),
            f0=float(d["f0"]),
            n=int(d["n"]),
            seed=int(d["seed"]),
            sim=dict(d.get("sim") or {}),
            level=float(d["level"]),
        )

    def task(self, w_over_d: float, run: int) -> SweepTask:
        """The task of run ``run`` at ``w_over_d``: what :func:`run_one` takes."""
        return SweepTask.of(
            g=self.g,
            f0=self.f0,
            w_over_d=round(float(w_over_d), _DECIMALS),
            run=run,
            n=self.n,
            seed=self.seed,
            sim=self.sim,
        )


# -- design ---------------------------------------------------------------------------


def counts_at(rows: pd.DataFrame, grid) -> tuple[np.ndarray, np.ndarray]:
    """Finished runs and clogged runs per grid point (drained/clogged outcomes only)."""
    grid = np.asarray(grid, dtype=float)
    n = np.zeros(grid.size)
    k = np.zeros(grid.size)
    if len(rows):
        done = rows[rows["outcome"].astype(str).isin(("drained", "clogged"))]
        index = np.searchsorted(grid, np.round(done["w_over_d"].to_numpy(float), _DECIMALS))
        clogged = (done["outcome"].astype(str) == "clogged").to_numpy()
        np.add.at(n, index, 1.0)
        np.add.at(k, index, clogged.astype(float))
    return n, k


def run_information(x, a: float, b: float) -> np.ndarray:
    """Fisher information about (a, b) of one run at w/d = x, shape (..., 2, 2).

    For P = 1/(1 + exp((x − a)/b)): ``P(1 − P)/b² · [[1, z], [z, z²]]``, z = (x − a)/b.
    """
    x = np.asarray(x, dtype=float)
    z = (x - a) / b
    p = 1.0 / (1.0 + np.exp(np.clip(z, -700, 700)))
    w = p * (1.0 - p) / (b * b)
    out = np.empty((*x.shape, 2, 2))
    out[..., 0, 0] = w
    out[..., 0, 1] = out[..., 1, 0] = w * z
    out[..., 1, 1] = w * z * z
    return out


def _centre_variance(info: np.ndarray) -> np.ndarray:
    """[I^{-1}]_aa for a stack of 2×2 information matrices (inf where singular)."""
    det = info[..., 0, 0] * info[..., 1, 1] - info[..., 0, 1] ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        var = np.where(det > 1e-300, info[..., 1, 1] / det, np.inf)
    return var


def place_runs(grid, n, a: float, b: float, count: int) -> list[float]:
    """Greedy c-optimal placement of ``count`` runs for the centre ``a`` (ties: smaller w/d).

    Parameters
    ----------
    grid : array_like
        Candidate w/d values.
    n : array_like
        Finished runs already at each grid point.
    a, b : float
        The current fit.
    count : int
        Runs to place.
    """
    grid = np.asarray(grid, dtype=float)
    per_run = run_information(grid, a, b)
    info = (np.asarray(n, dtype=float)[:, None, None] * per_run).sum(axis=0)
    # A little prior information keeps the first choices defined when I is singular.
    info = info + 1e-9 * np.eye(2)
    chosen = []
    for _ in range(count):
        var = _centre_variance(info[None, :, :] + per_run)
        best = int(np.argmin(var))  # first minimum: the smallest such w/d
        chosen.append(float(grid[best]))
        info = info + per_run[best]
    return chosen


def _nearest(grid: np.ndarray, x: float) -> int:
    return int(np.argmin(np.abs(grid - x) + 1e-12 * np.arange(grid.size)))


def _bracket(spec: AdaptiveSpec, n: np.ndarray, k: np.ndarray, reason: str) -> list[float]:
    """Where the next batch goes while no sigmoid can be fitted (see module docs)."""
    grid = np.asarray(spec.grid)
    step = float(np.min(np.diff(grid)))
    tried = n > 0
    if not tried.any():
        return [float(grid[_nearest(grid, spec.start)])] * spec.batch
    clogs = k > 0
    drains = (n - k) > 0
    # How far out to jump: double the tried span each time, at least two grid steps.
    span = max(float(grid[tried].max() - grid[tried].min()), step)
    if not drains.any():  # every run clogged: the centre is at larger w/d
        target = grid[tried].max() + 2.0 * span
    elif not clogs.any():  # every run drained: the centre is at smaller w/d
        target = grid[tried].min() - 2.0 * span
    else:
        last_clog = float(grid[clogs].max())
        first_drain = float(grid[drains].min())
        if last_clog < first_drain:
            inside = (grid > last_clog) & (grid < first_drain)
            if inside.any():
                target = 0.5 * (last_clog + first_drain)
            else:
                half = spec.batch // 2
                return [last_clog] * (spec.batch - half) + [first_drain] * half
        else:
            # both outcomes at one w/d only, or P rising: runs on both sides of the middle
            middle = 0.5 * (last_clog + first_drain)
            i = _nearest(grid, middle)
            lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
            half = spec.batch // 2
            return [float(lo)] * (spec.batch - half) + [float(hi)] * half
    target = float(np.clip(target, grid[0], grid[-1]))
    point = float(grid[_nearest(grid, target)])
    if not (n[grid == point] == 0).all() and (point in (grid[0], grid[-1])):
        # the grid's end is reached and already tried: say why the sweep cannot go on
        raise FitError(
            f"{reason}; the grid ends at w/d {grid[0]:g} .. {grid[-1]:g}: "
            "extend the grid (w_over_d=START:STOP:STEP) to bracket the centre"
        )
    return [point] * spec.batch


def fit_centre(rows: pd.DataFrame, spec: AdaptiveSpec):
    """The maximum-likelihood fit with profile intervals of the runs so far, or None."""
    from clogkit.analysis.sigmoid import fit_sigmoid_mle

    n, k = counts_at(rows, spec.grid)
    keep = n > 0
    if not keep.any():
        return None, "no runs yet"
    try:
        return fit_sigmoid_mle(np.asarray(spec.grid)[keep], n[keep], k[keep], level=spec.level), ""
    except FitError as exc:
        return None, str(exc)


def half_width(fit) -> float:
    """The centre's interval half-width ``max(a − a_lo, a_hi − a)`` (inf if unbounded)."""
    if fit is None:
        return math.inf
    return float(max(fit.a - fit.a_lo, fit.a_hi - fit.a))


def plan_batch(rows: pd.DataFrame, spec: AdaptiveSpec) -> list[tuple[float, int]]:
    """The next batch, as (w/d, run index) pairs, from the complete runs in ``rows``.

    Run indices continue from the runs already planned at each w/d (``rows``).
    """
    n, k = counts_at(rows, spec.grid)
    fit, reason = fit_centre(rows, spec)
    if fit is None:
        widths = _bracket(spec, n, k, reason)
    else:
        grid = np.asarray(spec.grid)
        step = float(np.min(np.diff(grid)))
        # A fit narrower than half a grid step (nearly separated outcomes) would put the
        # whole batch at one point; the design uses at least that width.
        widths = place_runs(grid, n, fit.a, max(fit.b, 0.5 * step), spec.batch)
    used: dict[float, int] = {}
    if len(rows):
        for w, run in rows[["w_over_d", "run"]].itertuples(index=False):
            w = round(float(w), _DECIMALS)
            used[w] = max(used.get(w, 0), int(run) + 1)
    batch = []
    for w in widths:
        w = round(float(w), _DECIMALS)
        run = used.get(w, 0)
        used[w] = run + 1
        batch.append((w, run))
    return batch


# -- running --------------------------------------------------------------------------


@dataclass
class AdaptiveReport:
    """What a call of :func:`run_adaptive` did and where the fit stands."""

    runs: int
    completed: int
    batches: int
    stopped: str
    a: float = math.nan
    a_lo: float = math.nan
    a_hi: float = math.nan
    b: float = math.nan
    half_width: float = math.inf
    failed: list = field(default_factory=list)
    wall_s: float = 0.0

    @property
    def ok(self) -> bool:
        return not self.failed


class ReplayRunner:
    """Run a task by looking its row up in an existing trials table of the same runs.

    For replaying a design against a finished fixed sweep: a run's row depends on its
    seed and parameters only, so the adaptive sweep's run (w/d, k) *is* the fixed
    sweep's run k at that w/d when seed, N, g, F0 and options agree (checked per row).
    A run the table does not hold raises :class:`KeyError`.
    """

    def __init__(self, trials: pd.DataFrame):
        self.rows = {}
        for row in trials.to_dict("records"):
            key = (round(float(row["w_over_d"]), _DECIMALS), int(row["run"]))
            self.rows[key] = row

    def __call__(self, task: SweepTask) -> dict:
        key = (round(float(task.w_over_d), _DECIMALS), int(task.run))
        if key not in self.rows:
            raise KeyError(f"run {task.run} at w/d = {task.w_over_d:g} was not recorded")
        row = dict(self.rows[key])
        if "seed" in row and int(row["seed"]) != int(task.seed):
            raise ValueError(f"the recorded run {key} has another seed: not the same run")
        if "n_initial" in row and int(row["n_initial"]) != int(task.n):
            raise ValueError(f"the recorded run {key} has N = {row['n_initial']}, not {task.n}")
        return row


def _read_record(out_dir: Path, spec: AdaptiveSpec) -> dict | None:
    path = out_dir / ADAPTIVE_FILE
    if not path.exists():
        if (out_dir / TRIALS_FILE).exists():
            raise ParameterError(
                f"{out_dir} holds a trials table but no {ADAPTIVE_FILE}: not an adaptive "
                "sweep folder; use a new folder (out_dir=DIR)"
            )
        return None
    try:
        record = json.loads(path.read_text())
        old = AdaptiveSpec.from_dict(record["adaptive"])
        record["batches"] = [[(float(w), int(r)) for w, r in b] for b in record["batches"]]
    except (ValueError, KeyError, TypeError) as exc:
        raise InputError(path, f"not a clogkit adaptive-sweep record ({exc})") from None
    if old != spec:
        mine, theirs = spec.to_dict(), old.to_dict()
        differ = "; ".join(
            f"{k}: {theirs.get(k)} there, {mine[k]} now" for k in mine if mine[k] != theirs.get(k)
        )
        raise ParameterError(
            f"{out_dir} already holds an adaptive sweep with other parameters ({differ}); "
            "use a new folder (out_dir=DIR) or rerun with the same parameters"
        )
    return record


def _load_rows(out_dir: Path) -> pd.DataFrame:
    path = out_dir / TRIALS_FILE
    if not path.exists():
        return pd.DataFrame()
    return tables.read_table(path, "trials")


def _write(out_dir: Path, rows: pd.DataFrame, spec: AdaptiveSpec) -> None:
    ordered = rows.sort_values(list(RUN_KEY), kind="stable").reset_index(drop=True)
    tables.write_table(
        ordered,
        out_dir / TRIALS_FILE,
        kind="trials",
        parameters={"adaptive": spec.to_dict()},
    )


def _check_protocol(rows: pd.DataFrame, spec: AdaptiveSpec) -> None:
    """Refuse to extend recorded runs that the current simulator would not reproduce.

    The time step is the one protocol setting the simulator derives rather than takes
    from the spec (its default is capped by a stability bound); a changed derivation
    would mix two protocols in one sweep without a word.
    """
    if not len(rows) or "dt" not in rows.columns:
        return
    for row in rows.head(4).itertuples(index=False):
        params = spec.task(row.w_over_d, row.run).params()
        if not np.isclose(params.time_step, float(row.dt), rtol=1e-12, atol=0.0):
            raise ParameterError(
                f"the recorded run {row.run} at w/d = {row.w_over_d:g} used dt = {row.dt:g}, "
                f"the simulator now gives {params.time_step:g}: not the same protocol; "
                f"rerun with dt={row.dt:g} (if that is the paper's) or use a new folder "
                "(out_dir=DIR)"
            )


def _key(w, run) -> tuple:
    return (round(float(w), _DECIMALS), int(run))


def run_adaptive(
    spec: AdaptiveSpec,
    out_dir: str | os.PathLike,
    *,
    target_ci: float,
    max_runs: int,
    workers: int | None = None,
    scheduler: str | None = None,
    runner: Callable[[dict], dict] | None = None,
    command: str | None = None,
    log: Callable[[str], None] | None = None,
) -> AdaptiveReport:
    """Run (or resume) an adaptive sweep into ``out_dir`` until the centre is pinned.

    Parameters
    ----------
    spec : AdaptiveSpec
    out_dir : path
        Holds ``adaptive.json`` (spec, provenance, the batches planned) and
        ``trials.csv`` (trials contract plus ``run``, ``seed``, sorted by w/d and run).
    target_ci : float
        Stop once the centre's interval half-width is at most this (w/d units).
    max_runs : int
        Stop before a batch would take the sweep beyond this many runs.
    workers, scheduler
        As :func:`clogkit.sim.sweep.run_sweep`; they never change which runs are made.
    runner : callable, optional
        ``task -> trial row`` (default :func:`clogkit.sim.sweep.run_one`; a
        :class:`ReplayRunner` replays a finished sweep's runs). Must be picklable for
        several workers.
    command : str, optional
        Command line recorded in ``adaptive.json``.
    log : callable, optional
        Receives one line per batch (e.g. ``click.echo``).

    Returns
    -------
    AdaptiveReport
    """
    from clogkit.parallel import dask_client, default_workers

    if not target_ci > 0:
        raise ParameterError(f"target CI half-width must be positive, got {target_ci!r}")
    if max_runs < 1:
        raise ParameterError(f"max runs must be >= 1, got {max_runs!r}")
    runner = runner or run_one
    say = log or (lambda text: None)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    record = _read_record(out_dir, spec)
    remove_stale_partials(out_dir)
    if record is None:
        record = provenance({"adaptive": spec.to_dict()}, command=command)
        record.update(adaptive=spec.to_dict(), batches=[])
        atomic_write_json(out_dir / ADAPTIVE_FILE, to_jsonable(record))
    rows = _load_rows(out_dir)
    if runner is run_one:
        _check_protocol(rows, spec)
    start = time.monotonic()
    report = AdaptiveReport(
        runs=len(rows), completed=0, batches=len(record["batches"]), stopped=""
    )
    with contextlib.ExitStack() as stack:
        if scheduler is None and (workers or default_workers()) > 1:
            # one local cluster for all batches (a cluster per batch costs seconds each)
            client = stack.enter_context(dask_client(workers=workers))
            scheduler = client.scheduler.address
        _loop(
            spec,
            out_dir,
            record,
            rows,
            report,
            target_ci,
            max_runs,
            workers,
            scheduler,
            runner,
            say,
        )
    report.wall_s = time.monotonic() - start
    return report


def _loop(
    spec, out_dir, record, rows, report, target_ci, max_runs, workers, scheduler, runner, say
):
    """The batches of :func:`run_adaptive` until a stopping rule holds or a run fails."""
    from clogkit.parallel import run_tasks

    while True:
        done = (
            {_key(w, r) for w, r in rows[["w_over_d", "run"]].itertuples(index=False)}
            if len(rows)
            else set()
        )
        pending = [t for b in record["batches"] for t in b if _key(*t) not in done]
        if not pending:
            fit, reason = fit_centre(rows, spec)
            report.half_width = half_width(fit)
            if fit is not None:
                report.a, report.a_lo, report.a_hi, report.b = fit.a, fit.a_lo, fit.a_hi, fit.b
            if report.half_width <= target_ci:
                report.stopped = (
                    f"centre pinned: half-width {report.half_width:.3g} <= {target_ci:g}"
                )
                break
            if len(rows) + spec.batch > max_runs:
                report.stopped = f"run budget: {len(rows)} runs, next batch would pass {max_runs}"
                break
            batch = plan_batch(rows, spec)
            record["batches"].append(batch)
            atomic_write_json(out_dir / ADAPTIVE_FILE, to_jsonable(record))
            report.batches = len(record["batches"])
            state = (
                f"a = {fit.a:.4g} [{fit.a_lo:.4g}, {fit.a_hi:.4g}]"
                if fit is not None
                else f"no fit yet ({reason.split(';')[0]})"
            )
            shown = ", ".join(f"{w:g}#{r}" for w, r in batch)
            say(f"adaptive: {len(rows)} runs, {state}; batch {report.batches}: {shown}")
            pending = batch
        tasks = [spec.task(w, r) for w, r in pending]
        new_rows, failed = [], []
        for task, row, error in run_tasks(runner, tasks, workers=workers, scheduler=scheduler):
            if error is not None:
                failed.append(
                    f"w/d={task.w_over_d:g} run={task.run} seed={task.seed}: "
                    f"{type(error).__name__}: {error}"
                )
                continue
            new_rows.append(row)
            frames = [f for f in (rows, pd.DataFrame(new_rows)) if len(f)]
            _write(out_dir, pd.concat(frames, ignore_index=True), spec)
            report.completed += 1
        rows = _load_rows(out_dir)
        report.runs = len(rows)
        if failed:
            report.failed = failed
            report.stopped = f"{len(failed)} run(s) failed; rerun to retry the pending batch"
            break


__all__ = [
    "ADAPTIVE_FILE",
    "AdaptiveReport",
    "AdaptiveSpec",
    "ReplayRunner",
    "counts_at",
    "fit_centre",
    "half_width",
    "place_runs",
    "plan_batch",
    "run_adaptive",
    "run_information",
]
