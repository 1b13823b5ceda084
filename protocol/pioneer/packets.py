"""Pioneer packet framing, checksum and command-argument encoding (reference section 1).

Every Pioneer packet, in both directions, is ``FA FB COUNT TYPE data... CK_HI CK_LO``::

    frame = encode_packet(0x0B, encode_int_arg(250))   # VEL 250 -> FA FB 06 0B 3B FA 00 05 3B
    pkt = decode_packet(frame)                         # RawPacket(ptype=0x0B, data=b";\\xfa\\x00")
    decode_args(pkt.data)                              # (250,)

Integers inside packets are little-endian; only the checksum is big-endian. Strings in server
packets are NUL-terminated, strings in command arguments are length-prefixed (``2B len bytes``).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import IntEnum

from .errors import PioneerError

HEADER = b"\xfa\xfb"
#: Bytes around the body: 2 header bytes, COUNT, and the 2 checksum bytes.
OVERHEAD = 5
#: Smallest COUNT: the type byte plus the two checksum bytes (a packet with no data).
MIN_COUNT = 3
#: COUNT is one byte, so no frame can claim more.
MAX_COUNT = 255
#: Builders refuse larger frames: P2OS ignores a command whose byte count exceeds 200 and AMRISim
#: warns about SIPs above 200 bytes (reference 1: "keep everything <= 200 bytes").
MAX_PACKET_SIZE = 200
#: Largest magnitude of an integer argument: two bytes on the wire, the sign is the arg type.
MAX_ARG_MAGNITUDE = 0xFFFF
#: A string argument's length is one byte.
MAX_STR_ARG = 255


class ArgType(IntEnum):
    """Command-argument type bytes (ARIA ``ArRobotPacketSender``; Player ``p2os.h``)."""

    INT = 0x3B  # positive integer, magnitude LSB first
    NINT = 0x1B  # negative integer: the absolute value is transmitted
    STR = 0x2B  # string: length byte, then the bytes


#: A decoded command argument: an integer or the bytes of a string.
Arg = int | bytes


@dataclass(frozen=True, slots=True)
class RawPacket:
    """One framed packet: its type/command byte and the data between it and the checksum."""

    ptype: int
    data: bytes = b""

    def encode(self, max_size: int = MAX_PACKET_SIZE) -> bytes:
        return encode_packet(self.ptype, self.data, max_size=max_size)


def checksum(body: bytes | bytearray | memoryview) -> int:
    """The Pioneer checksum of ``body`` (the type byte through the last data byte).

    Successive byte pairs, high byte first, summed into 16 bits; an odd last byte is XORed into
    the low byte. Summing the pairs with one ``struct`` call gives the same 16-bit sum as the
    reference loop (addition modulo 2**16 is associative).
    """
    n = len(body)
    pairs = n >> 1
    c = sum(struct.unpack_from(f">{pairs}H", body)) & 0xFFFF if pairs else 0
    if n & 1:
        c ^= body[n - 1]
    return c


def encode_packet(ptype: int, data: bytes = b"", *, max_size: int = MAX_PACKET_SIZE) -> bytes:
    """Frame ``data`` as a packet of type ``ptype``: header, COUNT, body, big-endian checksum."""
    if not 0 <= ptype <= 0xFF:
        raise PioneerError(f"packet type must be a byte (0..255), got {ptype}")
    count = len(data) + MIN_COUNT
    size = count + 3
    limit = min(max_size, MAX_COUNT + 3)
    if size > limit:
        raise PioneerError(
            f"packet type 0x{ptype:02X}: {size} bytes framed, more than the limit of {limit} "
            f"({len(data)} data bytes)"
        )
    body = bytes((ptype,)) + bytes(data)
    c = checksum(body)
    return HEADER + bytes((count,)) + body + bytes((c >> 8, c & 0xFF))


def decode_packet(frame: bytes | bytearray | memoryview) -> RawPacket:
    """Decode exactly one complete frame; every defect raises :class:`PioneerError`."""
    frame = bytes(frame)
    if len(frame) < OVERHEAD + 1:
        raise PioneerError(
            f"packet too short: {len(frame)} bytes, a packet has at least {OVERHEAD + 1}"
        )
    if frame[:2] != HEADER:
        raise PioneerError(f"bad header: expected FA FB, got {frame[:2].hex(' ').upper()}")
    count = frame[2]
    if count < MIN_COUNT:
        raise PioneerError(f"bad byte count at offset 2: {count}, the minimum is {MIN_COUNT}")
    if len(frame) != count + 3:
        raise PioneerError(
            f"length mismatch: byte count {count} means {count + 3} bytes, got {len(frame)}"
        )
    body = frame[3:-2]
    want = checksum(body)
    got = (frame[-2] << 8) | frame[-1]
    if want != got:
        raise PioneerError(
            f"checksum error in packet type 0x{body[0]:02X}: expected 0x{want:04X}, got 0x{got:04X}"
        )
    return RawPacket(body[0], body[1:])


# ---------------------------------------------------------------- command arguments


def encode_int_arg(value: int) -> bytes:
    """``3B lo hi`` for ``value >= 0``, ``1B lo hi`` with the absolute value otherwise."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise PioneerError(f"integer argument must be an int, got {type(value).__name__}")
    mag = -value if value < 0 else value
    if mag > MAX_ARG_MAGNITUDE:
        raise PioneerError(
            f"integer argument {value} out of range: the magnitude is 2 bytes (|v| <= 65535)"
        )
    kind = ArgType.NINT if value < 0 else ArgType.INT
    return bytes((kind, mag & 0xFF, mag >> 8))


def encode_str_arg(value: bytes | str, *, nul: bool = False) -> bytes:
    """``2B len bytes``; ``nul=True`` appends the NUL that ARIA's ``comStr`` sends (not counted)."""
    raw = to_bytes(value, "string argument")
    if len(raw) > MAX_STR_ARG:
        raise PioneerError(f"string argument of {len(raw)} bytes: the length byte allows 255")
    return bytes((ArgType.STR, len(raw))) + raw + (b"\x00" if nul else b"")


def encode_args(*args: Arg | str) -> bytes:
    """Concatenate standard arguments: ints become INT/NINT, bytes/str become STR."""
    out = bytearray()
    for a in args:
        if isinstance(a, int):
            out += encode_int_arg(a)
        elif isinstance(a, bytes | str):
            out += encode_str_arg(a)
        else:
            raise PioneerError(f"argument must be an int or bytes, got {type(a).__name__}")
    return bytes(out)


def decode_args(data: bytes) -> tuple[Arg, ...]:
    """Split a command's data into standard arguments: ints (signed) and string bytes.

    A single NUL after a string is skipped (ARIA's ``comStr`` sends one; no arg type is 0).
    """
    out: list[Arg] = []
    i, n = 0, len(data)
    while i < n:
        kind = data[i]
        if kind in (ArgType.INT, ArgType.NINT):
            if i + 3 > n:
                raise PioneerError(
                    f"argument {len(out) + 1} at data offset {i}: integer needs 2 bytes after "
                    f"the type byte, got {n - i - 1}"
                )
            mag = data[i + 1] | (data[i + 2] << 8)
            out.append(-mag if kind == ArgType.NINT else mag)
            i += 3
        elif kind == ArgType.STR:
            if i + 2 > n:
                raise PioneerError(
                    f"argument {len(out) + 1} at data offset {i}: string without a length byte"
                )
            length = data[i + 1]
            end = i + 2 + length
            if end > n:
                raise PioneerError(
                    f"argument {len(out) + 1} at data offset {i}: string of {length} bytes, "
                    f"only {n - i - 2} follow"
                )
            out.append(bytes(data[i + 2 : end]))
            i = end + 1 if end < n and data[end] == 0 else end
        else:
            raise PioneerError(
                f"argument {len(out) + 1} at data offset {i}: unknown argument type "
                f"0x{kind:02X} (expected 0x3B, 0x1B or 0x2B)"
            )
    return tuple(out)


# ---------------------------------------------------------------- little helpers


def to_bytes(value: bytes | str, what: str) -> bytes:
    """Strings travel as Latin-1 (one byte per character; the firmware knows no encodings)."""
    if isinstance(value, bytes):
        return value
    if isinstance(value, str):
        try:
            return value.encode("latin-1")
        except UnicodeEncodeError as e:
            raise PioneerError(f"{what} {value!r} has a character outside Latin-1") from e
    raise PioneerError(f"{what} must be str or bytes, got {type(value).__name__}")


def read_cstr(data: bytes, offset: int) -> tuple[str, int, bool]:
    """Read a NUL-terminated Latin-1 string at ``offset``.

    Returns (text, offset after the NUL, terminated); an unterminated string runs to the end.
    """
    end = data.find(b"\x00", offset)
    if end < 0:
        return data[offset:].decode("latin-1"), len(data), False
    return data[offset:end].decode("latin-1"), end + 1, True


def cstr(value: str, what: str) -> bytes:
    raw = to_bytes(value, what)
    if b"\x00" in raw:
        raise PioneerError(f"{what} {value!r} contains a NUL byte")
    return raw + b"\x00"
