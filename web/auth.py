"""Who may do what: viewers watch, operators act.

An operator proves who they are with a token: one of the configured tokens (``HSOC_WEB_TOKENS``,
``--token``), sent as ``Authorization: Bearer TOKEN`` or exchanged at ``POST /api/login`` for a
session cookie; or the one-time token ``hsoc up`` prints in its URL (as Jupyter does), which is
good for one login. Tokens are compared in constant time (``hmac.compare_digest`` over SHA-256
digests, so neither the content nor the length of a secret leaks through timing), and every
configured token is compared each time, so the time does not say which one matched.

A browser sends the session cookie with any request, including one a hostile page makes, so a
request that acts with a cookie must come from an allowed origin (the page's own, or one listed in
the settings); so must every WebSocket (a browser always sends Origin there).
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
import time
from dataclasses import dataclass
from urllib.parse import urlsplit

from fastapi import HTTPException, Request
from starlette.requests import HTTPConnection

COOKIE = "hsoc_session"
MAX_TOKEN_LEN = 512


def _digest(s: str) -> bytes:
    return hashlib.sha256(s.encode("utf-8", "surrogatepass")).digest()


@dataclass(slots=True)
class Operator:
    name: str
    via: str  # "cookie" | "bearer"


class Auth:
    """Tokens, the one-time login token and the sessions they open (in memory)."""

    def __init__(
        self,
        tokens: dict[str, str],
        login_token: str | None = None,
        session_ttl_s: float = 12 * 3600.0,
        allowed_origins: tuple[str, ...] = (),
    ) -> None:
        self._tokens = [(_digest(secret), name) for secret, name in tokens.items()]
        self._login = _digest(login_token) if login_token else None
        self._sessions: dict[str, tuple[str, float]] = {}
        self.ttl = session_ttl_s
        self.allowed_origins = {o.rstrip("/") for o in allowed_origins}
        self.refused = 0  # failed logins and bad tokens, for /api/health

    @property
    def has_operators(self) -> bool:
        return bool(self._tokens) or self._login is not None

    def check_token(self, candidate: str) -> str | None:
        """The operator name of a configured token, or None. Constant time in the candidate."""
        if not candidate or len(candidate) > MAX_TOKEN_LEN:
            return None
        d = _digest(candidate)
        found: str | None = None
        for secret, name in self._tokens:  # no early exit: the time does not tell which matched
            if hmac.compare_digest(d, secret):
                found = name
        return found

    def login(self, candidate: str) -> tuple[str, str] | None:
        """Exchange a token for a session: ``(session id, operator name)`` or None."""
        name = self.check_token(candidate)
        login = self._login
        if (
            name is None
            and login is not None
            and len(candidate) <= MAX_TOKEN_LEN
            and hmac.compare_digest(_digest(candidate), login)
        ):
            self._login = None  # one-time: good for exactly one login
            name = "operator"
        if name is None:
            self.refused += 1
            return None
        sid = secrets.token_urlsafe(32)
        self._sessions[sid] = (name, time.monotonic() + self.ttl)
        return sid, name

    def logout(self, sid: str | None) -> None:
        if sid:
            self._sessions.pop(sid, None)

    def session(self, sid: str | None) -> str | None:
        if not sid or len(sid) > MAX_TOKEN_LEN:
            return None
        entry = self._sessions.get(sid)
        if entry is None:
            return None
        name, expires = entry
        if time.monotonic() > expires:
            del self._sessions[sid]
            return None
        return name

    def identify(self, conn: HTTPConnection) -> Operator | None:
        """The operator behind a request or WebSocket, if any (bearer token first)."""
        header = conn.headers.get("authorization", "")
        if header[:7].lower() == "bearer ":
            name = self.check_token(header[7:].strip())
            if name is None:
                self.refused += 1
                return None
            return Operator(name, "bearer")
        name = self.session(conn.cookies.get(COOKIE))
        return Operator(name, "cookie") if name is not None else None

    def origin_ok(self, conn: HTTPConnection) -> bool:
        """No Origin (not a browser), the page's own origin, or an allowed one."""
        origin = conn.headers.get("origin")
        if origin is None:
            return True
        origin = origin.rstrip("/")
        if origin in self.allowed_origins:
            return True
        host = conn.headers.get("host")
        parts = urlsplit(origin)
        return host is not None and parts.scheme in ("http", "https") and parts.netloc == host


def auth_of(conn: HTTPConnection) -> Auth:
    auth: Auth = conn.app.state.auth
    return auth


def viewer(request: Request) -> Operator | None:
    """Dependency: the operator if there is one; viewers (None) may watch."""
    return auth_of(request).identify(request)


def operator(request: Request) -> Operator:
    """Dependency: an operator, or 401 (no or bad credentials) / 403 (a foreign origin)."""
    auth = auth_of(request)
    op = auth.identify(request)
    if op is None:
        raise HTTPException(
            status_code=401,
            detail="operators only: log in with an operator token (or send Authorization: "
            "Bearer TOKEN)",
            headers={"WWW-Authenticate": "Bearer"},
        )
    if op.via == "cookie" and not auth.origin_ok(request):
        raise HTTPException(
            status_code=403, detail=f"origin {request.headers.get('origin')!r} is not allowed"
        )
    return op
