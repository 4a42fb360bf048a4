"""Poisson ratio from strain tables and from synthetic side views of a compressed cube."""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest

from clogkit.errors import FitError, InputError, TableError
from clogkit.io.rheometer import read_strain_table
from clogkit.rheo.poisson import (
    fit_poisson,
    fit_poisson_table,
    measure_cube,
    measure_cube_sequence,
    poisson_from_frames,
    strains_from_dimensions,
)
from clogkit.rheo.synthetic import cube_frames, strain_table

DATA = Path(__file__).parent / "data" / "rheo"


def test_exact_strains_give_nu_and_a_zero_error():
    table = strain_table(nu=0.27, max_strain=0.1, n_points=20)
    fit = fit_poisson_table(table)
    assert fit.nu == pytest.approx(0.27, abs=1e-12)
    assert fit.nu_err < 1e-10
    assert fit.r_squared == pytest.approx(1.0)
    assert fit.max_strain == pytest.approx(0.1)


def test_noisy_strains_error_bar_covers_truth():
    table = strain_table(nu=0.3, max_strain=0.1, n_points=60, noise=1e-3, seed=2)
    fit = fit_poisson(table["vertical_strain"], table["horizontal_strain"])
    assert abs(fit.nu - 0.3) < 4 * fit.nu_err
    assert fit.nu_err == pytest.approx(
        1e-3
        * np.sqrt(1 + 0.3**2)
        / np.sqrt(np.sum((table["vertical_strain"] - table["vertical_strain"].mean()) ** 2)),
        rel=0.3,
    )


def test_offset_reference_does_not_bias_nu():
    ev = np.linspace(0.0, -0.08, 9)
    fit = fit_poisson(ev, 0.002 - 0.4 * ev)
    assert fit.nu == pytest.approx(0.4)
    assert fit.intercept == pytest.approx(0.002)


def test_strains_from_dimensions_and_dimension_tables():
    ev, eh = strains_from_dimensions([10.0, 9.0, 8.0], [10.0, 10.3, 10.6])
    np.testing.assert_allclose(ev, [0.0, -0.1, -0.2])
    np.testing.assert_allclose(eh, [0.0, 0.03, 0.06])
    dims = read_strain_table(DATA / "cube_dims_mm.csv")
    assert fit_poisson_table(dims).nu == pytest.approx(0.3)
    assert fit_poisson_table(read_strain_table(DATA / "strains.csv")).nu == pytest.approx(0.27)
    assert fit_poisson_table(read_strain_table(DATA / "strains_percent.csv")).nu == pytest.approx(
        0.28
    )
    with pytest.raises(TableError, match="vertical_strain"):
        fit_poisson_table(pd.DataFrame({"a": [1, 2, 3]}))


def test_degenerate_strains_are_fit_errors():
    with pytest.raises(FitError, match=r"cube\.csv: the vertical strain does not vary"):
        fit_poisson(np.zeros(5), np.zeros(5), source="cube.csv")
    with pytest.raises(FitError, match="only 2"):
        fit_poisson([0.0, -0.1, np.nan], [0.0, 0.03, 0.01])


def test_measure_cube_single_frame_subpixel():
    frames, truth = cube_frames(nu=0.27, n_frames=5, noise=0.0, seed=0)
    for frame, (_, row) in zip(frames, truth.iterrows()):
        height, width = measure_cube(frame)
        assert height == pytest.approx(row["height"], abs=0.1)
        assert width == pytest.approx(row["width"], abs=0.1)


def test_image_sequence_of_compressing_cube_recovers_nu():
    frames, truth = cube_frames(nu=0.27, n_frames=24, max_strain=0.12, noise=2.0, seed=1)
    fit, table = poisson_from_frames(frames, source="cube1")
    assert fit.nu == pytest.approx(0.27, abs=0.01)
    assert fit.n_points == 24
    np.testing.assert_allclose(table["height"], truth["height"], atol=0.25)
    np.testing.assert_allclose(table["width"], truth["width"], atol=0.25)
    np.testing.assert_allclose(table["vertical_strain"], truth["vertical_strain"], atol=3e-3)


def test_rgb_frames_and_a_dark_background_cube_are_measured_too():
    frames, truth = cube_frames(
        nu=0.4, n_frames=8, background=40.0, cube=220.0, plates=120.0, seed=3
    )
    rgb = [np.repeat(f[..., None], 3, axis=2) for f in frames]
    table = measure_cube_sequence(iter(rgb))
    np.testing.assert_allclose(table["width"], truth["width"], atol=0.25)
    fit, _ = poisson_from_frames(rgb)
    assert fit.nu == pytest.approx(0.4, abs=0.015)


def test_frame_without_a_cube_is_an_input_error():
    blank = [np.full((64, 64), 128, dtype=np.uint8)]
    with pytest.raises(InputError, match=r"stack\.tif: frame 0: no cube found"):
        measure_cube_sequence(blank, source="stack.tif")


def test_poisson_plot():
    fit = fit_poisson_table(strain_table(nu=0.27, noise=1e-3, seed=0))
    ax = fit.plot()
    assert ax.get_xlabel() == "vertical strain"
    assert len(ax.lines) == 2
    plt.close(ax.figure)


# --- strain sign conventions (issue 20) ---------------------------------------------------

NU_TRUE = 0.31
_EV = np.linspace(0.0, -0.08, 9)  # signed vertical strain of a compression


def _strain_file(tmp_path, name, header, vertical, horizontal):
    path = tmp_path / name
    rows = "".join(f"{v:.6g},{h:.6g}\n" for v, h in zip(vertical, horizontal))
    path.write_text(f"{header}\n{rows}")
    return path


@pytest.mark.parametrize(
    "header, vertical, horizontal, convention, reason",
    [
        ("vertical strain,horizontal strain", _EV, -NU_TRUE * _EV, "signed", "negative"),
        ("vertical strain,horizontal strain", -_EV, -NU_TRUE * _EV, "magnitudes", "positive"),
        # the column names say so, whatever the signs
        (
            "compressive vertical strain,lateral strain magnitude",
            -_EV,
            -NU_TRUE * _EV,
            "magnitudes",
            "compressive",
        ),
        # a stretched sample, signed
        ("axial strain,lateral strain", -_EV, NU_TRUE * _EV, "signed", "stretched"),
    ],
    ids=["signed", "magnitudes", "named-magnitudes", "signed-tension"],
)
def test_both_strain_conventions_give_the_positive_nu(
    tmp_path, capsys, header, vertical, horizontal, convention, reason
):
    from clogkit.cli.main import main

    path = _strain_file(tmp_path, "strains.csv", header, vertical, horizontal)
    fit = fit_poisson_table(read_strain_table(path), allow_auxetic=False)
    assert fit.nu == pytest.approx(NU_TRUE, abs=1e-5)
    assert fit.convention == convention and reason in fit.convention_reason
    out = tmp_path / "out"
    assert main(["rheo", "poisson", str(path), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert f"strains read as {convention}" in printed
    record = json.loads((out / "poisson.json").read_text())
    assert record["results"][0]["convention"] == convention
    assert record["results"][0]["nu"] == pytest.approx(NU_TRUE, abs=1e-5)


def test_auxetic_table_is_refused_with_its_reason(tmp_path, capsys):
    from clogkit.cli.main import main

    # both strains negative under compression: nu = -0.31 in the signed reading
    path = _strain_file(
        tmp_path, "auxetic.csv", "vertical strain,horizontal strain", _EV, NU_TRUE * _EV
    )
    assert main(["rheo", "poisson", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and str(path) in err
    assert "negative (auxetic)" in err and "strains read as signed" in err
    assert "--allow-auxetic" in err
    assert main(["rheo", "poisson", str(path), "--allow-auxetic", "--json"]) == 0
    first = json.loads(capsys.readouterr().out.splitlines()[0])
    assert first["nu"] == pytest.approx(-NU_TRUE, abs=1e-5)


def test_magnitudes_named_but_auxetic_and_nu_above_half_are_refused(tmp_path):
    named = _strain_file(
        tmp_path, "named.csv", "compressive strain,lateral strain", -_EV, NU_TRUE * _EV
    )
    with pytest.raises(FitError, match="auxetic"):
        fit_poisson_table(read_strain_table(named), allow_auxetic=False)
    big = _strain_file(tmp_path, "big.csv", "vertical strain,horizontal strain", _EV, -0.7 * _EV)
    with pytest.raises(FitError, match=r"above 0\.5"):
        fit_poisson_table(read_strain_table(big), allow_auxetic=True)
    # told the convention, the reader does not guess
    told = fit_poisson_table(read_strain_table(big), convention="magnitudes")
    assert told.convention == "magnitudes" and told.nu == pytest.approx(-0.7, abs=1e-6)
