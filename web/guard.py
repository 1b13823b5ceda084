"""The dashboard's front door: what every HTTP request and WebSocket passes before a route.

A pure ASGI middleware (``app.add_middleware(Guard, ...)``) that

- refuses a ``Host`` that is neither an IP address, ``localhost`` nor a configured name (421):
  a page of another site that resolves its own name to this address (DNS rebinding) cannot
  reach the API;
- refuses a request body over ``max_body`` bytes (413), by its ``Content-Length`` before
  reading, or as it streams in;
- limits failed logins per client address (429 with ``Retry-After``);
- adds the security headers to every response: a Content-Security-Policy that lets the page
  load only its own scripts, styles and connections, no framing (``frame-ancestors 'none'``,
  ``X-Frame-Options: DENY``), ``nosniff`` and no referrer.

Everything it refuses is counted (:attr:`Guard.refused`, by reason).
"""

from __future__ import annotations

import contextlib
import ipaddress
import json
import time
from collections import OrderedDict, deque
from collections.abc import Awaitable, Callable, Iterable, MutableMapping
from typing import Any

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

#: The largest request body (bytes): every body of the API is a few hundred bytes.
MAX_BODY = 64 * 1024
#: Failed logins per client address within the window before the next attempt gets 429.
LOGIN_ATTEMPTS = 10
LOGIN_WINDOW_S = 60.0
#: Client addresses whose attempts are remembered at most (the oldest go first).
LOGIN_CLIENTS = 4096
LOGIN_PATHS = frozenset({"/api/login", "/login"})

CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:; "
    "connect-src 'self'; object-src 'none'; base-uri 'none'; form-action 'self'; "
    "frame-ancestors 'none'"
)
HEADERS = [
    (b"content-security-policy", CSP.encode()),
    (b"x-frame-options", b"DENY"),
    (b"x-content-type-options", b"nosniff"),
    (b"referrer-policy", b"no-referrer"),
]


def host_ok(host: str, allowed: Iterable[str]) -> bool:
    """Whether a ``Host`` header names this server: an IP literal, localhost, or allowed."""
    name = host.strip().lower()
    if name.startswith("["):  # [::1]:8080
        name = name[1 : name.find("]")] if "]" in name else name
    elif name.count(":") == 1:
        name = name.rsplit(":", 1)[0]
    if not name:
        return False
    try:
        ipaddress.ip_address(name)
        return True
    except ValueError:
        pass
    return name in ("localhost", "localhost.") or name in {a.lower() for a in allowed}


class Guard:
    """The middleware; ``allowed_hosts``: names beside IP literals and localhost."""

    def __init__(
        self,
        app: ASGIApp,
        allowed_hosts: Iterable[str] = (),
        max_body: int = MAX_BODY,
        login_attempts: int = LOGIN_ATTEMPTS,
        login_window_s: float = LOGIN_WINDOW_S,
    ) -> None:
        self.app = app
        self.allowed_hosts = tuple(allowed_hosts)
        self.max_body = max_body
        self.login_attempts = login_attempts
        self.login_window_s = login_window_s
        self._logins: OrderedDict[str, deque[float]] = OrderedDict()
        self.refused: dict[str, int] = {}

    def _count(self, why: str) -> None:
        self.refused[why] = self.refused.get(why, 0) + 1

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        kind = scope["type"]
        if kind not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        headers = {k.lower(): v for k, v in scope.get("headers", ())}
        host = headers.get(b"host", b"").decode("latin-1")
        # an HTTP/1.0 request may carry no Host (HTTP/1.1 must: h11 refuses one without);
        # a browser always sends one, so a missing Host is no DNS-rebinding page
        bare = not host and scope.get("http_version") == "1.0"
        if not bare and not host_ok(host, self.allowed_hosts):
            self._count("host")
            if kind == "websocket":
                await send({"type": "websocket.close", "code": 1008})
            else:
                await _reply(send, 421, f"host {host[:100]!r} is not this dashboard's")
            return
        if kind == "websocket":
            await self.app(scope, receive, send)
            return
        login = scope.get("path") in LOGIN_PATHS
        attempt = self._login_attempt(scope) if login else None
        if login and attempt is None:
            self._count("login_rate")
            await _reply(
                send,
                429,
                "too many login attempts; wait a minute",
                [(b"retry-after", str(int(self.login_window_s)).encode())],
            )
            return
        length = headers.get(b"content-length")
        if length is not None:
            try:
                too_big = int(length) > self.max_body
            except ValueError:
                too_big = True
            if too_big:
                self._count("body")
                await _reply(send, 413, self._too_large)
                return
        started = refused = False
        seen = 0

        async def limited_receive() -> Message:
            nonlocal seen, refused, started
            if refused:
                return {"type": "http.disconnect"}
            msg = await receive()
            if msg["type"] == "http.request":
                seen += len(msg.get("body", b""))
                if seen > self.max_body:  # a body streaming in without a Content-Length
                    self._count("body")
                    refused = True
                    if not started:
                        started = True
                        await _reply(send, 413, self._too_large)
                    return {"type": "http.disconnect"}  # the app stops reading; its answer goes
            return msg

        async def secured_send(msg: Message) -> None:
            nonlocal started
            if refused:
                return
            if msg["type"] == "http.response.start":
                started = True
                if attempt is not None and msg.get("status") not in (401, 403):
                    self._login_succeeded(scope, attempt)
                msg = dict(msg)
                msg["headers"] = [*msg.get("headers", ()), *HEADERS]
            await send(msg)

        await self.app(scope, limited_receive, secured_send)

    @property
    def _too_large(self) -> str:
        return f"a request body may hold at most {self.max_body} bytes"

    def _failures(self, scope: Scope) -> deque[float]:
        client = scope.get("client")
        who = str(client[0]) if client else "?"
        times = self._logins.get(who)
        if times is None:
            if len(self._logins) >= LOGIN_CLIENTS:
                self._logins.popitem(last=False)
            times = self._logins[who] = deque()
        self._logins.move_to_end(who)
        now = time.monotonic()
        while times and now - times[0] > self.login_window_s:
            times.popleft()
        return times

    def _login_attempt(self, scope: Scope) -> float | None:
        """Count a login attempt as failed until its answer says otherwise (so concurrent
        guesses cannot all pass the check first); None when the address has no tries left."""
        times = self._failures(scope)
        if len(times) >= self.login_attempts:
            return None
        now = time.monotonic()
        times.append(now)
        return now

    def _login_succeeded(self, scope: Scope, attempt: float) -> None:
        times = self._failures(scope)
        with contextlib.suppress(ValueError):
            times.remove(attempt)


async def _reply(
    send: Send, status: int, detail: str, extra: list[tuple[bytes, bytes]] | None = None
) -> None:
    body = json.dumps({"detail": detail}).encode()
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [
                (b"content-type", b"application/json"),
                (b"content-length", str(len(body)).encode()),
                *HEADERS,
                *(extra or []),
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})
