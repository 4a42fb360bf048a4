"""The standard bivariate normal CDF as a numba kernel (the exit-tip model's blur).

Genz's method (A. Genz, "Numerical computation of rectangular bivariate and trivariate
normal and t probabilities", Statistics and Computing 14, 251–260, 2004; the BVNU routine
of his TVPACK): for ``|rho| < 0.925`` Gauss–Legendre quadrature of Plackett's integral over
``asin(rho)``, above it the Drezner–Wesolowsky expansion about ``|rho| = 1`` with its
remainder integrated by quadrature. 6, 12 or 20 nodes by ``|rho|``; absolute error below
1e-15 (against Owen's T in the tests).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_TWO_PI = 2.0 * math.pi

# Gauss–Legendre nodes and weights on [-1, 1]: 6 (|rho| < 0.3), 12 (< 0.75), 20 points
_NODES = tuple(np.polynomial.legendre.leggauss(n) for n in (6, 12, 20))
_X6, _W6 = _NODES[0]
_X12, _W12 = _NODES[1]
_X20, _W20 = _NODES[2]


@njit(cache=True, inline="always")
def _phi(x):
    """Standard normal CDF."""
    return 0.5 * math.erfc(-x / math.sqrt(2.0))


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
