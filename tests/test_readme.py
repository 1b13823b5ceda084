"""The README's commands are real: each `hsoc ...` line parses with the real CLI parser.

What they do is tested by the integration tests (tests/integration); this catches a README that
names a flag or subcommand the code does not have.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from hsoc.cli import build_parser

README = Path(__file__).resolve().parent.parent / "README.md"


def _commands() -> list[str]:
    blocks = re.findall(r"```sh\n(.*?)```", README.read_text(), flags=re.S)
    lines = []
    for block in blocks:
        for line in block.splitlines():
            line = line.split("#", 1)[0].strip()
            if line.startswith(("hsoc ", ".venv/bin/hsoc ")):
                lines.append(line)
    return lines


def test_readme_has_the_two_commands() -> None:
    text = README.read_text()
    assert "make run" in text and "make test" in text
    ci = (README.parent / ".ci" / "run").read_text()
    assert "make test" in ci


@pytest.mark.parametrize("line", _commands())
def test_readme_command_parses(line: str) -> None:
    argv = shlex.split(line)[1:]
    args = build_parser().parse_args(argv)
    assert callable(args.func)
