"""Stopping on SIGTERM/SIGINT, and saying so when stopping hangs.

Python runs a signal handler only when the main thread is back in the interpreter. A main thread
blocked inside native code (a zenoh ``put`` waiting on a congested link, a ``get``) would leave a
SIGTERM unanswered, silently, until that call returns. So the C-level handler's wake-up byte
(:func:`signal.set_wakeup_fd`) is read by a small thread, which:

- sets the ``stop`` event and logs ``SIGTERM: stopping`` at once, wherever the main thread is
  (the Python-level handler never sets it: an ``Event.set()`` in a handler deadlocks when the
  signal lands while the main thread holds that event's lock inside ``stop.wait()``; it only
  writes a marked byte of its own to the same pipe, a second path for a signal whose wake-up
  byte is lost, which is logged as the fault it is);
- if the process has not finished stopping ``stuck_after`` seconds later, logs an error and
  prints every thread's stack to stderr (the place it hangs, for the bug report);
- on another SIGTERM/SIGINT once stopping has taken ``stuck_after`` seconds, exits at once with
  status 128 + the signal number, the shell's convention: the escape from a shutdown that
  hangs. What was not yet saved is then lost (saved files are never half-written: they are
  written atomically). Before that a repeated signal (an impatient second Ctrl-C while a run's
  learned state and record are being saved) only says to wait: an orderly stop loses nothing.

``kill -USR1 PID`` prints the stacks at any time (:func:`faulthandler.register`, in ``main``).
"""

from __future__ import annotations

import contextlib
import faulthandler
import logging
import os
import signal
import sys
import threading
import time
from types import FrameType
from typing import Any

log = logging.getLogger("hsoc")

#: Seconds after the first signal before a shutdown still in progress is reported as stuck.
STUCK_AFTER_S = 5.0

SIGNALS = (signal.SIGTERM, signal.SIGINT)

#: Seconds a signal seen only by Python's handler waits for its wake-up byte before the byte's
#: loss is logged as the fault it is.
WAKEUP_GRACE_S = 0.05

#: Set in the byte the Python-level handler writes (signal numbers are below 128).
_FROM_PYTHON = 0x80


class SignalGuard:
    """SIGTERM/SIGINT set ``stop``; see the module docstring. Install from the main thread."""

    def __init__(self, stop: threading.Event, stuck_after: float = STUCK_AFTER_S) -> None:
        self.stop = stop
        self.stuck_after = stuck_after
        #: The signals received so far, in order.
        self.received: list[int] = []
        #: Per signal, how many wake-up bytes the C handler wrote, and how many times Python's
        #: handler ran (a signal is received once it has either).
        self.via_wakeup: dict[int, int] = {}
        self.via_python: dict[int, int] = {}
        self._first_at = 0.0
        self._finished = threading.Event()
        self._old_handlers: dict[int, Any] = {}
        self._old_fd = -1
        self._w = -1
        self._installed = False

    def install(self) -> SignalGuard:
        r, w = os.pipe()
        os.set_blocking(w, False)  # neither handler may ever block on it

        def handler(signum: int, frame: FrameType | None) -> None:
            # Runs in the main thread between two bytecodes, which may be inside ``stop.wait()``
            # holding the event's (non-reentrant) lock: setting ``stop`` here could deadlock. It
            # only tells the watcher, a second time (the C handler's wake-up byte is the first):
            # a signal whose wake-up byte never came still stops the process.
            if self._installed:
                with contextlib.suppress(OSError):
                    os.write(w, bytes([signum | _FROM_PYTHON]))

        self._w = w
        # the wake-up fd before the handlers: no signal is caught without reaching the watcher
        self._old_fd = signal.set_wakeup_fd(w, warn_on_full_buffer=False)
        self._installed = True
        for sig in SIGNALS:
            self._old_handlers[sig] = signal.signal(sig, handler)
        threading.Thread(target=self._watch, args=(r,), name="hsoc-signals", daemon=True).start()
        return self

    def finish(self) -> None:
        """The process has stopped what it was doing: no stuck report; signals as before."""
        self._finished.set()
        if not self._installed:
            return
        self._installed = False
        signal.set_wakeup_fd(self._old_fd)
        for sig, old in self._old_handlers.items():
            signal.signal(sig, old)
        os.close(self._w)  # the watcher reads end-of-file and ends

    # ------------------------------------------------------------ the watcher thread

    def _watch(self, r: int) -> None:
        try:
            while True:
                try:
                    data = os.read(r, 64)
                except OSError:
                    return
                if not data:
                    return
                for byte in data:
                    self._on_byte(byte)
        finally:
            with contextlib.suppress(OSError):
                os.close(r)

    def _on_byte(self, byte: int) -> None:
        """One byte from the pipe: the C handler's wake-up byte (the signal number) or the
        Python handler's (the number with :data:`_FROM_PYTHON` set). Each signal delivered
        brings one of each, in either order (the main thread may run the Python handler before
        the thread that caught the signal writes its byte), and Python runs its handler once for
        several deliveries that land before it can: so the signals received are the larger of
        the two counts, and each is acted on once."""
        signum = byte & ~_FROM_PYTHON
        if signum not in SIGNALS:
            return
        counts = self.via_python if byte & _FROM_PYTHON else self.via_wakeup
        counts[signum] = counts.get(signum, 0) + 1
        seen = max(self.via_wakeup.get(signum, 0), self.via_python.get(signum, 0))
        while self.received.count(signum) < seen:
            self._on_signal(signum)

    def _on_signal(self, signum: int) -> None:
        # The watcher never logs or writes itself: a main thread blocked on a full stderr pipe
        # holds the logging lock, and the second signal must still end the process.
        name = signal.Signals(signum).name
        self.received.append(signum)
        if len(self.received) > 1:
            waited = time.monotonic() - self._first_at
            if waited < self.stuck_after:
                _say_soon(
                    f"hsoc: {name}: already stopping ({waited:.1f} s); a signal once stopping "
                    f"has taken {self.stuck_after:.0f} s exits at once\n"
                )
                return
            _say_soon(f"hsoc: {name} again: exiting now\n").join(0.5)
            os._exit(128 + signum)
        self._first_at = time.monotonic()
        self.stop.set()
        report = threading.Thread(target=self._report, args=(signum,), name="hsoc-stopping")
        report.daemon = True
        report.start()

    def _report(self, signum: int) -> None:
        name = signal.Signals(signum).name
        log.info("%s: stopping", name)
        if not self.via_wakeup.get(signum):
            # Python's handler came first: the wake-up byte lags it by microseconds, if at all
            time.sleep(WAKEUP_GRACE_S)
            if not self.via_wakeup.get(signum):
                log.warning(
                    "%s reached Python's signal handler but wrote no wake-up byte (something "
                    "replaced the wake-up fd or the C handler); stopping all the same",
                    name,
                )
        if self._finished.wait(max(0.0, self.stuck_after - (time.monotonic() - self._first_at))):
            return
        log.error(
            "still stopping %.1f s after %s; every thread's stack follows (another %s exits "
            "at once)",
            self.stuck_after,
            name,
            name,
        )
        faulthandler.dump_traceback(file=sys.stderr, all_threads=True)


def _say(text: str) -> None:
    sys.stderr.write(text)
    sys.stderr.flush()


def _say_soon(text: str) -> threading.Thread:
    """Write ``text`` to stderr on a thread of its own (stderr may be blocked)."""
    t = threading.Thread(target=_say, args=(text,), daemon=True)
    t.start()
    return t


_guard: SignalGuard | None = None


def stop_on_signals(stop: threading.Event, stuck_after: float = STUCK_AFTER_S) -> SignalGuard:
    """Install the process's guard (one at a time). ``hsoc``'s commands keep it to the end of
    the process, so a signal while the interpreter exits is handled like one before; code that
    goes on after stopping (a test, an embedding) calls the guard's :meth:`SignalGuard.finish`."""
    global _guard
    if _guard is not None:
        _guard.finish()
    _guard = SignalGuard(stop, stuck_after).install()
    return _guard


def first_signal() -> int | None:
    """The first signal the process's guard received, or None (no guard, or no signal yet)."""
    return _guard.received[0] if _guard is not None and _guard.received else None
