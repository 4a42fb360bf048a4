"""P_clog tables: counting, grouping, binning, binomial intervals, fits per series."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.stats import binom, norm

from clogkit import tables
from clogkit.analysis.pclog import (
    binomial_interval,
    fit_pclog,
    pclog_from_counts,
    pclog_table,
    poisson_error,
    skipped_outcomes,
)
from clogkit.errors import ParameterError, TableError

SAMPLE = Path(__file__).resolve().parents[1] / "sample_data"


def make_trials(points, *, g_over_f0=None, seed=0, extra=None):
    """A valid trials table: ``points`` is a list of (w_over_d, n_clogged, n_drained)."""
    rows = []
    for w, n_clog, n_drain in points:
        for outcome in ["clogged"] * n_clog + ["drained"] * n_drain:
            rows.append(
                {
                    "trial": f"t{len(rows)}",
                    "source": "synthetic",
                    "kind": "simulation",
                    "material": "bubble-model",
                    "outcome": outcome,
                    "n_initial": 800,
                    "n_remaining": 400 if outcome == "clogged" else 0,
                    "clogged": outcome == "clogged",
                    "arch_size": 3 if outcome == "clogged" else 0,
                    "t_end": 100.0,
                    "d": 2.0,
                    "d_std": 0.2,
                    "w": 2.0 * w,
                    "w_over_d": w,
                    "hopper_angle_deg": 34.0,
                    "length_unit": "R",
                    **({"g_over_f0": g_over_f0, "f0": 1.0} if g_over_f0 is not None else {}),
                    **(extra or {}),
                }
            )
    df = pd.DataFrame(rows)
    return df.sample(frac=1.0, random_state=seed).reset_index(drop=True)


# -- intervals --------------------------------------------------------------------------


def test_wilson_textbook_value_and_score_equation():
    lo, hi = binomial_interval(0, 10)
    assert (float(lo), round(float(hi), 4)) == (0.0, 0.2775)
    k = np.array([1, 5, 13, 37, 49])
    n = np.array([10, 20, 50, 50, 50])
    lo, hi = binomial_interval(k, n, level=0.9)
    z = norm.ppf(0.95)
    for p in (lo, hi):  # endpoints solve |k - n p| = z sqrt(n p (1 - p))
        assert np.allclose((k - n * p) ** 2, z * z * n * p * (1 - p), rtol=1e-9)


def test_clopper_pearson_endpoints_and_coverage():
    k = np.array([1, 5, 13, 37, 49])
    n = np.array([10, 20, 50, 50, 50])
    lo, hi = binomial_interval(k, n, method="clopper-pearson")
    assert np.allclose(binom.sf(k - 1, n, lo), 0.025)  # P(X >= k | p_lo)
    assert np.allclose(binom.cdf(k, n, hi), 0.025)  # P(X <= k | p_hi)
    # Exact coverage is at least nominal for every p.
    trials = 20
    all_k = np.arange(trials + 1)
    lo, hi = binomial_interval(all_k, np.full(trials + 1, trials), method="clopper-pearson")
    for p in np.linspace(0.01, 0.99, 99):
        inside = (lo <= p) & (p <= hi)
        assert binom.pmf(all_k[inside], trials, p).sum() >= 0.95 - 1e-12
    assert binomial_interval(0, 5, method="clopper-pearson")[0] == 0.0
    assert binomial_interval(5, 5, method="clopper-pearson")[1] == 1.0


def test_interval_errors():
    with pytest.raises(ParameterError, match="CI method"):
        binomial_interval(1, 2, method="wald")
    with pytest.raises(ParameterError):
        binomial_interval(3, 2)


def test_poisson_error_is_sqrt_n_over_N():
    assert poisson_error([25, 0, 50], [50, 50, 50]) == pytest.approx([0.1, 0.0, np.sqrt(50) / 50])


# -- tables -----------------------------------------------------------------------------


def test_counts_skip_unfinished_and_report_them():
    trials = make_trials([(1.0, 8, 2), (1.5, 3, 7)], g_over_f0=0.01)
    extra = trials.iloc[:3].copy()
    extra["outcome"] = ["unfinished", "unfinished", "ambiguous"]
    extra["clogged"] = pd.NA
    trials = tables.coerce(pd.concat([trials, extra], ignore_index=True), "trials")
    table = pclog_table(trials)
    assert table["w_over_d"].tolist() == [1.0, 1.5]
    assert table["n_trials"].tolist() == [10, 10]
    assert table["n_clogged"].tolist() == [8, 3]
    assert table["p_clog"].tolist() == pytest.approx([0.8, 0.3])
    assert table["g_over_f0"].tolist() == [0.01, 0.01]  # carried condition
    assert set(table["ci_method"]) == {"wilson"}
    assert skipped_outcomes(trials) == {"ambiguous": 1, "unfinished": 2}
    tables.validate(table, "pclog")


def test_group_by_condition_and_refuse_mixed_conditions():
    trials = pd.concat(
        [
            make_trials([(1.0, 9, 1), (2.0, 1, 9)], g_over_f0=0.01),
            make_trials([(1.0, 5, 5), (3.0, 0, 10)], g_over_f0=0.001),
        ],
        ignore_index=True,
    )
    with pytest.raises(ParameterError, match=r"g_over_f0 varies.*\(by=g_over_f0\)"):
        pclog_table(trials)
    table = pclog_table(trials, by=["g_over_f0"])
    assert table[["g_over_f0", "w_over_d", "n_clogged"]].values.tolist() == [
        [0.001, 1.0, 5],
        [0.001, 3.0, 0],
        [0.01, 1.0, 9],
        [0.01, 2.0, 1],
    ]
    with pytest.raises(TableError, match="missing column tilt_deg"):
        pclog_table(trials, by=["tilt_deg"])


def test_delta_over_d_is_carried_when_constant_per_series():
    a = make_trials([(1.5, 8, 2), (2.0, 2, 8)], extra={"tilt_deg": 90.0, "delta_over_d": 0.0061})
    b = make_trials([(2.0, 9, 1), (2.5, 2, 8)], extra={"tilt_deg": 10.0, "delta_over_d": 0.0019})
    table = pclog_table(pd.concat([a, b], ignore_index=True), by=["tilt_deg"])
    assert table.groupby("tilt_deg")["delta_over_d"].first().to_dict() == {
        10.0: 0.0019,
        90.0: 0.0061,
    }


def test_varying_w_over_d_is_binned():
    rng = np.random.default_rng(2)
    clogs = rng.random(100) < 0.5
    trials = make_trials(
        [(float(w), int(c), 1 - int(c)) for w, c in zip(rng.uniform(1.0, 2.0, 100), clogs)]
    )
    table = pclog_table(trials, bins="auto")
    assert len(table) == 10  # sqrt(100) bins
    assert table["n_trials"].sum() == 100
    assert (table["w_over_d_lo"] <= table["w_over_d"]).all()
    assert (table["w_over_d"] <= table["w_over_d_hi"]).all()
    counted = pclog_table(trials, bins=4)
    assert len(counted) == 4
    widths = pclog_table(trials, bin_width=0.25)
    assert np.allclose(widths["w_over_d_hi"] - widths["w_over_d_lo"], 0.25)
    exact = pclog_table(trials, bins="exact")
    assert len(exact) == trials["w_over_d"].nunique()
    with pytest.raises(ParameterError, match="bins"):
        pclog_table(trials, bins="many")


def test_contradictory_clogged_flag_is_an_error():
    trials = make_trials([(1.0, 2, 2)])
    trials.loc[0, "clogged"] = not bool(trials.loc[0, "clogged"])
    with pytest.raises(TableError, match="contradicts the outcome"):
        pclog_table(trials)


def test_ready_table_of_paper_table1():
    counts = tables.read_table(SAMPLE / "paper_table1_emulsion_pclog.csv")
    table = pclog_from_counts(counts)
    assert table["p_clog"].tolist() == pytest.approx([1.0, 1.0, 0.74, 0.50, 0.26, 0.0])
    assert table["p_err_poisson"].tolist() == pytest.approx(np.sqrt(table["n_clogged"]) / 50)
    fits, failures = fit_pclog(table, method="ls", n_boot=300)
    assert failures == []
    assert round(float(fits["a"].iloc[0]), 2) == 1.37
    # The unweighted LS width is ~0.12 (the paper quotes 0.17).
    assert float(fits["b"].iloc[0]) == pytest.approx(0.119, abs=0.002)
    tables.validate(fits, "fits")


def test_ready_counts_are_summed_and_checked():
    counts = pd.DataFrame(
        {"w_over_d": [1.0, 1.0, 2.0], "n_trials": [10, 10, 5], "n_clogged": [5, 7, 1]}
    )
    table = pclog_from_counts(counts)
    assert table[["w_over_d", "n_trials", "n_clogged"]].values.tolist() == [
        [1.0, 20, 12],
        [2.0, 5, 1],
    ]
    with pytest.raises(TableError, match="n_clogged exceeds"):
        pclog_from_counts(counts.assign(n_clogged=[11, 0, 0]))
    with pytest.raises(TableError, match="missing column n_trials"):
        pclog_from_counts(counts.drop(columns="n_trials"))


def test_fit_per_series_with_a_degenerate_series():
    good = make_trials([(1.0, 18, 2), (1.5, 9, 11), (2.0, 1, 19)], g_over_f0=0.01)
    stuck = make_trials([(1.0, 10, 0), (1.5, 10, 0)], g_over_f0=0.0001)
    table = pclog_table(pd.concat([good, stuck], ignore_index=True), by=["g_over_f0"])
    fits, failures = fit_pclog(table, by=["g_over_f0"], method="mle")
    assert fits["g_over_f0"].tolist() == [0.01]
    assert fits["method"].tolist() == ["mle"]
    assert fits["n_trials"].tolist() == [60]
    assert len(failures) == 1
    condition, reason = failures[0]
    assert condition["g_over_f0"] == 0.0001
    assert "all 20 trials clogged" in reason


def test_pclog_fits_merges_counts_into_trials_and_fits_by_each_method():
    from clogkit.analysis.pclog import pclog_fits

    trials = make_trials([(1.0, 9, 1), (1.5, 5, 5), (2.0, 1, 9)])
    counts = pd.DataFrame({"w_over_d": [1.5, 2.5], "n_trials": [10, 10], "n_clogged": [5, 0]})
    counts = counts.assign(kind="simulation", material="bubble-model")
    found = pclog_fits(trials, counts, method="both", bins="exact", n_boot=50)
    # same w/d summed (1.5: 10 + 10 trials), a new w/d added (2.5)
    merged = found.pclog.set_index("w_over_d")
    assert merged.loc[1.5, "n_trials"] == 20 and merged.loc[1.5, "n_clogged"] == 10
    assert merged.loc[2.5, "n_trials"] == 10 and len(merged) == 4
    assert found.fits["method"].tolist() == ["ls", "mle"] and not found.failures
    # the ls row is fit_pclog of that table; the centre is at w/d = 1.5 by symmetry
    ls, _ = fit_pclog(found.pclog, method="ls", n_boot=50)
    pd.testing.assert_frame_equal(found.fits.iloc[:1], ls)
    assert found.fits["a"].to_numpy() == pytest.approx([1.5, 1.5], abs=0.05)


def test_pclog_fits_refuses_bad_parameters_naming_them():
    from clogkit.analysis.pclog import pclog_fits

    with pytest.raises(ParameterError, match="method"):
        pclog_fits(make_trials([(1.0, 1, 1)]), method="median")
    with pytest.raises(ParameterError, match="per_particle"):
        counts = pd.DataFrame({"w_over_d": [1.0], "n_trials": [2], "n_clogged": [1]})
        pclog_fits(None, counts, per_particle=True)
