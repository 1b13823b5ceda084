"""Compiled loops of the decision's hot path (numba), each exactly the numpy code it replaces.

A decision reads a 361-beam scan through some ninety numpy calls, each a few hundred elements;
their per-call overhead, not the arithmetic, was most of its time. Each function here is one
pass over its arrays doing, element by element, the same IEEE operations in the same order as
the numpy expression it replaces (named in its docstring), so every result is bit for bit what
that expression gives: comparisons, min and max, one product, sum or quotient at a time, and no
fused multiply-add (numba does not contract without ``fastmath``). Sums over many elements
(a mean, a dot product) are not here: numpy sums pairwise and BLAS in blocks, which a loop does
not reproduce, so those stay numpy. ``tests/controller/test_kernels.py`` checks every kernel
against its numpy expression on random inputs, bit for bit.

Compiled once per machine and argument types (``cache=True``: beside this file in
``__pycache__``, or numba's user cache when that is read-only), then loaded in milliseconds.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_INF = math.inf


@njit(cache=True, nogil=True)
def front_readings(
    ranges: np.ndarray,
    front: np.ndarray,
    all_front: bool,
    max_range: float | np.float32,
    far: float,
) -> np.ndarray:
    """``np.where(d < max_range, d, far).astype(np.float64)`` with ``d = ranges[front]`` (all
    of ``ranges`` when ``all_front``). ``max_range`` comes in ``ranges``' dtype, as numpy
    compares an array with a Python float (NEP 50); NaN and inf read ``far``."""
    n = ranges.size if all_front else front.size
    out = np.empty(n)
    for i in range(n):
        r = ranges[i] if all_front else ranges[front[i]]
        out[i] = r if r < max_range else far
    return out


@njit(cache=True, nogil=True)
def corridor(
    d: np.ndarray,
    lat: np.ndarray,
    fwd: np.ndarray,
    left: np.ndarray,
    right: np.ndarray,
    body_width: float,
    half_width: float,
    band: float,
    reach: float,
) -> tuple[float, float, float, float]:
    """OA's step 1 in one pass: ``(min(d), free, near_left, near_right)``.

    ``lateral, forward = d lat, d fwd``; ``free``: the smallest ``forward`` where ``lateral <
    body_width`` (inf if none); beside the corridor (``body_width <= lateral < half_width``
    and ``forward < reach``) ``near = (half_width - lateral) / band * (1 - forward / reach)``,
    the largest on the ``left`` and on the ``right`` beams (0 if none)."""
    dmin = _INF
    free = _INF
    near_left = 0.0
    near_right = 0.0
    for i in range(d.size):
        x = d[i]
        if x < dmin:
            dmin = x
        lateral = x * lat[i]
        forward = x * fwd[i]
        if lateral < body_width:
            if forward < free:
                free = forward
        elif lateral < half_width and forward < reach:
            near = (half_width - lateral) / band * (1.0 - forward / reach)
            if left[i] and near > near_left:
                near_left = near
            if right[i] and near > near_right:
                near_right = near
    return dmin, free, near_left, near_right


@njit(cache=True, nogil=True)
def rooms(
    d: np.ndarray, sin_left: np.ndarray, sin_right: np.ndarray, rho: float
) -> tuple[float, float]:
    """OA's turning-disk test: the smallest ``d d + rho rho - (2 rho d) sin`` over the beams,
    with the left and with the right sectors' sines (``ObstacleAvoidance._rooms``)."""
    rr = rho * rho
    two_rho = 2.0 * rho
    left = _INF
    right = _INF
    for i in range(d.size):
        x = d[i]
        near = x * x + rr
        t = two_rho * x
        a = near - t * sin_left[i]
        b = near - t * sin_right[i]
        if a < left:
            left = a
        if b < right:
            right = b
    return left, right


@njit(cache=True, nogil=True)
def _bisect_right(keys: np.ndarray, x: float) -> int:
    """``np.searchsorted(keys, x, "right")``: the first index whose key exceeds ``x``."""
    lo, hi = 0, keys.size
    while lo < hi:
        mid = (lo + hi) // 2
        if x < keys[mid]:
            hi = mid
        else:
            lo = mid + 1
    return lo


@njit(cache=True, nogil=True)
def arc_clearance(
    d: np.ndarray,
    cap: float,
    query: np.ndarray,
    keys: np.ndarray,
    values: np.ndarray,
    limit: float,
) -> tuple[float, float]:
    """The arc table's lookup (``ArcTable.clearance``): for each reading nearer than ``cap``,
    the value after ``query[i, side] + d[i]`` in ``keys``, the smallest per side; ``limit``
    for both when no reading is that near."""
    left = _INF
    right = _INF
    any_near = False
    for i in range(d.size):
        x = d[i]
        if x < cap:
            any_near = True
            a = values[_bisect_right(keys, query[i, 0] + x)]
            b = values[_bisect_right(keys, query[i, 1] + x)]
            if a < left:
                left = a
            if b < right:
                right = b
    if not any_near:
        return limit, limit
    return left, right


@njit(cache=True, nogil=True)
def sector_min(ranges: np.ndarray, index: np.ndarray) -> np.ndarray:
    """``np.minimum.reduce(padded[index], axis=1)`` where ``padded`` is ``ranges`` then inf:
    each sector's nearest reading (index ``ranges.size`` is the padding), NaN if one is NaN."""
    n_sectors, k = index.shape
    n = ranges.size
    out = np.empty(n_sectors)
    for j in range(n_sectors):
        m = _INF
        for h in range(k):
            i = index[j, h]
            if i < n:
                x = np.float64(ranges[i])
                if x < m or x != x:
                    m = x
        out[j] = m
    return out


@njit(cache=True, nogil=True)
def proximity(d: np.ndarray, max_range: float, reach: float) -> np.ndarray:
    """``obstacle_field``'s values: ``1 - min(max(d, 0), reach) / reach`` where ``d`` is finite
    and below ``max_range``, else 0 (``d`` float64)."""
    out = np.empty(d.size)
    for i in range(d.size):
        x = d[i]
        if math.isfinite(x) and x < max_range:
            o = min(max(x, 0.0), reach) / reach
            out[i] = 1.0 - o
        else:
            out[i] = 0.0
    return out


@njit(cache=True, nogil=True)
def or_min(proto_t: np.ndarray, u: np.ndarray, m: int) -> np.ndarray:
    """The "or_min" matching of ``m`` neurons: ``z_m = max_k min(proto_t[k, m], u_k)`` over the
    active sensors (``u_k != 0``; a dark sensor adds ``min(., 0) = 0``), all zeros if none is."""
    z = np.full(m, -_INF)
    active = False
    for k in range(u.size):
        x = u[k]
        if x == 0.0:
            continue
        active = True
        row = proto_t[k]
        for i in range(m):
            t = min(row[i], x)
            if t > z[i]:
                z[i] = t
    if not active:
        z[:] = 0.0
    return z


@njit(cache=True, nogil=True)
def max_product(v: np.ndarray, z: np.ndarray) -> float:
    """``np.maximum.reduce(v * z)`` (``v``, ``z`` of one non-zero length)."""
    best = v[0] * z[0]
    for i in range(1, v.size):
        t = v[i] * z[i]
        if t > best:
            best = t
    return best


@njit(cache=True, nogil=True)
def peak(a: np.ndarray) -> tuple[int, float, float, float]:
    """``j = argmax(a)`` (the first maximum) and ``a[j - 1], a[j], a[j + 1]`` around the circle."""
    n = a.size
    j = 0
    for i in range(1, n):
        if a[i] > a[j]:
            j = i
    return j, a[(j - 1) % n], a[j], a[(j + 1) % n]


def warm_up() -> None:
    """Compile (or load from the cache) every kernel for the argument types a decision passes:
    float32 and float64 scans. The first call otherwise pays the compilation (about 2.5 s on a
    new machine), inside whatever was being timed."""
    for dtype in (np.float32, np.float64):
        r = np.ones(3, dtype=dtype)
        front = np.arange(3)
        for all_front in (True, False):
            front_readings(r, front, all_front, dtype(2.0), 1e6)
        sector_min(r, np.zeros((2, 1), dtype=np.int64))
    d = np.ones(3)
    flags = np.ones(3, dtype=np.bool_)
    corridor(d, d, d, flags, flags, 0.3, 0.5, 0.2, 2.0)
    rooms(d, d, d, 0.3)
    arc_clearance(d, 2.0, np.zeros((3, 2)), d, np.ones(4), math.pi)
    proximity(d, 8.0, 2.0)
    or_min(np.ones((3, 4)), d, 2)
    max_product(d, d)
    peak(d)


@njit(cache=True, nogil=True)
def corridor_free(
    px: np.ndarray, py: np.ndarray, cos: np.ndarray, sin: np.ndarray, w: float, reach: float
) -> np.ndarray:
    """Gap seeking's free distance along each heading (``controller.gap``), shape (K,):
    ``np.minimum(reach, np.where(inside, np.maximum(along - np.sqrt(np.maximum(w * w - lat *
    lat, 0.0)), 0.0), inf).min(axis=1))`` with ``along = px c + py s``, ``lat = py c - px s``
    and ``inside = (|lat| < w) & (along > -w)`` for each heading's ``c, s`` (rows) and each
    point (columns)."""
    k = cos.size
    out = np.empty(k)
    ww = w * w
    for j in range(k):
        c = cos[j]
        s = sin[j]
        best = reach
        for i in range(px.size):
            along = px[i] * c + py[i] * s
            lat = py[i] * c - px[i] * s
            if abs(lat) < w and along > -w:
                e = along - math.sqrt(max(ww - lat * lat, 0.0))
                if e < 0.0:
                    e = 0.0
                if e < best:
                    best = e
        out[j] = best
    return out
