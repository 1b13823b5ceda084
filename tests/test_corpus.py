"""hsoc.bench.corpus: corpus names resolve to world specs with the split declared before any run."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from hsoc.bench import corpus

DATA = Path(__file__).resolve().parent / "data" / "barn"


def test_barn_reference_length_follows_the_challenges_formula(tmp_path: Path) -> None:
    import numpy as np

    # cells (17, 0) and (17, 1) are at x = 0.15 * 17 - 4.575 = -2.025, y = 5.075 and 5.225:
    # start (-2, 3) -> (-2.025, 5.075) -> (-2.025, 5.225) -> goal (-2, 13)
    np.save(tmp_path / "path_7.npy", np.array([[17, 0], [17, 1]], dtype=np.int64))
    length = corpus.barn_reference_length(tmp_path / "path_7.npy")
    expected = np.hypot(0.025, 2.075) + 0.15 + np.hypot(0.025, 7.775)
    assert length == pytest.approx(expected)
    assert corpus.barn_reference_length(tmp_path / "path_8.npy") is None


def test_the_shipped_barn_reference_paths_are_longer_than_the_straight_line() -> None:
    for i in (0, 6):
        length = corpus.barn_reference_length(DATA / f"path_{i}.npy")
        assert length is not None and 10.0 < length < 20.0


def test_barn_names_carry_the_protocol_and_the_split(tmp_path: Path) -> None:
    for i in (0, 6, 7, 150):
        (tmp_path / f"world_{i}.world.gz").write_bytes(b"")
    shutil.copy(DATA / "path_6.npy", tmp_path / "path_6.npy")
    specs = {s.barn_index: s for s in corpus.resolve("barn-all", barn_dir=str(tmp_path))}
    assert set(specs) == {0, 6, 7, 150}
    assert [specs[i].split for i in (0, 6, 7, 150)] == ["test", "test", "train", "test"]
    assert specs[6].reference_m is not None and specs[0].reference_m is None
    assert specs[7].task == {"start": (-2.0, 3.0, 90.0), "goal": (-2.0, 13.0), "goal_radius": 1.0}
    assert [s.barn_index for s in corpus.resolve("barn", barn_dir=str(tmp_path))] == [0, 6, 150]
    assert [s.barn_index for s in corpus.resolve("barn-train", barn_dir=str(tmp_path))] == [7]


def test_a_barn_train_sample_spreads_over_the_difficulty_order(tmp_path: Path) -> None:
    for i in range(1, 12):  # 6 is test; train 1-5, 7-11
        (tmp_path / f"world_{i}.world.gz").write_bytes(b"")
    sample = corpus.resolve("barn-train:3", barn_dir=str(tmp_path))
    assert [s.barn_index for s in sample] == [1, 7, 11]
    assert {s.split for s in sample} == {"train"}
    for bad in ("barn-train:0", "barn-train:x"):
        with pytest.raises(corpus.CorpusError, match="barn-train:COUNT"):
            corpus.resolve(bad, barn_dir=str(tmp_path))


def test_generated_seeds_from_ten_thousand_are_test() -> None:
    test = corpus.resolve("generated:clutter:3")
    assert [s.seed for s in test] == [10_000, 10_001, 10_002]
    assert {s.split for s in test} == {"test"}
    train = corpus.resolve("generated:clutter:2:5")
    assert [(s.seed, s.split) for s in train] == [(5, "train"), (6, "train")]


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ("generated:nosuch:3", "no family"),
        ("generated:clutter", "generated:FAMILY:COUNT"),
        ("generated:clutter:x", "integers"),
        ("generated:clutter:0", ">= 1"),
        ("/no/such/place", "not a corpus"),
    ],
)
def test_bad_corpus_names_say_what_is_wrong(text: str, says: str) -> None:
    with pytest.raises(corpus.CorpusError, match=says):
        corpus.resolve(text)


def test_a_missing_barn_folder_says_how_to_give_one(tmp_path: Path) -> None:
    with pytest.raises(corpus.CorpusError, match="--barn-dir"):
        corpus.resolve("barn", barn_dir=str(tmp_path / "nothing"))
    with pytest.raises(corpus.CorpusError, match="no BARN worlds"):
        corpus.resolve("barn", barn_dir=str(tmp_path))


def test_a_folder_takes_world_files_and_not_sidecars(tmp_path: Path) -> None:
    for name in ("a.toml", "b.map", "b.task.toml", "c.yaml", "notes.txt"):
        (tmp_path / name).write_text("")
    specs = corpus.resolve(str(tmp_path))
    assert [s.name for s in specs] == ["a", "b", "c"]
    assert {s.split for s in specs} == {"test"}


def test_evenly_spreads_over_the_order() -> None:
    specs = [corpus.WorldSpec(name=str(i), kind="file", split="test") for i in range(25)]
    assert [s.name for s in corpus.evenly(specs, 3)] == ["0", "12", "24"]
    assert len(corpus.evenly(specs[:2], 3)) == 2
