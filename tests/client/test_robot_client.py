"""``RobotClient.next_update``: a SIP waits for its own cycle's scan, over a real zenoh session."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest
import zenoh

from client.robot import COMPLETE_WAIT_S, LOCKSTEP_COMPLETE_WAIT_S, RobotClient, Update
from hsoc.zconf import ZenohOptions, open_session
from protocol import RangeScan, Sip, encode, keys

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
