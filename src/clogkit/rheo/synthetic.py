"""Synthetic rheometer data with known truth, and export files in each reader layout.

The tests use these, and so does the sample-data script: compression curves that follow
the Hertz law exactly (plus optional noise, contact offset and baseline), torque records
with a static peak and a steady sliding part, strain tables and side-view image sequences
of a compressed cube, and writers that put a tidy table into faithful small files in the
TA TRIOS (LIMS and text/CSV), Anton Paar RheoCompass and generic CSV layouts read by
:func:`clogkit.io.rheometer.read_rheometer`. Everything random takes a ``seed``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd

from clogkit.io.atomic import atomic_path, atomic_write_text
from clogkit.rheo.hertz import hertz_force, resolve_diameter
from clogkit.units import unit_factor


def hertz_curve(
    *,
    E: float,
    nu: float,
    diameter: float | None = None,
    radius: float | None = None,
    geometry: str = "two-plates",
    max_travel: float = 1.0e-3,
    n_points: int = 400,
    contact_gap: float | None = None,
    approach: float = 0.3e-3,
    baseline: float = 0.0,
    noise: float = 0.0,
    unloading: bool = False,
    force_sign: float = 1.0,
    speed: float = 10e-6,
    step: str = "Axial compression",
    seed: int | None = None,
) -> pd.DataFrame:
    """A compression curve in the reader's tidy layout.

    Parameters
    ----------
    E, nu : float
        Young's modulus (Pa) and Poisson ratio.
    diameter, radius : float
        Exactly one (m).
    geometry : {"two-plates", "sphere-on-flat"}
        Force law; see :mod:`clogkit.rheo.hertz`.
    max_travel : float
        Plate travel past contact at the deepest point (m).
    n_points : int
        Points on the loading branch (as many again on unloading, if asked).
    contact_gap : float, optional
        Gap at first contact (m); default the diameter. Set it off the diameter to mimic
        an instrument gap zero error: the fit must find it.
    approach : float
        Travel before contact (m), the baseline part of the curve.
    baseline : float
        Force reading before contact (N), e.g. an untared transducer.
    noise : float
        Standard deviation of Gaussian force noise (N).
    unloading : bool
        Append the unloading branch (the same law retraced).
    force_sign : {1, -1}
        −1 writes compression as negative force, as some instruments do.
    speed : float
        Plate speed (m/s), which sets the ``time`` column.
    step : str
        Step name.
    seed : int, optional
        Seed of the noise.

    Returns
    -------
    pandas.DataFrame
        ``time`` (s), ``gap`` (m), ``normal_force`` (N), ``step``, ``step_index``; the
        truth is in ``attrs["truth"]`` (E, nu, diameter, geometry, contact_gap, baseline,
        contact_point = travel at contact from the first point).
    """
    rng = np.random.default_rng(seed)
    diameter = resolve_diameter(diameter, radius)
    contact_gap = diameter if contact_gap is None else contact_gap
    start_gap = contact_gap + approach
    travel = np.linspace(0.0, approach + max_travel, n_points)
    if unloading:
        travel = np.concatenate([travel, travel[-2::-1]])
    force = hertz_force(
        travel,
        E=E,
        nu=nu,
        geometry=geometry,
        diameter=diameter,
        contact_point=approach,
        baseline=baseline,
    )
    force = force + rng.normal(0.0, noise, travel.size) if noise > 0 else force
    time = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(travel)))]) / speed
    table = pd.DataFrame(
        {
            "time": time,
            "gap": start_gap - travel,
            "normal_force": force_sign * force,
            "step": step,
            "step_index": 0,
        }
    )
    table.attrs = {
        "source": "synthetic",
        "truth": {
            "E": E,
            "nu": nu,
            "diameter": diameter,
            "geometry": geometry,
            "contact_gap": contact_gap,
            "baseline": baseline,
            "contact_point": approach,
        },
    }
    return table


def friction_record(
    *,
    mu: float,
    radius: float,
    normal_force: float = 1.0,
    static_mu: float | None = None,
    duration: float = 120.0,
    n_points: int = 1200,
    peak_time: float = 5.0,
    relaxation_time: float = 3.0,
    torque_noise: float = 0.0,
    force_noise: float = 0.0,
    force_sign: float = 1.0,
    step: str = "Flow peak hold",
    seed: int | None = None,
) -> pd.DataFrame:
    """A torque record of two particles sliding at distance ``radius`` from the axis.

    The torque rises linearly to a static peak 2 N R μ_s at ``peak_time``, then relaxes
    exponentially to the sliding value 2 N R μ.

    Parameters
    ----------
    mu : float
        Sliding friction coefficient.
    radius : float
        Distance of each particle from the rheometer axis (m).
    normal_force : float
        Normal force N (N).
    static_mu : float, optional
        Static peak's coefficient; default 3 μ.
    duration, n_points, peak_time, relaxation_time : float, int, float, float
        Record length (s), samples, time of the static peak (s), decay time after it (s).
    torque_noise, force_noise : float
        Gaussian noise standard deviations (N·m, N).
    force_sign : {1, -1}
        −1 writes compression as negative force.
    step : str
        Step name.
    seed : int, optional
        Seed of the noise.

    Returns
    -------
    pandas.DataFrame
        ``time`` (s), ``normal_force`` (N), ``torque`` (N·m), ``step``, ``step_index``;
        truth in ``attrs["truth"]``.
    """
    rng = np.random.default_rng(seed)
    static_mu = 3.0 * mu if static_mu is None else static_mu
    time = np.linspace(0.0, duration, n_points)
    scale = 2.0 * normal_force * radius
    rising = scale * static_mu * time / peak_time
    decay = scale * (mu + (static_mu - mu) * np.exp(-(time - peak_time) / relaxation_time))
    torque = np.where(time <= peak_time, rising, decay)
    torque = torque + rng.normal(0.0, torque_noise, n_points) if torque_noise > 0 else torque
    force = np.full(n_points, normal_force)
    force = force + rng.normal(0.0, force_noise, n_points) if force_noise > 0 else force
    table = pd.DataFrame(
        {
            "time": time,
            "normal_force": force_sign * force,
            "torque": torque,
            "step": step,
            "step_index": 0,
        }
    )
    table.attrs = {
        "source": "synthetic",
        "truth": {
            "mu": mu,
            "static_mu": static_mu,
            "radius": radius,
            "normal_force": normal_force,
            "peak_time": peak_time,
            "relaxation_time": relaxation_time,
        },
    }
    return table


def strain_table(
    *,
    nu: float,
    max_strain: float = 0.1,
    n_points: int = 40,
    noise: float = 0.0,
    seed: int | None = None,
) -> pd.DataFrame:
    """Vertical and horizontal engineering strains of a compressed cube.

    Compression to ``max_strain`` and back; ε_h = −ν ε_v plus Gaussian noise of standard
    deviation ``noise`` on each strain. Columns ``vertical_strain, horizontal_strain``.
    """
    rng = np.random.default_rng(seed)
    half = np.linspace(0.0, -max_strain, n_points // 2 + 1)
    vertical = np.concatenate([half, half[-2::-1]])
    horizontal = -nu * vertical
    if noise > 0:
        vertical = vertical + rng.normal(0.0, noise, vertical.size)
        horizontal = horizontal + rng.normal(0.0, noise, vertical.size)
    return pd.DataFrame({"vertical_strain": vertical, "horizontal_strain": horizontal})


def _coverage(n: int, lo: float, hi: float) -> np.ndarray:
    """Fraction of each pixel [j − ½, j + ½] covered by the interval [lo, hi]."""
    edges = np.arange(n + 1) - 0.5
    return np.clip(np.minimum(edges[1:], hi) - np.maximum(edges[:-1], lo), 0.0, 1.0)


def cube_frames(
    *,
    nu: float,
    n_frames: int = 24,
    max_strain: float = 0.12,
    shape: tuple[int, int] = (240, 320),
    cube_size: tuple[float, float] = (140.0, 150.0),
    background: float = 200.0,
    cube: float = 90.0,
    plates: float = 30.0,
    blur: float = 1.2,
    noise: float = 2.0,
    seed: int | None = None,
) -> tuple[list[np.ndarray], pd.DataFrame]:
    """Side views of a cube compressed between two plates, with known heights and widths.

    The top plate fills the image above the cube and the bottom plate below it; the cube
    sits between them on a uniform background. The cube compresses to ``max_strain`` and
    back; its width follows w = w₀ (1 − ν ε_v). Rectangles are drawn with exact pixel
    coverage, then blurred (Gaussian, ``blur`` px), noised and rounded to uint8.

    Parameters
    ----------
    nu : float
        Poisson ratio of the cube.
    n_frames : int
        Frames (compression and decompression).
    max_strain : float
        Largest compressive vertical strain (positive number).
    shape : (int, int)
        Image height and width (px).
    cube_size : (float, float)
        Uncompressed cube height and width (px).
    background, cube, plates : float
        Grey levels.
    blur, noise : float
        Gaussian blur σ (px) and noise σ (grey levels).
    seed : int, optional
        Seed of the noise.

    Returns
    -------
    frames : list of numpy.ndarray
        Grey uint8 images, H×W.
    truth : pandas.DataFrame
        ``frame, height, width`` (px) and ``vertical_strain, horizontal_strain``.
    """
    from scipy.ndimage import gaussian_filter

    rng = np.random.default_rng(seed)
    rows, cols = shape
    h0, w0 = cube_size
    phase = np.linspace(0.0, 1.0, n_frames)
    vertical = -max_strain * np.sin(np.pi * phase)
    heights = h0 * (1.0 + vertical)
    widths = w0 * (1.0 - nu * vertical)
    # Bottom plate fixed; the top plate comes down. Off-integer centres on purpose.
    bottom = rows * 0.5 + h0 / 2 + 0.37
    centre_x = cols * 0.5 + 0.21
    frames = []
    for height, width in zip(heights, widths):
        top = bottom - height
        plate_rows = _coverage(rows, -1.0, top) + _coverage(rows, bottom, rows + 1.0)
        cube_rows = _coverage(rows, top, bottom)
        cube_cols = _coverage(cols, centre_x - width / 2, centre_x + width / 2)
        cube_cover = np.outer(cube_rows, cube_cols)
        plate_cover = np.repeat(plate_rows[:, None], cols, axis=1)
        image = (
            plates * plate_cover
            + cube * cube_cover
            + background * (1.0 - plate_cover - cube_cover)
        )
        image = gaussian_filter(image, blur) if blur > 0 else image
        if noise > 0:
            image = image + rng.normal(0.0, noise, image.shape)
        frames.append(np.clip(np.rint(image), 0, 255).astype(np.uint8))
    truth = pd.DataFrame(
        {
            "frame": np.arange(n_frames),
            "height": heights,
            "width": widths,
            "vertical_strain": vertical,
            "horizontal_strain": -nu * vertical,
        }
    )
    return frames, truth


# --------------------------------------------------------------------------- writers

#: Units each writer uses by default (what the instruments typically write).
DEFAULT_UNITS = {
    "trios-lims": {
        "time": "s",
        "gap": "mm",
        "displacement": "mm",
        "normal_force": "N",
        "torque": "g.cm",
    },
    "trios-text": {
        "time": "s",
        "gap": "µm",
        "displacement": "µm",
        "normal_force": "N",
        "torque": "µN.m",
    },
    "anton-paar": {
        "time": "s",
        "gap": "mm",
        "displacement": "mm",
        "normal_force": "N",
        "torque": "mN·m",
    },
    "generic": {
        "time": "s",
        "gap": "mm",
        "displacement": "mm",
        "normal_force": "N",
        "torque": "N.m",
    },
}

_QUANTITY = {
    "time": "time",
    "gap": "length",
    "displacement": "length",
    "normal_force": "force",
    "torque": "torque",
}

_TRIOS_NAMES = {
    "time": "Step time",
    "gap": "Gap",
    "displacement": "Displacement",
    "normal_force": "Axial force",
    "torque": "Torque",
}
_GENERIC_NAMES = {
    "time": "Time",
    "gap": "Gap",
    "displacement": "Displacement",
    "normal_force": "Normal force",
    "torque": "Torque",
}
_ANTON_PAAR = {
    "fr": {
        "result": "Résultat:",
        "project": "Projet:",
        "test": "Test:",
        "interval": "Intervalle et points de données:",
        "data": "Interval données:",
        "point": "Point No.",
        "time": "Intervalle Temps",
        "gap": "Entrefer",
        "displacement": "Déplacement",
        "normal_force": "Force Normale",
        "torque": "Couple",
        "state": "Etat",
        "invalid": "invalide",
        "temp": "Température",
    },
    "de": {
        "result": "Ergebnis:",
        "project": "Projekt:",
        "test": "Test:",
        "interval": "Intervall und Datenpunkte:",
        "data": "Intervalldaten:",
        "point": "Punkt Nr.",
        "time": "Intervallzeit",
        "gap": "Spalt",
        "displacement": "Verschiebung",
        "normal_force": "Normalkraft",
        "torque": "Drehmoment",
        "state": "Status",
        "invalid": "ungültig",
        "temp": "Temperatur",
    },
    "en": {
        "result": "Result:",
        "project": "Project:",
        "test": "Test:",
        "interval": "Interval and data points:",
        "data": "Interval data:",
        "point": "Point No.",
        "time": "Interval Time",
        "gap": "Gap",
        "displacement": "Displacement",
        "normal_force": "Normal Force",
        "torque": "Torque",
        "state": "Status",
        "invalid": "invalid",
        "temp": "Temperature",
    },
}


def _steps(table: pd.DataFrame) -> list[tuple[str, pd.DataFrame]]:
    if "step" not in table.columns:
        return [("Step 1", table)]
    return [(str(name), part) for name, part in table.groupby("step", sort=False)]


def _physical(table: pd.DataFrame) -> list[str]:
    return [c for c in _QUANTITY if c in table.columns]


def _in_units(values: np.ndarray, column: str, unit: str) -> np.ndarray:
    factor = unit_factor("gf" if unit == "g" else unit, _QUANTITY[column])
    return np.asarray(values, dtype=float) / factor


def _fmt(value: float, *, digits: int = 10, comma: bool = False) -> str:
    if not np.isfinite(value):
        return ""
    text = f"{value:.{digits}g}"
    return text.replace(".", ",") if comma else text


def write_trios_lims(
    table: pd.DataFrame, path: str | os.PathLike, *, units: dict[str, str] | None = None
) -> Path:
    """Write ``table`` as a TRIOS "Export to LIMS" file (tab, ``[Step]`` blocks).

    Each step gets ``Step name``, ``Number of points``, ``Variables`` and ``Units``
    lines and ``Data point`` rows, with the extra columns real exports carry (run time,
    temperature, hex status bits, date). ``units`` overrides :data:`DEFAULT_UNITS`.
    """
    units = {**DEFAULT_UNITS["trios-lims"], **(units or {})}
    lines = [
        "[Version]",
        "TA Instruments LIMS export format version\t0",
        "[Header]",
        "Document ID\tsynthetic",
        "Instrument name\t4010-0000",
        "Run date\t01/01/2024",
        "[Sample]",
        "Name\tsynthetic sphere",
        "[Geometry]",
        "[Geometry: Standard]",
        "Name\t25 mm parallel plate",
        "Diameter\t25.0 mm",
        "[Procedure]",
        "Procedure name\tsynthetic",
        "[Procedure: Steps]",
    ]
    steps = _steps(table)
    lines += [f"Step {k + 1}\t{name}" for k, (name, _part) in enumerate(steps)]
    lines += ["[Parameters]", "[Parameters: File Parameters]", "Operator\tclogkit"]
    for name, part in steps:
        cols = _physical(part)
        names = [
            "Run time",
            "Temperature",
            *[_TRIOS_NAMES[c] for c in cols],
            "Status bits",
            "Date and time",
        ]
        unit_row = ["s", "°C", *[units[c] for c in cols], "", ""]
        lines += [
            "[Step]",
            f"Step name\t{name}",
            f"Number of points\t{len(part)}",
            "Variables\t" + "\t".join(names),
            "Units\t" + "\t".join(unit_row),
        ]
        converted = {c: _in_units(part[c].to_numpy(), c, units[c]) for c in cols}
        time = part["time"].to_numpy(dtype=float) if "time" in part else np.zeros(len(part))
        for k in range(len(part)):
            cells = [
                _fmt(time[k] + 12.5),
                "25.0012",
                *[_fmt(converted[c][k]) for c in cols],
                "0xB6453",
                "1/1/2024 1:00:00 PM",
            ]
            lines.append("Data point\t" + "\t".join(cells))
    return atomic_write_text(path, "\n".join(lines) + "\n")


def write_trios_text(
    table: pd.DataFrame,
    path: str | os.PathLike,
    *,
    delimiter: str = "\t",
    units: dict[str, str] | None = None,
) -> Path:
    """Write ``table`` as a TRIOS plain-text (tab) or CSV (``delimiter=","``) export.

    A key–value preamble with parameter sections, then per step ``[step]``, the name
    (numbered ``Name - N`` as TRIOS does), a header line, a units line and the data,
    each step ending with a blank line. ``units`` overrides :data:`DEFAULT_UNITS`.
    """
    units = {**DEFAULT_UNITS["trios-text"], **(units or {})}
    d = delimiter
    steps = _steps(table)
    lines = [
        f"Filename{d}synthetic",
        f"Instrument name{d}AR2000",
        f"Operator{d}clogkit",
        f"rundate{d}01/01/2024",
        f"Sample name{d}synthetic",
        f"Geometry name{d}25 mm parallel plate",
        f"Procedure name{d}{steps[0][0]}",
        *[f"{d}{name}" for name, _part in steps[1:]],
        "proceduresegments" + d + "#".join(name for name, _part in steps),
        "[File Parameters]",
        f"Instrument type{d}AR2000",
        "[Geometry Parameters]",
        f"Diameter{d}25.0 mm",
        f"Gap{d}15000 µm",
        "[Gap Options]",
        f"Gap tolerance{d}4.00000e-3 mm",
    ]
    for k, (name, part) in enumerate(steps):
        cols = _physical(part)
        lines += [
            "[step]",
            f"{name} - {k + 1}",
            d.join(["Time", *[_TRIOS_NAMES[c] for c in cols], "Temperature"]),
            d.join(["s", *[units[c] for c in cols], "°C"]),
        ]
        converted = {c: _in_units(part[c].to_numpy(), c, units[c]) for c in cols}
        time = part["time"].to_numpy(dtype=float) if "time" in part else np.zeros(len(part))
        for j in range(len(part)):
            lines.append(
                d.join([_fmt(time[j] + 60.0), *[_fmt(converted[c][j]) for c in cols], "25.00"])
            )
        lines.append("")
    return atomic_write_text(path, "\n".join(lines) + "\n")


def write_anton_paar(
    table: pd.DataFrame,
    path: str | os.PathLike,
    *,
    language: str = "fr",
    units: dict[str, str] | None = None,
) -> Path:
    """Write ``table`` as an Anton Paar RheoCompass export.

    UTF-16 LE with a byte-order mark, CRLF line ends, tab-delimited, headers in
    ``language`` (``"fr"``, ``"de"`` or ``"en"``; decimal commas for fr and de), one
    ``Result:`` block with one interval per step, a second header line, a ``[unit]``
    line, and two invalid points at the start of each interval, as RheoCompass writes
    them. ``units`` overrides :data:`DEFAULT_UNITS`.
    """
    words = _ANTON_PAAR[language]
    comma = language != "en"
    units = {**DEFAULT_UNITS["anton-paar"], **(units or {})}
    lines = [
        f"{words['project']}\tclogkit synthetic",
        "",
        f"{words['test']}\tsphere",
        "",
        f"{words['result']}\tCompression 1",
        "",
    ]
    for k, (_name, part) in enumerate(_steps(table)):
        cols = _physical(part)
        names = [words["point"], *[words[c] for c in cols], words["temp"], words["state"]]
        lines += [
            f"{words['interval']}\t{k + 1}\t{len(part) + 2}",
            f"{words['data']}\t" + "\t".join(names),
            "\t" * len(names),
            "\t\t" + "\t".join([*(f"[{units[c]}]" for c in cols), "[°C]", ""]),
        ]
        width = len(names)
        for j in (1, 2):
            lines.append(f"\t{j}  ({words['invalid']})" + "\t" * (width - 1))
        converted = {c: _in_units(part[c].to_numpy(), c, units[c]) for c in cols}
        for j in range(len(part)):
            cells = [
                str(j + 3),
                *[_fmt(converted[c][j], digits=8, comma=comma) for c in cols],
                _fmt(21.0, comma=comma),
                "Dy_auto",
            ]
            lines.append("\t" + "\t".join(cells))
        lines.append("")
    text = "\r\n".join(lines) + "\r\n"
    with atomic_path(path) as tmp:
        tmp.write_bytes(b"\xff\xfe" + text.encode("utf-16-le"))
    return Path(path)


def write_generic_csv(
    table: pd.DataFrame,
    path: str | os.PathLike,
    *,
    units: dict[str, str] | None = None,
    names: dict[str, str] | None = None,
) -> Path:
    """Write ``table`` as a CSV whose header names quantity and unit, e.g. ``Gap (mm)``.

    ``units`` overrides :data:`DEFAULT_UNITS`; ``names`` overrides the header names
    (e.g. ``{"displacement": "displacement", "normal_force": "force"}``).
    """
    units = {**DEFAULT_UNITS["generic"], **(units or {})}
    names = {**_GENERIC_NAMES, **(names or {})}
    cols = _physical(table)
    lines = [",".join(f"{names[c]} ({units[c]})" for c in cols)]
    converted = {c: _in_units(table[c].to_numpy(), c, units[c]) for c in cols}
    for j in range(len(table)):
        lines.append(",".join(_fmt(converted[c][j]) for c in cols))
    return atomic_write_text(path, "\n".join(lines) + "\n")


def write_export(table: pd.DataFrame, path: str | os.PathLike, *, layout: str, **options) -> Path:
    """Write ``table`` in ``layout`` (one of :data:`clogkit.io.rheometer.LAYOUTS`)."""
    writers = {
        "trios-lims": write_trios_lims,
        "trios-text": write_trios_text,
        "anton-paar": write_anton_paar,
        "generic": write_generic_csv,
    }
    if layout not in writers:
        raise ValueError(f"unknown layout {layout!r}; choose from {', '.join(writers)}")
    return writers[layout](table, path, **options)
