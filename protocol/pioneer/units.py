"""Pioneer unit tables: what one firmware unit is worth in SI (reference section 4.2).

A SIP carries positions, velocities and sonar ranges in robot-specific units; ARIA's
``params/<subclass>.p`` give the factors. Pick the table from the SYNC2 subclass::

    units = units_for("p3dx")                 # case-insensitive; unknown -> GENERIC
    units.dist_m(signed_pos(sip.xpos))        # metres (15-bit, read as signed)
    units.angle_rad(sip.thpos)                # radians in (-pi, pi]
    units.pos_units(1.25)                     # metres -> 15-bit XPOS for an emulator

Heading uses ``units_per_rev`` (exactly 2*pi per revolution), not ARIA's rounded
AngleConvFactor: p3dx's 0.00153 rad/unit would make a full turn read 359.1 degrees. The rounded
factor is kept in the table, as documented, for anyone who must reproduce ARIA bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .errors import PioneerError

#: SIP positions are 15-bit counters (ARIA masks ``& 0x7FFF``).
POS_MASK = 0x7FFF
POS_MODULUS = 0x8000
#: ARIA's wrap threshold: a per-cycle change beyond this many units is a wrap-around.
POS_WRAP_THRESHOLD = 0x1000
#: Battery voltage unit in the SIP BATTERY byte and the BATTERYX10 word.
BATTERY_V_PER_UNIT = 0.1


def round_half_away(x: float) -> int:
    """ARIA's ``roundInt``: halves round away from zero (Python's round() is banker's)."""
    if not math.isfinite(x):
        raise PioneerError(f"cannot encode a non-finite value ({x}) as an integer")
    return math.floor(x + 0.5) if x >= 0 else -math.floor(-x + 0.5)


@dataclass(frozen=True, slots=True)
class UnitTable:
    """Conversion factors of one robot model, as in reference section 4.2.

    ``angle_conv``: rad per angle unit (ARIA AngleConvFactor); ``units_per_rev``: angle units
    per revolution; ``dist_conv``: mm per position unit; ``vel_conv``: mm/s per velocity unit;
    ``range_conv``: mm per sonar unit; ``vel2_divisor``: mm/s per VEL2 byte unit;
    ``diff_conv``: rad/s of rotation per mm/s of (right - left) / 2 wheel speed.
    """

    name: str
    angle_conv: float
    units_per_rev: int
    dist_conv: float
    vel_conv: float
    range_conv: float
    vel2_divisor: float
    diff_conv: float

    # -- robot units -> SI

    def dist_m(self, units: int) -> float:
        """Position units -> metres (mask 15-bit SIP positions first, or use an unwrapper)."""
        return units * self.dist_conv / 1000.0

    def angle_rad(self, units: int) -> float:
        """Heading units -> radians, normalised to (-pi, pi]."""
        rev = self.units_per_rev
        u = units % rev
        if u > rev // 2:
            u -= rev
        return u * (2.0 * math.pi / rev)

    def vel_m_s(self, units: int) -> float:
        return units * self.vel_conv / 1000.0

    def range_m(self, units: int) -> float:
        return units * self.range_conv / 1000.0

    def rot_vel_rad_s(self, left_units: int, right_units: int) -> float:
        """Rotational velocity from the two wheel velocities (ARIA's formula)."""
        diff_mm_s = (right_units - left_units) * self.vel_conv
        return diff_mm_s / 2.0 * self.diff_conv

    @staticmethod
    def battery_v(units: int) -> float:
        return units * BATTERY_V_PER_UNIT

    # -- SI -> robot units (for an emulator writing SIPs)

    def pos_units(self, metres: float) -> int:
        """Metres -> the 15-bit value a SIP carries in XPOS/YPOS."""
        return round_half_away(metres * 1000.0 / self.dist_conv) & POS_MASK

    def angle_units(self, rad: float) -> int:
        """Radians -> heading units in 0 .. units_per_rev - 1."""
        return round_half_away(rad * self.units_per_rev / (2.0 * math.pi)) % self.units_per_rev

    def vel_units(self, m_s: float) -> int:
        return round_half_away(m_s * 1000.0 / self.vel_conv)

    def range_units(self, metres: float) -> int:
        return round_half_away(metres * 1000.0 / self.range_conv)

    def wheel_vel_units(self, v_m_s: float, w_rad_s: float) -> tuple[int, int]:
        """(left, right) velocity units for a body velocity: AMRISim's ``v -/+ w / diff``."""
        half_diff = w_rad_s / self.diff_conv  # mm/s
        v_mm = v_m_s * 1000.0
        return (
            round_half_away((v_mm - half_diff) / self.vel_conv),
            round_half_away((v_mm + half_diff) / self.vel_conv),
        )

    @staticmethod
    def battery_units(volts: float) -> int:
        return round_half_away(volts / BATTERY_V_PER_UNIT)


def _p1(name: str, dist_conv: float = 0.05066) -> UnitTable:
    return UnitTable(name, 0.0061359, 1024, dist_conv, 2.5332, 0.1734, 4.0, 1.0 / 300.0)


def _p2(name: str, dist_conv: float, range_conv: float, angle_conv: float = 0.001534) -> UnitTable:
    return UnitTable(name, angle_conv, 4096, dist_conv, 1.0, range_conv, 20.0, 0.0056)


#: Pioneer 1 (PSOS). pionat differs only in DistConvFactor; the reference leaves its other
#: factors blank and ARIA's pionat.p has the Pioneer-1 values, which are used here.
PION1M = _p1("pion1m")
PSOS1M = _p1("psos1m")
PSOS43M = _p1("psos43m")
PION1X = _p1("pion1x")
PSOS1X = _p1("psos1x")
PIONAT = _p1("pionat", dist_conv=0.07)
#: Pioneer 2 (P2OS). DiffConvFactor 0.0056 for all (the reference gives it for p2dx; ARIA's
#: p2de.p and the default agree).
P2DX = _p2("p2dx", 0.84, 0.268)
P2DE = _p2("p2de", 0.969, 0.268)
P2DF = _p2("p2df", 0.485, 0.268)
P2D8 = _p2("p2d8", 0.485, 1.0)
#: Pioneer 3 (ARCOS).
P3DX = _p2("p3dx", 0.485, 1.0, angle_conv=0.00153)
#: ARIA's defaults, for a subclass without a table.
GENERIC = _p2("generic", 1.0, 1.0)

UNIT_TABLES: dict[str, UnitTable] = {
    t.name: t
    for t in (
        PION1M,
        PSOS1M,
        PSOS43M,
        PION1X,
        PSOS1X,
        PIONAT,
        P2DX,
        P2DE,
        P2DF,
        P2D8,
        P3DX,
        GENERIC,
    )
}


def units_for(subclass: str, *, strict: bool = False) -> UnitTable:
    """The unit table for a SYNC2 subclass (case-insensitive, as ARIA lower-cases it).

    An unknown subclass gives :data:`GENERIC` (ARIA's defaults), or PioneerError if ``strict``.
    """
    table = UNIT_TABLES.get(subclass.strip().lower())
    if table is not None:
        return table
    if strict:
        known = ", ".join(sorted(UNIT_TABLES))
        raise PioneerError(f"no unit table for robot subclass {subclass!r} (known: {known})")
    return GENERIC


def signed_pos(units: int) -> int:
    """A 15-bit SIP position read as two's complement (-16384 .. 16383): near the origin,
    where a session starts after OPEN/SETO, negative positions come out negative."""
    u = units & POS_MASK
    return u - POS_MODULUS if u >= POS_MODULUS // 2 else u


def unwrap_pos(prev: int, cur: int) -> int:
    """Signed change between two 15-bit SIP positions, undoing the wrap-around as ARIA does."""
    d = (cur & POS_MASK) - (prev & POS_MASK)
    if d > POS_WRAP_THRESHOLD:
        d -= POS_MODULUS
    elif d < -POS_WRAP_THRESHOLD:
        d += POS_MODULUS
    return d
