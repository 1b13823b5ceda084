"""What a robot server needs from a robot, simulated or real: the backend interface.

A backend (``server/simbackend.py`` over the simulator, ``server/pioneer`` over a Pioneer and a
SICK laser) is stepped once per cycle by :class:`~server.core.RobotServer`, which publishes what
each step returns. Structural: a backend implements these methods, it does not subclass.
"""

from __future__ import annotations

from typing import Protocol

from hsoc.protocol import Command, Event, RangeScan, RobotInfo, Sip, WorldDescription


class StepResult(Protocol):
    """One cycle of a backend, as the server publishes it (``server.sim.StepOutput`` fits)."""

    sip: Sip
    scans: list[RangeScan]
    events: list[Event]
    done: bool


class Backend(Protocol):
    """What a robot server needs from a robot (simulated or real)."""

    kind: str  # "sim" | "pioneer"

    def info(self, name: str, clock: str) -> RobotInfo: ...
    def world(self) -> WorldDescription | None: ...
    def apply(self, cmd: Command) -> None: ...  # ValueError with a message to refuse
    def step(self) -> StepResult: ...
    def observe(self) -> StepResult: ...  # the current state without advancing (+ pending events)
    def stop(self) -> None: ...
    def resume(self) -> None: ...
    def close(self) -> None: ...
