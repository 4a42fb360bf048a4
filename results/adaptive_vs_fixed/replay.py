"""Replay the adaptive design against the committed fixed sweeps (no new simulation).

A run's row depends only on its seed and parameters, and an adaptive sweep's run k at
w/d is the fixed sweep's run k there (same ``run_seed``), so the design can be replayed
on the recorded rows (``clogkit.sim.adaptive.ReplayRunner``) as long as it never asks for
a run the fixed sweep did not make. Writes ``replay.csv`` here.

    python results/adaptive_vs_fixed/replay.py
"""

from pathlib import Path

import numpy as np
import pandas as pd

from clogkit import tables
from clogkit.analysis.sigmoid import fit_sigmoid_mle
from clogkit.sim.adaptive import AdaptiveSpec, ReplayRunner, counts_at, run_adaptive

HERE = Path(__file__).resolve().parent
FIG3C = HERE.parent / "paper_fig3c"
CASES = {  # folder: (g, paper's centre as the prior, targets)
    "g0.1": (0.1, 0.87, (0.02, 0.01, 0.005)),
    "g0.01": (0.01, 1.83, (0.1, 0.06, 0.04)),
}


def main():
    rows = []
    for folder, (g, prior, targets) in CASES.items():
        fixed = tables.read_table(FIG3C / folder / "trials.csv", "trials")
        grid = tuple(sorted(fixed["w_over_d"].unique()))
        n, k = counts_at(fixed, grid)
        full = fit_sigmoid_mle(np.array(grid), n, k)
        for batch in (2, 4):
            spec = AdaptiveSpec(g=g, grid=grid, start=prior, batch=batch, n=800, seed=0)
            for target in targets:
                out = HERE / "scratch" / f"{folder}-b{batch}-h{target:g}"
                report = run_adaptive(
                    spec,
                    out,
                    target_ci=target,
                    max_runs=len(fixed),
                    runner=ReplayRunner(fixed),
                    workers=1,
                )
                inside = full.a_lo <= report.a <= full.a_hi
                rows.append(
                    {
                        "sweep": folder,
                        "g_over_f0": g,
                        "prior_centre": prior,
                        "batch": batch,
                        "target_half_width": target,
                        "adaptive_runs": report.runs,
                        "fixed_runs": len(fixed),
                        "run_fraction": report.runs / len(fixed),
                        "adaptive_a": report.a,
                        "adaptive_a_lo": report.a_lo,
                        "adaptive_a_hi": report.a_hi,
                        "adaptive_half_width": report.half_width,
                        "fixed_a": full.a,
                        "fixed_a_lo": full.a_lo,
                        "fixed_a_hi": full.a_hi,
                        "fixed_half_width": max(full.a - full.a_lo, full.a_hi - full.a),
                        "adaptive_a_in_fixed_ci": inside,
                        "stopped": report.stopped
                        + ("; " + report.failed[0] if report.failed else ""),
                    }
                )
                print(rows[-1])
    table = pd.DataFrame(rows)
    tables.write_table(table, HERE / "replay.csv", parameters={"cases": CASES})


if __name__ == "__main__":
    main()
