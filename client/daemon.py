"""The client daemon's sync loop over zenoh: the one episode loop (``client/episode.py``) on a
robot server reached through a :class:`~hsoc.client.robot.RobotClient` (``client/env.py``'s
RobotEnv). A vanished server pauses the run; when the server is back, the loop takes control
again and goes on. ::

    result = run_controller(robot, ObstacleAvoidance(), RunConfig(steps=5000))
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

from hsoc.client.env import SIP_TIMEOUT_S, RobotEnv
from hsoc.client.episode import Hooks, RunConfig, RunResult, run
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
from hsoc.controller.base import Controller
from hsoc.protocol import Cmd, Event, EventKind, RobotInfo

__all__ = [
    "LOCKSTEP_COMPLETE_WAIT_S",
    "SIP_TIMEOUT_S",
    "RunConfig",
    "RunResult",
    "run_controller",
    "start_control",
]

log = logging.getLogger(__name__)


def start_control(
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
    """Drive ``robot`` with ``controller`` until the budget, DONE, or ``should_stop()``: the
    episode loop on a :class:`RobotEnv` (the hooks as :class:`~hsoc.client.episode.Hooks`)."""
    hooks = Hooks(on_progress, should_stop, checkpoint, on_event, on_resume)
    return run(RobotEnv(robot), controller, config, hooks)
