"""Kinematics: the ideal model's 15 deg clip and constant step; the realistic model's limits,
heading convergence over several cycles, and seeded odometry drift that leaves the SIP's view of
the target exact."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hsoc.protocol import Cmd, Command
from hsoc.server.sim import Simulator, World
from hsoc.server.sim.motion import P1_ACCEL, P1_MAX_RVEL, P1_MAX_VEL

DEG = math.pi / 180


def big_room() -> World:
    return World("big", (40.0, 40.0), (20.0, 20.0, 0.0), 0.25, (), ((38.0, 38.0),), 0.3)


def sim_of(model: str, seed: int = 0) -> Simulator:
    sim = Simulator(big_room(), ranger="ideal", model=model, seed=seed)
    sim.reset()
    return sim


def dist(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


# ---------------------------------------------------------------- ideal (RS)


def test_ideal_turn_is_clipped_to_15_degrees_per_step() -> None:
    sim = sim_of("ideal")
    sim.apply(Command(Cmd.DHEAD, 90 * DEG))
    headings = [sim.step().sip.th for _ in range(8)]
    assert headings == pytest.approx(
        [k * 15 * DEG for k in range(1, 7)] + [90 * DEG] * 2, abs=1e-12
    )


def test_ideal_dhead_each_step_turns_clip_d() -> None:
    sim = sim_of("ideal")
    th = 0.0
    for d in (5 * DEG, -40 * DEG, 14.9 * DEG, 15.1 * DEG, 0.0):
        out = sim.step([Command(Cmd.DHEAD, d)])
        th += max(-15 * DEG, min(15 * DEG, d))
        assert out.sip.th == pytest.approx(th, abs=1e-12)


def test_ideal_step_is_constant_and_follows_the_new_heading() -> None:
    sim = sim_of("ideal")
    sim.apply(Command(Cmd.VEL, 0.5))
    prev = sim.pose
    for k in range(10):
        out = sim.step([Command(Cmd.DHEAD, 10 * DEG)] if k % 2 else [])
        p = sim.pose
        assert dist(p, prev) == pytest.approx(0.05, abs=1e-12)  # from the first step: no ramp
        # turn first, then move along the new heading (the paper's order)
        assert math.atan2(p[1] - prev[1], p[0] - prev[0]) == pytest.approx(p[2], abs=1e-9)
        assert out.sip.v == pytest.approx(0.5)
        prev = p


def test_ideal_velocity_limits() -> None:
    sim = sim_of("ideal")
    sim.step([Command(Cmd.VEL, 3.0)])  # above the default max: clipped to it
    p0 = sim.pose
    sim.step()
    assert dist(sim.pose, p0) == pytest.approx(0.06, abs=1e-12)
    sim.step([Command(Cmd.SETV, 0.2)])
    p0 = sim.pose
    sim.step()
    assert dist(sim.pose, p0) == pytest.approx(0.02, abs=1e-12)


def test_ideal_odometry_is_exact() -> None:
    sim = sim_of("ideal")
    sim.apply(Command(Cmd.VEL, 0.5))
    for k in range(200):
        out = sim.step([Command(Cmd.DHEAD, (7 if (k // 30) % 2 else -4) * DEG)])
        assert (out.sip.x, out.sip.y, out.sip.th) == sim.pose


# ---------------------------------------------------------------- realistic (SS)


def test_realistic_acceleration_is_limited() -> None:
    sim = sim_of("realistic")
    sim.apply(Command(Cmd.VEL, 2.0))  # above the Pioneer's top speed
    prev, steps = sim.pose, []
    for _ in range(40):
        sim.step()
        steps.append(dist(sim.pose, prev))
        prev = sim.pose
    dv = np.diff([0.0, *steps]) / 0.1  # change of speed per cycle, m/s
    assert np.all(dv <= P1_ACCEL * 0.1 + 1e-12)
    assert steps[0] == pytest.approx(P1_ACCEL * 0.1 * 0.1)  # 0.03 m/s after one cycle
    assert steps[-1] == pytest.approx(P1_MAX_VEL * 0.1)  # top speed reached and held
    assert steps[5] < 0.5 * steps[-1]  # not a jump


def test_realistic_heading_converges_over_several_cycles() -> None:
    sim = sim_of("realistic")
    sim.apply(Command(Cmd.DHEAD, 90 * DEG))
    ths, trues = [], []
    for _ in range(30):
        out = sim.step()
        ths.append(out.sip.th)
        trues.append(sim.pose[2])
    err = np.abs(np.array(ths) - 90 * DEG)
    assert err[0] > 75 * DEG  # far from reached after one cycle
    assert err[5] > 5 * DEG  # still turning after half a second
    assert err[-1] < 0.5 * DEG  # converged on the odometric heading
    assert max(ths) < 92 * DEG  # without a large overshoot
    rates = np.abs(np.diff([0.0, *trues])) / 0.1
    assert np.all(rates <= P1_MAX_RVEL + 1e-9)


def test_realistic_rvel_then_dhead_replaces_it() -> None:
    sim = sim_of("realistic")
    sim.apply(Command(Cmd.RVEL, 0.5))
    for _ in range(15):
        out = sim.step()
    assert out.sip.w == pytest.approx(0.5, rel=0.1)  # ramped up, rotating at the rate
    sim.apply(Command(Cmd.DHEAD, 0.0))  # hold the current heading
    for _ in range(20):
        out = sim.step()
    assert abs(out.sip.w) < 0.01


def wander(sim: Simulator, steps: int) -> list[tuple[float, ...]]:
    sim.apply(Command(Cmd.VEL, 0.5))
    poses = []
    for k in range(steps):
        out = sim.step([Command(Cmd.DHEAD, (20 if (k // 25) % 2 else -10) * DEG)])
        poses.append((out.sip.x, out.sip.y, out.sip.th, *sim.pose))
    return poses


def test_realistic_odometry_drifts_deterministically_per_seed() -> None:
    a = wander(sim_of("realistic", seed=5), 300)
    b = wander(sim_of("realistic", seed=5), 300)
    c = wander(sim_of("realistic", seed=6), 300)
    assert a == b  # same seed, same drift, bit for bit
    assert a != c
    odo, true = np.array(a)[:, :3], np.array(a)[:, 3:]
    drift = np.hypot(*(odo[:, :2] - true[:, :2]).T)
    assert drift[-1] > 0.005  # the SIP pose has drifted from the true pose
    assert drift[-1] < 1.0  # but only by odometry-sized errors


def test_target_bearing_and_distance_are_exact_despite_drift() -> None:
    sim = sim_of("realistic", seed=2)
    wander(sim, 200)
    sip = sim.step().sip
    assert sip.target is not None and sim.target is not None
    x, y, th = sim.pose
    tx, ty = sim.target
    true_d = math.hypot(tx - x, ty - y)
    true_b = math.atan2(ty - y, tx - x) - th
    sip_d = math.hypot(sip.target[0] - sip.x, sip.target[1] - sip.y)
    sip_b = math.atan2(sip.target[1] - sip.y, sip.target[0] - sip.x) - sip.th
    assert sip_d == pytest.approx(true_d, abs=1e-9)
    assert math.remainder(sip_b - true_b, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    assert (sip.x, sip.y) != pytest.approx((x, y), abs=1e-4)  # and the pose really drifted
