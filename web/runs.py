"""The runs daemons, seen from the dashboard: start and stop runs, browse the history.

A run started here is asked of a client daemon over zenoh (docs/RUNS.md), exactly as the command
line would: the daemon drives the robot and records the run. Daemons are found by their
liveliness tokens (``@hsoc/client/<name>``); with several, a request goes to the one that drives
the robot (its ``status`` lists it), and history queries go to all of them (merged, de-duplicated:
daemons on one data dir serve the same runs).

Error replies carry a ``RunError`` code that maps to a 4xx status; a daemon that does not answer
is a 404 ("not answering"), never an empty page.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from typing import Any, TypeVar

import zenoh

from hsoc.protocol import ProtocolError, keys
from hsoc.protocol.finite import finite
from hsoc.protocol.runs import (
    ClientStatus,
    RunError,
    RunList,
    RunPacket,
    RunQuery,
    RunRecord,
    RunRequest,
    RunStarted,
    RunStop,
    RunStopped,
    decode_run,
    encode_run,
    record_dict,
    summary_dict,
)

log = logging.getLogger(__name__)

R = TypeVar("R", bound=RunPacket)

#: run/start prepares the run (robot info, control, the simulator's world) before it answers, and
#: run/stop waits for the run's thread: longer than a read (the daemon's own START_TIMEOUT_S,
#: 5 s, in client/runner.py and STOP_TIMEOUT_S, 10 s, in client/service.py).
START_TIMEOUT_S = 12.0
STOP_TIMEOUT_S = 15.0

#: RunError codes -> HTTP status. No 5xx: a daemon's trouble is the request's failed dependency.
STATUS_OF_CODE = {
    "bad_request": 400,
    "unknown_robot": 404,
    "busy": 409,
    "not_found": 404,
    "unavailable": 424,
    "internal": 424,
}


class RunsError(Exception):
    """A runs request that failed; ``status`` is the HTTP status, ``code`` the daemon's code."""

    def __init__(self, status: int, message: str, code: str = "", field: str | None = None) -> None:
        super().__init__(message)
        self.status = status
        self.message = message
        self.code = code
        self.field = field

    def detail(self) -> dict[str, Any]:
        return {"message": self.message, "code": self.code or None, "field": self.field}


def _json_ready(d: dict[str, Any], what: str) -> dict[str, Any]:
    bad: list[str] = []
    out: dict[str, Any] = finite(d, "", bad)
    if bad:
        log.warning("%s: non-finite numbers sent as null: %s", what, ", ".join(bad[:10]))
    return out


class Runs:
    """A proxy to every runs daemon on the network. Use on the asyncio loop."""

    def __init__(self, session: zenoh.Session, timeout: float = 2.0) -> None:
        self.session = session
        self.timeout = timeout
        self.daemons: set[str] = set()
        #: Daemon tokens whose name is not a key chunk (``@hsoc/client/x!y``): ignored.
        self.bad_names = 0
        self.changes = 0  # run/changed samples seen: the page refreshes its lists on a change
        self.changed = asyncio.Event()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._entities: list[Any] = []

    def start(self) -> None:
        self._loop = loop = asyncio.get_running_loop()

        def on_alive(sample: zenoh.Sample) -> None:
            key, put = str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(self._on_alive, key, put)

        def on_changed(sample: zenoh.Sample) -> None:
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(self._on_changed)

        self._entities = [
            self.session.liveliness().declare_subscriber(
                keys.client_alive("*"), on_alive, history=True
            ),
            self.session.declare_subscriber(keys.run_changed("*"), on_changed),
        ]

    def close(self) -> None:
        for ent in self._entities:
            with contextlib.suppress(Exception):
                ent.undeclare()
        self._entities = []

    def _on_alive(self, key: str, alive: bool) -> None:
        name = key.rsplit("/", 1)[-1]
        if key != f"@{keys.PREFIX}/client/{name}":
            return
        try:
            keys.check_id(name, "runs daemon name")
        except ValueError as e:
            self.bad_names += 1
            if self.bad_names <= 10:
                log.warning("ignoring a runs daemon token: %s", str(e)[:200])
            return
        if alive:
            self.daemons.add(name)
        else:
            self.daemons.discard(name)
        self._on_changed()

    def _on_changed(self) -> None:
        self.changes += 1
        old, self.changed = self.changed, asyncio.Event()
        old.set()

    # ------------------------------------------------------------ zenoh gets

    def _get(self, key: str, payload: bytes | None, timeout: float | None = None) -> bytes:
        """A blocking get: the reply's bytes, or RunsError (error reply / no reply)."""
        wait = self.timeout if timeout is None else timeout
        for reply in self.session.get(key, payload=payload, timeout=wait):
            if reply.ok is not None:
                return bytes(reply.ok.payload.to_bytes())
            raw = reply.err.payload.to_bytes() if reply.err is not None else b""
            try:
                err = decode_run(raw, RunError)
            except ProtocolError:
                text = raw.decode("utf-8", "replace") or "error"
                if text == "Timeout":  # zenoh's own reply when the queryable took too long
                    raise RunsError(
                        404,
                        f"the runs daemon did not answer within {wait:.0f} s ({key})",
                        "not_answering",
                    ) from None
                raise RunsError(424, f"{key}: {text}", "internal") from None
            raise RunsError(STATUS_OF_CODE.get(err.code, 400), err.message, err.code, err.field)
        raise RunsError(404, f"the runs daemon is not answering ({key})", "not_answering")

    async def _ask(
        self, key: str, request: RunPacket | None, expect: type[R], timeout: float | None = None
    ) -> R:
        data = None if request is None else encode_run(request)
        raw = await asyncio.to_thread(self._get, key, data, timeout)
        try:
            return decode_run(raw, expect)
        except ProtocolError as e:
            raise RunsError(424, f"the runs daemon sent a bad reply: {e}", "internal") from None

    def _names(self) -> list[str]:
        if not self.daemons:
            raise RunsError(404, "no runs daemon is running (start `hsoc up` or `hsoc daemon`)")
        return sorted(self.daemons)

    # ------------------------------------------------------------ operations

    async def status(self) -> list[dict[str, Any]]:
        out: list[dict[str, Any]] = []
        for name in sorted(self.daemons):
            try:
                st = await self._ask(keys.client_status(name), None, ClientStatus)
                out.append(
                    {
                        "name": st.name,
                        "robots": st.robots,
                        "running": [
                            {
                                "run_id": a.run_id,
                                "robot": a.robot,
                                "controller": a.controller,
                                "step": a.step,
                                "captures": a.captures,
                                "collisions": a.collisions,
                                "status": a.status,
                            }
                            for a in st.running
                        ],
                        "history_errors": st.history_errors,
                        "last_error": st.last_error,
                        "worlds": st.worlds,
                        "answering": True,
                    }
                )
            except RunsError as e:
                out.append({"name": name, "answering": False, "error": e.message})
        return out

    async def _daemon_for(self, robot: str, wanted: str | None) -> str:
        names = self._names()
        if wanted is not None:
            if wanted not in names:
                raise RunsError(404, f"runs daemon {wanted!r} is not running", "unknown_daemon")
            return wanted
        if len(names) == 1:
            return names[0]
        for name in names:
            with contextlib.suppress(RunsError):
                st = await self._ask(keys.client_status(name), None, ClientStatus)
                if robot in st.robots:
                    return name
        raise RunsError(404, f"no runs daemon drives robot {robot!r}", "unknown_robot")

    async def start_run(self, req: RunRequest, daemon: str | None = None) -> dict[str, Any]:
        name = await self._daemon_for(req.robot, daemon)
        if req.options:  # an older daemon would drop them silently and run the defaults
            st = await self._ask(keys.client_status(name), None, ClientStatus)
            if "options" not in st.features:
                raise RunsError(
                    400,
                    f"runs daemon {name!r} is of an older hsoc and takes no options: "
                    "upgrade it, or start the run without options",
                    "bad_request",
                    "options",
                )
        started = await self._ask(keys.run_start(name), req, RunStarted, START_TIMEOUT_S)
        return {"run_id": started.run_id, "robot": started.robot, "daemon": name}

    async def stop_run(self, run_id: str | None = None, robot: str | None = None) -> dict[str, Any]:
        last: RunsError | None = None
        for name in self._names():
            try:
                r = await self._ask(
                    keys.run_stop(name), RunStop(run_id, robot), RunStopped, STOP_TIMEOUT_S
                )
                return {"run_id": r.run_id, "status": r.status, "daemon": name}
            except RunsError as e:
                last = e
                if e.code not in ("not_found", "unknown_robot", "not_answering"):
                    raise
        assert last is not None
        raise last

    async def stop_robot(self, robot: str) -> str:
        """For the E-stop: stop whatever run a daemon has on ``robot``; say what happened."""
        try:
            r = await self.stop_run(robot=robot)
            return f"run {r['run_id']} {r['status']}"
        except RunsError as e:
            return f"no run stopped ({e.message})"

    async def list(self, query: RunQuery) -> dict[str, Any]:
        names = self._names()
        if len(names) == 1:
            page = await self._ask(keys.runs(names[0]), query, RunList)
            return {
                "runs": [_json_ready(summary_dict(s), "run list") for s in page.runs],
                "total": page.total,
                "limit": page.limit,
                "offset": page.offset,
            }
        wide = RunQuery(
            query.robot,
            query.controller,
            query.world,
            query.status,
            query.source,
            limit=min(1000, query.limit + query.offset),
            offset=0,
        )
        seen: dict[str, dict[str, Any]] = {}
        total = 0
        for name in names:
            try:
                page = await self._ask(keys.runs(name), wide, RunList)
            except RunsError as e:
                log.warning("runs of %s: %s", name, e.message)
                continue
            total = max(total, page.total)
            for s in page.runs:
                seen.setdefault(s.run_id, _json_ready(summary_dict(s), "run list"))
        runs = sorted(seen.values(), key=lambda s: s["started"], reverse=True)
        return {
            "runs": runs[query.offset : query.offset + query.limit],
            "total": max(total, len(seen)),
            "limit": query.limit,
            "offset": query.offset,
        }

    async def record(self, run_id: str) -> dict[str, Any]:
        last: RunsError | None = None
        for name in self._names():
            try:
                rec = await self._ask(keys.run_record(name, run_id), None, RunRecord)
                return _json_ready(record_dict(rec), f"run {run_id}")
            except RunsError as e:
                last = e
                if e.code not in ("not_found", "not_answering"):
                    raise
        assert last is not None
        raise RunsError(404, f"no run {run_id!r} in the history", "not_found")

    async def state(self, run_id: str) -> bytes:
        last: RunsError | None = None
        for name in self._names():
            try:
                return await asyncio.to_thread(self._get, keys.run_state(name, run_id), None)
            except RunsError as e:
                last = e
                if e.code not in ("not_found", "not_answering"):
                    raise
        assert last is not None
        raise last
