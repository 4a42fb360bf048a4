"""``clogkit simulate``: one bubble-model hopper run."""

from __future__ import annotations

import click

from clogkit.cli._sim_options import given, sim_options


@click.command(name="simulate")
@click.option("--g", "g", type=float, required=True, help="Gravity g (the control is g/F0).")
@click.option(
    "--w-over-d",
    "w_over_d",
    type=float,
    required=True,
    help="Exit width over the mean diameter d = 2<R>.",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Random seed.")
@sim_options
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False),
    default=None,
    help="Write trial.json, final.parquet, contacts.parquet, speeds.csv here.",
)
@click.option("--trajectory", is_flag=True, help="Also write trajectory.parquet (needs --out).")
@click.option(
    "--every",
    type=int,
    default=50,
    show_default=True,
    help="Trajectory sampling interval, in steps.",
)
@click.option("--json", "as_json", is_flag=True, help="Print the trial row as one JSON object.")
def command(
    g,
    w_over_d,
    seed,
    f0,
    n,
    wall_angle_deg,
    dt,
    max_time,
    wall_force,
    stop,
    out_dir,
    trajectory,
    every,
    as_json,
):
    """Simulate one hopper run of the bubble model and report how it ended.

    Prints a one-line summary (or, with --json, the trial row as JSON) on stdout; a
    progress bar goes to stderr when it is a terminal, and a line a minute (simulated
    time, droplets left) when it is a log file.
    """
    import json

    from clogkit.errors import ParameterError
    from clogkit.io.atomic import to_jsonable
    from clogkit.sim.model import SimParams
    from clogkit.sim.run import run_simulation

    if trajectory and out_dir is None:
        raise ParameterError("--trajectory needs --out DIR to write trajectory.parquet into")
    if every < 1:
        raise ParameterError(f"--every must be >= 1, got {every}")
    # options left out take the model's own defaults (declared once, in SimParams)
    params = SimParams(
        g=g,
        w_over_d=w_over_d,
        seed=seed,
        trajectory_every=every if trajectory else None,
        **given(
            f0=f0, n=n, wall_angle_deg=wall_angle_deg, dt=dt, max_time=max_time,
            wall_force=wall_force, stop=stop,
        ),
    )  # fmt: skip
    from clogkit.progress import Progress

    # a bar in a terminal; in a log file a line a minute: simulated time, droplets left
    with Progress(params.n, desc="simulate", unit="droplet", estimate=False) as bar:

        def advance(t, n_left):
            bar.update(params.n - n_left - bar.done, t=f"{t:.6g}", left=n_left)

        result = run_simulation(params, on_progress=advance)
    if out_dir is not None:
        result.write(out_dir)
    row = result.trial_row
    if as_json:
        click.echo(json.dumps(to_jsonable(row)))
    else:
        arch = f", arch of {row['arch_size']}" if row["outcome"] == "clogged" else ""
        click.echo(
            f"{row['trial']}: {row['outcome']}{arch}, {row['n_remaining']} of "
            f"{row['n_initial']} droplets left at t = {row['t_end']:g} "
            f"({row['steps']} steps of dt = {row['dt']:g})"
        )
        if out_dir is not None:
            click.echo(f"wrote {out_dir}")
