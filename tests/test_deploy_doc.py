"""docs/DEPLOY.md is real: its commands parse, its JSON5 blocks are the example files it names.

What the commands do is tested in tests/integration/test_netns.py (the four-host layout with the
files of examples/deploy/), test_router.py and test_multi_robot.py.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
import zenoh

from hsoc.cli import build_parser

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "DEPLOY.md"


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", DOC.read_text(), flags=re.S)


def _commands() -> list[str]:
    lines = []
    for block in _blocks("sh"):
        for line in block.splitlines():
            line = line.split("  #", 1)[0].strip()
            if line.startswith("hsoc "):
                lines.append(line)
    return lines


@pytest.mark.parametrize("line", _commands())
def test_deploy_command_parses_and_names_existing_files(line: str) -> None:
    argv = shlex.split(line)[1:]
    args = build_parser().parse_args(argv)
    assert callable(args.func)
    for attr in ("zenoh_config", "acl_file"):
        path = getattr(args, attr, None)
        if path is not None:
            assert (ROOT / path).is_file(), f"{line}: {path} does not exist"


def test_every_json5_block_is_an_example_file_verbatim() -> None:
    examples = {p: p.read_text() for p in (ROOT / "examples" / "deploy").glob("*.json5")}
    blocks = _blocks("json5")
    assert len(blocks) >= 2
    for block in blocks:
        doc_conf = str(zenoh.Config.from_json5(block))
        same = [p for p, text in examples.items() if str(zenoh.Config.from_json5(text)) == doc_conf]
        assert same, f"this JSON5 block of DEPLOY.md is none of examples/deploy/*.json5:\n{block}"


def test_examples_load_as_zenoh_configs() -> None:
    for p in [*(ROOT / "examples" / "deploy").glob("*.json5")]:
        zenoh.Config.from_file(str(p))
    acl = (ROOT / "examples" / "acl-roles.json5").read_text()
    zenoh.Config.from_json5("{}").insert_json5("access_control", acl)
