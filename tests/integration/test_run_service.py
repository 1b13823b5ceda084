"""The client daemon over real zenoh: a lockstep simulator, the daemon and this test's session in
three processes. Run control, telemetry, history, learned states, bad requests, and faults (the
daemon killed -9 mid-run, the server killed -9 mid-run and restarted)."""

from __future__ import annotations

import json
import subprocess
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import msgpack
import pytest
import zenoh
from zenoh_helpers import (
    ROOT,
    endpoint,
    finish,
    free_port,
    hsoc_cmd,
    kill9,
    session_to,
    start,
    start_server,
    stop,
    wait_until,
)

from hsoc.client.robot import RobotClient
from hsoc.controller.cm import CoordinationModule
from hsoc.protocol import keys
from hsoc.protocol.runs import (
    ClientStatus,
    RunError,
    RunList,
    RunQuery,
    RunRecord,
    RunRequest,
    RunStarted,
    RunStop,
    RunStopped,
    RunSummary,
    Telemetry,
    decode_run,
    encode_run,
)

NAME = "ctl"
T = TypeVar("T")
#: A budget no test reaches: runs end by run/stop (lockstep runs ~1000 steps/s here).
LONG = 1_000_000


@dataclass
class Rig:
    port: int
    data: Path
    server: subprocess.Popen[str]
    daemon: subprocess.Popen[str]
    session: zenoh.Session


def _start_daemon(port: int, data: Path) -> subprocess.Popen[str]:
    return start("daemon", "--name", NAME, "--connect", endpoint(port), "--data-dir", str(data))


def _ask(s: zenoh.Session, key: str, payload: bytes | None = None, timeout: float = 15.0) -> Any:
    """(reply bytes, None) or (None, RunError); a missing reply fails the test."""
    for r in s.get(key, payload=payload, timeout=timeout):
        if r.ok is not None:
            return r.ok.payload.to_bytes(), None
        assert r.err is not None
        return None, decode_run(r.err.payload.to_bytes(), RunError)
    raise AssertionError(f"no reply on {key}")


def _ok(s: zenoh.Session, key: str, cls: type[T], payload: bytes | None = None) -> T:
    data, err = _ask(s, key, payload)
    assert err is None, f"{key}: {err}"
    return decode_run(data, cls)  # type: ignore[type-var]


def _err(s: zenoh.Session, key: str, payload: bytes | None = None) -> RunError:
    data, err = _ask(s, key, payload)
    assert err is not None, f"{key}: expected an error reply, got {data!r}"
    return err


def _wait_daemon(s: zenoh.Session, proc: subprocess.Popen[str]) -> None:
    def up() -> bool:
        assert proc.poll() is None, f"daemon exited: {finish(proc, 10)}"
        return any(r.ok is not None for r in s.get(keys.client_status(NAME), timeout=1.0))

    assert wait_until(up, 30, interval=0.2), "the daemon never answered its status"


@pytest.fixture
def rig(tmp_path: Path) -> Iterator[Rig]:
    port = free_port()
    server = start_server(port, "--clock", "lockstep", "--world", "table1")
    daemon = _start_daemon(port, tmp_path / "data")
    try:
        with session_to(port) as s:
            r = Rig(port, tmp_path / "data", server, daemon, s)
            _wait_daemon(s, daemon)
            yield r
            server, daemon = r.server, r.daemon  # a test may have restarted them
    finally:
        stop(daemon)
        stop(server)


class _Telemetry:
    """Collects this daemon's telemetry samples (decoded on the test's thread)."""

    def __init__(self, s: zenoh.Session) -> None:
        self.raw: list[bytes] = []
        self._lock = threading.Lock()
        self.sub = s.declare_subscriber(keys.telemetry(NAME), self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        with self._lock:
            self.raw.append(sample.payload.to_bytes())

    def samples(self, run_id: str) -> list[Telemetry]:
        with self._lock:
            raw = list(self.raw)
        out = [decode_run(b, Telemetry) for b in raw]
        return [t for t in out if t.run_id == run_id]

    def close(self) -> None:
        self.sub.undeclare()


def _start(s: zenoh.Session, **fields: Any) -> str:
    req = RunRequest(**{"robot": "r1", "steps": LONG, "until_done": False, **fields})
    return _ok(s, keys.run_start(NAME), RunStarted, encode_run(req)).run_id


def _summary(s: zenoh.Session, run_id: str) -> RunSummary:
    listing = _ok(s, keys.runs(NAME), RunList, encode_run(RunQuery(limit=1000)))
    found = [r for r in listing.runs if r.run_id == run_id]
    assert found, f"run {run_id} not in the history"
    return found[0]


def test_a_cm_run_from_start_to_stop_with_telemetry_history_and_state(
    rig: Rig, tmp_path: Path
) -> None:
    s = rig.session
    status = _ok(s, keys.client_status(NAME), ClientStatus)
    assert status.name == NAME and status.robots == ["r1"] and status.running == []
    tel = _Telemetry(s)
    try:
        # table2: a wall between start and target, which the learning CM with the realistic
        # laser goes round, then it captures and TA/TD learn (docs/RESULTS.md, Table II; that a
        # run sets the sonar on a laser server: the kill -9 test below)
        run_id = _start(
            s,
            controller="cm",
            world="table2",
            model="realistic",
            ranger="laser",
            seed=5,
            operator="t",
        )
        # the simulator took the run's model and ranger: its info says so
        robot = RobotClient(s, "r1")
        try:
            info = robot.wait_info()
        finally:
            robot.close()
        assert info.model == "realistic" and [g.device for g in info.sensors] == ["laser"]

        def learning() -> bool:
            got = tel.samples(run_id)
            if not got:
                return False
            return got[-1].captures >= 1 and got[-1].values.get("n_TA", 0) >= 1  # TA learned

        assert wait_until(learning, 60, interval=0.1), f"no learning: {tel.samples(run_id)[-1:]}"
        live = tel.samples(run_id)[-1]
        assert live.status == "running" and live.controller == "cm" and live.step > 0
        assert live.values["n_OD"] >= 0 and live.values["n_TA"] >= 1 and "w_OA" in live.values
        assert live.values["near_misses"] >= 0 and "near_misses" in live.counters
        assert live.plots["Weights"] == ["w_OA", "w_TS"]  # as the cm declares them
        status = _ok(s, keys.client_status(NAME), ClientStatus)
        assert [a.run_id for a in status.running] == [run_id]

        busy = _err(s, keys.run_start(NAME), encode_run(RunRequest(robot="r1")))
        assert busy.code == "busy" and run_id in busy.message

        stopped = _ok(s, keys.run_stop(NAME), RunStopped, encode_run(RunStop(run_id=run_id)))
        assert stopped == RunStopped(run_id=run_id, status="stopped")
        assert wait_until(lambda: tel.samples(run_id)[-1].status == "stopped", 5)
        samples = tel.samples(run_id)
        span = samples[-1].t - samples[0].t
        assert len(samples) <= 20 * span + 3, "telemetry above 20 Hz"
    finally:
        tel.close()

    summary = _summary(s, run_id)
    assert (summary.status, summary.source, summary.client) == ("stopped", "daemon", NAME)
    assert (summary.model, summary.ranger, summary.world, summary.seed) == (
        "realistic",
        "laser",
        "table2",
        5,
    )
    assert summary.operator == "t" and summary.has_state and summary.ended is not None
    assert summary.captures >= 1 and summary.steps >= live.step

    rec = _ok(s, keys.run_record(NAME, run_id), RunRecord)
    kinds = [e.kind for e in rec.events]
    assert kinds[0] == "reset" and kinds.count("collision") == summary.collisions
    assert kinds.count("capture") == summary.captures
    assert len(rec.curve) >= summary.collisions  # one point per capture/collision step
    assert rec.curve[-1][1:] == (summary.captures, summary.collisions)
    assert len(rec.trajectory) >= summary.steps // 5 - 1
    assert rec.metrics["controller"]["n_TA"] > 0

    data, err = _ask(s, keys.run_state(NAME, run_id))
    assert err is None
    path = tmp_path / "downloaded.state"
    path.write_bytes(data)
    cm = CoordinationModule.load(path)
    assert cm.od.size == rec.metrics["controller"]["n_OD"]
    assert cm.ta.size == rec.metrics["controller"]["n_TA"] > 0
    assert cm.collisions == summary.collisions

    # a second run starts from the first one's learned state, frozen
    run2 = _start(s, controller="cm", initial_state=run_id, learning=False, steps=30)
    assert wait_until(lambda: _summary(s, run2).status != "running", 30)
    s2 = _summary(s, run2)
    assert (s2.status, s2.initial_state, s2.learning, s2.steps) == ("finished", run_id, False, 30)
    data2, _ = _ask(s, keys.run_state(NAME, run2))
    path.write_bytes(data2)
    again = CoordinationModule.load(path)
    assert (again.od.size, again.ta.size) == (cm.od.size, cm.ta.size)  # frozen: nothing learned


def _raw(**fields: Any) -> bytes:
    return msgpack.packb({"v": 1, "type": "run_request", "robot": "r1", **fields})


def test_bad_requests_get_clear_error_replies_and_the_daemon_goes_on(rig: Rig) -> None:
    s = rig.session
    start_key = keys.run_start(NAME)
    cases = [
        (_raw(controller="telepathy"), "bad_request", "controller", "telepathy"),
        (_raw(steps=-5), "bad_request", "steps", ">= 0"),
        (_raw(robot="r9"), "unknown_robot", "robot", "r9"),
        (b"\xc1\xc1 not msgpack", "bad_request", None, "not a msgpack packet"),
        (msgpack.packb({"v": 1, "type": "run_stop"}), "bad_request", None, "expected"),
        (_raw(world="atlantis"), "bad_request", "world", "unknown shipped world 'atlantis'"),
        (_raw(initial_state="20000101T000000-00000000"), "not_found", "initial_state", "no "),
        (_raw(controller="oa", initial_state="x"), "bad_request", "initial_state", "no learned"),
    ]
    for payload, code, field, words in cases:
        e = _err(s, start_key, payload)
        assert (e.code, e.field) == (code, field), e
        assert words in e.message, e
    assert _err(s, keys.run_stop(NAME), encode_run(RunStop(run_id="nope"))).code == "not_found"
    assert _err(s, keys.run_stop(NAME), b"").field == "run_id"
    assert _err(s, keys.run_record(NAME, "nope")).code == "not_found"
    assert _err(s, keys.run_state(NAME, "nope")).code == "not_found"
    assert _err(s, keys.runs(NAME), msgpack.packb([1])).code == "bad_request"
    assert _ok(s, keys.runs(NAME), RunList).total == 0  # nothing was recorded
    # and a good request still works
    run_id = _start(s, controller="oa", steps=20)
    assert wait_until(lambda: _summary(s, run_id).status == "finished", 30)


def test_kill_9_of_the_daemon_mid_run_leaves_an_interrupted_run_and_a_loadable_state(
    rig: Rig, tmp_path: Path
) -> None:
    s = rig.session
    run_id = _start(s, controller="cm")
    state = rig.data / "states" / f"{run_id}.state"

    seen = [0]

    def checkpointed() -> bool:
        st = _ok(s, keys.client_status(NAME), ClientStatus)
        if not st.running:
            return False
        seen[0] = st.running[0].collisions + st.running[0].captures
        return seen[0] >= 2 and state.is_file()

    assert wait_until(checkpointed, 60, interval=0.1)
    kill9(rig.daemon)
    robot = RobotClient(s, "r1", name="watcher")
    try:  # the robot is free again: its holder's liveliness token went with the process
        assert wait_until(lambda: robot.wait_info().name == "r1" and _holder(robot) is None, 10)
    finally:
        robot.close()
    rig.daemon = _start_daemon(rig.port, rig.data)
    _wait_daemon(s, rig.daemon)
    summary = _summary(s, run_id)
    assert summary.status == "interrupted" and summary.ended is not None
    assert summary.collisions + summary.captures >= seen[0] and summary.has_state
    data, err = _ask(s, keys.run_state(NAME, run_id))
    assert err is None
    (tmp_path / "k.state").write_bytes(data)
    cm = CoordinationModule.load(tmp_path / "k.state")
    # the checkpoint holds at least every learning event seen before the kill
    assert cm.collisions + cm.captures >= seen[0]
    # and the new daemon runs again on the freed robot
    again = _start(s, controller="oa", steps=20)
    assert wait_until(lambda: _summary(s, again).status == "finished", 30)


def _holder(robot: RobotClient) -> object:
    return robot.stats().get("holder")


def test_kill_9_of_the_server_mid_run_pauses_and_the_run_resumes(rig: Rig) -> None:
    s = rig.session
    run_id = _start(s, controller="cm", model="realistic", ranger="sonar")
    st = lambda: _ok(s, keys.client_status(NAME), ClientStatus)  # noqa: E731
    assert wait_until(lambda: bool(st().running) and st().running[0].step > 200, 30)
    kill9(rig.server)
    time.sleep(1.5)
    before = st().running[0].step
    rig.server = start_server(rig.port, "--clock", "lockstep", "--world", "table1")
    assert wait_until(lambda: st().running[0].step > before + 200, 30), "the run did not resume"
    robot = RobotClient(s, "r1")
    try:  # the server came back as its command line says (ideal, laser): the run set it again
        info = robot.wait_info()
    finally:
        robot.close()
    assert info.model == "realistic" and [g.device for g in info.sensors] == ["sonar"]
    _ok(s, keys.run_stop(NAME), RunStopped, encode_run(RunStop(robot="r1")))
    rec = _ok(s, keys.run_record(NAME, run_id), RunRecord)
    assert rec.summary.status == "stopped" and rec.summary.server_losses == 1
    assert len(rec.pauses) == 1 and rec.pauses[0][1] is not None
    assert rec.pauses[0][0] < rec.pauses[0][1]
    kinds = [e.kind for e in rec.events]
    assert kinds.index("server_lost") < kinds.index("server_back") < kinds.index("reconfigured")
    data, err = _ask(s, keys.run_state(NAME, run_id))
    assert err is None and data


def test_a_cli_run_is_recorded_in_the_history_the_daemon_serves(rig: Rig) -> None:
    proc = subprocess.run(
        hsoc_cmd(
            "client",
            "--connect",
            endpoint(rig.port),
            "--data-dir",
            str(rig.data),
            "--controller",
            "oa",
            "--steps",
            "40",
            "--keep-going",
            "--name",
            "cli-one",
            "--json",
        ),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["status"] == "finished" and out["steps"] == 40
    summary = _summary(rig.session, out["run_id"])
    assert (summary.source, summary.client, summary.controller) == ("cli", "cli-one", "oa")
    assert (summary.status, summary.steps) == ("finished", 40)
    cli_only = _ok(rig.session, keys.runs(NAME), RunList, encode_run(RunQuery(source="cli")))
    assert [r.run_id for r in cli_only.runs] == [out["run_id"]]


def test_kill_9_of_a_cli_run_is_seen_by_the_running_daemon_as_interrupted(
    rig: Rig, tmp_path: Path
) -> None:
    s = rig.session
    cli = start(
        "client",
        "--connect",
        endpoint(rig.port),
        "--data-dir",
        str(rig.data),
        "--controller",
        "cm",
        "--steps",
        str(LONG),
        "--keep-going",
        "--name",
        "cli-doomed",
    )
    try:
        mine = encode_run(RunQuery(source="cli"))
        seen = [0]

        def learning() -> bool:
            runs = _ok(s, keys.runs(NAME), RunList, mine).runs
            if not runs:
                return False
            seen[0] = runs[0].collisions + runs[0].captures
            return seen[0] >= 1 and runs[0].has_state

        assert wait_until(learning, 60, interval=0.2), cli.stderr
        run_id = _ok(s, keys.runs(NAME), RunList, mine).runs[0].run_id
    finally:
        kill9(cli)
    robot = RobotClient(s, "r1", name="watcher")
    try:  # the robot is released (and stopped) at once: the CLI's control token went with it
        assert wait_until(lambda: _holder(robot) is None, 10)
    finally:
        robot.close()
    summary = _summary(s, run_id)  # no daemon restart: the listing itself finds the dead run
    assert (summary.status, summary.client, summary.source) == ("interrupted", "cli-doomed", "cli")
    data, err = _ask(s, keys.run_state(NAME, run_id))
    assert err is None
    (tmp_path / "c.state").write_bytes(data)
    cm = CoordinationModule.load(tmp_path / "c.state")
    assert cm.collisions + cm.captures >= seen[0]  # checkpointed at each of those events


@pytest.mark.parametrize("serve", [True, False])
def test_an_unusable_data_dir_is_refused_at_start_with_the_reason(
    tmp_path: Path, serve: bool
) -> None:
    not_a_dir = tmp_path / "file"
    not_a_dir.write_text("mine")
    args = ["--connect", endpoint(free_port()), "--data-dir", str(not_a_dir)]
    proc = subprocess.run(
        hsoc_cmd(*(["daemon", *args] if serve else ["client", *args, "--timeout", "1"])),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2, proc.stderr
    assert f"data dir {not_a_dir}: cannot create it" in proc.stderr
    assert not_a_dir.read_text() == "mine"
