"""Old home of the detection scorer; the one scorer is now
:func:`clogkit.artificial.score_detections` (issue #19).

``match_detections``, ``fully_in_view`` and ``summary_line`` stay importable from here for
the callers not yet switched; new code imports :mod:`clogkit.artificial.scoring`.
"""

from __future__ import annotations

import pandas as pd

from clogkit.artificial.scoring import fully_in_view, score_detections, summary_line

__all__ = ["fully_in_view", "match_detections", "summary_line"]


def match_detections(
    found: pd.DataFrame,
    truth: pd.DataFrame,
    shape: tuple[int, int],
    *,
    gate: float = 0.25,
) -> dict:
    """:func:`clogkit.artificial.score_detections` with the particles fully in view of
    ``shape`` counted and ``reach=gate`` (same returned keys)."""
    return score_detections(found, truth, reach=gate, shape=shape)
