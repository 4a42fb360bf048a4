"""Does P_clog(N) = 1 - (1 - p)^N hold in the bubble model? N = 200 and 400 against 800.

Reads the g/F0 = 0.1 sweeps at N = 200 and 400 (this folder) and the committed N = 800
sweep (results/paper_fig3c/g0.1), predicts P_clog at 200 and 400 from the N = 800 trials
with the per-particle model (clogkit.analysis.survival), compares with what was measured,
fits the sigmoid at each N, and draws compare.png. Writes compare.csv and fits.csv.

    python results/n_dependence/compare.py
"""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from clogkit import tables
from clogkit.analysis.pclog import fit_pclog, pclog_table
from clogkit.analysis.survival import per_particle_table
from clogkit.sim.sweep import load_done

HERE = Path(__file__).resolve().parent
SOURCES = {
    200: HERE / "g0.1_n200",
    400: HERE / "g0.1_n400",
    800: HERE.parent / "paper_fig3c" / "g0.1",
}


def main():
    trials = {n: load_done(path) for n, path in SOURCES.items() if path.exists()}
    trials = {n: t for n, t in trials.items() if len(t)}
    small = [n for n in trials if n != 800]
    model = per_particle_table(trials[800], by=["g_over_f0"], at_n=small)
    rows, fit_rows = [], []
    fig, ax = plt.subplots(figsize=(5.5, 4.0), layout="constrained")
    for index, (n, table) in enumerate(sorted(trials.items())):
        points = pclog_table(table, by=["g_over_f0"], bins="exact")
        fits, _ = fit_pclog(points, by=["g_over_f0"], method="mle")
        for _, fit in fits.iterrows():
            fit_rows.append({"n": n, **fit.to_dict()})
        colour = f"C{index}"
        ax.errorbar(
            points["w_over_d"],
            points["p_clog"],
            yerr=[points["p_clog"] - points["p_lo"], points["p_hi"] - points["p_clog"]],
            fmt="o",
            color=colour,
            ms=4,
            capsize=2,
            label=f"measured, N = {n} ({int(points['n_trials'].median())} runs a point)",
        )
        if n == 800:
            continue
        ax.fill_between(
            model["w_over_d"],
            model[f"p_clog_n{n}_lo"],
            model[f"p_clog_n{n}_hi"],
            color=colour,
            alpha=0.2,
            label=f"predicted for N = {n} from N = 800 (1 − (1 − p)^N, 95% CI)",
        )
        for _, point in points.iterrows():
            match = model[np.isclose(model["w_over_d"], point["w_over_d"])]
            if match.empty:
                continue
            m = match.iloc[0]
            rows.append(
                {
                    "n": n,
                    "w_over_d": point["w_over_d"],
                    "n_trials": point["n_trials"],
                    "n_clogged": point["n_clogged"],
                    "p_measured": point["p_clog"],
                    "p_measured_lo": point["p_lo"],
                    "p_measured_hi": point["p_hi"],
                    "p_predicted": m[f"p_clog_n{n}"],
                    "p_predicted_lo": m[f"p_clog_n{n}_lo"],
                    "p_predicted_hi": m[f"p_clog_n{n}_hi"],
                    "p_800": m["n_clogged"] / m["n_trials"],
                    "intervals_overlap": bool(
                        point["p_lo"] <= m[f"p_clog_n{n}_hi"]
                        and m[f"p_clog_n{n}_lo"] <= point["p_hi"]
                    ),
                }
            )
    ax.set_xlabel("w/d")
    ax.set_ylabel(r"$P_{\rm clog}$")
    ax.set_title(
        "bubble model, g/F0 = 0.1: measured P_clog(N) vs the per-particle model", fontsize=8
    )
    ax.legend(fontsize=6, frameon=False)
    fig.savefig(HERE / "compare.png", dpi=120)
    compare = pd.DataFrame(rows)
    tables.write_table(compare, HERE / "compare.csv", parameters={"sources": SOURCES})
    tables.write_table(pd.DataFrame(fit_rows), HERE / "fits.csv", parameters={"sources": SOURCES})
    print(compare.round(3).to_string())
    print(pd.DataFrame(fit_rows)[["n", "a", "a_lo", "a_hi", "b", "n_trials"]].round(4).to_string())
    # Where in the discharge the clogs form, at each N.
    for n, table in sorted(trials.items()):
        clogged = table[table["outcome"] == "clogged"]
        print(
            n,
            "droplets left at the clog: median",
            clogged["n_remaining"].median(),
            "max",
            clogged["n_remaining"].max(),
            "of",
            len(clogged),
            "clogs",
        )


if __name__ == "__main__":
    main()
