"""Detection on synthetic frames with known truth, and on a real photograph (coins)."""

import numpy as np
import pandas as pd
import pytest
from scipy.spatial import cKDTree

from clogkit.artificial import scatter_frame, score_detections, synthetic_frame
from clogkit.errors import ParameterError
from clogkit.vision.detect import Detector, locate, size_summary
from clogkit.vision.hopper_fit import HopperFit, WallLine, chamber_flags


def _true_fit(sf):
    return HopperFit(
        hopper=sf.hopper,
        pixel_frame=sf.pixel_frame,
        left_corner=(0, 0),
        right_corner=(1, 0),
        left_wall=WallLine(0, 0, 1, 0),
        right_wall=WallLine(0, 0, 1, 0),
    )


def _score(found, truth):
    """The one scorer (reach 0.25 d, truth's in_view particles), plus the count ratio."""
    s = score_detections(found, truth, reach=0.25)
    return {**s, "count_ratio": s["n_found"] / s["n_truth"]}


@pytest.mark.parametrize("material", ["emulsion", "hydrogel"])
@pytest.mark.parametrize(("noise", "blur", "seed"), [(0.02, 0.8, 1), (0.04, 1.5, 2)])
def test_dense_pile_meets_targets(material, noise, blur, seed):
    sf = synthetic_frame(
        (512, 512),
        material=material,
        diameter=24.0,
        noise=noise,
        blur=blur,
        illumination=0.15,
        seed=seed,
    )
    assert len(sf.truth) > 200  # dense: several hundred touching particles
    found = Detector(look="ring")(sf.image)
    # the pipeline drops detections inside the wall material (not particles)
    in_material, _, _ = chamber_flags(found, _true_fit(sf))
    found = found[~in_material]
    s = _score(found, sf.truth)
    assert s["recall"] >= 0.99
    assert s["precision"] >= 0.99
    assert s["centre_error"] <= 0.05
    assert abs(s["d_error"]) <= 0.02
    assert abs(s["count_ratio"] - 1) <= 0.01


def test_isolated_particles_sized_as_disks():
    image, truth = scatter_frame((256, 256), material="emulsion", diameter=30.0, n=15, seed=3)
    found = locate(image, look="disk")
    # plain disk look sees the inner edge of the rim: consistent, just smaller
    assert len(found) == len(truth)
    s = score_detections(found, truth, shape=image.shape[:2])
    assert s["recall"] == 1.0
    assert s["centre_error"] < 0.05


@pytest.mark.parametrize("variant", ["grey", "inverted", "colour"])
def test_coins_photograph_counted(coins, variant):
    # skimage's coins photograph: 24 coins (counted by eye), 4 rows of 6
    img = coins
    if variant == "inverted":
        img = 255 - img
    elif variant == "colour":
        c = img.astype(float) / 255
        img = (np.stack([0.2 + 0.8 * c, 0.5 * c, 0.9 - 0.7 * c], -1) * 255).astype(np.uint8)
    found = locate(img)
    assert len(found) == 24
    _, d, _ = size_summary(found)
    assert 35 < d < 55  # coins are ~40-50 px across in that photograph


def test_polarity_auto_follows_inversion(coins):
    img = coins
    assert Detector().calibrate(img).polarity == "bright"
    assert Detector().calibrate(255 - img).polarity == "dark"


@pytest.mark.xfail(
    strict=True,
    raises=AssertionError,
    reason="issue #13: the auto look keeps the orientation whose circles explain the most "
    "area (sum of seen x r^2), so one large faint circle outweighs small strong particles",
)
def test_polarity_is_not_decided_by_one_faint_circle():
    """Five bright disks (72 grey levels above the background) and one dark disk 1 grey
    level deep, ten times their radius, in pixel noise of 1 grey level: the five are the
    particles. Today the dark disk alone is returned (its rim is significant, snr 10, and
    its area is 70 times the five's). Tried (2026-12-24, not kept): ranking the
    orientations by rim evidence (sum of seen x snr, x r, x r snr) instead of area; each
    flipped a photograph the area rule gets right (the small oil droplets, the oil
    droplets) or left this case unfixed once the dark disk is 3 grey levels deep."""
    import cv2

    rng = np.random.default_rng(0)
    img = np.full((500, 500), 128.0, np.float32)
    centres = [(100, 100), (250, 80), (400, 150), (120, 380), (300, 300)]
    for x, y in centres:
        cv2.circle(img, (x, y), 6, 200.0, -1, cv2.LINE_AA)
    cv2.circle(img, (400, 380), 50, 127.0, -1, cv2.LINE_AA)
    img = cv2.GaussianBlur(img, (0, 0), 1.2) + rng.normal(0, 1.0, img.shape)
    found = locate(np.clip(img, 0, 255).astype(np.uint8))
    truth = pd.DataFrame({"x": [c[0] for c in centres], "y": [c[1] for c in centres]})
    truth["r"] = 6.0
    s = score_detections(found, truth, shape=img.shape)
    assert s["recall"] == 1.0 and s["precision"] == 1.0


def test_frame_edge_particles_flagged():
    sf = synthetic_frame((256, 256), material="hydrogel", diameter=24.0, seed=4)
    crop = sf.image[:, 40:]
    found = Detector(look="ring")(crop)
    cut = found[(found["x"] - found["r"] < 0)]
    assert cut["edge"].all()
    # a cut particle is sized from its visible arc, not shrunk to fit the frame
    truth = sf.truth.assign(x=sf.truth["x"] - 40)
    near = truth[(truth["x"] > 0) & (truth["x"] - truth["r"] < 0)]
    if len(cut) and len(near):
        dist, idx = cKDTree(near[["x", "y"]].to_numpy()).query(cut[["x", "y"]].to_numpy())
        ok = dist < 3
        ratio = cut["r"].to_numpy()[ok] / near["r"].to_numpy()[idx[ok]]
        assert np.all(np.abs(ratio - 1) < 0.1)


def _sparse_plain_disks(radius, polarity, seed=0):
    # sixteen plain grey disks, far apart, in a frame that is mostly noisy background
    # (blur 0.7 px, noise 2 grey levels): the small, sparse case a calibration scan meets
    import cv2

    rng = np.random.default_rng(seed)
    size = 300
    yy, xx = np.mgrid[:size, :size]
    img = np.full((size, size), 120.0)
    x = 40.0 + 60.0 * np.repeat(np.arange(4), 4) + rng.random(16)
    y = 40.0 + 60.0 * np.tile(np.arange(4), 4) + rng.random(16)
    level = 40.0 if polarity == "dark" else 220.0
    for cx, cy in zip(x, y):
        cover = np.clip(radius - np.hypot(xx - cx, yy - cy) + 0.5, 0.0, 1.0)
        img = img * (1 - cover) + level * cover
    img = cv2.GaussianBlur(img, (0, 0), 0.7) + rng.normal(0.0, 2.0, img.shape)
    truth = pd.DataFrame({"x": x, "y": y, "r": radius})
    return np.clip(np.rint(img), 0, 255).astype(np.uint8), truth


@pytest.mark.parametrize("look", ["disk", "ring", "core", "bead"])
@pytest.mark.parametrize(("radius", "polarity"), [(5.0, "dark"), (8.0, "bright")])
def test_single_scale_looks_find_sparse_small_disks_not_noise(look, radius, polarity):
    # before the edge-noise test (detect.above_noise) the disk and ring looks' size scans
    # chose the noise's scale here: 1763 (disk) and 2534 (ring) circles for 16 disks of
    # r = 5 px, 103 for r = 8 px (disk), or the right disks 17 % too large (ring)
    image, truth = _sparse_plain_disks(radius, polarity)
    found = locate(image, look=look)
    s = score_detections(found, truth, shape=image.shape)
    assert len(found) == len(truth)
    assert s["recall"] == 1.0
    assert abs(found["r"].mean() / radius - 1) <= 0.04


@pytest.mark.parametrize("look", ["disk", "ring", "core", "bead"])
def test_single_scale_looks_find_nothing_in_pure_noise(look):
    # the core look (the grey videos' own) found 1911 circles here before the
    # edge-noise test: its contrast floor is a fraction of the 1-99 % range, the noise's
    image = np.clip(np.random.default_rng(1).normal(128, 10, (512, 512)), 0, 255)
    with pytest.raises(ParameterError, match="no particles"):
        locate(image.astype(np.uint8), look=look)


def test_ring_look_rim_from_free_edges_where_few_pairs_touch():
    # 20 of clogkit.artificial's wide-rim hydrogel beads in a hopper: too few touching
    # pairs for contact_rim_width, and the detection rays (to 1.3 inner radii) end
    # inside the rim; the rim then comes from rays cast past it on free edges. Before,
    # the fallback read the rise after the rim on four circles that were not beads
    # (rim 1.23 px, radii 11.5 % small), and refusing those (detect.above_noise) left
    # no rise at all (rim 0, the bead look chosen, the arch of 3 read as 0)
    from clogkit.artificial import synthetic_video

    sv = synthetic_video(
        (256, 256),
        material="hydrogel",
        outcomes=("clogged",),
        arch_sizes=(3,),
        diameter=20.0,
        n=20,
        seed=16,
        exit_width=44.0,
        settle_frames=12,
    )
    truth = sv.truth[sv.truth["frame"] == 0]
    found = Detector(look="ring")(sv.frames[0])
    found = found[~found["edge"]]
    assert len(found) == len(truth)
    assert abs(found["r"].mean() / truth["r"].mean() - 1) <= 0.04


def test_blank_image_raises():
    with pytest.raises(ParameterError):
        locate(np.full((64, 64), 100, np.uint8))


def _painted_beads(seed):
    # the renderer's hydrogel look (clogkit.sim.render_kernels.paint_hydrogel: thin dark
    # rim, specular highlight, translucent overlaps) on a dense pile with known truth
    import cv2

    from clogkit.sim.render_kernels import paint_hydrogel

    sf = synthetic_frame((320, 320), material="emulsion", diameter=16.0, seed=seed)
    t = sf.truth
    canvas = np.empty((320, 320, 3), np.float32)
    canvas[:] = (228.0, 230.0, 222.0)
    paint_hydrogel(
        canvas,
        np.array(t["x"], dtype=float),  # writable, as clogkit's own calls
        np.array(t["y"], dtype=float),
        np.array(t["r"], dtype=float),
        np.array([70.0, 175.0, 80.0]),
        np.array([25.0, 100.0, 40.0]),
        0.6,
        40.0,
        1.0,
    )
    canvas = cv2.GaussianBlur(canvas, (0, 0), 0.6)
    canvas += np.random.default_rng(seed).normal(0, 3.0, canvas.shape).astype(np.float32)
    return np.clip(canvas, 0, 255).astype(np.uint8), t


@pytest.mark.parametrize("seed", [1, 2])
def test_bead_look_on_rendered_hydrogel(seed):
    image, truth = _painted_beads(seed)
    found = Detector(look="bead")(image)
    s = _score(found, truth)
    assert Detector(look="bead").calibrate(image).polarity == "dark"
    # measured 0.92-1.00 (targets 0.99 not yet met on this look: see video_analysis.md)
    assert s["recall"] >= 0.9
    assert s["precision"] >= 0.9
    assert s["centre_error"] <= 0.05
    assert abs(s["d_error"]) <= 0.05


@pytest.mark.parametrize(("spacing", "limit"), [(30.0, 0.01), (16.0, 0.01), (14.0, 0.025)])
def test_bead_look_size_isolated_touching_overlapping(spacing, limit):
    # a square lattice of the renderer's beads (r = 8 px): apart, touching, and
    # overlapping by 12.5 % of the diameter (as in the simulator's piles at g/F0 = 0.1).
    # Overlaps push the steepest edge outward (a doubly tinted lens on the inside); with
    # the old ray smoothing (sigma r/12) the overlapping lattice came out 3.3 % too large.
    import cv2

    from clogkit.sim.render_kernels import paint_hydrogel

    rng = np.random.default_rng(0)
    size, radius = 300, 8.0
    ticks = spacing * np.arange(1, int(size / spacing))
    gx, gy = np.meshgrid(ticks, ticks)
    x = gx.ravel() + rng.uniform(-0.5, 0.5, gx.size)
    y = gy.ravel() + rng.uniform(-0.5, 0.5, gy.size)
    canvas = np.empty((size, size, 3), np.float32)
    canvas[:] = (235.0, 235.0, 228.0)
    green, rim = np.array([70.0, 175.0, 80.0]), np.array([25.0, 100.0, 40.0])
    paint_hydrogel(canvas, x, y, np.full(x.size, radius), green, rim, 0.6, 40.0, 1.0)
    canvas = cv2.GaussianBlur(canvas, (0, 0), 0.6)
    canvas += rng.normal(0, 3.0, canvas.shape).astype(np.float32)
    image = np.clip(canvas, 0, 255).astype(np.uint8)
    found = Detector(look="bead")(image)
    found = found[~found["edge"]]
    assert len(found) == x.size
    assert abs(found["r"].mean() / radius - 1) <= limit


def test_compete_gives_back_the_circles_of_an_outline_that_loses():
    """A large faint circle around three separate beads (too sparse to be a cluster
    outline) would make them its cores; when it then loses the overlap test to a stronger
    neighbour, the beads are particles again (before, all four vanished)."""
    from clogkit.vision.looks.auto import compete

    df = pd.DataFrame(
        {
            "x": [100.0, 80.0, 120.0, 100.0, 168.0],
            "y": [100.0, 100.0, 100.0, 80.0, 100.0],
            "r": [50.0, 10.0, 10.0, 10.0, 40.0],
            "seen": [0.7, 0.9, 0.9, 0.9, 1.0],
            "snr": [2.0, 8.0, 8.0, 8.0, 100.0],
        }
    )
    kept = compete(df)
    assert sorted(kept["r"].tolist()) == [10.0, 10.0, 10.0, 40.0]
    # without the stronger neighbour the outline is a particle and the beads its cores
    alone = compete(df.iloc[:4])
    assert alone["r"].tolist() == [50.0]


def _dedupe_reference(df, reach, by_evidence):
    """``_dedupe`` as first written: every row in order of merit, its neighbours by a
    ball query of its own."""
    import math

    if len(df) < 2:
        return df
    if by_evidence:
        order = np.argsort(-(df["score"].to_numpy() * df["contrast"].to_numpy()), kind="stable")
    else:
        order = np.lexsort((-df["contrast"].to_numpy(), -df["score"].to_numpy()))
    df = df.iloc[order].reset_index(drop=True)
    pts, r = df[["x", "y"]].to_numpy(), df["r"].to_numpy()
    tree, keep = cKDTree(pts), np.ones(len(df), dtype=bool)
    for i in range(len(df)):
        if keep[i]:
            for j in tree.query_ball_point(pts[i], reach * max(r[i], float(np.max(r)))):
                if j > i and keep[j] and math.dist(pts[i], pts[j]) < reach * max(r[i], r[j]):
                    keep[j] = False
    return df[keep]


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize(("reach", "by_evidence"), [(0.6, False), (1.15, True)])
def test_dedupe_keeps_the_rows_of_the_per_row_search(seed, reach, by_evidence):
    """The pair-list ``_dedupe`` keeps exactly the rows of the per-row search it
    replaced, on crowded fields of circles of every size with ties in merit."""
    from clogkit.vision.detect import _dedupe

    rng = np.random.default_rng(seed)
    n = 800
    df = pd.DataFrame(
        {
            "x": rng.uniform(0, 300, n),
            "y": rng.uniform(0, 300, n),
            "r": rng.uniform(3, 20, n),
            "score": rng.integers(10, 33, n) / 32,  # ties
            "contrast": np.round(rng.uniform(0.1, 1, n), 1),
        }
    )
    got, want = (
        _dedupe(df, reach=reach, by_evidence=by_evidence),
        _dedupe_reference(df, reach, by_evidence),
    )
    assert 0 < len(got) < n
    pd.testing.assert_frame_equal(got, want)


@pytest.mark.parametrize("seed", [0, 1])
def test_overlap_with_found_beads_is_the_pairwise_test(seed):
    """``bead._overlaps_found`` (a tree query) is the all-pairs test: centre distance
    below the sum of the radii, nan circles overlapping nothing."""
    from clogkit.vision.looks.bead import _overlaps_found

    rng = np.random.default_rng(seed)
    ref = {k: rng.uniform(0, 400, 500) for k in ("x", "y")}
    ref["r"] = rng.uniform(2, 15, 500)
    ref["r"][:5] = np.nan
    ref["x"][5:8] = np.nan
    circles = np.column_stack([rng.uniform(0, 400, (300, 2)), rng.uniform(3, 30, 300)])
    with np.errstate(invalid="ignore"):
        gap = np.hypot(ref["x"][:, None] - circles[:, 0], ref["y"][:, None] - circles[:, 1])
        want = (gap < ref["r"][:, None] + circles[:, 2]).any(axis=1)
    got = _overlaps_found(ref, circles)
    assert np.array_equal(got, want) and 0 < got.sum() < 500


def _disks_and_specks(seed=0):
    """12 dark disks of r 40 px and 8 dark specks of r 4 px (specks of dirt), 600² px,
    blur 1 px, noise 2 levels; the frame and both truths."""
    import cv2

    rng = np.random.default_rng(seed)
    img = np.full((600, 600), 150.0, np.float32)
    disks = np.array(
        [(100 + 130 * i + rng.uniform(-5, 5), 100 + 130 * j) for i in range(4) for j in range(3)]
    )
    for x, y in disks:
        cv2.circle(img, (int(x * 16), int(y * 16)), 40 * 16, 60.0, -1, cv2.LINE_AA, shift=4)
    specks = np.array(
        [(165 + 130 * i, 490 + rng.uniform(-20, 20)) for i in range(4)]
        + [(165 + 130 * i, 165) for i in range(4)]
    )
    for x, y in specks:
        cv2.circle(img, (int(x * 16), int(y * 16)), 4 * 16, 60.0, -1, cv2.LINE_AA, shift=4)
    img = cv2.GaussianBlur(img, (0, 0), 1.0) + rng.normal(0.0, 2.0, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8), disks, specks


def test_circles_far_smaller_than_the_frames_particles_are_not_particles():
    """Without a hint, circles under a quarter of the radius that holds half the frame's
    particle area are dropped (specks beside particles ten times their size: on PeGS2's
    photograph two bright spots on the box's frame, precision 0.935 -> 1.000); with a
    diameter range that takes them in, the user's range decides and they are kept."""
    from clogkit.vision.looks.auto import population_radius

    img, disks, specks = _disks_and_specks()
    both = locate(img, diameter=(6.0, 100.0))
    near = cKDTree(both[["x", "y"]].to_numpy())
    assert (near.query(specks)[0] < 2.0).all()  # the specks are round and strong
    assert (near.query(disks)[0] < 2.0).all()
    found = locate(img)
    assert len(found) == len(disks)
    assert (cKDTree(found[["x", "y"]].to_numpy()).query(disks)[0] < 2.0).all()
    assert population_radius(both["r"]) > 35.0


def test_a_region_of_another_shape_is_refused():
    """``Detector(...)(image, region=...)``: a region that is not the image's size gets a
    one-line error naming both sizes."""
    img, _, _ = _disks_and_specks()
    with pytest.raises(ParameterError, match="the region is 10x20 px, the image 600x600"):
        Detector(look="bead")(img, region=np.ones((20, 10), dtype=bool))
