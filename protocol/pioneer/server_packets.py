"""Other server packet types a bridge or an emulator meets (reference section 4.3).

ENCODERpac (0x90, the reply to ``ENCODER n``) and MobileSim's simulated-laser packets
(0x60, extended 0x61, after ``SIM_LRF_ENABLE``). Anything else stays a :class:`RawPacket`.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from .errors import PioneerError
from .packets import RawPacket, encode_packet

ENCODER_PACKET = 0x90
SIM_LASER_PACKET = 0x60
SIM_LASER_EXT_PACKET = 0x61
#: "Microcontroller reset" types: ARIA drops the connection on them.
RESET_PACKETS = frozenset({0xFE, 0xFF})

_ENC = struct.Struct("<ii")
_LASER_HEAD = struct.Struct("<hhhHHB")


@dataclass(frozen=True, slots=True)
class EncoderPacket:
    """Raw wheel encoder counts (int32 left, int32 right)."""

    left: int
    right: int

    def encode(self) -> bytes:
        try:
            return encode_packet(ENCODER_PACKET, _ENC.pack(self.left, self.right))
        except struct.error as e:
            raise PioneerError(f"ENCODERpac counts must be int32: {e}") from e

    @classmethod
    def decode(cls, pkt: RawPacket) -> EncoderPacket:
        if pkt.ptype != ENCODER_PACKET or len(pkt.data) != _ENC.size:
            raise PioneerError(
                f"ENCODERpac: expected type 0x90 with {_ENC.size} data bytes, got type "
                f"0x{pkt.ptype:02X} with {len(pkt.data)}"
            )
        left, right = _ENC.unpack(pkt.data)
        return cls(left, right)


@dataclass(frozen=True, slots=True)
class SimLaserPacket:
    """MobileSim's laser data (ARIA ``ArSimulatedLaser``): a slice of one scan.

    ``ranges`` in mm for readings ``first .. first + len(ranges) - 1`` of ``total``;
    ``x, y, th`` the robot pose (mm, mm, deg) at the scan. The extended form (0x61) adds three
    bytes per reading: ``reflectance`` and two reserved ones (kept in ``reserved``).
    """

    x: int
    y: int
    th: int
    total: int
    first: int
    ranges: tuple[int, ...]
    reflectance: tuple[int, ...] | None = None
    reserved: tuple[tuple[int, int], ...] | None = None

    @property
    def extended(self) -> bool:
        return self.reflectance is not None

    def encode(self) -> bytes:
        n = len(self.ranges)
        try:
            out = bytearray(_LASER_HEAD.pack(self.x, self.y, self.th, self.total, self.first, n))
        except struct.error as e:
            raise PioneerError(f"simulated-laser packet header out of range: {e}") from e
        if self.reflectance is not None and len(self.reflectance) != n:
            raise PioneerError(
                f"simulated-laser packet: {len(self.reflectance)} reflectances for {n} ranges"
            )
        reserved = self.reserved or ((0, 0),) * n
        if len(reserved) != n:
            raise PioneerError(f"simulated-laser packet: {len(reserved)} reserved pairs for {n}")
        try:
            for k, r in enumerate(self.ranges):
                out += struct.pack("<H", r)
                if self.reflectance is not None:
                    out += struct.pack("<BBB", self.reflectance[k], *reserved[k])
        except struct.error as e:
            raise PioneerError(f"simulated-laser reading out of range: {e}") from e
        ptype = SIM_LASER_EXT_PACKET if self.reflectance is not None else SIM_LASER_PACKET
        return encode_packet(ptype, bytes(out))

    @classmethod
    def decode(cls, pkt: RawPacket) -> SimLaserPacket:
        if pkt.ptype not in (SIM_LASER_PACKET, SIM_LASER_EXT_PACKET):
            raise PioneerError(f"not a simulated-laser packet: type 0x{pkt.ptype:02X}")
        d = pkt.data
        if len(d) < _LASER_HEAD.size:
            raise PioneerError(
                f"simulated-laser packet: {len(d)} data bytes, the header needs {_LASER_HEAD.size}"
            )
        x, y, th, total, first, n = _LASER_HEAD.unpack_from(d, 0)
        ext = pkt.ptype == SIM_LASER_EXT_PACKET
        step = 5 if ext else 2
        want = _LASER_HEAD.size + n * step
        if len(d) != want:
            raise PioneerError(
                f"simulated-laser packet: {n} readings need {want} data bytes, got {len(d)}"
            )
        off = _LASER_HEAD.size
        ranges: list[int] = []
        refl: list[int] = []
        res: list[tuple[int, int]] = []
        for _ in range(n):
            ranges.append(d[off] | (d[off + 1] << 8))
            if ext:
                refl.append(d[off + 2])
                res.append((d[off + 3], d[off + 4]))
            off += step
        if ext:
            return cls(x, y, th, total, first, tuple(ranges), tuple(refl), tuple(res))
        return cls(x, y, th, total, first, tuple(ranges))
