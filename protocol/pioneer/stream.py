"""Incremental Pioneer packet parser: bytes in, packets out, garbage counted and skipped.

A serial line delivers packets in arbitrary pieces, with noise, dropped bytes and (after a
reconnect) half packets. :class:`PioneerStream` hunts for ``FA FB``, checks COUNT and the
checksum, and decodes by direction -- the same type byte means different things each way
(0x20 is CONFIGpac from the robot, VEL2 from a client)::

    stream = PioneerStream(Direction.FROM_SERVER)      # a bridge reading the robot
    for item in stream.feed(port.read(256)):
        ...                                            # Sip, SyncEcho, RobotIdentity, ...
    stream.checksum_errors, stream.garbage_bytes       # for the log
    stream.flush()                                     # the line went idle: give up on a
                                                       # half packet, recover what follows it

``feed`` never raises. A rejected candidate costs one byte: the parser restarts the search
at the next byte, so a valid packet hidden behind garbage or inside a corrupted packet's
claimed span is still found. A false header whose COUNT reaches past the data received so far
holds back what follows until enough bytes arrive or :meth:`~PioneerStream.flush` is called.
"""

from __future__ import annotations

from enum import Enum

from ..framing import FrameStream
from .commands import Command
from .config import CONFIG_PACKET, ConfigPacket
from .errors import PioneerError
from .packets import HEADER, MAX_COUNT, MIN_COUNT, RawPacket, checksum
from .server_packets import (
    ENCODER_PACKET,
    SIM_LASER_EXT_PACKET,
    SIM_LASER_PACKET,
    EncoderPacket,
    SimLaserPacket,
)
from .sip import Sip
from .sync import SYNC0, SYNC1, SYNC2, RobotIdentity, SyncEcho


class Direction(Enum):
    """Who sent the bytes being parsed."""

    FROM_SERVER = "server->client"  # robot firmware / simulator -> client (a bridge reads these)
    FROM_CLIENT = "client->server"  # client -> robot (an emulator reads these)


ServerPacket = (
    SyncEcho | RobotIdentity | Sip | ConfigPacket | EncoderPacket | SimLaserPacket | RawPacket
)
StreamItem = ServerPacket | Command


def decode_server_packet(pkt: RawPacket) -> ServerPacket:
    """Type a packet from the robot; unknown types stay raw. Raises PioneerError on bad data."""
    t = pkt.ptype
    if t in (SYNC0, SYNC1, SYNC2) and not pkt.data:
        return SyncEcho(t)
    if t == SYNC2:
        return RobotIdentity.decode(pkt)
    if t & 0xF0 == 0x30:
        return Sip.decode(pkt)
    if t == CONFIG_PACKET:
        return ConfigPacket.decode(pkt)
    if t == ENCODER_PACKET:
        return EncoderPacket.decode(pkt)
    if t in (SIM_LASER_PACKET, SIM_LASER_EXT_PACKET):
        return SimLaserPacket.decode(pkt)
    return pkt


class PioneerStream(FrameStream[StreamItem]):
    """Finds Pioneer packets in a byte stream of one direction.

    ``max_count`` bounds COUNT (an emulator of P2OS may pass 200: it ignores larger commands);
    ``decode=False`` returns every packet as a :class:`RawPacket`. A packet whose frame is valid
    but whose content does not decode (a SIP cut short) is returned raw and counted in
    ``decode_errors``. Counters: ``packets``, ``checksum_errors``, ``length_errors`` (COUNT out
    of range), ``truncated`` (flush inside a packet), ``decode_errors``, ``garbage_bytes``
    (every byte not in a returned packet), ``bytes_in``; ``last_error`` says what the last
    problem was.
    """

    def __init__(
        self, direction: Direction, *, max_count: int = MAX_COUNT, decode: bool = True
    ) -> None:
        if not MIN_COUNT <= max_count <= MAX_COUNT:
            raise PioneerError(f"max_count must be {MIN_COUNT}..{MAX_COUNT}, got {max_count}")
        super().__init__(decode=decode)
        self.direction = direction
        self.max_count = max_count
        self.packet_bytes = 0
        self.packets = 0

    def _counts(self) -> dict[str, int]:
        return {"packets": self.packets}

    def _parse(self, final: bool) -> list[StreamItem]:
        buf = self._buf
        n = len(buf)
        out: list[StreamItem] = []
        pos = 0
        while True:
            i = buf.find(HEADER, pos)
            if i < 0:
                keep = 1 if not final and n > pos and buf[-1] == HEADER[0] else 0
                self.garbage_bytes += n - keep - pos
                pos = n - keep
                break
            self.garbage_bytes += i - pos
            pos = i
            if n - pos < 3:
                if not final:
                    break
                self._reject("truncated", f"stream ended {n - pos} bytes into a packet")
                pos += 1
                continue
            count = buf[pos + 2]
            if count < MIN_COUNT or count > self.max_count:
                self._reject(
                    "length_errors", f"byte count {count} outside {MIN_COUNT}..{self.max_count}"
                )
                pos += 1
                continue
            end = pos + 3 + count
            if end > n:
                if not final:
                    break
                self._reject("truncated", f"stream ended inside a packet of count {count}")
                pos += 1
                continue
            body = bytes(buf[pos + 3 : end - 2])
            got = (buf[end - 2] << 8) | buf[end - 1]
            want = checksum(body)
            if got != want:
                self._reject(
                    "checksum_errors",
                    f"checksum error in packet type 0x{body[0]:02X}: expected 0x{want:04X}, "
                    f"got 0x{got:04X}",
                )
                pos += 1
                continue
            self.packets += 1
            self.packet_bytes += end - pos
            out.append(self._typed(RawPacket(body[0], body[1:])))
            pos = end
        del buf[:pos]
        return out

    def _typed(self, pkt: RawPacket) -> StreamItem:
        if not self.decode:
            return pkt
        if self.direction is Direction.FROM_CLIENT:
            return Command.from_packet(pkt)
        try:
            return decode_server_packet(pkt)
        except PioneerError as e:
            return self._undecodable(pkt, e)
