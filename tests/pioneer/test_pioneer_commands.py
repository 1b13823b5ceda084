"""Pioneer client commands: numbers, validation, special encodings, SI conversion (section 3)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hsoc.protocol.commands import Cmd
from hsoc.protocol.pioneer import (
    ARG_KIND,
    Command,
    PioneerCmd,
    PioneerError,
    command,
    command_from_si,
    command_to_si,
    digout,
    hostbaud,
    join_high_low,
    seto,
    sim_set_pose,
    split_high_low,
    units_for,
    validate_command,
    vel2,
)

P3 = units_for("p3dx")
P1 = units_for("psos1m")


def test_numbers_match_the_reference_table() -> None:
    expected = {
        "PULSE": 0, "OPEN": 1, "CLOSE": 2, "POLLING": 3, "ENABLE": 4, "SETA": 5, "SETV": 6,
        "SETO": 7, "MOVE": 8, "ROTATE": 9, "SETRV": 10, "VEL": 11, "HEAD": 12, "DHEAD": 13,
        "SAY": 15, "JOYINFO": 17, "CONFIG": 18, "ENCODER": 19, "SETRVDIR": 20, "RVEL": 21,
        "DCHEAD": 22, "SETRA": 23, "SONAR": 28, "STOP": 29, "DIGOUT": 30, "VEL2": 32,
        "GRIPPER": 33, "ADSEL": 35, "GRIPPERVAL": 36, "GRIPREQUEST": 37, "IOREQUEST": 40,
        "PTUPOS": 41, "TTY2": 42, "GETAUX": 43, "BUMPSTALL": 44, "TCM2": 45, "JOYDRIVE": 47,
        "SONARCYCLE": 48, "HOSTBAUD": 50, "AUX1BAUD": 51, "AUX2BAUD": 52, "AUX3BAUD": 53,
        "E_STOP": 55, "E_STALL": 56, "GYRO": 58, "BATTERYINFO": 62, "STEP": 64, "ROTKP": 82,
        "TRANSKI": 87, "SIM_SET_POSE": 224, "SIM_RESET": 225, "SIM_LRF_ENABLE": 230,
        "SYNC0": 0, "SYNC1": 1, "SYNC2": 2,
    }  # fmt: skip
    for name, number in expected.items():
        assert PioneerCmd[name] == number
    assert set(ARG_KIND) == set(PioneerCmd)


def test_zenoh_command_numbers_are_pioneer_numbers() -> None:
    for c in Cmd:
        if c in (Cmd.SIM_STEP, Cmd.SIM_LOAD_WORLD, Cmd.GOAL, Cmd.SIM_CONFIGURE):
            continue
        assert PioneerCmd[c.name] == c.value
    assert PioneerCmd.STEP == Cmd.SIM_STEP


def test_names() -> None:
    assert Command(0).name == "PULSE"
    assert Command(11).name == "VEL"
    assert Command(199).name == "CMD199"


@settings(max_examples=300)
@given(st.integers(-128, 127), st.integers(-128, 127), st.sampled_from(["aria", "player"]))
def test_vel2_round_trip_in_both_styles(left: int, right: int, style: str) -> None:
    cmd = vel2(left, right, style=style)
    assert cmd.high_low() == (left, right)
    validate_command(cmd)


def test_high_low_helpers() -> None:
    assert join_high_low(-1, 1) == -255
    assert join_high_low(-1, 1, style="player") == 0xFF01
    assert split_high_low(-255) == split_high_low(0xFF01) == (-1, 1)
    assert digout(0xF0, 0x30).high_low(signed=False) == (0xF0, 0x30)
    with pytest.raises(PioneerError, match="out of range"):
        vel2(128, 0)
    with pytest.raises(PioneerError, match="style"):
        join_high_low(0, 0, style="x")


def test_seto_and_sim_set_pose() -> None:
    assert seto().pose() is None
    assert seto((100, -200, -90)).pose() == (100, -200, -90)
    assert seto((100, -200, -90)).data == b"\x3b\x64\x00\x38\xff\xa6\xff"
    p = sim_set_pose(5090, -3580, 359)
    assert p.data[0] == 0 and len(p.data) == 13  # ARIA: uByteToBuf(0) + 3 x byte4ToBuf
    assert p.pose() == (5090, -3580, 359)
    with pytest.raises(PioneerError, match="int16"):
        seto((40000, 0, 0))
    with pytest.raises(PioneerError, match="expected 13 data bytes"):
        Command(PioneerCmd.SIM_SET_POSE, b"\x00\x01").pose()


@pytest.mark.parametrize(
    ("cmd", "message"),
    [
        (Command(PioneerCmd.STOP, b"\x3b\x01\x00"), "takes no argument"),
        (Command(PioneerCmd.VEL), "expected an integer argument, got none"),
        (command(PioneerCmd.VEL, b"abc"), "expected one integer argument"),
        (command(PioneerCmd.ENABLE, -1), "non-negative"),
        (command(PioneerCmd.POLLING, 3), "expected one string argument"),
        (Command(PioneerCmd.VEL, b"\x99\x00\x00"), "unknown argument type 0x99"),
        (Command(PioneerCmd.SETO, b"\x3b\x01"), "expected 7 data bytes"),
    ],
)
def test_validate_command_rejects(cmd: Command, message: str) -> None:
    with pytest.raises(PioneerError, match=message):
        validate_command(cmd)


def test_validate_command_accepts_both_open_forms_and_unknown_numbers() -> None:
    for cmd in (Command(1), command(1, 1), Command(2), command(2, 1), command(18, 1), Command(18)):
        validate_command(cmd)
    validate_command(Command(199, b"\xff\xff"))  # unknown command: not ours to judge


def test_hostbaud() -> None:
    assert hostbaud(38400).int_arg() == 2
    with pytest.raises(PioneerError, match="unsupported baud"):
        hostbaud(4800)


def test_command_from_si() -> None:
    assert command_from_si(Cmd.VEL, 0.25, P3) == command(PioneerCmd.VEL, 250)
    assert command_from_si(Cmd.MOVE, -1.5, P3).int_arg() == -1500
    assert command_from_si(Cmd.RVEL, math.radians(-10), P3).int_arg() == -10
    assert command_from_si(Cmd.DHEAD, math.radians(-12), P3).int_arg() == -12
    assert command_from_si(Cmd.HEAD, math.radians(-90), P3).int_arg() == 270
    assert command_from_si(Cmd.SETA, -0.3, P3).int_arg() == -300
    assert command_from_si(Cmd.ENABLE, 1, P3) == command(PioneerCmd.ENABLE, 1)
    assert command_from_si(Cmd.OPEN, None, P3) == Command(PioneerCmd.OPEN)
    assert command_from_si(Cmd.SETO, None, P3) == Command(PioneerCmd.SETO)
    assert command_from_si(Cmd.STOP, None, P3).encode() == bytes.fromhex("FA FB 03 1D 00 1D")
    # VEL2 in Vel2Divisor units: 20 mm/s on a P2/P3, 4 mm/s on a Pioneer 1
    assert command_from_si(Cmd.VEL2, (-0.1, 0.2), P3).high_low() == (-5, 10)
    assert command_from_si(Cmd.VEL2, (-0.1, 0.2), P1).high_low() == (-25, 50)
    pose = command_from_si(Cmd.SIM_SET_POSE, (1.0, -2.0, math.pi / 2), P3)
    assert pose.pose() == (1000, -2000, 90)
    with pytest.raises(PioneerError, match="no Pioneer equivalent"):
        command_from_si(Cmd.GOAL, (1.0, 2.0), P3)
    with pytest.raises(PioneerError, match="finite"):
        command_from_si(Cmd.VEL, float("nan"), P3)


def test_command_to_si() -> None:
    assert command_to_si(command(PioneerCmd.VEL, -200), P3) == -0.2
    assert command_to_si(command(PioneerCmd.DHEAD, 90), P3) == pytest.approx(math.pi / 2)
    assert command_to_si(vel2(-5, 10), P3) == (-0.1, 0.2)
    assert command_to_si(Command(PioneerCmd.PULSE), P3) is None
    assert command_to_si(Command(PioneerCmd.OPEN), P3) is None
    assert command_to_si(command(PioneerCmd.OPEN, 1), P3) == 1
    assert command_to_si(seto((1000, 0, 180)), P3) == (1.0, 0.0, pytest.approx(math.pi))
    assert command_to_si(command(PioneerCmd.TTY2, "hello"), P3) == "hello"


@settings(max_examples=200)
@given(st.floats(-30.0, 30.0))
def test_si_round_trip_within_one_unit(v: float) -> None:
    back = command_to_si(command_from_si(Cmd.VEL, v, P3), P3)
    assert isinstance(back, float)
    assert abs(back - v) <= 0.0005 + 1e-12
