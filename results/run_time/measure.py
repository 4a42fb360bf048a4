"""Where a bubble-model run's time goes: relaxation, discharge, the wait for the exact stop.

Reruns a few of the committed sweep runs (same seeds: ``run_seed``) and splits each into
its three phases, in RK4 steps and in droplet-steps (the kernel's cost per step grows
with the droplets still in the hopper, so droplet-steps are the cost measure that does
not depend on how loaded the machine is):

* relaxation: gravity reversed until max speed < 1e-2 ρg/c (all N droplets);
* discharge: gravity on, until the last droplet that will leave has left;
* wait: from that moment to the stop (clogged: max speed < 1e-10 ρg/c; drained: 0).

Writes ``phases.csv`` here. ``python results/run_time/measure.py``
"""

import time
from pathlib import Path

import numpy as np
import pandas as pd

from clogkit import tables
from clogkit.sim.model import SimParams
from clogkit.sim.run import run_simulation
from clogkit.sim.sweep import run_seed

HERE = Path(__file__).resolve().parent
CASES = [(0.1, 0.825, run) for run in range(4)] + [(0.01, 1.825, run) for run in range(2)]


def phases(result):
    """Steps and droplet-steps of each phase of one run."""
    row, info, speeds = result.trial_row, result.info, result.speeds
    dt = result.params.time_step
    n = result.params.n
    t = speeds["t"].to_numpy(float)
    left = speeds["n_left"].to_numpy(float)
    final_left = int(row["n_remaining"])
    last_exit = t[np.argmax(left == final_left)] if (left == final_left).any() else t[-1]
    # droplet-steps of the gravity phase: n_left held over each logging interval
    steps = np.diff(t) / dt
    drain_mask = t[1:] <= last_exit + 1e-9
    drain_cost = float((left[:-1] * steps)[drain_mask].sum())
    wait_cost = float((left[:-1] * steps)[~drain_mask].sum())
    relax_steps = int(info["relax_steps"])
    return {
        "relax_steps": relax_steps,
        "relax_droplet_steps": float(relax_steps * n),
        "discharge_steps": float(last_exit / dt),
        "discharge_droplet_steps": drain_cost,
        "wait_steps": float((row["t_end"] - last_exit) / dt),
        "wait_droplet_steps": wait_cost,
        "t_last_exit": float(last_exit),
    }


def main():
    rows = []
    for g, w, run in CASES:
        seed = run_seed(0, g, 1.0, w, run)
        params = SimParams(g=g, w_over_d=w, n=800, seed=seed, speed_every=100)
        start = time.perf_counter()
        result = run_simulation(params)
        wall = time.perf_counter() - start
        record = {
            "g_over_f0": g,
            "w_over_d": w,
            "run": run,
            "seed": seed,
            "outcome": result.trial_row["outcome"],
            "n_remaining": result.trial_row["n_remaining"],
            "t_end": result.trial_row["t_end"],
            "wall_s": wall,
            **phases(result),
        }
        total = sum(record[f"{p}_droplet_steps"] for p in ("relax", "discharge", "wait"))
        for p in ("relax", "discharge", "wait"):
            record[f"{p}_share"] = record[f"{p}_droplet_steps"] / total
        rows.append(record)
        print({k: (round(v, 3) if isinstance(v, float) else v) for k, v in record.items()})
    tables.write_table(pd.DataFrame(rows), HERE / "phases.csv", parameters={"cases": CASES})


if __name__ == "__main__":
    main()
