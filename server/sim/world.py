"""Worlds: declarative TOML files of bounds, obstacles and targets, validated once at load time.

A world is a rectangle ``size = [w, h]`` metres with its origin at the lower-left corner and walls
on its bounds, obstacles as rotated rectangles or simple polygons, a robot start pose and a target
sequence. Shipped worlds live in ``server/sim/worlds/<name>.toml``::

    from hsoc.server.sim import load_world, world_names
    world = load_world("table1")            # a shipped name ...
    world = load_world("/tmp/mine.toml")    # ... or a path
    world.segments                          # (M, 4) every edge the rangers and collisions see
    world = load_world("world_0.world.gz", start=(-2, 3, 90), goal=(-2, 13))  # another tool's map

Gazebo, map_server and ARIA maps are read by :mod:`server.sim.mapworld` (chosen by the file's
ending), with a start and goal from a task (:mod:`server.sim.task`); ``World.origin`` keeps the
map's frame.

The file format (every key is checked; unknown keys are refused so typos do not pass silently)::

    name = "table2"                          # optional, defaults to the file's stem
    description = "free text"                # optional
    size = [10.0, 10.0]                      # metres
    [robot]
    start = [5.0, 1.5, 90.0]                 # x, y (m), heading (degrees)
    radius = 0.25                            # optional, m
    [[obstacle]]                             # a rectangle ...
    center = [5.0, 5.0]
    size = [4.0, 0.6]
    angle = 0.0                              # optional, degrees
    [[obstacle]]                             # ... or a simple polygon
    polygon = [[1, 1], [2, 1], [1.5, 2]]
    [targets]
    radius = 0.3                             # optional, m
    sequence = [[5.0, 8.5]]                  # presented one at a time ...
    # random = {count = 15, seed = 3, clearance = 0.6}   # ... or deterministic free-space points

Every problem raises :class:`WorldError` naming the file, the key and the reason, e.g.
``table9.toml: obstacle[2].size: must be two positive numbers, got [1, -2]``.
"""

from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, TypeGuard

import numpy as np

from hsoc.protocol.names import unknown

from .geometry import (
    Pose,
    disc_clearance2,
    is_simple,
    points_in_polygons,
    rectangle,
    segments_of,
    signed_area,
)

#: Pioneer 1's body is about 45 x 50 cm; a 0.25 m disc covers it, as the paper's robot is a point
#: with a collision sensor.
DEFAULT_ROBOT_RADIUS = 0.25
#: A target is captured when the robot centre comes this close (m): about a robot radius, so the
#: paper's "elliptical targets" are reached by driving onto them.
DEFAULT_TARGET_RADIUS = 0.3
#: Random targets are drawn in batches of this many candidates (one vectorised test each).
_RANDOM_BATCH = 256
#: ... and give up after this many batches: the free space is too small for the clearance asked.
_RANDOM_MAX_BATCHES = 400
#: No world needs more targets than this; a larger count is a typo.
_MAX_TARGETS = 10_000

_TOP_KEYS = frozenset({"name", "description", "size", "robot", "obstacle", "targets"})
_ROBOT_KEYS = frozenset({"start", "radius"})
_RECT_KEYS = frozenset({"center", "size", "angle"})
_OBSTACLE_KEYS = _RECT_KEYS | {"polygon"}
_TARGET_KEYS = frozenset({"radius", "sequence", "random"})
_RANDOM_KEYS = frozenset({"count", "seed", "clearance"})

Point = tuple[float, float]
Polygon = tuple[Point, ...]


class WorldError(ValueError):
    """A world file is missing, unreadable, or describes an impossible world."""


@dataclass(frozen=True, eq=False)
class World:
    """A loaded, validated world. Immutable: a simulator resets against it as often as it likes.

    ``obstacles`` are stored counter-clockwise whatever order they were given in, so that every
    edge's outward side is to its right; ``segments`` ``(M, 4)`` holds the obstacle edges followed
    by the four walls (clockwise, i.e. facing into the room), and ``owner`` ``(M,)`` the obstacle
    index of each segment (-1 for a wall). The rangers' back-face culling relies on both orders.
    """

    name: str
    size: tuple[float, float]
    robot_start: Pose  # x, y (m), heading (rad)
    robot_radius: float
    obstacles: tuple[Polygon, ...]
    targets: tuple[Point, ...]
    target_radius: float
    source: str = "<memory>"
    description: str = ""
    #: Map-frame coordinates of this world's (0, 0): (0, 0) for TOML worlds; a map loaded from
    #: another tool (Gazebo, map_server, ARIA) keeps its own frame here (see to_map, from_map).
    origin: tuple[float, float] = (0.0, 0.0)
    segments: np.ndarray = field(init=False, repr=False)
    owner: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        polys = []
        for poly in self.obstacles:
            arr = np.asarray(poly, dtype=float)
            if signed_area(arr) < 0:
                arr = arr[::-1]
            polys.append(tuple((float(x), float(y)) for x, y in arr))
        object.__setattr__(self, "obstacles", tuple(polys))
        w, h = self.size
        walls = np.array([[0.0, 0.0], [0.0, h], [w, h], [w, 0.0]])  # clockwise: faces inward
        parts = [segments_of(np.asarray(p)) for p in polys] + [segments_of(walls)]
        seg = np.ascontiguousarray(np.vstack(parts), dtype=np.float64)
        owner = np.concatenate(
            [np.full(len(p), i, dtype=np.int64) for i, p in enumerate(polys)]
            + [np.full(4, -1, dtype=np.int64)]
        )
        seg.setflags(write=False)
        owner.setflags(write=False)
        object.__setattr__(self, "segments", seg)
        object.__setattr__(self, "owner", owner)

    def to_map(self, x: float, y: float) -> tuple[float, float]:
        """A world point in the map's own frame (what the map's tools show)."""
        return (x + self.origin[0], y + self.origin[1])

    def from_map(self, x: float, y: float) -> tuple[float, float]:
        """A point given in the map's own frame, in this world's [0, w] x [0, h]."""
        return (x - self.origin[0], y - self.origin[1])

    @property
    def obstacle_segments(self) -> np.ndarray:
        """Only the obstacle edges ``(M - 4, 4)`` (no walls)."""
        return self.segments[:-4]

    def free(self, points: np.ndarray, clearance: float) -> np.ndarray:
        """Whether a disc of radius ``clearance`` at each point ``(K, 2)`` is free; shape ``(K,)``.

        Inside the bounds, clear of every obstacle edge, and not inside any obstacle (a disc deep
        inside a large polygon is far from all its edges).
        """
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        w, h = self.size
        ok = (
            (pts[:, 0] >= clearance)
            & (pts[:, 0] <= w - clearance)
            & (pts[:, 1] >= clearance)
            & (pts[:, 1] <= h - clearance)
        )
        obs = self.obstacle_segments
        if len(obs):
            if clearance > 0:
                ok &= np.all(disc_clearance2(pts, obs) >= clearance * clearance, axis=1)
            ok &= ~points_in_polygons(pts, obs, self.owner[:-4])
        return ok

    def blocking_obstacle(self, point: Point, clearance: float) -> int | None:
        """Index of an obstacle that a disc at ``point`` overlaps or is inside, else None."""
        obs = self.obstacle_segments
        if not len(obs):
            return None
        pts = np.array([point], dtype=float)
        d2 = disc_clearance2(pts, obs)[0]
        if clearance > 0 and d2.min() < clearance * clearance:
            return int(self.owner[int(np.argmin(d2))])
        for i, poly in enumerate(self.obstacles):
            seg = segments_of(np.asarray(poly))
            if points_in_polygons(pts, seg, np.zeros(len(seg), dtype=np.int64))[0]:
                return i
        return None


# ---------------------------------------------------------------- loading


#: The most vertices one obstacle polygon of a TOML world may have (its simplicity check and
#: the ray caster's cost grow with them; a shipped world's have at most a dozen).
MAX_POLYGON_VERTICES = 10_000


def _worlds_dir() -> Any:
    return resources.files(__package__).joinpath("worlds")


def world_names() -> list[str]:
    """Names of the worlds shipped with the package, sorted."""
    names = [p.name[: -len(".toml")] for p in _worlds_dir().iterdir() if p.name.endswith(".toml")]
    return sorted(names)


def load_world(
    name_or_path: str | os.PathLike[str],
    *,
    start: Sequence[float] | None = None,
    goal: Sequence[float] | None = None,
    targets: Sequence[Sequence[float]] | None = None,
    goal_radius: float | None = None,
    robot_radius: float | None = None,
    task: str | os.PathLike[str] | None = None,
) -> World:
    """Load a shipped world by name (``"table1"``) or a world or map file by path; raise WorldError.

    The file's ending picks the reader: ``.world``/``.sdf`` (plain or ``.gz``) Gazebo,
    ``.yaml``/``.yml`` map_server, ``.map`` ARIA (:mod:`server.sim.mapworld`); anything else is
    a TOML world. A map takes its start and goal from a sidecar (``task``, else
    ``<stem>.task.toml`` next to it, :mod:`server.sim.task`); the keywords override any of them,
    in the map's frame: ``start`` (x, y, heading in degrees), ``goal`` (x, y) or ``targets``,
    ``goal_radius`` and ``robot_radius`` (m). On a TOML world they replace its own.
    """
    from .mapworld import load_map, map_format, retask
    from .task import Task, load_task, task_from_args

    arg = os.fspath(name_or_path)
    overrides = task_from_args(
        start=start,
        goal=goal,
        targets=targets,
        goal_radius=goal_radius,
        robot_radius=robot_radius,
        label=Path(arg).name if _shipped(arg) is None else f"{arg}.toml",
    )
    if map_format(arg) is not None:
        return load_map(Path(arg), overrides, task)
    world = _load_toml(arg)
    if task is None and not overrides.sources:
        return world
    base = load_task(task) if task is not None else Task()
    return retask(world, overrides.over(base))


def _shipped(arg: str) -> Any:
    """The shipped world file ``arg`` names (a bare name, not a path), or None."""
    if os.sep in arg or "/" in arg or arg.endswith(".toml"):
        return None
    shipped = _worlds_dir().joinpath(f"{arg}.toml")
    return shipped if shipped.is_file() else None


def _load_toml(arg: str) -> World:
    shipped = _shipped(arg)
    if shipped is not None:
        return parse_world(shipped.read_text(encoding="utf-8"), label=f"{arg}.toml", stem=arg)
    path = Path(arg)
    if not path.is_file():
        raise WorldError(f"{arg}: no such world file, and {unknown('world', arg, world_names())}")
    from .mapworld import read_capped  # MAX_FILE_BYTES at most

    try:
        text = read_capped(path, path.name, gz=False).decode("utf-8")
    except UnicodeDecodeError as e:
        raise WorldError(f"{path.name}: cannot read: {e}") from None
    world = parse_world(text, label=path.name, stem=path.stem)
    object.__setattr__(world, "source", str(path))
    return world


def parse_world(text: str, label: str = "<string>", stem: str = "world") -> World:
    """Parse and validate the TOML text of a world; ``label`` names it in error messages."""
    try:
        data = tomllib.loads(text)
        world = world_from_dict(data, label=label, stem=stem)
    except tomllib.TOMLDecodeError as e:
        raise WorldError(f"{label}: TOML syntax error: {e}") from None
    except RecursionError:
        raise WorldError(f"{label}: nests too deeply to be a world") from None
    object.__setattr__(world, "source", label)
    return world


def world_from_dict(data: Mapping[str, Any], label: str = "<dict>", stem: str = "world") -> World:
    """Validate a world given as a mapping (what the TOML file decodes to) and build it."""
    return _Parser(label).world(data, stem)


# ---------------------------------------------------------------- validation


def _is_num(v: object) -> TypeGuard[int | float]:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


class _Parser:
    """Checks one world mapping, naming ``label`` and the key in every error."""

    def __init__(self, label: str) -> None:
        self.label = label

    def fail(self, key: str, reason: str) -> WorldError:
        return WorldError(f"{self.label}: {key}: {reason}" if key else f"{self.label}: {reason}")

    def table(self, v: object, key: str, allowed: frozenset[str]) -> Mapping[str, Any]:
        if not isinstance(v, Mapping):
            raise self.fail(key, f"must be a table, got {v!r}")
        unknown = sorted(set(v) - allowed)
        if unknown:
            where = f"{key}." if key else ""
            raise self.fail(
                f"{where}{unknown[0]}",
                f"unknown key (allowed here: {', '.join(sorted(allowed))})",
            )
        return v

    def nums(self, v: object, key: str, n: int, positive: bool = False) -> tuple[float, ...]:
        vals = [float(x) for x in v] if isinstance(v, list) and all(_is_num(x) for x in v) else []
        if len(vals) != n or (positive and not all(x > 0 for x in vals)):
            what = {2: "two", 3: "three"}.get(n, str(n))
            kind = "positive numbers" if positive else "numbers"
            raise self.fail(key, f"must be {what} {kind}, got {v!r}")
        return tuple(vals)

    def num(self, v: object, key: str, lo: float | None = None, strict: bool = False) -> float:
        if not _is_num(v):
            raise self.fail(key, f"must be a number, got {v!r}")
        f = float(v)
        if lo is not None and (f <= lo if strict else f < lo):
            raise self.fail(key, f"must be {'>' if strict else '>='} {lo}, got {v!r}")
        return f

    def integer(self, v: object, key: str, lo: int, hi: int | None = None) -> int:
        if isinstance(v, bool) or not isinstance(v, int) or v < lo or (hi is not None and v > hi):
            rng = f"between {lo} and {hi}" if hi is not None else f">= {lo}"
            raise self.fail(key, f"must be an integer {rng}, got {v!r}")
        return v

    # -- sections

    def world(self, data: Mapping[str, Any], stem: str) -> World:
        data = self.table(data, "", _TOP_KEYS)
        name = data.get("name", stem)
        if not isinstance(name, str) or not name.strip():
            raise self.fail("name", f"must be a non-empty string, got {name!r}")
        desc = data.get("description", "")
        if not isinstance(desc, str):
            raise self.fail("description", f"must be a string, got {desc!r}")
        if "size" not in data:
            raise self.fail("size", "is missing (the world's [width, height] in metres)")
        w, h = self.nums(data["size"], "size", 2, positive=True)
        robot = self.table(data.get("robot", {}), "robot", _ROBOT_KEYS)
        if "start" not in robot:
            raise self.fail("robot.start", "is missing ([x, y, heading_deg])")
        sx, sy, sdeg = self.nums(robot["start"], "robot.start", 3)
        radius = DEFAULT_ROBOT_RADIUS
        if "radius" in robot:
            radius = self.num(robot["radius"], "robot.radius", 0.0, strict=True)
        raw_obs = data.get("obstacle", [])
        if not isinstance(raw_obs, list):
            raise self.fail(
                "obstacle", f"must be an array of tables ([[obstacle]]), got {raw_obs!r}"
            )
        polys = tuple(self.obstacle(o, i, w, h) for i, o in enumerate(raw_obs))
        # Build once without targets so free-space tests can use the world's own geometry.
        probe = World(name, (w, h), (sx, sy, math.radians(sdeg)), radius, polys, (), 1.0)
        self.check_start(probe, sx, sy, radius)
        if "targets" not in data:
            raise self.fail("targets", "is missing (a [targets] table with sequence or random)")
        t_radius, targets = self.targets(data["targets"], probe)
        return World(
            name=name,
            size=(w, h),
            robot_start=(sx, sy, math.radians(sdeg)),
            robot_radius=radius,
            obstacles=probe.obstacles,
            targets=targets,
            target_radius=t_radius,
            description=desc,
        )

    def obstacle(self, o: object, i: int, w: float, h: float) -> Polygon:
        key = f"obstacle[{i}]"
        o = self.table(o, key, _OBSTACLE_KEYS)
        if "polygon" in o:
            rect_keys = sorted(set(o) & _RECT_KEYS)
            if rect_keys:
                raise self.fail(
                    f"{key}.{rect_keys[0]}",
                    "does not apply to a polygon (give center+size or polygon)",
                )
            pts = o["polygon"]
            if not isinstance(pts, list) or len(pts) < 3:
                shown = repr(pts)[:80]
                raise self.fail(
                    f"{key}.polygon", f"must be a list of at least 3 [x, y] points, got {shown}"
                )
            if len(pts) > MAX_POLYGON_VERTICES:
                raise self.fail(
                    f"{key}.polygon",
                    f"has {len(pts)} vertices, more than a world's polygon may "
                    f"({MAX_POLYGON_VERTICES})",
                )
            arr = np.array([self.nums(p, f"{key}.polygon[{j}]", 2) for j, p in enumerate(pts)])
            if not is_simple(arr):
                raise self.fail(f"{key}.polygon", "is not simple (edges cross or vertices repeat)")
            if abs(signed_area(arr)) < 1e-12:
                raise self.fail(f"{key}.polygon", "has zero area")
        elif "center" in o or "size" in o:
            if "center" not in o:
                raise self.fail(f"{key}.center", "is missing (a rectangle needs center and size)")
            if "size" not in o:
                raise self.fail(f"{key}.size", "is missing (a rectangle needs center and size)")
            c = self.nums(o["center"], f"{key}.center", 2)
            s = self.nums(o["size"], f"{key}.size", 2, positive=True)
            ang = self.num(o.get("angle", 0.0), f"{key}.angle")
            arr = rectangle((c[0], c[1]), (s[0], s[1]), math.radians(ang))
        else:
            raise self.fail(key, "needs either center + size (a rectangle) or polygon")
        lo, hi = arr.min(axis=0), arr.max(axis=0)
        if hi[0] <= 0 or hi[1] <= 0 or lo[0] >= w or lo[1] >= h:
            raise self.fail(key, f"lies entirely outside the world (size [{w:g}, {h:g}])")
        return tuple((float(x), float(y)) for x, y in arr)

    def check_start(self, probe: World, x: float, y: float, radius: float) -> None:
        w, h = probe.size
        if not (radius <= x <= w - radius and radius <= y <= h - radius):
            raise self.fail(
                "robot.start",
                f"the robot (radius {radius:g}) at [{x:g}, {y:g}] is not inside the world "
                f"[0, {w:g}] x [0, {h:g}]",
            )
        hit = probe.blocking_obstacle((x, y), radius)
        if hit is not None:
            raise self.fail(
                "robot.start",
                f"the robot (radius {radius:g}) at [{x:g}, {y:g}] overlaps obstacle[{hit}]",
            )

    def targets(self, t: object, probe: World) -> tuple[float, tuple[Point, ...]]:
        t = self.table(t, "targets", _TARGET_KEYS)
        radius = DEFAULT_TARGET_RADIUS
        if "radius" in t:
            radius = self.num(t["radius"], "targets.radius", 0.0, strict=True)
        if ("sequence" in t) == ("random" in t):
            raise self.fail("targets", "needs exactly one of sequence or random")
        if "sequence" in t:
            return radius, self.sequence(t["sequence"], probe)
        return radius, self.random(t["random"], probe)

    def sequence(self, seq: object, probe: World) -> tuple[Point, ...]:
        if not isinstance(seq, list) or not seq:
            raise self.fail("targets.sequence", f"must be a non-empty list of [x, y], got {seq!r}")
        if len(seq) > _MAX_TARGETS:
            raise self.fail("targets.sequence", f"has {len(seq)} targets, more than {_MAX_TARGETS}")
        out = []
        w, h = probe.size
        for j, p in enumerate(seq):
            key = f"targets.sequence[{j}]"
            x, y = self.nums(p, key, 2)
            if not (0 < x < w and 0 < y < h):
                raise self.fail(key, f"[{x:g}, {y:g}] is outside the world [0, {w:g}] x [0, {h:g}]")
            hit = probe.blocking_obstacle((x, y), 0.0)
            if hit is not None:
                raise self.fail(key, f"[{x:g}, {y:g}] is inside obstacle[{hit}]")
            out.append((x, y))
        return tuple(out)

    def random(self, r: object, probe: World) -> tuple[Point, ...]:
        r = self.table(r, "targets.random", _RANDOM_KEYS)
        for k in ("count", "seed"):
            if k not in r:
                raise self.fail(f"targets.random.{k}", "is missing")
        count = self.integer(r["count"], "targets.random.count", 1, _MAX_TARGETS)
        seed = self.integer(r["seed"], "targets.random.seed", 0)
        clearance = probe.robot_radius
        if "clearance" in r:
            clearance = self.num(r["clearance"], "targets.random.clearance", 0.0)
        w, h = probe.size
        if 2 * clearance >= min(w, h):
            raise self.fail(
                "targets.random.clearance", f"{clearance:g} leaves no room in a {w:g} x {h:g} world"
            )
        rng = np.random.default_rng(seed)
        found: list[Point] = []
        for _ in range(_RANDOM_MAX_BATCHES):
            cand = rng.uniform(
                (clearance, clearance), (w - clearance, h - clearance), (_RANDOM_BATCH, 2)
            )
            ok = probe.free(cand, clearance)
            found.extend((float(x), float(y)) for x, y in cand[ok])
            if len(found) >= count:
                return tuple(found[:count])
        raise self.fail(
            "targets.random",
            f"found only {len(found)} of {count} free points with clearance {clearance:g} "
            f"in {_RANDOM_BATCH * _RANDOM_MAX_BATCHES} tries",
        )
