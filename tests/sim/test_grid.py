"""World analysis on a grid, against hand-worked cases: rasterisation keeps thin obstacles, the
clearance map and inflation of a small known grid, shortest paths of known length (a straight
line, a detour around a wall's end), gaps narrower than the disc, passability and difficulty."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from hsoc.server.sim import World, load_world, world_names
from hsoc.server.sim.geometry import disc_clearance2
from hsoc.server.sim.grid import (
    DEFAULT_RESOLUTION,
    VIEW_RANGE,
    Grid,
    PathResult,
    difficulty,
    passable,
    rasterize,
    shortest_path,
)
from hsoc.server.sim.world import world_from_dict

RES = DEFAULT_RESOLUTION
R = 0.25


def room(
    obstacles: list[dict[str, object]],
    targets: list[list[float]],
    start: tuple[float, float] = (2.0, 2.0),
    radius: float = R,
    size: tuple[float, float] = (10.0, 10.0),
) -> World:
    return world_from_dict(
        {
            "size": list(size),
            "robot": {"start": [start[0], start[1], 90.0], "radius": radius},
            "obstacle": obstacles,
            "targets": {"radius": 0.3, "sequence": targets},
        }
    )


def wall_with_gap(lo: float, hi: float) -> list[dict[str, object]]:
    """A 0.2 m thick wall across a 10 m room at y = 5, open between x = lo and x = hi."""
    return [
        {"center": [lo / 2, 5.0], "size": [lo, 0.2]},
        {"center": [(hi + 10.0) / 2, 5.0], "size": [10.0 - hi, 0.2]},
    ]


def assert_collision_free(world: World, path: PathResult, radius: float) -> None:
    """Every point of the path, sampled per cell, keeps the disc clear to within a cell."""
    pts = path.points
    dense = [pts[0]]
    for a, b in itertools.pairwise(pts):
        n = max(1, math.ceil(math.dist(a, b) / RES))
        dense += [a + (b - a) * t for t in np.linspace(0, 1, n + 1)[1:]]
    d = np.sqrt(np.min(disc_clearance2(np.array(dense), world.segments), axis=1))
    assert d.min() >= radius - RES


# ---------------------------------------------------------------- the grid


def small_grid() -> Grid:
    """7 x 7 cells of 1 m, the centre cell occupied, walls on the grid's own bounds."""
    occ = np.zeros((7, 7), dtype=bool)
    occ[3, 3] = True
    return Grid(occ, 1.0)


def test_clearance_map_of_a_known_grid() -> None:
    c = small_grid().clearance_map()
    assert c[3, 3] == 0.0
    assert c[3, 4] == pytest.approx(1.0)  # beside the occupied cell
    assert c[2, 2] == pytest.approx(math.sqrt(2))  # diagonal to it
    assert c[0, 0] == pytest.approx(0.5)  # a corner cell: half a cell from two walls
    assert c[3, 0] == pytest.approx(0.5)  # the wall is nearer than the obstacle
    assert c[1, 1] == pytest.approx(1.5)  # the walls (1.5) are nearer than the obstacle (2.83)
    assert c[3, 1] == pytest.approx(1.5)  # obstacle 2, wall 1.5


def test_inflation_of_a_known_grid() -> None:
    g = small_grid().inflate(1.2)
    expect = np.zeros((7, 7), dtype=bool)
    expect[0, :] = expect[-1, :] = expect[:, 0] = expect[:, -1] = True  # 0.5 from a wall
    expect[3, 2:5] = expect[2:5, 3] = True  # 1 from the obstacle; its diagonals are 1.41
    assert np.array_equal(g.occupied, expect)
    assert small_grid().inflate(0.0).occupied.sum() == 1


def test_clearance_map_is_the_exact_euclidean_distance() -> None:
    rng = np.random.default_rng(0)
    occ = rng.random((23, 31)) < 0.05
    grid = Grid(occ, 0.1, (1e6, 1e6))  # the top and right walls out of reach
    oi, oj = np.nonzero(occ)
    ii, jj = np.mgrid[0:23, 0:31]
    brute = np.min(np.hypot(ii[..., None] - oi, jj[..., None] - oj), axis=-1) * 0.1
    walls = np.minimum((ii + 0.5) * 0.1, (jj + 0.5) * 0.1)
    assert np.allclose(grid.clearance_map(), np.minimum(brute, walls), rtol=0, atol=1e-12)


def test_rasterize_fills_a_rectangle_and_keeps_an_obstacle_thinner_than_a_cell() -> None:
    world = room(
        [
            {"center": [2.0, 7.0], "size": [1.0, 1.0]},
            {"center": [7.0, 5.0], "size": [0.01, 4.0]},  # a fifth of a cell thick
        ],
        [[5.0, 9.0]],
    )
    g = rasterize(world)
    assert g.shape == (200, 200) and g.resolution == RES
    xs, ys = g.centres()
    inside = (np.abs(xs[None, :] - 2.0) < 0.5) & (np.abs(ys[:, None] - 7.0) < 0.5)
    assert g.occupied[inside].all()  # every centre inside the square
    assert g.occupied[inside].sum() == 400 and g.occupied.sum() < 400 + 4 * 21 + 2 * 82
    rows = (ys > 3.0) & (ys < 7.0)
    assert g.occupied[rows][:, (xs > 6.9) & (xs < 7.1)].any(axis=1).all()  # no row misses it


def test_a_thin_slanted_wall_is_not_crossed_by_a_disc_smaller_than_a_cell() -> None:
    # corner to corner, 1 cm thick: on the grid a chain of cells touching at corners
    wall = {"polygon": [[0.0, 2.0], [10.0, 7.0], [10.0, 7.01], [0.0, 2.01]]}
    world = room([wall], [[1.0, 9.0]], start=(1.0, 1.0), radius=0.02)
    assert shortest_path(world, (1.0, 1.0), (1.0, 9.0)) is None
    assert not passable(world)


# ---------------------------------------------------------------- shortest paths


def test_an_empty_room_path_is_the_straight_line() -> None:
    world = room([], [[9.0, 6.0]])
    path = shortest_path(world, (1.0, 1.0), (9.0, 6.0))
    assert path is not None
    assert path.length == pytest.approx(math.hypot(8.0, 5.0), abs=RES)
    assert np.allclose(path.points[0], [1.0, 1.0]) and np.allclose(path.points[-1], [9.0, 6.0])
    near = shortest_path(world, (1.0, 1.0), (9.0, 6.0), goal_tolerance=1.0)
    assert near is not None
    assert near.length == pytest.approx(math.hypot(8.0, 5.0) - 1.0, abs=RES)
    assert math.dist(near.end, (9.0, 6.0)) == pytest.approx(1.0, abs=1e-9)
    same = shortest_path(world, (1.0, 1.0), (1.2, 1.0), goal_tolerance=0.3)
    assert same is not None and same.length == 0.0


def test_a_wall_with_one_gap_forces_the_detour_of_known_length() -> None:
    world = room(wall_with_gap(6.0, 7.0), [[2.0, 8.0]])
    path = shortest_path(world, (2.0, 2.0), (2.0, 8.0))
    assert path is not None
    # taut string around the wall's end (x = 6, y = 4.9..5.1) inflated by R: a tangent from
    # the start to the circle of radius R about (6, 4.9), an arc to the wall's face, the 0.2 m
    # face, and the mirror image up to the goal
    sx, sy = 2.0 - 6.0, 2.0 - 4.9
    d = math.hypot(sx, sy)
    arc = -(math.atan2(sy, sx) + math.acos(R / d))
    exact = 2.0 * (math.sqrt(d * d - R * R) + R * arc) + 0.2
    assert exact == pytest.approx(10.566, abs=1e-3)
    assert path.length == pytest.approx(exact, abs=RES)
    assert path.length > math.hypot(4.0, 2.9) + math.hypot(4.0, 2.9)  # not through the wall
    assert_collision_free(world, path, R)


def test_a_gap_narrower_than_the_disc_is_impassable() -> None:
    narrow = room(wall_with_gap(6.0, 6.45), [[2.0, 8.0]])  # 0.45 m < the disc's 0.5 m
    assert shortest_path(narrow, (2.0, 2.0), (2.0, 8.0)) is None
    check = passable(narrow)
    assert not check and not check.passable and check.legs == ()
    assert "target 0 (2.00, 8.00) is unreachable from the start (2.00, 2.00)" in check.reason
    assert "radius 0.25 m" in check.reason
    wide = room(wall_with_gap(6.0, 6.7), [[2.0, 8.0]])  # 0.7 m
    assert passable(wide)
    assert passable(narrow, radius=0.15)  # a smaller disc passes the 0.45 m gap


def test_a_start_inside_an_obstacle_has_no_path() -> None:
    world = room([{"center": [5.0, 5.0], "size": [2.0, 2.0]}], [[9.0, 9.0]])
    assert shortest_path(world, (5.0, 5.0), (9.0, 9.0)) is None
    assert shortest_path(world, (5.0, 6.2), (9.0, 9.0)) is None  # 0.2 m from it, the disc 0.25
    check = passable(world, radius=2.5)  # the start (2, 2) is 2 m from two walls
    assert not check and "the start (2.00, 2.00) is not free for a disc of radius 2.5 m" in (
        check.reason
    )


# ---------------------------------------------------------------- passability and difficulty


def test_targets_are_reached_in_sequence_and_the_second_leg_names_its_source() -> None:
    # the second target is in a closed box: reachable only if the legs are checked one by one
    box = [
        {"center": [8.0, 7.0], "size": [2.0, 0.2]},
        {"center": [8.0, 9.0], "size": [2.0, 0.2]},
        {"center": [7.0, 8.0], "size": [0.2, 2.2]},
        {"center": [9.0, 8.0], "size": [0.2, 2.2]},
    ]
    world = room(box, [[2.0, 8.0], [8.0, 8.0]])
    check = passable(world)
    assert not check and len(check.legs) == 1
    assert "target 1 (8.00, 8.00) is unreachable from target 0" in check.reason
    ok = passable(room(box, [[2.0, 8.0], [5.0, 2.0]]))
    assert ok and len(ok.legs) == 2
    assert math.dist(ok.legs[0].end, (2.0, 8.0)) <= 0.3 + 1e-9
    assert np.allclose(ok.legs[1].points[0], ok.legs[0].end)  # leg 2 starts where leg 1 ended
    assert ok.length == pytest.approx(ok.legs[0].length + ok.legs[1].length)


def test_every_shipped_world_is_passable() -> None:
    for name in world_names():
        check = passable(load_world(name))
        assert check, f"{name}: {check.reason}"


def test_difficulty_of_an_empty_room_and_of_a_detour() -> None:
    empty = room([], [[2.0, 8.0]])
    d = difficulty(empty)
    keys = {"path_length", "tortuosity", "clearance_mean", "clearance_min", "visibility"}
    assert keys <= set(d) and all(isinstance(v, float) and math.isfinite(v) for v in d.values())
    assert d["path_length"] == pytest.approx(5.7, abs=RES)  # 6 m less the 0.3 m target radius
    assert d["tortuosity"] == pytest.approx(1.0, abs=1e-3)
    assert d["clearance_min"] == pytest.approx(2.0, abs=RES)  # x = 2 all along: the left wall
    assert d["clearance_mean"] == pytest.approx(2.0, abs=RES)
    assert d["bottleneck"] == pytest.approx(2.0, abs=RES)  # a path may keep 2 m from walls
    assert 0.0 < d["visibility"] <= VIEW_RANGE
    detour = difficulty(room(wall_with_gap(6.0, 7.0), [[2.0, 8.0]]))
    assert detour["tortuosity"] > 1.5  # 10.3 m around the wall for 5.7 m of straight line
    assert detour["clearance_min"] == pytest.approx(R, abs=RES)  # it grazes the wall's end
    assert detour["bottleneck"] == pytest.approx(0.5, abs=RES)  # half the 1 m gap
    assert detour["visibility"] < d["visibility"]
    explicit = shortest_path(empty, (2.0, 2.0), (2.0, 8.0))
    assert explicit is not None and difficulty(empty, explicit)["path_length"] == pytest.approx(
        6.0, abs=RES
    )
    with pytest.raises(ValueError, match="impassable: target 0"):
        difficulty(room(wall_with_gap(6.0, 6.45), [[2.0, 8.0]]))
