"""Helpers of the dashboard tests: tokens, waiting, a simulator + runs daemon stack."""

from __future__ import annotations

import contextlib
import re
import socket
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from fastapi.testclient import TestClient
from zenoh_helpers import endpoint, free_port, start, stop

from hsoc.protocol.zconf import ZenohOptions
from hsoc.web.settings import Settings

ALICE = "alice-token-0123456789"
BOB = "bob-token-0123456789"
ONE_TIME = "one-time-login-token-xyz"
AUTH = {"Authorization": f"Bearer {ALICE}"}
AUTH_BOB = {"Authorization": f"Bearer {BOB}"}


def start_web(
    zport: int, *args: str, preexec_fn: Callable[[], object] | None = None
) -> tuple[Any, str]:
    """``hsoc web ARGS`` in its own process, connected to zenoh on ``zport``; the process and
    the dashboard URL it prints (``preexec_fn``: as :func:`zenoh_helpers.start`'s)."""
    web = start(
        "web", "--port", str(free_port()), "--connect", endpoint(zport), *args,
        log_level="warning", preexec_fn=preexec_fn,
    )  # fmt: skip
    line = web.stdout.readline() if web.stdout else ""
    m = re.search(r"(http://127\.0\.0\.1:\d+)/", line)
    if not m:
        _, err = stop(web)
        raise AssertionError(f"no dashboard URL in {line!r}: {err[-2000:]}")
    return web, m.group(1)


def wait_for(pred: Callable[[], Any], timeout: float, what: str) -> Any:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        got = pred()
        if got:
            return got
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")


class Stack:
    """A simulator (+ optionally a runs daemon) on one zenoh port."""

    def __init__(self, port: int, data_dir: Path) -> None:
        self.port = port
        self.data_dir = data_dir
        self.procs: list[Any] = []

    def settings(self, **kw: Any) -> Settings:
        opts = ZenohOptions(listen=[], connect=[endpoint(self.port)])
        return Settings(
            zenoh=opts,
            tokens={ALICE: "alice", BOB: "bob"},
            login_token=ONE_TIME,
            **kw,
        )

    def start_daemon(self, name: str = "d1", robots: str = "r1", *extra: str) -> Any:
        proc = start(
            "daemon",
            "--name",
            name,
            "--robots",
            robots,
            "--data-dir",
            str(self.data_dir),
            "--connect",
            endpoint(self.port),
            *extra,
        )
        self.procs.append(proc)
        return proc


def robot_ready(c: TestClient, rid: str = "r1") -> dict[str, Any] | None:
    for r in c.get("/api/robots").json():
        if r["id"] == rid and r["info"] is not None and r["step"] is not None:
            return r  # type: ignore[no-any-return]
    return None


@contextlib.contextmanager
def serve(app: Any) -> Iterator[str]:
    """``app`` under a real uvicorn on a free loopback port (a thread of this process); its URL.
    The lifespan (and so the app's zenoh session) ends when the block does."""
    import uvicorn

    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    sock.listen(64)
    port = sock.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning", lifespan="on"))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    try:
        wait_for(lambda: server.started, 20, "uvicorn to start")
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(timeout=15)
        sock.close()
