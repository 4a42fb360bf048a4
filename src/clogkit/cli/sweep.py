"""``clogkit sweep``: many simulator runs over g and w/d, resumable, on Dask."""

from __future__ import annotations

import math
import shlex
import sys
from pathlib import Path

import click

from clogkit.cli._sim_options import given, sim_options
from clogkit.errors import ClogkitError


@click.command(name="sweep")
@click.option(
    "--g",
    "g_values",
    type=float,
    multiple=True,
    required=True,
    help="Gravity g (repeat for several); g/F0 is the control parameter.",
)
@click.option(
    "--w-over-d",
    "widths",
    required=True,
    help="Exit widths w/d: START:STOP:STEP (inclusive) or a comma list.",
)
@click.option("--runs", type=int, required=True, help="Runs per (g, w/d) point.")
@click.option(
    "--seed",
    type=int,
    default=0,
    show_default=True,
    help="Sweep seed; each run's seed derives from it and the run's identity.",
)
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False),
    required=True,
    help="Output folder (trials.csv, sweep.json); rerun to resume.",
)
@click.option(
    "--workers", type=int, default=None, help="Local worker processes (default: number of cores)."
)
@click.option(
    "--scheduler",
    default=None,
    help="Address of a running Dask scheduler, e.g. tcp://10.0.0.5:8786.",
)
@sim_options
@click.option(
    "--adaptive",
    is_flag=True,
    help="Adaptive sweep at one --g: batches placed on the --w-over-d grid where they pin "
    "the P_clog centre best, until its 95% CI half-width <= --target-ci (--runs: the most "
    "runs in all). See docs/sweeps.md.",
)
@click.option("--target-ci", type=float, default=None, help="Adaptive: centre CI half-width.")
@click.option("--batch", type=int, default=4, show_default=True, help="Adaptive: runs per batch.")
@click.option(
    "--start", type=float, default=None, help="Adaptive: prior centre (default: grid middle)."
)
def command(
    g_values,
    widths,
    runs,
    seed,
    out_dir,
    workers,
    scheduler,
    f0,
    n,
    wall_angle_deg,
    dt,
    max_time,
    wall_force,
    stop,
    adaptive,
    target_ci,
    batch,
    start,
):
    """Run every (g, w/d, run) simulation and record each trial row as it completes.

    Each completed run is appended to OUT/trials.log.jsonl at once and folded into
    OUT/trials.csv (trials contract plus run and seed) at least once a minute and at the
    end; the parameters go to OUT/sweep.json. Killed or interrupted, rerun the same
    command: completed runs are skipped, none is repeated or duplicated. Other parameters
    against an existing OUT are refused, except a larger --runs, which extends the sweep
    and keeps what is recorded.
    """
    from clogkit.sim.sweep import parse_widths, run_sweep, sweep_from_options

    # F0 and n are recorded in sweep.json: left out, they take the model's defaults
    counts = given(f0=f0, n=n)
    sim = given(wall_angle_deg=wall_angle_deg, dt=dt, max_time=max_time)
    sim.update(given(wall_force=wall_force, stop=stop))
    if adaptive or target_ci is not None:
        return _adaptive(
            g_values, parse_widths(widths), runs, seed, out_dir, workers, scheduler,
            sim, target_ci=target_ci, batch=batch, start=start, adaptive=adaptive, **counts,
        )  # fmt: skip
    spec = sweep_from_options(
        g=g_values, w_over_d=parse_widths(widths), runs=runs, seed=seed, **counts, **sim
    )
    command_line = "clogkit " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    report = run_sweep(spec, out_dir, workers=workers, scheduler=scheduler, command=command_line)
    click.echo(
        f"sweep: {report.total} runs, {report.already_done} already done, "
        f"{report.completed} completed now, {len(report.failed)} failed "
        f"({report.wall_s:.1f} s); table: {out_dir}/trials.csv",
        err=True,
    )
    if report.failed:
        raise ClogkitError(f"{len(report.failed)} run(s) failed; see {out_dir}/errors.log")


def _adaptive(
    g_values,
    widths,
    runs,
    seed,
    out_dir,
    workers,
    scheduler,
    sim,
    *,
    target_ci,
    batch,
    start,
    adaptive,
    f0=None,
    n=None,
):
    """``clogkit sweep --adaptive``: check the options, run, print the outcome."""
    from clogkit.errors import ParameterError
    from clogkit.io.atomic import atomic_write_text
    from clogkit.sim.adaptive import AdaptiveSpec, run_adaptive

    if not adaptive:
        raise ParameterError("--target-ci is an option of an adaptive sweep: add --adaptive")
    if target_ci is None:
        raise ParameterError("--adaptive needs --target-ci (the centre's CI half-width to reach)")
    if len(g_values) != 1:
        raise ParameterError(f"an adaptive sweep is at one --g, got {len(g_values)}")
    grid = sorted(widths)
    spec = AdaptiveSpec(
        g=g_values[0],
        grid=tuple(grid),
        start=0.5 * (grid[0] + grid[-1]) if start is None else start,
        batch=batch,
        seed=seed,
        sim={k: v for k, v in sim.items() if v is not None},
        **{k: v for k, v in {"f0": f0, "n": n}.items() if v is not None},
    )
    command_line = "clogkit " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    report = run_adaptive(
        spec,
        out_dir,
        target_ci=target_ci,
        max_runs=runs,
        workers=workers,
        scheduler=scheduler,
        command=command_line,
        log=lambda text: click.echo(text, err=True),
    )
    centre = (
        f"a = {report.a:.4g} [{report.a_lo:.4g}, {report.a_hi:.4g}], b = {report.b:.3g}"
        if math.isfinite(report.a)
        else "no fit yet"
    )
    click.echo(
        f"adaptive sweep: {report.runs} runs in {report.batches} batches "
        f"({report.completed} now, {report.wall_s:.1f} s); {centre}; stopped: {report.stopped}; "
        f"table: {out_dir}/trials.csv",
        err=True,
    )
    if report.failed:
        atomic_write_text(Path(out_dir) / "errors.log", "\n".join(report.failed) + "\n")
        raise ClogkitError(f"{len(report.failed)} run(s) failed; see {out_dir}/errors.log")
