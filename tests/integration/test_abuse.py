"""A hostile peer against a robot server in its own process (issue 30's findings 2-4).

Each test attacks ``hsoc server sim`` over real zenoh from this process and checks what the
server does: its memory, its loop, what it echoes and logs, and whether a legitimate client
still gets through.
"""

from __future__ import annotations

import os
import threading
import time

import msgpack
import pytest
import zenoh
from zenoh_helpers import free_port, session_to, start_server, stderr_of, stop, wait_until

from hsoc.bench.procs import rss_kib
from hsoc.client.robot import RobotClient
from hsoc.protocol import Cmd, Command, Event, EventKind, Sip, decode, encode, keys
from hsoc.server.control import BAD_EVENTS_PER_S


class Tap:
    """SIPs and events of one robot as they arrive (sizes of the events kept too)."""

    def __init__(self, session: zenoh.Session, robot: str = "r1") -> None:
        self.sips: list[tuple[float, Sip]] = []
        self.events: list[tuple[float, Event, int]] = []

        def on_sip(s: zenoh.Sample) -> None:
            self.sips.append((time.monotonic(), decode(s.payload.to_bytes(), Sip)))

        def on_event(s: zenoh.Sample) -> None:
            data = s.payload.to_bytes()
            self.events.append((time.monotonic(), decode(data, Event), len(data)))

        self._subs = [
            session.declare_subscriber(keys.sip(robot), on_sip),
            session.declare_subscriber(keys.event(robot), on_event),
        ]

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()


def _flood(session: zenoh.Session, key: str, payload: bytes, seconds: float) -> int:
    pub = session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
    n = 0
    end = time.monotonic() + seconds
    try:
        while time.monotonic() < end:
            pub.put(payload)
            n += 1
    finally:
        pub.undeclare()
    return n


def test_a_flood_of_megabyte_commands_costs_no_memory_and_no_legitimate_command() -> None:
    """Finding 2: 1 MB commands from a peer without control took a server from 83 MB to 2.1 GB
    and its loop to 1 step in 14 s. Now each is dropped unread in zenoh's callback (counted),
    the loop keeps its cycle and the holder's commands all arrive."""
    port = free_port()
    server = start_server(port, "--clock", "realtime")
    try:
        with session_to(port) as s, session_to(port) as evil:
            holder = RobotClient(s, "r1", name="holder")
            holder.wait_info(10.0)
            holder.take_control()
            tap = Tap(s)
            time.sleep(0.5)
            before_rss = rss_kib(server.pid)
            before = holder.stats()
            sent = 0
            stop_holder = threading.Event()

            def drive() -> None:
                nonlocal sent
                while not stop_holder.is_set():
                    holder.send(Cmd.VEL, 0.1)
                    sent += 1
                    time.sleep(0.1)

            t = threading.Thread(target=drive)
            t.start()
            t0 = time.monotonic()
            floods = _flood(evil, keys.cmd("r1", "evil"), os.urandom(1 << 20), 4.0)
            stop_holder.set()
            t.join()
            t1 = time.monotonic()
            time.sleep(0.5)
            after = holder.stats()
            after_rss = rss_kib(server.pid)
            during = [sip for at, sip in tap.sips if t0 <= at <= t1]
            tap.close()
            holder.close()
        assert floods > 50, floods
        assert before_rss is not None and after_rss is not None
        assert after_rss - before_rss < 50 * 1024, (before_rss, after_rss, floods)
        assert after["inbox_oversize"] - before["inbox_oversize"] >= floods // 2, after
        assert len(during) >= 0.7 * (t1 - t0) / 0.1, "the loop lost its cycle under the flood"
        assert after["commands"] - before["commands"] == sent, "a holder's command was lost"
    finally:
        stop(server)


def _many_senders(session: zenoh.Session, seconds: float, names: int = 200) -> int:
    """Small commands from ``names`` sender names, round robin: more senders than the inbox
    keeps (found by ``hsoc bench abuse``: a bystander's E-stop then had no place)."""
    pubs = [session.declare_publisher(keys.cmd("r1", f"flood{i}")) for i in range(names)]
    data = [encode(Command(Cmd.VEL, 0.5, client=f"flood{i}")) for i in range(names)]
    n = 0
    end = time.monotonic() + seconds
    try:
        while time.monotonic() < end:
            pubs[n % names].put(data[n % names])
            n += 1
    finally:
        for p in pubs:
            p.undeclare()
    return n


def _stopped(holder: RobotClient, estops_before: int) -> bool:
    st = holder.stats()
    return st["holder"] is None and st["by_cmd"].get("E_STOP", 0) > estops_before


def test_an_e_stop_gets_through_a_flood_from_more_senders_than_the_inbox_keeps() -> None:
    """With 200 sender names flooding the command key, 8 of 8 E-stops from a bystander were
    dropped (the inbox keeps 64 senders, the holder's place reserved). E-stops have their own
    key now, read before any queued command: each stops the robot (the first takes control
    from its holder)."""
    port = free_port()
    server = start_server(port, "--clock", "realtime")
    try:
        with session_to(port) as s, session_to(port) as evil, session_to(port) as bystander:
            holder = RobotClient(s, "r1", name="holder")
            holder.wait_info(10.0)
            holder.take_control()
            done = threading.Event()
            floods = [0]

            def flood() -> None:
                while not done.is_set():
                    floods[0] += _many_senders(evil, 0.5)

            t = threading.Thread(target=flood)
            t.start()
            obeyed = 0
            try:
                time.sleep(1.0)
                for _ in range(5):
                    before = holder.stats()["by_cmd"].get("E_STOP", 0)
                    bystander.put(keys.estop("r1", "bystander"), b"")
                    if wait_until(lambda b=before: _stopped(holder, b), 3):
                        obeyed += 1
            finally:
                done.set()
                t.join()
            st = holder.stats()
            holder.close()
        assert floods[0] > 1000 and st["inbox_dropped"] > 0, (floods, st)
        assert obeyed == 5, f"{obeyed} of 5 E-stops obeyed during the flood"
    finally:
        stop(server)


def test_refusals_echo_and_log_only_a_bounded_part_of_what_a_peer_sent() -> None:
    """Finding 3: a refusal repeated the sender's client name, up to 4 MiB, to every
    subscriber, and every refusal was logged. Now what an event echoes is clipped and the log
    is rate-limited."""
    port = free_port()
    server = start_server(port, "--clock", "realtime")
    try:
        with session_to(port) as s:
            tap = Tap(s)
            robot = RobotClient(s, "r1", name="watcher")
            robot.wait_info(10.0)
            big_name = msgpack.packb(
                {"v": 1, "type": "cmd", "cmd": "VEL", "arg": 0.1, "client": "x" * 10_000}
            )
            big_world = encode(Command(Cmd.SIM_LOAD_WORLD, "w" * 5000, client="evil"))
            not_held = encode(Command(Cmd.VEL, 0.3, client="evil"))
            pub = s.declare_publisher(
                keys.cmd("r1", "evil"), congestion_control=zenoh.CongestionControl.BLOCK
            )
            n = 0
            for i in range(600):
                pub.put((big_name, big_world, not_held)[i % 3])
                n += 1
                if i % 30 == 29:
                    time.sleep(0.1)  # within the inbox's bound: every one is read and refused
            assert wait_until(lambda: robot.stats()["refused"] >= n, 15), robot.stats()
            pub.undeclare()
            refusals = [(e, size) for _, e, size in tap.events if e.kind == EventKind.REFUSED]
            tap.close()
            robot.close()
        # the commands refused for not holding control are all answered; the undecodable
        # ones at most BAD_EVENTS_PER_S a second
        held = [e for e, _ in refusals if e.data.get("cmd") == "VEL"]
        assert len(held) == n // 3 and len(refusals) - len(held) >= BAD_EVENTS_PER_S
        assert max(size for _, size in refusals) < 1024, max(size for _, size in refusals)
        assert {e.data["client"] for e, _ in refusals} == {"evil"}
        log = stderr_of(server)
        assert log.count("refused") + log.count("bad command payload") < 60, log[-2000:]
    finally:
        stop(server)


def _steps(tap: Tap, after_seq: int) -> int:
    """SIPs of cycles after ``after_seq`` (by the SIP's own count: SIPs and events travel on
    different keys, so their arrival order here is not the server's)."""
    return sum(1 for _, sip in tap.sips if sip.seq > after_seq)


@pytest.mark.parametrize("robots", [1, 2])
def test_a_long_sim_step_leaves_an_e_stop_other_robots_and_sigterm_their_turn(
    robots: int,
) -> None:
    """Finding 4: ``SIM_STEP 1000000`` ran all its steps before anything else: another
    client's E-stop waited, SIGTERM needed a second signal, and in a multi-robot server the
    other robots got no SIPs. Now a SIM_STEP asks for at most 1000 cycles and they run one a
    loop turn, with everything else handled between."""
    port = free_port()
    extra = ("--robots", "2") if robots == 2 else ()
    server = start_server(port, "--clock", "lockstep", *extra)
    try:
        with session_to(port) as s, session_to(port) as other:
            tap = Tap(s)
            holder = RobotClient(s, "r1", name="stepper")
            holder.wait_info(10.0)
            holder.take_control()
            holder.send(Cmd.SIM_STEP, 1001)  # over the cap: refused, nothing runs
            assert wait_until(
                lambda: any("1000" in str(e.data.get("reason")) for _, e, _ in tap.events), 5
            )
            r2 = None
            if robots == 2:  # ready before r1's thousand start: r2's step goes between them
                r2 = RobotClient(other, "r2", name="second")
                r2.wait_info(10.0)
                r2.take_control()
                r2.next_update(timeout=5.0)  # its state after the grant
            e_stop = RobotClient(other, "r1", name="e-stopper")
            holder.send(Cmd.SIM_STEP, 1000)
            assert wait_until(lambda: len(tap.sips) > 20, 10), "the steps do not run"
            if r2 is not None:
                r2.send(Cmd.SIM_STEP)
                u = r2.next_update(timeout=5.0)
                assert u is not None, "robot r2 got no SIP while r1 stepped"
                r1_then = max(sip.seq for _, sip in tap.sips)
                assert r1_then < 1000, "r2 waited for r1's steps"
            e_stop.send(Cmd.E_STOP)
            assert wait_until(
                lambda: any(
                    e.kind == EventKind.CONTROL and e.data.get("granted") is False
                    for _, e, _ in tap.events
                ),
                5,
            ), "the E-stop was not obeyed"
            released = next(  # the cycle the release happened in
                e.seq
                for _, e, _ in tap.events
                if e.kind == EventKind.CONTROL and e.data.get("granted") is False
            )
            time.sleep(0.5)
            st = e_stop.stats()
            late = _steps(tap, released)
            tap.close()
            e_stop.close()
            holder.close()
            if r2 is not None:
                r2.close()
        assert late <= 1, f"{late} steps after the E-stop"
        assert st["steps_pending"] == 0 and st["steps"] < 1000, st
    finally:
        _, err = stop(server)
    assert server.returncode == 0 and "still running" not in err, err[-2000:]
