"""One convention across ``hsoc``'s subcommands: --version, a checked --log-level before or
after any subcommand, the same --laser-type values everywhere, and help for every option."""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from zenoh_helpers import free_port, start, stop, wait_until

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
def test_log_level_is_taken_before_or_after_the_subcommand(where: str) -> None:
    args = ["--log-level", "debug", "worlds", "list"]
    if where == "after":
        args = ["worlds", "list", "--log-level", "debug"]
    assert build_parser().parse_args(args).log_level == "debug"
    # given before, a subcommand does not reset it to the default
    assert build_parser().parse_args(["--log-level", "error", "worlds", "list"]).log_level == (
        "error"
    )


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


@pytest.mark.parametrize(
    ("args", "hint"),
    [
        (("client", "--controller", "cn", "--steps", "1"), "did you mean 'cm'?"),
        (("server", "sim", "--world", "tabel1"), "did you mean 'table1'"),
        (("bench", "navigate", "--controllers", "vfhplu"), "did you mean 'vfhplus'"),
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
