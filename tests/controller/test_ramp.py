"""``ramp``: OA alone where the path closes nearer than the switch distance, else a fixed blend."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hsoc.controller import MAX_TURN, Controller, Observation, registry
from hsoc.controller.ramp import (
    DEFAULT_PATH,
    DEFAULT_SEEK_WEIGHT,
    DEFAULT_SWITCH_DISTANCE,
    PATHS,
    Ramp,
)

MAX_RANGE = 5.0
LASER = np.linspace(-math.pi / 2, math.pi / 2, 361).astype(np.float32)


def wall_ahead(x: float) -> np.ndarray:
    """Laser ranges (361,) to an infinite wall at ``x`` m straight ahead."""
    c = np.cos(LASER.astype(np.float64))
    return np.where(c > 1e-9, x / np.maximum(c, 1e-9), MAX_RANGE).clip(0.0, MAX_RANGE)


def wall_right(lateral: float) -> np.ndarray:
    """Laser ranges (361,) to an infinite wall parallel to the heading, ``lateral`` m right."""
    s = -np.sin(LASER.astype(np.float64))
    return np.where(s > 1e-9, lateral / np.maximum(s, 1e-9), MAX_RANGE).clip(0.0, MAX_RANGE)


def obs(ranges: np.ndarray, bearing: float | None = -0.2, stall: bool = False) -> Observation:
    return Observation(
        ranges=ranges.astype(np.float32),
        angles=LASER,
        max_range=MAX_RANGE,
        target_bearing=bearing,
        target_distance=None if bearing is None else 3.0,
        stall=stall,
    )


def test_it_is_registered_with_its_defaults() -> None:
    ctl = registry.make("ramp")
    assert isinstance(ctl, Ramp) and isinstance(ctl, Controller) and ctl.name == "ramp"
    assert ctl.switch_distance == DEFAULT_SWITCH_DISTANCE
    assert ctl.seek_weight == DEFAULT_SEEK_WEIGHT and ctl.path == DEFAULT_PATH
    # today's OA, as the cm has it
    assert ctl.oa.arc_sides and ctl.oa.reversal and ctl.oa.contact_turn
    assert ctl.oa.memory.cycles > 0


@pytest.mark.parametrize("path", PATHS)
def test_it_switches_at_the_distance_on_a_hand_worked_scan(path: str) -> None:
    """A wall across the path 0.69 m ahead (either reading of the path: the nearest reading
    ahead is the one straight ahead, inside the corridor): OA alone, its full 15 deg turn
    (inside its full-turn distance of 1 m; a tie goes left). 0.71 m ahead: OA's same turn
    blended with TS's -0.2 rad at the constant weights 1 - w and w: with w = 0.25,
    0.75 * 15 deg - 0.25 * 0.2 rad."""
    ctl = Ramp(seek="target", switch_distance=0.7, seek_weight=0.25, path=path)
    inside = ctl.step(obs(wall_ahead(0.69)))
    assert inside.info["oa_active"] == 1.0
    assert inside.info["path_distance"] == pytest.approx(0.69)
    assert inside.dhead == pytest.approx(MAX_TURN)
    ctl.reset()
    outside = ctl.step(obs(wall_ahead(0.71)))
    assert outside.info["oa_active"] == 0.0 and outside.info["dhead_oa"] == pytest.approx(MAX_TURN)
    assert outside.dhead == pytest.approx(0.75 * math.radians(15.0) - 0.25 * 0.2)
    assert (outside.info["w_OA"], outside.info["w_TS"]) == (0.75, 0.25)


def test_a_wall_beside_the_robot_is_in_the_front_path_not_in_the_corridor() -> None:
    """A wall 0.45 m to the right, parallel to the heading: its nearest reading (straight
    right) is nearer than the switch, so the "front" path hands the robot to OA (which
    pushes it left); it lies outside the body's corridor (0.30 m), so the "corridor" path
    blends OA's push with TS at 1 - w and w. With nothing within OA's reach TS alone steers;
    in contact OA alone, whatever the ranger sees."""
    front = Ramp(seek="target", switch_distance=0.7, seek_weight=0.5, path="front").step(
        obs(wall_right(0.45))
    )
    assert front.info["oa_active"] == 1.0 and front.info["path_distance"] == pytest.approx(0.45)
    assert front.dhead == front.info["dhead_oa"] > 0.0
    ctl = Ramp(seek="target", switch_distance=0.7, seek_weight=0.5, path="corridor")
    act = ctl.step(obs(wall_right(0.45)))
    assert act.info["oa_active"] == 0.0 and act.info["path_distance"] > ctl.oa.reach
    assert act.info["dhead_oa"] == front.info["dhead_oa"]
    assert act.dhead == pytest.approx(0.5 * act.info["dhead_oa"] - 0.5 * 0.2)
    for path in PATHS:
        ctl = Ramp(path=path, seek="target")
        open_space = ctl.step(obs(np.full(LASER.shape, MAX_RANGE), bearing=0.1))
        assert open_space.dhead == pytest.approx(0.1) and open_space.info["w_OA"] == 0.0
        pressed = ctl.step(obs(np.full(LASER.shape, MAX_RANGE), bearing=0.1, stall=True))
        assert pressed.info["oa_active"] == 1.0 and pressed.dhead == pressed.info["dhead_oa"]


def test_it_never_learns() -> None:
    """Told of collisions and captures, it decides exactly as one that was told nothing."""
    told, fresh = Ramp(), Ramp()
    scans = [obs(wall_ahead(d), bearing=b) for d in (1.4, 1.0, 0.72, 0.68, 0.4) for b in (-2, 1)]
    for o in scans:
        told.learn("collision", o)
        told.learn("capture", o)
        assert told.step(o).dhead == fresh.step(o).dhead
    assert not hasattr(told, "learning") and not hasattr(told, "save")


def test_bad_parameters_are_refused() -> None:
    with pytest.raises(ValueError, match="seek_weight"):
        Ramp(seek_weight=1.5)
    with pytest.raises(ValueError, match="switch_distance"):
        Ramp(switch_distance=-0.1)
    with pytest.raises(ValueError, match="switch_distance"):
        Ramp(switch_distance=math.nan)
    with pytest.raises(ValueError, match="path"):
        Ramp(path="beside")
