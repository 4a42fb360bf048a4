"""``clogkit pclog``: P_clog tables and sigmoid fits from trials tables, with the figure."""

from __future__ import annotations

import json

import click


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
        pclog_fits,
        read_pclog_inputs,
        series_label,
        skipped_outcomes,
    )
    from clogkit.analysis.plots import plot_pclog
    from clogkit.cli.plot import save_figure
    from clogkit.errors import FitError, ParameterError
    from clogkit.io.atomic import to_jsonable
    from clogkit.progress import stage

    by = list(by)
    if at_n and not per_particle:
        raise ParameterError("--at-n predicts from the per-particle rate: add --per-particle")
    needed = [*by, "n_initial", "n_remaining"] if per_particle else by
    with stage("pclog: read inputs and corrections"):
        trials, counts, corrected = read_pclog_inputs(inputs, columns=needed)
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
    if per_particle and trials is None:
        raise ParameterError("--per-particle needs per-trial tables (n_initial, n_remaining)")
    found = pclog_fits(
        trials,
        counts,
        by=by,
        method=method,
        bins=bins,
        bin_width=bin_width,
        ci=ci,
        level=level,
        fit_ci=fit_ci,
        n_boot=n_boot,
        seed=seed,
        per_particle=per_particle,
        at_n=at_n,
    )
    pclog, fits, rates, failures = found.pclog, found.fits, found.rates, found.failures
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
