"""Atomic file writes and provenance records.

A file is written to a temporary name in the destination folder and renamed onto its
final name only once complete, so a crash or a ``kill -9`` mid-write never leaves a
half-written output behind: the destination holds either the old file or the new one.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import os
import platform
import sys
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from clogkit._version import __version__


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, *, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; rename it onto ``path`` on success.

    Parameters
    ----------
    path : str or os.PathLike
        Final destination. Its parent folder is created if needed.
    suffix : str, optional
        Suffix for the temporary file (defaults to that of ``path``), for writers that
        pick a format from the file name (matplotlib, OpenCV).

    Yields
    ------
    pathlib.Path
        Where to write. If the body raises, the temporary file is removed and ``path`` is
        left untouched.
    """
    dest = Path(path)
    dest.parent.mkdir(parents=True, exist_ok=True)
    # Hidden, unique, and keeping the real extension last so format-sniffing writers
    # (matplotlib, OpenCV, pyarrow) still see it.
    ext = dest.suffix if suffix is None else suffix
    tmp = dest.parent / f".{dest.stem}.{uuid.uuid4().hex[:12]}.partial{ext}"
    try:
        yield tmp
        if tmp.is_file():
            with open(tmp, "rb+") as handle:
                os.fsync(handle.fileno())
        os.replace(tmp, dest)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def remove_stale_partials(folder: str | os.PathLike) -> list[Path]:
    """Delete temporary files that :func:`atomic_path` left in ``folder`` when its process
    was killed mid-write (``.<stem>.<12 hex>.partial<ext>``); return what was removed.

    Only call this where no other process is writing into ``folder``.
    """
    import re

    pattern = re.compile(r"^\..+\.[0-9a-f]{12}\.partial(\.[^.]+)?$")
    removed = []
    for path in Path(folder).iterdir():
        if path.is_file() and pattern.match(path.name):
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
                removed.append(path)
    return removed


#: Resolution of every figure clogkit writes, dots per inch (one value for all commands).
FIGURE_DPI = 110

#: Metadata key that carries a figure's provenance, per format (others carry none).
FIGURE_PROVENANCE_KEY = {".png": "Description", ".svg": "Description", ".pdf": "Subject"}


def save_figure(
    fig,
    path: str | os.PathLike,
    *,
    dpi: int = FIGURE_DPI,
    close: bool = True,
    provenance: dict | None = None,
) -> Path:
    """Write a matplotlib figure atomically (format from the extension); close it.

    The one way clogkit writes figures: a crash mid-write never leaves a broken PNG.
    ``provenance`` (e.g. :func:`provenance`) is stored as JSON in the file's metadata
    (PNG and SVG ``Description``, PDF ``Subject``; see :data:`FIGURE_PROVENANCE_KEY`).
    """
    path = Path(path)
    key = FIGURE_PROVENANCE_KEY.get(path.suffix.lower())
    metadata = None
    if provenance is not None and key is not None:
        metadata = {key: json.dumps(to_jsonable(provenance), allow_nan=False)}
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, bbox_inches="tight", metadata=metadata)
    if close:
        import matplotlib.pyplot as plt

        plt.close(fig)
    return path


def atomic_write_text(path: str | os.PathLike, text: str, *, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically and return the path."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding=encoding)
    return Path(path)


def atomic_write_json(path: str | os.PathLike, obj: Any) -> Path:
    """Write ``obj`` as indented JSON to ``path`` atomically (NaN written as null)."""
    return atomic_write_text(path, json.dumps(to_jsonable(obj), indent=2, allow_nan=False) + "\n")


def to_jsonable(obj: Any) -> Any:
    """Turn NumPy scalars/arrays, paths and NaN into plain JSON-serialisable values."""
    import math

    import numpy as np

    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if obj is not None and not isinstance(obj, (str, int, float, bool)):
        try:
            import pandas as pd

            if obj is pd.NA or obj is pd.NaT:
                return None
        except ImportError:  # pragma: no cover - pandas is a dependency
            pass
        return str(obj)
    return obj


def _command_line() -> str:
    """This process's command line, the ``clogkit`` entry point by its name (not the path
    of the environment it happened to be installed in)."""
    import shlex

    args = list(sys.argv)
    if args and Path(args[0]).name == "clogkit":
        args[0] = "clogkit"
    return shlex.join(args)


def provenance(parameters: dict[str, Any] | None = None, *, command: str | None = None) -> dict:
    """A provenance record: clogkit version, command line, parameters, time, platform.

    Parameters
    ----------
    parameters : dict, optional
        The parameters that produced the output (anything JSON-serialisable).
    command : str, optional
        The command line; defaults to ``sys.argv`` joined.

    Returns
    -------
    dict
        ``{"clogkit_version", "command", "parameters", "created", "python", "platform"}``.
    """
    return {
        "clogkit_version": __version__,
        "command": command if command is not None else _command_line(),
        "parameters": to_jsonable(parameters or {}),
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "python": platform.python_version(),
        "platform": platform.platform(),
    }
