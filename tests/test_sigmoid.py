"""Sigmoid fits: known answers, interval coverage, degenerate data."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import curve_fit, least_squares, minimize, minimize_scalar
from scipy.stats import chi2

from clogkit.analysis import sigmoid as S
from clogkit.analysis.sigmoid import SigmoidFit, fit_sigmoid, log_likelihood, sigmoid
from clogkit.errors import FitError, ParameterError

TABLE1_X = np.array([0.30, 0.91, 1.28, 1.33, 1.51, 3.06])
TABLE1_N = np.full(6, 50)
TABLE1_K = np.array([50, 50, 37, 25, 13, 0])

TRUE_A, TRUE_B = 1.5, 0.15


def test_sigmoid_shape():
    assert sigmoid(1.37, 1.37, 0.17) == pytest.approx(0.5)
    assert sigmoid(1.0 + 0.2, 1.0, 0.2) == pytest.approx(1.0 / (1.0 + np.e))
    assert sigmoid(1.0 - 0.2, 1.0, 0.2) == pytest.approx(np.e / (1.0 + np.e))
    # No overflow warnings far from the centre (warnings are errors in this suite).
    assert sigmoid(np.array([-1e4, 1e4]), 0.0, 1e-3).tolist() == [1.0, 0.0]


def test_ls_matches_scipy_curve_fit_on_table1():
    fit = fit_sigmoid(TABLE1_X, TABLE1_N, TABLE1_K, method="ls", n_boot=200)
    popt, _ = curve_fit(
        lambda x, a, b: 1 / (1 + np.exp((x - a) / b)), TABLE1_X, TABLE1_K / TABLE1_N, p0=[1.4, 0.2]
    )
    assert fit.a == pytest.approx(popt[0], abs=1e-6)
    assert fit.b == pytest.approx(popt[1], abs=1e-6)
    assert round(fit.a, 2) == 1.37
    assert fit.a_lo < fit.a < fit.a_hi and fit.b_lo < fit.b < fit.b_hi
    assert (fit.method, fit.ci_method, fit.n_points, fit.n_trials) == ("ls", "bootstrap", 6, 300)


def test_mle_matches_independent_optimiser_on_table1():
    fit = fit_sigmoid(TABLE1_X, TABLE1_N, TABLE1_K, method="mle")
    result = minimize(
        lambda t: -log_likelihood(TABLE1_X, TABLE1_N, TABLE1_K, t[0], np.exp(t[1])),
        [1.4, np.log(0.15)],
        method="Nelder-Mead",
        options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 5000},
    )
    assert fit.a == pytest.approx(result.x[0], abs=1e-6)
    assert fit.b == pytest.approx(np.exp(result.x[1]), rel=1e-5)


def _profile_deviance_a(x, n, k, a, ll_max):
    res = minimize_scalar(
        lambda u: -log_likelihood(x, n, k, a, np.exp(u)),
        bounds=(np.log(1e-4), np.log(10.0)),
        method="bounded",
        options={"xatol": 1e-10},
    )
    return 2.0 * (ll_max + res.fun)


def _profile_deviance_b(x, n, k, b, ll_max):
    res = minimize_scalar(
        lambda a: -log_likelihood(x, n, k, a, b),
        bounds=(0.0, 3.0),
        method="bounded",
        options={"xatol": 1e-10},
    )
    return 2.0 * (ll_max + res.fun)


def test_profile_limits_sit_where_the_deviance_is_the_chi2_quantile():
    fit = fit_sigmoid(TABLE1_X, TABLE1_N, TABLE1_K, method="mle", level=0.95)
    ll_max = log_likelihood(TABLE1_X, TABLE1_N, TABLE1_K, fit.a, fit.b)
    q = chi2.ppf(0.95, 1)
    for a in (fit.a_lo, fit.a_hi):
        assert _profile_deviance_a(TABLE1_X, TABLE1_N, TABLE1_K, a, ll_max) == pytest.approx(
            q, abs=2e-3
        )
    for b in (fit.b_lo, fit.b_hi):
        assert _profile_deviance_b(TABLE1_X, TABLE1_N, TABLE1_K, b, ll_max) == pytest.approx(
            q, abs=2e-3
        )


def test_per_trial_and_counted_outcomes_give_the_same_mle():
    x = np.repeat(TABLE1_X, 50)
    k = np.concatenate([np.r_[np.ones(c), np.zeros(50 - c)] for c in TABLE1_K])
    per_trial = fit_sigmoid(x, np.ones_like(x), k, method="mle")
    counted = fit_sigmoid(TABLE1_X, TABLE1_N, TABLE1_K, method="mle")
    for field in ("a", "a_lo", "a_hi", "b", "b_lo", "b_hi"):
        assert getattr(per_trial, field) == pytest.approx(getattr(counted, field), rel=1e-6)


def test_batch_least_squares_agrees_with_scipy():
    rng = np.random.default_rng(5)
    x = np.linspace(1.1, 1.9, 9)
    p = rng.binomial(50, sigmoid(x, TRUE_A, TRUE_B), size=(5, x.size)) / 50.0
    a, b = S._ls_batch(x, p, TRUE_A, TRUE_B)
    for row in range(5):
        ref = least_squares(lambda t, r=row: sigmoid(x, t[0], t[1]) - p[r], [TRUE_A, TRUE_B])
        assert a[row] == pytest.approx(ref.x[0], abs=1e-6)
        assert b[row] == pytest.approx(ref.x[1], abs=1e-6)


def test_bootstrap_is_seeded():
    first = fit_sigmoid(TABLE1_X, TABLE1_N, TABLE1_K, method="ls", n_boot=200, seed=3)
    again = fit_sigmoid(TABLE1_X, TABLE1_N, TABLE1_K, method="ls", n_boot=200, seed=3)
    other = fit_sigmoid(TABLE1_X, TABLE1_N, TABLE1_K, method="ls", n_boot=200, seed=4)
    assert first == again
    assert (first.a_lo, first.b_hi) != (other.a_lo, other.b_hi)


def _coverage(method, design, repeats=200):
    covered_a = covered_b = 0
    for i in range(repeats):
        rng = np.random.default_rng(10_000 + i)
        if design == "grid":
            x, n = np.linspace(1.1, 1.9, 9), np.full(9, 50)
            k = rng.binomial(n, sigmoid(x, TRUE_A, TRUE_B))
        else:  # w/d varies from trial to trial
            x = rng.uniform(TRUE_A - 4 * TRUE_B, TRUE_A + 4 * TRUE_B, 300)
            n = np.ones(300, dtype=int)
            k = rng.binomial(1, sigmoid(x, TRUE_A, TRUE_B))
        fit = fit_sigmoid(x, n, k, method=method, n_boot=400, seed=i)
        covered_a += fit.a_lo <= TRUE_A <= fit.a_hi
        covered_b += fit.b_lo <= TRUE_B <= fit.b_hi
    return covered_a / repeats, covered_b / repeats


@pytest.mark.slow
def test_least_squares_intervals_cover_the_truth():
    coverage_a, coverage_b = _coverage("ls", "grid")
    assert coverage_a >= 0.90
    assert coverage_b >= 0.90


def test_maximum_likelihood_profile_intervals_cover_the_truth():
    coverage_a, coverage_b = _coverage("mle", "per-trial")
    assert coverage_a >= 0.90
    assert coverage_b >= 0.90


def test_mle_bootstrap_intervals_cover_the_truth():
    # Seeded synthetic experiments (per-trial w/d, known a and b): the bootstrap interval
    # of the mle fit must hold the truth about as often as its level says, and be about
    # as wide as the profile-likelihood interval of the same data (an interval that only
    # brackets the estimate, however narrow, fails both).
    repeats, covered_a, covered_b, ratios = 60, 0, 0, []
    for i in range(repeats):
        rng = np.random.default_rng(20_000 + i)
        x = rng.uniform(TRUE_A - 4 * TRUE_B, TRUE_A + 4 * TRUE_B, 300)
        n = np.ones(300, dtype=int)
        k = rng.binomial(1, sigmoid(x, TRUE_A, TRUE_B))
        boot = fit_sigmoid(x, n, k, method="mle", ci="bootstrap", n_boot=200, seed=i)
        assert boot.ci_method == "bootstrap"
        covered_a += boot.a_lo <= TRUE_A <= boot.a_hi
        covered_b += boot.b_lo <= TRUE_B <= boot.b_hi
        if i < 10:
            profile = fit_sigmoid(x, n, k, method="mle")
            ratios.append((boot.a_hi - boot.a_lo) / (profile.a_hi - profile.a_lo))
    assert covered_a / repeats >= 0.85
    assert covered_b / repeats >= 0.85
    assert 0.7 < np.median(ratios) < 1.4


@pytest.mark.parametrize(
    ("x", "n", "k"),
    [
        # found by a random search: the profile's Newton steps stalled at s = 0 (P = 1/2)
        # or its warm starts made the root search's bracket change sign between calls
        ([0.5, 0.7, 1.0, 1.6, 1.8], [2, 2, 3, 2, 3], [2, 2, 2, 1, 1]),
        ([1.3, 2.4, 2.9, 3.1], [1, 4, 2, 4], [1, 4, 1, 2]),
        ([0.9, 1.9, 2.2, 2.7, 2.9, 3.2], [2, 5, 1, 4, 1, 3], [1, 2, 0, 0, 0, 0]),
    ],
)
def test_profile_limits_of_small_data_sets_are_the_brute_force_profile(x, n, k):
    x, n, k = (np.asarray(v, float) for v in (x, n, k))
    fit = fit_sigmoid(x, n, k, method="mle", level=0.95)
    ll_max = log_likelihood(x, n, k, fit.a, fit.b)
    q = chi2.ppf(0.95, 1)
    # the brute-force profile over a: best slope on a fine grid of widths, for each a
    s_grid = np.concatenate([[0.0], np.geomspace(1e-4, 1e3, 4000)])

    def deviance_a(a):
        eta = s_grid[:, None] * (a - x[None, :])
        ll = -(k * np.logaddexp(0.0, -eta) + (n - k) * np.logaddexp(0.0, eta)).sum(axis=1)
        return 2.0 * (ll_max - ll.max())

    for a in (fit.a_lo, fit.a_hi):
        if np.isfinite(a):
            assert deviance_a(a) == pytest.approx(q, abs=5e-3)
    # inside the interval the deviance is below the quantile, just outside above it
    assert deviance_a(fit.a) == pytest.approx(0.0, abs=1e-4)  # the grid's resolution
    if np.isfinite(fit.a_lo):
        assert deviance_a(fit.a_lo - 0.05 * fit.b) > q
    if np.isfinite(fit.a_hi):
        assert deviance_a(fit.a_hi + 0.05 * fit.b) > q


def test_weak_data_give_open_ended_profile_interval():
    fit = fit_sigmoid([1.0, 2.0], [5, 5], [3, 2], method="mle")
    assert fit.b_hi == np.inf
    assert "not bounded above" in fit.message


@pytest.mark.parametrize(
    ("x", "n", "k", "pattern"),
    [
        ([1.0, 1.5, 2.0], [10, 10, 10], [10, 10, 10], "all 30 trials clogged"),
        ([1.0, 1.5, 2.0], [10, 10, 10], [0, 0, 0], "none of the 30 trials clogged"),
        ([1.5], [50], [20], "one w/d"),
        ([1.0, 1.0, 1.0], [1, 1, 1], [1, 0, 1], "one w/d"),
        ([1.0, 1.5, 2.0], [10, 10, 10], [10, 10, 0], "separated.*1.5.*2"),
        ([1.0, 1.5, 2.0], [10, 10, 10], [10, 4, 0], "only at w/d = 1.5"),
        ([1.0, 1.5, 2.0], [10, 10, 10], [0, 5, 10], "rises with w/d"),
        ([1.0, 1.5, 2.0], [10, 10, 10], [2, 5, 8], "rises with w/d"),
        ([], [], [], "no finished trials"),
        # no trend at all: the same share clogged at both ends (b would run to infinity)
        ([1.0, 1.2, 1.4, 1.6, 1.8], [10] * 5, [1, 0, 1, 0, 1], "does not fall across"),
    ],
)
@pytest.mark.parametrize("method", ["ls", "mle"])
def test_degenerate_data_raise_clear_messages(x, n, k, pattern, method):
    with pytest.raises(FitError, match=pattern):
        fit_sigmoid(x, n, k, method=method)


def test_bad_inputs_are_parameter_errors():
    with pytest.raises(ParameterError, match="differ in length"):
        fit_sigmoid([1.0, 2.0], [5], [1, 2])
    with pytest.raises(ParameterError, match="0 <= n_clogged <= n_trials"):
        fit_sigmoid([1.0, 2.0], [5, 5], [6, 0])
    with pytest.raises(ParameterError, match="method"):
        fit_sigmoid(TABLE1_X, TABLE1_N, TABLE1_K, method="magic")
    with pytest.raises(ParameterError, match="bootstrap intervals only"):
        fit_sigmoid(TABLE1_X, TABLE1_N, TABLE1_K, method="ls", ci="profile")
    with pytest.raises(ParameterError, match="level"):
        fit_sigmoid(TABLE1_X, TABLE1_N, TABLE1_K, level=1.5)


def test_fit_result_is_a_frozen_dataclass_with_to_dict():
    fit = fit_sigmoid(TABLE1_X, TABLE1_N, TABLE1_K, method="mle")
    assert isinstance(fit, SigmoidFit)
    record = fit.to_dict()
    assert {
        "a",
        "a_lo",
        "a_hi",
        "b",
        "b_lo",
        "b_hi",
        "method",
        "ci_level",
        "n_points",
        "n_trials",
        "converged",
    } <= set(record)
    assert fit.converged
    with pytest.raises(AttributeError):
        fit.a = 2.0  # type: ignore[misc]
    assert fit.predict(fit.a) == pytest.approx(0.5)


def test_profile_interval_of_a_steep_sigmoid_brackets_the_estimate():
    """Regression: a steep transition (b ~ half the w/d spacing) once gave b_lo == b,
    because the profile's warm start saturated every logit. Counts of the g/F0 = 0.1
    bubble-model sweep in results/paper_fig3c."""
    from scipy.optimize import minimize_scalar
    from scipy.stats import chi2

    from clogkit.analysis.sigmoid import fit_sigmoid, log_likelihood

    x = np.array([0.75, 0.775, 0.8, 0.825, 0.85, 0.875, 0.9])
    n = np.full(7, 100)
    k = np.array([100, 95, 87, 53, 11, 4, 0])
    fit = fit_sigmoid(x, n, k, method="mle")
    assert fit.b_lo < fit.b < fit.b_hi and fit.a_lo < fit.a < fit.a_hi
    target = log_likelihood(x, n, k, fit.a, fit.b) - 0.5 * chi2.ppf(0.95, 1)
    for b in (fit.b_lo, fit.b_hi):  # each limit is where the profile crosses the target
        best = minimize_scalar(
            lambda a, b=b: -log_likelihood(x, n, k, a, b),
            bounds=(0.7, 0.95),
            method="bounded",
            options={"xatol": 1e-10},
        )
        assert -best.fun == pytest.approx(target, abs=1e-4)
