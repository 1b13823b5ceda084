"""The Env seam: what the one episode loop (``client/episode.py``) drives.

An :class:`Env` is a robot the loop can take, reset, observe and command, whatever carries it:

- :class:`RobotEnv`: a robot server over zenoh, through a :class:`~hsoc.client.robot.RobotClient`
  (``hsoc client``, the runs daemon): it may vanish (``Lost``) and come back (``Back``), and in
  lockstep it advances one cycle per SIM_STEP;
- :class:`SimEnv`: a :class:`~hsoc.server.sim.Simulator` in this process (the benches and
  experiments, ``hsoc.gym``): every action is one cycle, and nothing is ever lost.

Both hand the loop the same :class:`State` (a cycle's SIP, scans and events) and take the same
commands (``client.actions``), so a controller decides on the same states either way::

    env = SimEnv(Simulator(load_world("table3")))
    state = env.begin(seed=1)
    env.act([(Cmd.DHEAD, 0.1), (Cmd.VEL, 0.3)])
    state = env.next()
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

from hsoc.client.robot import (
    COMPLETE_WAIT_S,
    LOCKSTEP_COMPLETE_WAIT_S,
    Back,
    ClientError,
    Lost,
    RobotClient,
    Update,
)
from hsoc.protocol import Cmd, Command, Event, RangeScan, RobotInfo, Sip

if TYPE_CHECKING:
    from hsoc.server.sim import Simulator

#: Without a SIP for this long (and no liveliness loss seen), the loop re-sends its last step.
SIP_TIMEOUT_S = 1.0

Commands = Sequence[tuple[Cmd, float | None]]


@dataclass(slots=True)
class State:
    """One cycle as the loop decides on it: the SIP, the scans by device, the events."""

    sip: Sip
    scans: dict[str, RangeScan]
    events: list[Event] = field(default_factory=list)

    def scan(self, device: str | None) -> RangeScan | None:
        """The scan of ``device``, or the robot's first when None."""
        if device is not None:
            return self.scans.get(device)
        return next(iter(self.scans.values()), None)


Observed = State | Lost | Back | None


class Env(Protocol):
    """A robot the episode loop drives (the module docstring)."""

    robot_id: str
    #: the client name the robot knows this loop by (REFUSED events name it)
    name: str

    def describe(self) -> RobotInfo:
        """What the robot is (kind, clock, sensors); after ``Back``, the returned server's."""

    def begin(self, seed: int | None) -> State | Lost | None:
        """Take control (and reset a simulator with ``seed``); the first state to decide on,
        or ``Lost`` (the server went on the way: wait for it) or None (``next`` tells)."""

    def next(self) -> Observed:
        """The next state, ``Lost``/``Back`` when the server went or came back, or None."""

    def act(self, commands: Commands) -> None:
        """Send one decision's commands; in lockstep (and in process) this advances one cycle.
        No commands: only advance (a state the loop could not decide on)."""

    def targets_total(self) -> int | None:
        """How many targets the world has (None: not known, e.g. a real robot)."""

    def end(self) -> None:
        """Release the robot."""

    @property
    def alive(self) -> bool: ...

    @property
    def incomplete(self) -> int:
        """States handed on without their own cycle's scan, so far."""


def _state(u: Update) -> State:
    return State(u.sip, dict(u.scans), u.events)


class RobotEnv:
    """A robot server over zenoh (``client.robot.RobotClient``): the daemon's Env."""

    def __init__(self, robot: RobotClient) -> None:
        self.robot = robot
        self.robot_id = robot.robot_id
        self.name = robot.name
        self._info = robot.info or robot.wait_info()

    def describe(self) -> RobotInfo:
        if self.robot.info is None:  # a server that came back: ask the new one
            self._info = self.robot.wait_info()
        return self._info

    def forget_info(self) -> None:
        self.robot.info = None

    def adopt(self, info: RobotInfo) -> None:
        """Go on with ``info`` (the server as the loop's ``on_resume`` set it up again)."""
        self._info = info

    @property
    def lockstep(self) -> bool:
        return self._info.clock == "lockstep"

    @property
    def _complete_wait(self) -> float:
        return LOCKSTEP_COMPLETE_WAIT_S if self.lockstep else COMPLETE_WAIT_S

    def begin(self, seed: int | None) -> State | Lost | None:
        from hsoc.client.daemon import start_control

        u = start_control(self.robot, seed, complete_wait=self._complete_wait)
        return _state(u) if isinstance(u, Update) else u

    def next(self) -> Observed:
        u = self.robot.next_update(
            timeout=SIP_TIMEOUT_S, latest=not self.lockstep, complete_wait=self._complete_wait
        )
        if isinstance(u, Update):
            return _state(u)
        return u

    def act(self, commands: Commands) -> None:
        cycle = list(commands)
        if self.lockstep:
            cycle.append((Cmd.SIM_STEP, None))
        if cycle:
            self.robot.send_many(cycle)  # type: ignore[arg-type]

    def targets_total(self) -> int | None:
        if self._info.kind != "sim":
            return None
        try:
            return len(self.robot.world().targets)
        except ClientError:
            return None

    def end(self) -> None:
        self.robot.release_control()

    @property
    def alive(self) -> bool:
        return self.robot.alive

    @property
    def incomplete(self) -> int:
        return self.robot.incomplete


class SimEnv:
    """A :class:`~hsoc.server.sim.Simulator` in this process: each ``act`` is one cycle.

    ``start``: called with the simulator and the seed after each reset, it may move the robot
    (the benches' start jitter) and returns the state to begin on, or None to keep the reset's.
    """

    def __init__(
        self,
        sim: Simulator,
        robot_id: str = "sim",
        start: Callable[[Simulator, int], Any] | None = None,
    ) -> None:
        self.sim = sim
        self.robot_id = robot_id
        self.name = "in-process"
        self._start = start
        self._pending: State | None = None

    def describe(self) -> RobotInfo:
        return self.sim.info(self.robot_id, clock="lockstep")

    def begin(self, seed: int | None) -> State:
        out = self.sim.reset(seed)
        if self._start is not None and seed is not None:
            moved = self._start(self.sim, seed)
            out = moved if moved is not None else out
        return self._from(out)

    def next(self) -> State | None:
        state, self._pending = self._pending, None
        return state

    def act(self, commands: Commands) -> None:
        out = self.sim.step([Command(c, a) for c, a in commands])
        self._pending = self._from(out)

    def targets_total(self) -> int:
        return len(self.sim.world.targets)

    def end(self) -> None:
        self.sim.stop()

    @property
    def alive(self) -> bool:
        return True

    @property
    def incomplete(self) -> int:
        return 0

    @property
    def pose(self) -> tuple[float, float, float]:
        """The robot's true pose (not its odometry)."""
        return self.sim.pose

    @staticmethod
    def _from(out: Any) -> State:
        return State(out.sip, {s.device: s for s in out.scans}, list(out.events))
