"""``--cpus`` on a real daemon: every thread of ``hsoc server sim --cpus N`` (zenoh's included)
runs on CPU N, and the robot it serves is driven as usual."""

from __future__ import annotations

import os

import pytest
from zenoh_helpers import free_port, hsoc_cmd, run_client, session_to, start_server, stop

from hsoc.affinity import START
from hsoc.client.robot import RobotClient

pytestmark = pytest.mark.skipif(
    not hasattr(os, "sched_setaffinity"), reason="CPU affinity is Linux-only"
)


def _masks(pid: int) -> dict[int, str]:
    """Each thread's Cpus_allowed_list, from /proc."""
    out = {}
    for tid in os.listdir(f"/proc/{pid}/task"):
        with open(f"/proc/{pid}/task/{tid}/status") as f:
            for line in f:
                if line.startswith("Cpus_allowed_list:"):
                    out[int(tid)] = line.split(":", 1)[1].strip()
    return out


def test_a_pinned_server_runs_every_thread_on_its_cpu_and_serves_as_usual() -> None:
    cpu = max(START)
    port = free_port()
    proc = start_server(port, "--world", "open", "--clock", "lockstep", "--cpus", str(cpu))
    try:
        with session_to(port) as s, RobotClient(s, "r1") as rc:
            rc.wait_info(timeout=20)
        masks = _masks(proc.pid)
        assert len(masks) > 3  # the interpreter and zenoh's runtime threads
        assert set(masks.values()) == {str(cpu)}, masks
        result = run_client(port, "--controller", "ts", "--steps", "300")
        assert result["captures"] >= 1
    finally:
        stop(proc)


def test_a_cpu_that_is_not_there_is_refused_before_anything_starts() -> None:
    import subprocess

    absent = max(START) + 1
    r = subprocess.run(
        hsoc_cmd("server", "sim", "--robot", "r1", "--cpus", str(absent)),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 1
    assert f"--cpus {absent}: CPU {absent} not available here" in r.stderr
