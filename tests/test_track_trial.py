"""Linking, trial splitting and drained/clogged classification with known truth."""

import numpy as np
import pandas as pd
import pytest

from clogkit.artificial import synthetic_video
from clogkit.vision.analyze import AnalyzeOptions, analyze_frames
from clogkit.vision.track import exit_crossings, link, velocities
from clogkit.vision.trial import split_trials


def test_link_recovers_truth_ids():
    sv = synthetic_video(
        (256, 256), material="hydrogel", outcomes=("drained",), diameter=20.0, n=40, seed=1
    )
    truth = sv.truth.rename(columns={"particle": "true_id"})
    tracks = velocities(link(truth[["frame", "x", "y", "r", "true_id"]], 12.0, predict=False))
    # link accuracy: consecutive sightings of one true particle keep one track id
    t = tracks.sort_values(["true_id", "frame"])
    same_true = t["true_id"].to_numpy()[1:] == t["true_id"].to_numpy()[:-1]
    same_track = t["particle"].to_numpy()[1:] == t["particle"].to_numpy()[:-1]
    assert (same_track[same_true]).mean() > 0.99
    assert {"vx", "vy"} <= set(tracks.columns)
    crossings = exit_crossings(tracks, sv.pixel_frame)
    assert len(crossings) >= 0.9 * sv.trials["n_initial"].iloc[0]


def test_split_three_refills():
    counts = (
        np.concatenate(
            [
                np.linspace(100, 0, 40),
                np.zeros(5),
                np.full(3, 100),
                np.linspace(100, 60, 30),
                np.full(20, 60),
                np.full(2, 100),
                np.linspace(100, 10, 30),
            ]
        )
        .round()
        .astype(int)
    )
    segments = split_trials(counts)
    assert len(segments) == 3
    assert segments[1][0] == 45 and segments[2][0] == 98


@pytest.mark.slow
def test_drained_video_end_to_end():
    sv = synthetic_video(
        (256, 256),
        material="hydrogel",
        outcomes=("drained",),
        diameter=20.0,
        n=30,
        seed=4,
        exit_width=2.4 * 20,
    )
    res = analyze_frames(sv.frames, fps=10.0, options=AnalyzeOptions())
    assert len(res.trials) == 1
    tr = res.trials[0]
    assert tr.outcome == "drained"
    assert abs(tr.end_frame - sv.trials["drain_frame"].iloc[0]) <= 2
    assert abs(res.d_px / 20.0 - 1) < 0.03


@pytest.mark.slow
def test_three_drained_trials_split():
    sv = synthetic_video(
        (224, 224),
        material="hydrogel",
        outcomes=("drained",) * 3,
        diameter=20.0,
        n=20,
        seed=6,
        exit_width=2.4 * 20,
        settle_frames=8,
    )
    res = analyze_frames(sv.frames, fps=10.0, options=AnalyzeOptions())
    assert [t.outcome for t in res.trials] == ["drained"] * 3
    truth_ends = sv.trials["drain_frame"].to_numpy()
    found_ends = np.array([t.end_frame for t in res.trials])
    assert np.all(np.abs(found_ends - truth_ends) <= 2)
    assert isinstance(pd.DataFrame([t.to_dict() for t in res.trials]), pd.DataFrame)


def test_split_ignores_flicker_near_the_exit():
    rng = np.random.default_rng(2)
    drain = np.concatenate([np.linspace(120, 0, 50), np.zeros(10)])
    # dropouts of up to 8 particles in single frames (a dense pile at the exit)
    flicker = rng.integers(0, 9, size=drain.size) * (rng.random(drain.size) < 0.3)
    counts = np.clip(np.round(drain - flicker), 0, None).astype(int)
    segments = split_trials(counts)
    assert len(segments) == 1 and segments[0][0] <= 2 and segments[0][1] == len(counts) - 1
    # a refill (a large, sharp, lasting rise) still splits
    two = np.concatenate([counts, np.full(3, 118), counts[3:]])
    segments = split_trials(two)
    assert len(segments) == 2 and segments[1][0] == len(counts)


def test_clogged_video_final_state_and_arch():
    sv = synthetic_video(
        (256, 256),
        material="emulsion",
        outcomes=("clogged",),
        diameter=20.0,
        n=20,
        seed=5,
        exit_width=1.4 * 20.0,
        settle_frames=12,
    )
    res = analyze_frames(sv.frames, fps=10.0, options=AnalyzeOptions())
    truth = sv.trials.iloc[0]
    assert len(res.trials) == 1
    tr = res.trials[0]
    assert tr.outcome == "clogged"
    assert tr.arch_size == truth["arch_size"]
    assert tr.n_initial == truth["n_initial"]
    assert tr.n_remaining == truth["n_remaining"]
    assert abs(tr.clog_frame - truth["clog_frame"]) <= 2


def test_a_trial_ended_by_unclogging_keeps_its_clogged_final_state():
    """Plateau (a clog) -> the pile vanishes at once (the lab opens the hopper) -> refill:
    the first trial ends on the plateau, not on the empty frames."""
    from clogkit.vision.trial import split_trials

    drain = np.linspace(120, 60, 30).round()
    clog = np.full(15, 60.0)
    opened = np.zeros(3)
    refill = np.linspace(120, 0, 40).round()  # second trial drains gradually to empty
    counts = np.concatenate([drain, clog, opened, refill, np.zeros(10)]).astype(int)
    (_, b1), (a2, b2) = split_trials(counts)
    assert counts[b1] == 60 and b1 >= 30 + 15 - 2  # ends on the clogged pile
    assert a2 >= 30 + 15 + 3 and b2 == len(counts) - 1  # a drained trial keeps its end


# (material, outcome, arch size, exit width / d, seed): both materials, arches of 1 to 4 and
# drained trials, each a separate synthetic video (clogkit.artificial, not the renderer)
VIDEO_CASES = [
    ("emulsion", "clogged", 1, 0.8, 11),
    ("hydrogel", "clogged", 1, 0.8, 12),
    ("emulsion", "clogged", 2, 1.4, 13),
    ("hydrogel", "clogged", 2, 1.4, 14),
    ("emulsion", "clogged", 3, 2.2, 15),
    ("hydrogel", "clogged", 3, 2.2, 16),
    ("emulsion", "clogged", 4, 3.0, 17),
    ("hydrogel", "clogged", 4, 3.0, 18),
    ("emulsion", "drained", 0, 2.4, 19),
    ("hydrogel", "drained", 0, 2.4, 20),
    ("emulsion", "drained", 0, 3.0, 21),
    ("hydrogel", "drained", 0, 3.0, 22),
]


@pytest.fixture(scope="module")
def video_case_results():
    rows = []
    for material, outcome, arch, exit_over_d, seed in VIDEO_CASES:
        sv = synthetic_video(
            (256, 256),
            material=material,
            outcomes=(outcome,),
            arch_sizes=(arch,) if arch else None,
            diameter=20.0,
            n=20,
            seed=seed,
            exit_width=exit_over_d * 20.0,
            settle_frames=12,
        )
        res = analyze_frames(sv.frames, fps=10.0, options=AnalyzeOptions())
        truth = sv.trials.iloc[0]
        found = res.trials[0] if len(res.trials) == 1 else None
        rows.append(
            {
                "case": f"{material} {outcome} arch={arch} w/d={exit_over_d} seed={seed}",
                "n_trials": len(res.trials),
                "outcome": found.outcome if found else None,
                "outcome_true": truth["outcome"],
                "arch": found.arch_size if found else None,
                "arch_true": truth["arch_size"] if truth["outcome"] == "clogged" else None,
            }
        )
    return pd.DataFrame(rows)


@pytest.mark.xdist_group("track_trial_video_cases")
def test_outcome_right_on_every_case(video_case_results):
    t = video_case_results
    wrong = t[(t["n_trials"] != 1) | (t["outcome"] != t["outcome_true"])]
    assert wrong.empty, wrong.to_string()


@pytest.mark.xdist_group("track_trial_video_cases")
def test_arch_size_exact_on_95_percent_of_clogs(video_case_results):
    t = video_case_results
    clogged = t[t["outcome_true"] == "clogged"]
    exact = (clogged["arch"] == clogged["arch_true"]).mean()
    assert exact >= 0.95, clogged.to_string()


@pytest.mark.xdist_group("track_trial_video_cases")
def test_arch_size_exact_on_the_emulsion_videos(video_case_results):
    t = video_case_results
    clogged = t[(t["outcome_true"] == "clogged") & t["case"].str.startswith("emulsion")]
    assert (clogged["arch"] == clogged["arch_true"]).all(), clogged.to_string()


def _tracks(rows):
    return pd.DataFrame(rows, columns=["frame", "particle", "in_hopper"])


def test_exits_per_frame_counts_each_track_leaving_once():
    from clogkit.vision.trial import exits_per_frame

    rows = []
    rows += [(f, 1, f < 4) for f in range(6)]  # in the hopper 0-3, past the exit 4-5
    rows += [(f, 2, f != 2) for f in range(6)]  # jitters across the line, ends inside
    rows += [(f, 3, True) for f in range(6)]  # stays
    rows += [(f, 4, False) for f in range(6)]  # never in the hopper in the segment
    rows += [(f, 5, f in (0, 2)) for f in range(5)]  # in, out, in, out, out: left at 3
    out = exits_per_frame(_tracks(rows), 0, 5)
    assert out.tolist() == [0, 0, 0, 1, 1, 0]
    # the segment's own frames only: in 4..5 particle 1 is never seen in the hopper
    assert exits_per_frame(_tracks(rows), 4, 5).tolist() == [0, 0]
    assert exits_per_frame(pd.DataFrame({"frame": [0]}), 0, 2).tolist() == [0, 0, 0]


def test_initial_count_adds_the_particles_that_left_to_a_later_count():
    """Ten particles leave one per frame from frame 5; two are hidden in the pile (not
    detected) in frames 0-3. The largest of the first counts says 8; the count at frame
    4 plus none left says 10, as does every later count plus those tracked out."""
    from clogkit.hopper import Hopper, PixelFrame
    from clogkit.vision.trial import classify_trial

    rows = []
    for p in range(10):
        leave = 5 + p
        for f in range(20):
            if p < 2 and f < 4:
                continue  # hidden
            if f < leave + 2:
                rows.append((f, p, f < leave))
    tracks = _tracks(rows)
    counts = np.bincount(tracks.loc[tracks["in_hopper"], "frame"], minlength=20)
    assert counts[:3].max() == 8
    tracks = tracks.assign(x=100.0, y=100.0, vx=0.0, vy=0.0)
    res = classify_trial(
        counts,
        tracks,
        0,
        19,
        d=10.0,
        hopper=Hopper(exit_width=2.0, wall_angle_deg=34.0, funnel_height=20.0),
        pixel_frame=PixelFrame(origin_px=(100.0, 200.0), px_per_unit=5.0, flow="down"),
        still_frames=3,
    )
    assert res.outcome == "drained"
    assert res.n_initial == 10
