"""One convention across ``hsoc``'s subcommands: --version, a checked --log-level before or
after any subcommand, the same --laser-type values everywhere, and help for every option."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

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
