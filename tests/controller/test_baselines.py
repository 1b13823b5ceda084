"""Baselines in the controller interface: priority arbitration and VFH."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hsoc.controller import MAX_TURN, Controller, Observation, ObstacleAvoidance, registry
from hsoc.controller.baselines import VFH, PriorityArbitration

MAX_RANGE = 5.0
LASER = np.linspace(-math.pi / 2, math.pi / 2, 361).astype(np.float32)
SONAR = np.radians([-90.0, -30.0, -15.0, 0.0, 15.0, 30.0, 90.0]).astype(np.float32)


def wall_ahead(angles: np.ndarray, x: float) -> np.ndarray:
    c = np.cos(angles.astype(np.float64))
    return np.where(c > 1e-9, x / np.maximum(c, 1e-9), MAX_RANGE).clip(0.0, MAX_RANGE)


def obs(ranges: np.ndarray, bearing: float | None, angles: np.ndarray = LASER) -> Observation:
    return Observation(
        ranges=ranges.astype(np.float32),
        angles=angles,
        max_range=MAX_RANGE,
        target_bearing=bearing,
        target_distance=None if bearing is None else 4.0,
    )


@pytest.mark.parametrize("name", ["oa", "ts", "blend", "cm", "priority", "vfh"])
def test_registry_builds_every_controller(name: str) -> None:
    ctl = registry.make(name)
    assert isinstance(ctl, Controller)
    act = ctl.step(obs(wall_ahead(LASER, 1.0), 0.3))
    assert abs(act.dhead) <= MAX_TURN and act.vel > 0.0
    ctl.learn("collision")
    ctl.learn("capture")
    assert all(isinstance(v, float) for v in ctl.introspect().values())
    ctl.reset()


def test_registry_passes_parameters_and_names_unknown_ones() -> None:
    assert registry.make("priority", threshold=0.5).threshold == 0.5  # type: ignore[attr-defined]
    with pytest.raises(ValueError, match="known: "):
        registry.make("bug2")


# -- priority arbitration ---------------------------------------------------------------------


@pytest.mark.parametrize("angles", [LASER, SONAR], ids=["laser", "sonar"])
def test_priority_switches_to_oa_at_the_threshold(angles: np.ndarray) -> None:
    pa = PriorityArbitration(threshold=0.75)
    near = obs(wall_ahead(angles, 0.74), 0.2, angles)
    far = obs(wall_ahead(angles, 0.76), 0.2, angles)
    assert pa.step(near).dhead == pytest.approx(ObstacleAvoidance().propose(near).dhead)
    assert pa.introspect()["oa_active"] == 1.0
    assert abs(pa.step(near).dhead) == pytest.approx(MAX_TURN)
    assert pa.step(far).dhead == pytest.approx(0.2)  # TS, although OA has it within reach
    assert pa.introspect()["oa_active"] == 0.0


def test_priority_ignores_what_is_behind_and_goes_straight_without_a_target() -> None:
    angles = np.radians(np.arange(-180.0, 180.0, 5.0)).astype(np.float32)
    ranges = np.where(np.abs(angles) > 2.0, 0.3, MAX_RANGE)
    assert PriorityArbitration().step(obs(ranges, 0.1, angles)).dhead == pytest.approx(0.1)
    assert PriorityArbitration().step(obs(np.full(361, MAX_RANGE), None)).dhead == 0.0
    with pytest.raises(ValueError):
        PriorityArbitration(threshold=0.0)


# -- VFH -----------------------------------------------------------------------------------


def histogram(free: list[range], n: int = 72) -> np.ndarray:
    h = np.full(n, 10.0)
    for r in free:
        h[list(r)] = 0.0
    return h


def test_vfh_picks_the_free_valley_nearest_the_target() -> None:
    vfh = VFH(mu=(1.0, 0.0, 0.0))  # the original: nearest the target only
    # two narrow valleys: 20..55 deg (sectors 4-10) and -50..-15 deg (sectors 62-68)
    h = histogram([range(4, 11), range(62, 69)])
    left, _, left_free = vfh.steer(h, math.radians(40.0))
    right, _, right_free = vfh.steer(h, math.radians(-40.0))
    ahead, valleys, ahead_free = vfh.steer(h, 0.0)
    assert left == pytest.approx(math.radians(37.5)) and left_free
    assert right == pytest.approx(math.radians(-32.5)) and right_free
    assert ahead == pytest.approx(math.radians(-32.5))  # 32.5 deg away beats 37.5
    assert valleys == 2 and not ahead_free


def test_vfh_steers_at_the_target_deep_in_a_wide_valley_else_off_its_edge() -> None:
    vfh = VFH(mu=(1.0, 0.0, 0.0), s_max=18)
    h = histogram([range(0, 40)])  # 0..200 deg free
    theta, _, _ = vfh.steer(h, math.radians(100.0))
    assert theta == pytest.approx(math.radians(100.0))
    near_edge, _, _ = vfh.steer(h, math.radians(2.0))
    assert near_edge == pytest.approx(math.radians(9 * 5 + 2.5))  # s_max/2 sectors in
    outside, _, _ = vfh.steer(h, math.radians(-30.0))
    assert outside == pytest.approx(math.radians(9 * 5 + 2.5))


def test_vfh_turns_around_a_wall_ahead_and_clips_the_turn() -> None:
    vfh = VFH()
    box = np.where(np.abs(LASER) < math.radians(25.0), 0.7, MAX_RANGE)
    act = vfh.step(obs(box, 0.0))
    assert act.info["target_free"] == 0.0
    assert abs(act.dhead) == pytest.approx(MAX_TURN)  # clipped to 15 deg a step
    free = vfh.step(obs(np.full(361, MAX_RANGE), 0.05))
    assert free.dhead == pytest.approx(0.05)


def test_vfh_histogram_is_the_same_for_laser_and_sonar() -> None:
    laser = VFH().polar_histogram(obs(wall_ahead(LASER, 0.6), 0.0))
    sonar = VFH().polar_histogram(obs(wall_ahead(SONAR, 0.6), 0.0, SONAR))
    assert laser.shape == sonar.shape == (72,)
    assert laser[0] > 0.0 and sonar[0] > 0.0
    assert laser[0] == pytest.approx(sonar[0], rel=0.2)  # max, not sum: ranger independent


def test_vfh_ignores_what_lies_beyond_the_target() -> None:
    o = obs(wall_ahead(LASER, 0.9), 0.0)
    o.target_distance = 0.4
    assert VFH().polar_histogram(o).max() == 0.0
    assert VFH().step(o).dhead == pytest.approx(0.0)


def test_vfh_refuses_bad_parameters() -> None:
    for kw in ({"sector_deg": 7.0}, {"window": 0.0}, {"s_max": 0}, {"smoothing": -1}):
        with pytest.raises(ValueError):
            VFH(**kw)  # type: ignore[arg-type]
