"""The standard Server Information Packet, type 0x32/0x33 (reference section 4).

The robot sends one SIP per cycle after OPEN. Fields stay in robot units here; convert with the
robot's unit table::

    sip = Sip.decode(pkt)                  # pkt: RawPacket of type 0x3S
    si = sip.to_si(units_for("p3dx"))      # metres, radians, m/s, volts
    frame = Sip.from_si(units, x=1.0, y=0.5, th=0.3, v=0.2).encode()   # an emulator's SIP

Everything after the sonar readings is optional, field by field, in a fixed order (ARIA reads
each one only if bytes remain): a SIP may end after DIGOUT (P2OS, PSOS) or carry the ARCOS tail
(BATTERYX10, CHARGESTATE, ROTVEL, ...). Absent fields are None; a field cut in half is an error.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace

from .errors import PioneerError
from .packets import RawPacket, encode_packet
from .units import POS_MASK, UnitTable, round_half_away, signed_pos, unwrap_pos

#: SIP type bytes: 0x3S, S = 2 motors stopped, 3 moving (ARIA takes any ``(id & 0xF0) == 0x30``).
SIP_STOPPED = 0x32
SIP_MOVING = 0x33

#: XPOS YPOS THPOS LVEL RVEL BATTERY STALL/BUMPERS CONTROL FLAGS COMPASS SONARCOUNT
_HEAD = struct.Struct("<HHhhhBHhHBB")
_SONAR = struct.Struct("<BH")

#: The optional tail, in wire order: (field, struct code).
TAIL_FIELDS: tuple[tuple[str, str], ...] = (
    ("grip_state", "B"),
    ("anport", "B"),
    ("analog", "B"),
    ("digin", "B"),
    ("digout", "B"),
    ("battery_x10", "H"),
    ("charge_state", "b"),
    ("rotvel", "h"),
    ("fault_flags", "H"),
    ("latvel", "h"),
    ("temperature", "b"),
    ("state_of_charge", "B"),
    ("uc_time", "I"),
    ("flags3", "I"),
)
_RANGE = {
    "B": (0, 0xFF),
    "b": (-0x80, 0x7F),
    "H": (0, 0xFFFF),
    "h": (-0x8000, 0x7FFF),
    "I": (0, 0xFFFFFFFF),
}
_HEAD_FIELDS = (
    ("xpos", "H"),
    ("ypos", "H"),
    ("thpos", "h"),
    ("lvel", "h"),
    ("rvel", "h"),
    ("battery", "B"),
    ("stall_bumpers", "H"),
    ("control", "h"),
    ("flags", "H"),
    ("compass", "B"),
)

#: FLAGS bits (P2OS/AROS/ARCOS; on a Pioneer 1 this word is the PTU pulse width instead).
FLAG_MOTORS_ENABLED = 0x0001
FLAG_SONAR_ARRAYS = 0x001E  # bits 1-4: sonar arrays 1-4 enabled
FLAG_STOP_BUTTON = 0x0020
FLAG_ESTALL = 0x0040
FLAG_LEDGE_FAR = 0x0080
FLAG_LEDGE_NEAR = 0x0100
FLAG_JOYSTICK_BUTTON = 0x0200
FLAG_CHARGER_POWER_GOOD = 0x0400


@dataclass(frozen=True, slots=True)
class Sip:
    """A standard SIP with every field in robot units (field names as in reference 4.1).

    ``sonars`` holds (sonar number, range units) pairs. ``extra`` keeps any bytes after the
    last known tail field (future firmware), so decode/encode round-trips exactly.
    """

    ptype: int = SIP_STOPPED
    xpos: int = 0
    ypos: int = 0
    thpos: int = 0
    lvel: int = 0
    rvel: int = 0
    battery: int = 0
    stall_bumpers: int = 0
    control: int = 0
    flags: int = 0
    compass: int = 0
    sonars: tuple[tuple[int, int], ...] = ()
    grip_state: int | None = None
    anport: int | None = None
    analog: int | None = None
    digin: int | None = None
    digout: int | None = None
    battery_x10: int | None = None
    charge_state: int | None = None
    rotvel: int | None = None
    fault_flags: int | None = None
    latvel: int | None = None
    temperature: int | None = None
    state_of_charge: int | None = None
    uc_time: int | None = None
    flags3: int | None = None
    extra: bytes = b""

    # -- bit fields (reference 4.1; ARIA ArBumpers / ArRobot)

    @property
    def moving(self) -> bool:
        return self.ptype == SIP_MOVING

    @property
    def left_stall(self) -> bool:
        return bool(self.stall_bumpers & 0x0001)

    @property
    def right_stall(self) -> bool:
        return bool(self.stall_bumpers & 0x0100)

    @property
    def front_bumpers(self) -> int:
        """Front bumper bits (bit 0 = first bumper): bits 9-15 of STALL/BUMPERS."""
        return (self.stall_bumpers >> 9) & 0x7F

    @property
    def rear_bumpers(self) -> int:
        """Rear bumper bits: bits 1-7 of STALL/BUMPERS."""
        return (self.stall_bumpers >> 1) & 0x7F

    @property
    def motors_enabled(self) -> bool:
        """FLAGS bit 0 (meaningless on a Pioneer 1, whose word here is the PTU position)."""
        return bool(self.flags & FLAG_MOTORS_ENABLED)

    @property
    def timer(self) -> int | None:
        """PSOS/Player view of GRIP_STATE + ANPORT: one uint16 "input timer"."""
        if self.grip_state is None or self.anport is None:
            return None
        return self.grip_state | (self.anport << 8)

    # -- wire form

    @classmethod
    def decode(cls, pkt: RawPacket) -> Sip:
        if pkt.ptype & 0xF0 != 0x30:
            raise PioneerError(f"not a SIP: packet type 0x{pkt.ptype:02X}, expected 0x30..0x3F")
        d = pkt.data
        if len(d) < _HEAD.size:
            raise PioneerError(
                f"SIP too short: {len(d)} data bytes, the fields up to SONAR COUNT need "
                f"{_HEAD.size}"
            )
        head = _HEAD.unpack_from(d, 0)
        nsonar = head[10]
        off = _HEAD.size
        need = off + nsonar * _SONAR.size
        if len(d) < need:
            raise PioneerError(f"SIP: sonar count {nsonar} needs {need} data bytes, got {len(d)}")
        sonars = tuple(_SONAR.unpack_from(d, off + k * _SONAR.size) for k in range(nsonar))
        off = need
        kw: dict[str, object] = dict(zip((n for n, _ in _HEAD_FIELDS), head[:10], strict=True))
        for name, code in TAIL_FIELDS:
            if off >= len(d):
                break
            size = struct.calcsize(code)
            if off + size > len(d):
                raise PioneerError(
                    f"SIP: field {name.upper()} at data offset {off} needs {size} bytes, "
                    f"only {len(d) - off} left"
                )
            kw[name] = struct.unpack_from("<" + code, d, off)[0]
            off += size
        kw["sonars"] = sonars
        kw["extra"] = bytes(d[off:])
        return cls(pkt.ptype, **kw)  # type: ignore[arg-type]

    def data(self) -> bytes:
        """The packet data (everything after the type byte)."""
        if not 0x30 <= self.ptype <= 0x3F:
            raise PioneerError(f"SIP type must be 0x30..0x3F, got 0x{self.ptype:02X}")
        if len(self.sonars) > 0xFF:
            raise PioneerError(f"SIP: {len(self.sonars)} sonar readings, at most 255 fit")
        out = bytearray()
        for name, code in _HEAD_FIELDS:
            out += _pack(code, name, getattr(self, name))
        out.append(len(self.sonars))
        for k, reading in enumerate(self.sonars):
            if len(reading) != 2:
                raise PioneerError(
                    f"SIP: sonar reading {k} must be (number, range), got {reading!r}"
                )
            out += _pack("B", f"sonar {k} number", reading[0])
            out += _pack("H", f"sonar {k} range", reading[1])
        gap: str | None = None
        for name, code in TAIL_FIELDS:
            value = getattr(self, name)
            if value is None:
                gap = gap or name
                continue
            if gap is not None:
                raise PioneerError(
                    f"SIP: {name} is set but the earlier tail field {gap} is not "
                    "(the tail is positional: fill the fields before it)"
                )
            out += _pack(code, name, value)
        if self.extra:
            if gap is not None:
                raise PioneerError(f"SIP: extra bytes need every tail field; {gap} is None")
            out += self.extra
        return bytes(out)

    def encode(self) -> bytes:
        return encode_packet(self.ptype, self.data())

    def to_packet(self) -> RawPacket:
        return RawPacket(self.ptype, self.data())

    # -- SI

    def to_si(self, units: UnitTable) -> SipSI:
        """SI view with a unit table. Positions are the 15-bit values read as signed (use
        :class:`Odometry` to follow them past the wrap); ``w`` is ROTVEL when the SIP has it,
        else from the wheel speeds."""
        if self.rotvel is not None:
            w = math.radians(self.rotvel / 10.0)
        else:
            w = units.rot_vel_rad_s(self.lvel, self.rvel)
        volts = self.battery_x10 if self.battery_x10 is not None else self.battery
        left, right = units.vel_m_s(self.lvel), units.vel_m_s(self.rvel)
        return SipSI(
            x=units.dist_m(signed_pos(self.xpos)),
            y=units.dist_m(signed_pos(self.ypos)),
            th=units.angle_rad(self.thpos),
            left_vel=left,
            right_vel=right,
            v=(left + right) / 2.0,
            w=w,
            battery=units.battery_v(volts),
            sonar={num: units.range_m(r) for num, r in self.sonars},
            moving=self.moving,
            motors_enabled=self.motors_enabled,
            left_stall=self.left_stall,
            right_stall=self.right_stall,
            front_bumpers=self.front_bumpers,
            rear_bumpers=self.rear_bumpers,
        )

    @classmethod
    def from_si(
        cls,
        units: UnitTable,
        *,
        x: float,
        y: float,
        th: float,
        v: float = 0.0,
        w: float = 0.0,
        battery: float = 12.0,
        sonar: Mapping[int, float] | None = None,
        motors_enabled: bool = True,
        left_stall: bool = False,
        right_stall: bool = False,
        front_bumpers: int = 0,
        rear_bumpers: int = 0,
        control: float | None = None,
        extended: bool = True,
    ) -> Sip:
        """A SIP for an emulator from an SI state (AMRISim's wheel-speed formula).

        ``sonar`` maps sonar number -> range in metres (clipped to the 16-bit field).
        ``extended`` adds the ARCOS tail BATTERYX10, CHARGESTATE (0) and ROTVEL; without it
        the SIP ends after DIGOUT, as P2OS and PSOS send it.
        """
        lvel, rvel = units.wheel_vel_units(v, w)
        moving = lvel != 0 or rvel != 0
        sb = (
            (1 if left_stall else 0)
            | (0x100 if right_stall else 0)
            | ((rear_bumpers & 0x7F) << 1)
            | ((front_bumpers & 0x7F) << 9)
        )
        readings = tuple(
            (num, min(max(units.range_units(r), 0), 0xFFFF))
            for num, r in sorted((sonar or {}).items())
        )
        th_units = units.angle_units(th)
        sip = cls(
            SIP_MOVING if moving else SIP_STOPPED,
            xpos=units.pos_units(x),
            ypos=units.pos_units(y),
            thpos=_signed_angle(th_units, units.units_per_rev),
            lvel=lvel,
            rvel=rvel,
            battery=min(max(units.battery_units(battery), 0), 0xFF),
            stall_bumpers=sb,
            control=_signed_angle(
                units.angle_units(th if control is None else control), units.units_per_rev
            ),
            flags=FLAG_MOTORS_ENABLED if motors_enabled else 0,
            sonars=readings,
            grip_state=0,
            anport=0,
            analog=0,
            digin=0,
            digout=0,
        )
        if extended:
            sip = replace(
                sip,
                battery_x10=min(max(units.battery_units(battery), 0), 0xFFFF),
                charge_state=0,
                rotvel=max(-0x8000, min(0x7FFF, round_half_away(math.degrees(w) * 10.0))),
            )
        return sip


def _signed_angle(u: int, rev: int) -> int:
    """Heading units as -rev/2 .. rev/2-1 (fits THPOS/CONTROL's int16 for any table)."""
    return u - rev if u >= rev // 2 else u


def _pack(code: str, name: str, value: object) -> bytes:
    lo, hi = _RANGE[code]
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise PioneerError(f"SIP field {name}={value!r} out of range: expected {lo}..{hi}")
    return struct.pack("<" + code, value)


@dataclass(frozen=True, slots=True)
class SipSI:
    """A SIP in SI units: m, rad (CCW), m/s, rad/s, volts; sonar number -> metres."""

    x: float
    y: float
    th: float
    left_vel: float
    right_vel: float
    v: float
    w: float
    battery: float
    sonar: dict[int, float]
    moving: bool
    motors_enabled: bool
    left_stall: bool
    right_stall: bool
    front_bumpers: int
    rear_bumpers: int


class Odometry:
    """Turns the 15-bit SIP positions into a continuous pose, as ARIA does.

    The first SIP sets the pose to its own values (read as signed 15-bit); later ones add the
    unwrapped change, so the pose keeps counting past the 15-bit wrap (per-cycle motion must
    stay under 0x1000 units: 0.2 m on a Pioneer 1, 2 m on a p3dx).
    """

    def __init__(self, units: UnitTable) -> None:
        self.units = units
        self._last: tuple[int, int] | None = None
        self.x_units = 0
        self.y_units = 0

    def update(self, sip: Sip) -> tuple[float, float, float]:
        """(x m, y m, th rad) after this SIP."""
        cur = (sip.xpos & POS_MASK, sip.ypos & POS_MASK)
        if self._last is None:
            self.x_units, self.y_units = signed_pos(cur[0]), signed_pos(cur[1])
        else:
            self.x_units += unwrap_pos(self._last[0], cur[0])
            self.y_units += unwrap_pos(self._last[1], cur[1])
        self._last = cur
        u = self.units
        return u.dist_m(self.x_units), u.dist_m(self.y_units), u.angle_rad(sip.thpos)

    def reset(self) -> None:
        """Forget the history (after SETO or a reconnect)."""
        self._last = None


SIP_FIELD_NAMES = tuple(f.name for f in fields(Sip))
