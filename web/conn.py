"""The dashboard's HTTP connections: a deadline for each request, a cap on how many, bounded logs.

uvicorn has no timeout for a request's head: a client that opens a connection and then sends
a header byte every few seconds (slowloris), or nothing at all, holds it for ever. A few
hundred of them use up the process's open files; then every ``accept`` fails, the dashboard
is unreachable, and asyncio logs a traceback for each failed try, thousands a second (issue
30, finding 8). :func:`make_server` builds the uvicorn server of ``hsoc web`` and ``hsoc up``
with :class:`DeadlineProtocol`, uvicorn's h11 protocol where

- a connection must deliver a complete request, head and body, within ``header_timeout``
  seconds (:data:`HEADER_TIMEOUT_S`) of being opened or of its last response ending. One that
  does not is closed, with a 408 if it had begun a request head. (uvicorn's keep-alive
  timeout, 5 s, still closes sooner a connection that sends nothing after a response.)
- at most ``max_connections`` (:data:`MAX_CONNECTIONS`, WebSocket viewers included) are open
  at once. The next is answered 503 and closed as soon as it is accepted, so it costs a socket
  for a moment only. The soft open-files limit is raised to hold them and
  :data:`FD_RESERVE` more; where the hard limit does not allow it, the cap is lowered to fit.
- a request head (request line and headers) over :data:`MAX_HEAD` bytes gets h11's 400.

What a client can make happen at will is logged at a bounded rate (``server/ratelog.py``),
without a traceback: the connections closed or refused here, uvicorn's "Invalid HTTP request
received." and asyncio's "socket.accept() out of system resource". The counts are in
:class:`ConnStats`, served by ``/api/health`` as ``connections``.

uvicorn's own ``limit_concurrency`` is not used: it answers 503 only once a request head is
complete, which a slow connection never sends, and it counts WebSocket viewers too, so a
full set of viewers would make the page itself answer 503.
"""

from __future__ import annotations

import asyncio
import logging
from dataclasses import dataclass, field
from typing import Any

import h11
import uvicorn
from uvicorn.protocols.http.h11_impl import H11Protocol

from hsoc.server.ratelog import RateLog

#: Seconds a connection has to deliver a complete request (``--header-timeout``).
HEADER_TIMEOUT_S = 10.0
#: HTTP and WebSocket connections open at once (``--max-connections``).
MAX_CONNECTIONS = 1000
#: The largest request head (bytes): h11's default, stated. The dashboard's own requests need
#: under 2 KiB, but a browser also sends the cookies of every other app on the same host name.
MAX_HEAD = 16 * 1024
#: Connections asyncio accepts in one go (and the listen queue's length): these have sockets
#: before any of them can be refused.
BACKLOG = 128
#: Seconds a refused connection is kept open for its peer to read the 503, at most, and how
#: many may be kept so at once (the next are closed at once).
LINGER_S = 1.0
LINGER_MAX = 64
#: Open files kept beside ``max_connections``: an accept batch, the refused connections that
#: linger, and the rest of the process (zenoh, the history, learned states, logs).
FD_RESERVE = BACKLOG + LINGER_MAX + 64
#: The fewest connections served, whatever the open-files limit.
MIN_CONNECTIONS = 16

log = logging.getLogger(__name__)

_IDLE_LOG = RateLog(log, logging.INFO)  # a connection that sent nothing: a browser's preconnect
_SLOW_LOG = RateLog(log, logging.WARNING)
_FULL_LOG = RateLog(log, logging.WARNING)
_ACCEPT_LOG = RateLog(log, logging.ERROR)
#: Messages of uvicorn's that any client can cause, once per connection.
_CLIENT_NOISE = ("Invalid HTTP request received.", "Unsupported upgrade request.")
_ACCEPT_FAILED = "socket.accept() out of system resource"

_TIMED_OUT = (
    b"HTTP/1.1 408 Request Timeout\r\ncontent-type: text/plain; charset=utf-8\r\n"
    b"connection: close\r\ncontent-length: 16\r\n\r\nrequest timeout\n"
)
_FULL = (
    b"HTTP/1.1 503 Service Unavailable\r\ncontent-type: text/plain; charset=utf-8\r\n"
    b"connection: close\r\nretry-after: 5\r\ncontent-length: 21\r\n\r\ntoo many connections\n"
)


@dataclass(slots=True)
class ConnStats:
    """What the connection limits did, since the server started."""

    max_connections: int
    header_timeout_s: float
    timed_out: int = 0  # closed: no complete request within the timeout
    refused: int = 0  # closed at once: max_connections were open
    stalled: int = 0  # aborted: the peer read nothing of its answer within the timeout
    live: set[Any] = field(default_factory=set, repr=False)  # uvicorn's open connections

    def as_dict(self) -> dict[str, float]:
        return {
            "open": len(self.live),
            "max": self.max_connections,
            "header_timeout_s": self.header_timeout_s,
            "timed_out": self.timed_out,
            "refused": self.refused,
            "stalled": self.stalled,
        }


class DeadlineProtocol(H11Protocol):
    """uvicorn's h11 protocol with a deadline for each request and a cap on connections.

    Use :func:`protocol_class` for one with its limits set. While the peer's side of the h11
    connection is ``IDLE`` (no complete head yet) or ``SEND_BODY``, a timer runs; a complete
    request, a WebSocket upgrade or the connection's end cancels it, and the end of a response
    starts the next one. A peer that stops reading its answers (the transport pauses writing)
    has as long to read again, or the connection is aborted.
    """

    header_timeout: float = HEADER_TIMEOUT_S
    max_connections: int = MAX_CONNECTIONS
    stats: ConnStats = ConnStats(MAX_CONNECTIONS, HEADER_TIMEOUT_S)
    _timer: asyncio.TimerHandle | None = None
    _stall: asyncio.TimerHandle | None = None
    refused = False  # answered 503 (max_connections were open), closing

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self.stats.live = self.connections
        if len(self.connections) > self.max_connections:
            self._refuse(transport)
            return
        self._follow()

    def _refuse(self, transport: asyncio.Transport) -> None:
        """Answer 503 and close: after the peer has read the answer (closing with its request
        unread would reset the connection and lose the answer), within :data:`LINGER_S`, or at
        once while :data:`LINGER_MAX` refused connections linger."""
        self.refused = True
        self.stats.refused += 1
        _FULL_LOG(
            "refused a connection from %s: %d open (--max-connections); %d refused so far",
            self._peer(),
            len(self.connections) - 1,
            self.stats.refused,
        )
        transport.write(_FULL)
        if len(self.connections) > self.max_connections + LINGER_MAX:
            transport.close()
            return
        if transport.can_write_eof():
            transport.write_eof()
        self.loop.call_later(LINGER_S, transport.close)

    def data_received(self, data: bytes) -> None:
        if self.refused:
            return  # what a refused peer sends is read, to be dropped
        super().data_received(data)
        self._follow()

    def on_response_complete(self) -> None:
        super().on_response_complete()
        self._follow()

    def connection_lost(self, exc: Exception | None) -> None:
        self._cancel()
        self._unstall()
        super().connection_lost(exc)

    def pause_writing(self) -> None:
        """The peer does not take what it is sent: it has ``header_timeout`` to start again
        (a peer that never reads would hold the connection and the answer for ever)."""
        super().pause_writing()
        if self._stall is None:
            self._stall = self.loop.call_later(self.header_timeout, self._stalled)

    def resume_writing(self) -> None:
        self._unstall()
        super().resume_writing()

    def _unstall(self) -> None:
        if self._stall is not None:
            self._stall.cancel()
            self._stall = None

    def _stalled(self) -> None:
        self._stall = None
        self.stats.stalled += 1
        _SLOW_LOG(
            "aborted a connection from %s: it read nothing of its answer in %g s "
            "(--header-timeout); %d aborted so far",
            self._peer(),
            self.header_timeout,
            self.stats.stalled,
        )
        self.transport.abort()  # close() would wait for the buffer to drain

    def _waiting(self) -> bool:
        """Whether a request (its head or its body) is still due from the peer."""
        return (
            self.conn.their_state in (h11.IDLE, h11.SEND_BODY)
            and not self.transport.is_closing()
            and self.transport.get_protocol() is self  # not handed to the WebSocket protocol
        )

    def _follow(self) -> None:
        if not self._waiting():
            self._cancel()
        elif self._timer is None:
            self._timer = self.loop.call_later(self.header_timeout, self._expire)

    def _cancel(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None

    def _expire(self) -> None:
        self._timer = None
        if not self._waiting():
            return
        self.stats.timed_out += 1
        began = self.conn.their_state is h11.SEND_BODY or bool(self.conn.trailing_data[0])
        what = "no complete request" if began else "nothing"
        (_SLOW_LOG if began else _IDLE_LOG)(
            "closed a connection from %s: %s in %g s (--header-timeout); %d closed so far",
            self._peer(),
            what,
            self.header_timeout,
            self.stats.timed_out,
        )
        if began and self.conn.their_state is h11.IDLE and self.conn.our_state is h11.IDLE:
            self.transport.write(_TIMED_OUT)  # a response of the app's is not under way
        if self.transport.get_write_buffer_size():
            self.transport.abort()  # an answer it has not read: close() would wait for it
        else:
            self.transport.close()

    def _peer(self) -> str:
        return f"{self.client[0]}:{self.client[1]}" if self.client else "?"


def protocol_class(
    header_timeout: float, max_connections: int, stats: ConnStats
) -> type[DeadlineProtocol]:
    """A :class:`DeadlineProtocol` with these limits, for ``uvicorn.Config(http=...)``."""

    class Limited(DeadlineProtocol):
        pass

    Limited.header_timeout = header_timeout
    Limited.max_connections = max_connections
    Limited.stats = stats
    return Limited


def fit_open_files(connections: int, reserve: int = FD_RESERVE) -> int:
    """How many connections the process can hold: ``connections``, after raising the soft
    open-files limit to ``connections + reserve`` if need be (never past the hard limit), or
    fewer where the hard limit is lower."""
    try:
        import resource
    except ImportError:  # not a POSIX system
        return connections
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    need = connections + reserve
    if soft != resource.RLIM_INFINITY and soft < need:
        new = need if hard == resource.RLIM_INFINITY else min(need, hard)
        try:
            resource.setrlimit(resource.RLIMIT_NOFILE, (new, hard))
            soft = new
        except (OSError, ValueError):
            pass
    if soft == resource.RLIM_INFINITY or soft >= need:
        return connections
    return min(connections, max(soft - reserve, MIN_CONNECTIONS))


class _ClientNoise(logging.Filter):
    """uvicorn's per-connection complaints, passed on to this module's logger at a bounded rate."""

    def __init__(self) -> None:
        super().__init__()
        self._logs: dict[str, RateLog] = {}

    def filter(self, record: logging.LogRecord) -> bool:
        if record.msg not in _CLIENT_NOISE:
            return True
        msg = str(record.msg)
        rate = self._logs.setdefault(msg, RateLog(log, record.levelno))
        rate("uvicorn: %s", msg)
        return False


_NOISE_FILTER = _ClientNoise()


def _loop_exception(loop: asyncio.AbstractEventLoop, context: dict[str, Any]) -> None:
    """The loop's exception handler: a failed ``accept`` (open files used up) is logged at a
    bounded rate, without a traceback; anything else as asyncio would."""
    if context.get("message") == _ACCEPT_FAILED:
        _ACCEPT_LOG("cannot accept a connection: %s", context.get("exception"))
        return
    loop.default_exception_handler(context)


class Server(uvicorn.Server):
    """uvicorn's server, with :func:`_loop_exception` as its event loop's exception handler."""

    async def startup(self, sockets: list[Any] | None = None) -> None:
        asyncio.get_running_loop().set_exception_handler(_loop_exception)
        await super().startup(sockets=sockets)


def make_server(
    app: Any,
    header_timeout: float = HEADER_TIMEOUT_S,
    max_connections: int = MAX_CONNECTIONS,
) -> Server:
    """The uvicorn server of the dashboard ``app`` with these limits; their counts go to
    ``app.state.connections`` (a :class:`ConnStats`)."""
    if not header_timeout > 0:
        raise ValueError(
            f"the header timeout must be a positive number of seconds: {header_timeout}"
        )
    if max_connections < 1:
        raise ValueError(f"at least one connection must be allowed, not {max_connections}")
    fit = fit_open_files(max_connections)
    if fit < max_connections:
        log.warning(
            "the dashboard serves at most %d connections, not %d: the open-files limit is too "
            "low (ulimit -n)",
            fit,
            max_connections,
        )
    stats = ConnStats(fit, header_timeout)
    config = uvicorn.Config(
        app,
        log_level="warning",
        lifespan="on",
        ws="websockets-sansio",
        http=protocol_class(header_timeout, fit, stats),
        h11_max_incomplete_event_size=MAX_HEAD,
        backlog=BACKLOG,
    )
    uv_log = logging.getLogger("uvicorn.error")
    if _NOISE_FILTER not in uv_log.filters:
        uv_log.addFilter(_NOISE_FILTER)
    state = getattr(app, "state", None)
    if state is not None:
        state.connections = stats
    return Server(config)
