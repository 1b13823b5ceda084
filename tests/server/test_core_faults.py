"""The server core under a failing backend and a non-simulator backend (one process, real zenoh).

The backend here is the real simulator wrapped so that a test can make it fail: a broken device
cannot be had any other way.
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
import zenoh
from zenoh_helpers import wait_until

from hsoc.client.robot import RobotClient
from hsoc.protocol import Cmd, Event, EventKind, decode, keys
from hsoc.protocol.zconf import ZenohOptions, open_session
from hsoc.server.core import RobotServer
from hsoc.server.sim import Simulator, StepOutput, load_world
from hsoc.server.simbackend import SimBackend


class BrokenSim(SimBackend):
    """A simulator whose step fails while ``broken`` is set; optionally posing as a Pioneer."""

    def __init__(self, kind: str = "sim") -> None:
        super().__init__(Simulator(load_world("open")))
        self.kind = kind
        self.broken = False

    def step(self) -> StepOutput:
        if self.broken:
            raise OSError("serial link lost")
        return super().step()


@pytest.fixture
def session() -> Iterator[zenoh.Session]:
    s = open_session(ZenohOptions(listen=[], connect=[]))
    yield s
    s.close()


class _Stop(threading.Event):
    """The server loop's stop event; ``set`` also waits for the loop to end, so that no test
    closes the session under a server still publishing (a ``session closed`` in its thread)."""

    def __init__(self) -> None:
        super().__init__()
        self.thread: threading.Thread | None = None

    def set(self) -> None:
        super().set()
        if self.thread is not None:
            self.thread.join(10)


def _serve(
    session: zenoh.Session, backend: BrokenSim, **kw: Any
) -> tuple[RobotServer, threading.Event]:
    server = RobotServer(session, "r1", backend, clock="realtime", speedup=10, **kw)
    stop = _Stop()
    stop.thread = threading.Thread(target=server.run, args=(stop,), daemon=True)
    stop.thread.start()
    return server, stop


def test_a_failing_backend_gives_fault_events_and_the_server_keeps_serving(
    session: zenoh.Session,
) -> None:
    backend = BrokenSim()
    server, stop = _serve(session, backend)
    events: list[Event] = []
    sub = session.declare_subscriber(
        keys.event("r1"), lambda s: events.append(decode(s.payload.to_bytes(), Event))
    )
    try:
        robot = RobotClient(session, "r1")
        robot.wait_info()
        steps = server.stats.steps
        backend.broken = True
        assert wait_until(lambda: server.stats.faults >= 5, 3)
        faults = [e for e in events if e.kind == EventKind.FAULT]
        assert faults and "serial link lost" in str(faults[0].data["message"])
        backend.broken = False
        assert wait_until(lambda: server.stats.steps > steps + 5, 3)
        robot.close()
    finally:
        sub.undeclare()
        stop.set()


def test_simulator_commands_are_refused_by_a_real_robot(session: zenoh.Session) -> None:
    backend = BrokenSim(kind="pioneer")
    _server, stop = _serve(session, backend)
    try:
        robot = RobotClient(session, "r1", name="me")
        robot.wait_info()
        robot.take_control()
        robot.send(Cmd.SIM_RESET, 1)
        deadline = time.monotonic() + 3
        refused = None
        while refused is None and time.monotonic() < deadline:
            u = robot.next_update(0.2)
            for e in getattr(u, "events", []):
                if e.kind == EventKind.REFUSED:
                    refused = e
        assert refused is not None
        assert "needs a simulator" in str(refused.data["reason"])
        robot.close()
    finally:
        stop.set()


def test_lockstep_needs_a_simulator(session: zenoh.Session) -> None:
    with pytest.raises(ValueError, match="only a simulator"):
        RobotServer(session, "r1", BrokenSim(kind="pioneer"), clock="lockstep")


def test_any_client_may_emergency_stop_and_the_holder_loses_control(
    session: zenoh.Session,
) -> None:
    backend = BrokenSim()
    server, stop = _serve(session, backend)
    try:
        driver = RobotClient(session, "r1", name="driver")
        driver.wait_info()
        driver.take_control()
        driver.send(Cmd.VEL, 0.3)
        assert wait_until(lambda: backend.sim.observe().sip.v > 0.1, 3)
        bystander = RobotClient(session, "r1", name="operator")
        bystander.wait_info()
        bystander.send(Cmd.E_STOP)
        assert wait_until(lambda: server.holder is None, 3)
        assert wait_until(lambda: abs(backend.sim.observe().sip.v) < 1e-9, 3)
        driver.send(Cmd.VEL, 0.3)  # the former holder's commands are refused now
        time.sleep(0.5)
        assert abs(backend.sim.observe().sip.v) < 1e-9
        assert server.stats.by_cmd.get("E_STOP") == 1
        assert wait_until(lambda: driver.next_update(0.1) is not None and not driver.in_control, 3)
        bystander.close()
        driver.close()
    finally:
        stop.set()


def test_a_silent_holder_loses_control_after_its_lease(session: zenoh.Session) -> None:
    """Issue 30, finding 7 (part): a holder that went silent kept the robot until someone
    E-stopped it. Past the lease (realtime) the server releases it, and another may OPEN."""
    server, stop = _serve(session, BrokenSim(), lease=1.0)
    try:
        silent = RobotClient(session, "r1", name="silent")
        silent.wait_info()
        silent.take_control()
        silent.send(Cmd.VEL, 0.2)
        assert server.holder == "silent" or wait_until(lambda: server.holder == "silent", 3)
        assert wait_until(lambda: server.holder is None, 5), "the silent holder kept control"
        other = RobotClient(session, "r1", name="other")
        other.wait_info()
        other.take_control()
        assert server.holder == "other"
        other.close()
        silent.close()
    finally:
        stop.set()


def test_a_deceleration_under_the_floor_is_refused_so_stop_still_stops(
    session: zenoh.Session,
) -> None:
    """Issue 30, finding 11: SETA -0.0001 made STOP and the watchdog let the robot coast."""
    backend = BrokenSim()
    server, stop = _serve(session, backend)
    try:
        driver = RobotClient(session, "r1", name="driver")
        driver.wait_info()
        driver.take_control()
        for cmd, arg in [(Cmd.SETA, -0.0001), (Cmd.SETRA, -0.01), (Cmd.SETA, -0.2)]:
            driver.send(cmd, arg)
        assert wait_until(lambda: backend.sim._drive.decel == pytest.approx(0.2), 3)  # the last
        assert server.stats.refused == 2 and server.stats.by_cmd.get("SETA") == 2
        assert backend.sim._drive.decel == pytest.approx(0.2)  # the one above the floor applied
        driver.close()
    finally:
        stop.set()


def test_an_unanswered_open_is_sent_again_until_the_server_answers(
    session: zenoh.Session,
) -> None:
    """OPEN sent before the server listens (as when a router restarts in flight) is not lost."""
    robot = RobotClient(session, "r1", name="early")
    result: list[BaseException | None] = []

    def take() -> None:
        try:
            robot.take_control(timeout=6.0)
            result.append(None)
        except BaseException as e:
            result.append(e)

    t = threading.Thread(target=take)
    t.start()
    time.sleep(1.2)  # the first OPEN and one resend go nowhere
    server, stop = _serve(session, BrokenSim())
    try:
        t.join(10)
        assert result == [None]
        assert server.holder == "early"
        robot.close()
    finally:
        stop.set()


class SlowSim(BrokenSim):
    """A simulator whose step takes ``delay`` s (a slow device or an overloaded host)."""

    def __init__(self, delay: float) -> None:
        super().__init__()
        self.delay = delay

    def step(self) -> StepOutput:
        time.sleep(self.delay)
        return super().step()


def test_stats_report_how_late_realtime_cycles_start(session: zenoh.Session) -> None:
    """Cycle lateness is the loop's jitter: small for a quick backend, a cycle or more for one
    slower than its period (0.01 s at speed-up 10)."""
    figures = []
    for backend in (BrokenSim(), SlowSim(0.03)):
        server, stop = _serve(session, backend)
        try:
            assert wait_until(lambda s=server: s.stats.steps >= 40, 10)
            figures.append(server.stats_snapshot())
            # stats/reset answers, then starts a new window
            replies = list(session.get(keys.stats_reset("r1"), timeout=3))
            assert replies and replies[0].ok is not None
            assert server.stats_snapshot().get("cycle_samples", 0) < figures[-1]["cycle_samples"]
        finally:
            stop.set()
            time.sleep(0.1)
    quick, slow = figures
    for f in figures:
        p50, p99, top = (f[f"cycle_late_{k}_ms"] for k in ("p50", "p99", "max"))
        assert isinstance(p50, float) and 0 <= p50 <= p99 <= top
    assert slow["cycle_late_p50_ms"] > 5.0
    assert quick["cycle_late_p50_ms"] < slow["cycle_late_p50_ms"]


@contextlib.contextmanager
def _signal_outlasting(wait: float, put: Callable[[], None]) -> Iterator[threading.Event]:
    """Send this (main) thread a signal 10 ms into a ``wait`` s wait whose handler runs past the
    wait's deadline, and ``put`` something 3 s later: the event yielded is set just before that
    late put. A wait that is not stuck has returned long before."""
    old = signal.signal(signal.SIGUSR2, lambda *_: time.sleep(2 * wait))
    late = threading.Event()
    main = threading.main_thread().ident
    assert main is not None

    def put_late() -> None:
        late.set()
        put()

    timers = [
        threading.Timer(0.01, signal.pthread_kill, (main, signal.SIGUSR2)),
        threading.Timer(3.0, put_late),
    ]
    for t in timers:
        t.start()
    try:
        yield late
    finally:
        for t in timers:
            t.cancel()
        signal.signal(signal.SIGUSR2, old)


def test_a_signal_landing_in_the_idle_poll_does_not_hang_the_lockstep_loop(
    session: zenoh.Session,
) -> None:
    """CPython's SimpleQueue.get(timeout) waits for the next put when a signal's handling
    outlasts its deadline: a SIGTERM in a lockstep server's idle poll hung it for good."""
    server = RobotServer(session, "r1", SimBackend(Simulator(load_world("open"))), clock="lockstep")
    server.open()  # before the signal is scheduled: it must land in the poll
    late_command = ("control", ("a/b", True))
    try:
        with _signal_outlasting(0.05, lambda: server._inbox.put(late_command)) as late:
            assert server.poll(block=0.05) == 0
            assert not late.is_set(), "the poll waited past its deadline for the next command"
    finally:
        server.close()


def test_a_signal_landing_in_the_clients_wait_for_a_sip_does_not_hang_it(
    session: zenoh.Session,
) -> None:
    """The same fault in the client: ``_take`` waits for the next SIP with a timeout."""
    client = RobotClient(session, "nobody-here")
    try:
        with _signal_outlasting(0.05, lambda: client._q.put(("alive", True))) as late:
            assert client._take(0.05) is None
            assert not late.is_set(), "the wait for a SIP went past its deadline"
    finally:
        client.close()
