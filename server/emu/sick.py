"""The SICK laser emulator: an LMS200 or a PLS answering its telegrams from the simulator's laser.

The sensor side of reference section 6: every good telegram is acknowledged with one ACK byte
(0x06) and answered with its reply telegram (code + 0x80); a telegram with a bad CRC gets a NAK
byte (0x15). After the mode change to continuous output (``20 24``) one 0xB0 scan goes out per
simulator cycle::

    laser = SickLaser("LMS")                   # or "PLS"
    port.write(laser.receive(data))            # 06 + 02 80 03 00 A0 00 10 16 0A, ...
    port.write(laser.on_step(sim_output))      # one 0xB0 scan while streaming

The two variants differ as the reference's table 6.4 says: the LMS200 is 8N1, takes the
``SICK_LMS`` password, answers type (0x3A), variant (0x3B) and configuration (0x74/0x77)
requests and reports mm in its default 8 m mode (13 distance bits); the PLS is 8E1, takes
``SICK_PLS``, has a fixed 180 deg / 0.5 deg scan in cm and answers those requests with a 0x92
NACK telegram. The serial framing is a property only (``parity``): on TCP or a pty there is no
UART, and a baud change is acknowledged and recorded (``baud``) but changes nothing -- a real
device would switch its UART after the ACK, and output is never throttled to the baud rate.

Scans are the simulator's laser readings (361 beams, -90..+90 deg) resampled to the variant:
361 values at 0.5 deg or 181 at 1 deg over 180 deg, 201/101 over 100 deg; value 0 is at -90 deg
(right), counter-clockwise. A configuration written with 0x77 sets the LMS's measuring mode
(distance bits: 13 for modes 0-2, 14 for 3-4, 15 for 5-6, 16 for 0x0F) and unit (cm/mm/10 cm),
as ARIA does when it selects the 32 m mode in mm.
"""

from __future__ import annotations

import logging
import math
import struct
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from hsoc.protocol import RangeScan
from hsoc.protocol.sick import (
    ACK_BYTE,
    LMS2XX,
    LMS_8M_FORMAT,
    LMS_16M_FORMAT,
    LMS_32M_FORMAT,
    LMS_IMMEDIATE_FORMAT,
    MODE_OK,
    MODE_WRONG_PASSWORD,
    NAK_BYTE,
    PLS,
    Mode,
    ModeChange,
    ModeReply,
    RangeUnit,
    Scan,
    ScanFormat,
    SensorModel,
    SickCmd,
    SickReply,
    SickStream,
    Telegram,
    TypeReply,
    VariantReply,
    VariantRequest,
    config_reply,
    nack_telegram,
    status_reply,
)
from hsoc.protocol.sick import Direction as SickDirection
from hsoc.protocol.sick.commands import CONFIG_MEASURING_MODE, CONFIG_UNITS

from .pioneer import StepLike

log = logging.getLogger(__name__)

#: Type strings: the 0xBA reply and the 0x90 power-on telegram.
LMS_TYPE = "LMS200;30106"
PLS_TYPE = "PLS101-312"
#: The LMS configuration block (0x74/0x77) at power-up: blanking 0, threshold 70, mode 0
#: (8 m, fields A/B, dazzle), unit 1 (mm), multiple evaluation 2, restart 2 (ARIA's layout).
DEFAULT_CONFIG = bytes((0, 0, 0x46, 0, 0, 0, 1, 0, 0, 2, 2)) + bytes(21)
#: Length of the 0xB1 status block; the variant (angle, resolution) sits at bytes 107-110.
STATUS_LEN = 152
STATUS_VARIANT_AT = 107
#: Measuring mode (config byte 5) -> how a value splits into distance and flag bits.
MEASURING_FORMATS: dict[int, ScanFormat] = {
    0: LMS_8M_FORMAT,
    1: LMS_8M_FORMAT,
    2: LMS_8M_FORMAT,
    3: LMS_16M_FORMAT,
    4: LMS_16M_FORMAT,
    5: LMS_32M_FORMAT,
    6: LMS_32M_FORMAT,
    0x0F: LMS_IMMEDIATE_FORMAT,
}
#: Variants the emulator can resample the simulator's 0.5 deg laser to: (angle, resolution).
SUPPORTED_VARIANTS = frozenset({(180, 50), (180, 100), (100, 50), (100, 100)})
#: Monitor modes that start the stream of all values; 0x20 (min per segment, CARMEN's PLS
#: start) is approximated by it.
_STREAM_MODES = frozenset({Mode.CONTINUOUS, Mode.MIN_PER_SEGMENT})
_MODEL_NAMES: dict[str, SensorModel] = {
    "LMS": LMS2XX,
    "LMS2XX": LMS2XX,
    "LMS200": LMS2XX,
    "SICK_LMS": LMS2XX,
    "PLS": PLS,
    "SICK_PLS": PLS,
}


def sensor_model(name: str | SensorModel) -> SensorModel:
    """The model for "LMS"/"LMS200"/"SICK_LMS" or "PLS"/"SICK_PLS" (case-insensitive)."""
    if isinstance(name, SensorModel):
        return name
    try:
        return _MODEL_NAMES[name.strip().upper()]
    except KeyError:
        raise ValueError(f"laser type must be LMS or PLS, got {name!r}") from None


@dataclass(slots=True)
class LaserStats:
    telegrams: int = 0  # good request telegrams
    scans: int = 0  # 0xB0/0xB7 scans sent
    naks: int = 0  # NAK bytes (bad CRC)
    nacks: int = 0  # 0x92 telegrams (unknown / unsupported request)
    no_scan: int = 0  # cycles while streaming without a laser scan to send
    by_cmd: dict[str, int] = field(default_factory=dict)


class SickLaser:
    """An LMS200 (``"LMS"``) or PLS (``"PLS"``) over the simulator's laser (module docstring).

    ``device`` names the simulator scan to read (``RangeScan.device``). Thread-safe.
    """

    def __init__(
        self,
        model: str | SensorModel = "LMS",
        *,
        type_string: str | None = None,
        device: str = "laser",
    ) -> None:
        self.model = sensor_model(model)
        self.is_pls = self.model is PLS
        self.type_string = type_string or (PLS_TYPE if self.is_pls else LMS_TYPE)
        self.device = device
        self.stats = LaserStats()
        self._lock = threading.RLock()
        self._power_on()

    # ------------------------------------------------------------ serial framing (properties)

    @property
    def parity(self) -> str:
        """pyserial's parity letter: "N" (LMS, 8N1) or "E" (PLS, 8E1)."""
        return self.model.parity

    @property
    def bytesize(self) -> int:
        return self.model.bytesize

    @property
    def stopbits(self) -> int:
        return self.model.stopbits

    @property
    def password(self) -> bytes:
        return self.model.password

    # ------------------------------------------------------------ state

    def _power_on(self) -> None:
        self._stream = SickStream(SickDirection.TO_SENSOR)
        self.baud = self.model.power_up_baud
        self.installation = False
        self.streaming = False
        self._subrange: tuple[int, int] | None = None
        self._one_shot = False
        self.angle = 180
        self.resolution = 50
        self.config = DEFAULT_CONFIG
        self._last: RangeScan | None = None

    @property
    def units(self) -> RangeUnit:
        if self.model.fixed_units is not None:
            return self.model.fixed_units
        code = self.config[CONFIG_UNITS] if len(self.config) > CONFIG_UNITS else 1
        return RangeUnit(code) if code in (0, 1, 2) else RangeUnit.MM

    @property
    def scan_format(self) -> ScanFormat:
        if self.is_pls:
            return self.model.scan_format
        mode = self.config[CONFIG_MEASURING_MODE] if len(self.config) > CONFIG_MEASURING_MODE else 0
        return MEASURING_FORMATS.get(mode, LMS_8M_FORMAT)

    @property
    def values_per_scan(self) -> int:
        return self.angle * 100 // self.resolution + 1

    def connect(self) -> bytes:
        """A new client connection: the sensor as at power-up (9600 Bd, not streaming)."""
        with self._lock:
            self._power_on()
            return b""

    def disconnect(self) -> None:
        with self._lock:
            self._power_on()

    def stream_stats(self) -> dict[str, int]:
        with self._lock:
            return self._stream.stats()

    # ------------------------------------------------------------ bytes in

    def receive(self, data: bytes) -> bytes:
        """Host bytes in; ACK/NAK bytes and reply telegrams out."""
        with self._lock:
            before = self._stream.checksum_errors
            items = self._stream.feed(data)
            return self._handle(items, self._stream.checksum_errors - before)

    def idle(self) -> bytes:
        with self._lock:
            if not self._stream.pending:
                return b""
            before = self._stream.checksum_errors
            items = self._stream.flush()
            return self._handle(items, self._stream.checksum_errors - before)

    def _handle(self, items: Sequence[object], bad_crc: int) -> bytes:
        out = bytearray(NAK_BYTE * bad_crc)
        self.stats.naks += bad_crc
        for item in items:
            try:
                out += self._request(item)
            except Exception:  # a bug here must not kill the line
                log.exception("sick emulator: error handling %r", item)
        return bytes(out)

    def _request(self, item: object) -> bytes:
        self.stats.telegrams += 1
        if isinstance(item, ModeChange):
            self._count(f"MODE_{item.mode:02X}")
            return ACK_BYTE + self._mode(item)
        if isinstance(item, VariantRequest):
            self._count("VARIANT")
            return ACK_BYTE + self._variant(item)
        if not isinstance(item, Telegram):
            return b""
        code = item.command
        try:
            name = SickCmd(code).name
        except ValueError:
            name = f"CMD_{code:02X}"
        self._count(name)
        if code == SickCmd.RESET:
            return self._reset()
        if code == SickCmd.MODE:  # did not decode: an installation mode without 8 bytes
            return ACK_BYTE + ModeReply(MODE_WRONG_PASSWORD).encode()
        if code == SickCmd.REQUEST_VALUES:
            return ACK_BYTE + self._request_values()
        if code == SickCmd.STATUS:
            return ACK_BYTE + status_reply(self._status_block()).encode()
        if code == SickCmd.ERROR:
            return ACK_BYTE + Telegram.reply(SickReply.ERROR, b"").encode()
        if self.model.has_type_variant_config:
            if code == SickCmd.TYPE:
                return ACK_BYTE + TypeReply(self.type_string).encode()
            if code == SickCmd.READ_CONFIG:
                return ACK_BYTE + config_reply(self.config).encode()
            if code == SickCmd.WRITE_CONFIG:
                return ACK_BYTE + self._write_config(item.data)
        return ACK_BYTE + self._nack()

    def _count(self, name: str) -> None:
        self.stats.by_cmd[name] = self.stats.by_cmd.get(name, 0) + 1

    def _nack(self) -> bytes:
        self.stats.nacks += 1
        return nack_telegram().encode()

    def _reset(self) -> bytes:
        """0x10: ACK, 0x91, then (at once) the 0x90 power-on telegram with the type string."""
        self._power_on()
        return (
            ACK_BYTE
            + Telegram.reply(SickReply.RESET_ACK).encode()
            + TypeReply(self.type_string, power_on=True).encode()
        )

    def _mode(self, mc: ModeChange) -> bytes:
        m = mc.mode
        if m == Mode.INSTALLATION:
            if mc.args != self.model.password:
                log.info("sick emulator: wrong password %r", mc.args)
                return ModeReply(MODE_WRONG_PASSWORD).encode()
            self.installation = True
            return ModeReply(MODE_OK).encode()
        if mc.baud is not None:  # the session keeps its mode; only the (nominal) rate changes
            log.info("sick emulator: baud %d -> %d (nominal only)", self.baud, mc.baud)
            self.baud = mc.baud
            return ModeReply(MODE_OK).encode()
        if m in _STREAM_MODES:
            self.streaming, self._subrange = True, None
        elif m == Mode.CONTINUOUS_SUBRANGE:
            if len(mc.args) != 4:
                return self._nack()
            first, last = struct.unpack("<HH", mc.args)
            if not 1 <= first <= last <= self.values_per_scan:
                return self._nack()
            self.streaming, self._subrange = True, (first, last)
        elif m in (Mode.ON_REQUEST, Mode.DIAGNOSTIC):
            self.streaming = False
        else:
            return self._nack()
        self.installation = False  # a monitor mode ends the installation mode
        return ModeReply(MODE_OK).encode()

    def _variant(self, vr: VariantRequest) -> bytes:
        if not self.model.has_type_variant_config:
            return self._nack()
        res = vr.effective_resolution  # AriaCoda sends 0: read it as 1 deg
        ok = (vr.angle, res) in SUPPORTED_VARIANTS
        if ok:
            self.angle, self.resolution = vr.angle, res
            self._subrange = None
        return VariantReply(ok, vr.angle, vr.resolution).encode()

    def _write_config(self, data: bytes) -> bytes:
        if not self.installation or len(data) <= CONFIG_UNITS:
            return Telegram.reply(SickReply.WRITE_CONFIG, b"\x00" + self.config).encode()
        self.config = bytes(data)
        log.info(
            "sick emulator: config written: measuring mode %d, unit %s",
            data[CONFIG_MEASURING_MODE],
            self.units.name,
        )
        return Telegram.reply(SickReply.WRITE_CONFIG, b"\x01" + self.config).encode()

    def _request_values(self) -> bytes:
        """0x30: one scan now, or at the next cycle if none has been read yet."""
        if self._last is None:
            self._one_shot = True
            return b""
        return self._scan_telegram(self._last, subrange=None)

    def _status_block(self) -> bytes:
        b = bytearray(STATUS_LEN)
        b[0:7] = b"V01.10 " if self.is_pls else b"V02.10 "
        b[7] = 0x00 if self.installation else (0x24 if self.streaming else 0x25)
        struct.pack_into("<HH", b, STATUS_VARIANT_AT, self.angle, self.resolution)
        return bytes(b)

    # ------------------------------------------------------------ one cycle out

    def on_step(self, out: StepLike) -> bytes:
        """A simulator cycle happened: one scan telegram if streaming (or one was requested)."""
        with self._lock:
            scan = next((s for s in out.scans if s.device == self.device), None)
            if scan is not None:
                self._last = scan
            if not (self.streaming or self._one_shot):
                return b""
            if scan is None:
                self.stats.no_scan += 1
                return b""
            subrange = self._subrange if self.streaming else None
            self._one_shot = False
            return self._scan_telegram(scan, subrange)

    def scan(self, rs: RangeScan) -> Scan:
        """The 0xB0 scan for one simulator laser scan, in this sensor's variant and units."""
        with self._lock:
            return Scan.from_ranges(self._resample(rs), units=self.units, fmt=self.scan_format)

    def _scan_telegram(self, rs: RangeScan, subrange: tuple[int, int] | None) -> bytes:
        self.stats.scans += 1
        sc = self.scan(rs)
        if subrange is None:
            return sc.encode()
        first, last = subrange
        part = Scan(sc.values[first - 1 : last], sc.units)
        data = struct.pack("<HH", first, last) + part.data()
        return Telegram.reply(0xB7, data).encode()

    def _resample(self, rs: RangeScan) -> np.ndarray:
        """(N,) metres at this variant's angles, from the nearest simulator beam."""
        n = self.values_per_scan
        half = math.radians(self.angle) / 2.0
        want = np.linspace(-half, half, n)
        src = np.asarray(rs.angles, dtype=np.float64)
        ranges = np.asarray(rs.ranges, dtype=np.float64)
        if src.size == 0:
            return np.full(n, np.inf)
        idx = np.clip(np.searchsorted(src, want), 1, max(1, src.size - 1))
        lo = np.clip(idx - 1, 0, src.size - 1)
        hi = np.clip(idx, 0, src.size - 1)
        pick = np.where(np.abs(src[lo] - want) <= np.abs(src[hi] - want), lo, hi)
        return ranges[pick]
