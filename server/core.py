"""The robot server core: puts any robot backend on zenoh.

Every cycle it publishes the backend's events, range scans and SIP (in that order: the SIP closes
the cycle, so a client that has a SIP already has that cycle's scan and events). It takes commands
from the one client holding control, answers the ``info`` and ``world`` queryables, declares the
robot's liveliness token, and runs the watchdog: with no valid command from the controlling client
for ``watchdog`` seconds, the robot stops and a WATCHDOG event is published; the next command
resumes. In lockstep there is no watchdog: the robot moves only when its holder steps it. Bad
payloads are counted, logged (at a bounded rate) and refused with an event whose echoed text is
clipped; nothing a client sends can stop the loop. A client's commands come on its own key
(``keys.cmd(robot, client)``): the key, not the payload, says who sent them. The inbox is bounded
per sender (server/inbox.py), and the steps a ``SIM_STEP`` asks for run one per loop turn, with
other clients' commands (an E-stop), control changes and the stop flag handled between them. ::

    server = RobotServer(session, "r1", SimBackend(sim), clock="lockstep")
    server.run(stop_event)      # until stop_event is set; close the session afterwards

Zenoh callbacks only put the payload into the inbox; all work happens on the loop thread.

The server is built in layers, one concept each: ``server/backend.py`` (what it needs of a
robot), ``server/zenoh_io.py`` (its keys, publishing), ``server/control.py`` (control and
commands), ``server/stats.py`` (counters and timing); this module is the loop that ties them.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import zenoh

from hsoc.protocol import Command, EventKind, Sip, keys

from .backend import Backend, StepResult
from .control import ServerControl
from .inbox import Inbox
from .ratelog import RateLog
from .stats import LATENCY_SAMPLES, ServerStats

log = logging.getLogger(__name__)

#: Longest a lockstep loop waits on its queue before it re-checks the watchdog and stop flag.
IDLE_POLL_S = 0.05
#: A realtime loop this far behind schedule re-bases its clock instead of running to catch up.
MAX_LAG_CYCLES = 5


class RobotServer(ServerControl):
    """One robot on zenoh. Not thread-safe: call :meth:`run` from one thread."""

    def __init__(
        self,
        session: zenoh.Session,
        robot_id: str,
        backend: Backend,
        clock: str = "realtime",
        speedup: float = 1.0,
        watchdog: float = 2.0,
        cycle: float | None = None,
        on_step: Callable[[StepResult], None] | None = None,
        wake: threading.Event | None = None,
        lease: float = 120.0,
    ) -> None:
        """``wake``: set whenever a command or control change is queued (a loop serving many
        robots waits on one event for all of them, server/multi.py). ``lease``: a realtime
        holder silent this long (s) loses control, as if it had closed (0: never); the
        watchdog has stopped the robot long before. In lockstep a holder may be silent."""
        if clock not in ("realtime", "lockstep"):
            raise ValueError(f"clock must be realtime or lockstep, got {clock!r}")
        if clock == "lockstep" and backend.kind != "sim":
            raise ValueError("only a simulator can run in lockstep")
        if speedup <= 0:
            raise ValueError(f"speedup must be positive, got {speedup}")
        self.session = session
        self.robot_id = keys.check_id(robot_id)
        self.backend = backend
        self.clock = clock
        self.speedup = speedup
        self.watchdog = watchdog
        self.lease = lease
        self.on_step = on_step
        self._wake = wake
        self.stats = ServerStats()
        self.holder: str | None = None
        self._holder_token: str | None = None  # the holder's control token key
        # Waits on a threading.Event, not a SimpleQueue: CPython's SimpleQueue.get(timeout=...)
        # blocks until the next put when a signal's handling outlasts its deadline (a SIGTERM
        # landing in the idle poll hung the lockstep loop for good: docs/DEPLOY.md, "Stopping")
        self._inbox = Inbox(wake)
        #: Cycles the holder's SIM_STEPs asked for that have not run yet.
        self._pending = 0
        #: A command being prepared off the loop (a world file loading): the command, the
        #: worker's result box and its done flag. The holder's next commands wait for it.
        self._loading: tuple[Command, dict[str, Any], threading.Event] | None = None
        #: The rest of the batch whose command started the load, run after it.
        self._after_load: list[Command] = []
        self._bad_events = (0.0, 0)  # (second, refusal events of bad payloads in it)
        self._log_refused = RateLog(log, logging.INFO)
        self._log_bad = RateLog(log, logging.WARNING)
        self._log_estop = RateLog(log, logging.WARNING)
        self._last_cmd = time.monotonic()
        self._tripped = False
        self._event_n = 0
        info = backend.info(robot_id, clock)
        self.cycle = cycle if cycle is not None else info.cycle
        self._info_bytes = b""
        self._world_bytes: bytes | None = None
        self._refresh_descriptions()
        self._entities: list[Any] = []
        self._last_sip: Sip | None = None
        self._sip_t = 0.0
        self._info_version = getattr(backend, "info_version", 0)
        self._awaiting_reply = False
        self._latency: deque[float] = deque(maxlen=LATENCY_SAMPLES)
        #: How late each realtime cycle started against its schedule (s): the loop's jitter.
        self._late: deque[float] = deque(maxlen=LATENCY_SAMPLES)

    def _check_watchdog(self) -> None:
        # in lockstep the robot moves only when its holder steps it: a silent client leaves it
        # standing, and a stop timed by the wall clock (a slow decision, a slow fsync) would
        # turn the run into another run (tests/integration/test_server_faults.py)
        if self.clock == "lockstep":
            return
        silent = time.monotonic() - self._last_cmd
        if self.holder is not None and 0 < self.lease < silent:
            log.warning("robot %s: %r silent for %.0f s, control released", self.robot_id,
                        self.holder, silent)  # fmt: skip
            self._release(f"silent for {self.lease:g} s")
            return
        if self._tripped or self.watchdog <= 0:
            return
        if silent > self.watchdog:
            sip = self._last_sip
            moving = self.holder is not None or (
                sip is not None and (abs(sip.v) > 1e-6 or abs(sip.w) > 1e-6)
            )
            if moving:
                self._tripped = True
                self.stats.watchdog_stops += 1
                self.backend.stop()
                log.warning("watchdog: no command for %.1f s, robot stopped", self.watchdog)
                self._event(EventKind.WATCHDOG, client=self.holder, period=self.watchdog)

    def _fault(self, e: Exception) -> None:
        """A backend bug or a dead device: stop, tell, keep serving."""
        self.stats.faults += 1
        if self.stats.faults <= 10 or self.stats.faults % 1000 == 0:
            log.error("robot %s: backend step failed", self.robot_id, exc_info=e)
        try:
            self.backend.stop()
        except Exception:
            pass
        self._event(EventKind.FAULT, message=f"{type(e).__name__}: {e}")

    def _step(self, out: StepResult | None = None) -> None:
        """One cycle: step the backend (or take ``out``, a cycle stepped by the caller), publish."""
        if out is None:
            try:
                out = self.backend.step()
            except Exception as e:
                self._fault(e)
                return
        self.stats.steps += 1
        version = getattr(self.backend, "info_version", 0)
        if version != self._info_version:  # e.g. a bridge learnt the robot's identity
            self._info_version = version
            self._refresh_descriptions()
        self._publish(out)
        if self.on_step is not None:
            try:
                self.on_step(out)
            except Exception:  # an attached endpoint must not stop the robot loop
                log.exception("robot %s: on_step hook failed", self.robot_id)

    # ------------------------------------------------------------ driven by another loop

    # A process serving many robots (server/multi.py) runs one loop for all of them and drives
    # each robot's server through these; ``run`` below is the same sequence for one robot.

    def open(self) -> None:
        """Declare the zenoh entities and start the watchdog period."""
        self._declare()
        self._last_cmd = time.monotonic()

    def close(self) -> None:
        self._undeclare()

    def poll(self, block: float | None = None) -> int:
        """Handle the queued commands; return how many SIM_STEP cycles are pending (run them
        one a turn with :meth:`take_step`, polling between)."""
        return self._drain(block)

    def check_watchdog(self) -> None:
        self._check_watchdog()

    def publish_step(self, out: StepResult) -> None:
        """Count and publish a cycle the caller stepped itself (a batched step)."""
        self._step(out)

    def publish_state(self) -> None:
        """Publish the current state without stepping (a lockstep server's initial state)."""
        self._publish(self.backend.observe())

    def fault(self, e: Exception) -> None:
        """The caller's step of this robot raised ``e``: stop the robot, publish FAULT."""
        self._fault(e)

    # ------------------------------------------------------------ the loop

    def run(self, stop: threading.Event) -> None:
        """Serve until ``stop`` is set. Declares and undeclares its zenoh entities itself."""
        self._declare()
        log.info(
            "robot %s (%s) serving, clock %s, cycle %.3f s",
            self.robot_id,
            self.backend.kind,
            self.clock,
            self.cycle,
        )
        try:
            self._last_cmd = time.monotonic()
            if self.clock == "lockstep":
                self._run_lockstep(stop)
            else:
                self._run_realtime(stop)
        finally:
            self._undeclare()
            log.info(
                "robot %s stopped: %d steps, %d commands, %d bad packets, %d refused",
                self.robot_id,
                self.stats.steps,
                self.stats.commands,
                self.stats.bad_packets,
                self.stats.refused,
            )

    def _run_realtime(self, stop: threading.Event) -> None:
        period = self.cycle / self.speedup
        next_t = time.monotonic()
        while not stop.is_set():
            self._late.append(max(0.0, time.monotonic() - next_t))
            self._drain()
            self._check_watchdog()
            self._step()
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0:
                stop.wait(delay)
            elif delay < -MAX_LAG_CYCLES * period:
                next_t = time.monotonic()

    def _run_lockstep(self, stop: threading.Event) -> None:
        self._publish(self.backend.observe())  # the initial state, for a client to decide on
        while not stop.is_set():
            # one step a turn: an E-stop, a vanished holder or the stop flag between any two
            self._drain(block=None if self._pending else IDLE_POLL_S)
            if self.take_step():
                self._step()
            self._check_watchdog()
