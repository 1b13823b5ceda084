"""A run's world and simulator settings: which world a request names (shipped, or a file in
the daemon's worlds folder, never a path from the request), and setting them on the robot."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from hsoc.client.robot import Back, Lost, NoServerError, RobotClient
from hsoc.client.run_controller import RunFailed
from hsoc.protocol import Cmd, EventKind, RobotInfo
from hsoc.protocol.names import unknown
from hsoc.protocol.runs import RunRequest

if TYPE_CHECKING:
    from hsoc.server.sim.worlds_dir import WorldsDir


def resolve_world(world: str, worlds: WorldsDir | None) -> tuple[str, str]:
    """What SIM_LOAD_WORLD is sent and the name the robot's info then shows, for a shipped
    world's name or a world file's name in the ``worlds`` folder (loaded here, so a bad file
    is refused before the run takes the robot); RunFailed saying why otherwise. Never a path
    from the request."""
    from hsoc.server.sim import WorldError, load_world, world_names

    known = world_names()
    if world in known:
        return world, world
    if worlds is None:
        raise RunFailed(
            f"world: {unknown('shipped world', world, known)}",
            field="world",
        )
    try:
        path = worlds.resolve(world)
        loaded = load_world(path)
    except (ValueError, WorldError) as e:
        raise RunFailed(
            f"world: {e} (or a shipped world: {', '.join(known)})", field="world"
        ) from None
    return str(path), loaded.name


def configure(
    robot: RobotClient,
    req: RunRequest,
    info: RobotInfo,
    world_arg: str | None,
    world_name: str | None,
    timeout: float,
) -> RobotInfo:
    """Set the simulator's model/ranger/world as ``req`` asks (the world as
    :func:`resolve_world` gave it); wait until its info shows them; RunFailed if it refuses or
    does not within ``timeout``."""
    device = info.sensors[0].device if info.sensors else None
    parts = []
    if req.model is not None and req.model != info.model:
        parts.append(f"model={req.model}")
    if req.ranger is not None and req.ranger != device:
        parts.append(f"ranger={req.ranger}")
    sent: list[Cmd] = []
    if parts:
        robot.send(Cmd.SIM_CONFIGURE, ";".join(parts))
        sent.append(Cmd.SIM_CONFIGURE)
    # a file is loaded again even under the current world's name (it may be another file
    # of that name, or changed); the run's SIM_RESET follows it in the same command stream
    from_file = world_arg is not None and world_arg != world_name
    if world_arg is not None and (from_file or world_name != info.world):
        robot.send(Cmd.SIM_LOAD_WORLD, world_arg)
        sent.append(Cmd.SIM_LOAD_WORLD)
    if not sent:
        return info
    deadline = time.monotonic() + timeout
    while True:
        u = robot.next_update(timeout=0.1)
        if u is not None and not isinstance(u, Lost | Back):
            for ev in u.events:
                if (
                    ev.kind == EventKind.REFUSED
                    and ev.data.get("client") == robot.name
                    and ev.data.get("cmd") in {c.name for c in sent}
                ):
                    which = "world" if ev.data.get("cmd") == "SIM_LOAD_WORLD" else "model"
                    raise RunFailed(f"the simulator refused: {ev.data.get('reason')}", field=which)
        try:
            new = robot.wait_info(timeout=1.0)
        except NoServerError as e:
            raise RunFailed(str(e), code="unknown_robot", field="robot") from None
        dev = new.sensors[0].device if new.sensors else None
        if (
            (req.model is None or new.model == req.model)
            and (req.ranger is None or dev == req.ranger)
            and (world_name is None or new.world == world_name)
        ):
            return new
        if time.monotonic() > deadline:
            raise RunFailed(
                f"robot {req.robot!r} did not take the new settings within {timeout:.0f} s",
                code="internal",
            )
