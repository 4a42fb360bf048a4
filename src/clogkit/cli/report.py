"""``clogkit report``: one self-contained HTML page to review an analysis or sweep."""

from __future__ import annotations

import click


@click.command(name="report")
@click.argument("folder", type=click.Path(exists=True, file_okay=False))
@click.option(
    "--out",
    "out_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="HTML file to write (default FOLDER/report.html).",
)
@click.option(
    "--by",
    multiple=True,
    metavar="COL",
    help="Series column of the P_clog figure (repeatable; default: the conditions that vary).",
)
@click.option(
    "--top",
    type=int,
    default=30,
    show_default=True,
    help="Most trials in the 'to review' list.",
)
def command(folder, out_path, by, top):
    """Write FOLDER/report.html: trials table, overlays, P_clog with fits, trials to review.

    FOLDER is the output of clogkit analyze or clogkit sweep. The page holds its images
    inline (no network, no server): open it in any browser. The corrections.csv beside
    trials.csv is applied first, and the page says how many rows it changed.
    """
    from clogkit.report import write_report

    report = write_report(folder, out_path, by=list(by) or None, top=top)
    if report.corrections.path is not None:
        click.echo(report.corrections.summary())
    click.echo(
        f"{report.n_trials} trial(s) ({report.kind}), {report.n_thumbnails} overlay(s), "
        f"{len(report.to_review)} to review"
    )
    for trial, score, reasons in report.to_review[:5]:
        click.echo(f"  review {trial} (doubt {score:.2f}): {reasons}")
    for line in report.fit_lines:
        click.echo(f"  P_clog {line}")
    click.echo(f"wrote {report.path}")
