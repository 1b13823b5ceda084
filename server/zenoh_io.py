"""A robot server's zenoh side: its keys, the queryables' answers, publishing a cycle.

:class:`ZenohIO` declares the robot's publishers (SIP, scans per device, events), its command
and E-stop subscribers (whose callbacks only put the payload into the inbox), the control
liveliness subscriber, the ``info``/``world``/``stats`` queryables and the liveliness token;
it publishes each cycle's events, scans and SIP (in that order) and the server's own events.
"""

from __future__ import annotations

import time
from collections import deque
from typing import Any

import msgpack
import zenoh

from hsoc.protocol import Event, EventKind, Sip, encode, keys

from .backend import Backend, StepResult
from .inbox import MAX_COMMAND_BYTES, Inbox
from .stats import ServerStats, timing_percentiles


class ZenohIO:
    """The zenoh entities of :class:`~server.core.RobotServer` and what goes out on them.

    A base of the server: the state it reads is the server's (declared below for the type
    checker, set by ``RobotServer.__init__``).
    """

    session: zenoh.Session
    robot_id: str
    clock: str
    backend: Backend
    stats: ServerStats
    holder: str | None
    _holder_token: str | None
    _inbox: Inbox
    _pending: int
    _info_bytes: bytes
    _world_bytes: bytes | None
    _entities: list[Any]
    _last_sip: Sip | None
    _sip_t: float
    _awaiting_reply: bool
    _event_n: int
    _latency: deque[float]
    _late: deque[float]

    def _declare(self) -> None:
        s, rid = self.session, self.robot_id
        telemetry_cc = (
            zenoh.CongestionControl.BLOCK
            if self.clock == "lockstep"
            else zenoh.CongestionControl.DROP
        )
        self._pub_sip = s.declare_publisher(
            keys.sip(rid), congestion_control=telemetry_cc, express=keys.EXPRESS
        )
        self._pub_ranges: dict[str, Any] = {}
        self._telemetry_cc = telemetry_cc
        self._pub_event = s.declare_publisher(
            keys.event(rid), congestion_control=zenoh.CongestionControl.BLOCK, express=keys.EXPRESS
        )
        inbox = self._inbox

        def on_cmd(sample: zenoh.Sample) -> None:
            sender = str(sample.key_expr).rsplit("/", 1)[-1]
            size = len(sample.payload)
            if size > MAX_COMMAND_BYTES:
                inbox.put(sender, "cmd", None, size)  # counted, never read
            else:
                data = (sample.payload.to_bytes(), time.perf_counter())
                inbox.put(sender, "cmd", data, size, keep=self.holder)

        def on_estop(sample: zenoh.Sample) -> None:
            inbox.put_estop(str(sample.key_expr).rsplit("/", 1)[-1])  # the payload is not read

        def on_control(sample: zenoh.Sample) -> None:
            inbox.put_control(
                str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT, self._holder_token
            )

        self._entities = [
            self._pub_sip,
            self._pub_event,
            s.declare_subscriber(keys.cmd(rid, "*"), on_cmd),
            s.declare_subscriber(keys.estop(rid, "*"), on_estop),
            s.liveliness().declare_subscriber(keys.control(rid), on_control, history=True),
            s.declare_queryable(keys.info(rid), self._on_info_query),
            s.declare_queryable(keys.world(rid), self._on_world_query),
            s.declare_queryable(keys.stats(rid), self._on_stats_query),
            s.declare_queryable(keys.stats_reset(rid), self._on_stats_reset_query),
        ]
        self._token = s.liveliness().declare_token(keys.alive(rid))

    def _undeclare(self) -> None:
        for ent in [*self._entities, *self._pub_ranges.values(), getattr(self, "_token", None)]:
            if ent is None:
                continue
            try:
                ent.undeclare()
            except Exception:  # the session may already be closed; nothing left to release
                pass
        self._entities = []
        self._pub_ranges = {}

    def _on_info_query(self, query: zenoh.Query) -> None:
        query.reply(query.key_expr, self._info_bytes)

    def _on_world_query(self, query: zenoh.Query) -> None:
        data = self._world_bytes
        if data is None:
            query.reply_err(b"this robot has no world description (not a simulator)")
        else:
            query.reply(query.key_expr, data)

    def _on_stats_query(self, query: zenoh.Query) -> None:
        query.reply(query.key_expr, msgpack.packb(self.stats_snapshot()))

    def _on_stats_reset_query(self, query: zenoh.Query) -> None:
        query.reply(query.key_expr, msgpack.packb(self.stats_snapshot()))
        self._latency.clear()  # (deque.clear is atomic; the loop only appends)
        self._late.clear()

    def stats_snapshot(self) -> dict[str, object]:
        """Counters, SIP->command latency percentiles (µs) and, in real time, how late cycles
        started against their schedule (ms: the loop's jitter), as plain values."""
        st = self.stats
        samples, pct = timing_percentiles(self._latency, self._late)
        return {
            "v": 1,
            "robot": self.robot_id,
            "steps": st.steps,
            "commands": st.commands,
            "bad_packets": st.bad_packets,
            "refused": st.refused,
            "watchdog_stops": st.watchdog_stops,
            "faults": st.faults,
            "last_bad": st.last_bad,
            "by_cmd": dict(st.by_cmd),
            "bad_senders": st.bad_senders,
            "inbox_dropped": self._inbox.dropped,
            "inbox_oversize": self._inbox.oversize,
            "inbox_control_dropped": self._inbox.control_dropped,
            "inbox_queued": self._inbox.queued(),
            "steps_pending": self._pending,
            "holder": self.holder,
            "latency_samples": samples,
            **pct,
        }

    def _refresh_descriptions(self) -> None:
        """Re-encode info/world; the queryable callbacks read these bytes (atomic swap)."""
        self._info_bytes = encode(self.backend.info(self.robot_id, self.clock))
        w = self.backend.world()
        self._world_bytes = None if w is None else encode(w)

    # ------------------------------------------------------------ publishing

    def _publish(self, out: StepResult) -> None:
        for ev in out.events:
            self._put_event(ev)
        for scan in out.scans:
            pub = self._pub_ranges.get(scan.device)
            if pub is None:
                pub = self.session.declare_publisher(
                    keys.ranges(self.robot_id, scan.device),
                    congestion_control=self._telemetry_cc,
                    express=keys.EXPRESS,
                )
                self._pub_ranges[scan.device] = pub
            pub.put(encode(scan))
        out.sip.controller = self.holder
        out.sip.nev = self._event_n
        data = encode(out.sip)
        self._sip_t = time.perf_counter()  # before put: a local subscriber may answer within it
        self._pub_sip.put(data)
        self._awaiting_reply = True
        self._last_sip = out.sip

    def _put_event(self, ev: Event) -> None:
        self._event_n += 1
        ev.n = self._event_n
        self._pub_event.put(encode(ev))

    def _event(self, kind: EventKind, **data: object) -> None:
        seq = self._last_sip.seq if self._last_sip is not None else 0
        t = self._last_sip.t if self._last_sip is not None else 0.0
        self._put_event(Event(seq=seq, t=t, kind=kind, data=dict(data)))
