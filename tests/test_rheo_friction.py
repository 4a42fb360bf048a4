"""Friction coefficient on synthetic torque records with a static peak."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest

from clogkit.errors import FitError, InputError, ParameterError
from clogkit.rheo.friction import fit_friction, fit_friction_table
from clogkit.rheo.synthetic import friction_record


def test_exact_record_gives_mu_and_excludes_the_static_peak():
    record = friction_record(
        mu=0.006,
        static_mu=0.02,
        radius=0.015,
        normal_force=1.5,
        peak_time=5.0,
        relaxation_time=3.0,
    )
    fit = fit_friction_table(record, radius=0.015)
    # Steady once the excess 0.014 exp(-(t - 5)/3) is within 1 % of 0.006: t > 5 + 3 ln(233).
    assert fit.t_start == pytest.approx(5 + 3 * np.log(0.014 / 0.00006), abs=0.5)
    assert fit.mu == pytest.approx(0.006, rel=2e-3)
    # The sharp peak falls between samples 0.1 s apart: its sampled top is ~2 % lower.
    assert fit.static_mu == pytest.approx(0.02, rel=0.03)
    assert fit.normal_force == pytest.approx(1.5)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_noisy_record_mean_and_spread(sign):
    torque_noise, force, radius = 5e-6, 2.0, 0.02
    record = friction_record(
        mu=0.006,
        radius=radius,
        normal_force=force,
        torque_noise=torque_noise,
        force_sign=sign,
        seed=11,
    )
    record["torque"] *= sign  # reversed rotation
    fit = fit_friction_table(record, radius=radius)
    assert fit.mu == pytest.approx(0.006, rel=0.01)
    assert fit.mu_sd == pytest.approx(torque_noise / (2 * force * radius), rel=0.15)
    assert fit.t_start > 5.0
    assert fit.static_mu == pytest.approx(0.018, rel=0.05)
    assert fit.mu_sem == pytest.approx(fit.mu_sd / np.sqrt(fit.n_points))


def test_unloaded_points_excluded_and_manual_start():
    record = friction_record(mu=0.01, radius=0.01, n_points=600, seed=0)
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
