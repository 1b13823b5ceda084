"""A real ``hsoc web`` process against slow HTTP connections (issue 30, finding 8: "slow
connections are never cut: 300 of them made it unreachable and wrote 122,800 tracebacks").

The attackers are raw sockets: some send nothing, some a partial request head and then a
byte every half second (slowloris), some a complete head and a body that never ends. Without
``web/conn.py`` they are held for ever; with a soft open-files limit under what they take,
every ``accept`` then fails, new clients get no answer, and asyncio logs a traceback for each
failed try, thousands a second.
"""

from __future__ import annotations

import contextlib
import resource
import selectors
import socket
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import httpx2
import pytest
from web_helpers import start_web, wait_for
from zenoh_helpers import free_port, stderr_of, stop

pytestmark = pytest.mark.timeout(120)

#: What each kind of slow connection sends when it opens; "head" and "body" then trickle a
#: byte every :data:`TRICKLE_S`.
OPENING = {
    "silent": b"",
    "head": b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ",
    "body": b"POST /api/robots/r1/drive HTTP/1.1\r\nHost: 127.0.0.1\r\n"
    b'Content-Type: application/json\r\nContent-Length: 1000\r\n\r\n{"v": 0.1, "dhead": "',
}
TRICKLE_S = 0.5
#: Log lines the server may write in all (the closes are logged at a bounded rate).
MAX_LOG_LINES = 60


@dataclass
class Slow:
    kind: str
    sock: socket.socket
    opened: float = field(default_factory=time.monotonic)
    got: bytes = b""


@dataclass
class Closed:
    kind: str
    lifetime: float
    got: bytes


class Slowloris(threading.Thread):
    """``n`` slow connections to ``port``, kept at ``n`` (one the server closes is opened
    again) until :meth:`finish`; then it waits for the server to close the rest."""

    def __init__(self, port: int, n: int) -> None:
        super().__init__(daemon=True)
        self.port = port
        self.n = n
        self.open: dict[int, Slow] = {}
        self.closed: list[Closed] = []
        self.left_open: list[Slow] = []  # still open when it gave up waiting
        self.opened = 0
        self._sel = selectors.DefaultSelector()
        self._finishing = threading.Event()
        self._give_up = float("inf")

    def finish(self, wait_s: float) -> None:
        """Open no more; wait up to ``wait_s`` for the server to close the rest."""
        self._give_up = time.monotonic() + wait_s
        self._finishing.set()
        self.join(wait_s + 10)

    def _connect(self) -> None:
        kind = ("silent", "head", "body")[self.opened % 3]
        sock = socket.create_connection(("127.0.0.1", self.port), timeout=10)
        if OPENING[kind]:
            sock.sendall(OPENING[kind])
        sock.setblocking(False)
        self.opened += 1
        slow = self.open[sock.fileno()] = Slow(kind, sock)
        self._sel.register(sock, selectors.EVENT_READ, slow)

    def _read(self, slow: Slow) -> None:
        try:
            data = slow.sock.recv(4096)
        except BlockingIOError:
            return
        except OSError:  # reset
            data = b""
        if data:
            slow.got += data
            return
        self._sel.unregister(slow.sock)
        del self.open[slow.sock.fileno()]
        slow.sock.close()
        self.closed.append(Closed(slow.kind, time.monotonic() - slow.opened, slow.got))

    def _trickle(self) -> None:
        for slow in list(self.open.values()):
            if slow.kind != "silent":
                with contextlib.suppress(OSError):
                    slow.sock.send(b"x")

    def run(self) -> None:
        next_trickle = time.monotonic() + TRICKLE_S
        while True:
            while not self._finishing.is_set() and len(self.open) < self.n:
                self._connect()
            if self._finishing.is_set() and (not self.open or time.monotonic() > self._give_up):
                break
            for key, _ in self._sel.select(0.05):
                self._read(key.data)
            if time.monotonic() >= next_trickle:
                self._trickle()
                next_trickle = time.monotonic() + TRICKLE_S
        self.left_open = list(self.open.values())
        for slow in self.left_open:
            slow.sock.close()


def _answers(base: str, seconds: float) -> list[tuple[str, int | str]]:
    """GET / and /api/robots, each on a new connection, for ``seconds`` (once at least): path
    and status (or ``"timeout"``, or the name of another transport error)."""
    out: list[tuple[str, int | str]] = []
    end = time.monotonic() + seconds
    while not out or time.monotonic() < end:  # one round at least
        for path in ("/", "/api/robots"):
            try:
                out.append((path, httpx2.get(base + path, timeout=10).status_code))
            except httpx2.TimeoutException:
                out.append((path, "timeout"))
            except httpx2.TransportError as e:  # e.g. reset: refused, but not left waiting
                out.append((path, type(e).__name__))
        if time.monotonic() < end:
            time.sleep(0.2)
    return out


def _health(base: str) -> dict[str, Any]:
    r = httpx2.get(base + "/api/health", timeout=10)
    assert r.status_code == 200, r.text
    return r.json()  # type: ignore[no-any-return]


def _check_log(err: str, what: str) -> None:
    assert "Traceback" not in err, err[-3000:]
    lines = err.splitlines()
    assert len(lines) <= MAX_LOG_LINES, f"{len(lines)} log lines for {what}: {err[-3000:]}"


def test_slow_connections_are_cut_and_the_dashboard_still_answers() -> None:
    proc, base = start_web(free_port(), "--header-timeout", "1")
    try:
        attack = Slowloris(int(base.rsplit(":", 1)[1]), 300)
        attack.start()
        answers = _answers(base, 8.0)  # while 300 slow connections are open, again and again
        attack.finish(wait_s=30)
        health = _health(base)
    finally:
        _, err = stop(proc)

    assert answers and all(code == 200 for _, code in answers), answers
    assert not attack.left_open, f"{len(attack.left_open)} slow connections never closed"
    assert len(attack.closed) >= 600, len(attack.closed)  # 300, cut and opened again
    lifetimes = sorted(c.lifetime for c in attack.closed)
    assert lifetimes[0] >= 0.9 and lifetimes[-1] < 20, (lifetimes[:3], lifetimes[-3:])
    for c in attack.closed:
        if c.kind == "head":
            assert c.got.startswith(b"HTTP/1.1 408 "), c
        elif c.kind == "silent":
            assert c.got == b"", c
        else:  # the app was reading the body: no answer, or a refusal
            assert not c.got.startswith(b"HTTP/1.1 200"), c
    conns = health["connections"]
    assert conns["timed_out"] >= len(attack.closed) and conns["refused"] == 0, conns
    _check_log(err, f"{len(attack.closed)} slow connections")


def _open_files_256() -> None:
    resource.setrlimit(resource.RLIMIT_NOFILE, (256, 256))


def test_300_slow_connections_over_the_open_files_limit_leave_it_answering() -> None:
    """The finding as it was: 300 slow connections to a dashboard that may open 256 files,
    with the default options. Before, every ``accept`` failed (each logged with a traceback)
    and new clients waited in vain; now the connections past what fits are answered 503 at
    once, and the dashboard serves again as soon as the slow ones are gone."""
    proc, base = start_web(free_port(), preexec_fn=_open_files_256)
    socks: list[socket.socket] = []
    try:
        port = int(base.rsplit(":", 1)[1])
        for _ in range(300):
            s = socket.create_connection(("127.0.0.1", port), timeout=10)
            s.sendall(OPENING["head"])
            socks.append(s)
        during = _answers(base, 3.0)
        log_during = stderr_of(proc)
        for s in socks:
            s.close()
        socks = []
        wait_for(lambda: _answers(base, 0.0) == [("/", 200), ("/api/robots", 200)], 20, "a 200")
        after = _answers(base, 1.0)
    finally:
        for s in socks:
            s.close()
        _, err = stop(proc)
    # an answer or a refusal (503, or a reset past the refusals that linger), never a wait
    assert during and all(code != "timeout" for _, code in during), during
    assert all(isinstance(code, str) or code in (200, 503) for _, code in during), during
    assert after and all(code == 200 for _, code in after), after
    _check_log(log_during, "300 slow connections")
    _check_log(err, "300 slow connections")


def test_connections_past_the_cap_are_answered_503_and_the_rest_cut() -> None:
    proc, base = start_web(free_port(), "--header-timeout", "1", "--max-connections", "20")
    socks: list[socket.socket] = []
    try:
        port = int(base.rsplit(":", 1)[1])
        for _ in range(60):
            s = socket.create_connection(("127.0.0.1", port), timeout=15)
            s.sendall(OPENING["head"])
            socks.append(s)
        got = []
        for s in socks:
            data = b""
            with contextlib.suppress(OSError):
                while chunk := s.recv(4096):
                    data += chunk
            got.append(data.split(b"\r\n", 1)[0])
        health = _health(base)
        after = httpx2.get(base + "/api/robots", timeout=10).status_code
    finally:
        for s in socks:
            s.close()
        _, err = stop(proc)
    codes = [line[9:12] for line in got]
    assert set(codes) <= {b"408", b"503"} and b"503" in codes, got
    conns = health["connections"]
    assert conns["max"] == 20, conns
    assert conns["refused"] == codes.count(b"503") and conns["timed_out"] >= codes.count(b"408")
    assert after == 200
    _check_log(err, "60 connections")


def test_a_peer_that_never_reads_its_answers_is_aborted() -> None:
    """Pipelined requests from a peer that reads nothing: the answers fill its socket and the
    server's buffer, the transport pauses writing, and without the write deadline the
    connection (and every answer queued for it) stayed for ever."""
    proc, base = start_web(free_port(), "--header-timeout", "1")
    host, port = base.removeprefix("http://").rsplit(":", 1)
    try:
        s = socket.socket()
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        s.connect((host, int(port)))
        req = f"GET /static/app.js HTTP/1.1\r\nHost: {host}\r\n\r\n".encode()
        s.sendall(req * 400)  # about 12 MB of answers, read by no one
        time.sleep(1.0)  # the answers pile up
        assert wait_for(lambda: _health(base)["connections"]["open"] <= 1, 30, "it to close")
        assert _health(base)["connections"]["stalled"] >= 1
        s.close()
    finally:
        _, err = stop(proc)
    assert "Traceback" not in err, err[-3000:]
