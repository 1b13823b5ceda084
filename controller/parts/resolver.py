"""Parts at the resolver: the output neuron (stage 4), the overrides (5), the speed (7)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..base import Observation
from ..limiter import DEFAULT_SLOW_DISTANCE, DEFAULT_SLOW_SPEED, DEFAULT_STOP_DISTANCE, SpeedLimiter
from ..oa_geometry import FRONT_LIMIT
from ..proposal import TIE_BREAKS, Proposal, oa_on_tie
from .base import Part, _check, _count

if TYPE_CHECKING:
    from ..cm import CoordinationModule

#: Weighted output-neuron forms (how y_OD, y_TA, y_TD become w_OA, w_TS), :meth:`Weighted.weigh`.
FORMS = ("additive", "gated_oa", "gated_ts")
#: ``y_OD`` below which OD counts as silent for :class:`Reflex`: nothing it learned matches.
REFLEX_SILENT = 0.1


# ---------------------------------------------------------------- 4. the output neuron (slot)


class Output(Part):
    """The output-neuron slot: OA's and the seeking behaviour's weights from OD, TA and TD."""

    slot = "output"

    def weights(
        self, obs: Observation, y_od: float, y_ta: float, y_td: float
    ) -> tuple[float, float]:
        raise NotImplementedError

    def settle(
        self, p_oa: Proposal, p_ts: Proposal, w_oa: float, w_ts: float, dhead: float
    ) -> float:
        """The resolved turn, after the weighted mean ``dhead``."""
        return dhead


class Switch(Output):
    """OA alone while the nearest reading ahead is nearer than ``distance + span y_OD`` (m),
    the seeking behaviour alone beyond: OD's learned risk widens OA's zone."""

    name = "switch"
    what = "the switch output neuron (off: the weighted gated_ts)"
    PARAMS = ("distance", "span")

    def __init__(self, distance: float = 0.45, span: float = 0.5) -> None:
        _check(distance >= 0.0, f"switch.distance must be >= 0 m, got {distance!r}")
        _check(span >= 0.0 and math.isfinite(span), f"switch.span must be >= 0 m, got {span!r}")
        self.distance = float(distance)
        self.span = float(span)

    def weights(
        self, obs: Observation, y_od: float, y_ta: float, y_td: float
    ) -> tuple[float, float]:
        if obs.stall:
            return 1.0, 0.0
        d = np.asarray(obs.ranges, dtype=np.float64)
        front = np.abs(np.asarray(obs.angles)) <= FRONT_LIMIT
        seen = front & np.isfinite(d) & (d < obs.max_range)
        f = float(d[seen].min()) if seen.any() else math.inf
        return (1.0, 0.0) if f < self.distance + self.span * y_od else (0.0, 1.0)


class Weighted(Output):
    """The weighted output neuron: ``w_OA``, ``w_TS`` from OD, TA, TD by ``form`` with the equal
    starting weight ``bias``, both raised to ``contrast``; ``tie`` "oa" gives OA's turn where
    equal weights would average opposite turns to straight on ("mean": the plain mean)."""

    name = "weighted"
    what = "the weighted output neuron"
    PARAMS = ("form", "bias", "contrast", "tie")

    def __init__(
        self, form: str = "gated_ts", bias: float = 0.05, contrast: float = 4.0, tie: str = "oa"
    ) -> None:
        _check(form in FORMS, f"weighted.form must be one of {FORMS}, got {form!r}")
        _check(bias >= 0.0 and math.isfinite(bias), f"weighted.bias must be >= 0, got {bias!r}")
        _check(
            contrast > 0.0 and math.isfinite(contrast),
            f"weighted.contrast must be > 0, got {contrast!r}",
        )
        _check(tie in TIE_BREAKS, f"weighted.tie must be one of {TIE_BREAKS}, got {tie!r}")
        self.form = form
        self.bias = float(bias)
        self.contrast = float(contrast)
        self.tie = tie

    def weigh(self, y_od: float, y_ta: float, y_td: float) -> tuple[float, float]:
        """(w_OA, w_TS), ``s = y_TA y_TD``:

        - ``"additive"``: ``w_OA = b + y_OD``, ``w_TS = b + s`` (the paper's);
        - ``"gated_oa"``: ``w_OA = b + y_OD (1 - s)``, ``w_TS = b + s``;
        - ``"gated_ts"``: ``w_OA = b + y_OD``, ``w_TS = b + s (1 - y_OD)``: risk inhibits
          seeking;

        then both raised to ``contrast``.
        """
        s = y_ta * y_td
        b = self.bias
        if self.form == "additive":
            w_oa, w_ts = b + y_od, b + s
        elif self.form == "gated_oa":
            w_oa, w_ts = b + y_od * (1.0 - s), b + s
        else:
            w_oa, w_ts = b + y_od, b + s * (1.0 - y_od)
        if self.contrast != 1.0:
            w_oa, w_ts = w_oa**self.contrast, w_ts**self.contrast
        return w_oa, w_ts

    def weights(
        self, obs: Observation, y_od: float, y_ta: float, y_td: float
    ) -> tuple[float, float]:
        return self.weigh(y_od, y_ta, y_td)

    def settle(
        self, p_oa: Proposal, p_ts: Proposal, w_oa: float, w_ts: float, dhead: float
    ) -> float:
        if self.tie == "oa":
            return oa_on_tie(p_oa, p_ts, w_oa, w_ts, dhead)
        return dhead


# ---------------------------------------------------------------- 5. overrides


class Override(Part):
    """May replace the resolved turn, with OA's own as a rule."""

    def override(
        self, cm: CoordinationModule, obs: Observation, p_oa: Proposal, dhead: float, y_od: float
    ) -> float:
        raise NotImplementedError


class TurnGuard(Override):
    """With beams more than ``gap`` degrees apart (the sonars) the output turns no further toward
    a side than OA does while that side's turning disk holds a reading, on at most ``cycles``
    cycles per target."""

    name = "guard"
    what = "the turn guard (sparse rangers)"
    PARAMS = ("cycles", "gap")

    def __init__(self, cycles: int = 1000, gap: float = 5.0) -> None:
        _check(0.0 <= gap <= 180.0, f"guard.gap must be in [0, 180] degrees, got {gap!r}")
        self.cycles = _count("guard.cycles", cycles, 1)
        self.gap = float(gap)
        self._gap = math.radians(self.gap)
        #: cycles the guard changed the output since the last reset
        self.turns = 0
        self.reset()

    def reset(self) -> None:
        self._left = self.cycles
        self.turns = 0

    def override(
        self, cm: CoordinationModule, obs: Observation, p_oa: Proposal, dhead: float, y_od: float
    ) -> float:
        if obs.capture:
            self._left = self.cycles
        if self._left <= 0 or dhead == 0.0 or p_oa.strength <= 0.0:
            return dhead
        if cm.oa.beam_gap <= self._gap:
            return dhead
        left, right = cm.oa.turnable()
        if left if dhead > 0.0 else right:
            return dhead
        if p_oa.dhead * dhead < 0.0 or abs(dhead) > abs(p_oa.dhead):
            self._left -= 1
            self.turns += 1
            return p_oa.dhead
        return dhead


class ContactReflex(Override):
    """While the SIP reports a stall (in contact) OA alone steers, away from what the robot is
    pressed against."""

    name = "contact"
    what = "OA alone in contact"

    def override(
        self, cm: CoordinationModule, obs: Observation, p_oa: Proposal, dhead: float, y_od: float
    ) -> float:
        if obs.stall and p_oa.strength > 0.0:
            return p_oa.dhead
        return dhead


class Reflex(Override):
    """While OD is silent (``y_OD`` < REFLEX_SILENT) and OA's corridor is blocked nearer than
    ``distance`` (m), OA alone steers: where OD knows nothing the innate reflex decides."""

    name = "reflex"
    what = "OA alone where OD is silent and the path closes"
    PARAMS = ("distance",)

    def __init__(self, distance: float = 0.75) -> None:
        _check(distance > 0.0, f"reflex.distance must be > 0 m, got {distance!r}")
        self.distance = float(distance)

    def override(
        self, cm: CoordinationModule, obs: Observation, p_oa: Proposal, dhead: float, y_od: float
    ) -> float:
        if cm.oa.last_free < self.distance and y_od < REFLEX_SILENT and p_oa.strength > 0.0:
            return p_oa.dhead
        return dhead


# ---------------------------------------------------------------- 7. speed


class Limiter(Part):
    """The speed capped by OA's free distance (:class:`~controller.limiter.SpeedLimiter`)."""

    name = "limiter"
    what = "the forward speed limiter"
    PARAMS = ("slow_distance", "stop_distance", "slow_speed")

    def __init__(
        self,
        slow_distance: float = DEFAULT_SLOW_DISTANCE,
        stop_distance: float = DEFAULT_STOP_DISTANCE,
        slow_speed: float = DEFAULT_SLOW_SPEED,
    ) -> None:
        self._limit = SpeedLimiter(slow_distance, stop_distance, slow_speed)
        self.slow_distance = self._limit.slow_distance
        self.stop_distance = self._limit.stop_distance
        self.slow_speed = self._limit.slow_speed

    def limit(self, speed: float, free: float, stall: bool) -> float:
        return self._limit(speed, free, stall)
