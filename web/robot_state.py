"""One robot as the dashboard keeps it (:class:`RobotState`): its info and world, the last SIP
and scan, recent events, the trail, the collision and capture markers, the learning curve, the
run's telemetry and plan; and the JSON a viewer gets of each (``web.stream``). Updated only on
the asyncio loop, by ``web.robots.Directory``."""

from __future__ import annotations

import asyncio
import base64
import dataclasses
import json
import logging
import math
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

import numpy as np

from hsoc.protocol import (
    Event,
    EventKind,
    RangeScan,
    RobotInfo,
    Sip,
    WorldDescription,
)
from hsoc.protocol.plan import PlanMap
from hsoc.protocol.runs import Telemetry
from hsoc.web.values import MAX_ITEMS, MAX_TEXT

log = logging.getLogger(__name__)

T = TypeVar("T")

#: A trail point is kept when the robot moved this far (m) from the last one.
TRAIL_STEP_M = 0.02
#: Events kept per robot (the page lists the latest; the run's full record is in the history).
EVENTS_KEPT = 500
#: Collision/capture markers kept per robot.
MARKERS_KEPT = 2000
#: Beams sent to a viewer per scan at most (a laser has 181; more is decimated).
MAX_BEAMS_SENT = 360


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
