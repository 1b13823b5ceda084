"""``--cpus LIST``: pin a daemon (every thread it has and will start) to some CPUs.

A lockstep cycle bounces between two processes; on a 2-core machine each process that sleeps
and wakes may land on either core with cold caches. Giving the server and the client one core
each keeps both warm: ``hsoc server sim --cpus 0`` and ``hsoc client --cpus 1`` (docs/
PERFORMANCE.md has the measured gain). Linux only (``os.sched_setaffinity``)::

    cpus = parse_cpus("0,2-3")   # {0, 2, 3}
    pin(cpus)                    # this process: the threads it has, and those it starts later

Threads inherit their creator's affinity, so pinning before the zenoh session opens pins
zenoh's runtime threads too; threads already running (numpy's, say) are pinned one by one.
"""

from __future__ import annotations

import argparse
import os


def parse_cpus(text: str) -> set[int]:
    """``"0"``, ``"0,1"``, ``"2-3"``, ``"0,2-3"`` -> a set of CPU numbers (argparse ``type``)."""
    cpus: set[int] = set()
    for part in text.split(","):
        part = part.strip()
        lo_s, sep, hi_s = part.partition("-")
        try:
            lo = int(lo_s)
            hi = int(hi_s) if sep else lo
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r} is not a CPU list (e.g. 0, 0,1 or 0-3)"
            ) from None
        if lo < 0 or hi < lo:
            raise argparse.ArgumentTypeError(f"{text!r}: bad CPU range {part!r}")
        cpus.update(range(lo, hi + 1))
    return cpus


def _describe(cpus: set[int]) -> str:
    return ",".join(str(c) for c in sorted(cpus))


def available() -> set[int]:
    """The CPUs the calling thread may run on now."""
    if not hasattr(os, "sched_getaffinity"):
        return set(range(os.cpu_count() or 1))
    return set(os.sched_getaffinity(0))


#: The CPUs this process was started with (by its parent, taskset or a cgroup): what --cpus may
#: choose from, whatever a pin has narrowed the threads to since.
START = frozenset(available())


def pin(cpus: set[int]) -> None:
    """Pin this process's threads to ``cpus``; SystemExit with the reason if it cannot be."""
    if not hasattr(os, "sched_setaffinity"):
        raise SystemExit("--cpus needs Linux (os.sched_setaffinity); this platform has none")
    allowed = set(START)
    missing = cpus - allowed
    if missing:
        raise SystemExit(
            f"--cpus {_describe(cpus)}: CPU {_describe(missing)} not available here "
            f"(this process was started on {_describe(allowed)})"
        )
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        tids = [0]
    for tid in tids:
        try:
            os.sched_setaffinity(tid, cpus)
        except ProcessLookupError:
            continue  # the thread ended meanwhile
        except OSError as e:
            raise SystemExit(f"--cpus {_describe(cpus)}: cannot pin: {e.strerror or e}") from e


def add_cpus_arg(parser: argparse.ArgumentParser) -> None:
    """The ``--cpus LIST`` option of the daemons."""
    parser.add_argument(
        "--cpus",
        type=parse_cpus,
        default=None,
        metavar="LIST",
        help="pin this process to these CPUs, e.g. 0 or 0,1 or 2-3 (Linux; default: any)",
    )
