"""The end-to-end validation harness: it passes on the real analysis and can fail."""

import numpy as np
import pandas as pd
import pytest

from clogkit.artificial import score_detections
from clogkit.errors import ParameterError
from clogkit.validate import SCORE_REACH, _frame_scores, cases, summarise, validate


def _row(**over):
    row = {
        "trial": "t",
        "material": "emulsion",
        "outcome_true": "clogged",
        "arch_true": 1,
        "n_true": 100,
        "d_true": 16.0,
        "w_over_d_true": 0.6,
        "angle_true": 34.0,
        "n_trials": 1,
        "outcome_meas": "clogged",
        "arch_meas": 1.0,
        "n_meas": 100.0,
        "d_meas": 16.1,
        "w_over_d_meas": 0.61,
        "angle_meas": 34.1,
        "recall": 1.0,
        "precision": 1.0,
        "centre_error": 0.01,
    }
    row.update(over)
    return row


def test_summary_applies_every_target():
    summary, failed = summarise(pd.DataFrame([_row()]))
    assert failed == [] and all(s["passed"] for s in summary.values())
    for over, name in [
        ({"outcome_meas": "drained"}, "outcome"),
        ({"arch_meas": 2.0}, "arch"),
        ({"n_meas": 102.0}, "n"),
        ({"d_meas": 16.5}, "d"),
        ({"w_over_d_meas": 0.64}, "w_over_d"),
        ({"angle_meas": 34.6}, "angle"),
        ({"recall": 0.98}, "recall"),
        ({"precision": 0.98}, "precision"),
        ({"centre_error": 0.06}, "centre_error"),
    ]:
        _, failed = summarise(pd.DataFrame([_row(), _row(**over)]))
        assert name in failed, name
    # a trial that could not be measured fails the measured targets
    _, failed = summarise(pd.DataFrame([_row(d_meas=np.nan)]))
    assert "d" in failed


def test_frame_scores_pool_the_one_scorer_over_frames():
    """validate scores each frame with score_detections (reach SCORE_REACH, in_view
    particles) and weights the frames by their true and scored counts."""
    truth = pd.DataFrame(
        {
            "frame": [0, 0, 0, 1, 1],
            "x": [10.0, 40.0, 70.0, 10.0, 40.0],
            "y": [10.0] * 5,
            "r": [8.0] * 5,
            "in_view": [True, True, False, True, True],
        }
    )
    found = pd.DataFrame(
        {
            "frame": [0, 0, 1, 1],
            # frame 1: one particle missed, its neighbour found twice (one is false)
            "x": [10.5, 40.0, 40.0, 42.0],
            "y": [10.0] * 4,
            "r": [8.0] * 4,
            "edge": [False] * 4,
        }
    )
    s = _frame_scores(found, truth, {"n_frames": 2}, score_frames=3)
    assert s["recall"] == pytest.approx((2 * 1.0 + 2 * 0.5) / 4)
    assert s["precision"] == pytest.approx((2 * 1.0 + 2 * 0.5) / 4)
    assert s["centre_error"] == pytest.approx(np.median([0.25 / 16, 0.0]))
    # a detection 0.4 d off still pairs at validate's reach, not at the detector's 0.25 d
    off = found[found["frame"] == 0].assign(x=lambda f: f["x"] + 0.4 * 16)
    first = truth[truth["frame"] == 0]
    assert score_detections(off, first, reach=SCORE_REACH)["recall"] == 1
    assert score_detections(off, first, reach=0.25)["recall"] == 0


def test_cases_and_bad_material():
    assert len(cases(quick=True)) == 4
    assert len(cases(runs=6, materials=("hydrogel",))) == 6
    with pytest.raises(ParameterError, match="material must be"):
        cases(materials=("paint",))
    with pytest.warns(DeprecationWarning, match="styles is the old name of materials"):
        assert cases(styles=("hydrogel",), quick=True) == cases(
            materials=("hydrogel",), quick=True
        )


@pytest.mark.slow
def test_quick_validation_passes():
    from clogkit.validate import format_table

    report = validate(quick=True)
    assert len(report.table) == 4
    assert set(report.table["outcome_true"]) == {"clogged", "drained"}
    assert report.passed, format_table(report)


@pytest.mark.slow
def test_full_run_bead_pile_against_the_lid_is_sized_on_the_beads(tmp_path):
    """The full run's hydrogel_g0.1_w2_n120_s10 (overlapping beads packed against the lid
    of a large empty chamber): N and d right. The bead look used to pick its polarity by
    the evidence at the radius it iterated to, where only 7 of the 120 beads passed the
    probe's fit, and the other polarity's half-size circles won (N 171, d -49 %)."""
    from clogkit.io.video import open_video
    from clogkit.validate import RenderCase, _simulate_and_render, compare_trial
    from clogkit.vision.analyze import AnalyzeOptions, analyze_video

    name, video, truth = _simulate_and_render(
        RenderCase("hydrogel", 0.1, 2.0, 120, 10), tmp_path, frames=40
    )
    with open_video(video) as frames:
        _, result, rows = analyze_video(frames, video, options=AnalyzeOptions(), trial_prefix=name)
    row = compare_trial(truth, result, rows)
    assert row["outcome_meas"] == row["outcome_true"] == "drained"
    assert row["n_meas"] == row["n_true"] == 120
    assert abs(row["d_meas"] / row["d_true"] - 1.0) <= 0.02
    assert abs(row["w_over_d_meas"] - row["w_over_d_true"]) <= 0.03


def test_broken_radius_makes_validation_fail(monkeypatch):
    import clogkit.vision.detect as detect

    real = detect.Detector.__call__

    def too_big(self, image, frame=0, **kwargs):
        found = real(self, image, frame, **kwargs)
        return found.assign(r=found["r"] * 1.2)

    monkeypatch.setattr(detect.Detector, "__call__", too_big)
    report = validate(quick=True, runs=1, materials=("emulsion",))
    assert not report.passed
    assert "d" in report.failed


def test_colour_look_not_fooled_by_an_almost_empty_chamber(tmp_path):
    # validate's hydrogel_g0.1_w2_n120_s10: 120 beads packed against the lid of a large,
    # empty chamber. The ring look calibrated there on pixel noise (d ~ 9 px, thousands
    # of "rings") and, its contact ratio being lower, was chosen over the bead look.
    from clogkit.io.video import open_video
    from clogkit.sim.render import truth_detections
    from clogkit.validate import RenderCase, _simulate_and_render
    from clogkit.vision.analyze import _colour_detector

    case = RenderCase("hydrogel", 0.1, 2.0, 120, 10)
    _, video, truth = _simulate_and_render(case, tmp_path, frames=4)
    with open_video(video) as frames:
        first = np.asarray(frames[0])
    detector = _colour_detector(first, None)
    found = detector(first)
    td = truth_detections(truth)
    n_true = int((td["frame"] == 0).sum())
    assert detector.settings.look == "bead"
    assert abs(detector.settings.diameter / truth["trial"]["d"] - 1) < 0.05
    assert abs(len(found) / n_true - 1) <= 0.02


def test_unknown_world_is_refused():
    with pytest.raises(ParameterError, match="world"):
        validate(quick=True, world="elsewhere")


def test_plate_world_row_compares_with_the_world_truth():
    """compare_plate_trial scores a measured row against the second world's truth."""
    import pandas as pd

    from clogkit.validate import compare_plate_trial

    truth = {
        "trial": {
            "material": "emulsion",
            "outcome": "clogged",
            "clogged": True,
            "arch_size": 2,
            "n_initial": 50,
            "d": 16.0,
            "w_over_d": 1.2,
            "hopper_angle_deg": 34.0,
            "n_frames": 3,
        }
    }
    particles = pd.DataFrame(
        {
            "frame": [0, 1, 2],
            "x": [10.0, 10.0, 10.0],
            "y": [5.0, 5.0, 5.0],
            "r": 8.0,  # the world's truth has each particle's radius (d = 16)
            "in_view": True,
        }
    )

    class Result:
        detections = pd.DataFrame(
            {"frame": [0, 1, 2], "x": [10.2, 10.0, 40.0], "y": [5.0, 5.0, 5.0], "edge": False}
        )

    rows = [
        {
            "outcome": "clogged",
            "arch_size": 2,
            "n_initial": 49,
            "d": 16.5,
            "w_over_d": 1.25,
            "hopper_angle_deg": 34.1,
        }
    ]
    row = compare_plate_trial("t", truth, particles, Result(), rows)
    assert row["outcome_meas"] == "clogged" and row["arch_meas"] == 2
    assert row["w_over_d_meas"] == 1.25 and row["n_meas"] == 49
    assert row["recall"] == pytest.approx(2 / 3)
    table = pd.DataFrame([row])
    _, failed = summarise(table)
    assert "w_over_d" in failed and "n" in failed  # 0.05 > 0.03, 2 % > 1 %


@pytest.mark.slow
def test_plate_ends_past_the_exit_are_not_particles(tmp_path):
    """The plates' full run's hydrogel_square14_H264_up_w3_s22: the square ends of the
    14 px plates reach past the exit line beside the tips, and a circle was fitted in
    each, in every frame (precision 0.93; 2 detections on the drained hopper's last
    frame). The background holds them, past the exit and behind the wall lines: they are
    the plates. The trial's other rows stay right."""
    from clogkit.io.video import open_video
    from clogkit.validate import PLATE_EXTRA, _plate_case, compare_plate_trial
    from clogkit.vision.analyze import AnalyzeOptions, analyze_video

    case = next(c for c in PLATE_EXTRA if c[-1] == 22)
    name, video, truth, particles = _plate_case(case, tmp_path, seed=0)
    with open_video(video) as frames:
        _, result, rows = analyze_video(frames, video, options=AnalyzeOptions(), trial_prefix=name)
    last = result.detections[result.detections["frame"] == truth["trial"]["n_frames"] - 1]
    assert len(last) == 0  # the hopper has drained (2 before)
    row = compare_plate_trial(name, truth, particles, result, rows)
    assert row["precision"] == 1.0
    assert result.chamber["plate_end_circles"] == 2  # one per plate
    assert row["outcome_meas"] == "drained" and row["n_meas"] == 70
