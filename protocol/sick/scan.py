"""The 0xB0 measured-values reply: one scan (reference sections 6.3 and 6.4).

``B0 CNT_LO CNT_HI V0_LO V0_HI ... [real-time index] STATUS``. The count word holds the number
of values (bits 0-9), the partial-scan index of interlaced modes (bits 11-12) and the range
unit (bits 14-15: 00 cm, 01 mm, 10 = 10 cm). Each value carries the distance in its low bits
and flag bits above, with a boundary that depends on the measuring mode::

    scan = Scan.from_telegram(tg)               # 181 or 361 values
    r = scan.ranges_m(PLS_FORMAT)               # (N,) float64 metres; value 0 is at -90 deg
    a = scan.angles_rad()                       # (N,) float64, -pi/2 .. +pi/2, CCW
    dazzled = scan.flag("dazzle", PLS_FORMAT)   # (N,) bool
    frame = Scan.from_ranges(r, units=RangeUnit.MM).encode()   # an emulator's scan

The PLS always reports cm with 13-bit distances and bits 13-15 = dazzle / warning field /
protective field; an LMS reports what its configuration says (default 8 m mode: 13 bits and
field A / field B / dazzle; ARIA configures the 32 m mode: 15 bits and a reflector bit).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from .commands import SickReply
from .errors import SickError
from .telegram import DEFAULT_REPLY_ADDRESS, DEFAULT_STATUS, Telegram

COUNT_MASK = 0x03FF  # bits 0-9: number of values
PARTIAL_SHIFT, PARTIAL_MASK = 11, 0x3  # bits 11-12
UNITS_SHIFT, UNITS_MASK = 14, 0x3  # bits 14-15
#: Bits 10 and 13 of the count word: no documented meaning, kept so scans round-trip exactly.
RESERVED_MASK = 0x2400
MAX_VALUES = COUNT_MASK


class RangeUnit(IntEnum):
    """Count-word bits 14-15."""

    CM = 0
    MM = 1
    DM = 2  # 10 cm


UNIT_METRES: dict[RangeUnit, float] = {RangeUnit.CM: 0.01, RangeUnit.MM: 0.001, RangeUnit.DM: 0.1}


@dataclass(frozen=True, slots=True)
class ScanFormat:
    """How a measuring mode splits a 16-bit value: distance bits, then named flag bits."""

    name: str
    distance_bits: int
    flag_names: tuple[str, ...] = ()

    @property
    def distance_mask(self) -> int:
        return (1 << self.distance_bits) - 1

    def flag_bit(self, name: str) -> int:
        try:
            return self.distance_bits + self.flag_names.index(name)
        except ValueError:
            raise SickError(
                f"scan format {self.name!r} has no flag {name!r} (flags: {self.flag_names})"
            ) from None


LMS_8M_FORMAT = ScanFormat("lms-8m", 13, ("field_a", "field_b", "dazzle"))
LMS_16M_FORMAT = ScanFormat("lms-16m", 14, ("bit14", "bit15"))
LMS_32M_FORMAT = ScanFormat("lms-32m", 15, ("reflector",))
LMS_IMMEDIATE_FORMAT = ScanFormat("lms-immediate", 16)
PLS_FORMAT = ScanFormat("pls", 13, ("dazzle", "warning_field", "protective_field"))

#: Values per scan -> (field of view, resolution) in degrees.
GEOMETRY: dict[int, tuple[float, float]] = {
    181: (180.0, 1.0),
    361: (180.0, 0.5),
    101: (100.0, 1.0),
    201: (100.0, 0.5),
    401: (100.0, 0.25),
}


def scan_geometry(n: int) -> tuple[float, float]:
    """(field of view, resolution) in degrees for a scan of ``n`` values."""
    try:
        return GEOMETRY[n]
    except KeyError:
        raise SickError(
            f"no standard scan geometry has {n} values (known: {sorted(GEOMETRY)}); pass fov_deg"
        ) from None


@dataclass(frozen=True, slots=True)
class Scan:
    """One 0xB0 reply: raw 16-bit values (distance + flag bits) and the count-word fields."""

    values: tuple[int, ...]
    units: RangeUnit = RangeUnit.MM
    partial_index: int = 0
    reserved_bits: int = 0
    realtime_index: int | None = None
    status: int = DEFAULT_STATUS
    address: int = DEFAULT_REPLY_ADDRESS

    @property
    def count_word(self) -> int:
        return (
            len(self.values)
            | (self.partial_index & PARTIAL_MASK) << PARTIAL_SHIFT
            | (int(self.units) & UNITS_MASK) << UNITS_SHIFT
            | (self.reserved_bits & RESERVED_MASK)
        )

    @property
    def unit_m(self) -> float:
        return UNIT_METRES[self.units]

    # -- SI

    def raw(self) -> np.ndarray:
        """(N,) uint16: the values as sent."""
        return np.asarray(self.values, dtype=np.uint16)

    def distances(self, fmt: ScanFormat = LMS_8M_FORMAT) -> np.ndarray:
        """(N,) int64: the distance bits, in the scan's unit."""
        return self.raw().astype(np.int64) & fmt.distance_mask

    def ranges_m(self, fmt: ScanFormat = LMS_8M_FORMAT) -> np.ndarray:
        """(N,) float64 metres."""
        return self.distances(fmt) * self.unit_m

    def flags(self, fmt: ScanFormat = LMS_8M_FORMAT) -> np.ndarray:
        """(N,) int64: the bits above the distance, shifted down."""
        return self.raw().astype(np.int64) >> fmt.distance_bits

    def flag(self, name: str, fmt: ScanFormat = LMS_8M_FORMAT) -> np.ndarray:
        """(N,) bool: one named flag bit (``"dazzle"``, ``"field_a"``, ...)."""
        return (self.raw().astype(np.int64) >> fmt.flag_bit(name)) & 1 == 1

    def angles_rad(self, fov_deg: float | None = None) -> np.ndarray:
        """(N,) float64 beam angles: value 0 at -fov/2 (right), counter-clockwise.

        Interlaced partial scans (``partial_index``) are not offset here.
        """
        n = len(self.values)
        if fov_deg is None:
            fov_deg = scan_geometry(n)[0]
        if n < 2:
            return np.zeros(n)
        half = math.radians(fov_deg) / 2.0
        return np.linspace(-half, half, n)

    # -- wire form

    def data(self) -> bytes:
        n = len(self.values)
        if n > MAX_VALUES:
            raise SickError(f"scan of {n} values: the count field holds at most {MAX_VALUES}")
        if not 0 <= self.partial_index <= PARTIAL_MASK:
            raise SickError(f"partial index {self.partial_index} outside 0..3")
        if self.reserved_bits & ~RESERVED_MASK:
            raise SickError(
                f"reserved bits 0x{self.reserved_bits:04X} outside 0x{RESERVED_MASK:04X}"
            )
        try:
            arr = np.asarray(self.values, dtype=np.int64)
        except (TypeError, ValueError, OverflowError) as e:
            raise SickError(f"scan values must be integers: {e}") from e
        if arr.size and (arr.min() < 0 or arr.max() > 0xFFFF):
            raise SickError("scan values must be 0..65535")
        out = self.count_word.to_bytes(2, "little") + arr.astype("<u2").tobytes()
        if self.realtime_index is not None:
            if not 0 <= self.realtime_index <= 0xFF:
                raise SickError(f"real-time index {self.realtime_index} is not a byte")
            out += bytes((self.realtime_index,))
        return out

    def to_telegram(self) -> Telegram:
        return Telegram.reply(
            SickReply.VALUES, self.data(), status=self.status, address=self.address
        )

    def encode(self) -> bytes:
        return self.to_telegram().encode()

    @classmethod
    def from_telegram(cls, tg: Telegram) -> Scan:
        if tg.command != SickReply.VALUES or not tg.is_reply or tg.status is None:
            raise SickError(f"expected scan reply telegram 0xB0, got 0x{tg.command:02X}")
        d = tg.data
        if len(d) < 2:
            raise SickError(f"scan reply 0xB0: {len(d)} data bytes, the count word needs 2")
        word = d[0] | (d[1] << 8)
        n = word & COUNT_MASK
        units = (word >> UNITS_SHIFT) & UNITS_MASK
        if units == 3:
            raise SickError("scan reply 0xB0: count word units bits 14-15 = 11 (reserved)")
        body = len(d) - 2
        if body == 2 * n:
            rt = None
        elif body == 2 * n + 1:
            rt = d[-1]
        else:
            raise SickError(
                f"scan reply 0xB0: count word says {n} values ({2 * n} bytes, +1 with a "
                f"real-time index), got {body} bytes after it"
            )
        values = tuple(np.frombuffer(d, dtype="<u2", count=n, offset=2).tolist())
        return cls(
            values,
            RangeUnit(units),
            (word >> PARTIAL_SHIFT) & PARTIAL_MASK,
            word & RESERVED_MASK,
            rt,
            tg.status,
            tg.address,
        )

    @classmethod
    def from_ranges(
        cls,
        ranges_m: Sequence[float] | np.ndarray,
        *,
        units: RangeUnit = RangeUnit.MM,
        fmt: ScanFormat = LMS_8M_FORMAT,
        flags: Sequence[int] | np.ndarray | None = None,
        status: int = DEFAULT_STATUS,
    ) -> Scan:
        """An emulator's scan from ranges in metres (value 0 at the right, -90 deg).

        Ranges are rounded to the unit and clipped to what the distance bits hold (NaN and
        negative -> 0, +inf -> the maximum); ``flags`` are OR-ed in above the distance bits.
        """
        r = np.asarray(ranges_m, dtype=np.float64)
        if r.ndim != 1:
            raise SickError(f"ranges must be 1-D, got shape {r.shape}")
        top = fmt.distance_mask
        with np.errstate(invalid="ignore"):
            units_arr = np.floor(r / UNIT_METRES[units] + 0.5)
        units_arr = np.nan_to_num(units_arr, nan=0.0, posinf=top, neginf=0.0)
        vals = np.clip(units_arr, 0, top).astype(np.int64)
        if flags is not None:
            f = np.asarray(flags, dtype=np.int64)
            if f.shape != vals.shape:
                raise SickError(f"flags shape {f.shape} does not match ranges {vals.shape}")
            if f.size and (f.min() < 0 or f.max() >= 1 << (16 - fmt.distance_bits)):
                raise SickError(f"flags must fit in {16 - fmt.distance_bits} bits")
            vals |= f << fmt.distance_bits
        return cls(tuple(vals.tolist()), units, status=status)
