"""RunService in one process with a lockstep simulator (real zenoh): closing the daemon stops its
runs truthfully, and a disk that fills up mid-run is counted, the run goes on, nothing is lost."""

from __future__ import annotations

import contextlib
import os
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import zenoh
from zenoh_helpers import wait_until

from hsoc.client.history import History
from hsoc.client.service import RunService
from hsoc.protocol.runs import RunRequest, RunStop
from hsoc.protocol.zconf import ZenohOptions, open_session
from hsoc.server.core import RobotServer
from hsoc.server.sim import Simulator, load_world
from hsoc.server.simbackend import SimBackend

Tmpfs = Callable[[Path, str], contextlib.AbstractContextManager[Path]]
LONG = 1_000_000


@pytest.fixture
def session() -> Iterator[zenoh.Session]:
    s = open_session(ZenohOptions(listen=[], connect=[]))
    stop = threading.Event()
    server = RobotServer(s, "r1", SimBackend(Simulator(load_world("table1"))), clock="lockstep")
    t = threading.Thread(target=server.run, args=(stop,), daemon=True)
    t.start()
    try:
        yield s
    finally:
        stop.set()
        t.join(5)
        s.close()


def _step(svc: RunService) -> int:
    running = svc.status().running
    return running[0].step if running else -1


def test_closing_the_daemon_stops_its_run_and_says_so(
    session: zenoh.Session, tmp_path: Path
) -> None:
    svc = RunService(session, "ctl", tmp_path, robots=["r1"]).start()
    try:
        run_id = svc.start_run(RunRequest(robot="r1", controller="cm", steps=LONG)).run_id
        assert wait_until(lambda: _step(svc) > 100, 30)
    finally:
        svc.close()
    h = History(tmp_path)
    s = h.summary(run_id)
    assert s is not None and s.status == "stopped" and s.steps > 100 and s.ended is not None
    assert h.interrupted == []  # closed cleanly: nothing for the next start to mark
    h.close()


def test_a_disk_filling_up_mid_run_is_counted_the_run_goes_on_nothing_is_lost(
    session: zenoh.Session, tmp_path: Path, tmpfs: Tmpfs
) -> None:
    if os.geteuid() != 0:
        pytest.skip("needs root to mount a small tmpfs")
    with tmpfs(tmp_path / "small", "size=2m") as d:
        svc = RunService(session, "ctl", d, robots=["r1"]).start()
        filler = d / "filler"
        try:
            first = svc.start_run(RunRequest(robot="r1", controller="oa", steps=50)).run_id
            assert wait_until(lambda: not svc.status().running, 30)
            run_id = svc.start_run(
                RunRequest(robot="r1", controller="cm", steps=LONG, until_done=False)
            ).run_id
            assert wait_until(lambda: _step(svc) > 100, 30)
            with open(filler, "wb") as f, contextlib.suppress(OSError):
                while True:
                    f.write(b"\0" * 65536)
                    f.flush()
            assert wait_until(lambda: svc.history.errors >= 1, 15), "no failed write counted"
            assert svc.status().history_errors >= 1 and svc.status().last_error
            at = _step(svc)
            assert wait_until(lambda: _step(svc) > at + 300, 30), "the run stopped with the disk"
            filler.unlink()
            stopped = svc.stop_run(RunStop(run_id=run_id))
            assert stopped.status == "stopped"
            rec = svc.history.record(run_id)
            assert rec is not None and rec.summary.status == "stopped"
            assert rec.summary.steps > at + 300
            assert len(rec.trajectory) >= rec.summary.steps // 5 - 1  # the buffered rows went in
            old = svc.history.record(first)
            assert old is not None and old.summary.status == "finished"
            assert old.summary.steps == 50
        finally:
            with contextlib.suppress(FileNotFoundError):
                filler.unlink()
            svc.close()


def test_a_server_that_stays_away_fails_the_run_with_the_reason(tmp_path: Path) -> None:
    s = open_session(ZenohOptions(listen=[], connect=[]))
    stop = threading.Event()
    server = RobotServer(s, "r1", SimBackend(Simulator(load_world("table1"))), clock="lockstep")
    t = threading.Thread(target=server.run, args=(stop,), daemon=True)
    t.start()
    svc = RunService(s, "ctl", tmp_path, robots=["r1"], wait_server=1.0).start()
    try:
        run_id = svc.start_run(RunRequest(robot="r1", controller="cm", steps=LONG)).run_id
        assert wait_until(lambda: _step(svc) > 100, 30)
        stop.set()  # the server goes (its liveliness token with it) and does not come back
        t.join(5)
        assert wait_until(lambda: not svc.status().running, 15)
        rec = svc.history.record(run_id)
        assert rec is not None and rec.summary.status == "failed"
        assert rec.summary.error is not None and "server gone for 1 s" in rec.summary.error
        assert rec.summary.server_losses == 1 and rec.pauses and rec.pauses[0][1] is None
        assert rec.summary.has_state  # the learning so far is kept
    finally:
        svc.close()
        s.close()
