"""Regenerate clogkit's bundled sample data from fixed seeds.

    python sample_data/make_sample_data.py [--out sample_data]

Everything here is synthetic, made by clogkit itself, so that the demo, the notebooks and
the tests have data with a known truth:

* ``videos/``: short hopper trials simulated with the bubble model and rendered in the
  two experimental looks (grey-scale emulsion, flow up; colour hydrogel, flow down),
  clogged and drained, plus one video holding three consecutive trials of one chamber
  (the lab refills the hopper between trials). Each video has a ``.truth.json`` with
  the true trial row(s); the per-frame truth is left out to keep the files small.
* ``metadata.csv``: per-video condition columns (material, tilt, chamber) for
  ``clogkit analyze --metadata``.
* ``sim_run/``: one clogged bubble-model run (300 droplets, g/F0 = 0.01, w/d = 1.6) as
  ``clogkit simulate --out`` writes it, for ``clogkit plot speeds|forces``.
* ``rheometer/``: sphere compressions (Hertz), cube strain tables (Poisson) and torque
  records (friction) for the paper's hydrogel (E = 140 kPa, ν = 0.27, μ = 0.006), written
  in the instrument layouts clogkit reads (TRIOS LIMS, TRIOS text, Anton Paar, generic
  CSV), with realistic noise.

The paper tables (``paper_*.csv``) are data entered by hand from the paper and are not
touched by this script.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import pandas as pd

from clogkit.io.atomic import atomic_write_json, atomic_write_text
from clogkit.sim.model import SimParams
from clogkit.sim.render import (
    RenderOptions,
    frame_times,
    render_frames,
    render_run,
    truth_path,
    view_for,
)
from clogkit.sim.run import run_simulation

#: (file stem, material, g/F0, w/d, droplets, seed) of the single-trial videos.
TRIALS = [
    ("emulsion_clogged", "emulsion", 0.1, 0.6, 150, 3),
    ("emulsion_drained", "emulsion", 0.1, 2.0, 150, 4),
    ("hydrogel_clogged", "hydrogel", 0.01, 1.3, 120, 1),
    ("hydrogel_drained", "hydrogel", 0.01, 3.0, 120, 2),
]
#: The three consecutive trials of one hydrogel chamber (same w/d, new fill each time).
CHAMBER = ("hydrogel_chamber_three_trials", "hydrogel", 0.01, 1.6, 120, (11, 12, 13))
FRAMES_PER_TRIAL = 60
PX_PER_D = 16.0
REFILL_FRAMES = 3  # empty-hopper frames between consecutive trials
#: The bubble-model run kept whole (final state, contacts, speeds) in sim_run/.
SIM_RUN = {"g": 0.01, "w_over_d": 1.6, "n": 300, "seed": 0}
#: Young's moduli (Pa) and diameter (m) of the five sample beads.
BEAD_MODULI = (110e3, 125e3, 140e3, 155e3, 170e3)
BEAD_DIAMETER = 13.1e-3
#: Poisson ratios of the four sample cubes (mean 0.27, sd 0.026) and friction
#: coefficients of the three sliding pairs (mean 0.006, sd 0.004), as in the paper.
CUBE_POISSON = (0.24, 0.26, 0.28, 0.30)
PAIR_FRICTION = (0.002, 0.006, 0.010)


def simulate(g, w_over_d, n, seed):
    params = SimParams(g=g, w_over_d=w_over_d, n=n, seed=seed, trajectory_every=20)
    return run_simulation(params)


def options(material, seed):
    return RenderOptions(
        material=material,
        px_per_d=PX_PER_D,
        fps=10.0,
        seed=seed,
        tail_frames=15,
        max_frames=FRAMES_PER_TRIAL,
    )


def drop_frame_truth(video: Path) -> dict:
    """Keep the trial truth of a rendered video, drop the bulky per-frame truth."""
    path = truth_path(video)
    truth = json.loads(path.read_text())
    truth.pop("frames", None)
    atomic_write_json(path, truth)
    return truth


def single_trials(out: Path) -> list[dict]:
    rows = []
    for stem, material, g, w_over_d, n, seed in TRIALS:
        run = simulate(g, w_over_d, n, seed)
        video = out / "videos" / f"{stem}.mp4"
        render_run(run, video, options(material, seed))
        truth = drop_frame_truth(video)
        rows.append({"file": video.name, **truth["trial"]})
        print(f"{video}: {truth['trial']['outcome']}, arch {truth['trial']['arch_size']}")
    return rows


def chamber_video(out: Path) -> list[dict]:
    """Three trials in one video: each fill drains or clogs, then the hopper is refilled."""
    from clogkit.io.video import write_video

    stem, material, g, w_over_d, n, seeds = CHAMBER
    runs = [simulate(g, w_over_d, n, seed) for seed in seeds]
    opts = options(material, seeds[0])
    frames, trials = [], []
    # One fixed camera for the three fills, as in the lab.
    view = view_for(runs[0].trajectory, runs[0].hopper, opts)
    for k, run in enumerate(runs):
        traj = run.trajectory
        times = frame_times(
            traj, run.hopper, tail_frames=opts.tail_frames, max_frames=opts.max_frames
        )
        start = len(frames)
        frames.extend(
            image for image, _ in render_frames(traj, run.hopper, opts, view=view, times=times)
        )
        row = run.trial_row
        trials.append(
            {
                "trial_index": k,
                "first_frame": start,
                "last_frame": len(frames) - 1,
                "outcome": row["outcome"],
                "clogged": row["clogged"],
                "arch_size": row["arch_size"],
                "n_initial": row["n_initial"],
                "n_remaining": row["n_remaining"],
                "w_over_d": row["w_over_d"],
                "seed": row["seed"],
            }
        )
        if k < len(runs) - 1:
            # The lab empties the hopper and refills it: a few frames of an empty chamber.
            nothing = traj.iloc[:1].assign(y=-1e6)
            blank = next(render_frames(nothing, run.hopper, opts, view=view))[0]
            frames.extend([blank] * REFILL_FRAMES)
    video = out / "videos" / f"{stem}.mp4"
    write_video(video, frames, fps=opts.fps)
    atomic_write_json(
        truth_path(video),
        {"trials": trials, "material": material, "px_per_d": PX_PER_D, "n_frames": len(frames)},
    )
    print(f"{video}: {len(trials)} trials, {len(frames)} frames")
    return trials


def simulation_run(out: Path) -> None:
    """One clogged bubble-model run, written as `clogkit simulate --out` writes it, for
    `clogkit plot speeds|forces` (the paper's Fig. 5 and Fig. 1 d-e styles)."""
    params = SimParams(
        g=SIM_RUN["g"], w_over_d=SIM_RUN["w_over_d"], n=SIM_RUN["n"], seed=SIM_RUN["seed"]
    )
    run = run_simulation(params)
    run.write(out / "sim_run")
    row = run.trial_row
    print(
        f"{out / 'sim_run'}: {row['outcome']}, {row['n_remaining']} left, arch {row['arch_size']}"
    )


def rheometer(out: Path) -> None:
    from clogkit.rheo import synthetic

    folder = out / "rheometer"
    folder.mkdir(parents=True, exist_ok=True)
    layouts = ["trios-lims", "trios-text", "anton-paar", "generic", "trios-text"]
    suffixes = {
        "trios-lims": ".txt",
        "trios-text": ".txt",
        "anton-paar": ".csv",
        "generic": ".csv",
    }
    # Five beads of the paper's hydrogel (d = 13.1 mm): E spread as the paper's
    # 140 ± 30 kPa (these five: mean 140, sample sd 23.7 kPa), 5 mN force noise.
    for k, (layout, E) in enumerate(zip(layouts, BEAD_MODULI), start=1):
        curve = synthetic.hertz_curve(
            E=E,
            nu=0.27,
            diameter=BEAD_DIAMETER,
            max_travel=1.2e-3,
            n_points=600,
            contact_gap=BEAD_DIAMETER + 0.2e-3,
            baseline=0.004,
            noise=5e-3,
            seed=100 + k,
        )
        synthetic.write_export(curve, folder / f"hertz_bead{k}{suffixes[layout]}", layout=layout)
    for k, nu in enumerate(CUBE_POISSON, start=1):
        table = synthetic.strain_table(nu=nu, noise=0.002, seed=200 + k)
        path = folder / f"poisson_cube{k}.csv"
        atomic_write_text(path, table.to_csv(index=False))
    for k, mu in enumerate(PAIR_FRICTION, start=1):
        record = synthetic.friction_record(
            mu=mu,
            radius=0.02,
            normal_force=1.0,
            static_mu=0.03,
            torque_noise=2e-6,
            seed=300 + k,
        )
        synthetic.write_export(record, folder / f"friction_pair{k}.txt", layout="trios-text")
    print(f"{folder}: 5 compression, 4 Poisson, 3 friction files")


def metadata(out: Path, rows: list[dict]) -> None:
    tilt = {"emulsion": None, "hydrogel": 90.0}
    meta = pd.DataFrame(
        [
            {
                "file": r["file"],
                "material": r["material"],
                "tilt_deg": tilt[r["material"]],
                "chamber": r["file"].split("_")[0] + "-A",
            }
            for r in rows
        ]
        + [
            {
                "file": f"{CHAMBER[0]}.mp4",
                "material": "hydrogel",
                "tilt_deg": 90.0,
                "chamber": "hydrogel-B",
            }
        ]
    )
    atomic_write_text(out / "metadata.csv", meta.to_csv(index=False))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent)
    args = parser.parse_args(argv)
    out = args.out
    (out / "videos").mkdir(parents=True, exist_ok=True)
    rows = single_trials(out)
    chamber_video(out)
    metadata(out, rows)
    rheometer(out)
    simulation_run(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
