"""Control and commands: who holds the robot, and what each message from a client does.

:class:`ServerControl` drains the inbox (server/inbox.py) once per loop turn: E-stops first,
then every sender in turn, at most :data:`DRAIN_BUDGET` messages. A payload is decoded and
checked (its sender is its key's last chunk), then each command is handled: OPEN takes control,
an E_STOP from anyone stops the robot and ends control, the holder's commands go to the backend
(SIM_STEP counts steps for the loop; a world file is loaded off the loop, the holder's next
commands waiting for it), anything else is refused with an event. Undecodable payloads are
counted, logged and refused at a bounded rate; nothing a client sends can stop the loop.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

from hsoc.protocol import (
    SHARED_COMMANDS,
    SIM_COMMANDS,
    Cmd,
    Command,
    CommandBatch,
    EventKind,
    ProtocolError,
    decode,
    keys,
)

from .ratelog import RateLog
from .zenoh_io import ZenohIO

log = logging.getLogger(__name__)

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


class ServerControl(ZenohIO):
    """The control and command handling of :class:`~server.core.RobotServer` (its state is
    the server's, declared below for the type checker and set by ``RobotServer.__init__``)."""

    _loading: tuple[Command, dict[str, Any], threading.Event] | None
    _after_load: list[Command]
    _bad_events: tuple[float, int]
    _log_refused: RateLog
    _log_bad: RateLog
    _log_estop: RateLog
    _last_cmd: float
    _tripped: bool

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
