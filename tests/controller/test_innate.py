"""Innate modules OA and TS, the resolver and the fixed blend, on synthetic scans."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from hsoc.controller import (
    MAX_TURN,
    Controller,
    FixedBlend,
    Observation,
    ObstacleAvoidance,
    Proposal,
    TargetSeeking,
    resolve,
)
from hsoc.controller.base import SameAngles
from hsoc.controller.baselines import PriorityArbitration
from hsoc.controller.cm import CoordinationModule
from hsoc.controller.fields import target_direction_field
from hsoc.controller.oa import TURN_MARGIN
from hsoc.controller.oa_geometry import ARC_LIMIT, arc_points, arc_touches, reversal_path

MAX_RANGE = 5.0
LASER = np.linspace(-math.pi / 2, math.pi / 2, 361).astype(np.float32)
IDEAL = np.linspace(-math.pi / 2, math.pi / 2, 50).astype(np.float32)
SONAR = np.radians([90.0, 30.0, 15.0, 0.0, -15.0, -30.0, -90.0]).astype(np.float32)
GEOMETRIES = {"laser": LASER, "ideal": IDEAL, "sonar": SONAR}

Segment = tuple[tuple[float, float], tuple[float, float]]


def cast(angles: np.ndarray, segments: list[Segment]) -> np.ndarray:
    """Ranges (N,) from the robot at the origin (heading +x) to the nearest segment per beam."""
    phi = angles.astype(np.float64)
    ux, uy = np.cos(phi), np.sin(phi)
    best = np.full(phi.shape, MAX_RANGE)
    for (x1, y1), (x2, y2) in segments:
        ex, ey = x2 - x1, y2 - y1
        den = ux * ey - uy * ex
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (x1 * ey - y1 * ex) / den  # along the beam
            s = (x1 * uy - y1 * ux) / den  # along the segment
        hit = (np.abs(den) > 1e-12) & (t > 0) & (s >= 0) & (s <= 1)
        best = np.where(hit & (t < best), t, best)
    return best.astype(np.float32)


def obs_of(
    angles: np.ndarray, segments: list[Segment], bearing: float | None = None
) -> Observation:
    return Observation(
        ranges=cast(angles, segments),
        angles=angles,
        max_range=MAX_RANGE,
        target_bearing=bearing,
        target_distance=None if bearing is None else 3.0,
    )


def wall_ahead(x: float, half: float = 3.0) -> Segment:
    return ((x, -half), (x, half))


def wall_left(y: float) -> Segment:
    return ((-1.0, y), (4.0, y))


def wall_right(y: float) -> Segment:
    return ((-1.0, -y), (4.0, -y))


def box(x0: float, y0: float, x1: float, y1: float) -> list[Segment]:
    return [((x0, y0), (x1, y0)), ((x1, y0), (x1, y1)), ((x1, y1), (x0, y1)), ((x0, y1), (x0, y0))]


@pytest.mark.parametrize("ctl", [ObstacleAvoidance(), TargetSeeking(), FixedBlend()])
def test_controllers_satisfy_the_contract(ctl: Controller) -> None:
    assert isinstance(ctl, Controller)
    act = ctl.step(obs_of(LASER, [wall_ahead(1.0)], bearing=0.3))
    assert abs(act.dhead) <= MAX_TURN
    assert act.vel > 0.0
    ctl.learn("collision")
    ctl.learn("capture")
    assert all(isinstance(v, float) for v in ctl.introspect().values())
    ctl.reset()


# -- OA ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("geom", GEOMETRIES)
def test_oa_goes_straight_with_nothing_in_reach(geom: str) -> None:
    oa = ObstacleAvoidance()
    p = oa.propose(obs_of(GEOMETRIES[geom], [wall_ahead(4.0)]))
    assert p == Proposal(0.0, 0.0)
    empty = Observation(np.full(7, MAX_RANGE, np.float32), SONAR, MAX_RANGE)
    assert oa.propose(empty) == Proposal(0.0, 0.0)


@pytest.mark.parametrize("geom", GEOMETRIES)
def test_oa_turns_away_from_obstacle_ahead_left_and_right(geom: str) -> None:
    angles = GEOMETRIES[geom]
    left = ObstacleAvoidance().propose(obs_of(angles, box(0.8, 0.0, 1.2, 0.8)))
    right = ObstacleAvoidance().propose(obs_of(angles, box(0.8, -0.8, 1.2, 0.0)))
    assert left.dhead < 0.0 < right.dhead
    assert left.strength == right.strength == 1.0


@pytest.mark.parametrize("geom", GEOMETRIES)
def test_oa_keeps_clear_of_a_wall_alongside(geom: str) -> None:
    angles = GEOMETRIES[geom]
    assert ObstacleAvoidance().propose(obs_of(angles, [wall_left(0.35)])).dhead < 0.0
    assert ObstacleAvoidance().propose(obs_of(angles, [wall_right(0.35)])).dhead > 0.0


@pytest.mark.parametrize("geom", GEOMETRIES)
def test_oa_turns_harder_when_closer(geom: str) -> None:
    angles = GEOMETRIES[geom]
    turns = [
        abs(ObstacleAvoidance().propose(obs_of(angles, [wall_ahead(x), wall_left(2.0)])).dhead)
        for x in (1.45, 1.3, 1.15, 0.6)
    ]
    assert turns[0] < turns[1] < turns[2] <= turns[3] == pytest.approx(MAX_TURN)


def test_oa_ignores_a_wall_beyond_reach_but_reports_it_in_reach() -> None:
    oa = ObstacleAvoidance()
    p = oa.propose(obs_of(LASER, [wall_left(1.0)]))  # in reach, not in the path
    assert p == Proposal(0.0, 1.0)


@pytest.mark.parametrize("geom", GEOMETRIES)
def test_oa_breaks_a_tie_to_the_freer_side(geom: str) -> None:
    angles = GEOMETRIES[geom]
    # a wall dead ahead: a left wall near makes the right freer, and vice versa
    to_right = ObstacleAvoidance().propose(obs_of(angles, [wall_ahead(0.9), wall_left(0.8)]))
    to_left = ObstacleAvoidance().propose(obs_of(angles, [wall_ahead(0.9), wall_right(0.8)]))
    assert to_right.dhead == pytest.approx(-MAX_TURN)
    assert to_left.dhead == pytest.approx(MAX_TURN)


def test_oa_symmetric_tie_is_deterministic_and_sticks() -> None:
    oa = ObstacleAvoidance()
    first = oa.propose(obs_of(LASER, [wall_ahead(0.9)])).dhead
    assert first != 0.0
    assert ObstacleAvoidance().propose(obs_of(LASER, [wall_ahead(0.9)])).dhead == first
    # slightly freer on the other side: it keeps turning the way it started (no dithering)
    other = wall_right(2.5) if first > 0 else wall_left(2.5)
    assert math.copysign(1.0, oa.propose(obs_of(LASER, [wall_ahead(0.9), other])).dhead) == (
        math.copysign(1.0, first)
    )
    # once the path is clear the commitment is gone
    oa.propose(obs_of(LASER, []))
    assert oa.introspect()["oa_side"] == 0.0


def test_oa_switches_side_when_the_other_is_clearly_freer() -> None:
    oa = ObstacleAvoidance()
    oa.propose(obs_of(LASER, [wall_ahead(0.9), wall_right(0.6)]))  # commits left
    p = oa.propose(obs_of(LASER, [wall_ahead(0.9), wall_left(0.5)]))  # now the left is blocked
    assert p.dhead < 0.0


def test_oa_ignores_beams_behind_and_unseen_readings() -> None:
    angles = np.radians(np.arange(-180.0, 180.0, 1.0)).astype(np.float32)
    ranges = np.full(angles.shape, MAX_RANGE, np.float32)
    ranges[np.abs(angles) > math.radians(120.0)] = 0.3  # a wall right behind
    ranges[::7] = np.nan
    assert ObstacleAvoidance().propose(Observation(ranges, angles, MAX_RANGE)) == Proposal(0.0, 0.0)
    behind = np.radians([180.0, 150.0, -150.0]).astype(np.float32)
    near = np.full(3, 0.2, np.float32)
    assert ObstacleAvoidance().propose(Observation(near, behind, MAX_RANGE)) == Proposal(0.0, 0.0)


@settings(max_examples=60, deadline=None)
@given(
    arrays(np.float32, 361, elements=st.floats(0.0, 6.0, width=32)),
    st.sampled_from(list(GEOMETRIES)),
)
def test_oa_output_is_bounded(ranges: np.ndarray, geom: str) -> None:
    angles = GEOMETRIES[geom]
    p = ObstacleAvoidance().propose(Observation(ranges[: angles.size], angles, MAX_RANGE))
    assert abs(p.dhead) <= MAX_TURN
    assert p.strength in (0.0, 1.0)


def test_oa_caches_geometry_but_follows_a_new_one() -> None:
    """A new array of the same angles (each scan decoded from the wire is one) keeps the
    geometry OA built; other angles get their own, and OA then decides as a fresh OA would."""
    oa = ObstacleAvoidance()
    oa.propose(obs_of(LASER, [wall_left(0.35)]))
    geom = oa._geom
    assert oa.propose(obs_of(LASER.copy(), [wall_left(0.35)])).dhead < 0.0
    assert oa._geom is geom
    for angles in (SONAR, LASER[::-1].copy(), LASER):
        obs = obs_of(angles, [wall_left(0.35), wall_ahead(0.9)])
        assert oa.propose(obs) == ObstacleAvoidance().propose(obs)
        assert oa._geom is not geom
        geom = oa._geom


def test_same_angles_knows_an_array_by_identity_then_by_its_bytes() -> None:
    same = SameAngles()
    assert not same(LASER)  # nothing remembered
    same.remember(LASER)
    assert same(LASER) and same(LASER.copy())
    moved = LASER.copy()
    moved[100] += np.float32(1e-6)
    assert not same(moved) and not same(SONAR) and not same(LASER[:-1].copy())
    assert not same(LASER.astype(np.float64))  # equal numbers, other bytes: a rebuild
    assert same(LASER)


@pytest.mark.parametrize("geom", GEOMETRIES)
def test_oa_reports_which_sides_it_could_turn_to_and_its_widest_beam_gap(geom: str) -> None:
    """``turnable()``: the turning disk of each side (without OA's margin) is empty -- a wall
    0.6 m to the left fills the left disk (centre 0.3 m to the left, radius 0.3 + body 0.25:
    it reaches 0.85 m to that side), not the right one; nothing in reach, both. ``beam_gap``:
    the widest angle between neighbouring beams ahead (what the turn guard of the CM reads)."""
    angles = GEOMETRIES[geom]
    oa = ObstacleAvoidance()
    assert oa.beam_gap == 0.0 and oa.turnable() == (True, True)  # before any scan
    oa.propose(obs_of(angles, [wall_left(0.6)]))
    assert oa.turnable() == (False, True)
    oa.propose(obs_of(angles, [wall_right(0.6)]))
    assert oa.turnable() == (True, False)
    oa.propose(obs_of(angles, [wall_right(1.2)]))  # in reach, outside the disk
    assert oa.turnable() == (True, True)
    oa.propose(obs_of(angles, []))
    assert oa.turnable() == (True, True)
    expected = {"laser": 0.5, "ideal": 180.0 / 49, "sonar": 60.0}[geom]
    assert math.degrees(oa.beam_gap) == pytest.approx(expected, rel=1e-5)


# -- TS ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("bearing", "expected"),
    [(0.0, 0.0), (0.1, 0.1), (-0.2, -0.2), (1.0, MAX_TURN), (-2.5, -MAX_TURN), (math.pi, MAX_TURN)],
)
def test_ts_turns_toward_the_target_clipped(bearing: float, expected: float) -> None:
    p = TargetSeeking().propose(obs_of(LASER, [], bearing=bearing))
    assert p.dhead == pytest.approx(expected, abs=1e-9)
    assert p.strength == 1.0


@pytest.mark.parametrize("bearing", [None, 0.0, 0.3, -2.9, math.pi])
def test_ts_proposes_the_same_from_its_direction_field(bearing: float | None) -> None:
    ts = TargetSeeking(n_direction=36)
    obs = obs_of(LASER, [], bearing=bearing)
    field = target_direction_field(bearing, 36)
    assert ts.propose_field(field) == ts.propose(obs)


def test_ts_ignores_obstacles_and_goes_straight_without_target() -> None:
    ts = TargetSeeking()
    assert ts.propose(obs_of(LASER, [wall_ahead(0.3)], bearing=0.05)).dhead == pytest.approx(0.05)
    assert ts.propose(obs_of(LASER, [wall_ahead(0.3)])) == Proposal(0.0, 0.0)
    assert ts.step(obs_of(LASER, [])).dhead == 0.0


# -- resolver and blend -----------------------------------------------------------------------


def test_resolve_weighted_mean_and_strength_gate() -> None:
    a, b = Proposal(0.2, 1.0), Proposal(-0.1, 1.0)
    assert resolve((a, b), (0.5, 0.5)) == pytest.approx(0.05)
    assert resolve((a, b), (3.0, 1.0)) == pytest.approx(0.125)
    assert resolve((Proposal(0.2, 0.0), b), (0.9, 0.1)) == pytest.approx(-0.1)
    assert resolve((Proposal(0.2, 0.0), Proposal(0.1, 0.0)), (1.0, 1.0)) == 0.0
    assert resolve((a, b), (0.0, 0.0)) == 0.0
    assert resolve((Proposal(9.0, 1.0),), (1.0,)) == MAX_TURN
    with pytest.raises(ValueError):
        resolve((a, b), (1.0,))


def test_blend_is_ts_in_open_space() -> None:
    act = FixedBlend().step(obs_of(LASER, [], bearing=0.1))
    assert act.dhead == pytest.approx(0.1)
    assert act.info["w_OA"] == 0.0 and act.info["w_TS"] == 0.5


def test_blend_averages_when_an_obstacle_is_in_reach() -> None:
    obs = obs_of(LASER, [wall_ahead(0.9), wall_left(0.8)], bearing=0.2)  # OA -15 deg, TS +0.2
    act = FixedBlend().step(obs)
    assert act.dhead == pytest.approx(0.5 * (-MAX_TURN + 0.2))
    assert FixedBlend(w_oa=1.0).step(obs).dhead == pytest.approx(-MAX_TURN)
    assert FixedBlend(w_oa=0.0).step(obs).dhead == pytest.approx(0.2)
    assert FixedBlend().step(obs_of(LASER, [wall_ahead(0.9), wall_left(0.8)])).dhead == (
        pytest.approx(-MAX_TURN)
    )
    with pytest.raises(ValueError):
        FixedBlend(w_oa=1.5)


def test_constant_speed_is_a_parameter() -> None:
    for ctl in (ObstacleAvoidance(speed=0.2), TargetSeeking(speed=0.2), FixedBlend(speed=0.2)):
        assert ctl.step(obs_of(SONAR, [wall_ahead(0.5)], bearing=1.0)).vel == 0.2


@pytest.mark.parametrize("geom", GEOMETRIES)
def test_oa_does_not_turn_into_something_beside_it(geom: str) -> None:
    # the left looks freer on average, but a post right beside it fills the left turning disk
    angles = GEOMETRIES[geom]
    scene = [wall_ahead(0.9), wall_right(1.2), *box(-0.1, 0.5, 0.1, 0.6)]
    assert ObstacleAvoidance().propose(obs_of(angles, scene)).dhead == pytest.approx(-MAX_TURN)
    without_post = [wall_ahead(0.9), wall_right(1.2)]
    assert ObstacleAvoidance().propose(obs_of(angles, without_post)).dhead == pytest.approx(
        MAX_TURN
    )


def diagonal_wall(distance: float, normal_deg: float) -> Segment:
    """A long wall ``distance`` from the robot, its normal ``normal_deg`` off the heading."""
    n = np.array([math.cos(math.radians(normal_deg)), math.sin(math.radians(normal_deg))])
    a, b = (
        distance * n + 3.0 * np.array([n[1], -n[0]]),
        distance * n - 3.0 * np.array([n[1], -n[0]]),
    )
    return ((float(a[0]), float(a[1])), (float(b[0]), float(b[1])))


@pytest.mark.parametrize("geom", GEOMETRIES)
def test_oa_arc_clearance_follows_the_body_along_its_turning_arc(geom: str) -> None:
    """``arc_clearance()``: how far the body (plus TURN_MARGIN) turns along its arc (radius
    0.3 m at 1 rad/s) before it touches a reading. A wall 0.6 m to the left: the left arc's
    centre reaches 0.3 m to the left after a quarter turn, so it touches just past 90 deg, and
    the right arc never does; a wall 0.5 m ahead meets both arcs once the centre is 0.2 m
    forward (sin 42 deg = 0.2 / 0.3), at the 50 deg step."""
    angles = GEOMETRIES[geom]
    oa = ObstacleAvoidance()
    assert oa.arc_clearance() == (ARC_LIMIT, ARC_LIMIT)  # before any scan
    oa.propose(obs_of(angles, [wall_left(0.6)]))
    left, right = (math.degrees(a) for a in oa.arc_clearance())
    assert 90.0 <= left <= 100.0 and right == 180.0
    oa.propose(obs_of(angles, [wall_right(0.6)]))
    left, right = (math.degrees(a) for a in oa.arc_clearance())
    assert left == 180.0 and 90.0 <= right <= 100.0
    oa.propose(obs_of(angles, [wall_ahead(0.5)]))
    assert [round(math.degrees(a)) for a in oa.arc_clearance()] == [50, 50]
    oa.propose(obs_of(angles, []))
    assert oa.arc_clearance() == (ARC_LIMIT, ARC_LIMIT)


@pytest.mark.parametrize("geom", GEOMETRIES)
def test_oa_with_arc_sides_leaves_a_committed_turn_its_arc_would_not_clear(geom: str) -> None:
    """Committed to the right, a wall closing in ahead-right and a post 0.8 m to the left: both
    turning disks hold a reading, so the disk rule keeps turning right, into the wall (its arc
    touches it after 70 deg). With ``arc_sides`` (the default) OA sees that the left arc clears
    at least 130 deg, and turns left; off, it turns right as the disk rule alone did."""
    angles = GEOMETRIES[geom]
    scene = [diagonal_wall(0.6, -37.0), ((-0.05, 0.8), (0.05, 0.8))]
    commit = [wall_ahead(0.9), wall_left(0.8)]  # a first scan that commits OA to the right
    plain, arc = ObstacleAvoidance(arc_sides=False), ObstacleAvoidance()
    for oa in (plain, arc):
        assert oa.propose(obs_of(angles, commit)).dhead == pytest.approx(-MAX_TURN)
    assert plain.propose(obs_of(angles, scene)).dhead == pytest.approx(-MAX_TURN)
    assert plain.turnable() == (False, False)
    assert arc.propose(obs_of(angles, scene)).dhead == pytest.approx(MAX_TURN)
    left, right = (math.degrees(a) for a in arc.arc_clearance())
    assert right == pytest.approx(70.0) and left >= 130.0
    # uncommitted, a side whose arc clears ARC_SWITCH more than the other's is taken at once
    fresh = ObstacleAvoidance()
    assert fresh.propose(obs_of(angles, [diagonal_wall(0.6, -37.0)])).dhead > 0.0


@pytest.mark.parametrize("geom", GEOMETRIES)
def test_arc_short_sets_how_short_a_committed_sides_arc_must_be_to_be_left(geom: str) -> None:
    """Committed to the right, a wall 0.6 m to the right and another 0.9 m ahead, a post
    0.85 m to the left: both turning disks (with the margin) hold a reading, the right arc
    touches the wall after 90-100 deg, the left one clears 40 deg more. With ``arc_short`` at
    its default 90 deg that side is not short and OA keeps turning right, the long way round;
    at 120 deg it is, and OA turns left. 0: a committed side is never left for its arc."""
    angles = GEOMETRIES[geom]
    commit = [wall_ahead(0.9), wall_left(0.8)]  # a first scan that commits OA to the right
    scene = [wall_ahead(0.9), wall_right(0.6), ((-0.05, 0.85), (0.05, 0.85))]
    turns = {}
    for deg in (0.0, 90.0, 120.0):
        oa = ObstacleAvoidance(arc_short=math.radians(deg))
        assert oa.propose(obs_of(angles, commit)).dhead == pytest.approx(-MAX_TURN)
        turns[deg] = oa.propose(obs_of(angles, scene)).dhead
        left, right = (math.degrees(a) for a in oa.arc_clearance())
        assert 90.0 <= right < 120.0 and left >= right + 40.0
    assert turns == {0.0: -MAX_TURN, 90.0: -MAX_TURN, 120.0: pytest.approx(MAX_TURN)}
    with pytest.raises(ValueError, match="arc_short"):
        ObstacleAvoidance(arc_short=4.0)


def test_a_reversal_path_first_goes_on_turning_the_way_it_leaves() -> None:
    """A Pioneer turning right at 6 deg a cycle, whose rate changes by 2 deg a cycle per cycle,
    asked to turn left: the rate ramps -4, -2, 0, +2, ... so the body turns 6 deg further
    right first, then comes back and turns half round to the left, driving 3 cm a cycle all
    along. With a rate that changes at once it is the plain arc: a circle through the robot,
    tangent to its heading, of radius step / (2 sin(turn / 2))."""
    six, two = math.radians(6.0), math.radians(2.0)
    x, y, turned = reversal_path(-six, 0.03, two, +1, six)
    assert math.degrees(turned.min()) == pytest.approx(-6.0)
    assert list(np.round(np.degrees(turned[:5]), 6)) == [-4.0, -6.0, -6.0, -4.0, 0.0]
    assert turned[-1] >= ARC_LIMIT > turned[-2]
    assert np.allclose(np.hypot(np.diff(x), np.diff(y)), 0.03)
    assert y[3] < 0.0 < x[3]  # still to the right of where it started, and ahead
    xr, yr, tr = reversal_path(-six, 0.03, math.pi, +1, six)  # reverses at once
    assert np.allclose(np.degrees(tr), 6.0 * np.arange(1, tr.size + 1))
    radius = 0.03 / (2.0 * math.sin(six / 2.0))
    assert np.allclose(np.hypot(xr, yr - radius), radius)
    # the right way round is the mirror image
    xm, ym, tm = reversal_path(six, 0.03, two, -1, six)
    assert np.allclose(xm, x) and np.allclose(ym, -y) and np.allclose(tm, turned)


def turning(
    angles: np.ndarray, rates_deg: list[float], **kw: object
) -> tuple[ObstacleAvoidance, tuple[float, float, float]]:
    """An OA fed one scan that commits it to the right (a wall 1.2 m ahead, another 0.8 m to
    the left) on each pose of a robot driving 3 cm a cycle and turning ``rates_deg`` a cycle;
    returns it and the pose it has reached."""
    oa = ObstacleAvoidance(memory_cycles=0, **kw)  # type: ignore[arg-type]
    commit = [wall_ahead(1.2), wall_left(0.8)]
    x = y = th = 0.0
    for rate in rates_deg:
        assert oa.propose(replace(obs_of(angles, commit), pose=(x, y, th))).dhead < 0.0
        th += math.radians(rate)
        x, y = x + 0.03 * math.cos(th), y + 0.03 * math.sin(th)
    return oa, (x, y, th)


PIONEER_TURN = [0.0, -2.0, -4.0, -6.0, -6.0, -6.0]  # spinning up to the right, 2 deg/cycle^2
IDEAL_TURN = [0.0, -15.0, -15.0, -15.0, -15.0]  # the paper's robot: 15 deg at once


@pytest.mark.parametrize("geom", GEOMETRIES)
def test_the_reversal_test_keeps_a_turn_the_robot_could_not_reverse_in_time(geom: str) -> None:
    """Committed to the right and turning that way at 6 deg a cycle, a wall 0.7 m ahead and
    another 0.5 m to the right: the right arc touches after 60-90 deg (short), the left one
    from a standstill clears the half turn, so the arc test alone turns left. Followed from
    the reversal the turning robot must make first, the left arc touches after 60 deg or
    less, sooner than the right one followed from the turn it is making: OA keeps turning
    right (``reversals_kept``). With ``reversal=False``, or a robot seen to change its turn at
    once (the ideal model), OA turns left as before; without a pose it cannot measure the
    motion and turns left too. The sonars' beams are too far apart for the test
    (REVERSAL_GAP): with them OA turns left, as the arc test alone does."""
    angles = GEOMETRIES[geom]
    dense = geom != "sonar"
    scene = [wall_ahead(0.7), wall_right(0.5)]
    turns = {}
    for name, rates, kw in (
        ("reversal", PIONEER_TURN, {}),
        ("off", PIONEER_TURN, {"reversal": False}),
        ("ideal", IDEAL_TURN, {}),
    ):
        oa, pose = turning(angles, rates, **kw)
        turns[name] = oa.propose(replace(obs_of(angles, scene), pose=pose)).dhead
        left, right = (math.degrees(a) for a in oa.arc_clearance())
        assert left == 180.0 and 60.0 <= right <= 90.0
        if name == "reversal" and dense:
            assert oa.reversals_kept == 1
            there, kept = oa.reversal_arc(+1), oa.reversal_arc(-1)
            assert there is not None and kept is not None
            assert math.degrees(there) <= 60.0 and there < kept
        else:
            assert oa.reversals_kept == 0
    assert turns == {
        "reversal": pytest.approx(-MAX_TURN if dense else MAX_TURN),
        "off": pytest.approx(MAX_TURN),
        "ideal": pytest.approx(MAX_TURN),
    }
    poseless, _ = turning(angles, PIONEER_TURN)
    assert poseless.propose(obs_of(angles, scene)).dhead == pytest.approx(MAX_TURN)
    assert poseless.reversal_arc(+1) is None and poseless.reversals_kept == 0


def test_the_reversal_test_forgets_the_motion_at_a_pose_jump_and_on_reset() -> None:
    """A pose that jumps (a SETO, a reconnected robot) is a new odometry frame, not a turn:
    the motion is unknown again, and so is it after ``reset``."""
    oa, (x, y, th) = turning(LASER, PIONEER_TURN)
    scene = [wall_ahead(0.7), wall_right(0.5)]
    oa.propose(replace(obs_of(LASER, scene), pose=(x + 2.0, y, th)))
    assert oa.reversal_arc(+1) is None
    oa, _ = turning(LASER, PIONEER_TURN)
    oa.reset()
    oa.propose(obs_of(LASER, scene))
    assert oa.reversal_arc(+1) is None


def random_scans(angles: np.ndarray, n: int, seed: int) -> list[np.ndarray]:
    """``n`` scans of ``angles``: nothing within ``MAX_RANGE`` but up to three objects at random,
    each a run of neighbouring beams at one distance (0.1 to 1.5 m, up to a little beyond the
    turning arcs' reach) with a little noise: every kind of arc the test sees."""
    rng = np.random.default_rng(seed)
    scans = []
    for _ in range(n):
        r = np.full(angles.size, 2.0 * MAX_RANGE)
        for _ in range(rng.integers(0, 4)):
            start = rng.integers(0, angles.size)
            stop = start + rng.integers(1, max(2, angles.size // 3))
            r[start:stop] = rng.uniform(0.1, 1.5) + rng.normal(0.0, 0.02, r[start:stop].size)
        scans.append(r.astype(np.float32))
    return scans


@pytest.mark.parametrize("geom", GEOMETRIES)
def test_the_tabulated_arc_test_gives_the_stepped_test_exactly(geom: str) -> None:
    """``arc_clearance()`` reads a table built once per beam geometry; on random scans it says
    what following every arc point against every reading's sector (``arc_touches``) says."""
    angles = GEOMETRIES[geom]
    oa = ObstacleAvoidance()
    turned, x, y = arc_points(oa.turn_radius)
    touch = oa.robot_radius + TURN_MARGIN
    seen = set()
    for r in random_scans(angles, 400, seed=7):
        oa.propose(Observation(ranges=r, angles=angles, max_range=MAX_RANGE))
        got = oa.arc_clearance()
        seen.add(got)
        if oa._last is None:
            assert got == (ARC_LIMIT, ARC_LIMIT)
            continue
        d, g = oa._last
        hit = arc_touches(x[:, :, None], y[:, :, None], g.lo, g.hi, d, touch).any(axis=2)
        want = tuple(float(turned[h.argmax()]) if h.any() else ARC_LIMIT for h in hit)
        assert got == want
    assert len(seen) >= 10  # the scans reach many different arcs, not only "touch at once"


@pytest.mark.parametrize("geom", GEOMETRIES)
def test_a_side_whose_turning_disk_is_empty_clears_its_whole_arc(geom: str) -> None:
    """What lets OA skip the arc test: the arc's points lie ``turn_radius`` from the turning
    centre, so a reading that touches one lies inside the turning disk with the margin."""
    angles = GEOMETRIES[geom]
    oa = ObstacleAvoidance()
    empty = 0
    for r in random_scans(angles, 400, seed=8):
        oa.propose(Observation(ranges=r, angles=angles, max_range=MAX_RANGE))
        if oa._last is None:
            continue
        rooms = oa._rooms(*oa._last)
        for room, arc in zip(rooms, oa.arc_clearance(), strict=True):
            if room > oa._disk2:
                empty += 1
                assert arc == ARC_LIMIT
    assert empty >= 50


def test_the_arc_rule_reaches_oa_through_every_controller_built_on_it() -> None:
    """On by default in OA and in every controller built on it, so the baselines and the CM
    share one innate OA; each can turn it off, set its ``arc_short`` (in degrees) or turn its
    reversal test off."""
    assert ObstacleAvoidance().arc_sides
    assert not ObstacleAvoidance(arc_sides=False).arc_sides
    for make in (FixedBlend, PriorityArbitration, CoordinationModule.from_flat):
        assert make().oa.arc_sides
        assert not make(oa_arc_sides=False).oa.arc_sides
        assert make().oa.arc_short == pytest.approx(ObstacleAvoidance().arc_short)
        assert make().oa.arc_short == pytest.approx(math.radians(100.0))  # since 2026-12-22
        assert make(oa_arc_short=90.0).oa.arc_short == pytest.approx(math.radians(90.0))
        assert make().oa.reversal and not make(oa_reversal=False).oa.reversal
    with pytest.raises(ValueError, match="oa_arc_short"):
        CoordinationModule.from_flat(oa_arc_short=200.0)


# -- the scan memory ----------------------------------------------------------------------------


def post_scan(
    angles: np.ndarray, pose: tuple[float, float, float], post: tuple[float, float]
) -> Observation:
    """What ``angles``' thin rays see of a post at ``post`` (world frame) from ``pose``: the
    reading of the ray that passes within 1 cm of it, nothing (MAX_RANGE) on every other."""
    x, y, th = pose
    dx, dy = post[0] - x, post[1] - y
    dist, bearing = math.hypot(dx, dy), math.atan2(dy, dx) - th
    phi = angles.astype(np.float64)
    hit = np.abs(dist * np.sin(phi - bearing)) < 0.01
    ranges = np.where(hit & (np.cos(phi - bearing) > 0.0), dist, MAX_RANGE).astype(np.float32)
    return Observation(ranges=ranges, angles=angles, max_range=MAX_RANGE, pose=pose)


START = (1.0, -2.0, 0.4)  # anywhere in the odometry frame
C, S = math.cos(START[2]), math.sin(START[2])
POST = (START[0] + 0.6 * C, START[1] + 0.6 * S)  # 0.6 m straight ahead: in the 0 deg ray
#: a cycle later, 3 cm on and 5.7 deg to the left: the post between the 0 and -15 deg rays
TURNED = (START[0] + 0.03 * C, START[1] + 0.03 * S, START[2] + 0.1)


def test_the_scan_memory_folds_a_post_the_rays_lost_into_the_beam_that_now_holds_it() -> None:
    oa = ObstacleAvoidance()
    first = post_scan(SONAR, START, POST)
    assert first.ranges[3] == pytest.approx(0.6)
    oa.perceive(first)
    lost = post_scan(SONAR, TURNED, POST)
    assert (lost.ranges == MAX_RANGE).all()  # between the 0 and -15 deg rays: unseen
    seen = oa.perceive(lost)
    dist = math.hypot(POST[0] - TURNED[0], POST[1] - TURNED[1])
    # the 0 deg beam's sector (-7.5..7.5 deg) holds it, at -5.7 deg: that reading only
    assert seen.ranges[3] == pytest.approx(dist, abs=1e-6)
    assert np.array_equal(np.delete(seen.ranges, 3), np.delete(lost.ranges, 3))
    assert lost.ranges[3] == MAX_RANGE and seen.pose == lost.pose  # the input is not changed
    assert oa.memory.folded == 1
    oa.propose(seen)
    assert oa.last_free < oa.reach and oa.last_dhead != 0.0  # blocked: OA turns
    fresh = ObstacleAvoidance()
    fresh.propose(lost)
    assert not fresh.last_in_reach  # without the memory the path looks free


def test_the_scan_memory_folds_into_the_front_beams_of_a_ring_with_beams_behind() -> None:
    ring = np.concatenate((np.float32([math.pi, -2.5]), SONAR)).astype(np.float32)
    oa = ObstacleAvoidance()
    oa.perceive(post_scan(ring, START, POST))
    lost = post_scan(ring, TURNED, POST)
    seen = oa.perceive(lost)
    assert seen.ranges[5] < MAX_RANGE  # the 0 deg beam, after the two behind
    assert np.array_equal(np.delete(seen.ranges, 5), np.delete(lost.ranges, 5))


def test_a_ray_looking_at_a_remembered_point_and_reading_past_it_forgets_it() -> None:
    oa = ObstacleAvoidance()
    oa.perceive(post_scan(SONAR, START, POST))
    # the post is gone: the 0 deg ray, which would see it, reads nothing
    gone = Observation(
        ranges=np.full(SONAR.size, MAX_RANGE, np.float32),
        angles=SONAR,
        max_range=MAX_RANGE,
        pose=(START[0] + 0.03 * C, START[1] + 0.03 * S, START[2]),
    )
    assert oa.perceive(gone) is gone


def test_the_scan_memory_forgets_a_point_cycles_after_it_was_last_seen() -> None:
    oa = ObstacleAvoidance(memory_cycles=2)
    oa.perceive(post_scan(SONAR, START, POST))
    lost = post_scan(SONAR, TURNED, POST)
    assert oa.perceive(lost) is not lost  # 1 cycle later
    assert oa.perceive(lost) is not lost  # 2: a folded reading is not remembered again
    assert oa.perceive(lost) is lost  # 3: forgotten
    oa.perceive(post_scan(SONAR, START, POST))
    oa.reset()
    assert oa.perceive(lost) is lost  # reset forgets too


def test_a_jump_of_the_pose_is_a_new_odometry_frame_and_starts_the_memory_again() -> None:
    """0.45 m back in one cycle is still read as motion (the post then stands 1.05 m ahead),
    0.55 m is not (a SETO, a reconnected robot): nothing remembered is carried over."""
    nothing = Observation(np.full(SONAR.size, MAX_RANGE, np.float32), SONAR, MAX_RANGE)
    for back, folded in ((0.45, True), (0.55, False)):
        oa = ObstacleAvoidance()
        oa.perceive(post_scan(SONAR, START, POST))
        obs = replace(nothing, pose=(START[0] - back * C, START[1] - back * S, START[2] + 0.1))
        assert (oa.perceive(obs) is not obs) is folded, back


def test_the_scan_memory_keeps_only_the_path_and_leaves_the_laser_and_poseless_scans() -> None:
    far = (2.5, 0.0)  # beyond MEMORY_AHEAD
    # in the 30 deg ray, 0.7 m to the left: beyond the corridor and the push band
    beside = (1.4 * math.cos(math.radians(30.0)), 0.7)
    near = (0.6, 0.0)  # in the path: remembered (the check that the two above mean something)
    for post, kept in ((far, False), (beside, False), (near, True)):
        oa = ObstacleAvoidance()
        first = post_scan(SONAR, (0.0, 0.0, 0.0), post)
        assert (first.ranges < MAX_RANGE).any(), post  # a ray sees it
        oa.perceive(first)
        # then 5 deg, or 5.7, off the ray that saw it, inside that ray's sector
        lost = post_scan(SONAR, (0.0, 0.0, math.radians(5.0) if post is beside else 0.1), post)
        assert (lost.ranges == MAX_RANGE).all(), post
        assert (oa.perceive(lost) is not lost) is kept, post
    laser = ObstacleAvoidance()
    laser.perceive(post_scan(LASER, START, POST))
    lost = post_scan(LASER, TURNED, POST)
    assert laser.perceive(lost) is lost  # 0.5 deg apart: the laser sees what is there
    poseless = ObstacleAvoidance()
    poseless.perceive(post_scan(SONAR, START, POST))
    blind = Observation(ranges=lost.ranges[:0], angles=SONAR[:0], max_range=MAX_RANGE)
    assert poseless.perceive(blind) is blind
    off = ObstacleAvoidance(memory_cycles=0)
    off.perceive(post_scan(SONAR, START, POST))
    sonar_lost = post_scan(SONAR, TURNED, POST)
    assert off.perceive(sonar_lost) is sonar_lost
    with pytest.raises(ValueError, match="memory"):
        ObstacleAvoidance(memory_cycles=-1)


@pytest.mark.parametrize("memory", [0, 5])
def test_every_controller_built_on_oa_reads_the_scan_through_its_memory(memory: int) -> None:
    """The CM, priority and the blend fold the memory in once per cycle and hand the result to
    OA (and the CM's fields); ``oa_memory=0`` turns it off."""
    first = post_scan(SONAR, START, POST)
    lost = post_scan(SONAR, TURNED, POST)
    ctls = [
        CoordinationModule.from_flat(oa_memory=memory),
        PriorityArbitration(oa_memory=memory),
        FixedBlend(oa_memory=memory),
    ]
    for ctl in ctls:
        assert ctl.oa.memory.cycles == memory
        ctl.step(first)
        ctl.step(lost)
        assert (ctl.oa.last_free < ctl.oa.reach) is (memory > 0), ctl.name
    oa = ObstacleAvoidance(memory_cycles=memory)
    oa.step(first)
    oa.step(lost)
    assert (oa.last_free < oa.reach) is (memory > 0)
