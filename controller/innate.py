"""The innate layer: OA and TS, the resolver that combines them, and the fixed-blend baseline.

Calvo & Romero (section III.A): OA and TS are fixed ("innate") networks that do not learn. OA reads
the obstacle sensors and alone "does not collide" but "does not reach targets"; TS reads the target
direction sensors and alone reaches targets, but collides when an obstacle is in the way. The
coordination module weighs them and the output neuron combines them (Fig. 2).

Each concept has its module: ``controller/oa.py`` (:class:`ObstacleAvoidance`, with its beam
geometry in ``controller/oa_geometry.py`` and its :class:`ScanMemory` in
``controller/scanmemory.py``), ``controller/ts.py`` (:class:`TargetSeeking`) and
``controller/proposal.py`` (:class:`Proposal`, :func:`resolve` and the tie rules). This module
holds :class:`FixedBlend`, the untrained baseline with fixed equal weights, and gathers the
layer's main names (its ``__all__``) where docs/CONTROLLER.md points; the helpers live in their
own modules.

Typical use::

    oa, ts = ObstacleAvoidance(), TargetSeeking()
    p_oa, p_ts = oa.propose(obs), ts.propose(obs)
    dhead = resolve((p_oa, p_ts), (w_oa, w_ts))
    # or, as a whole controller:
    act = FixedBlend().step(obs)       # Action(dhead=..., vel=0.3)
"""

from __future__ import annotations

from .base import DEFAULT_SPEED, Action, Observation
from .oa import ARC_SHORT_DEG, ObstacleAvoidance, innate_oa
from .proposal import TIE_BREAKS, Proposal, oa_on_tie, resolve, ts_yield_behind
from .scanmemory import MEMORY_CYCLES, ScanMemory
from .ts import TargetSeeking

#: The innate layer's names, importable from here as docs/CONTROLLER.md long documented them.
__all__ = [
    "DEFAULT_SPEED",
    "FixedBlend",
    "ObstacleAvoidance",
    "Proposal",
    "ScanMemory",
    "TargetSeeking",
    "oa_on_tie",
    "resolve",
    "ts_yield_behind",
]


class FixedBlend:
    """The untrained baseline: the output neuron with fixed weights ``w_OA``, ``w_TS = 1 - w_OA``.

    ``w_OA`` counts only when an obstacle is within reach (OA's strength), as in CONTROLLER.md's
    output neuron; with equal weights this is the robot that "cannot balance" the two behaviours.
    ``tie_break="oa"`` gives it the CM's tie-break (:func:`oa_on_tie`; measured in
    docs/notes/controller-history.md §6.7, not the baseline's default).
    """

    name = "blend"

    def __init__(
        self,
        w_oa: float = 0.5,
        speed: float = DEFAULT_SPEED,
        oa: ObstacleAvoidance | None = None,
        ts: TargetSeeking | None = None,
        tie_break: str = "mean",
        oa_arc_sides: bool = True,
        oa_memory: int = MEMORY_CYCLES,
        oa_arc_short: float = ARC_SHORT_DEG,
        oa_reversal: bool = True,
    ) -> None:
        if not 0.0 <= w_oa <= 1.0:
            raise ValueError(f"w_oa must be in [0, 1], got {w_oa!r}")
        if tie_break not in TIE_BREAKS:
            raise ValueError(f"tie_break must be one of {TIE_BREAKS}, got {tie_break!r}")
        self.w_oa = w_oa
        self.tie_break = tie_break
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
        self._last = {"dhead": 0.0, "dhead_oa": 0.0, "dhead_ts": 0.0, "w_OA": 0.0, "w_TS": 0.0}

    def step(self, obs: Observation) -> Action:
        obs = self.oa.perceive(obs)
        p_oa, p_ts = self.oa.propose(obs), self.ts.propose(obs)
        w_oa, w_ts = self.w_oa, 1.0 - self.w_oa
        dhead = resolve((p_oa, p_ts), (w_oa, w_ts))
        if self.tie_break == "oa":
            dhead = oa_on_tie(p_oa, p_ts, w_oa, w_ts, dhead)
        info = {
            "dhead": dhead,
            "dhead_oa": p_oa.dhead,
            "dhead_ts": p_ts.dhead,
            "w_OA": w_oa * p_oa.strength,
            "w_TS": w_ts * p_ts.strength,
        }
        self._last = info
        return Action(dhead=dhead, vel=self.speed, info=info)

    def learn(self, event: str, obs: Observation | None = None) -> None:
        """Fixed weights: the baseline never learns."""

    def introspect(self) -> dict[str, float]:
        return dict(self._last)
