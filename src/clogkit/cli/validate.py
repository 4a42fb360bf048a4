"""``clogkit validate``: the video analysis checked end to end on rendered simulations."""

from __future__ import annotations

import click


@click.command(name="validate")
@click.option(
    "--runs",
    type=int,
    default=None,
    help="Number of trials (default: 4 with --quick, 12 otherwise).",
)
@click.option(
    "--style",
    "styles",
    multiple=True,
    type=click.Choice(["emulsion", "hydrogel"]),
    help="Look(s) to render (repeatable; default both).",
)
@click.option("--quick", is_flag=True, help="4 short trials (under a minute).")
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False),
    default=None,
    help="Keep the videos, truths and validation.csv here.",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Seed offset.")
def command(runs, styles, quick, out_dir, seed):
    """Simulate trials, render them, analyse the videos and compare with the truth.

    Prints one row per trial (truth vs measured) and a PASS/FAIL line against the
    targets; the exit status is 1 if any target is missed.
    """
    from clogkit.progress import Progress
    from clogkit.validate import cases, format_table, validate

    styles = tuple(styles) or ("emulsion", "hydrogel")
    total = len(cases(runs=runs, styles=styles, quick=quick))
    with Progress(total, desc="validate", unit="trial") as bar:
        report = validate(
            runs=runs,
            styles=styles,
            quick=quick,
            out_dir=out_dir,
            seed=seed,
            progress=lambda _done, _total, name: bar.update(1, last=name),
        )
    click.echo(format_table(report))
    if not report.passed:
        raise click.exceptions.Exit(1)
