"""``clogkit validate``: the video analysis checked end to end on rendered simulations."""

from __future__ import annotations

import click

from clogkit.cli._material import MATERIALS, material_option, resolve_material


@click.command(name="validate")
@click.option(
    "--runs",
    type=int,
    default=None,
    help="Number of trials (default: 4 with --quick, 12 otherwise).",
)
@material_option(multiple=True, help="Material(s) to render (repeatable; default both).")
@click.option("--quick", is_flag=True, help="4 short trials (under a minute).")
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False),
    default=None,
    help="Keep the videos, truths and validation.csv here.",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Seed offset.")
@click.option(
    "--world",
    "worlds",
    multiple=True,
    type=click.Choice(["render", "plates"]),
    help="Test world(s): render (clogkit's renderer), plates (the second, independent "
    "world: wall plates, codecs, tilt). Repeatable; default both, one table each.",
)
def command(runs, material, style_alias, quick, out_dir, seed, worlds):
    """Simulate trials, render them, analyse the videos and compare with the truth.

    Prints one row per trial (truth vs measured) and a PASS/FAIL line against the
    targets; the exit status is 1 if any target is missed.
    """
    from clogkit.progress import Progress
    from clogkit.validate import PLATE_EXTRA, PLATE_QUICK, cases, format_table, validate

    materials = tuple(resolve_material(material, style_alias)) or MATERIALS
    worlds = tuple(dict.fromkeys(worlds)) or ("render", "plates")
    failed = False
    for world in worlds:
        if world == "render":
            total = len(cases(runs=runs, materials=materials, quick=quick))
        else:
            total = len(PLATE_QUICK) + (0 if quick else len(PLATE_EXTRA))
        with Progress(total, desc=f"validate {world}", unit="trial") as bar:
            report = validate(
                runs=runs,
                materials=materials,
                quick=quick,
                out_dir=out_dir,
                seed=seed,
                world=world,
                progress=lambda _done, _total, name: bar.update(1, last=name),
            )
        click.echo(f"== world: {world} ==")
        click.echo(format_table(report))
        click.echo("")
        failed |= not report.passed
    if failed:
        raise click.exceptions.Exit(1)
