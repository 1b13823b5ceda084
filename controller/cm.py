"""The coordination module (CM): learns, at collisions and captures, how to weigh OA against TS.

Calvo & Romero (section III.B, Fig. 2): three neuro-fuzzy networks read three sensor fields --
OD the obstacle distances (it "learns to associate obstacle landscape classes to their
respective collision risk degrees", at every collision), TA the target direction and TD the
target distance (both at every capture) -- and their outputs set the weights of the output
neuron, which combines the innate behaviours. The robot "initially does not have ability to
balance them" and "learns, adopting a reinforcement strategy" (section VII).

The code keeps ARIA's three stages visibly apart (STYLE.md):

1. *propose*: the innate OA and TS (``controller.oa``, ``controller.ts``) each propose a heading
   change with a strength (OA's is 0 with nothing within reach);
2. *weigh*: the networks map the current fields to ``y_OD`` (collision risk), ``y_TA`` and
   ``y_TD`` (how much seeking has paid off for such a target) and the output neuron's weights
   ``w_OA``, ``w_TS`` (:meth:`CoordinationModule.weigh`, forms in OUTPUTS);
3. *resolve*: :func:`controller.proposal.resolve` mixes the proposals with those weights.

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
from collections.abc import Iterable
from typing import Any, ClassVar, cast

import numpy as np

from . import kernels
from .base import DEFAULT_SPEED, Action, Observation, SameAngles
from .fields import (
    DEFAULT_REACH,
    obstacle_field,
    target_direction_field,
    target_distance_field,
)
from .networks import FuzzyNetwork
from .oa import ObstacleAvoidance
from .oa_geometry import FRONT_LIMIT, MAX_SECTOR_HALF
from .parts import (
    Credit,
    Fields,
    Gap,
    Learner,
    Limiter,
    Monotony,
    Neurons,
    OAOption,
    Output,
    Override,
    Part,
    PartSpec,
    ProposalPart,
    TurnGuard,
    Weighted,
    build,
    flat,
)
from .parts.base import _count
from .proposal import Proposal, resolve
from .ts import TargetSeeking

#: The events every module learns at; its parts add theirs ("monotony", "near_miss").
BASE_EVENTS = ("collision", "capture")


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
    """OA + TS + the CM (OD, TA, TD) + the output neuron, with a short list of parts.

    ``parts``: the parts (``controller.parts``: names, Part objects or ``{name: {param:
    value}}``; None: :data:`~controller.parts.DEFAULT_PARTS`, today's ``cm``); ``without``:
    names dropped from that list; ``plus``: parts added to it, each replacing the part of its
    name or slot (``plus=["weighted"]``: the weighted output neuron for the switch);
    ``settings``: ``"part.param": value`` for a part in the list
    (``"switch.distance": 0.6``). Each part owns its parameters; a part left out is off.

    The module's own parameters are its learning rule and what the behaviours share:

    - ``vigilance``: a learning event adds a neuron when the best match is below it;
    - ``rate``: how far the winning prototype moves toward the input (alpha);
    - ``weight_rate``: how far the winner's value moves toward the event's target (eta);
    - ``v0``: how far a new neuron's value starts from the network's output toward the target;
    - ``capacity``: neurons per network at most; ``prune_below``: max/probsum networks drop
      neurons of lower value;
    - ``decay``: every learning event moves all values toward 0 by this fraction;
    - ``extinction``: the step, relative to the event's own, at which the *opposite* event
      teaches a network that its recent inputs were harmless (OD at a capture or monotony) or
      that seeking there did not pay (TA/TD at a collision); 0 turns it off;
    - ``speed`` (m/s) and ``reach`` (m): the behaviours' speed and OA's reach, which is also
      the obstacle field's.

    The learned state: ``od``, ``ta``, ``td`` (their ``prototypes``, ``weights``, ``wins``) and
    the counters ``collisions``, ``captures``, ``monotonies``, ``contacts``, ``near_misses``,
    ``decisions``. ``learning`` False freezes it (the module acts; ``learn`` and the parts'
    events do nothing). :meth:`from_flat` builds one from the flat parameters of state formats
    1-12 (``controller.cm_flat``).
    """

    #: what the dashboard plots of :meth:`introspect` (title -> values), and its counts
    telemetry_plots: ClassVar[dict[str, tuple[str, ...]]] = {
        "Module outputs": ("y_OD", "y_TA", "y_TD"),
        "Weights": ("w_OA", "w_TS"),
        "Neurons": ("n_OD", "n_TA", "n_TD"),
    }
    telemetry_counters: ClassVar[tuple[str, ...]] = (
        "n_OD",
        "n_TA",
        "n_TD",
        "collisions_learned",
        "captures_learned",
        "monotonies",
        "contacts",
        "near_misses",
    )

    name = "CM"

    def __init__(
        self,
        parts: Iterable[PartSpec] | str | None = None,
        *,
        without: Iterable[str] = (),
        plus: Iterable[PartSpec] = (),
        vigilance: float = 0.9,
        rate: float = 0.2,
        weight_rate: float = 0.3,
        v0: float = 1.0,
        capacity: int = 200,
        prune_below: float = 0.05,
        decay: float = 0.0,
        extinction: float = 0.3,
        speed: float = DEFAULT_SPEED,
        reach: float = DEFAULT_REACH,
        **settings: Any,
    ) -> None:
        flat_names = [k for k in settings if "." not in k]
        if flat_names:
            from .cm_flat import hint

            raise TypeError(hint(flat_names[0]))
        if not 0.0 <= extinction <= 1.0:
            raise ValueError(f"extinction must be in [0, 1], got {extinction!r}")
        if not 0.0 <= decay < 1.0:
            raise ValueError(f"decay must be in [0, 1), got {decay!r}")
        self.vigilance = float(vigilance)
        self.rate = float(rate)
        self.weight_rate = float(weight_rate)
        self.v0 = float(v0)
        self.capacity = _count("capacity", capacity, 1, 100_000)
        self.prune_below = float(prune_below)
        self.decay = float(decay)
        self.extinction = float(extinction)
        self.speed = float(speed)
        self.reach = float(reach)
        #: the parts, in stage order (``controller.parts``)
        self.parts: tuple[Part, ...] = tuple(build(parts, without, settings, plus))
        by_name = {p.name: p for p in self.parts}
        self._output = cast(Output, next(p for p in self.parts if p.slot == "output"))
        self._credit = cast(Credit, by_name["credit"])
        self._fields = cast(Fields, by_name["fields"])
        self._neurons = cast(Neurons, by_name["neurons"])
        self._proposers = [p for p in self.parts if isinstance(p, ProposalPart)]
        self._overrides = [p for p in self.parts if isinstance(p, Override)]
        self._learners = [p for p in self.parts if isinstance(p, Learner)]
        self._limiters = [p for p in self.parts if isinstance(p, Limiter)]
        self._mirror = "mirror" in by_name
        self._monotony = cast(Monotony | None, by_name.get("monotony"))
        #: the events ``learn`` accepts: the client's two and those the parts fire
        self.events: tuple[str, ...] = BASE_EVENTS + tuple(e for p in self.parts for e in p.events)

        f, n = self._fields, self._neurons
        common: dict[str, Any] = {
            "vigilance": vigilance,
            "rate": rate,
            "weight_rate": weight_rate,
            "v0": v0,
            "tnorm": n.tnorm,
            "snorm": n.snorm,
            "capacity": capacity,
            "prune_below": prune_below,
            "background": n.background,
        }
        self._pool = SectorPool(f.od_sensors) if f.od_sensors else None
        #: whether OD's field has a left-right mirror (the pool's sectors are symmetric)
        self._mirrorable = self._pool is not None
        self._raw_angles: np.ndarray | None = None
        self.od = FuzzyNetwork(
            "OD",
            f.od_sensors or None,
            width=n.od_width,
            similarity=n.similarity,
            spread=n.od_spread,
            update=n.od_update,
            **common,
        )
        self.ta = FuzzyNetwork(
            "TA",
            f.n_direction,
            width=n.ta_width,
            similarity=n.target_similarity,
            spread=n.ta_spread,
            circular=True,
            **common,
        )
        self.td = FuzzyNetwork(
            "TD",
            f.n_distance,
            width=n.td_width,
            similarity=n.target_similarity,
            spread=n.td_spread,
            **common,
        )
        # OA as first built, with the options its parts set
        oa_options: dict[str, Any] = {
            "arc_sides": False,
            "memory_cycles": 0,
            "arc_short": 0.0,
            "reversal": False,
            "contact_turn": False,
        }
        for p in self.parts:
            if isinstance(p, OAOption):
                oa_options.update(p.oa_options())
        self.oa = ObstacleAvoidance(speed=self.speed, reach=self.reach, **oa_options)
        self.ts = TargetSeeking(speed=self.speed, n_direction=f.n_direction)
        gap = by_name.get("gap")
        self.gap = cast(Gap, gap).behaviour(self.speed) if gap is not None else None
        self._credits = self._credit.credits("collision")
        self._capture_credits = self._credit.credits("capture")
        self._ring_size = max(len(self._credits), len(self._capture_credits))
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

    @classmethod
    def from_flat(cls, **flat: Any) -> CoordinationModule:
        """The module the flat parameters of state formats 1-12 describe (``oa_hold=0``,
        ``output="gated_ts"``, ...; any left out at that format's default), deciding as a
        module built with them did (``controller.cm_flat``)."""
        from .cm_flat import from_flat

        return cls(**from_flat(flat))

    @property
    def turn_guards(self) -> int:
        """Cycles the turn guard changed the output since ``reset`` (0 without ``guard``)."""
        return sum(p.turns for p in self.parts if isinstance(p, TurnGuard))

    def part(self, name: str) -> Part | None:
        """The part called ``name``, or None if the module has none."""
        return next((p for p in self.parts if p.name == name), None)

    # ------------------------------------------------------------ contract

    def reset(self) -> None:
        """Forget the per-run transient state: the field ring, the parts' state, the last
        outputs."""
        self.oa.reset()
        self.ts.reset()
        if self.gap is not None:
            self.gap.reset()
        for p in self.parts:
            p.reset()
        r = self._ring_size
        self._ring_a = np.zeros((r, self._fields.n_direction))
        self._ring_b = np.zeros((r, self._fields.n_distance))
        if self._ring_o.shape[0] != r:
            self._ring_o = np.zeros((r, 0))
        self._ring_n = 0  # entries filled (at most r)
        self._ring_i = 0  # next slot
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
        """One decision: propose (OA, seeking) -> weigh (OD, TA, TD) -> resolve -> override."""
        obs = self.oa.perceive(obs)  # the scan memory: what OA and OD's field read
        o, a, b = self.fields(obs)
        p_oa = self.oa.propose(obs)
        # TS reads the direction field TA reads: computed once when their widths agree
        if self.gap is not None:
            p_ts = self.gap.propose(obs)
        elif self.ts.n_direction == self._fields.n_direction:
            p_ts = self.ts.propose_field(a)
        else:
            p_ts = self.ts.propose(obs)
        for proposer in self._proposers:
            p_oa, p_ts = proposer.propose(self, obs, p_oa, p_ts)
        self._remember(o, a, b)
        if self.learning:
            for learner in self._learners:
                learner.sense(self, obs)
        y_od, y_ta, y_td = self.od.output(o), self.ta.output(a), self.td.output(b)
        w_oa, w_ts = self._output.weights(obs, y_od, y_ta, y_td)
        dhead = self._output.settle(p_oa, p_ts, w_oa, w_ts, resolve((p_oa, p_ts), (w_oa, w_ts)))
        for override in self._overrides:
            dhead = override.override(self, obs, p_oa, dhead, y_od)
        self.decisions += 1
        for learner in self._learners:
            learner.tick()
        if self.learning:
            for learner in self._learners:
                learner.after(self, obs, o)
        info = self._info(y_od, y_ta, y_td, w_oa, w_ts, p_oa, p_ts, dhead)
        vel = self.speed
        for limiter in self._limiters:
            vel = limiter.limit(vel, self.oa.last_free, obs.stall)
        return Action(dhead=dhead, vel=vel, info=info)

    def learn(self, event: str, obs: Observation | None = None) -> None:
        """Reinforce at ``event`` (one of :attr:`events`); nothing if frozen.

        "collision" and "capture" come from the client; "monotony" and "near_miss" the parts
        of those names fire, and a near miss teaches OD only.

        Uses the ring of the fields of the last decisions (the inputs just before the event);
        only if no decision has been made yet does it fall back on ``obs``'s own fields.
        """
        if event not in self.events:
            raise ValueError(f"unknown event {event!r}; this module's: {', '.join(self.events)}")
        for learner in self._learners:
            learner.on_event(event)
        if not self.learning:
            return
        if self.decay:
            for net in (self.od, self.ta, self.td):
                net.decay(1.0 - self.decay)
        ext = self.extinction
        if event in ("collision", "near_miss"):
            o, a, b = self._recent(len(self._credits), obs)
            c = self._credits[: len(o)]
            self.danger(o, c)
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
            o, a, b = self._recent(len(self._capture_credits), obs)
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
            firing = self._monotony is not None and self._monotony.extinction == "firing"
            if ext and firing:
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
        f = self._fields
        o = obstacle_field(ranges, obs.max_range, self.reach)
        a = target_direction_field(obs.target_bearing, f.n_direction)
        b = target_distance_field(obs.target_distance, f.n_distance, f.d_max)
        return o, a, b

    def weigh(self, y_od: float, y_ta: float, y_td: float) -> tuple[float, float]:
        """The weighted output neuron's (w_OA, w_TS) (:meth:`controller.parts.Weighted.weigh`);
        ValueError with the ``switch``, whose weights depend on the scan."""
        if not isinstance(self._output, Weighted):
            raise ValueError(f"the {self._output.name!r} output neuron does not weigh alone")
        return self._output.weigh(y_od, y_ta, y_td)

    def danger(self, xs: list[np.ndarray], credits: list[float]) -> None:
        """OD learns landscapes ``xs`` as dangerous (value 1), and with ``mirror`` their mirror
        images too (the field reversed, learned after the inputs with the same credit), where
        the field has one: the pooled sectors, or raw beams whose angles are symmetric."""
        if self._mirror and self._mirrorable:
            xs = xs + [x[::-1].copy() for x in xs]
            credits = list(credits) + list(credits)
        self.od.reinforce(xs, credits, 1.0)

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
        """The module's own parameters and its parts (``parts``, comma-separated, and every
        ``"part.param"``): ``CoordinationModule(**cm.params())`` builds the same module."""
        return {**{k: getattr(self, k) for k in OWN_PARAMS}, **flat(self.parts)}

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
            (self.ta, self._fields.n_direction),
            (self.td, self._fields.n_distance),
        ):
            net.load(
                rng.random((neurons, width)),
                rng.random(neurons),
                np.ones(neurons, dtype=np.int64),
            )


#: The module's own parameters (the rest belong to its parts): what ``params`` lists first.
OWN_PARAMS = (
    "vigilance",
    "rate",
    "weight_rate",
    "v0",
    "capacity",
    "prune_below",
    "decay",
    "extinction",
    "speed",
    "reach",
)
