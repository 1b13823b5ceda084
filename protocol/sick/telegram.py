"""SICK LMS2xx / PLS telegram framing and CRC-16 (reference section 6.1).

Both directions use ``STX ADR LEN_LO LEN_HI CMD data... [STATUS] CRC_LO CRC_HI``. Host ->
sensor telegrams have ``ADR`` = the sensor address (0x00) and no STATUS; sensor -> host
telegrams have ``ADR`` = 0x80 | address and end with a STATUS byte, so the address byte's top
bit tells the direction::

    frame = Telegram.request(0x20, b"\\x24").encode()     # 02 00 02 00 20 24 34 08
    tg = decode_telegram(frame)                          # Telegram(command=0x20, data=b"$")
    tg.is_reply                                          # False
"""

from __future__ import annotations

from dataclasses import dataclass

from .errors import SickError

STX = 0x02
#: Set in the address byte of every sensor -> host telegram.
REPLY_BIT = 0x80
DEFAULT_SENSOR_ADDRESS = 0x00
DEFAULT_REPLY_ADDRESS = REPLY_BIT | DEFAULT_SENSOR_ADDRESS
#: STX, ADR and the two LEN bytes.
HEADER_LEN = 4
CRC_LEN = 2
#: sicktoolbox ``SICK_LMS_2XX_MSG_PAYLOAD_MAX_LEN``: the largest LEN a sensor sends.
MAX_LEN = 812
#: Status byte of the reference's "typical ACK reply"; builders default to it.
DEFAULT_STATUS = 0x10


def crc16(data: bytes | bytearray | memoryview) -> int:
    """SICK's CRC-16 over ``data`` (STX through the last byte before the CRC), section 6.1.

    Polynomial 0x8005 in SICK's shift-and-XOR-with-byte-pair form; append LSB first.
    """
    crc = 0
    prev = 0
    for b in data:
        if crc & 0x8000:  # noqa: SIM108 -- kept in the reference's form, line for line
            crc = ((crc & 0x7FFF) << 1) ^ 0x8005
        else:
            crc = (crc << 1) & 0xFFFF
        crc ^= b | (prev << 8)
        prev = b
    return crc


@dataclass(frozen=True, slots=True)
class Telegram:
    """One telegram: command code, data, and the STATUS byte (replies only).

    ``address`` is the ADR byte as on the wire (0x00 for requests, 0x80 for replies).
    """

    command: int
    data: bytes = b""
    status: int | None = None
    address: int = DEFAULT_SENSOR_ADDRESS

    @classmethod
    def request(
        cls, command: int, data: bytes = b"", *, address: int = DEFAULT_SENSOR_ADDRESS
    ) -> Telegram:
        """A host -> sensor telegram."""
        return cls(command, bytes(data), None, address)

    @classmethod
    def reply(
        cls,
        command: int,
        data: bytes = b"",
        *,
        status: int = DEFAULT_STATUS,
        address: int = DEFAULT_REPLY_ADDRESS,
    ) -> Telegram:
        """A sensor -> host telegram."""
        return cls(command, bytes(data), status, address)

    @property
    def is_reply(self) -> bool:
        return bool(self.address & REPLY_BIT)

    def payload(self) -> bytes:
        """CMD, data and (for replies) STATUS: the bytes LEN counts."""
        for what, v in (("command", self.command), ("address", self.address)):
            if not 0 <= v <= 0xFF:
                raise SickError(f"telegram {what} must be a byte, got {v}")
        if self.is_reply:
            if self.status is None or not 0 <= self.status <= 0xFF:
                raise SickError(
                    f"reply telegram 0x{self.command:02X} (address 0x{self.address:02X}) needs "
                    f"a status byte, got {self.status!r}"
                )
            return bytes((self.command,)) + self.data + bytes((self.status,))
        if self.status is not None:
            raise SickError(
                f"request telegram 0x{self.command:02X} (address 0x{self.address:02X} has no "
                "reply bit) cannot carry a status byte"
            )
        return bytes((self.command,)) + self.data

    def encode(self) -> bytes:
        payload = self.payload()
        if len(payload) > MAX_LEN:
            raise SickError(f"telegram LEN {len(payload)} exceeds the maximum of {MAX_LEN}")
        head = bytes((STX, self.address, len(payload) & 0xFF, len(payload) >> 8))
        body = head + payload
        crc = crc16(body)
        return body + bytes((crc & 0xFF, crc >> 8))


def min_len(address: int) -> int:
    """Smallest LEN for a telegram with this ADR: CMD, plus STATUS for a reply."""
    return 2 if address & REPLY_BIT else 1


def decode_telegram(frame: bytes | bytearray | memoryview) -> Telegram:
    """Decode exactly one complete telegram; every defect raises :class:`SickError`."""
    frame = bytes(frame)
    if len(frame) < HEADER_LEN + 1 + CRC_LEN:
        raise SickError(f"telegram too short: {len(frame)} bytes, at least 7 needed")
    if frame[0] != STX:
        raise SickError(f"bad start byte: expected STX 0x02, got 0x{frame[0]:02X}")
    address = frame[1]
    length = frame[2] | (frame[3] << 8)
    lo = min_len(address)
    if not lo <= length <= MAX_LEN:
        raise SickError(f"bad LEN at offset 2: {length}, expected {lo}..{MAX_LEN}")
    if len(frame) != HEADER_LEN + length + CRC_LEN:
        raise SickError(
            f"length mismatch: LEN {length} means {HEADER_LEN + length + CRC_LEN} bytes, "
            f"got {len(frame)}"
        )
    want = crc16(frame[:-2])
    got = frame[-2] | (frame[-1] << 8)
    if want != got:
        raise SickError(
            f"CRC error in telegram 0x{frame[4]:02X}: expected 0x{want:04X}, got 0x{got:04X}"
        )
    return _from_payload(address, frame[4:-2])


def _from_payload(address: int, payload: bytes) -> Telegram:
    if address & REPLY_BIT:
        return Telegram(payload[0], payload[1:-1], payload[-1], address)
    return Telegram(payload[0], payload[1:], None, address)
