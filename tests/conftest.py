"""Fixtures shared by the test files (one copy of each helper).

* ``json_lines``: parse a command's ``--json`` output, one JSON object a line.
* ``coins``: scikit-image's coins photograph (greyscale, 303 x 384; 24 coins counted by
  eye), a real picture with known truth for the detector.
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
