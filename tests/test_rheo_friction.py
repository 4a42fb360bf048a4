"""Friction coefficient on synthetic torque records with a static peak."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest

from clogkit.errors import FitError, InputError, ParameterError
from clogkit.rheo.friction import fit_friction, fit_friction_table
from clogkit.rheo.synthetic import friction_record


def sliding_torque(mu_contact, total_force, radius, patch_radius=5e-4):
    """Torque on the top plate from Coulomb friction over two Hertz contact patches.

    Built from the contact mechanics, not from the formula under test: each of the two
    particles (centres at ``radius`` from the axis, on opposite sides) carries half the
    instrument's normal force over a Hertz patch of radius ``a``, pressure
    ``p(rho) = 3 N1 / (2 pi a^2) sqrt(1 - rho^2/a^2)``. Sliding is azimuthal, so the
    traction ``mu p`` at a point at distance ``s`` from the axis has torque ``mu p s``;
    the torque is its integral over both patches (``s^2 = R^2 + rho^2 + 2 R rho cos t``).
    """
    from scipy.integrate import dblquad

    n1 = 0.5 * total_force
    a = patch_radius
    p0 = 3.0 * n1 / (2.0 * np.pi * a**2)

    def integrand(theta, rho):
        pressure = p0 * np.sqrt(max(0.0, 1.0 - (rho / a) ** 2))
        arm = np.sqrt(radius**2 + rho**2 + 2.0 * radius * rho * np.cos(theta))
        return mu_contact * pressure * arm * rho

    one, _ = dblquad(integrand, 0.0, a, 0.0, 2.0 * np.pi, epsabs=0.0, epsrel=1e-10)
    return 2.0 * one


def traction_record(mu_contact, *, radius, force, static=None, noise=0.0, seed=0, n=1200):
    """A record whose torque is :func:`sliding_torque` of a per-contact coefficient history:
    a linear rise to a static peak at t = 5 s, then decay (3 s) to ``mu_contact``."""
    time = np.linspace(0.0, 120.0, n)
    static = 3.0 * mu_contact if static is None else static
    history = np.where(
        time <= 5.0,
        static * time / 5.0,
        mu_contact + (static - mu_contact) * np.exp(-(time - 5.0) / 3.0),
    )
    per_unit_mu = sliding_torque(1.0, force, radius)  # the torque is linear in mu
    torque = history * per_unit_mu
    if noise:
        torque = torque + np.random.default_rng(seed).normal(0.0, noise, n)
    return pd.DataFrame({"time": time, "normal_force": np.full(n, force), "torque": torque})


def test_torque_from_contact_tractions_gives_the_papers_mu_and_excludes_the_peak():
    # Per-contact coefficient 0.012 with the instrument's total force: the paper's
    # mu = tau / (2 N R) is half of it (module docstring), up to the finite size of the
    # contact patches (a/R = 1/30: a correction of order (a/R)^2).
    record = traction_record(0.012, radius=0.015, force=1.5, static=0.04)
    fit = fit_friction_table(record, radius=0.015)
    # Steady once the excess 0.028 exp(-(t - 5)/3) is within 1 % of 0.012: t > 5 + 3 ln(233).
    assert fit.t_start == pytest.approx(5 + 3 * np.log(0.028 / 0.00012), abs=0.5)
    assert fit.mu == pytest.approx(0.006, rel=1e-3)
    # The sharp peak falls between samples 0.1 s apart: its sampled top is ~2 % lower.
    assert fit.static_mu == pytest.approx(0.02, rel=0.03)
    assert fit.normal_force == pytest.approx(1.5)
    # A stiffer contact (smaller patch) gives the same mu: the arm is the axis distance.
    small = sliding_torque(0.012, 1.5, 0.015, patch_radius=1e-5)
    assert small == pytest.approx(record["torque"].iloc[-1], rel=1e-3)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_noisy_record_mean_and_spread(sign):
    noise, force, radius = 5e-6, 2.0, 0.02
    record = traction_record(0.012, radius=radius, force=force, noise=noise, seed=11)
    record["torque"] *= sign  # reversed rotation
    record["normal_force"] *= sign  # compression written as negative force
    fit = fit_friction_table(record, radius=radius)
    assert fit.mu == pytest.approx(0.006, rel=0.01)
    # mu is proportional to the torque, so its relative spread is the torque's
    steady_torque = sliding_torque(0.012, force, radius)
    assert fit.mu_sd / fit.mu == pytest.approx(noise / steady_torque, rel=0.15)
    assert fit.t_start > 5.0
    assert fit.static_mu == pytest.approx(0.018, rel=0.05)
    assert fit.mu_sem == pytest.approx(fit.mu_sd / np.sqrt(fit.n_points))


def test_unloaded_points_excluded_and_manual_start():
    record = traction_record(0.02, radius=0.01, force=1.0, n=600)
    record.loc[record.index[-50:], "normal_force"] = 0.0  # plate lifted at the end
    fit = fit_friction_table(record, radius=0.01, steady_start=40.0)
    assert fit.t_start >= 40.0
    assert fit.t_end < record["time"].iloc[-50]
    assert fit.mu == pytest.approx(0.01, rel=1e-3)


def test_errors():
    t = np.linspace(0, 1, 8)
    with pytest.raises(FitError, match=r"rec\.txt: no steady sliding part"):
        fit_friction(t, np.ones(8), np.ones(8), radius=0.01, source="rec.txt")
    with pytest.raises(FitError, match="no normal force"):
        fit_friction(np.arange(50.0), np.ones(50), np.zeros(50), radius=0.01)
    with pytest.raises(InputError, match="all NaN"):
        fit_friction(t, np.full(8, np.nan), np.ones(8), radius=0.01)
    with pytest.raises(ParameterError, match="radius"):
        fit_friction(t, np.ones(8), np.ones(8), radius=0.0)


def test_dict_and_plot():
    fit = fit_friction_table(
        friction_record(mu=0.006, radius=0.02, seed=1, torque_noise=2e-6), radius=0.02
    )
    assert set(fit.to_dict()) >= {"file", "mu", "mu_sd", "n_points", "radius"}
    ax = fit.plot()
    assert ax.get_ylabel() == "μ"
    plt.close(ax.figure)
