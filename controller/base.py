"""The controller contract: what every navigation controller takes and gives.

A controller is pure and deterministic: ``step(observation) -> Action`` once per SIP cycle,
``learn(event)`` at collisions and captures, no I/O and no zenoh. Hyper-parameters are given at
construction (scikit-learn style); learned state lives in named attributes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

#: The paper's steering limit: each step the heading changes by at most 15 degrees.
MAX_TURN = math.radians(15.0)

#: The one constant speed every controller commands (m/s): the paper's robot "moves one constant
#: distance unit" per step. 0.3 m/s is 3 cm per 0.1 s cycle: half a Pioneer 1's top speed, and
#: slow enough that its tightest turn (radius 0.11 m at the ideal 15 deg a cycle, about 0.3 m
#: through a Pioneer's heading loop) fits in a room of rectangles a metre apart.
DEFAULT_SPEED = 0.3

#: Pioneer 1 body radius (m), as in protocol.RobotInfo.
DEFAULT_ROBOT_RADIUS = 0.25


@dataclass(slots=True)
class Observation:
    """What a controller sees in one cycle, built from a SIP and a range scan.

    ``ranges``/``angles``: shape (N,), metres along beam angles in the robot frame (rad, CCW+);
    a reading >= ``max_range`` means nothing seen. ``target_bearing`` is the target's direction
    in the robot frame (rad, in (-pi, pi]) and ``target_distance`` its distance (m); both None
    when there is no target. ``collision``/``capture`` are the paper's binary event sensors: true
    in the cycle the event happened. ``vel``/``rvel`` are the robot's measured translational
    (m/s) and rotational (rad/s, CCW+) velocities, the SIP's ``v`` and ``w``; None when the loop
    does not report them (a controller that needs them falls back on what it last commanded).
    """

    ranges: np.ndarray
    angles: np.ndarray
    max_range: float
    target_bearing: float | None = None
    target_distance: float | None = None
    collision: bool = False
    capture: bool = False
    stall: bool = False
    pose: tuple[float, float, float] | None = None
    vel: float | None = None
    rvel: float | None = None


@dataclass(slots=True)
class Action:
    """A steering decision: turn by ``dhead`` rad (within +-MAX_TURN), drive at ``vel`` m/s.

    ``rvel`` (rad/s, CCW+) not None asks for a rotational velocity instead of a heading change:
    the loop then sends RVEL ``rvel`` in place of DHEAD ``dhead`` (``client.actions``), for
    controllers that choose velocities (DWA); ``dhead`` stays the turn one cycle at ``rvel``
    would make, for a reader that only knows headings.
    """

    dhead: float
    vel: float
    info: dict[str, float] = field(default_factory=dict)  # introspection, e.g. w_OA, w_TS
    rvel: float | None = None


def within(name: str, value: float, lo: float, hi: float, unit: str = "") -> None:
    """ValueError ``"<name> must be <lo> to <hi><unit>, got <value>"`` unless lo <= value <= hi:
    a controller's bound on one of its settings (an operator's options must not exhaust it)."""
    if not lo <= value <= hi:
        raise ValueError(f"{name} must be {lo:g} to {hi:g}{unit}, got {value!r}")


class SameAngles:
    """Recognises the beam angles last remembered, for the caches built per beam geometry.

    The same array costs an identity test. A new array holding the same angles, which is what
    every scan decoded from the wire brings, costs one comparison of its bytes (1.4 kB for the
    laser), a fraction of ``np.array_equal``. Equal bytes are equal angles; angles equal as
    numbers but not as bytes (0.0 and -0.0, another dtype) only cost a rebuild.
    """

    __slots__ = ("_key", "_source")

    def __init__(self) -> None:
        self._source: np.ndarray | None = None
        self._key: tuple[str, tuple[int, ...], bytes] | None = None

    @staticmethod
    def _key_of(angles: np.ndarray) -> tuple[str, tuple[int, ...], bytes]:
        return angles.dtype.str, angles.shape, angles.tobytes()

    def __call__(self, angles: np.ndarray) -> bool:
        """Whether ``angles`` are the angles last remembered."""
        if angles is self._source:
            return True
        if self._key is not None and self._key == self._key_of(angles):
            self._source = angles
            return True
        return False

    def remember(self, angles: np.ndarray) -> None:
        """Remember ``angles`` (after building what depends on them)."""
        self._source, self._key = angles, self._key_of(angles)


@runtime_checkable
class Controller(Protocol):
    """Every controller (OA, TS, blends, the coordination module, VFH) has this shape."""

    name: str

    def reset(self) -> None:
        """Forget per-run transient state (not learned state)."""

    def step(self, obs: Observation) -> Action:
        """Decide one cycle's steering."""
        ...

    def learn(self, event: str, obs: Observation | None = None) -> None:
        """Reinforce at an event ("collision" or "capture"); innate controllers ignore it."""

    def introspect(self) -> dict[str, float]:
        """Numbers for the dashboard and plots."""
        ...


def observation_from(
    sip_pose: tuple[float, float, float],
    target: tuple[float, float] | None,
    ranges: np.ndarray,
    angles: np.ndarray,
    max_range: float,
    collision: bool = False,
    capture: bool = False,
    stall: bool = False,
    vel: float | None = None,
    rvel: float | None = None,
) -> Observation:
    """Build an Observation from a SIP's pose/target (same frame) and a scan; ``vel``/``rvel``
    are the SIP's measured ``v``/``w``."""
    bearing = distance = None
    if target is not None:
        x, y, th = sip_pose
        dx, dy = target[0] - x, target[1] - y
        distance = math.hypot(dx, dy)
        bearing = math.atan2(math.sin(math.atan2(dy, dx) - th), math.cos(math.atan2(dy, dx) - th))
    return Observation(
        ranges=ranges,
        angles=angles,
        max_range=max_range,
        target_bearing=bearing,
        target_distance=distance,
        collision=collision,
        capture=capture,
        stall=stall,
        pose=sip_pose,
        vel=vel,
        rvel=rvel,
    )
