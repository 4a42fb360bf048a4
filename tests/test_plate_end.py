"""The exit-tip model's kernels: the bivariate normal CDF and the end model's derivatives."""

import math

import numpy as np
import pytest

from clogkit.vision.plate_end import N_PARAMS, bvn_cdf, end_columns


def _owen(h, k, rho):
    """P(X < h, Y < k) by Owen's T function (an independent closed form)."""
    from scipy.special import ndtr, owens_t

    h = np.where(h == 0.0, 1e-300, h)
    k = np.where(k == 0.0, 1e-300, k)
    root = math.sqrt(1.0 - rho * rho)
    beta = np.where(h * k < 0.0, 0.5, 0.0)
    return (
        0.5 * ndtr(h)
        + 0.5 * ndtr(k)
        - owens_t(h, (k - rho * h) / (h * root))
        - owens_t(k, (h - rho * k) / (k * root))
        - beta
    )


# every branch of Genz's method: 6, 12 and 20 nodes, and the expansion above |rho| 0.925
RHOS = [-0.999, -0.95, -0.93, -0.9, -0.6, -0.2, 0.0, 0.25, 0.5, 0.8, 0.93, 0.99]


@pytest.mark.parametrize("rho", RHOS)
def test_bvn_cdf_matches_owens_t(rho):
    rng = np.random.default_rng(int(1000 * (rho + 1)))
    h, k = rng.normal(0, 3, 4000), rng.normal(0, 3, 4000)
    assert np.max(np.abs(bvn_cdf(h, k, rho) - _owen(h, k, rho))) < 1e-13


def test_bvn_cdf_closed_forms_and_far_tails():
    # at the origin: 1/4 + asin(rho) / (2 pi); independent: the product of the margins
    for rho in (-0.97, -0.5, 0.3, 0.96):
        assert bvn_cdf(0.0, 0.0, rho)[()] == pytest.approx(0.25 + math.asin(rho) / (2 * math.pi))
    from scipy.special import ndtr

    h, k = np.array([-1.3, 0.4, 2.0]), np.array([0.7, -0.2, 1.1])
    assert np.allclose(bvn_cdf(h, k, 0.0), ndtr(h) * ndtr(k), atol=1e-15, rtol=0)
    # far limits (a plate end far outside the window): finite, 0 or the other margin
    far = bvn_cdf([-3e6, 3e6, 3e6], [0.5, -0.5, 3e6], -0.95)
    assert np.allclose(far, [0.0, ndtr(-0.5), 1.0], atol=1e-15, rtol=0)
    with pytest.raises(ValueError, match="rho"):
        bvn_cdf(0.0, 0.0, 1.5)


def _columns_reference(a, b, p, band):
    """The end model's columns from Owen's T, as numpy expressions."""
    from scipy.special import ndtr

    da, theta, sigma, kappa, t, db = p
    aa, bb = a - da, b - db
    st, ct = math.sin(theta), math.cos(theta)
    m = aa * st + bb * ct
    k = -(m + 0.5 * kappa * (aa * aa + bb * bb - m * m)) / sigma

    def cover(thick):
        return _owen(bb / sigma, k, -ct) - _owen((bb - thick) / sigma, k, -ct)

    cols = [cover(t), cover(min(band, 0.5 * t))]
    along = ndtr(-aa / sigma)
    for lo, hi in ((-band, 0.0), (-3 * band, -band)):
        cols.append(along * (ndtr((bb - lo) / sigma) - ndtr((bb - hi) / sigma)))
    return np.column_stack(cols)


PARAMS = [
    (0.3, 1.2, 1.1, 0.02, 3.0, 0.4),  # a drawn line, 12 nodes
    (-1.0, math.radians(150), 0.7, -0.05, 1e6, 0.0),  # a plate (no outer face), 12 nodes
    (0.5, math.radians(20), 2.0, 0.06, 2.5, -0.3),  # a sharp bevel: |rho| > 0.925
    (0.0, math.pi / 2, 1.0, 0.0, 5.0, 0.0),  # a square end: rho = 0
    (0.2, math.radians(170), 1.3, 0.03, 6.0, 0.1),
]


@pytest.mark.parametrize("p", PARAMS)
def test_end_columns_and_their_exact_derivatives(p):
    rng = np.random.default_rng(7)
    a, b = rng.uniform(-8, 8, 300), rng.uniform(-8, 8, 300)
    cols, deriv = end_columns(a, b, p, face_band=2.0)
    assert deriv.shape == (300, 4, N_PARAMS)
    assert np.max(np.abs(cols - _columns_reference(a, b, p, 2.0))) < 1e-12
    for j in range(N_PARAMS):
        step = 1e-6 * max(1.0, abs(p[j]))
        up, down = list(p), list(p)
        up[j] += step
        down[j] -= step
        fd = (_columns_reference(a, b, up, 2.0) - _columns_reference(a, b, down, 2.0)) / (2 * step)
        scale = max(1.0, float(np.abs(fd).max()))
        assert np.max(np.abs(deriv[:, :, j] - fd)) < 1e-8 * scale, f"parameter {j}"


def test_cover_alone_without_face_bands():
    rng = np.random.default_rng(3)
    a, b = rng.uniform(-8, 8, 50), rng.uniform(-8, 8, 50)
    p = PARAMS[0]
    cols, deriv = end_columns(a, b, p, face_band=0.0)
    assert cols.shape == (50, 1) and deriv.shape == (50, 1, N_PARAMS)
    assert np.allclose(cols[:, 0], _columns_reference(a, b, p, 2.0)[:, 0], atol=1e-12, rtol=0)
