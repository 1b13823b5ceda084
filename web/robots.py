"""Every robot on the zenoh network, as the dashboard sees it.

The :class:`Directory` finds robot servers by their liveliness tokens (a ``liveliness().get`` at
start and a subscriber with history after), asks each newcomer its ``info`` and ``world``, and keeps
per robot what a viewer needs (a :class:`~web.robot_state.RobotState`): the last SIP and scan,
recent events, the trail, the collision and capture markers, the learning curve, and the runs
daemon's telemetry for the robot (plots).

Zenoh callbacks run on zenoh's threads and must stay tiny: they only drop the payload bytes into a
latest-value slot (SIPs, scans: a fresher one replaces an unread one) or a bounded queue (events,
telemetry, liveliness: none may be lost), and wake the asyncio loop once with
``call_soon_threadsafe``. Decoding and bookkeeping happen on the loop in :meth:`Directory._flush`.
A robot that floods its keys therefore costs one loop wake-up per flush, not one per sample.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable
from typing import Any

import zenoh

from hsoc.protocol import (
    Event,
    EventKind,
    ProtocolError,
    RangeScan,
    RobotInfo,
    Sip,
    WorldDescription,
    decode,
    keys,
)
from hsoc.protocol.plan import cells_array, decode_plan
from hsoc.protocol.runs import Telemetry, decode_run
from hsoc.web.robot_state import RobotState, same_world

log = logging.getLogger(__name__)

#: Raw samples queued between two flushes before the oldest are dropped (and counted).
INBOX_MAX = 20_000
#: Plan publishers (client keys) kept between two flushes; beyond, new ones are dropped.
MAX_PLAN_SOURCES = 64
#: How often (s) a robot whose info could not be had is asked again.
INFO_RETRY_S = 2.0


class Directory:
    """The robots on the network. Create and :meth:`start` on the asyncio loop; :meth:`close`."""

    def __init__(
        self,
        session: zenoh.Session,
        query_timeout: float = 2.0,
        trail_len: int = 3000,
        plot_len: int = 600,
    ) -> None:
        self.session = session
        self.query_timeout = query_timeout
        self.trail_len = trail_len
        self.plot_len = plot_len
        self.robots: dict[str, RobotState] = {}
        self.changed = asyncio.Event()  # the robots list changed (appear/vanish)
        self.dropped = 0  # raw samples dropped because the loop fell behind
        self.bad_packets = 0
        self.unknown = 0  # samples of robots without a liveliness token
        self._loop: asyncio.AbstractEventLoop | None = None
        self._latest: dict[tuple[str, str], bytes] = {}  # (rid, "sip"|dev) -> newest payload
        self._plans: dict[str, bytes] = {}  # plan key -> newest payload (MAX_PLAN_SOURCES)
        self._queue: deque[tuple[str, str, Any]] = deque()  # (kind, key, payload), in order
        self._scheduled = False
        self._lock = threading.Lock()  # the slots and the queue, shared with zenoh's threads
        self._entities: list[Any] = []
        self._tasks: set[asyncio.Task[Any]] = set()
        self.listeners: list[Callable[[str, str, Any], None]] = []  # (kind, rid, obj) hooks

    # ------------------------------------------------------------ zenoh side (any thread)

    def _wake(self) -> None:
        if self._scheduled or self._loop is None:
            return
        self._scheduled = True
        with contextlib.suppress(RuntimeError):  # the loop is closing
            self._loop.call_soon_threadsafe(self._flush)

    def _put_latest(self, sample: zenoh.Sample, kind: str) -> None:
        key = str(sample.key_expr)
        rid = keys.robot_id_of(key)
        if rid is None:
            return
        slot = kind if kind == "sip" else "ranges:" + key.rsplit("/", 1)[-1]
        data = sample.payload.to_bytes()
        with self._lock:
            self._latest[(rid, slot)] = data
        self._wake()

    def _put_plan(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        with self._lock:
            if key not in self._plans and len(self._plans) >= MAX_PLAN_SOURCES:
                self.dropped += 1
                return
            self._plans[key] = sample.payload.to_bytes()
        self._wake()

    def _put_queued(self, kind: str, key: str, payload: Any) -> None:
        with self._lock:
            if len(self._queue) >= INBOX_MAX:
                self.dropped += 1
                return
            self._queue.append((kind, key, payload))
        self._wake()

    def start(self) -> None:
        """Declare the subscribers (on the loop thread, before serving)."""
        self._loop = asyncio.get_running_loop()
        s = self.session

        def on_sip(sample: zenoh.Sample) -> None:
            self._put_latest(sample, "sip")

        def on_ranges(sample: zenoh.Sample) -> None:
            self._put_latest(sample, "ranges")

        def on_event(sample: zenoh.Sample) -> None:
            self._put_queued("event", str(sample.key_expr), sample.payload.to_bytes())

        def on_alive(sample: zenoh.Sample) -> None:
            self._put_queued("alive", str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)

        def on_telemetry(sample: zenoh.Sample) -> None:
            self._put_queued("telemetry", str(sample.key_expr), sample.payload.to_bytes())

        self._entities = [
            s.declare_subscriber("hsoc/robot/*/sip", on_sip),
            s.declare_subscriber("hsoc/robot/*/ranges/*", on_ranges),
            s.declare_subscriber("hsoc/robot/*/event", on_event),
            s.declare_subscriber(keys.telemetry("*"), on_telemetry),
            s.declare_subscriber(keys.plan("*"), self._put_plan),
            s.liveliness().declare_subscriber(keys.ALL_ROBOTS_ALIVE, on_alive, history=True),
        ]
        self._spawn(self._initial_get())

    async def _initial_get(self) -> None:
        """The robots already up (the subscriber's history gives them too; this makes sure)."""

        def get() -> list[str]:
            found = []
            for r in self.session.liveliness().get(keys.ALL_ROBOTS_ALIVE, timeout=1.0):
                if r.ok is not None:
                    found.append(str(r.ok.key_expr))
            return found

        try:
            for key in await asyncio.to_thread(get):
                self._put_queued("alive", key, True)
        except zenoh.ZError as e:
            log.warning("liveliness get failed: %s", e)

    def close(self) -> None:
        for t in list(self._tasks):
            t.cancel()
        for ent in self._entities:
            with contextlib.suppress(Exception):
                ent.undeclare()
        self._entities = []
        self._loop = None

    def _spawn(self, coro: Any) -> None:
        task = asyncio.get_running_loop().create_task(coro)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    # ------------------------------------------------------------ loop side

    def _flush(self) -> None:
        self._scheduled = False
        with self._lock:
            latest, self._latest = self._latest, {}
            queued, self._queue = self._queue, deque()
            plans, self._plans = self._plans, {}
        touched: set[str] = set()
        for kind, key, payload in queued:
            try:
                if kind == "alive":
                    self._on_alive(key, payload)
                elif kind == "event":
                    rid = self._on_event(key, payload)
                    if rid:
                        touched.add(rid)
                elif kind == "telemetry":
                    rid = self._on_telemetry(payload)
                    if rid:
                        touched.add(rid)
            except Exception:  # a bug here must not stop the dashboard
                log.exception("error handling %s on %s", kind, key)
        for data in plans.values():
            rid = self._on_plan(data)
            if rid:
                touched.add(rid)
        for (rid, slot), data in latest.items():
            st = self.robots.get(rid)
            if st is None:
                self.unknown += 1
                continue
            try:
                if slot == "sip":
                    st.on_sip(decode(data, Sip))
                else:
                    st.scan = decode(data, RangeScan)
                touched.add(rid)
            except ProtocolError as e:
                self._bad(st, slot, e)
        for rid in touched:
            st = self.robots.get(rid)
            if st is not None:
                st.touch()
                self._maybe_fetch(st)
        for fn in self.listeners:
            for rid in touched:
                with contextlib.suppress(Exception):
                    fn("touched", rid, None)

    def _bad(self, st: RobotState | None, what: str, e: Exception) -> None:
        self.bad_packets += 1
        if st is not None:
            st.bad_packets += 1
        if self.bad_packets <= 10 or self.bad_packets % 1000 == 0:
            log.warning("bad %s packet #%d: %s", what, self.bad_packets, e)

    def _on_alive(self, key: str, alive: bool) -> None:
        rid = keys.robot_id_of(key)
        if rid is None or key != keys.alive(rid):
            return
        if alive:
            if rid not in self.robots:
                st = RobotState(rid, trail_len=self.trail_len, plot_len=self.plot_len)
                self.robots[rid] = st
                log.info("robot %s appeared", rid)
                self._maybe_fetch(st, force=True)
                self._list_changed()
        else:
            gone = self.robots.pop(rid, None)
            if gone is not None:
                log.info("robot %s vanished", rid)
                gone.touch()  # its viewers notice it is gone
                self._list_changed()
                for fn in self.listeners:
                    with contextlib.suppress(Exception):
                        fn("gone", rid, None)

    def _list_changed(self) -> None:
        old, self.changed = self.changed, asyncio.Event()
        old.set()

    def _on_event(self, key: str, data: bytes) -> str | None:
        rid = keys.robot_id_of(key)
        st = self.robots.get(rid) if rid else None
        if st is None:
            self.unknown += 1
            return None
        try:
            ev = decode(data, Event)
        except ProtocolError as e:
            self._bad(st, "event", e)
            return None
        st.on_event(ev)
        if ev.kind == EventKind.RESET:
            self._maybe_fetch(st, force=True)  # the world (or model, sensors) may be new
        for fn in self.listeners:
            with contextlib.suppress(Exception):
                fn("event", st.rid, ev)
        return st.rid

    def _on_telemetry(self, data: bytes) -> str | None:
        try:
            t = decode_run(data, Telemetry)
        except ProtocolError as e:
            self._bad(None, "telemetry", e)
            return None
        st = self.robots.get(t.robot)
        if st is None:
            return None
        st.on_telemetry(t)
        return st.rid

    def _on_plan(self, data: bytes) -> str | None:
        try:
            p = decode_plan(data)
            cells_array(p)  # the cells are what they say, within bounds
        except ProtocolError as e:
            self._bad(None, "plan", e)
            return None
        st = self.robots.get(p.robot)
        if st is None:
            self.unknown += 1
            return None
        st.on_plan(p)
        return st.rid

    def _maybe_fetch(self, st: RobotState, force: bool = False) -> None:
        """Ask for info and world if we have none (or ``force``), one request at a time."""
        if st._info_task is not None and not st._info_task.done():
            return
        if not force and st.info is not None:
            return
        now = time.monotonic()
        if not force and now < st._next_info_try:
            return
        st._next_info_try = now + INFO_RETRY_S
        st._info_task = asyncio.get_running_loop().create_task(self._fetch(st))

    def _get_one(self, key: str) -> bytes:
        """A blocking get: the first reply's bytes; ValueError with the reason otherwise."""
        for reply in self.session.get(key, timeout=self.query_timeout):
            if reply.ok is not None:
                return bytes(reply.ok.payload.to_bytes())
            err = reply.err.payload.to_string() if reply.err is not None else "error"
            raise ValueError(err)
        raise LookupError("robot not answering")

    async def _fetch(self, st: RobotState) -> None:
        try:
            info = decode(await asyncio.to_thread(self._get_one, keys.info(st.rid)), RobotInfo)
        except (LookupError, ValueError, ProtocolError, zenoh.ZError) as e:
            st.info_error = f"info: {e}"
            st.touch()
            return
        world: WorldDescription | None = None
        if info.kind == "sim":
            try:
                data = await asyncio.to_thread(self._get_one, keys.world(st.rid))
                world = decode(data, WorldDescription)
            except (LookupError, ValueError, ProtocolError, zenoh.ZError) as e:
                st.info_error = f"world: {e}"
        if self.robots.get(st.rid) is not st:
            return
        new_world = world is not None and (st.world is None or not same_world(st.world, world))
        st.info, st.world = info, world
        if world is not None or info.kind != "sim":
            st.info_error = None
        if new_world:
            st.epoch += 1
        st.touch()
        self._list_changed()

    # ------------------------------------------------------------ queries for the API

    def get(self, rid: str) -> RobotState | None:
        return self.robots.get(rid)

    def list(self) -> list[dict[str, Any]]:
        return [self.robots[r].summary() for r in sorted(self.robots)]

    async def query(self, key: str) -> bytes:
        """One get from the API: bytes, LookupError (no reply), ValueError (error reply)."""
        return await asyncio.to_thread(self._get_one, key)

    def ids(self) -> Iterable[str]:
        return sorted(self.robots)
