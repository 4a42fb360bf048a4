"""Numba kernels of the exit-tip model: a plate's blurred end and its derivatives.

The model and its use are in :mod:`clogkit.vision.hopper_fit` (:func:`plate_end_cover`,
``_fit_tip_model``); this module holds the per-pixel arithmetic only. A plate's end, seen
through an isotropic Gaussian blur, is a difference of two standard bivariate normal
probabilities (:mod:`clogkit.vision.bvn`); their partial derivatives are closed forms,

    dF/dh = phi(h) Phi((k - rho h) / sqrt(1 - rho^2)),
    dF/drho = phi2(h, k; rho),

so the tip fit gets its Jacobian exactly instead of by finite differences.

Parameter order of the derivatives (the last axis of ``deriv``): the tip's shift along
the inner edge ``da``, the end's interior angle ``theta`` (rad), the blur ``sigma`` (px),
the end face's curvature ``kappa`` (1/px), the plate's thickness ``t`` (px) and the inner
face's offset across the edge ``db`` (px).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from clogkit.vision.bvn import _upper, nodes, tables

_SQRT2 = math.sqrt(2.0)
_INV_SQRT_2PI = 1.0 / math.sqrt(2.0 * math.pi)

#: Number of parameters of the end model (the last axis of ``deriv``).
N_PARAMS = 6


@njit(cache=True, inline="always")
def _phi(x):
    return 0.5 * math.erfc(-x / _SQRT2)


@njit(cache=True, inline="always")
def _pdf(x):
    return _INV_SQRT_2PI * math.exp(-0.5 * x * x)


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
