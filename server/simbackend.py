"""The simulator as a robot-server backend: :class:`server.sim.Simulator` behind ``Backend``.

The simulator itself knows nothing of zenoh; this adapter adds what a server needs beyond it: the
velocity setpoints to restore when the watchdog lets go, as a Pioneer resumes them, and the rule
for ``SIM_LOAD_WORLD`` from the network: a shipped world, or a world file of the server's
``--worlds-dir`` (:class:`server.sim.worlds_dir.WorldsDir`), never any other path; a refusal
says the same whether another path exists or not. :meth:`SimBackend.prepare` gives the server
the load as work to run off its loop.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

from hsoc.protocol import Cmd, Command, RobotInfo, WorldDescription
from hsoc.server.sim import Simulator, StepOutput, WorldError, load_world, world_names
from hsoc.server.sim.worlds_dir import WorldsDir

#: Commands whose setpoints the robot resumes after a watchdog stop.
_MOTION = frozenset({Cmd.VEL, Cmd.RVEL, Cmd.ROTATE})
_CLEARS = frozenset(
    {Cmd.STOP, Cmd.E_STOP, Cmd.SIM_LOAD_WORLD, Cmd.SIM_RESET, Cmd.SIM_SET_POSE, Cmd.SIM_CONFIGURE}
)


class SimBackend:
    """Serve a :class:`Simulator` (``kind = "sim"``)."""

    kind = "sim"

    def __init__(self, sim: Simulator, worlds_dir: WorldsDir | None = None) -> None:
        self.sim = sim
        self.worlds_dir = worlds_dir
        self._setpoints: dict[Cmd, Command] = {}

    def world_source(self, arg: str) -> str:
        """What ``SIM_LOAD_WORLD arg`` may load: a shipped name, or the path of a file of the
        worlds folder (named by its file name or its path there); ValueError otherwise."""
        if arg in world_names():
            return arg
        wd = self.worlds_dir
        if wd is not None:
            name = os.path.basename(arg)
            try:
                inside = arg == name or Path(arg).expanduser().parent.resolve() == wd.path
            except (OSError, RuntimeError):  # a link loop: outside, said as for any other path
                inside = False
            if inside:
                try:
                    return os.fspath(wd.resolve(name))
                except ValueError as e:
                    raise ValueError(f"SIM_LOAD_WORLD: {e}") from None
        shown = arg if len(arg) <= 80 else arg[:80] + "..."
        where = " or a world file of this server's --worlds-dir" if wd is not None else ""
        raise ValueError(
            f"SIM_LOAD_WORLD: {shown!r} is not a shipped world{where} (shipped: "
            f"{', '.join(world_names())})"
        )

    def prepare(self, cmd: Command) -> Callable[[], Callable[[], None]] | None:
        """For SIM_LOAD_WORLD, the load as work to run off the server's loop: it reads and
        checks the file and returns what switches the simulator to it, on the loop (both raise
        ValueError to refuse). None for every other command: :meth:`apply` it."""
        if cmd.cmd != Cmd.SIM_LOAD_WORLD:
            return None
        source = self.world_source(str(cmd.arg))

        def load() -> Callable[[], None]:
            try:
                world = load_world(source)
            except WorldError as e:
                raise ValueError(f"SIM_LOAD_WORLD: {e}") from None

            def switch() -> None:
                self.sim.use_world(world)
                self._setpoints.clear()

            return switch

        return load

    def info(self, name: str, clock: str) -> RobotInfo:
        return self.sim.info(name, clock)

    def world(self) -> WorldDescription | None:
        return self.sim.describe()

    def apply(self, cmd: Command) -> None:
        if cmd.cmd == Cmd.SIM_LOAD_WORLD:  # the server prepares it; applied here, it blocks
            cmd = Command(cmd.cmd, self.world_source(str(cmd.arg)), cmd.client, cmd.n)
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
