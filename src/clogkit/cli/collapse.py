"""``clogkit collapse``: w/d at P_clog = 1/2 against softness δ/d (paper Fig. 6)."""

from __future__ import annotations

import click


@click.command(name="collapse")
@click.option(
    "--experiments",
    "experiment_paths",
    multiple=True,
    type=click.Path(dir_okay=False, exists=True),
    help="Fits table(s) of experiments, with a delta_over_d column (repeatable).",
)
@click.option(
    "--simulations",
    "simulation_paths",
    multiple=True,
    type=click.Path(dir_okay=False, exists=True),
    help="Fits table(s) of bubble-model runs, with g_over_f0 (repeatable).",
)
@click.option(
    "--convention",
    type=click.Choice(["paper", "model"]),
    default="paper",
    show_default=True,
    help="Bubble-model δ/d: the paper's 2 g/F0 (reproduces its Fig. 6) or the "
    "model's own self-weight deformation (g/F0)/(2(1+g/F0)).",
)
@click.option(
    "--hard-disk",
    type=float,
    default=3.7,
    show_default=True,
    help="Hard-disk reference w/d drawn as a line (To et al. 2001, 200 steel disks).",
)
@click.option(
    "--experiment-label",
    default="experiments",
    show_default=True,
    help="Legend entry of the experiments (e.g. hydrogel).",
)
@click.option(
    "--simulation-label",
    default="simulations",
    show_default=True,
    help="Legend entry of the simulations.",
)
@click.option(
    "--table",
    "table_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="Also write the plotted points (kind, delta_over_d, a, a_lo, a_hi) here.",
)
@click.option(
    "--out",
    "out_path",
    type=click.Path(dir_okay=False),
    required=True,
    help="Figure file (.png, .pdf, .svg).",
)
def command(
    experiment_paths,
    simulation_paths,
    convention,
    hard_disk,
    experiment_label,
    simulation_label,
    table_path,
    out_path,
):
    """Collapse plot: the sigmoid centre a against δ/d, experiments and simulations."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    from clogkit import tables
    from clogkit.analysis.plots import plot_collapse
    from clogkit.analysis.softness import CONVENTIONS, with_delta_over_d
    from clogkit.cli.plot import save_figure
    from clogkit.errors import ParameterError

    if not experiment_paths and not simulation_paths:
        raise ParameterError("give at least one fits table (--experiments or --simulations)")

    def load(paths, kind):
        frames = []
        for path in paths:
            fits = tables.read_table(path, "fits")
            frames.append(
                with_delta_over_d(fits, kind=kind, convention=convention, name=str(path)).assign(
                    source_file=str(path)
                )
            )
        return pd.concat(frames, ignore_index=True) if frames else None

    experiments = load(experiment_paths, "experiment")
    simulations = load(simulation_paths, "simulation")
    note = None
    if simulations is not None:
        note = "simulations: " + CONVENTIONS[convention]
    ax = plot_collapse(
        experiments,
        simulations,
        hard_disk_w_over_d=hard_disk,
        note=note,
        experiment_label=experiment_label,
        simulation_label=simulation_label,
    )
    path = save_figure(ax.figure, out_path)
    plt.close(ax.figure)
    if table_path:
        frames = [
            df.assign(kind=kind)
            for df, kind in ((experiments, "experiment"), (simulations, "simulation"))
            if df is not None
        ]
        points = pd.concat(frames, ignore_index=True)
        keep = [
            "kind",
            "delta_over_d",
            "softness",
            "a",
            "a_lo",
            "a_hi",
            "b",
            "b_lo",
            "b_hi",
            "method",
            "source_file",
        ]
        points = points[[c for c in keep if c in points.columns]]
        tables.write_table(
            points,
            table_path,
            kind="fits",
            parameters={
                "experiments": list(experiment_paths),
                "simulations": list(simulation_paths),
                "convention": convention,
            },
        )
        click.echo(f"wrote {table_path}")
    for df, kind in ((experiments, "experiment"), (simulations, "simulation")):
        if df is None:
            continue
        for _, row in df.iterrows():
            click.echo(f"{kind}: δ/d = {row['delta_over_d']:.3g}, a = {row['a']:.4g}")
    click.echo(f"wrote {path} (simulation δ/d: {CONVENTIONS[convention]})")
