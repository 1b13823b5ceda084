"""``--cpus``: the CPU-list parser, the refusals, and a real pin in a process of its own."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys

import pytest

from hsoc.affinity import START, parse_cpus, pin

pytestmark = pytest.mark.skipif(
    not hasattr(os, "sched_setaffinity"), reason="CPU affinity is Linux-only"
)


@pytest.mark.parametrize(
    ("text", "cpus"),
    [("0", {0}), ("0,1", {0, 1}), ("2-3", {2, 3}), ("0, 2-4", {0, 2, 3, 4}), ("1,1", {1})],
)
def test_cpu_lists_parse(text: str, cpus: set[int]) -> None:
    assert parse_cpus(text) == cpus


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("", "not a CPU list"),
        ("a", "not a CPU list"),
        ("1-", "not a CPU list"),
        ("3-1", "bad CPU range"),
        ("-1", "not a CPU list"),
        ("0,,1", "not a CPU list"),
    ],
)
def test_bad_cpu_lists_are_refused_with_the_reason(text: str, reason: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError, match=reason):
        parse_cpus(text)


def test_a_cpu_this_process_was_not_started_on_is_refused() -> None:
    absent = max(START) + 1
    with pytest.raises(SystemExit, match=f"CPU {absent} not available here"):
        pin({absent})
    assert os.sched_getaffinity(0) == set(START)  # nothing was pinned


def test_pin_moves_every_thread_and_those_started_later() -> None:
    cpu = min(START)
    code = (
        "import os, threading, time\n"
        "ev = threading.Event()\n"
        "early = threading.Thread(target=ev.wait); early.start()\n"
        "from hsoc.affinity import pin\n"
        f"pin({{{cpu}}})\n"
        "late = threading.Thread(target=ev.wait); late.start()\n"
        "tids = [int(t) for t in os.listdir('/proc/self/task')]\n"
        "print(sorted({frozenset(os.sched_getaffinity(t)) for t in tids}, key=len))\n"
        "print(len(tids))\n"
        "ev.set(); early.join(); late.join()\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=30, check=True
    ).stdout.splitlines()
    assert out[0] == f"[frozenset({{{cpu}}})]"  # one mask, the pinned one, on every thread
    assert int(out[1]) >= 3  # main, the thread that ran before the pin, the one started after
