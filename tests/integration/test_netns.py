"""Several hosts: a router, a simulator and a learning client on three network namespaces.

The test builds its own little network -- three namespaces joined by veth pairs, addresses
10.77.x.y/24 that exist only inside them -- and runs each process on its own "host" with
``ip netns exec``::

    sim 10.77.1.2 ---- 10.77.1.1  router  10.77.2.1 ---- 10.77.2.2 client

The simulator and the client are on different subnets with no IP route between them (namespaces
do not forward), so every message between them goes through the router process. A learning (cm)
run goes end to end in lockstep, and the same run without the router in between gives the same
numbers. Skipped, saying why, only where the machine refuses namespaces (not root, no
CAP_NET_ADMIN, no iproute2).

A second test runs docs/DEPLOY.md as written: the example zenoh files of examples/deploy/ (auth
on, the viewers' ACL) on four hosts, the dashboard on the fourth, listing the robot and refusing
the viewer's commands.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from zenoh_helpers import ROOT, kill9, stop

HSOC = str(Path(sys.executable).with_name("hsoc"))
PORT = 7447
#: Prints whether a TCP connection to ``argv[1]:argv[2]`` opens from where it runs.
REACH = """
import socket, sys
try:
    socket.create_connection((sys.argv[1], int(sys.argv[2])), timeout=2).close()
    print("reached")
except OSError:
    print("unreachable")
"""


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=check, timeout=20)


def _refusal() -> str | None:
    """Why namespaces cannot be used here, or None when they can."""
    if shutil.which("ip") is None:
        return "iproute2's `ip` is not installed (apt-get install iproute2)"
    probe = f"hsocprobe{os.getpid()}"
    r = _ip("netns", "add", probe, check=False)
    if r.returncode != 0:
        return f"this machine refuses network namespaces: `ip netns add` said {r.stderr.strip()!r}"
    _ip("netns", "del", probe, check=False)
    return None


REFUSAL = _refusal()
pytestmark = pytest.mark.skipif(REFUSAL is not None, reason=REFUSAL or "")


class Net:
    """Namespaces named with this process's id (so parallel runs cannot clash), removed after."""

    def __init__(self) -> None:
        self.tag = f"h{os.getpid() % 100000}"
        self.spaces: list[str] = []

    def ns(self, name: str) -> str:
        full = f"{self.tag}{name}"
        _ip("netns", "add", full)
        self.spaces.append(full)
        _ip("-n", full, "link", "set", "lo", "up")
        return full

    def link(self, a: str, addr_a: str, b: str, addr_b: str, name: str) -> None:
        """A veth pair between namespaces ``a`` and ``b`` with /24 addresses on each end."""
        ea, eb = f"{self.tag}{name}a", f"{self.tag}{name}b"  # at most 15 characters
        _ip("link", "add", ea, "netns", a, "type", "veth", "peer", "name", eb, "netns", b)
        for ns, dev, addr in ((a, ea, addr_a), (b, eb, addr_b)):
            _ip("-n", ns, "addr", "add", f"{addr}/24", "dev", dev)
            _ip("-n", ns, "link", "set", dev, "up")

    def close(self) -> None:
        for ns in self.spaces:
            _ip("netns", "del", ns, check=False)
        self.spaces = []


@contextlib.contextmanager
def network(dashboard: bool = False) -> Iterator[tuple[Net, str, str, str, str | None]]:
    net = Net()
    try:
        rt, sim, cli = net.ns("rt"), net.ns("sim"), net.ns("cli")
        net.link(rt, "10.77.1.1", sim, "10.77.1.2", "s")
        net.link(rt, "10.77.2.1", cli, "10.77.2.2", "c")
        dash = None
        if dashboard:
            dash = net.ns("web")
            net.link(rt, "10.77.3.1", dash, "10.77.3.2", "w")
        yield net, rt, sim, cli, dash
    finally:
        net.close()


def in_ns(ns: str, *args: str, data: Path) -> subprocess.Popen[str]:
    return subprocess.Popen(
        ["ip", "netns", "exec", ns, HSOC, "--log-level", "info", *args],
        cwd=ROOT,
        env={**os.environ, "PYTHONUNBUFFERED": "1", "HSOC_DATA": str(data)},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def wait_line(proc: subprocess.Popen[str], text: str, timeout: float = 20.0) -> None:
    """Read ``proc``'s stdout until a line contains ``text``."""
    assert proc.stdout is not None
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if text in line:
            return
        if not line and proc.poll() is not None:
            raise AssertionError(f"process exited ({proc.returncode}): {proc.stderr.read()}")  # type: ignore[union-attr]
    raise AssertionError(f"no {text!r} from the process within {timeout} s")


def run_client(ns: str, *args: str, data: Path) -> dict[str, object]:
    proc = in_ns(ns, "client", "--json", *args, data=data)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, f"client failed ({proc.returncode}):\n{err}"
    result: dict[str, object] = json.loads(out.strip().splitlines()[-1])
    return result


def test_learning_run_across_three_hosts_through_a_router(tmp_path: Path) -> None:
    lockstep = ("--world", "table1", "--model", "realistic", "--clock", "lockstep", "--seed", "0")
    run = ("--controller", "cm", "--steps", "300", "--seed", "7", "--keep-going", "--timeout", "20")
    with network() as (net, rt, sim_ns, cli_ns, _):
        procs: list[subprocess.Popen[str]] = []
        try:
            router = in_ns(
                rt, "router", "--listen", f"tcp/10.77.1.1:{PORT}", "--listen",
                f"tcp/10.77.2.1:{PORT}", data=tmp_path,
            )  # fmt: skip
            procs.append(router)
            wait_line(router, "hsoc router:")
            # the simulator is a peer that listens on its own host and connects to the router:
            # zenoh gossips its locator to the client, which cannot reach it, so the router routes
            server = in_ns(
                sim_ns, "server", "sim", *lockstep, "--listen", f"tcp/10.77.1.2:{PORT}",
                "--connect", f"tcp/10.77.1.1:{PORT}", data=tmp_path,
            )  # fmt: skip
            procs.append(server)
            wait_line(server, "serving")
            # the client's host cannot reach the simulator: no route between the two subnets
            probe = subprocess.run(
                [
                    "ip",
                    "netns",
                    "exec",
                    cli_ns,
                    sys.executable,
                    "-c",
                    REACH,
                    "10.77.1.2",
                    str(PORT),
                ],
                capture_output=True,
                text=True,
                timeout=20,
            )
            assert probe.stdout.strip() == "unreachable", probe.stdout + probe.stderr
            probe = subprocess.run(
                ["ip", "netns", "exec", rt, sys.executable, "-c", REACH, "10.77.1.2", str(PORT)],
                capture_output=True,
                text=True,
                timeout=20,
            )
            assert probe.stdout.strip() == "reached", probe.stdout + probe.stderr  # the probe works
            state = tmp_path / "cm-state.npz"
            routed = run_client(
                cli_ns, "--zenoh-mode", "client", "--connect", f"tcp/10.77.2.1:{PORT}",
                "--state", str(state), *run, data=tmp_path,
            )  # fmt: skip
            assert routed["steps"] == 300 and routed["server_losses"] == 0
            assert state.exists(), "the learned state was not saved on the client's host"
            # the same run on the simulator's own host, straight to it: the same numbers
            direct = run_client(
                sim_ns, "--connect", f"tcp/10.77.1.2:{PORT}", *run, data=tmp_path / "direct"
            )
            keys = ("captures", "collisions", "steps", "final_pose")
            assert {k: routed[k] for k in keys} == {k: direct[k] for k in keys}
            # ... of a run that learned something: the state saved on the client's host has it
            from hsoc.controller.cm import CoordinationModule

            cm = CoordinationModule.load(state)
            # (300 steps: monotony events at least, which teach TA and TD)
            assert cm.collisions + cm.captures + cm.monotonies >= 1 and cm.ta.size >= 1, (
                "the run did nothing to compare"
            )
        finally:
            for p in reversed(procs):
                if p.poll() is None:
                    stop(p)
                if p.poll() is None:
                    kill9(p)
        assert net.spaces


EXAMPLES = ROOT / "examples"
FETCH = """
import json, sys, time, urllib.request
deadline = time.monotonic() + 20
while True:
    try:
        with urllib.request.urlopen(sys.argv[1], timeout=2) as r:
            body = json.load(r)
        if body:
            print(json.dumps(body))
            break
    except OSError:
        pass
    if time.monotonic() > deadline:
        print("null")
        break
    time.sleep(0.2)
"""
VIEWER_COMMANDS = """
import sys, time, zenoh
import msgpack
from hsoc.protocol.zconf import ZenohOptions, open_session
from hsoc.protocol import Cmd, Command, encode, keys


def stats(s):
    for r in s.get(keys.stats("r1"), timeout=3.0):
        if r.ok is not None:
            return msgpack.unpackb(r.ok.payload.to_bytes())
    raise SystemExit("no stats reply")


s = open_session(ZenohOptions(config_file=sys.argv[1]))
try:
    before = stats(s)
    pub = s.declare_publisher(
        keys.cmd("r1", "intruder"), congestion_control=zenoh.CongestionControl.BLOCK
    )
    for n in range(10):
        pub.put(encode(Command(Cmd.OPEN, None, client="intruder", n=n)))
        pub.put(encode(Command(Cmd.VEL, 0.5, client="intruder", n=n)))
    time.sleep(1.0)
    after = stats(s)
    moved = [after[k] - before[k] for k in ("commands", "refused")]
    print(after["holder"], *moved)
finally:
    s.close()
"""


def _py(ns: str, code: str, *args: str) -> str:
    r = subprocess.run(
        ["ip", "netns", "exec", ns, sys.executable, "-c", code, *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    return r.stdout.strip()


def test_the_deploy_examples_on_four_hosts(tmp_path: Path) -> None:
    """docs/DEPLOY.md's files, as written: router, robot, controller client and dashboard."""
    deploy = EXAMPLES / "deploy"
    with network(dashboard=True) as (_, rt, sim_ns, cli_ns, web_ns):
        assert web_ns is not None
        procs: list[subprocess.Popen[str]] = []
        try:
            router = in_ns(
                rt, "router", "--zenoh-config", str(deploy / "router.json5"), "--acl",
                str(EXAMPLES / "acl-roles.json5"), data=tmp_path,
            )  # fmt: skip
            procs.append(router)
            wait_line(router, "hsoc router:")
            server = in_ns(
                sim_ns, "server", "sim", "--zenoh-config", str(deploy / "robot.json5"),
                "--world", "table1", "--clock", "lockstep", data=tmp_path,
            )  # fmt: skip
            procs.append(server)
            wait_line(server, "serving")
            web = in_ns(
                web_ns, "web", "--zenoh-config", str(deploy / "dashboard.json5"), "--host",
                "10.77.3.2", "--port", "8080", "--token", "ops:deploy-token", data=tmp_path,
            )  # fmt: skip
            procs.append(web)
            wait_line(web, "hsoc web: dashboard")
            result = run_client(
                cli_ns, "--zenoh-config", str(deploy / "client.json5"), "--controller", "cm",
                "--steps", "200", "--seed", "2", "--keep-going", "--timeout", "20", data=tmp_path,
            )  # fmt: skip
            assert result["steps"] == 200 and result["server_losses"] == 0
            listed = json.loads(_py(web_ns, FETCH, "http://10.77.3.2:8080/api/robots"))
            assert listed is not None, "the dashboard never listed a robot"
            assert [r.get("id", r.get("robot")) for r in listed] == ["r1"], listed
            # the viewer's credentials: it may query the robot, its commands never arrive
            assert _py(web_ns, VIEWER_COMMANDS, str(deploy / "dashboard.json5")) == "None 0 0"
        finally:
            for p in reversed(procs):
                if p.poll() is None:
                    stop(p)
                if p.poll() is None:
                    kill9(p)
