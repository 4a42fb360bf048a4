"""``clogkit demo``: the main job on the bundled sample data."""

from __future__ import annotations

from pathlib import Path

import click


@click.command(name="demo")
@click.option(
    "--out",
    "out_dir",
    type=click.Path(path_type=Path, file_okay=False),
    default=Path("clogkit_demo"),
    show_default=True,
    help="Output folder.",
)
@click.option(
    "--sample-data",
    "sample_dir",
    type=click.Path(path_type=Path, file_okay=False),
    default=None,
    help="Sample-data folder (default: the bundled sample_data/).",
)
@click.option(
    "--workers",
    type=int,
    default=None,
    help="Worker processes for the video analysis (default: one per core; 1: in this "
    "process). The tables are the same for any number.",
)
def command(out_dir, sample_dir, workers):
    """Analyse the sample videos, fit P_clog, the rheometer files and δ/d, and draw the
    collapse plot; print a summary and the path of every table and figure written."""
    import time

    from clogkit.demo import run_demo
    from clogkit.progress import logger

    stage = {}  # the step in progress and when it began (-v: the time of each)

    def say(line=None):
        now = time.perf_counter()
        if stage:
            logger.debug("time: demo %s %.2f s", stage["name"], now - stage["start"])
        if line is not None:
            stage.update(name=line.rstrip(" ."), start=now)
            logger.info("%s", line)  # progress: -q silences it

    result = run_demo(out_dir, sample_dir=sample_dir, workers=workers, echo=say)
    say()
    click.echo("clogkit demo on the bundled sample data")
    for line in result.summary:
        click.echo(f"  {line}")
    for failure in result.failures:
        click.echo(f"  not analysed: {failure}")
    click.echo("wrote:")
    for what, path in result.files.items():
        click.echo(f"  {what:18s} {path}")
