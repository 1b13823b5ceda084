"""The simulator as a robot-server backend: :class:`server.sim.Simulator` behind ``Backend``.

The simulator itself knows nothing of zenoh; this adapter adds what a server needs beyond it: the
velocity setpoints to restore when the watchdog lets go, as a Pioneer resumes them.
"""

from __future__ import annotations

from protocol import Cmd, Command, RobotInfo, WorldDescription
from server.sim import Simulator, StepOutput

#: Commands whose setpoints the robot resumes after a watchdog stop.
_MOTION = frozenset({Cmd.VEL, Cmd.RVEL, Cmd.ROTATE})
_CLEARS = frozenset(
    {Cmd.STOP, Cmd.E_STOP, Cmd.SIM_LOAD_WORLD, Cmd.SIM_RESET, Cmd.SIM_SET_POSE, Cmd.SIM_CONFIGURE}
)


class SimBackend:
    """Serve a :class:`Simulator` (``kind = "sim"``)."""

    kind = "sim"

    def __init__(self, sim: Simulator) -> None:
        self.sim = sim
        self._setpoints: dict[Cmd, Command] = {}

    def info(self, name: str, clock: str) -> RobotInfo:
        return self.sim.info(name, clock)

    def world(self) -> WorldDescription | None:
        return self.sim.describe()

    def apply(self, cmd: Command) -> None:
        self.sim.apply(cmd)  # SimCommandError is a ValueError: the server refuses with its text
        if cmd.cmd in _MOTION:
            self._setpoints[cmd.cmd] = cmd
        elif cmd.cmd in _CLEARS:
            self._setpoints.clear()

    def step(self) -> StepOutput:
        return self.sim.step()

    def observe(self) -> StepOutput:
        return self.sim.observe()

    def stop(self) -> None:
        self.sim.stop()

    def resume(self) -> None:
        for c in self._setpoints.values():
            self.sim.apply(c)

    def close(self) -> None:
        pass
