"""The 0xB0 scan reply (reference sections 6.3, 6.4): count word, values, units, geometry."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hsoc.protocol.sick import (
    LMS2XX,
    LMS_8M_FORMAT,
    LMS_32M_FORMAT,
    PLS,
    PLS_FORMAT,
    RangeUnit,
    Scan,
    SickError,
    Telegram,
    decode_telegram,
    scan_geometry,
)


def scan_frame(values: list[int], count_word: int, extra: bytes = b"") -> bytes:
    data = struct.pack("<H", count_word) + struct.pack(f"<{len(values)}H", *values) + extra
    return Telegram.reply(0xB0, data).encode()


def test_lengths_of_the_two_standard_scans() -> None:
    for n, length, total in ((181, 0x016E, 372), (361, 0x02D6, 732)):
        frame = Scan((0,) * n).encode()
        assert len(frame) == total
        assert frame[2] | (frame[3] << 8) == length


def test_count_word_fields() -> None:
    values = [100, 200, 300]
    for word_units, unit in ((0b00, RangeUnit.CM), (0b01, RangeUnit.MM), (0b10, RangeUnit.DM)):
        word = 3 | (2 << 11) | (word_units << 14)
        scan = Scan.from_telegram(decode_telegram(scan_frame(values, word)))
        assert scan.values == tuple(values)
        assert scan.units == unit
        assert scan.partial_index == 2
        assert scan.count_word == word
        assert scan.realtime_index is None
    with pytest.raises(SickError, match="reserved"):
        Scan.from_telegram(decode_telegram(scan_frame(values, 3 | (3 << 14))))


def test_realtime_index_and_length_check() -> None:
    scan = Scan.from_telegram(decode_telegram(scan_frame([1, 2], 2 | (1 << 14), b"\x07")))
    assert scan.realtime_index == 7
    assert Scan.from_telegram(decode_telegram(scan.encode())) == scan
    with pytest.raises(SickError, match="count word says 3 values"):
        Scan.from_telegram(decode_telegram(scan_frame([1, 2], 3)))


def test_ranges_in_metres_for_each_unit() -> None:
    values = [1234, 0x1FFF, 0]
    assert Scan(tuple(values), RangeUnit.MM).ranges_m() == pytest.approx([1.234, 8.191, 0])
    assert Scan(tuple(values), RangeUnit.CM).ranges_m() == pytest.approx([12.34, 81.91, 0])
    assert Scan(tuple(values), RangeUnit.DM).ranges_m() == pytest.approx([123.4, 819.1, 0])


def test_pls_values_cm_13_bits_and_flags() -> None:
    # PLS: (HiB & 0x1F) * 256 + LoB cm; bit13 dazzle, bit14 warning field, bit15 protective
    raw = [500 | (1 << 13), 500 | (1 << 14), 500 | (1 << 15), 5000]
    scan = Scan(tuple(raw), RangeUnit.CM)
    assert PLS.scan_format is PLS_FORMAT and PLS.fixed_units == RangeUnit.CM
    assert scan.ranges_m(PLS_FORMAT) == pytest.approx([5.0, 5.0, 5.0, 50.0])
    assert scan.flag("dazzle", PLS_FORMAT).tolist() == [True, False, False, False]
    assert scan.flag("warning_field", PLS_FORMAT).tolist() == [False, True, False, False]
    assert scan.flag("protective_field", PLS_FORMAT).tolist() == [False, False, True, False]
    assert scan.flags(PLS_FORMAT).tolist() == [1, 2, 4, 0]
    # the LMS default format names the same bits field A / field B / dazzle
    assert scan.flag("dazzle", LMS_8M_FORMAT).tolist() == [False, False, True, False]
    # ARIA's 32 m mode keeps 15 distance bits
    assert Scan((0x7FFF | 0x8000,), RangeUnit.MM).ranges_m(LMS_32M_FORMAT)[0] == pytest.approx(
        32.767
    )
    with pytest.raises(SickError, match="no flag 'nope'"):
        scan.flag("nope", PLS_FORMAT)


def test_model_facts() -> None:
    assert (PLS.parity, LMS2XX.parity) == ("E", "N")  # 8E1 vs 8N1
    assert PLS.password == b"SICK_PLS" and LMS2XX.password == b"SICK_LMS"
    assert not PLS.has_type_variant_config and LMS2XX.has_type_variant_config
    assert PLS.baud_change_needs_install_mode
    assert PLS.power_up_baud == LMS2XX.power_up_baud == 9600


def test_angles_value_0_at_minus_90() -> None:
    for n, res in ((181, 1.0), (361, 0.5)):
        a = Scan((0,) * n).angles_rad()
        assert a.shape == (n,)
        assert a[0] == pytest.approx(-math.pi / 2)
        assert a[-1] == pytest.approx(math.pi / 2)
        assert a[(n - 1) // 2] == pytest.approx(0.0)
        assert np.diff(a) == pytest.approx(np.full(n - 1, math.radians(res)))
    assert scan_geometry(401) == (100.0, 0.25)
    assert Scan((0,) * 101).angles_rad()[0] == pytest.approx(math.radians(-50))
    with pytest.raises(SickError, match="no standard scan geometry has 7 values"):
        Scan((0,) * 7).angles_rad()
    assert Scan((0,) * 7).angles_rad(fov_deg=60)[0] == pytest.approx(math.radians(-30))


def test_from_ranges() -> None:
    r = np.array([0.0, 1.2344, 1.2346, 9.0, np.inf, np.nan, -1.0])
    scan = Scan.from_ranges(r, units=RangeUnit.MM)
    assert scan.values == (0, 1234, 1235, 0x1FFF, 0x1FFF, 0, 0)  # clipped to 13 bits
    flagged = Scan.from_ranges([5.0, 5.0], units=RangeUnit.CM, fmt=PLS_FORMAT, flags=[1, 4])
    assert flagged.values == (500 | 1 << 13, 500 | 4 << 13)
    with pytest.raises(SickError, match="fit in 3 bits"):
        Scan.from_ranges([1.0], fmt=PLS_FORMAT, flags=[8])


@settings(max_examples=100)
@given(
    st.lists(st.integers(0, 0xFFFF), max_size=401),
    st.sampled_from(list(RangeUnit)),
    st.integers(0, 3),
    st.one_of(st.none(), st.integers(0, 255)),
    st.integers(0, 255),
)
def test_round_trip(
    values: list[int], units: RangeUnit, partial: int, rt: int | None, status: int
) -> None:
    scan = Scan(tuple(values), units, partial, 0, rt, status)
    assert Scan.from_telegram(decode_telegram(scan.encode())) == scan


@settings(max_examples=300)
@given(st.binary(max_size=60), st.integers(0, 255))
def test_decode_raises_only_its_own_error(data: bytes, status: int) -> None:
    try:
        Scan.from_telegram(Telegram.reply(0xB0, data, status=status))
    except SickError:
        pass
