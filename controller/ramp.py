"""``ramp``: today's innate parts combined by a fixed rule, with no learning at all.

The honest baseline for learning (issue 27): the same innate parts the ``cm`` uses, with their
current defaults (:class:`~controller.oa.ObstacleAvoidance` with its arc test, reversal
test, scan memory and contact turn; the seeking behaviour, by default
:class:`~controller.gap.GapSeeking`; the speed limiter), and instead of the coordination
module one fixed switch. Each decision:

1. OA and the seeking behaviour propose (``oa.perceive`` first, as every controller built on
   OA does); ``seek`` is ``"gap"`` (the open heading nearest the target) or ``"target"``
   (:class:`~controller.ts.TargetSeeking`, the target's bearing);
2. the *path distance* ``f`` (m, from the robot's centre; 0 in contact, the SIP's stall), by
   ``path``:

   - ``"front"``: the nearest reading ahead, ``|angle| <= 90 deg`` (what OA reads, with its
     scan memory): going forward, turning at most 15 deg a cycle, the robot can only run into
     what is in front of its axle, and a wall beside it is in the path of the next turn;
   - ``"corridor"``: OA's free distance (``ObstacleAvoidance.last_free``), the nearest forward
     distance of a reading ahead inside the body's corridor, half-width ``robot_radius +
     BODY_MARGIN`` (0.30 m); beyond OA's reach (1.5 m) when nothing in the corridor is within
     it;
3. ``f < switch_distance`` (and OA has an opinion): OA alone steers, ``dhead = dhead_OA``;
4. otherwise the output neuron with constant weights ``w_OA = 1 - seek_weight``, ``w_TS =
   seek_weight``: ``dhead = (w_OA s_OA dhead_OA + w_TS s_TS dhead_TS) / (w_OA s_OA + w_TS
   s_TS)`` (:func:`~controller.proposal.resolve`, ``s`` the proposals' strengths); at the
   default seek weight of 1 the seeking behaviour alone;
5. ``limiter``: the speed capped by OA's free distance (:class:`~controller.limiter.SpeedLimiter`).

Defaults chosen on the train worlds only: the "front" path and a seek weight of 1 on the paper
worlds' tuning seeds (docs/notes/controller-history.md §11); gap seeking, the limiter and
0.45 m on 40 BARN train worlds and the paper worlds' seeds 0-2 (0.7 m with TS on the target's
bearing until state format 12). A ``cm`` untrained and frozen decides as ``ramp`` does except
for the parts only the ``cm`` has (OA's hold, TS's yield, the turn guard). Typical use::

    act = Ramp().step(obs)               # Action(dhead=..., vel=...)
    act.info["oa_active"]                # 1.0 where OA alone steered
"""

from __future__ import annotations

import math

import numpy as np

from .base import DEFAULT_SPEED, MAX_TURN, Action, Observation
from .gap import GapSeeking
from .limiter import SpeedLimiter
from .oa import ARC_SHORT_DEG, ObstacleAvoidance, innate_oa
from .oa_geometry import FRONT_LIMIT
from .proposal import resolve
from .scanmemory import MEMORY_CYCLES
from .ts import TargetSeeking

#: OA alone steers when the path ahead closes nearer than this (m): chosen with gap seeking on
#: 40 BARN train worlds against 0.35 m and 0.7 m (0.7 m before, with TS on the bearing).
DEFAULT_SWITCH_DISTANCE = 0.45

#: How the path distance is read (module docstring, step 2).
PATHS = ("front", "corridor")
#: The default: measured against "corridor" on the train worlds (docs/notes/controller-history.md
#: §11).
DEFAULT_PATH = "front"

#: What seeks the target (module docstring): TS's raw bearing or gap seeking's open heading.
SEEKS = ("target", "gap")
DEFAULT_SEEK = "gap"

#: TS's constant weight beyond the switch distance (OA's is one minus it): chosen on the
#: train worlds (docs/notes/controller-history.md §11). At 1 the blend is TS alone: every lower
#: weight
#: measured there lost targets (OA's share holds the robot off targets near obstacles)
#: without saving collisions.
DEFAULT_SEEK_WEIGHT = 1.0


class Ramp:
    """OA alone inside ``switch_distance`` (m) of the path, else a constant blend with TS."""

    name = "ramp"

    def __init__(
        self,
        switch_distance: float = DEFAULT_SWITCH_DISTANCE,
        seek_weight: float = DEFAULT_SEEK_WEIGHT,
        path: str = DEFAULT_PATH,
        speed: float = DEFAULT_SPEED,
        oa: ObstacleAvoidance | None = None,
        ts: TargetSeeking | None = None,
        seek: str = DEFAULT_SEEK,
        limiter: bool = True,
    ) -> None:
        if not switch_distance >= 0.0 or not math.isfinite(switch_distance):
            raise ValueError(f"switch_distance must be >= 0 m, got {switch_distance!r}")
        if not 0.0 <= seek_weight <= 1.0:
            raise ValueError(f"seek_weight must be in [0, 1], got {seek_weight!r}")
        if path not in PATHS:
            raise ValueError(f"path must be one of {PATHS}, got {path!r}")
        if seek not in SEEKS:
            raise ValueError(f"seek must be one of {SEEKS}, got {seek!r}")
        self.path = path
        self.switch_distance = float(switch_distance)
        self.seek_weight = float(seek_weight)
        self.speed = speed
        self.oa = (
            oa
            if oa is not None
            else innate_oa(speed, True, MEMORY_CYCLES, ARC_SHORT_DEG, reversal=True)
        )
        self.seek = seek
        self.ts: TargetSeeking | GapSeeking
        if ts is not None:
            self.ts = ts
        else:
            self.ts = GapSeeking(speed=speed) if seek == "gap" else TargetSeeking(speed=speed)
        self.limiter = SpeedLimiter() if limiter else None
        self._last: dict[str, float] = {}
        self.reset()

    def reset(self) -> None:
        self.oa.reset()
        self.ts.reset()
        self._last = {
            "dhead": 0.0,
            "dhead_oa": 0.0,
            "dhead_ts": 0.0,
            "path_distance": math.inf,
            "oa_active": 0.0,
            "w_OA": 0.0,
            "w_TS": 0.0,
        }

    def step(self, obs: Observation) -> Action:
        obs = self.oa.perceive(obs)
        p_oa, p_ts = self.oa.propose(obs), self.ts.propose(obs)
        free = self.path_distance(obs)
        oa_active = p_oa.strength > 0.0 and free < self.switch_distance
        w_oa, w_ts = 1.0 - self.seek_weight, self.seek_weight
        if oa_active:
            dhead = min(max(p_oa.dhead, -MAX_TURN), MAX_TURN)
        else:
            dhead = resolve((p_oa, p_ts), (w_oa, w_ts))
        self._last = {
            "dhead": dhead,
            "dhead_oa": p_oa.dhead,
            "dhead_ts": p_ts.dhead,
            "path_distance": free,
            "oa_active": float(oa_active),
            "w_OA": (1.0 if oa_active else w_oa) * p_oa.strength,
            "w_TS": (0.0 if oa_active else w_ts) * p_ts.strength,
        }
        vel = self.speed
        if self.limiter is not None:
            vel = self.limiter(vel, self.oa.last_free, obs.stall)
        return Action(dhead=dhead, vel=vel, info=dict(self._last))

    def path_distance(self, obs: Observation) -> float:
        """Step 2: the path distance (m) of ``obs`` as OA read it (after ``oa.propose``)."""
        if obs.stall:
            return 0.0
        if self.path == "corridor":
            return self.oa.last_free
        d = np.asarray(obs.ranges, dtype=np.float64)
        front = np.abs(np.asarray(obs.angles)) <= FRONT_LIMIT
        seen = front & np.isfinite(d) & (d < obs.max_range)
        return float(d[seen].min()) if seen.any() else math.inf

    def learn(self, event: str, obs: Observation | None = None) -> None:
        """Fixed rule and weights: never learns."""

    def introspect(self) -> dict[str, float]:
        return dict(self._last)
