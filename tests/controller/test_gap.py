"""Gap seeking and the speed limiter: the open heading nearest the target, and the cap."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hsoc.controller.base import MAX_TURN, Observation
from hsoc.controller.gap import GapSeeking
from hsoc.controller.limiter import SpeedLimiter
from hsoc.controller.ramp import Ramp
from hsoc.controller.ts import TargetSeeking

LASER = np.radians(np.linspace(-90.0, 90.0, 361))


def wall_scan(x: float, gap: tuple[float, float] | None) -> np.ndarray:
    """A laser scan of a wall across the way at ``x`` m, open where ``gap`` = (y_lo, y_hi)."""
    with np.errstate(divide="ignore"):
        r = np.where(np.cos(LASER) > 1e-6, x / np.cos(LASER), np.inf)
    y = r * np.sin(LASER)
    r = np.where(r > 8.0, 8.0, r)
    if gap is not None:
        r = np.where((y > gap[0]) & (y < gap[1]), 8.0, r)
    return r.astype(np.float32)


def obs(ranges: np.ndarray, bearing: float = 0.0, distance: float = 5.0) -> Observation:
    return Observation(
        ranges=ranges,
        angles=LASER,
        max_range=8.0,
        target_bearing=bearing,
        target_distance=distance,
        pose=(0.0, 0.0, 0.0),
    )


def test_with_nothing_in_the_way_it_turns_as_ts_does() -> None:
    gap, ts = GapSeeking(), TargetSeeking()
    for bearing in (-1.0, -0.1, 0.0, 0.2, 1.2):
        o = obs(np.full(361, 8.0, np.float32), bearing)
        assert gap.propose(o).dhead == pytest.approx(ts.propose(o).dhead, abs=math.radians(1.01))
    assert gap.propose(Observation(np.full(361, 8.0, np.float32), LASER, 8.0)).strength == 0.0


def test_it_heads_for_the_gap_in_a_wall_where_ts_heads_into_the_wall() -> None:
    """A wall 1 m ahead, open from 0.4 to 1.2 m to the left, the target straight ahead: TS
    turns not at all, gap seeking turns left, to a heading whose corridor (the body's 0.5 m)
    passes through the opening."""
    o = obs(wall_scan(1.0, (0.4, 1.2)))
    gap = GapSeeking()
    p = gap.propose(o)
    assert TargetSeeking().propose(o).dhead == 0.0
    assert p.dhead == pytest.approx(MAX_TURN) and p.strength == 1.0
    assert gap.last_heading is not None
    assert math.radians(25.0) < gap.last_heading < math.radians(55.0)
    free = gap.free_distances(o)
    ahead = int(np.argmin(np.abs(gap._headings)))
    assert free[ahead] < 1.0  # straight on is shut by the wall
    chosen = int(np.argmin(np.abs(gap._headings - gap.last_heading)))
    assert free[chosen] == pytest.approx(gap.lookahead)  # the chosen corridor is open


def test_a_gap_narrower_than_the_body_is_not_taken() -> None:
    """An opening of 0.4 m (the body is 0.5 m wide) is shut: the open heading nearest the
    target then runs along the wall (either way: the wall is symmetric), not through the
    opening."""
    gap = GapSeeking()
    o = obs(wall_scan(1.0, (0.3, 0.7)))
    gap.propose(o)
    assert gap.last_heading is not None
    assert abs(gap.last_heading) >= math.radians(59.9)  # along the wall, either way
    through = np.abs(gap._headings - math.atan2(0.5, 1.0)) < math.radians(10.0)
    assert (gap.free_distances(o)[through] < 1.0).all()


def test_bad_parameters_are_refused() -> None:
    for kw in ({"lookahead": 0.0}, {"margin": -0.1}, {"step": 0.0}, {"step": 45.0}):
        with pytest.raises(ValueError):
            GapSeeking(**kw)  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        SpeedLimiter(slow_distance=0.3, stop_distance=0.4)
    with pytest.raises(ValueError):
        Ramp(seek="bug")


def test_the_limiter_caps_by_the_free_distance() -> None:
    lim = SpeedLimiter(slow_distance=1.0, stop_distance=0.35, slow_speed=0.05)
    assert lim(0.3, math.inf) == 0.3
    assert lim(0.3, 1.0) == 0.3
    assert lim(0.3, 0.35) == pytest.approx(0.05)
    assert lim(0.3, 0.675) == pytest.approx(0.175)  # half-way: half-way between the speeds
    assert lim(0.3, 2.0, stall=True) == pytest.approx(0.05)
    assert lim(0.02, 0.1) == 0.02  # it never raises a speed


def test_the_cm_and_ramp_take_the_parts_by_name() -> None:
    from hsoc.controller.cm import CoordinationModule

    o = obs(wall_scan(1.0, (0.4, 1.2)))
    for ctl in (Ramp(), CoordinationModule()):  # both by default
        act = ctl.step(o)
        assert act.info["dhead_ts"] == pytest.approx(MAX_TURN)
        ctl.reset()
        slowed = ctl.step(obs(wall_scan(0.8, (0.4, 1.2))))
        assert slowed.vel < 0.3  # the wall 0.8 m ahead is inside the limiter's slow distance
    plain = CoordinationModule(without=["gap", "limiter"])
    assert plain.gap is None and plain.step(o).vel == 0.3


def _free_numpy(gap: GapSeeking, pts: np.ndarray) -> np.ndarray:
    """The numpy expression ``kernels.corridor_free`` replaces."""
    w, reach = gap.robot_radius + gap.margin, gap.lookahead
    px, py = pts[:, 0][None, :], pts[:, 1][None, :]
    c, s = gap._cos[:, None], gap._sin[:, None]
    along = px * c + py * s
    lat = py * c - px * s
    inside = (np.abs(lat) < w) & (along > -w)
    entry = along - np.sqrt(np.maximum(w * w - lat * lat, 0.0))
    entry = np.where(inside, np.maximum(entry, 0.0), np.inf)
    return np.minimum(reach, entry.min(axis=1))


def test_the_compiled_corridor_and_the_dense_points_are_the_numpy_ones_bit_for_bit() -> None:
    from hsoc.controller.scanpoints import scan_points

    rng = np.random.default_rng(3)
    gap = GapSeeking()
    for _ in range(50):
        ranges = rng.uniform(0.2, 9.0, 361).astype(np.float32)
        ranges[rng.random(361) < 0.1] = 8.0  # nothing seen
        o = obs(ranges)
        reach = gap.lookahead + gap.robot_radius
        ours, full = gap.points(o), scan_points(o.ranges, o.angles, o.max_range)
        ours = ours[np.hypot(ours[:, 0], ours[:, 1]) < reach]
        near = full[np.hypot(full[:, 0], full[:, 1]) < reach]
        # within reach a laser beam's arc is under a point's spacing: one point each, the same
        assert np.sort(ours, axis=0).tobytes() == np.sort(near, axis=0).tobytes()
        assert gap.free_distances(o).tobytes() == _free_numpy(gap, near).tobytes()
    sonar = np.radians([-90.0, -30.0, -15.0, 0.0, 15.0, 30.0, 90.0])
    o = Observation(np.full(7, 1.0, np.float32), sonar, 5.0, 0.0, 3.0)
    assert gap.points(o).shape[0] > 7  # a sparse ranger's readings spread over their arcs
