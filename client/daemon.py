"""The client daemon's sync loop: one controller decision per SIP, as Saphira's sync loop.

Each cycle, in order (ARIA's task list): read the SIP and its scan and events (packet handlers) ->
build the controller's observation (sensor interpretation) -> learn at collisions/captures ->
decide (action resolution) -> send DHEAD (or RVEL) and VEL (state reflection,
``client.actions``) -> in lockstep, SIM_STEP.
A vanished server pauses the run; when the server is back, the loop takes control again and goes
on. ::

    result = run_controller(robot, ObstacleAvoidance(), RunConfig(steps=5000))
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

from hsoc.client.actions import action_commands
from hsoc.client.robot import (
    COMPLETE_WAIT_S,
    LOCKSTEP_COMPLETE_WAIT_S,
    Back,
    ClientError,
    Lost,
    NoServerError,
    RobotClient,
    Update,
)
from hsoc.controller.base import Controller, observation_from
from hsoc.protocol import Cmd, Event, EventKind, RangeScan, RobotInfo

log = logging.getLogger(__name__)

#: Without a SIP for this long (and no liveliness loss seen), the loop re-sends its last step.
SIP_TIMEOUT_S = 1.0


@dataclass(slots=True)
class RunConfig:
    steps: int = 5000  # decision budget; 0 = until the target sequence is done
    seed: int | None = 0  # SIM_RESET with this seed first (simulators only); None = no reset
    until_done: bool = True  # stop when the server reports the target sequence exhausted
    device: str | None = None  # which ranger feeds the controller; default: the robot's first
    wait_server: float = 30.0  # how long to wait for a vanished server before giving up


@dataclass(slots=True)
class RunResult:
    captures: int = 0
    collisions: int = 0
    steps: int = 0
    targets_total: int | None = None
    done: bool = False
    interrupted: bool = False
    server_losses: int = 0
    refused: int = 0
    watchdog_stops: int = 0
    incomplete: int = 0  # states decided on without their own cycle's scan (a late scan)
    elapsed_s: float = 0.0
    controller: str = ""
    robot: str = ""
    seed: int | None = None
    final_pose: tuple[float, float, float] | None = None  # odometry pose at the last decision
    curve: list[tuple[int, int, int]] = field(default_factory=list)  # (step, captures, collisions)

    def summary(self) -> dict[str, object]:
        d = asdict(self)
        d.pop("curve")
        d["steps_per_s"] = round(self.steps / self.elapsed_s, 1) if self.elapsed_s > 0 else None
        return d


class _Counter:
    """Counts collisions/captures from SIP counters, robust to a server restart (counters reset).

    The first SIP of a run sets the baseline: a run on a robot that was not reset does not count
    the collisions of the runs before it.
    """

    __slots__ = ("last", "total")

    def __init__(self) -> None:
        self.total = 0
        self.last: int | None = None

    def update(self, value: int) -> int:
        """Feed the server's running count; return how many new events it shows."""
        last, self.last = self.last, value
        if last is None:
            return 0
        new = value - last if value >= last else value  # a smaller count: the server restarted
        self.total += new
        return new


def _scan_for(update: Update, device: str | None) -> RangeScan | None:
    if device is not None:
        return update.scans.get(device)
    return next(iter(update.scans.values()), None)


def _start(
    robot: RobotClient,
    seed: int | None,
    timeout: float = 5.0,
    complete_wait: float = COMPLETE_WAIT_S,
) -> Update | Lost | None:
    """Take control (and reset a simulator with ``seed``); return the update to decide on first.

    Waiting for that update keeps exactly one lockstep step in flight from the start, so a run
    is the same sequence of states and decisions in one process and across processes. With a
    seed, that is the state published after *our* reset: a RESET event numbered after our
    control grant, and the first SIP that counts it among the events before it. A RESET seen
    before (a server's own reset at start-up, reaching a client subscribed first) is not ours:
    deciding on it decided on the server's seed's noise, and the run was another run.

    A server lost on the way is waited for as it is mid-run, instead of failing the run: lost
    before that update, this returns the Lost marker; lost before it answered OPEN, None (the
    marker is then the next thing ``next_update`` returns).
    """
    try:
        robot.take_control()
    except NoServerError:
        if robot.alive:
            raise
        return None
    if seed is not None:
        robot.send(Cmd.SIM_RESET, seed)
    robot.send(Cmd.ENABLE, 1)
    granted = robot.granted_n
    reset_n: int | None = None
    ours: list[Event] = []  # our events handed on with a SIP before the reset's: kept for the run
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        u = robot.next_update(timeout=deadline - time.monotonic(), complete_wait=complete_wait)
        if isinstance(u, Lost):
            return u
        if not isinstance(u, Update):
            continue
        if seed is None:
            return u
        if reset_n is None:
            reset_n = next(
                (e.n for e in u.events if e.kind == EventKind.RESET and e.n > granted), None
            )
        if reset_n is not None and u.sip.nev >= reset_n:
            u.events[:0] = ours
            return u
        ours += [e for e in u.events if e.n > granted]
    raise ClientError(f"robot {robot.robot_id!r}: no state after taking control")


def run_controller(
    robot: RobotClient,
    controller: Controller,
    config: RunConfig,
    on_progress: Callable[[RunResult], None] | None = None,
    should_stop: Callable[[], bool] = lambda: False,
    checkpoint: Callable[[], None] | None = None,
    on_event: Callable[[RunResult, Event | Lost | Back], None] | None = None,
    on_resume: Callable[[RobotInfo], RobotInfo] | None = None,
) -> RunResult:
    """Drive ``robot`` with ``controller`` until the budget, DONE, or ``should_stop()``.

    ``checkpoint`` (e.g. saving the learned state) is called after every learning event and at
    the end, so a killed client loses at most the learning since its last event. ``on_event``
    sees every server event of the run and the Lost/Back markers (to record them), on the loop's
    thread: keep it quick. ``on_resume`` is called with the info of a server that came back,
    before the loop takes control again: it may set the server up again (a restarted simulator
    has its command-line settings, not the run's) and returns the info to go on with.
    """
    info = robot.info or robot.wait_info()
    lockstep = info.clock == "lockstep"
    device = config.device or (info.sensors[0].device if info.sensors else None)
    result = RunResult(controller=controller.name, robot=robot.robot_id, seed=config.seed)
    collisions, captures = _Counter(), _Counter()
    started = time.monotonic()
    incomplete0 = robot.incomplete
    controller.reset()
    reset = config.seed is not None and info.kind == "sim"
    complete_wait = LOCKSTEP_COMPLETE_WAIT_S if lockstep else COMPLETE_WAIT_S
    seed = config.seed if reset else None
    pending: Update | Lost | None = _start(robot, seed, complete_wait=complete_wait)
    if info.kind == "sim":
        try:
            result.targets_total = len(robot.world().targets)
        except ClientError as e:
            log.warning("no world description: %s", e)
    last_seq = -1
    last_vel: float | None = None
    waiting_since: float | None = None
    try:
        while not should_stop():
            if config.steps and result.steps >= config.steps:
                break
            u: Update | Lost | Back | None
            if pending is not None:
                u, pending = pending, None
            else:
                u = robot.next_update(
                    timeout=SIP_TIMEOUT_S,
                    latest=not lockstep,
                    complete_wait=complete_wait,
                )
            if isinstance(u, Lost):
                result.server_losses += 1
                if on_event is not None:
                    on_event(result, u)
                waiting_since = time.monotonic()
                log.warning("robot %s: server lost; waiting for it to return", robot.robot_id)
                continue
            if isinstance(u, Back):
                log.warning("robot %s: server is back; taking control again", robot.robot_id)
                waiting_since = None
                if on_event is not None:
                    on_event(result, u)
                robot.info = None
                info = robot.wait_info()
                if on_resume is not None:
                    info = on_resume(info)
                pending = _start(robot, None, complete_wait=complete_wait)
                last_vel = None
                last_seq = -1
                continue
            if u is None:
                if waiting_since is not None or not robot.alive:
                    if waiting_since is None:
                        waiting_since = time.monotonic()
                    if time.monotonic() - waiting_since > config.wait_server:
                        raise ClientError(
                            f"robot {robot.robot_id!r}: server gone for {config.wait_server:.0f} s"
                        )
                continue
            sip = u.sip
            for ev in u.events:
                if on_event is not None:
                    on_event(result, ev)
                if ev.kind == EventKind.REFUSED and ev.data.get("client") == robot.name:
                    result.refused += 1
                    log.warning("command refused: %s", ev.data.get("reason"))
                elif ev.kind == EventKind.WATCHDOG:
                    result.watchdog_stops += 1
                elif ev.kind == EventKind.DONE:
                    result.done = True
            if sip.seq == last_seq:
                continue  # a repeated state (control grant, reset): already decided on it
            last_seq = sip.seq
            new_col = collisions.update(sip.collisions)
            new_cap = captures.update(sip.captures)
            result.collisions, result.captures = collisions.total, captures.total
            scan = _scan_for(u, device)
            if scan is None:
                if lockstep:
                    robot.send(Cmd.SIM_STEP)
                continue
            obs = observation_from(
                (sip.x, sip.y, sip.th),
                sip.target,
                scan.ranges,
                scan.angles,
                scan.max_range,
                collision=new_col > 0,
                capture=new_cap > 0,
                stall=sip.stall,
                vel=sip.v,
                rvel=sip.w,
            )
            if new_col:
                controller.learn("collision", obs)
            if new_cap:
                controller.learn("capture", obs)
            if new_col or new_cap:
                result.curve.append((result.steps, result.captures, result.collisions))
                if checkpoint is not None:
                    checkpoint()
            if result.done and config.until_done:
                break
            result.final_pose = (sip.x, sip.y, sip.th)
            act = controller.step(obs)
            cycle: list[tuple[Cmd, float | None]] = list(action_commands(act, last_vel))
            last_vel = act.vel
            if lockstep:
                cycle.append((Cmd.SIM_STEP, None))
            robot.send_many(cycle)  # type: ignore[arg-type]
            result.steps += 1
            if on_progress is not None:
                on_progress(result)
    except KeyboardInterrupt:
        result.interrupted = True
    finally:
        result.elapsed_s = time.monotonic() - started
        result.incomplete = robot.incomplete - incomplete0
        if checkpoint is not None:
            checkpoint()
        try:
            robot.release_control()
        except Exception as e:  # the session may be closing; the run record still counts
            log.warning("could not release control: %s", e)
    return result
