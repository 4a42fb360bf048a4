"""The synthetic-frame and synthetic-video generator itself."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from clogkit.arch import find_arch
from clogkit.artificial import (
    arch_positions,
    make_hopper,
    pack_disks,
    synthetic_frame,
    synthetic_video,
)
from clogkit.errors import ParameterError


def test_frame_is_seeded_and_has_truth():
    a = synthetic_frame((200, 200), material="emulsion", diameter=20.0, seed=3)
    b = synthetic_frame((200, 200), material="emulsion", diameter=20.0, seed=3)
    assert np.array_equal(a.image, b.image)
    assert a.image.ndim == 2 and a.pixel_frame.flow == "up"
    h = synthetic_frame((200, 200), material="hydrogel", diameter=20.0, seed=3)
    assert h.image.shape == (200, 200, 3) and h.pixel_frame.flow == "down"
    assert {"x", "y", "r", "edge", "wall", "in_view", "in_hopper"} <= set(a.truth.columns)
    assert a.material == "emulsion" and h.material == "hydrogel"


def test_the_old_look_keyword_still_works_with_a_warning():
    """``look=`` meant the material here; it is kept one release as a deprecated alias."""
    new = synthetic_frame((96, 96), material="hydrogel", diameter=20.0, seed=3)
    with pytest.warns(DeprecationWarning, match="look is the old name of material"):
        old = synthetic_frame((96, 96), look="hydrogel", diameter=20.0, seed=3)
    assert np.array_equal(old.image, new.image) and old.material == "hydrogel"
    with pytest.raises(ParameterError, match="give one, not both"):
        synthetic_frame((96, 96), look="hydrogel", material="emulsion")
    with pytest.raises(ParameterError, match="material must be one of emulsion, hydrogel"):
        synthetic_frame((96, 96), material="ring")


def test_packing_is_dense_inside_and_nearly_overlap_free():
    hopper, _ = make_hopper((512, 512), exit_width=30.0)
    pile = pack_disks(hopper, 300, mean_radius=10.0, polydispersity=0.03, seed=1)
    pts = pile[["x", "y"]].to_numpy()
    r = pile["r"].to_numpy()
    assert hopper.contains(pts, radius=0.9 * r).all()
    dist, idx = cKDTree(pts).query(pts, k=2)
    gap = dist[:, 1] - r - r[idx[:, 1]]
    assert np.median(np.abs(gap)) < 0.1 * 10.0  # touching neighbours
    assert gap.min() > -0.15 * 10.0  # small residual compression only
    assert abs(r.std() / r.mean() - 0.03) < 0.01


@pytest.mark.parametrize("k", [1, 2, 3, 5])
def test_scripted_arch_is_the_arch(k):
    hopper, _ = make_hopper((512, 512), exit_width=(0.8 if k == 1 else 0.9 * k) * 20.0)
    radii = np.full(k, 10.0) if k > 1 else np.array([12.0])
    pos = arch_positions(hopper, radii)
    found = find_arch(pos[:, 0], pos[:, 1], radii, hopper, contact_tolerance=1e-6)
    assert list(found) == list(range(k))


def test_arch_impossible_raises():
    hopper, _ = make_hopper((256, 256), exit_width=40.0)
    with pytest.raises(ParameterError):
        arch_positions(hopper, np.array([10.0]))


@pytest.mark.slow
def test_video_truth_drains_and_clogs():
    sv = synthetic_video(
        (256, 256),
        material="hydrogel",
        outcomes=("clogged", "drained"),
        arch_sizes=(2,),
        diameter=20.0,
        n=40,
        seed=2,
        exit_width=26.0,
    )
    t = sv.trials
    assert list(t["outcome"]) == ["clogged", "drained"]
    assert t["arch_size"].iloc[0] == 2 and t["n_remaining"].iloc[0] > 0
    assert t["n_remaining"].iloc[1] == 0
    last = sv.truth[sv.truth["frame"] == t["end_frame"].iloc[0]]
    assert set(t["arch"].iloc[0]) <= set(last["particle"])
    assert len(sv.frames) == t["end_frame"].iloc[-1] + 1
