"""``clogkit pclog``: P_clog tables and sigmoid fits from trials tables, with the figure."""

from __future__ import annotations

import json

import click


def _read_inputs(paths, columns=()):
    """Split the inputs into per-trial tables and ready P_clog (counts) tables.

    A per-trial table needs only ``w_over_d``, ``outcome`` (or a boolean ``clogged``) and
    the further ``columns`` used (the --by columns, n_initial/n_remaining for
    --per-particle); the message names the one missing. A ``trials.csv`` gets the
    ``corrections.csv`` beside it applied; the third value lists what each applied.
    """
    import pandas as pd

    from clogkit import tables
    from clogkit.analysis.pclog import is_counts_table, outcome_trials
    from clogkit.corrections import apply_beside
    from clogkit.errors import InputError

    trials, counts, corrected = [], [], []
    for path in paths:
        df = tables.read_table(path)
        if is_counts_table(df) and "clogged" not in df.columns:
            counts.append(df)
        elif "outcome" in df.columns or "clogged" in df.columns:
            df, report = apply_beside(path, df)  # the corrections.csv beside trials.csv
            if report.path is not None:
                corrected.append(report)
            trials.append(outcome_trials(df, columns=columns, name=str(path)))
        else:
            raise InputError(
                path,
                "neither a per-trial table (no outcome or clogged column) nor a P_clog "
                "table (w_over_d, n_trials, n_clogged)",
            )
    trials_df = pd.concat(trials, ignore_index=True) if trials else None
    counts_df = pd.concat(counts, ignore_index=True) if counts else None
    return trials_df, counts_df, corrected


def _merge(points, counts, by, ci, level):
    """Add ready counts to points from trials (same series and w/d are summed)."""
    import pandas as pd

    from clogkit.analysis.pclog import pclog_from_counts

    if counts is None:
        return points
    if points is None:
        return pclog_from_counts(counts, by=by, ci=ci, level=level, name="P_clog table")
    keep = [
        c
        for c in points.columns
        if c not in ("p_clog", "p_lo", "p_hi", "p_err_poisson", "ci_method", "ci_level")
    ]
    both = pd.concat([points[keep], counts], ignore_index=True)
    return pclog_from_counts(both, by=by, ci=ci, level=level, name="P_clog tables")


@click.command(name="pclog")
@click.argument("inputs", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option(
    "--by",
    "by",
    multiple=True,
    metavar="COL",
    help="Condition column defining a series (repeat for several), e.g. g_over_f0.",
)
@click.option(
    "--method",
    type=click.Choice(["ls", "mle", "both"]),
    default="ls",
    show_default=True,
    help="Sigmoid fit: least squares on the points (the paper's), binomial maximum "
    "likelihood on the trials, or both.",
)
@click.option(
    "--bins",
    default="auto",
    show_default=True,
    help="Group w/d: auto, exact, or a number of equal-width bins per series.",
)
@click.option("--bin-width", type=float, default=None, help="Bin w/d with this width instead.")
@click.option(
    "--ci",
    type=click.Choice(["wilson", "clopper-pearson"]),
    default="wilson",
    show_default=True,
    help="Binomial interval of each P_clog.",
)
@click.option(
    "--level",
    type=float,
    default=0.95,
    show_default=True,
    help="Confidence level of all intervals.",
)
@click.option(
    "--fit-ci",
    type=click.Choice(["profile", "bootstrap"]),
    default="profile",
    show_default=True,
    help="Intervals of the mle fit (the ls fit always uses a parametric bootstrap).",
)
@click.option("--n-boot", type=int, default=1000, show_default=True, help="Bootstrap replicates.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the bootstrap.")
@click.option(
    "--errors",
    type=click.Choice(["ci", "poisson"]),
    default="ci",
    show_default=True,
    help="Figure error bars: the binomial interval or the paper's sqrt(n)/N.",
)
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False),
    default=None,
    help="Folder for pclog.csv, fits.csv and pclog.png (default: write no files, print "
    "the fits only).",
)
@click.option(
    "--figure",
    "figure_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="Where to write the figure (default OUT/pclog.png; without --out, only here).",
)
@click.option(
    "--per-particle",
    is_flag=True,
    help="Also the per-particle clog rate per w/d, free of N: censored maximum likelihood "
    "of s = n_initial - n_remaining (drained trials censored at n_initial), mean <s> with "
    "its likelihood-ratio CI (needs n_initial, n_remaining); OUT/per_particle.csv.",
)
@click.option(
    "--at-n",
    "at_n",
    type=int,
    multiple=True,
    metavar="N",
    help="With --per-particle: P_clog predicted for trials of N particles, "
    "1 - (1 - p)^N (repeatable). A model: test it against trials at that N.",
)
@click.option(
    "--json",
    "as_json",
    is_flag=True,
    help="Print one JSON line per fitted series (messages go to stderr).",
)
def command(
    inputs,
    by,
    method,
    bins,
    bin_width,
    ci,
    level,
    fit_ci,
    n_boot,
    seed,
    errors,
    out_dir,
    figure_path,
    per_particle,
    at_n,
    as_json,
):
    """P_clog per series and w/d from TRIALS tables (or ready P_clog tables), and fits.

    Each input is a per-trial table (one row per trial with w_over_d and outcome, or a
    boolean clogged column, plus the --by columns; only drained/clogged trials count) or
    a P_clog table with columns w_over_d, n_trials, n_clogged. Prints each series' a (w/d
    at P_clog = 1/2) and width b with their confidence intervals; with --out also writes
    OUT/pclog.csv, OUT/fits.csv and OUT/pclog.png (or the figure at --figure), and
    names every file it wrote.
    """
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from clogkit import tables
    from clogkit.analysis.pclog import (
        FIT_COLUMNS,
        JSON_FIT_COLUMNS,
        fit_pclog,
        pclog_table,
        series_label,
        skipped_outcomes,
    )
    from clogkit.analysis.plots import plot_pclog
    from clogkit.cli.plot import save_figure
    from clogkit.errors import FitError, ParameterError
    from clogkit.io.atomic import to_jsonable

    by = list(by)
    if at_n and not per_particle:
        raise ParameterError("--at-n predicts from the per-particle rate: add --per-particle")
    needed = [*by, "n_initial", "n_remaining"] if per_particle else by
    from clogkit.progress import stage

    with stage("pclog: read inputs and corrections"):
        trials, counts, corrected = _read_inputs(inputs, columns=needed)
    skipped = skipped_outcomes(trials) if trials is not None else {}
    note = click.echo if not as_json else (lambda text: click.echo(text, err=True))
    for report in corrected:
        note(report.summary())
    if skipped:
        note(
            "skipped "
            + ", ".join(f"{n} {name}" for name, n in skipped.items())
            + " trial(s) (only drained/clogged count)"
        )

    if trials is not None:
        _warn_unconverged(trials)

    points = None
    if trials is not None:
        points = pclog_table(trials, by=by, bins=bins, bin_width=bin_width, ci=ci, level=level)
    pclog = _merge(points, counts, by, ci, level)
    rates = None
    if per_particle:
        from clogkit.analysis.survival import per_particle_table

        if trials is None:
            raise ParameterError("--per-particle needs per-trial tables (n_initial, n_remaining)")
        rates = per_particle_table(trials, by=by, at_n=at_n, level=level)

    methods = ["ls", "mle"] if method == "both" else [method]
    fit_tables, failures = [], []
    for name in methods:
        fit_points = pclog
        if name == "mle" and trials is not None:
            # Likelihood of the trials at their own w/d, not at bin centres.
            exact = pclog_table(trials, by=by, bins="exact", ci=ci, level=level)
            fit_points = _merge(exact, counts, by, ci, level)
        with stage(f"pclog: {name} fits"):
            fits, failed = fit_pclog(
                fit_points,
                by=by,
                method=name,
                level=level,
                ci=fit_ci if name == "mle" else None,
                n_boot=n_boot,
                seed=seed,
            )
        fit_tables.append(fits)
        failures += [(name, condition, reason) for condition, reason in failed]

    import pandas as pd

    fits = (
        pd.concat([f for f in fit_tables if not f.empty], ignore_index=True)
        if any(not f.empty for f in fit_tables)
        else None
    )
    parameters = {
        "inputs": list(inputs),
        "by": by,
        "method": method,
        "bins": bins,
        "bin_width": bin_width,
        "ci": ci,
        "level": level,
        "fit_ci": fit_ci,
        "n_boot": n_boot,
        "seed": seed,
        "skipped": skipped,
        "corrections": [report.record() for report in corrected],
    }
    # Files only where asked: under --out, and the figure also at --figure.
    written = []
    if out_dir is not None:
        out = Path(out_dir)
        written.append(
            tables.write_table(pclog, out / "pclog.csv", kind="pclog", parameters=parameters)
        )
        if fits is not None:
            written.append(
                tables.write_table(fits, out / "fits.csv", kind="fits", parameters=parameters)
            )
        if rates is not None:
            written.append(
                tables.write_table(
                    rates, out / "per_particle.csv", parameters={**parameters, "at_n": at_n}
                )
            )
    figure = Path(figure_path) if figure_path else None
    if figure is None and out_dir is not None:
        figure = Path(out_dir) / "pclog.png"
    if figure is not None:
        ax = plot_pclog(pclog, fits, by=by, errors=errors)
        from clogkit.io.atomic import provenance

        written.append(save_figure(ax.figure, figure, provenance=provenance(parameters)))
        plt.close(ax.figure)
    for path in written:
        note(f"wrote {path}")

    for name, condition, reason in failures:
        label = series_label(condition) or "all trials"
        click.echo(f"clogkit pclog: {name} fit of {label} not done: {reason}", err=True)
    if fits is None and rates is None:
        raise FitError("no series could be fitted (" + "; ".join(r for _, _, r in failures) + ")")

    series_columns = [c for c in fits.columns if c not in FIT_COLUMNS] if fits is not None else []
    for _, row in fits.iterrows() if fits is not None else ():
        if as_json:
            record = {c: row[c] for c in series_columns}
            record.update({c: row[c] for c in JSON_FIT_COLUMNS})
            click.echo(json.dumps(to_jsonable(record)))
        else:
            label = series_label({c: row[c] for c in by}) or "all trials"
            ci_text = f"{100 * row['ci_level']:g}% {row['ci_method']}"
            click.echo(
                f"{label}: {row['method']} a = {row['a']:.4g} [{row['a_lo']:.4g}, "
                f"{row['a_hi']:.4g}], b = {row['b']:.3g} [{row['b_lo']:.3g}, {row['b_hi']:.3g}]"
                f" ({ci_text}; {row['n_points']} points, {row['n_trials']} trials)"
                + (f"; note: {row['message']}" if row["message"] else "")
            )
    if rates is not None:
        _print_rates(rates, by, at_n, as_json)


def _print_rates(rates, by, at_n, as_json) -> None:
    """One line (or JSON record) per series and w/d of the per-particle measure."""
    from clogkit.analysis.pclog import series_label
    from clogkit.io.atomic import to_jsonable

    for _, row in rates.iterrows():
        if as_json:
            record = {"measure": "per_particle", **row.to_dict()}
            click.echo(json.dumps(to_jsonable(record)))
            continue
        label = series_label({c: row[c] for c in by})
        text = (
            f"{label + ', ' if label else ''}w/d = {row['w_over_d']:.4g}: per particle "
            f"<s> = {row['mean_s']:.4g} [{row['mean_s_lo']:.4g}, {row['mean_s_hi']:.4g}] "
            f"({row['n_clogged']} of {row['n_trials']} clogged, {row['exposure']:.0f} passed)"
        )
        for n in at_n:
            text += (
                f"; P_clog(N={n}) = {row[f'p_clog_n{n}']:.3g} "
                f"[{row[f'p_clog_n{n}_lo']:.3g}, {row[f'p_clog_n{n}_hi']:.3g}]"
            )
        click.echo(text)


def _warn_unconverged(trials) -> None:
    """One warning line when the trials hold unfinished runs or runs whose relaxation did
    not converge (``relaxed`` False), with how many of each."""
    import warnings

    from clogkit.errors import ClogkitWarning

    unfinished = int((trials["outcome"] == "unfinished").sum()) if "outcome" in trials else 0
    unrelaxed = 0
    if "relaxed" in trials:
        unrelaxed = int(trials["relaxed"].astype(str).str.strip().str.lower().eq("false").sum())
    if unfinished or unrelaxed:
        parts = []
        if unfinished:
            parts.append(f"{unfinished} unfinished (stopped by max_time, left out)")
        if unrelaxed:
            parts.append(f"{unrelaxed} whose start did not converge (relaxed = False)")
        warnings.warn(
            f"warning: the trials hold {' and '.join(parts)} of {len(trials)} run(s); "
            "P_clog may be biased",
            ClogkitWarning,
            stacklevel=2,
        )
