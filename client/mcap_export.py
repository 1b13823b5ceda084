"""A run's record as an MCAP recording that Foxglove and Lichtblick open (docs/RUNS.md).

::

    from hsoc.client.mcap_export import record_to_mcap, shipped_world

    data = record_to_mcap(record, shipped_world(record.summary.world))  # RunRecord or its dict
    Path("run.mcap").write_bytes(data)
    export_run(run_id, "run.mcap", data_dir)    # from a history on disk (hsoc runs export)

Messages are JSON (``message_encoding`` ``json``) with JSON schemas (``jsonschema``): Foxglove's
well-known types by their names, so its 3D, Log and Plot panels draw them with nothing to
install, and plain hsoc maps for the rest. Channels:

========================  ==========================  ============================================
topic                     schema                      messages
========================  ==========================  ============================================
``/tf``                   ``foxglove.FrameTransform`` ``world`` → ``base_link``, one per pose
``/robot/pose``           ``foxglove.PoseInFrame``    the trajectory, one per pose (frame world)
``/robot/trajectory``     ``foxglove.PosesInFrame``   the whole path, once, at the start
``/world``                ``foxglove.SceneUpdate``    bounds, obstacles, numbered targets, once
``/world/events``         ``foxglove.SceneUpdate``    a marker at each collision and capture
``/plan/map``             ``foxglove.Grid``           the planner's map (% occupied, 255 unknown)
``/plan/path``            ``foxglove.PosesInFrame``   the planned path, at each ``plan`` event
``/run/log``              ``foxglove.Log``            every event as a log line (level by kind)
``/run/events``           ``hsoc.RunEvent``           every event: step, t, kind, x, y, th, data
``/run/curve``            ``hsoc.LearningCurve``      step, captures, collisions at each of them
``/run/config``           ``hsoc.RunConfig``          the run's configuration, once, at the start
``/run/summary``          ``hsoc.RunSummary``         the outcome, metrics and pauses, at the end
========================  ==========================  ============================================

``/world`` is there when the caller gives the world's geometry (:func:`shipped_world` for a
shipped world). Log times follow the robot's cycle clock: the run's start (Unix time) plus
``step`` x 0.1 s, for poses, events and curve points alike, so a lockstep run (faster than real
time) plays at the simulated speed and everything lines up; each event keeps its wall-clock
``t`` (seconds since the run started) in its message. Messages are written in log-time order;
chunks are zstd-compressed, with the summary section (statistics, chunk and message indexes)
and an ``hsoc.run`` metadata record.
"""

from __future__ import annotations

import base64
import contextlib
import io
import json
import math
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import IO, Any

import msgpack
from mcap.writer import CompressionType, Writer

from hsoc.client.mcap_schemas import (
    _CONFIG_FIELDS,
    _LEVELS,
    CHANNELS,
    CYCLE_S,
    LOG_INFO,
    ROBOT_FRAME,
    WORLD_FRAME,
)
from hsoc.protocol import keys
from hsoc.protocol.errors import ProtocolError
from hsoc.protocol.finite import finite
from hsoc.protocol.packets import PROTOCOL_VERSION
from hsoc.protocol.plan import map_from_dict
from hsoc.protocol.runs import RunRecord, decode_run, record_dict


def _stamp(t: float) -> dict[str, int]:
    ns = _ns(t)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _ns(t: float) -> int:
    return max(0, round(t * 1e9))


def _quat(th: float) -> dict[str, float]:
    return {"x": 0.0, "y": 0.0, "z": math.sin(th / 2), "w": math.cos(th / 2)}


def _pose(x: float, y: float, th: float = 0.0) -> dict[str, Any]:
    return {"position": {"x": x, "y": y, "z": 0.0}, "orientation": _quat(th)}


def _rgba(r: float, g: float, b: float, a: float = 1.0) -> dict[str, float]:
    return {"r": r, "g": g, "b": b, "a": a}


def _entity(eid: str, t: float, **prims: list[dict[str, Any]]) -> dict[str, Any]:
    e: dict[str, Any] = {
        "timestamp": _stamp(t),
        "frame_id": WORLD_FRAME,
        "id": eid,
        "lifetime": {"sec": 0, "nsec": 0},  # until replaced
        "frame_locked": False,
        "metadata": [],
    }
    for k in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        e[k] = prims.get(k, [])
    return e


def _loop(points: Iterable[Iterable[float]], color: dict[str, float]) -> dict[str, Any]:
    return {
        "type": 1,  # LINE_LOOP
        "pose": _pose(0.0, 0.0),
        "thickness": 0.04,
        "scale_invariant": False,
        "points": [{"x": float(p[0]), "y": float(p[1]), "z": 0.0} for p in map(list, points)],
        "color": color,
        "colors": [],
        "indices": [],
    }


def _scene(world: Mapping[str, Any], t: float) -> dict[str, Any]:
    try:
        w, h = (float(v) for v in world["size"])
        obstacles = [[(float(p[0]), float(p[1])) for p in poly] for poly in world["obstacles"]]
        targets = [(float(p[0]), float(p[1])) for p in world["targets"]]
        radius = float(world.get("target_radius", 0.3))
        name = str(world.get("name", "world"))
    except (KeyError, TypeError, ValueError, IndexError) as e:
        raise ValueError(
            f"world: expected size [w, h], obstacles [[[x, y], ...], ...], targets [[x, y], ...]"
            f" and target_radius, got an error at {type(e).__name__}: {e}"
        ) from None
    grey = _rgba(0.45, 0.45, 0.5)
    lines = [_loop([(0, 0), (w, 0), (w, h), (0, h)], _rgba(0.2, 0.2, 0.25))]
    lines += [_loop(poly, grey) for poly in obstacles]
    spheres = [
        {
            "pose": _pose(x, y),
            "size": {"x": 2 * radius, "y": 2 * radius, "z": 0.02},
            "color": _rgba(0.1, 0.65, 0.3, 0.5),
        }
        for x, y in targets
    ]
    texts = [
        {
            "pose": _pose(x, y),
            "billboard": True,
            "font_size": 14.0,
            "scale_invariant": True,
            "color": _rgba(0.1, 0.45, 0.2),
            "text": str(i + 1),
        }
        for i, (x, y) in enumerate(targets)
    ]
    ent = _entity(f"world-{name}", t, lines=lines, spheres=spheres, texts=texts)
    ent["metadata"] = [{"key": "world", "value": name}]
    return {"deletions": [], "entities": [ent]}


def _marker(kind: str, i: int, t: float, x: float, y: float) -> dict[str, Any]:
    color = _rgba(0.85, 0.15, 0.1, 0.9) if kind == "collision" else _rgba(0.1, 0.6, 0.9, 0.9)
    shape = {"pose": _pose(x, y), "size": {"x": 0.25, "y": 0.25, "z": 0.25}, "color": color}
    return {"deletions": [], "entities": [_entity(f"{kind}-{i}", t, spheres=[shape])]}


def _plan_messages(put: Any, t: float, data: Mapping[str, Any]) -> None:
    """The ``/plan/path`` (and, when the event keeps one, ``/plan/map``) of a plan event;
    a malformed map is left out (ProtocolError from ``protocol.plan``: nothing half-drawn)."""
    path = data.get("path")
    if isinstance(path, list):
        poses = [
            _pose(float(q[0]), float(q[1]))
            for q in path
            if isinstance(q, list | tuple)
            and len(q) == 2
            and all(isinstance(c, int | float) and math.isfinite(c) for c in q)
        ]
        put("/plan/path", t, {"timestamp": _stamp(t), "frame_id": WORLD_FRAME, "poses": poses})
    if "map" not in data:
        return
    try:
        cell, (x0, y0), cells = map_from_dict(data["map"])
    except ProtocolError:
        return
    w = cells.shape[1]
    put(
        "/plan/map",
        t,
        {
            "timestamp": _stamp(t),
            "frame_id": WORLD_FRAME,
            "pose": _pose(x0, y0),
            "column_count": w,
            "cell_size": {"x": cell, "y": cell},
            "row_stride": w,
            "cell_stride": 1,
            "fields": [{"name": "occupancy", "offset": 0, "type": 1}],
            "data": base64.b64encode(cells.tobytes()).decode("ascii"),
        },
    )


def _log_message(e: Mapping[str, Any]) -> str:
    pose = e.get("pose")
    where = f" at ({pose[0]:.2f}, {pose[1]:.2f})" if pose else ""
    data = e.get("data") or {}
    extra = " ".join(f"{k}={v}" for k, v in data.items() if isinstance(v, str | int | float))
    return f"{e['kind']} at step {e['step']}{where}" + (f": {extra}" if extra else "")


# ---------------------------------------------------------------- the export


def _as_dict(record: RunRecord | Mapping[str, Any]) -> dict[str, Any]:
    """The record in its wire form, validated field by field (ProtocolError names the field)."""
    if isinstance(record, RunRecord):
        return finite(record_dict(record))  # a metric may be infinite; JSON takes none
    if not isinstance(record, Mapping):
        raise TypeError(f"expected a RunRecord or its dict, got {type(record).__name__}")
    body = {**record, "v": PROTOCOL_VERSION, "type": "run_record"}
    try:
        data = msgpack.packb(body, use_bin_type=True)
    except (TypeError, ValueError) as e:
        raise ValueError(f"run_record: not serialisable: {e}") from None
    return finite(record_dict(decode_run(data, RunRecord)))


def write_mcap(
    record: RunRecord | Mapping[str, Any],
    out: IO[bytes],
    world: Mapping[str, Any] | None = None,
) -> int:
    """Write the MCAP of a run record to ``out`` (a binary file); return the message count.

    ``record``: a :class:`RunRecord` or its :func:`protocol.runs.record_dict` form (validated:
    a bad field raises ProtocolError naming it); ``world``: the world's geometry (the dict of
    :func:`shipped_world`) for the ``/world`` scene, or None. ValueError for a malformed world;
    nothing is written to ``out`` before both are checked.
    """
    rec = _as_dict(record)
    t0 = float(rec["started"])
    scene = None if world is None else _scene(world, t0)

    def at(step: int) -> float:
        return t0 + step * CYCLE_S

    msgs: list[tuple[int, int, str, dict[str, Any]]] = []  # (log time ns, order, topic, msg)

    def put(topic: str, t: float, msg: dict[str, Any]) -> None:
        msgs.append((_ns(t), len(msgs), topic, msg))

    config = {k: rec.get(k) for k in _CONFIG_FIELDS}
    put("/run/config", t0, config)
    if scene is not None:
        put("/world", t0, scene)
    traj = rec["trajectory"]
    put(
        "/robot/trajectory",
        t0,
        {
            "timestamp": _stamp(t0),
            "frame_id": WORLD_FRAME,
            "poses": [_pose(x, y, th) for _, x, y, th in traj],
        },
    )
    for step, x, y, th in traj:
        t = at(step)
        put(
            "/tf",
            t,
            {
                "timestamp": _stamp(t),
                "parent_frame_id": WORLD_FRAME,
                "child_frame_id": ROBOT_FRAME,
                "translation": {"x": x, "y": y, "z": 0.0},
                "rotation": _quat(th),
            },
        )
        put(
            "/robot/pose",
            t,
            {"timestamp": _stamp(t), "frame_id": WORLD_FRAME, "pose": _pose(x, y, th)},
        )
    name = str(rec.get("client") or rec.get("robot") or "hsoc")
    for i, e in enumerate(rec["events"]):
        t = at(e["step"])
        pose = e.get("pose")
        if e["kind"] == "plan":  # the planning layer's: a path, sometimes a map; not a log line
            _plan_messages(put, t, e.get("data") or {})
            continue
        put(
            "/run/events",
            t,
            {
                "step": e["step"],
                "t": e["t"],
                "kind": e["kind"],
                "x": pose[0] if pose else None,
                "y": pose[1] if pose else None,
                "th": pose[2] if pose else None,
                "data": e.get("data") or {},
            },
        )
        put(
            "/run/log",
            t,
            {
                "timestamp": _stamp(t),
                "level": _LEVELS.get(e["kind"], LOG_INFO),
                "message": _log_message(e),
                "name": name,
                "file": "",
                "line": 0,
            },
        )
        if pose and e["kind"] in ("collision", "capture"):
            put("/world/events", t, _marker(e["kind"], i, t, pose[0], pose[1]))
    for step, caps, cols in rec["curve"]:
        put("/run/curve", at(step), {"step": step, "captures": caps, "collisions": cols})
    last = max(
        [int(rec.get("steps") or 0)]
        + [int(r[0]) for r in traj[-1:]]
        + [int(e["step"]) for e in rec["events"][-1:]]
        + [int(c[0]) for c in rec["curve"][-1:]]
    )
    summary = {k: v for k, v in rec.items() if k not in ("events", "curve", "trajectory")}
    put("/run/summary", at(last), summary)
    msgs.sort(key=lambda m: (m[0], m[1]))

    w = Writer(out, compression=CompressionType.ZSTD)
    w.start(profile="", library="hsoc")
    channels: dict[str, int] = {}
    used = {m[2] for m in msgs}
    for topic, schema in CHANNELS.items():
        if topic not in used:
            continue
        sid = w.register_schema(
            name=str(schema["title"]),
            encoding="jsonschema",
            data=json.dumps(schema, separators=(",", ":")).encode(),
        )
        channels[topic] = w.register_channel(topic=topic, message_encoding="json", schema_id=sid)
    seqs = dict.fromkeys(channels, 0)
    for ns, _, topic, msg in msgs:
        data = json.dumps(msg, separators=(",", ":"), allow_nan=False).encode()
        w.add_message(
            channels[topic], log_time=ns, data=data, publish_time=ns, sequence=seqs[topic]
        )
        seqs[topic] += 1
    w.add_metadata(
        "hsoc.run",
        {k: "" if v is None else str(v) for k, v in config.items()},
    )
    w.finish()
    return len(msgs)


def record_to_mcap(
    record: RunRecord | Mapping[str, Any], world: Mapping[str, Any] | None = None
) -> bytes:
    """The MCAP bytes of a run record (see :func:`write_mcap`)."""
    buf = io.BytesIO()
    write_mcap(record, buf, world)
    return buf.getvalue()


def shipped_world(name: str | None) -> dict[str, Any] | None:
    """A shipped world's geometry (for the ``/world`` scene and the dashboard's map), or None (no
    name, not a shipped world)."""
    if not name:
        return None
    from hsoc.server.sim.world import load_world, world_names

    if name not in world_names():
        return None
    w = load_world(name)
    return {
        "name": w.name,
        "size": list(w.size),
        "obstacles": [[list(p) for p in poly] for poly in w.obstacles],
        "targets": [list(t) for t in w.targets],
        "target_radius": w.target_radius,
        "robot_start": list(w.robot_start),
        "robot_radius": w.robot_radius,
    }


class ExportError(RuntimeError):
    """An export could not be made: the message says why (no such run, unwritable file)."""


def export_run(
    run_id: str, path: str | os.PathLike[str], data_dir: str | os.PathLike[str] | None = None
) -> int:
    """Write run ``run_id`` of the history in ``data_dir`` to the MCAP file ``path``.

    The file appears whole or not at all (written beside it, then renamed); returns its size.
    ExportError if there is no such run or the file cannot be written; HistoryError if the
    history cannot be opened.
    """
    from hsoc.client.history import History

    keys.check_id(run_id, "run id")
    hist = History(data_dir)
    try:
        rec = hist.record(run_id)
    finally:
        hist.close()
    if rec is None:
        raise ExportError(f"no run {run_id!r} in {hist.db_path}")
    data = record_to_mcap(rec, shipped_world(rec.summary.world))
    dest = Path(path)
    tmp = dest.with_name(f".{dest.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, dest)
    except OSError as e:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise ExportError(f"{dest}: cannot write: {e.strerror or e}") from None
    return len(data)
