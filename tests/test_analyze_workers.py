"""``clogkit analyze --workers``: 1 worker or many write the same trials table, rows in
the order of the sources (workers finish in any order)."""

from __future__ import annotations

import pandas as pd
import pytest

from clogkit.artificial import synthetic_video
from clogkit.io.video import write_video
from clogkit.vision.analyze import AnalyzeOptions, analyze_paths


@pytest.mark.slow
def test_two_workers_write_the_rows_of_one_in_the_sources_order(tmp_path):
    video = synthetic_video(
        (160, 160),
        material="emulsion",
        outcomes=("drained",),
        diameter=16.0,
        n=12,
        seed=3,
        exit_width=2.4 * 16.0,
    )
    frames = list(video.frames)
    folder = tmp_path / "videos"
    folder.mkdir()
    # the first source takes longest (its last frame held for twice the video), so with two workers
    # the second one finishes first
    write_video(folder / "a_long.avi", frames + [frames[-1]] * (2 * len(frames)), fps=10.0)
    write_video(folder / "b_short.avi", frames, fps=10.0)
    tables = {}
    for workers in (1, 2):
        table, failures = analyze_paths(
            [folder], tmp_path / f"out{workers}", options=AnalyzeOptions(), workers=workers
        )
        assert failures == []
        tables[workers] = table
        on_disk = pd.read_csv(tmp_path / f"out{workers}" / "trials.csv")
        assert list(on_disk["trial"]) == list(table["trial"])
    assert [t.split("#")[0] for t in tables[2]["trial"]] == ["a_long", "b_short"]
    pd.testing.assert_frame_equal(
        tables[1].drop(columns="source"), tables[2].drop(columns="source")
    )
    assert list(tables[1]["source"]) == list(tables[2]["source"])
