"""An occupancy grid the robot builds from its own scans: log-odds per cell, growing as it goes.

The map of the planning layer (issue 29; Konolige's gradient planner, ``controller.gradient``,
plans over it). Each cell holds the log-odds ``l = log(p / (1 - p))`` that an obstacle is
there, 0 (p = 0.5, unknown) at first. A scan updates it beam by beam from the robot's pose
estimate (odometry; the frame the client's poses are in):

- every cell a beam crosses before its reading, out to ``clear_range``, gains ``l_free``
  (negative) once per scan;
- the cell a beam ends in, when the reading is nearer than the ranger's maximum and than
  ``mark_range``, gains ``l_occ`` once per scan;
- ``l`` stays within ``[l_min, l_max]``, so that a cell seen free a hundred times can still
  fill when something moves into it.

A cell is *occupied* when ``l > occupied_above``; unknown space counts as free (the planner
plans through what the robot has not seen, and the map corrects it when it does). The grid
starts ``size`` m square around the first pose and grows by whole blocks of ``grow`` m on the
side a scan's reach would leave it, so its memory follows the explored area, not a fixed box.
With the realistic model the odometry drifts and the map is drawn in the drifting frame: an
obstacle seen again after a long loop lands a few cells away from where it was first drawn.

Typical use::

    grid = OccupancyGrid()
    grid.update(obs.pose, obs.ranges, obs.angles, obs.max_range)
    occ = grid.occupied()                # (H, W) bool; cell [i, j] is row i (y), column j (x)
    x, y = grid.centre(i, j)             # the frame point at a cell's centre
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Cell size (m): 5 cm, a fifth of a Pioneer's radius (the issue's default).
CELL = 0.05
#: The grid's first extent (m a side) and the block it grows by (m).
SIZE = 8.0
GROW = 4.0
#: Log-odds increments: a hit (p = 0.7 from unknown) and a pass (p = 0.4), and the bounds.
L_OCC = 0.85
L_FREE = -0.4
L_MIN = -2.0
L_MAX = 3.5
#: A cell is occupied above this log-odds: one hit on an unknown cell is enough.
OCCUPIED_ABOVE = 0.5
#: Readings mark cells out to this range (m); beams clear out to ``clear_range`` (ROS's
#: costmap_2d: obstacle_range 2.5, raytrace_range 3.0; a laser sees farther, so more).
MARK_RANGE = 4.0
CLEAR_RANGE = 4.5


@njit(cache=True, nogil=True)
def _scan_update(
    grid: np.ndarray,
    x0: float,
    y0: float,
    phi: np.ndarray,
    clear: np.ndarray,
    hit: np.ndarray,
    reading: np.ndarray,
    cell: float,
    ox: int,
    oy: int,
    l_free: float,
    l_occ: float,
    l_min: float,
    l_max: float,
) -> None:
    """One scan into the log-odds ``grid`` (H, W) float32, in place: every cell a beam from
    ``(x0, y0)`` along ``phi[r]`` crosses before ``clear[r]`` (sampled every half cell) gains
    ``l_free`` once; then every cell a ``hit[r]`` beam's ``reading[r]`` ends in gains ``l_occ``
    once (and not ``l_free``). ``(ox, oy)``: the frame cell of ``grid[0, 0]``."""
    h, w = grid.shape
    seen = np.zeros((h, w), dtype=np.uint8)
    for r in range(phi.size):  # the ends first: a hit cell is not also cleared
        if not hit[r]:
            continue
        j = math.floor((x0 + math.cos(phi[r]) * reading[r]) / cell) - ox
        i = math.floor((y0 + math.sin(phi[r]) * reading[r]) / cell) - oy
        if 0 <= i < h and 0 <= j < w:
            seen[i, j] = 2
    step = 0.5 * cell
    for r in range(phi.size):
        cs, sn = math.cos(phi[r]), math.sin(phi[r])
        n = int(clear[r] / step)
        for k in range(n):
            t = k * step
            j = math.floor((x0 + cs * t) / cell) - ox
            i = math.floor((y0 + sn * t) / cell) - oy
            if i < 0 or i >= h or j < 0 or j >= w or seen[i, j]:
                continue
            seen[i, j] = 1
            grid[i, j] = max(grid[i, j] + l_free, l_min)
    for r in range(phi.size):  # each hit cell once
        if not hit[r]:
            continue
        j = math.floor((x0 + math.cos(phi[r]) * reading[r]) / cell) - ox
        i = math.floor((y0 + math.sin(phi[r]) * reading[r]) / cell) - oy
        if 0 <= i < h and 0 <= j < w and seen[i, j] == 2:
            seen[i, j] = 3
            grid[i, j] = min(grid[i, j] + l_occ, l_max)


class OccupancyGrid:
    """A log-odds occupancy grid in the odometry frame that grows as the robot explores."""

    def __init__(
        self,
        cell: float = CELL,
        size: float = SIZE,
        grow: float = GROW,
        l_occ: float = L_OCC,
        l_free: float = L_FREE,
        l_min: float = L_MIN,
        l_max: float = L_MAX,
        occupied_above: float = OCCUPIED_ABOVE,
        mark_range: float = MARK_RANGE,
        clear_range: float = CLEAR_RANGE,
    ) -> None:
        if not cell > 0.0 or not size >= 2 * cell or not grow >= cell:
            raise ValueError(
                f"need cell > 0, size >= 2 cells, grow >= 1 cell; got {cell}, {size}, {grow}"
            )
        if not (l_occ > 0.0 > l_free and l_min < 0.0 < l_max):
            raise ValueError("need l_occ > 0 > l_free and l_min < 0 < l_max")
        if not 0.0 < mark_range <= clear_range:
            raise ValueError(f"need 0 < mark_range <= clear_range, got {mark_range}, {clear_range}")
        self.cell, self.size, self.grow = float(cell), float(size), float(grow)
        self.l_occ, self.l_free = float(l_occ), float(l_free)
        self.l_min, self.l_max = float(l_min), float(l_max)
        self.occupied_above = float(occupied_above)
        self.mark_range, self.clear_range = float(mark_range), float(clear_range)
        self.reset()

    def reset(self) -> None:
        """Forget the map."""
        self.logodds = np.zeros((0, 0), dtype=np.float32)
        #: the frame cell ``(ix, iy)`` of ``logodds[0, 0]``
        self.origin = (0, 0)
        self.scans = 0

    @property
    def shape(self) -> tuple[int, int]:
        return self.logodds.shape

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """The grid index ``(i, j)`` of a frame point (may lie outside the grid)."""
        return math.floor(y / self.cell) - self.origin[1], math.floor(x / self.cell) - self.origin[
            0
        ]

    def centre(self, i: int, j: int) -> tuple[float, float]:
        """The frame point at the centre of cell ``(i, j)``."""
        return (j + self.origin[0] + 0.5) * self.cell, (i + self.origin[1] + 0.5) * self.cell

    def occupied(self) -> np.ndarray:
        """(H, W) bool: the cells more likely occupied than ``occupied_above`` says."""
        return self.logodds > self.occupied_above

    def probability(self) -> np.ndarray:
        """(H, W) float32: each cell's probability of an obstacle (0.5 unknown)."""
        return (1.0 / (1.0 + np.exp(-self.logodds))).astype(np.float32)

    def seed(self, segments: np.ndarray, logodds: float | None = None) -> None:
        """Draw a known map in: every cell the segments ``(M, 4)`` (x0, y0, x1, y1, frame m)
        pass through gets at least ``logodds`` (default ``l_max``: as sure as the scans can
        make it); the scans still update those cells as they see them."""
        seg = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
        if seg.size == 0:
            return
        if not np.isfinite(seg).all():
            raise ValueError("map segments must be finite")
        self.cover(
            float(seg[:, [0, 2]].min()),
            float(seg[:, [1, 3]].min()),
            float(seg[:, [0, 2]].max()),
            float(seg[:, [1, 3]].max()),
        )
        level = np.float32(self.l_max if logodds is None else logodds)
        c = self.cell
        for x0, y0, x1, y1 in seg:
            n = max(1, math.ceil(math.hypot(x1 - x0, y1 - y0) / (0.5 * c)))
            t = np.linspace(0.0, 1.0, n + 1)
            jj = np.floor((x0 + (x1 - x0) * t) / c).astype(np.int64) - self.origin[0]
            ii = np.floor((y0 + (y1 - y0) * t) / c).astype(np.int64) - self.origin[1]
            self.logodds[ii, jj] = np.maximum(self.logodds[ii, jj], level)

    def clear(self, x: float, y: float, radius: float) -> None:
        """Forget what the grid holds within ``radius`` of the frame point ``(x, y)`` (back to
        unknown): where the robot's body is, nothing else can be."""
        if self.logodds.size == 0:
            return
        r = math.ceil(radius / self.cell)
        i, j = self.cell_of(x, y)
        h, w = self.logodds.shape
        i0, i1, j0, j1 = max(0, i - r), min(h, i + r + 1), max(0, j - r), min(w, j + r + 1)
        if i0 >= i1 or j0 >= j1:
            return
        di, dj = np.mgrid[i0 - i : i1 - i, j0 - j : j1 - j]
        block = self.logodds[i0:i1, j0:j1]
        block[np.hypot(di, dj) * self.cell < radius] = 0.0

    def cover(self, x0: float, y0: float, x1: float, y1: float) -> None:
        """Grow the grid, by whole ``grow`` blocks, until it holds the frame box
        ``[x0, x1] x [y0, y1]``; a first call makes it ``size`` m around the box's centre."""
        c = self.cell
        if self.logodds.size == 0:
            half = max(self.size / 2, (x1 - x0) / 2, (y1 - y0) / 2)
            cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
            ox, oy = math.floor((cx - half) / c), math.floor((cy - half) / c)
            n = math.ceil(2 * half / c) + 1
            self.logodds = np.zeros((n, n), dtype=np.float32)
            self.origin = (ox, oy)
            return
        h, w = self.logodds.shape
        ox, oy = self.origin
        block = max(1, round(self.grow / c))

        def need(lo: float, hi: float, o: int, n: int) -> tuple[int, int]:
            below = max(0, o - math.floor(lo / c))
            above = max(0, math.floor(hi / c) + 1 - (o + n))
            return -(-below // block) * block, -(-above // block) * block

        left, right = need(x0, x1, ox, w)
        down, up = need(y0, y1, oy, h)
        if left or right or down or up:
            grown = np.zeros((h + down + up, w + left + right), dtype=np.float32)
            grown[down : down + h, left : left + w] = self.logodds
            self.logodds = grown
            self.origin = (ox - left, oy - down)

    def update(
        self,
        pose: tuple[float, float, float],
        ranges: np.ndarray,
        angles: np.ndarray,
        max_range: float,
    ) -> None:
        """One scan from ``pose`` (x, y, theta; frame) into the map (module docstring)."""
        x, y, th = (float(v) for v in pose)
        d = np.asarray(ranges, dtype=np.float64)
        phi = th + np.asarray(angles, dtype=np.float64)
        finite = np.isfinite(d)
        hit = finite & (d < max_range) & (d < self.mark_range) & (d > 0.0)
        # +inf: nothing seen, clear to clear_range; NaN: no reading, touch nothing
        clear = np.where(finite, np.minimum(d, self.clear_range), self.clear_range)
        clear = np.where(np.isnan(d), 0.0, clear)
        clear = np.where(hit, d, clear)  # a hit beam clears up to its reading
        r = self.clear_range + self.cell
        self.cover(x - r, y - r, x + r, y + r)
        reading = np.where(hit, d, 0.0)
        _scan_update(
            self.logodds,
            x,
            y,
            phi,
            clear,
            hit,
            reading,
            self.cell,
            self.origin[0],
            self.origin[1],
            self.l_free,
            self.l_occ,
            self.l_min,
            self.l_max,
        )
        self.scans += 1
