"""Real rheometer exports from outside the project (../shared/formats, see its README:
TA ARES-G2 TRIOS "Export to LIMS" from 3mcloud/hermes-rheo; TA AR-G2 TRIOS text, TA HR-30
TRIOS CSV and Anton Paar RheoCompass UTF-16 from bsaintmichel/read-rheol). They are read in
place, never copied: the tests skip when the folder is absent.

Expected values are read off the files by eye (the first data row of a step) and converted
by hand: TA's "g" for a force is gram-force (9.80665e-3 N), "g.cm" torque is 9.80665e-5 N·m.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from clogkit.errors import InputError
from clogkit.io.rheometer import detect_layout, list_steps, read_rheometer

SHARED = Path(__file__).resolve().parent.parent.parent / "shared" / "formats"
pytestmark = pytest.mark.skipif(
    not SHARED.is_dir(), reason="../shared/formats (real rheometer exports) not present"
)
G_CM = 9.80665e-5  # N·m per g.cm


def test_trios_lims_ares_g2():
    path = SHARED / "hermes_ARES_LIMS_export.txt"
    assert detect_layout(path) == "trios-lims"
    steps = list_steps(path)
    assert len(steps) == 20
    assert steps[0] == "Frequency sweep (150.0 °C)" and steps[1] == "Frequency sweep (140.0 °C)"
    table = read_rheometer(path, step=0)
    assert len(table) == 17
    assert table.attrs["columns"] == {
        "time": ("Step time", "s"),
        "gap": ("Gap", "mm"),
        "normal_force": ("Axial force", "N"),
        "torque": ("Torque", "g.cm"),
    }
    # the "Displacement" and "X-ducer Displacement" columns are in rad: not lengths
    assert "displacement" not in table.columns
    first = table.iloc[0]
    assert first["time"] == pytest.approx(20.0053482055664)
    assert first["gap"] == pytest.approx(1.02824240457267e-3)
    assert first["normal_force"] == pytest.approx(0.701385796070099)
    assert first["torque"] == pytest.approx(-0.00199971598986704 * G_CM)


def test_trios_text_ar_g2_tab():
    path = SHARED / "readrheol_TRIOS_ARG2.txt"
    assert detect_layout(path) == "trios-text"
    steps = list_steps(path)
    assert len(steps) == 22
    assert steps[:3] == ["Peak hold - 1", "Time sweep - 2", "Flow sweep - 3"]
    assert steps[6] == "Stress relaxation - 7"
    # "Stress relaxation" is the only kind of step with force and gap: four of them
    with pytest.raises(InputError, match="4 steps have the columns needed"):
        read_rheometer(path, require=("normal_force", "gap"))
    table = read_rheometer(path, step="Stress relaxation - 7")
    assert len(table) == 721
    assert table.attrs["columns"]["torque"] == ("Torque", "µN.m")
    first = table.iloc[0]
    assert first["torque"] == pytest.approx(-183.214e-6)
    assert first["normal_force"] == pytest.approx(-0.367599)
    assert first["gap"] == pytest.approx(1.5e-3)
    assert first["time"] == 0.0
    # by the bare name (without TRIOS's " - N") a repeated step is ambiguous
    with pytest.raises(InputError, match="ambiguous"):
        read_rheometer(path, step="Stress relaxation")


def test_trios_csv_hr30_minutes_and_no_force():
    path = SHARED / "readrheol_TRIOS_HR30.csv"
    assert detect_layout(path) == "trios-text"
    assert list_steps(path) == [
        "Peak hold - 1",
        "Peak hold - 2",
        "Flow sweep - 3",
        "Flow sweep - 4",
        "Peak hold - 5",
        "Peak hold - 6",
        "Amplitude sweep - 7",
    ]
    table = read_rheometer(path, step=0)
    assert len(table) == 180
    assert table.attrs["columns"] == {"time": ("Step time", "min")}
    np.testing.assert_allclose(table["time"].iloc[:3], np.array([0.0168667, 0.0334, 0.05]) * 60)
    # a normal *stress* (Pa) is not a normal force: asking for a force names the file
    with pytest.raises(InputError, match=r"readrheol_TRIOS_HR30\.csv: no normal_force"):
        read_rheometer(path, step=0, require=("normal_force",))


def test_anton_paar_rheocompass_utf16_french():
    path = SHARED / "readrheol_AntonPaar.csv"
    assert detect_layout(path) == "anton-paar"
    steps = list_steps(path)
    assert len(steps) == 10
    assert steps[0] == "Flow Curve 1, interval 1" and steps[4] == "LAOS 1, interval 1"
    # interval 2 of the flow curve holds only points flagged "(invalide)"
    assert len(read_rheometer(path, step=1)) == 0
    table = read_rheometer(path, step=0)
    assert len(table) == 60
    assert table.attrs["columns"] == {
        "time": ("Intervalle Temps", "s"),
        "normal_force": ("Force Normale", "N"),
        "torque": ("Couple", "mN·m"),
    }
    # "2,3981" mN·m and "0,05" N in the file: decimal commas
    assert table["torque"].iloc[0] == pytest.approx(2.3981e-3)
    assert table["normal_force"].iloc[0] == pytest.approx(0.05)
    assert table["time"].iloc[1] == pytest.approx(2.0)
    # LAOS waveform continuation rows are not data points: 200 points, as the header says
    assert len(read_rheometer(path, step="LAOS 1, interval 1")) == 200
