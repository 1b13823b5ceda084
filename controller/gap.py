"""Gap seeking: TS's turn toward the open heading nearest the target, not the raw bearing.

TS (:class:`controller.ts.TargetSeeking`) turns toward the target whatever lies between: in
a field of posts or before a row of boxes it turns the robot back into what OA has just turned
it from, and the two trade the heading to and fro along the row (BARN's worlds, docs/RESULTS.md).
:class:`GapSeeking` proposes instead the heading nearest the target's bearing along which the
body's corridor is free for ``lookahead`` metres, or up to the target when that is nearer.
Candidate headings are ``step`` degrees apart over the front half-plane (what a laser or the
front sonars see). The corridor is the body's width plus ``margin`` on each side, and each
reading counts as points spread over its beam's arc (:func:`controller.scanpoints.scan_points`),
so 7 sonars and a 361-beam laser are read the same way. With no heading open that far it takes
the freest one, the nearest the target on a tie. It never learns, and it has no state beyond
its last choice.

Typical use, as TS's stand-in in a controller built on OA::

    gap = GapSeeking()
    p = gap.propose(obs)         # Proposal(dhead, strength), as TargetSeeking.propose
    gap.last_heading             # the chosen open heading (rad, robot frame); None: no target
"""

from __future__ import annotations

import math

import numpy as np

from . import kernels
from .base import DEFAULT_ROBOT_RADIUS, DEFAULT_SPEED, MAX_TURN, Action, Observation, SameAngles
from .proposal import Proposal
from .scanpoints import DENSE_GAP, scan_points

#: How far (m) a heading's corridor must be free to count as open: OA's reach.
DEFAULT_LOOKAHEAD = 1.5
#: The corridor's margin (m) beyond the body on each side: 0, chosen on BARN's train worlds
#: against 0.05 and 0.1 (docs/CONTROLLER.md, "Gap seeking").
DEFAULT_MARGIN = 0.0
#: Candidate headings are this far apart (degrees).
DEFAULT_STEP = 2.0


class GapSeeking:
    """TS toward the open heading nearest the target (module docstring)."""

    name = "gap"

    def __init__(
        self,
        lookahead: float = DEFAULT_LOOKAHEAD,
        margin: float = DEFAULT_MARGIN,
        step: float = DEFAULT_STEP,
        robot_radius: float = DEFAULT_ROBOT_RADIUS,
        speed: float = DEFAULT_SPEED,
    ) -> None:
        if not lookahead > 0.0 or not math.isfinite(lookahead):
            raise ValueError(f"lookahead must be > 0 m, got {lookahead!r}")
        if not margin >= 0.0 or not math.isfinite(margin):
            raise ValueError(f"margin must be >= 0 m, got {margin!r}")
        if not 0.0 < step <= 30.0:
            raise ValueError(f"step must be in (0, 30] degrees, got {step!r}")
        if not robot_radius > 0.0:
            raise ValueError(f"robot_radius must be > 0 m, got {robot_radius!r}")
        self.lookahead = float(lookahead)
        self.margin = float(margin)
        self.step_deg = float(step)
        self.robot_radius = float(robot_radius)
        self.speed = float(speed)
        n = round(90.0 / self.step_deg)
        self._headings = np.radians(np.arange(-n, n + 1) * (90.0 / n))
        self._cos, self._sin = np.cos(self._headings), np.sin(self._headings)
        self._same = SameAngles()
        self._trig: tuple[np.ndarray, np.ndarray] | None = None
        self.reset()

    def reset(self) -> None:
        self.last_dhead = 0.0
        self.last_heading: float | None = None
        #: whether the last chosen heading was open (free for the lookahead or to the target)
        self.last_open = False

    def points(self, obs: Observation) -> np.ndarray:
        """The scan's readings as points (P, 2), robot frame: one per beam for a dense ranger
        (beams at most DENSE_GAP apart, whose arcs are under a point's spacing: what
        :func:`~controller.scanpoints.scan_points` gives, without its per-beam work), else
        spread over each beam's arc."""
        angles = obs.angles
        if not self._same(angles):
            phi = np.asarray(angles, dtype=np.float64)
            dense = phi.size > 1 and float(np.abs(np.diff(np.sort(phi))).max()) <= DENSE_GAP
            self._trig = (np.cos(phi), np.sin(phi)) if dense else None
            self._same.remember(angles)
        if self._trig is None:
            return scan_points(obs.ranges, angles, obs.max_range)
        d = np.asarray(obs.ranges, dtype=np.float64)
        seen = np.isfinite(d) & (d < obs.max_range) & (d > 0.0)
        c, s = self._trig
        return np.stack((d[seen] * c[seen], d[seen] * s[seen]), 1)

    def free_distances(self, obs: Observation) -> np.ndarray:
        """Each candidate heading's free distance (m), at most ``lookahead``: how far the body's
        corridor along it runs before a reading's point enters it
        (:func:`controller.kernels.corridor_free`)."""
        reach = self.lookahead
        w = self.robot_radius + self.margin
        pts = self.points(obs)
        if pts.size:
            pts = pts[np.hypot(pts[:, 0], pts[:, 1]) < reach + w]
        if not pts.size:
            return np.full(self._headings.size, reach)
        px, py = np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1])
        return kernels.corridor_free(px, py, self._cos, self._sin, w, reach)

    def propose(self, obs: Observation) -> Proposal:
        """The turn toward the chosen heading (rad, in +-MAX_TURN); strength 1 iff a target."""
        beta = obs.target_bearing
        if beta is None:
            self.reset()
            return Proposal(0.0, 0.0)
        need = min(self.lookahead, float(obs.target_distance or 0.0))
        free = self.free_distances(obs)
        off = np.abs(np.remainder(self._headings - beta + math.pi, 2.0 * math.pi) - math.pi)
        open_ = free >= need - 1e-9
        self.last_open = bool(open_.any())
        if self.last_open:
            k = int(np.argmin(np.where(open_, off, np.inf)))
        else:  # nothing open that far: the freest heading, the nearest the target on a tie
            k = int(np.lexsort((off, -free))[0])
        heading = float(self._headings[k])
        self.last_heading = heading
        self.last_dhead = min(max(heading, -MAX_TURN), MAX_TURN)
        return Proposal(self.last_dhead, 1.0)

    def step(self, obs: Observation) -> Action:
        p = self.propose(obs)
        return Action(dhead=p.dhead, vel=self.speed, info={"dhead_ts": p.dhead})

    def learn(self, event: str, obs: Observation | None = None) -> None:
        """Innate: gap seeking never learns."""

    def introspect(self) -> dict[str, float]:
        return {"dhead_ts": self.last_dhead}
