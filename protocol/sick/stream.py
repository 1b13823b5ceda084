"""Incremental SICK telegram parser: bytes in, ACK/NAK and telegrams out, garbage counted.

:class:`SickStream` hunts for ``STX``, checks the address byte against the direction, LEN and
the CRC, and types what it finds: the single ACK (0x06) / NAK (0x15) bytes a sensor sends
before each reply, scans (0xB0), mode replies, ... from the sensor; mode changes, variant
requests, ... from the host::

    stream = SickStream(Direction.FROM_SENSOR)          # a driver reading the laser
    for item in stream.feed(port.read(1024)):
        if isinstance(item, Scan):
            ranges = item.ranges_m(PLS_FORMAT)
    stream.checksum_errors, stream.garbage_bytes        # for the log
    stream.flush()                                      # the line went idle

``feed`` never raises. A rejected candidate costs one byte and the search restarts at the
next one, so a telegram behind garbage or inside a corrupted telegram's claimed span is still
found. ACK/NAK bytes are recognised only between telegrams: a 0x06 inside the span of a
telegram that failed its CRC is data, not an ACK.
"""

from __future__ import annotations

from enum import Enum

from ..framing import FrameStream
from .commands import (
    ACK,
    NAK,
    Ack,
    ModeChange,
    ModeReply,
    Nak,
    Reply,
    Request,
    SickCmd,
    SickReply,
    TypeReply,
    VariantReply,
    VariantRequest,
)
from .errors import SickError
from .scan import Scan
from .telegram import CRC_LEN, HEADER_LEN, MAX_LEN, REPLY_BIT, STX, Telegram, crc16, min_len


class Direction(Enum):
    """Who sent the bytes being parsed."""

    FROM_SENSOR = "sensor->host"  # replies (ADR has the 0x80 bit) and ACK/NAK bytes
    TO_SENSOR = "host->sensor"  # requests (ADR without the 0x80 bit)


SickItem = (
    Ack | Nak | Scan | ModeChange | VariantRequest | ModeReply | VariantReply | TypeReply | Telegram
)
_ACK, _NAK = Ack(), Nak()


def decode_request(tg: Telegram) -> Request:
    """Type a host -> sensor telegram; codes without a typed form stay a Telegram."""
    if tg.command == SickCmd.MODE:
        return ModeChange.from_telegram(tg)
    if tg.command == SickCmd.VARIANT:
        return VariantRequest.from_telegram(tg)
    return tg


def decode_reply(tg: Telegram) -> Reply | Scan:
    """Type a sensor -> host telegram; codes without a typed form stay a Telegram."""
    code = tg.command
    if code == SickReply.VALUES:
        return Scan.from_telegram(tg)
    if code == SickReply.MODE:
        return ModeReply.from_telegram(tg)
    if code == SickReply.VARIANT:
        return VariantReply.from_telegram(tg)
    if code in (SickReply.TYPE, SickReply.POWER_ON):
        return TypeReply.from_telegram(tg)
    return tg


def decode_any(tg: Telegram) -> Request | Reply | Scan:
    """Type a telegram by the direction its address byte shows."""
    return decode_reply(tg) if tg.is_reply else decode_request(tg)


class SickStream(FrameStream[SickItem]):
    """Finds SICK telegrams (and ACK/NAK bytes) in a byte stream.

    ``direction`` restricts the address byte (FROM_SENSOR: 0x80 bit set, and ACK/NAK are
    recognised; TO_SENSOR: bit clear, no ACK/NAK); None accepts both, as a line sniffer would.
    ``decode=False`` returns plain :class:`Telegram` objects. A telegram with a good CRC whose
    content does not decode is returned as a Telegram and counted in ``decode_errors``.
    Counters: ``telegrams``, ``acks``, ``naks``, ``checksum_errors`` (CRC), ``length_errors``
    (LEN out of range), ``truncated`` (flush inside a telegram), ``decode_errors``,
    ``garbage_bytes`` (every byte not in a returned item), ``bytes_in``; ``last_error``.
    """

    def __init__(
        self, direction: Direction | None = None, *, max_len: int = MAX_LEN, decode: bool = True
    ) -> None:
        if not 2 <= max_len <= 0xFFFF:
            raise SickError(f"max_len must be 2..65535, got {max_len}")
        super().__init__(decode=decode)
        self.direction = direction
        self.max_len = max_len
        self._acks = direction is not Direction.TO_SENSOR
        #: Buffer offset before which 0x06/0x15 bytes are data of a failed telegram.
        self._quiet_until = 0
        self.telegram_bytes = 0
        self.telegrams = 0
        self.acks = 0
        self.naks = 0

    def _counts(self) -> dict[str, int]:
        return {"telegrams": self.telegrams, "acks": self.acks, "naks": self.naks}

    def _parse(self, final: bool) -> list[SickItem]:
        buf = self._buf
        n = len(buf)
        out: list[SickItem] = []
        pos = 0
        direction = self.direction
        while True:
            i = buf.find(STX, pos)
            stop = n if i < 0 else i
            if stop > pos:
                self._between(pos, stop, out)
            if i < 0:
                pos = n
                break
            pos = i
            if n - pos < HEADER_LEN:
                if not final:
                    break
                self._reject("truncated", f"stream ended {n - pos} bytes into a telegram")
                pos += 1
                continue
            address = buf[pos + 1]
            if direction is not None and bool(address & REPLY_BIT) != (
                direction is Direction.FROM_SENSOR
            ):
                self.garbage_bytes += 1  # an STX byte that cannot start a telegram this way
                pos += 1
                continue
            length = buf[pos + 2] | (buf[pos + 3] << 8)
            lo = min_len(address)
            if not lo <= length <= self.max_len:
                self._reject("length_errors", f"telegram LEN {length} outside {lo}..{self.max_len}")
                pos += 1
                continue
            end = pos + HEADER_LEN + length + CRC_LEN
            if end > n:
                if not final:
                    break
                self._reject("truncated", f"stream ended inside a telegram of LEN {length}")
                pos += 1
                continue
            want = crc16(buf[pos : end - CRC_LEN])
            got = buf[end - 2] | (buf[end - 1] << 8)
            if want != got:
                self._reject(
                    "checksum_errors",
                    f"CRC error in telegram 0x{buf[pos + 4]:02X}: expected 0x{want:04X}, "
                    f"got 0x{got:04X}",
                )
                self._quiet_until = max(self._quiet_until, end)
                pos += 1
                continue
            payload = bytes(buf[pos + HEADER_LEN : end - CRC_LEN])
            if address & REPLY_BIT:
                tg = Telegram(payload[0], payload[1:-1], payload[-1], address)
            else:
                tg = Telegram(payload[0], payload[1:], None, address)
            self.telegrams += 1
            self.telegram_bytes += end - pos
            out.append(self._typed(tg))
            pos = end
        del buf[:pos]
        self._quiet_until = max(0, self._quiet_until - pos)
        return out

    def _between(self, start: int, stop: int, out: list[SickItem]) -> None:
        """Bytes outside telegrams: ACK/NAK where allowed, the rest garbage."""
        if not self._acks:
            self.garbage_bytes += stop - start
            return
        quiet = min(max(self._quiet_until, start), stop)
        self.garbage_bytes += quiet - start
        seg = bytes(self._buf[quiet:stop])
        if ACK not in seg and NAK not in seg:
            self.garbage_bytes += len(seg)
            return
        for b in seg:
            if b == ACK:
                self.acks += 1
                out.append(_ACK)
            elif b == NAK:
                self.naks += 1
                out.append(_NAK)
            else:
                self.garbage_bytes += 1

    def _typed(self, tg: Telegram) -> SickItem:
        if not self.decode:
            return tg
        try:
            return decode_any(tg)
        except SickError as e:
            return self._undecodable(tg, e)
