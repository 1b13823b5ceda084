"""Learned state never lost: one file, atomic writes, bit-exact round trips, refused bad files."""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from hsoc.controller import Observation
from hsoc.controller.cm import CoordinationModule
from hsoc.controller.cm_flat import to_flat
from hsoc.controller.state import (
    FLAT_VERSION,
    FORMAT,
    HEADER,
    MIGRATIONS,
    VERSION,
    StateError,
    load_controller,
    load_state,
    save_state,
)

LASER = np.linspace(-np.pi / 2, np.pi / 2, 361).astype(np.float32)
SONAR = np.radians([-90.0, -30.0, -15.0, 0.0, 15.0, 30.0, 90.0]).astype(np.float32)


#: the ``tmpfs`` fixture of tests/conftest.py
Tmpfs = Callable[[Path, str], contextlib.AbstractContextManager[Path]]


def experienced(seed: int = 0, steps: int = 60, **params: Any) -> CoordinationModule:
    """A module that has been through collisions, captures, contacts, near misses and
    monotony (every 9th cycle the way is clear, which re-arms the near miss)."""
    rng = np.random.default_rng(seed)
    flat = {"monotony_steps": 20, "near_miss": 0.15, **params}  # format 12's names
    cm = CoordinationModule.from_flat(**flat)
    for i in range(steps):
        ranges = rng.uniform(0.2, 3.0, 361)
        if i % 9 == 4:
            ranges[:] = 3.0
        o = Observation(
            ranges=ranges.astype(np.float32),
            angles=LASER,
            max_range=5.0,
            target_bearing=float(rng.uniform(-3.0, 3.0)),
            target_distance=float(rng.uniform(0.2, 9.0)),
            stall=i % 13 == 0,
        )
        if i % 7 == 6 and i < 30:
            cm.learn("collision", o)
        if i % 11 == 10 and i < 35:
            cm.learn("capture", o)  # then a quiet spell: monotony
        cm.step(o)
    return cm


def assert_same_state(a: CoordinationModule, b: CoordinationModule) -> None:
    assert a.params() == b.params()
    for x, y in zip(
        (arr for net in (a.od, a.ta, a.td) for arr in net.state()),
        (arr for net in (b.od, b.ta, b.td) for arr in net.state()),
        strict=True,
    ):
        assert x.dtype == y.dtype and x.shape == y.shape
        assert x.tobytes() == y.tobytes()  # bit-exact, NaN-proof
    for k in ("collisions", "captures", "monotonies", "contacts", "near_misses", "decisions"):
        assert getattr(a, k) == getattr(b, k)


def test_round_trip_is_bit_exact_and_acts_the_same(tmp_path: Path) -> None:
    cm = experienced()
    assert cm.od.size and cm.ta.size and cm.td.size and cm.monotonies and cm.contacts
    assert cm.near_misses
    path = tmp_path / "r1.state"
    cm.save(path)
    back = CoordinationModule.load(path)
    assert_same_state(cm, back)
    rng = np.random.default_rng(9)
    cm.reset()
    for _ in range(20):
        o = Observation(rng.uniform(0.2, 3.0, 361).astype(np.float32), LASER, 5.0, 0.4, 2.0)
        assert cm.step(o).dhead == back.step(o).dhead


@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    m=st.integers(0, 12),
    values=arrays(np.float64, (12, 50), elements=st.floats(0.0, 1.0, allow_subnormal=True)),
    weights=arrays(np.float64, 12, elements=st.floats(0.0, 1.0, allow_subnormal=True)),
    wins=arrays(np.int64, 12, elements=st.integers(0, 2**40)),
    counters=st.lists(st.integers(0, 2**50), min_size=5, max_size=5),
    vigilance=st.floats(0.0, 1.0),
    bias=st.floats(0.0, 10.0),
)
def test_any_learned_state_round_trips_bit_exactly(
    tmp_path: Path,
    m: int,
    values: np.ndarray,
    weights: np.ndarray,
    wins: np.ndarray,
    counters: list[int],
    vigilance: float,
    bias: float,
) -> None:
    cm = CoordinationModule(vigilance=vigilance, plus=[{"weighted": {"bias": bias}}])
    for net in (cm.od, cm.ta, cm.td):
        net.load(values[:m], weights[:m], wins[:m])
    cm.collisions, cm.captures, cm.monotonies, cm.contacts, cm.decisions = counters
    path = tmp_path / "p.state"
    cm.save(path)
    assert_same_state(cm, CoordinationModule.load(path))


def test_a_loaded_module_keeps_learning(tmp_path: Path) -> None:
    cm = experienced()
    cm.save(tmp_path / "a.state")
    back = load_controller(tmp_path / "a.state")
    n = back.od.size
    back.step(Observation(np.full(361, 0.27, np.float32), LASER, 5.0, 0.0, 2.0, stall=True))
    back.learn("collision")
    assert back.collisions == cm.collisions + 1 and back.od.size >= n
    back.save(tmp_path / "a.state")  # overwrite in place, atomically
    assert CoordinationModule.load(tmp_path / "a.state").collisions == back.collisions


def _refused(path: Path, match: str) -> None:
    before = path.read_bytes() if path.exists() else None
    with pytest.raises(StateError, match=match) as info:
        CoordinationModule.load(path)
    assert str(path) in str(info.value)  # the message names the file
    if before is not None:
        assert path.read_bytes() == before  # a failed load never touches the file


def test_truncated_files_are_refused(tmp_path: Path) -> None:
    good = tmp_path / "good.state"
    experienced().save(good)
    data = good.read_bytes()
    for n in (0, 10, len(data) // 2, len(data) - 1):
        bad = tmp_path / f"cut{n}.state"
        bad.write_bytes(data[:n])
        _refused(bad, "corrupt or truncated|not a")


def test_corrupt_files_are_refused(tmp_path: Path) -> None:
    """A flipped bit is refused (zip CRCs and the state's own sha256), or -- where it only hits
    zip bookkeeping the state does not depend on, such as a timestamp -- it changes nothing."""
    good = tmp_path / "good.state"
    cm = experienced()
    cm.save(good)
    data = good.read_bytes()
    refused = 0
    positions = range(0, len(data), max(1, len(data) // 60))
    for pos in positions:
        bad = tmp_path / "flip.state"
        flipped = bytearray(data)
        flipped[pos] ^= 0x10
        bad.write_bytes(bytes(flipped))
        try:
            back = CoordinationModule.load(bad)
        except StateError as e:
            assert str(bad) in str(e)
            assert bad.read_bytes() == bytes(flipped)
            refused += 1
        else:
            assert_same_state(cm, back)
    assert refused >= 0.9 * len(positions)


def _rewrite_header(src: Path, dst: Path, **changes: object) -> None:
    """Copy a state file with header fields changed (checksum recomputed by save_state)."""
    rec = load_state(src)
    params = dict(rec.params)
    if "params" in changes:
        params = changes.pop("params")  # type: ignore[assignment]
    name = str(changes.pop("controller", rec.controller))
    save_state(dst, name, params, rec.arrays, rec.counters)
    if changes:  # format/version: edit the JSON member in place
        with np.load(dst) as npz:
            members = {k: npz[k] for k in npz.files}
        header = json.loads(members[HEADER].tobytes())
        header.update(changes)
        members[HEADER] = np.frombuffer(json.dumps(header).encode(), np.uint8)
        buf = io.BytesIO()
        np.savez(buf, **members)
        dst.write_bytes(buf.getvalue())


def test_incompatible_files_are_refused(tmp_path: Path) -> None:
    good = tmp_path / "good.state"
    experienced().save(good)
    params = load_state(good).params
    cases = {
        "version": ({"version": VERSION + 1}, "version"),
        "format": ({"format": "something-else"}, "not an"),
        "name": ({"controller": "VFH"}, "only 'CM'"),
        "extra": ({"params": {**params, "gain": 2.0}}, "incompatible parameters"),
        "missing": (
            {"params": {k: v for k, v in params.items() if k != "vigilance"}},
            "incompatible parameters",
        ),
        "flat": ({"params": {**params, "output": "max"}}, "incompatible parameters"),
        "invalid": ({"params": {**params, "switch.distance": -1.0}}, "invalid parameters"),
        "infinite": ({"params": {**params, "hold.cycles": math.inf}}, "invalid parameters"),
        "huge": ({"params": {**params, "fields.n_direction": 10**9}}, "invalid parameters"),
        "setting": (
            {"params": {k: v for k, v in params.items() if k != "switch.span"}},
            r"incompatible parameters \(missing \['switch.span'\]",
        ),
    }
    for name, (changes, match) in cases.items():
        bad = tmp_path / f"{name}.state"
        _rewrite_header(good, bad, **changes)
        _refused(bad, match)


def test_foreign_and_missing_files_are_refused(tmp_path: Path) -> None:
    _refused(tmp_path / "nothing.state", "cannot read")
    plain = tmp_path / "plain.npz"
    np.savez(plain, x=np.zeros(3))
    _refused(plain, "not a controller state")
    z = tmp_path / "zip.state"
    with zipfile.ZipFile(z, "w") as f:
        f.writestr("readme.txt", "hello")
    _refused(z, "not a controller state|corrupt")
    text = tmp_path / "text.state"
    text.write_text("not a state\n")
    _refused(text, "corrupt or truncated")


def test_the_header_describes_the_file(tmp_path: Path) -> None:
    path = tmp_path / "h.state"
    experienced().save(path)
    with np.load(path) as npz:
        header = json.loads(npz[HEADER].tobytes())
    assert header["format"] == FORMAT and header["version"] == VERSION
    assert header["controller"] == "CM" and len(header["sha256"]) == 64
    assert set(header["arrays"]) == {
        f"{k}_{p}" for k in ("od", "ta", "td") for p in ("prototypes", "weights", "wins")
    }


def test_a_failed_write_leaves_no_partial_file_and_the_old_one_intact(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "keep.state"
    first = experienced(seed=1)
    first.save(path)
    original = path.read_bytes()

    def broken_replace(src: str, dst: str) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(StateError, match=r"keep\.state: cannot write"):
        experienced(seed=2).save(path)
    monkeypatch.undo()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.state"]  # no temp file left
    assert path.read_bytes() == original
    assert_same_state(first, CoordinationModule.load(path))


def test_writing_into_a_read_only_directory_fails_cleanly(read_only_dir: Path) -> None:
    with pytest.raises(StateError, match="cannot write"):
        experienced().save(read_only_dir / "x.state")
    assert list(read_only_dir.iterdir()) == []


def test_a_full_disk_fails_the_save_and_keeps_the_old_file(tmp_path: Path, tmpfs: Tmpfs) -> None:
    if os.geteuid() != 0:
        pytest.skip("needs root to mount a small tmpfs")
    first = experienced(seed=1)
    probe = tmp_path / "probe.state"
    first.save(probe)
    pages = -(-probe.stat().st_size // 4096)
    # room for the saved file and one page more: the next save's temporary copy cannot fit
    with tmpfs(tmp_path / "small", f"size={(pages + 1) * 4096}") as d:
        path = d / "keep.state"
        first.save(path)
        original = path.read_bytes()
        with pytest.raises(StateError, match=r"keep\.state: cannot write"):
            experienced(seed=2).save(path)
        assert sorted(p.name for p in d.iterdir()) == ["keep.state"]  # no temp file left
        assert path.read_bytes() == original
        assert_same_state(first, CoordinationModule.load(path))


def test_writing_where_the_directory_is_missing_fails_cleanly(tmp_path: Path) -> None:
    with pytest.raises(StateError, match="cannot write"):
        experienced().save(tmp_path / "no" / "such" / "dir" / "x.state")
    assert list(tmp_path.iterdir()) == []


def test_params_and_counters_must_be_plain_values(tmp_path: Path) -> None:
    with pytest.raises(StateError, match="not a JSON scalar"):
        save_state(tmp_path / "x", "CM", {"a": [1, 2]}, {}, {})
    assert not (tmp_path / "x").exists()


def _write_version(src: Path, dst: Path, version: int, drop: tuple[str, ...] = ()) -> None:
    """``src`` rewritten as a file of another format version (valid checksum), without the
    parameters and counters in ``drop`` -- as an older build would have written it."""
    from hsoc.controller.state import _digest

    rec = load_state(src)
    params = dict(rec.params)
    if version <= FLAT_VERSION and rec.controller == "CM":
        params = to_flat(params)  # an older build's flat parameters
    params = {k: v for k, v in params.items() if k not in drop}
    counters = {k: v for k, v in rec.counters.items() if k not in drop}
    save_state(dst, rec.controller, params, rec.arrays, counters)
    with np.load(dst) as npz:
        members = {k: npz[k] for k in npz.files}
    header = json.loads(members[HEADER].tobytes())
    header["version"] = version
    header["sha256"] = _digest(header, {k: v for k, v in members.items() if k != HEADER})
    members[HEADER] = np.frombuffer(json.dumps(header).encode(), np.uint8)
    buf = io.BytesIO()
    np.savez(buf, **members)
    dst.write_bytes(buf.getvalue())


V12_NEW = ("seek", "limiter", "switch_distance", "switch_span")
V11_NEW = ("oa_reversal", *V12_NEW)
V10_NEW = ("oa_arc_short", *V11_NEW)
V9_NEW = ("oa_reflex", *V10_NEW)
V8_NEW = ("oa_memory", *V9_NEW)
V7_NEW = ("oa_arc_sides", *V8_NEW)
V6_NEW = ("turn_guard_cycles", "turn_guard_gap", *V7_NEW)
V5_NEW = ("behind_yield", "behind_yield_cycles", *V6_NEW)
V4_NEW = ("od_mirror", "tie_break", "contact_reflex", *V5_NEW)
V1_NEW = ("oa_hold", "monotony_extinction", "near_miss", "near_misses", *V4_NEW)


@pytest.mark.parametrize("version", [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12])
def test_an_older_file_loads_and_acts_as_it_was_saved(tmp_path: Path, version: int) -> None:
    """Formats 1-12 held flat parameters; each version added some (version 2 ``oa_hold`` and
    ``monotony_extinction``, 3 ``near_miss`` and the counter ``near_misses``, 4 ``od_mirror``,
    ``tie_break`` and ``contact_reflex``, 5 ``behind_yield`` and ``behind_yield_cycles``, 6
    ``turn_guard_cycles`` and ``turn_guard_gap``, 7 ``oa_arc_sides``, 8 ``oa_memory``, 9
    ``oa_reflex``, 10 ``oa_arc_short``, 11 ``oa_reversal``, 12 ``seek``, ``limiter`` and the
    switch's distances). An older file still loads, with what its build did for what it lacks
    (:data:`MIGRATIONS`: no hold, the old monotony rule, no near misses, ..., TS on the bearing
    and no speed limiter), turned into parts, so the module acts exactly as the one that saved
    it -- with the laser and with the sonars, moving -- and anything else is refused."""
    assert VERSION == 13 and FLAT_VERSION == 12
    # a module as that version's build made it: the values it lacked, as its build had them
    then = dict(MIGRATIONS[version])
    if version <= 11:
        then["output"] = "gated_ts"  # the switch came with version 12
    cm = experienced(**then)
    drop: tuple[str, ...] = tuple(MIGRATIONS[version])
    if version <= 2:
        cm.near_misses = 0  # the counter came with version 3
        drop = (*drop, "near_misses")
    new = tmp_path / "v13.state"
    cm.save(new)
    old = tmp_path / f"v{version}.state"
    _write_version(new, old, version, drop=drop)
    before = old.read_bytes()
    back = load_controller(old)
    assert old.read_bytes() == before  # a load never writes
    names = {p.name for p in back.parts}
    if version <= 11:
        assert not names & {"gap", "limiter", "switch"} and back.gap is None
    if version <= 10:
        assert "reversal" not in names and back.oa.reversal is False
    if version <= 9:
        arc = back.part("arc")
        assert arc is None or back.oa.arc_short == pytest.approx(math.pi / 2)
    if version <= 8:
        assert "reflex" not in names
    if version <= 7:
        assert "memory" not in names and back.oa.memory.cycles == 0
    if version <= 6:
        assert "arc" not in names and back.oa.arc_sides is False
    if version <= 5:
        assert "guard" not in names
    if version <= 4:
        assert "yield" not in names
    if version <= 3:
        assert not names & {"mirror", "contact"} and back.params()["weighted.tie"] == "mean"
    if version <= 2:
        assert "near-miss" not in names and back.near_misses == 0
    if version == 1:
        assert "hold" not in names and back.params()["monotony.extinction"] == "match"
    assert_same_state(cm, back)
    cm.reset()  # the transient state (field ring, OA's side) is not saved
    rng = np.random.default_rng(5)
    for i in range(60):
        angles = LASER if i < 30 else SONAR
        o = Observation(
            ranges=rng.uniform(0.2, 3.0, angles.size).astype(np.float32),
            angles=angles,
            max_range=5.0,
            target_bearing=float(rng.uniform(-3.0, 3.0)),
            target_distance=float(rng.uniform(0.2, 9.0)),
            pose=(0.03 * i, 0.01 * i, 0.2 * math.sin(i)),  # what the scan memory reads
        )
        assert cm.step(o) == back.step(o)
        if i % 10 == 9:  # and they learn alike
            cm.learn("collision")
            back.learn("collision")
    assert_same_state(cm, back)
    # an old file cannot know a newer parameter; a version-0 file is unknown
    if MIGRATIONS[version]:
        bad = tmp_path / "old-with-new.state"
        _write_version(new, bad, version)
        _refused(bad, f"version {version} file with parameter ")
    zero = tmp_path / "v0.state"
    _write_version(new, zero, 0, drop=V1_NEW)
    _refused(zero, "format version 0; this build reads 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13")
    # a version-3 or later file must have the version-3 counter
    nocount = tmp_path / "v4-no-counter.state"
    _write_version(new, nocount, 4, drop=("near_misses", *V5_NEW))
    _refused(nocount, "counter 'near_misses' missing")
    # a version-4 file must have the version-4 parameters, a version-5 file the version-5 one
    noparam = tmp_path / "v4-no-tie-break.state"
    _write_version(new, noparam, 4, drop=("tie_break", *V5_NEW))
    _refused(noparam, r"missing \['tie_break'\]")
    for v, lacks, missing in (
        (5, V5_NEW, "'behind_yield', 'behind_yield_cycles'"),
        (6, V6_NEW, "'turn_guard_cycles', 'turn_guard_gap'"),
        (7, V7_NEW, "'oa_arc_sides'"),
        (8, V8_NEW, "'oa_memory'"),
        (9, V9_NEW, "'oa_reflex'"),
        (10, V10_NEW, "'oa_arc_short'"),
        (11, V11_NEW, "'oa_reversal'"),
        (12, ("seek",), "'seek'"),
    ):
        lacking = tmp_path / f"v{v}-lacking.state"
        _write_version(new, lacking, v, drop=lacks)
        _refused(lacking, rf"missing \[{missing}\]")


@pytest.mark.parametrize("arc", [False, True])
def test_a_file_keeps_its_own_arc_test_whatever_the_default(tmp_path: Path, arc: bool) -> None:
    """The arc test became the default after version-7 files were first written: a file
    records ``oa_arc_sides``, so a module learned without it loads without it (and decides as
    it did), and one learned with it loads with it."""
    assert CoordinationModule().part("arc") is not None  # today's default
    cm = experienced(oa_arc_sides=arc)
    path = tmp_path / "cm.state"
    cm.save(path)
    back = load_controller(path)
    assert (back.part("arc") is not None) is arc and back.oa.arc_sides is arc
    assert_same_state(cm, back)
    for seed in range(3):  # and the two decide alike from here on
        rng = np.random.default_rng(seed)
        obs = Observation(
            ranges=rng.uniform(0.2, 3.0, 361).astype(np.float32),
            angles=LASER,
            max_range=5.0,
            target_bearing=float(rng.uniform(-3.0, 3.0)),
            target_distance=float(rng.uniform(0.2, 9.0)),
        )
        assert back.step(obs).dhead == cm.step(obs).dhead


# ---------------------------------------------------------------- hostile files (issue 30, 9)


def _npy_header(shape: tuple[int, ...], dtype: str = "<f8") -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        buf, {"descr": dtype, "fortran_order": False, "shape": shape}
    )
    return buf.getvalue()  # the magic string and the header


def _zip(path: Path, members: dict[str, bytes], method: int = zipfile.ZIP_STORED) -> Path:
    with zipfile.ZipFile(path, "w", method) as z:
        for name, data in members.items():
            z.writestr(name, data)
    return path


def _valid_header() -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.frombuffer(json.dumps({"format": FORMAT}).encode(), np.uint8))
    return buf.getvalue()


def test_an_array_declared_far_larger_than_its_bytes_is_refused_before_allocating(
    tmp_path: Path,
) -> None:
    """800 GB declared in a few bytes: an uncaught MemoryError before."""
    bomb = _npy_header((100_000, 1_000_000)) + b"\0" * 64
    f = _zip(tmp_path / "huge.state", {f"{HEADER}.npy": _valid_header(), "w.npy": bomb})
    with pytest.raises(StateError, match=r"array 'w' declares 800000000000 bytes"):
        load_state(f)


def test_a_deeply_nested_header_is_refused(tmp_path: Path) -> None:
    """A RecursionError before."""
    deep = ("[" * 200_000 + "]" * 200_000).encode()
    buf = io.BytesIO()
    np.save(buf, np.frombuffer(deep, np.uint8))
    f = _zip(tmp_path / "deep.state", {f"{HEADER}.npy": buf.getvalue()})
    with pytest.raises(StateError, match="nests too deeply"):
        load_state(f)


def test_a_zip_bomb_is_refused_from_its_directory(tmp_path: Path) -> None:
    """A file under 1 MB that unpacks to 300 MB: 2.07 GB of memory before it was refused."""
    path = tmp_path / "bomb.state"
    n = 300 * 1024 * 1024
    with (
        zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z,
        z.open("w.npy", "w", force_zip64=True) as m,
    ):
        m.write(_npy_header((n // 8,)))
        chunk = b"\0" * (1 << 20)
        for _ in range(n // len(chunk)):
            m.write(chunk)
    assert path.stat().st_size < 1024 * 1024
    with pytest.raises(StateError, match="unpack to"):
        load_state(path)


def test_a_huge_file_is_refused_unread(tmp_path: Path) -> None:
    """A 1 GB file was read whole; a sparse one costs no disk here."""
    path = tmp_path / "big.state"
    with open(path, "wb") as f:
        f.truncate(1 << 30)
    with pytest.raises(StateError, match="more than a state file may hold"):
        load_state(path)
