"""Every command of the README's shell blocks is accounted for: run here as written, its result
checked, or listed in :data:`NOT_RUN` with the reason and then at least parsed by the real
parser. A README command in neither table fails :func:`test_every_readme_command_is_accounted_for`;
so does an entry of either table that the README no longer has.

A block's commands run in order, in a temporary folder, as the README's reader would type them
in one terminal each: a server (``hsoc server ...``, ``hsoc daemon``, ``hsoc router``, ``hsoc
web``, ``hsoc up --no-run``) is started as a real process and waited for until it says it is up;
the one-shot commands after it run to their end and must exit 0 (and show what their comment
claims); at the end of the block the servers get SIGTERM and must exit 0. The substitutions, the
same for every block:

- every port (``tcp/HOST:PORT``, ``--port``, ``--web-port``, ``--pioneer-tcp``, ``--laser-tcp``,
  ``socket://localhost:PORT``) is a free one, the same number in a block the same free port; the
  default endpoint too: a command with neither ``--listen`` nor ``--connect`` gets the block's
  7447 (``--listen`` for servers, ``up`` and the router; ``--connect`` for the rest). The hosts
  ``hub`` and ``0.0.0.0`` are another machine's (docs/DEPLOY.md): their 7447 is another port, and
  both are 127.0.0.1;
- a path under ``/tmp`` or ``~`` is under the test's temporary folder (a folder named there is
  made first); a relative path that exists in the repository is the repository's; any other
  relative path (a file a command writes) is in the temporary folder;
- ``RUN_ID`` is the first column of the block's last ``hsoc runs list`` output;
- ``--steps N`` becomes ``--steps min(N, 50)`` (:data:`STEP_CAP`) unless the command's entry in
  :data:`RUN` says ``full``: its comment claims a result of the whole budget;
- a leading ``NAME=VALUE`` is the process's environment; ``hsoc`` and ``.venv/bin/hsoc`` are this
  interpreter's ``-m hsoc``.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shlex
import signal
import subprocess
import sys
import tempfile
import urllib.request
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from zenoh_helpers import free_port, wait_until

from hsoc.cli import build_parser

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
STEP_CAP = 50


# ------------------------------------------------------------------ the README's commands


@dataclass(frozen=True)
class Line:
    block: int  # which ```sh block, from 0
    text: str  # the command, without its comment
    comment: str  # what follows its '#', or ""


def readme_lines() -> list[Line]:
    """Every command line of the README's ``sh`` blocks (a comment line is none)."""
    out = []
    blocks = re.findall(r"^```sh\n(.*?)^```", README.read_text(), flags=re.S | re.M)
    for i, block in enumerate(blocks):
        for raw in block.replace("\\\n", " ").splitlines():
            text, _, comment = raw.partition("#")
            if text.strip():
                out.append(Line(i, " ".join(text.split()), comment.strip()))
    return out


# ------------------------------------------------------------------ what is not run, and why

#: The README commands this suite does not run: why, and what one takes (measured on this
#: project's 2-core VM on 2026-12-24, with the 1-minute load average then: other work shared the
#: machine; or the time the README or docs/PERFORMANCE.md gives). Each is still parsed by the
#: real parser (``make -n`` for a make target). The quick benches need BARN's worlds
#: (``--barn-dir``, ``$HSOC_BARN_DIR`` or ../shared/barn) besides their time.
NOT_RUN: dict[str, str] = {
    "make run": "creates .venv and installs hsoc, then serves until Ctrl-C: 17-24 s to the "
    "dashboard's address on a fresh clone (docs/PERFORMANCE.md, Start-up); `hsoc up` itself "
    "runs below",
    "make test": "the whole suite, this test among it (about 16 min)",
    "hsoc client --robot r1 --zenoh-mode client --connect tcp/hub:7447 --user operator "
    "--password operator-secret --steps 300": "needs a robot behind the router, from a third "
    "machine (docs/DEPLOY.md); tests/integration/test_router.py runs that set-up with these "
    "users and examples/acl-roles.json5 (the router itself runs below)",
    "hsoc server pioneer --robot pioneer1 --port /dev/ttyUSB0 --laser /dev/ttyUSB1 --laser-type "
    "pls": "real serial hardware (a Pioneer on /dev/ttyUSB0, a SICK PLS on /dev/ttyUSB1)",
    "hsoc client --robot pioneer1 --controller oa --steps 3000": "drives the real Pioneer of the "
    "line before (the bridge without hardware runs below)",
    ".venv/bin/hsoc bench perf": "145 s (load 3.9; about 90 s on a quiet machine, "
    "docs/PERFORMANCE.md); tests/test_bench_perf.py runs its --quick",
    ".venv/bin/hsoc bench scale": "about 4 min (docs/PERFORMANCE.md)",
    ".venv/bin/hsoc bench web": "67 s (load 4.9: two 20 s phases); tests/web load the stream",
    ".venv/bin/hsoc bench soak --minutes 30": "30 min by its flag; tests/test_bench_soak.py "
    "runs the soak for seconds",
    ".venv/bin/hsoc bench abuse": "about 4 min (docs/PERFORMANCE.md); tests/test_bench_abuse.py",
    ".venv/bin/hsoc bench paper --out results": "7-16 min (the README); tests/test_bench_paper.py",
    ".venv/bin/hsoc bench ablate --quick": "5 s (load 3.9), the run tests/test_bench_ablate.py "
    "makes (with --json)",
    '.venv/bin/hsoc bench navigate --quick --controllers ramp --controller \'cm:{"without": '
    '["hold"], "plus": ["reflex"], "switch.distance": 0.6}\'': "8 s (load 3.8); "
    "tests/test_bench_navigate.py runs --quick",
    ".venv/bin/hsoc bench navigate --quick --controllers cm,cm+gradient": "18 s (load 3.4); "
    "tests/test_bench_navigate.py runs --quick",
    ".venv/bin/hsoc bench navigate --quick --train barn-train:40 --controllers cm,ramp": "10 s "
    "(load 3.2); tests/test_bench_navigate.py runs --quick",
    ".venv/bin/hsoc bench navigate --worlds barn --out results": "about 3 min (the README)",
    ".venv/bin/hsoc bench navigate --worlds barn-train:25 --controllers dwa --controller "
    "'dwa:{\"margin\":0.05}'": "336 s (load 6.5)",
    ".venv/bin/hsoc bench navigate --worlds generated:rooms:20 --quick": "209 s (load 7.2)",
    ".venv/bin/hsoc bench experiments grid --worlds table3 --spec cm --spec priority --seeds 100 "
    "110": "45 s (quiet machine, 2 cores; 118 s at load 4); tests/test_experiments.py runs "
    "the grid",
}


# ------------------------------------------------------------------ what is run, and its checks


@dataclass(frozen=True)
class Server:
    text: str
    proc: subprocess.Popen[bytes]
    log: Path
    listens: frozenset[str]


@dataclass
class Block:
    """One README block being run: its folder, ports, servers and what its commands printed."""

    tmp: Path
    ports: dict[tuple[str, int], int] = field(default_factory=dict)
    #: the servers running: (command, process, log, the ports it listens on)
    servers: list[Server] = field(default_factory=list)
    last_runs_list: str = ""

    def port(self, host: str, number: int) -> int:
        where = "hub" if host in ("hub", "0.0.0.0") else "local"
        return self.ports.setdefault((where, number), free_port())


@dataclass(frozen=True)
class Run:
    """How a README command is run and what it must show.

    ``ready``: the command serves (runs until stopped) and this text in its output says it is
    up; ``claim``: what its README comment says, checked by ``check``; ``full``: its --steps as
    written (the claim is about the whole budget)."""

    ready: str | None = None
    claim: str = ""
    full: bool = False
    check: Callable[[str, Block], None] | None = None


def _json_line(out: str) -> dict[str, Any]:
    result: dict[str, Any] = json.loads(out.strip().splitlines()[-1])
    return result


def _json_result(out: str, _b: Block) -> None:
    r = _json_line(out)
    assert {"captures", "collisions", "steps", "targets_total"} <= set(r), r


def _no_collisions(out: str, _b: Block) -> None:
    r = _json_line(out)
    assert r["collisions"] == 0 and r["steps"] == 5000, r


def _five_of_five(out: str, _b: Block) -> None:
    r = _json_line(out)
    assert (r["captures"], r["targets_total"]) == (5, 5), r


def _recorded(out: str, _b: Block) -> None:
    r = _json_line(out)
    assert r["recorded"] is True and r["status"] == "finished", r


def _runs_listed(out: str, b: Block) -> None:
    lines = out.strip().splitlines()
    assert len(lines) == 1 and " r1  cm  " in lines[0] and " finished " in lines[0], out
    b.last_runs_list = out


def _mcap_written(out: str, b: Block) -> None:
    assert "MCAP" in out, out
    assert (b.tmp / "run.mcap").read_bytes()[:8] == b"\x89MCAP0\r\n"


def _passable(out: str, _b: Block) -> None:
    assert "passable" in out, out


def _controllers_listed(out: str, _b: Block) -> None:
    rows = {line.split()[0]: line for line in out.splitlines() if line.strip()}
    assert {"cm", "dwa", "oa", "vfhplus"} <= set(rows) and " learns " in rows["cm"], out
    assert "learns" not in rows["dwa"], out


def _dwa_described(out: str, _b: Block) -> None:
    assert re.search(r"^  margin +0\.02$", out, re.M) and "options (defaults)" in out, out


def _worlds_listed(out: str, _b: Block) -> None:
    assert "table3" in out and "barn" in out, out


def _dashboard_answers(out: str, _b: Block) -> None:
    url = re.search(r"dashboard (http://\S+?)/ ", out)
    assert url, out
    with urllib.request.urlopen(f"{url[1]}/api/health", timeout=10) as r:
        assert r.status == 200


def _token_taken(out: str, b: Block) -> None:
    assert "(1 operator token(s))" in out, out
    _dashboard_answers(out, b)


#: The README commands this suite runs (the module's docstring says how).
RUN: dict[str, Run] = {
    "HSOC_WEB_TOKENS=alice:correct-horse-battery hsoc web --port 8080 --connect "
    "tcp/127.0.0.1:7447": Run(ready="hsoc web: dashboard", check=_token_taken),
    "hsoc up --web-port 8081 --no-run": Run(ready="Ctrl-C to stop", check=_dashboard_answers),
    "hsoc server sim --robot r1 --world table1 --ranger laser --model ideal --clock realtime": Run(
        ready="serving"
    ),
    "hsoc client --robot r1 --controller oa --steps 300 --json": Run(check=_json_result),
    "hsoc server sim --robot r1 --world table1 --ranger sonar --model realistic --clock "
    "lockstep": Run(ready="serving"),
    "hsoc client --robot r1 --controller oa --steps 5000 --keep-going --json": Run(
        claim="0 collisions", full=True, check=_no_collisions
    ),
    "hsoc server sim --robot r1 --world trap --ranger laser --clock lockstep": Run(ready="serving"),
    "hsoc client --robot r1 --controller cm --planner gradient --steps 3000 --json": Run(
        claim="5 of 5", full=True, check=_five_of_five
    ),
    "hsoc client --robot r1 --controller cm --planner gradient --map trap --steps 3000 --json": Run(
        check=_json_result
    ),
    "hsoc server sim --robots 2 --shared-world --world open --clock lockstep": Run(ready="serving"),
    "hsoc client --robot r2 --controller oa --steps 300": Run(),
    "hsoc router --listen tcp/0.0.0.0:7447 --credentials examples/deploy/users.txt --acl "
    "examples/acl-roles.json5": Run(ready="auth usrpwd, acl "),
    "hsoc server sim --world tests/data/barn/world_0.world.gz --start=-2,3,90 --goal=-2,13": Run(
        ready="serving"
    ),
    "hsoc up --no-run --world tests/data/barn/world_0.world.gz --start=-2,3,90 --goal=-2,13 "
    "--worlds-dir ~/worlds": Run(ready="Ctrl-C to stop", check=_dashboard_answers),
    "hsoc worlds generate --family barn --seed 7 --out barn-7.toml": Run(),
    "hsoc worlds check barn-7.toml": Run(claim="passable?", check=_passable),
    "hsoc worlds list": Run(claim="the shipped worlds and the families", check=_worlds_listed),
    "hsoc controllers": Run(claim="whether it learns", check=_controllers_listed),
    "hsoc controllers dwa": Run(claim="its options with their defaults", check=_dwa_described),
    "hsoc server sim --robots 2 --clock lockstep": Run(ready="serving"),
    "hsoc daemon --name ctl --robots r1,r2 --data-dir /tmp/hsoc-data": Run(ready="serving robots"),
    "hsoc client --robot r1 --controller cm --steps 2000 --data-dir /tmp/hsoc-data --json": Run(
        claim="recorded too", check=_recorded
    ),
    "hsoc runs list --data-dir /tmp/hsoc-data": Run(claim="one run a line", check=_runs_listed),
    "hsoc runs export RUN_ID run.mcap --data-dir /tmp/hsoc-data": Run(check=_mcap_written),
    "hsoc server sim --robot simbase --ranger laser --pioneer-tcp 8101 --laser-tcp 8102 --listen "
    "tcp/127.0.0.1:7448": Run(ready="serving"),
    "hsoc server pioneer --robot pioneer1 --port socket://localhost:8101 --laser "
    "socket://localhost:8102 --laser-type lms200": Run(ready="serving"),
}


# ------------------------------------------------------------------ the substitutions

_LISTENERS = (("server",), ("up",), ("router",))
_NO_ZENOH = ("worlds", "runs", "bench", "controllers")
_PORT_OPTIONS = ("--port", "--web-port", "--pioneer-tcp", "--laser-tcp")


def argv_of(text: str, block: Block) -> tuple[list[str], dict[str, str]]:
    """The argv (after ``hsoc``) and the environment of a README command, substituted."""
    words = shlex.split(text)
    env = {}
    while words and re.fullmatch(r"[A-Z_]+=.*", words[0]):
        name, _, value = words.pop(0).partition("=")
        env[name] = value
    assert words[0] in ("hsoc", ".venv/bin/hsoc"), text
    args = [_word(w, prev, block) for prev, w in zip(["", *words[1:]], words[1:], strict=False)]
    if "--listen" not in args and "--connect" not in args and args[0] not in _NO_ZENOH:
        flag = "--listen" if tuple(args[:1]) in _LISTENERS else "--connect"
        args += [flag, f"tcp/127.0.0.1:{block.port('local', 7447)}"]
    return args, env


def _word(w: str, prev: str, b: Block) -> str:
    if m := re.fullmatch(r"tcp/([^:]+):(\d+)", w):
        return f"tcp/127.0.0.1:{b.port(m[1], int(m[2]))}"
    if m := re.fullmatch(r"socket://localhost:(\d+)", w):
        return f"socket://localhost:{b.port('local', int(m[1]))}"
    if prev in _PORT_OPTIONS and w.isdigit():
        return str(b.port("local", int(w)))
    if w == "RUN_ID":
        assert b.last_runs_list, "RUN_ID before any `hsoc runs list`"
        return b.last_runs_list.split()[0]
    if w.startswith(("/tmp/", "~/")):
        path = b.tmp / w.split("/", 1)[1].lstrip("/").removeprefix("tmp/")
        if prev.endswith("-dir"):
            path.mkdir(parents=True, exist_ok=True)
        return str(path)
    if not w.startswith("-") and "/" in w and (ROOT / w).exists():
        return str(ROOT / w)
    return w


def _trimmed(args: list[str], run: Run) -> list[str]:
    if run.full or "--steps" not in args:
        return args
    i = args.index("--steps") + 1
    return [*args[:i], str(min(int(args[i]), STEP_CAP)), *args[i + 1 :]]


def _command(args: list[str]) -> list[str]:
    return [sys.executable, "-m", "hsoc", *args]


def _env(extra: dict[str, str]) -> dict[str, str]:
    # the tree under test first, wherever the command runs; no zenoh log on stdout
    path = os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])
    env = {**os.environ, "PYTHONPATH": path, "PYTHONUNBUFFERED": "1", **extra}
    env.pop("RUST_LOG", None)
    return env


# ------------------------------------------------------------------ the tests


def _lines_by_text() -> dict[str, Line]:
    return {line.text: line for line in readme_lines()}


def test_readme_has_the_two_commands() -> None:
    text = README.read_text()
    assert "make run" in text and "make test" in text
    ci = (README.parent / ".ci" / "run").read_text()
    assert "make test" in ci


def test_every_readme_command_is_accounted_for() -> None:
    lines = _lines_by_text()
    missing = [t for t in lines if t not in RUN and t not in NOT_RUN]
    assert not missing, "README commands in neither RUN nor NOT_RUN:\n" + "\n".join(missing)
    both = set(RUN) & set(NOT_RUN)
    assert not both, both
    stale = [t for t in [*RUN, *NOT_RUN] if t not in lines]
    assert not stale, "entries for commands the README no longer has:\n" + "\n".join(stale)
    for text, run in RUN.items():
        assert run.claim in lines[text].comment, (text, run.claim, lines[text].comment)


@pytest.mark.parametrize("text", list(NOT_RUN))
def test_a_command_not_run_parses(text: str) -> None:
    words = shlex.split(text)
    if words[0] == "make":
        got = subprocess.run(["make", "-n", *words[1:]], cwd=ROOT, capture_output=True, timeout=30)
        assert got.returncode == 0, got.stderr
        return
    args, _ = argv_of(text, Block(Path(tempfile.gettempdir())))
    if args[:2] == ["bench", "experiments"]:  # its own parser: --help after the arguments
        got = subprocess.run(
            _command([*args, "--help"]), capture_output=True, text=True, timeout=60, env=_env({})
        )
        assert got.returncode == 0 and "usage: hsoc bench experiments" in got.stdout, got.stderr
        return
    assert callable(build_parser().parse_args(args).func)


def _blocks_run() -> list[int]:
    return sorted({line.block for line in readme_lines() if line.text in RUN})


def _block_id(i: int) -> str:
    first = next(line.text for line in readme_lines() if line.block == i)
    return f"block{i}: {first.removeprefix('hsoc ')[:48]}"


@pytest.mark.timeout(300)  # a loaded machine: the lockstep runs take 5 times as long
@pytest.mark.parametrize("block", _blocks_run(), ids=_block_id)
def test_a_readme_block_runs_as_written(block: int, tmp_path: Path) -> None:
    b = Block(tmp_path)
    lines = [line for line in readme_lines() if line.block == block]
    with _servers_stopped_after(b):
        for line in lines:
            if line.text in RUN:
                _run_line(line.text, RUN[line.text], b)


def _run_line(text: str, run: Run, b: Block) -> None:
    args, env = argv_of(text, b)
    args = _trimmed(args, run)
    if run.ready is not None:
        out = _serve(text, args, env, run.ready, b)
    else:
        got = subprocess.run(
            _command(args), cwd=b.tmp, env=_env(env), capture_output=True, text=True, timeout=120
        )
        assert got.returncode == 0, f"{text}\n-> {args}\n{got.stderr[-3000:]}"
        out = got.stdout
    if run.check is not None:
        run.check(out, b)


def _serve(text: str, args: list[str], env: dict[str, str], ready: str, b: Block) -> str:
    listens = frozenset(a for a, prev in zip(args, ["", *args], strict=False) if prev == "--listen")
    for other in [s for s in b.servers if s.listens & listens]:
        # two listeners on one endpoint in a block are alternatives: one, then the other
        b.servers.remove(other)
        _stop(other)
    log = b.tmp / f"server-{len(b.servers)}-{len(text)}.log"
    with open(log, "wb") as f:
        proc = subprocess.Popen(
            _command(args), cwd=b.tmp, env=_env(env), stdout=f, stderr=subprocess.STDOUT,
            start_new_session=True,
        )  # fmt: skip
    b.servers.append(Server(text, proc, log, listens))
    up = wait_until(lambda: ready in log.read_text() or proc.poll() is not None, 60, 0.05)
    out = log.read_text()
    assert up and proc.poll() is None, f"{text}\n-> {args}\nnever said {ready!r}:\n{out[-3000:]}"
    return out


def _stop(s: Server) -> None:
    """SIGTERM, as Ctrl-C in the reader's terminal would stop it; it must exit 0."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(s.proc.pid, signal.SIGTERM)
    try:
        rc = s.proc.wait(timeout=20)
    except subprocess.TimeoutExpired:
        os.killpg(s.proc.pid, signal.SIGKILL)
        rc = s.proc.wait(timeout=10)
    assert rc == 0, f"{s.text}: exit {rc} on SIGTERM\n{s.log.read_text()[-2000:]}"


@contextlib.contextmanager
def _servers_stopped_after(b: Block) -> Iterator[None]:
    """Stop each server of the block, the last started first (each must exit 0 on SIGTERM)."""
    try:
        yield
    except BaseException:
        for s in reversed(b.servers):
            with contextlib.suppress(AssertionError):
                _stop(s)
        raise
    failed = []
    for s in reversed(b.servers):
        try:
            _stop(s)
        except AssertionError as e:
            failed.append(str(e))
    assert not failed, "\n".join(failed)
