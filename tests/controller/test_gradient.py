"""Konolige's gradient planner over the occupancy grid (controller.gradient)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hsoc.controller.gradient import GradientPlanner
from hsoc.controller.occupancy import OccupancyGrid
from hsoc.server.sim import load_world
from hsoc.server.sim.grid import rasterize, shortest_path
from hsoc.server.sim.world import World


def known_map(world: World, cell: float = 0.05) -> OccupancyGrid:
    """An occupancy grid holding ``world``'s obstacles and walls as certain."""
    raw = rasterize(world, cell)
    h, w = raw.occupied.shape
    grid = OccupancyGrid(cell=cell)
    grid.cover(-cell, -cell, w * cell + cell, h * cell + cell)
    i0, j0 = -grid.origin[1], -grid.origin[0]
    block = grid.logodds[i0 : i0 + h, j0 : j0 + w]
    block[raw.occupied] = grid.l_max
    fi = np.arange(grid.shape[0])[:, None] + grid.origin[1]
    fj = np.arange(grid.shape[1])[None, :] + grid.origin[0]
    grid.logodds[(fi < 0) | (fi >= h) | (fj < 0) | (fj >= w)] = grid.l_max  # the walls
    return grid


def length(path: np.ndarray) -> float:
    return float(np.hypot(*np.diff(path, axis=0).T).sum())


def legs(world: World, planner: GradientPlanner) -> list[float]:
    """From the start to every target in turn on the world's own map: each leg's path length
    over the disc's shortest passable path; every path ends where asked and keeps out of the
    lethal distance."""
    grid = known_map(world)
    start = tuple(world.robot_start[:2])
    ratios = []
    for goal in world.targets:
        if math.dist(start, goal) < 1.0:
            continue
        path = planner.plan(grid, start, tuple(goal))
        ref = shortest_path(world, start, tuple(goal))
        assert path is not None and ref is not None, goal
        assert tuple(path[0]) == start and tuple(path[-1]) == tuple(goal)
        assert not any(planner.lethal[grid.cell_of(*p)] for p in path)
        ratios.append(length(path) / ref.length)
        start = tuple(goal)
    return ratios


WORLDS = ["trap", "table3", "table4", "cluttered", "highrisk"]


@pytest.mark.parametrize("name", WORLDS)
def test_the_navigation_function_gives_the_shortest_path_on_a_known_map(name: str) -> None:
    """With no intrinsic cost and no margin the planner's path is the disc's shortest passable
    path, within 5 % on every leg (measured: within 0.5 %)."""
    ratios = legs(load_world(name), GradientPlanner(weight=0.0, margin=0.0))
    assert ratios and max(ratios) <= 1.05, ratios


@pytest.mark.parametrize("name", WORLDS)
def test_the_intrinsic_cost_buys_clearance_with_length(name: str) -> None:
    """With its margin and intrinsic cost (the defaults) the path keeps 0.3 m more off the
    walls where there is room, and pays for it in length: on average 1-12 % longer than the
    disc's shortest path (the open trap 4 %, the paper's furnished rooms 9-12 %), a leg that
    squeezes between obstacles up to a third (table4: 32 %)."""
    ratios = legs(load_world(name), GradientPlanner())
    print(name, [round(r, 3) for r in ratios])
    assert ratios and sum(ratios) / len(ratios) <= 1.15 and max(ratios) <= 1.4, ratios


def test_no_path_through_a_wall_and_none_when_walled_in() -> None:
    grid = OccupancyGrid(size=6.0)
    grid.cover(0.0, 0.0, 6.0, 6.0)
    planner = GradientPlanner()
    wall_x = grid.cell_of(3.0, 0.0)[1]
    grid.logodds[:, wall_x] = grid.l_max  # a wall across the whole grid ...
    assert planner.plan(grid, (1.0, 3.0), (5.0, 3.0)) is None
    gap = grid.cell_of(3.0, 3.0)[0]
    grid.logodds[gap - 10 : gap + 10, wall_x] = 0.0  # ... with a 1 m door in it
    path = planner.plan(grid, (1.0, 3.0), (5.0, 3.0))
    assert path is not None
    crossing = [p for p in path if abs(p[0] - 3.0) < 0.3]
    assert all(abs(p[1] - 3.0) < 0.5 for p in crossing)  # through the door


def test_the_waypoint_lies_lookahead_along_the_path_or_is_its_end() -> None:
    planner = GradientPlanner(lookahead=1.5)
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]])
    assert planner.waypoint(path, (0.0, 0.1)) == pytest.approx((1.0, 0.5))
    assert planner.waypoint(path, (1.1, 1.0)) == pytest.approx((1.0, 2.0))  # end nearer
    with pytest.raises(ValueError, match="lookahead"):
        GradientPlanner(lookahead=0.0)
