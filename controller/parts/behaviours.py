"""Parts at OA and the seeking behaviour: OA's options (stage 1) and the proposals (stage 2)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from ..base import Observation
from ..gap import DEFAULT_LOOKAHEAD, DEFAULT_MARGIN, DEFAULT_STEP, GapSeeking
from ..oa import ARC_SHORT_DEG
from ..proposal import NO_BEHIND_YIELD, Proposal, ts_yield_behind
from ..scanmemory import MEMORY_CYCLES
from .base import Part, _check, _count

if TYPE_CHECKING:
    from ..cm import CoordinationModule


# ---------------------------------------------------------------- 1. OA's options


class OAOption(Part):
    """An option of the innate OA (:class:`~controller.oa.ObstacleAvoidance`)."""

    def oa_options(self) -> dict[str, Any]:
        """The ObstacleAvoidance keyword arguments this part sets."""
        raise NotImplementedError


class Arc(OAOption):
    """OA also chooses its side by the arc the body really sweeps; a committed OA leaves a side
    whose arc touches a reading before ``short`` degrees of turn for one that clears more."""

    name = "arc"
    what = "OA's arc test for its side"
    PARAMS = ("short",)

    def __init__(self, short: float = ARC_SHORT_DEG) -> None:
        _check(0.0 <= short <= 180.0, f"arc.short must be in [0, 180] degrees, got {short!r}")
        self.short = float(short)

    def oa_options(self) -> dict[str, Any]:
        return {"arc_sides": True, "arc_short": math.radians(self.short)}


class Reversal(OAOption):
    """A committed OA keeps a short side rather than reverse onto one whose arc, followed from
    the reversal, clears less (acts only with ``arc``, for dense rangers)."""

    name = "reversal"
    what = "OA's reversal test"

    def oa_options(self) -> dict[str, Any]:
        return {"reversal": True}


class Memory(OAOption):
    """OA's scan memory: what a sparse ranger saw in the path over the last ``cycles`` cycles
    is folded into the scan OA, the fields and so OD read."""

    name = "memory"
    what = "OA's scan memory (sparse rangers)"
    PARAMS = ("cycles",)

    def __init__(self, cycles: int = MEMORY_CYCLES) -> None:
        self.cycles = _count("memory.cycles", cycles, 1)

    def oa_options(self) -> dict[str, Any]:
        return {"memory_cycles": self.cycles}


class ContactTurn(OAOption):
    """In contact (the SIP's stall) OA counts its path as blocked at 0 m, whatever the ranger
    sees: sparse sonars can miss the corner the robot is pressed against."""

    name = "contact-turn"
    what = "OA turns in contact where the ranger sees nothing"

    def oa_options(self) -> dict[str, Any]:
        return {"contact_turn": True}


# ---------------------------------------------------------------- 2. proposals


class Gap(Part):
    """The seeking turn is :class:`~controller.gap.GapSeeking`'s open heading nearest the
    target, not TS's raw bearing (TA and TD still read the target itself): the body's corridor
    free for ``lookahead`` m with ``margin`` m to spare, headings every ``step`` degrees."""

    name = "gap"
    what = "gap seeking: the open heading nearest the target"
    PARAMS = ("lookahead", "margin", "step")

    def __init__(
        self,
        lookahead: float = DEFAULT_LOOKAHEAD,
        margin: float = DEFAULT_MARGIN,
        step: float = DEFAULT_STEP,
    ) -> None:
        GapSeeking(lookahead, margin, step)  # its own checks, with its messages
        self.lookahead = float(lookahead)
        self.margin = float(margin)
        self.step = float(step)

    def behaviour(self, speed: float) -> GapSeeking:
        """The seeking behaviour this part configures, at the module's ``speed``."""
        return GapSeeking(self.lookahead, self.margin, self.step, speed=speed)


class ProposalPart(Part):
    """Changes OA's or the seeking behaviour's proposal before the output neuron sees it."""

    def propose(
        self, cm: CoordinationModule, obs: Observation, p_oa: Proposal, p_ts: Proposal
    ) -> tuple[Proposal, Proposal]:
        raise NotImplementedError


class Hold(ProposalPart):
    """OA's last turn stands in for up to ``cycles`` cycles while OA proposes no turn: a corner
    a sparse ranger sees every other cycle is still turned away from."""

    name = "hold"
    what = "OA's held turn"
    PARAMS = ("cycles",)

    def __init__(self, cycles: int = 10) -> None:
        self.cycles = _count("hold.cycles", cycles, 1)
        self.reset()

    def reset(self) -> None:
        self._held: Proposal | None = None
        self._age = 0

    def propose(
        self, cm: CoordinationModule, obs: Observation, p_oa: Proposal, p_ts: Proposal
    ) -> tuple[Proposal, Proposal]:
        if p_oa.strength > 0.0 and p_oa.dhead != 0.0:
            self._held, self._age = p_oa, 0
            return p_oa, p_ts
        if self._held is None:
            return p_oa, p_ts
        self._age += 1
        if self._age > self.cycles:
            self._held = None
            return p_oa, p_ts
        return self._held, p_ts


class Yield(ProposalPart):
    """With the target more than ``behind`` degrees off the heading, TS's turn goes OA's way
    when the two turn opposite ways, on at most ``cycles`` cycles per target."""

    name = "yield"
    what = "TS yields its side with the target behind"
    PARAMS = ("behind", "cycles")

    def __init__(self, behind: float = 150.0, cycles: int = 30) -> None:
        _check(
            90.0 <= behind < NO_BEHIND_YIELD,
            f"yield.behind must be in [90, {NO_BEHIND_YIELD:g}) degrees, got {behind!r}",
        )
        self.behind = float(behind)
        self.cycles = _count("yield.cycles", cycles, 1)
        self.reset()

    def reset(self) -> None:
        self._left = self.cycles

    def propose(
        self, cm: CoordinationModule, obs: Observation, p_oa: Proposal, p_ts: Proposal
    ) -> tuple[Proposal, Proposal]:
        if obs.capture:
            self._left = self.cycles
        if self._left > 0:
            yielded = ts_yield_behind(p_oa, p_ts, obs.target_bearing, self.behind)
            if yielded is not p_ts:
                self._left -= 1
                return p_oa, yielded
        return p_oa, p_ts
