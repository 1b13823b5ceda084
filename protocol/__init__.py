"""The hsoc protocol: packet types, the msgpack codec and the zenoh key expressions.

Pure encode/decode/validate: no I/O and no zenoh sessions live here.
"""

from . import keys, runs
from .codec import decode, encode
from .commands import SHARED_COMMANDS, SIM_COMMANDS, Cmd, parse_cmd
from .errors import ProtocolError
from .packets import (
    PROTOCOL_VERSION,
    Command,
    CommandBatch,
    Event,
    EventKind,
    Packet,
    RangeScan,
    RobotInfo,
    SensorGeometry,
    Sip,
    WorldDescription,
)

__all__ = [
    "PROTOCOL_VERSION",
    "SHARED_COMMANDS",
    "SIM_COMMANDS",
    "Cmd",
    "Command",
    "CommandBatch",
    "Event",
    "EventKind",
    "Packet",
    "ProtocolError",
    "RangeScan",
    "RobotInfo",
    "SensorGeometry",
    "Sip",
    "WorldDescription",
    "decode",
    "encode",
    "keys",
    "parse_cmd",
    "runs",
]
