"""Parts of learning: the events (stages 3 and 6) and the learning rule's slots."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..base import Observation
from ..fields import DEFAULT_D_MAX, N_SENSORS
from .base import MAX_SIZE, Part, _check, _count

if TYPE_CHECKING:
    from ..cm import CoordinationModule

#: How monotony teaches OD (:class:`Monotony`).
MONOTONY_EXTINCTIONS = ("firing", "match")
#: A near miss re-arms once the path ahead is this many times the ``distance`` clear.
NEAR_MISS_REARM = 2.0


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
        _check(
            extinction in MONOTONY_EXTINCTIONS,
            f"monotony.extinction must be one of {MONOTONY_EXTINCTIONS}, got {extinction!r}",
        )
        self.steps = _count("monotony.steps", steps, 1)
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
        for key, val in (("decay", decay), ("capture_decay", capture_decay)):
            _check(0.0 <= val <= 1.0, f"credit.{key} must be in [0, 1], got {val!r}")
        self.history = _count("credit.history", history, 1, MAX_SIZE)
        self.decay = float(decay)
        self.capture_history = _count("credit.capture_history", capture_history, 1, MAX_SIZE)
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
        _check(od_sensors != 1, "fields.od_sensors must be 0 (the raw beams) or >= 2")
        _check(d_max > 0.0 and math.isfinite(d_max), f"fields.d_max must be > 0 m, got {d_max!r}")
        self.od_sensors = _count("fields.od_sensors", od_sensors, 0, MAX_SIZE)
        self.n_direction = _count("fields.n_direction", n_direction, 2, MAX_SIZE)
        self.n_distance = _count("fields.n_distance", n_distance, 2, MAX_SIZE)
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
