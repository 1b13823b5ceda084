"""A map's task: where the robot starts and which goal(s) it seeks, given apart from the map.

Gazebo worlds, map_server maps and most ARIA maps hold obstacles only. A task gives them a start
and a goal, in the MAP's own frame (metres, the coordinates the map's own tools show), from a
small TOML sidecar, ``<stem>.task.toml`` next to the map (``world_0.world.gz`` ->
``world_0.task.toml``) or any path, and from keyword overrides, which win field by field::

    start = [-2.0, 3.0, 90.0]      # x, y (m), heading (degrees)
    goal = [-2.0, 13.0]            # one goal ... or targets = [[x, y], ...], one after the other
    goal_radius = 1.0              # optional (m): captured within this distance
    robot_radius = 0.25            # optional (m)

    from hsoc.server.sim.task import load_task, task_from_args
    t = task_from_args(start=(-2, 3, 90), goal=(-2, 13)).over(load_task("world_0.task.toml"))

Every problem raises :class:`~server.sim.world.WorldError` naming the file (or the argument), the
key and the reason. Whether the start and goals are free and inside the map is checked when the
task is placed in its map (:mod:`server.sim.mapworld`).
"""

from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .world import WorldError

Point = tuple[float, float]

#: The sidecar's name is the map's stem followed by this: ``map.yaml`` -> ``map.task.toml``.
SIDECAR_SUFFIX = ".task.toml"
#: Map file endings stripped to find the stem, longest first (``.world.gz`` before ``.gz``).
MAP_SUFFIXES = (".world.gz", ".sdf.gz", ".world", ".sdf", ".yaml", ".yml", ".map")
#: No task needs more targets than this; a larger count is a typo (as in TOML worlds).
MAX_TARGETS = 10_000
#: A sidecar is a few lines; anything larger than this (bytes) is not one.
MAX_SIDECAR_BYTES = 1 << 20

_KEYS = frozenset({"start", "goal", "targets", "goal_radius", "robot_radius"})
_FIELDS = ("start", "targets", "goal_radius", "robot_radius")


@dataclass(frozen=True)
class Task:
    """A start, a target sequence and two radii, each optional; all in the map's frame.

    ``start`` is ``(x, y, heading_deg)``; ``targets`` one or more ``(x, y)``. ``sources`` says
    where each set field came from (``{"start": "world_0.task.toml"}``), for error messages.
    """

    start: tuple[float, float, float] | None = None
    targets: tuple[Point, ...] | None = None
    goal_radius: float | None = None
    robot_radius: float | None = None
    sources: Mapping[str, str] = field(default_factory=dict)

    def over(self, base: Task) -> Task:
        """This task's fields where set, ``base``'s elsewhere."""
        vals: dict[str, Any] = {}
        sources = dict(base.sources)
        for name in _FIELDS:
            mine = getattr(self, name)
            vals[name] = getattr(base, name) if mine is None else mine
            if mine is not None:
                sources[name] = self.sources.get(name, "")
        return Task(**vals, sources=sources)

    def source(self, name: str) -> str:
        """Where field ``name`` came from, or "" when unknown or unset."""
        return self.sources.get(name, "")


def sidecar_path(map_path: str | os.PathLike[str]) -> Path:
    """The sidecar a map would have: ``<dir>/<stem>.task.toml``."""
    p = Path(map_path)
    return p.with_name(map_stem(p.name) + SIDECAR_SUFFIX)


def map_stem(filename: str) -> str:
    """A map's name without its format's ending: ``world_0.world.gz`` -> ``world_0``."""
    low = filename.lower()
    for suffix in MAP_SUFFIXES:
        if low.endswith(suffix) and len(filename) > len(suffix):
            return filename[: -len(suffix)]
    return Path(filename).stem


def load_task(path: str | os.PathLike[str]) -> Task:
    """Read a task sidecar; raise WorldError naming the file, the key and the reason."""
    p = Path(path)
    label = p.name
    try:
        if p.stat().st_size > MAX_SIDECAR_BYTES:
            raise WorldError(f"{label}: is larger than {MAX_SIDECAR_BYTES} bytes: not a task file")
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise WorldError(f"{p}: no such task file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise WorldError(f"{label}: cannot read: {e}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise WorldError(f"{label}: TOML syntax error: {e}") from None
    return task_from_dict(data, label)


def task_from_dict(data: Mapping[str, Any], label: str) -> Task:
    """Validate a task given as a mapping (a decoded sidecar); ``label`` names it in errors."""
    unknown = sorted(set(data) - _KEYS)
    if unknown:
        raise WorldError(
            f"{label}: {unknown[0]}: unknown key (allowed: {', '.join(sorted(_KEYS))})"
        )
    return _build(label, dict(data))


def task_from_args(
    *,
    start: Sequence[float] | None = None,
    goal: Sequence[float] | None = None,
    targets: Sequence[Sequence[float]] | None = None,
    goal_radius: float | None = None,
    robot_radius: float | None = None,
    label: str = "arguments",
) -> Task:
    """A task from keyword values (``load_world``'s overrides, the command line's options)."""
    given = {
        "start": start,
        "goal": goal,
        "targets": targets,
        "goal_radius": goal_radius,
        "robot_radius": robot_radius,
    }
    return _build(label, {k: v for k, v in given.items() if v is not None})


def _build(label: str, data: dict[str, Any]) -> Task:
    if "goal" in data and "targets" in data:
        raise WorldError(f"{label}: goal: give goal or targets, not both")
    vals: dict[str, Any] = {}
    if "start" in data:
        vals["start"] = _numbers(data["start"], 3, label, "start", "[x, y, heading_deg]")
    if "goal" in data:
        vals["targets"] = (_numbers(data["goal"], 2, label, "goal", "[x, y]"),)
    if "targets" in data:
        seq = data["targets"]
        if isinstance(seq, str | bytes) or not isinstance(seq, Sequence) or not seq:
            raise WorldError(f"{label}: targets: must be a non-empty list of [x, y], got {seq!r}")
        if len(seq) > MAX_TARGETS:
            raise WorldError(f"{label}: targets: has {len(seq)} targets, more than {MAX_TARGETS}")
        vals["targets"] = tuple(
            _numbers(p, 2, label, f"targets[{j}]", "[x, y]") for j, p in enumerate(seq)
        )
    for key in ("goal_radius", "robot_radius"):
        if key in data:
            v = data[key]
            if not _is_num(v) or not float(v) > 0:
                raise WorldError(f"{label}: {key}: must be a positive number (m), got {v!r}")
            vals[key] = float(v)
    sources = {("targets" if k == "goal" else k): label for k in data}
    return Task(**vals, sources=sources)


def _is_num(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _numbers(v: object, n: int, label: str, key: str, shape: str) -> tuple[float, ...]:
    """``v`` as a tuple of ``n`` finite floats, else a WorldError naming ``key``."""
    if isinstance(v, str | bytes) or not isinstance(v, Sequence) or len(v) != n:
        raise WorldError(f"{label}: {key}: must be {shape}, got {v!r}")
    if not all(_is_num(x) for x in v):
        raise WorldError(f"{label}: {key}: must be {shape} of finite numbers, got {v!r}")
    return tuple(float(x) for x in v)
