"""``clogkit analyze``: hopper videos (or images, or folders) to a trials table."""

from __future__ import annotations

import click


@click.command(name="analyze")
@click.argument("paths", nargs=-1, required=True, type=click.Path())
@click.option(
    "--out",
    "out_dir",
    required=True,
    type=click.Path(file_okay=False),
    help="Output folder: trials.csv and one folder per source and trial.",
)
@click.option(
    "--material",
    type=click.Choice(["emulsion", "hydrogel", "auto"]),
    default="auto",
    show_default=True,
    help="auto: colour video -> hydrogel, grey -> emulsion.",
)
@click.option("--scale", default=None, help="Length per pixel, e.g. 10.2um or 0.05mm.")
@click.option(
    "--flow",
    type=click.Choice(["auto", "up", "down"]),
    default="auto",
    show_default=True,
    help="Image direction of the flow (auto: funnel shape).",
)
@click.option(
    "--metadata",
    "metadata_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="CSV or TOML mapping videos to condition columns (tilt_deg, ...).",
)
@click.option(
    "--diameter", default=None, help="Particle diameter, px: a value or a range MIN-MAX."
)
@click.option(
    "--look",
    type=click.Choice(["material", "auto", "disk", "ring", "core", "bead"]),
    default="material",
    show_default=True,
    help="Detector look. material: the material's own (grey: core; colour: bead or ring); "
    "auto: any round particle, each on its own evidence (slower).",
)
@click.option("--roi", default=None, help="Detect only in x0,y0,x1,y1 (px).")
@click.option(
    "--mask",
    "mask_path",
    type=click.Path(),
    default=None,
    help="Mask image the size of the frames (non-zero: analysed).",
)
@click.option(
    "--hopper",
    "hopper_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="hopper.toml (from clogkit hopper): use this geometry instead of fitting it.",
)
@click.option("--frames", default=None, help="Analyse only frames START:STOP.")
@click.option(
    "--workers",
    type=int,
    default=1,
    show_default=True,
    help="Dask worker processes (1: in this process).",
)
@click.option("--scheduler", default=None, help="Address of a running Dask scheduler.")
@click.option("--json", "as_json", is_flag=True, help="Print each trial row as a JSON line.")
def command(
    paths,
    out_dir,
    material,
    scale,
    flow,
    metadata_path,
    diameter,
    look,
    roi,
    mask_path,
    hopper_path,
    frames,
    workers,
    scheduler,
    as_json,
):
    """Analyse hopper videos: one row per trial in OUT/trials.csv.

    A clogkit.toml in a video's folder sets options for the videos in it ([defaults]
    and one table per file: hopper, frames, flow, material, scale, diameter, look;
    other keys are condition columns); options given here win. Per trial it writes
    detections.parquet, tracks.parquet, overlay.png and particles_left.png under
    OUT/<source>/trial_NN/. A file that fails is reported by name with the reason on
    stderr; the others complete; the exit status is then 2.
    """
    import json
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import pandas as pd

    from clogkit.config import parse_frames, read_hopper_file
    from clogkit.io.atomic import to_jsonable
    from clogkit.vision.analyze import AnalyzeOptions, analyze_paths, parse_scale
    from clogkit.vision.detect import parse_diameter, parse_roi, read_mask

    parse_scale(scale)  # fail early on a bad --scale
    parse_frames(frames)  # and on a bad --frames or --hopper
    if hopper_path is not None:
        read_hopper_file(hopper_path)
    if mask_path is not None:
        read_mask(mask_path)  # fail early on a bad --mask
    options = AnalyzeOptions(
        material=material,
        scale=scale,
        flow=flow,
        diameter=parse_diameter(diameter),
        look=look,
        roi=parse_roi(roi),
        mask=str(mask_path) if mask_path is not None else None,
        hopper_file=str(Path(hopper_path).resolve()) if hopper_path is not None else None,
        frames=frames,
    )

    from clogkit.cli.main import as_flag

    this = click.get_current_context().command

    def report(source, result, error):
        if error is not None:
            reason = " ".join(str(error).split())
            reason = as_flag(reason, this)
            if str(source) not in reason:
                reason = f"{source}: {reason}"
            click.echo(f"clogkit analyze: error: {reason}", err=True)
        elif as_json:
            for row in result:
                click.echo(
                    json.dumps(
                        to_jsonable({k: (None if v is pd.NA else v) for k, v in row.items()})
                    )
                )

    table, failures = analyze_paths(
        paths,
        out_dir,
        options=options,
        metadata_path=metadata_path,
        workers=workers,
        scheduler=scheduler,
        progress=True,
        on_source=report,
    )
    if table is not None and not as_json:
        click.echo(
            f"{len(table)} trial(s) from {table['source'].nunique()} file(s) "
            f"-> {Path(out_dir) / 'trials.csv'}"
        )
    if table is not None:
        _check_corrections(out_dir)
    failed = len(failures)
    if failed:
        raise click.exceptions.Exit(2)


def _check_corrections(out_dir) -> None:
    """The corrections.csv of OUT is never rewritten; say that it is kept, and whether its
    rows still match the new trials.csv (a note, as the analysis itself succeeded)."""
    from clogkit.corrections import corrections_path, read_trials
    from clogkit.errors import ClogkitError
    from clogkit.progress import logger

    if not corrections_path(out_dir).is_file():
        return
    try:
        _, report = read_trials(out_dir)
    except ClogkitError as error:
        logger.warning("%s (kept as it is; fix that row with clogkit review or by hand)", error)
        return
    logger.warning(
        "%s kept: %d correction(s), changing %d trial row(s); clogkit pclog and clogkit "
        "report apply it",
        report.path,
        report.n_corrections,
        report.rows_changed,
    )
