"""``clogkit hopper``: measure walls and exit once, from an empty-hopper image or video."""

from __future__ import annotations

import click


@click.command(name="hopper")
@click.argument("source", type=click.Path())
@click.option(
    "--out",
    "out_path",
    required=True,
    type=click.Path(dir_okay=False),
    help="hopper.toml to write (for clogkit analyze --hopper, or a folder's clogkit.toml).",
)
@click.option(
    "--overlay",
    "overlay_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="Overlay PNG to check the walls and tips by eye (default: OUT with .png).",
)
@click.option(
    "--flow",
    type=click.Choice(["auto", "up", "down"]),
    default="auto",
    show_default=True,
    help="Image direction of the flow (auto: funnel shape).",
)
@click.option(
    "--frame",
    "frame_index",
    type=int,
    default=None,
    help="Use this frame of a video (default: all frames, their particles masked out).",
)
def command(source, out_path, overlay_path, flow, frame_index):
    """Measure the hopper in SOURCE (an empty-hopper image, or a video) into OUT.

    Prints both walls (angle to the image horizontal) and the exit (tips, width and its
    standard error), writes OUT and an overlay PNG. Use an image of the empty hopper, or
    a video: its geometry is then fitted as `clogkit analyze` fits it, on the frames
    with their detected particles masked out (the plain median of the frames where
    none are found).
    """
    from pathlib import Path

    import numpy as np

    from clogkit.config import hopper_toml
    from clogkit.errors import FitError, InputError, ParameterError
    from clogkit.io.atomic import atomic_write_text
    from clogkit.io.video import open_video, write_image
    from clogkit.vision.hopper_fit import fit_hopper, static_image
    from clogkit.vision.overlay import draw_overlay

    out_path = Path(out_path)
    fit, how = None, None
    if out_path.suffix.lower() != ".toml":
        raise ParameterError(f"--out must be a .toml file, got {out_path}")
    with open_video(source) as frames:
        n = len(frames)
        if frame_index is not None:
            if not 0 <= frame_index < n:
                raise ParameterError(f"--frame must be in 0..{n - 1}, got {frame_index}")
            image = np.asarray(frames[frame_index])
        elif n == 1:
            image = np.asarray(frames[0])
        else:
            image = static_image(frames)
            if np.asarray(frames[0]).dtype == np.uint8:
                image = np.clip(np.rint(image), 0, 255).astype(np.uint8)
            fit, why = _fit_with_particles_masked(frames, source, flow)
            how = (
                f"{n} frames, their particles masked out"
                if fit is not None
                else f"the median of {n} frames ({why})"
            )
    if fit is None:
        try:
            fit = fit_hopper(image, flow=flow)
        except FitError as exc:
            raise InputError(source, str(exc)) from None
    h, w = image.shape[:2]
    text = hopper_toml(fit, source=Path(source).name, frame_size=(w, h))
    atomic_write_text(out_path, text)
    overlay = Path(overlay_path) if overlay_path else out_path.with_suffix(".png")
    write_image(overlay, draw_overlay(image, None, fit=fit))
    hop = fit.hopper
    (xl, yl), (xr, yr) = fit.left_corner, fit.right_corner
    click.echo(
        f"left wall   {hop.left_angle_deg:7.3f} deg to horizontal, tip ({xl:.2f}, {yl:.2f}) px"
    )
    click.echo(
        f"right wall  {hop.right_angle_deg:7.3f} deg to horizontal, tip ({xr:.2f}, {yr:.2f}) px"
    )
    err = f" ± {fit.w_err:.2f}" if np.isfinite(fit.w_err) else ""
    click.echo(f"exit        w = {fit.exit_width:.2f}{err} px, flow {fit.pixel_frame.flow}")
    click.echo(
        f"axis        {fit.axis_tilt_deg:+.3f} deg from the image vertical "
        f"(the camera's tilt if the hopper is symmetric; exit line {fit.exit_tilt_deg:+.2f} deg)"
    )
    if how is not None:
        click.echo(f"fitted on   {how}")
    click.echo(f"-> {out_path} (overlay {overlay})")


def _fit_with_particles_masked(frames, source, flow):
    """``(fit, None)``: the geometry `clogkit analyze` fits to a video (every frame's
    detected particles masked out of the background, then refitted on the frames whose
    exit is clear); or ``(None, reason)`` where the analysis cannot run (no particles
    found: an empty-hopper video, whose median is then right).

    A flowing video's plain median keeps a trace of the particles that pass the exit in
    many frames: on the sample ``emulsion_drained.mp4`` (w 32.00 px) it gave 31.70 px.
    """
    from pathlib import Path

    from clogkit.errors import ClogkitError
    from clogkit.vision.analyze import AnalyzeOptions, analyze_video

    try:
        _, result, _ = analyze_video(
            frames, Path(source), options=AnalyzeOptions(flow=flow), trial_prefix="hopper"
        )
    except ClogkitError as exc:
        # the median fit then stands, or says itself that there is no hopper
        return None, getattr(exc, "problem", str(exc))
    return result.fit, None
