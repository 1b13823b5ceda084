"""DWA (Fox, Burgard & Thrun 1997) against hand-worked cases: the window, admissibility, the
objective, the recovery rule, its compiled contact loop, and a closed loop in the simulator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hsoc.bench.episode import run_episode
from hsoc.controller import MAX_TURN, Controller, Observation, registry
from hsoc.controller.dwa import (
    DWA,
    PROFILES,
    arc_clearance,
    arc_contact,
    end_pose,
    heading_score,
    window,
)
from hsoc.controller.dwa_kernel import arc_clearance_min, arc_contact_min

DEG = math.pi / 180
MAX_RANGE = 5.0
LASER = np.linspace(-math.pi / 2, math.pi / 2, 361).astype(np.float32)
SONAR = np.radians([-90.0, -30.0, -15.0, 0.0, 15.0, 30.0, 90.0]).astype(np.float32)
IDEAL = np.linspace(-math.pi / 2, math.pi / 2, 50).astype(np.float32)


def wall_ahead(angles: np.ndarray, x: float) -> np.ndarray:
    """Readings of a wall across the robot's path at ``x`` m."""
    c = np.cos(angles.astype(np.float64))
    return np.where(c > 1e-9, x / np.maximum(c, 1e-9), MAX_RANGE).clip(0.0, MAX_RANGE)


def obs(
    ranges: np.ndarray,
    angles: np.ndarray = LASER,
    bearing: float | None = 0.0,
    distance: float = 4.0,
    vel: float | None = 0.0,
    rvel: float | None = 0.0,
) -> Observation:
    return Observation(
        ranges=ranges.astype(np.float32),
        angles=angles,
        max_range=MAX_RANGE,
        target_bearing=bearing,
        target_distance=None if bearing is None else distance,
        pose=(0.0, 0.0, 0.0),
        vel=vel,
        rvel=rvel,
    )


# -- 1. the window


def test_the_window_is_what_one_interval_of_acceleration_reaches_within_the_limits() -> None:
    p = PROFILES["pioneer"]  # 0.3 m/s^2 and 200 deg/s^2 for 0.1 s: 0.03 m/s and 20 deg/s
    assert window(0.2, 0.5, p) == pytest.approx((0.17, 0.23, 0.5 - 20 * DEG, 0.5 + 20 * DEG))
    assert window(0.0, 0.0, p) == pytest.approx((0.0, 0.03, -20 * DEG, 20 * DEG))  # no reverse
    v_lo, v_hi, w_lo, w_hi = window(0.29, 95 * DEG, p)
    assert (v_lo, v_hi) == pytest.approx((0.26, 0.3)) and w_hi == pytest.approx(100 * DEG)
    assert w_lo == pytest.approx(75 * DEG)
    # faster than the limit: only the hardest braking is reachable
    assert window(0.5, 0.0, p)[:2] == pytest.approx((0.47, 0.47))
    # the ideal robot: no acceleration limit, 15 deg a 0.1 s cycle
    assert window(0.1, 0.2, PROFILES["ideal"]) == pytest.approx((0.0, 0.3, -150 * DEG, 150 * DEG))


def test_the_constructor_takes_the_profiles_limits_unless_given() -> None:
    d = DWA(profile="ideal", v_max=0.2)
    assert d.limits.v_max == 0.2 and d.limits.accel == math.inf
    assert d.limits.w_max == pytest.approx(MAX_TURN / 0.1)
    assert DWA().limits == PROFILES["pioneer"] and DWA().limits.v_max == 0.3
    vv, ww = DWA().samples(0.2, 0.0)
    assert vv.shape == ww.shape == (7, 21)
    assert vv.min() == pytest.approx(0.17) and ww.max() == pytest.approx(20 * DEG)
    with pytest.raises(ValueError, match="unknown profile"):
        DWA(profile="jackal")
    with pytest.raises(ValueError, match="accelerations"):
        DWA(accel=0.0)


# -- 2.-3. contact and admissibility


def test_an_obstacle_straight_ahead_makes_straight_trajectories_inadmissible() -> None:
    d = DWA(margin=0.05)  # disc 0.25 + 0.05 m, horizon 1.7 s
    wall = np.array([[0.7, y] for y in np.linspace(-1.0, 1.0, 41)])
    radii = d.contact_radii(wall)
    v = np.array([0.3, 0.2, 0.3])
    w = np.array([0.0, 0.0, 1.5])
    dist = arc_contact(v, w, wall, radii)
    assert dist[0] == pytest.approx(0.7 - 0.3)  # the point on the axis, one disc radius early
    assert dist[1] == dist[0]  # a line's contact does not depend on the speed
    ok = d.admissible(v, w, dist)
    # 0.3 m/s drives 0.51 m in 1.7 s: past the contact at 0.4 m; 0.2 m/s drives 0.34 m
    assert not ok[0] and ok[1]
    assert ok[2] and dist[2] > 0.51  # a hard left turn (R = 0.2 m) clears the wall


def test_braking_distance_admissibility_is_the_papers_v_le_sqrt_2_dist_decel() -> None:
    d = DWA(horizon=0.1, margin=0.05)  # a horizon too short to bind: only braking is left
    point = np.array([[0.4, 0.0]])
    dist = arc_contact(np.array([0.2]), np.array([0.0]), point, d.contact_radii(point))
    assert dist[0] == pytest.approx(0.1)
    limit = math.sqrt(2.0 * 0.1 * 0.3)  # 0.245 m/s stops within 0.1 m at 0.3 m/s^2
    v = np.array([limit - 0.005, limit + 0.005])
    assert list(d.admissible(v, np.zeros(2), np.full(2, 0.1))) == [True, False]
    # the ideal robot stops at once: only the horizon counts
    ideal = DWA(profile="ideal", horizon=0.1)
    assert ideal.admissible(v, np.zeros(2), np.full(2, 0.1)).all()


def test_a_point_inside_the_margin_counts_at_the_body_and_inside_the_body_not_at_all() -> None:
    d = DWA(margin=0.05)
    ring = np.array([[0.28, 0.0], [0.4, 0.0]])  # inside the 0.3 m disc, and outside it
    assert list(d.contact_radii(ring)) == pytest.approx([0.25, 0.3])
    s = arc_contact(np.array([0.1]), np.array([0.0]), ring[:1], d.contact_radii(ring[:1]))[0]
    assert s == pytest.approx(0.03)  # it may close in to the body, not past it


def test_a_point_already_inside_the_body_may_only_be_moved_away_from() -> None:
    d = DWA()
    pts = np.array([[0.24, 0.0]])  # inside the body (0.25 m), straight ahead
    radii = d.contact_radii(pts)
    assert radii[0] == pytest.approx(0.24 - 1e-3)
    toward = arc_contact(np.array([0.1]), np.array([0.0]), pts, radii)[0]
    assert toward == pytest.approx(1e-3)
    assert not d.admissible(np.array([0.1]), np.zeros(1), np.array([toward]))[0]
    behind = np.array([[-0.24, 0.0]])
    assert arc_contact(np.array([0.1]), np.array([0.0]), behind, d.contact_radii(behind))[0] == (
        math.inf
    )


def test_the_exact_contact_is_what_stepping_the_arc_finely_finds() -> None:
    rng = np.random.default_rng(7)
    pts = rng.uniform(-2.0, 2.0, size=(300, 2))
    pts = pts[np.hypot(pts[:, 0], pts[:, 1]) > 0.35]
    radii = np.full(pts.shape[0], 0.3)
    v = np.array([0.3, 0.2, 0.1, 0.3, 0.05])
    w = np.array([0.0, 0.4, -0.9, -0.2, 1.7])
    exact = arc_contact(v, w, pts, radii)
    step = 1e-3  # m of arc
    for k in range(v.size):
        one_turn = 2 * math.pi * v[k] / abs(w[k]) if w[k] else math.inf
        s = np.arange(0.0, min(one_turn, 5.0), step)
        t = s / v[k]
        x, y, _ = end_pose(v[k] * t, w[k] * t, 1.0)  # the pose after t seconds
        d2 = (x[:, None] - pts[None, :, 0]) ** 2 + (y[:, None] - pts[None, :, 1]) ** 2
        touched = np.flatnonzero((d2 <= 0.09).any(axis=1))
        stepped = s[touched[0]] if touched.size else math.inf
        assert exact[k] == pytest.approx(stepped, abs=2 * step)


def test_the_compiled_contact_loop_is_the_numpy_reference() -> None:
    rng = np.random.default_rng(11)
    pts = rng.uniform(-3.0, 3.0, size=(500, 2))
    radii = np.minimum(0.3, np.hypot(pts[:, 0], pts[:, 1]) - 1e-3).clip(0.0)
    v = np.concatenate(([0.0, 0.3], rng.uniform(0.0, 0.3, 60)))
    w = np.concatenate(([1.0, 0.0], rng.uniform(-2.6, 2.6, 60)))
    order = np.argsort(np.hypot(pts[:, 0], pts[:, 1]))  # the kernel takes them nearest first
    pts, radii = pts[order], radii[order]
    ref = arc_contact(v, w, pts, radii)
    fast = arc_contact_min(v, w, pts[:, 0].copy(), pts[:, 1].copy(), radii * radii)
    assert np.isinf(ref[0]) and np.isinf(fast[0])  # standing still touches nothing
    np.testing.assert_allclose(fast, ref, rtol=1e-12, atol=1e-12)


def test_the_clearance_along_an_arc_is_the_least_distance_to_a_point_on_the_way() -> None:
    t = 1.7  # a straight 0.3 m/s arc is the segment 0 .. 0.51 m
    pts = np.array([[0.3, 0.5], [1.0, 0.3], [-0.2, 0.0]])
    line = arc_clearance(np.array([0.3, 0.0]), np.array([0.0, 0.0]), t, pts[:2])
    assert line[0] == pytest.approx(0.5)  # beside the segment
    assert line[1] == pytest.approx(math.hypot(0.3, 0.5))  # standing: to the robot itself
    behind = arc_clearance(np.array([0.3]), np.array([0.0]), t, pts[2:])[0]
    assert behind == pytest.approx(0.2)
    # a left arc of radius 0.5 m: a point at its centre is 0.5 m away all along it
    assert arc_clearance(np.array([0.3]), np.array([0.6]), t, np.array([[0.0, 0.5]]))[0] == (
        pytest.approx(0.5)
    )


def test_the_clearance_is_what_sampling_the_arc_finely_finds_and_the_kernel_agrees() -> None:
    rng = np.random.default_rng(5)
    pts = rng.uniform(-2.0, 2.0, size=(200, 2))
    v = np.array([0.3, 0.2, 0.1, 0.0, 0.3, 0.05])
    w = np.array([0.0, 0.4, -0.9, 1.0, -2.0, 4.0])
    t = 1.7
    exact = arc_clearance(v, w, t, pts)
    ts = np.linspace(0.0, t, 20001)
    for k in range(v.size):
        x, y, _ = end_pose(v[k] * ts, w[k] * ts, 1.0)
        d = np.sqrt((x[:, None] - pts[None, :, 0]) ** 2 + (y[:, None] - pts[None, :, 1]) ** 2)
        assert exact[k] == pytest.approx(d.min(), abs=1e-4)
    pts = pts[np.argsort(np.hypot(pts[:, 0], pts[:, 1]))]  # the kernel takes them nearest first
    fast = arc_clearance_min(v, w, t, pts[:, 0].copy(), pts[:, 1].copy())
    np.testing.assert_allclose(fast, exact, rtol=1e-12, atol=1e-12)


# -- 4. the objective


def test_heading_is_the_targets_bearing_from_the_end_pose_normalised() -> None:
    t = 1.7  # target 2 m to the left (bearing 90 deg)
    face = heading_score(np.array([0.0]), np.array([(math.pi / 2) / t]), t, math.pi / 2, 2.0)
    assert face[0] == pytest.approx(1.0)  # turned in place to face it
    straight = heading_score(np.array([0.3]), np.array([0.0]), t, math.pi / 2, 2.0)
    # end pose (0.51, 0) heading 0: the target is at atan2(2, -0.51) = 104.3 deg
    assert straight[0] == pytest.approx(1.0 - math.atan2(2.0, -0.51) / math.pi)
    assert heading_score(np.array([0.3]), np.array([0.0]), t, None, None)[0] == 1.0


def test_heading_scoring_picks_the_arc_toward_the_target() -> None:
    for bearing in (40 * DEG, -40 * DEG):
        d = DWA(profile="ideal", smoothing=False, planner=False)
        act = d.step(obs(np.full(361, MAX_RANGE), bearing=bearing, vel=0.3))
        assert math.copysign(1.0, act.rvel or 0.0) == math.copysign(1.0, bearing)
        assert act.vel == pytest.approx(0.3)  # a clear field: full speed
        assert act.dhead == pytest.approx((act.rvel or 0.0) * 0.1)


def test_with_a_clear_field_it_drives_toward_the_target_from_rest() -> None:
    d = DWA(planner=False)  # the Pioneer: 0.03 m/s and 20 deg/s more per cycle
    o = obs(np.full(361, MAX_RANGE), bearing=60 * DEG, vel=0.0, rvel=0.0)
    act = d.step(o)
    assert act.vel == pytest.approx(0.03) and act.rvel == pytest.approx(20 * DEG)
    assert d.introspect()["recovery"] == 0.0 and d.introspect()["admissible"] == 147.0


def test_a_wall_ahead_slows_it_to_what_can_stop_in_time() -> None:
    d = DWA(smoothing=False)
    act = d.step(obs(wall_ahead(LASER, 0.8), bearing=0.0, vel=0.3))
    # straight on at 0.3 m/s would reach the wall's contact (0.5 m) within the 1.7 s horizon
    assert not (act.vel > 0.29 and abs(act.rvel or 0.0) < 1e-9)


# -- the recovery rule


def test_with_nothing_admissible_it_brakes_and_rotates_toward_the_freer_side() -> None:
    d = DWA()
    ranges = np.full(361, MAX_RANGE)
    right = LASER < -10 * DEG
    ranges[right] = 0.5  # something close on the right...
    ranges[np.abs(LASER) <= 10 * DEG] = 0.32  # ...and right in front, too close to stop
    act = d.step(obs(ranges, bearing=-30 * DEG, vel=0.3, rvel=0.0))
    assert d.introspect()["recovery"] == 1.0
    assert act.vel == pytest.approx(0.27)  # the hardest braking
    assert act.rvel == pytest.approx(20 * DEG)  # left, the freer side, as fast as it may
    act = d.step(obs(ranges, bearing=-30 * DEG, vel=0.27, rvel=20 * DEG))
    assert act.rvel is not None and act.rvel > 0.0  # it keeps the side while recovering


def test_with_no_progress_for_5_s_it_turns_once_round_in_place() -> None:
    d = DWA(planner=False)
    wall = wall_ahead(LASER, 0.3).astype(np.float32)  # the target is behind it

    def facing(th: float, w: float) -> Observation:  # the robot where it is, heading th
        return Observation(
            ranges=wall,
            angles=LASER,
            max_range=MAX_RANGE,
            target_bearing=-th,
            target_distance=4.0,
            pose=(0.0, 0.0, th),
            vel=0.0,
            rvel=w,
        )

    cycles = 0
    while not d.introspect().get("spin") and cycles < 60:  # whatever it asks, it stays put
        act = d.step(facing(0.0, 0.0))
        cycles += 1
    assert cycles == 50 and d.stuck_recoveries == 1  # the 50th cycle without moving 0.1 m
    th = turned = 0.0
    while d.introspect()["spin"]:
        w = act.rvel or 0.0
        assert act.vel == 0.0 and abs(w) > 0.0
        th += w * 0.1
        turned += abs(w) * 0.1
        act = d.step(facing(th, w))
    assert turned == pytest.approx(2 * math.pi, abs=0.2)


# -- memory, rangers, registry


def test_the_scan_memory_keeps_what_went_out_of_the_lasers_view() -> None:
    d = DWA()
    for th in (0.0, 30 * DEG, 60 * DEG, 85 * DEG, 0.5 * math.pi + 0.3):  # turning in place, left
        ranges = np.full(361, MAX_RANGE)
        beam = round((-th + math.pi / 2) / (math.pi / 360))  # a post at (1, 0) in the frame,
        ranges[max(beam - 4, 0) : max(beam + 5, 0)] = 1.0  # 9 beams wide (0.08 m)
        turned = Observation(
            ranges=ranges.astype(np.float32), angles=LASER, max_range=MAX_RANGE, pose=(0, 0, th)
        )
        pts = d.points(turned)
    # past 90 deg the post is behind the laser: only the memory has it, where it is (the last
    # 5 of its 9 beams, the 4 others in view from 85 deg on, and so replaced)
    assert 1 <= pts.shape[0] <= 9
    bearings = np.arctan2(pts[:, 1], pts[:, 0])
    np.testing.assert_allclose(bearings, -(0.5 * math.pi + 0.3), atol=0.05)
    np.testing.assert_allclose(np.hypot(pts[:, 0], pts[:, 1]), 1.0)
    jumped = Observation(
        ranges=np.full(361, MAX_RANGE, dtype=np.float32),
        angles=LASER,
        max_range=MAX_RANGE,
        pose=(2.0, 0.0, 0.0),  # a new odometry frame: forget
    )
    assert d.points(jumped).shape[0] == 0


@pytest.mark.parametrize("angles", [LASER, SONAR, IDEAL], ids=["laser", "sonar", "ideal"])
def test_registry_builds_it_and_it_works_with_every_ranger(angles: np.ndarray) -> None:
    ctl = registry.make("dwa")
    assert isinstance(ctl, Controller)
    act = ctl.step(obs(wall_ahead(angles, 1.0), angles, bearing=0.3))
    assert act.rvel is not None and abs(act.dhead) <= MAX_TURN and act.vel >= 0.0
    ctl.learn("collision")
    assert all(isinstance(v, float) for v in ctl.introspect().values())
    no_velocities = obs(wall_ahead(angles, 1.0), angles, bearing=0.3, vel=None, rvel=None)
    ctl.step(no_velocities)  # falls back on what it last commanded


@pytest.mark.parametrize(("model", "profile"), [("ideal", "ideal"), ("realistic", "pioneer")])
def test_closed_loop_it_reaches_the_first_target_of_the_open_room(model: str, profile: str) -> None:
    r = run_episode("open", "laser", model, ("dwa", {"profile": profile}), 0, steps_budget=400)
    assert r["captures"] >= 1 and r["collisions"] == 0


def test_with_its_planner_it_goes_round_the_obstacle_that_stops_the_1997_dwa() -> None:
    # table2: one target behind an obstacle. Steering at the target alone, the paper's DWA
    # stops in front of it (its heading term is best standing there); with the global
    # planner's waypoint it drives round.
    planned = run_episode("table2", "laser", "realistic", "dwa", 0, steps_budget=600)
    assert planned["captures"] == 1 and planned["collisions"] == 0
    alone = run_episode("table2", "laser", "ideal", ("dwa", {"planner": False}), 0, 300)
    assert alone["captures"] == 0 and alone["collisions"] == 0
