"""Numba kernels of the exit-tip model: a plate's blurred end and its derivatives.

The model and its use are in :mod:`clogkit.vision.hopper_fit` (:func:`plate_end_cover`,
``_fit_tip_model``); this module holds the per-pixel arithmetic only. A plate's end, seen
through an isotropic Gaussian blur, is a difference of two standard bivariate normal
probabilities (:func:`bvn_cdf`, below); their partial derivatives are closed forms,

    dF/dh = phi(h) Phi((k - rho h) / sqrt(1 - rho^2)),
    dF/drho = phi2(h, k; rho),

so the tip fit gets its Jacobian exactly instead of by finite differences.

The bivariate normal CDF is Genz's method (A. Genz, "Numerical computation of rectangular
bivariate and trivariate normal and t probabilities", Statistics and Computing 14,
251–260, 2004; the BVNU routine of his TVPACK): for ``|rho| < 0.925`` Gauss–Legendre
quadrature of Plackett's integral over ``asin(rho)``, above it the Drezner–Wesolowsky
expansion about ``|rho| = 1`` with its remainder integrated by quadrature; 6, 12 or 20
nodes by ``|rho|``. It agrees with Owen's T to 1e-13 on every branch (the tests). It
lives here with the model's kernels because numba's cache of a kernel does not follow
edits to another module's kernels that it calls.

Parameter order of the derivatives (the last axis of ``deriv``): the tip's shift along
the inner edge ``da``, the end's interior angle ``theta`` (rad), the blur ``sigma`` (px),
the end face's curvature ``kappa`` (1/px), the plate's thickness ``t`` (px) and the inner
face's offset across the edge ``db`` (px).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_SQRT2 = math.sqrt(2.0)
_INV_SQRT_2PI = 1.0 / math.sqrt(2.0 * math.pi)

#: Number of parameters of the end model (the last axis of ``deriv``).
N_PARAMS = 6


@njit(cache=True, inline="always")
def _phi(x):
    """Standard normal CDF."""
    return 0.5 * math.erfc(-x / _SQRT2)


@njit(cache=True, inline="always")
def _pdf(x):
    """Standard normal density."""
    return _INV_SQRT_2PI * math.exp(-0.5 * x * x)


# -- the standard bivariate normal CDF ---------------------------------------------------
_TWO_PI = 2.0 * math.pi

# Gauss–Legendre nodes and weights on [-1, 1]: 6 (|rho| < 0.3), 12 (< 0.75), 20 points
_NODES = tuple(np.polynomial.legendre.leggauss(n) for n in (6, 12, 20))
_X6, _W6 = _NODES[0]
_X12, _W12 = _NODES[1]
_X20, _W20 = _NODES[2]


@njit(cache=True)
def tables(rho, x, w):
    """Per-node terms of :func:`_upper` that depend on ``rho`` alone (computed once).

    For ``|rho| < 0.925``: ``sin`` of the node's angle and ``1 / (1 - sin^2)``; above it
    the node's ``xs`` and ``sqrt(1 - xs)``; with the weights, shape (3, nodes).
    """
    out = np.empty((3, x.size))
    if abs(rho) < 0.925:
        asr = math.asin(rho)
        for i in range(x.size):
            sn = math.sin(0.5 * asr * (x[i] + 1.0))
            out[0, i] = sn
            out[1, i] = 1.0 / (1.0 - sn * sn)
            out[2, i] = w[i] * asr / (2.0 * _TWO_PI)
    else:
        as_ = (1.0 - rho) * (1.0 + rho)
        for i in range(x.size):
            xs = as_ * (x[i] + 1.0) ** 2 / 4.0
            out[0, i] = xs
            out[1, i] = math.sqrt(1.0 - xs)
            out[2, i] = w[i]
    return out


@njit(cache=True)
def _upper(h, k, r, tab):
    """P(X > h, Y > k) for standard normals with correlation ``r`` (Genz's BVNU).

    ``tab``: :func:`tables` of ``r``.
    """
    hk = h * k
    n = tab.shape[1]
    if abs(r) < 0.925:
        hs = 0.5 * (h * h + k * k)
        s = 0.0
        for i in range(n):
            s += tab[2, i] * math.exp((tab[0, i] * hk - hs) * tab[1, i])
        return s + _phi(-h) * _phi(-k)
    if r < 0.0:
        k = -k
        hk = -hk
    bvn = 0.0
    if abs(r) < 1.0:
        as_ = (1.0 - r) * (1.0 + r)
        a = math.sqrt(as_)
        bs = (h - k) ** 2
        c = (4.0 - hk) / 8.0
        d = (12.0 - hk) / 16.0
        bvn = (
            a
            * math.exp(-0.5 * (bs / as_ + hk))
            * (1.0 - c * (bs - as_) * (1.0 - d * bs / 5.0) / 3.0 + c * d * as_ * as_ / 5.0)
        )
        if hk > -160.0:
            b = math.sqrt(bs)
            bvn -= (
                math.exp(-0.5 * hk)
                * math.sqrt(_TWO_PI)
                * _phi(-b / a)
                * b
                * (1.0 - c * bs * (1.0 - d * bs / 5.0) / 3.0)
            )
        s = 0.0
        for i in range(n):
            xs, rs = tab[0, i], tab[1, i]
            e = -0.5 * (bs / xs + hk)
            if e > -100.0:  # Genz's cut; the first exponent below is <= 0 (bs >= -4 hk)
                s += tab[2, i] * (
                    math.exp(e - hk * xs / (2.0 * (1.0 + rs) ** 2)) / rs
                    - math.exp(e) * (1.0 + c * xs * (1.0 + d * xs))
                )
        bvn = -(bvn + 0.5 * a * s) / _TWO_PI
    if r > 0.0:
        return bvn + _phi(-max(h, k))
    bvn = -bvn
    if k > h:
        if h < 0.0:
            bvn += _phi(k) - _phi(h)
        else:
            bvn += _phi(-h) - _phi(-k)
    return bvn


def nodes(rho: float):
    """Gauss–Legendre nodes and weights for correlation ``rho`` (6, 12 or 20 by ``|rho|``)."""
    r = abs(rho)
    return (_X6, _W6) if r < 0.3 else (_X12, _W12) if r < 0.75 else (_X20, _W20)


@njit(cache=True)
def _cdf(h, k, rho, x, w, out):
    tab = tables(rho, x, w)
    for i in range(h.size):
        out[i] = _upper(-h[i], -k[i], rho, tab)


def bvn_cdf(h, k, rho: float) -> np.ndarray:
    """Standard bivariate normal CDF ``P(X < h, Y < k)`` at correlation ``rho``.

    Parameters
    ----------
    h, k : array_like
        Upper limits (broadcast together), in standard deviations.
    rho : float
        Correlation, in [-1, 1].

    Returns
    -------
    ndarray
        The probabilities, shaped like ``h`` and ``k`` broadcast.

    Examples
    --------
    >>> float(bvn_cdf(0.0, 0.0, 0.5)[()])  # 1/4 + asin(rho) / (2 pi)
    0.3333333333333333
    """
    h, k = np.broadcast_arrays(np.asarray(h, dtype=float), np.asarray(k, dtype=float))
    rho = float(rho)
    if not -1.0 <= rho <= 1.0:
        raise ValueError(f"rho must lie in [-1, 1], got {rho}")
    x, w = nodes(rho)
    out = np.empty(h.size)
    _cdf(np.ascontiguousarray(h).ravel(), np.ascontiguousarray(k).ravel(), rho, x, w, out)
    return out.reshape(h.shape)


# -- the end model -----------------------------------------------------------------------
@njit(cache=True)
def _band(h1, h2, k, rho, root, tab):
    """A band's cover F(h1, k) - F(h2, k) and its derivatives in h1, h2, k and rho."""
    f1 = _upper(-h1, -k, rho, tab)
    f2 = _upper(-h2, -k, rho, tab)
    d_h1 = _pdf(h1) * _phi((k - rho * h1) / root)
    d_h2 = -_pdf(h2) * _phi((k - rho * h2) / root)
    d_k = _pdf(k) * (_phi((h1 - rho * k) / root) - _phi((h2 - rho * k) / root))
    norm = 1.0 / (2.0 * math.pi * root)
    r2 = 2.0 * root * root
    d_rho = norm * (
        math.exp(-(h1 * h1 - 2.0 * rho * h1 * k + k * k) / r2)
        - math.exp(-(h2 * h2 - 2.0 * rho * h2 * k + k * k) / r2)
    )
    return f1 - f2, d_h1, d_h2, d_k, d_rho


@njit(cache=True)
def _end_columns(a, b, da, theta, sigma, kappa, t, db, face_band, x, w, cols, deriv):
    """Fill the model's nonlinear columns and their derivatives, pixel by pixel.

    ``cols[:, 0]`` is the plate's cover (thickness ``t``); with ``face_band > 0`` also
    ``cols[:, 1]`` the glare band on the plate (thickness ``min(face_band, t / 2)``, cut
    by the end face) and ``cols[:, 2:4]`` the two shadow bands beside the face in the
    chamber (``-face_band < b < 0`` and ``-3 face_band < b < -face_band``, cut square at
    the tip). ``deriv[i, j, p]``: the derivative of ``cols[i, j]`` in parameter ``p``.
    """
    st, ct = math.sin(theta), math.cos(theta)
    rho = -ct
    root = st  # sqrt(1 - rho^2) for 0 < theta < pi
    bands = face_band > 0.0
    g = min(face_band, 0.5 * t)
    dg_dt = 0.5 if 0.5 * t < face_band else 0.0
    tab = tables(rho, x, w)
    for i in range(a.size):
        aa = a[i] - da
        bb = b[i] - db
        m = aa * st + bb * ct
        curv = 0.5 * (aa * aa + bb * bb - m * m)
        q = m + kappa * curv
        k = -q / sigma
        dq_da = -(st + kappa * (aa - m * st))  # d/d(da): aa = a - da
        dq_db = -(ct + kappa * (bb - m * ct))
        dq_dth = (aa * ct - bb * st) * (1.0 - kappa * m)
        dk_da, dk_db, dk_dth = -dq_da / sigma, -dq_db / sigma, -dq_dth / sigma
        dk_dkap = -curv / sigma
        dk_ds = -k / sigma
        h1 = bb / sigma
        for j in range(2 if bands else 1):
            thick = t if j == 0 else g
            h2 = (bb - thick) / sigma
            f, d_h1, d_h2, d_k, d_rho = _band(h1, h2, k, rho, root, tab)
            cols[i, j] = f
            deriv[i, j, 0] = d_k * dk_da
            deriv[i, j, 1] = d_k * dk_dth + d_rho * st
            deriv[i, j, 2] = -(d_h1 * h1 + d_h2 * h2) / sigma + d_k * dk_ds
            deriv[i, j, 3] = d_k * dk_dkap
            deriv[i, j, 4] = -d_h2 / sigma * (1.0 if j == 0 else dg_dt)
            deriv[i, j, 5] = -(d_h1 + d_h2) / sigma + d_k * dk_db
        if bands:
            u = -aa / sigma
            along = _phi(u)
            d_along = _pdf(u)  # d along / du; du/d(da) = 1 / sigma, du/dsigma = -u / sigma
            for j in (2, 3):
                lo_b = -face_band if j == 2 else -3.0 * face_band
                hi_b = 0.0 if j == 2 else -face_band
                u1, u2 = (bb - lo_b) / sigma, (bb - hi_b) / sigma
                band = _phi(u1) - _phi(u2)
                p1, p2 = _pdf(u1), _pdf(u2)
                cols[i, j] = along * band
                deriv[i, j, 0] = d_along / sigma * band
                deriv[i, j, 1] = 0.0
                deriv[i, j, 2] = -d_along * u / sigma * band - along * (p1 * u1 - p2 * u2) / sigma
                deriv[i, j, 3] = 0.0
                deriv[i, j, 4] = 0.0
                deriv[i, j, 5] = -along * (p1 - p2) / sigma


def end_columns(a, b, params, *, face_band: float):
    """The end model's nonlinear columns and their derivatives at ``params``.

    Parameters
    ----------
    a, b : ndarray
        Pixel coordinates in the tip's frame (along the inner edge toward the apex,
        across it into the plate), px, 1-D.
    params : sequence of 6 floats
        ``(da, theta, sigma, kappa, t, db)`` (see the module's docstring).
    face_band : float
        Width of the light bands along the face, px; 0 for the plate's cover alone.

    Returns
    -------
    cols : ndarray, shape (n, 1 or 4)
        The plate's cover, then (with bands) the glare band and the two shadow bands.
    deriv : ndarray, shape (n, 1 or 4, 6)
        Their derivatives in each parameter.
    """
    a = np.ascontiguousarray(a, dtype=float)
    b = np.ascontiguousarray(b, dtype=float)
    da, theta, sigma, kappa, t, db = (float(p) for p in params)
    ncol = 4 if face_band > 0 else 1
    cols = np.empty((a.size, ncol))
    deriv = np.empty((a.size, ncol, N_PARAMS))
    x, w = nodes(-math.cos(theta))
    _end_columns(a, b, da, theta, sigma, kappa, t, db, float(face_band), x, w, cols, deriv)
    return cols, deriv
