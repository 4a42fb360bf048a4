"""The main job on the bundled sample data, start to finish (``clogkit demo``).

1. Analyse the sample videos (``sample_data/videos``) → trials table, and its review
   page (``videos/report.html``, :mod:`clogkit.report`).
2. P_clog with sigmoid fits: the sample trials, and the paper's emulsion Table I.
3. Hertz fits of the sample compression files → E (mean ± sd); Poisson ratio from the
   cube strain tables; friction from the torque records. These sample files are
   SYNTHETIC, generated with the paper's values: the printout says so wherever their
   results stand beside the paper's.
4. Softness δ/d of the hydrogel from the fitted E and ν, at the paper's tilts.
5. The collapse plot: hydrogel centres (paper Fig. 3b fits) at the δ/d computed here,
   against the bubble model's centres fitted from clogkit's own sweeps
   (``results/paper_fig3c``) and, beside them, the paper's quoted Fig. 3(c) fits, at the
   paper's δ/d = 2g/F0.

Every table is written atomically with provenance; every figure is a PNG.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from clogkit.errors import ClogkitError, InputError
from clogkit.tables import read_table, write_table

#: The paper's quoted values the demo prints beside its own: centre of the emulsion
#: Table I sigmoid, and the hydrogel's E (Pa), Poisson ratio and friction coefficient.
PAPER_TABLE1_A = 1.37
PAPER_E_PA, PAPER_NU, PAPER_MU = 140e3, 0.27, 0.006

#: Paper's hydrogel: bead diameter and density, and the tilts of its Fig. 3(b).
BEAD_DIAMETER = 13.1e-3
BEAD_DENSITY = 1000.0
PAPER_TILTS = (90.0, 43.0, 20.0, 10.0)
FRICTION_RADIUS = 20e-3


def default_sample_dir() -> Path:
    """``sample_data/`` of the source tree clogkit is installed from (editable install):
    :func:`clogkit.data.sample_dir`, with the demo's own way out in the message."""
    from clogkit.data import sample_dir

    try:
        return sample_dir()
    except InputError as error:
        raise InputError(error.path, f"{error.problem}; or pass sample_dir=PATH") from None


@dataclass
class DemoResult:
    """What the demo wrote and found."""

    out_dir: Path
    files: dict[str, Path] = field(default_factory=dict)
    summary: list[str] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)


def _savefig(ax, path: Path) -> Path:
    from clogkit.io.atomic import save_figure

    return save_figure(ax.figure, path)


def _analyse_videos(
    sample: Path, out: Path, result: DemoResult, workers: int | None
) -> pd.DataFrame:
    from clogkit.vision.analyze import AnalyzeOptions, analyze_paths

    trials, failures = analyze_paths(
        [sample / "videos"],
        out / "videos",
        options=AnalyzeOptions(),
        metadata_path=sample / "metadata.csv",
        workers=workers,
        progress=True,
    )
    result.failures.extend(
        f"{source}: {' '.join(str(error).split())}" for source, error in failures
    )
    if trials is None:
        raise ClogkitError("no sample video could be analysed: " + "; ".join(result.failures))
    result.files["trials table"] = out / "videos" / "trials.csv"
    counts = trials["outcome"].value_counts().to_dict()
    result.summary.append(
        f"videos: {len(trials)} trials from {trials['source'].nunique()} files "
        + ", ".join(f"{n} {k}" for k, n in sorted(counts.items()))
    )
    return trials


def _pclog(sample: Path, trials: pd.DataFrame, out: Path, result: DemoResult) -> None:
    from clogkit.analysis.pclog import pclog_fits
    from clogkit.analysis.plots import plot_pclog

    table1 = read_table(sample / "paper_table1_emulsion_pclog.csv")
    finished = trials[trials["outcome"].isin(["clogged", "drained"])]
    videos = finished.assign(series="sample videos, " + finished["material"])
    found = pclog_fits(
        videos if len(videos) else None,
        table1.assign(series="emulsion, paper Table I"),
        by=["series"],
        method="ls",
        bins="auto",
    )
    pclog, fits = found.pclog, found.fits
    for _, condition, message in found.failures:
        result.summary.append(f"P_clog fit of {condition.get('series')}: not fitted ({message})")
    result.files["P_clog table"] = write_table(pclog, out / "pclog.csv", kind="pclog")
    if fits is not None:
        result.files["sigmoid fits"] = write_table(fits, out / "fits.csv", kind="fits")
        for _, fit in fits.iterrows():
            if str(fit["series"]).startswith("sample videos"):
                # rendered bubble-model trials: nothing of the paper's to compare with
                compare = "synthetic sample videos, not the paper's experiments"
            else:
                inside = fit["a_lo"] <= PAPER_TABLE1_A <= fit["a_hi"]
                compare = (
                    f"the paper's own counts; paper: a = {PAPER_TABLE1_A} (fit method not "
                    f"stated), {'inside' if inside else 'outside'} our interval"
                )
            result.summary.append(
                f"P_clog fit ({fit['series']}): a = {fit['a']:.3f} "
                f"[{fit['a_lo']:.3f}, {fit['a_hi']:.3f}], b = {fit['b']:.3f} "
                f"[{fit['b_lo']:.3f}, {fit['b_hi']:.3f}] (unweighted least squares; {compare})"
            )
    ax = plot_pclog(pclog, fits, by=["series"])
    ax.set_title("P_clog: sample videos and the paper's Table I")
    result.files["P_clog figure"] = _savefig(ax, out / "pclog.png")


def _rheometer(sample: Path, out: Path, result: DemoResult) -> tuple[float, float]:
    import matplotlib.pyplot as plt

    from clogkit.io.rheometer import read_rheometer, read_strain_table
    from clogkit.rheo.friction import fit_friction_table
    from clogkit.rheo.hertz import fit_hertz_table
    from clogkit.rheo.plots import plot_hertz_fit
    from clogkit.rheo.poisson import fit_poisson_table
    from clogkit.rheo.repeats import summarize

    folder = sample / "rheometer"
    poisson = [
        fit_poisson_table(read_strain_table(p), source=str(p))
        for p in sorted(folder.glob("poisson_cube*.csv"))
    ]
    nu = summarize(f.nu for f in poisson)
    hertz = [
        fit_hertz_table(
            read_rheometer(p, require=("normal_force",)),
            nu=nu.mean,
            diameter=BEAD_DIAMETER,
            source=str(p),
        )
        for p in sorted(folder.glob("hertz_bead*"))
    ]
    E = summarize(f.E for f in hertz)
    friction = [
        fit_friction_table(
            read_rheometer(p, require=("torque", "normal_force")),
            radius=FRICTION_RADIUS,
            source=str(p),
        )
        for p in sorted(folder.glob("friction_pair*"))
    ]
    mu = summarize(f.mu for f in friction)
    table = pd.DataFrame(
        [
            {"file": Path(f.source).name, "quantity": "E_Pa", "value": f.E, "error": f.E_err}
            for f in hertz
        ]
        + [
            {"file": Path(f.source).name, "quantity": "nu", "value": f.nu, "error": f.nu_err}
            for f in poisson
        ]
        + [
            {"file": Path(f.source).name, "quantity": "mu", "value": f.mu, "error": f.mu_sd}
            for f in friction
        ]
    )
    result.files["rheometer fits"] = write_table(
        table,
        out / "rheometer.csv",
        parameters={
            "nu_used_for_hertz": nu.mean,
            "diameter_m": BEAD_DIAMETER,
            "friction_radius_m": FRICTION_RADIUS,
        },
    )
    _, axes = plt.subplots(
        2, 1, figsize=(5.5, 5.0), sharex=True, gridspec_kw={"height_ratios": [3, 1]}
    )
    plot_hertz_fit(hertz[len(hertz) // 2], axes[0], residual_ax=axes[1])
    axes[0].set_title(
        f"Hertz fit, {Path(hertz[len(hertz) // 2].source).name}: "
        f"E = {hertz[len(hertz) // 2].E / 1e3:.1f} kPa"
    )
    result.files["rheometer figure"] = _savefig(axes[0], out / "rheometer.png")
    inside = [
        abs(ours.mean - paper) <= ours.sd
        for ours, paper in ((E, PAPER_E_PA), (nu, PAPER_NU), (mu, PAPER_MU))
    ]
    result.summary.append(
        f"rheometer, SYNTHETIC sample files generated with the paper's values (agreement "
        f"is by construction, not a measurement): E = {E.mean / 1e3:.0f} ± {E.sd / 1e3:.0f} "
        f"kPa (n = {E.n}), nu = {nu.mean:.3f} ± {nu.sd:.3f} (n = {nu.n}), mu = "
        f"{mu.mean:.4f} ± {mu.sd:.4f} (n = {mu.n}); paper: 140 ± 30 kPa, 0.27 ± 0.03, "
        f"0.006 ± 0.004 ({sum(inside)} of 3 paper values within our mean ± sd)"
    )
    return E.mean, nu.mean


def _own_sweeps(folder: Path) -> pd.DataFrame | None:
    """Collapse points fitted (binomial likelihood, profile CI) from clogkit's committed
    sweeps (``results/paper_fig3c``)."""
    from clogkit.analysis.collapse import collapse_points
    from clogkit.analysis.pclog import fit_pclog, pclog_table

    frames = []
    for trials_path in sorted(folder.glob("g*/trials.csv")):
        trials = read_table(trials_path)
        points = pclog_table(trials, by=["g_over_f0"], bins="exact")
        # binomial likelihood: the adaptive sweeps put 1-8 runs at each w/d, where a least
        # squares fit to per-point fractions has no meaning (its bootstrap separates)
        fits, _ = fit_pclog(points, by=["g_over_f0"], method="mle")
        if not fits.empty:
            source = f"results/paper_fig3c/{trials_path.parent.name}"
            frames.append(
                collapse_points(fits, kind="simulation", origin="clogkit", source=source)
            )
    return pd.concat(frames, ignore_index=True) if frames else None


def _softness_and_collapse(sample: Path, out: Path, result: DemoResult, E: float, nu: float):
    from clogkit.analysis.collapse import collapse_points, excludes_estimate
    from clogkit.analysis.plots import plot_collapse
    from clogkit.analysis.softness import hertz_delta_over_d

    tilts = np.array(PAPER_TILTS)
    delta = hertz_delta_over_d(E, nu, BEAD_DIAMETER, BEAD_DENSITY, tilt_deg=tilts)
    softness = pd.DataFrame(
        {
            "tilt_deg": tilts,
            "delta_over_d": delta,
            "E_Pa": E,
            "nu": nu,
            "d_m": BEAD_DIAMETER,
            "rho_kg_m3": BEAD_DENSITY,
        }
    )
    result.files["softness table"] = write_table(softness, out / "softness.csv")
    result.summary.append(
        "softness (Hertz, fitted E and nu): delta/d = "
        + ", ".join(f"{d:.4f} at {t:g} deg" for t, d in zip(tilts, delta))
        + " (from the synthetic sample files' E and nu; paper: 0.006 at 90 deg, 0.002 at"
        " 10 deg)"
    )
    hydrogel = read_table(sample / "paper_hydrogel_fits.csv")
    hydrogel = hydrogel.drop(columns=["delta_over_d"]).merge(
        softness[["tilt_deg", "delta_over_d"]], on="tilt_deg", how="left"
    )
    paper_sims = collapse_points(
        read_table(sample / "paper_simulation_fits.csv"),
        kind="simulation",
        origin="quoted",
        source="paper Fig. 3(c) caption",
    )
    simulations = _own_sweeps(sample.parent / "results" / "paper_fig3c")
    ax = plot_collapse(
        hydrogel,
        simulations,
        quoted=paper_sims,
        experiment_label="hydrogel (paper fits; δ/d from E, ν of synthetic sample files)",
        simulation_label="bubble model: clogkit's own sweeps (N = 800, mle fit, 95% CI)",
        quoted_label="paper (quoted fits)",
        note="simulations at the paper's convention δ/d = 2g/F0",
    )
    result.files["collapse figure"] = _savefig(ax, out / "collapse.png")
    frames = [hydrogel.assign(kind="experiment", origin="quoted"), paper_sims]
    if simulations is not None:
        frames.append(simulations)
        quoted = dict(zip(paper_sims["g_over_f0"].round(12), paper_sims["a"]))
        parts = []
        for g, a, lo, hi in simulations[["g_over_f0", "a", "a_lo", "a_hi"]].to_numpy():
            text = f"a = {a:.3f} [{lo:.3f}, {hi:.3f}] at g/F0 = {g:g}"
            paper_a = quoted.get(round(float(g), 12))
            if excludes_estimate(a, lo, hi):
                text += " (interval excludes its own centre: the fit is degenerate)"
            elif paper_a is not None:
                where = "inside" if lo <= paper_a <= hi else "outside"
                text += f" (paper {paper_a:g}: {where} our interval)"
            parts.append(text)
        result.summary.append(
            "collapse: clogkit's own centres (bubble-model sweeps, N = 800) " + ", ".join(parts)
        )
    points = pd.concat(frames, ignore_index=True)
    result.files["collapse points"] = write_table(points, out / "collapse.csv")


def run_demo(
    out_dir: str | os.PathLike = "clogkit_demo",
    *,
    sample_dir: str | os.PathLike | None = None,
    workers: int | None = 1,
    echo: Callable[[str], None] | None = None,
) -> DemoResult:
    """Run the whole pipeline on the sample data; return what was written.

    Parameters
    ----------
    out_dir : path
        Output folder (created).
    sample_dir : path, optional
        The sample data (default: ``sample_data/`` of the source tree).
    workers : int, optional
        Worker processes for the video analysis (1: in this process; None: one per
        core, at most one per video). The tables do not depend on it.
    echo : callable, optional
        Called with a line of progress text at each stage.
    """
    import matplotlib

    matplotlib.use("Agg")
    say = echo or (lambda line: None)
    sample = Path(sample_dir) if sample_dir is not None else default_sample_dir()
    if not (sample / "videos").is_dir():
        raise InputError(sample, "not a clogkit sample-data folder (no videos/ inside)")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    result = DemoResult(out_dir=out)
    start = time.monotonic()
    say("1/4 analysing the sample videos ...")
    trials = _analyse_videos(sample, out, result, workers)
    from clogkit.report import write_report

    result.files["review page"] = write_report(out / "videos").path
    say("2/4 clogging probabilities and sigmoid fits ...")
    _pclog(sample, trials, out, result)
    say("3/4 rheometer fits ...")
    E, nu = _rheometer(sample, out, result)
    say("4/4 softness and the collapse plot ...")
    _softness_and_collapse(sample, out, result, E, nu)
    result.summary.append(f"done in {time.monotonic() - start:.0f} s")
    return result
