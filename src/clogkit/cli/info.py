"""``clogkit info``: what each video, TIFF stack, image or image folder holds."""

from __future__ import annotations

import json
from pathlib import Path

import click


def describe(seq) -> dict:
    """The facts ``clogkit info`` reports about an open frame sequence, as plain values.

    Returns
    -------
    dict
        ``path, format, frames, width, height, color, dtype, fps`` (fps None if unknown).
    """
    height, width = seq.frame_shape
    return {
        "path": str(seq.path),
        "format": seq.format,
        "frames": len(seq),
        "width": width,
        "height": height,
        "color": bool(seq.is_color),
        "dtype": str(seq.dtype),
        "fps": seq.fps,
    }


def format_line(info: dict) -> str:
    """One human-readable line: path, format, frame count, WxH, grey/colour, fps."""
    fps = "fps unknown" if info["fps"] is None else f"{info['fps']:g} fps"
    kind = "colour" if info["color"] else "grey"
    return (
        f"{info['path']}: {info['format']}, {info['frames']} frames, "
        f"{info['width']}x{info['height']}, {kind}, {fps}"
    )


@click.command(name="info")
@click.argument("paths", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object per source.")
def command(paths: tuple[Path, ...], as_json: bool) -> None:
    """Show frame count, size, colour and frame rate of each source in PATHS.

    PATHS are videos (.avi .mp4 .mov), TIFF stacks, images, or folders (a folder of
    videos gives each video; a folder of images is one source; per-chamber sub-folders
    one level down are searched too). Frame counts are verified by decoding: a file
    whose header declares more frames than it holds is reported as truncated. A source
    that cannot be read gets one line on stderr; the others are still shown, and the
    exit status is then 2.
    """
    from clogkit.errors import InputError
    from clogkit.io.video import discover_sources, open_video

    failed = 0

    def report_failure(error: InputError) -> None:
        nonlocal failed
        failed += 1
        click.echo(f"clogkit: error: {' '.join(str(error).split())}", err=True)

    for path in paths:
        try:
            sources = discover_sources([path])
        except InputError as error:
            report_failure(error)
            continue
        for source in sources:
            try:
                with open_video(source) as seq:
                    info = describe(seq)
            except InputError as error:
                report_failure(error)
                continue
            click.echo(json.dumps(info) if as_json else format_line(info))
    if failed:
        click.get_current_context().exit(2)
