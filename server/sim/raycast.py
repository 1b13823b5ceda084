"""Ray casting of a fan of beams against line segments: the rangers' one numerical kernel.

Three implementations with one contract, so that the fast ones can be tested against the obvious
one:

- :func:`cast_brute` intersects every beam with every segment in one ``(B, M)`` broadcast;
- :func:`cast` (the simulator server's) first culls segments facing away from the origin,
  then tests each remaining segment only against the beams inside its angular span, found by
  binary search on the sorted beam angles. With 361 beams and ~130 segments it builds a few
  thousand (beam, segment) pairs instead of ~47 000;
- :func:`cast_compiled` is :func:`cast`'s steps as one numba loop (``_castkernel``, loaded on
  its first call, so that a process that never asks for it loads no numba).

Typical call::

    from hsoc.server.sim.raycast import cast, prepare_beams, prepare_segments
    beams = prepare_beams(np.radians(np.arange(-90, 90.5, 0.5)))   # sorted, robot frame
    segs = prepare_segments(world.segments)                        # once per world
    ranges, hit = cast((x, y, th), beams, segs, max_range=50.0)

Both return, per beam, the distance from the origin to the nearest segment (``max_range`` when
nothing is nearer) and the index of that segment (-1 for none). :func:`cast` assumes the origin is
outside every closed obstacle polygon (counter-clockwise) and inside the walls (clockwise), which
the simulator guarantees: then the first surface a beam meets always faces the origin, and
back-facing segments can be dropped without changing any reading.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .geometry import Pose

#: Hits closer than this (m) are the origin touching a segment, not a reading.
ORIGIN_EPS = 1e-9
#: A beam meets a segment when the hit's parameter along the segment is in [-U_EPS, 1 + U_EPS]:
#: a beam through a shared vertex must hit at least one of the two edges despite rounding.
U_EPS = 1e-9
#: Segments whose doubled signed area with the origin is above this are not facing it (m^2):
#: collinear segments are seen edge-on and cannot be hit by a beam of non-zero width.
FACING_EPS = 1e-12
#: Angular spans are widened by this (rad) before the beam search, so a beam through an endpoint
#: is always tested; the exact U_EPS test then decides. Far larger than atan2's rounding.
SPAN_EPS = 1e-6


@dataclass(frozen=True, eq=False)
class Beams:
    """A sorted beam fan in the robot frame, with what every cast needs precomputed.

    ``angles`` ``(B,)`` ascending in [-pi, pi]; ``cs`` ``(2, B)`` their cosines and sines.
    ``ext`` ``(2B,)`` is ``angles`` followed by ``angles + 2 pi``: a segment's angular span starts
    in [-pi, pi] and is shorter than 2 pi, so it is always one contiguous run of ``ext`` -- no
    wrap-around case -- and ``ext`` index ``i`` is beam ``i mod B``. ``cos_ext``/``sin_ext``
    ``(2B,)`` follow ``ext``.
    """

    angles: np.ndarray
    cs: np.ndarray
    ext: np.ndarray
    cos_ext: np.ndarray
    sin_ext: np.ndarray

    @property
    def count(self) -> int:
        return int(self.angles.size)


@dataclass(frozen=True, eq=False)
class Segments:
    """Segments ``(M, 4)`` rearranged once per world into the rows a cast rotates in one product.

    ``rows`` ``(6, M)``: ax, bx, ay, by, ex, ey (start, end, edge vector), so that after a rotation
    the endpoint x's and y's are contiguous row pairs that one ``arctan2`` call takes at once.
    """

    rows: np.ndarray

    @property
    def count(self) -> int:
        return int(self.rows.shape[1])


def prepare_beams(angles: np.ndarray) -> Beams:
    """Check and precompute a beam fan; ``angles`` ``(B,)`` must be ascending within [-pi, pi]."""
    a = np.array(angles, dtype=np.float64)
    if a.ndim != 1 or a.size == 0:
        raise ValueError(f"beam angles must be a non-empty 1-D array, got shape {a.shape}")
    if np.any(np.diff(a) < 0) or a[0] < -math.pi or a[-1] > math.pi:
        raise ValueError("beam angles must be ascending within [-pi, pi]")
    cs = np.vstack([np.cos(a), np.sin(a)])
    ext = np.concatenate([a, a + 2.0 * math.pi])
    cos_ext = np.concatenate([cs[0], cs[0]])
    sin_ext = np.concatenate([cs[1], cs[1]])
    for arr in (a, cs, ext, cos_ext, sin_ext):
        arr.setflags(write=False)
    return Beams(a, cs, ext, cos_ext, sin_ext)


def prepare_segments(seg: np.ndarray) -> Segments:
    """Precompute the cast layout of segments ``(M, 4)`` given as rows ``[ax, ay, bx, by]``."""
    s = np.asarray(seg, dtype=np.float64).reshape(-1, 4)
    rows = np.ascontiguousarray(
        np.vstack([s[:, 0], s[:, 2], s[:, 1], s[:, 3], s[:, 2] - s[:, 0], s[:, 3] - s[:, 1]])
    )
    rows.setflags(write=False)
    return Segments(rows)


#: What a ranger calls to cast: :func:`cast` or, for comparison, :func:`cast_brute`.
Caster = Callable[[Pose, Beams, Segments, float, bool], tuple[np.ndarray, np.ndarray | None]]


# Rotation into the robot frame, x' = c x + s y, y' = -s x + c y, as cos/sin parts over the rows.
_ROT_C = np.diag([1.0, 1.0, 1.0, 1.0, 1.0, 1.0])
_ROT_S = np.zeros((6, 6))
_ROT_S[0, 2] = _ROT_S[1, 3] = _ROT_S[4, 5] = 1.0
_ROT_S[2, 0] = _ROT_S[3, 1] = _ROT_S[5, 4] = -1.0


def _to_robot_frame(pose: Pose, segs: Segments) -> np.ndarray:
    """Rows ``(6, M)``: ax, bx, ay, by, ex, ey in the robot frame (origin at the robot)."""
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    q = (c * _ROT_C + s * _ROT_S) @ segs.rows
    ox = c * x + s * y
    oy = c * y - s * x
    q[:4] -= np.array([[ox], [ox], [oy], [oy]])
    return q


def cast_brute(
    pose: Pose, beams: Beams, segs: Segments, max_range: float, want_hits: bool = True
) -> tuple[np.ndarray, np.ndarray | None]:
    """Reference caster: every beam against every segment. Returns ranges ``(B,)``, hits ``(B,)``.

    Same signature as :func:`cast` (``want_hits`` is accepted; the hits are always returned), so
    the two are interchangeable in a ranger.

    1. put the segments in the robot frame; 2. solve all beam/segment intersections in one
    ``(B, M)`` broadcast; 3. keep, per beam, the nearest valid one.
    """
    n_beams = beams.angles.size
    if segs.count == 0:
        return np.full(n_beams, max_range), np.full(n_beams, -1, dtype=np.int64)
    ax, _, ay, _, ex, ey = (r[None, :] for r in _to_robot_frame(pose, segs))
    cb = beams.cs[0][:, None]
    sb = beams.cs[1][:, None]
    den = cb * ey - sb * ex  # cross(d, E), (B, M)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t = (ax * ey - ay * ex) / den  # cross(A, E) / cross(d, E)
        u = (ax * sb - ay * cb) / den  # cross(A, d) / cross(d, E)
    valid = (t > ORIGIN_EPS) & (t < max_range) & (np.abs(u - 0.5) <= 0.5 + U_EPS)
    t = np.where(valid, t, np.inf)
    hit = np.argmin(t, axis=1)
    best = t[np.arange(n_beams), hit]
    found = best < max_range
    return np.where(found, best, max_range), np.where(found, hit, -1)


def cast(
    pose: Pose, beams: Beams, segs: Segments, max_range: float, want_hits: bool = True
) -> tuple[np.ndarray, np.ndarray | None]:
    """Fast caster (see the module docstring). Returns ranges ``(B,)`` and hit segments ``(B,)``.

    1. put the segments in the robot frame and keep those facing the origin;
    2. find each one's angular span and, by binary search, the beams inside it;
    3. build the (beam, segment) pairs and solve them in one vectorised pass;
    4. keep the nearest hit per beam (and, if ``want_hits``, which segment gave it; else None).
    """
    q = _to_robot_frame(pose, segs)
    num, lo, hi = _spans(q)
    seg_idx, ext_idx = _pairs(beams.ext, num, lo, hi)
    return _nearest(q, num, beams, seg_idx, ext_idx, max_range, want_hits)


def cast_compiled(
    pose: Pose, beams: Beams, segs: Segments, max_range: float, want_hits: bool = True
) -> tuple[np.ndarray, np.ndarray | None]:
    """:func:`cast` as one compiled loop (``server.sim._castkernel``, numba, loaded on the first
    call): the same readings, several times faster on a world of hundreds of segments. Same
    signature; the hits are always returned."""
    from ._castkernel import cast_kernel

    n = beams.count
    ranges = np.full(n, float(max_range))
    hits = np.full(n, -1, dtype=np.int64)
    x, y, th = pose
    cast_kernel(
        float(x),
        float(y),
        float(th),
        beams.ext,
        beams.cos_ext,
        beams.sin_ext,
        segs.rows,
        float(max_range),
        ORIGIN_EPS,
        U_EPS,
        FACING_EPS,
        SPAN_EPS,
        ranges,
        hits,
    )
    return ranges, hits


def _spans(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per segment ``(M,)``: cross(A, E) (negative when facing the origin) and its span [lo, hi].

    A facing segment runs clockwise from A to B as seen from the origin, so its span starts at
    B's bearing (in [-pi, pi]) and extends counter-clockwise by less than pi.
    """
    num = q[0] * q[5] - q[2] * q[4]
    ang = np.arctan2(q[2:4], q[0:2])  # (2, M): bearings of A and B
    lo = ang[1] - SPAN_EPS
    hi = lo + np.mod(ang[0] - ang[1], 2.0 * math.pi) + 2.0 * SPAN_EPS
    return num, lo, hi


def _pairs(
    ext: np.ndarray, num: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Segment and ``ext`` beam indices ``(P,)`` of every beam inside a facing segment's span.

    Pairs are laid out segment by segment; ``np.repeat`` would build the segment column too, but
    one binary search of the pair numbers in the running ends is faster for ~100 segments.
    """
    i0 = np.searchsorted(ext, lo)
    count = np.searchsorted(ext, hi)
    count -= i0
    count *= num < -FACING_EPS  # back faces get no pairs
    end = np.cumsum(count)
    pos = np.arange(int(end[-1]) if end.size else 0)
    seg_idx = np.searchsorted(end, pos, side="right")
    ext_idx = pos + (i0 + count - end)[seg_idx]  # first beam of the span + rank within it
    return seg_idx, ext_idx


def _nearest(
    q: np.ndarray,
    num: np.ndarray,
    beams: Beams,
    seg_idx: np.ndarray,
    ext_idx: np.ndarray,
    max_range: float,
    want_hits: bool,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Solve each (beam, segment) pair and keep the nearest hit per beam; ``(B,)``, ``(B,)``."""
    n = beams.count
    ranges = np.full(2 * n, max_range)  # per ext index; folded onto the B beams at the end
    ax, ay, ex, ey = q[0][seg_idx], q[2][seg_idx], q[4][seg_idx], q[5][seg_idx]
    cb, sb = beams.cos_ext[ext_idx], beams.sin_ext[ext_idx]
    den = cb * ey - sb * ex
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t = num[seg_idx] / den
        u = (ax * sb - ay * cb) / den
    ok = (t > ORIGIN_EPS) & (np.abs(u - 0.5) <= 0.5 + U_EPS)
    t[~ok] = np.inf  # and t >= max_range cannot lower the max_range already there
    np.minimum.at(ranges, ext_idx, t)
    low, high = ranges[:n], ranges[n:]
    if not want_hits:
        return np.minimum(low, high), None
    hit_ext = np.full(2 * n, -1, dtype=np.int64)
    is_min = (t == ranges[ext_idx]) & (t < max_range)
    hit_ext[ext_idx[is_min]] = seg_idx[is_min]
    first = low <= high
    return np.where(first, low, high), np.where(first, hit_ext[:n], hit_ext[n:])
