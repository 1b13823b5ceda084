"""Helpers for tests that run real zenoh sessions in separate processes.

Servers and clients are started as real ``hsoc`` subprocesses (``python -m hsoc ...``) on a free
loopback port; the test process opens its own session connected to them. Nothing is mocked.
"""

from __future__ import annotations

import contextlib
import json
import os
import random
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO

import zenoh

from hsoc.protocol.zconf import ZenohOptions, open_session

ROOT = Path(__file__).resolve().parent.parent


def _ephemeral_low() -> int:
    try:
        with open("/proc/sys/net/ipv4/ip_local_port_range") as f:
            return int(f.read().split()[0])
    except (OSError, ValueError, IndexError):
        return 0


def free_port() -> int:
    """A free loopback TCP port for a test's listener, below the kernel's ephemeral range.

    A port the kernel hands out (``bind(0)``) comes from the range it also gives every outgoing
    connection's local end, so between this call and the listener's bind a zenoh link of
    another process could take it. Below the range only another explicit bind can.
    """
    low = _ephemeral_low()
    for _ in range(200 if low > 12000 else 0):
        port = random.randrange(10000, low)
        with socket.socket() as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
            return port
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


def hsoc_cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "hsoc", *args]


#: Each started process's stderr, by pid: a file, never a pipe (see :func:`start`).
_STDERR: dict[int, IO[bytes]] = {}


def start(
    *args: str, log_level: str = "info", preexec_fn: Callable[[], object] | None = None
) -> subprocess.Popen[str]:
    """Start ``hsoc ARGS`` in its own process (group); stdout a text pipe, stderr a file;
    ``preexec_fn`` runs in the child before ``hsoc`` (e.g. to set a resource limit).

    The log goes to an unnamed temporary file rather than a pipe: a pipe nobody reads fills at
    64 KiB and then blocks the process inside ``logging``, which would freeze a chatty server
    mid-test. :func:`stderr_of` reads it at any time, :func:`stop` returns it.
    """
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    err = tempfile.TemporaryFile()  # noqa: SIM115 -- closed by stop(), finish() or kill9()
    try:
        proc = subprocess.Popen(
            hsoc_cmd("--log-level", log_level, *args),
            cwd=ROOT,
            env=env,
            stdout=subprocess.PIPE,
            stderr=err,
            text=True,
            start_new_session=True,
            preexec_fn=preexec_fn,
        )
    except BaseException:
        err.close()
        raise
    _STDERR[proc.pid] = err
    return proc


def stderr_of(proc: subprocess.Popen[str]) -> str:
    """What a process from :func:`start` has written to stderr so far."""
    f = _STDERR.get(proc.pid)
    if f is None:
        return ""
    # pread, not seek + read: the child shares the file's offset and is still writing at it
    data = os.pread(f.fileno(), os.fstat(f.fileno()).st_size, 0)
    return data.decode("utf-8", errors="replace")


def _forget(proc: subprocess.Popen[str]) -> str:
    text = stderr_of(proc)
    f = _STDERR.pop(proc.pid, None)
    if f is not None:
        f.close()
    return text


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
        signals = signal_state(proc.pid)
        with contextlib.suppress(ProcessLookupError):
            os.kill(proc.pid, signal.SIGUSR1)
        time.sleep(1.0)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate(timeout=timeout)
        if proc.pid in _STDERR:
            err = _forget(proc)
        note = f"[still running {timeout} s after SIGTERM; its threads' signal masks]"
        return out, f"{err}\n{note}\n{signals}"
    if proc.pid in _STDERR:
        err = _forget(proc)
    return out, err


def signal_state(pid: int) -> str:
    """Each thread's pending, blocked and caught signal masks (``/proc``): whether a SIGTERM
    that went unanswered is still pending, blocked everywhere, or was taken and lost."""
    keys = ("Name", "SigQ", "SigPnd", "ShdPnd", "SigBlk", "SigIgn", "SigCgt")
    lines = []
    with contextlib.suppress(OSError):
        for task in sorted(os.listdir(f"/proc/{pid}/task"), key=int):
            try:
                with open(f"/proc/{pid}/task/{task}/status") as f:
                    fields = dict(line.rstrip("\n").split(":\t", 1) for line in f if ":\t" in line)
            except OSError:
                continue  # the thread has ended
            lines.append(f"{task} " + " ".join(f"{k}={fields.get(k, '?')}" for k in keys))
    return "\n".join(lines)


def finish(proc: subprocess.Popen[str], timeout: float) -> tuple[str, str]:
    """Wait for a process from :func:`start` to end by itself; return its stdout and stderr."""
    out, _ = proc.communicate(timeout=timeout)
    return out, _forget(proc)


def kill9(proc: subprocess.Popen[str]) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    _forget(proc)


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
