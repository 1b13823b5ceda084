"""A run's record as an MCAP file that Foxglove and Lichtblick open (``…/record.mcap``).

JSON-encoded messages with JSON schemas, so no message definitions need installing; the robot's
poses and the world use Foxglove's well-known schemas (the 3D panel draws them), the rest are plain
maps that the Plot, Raw Messages and Table panels show:

- ``/robot/pose`` (``foxglove.PoseInFrame``, frame ``world``): the trajectory, one pose every
  few decisions;
- ``/world`` (``foxglove.SceneUpdate``, once): the world's bounds, obstacles and targets, when the
  run's world is a shipped one;
- ``/run/events`` (``hsoc.RunEvent``): every event (collision, capture, watchdog, ...);
- ``/run/curve`` (``hsoc.LearningCurve``): cumulative captures and collisions at each of them;
- ``/run/summary`` (``hsoc.RunSummary``, once, at the end): the configuration and the metrics.

Log times: the run's start plus ``step`` cycles (trajectory, curve) or the event's own ``t``.
"""

from __future__ import annotations

import io
import json
import math
from typing import Any

from mcap.writer import CompressionType, Writer

#: Seconds per decision when a pose carries only its step (the SIP cycle).
CYCLE_S = 0.1

_VEC3 = {
    "type": "object",
    "properties": {k: {"type": "number"} for k in ("x", "y", "z")},
}
_QUAT = {
    "type": "object",
    "properties": {k: {"type": "number"} for k in ("x", "y", "z", "w")},
}
_TIME = {
    "type": "object",
    "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
}
_POSE = {"type": "object", "properties": {"position": _VEC3, "orientation": _QUAT}}
_COLOR = {"type": "object", "properties": {k: {"type": "number"} for k in ("r", "g", "b", "a")}}

POSE_IN_FRAME = {
    "title": "foxglove.PoseInFrame",
    "type": "object",
    "properties": {"timestamp": _TIME, "frame_id": {"type": "string"}, "pose": _POSE},
}
SCENE_UPDATE = {
    "title": "foxglove.SceneUpdate",
    "type": "object",
    "properties": {
        "deletions": {"type": "array", "items": {"type": "object"}},
        "entities": {
            "type": "array",
            "items": {
                "type": "object",
                "properties": {
                    "timestamp": _TIME,
                    "frame_id": {"type": "string"},
                    "id": {"type": "string"},
                    "lines": {"type": "array", "items": {"type": "object"}},
                    "spheres": {"type": "array", "items": {"type": "object"}},
                },
            },
        },
    },
}
RUN_EVENT = {
    "title": "hsoc.RunEvent",
    "type": "object",
    "properties": {
        "step": {"type": "integer"},
        "t": {"type": "number"},
        "kind": {"type": "string"},
        "x": {"type": ["number", "null"]},
        "y": {"type": ["number", "null"]},
        "data": {"type": "object"},
    },
}
CURVE = {
    "title": "hsoc.LearningCurve",
    "type": "object",
    "properties": {k: {"type": "integer"} for k in ("step", "captures", "collisions")},
}
SUMMARY = {"title": "hsoc.RunSummary", "type": "object"}


def _time(t: float) -> dict[str, int]:
    sec = math.floor(t)
    return {"sec": int(sec), "nsec": int((t - sec) * 1e9)}


def _ns(t: float) -> int:
    return max(0, int(t * 1e9))


def _pose(x: float, y: float, th: float) -> dict[str, Any]:
    return {
        "position": {"x": x, "y": y, "z": 0.0},
        "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(th / 2), "w": math.cos(th / 2)},
    }


def _line(points: list[list[float]], color: dict[str, float], closed: bool) -> dict[str, Any]:
    pts = [{"x": p[0], "y": p[1], "z": 0.0} for p in points]
    if closed and pts:
        pts.append(pts[0])
    return {
        "type": 0,  # LINE_STRIP
        "pose": _pose(0.0, 0.0, 0.0),
        "thickness": 0.04,
        "scale_invariant": False,
        "points": pts,
        "color": color,
        "colors": [],
        "indices": [],
    }


def _scene(world: dict[str, Any], t: float) -> dict[str, Any]:
    w, h = world["size"]
    grey = {"r": 0.45, "g": 0.45, "b": 0.5, "a": 1.0}
    lines = [
        _line([[0, 0], [w, 0], [w, h], [0, h]], {"r": 0.2, "g": 0.2, "b": 0.25, "a": 1.0}, True)
    ]
    lines += [_line(poly, grey, True) for poly in world["obstacles"]]
    r = float(world["target_radius"])
    spheres = [
        {
            "pose": _pose(float(x), float(y), 0.0),
            "size": {"x": 2 * r, "y": 2 * r, "z": 0.05},
            "color": {"r": 0.1, "g": 0.65, "b": 0.3, "a": 0.6},
        }
        for x, y in world["targets"]
    ]
    entity = {
        "timestamp": _time(t),
        "frame_id": "world",
        "id": f"world-{world['name']}",
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": False,
        "metadata": [],
        "arrows": [],
        "cubes": [],
        "spheres": spheres,
        "cylinders": [],
        "lines": lines,
        "triangles": [],
        "texts": [],
        "models": [],
    }
    return {"deletions": [], "entities": [entity]}


def record_to_mcap(rec: dict[str, Any], world: dict[str, Any] | None = None) -> bytes:
    """The MCAP bytes of a run record (``protocol.runs.record_dict`` form)."""
    buf = io.BytesIO()
    w = Writer(buf, compression=CompressionType.ZSTD)
    w.start(profile="", library="hsoc")

    def channel(topic: str, schema: dict[str, Any]) -> int:
        sid = w.register_schema(
            name=str(schema["title"]), encoding="jsonschema", data=json.dumps(schema).encode()
        )
        return w.register_channel(topic=topic, message_encoding="json", schema_id=sid)

    def put(ch: int, t: float, msg: dict[str, Any]) -> None:
        data = json.dumps(msg, separators=(",", ":")).encode()
        w.add_message(ch, log_time=_ns(t), data=data, publish_time=_ns(t))

    t0 = float(rec.get("started") or 0.0)
    if world is not None:
        put(channel("/world", SCENE_UPDATE), t0, _scene(world, t0))
    pose_ch = channel("/robot/pose", POSE_IN_FRAME)
    for step, x, y, th in rec.get("trajectory", []):
        t = t0 + step * CYCLE_S
        msg = {"timestamp": _time(t), "frame_id": "world", "pose": _pose(x, y, th)}
        put(pose_ch, t, msg)
    ev_ch = channel("/run/events", RUN_EVENT)
    for e in rec.get("events", []):
        pose = e.get("pose")
        put(
            ev_ch,
            t0 + float(e.get("t", 0.0)),
            {
                "step": e["step"],
                "t": e["t"],
                "kind": e["kind"],
                "x": pose[0] if pose else None,
                "y": pose[1] if pose else None,
                "data": e.get("data", {}),
            },
        )
    curve_ch = channel("/run/curve", CURVE)
    for step, caps, cols in rec.get("curve", []):
        put(curve_ch, t0 + step * CYCLE_S, {"step": step, "captures": caps, "collisions": cols})
    summary = {k: v for k, v in rec.items() if k not in ("events", "curve", "trajectory")}
    t_end = float(rec.get("ended") or (t0 + int(rec.get("steps", 0)) * CYCLE_S))
    put(channel("/run/summary", SUMMARY), t_end, summary)
    w.finish()
    return buf.getvalue()
