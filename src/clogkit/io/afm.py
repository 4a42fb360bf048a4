"""AFM force curves as the instruments write them, read through :mod:`afmformats`.

`afmformats <https://afmformats.readthedocs.io>`_ (MIT) reads JPK ``.jpk-force``,
``.jpk-force-map``, ``.jpk-qi-data`` and ``.jpk-qi-series``, AFM Workshop ``.csv`` (single
curves and ``.zip`` maps), NT-MDT Nova ``.txt`` exports, Igor ``.ibw``, and its own ``.tab``
and HDF5 ``.h5`` exports. This module only wraps it: it turns every curve into a small
tidy table in SI units, and every failure (of any kind: afmformats raises
``BaseException`` subclasses for some broken files) into one :class:`~clogkit.errors.InputError`
line that names the file.

The physics (tip–sample separation, approach segment, Hertz fit) is in
:mod:`clogkit.rheo.afm`.
"""

from __future__ import annotations

import contextlib
import logging
import os
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd

from clogkit.errors import InputError, ParameterError

#: File endings that are AFM data and nothing else (``.csv``, ``.txt`` and ``.zip`` are
#: decided from the content, see :func:`is_afm_file`).
AFM_ONLY_SUFFIXES = (
    ".jpk-force",
    ".jpk-force-map",
    ".jpk-qi-data",
    ".jpk-qi-series",
    ".ibw",
    ".tab",
    ".h5",
    ".hdf5",
)

#: Metadata keys of afmformats copied into ``DataFrame.attrs`` (with these names).
_META_KEYS = {
    "spring constant": "spring_constant",
    "sensitivity": "sensitivity",
    "grid index x": "grid_index_x",
    "grid index y": "grid_index_y",
    "grid shape x": "grid_shape_x",
    "grid shape y": "grid_shape_y",
    "position x": "position_x",
    "position y": "position_y",
    "imaging mode": "modality",
    "format": "format",
    "instrument": "instrument",
}


@contextlib.contextmanager
def _quiet_afmformats():
    # afmformats logs a full traceback (logger.exception) before re-raising; the user gets
    # our one line instead.
    import afmformats.formats  # noqa: F401 - creates its loggers

    names = ["afmformats"] + [
        name for name in logging.root.manager.loggerDict if name.startswith("afmformats.")
    ]
    loggers = [logging.getLogger(name) for name in names]
    was = [logger.disabled for logger in loggers]
    for logger in loggers:
        logger.disabled = True
    try:
        yield
    finally:
        for logger, disabled in zip(loggers, was):
            logger.disabled = disabled


def _suffix(path: Path) -> str:
    name = path.name.lower()
    for suffix in AFM_ONLY_SUFFIXES:
        if name.endswith(suffix):
            return suffix
    return path.suffix.lower()


def is_afm_file(path: str | os.PathLike) -> bool:
    """Whether ``path`` should be read as AFM data rather than as a rheometer export.

    True for the endings in :data:`AFM_ONLY_SUFFIXES` and for any ``.zip`` (a JPK file or
    an AFM Workshop map; a ZIP that is neither is refused by :func:`read_afm`); for
    ``.csv`` and ``.txt``, true when the file is no rheometer export that
    :func:`clogkit.io.rheometer.detect_layout` recognises and afmformats has a recipe for
    it: an AFM Workshop CSV (first line ``Force-Distance Curve``), an NT-MDT Nova or
    Optics11 text export.
    """
    path = Path(path)
    suffix = _suffix(path)
    if suffix in AFM_ONLY_SUFFIXES or suffix == ".zip":
        return True
    if suffix not in (".csv", ".txt") or not path.is_file():
        return False
    from clogkit.errors import ClogkitError
    from clogkit.io.rheometer import detect_layout

    try:
        detect_layout(path)
        return False
    except ClogkitError:
        pass
    if suffix == ".csv":
        # afmformats' AFM Workshop recipe takes any .csv; the instrument's files open
        # with this title line.
        try:
            with open(path, "rb") as handle:
                head = handle.read(256).decode("latin-1")
        except OSError:
            return False
        return head.lstrip("\ufeff\r\n ").startswith("Force-Distance Curve")
    import afmformats.formats

    try:
        with _quiet_afmformats():
            afmformats.formats.get_recipe(path)
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException:  # afmformats raises BaseException subclasses
        return False
    return True


def _check_zip(path: Path) -> None:
    if not zipfile.is_zipfile(path):
        if _suffix(path) in (
            ".jpk-force",
            ".jpk-force-map",
            ".jpk-qi-data",
            ".jpk-qi-series",
            ".zip",
        ):
            raise InputError(path, "not a ZIP archive, so not a JPK or AFM Workshop map file")
        return
    try:
        with zipfile.ZipFile(path) as archive:
            names = archive.namelist()
    except (zipfile.BadZipFile, OSError, ValueError) as exc:
        raise InputError(path, f"broken ZIP archive ({exc})") from None
    jpk = any(n.endswith("header.properties") for n in names)
    workshop = any(n.lower().endswith(".csv") for n in names)
    if not (jpk or workshop):
        raise InputError(
            path,
            "a ZIP archive that is not a JPK file (no header.properties) nor an AFM "
            "Workshop map (no .csv inside)",
        )


def read_afm(
    path: str | os.PathLike,
    *,
    spring_constant: float | None = None,
    sensitivity: float | None = None,
) -> list[pd.DataFrame]:
    """Read every force curve in an AFM file.

    Parameters
    ----------
    path : str or os.PathLike
        A file afmformats reads (see the module docstring).
    spring_constant : float, optional
        Cantilever spring constant (N/m), for files that do not record it (AFM Workshop,
        NT-MDT) or to override the recorded one.
    sensitivity : float, optional
        Deflection sensitivity (m/V, afmformats' ``sensitivity``), for files whose
        deflection is in volts.

    Returns
    -------
    list of pandas.DataFrame
        One table per curve, in file order, with columns

        ``height`` (m)
            piezo height as measured (afmformats' ``height (measured)``).
        ``force`` (N)
            cantilever force, repulsive (pushing the tip away from the sample) positive.
        ``segment`` (int)
            0 for the approach (extend), 1 for the retract, more for dwell segments.
        ``time`` (s), when the file has it.

        ``DataFrame.attrs`` holds ``source`` (the path), ``curve`` (0-based index in the
        file), ``spring_constant`` (N/m or None), ``sensitivity``, ``modality``,
        ``format``, ``instrument`` and, for maps, ``grid_index_x/y``, ``grid_shape_x/y``
        and ``position_x/y`` (m).

    Raises
    ------
    InputError
        Naming the file, for anything afmformats cannot read (unknown or broken format, a
        ZIP that is not a JPK file, missing metadata: the message says which option gives
        it), or a curve without finite force and height.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "no such file")
    for name, value in (("spring_constant", spring_constant), ("sensitivity", sensitivity)):
        if value is not None and not (np.isfinite(value) and value > 0):
            raise ParameterError(f"{name} must be a positive number, got {value}")
    _check_zip(path)
    override = {}
    if spring_constant is not None:
        override["spring constant"] = float(spring_constant)
    if sensitivity is not None:
        override["sensitivity"] = float(sensitivity)

    import afmformats
    import afmformats.errors

    try:
        with _quiet_afmformats():
            recipe = afmformats.formats.get_recipe(path)
        kind = f"read as {recipe.maker} {recipe.descr}: "
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException:  # no recipe: load_data below says so in its own words
        kind = ""
    try:
        with _quiet_afmformats(), np.errstate(all="ignore"):
            datasets = afmformats.load_data(path, meta_override=override or None)
            curves = [_curve_table(data, index, path) for index, data in enumerate(datasets)]
    except InputError:
        raise
    except afmformats.errors.MissingMetaDataError as exc:
        keys = getattr(exc, "meta_keys", None) or []
        wanted = ", ".join(str(k) for k in keys) or "spring constant and sensitivity"
        raise InputError(
            path,
            f"{kind}the file does not record the {wanted}; give them "
            "(spring_constant=K in N/m, sensitivity=S in m/V)",
        ) from None
    except (KeyboardInterrupt, SystemExit, MemoryError):
        raise
    except BaseException as exc:  # afmformats raises BaseException subclasses
        detail = " ".join(str(exc).split())[:200] or type(exc).__name__
        raise InputError(path, f"{kind}not a readable AFM force-curve file ({detail})") from None
    if not curves:
        raise InputError(path, "no force curves in this file")
    return curves


def _curve_table(data, index: int, path: Path) -> pd.DataFrame:
    columns = list(data.columns)
    if "force" not in columns or "height (measured)" not in columns:
        raise InputError(
            path, f"curve {index} has no force and measured height (columns: {columns})"
        )
    table = pd.DataFrame(
        {
            "height": np.asarray(data["height (measured)"], dtype=float),
            "force": np.asarray(data["force"], dtype=float),
            "segment": np.asarray(data["segment"], dtype=int)
            if "segment" in columns
            else np.zeros(len(data["force"]), dtype=int),
        }
    )
    if "time" in columns:
        table["time"] = np.asarray(data["time"], dtype=float)
    meta = data.metadata
    attrs: dict = {"source": str(path), "curve": index}
    for key, name in _META_KEYS.items():
        value = meta.get(key) if hasattr(meta, "get") else None
        if isinstance(value, (np.floating, np.integer)):
            value = value.item()
        if isinstance(value, float) and not np.isfinite(value):
            value = None
        attrs[name] = value
    table.attrs = attrs
    return table
