"""The one episode loop: one controller decision per state, as Saphira's sync loop.

Every run goes through :func:`run`, whatever carries the robot (``client/env.py``): the client
daemon and ``hsoc client`` over zenoh, the benches and experiments in process, ``hsoc.gym``.
Each cycle, in order (ARIA's task list): take the state and its events (packet handlers) ->
count collisions and captures from the SIP's counters -> build the controller's observation
(sensor interpretation) -> learn at collisions/captures -> decide (action resolution) -> send
DHEAD (or RVEL) and VEL (``client.actions``), which in lockstep or in process advances a cycle.
A vanished server pauses the run; when the server is back, the loop takes control again. The
state after the last decision is counted (and learned from) before the run ends. ::

    result = run(SimEnv(sim), ObstacleAvoidance(), RunConfig(steps=5000))
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

from hsoc.client.actions import action_commands
from hsoc.client.env import Env, State
from hsoc.client.robot import Back, ClientError, Lost
from hsoc.controller.base import Controller, Observation, observation_from
from hsoc.protocol import Event, EventKind, RobotInfo, Sip

log = logging.getLogger(__name__)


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


class Counts:
    """A run's collisions and captures, from the SIP's running counters (the one place they
    are detected: every loop, ``hsoc.gym`` too)."""

    __slots__ = ("captures", "collisions")

    def __init__(self) -> None:
        self.collisions, self.captures = _Counter(), _Counter()

    def update(self, sip: Sip) -> tuple[int, int]:
        """The new (collisions, captures) this SIP shows."""
        return self.collisions.update(sip.collisions), self.captures.update(sip.captures)


def observe(state: State, device: str | None, new_col: int, new_cap: int) -> Observation | None:
    """The controller's observation of ``state`` (None: no scan of ``device`` in it), with this
    cycle's event sensors."""
    sip, scan = state.sip, state.scan(device)
    if scan is None:
        return None
    return observation_from(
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


#: Called with each new state after its events are counted, before the controller learns from
#: them: (result, state, new collisions, new captures); True ends the run after the learning.
OnState = Callable[[RunResult, State, int, int], bool]


@dataclass(slots=True)
class Hooks:
    """What a caller sees of a run (all optional, all on the loop's thread: keep them quick).

    ``checkpoint`` (e.g. saving the learned state) is called after every learning event and at
    the end, so a killed client loses at most the learning since its last event. ``on_event``
    sees every server event and the Lost/Back markers (to record them). ``on_resume`` is called
    with the info of a server that came back, before the loop takes control again: it may set
    the server up again and returns the info to go on with.
    """

    on_progress: Callable[[RunResult], None] | None = None
    should_stop: Callable[[], bool] = lambda: False
    checkpoint: Callable[[], None] | None = None
    on_event: Callable[[RunResult, Event | Lost | Back], None] | None = None
    on_resume: Callable[[RobotInfo], RobotInfo] | None = None
    on_state: OnState | None = None


class _Loop:
    """One run's moving parts (:func:`run`)."""

    def __init__(self, env: Env, controller: Controller, config: RunConfig, hooks: Hooks) -> None:
        self.env, self.ctl, self.cfg, self.hooks = env, controller, config, hooks
        self.result = RunResult(controller=controller.name, robot=env.robot_id, seed=config.seed)
        self.counts = Counts()
        self.last_seq = -1
        self.last_vel: float | None = None
        self.waiting_since: float | None = None
        self.ended = False
        #: the ranger the controller decides on: the run's, else the robot's first
        self.device: str | None = config.device

    def follow(self, info: RobotInfo) -> None:
        """Decide on ``info``'s first ranger unless the run names one."""
        if self.cfg.device is None:
            self.device = info.sensors[0].device if info.sensors else None

    def spent(self) -> bool:
        return bool(self.cfg.steps and self.result.steps >= self.cfg.steps)

    def _events(self, events: list[Event]) -> None:
        r, on_event = self.result, self.hooks.on_event
        for ev in events:
            if on_event is not None:
                on_event(r, ev)
            if ev.kind == EventKind.REFUSED and ev.data.get("client") == self.env.name:
                r.refused += 1
                log.warning("command refused: %s", ev.data.get("reason"))
            elif ev.kind == EventKind.WATCHDOG:
                r.watchdog_stops += 1
            elif ev.kind == EventKind.DONE:
                r.done = True

    def on_state(self, state: State) -> None:
        """Count, learn and decide on one new state (sets ``ended`` when the run is over)."""
        r, sip = self.result, state.sip
        self._events(state.events)
        if sip.seq == self.last_seq:
            return  # a repeated state (control grant, reset): already decided on it
        self.last_seq = sip.seq
        new_col, new_cap = self.counts.update(sip)
        r.collisions, r.captures = self.counts.collisions.total, self.counts.captures.total
        stop = self.hooks.on_state is not None and self.hooks.on_state(r, state, new_col, new_cap)
        obs = observe(state, self.device, new_col, new_cap)
        if obs is not None:
            if new_col:
                self.ctl.learn("collision", obs)
            if new_cap:
                self.ctl.learn("capture", obs)
        if new_col or new_cap:
            r.curve.append((r.steps, r.captures, r.collisions))
            if self.hooks.checkpoint is not None:
                self.hooks.checkpoint()
        if stop or self.spent() or (r.done and self.cfg.until_done) or self.hooks.should_stop():
            self.ended = True
            return
        if obs is None:
            self.env.act([])  # no scan to decide on: only advance (lockstep)
            return
        r.final_pose = (sip.x, sip.y, sip.th)
        act = self.ctl.step(obs)
        cycle = action_commands(act, self.last_vel)
        self.last_vel = act.vel
        self.env.act(cycle)
        r.steps += 1
        if self.hooks.on_progress is not None:
            self.hooks.on_progress(r)

    def lost(self, u: Lost) -> None:
        r = self.result
        if self.hooks.on_event is not None:
            self.hooks.on_event(r, u)
        if self.spent():
            self.ended = True  # the budget is spent: the last state went with the server
            return
        r.server_losses += 1
        self.waiting_since = time.monotonic()
        log.warning("robot %s: server lost; waiting for it to return", self.env.robot_id)

    def back(self, u: Back) -> State | Lost | None:
        log.warning("robot %s: server is back; taking control again", self.env.robot_id)
        self.waiting_since = None
        if self.hooks.on_event is not None:
            self.hooks.on_event(self.result, u)
        forget = getattr(self.env, "forget_info", None)
        if forget is not None:
            forget()
        info = self.env.describe()
        if self.hooks.on_resume is not None:
            info = self.hooks.on_resume(info)
            adopt = getattr(self.env, "adopt", None)
            if adopt is not None:
                adopt(info)  # the server as the hook set it up again
        self.follow(info)
        self.last_vel = None
        self.last_seq = -1
        return self.env.begin(None)

    def silent(self) -> None:
        """No state came: a server that is gone too long fails the run. With the budget spent,
        the run ends (the last state may never come: a lockstep step refused, control lost)."""
        if self.spent():
            self.ended = True
            return
        if self.waiting_since is None and self.env.alive:
            return
        if self.waiting_since is None:
            self.waiting_since = time.monotonic()
        if time.monotonic() - self.waiting_since > self.cfg.wait_server:
            raise ClientError(
                f"robot {self.env.robot_id!r}: server gone for {self.cfg.wait_server:.0f} s"
            )


def run(
    env: Env, controller: Controller, config: RunConfig, hooks: Hooks | None = None
) -> RunResult:
    """Drive ``env`` with ``controller`` until the budget, DONE, or ``hooks.should_stop()``."""
    hooks = hooks or Hooks()
    loop = _Loop(env, controller, config, hooks)
    r = loop.result
    info = env.describe()
    loop.follow(info)
    started = time.monotonic()
    incomplete0 = env.incomplete
    controller.reset()
    seed = config.seed if config.seed is not None and info.kind == "sim" else None
    pending: State | Lost | Back | None = env.begin(seed)
    if info.kind == "sim":
        r.targets_total = env.targets_total()
    try:
        while not loop.ended:
            if pending is None and hooks.should_stop():
                break
            u, pending = (pending, None) if pending is not None else (env.next(), None)
            if isinstance(u, Lost):
                loop.lost(u)
            elif isinstance(u, Back):
                pending = loop.back(u)
            elif u is None:
                loop.silent()
            else:
                loop.on_state(u)
    except KeyboardInterrupt:
        r.interrupted = True
    finally:
        r.elapsed_s = time.monotonic() - started
        r.incomplete = env.incomplete - incomplete0
        if hooks.checkpoint is not None:
            hooks.checkpoint()
        try:
            env.end()
        except Exception as e:  # the session may be closing; the run record still counts
            log.warning("could not release control: %s", e)
    return r
