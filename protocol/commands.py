"""Robot commands: Pioneer command numbers and names, plus the simulator's own.

Numbers are those of ARIA ``ArCommands.h`` / the Pioneer manuals (see
``PIONEER-SICK-PROTOCOL.md`` section 3); SIM_SET_POSE and SIM_RESET use MobileSim's numbers,
SIM_STEP is old SRIsim's STEP (64). Commands on zenoh carry **SI units** (m, m/s, rad, rad/s):
Pioneer units (mm, degrees) live only in ``protocol.pioneer`` and the bridge.
"""

from __future__ import annotations

from enum import IntEnum


class Cmd(IntEnum):
    """Command numbers (Pioneer where one exists)."""

    PULSE = 0  # keep-alive: resets the watchdog, changes nothing else
    OPEN = 1  # take control of the robot (arg: none)
    CLOSE = 2  # release control; the robot stops
    POLLING = 3
    ENABLE = 4  # arg 1/0: motors on/off
    SETA = 5  # arg m/s^2 (+ accel, - decel)
    SETV = 6  # arg m/s: max translational velocity
    SETO = 7  # reset odometry to 0, 0, 0
    MOVE = 8  # arg m: translate a distance
    ROTATE = 9  # arg rad/s (as RVEL)
    SETRV = 10  # arg rad/s: max rotational velocity
    VEL = 11  # arg m/s: translational velocity setpoint
    HEAD = 12  # arg rad: absolute heading setpoint
    DHEAD = 13  # arg rad: heading setpoint relative to the current heading
    CONFIG = 18
    RVEL = 21  # arg rad/s: rotational velocity setpoint
    DCHEAD = 22  # arg rad: heading setpoint relative to the last setpoint
    SETRA = 23
    SONAR = 28
    STOP = 29  # stop, motors stay enabled
    VEL2 = 32  # arg [left, right] m/s
    BUMPSTALL = 44
    E_STOP = 55  # emergency stop: ignores motion until ENABLE 1
    SIM_STEP = 64  # lockstep simulator: advance arg (default 1) cycles
    SIM_SET_POSE = 224  # arg [x, y, th] in world coordinates (m, rad)
    SIM_RESET = 225  # arg: optional seed (int): restart the world
    SIM_LOAD_WORLD = 240  # arg: world name or path (str); hsoc's own number
    GOAL = 241  # arg [x, y] in the odometry frame: place a target (hsoc's own number)
    SIM_CONFIGURE = 242  # arg "model=realistic;ranger=sonar" (str): swap model/ranger, reset


#: Argument kinds accepted per command. "none": no argument; "num": a real number; "int": an
#: integer; "bool01": 0 or 1; "opt_int": none or a non-negative integer; "pos_int_opt": none or an
#: integer >= 1; "vec2"/"vec3": a list of 2/3 numbers; "str": a non-empty string; "opt_num": none or
#: a number.
ARG_KIND: dict[Cmd, str] = {
    Cmd.PULSE: "none",
    Cmd.OPEN: "opt_num",
    Cmd.CLOSE: "opt_num",
    Cmd.POLLING: "str",
    Cmd.ENABLE: "bool01",
    Cmd.SETA: "num",
    Cmd.SETV: "num",
    Cmd.SETO: "none",
    Cmd.MOVE: "num",
    Cmd.ROTATE: "num",
    Cmd.SETRV: "num",
    Cmd.VEL: "num",
    Cmd.HEAD: "num",
    Cmd.DHEAD: "num",
    Cmd.CONFIG: "opt_num",
    Cmd.RVEL: "num",
    Cmd.DCHEAD: "num",
    Cmd.SETRA: "num",
    Cmd.SONAR: "bool01",
    Cmd.STOP: "none",
    Cmd.VEL2: "vec2",
    Cmd.BUMPSTALL: "int",
    Cmd.E_STOP: "none",
    Cmd.SIM_STEP: "pos_int_opt",
    Cmd.SIM_SET_POSE: "vec3",
    Cmd.SIM_RESET: "opt_int",
    Cmd.SIM_LOAD_WORLD: "str",
    Cmd.GOAL: "vec2",
    Cmd.SIM_CONFIGURE: "str",
}

#: Commands that move the robot or change its world: only the client holding control may send them.
#: Every other command is harmless to share (PULSE, CONFIG).
SHARED_COMMANDS = frozenset({Cmd.PULSE, Cmd.CONFIG})

#: Simulator-only commands; a real robot refuses them with a clear event.
SIM_COMMANDS = frozenset(
    {Cmd.SIM_STEP, Cmd.SIM_SET_POSE, Cmd.SIM_RESET, Cmd.SIM_LOAD_WORLD, Cmd.SIM_CONFIGURE}
)


def parse_cmd(value: object) -> Cmd:
    """Return the command for a name (``"DHEAD"``, case-insensitive) or a number (13).

    Raises ``KeyError``/``ValueError`` for unknown ones; the codec wraps them in ProtocolError.
    """
    if isinstance(value, bool):
        raise ValueError(f"command must be a name or a number, got {value!r}")
    if isinstance(value, int):
        return Cmd(value)
    if isinstance(value, str):
        name = value.strip().upper()
        if name == "STEP":
            return Cmd.SIM_STEP
        return Cmd[name]
    raise ValueError(f"command must be a name or a number, got {type(value).__name__}")
