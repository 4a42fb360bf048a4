"""find_arch on hand-built configurations with known arches."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clogkit.arch import contact_pairs, find_arch
from clogkit.hopper import Hopper

SIN34 = math.sin(math.radians(34.0))


def horizontal_chain(hopper, height, *, radius=1.0, inset=0.1):
    """Touching droplets on y = height spanning from the left wall to the right wall.

    The end droplets overlap their wall by ``inset``; neighbours are evenly spaced, less
    than ``2 radius`` apart.
    """
    xl, xr = hopper.x_limits_at(height)
    start = float(xl) + (radius - inset) / SIN34
    stop = float(xr) - (radius - inset) / SIN34
    count = math.ceil((stop - start) / (1.95 * radius)) + 1
    x = np.linspace(start, stop, count)
    return x, np.full(count, float(height)), np.full(count, radius)


def test_one_droplet_plugging_the_exit():
    hopper = Hopper(exit_width=1.6)
    assert list(find_arch([0.0], [0.4], [1.0], hopper)) == [0]
    # A plug whose centre is already below the exit line still spans it.
    assert list(find_arch([0.0], [-0.3], [1.0], hopper)) == [0]


def test_two_and_three_droplet_arches_ordered_left_to_right():
    hopper = Hopper(exit_width=3.0)
    # Given right droplet first: the answer still runs from the left wall.
    assert list(find_arch([0.75, -0.75], [0.3, 0.3], [0.95, 0.95], hopper)) == [1, 0]
    hopper5 = Hopper(exit_width=5.0)
    x, y, r = [0.0, 1.8, -1.8], [0.9, 0.4, 0.4], [1.0, 1.0, 1.0]
    assert list(find_arch(x, y, r, hopper5)) == [2, 0, 1]


def test_a_chain_that_does_not_span_is_no_arch():
    hopper5 = Hopper(exit_width=5.0)
    assert len(find_arch([0.0, -1.8], [0.9, 0.4], [1.0, 1.0], hopper5)) == 0
    assert len(find_arch([], [], [], hopper5)) == 0


def test_of_two_spanning_chains_the_lower_one_is_the_arch():
    hopper = Hopper(exit_width=2.0, funnel_height=20.0)
    hx, hy, hr = horizontal_chain(hopper, 8.0)
    lx, ly, lr = horizontal_chain(hopper, 2.0)
    assert len(hx) > len(lx) >= 3
    x, y, r = np.concatenate([hx, lx]), np.concatenate([hy, ly]), np.concatenate([hr, lr])
    arch = find_arch(x, y, r, hopper)
    assert sorted(arch) == list(range(len(hx), len(hx) + len(lx)))
    assert np.all(np.diff(x[arch]) > 0)
    # Without the lower chain the higher one is the arch.
    assert len(find_arch(hx, hy, hr, hopper)) == len(hx)


def test_lower_beats_shorter_and_fewer_beats_more_at_the_same_height():
    hopper = Hopper(exit_width=3.0, funnel_height=20.0)
    # A 2-droplet arch A-B, and a third droplet C below them touching both: the
    # paths A-B and A-C-B have the same highest droplet, so the shorter one wins.
    x = [-0.75, 0.75, 0.0]
    y = [0.5, 0.5, -0.5]
    r = [0.95, 0.95, 0.95]
    assert list(find_arch(x, y, r, hopper)) == [0, 1]


def test_contact_tolerance_bridges_detection_gaps():
    hopper = Hopper(exit_width=2.0, funnel_height=20.0)
    # Five droplets 2.15 apart (gap 0.15): no contacts at tolerance 0, all at 0.1; the
    # end droplets 1.05 R from their wall, at the height where that fits.
    x = (np.arange(5) - 2) * 2.15
    r = np.ones(5)
    height = (x[-1] + 1.05 / SIN34 - 1.0) * math.tan(math.radians(34.0))
    y = np.full(5, height)
    _, distance = hopper.closest_points(np.column_stack([x, y]))
    assert distance[0, 0] == pytest.approx(1.05) and distance[-1, 1] == pytest.approx(1.05)
    gaps = np.diff(x) - 2.0
    assert np.all((gaps > 0.0) & (gaps < 0.2))
    assert len(find_arch(x, y, r, hopper)) == 0
    assert len(contact_pairs(x, y, r)) == 0
    arch = find_arch(x, y, r, hopper, contact_tolerance=0.1)
    assert list(arch) == [0, 1, 2, 3, 4]
    with pytest.raises(ValueError, match="tolerance"):
        find_arch(x, y, r, hopper, contact_tolerance=-0.1)


def test_box_walls_and_lid_do_not_count():
    hopper = Hopper(exit_width=1.6, funnel_height=3.0, box_height=10.0, lid=True)
    xl, xr = hopper.x_limits_at(3.0)
    x = np.linspace(float(xl) + 0.9, float(xr) - 0.9, 6)
    y = np.full(6, 6.0)
    assert np.all(np.diff(x) < 2.0)
    assert len(find_arch(x, y, np.ones(6), hopper)) == 0


def test_independent_of_particle_order():
    hopper = Hopper(exit_width=2.0, funnel_height=20.0)
    x, y, r = horizontal_chain(hopper, 2.0)
    rng = np.random.default_rng(0)
    extra_x = rng.uniform(-3, 3, 30)
    extra_y = rng.uniform(6, 12, 30)
    x = np.concatenate([x, extra_x])
    y = np.concatenate([y, extra_y])
    r = np.concatenate([r, np.full(30, 0.9)])
    arch = find_arch(x, y, r, hopper)
    perm = rng.permutation(len(x))
    arch_perm = find_arch(x[perm], y[perm], r[perm], hopper)
    assert list(perm[arch_perm]) == list(arch)
