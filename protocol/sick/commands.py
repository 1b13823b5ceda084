"""SICK LMS2xx / PLS commands and replies: codes, builders, typed decode (sections 6.1, 6.2).

The driver side builds requests; an emulator decodes them and builds the replies::

    port.write(install_mode(PLS_PASSWORD).encode())    # 02 00 0A 00 20 00 SICK_PLS CC FC
    port.write(start_continuous().encode())            # 02 00 02 00 20 24 34 08
    req = decode_request(tg)                           # ModeChange(mode=0x24) on the emulator
    port.write(ACK_BYTE + ModeReply(0).encode())       # 06, then 02 80 03 00 A0 00 10 16 0A

The sensor answers every telegram with one ACK (0x06) or NAK (0x15) byte, then the reply
telegram, whose code is the request's + 0x80.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import IntEnum

from .errors import SickError
from .telegram import DEFAULT_REPLY_ADDRESS, DEFAULT_SENSOR_ADDRESS, DEFAULT_STATUS, Telegram

ACK = 0x06
NAK = 0x15
ACK_BYTE = bytes((ACK,))
NAK_BYTE = bytes((NAK,))
#: Reply code = request code + this.
REPLY_OFFSET = 0x80

LMS_PASSWORD = b"SICK_LMS"
PLS_PASSWORD = b"SICK_PLS"


class SickCmd(IntEnum):
    """Host -> sensor command codes."""

    RESET = 0x10
    MODE = 0x20
    REQUEST_VALUES = 0x30
    STATUS = 0x31
    ERROR = 0x32  # error/test telegram (PLS)
    TYPE = 0x3A  # LMS only
    VARIANT = 0x3B  # LMS only
    READ_CONFIG = 0x74
    WRITE_CONFIG = 0x77


class SickReply(IntEnum):
    """Sensor -> host reply codes."""

    POWER_ON = 0x90  # power-on / after reset: carries the type string
    RESET_ACK = 0x91
    NACK = 0x92  # "not acknowledged" telegram
    MODE = 0xA0
    VALUES = 0xB0
    STATUS = 0xB1
    ERROR = 0xB2
    TYPE = 0xBA
    VARIANT = 0xBB
    READ_CONFIG = 0xF4
    WRITE_CONFIG = 0xF7


class Mode(IntEnum):
    """Operating-mode bytes of command 0x20 (section 6.2)."""

    INSTALLATION = 0x00  # + 8-byte password
    DIAGNOSTIC = 0x10
    MIN_PER_SEGMENT = 0x20
    CONTINUOUS = 0x24  # continuous output of all measured values: a stream of 0xB0
    ON_REQUEST = 0x25  # values on request only: stops the stream
    CONTINUOUS_MEAN = 0x26
    CONTINUOUS_SUBRANGE = 0x27  # + u16 first, u16 last (1-based)
    BAUD_38400 = 0x40
    BAUD_19200 = 0x41
    BAUD_9600 = 0x42
    BAUD_500000 = 0x48


#: Baud rate -> mode byte; the change lasts until power-off.
BAUD_MODES: dict[int, Mode] = {
    38400: Mode.BAUD_38400,
    19200: Mode.BAUD_19200,
    9600: Mode.BAUD_9600,
    500000: Mode.BAUD_500000,
}
MODE_BAUDS: dict[int, int] = {int(m): b for b, m in BAUD_MODES.items()}

#: Result byte of a 0xA0 reply (ARIA).
MODE_OK = 0
MODE_WRONG_PASSWORD = 1
MODE_LMI_FAULT = 2


def reply_code(request_code: int) -> int:
    return (request_code + REPLY_OFFSET) & 0xFF


@dataclass(frozen=True, slots=True)
class Ack:
    """The single 0x06 byte a sensor sends on receipt of a good telegram."""

    def encode(self) -> bytes:
        return ACK_BYTE


@dataclass(frozen=True, slots=True)
class Nak:
    """The single 0x15 byte a sensor sends for a telegram it could not take."""

    def encode(self) -> bytes:
        return NAK_BYTE


# ---------------------------------------------------------------- requests (host -> sensor)


@dataclass(frozen=True, slots=True)
class ModeChange:
    """Command 0x20: switch operating mode; ``args`` is the password (installation mode) or the
    mode's parameters (subrange: first, last)."""

    mode: int
    args: bytes = b""
    address: int = DEFAULT_SENSOR_ADDRESS

    @property
    def password(self) -> bytes | None:
        return self.args if self.mode == Mode.INSTALLATION else None

    @property
    def baud(self) -> int | None:
        """The baud rate this mode change selects, if it is one."""
        return MODE_BAUDS.get(self.mode)

    def to_telegram(self) -> Telegram:
        if not 0 <= self.mode <= 0xFF:
            raise SickError(f"mode must be a byte, got {self.mode}")
        return Telegram.request(SickCmd.MODE, bytes((self.mode,)) + self.args, address=self.address)

    def encode(self) -> bytes:
        return self.to_telegram().encode()

    @classmethod
    def from_telegram(cls, tg: Telegram) -> ModeChange:
        _expect(tg, SickCmd.MODE, reply=False)
        if not tg.data:
            raise SickError("mode change 0x20 without a mode byte")
        if tg.data[0] == Mode.INSTALLATION and len(tg.data) != 9:
            raise SickError(
                f"installation mode needs an 8-byte password, got {len(tg.data) - 1} bytes"
            )
        return cls(tg.data[0], tg.data[1:], tg.address)


@dataclass(frozen=True, slots=True)
class VariantRequest:
    """Command 0x3B (LMS only): scanning angle (100/180 deg) and resolution (1/100 deg)."""

    angle: int = 180
    resolution: int = 50
    address: int = DEFAULT_SENSOR_ADDRESS

    @property
    def effective_resolution(self) -> int:
        """AriaCoda HEAD sends resolution 0 (an unset variable); treat it as 1 degree."""
        return self.resolution or 100

    def to_telegram(self) -> Telegram:
        return Telegram.request(
            SickCmd.VARIANT, _u16s("variant", self.angle, self.resolution), address=self.address
        )

    def encode(self) -> bytes:
        return self.to_telegram().encode()

    @classmethod
    def from_telegram(cls, tg: Telegram) -> VariantRequest:
        _expect(tg, SickCmd.VARIANT, reply=False)
        if len(tg.data) != 4:
            raise SickError(f"variant request: expected 4 data bytes, got {len(tg.data)}")
        angle, res = struct.unpack("<HH", tg.data)
        return cls(angle, res, tg.address)


def _u16s(what: str, *values: int) -> bytes:
    for v in values:
        if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 0xFFFF:
            raise SickError(f"{what}: {v!r} is not an unsigned 16-bit value")
    return struct.pack(f"<{len(values)}H", *values)


def _expect(tg: Telegram, code: int, *, reply: bool) -> None:
    if tg.command != code or tg.is_reply != reply:
        side = "reply" if reply else "request"
        raise SickError(
            f"expected {side} telegram 0x{code:02X}, got 0x{tg.command:02X} "
            f"({'reply' if tg.is_reply else 'request'})"
        )


def reset() -> Telegram:
    return Telegram.request(SickCmd.RESET)


def mode_change(mode: int, args: bytes = b"") -> ModeChange:
    return ModeChange(mode, bytes(args))


def install_mode(password: bytes = LMS_PASSWORD) -> ModeChange:
    """Installation (configuration) mode: ``SICK_LMS`` for an LMS, ``SICK_PLS`` for a PLS."""
    if len(password) != 8:
        raise SickError(f"password must be 8 bytes, got {len(password)}: {password!r}")
    return ModeChange(Mode.INSTALLATION, bytes(password))


def start_continuous() -> ModeChange:
    return ModeChange(Mode.CONTINUOUS)


def stop_continuous() -> ModeChange:
    return ModeChange(Mode.ON_REQUEST)


def continuous_subrange(first: int, last: int) -> ModeChange:
    """Continuous output of values ``first .. last`` (1-based)."""
    return ModeChange(Mode.CONTINUOUS_SUBRANGE, _u16s("subrange", first, last))


def set_baud(baud: int) -> ModeChange:
    if baud not in BAUD_MODES:
        raise SickError(f"unsupported baud {baud}: expected one of {sorted(BAUD_MODES)}")
    return ModeChange(BAUD_MODES[baud])


def status_request() -> Telegram:
    return Telegram.request(SickCmd.STATUS)


def error_request() -> Telegram:
    return Telegram.request(SickCmd.ERROR)


def type_request() -> Telegram:
    return Telegram.request(SickCmd.TYPE)


def variant_request(angle: int = 180, resolution: int = 50) -> VariantRequest:
    """``resolution`` in 1/100 degree: 25, 50 or 100."""
    return VariantRequest(angle, resolution)


def request_values(args: bytes = b"\x01") -> Telegram:
    """Command 0x30 (one set of values). ``30 01`` is not confirmed by the sources; CARMEN and
    BeeSoft probe the baud with ``30 05 B4`` (reference 6.2)."""
    return Telegram.request(SickCmd.REQUEST_VALUES, bytes(args))


def read_config() -> Telegram:
    return Telegram.request(SickCmd.READ_CONFIG)


def write_config(config: bytes) -> Telegram:
    """Command 0x77 (installation mode first): the 32/33-byte configuration block."""
    return Telegram.request(SickCmd.WRITE_CONFIG, bytes(config))


#: Configuration block offsets (CARMEN; data bytes after the command code).
CONFIG_MEASURING_MODE = 5
CONFIG_UNITS = 6


# ---------------------------------------------------------------- replies (sensor -> host)


@dataclass(frozen=True, slots=True)
class ModeReply:
    """0xA0: result of a mode change (0 OK, 1 wrong password, 2 LMI fault)."""

    result: int = MODE_OK
    status: int = DEFAULT_STATUS
    address: int = DEFAULT_REPLY_ADDRESS

    @property
    def ok(self) -> bool:
        return self.result == MODE_OK

    def to_telegram(self) -> Telegram:
        if not 0 <= self.result <= 0xFF:
            raise SickError(f"mode result must be a byte, got {self.result}")
        return Telegram.reply(
            SickReply.MODE, bytes((self.result,)), status=self.status, address=self.address
        )

    def encode(self) -> bytes:
        return self.to_telegram().encode()

    @classmethod
    def from_telegram(cls, tg: Telegram) -> ModeReply:
        _expect(tg, SickReply.MODE, reply=True)
        if len(tg.data) != 1:
            raise SickError(f"mode reply 0xA0: expected 1 result byte, got {len(tg.data)}")
        return cls(tg.data[0], _status(tg), tg.address)


@dataclass(frozen=True, slots=True)
class VariantReply:
    """0xBB: variant accepted (``ok``) or refused, with the angle and resolution echoed."""

    ok: bool = True
    angle: int = 180
    resolution: int = 50
    status: int = DEFAULT_STATUS
    address: int = DEFAULT_REPLY_ADDRESS

    def to_telegram(self) -> Telegram:
        data = bytes((1 if self.ok else 0,)) + _u16s("variant reply", self.angle, self.resolution)
        return Telegram.reply(SickReply.VARIANT, data, status=self.status, address=self.address)

    def encode(self) -> bytes:
        return self.to_telegram().encode()

    @classmethod
    def from_telegram(cls, tg: Telegram) -> VariantReply:
        _expect(tg, SickReply.VARIANT, reply=True)
        if len(tg.data) != 5:
            raise SickError(f"variant reply 0xBB: expected 5 data bytes, got {len(tg.data)}")
        angle, res = struct.unpack_from("<HH", tg.data, 1)
        return cls(tg.data[0] == 1, angle, res, _status(tg), tg.address)


@dataclass(frozen=True, slots=True)
class TypeReply:
    """0xBA (type string, e.g. ``LMS200;30106``) or, with ``power_on``, the 0x90 telegram a
    sensor sends at power-up and after a reset."""

    text: str
    power_on: bool = False
    status: int = DEFAULT_STATUS
    address: int = DEFAULT_REPLY_ADDRESS

    @property
    def model(self) -> str:
        """ "LMS" or "PLS" from the type string, "" if it names neither."""
        t = self.text.upper()
        for m in ("LMS", "PLS"):
            if m in t:
                return m
        return ""

    def to_telegram(self) -> Telegram:
        code = SickReply.POWER_ON if self.power_on else SickReply.TYPE
        try:
            raw = self.text.encode("latin-1")
        except UnicodeEncodeError as e:
            raise SickError(f"type string {self.text!r} has a character outside Latin-1") from e
        return Telegram.reply(code, raw, status=self.status, address=self.address)

    def encode(self) -> bytes:
        return self.to_telegram().encode()

    @classmethod
    def from_telegram(cls, tg: Telegram) -> TypeReply:
        if tg.command not in (SickReply.TYPE, SickReply.POWER_ON) or not tg.is_reply:
            raise SickError(f"expected reply telegram 0xBA or 0x90, got 0x{tg.command:02X}")
        return cls(
            tg.data.decode("latin-1"), tg.command == SickReply.POWER_ON, _status(tg), tg.address
        )


def _status(tg: Telegram) -> int:
    if tg.status is None:
        raise SickError(f"reply telegram 0x{tg.command:02X} without a status byte")
    return tg.status


def mode_reply(result: int = MODE_OK, status: int = DEFAULT_STATUS) -> ModeReply:
    return ModeReply(result, status)


def nack_telegram(status: int = DEFAULT_STATUS) -> Telegram:
    """0x92: the telegram a sensor sends for a request it does not know."""
    return Telegram.reply(SickReply.NACK, status=status)


def status_reply(data: bytes, status: int = DEFAULT_STATUS) -> Telegram:
    """0xB1 with the sensor's status block (layout model-specific; not decoded here)."""
    return Telegram.reply(SickReply.STATUS, bytes(data), status=status)


def config_reply(config: bytes, status: int = DEFAULT_STATUS) -> Telegram:
    return Telegram.reply(SickReply.READ_CONFIG, bytes(config), status=status)


Request = ModeChange | VariantRequest | Telegram
Reply = ModeReply | VariantReply | TypeReply | Telegram
