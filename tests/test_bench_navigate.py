"""``hsoc bench navigate``: BARN's score, the summaries, and the whole bench as a user runs it."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from hsoc.bench import navigate as bn
from hsoc.bench import provenance
from hsoc.bench.navigate_plan import CONTROLLERS, make_plan, world_budget
from hsoc.bench.navigate_runs import episode, score
from hsoc.bench.navigate_summary import summarise
from hsoc.bench.navigate_text import (
    DOC_BEGIN,
    DOC_END,
    _header,
    _pair_rows,
    format_markdown,
    format_text,
    update_doc,
)

ROOT = Path(__file__).resolve().parent.parent
BARN = ROOT / "tests" / "data" / "barn"


@pytest.mark.parametrize(
    ("time_s", "expected"),
    [
        (100 / 6, 0.5),  # faster than 2 OT is clipped to 2 OT: BARN's 0.5 at most
        (2 * 100 / 6, 0.5),
        (4 * 100 / 6, 0.25),
        (8 * 100 / 6, 0.125),
        (20 * 100 / 6, 0.125),  # slower than 8 OT is clipped to 8 OT
    ],
)
def test_barn_score_clips_the_actual_time(time_s: float, expected: float) -> None:
    # reference 10 m at the top speed 0.6 m/s: OT = 100/6 s
    assert score(True, time_s, 10.0) == pytest.approx(expected)


def test_a_failed_run_scores_nothing() -> None:
    assert score(False, 10.0, 10.0) == 0.0
    assert score(True, None, 10.0) == 0.0


def _run(world: str, ctl: str, ok: bool, col: bool, t: float | None) -> dict[str, Any]:
    return {
        "world": world,
        "controller": ctl,
        "ranger": "laser",
        "model": "ideal",
        "seed": 0,
        "success": ok,
        "collision": col,
        "timeout": not ok and not col,
        "time_s": t,
        "path_m": 10.0,
        "spl": 0.9 if ok else 0.0,
        "score": 0.4 if ok else 0.0,
    }


def test_summaries_count_rates_per_controller_and_band() -> None:
    worlds = {
        "barn-0": {"barn_index": 0, "passable": True},
        "barn-60": {"barn_index": 60, "passable": True},
        "room": {"difficulty": {"clearance_mean": 0.3}, "passable": True},
    }
    runs = [
        _run("barn-0", "a", True, False, 30.0),
        _run("barn-60", "a", False, True, None),
        _run("room", "a", False, False, None),
        _run("barn-0", "b", True, False, 40.0),
    ]
    s = summarise(worlds, runs)
    a = s["table"]["a"]["RS/laser"]
    assert (a["runs"], a["success"], a["collision"], a["timeout"]) == (3, 0.3333, 0.3333, 0.3333)
    assert a["time_s_median"] == 30.0 and a["spl"] == 0.3
    bands = {(b["controller"], b["band"]): b for b in s["bands"]}
    assert bands[("a", "BARN 0-49")]["success"] == 1.0
    assert bands[("a", "BARN 50-99")]["collision"] == 1.0
    assert ("a", "clearance < 0.6 m") in bands
    assert bands[("b", "BARN 0-49")]["time_s_median"] == 40.0


#: A room whose target is walled off: loadable, but no disc can reach the target.
WALLED = """
size = [6.0, 6.0]
[robot]
start = [1.0, 1.0, 0.0]
[[obstacle]]
center = [3.0, 3.0]
size = [6.0, 0.4]
[targets]
sequence = [[5.0, 5.0]]
"""


@pytest.fixture(scope="module")
def quick(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], Path, str]:
    corpus = tmp_path_factory.mktemp("corpus")
    for name in ("world_0.world.gz", "path_0.npy", "world_6.world.gz", "path_6.npy"):
        (corpus / name).write_bytes((BARN / name).read_bytes())
    (corpus / "walled.toml").write_text(WALLED)
    out = tmp_path_factory.mktemp("out")
    args = ["--worlds", str(corpus), "--quick", "--json", "--out", str(out)]
    proc = subprocess.run(
        [sys.executable, "-m", "hsoc", "bench", "navigate", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout), out, proc.stderr


def test_the_quick_bench_runs_every_controller_in_two_configurations(
    quick: tuple[dict[str, Any], Path, str],
) -> None:
    doc, _, _ = quick
    from hsoc.controller import registry

    expected = [c for c in CONTROLLERS if c in registry.names()]
    assert doc["meta"]["controllers"] == expected
    assert doc["meta"]["configs"] == ["RS/laser", "SS/sonar"]
    # two BARN worlds run, the walled room does not
    cells = {(r["world"], r["controller"], r["ranger"], r["model"]) for r in doc["runs"]}
    assert len(doc["runs"]) == len(cells) == 2 * len(expected) * 2
    assert {r["world"] for r in doc["runs"]} == {"barn-0", "barn-6"}
    for r in doc["runs"]:
        assert r["success"] + r["collision"] + r["timeout"] == 1
        assert (r["time_s"] is not None) == r["success"]
        assert 0.0 <= r["score"] <= 0.5 and 0.0 <= r["spl"] <= 1.0
        assert r["steps"] <= doc["meta"]["budget_steps"]
        if r["collision"]:  # the first collision ends a run
            assert r["captures"] == 0 or r["captures"] < r["targets"]


def test_an_impassable_world_is_reported_and_not_run(
    quick: tuple[dict[str, Any], Path, str],
) -> None:
    doc, _, _ = quick
    assert doc["impassable"] == ["walled"]
    assert "unreachable" in doc["worlds"]["walled"]["reason"]


def test_the_results_record_the_split_the_code_and_barns_reference(
    quick: tuple[dict[str, Any], Path, str],
) -> None:
    doc, out, _ = quick
    meta = doc["meta"]
    assert meta["split"]["worlds_in"] == ["test"]
    assert "train" in meta["split"]["declared"]["rule"]
    assert meta["code"]["package"] is not None
    w0 = doc["worlds"]["barn-0"]
    assert w0["split"] == "test" and w0["barn_index"] == 0
    # ours to within the goal's 1 m < ours to the goal itself < BARN's grid path to it
    assert 9.0 < w0["shortest_m"] < w0["planner_reference_m"] < w0["reference_m"] < 20.0
    assert set(w0["difficulty"]) >= {"clearance_mean", "visibility", "tortuosity"}
    saved = json.loads((out / "navigate.json").read_text())
    assert saved["runs"] == doc["runs"]


def test_the_png_of_success_against_difficulty_is_written(
    quick: tuple[dict[str, Any], Path, str],
) -> None:
    doc, out, _ = quick
    pytest.importorskip("matplotlib")
    assert doc["plot"] == "navigate.png"
    assert (out / "navigate.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_text_and_markdown_show_every_controller(
    quick: tuple[dict[str, Any], Path, str],
) -> None:
    doc, _, _ = quick
    text, md = format_text(doc), format_markdown(doc)
    for ctl in doc["meta"]["controllers"]:
        assert f"\n{ctl} " in text
        assert f"| {ctl} |" in md
    assert "impassable, not run: walled" in text


def test_a_bad_corpus_or_controller_is_one_line_and_exit_2(tmp_path: Path) -> None:
    for args in (
        ["--worlds", str(tmp_path / "none")],
        ["--worlds", "generated:clutter:1", "--controllers", "nosuch"],
        ["--worlds", "generated:clutter:1", "--controller", "dwa:{margin: 1}"],
    ):
        proc = subprocess.run(
            [sys.executable, "-m", "hsoc", "bench", "navigate", *args],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert proc.returncode == 2
        assert proc.stderr.startswith("hsoc bench navigate: ")
        assert "Traceback" not in proc.stderr


def test_doc_rewrites_only_its_own_block_and_refuses_a_file_without_one(
    quick: tuple[dict[str, Any], Path, str], tmp_path: Path
) -> None:
    doc, _, _ = quick
    corpus = doc["meta"]["corpus"]
    begin = DOC_BEGIN.format(corpus=corpus)
    end = DOC_END.format(corpus=corpus)
    page = tmp_path / "RESULTS.md"
    page.write_text(f"# Results\n\nbefore\n{begin}\nstale table\n{end}\nafter\n")
    png = tmp_path / "out" / "navigate.png"
    png.parent.mkdir()
    png.write_bytes(b"\x89PNG\r\n\x1a\nfigure")
    update_doc(str(page), doc, str(png))
    text = page.read_text()
    (copied,) = (tmp_path / "img").iterdir()  # beside the page, named by the corpus
    assert copied.name.startswith("navigate_") and copied.read_bytes() == png.read_bytes()
    assert f"](img/{copied.name})" in text
    assert "stale table" not in text
    assert text.startswith("# Results\n\nbefore\n") and text.endswith(f"{end}\nafter\n")
    assert "| controller |" in text
    update_doc(str(page), doc)  # twice: the same block, rewritten in place
    assert page.read_text().count(begin) == 1
    other = tmp_path / "OTHER.md"
    other.write_text("# no block here\n")
    with pytest.raises(ValueError, match="no block"):
        update_doc(str(other), doc)
    assert other.read_text() == "# no block here\n"


def test_a_controller_given_with_parameters_runs_with_them_under_its_own_label() -> None:
    from hsoc.bench.corpus import barn_spec

    spec = barn_spec(BARN / "world_0.world.gz")
    assert spec is not None
    plan = make_plan(str(BARN / "world_0.world.gz"), ["vfhplus", 'vfhplus:{"v_max": 0.1}'])
    assert plan.controllers == ("vfhplus", 'vfhplus:{"v_max": 0.1}')
    world = spec.load()
    runs = [
        episode(world, ("barn-0", ctl, "laser", "ideal", 0, 200, 10.0, 10.0))
        for ctl in plan.controllers
    ]
    assert [r["controller"] for r in runs] == list(plan.controllers)
    # a third of the speed: a third of the path in the same 20 s
    assert runs[1]["path_m"] < 0.5 * runs[0]["path_m"]
    with pytest.raises(ValueError, match="not JSON"):
        make_plan(str(BARN / "world_0.world.gz"), ["vfhplus:{v_max: 1}"])


def test_cm_and_ramp_are_compared_run_for_run_with_a_sign_test() -> None:
    """Four worlds: cm succeeds where ramp collides (w0, w1) or times out (w2); both succeed in
    w3; a collision loses to a timeout. The pair table counts 3 to cm, 0 to ramp, 1 neither."""
    runs = []
    for w, (cm_ok, ramp_ok, ramp_col) in {
        "w0": (True, False, True),
        "w1": (True, False, True),
        "w2": (True, False, False),
        "w3": (True, True, False),
    }.items():
        runs.append(_run(w, "cm", cm_ok, False, 30.0) | {"captures": 1})
        r = _run(w, "ramp", ramp_ok, ramp_col, 30.0 if ramp_ok else None)
        runs.append(r | {"captures": int(ramp_ok)})
    doc = {"meta": {"controllers": ["cm", "ramp"]}, "runs": runs}
    head, rows = _pair_rows(doc)
    assert head[3:6] == ["first better", "second better", "neither"]
    assert rows == [["cm vs ramp", "RS/laser", "4", "3", "0", "1", "0.12"]]
    assert _pair_rows({"meta": {"controllers": ["cm", "dwa"]}, "runs": runs})[1] == []


def test_a_saved_result_file_prints_and_rewrites_the_doc_without_running(
    quick: tuple[dict[str, Any], Path, str], tmp_path: Path
) -> None:
    _, out, _ = quick
    saved = out / "navigate.json"
    corpus = json.loads(saved.read_text())["meta"]["corpus"]
    page = tmp_path / "R.md"
    page.write_text(f"{DOC_BEGIN.format(corpus=corpus)}\nold\n{DOC_END.format(corpus=corpus)}\n")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "hsoc",
            "bench",
            "navigate",
            "--load",
            str(saved),
            "--markdown",
            "--doc",
            str(page),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert "| controller |" in proc.stdout and "old" not in page.read_text()
    bad = tmp_path / "bad.json"
    bad.write_text('{"bench": "paper"}')
    proc = subprocess.run(
        [sys.executable, "-m", "hsoc", "bench", "navigate", "--load", str(bad)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 2 and "not a bench navigate result file" in proc.stderr


def test_a_run_whose_code_changed_under_it_says_so(monkeypatch: pytest.MonkeyPatch) -> None:
    """The code version is taken when a bench starts; if the checkout's code differs at its
    end (a checkout, a stash, an edit to a module the workers had yet to import), the record
    says so and its header calls it not a result."""
    start = {"package": "0.1.0", "commit": "a" * 40, "dirty": False}
    monkeypatch.setattr(provenance, "code_version", lambda: dict(start))
    assert "changed_during_run" not in provenance.code_at_start_and_end(start)
    monkeypatch.setattr(
        provenance, "code_version", lambda: {**start, "dirty": True, "diff_sha256": "x"}
    )
    marked = provenance.code_at_start_and_end(start)
    assert marked["changed_during_run"] is True and marked["commit"] == start["commit"]
    doc = {
        "meta": {
            "corpus": "c",
            "split": {"worlds_in": ["test"]},
            "controllers": ["cm"],
            "configs": ["RS/laser"],
            "seeds": [0],
            "budget_steps": 10,
            "runs": 0,
            "wall_s": 1.0,
            "engine": "x",
            "code": marked,
        },
        "worlds": {},
    }
    assert "CHANGED DURING THE RUN" in _header(doc)


def test_a_longer_task_gets_a_longer_budget() -> None:
    """BARN's 10 m keeps BARN's 1000 cycles; 40 m of targets at 0.3 m/s get three times the
    400 s they take; a world with no reference keeps the plan's budget."""
    assert world_budget(1000, 10.0) == 1000
    assert world_budget(1000, 40.0) == 4000
    assert world_budget(1000, None) == 1000
    assert world_budget(5000, 40.0) == 5000


def test_train_gives_each_learner_an_arm_that_starts_from_its_experience(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--train``: cm first learns through the train world (one run per configuration), saves
    its state in the out folder, and its ``cm@TRAIN`` arm runs the test world from it beside the
    fresh cm and ramp, compared run for run with both; train and test worlds must differ."""
    from hsoc.controller.state import load_controller

    test, train = str(BARN / "world_0.world.gz"), str(BARN / "world_6.world.gz")
    code = bn.main(
        test,
        controllers=["cm", "ramp"],
        configs=[("laser", "ideal")],
        train=train,
        out_dir=str(tmp_path / "new"),  # made when missing
        as_json=True,
    )
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    arm = f"cm@{train}"
    assert doc["meta"]["controllers"] == ["cm", "ramp", arm]
    assert doc["meta"]["block"] == f"{test}@{train}"
    t = doc["meta"]["train"]
    assert t["arms"] == {arm: "cm"} and t["worlds"] == ["barn-6"]
    (met,) = t["met"]
    assert met["controller"] == "cm" and met["runs"] == 1 and met["captures"] == 1
    (state,) = (tmp_path / "new").glob("*.state")
    learned = load_controller(state)
    assert learned.captures == 1 and learned.ta.size >= 1  # the experience the arm starts from
    assert sorted(r["controller"] for r in doc["runs"]) == sorted(["cm", "ramp", arm])
    _, rows = _pair_rows(doc)
    assert [r[0] for r in rows] == ["cm vs ramp", f"{arm} vs cm", f"{arm} vs ramp"]
    assert bn.main(test, controllers=["cm"], train=test) == 2
    assert "train and test worlds overlap: barn-0" in capsys.readouterr().err
    assert bn.main(test, controllers=["ramp"], train=train) == 2
    assert "needs a learning controller" in capsys.readouterr().err
