"""Stopping on SIGTERM/SIGINT, and saying so when stopping hangs.

Python runs a signal handler only when the main thread is back in the interpreter. A main thread
blocked inside native code (a zenoh ``put`` waiting on a congested link, a ``get``) would leave a
SIGTERM unanswered, silently, until that call returns. So the C-level handler's wake-up byte
(:func:`signal.set_wakeup_fd`) is read by a small thread, which:

- sets the ``stop`` event and logs ``SIGTERM: stopping`` at once, wherever the main thread is
  (the Python-level handler does nothing: an ``Event.set()`` in a handler deadlocks when the
  signal lands while the main thread holds that event's lock inside ``stop.wait()``);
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


class SignalGuard:
    """SIGTERM/SIGINT set ``stop``; see the module docstring. Install from the main thread."""

    def __init__(self, stop: threading.Event, stuck_after: float = STUCK_AFTER_S) -> None:
        self.stop = stop
        self.stuck_after = stuck_after
        #: The signals received so far, in order.
        self.received: list[int] = []
        self._first_at = 0.0
        self._finished = threading.Event()
        self._old_handlers: dict[int, Any] = {}
        self._old_fd = -1
        self._w = -1
        self._installed = False

    def install(self) -> SignalGuard:
        def handler(signum: int, frame: FrameType | None) -> None:
            # Nothing: the watcher thread sets ``stop``. Setting it here could deadlock, since a
            # handler runs between two bytecodes of the main thread, which may be inside
            # ``stop.wait()`` holding the event's (non-reentrant) lock.
            pass

        r, w = os.pipe()
        os.set_blocking(w, False)  # the C handler must never block on it
        for sig in SIGNALS:
            self._old_handlers[sig] = signal.signal(sig, handler)
        self._old_fd = signal.set_wakeup_fd(w, warn_on_full_buffer=False)
        self._w = w
        threading.Thread(target=self._watch, args=(r,), name="hsoc-signals", daemon=True).start()
        self._installed = True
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
                for signum in data:
                    if signum in SIGNALS:
                        self._on_signal(signum)
        finally:
            with contextlib.suppress(OSError):
                os.close(r)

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
        report = threading.Thread(target=self._report, args=(name,), name="hsoc-stopping")
        report.daemon = True
        report.start()

    def _report(self, name: str) -> None:
        log.info("%s: stopping", name)
        if self._finished.wait(self.stuck_after):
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
