"""``clogkit render``: a simulated run as a synthetic video, with its truth."""

from __future__ import annotations

from pathlib import Path

import click

from clogkit.cli._material import material_option, resolve_material


@click.command(name="render")
@click.argument("run_dir", type=click.Path(path_type=Path))
@material_option(
    multiple=False,
    help="Particle material the video shows (see docs/validation.md) [default: emulsion].",
)
@click.option(
    "--out",
    "out_file",
    type=click.Path(path_type=Path, dir_okay=False),
    required=True,
    help="Video file: .avi (FFV1, or MJPG with --codec), .mp4, .tif.",
)
@click.option(
    "--px-per-d", type=float, default=16.0, show_default=True, help="Pixels per mean diameter."
)
@click.option("--fps", type=float, default=10.0, show_default=True, help="Frame rate written.")
@click.option("--size", default=None, help="Frame size WxH in px (default: whole chamber).")
@click.option(
    "--flow",
    type=click.Choice(["up", "down"]),
    default=None,
    help="Flow direction in the image (default: up for emulsion, down for hydrogel).",
)
@click.option(
    "--noise",
    type=float,
    default=None,
    help="Sensor noise: Gaussian sd, a fraction of the intensity range "
    "[default: 3/255, 3 grey levels].",
)
@click.option(
    "--blur",
    type=float,
    default=0.6,
    show_default=True,
    help="Optical blur, Gaussian sigma in px.",
)
@click.option(
    "--illumination",
    type=float,
    default=0.12,
    show_default=True,
    help="Uneven illumination, relative amplitude.",
)
@click.option(
    "--jpeg-quality",
    type=int,
    default=None,
    help="JPEG-compress every frame at this quality (1-100).",
)
@click.option(
    "--codec",
    type=click.Choice(["FFV1", "MJPG", "mp4v"]),
    default=None,
    help="Video codec (default by extension: FFV1 for .avi, mp4v for .mp4).",
)
@click.option(
    "--tail-frames",
    type=int,
    default=10,
    show_default=True,
    help="Static frames kept after the last particle leaves.",
)
@click.option(
    "--max-frames",
    type=int,
    default=None,
    help="Keep at most this many frames, evenly spaced (short sample videos).",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the noise.")
def command(
    run_dir,
    material,
    style_alias,
    out_file,
    px_per_d,
    fps,
    size,
    flow,
    noise,
    blur,
    illumination,
    jpeg_quality,
    codec,
    tail_frames,
    max_frames,
    seed,
):
    """Render RUN_DIR (from `clogkit simulate --trajectory --out RUN_DIR`) as a video.

    Writes the video and FILE.truth.json: the true trial row in pixels and the true
    per-frame positions and radii, for `clogkit validate`-style comparisons.
    """
    from clogkit.sim.render import RenderOptions, parse_size, render_run

    material = resolve_material(material, style_alias)
    options = RenderOptions(
        **({"material": material} if material is not None else {}),
        **({"noise": noise} if noise is not None else {}),
        px_per_d=px_per_d,
        fps=fps,
        shape=parse_size(size),
        flow=flow,
        blur=blur,
        illumination=illumination,
        jpeg_quality=jpeg_quality,
        tail_frames=tail_frames,
        max_frames=max_frames,
        seed=seed,
    )
    truth = render_run(run_dir, out_file, options, codec=codec)
    trial = truth["trial"]
    height, width = truth["render"]["shape"]
    click.echo(
        f"{out_file}: {trial['n_frames']} frames {width}x{height}, {options.material}, flow "
        f"{trial['flow']}; truth: {trial['outcome']}, N = {trial['n_initial']}, "
        f"d = {trial['d']:.2f} px, w/d = {trial['w_over_d']:.3f}, arch {trial['arch_size']}"
    )
