"""The global planner ROS move_base pairs with DWA: a shortest path on the robot's own costmap.

BARN's baseline is move_base with NavFn (a shortest path on a costmap) feeding its DWA local
planner; the 1997 DWA alone steers at the target and stops in front of anything between it and
the target (docs/BASELINES.md, "DWA"). This is that global layer, built as move_base builds it
when it has no map:

1. **the costmap**: a certainty grid (``controller.certainty``, HIMM) of ``size`` m around the
   robot, in the odometry frame, marked by readings nearer than ``mark_range`` and cleared along
   beams up to ``clear_range`` (ROS costmap_2d's obstacle_range 2.5 m and raytrace_range 3 m);
   a cell is occupied from one reading on. Unknown space is free (NavFn's allow_unknown);
2. **inflation**: a cell whose centre is nearer than ``radius`` (the local planner's checked
   disc, so that every path is one it can drive) to an occupied cell's is lethal; out to
   ``inflation`` m it costs ``1 + weight exp(-scale (d - radius))`` per cell (ROS's inflation
   layer: radius 0.55 m, cost_scaling_factor 10), free cells 1;
3. **the path**: A* from the robot's cell to the goal's (clamped to the grid), every
   ``replan`` cycles and whenever the target moves or the path is blocked or left behind.
   With no path, move_base's recovery: the costmap is cleared beyond 3 m of the robot, then
   beyond 4 robot radii, planning after each; still none, and the local planner steers at the
   target itself until the next try;
4. **the waypoint** handed to the local planner: the point ``lookahead`` m along the path
   from where the robot is nearest to it (the goal itself when nearer than that), or the
   farthest point before it that the robot sees in a straight line through no lethal cell (a
   waypoint past a corner would aim the robot at the corner's obstacle).

Typical use (``controller.dwa.DWA(planner=True)`` does this each cycle)::

    gp = GridPlanner()
    gp.update(obs)                                  # the scan into the costmap
    wp = gp.waypoint(obs.pose, goal)                # (x, y) odometry frame, or None: no path
"""

from __future__ import annotations

import math

import numpy as np

from .base import DEFAULT_ROBOT_RADIUS, Observation
from .certainty import HIMM_HIT, CertaintyGrid
from .grid_kernels import astar, inflated_cost

#: The costmap's size (m a side) and cell (m): 16 m around the robot (a goal farther away is
#: planned to the nearest point of the grid's edge, re-planned as the robot comes nearer); 5 cm
#: cells (ROS's usual costmap resolution), a fifth of the robot's radius, so that a BARN gap the
#: robot can pass is not closed by rounding.
GP_SIZE = 16.0
GP_CELL = 0.05
#: ROS costmap_2d's defaults: readings mark obstacles within 2.5 m, beams clear space to 3 m.
GP_MARK_RANGE = 2.5
GP_CLEAR_RANGE = 3.0
#: ROS's inflation layer defaults: inflation_radius 0.55 m, cost_scaling_factor 10 (1/m).
GP_INFLATION = 0.55
GP_COST_SCALE = 10.0
#: NavFn adds the costmap's cost (at most 252 beside the lethal core) to a neutral 50 per cell:
#: an inflated cell costs up to 252 / 50 = 5 free cells more.
GP_INFLATION_WEIGHT = 252.0 / 50.0
#: Replan every 5 cycles (2 Hz), and at once when the path is blocked or the robot strays.
GP_REPLAN = 5
#: The waypoint is this far (m) along the path: about the local planner's horizon (1.7 s at
#: 0.3 m/s is 0.5 m of arc) plus a robot length, so it leads the robot round a corner early.
GP_LOOKAHEAD = 1.0
#: A robot farther than this (m) from its path has left it: replan.
GP_STRAY = 0.5
#: move_base's recovery when no path is found: clear the costmap beyond 3 m of the robot
#: (conservative_reset, reset_distance 3 m), then beyond 4 robot radii (aggressive_reset: 4
#: circumscribed radii), planning after each. A negative entry counts in radii.
GP_RESETS = (3.0, -4.0)
#: Cells within this many cells of the robot are passable for the search even if inflated: a
#: robot that brushed an obstacle (or whose margin holds noise) can still plan its way out.
_START_FREE = 1.5


class GridPlanner:
    """A* on a costmap from the robot's scans, and the waypoint ahead on the path."""

    def __init__(
        self,
        radius: float = DEFAULT_ROBOT_RADIUS,
        size: float = GP_SIZE,
        cell: float = GP_CELL,
        mark_range: float = GP_MARK_RANGE,
        clear_range: float = GP_CLEAR_RANGE,
        inflation: float = GP_INFLATION,
        cost_scale: float = GP_COST_SCALE,
        replan: int = GP_REPLAN,
        lookahead: float = GP_LOOKAHEAD,
    ) -> None:
        if radius <= 0 or cell <= 0 or size < 10 * cell or inflation < radius:
            raise ValueError("need radius > 0, cell > 0, size >= 10 cells, inflation >= radius")
        if replan < 1 or lookahead <= 0:
            raise ValueError(f"need replan >= 1 and lookahead > 0, got {replan}, {lookahead}")
        n = round(size / cell)
        self.grid = CertaintyGrid(n + 1 - n % 2, cell)  # odd: the robot's cell is the centre
        self.radius, self.cell = float(radius), float(cell)
        self.mark_range, self.clear_range = float(mark_range), float(clear_range)
        self.inflation, self.cost_scale = float(inflation), float(cost_scale)
        self.replan, self.lookahead = int(replan), float(lookahead)
        self.reset()

    def reset(self) -> None:
        self.grid.reset()
        self.path = np.zeros((0, 2))  # (P, 2) odometry frame, robot to goal
        self._goal: tuple[float, float] | None = None
        self._age = 0
        self._along = 0  # index of the path point the robot was last nearest
        self.resets = 0  # costmap clearings after a failed plan
        self._lethal: np.ndarray | None = None  # the last plan's lethal cells ...
        self._lethal_origin: tuple[int, int] | None = None  # ... and the grid's origin then
        self.plans = 0

    def update(self, obs: Observation) -> None:
        """Mark and clear the costmap with this cycle's scan (needs ``obs.pose``)."""
        if obs.pose is None:
            return
        x, y, _ = obs.pose
        self.grid.follow(x, y)
        self.grid.update(
            obs.pose, obs.ranges, obs.angles, obs.max_range, self.mark_range, self.clear_range
        )

    def costmap(self) -> np.ndarray:
        """Per-cell cost of the grid (``grid.c``'s shape): inf lethal, else 1 or more."""
        occupied = (self.grid.c >= HIMM_HIT).astype(np.uint8)
        cell = self.cell
        reach = math.floor(self.inflation / cell + 1e-9)  # cells within the inflation radius
        return inflated_cost(
            occupied, reach, self.radius / cell, self.cost_scale * cell, GP_INFLATION_WEIGHT
        )

    def _cells(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Grid rows and columns of points (P, 2), clamped to the grid: two (P,) int arrays."""
        assert self.grid.origin is not None
        n = self.grid.size
        j = np.floor(pts[:, 0] / self.cell).astype(np.int64) - self.grid.origin[0]
        i = np.floor(pts[:, 1] / self.cell).astype(np.int64) - self.grid.origin[1]
        return i.clip(0, n - 1), j.clip(0, n - 1)

    def _cell(self, x: float, y: float) -> tuple[int, int]:
        i, j = self._cells(np.array([[x, y]]))
        return int(i[0]), int(j[0])

    def plan(self, start: tuple[float, float], goal: tuple[float, float]) -> bool:
        """A* from ``start`` to ``goal`` (odometry frame); sets :attr:`path`; False: no path."""
        if self.grid.origin is None:
            return False
        cost = self.costmap()
        self._lethal = np.isinf(cost)
        self._lethal_origin = self.grid.origin
        n = self.grid.size
        si, sj = self._cell(*start)
        gi, gj = self._cell(*goal)
        near = math.ceil(_START_FREE)
        for i in range(max(si - near, 0), min(si + near + 1, n)):
            for j in range(max(sj - near, 0), min(sj + near + 1, n)):
                if math.hypot(i - si, j - sj) <= _START_FREE:
                    cost[i, j] = min(cost[i, j], 1.0 + GP_INFLATION_WEIGHT)
        cost[gi, gj] = min(cost[gi, gj], 1.0 + GP_INFLATION_WEIGHT)  # a target beside a wall
        self.plans += 1
        reached, parent = astar(cost, si * n + sj, gi * n + gj)
        if not reached:
            self.path = np.zeros((0, 2))
            return False
        cells = [gi * n + gj]
        while parent[cells[-1]] >= 0:
            cells.append(int(parent[cells[-1]]))
        flat = np.array(cells[::-1], dtype=np.int64)
        ox, oy = self.grid.origin
        pts = np.stack(
            ((ox + flat % n + 0.5) * self.cell, (oy + flat // n + 0.5) * self.cell), axis=1
        )
        pts[0], pts[-1] = start, goal
        self.path = pts
        self._along = 0
        return True

    def _blocked(self) -> bool:
        """Whether a cell of the path ahead has become occupied (an obstacle seen on it)."""
        ahead = self.path[self._along + 1 : -1]
        if ahead.shape[0] == 0 or self.grid.origin is None:
            return False
        i, j = self._cells(ahead)
        return bool((self.grid.c[i, j] >= HIMM_HIT).any())

    def waypoint(
        self, pose: tuple[float, float, float], goal: tuple[float, float]
    ) -> tuple[float, float] | None:
        """The point ``lookahead`` m along the path to ``goal`` (odometry frame); None: none."""
        x, y, _ = pose
        last = self._goal
        moved = last is None or math.hypot(goal[0] - last[0], goal[1] - last[1]) > self.cell
        self._age += 1
        stray = False
        if self.path.shape[0]:
            d = np.hypot(self.path[:, 0] - x, self.path[:, 1] - y)
            self._along = self._along + int(np.argmin(d[self._along :]))
            stray = float(d[self._along]) > GP_STRAY
        failed = not self.path.shape[0]
        if moved or (self._age >= self.replan) or (not failed and (stray or self._blocked())):
            self._goal, self._age = goal, 0
            if not self._plan_or_clear((x, y), goal):
                return None
        if not self.path.shape[0]:  # no path, and not yet time to try again
            return None
        pts = self.path[self._along :]
        if pts.shape[0] < 2:
            return goal
        seg = np.hypot(np.diff(pts[:, 0]), np.diff(pts[:, 1]))
        run = np.concatenate(([0.0], np.cumsum(seg)))
        k = min(int(np.searchsorted(run, self.lookahead)), pts.shape[0] - 1)
        # the farthest point within the lookahead the robot sees in a straight line: a
        # waypoint past a corner would aim the robot at the corner's obstacle
        while k > 1 and not self._line_free((x, y), (float(pts[k, 0]), float(pts[k, 1]))):
            k -= 1
        if k == pts.shape[0] - 1:
            return goal
        return float(pts[k, 0]), float(pts[k, 1])

    def _plan_or_clear(self, start: tuple[float, float], goal: tuple[float, float]) -> bool:
        """:meth:`plan`; if there is no path, move_base's recovery: clear the costmap outside
        :data:`GP_RESETS` of the robot (conservative, then aggressive), planning after each."""
        if self.plan(start, goal):
            return True
        for reach in GP_RESETS:
            self.clear_beyond(start, reach * (self.radius if reach < 0 else 1.0))
            self.resets += 1
            if self.plan(start, goal):
                return True
        return False

    def clear_beyond(self, centre: tuple[float, float], reach: float) -> None:
        """Forget every obstacle farther than ``reach`` m (in x or y) from ``centre``."""
        if self.grid.origin is None:
            return
        ci, cj = self._cell(*centre)
        k = math.ceil(abs(reach) / self.cell)
        keep = self.grid.c[max(ci - k, 0) : ci + k + 1, max(cj - k, 0) : cj + k + 1].copy()
        self.grid.c[:] = 0
        self.grid.c[max(ci - k, 0) : ci + k + 1, max(cj - k, 0) : cj + k + 1] = keep

    def _line_free(self, a: tuple[float, float], b: tuple[float, float]) -> bool:
        """Whether the segment ``a``-``b`` crosses no lethal cell of the last plan (the robot's
        own neighbourhood, where the search starts, excepted)."""
        lethal, origin = self._lethal, self._lethal_origin
        if lethal is None or origin is None:
            return True
        length = math.hypot(b[0] - a[0], b[1] - a[1])
        n = max(2, math.ceil(length / (self.cell / 2.0)) + 1)
        t = np.linspace(0.0, 1.0, n)
        t = t[t * length > _START_FREE * self.cell]
        j = np.floor((a[0] + t * (b[0] - a[0])) / self.cell).astype(np.int64) - origin[0]
        i = np.floor((a[1] + t * (b[1] - a[1])) / self.cell).astype(np.int64) - origin[1]
        size = lethal.shape[0]
        inside = (i >= 0) & (i < size) & (j >= 0) & (j < size)
        return not bool(lethal[i[inside], j[inside]].any())
