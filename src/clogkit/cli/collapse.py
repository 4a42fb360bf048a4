"""``clogkit collapse``: w/d at P_clog = 1/2 against softness δ/d (paper Fig. 6)."""

from __future__ import annotations

import click


def _load(path, *, kind, by, method, n_boot, seed, convention, hertz, corrections):
    """Collapse points of one input: a sweep folder, a per-trial table or a fits table.

    A trials.csv gets the corrections.csv beside it applied; the record of what was
    applied (or, for a fits table, recorded in its provenance) is appended to
    ``corrections``.
    """
    from pathlib import Path

    from clogkit import tables
    from clogkit.analysis.collapse import collapse_points
    from clogkit.analysis.pclog import fit_pclog, outcome_trials, pclog_table, series_label
    from clogkit.errors import FitError, InputError

    path = Path(path)
    table_path = path / "trials.csv" if path.is_dir() else path
    if path.is_dir():
        from clogkit.sim.sweep import LOG_FILE, load_done

        if (path / LOG_FILE).exists():
            # a running sweep: trials.csv and its results log, each run once
            df = load_done(path)
        elif table_path.exists():
            df = tables.read_table(table_path)
        else:
            raise InputError(path, "a folder without trials.csv: not a sweep folder")
    else:
        df = tables.read_table(table_path)
    from clogkit.corrections import apply_beside, upstream
    from clogkit.progress import logger

    if "outcome" not in df.columns and "clogged" not in df.columns:
        # a fits table, taken as it is (e.g. fits.csv of clogkit pclog)
        tables.validate(df, "fits", name=str(table_path))
        records, stale = upstream(table_path)
        corrections.extend({**r, "via": str(table_path)} for r in records)
        for line in stale:
            logger.warning("%s", line)
        return collapse_points(
            df,
            kind=kind,
            origin="fits table",
            source=str(path),
            convention=convention,
            hertz=hertz,
        )
    if kind == "simulation":
        series = ["g_over_f0"]
    elif by:
        series = list(by)
    else:
        series = [c for c in ("tilt_deg", "delta_over_d") if c in df.columns][:1]
    df, report = apply_beside(table_path, df)  # the corrections.csv beside trials.csv
    if report.path is not None:
        click.echo(report.summary())
        corrections.append(report.record())
    trials = outcome_trials(df, columns=series, name=str(table_path))
    points = pclog_table(trials, by=series, bins="exact", name=str(table_path))
    fits, failures = fit_pclog(points, by=series, method=method, n_boot=n_boot, seed=seed)
    for condition, reason in failures:
        label = series_label(condition) or "all trials"
        click.echo(f"clogkit collapse: {table_path}, {label} not fitted: {reason}", err=True)
    if fits.empty:
        raise FitError(f"{table_path}: no series could be fitted")
    return collapse_points(
        fits,
        kind=kind,
        origin="clogkit",
        source=str(path),
        convention=convention,
        hertz=hertz,
    )


def _quoted(path, convention):
    from clogkit import tables
    from clogkit.analysis.collapse import collapse_points

    fits = tables.read_table(path, "fits")
    kind = "simulation" if "g_over_f0" in fits.columns else "experiment"
    return collapse_points(
        fits, kind=kind, origin="quoted", source=str(path), convention=convention
    )


@click.command(name="collapse")
@click.option(
    "--simulations",
    "simulation_paths",
    multiple=True,
    type=click.Path(exists=True),
    help="Sweep folder (its trials.csv), trials table or fits table of bubble-model runs; "
    "each gravity is fitted (repeatable).",
)
@click.option(
    "--experiments",
    "experiment_paths",
    multiple=True,
    type=click.Path(exists=True, dir_okay=False),
    help="Analysed experiment trials table (fitted per --by series) or a fits table, with "
    "delta_over_d or the Hertz options below (repeatable).",
)
@click.option(
    "--paper",
    "paper_paths",
    multiple=True,
    type=click.Path(exists=True, dir_okay=False),
    help="Published fits to show beside ours, open symbols labelled as quoted (e.g. "
    "sample_data/paper_simulation_fits.csv; repeatable).",
)
@click.option(
    "--by",
    multiple=True,
    metavar="COL",
    help="Experiment series column(s) (default: tilt_deg, else delta_over_d, if present).",
)
@click.option(
    "--method",
    type=click.Choice(["ls", "mle"]),
    default="ls",
    show_default=True,
    help="Sigmoid fit of each series (ls: unweighted least squares, bootstrap CI; mle: "
    "binomial maximum likelihood, profile CI).",
)
@click.option("--E", "young", default=None, help="Experiments: beads' Young's modulus (140kPa).")
@click.option(
    "--E-sd", "young_sd", default=None, help="Spread (sd) of the beads' moduli, e.g. 20kPa."
)
@click.option("--nu", type=float, default=None, help="Experiments: Poisson ratio.")
@click.option("--d", "diameter", default=None, help="Experiments: bead diameter, e.g. 13.1mm.")
@click.option("--rho", "density", default=None, help="Experiments: density (bare: kg/m³).")
@click.option("--g0", default="9.80665m/s2", show_default=True, help="Gravity, with unit.")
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
@click.option("--experiment-label", default="experiments", show_default=True)
@click.option("--simulation-label", default="simulations", show_default=True)
@click.option("--n-boot", type=int, default=1000, show_default=True, help="Bootstrap (ls).")
@click.option("--seed", type=int, default=0, show_default=True, help="Bootstrap seed.")
@click.option(
    "--table",
    "table_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="Also write the plotted points here (CSV: source folder, δ/d and a with limits).",
)
@click.option(
    "--out",
    "out_path",
    type=click.Path(dir_okay=False),
    required=True,
    help="Figure file (.png, .pdf, .svg).",
)
def command(
    simulation_paths,
    experiment_paths,
    paper_paths,
    by,
    method,
    young,
    young_sd,
    nu,
    diameter,
    density,
    g0,
    convention,
    hard_disk,
    experiment_label,
    simulation_label,
    n_boot,
    seed,
    table_path,
    out_path,
):
    """Collapse plot: each series' sigmoid centre a against δ/d, fitted from results.

    Simulations (sweep folders or trials tables) are fitted per g/F0, experiments per
    --by series; error bars: the centre's confidence interval (y) and δ/d at E ∓ its
    spread (x, experiments). Published fits given with --paper are drawn beside them,
    open and labelled as quoted.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    from clogkit import tables
    from clogkit.analysis.plots import plot_collapse
    from clogkit.analysis.softness import CONVENTIONS
    from clogkit.cli.plot import save_figure
    from clogkit.errors import ParameterError
    from clogkit.units import parse_quantity

    if not experiment_paths and not simulation_paths:
        raise ParameterError("give at least one --simulations or --experiments input")
    hertz = None
    given = {"--E": young, "--nu": nu, "--d": diameter, "--rho": density}
    if any(v is not None for v in given.values()) or young_sd is not None:
        missing = [k for k, v in given.items() if v is None]
        if missing:
            raise ParameterError(f"Hertz δ/d of the experiments also needs {', '.join(missing)}")
        hertz = {
            "young_modulus": parse_quantity(young, "pressure"),
            "young_modulus_sd": parse_quantity(young_sd, "pressure") if young_sd else 0.0,
            "poisson_ratio": nu,
            "diameter": parse_quantity(diameter, "length"),
            "density": parse_quantity(density, "density", default_unit="kg/m3"),
            "g0": parse_quantity(g0, "acceleration"),
        }
    applied = []  # what each corrections.csv changed, for the provenance
    options = dict(
        method=method,
        n_boot=n_boot,
        seed=seed,
        convention=convention,
        hertz=hertz,
        corrections=applied,
    )
    sims = [_load(p, kind="simulation", by=(), **options) for p in simulation_paths]
    exps = [_load(p, kind="experiment", by=by, **options) for p in experiment_paths]
    quoted = [_quoted(p, convention) for p in paper_paths]

    def joined(frames):
        return pd.concat(frames, ignore_index=True) if frames else None

    simulations, experiments, paper = joined(sims), joined(exps), joined(quoted)
    note = "simulations: " + CONVENTIONS[convention] if simulations is not None else None
    ax = plot_collapse(
        experiments,
        simulations,
        quoted=paper,
        hard_disk_w_over_d=hard_disk,
        note=note,
        experiment_label=experiment_label,
        simulation_label=simulation_label,
    )
    from clogkit.io.atomic import provenance

    path = save_figure(ax.figure, out_path, provenance=provenance({"corrections": applied}))
    plt.close(ax.figure)
    for df in (experiments, simulations, paper):
        if df is None:
            continue
        for _, row in df.iterrows():
            limits = (
                f" [{row['a_lo']:.4g}, {row['a_hi']:.4g}]"
                if pd.notna(row["a_lo"]) and pd.notna(row["a_hi"])
                else ""
            )
            who = "paper's quoted fit, " if row["origin"] == "quoted" else ""
            click.echo(
                f"{who}{row['kind']}: δ/d = {row['delta_over_d']:.3g}, a = {row['a']:.4g}"
                f"{limits} ({row['source']})"
            )
    if table_path:
        points = pd.concat(
            [df for df in (simulations, experiments, paper) if df is not None], ignore_index=True
        )
        tables.write_table(
            points,
            table_path,
            kind="fits",
            parameters={
                "simulations": list(simulation_paths),
                "experiments": list(experiment_paths),
                "paper": list(paper_paths),
                "method": method,
                "convention": convention,
                "hertz": hertz,
                "n_boot": n_boot,
                "seed": seed,
                "corrections": applied,
            },
        )
        click.echo(f"wrote {table_path}")
    click.echo(f"wrote {path} (simulation δ/d: {CONVENTIONS[convention]})")
