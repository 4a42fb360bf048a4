"""Detection on real photographs from other labs, with truth (``../shared/realdata``).

The photographs may not be copied into this repository (licences: see each SOURCE.txt),
so these tests read them from ``../shared/realdata`` and skip, saying so, when it is
absent. Every case runs the default detector (``look="auto"``) with no per-image options,
and is scored by :func:`clogkit.artificial.score_detections` (particles fully in view).

The issue's targets (#13) are recall and precision >= 0.97, median centre error
<= 0.05 d, mean d within 2 % where the truth radii are exact. Where they are not reached
the assertions below hold the level reached today (named "reached, not the target"), so
that a regression fails; the gaps are listed in docs/video_analysis.md.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from clogkit.artificial import score_detections, summary_line
from clogkit.vision.detect import locate

REALDATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "realdata"


def _load(path: Path) -> np.ndarray:
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        pytest.skip(f"{path}: not readable")
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
        if np.array_equal(img[..., 0], img[..., 1]) and np.array_equal(img[..., 1], img[..., 2]):
            img = img[..., 0]
    return img


def _case(folder: str, image: str, truth: str = "truth.csv"):
    base = REALDATA / folder
    if not (base / image).exists():
        pytest.skip(f"{base / image} absent: the real photographs live in ../shared/realdata")
    return _load(base / image), pd.read_csv(base / truth)


def _scores(folder, image, truth="truth.csv"):
    img, t = _case(folder, image, truth)
    found = locate(img)
    s = score_detections(found, t, shape=img.shape[:2])
    print(summary_line(f"{folder}/{image}", s))
    return s, found, img, t


@pytest.mark.parametrize("frame", [0, 1, 2])
def test_brightfield_colloids_five_and_nothing_else(frame):
    """Issue target met: the 5 colloids and nothing else in each frame. Centres 0.038-0.054
    d (target 0.05 met on two frames of three: the truth is trackpy's ring fit, our centre
    the bright core's; 0.035-0.051 with two refinement passes instead of three). Size:
    the edge is the bright core's, 17 % inside the stated 2.12 um (truth r from the
    stated diameter): reached, not the target."""
    s, found, _, _ = _scores(
        "trackpy_brightfield", f"bf_000{frame}.png", f"bf_000{frame}_truth.csv"
    )
    assert s["recall"] == 1.0
    assert s["precision"] == 1.0
    assert len(found) == 5
    assert s["centre_error"] <= 0.055  # reached (target 0.05 on two frames of three)
    # reached, not the target (2 %): the core edge, not the physical diameter
    assert -0.20 <= s["d_error"] <= -0.10


def test_pegs2_bidisperse_photoelastic():
    """Every target met: recall 1.000 (29/29, both sizes, dim and bright), precision
    1.000, centres 0.016 d, mean d -0.9 %, r_mad 1.0 % (truth: PeGS2's integer radii;
    d was -4.3 % before the radius was measured on less smoothed rays,
    :func:`clogkit.vision.looks.auto.sharpen`). Precision was 0.935 (two small bright
    spots on the box's dark frame, (50, 96) r 5.5 px and (746, 118) r 4.1 px, snr 23 and
    15, round and real) until circles under a quarter of the frame's particle radius
    were dropped (``auto.SIZE_SPREAD``: the spots are a tenth of it)."""
    s, *_ = _scores("pegs2_bidisperse", "Step09-0002.jpg")
    assert s["recall"] >= 0.97
    assert s["precision"] >= 0.97
    assert s["centre_error"] <= 0.05
    assert abs(s["d_error"]) <= 0.015  # target (2 %) met: -0.9 %
    assert s["r_mad"] <= 0.015


def test_hydrogel_beads_monolayer():
    """Reached, not the target: recall 0.955, precision 0.996, centre 0.036 d (re-measured
    2026-12-24; 0.958 and 0.037 when the third pass first reached them; 0.877, 0.996
    and 0.032 with two refinement passes; 0.60, 0.988 and 0.047 with the steepest-point
    edge). The beads are blurred translucent lenses whose intensity ramps from core to
    boundary over ~10 px; each ray's edge is the centroid of its drop, which a ramp does
    not make wander (the steepest point does), and a third pass lets the circles the
    first narrow span cut short reach the drop."""
    s, *_ = _scores("hydrogel_beads_monolayer", "hydrogel_frame000_crop.png")
    assert s["recall"] >= 0.95
    assert s["precision"] >= 0.99
    assert s["centre_error"] <= 0.04


def test_granular_discs_box():
    """Reached, not the target: 17 of the 72 discs found within 20 % of their own size,
    recall 0.58 and precision 0.54 at the scorer's gate (0.25 d of a centre), centre
    0.081 d. The discs are transparent with a thin bright rim and glare streaks; the
    edge found is often the rim's inner edge (d -36 %) and small dark spots
    (interstitial voids, a disc's interior between glare bands) pass as particles (the
    photograph reads particles-dark). Before circles under a quarter of the frame's
    particle radius were dropped (``auto.SIZE_SPREAD``): 118 detections, recall 0.64,
    precision 0.39, the same 17 discs at their size (the 4 matches lost were specks
    within the gate of a disc's centre)."""
    from scipy.spatial import cKDTree

    s, found, _, t = _scores("granular_discs_box", "discs_frame020.png")
    assert s["recall"] >= 0.58
    assert s["precision"] >= 0.53
    dist, k = cKDTree(found[["x", "y"]].to_numpy()).query(t[["x", "y"]].to_numpy())
    sized = (dist <= 0.5 * t["r"]) & (np.abs(found["r"].to_numpy()[k] / t["r"] - 1) <= 0.2)
    assert sized.sum() >= 17
