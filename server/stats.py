"""What a robot server counts, and the percentiles of its loop's timing it reports.

:class:`ServerStats` holds the counters; the server keeps the last :data:`LATENCY_SAMPLES`
SIP->command latencies and cycle lateness samples, which :func:`timing_percentiles` summarises
for the stats queryable (``server/zenoh_io.py``).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

#: SIP->command latencies kept for the stats queryable's percentiles.
LATENCY_SAMPLES = 10_000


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


def timing_percentiles(
    latency: Iterable[float], late: Iterable[float]
) -> tuple[int, dict[str, float | int]]:
    """The number of latency samples and the percentiles: SIP->command latency (µs) and, if any
    cycles were timed, how late they started against their schedule (ms: the loop's jitter)."""
    lat = sorted(latency)
    pct: dict[str, float | int] = (
        {
            f"latency_p{p}_us": round(lat[min(len(lat) - 1, int(len(lat) * p / 100))] * 1e6, 1)
            for p in (50, 90, 99)
        }
        if lat
        else {}
    )
    lateness = sorted(late)
    if lateness:
        pct |= {
            f"cycle_late_p{p}_ms": round(
                lateness[min(len(lateness) - 1, int(len(lateness) * p / 100))] * 1e3, 3
            )
            for p in (50, 99)
        }
        pct["cycle_late_max_ms"] = round(lateness[-1] * 1e3, 3)
        pct["cycle_samples"] = len(lateness)
    return len(lat), pct
