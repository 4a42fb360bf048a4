"""Files that set the analysis by hand: ``hopper.toml`` and a folder's ``clogkit.toml``.

``hopper.toml`` (written by ``clogkit hopper``, read by ``clogkit analyze --hopper``)
holds one measured hopper in image pixels::

    [hopper]
    left_tip = [205.97, 300.21]     # exit tips (x, y), px, image coordinates
    right_tip = [218.77, 300.21]
    left_angle_deg = 34.0           # wall angles to the image horizontal
    right_angle_deg = 34.0
    flow = "down"                   # image direction of the flow: down | up
    exit_width_px = 12.8            # optional: checked against the tips (0.5 px)
    frame_size = [424, 348]         # optional: checked against the video's frames
    w_err_px = 0.1                  # optional: w's standard error, px

A ``clogkit.toml`` in a folder of videos sets options for the videos in it: a
``[defaults]`` table and one table per file name (``["trial03.avi"]``) with any of
``hopper`` (a hopper.toml, relative to the folder), ``frames`` ("START:STOP"),
``flow``, ``material``, ``scale``, ``diameter`` (the detector's hint, px); other keys are
condition columns passed into the trial rows. Every value used is recorded in the
trial row (``geometry``, ``hopper_file``, ``frames``, ``config``) and the provenance.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from clogkit.errors import InputError, ParameterError

#: Name of the per-folder configuration file.
FOLDER_CONFIG = "clogkit.toml"
#: Options a clogkit.toml may set (everything else is a condition column).
OPTION_KEYS = ("hopper", "frames", "flow", "material", "scale", "diameter", "look")
#: Largest disagreement between a hopper file's stated exit width and its tips, px.
WIDTH_TOLERANCE_PX = 0.5


def _toml(path: Path) -> dict:
    try:
        import tomllib
    except ModuleNotFoundError:  # pragma: no cover - Python 3.10
        import tomli as tomllib
    if not path.is_file():
        raise InputError(path, "no such file")
    try:
        return tomllib.loads(path.read_text())
    except Exception as exc:
        reason = " ".join(str(exc).split())
        raise InputError(path, f"cannot be read as TOML ({reason})") from None


def _point(path, table, key) -> tuple[float, float]:
    value = table.get(key)
    if (
        not isinstance(value, list)
        or len(value) != 2
        or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in value)
    ):
        raise InputError(path, f"[hopper] {key} must be [x, y] in px, got {value!r}")
    return float(value[0]), float(value[1])


def _number(path, table, key, lo, hi) -> float:
    value = table.get(key)
    if not isinstance(value, (int, float)) or not (lo < value <= hi):
        raise InputError(path, f"[hopper] {key} must be a number in ({lo}, {hi}], got {value!r}")
    return float(value)


def parse_frames(text: str | None, n_frames: int | None = None, *, name="frames"):
    """``"START:STOP"`` → ``(start, stop)`` (either may be empty); None stays None.

    ``name`` starts the error messages (the parameter, or the file and key).
    """
    if text is None:
        return None
    parts = str(text).split(":")
    if len(parts) != 2:
        raise ParameterError(f"{name} must be START:STOP (frame indices), got {text!r}")
    try:
        start = int(parts[0]) if parts[0].strip() else 0
        stop = int(parts[1]) if parts[1].strip() else None
    except ValueError:
        raise ParameterError(f"{name} must be START:STOP (frame indices), got {text!r}") from None
    if start < 0 or (stop is not None and stop <= start + 1):
        raise ParameterError(f"{name} needs 0 <= START and STOP > START + 1, got {text!r}")
    if n_frames is not None:
        if start >= n_frames - 1:
            raise ParameterError(f"{name} starts at {start}, but the video has {n_frames} frames")
        stop = n_frames if stop is None else min(stop, n_frames)
    return start, stop


def read_hopper_file(path: str | os.PathLike, *, frame_size: tuple[int, int] | None = None):
    """A :class:`clogkit.vision.hopper_fit.HopperFit` from a hopper.toml (``geometry="file"``).

    Parameters
    ----------
    path : path
    frame_size : (width, height), optional
        The video's frame size; the file's ``frame_size`` (if any) must match it and the
        tips must lie inside it.

    Raises
    ------
    InputError
        Unreadable, incomplete or inconsistent file (one line, naming the file).
    """
    from clogkit.hopper import Hopper, PixelFrame
    from clogkit.vision.hopper_fit import HopperFit, WallLine

    path = Path(path)
    data = _toml(path)
    table = data.get("hopper")
    if not isinstance(table, dict):
        raise InputError(path, "needs a [hopper] table (as the clogkit hopper command writes)")
    left = _point(path, table, "left_tip")
    right = _point(path, table, "right_tip")
    a_left = _number(path, table, "left_angle_deg", 0.0, 90.0)
    a_right = _number(path, table, "right_angle_deg", 0.0, 90.0)
    flow = table.get("flow")
    if flow not in ("down", "up"):
        raise InputError(path, f"[hopper] flow must be 'down' or 'up', got {flow!r}")
    if right[0] <= left[0]:
        raise InputError(path, "[hopper] right_tip must lie to the right of left_tip")
    width = math.hypot(right[0] - left[0], right[1] - left[1])
    if "exit_width_px" in table:
        stated = _number(path, table, "exit_width_px", 0.0, 1e9)
        if abs(stated - width) > WIDTH_TOLERANCE_PX:
            raise InputError(
                path,
                f"exit_width_px = {stated:g} disagrees with the tips ({width:.2f} px apart)",
            )
    if frame_size is not None:
        fw, fh = (int(v) for v in frame_size)
        if "frame_size" in table:
            size = table["frame_size"]
            if list(size) != [fw, fh]:
                raise InputError(
                    path, f"frame_size {list(size)} does not match the video's {fw}x{fh} frames"
                )
        for name, (x, y) in (("left_tip", left), ("right_tip", right)):
            if not (0 <= x <= fw - 1 and 0 <= y <= fh - 1):
                raise InputError(path, f"{name} {[x, y]} lies outside the {fw}x{fh} frame")
    w_err = float(table.get("w_err_px", float("nan")))
    sign = -1.0 if flow == "down" else 1.0  # image y of "upstream"
    lw = WallLine(
        left[0],
        left[1],
        -math.cos(math.radians(a_left)),
        sign * math.sin(math.radians(a_left)),
    )
    rw = WallLine(
        right[0],
        right[1],
        math.cos(math.radians(a_right)),
        sign * math.sin(math.radians(a_right)),
    )
    hopper = Hopper(
        exit_width=width,
        wall_angle_deg=a_left,
        right_wall_angle_deg=a_right,
        funnel_height=float(table.get("funnel_height_px", 1e5)),
    )
    centre = (0.5 * (left[0] + right[0]), 0.5 * (left[1] + right[1]))
    return HopperFit(
        hopper=hopper,
        pixel_frame=PixelFrame(origin_px=centre, px_per_unit=1.0, flow=flow),
        left_corner=left,
        right_corner=right,
        left_wall=lw,
        right_wall=rw,
        flow_source="file",
        w_err=w_err,
        geometry="file",
    )


def hopper_toml(fit, *, source: str | None = None, frame_size=None) -> str:
    """The text of a hopper.toml for a fit (numbers to 1e-3 px / 1e-3 degree)."""
    lines = ["# clogkit hopper geometry, image pixels (x right, y down)"]
    if source is not None:
        lines.append(f"# measured on {source}")
    lines.append("[hopper]")
    lines.append(f"left_tip = [{fit.left_corner[0]:.3f}, {fit.left_corner[1]:.3f}]")
    lines.append(f"right_tip = [{fit.right_corner[0]:.3f}, {fit.right_corner[1]:.3f}]")
    lines.append(f"left_angle_deg = {fit.hopper.left_angle_deg:.3f}")
    lines.append(f"right_angle_deg = {fit.hopper.right_angle_deg:.3f}")
    lines.append(f'flow = "{fit.pixel_frame.flow}"')
    lines.append(f"exit_width_px = {fit.exit_width:.3f}")
    if np.isfinite(fit.w_err):
        lines.append(f"w_err_px = {fit.w_err:.3f}")
    if frame_size is not None:
        lines.append(f"frame_size = [{int(frame_size[0])}, {int(frame_size[1])}]")
    return "\n".join(lines) + "\n"


def folder_config(source: Path) -> tuple[Path | None, dict]:
    """Options and columns a ``clogkit.toml`` beside ``source`` sets for it.

    Returns ``(config_path or None, {key: value})``: ``[defaults]`` first, then the
    table named by the file's name (or stem); ``hopper`` is made a path relative to the
    folder. Unknown option values are refused when used.
    """
    source = Path(source)
    folder = source if source.is_dir() else source.parent
    path = folder / FOLDER_CONFIG
    if not path.is_file():
        return None, {}
    data = _toml(path)
    out: dict = {}
    for key, value in data.items():
        if not isinstance(value, dict):
            raise InputError(path, f'entry {key!r} should be a table ([defaults] or ["FILE"])')
    out.update(data.get("defaults", {}))
    for key in (source.name, source.stem):
        if key in data:
            out.update(data[key])
            break
    if "hopper" in out:
        out["hopper"] = str((folder / str(out["hopper"])).resolve())
    if "frames" in out:
        try:
            parse_frames(out["frames"], name=f"{path}: frames")
        except ParameterError as exc:
            raise InputError(path, str(exc).split(": ", 1)[-1]) from None
    return path, out


__all__ = [
    "FOLDER_CONFIG",
    "OPTION_KEYS",
    "folder_config",
    "hopper_toml",
    "parse_frames",
    "read_hopper_file",
]
