"""Sensor fields: bounds, shapes, exact decoding, no-target zeros."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hsoc.controller.fields import (
    DEFAULT_D_MAX,
    N_SENSORS,
    decode_bearing,
    decode_distance,
    direction_centres,
    distance_centres,
    obstacle_field,
    target_direction_field,
    target_distance_field,
    wrap_angle,
)

angles_any = st.floats(-50.0, 50.0, allow_nan=False)
distances = st.floats(0.0, 3 * DEFAULT_D_MAX, allow_nan=False)


def ang_diff(a: float, b: float) -> float:
    return abs(wrap_angle(a - b))


# -- obstacle field ---------------------------------------------------------------------------


@pytest.mark.parametrize("n", [7, 50, 361])
def test_obstacle_field_shape_and_bounds(n: int) -> None:
    rng = np.random.default_rng(n)
    ranges = rng.uniform(-0.1, 6.0, n).astype(np.float32)
    o = obstacle_field(ranges, max_range=5.0, reach=1.5)
    assert o.shape == (n,)
    assert np.all((o >= 0.0) & (o <= 1.0))


def test_obstacle_field_values() -> None:
    ranges = np.array([0.0, 0.75, 1.5, 3.0, 5.0, np.nan, np.inf, -0.2])
    o = obstacle_field(ranges, max_range=5.0, reach=1.5)
    np.testing.assert_allclose(o, [1.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])


def test_obstacle_field_nothing_seen_is_zero_even_beyond_max_range() -> None:
    # reach larger than the ranger: a max_range reading is "nothing", not an obstacle at 2 m
    o = obstacle_field(np.array([2.0, 1.0]), max_range=2.0, reach=4.0)
    np.testing.assert_allclose(o, [0.0, 0.75])


def test_obstacle_field_monotone_in_distance() -> None:
    d = np.linspace(0.0, 2.0, 41)
    o = obstacle_field(d, max_range=5.0, reach=1.5)
    assert np.all(np.diff(o) <= 0.0)


def test_obstacle_field_rejects_bad_reach() -> None:
    with pytest.raises(ValueError):
        obstacle_field(np.ones(3), 5.0, reach=0.0)


# -- target direction -------------------------------------------------------------------------


def test_direction_centres() -> None:
    c = direction_centres()
    assert c.shape == (N_SENSORS,)
    assert c[0] == 0.0
    assert np.all((c > -math.pi) & (c <= math.pi))


@given(angles_any)
def test_direction_field_sparse_and_normalised(bearing: float) -> None:
    a = target_direction_field(bearing)
    assert a.shape == (N_SENSORS,)
    assert np.all((a >= 0.0) & (a <= 1.0))
    assert math.isclose(a.sum(), 1.0, abs_tol=1e-12)
    active = np.flatnonzero(a > 0.0)
    assert 1 <= active.size <= 2
    if active.size == 2:  # neighbours on the circle
        assert (active[1] - active[0]) in (1, N_SENSORS - 1)


@given(angles_any, st.integers(3, 400))
def test_direction_decodes_exactly(bearing: float, n: int) -> None:
    decoded = decode_bearing(target_direction_field(bearing, n))
    assert decoded is not None
    assert -math.pi < decoded <= math.pi
    assert ang_diff(decoded, bearing) < 1e-9


def test_direction_peaks_at_the_nearest_sensor() -> None:
    c = direction_centres()
    for j in (0, 7, 25, 49):
        a = target_direction_field(float(c[j]))
        assert int(np.argmax(a)) == j
        assert math.isclose(a[j], 1.0, abs_tol=1e-9)


def test_direction_no_target_is_zero() -> None:
    a = target_direction_field(None)
    assert a.shape == (N_SENSORS,)
    assert not a.any()
    assert decode_bearing(a) is None


# -- target distance --------------------------------------------------------------------------


@given(distances)
def test_distance_field_sparse_and_normalised(d: float) -> None:
    b = target_distance_field(d)
    assert b.shape == (N_SENSORS,)
    assert np.all((b >= 0.0) & (b <= 1.0))
    assert math.isclose(b.sum(), 1.0, abs_tol=1e-12)
    active = np.flatnonzero(b > 0.0)
    assert 1 <= active.size <= 2
    assert active[-1] - active[0] <= 1


@given(distances, st.integers(2, 200), st.floats(0.5, 50.0))
def test_distance_decodes_exactly(d: float, n: int, d_max: float) -> None:
    decoded = decode_distance(target_distance_field(d, n, d_max), d_max)
    assert decoded is not None
    assert math.isclose(decoded, min(d, d_max), rel_tol=1e-9, abs_tol=1e-9)


def test_distance_field_ends_and_tuning() -> None:
    assert target_distance_field(0.0)[0] == 1.0
    assert target_distance_field(DEFAULT_D_MAX)[-1] == 1.0
    assert target_distance_field(5 * DEFAULT_D_MAX)[-1] == 1.0  # saturates: "far"
    c = distance_centres()
    assert np.all(np.diff(c) > 0.0) and c[0] == 0.0 and c[-1] == 1.0
    # the sensor tuned nearest the real distance answers most
    assert int(np.argmax(target_distance_field(0.3 * DEFAULT_D_MAX))) == round(
        0.3 * (N_SENSORS - 1)
    )


def test_distance_no_target_is_zero() -> None:
    b = target_distance_field(None)
    assert not b.any()
    assert decode_distance(b) is None


def test_distance_field_rejects_tiny_n() -> None:
    with pytest.raises(ValueError):
        target_distance_field(1.0, n=1)
