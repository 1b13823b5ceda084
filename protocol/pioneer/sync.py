"""The connection handshake: SYNC0/1/2, their echoes and the SYNC2 identity reply (section 2.1).

The client sends SYNC0, SYNC1, SYNC2 (``FA FB 03 0n 00 0n``), each after the previous echo; the
server echoes SYNC0 and SYNC1 and answers SYNC2 with three NUL-terminated strings: robot name,
class and subclass. Both sides are pure state machines here; the caller owns timing and I/O::

    hs = ClientHandshake()
    port.write(hs.request())                     # resend once a second until it moves on
    for pkt in stream.feed(port.read(64)):
        step = hs.on_packet(pkt)                 # "next", "done", "close", "restart", "ignored"
        if step == "close":
            port.write(close().encode())
        if step in ("next", "close", "restart"):
            port.write(hs.request())
    hs.identity                                  # RobotIdentity("MyRobot", "Pioneer", "psos1m")
"""

from __future__ import annotations

from dataclasses import dataclass

from .commands import Command, PioneerCmd
from .errors import PioneerError
from .packets import RawPacket, cstr, encode_packet, read_cstr

SYNC0, SYNC1, SYNC2 = 0, 1, 2
#: AMRISim's ROBOT_IDENTIFIER_LEN; Player copies each string into a 20-char buffer.
IDENTITY_MAX_LEN = 20


@dataclass(frozen=True, slots=True)
class SyncEcho:
    """The server's echo of SYNC0 or SYNC1 (a packet of that type with no data)."""

    step: int

    def encode(self) -> bytes:
        if self.step not in (SYNC0, SYNC1, SYNC2):
            raise PioneerError(f"sync step must be 0, 1 or 2, got {self.step}")
        return encode_packet(self.step)


@dataclass(frozen=True, slots=True)
class RobotIdentity:
    """The SYNC2 reply: robot name, class ("Pioneer") and subclass ("p3dx", "psos1m", ...).

    ``extra`` keeps any bytes after the third string.
    """

    name: str
    robot_class: str = "Pioneer"
    subclass: str = "p3dx"
    extra: bytes = b""

    def data(self) -> bytes:
        out = b""
        for what, s in (
            ("robot name", self.name),
            ("robot class", self.robot_class),
            ("robot subclass", self.subclass),
        ):
            if len(s) > IDENTITY_MAX_LEN:
                raise PioneerError(
                    f"{what} {s!r} is {len(s)} characters: clients read at most {IDENTITY_MAX_LEN}"
                )
            out += cstr(s, what)
        return out + self.extra

    def encode(self) -> bytes:
        return encode_packet(SYNC2, self.data())

    @classmethod
    def decode(cls, pkt: RawPacket) -> RobotIdentity:
        if pkt.ptype != SYNC2:
            raise PioneerError(f"SYNC2 reply must have type 0x02, got 0x{pkt.ptype:02X}")
        d = pkt.data
        parts: list[str] = []
        off = 0
        for what in ("name", "class", "subclass"):
            text, off, terminated = read_cstr(d, off)
            if not terminated:
                raise PioneerError(
                    f"SYNC2 reply: robot {what} at data offset {off - len(text)} is not "
                    f"NUL-terminated (expected 3 NUL-terminated strings, {len(d)} data bytes)"
                )
            parts.append(text)
        return cls(parts[0], parts[1], parts[2], bytes(d[off:]))


# ---------------------------------------------------------------- state machines


class ClientHandshake:
    """The client side of SYNC0 -> SYNC1 -> SYNC2 (ARIA's and Player's rules).

    ``on_packet`` returns what happened: "next" (send ``request()``), "done" (identity known),
    "close" (the robot is still open from a previous session -- a SIP arrived -- so send CLOSE,
    then restart from SYNC0), "restart" (an unexpected reply: start again from SYNC0, as ARIA
    does) or "ignored".
    """

    def __init__(self) -> None:
        self.step = SYNC0
        self.identity: RobotIdentity | None = None

    @property
    def done(self) -> bool:
        return self.identity is not None

    def request(self) -> bytes:
        """The SYNC packet to send (again) now."""
        return encode_packet(self.step)

    def on_packet(self, pkt: object) -> str:
        if self.done:
            return "ignored"
        if isinstance(pkt, RawPacket):
            if pkt.ptype & 0xF0 == 0x30:
                self.step = SYNC0
                return "close"
            return self._restart()
        if isinstance(pkt, SyncEcho):
            if pkt.step == self.step and self.step < SYNC2:
                self.step += 1
                return "next"
            return self._restart()
        if isinstance(pkt, RobotIdentity):
            if self.step == SYNC2:
                self.identity = pkt
                return "done"
            return self._restart()
        # A decoded SIP (or any other typed server packet) while syncing.
        if getattr(pkt, "ptype", 0) & 0xF0 == 0x30:
            self.step = SYNC0
            return "close"
        return self._restart()

    def _restart(self) -> str:
        self.step = SYNC0
        return "restart"


class ServerHandshake:
    """The server side: echo SYNC0/SYNC1, answer SYNC2 with the identity.

    Tolerant like AMRISim: any SYNCn while not synced is answered (the server adopts the
    client's step). After SYNC2 the numbers 0/1/2 mean PULSE/OPEN/CLOSE and
    :meth:`on_command` returns None for everything; call :meth:`reset` after CLOSE.
    """

    def __init__(self, identity: RobotIdentity) -> None:
        identity.data()  # validate now, not at the first SYNC2
        self.identity = identity
        self.synced = False

    def on_command(self, cmd: Command) -> bytes | None:
        """The reply frame to a command received while syncing, or None."""
        if self.synced or cmd.number not in (SYNC0, SYNC1, SYNC2) or cmd.data:
            return None  # SYNCn carry no argument; "OPEN 1" is never a sync step
        if cmd.number == PioneerCmd.SYNC2:
            self.synced = True
            return self.identity.encode()
        return SyncEcho(cmd.number).encode()

    def reset(self) -> None:
        self.synced = False
