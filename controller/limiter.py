"""The forward speed limiter: slower as the path ahead closes (ARIA's ArActionLimiterForwards).

Every controller built on OA drives at one constant speed, the paper's "one constant distance
unit" per step. At 0.3 m/s a Pioneer whose heading loop turns about 1 rad/s runs 0.3 m on the
way through a quarter turn, so a gap that closes 0.5 m ahead is hit before the turn away from
it is done. :class:`SpeedLimiter` caps the speed by the *free distance* ``f``: how far OA's
corridor (the body's width) runs ahead before a reading enters it. From ``slow_distance`` down to
``stop_distance`` (both m, from the robot's centre) the cap falls linearly from the full speed
to ``slow_speed``; nearer than ``stop_distance``, and in contact, it is ``slow_speed``. It
never raises a speed and never steers:
the steering is the behaviours' (a limiter, not a behaviour, as in ARIA's resolver, which
applies limiters after the behaviours have proposed).

Typical use::

    lim = SpeedLimiter()
    vel = lim(speed, free=oa.last_free, stall=obs.stall)
"""

from __future__ import annotations

import math

#: The cap starts falling when the path closes nearer than this (m): OA's full-turn distance.
DEFAULT_SLOW_DISTANCE = 1.0
#: The cap reaches ``slow_speed`` at this free distance (m): the body's radius and a margin.
DEFAULT_STOP_DISTANCE = 0.35
#: The slowest the limiter lets the robot go (m/s): slow enough to turn on a 5 cm circle at
#: 1 rad/s, not stopped (a stopped robot that goes on turning gains nothing in a pocket).
DEFAULT_SLOW_SPEED = 0.05


class SpeedLimiter:
    """Caps the forward speed by the free distance ahead (module docstring)."""

    name = "limiter"

    def __init__(
        self,
        slow_distance: float = DEFAULT_SLOW_DISTANCE,
        stop_distance: float = DEFAULT_STOP_DISTANCE,
        slow_speed: float = DEFAULT_SLOW_SPEED,
    ) -> None:
        if not 0.0 <= stop_distance < slow_distance or not math.isfinite(slow_distance):
            raise ValueError(
                f"need 0 <= stop_distance < slow_distance (m), got {stop_distance!r}, "
                f"{slow_distance!r}"
            )
        if not slow_speed >= 0.0:
            raise ValueError(f"slow_speed must be >= 0 m/s, got {slow_speed!r}")
        self.slow_distance = float(slow_distance)
        self.stop_distance = float(stop_distance)
        self.slow_speed = float(slow_speed)

    def __call__(self, speed: float, free: float, stall: bool = False) -> float:
        """``speed`` capped for a path free for ``free`` m (inf: nothing ahead)."""
        floor = min(self.slow_speed, speed)
        if stall or free <= self.stop_distance:
            return floor
        if free >= self.slow_distance:
            return speed
        frac = (free - self.stop_distance) / (self.slow_distance - self.stop_distance)
        return floor + (speed - floor) * frac
