"""``hsoc bench soak``: a short soak as a subprocess, the real processes, its JSON.

The 30-minute figures are in docs/PERFORMANCE.md ("Soak"); here the run lasts 12 s, long enough
for a learning run at 10 Hz, two dashboard viewers, memory samples, and the command accounting
(sent by the run's client, proven gap-free, against what the server took).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from hsoc.bench import procs
from hsoc.bench import soak as bench_soak
from hsoc.bench.soak_listener import Listener

ROOT = Path(__file__).resolve().parent.parent
VIEWERS = 2


def _soak(*args: str, timeout: float = 150) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "hsoc", "bench", "soak", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


@pytest.fixture(scope="module")
def soak() -> dict[str, Any]:
    args = ("--seconds", "12", "--viewers", str(VIEWERS), "--sample", "4", "--json")
    proc = _soak(*args)
    assert proc.returncode == 0, f"rc {proc.returncode}\n{proc.stdout[-2000:]}\n{proc.stderr}"
    result: dict[str, Any] = json.loads(proc.stdout.strip().splitlines()[-1])
    return result


def test_no_command_is_lost_and_the_watchdog_never_fires(soak: dict[str, Any]) -> None:
    c = soak["commands"]
    assert soak["run"]["steps"] >= 80  # 12 s at 10 Hz, less the start
    assert c["sent"] >= soak["run"]["steps"] - 5  # the CM commands every cycle
    assert c["listener_gaps"] == 0  # the listener saw every message the run's client sent
    # every command the run's client sent was taken by the server: applied, or refused with a
    # reason (an OPEN/CLOSE refusal is not one of them: those are counted apart)
    refused = c["server_refused"] - c["refused_control"]
    assert c["server_commands"] + refused + c["server_bad_packets"] == c["sent"]
    assert c["server_bad_packets"] == 0 and c["server_commands"] >= c["sent"] - 2
    assert soak["commands_lost"] == 0
    assert soak["watchdog"] == {"server_stops": 0, "events": 0, "record_events": 0}
    assert soak["watchdog_stops"] == 0
    assert soak["run"]["status"] == "stopped"  # the bench stopped it, over zenoh
    assert soak["run"]["server_losses"] == 0


def test_memory_of_every_process_is_sampled(soak: dict[str, Any]) -> None:
    names = {"server", "client", "web", "viewers"}
    assert set(soak["memory"]) == names
    for name, m in soak["memory"].items():
        assert m["start_mib"] is not None and 10 < m["start_mib"] < 2000, (name, m)
        assert m["end_mib"] is not None and m["peak_mib"] >= max(m["start_mib"], m["end_mib"])
        assert m["cpu_pct"] is not None and m["cpu_pct"] >= 0
    ts = [s["t"] for s in soak["samples"]]
    assert len(ts) >= 4 and ts == sorted(ts) and ts[0] == 0.0
    steps = [s["step"] for s in soak["samples"]]
    assert steps == sorted(steps) and steps[-1] > steps[0]


def test_the_viewers_get_frames(soak: dict[str, Any]) -> None:
    # the dashboard's packages are hsoc dependencies: here the viewers always run (until
    # 2026-12-20 a stale check for httpx, which the tests no longer install, skipped them)
    assert bench_soak.web_available() is None
    assert soak["viewers"] == VIEWERS and soak["viewers_skipped"] is None
    assert len(soak["viewer_results"]) == VIEWERS
    for v in soak["viewer_results"]:
        assert v["connects"] == 1 and v["drops"] == 0
        assert 3.0 < v["fps"] <= 10.5  # the dashboard streams at most 10 Hz per viewer
        assert v["bytes_per_frame"] > 100
    assert soak["viewer_drops"] == 0


def test_through_a_router_nothing_is_lost_either() -> None:
    proc = _soak("--seconds", "6", "--viewers", "0", "--sample", "3", "--router", "--json")
    assert proc.returncode == 0, f"rc {proc.returncode}\n{proc.stdout[-2000:]}\n{proc.stderr}"
    r = json.loads(proc.stdout.strip().splitlines()[-1])
    assert r["router"] is True and set(r["memory"]) == {"router", "server", "client"}
    assert r["run"]["steps"] >= 30 and r["commands"]["sent"] >= 30
    assert r["commands_lost"] == 0 and r["commands"]["listener_gaps"] == 0
    assert r["watchdog_stops"] == 0 and r["viewers"] == 0 and r["viewers_skipped"] is None


def test_bad_arguments_are_refused_with_a_message() -> None:
    proc = _soak("--seconds", "0", timeout=30)
    assert proc.returncode == 2 and "duration must be positive" in proc.stderr
    proc = _soak("--seconds", "5", "--viewers", "-1", timeout=30)
    assert proc.returncode == 2 and "--viewers" in proc.stderr


def test_rss_and_cpu_of_a_process() -> None:
    kib = procs.rss_kib(os.getpid())
    assert kib is not None and kib > 1000
    cpu = procs.cpu_s(os.getpid())
    assert cpu is not None and cpu > 0
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    assert procs.rss_kib(gone.pid) is None and procs.cpu_s(gone.pid) is None


def test_the_listener_counts_commands_and_sees_a_missing_one() -> None:
    """The accounting itself: a hole in a sender's running count is a lost message."""
    from zenoh_helpers import wait_until

    from hsoc.protocol import Cmd, Command, CommandBatch, encode, keys
    from hsoc.protocol.zconf import ZenohOptions, open_session

    s = open_session(ZenohOptions(listen=[], connect=[]))
    try:
        lis = Listener(s, "rx", "soak.")
        pub = s.declare_publisher(keys.cmd("rx", "soak.a1"))
        web = s.declare_publisher(keys.cmd("rx", "web-alice"))
        pub.put(encode(Command(cmd=Cmd.OPEN, client="soak.a1", n=1)))
        pub.put(encode(Command(cmd=Cmd.VEL, arg=0.2, client="soak.a1", n=2)))
        # n=3 never sent: the listener must call it a gap
        batch = CommandBatch(cmds=((Cmd.VEL, 0.1), (Cmd.DHEAD, 5.0)), client="soak.a1", n=4)
        pub.put(encode(batch))
        web.put(encode(Command(cmd=Cmd.VEL, arg=0.0, client="web-alice", n=7)))

        def seen() -> bool:
            lis.drain()
            return lis.messages + lis.other_clients >= 4

        assert wait_until(seen, 5)
        assert (lis.messages, lis.commands, lis.control_cmds) == (3, 3, 1)
        assert lis.gaps == 1 and lis.other_clients == 1
        pub.undeclare()
        web.undeclare()
        lis.close()
    finally:
        s.close()
