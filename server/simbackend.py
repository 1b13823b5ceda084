"""The simulator as a robot-server backend: :class:`server.sim.Simulator` behind :class:`Backend`.

The simulator itself knows nothing of zenoh; this adapter adds what a server needs: the last
output for :meth:`observe`, and the setpoints to restore when the watchdog lets go.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from protocol import Cmd, Command, Event, RangeScan, RobotInfo, Sip, WorldDescription
from server.sim import Simulator

#: Commands whose setpoints the robot resumes after a watchdog stop (as a Pioneer does).
_MOTION = frozenset({Cmd.VEL, Cmd.RVEL, Cmd.ROTATE, Cmd.VEL2})


@dataclass(slots=True)
class Frame:
    """One cycle's output, as the server publishes it."""

    sip: Sip
    scans: list[RangeScan]
    events: list[Event] = field(default_factory=list)
    done: bool = False


class SimBackend:
    """Serve a :class:`Simulator` (``kind = "sim"``)."""

    kind = "sim"

    def __init__(self, sim: Simulator) -> None:
        self.sim = sim
        out = sim.reset()
        self._last = Frame(out.sip, out.scans, list(out.events), out.done)
        self._setpoints: dict[Cmd, Command] = {}

    def info(self, name: str, clock: str) -> RobotInfo:
        return self.sim.info(name, clock)

    def world(self) -> WorldDescription | None:
        return self.sim.describe()

    def apply(self, cmd: Command) -> None:
        if cmd.cmd == Cmd.SIM_RESET:
            out = self.sim.reset(cmd.arg if isinstance(cmd.arg, int) else None)
            self._last = Frame(out.sip, out.scans, list(out.events), out.done)
            self._setpoints.clear()
            return
        self.sim.apply(cmd)  # SimCommandError is a ValueError: the server refuses with its text
        if cmd.cmd in _MOTION:
            self._setpoints[cmd.cmd] = cmd
        elif cmd.cmd in (Cmd.STOP, Cmd.E_STOP, Cmd.SIM_LOAD_WORLD):
            self._setpoints.clear()
        if cmd.cmd in (Cmd.SIM_LOAD_WORLD, Cmd.SIM_SET_POSE, Cmd.GOAL):
            # the pose/world changed without a step: re-observe by a zero-length reset of nothing
            out = self.sim.observe() if hasattr(self.sim, "observe") else None
            if out is not None:
                self._last = Frame(out.sip, out.scans, list(out.events), out.done)

    def step(self) -> Frame:
        out = self.sim.step()
        self._last = Frame(out.sip, out.scans, [], out.done)
        return Frame(out.sip, out.scans, list(out.events), out.done)

    def observe(self) -> Frame:
        last = self._last
        pending = last.events
        last.events = []
        return Frame(last.sip, last.scans, pending, last.done)

    def stop(self) -> None:
        self.sim.stop()

    def resume(self) -> None:
        for c in self._setpoints.values():
            self.sim.apply(c)

    def close(self) -> None:
        pass
