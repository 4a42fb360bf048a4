"""Table contracts: the columns every stage of clogkit agrees on.

Each contract (``detections``, ``tracks``, ``trials``, ``pclog``, ``fits``,
``trajectory``) lists its required columns with a dtype family, and the optional columns
that have a fixed meaning where they appear. :func:`validate` checks a DataFrame against a
contract; :func:`read_table` and :func:`write_table` move tables to and from CSV and
Parquet, writing atomically and recording provenance (clogkit version, command,
parameters): in the Parquet schema metadata under the key ``clogkit``, or for CSV in a
sidecar ``<file>.meta.json``.

Dtype families: ``int`` (any integer, or a float column holding whole numbers, as CSV
round trips may give), ``float`` (any real number), ``bool`` (booleans; for a *nullable*
column also missing values), ``str`` (text/categorical).

Columns
-------
detections
    ``frame`` (int), ``x, y, r`` (float, px, image coordinates: x right, y down); optional
    quality columns ``mass, score`` and the flags ``edge`` (cut by the frame edge) and
    ``wall`` (cut by a hopper wall).
tracks
    detections plus ``particle`` (int id), ``vx, vy`` (px per frame).
trials
    one row per trial: ``trial, source, kind`` (experiment|simulation), ``material``
    (emulsion|hydrogel|bubble-model), ``outcome`` (drained|clogged|unfinished|ambiguous),
    ``n_initial, n_remaining``, ``clogged`` (nullable bool: empty unless the outcome is
    drained or clogged), ``arch_size`` (0 when drained), ``t_end``, ``d, d_std, w,
    w_over_d, hopper_angle_deg``, ``length_unit`` (px|mm|um|R); condition columns where
    they apply: ``g_over_f0, f0`` (simulation), ``tilt_deg`` (hydrogel),
    ``delta_over_d``; ``w_err`` (px) and ``geometry`` (auto|file) on video trials.
    Other columns pass through untouched.
pclog
    one row per condition: condition columns, ``w_over_d, n_trials, n_clogged, p_clog,
    p_lo, p_hi``.
fits
    one row per series: series columns, ``a, a_lo, a_hi, b, b_lo, b_hi, method``, for
    P(w/d) = 1 / (1 + exp((w/d − a)/b)).
trajectory
    simulation, Parquet: ``t, particle, x, y, vx, vy, r`` in simulation units (y up,
    exit centred at the origin).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from clogkit.errors import InputError, TableError
from clogkit.io.atomic import atomic_path, atomic_write_json, provenance


@dataclass(frozen=True)
class Column:
    """One column of a contract: name, dtype family, nullability and a description."""

    name: str
    dtype: str  # "int" | "float" | "bool" | "str"
    description: str = ""
    nullable: bool = False


def _cols(*specs: tuple) -> tuple[Column, ...]:
    return tuple(Column(*spec) for spec in specs)


DETECTIONS = _cols(
    ("frame", "int", "frame index, from 0"),
    ("x", "float", "centre x, px (right)"),
    ("y", "float", "centre y, px (down)"),
    ("r", "float", "radius, px"),
)
TRACKS = (
    *DETECTIONS,
    *_cols(
        ("particle", "int", "track id"),
        ("vx", "float", "velocity x, px per frame", True),
        ("vy", "float", "velocity y, px per frame", True),
    ),
)
TRIALS = _cols(
    ("trial", "str", "trial identifier"),
    ("source", "str", "video file or simulation run the trial came from"),
    ("kind", "str", "experiment | simulation"),
    ("material", "str", "emulsion | hydrogel | bubble-model"),
    ("outcome", "str", "drained | clogged | unfinished | ambiguous"),
    ("n_initial", "int", "particles at the start of the trial"),
    ("n_remaining", "int", "particles left in the hopper at the end"),
    ("clogged", "bool", "True if clogged, False if drained, empty otherwise", True),
    ("arch_size", "int", "particles in the clogging arch (0 when drained)", True),
    ("t_end", "float", "time the trial ended (frames/s for videos, model time for runs)", True),
    ("d", "float", "mean particle diameter, in length_unit", True),
    ("d_std", "float", "standard deviation of the diameters, in length_unit", True),
    ("w", "float", "exit width, in length_unit", True),
    ("w_over_d", "float", "exit width over mean diameter", True),
    ("hopper_angle_deg", "float", "mean wall angle to the horizontal, degrees", True),
    ("length_unit", "str", "px | mm | um | R"),
)
#: Optional trial columns with a fixed meaning (validated only where present).
TRIALS_OPTIONAL = _cols(
    ("g_over_f0", "float", "gravity over contact stiffness (simulation)", True),
    ("f0", "float", "contact stiffness F0 (simulation)", True),
    ("tilt_deg", "float", "chamber tilt to the horizontal, degrees (hydrogel)", True),
    ("delta_over_d", "float", "softness: self-weight deformation over diameter", True),
    ("seed", "int", "random seed of a simulation", True),
    ("dt", "float", "time step of a simulation", True),
    ("steps", "int", "RK4 steps taken", True),
    ("w_err", "float", "uncertainty of w from the hopper fit, px (videos)", True),
    ("geometry", "str", "where the hopper came from: auto (fitted) | file (videos)"),
    ("axis_tilt_deg", "float", "funnel axis from the image vertical, degrees (videos)", True),
    ("look", "str", "the detector look that found the particles (videos)"),
)
PCLOG = _cols(
    ("w_over_d", "float", "exit width over diameter (bin centre when binned)"),
    ("n_trials", "int", "trials at this point"),
    ("n_clogged", "int", "clogged trials at this point"),
    ("p_clog", "float", "n_clogged / n_trials"),
    ("p_lo", "float", "lower end of the confidence interval", True),
    ("p_hi", "float", "upper end of the confidence interval", True),
)
FITS = _cols(
    ("a", "float", "sigmoid centre: w/d where P_clog = 1/2"),
    ("a_lo", "float", "lower confidence limit of a", True),
    ("a_hi", "float", "upper confidence limit of a", True),
    ("b", "float", "sigmoid width"),
    ("b_lo", "float", "lower confidence limit of b", True),
    ("b_hi", "float", "upper confidence limit of b", True),
    ("method", "str", "fit method (ls | mle)"),
)
TRAJECTORY = _cols(
    ("t", "float", "time, simulation units"),
    ("particle", "int", "droplet index"),
    ("x", "float", "x, simulation units"),
    ("y", "float", "y, simulation units (up)"),
    ("vx", "float", "velocity x"),
    ("vy", "float", "velocity y"),
    ("r", "float", "radius"),
)

CONTRACTS: dict[str, tuple[Column, ...]] = {
    "detections": DETECTIONS,
    "tracks": TRACKS,
    "trials": TRIALS,
    "pclog": PCLOG,
    "fits": FITS,
    "trajectory": TRAJECTORY,
}
OPTIONAL: dict[str, tuple[Column, ...]] = {"trials": TRIALS_OPTIONAL}

#: The particle materials of the lab's videos (and of the synthetic ones that imitate them).
MATERIALS = ("emulsion", "hydrogel")

#: Allowed values of the categorical trial columns.
TRIAL_VALUES = {
    "kind": ("experiment", "simulation"),
    "material": (*MATERIALS, "bubble-model"),
    "outcome": ("drained", "clogged", "unfinished", "ambiguous"),
    "length_unit": ("px", "mm", "um", "R"),
    "geometry": ("auto", "file"),
}

_PANDAS_DTYPE = {"int": "Int64", "float": "float64", "bool": "boolean", "str": "string"}


def columns(kind: str) -> list[str]:
    """Names of the required columns of contract ``kind``, in order."""
    return [c.name for c in _contract(kind)]


def _contract(kind: str) -> tuple[Column, ...]:
    try:
        return CONTRACTS[kind]
    except KeyError:
        raise ValueError(f"unknown table kind {kind!r}; known: {', '.join(CONTRACTS)}") from None


def _matches(series: pd.Series, column: Column) -> bool:
    values = series.dropna() if column.nullable else series
    if not column.nullable and series.isna().any():
        return False
    if len(values) == 0:
        return True
    dtype = series.dtype
    if column.dtype == "float":
        return pd.api.types.is_numeric_dtype(dtype) and not pd.api.types.is_bool_dtype(dtype)
    if column.dtype == "int":
        if pd.api.types.is_bool_dtype(dtype):
            return False
        if pd.api.types.is_integer_dtype(dtype):
            return True
        if pd.api.types.is_float_dtype(dtype):
            return bool(np.all(np.mod(values.to_numpy(dtype=float), 1.0) == 0.0))
        return False
    if column.dtype == "bool":
        if pd.api.types.is_bool_dtype(dtype):
            return True
        return bool(values.map(lambda v: isinstance(v, (bool, np.bool_))).all())
    if column.dtype == "str":
        return bool(values.map(lambda v: isinstance(v, str)).all())
    raise ValueError(f"unknown dtype family {column.dtype!r}")


def validate(df: pd.DataFrame, kind: str, *, name: str | None = None) -> pd.DataFrame:
    """Check ``df`` against contract ``kind``; return it unchanged if it passes.

    Parameters
    ----------
    df : pandas.DataFrame
    kind : {"detections", "tracks", "trials", "pclog", "fits", "trajectory"}
    name : str, optional
        What to call the table in the message (e.g. its file name).

    Raises
    ------
    TableError
        Naming every missing column, every column of the wrong type (or with missing
        values where none are allowed), and, for trials, unknown category values.

    Examples
    --------
    >>> import pandas as pd
    >>> validate(pd.DataFrame({"frame": [0], "x": [1.0], "y": [2.0], "r": [3.0]}), "detections")
       frame    x    y    r
    0      0  1.0  2.0  3.0
    """
    label = name or f"{kind} table"
    if not isinstance(df, pd.DataFrame):
        raise TableError(f"{label}: expected a pandas DataFrame, got {type(df).__name__}")
    contract = _contract(kind)
    missing = [c.name for c in contract if c.name not in df.columns]
    problems = []
    if missing:
        problems.append(
            "missing column" + ("s " if len(missing) > 1 else " ") + ", ".join(missing)
        )
    mistyped = []
    for column in (*contract, *OPTIONAL.get(kind, ())):
        if column.name in df.columns and not _matches(df[column.name], column):
            hint = (
                " (has missing values)"
                if df[column.name].isna().any() and not column.nullable
                else ""
            )
            mistyped.append(f"{column.name} should be {column.dtype}{hint}")
    if mistyped:
        problems.append("wrong type: " + "; ".join(mistyped))
    if kind == "trials":
        for col, allowed in TRIAL_VALUES.items():
            if col in df.columns:
                bad = sorted(set(df[col].dropna().astype(str)) - set(allowed))
                if bad:
                    problems.append(
                        f"{col} has unknown value(s) {', '.join(bad)} "
                        f"(allowed: {', '.join(allowed)})"
                    )
    if problems:
        raise TableError(f"{label} does not meet the {kind} contract: " + "; ".join(problems))
    return df


def coerce(df: pd.DataFrame, kind: str) -> pd.DataFrame:
    """Cast the contract's columns of ``df`` to their canonical pandas dtypes.

    Integers become nullable ``Int64`` where the column is nullable, booleans nullable
    ``boolean``; other columns are untouched. Call after :func:`validate`.
    """
    out = df.copy()
    for column in (*_contract(kind), *OPTIONAL.get(kind, ())):
        if column.name not in out.columns:
            continue
        if column.dtype == "int" and not column.nullable and not out[column.name].isna().any():
            out[column.name] = out[column.name].astype("int64")
        elif column.dtype == "bool":
            out[column.name] = out[column.name].map(_to_bool).astype("boolean")
        elif column.dtype == "str":
            out[column.name] = (
                out[column.name].astype(object).where(out[column.name].notna(), None)
            )
        else:
            out[column.name] = out[column.name].astype(_PANDAS_DTYPE[column.dtype])
    return out


def _to_bool(value: Any) -> Any:
    if value is None or (isinstance(value, float) and np.isnan(value)) or value is pd.NA:
        return pd.NA
    if isinstance(value, str):
        lowered = value.strip().lower()
        if lowered in ("true", "1", "yes"):
            return True
        if lowered in ("false", "0", "no"):
            return False
        if lowered == "":
            return pd.NA
        raise TableError(f"cannot read {value!r} as a boolean")
    return bool(value)


def sidecar_path(path: str | os.PathLike) -> Path:
    """Where the provenance of a CSV table is stored: ``<file>.meta.json``."""
    path = Path(path)
    return path.with_name(path.name + ".meta.json")


def write_table(
    df: pd.DataFrame,
    path: str | os.PathLike,
    *,
    kind: str | None = None,
    parameters: dict | None = None,
    command: str | None = None,
) -> Path:
    """Write a table atomically to CSV or Parquet (by extension), with provenance.

    Parameters
    ----------
    df : pandas.DataFrame
    path : str or os.PathLike
        ``.csv`` or ``.parquet``.
    kind : str, optional
        Validate against this contract first (nothing is written if it fails).
    parameters : dict, optional
        Parameters that produced the table; stored with the clogkit version and command.
    command : str, optional
        Command line to record (default: ``sys.argv``).

    Returns
    -------
    pathlib.Path
    """
    path = Path(path)
    if kind is not None:
        validate(df, kind, name=path.name)
    meta = provenance(parameters, command=command)
    if kind is not None:
        meta["table"] = kind
    suffix = path.suffix.lower()
    if suffix == ".csv":
        with atomic_path(path) as tmp:
            df.to_csv(tmp, index=False)
        atomic_write_json(sidecar_path(path), meta)
    elif suffix in (".parquet", ".pq"):
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_pandas(df, preserve_index=False)
        existing = table.schema.metadata or {}
        table = table.replace_schema_metadata({**existing, b"clogkit": json.dumps(meta).encode()})
        with atomic_path(path) as tmp:
            pq.write_table(table, tmp)
    else:
        raise InputError(path, "unsupported table format (use .csv or .parquet)")
    return path


def read_table(path: str | os.PathLike, kind: str | None = None) -> pd.DataFrame:
    """Read a CSV or Parquet table, optionally validating and coercing it to a contract.

    Raises
    ------
    InputError
        If the file is missing, unreadable or empty.
    TableError
        If ``kind`` is given and the table does not meet the contract (the message names
        the file and the columns).
    """
    path = Path(path)
    if not path.exists():
        raise InputError(path, "no such file")
    suffix = path.suffix.lower()
    try:
        if suffix == ".csv":
            df = pd.read_csv(path, keep_default_na=True)
        elif suffix in (".parquet", ".pq"):
            df = pd.read_parquet(path)
        else:
            raise InputError(path, "unsupported table format (use .csv or .parquet)")
    except InputError:
        raise
    except pd.errors.EmptyDataError:
        raise InputError(path, "the file is empty") from None
    except Exception as exc:  # parser errors of pandas/pyarrow come in many types
        raise InputError(
            path, f"cannot be read as a table ({type(exc).__name__}: {exc})"
        ) from None
    if kind is not None:
        validate(df, kind, name=str(path))
        df = coerce(df, kind)
    return df


def read_provenance(path: str | os.PathLike) -> dict | None:
    """The provenance recorded with a table by :func:`write_table`, or None."""
    path = Path(path)
    if path.suffix.lower() == ".csv":
        meta = sidecar_path(path)
        return json.loads(meta.read_text()) if meta.exists() else None
    import pyarrow.parquet as pq

    metadata = pq.read_schema(path).metadata or {}
    raw = metadata.get(b"clogkit")
    return json.loads(raw) if raw else None


def empty(kind: str) -> pd.DataFrame:
    """An empty DataFrame with the required columns of ``kind`` in canonical dtypes."""
    return pd.DataFrame({c.name: pd.Series(dtype=_PANDAS_DTYPE[c.dtype]) for c in _contract(kind)})
