"""One convention across ``hsoc``'s subcommands: --version, a checked --log-level before or
after any subcommand, the same --laser-type values everywhere, help (saying the default) for
every option, a did-you-mean for a misspelt name, a daemon's clean exit on Ctrl-C, and the old
spellings of ``hsoc daemon`` and ``hsoc runs export`` kept working but out of the help."""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from zenoh_helpers import endpoint, finish, free_port, start, stop, wait_until

from hsoc.cli import LASER_TYPES, build_parser

ROOT = Path(__file__).resolve().parent.parent


def _hsoc(*args: str, **env: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "hsoc", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, **env},
    )


def _parsers(
    p: argparse.ArgumentParser, path: str = "hsoc"
) -> Iterator[tuple[str, argparse.ArgumentParser]]:
    yield path, p
    for a in p._actions:
        if isinstance(a, argparse._SubParsersAction):
            for name, child in a.choices.items():
                yield from _parsers(child, f"{path} {name}")


def test_version() -> None:
    got = _hsoc("--version")
    assert got.returncode == 0 and got.stdout.startswith("hsoc 0."), got


@pytest.mark.parametrize("where", ["before", "after"])
@pytest.mark.parametrize(
    "command", [("worlds", "list"), ("daemon",), ("runs", "list"), ("runs", "export", "id", "f")]
)
def test_log_level_is_taken_before_or_after_the_subcommand(
    where: str, command: tuple[str, ...]
) -> None:
    args = ["--log-level", "debug", *command]
    if where == "after":
        args = [*command, "--log-level", "debug"]
    assert build_parser().parse_args(args).log_level == "debug"
    # given before, a subcommand does not reset it to the default
    assert build_parser().parse_args(["--log-level", "error", *command]).log_level == "error"


def test_a_misspelt_log_level_is_an_error_not_info() -> None:
    bad = _hsoc("worlds", "list", "--log-level", "loud")
    assert bad.returncode == 2 and "'loud' is not a log level" in bad.stderr
    env = _hsoc("worlds", "list", HSOC_LOG="verbose")
    assert env.returncode != 0 and "HSOC_LOG" in env.stderr and "'verbose'" in env.stderr


def test_every_laser_type_option_takes_the_same_values() -> None:
    found = {
        path: tuple(a.choices)
        for path, p in _parsers(build_parser())
        for a in p._actions
        if "--laser-type" in a.option_strings and a.choices is not None
    }
    assert {"hsoc server sim", "hsoc server pioneer"} <= set(found), found
    assert all(sorted(c) == sorted(LASER_TYPES) for c in found.values()), found


def test_every_option_has_help() -> None:
    missing = [
        f"{path} {a.option_strings[-1]}"
        for path, p in _parsers(build_parser())
        for a in p._actions
        if a.option_strings and not a.help and a.dest != "help"
    ]
    assert not missing, missing


def test_every_option_with_a_default_says_it_in_its_help() -> None:
    """What an option is when not given, in `--help`: a default of None, False or [] is "not
    given" and needs no word; any other is named (``default 5000``, ``%(default)s``)."""
    silent = [
        f"{path} {a.option_strings[-1]} (default {a.default!r})"
        for path, p in _parsers(build_parser())
        for a in p._actions
        if a.option_strings
        and a.help != argparse.SUPPRESS
        and a.default not in (None, False, [], argparse.SUPPRESS)
        and not isinstance(a, argparse._VersionAction)
        and "default" not in (a.help or "")
    ]
    assert not silent, silent


def test_the_modes_are_subcommands_and_their_old_flags_are_out_of_the_help() -> None:
    top = _hsoc("--help").stdout
    assert "daemon" in top and "runs" in top
    client = _hsoc("client", "--help").stdout
    for old in ("--serve", "--export-mcap", "--robots", "--worlds-dir"):
        assert old not in client, old
    daemon = _hsoc("daemon", "--help").stdout
    for own in ("--name", "--robots", "--data-dir", "--worlds-dir", "--connect", "--cpus"):
        assert own in daemon, own
    for other in ("--controller", "--steps", "--seed", "--timeout", "--json"):
        assert other not in daemon, other
    assert "RUN_ID FILE" in _hsoc("runs", "export", "--help").stdout


def test_client_serve_still_starts_the_daemon_saying_what_it_is_now(tmp_path: Path) -> None:
    not_a_dir = tmp_path / "file"
    not_a_dir.write_text("mine")
    args = ("--connect", endpoint(free_port()), "--data-dir", str(not_a_dir))
    old, new = _hsoc("client", "--serve", *args), _hsoc("daemon", *args)
    assert old.returncode == new.returncode == 2, (old.stderr, new.stderr)
    assert old.stderr == "hsoc: `client --serve` is now `hsoc daemon`\n" + new.stderr
    assert f"data dir {not_a_dir}: cannot create it" in new.stderr


def test_ctrl_c_stops_the_daemon_and_it_exits_0(tmp_path: Path) -> None:
    """A daemon's end on Ctrl-C is its normal end (a run's is 130: tests/integration/test_cli)."""
    daemon = start("daemon", "--connect", endpoint(free_port()), "--data-dir", str(tmp_path))
    try:
        assert daemon.stdout is not None
        assert "serving robots r1" in daemon.stdout.readline()
        os.killpg(daemon.pid, signal.SIGINT)
        _out, err = finish(daemon, 30)
    finally:
        stop(daemon)
    assert daemon.returncode == 0, err
    assert "SIGINT: stopping" in err, err


@pytest.mark.parametrize(
    ("args", "hint"),
    [
        (("client", "--controller", "cn", "--steps", "1"), "did you mean 'cm'?"),
        (("server", "sim", "--world", "tabel1"), "did you mean 'table1'"),
        (("bench", "navigate", "--controllers", "vfhplu"), "did you mean 'vfhplus'"),
        (("deamon",), "did you mean 'daemon'?"),
        (("runs", "exprot", "RUN_ID", "FILE"), "did you mean 'export'?"),
        (("runs", "list", "--status", "finshed"), "did you mean 'finished'"),
        (("server", "sim", "--ranger", "lazer"), "did you mean 'laser'?"),
    ],
)
def test_a_misspelt_name_gets_a_did_you_mean(args: tuple[str, ...], hint: str) -> None:
    got = _hsoc(*args)
    assert got.returncode != 0 and hint in got.stderr, got.stderr


def test_a_taken_port_is_one_line_with_the_fix() -> None:
    port = free_port()
    first = start("server", "sim", "--listen", f"tcp/127.0.0.1:{port}")
    try:
        assert wait_until(lambda: _listening(port), 20), "the first server never listened"
        second = _hsoc("server", "sim", "--listen", f"tcp/127.0.0.1:{port}")
        lines = second.stderr.strip().splitlines()
        assert second.returncode != 0 and len(lines) == 1, second.stderr
        assert f"tcp/127.0.0.1:{port} is taken" in lines[0] and "--listen" in lines[0]
        assert ".rs:" not in lines[0]
    finally:
        stop(first)


def _listening(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


def test_up_checks_the_dashboards_tokens_before_it_starts_anything(tmp_path: Path) -> None:
    got = _hsoc("up", "--no-run", "--token", "me:secret", "--data-dir", str(tmp_path))
    assert got.returncode == 1 and "shorter than 8 characters" in got.stderr, got.stderr
    assert "hsoc up: robot" not in got.stdout  # no simulator, no daemon was started


def test_bare_hsoc_shows_its_help_and_no_help_shows_markup() -> None:
    got = _hsoc()
    assert got.returncode == 0 and "usage: hsoc" in got.stdout
    marked = [path for path, p in _parsers(build_parser()) if "``" in p.format_help()]
    assert not marked, marked
