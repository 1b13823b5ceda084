"""A scan as obstacle points (``controller.scanpoints``): beam extents, spreading, the view, the
point memory."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hsoc.controller.scanpoints import (
    MAX_BEAM_HALF,
    PointMemory,
    beam_extents,
    in_view,
    scan_points,
    to_odometry,
    to_robot,
)

DEG = math.pi / 180
SONAR = np.radians([-90.0, -30.0, -15.0, 0.0, 15.0, 30.0, 90.0])


def test_a_beam_reaches_half_way_to_its_neighbours_and_at_most_a_sonar_cone() -> None:
    below, above = beam_extents(SONAR)
    # -90's neighbour is 60 deg away: capped at 12.5 deg; the front fan is 15 deg apart: 7.5
    assert below[0] == above[0] == pytest.approx(MAX_BEAM_HALF)
    assert above[1] == pytest.approx(7.5 * DEG) and below[1] == pytest.approx(12.5 * DEG)
    assert below[3] == above[3] == pytest.approx(7.5 * DEG)


def test_a_reading_is_spread_over_its_beams_arc_and_a_miss_gives_nothing() -> None:
    ranges = np.full(7, 5.0)
    ranges[3] = 1.0  # the front sonar: 15 deg of arc at 1 m is 0.26 m, 6 parts of 0.044 m
    pts = scan_points(ranges, SONAR, 5.0)
    assert pts.shape == (6, 2)
    np.testing.assert_allclose(np.hypot(pts[:, 0], pts[:, 1]), 1.0)
    bearings = np.sort(np.arctan2(pts[:, 1], pts[:, 0]))
    assert bearings[0] == pytest.approx(-7.5 * DEG + 1.25 * DEG)
    assert bearings[-1] == pytest.approx(7.5 * DEG - 1.25 * DEG)
    laser = np.linspace(-math.pi / 2, math.pi / 2, 361)
    one = np.full(361, 50.0)
    one[100] = 2.0
    assert scan_points(one, laser, 50.0) == pytest.approx(
        np.array([[2.0 * math.cos(laser[100]), 2.0 * math.sin(laser[100])]])
    )


def test_frames_round_trip_and_the_view_is_the_beams_extents() -> None:
    pose = (1.0, -2.0, 0.7)
    pts = np.array([[0.5, 0.2], [-1.0, 3.0]])
    np.testing.assert_allclose(to_robot(to_odometry(pts, pose), pose), pts)
    ahead = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [math.cos(-60 * DEG), -0.866]])
    # sonar: straight ahead and 90 left are looked at; behind and the 42.5-77.5 gap are not
    assert list(in_view(ahead, SONAR)) == [True, True, False, False]


def test_the_memory_forgets_after_its_cycles_and_when_the_scan_looks_again() -> None:
    mem = PointMemory(cycles=3, reach=3.0)
    side = np.array([[0.0, -1.0]])  # beside the robot, out of the front fan's view
    front = np.zeros((0, 2))
    assert mem.update((0.0, 0.0, 0.0), SONAR[1:6], side).shape == (0, 2)  # nothing before
    assert mem.update((0.0, 0.0, 0.0), SONAR[1:6], front) == pytest.approx(side)
    assert mem.update((0.0, 0.0, 0.0), SONAR[1:6], front) == pytest.approx(side)
    assert mem.update((0.0, 0.0, 0.0), SONAR[1:6], front).shape == (0, 2)  # 3 cycles on
    mem.update((0.0, 0.0, 0.0), SONAR[1:6], side)
    # the robot turns right: at -40 deg the point is at -50 deg, out of view, and still known;
    # at -80 deg it is ahead (-10 deg), where the scan reads nothing: it is forgotten
    assert mem.update((0.0, 0.0, -40 * DEG), SONAR[1:6], front).shape == (1, 2)
    assert mem.update((0.0, 0.0, -80 * DEG), SONAR[1:6], front).shape == (0, 2)
    assert len(mem) == 0
    with pytest.raises(ValueError):
        PointMemory(cycles=-1)
