"""The MCAP export's schemas (``client.mcap_export``): Foxglove's well-known message types as
JSON schemas, by their names, and hsoc's own for the run's events, curve, configuration and
summary; the frames and the log levels the messages use."""

from __future__ import annotations

from typing import Any

#: Seconds per decision: the SIP cycle of every hsoc robot (10 Hz).
CYCLE_S = 0.1
WORLD_FRAME = "world"
ROBOT_FRAME = "base_link"
#: foxglove.Log levels of the event kinds (INFO for the rest).
_LEVELS = {
    "collision": 3,
    "watchdog": 3,
    "refused": 3,
    "server_lost": 3,
    "fault": 4,
}
LOG_INFO = 2

# ---------------------------------------------------------------- schemas

_TIME = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
}
_DURATION = {
    "type": "object",
    "title": "duration",
    "properties": {
        "sec": {"type": "integer"},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
}


def _obj(title: str, **props: Any) -> dict[str, Any]:
    return {"title": title, "type": "object", "properties": props}


def _num(*names: str) -> dict[str, Any]:
    return {n: {"type": "number"} for n in names}


_VEC3 = _obj("foxglove.Vector3", **_num("x", "y", "z"))
_POINT3 = _obj("foxglove.Point3", **_num("x", "y", "z"))
_QUAT = _obj("foxglove.Quaternion", **_num("x", "y", "z", "w"))
_COLOR = _obj("foxglove.Color", **_num("r", "g", "b", "a"))
_POSE = _obj("foxglove.Pose", position=_VEC3, orientation=_QUAT)


def _array(items: dict[str, Any]) -> dict[str, Any]:
    return {"type": "array", "items": items}


FRAME_TRANSFORM = _obj(
    "foxglove.FrameTransform",
    timestamp=_TIME,
    parent_frame_id={"type": "string"},
    child_frame_id={"type": "string"},
    translation=_VEC3,
    rotation=_QUAT,
)
POSE_IN_FRAME = _obj(
    "foxglove.PoseInFrame", timestamp=_TIME, frame_id={"type": "string"}, pose=_POSE
)
POSES_IN_FRAME = _obj(
    "foxglove.PosesInFrame", timestamp=_TIME, frame_id={"type": "string"}, poses=_array(_POSE)
)
LOG = _obj(
    "foxglove.Log",
    timestamp=_TIME,
    level={
        "title": "foxglove.LogLevel",
        "oneOf": [
            {"title": t, "const": i}
            for i, t in enumerate(("UNKNOWN", "DEBUG", "INFO", "WARNING", "ERROR", "FATAL"))
        ],
    },
    message={"type": "string"},
    name={"type": "string"},
    file={"type": "string"},
    line={"type": "integer", "minimum": 0},
)
_LINE = _obj(
    "foxglove.LinePrimitive",
    type={
        "title": "foxglove.LineType",
        "oneOf": [
            {"title": t, "const": i} for i, t in enumerate(("LINE_STRIP", "LINE_LOOP", "LINE_LIST"))
        ],
    },
    pose=_POSE,
    thickness={"type": "number"},
    scale_invariant={"type": "boolean"},
    points=_array(_POINT3),
    color=_COLOR,
    colors=_array(_COLOR),
    indices=_array({"type": "integer", "minimum": 0}),
)
_SHAPE = {"pose": _POSE, "size": _VEC3, "color": _COLOR}
_TEXT = _obj(
    "foxglove.TextPrimitive",
    pose=_POSE,
    billboard={"type": "boolean"},
    font_size={"type": "number"},
    scale_invariant={"type": "boolean"},
    color=_COLOR,
    text={"type": "string"},
)
_ENTITY = _obj(
    "foxglove.SceneEntity",
    timestamp=_TIME,
    frame_id={"type": "string"},
    id={"type": "string"},
    lifetime=_DURATION,
    frame_locked={"type": "boolean"},
    metadata=_array(
        _obj("foxglove.KeyValuePair", key={"type": "string"}, value={"type": "string"})
    ),
    arrows=_array({"title": "foxglove.ArrowPrimitive", "type": "object"}),
    cubes=_array(_obj("foxglove.CubePrimitive", **_SHAPE)),
    spheres=_array(_obj("foxglove.SpherePrimitive", **_SHAPE)),
    cylinders=_array(
        _obj("foxglove.CylinderPrimitive", **_SHAPE, **_num("bottom_scale", "top_scale"))
    ),
    lines=_array(_LINE),
    triangles=_array({"title": "foxglove.TriangleListPrimitive", "type": "object"}),
    texts=_array(_TEXT),
    models=_array({"title": "foxglove.ModelPrimitive", "type": "object"}),
)
SCENE_UPDATE = _obj(
    "foxglove.SceneUpdate",
    deletions=_array(
        _obj(
            "foxglove.SceneEntityDeletion",
            timestamp=_TIME,
            type={"oneOf": [{"title": "MATCHING_ID", "const": 0}, {"title": "ALL", "const": 1}]},
            id={"type": "string"},
        )
    ),
    entities=_array(_ENTITY),
)
GRID = _obj(
    "foxglove.Grid",
    timestamp=_TIME,
    frame_id={"type": "string"},
    pose=_POSE,
    column_count={"type": "integer", "minimum": 0},
    cell_size=_obj("foxglove.Vector2", **_num("x", "y")),
    row_stride={"type": "integer", "minimum": 0},
    cell_stride={"type": "integer", "minimum": 0},
    fields=_array(
        _obj(
            "foxglove.PackedElementField",
            name={"type": "string"},
            offset={"type": "integer", "minimum": 0},
            type={"title": "foxglove.NumericType", "oneOf": [{"title": "UINT8", "const": 1}]},
        )
    ),
    data={"type": "string", "contentEncoding": "base64"},
)
_OPT_NUM = {"type": ["number", "null"]}
RUN_EVENT = _obj(
    "hsoc.RunEvent",
    step={"type": "integer", "minimum": 0},
    t={"type": "number", "description": "wall-clock seconds since the run started"},
    kind={"type": "string"},
    x=_OPT_NUM,
    y=_OPT_NUM,
    th=_OPT_NUM,
    data={"type": "object"},
)
LEARNING_CURVE = _obj(
    "hsoc.LearningCurve",
    **{k: {"type": "integer", "minimum": 0} for k in ("step", "captures", "collisions")},
)
RUN_CONFIG = _obj("hsoc.RunConfig", run_id={"type": "string"}, robot={"type": "string"})
RUN_SUMMARY = _obj(
    "hsoc.RunSummary",
    run_id={"type": "string"},
    status={"type": "string"},
    metrics={"type": "object"},
    pauses={"type": "array"},
)

#: topic -> schema, in the order the channels are registered.
CHANNELS: dict[str, dict[str, Any]] = {
    "/tf": FRAME_TRANSFORM,
    "/robot/pose": POSE_IN_FRAME,
    "/robot/trajectory": POSES_IN_FRAME,
    "/world": SCENE_UPDATE,
    "/world/events": SCENE_UPDATE,
    "/plan/map": GRID,
    "/plan/path": POSES_IN_FRAME,
    "/run/log": LOG,
    "/run/events": RUN_EVENT,
    "/run/curve": LEARNING_CURVE,
    "/run/config": RUN_CONFIG,
    "/run/summary": RUN_SUMMARY,
}
_CONFIG_FIELDS = (
    "run_id", "robot", "controller", "source", "client", "world", "model", "ranger", "seed",
    "budget", "learning", "initial_state", "operator", "started", "targets_total",
)  # fmt: skip


# ---------------------------------------------------------------- message builders
