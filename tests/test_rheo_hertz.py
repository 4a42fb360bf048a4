"""Hertz fits against exact and noisy synthetic curves, with analytic checks."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest

from clogkit.errors import FitError, InputError, ParameterError
from clogkit.rheo.hertz import (
    compression_curve,
    effective_modulus,
    fit_hertz,
    fit_hertz_table,
    hertz_force,
    hertz_plateau,
    hertz_prefactor,
)
from clogkit.rheo.plots import plot_hertz_fit, plot_plateau
from clogkit.rheo.synthetic import hertz_curve

# The paper's hydrogel sphere.
D, E_TRUE, NU = 13.1e-3, 140e3, 0.27


def test_force_laws_match_the_written_formulas():
    W = 0.8e-3
    e_star = E_TRUE / (1 - NU**2)
    assert effective_modulus(E_TRUE, NU) == pytest.approx(e_star)
    two = hertz_force(W, E=E_TRUE, nu=NU, geometry="two-plates", diameter=D)
    assert two == pytest.approx(e_star * math.sqrt(D) * W**1.5 / 3, rel=1e-12)
    # Two plates = two contacts of radius D/2, each indented W/2.
    one_contact = 4 / 3 * e_star * math.sqrt(D / 2) * (W / 2) ** 1.5
    assert two == pytest.approx(one_contact, rel=1e-12)
    flat = hertz_force(W, E=E_TRUE, nu=NU, geometry="sphere-on-flat", diameter=D)
    assert flat == pytest.approx(4 / 3 * e_star * math.sqrt(D / 2) * W**1.5, rel=1e-12)
    assert hertz_force(-1e-3, E=E_TRUE, nu=NU, diameter=D, baseline=0.1) == 0.1


@pytest.mark.parametrize("geometry", ["two-plates", "sphere-on-flat"])
@pytest.mark.parametrize("force_sign", [1.0, -1.0])
def test_exact_curve_recovers_E_contact_and_baseline(geometry, force_sign):
    # Contact 0.17 mm above the nominal diameter (an unknown gap offset), an untared
    # baseline, compression reported with either sign, and the unloading branch present.
    curve = hertz_curve(
        E=E_TRUE,
        nu=NU,
        diameter=D,
        geometry=geometry,
        contact_gap=D + 0.17e-3,
        baseline=0.023,
        force_sign=force_sign,
        unloading=True,
        n_points=300,
    )
    fit = fit_hertz_table(curve, nu=NU, geometry=geometry, diameter=D)
    assert fit.E == pytest.approx(E_TRUE, rel=1e-3)
    assert fit.contact_gap == pytest.approx(D + 0.17e-3, abs=1e-7)
    assert fit.baseline == pytest.approx(0.023, abs=1e-6)
    assert fit.n_points == 300  # loading branch only
    assert fit.rms_residual < 1e-9


def test_exact_curve_sphere_on_flat_given_as_radius():
    R = 2e-3
    curve = hertz_curve(
        E=20e3, nu=0.5, radius=R, geometry="sphere-on-flat", max_travel=0.2e-3, baseline=-0.004
    )
    fit = fit_hertz_table(curve, nu=0.5, geometry="sphere-on-flat", radius=R)
    assert fit.E == pytest.approx(20e3, rel=1e-3)
    assert fit.diameter == pytest.approx(2 * R)


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_paper_particle_with_5mN_noise_within_3_percent(seed):
    curve = hertz_curve(
        E=E_TRUE,
        nu=NU,
        diameter=D,
        max_travel=1.2e-3,
        n_points=1000,
        noise=5e-3,
        contact_gap=D + 0.05e-3,
        baseline=0.01,
        seed=seed,
    )
    fit = fit_hertz_table(curve, nu=NU, diameter=D)
    assert fit.E == pytest.approx(E_TRUE, rel=0.03)
    assert abs(fit.E - E_TRUE) < 5 * fit.E_err
    assert fit.rms_residual == pytest.approx(5e-3, rel=0.1)
    assert fit.contact_gap == pytest.approx(D + 0.05e-3, abs=0.05e-3)


def test_standard_error_matches_the_scatter_over_seeds():
    fits = [
        fit_hertz_table(
            hertz_curve(E=E_TRUE, nu=NU, diameter=D, n_points=300, noise=5e-3, seed=s),
            nu=NU,
            diameter=D,
        )
        for s in range(12)
    ]
    scatter = np.std([f.E for f in fits], ddof=1)
    typical_error = np.mean([f.E_err for f in fits])
    assert 0.5 < scatter / typical_error < 2.0


def test_one_contact_law_on_two_plate_data_is_off_by_two_to_minus_three_halves():
    curve = hertz_curve(E=E_TRUE, nu=NU, diameter=D, geometry="two-plates", baseline=0.002)
    right = fit_hertz_table(curve, nu=NU, geometry="two-plates", diameter=D)
    wrong = fit_hertz_table(curve, nu=NU, geometry="sphere-on-flat", radius=D / 2)
    assert wrong.E / right.E == pytest.approx(2**-1.5, rel=1e-9)
    assert hertz_prefactor(nu=NU, geometry="two-plates", diameter=D) / hertz_prefactor(
        nu=NU, geometry="sphere-on-flat", diameter=D
    ) == pytest.approx(2**-1.5, rel=1e-12)


def test_strain_and_force_caps_limit_the_fit_range():
    curve = hertz_curve(E=E_TRUE, nu=NU, diameter=D, max_travel=1.2e-3, n_points=500)
    full = fit_hertz_table(curve, nu=NU, diameter=D)
    capped = fit_hertz_table(curve, nu=NU, diameter=D, max_strain=0.04)
    assert capped.max_strain <= 0.04 < full.max_strain
    assert capped.E == pytest.approx(E_TRUE, rel=1e-3)
    assert capped.n_points < full.n_points
    by_force = fit_hertz_table(curve, nu=NU, diameter=D, max_force=0.05)
    assert by_force.max_force <= 0.05
    assert by_force.E == pytest.approx(E_TRUE, rel=1e-3)


def test_plateau_is_flat_for_a_hertz_material_and_drifts_for_a_stiffening_one():
    curve = hertz_curve(E=E_TRUE, nu=NU, diameter=D, max_travel=1.5e-3, n_points=400)
    travel, force, _gap0 = compression_curve(curve)
    flat = hertz_plateau(travel, force, nu=NU, diameter=D)
    assert len(flat) == 8
    np.testing.assert_allclose(flat["E"], E_TRUE, rtol=1e-3)
    assert flat["max_strain"].is_monotonic_increasing
    # Extra stiffening at large strain (a cubic term) shows as E rising with the cap.
    depth = np.clip(travel - 0.3e-3, 0, None)
    stiffening = force + 2e7 * depth**3  # 20 % of the Hertz force at the deepest point
    drift = hertz_plateau(travel, stiffening, nu=NU, diameter=D)
    assert drift["E"].iloc[-1] > 1.02 * drift["E"].iloc[0]


def test_compression_curve_from_displacement_and_negative_force():
    table = pd.DataFrame(
        {
            "displacement": -np.linspace(0, 1e-3, 50),
            "normal_force": -hertz_force(
                np.linspace(0, 1e-3, 50), E=E_TRUE, nu=NU, diameter=D, contact_point=0.2e-3
            ),
        }
    )
    travel, force, gap0 = compression_curve(table)
    assert gap0 is None
    assert travel[-1] == pytest.approx(1e-3) and force[-1] > 0
    fit = fit_hertz_table(table, nu=NU, diameter=D)
    assert fit.E == pytest.approx(E_TRUE, rel=1e-3)
    assert fit.contact_point == pytest.approx(0.2e-3, abs=1e-8)


def test_curve_that_never_makes_contact_is_a_fit_error():
    gap = np.linspace(14e-3, 13.5e-3, 200)
    flat = pd.DataFrame({"gap": gap, "normal_force": np.full(200, 0.01)})
    flat.attrs["source"] = "flat.csv"
    with pytest.raises(FitError, match=r"flat\.csv: the force never rises"):
        fit_hertz_table(flat, nu=NU, diameter=D)
    rng = np.random.default_rng(5)
    noisy = flat.assign(normal_force=0.01 + rng.normal(0, 5e-3, 200))
    with pytest.raises(FitError, match="never makes contact"):
        fit_hertz_table(noisy, nu=NU, diameter=D)


def test_all_nan_force_and_too_few_points():
    table = pd.DataFrame({"gap": np.linspace(14e-3, 13e-3, 20), "normal_force": np.nan})
    table.attrs["source"] = "nan.csv"
    with pytest.raises(InputError, match=r"nan\.csv: .*all NaN"):
        fit_hertz_table(table, nu=NU, diameter=D)
    with pytest.raises(FitError, match="only 4 points"):
        fit_hertz(np.arange(4.0), np.arange(4.0), nu=NU, diameter=D)


def test_fit_that_does_not_converge_is_a_fit_error():
    curve = hertz_curve(E=E_TRUE, nu=NU, diameter=D, noise=5e-3, seed=9)
    curve.attrs["source"] = "sphere9.txt"
    # The force cap moves the fit range, which moves the baseline: it needs more than one
    # round to settle.
    with pytest.raises(FitError, match=r"sphere9\.txt: Hertz fit did not converge"):
        fit_hertz_table(curve, nu=NU, diameter=D, max_force=0.05, max_iterations=1)
    settled = fit_hertz_table(curve, nu=NU, diameter=D, max_force=0.05)
    assert (settled.force - settled.baseline).max() <= 0.05 + 1e-9


def test_bad_parameters():
    x, f = np.linspace(0, 1e-3, 20), np.linspace(0, 1, 20)
    with pytest.raises(ParameterError, match="exactly one of diameter or radius"):
        fit_hertz(x, f, nu=NU)
    with pytest.raises(ParameterError, match="unknown geometry"):
        fit_hertz(x, f, nu=NU, diameter=D, geometry="three-plates")
    with pytest.raises(ParameterError, match="Poisson ratio"):
        fit_hertz(x, f, nu=0.7, diameter=D)


def test_result_dict_and_plots():
    fit = fit_hertz_table(
        hertz_curve(E=E_TRUE, nu=NU, diameter=D, noise=2e-3, seed=1), nu=NU, diameter=D
    )
    record = fit.to_dict()
    for key in (
        "file",
        "E",
        "E_err",
        "contact_point",
        "n_points",
        "max_strain",
        "rms_residual",
        "geometry",
        "nu",
        "diameter",
    ):
        assert key in record
    assert record["geometry"] == "two-plates"
    assert len(fit.residuals) == fit.n_points
    np.testing.assert_allclose(fit.residuals, fit.force - fit.model(fit.travel))
    ax = fit.plot()
    assert len(ax.figure.axes) == 2  # data + fit above, residuals below
    assert len(ax.lines) >= 2
    plt.close(ax.figure)
    fig, own = plt.subplots()
    assert plot_hertz_fit(fit, ax=own) is own
    assert len(own.child_axes) == 1  # residual inset
    plt.close(fig)
    travel, force, _ = compression_curve(hertz_curve(E=E_TRUE, nu=NU, diameter=D))
    ax = plot_plateau(hertz_plateau(travel, force, nu=NU, diameter=D))
    assert ax.get_ylabel() == "E (kPa)"
    plt.close(ax.figure)


def test_a_diameter_the_contact_gap_contradicts_is_refused():
    """Two plates first touch a sphere at a gap equal to its diameter. A radius given for
    the diameter (factor 2) or a wrong unit is refused, naming both lengths, instead of
    returning a modulus off by 2**1.5 or more; the gap-zero offset and a batch's size
    spread (here 8 %) are accepted."""
    table = hertz_curve(E=E_TRUE, nu=NU, diameter=D, seed=3, contact_gap=D + 0.2e-3)
    travel, force, gap0 = compression_curve(table)
    for wrong in (2 * D, D / 2, D * 1e-3):
        with pytest.raises(ParameterError, match=r"^diameter .* disagrees .* gap of 13\.3 mm"):
            fit_hertz(travel, force, nu=NU, diameter=wrong, reference_gap=gap0)
    with pytest.raises(ParameterError, match="disagrees"):
        fit_hertz_table(table, nu=NU, radius=D)
    near = fit_hertz(travel, force, nu=NU, diameter=1.08 * D, reference_gap=gap0)
    assert near.contact_gap == pytest.approx(D + 0.2e-3, abs=0.05e-3)
    # without a gap column (travel only) there is nothing to compare
    fit_hertz(travel, force, nu=NU, diameter=2 * D)
