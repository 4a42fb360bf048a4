"""Clogging probabilities from trials tables, and sigmoid fits per series.

A *series* is a set of trials that share their condition values (the ``by`` columns,
e.g. ``g_over_f0`` or ``tilt_deg``); within a series the trials are grouped by w/d, at
its exact values or in bins when w/d varies from trial to trial. Each point gets its
counts, P_clog = n_clogged / n_trials, a binomial confidence interval (Wilson by default,
or Clopper–Pearson) and, for comparison with the paper's error bars, the "Poisson" error
√n_clogged / n_trials, labelled as such (column ``p_err_poisson``).

Only trials whose ``outcome`` is ``drained`` or ``clogged`` count; :func:`skipped_outcomes`
says how many others were left out.

The condition columns clogkit knows (:data:`CONDITION_COLUMNS`) must not vary inside a
series: mixing g/F0 = 0.1 and 1e-4 runs in one P_clog would be meaningless, so that is an
error naming the column to add to ``by``. Known condition columns that are constant in
every series (``delta_over_d`` of a hydrogel series grouped by ``tilt_deg``, say) are
carried into the P_clog and fits tables.

Examples
--------
>>> import pandas as pd
>>> counts = pd.DataFrame({"w_over_d": [1.0, 1.5, 2.0], "n_trials": [20, 20, 20],
...                        "n_clogged": [18, 9, 1]})
>>> table = pclog_from_counts(counts)
>>> table[["w_over_d", "p_clog"]].to_numpy().round(2).tolist()
[[1.0, 0.9], [1.5, 0.45], [2.0, 0.05]]
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy.stats import beta, norm

from clogkit import tables
from clogkit.analysis.sigmoid import fit_sigmoid
from clogkit.errors import FitError, ParameterError, TableError

#: Trial columns that define a condition; they may not vary within one series.
CONDITION_COLUMNS = ("kind", "material", "g_over_f0", "f0", "tilt_deg", "delta_over_d")
#: Binomial interval methods for P_clog.
CI_METHODS = ("wilson", "clopper-pearson")
#: Outcomes that count as a trial.
FINISHED = ("drained", "clogged")

_COUNT_COLUMNS = ("w_over_d", "n_trials", "n_clogged")


def binomial_interval(
    n_clogged, n_trials, *, method: str = "wilson", level: float = 0.95
) -> tuple[np.ndarray, np.ndarray]:
    """Confidence interval of a binomial proportion k/n.

    Parameters
    ----------
    n_clogged, n_trials : array_like of int
        Successes k and trials n (n > 0).
    method : {"wilson", "clopper-pearson"}
        Wilson score interval (default: close to nominal coverage, never outside [0, 1])
        or the exact Clopper–Pearson interval (coverage at least nominal, wider).
    level : float
        Confidence level.

    Returns
    -------
    lo, hi : ndarray

    Examples
    --------
    >>> lo, hi = binomial_interval(0, 10)
    >>> float(lo), round(float(hi), 4)
    (0.0, 0.2775)
    """
    k = np.asarray(n_clogged, dtype=float)
    n = np.asarray(n_trials, dtype=float)
    if np.any(n <= 0) or np.any(k < 0) or np.any(k > n):
        raise ParameterError("binomial interval needs 0 <= n_clogged <= n_trials and n_trials > 0")
    if not 0.0 < level < 1.0:
        raise ParameterError(f"confidence level must be in (0, 1), got {level!r}")
    alpha = 1.0 - level
    if method == "wilson":
        z = norm.ppf(1.0 - alpha / 2.0)
        p = k / n
        denom = 1.0 + z * z / n
        centre = (p + z * z / (2.0 * n)) / denom
        half = z * np.sqrt(p * (1.0 - p) / n + z * z / (4.0 * n * n)) / denom
        lo, hi = np.clip(centre - half, 0.0, 1.0), np.clip(centre + half, 0.0, 1.0)
        # Exact at the ends (rounding would otherwise leave 1e-17 instead of 0).
        lo = np.where(k == 0, 0.0, lo)
        hi = np.where(k == n, 1.0, hi)
        return lo, hi
    if method == "clopper-pearson":
        with np.errstate(invalid="ignore"):
            lo = np.where(k == 0, 0.0, beta.ppf(alpha / 2.0, k, n - k + 1.0))
            hi = np.where(k == n, 1.0, beta.ppf(1.0 - alpha / 2.0, k + 1.0, n - k))
        return lo, hi
    raise ParameterError(f"CI method must be one of {', '.join(CI_METHODS)}, got {method!r}")


def poisson_error(n_clogged, n_trials) -> np.ndarray:
    """The paper's error bar √n_clogged / n_trials ("Poisson" counting error of P_clog)."""
    k = np.asarray(n_clogged, dtype=float)
    n = np.asarray(n_trials, dtype=float)
    return np.sqrt(k) / n


def skipped_outcomes(trials: pd.DataFrame) -> dict[str, int]:
    """Trials that do not count (outcome not drained/clogged), by outcome: ``{name: count}``.

    ``trials`` as :func:`outcome_trials` returns it (a blank ``clogged`` with no outcome
    column counts as ``unknown``).
    """
    if "outcome" not in trials.columns:
        trials = outcome_trials(trials)
    outcome = trials["outcome"].astype(str)
    skipped = outcome[~outcome.isin(FINISHED)]
    return {str(k): int(v) for k, v in skipped.value_counts().sort_index().items()}


def is_counts_table(df: pd.DataFrame) -> bool:
    """Whether ``df`` is a ready P_clog table (w_over_d, n_trials, n_clogged; no outcomes)."""
    return all(c in df.columns for c in _COUNT_COLUMNS) and "outcome" not in df.columns


def _groups(df: pd.DataFrame, by: Sequence[str]) -> Iterator[tuple[dict, pd.DataFrame]]:
    if not by:
        yield {}, df
        return
    for key, sub in df.groupby(list(by), dropna=False, sort=True):
        key = key if isinstance(key, tuple) else (key,)
        yield {c: _plain(v) for c, v in zip(by, key)}, sub


def _plain(value):
    if isinstance(value, np.generic):
        return value.item()
    if value is pd.NA:
        return None
    return value


def _check_by(df: pd.DataFrame, by: Sequence[str], name: str) -> list[str]:
    by = list(dict.fromkeys(by))
    missing = [c for c in by if c not in df.columns]
    if missing:
        raise TableError(
            f"{name}: no column {', '.join(missing)} to group by "
            f"(columns: {', '.join(map(str, df.columns))})"
        )
    return by


def _canon(values: pd.Series) -> pd.Series:
    # Floats equal to 10 significant digits are the same condition (CSV round trips).
    if pd.api.types.is_float_dtype(values.dtype):
        return values.map(lambda v: v if pd.isna(v) else float(f"{v:.10g}"))
    return values.astype(object)


def series_conditions(df: pd.DataFrame, by: Sequence[str], *, name: str = "table") -> list[str]:
    """The series columns of ``df``: ``by`` plus the known conditions constant in each series.

    Raises
    ------
    ParameterError
        If a known condition column (:data:`CONDITION_COLUMNS`) not in ``by`` varies
        within a series.
    """
    by = _check_by(df, by, name)
    carried = []
    for column in CONDITION_COLUMNS:
        if column in by or column not in df.columns:
            continue
        canon = _canon(df[column])
        if df[column].isna().all():
            continue
        for key, sub in _groups(df.assign(_c=canon), by):
            values = sub["_c"].dropna().unique()
            if len(values) > 1 or (len(values) == 1 and sub["_c"].isna().any()):
                shown = ", ".join(map(str, sorted(map(str, values))[:5]))
                where = f" in series {key}" if key else ""
                raise ParameterError(
                    f"{name}: {column} varies within a series{where} ({shown}); "
                    f"group by it (by={column}) or split the trials"
                )
        carried.append(column)
    return by + carried


def _bin_labels(x: np.ndarray, bins, bin_width: float | None):
    """Integer bin label per trial, and (lo, hi) edges per label (None for exact values)."""
    if bin_width is not None:
        if not bin_width > 0:
            raise ParameterError(f"bin width must be positive, got {bin_width!r}")
        start = np.floor(x.min() / bin_width) * bin_width
        count = max(1, int(np.ceil((x.max() - start) / bin_width + 1e-9)))
        edges = start + bin_width * np.arange(count + 1)
    else:
        if bins == "exact" or bins is None:
            canon = np.array([float(f"{v:.10g}") for v in x])
            _, labels = np.unique(canon, return_inverse=True)
            return labels, None
        count = int(bins)
        if count < 1:
            raise ParameterError(f"number of bins must be at least 1, got {bins!r}")
        lo, hi = float(x.min()), float(x.max())
        if hi == lo:
            hi = lo + 1e-9
        edges = np.linspace(lo, hi, count + 1)
    labels = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(edges) - 2)
    return labels, edges


def _resolve_bins(bins, n_trials: int, n_distinct: int):
    if bins == "auto":
        # Exact w/d values when they repeat (≥ 3 trials each on average, the usual design
        # of a sweep or of repeated runs of one chamber); otherwise a square-root rule.
        if n_distinct * 3 <= n_trials:
            return "exact"
        return int(np.clip(round(np.sqrt(n_trials)), 3, 20))
    if bins == "exact":
        return "exact"
    try:
        return int(bins)
    except (TypeError, ValueError):
        raise ParameterError(f"bins must be 'auto', 'exact' or a number, got {bins!r}") from None


#: Values a per-trial ``outcome`` column may hold.
OUTCOMES = ("drained", "clogged", "unfinished", "ambiguous")


_BAD = object()
_TRUE = ("true", "1", "yes", "clogged")
_FALSE = ("false", "0", "no", "drained")


def _flag(value):
    """A boolean from a ``clogged`` cell (bool, 0/1, true/false, yes/no); NA if blank."""
    if value is None or value is pd.NA or (isinstance(value, float) and np.isnan(value)):
        return pd.NA
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer, float, np.floating)):
        return bool(value) if value in (0, 1) else _BAD
    text = str(value).strip().lower()
    if text == "":
        return pd.NA
    if text in _TRUE:
        return True
    if text in _FALSE:
        return False
    return _BAD


def _trial_ids(df: pd.DataFrame, mask) -> str:
    ids = df["trial"] if "trial" in df.columns else pd.Series(df.index, index=df.index)
    return ", ".join(map(str, ids[np.asarray(mask)].head(5)))


def outcome_trials(
    trials: pd.DataFrame, *, columns: Sequence[str] = (), name: str = "trials table"
) -> pd.DataFrame:
    """A per-trial table checked for the columns P_clog needs, and only those.

    Any table will do that has ``w_over_d`` and the outcome of each trial, as an
    ``outcome`` column (drained | clogged | unfinished | ambiguous) or as a boolean
    ``clogged`` column (True: clogged, False: drained, blank: no outcome, skipped), plus
    the further ``columns`` the caller uses (the ``--by`` columns, ``n_initial`` and
    ``n_remaining`` for the per-particle measure). Other columns pass through untouched;
    a full clogkit trials table is one such table.

    Parameters
    ----------
    trials : pandas.DataFrame
        One row per trial.
    columns : sequence of str
        Further columns that must be present.
    name : str
        The table's name in error messages (e.g. its file name).

    Returns
    -------
    pandas.DataFrame
        A copy with ``outcome`` (str; derived from ``clogged`` when absent), ``w_over_d``
        (float) and, where present, ``clogged`` (nullable boolean) and ``n_initial,
        n_remaining`` (Int64).

    Raises
    ------
    TableError
        Naming the missing column, or the column whose values cannot be read.

    Examples
    --------
    >>> import pandas as pd
    >>> t = outcome_trials(pd.DataFrame({"w_over_d": [1.0, 1.2], "clogged": [True, False]}))
    >>> t["outcome"].tolist()
    ['clogged', 'drained']
    """
    if not isinstance(trials, pd.DataFrame):
        raise TableError(f"{name}: expected a table, got {type(trials).__name__}")
    df = trials.copy()
    if "outcome" not in df.columns and "clogged" not in df.columns:
        raise TableError(
            f"{name}: missing column outcome (drained|clogged per trial) or a boolean "
            f"clogged column (columns: {', '.join(map(str, df.columns))})"
        )
    missing = [c for c in dict.fromkeys(["w_over_d", *columns]) if c not in df.columns]
    if missing:
        raise TableError(
            f"{name}: missing column{'s' if len(missing) > 1 else ''} {', '.join(missing)} "
            f"(columns: {', '.join(map(str, df.columns))})"
        )
    if "clogged" in df.columns:
        flags = df["clogged"].map(_flag)
        unreadable = flags.map(lambda v: v is _BAD)
        if unreadable.any():
            shown = ", ".join(map(repr, df.loc[unreadable, "clogged"].astype(str).unique()[:3]))
            raise TableError(
                f"{name}: column clogged must be true/false (or blank), got {shown} "
                f"for trial(s) {_trial_ids(df, unreadable)}"
            )
        df["clogged"] = flags.astype("boolean")
    if "outcome" in df.columns:
        df["outcome"] = df["outcome"].astype(object).where(df["outcome"].notna(), "")
        df["outcome"] = df["outcome"].astype(str).str.strip()
        bad = sorted(set(df["outcome"]) - set(OUTCOMES))
        if bad:
            raise TableError(
                f"{name}: column outcome has unknown value(s) {', '.join(map(repr, bad))} "
                f"(allowed: {', '.join(OUTCOMES)})"
            )
    else:
        flag = df["clogged"]
        df["outcome"] = np.where(
            flag.isna(), "unknown", np.where(flag.fillna(False), "clogged", "drained")
        )
    w = pd.to_numeric(df["w_over_d"], errors="coerce")
    unreadable = w.isna() & df["w_over_d"].notna()
    if unreadable.any():
        raise TableError(
            f"{name}: column w_over_d is not a number for trial(s) {_trial_ids(df, unreadable)}"
        )
    df["w_over_d"] = w.astype(float)
    for column in ("n_initial", "n_remaining"):
        if column not in df.columns:
            continue
        values = pd.to_numeric(df[column], errors="coerce")
        bad = (values.isna() & df[column].notna()) | (values < 0) | (np.mod(values, 1) != 0)
        if bad.fillna(False).any():
            raise TableError(
                f"{name}: column {column} must hold whole numbers >= 0 "
                f"(trial(s) {_trial_ids(df, bad.fillna(False))})"
            )
        df[column] = values.astype("Int64")
    if {"n_initial", "n_remaining"} <= set(df.columns):
        over = (df["n_remaining"] > df["n_initial"]).fillna(False)
        if over.any():
            raise TableError(
                f"{name}: n_remaining exceeds n_initial for trial(s) {_trial_ids(df, over)}"
            )
    return df


def _finished_trials(trials: pd.DataFrame, name: str, columns=()) -> pd.DataFrame:
    trials = outcome_trials(trials, columns=columns, name=name)
    done = trials[trials["outcome"].isin(FINISHED)].copy()
    clogged = done["outcome"] == "clogged"
    if "clogged" in done.columns:
        flag = done["clogged"]
        conflict = (flag.notna() & (flag != clogged)).fillna(False)
        if conflict.any():
            raise TableError(
                f"{name}: the clogged column contradicts the outcome for trial(s) "
                f"{_trial_ids(done, conflict)}"
            )
    missing = done["w_over_d"].isna()
    if missing.any():
        raise TableError(f"{name}: finished trial(s) {_trial_ids(done, missing)} have no w_over_d")
    done["_clogged"] = clogged.to_numpy()
    return done


def pclog_table(
    trials: pd.DataFrame,
    *,
    by: Sequence[str] = (),
    bins: str | int = "auto",
    bin_width: float | None = None,
    ci: str = "wilson",
    level: float = 0.95,
    name: str = "trials table",
) -> pd.DataFrame:
    """P_clog per series and w/d from a trials table.

    Parameters
    ----------
    trials : pandas.DataFrame
        A ``trials`` table (see :mod:`clogkit.tables`). Only drained/clogged trials count.
    by : sequence of str
        Condition columns defining the series (e.g. ``["g_over_f0"]``).
    bins : {"auto", "exact"} or int
        Group by exact w/d values, or into that many equal-width bins per series.
        ``"auto"``: exact values when they repeat (at least 3 trials per value on average),
        else √n bins (3 to 20).
    bin_width : float, optional
        Equal-width bins of this width in w/d instead (overrides ``bins``).
    ci : {"wilson", "clopper-pearson"}
        Binomial interval for ``p_lo, p_hi`` (default Wilson).
    level : float
        Confidence level of the interval.
    name : str
        The table's name in error messages.

    Returns
    -------
    pandas.DataFrame
        One row per (series, w/d): the series columns (``by`` plus carried conditions),
        ``w_over_d`` (the mean w/d of the trials in the point: the exact value, or the
        mean of a bin's members), ``n_trials, n_clogged, p_clog, p_lo, p_hi,
        p_err_poisson`` (√n_clogged/n_trials), ``ci_method``, ``ci_level``; when binned
        also ``w_over_d_lo, w_over_d_hi`` (bin edges).

    Raises
    ------
    TableError
        If the table breaks the trials contract or has no finished trials.
    ParameterError
        For an unknown CI method or a condition varying within a series.
    """
    done = _finished_trials(trials, name, columns=by)
    if done.empty:
        raise TableError(f"{name}: no finished trials (outcome drained or clogged) to count")
    columns = series_conditions(done, by, name=name)
    carried = columns[len(_check_by(done, by, name)) :]
    rows = []
    binned = False
    for key, sub in _groups(done, list(dict.fromkeys(by))):
        x = sub["w_over_d"].to_numpy(dtype=float)
        mode = "width" if bin_width is not None else _resolve_bins(bins, len(x), np.unique(x).size)
        labels, edges = _bin_labels(x, None if mode == "width" else mode, bin_width)
        binned = binned or edges is not None
        clogged = sub["_clogged"].to_numpy(dtype=bool)
        condition = {
            **key,
            **{
                c: _plain(sub[c].dropna().iloc[0]) if sub[c].notna().any() else None
                for c in carried
            },
        }
        for label in np.unique(labels):
            member = labels == label
            row = {
                **condition,
                "w_over_d": float(x[member].mean()),
                "n_trials": int(member.sum()),
                "n_clogged": int(clogged[member].sum()),
            }
            if edges is not None:
                row["w_over_d_lo"] = float(edges[label])
                row["w_over_d_hi"] = float(edges[label + 1])
            rows.append(row)
    out = pd.DataFrame(rows)
    if not binned:
        out = out.drop(columns=["w_over_d_lo", "w_over_d_hi"], errors="ignore")
    return _with_probabilities(out, columns, ci=ci, level=level)


def pclog_from_counts(
    counts: pd.DataFrame,
    *,
    by: Sequence[str] = (),
    ci: str = "wilson",
    level: float = 0.95,
    name: str = "P_clog table",
) -> pd.DataFrame:
    """A P_clog table from a ready table of counts (``w_over_d, n_trials, n_clogged``).

    Rows with the same series and w/d are added together. Other columns that apply to a
    whole series pass through where they are constant (see :func:`series_conditions`);
    any further columns are kept from the first row of each point.

    Returns
    -------
    pandas.DataFrame
        As :func:`pclog_table` (without bin edges).
    """
    missing = [c for c in _COUNT_COLUMNS if c not in counts.columns]
    if missing:
        raise TableError(
            f"{name}: missing column{'s' if len(missing) > 1 else ''} "
            f"{', '.join(missing)} (a P_clog table has w_over_d, n_trials, n_clogged)"
        )
    df = counts.copy()
    for column in _COUNT_COLUMNS:
        if df[column].isna().any() or not pd.api.types.is_numeric_dtype(df[column].dtype):
            raise TableError(f"{name}: {column} must be a number on every row")
    for column in ("n_trials", "n_clogged"):
        values = df[column].to_numpy(dtype=float)
        if np.any(np.mod(values, 1) != 0) or np.any(values < 0):
            raise TableError(f"{name}: {column} must hold whole numbers >= 0")
        df[column] = values.astype(np.int64)
    if (df["n_clogged"] > df["n_trials"]).any():
        raise TableError(f"{name}: n_clogged exceeds n_trials on some rows")
    df = df[df["n_trials"] > 0]
    if df.empty:
        raise TableError(f"{name}: no row has n_trials > 0")
    columns = series_conditions(df, by, name=name)
    df = df.assign(_w=_canon(df["w_over_d"].astype(float)))
    derived = {"p_clog", "p_lo", "p_hi", "p_err_poisson", "ci_method", "ci_level"}
    others = [c for c in df.columns if c not in {*columns, *_COUNT_COLUMNS, "_w", *derived}]
    grouped = df.groupby([*columns, "_w"], dropna=False, sort=True)
    agg = {
        "w_over_d": "first",
        "n_trials": "sum",
        "n_clogged": "sum",
        **{c: "first" for c in others},
    }
    out = grouped.agg(agg).reset_index().drop(columns="_w")
    out = out[[*columns, *_COUNT_COLUMNS, *others]]
    return _with_probabilities(out, columns, ci=ci, level=level)


def _with_probabilities(df: pd.DataFrame, columns: list[str], *, ci: str, level: float):
    k = df["n_clogged"].to_numpy(dtype=float)
    n = df["n_trials"].to_numpy(dtype=float)
    lo, hi = binomial_interval(k, n, method=ci, level=level)
    out = df.copy()
    out["n_trials"] = out["n_trials"].astype(np.int64)
    out["n_clogged"] = out["n_clogged"].astype(np.int64)
    out["p_clog"] = k / n
    out["p_lo"] = lo
    out["p_hi"] = hi
    out["p_err_poisson"] = poisson_error(k, n)
    out["ci_method"] = ci
    out["ci_level"] = float(level)
    out = out.sort_values([*columns, "w_over_d"], kind="stable").reset_index(drop=True)
    tables.validate(out, "pclog")
    return out


#: Columns of a fits table that describe the fit (the rest name the series).
FIT_COLUMNS = (
    "a",
    "a_lo",
    "a_hi",
    "b",
    "b_lo",
    "b_hi",
    "method",
    "ci_method",
    "ci_level",
    "n_points",
    "n_trials",
    "converged",
    "message",
)
#: The fit columns ``clogkit pclog --json`` prints for each series.
JSON_FIT_COLUMNS = FIT_COLUMNS[:-2]


def fit_pclog(
    points: pd.DataFrame,
    *,
    by: Sequence[str] = (),
    method: str = "ls",
    level: float = 0.95,
    ci: str | None = None,
    n_boot: int = 1000,
    seed: int | None = 0,
) -> tuple[pd.DataFrame, list[tuple[dict, str]]]:
    """Fit the sigmoid to every series of a P_clog (or per-trial counts) table.

    Parameters
    ----------
    points : pandas.DataFrame
        ``w_over_d, n_trials, n_clogged`` plus the series columns, e.g. the output of
        :func:`pclog_table` (with ``bins="exact"`` for a maximum-likelihood fit on the
        trials' own w/d).
    by : sequence of str
        Series columns.
    method : {"ls", "mle"}
        See :func:`clogkit.analysis.sigmoid.fit_sigmoid`.
    level, ci, n_boot, seed
        Passed to :func:`~clogkit.analysis.sigmoid.fit_sigmoid`.

    Returns
    -------
    fits : pandas.DataFrame
        One row per fitted series (``fits`` contract): series columns, ``a, a_lo, a_hi, b,
        b_lo, b_hi, method, ci_method, ci_level, n_points, n_trials, converged, message``.
    failures : list of (dict, str)
        Series that could not be fitted: their condition values and the reason.
    """
    columns = series_conditions(points, by, name="P_clog table")
    carried = columns[len(_check_by(points, by, "P_clog table")) :]
    rows, failures = [], []
    for key, sub in _groups(points, list(dict.fromkeys(by))):
        condition = {
            **key,
            **{
                c: _plain(sub[c].dropna().iloc[0]) if sub[c].notna().any() else None
                for c in carried
            },
        }
        try:
            fit = fit_sigmoid(
                sub["w_over_d"],
                sub["n_trials"],
                sub["n_clogged"],
                method=method,
                level=level,
                ci=ci,
                n_boot=n_boot,
                seed=seed,
            )
        except FitError as exc:
            failures.append((condition, str(exc)))
            continue
        rows.append({**condition, **fit.to_dict()})
    fits = pd.DataFrame(rows, columns=[*columns, *FIT_COLUMNS])
    if not fits.empty:
        tables.validate(fits, "fits")
    return fits, failures


def series_label(condition: dict) -> str:
    """A short human label of a series, e.g. ``"g/F0 = 0.01"`` (empty for no conditions)."""
    names = {"g_over_f0": "g/F0", "tilt_deg": "θ", "delta_over_d": "δ/d", "f0": "F0"}
    parts = []
    for column, value in condition.items():
        if value is None or (isinstance(value, float) and np.isnan(value)):
            continue
        shown = f"{value:.3g}" if isinstance(value, float) else str(value)
        if column == "tilt_deg":
            shown += "°"
        parts.append(f"{names.get(column, column)} = {shown}")
    return ", ".join(parts)


# --- the read–merge–fit flow (``clogkit pclog``, the demo) -----------------------------


def read_pclog_inputs(paths: Sequence, *, columns: Sequence[str] = ()):
    """Read trials tables and ready P_clog (counts) tables for :func:`pclog_fits`.

    Parameters
    ----------
    paths : sequence of path
        Each a per-trial table (``w_over_d`` and ``outcome``, or a boolean ``clogged``) or
        a P_clog table (``w_over_d, n_trials, n_clogged``). A ``trials.csv`` gets the
        ``corrections.csv`` beside it applied (:func:`clogkit.corrections.apply_beside`).
    columns : sequence of str
        Further columns a per-trial table must hold (the series columns; ``n_initial,
        n_remaining`` for the per-particle rate); the message names the one missing.

    Returns
    -------
    trials : pandas.DataFrame or None
        All per-trial tables, concatenated (None if there were none).
    counts : pandas.DataFrame or None
        All P_clog tables, concatenated (None if there were none).
    corrected : list of clogkit.corrections.CorrectionReport
        One report per ``corrections.csv`` applied.
    """
    from clogkit.corrections import apply_beside
    from clogkit.errors import InputError

    trials, counts, corrected = [], [], []
    for path in paths:
        df = tables.read_table(path)
        if is_counts_table(df) and "clogged" not in df.columns:
            counts.append(df)
        elif "outcome" in df.columns or "clogged" in df.columns:
            df, report = apply_beside(path, df)  # the corrections.csv beside trials.csv
            if report.path is not None:
                corrected.append(report)
            trials.append(outcome_trials(df, columns=columns, name=str(path)))
        else:
            raise InputError(
                path,
                "neither a per-trial table (no outcome or clogged column) nor a P_clog "
                "table (w_over_d, n_trials, n_clogged)",
            )
    trials_df = pd.concat(trials, ignore_index=True) if trials else None
    counts_df = pd.concat(counts, ignore_index=True) if counts else None
    return trials_df, counts_df, corrected


def merge_counts(
    points: pd.DataFrame | None,
    counts: pd.DataFrame | None,
    *,
    by: Sequence[str] = (),
    ci: str = "wilson",
    level: float = 0.95,
) -> pd.DataFrame | None:
    """Add ready counts to P_clog points from trials (same series and w/d are summed)."""
    if counts is None:
        return points
    if points is None:
        return pclog_from_counts(counts, by=by, ci=ci, level=level, name="P_clog table")
    keep = [
        c
        for c in points.columns
        if c not in ("p_clog", "p_lo", "p_hi", "p_err_poisson", "ci_method", "ci_level")
    ]
    both = pd.concat([points[keep], counts], ignore_index=True)
    return pclog_from_counts(both, by=by, ci=ci, level=level, name="P_clog tables")


def warn_unconverged(trials: pd.DataFrame) -> None:
    """One :class:`~clogkit.errors.ClogkitWarning` when the trials hold unfinished runs or
    runs whose relaxation did not converge (``relaxed`` False), with how many of each."""
    import warnings

    from clogkit.errors import ClogkitWarning

    unfinished = int((trials["outcome"] == "unfinished").sum()) if "outcome" in trials else 0
    unrelaxed = 0
    if "relaxed" in trials:
        unrelaxed = int(trials["relaxed"].astype(str).str.strip().str.lower().eq("false").sum())
    if unfinished or unrelaxed:
        parts = []
        if unfinished:
            parts.append(f"{unfinished} unfinished (stopped by max_time, left out)")
        if unrelaxed:
            parts.append(f"{unrelaxed} whose start did not converge (relaxed = False)")
        warnings.warn(
            f"warning: the trials hold {' and '.join(parts)} of {len(trials)} run(s); "
            "P_clog may be biased",
            ClogkitWarning,
            stacklevel=3,
        )


@dataclass
class PclogFits:
    """What :func:`pclog_fits` found.

    Attributes
    ----------
    pclog : pandas.DataFrame
        The P_clog table (``pclog`` contract), trials and ready counts merged.
    fits : pandas.DataFrame or None
        The sigmoid fits (``fits`` contract) of every method, None if none succeeded.
    failures : list of (str, dict, str)
        ``(method, condition, reason)`` of each series that could not be fitted.
    rates : pandas.DataFrame or None
        The per-particle clog rate per series and w/d (when asked for).
    skipped : dict
        Outcome → number of trials left out (only drained/clogged count).
    """

    pclog: pd.DataFrame
    fits: pd.DataFrame | None
    failures: list = field(default_factory=list)
    rates: pd.DataFrame | None = None
    skipped: dict = field(default_factory=dict)


def pclog_fits(
    trials: pd.DataFrame | None,
    counts: pd.DataFrame | None = None,
    *,
    by: Sequence[str] = (),
    method: str = "ls",
    bins: str | int = "auto",
    bin_width: float | None = None,
    ci: str = "wilson",
    level: float = 0.95,
    fit_ci: str = "profile",
    n_boot: int = 1000,
    seed: int | None = 0,
    per_particle: bool = False,
    at_n: Sequence[int] = (),
) -> PclogFits:
    """P_clog per series and w/d from trials and ready counts, and its sigmoid fits.

    The whole flow of ``clogkit pclog`` and of the demo: :func:`pclog_table` of the
    trials, ready counts merged in (:func:`merge_counts`), :func:`fit_pclog` by each
    method, and optionally the per-particle rate
    (:func:`clogkit.analysis.survival.per_particle_table`). Warns once when the trials
    hold unfinished or unrelaxed runs (:func:`warn_unconverged`).

    Parameters
    ----------
    trials : pandas.DataFrame or None
        Per-trial table (``w_over_d``, ``outcome`` and the ``by`` columns), e.g. from
        :func:`read_pclog_inputs`.
    counts : pandas.DataFrame, optional
        Ready counts ``w_over_d, n_trials, n_clogged`` (plus the ``by`` columns).
    by : sequence of str
        Series columns.
    method : {"ls", "mle", "both"}
        Least squares on the points (the paper's), binomial maximum likelihood on the
        trials at their own w/d, or both.
    bins, bin_width, ci, level
        As :func:`pclog_table`; ``level`` is also that of the fits' intervals.
    fit_ci : {"profile", "bootstrap"}
        Intervals of the mle fit (the ls fit always uses a parametric bootstrap).
    n_boot, seed
        Bootstrap replicates and seed (:func:`fit_pclog`).
    per_particle : bool
        Also the per-particle clog rate (needs per-trial tables with ``n_initial,
        n_remaining``).
    at_n : sequence of int
        With ``per_particle``: P_clog predicted for trials of these numbers of particles.

    Returns
    -------
    PclogFits
    """
    if method not in ("ls", "mle", "both"):
        raise ParameterError(f"method must be one of ls, mle, both, got {method!r}")
    if trials is None and counts is None:
        raise ParameterError("pclog_fits needs trials or counts, got neither")
    by = list(by)
    skipped = skipped_outcomes(trials) if trials is not None else {}
    if trials is not None:
        warn_unconverged(trials)
    points = None
    if trials is not None:
        points = pclog_table(trials, by=by, bins=bins, bin_width=bin_width, ci=ci, level=level)
    pclog = merge_counts(points, counts, by=by, ci=ci, level=level)
    rates = None
    if per_particle:
        from clogkit.analysis.survival import per_particle_table

        if trials is None:
            raise ParameterError("per_particle needs per-trial tables (n_initial, n_remaining)")
        rates = per_particle_table(trials, by=by, at_n=at_n, level=level)

    fit_tables, failures = [], []
    for name in ["ls", "mle"] if method == "both" else [method]:
        fit_points = pclog
        if name == "mle" and trials is not None:
            # Likelihood of the trials at their own w/d, not at bin centres.
            exact = pclog_table(trials, by=by, bins="exact", ci=ci, level=level)
            fit_points = merge_counts(exact, counts, by=by, ci=ci, level=level)
        from clogkit.progress import stage

        with stage(f"pclog: {name} fits"):
            fits, failed = fit_pclog(
                fit_points,
                by=by,
                method=name,
                level=level,
                ci=fit_ci if name == "mle" else None,
                n_boot=n_boot,
                seed=seed,
            )
        fit_tables.append(fits)
        failures += [(name, condition, reason) for condition, reason in failed]
    fitted = [f for f in fit_tables if not f.empty]
    fits = pd.concat(fitted, ignore_index=True) if fitted else None
    return PclogFits(pclog=pclog, fits=fits, failures=failures, rates=rates, skipped=skipped)
