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
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import msgpack
import zenoh

from hsoc.protocol import (
    SHARED_COMMANDS,
    SIM_COMMANDS,
    Cmd,
    Command,
    CommandBatch,
    Event,
    EventKind,
    ProtocolError,
    RangeScan,
    RobotInfo,
    Sip,
    WorldDescription,
    decode,
    encode,
    keys,
)

from .inbox import MAX_COMMAND_BYTES, Inbox
from .ratelog import RateLog

log = logging.getLogger(__name__)

#: Longest a lockstep loop waits on its queue before it re-checks the watchdog and stop flag.
IDLE_POLL_S = 0.05
#: A realtime loop this far behind schedule re-bases its clock instead of running to catch up.
MAX_LAG_CYCLES = 5
#: SIP->command latencies kept for the stats queryable's percentiles.
LATENCY_SAMPLES = 10_000
#: Messages handled per loop turn at most (every sender's turn comes within it; the rest wait).
DRAIN_BUDGET = 256
#: Refusal events for undecodable payloads a second at most (the rest are only counted).
BAD_EVENTS_PER_S = 50
#: The longest text of a sender's an event repeats (a client name, a refusal's reason).
ECHO_CHARS = 400
#: The least deceleration a holder may set (SETA/SETRA with a negative argument): STOP, E-stop
#: and the watchdog slow the robot at the deceleration set, and one set near 0 would let it
#: coast on (0.5 m/s stops within 1.25 m at 0.1 m/s^2; 1.7 rad/s within 5 s at 0.35 rad/s^2).
MIN_DECEL = 0.1
MIN_ROT_DECEL = 0.35


def clip(text: object, n: int = ECHO_CHARS) -> str:
    """``text`` as a string of at most ``n`` characters (an echo must not carry a payload)."""
    t = text if isinstance(text, str) else repr(text)
    return t if len(t) <= n else f"{t[: n - 25]}... ({len(t)} characters)"


_WORLD_CHANGING = frozenset(
    {Cmd.SIM_LOAD_WORLD, Cmd.SIM_RESET, Cmd.SIM_SET_POSE, Cmd.GOAL, Cmd.SIM_CONFIGURE}
)


class StepResult(Protocol):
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


@dataclass(slots=True)
class ServerStats:
    """Counters a person (or the dashboard) can read to see what happened."""

    steps: int = 0
    commands: int = 0
    bad_packets: int = 0
    refused: int = 0
    watchdog_stops: int = 0
    faults: int = 0
    last_bad: str = ""
    by_cmd: dict[str, int] = field(default_factory=dict)
    bad_senders: int = 0  # messages on a command key whose last chunk is not a client name


class RobotServer:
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

    # ------------------------------------------------------------ zenoh plumbing

    def _declare(self) -> None:
        s, rid = self.session, self.robot_id
        telemetry_cc = (
            zenoh.CongestionControl.BLOCK
            if self.clock == "lockstep"
            else zenoh.CongestionControl.DROP
        )
        self._pub_sip = s.declare_publisher(
            keys.sip(rid), congestion_control=telemetry_cc, express=keys.EXPRESS
        )
        self._pub_ranges: dict[str, Any] = {}
        self._telemetry_cc = telemetry_cc
        self._pub_event = s.declare_publisher(
            keys.event(rid), congestion_control=zenoh.CongestionControl.BLOCK, express=keys.EXPRESS
        )
        inbox = self._inbox

        def on_cmd(sample: zenoh.Sample) -> None:
            sender = str(sample.key_expr).rsplit("/", 1)[-1]
            size = len(sample.payload)
            if size > MAX_COMMAND_BYTES:
                inbox.put(sender, "cmd", None, size)  # counted, never read
            else:
                data = (sample.payload.to_bytes(), time.perf_counter())
                inbox.put(sender, "cmd", data, size, keep=self.holder)

        def on_estop(sample: zenoh.Sample) -> None:
            inbox.put_estop(str(sample.key_expr).rsplit("/", 1)[-1])  # the payload is not read

        def on_control(sample: zenoh.Sample) -> None:
            inbox.put_control(
                str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT, self._holder_token
            )

        self._entities = [
            self._pub_sip,
            self._pub_event,
            s.declare_subscriber(keys.cmd(rid, "*"), on_cmd),
            s.declare_subscriber(keys.estop(rid, "*"), on_estop),
            s.liveliness().declare_subscriber(keys.control(rid), on_control, history=True),
            s.declare_queryable(keys.info(rid), self._on_info_query),
            s.declare_queryable(keys.world(rid), self._on_world_query),
            s.declare_queryable(keys.stats(rid), self._on_stats_query),
            s.declare_queryable(keys.stats_reset(rid), self._on_stats_reset_query),
        ]
        self._token = s.liveliness().declare_token(keys.alive(rid))

    def _undeclare(self) -> None:
        for ent in [*self._entities, *self._pub_ranges.values(), getattr(self, "_token", None)]:
            if ent is None:
                continue
            try:
                ent.undeclare()
            except Exception:  # the session may already be closed; nothing left to release
                pass
        self._entities = []
        self._pub_ranges = {}

    def _on_info_query(self, query: zenoh.Query) -> None:
        query.reply(query.key_expr, self._info_bytes)

    def _on_world_query(self, query: zenoh.Query) -> None:
        data = self._world_bytes
        if data is None:
            query.reply_err(b"this robot has no world description (not a simulator)")
        else:
            query.reply(query.key_expr, data)

    def _on_stats_query(self, query: zenoh.Query) -> None:
        query.reply(query.key_expr, msgpack.packb(self.stats_snapshot()))

    def _on_stats_reset_query(self, query: zenoh.Query) -> None:
        query.reply(query.key_expr, msgpack.packb(self.stats_snapshot()))
        self._latency.clear()  # (deque.clear is atomic; the loop only appends)
        self._late.clear()

    def stats_snapshot(self) -> dict[str, object]:
        """Counters, SIP->command latency percentiles (µs) and, in real time, how late cycles
        started against their schedule (ms: the loop's jitter), as plain values."""
        st = self.stats
        lat = sorted(self._latency)
        pct = (
            {
                f"latency_p{p}_us": round(lat[min(len(lat) - 1, int(len(lat) * p / 100))] * 1e6, 1)
                for p in (50, 90, 99)
            }
            if lat
            else {}
        )
        late = sorted(self._late)
        if late:
            pct |= {
                f"cycle_late_p{p}_ms": round(
                    late[min(len(late) - 1, int(len(late) * p / 100))] * 1e3, 3
                )
                for p in (50, 99)
            }
            pct["cycle_late_max_ms"] = round(late[-1] * 1e3, 3)
            pct["cycle_samples"] = len(late)
        return {
            "v": 1,
            "robot": self.robot_id,
            "steps": st.steps,
            "commands": st.commands,
            "bad_packets": st.bad_packets,
            "refused": st.refused,
            "watchdog_stops": st.watchdog_stops,
            "faults": st.faults,
            "last_bad": st.last_bad,
            "by_cmd": dict(st.by_cmd),
            "bad_senders": st.bad_senders,
            "inbox_dropped": self._inbox.dropped,
            "inbox_oversize": self._inbox.oversize,
            "inbox_control_dropped": self._inbox.control_dropped,
            "inbox_queued": self._inbox.queued(),
            "steps_pending": self._pending,
            "holder": self.holder,
            "latency_samples": len(lat),
            **pct,
        }

    def _refresh_descriptions(self) -> None:
        """Re-encode info/world; the queryable callbacks read these bytes (atomic swap)."""
        self._info_bytes = encode(self.backend.info(self.robot_id, self.clock))
        w = self.backend.world()
        self._world_bytes = None if w is None else encode(w)

    # ------------------------------------------------------------ publishing

    def _publish(self, out: StepResult) -> None:
        for ev in out.events:
            self._put_event(ev)
        for scan in out.scans:
            pub = self._pub_ranges.get(scan.device)
            if pub is None:
                pub = self.session.declare_publisher(
                    keys.ranges(self.robot_id, scan.device),
                    congestion_control=self._telemetry_cc,
                    express=keys.EXPRESS,
                )
                self._pub_ranges[scan.device] = pub
            pub.put(encode(scan))
        out.sip.controller = self.holder
        out.sip.nev = self._event_n
        data = encode(out.sip)
        self._sip_t = time.perf_counter()  # before put: a local subscriber may answer within it
        self._pub_sip.put(data)
        self._awaiting_reply = True
        self._last_sip = out.sip

    def _put_event(self, ev: Event) -> None:
        self._event_n += 1
        ev.n = self._event_n
        self._pub_event.put(encode(ev))

    def _event(self, kind: EventKind, **data: object) -> None:
        seq = self._last_sip.seq if self._last_sip is not None else 0
        t = self._last_sip.t if self._last_sip is not None else 0.0
        self._put_event(Event(seq=seq, t=t, kind=kind, data=dict(data)))

    # ------------------------------------------------------------ commands

    def _refuse(self, client: str, reason: str, cmd: str | None = None) -> None:
        self.stats.refused += 1
        client, reason = clip(client, 64), clip(reason)
        self._log_refused("refused %s from %r: %s", cmd or "payload", client, reason)
        self._event(EventKind.REFUSED, client=client, cmd=cmd, reason=reason)

    def _bad(self, sender: str, why: str) -> None:
        """A payload that does not decode: counted, logged at a bounded rate, and answered with
        a refusal event, at most :data:`BAD_EVENTS_PER_S` a second (a flood of garbage must
        not become a flood of events)."""
        self.stats.bad_packets += 1
        self.stats.last_bad = clip(why)
        self._log_bad("bad command payload #%d: %s", self.stats.bad_packets, self.stats.last_bad)
        second = float(int(time.monotonic()))
        at, n = self._bad_events
        n = n + 1 if at == second else 1
        self._bad_events = (second, n)
        if n <= BAD_EVENTS_PER_S:
            self._refuse(sender, f"bad command payload: {why}")
        else:
            self.stats.refused += 1

    def _handle_payload(self, sender: str, data: bytes, arrived: float) -> None:
        """Handle one command payload from the client ``sender`` (its key's last chunk)."""
        if self._awaiting_reply:  # the first command after a SIP: the loop's latency
            self._awaiting_reply = False
            self._latency.append(arrived - self._sip_t)
        try:
            keys.check_id(sender, "client name")
        except ValueError:
            self.stats.bad_senders += 1
            self._bad("", f"the command key's last chunk {clip(sender, 64)!r} is not a client name")
            return
        try:
            c = decode(data)
            if not isinstance(c, Command | CommandBatch):
                raise ProtocolError(f"expected a cmd or cmds packet, got {type(c).__name__}")
            if c.client and c.client != sender:
                raise ProtocolError(
                    f"the payload names client {c.client!r} but came on {sender!r}'s key"
                )
        except ProtocolError as e:
            self._bad(sender, str(e))
            return
        c.client = sender
        self._run_commands([c] if isinstance(c, Command) else c.commands())

    def _run_commands(self, cmds: list[Command]) -> None:
        """Handle ``cmds`` in order; those after one that starts a load off the loop wait for
        the load (:meth:`_finish_prepared` runs them), as the holder's later messages do."""
        for i, one in enumerate(cmds):
            before = self._loading
            self._handle_command(one)
            if self._loading is not None and self._loading is not before:
                self._after_load = cmds[i + 1 :]
                return

    def _handle_command(self, c: Command) -> None:
        name = c.cmd.name
        if c.cmd == Cmd.OPEN:
            if self.holder in (None, c.client):
                if not c.client:
                    self._refuse(c.client, "OPEN needs a client name", name)
                    return
                self.holder = c.client
                self._holder_token = keys.control(self.robot_id, c.client)
                self._note_valid()
                self._event(EventKind.CONTROL, client=c.client, granted=True)
                self._publish(self.backend.observe())  # a fresh state for the new controller
            else:
                self._refuse(c.client, f"robot is controlled by {self.holder!r}", name)
            return
        if c.cmd == Cmd.E_STOP and c.client and c.client != self.holder:
            self._emergency_stop(c)
            return
        if c.client != self.holder or self.holder is None:
            if c.cmd in SHARED_COMMANDS:
                return
            why = (
                "no client holds control: send OPEN first"
                if self.holder is None
                else f"robot is controlled by {self.holder!r}"
            )
            self._refuse(c.client, why, name)
            return
        if c.cmd == Cmd.CLOSE:
            self._release("closed")
            return
        if c.cmd in SIM_COMMANDS and self.backend.kind != "sim":
            self._refuse(c.client, f"{name} needs a simulator; this robot is a {self.backend.kind}")
            return
        self.stats.commands += 1
        self.stats.by_cmd[name] = self.stats.by_cmd.get(name, 0) + 1
        self._note_valid()
        if c.cmd == Cmd.SIM_STEP:
            if self.clock != "lockstep":
                self._refuse(c.client, "SIM_STEP needs --clock lockstep", name)
                return
            self._pending += int(c.arg) if isinstance(c.arg, int) else 1
            return
        floor = MIN_DECEL if c.cmd == Cmd.SETA else MIN_ROT_DECEL if c.cmd == Cmd.SETRA else None
        if floor is not None and isinstance(c.arg, float | int) and -floor < c.arg < 0:
            self._refuse(
                c.client,
                f"a deceleration of {-c.arg:g} is under the floor of {floor:g} (STOP and the "
                "watchdog would let the robot coast)",
                name,
            )
            return
        prepare = getattr(self.backend, "prepare", None)
        if prepare is not None:
            try:
                work = prepare(c)
            except ValueError as e:
                self._refuse(c.client, str(e), name)
                return
            if work is not None:
                self._prepare_off_loop(c, work)
                return
        try:
            self.backend.apply(c)
        except ValueError as e:
            self._refuse(c.client, str(e), name)
            return
        if c.cmd in _WORLD_CHANGING:
            self._refresh_descriptions()
            self._publish(self.backend.observe())  # the new state and its RESET/TARGET events

    def _prepare_off_loop(self, c: Command, work: Callable[[], Callable[[], None]]) -> None:
        """Run ``work`` (reading a world file) on a thread; :meth:`_finish_prepared` applies
        what it returns on the loop. An answer always comes: the new state or a refusal."""
        box: dict[str, Any] = {}
        done = threading.Event()
        name = c.cmd.name

        def run() -> None:
            try:
                box["commit"] = work()
            except ValueError as e:
                box["error"] = str(e)
            except RecursionError:
                box["error"] = f"{name}: the file nests too deeply to be a world"
            except MemoryError:
                box["error"] = f"{name}: the file is too large to be a world"
            except Exception as e:  # a loader's bug must not leave the client unanswered
                log.exception("robot %s: %s failed", self.robot_id, name)
                box["error"] = f"{name}: the file could not be loaded ({type(e).__name__})"
            finally:
                done.set()
                self._inbox.poke()

        self._loading = (c, box, done)
        self.backend.stop()  # the world is about to change: stand still until it has
        threading.Thread(target=run, name=f"{self.robot_id}-{name.lower()}", daemon=True).start()

    def _finish_prepared(self) -> None:
        if self._loading is None or not self._loading[2].is_set():
            return
        c, box, _ = self._loading
        self._loading = None
        rest, self._after_load = self._after_load, []
        self._commit_prepared(c, box)
        if c.client == self.holder:
            self._note_valid()  # the wait was ours, not the client's silence
            self._run_commands(rest)

    def _commit_prepared(self, c: Command, box: dict[str, Any]) -> None:
        name = c.cmd.name
        if c.client != self.holder:
            self._refuse(c.client, f"{name}: control changed while it was prepared", name)
            return
        if "error" in box:
            self._refuse(c.client, box["error"], name)
            return
        try:
            box["commit"]()
        except ValueError as e:
            self._refuse(c.client, str(e), name)
            return
        self._refresh_descriptions()
        self._publish(self.backend.observe())  # the new state and its RESET/TARGET events

    def _estop_key(self, who: str) -> None:
        """An E-stop on the robot's E-stop key, the holder's own too: :meth:`_emergency_stop`.
        Read before anything queued, it ends control, so what the holder sent before it (steps,
        an ENABLE) is refused after it instead of driving on."""
        try:
            keys.check_id(who, "client name")
        except ValueError:
            who = "?"  # a key chunk no client has, or more E-stoppers than remembered
        self._emergency_stop(Command(Cmd.E_STOP, None, client=who))

    def _emergency_stop(self, c: Command) -> None:
        """E_STOP from a client that does not hold control (or on the E-stop key): any client
        may stop the robot.

        An emergency stop that only the controlling client could send would not be one (the
        dashboard's E-stop must work whoever drives). The robot stops and the holder loses
        control, so its next motion commands are refused instead of driving on.
        """
        by = c.client
        self.stats.commands += 1
        self.stats.by_cmd["E_STOP"] = self.stats.by_cmd.get("E_STOP", 0) + 1
        self._log_estop("robot %s: emergency stop by %r", self.robot_id, by)
        try:
            self.backend.apply(c)
        except Exception:
            log.exception("robot %s: backend refused E_STOP; stopping instead", self.robot_id)
        self.backend.stop()
        if self.holder is not None:
            self._release(f"emergency stop by {by!r}")

    def _note_valid(self) -> None:
        self._last_cmd = time.monotonic()
        if self._tripped:
            self._tripped = False
            self.backend.resume()
            self._event(EventKind.RESUME, client=self.holder)

    def _release(self, reason: str) -> None:
        who = self.holder
        self.holder = None
        self._holder_token = None
        self._pending = 0  # the steps it asked for go with it
        self.backend.stop()
        log.info("control released by %r (%s)", who, reason)
        self._event(EventKind.CONTROL, client=who, granted=False, reason=reason)

    def _handle_control(self, key: str, alive: bool) -> None:
        client = key.rsplit("/", 1)[-1]
        if not alive and client == self.holder:
            self._release("client vanished")

    def submit(self, cmd: Command) -> bool:
        """Queue a decoded command from a client that is not on zenoh (the MobileSim TCP
        endpoint); False if the inbox dropped it. Thread-safe; the loop thread handles it
        exactly as a command from zenoh: ``cmd.client`` takes control with OPEN, is refused
        while another client holds it, and feeds the watchdog."""
        return self._inbox.put(cmd.client, "local", cmd, keep=self.holder)

    def _drain(self, block: float | None = None) -> int:
        """Handle what is queued, at most :data:`DRAIN_BUDGET` messages, every sender in turn;
        wait up to ``block`` s for something first. While the holder's steps are pending its
        later commands stay queued. Returns the steps pending."""
        self._finish_prepared()
        if block and not self._inbox.wait(block):
            return self._pending
        self._finish_prepared()
        for who in self._inbox.take_estops():  # first, whatever else waits
            self._estop_key(who)
        for _ in range(DRAIN_BUDGET):
            busy = self._pending or self._loading is not None
            got = self._inbox.take(skip=self.holder if busy else None)
            if got is None:
                break
            sender, kind, payload, seq = got
            for key, alive in self._inbox.take_control(before=seq):  # in arrival order
                self._handle_control(key, alive)
            try:
                if kind == "cmd":
                    if payload is not None:  # None: dropped for its size, counted by the inbox
                        self._handle_payload(sender, *payload)
                elif kind == "local":
                    self._handle_command(payload)
            except Exception:  # a bug in a backend must not kill the robot loop
                log.exception("error handling %s", kind)
                self.stats.refused += 1
        for key, alive in self._inbox.take_control():
            self._handle_control(key, alive)
        return self._pending

    def take_step(self) -> bool:
        """Take one pending step (the caller steps the robot); False if none is pending."""
        if self._pending <= 0:
            return False
        self._pending -= 1
        if not self._pending:
            self._inbox.poke()  # the holder's next commands, held while the steps ran
        return True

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
