"""The coordination module closed loop in process: it learns Table III, and what it learned
carries over, frozen, to a world it has never seen.

Ideal model, laser: the runs are deterministic, and seeds >= 1 start from a jittered pose
(``hsoc.bench.episode.START_JITTER``), so the seeds are different approaches to the same
targets.
The bounds are the robust ones of docs/RESULTS.md: the learning CM captures all 15 targets in
every table3 run, with the ideal laser without a collision -- it learns at near misses (its
virtual bumper, ``near_miss``) -- while the paper's rule, learning at collisions only, collides
twice, both times early.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from hsoc.bench.episode import run_episode
from hsoc.controller.cm import CoordinationModule

#: The weighted output neuron and what worked with it (cm's defaults of versions 4-11): TS on
#: the target's bearing, no limiter, OA's reflex where OD is silent.
WEIGHTED = {"plus": ["weighted", {"reflex": {"distance": 0.75}}], "without": ["gap", "limiter"]}


@pytest.mark.parametrize("seed", [0, 1])
def test_cm_learns_table3_all_captures_few_collisions_fewer_later(seed: int) -> None:
    r = run_episode("table3", "laser", "ideal", "cm", seed)
    assert r["captures"] == r["targets_total"] == 15, r
    assert r["collisions"] <= 2, r
    assert r["collisions_second_half"] <= r["collisions_first_half"], r
    assert r["neurons"]["TA"] >= 1 and r["neurons"]["TD"] >= 1
    # with the switch and gap seeking the untrained, frozen module captures as well: learning
    # is not what captures here (docs/RESULTS.md says so)
    blank = run_episode("table3", "laser", "ideal", "cm", seed, learning=False)
    assert blank["captures"] == 15 and blank["neurons"] == {"OD": 0, "TA": 0, "TD": 0}, blank
    # with the weighted output neuron it is: untrained and frozen it cannot balance OA and TS
    weighted = ("cm", WEIGHTED)
    learned = run_episode("table3", "laser", "ideal", weighted, seed)
    assert learned["captures"] == 15, learned
    blank = run_episode("table3", "laser", "ideal", weighted, seed, learning=False)
    assert blank["captures"] <= 2, blank


@pytest.mark.parametrize("first", ["near_miss", "oa_reflex"])
def test_the_virtual_bumper_and_the_reflex_act_before_the_first_collision(first: str) -> None:
    """With the weighted output neuron, same seed, same targets: learning at near misses, or
    OA's reflex where OD is silent, each alone collides less than the module with neither
    (learning at collisions only, the paper's rule, without the reflex), and captures as
    much."""
    neither = {"plus": ["weighted"], "without": ["gap", "limiter"]}
    part = {
        "near_miss": {"near-miss": {"distance": 0.15}},
        "oa_reflex": {"reflex": {"distance": 0.75}},
    }
    one = {**neither, "plus": ["weighted", part[first]]}  # at its former default
    paper = run_episode("table3", "laser", "ideal", ("cm", neither), 0)
    early = run_episode("table3", "laser", "ideal", ("cm", one), 0)
    assert paper["near_misses"] == 0 and paper["collisions"] >= 1, paper
    assert (early["near_misses"] >= 1) == (first == "near_miss"), early
    assert early["collisions"] < paper["collisions"], (early, paper)
    assert early["captures"] >= paper["captures"] == 15


def test_learned_state_saved_then_run_frozen_in_an_unseen_world(tmp_path: Path) -> None:
    """The issue's criterion on three seeds: learned in table3, saved, loaded and run frozen
    in the unseen world, a median of >= 14 captures and <= 2 collisions."""
    captures, collisions = [], []
    for seed in (0, 1, 2):
        path = tmp_path / f"cm{seed}.state"
        learned = run_episode("table3", "laser", "ideal", "cm", seed, save_state=path)
        assert learned["captures"] == 15
        cm = CoordinationModule.load(path)
        frozen = run_episode("transfer", "laser", "ideal", cm, seed, learning=False)
        assert frozen["learning"] is False
        assert cm.collisions == learned["collisions"]  # frozen: its experience did not change
        captures.append(frozen["captures"])
        collisions.append(frozen["collisions"])
    assert sorted(captures)[1] >= 14, captures
    assert sorted(collisions)[1] <= 2, collisions
