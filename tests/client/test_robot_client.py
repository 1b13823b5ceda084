"""``RobotClient.next_update``: a SIP waits for its own cycle's scan, over a real zenoh session."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest
import zenoh

from hsoc.client.robot import COMPLETE_WAIT_S, LOCKSTEP_COMPLETE_WAIT_S, RobotClient, Update
from hsoc.protocol import EventKind, RangeScan, Sip, encode, keys
from hsoc.protocol.zconf import ZenohOptions, open_session

RID = "r1"


@pytest.fixture
def session() -> Iterator[zenoh.Session]:
    s = open_session(ZenohOptions(listen=[], connect=[]))
    yield s
    s.close()


def _scan(seq: int) -> RangeScan:
    angles = np.radians([90.0, 0.0, -90.0]).astype(np.float32)
    return RangeScan(seq, 0.1 * seq, "sonar", np.full(3, float(seq), np.float32), angles, 5.0)


def _sip(seq: int) -> Sip:
    return Sip(seq=seq, t=0.1 * seq, x=0.0, y=0.0, th=0.0)


@pytest.mark.parametrize("lockstep", [False, True])
def test_a_sip_waits_for_its_cycles_scan_as_long_as_the_clock_allows(
    session: zenoh.Session, lockstep: bool
) -> None:
    """SIP 2 is published at once and its scan 0.5 s later (a loaded machine). With the
    realtime wait (COMPLETE_WAIT_S, 0.2 s) the update goes on with cycle 1's scan, counted in
    ``incomplete``; with lockstep's (LOCKSTEP_COMPLETE_WAIT_S) it waits for cycle 2's scan, so
    the decision is the one an in-process run makes."""
    sip_pub = session.declare_publisher(keys.sip(RID))
    scan_pub = session.declare_publisher(keys.ranges(RID))
    client = RobotClient(session, RID)
    late: threading.Timer | None = None
    try:
        scan_pub.put(encode(_scan(1)))
        sip_pub.put(encode(_sip(1)))
        first = client.next_update(timeout=5.0)
        assert isinstance(first, Update) and first.scans["sonar"].seq == 1
        late = threading.Timer(0.5, lambda: scan_pub.put(encode(_scan(2))))
        late.start()
        sip_pub.put(encode(_sip(2)))
        wait = LOCKSTEP_COMPLETE_WAIT_S if lockstep else COMPLETE_WAIT_S
        t0 = time.monotonic()
        second = client.next_update(timeout=5.0, complete_wait=wait)
        waited = time.monotonic() - t0
        assert isinstance(second, Update) and second.sip.seq == 2
        if lockstep:
            assert second.scans["sonar"].seq == 2 and client.incomplete == 0
            assert waited < LOCKSTEP_COMPLETE_WAIT_S  # it went on as soon as the scan came
        else:
            assert second.scans["sonar"].seq == 1 and client.incomplete == 1
    finally:
        if late is not None:
            late.cancel()
            late.join()
        client.close()
        sip_pub.undeclare()
        scan_pub.undeclare()


def test_a_run_starts_on_its_own_reset_not_on_a_reset_the_server_published_before(
    session: zenoh.Session,
) -> None:
    """A client subscribed before a lockstep server starts receives the server's own start-up
    state, whose events hold a RESET too (the server's seed). ``_start`` must hand on the state
    after the reset it asked for: deciding on the start-up state (another seed's sonar noise)
    made ``hsoc client`` another run than the in-process one (the harness test's 4 captures
    against 2, in 13 of 19 runs of its client here)."""
    from hsoc.client.daemon import LOCKSTEP_COMPLETE_WAIT_S as WAIT
    from hsoc.client.daemon import start_control as _start
    from hsoc.server.core import RobotServer
    from hsoc.server.sim import Simulator
    from hsoc.server.simbackend import SimBackend

    client = RobotClient(session, RID, name="first")
    sim = Simulator("table3", ranger="sonar", model="realistic", seed=0)
    server = RobotServer(session, RID, SimBackend(sim), clock="lockstep")
    stop = threading.Event()
    loop = threading.Thread(target=server.run, args=(stop,), daemon=True)
    loop.start()
    try:
        client.wait_info(10.0)
        # the start-up state (and its RESET) is in before the run takes control
        deadline = time.monotonic() + 5.0
        while client._q.empty() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert not client._q.empty(), "the server's start-up state never came"
        u = _start(client, 1, complete_wait=WAIT)
        assert isinstance(u, Update)
        resets = [e.data.get("seed") for e in u.events if e.kind == EventKind.RESET]
        assert resets == [1], [(e.kind, e.n, e.data) for e in u.events]
        ref = Simulator("table3", ranger="sonar", model="realistic", seed=0).reset(seed=1)
        assert np.array_equal(u.scans["sonar"].ranges, ref.scans[0].ranges)
        assert u.sip.nev >= max(e.n for e in u.events)
    finally:
        client.close()
        stop.set()
        loop.join(10)


def test_a_sip_overtaken_by_a_reset_goes_on_without_waiting_for_a_scan_that_cannot_come(
    session: zenoh.Session,
) -> None:
    """The grant's state (SIP 3) and a SIM_RESET's (SIP 0, its scan seq 0) both in before the
    client looks: the client files the latest scan of each ranger, the reset's, and cycle 3's
    will never come. The update for SIP 3 must go on at once (``incomplete``), not wait out the
    lockstep wait for it: waiting made 1 of 10-30 quick runs fail with "no state after taking
    control" (2026-12-24)."""
    sip_pub = session.declare_publisher(keys.sip(RID))
    scan_pub = session.declare_publisher(keys.ranges(RID))
    client = RobotClient(session, RID)
    try:
        scan_pub.put(encode(_scan(3)))
        sip_pub.put(encode(_sip(3)))
        scan_pub.put(encode(_scan(0)))
        sip_pub.put(encode(_sip(0)))
        deadline = time.monotonic() + 5.0
        while client._q.qsize() < 2 and time.monotonic() < deadline:
            time.sleep(0.01)
        client._drain_channels()
        assert client._scans["sonar"].seq == 0  # the latest scan, the reset's
        t0 = time.monotonic()
        first = client.next_update(timeout=5.0, complete_wait=60.0)
        assert time.monotonic() - t0 < 30.0, "it waited for cycle 3's scan"
        assert isinstance(first, Update) and first.sip.seq == 3 and client.incomplete == 1
        second = client.next_update(timeout=5.0, complete_wait=60.0)
        assert isinstance(second, Update) and second.sip.seq == 0
        assert second.scans["sonar"].seq == 0 and client.incomplete == 1
    finally:
        client.close()
        sip_pub.undeclare()
        scan_pub.undeclare()
