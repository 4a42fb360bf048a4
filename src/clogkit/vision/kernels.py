"""Numba kernels of the video analysis.

Orchestration lives in :mod:`clogkit.vision.detect` and the looks; these
functions only loop over pixels, rays and particles. Pixel ``(row i, column j)`` has its
centre at image coordinates ``x = j, y = i`` (trackpy's convention).
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, inline="always")
def _bilinear(img, x, y):
    h, w = img.shape
    if x < 0.0 or y < 0.0 or x > w - 1.0 or y > h - 1.0:
        return np.nan
    return _bilinear_inside(img, x, y, h, w)


@numba.njit(cache=True, inline="always")
def _bilinear_inside(img, x, y, h, w):
    """Bilinear value at ``(x, y)``, known to lie in the ``h`` × ``w`` image."""
    j = int(x)
    i = int(y)
    if j >= w - 1:
        j = w - 2
    if i >= h - 1:
        i = h - 2
    fx = x - j
    fy = y - i
    return (
        img[i, j] * (1 - fx) * (1 - fy)
        + img[i, j + 1] * fx * (1 - fy)
        + img[i + 1, j] * (1 - fx) * fy
        + img[i + 1, j + 1] * fx * fy
    )


@numba.njit(cache=True, inline="always")
def _vertex_offset(a, b, c):
    """Offset (samples, clipped to ±0.5) of the vertex of the parabola through the
    values ``a, b, c`` at -1, 0, +1; 0 for three collinear values."""
    denom = a - 2.0 * b + c
    if denom == 0.0:
        return 0.0
    return min(max(0.5 * (a - c) / denom, -0.5), 0.5)


@numba.njit(cache=True)
def _ray_directions(n_rays):
    """cos and sin of the ray angles 2πk / n_rays, as every kernel here computes them."""
    c = np.empty(n_rays)
    s = np.empty(n_rays)
    for k in range(n_rays):
        theta = 2.0 * math.pi * k / n_rays
        c[k] = math.cos(theta)
        s[k] = math.sin(theta)
    return c, s


@numba.njit(cache=True, inline="always")
def _sample_ray(img, x0, y0, r0, t0, step, c, s, sign, prof, m):
    """``prof[t] = sign * img`` (bilinear) at distance ``r0 + (t + t0) step`` along the ray
    from ``(x0, y0)`` in direction ``(c, s)``, for t < m; False if the ray leaves the image.

    The sample positions are monotonic in t, so a ray whose first and last samples lie in
    the image lies in it throughout: it is sampled without per-sample bounds tests (the
    same values as :func:`_bilinear`)."""
    h, w = img.shape
    ra = r0 + t0 * step
    rb = r0 + (m - 1 + t0) * step
    xa, ya = x0 + ra * c, y0 + ra * s
    xb, yb = x0 + rb * c, y0 + rb * s
    inside = (
        min(xa, xb) >= 0.0
        and min(ya, yb) >= 0.0
        and max(xa, xb) <= w - 1.0
        and max(ya, yb) <= h - 1.0
    )
    if not inside:  # partly outside, or nan: sample by sample
        for t in range(m):
            rad = r0 + (t + t0) * step
            v = _bilinear(img, x0 + rad * c, y0 + rad * s)
            if math.isnan(v):
                return False
            prof[t] = sign * v
        return True
    for t in range(m):
        prof[t] = sign * _ray_sample(img, x0, y0, r0, t + t0, step, c, s, h, w)
    return True


@numba.njit(cache=True, inline="always")
def _ray_sample(img, x0, y0, r0, q, step, c, s, h, w):
    """Bilinear value at distance ``r0 + q step`` (``q`` an int) along the ray from
    ``(x0, y0)`` in direction ``(c, s)``, known to lie in the ``h`` × ``w`` image."""
    rad = r0 + q * step
    return _bilinear_inside(img, x0 + rad * c, y0 + rad * s, h, w)


def _batcher_pairs(n: int) -> np.ndarray:
    """Comparators ``(i, j)``, ``i < j``, of Batcher's odd-even merge sort of ``n`` (a power
    of two) values: exchanging ``v[i], v[j]`` where ``v[j] < v[i]``, in this order, sorts
    any ``n`` values."""
    pairs = []
    p = 1
    while p < n:
        k = p
        while k >= 1:
            for j in range(k % p, n - k, 2 * k):
                for i in range(min(k, n - j - k)):
                    if (i + j) // (2 * p) == (i + j + k) // (2 * p):
                        pairs.append((i + j, i + j + k))
            k //= 2
        p *= 2
    return np.array(pairs, dtype=np.int64).reshape(-1, 2)


#: Size of the sorting network of :func:`_sort_small` (the rays of a particle: N_RAYS).
_NET_SIZE = 32
_NET_I, _NET_J = (np.ascontiguousarray(c) for c in _batcher_pairs(_NET_SIZE).T)


@numba.njit(cache=True, inline="always")
def _sort_small(buf, c):
    """Sort ``buf[:c]`` (no nan) in place; ``buf`` holds at least ``_NET_SIZE`` values
    when ``c <= _NET_SIZE``, and ``buf[c:_NET_SIZE]`` is overwritten (with inf).

    Up to ``_NET_SIZE`` values by a fixed sorting network (no data-dependent branches:
    the rays' residuals come in no order, and an insertion sort of them spends most of
    its time on mispredicted branches), longer rows by insertion. The sorted values are
    those of any sort."""
    if c > _NET_SIZE:
        _insertion_sort(buf, c)
        return
    for q in range(c, _NET_SIZE):
        buf[q] = np.inf
    for q in range(_NET_I.shape[0]):
        i = _NET_I[q]
        j = _NET_J[q]
        a = buf[i]
        b = buf[j]
        buf[i] = a if a < b else b
        buf[j] = b if a < b else a


@numba.njit(cache=True, inline="always")
def _median_sorting(buf, c):
    """Median of ``buf[:c]`` (c >= 1, no nan), sorting it in place (:func:`_sort_small`:
    ``buf`` holds at least ``_NET_SIZE`` values): the value numba's ``np.median`` gives
    (the mean of the two central values, halved sum)."""
    _sort_small(buf, c)
    h = c >> 1
    if c & 1 == 0:
        return (buf[h - 1] + buf[h]) / 2
    return buf[h]


@numba.njit(cache=True, inline="always")
def _median_deviation_sorted(buf, c, med):
    """Median of ``|buf[:c] - med|`` for sorted ``buf[:c]`` and its median ``med``: the
    value :func:`_median_sorting` gives for those deviations, without sorting them.

    The deviations of the values below position ``c // 2`` (all <= ``med``) grow
    leftwards, those from it on (all >= ``med``) rightwards: the smallest deviations are
    those of a merge of the two runs outward from the middle."""
    h = c >> 1
    i = h - 1
    j = h
    prev = 0.0
    cur = 0.0
    for _ in range(h + 1):
        prev = cur
        if j >= c or (i >= 0 and abs(buf[i] - med) < abs(buf[j] - med)):
            cur = abs(buf[i] - med)
            i -= 1
        else:
            cur = abs(buf[j] - med)
            j += 1
    if c & 1 == 0:
        return (prev + cur) / 2
    return cur


@numba.njit(cache=True)
def ray_edges(img, xc, yc, r_lo, r_hi, n_rays, step, ring, sign=1.0, centroid=False):
    """Edge radius of each particle along ``n_rays`` rays, with sub-pixel precision.

    Along each ray from the centre the image (particles bright) is sampled every ``step``
    px between ``r_lo[p]`` and ``r_hi[p]``; the edge is the steepest *drop* of intensity
    (parabola-refined). With ``ring`` true the kernel also reports where the intensity
    rises again after the dark rim that follows the drop (the outer edge of a rim).
    ``sign`` -1 reads the image negated (particles dark), without a negated copy.
    With ``centroid`` true the edge is the centroid of the drop (the slope's excess over
    half its steepest, over the run of samples where it is steeper than that half) instead
    of the steepest point: the first moment of a blurred step's derivative is the step's
    position whatever the blur, while the steepest point of a ramp wanders with the noise.

    Returns
    -------
    edge : float64 (P, n_rays)
        Edge distance from the centre, px (nan where the ray left the image or is flat).
    strength : float64 (P, n_rays)
        Size of the drop (intensity per px), >= 0.
    rise : float64 (P, n_rays)
        Distance of the steepest rise after the rim minimum (ring looks), px, or nan.
    minimum : float64 (P, n_rays)
        Distance of the rim minimum after the drop (ring looks), px, or nan.
    """
    n = xc.shape[0]
    edge = np.full((n, n_rays), np.nan)
    strength = np.zeros((n, n_rays))
    rise = np.full((n, n_rays), np.nan)
    minimum = np.full((n, n_rays), np.nan)
    max_samples = 0
    for p in range(n):
        m = int((r_hi[p] - r_lo[p]) / step) + 3
        if m > max_samples:
            max_samples = m
    prof = np.empty(max_samples)
    der = np.empty(max_samples)
    cos_t, sin_t = _ray_directions(n_rays)
    for p in range(n):
        m = int((r_hi[p] - r_lo[p]) / step) + 3
        for k in range(n_rays):
            if not _sample_ray(
                img, xc[p], yc[p], r_lo[p], -1, step, cos_t[k], sin_t[k], sign, prof, m
            ):
                continue
            # central differences; der[t] is the slope at sample t
            best = 0.0
            ib = -1
            for t in range(1, m - 1):
                der[t] = (prof[t + 1] - prof[t - 1]) / (2.0 * step)
                if der[t] < best:
                    best = der[t]
                    ib = t
            if ib < 2 or ib > m - 3:
                continue
            off = _vertex_offset(der[ib - 1], der[ib], der[ib + 1])
            pos = ib + off
            if centroid:
                half = 0.5 * best
                a = ib
                while a > 1 and der[a - 1] < half:
                    a -= 1
                b = ib
                while b < m - 2 and der[b + 1] < half:
                    b += 1
                if b - a >= 2:
                    sw = 0.0
                    st = 0.0
                    for t in range(a, b + 1):
                        sw += half - der[t]
                        st += (half - der[t]) * t
                    pos = st / sw
            edge[p, k] = r_lo[p] + (pos - 1) * step
            strength[p, k] = -best
            if ring:
                # the rim minimum after the drop, then the steepest rise after it
                imin = ib
                for t in range(ib, m - 1):
                    if prof[t] < prof[imin]:
                        imin = t
                    elif prof[t] > prof[imin] + 0.5 * (-best) * step * 4:
                        break
                if imin > 0 and imin < m - 1:
                    a = prof[imin - 1]
                    b = prof[imin]
                    cc = prof[imin + 1]
                    # a minimum needs upward curvature; a flat-bottomed rim stays on its sample
                    off = _vertex_offset(a, b, cc) if a - 2.0 * b + cc > 0.0 else 0.0
                    minimum[p, k] = r_lo[p] + (imin - 1 + off) * step
                rb = 0.0
                ir = -1
                for t in range(imin, m - 1):
                    if der[t] > rb:
                        rb = der[t]
                        ir = t
                if ir > imin and ir < m - 2 and rb > 0.25 * (-best):
                    off = _vertex_offset(der[ir - 1], der[ir], der[ir + 1])
                    rise[p, k] = r_lo[p] + (ir - 1 + off) * step
    return edge, strength, rise, minimum


@numba.njit(cache=True)
def _kasa(xs, ys, use, n):
    # Algebraic circle fit: minimise sum (x^2 + y^2 + a x + b y + c)^2.
    sx = sy = sxx = syy = sxy = sz = szx = szy = 0.0
    cnt = 0
    for i in range(n):
        if not use[i]:
            continue
        x = xs[i]
        y = ys[i]
        z = x * x + y * y
        sx += x
        sy += y
        sxx += x * x
        syy += y * y
        sxy += x * y
        sz += z
        szx += z * x
        szy += z * y
        cnt += 1
    if cnt < 3:
        return np.nan, np.nan, np.nan
    # normal equations M [a b c] = -[szx szy sz]
    m00, m01, m02 = sxx, sxy, sx
    m11, m12 = syy, sy
    m22 = float(cnt)
    r0, r1, r2 = -szx, -szy, -sz
    det = (
        m00 * (m11 * m22 - m12 * m12)
        - m01 * (m01 * m22 - m12 * m02)
        + m02 * (m01 * m12 - m11 * m02)
    )
    if abs(det) < 1e-12:
        return np.nan, np.nan, np.nan
    a = (
        r0 * (m11 * m22 - m12 * m12) - m01 * (r1 * m22 - m12 * r2) + m02 * (r1 * m12 - m11 * r2)
    ) / det
    b = (
        m00 * (r1 * m22 - m12 * r2) - r0 * (m01 * m22 - m12 * m02) + m02 * (m01 * r2 - r1 * m02)
    ) / det
    c = (
        m00 * (m11 * r2 - r1 * m12) - m01 * (m01 * r2 - r1 * m02) + r0 * (m01 * m12 - m11 * m02)
    ) / det
    cx = -0.5 * a
    cy = -0.5 * b
    rr = cx * cx + cy * cy - c
    if rr <= 0:
        return np.nan, np.nan, np.nan
    return cx, cy, math.sqrt(rr)


@numba.njit(cache=True)
def fit_circles(xc, yc, edge, n_iter, clip):
    """Robust circle fit to the ray edge points of every particle.

    The edge points ``(xc + e cos θ, yc + e sin θ)`` are fitted by an algebraic
    (Kåsa) circle; points farther than ``max(clip, 3 × 1.4826 × MAD)`` px from the fitted
    circle are dropped and the fit repeated ``n_iter`` times (rays that ran into a
    neighbour or a wall are the outliers).

    Returns
    -------
    x, y, r : float64 (P,)
        Fitted centre and radius (nan where fewer than 3 rays had an edge).
    inliers : int64 (P,)
        Rays used by the final fit.
    rms : float64 (P,)
        RMS distance of the inliers from the circle, px.
    """
    n, n_rays = edge.shape
    out_x = np.full(n, np.nan)
    out_y = np.full(n, np.nan)
    out_r = np.full(n, np.nan)
    inl = np.zeros(n, dtype=np.int64)
    rms = np.full(n, np.nan)
    px = np.empty(n_rays)
    py = np.empty(n_rays)
    use = np.empty(n_rays, dtype=np.bool_)
    has = np.empty(n_rays, dtype=np.bool_)  # the ray has an edge
    dist = np.empty(n_rays)  # |distance of the edge point from the circle|
    res = np.empty(max(n_rays, _NET_SIZE))
    cos_t, sin_t = _ray_directions(n_rays)
    for p in range(n):
        for k in range(n_rays):
            e = edge[p, k]
            if math.isnan(e):
                use[k] = False
                px[k] = 0.0
                py[k] = 0.0
            else:
                use[k] = True
                px[k] = e * cos_t[k]
                py[k] = e * sin_t[k]
            has[k] = use[k]
        cx, cy, r = _kasa(px, py, use, n_rays)
        if math.isnan(r):
            continue
        for _it in range(n_iter):
            cnt = 0
            for k in range(n_rays):
                if has[k]:
                    dist[k] = abs(math.sqrt((px[k] - cx) ** 2 + (py[k] - cy) ** 2) - r)
                    res[cnt] = dist[k]
                    cnt += 1
            med = _median_sorting(res, cnt)
            mad = _median_deviation_sorted(res, cnt, med)
            tol = max(clip, med + 3.0 * 1.4826 * mad)
            for k in range(n_rays):
                use[k] = has[k] and dist[k] <= tol
            cx2, cy2, r2 = _kasa(px, py, use, n_rays)
            if math.isnan(r2):
                break
            cx, cy, r = cx2, cy2, r2
        cnt = 0
        ss = 0.0
        for k in range(n_rays):
            if use[k]:
                d = math.sqrt((px[k] - cx) ** 2 + (py[k] - cy) ** 2) - r
                ss += d * d
                cnt += 1
        out_x[p] = xc[p] + cx
        out_y[p] = yc[p] + cy
        out_r[p] = r
        inl[p] = cnt
        rms[p] = math.sqrt(ss / cnt) if cnt > 0 else np.nan
    return out_x, out_y, out_r, inl, rms


@numba.njit(cache=True)
def line_profile_edges(img, x0, y0, ux, uy, nx, ny, s_values, o_lo, o_hi, step):
    """Sub-pixel edge offsets across a line, at many positions along it.

    At every position ``s`` along the line through ``(x0, y0)`` with unit direction
    ``(ux, uy)``, the image is sampled across the line along the unit normal ``(nx, ny)``
    between offsets ``o_lo`` and ``o_hi``; the offset of the largest absolute slope
    (parabola-refined) and that slope's signed value are returned (nan off the image).
    """
    n = s_values.shape[0]
    m = int((o_hi - o_lo) / step) + 3
    off = np.full(n, np.nan)
    slope = np.zeros(n)
    prof = np.empty(m)
    der = np.zeros(m)
    for q in range(n):
        bx = x0 + s_values[q] * ux
        by = y0 + s_values[q] * uy
        ok = True
        for t in range(m):
            o = o_lo + (t - 1) * step
            v = _bilinear(img, bx + o * nx, by + o * ny)
            if math.isnan(v):
                ok = False
                break
            prof[t] = v
        if not ok:
            continue
        best = 0.0
        ib = -1
        for t in range(1, m - 1):
            der[t] = (prof[t + 1] - prof[t - 1]) / (2.0 * step)
            if abs(der[t]) > best:
                best = abs(der[t])
                ib = t
        if ib < 2 or ib > m - 3:
            continue
        o = _vertex_offset(abs(der[ib - 1]), abs(der[ib]), abs(der[ib + 1]))
        off[q] = o_lo + (ib - 1 + o) * step
        slope[q] = der[ib]
    return off, slope


@numba.njit(cache=True)
def sample_points(img, xs, ys):
    """Bilinear samples of ``img`` at points ``(xs, ys)`` (nan off the image)."""
    out = np.empty(xs.shape[0])
    for k in range(xs.shape[0]):
        out[k] = _bilinear(img, xs[k], ys[k])
    return out


@numba.njit(cache=True)
def gradient_votes(gx, gy, threshold, r_lo, r_hi, step, both):
    """Circular Hough accumulator voting along the gradient (particles bright).

    Every pixel whose gradient magnitude exceeds ``threshold`` votes, with its gradient
    magnitude as weight, for centres at distances ``r_lo .. r_hi`` (every ``step`` px)
    along its gradient, i.e. toward the brighter side (the particle's inside). Each disk's
    edge therefore piles its votes on its own centre, wherever its neighbours are; gaps
    between particles, whose edges point away from them, get none. With ``both`` true
    every pixel also votes against its gradient: the inner side of a dark outline (a
    bead's rim against a touching neighbour's rim) points outward, away from its centre.

    Returns
    -------
    acc : float32 (H, W)
        Votes (bilinear splats), not normalised.
    """
    h, w = gx.shape
    acc = np.zeros((h, w), dtype=np.float32)
    m = int((r_hi - r_lo) / step) + 1
    for i in range(h):
        for j in range(w):
            ax = gx[i, j]
            ay = gy[i, j]
            g = math.sqrt(ax * ax + ay * ay)
            if g <= threshold:
                continue
            for sign in range(2 if both else 1):
                ux = ax / g if sign == 0 else -ax / g
                uy = ay / g if sign == 0 else -ay / g
                _splat_ray(acc, j, i, ux, uy, g, r_lo, step, m)
    return acc


@numba.njit(cache=True, inline="always")
def _splat_ray(acc, j, i, ux, uy, g, r_lo, step, m):
    h, w = acc.shape
    for t in range(m):
        s = r_lo + t * step
        x = j + s * ux
        y = i + s * uy
        if x < 0.0 or y < 0.0 or x >= w - 1.0 or y >= h - 1.0:
            break
        jj = int(x)
        ii = int(y)
        fx = x - jj
        fy = y - ii
        acc[ii, jj] += g * (1 - fx) * (1 - fy)
        acc[ii, jj + 1] += g * fx * (1 - fy)
        acc[ii + 1, jj] += g * (1 - fx) * fy
        acc[ii + 1, jj + 1] += g * fx * fy


@numba.njit(cache=True)
def edge_widths(img, xc, yc, edge, step, reach, sign=1.0):
    """Width of each ray's edge: the span over which the intensity drop is at least half
    its steepest (full width at half maximum of the derivative), px.

    Along ray ``k`` of particle ``p`` (angle 2πk / n_rays, from ``(xc[p], yc[p])``) the
    image is sampled every ``step`` px within ``reach[p]`` px of ``edge[p, k]``; nan where
    the edge is nan, the ray leaves the image, or the half-maximum is not reached within
    the reach. ``sign`` -1 reads the image negated.
    """
    n, n_rays = edge.shape
    h, w = img.shape
    out = np.full((n, n_rays), np.nan)
    cos_t, sin_t = _ray_directions(n_rays)
    m_max = 0
    for p in range(n):
        m_max = max(m_max, int(reach[p] / step))
    prof = np.empty(2 * m_max + 3)
    for p in range(n):
        m = int(reach[p] / step)
        if m < 2:
            continue
        x0 = xc[p]
        y0 = yc[p]
        for k in range(n_rays):
            e = edge[p, k]
            if math.isnan(e):
                continue
            c, s = cos_t[k], sin_t[k]
            # sample t (< 2 m + 3) lies at e + (t - m - 1) step: a ray that leaves the image
            # is skipped (as _sample_ray tests it); one inside it is sampled only as far
            # as the scans below reach (each sample the value _sample_ray gives it)
            ra = e + (-m - 1) * step
            rb = e + (m + 1) * step
            inside = (
                min(x0 + ra * c, x0 + rb * c) >= 0.0
                and min(y0 + ra * s, y0 + rb * s) >= 0.0
                and max(x0 + ra * c, x0 + rb * c) <= w - 1.0
                and max(y0 + ra * s, y0 + rb * s) <= h - 1.0
            )
            if inside:
                for t in range(m, m + 3):
                    prof[t] = sign * _ray_sample(img, x0, y0, e, t - m - 1, step, c, s, h, w)
                lo, hi = m, m + 2
            elif _sample_ray(img, x0, y0, e, -m - 1, step, c, s, sign, prof, 2 * m + 3):
                lo, hi = 0, 2 * m + 2
            else:
                continue
            # derivative at the edge (sample m + 1) and its half-maximum crossings
            d0 = (prof[m + 2] - prof[m]) / (2.0 * step)
            if d0 >= 0.0:
                continue
            half = 0.5 * d0
            left = -1.0
            for t in range(m, 0, -1):
                if t - 1 < lo:
                    lo = t - 1
                    prof[lo] = sign * _ray_sample(img, x0, y0, e, lo - m - 1, step, c, s, h, w)
                d = (prof[t + 1] - prof[t - 1]) / (2.0 * step)
                if d > half:
                    dn = (prof[t + 2] - prof[t]) / (2.0 * step)
                    left = t + (half - d) / (dn - d) if dn != d else float(t)
                    break
            if left < 0.0:
                continue
            right = -1.0
            for t in range(m + 2, 2 * m + 2):
                if t + 1 > hi:
                    hi = t + 1
                    prof[hi] = sign * _ray_sample(img, x0, y0, e, hi - m - 1, step, c, s, h, w)
                d = (prof[t + 1] - prof[t - 1]) / (2.0 * step)
                if d > half:
                    dp = (prof[t] - prof[t - 2]) / (2.0 * step)
                    right = t - (half - d) / (dp - d) if dp != d else float(t)
                    break
            if right >= 0.0:
                out[p, k] = (right - left) * step
    return out


@numba.njit(cache=True)
def layer_extrema(layer, threshold):
    """Rows and columns of the strict-threshold local maxima and minima of one response
    layer, in one pass.

    A pixel (not on the border) is a maximum if ``layer`` there exceeds ``threshold``
    (>= 0) and is at least each of its 8 neighbours, a minimum if it is below
    ``-threshold`` and at most each of them: the sets, in row-major order, that
    ``cv2.dilate`` (``cv2.erode``) with a 3×3 kernel, a comparison and ``np.nonzero``
    give, with the threshold tested first so that the neighbours are read only where it
    passes.

    Returns
    -------
    imax, jmax, imin, jmin : int64 (K,)
    """
    h, w = layer.shape
    cap = 1024
    # one list of both (a minimum's column stored negated, columns >= 1): a second
    # growable pair of arrays in the loop costs numba reference counts per pixel
    ii = np.empty(cap, np.int64)
    jj = np.empty(cap, np.int64)
    n = 0
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            v = layer[i, j]
            if v > threshold:
                if (
                    v >= layer[i - 1, j - 1]
                    and v >= layer[i - 1, j]
                    and v >= layer[i - 1, j + 1]
                    and v >= layer[i, j - 1]
                    and v >= layer[i, j + 1]
                    and v >= layer[i + 1, j - 1]
                    and v >= layer[i + 1, j]
                    and v >= layer[i + 1, j + 1]
                ):
                    jv = j
                else:
                    continue
            elif v < -threshold:
                if (
                    v <= layer[i - 1, j - 1]
                    and v <= layer[i - 1, j]
                    and v <= layer[i - 1, j + 1]
                    and v <= layer[i, j - 1]
                    and v <= layer[i, j + 1]
                    and v <= layer[i + 1, j - 1]
                    and v <= layer[i + 1, j]
                    and v <= layer[i + 1, j + 1]
                ):
                    jv = -j
                else:
                    continue
            else:
                continue
            if n == cap:
                cap *= 2
                ii2 = np.empty(cap, np.int64)
                jj2 = np.empty(cap, np.int64)
                ii2[:n] = ii[:n]
                jj2[:n] = jj[:n]
                ii = ii2
                jj = jj2
            ii[n] = i
            jj[n] = jv
            n += 1
    ii = ii[:n]
    jj = jj[:n]
    mx = jj > 0
    return ii[mx].copy(), jj[mx].copy(), ii[~mx].copy(), -jj[~mx]


#: The (layer, row, column) offsets :func:`layer_neighbours` reads, in its rows' order.
NEIGHBOUR_OFFSETS = (
    (0, 0, 0),
    (-1, 0, 0),
    (1, 0, 0),
    (0, 0, 1),
    (0, 0, -1),
    (0, 1, 0),
    (0, -1, 0),
    (0, 1, 1),
    (0, 1, -1),
    (0, -1, 1),
    (0, -1, -1),
)


@numba.njit(cache=True)
def layer_neighbours(prev, cur, nxt, ii, jj):
    """The values at the pixels ``(ii, jj)`` (not on the border) and at their offsets
    :data:`NEIGHBOUR_OFFSETS` in three adjacent scale-space layers, one row per offset:
    ``out[q] = layer[ii + di, jj + dj]`` for offset ``q = (dk, di, dj)`` (``dk`` -1:
    ``prev``, 0: ``cur``, 1: ``nxt``), in one pass instead of one fancy index each.

    Returns
    -------
    float32 (11, K)
    """
    n = ii.shape[0]
    out = np.empty((11, n), np.float32)
    for p in range(n):
        i = ii[p]
        j = jj[p]
        out[0, p] = cur[i, j]
        out[1, p] = prev[i, j]
        out[2, p] = nxt[i, j]
        out[3, p] = cur[i, j + 1]
        out[4, p] = cur[i, j - 1]
        out[5, p] = cur[i + 1, j]
        out[6, p] = cur[i - 1, j]
        out[7, p] = cur[i + 1, j + 1]
        out[8, p] = cur[i + 1, j - 1]
        out[9, p] = cur[i - 1, j + 1]
        out[10, p] = cur[i - 1, j - 1]
    return out


@numba.njit(cache=True)
def row_nanmedian(a):
    """Median of the non-nan values of each row of ``a`` (nan for an all-nan row).

    The value of ``np.nanmedian(a, axis=1)`` for float64 rows shorter than 600 (numpy's
    masked-sort path: the two central values of the sorted finite entries, summed and
    halved), without its masked-array overhead.
    """
    n, m = a.shape
    out = np.empty(n)
    buf = np.empty(max(m, _NET_SIZE))
    for p in range(n):
        c = 0
        for k in range(m):
            v = a[p, k]
            if not math.isnan(v):
                buf[c] = v
                c += 1
        if c == 0:
            out[p] = np.nan
            continue
        h = c // 2
        if c <= _NET_SIZE:
            _sort_small(buf, c)
            hi = buf[h]
            lo = hi if c % 2 == 1 else buf[h - 1]
        else:
            # a long row: the central value by selection, the one below it the largest
            # of those selected before it
            hi = _select(buf, c, h)
            lo = hi
            if c % 2 == 0:
                lo = buf[0]
                for q in range(1, h):
                    lo = max(lo, buf[q])
        out[p] = (lo + hi) / 2.0
    return out


@numba.njit(cache=True)
def frame_nanmedian(stack):
    """Median over the first axis of a (K, P) float32 stack, skipping nan (nan where a
    column is all nan): a background image from K frames of P values each.

    The values of ``np.nanmedian(stack, axis=0)`` (and of ``np.median`` for a stack
    without nan): the central finite value, or the float32 sum of the two central ones
    halved. numpy takes the masked-array sort path for such short columns (seconds for
    31 frames of a megapixel colour video). Here up to ``_NET_SIZE`` frames are sorted
    by the fixed network of :func:`_sort_small` applied to blocks of columns at once
    (nan read as +inf, counted apart), each exchange a loop over the block's columns
    that the compiler vectorises; more frames by :func:`row_nanmedian`.
    """
    k_frames, n = stack.shape
    if k_frames > _NET_SIZE:
        return row_nanmedian(stack.T).astype(np.float32)  # float64 halves, then float32
    out = np.empty(n, np.float32)
    half = np.float32(0.5)
    block = 256
    rows = np.empty((_NET_SIZE, block), np.float32)
    count = np.empty(block, np.int64)
    inf = np.float32(np.inf)
    for b0 in range(0, n, block):
        m = min(block, n - b0)
        count[:m] = 0
        for k in range(k_frames):
            for q in range(m):
                v = stack[k, b0 + q]
                if math.isnan(v):
                    rows[k, q] = inf
                else:
                    rows[k, q] = v
                    count[q] += 1
        rows[k_frames:, :m] = inf
        for t in range(_NET_I.shape[0]):
            _exchange(rows[_NET_I[t]], rows[_NET_J[t]], m)
        for q in range(m):
            c = count[q]
            h = c >> 1
            if c == 0:
                out[b0 + q] = np.nan
            elif c & 1:
                out[b0 + q] = rows[h, q]
            else:
                out[b0 + q] = (rows[h - 1, q] + rows[h, q]) * half
    return out


@numba.njit(cache=True, inline="always")
def _exchange(lo, hi, m):
    """One comparator of a sorting network on ``m`` columns at once: ``lo[q], hi[q]`` become
    their minimum and maximum (no nan)."""
    for q in range(m):
        a = lo[q]
        b = hi[q]
        lo[q] = min(a, b)
        hi[q] = max(a, b)


@numba.njit(cache=True, inline="always")
def _select(buf, c, k):
    """The ``k``-th smallest (0-based) of ``buf[:c]`` (no nan), by Wirth's selection:
    ``buf[:c]`` is reordered so that the values before position ``k`` are at most
    ``buf[k]`` and those after at least it."""
    lo = 0
    hi = c - 1
    while lo < hi:
        x = buf[k]
        i = lo
        j = hi
        while True:
            while buf[i] < x:
                i += 1
            while x < buf[j]:
                j -= 1
            if i <= j:
                t = buf[i]
                buf[i] = buf[j]
                buf[j] = t
                i += 1
                j -= 1
            if i > j:
                break
        if j < k:
            lo = i
        if k < i:
            hi = j
    return buf[k]


@numba.njit(cache=True, inline="always")
def _insertion_sort(buf, c):
    """Sort ``buf[:c]`` (no nan) in place: for the short rows (rays) of these kernels it
    is faster than a general sort, and allocates nothing."""
    for a in range(1, c):
        v = buf[a]
        b = a - 1
        while b >= 0 and buf[b] > v:
            buf[b + 1] = buf[b]
            b -= 1
        buf[b + 1] = v


@numba.njit(cache=True)
def greedy_no_clash(order, owner, other, n):
    """Greedy selection: in ``order``, each item is kept unless one it clashes with was
    kept before it. The clashes are the pairs ``(owner[q], other[q])``, grouped by owner
    (ascending, as :func:`numpy.repeat` of per-item neighbour lists gives them).

    Returns
    -------
    keep : bool (n,)
    """
    start = np.full(n + 1, 0, np.int64)
    for q in range(owner.shape[0]):
        start[owner[q] + 1] += 1
    for i in range(n):
        start[i + 1] += start[i]
    keep = np.zeros(n, np.bool_)
    for t in range(order.shape[0]):
        i = order[t]
        clash = False
        for q in range(start[i], start[i + 1]):
            if keep[other[q]]:
                clash = True
                break
        keep[i] = not clash
    return keep


@numba.njit(cache=True)
def drop_later_of_pairs(first, second, n):
    """Greedy pass over pairs of the same thing: in the pairs' order, of a pair
    ``(first[q], second[q])`` whose items are both still kept, ``second[q]`` is dropped.

    Returns
    -------
    keep : bool (n,)
    """
    keep = np.ones(n, np.bool_)
    for q in range(first.shape[0]):
        if keep[first[q]] and keep[second[q]]:
            keep[second[q]] = False
    return keep


@numba.njit(cache=True)
def _select_bits(bits, k):
    """The k-th smallest (0-based) of ``bits`` (uint32), by a radix select: a histogram of
    the high 16 bits finds the bucket that holds it, one of the low 16 bits within that
    bucket the value."""
    hist = np.zeros(65536, np.int64)
    for q in range(bits.shape[0]):
        hist[bits[q] >> 16] += 1
    acc = 0
    hi = 0
    for b in range(65536):
        if acc + hist[b] > k:
            hi = b
            break
        acc += hist[b]
    rest = k - acc
    hist[:] = 0
    for q in range(bits.shape[0]):
        v = bits[q]
        if (v >> 16) == hi:
            hist[v & 0xFFFF] += 1
    acc = 0
    for b in range(65536):
        if acc + hist[b] > rest:
            return np.uint32((hi << 16) | b)
        acc += hist[b]
    return np.uint32(0)  # not reached for 0 <= k < len(bits)


@numba.njit(cache=True)
def median_nonnegative(values):
    """``np.median`` of a 1-D float32 array of values >= 0 (nan if any is nan): for such
    floats the order of their bit patterns is their numeric order, so the two central
    values are found by a radix select in a few passes instead of a partition. The
    float32 mean of the two central values for an even count, as NumPy computes it."""
    n = values.shape[0]
    if n == 0:
        return np.float32(np.nan)
    for q in range(n):
        if math.isnan(values[q]):
            return np.float32(np.nan)
    bits = values.view(np.uint32)
    h = n // 2
    b = _select_bits(bits, h)
    vb = np.array([b]).view(np.float32)[0]
    if n % 2 == 1:
        return vb
    a = _select_bits(bits, h - 1)
    va = np.array([a]).view(np.float32)[0]
    return (va + vb) / np.float32(2.0)


@numba.njit(cache=True)
def _select_small(buf, c, k, hist):
    """The k-th smallest (0-based) of ``buf[:c]`` (uint32), by a radix select of 8 bits a
    pass; ``buf`` is overwritten (each pass keeps the bucket that holds the value)."""
    shift = 24
    while True:
        hist[:] = 0
        for q in range(c):
            hist[(buf[q] >> shift) & 255] += 1
        acc = 0
        b = 0
        for b in range(256):
            if acc + hist[b] > k:
                break
            acc += hist[b]
        k -= acc
        m = 0
        for q in range(c):  # branch-free compaction
            x = buf[q]
            buf[m] = x
            m += ((x >> shift) & 255) == b
        c = m
        if shift == 0 or c == 1:
            return buf[k]
        shift -= 8


@numba.njit(cache=True)
def block_medians_nonnegative(img, tile):
    """``np.median`` of each ``tile``×``tile`` block of a 2-D float32 array of values >= 0,
    as ``np.median(img[:th*tile, :tw*tile].reshape(th, tile, tw, tile), axis=(1, 3))``
    gives it (``th, tw = h // tile, w // tile``, at least 1; a block is the whole height
    or width when it is below ``tile``; nan where a block holds a nan). The two central
    values of each block by a radix select on the bit patterns (their order is the
    numeric order for such floats), their float32 mean for an even count as NumPy's."""
    h, w = img.shape
    th = max(1, h // tile)
    tw = max(1, w // tile)
    bh = min(tile, h)
    bw = min(tile, w)
    n = bh * bw
    half = n // 2
    bits = np.empty(n, np.uint32)
    hist = np.zeros(256, np.int64)
    out = np.empty((th, tw), np.float32)
    u = img.view(np.uint32)
    one = np.empty(1, np.uint32)
    one_f = one.view(np.float32)
    for bi in range(th):
        for bj in range(tw):
            c = 0
            has_nan = False
            for i in range(bi * bh, bi * bh + bh):
                for j in range(bj * bw, bj * bw + bw):
                    v = img[i, j]
                    if math.isnan(v):
                        has_nan = True
                    bits[c] = u[i, j]
                    c += 1
            if has_nan:
                out[bi, bj] = np.nan
                continue
            one[0] = _select_small(bits, n, half, hist)
            vb = one_f[0]
            if n % 2 == 1:
                out[bi, bj] = vb
                continue
            # the value just below the central one: vb itself unless `half` values are
            # strictly smaller, then the largest of those
            below = 0
            va = np.float32(-1.0)
            for i in range(bi * bh, bi * bh + bh):
                for j in range(bj * bw, bj * bw + bw):
                    v = img[i, j]
                    lt = v < vb
                    below += lt
                    va = max(va, v if lt else np.float32(-1.0))
            if below < half:
                va = vb
            out[bi, bj] = (va + vb) / np.float32(2.0)
    return out


@numba.njit(cache=True)
def order_statistics(values, ks):
    """The ``ks``-th smallest (0-based, each ``0 <= k < n``) of a 1-D float32 array, as a
    sort would give them, and whether it holds a nan (then the values are meaningless).

    A radix select over keys whose unsigned order is the numeric order (the bit pattern
    with its sign bit set for a value >= 0, all bits flipped for one < 0): one histogram
    of the keys' high 16 bits for all ``ks``, then one of the low 16 bits within each
    bucket found. Two passes over the data instead of a partition of a copy.
    """
    u = values.view(np.uint32)
    n = u.shape[0]
    m = ks.shape[0]
    hist = np.zeros(65536, np.int64)
    has_nan = False
    for q in range(n):
        b = u[q]
        if (b & 0x7FFFFFFF) > 0x7F800000:
            has_nan = True
        key = ~b if b >> 31 else b | np.uint32(0x80000000)
        hist[key >> 16] += 1
    out = np.zeros(m, np.float32)
    if has_nan:
        return out, True
    hi = np.zeros(m, np.int64)
    rest = np.zeros(m, np.int64)
    for t in range(m):
        acc = 0
        for b in range(65536):
            if acc + hist[b] > ks[t]:
                hi[t] = b
                rest[t] = ks[t] - acc
                break
            acc += hist[b]
    # each bucket found gets one histogram of the low bits (ks in one bucket share it)
    slot = np.full(65536, -1, np.int64)
    row = np.zeros(m, np.int64)
    n_rows = 0
    for t in range(m):
        if slot[hi[t]] < 0:
            slot[hi[t]] = n_rows
            n_rows += 1
        row[t] = slot[hi[t]]
    low = np.zeros((n_rows, 65536), np.int64)
    for q in range(n):
        b = u[q]
        key = ~b if b >> 31 else b | np.uint32(0x80000000)
        r = slot[key >> 16]
        if r >= 0:
            low[r, key & 0xFFFF] += 1
    one = np.empty(1, np.uint32)
    one_f = one.view(np.float32)
    for t in range(m):
        acc = 0
        for b in range(65536):
            if acc + low[row[t], b] > rest[t]:
                key = np.uint32((hi[t] << 16) | b)
                one[0] = key & np.uint32(0x7FFFFFFF) if key >> 31 else ~key
                out[t] = one_f[0]
                break
            acc += low[row[t], b]
    return out, False


@numba.njit(cache=True)
def scaled_laplacian(img, scale, out):
    """``out = scale * ∇²img``: the 5-point Laplacian (``cv2.Laplacian`` with ``ksize=1``,
    replicated border) times ``scale``, in one pass instead of a filter and a product.

    float32 throughout, the sum taken in ``cv2.filter2D``'s order of the kernel's nonzero
    taps (up + left - 4 centre + right + down), then multiplied by ``scale``: the values
    of ``cv2.Laplacian(img, cv2.CV_32F, ksize=1, borderType=cv2.BORDER_REPLICATE) *
    np.float32(scale)``."""
    h, w = img.shape
    k = np.float32(scale)
    m4 = np.float32(-4.0)
    for i in range(h):
        iu = i - 1 if i > 0 else 0
        idn = i + 1 if i < h - 1 else h - 1
        # border columns with the replicated neighbour, the inner ones without tests
        for j in (0, w - 1):
            jl = j - 1 if j > 0 else 0
            jr = j + 1 if j < w - 1 else w - 1
            out[i, j] = (img[iu, j] + img[i, jl] + m4 * img[i, j] + img[i, jr] + img[idn, j]) * k
        for j in range(1, w - 1):
            out[i, j] = (
                img[iu, j] + img[i, j - 1] + m4 * img[i, j] + img[i, j + 1] + img[idn, j]
            ) * k
    return out


@numba.njit(cache=True)
def footprint_maxima(response, threshold, dy, dx):
    """Pixels above ``threshold`` that no pixel of their footprint exceeds.

    The footprint is the offsets ``(dy[k], dx[k])`` (rows, columns; nearest first, so a
    pixel with a higher neighbour is rejected after a few looks); offsets that leave the
    image are ignored, and the one-pixel image border is never a maximum. The result is
    ``(response >= dilate(response, footprint)) & (response > threshold)`` with the
    border cleared, pixel for pixel, at a cost that grows with the number of pixels above
    ``threshold`` rather than with the image area times the footprint area.
    """
    h, w = response.shape
    out = np.zeros((h, w), dtype=np.bool_)
    n = dy.shape[0]
    for i in range(1, h - 1):
        for j in range(1, w - 1):
            v = response[i, j]
            if not v > threshold:
                continue
            peak = True
            for k in range(n):
                y = i + dy[k]
                x = j + dx[k]
                if 0 <= y < h and 0 <= x < w and response[y, x] > v:
                    peak = False
                    break
            out[i, j] = peak
    return out


@numba.njit(cache=True)
def disk_change_quantile(frame, level, noise, trusted, xs, ys, rs, q, min_share):
    """Per disk ``(xs, ys, rs)`` (px), the ``q`` quantile of ``|frame - level| / noise``
    over its trusted pixels (nan where fewer than ``min_share`` of its pixels are
    trusted). Images are float32 ``H × W``; ``trusted`` bool."""
    h, w = frame.shape
    out = np.full(xs.size, np.nan)
    for k in range(xs.size):
        x, y, r = xs[k], ys[k], rs[k]
        if not (np.isfinite(x) and np.isfinite(y) and np.isfinite(r)) or r <= 0:
            continue
        i0 = max(0, int(math.floor(y - r)))
        i1 = min(h - 1, int(math.ceil(y + r)))
        j0 = max(0, int(math.floor(x - r)))
        j1 = min(w - 1, int(math.ceil(x + r)))
        if i1 < i0 or j1 < j0:
            continue
        buf = np.empty((i1 - i0 + 1) * (j1 - j0 + 1))
        m = 0
        total = 0
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                if (j - x) ** 2 + (i - y) ** 2 > r * r:
                    continue
                total += 1
                if trusted[i, j] and noise[i, j] > 0.0:
                    buf[m] = abs(frame[i, j] - level[i, j]) / noise[i, j]
                    m += 1
        if m == 0 or m < min_share * total:
            continue
        vals = np.sort(buf[:m])
        out[k] = vals[min(m - 1, int(q * (m - 1) + 0.5))]
    return out
