"""The run history store: round trips, filters and paging, interrupted runs, refused stores."""

from __future__ import annotations

import contextlib
import os
import sqlite3
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from hsoc.client.history import APP_ID, DB_NAME, SCHEMA_VERSION, History, HistoryError
from hsoc.protocol.runs import RunEvent, RunQuery, RunSummary

#: the ``tmpfs`` fixture of tests/conftest.py
Tmpfs = Callable[[Path, str], contextlib.AbstractContextManager[Path]]


def _summary(run_id: str, robot: str = "r1", controller: str = "cm", **kw: object) -> RunSummary:
    base: dict[str, object] = {
        "run_id": run_id,
        "robot": robot,
        "controller": controller,
        "status": "running",
        "source": "daemon",
        "client": "ctl",
        "world": "table1",
        "model": "ideal",
        "ranger": "laser",
        "seed": 3,
        "budget": 500,
        "learning": True,
        "started": time.time(),
    }
    base.update(kw)
    return RunSummary(**base)  # type: ignore[arg-type]


def test_a_run_round_trips_with_its_events_curve_trajectory_and_pauses(tmp_path: Path) -> None:
    h = History(tmp_path)
    rec = h.begin(_summary("run-a", operator="ann"))
    rec.event(RunEvent(step=0, t=0.0, kind="reset", data={"world": "table1", "seed": 3}))
    rec.event(RunEvent(step=12, t=1.5, kind="collision", pose=(1.0, 2.0, 0.5), data={"n": 1}))
    rec.curve(12, 0, 1)
    rec.pose(0, 1.0, 1.0, 0.0)
    rec.pose(5, 1.2, 1.1, 0.1)
    rec.lost()
    rec.back()
    rec.progress(steps=20, captures=0, collisions=1, server_losses=1)
    assert rec.flush()
    assert rec.finish("finished", metrics={"refused": 0}, targets_total=4)
    h.close()

    h2 = History(tmp_path)  # a restart reads what the first one wrote
    got = h2.record("run-a")
    assert got is not None
    s = got.summary
    assert (s.status, s.steps, s.collisions, s.server_losses) == ("finished", 20, 1, 1)
    assert (s.operator, s.targets_total, s.seed, s.learning) == ("ann", 4, 3, True)
    assert s.ended is not None and s.ended >= s.started
    assert [e.kind for e in got.events] == ["reset", "collision"]
    assert got.events[1].pose == (1.0, 2.0, 0.5) and got.events[1].data == {"n": 1}
    assert got.curve == [(12, 0, 1)]
    assert got.trajectory == [(0, 1.0, 1.0, 0.0), (5, 1.2, 1.1, 0.1)]
    assert len(got.pauses) == 1 and got.pauses[0][1] is not None
    assert got.metrics == {"refused": 0}
    assert h2.record("no-such-run") is None
    h2.close()


def test_listing_filters_pages_and_orders_newest_first(tmp_path: Path) -> None:
    h = History(tmp_path)
    t0 = 1_700_000_000.0
    for i in range(7):
        rec = h.begin(
            _summary(
                f"run-{i}",
                robot="r1" if i % 2 == 0 else "r2",
                controller="cm" if i < 4 else "oa",
                started=t0 + i,
            )
        )
        rec.finish("finished" if i != 3 else "failed", error="gone" if i == 3 else None)
    everything = h.list_runs()
    assert everything.total == 7
    assert [s.run_id for s in everything.runs] == [f"run-{i}" for i in range(6, -1, -1)]
    r1 = h.list_runs(RunQuery(robot="r1"))
    assert r1.total == 4 and {s.robot for s in r1.runs} == {"r1"}
    both = h.list_runs(RunQuery(robot="r2", controller="cm"))
    assert [s.run_id for s in both.runs] == ["run-3", "run-1"]
    failed = h.list_runs(RunQuery(status="failed"))
    assert [(s.run_id, s.error) for s in failed.runs] == [("run-3", "gone")]
    page = h.list_runs(RunQuery(limit=3, offset=3))
    assert page.total == 7 and [s.run_id for s in page.runs] == ["run-3", "run-2", "run-1"]
    assert h.list_runs(RunQuery(world="open")).total == 0
    h.close()


def test_has_state_follows_the_state_file(tmp_path: Path) -> None:
    h = History(tmp_path)
    h.begin(_summary("run-s")).finish("finished")
    assert not h.list_runs().runs[0].has_state
    h.state_path("run-s").write_bytes(b"state")
    assert h.list_runs().runs[0].has_state
    h.close()


_WRITER = """
import sys, time
from hsoc.client.history import History
from hsoc.protocol.runs import RunSummary
h = History(sys.argv[1])
rec = h.begin(RunSummary(run_id=sys.argv[2], robot="r1", controller="cm", status="running",
                         source="cli", started=time.time()))
rec.progress(steps=42, captures=1, collisions=2)
rec.flush()
print("ready", flush=True)
time.sleep(60)
"""


def test_a_run_whose_process_died_is_marked_interrupted_and_a_live_one_is_not(
    tmp_path: Path,
) -> None:
    procs = []
    try:
        for rid in ("run-dead", "run-live"):
            p = subprocess.Popen(
                [sys.executable, "-c", _WRITER, str(tmp_path), rid],
                stdout=subprocess.PIPE,
                text=True,
            )
            assert p.stdout is not None and p.stdout.readline().strip() == "ready"
            procs.append(p)
        procs[0].kill()
        procs[0].wait(10)
        h = History(tmp_path)
        assert h.interrupted == ["run-dead"]
        dead = h.summary("run-dead")
        assert dead is not None and dead.status == "interrupted"
        assert dead.steps == 42 and dead.ended is not None and dead.error
        live = h.summary("run-live")
        assert live is not None and live.status == "running"
        h.close()
    finally:
        for p in procs:
            p.kill()
            p.wait(10)


def test_a_file_that_is_not_a_database_is_refused_and_left_untouched(tmp_path: Path) -> None:
    db = tmp_path / DB_NAME
    junk = b"this is not sqlite at all\x00\x01" * 100
    db.write_bytes(junk)
    with pytest.raises(HistoryError, match=r"history\.sqlite: not an SQLite database.*untouched"):
        History(tmp_path)
    assert db.read_bytes() == junk


def test_a_damaged_database_is_refused_and_left_untouched(tmp_path: Path) -> None:
    h = History(tmp_path)
    h.begin(_summary("run-x")).finish("finished")
    h.close()
    db = tmp_path / DB_NAME
    data = bytearray(db.read_bytes())
    data[100:4096] = b"\xff" * (4096 - 100)  # the schema page, after the 100-byte header
    db.write_bytes(bytes(data))
    with contextlib.suppress(FileNotFoundError):
        (tmp_path / f"{DB_NAME}-wal").unlink()
    before = db.read_bytes()
    with pytest.raises(HistoryError, match=r"history\.sqlite"):
        History(tmp_path)
    assert db.read_bytes() == before


def test_another_programs_database_and_a_newer_schema_are_refused(tmp_path: Path) -> None:
    other = tmp_path / "other"
    other.mkdir()
    c = sqlite3.connect(other / DB_NAME)
    c.execute("CREATE TABLE t (x)")
    c.commit()
    c.close()
    with pytest.raises(HistoryError, match="not an hsoc history"):
        History(other)

    newer = tmp_path / "newer"
    History(newer).close()
    c = sqlite3.connect(newer / DB_NAME)
    assert c.execute("PRAGMA application_id").fetchone()[0] == APP_ID
    c.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    c.commit()
    c.close()
    with pytest.raises(HistoryError, match="newer than this build"):
        History(newer)


def test_a_data_dir_that_is_a_file_is_refused_clearly(tmp_path: Path) -> None:
    f = tmp_path / "plain-file"
    f.write_text("x")
    with pytest.raises(HistoryError, match="plain-file: cannot create it"):
        History(f)


def test_a_read_only_data_dir_is_refused_clearly_at_start(read_only_dir: Path) -> None:
    with pytest.raises(HistoryError, match="not writable"):
        History(read_only_dir)


def test_a_full_disk_is_counted_the_run_goes_on_and_nothing_earlier_is_lost(
    tmp_path: Path, tmpfs: Tmpfs
) -> None:
    if os.geteuid() != 0:
        pytest.skip("needs root to mount a small tmpfs")
    with tmpfs(tmp_path / "small", "size=600k") as d:
        h = History(d)
        first = h.begin(_summary("run-old", started=1.0))
        first.event(RunEvent(step=1, t=0.1, kind="collision"))
        first.finish("finished")
        rec = h.begin(_summary("run-new", started=2.0))
        filler = d / "filler"
        with open(filler, "wb") as f, contextlib.suppress(OSError):
            while True:
                f.write(b"\0" * 65536)
                f.flush()
        ok = True
        for i in range(200):  # enough rows to need new pages
            rec.event(RunEvent(step=i, t=i * 0.1, kind="collision", data={"pad": "x" * 500}))
            rec.progress(steps=i, captures=0, collisions=i)
            ok = rec.flush() and ok
        assert not ok and h.errors >= 1 and h.last_error
        filler.unlink()  # space again: the buffered rows go in with the next flush
        assert rec.finish("finished")
        old = h.record("run-old")
        new = h.record("run-new")
        assert old is not None and [e.kind for e in old.events] == ["collision"]
        assert new is not None and len(new.events) == 200 and new.summary.status == "finished"
        h.close()
