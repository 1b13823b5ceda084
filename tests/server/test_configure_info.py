"""A SIM_CONFIGURE over zenoh: the server's info shows the new model and sensors at once, the
scans come from the new ranger, a bad argument is refused with the reason (one process, real
zenoh)."""

from __future__ import annotations

import threading

from zenoh_helpers import wait_until

from hsoc.client.robot import RobotClient
from hsoc.protocol import Cmd, EventKind
from hsoc.protocol.zconf import ZenohOptions, open_session
from hsoc.server.core import RobotServer
from hsoc.server.sim import Simulator, load_world
from hsoc.server.simbackend import SimBackend


def test_configure_refreshes_the_info_and_the_scans() -> None:
    session = open_session(ZenohOptions(listen=[], connect=[]))
    stop = threading.Event()
    try:
        sim = Simulator(load_world("table1"), ranger="laser", model="ideal")
        server = RobotServer(session, "r1", SimBackend(sim), clock="lockstep")
        t = threading.Thread(target=server.run, args=(stop,), daemon=True)
        t.start()
        robot = RobotClient(session, "r1", name="cfg")
        try:
            assert robot.wait_info().model == "ideal"
            robot.take_control()
            robot.send(Cmd.SIM_CONFIGURE, "model=realistic;ranger=sonar")
            assert wait_until(lambda: robot.wait_info().model == "realistic", 5)
            info = robot.wait_info()
            assert [g.device for g in info.sensors] == ["sonar"]
            robot.send(Cmd.SIM_STEP)
            seen: set[str] = set()

            def sonar_scan() -> bool:
                u = robot.next_update(timeout=0.2)
                if u is not None and hasattr(u, "scans"):
                    seen.update(u.scans)
                return "sonar" in seen

            assert wait_until(sonar_scan, 5)
            robot.send(Cmd.SIM_CONFIGURE, "ranger=radar")
            refused: list[str] = []

            def refusal() -> bool:
                u = robot.next_update(timeout=0.2)
                for ev in getattr(u, "events", []):
                    if ev.kind == EventKind.REFUSED and ev.data.get("cmd") == "SIM_CONFIGURE":
                        refused.append(str(ev.data.get("reason")))
                return bool(refused)

            assert wait_until(refusal, 5)
            assert "ranger must be one of" in refused[0]
            assert robot.wait_info().model == "realistic"  # unchanged by the refused one
        finally:
            robot.close()
            stop.set()
            t.join(5)
    finally:
        session.close()
