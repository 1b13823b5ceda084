"""Batched ray casting: many robots' beam fans in one vectorised pass, and robots as discs.

One simulator process hosting many robots (``server/multi.py``) casts every robot's laser at
once: the per-call numpy overhead that dominates a single 361-beam cast (~60 us, mostly fixed
cost) is paid once per cycle instead of once per robot. The kernel is :func:`raycast.cast` with a
robot axis added; the result is identical per robot (tested against it)::

    ranges = cast_many(poses, beams, segs, max_range)              # (N, B)
    ranges = np.minimum(ranges, cast_discs_many(poses, beams, centres, radius, max_range, own))

:func:`cast_discs_many` makes other robots visible: each robot is a disc of ``radius`` at its
centre, and a beam's range to it is the exact ray/circle distance.
"""

from __future__ import annotations

import math

import numpy as np

from .raycast import _ROT_C, _ROT_S, FACING_EPS, ORIGIN_EPS, SPAN_EPS, U_EPS, Beams, Segments


def _pairs_flat(
    ext: np.ndarray, lo: np.ndarray, hi: np.ndarray, keep: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Item and ``ext`` beam indices ``(P,)`` of every beam inside each item's span [lo, hi].

    ``lo``/``hi``/``keep`` are flat ``(K,)``; items with ``keep`` False get no pairs. With
    thousands of items (robots x segments) ``np.repeat`` lays the pairs out faster than the binary
    search :func:`raycast._pairs` uses for one robot's hundred segments (measured: 5.8 against
    7.6 ms for 100 robots in clutter30).
    """
    i0 = np.searchsorted(ext, lo)
    count = np.searchsorted(ext, hi)
    count -= i0
    count *= keep
    item = np.repeat(np.arange(lo.size), count)
    first = np.cumsum(count)
    first -= count  # the pair number of each item's first pair
    ext_idx = np.arange(item.size) + np.repeat(i0 - first, count)
    return item, ext_idx


def _fold(buf: np.ndarray, n_beams: int) -> np.ndarray:
    """``(N, 2B)`` ranges per ``ext`` index folded onto the B beams: ``(N, B)``."""
    return np.minimum(buf[:, :n_beams], buf[:, n_beams:])


def cast_many(poses: np.ndarray, beams: Beams, segs: Segments, max_range: float) -> np.ndarray:
    """Ranges ``(N, B)`` of the beam fan from each pose ``(N, 3)`` against the same segments.

    1. rotate the segments into every robot's frame at once ``(N, 6, M)``;
    2. spans and back-face culling per (robot, segment), as :func:`raycast.cast`;
    3. (robot, segment, beam) triples by binary search, solved in one pass;
    4. the nearest hit per (robot, beam).
    """
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    n, nb, m = poses.shape[0], beams.count, segs.count
    if n == 0:
        return np.empty((0, nb))
    if m == 0:
        return np.full((n, nb), max_range)
    x, y, th = poses[:, 0], poses[:, 1], poses[:, 2]
    c, s = np.cos(th), np.sin(th)
    rows = segs.rows
    q = c[:, None, None] * (_ROT_C @ rows)[None] + s[:, None, None] * (_ROT_S @ rows)[None]
    ox = c * x + s * y
    oy = c * y - s * x
    q[:, 0:2] -= ox[:, None, None]
    q[:, 2:4] -= oy[:, None, None]
    num = q[:, 0] * q[:, 5] - q[:, 2] * q[:, 4]  # (N, M)
    ang = np.arctan2(q[:, 2:4], q[:, 0:2])  # (N, 2, M)
    lo = ang[:, 1] - SPAN_EPS
    hi = lo + np.mod(ang[:, 0] - ang[:, 1], 2.0 * math.pi) + 2.0 * SPAN_EPS
    item, ext_idx = _pairs_flat(beams.ext, lo.ravel(), hi.ravel(), (num < -FACING_EPS).ravel())
    robot = item // m
    qf = q.transpose(1, 0, 2).reshape(6, n * m)
    ax, ay, ex, ey = qf[0][item], qf[2][item], qf[4][item], qf[5][item]
    cb, sb = beams.cos_ext[ext_idx], beams.sin_ext[ext_idx]
    den = cb * ey - sb * ex
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t = num.ravel()[item] / den
        u = (ax * sb - ay * cb) / den
    ok = (t > ORIGIN_EPS) & (np.abs(u - 0.5) <= 0.5 + U_EPS)
    t[~ok] = np.inf
    buf = np.full(n * 2 * nb, max_range)
    np.minimum.at(buf, robot * (2 * nb) + ext_idx, t)
    return _fold(buf.reshape(n, 2 * nb), nb)


def cast_discs_many(
    poses: np.ndarray,
    beams: Beams,
    centres: np.ndarray,
    radius: float,
    max_range: float,
    own: np.ndarray | None = None,
) -> np.ndarray:
    """Ranges ``(N, B)`` from each pose ``(N, 3)`` to discs of ``radius`` at ``centres`` ``(K, 2)``.

    ``own`` ``(N,)``: the disc index of each robot itself (skipped; -1 for none). A disc that
    contains the origin is skipped too (it cannot be seen from inside). Nothing hit: ``max_range``.

    1. per (robot, disc): distance, bearing in the robot frame, and the half-angle it subtends;
    2. the beams inside each span, by binary search on the sorted beam angles;
    3. the exact ray/circle distance of each (beam, disc) pair; the nearest per beam.
    """
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    centres = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
    n, nb, k = poses.shape[0], beams.count, centres.shape[0]
    if n == 0 or k == 0:
        return np.full((n, nb), max_range)
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    dx = centres[None, :, 0] - poses[:, 0, None]  # (N, K)
    dy = centres[None, :, 1] - poses[:, 1, None]
    rx = c[:, None] * dx + s[:, None] * dy  # the disc centre in the robot frame
    ry = c[:, None] * dy - s[:, None] * dx
    d2 = rx * rx + ry * ry
    keep = (d2 > radius * radius) & (d2 < (max_range + radius) ** 2)
    if own is not None:
        idx = np.asarray(own, dtype=np.int64)
        mine = idx >= 0
        keep[np.flatnonzero(mine), idx[mine]] = False
    bearing = np.arctan2(ry, rx)
    half = np.arcsin(np.minimum(1.0, radius / np.sqrt(np.maximum(d2, 1e-300))))
    lo = bearing - half - SPAN_EPS
    hi = bearing + half + SPAN_EPS
    wrap = lo < -math.pi  # a span starting below -pi is the same span shifted by 2 pi
    lo = np.where(wrap, lo + 2.0 * math.pi, lo)
    hi = np.where(wrap, hi + 2.0 * math.pi, hi)
    item, ext_idx = _pairs_flat(beams.ext, lo.ravel(), hi.ravel(), keep.ravel())
    robot = item // k
    cx, cy, dd = rx.ravel()[item], ry.ravel()[item], d2.ravel()[item]
    cb, sb = beams.cos_ext[ext_idx], beams.sin_ext[ext_idx]
    along = cb * cx + sb * cy  # the centre's projection on the beam
    disc = radius * radius - (dd - along * along)
    ok = (disc >= 0.0) & (along > 0.0)
    t = np.where(ok, along - np.sqrt(np.maximum(disc, 0.0)), np.inf)
    t[t <= ORIGIN_EPS] = np.inf
    buf = np.full(n * 2 * nb, max_range)
    np.minimum.at(buf, robot * (2 * nb) + ext_idx, t)
    return _fold(buf.reshape(n, 2 * nb), nb)
