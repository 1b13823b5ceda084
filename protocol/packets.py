"""Typed packets of the hsoc robot protocol (the Saphira analogue on zenoh).

All quantities are SI with REP-103 axes: metres, seconds, radians, x forward, y left, angles
counter-clockwise. World poses have the origin at the world's lower-left corner.

Typical use::

    from hsoc.protocol import Sip, encode, decode
    data = encode(Sip(seq=1, t=0.1, x=1.0, y=2.0, th=0.0))
    sip = decode(data, Sip)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from .commands import Cmd

PROTOCOL_VERSION = 1


class EventKind(StrEnum):
    """What an :class:`Event` reports."""

    COLLISION = "collision"  # a contact episode began (one event per episode, not per cycle)
    CAPTURE = "capture"  # the robot reached the current target
    TARGET = "target"  # a new target was placed
    RESET = "reset"  # the world was reset or (re)loaded
    WATCHDOG = "watchdog"  # no valid command for the watchdog period: the robot stopped
    RESUME = "resume"  # a command arrived after a watchdog stop
    CONTROL = "control"  # control was granted to / released by a client
    REFUSED = "refused"  # a command was refused (not in control, bad payload, not supported)
    FAULT = "fault"  # a device failed (serial link, laser); the robot is stopped
    DONE = "done"  # the run's target sequence is exhausted or its step budget spent


@dataclass(slots=True)
class Sip:
    """Server information packet: the robot's state once per cycle.

    ``x, y, th`` are the odometric pose (what a Pioneer reports); ``target`` is the current target
    in the same frame, so a controller's bearing to it does not depend on odometry drift.
    """

    seq: int
    t: float
    x: float
    y: float
    th: float
    v: float = 0.0  # translational velocity, m/s
    w: float = 0.0  # rotational velocity, rad/s
    stall: bool = False  # a wheel is stalled / the robot is in contact (collision sensor)
    bumpers: int = 0  # bumper bits (Pioneer layout)
    motors: bool = True  # motors enabled
    battery: float = 13.0  # volts
    target: tuple[float, float] | None = None  # current target, odometry frame
    captures: int = 0  # captures since the last reset
    collisions: int = 0  # collision episodes since the last reset
    controller: str | None = None  # the client holding control, if any
    nev: int = 0  # number of the last event the server published (Event.n); 0 = none yet


@dataclass(slots=True, eq=False)
class RangeScan:
    """One sweep of a ranger: ``ranges[i]`` metres along ``angles[i]`` (robot frame, rad).

    A reading equal to ``max_range`` means nothing was seen. Both arrays are float32, shape (N,);
    decoded ones are read-only views of the payload (copy before changing them).
    """

    seq: int
    t: float
    device: str  # "laser" | "sonar" | "ideal"
    ranges: np.ndarray
    angles: np.ndarray
    max_range: float

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, RangeScan):
            return NotImplemented
        return (
            self.seq == other.seq
            and self.t == other.t
            and self.device == other.device
            and self.max_range == other.max_range
            and np.array_equal(self.ranges, other.ranges)
            and np.array_equal(self.angles, other.angles)
        )


@dataclass(slots=True)
class Event:
    """Something that happened: a collision, a capture, a watchdog stop, ...

    Events and SIPs travel on different keys, so a client may receive a cycle's SIP before that
    cycle's events: ``Sip.nev`` and ``Event.n`` let it wait until it has them.
    ``data`` holds kind-specific fields (``pose``, ``target``, ``message``, ``client``, ...): plain
    msgpack values only.
    """

    seq: int
    t: float
    kind: EventKind
    data: dict[str, object] = field(default_factory=dict)
    n: int = 0  # the server's running event number (1, 2, ...): lets a client see it has all


@dataclass(slots=True)
class Command:
    """A client's command to the robot: a Pioneer command number with an SI argument.

    ``client`` names the sender (control is per client); ``n`` is the sender's running count, so
    a server can tell lost commands.
    """

    cmd: Cmd
    arg: float | int | str | tuple[float, ...] | None = None
    client: str = ""
    n: int = 0


@dataclass(slots=True)
class CommandBatch:
    """Several commands of one cycle in one message, applied in order (ARIA's state reflection
    sends a cycle's commands together). In lockstep, ``[DHEAD, SIM_STEP]`` is one message per
    step instead of two. ``client`` and ``n`` apply to the batch.
    """

    cmds: tuple[tuple[Cmd, float | int | str | tuple[float, ...] | None], ...]
    client: str = ""
    n: int = 0

    def commands(self) -> list[Command]:
        return [Command(c, a, self.client, self.n) for c, a in self.cmds]


@dataclass(slots=True)
class SensorGeometry:
    """Where a ranger looks: beam angles in the robot frame and its range."""

    device: str
    angles: tuple[float, ...]
    max_range: float
    mount: tuple[float, float, float] = (0.0, 0.0, 0.0)  # x, y, th of the sensor on the robot
    cone: float = 0.0  # beam opening angle (rad); 0 for a laser


@dataclass(slots=True)
class RobotInfo:
    """What SYNC2 + CONFIG give on a Pioneer: who the robot is and what it carries."""

    name: str
    kind: str  # "sim" | "pioneer"
    robot_class: str = "Pioneer"
    subclass: str = "P1"
    cycle: float = 0.1  # seconds per SIP
    radius: float = 0.25  # m
    max_vel: float = 0.5  # m/s
    max_rvel: float = 1.7  # rad/s
    sensors: tuple[SensorGeometry, ...] = ()
    clock: str = "realtime"  # "realtime" | "lockstep"
    model: str = "ideal"  # "ideal" | "realistic"
    world: str | None = None
    watchdog: float = 2.0  # seconds without a command before the robot stops
    protocol: int = PROTOCOL_VERSION


@dataclass(slots=True)
class WorldDescription:
    """The simulator's world: bounds, obstacles as polygons, the target sequence."""

    name: str
    size: tuple[float, float]
    obstacles: tuple[tuple[tuple[float, float], ...], ...]
    targets: tuple[tuple[float, float], ...]
    target_radius: float
    robot_start: tuple[float, float, float]
    robot_radius: float
    target_index: int = 0  # index of the current target in ``targets``


Packet = Sip | RangeScan | Event | Command | CommandBatch | RobotInfo | WorldDescription
