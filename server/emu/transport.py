"""Byte transports for the emulators: a TCP port, a connected socket, or a file descriptor.

An emulator is a :class:`Device`: bytes from the client in, immediate replies out, plus a
fresh session per connection. An :class:`Endpoint` owns one byte stream and one thread that
reads it with ``select`` and ``os.read`` (non-blocking fds, ``os.write`` with a short deadline)
and hands the bytes to its device; the cycle's SIPs and scans come from whoever steps the
simulator, through :meth:`Endpoint.send`, which any thread may call::

    ep = serve_tcp(firmware, port=8101)            # MobileSim's port; one client at a time
    ep.send(firmware.on_step(out))                 # once per simulator cycle
    ep.stop()                                      # closes the client and the listening socket

    pty = open_pty()                               # a serial line for a pyserial client:
    ep = serve_fd(firmware, pty.master)            # the client opens pty.path (/dev/pts/N)

TCP follows MobileSim: one client at a time; a connection made while one is being served is
accepted and closed at once (MobileSim closes its listening socket meanwhile); each new
connection starts a fresh session (:meth:`Device.connect`), a closed one ends it
(:meth:`Device.disconnect`). A file descriptor is a serial line: it has no connections, so the
session spans the endpoint's life, and a pty whose other side is closed just loses what is
written to it, as a serial port with no cable does.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import os
import select
import socket
import threading
import time
import tty
from dataclasses import dataclass
from types import TracebackType
from typing import Protocol

log = logging.getLogger(__name__)

#: How often a reader looks up from an idle line: it flushes half packets (the device's
#: ``idle``) and notices a stop request this often at worst (a stop also wakes it at once).
IDLE_S = 0.1
#: A write that cannot finish within this long drops the rest (a client that stopped reading).
WRITE_TIMEOUT_S = 0.5
#: The same for the per-cycle output written from a stepping loop, which must not stall.
CYCLE_WRITE_TIMEOUT_S = 0.01
READ_SIZE = 65536
#: How long a new TCP client waits for the old one's close to show before it is refused.
RECONNECT_GRACE_S = 0.3


class Device(Protocol):
    """What an endpoint needs from an emulator (:class:`PioneerFirmware`, :class:`SickLaser`)."""

    def connect(self) -> bytes: ...  # a client arrived: fresh session; bytes to send at once
    def receive(self, data: bytes) -> bytes: ...  # client bytes in; immediate replies out
    def idle(self) -> bytes: ...  # the line is quiet: flush half packets
    def disconnect(self) -> None: ...  # the client is gone


@dataclass(slots=True)
class EndpointStats:
    sessions: int = 0
    bytes_in: int = 0
    bytes_out: int = 0
    dropped_writes: int = 0  # sends that could not be (fully) written
    refused: int = 0  # TCP connections closed because a client was already served


class Endpoint:
    """One device on one byte stream, served by a thread (subclasses: where bytes come from)."""

    def __init__(self, device: Device, name: str, *, idle_s: float = IDLE_S) -> None:
        self.device = device
        self.name = name
        self.idle_s = idle_s
        self.stats = EndpointStats()
        self._wlock = threading.Lock()
        self._fd: int | None = None  # the stream send() writes to; None = no client
        self._stopping = threading.Event()
        self._wake_r, self._wake_w = os.pipe()
        self._thread: threading.Thread | None = None

    # ------------------------------------------------------------ lifecycle

    def start(self) -> Endpoint:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run_logged, name=self.name, daemon=True)
            self._thread.start()
        return self

    def stop(self, timeout: float = 2.0) -> None:
        """End the session, close the stream, join the thread. Idempotent."""
        self._stopping.set()
        with contextlib.suppress(OSError):
            os.write(self._wake_w, b"x")
        t = self._thread
        if t is not None and t is not threading.current_thread():
            t.join(timeout)
            if t.is_alive():
                log.warning("%s: reader thread did not stop within %.1f s", self.name, timeout)
        if t is None or not t.is_alive():
            for fd in (self._wake_r, self._wake_w):
                with contextlib.suppress(OSError):
                    os.close(fd)
            self._wake_r = self._wake_w = -1

    def __enter__(self) -> Endpoint:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()

    @property
    def connected(self) -> bool:
        return self._fd is not None

    def wait_connected(self, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not self.connected:
            if time.monotonic() > deadline:
                return False
            time.sleep(0.01)
        return True

    # ------------------------------------------------------------ bytes out

    def send(self, data: bytes, timeout: float = WRITE_TIMEOUT_S) -> bool:
        """Write ``data`` to the client, if there is one (thread-safe; False if dropped).

        A client that does not read loses what does not fit within ``timeout``: a stepping
        loop passes CYCLE_WRITE_TIMEOUT_S, so a stalled client cannot slow the robot's clock
        (a serial line with no one listening loses the bytes too)."""
        if not data:
            return True
        with self._wlock:
            fd = self._fd
            if fd is None:
                return False
            ok = _write_all(fd, data, timeout)
            if ok:
                self.stats.bytes_out += len(data)
            else:
                self.stats.dropped_writes += 1
            return ok

    # ------------------------------------------------------------ the reader

    def _run_logged(self) -> None:
        try:
            self._run()
        except Exception:
            log.exception("%s: transport failed", self.name)

    def _run(self) -> None:  # pragma: no cover - subclasses
        raise NotImplementedError

    def _attach(self, fd: int) -> None:
        """A client is on ``fd``: start its session."""
        os.set_blocking(fd, False)
        with self._wlock:
            self._fd = fd
        self.stats.sessions += 1
        self.send(self.device.connect())

    def _detach(self) -> None:
        """The session ends (EOF, error or stop): tell the device, forget the stream."""
        with self._wlock:
            self._fd = None
        try:
            self.device.disconnect()
        except Exception:
            log.exception("%s: device disconnect failed", self.name)

    def _feed(self, fd: int) -> bool:
        """Read what ``fd`` has and hand it to the device; False on EOF or a dead stream."""
        try:
            data = os.read(fd, READ_SIZE)
        except (BlockingIOError, InterruptedError):
            return True
        except OSError as e:
            return self._read_error(e)
        if not data:
            return False
        self.stats.bytes_in += len(data)
        self.send(self.device.receive(data))
        return True

    def _read_error(self, e: OSError) -> bool:
        log.info("%s: read failed: %s", self.name, e)
        return False

    def _idle(self) -> None:
        self.send(self.device.idle())


class TcpEndpoint(Endpoint):
    """A TCP listening port (bound at construction, so ``port`` is known at once; port 0 picks
    a free one). One client at a time, a fresh session per connection (module docstring)."""

    def __init__(
        self, device: Device, port: int = 0, host: str = "127.0.0.1", *, idle_s: float = IDLE_S
    ) -> None:
        self._lsock = socket.create_server((host, port), backlog=4)
        self._lsock.setblocking(False)
        self.host = host
        self.port: int = self._lsock.getsockname()[1]
        super().__init__(device, f"emu-tcp-{self.port}", idle_s=idle_s)
        self._conn: socket.socket | None = None

    def stop(self, timeout: float = 2.0) -> None:
        started = self._thread is not None
        super().stop(timeout)
        if not started:
            self._lsock.close()

    def _run(self) -> None:
        lsock = self._lsock
        try:
            while not self._stopping.is_set():
                watch: list[int | socket.socket] = [self._wake_r, lsock]
                if self._conn is not None:
                    watch.append(self._conn)
                ready, _, _ = select.select(watch, [], [], self.idle_s)
                if self._wake_r in ready:
                    break
                conn = self._conn
                if conn is not None and conn in ready:
                    if not self._feed(conn.fileno()):
                        self._close_client("closed by the client")
                elif not ready and conn is not None:
                    self._idle()
                if lsock in ready:  # after the old client's EOF: a reconnect is not refused
                    self._accept()
        finally:
            self._close_client("endpoint stopped")
            lsock.close()

    def _accept(self) -> None:
        try:
            conn, peer = self._lsock.accept()
        except (BlockingIOError, InterruptedError):
            return
        except OSError as e:
            log.warning("%s: accept failed: %s", self.name, e)
            return
        if self._conn is not None:
            self._settle()
        if self._conn is not None:
            self.stats.refused += 1
            log.info("%s: refused %s: a client is already connected", self.name, peer)
            conn.close()
            return
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._conn = conn
        log.info("%s: client %s connected", self.name, peer)
        self._attach(conn.fileno())

    def _settle(self) -> None:
        """A new client knocks while one is served: give the old one RECONNECT_GRACE_S to be
        seen gone (its FIN or RST may still be on the way when a client reconnects at once)."""
        conn = self._conn
        assert conn is not None
        try:
            ready, _, _ = select.select([conn], [], [], RECONNECT_GRACE_S)
        except (OSError, ValueError):
            ready = [conn]
        if ready and not self._feed(conn.fileno()):
            self._close_client("closed by the client")

    def _close_client(self, why: str) -> None:
        conn = self._conn
        if conn is None:
            return
        self._detach()
        with self._wlock:  # no send() is writing to it now
            self._conn = None
            conn.close()
        log.info("%s: session ended (%s)", self.name, why)


class FdEndpoint(Endpoint):
    """An open file descriptor: a pty master (the client opens the slave), a pipe, a serial
    device. ``close_fd``: close it when the endpoint stops. ``eof_ends``: EOF ends the endpoint
    (a socket); otherwise EOF and EIO (a pty whose slave nobody holds open) are waited out."""

    def __init__(
        self,
        device: Device,
        fd: int,
        *,
        close_fd: bool = False,
        eof_ends: bool = False,
        name: str | None = None,
        idle_s: float = IDLE_S,
    ) -> None:
        super().__init__(device, name or f"emu-fd-{fd}", idle_s=idle_s)
        self.fd = fd
        self.close_fd = close_fd
        self.eof_ends = eof_ends

    def _run(self) -> None:
        fd = self.fd
        self._attach(fd)
        try:
            while not self._stopping.is_set():
                ready, _, _ = select.select([self._wake_r, fd], [], [], self.idle_s)
                if self._wake_r in ready:
                    break
                if fd in ready:
                    if not self._feed(fd):
                        if self.eof_ends:
                            break
                        self._stopping.wait(self.idle_s)  # no one on the line: wait
                else:
                    self._idle()
        finally:
            self._detach()
            if self.close_fd:
                with self._wlock, contextlib.suppress(OSError):
                    os.close(fd)

    def _read_error(self, e: OSError) -> bool:
        if e.errno == errno.EIO and not self.eof_ends:
            return False  # pty slave closed: the line is dead until someone opens it again
        return super()._read_error(e)


class SocketEndpoint(FdEndpoint):
    """An already-connected socket (e.g. from ``socket.socketpair``): one session, which ends
    when the peer closes; the socket is closed with the endpoint."""

    def __init__(self, device: Device, sock: socket.socket, *, idle_s: float = IDLE_S) -> None:
        self.sock = sock
        super().__init__(
            device,
            sock.fileno(),
            close_fd=False,
            eof_ends=True,
            name=f"emu-sock-{sock.fileno()}",
            idle_s=idle_s,
        )

    def _run(self) -> None:
        try:
            super()._run()
        finally:
            with self._wlock:
                self.sock.close()


@dataclass(slots=True)
class Pty:
    """A pseudo-terminal pair: the emulator serves ``master``; a client opens ``path``.

    The slave is kept open here (in raw mode) so the line survives the client closing and
    reopening it, and nothing echoes before the client's pyserial sets its own termios.
    """

    master: int
    slave: int
    path: str

    def close(self) -> None:
        for fd in (self.master, self.slave):
            with contextlib.suppress(OSError):
                os.close(fd)


def open_pty(raw: bool = True) -> Pty:
    """A new pty pair (``os.openpty``), its slave in raw mode unless ``raw`` is False."""
    master, slave = os.openpty()
    if raw:
        tty.setraw(slave)
    return Pty(master, slave, os.ttyname(slave))


def serve_tcp(device: Device, port: int = 0, host: str = "127.0.0.1") -> TcpEndpoint:
    """Serve ``device`` on a TCP port (started)."""
    ep = TcpEndpoint(device, port, host)
    ep.start()
    return ep


def serve_fd(device: Device, fd: int, *, close_fd: bool = False) -> FdEndpoint:
    """Serve ``device`` on an open file descriptor such as a pty master (started)."""
    ep = FdEndpoint(device, fd, close_fd=close_fd)
    ep.start()
    return ep


def serve_socket(device: Device, sock: socket.socket) -> SocketEndpoint:
    """Serve ``device`` on an already-connected socket (started)."""
    ep = SocketEndpoint(device, sock)
    ep.start()
    return ep


def _write_all(fd: int, data: bytes, timeout: float) -> bool:
    """Write all of ``data`` to a non-blocking fd within ``timeout`` s; False if not."""
    view = memoryview(data)
    deadline = time.monotonic() + timeout
    while view:
        try:
            n = os.write(fd, view)
        except (BlockingIOError, InterruptedError):
            n = 0
        except OSError:
            return False  # EPIPE, ECONNRESET, EIO (no one on the pty), EBADF
        view = view[n:]
        if view:
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            try:
                select.select([], [fd], [], left)
            except (OSError, ValueError):
                return False
    return True
