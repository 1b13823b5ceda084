"""Helpers for tests that run real zenoh sessions in separate processes.

Servers and clients are started as real ``hsoc`` subprocesses (``python -m hsoc ...``) on a free
loopback port; the test process opens its own session connected to them. Nothing is mocked.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import zenoh

from hsoc.zconf import ZenohOptions, open_session

ROOT = Path(__file__).resolve().parent.parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


def hsoc_cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "hsoc", *args]


def start(*args: str, log_level: str = "info") -> subprocess.Popen[str]:
    """Start ``hsoc ARGS`` in its own process (group), output captured as text."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen(
        hsoc_cmd("--log-level", log_level, *args),
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def start_server(port: int, *args: str, robot: str = "r1") -> subprocess.Popen[str]:
    return start("server", "sim", "--robot", robot, "--listen", endpoint(port), *args)


def stop(proc: subprocess.Popen[str], timeout: float = 10.0) -> tuple[str, str]:
    """SIGTERM (then SIGKILL) a process; return its stdout and stderr.

    A process still running ``timeout`` s after SIGTERM gets SIGUSR1 first: ``hsoc`` answers it
    with every thread's stack on stderr (faulthandler), so a failing test shows where it hung.
    """
    if proc.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGTERM)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.kill(proc.pid, signal.SIGUSR1)
        time.sleep(1.0)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate(timeout=timeout)
    return out, err


def kill9(proc: subprocess.Popen[str]) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)


def run_client(port: int, *args: str, timeout: float = 120.0) -> dict[str, object]:
    """Run ``hsoc client ... --json`` to completion; return its last JSON line."""
    proc = subprocess.run(
        hsoc_cmd("client", "--connect", endpoint(port), "--json", *args),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert proc.returncode == 0, f"client failed ({proc.returncode}):\n{proc.stderr}"
    last = proc.stdout.strip().splitlines()[-1]
    result: dict[str, object] = json.loads(last)
    return result


@contextlib.contextmanager
def session_to(port: int) -> Iterator[zenoh.Session]:
    """A session in this (test) process connected to the server on ``port``; closed after."""
    s = open_session(ZenohOptions(listen=[], connect=[endpoint(port)]))
    try:
        yield s
    finally:
        s.close()


def wait_until(pred: object, timeout: float, interval: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():  # type: ignore[operator]
            return True
        time.sleep(interval)
    return False
