"""Wall-clock split of two clogged runs into relaxation, discharge and the wait for the stop.

The same run (same seed) is run three times: stopped after one gravity step (relaxation
only), stopped at the moment its last leaving droplet left (``max_time = t_last_exit``
from ``phases.csv``: relaxation + discharge), and in full. Differences of the wall times
give each phase's share, on one machine in one process (a loaded shared machine: the
shares, not the seconds, are the result). Appends to ``wall_split.csv``.

    python results/run_time/wall_split.py
"""

import time
from pathlib import Path

import pandas as pd

from clogkit import tables
from clogkit.sim.model import SimParams
from clogkit.sim.run import run_simulation

HERE = Path(__file__).resolve().parent


def timed(params):
    start = time.perf_counter()
    result = run_simulation(params)
    return time.perf_counter() - start, result


def main():
    phases = tables.read_table(HERE / "phases.csv")
    clogged = phases[phases["outcome"] == "clogged"].groupby("g_over_f0").head(1)
    rows = []
    for _, case in clogged.iterrows():
        base = dict(g=case["g_over_f0"], w_over_d=case["w_over_d"], n=800, seed=int(case["seed"]))
        dt = SimParams(**base).time_step
        relax_s, _ = timed(SimParams(**base, max_time=dt))
        to_exit_s, _ = timed(SimParams(**base, max_time=float(case["t_last_exit"])))
        full_s, r3 = timed(SimParams(**base))
        assert r3.trial_row["t_end"] == case["t_end"]  # the same run as in phases.csv
        rows.append(
            {
                "g_over_f0": case["g_over_f0"],
                "w_over_d": case["w_over_d"],
                "seed": int(case["seed"]),
                "n_remaining": int(r3.trial_row["n_remaining"]),
                "relax_s": relax_s,
                "discharge_s": to_exit_s - relax_s,
                "wait_s": full_s - to_exit_s,
                "full_s": full_s,
                "relax_share": relax_s / full_s,
                "discharge_share": (to_exit_s - relax_s) / full_s,
                "wait_share": (full_s - to_exit_s) / full_s,
            }
        )
        print(rows[-1])
    tables.write_table(pd.DataFrame(rows), HERE / "wall_split.csv", parameters={})


if __name__ == "__main__":
    main()
