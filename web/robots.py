"""Every robot on the zenoh network, as the dashboard sees it.

The :class:`Directory` finds robot servers by their liveliness tokens (a ``liveliness().get`` at
start and a subscriber with history after), asks each newcomer its ``info`` and ``world``, and keeps
per robot what a viewer needs: the last SIP and scan, recent events, the trail, the collision and
capture markers, the learning curve, and the runs daemon's telemetry for the robot (plots).

Zenoh callbacks run on zenoh's threads and must stay tiny: they only drop the payload bytes into a
latest-value slot (SIPs, scans: a fresher one replaces an unread one) or a bounded queue (events,
telemetry, liveliness: none may be lost), and wake the asyncio loop once with
``call_soon_threadsafe``. Decoding and bookkeeping happen on the loop in :meth:`Directory._flush`.
A robot that floods its keys therefore costs one loop wake-up per flush, not one per sample.
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import dataclasses
import json
import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

import numpy as np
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
from hsoc.protocol.plan import PlanMap, cells_array, decode_plan
from hsoc.protocol.runs import Telemetry, decode_run
from hsoc.web.values import MAX_ITEMS, MAX_TEXT

log = logging.getLogger(__name__)

T = TypeVar("T")

#: A trail point is kept when the robot moved this far (m) from the last one.
TRAIL_STEP_M = 0.02
#: Events kept per robot (the page lists the latest; the run's full record is in the history).
EVENTS_KEPT = 500
#: Collision/capture markers kept per robot.
MARKERS_KEPT = 2000
#: Raw samples queued between two flushes before the oldest are dropped (and counted).
INBOX_MAX = 20_000
#: Plan publishers (client keys) kept between two flushes; beyond, new ones are dropped.
MAX_PLAN_SOURCES = 64
#: Beams sent to a viewer per scan at most (a laser has 181; more is decimated).
MAX_BEAMS_SENT = 360
#: How often (s) a robot whose info could not be had is asked again.
INFO_RETRY_S = 2.0


class Series(Generic[T]):
    """A bounded list with a running index, so each viewer can ask for what it has not seen."""

    def __init__(self, maxlen: int) -> None:
        self._items: deque[T] = deque(maxlen=maxlen)
        self.count = 0  # items ever appended

    def append(self, item: T) -> None:
        self._items.append(item)
        self.count += 1

    def clear(self) -> None:
        self._items.clear()

    def since(self, cursor: int) -> list[T]:
        """Items appended after ``cursor`` (an earlier ``count``) that are still kept."""
        new = self.count - cursor
        if new <= 0:
            return []
        items = self._items
        if new >= len(items):
            return list(items)
        return [items[i] for i in range(len(items) - new, len(items))]

    def all(self) -> list[T]:
        return list(self._items)

    def last(self) -> T | None:
        return self._items[-1] if self._items else None

    def __len__(self) -> int:
        return len(self._items)


def _r(v: float, nd: int = 3) -> float:
    return round(float(v), nd)


def info_dict(info: RobotInfo) -> dict[str, Any]:
    return {
        "name": info.name,
        "kind": info.kind,
        "robot_class": info.robot_class,
        "subclass": info.subclass,
        "cycle": info.cycle,
        "radius": info.radius,
        "max_vel": info.max_vel,
        "max_rvel": info.max_rvel,
        "clock": info.clock,
        "model": info.model,
        "world": info.world,
        "watchdog": info.watchdog,
        "sensors": [
            {"device": g.device, "beams": len(g.angles), "max_range": g.max_range}
            for g in info.sensors
        ],
    }


def world_dict(w: WorldDescription) -> dict[str, Any]:
    return {
        "name": w.name,
        "size": list(w.size),
        "obstacles": [[list(p) for p in poly] for poly in w.obstacles],
        "targets": [list(t) for t in w.targets],
        "target_radius": w.target_radius,
        "robot_start": list(w.robot_start),
        "robot_radius": w.robot_radius,
        "target_index": w.target_index,
    }


def same_world(a: WorldDescription, b: WorldDescription) -> bool:
    """Whether ``a`` and ``b`` are one world, whichever target is current: not only the same
    name (two map files may both be called ``lab``, and a file may change between loads)."""
    return dataclasses.replace(a, target_index=0) == dataclasses.replace(b, target_index=0)


def _pose_of(ev: Event, sip: Sip | None) -> list[float] | None:
    p = ev.data.get("pose")
    if isinstance(p, list | tuple) and len(p) >= 2:
        try:
            xy = [_r(p[0]), _r(p[1])]
        except (TypeError, ValueError):
            return None
        return xy if all(math.isfinite(v) for v in xy) else None
    return [_r(sip.x), _r(sip.y)] if sip is not None else None


def event_dict(ev: Event, sip: Sip | None) -> dict[str, Any]:
    return {
        "n": ev.n,
        "seq": ev.seq,
        "t": _r(ev.t, 2),
        "kind": str(ev.kind),
        "pose": _pose_of(ev, sip),
        "data": {
            str(k)[:MAX_TEXT]: v[:MAX_TEXT] if isinstance(v, str) else v
            for k, v in list(ev.data.items())[:MAX_ITEMS]
            if isinstance(v, str | int | bool) or (isinstance(v, float) and math.isfinite(v))
        },
    }


@dataclass
class RobotState:
    """What the dashboard knows of one robot. Changed only on the asyncio loop."""

    rid: str
    trail_len: int = 3000
    plot_len: int = 600
    info: RobotInfo | None = None
    world: WorldDescription | None = None
    info_error: str | None = "asking the robot for its info"
    sip: Sip | None = None
    scan: RangeScan | None = None
    sips: int = 0
    bad_packets: int = 0
    first_seen: float = field(default_factory=time.time)
    last_sip_at: float = 0.0  # monotonic
    version: int = 0  # bumped on every change a viewer would see
    epoch: int = 0  # bumped on RESET or a new world: viewers take a fresh snapshot
    telemetry: dict[str, Any] | None = None
    run_id: str | None = None
    #: the planning layer's latest map and path as a viewer's JSON (None: no plan), and a
    #: counter of its changes (the stream sends it to a viewer only when it changed)
    plan_json: str | None = None
    plan_version: int = 0
    events: Series[dict[str, Any]] = field(init=False)
    trail: Series[list[float]] = field(init=False)
    collisions_at: Series[list[float]] = field(init=False)
    captures_at: Series[list[float]] = field(init=False)
    curve: Series[list[int]] = field(init=False)  # [captures, collisions] at each capture
    plot: Series[dict[str, Any]] = field(init=False)
    changed: asyncio.Event = field(default_factory=asyncio.Event)
    live_cache: tuple[tuple[int, int], str] | None = None  # (version, epoch), live() as JSON
    _info_task: asyncio.Task[None] | None = None
    _next_info_try: float = 0.0

    def __post_init__(self) -> None:
        self.events = Series(EVENTS_KEPT)
        self.trail = Series(self.trail_len)
        self.collisions_at = Series(MARKERS_KEPT)
        self.captures_at = Series(MARKERS_KEPT)
        self.curve = Series(MARKERS_KEPT)
        self.plot = Series(self.plot_len)
        self.curve.append([0, 0])

    # ------------------------------------------------------------ updates (loop only)

    def touch(self) -> None:
        self.version += 1
        old, self.changed = self.changed, asyncio.Event()
        old.set()

    def new_epoch(self) -> None:
        self.epoch += 1
        self.trail.clear()
        self.collisions_at.clear()
        self.captures_at.clear()
        self.curve.clear()
        self.curve.append([0, 0])

    def on_sip(self, sip: Sip) -> None:
        self.sip = sip
        self.sips += 1
        self.last_sip_at = time.monotonic()
        last = self.trail.last()
        if last is None or math.hypot(sip.x - last[0], sip.y - last[1]) >= TRAIL_STEP_M:
            self.trail.append([_r(sip.x), _r(sip.y)])

    def on_event(self, ev: Event) -> None:
        if ev.kind == EventKind.RESET:
            self.new_epoch()
        d = event_dict(ev, self.sip)
        self.events.append(d)
        pose = d["pose"]
        if ev.kind == EventKind.COLLISION and pose is not None:
            self.collisions_at.append(pose)
        elif ev.kind == EventKind.CAPTURE:
            if pose is not None:
                self.captures_at.append(pose)
            caps = (self.sip.captures if self.sip else 0) + 1
            cols = self.sip.collisions if self.sip else 0
            self.curve.append([caps, cols])
        elif ev.kind == EventKind.TARGET and self.world is not None:
            idx = ev.data.get("index")
            if isinstance(idx, int) and 0 <= idx <= len(self.world.targets):
                self.world.target_index = idx

    def on_telemetry(self, t: Telemetry) -> None:
        """A run's sample: its counters and the controller's values as they came (the page
        renders whatever the controller reports); the values it plots join the plot series."""
        if t.run_id != self.run_id:
            self.run_id = t.run_id
            self.plot.clear()
            if self.plan_json is not None:  # another run: its plan is not this one's
                self.plan_json = None
                self.plan_version += 1
        self.telemetry = {
            "run_id": t.run_id,
            "client": t.client,
            "controller": t.controller,
            "status": t.status,
            "step": t.step,
            "captures": t.captures,
            "collisions": t.collisions,
            "targets_total": t.targets_total,
            "server_losses": t.server_losses,
            "values": t.values,
            "plots": t.plots,
            "counters": t.counters,
        }
        plotted = {k for names in t.plots.values() for k in names}
        self.plot.append(
            {
                "step": t.step,
                "captures": t.captures,
                "collisions": t.collisions,
                "v": {k: v for k, v in t.values.items() if k in plotted},
            }
        )

    def on_plan(self, p: PlanMap) -> None:
        """A plan snapshot, checked (:func:`protocol.plan.cells_array` inflated its cells
        within bounds): kept as the JSON the viewers get (the cells stay zlib, base64: the
        page inflates them)."""
        self.plan_json = json.dumps(
            {
                "run_id": p.run_id,
                "seq": p.seq,
                "cell": p.cell,
                "origin": [_r(p.origin[0]), _r(p.origin[1])],
                "width": p.width,
                "height": p.height,
                "cells": base64.b64encode(p.cells).decode("ascii"),
                "path": [[_r(x), _r(y)] for x, y in p.path],
                "waypoint": None if p.waypoint is None else [_r(v) for v in p.waypoint],
            },
            separators=(",", ":"),
        )
        self.plan_version += 1

    # ------------------------------------------------------------ views (JSON-ready)

    @property
    def holder(self) -> str | None:
        return self.sip.controller if self.sip is not None else None

    def summary(self) -> dict[str, Any]:
        """The robots list's row."""
        age = time.monotonic() - self.last_sip_at if self.last_sip_at else None
        return {
            "id": self.rid,
            "kind": self.info.kind if self.info else None,
            "info": info_dict(self.info) if self.info else None,
            "info_error": self.info_error,
            "world": self.world.name if self.world else (self.info.world if self.info else None),
            "holder": self.holder,
            "step": self.sip.seq if self.sip else None,
            "captures": self.sip.captures if self.sip else 0,
            "collisions": self.sip.collisions if self.sip else 0,
            "last_sip_age_s": None if age is None else round(age, 2),
            "run": self.telemetry,
            "bad_packets": self.bad_packets,
        }

    def live(self) -> dict[str, Any]:
        """The part of a frame that is only ever the latest value."""
        s = self.sip
        out: dict[str, Any] = {"version": self.version, "epoch": self.epoch, "run": self.telemetry}
        if s is not None:
            out["sip"] = {
                "seq": s.seq,
                "t": _r(s.t, 2),
                "x": _r(s.x),
                "y": _r(s.y),
                "th": _r(s.th),
                "v": _r(s.v),
                "w": _r(s.w),
                "stall": s.stall,
                "motors": s.motors,
                "battery": _r(s.battery, 2),
                "target": None if s.target is None else [_r(s.target[0]), _r(s.target[1])],
                "captures": s.captures,
                "collisions": s.collisions,
                "controller": s.controller,
            }
        sc = self.scan
        if sc is not None:
            step = max(1, math.ceil(len(sc.ranges) / MAX_BEAMS_SENT))
            # JSON has no NaN/infinity: a reading that is not a number is drawn as nothing seen
            ranges = np.nan_to_num(sc.ranges[::step], nan=sc.max_range, posinf=sc.max_range)
            angles = np.nan_to_num(sc.angles[::step], nan=0.0, posinf=0.0, neginf=0.0)
            out["scan"] = {
                "device": sc.device,
                "max_range": sc.max_range,
                "ranges": np.round(np.clip(ranges, 0.0, sc.max_range), 3).tolist(),
                "angles": np.round(angles, 4).tolist(),
            }
        if self.world is not None:
            out["target_index"] = self.world.target_index
        return out

    def snapshot(self) -> dict[str, Any]:
        """Everything a new viewer needs at once."""
        return {
            "robot": self.rid,
            "info": info_dict(self.info) if self.info else None,
            "info_error": self.info_error,
            "world": world_dict(self.world) if self.world else None,
            "trail": self.trail.all(),
            "collisions_at": self.collisions_at.all(),
            "captures_at": self.captures_at.all(),
            "curve": self.curve.all(),
            "plot": self.plot.all(),
            "events": self.events.all()[-50:],
            "live": self.live(),
            "plan": None if self.plan_json is None else json.loads(self.plan_json),
        }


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
