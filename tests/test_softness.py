"""Softness δ/d: Hertz self-weight deformation and the bubble-model conventions."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.optimize import brentq

from clogkit.analysis.softness import (
    STANDARD_GRAVITY,
    bubble_delta_over_d,
    bubble_delta_over_d_model,
    bubble_delta_over_d_paper,
    effective_modulus,
    hertz_delta_over_d,
    hertz_self_weight_deformation,
    inplane_gravity,
    with_delta_over_d,
)
from clogkit.errors import ParameterError, TableError

HYDROGEL = {"young_modulus": 140e3, "poisson_ratio": 0.27, "diameter": 13.1e-3, "density": 1000.0}


@pytest.mark.parametrize("g0", [9.8, STANDARD_GRAVITY])
def test_hertz_reproduces_the_papers_hydrogel_values(g0):
    assert round(float(hertz_delta_over_d(**HYDROGEL, g0=g0, tilt_deg=90.0)), 4) == 0.0061
    assert round(float(hertz_delta_over_d(**HYDROGEL, g0=g0, tilt_deg=10.0)), 4) == 0.0019


@pytest.mark.parametrize("nu", [0.0, 0.22, 0.3])
def test_hertz_glass_beads_at_20g_are_about_1e_minus_6(nu):
    value = float(hertz_delta_over_d(70e9, nu, 400e-6, 2600.0, g0=20 * STANDARD_GRAVITY))
    assert 0.5e-6 < value < 2e-6


def test_hertz_deformation_balances_the_weight():
    d, rho, g = 13.1e-3, 1000.0, 3.7
    delta = float(hertz_self_weight_deformation(140e3, 0.27, d, rho, g))
    weight = np.pi * d**3 * rho * g / 6.0
    hertz_force = 4.0 / 3.0 * effective_modulus(140e3, 0.27) * np.sqrt(d / 2) * delta**1.5
    assert hertz_force == pytest.approx(weight, rel=1e-12)


@pytest.mark.parametrize(
    ("change", "shown"),
    [
        ({"young_modulus": 140.0}, "E = 140 Pa"),  # Pa given for kPa: δ/d = 0.61
        ({"diameter": 13.1}, "d = 13.1 m"),  # m given for mm: δ/d = 0.61
        ({"young_modulus": 1.0}, "δ/d = 16.4"),
    ],
)
def test_hertz_outside_its_small_deformation_range_is_refused(change, shown):
    with pytest.raises(ParameterError, match="outside Hertz's small-deformation range") as err:
        hertz_delta_over_d(**{**HYDROGEL, **change})
    assert shown in str(err.value)
    # the limit is δ/d = 0.1 itself: E just stiff enough passes, just too soft does not
    e_limit = 140e3 * (float(hertz_delta_over_d(**HYDROGEL)) / 0.1) ** 1.5
    assert float(hertz_delta_over_d(**{**HYDROGEL, "young_modulus": 1.001 * e_limit})) < 0.1
    with pytest.raises(ParameterError):
        hertz_delta_over_d(**{**HYDROGEL, "young_modulus": 0.999 * e_limit})


def test_hertz_scaling_laws():
    base = float(hertz_delta_over_d(**HYDROGEL, tilt_deg=90.0))
    # δ ∝ g^(2/3): tilt enters as (sin θ)^(2/3).
    tilted = float(hertz_delta_over_d(**HYDROGEL, tilt_deg=30.0))
    assert tilted / base == pytest.approx(0.5 ** (2 / 3), rel=1e-12)
    # δ/d ∝ d^(2/3) and ∝ E*^(-2/3).
    bigger = float(hertz_delta_over_d(**{**HYDROGEL, "diameter": 8 * 13.1e-3}))
    assert bigger / base == pytest.approx(4.0, rel=1e-12)
    stiffer = float(hertz_delta_over_d(**{**HYDROGEL, "young_modulus": 8 * 140e3}))
    assert stiffer / base == pytest.approx(0.25, rel=1e-12)


def test_inplane_gravity_and_tilt_range():
    assert inplane_gravity(9.8, 90.0) == pytest.approx(9.8)
    assert inplane_gravity(9.8, 30.0) == pytest.approx(4.9)
    for bad in (0.0, -5.0, 95.0):
        with pytest.raises(ParameterError, match="tilt"):
            inplane_gravity(9.8, bad)
    with pytest.raises(ParameterError, match="Poisson"):
        effective_modulus(1e5, 0.7)


def test_bubble_paper_convention():
    assert bubble_delta_over_d_paper(0.01) == pytest.approx(0.02)
    assert bubble_delta_over_d(np.array([1e-4, 1e-1]), convention="paper") == pytest.approx(
        [2e-4, 0.2]
    )


@pytest.mark.parametrize("g_over_f0", [1e-4, 1e-2, 1e-1, 0.5])
def test_bubble_model_convention_is_the_wall_force_balance(g_over_f0):
    # One droplet, R = 1, rho = 1, F0 = 1, at rest on a flat wall: F0 (1/h - 1/R) = rho g R^2.
    h = brentq(lambda h: (1.0 / h - 1.0) - g_over_f0, 1e-6, 1.0)
    assert float(bubble_delta_over_d_model(g_over_f0)) == pytest.approx((1.0 - h) / 2.0, rel=1e-10)


def test_the_two_bubble_conventions_differ_by_four_for_small_g():
    ratio = bubble_delta_over_d(1e-6, convention="paper") / bubble_delta_over_d(
        1e-6, convention="model"
    )
    assert ratio == pytest.approx(4.0, rel=1e-5)
    with pytest.raises(ParameterError, match="convention"):
        bubble_delta_over_d(0.1, convention="other")
    with pytest.raises(ParameterError, match="g/F0"):
        bubble_delta_over_d(-0.1)


def test_with_delta_over_d_for_simulations_and_experiments():
    sims = pd.DataFrame({"g_over_f0": [0.1, 0.01], "a": [0.87, 1.83], "b": [0.01, 0.1]})
    paper = with_delta_over_d(sims, kind="simulation", convention="paper")
    model = with_delta_over_d(sims, kind="simulation", convention="model")
    assert paper["delta_over_d"].tolist() == pytest.approx([0.2, 0.02])
    assert model["delta_over_d"].tolist() == pytest.approx([0.1 / 2.2, 0.01 / 2.02])
    assert paper["softness"].iloc[0].startswith("paper's convention")
    exps = pd.DataFrame({"delta_over_d": [0.006], "a": [1.76]})
    assert with_delta_over_d(exps, kind="experiment")["delta_over_d"].tolist() == [0.006]
    with pytest.raises(TableError, match="no delta_over_d column"):
        with_delta_over_d(pd.DataFrame({"a": [1.0]}), kind="experiment", name="hydro.csv")
    with pytest.raises(TableError, match="no g_over_f0 or delta_over_d"):
        with_delta_over_d(pd.DataFrame({"a": [1.0]}), kind="simulation")
