"""``is_simple``: the sweep-and-prune check says what the pairwise check says, in near-linear
time on a polygon of many vertices (issue 30: a 20,000-vertex polygon froze a server 11 min)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from hsoc.server.sim.geometry import _segments_cross, is_simple, segments_of


def pairwise(poly: np.ndarray) -> bool:
    """The definition: no repeated vertex, no two non-adjacent edges touching."""
    n = len(poly)
    if len({(float(x), float(y)) for x, y in poly}) != n:
        return False
    e = segments_of(poly)
    for i in range(n):
        for j in range(i + 1, n):
            if j == i + 1 or (i == 0 and j == n - 1):
                continue
            if _segments_cross(e[i], e[j]):
                return False
    return True


grid_points = st.lists(st.tuples(st.integers(0, 4), st.integers(0, 4)), min_size=3, max_size=9)
real_points = st.lists(
    st.tuples(st.floats(0, 1, allow_nan=False), st.floats(0, 1, allow_nan=False)),
    min_size=3,
    max_size=9,
)


@settings(max_examples=600, deadline=None)
@given(st.one_of(grid_points, real_points))
def test_the_sweep_agrees_with_the_pairwise_check(points: list[tuple[float, float]]) -> None:
    """Integer points give the collinear, touching and repeated cases; reals the general one."""
    poly = np.array(points, dtype=np.float64)
    assert is_simple(poly) == pairwise(poly)


def test_a_polygon_of_20000_vertices_is_checked_without_quadratic_work() -> None:
    n = 20_000
    a = np.linspace(0, 2 * math.pi, n, endpoint=False)
    r = 1 + 0.3 * np.sin(50 * a)
    star = np.c_[r * np.cos(a), r * np.sin(a)]
    assert is_simple(star)
    bent = star.copy()
    bent[n // 2] = star[0] * 1.5  # a spike out through the far side: its edges cross
    assert not is_simple(bent)
