"""Baselines in the controller interface: priority arbitration (ARIA's resolver) and VFH.

Both are fixed (they never learn) and drive at the constant speed every controller uses, so the
comparison with the coordination module is about steering only (EXPERIMENTS.md, "Controllers").

- :class:`PriorityArbitration`: OA when an obstacle is within ``threshold``, TS otherwise -- the
  way ARIA's/Saphira's priority resolver lets a higher-priority action with any strength win.
- :class:`VFH`: Borenstein & Koren's vector field histogram (the seed paper's reference [1]):

  1. a polar obstacle density histogram of ``sector`` degree sectors from the range readings,
     each reading adding ``a - b d`` (``a = b * window``, so a reading at the window's edge adds
     0) to every sector its beam covers, widened by the robot's size as in VFH+;
  2. smoothing, ``h'_k = sum_i (l + 1 - |i|) h_{k+i} / (2l + 1)`` over ``|i| <= l``;
  3. sectors with ``h'`` under ``threshold`` are free; runs of free sectors are valleys;
  4. candidate directions: a narrow valley's middle, or ``s_max / 2`` sectors in from each edge
     of a wide one (``s_max`` sectors or more), and the target itself if it lies that deep in a
     wide valley; the original takes the one nearest the target, ``mu`` adds VFH+'s memory of
     the current heading and the previous choice (:meth:`VFH.steer`);
  5. the turn toward that direction is clipped to +-15 deg a step; the speed is constant.

  The original builds its histogram from a certainty grid accumulated over time in world
  coordinates; ours is the current scan's (``Observation.pose``, there since OA's scan memory,
  would allow a grid; none is built). The sectors the ranger cannot see (behind a 180 deg laser)
  read as free: turning at most 15 deg a step, the robot sees them before it drives there.

Typical use::

    act = VFH().step(obs)                 # Action(dhead=..., vel=0.3)
    act = PriorityArbitration().step(obs)
"""

from __future__ import annotations

import math

import numpy as np

from .base import DEFAULT_SPEED, MAX_TURN, Action, Observation, SameAngles
from .oa import ARC_SHORT_DEG, ObstacleAvoidance, innate_oa
from .polar import valleys
from .scanmemory import MEMORY_CYCLES
from .ts import TargetSeeking

#: Priority arbitration's switch distance (m): OA takes over when a reading in front is nearer.
#: Measured in docs/notes/controller-history.md §6.2: 0.75 m collided least at equal captures.
DEFAULT_PRIORITY_THRESHOLD = 0.75

#: Beams with |angle| up to this (rad) are "in front" for the priority switch.
_FRONT = math.pi / 2 + 1e-6

#: VFH defaults (docs/notes/controller-history.md §6.2): 5 deg sectors and l = 5 as in the original;
#: a 2 m window (the original's 33 x 33 cells of 10 cm, radius ~1.7 m); a threshold and s_max
#: chosen by measurement.
VFH_SECTOR_DEG = 5.0
VFH_WINDOW = 1.25
VFH_SMOOTHING = 5
VFH_THRESHOLD = 1.0
VFH_S_MAX = 18
#: Obstacle enlargement (m): the robot's radius and a 10 cm margin (VFH+); 0 is classic VFH.
VFH_ROBOT_RADIUS = 0.35
#: Valley-selection cost weights (target, heading, previous choice), VFH+'s 5 : 2 : 2.
VFH_MU = (5.0, 2.0, 2.0)

#: A beam covers the directions half-way to its neighbours, at most this (rad) on each side: a
#: Pioneer sonar's cone is about 25 deg wide (as ``controller.oa_geometry.MAX_SECTOR_HALF``).
_MAX_BEAM_HALF = math.radians(12.5)


class PriorityArbitration:
    """OA when anything in front is nearer than ``threshold`` (m), else TS: a hard switch."""

    name = "priority"

    def __init__(
        self,
        threshold: float = DEFAULT_PRIORITY_THRESHOLD,
        speed: float = DEFAULT_SPEED,
        oa: ObstacleAvoidance | None = None,
        ts: TargetSeeking | None = None,
        oa_arc_sides: bool = True,
        oa_memory: int = MEMORY_CYCLES,
        oa_arc_short: float = ARC_SHORT_DEG,
        oa_reversal: bool = True,
    ) -> None:
        if threshold <= 0.0:
            raise ValueError(f"threshold must be > 0, got {threshold!r}")
        self.threshold = threshold
        self.speed = speed
        self.oa = (
            oa
            if oa is not None
            else innate_oa(speed, oa_arc_sides, oa_memory, oa_arc_short, reversal=oa_reversal)
        )
        self.ts = ts if ts is not None else TargetSeeking(speed=speed)
        self._last: dict[str, float] = {}
        self.reset()

    def reset(self) -> None:
        self.oa.reset()
        self.ts.reset()
        self._last = {"dhead": 0.0, "oa_active": 0.0, "nearest": math.inf}

    def nearest(self, obs: Observation) -> float:
        """The nearest reading (m) in front (|angle| <= 90 deg); inf when nothing is seen."""
        d = np.asarray(obs.ranges, dtype=np.float64)
        front = np.abs(np.asarray(obs.angles)) <= _FRONT
        seen = front & np.isfinite(d) & (d < obs.max_range)
        return float(d[seen].min()) if seen.any() else math.inf

    def step(self, obs: Observation) -> Action:
        obs = self.oa.perceive(obs)
        p_oa, p_ts = self.oa.propose(obs), self.ts.propose(obs)
        near = self.nearest(obs)
        oa_active = near < self.threshold and p_oa.strength > 0.0
        dhead = p_oa.dhead if oa_active else (p_ts.dhead if p_ts.strength > 0.0 else 0.0)
        dhead = min(max(dhead, -MAX_TURN), MAX_TURN)
        self._last = {"dhead": dhead, "oa_active": float(oa_active), "nearest": near}
        return Action(dhead=dhead, vel=self.speed, info=dict(self._last))

    def learn(self, event: str, obs: Observation | None = None) -> None:
        """Fixed priorities: never learns."""

    def introspect(self) -> dict[str, float]:
        return dict(self._last)


class VFH:
    """Borenstein & Koren's vector field histogram on the current scan (see the module docs)."""

    name = "VFH"

    def __init__(
        self,
        sector_deg: float = VFH_SECTOR_DEG,
        window: float = VFH_WINDOW,
        smoothing: int = VFH_SMOOTHING,
        threshold: float = VFH_THRESHOLD,
        s_max: int = VFH_S_MAX,
        robot_radius: float = VFH_ROBOT_RADIUS,
        mu: tuple[float, float, float] = VFH_MU,
        speed: float = DEFAULT_SPEED,
    ) -> None:
        n = round(360.0 / sector_deg) if sector_deg > 0 else 0
        if not 8 <= n <= 720 or abs(n * sector_deg - 360.0) > 1e-9:
            raise ValueError(f"sector_deg must divide 360 in 8 to 720 sectors, got {sector_deg!r}")
        if window <= 0.0 or smoothing < 0 or threshold <= 0.0 or s_max < 1:
            raise ValueError("need window > 0, smoothing >= 0, threshold > 0 and s_max >= 1")
        self.sector_deg = sector_deg
        self.window = window
        self.smoothing = smoothing
        self.threshold = threshold
        self.s_max = s_max
        self.speed = speed
        self.n_sectors = n
        self._alpha = math.radians(sector_deg)
        w = np.array([smoothing + 1 - abs(i) for i in range(-smoothing, smoothing + 1)], float)
        self._smooth = w / (2 * smoothing + 1)
        self.robot_radius = robot_radius
        self.mu = (float(mu[0]), float(mu[1]), float(mu[2]))
        self._centres = (np.arange(n) + 0.5) * self._alpha  # sector k: [k, k+1) alpha, CCW
        self._spans: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._same_angles = SameAngles()
        self.reset()

    def reset(self) -> None:
        self.histogram = np.zeros(self.n_sectors)
        self._previous: float | None = None
        self._last = {"dhead": 0.0, "target_free": 0.0, "valleys": 0.0}

    # -- 1.-2. the histogram

    def _beam_spans(self, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each beam's angle and its half-extents below/above (rad), all (N,); cached."""
        if self._spans is not None and self._same_angles(angles):
            return self._spans
        phi = np.asarray(angles, dtype=np.float64)
        order = np.argsort(phi)
        if phi.size > 1:
            half = np.minimum(np.diff(phi[order]) / 2.0, _MAX_BEAM_HALF)
            b_sorted = np.concatenate(([half[0]], half))
            a_sorted = np.concatenate((half, [half[-1]]))
        else:
            b_sorted = a_sorted = np.full(1, _MAX_BEAM_HALF)
        below, above = np.empty_like(phi), np.empty_like(phi)
        below[order], above[order] = b_sorted, a_sorted
        self._spans = (phi, below, above)
        self._same_angles.remember(angles)
        return self._spans

    def polar_histogram(self, obs: Observation) -> np.ndarray:
        """Smoothed obstacle density per sector, shape (n_sectors,); sector 0 is straight ahead.

        A reading at ``d`` inside the window has density ``window - d`` and covers its beam's
        extent widened by ``asin((robot_radius) / d)`` on each side (VFH+'s enlargement, so a
        thin post is as wide as the robot needs); a sector's density is its nearest reading's
        (the maximum rather than the original's sum keeps the threshold the same for 7 sonars
        and 361 laser beams). Readings beyond the target (plus the robot's radius) are left
        out: the robot captures the target before it gets there, and a wall behind a target
        must not close the valley that leads to it.
        """
        phi, below, above = self._beam_spans(np.asarray(obs.angles))
        d = np.asarray(obs.ranges, dtype=np.float64)
        reach = self.window
        if obs.target_distance is not None:
            # what lies beyond the target does not block the way to it
            reach = min(reach, obs.target_distance + self.robot_radius)
        seen = np.isfinite(d) & (d < obs.max_range) & (d < reach)
        h = np.zeros(self.n_sectors)
        if seen.any():
            ds, ph, lo_half, hi_half = d[seen], phi[seen], below[seen], above[seen]
            dd = np.maximum(ds, 1e-6)
            enl = np.arcsin(np.minimum(1.0, self.robot_radius / dd)) if self.robot_radius else 0.0
            lo = ph - lo_half - enl
            span = lo_half + hi_half + 2.0 * enl
            rel = np.mod(self._centres[None, :] - lo[:, None], 2.0 * math.pi)
            cover = rel <= span[:, None]
            own = (np.mod(ph, 2.0 * math.pi) // self._alpha).astype(np.int64) % self.n_sectors
            cover[np.arange(ph.size), own] = True
            m = self.window - ds
            h = np.where(cover, m[:, None], 0.0).max(axis=0)
        s = self.smoothing
        if s:
            padded = np.concatenate((h[-s:], h, h[:s]))
            h = np.convolve(padded, self._smooth, mode="valid")
        self.histogram = h
        return h

    # -- 3.-4. valleys and steering

    def _sector_of(self, angle: float) -> int:
        return int(np.mod(angle, 2.0 * math.pi) // self._alpha) % self.n_sectors

    def _angle_of(self, k: float) -> float:
        a = (k + 0.5) * self._alpha
        return math.remainder(a, 2.0 * math.pi)

    def _valleys(self, free: np.ndarray) -> list[tuple[int, int]]:
        """Runs of free sectors around the circle, (first, width); at least one occupied."""
        return valleys(~free)

    def candidates(self, free: np.ndarray, target: float) -> list[float]:
        """Candidate directions (rad): per valley its middle (narrow) or the two directions
        ``s_max / 2`` sectors in from its edges (wide), plus the target if it lies that deep
        inside a wide valley."""
        n = self.n_sectors
        kt = self._sector_of(target)
        half = self.s_max // 2
        out: list[float] = []
        for first, wd in self._valleys(free):
            if wd > self.s_max:
                out.append(self._angle_of((first + half) % n))
                out.append(self._angle_of((first + wd - 1 - half) % n))
                pos = (kt - first) % n
                if half <= pos <= wd - 1 - half:
                    out.append(target)
            else:
                out.append(self._angle_of((first + (wd - 1) / 2.0) % n))
        return out

    def steer(self, h: np.ndarray, target: float) -> tuple[float, int, bool]:
        """The VFH direction (rad, robot frame), the number of valleys, and if the target is free.

        Among :meth:`candidates`, the one with the least cost ``mu1 |c - target| + mu2 |c| +
        mu3 |c - previous|`` (angles around the circle): ``mu = (1, 0, 0)`` is the original's
        "valley nearest the target"; the default adds VFH+'s (Ulrich & Borenstein 1998) terms
        for the current heading and the previous choice, which stop the choice flipping between
        two valleys every cycle in front of a wide obstacle.
        """
        free = h < self.threshold
        target_free = bool(free[self._sector_of(target)])
        if free.all():
            return target, 1, True
        if not free.any():
            return target, 0, False  # boxed in: nothing better than the target side
        cands = self.candidates(free, target)
        mu1, mu2, mu3 = self.mu
        prev = self._previous

        def gap(x: float, y: float) -> float:
            return abs(math.remainder(x - y, 2.0 * math.pi))

        def cost(c: float) -> float:
            g = mu1 * gap(c, target) + mu2 * abs(c)
            return g + (mu3 * gap(c, prev) if prev is not None else 0.0)

        best = min(cands, key=cost)
        return best, len(self._valleys(free)), target_free

    def step(self, obs: Observation) -> Action:
        h = self.polar_histogram(obs)
        target = obs.target_bearing if obs.target_bearing is not None else 0.0
        theta, valleys, target_free = self.steer(h, target)
        dhead = min(max(theta, -MAX_TURN), MAX_TURN)
        self._previous = math.remainder(theta - dhead, 2.0 * math.pi)  # after this turn
        self._last = {
            "dhead": dhead,
            "target_free": float(target_free),
            "valleys": float(valleys),
            "steer": theta,
        }
        return Action(dhead=dhead, vel=self.speed, info=dict(self._last))

    def learn(self, event: str, obs: Observation | None = None) -> None:
        """VFH is fixed: never learns."""

    def introspect(self) -> dict[str, float]:
        return dict(self._last)
