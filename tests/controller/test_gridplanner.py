"""The global planner beside DWA (``controller.gridplanner``): the costmap from scans, its
inflation, A* round a wall, and the waypoint handed to the local planner."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hsoc.controller.base import Observation
from hsoc.controller.grid_kernels import obstacle_distance
from hsoc.controller.gridplanner import GP_INFLATION_WEIGHT, GridPlanner


def planner(**kw: float) -> GridPlanner:
    gp = GridPlanner(radius=0.27, **kw)  # type: ignore[arg-type]
    gp.grid.follow(0.0, 0.0)  # the robot at the origin: the grid spans -8 .. 8 m
    return gp


def occupy(gp: GridPlanner, xs: np.ndarray, ys: np.ndarray) -> None:
    i, j = gp._cells(np.stack((xs, ys), axis=1))
    gp.grid.c[i, j] = 15


def test_obstacle_distance_is_centre_to_centre_within_reach() -> None:
    occ = np.zeros((9, 9), dtype=np.uint8)
    occ[4, 4] = 1
    d = obstacle_distance(occ, 3)
    assert d[4, 4] == 0.0 and d[4, 7] == 3.0 and d[5, 5] == pytest.approx(math.sqrt(2))
    assert math.isinf(d[4, 8]) and math.isinf(d[0, 0])  # beyond reach


def test_the_costmap_is_lethal_within_the_radius_and_inflated_beyond_it() -> None:
    gp = planner()
    occupy(gp, np.array([1.025]), np.array([0.025]))
    cost = gp.costmap()
    i, j = gp._cell(1.025, 0.025)
    assert math.isinf(cost[i, j]) and math.isinf(cost[i, j - 5])  # 0.25 m: within 0.27
    # 0.3 m away: 1 + 5.04 exp(-10 (0.3 - 0.27)); beyond the 0.55 m inflation radius: 1
    assert cost[i, j - 6] == pytest.approx(1 + GP_INFLATION_WEIGHT * math.exp(-10 * 0.03))
    assert cost[i, j - 12] == 1.0


def test_a_wall_between_robot_and_goal_is_planned_round() -> None:
    gp = planner()
    occupy(gp, np.full(41, 1.525), np.linspace(-1.0, 1.0, 41))  # a 2 m wall 1.5 m ahead
    assert gp.plan((0.0, 0.0), (3.0, 0.0))
    path = gp.path
    assert tuple(path[0]) == (0.0, 0.0) and tuple(path[-1]) == (3.0, 0.0)
    cost = gp.costmap()
    i, j = gp._cells(path[1:-1])
    assert np.isfinite(cost[i, j]).all()  # through no lethal cell
    assert np.abs(path[:, 1]).max() > 1.0 + 0.27  # round the wall's end
    length = float(np.hypot(*np.diff(path, axis=0).T).sum())
    assert length > 3.2


def test_the_waypoint_is_the_lookahead_along_the_path_or_the_farthest_seen_before_it() -> None:
    gp = planner(lookahead=1.0)
    assert gp.waypoint((0.0, 0.0, 0.0), (3.0, 0.0)) == pytest.approx((1.0, 0.0), abs=0.06)
    near = gp.waypoint((2.5, 0.0, 0.0), (3.0, 0.0))
    assert near == (3.0, 0.0)  # the goal itself within the lookahead
    # a wall beside the robot, round whose end the path turns back: the point 2 m along the
    # path is past the corner, so the waypoint is the farthest one before it in sight
    gp = planner(lookahead=2.0)
    occupy(gp, np.linspace(-1.0, 1.0, 41), np.full(41, 0.525))
    wp = gp.waypoint((0.0, 0.0, 0.0), (0.5, 1.5))
    run = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(gp.path, axis=0).T))))
    plain = gp.path[int(np.searchsorted(run, 2.0))]
    assert not gp._line_free((0.0, 0.0), (float(plain[0]), float(plain[1])))
    assert wp is not None and gp._line_free((0.0, 0.0), wp)
    assert any(np.allclose(wp, p) for p in gp.path) and math.hypot(*wp) < math.hypot(*plain)


def test_a_goal_off_the_grid_is_planned_to_its_edge_and_no_pose_marks_nothing() -> None:
    gp = planner()
    assert gp.plan((0.0, 0.0), (30.0, 0.0))
    assert gp.path[-1, 0] == 30.0 and gp.path[-2, 0] == pytest.approx(8.0, abs=0.1)
    gp.update(Observation(ranges=np.ones(3), angles=np.zeros(3), max_range=5.0))
    assert gp.grid.c.max() == 0


def test_a_scan_marks_what_it_sees_within_the_mark_range_only() -> None:
    gp = GridPlanner()
    angles = np.radians([-10.0, 0.0, 10.0])
    obs = Observation(
        ranges=np.array([1.0, 2.7, 1.0]), angles=angles, max_range=5.0, pose=(0.0, 0.0, 0.0)
    )
    gp.update(obs)
    c = gp.grid.c
    assert c[gp._cell(math.cos(0.1745), math.sin(0.1745))] == 3
    assert c[gp._cell(2.7, 0.0)] == 0  # beyond ROS's 2.5 m obstacle range: not marked
    assert c.sum() == 6
