"""The auto look on synthetic photographs (:mod:`clogkit.artificial.photos`), and that world.

Every figure here is on *synthetic* photographs with exact truth. Issue #13's targets
are recall and precision >= 0.97, centre <= 0.05 d, d within 2 %. Where a look reaches
them the test asserts the target; where it does not, the test is named
``..._reached_not_the_target`` and asserts the level the auto look reaches today
(``benchmarks/photo_world.py`` prints the full-size scoreboard), so that a regression
fails and an improvement shows up as a level to raise.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.distance import pdist

from clogkit.artificial import photos
from clogkit.errors import ParameterError

SHAPE = (600, 600)  # 0.36 MP: the smallest frame the world draws, a second or two each

# ---------------------------------------------------------------------------------------
# the world itself
# ---------------------------------------------------------------------------------------
SMALL = {
    "wet_foam": dict(diameter=40.0, film=2.0),
    "backlit_spheres": dict(diameter=40.0),
    "metal_spheres": dict(diameter=30.0),
    "dyed_beads": dict(diameter=24.0, ratio=2.0, colour=True),
}


@pytest.mark.parametrize("look", sorted(SMALL))
def test_truth_is_reproducible_and_disks_do_not_overlap(look):
    gen = photos.LOOKS[look]
    a = gen(SHAPE, seed=3, **SMALL[look])
    b = gen(SHAPE, seed=3, **SMALL[look])
    c = gen(SHAPE, seed=4, **SMALL[look])
    assert np.array_equal(a.image, b.image)
    assert a.truth.equals(b.truth)
    assert not np.array_equal(a.image, c.image)
    t = a.truth[["x", "y", "r"]].to_numpy()
    assert len(t) > 30
    gap = pdist(t[:, :2]) - pdist(t[:, 2:3], lambda u, v: u[0] + v[0])
    assert gap.min() >= -1e-9
    assert a.params["seed"] == 3


def test_foam_films_set_the_liquid_fraction():
    thin = photos.wet_foam(SHAPE, diameter=40.0, film=1.0, seed=2)
    thick = photos.wet_foam(SHAPE, diameter=40.0, film=8.0, seed=2)
    assert thick.params["liquid_fraction"] > thin.params["liquid_fraction"] + 0.1
    # the bright area is the gas footprint of the truth disks (exactly, up to the
    # frame's edge): measured over the truth disks wholly inside the frame
    for p in (thin, thick):
        gas = 1.0 - p.params["liquid_fraction"]
        assert 0.5 < gas < 0.85
    # truth is the interface: a pixel just inside a bubble is bright, just outside dark
    img = thick.image.astype(float)
    t = thick.truth
    t = t[(t.x > 60) & (t.x < 540) & (t.y > 60) & (t.y < 540)]
    inner = img[np.rint(t.y).astype(int), np.rint(t.x + t.r - 3).astype(int)]
    outer = img[np.rint(t.y).astype(int), np.rint(t.x + t.r + 3).astype(int)]
    assert np.median(inner) > 150 > 60 > np.median(outer)


def test_sphere_optics_against_the_analytic_limits():
    m = 1.0 / 1.333  # vapour bubble in water
    r0 = ((m - 1) / (m + 1)) ** 2
    t = photos.sphere_transmission(np.array([0.0, m - 1e-3, m + 1e-3, 0.99]), m, 0.5, 1e-3)
    assert t[0] == pytest.approx((1 - r0) ** 2, rel=1e-9)
    assert t[2] == 0.0 and t[3] == 0.0  # total internal reflection beyond rho = m
    # the bright spot ends where the deviation 2 (asin(rho / m) - asin rho) = aperture
    ap = 0.12
    rho = np.linspace(0, 0.7, 70001)
    edge = rho[np.argmax(2 * (np.arcsin(rho / m) - np.arcsin(rho)) > ap)]
    tt = photos.sphere_transmission(np.array([edge - 0.01, edge + 0.01]), m, ap, 1e-4)
    assert tt[0] > 0.9 and tt[1] == 0.0
    # a converging droplet has no total reflection and a larger bright core
    drop = photos.sphere_transmission(np.array([0.3]), 1.47 / 1.333, ap, 1e-4)
    assert drop[0] > 0.9


def test_metal_sphere_shows_its_highlight_and_the_table_near_its_rim():
    p = photos.metal_spheres(SHAPE, diameter=60.0, spread=0.0, light_angle=0.5, seed=1)
    img = p.image.astype(float)
    t = p.truth[(p.truth.x > 40) & (p.truth.x < 560) & (p.truth.y > 40) & (p.truth.y < 560)]
    at = lambda f: img[np.rint(t.y).astype(int), np.rint(t.x + f * t.r).astype(int)]  # noqa: E731
    # highlight reaches sin(0.25) = 0.25 r; room between; the bright table beyond sin 45 deg
    assert np.median(at(0.0)) > 180
    assert np.median(at(0.5)) < 40
    assert 100 < np.median(at(0.85)) < 160


def test_beer_lambert_depth_of_dyed_beads():
    p = photos.dyed_beads(SHAPE, diameter=60.0, ratio=1.0, strong=0.5, dim=0.2, seed=1)
    img = p.image.astype(float)
    yy, xx = np.mgrid[: SHAPE[0], : SHAPE[1]]
    free = np.ones(SHAPE, bool)
    for x, y, r in p.truth[["x", "y", "r"]].to_numpy():
        free &= (xx - x) ** 2 + (yy - y) ** 2 > (r + 3) ** 2
    bg = np.median(img[free])
    t = p.truth[(p.truth.x > 40) & (p.truth.x < 560) & (p.truth.y > 40) & (p.truth.y < 560)]
    centre = img[np.rint(t.y).astype(int), np.rint(t.x).astype(int)]
    dim = t.kind.str.startswith("dim").to_numpy()
    assert np.median(centre[~dim]) / bg == pytest.approx(10**-0.5, abs=0.03)
    assert np.median(centre[dim]) / bg == pytest.approx(10**-0.1, abs=0.03)


@pytest.mark.parametrize(
    "call, name",
    [
        (lambda: photos.wet_foam((100, 100)), "shape"),
        (lambda: photos.wet_foam(SHAPE, diameter=4.0), "diameter"),
        (lambda: photos.wet_foam(SHAPE, film=30.0), "film"),
        (lambda: photos.backlit_spheres(SHAPE, n_inside=1.34), "n_inside"),
        (lambda: photos.metal_spheres(SHAPE, background="grey"), "background"),
        (lambda: photos.dyed_beads(SHAPE, ratio=3.0), "ratio"),
        (lambda: photos.dyed_beads(SHAPE, mode="phase"), "mode"),
        (lambda: photos.dyed_beads(SHAPE, jpeg_quality=0), "jpeg_quality"),
        (lambda: photos.dyed_beads(SHAPE, vignetting=1.5), "vignetting"),
        (lambda: photos.dyed_beads(SHAPE, exposure=2), "exposure"),
    ],
)
def test_bad_parameters_are_refused_by_name(call, name):
    with pytest.raises(ParameterError, match=name):
        call()


# ---------------------------------------------------------------------------------------
# the auto look on each look
# ---------------------------------------------------------------------------------------
def _score(gen, **kw):
    from clogkit.artificial import score_detections
    from clogkit.vision.detect import locate

    p = gen(SHAPE, seed=1, **kw)
    s = score_detections(locate(p.image), p.truth, shape=SHAPE)
    assert s["n_truth"] > 60
    return s


def _meets_target(s):
    assert s["recall"] >= 0.97
    assert s["precision"] >= 0.97
    assert s["centre_error"] <= 0.05
    assert abs(s["d_error"]) <= 0.02


def test_vapour_bubbles_meet_the_target():
    """Thick dark ring (total reflection), bright centre spot, d 40 px."""
    _meets_target(_score(photos.backlit_spheres, diameter=40.0))


def test_wet_foam_meets_the_target():
    """Found and centred; sized 0.9 % small (2.6 % before the radius was measured on
    less smoothed rays: the ray smoothing, 0.1 r, spreads the drop into the neighbour's
    rise across a 2 px film and moves its centroid inward)."""
    _meets_target(_score(photos.wet_foam, diameter=40.0, film=2.0))


def test_small_wet_foam_jpeg_reached_not_the_target():
    """Sized 2.0 % small (3.3 % before the sharp radius), at the target's edge."""
    s = _score(photos.wet_foam, diameter=24.0, spread=0.25, film=1.5, jpeg_quality=80)
    assert s["recall"] >= 0.97 and s["precision"] >= 0.97 and s["centre_error"] <= 0.05
    assert -0.03 <= s["d_error"] <= -0.01


def test_oil_droplets_reached_not_the_target():
    """Found as their bright core (the dark refracting rim is not added): d -46 %."""
    s = _score(photos.backlit_spheres, diameter=40.0, n_inside=1.47)
    assert s["recall"] >= 0.97 and s["precision"] >= 0.97 and s["centre_error"] <= 0.05
    assert -0.50 <= s["d_error"] <= -0.40


def test_small_oil_droplets_reached_not_the_target():
    """d 16 px, a thin dark ring around a core as bright as the background: 37 % found."""
    s = _score(photos.backlit_spheres, diameter=16.0, n_inside=1.47)
    assert s["recall"] >= 0.32
    assert s["precision"] >= 0.97 and s["centre_error"] <= 0.05
    assert abs(s["d_error"]) <= 0.02


def test_metal_spheres_on_a_bright_table_reached_not_the_target():
    """Sized at the dark body's outer edge, rho = sin 45 deg: d -29 % (-27 % before the
    sharp radius: the dark body's edge is measured with less smoothing, the physical
    rim is still not the edge found)."""
    s = _score(photos.metal_spheres, diameter=30.0)
    assert s["recall"] >= 0.95 and s["precision"] >= 0.97 and s["centre_error"] <= 0.05
    assert -0.30 <= s["d_error"] <= -0.23


def test_metal_spheres_on_a_dark_cloth_reached_not_the_target():
    """Only the highlight is visible (the silhouette reflects the dark cloth)."""
    s = _score(photos.metal_spheres, diameter=30.0, background="dark")
    assert s["recall"] >= 0.12 and s["precision"] >= 0.97 and s["centre_error"] <= 0.05
    assert -0.72 <= s["d_error"] <= -0.58


def test_bidisperse_dim_and_strong_absorbing_beads_reached_not_the_target():
    """Ratio 2, dim beads at a quarter of the dye: sized 5.8 % small (Beer-Lambert ramp;
    7.7 % before the sharp radius)."""
    s = _score(photos.dyed_beads, diameter=24.0, ratio=2.0, dim=0.25)
    assert s["recall"] >= 0.92 and s["precision"] >= 0.97 and s["centre_error"] <= 0.05
    assert -0.075 <= s["d_error"] <= -0.04


def test_bidisperse_fluorescent_beads_reached_not_the_target():
    """Sized 7.5 % small (9.9 % before the sharp radius)."""
    s = _score(photos.dyed_beads, diameter=24.0, ratio=2.0, dim=0.25, mode="fluorescent")
    assert s["recall"] >= 0.92 and s["precision"] >= 0.97 and s["centre_error"] <= 0.05
    assert -0.095 <= s["d_error"] <= -0.055


def test_coloured_beads_vignetting_jpeg_reached_not_the_target():
    s = _score(
        photos.dyed_beads, diameter=24.0, ratio=1.6, colour=True, vignetting=0.4, jpeg_quality=70
    )
    assert s["recall"] >= 0.96 and s["precision"] >= 0.97 and s["centre_error"] <= 0.05
    assert -0.085 <= s["d_error"] <= -0.05  # -6.9 % (-9.4 % before the sharp radius)
    assert math.isfinite(s["d_error"])
