"""``hsoc acl``: the role ACL file from the command line, and the users it refuses."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import zenoh

from hsoc import acl

ROOT = Path(__file__).resolve().parent.parent


def _hsoc_acl(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "hsoc", "acl", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )


def test_the_file_loads_as_zenoh_access_control(tmp_path: Path) -> None:
    out = tmp_path / "acl.json5"
    got = _hsoc_acl("--viewer", "v", "--operator", "alice", "--robot", "bot:r1,r2",
                    "-o", str(out))  # fmt: skip
    assert got.returncode == 0, got.stderr
    text = out.read_text()
    zenoh.Config.from_json5("{}").insert_json5("access_control", text)
    obj = json.loads("\n".join(ln for ln in text.splitlines() if not ln.startswith("//")))
    assert obj["default_permission"] == "deny"
    assert [s["usernames"] for s in obj["subjects"]] == [["v"], ["alice"], ["bot"]]
    exprs = {k for r in obj["rules"] for k in r["key_exprs"]}
    assert "hsoc/robot/*/cmd/alice.$*" in exprs and "hsoc/robot/r2/sip" in exprs
    assert "--robot bot:r1,r2" in text.splitlines()[1]


@pytest.mark.parametrize(
    ("args", "why"),
    [
        (("--viewer", "a.b"), "may not contain '.'"),
        (("--viewer", "x", "--operator", "x"), "has two roles"),
        (("--operator", "bad/name"), "must be 1-64 characters"),
        (("--robot", "bot:r/1"), "must be 1-64 characters"),
    ],
)
def test_users_that_would_share_or_break_keys_are_refused(args: tuple[str, ...], why: str) -> None:
    got = _hsoc_acl(*args)
    assert got.returncode != 0 and why in got.stderr, got.stderr
    assert not got.stdout


def test_a_user_owns_its_name_and_its_dotted_names_only() -> None:
    assert acl.owned_names("alice") == ["alice", "alice.$*"]
    ke = zenoh.KeyExpr("hsoc/robot/*/cmd/alice.$*")
    assert ke.includes(zenoh.KeyExpr("hsoc/robot/r1/cmd/alice.run7"))
    assert not ke.includes(zenoh.KeyExpr("hsoc/robot/r1/cmd/alicex"))
    assert not ke.includes(zenoh.KeyExpr("hsoc/robot/r1/cmd/bob"))
