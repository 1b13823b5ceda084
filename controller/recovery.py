"""Recovery for the planning layer: when progress stalls, back up, turn, clear, replan.

Nav2's recovery behaviours (back up, spin, clear the costmap), as the planning layer
(``controller.planned``) uses them. A reactive controller can sit still in a dead end: the
cm in a corridor facing its end wall, its target behind it, stops in front of the wall and
stays there (measured: 0 of 4 runs get out in 600 cycles; DWA, which turns in place, gets out
in all). :class:`Recovery` watches the robot's progress and, when it has moved less than
``progress`` m over the last ``window`` cycles, takes over:

1. **back up** ``backup`` m at ``backup_speed``, a cycle at a time, while the grid shows the
   robot's disc free where the next cycle puts it, or, where it already touches something
   as the phase starts, no nearer to it than then (the rangers look forward: the map is
   what the robot knows of what is behind it);
2. **turn** in place at ``turn_rate`` toward the plan's waypoint (or the target), until facing
   it within ``facing`` or after a whole turn: the scans of the turn fill the map around it;
3. **clear** the cells under the robot's disc (the robot is there, so nothing else is: a
   spurious reading there walls the robot in) and **replan** (the planning layer does both
   when :attr:`Recovery.replan_now` says so);
4. **drive** ``drive`` m along the new plan at ``drive_speed`` (Nav2's drive-on-heading),
   steering for its waypoint, while the grid shows the way free one cycle ahead: a reactive
   controller that would turn on the spot where walls are near both sides (the cm in a
   corridor a little wider than the robot) is taken to where there is room.

Then the controller it serves has the robot again, and the progress window starts over.
Typical use (``Planned`` does this)::

    recovery = Recovery()
    act = recovery.step(pose, toward, grid, radius)   # an Action while recovering, else None
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from .base import MAX_TURN, Action
from .occupancy import OccupancyGrid

#: Stalled: moved less than this (m) over the last ``WINDOW`` cycles (5 s).
PROGRESS = 0.2
WINDOW = 50
#: Back up this far (m) at this speed (m/s).
BACKUP = 0.15
BACKUP_SPEED = 0.1
#: Turn at this rate (rad/s) until facing the way on within this (rad).
TURN_RATE = 0.8
FACING = math.radians(15.0)
#: Then drive this far (m) along the plan at this speed (m/s).
DRIVE = 0.5
DRIVE_SPEED = 0.15
#: One decision cycle (s).
CYCLE = 0.1


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class Recovery:
    """Watches progress; when it stalls, backs up, turns toward the way on, then asks for
    the cells under the robot cleared and a replan (module docstring)."""

    def __init__(
        self,
        progress: float = PROGRESS,
        window: int = WINDOW,
        backup: float = BACKUP,
        backup_speed: float = BACKUP_SPEED,
        turn_rate: float = TURN_RATE,
        facing: float = FACING,
        drive: float = DRIVE,
        drive_speed: float = DRIVE_SPEED,
    ) -> None:
        if not (progress > 0.0 and window >= 2 and backup >= 0.0 and backup_speed > 0.0):
            raise ValueError("need progress > 0, window >= 2, backup >= 0, backup_speed > 0")
        if not (turn_rate > 0.0 and 0.0 < facing < math.pi):
            raise ValueError("need turn_rate > 0 and 0 < facing < pi")
        if not (drive >= 0.0 and drive_speed > 0.0):
            raise ValueError("need drive >= 0 and drive_speed > 0")
        self.progress, self.window = float(progress), int(window)
        self.backup, self.backup_speed = float(backup), float(backup_speed)
        self.turn_rate, self.facing = float(turn_rate), float(facing)
        self.drive, self.drive_speed = float(drive), float(drive_speed)
        #: recoveries started since construction (``reset`` keeps the count)
        self.count = 0
        self.reset()

    def reset(self) -> None:
        """Forget the run: the progress window, and any recovery under way."""
        self._trail: deque[tuple[float, float]] = deque(maxlen=self.window)
        self.phase = ""  # "", "backup", "turn", "drive"
        self._left = 0.0
        self._turned = 0.0
        self._last_th: float | None = None
        self._cycles = 0
        self._least = 0.0
        #: True for the one call of :meth:`step` that asks for the clear and the replan
        self.replan_now = False

    @property
    def active(self) -> bool:
        return bool(self.phase)

    def step(
        self,
        pose: tuple[float, float, float],
        toward: tuple[float, float],
        grid: OccupancyGrid,
        radius: float,
    ) -> Action | None:
        """The action of a recovery under way (or just started), else None. ``toward`` is the
        frame point the robot should face and then drive for (the plan's waypoint, or the
        target); ``radius`` the body's. :attr:`replan_now` is True for the one call at which
        the turn is over: the caller clears the cells under the robot and replans."""
        x, y, th = pose
        self.replan_now = False
        if not self.phase:
            self._trail.append((x, y))
            if len(self._trail) < self.window or self._moved() >= self.progress:
                return None
            self.count += 1
            self.phase, self._left = "backup", self.backup
            self._least = _floor(grid, (x, y), radius)
        off = _wrap(math.atan2(toward[1] - y, toward[0] - x) - th)
        if self.phase == "backup":
            behind = _ahead(pose, -self.backup_speed)
            if self._left > 1e-9 and _clearance(grid, behind, radius) >= self._least:
                self._left -= self.backup_speed * CYCLE
                return Action(dhead=0.0, vel=-self.backup_speed, info={"recovering": 1.0})
            self.phase, self._turned, self._last_th, self._cycles = "turn", 0.0, th, 0
        if self.phase == "turn":
            assert self._last_th is not None
            self._turned += abs(_wrap(th - self._last_th))
            self._last_th = th
            self._cycles += 1
            # a whole turn at most, and no longer than one takes (wheels that do not turn)
            most = math.ceil(2.0 * math.pi / (self.turn_rate * CYCLE))
            if abs(off) > self.facing and self._turned < 2.0 * math.pi and self._cycles <= most:
                return self._turn(off, 2.0)
            self.phase, self._left, self.replan_now = "drive", self.drive, True
            self._cycles, self._least = 0, _floor(grid, (x, y), radius)
            return Action(dhead=0.0, vel=0.0, info={"recovering": 3.0})
        self._cycles += 1
        # twice the cycles the distance takes at most: turns toward the waypoint on the way
        most = 2 * math.ceil(self.drive / (self.drive_speed * CYCLE))
        if self._left > 1e-9 and self._cycles <= most:
            if abs(off) > self.facing:
                return self._turn(off, 3.0)
            if _clearance(grid, _ahead(pose, self.drive_speed), radius) >= self._least:
                self._left -= self.drive_speed * CYCLE
                turn = max(-MAX_TURN, min(MAX_TURN, off))
                return Action(dhead=turn, vel=self.drive_speed, info={"recovering": 3.0})
        self.phase = ""
        self._trail.clear()
        return None

    def _turn(self, off: float, phase: float) -> Action:
        rate = math.copysign(self.turn_rate, off)
        return Action(dhead=rate * CYCLE, vel=0.0, rvel=rate, info={"recovering": phase})

    def _moved(self) -> float:
        """The farthest the robot has been over the window from where it is now."""
        pts = np.asarray(self._trail)
        return float(np.hypot(*(pts - pts[-1]).T).max())


def _ahead(pose: tuple[float, float, float], speed: float) -> tuple[float, float]:
    """Where one cycle at ``speed`` (m/s, negative: backward) takes the robot."""
    x, y, th = pose
    return x + speed * CYCLE * math.cos(th), y + speed * CYCLE * math.sin(th)


def _clearance(grid: OccupancyGrid, p: tuple[float, float], reach: float) -> float:
    """The distance (m) from ``p`` to the nearest cell centre the grid holds occupied, up to
    ``reach`` (``reach`` when there is none nearer)."""
    if grid.logodds.size == 0:
        return reach
    c = grid.cell
    r = math.ceil(reach / c)
    i, j = grid.cell_of(*p)
    h, w = grid.shape
    i0, i1, j0, j1 = max(0, i - r), min(h, i + r + 1), max(0, j - r), min(w, j + r + 1)
    if i0 >= i1 or j0 >= j1:
        return reach
    occ = grid.logodds[i0:i1, j0:j1] > grid.occupied_above
    if not occ.any():
        return reach
    ii, jj = np.nonzero(occ)
    cx, cy = grid.centre(0, 0)
    d = np.hypot(cx + (jj + j0) * c - p[0], cy + (ii + i0) * c - p[1]).min()
    return float(min(d, reach))


def _floor(grid: OccupancyGrid, here: tuple[float, float], radius: float) -> float:
    """The least clearance a move of the phase starting at ``here`` may leave: the body's
    radius, or, where the robot already touches something, what it has now (less a tenth of a
    cell: moving along a wall changes the distance to the nearest cell centre a little)."""
    return min(radius, _clearance(grid, here, radius)) - 0.1 * grid.cell
