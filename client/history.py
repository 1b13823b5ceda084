"""The run history: every run's configuration, progress, events, curve and trajectory in SQLite,
learned states as atomic files beside it. Survives restarts; shared by a daemon and CLI runs.

::

    hist = History(data_dir)                 # HistoryError if the directory or file is unusable
    rec = hist.begin(summary)                # a RunRecorder: buffer rows, flush() in batches
    rec.event(RunEvent(...)); rec.progress(steps=10, captures=0, collisions=1); rec.flush()
    rec.finish("finished")
    hist.list_runs(RunQuery(robot="r1"))     # RunList, newest first
    hist.record(run_id)                      # RunRecord or None

Layout of a data dir: ``history.sqlite`` (WAL, ``PRAGMA application_id`` marks it as ours,
``user_version`` is the schema version) and ``states/<run_id>.state``. Opening it:

1. create the directory (and ``states/``) and prove it writable with a probe file;
2. refuse a file that is not an SQLite database, not ours, or of a newer schema, untouched;
3. create the schema on a fresh file; switch to WAL;
4. mark the runs still ``running`` whose process (same host, same pid and start time) is gone
   as ``interrupted``.

Writes that fail later (disk full, the disk turned read-only) raise nothing into the run: they
are logged and counted (:attr:`History.errors`), the rows stay buffered (up to a cap) and go in
with the next successful flush; what is already committed is never touched.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import socket
import sqlite3
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from hsoc.client.recorder import RunRecorder
from hsoc.protocol.runs import RunEvent, RunList, RunQuery, RunRecord, RunSummary

log = logging.getLogger(__name__)

#: Schema of this build; an older file is migrated (none yet), a newer one refused.
SCHEMA_VERSION = 1
#: ``PRAGMA application_id`` of an hsoc history ("hsoc" in ASCII).
APP_ID = 0x68736F63
DB_NAME = "history.sqlite"
STATES = "states"
SQLITE_MAGIC = b"SQLite format 3\x00"
#: How long a writer waits for another process's transaction (a CLI run and a daemon).
BUSY_TIMEOUT_MS = 5000

_SCHEMA = """
CREATE TABLE runs (
    run_id TEXT PRIMARY KEY,
    robot TEXT NOT NULL,
    controller TEXT NOT NULL,
    status TEXT NOT NULL,
    source TEXT NOT NULL,
    client TEXT NOT NULL DEFAULT '',
    world TEXT,
    model TEXT,
    ranger TEXT,
    seed INTEGER,
    budget INTEGER NOT NULL DEFAULT 0,
    learning INTEGER NOT NULL DEFAULT 0,
    initial_state TEXT,
    operator TEXT NOT NULL DEFAULT '',
    started REAL NOT NULL,
    ended REAL,
    updated REAL NOT NULL,
    steps INTEGER NOT NULL DEFAULT 0,
    captures INTEGER NOT NULL DEFAULT 0,
    collisions INTEGER NOT NULL DEFAULT 0,
    server_losses INTEGER NOT NULL DEFAULT 0,
    targets_total INTEGER,
    error TEXT,
    metrics TEXT NOT NULL DEFAULT '{}',
    pauses TEXT NOT NULL DEFAULT '[]',
    host TEXT NOT NULL DEFAULT '',
    pid INTEGER NOT NULL DEFAULT 0,
    proc_start TEXT NOT NULL DEFAULT ''
);
CREATE INDEX runs_started ON runs (started DESC);
CREATE INDEX runs_robot ON runs (robot, started DESC);
CREATE INDEX runs_status ON runs (status);
CREATE TABLE events (
    id INTEGER PRIMARY KEY,
    run_id TEXT NOT NULL,
    step INTEGER NOT NULL,
    t REAL NOT NULL,
    kind TEXT NOT NULL,
    pose TEXT,
    data TEXT NOT NULL DEFAULT '{}'
);
CREATE INDEX events_run ON events (run_id, id);
CREATE TABLE curve (
    id INTEGER PRIMARY KEY,
    run_id TEXT NOT NULL,
    step INTEGER NOT NULL,
    captures INTEGER NOT NULL,
    collisions INTEGER NOT NULL
);
CREATE INDEX curve_run ON curve (run_id, id);
CREATE TABLE trajectory (
    id INTEGER PRIMARY KEY,
    run_id TEXT NOT NULL,
    step INTEGER NOT NULL,
    x REAL NOT NULL,
    y REAL NOT NULL,
    th REAL NOT NULL
);
CREATE INDEX trajectory_run ON trajectory (run_id, id);
"""

_SUMMARY_COLS = (
    "run_id",
    "robot",
    "controller",
    "status",
    "source",
    "client",
    "world",
    "model",
    "ranger",
    "seed",
    "budget",
    "learning",
    "initial_state",
    "operator",
    "started",
    "ended",
    "steps",
    "captures",
    "collisions",
    "server_losses",
    "targets_total",
    "error",
)


class HistoryError(RuntimeError):
    """The history store cannot be used: the message names the path and the reason."""


def default_data_dir() -> Path:
    """``$HSOC_DATA``, else ``~/.local/share/hsoc``."""
    env = os.environ.get("HSOC_DATA")
    if env:
        return Path(env).expanduser()
    return Path.home() / ".local" / "share" / "hsoc"


# ---------------------------------------------------------------- process identity


def _proc_start(pid: int) -> str:
    """The kernel's start time of ``pid`` (clock ticks since boot), "" if unknown/gone.

    With the pid it names one process: a pid reused later has another start time.
    """
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as f:
            stat = f.read()
    except OSError:
        return ""
    fields = stat[stat.rfind(")") + 2 :].split()
    return fields[19] if len(fields) > 19 else ""


def _alive(pid: int, start: str) -> bool:
    """Whether the process that wrote a row (pid, start time) still runs on this host."""
    if pid <= 0:
        return False
    if os.path.isdir("/proc"):
        now = _proc_start(pid)
        return bool(now) and (not start or now == start)
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


# ---------------------------------------------------------------- the store


class History:
    """One data dir's history. Thread-safe (one connection behind a lock)."""

    def __init__(self, data_dir: str | os.PathLike[str] | None = None) -> None:
        self.data_dir = Path(data_dir) if data_dir is not None else default_data_dir()
        self.db_path = self.data_dir / DB_NAME
        self.states_dir = self.data_dir / STATES
        self.errors = 0
        self.last_error: str | None = None
        self.host = socket.gethostname()
        self.pid = os.getpid()
        self.proc_start = _proc_start(self.pid)
        self._lock = threading.Lock()
        self._prepare_dir()
        self._conn = self._open()
        # reads on their own connection: WAL lets them run beside a run's writes, so a big
        # record fetched for the dashboard never holds up the loop's next flush
        self._rlock = threading.Lock()
        try:
            self._rconn = sqlite3.connect(
                self.db_path, timeout=BUSY_TIMEOUT_MS / 1000, check_same_thread=False
            )
        except sqlite3.Error as e:
            self._conn.close()
            raise HistoryError(f"{self.db_path}: cannot open: {e}") from None
        self.interrupted = self.mark_interrupted()

    # ------------------------------------------------------------ opening

    def _prepare_dir(self) -> None:
        d = self.data_dir
        try:
            d.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise HistoryError(f"data dir {d}: cannot create it: {e.strerror or e}") from None
        try:
            self.states_dir.mkdir(exist_ok=True)
        except OSError as e:
            raise HistoryError(
                f"data dir {d}: not writable ({e.strerror or e}); give a writable "
                "--data-dir or $HSOC_DATA"
            ) from None
        for where in (d, self.states_dir):
            try:
                fd, probe = tempfile.mkstemp(prefix=".probe.", dir=where)
                try:
                    os.write(fd, b"x")
                    os.fsync(fd)
                finally:
                    os.close(fd)
                    os.unlink(probe)
            except OSError as e:
                raise HistoryError(
                    f"data dir {where}: not writable ({e.strerror or e}); give a writable "
                    "--data-dir or $HSOC_DATA"
                ) from None

    def _open(self) -> sqlite3.Connection:
        path = self.db_path
        fresh = not path.exists() or path.stat().st_size == 0
        if not fresh:
            try:
                with open(path, "rb") as f:
                    magic = f.read(len(SQLITE_MAGIC))
            except OSError as e:
                raise HistoryError(f"{path}: cannot read: {e.strerror or e}") from None
            if magic != SQLITE_MAGIC:
                raise HistoryError(
                    f"{path}: not an SQLite database (corrupt, or another program's file); "
                    "left untouched: move it away or use another --data-dir"
                )
        try:
            conn = sqlite3.connect(path, timeout=BUSY_TIMEOUT_MS / 1000, check_same_thread=False)
        except sqlite3.Error as e:
            raise HistoryError(f"{path}: cannot open: {e}") from None
        try:
            conn.execute(f"PRAGMA busy_timeout = {BUSY_TIMEOUT_MS}")
            app = conn.execute("PRAGMA application_id").fetchone()[0]
            version = conn.execute("PRAGMA user_version").fetchone()[0]
            tables = conn.execute("SELECT count(*) FROM sqlite_master").fetchone()[0]
            if app == 0 and version == 0 and tables == 0:
                self._create(conn)
            elif app != APP_ID:
                raise HistoryError(
                    f"{path}: an SQLite database but not an hsoc history (application_id "
                    f"{app:#x}); left untouched"
                )
            elif version > SCHEMA_VERSION:
                raise HistoryError(
                    f"{path}: schema version {version} is newer than this build's "
                    f"{SCHEMA_VERSION}; left untouched"
                )
            mode = conn.execute("PRAGMA journal_mode = WAL").fetchone()[0]
            if str(mode).lower() != "wal":
                log.warning("%s: journal mode %s, not WAL", path, mode)
            conn.execute("PRAGMA synchronous = NORMAL")
            conn.execute("SELECT count(*) FROM runs").fetchone()
        except HistoryError:
            conn.close()
            raise
        except sqlite3.Error as e:
            conn.close()
            raise HistoryError(f"{path}: unusable history database ({e}); left untouched") from None
        return conn

    def _create(self, conn: sqlite3.Connection) -> None:
        """The schema in one transaction (another process creating it at once: theirs wins)."""
        conn.execute("BEGIN IMMEDIATE")
        try:
            if conn.execute("SELECT count(*) FROM sqlite_master").fetchone()[0] == 0:
                for stmt in _SCHEMA.split(";"):
                    if stmt.strip():
                        conn.execute(stmt)
                conn.execute(f"PRAGMA application_id = {APP_ID}")
                conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
            conn.execute("COMMIT")
        except BaseException:
            conn.execute("ROLLBACK")
            raise

    def close(self) -> None:
        with self._lock, contextlib.suppress(sqlite3.Error):
            self._conn.close()
        with self._rlock, contextlib.suppress(sqlite3.Error):
            self._rconn.close()

    @contextlib.contextmanager
    def _tx(self) -> Iterator[sqlite3.Connection]:
        with self._lock, self._conn:
            yield self._conn

    def _failed(self, what: str, e: Exception) -> None:
        self.errors += 1
        self.last_error = f"{what}: {e}"
        if self.errors <= 10 or self.errors % 100 == 0:
            log.error("history %s: %s failed (#%d): %s", self.db_path, what, self.errors, e)

    # ------------------------------------------------------------ lifecycle of runs

    def mark_interrupted(self) -> list[str]:
        """Runs left ``running`` by a process of this host that is gone: ``interrupted`` now."""
        try:
            with self._tx() as c:
                rows = c.execute(
                    "SELECT run_id, host, pid, proc_start FROM runs WHERE status = 'running'"
                ).fetchall()
                dead = [
                    rid
                    for rid, host, pid, start in rows
                    if host == self.host
                    and not (pid == self.pid and start == self.proc_start)
                    and not _alive(pid, start)
                ]
                for rid in dead:
                    c.execute(
                        "UPDATE runs SET status = 'interrupted', ended = updated, error = "
                        "coalesce(error, 'its process ended before the run did') "
                        "WHERE run_id = ?",
                        (rid,),
                    )
        except sqlite3.Error as e:
            self._failed("marking interrupted runs", e)
            return []
        for rid in dead:
            log.warning("run %s was left running by a process that is gone: interrupted", rid)
        return dead

    def begin(self, s: RunSummary) -> RunRecorder:
        """Insert a new run (status running); HistoryError if it cannot be written."""
        now = time.time()
        values = [getattr(s, k) for k in _SUMMARY_COLS]
        cols = [*_SUMMARY_COLS, "updated", "host", "pid", "proc_start", "metrics", "pauses"]
        values += [now, self.host, self.pid, self.proc_start, "{}", "[]"]
        try:
            with self._tx() as c:
                c.execute(
                    f"INSERT INTO runs ({', '.join(cols)}) VALUES ({', '.join('?' * len(cols))})",
                    values,
                )
        except sqlite3.Error as e:
            self._failed(f"recording run {s.run_id}", e)
            raise HistoryError(f"{self.db_path}: cannot record the run: {e}") from None
        return RunRecorder(self, s)

    def state_path(self, run_id: str) -> Path:
        return self.states_dir / f"{run_id}.state"

    # ------------------------------------------------------------ reading

    def _summary(self, row: sqlite3.Row | tuple[Any, ...]) -> RunSummary:
        d = dict(zip(_SUMMARY_COLS, row, strict=False))
        d["learning"] = bool(d["learning"])
        s = RunSummary(**d)
        s.has_state = self.state_path(s.run_id).is_file()
        return s

    def list_runs(self, q: RunQuery | None = None) -> RunList:
        """Runs matching ``q``'s filters, newest first, one page; HistoryError if unreadable."""
        q = q or RunQuery()
        where, args = [], []
        for col in ("robot", "controller", "world", "status", "source"):
            v = getattr(q, col)
            if v is not None:
                where.append(f"{col} = ?")
                args.append(v)
        clause = f" WHERE {' AND '.join(where)}" if where else ""
        try:
            with self._rlock:
                total = self._rconn.execute(f"SELECT count(*) FROM runs{clause}", args).fetchone()[
                    0
                ]
                rows = self._rconn.execute(
                    f"SELECT {', '.join(_SUMMARY_COLS)} FROM runs{clause} "
                    "ORDER BY started DESC, run_id DESC LIMIT ? OFFSET ?",
                    [*args, q.limit, q.offset],
                ).fetchall()
        except sqlite3.Error as e:
            raise HistoryError(f"{self.db_path}: cannot read the runs: {e}") from None
        return RunList(
            runs=[self._summary(r) for r in rows], total=total, limit=q.limit, offset=q.offset
        )

    def summary(self, run_id: str) -> RunSummary | None:
        try:
            with self._rlock:
                row = self._rconn.execute(
                    f"SELECT {', '.join(_SUMMARY_COLS)} FROM runs WHERE run_id = ?", (run_id,)
                ).fetchone()
        except sqlite3.Error as e:
            raise HistoryError(f"{self.db_path}: cannot read run {run_id}: {e}") from None
        return None if row is None else self._summary(row)

    def record(self, run_id: str) -> RunRecord | None:
        """The whole record of one run, or None if there is no such run."""
        try:
            with self._rlock, self._rconn:  # one read transaction: a consistent record
                c = self._rconn
                c.execute("BEGIN")
                row = c.execute(
                    f"SELECT {', '.join(_SUMMARY_COLS)}, metrics, pauses FROM runs "
                    "WHERE run_id = ?",
                    (run_id,),
                ).fetchone()
                if row is None:
                    return None
                events = c.execute(
                    "SELECT step, t, kind, pose, data FROM events WHERE run_id = ? ORDER BY id",
                    (run_id,),
                ).fetchall()
                curve = c.execute(
                    "SELECT step, captures, collisions FROM curve WHERE run_id = ? ORDER BY id",
                    (run_id,),
                ).fetchall()
                traj = c.execute(
                    "SELECT step, x, y, th FROM trajectory WHERE run_id = ? ORDER BY id",
                    (run_id,),
                ).fetchall()
        except sqlite3.Error as e:
            raise HistoryError(f"{self.db_path}: cannot read run {run_id}: {e}") from None
        n = len(_SUMMARY_COLS)
        metrics = json.loads(row[n])
        pauses = [(float(a), None if b is None else float(b)) for a, b in json.loads(row[n + 1])]
        return RunRecord(
            summary=self._summary(row[:n]),
            events=[
                RunEvent(
                    step=st,
                    t=t,
                    kind=k,
                    pose=None if p is None else tuple(json.loads(p)),
                    data=json.loads(d),
                )
                for st, t, k, p, d in events
            ],
            curve=[(int(a), int(b), int(c)) for a, b, c in curve],
            trajectory=[(int(a), float(x), float(y), float(t)) for a, x, y, t in traj],
            pauses=pauses,
            metrics=metrics,
        )


# ---------------------------------------------------------------- one run's writer
