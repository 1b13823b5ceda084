"""The Pioneer firmware emulator as a pure state machine: bytes in, bytes and SI commands out.

Each test drives a real Simulator one cycle at a time through :class:`SimRig.step` with a fake
clock for the watchdog; frames are the reference's bytes (PIONEER-SICK-PROTOCOL.md 1.2).
"""

from __future__ import annotations

import math
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hsoc.protocol import Cmd, Command
from hsoc.protocol.pioneer import (
    ConfigPacket,
    Direction,
    PioneerStream,
    RobotIdentity,
    SimLaserPacket,
    SyncEcho,
    close,
    config_request,
    dhead,
    e_stop,
    enable,
    encode_packet,
    head,
    open_,
    polling,
    pulse,
    rvel,
    seto,
    sim_reset,
    sim_set_pose,
    sonar,
    stop,
    sync_request,
    units_for,
    vel,
    vel2,
)
from hsoc.protocol.pioneer import Sip as PSip
from hsoc.server.emu import PioneerFirmware, SimRig
from hsoc.server.sim import Simulator, load_world

SYNC0 = bytes.fromhex("FAFB03000000")
SYNC1 = bytes.fromhex("FAFB03010001")
SYNC2 = bytes.fromhex("FAFB03020002")
OPEN_ARIA = bytes.fromhex("FAFB06013B0100023B")
CLOSE_ARIA = bytes.fromhex("FAFB06023B0100033B")
ENABLE_1 = bytes.fromhex("FAFB06043B0100053B")


class Bench:
    """A simulator, the firmware on it, and a client-side parser of what the firmware sends."""

    def __init__(self, subclass: str = "p3dx", ranger: str = "laser", **kw: object) -> None:
        self.now = 0.0
        self.sim = Simulator(load_world("open"), ranger=ranger)
        self.rig = SimRig(self.sim)
        self.sent: list[Command] = []
        self.fw = PioneerFirmware(
            self._sink,
            subclass=subclass,
            clock=lambda: self.now,
            **kw,  # type: ignore[arg-type]
        )
        self.units = units_for(subclass)
        self.client = PioneerStream(Direction.FROM_SERVER)
        self.out: list[object] = []

    def _sink(self, c: Command) -> None:
        self.sent.append(c)
        self.rig.submit(c)

    def send(self, *frames: bytes) -> list[object]:
        got: list[object] = []
        for f in frames:
            got += self.client.feed(self.fw.receive(f))
        return got

    def cycle(self, n: int = 1) -> list[PSip]:
        sips: list[PSip] = []
        for _ in range(n):
            out = self.rig.step()
            self.now += self.sim.cycle
            for item in self.client.feed(self.fw.on_step(out)):
                self.out.append(item)
                if isinstance(item, PSip):
                    sips.append(item)
        return sips

    def open(self, enable_motors: bool = True) -> None:
        self.send(SYNC0, SYNC1, SYNC2, OPEN_ARIA)
        if enable_motors:
            self.send(ENABLE_1)
        self.cycle()

    def cmds(self) -> list[Cmd]:
        return [c.cmd for c in self.sent]


def test_sync_replies_are_the_reference_bytes() -> None:
    b = Bench(subclass="psos1m", name="MyRobot")
    assert b.fw.receive(SYNC0) == SYNC0
    assert b.fw.receive(SYNC1) == SYNC1
    # reference 1.2: SYNC2 reply FA FB 1A 02 'MyRobot\0' 'Pioneer\0' 'psos1m\0' EC 1B
    want = bytes.fromhex("FAFB1A02") + b"MyRobot\0Pioneer\0psos1m\0" + bytes.fromhex("EC1B")
    assert b.fw.receive(SYNC2) == want
    assert b.fw.synced


def test_identity_is_configurable_and_long_names_are_refused() -> None:
    b = Bench(subclass="pion1m", name="sim1")
    got = b.send(SYNC0, SYNC1, SYNC2)
    assert got == [SyncEcho(0), SyncEcho(1), RobotIdentity("sim1", "Pioneer", "pion1m")]
    with pytest.raises(Exception, match="20"):
        PioneerFirmware(lambda c: None, name="x" * 21)


def test_before_sync2_only_sync_steps_count() -> None:
    b = Bench()
    assert b.fw.receive(vel(200).encode()) == b""  # a command before the handshake: deaf
    assert b.fw.receive(OPEN_ARIA) == b""  # ARIA's "OPEN 1" is not SYNC1 (it has an argument)
    assert b.fw.receive(SYNC1) == SYNC1  # the server adopts the client's step (AMRISim)
    assert b.sent == []
    assert b.cycle(3) == []  # no SIPs before OPEN


def test_after_sync2_ids_0_1_2_are_pulse_open_close() -> None:
    b = Bench()
    b.send(SYNC0, SYNC1, SYNC2)
    assert b.fw.receive(SYNC0) == b""  # PULSE now: no echo
    assert b.cycle(2) == []
    assert b.fw.receive(SYNC1) == b""  # OPEN (no argument, as Player/ROS p2os send it)
    assert len(b.cycle(3)) == 3  # one SIP per cycle
    assert b.fw.receive(SYNC2) == b""  # CLOSE
    assert b.cmds()[-2:] == [Cmd.STOP, Cmd.CLOSE]
    assert b.cycle(2) == []
    assert b.fw.receive(SYNC0) == SYNC0  # waiting for SYNC0 again


@pytest.mark.parametrize("frame", [CLOSE_ARIA, close().encode()], ids=["CLOSE 1", "CLOSE"])
def test_close_with_or_without_argument_ends_the_session(frame: bytes) -> None:
    b = Bench()
    b.open()
    b.fw.receive(frame)
    assert not b.fw.is_open and not b.fw.synced
    assert b.cmds()[-2:] == [Cmd.STOP, Cmd.CLOSE]


def test_open_forwards_open_and_p2os_motors_come_up_disabled() -> None:
    b = Bench()
    b.open(enable_motors=False)
    assert [(c.cmd, c.arg) for c in b.sent] == [(Cmd.OPEN, None), (Cmd.ENABLE, 0)]
    assert all(c.client == "pioneer" for c in b.sent)
    b.send(vel(300).encode())
    sips = b.cycle(5)
    assert not sips[-1].motors_enabled and sips[-1].ptype == 0x32
    assert sips[-1].xpos == 0  # VEL is ignored while the motors are off
    b.send(ENABLE_1, vel(300).encode())
    assert b.cycle(5)[-1].ptype == 0x33


def test_sip_reports_odometry_from_zero_at_open_in_robot_units() -> None:
    b = Bench()
    b.open()
    first = b.cycle()[0]
    assert (first.xpos, first.ypos, first.thpos, first.ptype) == (0, 0, 0, 0x32)
    b.send(bytes.fromhex("FAFB060B3BFA00053B"))  # VEL 250 (reference vector)
    sips = b.cycle(10)
    si = sips[-1].to_si(b.units)
    assert sips[-1].ptype == 0x33 and sips[-1].lvel == sips[-1].rvel == 250
    assert si.x == pytest.approx(0.25, abs=0.002) and si.y == pytest.approx(0.0, abs=1e-3)
    assert sips[-1].battery == 130 and sips[-1].battery_x10 == 130  # 13.0 V
    # the simulator's own odometry is unchanged: the firmware frame is its own
    sim_odo = b.sim.odometry
    assert sim_odo[0] != pytest.approx(si.x)


def test_rvel_dhead_head_turn_the_robot() -> None:
    b = Bench()
    b.open()
    b.send(bytes.fromhex("FAFB06153B0A001F3B"))  # RVEL 10
    sips = b.cycle(10)
    assert sips[-1].rotvel == 100  # 0.1 deg/s units
    assert math.degrees(sips[-1].to_si(b.units).th) == pytest.approx(10.0, abs=0.5)
    b.send(dhead(80).encode())
    sips = b.cycle(10)
    assert math.degrees(sips[-1].to_si(b.units).th) == pytest.approx(90.0, abs=0.5)
    assert math.degrees(b.units.angle_rad(sips[-1].control)) == pytest.approx(90.0, abs=0.5)
    b.send(head(-45).encode())  # absolute, in the firmware's frame
    sips = b.cycle(15)
    assert math.degrees(sips[-1].to_si(b.units).th) == pytest.approx(-45.0, abs=0.5)


def test_head_uses_the_firmware_frame_after_seto_with_a_pose() -> None:
    b = Bench()
    b.open()
    b.send(seto((1000, -500, 90)).encode())  # MobileSim's SETO x, y, th
    si = b.cycle()[0].to_si(b.units)
    assert (si.x, si.y) == (pytest.approx(1.0, abs=1e-3), pytest.approx(-0.5, abs=1e-3))
    assert math.degrees(si.th) == pytest.approx(90.0, abs=0.1)
    b.send(head(0).encode())
    si = b.cycle(10)[-1].to_si(b.units)
    assert math.degrees(si.th) == pytest.approx(0.0, abs=0.5)
    b.send(vel(300).encode())
    b.cycle(5)
    b.send(seto().encode())  # plain SETO: back to 0, 0, 0
    si = b.cycle()[0].to_si(b.units)
    assert abs(si.x) < 0.05 and abs(si.y) < 0.05 and abs(si.th) < 1e-6


def test_vel2_becomes_vel_and_rvel() -> None:
    b = Bench()
    b.open()
    b.send(vel2(10, 10).encode())  # 10 x 20 mm/s on each wheel
    assert [(c.cmd, c.arg) for c in b.sent[-2:]] == [(Cmd.VEL, 0.2), (Cmd.RVEL, 0.0)]
    b.send(vel2(-1, 1).encode())  # ARIA's form of left -1, right +1 (FA FB 06 20 1B FF 00 ...)
    assert b.sent[-1].cmd == Cmd.RVEL and b.sent[-1].arg == pytest.approx(20 * 0.0056)


def test_stop_and_e_stop() -> None:
    b = Bench()
    b.open()
    b.send(vel(400).encode())
    assert b.cycle(3)[-1].ptype == 0x33
    b.send(stop().encode())
    assert b.cycle(2)[-1].ptype == 0x32
    b.send(vel(400).encode())
    b.cycle(3)
    b.send(bytes.fromhex("FAFB03370037"))  # E_STOP
    assert b.sent[-1].cmd == Cmd.E_STOP
    b.send(vel(400).encode())  # ignored until the motors are enabled again
    sip = b.cycle(3)[-1]
    assert sip.ptype == 0x32 and not sip.motors_enabled
    b.send(enable().encode(), vel(400).encode())
    assert b.cycle(3)[-1].ptype == 0x33


def test_config_packet_describes_the_robot() -> None:
    b = Bench()
    b.send(SYNC0, SYNC1, SYNC2)
    got = b.send(config_request().encode())  # answered even before OPEN (ARIA asks at once)
    assert len(got) == 1 and isinstance(got[0], ConfigPacket)
    cfg = got[0]
    assert (cfg.robot_type, cfg.subtype, cfg.name) == ("Pioneer", "p3dx", "hsoc")
    assert (cfg.watchdog, cfg.sip_cycle, cfg.reset_baud) == (2000, 100, 0)
    b.send(OPEN_ARIA, bytes.fromhex("FAFB06063B98089E43"))  # SETV 2200
    assert b.send(config_request().encode())[0].trans_vel_max == 2200  # type: ignore[attr-defined]


def test_sim_set_pose_and_sim_reset() -> None:
    b = Bench()
    b.open()
    b.send(sim_set_pose(5000, 4000, 90).encode())
    b.cycle()
    assert b.sim.pose[:2] == pytest.approx((5.0, 4.0)) and b.sim.pose[2] == pytest.approx(
        math.pi / 2
    )
    b.send(vel(300).encode())
    b.cycle(5)
    b.send(sim_reset().encode())
    si = b.cycle()[0].to_si(b.units)
    assert b.sim.pose == pytest.approx(load_world("open").robot_start)
    assert (si.x, si.y, si.th) == pytest.approx((0.0, 0.0, 0.0), abs=1e-3)  # AMRISim: odometry 0


def test_sonar_readings_from_the_simulated_sonars() -> None:
    b = Bench(subclass="pion1m", ranger="sonar")
    b.open()
    out = b.sim.observe()
    sip = b.cycle()[0]
    assert [n for n, _ in sip.sonars] == list(range(7))
    angles, ranges = out.scans[0].angles.tolist(), out.scans[0].ranges.tolist()
    for num, deg in enumerate((90.0, 30.0, 15.0, 0.0, -15.0, -30.0, -90.0)):
        k = min(range(len(angles)), key=lambda i: abs(angles[i] - math.radians(deg)))
        want = min(ranges[k], 5.0)
        assert sip.to_si(b.units).sonar[num] == pytest.approx(want, abs=0.001)
    b.send(polling([1, 4]).encode())  # sonar numbers are 1-based in POLLING
    assert [n for n, _ in b.cycle()[0].sonars] == [0, 3]
    b.send(sonar(False).encode())
    assert b.cycle()[0].sonars == ()


def test_sonar_from_the_laser_for_a_p3dx() -> None:
    b = Bench(subclass="p3dx", ranger="laser")
    b.open()
    sip = b.cycle()[0]
    assert [n for n, _ in sip.sonars] == list(range(8))
    assert sip.flags & 0x02  # sonar array 1 on
    assert all(0.0 < r <= 5.0 for r in sip.to_si(b.units).sonar.values())


def test_pioneer_1_units_and_psos_sip() -> None:
    b = Bench(subclass="pion1m")
    b.open(enable_motors=False)  # a Pioneer 1 has no ENABLE: motors are on
    assert Cmd.ENABLE not in b.cmds()
    b.send(vel(200).encode())
    last = b.cycle(10)[-1]
    assert last.rotvel is None and last.battery_x10 is None and last.digout == 0  # PSOS SIP
    assert last.xpos == round(200.0 / 0.05066)  # 0.2 m at 0.05066 mm per unit
    b.send(vel(0).encode(), dhead(90).encode())
    last = b.cycle(10)[-1]
    assert last.thpos == 256  # 90 deg of 1024 units per revolution


def test_stall_bits_follow_the_simulator() -> None:
    b = Bench(watchdog=0.0)
    b.open()
    b.send(head(180).encode())  # in the firmware frame: the world start faces 45 deg
    b.cycle(15)
    b.send(vel(600).encode())
    sips = b.cycle(40)
    assert sips[-1].left_stall and sips[-1].right_stall


def test_watchdog_stops_and_the_next_packet_resumes_the_setpoints() -> None:
    b = Bench()
    b.open()
    b.send(vel(300).encode(), rvel(5).encode())
    sips = b.cycle(19)  # 1.9 s of silence: still moving
    assert sips[-1].ptype == 0x33
    sips = b.cycle(3)  # past 2 s: stopped
    assert b.fw.stats.watchdog_trips == 1 and sips[-1].ptype == 0x32
    assert b.sent[-1].cmd == Cmd.STOP
    b.send(pulse().encode())  # any valid packet revives it with the last setpoints
    assert [(c.cmd, c.arg) for c in b.sent[-3:]] == [
        (Cmd.VEL, 0.3),
        (Cmd.RVEL, pytest.approx(math.radians(5))),
        (Cmd.PULSE, None),
    ]
    assert b.cycle(2)[-1].ptype == 0x33


def test_watchdog_off_and_heading_setpoint_resumed() -> None:
    b = Bench(watchdog=0.0)
    b.open()
    b.send(vel(300).encode())
    assert b.cycle(30)[-1].ptype == 0x33  # no watchdog: the zenoh server runs its own
    b2 = Bench()
    b2.open()
    b2.send(vel(100).encode(), dhead(60).encode())
    b2.cycle(25)
    b2.send(pulse().encode())
    assert [c.cmd for c in b2.sent[-3:]] == [
        Cmd.VEL,
        Cmd.HEAD,
        Cmd.PULSE,
    ]  # DHEAD resumes as the absolute heading it set


def test_disconnect_stops_and_releases() -> None:
    b = Bench()
    b.open()
    b.fw.disconnect()
    assert b.cmds()[-2:] == [Cmd.STOP, Cmd.CLOSE]
    assert b.fw.receive(SYNC0) == SYNC0


def test_sim_lrf_enable_sends_mobilesim_laser_packets() -> None:
    b = Bench()
    b.open()
    b.send(encode_packet(230, bytes.fromhex("3B010000")))  # SIM_LRF_ENABLE 1, laser 0
    b.cycle()
    laser = [p for p in b.out if isinstance(p, SimLaserPacket)]
    assert [p.first for p in laser] == [0, 90, 180, 270, 360]
    assert all(p.total == 361 for p in laser)
    ranges = [r for p in laser for r in p.ranges]
    scan = b.sim.observe().scans[0]
    assert ranges == [round(float(r) * 1000) for r in scan.ranges]


def test_malformed_input_is_counted_and_skipped() -> None:
    b = Bench()
    b.open()
    bad = bytearray(vel(300).encode())
    bad[-1] ^= 0xFF  # checksum error
    junk = bytes(random.Random(1).randrange(256) for _ in range(500))
    b.send(bytes(bad), junk, bytes.fromhex("FAFB06"))  # and a truncated header
    assert b.fw.idle() == b""  # the line went quiet: the half packet is dropped
    stats = b.fw.stream_stats()
    assert stats["checksum_errors"] >= 1 and stats["garbage_bytes"] > 0
    b.send(vel(300).encode())  # still listening
    assert b.cycle(3)[-1].ptype == 0x33


@settings(max_examples=60, deadline=None)
@given(st.binary(max_size=400), st.integers(min_value=1, max_value=64))
def test_random_bytes_never_raise(data: bytes, chunk: int) -> None:
    fw = PioneerFirmware(lambda c: None, watchdog=0.0)
    frames = SYNC0 + SYNC1 + SYNC2 + OPEN_ARIA + data + enable().encode() + e_stop().encode()
    for i in range(0, len(frames), chunk):
        fw.receive(frames[i : i + chunk])
    fw.idle()
    assert fw.stats.packets >= 1


def test_ids_before_sync_are_sync_steps_even_mid_stream() -> None:
    b = Bench()
    got = b.send(SYNC0 + SYNC1 + b"\x00\x13" + SYNC2 + open_().encode())
    assert got[:3] == [SyncEcho(0), SyncEcho(1), RobotIdentity("hsoc", "Pioneer", "p3dx")]
    assert b.fw.is_open
    assert sync_request(0).encode() == SYNC0
