"""``import clogkit as ck``: the names a notebook needs, loaded lazily; ``ck.data``."""

from __future__ import annotations

import importlib
import json
import subprocess
import sys

import pytest

import clogkit as ck
from clogkit.errors import ParameterError

HEAVY = ("numba", "dask", "cv2", "matplotlib")


def test_import_loads_nothing_heavy():
    code = (
        "import json, sys; import clogkit as ck; ck.__version__; ck.ClogkitError; "
        f"print(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in {HEAVY!r})))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert json.loads(out) == []


def test_first_use_loads_the_defining_module():
    code = (
        "import sys; import clogkit as ck; f = ck.pclog_table; "
        "print('clogkit.analysis.pclog' in sys.modules, 'clogkit.vision.detect' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert out.split() == ["True", "False"]


@pytest.mark.parametrize("module, names", sorted(ck._NAMES.items()))
def test_each_name_is_the_object_its_module_defines(module, names):
    defining = importlib.import_module(f"clogkit.{module}")
    for name in names:
        assert getattr(ck, name) is getattr(defining, name)
        assert name in ck.__all__
        assert name in dir(ck)


def test_the_names_the_issue_lists():
    wanted = [
        "open_video",
        "locate",
        "analyze_paths",
        "AnalyzeOptions",
        "Hopper",
        "SimParams",
        "run_simulation",
        "load_run",
        "run_sweep",
        "pclog_table",
        "fit_pclog",
        "fit_hertz",
        "read_table",
        "write_table",
    ]
    assert all(callable(getattr(ck, name)) for name in wanted)
    assert ck.vision.analyze.analyze_paths is ck.analyze_paths
    with pytest.raises(AttributeError, match="no_such_name"):
        ck.no_such_name  # noqa: B018


def test_sample_data_by_name():
    assert set(ck.data.video_names()) == {p.name[:-4] for p in ck.data.videos_dir().glob("*.mp4")}
    path = ck.data.video_path("hydrogel_clogged")
    assert path.is_file()
    with ck.open_video(path) as frames:
        assert len(frames) == ck.data.truth("hydrogel_clogged")["trial"]["n_frames"]
    assert len(ck.data.rheometer_files("hertz")) == 5
    assert ck.load_run(ck.data.sim_run_dir()).trial_row["outcome"] == "clogged"
    assert set(ck.data.paper_table1().columns) >= {"w_over_d", "n_trials", "n_clogged"}


@pytest.mark.parametrize("call", [lambda: ck.data.video_path("nope"), lambda: ck.data.truth("x")])
def test_unknown_sample_names_the_known_ones(call):
    with pytest.raises(ParameterError, match="known: emulsion_clogged"):
        call()
