"""The compiled kernels, bit for bit against the numpy expressions they replace.

Each reference below is the numpy code the kernel took over (as it stood before 2026-12-18),
run on random inputs with the awkward values a scan brings: NaN, inf, negative readings,
readings at exactly the limits, float32 and float64. Equality is of the bytes, not approximate.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hsoc.controller import kernels
from hsoc.controller.cm import SectorPool
from hsoc.controller.networks import FuzzyNetwork
from hsoc.controller.oa import ObstacleAvoidance
from hsoc.controller.oa_geometry import ARC_LIMIT, FAR, BeamGeometry, arc_table

RNG_SEEDS = range(40)
LASER = np.radians(np.linspace(-90.0, 90.0, 361)).astype(np.float32)
SONAR = np.radians([90.0, 50.0, 30.0, 10.0, -10.0, -30.0, -50.0, -90.0]).astype(np.float32)
# a ring of 16 sonars: half of them behind, so OA reads a subset (``front``)
RING = np.radians(np.arange(16) * 22.5 - 180.0 + 11.25).astype(np.float32)


def same(a: object, b: object) -> bool:
    """Equal as bytes: the same floats, signs of zero and NaNs included."""
    return np.asarray(a, dtype=np.float64).tobytes() == np.asarray(b, dtype=np.float64).tobytes()


def scan(rng: np.random.Generator, n: int, dtype: type = np.float32) -> np.ndarray:
    """Readings with the values a ranger gives and a few it should not."""
    r = rng.uniform(-0.1, 9.0, n)
    pick = rng.uniform(size=n)
    r[pick < 0.05] = np.inf
    r[(pick >= 0.05) & (pick < 0.08)] = np.nan
    r[(pick >= 0.08) & (pick < 0.11)] = 8.0  # exactly max_range
    r[(pick >= 0.11) & (pick < 0.13)] = 0.0
    return r.astype(dtype)


@pytest.mark.parametrize("angles", [LASER, SONAR, RING], ids=["laser", "sonar", "ring"])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_front_readings(angles: np.ndarray, dtype: type) -> None:
    g = BeamGeometry(angles)
    for seed in RNG_SEEDS:
        rng = np.random.default_rng(seed)
        r = scan(rng, angles.size, dtype)
        for max_range in (8.0, 8.1, 50.0):
            d = r if g.all_front else r[g.front]
            want = np.where(d < max_range, d, FAR).astype(np.float64, copy=False)
            top = np.float32(max_range) if r.dtype == np.float32 else max_range
            got = kernels.front_readings(r, g.front, g.all_front, top, FAR)
            assert got.dtype == np.float64
            assert same(got, want)


@pytest.mark.parametrize("angles", [LASER, SONAR, RING], ids=["laser", "sonar", "ring"])
def test_corridor_and_rooms(angles: np.ndarray) -> None:
    oa = ObstacleAvoidance()
    g = BeamGeometry(angles)
    sides = np.stack((g.left, g.right)).astype(np.float64)
    sin_sides = np.stack((g.sin_left, g.sin_right))
    hw, bw, band, reach = oa._half_width, oa._body_width, oa._band, oa.reach
    for seed in RNG_SEEDS:
        rng = np.random.default_rng(seed)
        r = np.abs(scan(rng, angles.size, np.float64)) * rng.uniform(0.0, 0.4)
        d = np.where(r < 5.0, r, FAR)[g.front]
        lateral, forward = d * g.lat, d * g.fwd
        blocking = lateral < bw
        free = float(np.minimum.reduce(forward, where=blocking, initial=math.inf))
        beside = (lateral < hw) & (forward < reach) & ~blocking
        near = (hw - lateral) / band * (1.0 - forward / reach)
        want_left, want_right = np.maximum.reduce(near * sides, axis=1, where=beside, initial=0.0)
        got = kernels.corridor(d, g.lat, g.fwd, g.left, g.right, bw, hw, band, reach)
        assert same(got, (np.minimum.reduce(d), free, want_left, want_right))
        rho = oa.turn_radius
        rooms = (d * d + rho * rho) - (2.0 * rho * d) * sin_sides
        assert same(kernels.rooms(d, g.sin_left, g.sin_right, rho), rooms.min(axis=1))


def test_corridor_with_nothing_near() -> None:
    g = BeamGeometry(LASER)
    d = np.full(LASER.size, FAR)
    got = kernels.corridor(d, g.lat, g.fwd, g.left, g.right, 0.3, 0.5, 0.2, 2.0)
    assert got == (FAR, FAR, 0.0, 0.0)


@pytest.mark.parametrize("angles", [LASER, SONAR], ids=["laser", "sonar"])
def test_arc_clearance_is_the_searchsorted_lookup(angles: np.ndarray) -> None:
    oa = ObstacleAvoidance()
    g = BeamGeometry(angles)
    table = arc_table(g, oa.turn_radius, oa._arc_touch)
    hits = 0
    for seed in RNG_SEEDS:
        rng = np.random.default_rng(seed)
        d = rng.uniform(0.0, 1.2 * table.cap, angles.size)
        d[rng.uniform(size=d.size) < 0.5] = FAR
        if seed == 0:
            d[:] = FAR  # nothing near: the whole half turn on both sides
        near = d < table.cap
        if near.any():
            keys = table._query[near] + d[near][:, None]
            at = np.searchsorted(table._keys, keys.ravel(), "right")
            want = tuple(table._values[at].reshape(-1, 2).min(axis=0))
            hits += want != (ARC_LIMIT, ARC_LIMIT)
        else:
            want = (ARC_LIMIT, ARC_LIMIT)
        assert same(table.clearance(d), want)
    assert hits > 10  # the lookups found touching readings, not only the empty answer


def test_bisect_right_on_ties_and_ends() -> None:
    keys = np.array([0.0, 1.0, 1.0, 1.0, 2.5, 7.0])
    for x in (-1.0, 0.0, 0.5, 1.0, 2.5, 6.9, 7.0, 8.0):
        assert kernels._bisect_right(keys, x) == np.searchsorted(keys, x, "right")


@pytest.mark.parametrize("angles", [LASER, SONAR, RING], ids=["laser", "sonar", "ring"])
def test_sector_min_and_proximity(angles: np.ndarray) -> None:
    pool = SectorPool(50)
    for seed in RNG_SEEDS:
        rng = np.random.default_rng(seed)
        for dtype in (np.float32, np.float64):
            r = scan(rng, angles.size, dtype)
            got = pool(r, angles)
            padded = np.concatenate((r.astype(np.float64), [np.inf]))
            assert same(got, np.minimum.reduce(padded[pool._index], axis=1))
            for max_range, reach in ((8.0, 2.0), (5.0, 9.0)):
                seen = np.isfinite(got) & (got < max_range)
                want = np.where(seen, 1.0 - np.minimum(np.maximum(got, 0.0), reach) / reach, 0.0)
                assert same(kernels.proximity(got, max_range, reach), want)
    assert np.isnan(kernels.sector_min(np.array([1.0, np.nan, 0.5]), np.array([[0, 1, 2]])))[0]


@pytest.mark.parametrize("m", [1, 7, 200])
def test_or_min_and_max_product(m: int) -> None:
    net = FuzzyNetwork("OD", similarity="or_min")
    for seed in RNG_SEEDS:
        rng = np.random.default_rng(seed)
        n = 50
        proto = rng.uniform(0.0, 1.0, (m, n))
        proto[rng.uniform(size=proto.shape) < 0.3] = 0.0
        net.load(proto, rng.uniform(0.0, 1.0, m), np.zeros(m, dtype=np.int64))
        for density in (0.0, 0.1, 0.9):
            u = rng.uniform(0.0, 1.0, n)
            u[rng.uniform(size=n) >= density] = 0.0
            z = net.match(u)
            want = np.minimum(proto, u).max(axis=1) if u.any() else np.zeros(m)
            assert same(z, want)
            v = net.weights[:m]
            assert same(kernels.max_product(v, z), np.maximum.reduce(v * z))


def test_peak_reads_the_first_maximum_around_the_circle() -> None:
    for a in (
        np.array([0.0, 0.2, 0.8, 0.0]),
        np.array([0.9, 0.1, 0.0, 0.0, 0.3]),  # neighbours wrap: a[-1] below the first
        np.array([0.0, 0.0, 0.5, 0.5]),  # a tie: the first
        np.array([0.25, 0.0, 0.0, 0.75]),
    ):
        j = int(np.argmax(a))
        n = a.size
        assert kernels.peak(a) == (j, a[(j - 1) % n], a[j], a[(j + 1) % n])
