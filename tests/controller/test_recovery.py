"""The planning layer's recovery: a robot wedged in a corner or stuck in a dead end gets out."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hsoc.bench.episode import run_episode
from hsoc.bench.specs import make_controller
from hsoc.controller.base import Action, Observation
from hsoc.controller.occupancy import OccupancyGrid
from hsoc.controller.planned import Planned
from hsoc.controller.recovery import Recovery
from hsoc.server.sim import World


def vee(angle: float = 40.0, gap: float = 0.05) -> World:
    """Two walls meeting at an apex (1, 3) at ``angle`` degrees, opening toward +x; the robot
    wedged in the apex, ``gap`` m off both walls, facing it; the target 4 m behind it."""
    a = math.radians(angle / 2)

    def wall(sign: int) -> tuple[tuple[float, float], ...]:
        ex_, ey = 1 + 2.0 * math.cos(a), 3 + sign * 2.0 * math.sin(a)
        nx, ny = -math.sin(a) * 0.08, sign * math.cos(a) * 0.08
        return ((1.0, 3.0), (ex_, ey), (ex_ + nx, ey + ny), (1.0 + nx, 3.0 + ny))

    d = (0.25 + gap) / math.sin(a)
    return World(
        name="vee",
        size=(6.0, 6.0),
        robot_start=(1.0 + d, 3.0, math.pi),
        robot_radius=0.25,
        obstacles=(wall(1), wall(-1)),
        targets=((5.0, 3.0),),
        target_radius=0.3,
    )


def dead_end(width: float = 0.8) -> World:
    """A 2 m corridor ``width`` m wide closed by the room's wall at x = 0; the robot at its
    end facing the wall, the target 4.6 m behind it."""
    y0, y1 = 3.0 - width / 2, 3.0 + width / 2
    return World(
        name="dead-end",
        size=(6.0, 6.0),
        robot_start=(0.37, 3.0, math.pi),
        robot_radius=0.25,
        obstacles=(
            ((0.0, y0 - 0.1), (2.0, y0 - 0.1), (2.0, y0), (0.0, y0)),
            ((0.0, y1), (2.0, y1), (2.0, y1 + 0.1), (0.0, y1 + 0.1)),
        ),
        targets=((5.0, 3.0),),
        target_radius=0.3,
    )


WITHOUT = ("cm+gradient", {"planner.recovery": False})


@pytest.mark.parametrize(
    ("world", "ranger", "model"),
    [(vee(), "laser", "realistic"), (dead_end(), "sonar", "ideal")],
    ids=["wedged-in-a-corner", "dead-end-corridor"],
)
def test_recovery_frees_a_wedged_robot(world: World, ranger: str, model: str) -> None:
    """Measured: wedged in the apex of a 40-degree corner (realistic laser), the planned cm
    without recovery turns on the spot against the walls (0 captures, 10 collisions in 600
    cycles); with it, it backs out, turns and gets the target with 1 collision. At the end
    of a dead-end corridor 0.8 m wide (ideal sonars) it sits facing the wall (0 captures);
    recovery turns it and drives it out (captured, no collision)."""
    stuck = run_episode(world, ranger, model, WITHOUT, 0, steps_budget=600, start_jitter=None)
    assert stuck["captures"] == 0, stuck
    ctl = Planned.from_settings(make_controller("cm"), {})
    freed = run_episode(world, ranger, model, ctl, 0, steps_budget=600, start_jitter=None)
    assert freed["captures"] == 1 and freed["collisions"] <= 2, freed
    assert ctl.recovery is not None and ctl.recovery.count >= 1


class Still:
    """An inner controller that never moves the robot."""

    name = "still"

    def reset(self) -> None:
        pass

    def step(self, obs: Observation) -> Action:
        return Action(dhead=0.0, vel=0.0)

    def learn(self, event: str, obs: Observation | None = None) -> None:
        pass

    def introspect(self) -> dict[str, float]:
        return {}


def _obs(
    pose: tuple[float, float, float], bearing: float = 0.0, distance: float = 3.0
) -> Observation:
    angles = np.radians(np.linspace(-90.0, 90.0, 181)).astype(np.float32)
    return Observation(
        ranges=np.full(181, np.inf, dtype=np.float32),
        angles=angles,
        max_range=8.0,
        target_bearing=bearing,
        target_distance=distance,
        pose=pose,
    )


def test_a_stalled_robot_backs_up_turns_replans_and_drives_then_hands_back() -> None:
    rec = Recovery(window=10)
    grid = OccupancyGrid()
    grid.cover(-2, -2, 2, 2)
    pose = (0.0, 0.0, 0.0)
    toward = (0.0, 2.0)  # the way on: to the left
    assert all(rec.step(pose, toward, grid, 0.25) is None for _ in range(9))  # watching
    first = rec.step(pose, toward, grid, 0.25)
    assert first is not None and first.vel < 0 and rec.count == 1  # stalled: backs up
    phases = []
    th = 0.0
    for _ in range(200):
        a = rec.step((0.0, 0.0, th), toward, grid, 0.25)
        if a is None:
            break
        phases.append(a.info["recovering"])
        if rec.replan_now:
            phases.append("replan")
        th += (a.rvel or 0.0) * 0.1
    assert phases.index(2.0) < phases.index("replan") < len(phases) - 1
    assert phases.count("replan") == 1 and set(phases[phases.index("replan") + 1 :]) == {3.0}
    assert abs(th - math.pi / 2) <= rec.facing + 0.1  # turned to face the way on
    assert not rec.active and rec.step((0.0, 0.0, th), toward, grid, 0.25) is None


def test_a_moving_robot_is_left_alone_and_a_wall_behind_is_not_backed_into() -> None:
    rec = Recovery(window=10)
    grid = OccupancyGrid()
    grid.cover(-2, -2, 2, 2)
    for k in range(40):
        assert rec.step((0.05 * k, 0.0, 0.0), (3.0, 0.0), grid, 0.25) is None
    assert rec.count == 0
    # a wall touching the robot's back (known to the map): no backing up, straight to the turn
    i, j = grid.cell_of(-0.23, 0.0)
    grid.logodds[i - 10 : i + 10, j] = 3.0
    for _ in range(10):
        a = rec.step((0.0, 0.0, 0.0), (-3.0, 0.5), grid, 0.25)
    assert a is not None and a.vel == 0.0 and a.info["recovering"] == 2.0


def test_the_target_is_given_up_only_after_a_recovery_finds_no_way() -> None:
    """A goal walled in on the map: the plans find no way from the first cycle, but the layer
    declares it unreachable (``gave_up``) only once a recovery has cleared and replanned."""
    ctl = Planned(Still(), recovery=Recovery(window=10))

    def wall_in() -> None:  # a ring 0.6 m around the goal (3, 0), drawn again every cycle
        g = ctl.grid
        g.cover(-5, -5, 5, 5)
        cx, cy = g.centre(0, 0)
        yy, xx = np.mgrid[: g.shape[0], : g.shape[1]]
        ring = np.abs(np.hypot(cx + xx * g.cell - 3.0, cy + yy * g.cell) - 0.6) < 0.08
        g.logodds[ring] = 3.5

    infos = []
    th = 0.0
    for _ in range(150):
        wall_in()
        act = ctl.step(_obs((0.0, 0.0, th), bearing=-th, distance=3.0))
        th += (act.rvel or 0.0) * 0.1
        infos.append(act.info)
    assert infos[0]["unreachable"] >= 1 and infos[0]["gave_up"] == 0.0
    first = next(k for k, i in enumerate(infos) if i["gave_up"])
    assert infos[first]["recoveries"] == 1.0 and first >= 10
