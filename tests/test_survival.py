"""The per-particle clog rate: censored maximum likelihood, its interval, its coverage."""

import numpy as np
import pandas as pd
import pytest
from scipy.stats import chi2

from clogkit.analysis.survival import clog_rate, loglik, pclog_at, per_particle_table
from clogkit.cli.main import main
from clogkit.errors import TableError


def synthetic_trials(rng, p, n_particles, n_trials, w_over_d=1.0):
    """Trials of a hopper with a constant per-particle clog probability p (geometric s)."""
    s = rng.geometric(p, size=n_trials) - 1  # particles that pass before the clog
    clogged = s < n_particles
    return pd.DataFrame(
        {
            "w_over_d": w_over_d,
            "outcome": np.where(clogged, "clogged", "drained"),
            "n_initial": n_particles,
            "n_remaining": np.where(clogged, n_particles - s, 0),
        }
    )


def test_estimate_and_interval_by_hand():
    # k clogs in T particles passed: p = k/(k + T); the limits solve the LR equation.
    p, lo, hi = clog_rate(10, 9990)
    assert p == pytest.approx(10 / 10000)
    top = loglik(p, 10, 9990)
    for limit in (lo, hi):
        assert 2 * (top - loglik(limit, 10, 9990)) == pytest.approx(chi2.ppf(0.95, 1), rel=1e-8)
    assert lo < p < hi
    # Nothing clogged: p = 0 and an upper limit T log(1 − p) = −χ²/2.
    assert clog_rate(0, 8000) == pytest.approx((0.0, 0.0, -np.expm1(-chi2.ppf(0.95, 1) / 16000)))
    # All clogged before any particle left.
    assert clog_rate(5, 0) == pytest.approx((1.0, np.exp(-chi2.ppf(0.95, 1) / 10), 1.0))
    assert pclog_at(0.001, 200) == pytest.approx(1 - 0.999**200)
    with pytest.raises(TableError):
        clog_rate(0, 0)


def test_table_counts_censored_trials_at_n_initial():
    trials = pd.DataFrame(
        {
            "w_over_d": [1.0, 1.0, 1.0, 2.0],
            "outcome": ["clogged", "drained", "clogged", "drained"],
            "n_initial": [100, 100, 100, 50],
            "n_remaining": [70, 0, 95, 0],
        }
    )
    table = per_particle_table(trials, at_n=[200])
    first = table.iloc[0]
    assert first["exposure"] == 30 + 100 + 5 and first["n_clogged"] == 2
    assert first["p_particle"] == pytest.approx(2 / (2 + 135))
    assert first["mean_s"] == pytest.approx(135 / 2)
    assert first["p_clog_n200"] == pytest.approx(1 - (1 - 2 / 137) ** 200)
    assert table.iloc[1]["p_particle"] == 0 and np.isinf(table.iloc[1]["mean_s"])
    with pytest.raises(TableError, match="missing column n_remaining"):
        per_particle_table(trials.drop(columns="n_remaining"))


@pytest.mark.parametrize(
    ("p", "n_particles", "n_trials"),
    [(1 / 800, 800, 40), (1 / 5000, 800, 50), (1 / 100, 200, 20)],
)
def test_coverage_of_the_95_percent_interval(p, n_particles, n_trials):
    """Over 300 seeded synthetic data sets the interval covers the true p 92–98 % of times
    (type-I censoring, as in hopper trials: each trial stops at its n_initial)."""
    rng = np.random.default_rng(20261215)
    hits = 0
    sets = 300
    for _ in range(sets):
        trials = synthetic_trials(rng, p, n_particles, n_trials)
        row = per_particle_table(trials).iloc[0]
        hits += row["p_particle_lo"] <= p <= row["p_particle_hi"]
    assert 0.92 <= hits / sets <= 0.98


def test_pclog_per_particle_command(tmp_path, capsys):
    rng = np.random.default_rng(3)
    trials = pd.concat(
        [synthetic_trials(rng, q, 400, 30, w) for q, w in ((1 / 100, 1.0), (1 / 2000, 1.2))]
    )
    path = tmp_path / "trials.csv"
    trials.to_csv(path, index=False)
    args = ["pclog", str(path), "--per-particle", "--at-n", "100", "--n-boot", "100"]
    assert main([*args, "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "w/d = 1: per particle <s> = " in out and "P_clog(N=100) = " in out
    table = pd.read_csv(tmp_path / "out" / "per_particle.csv")
    assert list(table["w_over_d"]) == [1.0, 1.2]
    assert (table["p_clog_n100_lo"] <= table["p_clog_n100"]).all()
    # The per-particle measure names the column it misses; --at-n needs --per-particle.
    trials.drop(columns="n_initial").to_csv(tmp_path / "short.csv", index=False)
    assert main(["pclog", str(tmp_path / "short.csv"), "--per-particle"]) == 2
    assert "missing column n_initial" in capsys.readouterr().err
    assert main(["pclog", str(path), "--at-n", "100"]) == 2
    assert "add --per-particle" in capsys.readouterr().err
