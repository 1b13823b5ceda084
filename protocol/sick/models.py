"""What differs between an LMS2xx and a PLS on the wire (reference section 6.4).

A driver picks one and takes the serial framing, password and scan format from it::

    model = PLS
    serial.Serial(port, 9600, bytesize=8, parity=model.parity, stopbits=1)   # 8E1
    port.write(install_mode(model.password).encode())
    ranges = Scan.from_telegram(tg).ranges_m(model.scan_format)
"""

from __future__ import annotations

from dataclasses import dataclass

from .commands import LMS_PASSWORD, PLS_PASSWORD
from .scan import LMS_8M_FORMAT, PLS_FORMAT, RangeUnit, ScanFormat


@dataclass(frozen=True, slots=True)
class SensorModel:
    """Per-model protocol facts. ``parity`` uses pyserial's letters ("N" none, "E" even)."""

    name: str
    parity: str
    password: bytes
    scan_format: ScanFormat
    #: The PLS always reports cm; an LMS reports its configured unit (read the count word).
    fixed_units: RangeUnit | None
    #: Type query 0x3A, variant 0x3B and configuration 0x74/0x77 are answered.
    has_type_variant_config: bool
    #: Player enters installation mode before a baud change on a PLS.
    baud_change_needs_install_mode: bool
    max_range_m: float
    bytesize: int = 8
    stopbits: int = 1
    power_up_baud: int = 9600
    bauds: tuple[int, ...] = (9600, 19200, 38400, 500000)


LMS2XX = SensorModel(
    name="LMS2xx",
    parity="N",
    password=LMS_PASSWORD,
    scan_format=LMS_8M_FORMAT,
    fixed_units=None,
    has_type_variant_config=True,
    baud_change_needs_install_mode=False,
    max_range_m=81.9,
)
PLS = SensorModel(
    name="PLS",
    parity="E",
    password=PLS_PASSWORD,
    scan_format=PLS_FORMAT,
    fixed_units=RangeUnit.CM,
    has_type_variant_config=False,
    baud_change_needs_install_mode=True,
    max_range_m=50.0,
)
MODELS: dict[str, SensorModel] = {"LMS": LMS2XX, "PLS": PLS}
