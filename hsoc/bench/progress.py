"""A plain-text progress bar for the long benches (paper, navigate, ablate)."""

from __future__ import annotations

import math
import sys
import time
from typing import IO


class Progress:
    """A plain-text progress bar on ``stream``: redrawn in place on a terminal, otherwise one
    line every 10% (or nothing with ``quiet``)."""

    def __init__(self, label: str, stream: IO[str] | None = None, quiet: bool = False) -> None:
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.quiet = quiet and not self.tty
        self.t0 = time.monotonic()
        self._last_decile = -1

    def __call__(self, done: int, total: int) -> None:
        """``done`` of ``total`` cells are finished: redraw (a terminal) or print a line."""
        if self.quiet or total <= 0:
            return
        elapsed = time.monotonic() - self.t0
        frac = done / total
        eta = elapsed / frac - elapsed if done else math.nan
        width = 30
        bar = "#" * round(width * frac) + "." * (width - round(width * frac))
        eta_s = f"eta {_clock(eta)}" if done and done < total else ""
        line = f"{self.label} [{bar}] {done}/{total} {_clock(elapsed)} {eta_s}".rstrip()
        if self.tty:
            self.stream.write("\r" + line + ("\n" if done == total else ""))
            self.stream.flush()
            return
        decile = int(frac * 10)
        if decile != self._last_decile:
            self._last_decile = decile
            self.stream.write(line + "\n")
            self.stream.flush()


def _clock(seconds: float) -> str:
    """``m:ss``; ``--:--`` for an unknown (infinite or NaN) time."""
    if not math.isfinite(seconds):
        return "--:--"
    m, s = divmod(int(seconds + 0.5), 60)
    return f"{m}:{s:02d}"
