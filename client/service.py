"""The client daemon: runs on robots, asked for over zenoh, recorded in the history.

:class:`RunService` is the daemon (``hsoc daemon``, or embedded in ``hsoc up``); each run is a
:class:`~client.runner.Runner`::

    svc = RunService(session, "ctl", data_dir, robots=["r1"])   # HistoryError: unusable dir
    # worlds_dir=DIR: a request may also name a world file in DIR (client/worlds_dir.py)
    svc.start()             # queryables + liveliness token; runs on request (docs/RUNS.md)
    ...
    svc.close()             # running runs end as "stopped"; everything undeclared

Zenoh callbacks only queue the query; two worker threads answer (one for run control, one for
reads), so a slow history read never delays a stop, and nothing heavy runs on a zenoh thread.
"""

from __future__ import annotations

import contextlib
import logging
import queue
import threading
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import zenoh

from hsoc.client.history import History, HistoryError
from hsoc.client.robot import RobotClient
from hsoc.protocol import ProtocolError, keys
from hsoc.protocol.run_packets import FEATURES
from hsoc.protocol.runs import (
    ClientStatus,
    RunError,
    RunQuery,
    RunRequest,
    RunStarted,
    RunStop,
    RunStopped,
    decode_run,
    encode_run,
    field_of,
)

if TYPE_CHECKING:
    from hsoc.server.sim.worlds_dir import WorldsDir

from hsoc.client.run_controller import RunFailed
from hsoc.client.runner import START_TIMEOUT_S, Runner, RunPublishers, declare_run_publishers

log = logging.getLogger(__name__)

#: How long a run/stop (and close) waits for the run's thread to end.
STOP_TIMEOUT_S = 10.0
#: How long a new run waits for the previous run on its robot, already ended, to let go (s).
ENDING_JOIN_S = 5.0
#: Queued queries per worker; beyond, a query is answered "unavailable" at once.
QUERY_QUEUE = 256
#: MCAP exports waiting (more are answered "unavailable": retry).
EXPORT_QUEUE = 16


@dataclass(slots=True)
class _Running:
    runner: Runner
    stop: threading.Event
    thread: threading.Thread
    done: threading.Event = field(default_factory=threading.Event)


class RunService:
    """The daemon: answers the run interface of docs/RUNS.md for ``robots``.

    One run at a time per robot, each on its own thread. Thread-safe ``start``/``close``.
    """

    def __init__(
        self,
        session: zenoh.Session,
        name: str,
        data_dir: str | Path | None = None,
        robots: Sequence[str] = ("r1",),
        history: History | None = None,
        start_timeout: float = START_TIMEOUT_S,
        wait_server: float = 30.0,
        worlds_dir: str | Path | None = None,
        known_map: Any = None,
    ) -> None:
        self.session = session
        self.name = keys.check_id(name, "client name")
        #: a known map's segments the planner's grid of every planned run starts from
        self.known_map = known_map
        #: The world files a request may name besides the shipped worlds (ValueError: no folder).
        self.worlds: WorldsDir | None = None
        if worlds_dir is not None:
            from hsoc.server.sim.worlds_dir import WorldsDir

            self.worlds = WorldsDir(worlds_dir)
        self.robots = [keys.check_id(r) for r in robots]
        if not self.robots:
            raise ValueError("a run service needs at least one robot")
        self.history = history if history is not None else History(data_dir)
        self.start_timeout = start_timeout
        self.wait_server = wait_server
        self.bad_requests = 0
        self._lock = threading.Lock()
        self._running: dict[str, _Running] = {}
        self._starting: set[str] = set()
        self._control_q: queue.Queue[tuple[str, Any] | None] = queue.Queue(QUERY_QUEUE)
        self._read_q: queue.Queue[tuple[str, Any] | None] = queue.Queue(QUERY_QUEUE)
        # MCAP exports on their own worker: a long run's takes seconds, reads must not wait
        self._export_q: queue.Queue[tuple[str, Any] | None] = queue.Queue(EXPORT_QUEUE)
        self._entities: list[Any] = []
        self._workers: list[threading.Thread] = []
        self._token: Any = None
        self._pubs: RunPublishers | None = None
        self._closed = False
        self._started = False

    # ------------------------------------------------------------ lifetime

    def start(self) -> RunService:
        if self._started:
            return self
        self._started = True
        s, n = self.session, self.name
        self._pubs = declare_run_publishers(s, n)
        cq, rq = self._control_q, self._read_q

        def handler(q: queue.Queue[tuple[str, Any] | None], kind: str) -> Callable[[Any], None]:
            def on_query(query: zenoh.Query) -> None:
                try:
                    q.put_nowait((kind, query))
                except queue.Full:
                    with query:
                        query.reply_err(_err("the daemon is overloaded; retry", "unavailable"))

            return on_query

        self._entities = [
            self._pubs.telemetry,
            self._pubs.changed,
            self._pubs.plan,
            s.declare_queryable(keys.client_status(n), handler(rq, "status")),
            s.declare_queryable(keys.run_start(n), handler(cq, "start")),
            s.declare_queryable(keys.run_stop(n), handler(cq, "stop")),
            s.declare_queryable(keys.runs(n), handler(rq, "runs")),
            s.declare_queryable(keys.run_record(n), handler(rq, "record")),
            s.declare_queryable(keys.run_state(n), handler(rq, "state")),
            s.declare_queryable(keys.run_mcap(n), handler(self._export_q, "mcap")),
        ]
        for q, label in ((cq, "control"), (rq, "reads"), (self._export_q, "exports")):
            t = threading.Thread(target=self._work, args=(q,), name=f"runs-{label}", daemon=True)
            t.start()
            self._workers.append(t)
        self._token = s.liveliness().declare_token(keys.client_alive(n))
        log.info("run service %s: robots %s, history %s", n, self.robots, self.history.db_path)
        return self

    def close(self) -> None:
        """Stop running runs (they end as "stopped"), undeclare everything, close the store."""
        if self._closed:
            return
        self._closed = True
        with self._lock:
            running = list(self._running.values())
        for r in running:
            r.stop.set()
        for r in running:
            r.thread.join(STOP_TIMEOUT_S)
        if self._token is not None:
            with contextlib.suppress(Exception):
                self._token.undeclare()
        for ent in self._entities:
            with contextlib.suppress(Exception):
                ent.undeclare()
        self._entities = []
        for q in (self._control_q, self._read_q, self._export_q):
            with contextlib.suppress(queue.Full):
                q.put(None, timeout=1.0)
        for t in self._workers:
            t.join(5.0)
        self.history.close()

    def __enter__(self) -> RunService:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------ the workers

    def _work(self, q: queue.Queue[tuple[str, Any] | None]) -> None:
        while True:
            item = q.get()
            if item is None:
                return
            kind, query = item
            with query:
                try:
                    getattr(self, f"_answer_{kind}")(query)
                except RunFailed as e:
                    if e.error.code == "bad_request":
                        self.bad_requests += 1
                    query.reply_err(encode_run(e.error))
                except HistoryError as e:
                    query.reply_err(_err(str(e), "unavailable"))
                except Exception as e:  # a bug: answer it, log it, keep serving
                    log.exception("run service: %s query failed", kind)
                    with contextlib.suppress(Exception):
                        query.reply_err(_err(f"{kind}: {type(e).__name__}: {e}", "internal"))

    @staticmethod
    def _payload(query: zenoh.Query) -> bytes | None:
        p = query.payload
        return None if p is None else p.to_bytes()

    @staticmethod
    def _decode(query: zenoh.Query, cls: Any) -> Any:
        try:
            return decode_run(RunService._payload(query), cls)
        except ProtocolError as e:
            raise RunFailed(str(e), field=field_of(e)) from None

    # ------------------------------------------------------------ answers

    def status(self) -> ClientStatus:
        with self._lock:
            running = [r.runner.active() for r in self._running.values()]
        return ClientStatus(
            name=self.name,
            robots=list(self.robots),
            running=running,
            data_dir=str(self.history.data_dir),
            history_errors=self.history.errors,
            last_error=self.history.last_error,
            worlds=self.worlds.names() if self.worlds is not None else [],
            features=list(FEATURES),
        )

    def _answer_status(self, query: zenoh.Query) -> None:
        query.reply(query.key_expr, encode_run(self.status()))

    def _answer_start(self, query: zenoh.Query) -> None:
        req: RunRequest = self._decode(query, RunRequest)
        started = self.start_run(req)
        query.reply(query.key_expr, encode_run(started))

    def start_run(self, req: RunRequest) -> RunStarted:
        """Prepare and start a run; RunFailed with the reason if it cannot start."""
        if self._closed:
            raise RunFailed("the run service is closing", code="unavailable")
        if req.robot not in self.robots:
            raise RunFailed(
                f"robot {req.robot!r} is not driven by {self.name!r} "
                f"(its robots: {', '.join(self.robots)})",
                code="unknown_robot",
                field="robot",
            )
        with self._lock:
            cur = self._running.get(req.robot)
        if cur is not None and cur.thread.is_alive() and cur.runner.status != "running":
            # its record says it ended; its thread is still letting go of the robot: a run
            # started the moment the last one ended (hsoc up, a quick operator) waits for that
            cur.thread.join(ENDING_JOIN_S)
        with self._lock:
            cur = self._running.get(req.robot)
            if cur is not None and cur.thread.is_alive():
                raise RunFailed(
                    f"robot {req.robot!r} is busy with run {cur.runner.run_id}",
                    code="busy",
                    field="robot",
                )
            if req.robot in self._starting:
                raise RunFailed(
                    f"robot {req.robot!r} is busy: a run is starting", code="busy", field="robot"
                )
            self._starting.add(req.robot)
        try:
            return self._start_run(req)
        finally:
            with self._lock:
                self._starting.discard(req.robot)

    def _start_run(self, req: RunRequest) -> RunStarted:
        robot = RobotClient(self.session, req.robot, name=f"{self.name}.{uuid.uuid4().hex[:6]}")
        runner = Runner(
            self.session,
            robot,
            req,
            client=self.name,
            source="daemon",
            history=self.history,
            wait_server=self.wait_server,
            publishers=self._pubs,
            worlds=self.worlds,
            known_map=None if req.planner == "none" else self.known_map,
        )
        try:
            runner.prepare(self.start_timeout)
        except BaseException:
            robot.close()
            raise
        stop = threading.Event()
        running: _Running
        thread = threading.Thread(
            target=lambda: self._run(running), name=f"run-{req.robot}", daemon=True
        )
        running = _Running(runner=runner, stop=stop, thread=thread)
        with self._lock:
            self._running[req.robot] = running
        thread.start()
        log.info("run %s started on %s (%s)", runner.run_id, req.robot, req.controller)
        return RunStarted(run_id=runner.run_id, robot=req.robot)

    def _run(self, running: _Running) -> None:
        runner = running.runner
        try:
            runner.execute(running.stop.is_set)
        finally:
            with contextlib.suppress(Exception):
                runner.robot.close()
            running.done.set()
            with self._lock:
                if self._running.get(runner.req.robot) is running:
                    del self._running[runner.req.robot]

    def _answer_stop(self, query: zenoh.Query) -> None:
        req: RunStop = self._decode(query, RunStop)
        query.reply(query.key_expr, encode_run(self.stop_run(req)))

    def stop_run(self, req: RunStop) -> RunStopped:
        with self._lock:
            target = None
            for r in self._running.values():
                if (req.run_id is None or r.runner.run_id == req.run_id) and (
                    req.robot is None or r.runner.req.robot == req.robot
                ):
                    target = r
                    break
        if target is None:
            if req.run_id is None:
                raise RunFailed(f"no run is running on robot {req.robot!r}", "not_found", "robot")
            s = self.history.summary(req.run_id)
            if s is None:
                raise RunFailed(f"no run {req.run_id!r}", "not_found", "run_id")
            return RunStopped(run_id=s.run_id, status=s.status)
        target.stop.set()
        if not target.done.wait(STOP_TIMEOUT_S):
            raise RunFailed(
                f"run {target.runner.run_id} did not stop within {STOP_TIMEOUT_S:.0f} s",
                "internal",
            )
        return RunStopped(run_id=target.runner.run_id, status=target.runner.status)

    def _answer_runs(self, query: zenoh.Query) -> None:
        q: RunQuery = self._decode(query, RunQuery)
        self.history.mark_interrupted()  # a CLI run on this data dir may have died since
        query.reply(query.key_expr, encode_run(self.history.list_runs(q)))

    def _run_id_of(self, query: zenoh.Query, suffix: str = "") -> str:
        key = str(query.key_expr)
        if suffix and key.endswith(suffix):
            key = key[: -len(suffix)]
        run_id = key.rsplit("/", 1)[-1]
        try:
            return keys.check_id(run_id, "run id")
        except ValueError as e:
            raise RunFailed(str(e), field="run_id") from None

    def _answer_record(self, query: zenoh.Query) -> None:
        run_id = self._run_id_of(query)
        self.history.mark_interrupted()
        rec = self.history.record(run_id)
        if rec is None:
            raise RunFailed(f"no run {run_id!r}", "not_found", "run_id")
        query.reply(query.key_expr, encode_run(rec))

    def _answer_state(self, query: zenoh.Query) -> None:
        run_id = self._run_id_of(query, "/state")
        path = self.history.state_path(run_id)
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            if self.history.summary(run_id) is None:
                raise RunFailed(f"no run {run_id!r}", "not_found", "run_id") from None
            raise RunFailed(f"run {run_id!r} has no learned state", "not_found") from None
        except OSError as e:
            raise RunFailed(f"{path}: cannot read: {e.strerror or e}", "unavailable") from None
        query.reply(query.key_expr, data)

    def _answer_mcap(self, query: zenoh.Query) -> None:
        from hsoc.client.mcap_export import record_to_mcap, shipped_world

        run_id = self._run_id_of(query, "/mcap")
        self.history.mark_interrupted()
        rec = self.history.record(run_id)
        if rec is None:
            raise RunFailed(f"no run {run_id!r}", "not_found", "run_id")
        query.reply(query.key_expr, record_to_mcap(rec, shipped_world(rec.summary.world)))


def _err(message: str, code: str, field: str | None = None) -> bytes:
    return encode_run(RunError(message=message, code=code, field=field))
