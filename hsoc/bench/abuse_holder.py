"""The legitimate holder of ``hsoc bench abuse``: the client the attacks must not disturb.

It takes control and answers every SIP with one command, as a controller does; while a phase is
counted that is VEL 0, whose arrivals the server counts (``by_cmd``), so a lost command shows.
"""

from __future__ import annotations

import threading
from typing import Any

#: The holder's client name.
HOLDER = "holder"


class Holder:
    """Holds control and answers every SIP with one command: VEL 0 between :meth:`begin` and
    :meth:`end` (counted), PULSE otherwise (the watchdog and the lease stay fed)."""

    def __init__(self, session: Any, rid: str) -> None:
        from hsoc.client.robot import RobotClient

        self.robot = RobotClient(session, rid, name=HOLDER)
        self._lock = threading.Lock()
        self._counting = False
        self._sent = 0
        self.releases = 0  # CONTROL events that took control from the holder
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="holder", daemon=True)

    def start(self, timeout: float) -> None:
        """Wait for the robot's info, take control, start answering SIPs."""
        self.robot.wait_info(timeout)
        self.robot.take_control()
        self._thread.start()

    def _run(self) -> None:
        from hsoc.client.robot import Update
        from hsoc.protocol import Cmd, EventKind

        while not self._stop.is_set():
            u = self.robot.next_update(timeout=0.5)
            if not isinstance(u, Update):
                continue
            for ev in u.events:
                if ev.kind == EventKind.CONTROL and ev.data.get("client") == HOLDER:
                    self.releases += 0 if ev.data.get("granted") else 1
            with self._lock:  # end() waits for a command on its way
                if self._counting:
                    self._sent += 1
                    self.robot.send(Cmd.VEL, 0.0)
                else:
                    self.robot.send(Cmd.PULSE)

    def begin(self) -> None:
        """Count from now: VEL 0 to every SIP."""
        with self._lock:
            self._sent = 0
            self._counting = True

    def end(self) -> int:
        """Stop counting; the VEL commands sent since :meth:`begin`."""
        with self._lock:
            self._counting = False
            return self._sent

    def close(self) -> None:
        """Stop answering and close the robot client."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5)
        self.robot.close()
