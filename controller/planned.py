"""The planning layer: a reactive controller steered toward a waypoint on a planned path.

Saphira was layered: Konolige's gradient planner kept a path over a grid, and the reactive
behaviours followed it. :class:`Planned` wraps any controller that seeks a target (``cm``,
``ramp``, ``vfhplus``, ...) the same way. Each cycle:

1. the scan goes into the occupancy grid from the reported pose (``controller.occupancy``);
2. the path to the target is replanned (``controller.gradient``) every ``replan`` cycles
   (2 Hz at the defaults), at once when the target moves (a capture), and when a point of the
   path has come within the lethal distance of what the grid now holds;
3. the inner controller sees the waypoint instead of the target: its target bearing and
   distance, which TS and the CM's TA and TD read, are the waypoint's. When the target is
   nearer than ``near`` and in line of sight, or when the grid shows no way, it sees the
   target itself.

Everything else of the observation (the scan, the events, the pose) is passed on as is, and
``learn`` goes to the inner controller. Typical use::

    ctl = Planned(CoordinationModule())
    act = ctl.step(obs)                  # act.info["waypoint_x"], ["waypoint_y"], ["plan_m"]

``act.info["map_ms"]`` is what the layer itself cost that cycle: the grid update and, when it
replanned, the plan (``hsoc bench perf`` reports its p99).
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from .base import Action, Controller, Observation, within
from .gradient import GradientPlanner
from .occupancy import OccupancyGrid
from .recovery import Recovery

#: ``Planned``'s default recovery (a fresh ``Recovery``); None asks for none.
DEFAULT: Any = object()

#: Replan every this many cycles (0.1 s each): the issue's 2 Hz at least.
REPLAN = 5
#: The target itself is steered for when nearer than this (m) and in line of sight.
NEAR = 1.5


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class Planned:
    """``inner`` steered toward the waypoint of a gradient plan over the robot's own map."""

    def __init__(
        self,
        inner: Controller,
        grid: OccupancyGrid | None = None,
        planner: GradientPlanner | None = None,
        replan: int = REPLAN,
        near: float = NEAR,
        recovery: Recovery | None = DEFAULT,
    ) -> None:
        within("replan", replan, 1, 1000, " cycles")
        within("near", near, 0.0, 20.0, " m")
        self.inner = inner
        self.name = f"{inner.name}+gradient"
        self.grid = grid if grid is not None else OccupancyGrid()
        self.planner = planner if planner is not None else GradientPlanner()
        self.replan, self.near = int(replan), float(near)
        #: what a stalled robot does (``controller.recovery``); None: nothing
        self.recovery = Recovery() if recovery is DEFAULT else recovery
        #: plans made, and plans that found no way, since construction (``reset`` keeps them)
        self.plans = 0
        self.unreachable = 0
        #: a known map's segments (``seed_map``), drawn into the grid at every reset
        self.prior: np.ndarray | None = None
        self.reset()

    @classmethod
    def from_settings(cls, inner: Controller, settings: Mapping[str, Any]) -> Planned:
        """``inner`` planned with ``settings``: this layer's ``replan`` and ``near``,
        ``recovery`` (false: none), and the planner's ``radius``, ``margin``, ``safe``,
        ``weight`` and ``lookahead`` (``cm+gradient:{"planner.safe": 0.5}`` in a spec);
        TypeError naming an unknown one."""
        own = {k: settings[k] for k in ("replan", "near") if k in settings}
        planner_keys = ("radius", "margin", "safe", "weight", "lookahead")
        planner = GradientPlanner(**{k: settings[k] for k in planner_keys if k in settings})
        unknown = set(settings) - {"replan", "near", "recovery", *planner_keys}
        if unknown:
            raise TypeError(
                f"unknown planner setting(s) {', '.join(sorted(unknown))}; known: replan, "
                f"near, recovery, {', '.join(planner_keys)}"
            )
        on = settings.get("recovery", True)
        if not isinstance(on, bool):
            raise TypeError(f"planner setting recovery must be true or false, got {on!r}")
        recovery = Recovery() if on else None
        return cls(inner, planner=planner, recovery=recovery, **own)

    @staticmethod
    def defaults() -> dict[str, Any]:
        """Every setting :meth:`from_settings` takes, with its default."""
        g = GradientPlanner()
        return {
            "replan": REPLAN,
            "near": NEAR,
            "recovery": True,
            **{k: getattr(g, k) for k in ("radius", "margin", "safe", "weight", "lookahead")},
        }

    # the inner controller's learning switch, for make_controller and the client
    @property
    def learning(self) -> bool:
        """The inner controller's; AttributeError when it does not learn (``hasattr`` False)."""
        if not hasattr(self.inner, "learning"):
            raise AttributeError(f"{self.inner.name} does not learn")
        return bool(self.inner.learning)

    @learning.setter
    def learning(self, on: bool) -> None:
        if hasattr(self.inner, "learning"):
            self.inner.learning = on

    @property
    def save(self) -> Callable[[str | os.PathLike[str]], None]:
        """The inner controller's ``save`` (its learned state; the map is not kept: it is
        the robot's surroundings of one run). AttributeError when it has none, so that
        ``hasattr(ctl, "save")`` says whether a planned controller learns."""
        inner_save: Callable[[str | os.PathLike[str]], None] = self.inner.save  # type: ignore[attr-defined]
        return inner_save

    def seed_map(self, segments: np.ndarray) -> None:
        """Start every run's map from a known one: ``segments`` (M, 4) frame m (a loaded
        world's ``segments``), in the frame of the poses the robot reports."""
        self.prior = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
        self.grid.seed(self.prior)

    def reset(self) -> None:
        self.inner.reset()
        self.grid.reset()
        prior = getattr(self, "prior", None)  # None in the constructor's first reset
        if prior is not None:
            self.grid.seed(prior)
        self.path: np.ndarray | None = None
        self._goal: tuple[float, float] | None = None
        self._age = 0
        self._last: dict[str, float] = {}
        #: the grid showed no way even after a recovery: until the target moves
        self.gave_up = False
        if self.recovery is not None:
            self.recovery.reset()

    def step(self, obs: Observation) -> Action:
        if obs.pose is None or obs.target_bearing is None or obs.target_distance is None:
            return self.inner.step(obs)
        x, y, th = obs.pose
        t0 = time.perf_counter()
        self.grid.update(obs.pose, obs.ranges, obs.angles, obs.max_range)
        b, d = obs.target_bearing, obs.target_distance
        goal = (x + d * math.cos(th + b), y + d * math.sin(th + b))
        moved = self._goal is None or math.dist(goal, self._goal) > self.grid.cell
        if moved:
            self.gave_up = False
        self._age += 1
        if moved or self._age >= self.replan or self._blocked():
            self._plan((x, y), goal)
        map_ms = (time.perf_counter() - t0) * 1e3
        target = goal
        if self.path is not None and not (d < self.near and self._in_sight((x, y), goal)):
            target = self.planner.waypoint(self.path, (x, y))
        act = None
        rec = self.recovery
        if rec is not None:
            act = rec.step(obs.pose, target, self.grid, self.planner.radius + self.planner.margin)
            if rec.replan_now:  # the cells under the robot cleared, and a plan from there
                self.grid.clear(x, y, self.planner.radius + self.planner.margin)
                self._plan((x, y), goal)
                self.gave_up = self.path is None
        if act is None:
            seen = dataclasses.replace(
                obs,
                target_bearing=_wrap(math.atan2(target[1] - y, target[0] - x) - th),
                target_distance=math.dist(target, (x, y)),
            )
            act = self.inner.step(seen)
        self._last = {
            "waypoint_x": target[0],
            "waypoint_y": target[1],
            "plan_m": math.nan if self.path is None else _length(self.path),
            "plans": float(self.plans),
            "unreachable": float(self.unreachable),
            "map_scans": float(self.grid.scans),
            "map_ms": map_ms,
            "recoveries": float(0 if rec is None else rec.count),
            "gave_up": float(self.gave_up),
        }
        act.info.update(self._last)
        return act

    def _plan(self, here: tuple[float, float], goal: tuple[float, float]) -> None:
        self.path = self.planner.plan(self.grid, here, goal)
        self._goal, self._age = goal, 0
        self.plans += 1
        self.unreachable += self.path is None

    def learn(self, event: str, obs: Observation | None = None) -> None:
        self.inner.learn(event, obs)

    def plan_view(self) -> dict[str, Any]:
        """The map and the plan as a viewer draws them: ``grid`` (H, W) uint8, each cell's
        probability of an obstacle in percent, 255 where never seen (row 0 the lowest ``y``);
        ``origin`` the frame point (m) of cell (0, 0)'s corner; ``cell`` (m); ``path`` the
        planned points (m; empty without a plan); ``waypoint`` the point steered for."""
        lo = self.grid.logodds
        pct = np.rint(100.0 / (1.0 + np.exp(-lo))).astype(np.uint8)
        pct[lo == 0.0] = 255
        c = self.grid.cell
        path = [] if self.path is None else [(float(x), float(y)) for x, y in self.path]
        wp = (self._last["waypoint_x"], self._last["waypoint_y"]) if self._last else None
        return {
            "grid": pct,
            "origin": (self.grid.origin[0] * c, self.grid.origin[1] * c),
            "cell": c,
            "path": path,
            "waypoint": wp,
        }

    def introspect(self) -> dict[str, float]:
        return {**self.inner.introspect(), **self._last}

    def _in_sight(self, a: tuple[float, float], b: tuple[float, float]) -> bool:
        return self.planner.in_sight(self.grid, a, b)

    def _blocked(self) -> bool:
        """Whether the path (past the robot's own body) has come within the lethal distance
        of a cell the grid now holds occupied."""
        return self.path is not None and self.planner.blocked(self.grid, self.path)


def _length(path: np.ndarray) -> float:
    return float(np.hypot(*np.diff(path, axis=0).T).sum())
