"""``hsoc server sim`` on a world from another tool: a BARN Gazebo world as shipped, with its
start and goal from --start/--goal, serves its obstacles and a laser scan that sees them, and
``hsoc client --controller vfh`` drives through it over zenoh to its goal; a map without a task,
or a bad option, is refused with one line."""

from __future__ import annotations

import math
import subprocess

import numpy as np
from zenoh_helpers import (
    ROOT,
    endpoint,
    free_port,
    hsoc_cmd,
    run_client,
    session_to,
    start_server,
    stop,
)

from hsoc.client.robot import RobotClient
from hsoc.protocol import Sip

BARN0 = str(ROOT / "tests" / "data" / "barn" / "world_0.world.gz")
#: BARN's protocol (its README): start and goal in the world's frame; 1000 steps is its 100 s.
BARN_TASK = ("--start=-2,3,90", "--goal=-2,13")
BARN_BUDGET = 1000
#: The start and goal in the simulator's frame ([-5.5, 1] x [-1, 14] shifted to the origin), and
#: the goal radius a --goal gets (server/sim/world.py's default).
START_XY, GOAL_XY = (3.5, 4.0), (3.5, 14.0)
GOAL_RADIUS = 0.3


def refused(*args: str) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run(
        hsoc_cmd("server", "sim", "--listen", endpoint(free_port()), *args),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert proc.returncode != 0
    return proc


def test_a_map_without_a_task_and_bad_options_are_refused() -> None:
    proc = refused("--world", BARN0)
    assert "world_0.world.gz: has no start and no goal" in proc.stderr
    assert "Traceback" not in proc.stderr
    proc = refused("--world", BARN0, "--start", "-2,3", "--goal", "-2,13")
    assert "argument --start: expected 3 comma-separated numbers, got '-2,3'" in proc.stderr


def test_a_barn_world_is_served_and_its_scan_sees_the_cylinders() -> None:
    port = free_port()
    proc = start_server(port, "--world", BARN0, "--start", "-2,3,90", "--goal", "-2,13")
    try:
        with session_to(port) as s, RobotClient(s, "r1", name="loaded") as rc:
            info = rc.wait_info(timeout=30)
            assert info.world == "world_0"
            world = rc.world(timeout=10)
            assert len(world.obstacles) == 40  # BARN's 209 cylinders, merged
            assert world.size == (6.5, 15.0)  # [-5.5, 1] x [-1, 14] in BARN's frame
            assert world.robot_start[:2] == (3.5, 4.0) and world.targets == ((3.5, 14.0),)
            update = None
            for _ in range(50):
                u = rc.next_update(timeout=2.0)
                if u is not None and isinstance(getattr(u, "sip", None), Sip) and u.scans:
                    update = u
                    break
            assert update is not None, "no SIP with a scan"
            scan = next(iter(update.scans.values()))
            near = scan.ranges < 3.0
            assert near.sum() > len(scan.ranges) // 4  # the field is all around the start
            assert np.all(scan.ranges > 0.0)
    finally:
        stop(proc)


def test_vfh_drives_through_a_barn_world_over_zenoh_to_its_goal() -> None:
    """A real server and client process: 300 steps take the robot north through the field, and
    a run with BARN's budget captures the goal (lockstep: as fast as the loop, deterministic)."""
    port = free_port()
    proc = start_server(port, "--world", BARN0, *BARN_TASK, "--clock", "lockstep")
    try:
        r = run_client(port, "--controller", "vfh", "--steps", "300")
        assert (r["steps"], r["targets_total"], r["server_losses"]) == (300, 1, 0), r
        x, y, _ = r["final_pose"]  # type: ignore[misc]
        assert y - START_XY[1] > 3.0, f"only to {(x, y)} from {START_XY}"
        r = run_client(port, "--controller", "vfh", "--steps", str(BARN_BUDGET))
        assert r["done"] and r["captures"] == 1 and r["steps"] < BARN_BUDGET, r
        x, y, _ = r["final_pose"]  # type: ignore[misc]
        assert math.dist((x, y), GOAL_XY) <= GOAL_RADIUS + 0.1  # one cycle's travel past the edge
    finally:
        stop(proc)
