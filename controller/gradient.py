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

import math

import numpy as np
from numba import njit

from .base import DEFAULT_ROBOT_RADIUS, within
from .occupancy import OccupancyGrid

#: Added to the robot's radius for the lethal distance (m): the cells the body cannot enter.
MARGIN = 0.05
#: The intrinsic cost falls to 0 this far (m) past the lethal distance, from this much extra
#: cost per metre at the lethal edge (a metre along a wall costs two in the open).
#: Chosen with the waypoint's distance on BARN's train worlds (notes/controller-history.md §13).
SAFE = 0.3
WEIGHT = 1.0
#: The waypoint's distance along the path (m): OA's reach.
LOOKAHEAD = 1.5

_INF = math.inf
#: The A* heuristic's factor: a thousandth over 1 breaks the ties of equal estimates toward
#: the robot (a path at most 0.1 % dearer than the cheapest, and far fewer cells searched).
_TIE = 1.001
#: The 16-neighbourhood (di, dj, then the two cells a move passes, which must be open: the
#: sides of a diagonal, the two cells a knight move crosses; the move itself for a straight
#: one) and each move's length in cells.
_MOVES = np.array(
    [
        (0, 1, 0, 1, 0, 1),
        (1, 0, 1, 0, 1, 0),
        (0, -1, 0, -1, 0, -1),
        (-1, 0, -1, 0, -1, 0),
        (1, 1, 1, 0, 0, 1),
        (1, -1, 1, 0, 0, -1),
        (-1, 1, -1, 0, 0, 1),
        (-1, -1, -1, 0, 0, -1),
        (1, 2, 0, 1, 1, 1),
        (2, 1, 1, 0, 1, 1),
        (-1, 2, 0, 1, -1, 1),
        (-2, 1, -1, 0, -1, 1),
        (1, -2, 0, -1, 1, -1),
        (2, -1, 1, 0, 1, -1),
        (-1, -2, 0, -1, -1, -1),
        (-2, -1, -1, 0, -1, -1),
    ],
    dtype=np.int64,
)
_LENGTHS = np.hypot(_MOVES[:, 0], _MOVES[:, 1])
_SQRT2, _SQRT5 = math.sqrt(2.0), math.sqrt(5.0)


@njit(cache=True, nogil=True, inline="always")
def _grid_distance(di: int, dj: int) -> float:
    """The length of the shortest 16-neighbourhood path over ``(di, dj)`` cells in the open:
    knight and straight moves when the slope is under 1/2, knight and diagonal ones above.
    A norm, so an admissible and consistent A* heuristic; unlike the straight-line distance
    it is exact in the open, so a search there settles little more than the path's cells."""
    a, b = abs(di), abs(dj)
    if b > a:
        a, b = b, a
    if 2 * b <= a:
        return b * _SQRT5 + (a - 2 * b)
    return (a - b) * _SQRT5 + (2 * b - a) * _SQRT2


@njit(cache=True, nogil=True)
def _push(keys: np.ndarray, ids: np.ndarray, size: int, key: float, v: int) -> int:
    """Push ``(key, v)`` onto the binary min-heap held in ``keys[:size]``/``ids[:size]``; the
    new size (the arrays must have room)."""
    k = size
    while k > 0:
        up = (k - 1) >> 1
        if keys[up] <= key:
            break
        keys[k], ids[k] = keys[up], ids[up]
        k = up
    keys[k], ids[k] = key, v
    return size + 1


@njit(cache=True, nogil=True)
def _pop(keys: np.ndarray, ids: np.ndarray, size: int) -> int:
    """Remove the heap's top (read it from ``ids[0]`` first); the new size."""
    size -= 1
    key, v = keys[size], ids[size]
    k = 0
    while True:
        c = 2 * k + 1
        if c >= size:
            break
        if c + 1 < size and keys[c + 1] < keys[c]:
            c += 1
        if key <= keys[c]:
            break
        keys[k], ids[k] = keys[c], ids[c]
        k = c
    keys[k], ids[k] = key, v
    return size


@njit(cache=True, nogil=True)
def _dijkstra(
    cost: np.ndarray,
    goal: int,
    start: int,
    value: np.ndarray,
    parent: np.ndarray,
    stamp: np.ndarray,
    gen: int,
) -> bool:
    """The navigation function of ``cost`` (H, W; inf: lethal, else >= 1 per cell length) from
    the cell ``goal`` (flat index), A*-guided toward ``start`` and stopped when ``start`` is
    settled; whether it was reached. Into the (H*W,) buffers, kept from plan to plan so that a
    search costs the cells it touches, not the grid: ``stamp[v]`` is ``gen`` for a cell
    reached by this search and ``gen + 1`` once settled; only then do ``value[v]`` (the
    cost-to-goal) and ``parent[v]`` (the next cell toward the goal, -1 at the goal) hold.
    The open set is a binary heap in two flat arrays (a cell may sit in it more than once; a
    settled one is skipped)."""
    h, w = cost.shape
    flat = cost.ravel()
    off = np.empty((16, 3), dtype=np.int64)  # each move's flat offset and its two passed cells'
    for k in range(16):
        for m in range(3):
            off[k, m] = _MOVES[k, 2 * m] * w + _MOVES[k, 2 * m + 1]
    si = start // w
    sj = start - si * w
    gi = goal // w
    value[goal], parent[goal], stamp[goal] = 0.0, -1, gen
    keys = np.empty(4096)
    ids = np.empty(4096, dtype=np.int64)
    size = _push(keys, ids, 0, _grid_distance(gi - si, goal - gi * w - sj), goal)
    while size > 0:
        u = ids[0]
        size = _pop(keys, ids, size)
        if stamp[u] == gen + 1:
            continue
        stamp[u] = gen + 1
        if u == start:
            return True
        g = value[u]
        ui = u // w
        uj = u - ui * w
        cu = flat[u]
        if size + 16 > keys.size:  # room for every push of this cell
            keys = np.concatenate((keys, np.empty(keys.size)))
            ids = np.concatenate((ids, np.empty(ids.size, dtype=np.int64)))
        inside = 2 <= ui < h - 2 and 2 <= uj < w - 2
        for k in range(16):
            vi, vj = ui + _MOVES[k, 0], uj + _MOVES[k, 1]
            if not inside and (vi < 0 or vi >= h or vj < 0 or vj >= w):
                continue
            v = u + off[k, 0]
            cv = flat[v]
            if cv == _INF:
                continue
            if k >= 4 and (  # no corner cut: the cells the move passes are open
                flat[u + off[k, 1]] == _INF or flat[u + off[k, 2]] == _INF
            ):
                continue
            sv = stamp[v]
            if sv == gen + 1:
                continue
            nv = g + _LENGTHS[k] * 0.5 * (cu + cv)
            if sv != gen or nv < value[v]:
                value[v], parent[v], stamp[v] = nv, u, gen
                size = _push(keys, ids, size, nv + _TIE * _grid_distance(vi - si, vj - sj), v)
    return False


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


@njit(cache=True, nogil=True)
def _taut_keep(ij: np.ndarray, cost: np.ndarray, value: np.ndarray) -> np.ndarray:
    """The indices of the chain's points :meth:`GradientPlanner._taut` keeps."""
    p = ij.shape[0]
    keep = np.empty(p, dtype=np.int64)
    keep[0] = 0
    n, k = 1, 0
    while k < p - 1:
        far = k + 1
        for m in range(p - 1, k + 1, -1):
            line = _line_cost(cost, ij[k, 0], ij[k, 1], ij[m, 0], ij[m, 1])
            if line <= value[k] - value[m] + 1e-6:
                far = m
                break
        keep[n] = far
        n += 1
        k = far
    return keep[:n]


@njit(cache=True, nogil=True)
def _envelope(f: np.ndarray, out: np.ndarray, v: np.ndarray, z: np.ndarray) -> None:
    """One line of the squared Euclidean distance transform (Felzenszwalb and Huttenlocher,
    2012): ``out[q] = min_p (q - p)^2 + f[p]``, the lower envelope of parabolas rooted at
    the finite ``f[p]``; ``v``, ``z``: scratch of ``f.size`` and ``f.size + 1``."""
    n = f.size
    k = -1
    for q in range(n):
        if f[q] == _INF:
            continue
        while k >= 0:
            p = v[k]
            s = ((f[q] + q * q) - (f[p] + p * p)) / (2.0 * (q - p))
            if s > z[k]:
                break
            k -= 1
        k += 1
        v[k] = q
        z[k] = (
            -_INF
            if k == 0
            else ((f[q] + q * q) - (f[v[k - 1]] + v[k - 1] ** 2)) / (2.0 * (q - v[k - 1]))
        )
        z[k + 1] = _INF
    if k < 0:
        out[:] = _INF
        return
    j = 0
    for q in range(n):
        while z[j + 1] < q:
            j += 1
        out[q] = (q - v[j]) ** 2 + f[v[j]]


@njit(cache=True, nogil=True)
def _intrinsic_cost(
    occupied: np.ndarray,
    lethal: float,
    safe: float,
    weight: float,
    out: np.ndarray,
    box: np.ndarray,
) -> None:
    """The per-cell cost of ``occupied`` (H, W) uint8, in cells, into ``out`` (H, W): inf
    nearer than ``lethal`` to an occupied cell's centre, ``1 + weight (1 - (d - lethal) /
    safe)`` out to ``lethal + safe``, 1 beyond. ``d`` is the exact Euclidean distance
    transform, by columns then rows (:func:`_envelope`), over ``box`` (rows ``box[0]:box[1]``,
    columns ``box[2]:box[3]``: the occupied cells and their reach, which the caller found);
    ``out`` holds 1 outside it. Linear in the box's cells, not the grid's."""
    a0, a1, b0, b1 = box[0], box[1], box[2], box[3]
    if a1 <= a0 or b1 <= b0:
        return
    bh, bw = a1 - a0, b1 - b0
    d2 = np.empty((bh, bw))
    n = max(bh, bw)
    f, line = np.empty(n), np.empty(n)
    v, z = np.empty(n, dtype=np.int64), np.empty(n + 1)
    for j in range(bw):  # each column: squared distance to its nearest occupied cell
        for i in range(bh):
            f[i] = 0.0 if occupied[a0 + i, b0 + j] else _INF
        _envelope(f[:bh], line[:bh], v, z)
        d2[:, j] = line[:bh]
    limit = (lethal + safe) ** 2
    for i in range(bh):  # each row: the columns' distances combined
        f[:bw] = d2[i]
        _envelope(f[:bw], line[:bw], v, z)
        for j in range(bw):
            r2 = line[j]
            if r2 < limit:
                r = math.sqrt(r2)
                out[a0 + i, b0 + j] = (
                    _INF if r < lethal else 1.0 + weight * (1.0 - (r - lethal) / safe)
                )


@njit(cache=True, nogil=True)
def _near_occupied(
    logodds: np.ndarray,
    above: float,
    path: np.ndarray,
    skip: float,
    lethal: float,
    cell: float,
    ox: int,
    oy: int,
) -> bool:
    """Whether a point of the polyline ``path`` (P, 2) frame m, sampled every cell and past
    ``skip`` m from its first point, lies nearer than ``lethal`` cells to a cell whose
    log-odds is over ``above``. ``(ox, oy)``: the frame cell of ``logodds[0, 0]``."""
    h, w = logodds.shape
    r = math.ceil(lethal)
    x0, y0 = path[0, 0], path[0, 1]
    for s in range(path.shape[0] - 1):
        ax, ay, bx, by = path[s, 0], path[s, 1], path[s + 1, 0], path[s + 1, 1]
        n = max(1, math.ceil(math.hypot(bx - ax, by - ay) / cell))
        for k in range(n + 1):
            x, y = ax + (bx - ax) * k / n, ay + (by - ay) * k / n
            if math.hypot(x - x0, y - y0) < skip:
                continue  # where the robot is now: it may be squeezing past
            i, j = math.floor(y / cell) - oy, math.floor(x / cell) - ox
            for di in range(-r, r + 1):
                for dj in range(-r, r + 1):
                    a, b = i + di, j + dj
                    near = di * di + dj * dj < lethal * lethal
                    if near and 0 <= a < h and 0 <= b < w and logodds[a, b] > above:
                        return True
    return False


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
        # the cost kernel is (radius + margin + safe) / cell wide: bounded, so a setting cannot
        # ask for gigabytes
        within("radius", radius, 0.0, 2.0, " m")
        within("margin", margin, 0.0, 2.0, " m")
        within("safe", safe, 0.0, 5.0, " m")
        within("weight", weight, 0.0, 1e3)
        within("lookahead", lookahead, 0.0, 20.0, " m")
        self.radius, self.margin = float(radius), float(margin)
        self.safe, self.weight = float(safe), float(weight)
        self.lookahead = float(lookahead)
        #: the last plan's per-cell cost (``cost``; inf: lethal), and the search's buffers
        self.costs: np.ndarray = np.zeros((0, 0))
        self._box = (0, 0, 0, 0)
        self._value = np.zeros(0)
        self._parent = np.zeros(0, dtype=np.int64)
        self._stamp = np.zeros(0, dtype=np.int64)
        self._gen = 1

    @property
    def lethal(self) -> np.ndarray:
        """(H, W) bool: the cells of the last plan's grid the body cannot be in."""
        return ~np.isfinite(self.costs)

    @property
    def value(self) -> np.ndarray:
        """(H, W): the last plan's navigation function, the cost-to-goal of every cell its
        search settled (inf for the others)."""
        out = np.full(self._stamp.size, math.inf)
        settled = self._stamp == self._gen + 1
        out[settled] = self._value[settled]
        return out.reshape(self.costs.shape)

    def cost(self, occupied: np.ndarray, cell: float) -> np.ndarray:
        """Per-cell cost (H, W): inf within the lethal distance of an occupied cell, else
        ``1 + Q(d)`` (module docstring, step 1). Kept in :attr:`costs` from call to call:
        only the box the occupied cells reach is recomputed, and the previous box reset."""
        lethal = (self.radius + self.margin) / cell
        safe = self.safe / cell
        h, w = occupied.shape
        if self.costs.shape != (h, w):
            self.costs = np.ones((h, w))
        else:
            a0, a1, b0, b1 = self._box
            self.costs[a0:a1, b0:b1] = 1.0
        rows, cols = np.flatnonzero(occupied.any(axis=1)), np.flatnonzero(occupied.any(axis=0))
        reach = math.ceil(lethal + safe)
        if rows.size == 0:
            self._box = (0, 0, 0, 0)
            return self.costs
        self._box = (
            max(0, int(rows[0]) - reach),
            min(h, int(rows[-1]) + reach + 1),
            max(0, int(cols[0]) - reach),
            min(w, int(cols[-1]) + reach + 1),
        )
        occ = np.ascontiguousarray(occupied, dtype=np.uint8)
        box = np.array(self._box, dtype=np.int64)
        _intrinsic_cost(occ, lethal, safe, self.weight, self.costs, box)
        return self.costs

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
        s, g = self._free_cell(grid, start), self._free_cell(grid, goal)
        if self._stamp.size != cost.size:
            self._value = np.empty(cost.size)
            self._parent = np.empty(cost.size, dtype=np.int64)
            self._stamp = np.zeros(cost.size, dtype=np.int64)
        self._gen += 2
        if s is None or g is None:
            return None
        w = cost.shape[1]
        u, end = s[0] * w + s[1], g[0] * w + g[1]
        if not _dijkstra(cost, end, u, self._value, self._parent, self._stamp, self._gen):
            return None
        cells = [u]
        while cells[-1] != end:
            cells.append(int(self._parent[cells[-1]]))
        value = self._value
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

    def blocked(self, grid: OccupancyGrid, path: np.ndarray) -> bool:
        """Whether ``path`` (past the lethal distance from its start, where the robot is) now
        passes within the lethal distance of a cell ``grid`` holds occupied."""
        lethal = self.radius + self.margin
        return bool(
            _near_occupied(
                grid.logodds,
                grid.occupied_above,
                np.ascontiguousarray(path, dtype=np.float64),
                lethal,
                lethal / grid.cell,
                grid.cell,
                grid.origin[0],
                grid.origin[1],
            )
        )

    def in_sight(self, grid: OccupancyGrid, a: tuple[float, float], b: tuple[float, float]) -> bool:
        """Whether the straight line between two frame points crosses no cell the last plan
        found lethal (False when either lies off its grid)."""
        (i0, j0), (i1, j1) = grid.cell_of(*a), grid.cell_of(*b)
        h, w = self.costs.shape
        if self.costs.shape != grid.shape:
            return False
        if not (0 <= i0 < h and 0 <= i1 < h and 0 <= j0 < w and 0 <= j1 < w):
            return False
        return bool(_line_cost(self.costs, float(i0), float(j0), float(i1), float(j1)) < _INF)

    def _free_cell(self, grid: OccupancyGrid, p: tuple[float, float]) -> tuple[int, int] | None:
        """The cell of ``p``, or the nearest one the body can be in within the lethal
        distance and a cell; None if there is none."""
        i, j = grid.cell_of(*p)
        h, w = self.costs.shape
        costs = self.costs
        if 0 <= i < h and 0 <= j < w and costs[i, j] < _INF:
            return i, j
        r = math.ceil((self.radius + self.margin) / grid.cell) + 1
        best: tuple[float, tuple[int, int]] | None = None
        for di in range(-r, r + 1):
            for dj in range(-r, r + 1):
                a, b = i + di, j + dj
                if 0 <= a < h and 0 <= b < w and costs[a, b] < _INF:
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
        return ij[_taut_keep(ij, cost, value)]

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
