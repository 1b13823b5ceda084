"""Live frames to browsers: one WebSocket per viewer, throttled, latest-frame semantics.

Nothing is queued per viewer. Each viewer's sender waits until its robot changed and its own
interval (``1 / hz``) has passed, then builds one frame from the robot's *current* state and
awaits the send. A slow viewer (a slow network, a busy browser) makes only its own send wait; when
it is ready again it gets the freshest state, having skipped what it could not take. The robot
loop never waits on the dashboard (zenoh telemetry is DROP, the directory's slots keep only the
latest sample), and other viewers never wait on a slow one.

The part of a frame that is the same for every viewer (the latest SIP and scan) is serialised once
per robot change and shared; what a viewer has not yet seen of the growing series (trail, events,
markers, curve, plot samples) is added per viewer from its own cursors. Messages (JSON text):

- ``{"type": "snapshot", ...}``: everything (on connect, after a RESET or a new world);
- ``{"type": "frame", "live": {...}, "trail": [...], "events": [...], ...}``: what changed
  (``plan``, the planning layer's map and path, only when there is a new one: null when the
  run that had one is over);
- ``{"type": "gone"}``: the robot's server went away (the socket stays; a snapshot follows
  when it is back).

A viewer may send ``{"hz": 5}`` to lower (or raise, up to the server's limit) its rate.

A browser reads its socket eagerly and queues messages for its page, so a page that is slow to draw
would still get every frame, late. Viewers that open the socket with ``?ack=1`` (the dashboard's
page does) send ``{"ack": n}`` after handling frame ``n`` (every frame carries its ``n``); the
server then keeps at most ``ACK_WINDOW`` frames unacknowledged, so a slow page gets fewer, fresher
frames instead of a growing backlog.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import time
from dataclasses import dataclass, field
from typing import Any

from fastapi import WebSocket, WebSocketDisconnect

from hsoc.web.robot_state import RobotState
from hsoc.web.robots import Directory

log = logging.getLogger(__name__)

#: A send that takes longer than this means the viewer is gone: drop it.
SEND_TIMEOUT_S = 15.0
#: With nothing new, a viewer still gets a frame this often (so it sees the robot is idle, and a
#: dead socket is noticed).
IDLE_FRAME_S = 2.0
MIN_HZ = 0.2
#: Frames a viewer in ack mode may have unacknowledged.
ACK_WINDOW = 2


@dataclass(slots=True, eq=False)
class ViewerStats:
    robot: str
    hz: float
    ack: bool = False
    acked: int = 0  # the highest frame number the viewer acknowledged
    acked_event: asyncio.Event = field(default_factory=asyncio.Event)
    frames: int = 0
    snapshots: int = 0
    skipped: int = 0  # robot versions this viewer never saw (it was slower than the robot)
    connected: float = field(default_factory=time.monotonic)

    def as_dict(self) -> dict[str, Any]:
        dt = time.monotonic() - self.connected
        return {
            "robot": self.robot,
            "hz": self.hz,
            "ack": self.ack,
            "frames": self.frames,
            "snapshots": self.snapshots,
            "skipped": self.skipped,
            "fps": round(self.frames / dt, 2) if dt > 0 else 0.0,
        }


@dataclass
class _Cursors:
    epoch: int = -1
    trail: int = 0
    events: int = 0
    collisions: int = 0
    captures: int = 0
    curve: int = 0
    plot: int = 0
    plan: int = 0

    def take(self, st: RobotState) -> None:
        self.epoch = st.epoch
        self.trail = st.trail.count
        self.events = st.events.count
        self.collisions = st.collisions_at.count
        self.captures = st.captures_at.count
        self.curve = st.curve.count
        self.plot = st.plot.count
        self.plan = st.plan_version


class Streamer:
    """All viewers of all robots."""

    def __init__(self, directory: Directory, max_hz: float = 10.0) -> None:
        self.directory = directory
        self.max_hz = max_hz
        self.viewers: set[ViewerStats] = set()
        self.refused_viewers = 0  # turned away: the dashboard had its most viewers

    @staticmethod
    def _live_json(st: RobotState) -> str:
        """The robot's live part, serialised once per version for all its viewers."""
        key = (st.version, st.epoch)
        cached = st.live_cache
        if cached is None or cached[0] != key:
            cached = st.live_cache = (key, json.dumps(st.live(), separators=(",", ":")))
        return cached[1]

    def frame(self, st: RobotState, cur: _Cursors, n: int = 0) -> str:
        parts = [f'{{"type":"frame","n":{n},"live":{self._live_json(st)}']
        for name, series, attr in (
            ("trail", st.trail, "trail"),
            ("events", st.events, "events"),
            ("collisions_at", st.collisions_at, "collisions"),
            ("captures_at", st.captures_at, "captures"),
            ("curve", st.curve, "curve"),
            ("plot", st.plot, "plot"),
        ):
            new = series.since(getattr(cur, attr))
            if new:
                parts.append(f',"{name}":{json.dumps(new, separators=(",", ":"))}')
        if st.plan_version != cur.plan:  # the plan's map only when it changed (~1 Hz)
            parts.append(f',"plan":{st.plan_json or "null"}')
        parts.append("}")
        cur.take(st)
        return "".join(parts)

    def clamp_hz(self, hz: object) -> float:
        try:
            v = float(hz)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            return self.max_hz
        if v != v:  # NaN
            return self.max_hz
        return min(self.max_hz, max(MIN_HZ, v))

    async def serve(self, ws: WebSocket, rid: str, hz: float, ack: bool = False) -> None:
        """Stream robot ``rid`` to ``ws`` until the viewer leaves (already accepted)."""
        stats = ViewerStats(rid, self.clamp_hz(hz), ack=ack)
        self.viewers.add(stats)
        receiver = asyncio.get_running_loop().create_task(self._receive(ws, stats))
        sender = asyncio.get_running_loop().create_task(self._send_loop(ws, rid, stats))
        try:
            done, _ = await asyncio.wait({receiver, sender}, return_when=asyncio.FIRST_COMPLETED)
            for t in done:
                if not t.cancelled() and t.exception() is not None:
                    exc = t.exception()
                    if not isinstance(exc, WebSocketDisconnect | ConnectionError | TimeoutError):
                        log.warning("viewer of %s: %r", rid, exc)
        finally:
            for t in (receiver, sender):
                t.cancel()
            for t in (receiver, sender):
                with contextlib.suppress(BaseException):
                    await t
            self.viewers.discard(stats)

    async def _receive(self, ws: WebSocket, stats: ViewerStats) -> None:
        """Viewer messages: only ``{"hz": N}``; anything else is ignored (and counted)."""
        while True:
            msg = await ws.receive()
            if msg["type"] == "websocket.disconnect":
                return
            text = msg.get("text")
            if not text or len(text) > 1000:
                continue
            try:
                obj = json.loads(text)
            except ValueError:
                continue
            if not isinstance(obj, dict):
                continue
            if "hz" in obj:
                stats.hz = self.clamp_hz(obj["hz"])
            n = obj.get("ack")
            if isinstance(n, int) and not isinstance(n, bool) and n > stats.acked:
                stats.acked = min(n, stats.frames)
                stats.acked_event.set()

    async def _send(self, ws: WebSocket, text: str) -> None:
        await asyncio.wait_for(ws.send_text(text), SEND_TIMEOUT_S)

    async def _send_loop(self, ws: WebSocket, rid: str, stats: ViewerStats) -> None:
        cur = _Cursors()
        gone_sent = False
        last_sent = 0.0
        last_version = -1
        while True:
            st = self.directory.get(rid)
            if st is None:
                if not gone_sent:
                    await self._send(ws, json.dumps({"type": "gone", "robot": rid}))
                    gone_sent = True
                    cur = _Cursors()
                    last_version = -1
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(self.directory.changed.wait(), IDLE_FRAME_S)
                continue
            gone_sent = False
            if cur.epoch != st.epoch:
                snap = st.snapshot()
                snap["type"] = "snapshot"
                await self._send(ws, json.dumps(snap, separators=(",", ":")))
                cur.take(st)
                stats.snapshots += 1
                last_version = st.version
                last_sent = time.monotonic()
                continue
            if st.version == last_version:
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(st.changed.wait(), IDLE_FRAME_S)
                if self.directory.get(rid) is not st:
                    continue
            wait = last_sent + 1.0 / stats.hz - time.monotonic()
            if wait > 0:
                await asyncio.sleep(wait)
            if self.directory.get(rid) is not st or cur.epoch != st.epoch:
                continue
            while stats.ack and stats.frames - stats.acked >= ACK_WINDOW:
                stats.acked_event.clear()
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(stats.acked_event.wait(), IDLE_FRAME_S)
            if self.directory.get(rid) is not st or cur.epoch != st.epoch:
                continue
            if last_version >= 0 and st.version > last_version + 1:
                stats.skipped += st.version - last_version - 1
            last_version = st.version
            stats.frames += 1
            await self._send(ws, self.frame(st, cur, stats.frames))
            last_sent = time.monotonic()

    def summary(self) -> list[dict[str, Any]]:
        return [v.as_dict() for v in self.viewers]
