"""The command-line contract: `hsoc up` and lockstep determinism in one process and across two."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import sqlite3
import subprocess
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from zenoh_helpers import (
    ROOT,
    endpoint,
    finish,
    free_port,
    hsoc_cmd,
    run_client,
    start,
    start_server,
    stop,
    wait_until,
)

from hsoc.client.daemon import RunConfig, run_controller
from hsoc.client.robot import RobotClient
from hsoc.controller.oa import ObstacleAvoidance
from hsoc.controller.ts import TargetSeeking
from hsoc.protocol.zconf import ZenohOptions, open_session
from hsoc.server.core import RobotServer
from hsoc.server.sim import Simulator, load_world
from hsoc.server.simbackend import SimBackend

#: the ``tmpfs`` fixture of tests/conftest.py
Tmpfs = Callable[[Path, str], contextlib.AbstractContextManager[Path]]


def test_up_runs_simulator_and_client_and_reports_progress() -> None:
    port = free_port()
    proc = subprocess.run(
        hsoc_cmd(
            "up",
            "--once",
            "--steps",
            "150",
            "--speedup",
            "50",
            "--controller",
            "blend",
            "--listen",
            endpoint(port),
        ),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "hsoc up: robot r1" in out
    last = out.strip().splitlines()[-1]
    assert last.startswith("step    150") and "captures" in last and "collisions" in last


def test_up_with_the_planner_and_a_known_map_records_the_planned_controller(
    tmp_path: object,
) -> None:
    """``hsoc up --planner gradient --map trap`` in ``trap``: the run acts as ``cm+gradient``,
    its grid seeded with the world's map, and its record keeps the plan."""
    from hsoc.client.history import History

    port = free_port()
    proc = subprocess.run(
        hsoc_cmd(
            "up",
            "--once",
            "--no-web",
            "--steps",
            "150",
            "--speedup",
            "50",
            "--world",
            "trap",
            "--planner",
            "gradient",
            "--map",
            "trap",
            "--json",
            "--data-dir",
            str(tmp_path),
            "--listen",
            endpoint(port),
        ),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=90,
    )
    assert proc.returncode == 0, proc.stderr
    assert "controller cm+gradient" in proc.stdout
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    record = History(str(tmp_path)).record(summary["run_id"])
    assert record is not None and record.summary.controller == "cm+gradient"
    plans = [e for e in record.events if e.kind == "plan"]
    assert plans and "map" in plans[-1].data
    bad = subprocess.run(
        hsoc_cmd("up", "--once", "--map", "trap", "--listen", endpoint(free_port())),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert bad.returncode == 2 and "add --planner gradient" in bad.stderr


def test_up_by_default_runs_the_learning_controller_run_after_run(tmp_path: object) -> None:
    """The main job: CM in table3, each run going on from the state the last one learned (the
    next run starts the moment the last one ends, so the robot must be let go of in time)."""
    from zenoh_helpers import start

    up = start(
        "up", "--no-web", "--steps", "200", "--speedup", "20", "--data-dir", str(tmp_path),
        "--listen", endpoint(free_port()), log_level="warning",
    )  # fmt: skip
    try:
        assert up.stdout is not None
        chained = []
        for _ in range(400):
            line = up.stdout.readline()
            if line.startswith("hsoc up: robot"):
                assert "world table3" in line and "controller cm" in line, line
            if "from the state learned in run" in line:
                chained.append(line.rsplit(" ", 1)[-1].strip())
                if len(chained) == 3:
                    break
        assert len(chained) == 3 and len(set(chained)) == 3, chained
    finally:
        _, err = stop(up)
    assert "run not started" not in err, err[-2000:]
    from hsoc.client.history import History

    h = History(str(tmp_path))
    try:
        got = [h.summary(r) for r in chained]
    finally:
        h.close()
    assert all(s is not None and s.status == "finished" and s.has_state for s in got), got
    assert got[-1] is not None and got[-1].initial_state == chained[-2]  # each from the last


def test_client_without_server_fails_clearly() -> None:
    port = free_port()
    proc = subprocess.run(
        hsoc_cmd("client", "--connect", endpoint(port), "--timeout", "1.5", "--steps", "10"),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert proc.returncode == 2
    assert "no server answered" in proc.stderr


def test_bad_world_is_refused_with_file_and_reason(tmp_path: object) -> None:
    bad = tmp_path / "bad.toml"  # type: ignore[operator]
    bad.write_text('name = "bad"\nsize = [10, -1]\n')
    proc = subprocess.run(
        hsoc_cmd("server", "sim", "--world", str(bad), "--listen", endpoint(free_port())),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert proc.returncode != 0
    assert "bad.toml" in proc.stderr and "size" in proc.stderr


def _in_process(world: str, ctl: str, steps: int, seed: int) -> dict[str, object]:
    session = open_session(ZenohOptions(listen=[], connect=[]))
    stop_ev = threading.Event()
    try:
        sim = Simulator(load_world(world), ranger="laser", model="realistic")
        server = RobotServer(session, "r1", SimBackend(sim), clock="lockstep")
        t = threading.Thread(target=server.run, args=(stop_ev,))
        t.start()
        try:
            robot = RobotClient(session, "r1")
            robot.wait_info()
            controller = ObstacleAvoidance() if ctl == "oa" else TargetSeeking()
            r = run_controller(robot, controller, RunConfig(steps=steps, seed=seed))
            robot.close()
        finally:
            stop_ev.set()
            t.join(5)
    finally:
        session.close()
    return r.summary()


def test_same_seed_same_numbers_in_one_process_and_across_two() -> None:
    """Lockstep runs are deterministic: the transport does not change a single number."""
    port = free_port()
    proc = start_server(port, "--world", "table2", "--model", "realistic", "--clock", "lockstep")
    try:
        for seed in (3, 4):
            a = _in_process("table2", "ts", 800, seed)
            b = run_client(port, "--controller", "ts", "--steps", "800", "--seed", str(seed))
            keys = ("captures", "collisions", "steps", "final_pose")
            assert {k: a[k] for k in keys} == {
                k: (tuple(b[k]) if k == "final_pose" else b[k])
                for k in keys  # type: ignore[arg-type]
            }
            assert a["collisions"]  # the run did something worth comparing
    finally:
        stop(proc)


def test_progress_log_skips_repeats_and_the_lines_before_the_first_step(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Off a terminal (a pipe, a log file) the progress is a line per report, but a report that
    would print the line before it again, or comes before the run's first step (its target count
    still unknown), prints nothing; the final line is printed unless it is already the last."""
    from types import SimpleNamespace

    from hsoc.commands.client import Progress as _Progress

    def run(steps: int, captures: int, total: int | None = 15) -> SimpleNamespace:
        return SimpleNamespace(steps=steps, captures=captures, collisions=0, targets_total=total)

    p = _Progress(enabled=True, interval=0.0)
    for r in (run(0, 0, None), run(10, 0), run(10, 0), run(21, 1), run(21, 1)):
        p(r)
    p.finish(run(21, 1))
    lines = capsys.readouterr().out.splitlines()
    assert lines == [
        "step     10  captures    0/15  collisions    0",
        "step     21  captures    1/15  collisions    0",
    ]
    p.finish(run(30, 2))
    assert capsys.readouterr().out == "step     30  captures    2/15  collisions    0\n"
    quiet = _Progress(enabled=False, interval=0.0)
    quiet(run(5, 0))
    quiet.finish(run(5, 0))
    assert capsys.readouterr().out == ""


def test_rust_log_turns_on_zenohs_own_log_on_stdout_without_colour_codes() -> None:
    """Zenoh's log is silent unless RUST_LOG asks (zenoh's own convention); off a terminal
    its lines carry no colour codes."""

    def first_lines(env: dict[str, str]) -> str:
        port = free_port()
        proc = subprocess.Popen(
            hsoc_cmd("server", "sim", "--listen", f"tcp/127.0.0.1:{port}", "--clock", "lockstep"),
            cwd=ROOT,
            env={k: v for k, v in {**os.environ, **env}.items() if v},  # "": unset
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
        time.sleep(1.5)
        out, err = stop(proc)
        assert proc.returncode == 0, err
        return out

    plain = first_lines({"RUST_LOG": "", "NO_COLOR": ""})
    assert "zenoh::" not in plain and "serving" in plain
    logged = first_lines({"RUST_LOG": "info", "NO_COLOR": ""})
    assert "INFO" in logged and "zenoh::net::runtime" in logged, logged
    assert "\x1b[" not in logged


def test_rust_log_leaves_a_json_result_alone() -> None:
    port = free_port()
    server = start_server(port, "--clock", "lockstep")
    try:
        proc = subprocess.run(
            hsoc_cmd("client", "--connect", endpoint(port), "--json", "--steps", "20"),
            cwd=ROOT,
            env={**os.environ, "RUST_LOG": "info"},
            capture_output=True,
            text=True,
            timeout=120,
        )
    finally:
        stop(server)
    assert proc.returncode == 0, proc.stderr
    assert "RUST_LOG ignored with --json" in proc.stderr
    assert "zenoh::" not in proc.stdout
    assert json.loads(proc.stdout.strip().splitlines()[-1])["steps"] == 20


def _recorded_steps(db: Path) -> int:
    """The steps the history at ``db`` has recorded for its run so far (0: none yet)."""
    if not db.exists():
        return 0
    try:
        with contextlib.closing(sqlite3.connect(f"file:{db}?mode=ro", uri=True)) as c:
            row = c.execute("SELECT MAX(steps) FROM runs").fetchone()
    except sqlite3.Error:
        return 0
    return int(row[0] or 0) if row else 0


def test_a_run_whose_record_cannot_be_written_exits_4_and_says_so(
    tmp_path: Path, tmpfs: Tmpfs
) -> None:
    """Issue 30, finding 10: a run finished with exit 0 while its history said "interrupted"
    (the last write failed on a full disk), and neither the exit status nor the JSON told."""
    if os.geteuid() != 0:
        pytest.skip("needs root to mount a small tmpfs")
    port = free_port()
    server = start_server(port, "--clock", "lockstep")
    client = None
    try:
        with tmpfs(tmp_path / "small", "size=2m") as d:
            client = start(
                "client", "--connect", endpoint(port), "--controller", "oa", "--steps", "20000",
                "--keep-going", "--data-dir", str(d), "--json",
            )  # fmt: skip
            # the run is recorded and under way (its first rows written) before the disk fills
            assert wait_until(lambda: _recorded_steps(d / "history.sqlite") > 20, 60), "no run"
            with open(d / "filler", "wb") as f, contextlib.suppress(OSError):
                while True:
                    f.write(b"\0" * 65536)
                    f.flush()
            out, err = finish(client, 120)
            rc, client = client.returncode, None
        assert rc == 4, (rc, err[-2000:])
        result = json.loads(out.strip().splitlines()[-1])
        assert result["status"] == "finished" and result["steps"] == 20000, result
        assert result["recorded"] is False and result["record_error"], result
        assert "record could not be written" in err, err[-2000:]
    finally:
        if client is not None:
            stop(client)
        stop(server)


def test_ctrl_c_of_a_client_says_what_was_recorded_and_exits_130(tmp_path: Path) -> None:
    """A client interrupted by Ctrl-C exited 0 and did not say what was recorded."""
    port = free_port()
    server = start_server(port, "--world", "table3", "--clock", "lockstep")
    data = tmp_path / "data"
    state = tmp_path / "cm.npz"
    client = start(
        "client", "--connect", endpoint(port), "--controller", "cm", "--steps", "0",
        "--keep-going", "--data-dir", str(data), "--state", str(state), "--json",
    )  # fmt: skip
    try:

        def steps_recorded() -> bool:
            db = data / "history.sqlite"
            if not db.exists():
                return False
            with contextlib.closing(sqlite3.connect(db)) as c:
                try:
                    return bool(c.execute("select count(*) from runs").fetchone()[0])
                except sqlite3.Error:
                    return False

        assert wait_until(steps_recorded, 60), "the run never started"
        time.sleep(1.0)
        os.killpg(client.pid, signal.SIGINT)
        out, err = finish(client, 30)
    finally:
        stop(server)
    assert client.returncode == 130, err[-2000:]
    line = [ln for ln in err.splitlines() if "SIGINT: run" in ln]
    assert line and "recorded as stopped in" in line[0] and str(state) in line[0], err[-2000:]
    result = json.loads(out.strip().splitlines()[-1])
    assert result["status"] == "stopped" and result["recorded"] is True
    assert state.exists()
