"""A worlds folder (``--worlds-dir``): which files a run may name, and every other name refused
saying why (no folder, no ``..``, no hidden file, no sidecar, no link out of it); the daemon's
status carries the list."""

from __future__ import annotations

from pathlib import Path

import pytest

from hsoc.protocol import ProtocolError
from hsoc.protocol.runs import ClientStatus, decode_run, encode_run
from hsoc.server.sim.worlds_dir import WorldsDir, is_world_file_name

WORLD_FILES = ("a.world.gz", "b.sdf", "c.yaml", "d.yml", "e.map", "f.toml", "G.WORLD")
NOT_LISTED = ("c.task.toml", "c.pgm", ".hidden.toml", "notes.txt", "x" * 70 + ".toml")


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    d = tmp_path / "worlds"
    d.mkdir()
    for name in WORLD_FILES + NOT_LISTED:
        (d / name).write_text("")
    (d / "sub.toml").mkdir()  # a folder with a world's ending is no world file
    (tmp_path / "outside.toml").write_text("")
    (d / "link.toml").symlink_to(tmp_path / "outside.toml")  # leads out of the folder
    (d / "alias.map").symlink_to(d / "e.map")  # stays in it
    return d


def test_names_are_the_world_files_directly_inside(folder: Path) -> None:
    assert WorldsDir(folder).names() == sorted((*WORLD_FILES, "alias.map"))


def test_a_listed_name_resolves_inside_the_folder(folder: Path) -> None:
    wd = WorldsDir(folder)
    for name in wd.names():
        p = wd.resolve(name)
        assert p.parent == folder.resolve() and p.name == name


@pytest.mark.parametrize(
    ("name", "why"),
    [
        ("../outside.toml", "not a file name in the worlds folder"),
        ("..", "not a file name in the worlds folder"),
        ("sub/x.toml", "not a file name in the worlds folder"),
        ("..\\x.toml", "not a file name in the worlds folder"),
        (".hidden.toml", "not a file name in the worlds folder"),
        ("", "not a file name in the worlds folder"),
        ("c.task.toml", "is not a world file"),
        ("c.pgm", "is not a world file"),
        ("missing.toml", "no world file 'missing.toml' in the worlds folder (there: G.WORLD, "),
        ("sub.toml", "no world file 'sub.toml'"),
        ("link.toml", "no world file 'link.toml'"),
    ],
)
def test_other_names_are_refused_saying_why(folder: Path, name: str, why: str) -> None:
    with pytest.raises(ValueError) as e:
        WorldsDir(folder).resolve(name)
    assert why in str(e.value)
    assert str(folder) not in str(e.value)  # the machine's paths stay on the machine


def test_not_a_folder_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"--worlds-dir .*nowhere: not a folder"):
        WorldsDir(tmp_path / "nowhere")


def test_world_endings() -> None:
    assert is_world_file_name("world_0.world.gz") and is_world_file_name("lab.MAP")
    assert not is_world_file_name("world_0.task.toml") and not is_world_file_name("a.gz")


def test_the_status_carries_the_worlds_and_an_older_status_has_none() -> None:
    st = ClientStatus(name="d1", robots=["r1"], running=[], worlds=["lab.map", "room.yaml"])
    assert decode_run(encode_run(st), ClientStatus).worlds == ["lab.map", "room.yaml"]
    older = ClientStatus(name="d1", robots=["r1"], running=[])
    assert decode_run(encode_run(older), ClientStatus).worlds == []
    bad = ClientStatus(name="d1", robots=["r1"], running=[], worlds=["../x"])
    with pytest.raises(ProtocolError, match=r"worlds\[0\]"):
        decode_run(encode_run(bad), ClientStatus)
