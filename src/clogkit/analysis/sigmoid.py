"""Sigmoid fits of the clogging probability against the exit width.

The model is the paper's

    P(w/d) = 1 / (1 + exp((w/d − a) / b)),   b > 0,

so ``a`` is the w/d where P_clog = 1/2 and ``b`` the width of the fall from 1 to 0
(P drops from 0.73 to 0.27 between a − b and a + b).

Two fits, both on the same data arrays ``(x, n, k)`` (w/d, trials, clogged trials; one
row per point, or one row per trial with ``n = 1``):

``ls``
    Unweighted least squares of the points p = k/n against P(x): the usual fit of a
    curve to plotted points (the paper does not say how it fitted; this is our choice of
    the most likely reading, not a method the paper states). Its
    confidence intervals come from a *parametric bootstrap*: clogged counts are redrawn
    from Binomial(n, P_fit(x)) at every point and refitted (vectorised Levenberg–Marquardt);
    the interval is the basic (reverse-percentile) bootstrap interval, for b on log b.
``mle``
    Binomial maximum likelihood on the outcomes (identical whether the trials are given
    one by one or counted per w/d). Its confidence intervals are *profile likelihood*
    intervals, {θ : 2 (ℓ_max − ℓ_profile(θ)) ≤ χ²₁(level)}, or a parametric bootstrap.
    A profile interval may be open-ended (±inf) where the data do not pin a parameter:
    that is the honest answer, not a failure.

Degenerate data raise :class:`~clogkit.errors.FitError` with a message saying what is
missing: no trials, every trial clogged, every trial drained, a single w/d, outcomes
separated at one w/d (the best-fit width is then 0), P_clog rising with w/d, or P_clog
flat across the data (the best-fit width over ``FLAT_WIDTH`` times their span).

Examples
--------
>>> import numpy as np
>>> x = np.array([0.30, 0.91, 1.28, 1.33, 1.51, 3.06])   # paper Table I
>>> n = np.full(6, 50)
>>> k = np.array([50, 50, 37, 25, 13, 0])
>>> fit = fit_sigmoid(x, n, k, method="ls", n_boot=200, seed=1)
>>> round(fit.a, 2), round(fit.b, 2)
(1.37, 0.12)
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.optimize import brentq, least_squares
from scipy.special import expit
from scipy.stats import chi2

from clogkit.errors import FitError, ParameterError

METHODS = ("ls", "mle")
#: A best-fit width over this many times the span of the measured w/d means the data show
#: no fall of P_clog (it changes by under 0.25 % across them): refused, not fitted.
FLAT_WIDTH = 100.0
CI_METHODS = ("bootstrap", "profile")


@dataclass(frozen=True)
class SigmoidFit:
    """Result of a sigmoid fit P(w/d) = 1 / (1 + exp((w/d − a)/b)).

    Attributes
    ----------
    a, a_lo, a_hi : float
        Centre (w/d at P_clog = 1/2) and its confidence limits (±inf: not bounded by the
        data at this level).
    b, b_lo, b_hi : float
        Width and its confidence limits (b_hi may be inf).
    method : {"ls", "mle"}
        Least squares on the points, or binomial maximum likelihood.
    ci_method : {"bootstrap", "profile"}
        How the intervals were computed.
    ci_level : float
        Confidence level of the intervals (e.g. 0.95).
    n_points : int
        Distinct w/d values fitted.
    n_trials : int
        Trials behind the fit.
    converged : bool
        Whether the optimiser reported convergence.
    message : str
        Empty, or a caveat (e.g. an open-ended interval, degenerate bootstrap replicates).
    """

    a: float
    a_lo: float
    a_hi: float
    b: float
    b_lo: float
    b_hi: float
    method: str
    ci_method: str
    ci_level: float
    n_points: int
    n_trials: int
    converged: bool
    message: str = ""

    def to_dict(self) -> dict:
        """Plain-dict form (field name → value)."""
        return asdict(self)

    def predict(self, w_over_d: np.ndarray | float) -> np.ndarray:
        """Fitted P_clog at ``w_over_d``."""
        return sigmoid(w_over_d, self.a, self.b)


def sigmoid(w_over_d: np.ndarray | float, a: float, b: float) -> np.ndarray:
    """P(w/d) = 1 / (1 + exp((w/d − a)/b)), evaluated without overflow.

    Examples
    --------
    >>> float(sigmoid(1.37, 1.37, 0.17))
    0.5
    """
    return expit(-(np.asarray(w_over_d, dtype=float) - a) / b)


def log_likelihood(x, n, k, a: float, b: float) -> float:
    """Binomial log-likelihood (without the constant binomial coefficients) of (a, b)."""
    x, n, k = _as_data(x, n, k)
    z = (x - a) / b
    # log P = -log(1 + e^z), log(1 - P) = -log(1 + e^-z)
    return float(-(k * np.logaddexp(0.0, z) + (n - k) * np.logaddexp(0.0, -z)).sum())


# -- input checks -------------------------------------------------------------------------


def _as_data(x, n, k) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x = np.asarray(x, dtype=float).ravel()
    n = np.asarray(n, dtype=float).ravel()
    k = np.asarray(k, dtype=float).ravel()
    if not (x.shape == n.shape == k.shape):
        raise ParameterError(
            f"w/d, trials and clogged counts differ in length ({x.size}, {n.size}, {k.size})"
        )
    if not np.all(np.isfinite(x)):
        raise ParameterError("w/d values must be finite numbers")
    if (
        np.any(n < 0)
        or np.any(k < 0)
        or np.any(k > n)
        or np.any(np.mod(n, 1) != 0)
        or np.any(np.mod(k, 1) != 0)
    ):
        raise ParameterError("trial counts must be whole numbers with 0 <= n_clogged <= n_trials")
    keep = n > 0
    return x[keep], n[keep], k[keep]


def check_fittable(x, n, k) -> None:
    """Raise :class:`FitError` if no decreasing sigmoid can be fitted to these outcomes.

    Parameters
    ----------
    x, n, k : array_like
        w/d, number of trials and number of clogged trials, one entry per point.

    Raises
    ------
    FitError
        No trials; every trial clogged; every trial drained; a single w/d; outcomes
        separated (every clog at smaller w/d than every drain, so the best width is 0);
        or P_clog rising with w/d.
    """
    x, n, k = _as_data(x, n, k)
    total, clogged = int(n.sum()), int(k.sum())
    if total == 0:
        raise FitError("no finished trials to fit (need outcomes drained or clogged)")
    span = f"w/d {x.min():.3g} to {x.max():.3g}"
    if clogged == total:
        raise FitError(
            f"all {total} trials clogged ({span}): the centre a lies above every w/d measured "
            "and the width is unconstrained; add trials at larger w/d"
        )
    if clogged == 0:
        raise FitError(
            f"none of the {total} trials clogged ({span}): the centre a lies below every w/d "
            "measured and the width is unconstrained; add trials at smaller w/d"
        )
    if np.unique(x).size == 1:
        raise FitError(
            f"all {total} trials are at one w/d ({x[0]:.4g}); a centre and a width need trials "
            "at two or more w/d"
        )
    last_clog = x[k > 0].max()
    first_drain = x[(n - k) > 0].min()
    if last_clog < first_drain:
        raise FitError(
            f"the outcomes are separated: every trial at w/d <= {last_clog:.4g} clogged and every "
            f"trial at w/d >= {first_drain:.4g} drained, so the best-fit width is 0 and the "
            "centre is anywhere between; add trials in that gap"
        )
    if last_clog == first_drain:
        raise FitError(
            f"the outcomes are separated: only at w/d = {last_clog:.4g} do both outcomes occur "
            "(all clogged below it, all drained above), so the best-fit width is 0; add trials "
            "on either side of it"
        )
    last_drain = x[(n - k) > 0].max()
    first_clog = x[k > 0].min()
    if last_drain <= first_clog:
        raise FitError(
            "P_clog rises with w/d in these data (every drain at smaller w/d than every clog); "
            "a clogging sigmoid with b > 0 does not describe them"
        )


# -- maximum likelihood -------------------------------------------------------------------


def _logistic_newton(x, n, k, beta0=0.0, beta1=0.0, max_iter=100):
    """Newton–Raphson with step halving for logit P = beta0 + beta1 x; returns (b0, b1, ok)."""

    def loglik(b0, b1):
        eta = b0 + b1 * x
        return -(k * np.logaddexp(0.0, -eta) + (n - k) * np.logaddexp(0.0, eta)).sum()

    current = loglik(beta0, beta1)
    for _ in range(max_iter):
        p = expit(beta0 + beta1 * x)
        resid = k - n * p
        w = n * p * (1.0 - p)
        g0, g1 = resid.sum(), (resid * x).sum()
        h00, h01, h11 = w.sum(), (w * x).sum(), (w * x * x).sum()
        det = h00 * h11 - h01 * h01
        if not det > 0:
            return beta0, beta1, False
        d0 = (h11 * g0 - h01 * g1) / det
        d1 = (h00 * g1 - h01 * g0) / det
        step = 1.0
        while step > 1e-10:
            trial = loglik(beta0 + step * d0, beta1 + step * d1)
            if trial >= current - 1e-12:
                break
            step *= 0.5
        beta0, beta1 = beta0 + step * d0, beta1 + step * d1
        improvement = trial - current
        current = trial
        if abs(improvement) < 1e-11 and max(abs(d0), abs(d1)) * step < 1e-10:
            return beta0, beta1, True
    return beta0, beta1, bool(abs(improvement) < 1e-8)


def _refuse_flat(x, b) -> None:
    """Raise :class:`FitError` if the best-fit width ``b`` says the data show no fall."""
    span = float(x.max() - x.min())
    if b > FLAT_WIDTH * span:
        # across the measured w/d the fitted P_clog changes by at most span / (4 b): a
        # (an extrapolation far outside the data) and b are not determined, and a number
        # here would look like a result and be none
        raise FitError(
            f"P_clog does not fall across w/d {x.min():.3g} to {x.max():.3g} in these data "
            f"(the best-fit width b = {b:.3g} is over {FLAT_WIDTH:g} times that span, so the "
            f"fitted P_clog changes by under {100 * span / (4 * b):.2g} % between them): "
            "the centre a and the width b are not determined; add trials at smaller and "
            "larger w/d"
        )


def _mle_point(x, n, k):
    """MLE (a, b, converged) of the sigmoid; data already checked."""
    centre = float(np.average(x, weights=n))
    scale = float(x.max() - x.min())
    xc = (x - centre) / scale
    beta0, beta1, ok = _logistic_newton(xc, n, k)
    if not beta1 < 0:
        raise FitError(
            "P_clog rises with w/d in these data (the maximum-likelihood width is negative); "
            "a clogging sigmoid with b > 0 does not describe them"
        )
    b = -scale / beta1
    a = centre + beta0 * b
    _refuse_flat(x, b)
    return float(a), float(b), ok


def _profile_over_slope(x, n, k, a, s0):
    """max over s >= 0 of ℓ(a, b = 1/s). Returns (ℓ, s).

    ℓ is concave in s (the logit s (a − x) is linear in s), so its derivative
    g(s) = Σ (k − n P) (a − x) falls monotonically: the maximum is at s = 0 if g(0) <= 0,
    else at the root of g, bracketed from ``s0`` and found by Brent's method. (A Newton
    iteration started far above a small optimum overshoots below 0 and can stall at the
    boundary, which put the profile at P = 1/2 instead of its maximum.)
    """
    u = a - x  # logit P = s * u

    def grad(s):
        return float(((k - n * expit(s * u)) * u).sum())

    def loglik(s):
        eta = s * u
        return float(-(k * np.logaddexp(0.0, -eta) + (n - k) * np.logaddexp(0.0, eta)).sum())

    if not grad(0.0) > 0.0:
        return loglik(0.0), 0.0
    hi = max(float(s0), 1e-12 / max(float(np.abs(u).max()), 1e-300))
    for _ in range(200):
        if grad(hi) < 0.0:
            break
        hi *= 2.0
    else:  # ℓ still rising: outcomes separated about a (the width runs to 0)
        return loglik(hi), hi
    lo = hi / 2.0
    while lo > 0.0 and grad(lo) < 0.0:
        lo /= 2.0
        if lo < 1e-300:
            lo = 0.0
    s = brentq(grad, lo, hi, xtol=1e-14 * hi, rtol=1e-12)
    return loglik(s), float(s)


def _profile_over_intercept(x, n, k, s, c0):
    """max over c of ℓ with logit P = c − s x. Returns (ℓ, c).

    ℓ is concave in c and its derivative Σ (k − n P) falls from the clogged count to
    minus the drained count, so the maximum is the root of the derivative, bracketed
    from ``c0`` and found by Brent's method (a deterministic function of ``s``: a root
    search over s needs one).
    """

    def grad(c):
        return float((k - n * expit(c - s * x)).sum())

    step = 1.0
    lo = hi = float(c0)
    while grad(lo) <= 0.0:
        lo -= step
        step *= 2.0
    step = 1.0
    while grad(hi) >= 0.0:
        hi += step
        step *= 2.0
    c = brentq(grad, lo, hi, xtol=1e-12 * max(1.0, abs(lo), abs(hi)), rtol=1e-12)
    eta = c - s * x
    return float(-(k * np.logaddexp(0.0, -eta) + (n - k) * np.logaddexp(0.0, eta)).sum()), c


def _profile_intervals(x, n, k, a_hat, b_hat, level):
    """Profile-likelihood limits (a_lo, a_hi, b_lo, b_hi) and a caveat message."""
    ll_max = log_likelihood(x, n, k, a_hat, b_hat)
    target = ll_max - 0.5 * chi2.ppf(level, 1)
    s_hat = 1.0 / b_hat
    span = float(x.max() - x.min())
    notes = []

    state = {"s": s_hat}

    def fa(a):
        ll, s = _profile_over_slope(x, n, k, a, state["s"])
        state["s"] = s if s > 0 else s_hat
        return ll - target

    def a_limit(direction):
        state["s"] = s_hat
        step = max(b_hat, 1e-3 * span)
        inner = a_hat
        limit = 100.0 * (span + b_hat)
        while step <= limit:
            outer = a_hat + direction * step
            if fa(outer) < 0:
                state["s"] = s_hat
                lo, hi = sorted((inner, outer))
                return brentq(fa, lo, hi, xtol=1e-7 * (span + b_hat))
            inner = outer
            step *= 2.0
        notes.append(f"a is not bounded {'above' if direction > 0 else 'below'} at this level")
        return direction * np.inf

    a_lo, a_hi = a_limit(-1.0), a_limit(+1.0)

    # Warm starts keep the centre c/s of the last evaluation, not the intercept c: a
    # root search jumps between slopes, and an intercept carried across a large change of
    # slope saturates every logit.
    cstate = {"c": a_hat * s_hat, "centre": a_hat}

    def fs(s):
        start = s * cstate["centre"] if s > 0 else cstate["c"]
        ll, c = _profile_over_intercept(x, n, k, s, start)
        cstate["c"] = c
        if s > 0:
            cstate["centre"] = c / s
        return ll - target

    # Smaller slope s = 1/b means a wider sigmoid; s = 0 is the flat (constant-P) model.
    if fs(0.0) >= 0:
        b_hi = np.inf
        notes.append("b is not bounded above at this level (a flat P_clog is within the interval)")
    else:
        cstate["c"] = a_hat * s_hat
        b_hi = 1.0 / brentq(fs, 0.0, s_hat, xtol=1e-10 * s_hat)
    cstate["c"] = a_hat * s_hat
    outer = s_hat
    for _ in range(80):
        outer *= 2.0
        if fs(outer) < 0:
            break
    else:  # pragma: no cover - unreachable for non-separated data (ℓ → −∞ as s → ∞)
        raise FitError("the width b has no lower confidence limit (outcomes nearly separated)")
    cstate["c"] = a_hat * s_hat
    b_lo = 1.0 / brentq(fs, outer / 2.0, outer, xtol=1e-10 * s_hat)
    return float(a_lo), float(a_hi), float(b_lo), float(b_hi), "; ".join(notes)


# -- least squares ------------------------------------------------------------------------


def _ls_point(x, p):
    """Unweighted least-squares (a, b, converged) of P(x) to the points p."""
    span = float(x.max() - x.min())
    order = np.argsort(x)
    xs, ps = x[order], p[order]
    crossing = np.nonzero((ps[:-1] >= 0.5) & (ps[1:] <= 0.5))[0]
    if crossing.size:
        i = crossing[0]
        frac = 0.5 if ps[i] == ps[i + 1] else (ps[i] - 0.5) / (ps[i] - ps[i + 1])
        a0 = xs[i] + frac * (xs[i + 1] - xs[i])
    else:
        a0 = float(np.mean(x))

    log_b_min, log_b_max = np.log(1e-6 * span), np.log(1e3 * span)

    def residuals(theta):
        return sigmoid(x, theta[0], np.exp(np.clip(theta[1], log_b_min, log_b_max))) - p

    best = None
    for b0 in (0.02 * span, 0.1 * span, 0.4 * span):
        res = least_squares(residuals, [a0, np.log(b0)], method="lm", xtol=1e-12, ftol=1e-12)
        if best is None or res.cost < best.cost:
            best = res
    b = float(np.exp(np.clip(best.x[1], log_b_min, log_b_max)))
    _refuse_flat(x, b)
    return float(best.x[0]), b, bool(best.success)


def _ls_batch(x, p, a0, b0, *, n_iter=80):
    """Vectorised Levenberg–Marquardt for many data sets at once.

    Parameters
    ----------
    x : ndarray, shape (m,)
    p : ndarray, shape (B, m)
        One row of observed fractions per data set.
    a0, b0 : float
        Common starting point (the fit to the original data).

    Returns
    -------
    a, b : ndarray, shape (B,)
        Fitted parameters (width parametrised as log b, so b > 0 always).
    """
    span = float(x.max() - x.min())
    n_sets = p.shape[0]
    a = np.full(n_sets, float(a0))
    u = np.full(n_sets, np.log(b0))
    u_min, u_max = np.log(1e-6 * span), np.log(100.0 * span)
    a_min, a_max = x.min() - 100.0 * span, x.max() + 100.0 * span
    lam = np.full(n_sets, 1e-3)

    def evaluate(a, u):
        b = np.exp(u)[:, None]
        z = (x[None, :] - a[:, None]) / b
        prob = expit(-z)
        r = prob - p
        return r, prob, z, b

    r, prob, z, b = evaluate(a, u)
    cost = (r * r).sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for _ in range(n_iter):
            w = prob * (1.0 - prob)
            ja = w / b  # dP/da
            ju = w * z  # dP/d(log b)
            ga, gu = (ja * r).sum(axis=1), (ju * r).sum(axis=1)
            haa, hau, huu = (ja * ja).sum(axis=1), (ja * ju).sum(axis=1), (ju * ju).sum(axis=1)
            d_aa, d_uu = haa * (1.0 + lam) + 1e-300, huu * (1.0 + lam) + 1e-300
            det = d_aa * d_uu - hau * hau
            da = -(d_uu * ga - hau * gu) / det
            du = -(d_aa * gu - hau * ga) / det
            ok = np.isfinite(da) & np.isfinite(du) & (det > 0)
            a_new = np.clip(np.where(ok, a + da, a), a_min, a_max)
            u_new = np.clip(np.where(ok, u + du, u), u_min, u_max)
            r_new, prob_new, z_new, b_new = evaluate(a_new, u_new)
            cost_new = (r_new * r_new).sum(axis=1)
            better = ok & (cost_new < cost)
            a = np.where(better, a_new, a)
            u = np.where(better, u_new, u)
            cost = np.where(better, cost_new, cost)
            sel = better[:, None]
            r = np.where(sel, r_new, r)
            prob = np.where(sel, prob_new, prob)
            z = np.where(sel, z_new, z)
            b = np.where(sel, b_new, b)
            lam = np.where(better, lam / 3.0, lam * 4.0)
            lam = np.clip(lam, 1e-12, 1e12)
    return a, np.exp(u)


def _mle_batch(x, n, k, a0, b0, *, n_iter=60):
    """Vectorised Newton for the binomial MLE of many count sets ``k`` (B, m) at once."""
    centre = float(np.average(x, weights=n))
    scale = float(x.max() - x.min())
    xc = (x - centre) / scale
    n_sets = k.shape[0]
    beta1 = np.full(n_sets, -scale / b0)
    beta0 = np.full(n_sets, (a0 - centre) / b0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for _ in range(n_iter):
            prob = expit(beta0[:, None] + beta1[:, None] * xc[None, :])
            resid = k - n * prob
            w = n * prob * (1.0 - prob)
            g0, g1 = resid.sum(axis=1), (resid * xc).sum(axis=1)
            h00, h01, h11 = w.sum(axis=1), (w * xc).sum(axis=1), (w * xc * xc).sum(axis=1)
            det = h00 * h11 - h01 * h01
            d0 = (h11 * g0 - h01 * g1) / det
            d1 = (h00 * g1 - h01 * g0) / det
            ok = np.isfinite(d0) & np.isfinite(d1) & (det > 0)
            # Damp long steps: separated replicates run off to |beta| → ∞, which is their MLE.
            size = np.maximum(1.0, np.hypot(d0, d1) / 5.0)
            beta0 = np.where(ok, beta0 + d0 / size, beta0)
            beta1 = np.where(ok, beta1 + d1 / size, beta1)
            moving = ok & (np.hypot(d0, d1) > 1e-9) & (np.abs(beta1) < 1e4)
            if not moving.any():
                break
    b = -scale / beta1
    a = centre + beta0 * b
    return a, b


# -- public fits --------------------------------------------------------------------------


def _basic_interval(estimate, values, level, *, log=False):
    """Basic (reverse-percentile) bootstrap interval 2θ̂ − q, on log θ when ``log``.

    Measured on the coverage test of the test suite: percentile intervals of the LS width
    under-cover (≈ 0.90 at a nominal 0.95 for six points of 20 trials) because the
    estimator is biased; the basic interval on log b covers at or above nominal.
    """
    finite = values[np.isfinite(values) & ((values > 0) if log else True)]
    if finite.size == 0:
        return np.nan, np.nan
    if log:
        finite, estimate = np.log(finite), np.log(estimate)
    q_lo, q_hi = np.quantile(finite, [(1.0 - level) / 2.0, (1.0 + level) / 2.0])
    lo, hi = 2.0 * estimate - q_hi, 2.0 * estimate - q_lo
    if log:
        lo, hi = np.exp(lo), np.exp(hi)
    return float(lo), float(hi)


def _check_options(level, n_boot):
    if not 0.0 < level < 1.0:
        raise ParameterError(f"confidence level must be in (0, 1), got {level!r}")
    if int(n_boot) < 50:
        raise ParameterError(f"n_boot must be at least 50, got {n_boot!r}")


def fit_sigmoid_ls(
    x, n, k, *, level: float = 0.95, n_boot: int = 1000, seed: int | None = 0
) -> SigmoidFit:
    """Unweighted least-squares fit of the sigmoid to the points p = k/n (the paper does not
    say how it fitted; this is the plain curve fit to the plotted points).

    Parameters
    ----------
    x : array_like
        w/d of each point.
    n : array_like of int
        Trials at each point.
    k : array_like of int
        Clogged trials at each point.
    level : float
        Confidence level of the intervals (default 0.95).
    n_boot : int
        Parametric-bootstrap replicates for the intervals.
    seed : int or None
        Seed of the bootstrap.

    Returns
    -------
    SigmoidFit
        ``method="ls"``, ``ci_method="bootstrap"``: basic (reverse-percentile) intervals
        of a and of log b, from the parameters refitted to counts redrawn from
        Binomial(n, P_fit(x)) at every point.

    Raises
    ------
    FitError
        For degenerate data (see :func:`check_fittable`).
    """
    _check_options(level, n_boot)
    x, n, k = _as_data(x, n, k)
    check_fittable(x, n, k)
    _mle_point(x, n, k)  # raises if the trend is the wrong way
    p = k / n
    a, b, converged = _ls_point(x, p)
    rng = np.random.default_rng(seed)
    draws = rng.binomial(
        n.astype(np.int64)[None, :], sigmoid(x, a, b)[None, :], size=(int(n_boot), x.size)
    )
    a_boot, b_boot = _ls_batch(x, draws / n[None, :], a, b)
    a_lo, a_hi = _basic_interval(a, a_boot, level)
    b_lo, b_hi = _basic_interval(b, b_boot, level, log=True)
    message = _bootstrap_note(draws, n, x)
    return SigmoidFit(
        a,
        a_lo,
        a_hi,
        b,
        b_lo,
        b_hi,
        "ls",
        "bootstrap",
        float(level),
        int(np.unique(x).size),
        int(n.sum()),
        converged,
        message,
    )


def _bootstrap_note(draws, n, x) -> str:
    """Say how many bootstrap replicates had no usable sigmoid (separated or one-sided)."""
    clog_any = draws > 0
    drain_any = (n[None, :] - draws) > 0
    last_clog = np.where(clog_any, x[None, :], -np.inf).max(axis=1)
    first_drain = np.where(drain_any, x[None, :], np.inf).min(axis=1)
    degenerate = last_clog <= first_drain
    share = float(degenerate.mean())
    if share >= 0.01:
        return (
            f"{100 * share:.0f}% of bootstrap replicates had separated or one-sided "
            "outcomes (best width 0 or unbounded): the intervals are loose"
        )
    return ""


def fit_sigmoid_mle(
    x,
    n,
    k,
    *,
    level: float = 0.95,
    ci: str = "profile",
    n_boot: int = 1000,
    seed: int | None = 0,
) -> SigmoidFit:
    """Binomial maximum-likelihood fit of the sigmoid to trial outcomes.

    Parameters
    ----------
    x, n, k : array_like
        w/d, trials and clogged trials; per-trial data are ``n = 1``, ``k = 0 or 1``.
    level : float
        Confidence level (default 0.95).
    ci : {"profile", "bootstrap"}
        Profile-likelihood intervals (default) or parametric-bootstrap percentiles.
    n_boot : int
        Bootstrap replicates (``ci="bootstrap"`` only).
    seed : int or None
        Seed of the bootstrap.

    Returns
    -------
    SigmoidFit
        ``method="mle"``.

    Raises
    ------
    FitError
        For degenerate data (see :func:`check_fittable`).
    """
    if ci not in CI_METHODS:
        raise ParameterError(f"ci must be one of {', '.join(CI_METHODS)}, got {ci!r}")
    _check_options(level, n_boot)
    x, n, k = _as_data(x, n, k)
    check_fittable(x, n, k)
    a, b, converged = _mle_point(x, n, k)
    if ci == "profile":
        a_lo, a_hi, b_lo, b_hi, message = _profile_intervals(x, n, k, a, b, level)
    else:
        rng = np.random.default_rng(seed)
        draws = rng.binomial(
            n.astype(np.int64)[None, :], sigmoid(x, a, b)[None, :], size=(int(n_boot), x.size)
        )
        a_boot, b_boot = _mle_batch(x, n, draws.astype(float), a, b)
        # Replicates whose MLE width ran to 0 or to the wrong sign are outside the model.
        b_boot = np.where(b_boot > 0, b_boot, np.nan)
        a_lo, a_hi = _basic_interval(a, np.where(np.isfinite(b_boot), a_boot, np.nan), level)
        b_lo, b_hi = _basic_interval(b, b_boot, level, log=True)
        message = _bootstrap_note(draws, n, x)
    return SigmoidFit(
        a,
        a_lo,
        a_hi,
        b,
        b_lo,
        b_hi,
        "mle",
        ci,
        float(level),
        int(np.unique(x).size),
        int(n.sum()),
        converged,
        message,
    )


def fit_sigmoid(
    x,
    n,
    k,
    *,
    method: str = "ls",
    level: float = 0.95,
    ci: str | None = None,
    n_boot: int = 1000,
    seed: int | None = 0,
) -> SigmoidFit:
    """Fit P = 1/(1 + exp((w/d − a)/b)) by ``method`` ("ls" or "mle").

    ``ci`` defaults to "bootstrap" for ``ls`` (the only choice) and "profile" for ``mle``.
    See :func:`fit_sigmoid_ls` and :func:`fit_sigmoid_mle`.
    """
    if method == "ls":
        if ci not in (None, "bootstrap"):
            raise ParameterError("the least-squares fit has bootstrap intervals only")
        return fit_sigmoid_ls(x, n, k, level=level, n_boot=n_boot, seed=seed)
    if method == "mle":
        return fit_sigmoid_mle(x, n, k, level=level, ci=ci or "profile", n_boot=n_boot, seed=seed)
    raise ParameterError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
