"""OA's scan memory: what a sparse ranger saw in the robot's path lately, folded into the scan.

A sparse ranger's thin rays can miss a post one cycle and see it the next; :class:`ScanMemory`
keeps what blocked or nearly blocked the path for a few cycles, in the odometry frame, and
shortens the reading of the beam whose sector holds it (``ObstacleAvoidance.perceive``).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import replace

import numpy as np

from .base import Observation, within
from .oa_geometry import BeamGeometry

#: The scan memory (``memory_cycles``, on by default; docs/notes/controller-history.md §6.15): a
#: sparse
#: ranger's thin rays can miss a post or a bar one cycle and see it the next, as the robot's
#: turn swings them across it. What blocked or nearly blocked the path (within OA's corridor
#: and push band, up to MEMORY_AHEAD ahead) is remembered for MEMORY_CYCLES cycles, in the
#: odometry frame of the SIP's pose, and folded back into the beam whose sector then holds it,
#: unless a beam looking at it (within MEMORY_SEEN) reads more than MEMORY_MARGIN beyond it.
#: Only for beams more than MEMORY_GAP apart: the laser sees what is there every cycle.
MEMORY_CYCLES = 5
MEMORY_AHEAD = 2.0
MEMORY_SEEN = math.radians(3.0)
MEMORY_MARGIN = 0.1
MEMORY_GAP = math.radians(5.0)
#: A pose that moves more than this from one cycle to the next (m, rad) is a new odometry frame
#: (a SETO, a reconnected robot), not motion: the memory starts again.
MEMORY_JUMP = (0.5, math.radians(45.0))


class ScanMemory:
    """What a sparse ranger saw in the robot's path over the last cycles, folded into the scan.

    Each cycle the readings ahead inside the band ``|lateral| < half_width`` and ``0 < forward
    < MEMORY_AHEAD`` are remembered as points in the odometry frame of the SIP's pose. Then the
    points of the last ``cycles`` cycles, seen from the pose now, shorten the reading of the
    beam whose sector holds them (to their distance), unless a beam looking at a point (within
    MEMORY_SEEN of it) reads more than MEMORY_MARGIN beyond it: the point is not there. Only
    this cycle's own readings are remembered, never the folded ones, so a point is forgotten
    ``cycles`` cycles after it was last seen, and all are when the pose jumps (MEMORY_JUMP: a
    new odometry frame). A scan with no pose, or with beams no more than MEMORY_GAP apart (the
    laser), is returned as it is.
    """

    def __init__(self, cycles: int, half_width: float) -> None:
        within("memory_cycles", cycles, 0, 1000)
        self.cycles = int(cycles)
        self.half_width = float(half_width)
        self._points: deque[np.ndarray] = deque(maxlen=max(self.cycles, 1))
        self._pose: tuple[float, float, float] | None = None  # the last cycle's
        self.folded = 0  # cycles in which a remembered point shortened a reading

    def reset(self) -> None:
        self._points.clear()
        self._pose = None
        self.folded = 0

    def __call__(self, obs: Observation, g: BeamGeometry) -> Observation:
        """``obs``, or a copy whose front readings hold the remembered points too."""
        if not self.cycles or obs.pose is None or g.widest_gap <= MEMORY_GAP:
            return obs
        x0, y0, th = obs.pose
        last, self._pose = self._pose, (x0, y0, th)
        if last is not None and (
            math.hypot(x0 - last[0], y0 - last[1]) > MEMORY_JUMP[0]
            or abs(math.remainder(th - last[2], 2.0 * math.pi)) > MEMORY_JUMP[1]
        ):
            self._points.clear()
        c, s = math.cos(th), math.sin(th)
        ranges = np.asarray(obs.ranges)
        d = g.readings(obs)
        old = [p for p in self._points if p.shape[1]]
        # this cycle's readings in the band, remembered in the odometry frame
        lx, ly = d * g.cos, d * g.sin
        band = (np.abs(ly) < self.half_width) & (lx > 0.0) & (lx < MEMORY_AHEAD)
        lx, ly = lx[band], ly[band]
        self._points.append(np.stack((x0 + c * lx - s * ly, y0 + s * lx + c * ly)))
        if not old:
            return obs
        pts = np.concatenate(old, axis=1)
        dx, dy = pts[0] - x0, pts[1] - y0
        px, py = c * dx + s * dy, s * -dx + c * dy
        dist, bearing = np.hypot(px, py), np.arctan2(py, px)
        looked_at = np.abs(bearing[:, None] - g.phi) < MEMORY_SEEN
        seen_through = (looked_at & (d > dist[:, None] + MEMORY_MARGIN)).any(axis=1)
        holds = (bearing[:, None] >= g.lo) & (bearing[:, None] <= g.hi)
        holds &= ~seen_through[:, None]
        if not holds.any():
            return obs
        folded = np.minimum(d, np.where(holds, dist[:, None], np.inf).min(axis=0))
        shorter = folded < d
        if not shorter.any():
            return obs
        self.folded += 1
        out = ranges.copy()
        out[g.front[shorter]] = folded[shorter]
        return replace(obs, ranges=out)
