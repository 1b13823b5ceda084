"""The robot server's inbox: what zenoh's callbacks hand the robot loop, bounded per sender.

A callback only appends to its sender's queue (the sender is the last chunk of the command key,
``hsoc/robot/<id>/cmd/<client>``, or the name a local endpoint gives); the loop takes the
messages out. Nothing a peer sends can make it grow without bound or starve another sender:

- a command payload over :data:`MAX_COMMAND_BYTES` is dropped in the callback, unread;
- each sender has at most :data:`PER_SENDER` queued messages, at most :data:`MAX_SENDERS`
  senders have messages queued at once and at most :data:`MAX_QUEUED_BYTES` are queued in all;
  past any bound a message is dropped, except that the holder always finds a place;
- the loop takes the senders in turn, one message each, so a flood from one sender delays
  another's next command by one message per flooding sender, not by the flood;
- control changes (a client's liveliness token coming and going) are kept as the last state of
  each token, at most :data:`MAX_CONTROL_KEYS` tokens; the holder's is never dropped.

Every drop is counted (:attr:`Inbox.dropped`, :attr:`Inbox.oversize`); nothing is logged here
(the callbacks run on zenoh's threads). Thread-safe: callbacks put from zenoh's threads, the
loop takes from its own.
"""

from __future__ import annotations

import threading
from collections import OrderedDict, deque
from typing import Any

#: The largest command message read (bytes). A cycle's batch of commands takes well under 1 kB.
MAX_COMMAND_BYTES = 16 * 1024
#: Messages queued per sender; a lockstep client has one in flight, a realtime one one a cycle.
PER_SENDER = 64
#: Senders with messages queued at once (the holder always finds a place).
MAX_SENDERS = 64
#: Senders of E-stops remembered between two loop turns (more stop the robot just the same,
#: under the name ``"?"``).
MAX_ESTOPS = 64
#: Bytes queued at once, every sender's (the holder's are always taken, within PER_SENDER).
MAX_QUEUED_BYTES = 4 * 1024 * 1024
#: Control tokens whose last change is kept until the loop reads it.
MAX_CONTROL_KEYS = 1024


class Inbox:
    """Per-sender bounded queues of ``(kind, payload)`` plus coalesced control changes, each
    numbered in arrival order so that the loop can apply them in that order."""

    def __init__(self, wake: threading.Event | None = None) -> None:
        """``wake``: set on every put (a loop serving many robots waits on one for all)."""
        self._lock = threading.Lock()
        self._ready = threading.Event()
        self._wake = wake
        self._seq = 0
        self._bytes = 0
        self._senders: OrderedDict[str, deque[tuple[int, str, Any, int]]] = OrderedDict()
        self._control: OrderedDict[str, tuple[bool, int]] = OrderedDict()
        self._estops: dict[str, None] = {}  # senders, in arrival order
        #: Messages dropped because their sender's queue, the sender table or the byte budget
        #: was full.
        self.dropped = 0
        #: Command payloads dropped unread for their size.
        self.oversize = 0
        #: Control changes dropped because the token table was full.
        self.control_dropped = 0

    def _signal(self) -> None:
        self._ready.set()
        if self._wake is not None:
            self._wake.set()

    def put(
        self, sender: str, kind: str, payload: Any, size: int = 0, keep: str | None = None
    ) -> bool:
        """Queue ``payload`` (``size`` bytes) from ``sender``; False (and counted) if it was
        dropped. ``keep``: the holder, who finds a place whatever the others have queued."""
        if size > MAX_COMMAND_BYTES:
            with self._lock:
                self.oversize += 1
            return False
        with self._lock:
            q = self._senders.get(sender)
            mine = sender == keep and keep is not None
            if q is None and len(self._senders) >= MAX_SENDERS and not mine:
                self.dropped += 1
                return False
            if (q is not None and len(q) >= PER_SENDER) or (
                self._bytes + size > MAX_QUEUED_BYTES and not mine
            ):
                self.dropped += 1
                return False
            if q is None:
                q = self._senders[sender] = deque()
            self._seq += 1
            q.append((self._seq, kind, payload, size))
            self._bytes += size
        self._signal()
        return True

    def put_control(self, key: str, alive: bool, keep: str | None = None) -> None:
        """Note that the control token ``key`` appeared or vanished (the last change counts).
        ``keep``: the holder's token, kept even when the table is full."""
        with self._lock:
            if key in self._control:
                self._control.move_to_end(key)
            elif len(self._control) >= MAX_CONTROL_KEYS and key != keep:
                self.control_dropped += 1
                return
            self._seq += 1
            self._control[key] = (alive, self._seq)
        self._signal()

    def put_estop(self, sender: str) -> None:
        """Note an E-stop from ``sender``: it is never dropped, whatever else is queued (one per
        sender until the loop takes them; past :data:`MAX_ESTOPS` senders, as ``"?"``)."""
        with self._lock:
            if sender not in self._estops and len(self._estops) >= MAX_ESTOPS:
                sender = "?"
            self._estops[sender] = None
        self._signal()

    def take_estops(self) -> list[str]:
        """The senders of the E-stops noted since the last call, in arrival order."""
        with self._lock:
            got, self._estops = list(self._estops), {}
        return got

    def poke(self) -> None:
        """Wake the loop without a message (work it waits for is done)."""
        self._signal()

    def wait(self, timeout: float) -> bool:
        """Wait up to ``timeout`` s for something to take; True if something may be there."""
        return self._ready.wait(timeout)

    def take_control(self, before: int | None = None) -> list[tuple[str, bool]]:
        """The pending control changes that came before message number ``before`` (every one
        if None), oldest first."""
        with self._lock:
            out = []
            for key, (alive, seq) in list(self._control.items()):
                if before is not None and seq > before:
                    break  # ordered by arrival: the rest came later
                out.append((key, alive))
                del self._control[key]
            if not self._senders and not self._control and not self._estops:
                self._ready.clear()
        return out

    def take(self, skip: str | None = None) -> tuple[str, str, Any, int] | None:
        """The next message ``(sender, kind, payload, number)``, the senders in turn; None when
        there is none to take.

        ``skip``: a sender whose messages stay queued (the holder's, while the steps it asked
        for run or its world loads: its next commands belong after them). Until the next put
        or :meth:`poke`, :meth:`wait` then waits rather than report them again."""
        with self._lock:
            for sender in list(self._senders):
                if sender == skip:
                    continue
                q = self._senders[sender]
                seq, kind, payload, size = q.popleft()
                self._bytes -= size
                if q:
                    self._senders.move_to_end(sender)  # the others go first next time
                else:
                    del self._senders[sender]
                return sender, kind, payload, seq
            if not self._control and not self._estops:  # nothing, or only the skipped sender's
                self._ready.clear()
            return None

    def queued(self) -> int:
        """Messages waiting, every sender's."""
        with self._lock:
            return sum(len(q) for q in self._senders.values())
