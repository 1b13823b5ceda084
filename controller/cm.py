"""The coordination module (CM): learns, at collisions and captures, how to weigh OA against TS.

Calvo & Romero (section III.B, Fig. 2): three neuro-fuzzy networks read three sensor fields --
OD the obstacle distances (it "learns to associate obstacle landscape classes to their
respective collision risk degrees", at every collision), TA the target direction and TD the
target distance (both at every capture) -- and their outputs set the weights of the output
neuron, which combines the innate behaviours. The robot "initially does not have ability to
balance them" and "learns, adopting a reinforcement strategy" (section VII).

The code keeps ARIA's three stages visibly apart (STYLE.md):

1. *propose*: the innate OA and TS (``controller.innate``) each propose a heading change with a
   strength (OA's is 0 with nothing within reach);
2. *weigh*: the networks map the current fields to ``y_OD`` (collision risk), ``y_TA`` and
   ``y_TD`` (how much seeking has paid off for such a target) and the output neuron's weights
   ``w_OA``, ``w_TS`` (:meth:`CoordinationModule.weigh`, forms in OUTPUTS);
3. *resolve*: :func:`controller.innate.resolve` mixes the proposals with those weights.

Learning (``controller.networks`` has one network's rule) happens only at events -- in
:meth:`CoordinationModule.learn`, at the module's own "monotony" event, and while the robot is
still pressed against what it hit -- from the fields of the decisions just before the event,
kept in a ring: the observation handed to ``learn`` is the one *after* the event (the client's
sync loop calls ``learn`` before ``step`` in the cycle the event is reported, and after a capture
that observation already shows the next target). A collision is reported once per contact
episode, so OD learns from the approach once per episode, plus once per cycle of contact.

Every reconstructed choice is a constructor parameter; the defaults and the measurements behind
them are in docs/CONTROLLER.md. Deterministic: no randomness anywhere.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from . import kernels
from .base import Action, Observation, SameAngles
from .fields import (
    DEFAULT_D_MAX,
    DEFAULT_REACH,
    N_SENSORS,
    obstacle_field,
    target_direction_field,
    target_distance_field,
)
from .gap import GapSeeking
from .innate import (
    ARC_SHORT_DEG,
    DEFAULT_SPEED,
    FRONT_LIMIT,
    MAX_SECTOR_HALF,
    MEMORY_CYCLES,
    NO_BEHIND_YIELD,
    TIE_BREAKS,
    Proposal,
    TargetSeeking,
    innate_oa,
    oa_on_tie,
    resolve,
    ts_yield_behind,
)
from .limiter import SpeedLimiter
from .networks import FuzzyNetwork

#: Output-neuron forms (how y_OD, y_TA, y_TD become w_OA, w_TS), see CoordinationModule.weigh.
OUTPUTS = ("additive", "gated_oa", "gated_ts", "switch")
#: What seeks the target: TS's raw bearing, or gap seeking's open heading (controller.gap).
SEEKS = ("target", "gap")
#: How monotony teaches OD (CoordinationModule, ``monotony_extinction``).
MONOTONY_EXTINCTIONS = ("firing", "match")
#: Events ``learn`` accepts; "monotony" and "near_miss" the module also fires itself
#: (``monotony_steps``, ``near_miss``).
EVENTS = ("collision", "capture", "monotony", "near_miss")
#: A near miss re-arms once the path ahead is this many times the ``near_miss`` distance clear.
NEAR_MISS_REARM = 2.0
#: ``y_OD`` below which OD counts as silent for ``oa_reflex``: nothing it learned matches.
REFLEX_SILENT = 0.1


class SectorPool:
    """A scan resampled to ``n`` equal sectors over the front (-90..+90 deg).

    Each beam stands for the directions half-way to its neighbours (at most MAX_SECTOR_HALF on
    a side, as OA reads it); a sector's distance is the nearest reading of the beams overlapping
    it, "nothing seen" (inf) where no beam looks. Its obstacle field is then the one the paper's
    RS robot had, 50 sensors, whether 361 laser beams or 7 sonars fed it, so OD's neurons mean
    the same thing for either ranger. The index is built once per beam geometry; the hot path
    is one gather and one min.
    """

    def __init__(self, n: int) -> None:
        if n < 2:
            raise ValueError(f"need at least 2 obstacle sectors, got {n}")
        self.n = n
        self._same = SameAngles()
        self._index = np.zeros((n, 1), dtype=np.int64)

    def _build(self, angles: np.ndarray) -> None:
        phi = np.asarray(angles, dtype=np.float64)
        order = np.argsort(phi)
        srt = phi[order]
        half = np.minimum(np.diff(srt) / 2.0, MAX_SECTOR_HALF) if srt.size > 1 else np.zeros(0)
        below = np.concatenate(([half[0] if half.size else MAX_SECTOR_HALF], half))
        above = np.concatenate((half, [half[-1] if half.size else MAX_SECTOR_HALF]))
        lo_s, hi_s = srt - below, srt + above
        edges = np.linspace(-math.pi / 2, math.pi / 2, self.n + 1)
        members: list[list[int]] = []
        for j in range(self.n):
            hit = (hi_s > edges[j]) & (lo_s < edges[j + 1]) & (np.abs(srt) <= FRONT_LIMIT)
            members.append([int(order[i]) for i in np.flatnonzero(hit)])
        k = max(1, max(len(m) for m in members))
        index = np.full((self.n, k), phi.size, dtype=np.int64)  # phi.size: the padding (inf)
        for j, m in enumerate(members):
            index[j, : len(m)] = m
        self._index = index

    def __call__(self, ranges: np.ndarray, angles: np.ndarray) -> np.ndarray:
        """``ranges`` (N,) (m) along ``angles`` (N,) -> the nearest reading per sector, (n,)."""
        if not self._same(angles):
            self._build(angles)
            self._same.remember(angles)
        return kernels.sector_min(ranges, self._index)


class CoordinationModule:
    """OA + TS + the CM (OD, TA, TD) + the output neuron: the paper's whole controller.

    Parameters (defaults chosen by measurement, docs/CONTROLLER.md):

    - ``vigilance``: a learning event adds a neuron when the best match is below it;
    - ``rate``: how far the winning prototype moves toward the input (alpha);
    - ``weight_rate``: how far the winner's value moves toward the event's target (eta);
    - ``v0``: how far a new neuron's value starts from the network's current output toward the
      target (1: at the target);
    - ``bias``: the output neuron's equal starting weight ``b`` of both behaviours;
    - ``history``/``credit_decay``: at a collision, learn from the last H fields, the h-th back
      with credit ``credit_decay**h``;
    - ``capture_history``/``capture_decay``: the same at a capture (the approach to a target is
      longer than the last moments before a collision, and TS has earned credit along it);
    - ``similarity`` (OD) / ``target_similarity`` (TA, TD), ``od_width``/``ta_width``/
      ``td_width``, ``od_spread``/``ta_spread``/``td_spread``, ``tnorm``, ``snorm``,
      ``background``, ``od_update``: the fuzzy neurons (``controller.networks``);
    - ``od_sensors``: OD reads the scan resampled to this many sectors over the front
      (:class:`SectorPool`; the paper's 50 obstacle sensors), or the raw beams with 0;
    - ``extinction``: the step, relative to the event's own, at which the *opposite* event
      teaches a network that its recent inputs were harmless (OD at a capture or monotony) or
      that seeking there did not pay (TA/TD at a collision); 0 turns it off;
    - ``decay``: every learning event moves all values toward 0 by this fraction;
    - ``prune_below``: max/probsum networks drop neurons of lower value;
    - ``monotony_steps``: after this many decisions with neither collision nor capture the
      module fires a "monotony" event (0: never): TA/TD learn the current target fields as at a
      capture, OD learns the current landscape as harmless (``extinction``), so a robot that OA
      keeps circling learns to let TS pull harder;
    - ``contact_learning``: while the SIP reports a stall (still in contact after a
      collision), OD learns the current landscape as dangerous every cycle;
    - ``monotony_extinction``: how monotony teaches OD that the current landscape is harmless:
      ``"firing"`` weakens the neuron that sets ``y_OD`` (:meth:`FuzzyNetwork.extinguish`),
      ``"match"`` learns it like any event (adapts the best match if it is at least
      ``vigilance``, which an OR neuron's partial match never is);
    - ``oa_hold``: OA's last turn is held for up to this many cycles while OA proposes no turn
      (nothing in reach, or "straight on" beside an obstacle), so an obstacle a sparse ranger
      sees only every other cycle is still turned away from (0: off, the innate OA as is);
    - ``near_miss``: a virtual bumper (m): when the nearest obstacle in the body's path (OA's
      corridor) comes within this distance of the body, OD learns the approach as at a
      collision -- OD only, TA/TD keep their values and the monotony clock runs on -- once per
      approach (it re-arms when the gap opens past NEAR_MISS_REARM times the distance); 0: off,
      OD learns at real collisions only (the paper);
    - ``od_mirror``: OD learns every dangerous landscape (collision, near miss, contact) also
      mirrored left-right: the robot and its rangers are symmetric, so a corner that was
      dangerous on the left is as dangerous on the right (:meth:`_danger`; the pooled sectors
      are symmetric, raw beams only if their angles are); False: as met only (versions 1-3);
    - ``tie_break``: when the output neuron's two weights are equal -- nothing OD, TA or TD
      has learned applies, as in an untrained module -- and OA and TS turn opposite ways, their
      mean is straight on, into what OA turns from: ``"oa"`` takes OA's turn then
      (:func:`controller.innate.oa_on_tie`), ``"mean"`` the weighted mean as always (the
      paper's output neuron, versions 1-3);
    - ``contact_reflex``: while the SIP reports a stall (in contact) OA alone steers -- it
      turns away from what the robot is pressed against -- whatever the weights say; False:
      the weighted mean also in contact (versions 1-3), where OA and TS pulling opposite ways
      with near-equal weights can hold a frozen module against a wall for good;
    - ``behind_yield`` (degrees, 90-180): with the target more than this far behind, TS's turn
      goes OA's way when the two turn opposite ways (:func:`controller.innate.ts_yield_behind`):
      either turn brings such a target ahead, and the mean of opposite turns is straight on,
      into what OA turns from -- after a capture in a corner, say, with the next target behind;
      180: never (versions 1-4);
    - ``behind_yield_cycles``: TS yields on at most this many cycles per target (the budget
      comes back with each capture and each ``reset``): enough for a turnaround (180 deg at a
      Pioneer's 1 rad/s is about 31 cycles), not for good -- a TS that always yields lets OA's
      side circle a frozen robot in a pocket; 0: never yields;
    - ``turn_guard_cycles``: the turn guard (:meth:`_turn_guard`): with a sparse ranger the
      output turns no further toward a side than OA does while that side's turning disk holds
      a reading -- a side sonar sees a bar whose end lies between the front sonars, where TS's
      turn would sweep the body -- on at most this many cycles per target (the budget comes
      back with each capture and each ``reset``), so a target beside a wall is not refused
      for good; 0: off (versions 1-5);
    - ``turn_guard_gap`` (degrees): the guard acts only for rangers whose widest gap between
      neighbouring beams ahead exceeds this (the 7 sonars: 60; the laser: 0.5, where OA sees
      everything the turn would sweep); 0: every ranger;
    - ``oa_arc_sides``: OA also chooses its side by the arc test
      (:meth:`ObstacleAvoidance.arc_clearance`: how far the body could turn along its real arc
      each way before it touches a reading); False: by the turning disk alone (versions 1-6,
      and version 7's default until 2026-12-18);
    - ``oa_arc_short`` (degrees, 0-180): a committed OA leaves a side whose arc touches a
      reading before this much turn for one that clears ARC_SWITCH (40 deg) more -- OA's
      ``arc_short`` (:data:`~controller.innate.ARC_SHORT_DEG`); 0: never;
    - ``oa_reversal``: a committed OA keeps a short side rather than leave it for one whose
      arc, followed from the reversal the robot must first make, clears less than its own
      followed from the turn it is making -- OA's ``reversal`` (step 6 of
      :class:`~controller.innate.ObstacleAvoidance`); False: the arc test alone (versions
      1-10);
    - ``oa_reflex`` (m): while OD is silent (``y_OD`` below REFLEX_SILENT: nothing it has
      learned matches the landscape) and OA's corridor is blocked nearer than this, OA alone
      steers -- a module that has learned no danger here defers to the innate reflex rather
      than to what TA/TD learned of seeking, which an untrained OD's weight cannot outvote;
      once OD has learned the landscape its output decides again; 0: off (versions 1-8);
    - ``oa_memory`` (cycles): OA's scan memory (:class:`~controller.innate.ScanMemory`): what
      a sparse ranger saw in the path over the last cycles is folded into the scan that OA,
      the fields and so OD read; 0: off (versions 1-7);
    - ``output``/``contrast``: the output neuron's form (OUTPUTS: ``"switch"``, the default
      since version 12, or one of the weighted means) and an exponent on both weights of a
      weighted form (1: the plain weighted mean);
    - ``capacity``: neurons per network at most;
    - ``speed``, ``reach``, ``d_max``, ``n_direction``, ``n_distance``: shared with the innate
      modules and ``controller.fields``;
    - ``seek``: what proposes the seeking turn: ``"target"``, TS on the target's bearing (the
      paper's, versions 1-11), or ``"gap"``, :class:`~controller.gap.GapSeeking`'s open heading
      nearest the target (TA and TD still read the target itself);
    - ``limiter``: :class:`~controller.limiter.SpeedLimiter` caps the speed by OA's free
      distance; False: the constant ``speed`` (versions 1-11);
    - ``switch_distance``, ``switch_span`` (m): the ``"switch"`` output neuron (:meth:`_switch`):
      OA alone while the nearest reading ahead is nearer than ``switch_distance + switch_span
      y_OD``, the seeking behaviour alone beyond, so OD's learned risk widens OA's zone (TA and
      TD learn, but do not steer, under it); moot for the weighted forms.

    The learned state: ``od``, ``ta``, ``td`` (their ``prototypes``, ``weights``, ``wins``) and
    the counters ``collisions``, ``captures``, ``monotonies``, ``contacts``, ``near_misses``,
    ``decisions``.
    ``learning`` False freezes it (the module acts; ``learn`` and the internal events do
    nothing).
    """

    name = "CM"

    def __init__(
        self,
        vigilance: float = 0.9,
        rate: float = 0.2,
        weight_rate: float = 0.3,
        v0: float = 1.0,
        bias: float = 0.05,
        history: int = 10,
        credit_decay: float = 1.0,
        capture_history: int = 10,
        capture_decay: float = 0.85,
        similarity: str = "or_min",
        target_similarity: str = "dice",
        od_width: float = 1.0,
        od_sensors: int = N_SENSORS,
        od_spread: float = 0.0,
        ta_width: float = 1.0,
        td_width: float = 1.0,
        ta_spread: float = 3.0,
        td_spread: float = 3.0,
        tnorm: str = "product",
        snorm: str = "max",
        background: float = 0.1,
        od_update: str = "move",
        extinction: float = 0.3,
        decay: float = 0.0,
        prune_below: float = 0.05,
        monotony_steps: int = 40,
        contact_learning: bool = True,
        oa_hold: int = 10,
        monotony_extinction: str = "firing",
        near_miss: float = 0.0,
        od_mirror: bool = True,
        tie_break: str = "oa",
        contact_reflex: bool = True,
        behind_yield: float = 150.0,
        behind_yield_cycles: int = 30,
        turn_guard_cycles: int = 1000,
        turn_guard_gap: float = 5.0,
        oa_arc_sides: bool = True,
        oa_arc_short: float = ARC_SHORT_DEG,
        oa_reversal: bool = True,
        oa_memory: int = MEMORY_CYCLES,
        oa_reflex: float = 0.0,
        output: str = "switch",
        contrast: float = 4.0,
        capacity: int = 200,
        speed: float = DEFAULT_SPEED,
        reach: float = DEFAULT_REACH,
        d_max: float = DEFAULT_D_MAX,
        n_direction: int = N_SENSORS,
        n_distance: int = N_SENSORS,
        seek: str = "gap",
        limiter: bool = True,
        switch_distance: float = 0.45,
        switch_span: float = 0.5,
    ) -> None:
        if not switch_distance >= 0.0 or not switch_span >= 0.0:
            raise ValueError("switch_distance and switch_span must be >= 0 m")
        if seek not in SEEKS:
            raise ValueError(f"seek must be one of {SEEKS}, got {seek!r}")
        if output not in OUTPUTS:
            raise ValueError(f"output must be one of {OUTPUTS}, got {output!r}")
        if history < 1 or capture_history < 1:
            raise ValueError("history and capture_history must be >= 1")
        for key, val in (
            ("credit_decay", credit_decay),
            ("capture_decay", capture_decay),
            ("extinction", extinction),
        ):
            if not 0.0 <= val <= 1.0:
                raise ValueError(f"{key} must be in [0, 1], got {val!r}")
        if not 0.0 <= decay < 1.0:
            raise ValueError(f"decay must be in [0, 1), got {decay!r}")
        if bias < 0.0 or not math.isfinite(bias):
            raise ValueError(f"bias must be >= 0, got {bias!r}")
        if contrast <= 0.0 or not math.isfinite(contrast):
            raise ValueError(f"contrast must be > 0, got {contrast!r}")
        if monotony_steps < 0:
            raise ValueError(f"monotony_steps must be >= 0, got {monotony_steps!r}")
        if oa_hold < 0:
            raise ValueError(f"oa_hold must be >= 0, got {oa_hold!r}")
        if near_miss < 0.0 or not math.isfinite(near_miss):
            raise ValueError(f"near_miss must be >= 0 (m), got {near_miss!r}")
        if not 90.0 <= behind_yield <= NO_BEHIND_YIELD:
            raise ValueError(
                f"behind_yield must be in [90, {NO_BEHIND_YIELD:g}] degrees, got {behind_yield!r}"
            )
        if behind_yield_cycles < 0:
            raise ValueError(f"behind_yield_cycles must be >= 0, got {behind_yield_cycles!r}")
        if turn_guard_cycles < 0:
            raise ValueError(f"turn_guard_cycles must be >= 0, got {turn_guard_cycles!r}")
        if not 0.0 <= turn_guard_gap <= 180.0:
            raise ValueError(f"turn_guard_gap must be in [0, 180] degrees, got {turn_guard_gap!r}")
        if tie_break not in TIE_BREAKS:
            raise ValueError(f"tie_break must be one of {TIE_BREAKS}, got {tie_break!r}")
        if monotony_extinction not in MONOTONY_EXTINCTIONS:
            raise ValueError(
                f"monotony_extinction must be one of {MONOTONY_EXTINCTIONS}, "
                f"got {monotony_extinction!r}"
            )
        self.vigilance = float(vigilance)
        self.rate = float(rate)
        self.weight_rate = float(weight_rate)
        self.v0 = float(v0)
        self.bias = float(bias)
        self.history = int(history)
        self.credit_decay = float(credit_decay)
        self.capture_history = int(capture_history)
        self.capture_decay = float(capture_decay)
        self.similarity = similarity
        self.target_similarity = target_similarity
        self.od_width = float(od_width)
        self.od_sensors = int(od_sensors)
        self.od_spread = float(od_spread)
        self.ta_width = float(ta_width)
        self.td_width = float(td_width)
        self.ta_spread = float(ta_spread)
        self.td_spread = float(td_spread)
        self.tnorm = tnorm
        self.snorm = snorm
        self.background = float(background)
        self.od_update = od_update
        self.extinction = float(extinction)
        self.decay = float(decay)
        self.prune_below = float(prune_below)
        self.monotony_steps = int(monotony_steps)
        self.contact_learning = bool(contact_learning)
        self.oa_hold = int(oa_hold)
        self.monotony_extinction = monotony_extinction
        self.near_miss = float(near_miss)
        self.od_mirror = bool(od_mirror)
        self.tie_break = tie_break
        self.contact_reflex = bool(contact_reflex)
        self.behind_yield = float(behind_yield)
        self.behind_yield_cycles = int(behind_yield_cycles)
        self.turn_guard_cycles = int(turn_guard_cycles)
        self.turn_guard_gap = float(turn_guard_gap)
        self._guard_gap = math.radians(self.turn_guard_gap)
        self.oa_arc_sides = bool(oa_arc_sides)
        if not 0.0 <= oa_arc_short <= 180.0:
            raise ValueError(f"oa_arc_short must be in [0, 180] deg, got {oa_arc_short!r}")
        self.oa_arc_short = float(oa_arc_short)
        self.oa_reversal = bool(oa_reversal)
        if oa_memory < 0:
            raise ValueError(f"oa_memory must be >= 0 cycles, got {oa_memory!r}")
        self.oa_memory = int(oa_memory)
        if not oa_reflex >= 0.0:
            raise ValueError(f"oa_reflex must be >= 0 m, got {oa_reflex!r}")
        self.oa_reflex = float(oa_reflex)
        self.output = output
        self.contrast = float(contrast)
        self.capacity = int(capacity)
        self.speed = float(speed)
        self.reach = float(reach)
        self.d_max = float(d_max)
        self.n_direction = int(n_direction)
        self.n_distance = int(n_distance)
        self.seek = seek
        self.limiter = bool(limiter)
        self.switch_distance = float(switch_distance)
        self.switch_span = float(switch_span)

        common: dict[str, Any] = {
            "vigilance": vigilance,
            "rate": rate,
            "weight_rate": weight_rate,
            "v0": v0,
            "tnorm": tnorm,
            "snorm": snorm,
            "capacity": capacity,
            "prune_below": prune_below,
            "background": background,
        }
        self._pool = SectorPool(self.od_sensors) if self.od_sensors else None
        #: whether OD's field has a left-right mirror (the pool's sectors are symmetric)
        self._mirrorable = self._pool is not None
        self._raw_angles: np.ndarray | None = None
        self.od = FuzzyNetwork(
            "OD",
            self.od_sensors or None,
            width=od_width,
            similarity=similarity,
            spread=od_spread,
            update=od_update,
            **common,
        )
        self.ta = FuzzyNetwork(
            "TA",
            n_direction,
            width=ta_width,
            similarity=target_similarity,
            spread=ta_spread,
            circular=True,
            **common,
        )
        self.td = FuzzyNetwork(
            "TD",
            n_distance,
            width=td_width,
            similarity=target_similarity,
            spread=td_spread,
            **common,
        )
        self.oa = innate_oa(
            speed,
            self.oa_arc_sides,
            self.oa_memory,
            self.oa_arc_short,
            reach=reach,
            reversal=self.oa_reversal,
        )
        self.ts = TargetSeeking(speed=speed, n_direction=n_direction)
        self.gap = GapSeeking(speed=speed) if seek == "gap" else None
        self._limiter = SpeedLimiter() if self.limiter else None
        self._credits = [self.credit_decay**h for h in range(self.history)]
        self._capture_credits = [self.capture_decay**h for h in range(self.capture_history)]
        self._ring_size = max(self.history, self.capture_history)
        #: True: learn at events; False: frozen (act only).
        self.learning = True
        # learned counters
        self.collisions = 0
        self.captures = 0
        self.monotonies = 0
        self.contacts = 0
        self.near_misses = 0
        self.decisions = 0
        self._ring_o = np.zeros((0, 0))
        self.reset()

    # ------------------------------------------------------------ contract

    def reset(self) -> None:
        """Forget the per-run transient state: the field history ring and the last outputs."""
        self.oa.reset()
        self.ts.reset()
        if self.gap is not None:
            self.gap.reset()
        r = self._ring_size
        self._ring_a = np.zeros((r, self.n_direction))
        self._ring_b = np.zeros((r, self.n_distance))
        if self._ring_o.shape[0] != r:
            self._ring_o = np.zeros((r, 0))
        self._ring_n = 0  # entries filled (at most r)
        self._ring_i = 0  # next slot
        self._quiet = 0  # decisions since the last event (for monotony)
        self._held: Proposal | None = None  # OA's last turn (oa_hold)
        self._held_age = 0  # cycles it has been held
        self._yields_left = self.behind_yield_cycles  # TS's yields left for this target
        self._guards_left = self.turn_guard_cycles  # turn-guard cycles left for this target
        self.turn_guards = 0  # cycles the turn guard changed the output since reset()
        self._near_armed = True  # a near miss may fire (re-armed once the path is clear)
        self._last: dict[str, float] = {
            "y_OD": 0.0,
            "y_TA": 0.0,
            "y_TD": 0.0,
            "w_OA": 0.0,
            "w_TS": 0.0,
            "dhead": 0.0,
            "dhead_oa": 0.0,
            "dhead_ts": 0.0,
        }

    def step(self, obs: Observation) -> Action:
        """One decision: propose (OA, TS) -> weigh (CM) -> resolve (output neuron)."""
        obs = self.oa.perceive(obs)  # the scan memory: what OA and OD's field read
        o, a, b = self.fields(obs)
        p_oa = self._hold(self.oa.propose(obs))
        # TS reads the direction field TA reads: computed once when their widths agree
        ts = self.ts
        if self.gap is not None:
            p_ts = self.gap.propose(obs)
        elif ts.n_direction == self.n_direction:
            p_ts = ts.propose_field(a)
        else:
            p_ts = ts.propose(obs)
        if obs.capture:
            self._yields_left = self.behind_yield_cycles
            self._guards_left = self.turn_guard_cycles
        if self.behind_yield < NO_BEHIND_YIELD and self._yields_left > 0:
            yielded = ts_yield_behind(p_oa, p_ts, obs.target_bearing, self.behind_yield)
            if yielded is not p_ts:
                self._yields_left -= 1
                p_ts = yielded
        self._remember(o, a, b)
        if self.near_miss and self.learning:
            self._near_miss_check(obs)
        y_od, y_ta, y_td = self.od.output(o), self.ta.output(a), self.td.output(b)
        if self.output == "switch":
            w_oa, w_ts = self._switch(obs, y_od, y_ta * y_td)
        else:
            w_oa, w_ts = self.weigh(y_od, y_ta, y_td)
        dhead = resolve((p_oa, p_ts), (w_oa, w_ts))
        if self.tie_break == "oa":
            dhead = oa_on_tie(p_oa, p_ts, w_oa, w_ts, dhead)
        if self._guards_left > 0:
            dhead = self._turn_guard(p_oa, dhead)
        if self.contact_reflex and obs.stall and p_oa.strength > 0.0:
            dhead = p_oa.dhead  # pressed against something: OA alone turns away
        reflex = self.oa_reflex > 0.0 and self.oa.last_free < self.oa_reflex
        if reflex and y_od < REFLEX_SILENT and p_oa.strength > 0.0:
            dhead = p_oa.dhead  # the path closes where OD knows nothing: OA's reflex
        self.decisions += 1
        self._quiet += 1
        if self.learning:
            if obs.stall and self.contact_learning:
                # still pressed against what it hit: the collision sensor is still on
                self.contacts += 1
                self._danger([o], [1.0])
            if self.monotony_steps and self._quiet >= self.monotony_steps:
                self.learn("monotony")
        info = self._info(y_od, y_ta, y_td, w_oa, w_ts, p_oa, p_ts, dhead)
        vel = self.speed
        if self._limiter is not None:
            vel = self._limiter(vel, self.oa.last_free, obs.stall)
        return Action(dhead=dhead, vel=vel, info=info)

    def learn(self, event: str, obs: Observation | None = None) -> None:
        """Reinforce at ``event`` (one of EVENTS); nothing if frozen.

        "collision" and "capture" come from the client; "monotony" and "near_miss" the module
        fires itself (``monotony_steps``, ``near_miss``), and a near miss teaches OD only.

        Uses the ring of the fields of the last decisions (the inputs just before the event);
        only if no decision has been made yet does it fall back on ``obs``'s own fields.
        """
        if event not in EVENTS:
            raise ValueError(f"unknown event {event!r}; known: {', '.join(EVENTS)}")
        if event != "near_miss":  # a near miss is neither collision nor capture (monotony)
            self._quiet = 0
        if not self.learning:
            return
        if self.decay:
            for net in (self.od, self.ta, self.td):
                net.decay(1.0 - self.decay)
        ext = self.extinction
        if event in ("collision", "near_miss"):
            o, a, b = self._recent(self.history, obs)
            c = self._credits[: len(o)]
            self._danger(o, c)
            if event == "near_miss":
                # OD only: the approach was risky; whether seeking there pays is for a real
                # collision or a capture to say (TA/TD extinction here loses targets by walls)
                self.near_misses += 1
                return
            self.collisions += 1
            if ext:
                self.ta.reinforce(a, c, 0.0, ext)
                self.td.reinforce(b, c, 0.0, ext)
        elif event == "capture":
            self.captures += 1
            o, a, b = self._recent(self.capture_history, obs)
            c = self._capture_credits[: len(o)]
            self.ta.reinforce(a, c, 1.0)
            self.td.reinforce(b, c, 1.0)
            if ext:
                self.od.reinforce(o, c, 0.0, ext)
        else:
            self.monotonies += 1
            o, a, b = self._recent(1, obs)
            self.ta.reinforce(a, [1.0] * len(a), 1.0)
            self.td.reinforce(b, [1.0] * len(b), 1.0)
            if ext and self.monotony_extinction == "firing":
                for x in o:
                    self.od.extinguish(x, ext)
            elif ext:
                self.od.reinforce(o, [1.0] * len(o), 0.0, ext)

    def introspect(self) -> dict[str, float]:
        """Neuron counts, the last y_OD/y_TA/y_TD and w_OA/w_TS, and the event counters."""
        return {**self._last, **self._counts()}

    # ------------------------------------------------------------ the three stages

    def fields(self, obs: Observation) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The three sensor fields the networks read: obstacle, target direction, distance."""
        ranges = obs.ranges
        if self._pool is not None:
            ranges = self._pool(ranges, np.asarray(obs.angles))
        elif obs.angles is not self._raw_angles:  # raw beams: mirrorable iff symmetric
            ang = np.asarray(obs.angles, dtype=np.float64)
            self._mirrorable = bool(np.allclose(ang, -ang[::-1], atol=1e-9))
            self._raw_angles = obs.angles
        o = obstacle_field(ranges, obs.max_range, self.reach)
        a = target_direction_field(obs.target_bearing, self.n_direction)
        b = target_distance_field(obs.target_distance, self.n_distance, self.d_max)
        return o, a, b

    def weigh(self, y_od: float, y_ta: float, y_td: float) -> tuple[float, float]:
        """The output neuron's weights (w_OA, w_TS) from the CM outputs; ``s = y_TA y_TD``.

        - ``"additive"`` (CONTROLLER.md): ``w_OA = b + y_OD``, ``w_TS = b + s``;
        - ``"gated_oa"``: ``w_OA = b + y_OD (1 - s)``, ``w_TS = b + s``: where seeking has paid
          off, the obstacle evidence counts less (targets close to obstacles);
        - ``"gated_ts"``: ``w_OA = b + y_OD``, ``w_TS = b + s (1 - y_OD)``: collision risk
          inhibits seeking (OD over TA/TD);

        then both raised to ``contrast``. Either way OA's weight counts only when OA has an
        obstacle within reach (its proposal strength): "w_OA = 0 with nothing in range".
        """
        s = y_ta * y_td
        if self.output == "additive":
            w_oa, w_ts = self.bias + y_od, self.bias + s
        elif self.output == "gated_oa":
            w_oa, w_ts = self.bias + y_od * (1.0 - s), self.bias + s
        else:
            w_oa, w_ts = self.bias + y_od, self.bias + s * (1.0 - y_od)
        if self.contrast != 1.0:
            w_oa, w_ts = w_oa**self.contrast, w_ts**self.contrast
        return w_oa, w_ts

    def _switch(self, obs: Observation, y_od: float, s: float) -> tuple[float, float]:
        """The ``"switch"`` output neuron: OA alone, (1, 0), while the nearest reading ahead
        (|angle| <= 90 deg; 0 in contact) is nearer than ``switch_distance + switch_span
        y_OD``, else the seeking behaviour alone, (0, 1): a learned danger widens the zone
        in which OA alone steers."""
        if obs.stall:
            return 1.0, 0.0
        d = np.asarray(obs.ranges, dtype=np.float64)
        front = np.abs(np.asarray(obs.angles)) <= FRONT_LIMIT
        seen = front & np.isfinite(d) & (d < obs.max_range)
        f = float(d[seen].min()) if seen.any() else math.inf
        return (1.0, 0.0) if f < self.switch_distance + self.switch_span * y_od else (0.0, 1.0)

    def _turn_guard(self, p_oa: Proposal, dhead: float) -> float:
        """``dhead``, or OA's turn where a sparse ranger makes ``dhead`` a turn into a reading.

        With beams more than ``turn_guard_gap`` apart (the sonars, not the laser) the output may
        not turn further toward a side than OA does when that side's turning disk (OA's own
        test, without its margin) holds a reading: what a side sonar sees may reach into the
        gap the front sonars do not cover. Spends one of the target's ``turn_guard_cycles``.
        """
        if dhead == 0.0 or p_oa.strength <= 0.0 or self.oa.beam_gap <= self._guard_gap:
            return dhead
        left, right = self.oa.turnable()
        if left if dhead > 0.0 else right:
            return dhead
        if p_oa.dhead * dhead < 0.0 or abs(dhead) > abs(p_oa.dhead):
            self._guards_left -= 1
            self.turn_guards += 1
            return p_oa.dhead
        return dhead

    def _hold(self, p: Proposal) -> Proposal:
        """OA's proposal, or its last turn while it proposes none (``oa_hold`` cycles at most).

        A turn (strength > 0, dhead != 0) is remembered; while OA then has no opinion or only
        "straight on", the remembered turn stands in for it, up to ``oa_hold`` cycles after the
        last real one. With 7 single-ray sonars a corner flickers in and out of a ray from one
        cycle to the next as the robot turns; without the hold OA falls silent every other
        cycle and TS turns the robot back into it (docs/CONTROLLER.md, "oa_hold").
        """
        if not self.oa_hold:
            return p
        if p.strength > 0.0 and p.dhead != 0.0:
            self._held, self._held_age = p, 0
            return p
        if self._held is None:
            return p
        self._held_age += 1
        if self._held_age > self.oa_hold:
            self._held = None
            return p
        return self._held

    def _danger(self, xs: list[np.ndarray], credits: list[float]) -> None:
        """OD learns landscapes ``xs`` as dangerous (value 1), and their mirror images too.

        With ``od_mirror`` (and a field that has one: the pooled sectors, or raw beams whose
        angles are symmetric about straight ahead) each input's left-right mirror, the field
        reversed, is learned after the inputs with the same credit: one collision on a left
        corner teaches the right one as well, instead of waiting for a second one there.
        """
        if self.od_mirror and self._mirrorable:
            xs = xs + [x[::-1].copy() for x in xs]
            credits = list(credits) + list(credits)
        self.od.reinforce(xs, credits, 1.0)

    def _near_miss_check(self, obs: Observation) -> None:
        """Fire a "near_miss" when the path ahead closes to within ``near_miss`` of the body.

        The path is OA's corridor (its free distance, the nearest obstacle ahead inside the
        body's width); the gap is that distance less the body radius. One event per approach:
        it re-arms once the gap opens past ``NEAR_MISS_REARM`` times the distance. A contact is
        a collision, not a near miss (the client reports it).
        """
        if obs.stall:
            self._near_armed = False
            return
        gap = self.oa.last_free - self.oa.robot_radius
        if gap >= NEAR_MISS_REARM * self.near_miss:
            self._near_armed = True
        elif self._near_armed and gap < self.near_miss:
            self._near_armed = False
            self.learn("near_miss")

    # ------------------------------------------------------------ the ring

    def _remember(self, o: np.ndarray, a: np.ndarray, b: np.ndarray) -> None:
        """Store this decision's fields in the ring (fixed-size arrays, no allocation)."""
        if self._ring_o.shape[1] != o.shape[0]:
            self._ring_o = np.zeros((self._ring_size, o.shape[0]))
            self._ring_n = 0
        i = self._ring_i
        self._ring_o[i] = o
        self._ring_a[i] = a
        self._ring_b[i] = b
        self._ring_i = (i + 1) % self._ring_size
        self._ring_n = min(self._ring_n + 1, self._ring_size)

    def _recent(
        self, k: int, obs: Observation | None
    ) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
        """The last ``k`` decisions' fields, most recent first; ``obs``'s if the ring is empty."""
        n = min(k, self._ring_n)
        if n == 0:
            if obs is None:
                return [], [], []
            o, a, b = self.fields(obs)
            return [o], [a], [b]
        idx = [(self._ring_i - 1 - h) % self._ring_size for h in range(n)]
        return (
            [self._ring_o[i] for i in idx],
            [self._ring_a[i] for i in idx],
            [self._ring_b[i] for i in idx],
        )

    # ------------------------------------------------------------ introspection

    def _counts(self) -> dict[str, float]:
        return {
            "n_OD": float(self.od.size),
            "n_TA": float(self.ta.size),
            "n_TD": float(self.td.size),
            "collisions_learned": float(self.collisions),
            "captures_learned": float(self.captures),
            "monotonies": float(self.monotonies),
            "contacts": float(self.contacts),
            "near_misses": float(self.near_misses),
            "learning": float(self.learning),
        }

    def _info(
        self,
        y_od: float,
        y_ta: float,
        y_td: float,
        w_oa: float,
        w_ts: float,
        p_oa: Proposal,
        p_ts: Proposal,
        dhead: float,
    ) -> dict[str, float]:
        info = {
            "y_OD": y_od,
            "y_TA": y_ta,
            "y_TD": y_td,
            "w_OA": w_oa * p_oa.strength,
            "w_TS": w_ts * p_ts.strength,
            "dhead": dhead,
            "dhead_oa": p_oa.dhead,
            "dhead_ts": p_ts.dhead,
            "n_OD": float(self.od.size),
            "n_TA": float(self.ta.size),
            "n_TD": float(self.td.size),
        }
        self._last = info
        return info

    # ------------------------------------------------------------ persistence

    def params(self) -> dict[str, Any]:
        """The hyper-parameters, exactly as given to the constructor."""
        return {k: getattr(self, k) for k in PARAM_NAMES}

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the whole state to ``path`` atomically (``controller.state``)."""
        from .state import save_controller

        save_controller(self, path)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> CoordinationModule:
        """A module restored bit-exactly from ``path``; StateError if the file is unusable."""
        from .state import StateError, load_controller

        ctl = load_controller(path)
        if not isinstance(ctl, cls):
            raise StateError(
                f"{os.fspath(path)}: holds a {type(ctl).__name__}, not a {cls.__name__}"
            )
        return ctl

    def fill_random(self, neurons: int, rng: np.random.Generator, n_obstacle: int = 361) -> None:
        """Fill each network with ``neurons`` random neurons (timing runs only)."""
        for net, width in (
            (self.od, self.od.n_inputs or n_obstacle),
            (self.ta, self.n_direction),
            (self.td, self.n_distance),
        ):
            net.load(
                rng.random((neurons, width)),
                rng.random(neurons),
                np.ones(neurons, dtype=np.int64),
            )


#: The constructor's parameters, in order: what a saved state records and checks.
PARAM_NAMES = (
    "vigilance",
    "rate",
    "weight_rate",
    "v0",
    "bias",
    "history",
    "credit_decay",
    "capture_history",
    "capture_decay",
    "similarity",
    "target_similarity",
    "od_width",
    "od_sensors",
    "od_spread",
    "ta_width",
    "td_width",
    "ta_spread",
    "td_spread",
    "tnorm",
    "snorm",
    "background",
    "od_update",
    "extinction",
    "decay",
    "prune_below",
    "monotony_steps",
    "contact_learning",
    "oa_hold",
    "monotony_extinction",
    "near_miss",
    "od_mirror",
    "tie_break",
    "contact_reflex",
    "behind_yield",
    "behind_yield_cycles",
    "turn_guard_cycles",
    "turn_guard_gap",
    "oa_arc_sides",
    "oa_arc_short",
    "oa_reversal",
    "oa_memory",
    "oa_reflex",
    "output",
    "contrast",
    "capacity",
    "speed",
    "reach",
    "d_max",
    "n_direction",
    "n_distance",
    "seek",
    "limiter",
    "switch_distance",
    "switch_span",
)
