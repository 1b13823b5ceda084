"""The soak's ear on the robot's keys: every command and event, tallied.

Every message of a client carries the sender's running count ``n``, so holes in the counts
the listener saw (:attr:`Listener.gaps`) prove whether it heard everything the run's client
sent; the soak then compares what it heard with what the server took.
"""

from __future__ import annotations

import queue
from typing import Any

#: Commands the server does not count in ``stats.commands`` (control hand-over).
CONTROL_CMDS = ("OPEN", "CLOSE")


class Listener:
    """The robot's command and event samples, queued by tiny callbacks, tallied by :meth:`drain`."""

    def __init__(self, session: Any, rid: str, client_prefix: str) -> None:
        from hsoc.protocol import keys

        self.prefix = client_prefix
        self._q: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
        self.messages = 0
        self.commands = 0  # individual commands of the run's clients, OPEN/CLOSE aside
        self.control_cmds = 0
        self.other_clients = 0  # messages of other senders (the dashboard, a stray client)
        self.bad = 0
        self.seq: dict[str, tuple[int, int, int]] = {}  # client -> (first n, last n, seen)
        self.events: dict[str, int] = {}
        self.notes: list[dict[str, Any]] = []  # the first refusals and watchdog stops, as heard
        self.refused_control = 0  # refusals of an OPEN/CLOSE (the server counts them as refused)
        self._subs = [
            session.declare_subscriber(keys.cmd(rid), lambda s: self._q.put(("c", _bytes(s)))),
            session.declare_subscriber(keys.event(rid), lambda s: self._q.put(("e", _bytes(s)))),
        ]

    def drain(self) -> None:
        """Decode and tally every sample queued since the last drain."""
        from hsoc.protocol import Command, CommandBatch, Event, ProtocolError, decode

        while True:
            try:
                what, data = self._q.get_nowait()
            except queue.Empty:
                return
            try:
                p = decode(data)
            except ProtocolError:
                self.bad += 1
                continue
            if what == "e" and isinstance(p, Event):
                self.events[str(p.kind)] = self.events.get(str(p.kind), 0) + 1
                if p.kind == "refused" and p.data.get("cmd") in CONTROL_CMDS:
                    self.refused_control += 1
                if p.kind in ("refused", "watchdog") and len(self.notes) < 20:
                    self.notes.append({"kind": str(p.kind), "t": p.t, **p.data})
                continue
            if not isinstance(p, Command | CommandBatch):
                continue
            if not p.client.startswith(self.prefix):
                self.other_clients += 1
                continue
            self.messages += 1
            first, last, seen = self.seq.get(p.client, (p.n, p.n - 1, 0))
            self.seq[p.client] = (min(first, p.n), max(last, p.n), seen + 1)
            for c in p.commands() if isinstance(p, CommandBatch) else [p]:
                if c.cmd.name in CONTROL_CMDS:
                    self.control_cmds += 1
                else:
                    self.commands += 1

    @property
    def gaps(self) -> int:
        """Messages of the run's clients the listener missed (holes in their running count)."""
        return sum(last - first + 1 - seen for first, last, seen in self.seq.values())

    def close(self) -> None:
        """Stop listening (undeclare the subscribers)."""
        for s in self._subs:
            s.undeclare()


def _bytes(sample: Any) -> bytes:
    """A zenoh sample's payload as bytes."""
    return bytes(sample.payload.to_bytes())
