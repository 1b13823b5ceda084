"""CONFIGpac, type 0x20: the robot's FLASH settings, the reply to ``CONFIG 1`` (section 4.3).

Field order is ARIA's ``ArRobotConfigPacketReader`` (and AMRISim's writer). Old firmware sends
fewer fields; as in ARIA, reading past the end yields 0 (strings ""), except
HighTemperatureShutdown, which ARIA sets to -128 when absent::

    cfg = ConfigPacket.decode(pkt)          # never fails on short data
    cfg.watchdog, cfg.sip_cycle             # ms
    frame = ConfigPacket(robot_type="Pioneer", subtype="p3dx", name="sim").encode()
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, fields

from .errors import PioneerError
from .packets import RawPacket, cstr, encode_packet, read_cstr

CONFIG_PACKET = 0x20

#: (field, code) in wire order; "s" = NUL-terminated string, else a little-endian struct code.
CONFIG_FIELDS: tuple[tuple[str, str], ...] = (
    ("robot_type", "s"),
    ("subtype", "s"),
    ("serial_number", "s"),
    ("reserved", "B"),  # ARIA reads and ignores this byte
    ("rot_vel_top", "H"),
    ("trans_vel_top", "H"),
    ("rot_acc_top", "H"),
    ("trans_acc_top", "H"),
    ("pwm_max", "H"),
    ("name", "s"),
    ("sip_cycle", "B"),
    ("host_baud", "B"),
    ("aux1_baud", "B"),
    ("has_gripper", "H"),
    ("front_sonar", "H"),
    ("rear_sonar", "B"),
    ("low_battery", "H"),
    ("rev_count", "H"),
    ("watchdog", "H"),
    ("normal_mpacs", "B"),
    ("stall_val", "H"),
    ("stall_count", "H"),
    ("joy_vel", "H"),
    ("joy_rot_vel", "H"),
    ("rot_vel_max", "H"),
    ("trans_vel_max", "H"),
    ("rot_accel", "H"),
    ("rot_decel", "H"),
    ("rot_kp", "H"),
    ("rot_kv", "H"),
    ("rot_ki", "H"),
    ("trans_accel", "H"),
    ("trans_decel", "H"),
    ("trans_kp", "H"),
    ("trans_kv", "H"),
    ("trans_ki", "H"),
    ("front_bumps", "B"),
    ("rear_bumps", "B"),
    ("has_charger", "B"),
    ("sonar_cycle", "B"),
    ("reset_baud", "B"),
    ("gyro_type", "B"),
    ("drift_factor", "h"),
    ("aux2_baud", "B"),
    ("aux3_baud", "B"),
    ("ticks_mm", "H"),
    ("shutdown_voltage", "H"),
    ("firmware_version", "s"),
    ("gyro_cw", "H"),
    ("gyro_ccw", "H"),
    ("kinematics_delay", "B"),
    ("lat_vel_top", "H"),
    ("lat_acc_top", "H"),
    ("lat_vel_max", "H"),
    ("lat_accel", "H"),
    ("lat_decel", "H"),
    ("powerbot_charge_threshold", "H"),
    ("pdb_port", "B"),
    ("gyro_rate_limit", "H"),
    ("high_temp_shutdown", "b"),
    ("power_bits", "H"),
    ("battery_type", "B"),
    ("soc_low", "H"),
    ("soc_shutdown", "H"),
    ("bootloader_version", "s"),
    ("config_flags", "I"),
    ("gyro_fw_version", "h"),
)
_RANGE = {"B": (0, 0xFF), "b": (-0x80, 0x7F), "H": (0, 0xFFFF), "h": (-0x8000, 0x7FFF)}
_RANGE["I"] = (0, 0xFFFFFFFF)
#: ARIA's value for a CONFIGpac without HighTemperatureShutdown.
HIGH_TEMP_ABSENT = -128
#: ResetBaud == 2: the robot can switch its host baud (ARIA then sends HOSTBAUD).
RESET_BAUD_CAN_AUTOBAUD = 2


@dataclass(frozen=True, slots=True)
class ConfigPacket:
    """CONFIGpac fields in robot units (velocities mm/s, deg/s; times ms; voltages 0.1 V)."""

    robot_type: str = ""
    subtype: str = ""
    serial_number: str = ""
    reserved: int = 0
    rot_vel_top: int = 0
    trans_vel_top: int = 0
    rot_acc_top: int = 0
    trans_acc_top: int = 0
    pwm_max: int = 0
    name: str = ""
    sip_cycle: int = 0
    host_baud: int = 0
    aux1_baud: int = 0
    has_gripper: int = 0
    front_sonar: int = 0
    rear_sonar: int = 0
    low_battery: int = 0
    rev_count: int = 0
    watchdog: int = 0
    normal_mpacs: int = 0
    stall_val: int = 0
    stall_count: int = 0
    joy_vel: int = 0
    joy_rot_vel: int = 0
    rot_vel_max: int = 0
    trans_vel_max: int = 0
    rot_accel: int = 0
    rot_decel: int = 0
    rot_kp: int = 0
    rot_kv: int = 0
    rot_ki: int = 0
    trans_accel: int = 0
    trans_decel: int = 0
    trans_kp: int = 0
    trans_kv: int = 0
    trans_ki: int = 0
    front_bumps: int = 0
    rear_bumps: int = 0
    has_charger: int = 0
    sonar_cycle: int = 0
    reset_baud: int = 0
    gyro_type: int = 0
    drift_factor: int = 0
    aux2_baud: int = 0
    aux3_baud: int = 0
    ticks_mm: int = 0
    shutdown_voltage: int = 0
    firmware_version: str = ""
    gyro_cw: int = 0
    gyro_ccw: int = 0
    kinematics_delay: int = 0
    lat_vel_top: int = 0
    lat_acc_top: int = 0
    lat_vel_max: int = 0
    lat_accel: int = 0
    lat_decel: int = 0
    powerbot_charge_threshold: int = 0
    pdb_port: int = 0
    gyro_rate_limit: int = 0
    high_temp_shutdown: int = 0
    power_bits: int = 0
    battery_type: int = 0
    soc_low: int = 0
    soc_shutdown: int = 0
    bootloader_version: str = ""
    config_flags: int = 0
    gyro_fw_version: int = 0

    @property
    def watchdog_s(self) -> float:
        return self.watchdog / 1000.0

    @property
    def sip_cycle_s(self) -> float:
        return self.sip_cycle / 1000.0

    @property
    def can_autobaud(self) -> bool:
        return self.reset_baud == RESET_BAUD_CAN_AUTOBAUD

    def data(self) -> bytes:
        out = bytearray()
        for name, code in CONFIG_FIELDS:
            value = getattr(self, name)
            if code == "s":
                out += cstr(value, f"CONFIGpac {name}")
                continue
            lo, hi = _RANGE[code]
            if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
                raise PioneerError(f"CONFIGpac field {name}={value!r} out of range: {lo}..{hi}")
            out += struct.pack("<" + code, value)
        return bytes(out)

    def encode(self) -> bytes:
        return encode_packet(CONFIG_PACKET, self.data())

    @classmethod
    def decode(cls, pkt: RawPacket) -> ConfigPacket:
        """Lenient as ARIA: missing fields are 0 / "" (HighTemperatureShutdown -128)."""
        if pkt.ptype != CONFIG_PACKET:
            raise PioneerError(f"not a CONFIGpac: packet type 0x{pkt.ptype:02X}, expected 0x20")
        d = pkt.data
        off = 0
        values: dict[str, str | int] = {}
        for name, code in CONFIG_FIELDS:
            if code == "s":
                if off >= len(d):
                    break
                values[name], off, _ = read_cstr(d, off)
                continue
            size = struct.calcsize(code)
            if off + size > len(d):
                break
            values[name] = struct.unpack_from("<" + code, d, off)[0]
            off += size
        if "high_temp_shutdown" not in values:
            values["high_temp_shutdown"] = HIGH_TEMP_ABSENT
        return cls(**values)  # type: ignore[arg-type]


CONFIG_FIELD_NAMES = tuple(f.name for f in fields(ConfigPacket))
