"""Proposing and resolving: what a behaviour proposes, and the output neuron that combines them.

The code keeps ARIA's split between *proposing* and *resolving* (STYLE.md): a behaviour's
``propose(obs)`` returns a :class:`Proposal` (a desired heading change and a strength, like an
``ArAction``'s desired value and strength) and never looks at the other behaviours;
:func:`resolve` is the output neuron, combining proposals with weights. :func:`oa_on_tie` and
:func:`ts_yield_behind` settle OA and TS turning opposite ways.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from .base import MAX_TURN


@dataclass(frozen=True, slots=True)
class Proposal:
    """What one behaviour wants: turn by ``dhead`` rad, with ``strength`` in [0, 1].

    Strength 0 means "no opinion" (OA with nothing within reach, TS with no target): the resolver
    then ignores the proposal, which is the output neuron's "w_OA = 0 when no obstacle is in range"
    (CONTROLLER.md).
    """

    dhead: float
    strength: float


def resolve(proposals: Sequence[Proposal], weights: Sequence[float]) -> float:
    """The output neuron: the strength-and-weight weighted mean of the proposals' dhead (rad).

    ``dhead = sum(w_i s_i dhead_i) / sum(w_i s_i)``, clipped to +-MAX_TURN; 0 (straight on) when
    no proposal has weight.
    """
    num = den = 0.0
    for p, w in zip(proposals, weights, strict=True):
        ws = w * p.strength
        num += ws * p.dhead
        den += ws
    if den <= 0.0:
        return 0.0
    return min(max(num / den, -MAX_TURN), MAX_TURN)


#: How an output neuron with equal weights settles OA and TS turning opposite ways
#: (:func:`oa_on_tie`): "mean" (straight on) or "oa" (OA's turn).
TIE_BREAKS = ("mean", "oa")


def oa_on_tie(p_oa: Proposal, p_ts: Proposal, w_oa: float, w_ts: float, dhead: float) -> float:
    """OA's turn where equal weights would average opposite turns to nothing; else ``dhead``.

    With ``w_oa == w_ts`` and OA and TS (both with an opinion) turning opposite ways, the
    weighted mean is near straight on: toward the obstacle OA turns from, and away from the
    target too. The tie goes to the innate reflex, as a priority resolver would give it; any
    difference in the weights, or turns the same way, leave ``dhead`` (the mean) as it is.
    """
    if (
        w_oa == w_ts
        and p_oa.strength > 0.0
        and p_ts.strength > 0.0
        and p_oa.dhead * p_ts.dhead < 0.0
    ):
        return min(max(p_oa.dhead, -MAX_TURN), MAX_TURN)
    return dhead


#: ``behind_yield`` off: no target is more than 180 degrees off the heading.
NO_BEHIND_YIELD = 180.0


def ts_yield_behind(
    p_oa: Proposal, p_ts: Proposal, bearing: float | None, limit_deg: float
) -> Proposal:
    """TS's proposal, turned OA's way when the target is behind and the two turn opposite ways.

    With the target more than ``limit_deg`` off the heading (``|bearing| > limit_deg``), a turn
    either way brings it ahead: the other way round costs at most ``2 (180 - limit_deg)`` degrees
    more turning (60 at 150). TS's side is then all but arbitrary, while OA's is not (it turns
    from what is ahead): averaged, the two opposite turns give "straight on", into the obstacle.
    So TS yields its side and keeps its magnitude; anything else leaves it as it is.
    ``limit_deg`` 180 (NO_BEHIND_YIELD) never yields.
    """
    if (
        bearing is not None
        and abs(bearing) > math.radians(limit_deg)
        and p_oa.strength > 0.0
        and p_ts.strength > 0.0
        and p_oa.dhead * p_ts.dhead < 0.0
    ):
        return Proposal(-p_ts.dhead, p_ts.strength)
    return p_ts
