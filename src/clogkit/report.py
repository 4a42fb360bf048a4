"""One self-contained HTML page to review an analysis or sweep folder (``clogkit report``).

The page (``report.html``; images inline as ``data:`` URIs, no network, no server) holds

* a summary: trials per outcome, the corrections applied (``corrections.csv``, see
  :mod:`clogkit.corrections`) and the provenance of the page;
* a **to review** list: the trials ranked by their doubt score (below);
* the P_clog figure of the corrected trials with least-squares sigmoid fits;
* the trials table, sortable by any column (click a header); for an analysis folder each
  row has a thumbnail of the trial's ``overlay.png`` that opens the full overlay with its
  ``particles_left.png``.

Doubt score
-----------
The sum of five parts, each between 0 (no doubt) and 1 (:func:`doubt_scores`):

``outcome``
    1 for ``ambiguous`` or ``unfinished`` (the trial does not count in P_clog until a
    person decides); 0.5 for ``clogged`` without an arch spanning the exit.
``w_err``
    The standard error of w/d implied by ``w_err`` (px, as the trials contract has it:
    σ(w/d) = (w/d) w_err / w_px, with w_px = w for trials in px, else the exit width in
    px recorded with the trial's tracks), over :data:`SIGMA_WD_REF` = 0.05, half the narrowest
    sigmoid width b the paper reports (0.11): a trial whose w/d is that uncertain could
    sit in a neighbouring bin. Capped at 1; 0 without a ``w_err``.
``score``
    From the median detection score of the trial (``detections.parquet``: the fraction
    of rim rays that support a circle; the detector accepts from 0.5): 0 at
    :data:`SCORE_GOOD` = 0.75 or above, rising linearly to 1 at the acceptance floor 0.5.
``few``
    Few particles at the start, against the folder's median ``n_initial``: 0 from half the
    median up, rising linearly to 1 at none (a refill that went wrong, or detections lost).
``arch``
    For a clogged trial of a video: the smallest contact tolerance at which the arch
    still spans the exit on the trial's last frame, found by bisection with
    :func:`clogkit.vision.trial.arch_of` (a spanning chain can only appear as the
    tolerance grows), as a fraction f of the tolerance the analysis allows
    (:data:`clogkit.vision.trial.ARCH_CONTACT_TOLERANCE`): 0 for f <= 1/2, rising
    linearly to 1 at f = 1 (the arch holds only by the last of the slack).

The doubt score ranks; it does not decide. Everything it used is in the table.
"""

from __future__ import annotations

import base64
import html
import json
import math
import os
import string
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
import pandas as pd

from clogkit.errors import ClogkitError, InputError, ParameterError

REPORT_FILE = "report.html"
#: Standard error of w/d that counts as fully doubtful (half the paper's narrowest b).
SIGMA_WD_REF = 0.05
#: Median detection score from which a trial's detections raise no doubt.
SCORE_GOOD = 0.75
#: Detection score below which the detector rejects a circle.
SCORE_FLOOR = 0.5
#: Width of the thumbnails, px.
THUMB_WIDTH = 160
#: Parts of the doubt score, in the order of the table's columns.
DOUBT_PARTS = ("outcome", "w_err", "score", "few", "arch")


@dataclass
class Report:
    """What :func:`write_report` wrote and found."""

    path: Path
    kind: str
    n_trials: int
    n_thumbnails: int
    corrections: object
    to_review: list = field(default_factory=list)
    fit_lines: list = field(default_factory=list)


def trial_dir(folder: Path, trial: str) -> Path | None:
    """Folder of a video trial's outputs (``<source>/trial_NN``), or None if absent."""
    prefix, sep, number = str(trial).rpartition("#")
    if not sep or not number.isdigit():
        return None
    path = Path(folder) / prefix / f"trial_{int(number):02d}"
    return path if path.is_dir() else None


def _median_score(folder: Path | None) -> float:
    if folder is None or not (folder / "detections.parquet").is_file():
        return math.nan
    import pyarrow.parquet as pq

    path = folder / "detections.parquet"
    if "score" not in pq.read_schema(path).names:
        return math.nan
    scores = pq.read_table(path, columns=["score"]).column("score").to_numpy()
    return float(np.median(scores)) if scores.size else math.nan


def arch_tolerance_needed(folder: Path | None, *, steps: int = 7) -> float:
    """Smallest contact tolerance, as a fraction of the analysis' own, at which an arch
    spans the exit on the last frame of the trial in ``folder``.

    The hopper is rebuilt from the provenance of ``tracks.parquet`` (exit width, wall
    angles, exit position, flow). NaN when the trial has no tracks, or no arch at the
    full tolerance (then the outcome part of the doubt score speaks).
    """
    if folder is None or not (folder / "tracks.parquet").is_file():
        return math.nan
    from clogkit.hopper import Hopper, PixelFrame
    from clogkit.tables import read_provenance
    from clogkit.vision.trial import ARCH_CONTACT_TOLERANCE, arch_of

    path = folder / "tracks.parquet"
    fit = ((read_provenance(path) or {}).get("parameters") or {}).get("hopper") or {}
    needed = ("exit_width_px", "left_angle_deg", "right_angle_deg", "exit_x_px", "exit_y_px")
    if any(fit.get(k) is None for k in needed):
        return math.nan
    tracks = pd.read_parquet(path, columns=["frame", "x", "y", "r"])
    if tracks.empty:
        return math.nan
    last = tracks[tracks["frame"] == tracks["frame"].max()]
    reach = float(np.hypot(last["x"] - fit["exit_x_px"], last["y"] - fit["exit_y_px"]).max())
    hopper = Hopper(
        exit_width=float(fit["exit_width_px"]),
        wall_angle_deg=float(fit["left_angle_deg"]),
        right_wall_angle_deg=float(fit["right_angle_deg"]),
        funnel_height=max(reach, 1.0),
    )
    frame = PixelFrame(
        origin_px=(float(fit["exit_x_px"]), float(fit["exit_y_px"])),
        px_per_unit=1.0,
        flow=fit.get("flow", "down"),
    )

    def spans(fraction: float) -> bool:
        tolerance = fraction * ARCH_CONTACT_TOLERANCE
        return bool(arch_of(last, hopper, frame, contact_tolerance=tolerance))

    if not spans(1.0):
        return math.nan
    lo, hi = 0.0, 1.0
    if spans(lo):
        return 0.0
    for _ in range(steps):  # spans(hi) and not spans(lo)
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if spans(mid) else (mid, hi)
    return hi


def _exit_width_px(folder: Path | None) -> float:
    """Exit width in px recorded with a video trial's tracks (NaN if not found)."""
    if folder is None or not (folder / "tracks.parquet").is_file():
        return math.nan
    from clogkit.tables import read_provenance

    meta = read_provenance(folder / "tracks.parquet") or {}
    value = ((meta.get("parameters") or {}).get("hopper") or {}).get("exit_width_px")
    return float(value) if value is not None else math.nan


def _sigma_wd(trials: pd.DataFrame, dirs: list) -> pd.Series:
    """Standard error of w/d from ``w_err`` (px): (w/d) w_err / w_px."""
    if "w_err" not in trials.columns:
        return pd.Series(np.nan, index=trials.index)
    wd = pd.to_numeric(trials["w_over_d"], errors="coerce")
    w_err = pd.to_numeric(trials["w_err"], errors="coerce")
    in_px = trials.get("length_unit", pd.Series("px", index=trials.index)).astype(str) == "px"
    w = pd.to_numeric(trials["w"], errors="coerce")
    w_px = pd.Series(
        [
            float(width) if px else (_exit_width_px(d) if pd.notna(err) else math.nan)
            for width, px, err, d in zip(w, in_px, w_err, dirs)
        ],
        index=trials.index,
    )
    return wd * w_err / w_px


def doubt_scores(trials: pd.DataFrame, folder: str | os.PathLike | None = None) -> pd.DataFrame:
    """The doubt score of every trial and its parts (see the module documentation).

    Parameters
    ----------
    trials : pandas.DataFrame
        A trials table (corrections applied).
    folder : path, optional
        The analysis folder, for the per-trial detections and tracks (video trials).

    Returns
    -------
    pandas.DataFrame
        Indexed like ``trials``: ``doubt`` (sum of the parts), ``doubt_<part>`` for each
        of :data:`DOUBT_PARTS`, ``sigma_w_over_d``, ``median_score``, ``arch_fraction``
        (NaN where not measured), and ``reasons`` (text, the parts above 0).

    Examples
    --------
    >>> import pandas as pd
    >>> t = pd.DataFrame({"trial": ["a", "b", "c"], "n_initial": [100, 100, 20],
    ...                   "outcome": ["clogged", "ambiguous", "drained"],
    ...                   "arch_size": [3, None, 0]})
    >>> doubt_scores(t)[["doubt", "reasons"]].values.tolist()
    [[0.0, ''], [1.0, 'outcome ambiguous'], [0.6, 'few particles (20, median 100)']]
    """
    out = pd.DataFrame(index=trials.index)
    outcome = trials["outcome"].astype(str)
    no_arch = (outcome == "clogged") & (
        trials["arch_size"].isna() if "arch_size" in trials.columns else False
    )
    out["doubt_outcome"] = np.where(
        outcome.isin(["ambiguous", "unfinished"]), 1.0, np.where(no_arch, 0.5, 0.0)
    )
    dirs = [trial_dir(Path(folder), t) if folder else None for t in trials["trial"]]
    sigma = _sigma_wd(trials, dirs)
    out["sigma_w_over_d"] = sigma
    out["doubt_w_err"] = (sigma / SIGMA_WD_REF).clip(0.0, 1.0).fillna(0.0)

    is_video = trials.get("kind", pd.Series("", index=trials.index)).astype(str) != "simulation"
    out["median_score"] = [_median_score(d) for d in dirs]
    out["doubt_score"] = (
        ((SCORE_GOOD - out["median_score"]) / (SCORE_GOOD - SCORE_FLOOR)).clip(0.0, 1.0)
    ).fillna(0.0)

    n0 = pd.to_numeric(trials["n_initial"], errors="coerce").astype(float)
    median_n = float(np.nanmedian(n0)) if n0.notna().any() else math.nan
    out["doubt_few"] = ((1.0 - n0 / (0.5 * median_n)).clip(0.0, 1.0)).fillna(0.0)

    fractions = [
        arch_tolerance_needed(d) if (o == "clogged" and v and d is not None) else math.nan
        for o, v, d in zip(outcome, is_video, dirs)
    ]
    out["arch_fraction"] = fractions
    out["doubt_arch"] = ((out["arch_fraction"] - 0.5) / 0.5).clip(0.0, 1.0).fillna(0.0)
    out["doubt"] = out[[f"doubt_{p}" for p in DOUBT_PARTS]].sum(axis=1).round(3)

    reasons = []
    for k, idx in enumerate(trials.index):
        why = []
        if out.at[idx, "doubt_outcome"] > 0:
            why.append(
                "clogged without an arch" if no_arch.iloc[k] else f"outcome {outcome.iloc[k]}"
            )
        if out.at[idx, "doubt_w_err"] > 0:
            why.append(f"w/d ± {sigma.iloc[k]:.3f}")
        if out.at[idx, "doubt_score"] > 0:
            why.append(f"low detection score (median {out.at[idx, 'median_score']:.2f})")
        if out.at[idx, "doubt_few"] > 0:
            why.append(f"few particles ({n0.iloc[k]:.0f}, median {median_n:.0f})")
        if out.at[idx, "doubt_arch"] > 0:
            why.append(
                f"arch needs {100 * out.at[idx, 'arch_fraction']:.0f}% of the contact tolerance"
            )
        reasons.append("; ".join(why))
    out["reasons"] = reasons
    return out


# --- images ------------------------------------------------------------------------------


def _data_uri(data: bytes, mime: str) -> str:
    return f"data:{mime};base64,{base64.b64encode(data).decode('ascii')}"


def _image_uris(path: Path) -> tuple[str, str] | None:
    """(thumbnail JPEG, full image JPEG) data URIs of an overlay PNG, None if unreadable."""
    import cv2

    from clogkit.io.video import quiet_native_output

    with quiet_native_output():  # a damaged PNG is None here, not a libpng line
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        return None
    height, width = image.shape[:2]
    scale = THUMB_WIDTH / width
    thumb = cv2.resize(
        image, (THUMB_WIDTH, max(1, round(height * scale))), interpolation=cv2.INTER_AREA
    )
    ok1, thumb_jpg = cv2.imencode(".jpg", thumb, [cv2.IMWRITE_JPEG_QUALITY, 80])
    ok2, full_jpg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 90])
    if not (ok1 and ok2):
        return None
    return (
        _data_uri(thumb_jpg.tobytes(), "image/jpeg"),
        _data_uri(full_jpg.tobytes(), "image/jpeg"),
    )


def _pclog_figure(trials: pd.DataFrame, by):
    """(PNG data URI or None, lines describing the fits)."""
    import matplotlib

    matplotlib.use("Agg")
    import io

    import matplotlib.pyplot as plt

    from clogkit.analysis.pclog import CONDITION_COLUMNS, fit_pclog, pclog_table, series_label
    from clogkit.analysis.plots import plot_pclog

    if by is None:
        by = [c for c in CONDITION_COLUMNS if c in trials and trials[c].nunique() > 1]
    try:
        points = pclog_table(trials, by=by, bins="auto")
    except ClogkitError as error:
        return None, [f"no P_clog figure: {' '.join(str(error).split())}"]
    fits, failures = fit_pclog(points, by=by, method="ls")
    lines = []
    for _, row in fits.iterrows():
        label = series_label({c: row[c] for c in by}) or "all trials"
        lines.append(
            f"{label}: a = {row['a']:.4g} [{row['a_lo']:.4g}, {row['a_hi']:.4g}], "
            f"b = {row['b']:.3g} [{row['b_lo']:.3g}, {row['b_hi']:.3g}] "
            f"(least squares, {row['n_trials']} trials)"
        )
    for condition, reason in failures:
        label = series_label(condition) or "all trials"
        lines.append(f"{label}: not fitted ({reason})")
    ax = plot_pclog(points, fits if len(fits) else None, by=by)
    buffer = io.BytesIO()
    from clogkit.io.atomic import FIGURE_DPI

    ax.figure.savefig(buffer, format="png", dpi=FIGURE_DPI, bbox_inches="tight")
    plt.close(ax.figure)
    return _data_uri(buffer.getvalue(), "image/png"), lines


# --- HTML --------------------------------------------------------------------------------

#: Trial columns shown in the table, where present (then the doubt columns).
SHOWN = (
    "trial",
    "outcome",
    "w_over_d",
    "n_initial",
    "n_remaining",
    "arch_size",
    "d",
    "w",
    "w_err",
    "length_unit",
    "material",
    "g_over_f0",
    "tilt_deg",
    "t_end",
    "note",
)


def _cell(value, *, corrected=None, text_column=False) -> str:
    missing = value is None or value is pd.NA or (isinstance(value, float) and math.isnan(value))
    if missing:
        text, key = "", ""
    elif isinstance(value, (float, np.floating)):
        text, key = f"{value:.4g}", repr(float(value))
    else:
        text = str(value)
        key = text
    attrs = f' data-value="{html.escape(key)}"'
    classes = ["text"] if text_column else []
    if corrected is not None:
        old, new = ("(empty)" if v is None else v for v in corrected)
        classes.append("corrected")
        attrs += f' title="corrected: {html.escape(str(old))} → {html.escape(str(new))}"'
    if classes:
        attrs += f' class="{" ".join(classes)}"'
    return f"<td{attrs}>{html.escape(text)}</td>"


def _slug(trial: str, k: int) -> str:
    safe = "".join(ch if ch.isalnum() else "-" for ch in str(trial))
    return f"t{k}-{safe}"


def _corrections_table(corrections) -> str:
    """The rows of the corrections file as an HTML table (empty text when none)."""
    from clogkit.corrections import COLUMNS, read_corrections

    if corrections.path is None:
        return ""
    rows = read_corrections(corrections.path)
    head = "".join(f"<th>{html.escape(c)}</th>" for c in COLUMNS)
    body = "\n".join(
        "<tr>" + "".join(f'<td class="text">{html.escape(str(v))}</td>' for v in r) + "</tr>"
        for r in rows[list(COLUMNS)].itertuples(index=False)
    )
    return (
        f"<details><summary>The {len(rows)} correction(s) of {html.escape(corrections.path.name)}"
        f" (a later row for the same trial and field supersedes an earlier one)</summary>"
        f'<table id="corrections-table"><thead><tr>{head}</tr></thead>'
        f"<tbody>{body}</tbody></table></details>"
    )


def _template() -> string.Template:
    text = resources.files("clogkit").joinpath("templates/report.html").read_text("utf-8")
    return string.Template(text)


def _folder_kind(folder: Path) -> str:
    return "sweep" if (folder / "sweep.json").is_file() else "analysis"


def write_report(
    folder: str | os.PathLike,
    out: str | os.PathLike | None = None,
    *,
    by=None,
    top: int = 30,
) -> Report:
    """Write the review page of an analysis or sweep folder.

    Parameters
    ----------
    folder : path
        Holds ``trials.csv`` (``clogkit analyze --out`` or ``clogkit sweep --out``) and,
        maybe, ``corrections.csv``.
    out : path, optional
        The HTML file (default ``FOLDER/report.html``); written atomically.
    by : list of str, optional
        Series columns of the P_clog figure (default: the condition columns that vary).
    top : int
        Most trials in the "to review" list (those with doubt 0 are never listed).

    Returns
    -------
    Report
    """
    from clogkit._version import __version__
    from clogkit.corrections import read_trials
    from clogkit.io.atomic import atomic_write_text, provenance, to_jsonable
    from clogkit.progress import stage
    from clogkit.tables import read_provenance

    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(folder, "not a folder (give an analysis or sweep output folder)")
    if top < 0:
        raise ParameterError(f"top must be >= 0, got {top}")
    out = Path(out) if out is not None else folder / REPORT_FILE
    kind = _folder_kind(folder)
    with stage("report: read trials and corrections"):
        if kind == "sweep":
            # a running sweep keeps its newest rows in a results log beside trials.csv
            from clogkit.corrections import apply_beside
            from clogkit.sim.sweep import load_done

            done = load_done(folder)
            if done.empty:
                raise InputError(folder / "trials.csv", "the sweep has no finished run yet")
            trials, corrections = apply_beside(folder / "trials.csv", done)
        else:
            trials, corrections = read_trials(folder)
        trials = trials.reset_index(drop=True)
    with stage("report: doubt scores"):
        doubt = doubt_scores(trials, folder if kind == "analysis" else None)
    with stage("report: P_clog figure and fits"):
        figure, fit_lines = _pclog_figure(trials, by)

    with stage("report: images and table"):
        changed = corrections.changed
        shown = [c for c in SHOWN if c in trials.columns]
        has_images = kind == "analysis" and any(
            trial_dir(folder, t) is not None for t in trials["trial"]
        )
        head = ['<th data-type="text">overlay</th>'] if has_images else []
        text_columns = set()
        for column in shown:
            numeric = pd.api.types.is_numeric_dtype(trials[column]) and column != "trial"
            if not numeric:
                text_columns.add(column)
            head.append(
                f'<th data-type="{"number" if numeric else "text"}">{html.escape(column)}</th>'
            )
        head += [
            '<th data-type="number">doubt</th>',
            '<th data-type="number">median score</th>',
            '<th data-type="number">arch tolerance used</th>',
            '<th data-type="text">why</th>',
        ]
        rows, viewers, n_thumbs = [], [], 0
        for k, row in trials.iterrows():
            trial = str(row["trial"])
            slug = _slug(trial, k)
            cells = []
            if has_images:
                tdir = trial_dir(folder, trial)
                uris = _image_uris(tdir / "overlay.png") if tdir is not None else None
                if uris is None:
                    cells.append('<td data-value="">no overlay</td>')
                else:
                    thumb, full = uris
                    n_thumbs += 1
                    plot = tdir / "particles_left.png"
                    plot_img = (
                        f'<img alt="particles left, {html.escape(trial)}" loading="lazy" '
                        f'src="{_data_uri(plot.read_bytes(), "image/png")}">'
                        if plot.is_file()
                        else "<p>no particles_left.png</p>"
                    )
                    cells.append(
                        f'<td data-value="{html.escape(trial)}"><a href="#v-{slug}">'
                        f'<img class="thumb" alt="overlay, {html.escape(trial)}" '
                        f'src="{thumb}"></a></td>'
                    )
                    viewers.append(
                        f'<div class="viewer" id="v-{slug}"><div class="frame">'
                        f'<a class="close" href="#{slug}">close ✕</a>'
                        f"<h3>{html.escape(trial)}: {html.escape(str(row['outcome']))}</h3>"
                        f'<img class="full" alt="overlay, {html.escape(trial)}" '
                        f'loading="lazy" src="{full}">{plot_img}'
                        f"<p>{html.escape(doubt.at[k, 'reasons'] or 'no doubt raised')}</p>"
                        f"</div></div>"
                    )
            fixes = changed.get(trial, {})
            for column in shown:
                cells.append(
                    _cell(
                        row[column],
                        corrected=fixes.get(column),
                        text_column=column in text_columns,
                    )
                )
            cells.append(_cell(float(doubt.at[k, "doubt"])))
            cells.append(_cell(doubt.at[k, "median_score"]))
            cells.append(_cell(doubt.at[k, "arch_fraction"]))
            cells.append(_cell(doubt.at[k, "reasons"], text_column=True))
            classes = ' class="has-corrections"' if fixes else ""
            rows.append(
                f'<tr id="{slug}" data-trial="{html.escape(trial)}"{classes}>'
                + "".join(cells)
                + "</tr>"
            )

    ranked = doubt[doubt["doubt"] > 0].sort_values("doubt", ascending=False, kind="stable")
    review = []
    items = []
    for k in ranked.index[:top]:
        trial = str(trials.at[k, "trial"])
        review.append((trial, float(ranked.at[k, "doubt"]), ranked.at[k, "reasons"]))
        items.append(
            f'<li><a href="#{_slug(trial, k)}">{html.escape(trial)}</a> '
            f'<span class="score">{ranked.at[k, "doubt"]:.2f}</span> '
            f"{html.escape(ranked.at[k, 'reasons'])}</li>"
        )
    if not items:
        items.append("<li>no trial raises a doubt</li>")
    more = len(ranked) - len(review)

    counts = trials["outcome"].value_counts()
    outcome_text = ", ".join(f"{n} {name}" for name, n in sorted(counts.items()))
    if corrections.path is None:
        corrections_html = "no corrections (no corrections.csv)"
    else:
        corrections_html = html.escape(
            f"{corrections.n_corrections} correction(s) from {corrections.path.name} applied, "
            f"{corrections.rows_changed} trial row(s) changed"
        ) + (" (corrected cells are marked; hover for the old value)" if changed else "")
    corrections_table = _corrections_table(corrections)
    source_meta = read_provenance(folder / "trials.csv") or {}
    meta = provenance(
        {
            "folder": str(folder),
            "kind": kind,
            "by": by,
            "top": top,
            "corrections": corrections.record(),
            "trials_table": {
                "clogkit_version": source_meta.get("clogkit_version"),
                "created": source_meta.get("created"),
                "command": source_meta.get("command"),
            },
            "doubt": {"sigma_wd_ref": SIGMA_WD_REF, "score_good": SCORE_GOOD},
        }
    )
    page = _template().substitute(
        title=html.escape(f"clogkit report: {folder.name or folder}"),
        folder=html.escape(str(folder)),
        kind=kind,
        n_trials=len(trials),
        outcomes=html.escape(outcome_text),
        corrections=corrections_html,
        corrections_table=corrections_table,
        version=html.escape(__version__),
        created=html.escape(meta["created"]),
        review_items="\n".join(items),
        review_more=(
            f"<p>… and {more} more with a doubt above 0 (sort the table).</p>" if more > 0 else ""
        ),
        figure=(
            f'<img class="figure" alt="P_clog against w/d with sigmoid fits" src="{figure}">'
            if figure
            else ""
        ),
        fit_lines="\n".join(f"<li>{html.escape(line)}</li>" for line in fit_lines),
        table_hint=(
            "Click a column header to sort"
            + (
                "; click a thumbnail for the full overlay and the particles-left plot."
                if has_images
                else "."
            )
        ),
        table_head="".join(head),
        table_rows="\n".join(rows),
        viewers="\n".join(viewers),
        provenance=json.dumps(to_jsonable(meta), indent=1).replace("</", "<\\/"),
    )
    atomic_write_text(out, page)
    return Report(
        path=out,
        kind=kind,
        n_trials=len(trials),
        n_thumbnails=n_thumbs,
        corrections=corrections,
        to_review=review,
        fit_lines=fit_lines,
    )
