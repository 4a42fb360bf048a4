"""``clogkit detect``: particle detection alone (sizing, e.g. from a calibration image)."""

from __future__ import annotations

import click


@click.command(name="detect")
@click.argument("paths", nargs=-1, required=True, type=click.Path())
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False),
    default="clogkit_detect",
    show_default=True,
    help="Output folder (one sub-folder per file).",
)
@click.option("--json", "as_json", is_flag=True, help="Print one JSON line per file.")
@click.option(
    "--diameter",
    default=None,
    help="Particle diameter hint, px: a value (searched within x1.5) or a range MIN-MAX "
    "(default: 8 px to a quarter of the frame).",
)
@click.option("--roi", default=None, help="Analyse only x0,y0,x1,y1 (px, full-frame coordinates).")
@click.option(
    "--mask",
    "mask_path",
    type=click.Path(),
    default=None,
    help="Image the size of the frames; particles whose centre is on a zero pixel are dropped.",
)
@click.option(
    "--polarity",
    type=click.Choice(["auto", "bright", "dark"]),
    default="auto",
    show_default=True,
    help="Particles brighter or darker than their surroundings.",
)
@click.option(
    "--look",
    type=click.Choice(["auto", "disk", "ring", "core", "bead"]),
    default="auto",
    show_default=True,
    help="'auto': any round particle, each sized at its own scale; 'disk', 'ring', 'core', "
    "'bead': the single-scale looks of clogkit's hopper videos.",
)
@click.option("--scale", default=None, help="Length per pixel, e.g. 10.2um (adds d in that unit).")
def command(paths, out_dir, as_json, diameter, roi, mask_path, polarity, look, scale):
    """Detect round particles in images or videos; print n, d, d_std per file.

    Writes OUT/<name>/detections.parquet and OUT/<name>/overlay.png (first frame).
    A file that fails is reported on stderr and the others still run; the exit status is
    then 2.
    """
    import json
    from pathlib import Path

    import numpy as np
    import pandas as pd

    from clogkit.cli.main import as_flag
    from clogkit.errors import ClogkitError, ParameterError
    from clogkit.io.video import discover_sources, open_video, write_image
    from clogkit.tables import write_table
    from clogkit.vision.analyze import parse_scale, unique_prefixes
    from clogkit.vision.detect import (
        Detector,
        detect_in_region,
        parse_diameter,
        parse_roi,
        read_mask,
        size_summary,
    )
    from clogkit.vision.overlay import draw_overlay

    factor, unit = parse_scale(scale)
    diameter = parse_diameter(diameter)
    roi = parse_roi(roi)
    mask = read_mask(mask_path) if mask_path is not None else None
    sources = discover_sources(paths)
    failed = 0
    for src, name in zip(sources, unique_prefixes(sources)):
        try:
            with open_video(src) as frames:
                det = Detector(diameter=diameter, polarity=polarity, look=look)
                first = np.asarray(frames[0])
                parts = [
                    detect_in_region(det, np.asarray(frames[i]), frame=i, roi=roi, mask=mask)
                    for i in range(len(frames))
                ]
                found = pd.concat(parts, ignore_index=True)
                out = Path(out_dir) / name
                write_table(
                    found,
                    out / "detections.parquet",
                    kind="detections",
                    parameters={
                        "source": str(src),
                        "detector": det.settings.to_dict(),
                        "diameter_hint": list(diameter)
                        if isinstance(diameter, tuple)
                        else diameter,
                        "roi": list(roi) if roi is not None else None,
                        "mask": str(mask_path) if mask_path is not None else None,
                    },
                )
                write_image(out / "overlay.png", draw_overlay(first, found[found.frame == 0]))
        except ClogkitError as exc:
            failed += 1
            text = str(exc)
            if isinstance(exc, ParameterError):
                text = as_flag(text, click.get_current_context().command)
            msg = text if str(src) in text else f"{src}: {text}"
            click.echo(f"clogkit detect: error: {' '.join(msg.split())}", err=True)
            continue
        n, d, d_std = size_summary(found)
        record = {
            "source": str(src),
            "frames": int(found["frame"].nunique()) if len(found) else 0,
            "n": int(len(found)),
            "n_sized": n,
            "d_px": d,
            "d_std_px": d_std,
            "polarity": det.settings.polarity,
            "look": det.settings.look,
        }
        if unit != "px":
            record.update({"d": d * factor, "d_std": d_std * factor, "length_unit": unit})
        if as_json:
            click.echo(json.dumps(record))
        else:
            extra = (
                f"  d={d * factor:.4g} {unit} d_std={d_std * factor:.3g} {unit}"
                if unit != "px"
                else ""
            )
            click.echo(f"{src}: n={len(found)} d={d:.2f} px d_std={d_std:.2f} px{extra}")
    if failed:
        raise click.exceptions.Exit(2)
