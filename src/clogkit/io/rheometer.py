"""Readers for rheometer exports: one tidy table in SI units, whatever the instrument wrote.

Supported layouts (detected from the file's content, not its name):

``trios-lims``
    TA Instruments TRIOS "Export to LIMS" text: ``[Section]`` headers, then one ``[Step]``
    block per step with ``Step name``, ``Number of points``, a ``Variables`` line, a
    ``Units`` line and ``Data point`` rows, all tab-delimited.
``trios-text``
    TA Instruments TRIOS plain ``.txt`` (tab) or ``.csv`` (comma) export: a key–value
    preamble and ``[...]`` parameter sections, then per-step blocks ``[step]``, the step
    name, a header line, a units line and the data, up to a blank line.
``anton-paar``
    Anton Paar RheoCompass export: UTF-16 with a byte-order mark, tab-delimited, headers
    in the user's language (English, French, German), decimal commas; ``Result:`` blocks
    split into intervals, each with a header line (possibly continued on a second line), a
    units line with ``[unit]`` cells, and data rows; rows flagged invalid and the
    waveform continuation rows of oscillation points are dropped.
``generic``
    A delimited text file (comma, semicolon or tab) whose header names each quantity with
    its unit, e.g. ``Gap (mm)``, ``Normal force (N)``, ``displacement (um)``,
    ``force [nN]``. Lines starting with ``#`` are comments. With a semicolon or tab
    delimiter, decimal commas are accepted.

Units are read from the file (units row or header) and converted with
:func:`clogkit.units.unit_factor`; TA's ``g`` for gram-force is read as ``gf``.
"""

from __future__ import annotations

import codecs
import csv
import io
import math
import os
import re
import unicodedata
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from clogkit.errors import InputError, ParameterError
from clogkit.units import unit_factor

#: Physical columns of the tidy table, in order, with the quantity of their unit.
TIDY_COLUMNS = {
    "time": "time",
    "gap": "length",
    "displacement": "length",
    "normal_force": "force",
    "torque": "torque",
}

#: Header names (lower case, accents removed) recognised for each tidy column, in order of
#: preference: the first name that is present *and* carries a unit of the right kind wins.
#: Time prefers the time within the step, as compression curves are per step.
COLUMN_NAMES = {
    "time": [
        "step time",
        "interval time",
        "intervalle temps",
        "intervallzeit",
        "time",
        "run time",
        "temps",
        "zeit",
        "tiempo",
        "tempo",
    ],
    "gap": [
        "gap",
        "entrefer",
        "spalt",
        "spaltbreite",
        "messspalt",
        "gap distance",
        "abstand",
        "distance",
    ],
    "displacement": [
        "displacement",
        "axial displacement",
        "plate displacement",
        "travel",
        "plate travel",
        "deplacement",
        "verschiebung",
        "weg",
        "indentation",
    ],
    "normal_force": [
        "axial force",
        "normal force",
        "force normale",
        "normalkraft",
        "force",
        "kraft",
        "fn",
        "f_n",
        "load",
    ],
    "torque": ["torque", "couple", "drehmoment", "moment", "par"],
}

LAYOUTS = ("trios-lims", "trios-text", "anton-paar", "generic")

_EXPECTED_LAYOUTS = (
    "expected a TA TRIOS export ('[Step]' blocks with Variables/Units lines, or a text/CSV "
    "export with '[step]' blocks), an Anton Paar RheoCompass export (tab-delimited "
    "intervals with a '[unit]' row), or a CSV whose header names quantity and unit, e.g. "
    "'Gap (mm)', 'Normal force (N)'"
)

# "Interval and data points:\t1\t60" in any language: a label, then two integers.
_AP_INTERVAL = re.compile(r"^[^\t]+:\t\s*\d+\s*\t\s*\d+\s*$")
_AP_RESULT_LABELS = ("result", "resultat", "ergebnis", "resultado", "risultato")
_HEADER_WITH_UNIT = re.compile(r"^\s*(.*?)\s*[\(\[]\s*([^\)\]]*?)\s*[\)\]]\s*$")
# Invalid points in RheoCompass: "1  (invalide)", "1  (invalid)", "1  (ungültig)".
_POINT_NUMBER = re.compile(r"^\s*\d+\s*$")


@dataclass
class _Block:
    """One step of raw text cells: names, units and data rows."""

    name: str
    names: list[str]
    units: list[str]
    rows: list[list[str]]
    aliases: list[str] = field(default_factory=list)
    decimal_comma: bool = False


def _normalise(name: str) -> str:
    text = unicodedata.normalize("NFKD", name)
    text = "".join(ch for ch in text if not unicodedata.combining(ch))
    return " ".join(text.replace("_", " ").lower().split())


def _read_text(path: Path) -> str:
    """The file's text, whatever its encoding; an InputError for bytes that are no text."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputError(path, f"cannot be read ({exc.strerror or exc})") from None
    if raw.startswith((b"PK\x03\x04", b"PK\x05\x06")):
        raise InputError(
            path,
            "a ZIP archive (an AFM .jpk-force or map file?), not a rheometer text export",
        )
    try:
        if raw.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
            text = raw.decode("utf-16")
        elif raw.startswith(codecs.BOM_UTF8):
            text = raw[len(codecs.BOM_UTF8) :].decode("utf-8")
        elif b"\x00" in raw[:200]:
            # UTF-16 without a BOM: every other byte of ASCII text is zero.
            text = raw.decode("utf-16-le" if raw[1:2] == b"\x00" else "utf-16-be")
        else:
            try:
                text = raw.decode("utf-8")
            except UnicodeDecodeError:
                # Older Windows exports write µ and ° in cp1252.
                text = raw.decode("cp1252", errors="replace")
    except UnicodeDecodeError as exc:
        raise InputError(
            path,
            f"not a text export: the bytes look like {exc.encoding.upper()} but byte "
            f"{exc.start} is not valid {exc.encoding.upper()}",
        ) from None
    if "\x00" in text:
        raise InputError(path, "not a text export: it holds NUL characters (a binary file?)")
    return text


def detect_layout(path: str | os.PathLike) -> str:
    """Name the export layout of a rheometer file.

    Parameters
    ----------
    path : str or os.PathLike
        The export file.

    Returns
    -------
    str
        One of :data:`LAYOUTS`.

    Raises
    ------
    InputError
        If the file is missing or is none of the supported layouts.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "no such file")
    return _detect(_read_text(path).splitlines(), path)


def _detect(lines: list[str], path: Path) -> str:
    stripped = [line.strip() for line in lines]
    lowered = [line.lower() for line in stripped]
    if "[step]" in lowered:
        if any(line.startswith("Variables\t") for line in lines):
            return "trios-lims"
        return "trios-text"
    if any(_AP_INTERVAL.match(line) for line in lines):
        return "anton-paar"
    header = next((s for s in stripped if s and not s.startswith("#")), None)
    if header is not None:
        cells = _split(header, _sniff_delimiter(header))
        if any(_HEADER_WITH_UNIT.match(cell) for cell in cells):
            return "generic"
    raise InputError(path, f"unrecognised rheometer export layout; {_EXPECTED_LAYOUTS}")


def _sniff_delimiter(line: str) -> str:
    counts = {delim: line.count(delim) for delim in ("\t", ";", ",")}
    best = max(counts, key=lambda d: counts[d])
    return best if counts[best] else ","


def _split(line: str, delimiter: str) -> list[str]:
    try:
        return next(csv.reader(io.StringIO(line), delimiter=delimiter), [])
    except csv.Error:
        # A field over the csv module's size limit (a 1 MB line): no quoting to honour
        # in a cell that long, so a plain split reads it the same.
        return line.split(delimiter)


def _parse_trios_lims(lines: list[str], path: Path) -> tuple[list[_Block], dict]:
    metadata: dict[str, str] = {}
    blocks: list[_Block] = []
    i, n = 0, len(lines)
    while i < n:
        line = lines[i]
        if line.strip().lower() != "[step]":
            cells = line.split("\t")
            if len(cells) >= 2 and not line.startswith("["):
                metadata.setdefault(cells[0].strip(), cells[1].strip())
            i += 1
            continue
        name, names, units, rows = "", [], [], []
        i += 1
        while (
            i < n
            and lines[i].strip().lower() != "[step]"
            and not (lines[i].startswith("[") and lines[i].strip().endswith("]"))
        ):
            cells = lines[i].rstrip("\r\n").split("\t")
            key = cells[0].strip()
            if key == "Step name":
                name = cells[1].strip() if len(cells) > 1 else ""
            elif key == "Variables":
                names = [c.strip() for c in cells[1:]]
            elif key == "Units":
                units = [c.strip() for c in cells[1:]]
            elif key == "Data point":
                rows.append(cells[1:])
            i += 1
        if not names:
            raise InputError(path, f"[Step] block {name!r} has no 'Variables' line")
        blocks.append(_Block(name or f"step {len(blocks) + 1}", names, units, rows))
    return blocks, metadata


def _parse_trios_text(lines: list[str], path: Path) -> tuple[list[_Block], dict]:
    first = next((line for line in lines if line.strip()), "")
    delimiter = "\t" if "\t" in first else _sniff_delimiter(first)
    metadata: dict[str, str] = {}
    blocks: list[_Block] = []
    i, n = 0, len(lines)
    while i < n:
        if lines[i].strip().lower() != "[step]":
            cells = _split(lines[i], delimiter)
            if len(cells) >= 2 and cells[0].strip() and not lines[i].startswith("["):
                metadata.setdefault(cells[0].strip(), cells[1].strip())
            i += 1
            continue
        i += 1
        # Name line, header line, units line, then data up to a blank line.
        name_cells = _split(lines[i], delimiter) if i < n else []
        name = next((c.strip() for c in name_cells if c.strip()), f"step {len(blocks) + 1}")
        if i + 1 >= n:
            raise InputError(path, f"step {name!r} has no header line")
        names = [c.strip() for c in _split(lines[i + 1], delimiter)]
        i += 2
        units: list[str] = []
        if i < n and lines[i].strip() and not _looks_numeric(_split(lines[i], delimiter)):
            units = [c.strip() for c in _split(lines[i], delimiter)]
            i += 1
        rows = []
        while i < n and lines[i].strip() and lines[i].strip().lower() != "[step]":
            rows.append(_split(lines[i], delimiter))
            i += 1
        block = _Block(name, names, units, rows, decimal_comma=delimiter != ",")
        # TRIOS numbers steps "Name - 3"; the bare name also selects the step.
        block.aliases.append(re.sub(r"\s+-\s+\d+$", "", name))
        blocks.append(block)
    return blocks, metadata


def _looks_numeric(cells: list[str]) -> bool:
    filled = [c.strip() for c in cells if c.strip()]
    if not filled:
        return False
    numeric = sum(_to_float(c, decimal_comma=True) is not None for c in filled)
    return numeric >= len(filled) / 2


def _to_float(cell: str, *, decimal_comma: bool) -> float | None:
    text = cell.strip()
    if decimal_comma and "," in text and "." not in text:
        text = text.replace(",", ".")
    try:
        return float(text)
    except ValueError:
        return None


def _parse_anton_paar(lines: list[str], path: Path) -> tuple[list[_Block], dict]:
    metadata: dict[str, str] = {}
    blocks: list[_Block] = []
    result = ""
    i, n = 0, len(lines)
    while i < n:
        line = lines[i].rstrip("\r\n")
        if _AP_INTERVAL.match(line):
            interval = int(line.split("\t")[1])
            if i + 1 >= n:
                raise InputError(path, f"interval {interval} has no header line")
            names = [c.strip() for c in lines[i + 1].rstrip("\r\n").split("\t")[1:]]
            i += 2
            units: list[str] = []
            # Header continuation lines (e.g. "Sinusoïdes") until the "[unit]" line.
            while i < n and lines[i].rstrip("\r\n"):
                cells = lines[i].rstrip("\r\n").split("\t")[1:]
                if any(c.strip().startswith("[") for c in cells):
                    units = [c.strip().strip("[]") for c in cells]
                    i += 1
                    break
                names = [
                    f"{a} {b.strip()}".strip() if b.strip() else a
                    for a, b in zip(names, [*cells, *[""] * len(names)])
                ]
                i += 1
            rows = []
            point_column = bool(names) and _normalise(names[0]).startswith(
                ("point", "punkt", "pt", "no")
            )
            while i < n and lines[i].rstrip("\r\n") and not _AP_INTERVAL.match(lines[i]):
                cells = lines[i].rstrip("\r\n").split("\t")[1:]
                # Waveform continuation rows have no point number; invalid points read
                # "3  (invalide)": neither is a data point.
                if not point_column or _POINT_NUMBER.match(cells[0] if cells else ""):
                    rows.append(cells)
                i += 1
            label = f"{result}, interval {interval}" if result else f"interval {interval}"
            block = _Block(label, names, units, rows, decimal_comma=True)
            if result:
                block.aliases.append(result)
            blocks.append(block)
            continue
        cells = line.split("\t")
        if len(cells) >= 2 and cells[0].strip().endswith(":"):
            key = cells[0].strip().rstrip(":").strip()
            if _normalise(key) in _AP_RESULT_LABELS:
                result = cells[1].strip()
            else:
                metadata.setdefault(key, cells[1].strip())
        i += 1
    return blocks, metadata


def _parse_generic(lines: list[str], path: Path) -> tuple[list[_Block], dict]:
    content = [line for line in lines if line.strip() and not line.lstrip().startswith("#")]
    delimiter = _sniff_delimiter(content[0])
    header = [c.strip() for c in _split(content[0], delimiter)]
    names, units = [], []
    for cell in header:
        match = _HEADER_WITH_UNIT.match(cell)
        names.append(match.group(1) if match else cell)
        units.append(match.group(2) if match else "")
    rows = [_split(line, delimiter) for line in content[1:]]
    block = _Block(path.stem, names, units, rows, decimal_comma=delimiter != ",")
    return [block], {}


_PARSERS = {
    "trios-lims": _parse_trios_lims,
    "trios-text": _parse_trios_text,
    "anton-paar": _parse_anton_paar,
    "generic": _parse_generic,
}


def _unit_to_si(unit: str, quantity: str) -> float:
    cleaned = unit.strip().replace(" ", "")
    if quantity == "force" and cleaned in ("g", "kg", "mg"):
        # TA instruments write gram-force as plain "g".
        cleaned += "f"
    return unit_factor(cleaned, quantity)


def _column_values(block: _Block, j: int) -> np.ndarray:
    values = np.full(len(block.rows), np.nan)
    for k, row in enumerate(block.rows):
        if j < len(row):
            value = _to_float(row[j], decimal_comma=block.decimal_comma)
            # "inf" and overflowing numbers are no measurement: read as missing.
            if value is not None and math.isfinite(value):
                values[k] = value
    return values


def _block_table(block: _Block, path: Path) -> tuple[pd.DataFrame, dict, dict]:
    normalised = [_normalise(name) for name in block.names]
    units = [*block.units, *[""] * max(0, len(block.names) - len(block.units))]
    data: dict[str, np.ndarray] = {}
    sources: dict[str, tuple[str, str]] = {}
    unitless: dict[str, str] = {}
    for target, quantity in TIDY_COLUMNS.items():
        for candidate in COLUMN_NAMES[target]:
            for j, name in enumerate(normalised):
                if name != candidate or target in data:
                    continue
                if not units[j].strip():
                    unitless.setdefault(target, block.names[j])
                    continue
                try:
                    factor = _unit_to_si(units[j], quantity)
                except ParameterError:
                    continue  # same name, another quantity (e.g. a displacement in rad)
                data[target] = _column_values(block, j) * factor
                sources[target] = (block.names[j], units[j])
            if target in data:
                break
    table = pd.DataFrame(data, columns=[c for c in TIDY_COLUMNS if c in data])
    return table, sources, unitless


def read_rheometer(
    path: str | os.PathLike,
    *,
    step: str | int | None = None,
    require: tuple[str, ...] | list[str] = (),
    layout: str | None = None,
) -> pd.DataFrame:
    """Read a rheometer export into one tidy table in SI units.

    Parameters
    ----------
    path : str or os.PathLike
        The export file, in any of :data:`LAYOUTS` (see the module docstring).
    step : str or int, optional
        Which step to return. A string selects by name: exact, then case-insensitive, then
        the name without TRIOS's `` - N`` numbering (or, for Anton Paar, the result name),
        which must be unique; a string of digits that is no step's name, or an int,
        selects by ``step_index`` (0-based position in the file). Default: all steps,
        except that when ``require`` is given and exactly one step has those columns, that
        step is returned (several such steps: an error asking for ``step``).
    require : sequence of str, optional
        Tidy columns that must be present and hold numbers, e.g. ``("normal_force",
        "gap|displacement")``; ``a|b`` means either.
    layout : str, optional
        Force a layout instead of detecting it.

    Returns
    -------
    pandas.DataFrame
        One row per data point, with those of these columns that the file holds:

        ``time`` (s)
            time within the step where the file has it (TRIOS ``Step time``, Anton Paar
            interval time), otherwise the run time.
        ``gap`` (m)
            distance between the plates.
        ``displacement`` (m)
            plate displacement as the file gives it.
        ``normal_force`` (N)
            normal (axial) force, **with the file's sign**: instruments differ on
            whether compression is positive, and the Hertz and friction fits orient it
            themselves (see :func:`clogkit.rheo.hertz.compression_curve`).
        ``torque`` (N·m)
            torque, with the file's sign.

        and always ``step`` (str, the step's name) and ``step_index`` (int, 0-based).
        ``DataFrame.attrs`` holds ``source`` (the path), ``layout``, ``columns``
        (tidy column → (header, unit) read), ``metadata`` (the preamble's key–value
        pairs) and ``steps`` (every step's name, by ``step_index``, also those with no
        valid point).

    Raises
    ------
    InputError
        Naming the file: it is missing, of an unknown layout, has no such step, lacks a
        required column (the message lists the names looked for and the columns found),
        a required column has no unit, or holds no numbers.

    Examples
    --------
    >>> import clogkit as ck
    >>> bead = ck.data.rheometer_files("hertz")[3]  # generic CSV, units in the header
    >>> table = read_rheometer(bead, require=("normal_force", "gap"))
    >>> list(table.columns), len(table), float(table["gap"].iloc[0])  # SI units: m
    (['time', 'gap', 'normal_force', 'step', 'step_index'], 600, 0.0136)
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "no such file")
    lines = _read_text(path).splitlines()
    layout = layout or _detect(lines, path)
    if layout not in _PARSERS:
        raise ParameterError(f"unknown layout {layout!r}; choose from {', '.join(LAYOUTS)}")
    blocks, metadata = _PARSERS[layout](lines, path)
    if not blocks:
        raise InputError(path, f"no data blocks found in this {layout} export")

    tables = []
    for index, block in enumerate(blocks):
        table, sources, unitless = _block_table(block, path)
        table["step"] = block.name
        table["step_index"] = index
        tables.append((block, table, sources, unitless))

    if step is not None:
        chosen = [
            tables[
                _select_step(
                    [b.name for b, *_ in tables], [b.aliases for b, *_ in tables], step, path
                )
            ]
        ]
    elif require and len(tables) > 1:
        usable = [t for t in tables if not _missing(t[1], require)]
        if len(usable) > 1:
            names = ", ".join(f"{t['step_index'].iloc[0]}: {b.name!r}" for b, t, *_ in usable)
            raise InputError(
                path,
                f"{len(usable)} steps have the columns needed ({names}); choose one "
                "by name or index (step=NAME_OR_INDEX)",
            )
        chosen = usable or tables
    else:
        chosen = tables

    for block, table, sources, unitless in chosen:
        for requirement in require:
            _check_requirement(path, block, table, requirement, unitless, sources)

    merged_sources: dict[str, tuple[str, str]] = {}
    for _block, _table, sources, _u in chosen:
        for key, value in sources.items():
            merged_sources.setdefault(key, value)
    frames = [t for _b, t, _s, _u in chosen]
    result = pd.concat(frames, ignore_index=True) if len(frames) > 1 else frames[0]
    ordered = [c for c in TIDY_COLUMNS if c in result.columns] + ["step", "step_index"]
    result = result[ordered].reset_index(drop=True)
    result["step_index"] = result["step_index"].astype(int)
    result.attrs = {
        "source": str(path),
        "layout": layout,
        "columns": merged_sources,
        "metadata": metadata,
        "steps": [block.name for block in blocks],
    }
    return result


def _missing(table: pd.DataFrame, require) -> list[str]:
    missing = []
    for requirement in require:
        options = requirement.split("|")
        if not any(o in table.columns and table[o].notna().any() for o in options):
            missing.append(requirement)
    return missing


_EXAMPLE_UNIT = {
    "time": "s",
    "gap": "mm",
    "displacement": "mm",
    "normal_force": "N",
    "torque": "N.m",
}


def _check_requirement(path, block: _Block, table, requirement: str, unitless, sources) -> None:
    options = requirement.split("|")
    present = [o for o in options if o in table.columns]
    if not present:
        bare = [(unitless[o], o) for o in options if o in unitless]
        if bare:
            name, target = bare[0]
            raise InputError(
                path,
                f"column {name!r} has no unit; write it with one, e.g. "
                f"'{name} ({_EXAMPLE_UNIT[target]})' (step {block.name!r})",
            )
        wanted = " or ".join(
            f"{o} ({', '.join(repr(n) for n in COLUMN_NAMES[o][:4])}, ...)" for o in options
        )
        found = ", ".join(repr(n) for n in block.names if n) or "none"
        raise InputError(
            path, f"no {wanted} column with a unit in step {block.name!r}; columns found: {found}"
        )
    if not any(table[o].notna().any() for o in present):
        described = " / ".join(f"{sources[o][0]!r} ({o})" for o in present)
        raise InputError(
            path,
            f"column {described} has no numeric values in step {block.name!r} (all empty or NaN)",
        )


def _select_step(names: list[str], aliases: list[list[str]], step, path: Path) -> int:
    if isinstance(step, (int, np.integer)) and not isinstance(step, bool):
        index = int(step)
        if not 0 <= index < len(names):
            raise InputError(
                path,
                f"step index {index} out of range: the file has "
                f"{len(names)} steps ({_list_names(names)})",
            )
        return index
    text = str(step)
    for match in (
        lambda k: names[k] == text,
        lambda k: names[k].casefold() == text.casefold(),
        lambda k: any(a.casefold() == text.casefold() for a in aliases[k]),
    ):
        hits = [k for k in range(len(names)) if match(k)]
        if len(hits) == 1:
            return hits[0]
        if len(hits) > 1:
            matches = ", ".join(f"{k}: {names[k]!r}" for k in hits)
            raise InputError(
                path,
                f"step {text!r} is ambiguous: it matches {matches}; "
                "use the full name or the index",
            )
    if text.strip().isdigit():
        return _select_step(names, aliases, int(text), path)
    raise InputError(path, f"no step named {text!r}; steps: {_list_names(names)}")


def _list_names(names: list[str]) -> str:
    return ", ".join(f"{k}: {name!r}" for k, name in enumerate(names))


def list_steps(path: str | os.PathLike) -> list[str]:
    """Names of the steps in a rheometer export, in file order (index = ``step_index``),
    steps without valid points included."""
    return list(read_rheometer(path).attrs["steps"])


#: Header names recognised by :func:`read_strain_table`.
STRAIN_NAMES = {
    "vertical_strain": [
        "vertical strain",
        "axial strain",
        "strain vertical",
        "eps v",
        "epsilon v",
        "vertical",
        "strain",
    ],
    "horizontal_strain": [
        "horizontal strain",
        "lateral strain",
        "transverse strain",
        "radial strain",
        "strain horizontal",
        "eps h",
        "epsilon h",
        "horizontal",
    ],
    "height": ["height", "h", "vertical size"],
    "width": ["width", "w", "horizontal size"],
}


def read_strain_table(path: str | os.PathLike) -> pd.DataFrame:
    """Read a Poisson-ratio table: strains, or cube heights and widths.

    Parameters
    ----------
    path : str or os.PathLike
        A delimited text file (comma, semicolon or tab; ``#`` comments) with either
        vertical and horizontal strain columns (e.g. ``vertical_strain,
        horizontal_strain``; unitless or ``(%)``), or height and width columns (any one
        length unit, e.g. ``height (mm), width (mm)``, or both unitless, e.g. pixels).

    Returns
    -------
    pandas.DataFrame
        ``vertical_strain, horizontal_strain`` (dimensionless, percent converted, **with
        the file's signs**: :func:`clogkit.rheo.poisson.strain_convention` decides
        whether they are signed or magnitudes), or ``height, width`` (in metres when a
        unit was given, else as written). Rows where either value is missing are
        dropped. ``attrs`` holds ``source`` and ``columns`` (tidy name → header).

    Raises
    ------
    InputError
        Naming the file, if it is missing, has neither pair of columns, or a column has
        no numbers.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "no such file")
    lines = [
        line
        for line in _read_text(path).splitlines()
        if line.strip() and not line.lstrip().startswith("#")
    ]
    if not lines:
        raise InputError(path, "empty file")
    delimiter = _sniff_delimiter(lines[0])
    header = [c.strip() for c in _split(lines[0], delimiter)]
    parsed = []
    for cell in header:
        match = _HEADER_WITH_UNIT.match(cell)
        parsed.append(
            (
                _normalise(match.group(1) if match else cell),
                match.group(2).strip() if match else "",
            )
        )
    block = _Block(
        path.stem,
        header,
        [u for _n, u in parsed],
        [_split(line, delimiter) for line in lines[1:]],
        decimal_comma=delimiter != ",",
    )
    from clogkit.rheo.poisson import MAGNITUDE_WORDS

    # "compressive vertical strain", "lateral strain magnitude": the qualifier says how
    # the strain is given (see strain_convention), not which strain it is.
    qualifiers = {*MAGNITUDE_WORDS, "of", "the"}
    cores = [" ".join(w for w in name.split() if w not in qualifiers) for name, _u in parsed]
    found: dict[str, int] = {}
    for key, candidates in STRAIN_NAMES.items():
        for candidate in candidates:
            hit = next((j for j, core in enumerate(cores) if core == candidate), None)
            if hit is not None:
                found[key] = hit
                break
    if "vertical_strain" in found and "horizontal_strain" in found:
        keys = ("vertical_strain", "horizontal_strain")
    elif "height" in found and "width" in found:
        keys = ("height", "width")
    else:
        raise InputError(
            path,
            "expected vertical and horizontal strain columns (e.g. 'vertical_strain,"
            "horizontal_strain') or height and width columns (e.g. 'height (mm),width (mm)')"
            f"; columns found: {', '.join(repr(h) for h in header)}",
        )
    data = {}
    for key in keys:
        j = found[key]
        unit = parsed[j][1]
        values = _column_values(block, j)
        if key.endswith("strain"):
            if unit in ("%", "percent"):
                values = values / 100.0
            elif unit not in ("", "1", "-"):
                raise InputError(
                    path, f"strain column {header[j]!r} has unit {unit!r}; expected none or '%'"
                )
        elif unit:
            try:
                values = values * unit_factor(unit, "length")
            except ParameterError as exc:
                raise InputError(path, f"column {header[j]!r}: {exc}") from None
        if not np.isfinite(values).any():
            raise InputError(path, f"column {header[j]!r} has no numeric values")
        data[key] = values
    if keys == ("height", "width") and bool(parsed[found["height"]][1]) != bool(
        parsed[found["width"]][1]
    ):
        raise InputError(path, "give height and width both with a length unit or both without one")
    table = pd.DataFrame(data).dropna().reset_index(drop=True)
    table.attrs = {"source": str(path), "columns": {key: header[found[key]] for key in keys}}
    return table
