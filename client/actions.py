"""One controller decision as the robot commands that carry it: the one mapping every loop uses.

Every loop sends what :func:`action_commands` returns (the one episode loop,
``client/episode.py``, over zenoh and in process; ``hsoc.gym``), so a controller drives the
same way in all of them::

    action_commands(Action(dhead=0.1, vel=0.3))               # [(DHEAD, 0.1), (VEL, 0.3)]
    action_commands(Action(dhead=0.02, vel=0.3, rvel=0.2))    # [(RVEL, 0.2), (VEL, 0.3)]
    action_commands(Action(dhead=0.1, vel=0.3), last_vel=0.3) # [(DHEAD, 0.1)]: VEL stands

A heading change (DHEAD) is the paper's command and every innate controller's; a controller that
chooses velocities (DWA) sets ``Action.rvel`` and RVEL goes in its place. The robot switches
back by itself: a DHEAD after an RVEL replaces the rotation with a heading setpoint (as a
Pioneer's firmware does; ``server/sim/commands.py`` too).
"""

from __future__ import annotations

from hsoc.controller.base import Action
from hsoc.protocol import Cmd


def action_commands(act: Action, last_vel: float | None = None) -> list[tuple[Cmd, float]]:
    """The commands of one decision: RVEL ``act.rvel`` if set, else DHEAD ``act.dhead``; then
    VEL ``act.vel`` unless it equals ``last_vel`` (the velocity setpoint already standing; None:
    always send it)."""
    out: list[tuple[Cmd, float]] = [
        (Cmd.RVEL, float(act.rvel)) if act.rvel is not None else (Cmd.DHEAD, act.dhead)
    ]
    if last_vel is None or act.vel != last_vel:
        out.append((Cmd.VEL, act.vel))
    return out
