"""The clogging arch: the lowest chain of touching particles spanning the exit.

One function, :func:`find_arch`, used by the simulator on its final state and by the
video analysis on detected particles (with a contact tolerance for the detection error),
so both call an arch the same thing.

Definition
----------
Particles i and j *touch* when ``|r_i - r_j| < (R_i + R_j)(1 + contact_tolerance)``; a
particle touches an inclined wall when its distance to that wall's SEGMENT (exit corner
included) is below ``R_i (1 + contact_tolerance)``. Only the two inclined walls count, not
the box walls or the lid. A *spanning chain* is a path in the contact graph from a
particle touching the left wall to one touching the right wall (one particle touching
both is a chain of one). The arch is the *lowest* spanning chain: among all spanning
chains, the one whose highest particle centre is lowest (a minimax path in the height of
the centres, y measured upstream from the exit); among those, the one with the fewest
particles; remaining ties go to the chain a breadth-first search meets first (sources
in increasing index order). The chain is returned ordered from the left wall to the
right wall.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from clogkit.hopper import LEFT_WALL, RIGHT_WALL, Hopper


def contact_pairs(
    x: np.ndarray, y: np.ndarray, r: np.ndarray, *, contact_tolerance: float = 0.0
) -> np.ndarray:
    """Pairs of touching particles, ``(P, 2)`` int array with ``i < j``.

    Two particles touch when their centre distance is below
    ``(R_i + R_j)(1 + contact_tolerance)``.
    """
    from scipy.spatial import cKDTree

    pts = np.column_stack([x, y])
    if len(pts) < 2:
        return np.empty((0, 2), dtype=np.int64)
    reach = 2.0 * float(np.max(r)) * (1.0 + contact_tolerance)
    pairs = cKDTree(pts).query_pairs(reach, output_type="ndarray").astype(np.int64)
    if len(pairs) == 0:
        return np.empty((0, 2), dtype=np.int64)
    dist = np.hypot(*(pts[pairs[:, 0]] - pts[pairs[:, 1]]).T)
    touching = dist < (r[pairs[:, 0]] + r[pairs[:, 1]]) * (1.0 + contact_tolerance)
    pairs = np.sort(pairs[touching], axis=1)
    order = np.lexsort((pairs[:, 1], pairs[:, 0]))
    return pairs[order]


def wall_contacts(
    x: np.ndarray,
    y: np.ndarray,
    r: np.ndarray,
    hopper: Hopper,
    *,
    contact_tolerance: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Whether each particle touches the left and the right inclined wall (two bool arrays)."""
    pts = np.column_stack([x, y])
    _, distance = hopper.closest_points(pts)
    limit = r * (1.0 + contact_tolerance)
    return distance[:, LEFT_WALL] < limit, distance[:, RIGHT_WALL] < limit


def find_arch(
    x: np.ndarray,
    y: np.ndarray,
    r: np.ndarray,
    hopper: Hopper,
    *,
    contact_tolerance: float = 0.0,
) -> np.ndarray:
    """Indices of the particles of the lowest chain spanning the exit (see module doc).

    Parameters
    ----------
    x, y, r : array_like, shape (N,)
        Centres and radii in the hopper frame (y upstream, same length unit as
        ``hopper``).
    hopper : clogkit.hopper.Hopper
        The geometry; only its two inclined walls are used.
    contact_tolerance : float
        Relative slack on contact distances (0 for simulation states, about 0.1-0.2 for
        particles detected in video frames).

    Returns
    -------
    ndarray of int
        Particle indices ordered from the left wall to the right wall; empty when no
        chain spans the exit.

    Examples
    --------
    >>> from clogkit.hopper import Hopper
    >>> h = Hopper(exit_width=1.6, wall_angle_deg=34.0)
    >>> find_arch([0.0], [0.5], [1.0], h)  # one droplet plugging the exit
    array([0])
    >>> find_arch([0.0], [5.0], [1.0], h)  # too high to touch either wall
    array([], dtype=int64)
    """
    x = np.asarray(x, dtype=np.float64).ravel()
    y = np.asarray(y, dtype=np.float64).ravel()
    r = np.asarray(r, dtype=np.float64).ravel()
    if not (len(x) == len(y) == len(r)):
        raise ValueError(f"x, y, r must have the same length, got {len(x)}, {len(y)}, {len(r)}")
    if contact_tolerance < 0:
        raise ValueError(f"contact_tolerance must be >= 0, got {contact_tolerance!r}")
    n = len(x)
    empty = np.empty(0, dtype=np.int64)
    if n == 0:
        return empty
    left, right = wall_contacts(x, y, r, hopper, contact_tolerance=contact_tolerance)
    if not (left.any() and right.any()):
        return empty
    pairs = contact_pairs(x, y, r, contact_tolerance=contact_tolerance)
    neighbours: list[list[int]] = [[] for _ in range(n)]
    for i, j in pairs:
        neighbours[i].append(int(j))
        neighbours[j].append(int(i))

    # Minimax height: add particles from the lowest up (union-find) until one component
    # touches both walls; the height of the particle that closed it is the arch's top.
    parent = np.arange(n)
    has_left = left.copy()
    has_right = right.copy()
    added = np.zeros(n, dtype=bool)

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    top = None
    for i in np.lexsort((np.arange(n), y)):
        i = int(i)
        added[i] = True
        for j in neighbours[i]:
            if added[j]:
                a, b = root(i), root(j)
                if a != b:
                    parent[b] = a
                    has_left[a] |= has_left[b]
                    has_right[a] |= has_right[b]
        a = root(i)
        if has_left[a] and has_right[a]:
            top = y[i]
            break
    if top is None:
        return empty

    # Fewest particles among chains below that height: breadth-first search from every
    # particle touching the left wall at once.
    allowed = y <= top
    previous = np.full(n, -2, dtype=np.int64)
    queue: deque[int] = deque()
    for i in np.flatnonzero(left & allowed):
        previous[i] = -1
        queue.append(int(i))
    while queue:
        i = queue.popleft()
        if right[i]:
            chain = []
            while i >= 0:
                chain.append(i)
                i = int(previous[i])
            return np.asarray(chain[::-1], dtype=np.int64)
        for j in sorted(neighbours[i]):
            if allowed[j] and previous[j] == -2:
                previous[j] = i
                queue.append(j)
    return empty  # pragma: no cover - the union-find step guarantees a path
