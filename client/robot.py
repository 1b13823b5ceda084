"""The Saphira-like client library: one robot, by id, over zenoh.

::

    robot = RobotClient(session, "r1", name="me")
    info = robot.wait_info(timeout=5.0)       # NoServerError if nobody answers
    robot.take_control()                      # ControlRefused if another client holds it
    robot.send(Cmd.VEL, 0.3)
    for update in robot.updates(timeout=1.0):  # SIPs, with the scans and events of their cycle
        robot.send(Cmd.DHEAD, 0.1)

Zenoh callbacks only copy payload bytes into one queue; decoding happens on the caller's thread,
so a slow consumer never stalls zenoh. The server's liveliness token tells when it vanishes and
when it returns; :meth:`updates` yields ``Lost``/``Back`` markers for both.
"""

from __future__ import annotations

import logging
import queue
import time
import uuid
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import msgpack
import zenoh

from protocol import (
    Cmd,
    Command,
    Event,
    EventKind,
    ProtocolError,
    RangeScan,
    RobotInfo,
    Sip,
    WorldDescription,
    decode,
    encode,
    keys,
)

log = logging.getLogger(__name__)

#: How long a SIP waits for the scan and events of its own cycle that are still in flight.
COMPLETE_WAIT_S = 0.2


class ClientError(RuntimeError):
    """Base of the client library's errors."""


class NoServerError(ClientError):
    """No robot server answered."""


class ControlRefused(ClientError):
    """The server would not give control (another client holds it)."""


@dataclass(slots=True)
class Update:
    """One cycle: a SIP, the latest scan of each device, the events since the last update."""

    sip: Sip
    scans: dict[str, RangeScan]
    events: list[Event] = field(default_factory=list)


@dataclass(slots=True)
class Lost:
    """The robot server's liveliness token went away."""

    robot_id: str


@dataclass(slots=True)
class Back:
    """The robot server is back (a new process, or the link recovered)."""

    robot_id: str


class RobotClient:
    """A connection to one robot. Use from one thread; close() (or ``with``) when done."""

    def __init__(self, session: zenoh.Session, robot_id: str, name: str | None = None) -> None:
        self.session = session
        self.robot_id = keys.check_id(robot_id)
        self.name = keys.check_id(name or f"client-{uuid.uuid4().hex[:8]}", "client name")
        self.info: RobotInfo | None = None
        self.alive = False
        self.bad_packets = 0
        self.in_control = False
        self._lost = False
        self._n = 0
        self._q: queue.SimpleQueue[tuple[str, Any]] = queue.SimpleQueue()
        self._scans: dict[str, RangeScan] = {}
        self._events: list[Event] = []
        self._stash: deque[Sip | Lost | Back] = deque()
        self._event_n = 0  # highest Event.n received
        self._synced = False  # a SIP has been taken: later ones announce their events
        self._control_token: Any = None
        q = self._q

        def on_sip(s: zenoh.Sample) -> None:
            q.put(("sip", s.payload.to_bytes()))

        def on_ranges(s: zenoh.Sample) -> None:
            q.put(("ranges", s.payload.to_bytes()))

        def on_event(s: zenoh.Sample) -> None:
            q.put(("event", s.payload.to_bytes()))

        def on_alive(s: zenoh.Sample) -> None:
            q.put(("alive", s.kind == zenoh.SampleKind.PUT))

        rid = self.robot_id
        self._pub = session.declare_publisher(
            keys.cmd(rid), congestion_control=zenoh.CongestionControl.BLOCK, express=True
        )
        self._entities: list[Any] = [
            session.declare_subscriber(keys.sip(rid), on_sip),
            session.declare_subscriber(keys.ranges(rid), on_ranges),
            session.declare_subscriber(keys.event(rid), on_event),
            session.liveliness().declare_subscriber(keys.alive(rid), on_alive, history=True),
            self._pub,
        ]

    # ------------------------------------------------------------ queries

    def _get_one(self, key: str, timeout: float) -> bytes:
        for reply in self.session.get(key, timeout=timeout):
            if reply.ok is not None:
                return reply.ok.payload.to_bytes()
            err = reply.err.payload.to_string() if reply.err is not None else "error"
            raise ClientError(f"{key}: {err}")
        raise NoServerError(f"no robot server answered on {key}")

    def wait_info(self, timeout: float = 5.0) -> RobotInfo:
        """Ask the server who it is, retrying until ``timeout``; NoServerError if nobody answers."""
        deadline = time.monotonic() + timeout
        last: Exception | None = None
        while True:
            try:
                info = decode(self._get_one(keys.info(self.robot_id), 1.0), RobotInfo)
                self.info = info
                self.alive = True
                return info
            except (NoServerError, ProtocolError) as e:
                last = e
            if time.monotonic() >= deadline:
                raise NoServerError(
                    f"robot {self.robot_id!r}: no server answered within {timeout:.1f} s "
                    f"(is `hsoc server sim --robot {self.robot_id}` running, and are --connect/"
                    f"--listen endpoints right?) [{last}]"
                )
            time.sleep(0.1)

    def stats(self, timeout: float = 2.0) -> dict[str, Any]:
        """The server's counters (commands, bad packets, refusals, latency percentiles)."""
        data = msgpack.unpackb(self._get_one(keys.stats(self.robot_id), timeout))
        if not isinstance(data, dict):
            raise ClientError(f"robot {self.robot_id!r}: stats reply is not a map")
        return data

    def world(self, timeout: float = 2.0) -> WorldDescription:
        return decode(self._get_one(keys.world(self.robot_id), timeout), WorldDescription)

    # ------------------------------------------------------------ commands

    def send(self, cmd: Cmd, arg: float | int | str | tuple[float, ...] | None = None) -> None:
        """Publish a command (reliable, blocking congestion control: commands are never dropped)."""
        self._n += 1
        self._pub.put(encode(Command(cmd=cmd, arg=arg, client=self.name, n=self._n)))

    @property
    def commands_sent(self) -> int:
        return self._n

    def take_control(self, timeout: float = 3.0) -> None:
        """Send OPEN and wait for the grant; declare our control liveliness token."""
        self.send(Cmd.OPEN)
        deadline = time.monotonic() + timeout
        seen = len(self._events)
        while True:
            for ev in self._events[seen:]:
                mine = ev.data.get("client") == self.name
                if ev.kind == EventKind.CONTROL and mine and ev.data.get("granted"):
                    self.in_control = True
                    if self._control_token is None:
                        self._control_token = self.session.liveliness().declare_token(
                            keys.control(self.robot_id, self.name)
                        )
                    return
                if ev.kind == EventKind.REFUSED and mine and ev.data.get("cmd") == "OPEN":
                    raise ControlRefused(f"robot {self.robot_id!r}: {ev.data.get('reason')}")
            seen = len(self._events)
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise NoServerError(
                    f"robot {self.robot_id!r}: no answer to OPEN within {timeout:.1f} s"
                )
            self._take(remaining)

    def release_control(self) -> None:
        if self.in_control:
            try:
                self.send(Cmd.STOP)
                self.send(Cmd.CLOSE)
            except zenoh.ZError:
                pass
        self.in_control = False
        if self._control_token is not None:
            self._control_token.undeclare()
            self._control_token = None

    # ------------------------------------------------------------ receiving

    def _decode(self, kind: str, data: bytes) -> Sip | Event | RangeScan | None:
        try:
            if kind == "sip":
                return decode(data, Sip)
            if kind == "event":
                return decode(data, Event)
            return decode(data, RangeScan)
        except ProtocolError as e:
            self.bad_packets += 1
            log.warning("robot %s: bad %s packet: %s", self.robot_id, kind, e)
            return None

    def _take(self, timeout: float) -> Sip | Event | RangeScan | Lost | Back | None:
        """Take one item off the queue (waiting up to ``timeout``) and file it.

        Scans update :attr:`_scans`, events are appended to :attr:`_events`, SIPs and markers are
        stashed for :meth:`next_update`. Returns what was taken, or None on timeout.
        """
        try:
            if timeout > 0:
                kind, payload = self._q.get(timeout=timeout)
            else:
                kind, payload = self._q.get_nowait()
        except queue.Empty:
            return None
        if kind == "alive":
            marker = self._liveliness(payload)
            if marker is not None:
                self._stash.append(marker)
            return marker
        pkt = self._decode(kind, payload)
        if isinstance(pkt, RangeScan):
            self._scans[pkt.device] = pkt
        elif isinstance(pkt, Event):
            self._events.append(pkt)
            self._event_n = max(self._event_n, pkt.n)
        elif isinstance(pkt, Sip):
            self._stash.append(pkt)
        return pkt

    def _liveliness(self, alive: bool) -> Lost | Back | None:
        """Track the server's token; a marker only for a loss, or a return after a loss."""
        was = self.alive
        self.alive = alive
        if was and not alive:
            self._lost = True
            self.in_control = False  # a restarted server knows nothing of our control
            self._synced = False  # a new server counts its events and cycles from 0
            self._event_n = 0
            self._scans.clear()
            return Lost(self.robot_id)
        if alive and not was and self._lost:
            self._lost = False
            return Back(self.robot_id)
        return None

    def next_update(
        self, timeout: float = 1.0, latest: bool = False
    ) -> Update | Lost | Back | None:
        """The next SIP with its cycle's scans and events; a Lost/Back marker; or None on timeout.

        SIPs, scans and events arrive on different keys (and zenoh threads), so a SIP can overtake
        its cycle's scan or events; the SIP says how many events precede it (``nev``) and the scan
        carries the SIP's ``seq``, and this waits (briefly) until both are in. With ``latest``,
        older SIPs already queued are skipped (realtime: decide on fresh data).
        """
        deadline = time.monotonic() + max(0.0, timeout)
        while not self._stash:
            if self._take(deadline - time.monotonic()) is None:
                return None
        if latest:
            while self._take(0) is not None:  # drain what is queued: the freshest SIP wins
                pass
            st = self._stash
            while len(st) > 1 and isinstance(st[0], Sip) and isinstance(st[1], Sip):
                st.popleft()
        first = self._stash.popleft()
        if not isinstance(first, Sip):
            return first
        sip = first
        complete_by = time.monotonic() + COMPLETE_WAIT_S
        while not self._complete(sip):
            if self._take(complete_by - time.monotonic()) is None:
                log.debug("robot %s: SIP %d incomplete after wait", self.robot_id, sip.seq)
                break
        if not self._synced:  # events before our first SIP may predate our subscription
            self._synced = True
            self._event_n = max(self._event_n, sip.nev)
        events = self._events
        self._events = []
        return Update(sip=sip, scans=dict(self._scans), events=events)

    def _complete(self, sip: Sip) -> bool:
        """Have we the events announced by ``sip`` and each known ranger's scan of its cycle?"""
        if self._synced and sip.nev > self._event_n:
            return False
        devices = [g.device for g in self.info.sensors] if self.info else list(self._scans)
        for dev in devices:
            scan = self._scans.get(dev)
            if scan is None or scan.seq < sip.seq:
                return False
        return True

    def updates(self, timeout: float = 1.0, latest: bool = False) -> Iterator[Update | Lost | Back]:
        """Iterate updates forever (until the caller breaks); timeouts are skipped."""
        while True:
            u = self.next_update(timeout, latest)
            if u is not None:
                yield u

    # ------------------------------------------------------------ lifetime

    def close(self) -> None:
        self.release_control()
        for ent in self._entities:
            try:
                ent.undeclare()
            except zenoh.ZError:
                pass
        self._entities = []

    def __enter__(self) -> RobotClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
