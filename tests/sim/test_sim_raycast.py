"""Ray casting and the rangers: exact readings on known geometry, the fast caster equal to the
brute-force reference on random worlds, and the realistic error models within their bounds."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from hsoc.protocol import Cmd, Command
from hsoc.server.sim import Simulator, World
from hsoc.server.sim.rangers import (
    LASER_ERROR_MAX,
    LASER_MAX_RANGE,
    SONAR_MAX_RANGE,
    LaserRanger,
    SonarRanger,
    make_ranger,
)
from hsoc.server.sim.raycast import cast, cast_brute, cast_compiled, prepare_beams, prepare_segments

LASER = prepare_beams(np.radians(np.linspace(-90.0, 90.0, 361)))


def room(
    *obstacles: tuple[tuple[float, float], ...], size: tuple[float, float] = (10.0, 10.0)
) -> World:
    return World("t", size, (1.0, 1.0, 0.0), 0.25, tuple(obstacles), ((size[0] - 0.5, 0.5),), 0.3)


def box(cx: float, cy: float, w: float, h: float) -> tuple[tuple[float, float], ...]:
    return (
        (cx - w / 2, cy - h / 2),
        (cx + w / 2, cy - h / 2),
        (cx + w / 2, cy + h / 2),
        (cx - w / 2, cy + h / 2),
    )


# ---------------------------------------------------------------- known geometry


def test_walls_at_known_distances() -> None:
    segs = prepare_segments(room().segments)
    r, hit = cast((2.0, 5.0, 0.0), LASER, segs, LASER_MAX_RANGE)
    assert hit is not None
    assert r[180] == pytest.approx(8.0, abs=1e-12)  # straight ahead: the wall x = 10
    assert r[0] == pytest.approx(5.0, abs=1e-12)  # -90 deg: the wall y = 0
    assert r[360] == pytest.approx(5.0, abs=1e-12)  # +90 deg: the wall y = 10
    assert r[270] == pytest.approx(5.0 * math.sqrt(2), abs=1e-12)  # +45 deg: the top wall first
    assert np.all(hit >= 0)


def test_heading_rotates_the_fan() -> None:
    segs = prepare_segments(room().segments)
    r, _ = cast((2.0, 5.0, math.pi / 2), LASER, segs, LASER_MAX_RANGE)
    assert r[180] == pytest.approx(5.0, abs=1e-12)  # facing +y
    assert r[0] == pytest.approx(8.0, abs=1e-12)  # -90 deg is now +x
    assert r[360] == pytest.approx(2.0, abs=1e-12)


def test_obstacle_face_and_max_range() -> None:
    w = room(box(6.0, 5.0, 1.0, 2.0))
    segs = prepare_segments(w.segments)
    r, hit = cast((2.0, 5.0, 0.0), LASER, segs, LASER_MAX_RANGE)
    assert r[180] == pytest.approx(3.5, abs=1e-12)
    assert hit is not None and w.owner[hit[180]] == 0
    short, short_hit = cast((2.0, 5.0, 0.0), LASER, segs, 3.0)
    assert (
        short[180] == 3.0 and short_hit is not None and short_hit[180] == -1
    )  # nothing within 3 m


def test_simulated_laser_reads_from_the_robot_centre() -> None:
    sim = Simulator(room(box(6.0, 5.0, 1.0, 2.0)), ranger="laser", model="ideal")
    sim.apply(Command(Cmd.SIM_SET_POSE, (2.0, 5.0, 0.0)))
    scan = sim.step().scans[0]
    assert (
        scan.device == "laser" and scan.ranges.dtype == np.float32 and scan.ranges.shape == (361,)
    )
    assert scan.angles[0] == pytest.approx(-math.pi / 2) and scan.angles[-1] == pytest.approx(
        math.pi / 2
    )
    assert scan.ranges[180] == pytest.approx(3.5, abs=1e-6)
    assert scan.max_range == LASER_MAX_RANGE


def test_ideal_ranger_geometry() -> None:
    sim = Simulator(room(), ranger="ideal", ideal_beams=50)
    scan = sim.reset().scans[0]
    assert scan.device == "ideal" and scan.ranges.shape == (50,)
    assert np.allclose(np.degrees(scan.angles), np.linspace(-90, 90, 50), atol=1e-4)
    with pytest.raises(ValueError, match="ideal_beams"):
        make_ranger("ideal", "ideal", 0)


def test_sonar_angles_sorted_and_ideal_exact() -> None:
    sim = Simulator(room(), ranger="sonar", model="ideal")
    sim.apply(Command(Cmd.SIM_SET_POSE, (7.0, 3.0, 0.0)))  # 3 m from the right and lower walls
    scan = sim.step().scans[0]
    assert np.allclose(np.degrees(scan.angles), [-90, -30, -15, 0, 15, 30, 90], atol=1e-4)
    assert scan.max_range == SONAR_MAX_RANGE
    c15, c30 = 3 / math.cos(math.radians(15)), 3 / math.cos(math.radians(30))
    expected = [3.0, c30, c15, 3.0, c15, c30, SONAR_MAX_RANGE]  # +90: the top wall is 7 m away
    np.testing.assert_allclose(scan.ranges, expected, atol=1e-5)


# ---------------------------------------------------------------- fast == brute force


@st.composite
def scenes(draw: st.DrawFn) -> tuple[World, tuple[float, float, float]]:
    """A room with random rotated rectangles and triangles, and a pose outside all of them."""
    size = (draw(st.floats(4.0, 20.0)), draw(st.floats(4.0, 20.0)))
    polys = []
    for _ in range(draw(st.integers(0, 12))):
        cx = draw(st.floats(0.0, size[0]))
        cy = draw(st.floats(0.0, size[1]))
        if draw(st.booleans()):
            w, h = draw(st.floats(0.05, 3.0)), draw(st.floats(0.05, 3.0))
            a = draw(st.floats(-math.pi, math.pi))
            c, s = math.cos(a), math.sin(a)
            corners = [(-w / 2, -h / 2), (w / 2, -h / 2), (w / 2, h / 2), (-w / 2, h / 2)]
            polys.append(tuple((cx + c * x - s * y, cy + s * x + c * y) for x, y in corners))
        else:
            pts = [(cx + draw(st.floats(-2, 2)), cy + draw(st.floats(-2, 2))) for _ in range(2)]
            tri = ((cx, cy), *pts)
            area = (tri[1][0] - cx) * (tri[2][1] - cy) - (tri[2][0] - cx) * (tri[1][1] - cy)
            assume(abs(area) > 1e-3)
            polys.append(tri)
    world = World("h", size, (0.5, 0.5, 0.0), 0.25, tuple(polys), (), 0.3)
    x = draw(st.floats(0.01, size[0] - 0.01))
    y = draw(st.floats(0.01, size[1] - 0.01))
    th = draw(st.floats(-4 * math.pi, 4 * math.pi))
    # the caster's contract: the origin is not inside (or on) an obstacle
    assume(world.free(np.array([[x, y]]), 1e-6)[0])
    return world, (x, y, th)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(
    scene=scenes(),
    full_circle=st.booleans(),
    max_range=st.sampled_from([5.0, 50.0]),
    compiled=st.booleans(),
)
def test_fast_casters_equal_brute_force(
    scene: tuple[World, tuple[float, float, float]],
    full_circle: bool,
    max_range: float,
    compiled: bool,
) -> None:
    world, pose = scene
    # the full circle exercises spans that wrap round +-pi
    beams = prepare_beams(np.linspace(-math.pi, math.pi, 97)) if full_circle else LASER
    segs = prepare_segments(world.segments)
    fast, fast_hit = (cast_compiled if compiled else cast)(pose, beams, segs, max_range)
    ref, ref_hit = cast_brute(pose, beams, segs, max_range)
    np.testing.assert_allclose(fast, ref, rtol=1e-9, atol=1e-9)
    assert fast_hit is not None and ref_hit is not None
    assert np.array_equal(fast_hit >= 0, fast < max_range)
    # the segment each beam names really is at the reported distance along that beam (at a
    # shared vertex or on overlapping edges either segment may be named)
    b = np.flatnonzero(fast_hit >= 0)
    np.testing.assert_allclose(
        _distance_along(pose, beams.angles[b], world.segments[fast_hit[b]]),
        fast[b],
        rtol=1e-9,
        atol=1e-9,
    )


def _distance_along(
    pose: tuple[float, float, float], angles: np.ndarray, seg: np.ndarray
) -> np.ndarray:
    """Distance from the pose along each beam ``(K,)`` to the line of its segment ``(K, 4)``."""
    d = np.stack([np.cos(pose[2] + angles), np.sin(pose[2] + angles)], axis=1)
    a = seg[:, :2] - np.array(pose[:2])
    e = seg[:, 2:] - seg[:, :2]
    return (a[:, 0] * e[:, 1] - a[:, 1] * e[:, 0]) / (d[:, 0] * e[:, 1] - d[:, 1] * e[:, 0])


# ---------------------------------------------------------------- realistic error models


def test_realistic_laser_error_is_bounded_and_about_44mm() -> None:
    w = room()
    segs = prepare_segments(w.segments)
    edges = w.segments[:, 2:] - w.segments[:, :2]
    ideal = LaserRanger(realistic=False)
    noisy = LaserRanger(realistic=True)
    rng = np.random.default_rng(1)
    pose = (3.0, 4.0, 0.3)
    exact = ideal.read(pose, segs, edges, rng).astype(np.float64)
    errors = np.concatenate([noisy.read(pose, segs, edges, rng) - exact for _ in range(20)])
    assert np.max(np.abs(errors)) <= LASER_ERROR_MAX + 1e-5
    assert 0.035 < np.std(errors) < 0.05
    assert np.any(errors != 0)


def _unit_edges(w: World) -> np.ndarray:
    e = w.segments[:, 2:] - w.segments[:, :2]
    return e / np.hypot(e[:, 0], e[:, 1])[:, None]


def test_realistic_sonar_sees_a_square_wall_through_noise() -> None:
    w = room(box(5.0, 5.0, 2.0, 6.0))  # face at x = 4, 2 m ahead
    sonar = SonarRanger(realistic=True)
    rng = np.random.default_rng(2)
    readings = np.array(
        [
            sonar.read((2.0, 5.0, 0.0), prepare_segments(w.segments), _unit_edges(w), rng)[3]
            for _ in range(50)
        ]
    )
    assert np.all(np.abs(readings - 2.0) < 0.15)
    assert np.std(readings) > 0.001  # noisy, not exact


def test_realistic_sonar_misses_a_wall_at_grazing_incidence() -> None:
    # a long face through (6, 3) at 10 deg to the heading: every ray of the front sonar's cone
    # meets it at more than the specular angle, so no echo returns; the ideal sonar sees it at 4 m
    d = (math.cos(math.radians(10)), math.sin(math.radians(10)))
    n = (d[1], -d[0])  # below the face
    a = (6 - 4 * d[0], 3 - 4 * d[1])
    b = (6 + 3 * d[0], 3 + 3 * d[1])
    face = (a, (a[0] + 0.3 * n[0], a[1] + 0.3 * n[1]), (b[0] + 0.3 * n[0], b[1] + 0.3 * n[1]), b)
    w = room(face, size=(20.0, 10.0))
    segs, edges = prepare_segments(w.segments), _unit_edges(w)
    rng = np.random.default_rng(3)
    exact = SonarRanger(realistic=False).read((2.0, 3.0, 0.0), segs, edges, rng)
    assert exact[3] == pytest.approx(4.0, abs=1e-5)
    noisy = SonarRanger(realistic=True)
    assert all(
        noisy.read((2.0, 3.0, 0.0), segs, edges, rng)[3] == SONAR_MAX_RANGE for _ in range(10)
    )


def test_realistic_sonar_cone_sees_off_axis_obstacles() -> None:
    # a 0.4 m post 8 deg off the front sonar's axis: it spans 2..14 deg, so the ideal ray at 0 deg
    # passes it by, but two rays of the realistic cone meet its face (x = 3.78) square on
    ang = math.radians(8)
    w = room(box(2.0 + 2.0 * math.cos(ang), 5.0 + 2.0 * math.sin(ang), 0.4, 0.4))
    segs, edges = prepare_segments(w.segments), _unit_edges(w)
    rng = np.random.default_rng(4)
    assert (
        SonarRanger(realistic=False).read((2.0, 5.0, 0.0), segs, edges, rng)[3] == SONAR_MAX_RANGE
    )
    r = SonarRanger(realistic=True).read((2.0, 5.0, 0.0), segs, edges, rng)[3]
    assert 1.6 < r < 2.0


def test_the_simulator_casts_alike_with_either_caster_and_refuses_an_unknown_one() -> None:
    from hsoc.server.sim.bench import barn_world

    world = barn_world()  # 444 segments
    scans = []
    for caster in ("numpy", "compiled"):
        sim = Simulator(world, ranger="laser", model="ideal", caster=caster)
        out = sim.reset()
        for _ in range(30):
            out = sim.step([Command(Cmd.DHEAD, 10.0)])
        scans.append(out.scans[0].ranges)
    np.testing.assert_allclose(scans[0], scans[1], rtol=0, atol=1e-9)
    with pytest.raises(ValueError, match="caster must be one of numpy, compiled"):
        Simulator(world, caster="gpu")
