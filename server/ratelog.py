"""Logging at a bounded rate: what a peer can trigger at will must not fill the disk.

``RateLog(log, logging.WARNING)`` logs the first :data:`BURST` messages, then at most one every
:data:`PERIOD` seconds, each saying how many were left out since the last one::

    bad = RateLog(log, logging.WARNING)
    bad("bad command payload #%d: %s", n, why)
"""

from __future__ import annotations

import logging
import time

#: Messages logged before the rate limit applies.
BURST = 10
#: Seconds between two messages after the burst.
PERIOD = 10.0


class RateLog:
    """A logger's messages at one level, at most one per ``period`` after ``burst``."""

    def __init__(
        self, log: logging.Logger, level: int, burst: int = BURST, period: float = PERIOD
    ) -> None:
        self.log = log
        self.level = level
        self.burst = burst
        self.period = period
        self.logged = 0
        #: Messages left out since the last one logged.
        self.suppressed = 0
        self._last = -float("inf")

    def __call__(self, msg: str, *args: object) -> bool:
        """Log ``msg % args`` unless the rate is spent; True if it was logged."""
        now = time.monotonic()
        if self.logged >= self.burst and now - self._last < self.period:
            self.suppressed += 1
            return False
        if self.suppressed:
            msg = f"{msg} (and {self.suppressed} more like it left out)"
            self.suppressed = 0
        self.logged += 1
        self._last = now
        self.log.log(self.level, msg, *args)
        return True
