"""Serial links to a Pioneer and a SICK laser: open, handshake, read, write, recover.

Each link owns one pyserial port (a device such as ``/dev/ttyUSB0`` or any pyserial URL such as
``socket://localhost:8101``) and one reader thread. The thread connects (with retries), reads
bytes into the pure stream parser of ``protocol.pioneer`` / ``protocol.sick``, keeps the latest
packet, and on a lost link (an OSError, or silence longer than ``stale_s``) reports a fault,
closes the port and tries again every ``retry_s``. Writes come from the server loop, under a lock.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import serial

from hsoc.protocol.pioneer import (
    ClientHandshake,
    Direction,
    PioneerStream,
    RobotIdentity,
    close,
    enable,
    open_,
)
from hsoc.protocol.pioneer import Sip as PioneerSip
from hsoc.protocol.sick import (
    PLS,
    Scan,
    SensorModel,
    SickStream,
    install_mode,
    start_continuous,
    stop_continuous,
    variant_request,
)
from hsoc.protocol.sick import Direction as SickDirection

log = logging.getLogger(__name__)

#: A SIP is due every 100 ms; this long without one means the robot or the cable is gone.
SIP_STALE_S = 1.0
#: A laser scan is due every 13-200 ms depending on the baud rate; longer silence is a fault.
SCAN_STALE_S = 2.0
#: Wait between reconnection attempts.
RETRY_S = 1.0
#: ARIA resends the current SYNCn once a second until it gets the echo.
SYNC_RESEND_S = 1.0
#: ...and gives up a handshake attempt after this long.
SYNC_TIMEOUT_S = 10.0
#: Pyserial read timeout: how often the reader thread looks at its clock.
READ_TIMEOUT_S = 0.05


def open_port(url: str, baud: int, parity: str = "N") -> Any:
    """Open a device path or pyserial URL (``socket://host:port``, ``loop://``, ...)."""
    return serial.serial_for_url(
        url,
        baudrate=baud,
        bytesize=serial.EIGHTBITS,
        parity=parity,
        stopbits=serial.STOPBITS_ONE,
        timeout=READ_TIMEOUT_S,
        write_timeout=1.0,
        rtscts=False,
        xonxoff=False,
    )


@dataclass(slots=True)
class LinkFault:
    """What a link reports to the backend: a fault, or that it is (back) up."""

    device: str
    up: bool
    message: str


class _Link:
    """Common machinery: the reader thread, reconnects, a write lock, fault callbacks."""

    device = "link"

    def __init__(
        self, url: str, baud: int, on_fault: Callable[[LinkFault], None], parity: str = "N"
    ) -> None:
        self.url = url
        self.baud = baud
        self.parity = parity
        self.on_fault = on_fault
        self.port: Any = None
        self.connected = False
        self.connects = 0
        self.faults = 0
        self._write_lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"{self.device}-link", daemon=True)
        self.last_rx = 0.0
        self.last_tx = 0.0

    def start(self) -> None:
        self._thread.start()

    def write(self, data: bytes) -> bool:
        """Write now; False (and the link marked down) if the port is not usable."""
        with self._write_lock:
            port = self.port
            if port is None or not self.connected:
                return False
            try:
                port.write(data)
                self.last_tx = time.monotonic()
                return True
            except (OSError, serial.SerialException) as e:
                self._lost(f"write failed: {e}")
                return False

    def _lost(self, why: str) -> None:
        if self.connected:
            self.connected = False
            self.faults += 1
            log.error("%s link %s lost: %s", self.device, self.url, why)
            self.on_fault(LinkFault(self.device, False, f"{self.device} link lost: {why}"))

    def _close_port(self) -> None:
        port, self.port = self.port, None
        if port is not None:
            try:
                port.close()
            except (OSError, serial.SerialException):
                pass

    def _run(self) -> None:
        failures = 0
        while not self._stop.is_set():
            try:
                self.port = open_port(self.url, self.baud, self.parity)
                self._connect()
                self.connected = True
                self.connects += 1
                failures = 0
                log.info("%s link %s up", self.device, self.url)
                self.on_fault(LinkFault(self.device, True, f"{self.device} link up on {self.url}"))
                self._read_loop()
            except (OSError, serial.SerialException, TimeoutError) as e:
                failures += 1
                if self.connected:
                    self._lost(str(e))
                elif failures == 1 or failures % 30 == 0:
                    log.warning("%s link %s: cannot connect: %s", self.device, self.url, e)
                    self.on_fault(
                        LinkFault(self.device, False, f"{self.device} cannot connect: {e}")
                    )
            finally:
                self.connected = False
                self._close_port()
            self._stop.wait(RETRY_S)

    def _read_loop(self) -> None:
        self.last_rx = time.monotonic()
        while not self._stop.is_set():
            data = self.port.read(4096)
            now = time.monotonic()
            if data:
                self._feed(data, now)
            elif now - self.last_rx > self.stale_s:
                raise TimeoutError(f"nothing received for {now - self.last_rx:.1f} s")
            else:
                self._idle()

    # subclass hooks
    stale_s = 1.0

    def _connect(self) -> None:
        raise NotImplementedError

    def _feed(self, data: bytes, now: float) -> None:
        raise NotImplementedError

    def _idle(self) -> None:
        pass

    def stop(self, goodbye: bytes = b"") -> None:
        if goodbye and self.connected:
            self.write(goodbye)
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=3)
        self._close_port()


class PioneerLink(_Link):
    """The robot: SYNC0/1/2 (with the stale-session recovery of the reference), OPEN, SIPs."""

    device = "robot"
    stale_s = SIP_STALE_S

    def __init__(
        self,
        url: str,
        baud: int,
        on_fault: Callable[[LinkFault], None],
        on_sip: Callable[[PioneerSip], None],
    ) -> None:
        super().__init__(url, baud, on_fault)
        self.on_sip = on_sip
        self.identity: RobotIdentity | None = None
        self.stream = PioneerStream(Direction.FROM_SERVER)
        self.sips = 0

    def _connect(self) -> None:
        """The client side of section 2.1: sync, then OPEN and ENABLE 1."""
        port = self.port
        self.stream = PioneerStream(Direction.FROM_SERVER)
        hs = ClientHandshake()
        deadline = time.monotonic() + SYNC_TIMEOUT_S
        port.write(hs.request())
        sent = time.monotonic()
        while not hs.done:
            now = time.monotonic()
            if now > deadline:
                raise TimeoutError(f"no SYNC reply within {SYNC_TIMEOUT_S:.0f} s")
            if self._stop.is_set():
                raise TimeoutError("stopped")
            data = port.read(256)
            if not data:
                self.stream.flush()
                if now - sent > SYNC_RESEND_S:
                    port.write(hs.request())
                    sent = now
                continue
            for pkt in self.stream.feed(data):
                step = hs.on_packet(pkt)
                if step == "close":  # still open from an earlier session: close it first
                    port.write(close().encode())
                    time.sleep(0.1)
                    port.reset_input_buffer()
                    self.stream = PioneerStream(Direction.FROM_SERVER)
                if step in ("next", "close", "restart"):
                    port.write(hs.request())
                    sent = time.monotonic()
                    break
        self.identity = hs.identity
        port.write(open_().encode())
        port.write(enable(True).encode())
        self.last_tx = time.monotonic()

    def _feed(self, data: bytes, now: float) -> None:
        for item in self.stream.feed(data):
            if isinstance(item, PioneerSip):
                self.last_rx = now
                self.sips += 1
                self.on_sip(item)

    def _idle(self) -> None:
        self.stream.flush()

    def shutdown(self) -> None:
        """ENABLE 0, CLOSE, close the port (ARIA's disconnect)."""
        if self.connected:
            self.write(enable(False).encode())
            time.sleep(0.05)
        self.stop(close().encode())


class LaserLink(_Link):
    """A SICK PLS or LMS2xx: install mode, (LMS) variant 180 deg / 0.5 deg, continuous 0xB0."""

    device = "laser"
    stale_s = SCAN_STALE_S

    def __init__(
        self,
        url: str,
        baud: int,
        model: SensorModel,
        on_fault: Callable[[LinkFault], None],
        on_scan: Callable[[Scan], None],
    ) -> None:
        super().__init__(url, baud, on_fault, parity=model.parity)
        self.model = model
        self.on_scan = on_scan
        self.stream = SickStream(SickDirection.FROM_SENSOR)
        self.scans = 0

    def _connect(self) -> None:
        port = self.port
        self.stream = SickStream(SickDirection.FROM_SENSOR)
        port.write(install_mode(self.model.password).encode())
        time.sleep(0.05)
        if self.model.has_type_variant_config:
            port.write(variant_request(180, 50).encode())
            time.sleep(0.05)
        port.write(start_continuous().encode())
        self.last_tx = time.monotonic()

    def _feed(self, data: bytes, now: float) -> None:
        for item in self.stream.feed(data):
            if isinstance(item, Scan):
                self.last_rx = now
                self.scans += 1
                self.on_scan(item)

    def _idle(self) -> None:
        self.stream.flush()

    def shutdown(self) -> None:
        self.stop(stop_continuous().encode())


__all__ = ["PLS", "LaserLink", "LinkFault", "PioneerLink", "open_port"]
