"""Teleoperation: an operator drives a robot from the browser.

Taking control is explicit (``take``): the dashboard sends OPEN as client ``<prefix>.<operator>``
(the prefix is its zenoh user, else ``web``) and waits for the server's answer, a CONTROL grant
or a refusal that names the holder -- so a run that holds the robot refuses teleop, and teleop
that holds it refuses a run (the server keeps one holder). After the grant it declares the
control liveliness token (if this process dies, the server stops the robot at once) and enables
the motors. ``drive`` sends VEL and DHEAD in one batch; ``stop`` sends STOP (the page sends it
when the keys or buttons are released); ``release`` sends STOP and CLOSE. Control left idle for
``idle_s`` is released; the server's watchdog stops a robot whose teleop commands stop coming.
The E-stop sends E_STOP at once (the server takes it from any client and releases control), then
asks the runs daemons to stop whatever runs on the robot.

Commands use CongestionControl.BLOCK and are put from a worker thread, never from the loop.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from dataclasses import dataclass
from typing import Any

import zenoh

from hsoc.protocol import Cmd, Command, CommandBatch, Event, EventKind, encode, keys
from hsoc.web.errors import ApiError
from hsoc.web.robots import Directory

log = logging.getLogger(__name__)

#: How long the server has to answer an OPEN.
GRANT_TIMEOUT_S = 3.0
#: How long shutting down waits for the servers to confirm the CLOSEs it sent.
RELEASE_WAIT_S = 0.5

Arg = float | int | str | tuple[float, ...] | None


class TeleopError(ApiError):
    """A teleop request that cannot be done (not on the network, controlled by someone else)."""


@dataclass(slots=True)
class _Control:
    client: str
    operator: str
    pub: Any
    token: Any = None
    n: int = 0
    held: bool = False
    last_cmd: float = 0.0


class Teleop:
    """Control of robots by the dashboard's operators. Use on the asyncio loop."""

    def __init__(
        self,
        session: zenoh.Session,
        directory: Directory,
        idle_s: float = 60.0,
        prefix: str = "web",
    ) -> None:
        self.session = session
        #: teleop clients are ``<prefix>.<operator>``: the dashboard's zenoh user, whose router
        #: ACL lets it command as those names only (docs/SECURITY.md, *Roles*)
        try:
            self.prefix = keys.check_id(prefix, "client name prefix")
        except ValueError:
            log.warning("zenoh user %r cannot prefix client names: teleop drives as web.*", prefix)
            self.prefix = "web"
        self.directory = directory
        self.idle_s = idle_s
        self._controls: dict[tuple[str, str], _Control] = {}  # (rid, client) -> control
        self._waiters: list[tuple[str, str, asyncio.Future[Event]]] = []
        directory.listeners.append(self._on_directory)
        self._reaper: asyncio.Task[None] | None = None

    def client_name(self, operator: str) -> str:
        return keys.check_id(f"{self.prefix}.{operator}", "client name")

    def start(self) -> None:
        self._reaper = asyncio.get_running_loop().create_task(self._reap())

    # ------------------------------------------------------------ events from the directory

    def _on_directory(self, kind: str, rid: str, obj: Any) -> None:
        if kind == "gone":  # a server that comes back knows nothing of our control
            for (r, _), ctl in self._controls.items():
                if r == rid:
                    ctl.held = False
            return
        if kind != "event" or not isinstance(obj, Event):
            return
        ev = obj
        client = ev.data.get("client")
        if ev.kind == EventKind.CONTROL and not ev.data.get("granted"):
            for (r, c), ctl in self._controls.items():
                if r == rid and c == client:
                    ctl.held = False
        for r, c, fut in list(self._waiters):
            if r != rid or c != client or fut.done():
                continue
            granted = ev.kind == EventKind.CONTROL and ev.data.get("granted")
            refused = ev.kind == EventKind.REFUSED and ev.data.get("cmd") == "OPEN"
            if granted or refused:
                fut.set_result(ev)

    # ------------------------------------------------------------ sending

    def _control(self, rid: str, operator: str) -> _Control:
        client = self.client_name(operator)
        ctl = self._controls.get((rid, client))
        if ctl is None:
            pub = self.session.declare_publisher(
                keys.cmd(rid, client), congestion_control=zenoh.CongestionControl.BLOCK
            )
            ctl = _Control(client=client, operator=operator, pub=pub)
            self._controls[(rid, client)] = ctl
        return ctl

    async def _send(self, ctl: _Control, cmds: list[tuple[Cmd, Arg]]) -> None:
        ctl.n += 1
        if len(cmds) == 1:
            data = encode(Command(cmds[0][0], cmds[0][1], client=ctl.client, n=ctl.n))
        else:
            data = encode(CommandBatch(cmds=tuple(cmds), client=ctl.client, n=ctl.n))
        ctl.last_cmd = time.monotonic()
        await asyncio.to_thread(ctl.pub.put, data)

    def _robot(self, rid: str) -> Any:
        st = self.directory.get(rid)
        if st is None:
            raise TeleopError(404, f"robot {rid!r} is not on the network")
        return st

    def _held(self, rid: str, operator: str) -> _Control:
        st = self._robot(rid)
        ctl = self._controls.get((rid, self.client_name(operator)))
        if ctl is None or not ctl.held or st.holder not in (None, ctl.client):
            holder = st.holder
            why = f"it is controlled by {holder!r}" if holder else "take control first"
            raise TeleopError(409, f"you do not control robot {rid!r}: {why}")
        return ctl

    # ------------------------------------------------------------ the operations

    async def take(self, rid: str, operator: str) -> dict[str, Any]:
        st = self._robot(rid)
        ctl = self._control(rid, operator)
        holder = st.holder
        if holder is not None and holder != ctl.client:
            raise TeleopError(409, f"robot {rid!r} is controlled by {holder!r}")
        fut: asyncio.Future[Event] = asyncio.get_running_loop().create_future()
        waiter = (rid, ctl.client, fut)
        self._waiters.append(waiter)
        try:
            await self._send(ctl, [(Cmd.OPEN, None)])
            try:
                ev = await asyncio.wait_for(fut, GRANT_TIMEOUT_S)
            except TimeoutError:
                raise TeleopError(
                    404, f"robot {rid!r} is not answering (no reply to OPEN)"
                ) from None
        finally:
            self._waiters.remove(waiter)
        if ev.kind == EventKind.REFUSED:
            raise TeleopError(409, f"robot {rid!r} refused control: {ev.data.get('reason')}")
        ctl.held = True
        if ctl.token is None:  # kept until shutdown: undeclaring at CLOSE races a later OPEN
            ctl.token = self.session.liveliness().declare_token(keys.control(rid, ctl.client))
        await self._send(ctl, [(Cmd.ENABLE, 1), (Cmd.STOP, None)])
        return {"robot": rid, "client": ctl.client, "held": True}

    async def drive(
        self, rid: str, operator: str, v: float, dhead: float | None, rvel: float | None
    ) -> dict[str, Any]:
        ctl = self._held(rid, operator)
        cmds: list[tuple[Cmd, Arg]] = [(Cmd.VEL, float(v))]
        if rvel is not None:
            cmds.append((Cmd.RVEL, float(rvel)))
        elif dhead is not None:
            cmds.append((Cmd.DHEAD, float(dhead)))
        await self._send(ctl, cmds)
        return {"robot": rid, "sent": [c.name for c, _ in cmds]}

    async def stop(self, rid: str, operator: str) -> dict[str, Any]:
        ctl = self._held(rid, operator)
        await self._send(ctl, [(Cmd.STOP, None)])
        return {"robot": rid, "sent": ["STOP"]}

    async def release(self, rid: str, operator: str) -> dict[str, Any]:
        self._robot(rid)
        ctl = self._controls.get((rid, self.client_name(operator)))
        if ctl is None or not ctl.held:
            return {"robot": rid, "held": False, "note": "you did not hold control"}
        await self._send(ctl, [(Cmd.STOP, None), (Cmd.CLOSE, None)])
        ctl.held = False
        return {"robot": rid, "held": False}

    async def estop(self, rid: str, operator: str, stop_runs: Any = None) -> dict[str, Any]:
        """E_STOP at once, whoever holds control; then stop any run on the robot.

        The server takes an E-stop on the robot's E-stop key from any client, ahead of every
        queued command, and takes control from its holder, so the stop does not wait for a run
        to wind down; the run is then stopped so it ends as ``stopped``.
        """
        self._robot(rid)
        ctl = self._control(rid, operator)
        # on the E-stop key, which the server reads before any queued command
        await asyncio.to_thread(
            self.session.put,
            keys.estop(rid, ctl.client),
            b"",
            congestion_control=zenoh.CongestionControl.BLOCK,
        )
        steps = ["E_STOP sent"]
        ctl.held = False  # the server released control (ours or the run's) at the E-stop
        if stop_runs is not None:
            steps.append(await stop_runs(rid))
        return {"robot": rid, "steps": steps, "note": "take control again to drive (ENABLE 1)"}

    def status(self, operator: str | None) -> list[dict[str, Any]]:
        return [
            {"robot": r, "client": c.client, "held": c.held}
            for (r, _), c in self._controls.items()
            if operator is None or c.operator == operator
        ]

    # ------------------------------------------------------------ lifetime

    async def _reap(self) -> None:
        """Release control left idle (a closed tab), so robots are not held forever."""
        while True:
            await asyncio.sleep(min(5.0, max(0.5, self.idle_s / 4)))
            now = time.monotonic()
            for (rid, _), ctl in list(self._controls.items()):
                if ctl.held and now - ctl.last_cmd > self.idle_s:
                    log.info("teleop: %s idle on %s, releasing control", ctl.client, rid)
                    with contextlib.suppress(Exception):
                        await self._send(ctl, [(Cmd.STOP, None), (Cmd.CLOSE, None)])
                    ctl.held = False

    async def aclose(self, wait: float = RELEASE_WAIT_S) -> None:
        """Release everything at shutdown, in order: STOP/CLOSE to every robot held, up to
        ``wait`` s for the servers' release events (so the tokens' DELETE cannot overtake the
        CLOSEs, and the servers see "closed", not "client vanished"), then :meth:`close`."""
        if self._reaper is not None:
            self._reaper.cancel()
        held = [ctl for ctl in self._controls.values() if ctl.held]
        for ctl in held:
            with contextlib.suppress(Exception):
                await self._send(ctl, [(Cmd.STOP, None), (Cmd.CLOSE, None)])
        deadline = time.monotonic() + wait
        while any(ctl.held for ctl in held) and time.monotonic() < deadline:
            await asyncio.sleep(0.01)  # the directory's events clear ``held`` on the loop
        self.close()

    def close(self) -> None:
        """Release everything (send STOP/CLOSE synchronously to what is still held), undeclare."""
        if self._reaper is not None:
            self._reaper.cancel()
        for ctl in self._controls.values():
            with contextlib.suppress(Exception):
                if ctl.held:
                    ctl.n += 1
                    ctl.pub.put(
                        encode(
                            CommandBatch(
                                cmds=((Cmd.STOP, None), (Cmd.CLOSE, None)),
                                client=ctl.client,
                                n=ctl.n,
                            )
                        )
                    )
            for ent in (ctl.token, ctl.pub):
                if ent is not None:
                    with contextlib.suppress(Exception):
                        ent.undeclare()
        self._controls.clear()
