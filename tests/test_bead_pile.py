"""The bead look in piles of overlapping translucent beads (issue #14).

A bead lying under others shares a doubly tinted lens with each: its edges there are
weaker (slope times the neighbour's transmission, and the lens blur), so its vote peak
or its edge contrast can fall under the thresholds the look calibrated on the frame's
typical bead. The look's second pass takes such candidates down to a third of both
thresholds, only where they overlap a bead already found (the excuse for the weaker
evidence), and keeps each on rim rays of its own: on its fitted circle and on no found
bead's rim (a phantom circle in the gaps of a pile is made of its neighbours' rims).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from clogkit.vision.detect import Detector


def _pile(contact, *, seed, r=8.0, nx=8, ny=5, jitter=1.0, spread=0.15):
    """Centres and radii of a jittered hexagonal pile, centre distance ``contact × 2r``."""
    rng = np.random.default_rng(seed)
    step = contact * 2.0 * r
    xs, ys = [], []
    for j in range(ny):
        for i in range(nx):
            xs.append(30.0 + i * step + (step / 2.0 if j % 2 else 0.0))
            ys.append(30.0 + j * step * math.sqrt(3.0) / 2.0)
    n = len(xs)
    xs = np.array(xs) + rng.normal(0.0, jitter, n)
    ys = np.array(ys) + rng.normal(0.0, jitter, n)
    return xs, ys, r * (1.0 + rng.uniform(-spread, spread, n))


def _draw(xs, ys, rs, shape, *, transmission, seed, blur=0.8, noise=1.5):
    """8-bit RGB frame of the flat beads of test_bead_edge on a level of 200, with noise."""
    from test_bead_edge import _beads

    img = _beads(xs, ys, rs, transmission=transmission, blur=blur, shape=shape) * 200.0
    img += np.random.default_rng(seed).normal(0.0, noise, shape)
    grey = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    return np.dstack([grey] * 3)


def _scores(contact, seed, transmission):
    xs, ys, rs = _pile(contact, seed=seed)
    img = _draw(xs, ys, rs, (140, 230), transmission=transmission, seed=seed)
    found = Detector(look="bead")(img)
    dist = np.hypot(found["x"].to_numpy()[:, None] - xs, found["y"].to_numpy()[:, None] - ys)
    recall = float(np.mean(dist.min(axis=0) < 0.5 * rs))
    precision = float(np.mean(dist.min(axis=1) < 0.25 * 2.0 * rs[dist.argmin(axis=1)]))
    return recall, precision


def test_beads_under_others_are_found_and_gaps_give_no_phantoms():
    """Eight piles (centre distances 0.85 and 0.9 of the radii's sum, bead transmission
    0.4 to 0.75, 40 beads each, radii ±15 %): pooled recall >= 0.95 (0.88 with the first
    pass only: 0.625 and 0.70 on the darkest beads), no pile under 0.9, precision 1."""
    recalls, precisions = [], []
    for contact in (0.85, 0.9):
        for seed in range(4):
            rec, prec = _scores(contact, seed, (0.6, 0.4, 0.75)[seed % 3])
            recalls.append(rec)
            precisions.append(prec)
    assert np.mean(recalls) >= 0.95, recalls
    assert min(recalls) >= 0.9, recalls
    assert min(precisions) == 1.0, precisions


@pytest.mark.parametrize("transmission", [0.4, 0.75])
def test_touching_beads_give_no_phantom_in_the_gaps(transmission):
    """Beads just touching (no overlap): every bead found, and no circle in the gaps,
    where the second pass has no overlap to excuse a weak candidate."""
    rec, prec = _scores(1.0, 5, transmission)
    assert rec == 1.0 and prec == 1.0


def test_own_rim_rays_counts_only_edges_no_found_bead_explains():
    """Rays whose edge is on the candidate's circle count, unless the edge is on a found
    bead's rim too (within 0.1 of its radius)."""
    from clogkit.vision.looks.bead import own_rim_rays

    n_rays = 32
    theta = 2.0 * math.pi * np.arange(n_rays) / n_rays
    ref = {
        "x": np.array([0.0]),
        "y": np.array([0.0]),
        "r": np.array([8.0]),
        "ray_x": np.array([0.0]),
        "ray_y": np.array([0.0]),
        "tolerance": np.array([0.6]),
        "edge": np.full((1, n_rays), 8.0),
    }
    assert own_rim_rays(ref, np.empty((0, 3)))[0] == n_rays
    # a found bead whose rim passes through the candidate's rim on its right half
    right = np.cos(theta) > 0.0
    ref["edge"] = np.where(right, 8.0, 3.0)[None, :]  # left rays: edge off the circle
    assert own_rim_rays(ref, np.empty((0, 3)))[0] == right.sum()
    # the same right-half edges as the rim of a circle centred on the candidate's: all
    # explained
    assert own_rim_rays(ref, np.array([[0.0, 0.0, 8.0]]))[0] == 0
    # a neighbour far away explains nothing
    assert own_rim_rays(ref, np.array([[100.0, 0.0, 8.0]]))[0] == right.sum()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_own_rim_rays_equals_every_pair_tested(seed):
    """own_rim_rays tests only the found beads a candidate's rays can reach: its counts
    are those of testing every edge against every found bead (the reference below), on
    a crowded random field with nan rays and centres, long rays and beads of every size."""
    from clogkit.vision.looks.bead import BEAD_EXPLAINED_REACH, own_rim_rays

    rng = np.random.default_rng(seed)
    n, n_rays = 300, 32
    theta = 2.0 * math.pi * np.arange(n_rays) / n_rays
    x, y = rng.uniform(0, 200, n), rng.uniform(0, 200, n)
    r = rng.uniform(4, 20, n)
    edge = r[:, None] * rng.uniform(0.5, 1.6, (n, n_rays))
    edge[rng.random((n, n_rays)) < 0.1] = np.nan
    edge[:3] = np.nan  # candidates without an edge
    x[3] = np.nan  # and one without a centre
    ref = {
        "x": x + rng.normal(0, 0.5, n),
        "y": y + rng.normal(0, 0.5, n),
        "r": r,
        "ray_x": x,
        "ray_y": y,
        "tolerance": np.full(n, 0.6),
        "edge": edge,
    }
    # found beads: some where the candidates are (their rims explain edges), some apart
    pick = rng.choice(n, 80, replace=False)
    circles = np.column_stack(
        [
            np.r_[x[pick] + rng.normal(0, 1, 80), rng.uniform(0, 200, 40)],
            np.r_[y[pick] + rng.normal(0, 1, 80), rng.uniform(0, 200, 40)],
            np.r_[r[pick] * rng.uniform(0.9, 1.1, 80), rng.uniform(3, 40, 40)],
        ]
    )
    px = x[:, None] + edge * np.cos(theta)[None, :]
    py = y[:, None] + edge * np.sin(theta)[None, :]
    with np.errstate(invalid="ignore"):
        on_own = np.abs(np.hypot(px - ref["x"][:, None], py - ref["y"][:, None]) - r[:, None])
        on_own = on_own <= 0.6
        explained = np.zeros_like(on_own)
        for cx, cy, cr in circles:
            explained |= np.abs(np.hypot(px - cx, py - cy) - cr) <= BEAD_EXPLAINED_REACH * cr
    want = np.sum(on_own & ~explained & np.isfinite(edge), axis=1)
    got = own_rim_rays(ref, circles)
    assert np.array_equal(got, want)
    assert 0 < np.sum(explained & on_own)  # the field exercises the explained edges


def _crystal(r, spacing, blur, *, seed=0, size=300):
    """A hexagonal crystal of the second world's beads (``hopper_world``'s optics: colour
    absorption, a dark rim, a highlight), centre distance ``spacing × 2r``, radii ±5 %,
    on a level of 200 with 2 levels of noise; the frame and the true centres."""
    import cv2

    from clogkit.artificial.hopper_world import _draw_particles

    rng = np.random.default_rng(seed)
    step = 2.0 * r * spacing
    pts = [
        (20 + i * step + (step / 2 if j % 2 else 0), 20 + j * step * math.sqrt(3.0) / 2)
        for j in range(int(size / (step * 0.866)))
        for i in range(int(size / step))
    ]
    pts = np.array([p for p in pts if p[0] < size - 20 and p[1] < size - 20])
    pts += rng.normal(0.0, 0.2, pts.shape)
    img = np.full((size, size, 3), 200.0, np.float32)
    radii = r * (1.0 + 0.05 * rng.standard_normal(len(pts)))
    _draw_particles(img, pts[:, 0], pts[:, 1], radii, "hydrogel")
    img = cv2.GaussianBlur(img, (0, 0), blur)
    img = np.clip(np.rint(img + rng.normal(0.0, 2.0, img.shape)), 0, 255).astype(np.uint8)
    return img, pts


@pytest.mark.parametrize(("r", "spacing"), [(8.0, 1.0), (12.0, 1.0), (12.0, 0.96), (12.0, 0.9)])
def test_crystal_of_second_world_beads_found_whole(r, spacing):
    """Crystals that fill the frame (143-314 beads, touching or overlapping by up to 10 %
    of d, blur 0.7 px): >= 96 % found and no false circle. The edge-noise test's map is the
    3x3 estimate alone: raised to the halving's estimate, as the auto look's pyramid is,
    it reads the crystal's own structure as 4-6 times the noise, and the r = 8 px case
    here finds 182 of 314. Crystals the bead look does not find whole (more blur, or
    r = 8 px overlapping) are in docs/video_analysis.md."""
    from scipy.spatial import cKDTree

    img, pts = _crystal(r, spacing, 0.7)
    found = Detector(look="bead")(img)
    found = found[~found["edge"]]
    dist, _ = cKDTree(pts).query(found[["x", "y"]].to_numpy())
    hit = dist <= 0.5 * r
    assert hit.sum() >= 0.96 * len(pts), (int(hit.sum()), len(pts))
    assert (~hit).sum() == 0


def test_colour_looks_that_disagree_on_size_give_the_larger_particles():
    """On a blurred crystal of overlapping 24 px beads (blur 1.4 px, spacing 0.9) the bead
    look calibrates on the beads' inner structure (d 15.3 px, 42 false circles) and the
    ring look on the beads (d 25.6 px, none false). `analyze`'s choice of colour look
    used to keep the bead look whenever the two disagreed; the larger circles are the
    particles."""
    from scipy.spatial import cKDTree

    from clogkit.vision.analyze import _colour_detector

    r = 12.0
    img, pts = _crystal(r, 0.9, 1.4)
    detector = _colour_detector(img, None)
    assert abs(detector.settings.diameter / (2.0 * r) - 1) <= 0.1
    found = detector(img)
    found = found[~found["edge"]]
    dist, _ = cKDTree(pts).query(found[["x", "y"]].to_numpy())
    assert (dist > 0.5 * r).sum() == 0


def _second_world_pile(contact, seed):
    """A jittered hexagonal pile (12 × 8 beads, radii ±15 %, centre distance ``contact ×
    2r``) of the second world's beads, drawn in painter's order (each bead darkens those
    under it), blur 0.7 px, 2 levels of noise; the frame and the truth."""
    import cv2

    from clogkit.artificial.hopper_world import _draw_particles

    xs, ys, rs = _pile(contact, seed=seed, nx=12, ny=8)
    img = np.full((175, 250, 3), 200.0, np.float32)
    _draw_particles(img, xs, ys, rs, "hydrogel")
    img = cv2.GaussianBlur(img, (0, 0), 0.7)
    img += np.random.default_rng(seed).normal(0.0, 2.0, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8), xs, ys, rs


def _pile_recall(monkeypatch, rounds):
    import clogkit.vision.looks.bead as bead

    monkeypatch.setattr(bead, "BEAD_HOLE_ROUNDS", rounds)
    hits, n, false = 0, 0, 0
    for contact in (0.85, 0.9):
        for seed in range(4):
            img, xs, ys, rs = _second_world_pile(contact, seed)
            found = Detector(look="bead")(img)
            fx, fy = found["x"].to_numpy()[:, None], found["y"].to_numpy()[:, None]
            dist = np.hypot(fx - xs, fy - ys)
            hits += int(np.sum(dist.min(axis=0) < 0.5 * rs))
            n += len(xs)
            false += int(np.sum(dist.min(axis=1) > 0.5 * rs[dist.argmin(axis=1)]))
    return hits / n, false


def test_beads_whose_votes_make_no_peak_are_found_in_the_holes_they_leave(monkeypatch):
    """In piles of the second world's beads overlapping by 10-15 % of d, a bead under
    its neighbours can collect so few votes that its neighbours' swamp them: no vote
    peak of its own, so neither pass sees it. The hole it leaves among the beads found
    is searched (``hole_centres``): pooled recall 0.954 (0.906 without the hole search,
    ``BEAD_HOLE_ROUNDS = 0``), no false circle either way."""
    recall, false = _pile_recall(monkeypatch, 4)
    assert recall >= 0.94 and false == 0, (recall, false)
    without, false0 = _pile_recall(monkeypatch, 0)
    assert without <= recall - 0.03 and false0 == 0, (without, recall)


def test_a_wall_bounds_the_holes_as_the_beads_do():
    """A bead missing from the row against a wall leaves no hole while the wall's side
    is open space; with the chamber given (``free``), the wall encloses it."""
    from clogkit.vision.looks.bead import hole_centres

    r = 10.0
    sites = [
        (30 + 20 * i + (10 if j % 2 else 0), 30 + 17.32 * j) for j in range(4) for i in range(8)
    ]
    circles = np.array([(x, y, r) for x, y in sites if (x, y) != (90, 30.0)])
    free = np.ones((120, 220), dtype=bool)
    free[:20] = False  # the wall: its face touches the first row
    x, y = hole_centres((120, 220), circles, r)
    assert len(x) == 0
    x, y = hole_centres((120, 220), circles, r, free=free)
    assert np.allclose(np.column_stack([x, y]), [[90.0, 29.0]], atol=1.0)


def test_beads_against_the_lid_are_found_when_the_detector_knows_the_chamber():
    """Piles of second-world beads (overlapping by 15 % of d) under a lid of their dark
    rim's grey, which hides 30 % of the first row's diameter: on the lid's side those
    beads have no edge, and their neighbours' votes swamp theirs. Told the chamber
    (``region``), the hole search takes the lid as occupied and finds 34 of the 42
    first-row beads (29 without: the lid's side is open space), none of them false."""
    import cv2

    from clogkit.artificial.hopper_world import _draw_particles

    counts = {"with": 0, "without": 0}
    for seed in range(4):
        xs, ys, rs = _pile(0.85, seed=seed, nx=12, ny=6)
        first = ys < ys.min() + 3.0
        lid = int(round(float(np.median(ys[first] - rs[first])) + 0.6 * 8.0))
        img = np.full((150, 250, 3), 200.0, np.float32)
        _draw_particles(img, xs, ys, rs, "hydrogel")
        img[:lid] = (101.0, 99.0, 93.0)  # the rim's grey: 0.45 of the light
        img = cv2.GaussianBlur(img, (0, 0), 0.7)
        img += np.random.default_rng(seed).normal(0.0, 2.0, img.shape)
        img = np.clip(np.rint(img), 0, 255).astype(np.uint8)
        region = np.zeros(img.shape[:2], dtype=bool)
        region[lid:] = True
        det = Detector(look="bead", diameter=16.0)  # the size given: only the lid differs
        for name, given in (("with", region), ("without", None)):
            found = det(img, region=given)
            inside = region[found["y"].round().astype(int), found["x"].round().astype(int)]
            found = found[inside]  # as detect_in_region keeps them
            fx, fy = found["x"].to_numpy()[:, None], found["y"].to_numpy()[:, None]
            dist = np.hypot(fx - xs, fy - ys)
            counts[name] += int(np.sum(dist[:, first].min(axis=0) < 0.5 * rs[first]))
            assert np.all(dist.min(axis=1) < 0.5 * rs[dist.argmin(axis=1)]), name
    assert counts["with"] >= 33 and counts["with"] >= counts["without"] + 3, counts
