"""VFH+ (Ulrich & Borenstein 1998) against hand-worked cases: the certainty grid, the primary
histogram and its enlargement, hysteresis, masking by the turning radius, valleys and the cost,
speed control, and a closed loop in the simulator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hsoc.bench.episode import run_episode
from hsoc.controller import MAX_TURN, Controller, Observation, registry
from hsoc.controller.vfhplus import (
    CertaintyGrid,
    VFHPlus,
    binary_histogram,
    candidates,
    enlargement,
    masked_histogram,
    primary_histogram,
    select,
    valleys,
    window_constants,
)

DEG = math.pi / 180
N = 72  # 5 deg sectors
R_RS = 0.35  # radius 0.25 + safety 0.1
MAX_RANGE = 5.0
LASER = np.linspace(-math.pi / 2, math.pi / 2, 361).astype(np.float32)
SONAR = np.radians([-90.0, -30.0, -15.0, 0.0, 15.0, 30.0, 90.0]).astype(np.float32)


def sectors(first: int, last: int) -> np.ndarray:
    """A masked histogram blocked everywhere but ``first..last`` (around the circle)."""
    blocked = np.ones(N, dtype=bool)
    k = first
    while True:
        blocked[k % N] = False
        if k % N == last % N:
            return blocked
        k += 1


# -- 2. the primary histogram


def test_the_window_constants_make_the_corner_weigh_one() -> None:
    a, b = window_constants(25, 0.1, 1.0)
    d_max = math.sqrt(2.0) * 12 * 0.1  # 1.697 m to the corner cell's centre
    assert b == 1.0 and a == pytest.approx(1.0 + d_max**2) and a - b * d_max**2 == 1.0


def test_enlargement_angle_is_asin_of_the_enlarged_radius_over_the_distance() -> None:
    assert enlargement(0.7, R_RS) == pytest.approx(30 * DEG)
    assert enlargement(1.0, R_RS) == pytest.approx(math.asin(0.35))
    assert enlargement(0.2, R_RS) == pytest.approx(90 * DEG)  # inside the enlarged robot


def test_one_cell_at_a_known_distance_fills_the_sectors_its_enlargement_covers() -> None:
    a, b = window_constants(25, 0.1, 1.0)  # a = 3.88
    h = primary_histogram(np.array([1.0]), np.array([0.0]), np.array([15.0]), N, R_RS, a, b)
    m = 15.0**2 * (a - b * 1.0**2)  # 225 * 2.88 = 648
    assert m == pytest.approx(648.0)
    # gamma = asin(0.35) = 20.5 deg: the sectors at -20 .. +20 deg, 9 of them
    covered = [k for k in range(N) if h[k] > 0]
    assert covered == [0, 1, 2, 3, 4, 68, 69, 70, 71]
    assert h[covered] == pytest.approx(np.full(9, 648.0))
    # a second, less certain cell 0.5 m to the left adds to the sectors it covers
    h2 = primary_histogram(
        np.array([1.0, 0.0]), np.array([0.0, 0.5]), np.array([15.0, 3.0]), N, R_RS, a, b
    )
    m2 = 3.0**2 * (a - b * 0.25)  # 32.67, over 90 +- asin(0.7) = 45.6 .. 134.4 deg
    assert [k for k in range(N) if h2[k] == pytest.approx(m2)] == list(range(10, 27))
    assert h2[0] == pytest.approx(648.0)


# -- 3. hysteresis


def test_a_sector_between_the_thresholds_keeps_its_previous_binary_value() -> None:
    primary = np.array([450.0, 450.0, 700.0, 100.0, 300.0, 600.0])
    previous = np.array([True, False, False, True, False, True])
    out = binary_histogram(primary, previous, tau_low=300.0, tau_high=600.0)
    assert list(out) == [True, False, True, False, False, True]


# -- 4. masking


def test_an_obstacle_right_of_the_robot_within_the_turning_circle_blocks_the_right_side() -> None:
    free = np.zeros(N, dtype=bool)
    r = 0.3 / math.radians(100.0)  # 0.172 m at 0.3 m/s and 100 deg/s
    for heading, (x, y) in ((0.0, (0.1, -0.4)), (90 * DEG, (0.4, 0.1))):
        c = np.array([15.0])
        mask = masked_histogram(free, np.array([x]), np.array([y]), c, heading, r, r, R_RS, 3.0)
        # the cell is 0.25 m from the right circle's centre, within 0.172 + 0.35
        assert mask.phi_r == pytest.approx(-math.atan2(0.4, 0.1))  # -76 deg
        assert mask.phi_l == pytest.approx(math.pi)  # the left side is open
        rel = np.remainder(np.arange(N) * 5 * DEG - heading + math.pi, 2 * math.pi) - math.pi
        assert list(mask.blocked) == list(rel < mask.phi_r)  # right of -76 deg: blocked
    # standing still the robot turns in place: the same cell (0.41 m away) masks nothing
    still = masked_histogram(free, np.array([0.1]), np.array([-0.4]), c, 0.0, 0, 0, R_RS, 3.0)
    assert not still.blocked.any() and still.phi_r == -math.pi
    # a cell outside the turning circle's reach masks nothing
    far = masked_histogram(free, np.array([0.1]), np.array([-1.0]), c, 0.0, r, r, R_RS, 3.0)
    assert not far.blocked.any()
    # nor does a cell below the masking certainty
    faint = masked_histogram(
        free, np.array([0.1]), np.array([-0.4]), np.array([2.0]), 0.0, r, r, R_RS, 3.0
    )
    assert not faint.blocked.any()


# -- 5.-6. valleys and the cost


def test_a_narrow_valley_gives_its_middle() -> None:
    blocked = sectors(10, 14)
    assert valleys(blocked) == [(10, 5)]
    assert candidates(blocked, 40.0, 16) == [12.0]
    assert candidates(sectors(66, 5), 40.0, 16) == [71.5]  # across sector 0


def test_a_wide_valley_gives_its_borders_s_max_half_in_and_the_target_if_inside() -> None:
    blocked = sectors(20, 49)  # 30 sectors > 16
    assert candidates(blocked, 35.0, 16) == [28.0, 41.0, 35.0]
    assert candidates(blocked, 22.0, 16) == [28.0, 41.0]  # too near the border
    assert candidates(np.zeros(N, dtype=bool), 35.0, 16) == [35.0]  # all free: the target
    assert candidates(np.ones(N, dtype=bool), 35.0, 16) == []


def test_the_cost_prefers_the_target_and_its_memory_term_breaks_a_tie() -> None:
    mu = (5.0, 2.0, 2.0)
    cands = [28.0, 41.0]  # 6.5 sectors either side of the target and the heading
    assert select(cands, 34.5, 34.5, 41.0, mu, N) == 41.0
    assert select(cands, 34.5, 34.5, 28.0, mu, N) == 28.0
    assert select([28.0, 41.0, 34.0], 34.5, 34.5, 41.0, mu, N) == 34.0  # mu1 > mu2 + mu3
    with pytest.raises(ValueError, match="mu1 > mu2 \\+ mu3"):
        VFHPlus(mu=(4.0, 2.0, 2.0))


# -- 1. the certainty grid


def test_the_grid_gains_where_readings_end_loses_where_beams_pass_and_moves_with_the_robot() -> (
    None
):
    g = CertaintyGrid(size=41, cell=0.1, hit=3, miss=1, c_max=15)
    g.follow(0.0, 0.0)
    beam = np.zeros(1)
    g.update((0.0, 0.0, 0.0), np.array([1.02]), beam, 5.0)
    g.update((0.0, 0.0, 0.0), np.array([1.02]), beam, 5.0)
    dx, dy, c = g.active(0.0, 0.0, 25)
    assert list(zip(dx.round(2), dy.round(2), c, strict=True)) == [(1.05, 0.05, 6.0)]
    g.update((0.0, 0.0, 0.0), np.array([1.52]), beam, 5.0)  # the beam now passes through it
    dx, dy, c = g.active(0.0, 0.0, 41)
    assert sorted(zip(dx.round(2), c, strict=True)) == [(1.05, 5.0), (1.55, 3.0)]
    g.follow(0.35, 0.0)  # three cells on: the cells keep their place in the frame
    dx, dy, c = g.active(0.35, 0.0, 41)
    assert sorted(zip((dx + 0.35).round(2), c, strict=True)) == [(1.05, 5.0), (1.55, 3.0)]
    for _ in range(10):
        g.update((0.35, 0.0, 0.0), np.array([1.52]), beam, 5.0)
    assert g.active(0.35, 0.0, 41)[2].max() == 15.0  # certainty saturates at c_max


def test_the_compiled_grid_update_is_its_numpy_reference() -> None:
    rng = np.random.default_rng(3)
    fast, ref = CertaintyGrid(41, 0.1), CertaintyGrid(41, 0.1)
    for k in range(20):
        pose = (0.05 * k, 0.02 * k, 0.1 * k)
        ranges = rng.uniform(0.2, 6.0, 361)
        ranges[rng.random(361) < 0.2] = 5.0  # misses
        for g in (fast, ref):
            g.follow(pose[0], pose[1])
        fast.update(pose, ranges, LASER, 5.0, mark_range=2.5, clear_range=3.0)
        ref.update_numpy(pose, ranges, LASER, 5.0, mark_range=2.5, clear_range=3.0)
        assert np.array_equal(fast.c, ref.c)
    assert fast.c.max() > 0


# -- 7. speed control, and the whole step


def test_speed_falls_with_the_chosen_directions_density() -> None:
    v = VFHPlus(tau_low=300.0, tau_high=600.0)  # h_m = tau_high, v_max 0.3, v_min 0.05
    assert v.speed(0.0) == pytest.approx(0.3)
    assert v.speed(300.0) == pytest.approx(0.15)
    assert v.speed(600.0) == v.speed(1e9) == pytest.approx(0.05)


def test_a_wall_ahead_turns_it_toward_the_free_side_of_the_target() -> None:
    ctl = VFHPlus()
    ranges = np.full(361, MAX_RANGE)
    ranges[np.abs(LASER) < 25 * DEG] = 0.8  # a wall segment straight ahead
    o = Observation(
        ranges=ranges.astype(np.float32),
        angles=LASER,
        max_range=MAX_RANGE,
        target_bearing=10 * DEG,
        target_distance=3.0,
        pose=(0.0, 0.0, 0.0),
        vel=0.3,
    )
    for _ in range(6):  # certainty builds up over scans (+3 each, 15 after five)
        act = ctl.step(o)
    assert act.dhead == pytest.approx(MAX_TURN)  # left: the target's side of the wall
    assert ctl.binary[0] and not ctl.binary[18]  # ahead blocked, 90 deg left free


def test_the_thresholds_follow_the_rangers_density_unless_given() -> None:
    v = VFHPlus()
    assert v.thresholds(LASER) == (1500.0, 3000.0) and v.h_m == 3000.0  # 0.5 deg apart
    assert v.thresholds(SONAR) == (600.0, 1200.0) and v.h_m == 1200.0  # 15-60 deg apart
    assert VFHPlus(tau_low=1.0, tau_high=2.0).thresholds(LASER) == (1.0, 2.0)
    with pytest.raises(ValueError, match="both"):
        VFHPlus(tau_low=1.0)


@pytest.mark.parametrize("angles", [LASER, SONAR], ids=["laser", "sonar"])
def test_registry_builds_it_beside_vfh_and_it_works_without_a_pose(angles: np.ndarray) -> None:
    ctl = registry.make("vfhplus")
    assert isinstance(ctl, Controller) and type(registry.make("vfh")).__name__ == "VFH"
    ranges = np.full(angles.size, 1.0, dtype=np.float32)
    act = ctl.step(Observation(ranges=ranges, angles=angles, max_range=MAX_RANGE))
    assert abs(act.dhead) <= MAX_TURN and 0.0 <= act.vel <= 0.3 and act.rvel is None
    assert all(isinstance(v, float) for v in ctl.introspect().values())


@pytest.mark.parametrize("ranger", ["laser", "sonar"])
def test_closed_loop_it_captures_the_open_rooms_targets(ranger: str) -> None:
    r = run_episode("open", ranger, "realistic", "vfhplus", 1, steps_budget=2000)
    assert r["captures"] == 5 and r["collisions"] == 0
