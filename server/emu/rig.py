"""A simulated robot without zenoh: a Simulator stepped once per cycle, emulators attached.

What a bench with a real Pioneer and a SICK laser looks like to a client, for tests of the
bridge (over ptys) or of any Pioneer client (over TCP)::

    rig = SimRig(Simulator(load_world("open"), ranger="laser"), speedup=5.0)
    robot = PioneerFirmware(rig.submit, subclass="pion1m")
    pty = open_pty()
    rig.attach(robot, FdEndpoint(robot, pty.master))    # the bridge opens pty.path
    rig.start()
    ...
    rig.stop()                                          # endpoints too; then pty.close()

Each cycle: the SI commands the emulators submitted since the last one are applied in order
(a command the simulator refuses is logged and counted, as the robot server would refuse it),
the simulator steps, and every attached emulator's output for that cycle (SIP, scan) is written
to its endpoint. ``step()`` does one cycle by hand (unit tests); ``start()`` paces them at
``cycle / speedup`` on a thread.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from typing import Protocol

from hsoc.protocol import Command
from hsoc.server.sim import SimCommandError, Simulator, StepOutput

from .pioneer import StepLike
from .transport import CYCLE_WRITE_TIMEOUT_S, Endpoint

log = logging.getLogger(__name__)

#: A paced loop this many cycles behind re-bases its clock instead of running to catch up.
MAX_LAG_CYCLES = 5


class Stepped(Protocol):
    """An emulator's per-cycle output (``PioneerFirmware.on_step``, ``SickLaser.on_step``)."""

    def on_step(self, out: StepLike) -> bytes: ...


class SimRig:
    """Steps ``sim`` and feeds the attached emulators (module docstring). ``submit`` is
    thread-safe; everything else belongs to the thread that calls ``step`` (or ``start``)."""

    def __init__(self, sim: Simulator, *, speedup: float = 1.0) -> None:
        if speedup <= 0:
            raise ValueError(f"speedup must be positive, got {speedup}")
        self.sim = sim
        self.speedup = speedup
        self.refused = 0
        self.last_refusal = ""
        self._inbox: queue.SimpleQueue[Command] = queue.SimpleQueue()
        self._attached: list[tuple[Stepped, Endpoint | None]] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._started = False

    def submit(self, cmd: Command) -> None:
        """Queue one SI command for the next cycle (an emulator's sink)."""
        self._inbox.put(cmd)

    def attach(self, device: Stepped, endpoint: Endpoint | None = None) -> None:
        """Feed ``device`` every cycle; its output goes to ``endpoint`` (started with the rig)."""
        self._attached.append((device, endpoint))
        if self._started and endpoint is not None:
            endpoint.start()

    def apply_pending(self) -> None:
        """Apply the queued commands now, in order."""
        while True:
            try:
                cmd = self._inbox.get_nowait()
            except queue.Empty:
                return
            try:
                self.sim.apply(cmd)
            except SimCommandError as e:
                self.refused += 1
                self.last_refusal = str(e)
                log.info("rig: simulator refused %s: %s", cmd.cmd.name, e)

    def step(self) -> StepOutput:
        """One cycle: queued commands, a simulator step, every emulator's output sent."""
        self.apply_pending()
        out = self.sim.step()
        self._fan_out(out)
        return out

    def _fan_out(self, out: StepOutput) -> None:
        for device, endpoint in self._attached:
            data = device.on_step(out)
            if endpoint is not None and data:
                endpoint.send(data, CYCLE_WRITE_TIMEOUT_S)

    # ------------------------------------------------------------ paced

    def start(self) -> SimRig:
        """Start the endpoints and the stepping thread."""
        if self._thread is not None:
            return self
        self._started = True
        for _, ep in self._attached:
            if ep is not None:
                ep.start()
        self._fan_out(self.sim.observe())  # the emulators learn the state (nothing is open yet)
        self._thread = threading.Thread(target=self._run, name="emu-rig", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout: float = 2.0) -> None:
        """Stop stepping, then the endpoints (which end their sessions)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
        for _, ep in self._attached:
            if ep is not None:
                ep.stop()
        self.apply_pending()  # the sessions' last STOP/CLOSE reach the simulator

    def __enter__(self) -> SimRig:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _run(self) -> None:
        period = self.sim.cycle / self.speedup
        next_t = time.monotonic()
        while not self._stop.is_set():
            try:
                self.step()
            except Exception:  # a bug must not silently stop the robot's clock
                log.exception("rig: step failed")
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)
            elif delay < -MAX_LAG_CYCLES * period:
                next_t = time.monotonic()
