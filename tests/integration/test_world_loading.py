"""``SIM_LOAD_WORLD`` from the network against a real ``hsoc server sim`` (issue 30, finding 5):
only shipped worlds and files of the server's ``--worlds-dir``, refusals that say nothing of
other files, and a load that runs off the robot loop and always answers."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh
from zenoh_helpers import free_port, session_to, start_server, stop, wait_until

from hsoc.client.robot import RobotClient
from hsoc.protocol import Cmd, Event, EventKind, Sip, decode, keys

ROOM = """name = "{name}"
size = [10.0, 10.0]
[robot]
start = [1.5, 1.5, 45.0]
[targets]
sequence = [[8.0, 8.0]]
{extra}
"""


def _star(n: int) -> str:
    pts = []
    for k in range(n):
        a = 2 * math.pi * k / n
        r = 1.0 + 0.3 * math.sin(50 * a)
        pts.append(f"[{5 + r * math.cos(a):.6f}, {5 + r * math.sin(a):.6f}]")
    return "[[obstacle]]\npolygon = [" + ", ".join(pts) + "]"


@pytest.fixture
def served(tmp_path: Path) -> Iterator[tuple[Path, _Tap, RobotClient]]:
    """A realtime server with a worlds folder, a tap on its robot and a client in control."""
    worlds = tmp_path / "worlds"
    worlds.mkdir()
    (worlds / "room.toml").write_text(ROOM.format(name="room", extra=""))
    (worlds / "star.toml").write_text(ROOM.format(name="star", extra=_star(9000)))
    (worlds / "huge.toml").write_text(ROOM.format(name="huge", extra=_star(20000)))
    (worlds / "deep.toml").write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    (tmp_path / "outside.toml").write_text(ROOM.format(name="outside", extra=""))
    port = free_port()
    server = start_server(port, "--clock", "realtime", "--worlds-dir", str(worlds))
    try:
        with session_to(port) as s:
            tap = _Tap(s)
            robot = RobotClient(s, "r1", name="loader")
            try:
                robot.wait_info(10.0)
                robot.take_control()
                yield tmp_path, tap, robot
            finally:
                robot.close()
                tap.close()
    finally:
        stop(server)


class _Tap:
    def __init__(self, s: zenoh.Session) -> None:
        self.sips: list[float] = []
        self.events: list[Event] = []
        self._subs = [
            s.declare_subscriber(
                keys.sip("r1"),
                lambda m: (decode(m.payload.to_bytes(), Sip), self.sips.append(time.monotonic())),
            ),
            s.declare_subscriber(
                keys.event("r1"), lambda m: self.events.append(decode(m.payload.to_bytes(), Event))
            ),
        ]

    def load(self, robot: RobotClient, world: str) -> Event:
        """Ask ``robot`` to load ``world``; its answer (RESET or refusal)."""
        n = len(self.events)
        robot.send(Cmd.SIM_LOAD_WORLD, world)
        return self.answer(n)

    def answer(self, since: int) -> Event:
        """The first RESET or refused SIM_LOAD_WORLD after the first ``since`` events."""
        assert wait_until(lambda: self._answer(since) is not None, 30), self.events[since:]
        got = self._answer(since)
        assert got is not None
        return got

    def _answer(self, since: int) -> Event | None:
        for e in self.events[since:]:
            if e.kind == EventKind.RESET or (
                e.kind == EventKind.REFUSED and e.data.get("cmd") == "SIM_LOAD_WORLD"
            ):
                return e
        return None

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()


def test_only_shipped_worlds_and_the_worlds_dir_load_and_refusals_tell_nothing(
    served: tuple[Path, _Tap, RobotClient],
) -> None:
    root, tap, robot = served
    reasons = []
    for path in ["/etc/passwd", "/no/such/file.toml", str(root / "outside.toml")]:
        ans = tap.load(robot, path)
        assert ans.kind == EventKind.REFUSED, ans
        reasons.append(str(ans.data["reason"]).replace(path, "PATH"))
    assert len(set(reasons)) == 1, reasons  # the same words, whatever is there
    assert "no such" not in reasons[0] and "syntax" not in reasons[0]
    for name in ["room.toml", str(root / "worlds" / "room.toml"), "table1"]:
        assert tap.load(robot, name).kind == EventKind.RESET, name


def test_a_big_world_loads_off_the_loop_and_every_load_gets_an_answer(
    served: tuple[Path, _Tap, RobotClient],
) -> None:
    """One 20,000-vertex polygon froze the loop for 11 minutes (a quadratic simplicity check
    on the loop's thread); a deeply nested file got no answer at all."""
    _, tap, robot = served
    t0 = time.monotonic()
    assert tap.load(robot, "star.toml").kind == EventKind.RESET
    t1 = time.monotonic()
    during = [t for t in tap.sips if t0 <= t <= t1]
    gaps = [b - a for a, b in zip([t0, *during], [*during, t1], strict=True)]
    assert max(gaps) < 0.5, f"the loop stalled {max(gaps):.2f} s while the world loaded"
    for name, words in [("huge.toml", "more than"), ("deep.toml", "nests too deeply")]:
        ans = tap.load(robot, name)
        assert ans.kind == EventKind.REFUSED and words in str(ans.data["reason"]), ans
    assert robot.stats()["steps"] > 0
