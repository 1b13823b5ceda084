"""Fixtures of the dashboard tests: a real simulator and a real runs daemon in their own processes,
and the app (its own zenoh session, opened in its lifespan) connected to them through TestClient.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

sys.path.insert(0, str(Path(__file__).resolve().parent))

from web_helpers import Stack, robot_ready, wait_for
from zenoh_helpers import free_port, start_server, stop

from hsoc.web.app import create_app


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    """A realtime simulator r1 (x4 speed-up, so runs are quick) and a runs daemon d1."""
    port = free_port()
    st = Stack(port, tmp_path_factory.mktemp("web-history"))
    server = start_server(port, "--speedup", "4", "--world", "table1")
    st.procs.append(server)
    try:
        st.start_daemon()
        yield st
    finally:
        for p in reversed(st.procs):
            stop(p)


@pytest.fixture(scope="module")
def client(stack: Stack) -> Iterator[TestClient]:
    """The app connected to the stack, with r1 listed and the daemon seen."""
    app = create_app(stack.settings())
    with TestClient(app, base_url="http://127.0.0.1") as c:
        wait_for(lambda: robot_ready(c), 60, "robot r1 in /api/robots")
        wait_for(lambda: c.get("/api/health").json()["daemons"], 60, "the runs daemon")
        yield c
