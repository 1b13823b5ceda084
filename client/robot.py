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

from hsoc.protocol import (
    Cmd,
    Command,
    CommandBatch,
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
#: The same wait in lockstep, where a decision on the last cycle's scan would make the run
#: another run (the server does not step until the client does, so there is no hurry): on a
#: loaded 2-core machine a scan once came more than COMPLETE_WAIT_S after its SIP.
LOCKSTEP_COMPLETE_WAIT_S = 5.0
#: Poll period while waiting on the channels (control grant, a late scan): rare paths only.
POLL_S = 0.002
#: How often take_control repeats an unanswered OPEN (s).
OPEN_RESEND_S = 0.5
#: How long release_control() (and so close()) waits for the server to confirm a CLOSE.
RELEASE_WAIT_S = 0.5
#: Scans kept between two reads (a few cycles of every device); older ones are dropped.
RANGES_RING = 16
#: Events buffered between two reads. Full, it would stall this session's receive path, so it is
#: generous: a client reads them every cycle.
EVENTS_FIFO = 10_000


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
        #: SIPs handed on without their cycle's scan or events (``next_update``'s wait ran out)
        self.incomplete = 0
        self.in_control = False
        #: ``Event.n`` of the last control grant: events after it answer our commands since
        self.granted_n = 0
        self._lost = False
        self._n = 0
        # queue.Queue, not SimpleQueue, whose get(timeout=...) can block past its deadline when
        # a signal lands in it (server/core.py, RobotServer._inbox)
        self._q: queue.Queue[tuple[str, Any]] = queue.Queue()
        self._scans: dict[str, RangeScan] = {}
        self._events: list[Event] = []
        self._stash: deque[Sip | Lost | Back] = deque()
        self._event_n = 0  # highest Event.n received
        self._synced = False  # a SIP has been taken: later ones announce their events
        self._control_token: Any = None
        q = self._q

        def on_sip(s: zenoh.Sample) -> None:
            q.put(("sip", s.payload.to_bytes()))

        def on_alive(s: zenoh.Sample) -> None:
            q.put(("alive", s.kind == zenoh.SampleKind.PUT))

        rid = self.robot_id
        self._pub = session.declare_publisher(
            keys.cmd(rid, self.name),
            congestion_control=zenoh.CongestionControl.BLOCK,
            express=keys.EXPRESS,
        )
        # Scans and events go into channels that zenoh's receive task fills in arrival order, so
        # by the time the SIP's callback has queued it, its cycle's scan and events are there:
        # one thread wake-up per cycle. A ring keeps only fresh scans; events must not be lost.
        self._ranges_ch = session.declare_subscriber(
            keys.ranges(rid), zenoh.handlers.RingChannel(RANGES_RING)
        )
        self._events_ch = session.declare_subscriber(
            keys.event(rid), zenoh.handlers.FifoChannel(EVENTS_FIFO)
        )
        self._entities: list[Any] = [
            session.declare_subscriber(keys.sip(rid), on_sip),
            self._ranges_ch,
            self._events_ch,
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

    def send_many(
        self, cmds: list[tuple[Cmd, float | int | str | tuple[float, ...] | None]]
    ) -> None:
        """Publish a cycle's commands as one message (applied in order by the server)."""
        if len(cmds) == 1:
            self.send(*cmds[0])
            return
        self._n += 1
        self._pub.put(encode(CommandBatch(cmds=tuple(cmds), client=self.name, n=self._n)))

    @property
    def commands_sent(self) -> int:
        return self._n

    def take_control(self, timeout: float = 3.0) -> None:
        """Send OPEN and wait for the grant; declare our control liveliness token (once).

        OPEN is sent again every ``OPEN_RESEND_S`` until answered: an OPEN or its answer lost in
        flight (a router restarting at that moment) must not fail the run. A repeated OPEN from
        the client that already holds control is granted again, so resending is harmless.
        """
        self.send(Cmd.OPEN)
        start = time.monotonic()
        deadline = start + timeout
        next_open = start + OPEN_RESEND_S
        seen = len(self._events)
        while True:
            for ev in self._events[seen:]:
                mine = ev.data.get("client") == self.name
                if ev.kind == EventKind.CONTROL and mine and ev.data.get("granted"):
                    self.in_control = True
                    self.granted_n = ev.n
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
            if time.monotonic() >= next_open:
                self.send(Cmd.OPEN)
                next_open = time.monotonic() + OPEN_RESEND_S
            self._take(min(remaining, POLL_S))

    def release_control(self) -> None:
        """Send STOP and CLOSE if in control, and wait ``RELEASE_WAIT_S`` at most for the server's
        release event, so that the control token's DELETE, if the process goes next, cannot
        overtake the CLOSE."""
        wait = RELEASE_WAIT_S
        if self.in_control:
            seen = len(self._events)
            try:
                self.send(Cmd.STOP)
                self.send(Cmd.CLOSE)
            except zenoh.ZError:
                wait = 0.0
            deadline = time.monotonic() + wait
            while self.alive and not self._released_since(seen):
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    break
                self._take(min(remaining, POLL_S))
        self.in_control = False

    def _released_since(self, seen: int) -> bool:
        return any(
            ev.kind == EventKind.CONTROL
            and ev.data.get("client") == self.name
            and not ev.data.get("granted")
            for ev in self._events[seen:]
        )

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

    def _drain_channels(self) -> None:
        """File every scan and event the channels hold."""
        while (s := self._ranges_ch.try_recv()) is not None:
            pkt = self._decode("ranges", s.payload.to_bytes())
            if isinstance(pkt, RangeScan):
                self._scans[pkt.device] = pkt
        while (s := self._events_ch.try_recv()) is not None:
            pkt = self._decode("event", s.payload.to_bytes())
            if isinstance(pkt, Event):
                self._events.append(pkt)
                self._event_n = max(self._event_n, pkt.n)
                if (
                    pkt.kind == EventKind.CONTROL
                    and not pkt.data.get("granted")
                    and pkt.data.get("client") == self.name
                ):
                    self.in_control = False  # the server took it (E-stop, our token lost)

    def _take(self, timeout: float) -> Sip | Lost | Back | None:
        """Wait up to ``timeout`` for a SIP or a liveliness change and file it (scans and events
        that came before it are filed too). Returns what was taken, or None on timeout.
        """
        self._drain_channels()
        try:
            if timeout > 0:
                kind, payload = self._q.get(timeout=timeout)
            else:
                kind, payload = self._q.get_nowait()
        except queue.Empty:
            self._drain_channels()
            return None
        self._drain_channels()
        if kind == "alive":
            marker = self._liveliness(payload)
            if marker is not None:
                self._stash.append(marker)
            return marker
        pkt = self._decode(kind, payload)
        if isinstance(pkt, Sip):
            self._stash.append(pkt)
            return pkt
        return None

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
        self, timeout: float = 1.0, latest: bool = False, complete_wait: float = COMPLETE_WAIT_S
    ) -> Update | Lost | Back | None:
        """The next SIP with its cycle's scans and events; a Lost/Back marker; or None on timeout.

        SIPs, scans and events arrive on different keys (and zenoh threads), so a SIP can overtake
        its cycle's scan or events; the SIP says how many events precede it (``nev``) and the scan
        carries the SIP's ``seq``, and this waits up to ``complete_wait`` (s) until both are in;
        past it the update carries the scans it has (an older cycle's), and ``incomplete``
        counts it. With ``latest``, older SIPs already queued are skipped (realtime: decide on
        fresh data).
        """
        deadline = time.monotonic() + max(0.0, timeout)
        while not self._stash:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            self._take(remaining)
        if latest:
            while not self._q.empty():  # take what is queued: the freshest SIP wins
                self._take(0)
            st = self._stash
            while len(st) > 1 and isinstance(st[0], Sip) and isinstance(st[1], Sip):
                st.popleft()
        first = self._stash.popleft()
        if not isinstance(first, Sip):
            return first
        sip = first
        complete_by = time.monotonic() + complete_wait
        while not self._complete(sip):
            # a later SIP of a restarted count (a SIM_RESET) already here: its scan, of a lower
            # seq, has replaced this cycle's, and waiting for a newer one would wait in vain
            superseded = any(isinstance(x, Sip) and x.seq < sip.seq for x in self._stash)
            if superseded or time.monotonic() >= complete_by:
                self.incomplete += 1
                log.debug("robot %s: SIP %d incomplete after wait", self.robot_id, sip.seq)
                break
            self._take(POLL_S)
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
        if self._control_token is not None:
            # kept from the first grant until now: undeclaring it at each CLOSE would race a
            # later OPEN (the server could see the DELETE after granting control again)
            self._control_token.undeclare()
            self._control_token = None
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
