"""``hsoc bench ablate``: the factorial over the cm's parts, and each part's paired effect."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from hsoc.bench import ablate as ba
from hsoc.bench.specs import make_controller, parse_spec

BARN = Path(__file__).resolve().parent / "data" / "barn"


def test_the_cells_are_the_factorial_and_one_left_out_at_a_time() -> None:
    offs = ba.cells(("gap", "learning"), ("hold",))
    assert sorted(map(sorted, offs.values())) == [
        [],
        ["gap"],
        ["gap", "learning"],
        ["hold"],
        ["learning"],
    ]
    assert offs["cm"] == frozenset()
    frozen = next(spec for spec, off in offs.items() if off == {"learning"})
    assert frozen == 'cm:{"learning": false}'
    ctl = make_controller(parse_spec(frozen))
    assert ctl.learning is False  # the spec freezes it
    both = next(spec for spec, off in offs.items() if off == {"gap", "learning"})
    assert json.loads(both.partition(":")[2]) == {"learning": False, "without": ["gap"]}
    with pytest.raises(ValueError, match="unknown part"):
        ba.cells(("gap", "wings"), ())
    with pytest.raises(ValueError, match="either a factor"):
        ba.cells(("gap",), ("gap",))


def _run(spec: str, world: str, success: bool, collision: bool) -> dict[str, Any]:
    return {
        "controller": spec,
        "world": world,
        "ranger": "laser",
        "model": "ideal",
        "seed": 0,
        "success": success,
        "collision": collision,
    }


def test_an_effect_is_the_paired_difference_with_a_bootstrap_interval() -> None:
    """Four worlds; with gap on every run succeeds, with it off half do (one collides, one
    times out), whatever learning is: gap's main effect on success is +50 pp over the 8 pairs,
    learning's 0; hold, left out, loses world w0."""
    offs = ba.cells(("gap", "learning"), ("hold",))
    spec = {frozenset(v): k for k, v in offs.items()}
    runs = []
    for w in ("w0", "w1", "w2", "w3"):
        for learn_off in (False, True):
            ctx = {"learning"} if learn_off else set()
            runs.append(_run(spec[frozenset(ctx)], w, True, False))
            off = frozenset(ctx | {"gap"})
            runs.append(_run(spec[off], w, w in ("w0", "w1"), w == "w2"))
        runs.append(_run(spec[frozenset({"hold"})], w, w != "w0", False))
    eff = {e["part"]: e for e in ba.effects(runs, offs, ("gap", "learning"), ("hold",))}
    assert eff["gap"]["pairs"] == 8 and eff["gap"]["design"] == "factorial"
    assert eff["gap"]["success"][0] == pytest.approx(0.5)
    assert eff["gap"]["collision"][0] == pytest.approx(-0.25)
    lo, hi = eff["gap"]["success"][1:]
    assert 0.0 <= lo <= 0.5 <= hi <= 1.0  # the interval holds the mean, within what can be
    assert eff["learning"]["success"] == [0.0, 0.0, 0.0]
    assert eff["hold"]["design"] == "leave-one-out" and eff["hold"]["pairs"] == 4
    assert eff["hold"]["success"][0] == pytest.approx(0.25)


def test_quick_ablate_runs_end_to_end(tmp_path: Any) -> None:
    """The command on BARN's test worlds shipped with the tests (0 and 6): the four cells of
    gap x learning, their effects
    paired over the worlds, the results file, and the doc block rewritten in place."""
    doc_file = tmp_path / "R.md"
    doc_file.write_text(f"intro\n{ba.DOC_BEGIN}\nold\n{ba.DOC_END}\ntail\n")
    out = subprocess.run(
        [
            *(sys.executable, "-m", "hsoc", "bench", "ablate", "--quick", "--json"),
            *("--barn-dir", str(BARN)),  # the two test worlds shipped with the tests
            *("--workers", "1", "--out", str(tmp_path), "--doc", str(doc_file)),
        ],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    doc = json.loads(out.stdout)
    assert doc["meta"]["factors"] == ["gap", "learning"] and doc["meta"]["others"] == []
    assert len(doc["cells"]) == 4 and doc["meta"]["split"]["worlds_in"] == ["test"]
    worlds = doc["meta"]["worlds_run"]
    assert len(doc["runs"]) == 4 * worlds
    assert {e["part"]: e["pairs"] for e in doc["effects"]} == {
        "gap": 2 * worlds,
        "learning": 2 * worlds,
    }
    assert (tmp_path / "ablate.json").exists()
    text = doc_file.read_text()
    assert text.startswith("intro\n") and text.endswith("tail\n") and "old" not in text
    assert "What each part earns" in text and "| gap |" in text


def test_bad_parts_are_refused_with_a_clear_message() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "hsoc", "bench", "ablate", "--factors", "gap,wings"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert out.returncode == 2 and "unknown part 'wings'" in out.stderr
