"""Scale-free curve logic (issue 20): the same curve in any consistent units gives the same
E, to 1e-9 relative, for one real AFM curve and one rheometer curve.

F = (4/3) E* √R δ^{3/2}: with lengths times L and forces times S, E scales by S / L².
Baseline, noise and contact-point decisions must be relative to the data for that to hold.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest

from clogkit.cli.main import main
from clogkit.errors import FitError
from clogkit.io.afm import read_afm
from clogkit.rheo.afm import approach_curve
from clogkit.rheo.hertz import compression_curve, fit_hertz
from clogkit.rheo.synthetic import hertz_curve

JPK = Path(__file__).parent / "data" / "afm" / "fmt-jpk-fd_spot3-0192.jpk-force"
FACTORS = [1e-9, 1e-6, 1e-3, 1.0, 1e3]


def _afm_curve():
    """The approach of a real JPK curve (see tests/data/afm/README.md), in m and N."""
    travel, force = approach_curve(read_afm(JPK)[0])
    return travel, force, {"geometry": "sphere-on-flat", "radius": 10e-6, "nu": 0.5}


def _rheometer_curve():
    """A synthetic two-plate compression (noise 1 mN) of a 13.1 mm paper-like particle."""
    table = hertz_curve(E=140e3, nu=0.27, diameter=13.1e-3, n_points=300, noise=1e-3, seed=3)
    travel, force, _gap = compression_curve(table)
    return travel, force, {"geometry": "two-plates", "diameter": 13.1e-3, "nu": 0.27}


@pytest.mark.parametrize("make", [_afm_curve, _rheometer_curve], ids=["afm-jpk", "rheometer"])
def test_E_is_independent_of_units(make):
    travel, force, model = make()
    size_key = "radius" if "radius" in model else "diameter"
    reference = fit_hertz(travel, force, **model).E
    for length, force_unit in itertools.product(FACTORS, FACTORS):
        scaled = dict(model, **{size_key: model[size_key] * length})
        fit = fit_hertz(travel * length, force * force_unit, **scaled)
        assert fit.E == pytest.approx(reference * force_unit / length**2, rel=1e-9), (
            length,
            force_unit,
        )


def test_a_curve_in_um_and_nN_fits_like_the_same_numbers_in_mm_and_N(tmp_path, capsys):
    # The case: the approach of the real JPK curve cropped around contact and
    # written as "Gap (um),Force (nN)" once, and with the same numbers as mm and N.
    curve = read_afm(JPK)[0]
    travel, force = approach_curve(curve)
    contact = np.searchsorted(travel, 4.6e-6)
    gap_um = (travel.max() - travel[contact - 200 :]) * 1e6
    force_nN = force[contact - 200 :] * 1e9
    values = "".join(f"{g:.9g},{f:.9g}\n" for g, f in zip(gap_um, force_nN))
    records = {}
    for units in [("um", "nN"), ("mm", "N")]:
        path = tmp_path / f"curve_{units[0]}_{units[1]}.csv"
        path.write_text(f"Gap ({units[0]}),Force ({units[1]})\n{values}")
        code = main(
            [
                "rheo",
                "hertz",
                str(path),
                "--nu",
                "0.5",
                "--geometry",
                "sphere-on-flat",
                "--radius",
                "40nm",
                "--json",
            ]
        )
        assert code == 0, capsys.readouterr().err
        records[units] = json.loads(capsys.readouterr().out.splitlines()[0])
    # Same numbers, units 1e3 (length) and 1e9 (force) apart, radius fixed:
    # E ∝ F / (√R δ^{3/2}), so the ratio is 1e9 / 1e3^{3/2}.
    ratio = records[("mm", "N")]["E"] / records[("um", "nN")]["E"]
    assert ratio == pytest.approx(1e9 / 1e3**1.5, rel=1e-9)


def test_a_curve_without_contact_is_the_same_error_at_every_scale():
    # The JPK curve's baseline only (everything before contact): noise, no rise.
    travel, force, _model = _afm_curve()
    flat = travel < 4.0e-6
    messages = set()
    for length, force_unit in itertools.product(FACTORS, FACTORS):
        with pytest.raises(FitError) as info:
            fit_hertz(
                travel[flat] * length,
                force[flat] * force_unit,
                geometry="sphere-on-flat",
                radius=10e-6 * length,
                nu=0.5,
            )
        messages.add(str(info.value))
    assert messages == {"the force never rises above the baseline: the curve never makes contact"}
