"""Mutated map files (bit flips, truncations, inserted bytes) are loaded or refused with a
WorldError, never another exception: the loaders' promise of "no traceback"."""

from __future__ import annotations

import gzip
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hsoc.server.sim import WorldError, load_world

SDF = (
    b"<sdf version='1.6'><world name='w'><model name='a'><static>1</static>"
    b"<pose>1 1 0 0 0 0.3</pose><link name='l'><collision name='c'><geometry><cylinder>"
    b"<radius>0.075</radius><length>1</length></cylinder></geometry></collision></link></model>"
    b"<model name='b'><static>1</static><pose>3 1 0 0 0 0</pose><link name='l'>"
    b"<collision name='c'><geometry><box><size>0.5 2 1</size></box></geometry></collision>"
    b"</link></model><state world_name='w'><model name='a'><pose>1 2 0 0 0 0</pose></model>"
    b"</state></world></sdf>"
)
YAML = (
    b"image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nnegate: 0\n"
    b"occupied_thresh: 0.65\nfree_thresh: 0.196\n"
)
PGM = b"P5\n20 16\n255\n" + bytes([254] * 50 + [0] * 8 + [254] * 262)  # a 2 x 1.6 m room
ARIA = (
    b'2D-Map\nMinPos: 0 0\nMaxPos: 4000 3000\nCairn: RobotHome 500 500 90 "" ICON "h"\n'
    b'Cairn: Goal 3500 2500 0 "" ICON "g"\nLINES\n0 0 4000 0\n2000 0 2000 1500\nDATA\n'
    b"1000 2000\n1050 2000\n"
)
TASK = b"start = [0.5, 0.5, 0.0]\ngoal = [0.6, 0.4]\n"


@st.composite
def mutated(draw: st.DrawFn, data: bytes) -> bytes:
    b = bytearray(data)
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["flip", "set", "insert", "delete", "truncate"]))
        i = draw(st.integers(0, max(0, len(b) - 1)))
        if kind == "flip" and b:
            b[i] ^= 1 << draw(st.integers(0, 7))
        elif kind == "set" and b:
            b[i] = draw(st.integers(0, 255))
        elif kind == "insert":
            b[i:i] = draw(st.binary(min_size=1, max_size=8))
        elif kind == "delete":
            del b[i : i + draw(st.integers(1, 8))]
        else:
            del b[i:]
    return bytes(b)


@pytest.fixture(scope="module")
def folder() -> Iterator[Path]:
    with tempfile.TemporaryDirectory() as d:
        yield Path(d)


def loads_or_refuses(path: Path) -> None:
    try:
        load_world(path)
    except WorldError:
        pass


FUZZ = settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


@FUZZ
@given(mutated(SDF))
def test_sdf(folder: Path, data: bytes) -> None:
    (folder / "w.task.toml").write_bytes(TASK)
    (folder / "w.world").write_bytes(data)
    loads_or_refuses(folder / "w.world")


@FUZZ
@given(st.one_of(mutated(gzip.compress(SDF)), mutated(SDF).map(gzip.compress)))
def test_sdf_gzip(folder: Path, data: bytes) -> None:
    (folder / "z.task.toml").write_bytes(TASK)
    (folder / "z.world.gz").write_bytes(data)
    loads_or_refuses(folder / "z.world.gz")


@FUZZ
@given(mutated(YAML), mutated(PGM))
def test_mapserver(folder: Path, yaml: bytes, pgm: bytes) -> None:
    (folder / "m.task.toml").write_bytes(TASK)
    (folder / "m.yaml").write_bytes(yaml)
    (folder / "m.pgm").write_bytes(pgm)
    loads_or_refuses(folder / "m.yaml")


@FUZZ
@given(mutated(ARIA))
def test_ariamap(folder: Path, data: bytes) -> None:
    (folder / "a.map").write_bytes(data)
    loads_or_refuses(folder / "a.map")


@FUZZ
@given(mutated(TASK))
def test_sidecar(folder: Path, task: bytes) -> None:
    (folder / "s.map").write_bytes(ARIA)
    (folder / "s.task.toml").write_bytes(task)
    loads_or_refuses(folder / "s.map")


def test_the_unmutated_files_load(folder: Path) -> None:
    """The seeds are good files, so mutations reach every stage of every loader."""
    (folder / "g.task.toml").write_bytes(TASK)
    (folder / "g.world").write_bytes(SDF)
    assert len(load_world(folder / "g.world").obstacles) == 2
    (folder / "g.world.gz").write_bytes(gzip.compress(SDF))
    assert len(load_world(folder / "g.world.gz").obstacles) == 2
    (folder / "m.yaml").write_bytes(YAML)
    (folder / "m.pgm").write_bytes(PGM)
    (folder / "m.task.toml").write_bytes(TASK)
    assert len(load_world(folder / "m.yaml").obstacles) == 1
    (folder / "g.map").write_bytes(ARIA)
    assert len(load_world(folder / "g.map").obstacles) == 3
