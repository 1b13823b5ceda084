"""Many robots in one simulator process (``hsoc server sim --robots N``), over real zenoh.

A shared world: robot A's laser sees robot B as a disc at the exact range, and B blocks A's motion
(a collision, as with a wall). Separate worlds: the same placement, and A sees only the wall.
Two client processes drive two robots of one server at once; each robot's stats are its own.
"""

from __future__ import annotations

import contextlib
import json
import math
import socket
import subprocess
import urllib.request
from collections.abc import Iterator

import numpy as np
import pytest
from zenoh_helpers import (
    ROOT,
    endpoint,
    free_port,
    hsoc_cmd,
    session_to,
    start,
    start_server,
    stop,
    wait_until,
)

from hsoc.client.robot import RobotClient, Update
from hsoc.protocol import Cmd

RADIUS = 0.25  # the robot radius of the "open" world
ZERO_DEG = 180  # the laser's 0 deg beam (361 beams from -90 to +90)


@contextlib.contextmanager
def multi_server(port: int, *args: str) -> Iterator[subprocess.Popen[str]]:
    proc = start_server(port, "--world", "open", "--clock", "lockstep", "--robots", "2", *args)
    try:
        yield proc
    finally:
        stop(proc)


def latest(robot: RobotClient, timeout: float = 5.0) -> Update:
    u = robot.next_update(timeout=timeout)
    assert isinstance(u, Update), f"no update from {robot.robot_id}"
    return u


def settle(robot: RobotClient, quiet: float = 0.3) -> Update:
    """The newest state: read updates until none comes for ``quiet`` s."""
    last = latest(robot)
    while (u := robot.next_update(timeout=quiet)) is not None:
        assert isinstance(u, Update)
        last = u
    return last


def place(robot: RobotClient, x: float, y: float, th: float) -> Update:
    """Put the robot at a world pose and step once; return the state after that step."""
    robot.send(Cmd.SIM_SET_POSE, (x, y, th))
    robot.send(Cmd.SIM_STEP)
    u = settle(robot)
    assert (u.sip.x, u.sip.y) == pytest.approx((x, y), abs=1e-9)
    assert u.scans["laser"].seq == u.sip.seq
    return u


def step(robot: RobotClient, now: Update, n: int = 1) -> Update:
    """Step ``n`` cycles (one SIM_STEP n) from the state ``now``; return the state after."""
    robot.send(Cmd.SIM_STEP, n)
    while True:
        u = latest(robot)
        if u.sip.seq >= now.sip.seq + n:
            assert u.scans["laser"].seq == u.sip.seq
            return u


def expected_disc_ranges(d: float, angles: np.ndarray) -> np.ndarray:
    """Exact ranges from a point to a disc of RADIUS at distance d straight ahead."""
    perp2 = (d * np.sin(angles)) ** 2
    out = np.full(angles.size, np.inf)
    hit = (perp2 <= RADIUS**2) & (np.cos(angles) > 0)
    out[hit] = d * np.cos(angles[hit]) - np.sqrt(RADIUS**2 - perp2[hit])
    return out


def test_shared_world_robot_sees_the_other_at_the_right_range_and_bumps_into_it() -> None:
    port = free_port()
    with multi_server(port, "--shared-world"), session_to(port) as s:
        a = RobotClient(s, "r1", name="a")
        b = RobotClient(s, "r2", name="b")
        try:
            for r in (a, b):
                r.wait_info(timeout=15)
                r.take_control()
            ub = place(b, 5.0, 5.0, math.pi)
            ua = place(a, 3.0, 5.0, 0.0)
            scan = ua.scans["laser"]
            assert scan.ranges[ZERO_DEG] == pytest.approx(2.0 - RADIUS, abs=1e-5)
            want = expected_disc_ranges(2.0, scan.angles.astype(np.float64))
            seen = np.isfinite(want)
            assert seen.sum() >= 10  # the disc spans ~14 deg at 2 m: many beams
            np.testing.assert_allclose(scan.ranges[seen], want[seen], atol=1e-5)
            assert np.all(scan.ranges[~seen] > 2.0)  # the rest see the walls behind
            ub = step(b, ub)  # B sees A the same way
            assert ub.scans["laser"].ranges[ZERO_DEG] == pytest.approx(2.0 - RADIUS, abs=1e-5)
            # A drives into B: it stops at contact (centres two radii apart), one collision
            a.send(Cmd.VEL, 0.5)
            ua = step(a, ua, 60)
            assert ua.sip.collisions == 1
            assert 5.0 - ua.sip.x == pytest.approx(2 * RADIUS, abs=1e-3)
            ub = step(b, ub)
            assert (ub.sip.x, ub.sip.y) == (5.0, 5.0)  # B was not pushed
            assert ub.sip.collisions == 0
            stats_a, stats_b = a.stats(), b.stats()
            assert stats_a["robot"] == "r1" and stats_b["robot"] == "r2"
            assert stats_a["holder"] == "a" and stats_b["holder"] == "b"
            assert stats_a["steps"] == 61 and stats_b["steps"] == 3, (stats_a, stats_b)
        finally:
            a.close()
            b.close()


def test_separate_worlds_do_not_see_each_other() -> None:
    port = free_port()
    with multi_server(port), session_to(port) as s:
        a = RobotClient(s, "r1", name="a")
        b = RobotClient(s, "r2", name="b")
        try:
            for r in (a, b):
                r.wait_info(timeout=15)
                r.take_control()
            place(b, 5.0, 5.0, math.pi)
            ua = place(a, 3.0, 5.0, 0.0)
            assert ua.scans["laser"].ranges[ZERO_DEG] == pytest.approx(7.0, abs=1e-5)  # the wall
            a.send(Cmd.VEL, 0.5)
            ua = step(a, ua, 60)
            assert ua.sip.collisions == 0 and ua.sip.x > 5.0  # straight through B's place
        finally:
            a.close()
            b.close()


def test_two_client_processes_drive_two_robots_of_one_server() -> None:
    port = free_port()
    with multi_server(port, "--shared-world"):
        run = ("--controller", "oa", "--steps", "300", "--keep-going", "--json", "--timeout", "15")
        procs = {
            rid: subprocess.Popen(
                hsoc_cmd("client", "--connect", endpoint(port), "--robot", rid, *run),
                cwd=ROOT,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
            for rid in ("r1", "r2")
        }
        results = {}
        for rid, p in procs.items():
            out, err = p.communicate(timeout=90)
            assert p.returncode == 0, err
            results[rid] = json.loads(out.strip().splitlines()[-1])
        assert all(r["steps"] == 300 for r in results.values())
        assert results["r1"]["robot"] == "r1" and results["r2"]["robot"] == "r2"
        assert results["r1"]["final_pose"] != results["r2"]["final_pose"]
        with session_to(port) as s:
            for rid in ("r1", "r2"):
                rc = RobotClient(s, rid)
                st = rc.stats()
                rc.close()
                assert st["robot"] == rid
                # this robot's own client's steps (its reset + 300 decisions), no one else's
                assert 290 <= st["by_cmd"]["SIM_STEP"] <= 310, st  # ~300, not ~600
                assert st["steps"] >= 290


def test_realtime_robots_of_one_process_step_together() -> None:
    """One clock for all: in real time every robot of the process steps at the same rate, and a
    client drives one of them while the others idle."""
    port = free_port()
    proc = start_server(
        port, "--world", "table1", "--clock", "realtime", "--speedup", "5", "--robots", "3"
    )
    try:
        out = subprocess.run(
            hsoc_cmd("client", "--connect", endpoint(port), "--robot", "r3", "--controller", "oa",
                     "--steps", "60", "--json", "--timeout", "15"),
            cwd=ROOT, capture_output=True, text=True, timeout=60,
        )  # fmt: skip
        assert out.returncode == 0, out.stderr
        assert json.loads(out.stdout.strip().splitlines()[-1])["steps"] == 60
        with session_to(port) as s:
            clients = [RobotClient(s, f"r{k}") for k in (1, 2, 3)]
            try:
                steps = [int(c.stats()["steps"]) for c in clients]
                commands = [int(c.stats()["commands"]) for c in clients]
            finally:
                for c in clients:
                    c.close()
        assert max(steps) - min(steps) <= 5, steps  # one loop: the same cycle count
        assert min(steps) >= 60
        assert commands[0] == commands[1] == 0 and commands[2] >= 60, commands
    finally:
        stop(proc)


def test_the_dashboard_lists_every_robot_of_a_multi_robot_process() -> None:
    port = free_port()
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        http = sock.getsockname()[1]
    proc = start_server(port, "--world", "open", "--clock", "lockstep", "--robots", "3")
    web = start(
        "web", "--host", "127.0.0.1", "--port", str(http), "--token", "ops:multi-robot-token",
        "--connect", endpoint(port),
    )  # fmt: skip
    try:

        def listed() -> list[str]:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{http}/api/robots", timeout=2) as r:
                    return sorted(str(x.get("id", x.get("robot"))) for x in json.load(r))
            except OSError:
                return []

        assert wait_until(lambda: listed() == ["r1", "r2", "r3"], 20), listed()
        with urllib.request.urlopen(f"http://127.0.0.1:{http}/api/robots/r3/world", timeout=5) as r:
            assert json.load(r)  # each robot's world, from its own queryable
    finally:
        stop(web)
        stop(proc)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--robots", "0"), "number of robots must be >= 1"),
        (("--robots", "1000", "--shared-world", "--world", "table1"), "room for only"),
        (("--robots", "2", "--robot-prefix", "a/b"), "robot id 'a/b1'"),
        (("--robots", "2", "--pioneer-tcp", "18101"), "serve one robot"),
    ],
)
def test_bad_multi_robot_options_are_refused_clearly(args: tuple[str, ...], message: str) -> None:
    proc = subprocess.run(
        hsoc_cmd("server", "sim", "--listen", endpoint(free_port()), *args),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert proc.returncode != 0 and message in proc.stderr, proc.stderr
