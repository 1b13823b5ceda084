"""The worlds of ``hsoc bench navigate``: each loaded once per process, and analysed once.

Before anything runs, every world is analysed: a world the robot's disc cannot pass through
is reported as such and not run; the others get their shortest and reference path lengths and
difficulty measures (:func:`server.sim.grid.difficulty`).
"""

from __future__ import annotations

from typing import Any

from hsoc.bench.corpus import WorldSpec

#: Worlds a process has loaded, by name (a worker runs many cells of the same world).
_LOADED: dict[str, Any] = {}
#: ... at most this many at a time (a BARN world is ~1 MB with its segments and caches).
_LOADED_MAX = 8


def load(spec: WorldSpec) -> Any:
    """The world of ``spec``, loaded once per process (the last :data:`_LOADED_MAX` kept)."""
    key = repr(spec)
    if key not in _LOADED:
        if len(_LOADED) >= _LOADED_MAX:
            _LOADED.pop(next(iter(_LOADED)))
        _LOADED[key] = spec.load()
    return _LOADED[key]


def analyse(spec: WorldSpec) -> dict[str, Any]:
    """Load ``spec`` and measure it: passable?, shortest and reference lengths, difficulty."""
    from hsoc.server.sim import WorldError
    from hsoc.server.sim.grid import difficulty, passable, shortest_path

    info: dict[str, Any] = spec.label()
    try:
        world = load(spec)
    except WorldError as e:
        return info | {"passable": False, "reason": f"cannot load: {e}"}
    info["targets"] = len(world.targets)
    ok = passable(world)
    if not ok.passable:
        return info | {"passable": False, "reason": ok.reason}
    start = world.robot_start[:2]
    shortest = reference = 0.0
    legs = []
    for goal in world.targets:
        near = shortest_path(world, start, goal, goal_tolerance=world.target_radius)
        full = shortest_path(world, start, goal)
        if near is None or full is None:  # passable() said it is; a planner disagreement
            return info | {"passable": False, "reason": f"no path to {goal}"}
        shortest += near.length
        reference += full.length
        legs.append(full)
        start = goal
    diff = difficulty(world, legs[0]) if len(legs) == 1 else difficulty(world)
    info |= {
        "passable": True,
        "shortest_m": round(shortest, 3),
        "planner_reference_m": round(reference, 3),
        "difficulty": {k: round(float(v), 4) for k, v in diff.items()},
    }
    if spec.reference_m is None:
        info["reference_m"] = round(reference, 3)
    return info
