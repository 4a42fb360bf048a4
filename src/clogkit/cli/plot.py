"""``clogkit plot``: figures of a simulated run (speeds, contact forces) and of P_clog tables.

A run folder holds ``speeds.csv`` (t, max_speed, mean_speed, n_left), ``final.parquet``
(particle, x, y, r, vx, vy, in_hopper, in_arch), ``contacts.parquet`` (kind, i, j, wall,
x_i, y_i, x_j, y_j, force in the model's units, F0 included) and ``trial.json`` (the
trial row under ``trial_row`` or at the top level, the simulator's ``parameters``, and a
``hopper`` dict of :class:`clogkit.hopper.Hopper` fields).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import click


def save_figure(fig, path, *, provenance: dict | None = None) -> Path:
    """Write a figure atomically (see io.atomic, which sets the one resolution), with
    ``provenance`` in its metadata if given."""
    from clogkit.io.atomic import save_figure as _save

    return _save(fig, path, close=False, provenance=provenance)


def read_trial_json(run_dir: Path) -> dict:
    """The ``trial.json`` of a run folder, as a dict."""
    from clogkit.errors import InputError

    path = run_dir / "trial.json"
    if not path.exists():
        raise InputError(path, "no such file (a run folder needs trial.json)")
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(path, f"not valid JSON ({exc})") from None


def _read(path: Path, columns: list[str]):
    from clogkit import tables
    from clogkit.errors import InputError

    df = tables.read_table(path)
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise InputError(
            path, f"missing column{'s' if len(missing) > 1 else ''} {', '.join(missing)}"
        )
    return df


def _use_agg():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


@click.group(name="plot")
def command():
    """Figures of a simulated run (speeds, forces) and of a P_clog table."""


@command.command(name="speeds")
@click.argument("run_dir", type=click.Path(file_okay=False, exists=True))
@click.option(
    "--out",
    "out_path",
    type=click.Path(dir_okay=False),
    required=True,
    help="Figure file (.png, .pdf, .svg).",
)
def speeds(run_dir, out_path):
    """Max and mean speed in the hopper against time for RUN_DIR (paper Fig. 5 style).

    Draws the clog criterion (1e-10 ρg/c by default) when trial.json gives the run's
    parameters or its g_over_f0 (see :func:`clogkit.sim.run.run_reference`).
    """
    from clogkit.analysis.plots import plot_speeds
    from clogkit.sim.run import run_reference

    plt = _use_agg()
    run = Path(run_dir)
    table = _read(run / "speeds.csv", ["t", "max_speed", "mean_speed"])
    clog_speed = None
    if (run / "trial.json").exists():
        _, clog_speed = run_reference(read_trial_json(run))
    ax = plot_speeds(table, clog_speed=clog_speed)
    path = save_figure(ax.figure, out_path)
    plt.close(ax.figure)
    click.echo(f"wrote {path}")


@command.command(name="forces")
@click.argument("run_dir", type=click.Path(file_okay=False, exists=True))
@click.option(
    "--out",
    "out_path",
    type=click.Path(dir_okay=False),
    required=True,
    help="Figure file (.png, .pdf, .svg).",
)
@click.option(
    "--weight",
    type=float,
    default=None,
    help="Reference force in the units of contacts.force (default g_over_f0: the "
    "weight ρ g ⟨R⟩² of a droplet of the mean size, ρ = ⟨R⟩ = 1, in units of F0).",
)
@click.option(
    "--max-ratio",
    type=float,
    default=8.0,
    show_default=True,
    help="Force/weight at which lines are thickest and darkest.",
)
def forces(run_dir, out_path, weight, max_ratio):
    """A run's final (clogged) state with contact forces relative to one droplet's weight.

    Paper Fig. 1(d-e) style: lines between droplet centres (and from a droplet to its
    wall contact point), coloured by force over the weight of a droplet of the mean size.
    """
    from clogkit.analysis.plots import plot_contact_forces
    from clogkit.errors import InputError, ParameterError
    from clogkit.hopper import Hopper
    from clogkit.sim.run import run_reference, trial_value

    plt = _use_agg()
    run = Path(run_dir)
    trial = read_trial_json(run)
    if not isinstance(trial.get("hopper"), dict):
        raise InputError(run / "trial.json", "no 'hopper' dict (Hopper fields) to draw walls")
    try:
        hopper = Hopper(**trial["hopper"])
    except TypeError as exc:
        raise InputError(run / "trial.json", f"bad 'hopper' dict ({exc})") from None
    if weight is None:
        try:
            weight, _ = run_reference(trial)
        except (TypeError, ValueError) as exc:
            raise InputError(run / "trial.json", f"bad parameters ({exc})") from None
        if weight is None:
            raise InputError(
                run / "trial.json",
                "no parameters.g or g_over_f0; give the reference force with --weight",
            )
        if not (weight > 0 and math.isfinite(weight)):
            raise InputError(
                run / "trial.json", f"its parameters give a reference weight of {weight!r}"
            )
    if not weight > 0:
        raise ParameterError(f"the reference weight must be positive, got {weight!r}")
    final = _read(run / "final.parquet", ["x", "y", "r"])
    contacts = _read(run / "contacts.parquet", ["x_i", "y_i", "x_j", "y_j", "force"])
    ax = plot_contact_forces(final, contacts, hopper, weight=weight, max_ratio=max_ratio)
    g_text = trial_value(trial, "g_over_f0")
    w_text = trial_value(trial, "w_over_d")
    details = []
    try:
        if g_text is not None:
            details.append(f"g/F0 = {float(g_text):.3g}")
        if w_text is not None:
            details.append(f"w/d = {float(w_text):.3g}")
    except (TypeError, ValueError) as exc:
        raise InputError(run / "trial.json", f"bad trial row ({exc})") from None
    if details:
        ax.set_title(ax.get_title() + "\n" + ", ".join(details), fontsize=9)
    path = save_figure(ax.figure, out_path)
    plt.close(ax.figure)
    click.echo(f"wrote {path}")


@command.command(name="pclog")
@click.argument("pclog_path", type=click.Path(dir_okay=False, exists=True))
@click.option(
    "--fits",
    "fits_path",
    type=click.Path(dir_okay=False, exists=True),
    default=None,
    help="Fits table whose curves to draw.",
)
@click.option("--by", multiple=True, metavar="COL", help="Series column (repeat for several).")
@click.option(
    "--errors",
    type=click.Choice(["ci", "poisson"]),
    default="ci",
    show_default=True,
    help="Error bars: the binomial interval or the paper's sqrt(n)/N.",
)
@click.option(
    "--out", "out_path", type=click.Path(dir_okay=False), required=True, help="Figure file."
)
def pclog(pclog_path, fits_path, by, errors, out_path):
    """Redraw a P_clog table (and its fits) as P_clog against w/d (paper Fig. 3 style)."""
    from clogkit import tables
    from clogkit.analysis.pclog import pclog_from_counts
    from clogkit.analysis.plots import plot_pclog

    plt = _use_agg()
    table = tables.read_table(pclog_path)
    if "p_lo" not in table.columns or "p_clog" not in table.columns:
        table = pclog_from_counts(table, by=list(by), name=str(pclog_path))
    fits = tables.read_table(fits_path, "fits") if fits_path else None
    ax = plot_pclog(table, fits, by=list(by) or None, errors=errors)
    path = save_figure(ax.figure, out_path)
    plt.close(ax.figure)
    click.echo(f"wrote {path}")
