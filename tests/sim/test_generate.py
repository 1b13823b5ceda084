"""The procedural world generator: every family gives passable worlds, the same text for the same
seed, sane difficulty measures; BARN's automaton on hand-worked fields; impassable candidates
are redrawn from the same stream, and a family that never passes is a clear error."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from hsoc.server.sim import load_world
from hsoc.server.sim.generate import (
    BARN_GOAL,
    BARN_GOAL_RADIUS,
    BARN_SIZE,
    BARN_START,
    FAMILIES,
    MAX_CANDIDATES,
    Candidate,
    GenerationError,
    barn_smooth,
    generate,
)
from hsoc.server.sim.grid import DEFAULT_RESOLUTION, VIEW_RANGE, passable
from hsoc.server.sim.world import WorldError

SEEDS = (0, 1, 2)


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_every_family_generates_passable_worlds_deterministically(
    family: str, tmp_path: Path
) -> None:
    texts = set()
    for seed in SEEDS:
        text, world, report = generate(family, seed)
        texts.add(text)
        assert world.name == f"{family}-{seed}" and report.family == family
        assert report.seed == seed and report.split == "train" and report.candidates >= 1
        path = tmp_path / f"{world.name}.toml"
        path.write_text(text, encoding="utf-8")
        loaded = load_world(path)  # the file is the world the report describes
        assert loaded.obstacles == world.obstacles and loaded.targets == world.targets
        assert loaded.robot_start == world.robot_start
        assert passable(loaded), f"{world.name}: {passable(loaded).reason}"
        d = report.difficulty
        assert {"path_length", "tortuosity", "clearance_mean", "clearance_min"} <= set(d)
        assert {"visibility", "bottleneck"} <= set(d)
        assert all(isinstance(v, float) and math.isfinite(v) for v in d.values())
        assert d["path_length"] > 0 and d["tortuosity"] >= 1.0
        r = world.robot_radius
        assert r - DEFAULT_RESOLUTION <= d["clearance_min"] <= d["clearance_mean"]
        assert d["bottleneck"] >= r - DEFAULT_RESOLUTION
        assert 0.0 < d["visibility"] <= VIEW_RANGE
        assert 0.0 < d["free_fraction"] < 1.0
    assert len(texts) == len(SEEDS)  # different seeds, different worlds
    assert generate(family, SEEDS[0])[0] == generate(family, SEEDS[0])[0]  # and the same again


def test_a_barn_world_is_laid_out_as_barn() -> None:
    _, world, report = generate("barn", 0)
    assert world.size == BARN_SIZE
    assert world.robot_start[:2] == BARN_START[:2]
    assert world.robot_start[2] == pytest.approx(math.pi / 2)
    assert world.targets == (BARN_GOAL,) and world.target_radius == BARN_GOAL_RADIUS
    # the back wall behind the start and the side walls either side of it are obstacles
    x, y = BARN_START[:2]
    assert not world.free(np.array([[x, 1.05]]), 0.0)[0]  # back wall: y in [1.0, 1.15]
    assert not world.free(np.array([[1.05, y], [5.45, y]]), 0.0).any()  # side walls
    assert world.free(np.array([[x, y]]), world.robot_radius)[0]
    assert report.difficulty["path_length"] >= 10.0 - BARN_GOAL_RADIUS - 1e-6


def test_barn_automaton_on_hand_worked_fields() -> None:
    lone = np.zeros((6, 6), dtype=bool)
    lone[0, :] = lone[-1, :] = True  # the side walls
    lone[3, 3] = True  # no filled neighbour: it empties
    out = barn_smooth(lone, 1)
    assert not out[3, 3]
    assert out[0, :].all() and out[-1, :].all()  # wall cells: 3 beyond + 2 along = 5, stay
    hole = np.zeros((6, 6), dtype=bool)
    hole[0, :] = hole[-1, :] = True
    hole[2:5, 1:4] = True
    hole[3, 2] = False  # an empty cell with 8 filled neighbours fills
    assert barn_smooth(hole, 1)[3, 2]
    five = np.zeros((6, 6), dtype=bool)
    five[0, :] = five[-1, :] = True
    five[2, 1:4] = True
    five[3, 1] = five[3, 3] = True  # [3, 2] has exactly 5 filled neighbours: fills
    assert barn_smooth(five, 1)[3, 2]
    five[3, 3] = False  # 4: stays empty
    assert not barn_smooth(five, 1)[3, 2]
    assert np.array_equal(barn_smooth(lone, 0), lone)


def _blocked(rng: np.random.Generator) -> Candidate:
    """A wall across the room without a gap: never passable."""
    rng.random()
    return Candidate(
        "wall", (6.0, 6.0), (3.0, 1.0, 90.0), [(3.0, 3.0, 6.0, 0.2, 0.0)], [(3.0, 5.0)]
    )


def _coin(rng: np.random.Generator) -> Candidate:
    """The same wall, with a 1.5 m gap half the time."""
    if rng.random() < 0.5:
        return _blocked(rng)
    boxes = [(1.0, 3.0, 2.0, 0.2, 0.0), (5.25, 3.0, 1.5, 0.2, 0.0)]
    return Candidate("gap", (6.0, 6.0), (3.0, 1.0, 90.0), boxes, [(3.0, 5.0)])


def test_an_impassable_candidate_is_redrawn_and_a_hopeless_family_is_an_error(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setitem(FAMILIES, "blocked", _blocked)
    monkeypatch.setitem(FAMILIES, "coin", _coin)
    with pytest.raises(GenerationError, match=f"blocked-0: no passable world in {MAX_CANDIDATES}"):
        generate("blocked", 0)
    with pytest.raises(WorldError, match=r"target 0 \(3.00, 5.00\) is unreachable from the start"):
        generate("blocked", 1)
    redrawn = [s for s in range(20) if generate("coin", s)[2].candidates > 1]
    assert redrawn  # about half the seeds' first candidate is walled off
    text, world, report = generate("coin", redrawn[0])
    assert "gap" in text and passable(world) and report.candidates > 1
    assert generate("coin", redrawn[0])[0] == text


def test_unknown_families_and_bad_seeds_are_refused() -> None:
    with pytest.raises(GenerationError, match="unknown world family 'maze'; known: barn, rooms"):
        generate("maze", 0)
    for seed in (-1, 1.5, True):
        with pytest.raises(GenerationError, match="seed must be a non-negative integer"):
            generate("barn", seed)  # type: ignore[arg-type]
