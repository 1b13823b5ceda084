"""The coordination module's parts: each a named piece with its own parameters and its stage.

A ``CoordinationModule`` (``controller.cm``) is its learning rule, a handful of numbers, plus a
short list of parts, in ARIA's ArAction/ArResolver split: the behaviours (OA, the seeking
behaviour) propose with their own configuration, the output neuron resolves, and every part
below acts at one stage of a decision and owns what it needs there. A part left out is off:
the module then does what the seed paper's does at that stage. Four *slots* are always filled
(a slot left out gets its part's defaults): the output neuron (:class:`Switch` or
:class:`Weighted`), the credit at events (:class:`Credit`), the sensor fields (:class:`Fields`)
and the fuzzy neurons' form (:class:`Neurons`).

The stages of one decision (``CoordinationModule.step``), with the parts that act there:

1. **OA is built** with ``arc``, ``reversal``, ``memory`` and ``contact-turn`` (each an option of
   :class:`~controller.innate.ObstacleAvoidance`);
2. **propose**: OA and the seeking behaviour (TS on the target's bearing, or ``gap``'s open
   heading); ``hold`` stands OA's last turn in while OA proposes none, ``yield`` turns TS
   OA's way with the target behind;
3. **sense** (learning only): ``near-miss`` fires its event as the path closes;
4. **resolve**: the output slot weighs OA against the seeking behaviour from OD, TA and TD;
5. **override**: ``guard``, ``contact`` and ``reflex`` may give OA's turn instead;
6. **learn** (learning only): ``contact-learning`` teaches OD in every cycle of contact,
   ``monotony`` fires its event after quiet cycles; ``mirror`` makes OD learn every danger
   also mirrored;
7. **speed**: ``limiter`` caps the speed by OA's free distance.

Parts are configured by name and, in a spec or a state file, by dotted settings
(``"switch.distance": 0.6``); :func:`build` turns either into part objects. Why each part and
its defaults, with what it earns on the test worlds: docs/CONTROLLER.md.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from .base import Observation
from .fields import DEFAULT_D_MAX, N_SENSORS
from .innate import (
    ARC_SHORT_DEG,
    FRONT_LIMIT,
    MEMORY_CYCLES,
    NO_BEHIND_YIELD,
    TIE_BREAKS,
    Proposal,
    oa_on_tie,
    ts_yield_behind,
)
from .limiter import DEFAULT_SLOW_DISTANCE, DEFAULT_SLOW_SPEED, DEFAULT_STOP_DISTANCE, SpeedLimiter

if TYPE_CHECKING:
    from .cm import CoordinationModule

#: Weighted output-neuron forms (how y_OD, y_TA, y_TD become w_OA, w_TS), :meth:`Weighted.weigh`.
FORMS = ("additive", "gated_oa", "gated_ts")
#: How monotony teaches OD (:class:`Monotony`).
MONOTONY_EXTINCTIONS = ("firing", "match")
#: A near miss re-arms once the path ahead is this many times the ``distance`` clear.
NEAR_MISS_REARM = 2.0
#: ``y_OD`` below which OD counts as silent for :class:`Reflex`: nothing it learned matches.
REFLEX_SILENT = 0.1


class Part:
    """One named part: its parameters (:attr:`PARAMS`, attributes of the same names), the
    stage it acts at, and its per-run state (:meth:`reset`)."""

    #: The part's name in a parts list and in dotted settings.
    name: ClassVar[str] = ""
    #: What it does, in a few words (the ablation's tables, ``hsoc bench ablate``).
    what: ClassVar[str] = ""
    #: Its parameters, in order.
    PARAMS: ClassVar[tuple[str, ...]] = ()
    #: The slot it fills (exactly one part per slot), or "" for an optional part.
    slot: ClassVar[str] = ""
    #: Learning events the part fires (``CoordinationModule.learn`` accepts them).
    events: ClassVar[tuple[str, ...]] = ()

    def params(self) -> dict[str, Any]:
        """Its parameters, exactly as given."""
        return {k: getattr(self, k) for k in self.PARAMS}

    def reset(self) -> None:
        """Forget the per-run state (a new run, or ``CoordinationModule.reset``)."""

    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and other.params() == self.params()

    def __hash__(self) -> int:
        return hash((self.name, tuple(self.params().items())))

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.params().items())
        return f"{type(self).__name__}({args})"


def _check(ok: bool, message: str) -> None:
    if not ok:
        raise ValueError(message)


# ---------------------------------------------------------------- 1. OA's options


class OAOption(Part):
    """An option of the innate OA (:class:`~controller.innate.ObstacleAvoidance`)."""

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
        _check(cycles >= 1, f"memory.cycles must be >= 1, got {cycles!r}")
        self.cycles = int(cycles)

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
    target, not TS's raw bearing (TA and TD still read the target itself)."""

    name = "gap"
    what = "gap seeking: the open heading nearest the target"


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
        _check(cycles >= 1, f"hold.cycles must be >= 1, got {cycles!r}")
        self.cycles = int(cycles)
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
        _check(cycles >= 1, f"yield.cycles must be >= 1, got {cycles!r}")
        self.behind = float(behind)
        self.cycles = int(cycles)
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
        _check(
            distance >= 0.0 and math.isfinite(distance),
            f"switch.distance must be >= 0 m, got {distance!r}",
        )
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
        _check(cycles >= 1, f"guard.cycles must be >= 1, got {cycles!r}")
        _check(0.0 <= gap <= 180.0, f"guard.gap must be in [0, 180] degrees, got {gap!r}")
        self.cycles = int(cycles)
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
        _check(
            distance > 0.0 and math.isfinite(distance),
            f"reflex.distance must be > 0 m, got {distance!r}",
        )
        self.distance = float(distance)

    def override(
        self, cm: CoordinationModule, obs: Observation, p_oa: Proposal, dhead: float, y_od: float
    ) -> float:
        if cm.oa.last_free < self.distance and y_od < REFLEX_SILENT and p_oa.strength > 0.0:
            return p_oa.dhead
        return dhead


# ---------------------------------------------------------------- 3, 6. learning events


class Learner(Part):
    """Fires learning events or shapes what OD learns; acts only while the module learns."""

    def sense(self, cm: CoordinationModule, obs: Observation) -> None:
        """Stage 3, before the networks answer this decision."""

    def after(self, cm: CoordinationModule, obs: Observation, o: np.ndarray) -> None:
        """Stage 6, after the decision (``o``: its obstacle field)."""

    def on_event(self, event: str) -> None:
        """Any event ``learn`` is called with (also while frozen)."""

    def tick(self) -> None:
        """Every decision (also while frozen)."""


class NearMiss(Learner):
    """A virtual bumper: when OA's corridor closes within ``distance`` (m) of the body, OD
    learns the approach as at a collision (OD only), once per approach."""

    name = "near-miss"
    what = "near misses teach OD (a virtual bumper)"
    PARAMS = ("distance",)
    events = ("near_miss",)

    def __init__(self, distance: float = 0.15) -> None:
        _check(
            distance > 0.0 and math.isfinite(distance),
            f"near-miss.distance must be > 0 m, got {distance!r}",
        )
        self.distance = float(distance)
        self.reset()

    def reset(self) -> None:
        self._armed = True

    def sense(self, cm: CoordinationModule, obs: Observation) -> None:
        if obs.stall:
            self._armed = False
            return
        gap = cm.oa.last_free - cm.oa.robot_radius
        if gap >= NEAR_MISS_REARM * self.distance:
            self._armed = True
        elif self._armed and gap < self.distance:
            self._armed = False
            cm.learn("near_miss")


class ContactLearning(Learner):
    """While the SIP reports a stall (still in contact after a collision), OD learns the current
    landscape as dangerous every cycle."""

    name = "contact-learning"
    what = "OD learns in every cycle of contact"

    def after(self, cm: CoordinationModule, obs: Observation, o: np.ndarray) -> None:
        if obs.stall:
            cm.contacts += 1
            cm.danger([o], [1.0])


class Monotony(Learner):
    """After ``steps`` decisions with neither collision nor capture, a "monotony" event: TA/TD
    learn the current target fields as at a capture, OD that the landscape is harmless
    (``extinction`` "firing" weakens the neuron that sets y_OD, "match" learns it as any event)."""

    name = "monotony"
    what = "monotony events"
    PARAMS = ("steps", "extinction")
    events = ("monotony",)

    def __init__(self, steps: int = 40, extinction: str = "firing") -> None:
        _check(steps >= 1, f"monotony.steps must be >= 1, got {steps!r}")
        _check(
            extinction in MONOTONY_EXTINCTIONS,
            f"monotony.extinction must be one of {MONOTONY_EXTINCTIONS}, got {extinction!r}",
        )
        self.steps = int(steps)
        self.extinction = extinction
        self.reset()

    def reset(self) -> None:
        self._quiet = 0

    def tick(self) -> None:
        self._quiet += 1

    def on_event(self, event: str) -> None:
        if event != "near_miss":  # a near miss is neither a collision nor a capture
            self._quiet = 0

    def after(self, cm: CoordinationModule, obs: Observation, o: np.ndarray) -> None:
        if self._quiet >= self.steps:
            cm.learn("monotony")


class Mirror(Learner):
    """OD learns every dangerous landscape also mirrored left-right (the robot and its rangers
    are symmetric; raw beams only if their angles are)."""

    name = "mirror"
    what = "OD learns mirrored danger"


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


# ---------------------------------------------------------------- slots of the learning rule


class Credit(Part):
    """Which decisions an event teaches: at a collision the last ``history`` fields, the h-th
    back with credit ``decay**h``; at a capture the last ``capture_history``, credit
    ``capture_decay**h`` (the approach to a target is longer than the moments before a hit)."""

    name = "credit"
    what = "credit to the decisions before an event"
    slot = "credit"
    PARAMS = ("history", "decay", "capture_history", "capture_decay")

    def __init__(
        self,
        history: int = 10,
        decay: float = 1.0,
        capture_history: int = 10,
        capture_decay: float = 0.85,
    ) -> None:
        _check(history >= 1 and capture_history >= 1, "credit histories must be >= 1")
        for key, val in (("decay", decay), ("capture_decay", capture_decay)):
            _check(0.0 <= val <= 1.0, f"credit.{key} must be in [0, 1], got {val!r}")
        self.history = int(history)
        self.decay = float(decay)
        self.capture_history = int(capture_history)
        self.capture_decay = float(capture_decay)

    def credits(self, event: str) -> list[float]:
        """The credits, most recent first, of the decisions ``event`` teaches."""
        if event == "capture":
            return [self.capture_decay**h for h in range(self.capture_history)]
        return [self.decay**h for h in range(self.history)]


class Fields(Part):
    """The networks' sensor fields: OD reads the scan pooled to ``od_sensors`` sectors over the
    front (0: the raw beams), TA ``n_direction`` direction sensors, TD ``n_distance`` distance
    sensors up to ``d_max`` m (``controller.fields``)."""

    name = "fields"
    what = "the networks' sensor fields"
    slot = "fields"
    PARAMS = ("od_sensors", "n_direction", "n_distance", "d_max")

    def __init__(
        self,
        od_sensors: int = N_SENSORS,
        n_direction: int = N_SENSORS,
        n_distance: int = N_SENSORS,
        d_max: float = DEFAULT_D_MAX,
    ) -> None:
        _check(od_sensors == 0 or od_sensors >= 2, f"fields.od_sensors: 0 or >= 2, {od_sensors!r}")
        _check(n_direction >= 2 and n_distance >= 2, "fields: need >= 2 target sensors each")
        _check(d_max > 0.0 and math.isfinite(d_max), f"fields.d_max must be > 0 m, got {d_max!r}")
        self.od_sensors = int(od_sensors)
        self.n_direction = int(n_direction)
        self.n_distance = int(n_distance)
        self.d_max = float(d_max)


class Neurons(Part):
    """The fuzzy neurons' form (``controller.networks``): OD's and TA/TD's similarity, each
    network's width and spread, the t-/s-norms, the background and OD's prototype update."""

    name = "neurons"
    what = "the fuzzy neurons' form"
    slot = "neurons"
    PARAMS = (
        "similarity",
        "target_similarity",
        "od_width",
        "ta_width",
        "td_width",
        "od_spread",
        "ta_spread",
        "td_spread",
        "tnorm",
        "snorm",
        "background",
        "od_update",
    )

    def __init__(
        self,
        similarity: str = "or_min",
        target_similarity: str = "dice",
        od_width: float = 1.0,
        ta_width: float = 1.0,
        td_width: float = 1.0,
        od_spread: float = 0.0,
        ta_spread: float = 3.0,
        td_spread: float = 3.0,
        tnorm: str = "product",
        snorm: str = "max",
        background: float = 0.1,
        od_update: str = "move",
    ) -> None:
        # FuzzyNetwork checks the values when the module builds its networks
        self.similarity = similarity
        self.target_similarity = target_similarity
        self.od_width = float(od_width)
        self.ta_width = float(ta_width)
        self.td_width = float(td_width)
        self.od_spread = float(od_spread)
        self.ta_spread = float(ta_spread)
        self.td_spread = float(td_spread)
        self.tnorm = tnorm
        self.snorm = snorm
        self.background = float(background)
        self.od_update = od_update


# ---------------------------------------------------------------- the catalogue

#: Every part, by name, in stage order (the order a parts list is kept in).
CATALOGUE: dict[str, type[Part]] = {
    cls.name: cls
    for cls in (
        Arc,
        Reversal,
        Memory,
        ContactTurn,
        Gap,
        Hold,
        Yield,
        NearMiss,
        Switch,
        Weighted,
        TurnGuard,
        ContactReflex,
        Reflex,
        ContactLearning,
        Monotony,
        Mirror,
        Limiter,
        Credit,
        Fields,
        Neurons,
    )
}
#: Each slot's part when a parts list leaves the slot out.
SLOT_DEFAULTS: dict[str, type[Part]] = {
    "output": Weighted,
    "credit": Credit,
    "fields": Fields,
    "neurons": Neurons,
}
#: Today's ``cm``: every part chosen on the train worlds (docs/CONTROLLER.md), slots included.
DEFAULT_PARTS: tuple[str, ...] = (
    "arc",
    "reversal",
    "memory",
    "contact-turn",
    "gap",
    "hold",
    "yield",
    "switch",
    "guard",
    "contact",
    "contact-learning",
    "monotony",
    "mirror",
    "limiter",
    "credit",
    "fields",
    "neurons",
)

PartSpec = Part | str | Mapping[str, Mapping[str, Any]]


def _one(spec: PartSpec) -> Part:
    if isinstance(spec, Part):
        return spec
    if isinstance(spec, str):
        return _make(spec, {})
    if isinstance(spec, Mapping) and len(spec) == 1:
        ((name, kw),) = spec.items()
        if isinstance(kw, Mapping):
            return _make(str(name), dict(kw))
    raise ValueError(f"a part is a name, a Part or {{name: {{param: value}}}}, got {spec!r}")


def _make(name: str, kw: dict[str, Any]) -> Part:
    cls = CATALOGUE.get(name)
    if cls is None:
        raise ValueError(f"unknown part {name!r}; known: {', '.join(CATALOGUE)}")
    unknown = sorted(set(kw) - set(cls.PARAMS))
    if unknown:
        known = ", ".join(cls.PARAMS) or "none"
        raise ValueError(f"part {name!r} has no parameter {unknown[0]!r}; its parameters: {known}")
    return cls(**kw)


def _name(spec: PartSpec) -> str:
    if isinstance(spec, str):
        return spec
    if isinstance(spec, Part):
        return spec.name
    if isinstance(spec, Mapping) and len(spec) == 1:
        return str(next(iter(spec)))
    raise ValueError(f"a part is a name, a Part or {{name: {{param: ...}}}}, got {spec!r}")


def build(
    parts: Iterable[PartSpec] | str | None = None,
    without: Iterable[str] = (),
    settings: Mapping[str, Any] | None = None,
    plus: Iterable[PartSpec] = (),
) -> list[Part]:
    """The part objects of a parts list, in stage order, every slot filled.

    ``parts``: names, Part objects or ``{name: {param: value}}``, or one comma-separated string
    (a state file's form); None: :data:`DEFAULT_PARTS`. ``without``: names dropped from it.
    ``plus``: parts added to it, each replacing the part of its name or its slot
    (``plus=["weighted"]`` swaps the switch for the weighted output neuron). ``settings``:
    ``"part.param": value`` for parts in the list (a state file's form, or a spec's
    ``"switch.distance": 0.6``). ValueError, naming what is wrong, for an unknown part or
    parameter, a part twice, two parts in one slot, or a slot in ``without``.
    """
    if parts is None:
        parts = DEFAULT_PARTS
    if isinstance(parts, str):
        parts = [p.strip() for p in parts.split(",") if p.strip()]
    given: dict[str, Any] = {}
    for spec in parts:
        name = _name(spec)
        if name in given:
            raise ValueError(f"part {name!r} is listed twice")
        given[name] = spec
    for spec in plus:
        name = _name(spec)
        if name not in CATALOGUE:
            raise ValueError(f"unknown part {name!r} in plus; known: {', '.join(CATALOGUE)}")
        slot = CATALOGUE[name].slot
        for other in [n for n in given if slot and n in CATALOGUE and CATALOGUE[n].slot == slot]:
            del given[other]
        given[name] = spec
    for name in without:
        if name not in CATALOGUE:
            raise ValueError(f"unknown part {name!r} in without; known: {', '.join(CATALOGUE)}")
        if CATALOGUE[name].slot:
            slot = CATALOGUE[name].slot
            raise ValueError(f"{name!r} fills the {slot} slot: replace it, do not drop it")
        given.pop(name, None)
    filled = {CATALOGUE[n].slot for n in given if n in CATALOGUE and CATALOGUE[n].slot}
    for slot, cls in SLOT_DEFAULTS.items():
        if slot not in filled:
            given[cls.name] = cls.name  # a slot left out (or emptied) gets its defaults
    per_part: dict[str, dict[str, Any]] = {}
    for key, value in (settings or {}).items():
        name, dot, param = key.partition(".")
        if not dot:
            raise ValueError(f"unknown parameter {key!r}")
        if name not in given:
            if name in CATALOGUE:
                raise ValueError(f"setting {key!r} for part {name!r}, which is not in the parts")
            known = ", ".join(CATALOGUE)
            raise ValueError(f"unknown part {name!r} in setting {key!r}; known: {known}")
        per_part.setdefault(name, {})[param] = value
    built: list[Part] = []
    for name, spec in given.items():
        if name in per_part:
            base = _one(spec).params()
            built.append(_make(name, {**base, **per_part[name]}))
        else:
            built.append(_one(spec))
    slots: dict[str, str] = {}
    for part in built:
        if part.slot:
            if part.slot in slots:
                raise ValueError(
                    f"parts {slots[part.slot]!r} and {part.name!r} both fill the {part.slot} slot"
                )
            slots[part.slot] = part.name
    order = list(CATALOGUE)
    built.sort(key=lambda p: order.index(p.name))
    return built


def flat(parts: Iterable[Part]) -> dict[str, Any]:
    """A parts list as a state file holds it: ``parts`` (comma-separated names) and every
    part's ``"name.param"`` settings."""
    parts = list(parts)
    out: dict[str, Any] = {"parts": ",".join(p.name for p in parts)}
    for p in parts:
        for k, v in p.params().items():
            out[f"{p.name}.{k}"] = v
    return out
