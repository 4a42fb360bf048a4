"""The one scorer of detections (clogkit.artificial.score_detections) on hand-made cases."""

import math

import numpy as np
import pandas as pd
import pytest

from clogkit.artificial import score_detections
from clogkit.errors import ParameterError

SHAPE = (40, 140)  # (H, W)


def _truth(x, y=20.0, r=8.0):
    return pd.DataFrame({"x": np.asarray(x, float), "y": y, "r": r})


def test_exact_numbers_on_a_tiny_known_set():
    truth = _truth([20.0, 60.0, 100.0])  # d = 16 px, all fully in view
    found = pd.DataFrame(
        {
            "x": [21.0, 60.0, 20.0],
            "y": [20.0, 22.0, 35.0],  # the third is 15 px (0.94 d) from any particle
            "r": [8.8, 8.0, 8.0],
        }
    )
    s = score_detections(found, truth, reach=0.25, shape=SHAPE)
    assert (s["n_truth"], s["n_found"], s["n_matched"]) == (3, 3, 2)
    assert s["recall"] == pytest.approx(2 / 3)
    assert s["precision"] == pytest.approx(2 / 3)
    assert s["centre_error"] == pytest.approx(np.median([1 / 16, 2 / 16]))
    assert s["d_error"] == pytest.approx(8.4 / 8.0 - 1)
    assert s["r_mad"] == pytest.approx(0.05)
    assert s["missed"]["x"].tolist() == [100.0]
    assert s["false"]["y"].tolist() == [35.0]
    assert s["pairs"].to_dict("list") == {"truth": [0, 1], "found": [0, 1]}
    # reach is in truth diameters: at 1 d (16 px) the stray detection, 15 px from the
    # first particle, could pair with it, but that one is taken by a nearer detection
    wide = score_detections(found, truth, reach=1.0, shape=SHAPE)
    assert wide["n_matched"] == 2 and wide["precision"] == pytest.approx(2 / 3)
    # ... and at 0.05 d (0.8 px) none of them pairs
    assert score_detections(found, truth, reach=0.05, shape=SHAPE)["n_matched"] == 0


def test_a_duplicate_detection_is_a_false_positive():
    truth = _truth([20.0])
    found = pd.DataFrame({"x": [20.5, 19.0], "y": [20.0, 20.0], "r": [8.0, 8.0]})
    s = score_detections(found, truth, shape=SHAPE)
    assert s["recall"] == 1.0
    assert s["precision"] == 0.5
    assert s["centre_error"] == pytest.approx(0.5 / 16)  # the nearer one is the pair
    assert len(s["false"]) == 1 and s["false"]["x"].item() == 19.0


def test_a_particle_cut_by_the_edge_is_not_scored():
    # the first particle's disk crosses the left border (x - r = -4 < -0.5)
    truth = _truth([4.0, 60.0])
    found = pd.DataFrame(
        {"x": [4.5, 60.0, 130.0], "y": [20.0, 20.0, 20.0], "r": 8.0, "edge": [False, False, True]}
    )
    s = score_detections(found, truth, shape=SHAPE)
    # the cut particle is neither missed nor its detection false; the flagged one is ignored
    assert (s["n_truth"], s["n_found"], s["n_matched"]) == (1, 1, 1)
    assert s["recall"] == 1.0 and s["precision"] == 1.0
    # without its detection it is still not counted as missed
    assert score_detections(found.iloc[1:], truth, shape=SHAPE)["recall"] == 1.0


def test_the_in_view_flags_decide_without_a_shape():
    truth = _truth([10.0, 40.0, 70.0]).assign(in_view=[True, True, False])
    found = pd.DataFrame(  # no r column
        {"x": [10.5, 40.0, 70.5, 100.0], "y": [20.0, 20.0, 20.0, 60.0]}
    )
    s = score_detections(found, truth, reach=0.5)
    assert s["recall"] == 1.0
    assert s["n_found"] == 3  # the one on the particle not in view is not scored
    assert s["precision"] == pytest.approx(2 / 3)  # the stray one is false
    assert s["centre_error"] == pytest.approx(0.25 / 16)
    assert math.isnan(s["d_error"])  # detections without r: no size error
    with pytest.raises(ParameterError, match="in_view"):
        score_detections(found, truth.drop(columns="in_view"))


def test_the_assignment_is_one_to_one_and_pairs_as_many_as_it_can():
    # nearest-neighbour would give both detections to particle B; the assignment gives
    # the one between them to A (6 px, within 0.5 d = 8 px) and the other to B
    truth = _truth([20.0, 30.0])
    found = pd.DataFrame({"x": [26.0, 33.0], "y": [20.0, 20.0], "r": [8.0, 8.0]})
    s = score_detections(found.set_index(pd.Index([7, 9])), truth, reach=0.5, shape=SHAPE)
    assert s["recall"] == 1.0 and s["precision"] == 1.0
    assert s["pairs"].to_dict("list") == {"truth": [0, 1], "found": [7, 9]}  # index labels
    assert s["centre_error"] == pytest.approx(np.median([6 / 16, 3 / 16]))


def test_nothing_found_and_bad_reach():
    truth = _truth([20.0])
    empty = pd.DataFrame({"x": [], "y": [], "r": []})
    s = score_detections(empty, truth, shape=SHAPE)
    assert s["recall"] == 0.0 and math.isnan(s["precision"]) and s["n_found"] == 0
    assert math.isnan(s["centre_error"]) and len(s["pairs"]) == 0
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ParameterError, match="reach"):
            score_detections(empty, truth, reach=bad, shape=SHAPE)


def test_detections_in_a_frame_without_truth_are_all_false():
    """A frame whose truth is empty (every particle has left): the detections are false
    positives and recall is undefined, not an IndexError."""
    truth = pd.DataFrame({"x": [], "y": [], "r": [], "in_view": pd.Series([], dtype=bool)})
    found = pd.DataFrame({"x": [10.0, 30.0], "y": [10.0, 10.0], "r": [5.0, 5.0]})
    s = score_detections(found, truth)
    assert s["n_truth"] == 0 and s["n_found"] == 2 and s["precision"] == 0.0
    assert np.isnan(s["recall"])
