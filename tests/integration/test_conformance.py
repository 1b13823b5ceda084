"""One conformance suite for a robot server, run unchanged against two servers:

(a) ``hsoc server sim`` -- the simulator on zenoh;
(b) ``hsoc server pioneer`` driving a simulator through its MobileSim-compatible endpoints
    (``--pioneer-tcp``/``--laser-tcp``) via ``socket://`` URLs: the real-robot bridge, byte for
    byte over the Pioneer and SICK protocols.

Swapping (a) for (b) must not change what a client sees; OA and TS run unchanged on both.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from dataclasses import dataclass

import pytest
import zenoh
from zenoh_helpers import (
    endpoint,
    free_port,
    run_client,
    session_to,
    start,
    start_server,
    stop,
    wait_until,
)

from hsoc.client.robot import ControlRefused, RobotClient
from hsoc.protocol import Cmd, Event, RangeScan, Sip, decode, keys

WORLD = "open"


@dataclass
class Server:
    kind: str
    port: int  # the zenoh port a client connects to
    robot: str


@pytest.fixture(params=["sim", "bridge"], scope="module")
def server(request: pytest.FixtureRequest) -> Iterator[Server]:
    zport = free_port()
    procs = []
    try:
        if request.param == "sim":
            procs.append(start_server(zport, "--world", WORLD, "--ranger", "laser"))
            yield Server("sim", zport, "r1")
        else:
            ptcp, ltcp, simport = free_port(), free_port(), free_port()
            procs.append(
                start_server(
                    simport,
                    "--world",
                    WORLD,
                    "--ranger",
                    "laser",
                    "--pioneer-tcp",
                    str(ptcp),
                    "--laser-tcp",
                    str(ltcp),
                    robot="simbase",
                )
            )
            time.sleep(1.0)  # the TCP endpoints listen once the simulator is up
            procs.append(
                start(
                    "server",
                    "pioneer",
                    "--robot",
                    "p1",
                    "--port",
                    f"socket://127.0.0.1:{ptcp}",
                    "--laser",
                    f"socket://127.0.0.1:{ltcp}",
                    "--laser-type",
                    "lms200",
                    "--listen",
                    endpoint(zport),
                )
            )
            yield Server("bridge", zport, "p1")
    finally:
        for p in reversed(procs):
            stop(p)


class Watch:
    def __init__(self, s: zenoh.Session, robot: str) -> None:
        self.sips: list[tuple[float, Sip]] = []
        self.scans: list[RangeScan] = []
        self.events: list[Event] = []
        self.subs = [
            s.declare_subscriber(
                keys.sip(robot),
                lambda x: self.sips.append((time.monotonic(), decode(x.payload.to_bytes(), Sip))),
            ),
            s.declare_subscriber(
                keys.ranges(robot),
                lambda x: self.scans.append(decode(x.payload.to_bytes(), RangeScan)),
            ),
            s.declare_subscriber(
                keys.event(robot), lambda x: self.events.append(decode(x.payload.to_bytes(), Event))
            ),
        ]

    @property
    def last(self) -> Sip:
        return self.sips[-1][1]

    def close(self) -> None:
        for sub in self.subs:
            sub.undeclare()


@pytest.fixture
def robot(server: Server) -> Iterator[tuple[RobotClient, Watch]]:
    with session_to(server.port) as s:
        rc = RobotClient(s, server.robot, name="conformance")
        w = Watch(s, server.robot)
        rc.wait_info(timeout=30)
        assert wait_until(lambda: len(w.sips) > 3, 15), "no SIPs"
        yield rc, w
        rc.close()
        w.close()


def test_info_names_the_robot_and_its_sensors(server: Server, robot: tuple) -> None:
    rc, _ = robot
    info = rc.info
    assert info is not None
    assert info.kind == ("sim" if server.kind == "sim" else "pioneer")
    assert "laser" in [g.device for g in info.sensors]


def test_sips_arrive_at_the_cycle_rate(robot: tuple) -> None:
    _, w = robot
    n0, t0 = len(w.sips), time.monotonic()
    time.sleep(2.0)
    rate = (len(w.sips) - n0) / (time.monotonic() - t0)
    assert 7.0 <= rate <= 13.0, f"{rate:.1f} SIPs/s, expected ~10"
    seqs = [s.seq for _, s in w.sips[n0:]]
    assert seqs == sorted(seqs)


def test_range_scans_arrive(robot: tuple) -> None:
    _, w = robot
    assert wait_until(lambda: any(s.device == "laser" for s in w.scans), 5)
    scan = next(s for s in reversed(w.scans) if s.device == "laser")
    assert scan.ranges.size == 361
    assert float(scan.ranges.min()) > 0.0


def test_vel_and_dhead_move_the_robot(robot: tuple) -> None:
    rc, w = robot
    rc.take_control()
    rc.send(Cmd.ENABLE, 1)
    x0, y0, th0 = w.last.x, w.last.y, w.last.th
    rc.send(Cmd.VEL, 0.2)
    assert wait_until(lambda: math.hypot(w.last.x - x0, w.last.y - y0) > 0.1, 5), "VEL did nothing"
    rc.send(Cmd.VEL, 0.0)
    th1 = w.last.th
    rc.send(Cmd.DHEAD, math.radians(45))
    assert wait_until(lambda: abs(math.remainder(w.last.th - th1, math.tau)) > math.radians(30), 5)
    _ = th0
    rc.release_control()


def test_watchdog_stops_and_the_next_command_resumes(robot: tuple) -> None:
    rc, w = robot
    rc.take_control()
    rc.send(Cmd.ENABLE, 1)
    rc.send(Cmd.VEL, 0.15)
    assert wait_until(lambda: w.last.v > 0.05, 5)
    assert wait_until(lambda: any(e.kind == "watchdog" for e in w.events), 5)
    assert wait_until(lambda: abs(w.last.v) < 0.01, 3)
    rc.send(Cmd.PULSE)
    assert wait_until(lambda: w.last.v > 0.05, 5), "the setpoint was not resumed"
    rc.send(Cmd.VEL, 0.0)
    rc.release_control()


def test_control_is_refused_to_a_second_client(server: Server, robot: tuple) -> None:
    rc, _ = robot
    rc.take_control()
    with session_to(server.port) as s2:
        other = RobotClient(s2, server.robot, name="intruder")
        other.wait_info(timeout=10)
        with pytest.raises(ControlRefused):
            other.take_control()
        other.close()
    rc.release_control()


def test_driving_into_a_wall_sets_stall_and_one_collision(robot: tuple) -> None:
    rc, w = robot
    rc.take_control()
    rc.send(Cmd.ENABLE, 1)
    n0 = len([e for e in w.events if e.kind == "collision"])
    rc.send(Cmd.VEL, 0.5)
    deadline = time.monotonic() + 40
    while time.monotonic() < deadline and not w.last.stall:
        rc.send(Cmd.PULSE)
        time.sleep(0.2)
    assert w.last.stall, "never stalled"
    time.sleep(1.0)
    rc.send(Cmd.VEL, 0.0)
    collisions = [e for e in w.events if e.kind == "collision"]
    assert len(collisions) - n0 == 1
    rc.send(Cmd.VEL, -0.2)  # back off the wall for the tests that follow
    assert wait_until(lambda: not w.last.stall, 5)
    time.sleep(2.0)
    rc.send(Cmd.VEL, 0.0)
    rc.release_control()


@pytest.mark.parametrize("controller", ["oa", "ts"])
def test_controllers_run_unchanged(server: Server, controller: str) -> None:
    r = run_client(
        server.port,
        "--robot",
        server.robot,
        "--controller",
        controller,
        "--steps",
        "100",
        "--no-reset",
        "--keep-going",
    )
    assert r["steps"] == 100
    assert r["refused"] == 0
    if controller == "oa":  # the same behaviour on both: OA explores without a collision
        assert r["collisions"] == 0
