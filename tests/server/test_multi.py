"""The multi-robot simulator: batched casts equal single casts, discs are exact, a batched step of
many robots gives exactly what stepping each alone gives, and shared worlds place robots apart."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest
import zenoh
from zenoh_helpers import free_port

from hsoc.protocol import Cmd, Command
from hsoc.protocol.zconf import ZenohOptions, open_session
from hsoc.server.multi import MultiSimServer, make_sims, robot_ids, spread_starts
from hsoc.server.sim import StepOutput, WorldError, load_world
from hsoc.server.sim.batch import cast_discs_many, cast_many
from hsoc.server.sim.raycast import cast, prepare_beams, prepare_segments


def _free_poses(world: str, n: int, seed: int = 0) -> np.ndarray:
    w = load_world(world)
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        x, y = rng.uniform(0.3, w.size[0] - 0.3), rng.uniform(0.3, w.size[1] - 0.3)
        if w.free(np.array([[x, y]]), 0.3)[0]:
            out.append((x, y, rng.uniform(-math.pi, math.pi)))
    return np.array(out)


def test_batched_cast_equals_one_cast_per_robot() -> None:
    w = load_world("clutter30")
    segs = prepare_segments(w.segments)
    beams = prepare_beams(np.radians(np.linspace(-90, 90, 361)))
    poses = _free_poses("clutter30", 40)
    got = cast_many(poses, beams, segs, 50.0)
    want = np.array([cast(tuple(p), beams, segs, 50.0, False)[0] for p in poses])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    assert cast_many(np.empty((0, 3)), beams, segs, 50.0).shape == (0, 361)


def test_disc_ranges_are_the_exact_ray_circle_distance() -> None:
    beams = prepare_beams(np.radians(np.linspace(-180, 180, 721)[:-1]))
    poses = _free_poses("open", 12, seed=1)
    radius = 0.25
    got = cast_discs_many(poses, beams, poses[:, :2], radius, 50.0, own=np.arange(12))
    for i, (x, y, th) in enumerate(poses):
        for b, a in enumerate(beams.angles):
            d = np.array([math.cos(th + a), math.sin(th + a)])
            best = 50.0
            for j, (cx, cy, _) in enumerate(poses):
                if j == i:
                    continue
                f = np.array([x - cx, y - cy])
                half_b = f @ d
                disc = half_b * half_b - (f @ f - radius * radius)
                if disc >= 0 and -half_b - math.sqrt(disc) > 0:
                    best = min(best, -half_b - math.sqrt(disc))
            assert got[i, b] == pytest.approx(best, abs=1e-9)
    assert np.any(got < 50.0)


def test_spread_starts_are_free_and_apart_and_refuse_an_overfull_world() -> None:
    w = load_world("table1")
    starts = spread_starts(w, 30)
    assert starts[0] == w.robot_start
    pts = np.array([s[:2] for s in starts])
    assert np.all(w.free(pts, w.robot_radius))
    d = np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))
    assert d[np.triu_indices(30, 1)].min() >= 2 * w.robot_radius
    with pytest.raises(WorldError, match="room for only"):
        spread_starts(w, 10_000)
    with pytest.raises(ValueError, match="robot id"):
        robot_ids(2, prefix="bad/prefix")


@pytest.fixture
def session() -> Iterator[zenoh.Session]:
    s = open_session(ZenohOptions(listen=[], connect=[]))
    try:
        yield s
    finally:
        s.close()


def _drive(sims: dict[str, object]) -> None:
    for k, sim in enumerate(sims.values()):
        sim.apply(Command(Cmd.VEL, 0.3 + 0.02 * k))  # type: ignore[attr-defined]
        sim.apply(Command(Cmd.RVEL, 0.2 - 0.03 * k))  # type: ignore[attr-defined]


@pytest.mark.parametrize("shared", [False, True])
def test_a_batched_step_gives_what_stepping_each_robot_alone_gives(
    session: zenoh.Session, shared: bool
) -> None:
    """Realistic model (noise drawn after the cast): the batch must not change one reading."""
    world = load_world("clutter30")
    outs: dict[bool, list[list[StepOutput]]] = {}
    for batch in (True, False):
        sims = make_sims(world, 12, shared=shared, ranger="laser", model="realistic", seed=5)
        _drive(sims)
        server = MultiSimServer(session, sims, clock="lockstep", shared=shared, batch=batch)
        got: list[list[StepOutput]] = [[] for _ in sims]
        for k, rs in enumerate(server.servers):
            rs.publish_step = got[k].append  # type: ignore[method-assign]
        for _ in range(30):
            server.step_robots(range(len(sims)))
        outs[batch] = got
    for a, b in zip(outs[True], outs[False], strict=True):
        for x, y in zip(a, b, strict=True):
            assert (x.sip.x, x.sip.y, x.sip.th, x.sip.collisions) == (
                y.sip.x,
                y.sip.y,
                y.sip.th,
                y.sip.collisions,
            )
            np.testing.assert_allclose(x.scans[0].ranges, y.scans[0].ranges, rtol=0, atol=1e-5)


def test_shared_world_refuses_loading_another_world(session: zenoh.Session) -> None:
    sims = make_sims(load_world("open"), 2, shared=True)
    server = MultiSimServer(session, sims, clock="lockstep", shared=True)
    with pytest.raises(ValueError, match="shared with other robots"):
        server.servers[0].backend.apply(Command(Cmd.SIM_LOAD_WORLD, "table1"))


def test_bench_scale_measures_a_real_loop_and_a_real_viewer() -> None:
    """A smoke run of ``hsoc bench scale``'s trial: 5 robots at 10 Hz for 1.5 s, with the viewer
    process receiving their SIPs (the figure is worthless if nothing left the process)."""
    from hsoc.bench.scale import _Viewer, bench_cast, trial

    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    s = open_session(ZenohOptions(listen=[ep], connect=[]))
    viewer = _Viewer(ep)
    try:
        r = trial(s, viewer, 5, 1.5, shared=True)
    finally:
        viewer.close()
        s.close()
    assert r["passed"] and r["cycles"] >= 12, r
    assert 35 <= r["viewer_sips_per_s"] <= 60, r  # 5 robots x 10 Hz
    c = bench_cast(n=10, rounds=2)
    assert c["cast_batched_ms"] > 0 and c["cast_one_by_one_ms"] > 0
