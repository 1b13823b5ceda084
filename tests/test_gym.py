"""hsoc.gym: Gymnasium's own checker passes, and an episode through the Gym env is the same
run, decision for decision, as ``hsoc client`` against a lockstep ``hsoc server sim``."""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys
from pathlib import Path

import gymnasium
import numpy as np
from gymnasium.utils.env_checker import check_env
from zenoh_helpers import ROOT, endpoint, free_port, start_server, stop

from hsoc import gym as hgym
from hsoc.controller import registry


def test_the_env_passes_gymnasiums_checker() -> None:
    env = hgym.NavigateEnv(world="table2", ranger="sonar", model="realistic")
    check_env(env, skip_render_check=True)
    env.close()


def test_make_by_id_with_a_time_limit_and_rewards_from_events() -> None:
    env = gymnasium.make(hgym.ENV_ID, world="trap", max_episode_steps=200)
    obs, info = env.reset(seed=4)
    assert env.observation_space.contains(obs) and info["captures"] == 0
    total, steps, truncated = 0.0, 0, False
    while not truncated:
        obs, reward, terminated, truncated, info = env.step(np.array([0.0, 0.5], np.float32))
        total += reward
        steps += 1
        assert not terminated
    # straight ahead at 0.5 m/s into the trap's U (4 m ahead): it hits, and each hit costs one
    assert steps == 200 and info["collisions"] >= 1 and total == -info["collisions"]
    env.close()


def test_an_episode_through_gym_is_hsoc_clients_step_for_step(tmp_path: Path) -> None:
    world, seed, steps = "table2", 3, 400
    port = free_port()
    server = start_server(port, "--world", world, "--model", "realistic", "--clock", "lockstep")
    data = tmp_path / "data"
    try:
        got = subprocess.run(
            [sys.executable, "-m", "hsoc", "client", "--connect", endpoint(port), "--controller",
             "ts", "--steps", str(steps), "--seed", str(seed), "--data-dir", str(data), "--json"],
            cwd=ROOT, capture_output=True, text=True, timeout=120,
        )  # fmt: skip
    finally:
        stop(server)
    assert got.returncode == 0, got.stderr[-2000:]
    with sqlite3.connect(data / "history.sqlite") as db:
        recorded = db.execute("SELECT step, x, y, th FROM trajectory ORDER BY id").fetchall()
    assert len(recorded) >= steps // 10

    env = hgym.NavigateEnv(world=world, ranger="laser", model="realistic")
    ctl = registry.make("ts")
    ctl.reset()
    _, info = env.reset(seed=seed)
    poses, captures, collisions = [], 0, 0
    for _ in range(steps):
        poses.append(info["pose"])
        act = ctl.step(env.controller_observation())
        # float64, as the daemon sends it (a float32 action rounds 0.3 m/s to 0.30000001)
        _, _, terminated, _, info = env.step(np.array([act.dhead, act.vel]))
        captures, collisions = info["captures"], info["collisions"]
        if terminated:
            break
    env.close()
    for step, x, y, th in recorded:
        assert poses[step] == (x, y, th), step  # exactly: the same floats
    client = json.loads(got.stdout.strip().splitlines()[-1])
    assert (client["captures"], client["collisions"]) == (captures, collisions)
    assert collisions or captures  # a run worth comparing


def test_the_example_runs_an_episode() -> None:
    got = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "gym_episode.py")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert got.returncode == 0, got.stderr[-2000:]
    assert "'captures'" in got.stdout and "'reward'" in got.stdout
