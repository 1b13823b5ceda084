"""Small 2D geometry kernels the simulator shares: poses, polygons, discs against segments.

Poses are ``(x, y, th)`` tuples of floats (metres, radians); segments are rows ``[ax, ay, bx, by]``
of an ``(M, 4)`` float64 array. Scalar pose algebra uses :mod:`math` (numpy's per-call overhead
dominates for three numbers); anything over many segments is vectorised::

    rel = compose(inverse(robot), target)           # the target seen from the robot
    d2 = disc_clearance2(np.array([[x, y]]), seg)   # (1, M) squared distances to every segment
"""

from __future__ import annotations

import math

import numpy as np

Pose = tuple[float, float, float]

TWO_PI = 2.0 * math.pi


def wrap(a: float) -> float:
    """Return ``a`` wrapped into (-pi, pi]: headings compare and subtract without 2*pi jumps."""
    a = math.fmod(a + math.pi, TWO_PI)
    if a <= 0.0:
        a += TWO_PI
    return a - math.pi


def compose(a: Pose, b: Pose) -> Pose:
    """Return ``a (+) b``: pose ``b`` given in frame ``a``, expressed in ``a``'s parent frame."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], wrap(a[2] + b[2]))


def inverse(a: Pose) -> Pose:
    """Return the pose ``(-) a``, so that ``compose(inverse(a), a)`` is the identity."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return (-c * a[0] - s * a[1], s * a[0] - c * a[1], wrap(-a[2]))


def transform_point(a: Pose, p: tuple[float, float]) -> tuple[float, float]:
    """Return point ``p`` given in frame ``a`` expressed in ``a``'s parent frame."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return (a[0] + c * p[0] - s * p[1], a[1] + s * p[0] + c * p[1])


def signed_area(poly: np.ndarray) -> float:
    """Shoelace area of a polygon ``(N, 2)``: positive when the vertices run counter-clockwise."""
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def rectangle(center: tuple[float, float], size: tuple[float, float], angle: float) -> np.ndarray:
    """Corners ``(4, 2)`` of a ``size`` rectangle centred on ``center``, rotated by ``angle`` rad.

    Counter-clockwise, as every obstacle polygon is stored (see :func:`segments_of`).
    """
    hw, hh = 0.5 * size[0], 0.5 * size[1]
    local = np.array([[-hw, -hh], [hw, -hh], [hw, hh], [-hw, hh]])
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    return local @ rot.T + np.asarray(center, dtype=float)


def segments_of(poly: np.ndarray) -> np.ndarray:
    """Edges ``(N, 4)`` of a closed polygon ``(N, 2)``: rows ``[ax, ay, bx, by]``, in order."""
    return np.hstack([poly, np.roll(poly, -1, axis=0)])


def _segments_cross(p: np.ndarray, q: np.ndarray) -> bool:
    """Whether the closed segments ``p`` and ``q`` (each ``[ax, ay, bx, by]``) touch or cross."""

    def orient(ax: float, ay: float, bx: float, by: float, cx: float, cy: float) -> float:
        return (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)

    def on_seg(ax: float, ay: float, bx: float, by: float, cx: float, cy: float) -> bool:
        return min(ax, bx) <= cx <= max(ax, bx) and min(ay, by) <= cy <= max(ay, by)

    a1, a2, b1, b2 = p
    c1, c2, d1, d2 = q
    o1 = orient(a1, a2, b1, b2, c1, c2)
    o2 = orient(a1, a2, b1, b2, d1, d2)
    o3 = orient(c1, c2, d1, d2, a1, a2)
    o4 = orient(c1, c2, d1, d2, b1, b2)
    if ((o1 > 0 > o2) or (o1 < 0 < o2)) and ((o3 > 0 > o4) or (o3 < 0 < o4)):
        return True
    return bool(
        (o1 == 0 and on_seg(a1, a2, b1, b2, c1, c2))
        or (o2 == 0 and on_seg(a1, a2, b1, b2, d1, d2))
        or (o3 == 0 and on_seg(c1, c2, d1, d2, a1, a2))
        or (o4 == 0 and on_seg(c1, c2, d1, d2, b1, b2))
    )


#: Candidate edge pairs tested per numpy batch in :func:`is_simple` (bounds its memory).
_PAIR_BATCH = 1 << 20


def _cross_many(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """:func:`_segments_cross` for the rows of ``p`` and ``q`` (each ``(K, 4)``) at once."""

    def orient(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
        return (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])

    def on_seg(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
        return (
            (np.minimum(a[:, 0], b[:, 0]) <= c[:, 0])
            & (c[:, 0] <= np.maximum(a[:, 0], b[:, 0]))
            & (np.minimum(a[:, 1], b[:, 1]) <= c[:, 1])
            & (c[:, 1] <= np.maximum(a[:, 1], b[:, 1]))
        )

    a, b, c, d = p[:, 0:2], p[:, 2:4], q[:, 0:2], q[:, 2:4]
    o1, o2, o3, o4 = orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b)
    proper = (((o1 > 0) & (o2 < 0)) | ((o1 < 0) & (o2 > 0))) & (
        ((o3 > 0) & (o4 < 0)) | ((o3 < 0) & (o4 > 0))
    )
    touch = (
        ((o1 == 0) & on_seg(a, b, c))
        | ((o2 == 0) & on_seg(a, b, d))
        | ((o3 == 0) & on_seg(c, d, a))
        | ((o4 == 0) & on_seg(c, d, b))
    )
    out: np.ndarray = proper | touch
    return out


def is_simple(poly: np.ndarray) -> bool:
    """Whether a polygon ``(N, 2)`` is simple: no two non-adjacent edges touch, no repeated vertex.

    Sweep and prune: the edges sorted by their lowest x, each is tested only against the edges
    whose x span overlaps its own (and then whose y span does), in numpy batches. A polygon
    whose edges do not all span one x range costs about N log N; the worst case (every edge
    across the whole width) is N^2 / 2 pair tests, which a world's vertex limit bounds.
    """
    n = len(poly)
    if len({(float(x), float(y)) for x, y in poly}) != n:
        return False
    edges = segments_of(np.asarray(poly, dtype=np.float64))
    xlo = np.minimum(edges[:, 0], edges[:, 2])
    xhi = np.maximum(edges[:, 0], edges[:, 2])
    ylo = np.minimum(edges[:, 1], edges[:, 3])
    yhi = np.maximum(edges[:, 1], edges[:, 3])
    order = np.argsort(xlo, kind="stable")
    xs = xlo[order]
    # edge order[k] meets, in x, the edges order[k+1 .. stop[k]-1]
    stop = np.searchsorted(xs, xhi[order], side="right")
    counts = np.maximum(stop - np.arange(n) - 1, 0)
    k0 = 0
    while k0 < n:
        # a batch of sweep positions whose candidate pairs fit the batch size
        csum = np.cumsum(counts[k0:])
        k1 = k0 + max(1, int(np.searchsorted(csum, _PAIR_BATCH, side="right")))
        k1 = min(k1, n)
        ks = np.arange(k0, k1)
        reps = counts[k0:k1]
        if reps.sum():
            first = np.repeat(ks, reps)
            offs = np.arange(int(reps.sum())) - np.repeat(np.cumsum(reps) - reps, reps)
            i, j = order[first], order[first + 1 + offs]
            keep = (ylo[i] <= yhi[j]) & (ylo[j] <= yhi[i])
            gap = np.abs(i - j)
            keep &= (gap != 1) & (gap != n - 1)  # adjacent edges share a vertex
            i, j = i[keep], j[keep]
            if len(i) and _cross_many(edges[i], edges[j]).any():
                return False
        k0 = k1
    return True


def disc_clearance2(points: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """Squared distances ``(K, M)`` from ``points`` ``(K, 2)`` to the segments ``seg`` ``(M, 4)``.

    A disc of radius r at a point overlaps a segment iff this is below r**2.
    """
    a = seg[:, 0:2]
    e = seg[:, 2:4] - a
    len2 = np.einsum("ij,ij->i", e, e)
    len2 = np.where(len2 > 0.0, len2, 1.0)  # a zero-length edge degenerates to its endpoint
    rel = points[:, None, :] - a[None, :, :]  # (K, M, 2)
    u = np.clip(np.einsum("kmj,mj->km", rel, e) / len2, 0.0, 1.0)
    d = rel - u[:, :, None] * e[None, :, :]
    return np.einsum("kmj,kmj->km", d, d)


def points_in_polygons(points: np.ndarray, seg: np.ndarray, owner: np.ndarray) -> np.ndarray:
    """Whether each point ``(K, 2)`` lies strictly inside any closed polygon; shape ``(K,)``.

    ``seg`` ``(M, 4)`` are the polygons' edges and ``owner`` ``(M,)`` the polygon index of each
    edge (the even-odd rule is applied per polygon, so overlapping polygons are fine).
    """
    if len(seg) == 0:
        return np.zeros(len(points), dtype=bool)
    px = points[:, 0:1]
    py = points[:, 1:2]
    ax, ay, bx, by = seg[:, 0], seg[:, 1], seg[:, 2], seg[:, 3]
    straddle = (ay > py) != (by > py)  # (K, M): the edge spans the point's horizontal line
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        xcross = ax + (py - ay) * (bx - ax) / (by - ay)
    crossing = straddle & (px < xcross)
    # crossings per (point, polygon), counted sparsely: a dense (K, P) or (M, P) table would be
    # gigabytes for a map of thousands of rectangles
    k, m = np.nonzero(crossing)
    inside = np.zeros(len(points), dtype=bool)
    if k.size:
        n_poly = int(owner.max()) + 1
        pairs, counts = np.unique(k * n_poly + owner[m], return_counts=True)
        inside[pairs[counts % 2 == 1] // n_poly] = True
    return inside
