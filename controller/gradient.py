"""Konolige's gradient planner: a navigation function over the robot's occupancy grid.

Konolige ("A gradient method for realtime robot control", IROS 2000), the planner behind
Saphira's and later ARIA's path planning: every cell gets the cost of the cheapest way from it
to the goal, where a path pays its length times ``1 + Q(d)`` and ``Q``, the *intrinsic cost*,
falls with the distance ``d`` to the nearest obstacle; the robot follows the gradient of that
navigation function downhill. Here:

1. **cells the body cannot be in** (``d`` < ``radius + margin``, the robot's disc and a
   margin) cost infinity; beyond, ``Q(d) = weight (1 - (d - lethal) / safe)`` falls linearly
   to 0 at ``safe`` m past the lethal distance: a path keeps off walls where there is room,
   and still threads a gap where there is none;
2. **the navigation function** is computed from the goal outward (Dijkstra over a
   16-neighbourhood: the 8 neighbours and the 8 knight moves, whose directions every 26.6 deg
   keep grid paths within 3 % of straight lines; a move may not cut the corner of an
   infinite cell), toward the robot, A*-guided and stopped once the robot's cell is settled;
3. **the path** follows the search's parent links from the robot's cell down to the goal,
   then is pulled taut (a point is dropped when going straight past it costs no more than
   the chain it replaces: the grid's zigzags go, the clearance the cost paid for stays);
4. **the waypoint** a reactive controller steers for is the point ``lookahead`` m along the
   path; the goal itself when it is nearer than that and in line of sight.

Typical use (the planning layer calls it at 2 Hz, or when the map changes on the path)::

    planner = GradientPlanner()
    path = planner.plan(grid, start=(x, y), goal=(gx, gy))   # (P, 2) frame points, or None
    wx, wy = planner.waypoint(path, (x, y))
"""

from __future__ import annotations

import heapq
import math

import numpy as np
from numba import njit

from .grid_kernels import obstacle_distance
from .innate import DEFAULT_ROBOT_RADIUS
from .occupancy import OccupancyGrid

#: Added to the robot's radius for the lethal distance (m): the cells the body cannot enter.
MARGIN = 0.05
#: The intrinsic cost falls to 0 this far (m) past the lethal distance, from this much extra
#: cost per metre at the lethal edge (a metre along a wall costs two in the open).
#: Provisional: to be chosen with the planning layer on BARN's train worlds.
SAFE = 0.3
WEIGHT = 1.0
#: The waypoint's distance along the path (m): OA's reach.
LOOKAHEAD = 1.5

_INF = math.inf
#: The 16-neighbourhood: (di, dj), length in cells, and the two cells a knight move passes.
_MOVES = np.array(
    [
        (0, 1),
        (1, 0),
        (0, -1),
        (-1, 0),
        (1, 1),
        (1, -1),
        (-1, 1),
        (-1, -1),
        (1, 2),
        (2, 1),
        (-1, 2),
        (-2, 1),
        (1, -2),
        (2, -1),
        (-1, -2),
        (-2, -1),
    ],
    dtype=np.int64,
)


@njit(cache=True, nogil=True)
def _dijkstra(
    cost: np.ndarray, moves: np.ndarray, goal: int, start: int
) -> tuple[np.ndarray, np.ndarray]:
    """The navigation function of ``cost`` (H, W; inf: lethal, else >= 1 per cell length) from
    the cell ``goal`` (flat index), A*-guided toward ``start`` and stopped when ``start`` is
    settled: (value (H*W,) cost-to-goal, inf where not reached; parent (H*W,) the next cell
    toward the goal, -1 for none)."""
    h, w = cost.shape
    n = h * w
    value = np.full(n, _INF)
    parent = np.full(n, -1, dtype=np.int64)
    done = np.zeros(n, dtype=np.uint8)
    si, sj = start // w, start % w
    value[goal] = 0.0
    heap = [(math.hypot(goal // w - si, goal % w - sj), 0.0, goal)]
    while heap:
        _, g, u = heapq.heappop(heap)
        if done[u]:
            continue
        done[u] = 1
        if u == start:
            break
        ui, uj = u // w, u % w
        cu = cost[ui, uj]
        for k in range(moves.shape[0]):
            di, dj = moves[k, 0], moves[k, 1]
            vi, vj = ui + di, uj + dj
            if vi < 0 or vi >= h or vj < 0 or vj >= w:
                continue
            cv = cost[vi, vj]
            if cv == _INF:
                continue
            if abs(di) + abs(dj) == 2 and abs(di) == 1:  # diagonal: both side cells open
                if cost[ui + di, uj] == _INF or cost[ui, uj + dj] == _INF:
                    continue
            elif abs(di) + abs(dj) == 3:  # knight: the two cells it passes open
                if abs(di) == 2:
                    a, b = cost[ui + di // 2, uj], cost[ui + di // 2, uj + dj]
                else:
                    a, b = cost[ui, uj + dj // 2], cost[ui + di, uj + dj // 2]
                if a == _INF or b == _INF:
                    continue
            v = vi * w + vj
            if done[v]:
                continue
            step = math.sqrt(di * di + dj * dj)
            nv = g + step * 0.5 * (cu + cv)
            if nv < value[v]:
                value[v] = nv
                parent[v] = u
                heapq.heappush(heap, (nv + math.hypot(vi - si, vj - sj), nv, v))
    return value, parent


@njit(cache=True, nogil=True)
def _line_cost(cost: np.ndarray, i0: float, j0: float, i1: float, j1: float) -> float:
    """The cost of going straight between two cell positions: the cells' costs integrated
    along the segment (sampled every quarter cell; inf when it crosses a lethal cell), in the
    units of the navigation function."""
    n = int(max(abs(i1 - i0), abs(j1 - j0)) * 4.0) + 1
    total = 0.0
    for k in range(n + 1):
        t = k / n
        c = cost[math.floor(i0 + (i1 - i0) * t + 0.5), math.floor(j0 + (j1 - j0) * t + 0.5)]
        if c == _INF:
            return _INF
        total += c * (0.5 if k == 0 or k == n else 1.0)
    return total * math.hypot(i1 - i0, j1 - j0) / n


def _clear_line(lethal: np.ndarray, i0: float, j0: float, i1: float, j1: float) -> bool:
    """Whether the segment between two cell positions crosses no lethal cell."""
    return bool(_line_cost(np.where(lethal, _INF, 1.0), i0, j0, i1, j1) < _INF)


class GradientPlanner:
    """The navigation function over an occupancy grid, its path and its waypoint."""

    def __init__(
        self,
        radius: float = DEFAULT_ROBOT_RADIUS,
        margin: float = MARGIN,
        safe: float = SAFE,
        weight: float = WEIGHT,
        lookahead: float = LOOKAHEAD,
    ) -> None:
        if not radius > 0.0 or not margin >= 0.0 or not safe > 0.0 or not weight >= 0.0:
            raise ValueError("need radius > 0, margin >= 0, safe > 0 and weight >= 0")
        if not lookahead > 0.0:
            raise ValueError(f"lookahead must be > 0 m, got {lookahead!r}")
        self.radius, self.margin = float(radius), float(margin)
        self.safe, self.weight = float(safe), float(weight)
        self.lookahead = float(lookahead)
        #: the last plan's cost-to-goal per cell (inf: not reached; exact for the cells the
        #: search settled, an upper bound on the others) and lethal mask
        self.value: np.ndarray = np.zeros((0, 0))
        self.lethal: np.ndarray = np.zeros((0, 0), dtype=bool)

    def cost(self, occupied: np.ndarray, cell: float) -> np.ndarray:
        """Per-cell cost (H, W): inf within the lethal distance of an occupied cell, else
        ``1 + Q(d)`` (module docstring, step 1)."""
        lethal = (self.radius + self.margin) / cell
        reach = math.ceil(lethal + self.safe / cell)
        d = obstacle_distance(np.ascontiguousarray(occupied, dtype=np.uint8), reach)
        q = self.weight * np.clip(1.0 - (d - lethal) / (self.safe / cell), 0.0, 1.0)
        out = 1.0 + np.where(np.isfinite(d), q, 0.0)
        out[d < lethal] = math.inf
        return out

    def plan(
        self,
        grid: OccupancyGrid,
        start: tuple[float, float],
        goal: tuple[float, float],
    ) -> np.ndarray | None:
        """The path (P, 2) frame points from ``start`` to ``goal`` over ``grid`` (grown to hold
        both), or None when the grid shows no way (the goal, or the robot, walled in). A start
        or goal inside the lethal distance plans from the nearest cell the body can be in."""
        c = grid.cell
        pad = self.radius + self.margin + self.safe + c
        grid.cover(
            min(start[0], goal[0]) - pad,
            min(start[1], goal[1]) - pad,
            max(start[0], goal[0]) + pad,
            max(start[1], goal[1]) + pad,
        )
        cost = self.cost(grid.occupied(), c)
        self.lethal = ~np.isfinite(cost)
        s, g = self._free_cell(grid, start), self._free_cell(grid, goal)
        if s is None or g is None:
            self.value = np.full(cost.shape, math.inf)
            return None
        w = cost.shape[1]
        value, parent = _dijkstra(cost, _MOVES, g[0] * w + g[1], s[0] * w + s[1])
        self.value = value.reshape(cost.shape)
        u = s[0] * w + s[1]
        if not math.isfinite(value[u]):
            return None
        cells = [u]
        while cells[-1] != g[0] * w + g[1]:
            cells.append(int(parent[cells[-1]]))
        ij = np.array([(k // w, k % w) for k in cells], dtype=np.float64)
        ij = self._taut(ij, cost, value[np.asarray(cells)])
        pts = np.column_stack(
            ((ij[:, 1] + grid.origin[0] + 0.5) * c, (ij[:, 0] + grid.origin[1] + 0.5) * c)
        )
        if s == grid.cell_of(*start):
            pts[0] = start
        if g == grid.cell_of(*goal):
            pts[-1] = goal
        return pts

    def _free_cell(self, grid: OccupancyGrid, p: tuple[float, float]) -> tuple[int, int] | None:
        """The cell of ``p``, or the nearest one the body can be in within the lethal
        distance and a cell; None if there is none."""
        i, j = grid.cell_of(*p)
        h, w = self.lethal.shape
        if 0 <= i < h and 0 <= j < w and not self.lethal[i, j]:
            return i, j
        r = math.ceil((self.radius + self.margin) / grid.cell) + 1
        best: tuple[float, tuple[int, int]] | None = None
        for di in range(-r, r + 1):
            for dj in range(-r, r + 1):
                a, b = i + di, j + dj
                if 0 <= a < h and 0 <= b < w and not self.lethal[a, b]:
                    d = di * di + dj * dj
                    if best is None or d < best[0]:
                        best = (d, (a, b))
        return None if best is None else best[1]

    def _taut(self, ij: np.ndarray, cost: np.ndarray, value: np.ndarray) -> np.ndarray:
        """The chain of cells pulled taut: from each kept point, the farthest later point that
        a straight line reaches at no more cost than the chain between them (``value``, the
        navigation function along the chain, gives the chain's cost): the zigzags of the grid
        go, and a shortcut never buys length with clearance the cost paid for (module
        docstring, step 3)."""
        keep = [0]
        k = 0
        while k < len(ij) - 1:
            far = k + 1
            for m in range(len(ij) - 1, k + 1, -1):
                line = _line_cost(cost, ij[k, 0], ij[k, 1], ij[m, 0], ij[m, 1])
                if line <= value[k] - value[m] + 1e-6:
                    far = m
                    break
            keep.append(far)
            k = far
        return ij[keep]

    def waypoint(self, path: np.ndarray, here: tuple[float, float]) -> tuple[float, float]:
        """The point ``lookahead`` m along ``path`` from its point nearest ``here`` (the
        path's end when it is nearer)."""
        if len(path) == 1:
            return float(path[0, 0]), float(path[0, 1])
        seg = np.diff(path, axis=0)
        # the nearest point of the polyline to here: its segment and the fraction along it
        rel = np.asarray(here) - path[:-1]
        ll = np.maximum((seg**2).sum(axis=1), 1e-12)
        t = np.clip((rel * seg).sum(axis=1) / ll, 0.0, 1.0)
        near = path[:-1] + seg * t[:, None]
        k = int(np.argmin(((near - np.asarray(here)) ** 2).sum(axis=1)))
        left = self.lookahead
        p = near[k]
        for m in range(k, len(path) - 1):
            q = path[m + 1]
            d = float(np.hypot(*(q - p)))
            if d >= left:
                out = p + (q - p) * (left / d)
                return float(out[0]), float(out[1])
            left -= d
            p = q
        return float(path[-1, 0]), float(path[-1, 1])
