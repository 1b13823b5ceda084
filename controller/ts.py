"""TS, the innate target-seeking module: turn toward the target, whatever lies between.

Calvo & Romero (section III.A): TS reads the target direction sensors and alone reaches
targets, but collides when an obstacle is in the way. It never learns.
"""

from __future__ import annotations

import numpy as np

from .base import DEFAULT_SPEED, MAX_TURN, Action, Observation, within
from .fields import N_SENSORS, decode_bearing, target_direction_field
from .proposal import Proposal


class TargetSeeking:
    """TS: ``dhead = clip(beta, +-15 deg)``, beta decoded from the target direction field.

    It reads the field, not the raw bearing, as the paper's TS reads its direction sensors
    (section III.A); the field decodes exactly, so this is the bearing itself. With no target it
    has no opinion (strength 0) and, alone, goes straight. It never looks at obstacles.
    """

    name = "TS"

    def __init__(self, speed: float = DEFAULT_SPEED, n_direction: int = N_SENSORS) -> None:
        within("n_direction", n_direction, 2, 1000)
        self.speed = speed
        self.n_direction = n_direction
        self.reset()

    def reset(self) -> None:
        self.last_dhead = 0.0

    def propose(self, obs: Observation) -> Proposal:
        """TS's heading change (rad, in +-MAX_TURN); strength 1 iff there is a target."""
        return self.propose_field(target_direction_field(obs.target_bearing, self.n_direction))

    def propose_field(self, field: np.ndarray) -> Proposal:
        """:meth:`propose` from the target direction field (``n_direction`` sensors) itself, for
        a caller that has computed it already (the coordination module's TA reads it too)."""
        beta = decode_bearing(field)
        if beta is None:
            self.last_dhead = 0.0
            return Proposal(0.0, 0.0)
        self.last_dhead = min(max(beta, -MAX_TURN), MAX_TURN)
        return Proposal(self.last_dhead, 1.0)

    def step(self, obs: Observation) -> Action:
        p = self.propose(obs)
        return Action(dhead=p.dhead, vel=self.speed, info={"dhead_ts": p.dhead})

    def learn(self, event: str, obs: Observation | None = None) -> None:
        """Innate: TS never learns."""

    def introspect(self) -> dict[str, float]:
        return {"dhead_ts": self.last_dhead}
