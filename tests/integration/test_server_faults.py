"""Faults across processes: a killed client, a killed server, a silent client, bad payloads."""

from __future__ import annotations

import json
import math
import os
import subprocess
import threading
import time

import msgpack
import pytest
import zenoh
from zenoh_helpers import (
    endpoint,
    finish,
    free_port,
    kill9,
    session_to,
    start,
    start_server,
    stderr_of,
    stop,
    wait_until,
)

from hsoc.client.robot import ControlRefused, RobotClient, Update
from hsoc.protocol import Cmd, Command, Event, EventKind, Sip, decode, encode, keys
from hsoc.server.control import BAD_EVENTS_PER_S


def oa_client(port: int, steps: int, *args: str) -> subprocess.Popen[str]:
    """``hsoc client`` driving robot r1 with OA for ``steps`` cycles, in its own process."""
    return start(
        "client", "--connect", endpoint(port), "--controller", "oa", "--steps", str(steps), *args
    )


class Watcher:
    """Collects the SIPs and events of robot r1 in the test process (callbacks copy only)."""

    def __init__(self, session: zenoh.Session, robot: str = "r1") -> None:
        self.sips: list[Sip] = []
        self.events: list[tuple[float, object]] = []
        self._subs = [
            session.declare_subscriber(
                keys.sip(robot), lambda s: self.sips.append(decode(s.payload.to_bytes(), Sip))
            ),
            session.declare_subscriber(
                keys.event(robot),
                lambda s: self.events.append((time.monotonic(), decode(s.payload.to_bytes()))),
            ),
        ]

    def kinds(self) -> list[str]:
        return [str(e.kind) for _, e in self.events]  # type: ignore[attr-defined]

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()


@pytest.fixture
def realtime_server() -> object:
    port = free_port()
    proc = start_server(
        port, "--world", "table1", "--clock", "realtime", "--speedup", "2", "--watchdog", "2"
    )
    yield port, proc
    stop(proc)


def test_killing_the_client_stops_the_robot_within_the_watchdog_period(
    realtime_server: tuple[int, object],
) -> None:
    port, _ = realtime_server
    client = oa_client(port, 0, "--name", "victim")
    try:
        with session_to(port) as s:
            w = Watcher(s)
            assert wait_until(lambda: len(w.sips) > 20 and w.sips[-1].v > 0.05, 15), (
                "the robot never moved under the client"
            )
            assert w.sips[-1].controller == "victim"
            kill9(client)
            killed = time.monotonic()
            assert wait_until(lambda: w.sips[-1].v == 0.0 and w.sips[-1].controller is None, 2.5)
            stopped = time.monotonic()
            assert stopped - killed <= 2.5
            x = w.sips[-1].x, w.sips[-1].y
            time.sleep(0.5)
            assert (w.sips[-1].x, w.sips[-1].y) == x, "the robot kept moving"
            assert "control" in w.kinds()
            w.close()
    finally:
        if client.poll() is None:
            kill9(client)


def test_watchdog_stops_a_silent_client_and_the_next_command_resumes(
    realtime_server: tuple[int, object],
) -> None:
    port, _ = realtime_server
    with session_to(port) as s:
        w = Watcher(s)
        robot = RobotClient(s, "r1", name="quiet")
        robot.wait_info()
        robot.take_control()
        sent = time.monotonic()
        robot.send(Cmd.VEL, 0.2)  # the last command: the watchdog period starts here
        assert wait_until(lambda: bool(w.sips) and w.sips[-1].v > 0.1, 3)
        assert "watchdog" not in w.kinds()
        assert wait_until(lambda: "watchdog" in w.kinds(), 4), w.kinds()
        t_wd = next(t for t, e in w.events if str(e.kind) == "watchdog")  # type: ignore[attr-defined]
        assert 1.9 <= t_wd - sent <= 3.0, t_wd - sent
        assert wait_until(lambda: w.sips[-1].v == 0.0, 1)
        robot.send(Cmd.PULSE)
        assert wait_until(lambda: "resume" in w.kinds(), 2)
        assert wait_until(lambda: w.sips[-1].v > 0.1, 2), "the setpoint was not resumed"
        robot.close()
        w.close()


@pytest.mark.parametrize("clock", ["lockstep", "realtime"])
def test_a_client_releases_control_by_close_not_by_vanishing(clock: str) -> None:
    """A run's end releases control and waits for the server's confirmation before the client
    goes on (and, here, drops its token and its session), so the token's DELETE cannot overtake
    the CLOSE. Without the wait, 134 of 300 quick sessions were released as "client vanished",
    their STOP and CLOSE refused, and 2 of 5 `hsoc client` runs against a realtime server
    (measured 2026-12-20)."""
    from hsoc.client.daemon import RunConfig, run_controller
    from hsoc.controller.oa import ObstacleAvoidance

    port = free_port()
    extra = ("--speedup", "5") if clock == "realtime" else ()
    server = start_server(port, "--clock", clock, *extra)
    n = 12
    try:
        for _ in range(n):
            with session_to(port) as s:
                c = RobotClient(s, "r1")
                c.wait_info(10.0)
                r = run_controller(c, ObstacleAvoidance(), RunConfig(steps=3, until_done=False))
                assert r.steps == 3
                c.close()
        assert wait_until(lambda: stderr_of(server).count("(closed)") == n, 10), stderr_of(server)
    finally:
        _, err = stop(server)
    assert "client vanished" not in err, err
    assert "refused STOP" not in err and "refused CLOSE" not in err, err


def test_control_is_refused_to_a_second_client(realtime_server: tuple[int, object]) -> None:
    port, _ = realtime_server
    with session_to(port) as s1, session_to(port) as s2:
        a = RobotClient(s1, "r1", name="first")
        b = RobotClient(s2, "r1", name="second")
        a.wait_info()
        b.wait_info()
        a.take_control()
        with pytest.raises(ControlRefused, match="controlled by 'first'"):
            b.take_control()
        w = Watcher(s2)
        b.send(Cmd.VEL, 0.3)  # not in control: refused with an event naming the holder
        assert wait_until(
            lambda: any(
                str(e.kind) == "refused"
                and e.data.get("client") == "second"  # type: ignore[attr-defined]
                and e.data.get("cmd") == "VEL"  # type: ignore[attr-defined]
                for _, e in w.events
            ),
            2,
        )
        a.release_control()
        assert wait_until(lambda: w.sips[-1].controller is None, 2)
        b.take_control()  # free again
        assert b.in_control
        a.close()
        b.close()
        w.close()


def test_garbage_on_the_command_key_is_counted_refused_and_the_server_keeps_stepping(
    realtime_server: tuple[int, object],
) -> None:
    port, proc = realtime_server
    with session_to(port) as s:
        w = Watcher(s)
        robot = RobotClient(s, "r1", name="fuzzer")
        robot.wait_info()
        pub = s.declare_publisher(
            keys.cmd("r1", "fuzzer"), congestion_control=zenoh.CongestionControl.BLOCK
        )
        bad = [
            os.urandom(64),
            b"",
            b"\xc1\xc1",
            msgpack.packb({"v": 1, "type": "cmd", "cmd": "DHEAD", "arg": "left"}),
            msgpack.packb({"v": 7, "type": "cmd", "cmd": "STOP"}),
            msgpack.packb([1, 2, 3]),
            encode(Sip(seq=1, t=0, x=0, y=0, th=0)),  # a valid packet of the wrong type
            msgpack.packb({"v": 1, "type": "cmd", "cmd": "FLY"}),
        ] * 25
        seq0 = w.sips[-1].seq if w.sips else 0
        for i, b in enumerate(bad):
            pub.put(b)
            if i % 25 == 24:
                time.sleep(0.15)  # within the inbox's 64 a sender (test_inbox_bounds: past it)
        assert wait_until(lambda: robot.stats()["bad_packets"] == len(bad), 5)
        stats = robot.stats()
        assert stats["refused"] >= len(bad)
        # each is answered with a refusal event, up to BAD_EVENTS_PER_S a second (the rest are
        # counted only: a flood of garbage must not become a flood of events)
        assert wait_until(lambda: w.kinds().count("refused") >= BAD_EVENTS_PER_S, 3)
        assert wait_until(lambda: w.sips[-1].seq > seq0 + 10, 3), "the server stopped stepping"
        # and it still obeys a valid client
        robot.take_control()
        pub.put(encode(Command(Cmd.VEL, 0.2, client="fuzzer")))
        assert wait_until(lambda: w.sips[-1].v > 0.1, 2)
        assert proc.poll() is None  # type: ignore[attr-defined]
        pub.undeclare()
        robot.close()
        w.close()


def test_client_reports_a_lost_server_and_resumes_when_it_returns() -> None:
    port = free_port()
    args = ("--world", "table1", "--clock", "realtime", "--speedup", "5")
    server = start_server(port, *args)
    client = oa_client(port, 600, "--json", "--timeout", "20")
    try:
        with session_to(port) as s:
            w = Watcher(s)
            assert wait_until(lambda: len(w.sips) > 30 and w.sips[-1].controller, 20)
            w.close()
        kill9(server)
        time.sleep(1.5)
        server = start_server(port, *args)
        out, err = finish(client, 90)
        assert client.returncode == 0, err
        result = json.loads(out.strip().splitlines()[-1])
        assert result["server_losses"] == 1
        assert result["steps"] == 600
        assert "server lost" in err and "server is back" in err
    finally:
        for p in (client, server):
            if p.poll() is None:
                kill9(p)


@pytest.mark.parametrize("attempt", range(4))
def test_a_server_killed_as_it_grants_control_is_waited_for_not_a_failed_run(
    attempt: int,
) -> None:
    """The server dies the moment it grants control: before the grant reaches the client, or
    before the client's first state. Either way the run waits for the server, as it does
    mid-run, and finishes on the restarted one. Without the fix in ``client/daemon.py``'s
    ``_start`` all four attempts fail ("no answer to OPEN within 3.0 s", "no state after taking
    control"); a CI run of 2026-12-20 failed on the second, in the test above."""
    port = free_port()
    args = ("--world", "table1", "--clock", "realtime", "--speedup", "5")
    server = start_server(port, *args)
    granted = threading.Event()

    def on_event(sample: zenoh.Sample) -> None:
        ev = decode(sample.payload.to_bytes(), Event)
        if ev.kind == EventKind.CONTROL and ev.data.get("granted"):
            granted.set()

    client = None
    try:
        with session_to(port) as s:
            sub = s.declare_subscriber(keys.event("r1"), on_event)
            w = Watcher(s)  # connected and routed before the client starts: no grant missed
            assert wait_until(lambda: len(w.sips) > 3, 20), "no SIPs from the server"
            w.close()
            client = oa_client(port, 200, "--json", "--timeout", "20")
            assert granted.wait(30), "no control granted"
            kill9(server)
            sub.undeclare()
        time.sleep(1.0)
        server = start_server(port, *args)
        out, err = finish(client, 90)
        assert client.returncode == 0, err
        result = json.loads(out.strip().splitlines()[-1])
        assert result["steps"] == 200
        assert result["server_losses"] == 1, err
    finally:
        if client is not None and client.poll() is None:
            kill9(client)
        stop(server)


def test_a_lockstep_robot_waits_for_a_slow_client_without_a_watchdog_stop() -> None:
    """In lockstep the robot moves only when its holder steps it, so the watchdog does not stop
    it: a client that takes longer than the watchdog period over one decision (a state saved
    with fsync on a slow disk) gets the run it would have had without the pause. A wall-clock
    stop there zeroed the heading setpoint mid-turn and made a run over zenoh another run."""
    from hsoc.client.daemon import start_control as _start

    port = free_port()
    server = start_server(port, "--world", "open", "--clock", "lockstep", "--watchdog", "0.3")
    try:
        with session_to(port) as s:
            w = Watcher(s)
            robot = RobotClient(s, "r1", name="slow")
            robot.wait_info(10.0)
            robot.take_control(timeout=10.0)

            def drive(pause_at: int | None) -> list[tuple[float, float, float]]:
                # control, SIM_RESET and the state after that reset, as a run starts
                assert isinstance(_start(robot, 0, timeout=10.0, complete_wait=5.0), Update)
                robot.send_many([(Cmd.VEL, 0.3), (Cmd.DHEAD, math.radians(90))])
                poses = []
                for i in range(12):
                    if i == pause_at:
                        time.sleep(1.0)  # more than three watchdog periods between commands
                    robot.send(Cmd.SIM_STEP)
                    u = robot.next_update(timeout=10.0, complete_wait=5.0)
                    assert isinstance(u, Update), u
                    poses.append((u.sip.x, u.sip.y, u.sip.th))
                return poses

            straight = drive(None)
            paused = drive(4)
            assert paused == straight
            assert "watchdog" not in w.kinds(), w.kinds()
            assert robot.stats()["watchdog_stops"] == 0
            robot.close()
            w.close()
    finally:
        stop(server)


def test_the_planners_map_survives_a_server_restart_mid_run(tmp_path: object) -> None:
    """``hsoc client --planner gradient`` keeps its map and plan across a server killed and
    restarted mid-run: the map took every one of the run's scans (a reset when the server
    came back would have left it those since), and the run recorded what acted."""
    from hsoc.client.history import History

    port = free_port()
    args = ("--world", "trap", "--clock", "realtime", "--speedup", "5")
    server = start_server(port, *args)
    steps = 700
    client = start(
        "client",
        "--connect",
        endpoint(port),
        "--controller",
        "cm",
        "--planner",
        "gradient",
        "--steps",
        str(steps),
        "--json",
        "--timeout",
        "20",
        "--data-dir",
        str(tmp_path),
    )
    try:
        with session_to(port) as s:
            w = Watcher(s)
            assert wait_until(lambda: len(w.sips) > 250 and w.sips[-1].controller, 40)
            w.close()
        kill9(server)
        time.sleep(1.5)
        server = start_server(port, *args)
        out, err = finish(client, 120)
        assert client.returncode == 0, err
        result = json.loads(out.strip().splitlines()[-1])
        assert result["server_losses"] == 1 and result["steps"] == steps, result
        record = History(str(tmp_path)).record(result["run_id"])
        assert record is not None and record.summary.controller == "cm+gradient"
        ctl = record.metrics["controller"]
        assert ctl["map_scans"] == steps, ctl
        assert ctl["plans"] >= steps / 5, ctl
    finally:
        for p in (client, server):
            if p.poll() is None:
                kill9(p)
