"""hsoc through zenoh routers: one router, a chain of two, a router restart, auth, ACL, TLS, and a
stalled subscriber that must not slow the robot loop.

Every process is a real ``hsoc`` subprocess on loopback. A process in ``--zenoh-mode client``
never listens, so its only path to anything is the router it connects to.
"""

from __future__ import annotations

import contextlib
import json
import shlex
import shutil
import socket
import subprocess
import sys
import threading
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path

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
from hsoc.protocol import Cmd, Command, Sip, decode, encode, keys
from hsoc.protocol.runs import RunRequest, encode_run
from hsoc.protocol.zconf import ZenohOptions, open_session

EXAMPLES = ROOT / "examples"
LOCKSTEP = ("--world", "table2", "--model", "realistic", "--clock", "lockstep")
COMPARED = ("captures", "collisions", "steps", "final_pose")
USERS = "robot:robot-secret\noperator:operator-secret\nviewer:viewer-secret\n"


def wait_port(port: int, timeout: float = 10.0) -> None:
    def up() -> bool:
        with socket.socket() as s:
            return s.connect_ex(("127.0.0.1", port)) == 0

    assert wait_until(up, timeout), f"nothing listens on port {port}"


@contextlib.contextmanager
def router(port: int, *args: str) -> Iterator[subprocess.Popen[str]]:
    proc = start("router", "--listen", endpoint(port), *args)
    try:
        wait_port(port)
        yield proc
    finally:
        stop(proc)


def client_run(*args: str, timeout: float = 90.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        hsoc_cmd("client", *args),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def client_json(*args: str) -> dict[str, object]:
    proc = client_run("--json", *args)
    assert proc.returncode == 0, f"client failed ({proc.returncode}):\n{proc.stderr}"
    result: dict[str, object] = json.loads(proc.stdout.strip().splitlines()[-1])
    return result


def compared(r: dict[str, object]) -> dict[str, object]:
    return {k: r[k] for k in COMPARED}


def via(port: int, *creds: str) -> tuple[str, ...]:
    """Client-mode options: the router on ``port`` is the only path."""
    return ("--zenoh-mode", "client", "--connect", endpoint(port), *creds)


def stats_via(port: int, robot: str = "r1", *creds: str) -> dict[str, object]:
    user = creds[1] if creds else None
    password = creds[3] if creds else None
    opts = ZenohOptions(mode="client", connect=[endpoint(port)], user=user, password=password)
    s = open_session(opts)
    try:
        for reply in s.get(keys.stats(robot), timeout=3.0):
            if reply.ok is not None:
                data: dict[str, object] = msgpack.unpackb(reply.ok.payload.to_bytes())
                return data
        raise AssertionError(f"no stats reply from {robot} via port {port}")
    finally:
        s.close()


def stats_or_empty(port: int) -> dict[str, object]:
    """The stats, or {} while the server is not reachable yet (for wait_until)."""
    try:
        return stats_via(port)
    except AssertionError:
        return {}


def test_lockstep_through_one_router_gives_the_peer_to_peer_numbers() -> None:
    r_port, direct = free_port(), free_port()
    with router(r_port):
        server = start(
            "server", "sim", *LOCKSTEP, "--listen", endpoint(direct), "--connect", endpoint(r_port)
        )
        try:
            run = ("--controller", "ts", "--steps", "400", "--seed", "3")
            p2p = client_json("--connect", endpoint(direct), *run)
            routed = client_json(*via(r_port), *run)
            assert compared(routed) == compared(p2p)
            assert p2p["collisions"], "the run did something worth comparing"
        finally:
            stop(server)


def test_lockstep_through_a_chain_of_two_routers() -> None:
    a, b, direct = free_port(), free_port(), free_port()
    with router(a), router(b, "--connect", endpoint(a)):
        # the server hangs off router A only, the client off router B only: client -> B -> A
        server = start("server", "sim", *LOCKSTEP, *via(a))
        try:
            run = ("--controller", "ts", "--steps", "300", "--seed", "4")
            chained = client_json(*via(b), *run, "--timeout", "20")
            assert chained["steps"] == 300
        finally:
            stop(server)
        reference = start("server", "sim", *LOCKSTEP, "--listen", endpoint(direct))
        try:
            p2p = client_json("--connect", endpoint(direct), *run, "--timeout", "20")
        finally:
            stop(reference)
        assert compared(chained) == compared(p2p)


def dashboard_robot(http: int, rid: str = "r1") -> dict[str, object]:
    """The dashboard's row for ``rid`` (``{}`` while it lists no such robot or is not up)."""
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{http}/api/robots", timeout=2) as r:
            rows = json.load(r)
    except OSError:
        return {}
    return next((row for row in rows if row.get("id") == rid), {})


def test_router_restart_everything_reconnects_and_the_client_finishes() -> None:
    """Server, client and dashboard all behind one router, which is SIGKILLed mid-run and
    restarted: every one of them reconnects by itself."""
    port = free_port()
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        http = sock.getsockname()[1]
    rt = start("router", "--listen", endpoint(port))
    server = client = web = None
    try:
        wait_port(port)
        server = start(
            "server", "sim", "--world", "table1", "--clock", "realtime", "--speedup", "5",
            *via(port),
        )  # fmt: skip
        web = start(
            "web", "--host", "127.0.0.1", "--port", str(http), "--token", "ops:router-restart",
            *via(port),
        )  # fmt: skip
        client = start(
            "client", *via(port), "--controller", "oa", "--steps", "500", "--json",
            "--timeout", "20", "--name", "survivor",
        )  # fmt: skip
        # mid-run: the client holds control and has been steering for a while (not still
        # waiting for its OPEN's answer, which a router restart would lose)
        assert wait_until(
            lambda: (
                (st := stats_or_empty(port)).get("holder") == "survivor"
                and int(st.get("commands", 0)) > 50
            ),  # type: ignore[call-overload]
            20,
        )
        steps_before = stats_via(port)["steps"]
        assert wait_until(lambda: dashboard_robot(http).get("holder") == "survivor", 10)
        kill9(rt)
        time.sleep(1.0)
        rt = start("router", "--listen", endpoint(port))
        out, err = finish(client, 90)
        assert client.returncode == 0, err
        result = json.loads(out.strip().splitlines()[-1])
        assert result["steps"] == 500
        assert result["server_losses"] >= 1, err
        assert "server lost" in err and "server is back" in err
        assert server.poll() is None, "the server died with the router"
        after = stats_via(port)  # the server's session came back through the new router
        assert int(after["steps"]) > int(steps_before)  # type: ignore[call-overload]
        # the dashboard's session came back too: it shows the robot live again, past the restart
        assert wait_until(
            lambda: (
                (row := dashboard_robot(http)).get("last_sip_age_s") is not None
                and float(row["last_sip_age_s"]) < 1.0  # type: ignore[arg-type]
                and int(row.get("step") or 0) > int(steps_before)
            ),  # type: ignore[call-overload]
            15,
        ), dashboard_robot(http)
    finally:
        if web is not None:
            stop(web)
        for p in (client, server):
            if p is not None and p.poll() is None:
                kill9(p)
        stop(rt)


@pytest.fixture
def users(tmp_path: Path) -> Path:
    f = tmp_path / "users.txt"
    f.write_text(USERS)
    return f


def test_with_auth_only_nodes_with_credentials_join(users: Path) -> None:
    port = free_port()
    with router(port, "--credentials", str(users)):
        robot_creds = ("--user", "robot", "--password", "robot-secret")
        server = start("server", "sim", *LOCKSTEP, *via(port, *robot_creds))
        try:
            run = ("--controller", "ts", "--steps", "50", "--timeout", "3")
            # a client-mode node without credentials: the router refuses its link
            bare = client_run(*via(port), *run)
            assert bare.returncode != 0
            assert "Unable to connect" in bare.stderr and "--user/--password" in bare.stderr
            # wrong password: the same
            wrong = client_run(*via(port, "--user", "operator", "--password", "nope"), *run)
            assert wrong.returncode != 0 and "Unable to connect" in wrong.stderr
            # a peer without credentials opens (zenoh retries in the background) but is never
            # linked: its query gets no reply
            peer = client_run("--connect", endpoint(port), *run)
            assert peer.returncode == 2 and "no server answered" in peer.stderr
            ok = client_json(
                *via(port, "--user", "operator", "--password", "operator-secret"), *run
            )
            assert ok["steps"] == 50
        finally:
            stop(server)


def _as(port: int, user: str) -> zenoh.Session:
    return open_session(
        ZenohOptions(mode="client", connect=[endpoint(port)], user=user, password=f"{user}-secret")
    )


def _forge(port: int, users: list[str], stop_at: threading.Event) -> threading.Thread:
    """Sessions of ``users`` that forge robot state and other clients' commands, announce a
    daemon and a robot of their own, until ``stop_at``."""
    sip = encode(Sip(seq=10**6, t=0.0, x=1.0, y=1.0, th=0.0))

    def run() -> None:
        sessions = [_as(port, u) for u in users]
        try:
            toks = [
                t
                for s in sessions
                for t in (
                    s.liveliness().declare_token(keys.client_alive("fake")),
                    s.liveliness().declare_token(keys.alive("r9")),
                )
            ]
            n = 0
            while not stop_at.is_set():
                for u, s in zip(users, sessions, strict=True):
                    s.put(keys.sip("r1"), sip)
                    s.put(keys.cmd("r1", "lab.x"), encode(Command(Cmd.E_STOP, None, n=n)))
                    if u == "viewer":  # its own key: an E-stop, then take control
                        s.put(keys.cmd("r1", u), encode(Command(Cmd.E_STOP, None, n=n)))
                        s.put(keys.cmd("r1", u), encode(Command(Cmd.OPEN, None, n=n)))
                n += 1
                time.sleep(0.01)
            del toks
        finally:
            for s in sessions:
                s.close()

    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


def test_role_acl_lets_the_system_run_and_stops_every_forgery(tmp_path: Path) -> None:
    """The shipped role ACL (examples/acl-roles.json5) on a router: a robot server, a runs
    daemon and an operator's lockstep runs work through it, and while a viewer and another
    operator forge SIPs, E-stop as someone else and announce a fake daemon and robot, the run
    is step for step the quiet one and none of the forgeries is seen."""
    users = tmp_path / "users.txt"
    names = ("robot", "lab", "operator", "viewer", "web")
    users.write_text("".join(f"{u}:{u}-secret\n" for u in names))
    port = free_port()
    with router(port, "--credentials", str(users), "--acl", str(EXAMPLES / "acl-roles.json5")):
        server = start(
            "server", "sim", *LOCKSTEP, *via(port, "--user", "robot", "--password", "robot-secret")
        )
        daemon = start(
            "daemon", "--data-dir", str(tmp_path / "data"),
            *via(port, "--user", "lab", "--password", "lab-secret"),
        )  # fmt: skip
        op = ("--user", "operator", "--password", "operator-secret")
        run = ("--controller", "ts", "--steps", "150", "--data-dir", str(tmp_path / "op"))
        viewer = _as(port, "viewer")
        try:
            quiet = client_json(*via(port, *op), *run)
            stop_at = threading.Event()
            forger = _forge(port, ["viewer", "web"], stop_at)
            seen_sips: list[int] = []
            sub = viewer.declare_subscriber(
                keys.sip("r1"), lambda s: seen_sips.append(decode(s.payload.to_bytes(), Sip).seq)
            )
            try:
                loud = client_json(*via(port, *op), *run)
                # a viewer may read the daemon's status but not start a run
                assert wait_until(
                    lambda: any(r.ok for r in viewer.get(keys.client_status("lab"), timeout=1)), 20
                )
                req = encode_run(RunRequest(robot="r1", controller="ts", steps=20))
                assert not list(viewer.get(keys.run_start("lab"), payload=req, timeout=1.5))
                alive = _tokens(viewer, keys.client_alive("*"))
                robots = _tokens(viewer, keys.ALL_ROBOTS_ALIVE)
            finally:
                stop_at.set()
                forger.join(10)
                sub.undeclare()
            assert compared(loud) == compared(quiet)
            assert seen_sips and max(seen_sips) < 10**6, "a forged SIP reached a subscriber"
            assert alive == ["@hsoc/client/lab"] and robots == ["@hsoc/robot/r1"]
            st = stats_via(port, "r1", *op)
            assert st["by_cmd"].get("E_STOP", 0) == 0 and st["bad_senders"] == 0, st  # type: ignore[union-attr]
            # the operator starts a run through the daemon: it runs, as lab.<run>
            started = [r for r in _as_get(port, "operator", keys.run_start("lab"), req) if r]
            assert started, "the operator could not start a run"
        finally:
            viewer.close()
            stop(daemon)
            stop(server)


def _tokens(s: zenoh.Session, expr: str) -> list[str]:
    return sorted(str(r.ok.key_expr) for r in s.liveliness().get(expr, timeout=1.5) if r.ok)


def _as_get(port: int, user: str, key: str, payload: bytes) -> list[bytes]:
    s = _as(port, user)
    try:
        return [r.ok.payload.to_bytes() for r in s.get(key, payload=payload, timeout=10) if r.ok]
    finally:
        s.close()


@pytest.mark.skipif(shutil.which("openssl") is None, reason="needs the openssl CLI for test certs")
def test_tls_router_needs_the_right_ca(tmp_path: Path) -> None:
    def ssl(*args: str) -> None:
        subprocess.run(["openssl", *args], cwd=tmp_path, check=True, capture_output=True)

    ssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "ca.key", "-out", "ca.pem",
        "-days", "1", "-subj", "/CN=hsoc-test-ca")  # fmt: skip
    ssl("req", "-newkey", "rsa:2048", "-nodes", "-keyout", "router.key", "-out", "router.csr",
        "-subj", "/CN=localhost")  # fmt: skip
    (tmp_path / "ext.cnf").write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n")
    ssl("x509", "-req", "-in", "router.csr", "-CA", "ca.pem", "-CAkey", "ca.key",
        "-CAcreateserial", "-out", "router.pem", "-days", "1", "-extfile", "ext.cnf")  # fmt: skip
    port = free_port()
    tls = f"tls/127.0.0.1:{port}"
    ca = ("--tls-ca", str(tmp_path / "ca.pem"))
    rt = start("router", "--listen", tls, "--tls-cert", str(tmp_path / "router.pem"),
               "--tls-key", str(tmp_path / "router.key"))  # fmt: skip
    server = None
    try:
        wait_port(port)
        server = start("server", "sim", *LOCKSTEP, "--zenoh-mode", "client", "--connect", tls, *ca)
        run = ("--controller", "ts", "--steps", "50", "--timeout", "10")
        ok = client_json("--zenoh-mode", "client", "--connect", tls, *ca, *run)
        assert ok["steps"] == 50
        no_ca = client_run("--zenoh-mode", "client", "--connect", tls, *run)
        assert no_ca.returncode != 0 and "Unable to connect" in no_ca.stderr
    finally:
        if server is not None:
            stop(server)
        stop(rt)


STALLED_SUBSCRIBER = """
import sys, time, zenoh
from hsoc.protocol.zconf import ZenohOptions, open_session
s = open_session(ZenohOptions(connect=[sys.argv[1]]))
# a FIFO of one that is never read: once full, it blocks this session's whole receive path
subs = [s.declare_subscriber(k, zenoh.handlers.FifoChannel(1))
        for k in ("hsoc/robot/r1/sip", "hsoc/robot/r1/ranges/*", "hsoc/robot/r1/event")]
print("stalled", flush=True)
time.sleep(3600)
"""


def _cycle_rate(port: int, seconds: float) -> float:
    with session_to(port) as s:
        robot = RobotClient(s, "r1")
        try:
            a = robot.stats()
            t0 = time.monotonic()
            time.sleep(seconds)
            b = robot.stats()
        finally:
            robot.close()
    return (int(b["steps"]) - int(a["steps"])) / (time.monotonic() - t0)


def test_a_stalled_subscriber_does_not_slow_the_robot_loop() -> None:
    """A viewer that never reads (its FIFO full, its session's receive path blocked) linked
    straight to the server must not change the server's cycle rate: realtime telemetry is DROP.

    At 500 Hz (3 kB scans) this discriminates: with the server's telemetry forced to BLOCK (a
    throw-away patch of server.core, in-process), the same stall brought it from 500 to ~220
    cycles/s within 4 s, measured while writing this test.
    Through a router the stall did not reach the server even with BLOCK (the router absorbs it),
    so the direct link is the case worth testing.
    """
    port = free_port()
    server = start_server(
        port, "--world", "table1", "--clock", "realtime", "--speedup", "50", "--watchdog", "0"
    )
    stalled = None
    try:
        with session_to(port) as s:
            probe = RobotClient(s, "r1")
            probe.wait_info(timeout=15)
            probe.close()
        before = _cycle_rate(port, 2.0)
        assert before > 250, before  # 500 Hz nominal
        stalled = subprocess.Popen(
            [sys.executable, "-c", STALLED_SUBSCRIBER, endpoint(port)],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
        assert stalled.stdout is not None and stalled.stdout.readline().strip() == "stalled"
        time.sleep(1.0)  # its FIFOs are full by now
        during = _cycle_rate(port, 4.0)
        assert during >= 0.8 * before, (before, during)
        assert stalled.poll() is None
    finally:
        if stalled is not None:
            kill9(stalled)
        stop(server)


def test_the_readmes_router_example_runs_as_written(tmp_path: Path) -> None:
    """README's router and client lines, with only the address changed (this machine's
    loopback and a free port for tcp/0.0.0.0:7447 and tcp/hub:7447): the shipped credentials
    and role ACL admit a robot server and the operator's run."""
    lines = [
        ln.split("#", 1)[0].strip()
        for ln in (ROOT / "README.md").read_text().splitlines()
        if ln.startswith(("hsoc router ", "hsoc client --robot r1 --zenoh-mode client"))
    ]
    assert len(lines) == 2, lines
    port = free_port()
    here = f"tcp/127.0.0.1:{port}"
    router_argv, client_argv = (
        shlex.split(ln.replace("tcp/0.0.0.0:7447", here).replace("tcp/hub:7447", here))[1:]
        for ln in lines
    )
    proc = start(*router_argv)
    try:
        wait_port(port)
        robot = ("--user", "robot", "--password", "robot-secret")
        server = start("server", "sim", "--clock", "lockstep", *via(port, *robot))
        try:
            got = client_run(*client_argv[1:], "--json", "--data-dir", str(tmp_path), timeout=120)
        finally:
            stop(server)
    finally:
        stop(proc)
    assert got.returncode == 0, got.stderr[-2000:]
    assert json.loads(got.stdout.strip().splitlines()[-1])["steps"] == 300
