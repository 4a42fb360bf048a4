"""Figures: each function draws what it is given on the Axes it returns."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from matplotlib.collections import LineCollection, PatchCollection

from clogkit.analysis.pclog import pclog_from_counts
from clogkit.analysis.plots import (
    plot_collapse,
    plot_contact_forces,
    plot_pclog,
    plot_speeds,
)
from clogkit.errors import TableError
from clogkit.hopper import Hopper


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _two_series():
    counts = pd.DataFrame(
        {
            "g_over_f0": [0.01] * 3 + [0.001] * 3,
            "w_over_d": [1.5, 1.8, 2.1, 2.2, 2.5, 2.8],
            "n_trials": [20] * 6,
            "n_clogged": [19, 10, 1, 18, 9, 2],
        }
    )
    table = pclog_from_counts(counts, by=["g_over_f0"])
    fits = pd.DataFrame(
        {"g_over_f0": [0.01, 0.001], "a": [1.8, 2.5], "b": [0.1, 0.12], "method": ["ls", "ls"]}
    )
    return table, fits


def test_plot_pclog_draws_each_series_and_its_fit():
    table, fits = _two_series()
    _fig, ax = plt.subplots()
    out = plot_pclog(table, fits, by=["g_over_f0"], ax=ax)
    assert out is ax
    assert len(ax.containers) == 2  # one errorbar set per series
    curves = [line for line in ax.get_lines() if len(line.get_xdata()) == 400]
    assert len(curves) == 2
    # Each curve passes P = 1/2 at its own centre.
    for curve, a in zip(curves, (2.5, 1.8)):  # series sorted by g_over_f0
        x, y = curve.get_xdata(), curve.get_ydata()
        assert np.interp(0.5, y[::-1], x[::-1]) == pytest.approx(a, abs=0.01)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "g/F0 = 0.01" in labels and "g/F0 = 0.001" in labels


def test_plot_pclog_poisson_bars_are_sqrt_n_over_n():
    table, _ = _two_series()
    ax = plot_pclog(table, errors="poisson", by=["g_over_f0"])
    bars = ax.containers[0].lines[2][0].get_segments()
    heights = np.array([seg[1, 1] - seg[0, 1] for seg in bars])
    sub = table[table["g_over_f0"] == 0.001]
    assert heights == pytest.approx(2 * np.sqrt(sub["n_clogged"].to_numpy()) / 20)
    assert "Poisson" in ax.get_title()


def test_plot_collapse_markers_bars_and_hard_disk_line():
    experiments = pd.DataFrame(
        {"delta_over_d": [0.006, 0.002], "a": [1.76, 2.37], "a_lo": [1.7, 2.3], "a_hi": [1.8, 2.5]}
    )
    simulations = pd.DataFrame(
        {
            "delta_over_d": [0.2, 0.0002],
            "a": [0.87, 3.0],
            "a_lo": [0.86, 2.9],
            "a_hi": [0.88, np.inf],
        }
    )
    ax = plot_collapse(experiments, simulations, note="paper's convention")
    assert ax.get_xscale() == "log"
    markers = [c.lines[0].get_marker() for c in ax.containers]
    assert markers == ["^", "o"]
    exp_bars = ax.containers[0].lines[2][0].get_segments()
    assert [seg[1, 1] - seg[0, 1] for seg in exp_bars] == pytest.approx([0.1, 0.2])
    sim_bars = ax.containers[1].lines[2][0].get_segments()
    # An open-ended limit draws no bar on that side.
    assert [seg[1, 1] - seg[0, 1] for seg in sim_bars] == pytest.approx([0.02, 0.1])
    hlines = [line for line in ax.get_lines() if np.allclose(line.get_ydata(), 3.7)]
    assert len(hlines) == 1
    with pytest.raises(TableError, match="nothing to plot"):
        plot_collapse(None, None)
    with pytest.raises(TableError, match="delta_over_d"):
        plot_collapse(pd.DataFrame({"a": [1.0]}), None)


def test_plot_speeds_log_axis_and_masking():
    speeds = pd.DataFrame(
        {
            "t": [0.0, 1.0, 2.0, 3.0],
            "max_speed": [1e-2, 5e-3, 0.0, 1e-12],
            "mean_speed": [5e-3, 1e-3, 1e-9, 1e-13],
            "n_left": [10, 8, 8, 8],
        }
    )
    ax = plot_speeds(speeds, clog_speed=1e-12)
    assert ax.get_yscale() == "log"
    max_line = ax.get_lines()[0]
    assert np.isnan(max_line.get_ydata()[2])
    assert max_line.get_ydata()[3] == 1e-12
    assert len(ax.figure.axes) == 2  # the n_left twin axis


def _arch_state():
    hopper = Hopper(exit_width=3.0, wall_angle_deg=34.0, funnel_height=10.0)
    final = pd.DataFrame(
        {
            "particle": [0, 1, 2, 3, 4],
            "x": [-1.4, 0.0, 1.4, 0.0, 0.0],
            "y": [0.5, 1.2, 0.5, 3.0, -5.0],
            "r": [1.0, 1.0, 1.0, 1.0, 1.0],
            "vx": 0.0,
            "vy": 0.0,
            "in_hopper": [True, True, True, True, False],
            "in_arch": [True, True, True, False, False],
        }
    )
    contacts = pd.DataFrame(
        {
            "kind": ["pair", "pair", "pair", "wall"],
            "i": [0, 1, 1, 0],
            "j": [1, 2, 3, -1],
            "wall": ["", "", "", "left_wall"],
            "x_i": [-1.4, 0.0, 0.0, -1.4],
            "y_i": [0.5, 1.2, 1.2, 0.5],
            "x_j": [0.0, 1.4, 0.0, -1.5],
            "y_j": [1.2, 0.5, 3.0, 0.0],
            "force": [0.005, 0.02, 0.2, 0.04],
        }
    )
    return final, contacts, hopper


def test_plot_contact_forces_colours_by_force_over_weight():
    final, contacts, hopper = _arch_state()
    weight = 0.01
    ax = plot_contact_forces(final, contacts, hopper, weight=weight)
    lines = [c for c in ax.collections if isinstance(c, LineCollection)]
    assert len(lines) == 1
    ratio = np.sort(contacts["force"].to_numpy() / weight)
    # Colour values are force / weight, clipped at 8 (the paper's thickest lines).
    assert np.asarray(lines[0].get_array()).tolist() == pytest.approx(np.minimum(ratio, 8.0))
    widths = lines[0].get_linewidths()
    assert np.all(np.diff(widths) >= 0) and widths[-1] > widths[0]
    circles = [c for c in ax.collections if isinstance(c, PatchCollection)]
    assert len(circles[0].get_paths()) == 4  # the droplet that left is not drawn
    assert "arch of 3" in ax.get_title()
    assert len(ax.figure.axes) == 2  # colour bar
    with pytest.raises(ValueError, match="weight"):
        plot_contact_forces(final, contacts, hopper, weight=0.0)
