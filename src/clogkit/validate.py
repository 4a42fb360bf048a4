"""End-to-end validation of the video analysis on clogkit's own rendered videos.

:func:`validate` simulates short bubble-model trials (both outcomes, arches of one and
of several particles), renders each with :func:`clogkit.sim.render.render_run` in the
lab's looks, analyses the video with the code path of ``clogkit analyze``
(:func:`clogkit.vision.analyze.analyze_video`) and compares, per trial, the measured row
with the truth written beside the video (``FILE.truth.json``): outcome, arch size, N,
d, w/d, wall angle, and, on a few frames, detection recall, precision and centre error
against the true per-frame particles.

Targets (:data:`TARGETS`) are the issue's: outcome right on every trial, arch size exact
on at least 95 % of clogged trials, N within 1 %, mean d within 2 %, w/d within ±0.03,
wall angle within 0.5°, recall and precision at least 99 % for particles fully in view,
median centre error at most 0.05 d.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import astuple, dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd

from clogkit.errors import ParameterError, renamed_keywords
from clogkit.tables import MATERIALS

#: (material, g/F0, w/d, droplets, seed) of the quick validation (both materials and outcomes).
QUICK_CASES = (
    ("emulsion", 0.1, 0.6, 100, 3),
    ("emulsion", 0.1, 2.0, 100, 4),
    ("hydrogel", 0.01, 1.3, 100, 1),
    ("hydrogel", 0.01, 3.0, 100, 2),
)
#: Extra cases of the full validation: arches of one at g/F0 = 0.1 near the clogging
#: centre, several-particle arches at g/F0 = 0.01, more seeds of each material.
FULL_EXTRA = (
    ("emulsion", 0.1, 0.8, 120, 5),
    ("hydrogel", 0.1, 0.6, 120, 6),
    ("emulsion", 0.01, 1.5, 120, 7),
    ("hydrogel", 0.01, 1.6, 120, 8),
    ("emulsion", 0.01, 3.0, 120, 9),
    ("hydrogel", 0.1, 2.0, 120, 10),
    ("emulsion", 0.01, 1.3, 120, 11),
    ("hydrogel", 0.01, 1.2, 120, 12),
)

#: Name → (description, limit) of every target.
TARGETS = {
    "outcome": ("outcome right on every trial", 1.0),
    "arch": ("arch size exact on >= 95% of clogged trials", 0.95),
    "n": ("|N/N_true - 1| <= 0.01", 0.01),
    "d": ("|d/d_true - 1| <= 0.02", 0.02),
    "w_over_d": ("|w/d - w/d_true| <= 0.03", 0.03),
    "angle": ("|angle - angle_true| <= 0.5 deg", 0.5),
    "recall": ("detection recall >= 0.99", 0.99),
    "precision": ("detection precision >= 0.99", 0.99),
    "centre_error": ("median centre error <= 0.05 d", 0.05),
}

#: The second world (:mod:`clogkit.artificial.hopper_world`): (material, flow, plate
#: thickness px, end shape, codec, camera tilt deg, w/d, wall angle deg, g/F0, seed).
PLATE_QUICK = (
    ("emulsion", "up", 3.0, "square", "FFV1", 0.0, 0.8, 34.0, 0.1, 11),
    ("hydrogel", "down", 12.0, "horizontal", "MJPG", 0.5, 2.0, 40.0, 0.1, 12),
    ("emulsion", "down", 20.0, "bevelled", "H264", -0.7, 1.2, 34.0, 0.1, 13),
    ("hydrogel", "up", 30.0, "rounded", "FFV1", 1.0, 3.0, 45.0, 0.1, 14),
)
PLATE_EXTRA = (
    ("emulsion", "down", 2.5, "square", "MJPG", 0.3, 0.6, 30.0, 0.1, 15),
    ("hydrogel", "up", 8.0, "bevelled", "H264", 0.0, 1.6, 34.0, 0.1, 16),
    ("emulsion", "up", 40.0, "horizontal", "FFV1", -1.0, 2.5, 50.0, 0.1, 17),
    ("hydrogel", "down", 16.0, "rounded", "MJPG", 0.8, 1.0, 34.0, 0.1, 18),
    ("emulsion", "down", 10.0, "square", "H264", 0.0, 1.3, 60.0, 0.1, 19),
    ("hydrogel", "down", 24.0, "horizontal", "FFV1", -0.4, 0.8, 34.0, 0.1, 20),
    ("emulsion", "up", 6.0, "rounded", "MJPG", 0.6, 2.0, 40.0, 0.1, 21),
    ("hydrogel", "up", 14.0, "square", "H264", -0.9, 3.0, 34.0, 0.1, 22),
)
WORLDS = ("render", "plates")

PX_PER_D = 16.0
#: Static frames that end every rendered video (the clogged pile at rest, or the empty
#: hopper after draining).
TAIL_FRAMES = 15


@dataclass(frozen=True)
class ValidationReport:
    """Result of :func:`validate`.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per trial, truth and measured side by side (``*_true``, ``*_meas``), the
        per-trial errors and detection scores.
    summary : dict
        Per target: ``{"value": aggregate, "limit": ..., "passed": bool, "what": ...}``.
    passed : bool
    failed : list of str
        Names of the targets missed.
    """

    table: pd.DataFrame
    summary: dict
    passed: bool
    failed: list = field(default_factory=list)

    def to_dict(self) -> dict:
        """Plain values (the table as records)."""
        return {
            "table": self.table.to_dict("records"),
            "summary": self.summary,
            "passed": self.passed,
            "failed": list(self.failed),
        }


@dataclass(frozen=True)
class RenderCase:
    """One trial of the render world: a simulated run, rendered in ``material``."""

    material: str
    g: float
    w_over_d: float
    n: int
    seed: int

    @property
    def name(self) -> str:
        """The video's file stem, also the trial-name prefix."""
        return f"{self.material}_g{self.g:g}_w{self.w_over_d:g}_n{self.n}_s{self.seed}"


@renamed_keywords(styles="materials")
def cases(*, runs: int | None = None, materials=MATERIALS, quick: bool = False):
    """The trial cases to validate: a list of :class:`RenderCase`."""
    for s in materials:
        if s not in MATERIALS:
            raise ParameterError(f"material must be emulsion or hydrogel, got {s!r}")
    pool = list(QUICK_CASES) + ([] if quick else list(FULL_EXTRA))
    pool = [RenderCase(*c) for c in pool if c[0] in materials]
    if runs is None:
        return pool
    if runs < 1:
        raise ParameterError(f"runs must be at least 1, got {runs}")
    out = []
    k = 0
    while len(out) < runs:
        case = pool[k % len(pool)]
        out.append(replace(case, seed=case.seed + 100 * (k // len(pool))))
        k += 1
    return out


#: Largest centre distance of a detection paired with a true particle, in true diameters
#: (looser than the detector's 0.25 d targets: validate judges the analysis end to end).
SCORE_REACH = 0.5


def _simulate_and_render(case, folder: Path, *, frames: int):
    from clogkit.sim.model import SimParams
    from clogkit.sim.render import RenderOptions, render_run
    from clogkit.sim.run import run_simulation

    params = SimParams(
        g=case.g,
        w_over_d=case.w_over_d,
        n=case.n,
        seed=case.seed,
        trajectory_every=20,
        stop="arch",
    )
    run = run_simulation(params)
    name = case.name
    video = folder / f"{name}.avi"
    options = RenderOptions(
        material=case.material,
        px_per_d=PX_PER_D,
        seed=case.seed,
        max_frames=frames,
        tail_frames=TAIL_FRAMES,
    )
    truth = render_run(run, video, options)
    return name, video, truth


def compare_trial(truth: dict, result, rows: list[dict], *, score_frames=3) -> dict:
    """One validation row: truth and measured values, errors and detection scores."""
    from clogkit.sim.render import truth_detections

    t = truth["trial"]
    row = {
        "trial": Path(t["source"]).stem,
        "material": t["material"],
        "outcome_true": t["outcome"],
        "arch_true": int(t["arch_size"]) if t["clogged"] else 0,
        "n_true": int(t["n_initial"]),
        "d_true": float(t["d"]),
        "w_over_d_true": float(t["w_over_d"]),
        "angle_true": float(t["hopper_angle_deg"]),
    }
    if result is None or not rows:
        return {
            **row,
            "n_trials": 0,
            "outcome_meas": "error",
            "arch_meas": np.nan,
            "n_meas": np.nan,
            "d_meas": np.nan,
            "w_over_d_meas": np.nan,
            "angle_meas": np.nan,
            "recall": np.nan,
            "precision": np.nan,
            "centre_error": np.nan,
        }
    row.update(_measured(rows))
    row.update(_frame_scores(result.detections, truth_detections(truth), t, score_frames))
    return row


def _measured(rows) -> dict:
    """The measured columns of a validation row from the trial rows the analysis found
    (the trial with the most particles when a video gave several)."""
    main = max(rows, key=lambda r: r["n_initial"])
    arch = main["arch_size"]
    return {
        "n_trials": len(rows),
        "outcome_meas": main["outcome"] if len(rows) == 1 else f"{len(rows)} trials",
        "arch_meas": float(arch) if arch is not None and arch is not pd.NA else np.nan,
        "n_meas": float(main["n_initial"]),
        "d_meas": float(main["d"]),
        "w_over_d_meas": float(main["w_over_d"]),
        "angle_meas": float(main["hopper_angle_deg"]),
    }


def _frame_scores(found: pd.DataFrame, truth: pd.DataFrame, t, score_frames: int) -> dict:
    """Recall, precision and median centre error over ``score_frames`` evenly spaced
    frames of a trial (each frame's scores weighted by its true and found counts).

    Each frame is scored by :func:`clogkit.artificial.score_detections` within
    :data:`SCORE_REACH`, the particles flagged ``in_view`` in ``truth`` counting.
    """
    from clogkit.artificial.scoring import score_detections

    n_frames = int(t["n_frames"])
    picks = np.unique(np.linspace(0, n_frames - 1, score_frames).round().astype(int))
    scores = []
    for f in picks:
        sc = score_detections(
            found[found["frame"] == f], truth[truth["frame"] == f], reach=SCORE_REACH
        )
        if sc["n_truth"] > 0:
            scores.append(sc)
    if not scores:
        return {"recall": np.nan, "precision": np.nan, "centre_error": np.nan}
    total = sum(sc["n_truth"] for sc in scores)
    prec = [sc for sc in scores if np.isfinite(sc["precision"])]
    n_f = sum(sc["n_found"] for sc in prec)
    errors = [sc["centre_error"] for sc in scores if np.isfinite(sc["centre_error"])]
    return {
        "recall": float(sum(sc["recall"] * sc["n_truth"] for sc in scores) / total),
        "precision": (
            float(sum(sc["precision"] * sc["n_found"] for sc in prec) / n_f) if n_f else np.nan
        ),
        "centre_error": float(np.median(errors)) if errors else np.nan,
    }


def _plate_case(case, folder: Path, *, seed: int, **world):
    """Simulate and draw one second-world trial; ``(name, video path, truth, particles)``.

    ``world``: further :class:`~clogkit.artificial.hopper_world.WorldSpec` fields (e.g.
    ``frames_moving``)."""
    from clogkit.artificial.hopper_world import WallStyle, WorldSpec, render_trial, simulate_trial

    material, flow, thick, end, codec, tilt, wd, angle, g, sd = case
    run = simulate_trial(wd, n=70, g=g, angle_deg=angle, seed=sd + seed)
    spec = WorldSpec(
        material=material,
        flow=flow,
        tilt_deg=tilt,
        codec=codec,
        quality=85 if codec == "MJPG" else 20,
        wall=WallStyle(
            thickness=thick,
            end=end,
            level=0.35 if material == "emulsion" else 0.6,
            glare=0.25 if sd % 3 == 0 else 0.0,
            shadow=0.2 if sd % 3 == 1 else 0.0,
        ),
        seed=sd + seed,
        **world,
    )
    name = f"{material}_{end}{thick:g}_{codec}_{flow}_w{wd:g}_s{sd + seed}"
    video = render_trial(run, spec, folder / (name + (".mp4" if codec == "H264" else ".avi")))
    return name, video.path, video.truth, video.particles


def compare_plate_trial(name, truth, particles, result, rows, *, score_frames=3) -> dict:
    """One validation row of the second world (same columns as :func:`compare_trial`)."""
    t = truth["trial"]
    row = {
        "trial": name,
        "material": t["material"],
        "outcome_true": t["outcome"],
        "arch_true": int(t["arch_size"]) if t["clogged"] else 0,
        "n_true": int(t["n_initial"]),
        "d_true": float(t["d"]),
        "w_over_d_true": float(t["w_over_d"]),
        "angle_true": float(t["hopper_angle_deg"]),
    }
    empty = {
        "n_trials": 0,
        "outcome_meas": "error",
        "arch_meas": np.nan,
        "n_meas": np.nan,
        "d_meas": np.nan,
        "w_over_d_meas": np.nan,
        "angle_meas": np.nan,
        "recall": np.nan,
        "precision": np.nan,
        "centre_error": np.nan,
    }
    if result is None or not rows:
        return {**row, **empty}
    row.update(_measured(rows))
    row.update(_frame_scores(result.detections, particles, t, score_frames))
    return row


def summarise(table: pd.DataFrame) -> tuple[dict, list[str]]:
    """Per-target aggregate, limit and verdict over the trials of ``table``."""

    def ok(x):
        return bool(np.isfinite(x))

    out = {}
    outcome_ok = (table["outcome_meas"] == table["outcome_true"]).to_numpy()
    out["outcome"] = float(outcome_ok.mean()) if len(table) else np.nan
    clogged = table["outcome_true"] == "clogged"
    arch_ok = (table.loc[clogged, "arch_meas"] == table.loc[clogged, "arch_true"]).to_numpy()
    out["arch"] = float(arch_ok.mean()) if clogged.any() else 1.0
    out["n"] = float(np.max(np.abs(table["n_meas"] / table["n_true"] - 1)))
    out["d"] = float(np.max(np.abs(table["d_meas"] / table["d_true"] - 1)))
    out["w_over_d"] = float(np.max(np.abs(table["w_over_d_meas"] - table["w_over_d_true"])))
    out["angle"] = float(np.max(np.abs(table["angle_meas"] - table["angle_true"])))
    out["recall"] = float(table["recall"].min())
    out["precision"] = float(table["precision"].min())
    out["centre_error"] = float(table["centre_error"].max())
    # any trial that could not be measured fails every target
    measured = [
        "n_meas",
        "d_meas",
        "w_over_d_meas",
        "angle_meas",
        "recall",
        "precision",
        "centre_error",
    ]
    if table[measured].isna().any().any():
        for k in ("n", "d", "w_over_d", "angle", "recall", "precision", "centre_error"):
            out[k] = np.nan
    summary, failed = {}, []
    for name, (what, limit) in TARGETS.items():
        value = out[name]
        if name in ("outcome", "arch", "recall", "precision"):
            passed = ok(value) and value >= limit
        else:
            passed = ok(value) and value <= limit
        summary[name] = {"value": value, "limit": limit, "passed": passed, "what": what}
        if not passed:
            failed.append(name)
    return summary, failed


@renamed_keywords(styles="materials")
def validate(
    *,
    runs: int | None = None,
    materials=MATERIALS,
    quick: bool = False,
    out_dir=None,
    seed: int = 0,
    progress=None,
    world: str = "render",
) -> ValidationReport:
    """Simulate, render, analyse and compare; see the module doc.

    Parameters
    ----------
    runs : int, optional
        Number of trials (default: 4 with ``quick``, 12 otherwise); cases repeat with new
        seeds when more are asked for than listed.
    materials : tuple of str
        Materials to render (``"emulsion"``, ``"hydrogel"``).
    quick : bool
        The 4-trial, short-video validation (under a minute).
    out_dir : path, optional
        Keep the videos, truths and ``validation.csv`` there (default: a temporary folder).
    seed : int
        Added to every case's simulation and noise seed.
    progress : callable, optional
        Called as ``progress(done, total, name)`` after each trial.
    world : {"render", "plates"}
        ``"render"``: :mod:`clogkit.sim.render`'s videos (``materials``, ``runs`` apply);
        ``"plates"``: the second world, :mod:`clogkit.artificial.hopper_world` (wall
        plates of several thicknesses and end shapes, FFV1/MJPG/H.264, tilt; the
        :data:`PLATE_QUICK` cases, plus :data:`PLATE_EXTRA` unless ``quick``).

    Returns
    -------
    ValidationReport
    """
    from clogkit.errors import ClogkitError
    from clogkit.io.video import open_video
    from clogkit.vision.analyze import AnalyzeOptions, analyze_video

    if world not in WORLDS:
        raise ParameterError(f"world must be one of {', '.join(WORLDS)}, got {world!r}")
    if world == "plates":
        return _validate_plates(quick=quick, out_dir=out_dir, seed=seed, progress=progress)
    todo = [
        replace(c, seed=c.seed + seed)
        for c in cases(runs=runs, materials=tuple(materials), quick=quick)
    ]
    frames = 30 if quick else 40
    tmp = None
    if out_dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="clogkit-validate-")
        folder = Path(tmp.name)
    else:
        folder = Path(out_dir)
        folder.mkdir(parents=True, exist_ok=True)
    rows = []
    try:
        for k, case in enumerate(todo):
            name, video, truth = _simulate_and_render(case, folder, frames=frames)
            options = AnalyzeOptions()
            result, trial_rows_ = None, []
            note = ""
            try:
                with open_video(video) as fr:
                    _, result, trial_rows_ = analyze_video(
                        fr, video, options=options, trial_prefix=name
                    )
            except ClogkitError as exc:
                note = " ".join(str(exc).split())
            row = compare_trial(truth, result, trial_rows_)
            row["g_over_f0"] = case.g
            row["note"] = note
            rows.append(row)
            if progress is not None:
                progress(k + 1, len(todo), name)
        table = pd.DataFrame(rows)
        summary, failed = summarise(table)
        if out_dir is not None:
            from clogkit.tables import write_table

            write_table(
                table,
                folder / "validation.csv",
                parameters={
                    "cases": [list(astuple(c)) for c in todo],
                    "quick": quick,
                    "seed": seed,
                    "summary": summary,
                },
            )
    finally:
        if tmp is not None:
            tmp.cleanup()
    return ValidationReport(table=table, summary=summary, passed=not failed, failed=failed)


def _validate_plates(*, quick, out_dir, seed, progress) -> ValidationReport:
    from clogkit.errors import ClogkitError
    from clogkit.io.video import open_video
    from clogkit.vision.analyze import AnalyzeOptions, analyze_video

    todo = list(PLATE_QUICK) + ([] if quick else list(PLATE_EXTRA))
    tmp = None
    if out_dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="clogkit-validate-plates-")
        folder = Path(tmp.name)
    else:
        folder = Path(out_dir) / "plates"
        folder.mkdir(parents=True, exist_ok=True)
    rows = []
    try:
        for k, case in enumerate(todo):
            name, video, truth, particles = _plate_case(case, folder, seed=seed)
            result, trial_rows_, note = None, [], ""
            try:
                with open_video(video) as fr:
                    _, result, trial_rows_ = analyze_video(
                        fr, video, options=AnalyzeOptions(), trial_prefix=name
                    )
            except ClogkitError as exc:
                note = " ".join(str(exc).split())
            row = compare_plate_trial(name, truth, particles, result, trial_rows_)
            row["g_over_f0"] = case[8]
            row["note"] = note
            rows.append(row)
            if progress is not None:
                progress(k + 1, len(todo), name)
        table = pd.DataFrame(rows).assign(world="plates")
        summary, failed = summarise(table)
        if out_dir is not None:
            from clogkit.tables import write_table

            write_table(
                table,
                folder / "validation.csv",
                parameters={"cases": [list(c) for c in todo], "seed": seed, "summary": summary},
            )
    finally:
        if tmp is not None:
            tmp.cleanup()
    return ValidationReport(table=table, summary=summary, passed=not failed, failed=failed)


def format_table(report: ValidationReport) -> str:
    """The per-trial table and the PASS/FAIL lines, as printed by ``clogkit validate``."""
    t = report.table
    lines = []
    head = (
        f"{'trial':<40} {'outcome true/meas':<22} {'arch':>5} {'N true/meas':>12} "
        f"{'d err':>7} {'w/d true/meas':>14} {'angle':>7} {'recall':>7} {'prec':>6} "
        f"{'c.err':>6}"
    )
    lines.append(head)
    lines.append("-" * len(head))

    def f(x, spec):
        return (
            "nan"
            if x is None or (isinstance(x, float) and not math.isfinite(x))
            else format(x, spec)
        )

    for _, r in t.iterrows():
        arch = f"{r['arch_true']}/{f(r['arch_meas'], '.0f')}"
        n = f"{r['n_true']}/{f(r['n_meas'], '.0f')}"
        d_err = r["d_meas"] / r["d_true"] - 1 if np.isfinite(r["d_meas"]) else np.nan
        wd = f"{r['w_over_d_true']:.3f}/{f(r['w_over_d_meas'], '.3f')}"
        lines.append(
            f"{r['trial']:<40} {r['outcome_true'] + '/' + str(r['outcome_meas']):<22} "
            f"{arch:>5} {n:>12} {f(d_err, '+.3f'):>7} {wd:>14} "
            f"{f(r['angle_meas'], '.2f'):>7} {f(r['recall'], '.3f'):>7} "
            f"{f(r['precision'], '.3f'):>6} {f(r['centre_error'], '.3f'):>6}"
        )
        if r.get("note"):
            lines.append(f"    note: {r['note']}")
    lines.append("")
    for name, s in report.summary.items():
        verdict = "ok  " if s["passed"] else "FAIL"
        lines.append(f"{verdict} {name:<13} {f(s['value'], '.4g'):>8}  ({s['what']})")
    lines.append("PASS" if report.passed else f"FAIL: {', '.join(report.failed)}")
    return "\n".join(lines)


__all__ = [
    "PLATE_EXTRA",
    "PLATE_QUICK",
    "QUICK_CASES",
    "SCORE_REACH",
    "TARGETS",
    "WORLDS",
    "RenderCase",
    "ValidationReport",
    "cases",
    "compare_plate_trial",
    "compare_trial",
    "format_table",
    "summarise",
    "validate",
]
