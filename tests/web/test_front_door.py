"""A real ``hsoc web`` process against an unauthenticated web client (issue 30, findings 8 and
11): body sizes, foreign Host headers, login guessing, too many viewers, and a token kept out of
``ps``. Each of these tests fails on the code before ``web/guard.py``."""

from __future__ import annotations

import asyncio
import socket
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import httpx2
import pytest
import websockets
from web_helpers import start_web
from zenoh_helpers import free_port, stop

from hsoc.bench.procs import rss_kib

pytestmark = pytest.mark.timeout(120)

TOKEN = "front-door-token-0123456789"


@pytest.fixture
def web(tmp_path: Path) -> Iterator[tuple[Any, str]]:
    tokens = tmp_path / "tokens"
    tokens.write_text(f"# the operators\nalice:{TOKEN}\n")
    proc, base = start_web(free_port(), "--token-file", str(tokens), "--max-viewers", "2")
    try:
        yield proc, base
    finally:
        _, err = stop(proc)
        assert "Traceback" not in err, err[-3000:]


def test_a_body_over_the_limit_is_refused_unread_and_costs_no_memory(
    web: tuple[Any, str],
) -> None:
    """8 parallel 100 MB login bodies took `hsoc up` from 85 MB to 1.2 GB."""
    proc, base = web
    before = rss_kib(proc.pid)
    big = b"x" * (20 * 1024 * 1024)

    def chunks() -> Iterator[bytes]:
        for _ in range(20):
            yield b"y" * (1024 * 1024)

    with httpx2.Client(base_url=base, timeout=30) as h:
        for _ in range(4):
            r = h.post("/api/login", content=big, headers={"Content-Type": "application/json"})
            assert r.status_code == 413, r.text
        r = h.post("/api/login", content=chunks(), headers={"Content-Type": "application/json"})
        assert r.status_code == 413, r.text
        assert h.get("/api/robots").status_code == 200  # and it still serves
    after = rss_kib(proc.pid)
    assert before is not None and after is not None and after - before < 50 * 1024


def test_a_foreign_host_is_refused_and_every_answer_carries_the_security_headers(
    web: tuple[Any, str],
) -> None:
    _, base = web
    with httpx2.Client(base_url=base, timeout=10) as h:
        r = h.get("/api/robots", headers={"Host": "evil.example"})
        assert r.status_code == 421, r.text
        ok = h.get("/")
        assert ok.status_code == 200
        assert "frame-ancestors 'none'" in ok.headers["content-security-policy"]
        assert ok.headers["x-frame-options"] == "DENY"
        assert ok.headers["x-content-type-options"] == "nosniff"
        assert h.get("/api/robots", headers={"Host": "localhost"}).status_code == 200


def test_an_http_1_0_request_without_host_is_served(web: tuple[Any, str]) -> None:
    """A Host is refused unless it names this dashboard, but HTTP/1.0 may send none (curl
    -0, probes): that is answered, not 421."""
    _, base = web
    host, port = base.removeprefix("http://").rsplit(":", 1)
    with socket.create_connection((host, int(port)), timeout=10) as s:
        s.sendall(b"GET /api/robots HTTP/1.0\r\n\r\n")
        head = s.recv(4096).split(b"\r\n", 1)[0]
    assert head.endswith(b" 200 OK"), head


def test_login_guessing_is_slowed_to_ten_tries_a_minute(web: tuple[Any, str]) -> None:
    _, base = web
    with httpx2.Client(base_url=base, timeout=10) as h:
        for _ in range(5):  # logging in does not count
            assert h.post("/api/login", json={"token": TOKEN}).status_code == 200
        codes = [
            h.post("/api/login", json={"token": f"guess-{i:04d}"}).status_code for i in range(12)
        ]
        assert codes[:10] == [401] * 10 and codes[10:] == [429, 429], codes
        r = h.post("/api/login", json={"token": TOKEN})  # even the right one, for a while
        assert r.status_code == 429 and "retry-after" in r.headers


def test_concurrent_guesses_get_no_more_than_ten_tries(web: tuple[Any, str]) -> None:
    _, base = web

    def guess(i: int) -> int:
        with httpx2.Client(base_url=base, timeout=10) as h:
            return h.post("/api/login", json={"token": f"guess-{i:04d}"}).status_code

    with ThreadPoolExecutor(max_workers=20) as pool:
        codes = list(pool.map(guess, range(40)))
    assert codes.count(401) <= 10 and codes.count(401) + codes.count(429) == 40, codes


def test_the_token_file_logs_in_and_keeps_the_token_out_of_ps(web: tuple[Any, str]) -> None:
    proc, base = web
    with httpx2.Client(base_url=base, timeout=10) as h:
        r = h.post("/api/login", json={"token": TOKEN})
        assert r.status_code == 200 and r.json()["operator"] == "alice", r.text
    cmdline = Path(f"/proc/{proc.pid}/cmdline").read_bytes()
    assert TOKEN.encode() not in cmdline


def test_viewers_past_the_cap_are_told_so(web: tuple[Any, str]) -> None:
    _, base = web
    url = base.replace("http://", "ws://") + "/ws/robots/r1"

    async def three() -> tuple[int | None, str]:
        a = await websockets.connect(url)
        b = await websockets.connect(url)
        c = await websockets.connect(url)
        try:
            with pytest.raises(websockets.ConnectionClosed) as closed:
                await asyncio.wait_for(c.recv(), 10)
            rcvd = closed.value.rcvd
            assert rcvd is not None
            return rcvd.code, rcvd.reason
        finally:
            for ws in (a, b, c):
                await ws.close()

    code, reason = asyncio.run(three())
    assert code == 1013 and "too many viewers" in reason, (code, reason)
