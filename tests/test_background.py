"""Detections that show only the empty hopper (clogkit.vision.background)."""

import numpy as np
import pandas as pd
import pytest

from clogkit.vision.background import background, change_from_background, shows_background


def _video(n=20, seed=0):
    """A lit background holding a dark disk of its own at A (a bolt head, a plate end),
    a particle moving across, and a particle resting at C in every frame."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:80, 0:120]
    base = 150.0 + 0.3 * xx
    base[(xx - 20) ** 2 + (yy - 20) ** 2 <= 36] -= 60  # A, part of the background
    frames, rows = [], []
    for k in range(n):
        f = base.copy()
        bx, by = 20 + 4 * k, 60
        f[(xx - bx) ** 2 + (yy - by) ** 2 <= 36] -= 50  # B moves
        f[(xx - 100) ** 2 + (yy - 20) ** 2 <= 36] -= 50  # C rests
        frames.append(np.clip(f + rng.normal(0, 2, f.shape), 0, 255).astype(np.uint8))
        rows.append(("B", k, bx, by))
        if k % 3:  # A is found in 2 frames of 3
            rows.append(("A", k, 20, 20))
        if k not in (4, 11):  # the detector misses the resting particle twice
            rows.append(("C", k, 100, 20))
        if k == 7:  # a circle on bare background, found once: not judged on one look
            rows.append(("D", k, 60, 20))
    det = pd.DataFrame(rows, columns=["who", "frame", "x", "y"]).assign(r=6.0)
    return frames, det


def test_background_circle_is_refused_and_particles_kept():
    frames, det = _video()
    shown = shows_background(frames, det, background(frames, det))
    who = det["who"].to_numpy()
    assert shown[who == "A"].all()
    assert not shown[who != "A"].any()
    assert change_from_background(frames[7], det[who == "D"], background(frames, det))[0] < 6


def test_untrusted_background_is_no_evidence():
    """A feature found in nearly every frame leaves too few free frames to call it
    background: it is kept (as before), not judged on a median of a few frames."""
    frames, det = _video()
    a = det[det["who"] == "A"].iloc[0]
    every = pd.DataFrame({"who": "A", "frame": range(len(frames)), "x": a.x, "y": a.y, "r": 6.0})
    det = pd.concat([det[det["who"] != "A"], every], ignore_index=True)
    bg = background(frames, det)
    z = change_from_background(frames[0], every.iloc[:1], bg)
    assert np.isnan(z[0])
    assert not shows_background(frames, det, bg).any()


@pytest.mark.slow
def test_circles_the_empty_hopper_shows_are_not_particles(tmp_path):
    """The plates' full run's hydrogel_bevelled8_H264_up_w1.6_s16: circles were fitted
    beside the 8 px bevelled plates' tips in many frames, also after the hopper drained
    (N 71 for 70, precision 0.981). The frames there show only the background."""
    from clogkit.io.video import open_video
    from clogkit.validate import PLATE_EXTRA, _plate_case, compare_plate_trial
    from clogkit.vision.analyze import AnalyzeOptions, analyze_video

    case = next(c for c in PLATE_EXTRA if c[-1] == 16)
    name, video, truth, particles = _plate_case(case, tmp_path, seed=0)
    with open_video(video) as frames:
        _, result, rows = analyze_video(frames, video, options=AnalyzeOptions(), trial_prefix=name)
    assert result.chamber["background_detections"] > 0
    after = result.detections[result.detections["frame"] >= truth["trial"]["n_frames"] - 10]
    assert len(after) == 0  # drained: the last ten frames hold no particle
    row = compare_plate_trial(name, truth, particles, result, rows)
    assert row["precision"] >= 0.99 and row["recall"] >= 0.99
    assert row["outcome_meas"] == "drained" and row["n_meas"] == 70


def test_identical_frames_have_no_spread_and_raise_nothing():
    """A still copied into a video: no frame-to-frame spread at all (the noise floor is
    the levels' rounding). The particle found in every frame is kept; a circle found in
    half the frames where every frame shows the same background is refused."""
    frames, _ = _video(n=1)
    frames = [frames[0]] * 10
    det = pd.DataFrame(
        [("C", k, 100, 20) for k in range(10)] + [("A", k, 20, 20) for k in range(0, 10, 2)],
        columns=["who", "frame", "x", "y"],
    ).assign(r=6.0)
    bg = background(frames, det)
    assert np.isfinite(bg.noise[bg.trusted]).all() and (bg.noise > 0).all()
    shown = shows_background(frames, det, bg)
    assert shown[det["who"].to_numpy() == "A"].all()
    assert not shown[det["who"].to_numpy() == "C"].any()


def test_a_resting_particle_is_one_the_final_frames_hold():
    """Static-image circles are masked out of the hopper fit as resting particles only
    when the final state's detections hold them (in at least half of its frames): a
    plate's end beside a tip, found in a few frames, is not one."""
    from clogkit.vision.analyze import AnalyzeOptions, held_in_final_frames, still_frames

    assert still_frames(AnalyzeOptions(), None) == 10
    n = 40
    rows = [(k, 50.0, 50.0) for k in range(30, 40)]  # an arch bead, every final frame
    rows += [(k, 120.3, 80.0) for k in (31, 35, 38)]  # a plate end, 3 of the 10
    rows += [(k, 200.0, 60.0) for k in range(0, 30)]  # rested, then left
    det = pd.DataFrame(rows, columns=["frame", "x", "y"]).assign(r=8.0)
    found = pd.DataFrame({"x": [50.4, 120.0, 200.0], "y": [49.8, 80.2, 60.0], "r": 8.0})
    assert held_in_final_frames(found, det, n, 10).tolist() == [True, False, False]
    # a video shorter than the final state: its frames are all the final state
    short = pd.DataFrame({"frame": range(6), "x": 50.0, "y": 50.0, "r": 8.0})
    assert held_in_final_frames(found, short, 6, 10).tolist() == [True, False, False]
