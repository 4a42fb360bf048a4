"""Corrections by hand that survive a rerun: ``corrections.csv`` beside ``trials.csv``.

The analysis gets a few trials wrong (an arch it missed, a refill it took for a clog).
Instead of editing ``trials.csv`` (which the next ``clogkit analyze`` or ``clogkit
sweep`` rewrites), each correction is one row of ``corrections.csv`` in the same folder,
written by ``clogkit review DIR --trial ID --set FIELD=VALUE --reason TEXT`` or by hand.
Nothing in clogkit writes that file except :func:`add_corrections`; every reader of a
trials table that goes through :func:`read_trials` (``clogkit pclog``, ``clogkit
report``) applies it and records what it changed in its outputs' provenance
(:meth:`CorrectionReport.record`).

Columns of ``corrections.csv``
------------------------------
``trial``
    The trial id, as in the ``trial`` column of ``trials.csv``.
``field``
    The column to correct (see :data:`PROTECTED` for those that cannot be).
``value``
    The new value, as text (``drained``, ``3``, ``1.62``, ``true``); empty for a
    missing value where the column allows one.
``reason``
    Why (required): what the reviewer saw.
``who``, ``when``
    Who made the correction and when (ISO 8601, UTC); filled in by ``clogkit review``.

Rules
-----
* Rows apply in file order; a later row for the same trial and field supersedes an
  earlier one (the earlier row stays in the file as history).
* Derived columns follow: a corrected ``outcome`` sets ``clogged`` (True, False or
  empty) and, for ``drained``, ``arch_size = 0`` and ``n_remaining = 0`` (unless those
  are corrected too); a corrected ``w`` or ``d`` recomputes ``w_over_d = w / d``
  (unless ``w_over_d`` is corrected too). ``clogged`` itself is derived and cannot be
  set.
* A corrected trial must still be possible: ``n_remaining <= n_initial``, and a
  ``clogged`` trial holds particles (``n_remaining > 0``: a drained trial judged clogged
  needs its ``n_remaining`` corrected too).
* A correction naming a trial or a column the table does not have, a value of the wrong
  type or outside its range (a category not allowed, a negative count, a non-positive
  length), or a missing reason, is an :class:`~clogkit.errors.InputError` naming
  ``corrections.csv`` and its line; nothing is applied.
"""

from __future__ import annotations

import datetime as _dt
import getpass
import hashlib
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from clogkit.errors import InputError

CORRECTIONS_FILE = "corrections.csv"
TRIALS_FILE = "trials.csv"
#: Columns of ``corrections.csv``, in order.
COLUMNS = ("trial", "field", "value", "reason", "who", "when")
#: Columns that identify a trial or are derived from others: never corrected directly.
PROTECTED = ("trial", "source", "kind", "clogged")
#: Columns whose corrected value must be a positive number (lengths, ratios).
POSITIVE = ("d", "w", "w_over_d")
#: Columns whose corrected value must be a whole number >= 0 (counts).
COUNTS = ("n_initial", "n_remaining", "arch_size")


@dataclass
class CorrectionReport:
    """What applying a corrections file did.

    Attributes
    ----------
    path : pathlib.Path or None
        The corrections file (None when there is none).
    n_corrections : int
        Rows in the file.
    changed : dict
        ``{trial: {field: (old, new)}}`` for every value that changed (derived columns
        included), as plain Python values (None for missing); trials whose corrections
        set the value they already had are absent.
    sha256 : str or None
        Digest of the file's bytes, so an output can be matched to the file it used.
    """

    path: Path | None = None
    n_corrections: int = 0
    changed: dict = field(default_factory=dict)
    sha256: str | None = None

    @property
    def rows_changed(self) -> int:
        """Trials (rows of the trials table) with at least one changed value."""
        return len(self.changed)

    def summary(self) -> str:
        """One line for the user: how many corrections, how many rows they changed."""
        if self.path is None:
            return "no corrections.csv"
        return (
            f"{self.path}: {self.n_corrections} correction(s) applied, "
            f"{self.rows_changed} trial row(s) changed"
        )

    def record(self) -> dict:
        """Plain values for an output's provenance (``parameters["corrections"]``)."""
        if self.path is None:
            return {"file": None, "n_corrections": 0, "rows_changed": 0}
        return {
            "file": str(self.path),
            "sha256": self.sha256,
            "n_corrections": self.n_corrections,
            "rows_changed": self.rows_changed,
            "changed": {
                trial: {name: [old, new] for name, (old, new) in fields.items()}
                for trial, fields in self.changed.items()
            },
        }


def _plain(value):
    if value is None or value is pd.NA or (isinstance(value, float) and np.isnan(value)):
        return None
    if isinstance(value, np.generic):
        return value.item()
    return value


def corrections_path(trials_path: str | os.PathLike) -> Path:
    """``corrections.csv`` beside a trials table (or in a folder holding ``trials.csv``)."""
    trials_path = Path(trials_path)
    folder = trials_path if trials_path.is_dir() else trials_path.parent
    return folder / CORRECTIONS_FILE


def trials_path(path: str | os.PathLike) -> Path:
    """The trials table of an analysis or sweep folder (or the table itself)."""
    path = Path(path)
    if path.is_dir():
        path = path / TRIALS_FILE
    if not path.is_file():
        raise InputError(path, "no such trials table (run clogkit analyze or clogkit sweep)")
    return path


def empty() -> pd.DataFrame:
    """A corrections table with no rows."""
    return pd.DataFrame({c: pd.Series(dtype=object) for c in COLUMNS})


def read_corrections(path: str | os.PathLike) -> pd.DataFrame:
    """Read a corrections file (all columns as text; empty cells as ``""``).

    Raises
    ------
    InputError
        If the file cannot be read or lacks a column of :data:`COLUMNS`.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "no such corrections file")
    try:
        table = pd.read_csv(path, dtype=str, keep_default_na=False)
    except pd.errors.EmptyDataError:
        raise InputError(
            path, "the file is empty (it needs the header line " + ",".join(COLUMNS) + ")"
        ) from None
    except Exception as exc:  # pandas parser errors come in many types
        raise InputError(path, f"cannot be read as a CSV table ({exc})") from None
    missing = [c for c in COLUMNS if c not in table.columns]
    if missing:
        raise InputError(
            path,
            f"missing column(s) {', '.join(missing)} "
            f"(a corrections file has {', '.join(COLUMNS)})",
        )
    return table[list(COLUMNS)].apply(lambda column: column.str.strip())


def _parse(value: str, column: str, series: pd.Series, where: str):
    """The text ``value`` as a value of trials column ``column`` (raises InputError)."""
    from clogkit import tables

    contract = {c.name: c for c in (*tables.TRIALS, *tables.TRIALS_OPTIONAL)}
    spec = contract.get(column)
    if value == "":
        if spec is not None and not spec.nullable:
            raise InputError(where, f"{column} cannot be empty")
        return pd.NA
    if column in tables.TRIAL_VALUES:
        allowed = tables.TRIAL_VALUES[column]
        if value not in allowed:
            raise InputError(where, f"{column}={value!r} is not one of {', '.join(allowed)}")
        return value
    family = spec.dtype if spec is not None else None
    if family is None:  # a pass-through column: numbers stay numbers
        if series.isna().all():  # an empty column (a note nobody wrote) takes any text
            return value
        numeric = pd.api.types.is_numeric_dtype(series) and not pd.api.types.is_bool_dtype(series)
        family = "float" if numeric else "bool" if pd.api.types.is_bool_dtype(series) else "str"
    if family == "str":
        return value
    if family == "bool":
        lowered = value.lower()
        if lowered not in ("true", "false"):
            raise InputError(where, f"{column}={value!r} should be true or false")
        return lowered == "true"
    try:
        number = float(value)
    except ValueError:
        raise InputError(where, f"{column}={value!r} is not a number") from None
    if not np.isfinite(number):
        raise InputError(where, f"{column}={value!r} must be finite")
    if family == "int" or column in COUNTS:
        if number != round(number):
            raise InputError(where, f"{column}={value!r} should be a whole number")
        if column in COUNTS and number < 0:
            raise InputError(where, f"{column}={value!r} cannot be negative")
        return int(number)
    if column in POSITIVE and not number > 0:
        raise InputError(where, f"{column}={value!r} must be positive")
    return number


def _same(a, b) -> bool:
    a_missing = a is None or a is pd.NA or (isinstance(a, float) and np.isnan(a))
    b_missing = b is None or b is pd.NA or (isinstance(b, float) and np.isnan(b))
    if a_missing or b_missing:
        return a_missing and b_missing
    if isinstance(a, (int, float, np.number)) and isinstance(b, (int, float, np.number)):
        return bool(np.isclose(float(a), float(b), rtol=1e-12, atol=0.0))
    return a == b


def _derived(row: pd.Series, corrected: dict) -> dict:
    """The values of derived columns implied by the corrected ones."""
    out = {}
    if "outcome" in corrected:
        outcome = corrected["outcome"]
        out["clogged"] = {"clogged": True, "drained": False}.get(outcome, pd.NA)
        if outcome == "drained":  # the hopper emptied: nothing left, no arch
            for column in ("arch_size", "n_remaining"):
                if column not in corrected and column in row:
                    out[column] = 0
    if ("w" in corrected or "d" in corrected) and "w_over_d" not in corrected:
        w = corrected.get("w", row.get("w"))
        d = corrected.get("d", row.get("d"))
        if not (pd.isna(w) or pd.isna(d)):
            out["w_over_d"] = float(w) / float(d)
    return out


def _check_row(row: pd.Series, values: dict, where: str) -> None:
    """Refuse a corrected trial that cannot be (more left than there were; a clog with
    nothing left)."""

    def now(column):
        return values.get(column, row.get(column))

    n0, left = now("n_initial"), now("n_remaining")
    if not (pd.isna(n0) or pd.isna(left)) and left > n0:
        raise InputError(where, f"n_remaining = {left} exceeds n_initial = {n0}")
    if now("outcome") == "clogged" and not pd.isna(left) and left == 0:
        raise InputError(
            where,
            "a clog holds particles but n_remaining is 0; correct n_remaining too",
        )


def apply_corrections(
    trials: pd.DataFrame, corrections: pd.DataFrame, *, name: str = CORRECTIONS_FILE
) -> tuple[pd.DataFrame, CorrectionReport]:
    """Apply a corrections table to a trials table.

    Parameters
    ----------
    trials : pandas.DataFrame
        A trials table (unique ``trial`` ids).
    corrections : pandas.DataFrame
        Columns :data:`COLUMNS`, values as text (as :func:`read_corrections` gives).
    name : str
        What to call the corrections in messages (its path); line numbers count the
        header as line 1.

    Returns
    -------
    corrected : pandas.DataFrame
        A copy of ``trials`` with the corrections applied (and the derived columns).
    report : CorrectionReport
        ``path`` is left None; :func:`read_trials` fills it in.

    Raises
    ------
    InputError
        Naming the file and line of the first bad correction; nothing is applied.

    Examples
    --------
    >>> import pandas as pd
    >>> trials = pd.DataFrame({"trial": ["a", "b"], "outcome": ["clogged", "ambiguous"],
    ...                        "clogged": [True, None], "arch_size": [3, None]})
    >>> fix = pd.DataFrame({"trial": ["b"], "field": ["outcome"], "value": ["drained"],
    ...                     "reason": ["drains in the last frames"], "who": [""], "when": [""]})
    >>> fixed, report = apply_corrections(trials, fix)
    >>> fixed[["trial", "outcome", "clogged", "arch_size"]].to_dict("records")[1]
    {'trial': 'b', 'outcome': 'drained', 'clogged': False, 'arch_size': 0}
    >>> report.rows_changed
    1
    """

    if trials["trial"].duplicated().any():
        dupes = sorted(set(trials.loc[trials["trial"].duplicated(), "trial"].astype(str)))
        raise InputError(name, f"the trials table repeats trial id(s) {', '.join(dupes[:5])}")
    index = {str(t): k for k, t in enumerate(trials["trial"].astype(str))}
    correctable = [c for c in trials.columns if c not in PROTECTED]
    wanted: dict[str, dict] = {}
    for line, row in enumerate(corrections.itertuples(index=False), start=2):
        where = f"{name} line {line}"
        trial, column = str(row.trial), str(row.field)
        if trial not in index:
            raise InputError(where, f"trial {trial!r} is not in the trials table")
        if column in PROTECTED:
            hint = " (it follows outcome)" if column == "clogged" else ""
            raise InputError(where, f"field {column!r} cannot be corrected{hint}")
        if column not in trials.columns:
            raise InputError(
                where,
                f"field {column!r} is not a column of the trials table "
                f"(correctable: {', '.join(correctable)})",
            )
        if not str(row.reason):
            raise InputError(where, f"the correction of {trial} {column} has no reason")
        value = _parse(str(row.value), column, trials[column], where)
        wanted.setdefault(trial, {})[column] = value  # a later row supersedes

    out = trials.copy()
    report = CorrectionReport(n_corrections=len(corrections))
    touched: set[str] = set()
    for trial, corrected in wanted.items():
        k = index[trial]
        row = out.iloc[k]
        values = {**corrected, **_derived(row, corrected)}
        _check_row(row, values, f"{name}: trial {trial}")
        changes = {}
        for column, new in values.items():
            if column not in out.columns:
                continue
            old = row[column]
            if _same(old, new):
                continue
            changes[column] = (_plain(old), _plain(new))
            if out[column].dtype != object:
                out[column] = out[column].astype(object)
            out.iat[k, out.columns.get_loc(column)] = new
            touched.add(column)
        if changes:
            report.changed[trial] = changes
    return _restore_dtypes(out, trials, touched, name), report


def _restore_dtypes(out: pd.DataFrame, original: pd.DataFrame, touched, name) -> pd.DataFrame:
    """Give the corrected columns back a proper dtype (the contract's where it has one)."""
    from clogkit import tables

    contract = {c.name for c in (*tables.TRIALS, *tables.TRIALS_OPTIONAL)}
    for column in touched:
        if column in contract:
            continue
        numeric = pd.api.types.is_numeric_dtype(original[column])
        if numeric and not pd.api.types.is_bool_dtype(original[column]):
            if original[column].isna().all():  # an empty column now holding text
                continue
            out[column] = pd.to_numeric(out[column].astype(object).where(out[column].notna()))
    keep = [c for c in out.columns if c not in touched or c not in contract]
    coerced = tables.coerce(out, "trials")
    coerced[keep] = out[keep]
    if set(tables.columns("trials")) <= set(coerced.columns):
        tables.validate(coerced, "trials", name=f"trials table with {name}")
    return coerced


def read_trials(path: str | os.PathLike) -> tuple[pd.DataFrame, CorrectionReport]:
    """A trials table with the ``corrections.csv`` beside it applied (if there is one).

    Only a table named ``trials.csv`` has corrections (the one ``clogkit analyze`` and
    ``clogkit sweep`` write); another trials table in the same folder is read as it is.

    Parameters
    ----------
    path : path
        ``trials.csv`` (or any trials table), or the folder holding ``trials.csv``.

    Returns
    -------
    trials : pandas.DataFrame
        Validated against the trials contract, corrections applied.
    report : CorrectionReport
    """
    from clogkit import tables

    source = trials_path(path)
    return apply_beside(source, tables.read_table(source, "trials"))


def apply_beside(
    path: str | os.PathLike, trials: pd.DataFrame
) -> tuple[pd.DataFrame, CorrectionReport]:
    """Apply the ``corrections.csv`` beside the trials table ``path`` to ``trials`` (the
    table read from it); unchanged, with an empty report, when there is none or the file
    is not named ``trials.csv``."""
    source = Path(path)
    fix_path = corrections_path(source)
    if source.name != TRIALS_FILE or not fix_path.is_file():
        return trials, CorrectionReport()
    fixes = read_corrections(fix_path)
    corrected, report = apply_corrections(trials, fixes, name=str(fix_path))
    report.path = fix_path
    report.sha256 = hashlib.sha256(fix_path.read_bytes()).hexdigest()
    return corrected, report


def add_corrections(
    path: str | os.PathLike,
    trial: str,
    values: dict[str, str],
    *,
    reason: str,
    who: str | None = None,
    when: str | None = None,
) -> tuple[Path, CorrectionReport]:
    """Append corrections of one trial to the folder's ``corrections.csv``.

    The whole file (old rows and new) is checked against the trials table first; the
    file is then rewritten atomically, so a bad correction leaves it as it was.

    Parameters
    ----------
    path : path
        The analysis or sweep folder (or its trials table).
    trial : str
        Trial id.
    values : dict
        ``{field: value as text}``.
    reason : str
        Why (required).
    who : str, optional
        Default: the login name.
    when : str, optional
        Default: now, ISO 8601 in UTC.

    Returns
    -------
    path : pathlib.Path
        The corrections file.
    report : CorrectionReport
        What the whole file now changes.
    """
    from clogkit import tables
    from clogkit.io.atomic import atomic_path

    source = trials_path(path)
    fix_path = corrections_path(source)
    old = read_corrections(fix_path) if fix_path.is_file() else empty()
    if who is None:
        try:
            who = getpass.getuser()
        except Exception:  # no login name (containers): leave it empty
            who = ""
    if when is None:
        when = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    new = pd.DataFrame(
        [
            {
                "trial": str(trial),
                "field": str(name),
                "value": str(value),
                "reason": " ".join(str(reason).split()),
                "who": who,
                "when": when,
            }
            for name, value in values.items()
        ],
        columns=list(COLUMNS),
    )
    both = pd.concat([old, new], ignore_index=True) if len(old) else new
    trials = tables.read_table(source, "trials")
    _, report = apply_corrections(trials, both, name=str(fix_path))
    with atomic_path(fix_path) as tmp:
        both.to_csv(tmp, index=False)
    report.path = fix_path
    report.sha256 = hashlib.sha256(fix_path.read_bytes()).hexdigest()
    return fix_path, report


def upstream(path: str | os.PathLike) -> tuple[list[dict], list[str]]:
    """The corrections recorded in the provenance of a table made from trials tables
    (``fits.csv`` or ``pclog.csv`` of ``clogkit pclog``), and a note for each trials table
    it names whose ``corrections.csv`` has changed since (added, edited or removed).

    Returns
    -------
    records : list of dict
        :meth:`CorrectionReport.record` of every corrections file that was applied.
    notes : list of str
        One line per stale input (empty when the table is up to date, or when its inputs
        cannot be found from here).
    """
    from clogkit.tables import read_provenance

    try:
        meta = read_provenance(path) or {}
    except Exception:  # no or unreadable provenance: nothing is known
        return [], []
    parameters = meta.get("parameters") or {}
    records = [r for r in parameters.get("corrections") or [] if isinstance(r, dict)]
    applied = {r.get("file"): r.get("sha256") for r in records}
    notes = []
    for source in parameters.get("inputs") or []:
        source = Path(str(source))
        if source.name != TRIALS_FILE or not source.is_file():
            continue
        fix = corrections_path(source)
        now = hashlib.sha256(fix.read_bytes()).hexdigest() if fix.is_file() else None
        before = applied.get(str(fix))
        if now == before:
            continue
        if before is None:
            what = f"{fix} was written after it"
        elif now is None:
            what = f"{fix} was removed since"
        else:
            what = f"{fix} changed since"
        notes.append(f"{path} was made from {source}, but {what}; rerun clogkit pclog")
    return records, notes
