"""The simulator's contract: collisions, captures, done, determinism, every command, packets."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from hsoc.protocol import (
    Cmd,
    Command,
    EventKind,
    RangeScan,
    RobotInfo,
    Sip,
    WorldDescription,
    decode,
    encode,
)
from hsoc.server.sim import SimCommandError, Simulator, StepOutput, World, WorldError, load_world
from hsoc.server.sim.bench import bench_sim

DEG = math.pi / 180


def kinds(out: StepOutput) -> list[EventKind]:
    return [e.kind for e in out.events]


def open_sim(model: str = "ideal", **kw: object) -> Simulator:
    sim = Simulator(load_world("open"), ranger="laser", model=model, **kw)  # type: ignore[arg-type]
    sim.reset()
    return sim


# ---------------------------------------------------------------- collisions


@pytest.mark.parametrize("model", ["ideal", "realistic"])
def test_driving_into_a_wall_stalls_with_one_collision_per_episode(model: str) -> None:
    sim = open_sim(model)
    sim.apply(Command(Cmd.SIM_SET_POSE, (1.0, 5.0, math.pi)))  # facing the wall x = 0
    sim.apply(Command(Cmd.VEL, 0.5))
    outs = [sim.step() for _ in range(60)]
    collisions = [e for o in outs for e in o.events if e.kind == EventKind.COLLISION]
    assert len(collisions) == 1
    assert collisions[0].data["n"] == 1 and len(collisions[0].data["pose"]) == 3  # type: ignore[arg-type]
    assert outs[-1].sip.stall and outs[-1].sip.collisions == 1
    assert sum(o.sip.stall for o in outs) > 10  # stalled every cycle while pushing
    assert 0.25 <= sim.pose[0] < 0.25 + 1e-6  # moved up to the contact, never into the wall
    # turn away and drive off: the episode ends; come back: a second episode
    sim.apply(Command(Cmd.HEAD, 0.0))
    for _ in range(30):
        out = sim.step()
    assert not out.sip.stall
    sim.apply(Command(Cmd.HEAD, math.pi))
    more = [e for _ in range(80) for e in sim.step().events if e.kind == EventKind.COLLISION]
    assert len(more) == 1 and more[0].data["n"] == 2
    assert sim.collisions == 2


def test_turning_away_from_a_wall_is_one_episode_until_clear() -> None:
    sim = open_sim()
    sim.apply(Command(Cmd.SIM_SET_POSE, (0.27, 5.0, math.pi)))
    sim.apply(Command(Cmd.VEL, 0.5))
    out = sim.step()
    assert EventKind.COLLISION in kinds(out) and out.sip.stall
    sim.apply(Command(Cmd.VEL, 0.0))
    sim.apply(Command(Cmd.DHEAD, 100 * DEG))  # to -80 deg: 10 deg off the wall, away from it
    for _ in range(7):
        sim.step()  # turning in place: still the same contact
    assert sim.pose[2] == pytest.approx(-80 * DEG)
    sim.apply(Command(Cmd.VEL, 0.5))  # creep off at a shallow angle, then straight back in
    outs = [sim.step()]
    assert not outs[0].sip.stall
    assert sim.pose[0] - 0.25 < 0.01  # grazing, still within the contact gap
    sim.apply(Command(Cmd.HEAD, math.pi))
    outs += [sim.step() for _ in range(10)]
    assert EventKind.COLLISION not in [k for o in outs for k in kinds(o)]
    assert sim.collisions == 1
    # now really leave (straight away from the wall) and come back: a new episode
    sim.apply(Command(Cmd.HEAD, 0.0))
    for _ in range(20):
        sim.step()
    assert sim.pose[0] > 0.5
    sim.apply(Command(Cmd.HEAD, math.pi))
    assert EventKind.COLLISION in [k for _ in range(40) for k in kinds(sim.step())]
    assert sim.collisions == 2


@pytest.mark.parametrize("model", ["ideal", "realistic"])
def test_robot_never_enters_an_obstacle_while_wandering(model: str) -> None:
    sim = Simulator(load_world("clutter30"), ranger="laser", model=model, seed=3)
    sim.reset()
    world, r = sim.world, sim.world.robot_radius
    sim.apply(Command(Cmd.VEL, 0.6))
    for k in range(600):
        turn = 15 * DEG if (k // 40) % 3 == 0 else -3 * DEG  # often straight into things
        sim.step([Command(Cmd.DHEAD, turn)])
        assert world.free(np.array([sim.pose[:2]]), r * (1 - 1e-9))[0], (k, sim.pose)
    assert sim.collisions > 0  # the test did push into obstacles


def test_fast_robot_does_not_tunnel_through_a_thin_wall() -> None:
    thin = ((5.0, 1.0), (5.05, 1.0), (5.05, 9.0), (5.0, 9.0))
    w = World("thin", (10.0, 10.0), (2.0, 5.0, 0.0), 0.25, (thin,), ((8.0, 5.0),), 0.3)
    sim = Simulator(w, ranger="ideal")
    sim.apply(Command(Cmd.SETV, 5.0))
    sim.apply(Command(Cmd.VEL, 5.0))  # 0.5 m per step: twice the robot radius
    for _ in range(20):
        sim.step()
        assert sim.pose[0] <= 5.0 - 0.25
    assert sim.collisions == 1 and sim.captures == 0


# ---------------------------------------------------------------- captures and done


def test_capture_presents_the_next_target() -> None:
    sim = open_sim()
    first, second = sim.world.targets[0], sim.world.targets[1]
    sim.apply(Command(Cmd.SIM_SET_POSE, (first[0] - 0.6, first[1], 0.0)))
    sim.apply(Command(Cmd.VEL, 0.5))
    for _ in range(20):
        out = sim.step()
        if EventKind.CAPTURE in kinds(out):
            break
    assert kinds(out) == [EventKind.CAPTURE, EventKind.TARGET]
    cap, nxt = out.events
    assert cap.data["target"] == list(first) and cap.data["index"] == 0
    assert nxt.data["target"] == list(second) and nxt.data["index"] == 1
    assert out.sip.captures == 1 and out.sip.target == pytest.approx(second)
    assert math.dist(sim.pose[:2], first) <= sim.world.target_radius
    assert not out.done


def test_end_of_sequence_is_done_once_and_stepping_continues() -> None:
    sim = Simulator(load_world("table2"), ranger="sonar")
    sim.reset()
    (tx, ty) = sim.world.targets[0]
    sim.apply(Command(Cmd.SIM_SET_POSE, (tx, ty - 0.5, math.pi / 2)))
    sim.apply(Command(Cmd.VEL, 0.3))
    outs = [sim.step() for _ in range(10)]
    events = [k for o in outs for k in kinds(o)]
    assert events == [EventKind.CAPTURE, EventKind.DONE]
    done = next(e for o in outs for e in o.events if e.kind == EventKind.DONE)
    assert done.data["reason"] == "targets" and done.data["captures"] == 1
    assert sim.done and outs[-1].done and outs[-1].sip.target is None
    y = sim.pose[1]
    sim.step()
    assert sim.pose[1] > y  # the robot still moves


def test_step_budget() -> None:
    sim = Simulator(load_world("open"), ranger="ideal", step_budget=5)
    sim.reset()
    outs = [sim.step() for _ in range(8)]
    assert [o.done for o in outs] == [False] * 4 + [True] * 4
    dones = [
        (o.sip.seq, e.data["reason"]) for o in outs for e in o.events if e.kind == EventKind.DONE
    ]
    assert dones == [(5, "budget")]
    assert sim.seq == 8 and sim.t == pytest.approx(0.8)


def test_reset_restarts_everything() -> None:
    sim = open_sim(seed=4)
    out = sim.reset()
    assert kinds(out) == [EventKind.RESET, EventKind.TARGET]
    assert out.events[1].data["index"] == 0 and out.sip.seq == 0 and out.scans[0].seq == 0
    sim.apply(Command(Cmd.VEL, 0.5))
    sim.apply(Command(Cmd.SETV, 0.1))
    for _ in range(30):
        sim.step()
    out = sim.reset()
    assert sim.seq == 0 and sim.pose == sim.world.robot_start and sim.seed == 4
    assert out.sip.captures == 0 and out.sip.collisions == 0 and not out.done
    sim.step()
    assert sim.pose == sim.world.robot_start  # velocity setpoint cleared too
    sim.reset(seed=9)
    assert sim.seed == 9
    assert sim.info("r").max_vel == pytest.approx(0.6)  # SETV undone


def test_stepping_without_reset_still_reports_reset_and_target() -> None:
    sim = Simulator(load_world("open"))
    out = sim.step()
    assert kinds(out) == [EventKind.RESET, EventKind.TARGET] and out.sip.seq == 1


# ---------------------------------------------------------------- determinism


def run(model: str, ranger: str, seed: int, steps: int = 150) -> list[StepOutput]:
    sim = Simulator(load_world("clutter30"), ranger=ranger, model=model, seed=seed)
    outs = [sim.reset()]
    for k in range(steps):
        cmds = [Command(Cmd.VEL, 0.5)] if k == 0 else []
        cmds.append(Command(Cmd.DHEAD, (12 if (k // 20) % 2 else -6) * DEG))
        outs.append(sim.step(cmds))
    return outs


@pytest.mark.parametrize(
    ("model", "ranger"), [("ideal", "laser"), ("realistic", "sonar"), ("realistic", "laser")]
)
def test_same_seed_same_outputs(model: str, ranger: str) -> None:
    a, b = run(model, ranger, 11), run(model, ranger, 11)
    assert a == b  # Sip, RangeScan (array equality), events: all identical
    if model == "realistic":
        c = run(model, ranger, 12)
        assert [o.scans for o in a] != [o.scans for o in c]


def test_scan_seq_matches_sip_seq() -> None:
    for out in run("ideal", "ideal", 0, steps=5):
        assert out.scans[0].seq == out.sip.seq and out.scans[0].t == out.sip.t
        assert all(e.seq == out.sip.seq for e in out.events)


# ---------------------------------------------------------------- commands


def test_constructor_refuses_bad_options() -> None:
    w = load_world("open")
    with pytest.raises(ValueError, match="ranger"):
        Simulator(w, ranger="radar")
    with pytest.raises(ValueError, match="model"):
        Simulator(w, model="magic")
    with pytest.raises(ValueError, match="cycle"):
        Simulator(w, cycle=0)
    with pytest.raises(ValueError, match="step_budget"):
        Simulator(w, step_budget=0)


def test_world_built_in_python_with_a_blocked_start_is_refused() -> None:
    w = World("bad", (5.0, 5.0), (2.0, 2.0, 0.0), 0.25, (((1.5, 1.5), (3, 1.5), (3, 3)),), (), 0.3)
    with pytest.raises(WorldError, match="robot start"):
        Simulator(w)


def test_stop_and_watchdog_stop() -> None:
    sim = open_sim("realistic")
    sim.apply(Command(Cmd.VEL, 0.5))
    sim.apply(Command(Cmd.RVEL, 0.3))
    for _ in range(20):
        sim.step()
    sim.stop()
    for _ in range(30):
        out = sim.step()
    assert abs(out.sip.v) < 1e-9 and abs(out.sip.w) < 0.01
    p = sim.pose
    sim.step()
    assert math.dist(p[:2], sim.pose[:2]) < 1e-9
    sim.apply(Command(Cmd.VEL, 0.5))
    sim.apply(Command(Cmd.STOP))
    sim.step()
    assert sim.odometry[2] == pytest.approx(out.sip.th, abs=0.02)


def test_e_stop_ignores_motion_until_enable() -> None:
    sim = open_sim()
    sim.apply(Command(Cmd.VEL, 0.5))
    sim.step()
    sim.apply(Command(Cmd.E_STOP))
    p = sim.pose
    sim.apply(Command(Cmd.VEL, 0.5))
    sim.apply(Command(Cmd.DHEAD, 0.5))
    out = sim.step()
    assert sim.pose == p and not out.sip.motors
    sim.apply(Command(Cmd.ENABLE, 1))
    sim.apply(Command(Cmd.VEL, 0.5))
    out = sim.step()
    assert sim.pose != p and out.sip.motors


def test_enable_0_turns_the_motors_off() -> None:
    sim = open_sim()
    sim.apply(Command(Cmd.ENABLE, 0))
    sim.apply(Command(Cmd.VEL, 0.5))
    out = sim.step()
    assert not out.sip.motors and sim.pose == sim.world.robot_start


def test_head_rvel_setrv_dchead_ideal() -> None:
    sim = open_sim()
    sim.apply(Command(Cmd.HEAD, -30 * DEG))  # absolute, start heading is 45 deg
    for _ in range(6):
        out = sim.step()
    assert out.sip.th == pytest.approx(-30 * DEG)
    sim.apply(Command(Cmd.RVEL, 0.5))
    th = sim.step().sip.th
    assert sim.step().sip.th - th == pytest.approx(0.05)  # rate * cycle
    sim.apply(Command(Cmd.SETRV, 0.2))
    th = sim.step().sip.th
    assert sim.step().sip.th - th == pytest.approx(0.02)
    sim.apply(Command(Cmd.DHEAD, 0.0))  # replaces the rotation
    th = sim.step().sip.th
    assert sim.step().sip.th == th
    sim.apply(Command(Cmd.DCHEAD, 0.01))
    sim.apply(Command(Cmd.DCHEAD, 0.01))  # relative to the last setpoint: +0.02 in all
    sim.step()
    assert sim.step().sip.th == pytest.approx(th + 0.02)


def test_seto_moves_the_odometry_frame_but_not_the_target_geometry() -> None:
    sim = open_sim()
    sim.apply(Command(Cmd.VEL, 0.5))
    for _ in range(5):
        sim.step()
    before = sim.step().sip
    sim.apply(Command(Cmd.SETO))
    sim.apply(Command(Cmd.VEL, 0.0))
    after = sim.step().sip
    assert (after.x, after.y, after.th) == (0.0, 0.0, 0.0)
    assert before.target is not None and after.target is not None
    d0 = math.hypot(before.target[0] - before.x, before.target[1] - before.y)
    assert math.hypot(*after.target) == pytest.approx(d0)
    # HEAD is odometric now: 0 is the heading the robot had at SETO
    th = sim.pose[2]
    sim.apply(Command(Cmd.HEAD, 0.0))
    sim.step()
    assert sim.pose[2] == pytest.approx(th)


def test_sim_set_pose_and_refusals() -> None:
    sim = Simulator(load_world("table2"))
    sim.apply(Command(Cmd.SIM_SET_POSE, (2.0, 2.0, 1.0)))
    assert sim.pose == (2.0, 2.0, 1.0)
    out = sim.step()
    assert (out.sip.x, out.sip.y, out.sip.th) == (2.0, 2.0, 1.0)  # odometry frame = world
    with pytest.raises(SimCommandError, match=r"SIM_SET_POSE: .*overlaps obstacle\[0\]"):
        sim.apply(Command(Cmd.SIM_SET_POSE, (5.0, 5.0, 0.0)))
    with pytest.raises(SimCommandError, match=r"SIM_SET_POSE: .*not inside the world"):
        sim.apply(Command(Cmd.SIM_SET_POSE, (-1.0, 5.0, 0.0)))
    assert sim.pose == (2.0, 2.0, 1.0)  # unchanged by the refused commands


def test_sim_reset_and_load_world_commands(tmp_path: Path) -> None:
    sim = open_sim(seed=1)
    sim.apply(Command(Cmd.VEL, 0.5))
    sim.step()
    sim.apply(Command(Cmd.SIM_RESET, 7))
    out = sim.step()
    assert kinds(out)[:2] == [EventKind.RESET, EventKind.TARGET] and sim.seed == 7
    assert out.sip.seq == 1
    sim.apply(Command(Cmd.SIM_LOAD_WORLD, "table2"))
    out = sim.step()
    assert sim.world.name == "table2" and out.events[0].data["world"] == "table2"
    assert sim.describe().name == "table2"
    bad = tmp_path / "table9.toml"
    bad.write_text("size = [10, 10]\n[robot]\nstart = [1, 1, 0]\n[[obstacle]]\nsize = [1, -2]\n")
    with pytest.raises(SimCommandError, match=r"SIM_LOAD_WORLD: table9\.toml: obstacle\[0\]"):
        sim.apply(Command(Cmd.SIM_LOAD_WORLD, str(bad)))
    with pytest.raises(SimCommandError, match="no such world"):
        sim.apply(Command(Cmd.SIM_LOAD_WORLD, "atlantis"))
    assert sim.world.name == "table2"


def test_goal_replaces_the_sequence() -> None:
    sim = open_sim()
    sim.apply(Command(Cmd.SETO))  # GOAL is in the odometry frame
    sim.apply(Command(Cmd.GOAL, (1.0, 0.0)))  # 1 m straight ahead
    out = sim.step()
    assert kinds(out) == [EventKind.TARGET] and out.sip.target == pytest.approx((1.0, 0.0))
    x, y, th = sim.pose
    assert sim.target == pytest.approx((x + math.cos(th), y + math.sin(th)))
    sim.apply(Command(Cmd.VEL, 0.5))
    events = [k for _ in range(30) for k in kinds(sim.step())]
    assert events == [EventKind.CAPTURE, EventKind.DONE] and sim.done
    sim.apply(Command(Cmd.GOAL, (0.0, 0.0)))  # a new goal: not done any more
    assert not sim.done
    with pytest.raises(SimCommandError, match=r"GOAL: .*outside"):
        sim.apply(Command(Cmd.GOAL, (100.0, 0.0)))
    t2 = Simulator(load_world("table2"))
    with pytest.raises(SimCommandError, match=r"GOAL: .*inside obstacle\[0\]"):
        t2.apply(Command(Cmd.GOAL, (5.0, 5.0)))


@pytest.mark.parametrize("cmd", [Cmd.PULSE, Cmd.OPEN, Cmd.CLOSE, Cmd.CONFIG, Cmd.SIM_STEP])
def test_no_op_commands(cmd: Cmd) -> None:
    a, b = open_sim(), open_sim()
    for s in (a, b):
        s.apply(Command(Cmd.VEL, 0.4))
    a.apply(Command(cmd))
    assert a.step() == b.step()


@pytest.mark.parametrize("cmd", [Cmd.MOVE, Cmd.VEL2, Cmd.SONAR, Cmd.POLLING, Cmd.BUMPSTALL])
def test_unsupported_commands_are_refused(cmd: Cmd) -> None:
    with pytest.raises(SimCommandError, match=f"{cmd.name} is not supported"):
        open_sim().apply(Command(cmd, 1))


@pytest.mark.parametrize(
    ("cmd", "arg", "why"),
    [
        (Cmd.VEL, "fast", "finite number"),
        (Cmd.VEL, math.nan, "finite number"),
        (Cmd.DHEAD, None, "finite number"),
        (Cmd.ENABLE, 2, "0 or 1"),
        (Cmd.SIM_SET_POSE, (1.0, 2.0), "3 finite numbers"),
        (Cmd.GOAL, "here", "2 finite numbers"),
        (Cmd.SIM_RESET, -1, ">= 0"),
        (Cmd.SIM_LOAD_WORLD, "", "non-empty string"),
        (Cmd.STOP, 3, "takes no argument"),
        (Cmd.SETV, -1.0, "must be >= 0"),
        (Cmd.SETRV, -1.0, "must be >= 0"),
        (Cmd.SETA, 0.0, "not an acceleration"),
    ],
)
def test_bad_arguments_are_refused(cmd: Cmd, arg: object, why: str) -> None:
    sim = open_sim()
    with pytest.raises(SimCommandError, match=why) as info:
        sim.apply(Command(cmd, arg))  # type: ignore[arg-type]
    assert cmd.name in str(info.value)


def test_not_a_command_is_refused() -> None:
    with pytest.raises(SimCommandError, match="not a protocol Command"):
        open_sim().apply("VEL 0.5")  # type: ignore[arg-type]


def test_bad_command_in_step_does_not_advance() -> None:
    sim = open_sim()
    with pytest.raises(SimCommandError):
        sim.step([Command(Cmd.VEL, 0.5), Command(Cmd.MOVE, 1.0)])
    assert sim.seq == 0


def test_seta_shapes_the_realistic_ramp() -> None:
    sim = open_sim("realistic")
    sim.apply(Command(Cmd.SETA, 0.1))
    sim.apply(Command(Cmd.VEL, 0.5))
    p = sim.pose
    sim.step()
    assert math.dist(p[:2], sim.pose[:2]) == pytest.approx(0.1 * 0.1 * 0.1)


# ---------------------------------------------------------------- packets


def test_info_and_describe_round_trip_through_the_codec() -> None:
    sim = Simulator(load_world("clutter30"), ranger="sonar", model="realistic")
    info = sim.info("sim1", clock="lockstep")
    assert info.kind == "sim" and info.model == "realistic" and info.world == "clutter30"
    assert info.clock == "lockstep" and info.radius == 0.25 and info.cycle == 0.1
    (geo,) = info.sensors
    assert geo.device == "sonar" and len(geo.angles) == 7 and geo.cone > 0
    back_info = decode(encode(info), RobotInfo)
    assert (back_info.name, back_info.kind, back_info.model) == ("sim1", "sim", "realistic")
    assert np.allclose(back_info.sensors[0].angles, geo.angles, atol=1e-6)
    desc = sim.describe()
    assert len(desc.obstacles) == 30 and len(desc.targets) == 15 and desc.target_index == 0
    back = decode(encode(desc), WorldDescription)
    assert back.name == desc.name and len(back.obstacles) == 30
    out = sim.step([Command(Cmd.VEL, 0.3)])
    assert isinstance(decode(encode(out.sip), Sip), Sip)
    assert decode(encode(out.scans[0]), RangeScan) == out.scans[0]
    for e in out.events:
        assert decode(encode(e)).kind == e.kind  # type: ignore[union-attr]


def test_bench_runs_and_reports() -> None:
    r = bench_sim("open", ranger="laser", model="ideal", steps=30)
    assert r["steps"] == 30 and r["steps_per_s"] > 0 and r["us_per_step"] > 0  # type: ignore[operator]
    fast = bench_sim("table1", steps=40, caster="fast")
    brute = bench_sim("table1", steps=40, caster="brute")
    assert (fast["collisions"], fast["captures"]) == (brute["collisions"], brute["captures"])


def test_observe_reports_the_current_state_and_pending_events_once() -> None:
    from hsoc.protocol import Cmd, Command, EventKind
    from hsoc.server.sim import Simulator, load_world

    sim = Simulator(load_world("open"), ranger="laser")
    sim.reset()
    sim.step([Command(Cmd.VEL, 0.3)])
    sim.step()
    before = sim.observe()
    assert before.sip.seq == 2 and before.events == []
    sim.apply(Command(Cmd.SIM_SET_POSE, (5.0, 5.0, 0.0)))
    sim.apply(Command(Cmd.GOAL, (6.0, 5.0)))
    now = sim.observe()
    assert now.sip.seq == 2  # no cycle advanced
    assert (now.sip.x, now.sip.y) == pytest.approx((5.0, 5.0))
    assert [e.kind for e in now.events] == [EventKind.TARGET]
    # the scan was re-read at the new pose
    assert not np.array_equal(now.scans[0].ranges, before.scans[0].ranges)
    assert sim.observe().events == []  # pending events are reported once
    assert EventKind.TARGET not in [e.kind for e in sim.step().events]


@pytest.mark.parametrize("ranger", ["sonar", "laser"])
def test_a_reset_then_observe_reads_the_noise_once(ranger: str) -> None:
    """A server publishes a reset with observe(); in process the harness uses reset()'s own
    output. Both must be the same reading -- a second one draws the realistic model's noise
    again, and the same seed then gives another run over zenoh than in process."""
    from hsoc.protocol import Cmd, Command

    sim = Simulator(load_world("table3"), ranger=ranger, model="realistic", seed=3)
    first = sim.reset(0)
    again = sim.observe()
    assert np.array_equal(first.scans[0].ranges, again.scans[0].ranges)
    # the server's way: a SIM_RESET command, then observe() -- the same reading as a reset
    sim.step([Command(Cmd.VEL, 0.3)])
    sim.apply(Command(Cmd.SIM_RESET, 0))
    assert np.array_equal(sim.observe().scans[0].ranges, first.scans[0].ranges)
    # and the next cycle's noise follows on from that one reading
    fresh = Simulator(load_world("table3"), ranger=ranger, model="realistic", seed=0)
    fresh.reset(0)
    assert np.array_equal(sim.step().scans[0].ranges, fresh.step().scans[0].ranges)
