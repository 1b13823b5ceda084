"""How the Pioneer firmware emulator reads a client's commands: which Pioneer commands go to the
simulator as they are, which are accepted and ignored, and the argument readings of its own.

``server/emu/pioneer.py`` dispatches on these; the unit conversions are the protocol's
(``protocol.pioneer.command_to_si``).
"""

from __future__ import annotations

import math

from hsoc.protocol import Cmd
from hsoc.protocol.pioneer import Command as PCommand
from hsoc.protocol.pioneer import PioneerCmd
from hsoc.server.sim.geometry import wrap

#: MobileSim's laser commands ARIA's ArSimulatedLaser sends; only ENABLE is honoured.
SIM_LRF_ENABLE = 230
SIM_LRF_OTHER = frozenset({231, 232, 233})

#: Pioneer commands whose SI form the simulator takes as it is (through ``command_to_si``).
DIRECT: dict[int, Cmd] = {
    PioneerCmd.SETA: Cmd.SETA,
    PioneerCmd.SETV: Cmd.SETV,
    PioneerCmd.SETRV: Cmd.SETRV,
    PioneerCmd.SETRA: Cmd.SETRA,
    PioneerCmd.VEL: Cmd.VEL,
    PioneerCmd.RVEL: Cmd.RVEL,
    PioneerCmd.ROTATE: Cmd.ROTATE,
    PioneerCmd.DHEAD: Cmd.DHEAD,
    PioneerCmd.DCHEAD: Cmd.DCHEAD,
}
#: Accepted and ignored: nothing in the simulator they could act on. For the reader: the
#: firmware counts any command it has no branch for as ignored, these included.
IGNORED = frozenset(
    {
        PioneerCmd.MOVE,
        PioneerCmd.SAY,
        PioneerCmd.JOYINFO,
        PioneerCmd.ENCODER,
        PioneerCmd.SETRVDIR,
        PioneerCmd.DIGOUT,
        PioneerCmd.GRIPPER,
        PioneerCmd.ADSEL,
        PioneerCmd.GRIPPERVAL,
        PioneerCmd.GRIPREQUEST,
        PioneerCmd.IOREQUEST,
        PioneerCmd.PTUPOS,
        PioneerCmd.TTY2,
        PioneerCmd.GETAUX,
        PioneerCmd.BUMPSTALL,
        PioneerCmd.TCM2,
        PioneerCmd.JOYDRIVE,
        PioneerCmd.SONARCYCLE,
        PioneerCmd.HOSTBAUD,
        PioneerCmd.AUX1BAUD,
        PioneerCmd.AUX2BAUD,
        PioneerCmd.AUX3BAUD,
        PioneerCmd.E_STALL,
        PioneerCmd.GYRO,
        PioneerCmd.BATTERYINFO,
        PioneerCmd.STEP,
        PioneerCmd.ROTKP,
        PioneerCmd.ROTKV,
        PioneerCmd.ROTKI,
        PioneerCmd.TRANSKP,
        PioneerCmd.TRANSKV,
        PioneerCmd.TRANSKI,
    }
)


def pose_si(p: tuple[int, int, int]) -> tuple[float, float, float]:
    """(x mm, y mm, th deg) -> (m, m, rad)."""
    return (p[0] / 1000.0, p[1] / 1000.0, wrap(math.radians(p[2])))


def lenient_int(cmd: PCommand) -> int:
    """An arg-type byte and a little-endian int16 (AMRISim's reading), extra bytes ignored."""
    d = cmd.data
    if len(d) < 3:
        return 0
    mag = d[1] | (d[2] << 8)
    return -mag if d[0] == 0x1B else mag
