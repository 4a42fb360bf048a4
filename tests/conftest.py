"""Fixtures shared by the test files (one copy of each helper).

* ``json_lines``: parse a command's ``--json`` output, one JSON object a line.
* ``coins``: scikit-image's coins photograph (greyscale, 303 x 384; 24 coins counted by
  eye), a real picture with known truth for the detector.
* ``drained_hydrogel_frames``: the frames of one small synthetic (``clogkit.artificial``)
  hydrogel video of a drained trial, for the command-line tests of ``clogkit analyze``.

And one hook: ``pytest_collection_modifyitems`` runs the tests marked ``slow`` and the
notebooks first, so that no long test is left alone at the end of a parallel run.
"""

from __future__ import annotations

import json

import pytest


def _json_lines(text: str) -> list[dict]:
    """Every non-empty line of ``text`` as a JSON object (a non-JSON line fails)."""
    return [json.loads(line) for line in text.strip().splitlines()]


@pytest.fixture
def json_lines():
    """The parser of ``--json`` output: ``json_lines(text) -> list[dict]``."""
    return _json_lines


@pytest.fixture
def coins():
    """scikit-image's coins photograph (uint8, greyscale), a fresh array per test."""
    from skimage import data

    return data.coins()


@pytest.fixture(scope="session")
def drained_hydrogel_frames():
    """Frames (a tuple of uint8 images, 288 x 288) of a synthetic drained hydrogel trial:
    40 beads of 24 px, exit 2.4 d, seed 3. Make a list of them before changing one."""
    from clogkit.artificial import synthetic_video

    video = synthetic_video(
        (288, 288),
        material="hydrogel",
        outcomes=("drained",),
        diameter=24.0,
        n=40,
        seed=3,
        exit_width=2.4 * 24,
    )
    return tuple(video.frames)


def _starts_first(item) -> bool:
    """The slow tests: those marked ``slow`` and the notebooks (each runs whole)."""
    return item.get_closest_marker("slow") is not None or item.nodeid.endswith(".ipynb")


def pytest_collection_modifyitems(config, items):
    """Run the slow tests first (a stable sort: the rest keep their order).

    With ``-n`` the workers take tests in this order; a long test collected last (the
    notebooks come after tests/) would otherwise run alone at the end while the other
    worker is idle."""
    items.sort(key=lambda item: not _starts_first(item))
