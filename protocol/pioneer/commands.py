"""Pioneer client commands: numbers, argument kinds, builders and the decoded form (section 3).

A client builds commands and writes their frames; a firmware emulator decodes them::

    port.write(vel(250).encode())                      # FA FB 06 0B 3B FA 00 05 3B
    cmd = Command.from_packet(pkt)                     # on the emulator side
    validate_command(cmd)                              # PioneerError if the argument is wrong
    cmd.int_arg()                                      # 250
    command_to_si(cmd, units)                          # 0.25 (m/s), for the zenoh side

Numbers 0, 1 and 2 are SYNC0/1/2 during the handshake and PULSE/OPEN/CLOSE after it: only the
receiver's state tells them apart (see :mod:`.sync`), so :class:`PioneerCmd` names them
PULSE/OPEN/CLOSE with SYNC0/1/2 as aliases.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from enum import Enum, IntEnum

from ..commands import Cmd
from .errors import PioneerError
from .packets import (
    Arg,
    ArgType,
    RawPacket,
    decode_args,
    encode_args,
    encode_int_arg,
    encode_packet,
    encode_str_arg,
)
from .units import UnitTable, round_half_away


class PioneerCmd(IntEnum):
    """Command numbers (ARIA ``ArCommands.h``; reference section 3)."""

    PULSE = 0
    SYNC0 = 0
    OPEN = 1
    SYNC1 = 1
    CLOSE = 2
    SYNC2 = 2
    POLLING = 3
    ENABLE = 4
    SETA = 5
    SETV = 6
    SETO = 7
    MOVE = 8
    ROTATE = 9
    SETRV = 10
    VEL = 11
    HEAD = 12
    DHEAD = 13
    SAY = 15
    JOYINFO = 17
    CONFIG = 18
    ENCODER = 19
    SETRVDIR = 20
    RVEL = 21
    DCHEAD = 22
    SETRA = 23
    SONAR = 28
    STOP = 29
    DIGOUT = 30
    VEL2 = 32
    GRIPPER = 33
    ADSEL = 35
    GRIPPERVAL = 36
    GRIPREQUEST = 37
    IOREQUEST = 40
    PTUPOS = 41
    TTY2 = 42
    GETAUX = 43
    BUMPSTALL = 44
    TCM2 = 45
    JOYDRIVE = 47
    SONARCYCLE = 48
    HOSTBAUD = 50
    AUX1BAUD = 51
    AUX2BAUD = 52
    AUX3BAUD = 53
    E_STOP = 55
    E_STALL = 56
    GYRO = 58
    BATTERYINFO = 62
    STEP = 64
    ROTKP = 82
    ROTKV = 83
    ROTKI = 84
    TRANSKP = 85
    TRANSKV = 86
    TRANSKI = 87
    SIM_SET_POSE = 224
    SIM_RESET = 225
    SIM_LRF_ENABLE = 230


class ArgKind(Enum):
    """What a command's data may hold."""

    NONE = "none"  # no data
    INT = "int"  # one integer >= 0
    SINT = "sint"  # one integer, either sign
    OPT_INT = "opt_int"  # nothing, or one integer (ARIA sends OPEN 1 / CLOSE 1)
    STR = "str"  # one string
    HIGH_LOW = "high_low"  # one integer holding two bytes (VEL2, DIGOUT, PTUPOS)
    SETO = "seto"  # nothing, or MobileSim's arg-type byte + 3 x int16 (x mm, y mm, th deg)
    POSE32 = "pose32"  # arg-type byte + 3 x int32 (x mm, y mm, th deg): SIM_SET_POSE


_K = ArgKind
ARG_KIND: dict[PioneerCmd, ArgKind] = {
    PioneerCmd.PULSE: _K.NONE,
    PioneerCmd.OPEN: _K.OPT_INT,
    PioneerCmd.CLOSE: _K.OPT_INT,
    PioneerCmd.POLLING: _K.STR,
    PioneerCmd.ENABLE: _K.INT,
    PioneerCmd.SETA: _K.SINT,
    PioneerCmd.SETV: _K.INT,
    PioneerCmd.SETO: _K.SETO,
    PioneerCmd.MOVE: _K.SINT,
    PioneerCmd.ROTATE: _K.SINT,
    PioneerCmd.SETRV: _K.INT,
    PioneerCmd.VEL: _K.SINT,
    PioneerCmd.HEAD: _K.SINT,
    PioneerCmd.DHEAD: _K.SINT,
    PioneerCmd.SAY: _K.STR,
    PioneerCmd.JOYINFO: _K.INT,
    PioneerCmd.CONFIG: _K.OPT_INT,
    PioneerCmd.ENCODER: _K.INT,
    PioneerCmd.SETRVDIR: _K.SINT,
    PioneerCmd.RVEL: _K.SINT,
    PioneerCmd.DCHEAD: _K.SINT,
    PioneerCmd.SETRA: _K.SINT,
    PioneerCmd.SONAR: _K.INT,
    PioneerCmd.STOP: _K.NONE,
    PioneerCmd.DIGOUT: _K.HIGH_LOW,
    PioneerCmd.VEL2: _K.HIGH_LOW,
    PioneerCmd.GRIPPER: _K.INT,
    PioneerCmd.ADSEL: _K.INT,
    PioneerCmd.GRIPPERVAL: _K.SINT,
    PioneerCmd.GRIPREQUEST: _K.INT,
    PioneerCmd.IOREQUEST: _K.INT,
    PioneerCmd.PTUPOS: _K.HIGH_LOW,
    PioneerCmd.TTY2: _K.STR,
    PioneerCmd.GETAUX: _K.INT,
    PioneerCmd.BUMPSTALL: _K.INT,
    PioneerCmd.TCM2: _K.INT,
    PioneerCmd.JOYDRIVE: _K.INT,
    PioneerCmd.SONARCYCLE: _K.INT,
    PioneerCmd.HOSTBAUD: _K.INT,
    PioneerCmd.AUX1BAUD: _K.INT,
    PioneerCmd.AUX2BAUD: _K.INT,
    PioneerCmd.AUX3BAUD: _K.INT,
    PioneerCmd.E_STOP: _K.NONE,
    PioneerCmd.E_STALL: _K.INT,
    PioneerCmd.GYRO: _K.INT,
    PioneerCmd.BATTERYINFO: _K.INT,
    PioneerCmd.STEP: _K.OPT_INT,
    PioneerCmd.ROTKP: _K.INT,
    PioneerCmd.ROTKV: _K.INT,
    PioneerCmd.ROTKI: _K.INT,
    PioneerCmd.TRANSKP: _K.INT,
    PioneerCmd.TRANSKV: _K.INT,
    PioneerCmd.TRANSKI: _K.INT,
    PioneerCmd.SIM_SET_POSE: _K.POSE32,
    PioneerCmd.SIM_RESET: _K.NONE,
    PioneerCmd.SIM_LRF_ENABLE: _K.INT,
}

#: HOSTBAUD / AUXnBAUD codes (reference section 3).
BAUD_CODES: dict[int, int] = {9600: 0, 19200: 1, 38400: 2, 57600: 3, 115200: 4}


def _int8(b: int) -> int:
    return b - 256 if b > 127 else b


def split_high_low(value: int, *, signed: bool = True) -> tuple[int, int]:
    """(high, low) bytes of a 2-byte command argument, however it was sent (1.1).

    ARIA sends ``(high << 8) | low`` as a signed int16 (so NINT + magnitude when negative),
    Player as an unsigned INT; masking to 16 bits makes both the same.
    """
    v = value & 0xFFFF
    hi, lo = v >> 8, v & 0xFF
    return (_int8(hi), _int8(lo)) if signed else (hi, lo)


def join_high_low(high: int, low: int, *, style: str = "aria") -> int:
    """The integer argument for (high, low) bytes; each in -128..255 (signed or unsigned byte).

    ``style="aria"`` gives ARIA's signed int16 (a negative value goes out as NINT),
    ``style="player"`` the unsigned 16-bit value (always INT).
    """
    for what, b in (("high", high), ("low", low)):
        if not -128 <= b <= 255:
            raise PioneerError(f"{what} byte {b} out of range: expected -128..255")
    v = ((high & 0xFF) << 8) | (low & 0xFF)
    if style == "aria":
        return v - 0x10000 if v & 0x8000 else v
    if style == "player":
        return v
    raise PioneerError(f"unknown high/low style {style!r}: expected 'aria' or 'player'")


@dataclass(frozen=True, slots=True)
class Command:
    """One client command: its number and its raw data (the arguments, still encoded).

    The data stay raw because a few commands (MobileSim's SETO with a pose, SIM_SET_POSE) do not
    use the standard argument encoding; the accessors decode on demand and raise PioneerError.
    """

    number: int
    data: bytes = b""

    @classmethod
    def with_args(cls, number: int, *args: Arg | str) -> Command:
        return cls(int(number), encode_args(*args))

    @classmethod
    def from_packet(cls, pkt: RawPacket) -> Command:
        return cls(pkt.ptype, pkt.data)

    @property
    def name(self) -> str:
        """PULSE/OPEN/CLOSE for 0/1/2 (the handshake meaning depends on the receiver's state)."""
        try:
            return PioneerCmd(self.number).name
        except ValueError:
            return f"CMD{self.number}"

    @property
    def args(self) -> tuple[Arg, ...]:
        """The data as standard arguments."""
        return decode_args(self.data)

    def int_arg(self, default: int | None = None) -> int:
        """The one integer argument; ``default`` if there is none (else PioneerError)."""
        args = self.args
        if not args:
            if default is not None:
                return default
            raise PioneerError(f"{self.name}: expected an integer argument, got none")
        if len(args) != 1 or not isinstance(args[0], int):
            raise PioneerError(f"{self.name}: expected one integer argument, got {args!r}")
        return args[0]

    def str_arg(self) -> bytes:
        """The one string argument (bytes; POLLING's are sonar numbers, SAY's tone pairs)."""
        args = self.args
        if len(args) != 1 or not isinstance(args[0], bytes):
            raise PioneerError(f"{self.name}: expected one string argument, got {args!r}")
        return args[0]

    def high_low(self, *, signed: bool = True) -> tuple[int, int]:
        """(high, low) of VEL2 (left, right), DIGOUT (mask, values), PTUPOS (port, width)."""
        return split_high_low(self.int_arg(), signed=signed)

    def pose(self) -> tuple[int, int, int] | None:
        """SETO's optional (x mm, y mm, th deg) or SIM_SET_POSE's; None for a plain SETO."""
        if self.number == PioneerCmd.SIM_SET_POSE:
            return _fixed_ints(self, 4)
        if not self.data:
            return None
        return _fixed_ints(self, 2)

    def to_packet(self) -> RawPacket:
        return RawPacket(self.number, self.data)

    def encode(self) -> bytes:
        return encode_packet(self.number, self.data)


def _fixed_ints(cmd: Command, size: int) -> tuple[int, int, int]:
    """An arg-type byte (ignored, as AMRISim does) then three little-endian signed ints."""
    want = 1 + 3 * size
    if len(cmd.data) != want:
        raise PioneerError(
            f"{cmd.name}: expected {want} data bytes (type byte + 3 x int{8 * size}), "
            f"got {len(cmd.data)}"
        )
    d = cmd.data
    vals = [
        int.from_bytes(d[1 + k * size : 1 + (k + 1) * size], "little", signed=True)
        for k in range(3)
    ]
    return vals[0], vals[1], vals[2]


def validate_command(cmd: Command) -> None:
    """Check the data against the command's :class:`ArgKind`; unknown numbers pass unchecked."""
    try:
        kind = ARG_KIND[PioneerCmd(cmd.number)]
    except ValueError:
        return
    name = cmd.name
    if kind is ArgKind.NONE:
        if cmd.data:
            raise PioneerError(f"{name}: takes no argument, got {len(cmd.data)} data bytes")
    elif kind in (ArgKind.SETO, ArgKind.POSE32):
        cmd.pose()
    elif kind is ArgKind.STR:
        cmd.str_arg()
    elif kind is ArgKind.OPT_INT:
        if cmd.data:
            cmd.int_arg()
    else:
        v = cmd.int_arg()
        if kind is ArgKind.INT and v < 0:
            raise PioneerError(f"{name}: expected a non-negative integer, got {v}")


# ---------------------------------------------------------------- builders (client side)


def command(number: int, *args: Arg | str) -> Command:
    """Any command with standard arguments (str goes out as Latin-1)."""
    return Command.with_args(number, *args)


def pulse() -> Command:
    return Command(PioneerCmd.PULSE)


def sync_request(step: int) -> Command:
    """SYNC0, SYNC1 or SYNC2 (no argument)."""
    if step not in (0, 1, 2):
        raise PioneerError(f"sync step must be 0, 1 or 2, got {step}")
    return Command(step)


def open_(arg: int | None = None) -> Command:
    """OPEN; ARIA sends ``OPEN 1``, Player none (both accepted by firmware)."""
    return Command(PioneerCmd.OPEN, b"" if arg is None else encode_int_arg(arg))


def close(arg: int | None = None) -> Command:
    return Command(PioneerCmd.CLOSE, b"" if arg is None else encode_int_arg(arg))


def enable(on: bool = True) -> Command:
    return command(PioneerCmd.ENABLE, int(bool(on)))


def config_request(request: int = 1) -> Command:
    return command(PioneerCmd.CONFIG, request)


def sonar(on: bool = True) -> Command:
    return command(PioneerCmd.SONAR, int(bool(on)))


def polling(sonars: Iterable[int]) -> Command:
    """Sonar polling sequence: 1-based sonar numbers; empty turns all off."""
    nums = list(sonars)
    if any(isinstance(n, bool) or not isinstance(n, int) or not 0 <= n <= 255 for n in nums):
        raise PioneerError(f"POLLING: sonar numbers must be bytes (0..255), got {nums!r}")
    seq = bytes(nums)
    return Command(PioneerCmd.POLLING, encode_str_arg(seq))


def vel(mm_s: int) -> Command:
    return command(PioneerCmd.VEL, mm_s)


def rvel(deg_s: int) -> Command:
    return command(PioneerCmd.RVEL, deg_s)


def head(deg: int) -> Command:
    return command(PioneerCmd.HEAD, deg)


def dhead(deg: int) -> Command:
    return command(PioneerCmd.DHEAD, deg)


def dchead(deg: int) -> Command:
    return command(PioneerCmd.DCHEAD, deg)


def move(mm: int) -> Command:
    return command(PioneerCmd.MOVE, mm)


def rotate(deg_s: int) -> Command:
    return command(PioneerCmd.ROTATE, deg_s)


def setv(mm_s: int) -> Command:
    return command(PioneerCmd.SETV, mm_s)


def setrv(deg_s: int) -> Command:
    return command(PioneerCmd.SETRV, deg_s)


def seta(mm_s2: int) -> Command:
    """+: translational acceleration, -: deceleration (mm/s^2)."""
    return command(PioneerCmd.SETA, mm_s2)


def setra(deg_s2: int) -> Command:
    return command(PioneerCmd.SETRA, deg_s2)


def stop() -> Command:
    return Command(PioneerCmd.STOP)


def e_stop() -> Command:
    return Command(PioneerCmd.E_STOP)


def bumpstall(mode: int) -> Command:
    return command(PioneerCmd.BUMPSTALL, mode)


def hostbaud(baud: int) -> Command:
    """HOSTBAUD for a baud rate (9600 .. 115200)."""
    if baud not in BAUD_CODES:
        raise PioneerError(
            f"HOSTBAUD: unsupported baud {baud} (expected one of {sorted(BAUD_CODES)})"
        )
    return command(PioneerCmd.HOSTBAUD, BAUD_CODES[baud])


def vel2(left: int, right: int, *, style: str = "aria") -> Command:
    """Wheel velocities in Vel2Divisor units (signed bytes): high byte left, low byte right."""
    for what, v in (("left", left), ("right", right)):
        if not -128 <= v <= 127:
            raise PioneerError(f"VEL2 {what} {v} out of range: a signed byte (-128..127)")
    return command(PioneerCmd.VEL2, join_high_low(left, right, style=style))


def digout(mask: int, values: int) -> Command:
    for what, v in (("mask", mask), ("values", values)):
        if not 0 <= v <= 255:
            raise PioneerError(f"DIGOUT {what} {v} out of range: a byte (0..255)")
    return command(PioneerCmd.DIGOUT, join_high_low(mask, values))


def seto(pose: tuple[int, int, int] | None = None) -> Command:
    """SETO: reset odometry to 0,0,0, or (MobileSim/AMRISim) to ``(x mm, y mm, th deg)``.

    The pose form is one arg-type byte (INT, ignored by AMRISim) then 3 signed int16.
    """
    if pose is None:
        return Command(PioneerCmd.SETO)
    return Command(PioneerCmd.SETO, _pose_data(pose, 2, ArgType.INT))


def sim_set_pose(x_mm: int, y_mm: int, th_deg: int) -> Command:
    """MobileSim's SIM_SET_POSE: a 0 arg-type byte (as ARIA sends it) then 3 int32."""
    return Command(PioneerCmd.SIM_SET_POSE, _pose_data((x_mm, y_mm, th_deg), 4, 0))


def sim_reset() -> Command:
    return Command(PioneerCmd.SIM_RESET)


def _pose_data(pose: tuple[int, int, int], size: int, type_byte: int) -> bytes:
    out = bytearray((type_byte,))
    lim = 1 << (8 * size - 1)
    for what, v in zip(("x", "y", "th"), pose, strict=True):
        if isinstance(v, bool) or not isinstance(v, int) or not -lim <= v < lim:
            raise PioneerError(f"pose {what}={v!r}: expected an int{8 * size} integer")
        out += v.to_bytes(size, "little", signed=True)
    return bytes(out)


# ---------------------------------------------------------------- SI <-> Pioneer units

#: Commands whose argument is a length or speed: zenoh m (m/s, m/s^2) <-> Pioneer mm.
_MM_COMMANDS = frozenset({PioneerCmd.VEL, PioneerCmd.MOVE, PioneerCmd.SETV, PioneerCmd.SETA})
#: Commands whose argument is an angle or angular rate: zenoh rad <-> Pioneer degrees.
_DEG_COMMANDS = frozenset(
    {
        PioneerCmd.RVEL,
        PioneerCmd.ROTATE,
        PioneerCmd.SETRV,
        PioneerCmd.SETRA,
        PioneerCmd.HEAD,
        PioneerCmd.DHEAD,
        PioneerCmd.DCHEAD,
    }
)

SiArg = float | int | str | tuple[float, ...] | None


def _finite(x: object, what: str) -> float:
    if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
        raise PioneerError(f"{what}: expected a finite number, got {x!r}")
    return float(x)


def command_from_si(cmd: Cmd | int, arg: SiArg, units: UnitTable) -> Command:
    """The Pioneer command for a zenoh-side command with an SI argument (m, m/s, rad, rad/s).

    HEAD goes out as 0..359 degrees (valid for the P2 manual's 0-359 and for firmware that takes
    +-degrees); VEL2 uses the robot's Vel2Divisor. hsoc's own commands (SIM_LOAD_WORLD, GOAL)
    have no Pioneer equivalent and raise PioneerError.
    """
    n = int(cmd)
    try:
        pc = PioneerCmd(n)
    except ValueError as e:
        raise PioneerError(f"command {n} has no Pioneer equivalent") from e
    what = pc.name
    if pc in _MM_COMMANDS:
        return command(pc, round_half_away(_finite(arg, what) * 1000.0))
    if pc in _DEG_COMMANDS:
        deg = round_half_away(math.degrees(_finite(arg, what)))
        return command(pc, deg % 360 if pc == PioneerCmd.HEAD else deg)
    if pc == PioneerCmd.VEL2:
        if not isinstance(arg, tuple | list) or len(arg) != 2:
            raise PioneerError(f"VEL2: expected (left, right) in m/s, got {arg!r}")
        left, right = (round_half_away(_finite(a, what) * 1000.0 / units.vel2_divisor) for a in arg)
        return vel2(left, right)
    if pc == PioneerCmd.SIM_SET_POSE:
        if not isinstance(arg, tuple | list) or len(arg) != 3:
            raise PioneerError(f"SIM_SET_POSE: expected (x, y, th) in m, m, rad, got {arg!r}")
        x, y, th = (_finite(a, what) for a in arg)
        return sim_set_pose(
            round_half_away(x * 1000.0),
            round_half_away(y * 1000.0),
            round_half_away(math.degrees(th)),
        )
    if pc == PioneerCmd.POLLING:
        if not isinstance(arg, str | bytes):
            raise PioneerError(f"POLLING: expected a string of sonar numbers, got {arg!r}")
        return Command(pc, encode_str_arg(arg))
    kind = ARG_KIND[pc]
    if kind in (ArgKind.NONE, ArgKind.SETO) or (kind is ArgKind.OPT_INT and arg is None):
        return Command(pc)
    if isinstance(arg, str):
        return Command(pc, encode_str_arg(arg))
    return command(pc, round_half_away(_finite(arg, what)))


def command_to_si(cmd: Command, units: UnitTable) -> SiArg:
    """The SI argument of a received command (the inverse of :func:`command_from_si`).

    SETO/SIM_SET_POSE poses come back as (x m, y m, th rad); strings as Latin-1 text.
    """
    validate_command(cmd)
    try:
        pc = PioneerCmd(cmd.number)
    except ValueError:
        args = cmd.args
        return (
            None
            if not args
            else (args[0] if isinstance(args[0], int) else args[0].decode("latin-1"))
        )
    if pc in _MM_COMMANDS:
        return cmd.int_arg() / 1000.0
    if pc in _DEG_COMMANDS:
        return math.radians(cmd.int_arg())
    if pc == PioneerCmd.VEL2:
        left, right = cmd.high_low()
        return (left * units.vel2_divisor / 1000.0, right * units.vel2_divisor / 1000.0)
    kind = ARG_KIND[pc]
    if kind in (ArgKind.SETO, ArgKind.POSE32):
        p = cmd.pose()
        return None if p is None else (p[0] / 1000.0, p[1] / 1000.0, math.radians(p[2]))
    if kind is ArgKind.NONE:
        return None
    if kind is ArgKind.STR:
        return cmd.str_arg().decode("latin-1")
    if kind is ArgKind.OPT_INT and not cmd.data:
        return None
    return cmd.int_arg()
