"""The coordination module closed loop in process: it learns Table III, and what it learned
carries over, frozen, to a world it has never seen.

Ideal model, laser: the runs are deterministic, and seeds >= 1 start from a jittered pose
(``hsoc.experiments.START_JITTER``), so the seeds are different approaches to the same targets.
The bounds are the robust ones of docs/RESULTS.md: the learning CM captures all 15 targets in
every table3 run, with the ideal laser without a collision -- it learns at near misses (its
virtual bumper, ``near_miss``) -- while the paper's rule, learning at collisions only, collides
twice, both times early.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from controller.cm import CoordinationModule
from hsoc.experiments import run_episode


@pytest.mark.parametrize("seed", [0, 1])
def test_cm_learns_table3_all_captures_few_collisions_fewer_later(seed: int) -> None:
    r = run_episode("table3", "laser", "ideal", "cm", seed)
    assert r["captures"] == r["targets_total"] == 15, r
    assert r["collisions"] <= 2, r
    assert r["collisions_second_half"] <= r["collisions_first_half"], r
    assert r["neurons"]["OD"] >= 1 and r["neurons"]["TA"] >= 1 and r["neurons"]["TD"] >= 1
    # learning is what captures: the same module untrained and frozen cannot balance OA and TS
    # (a handful of learning events, too few to compare halves, make the difference)
    blank = run_episode("table3", "laser", "ideal", "cm", seed, learning=False)
    assert blank["captures"] <= 2 and blank["neurons"] == {"OD": 0, "TA": 0, "TD": 0}, blank


def test_the_virtual_bumper_learns_before_the_first_collision() -> None:
    """Same seed, same targets: learning at near misses collides less than learning at
    collisions only (``near_miss=0``, the paper's rule), and captures as much."""
    bumper = run_episode("table3", "laser", "ideal", "cm", 0)
    paper = run_episode("table3", "laser", "ideal", ("cm", {"near_miss": 0.0}), 0)
    assert bumper["near_misses"] >= 1 and paper["near_misses"] == 0
    assert paper["collisions"] >= 1, paper
    assert bumper["collisions"] < paper["collisions"], (bumper, paper)
    assert bumper["captures"] >= paper["captures"] == 15


def test_learned_state_saved_then_run_frozen_in_an_unseen_world(tmp_path: Path) -> None:
    path = tmp_path / "cm.state"
    learned = run_episode("table3", "laser", "ideal", "cm", 0, save_state=path)
    assert learned["captures"] == 15
    cm = CoordinationModule.load(path)
    frozen = run_episode("transfer", "laser", "ideal", cm, 0, learning=False)
    assert frozen["learning"] is False
    assert frozen["captures"] >= 14, frozen
    assert frozen["collisions"] <= 2, frozen
    assert cm.collisions == learned["collisions"]  # frozen: its experience did not change
