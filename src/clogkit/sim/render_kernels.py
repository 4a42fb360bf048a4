"""Numba kernels that paint particles into frames for the synthetic-video renderer.

Kept apart from :mod:`clogkit.sim.render`, which decides what to draw and where.
"""

from __future__ import annotations

import math

import numba


@numba.njit(cache=True)
def paint_emulsion(canvas, xs, ys, rs, interior, rim, rim_fraction, edge_px):
    """Back-lit droplets: a bright disk with a dark rim, anti-aliased edge.

    Parameters
    ----------
    canvas : float32 array (H, W)
        Grey image, modified in place.
    xs, ys, rs : float arrays
        Centres and radii in pixels.
    interior, rim : float
        Grey level of the droplet's lens-like interior and of its dark refracting rim.
    rim_fraction : float
        Rim width as a fraction of the radius (at least one pixel).
    edge_px : float
        Width of the anti-aliasing ramp at the outer edge.
    """
    h, w = canvas.shape
    for k in range(xs.shape[0]):
        x0, y0, r = xs[k], ys[k], rs[k]
        rim_w = max(1.0, rim_fraction * r)
        i0 = max(0, int(math.floor(y0 - r - 1)))
        i1 = min(h, int(math.ceil(y0 + r + 2)))
        j0 = max(0, int(math.floor(x0 - r - 1)))
        j1 = min(w, int(math.ceil(x0 + r + 2)))
        for i in range(i0, i1):
            for j in range(j0, j1):
                s = math.sqrt((j - x0) ** 2 + (i - y0) ** 2)
                cover = min(1.0, max(0.0, (r - s) / edge_px + 0.5))
                if cover <= 0.0:
                    continue
                # A dark band of width rim_w at the edge, then a smooth rise over another
                # rim_w to the bright, lens-focused centre.
                t = min(1.0, max(0.0, (r - s - rim_w) / rim_w))
                value = rim + (interior - rim) * t * t * (3.0 - 2.0 * t)
                canvas[i, j] = canvas[i, j] * (1.0 - cover) + value * cover


@numba.njit(cache=True)
def paint_hydrogel(canvas, xs, ys, rs, colour, rim_colour, alpha, highlight, edge_px):
    """Translucent coloured beads over an RGB float canvas (H, W, 3), in place.

    The bead transmits the background tinted by ``colour`` with opacity ``alpha``, has a
    darker rim (``rim_colour``) where the light path through it is longest, and a soft
    specular highlight up and to the left of the centre.
    """
    h, w, _ = canvas.shape
    for k in range(xs.shape[0]):
        x0, y0, r = xs[k], ys[k], rs[k]
        i0 = max(0, int(math.floor(y0 - r - 1)))
        i1 = min(h, int(math.ceil(y0 + r + 2)))
        j0 = max(0, int(math.floor(x0 - r - 1)))
        j1 = min(w, int(math.ceil(x0 + r + 2)))
        hx, hy = x0 - 0.35 * r, y0 - 0.35 * r
        for i in range(i0, i1):
            for j in range(j0, j1):
                s = math.sqrt((j - x0) ** 2 + (i - y0) ** 2)
                cover = min(1.0, max(0.0, (r - s) / edge_px + 0.5))
                if cover <= 0.0:
                    continue
                u = min(1.0, s / r)
                rim_weight = u**6
                spec = highlight * math.exp(-((j - hx) ** 2 + (i - hy) ** 2) / (0.08 * r * r))
                for c in range(3):
                    bead = (1.0 - rim_weight) * colour[c] + rim_weight * rim_colour[c]
                    tinted = canvas[i, j, c] * (1.0 - alpha) + bead * alpha + spec
                    canvas[i, j, c] = canvas[i, j, c] * (1.0 - cover) + tinted * cover
