"""The MCAP recording of a run: a real run (lockstep simulator, RunService, real zenoh), its
record and its MCAP fetched over the daemon's queryables, read back with mcap's own reader."""

from __future__ import annotations

import base64
import dataclasses
import io
import json
import math
import subprocess
import sys
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import zenoh
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from zenoh_helpers import wait_until

from hsoc.client.mcap_export import record_to_mcap, shipped_world, write_mcap
from hsoc.client.mcap_schemas import CHANNELS, CYCLE_S
from hsoc.client.service import RunService
from hsoc.protocol import ProtocolError, keys
from hsoc.protocol.runs import RunError, RunRecord, RunRequest, decode_run, record_dict
from hsoc.protocol.zconf import ZenohOptions, open_session
from hsoc.server.core import RobotServer
from hsoc.server.sim import Simulator, load_world
from hsoc.server.simbackend import SimBackend

NAME = "mcapd"
STEPS = 1500


@dataclass
class Exported:
    record: RunRecord
    data: bytes
    session: zenoh.Session
    data_dir: Path


def _get(s: zenoh.Session, key: str) -> tuple[bytes | None, RunError | None]:
    for r in s.get(key, timeout=15.0):
        if r.ok is not None:
            return r.ok.payload.to_bytes(), None
        assert r.err is not None
        return None, decode_run(r.err.payload.to_bytes(), RunError)
    raise AssertionError(f"no reply on {key}")


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Exported]:
    s = open_session(ZenohOptions(listen=[], connect=[]))
    stop = threading.Event()
    server = RobotServer(s, "r1", SimBackend(Simulator(load_world("highrisk"))), clock="lockstep")
    t = threading.Thread(target=server.run, args=(stop,), daemon=True)
    t.start()
    data_dir = tmp_path_factory.mktemp("mcap-data")
    svc = RunService(s, NAME, data_dir, robots=["r1"]).start()
    try:
        # highrisk (targets within a robot length of an obstacle), the realistic laser: TS alone
        # captures the first target and then drives into an obstacle and stays pressed against
        # it (the learning CM, since OA's reflex where OD is silent, touches nothing on its way
        # to a target in any of the short runs tried, so it cannot give both markers)
        req = RunRequest(
            robot="r1",
            controller="ts",
            world="highrisk",
            model="realistic",
            ranger="laser",
            seed=1,
            steps=STEPS,
        )
        run_id = svc.start_run(req).run_id
        assert wait_until(lambda: not svc.status().running, 120), "the run did not end"
        raw, err = _get(s, keys.run_record(NAME, run_id))
        assert err is None, err
        record = decode_run(raw, RunRecord)
        data, err = _get(s, keys.run_mcap(NAME, run_id))
        assert err is None and data is not None, err
        yield Exported(record, data, s, data_dir)
    finally:
        svc.close()
        stop.set()
        t.join(5)
        s.close()


def _messages(data: bytes) -> list[tuple[Any, Any, Any]]:
    """Every message in file order (as a streaming player meets them), CRCs checked."""
    reader = make_reader(io.BytesIO(data), validate_crcs=True)
    return list(reader.iter_messages(log_time_order=False))


def test_the_run_is_a_real_run_with_a_capture_and_a_collision(exported: Exported) -> None:
    rec = exported.record
    assert rec.summary.status == "finished" and 100 < rec.summary.steps <= STEPS
    assert rec.summary.captures == 1 and rec.summary.targets_total == 15
    kinds = {e.kind for e in rec.events}
    assert {"collision", "capture"} <= kinds, kinds  # markers and log levels get exercised
    assert len(rec.trajectory) > 50 and len(rec.curve) >= 2  # a pose every 5 steps


def test_the_summary_lists_foxglove_schemas_and_counts_every_message(exported: Exported) -> None:
    rec = exported.record
    summary = make_reader(io.BytesIO(exported.data)).get_summary()
    assert summary is not None and summary.statistics is not None
    topics = {c.topic: c for c in summary.channels.values()}
    assert set(topics) == set(CHANNELS) - {"/plan/map", "/plan/path"}  # ts plans nothing
    for topic, ch in topics.items():
        schema = summary.schemas[ch.schema_id]
        assert ch.message_encoding == "json" and schema.encoding == "jsonschema"
        assert schema.name == CHANNELS[topic]["title"]
        assert json.loads(schema.data)["title"] == schema.name
    names = {t: summary.schemas[c.schema_id].name for t, c in topics.items()}
    assert names["/tf"] == "foxglove.FrameTransform"
    assert names["/robot/pose"] == "foxglove.PoseInFrame"
    assert names["/robot/trajectory"] == "foxglove.PosesInFrame"
    assert names["/world"] == names["/world/events"] == "foxglove.SceneUpdate"
    assert names["/run/log"] == "foxglove.Log"
    count = {t: summary.statistics.channel_message_counts[c.id] for t, c in topics.items()}
    n_markers = sum(1 for e in rec.events if e.kind in ("collision", "capture") and e.pose)
    assert count == {
        "/tf": len(rec.trajectory),
        "/robot/pose": len(rec.trajectory),
        "/robot/trajectory": 1,
        "/world": 1,
        "/world/events": n_markers,
        "/run/log": len(rec.events),
        "/run/events": len(rec.events),
        "/run/curve": len(rec.curve),
        "/run/config": 1,
        "/run/summary": 1,
    }
    assert summary.statistics.message_count == sum(count.values())
    assert {ci.compression for ci in summary.chunk_indexes} == {"zstd"}
    meta = make_reader(io.BytesIO(exported.data)).iter_metadata()
    assert [(m.name, m.metadata["run_id"]) for m in meta] == [("hsoc.run", rec.summary.run_id)]


def test_log_times_are_monotonic_and_follow_the_cycle_clock(exported: Exported) -> None:
    rec = exported.record
    msgs = _messages(exported.data)
    times = [m.log_time for _, _, m in msgs]
    assert times == sorted(times)  # written in time order, not channel by channel
    t0 = round(rec.summary.started * 1e9)
    assert times[0] == t0
    summary = make_reader(io.BytesIO(exported.data)).get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_start_time == t0
    assert summary.statistics.message_end_time == times[-1]
    poses = [(m, json.loads(m.data)) for _, c, m in msgs if c.topic == "/robot/pose"]
    for (m, p), (step, *_) in zip(poses, rec.trajectory, strict=True):
        assert m.log_time == round((rec.summary.started + step * CYCLE_S) * 1e9)
        st = p["timestamp"]
        assert st["sec"] * 1_000_000_000 + st["nsec"] == m.log_time
    per_topic: dict[str, list[int]] = {}
    for _, c, m in msgs:
        per_topic.setdefault(c.topic, []).append(m.sequence)
    assert all(seqs == list(range(len(seqs))) for seqs in per_topic.values())


def test_the_messages_carry_the_record(exported: Exported) -> None:
    rec = exported.record
    msgs = _messages(exported.data)
    by: dict[str, list[dict[str, Any]]] = {}
    for _, c, m in msgs:
        by.setdefault(c.topic, []).append(json.loads(m.data))
    for p, tf, (_, x, y, th) in zip(by["/robot/pose"], by["/tf"], rec.trajectory, strict=True):
        assert p["frame_id"] == "world" and p["pose"]["position"] == {"x": x, "y": y, "z": 0.0}
        q = p["pose"]["orientation"]
        assert math.isclose(2 * math.atan2(q["z"], q["w"]), math.atan2(math.sin(th), math.cos(th)))
        assert (tf["parent_frame_id"], tf["child_frame_id"]) == ("world", "base_link")
        assert tf["translation"] == p["pose"]["position"] and tf["rotation"] == q
    assert len(by["/robot/trajectory"][0]["poses"]) == len(rec.trajectory)
    assert [e["kind"] for e in by["/run/events"]] == [e.kind for e in rec.events]
    assert [e["step"] for e in by["/run/events"]] == [e.step for e in rec.events]
    levels = {e.kind: lg["level"] for e, lg in zip(rec.events, by["/run/log"], strict=True)}
    assert levels["collision"] == 3 and levels["capture"] == 2  # WARNING, INFO
    pairs = zip(rec.events, by["/run/log"], strict=True)
    assert all(lg["message"].startswith(e.kind) for e, lg in pairs)
    assert [(c["step"], c["captures"], c["collisions"]) for c in by["/run/curve"]] == rec.curve
    (summary,) = by["/run/summary"]
    assert summary["metrics"] == rec.metrics and summary["status"] == "finished"
    (config,) = by["/run/config"]
    assert config["world"] == "highrisk" and config["controller"] == "ts" and config["seed"] == 1
    (scene,) = by["/world"]
    world = load_world("highrisk")
    (ent,) = scene["entities"]
    assert len(ent["lines"]) == 1 + len(world.obstacles)  # the bounds and each obstacle
    assert len(ent["spheres"]) == len(world.targets) == len(ent["texts"])
    markers = [u["entities"][0] for u in by["/world/events"]]
    assert len({m["id"] for m in markers}) == len(markers)  # each stays on the map


def _conforms(value: Any, schema: dict[str, Any], where: str) -> None:
    """The subset of JSON Schema the export's schemas use: type, properties, items, oneOf const."""
    kinds = schema.get("type")
    if kinds is not None:
        py: dict[str, type | tuple[type, ...]] = {
            "object": dict,
            "array": list,
            "string": str,
            "boolean": bool,
            "null": type(None),
            "integer": int,
            "number": (int, float),
        }
        allowed = [kinds] if isinstance(kinds, str) else kinds
        ok = any(
            isinstance(value, py[k]) and not (k in ("integer", "number") and value is True)
            for k in allowed
        )
        assert ok and not (isinstance(value, bool) and "boolean" not in allowed), (where, value)
    if "oneOf" in schema:
        assert value in [c["const"] for c in schema["oneOf"]], (where, value)
    if "minimum" in schema:
        assert value >= schema["minimum"], (where, value)
    if "maximum" in schema:
        assert value <= schema["maximum"], (where, value)
    if isinstance(value, dict):
        for k, sub in schema.get("properties", {}).items():
            if k in value:
                _conforms(value[k], sub, f"{where}.{k}")
    if isinstance(value, list) and "items" in schema:
        for i, v in enumerate(value):
            _conforms(v, schema["items"], f"{where}[{i}]")


def test_every_message_conforms_to_its_channel_schema(exported: Exported) -> None:
    for schema, channel, message in _messages(exported.data):
        assert schema is not None
        _conforms(json.loads(message.data), json.loads(schema.data), channel.topic)
    with pytest.raises(AssertionError):  # the checker itself refuses a wrong message
        _conforms({"timestamp": {"sec": -1, "nsec": 0}}, CHANNELS["/robot/pose"], "/robot/pose")


def test_a_streaming_reader_reads_it_front_to_back(exported: Exported) -> None:
    """As a player that cannot seek does: chunks decompressed in order, CRCs checked."""
    records = list(StreamReader(io.BytesIO(exported.data), validate_crcs=True).records)
    kinds = [type(r).__name__ for r in records]
    assert kinds[0] == "Header" and kinds[-1] == "Footer"
    assert {"Schema", "Channel", "Message", "Statistics", "ChunkIndex", "Metadata"} <= set(kinds)
    summary = make_reader(io.BytesIO(exported.data)).get_summary()
    assert summary is not None and summary.statistics is not None
    assert kinds.count("Message") == summary.statistics.message_count


def test_the_record_and_its_dict_give_the_same_file(exported: Exported) -> None:
    rec = exported.record
    world = shipped_world("highrisk")
    assert record_to_mcap(rec, world) == record_to_mcap(record_dict(rec), world)
    assert record_to_mcap(rec, world) == exported.data  # what the queryable served
    assert shipped_world("no-such-world") is None and shipped_world(None) is None
    bare = make_reader(io.BytesIO(record_to_mcap(rec))).get_summary()
    assert bare is not None and "/world" not in {c.topic for c in bare.channels.values()}


def test_a_record_with_an_infinite_metric_exports_with_it_as_null(exported: Exported) -> None:
    """A record written before the daemon kept only finite values (a DWA run's ``dist`` to
    nothing within its horizon) still exports: JSON has no infinity, the export says null."""
    rec = dataclasses.replace(exported.record, metrics={"controller": {"dist": math.inf}})
    summary = [m for _, c, m in _messages(record_to_mcap(rec)) if c.topic == "/run/summary"]
    assert json.loads(summary[0].data)["metrics"]["controller"] == {"dist": None}


def test_bad_input_is_refused_before_anything_is_written(exported: Exported) -> None:
    d = record_dict(exported.record)
    out = io.BytesIO()
    with pytest.raises(ProtocolError, match="run_id"):
        write_mcap({k: v for k, v in d.items() if k != "run_id"}, out)
    with pytest.raises(ProtocolError, match="trajectory"):
        write_mcap({**d, "trajectory": [[1, 2.0, "x", 0.0]]}, out)
    with pytest.raises(ProtocolError, match="events"):
        write_mcap({**d, "events": [{"step": -1, "t": 0.0, "kind": "collision"}]}, out)
    with pytest.raises(ValueError, match="world"):
        write_mcap(d, out, world={"size": [10.0], "obstacles": [], "targets": []})
    with pytest.raises(TypeError, match="RunRecord"):
        write_mcap([1, 2, 3], out)  # type: ignore[arg-type]
    assert out.getvalue() == b""


def test_the_queryable_answers_errors_for_unknown_runs(exported: Exported) -> None:
    _, err = _get(exported.session, keys.run_mcap(NAME, "20200101T000000-00000000"))
    assert err is not None and err.code == "not_found" and "no run" in err.message
    assert keys.run_mcap(NAME, "abc") == f"hsoc/client/{NAME}/runs/abc/mcap"
    with pytest.raises(ValueError):
        keys.run_mcap(NAME, "a/b")


def test_write_to_a_file(exported: Exported, tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    with open(path, "wb") as f:
        n = write_mcap(exported.record, f, shipped_world("highrisk"))
    summary = make_reader(io.BytesIO(path.read_bytes())).get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == n


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "hsoc", *args],
        cwd=Path(__file__).resolve().parents[2],
        capture_output=True,
        text=True,
        timeout=60,
    )


def test_the_cli_exports_a_run_from_the_history(exported: Exported, tmp_path: Path) -> None:
    run_id = exported.record.summary.run_id
    data = ("--data-dir", str(exported.data_dir))
    out = tmp_path / "run.mcap"
    p = _cli("runs", "export", run_id, str(out), *data)
    assert p.returncode == 0, p.stderr
    assert out.read_bytes() == exported.data and "MCAP" in p.stdout
    p = _cli("runs", "export", "nope", str(tmp_path / "x"), *data)
    assert p.returncode == 1 and "no run 'nope'" in p.stderr and not (tmp_path / "x").exists()
    bad = tmp_path / "missing-dir" / "run.mcap"
    p = _cli("runs", "export", run_id, str(bad), *data)
    assert p.returncode == 1 and "cannot write" in p.stderr
    assert sorted(q.name for q in tmp_path.iterdir()) == ["run.mcap"]  # no temporary left
    p = _cli("runs", "export", "a/b", str(out), *data)
    assert p.returncode == 1 and "run id" in p.stderr


def test_the_old_spelling_still_exports_and_says_what_it_is_now(
    exported: Exported, tmp_path: Path
) -> None:
    out = tmp_path / "run.mcap"
    run_id = exported.record.summary.run_id
    p = _cli("client", "--data-dir", str(exported.data_dir), "--export-mcap", run_id, str(out))
    assert p.returncode == 0, p.stderr
    assert p.stderr == "hsoc: `client --export-mcap` is now `hsoc runs export`\n"
    assert out.read_bytes() == exported.data


def test_the_cli_lists_the_runs_of_the_history(exported: Exported) -> None:
    summary = exported.record.summary
    p = _cli("runs", "list", "--data-dir", str(exported.data_dir))
    assert p.returncode == 0, p.stderr
    (line,) = p.stdout.splitlines()
    assert line.startswith(f"{summary.run_id}  ") and f"  {summary.status}  " in line
    assert f"{summary.steps} steps" in line and f"{summary.collisions} collisions" in line
    p = _cli("runs", "list", "--json", "--data-dir", str(exported.data_dir))
    got = json.loads(p.stdout)
    assert got["total"] == 1 and got["runs"][0]["run_id"] == summary.run_id
    p = _cli("runs", "list", "--status", "failed", "--data-dir", str(exported.data_dir))
    assert p.returncode == 0 and p.stdout == "", p.stderr


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Exported]:
    """A cm run with the gradient planner in ``trap``, its record and MCAP (as above)."""
    s = open_session(ZenohOptions(listen=[], connect=[]))
    stop = threading.Event()
    server = RobotServer(s, "r1", SimBackend(Simulator(load_world("trap"))), clock="lockstep")
    t = threading.Thread(target=server.run, args=(stop,), daemon=True)
    t.start()
    data_dir = tmp_path_factory.mktemp("mcap-plan")
    svc = RunService(s, NAME + "p", data_dir, robots=["r1"]).start()
    try:
        req = RunRequest(robot="r1", controller="cm", planner="gradient", seed=0, steps=300)
        run_id = svc.start_run(req).run_id
        assert wait_until(lambda: not svc.status().running, 120), "the run did not end"
        raw, err = _get(s, keys.run_record(NAME + "p", run_id))
        assert err is None, err
        record = decode_run(raw, RunRecord)
        data, err = _get(s, keys.run_mcap(NAME + "p", run_id))
        assert err is None and data is not None, err
        yield Exported(record, data, s, data_dir)
    finally:
        svc.close()
        stop.set()
        t.join(5)
        s.close()


def test_a_planned_run_carries_its_map_as_a_foxglove_grid_and_its_path(planned: Exported) -> None:
    from hsoc.protocol.plan import map_from_dict

    rec = planned.record
    assert rec.summary.controller == "cm+gradient"
    plans = [e for e in rec.events if e.kind == "plan"]
    assert len(plans) >= 2 and "map" in plans[0].data and "map" in plans[-1].data
    msgs = _messages(planned.data)
    grids = [(sc, json.loads(m.data)) for sc, ch, m in msgs if ch.topic == "/plan/map"]
    paths = [json.loads(m.data) for _, ch, m in msgs if ch.topic == "/plan/path"]
    assert len(paths) == len(plans) and len(grids) == sum("map" in e.data for e in plans)
    assert {sc.name for sc, _ in grids} == {"foxglove.Grid"}
    last = grids[-1][1]
    cell, (x0, y0), cells = map_from_dict(plans[-1].data["map"])
    assert last["column_count"] == cells.shape[1] and last["cell_size"] == {"x": cell, "y": cell}
    assert last["pose"]["position"]["x"] == x0 and last["pose"]["position"]["y"] == y0
    raw = base64.b64decode(last["data"])
    assert raw == cells.tobytes() and len(raw) == last["row_stride"] * cells.shape[0]
    occupied = int(((cells > 50) & (cells != 255)).sum())
    assert occupied > 50, "the trap's barrier and walls are on the map"
    assert paths[-1]["poses"] and paths[-1]["frame_id"] == "world"
    for sc, ch, m in msgs:
        if ch.topic.startswith("/plan/"):
            _conforms(json.loads(m.data), json.loads(sc.data), ch.topic)
