"""Stopping on signals (hsoc/shutdown.py), with real signals to real processes.

The hard case is a main thread blocked inside zenoh: Python would run its signal handler only
when the call returns. Here it waits on a ``get`` that no queryable answers (a real session).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from zenoh_helpers import ROOT, free_port, start_server, stderr_of, stop, wait_until

STUCK = """
import logging, sys, threading
sys.path.insert(0, {root!r})
import zenoh
from hsoc import shutdown
from hsoc.protocol.zconf import ZenohOptions, open_session

logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
stop = threading.Event()
guard = shutdown.stop_on_signals(stop, stuck_after=3.0)
s = open_session(ZenohOptions(listen=[], connect=[]))
try:
    q = s.declare_queryable("stuck/q", zenoh.handlers.FifoChannel(10))  # never answered
    print("blocking", flush=True)
    replies = list(s.get("stuck/q", timeout=60.0))  # line 15: the stack must name it
    print("get returned", flush=True)
finally:
    s.close()
    guard.finish()
"""


class Lines:
    """Collects a pipe's lines on a thread, so a test can wait for one while the process runs."""

    def __init__(self, pipe: object) -> None:
        self.lines: list[str] = []
        self._t = threading.Thread(target=self._read, args=(pipe,), daemon=True)
        self._t.start()

    def _read(self, pipe: object) -> None:
        for line in pipe:  # type: ignore[attr-defined]
            self.lines.append(line)

    def has(self, text: str) -> bool:
        return any(text in line for line in self.lines)

    def text(self) -> str:
        return "".join(self.lines)


def test_a_signal_is_answered_while_the_main_thread_is_blocked_inside_zenoh(
    tmp_path: Path,
) -> None:
    script = tmp_path / "stuck.py"
    script.write_text(STUCK.format(root=str(ROOT)))
    proc = subprocess.Popen(
        [sys.executable, str(script)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        out, err = Lines(proc.stdout), Lines(proc.stderr)
        assert wait_until(lambda: out.has("blocking"), 20), err.text()
        time.sleep(0.3)  # into the get
        os.kill(proc.pid, signal.SIGTERM)
        # answered at once, though the main thread is still inside the get
        assert wait_until(lambda: err.has("SIGTERM: stopping"), 10), err.text()
        os.kill(proc.pid, signal.SIGTERM)  # an impatient second one, before 3 s: wait
        assert wait_until(lambda: err.has("SIGTERM: already stopping"), 10), err.text()
        assert proc.poll() is None
        # and 3 s on reported as stuck, with the main thread's stack
        assert wait_until(lambda: err.has("still stopping 3.0 s after SIGTERM"), 10), err.text()
        assert wait_until(lambda: err.has(str(script)), 5), err.text()
        assert f'File "{script}", line 15' in err.text(), err.text()
        assert proc.poll() is None and not out.has("get returned")
        os.kill(proc.pid, signal.SIGTERM)  # once stopping has taken 3 s: exit now
        assert proc.wait(timeout=10) == 128 + signal.SIGTERM
        assert wait_until(lambda: err.has("SIGTERM again: exiting now"), 5), err.text()
        assert not out.has("get returned")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)


FLOODED = """
import logging, sys, threading
sys.path.insert(0, {root!r})
from hsoc import shutdown

logging.basicConfig(level=logging.INFO)
shutdown.stop_on_signals(threading.Event(), stuck_after=0.5)
print("flooding", flush=True)
while True:  # nobody reads stderr: the pipe fills and the main thread blocks holding the lock
    logging.info("x" * 1000)
"""


LOST_WAKEUP = """
import logging, signal, sys, threading, time
sys.path.insert(0, {root!r})
from hsoc import shutdown

logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
stop = threading.Event()
guard = shutdown.stop_on_signals(stop)
signal.set_wakeup_fd(-1)  # the fault: the C handler's wake-up byte goes nowhere
print("running", flush=True)
while not stop.is_set():
    time.sleep(0.01)
print("stopped", guard.via_wakeup, guard.via_python, flush=True)
time.sleep(0.5)  # a real shutdown: closing sessions, saving state
"""


def test_a_signal_whose_wakeup_byte_is_lost_still_stops_the_process_and_says_so() -> None:
    """Python's own handler is the second path: without it this process would run on."""
    proc = subprocess.Popen(
        [sys.executable, "-c", LOST_WAKEUP.format(root=str(ROOT))],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline() == "running\n"
        os.kill(proc.pid, signal.SIGTERM)
        out, err = proc.communicate(timeout=20)
        assert proc.returncode == 0, err
        assert out == f"stopped {{}} {{{int(signal.SIGTERM)}: 1}}\n", out
        assert "SIGTERM: stopping" in err, err
        assert "SIGTERM reached Python's signal handler but wrote no wake-up byte" in err, err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)


def test_a_later_signal_exits_even_while_stderr_is_blocked() -> None:
    """A log pipe nobody drains blocks the main thread inside logging, holding its lock; the
    signal thread must not wait on it, so a later SIGTERM still ends the process."""
    proc = subprocess.Popen(
        [sys.executable, "-c", FLOODED.format(root=str(ROOT))],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,  # never read
        text=True,
        start_new_session=True,
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline() == "flooding\n"
        time.sleep(1.0)  # 64 KiB of log lines: the pipe is full long before this
        os.kill(proc.pid, signal.SIGTERM)
        time.sleep(1.0)
        assert proc.poll() is None  # the first asks; the main thread never gets to it
        os.kill(proc.pid, signal.SIGTERM)  # 1 s on, past the 0.5 s: exit now
        assert proc.wait(timeout=10) == 128 + signal.SIGTERM
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)


def test_a_server_logs_the_signal_and_stops_cleanly_without_a_stuck_report() -> None:
    port = free_port()
    proc = start_server(port, "--clock", "lockstep")
    # the log is readable while the server runs (a file, not a pipe that could fill)
    assert wait_until(lambda: "serving" in stderr_of(proc), 20), stderr_of(proc)
    _out, err = stop(proc)
    assert proc.returncode == 0, err
    assert "SIGTERM: stopping" in err, err
    assert err.index("SIGTERM: stopping") < err.index("robot r1 stopped"), err
    assert "still stopping" not in err and "no wake-up byte" not in err, err


def test_finished_restores_the_signal_handlers_and_the_wakeup_fd() -> None:
    from hsoc.shutdown import SignalGuard

    before = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGINT)}
    fd_before = signal.set_wakeup_fd(-1)
    signal.set_wakeup_fd(fd_before)
    guard = SignalGuard(threading.Event(), stuck_after=0.1).install()
    assert signal.getsignal(signal.SIGTERM) is not before[signal.SIGTERM]
    ours = signal.set_wakeup_fd(-1)
    signal.set_wakeup_fd(ours)
    assert ours not in (-1, fd_before)
    guard.finish()
    assert {s: signal.getsignal(s) for s in before} == before
    assert signal.set_wakeup_fd(fd_before) == fd_before
