"""``hsoc bench paper --quick``: the whole pipeline as a subprocess, its JSON, its files.

The quick run is a smoke run (two seeds, short budgets), so the assertions are about structure
and the behaviours that hold at any length: OA alone never collides in Table I, TS alone never
captures in Table II, the frozen module really is frozen. The full run's numbers are in
docs/RESULTS.md.
"""

from __future__ import annotations

import json
import struct
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from hsoc.bench import paper as bp
from hsoc.bench.configs import CONFIG_LABELS
from hsoc.bench.grid import MAX_WORKERS
from hsoc.bench.paper_checks import checks
from hsoc.bench.paper_layout import CM_AFTER, CM_FROZEN, CM_PAPER, TABLE_ROWS, WORLDS
from hsoc.bench.paper_summary import beats, compare
from hsoc.bench.paper_text import format_markdown, format_tables
from hsoc.bench.progress import Progress
from hsoc.bench.summary import learning_curve

ROOT = Path(__file__).resolve().parent.parent
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _has_matplotlib() -> bool:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


@pytest.fixture(scope="module")
def quick(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], Path, str]:
    out = tmp_path_factory.mktemp("bench")
    proc = subprocess.run(
        [sys.executable, "-m", "hsoc", "bench", "paper", "--quick", "--json", "--out", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,  # a hang guard: the quick run takes 15-60 s, by the machine
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout), out, proc.stderr


def test_the_json_document_has_every_table_and_the_checks(
    quick: tuple[dict[str, Any], Path, str],
) -> None:
    doc, _, _ = quick
    assert doc["bench"] == "paper"
    assert doc["meta"]["plan"]["seeds"] == list(bp.QUICK.seeds)
    assert doc["meta"]["workers"] <= MAX_WORKERS
    assert doc["paper"]["III"]["RS/laser"] == {"captures": 15, "collisions": 9}
    configs = set(CONFIG_LABELS.values())
    for table, rows in TABLE_ROWS.items():
        for ctl in rows:
            cells = doc["summary"][table][ctl]
            assert set(cells) == configs, (table, ctl)
            for s in cells.values():
                assert s["runs"] == len(bp.QUICK.seeds)
                for m in ("captures", "collisions"):
                    assert s[m]["min"] <= s[m]["median"] <= s[m]["max"]
                assert s["curve"][0]["captures"] == 0
                assert s["curve"][-1]["captures"] == s["captures"]["max"]
    names = {c["name"] for c in doc["checks"]}
    assert {"table1_oa_no_collisions", "transfer_frozen", "cm_decision_us"} <= names
    assert all(isinstance(c["met"], bool) for c in doc["checks"])
    assert doc["decision_bench"]["neurons"] == 200.0
    assert doc["decision_bench"]["decision_us_median"] > 0.0
    # every summary keeps its runs by seed, and the "beats" checks pair them run against run
    for s in doc["summary"]["III"]["cm"].values():
        assert [r[0] for r in s["per_run"]] == s["seeds"]
        assert sum(r[2] for r in s["per_run"]) == s["collisions_sum"]
    versus = [c for c in doc["checks"] if "_cm_beats_" in c["name"] or "_cm_vs_" in c["name"]]
    assert {c["name"] for c in versus} == {
        f"{t}_cm_{how}_{base}"
        for t, how in (("tableIII", "vs"), ("tableIV", "vs"), ("clutter", "beats"))
        for base in ("blend", "priority", "ramp")
    }
    for c in versus:
        r = c["value"]["runs"]
        n = len(bp.QUICK.seeds) * len(configs)
        assert r["cm_better"] + r["baseline_better"] + r["neither"] == n
        assert 0.0 < r["p_sign"] <= 1.0
        if "_cm_vs_" in c["name"]:  # beats, level at the floor, or behind, and met unless behind
            assert (c["value"]["verdict"] != "behind or mixed") == c["met"]
    assert "Run against run (same seed)" in format_tables(doc)
    assert {r["world"] for r in doc["runs"] if r["table"] == "clutter"} == {WORLDS["clutter"]}


def test_a_result_file_from_before_the_clutter_table_still_reads(
    quick: tuple[dict[str, Any], Path, str],
) -> None:
    """``--load`` of a results.json written before the clutter table: its checks recompute
    without the clutter ones, and the text and Markdown print the tables it has."""
    doc, _, _ = quick
    old = {**doc, "summary": {k: v for k, v in doc["summary"].items() if k != "clutter"}}
    names = {c["name"] for c in checks(old["summary"], old["decision_bench"])}
    assert "tableIII_cm_vs_priority" in names and not any(n.startswith("clutter") for n in names)
    text, md = format_tables(old), format_markdown(old)
    assert "Table IV" in text and "Clutter" not in text
    assert "**Table IV**" in md and "Clutter" not in md
    assert "Clutter" in format_tables(doc) and "**Clutter**" in format_markdown(doc)


def test_cm_paper_stands_under_the_papers_line_in_text_and_markdown(
    quick: tuple[dict[str, Any], Path, str],
) -> None:
    """Tables III and IV: the paper's line, then cm-paper's, in both outputs; what cm-paper
    and ramp are is said under the tables; cm-paper learns (it is a CM) and never fires a
    near miss, ramp never learns."""
    doc, _, _ = quick
    text, md = format_tables(doc).splitlines(), format_markdown(doc).splitlines()
    for table in ("III", "IV"):
        start = next(i for i, line in enumerate(text) if line.startswith(f"Table {table} "))
        assert text[start + 2].startswith("paper (CM)") and text[start + 3].startswith("cm-paper")
        start = next(i for i, line in enumerate(md) if line.startswith(f"**Table {table}**"))
        assert md[start + 4].startswith("| *paper: CM* | *15 / ")
        assert md[start + 5].startswith("| cm-paper | ")
    assert any(line.startswith("cm-paper: the paper's method alone") for line in text)
    assert any(line.startswith("- *ramp*: today's OA and TS with no learning") for line in md)
    for r in doc["runs"]:
        if r["controller"] == CM_PAPER:
            assert (
                r["learning"] and r["near_misses"] == 0 and set(r["neurons"]) == {"OD", "TA", "TD"}
            )
        if r["controller"] == "ramp":
            assert not r["learning"] and r["neurons"] == {} and "near_misses" not in r


def test_a_result_file_from_before_cm_paper_and_ramp_still_reads(
    quick: tuple[dict[str, Any], Path, str],
) -> None:
    """A results.json written before the cm-paper and ramp rows: its checks recompute without
    the ramp ones, and the text and Markdown print the rows it has."""
    doc, _, _ = quick
    summary = {
        t: {c: v for c, v in rows.items() if c not in (CM_PAPER, "ramp")}
        for t, rows in doc["summary"].items()
    }
    recomputed = checks(summary, doc["decision_bench"])
    old = {**doc, "summary": summary, "checks": recomputed}
    names = {c["name"] for c in recomputed}
    assert "tableIII_cm_vs_priority" in names and not any("ramp" in n for n in names)
    text, md = format_tables(old), format_markdown(old)
    assert "cm-paper" not in text and "ramp" not in text and "vs priority" in text
    assert "| cm-paper |" not in md and "**Table III**" in md


def test_same_targets_for_every_controller_and_the_innate_modules_behave(
    quick: tuple[dict[str, Any], Path, str],
) -> None:
    doc, _, _ = quick
    s = doc["summary"]
    for cfg in CONFIG_LABELS.values():
        assert s["I"]["oa"][cfg]["collisions"]["max"] == 0  # Table I: OA alone never collides
        assert s["II"]["ts"][cfg]["captures"]["max"] == 0  # Table II: TS alone never captures
        assert s["II"]["ts"][cfg]["collisions"]["min"] >= 1  # ... and hits the wall
    checks = {c["name"]: c for c in doc["checks"]}
    assert checks["table1_oa_no_collisions"]["met"] and checks["table2_ts_no_captures"]["met"]
    # one target sequence per world: every controller's runs there have the same total
    totals: dict[str, set[int]] = {}
    for r in doc["runs"]:
        totals.setdefault(r["world"], set()).add(r["targets_total"])
    assert all(len(t) == 1 for t in totals.values()), totals
    assert totals["table3"] == totals["table4"] == {15}
    # Table I explores for the whole budget (after the room's targets too), unless stuck
    budget = doc["meta"]["plan"]["table1_steps"]
    for r in doc["runs"]:
        if r["table"] == "I":
            assert r["steps"] == budget or r["stuck"], r


def test_the_frozen_transfer_run_does_not_learn(quick: tuple[dict[str, Any], Path, str]) -> None:
    doc, _, _ = quick
    frozen = [r for r in doc["runs"] if r["controller"] == CM_FROZEN]
    assert len(frozen) == 4 * len(bp.QUICK.seeds)
    for r in frozen:
        assert r["world"] == "transfer" and r["learning"] is False
        assert [t["world"] for t in r["training"]] == ["table3", "table4"]
    after = [r for r in doc["runs"] if r["controller"] == CM_AFTER]
    assert all(r["world"] == "table4" and r["learning"] for r in after)


def test_results_json_and_the_learning_curves_are_written(
    quick: tuple[dict[str, Any], Path, str],
) -> None:
    doc, out, _ = quick
    written = json.loads((out / "results.json").read_text())
    assert written["summary"] == doc["summary"] and len(written["runs"]) == len(doc["runs"])
    pngs = sorted(out.glob("*.png"))
    if not _has_matplotlib():
        assert pngs == [] and "matplotlib" in doc["plots"]["note"]
        return
    assert [p.name for p in pngs] == sorted(
        f"curves_{c.replace('/', '_')}.png" for c in CONFIG_LABELS.values()
    )
    assert sorted(doc["plots"]["written"]) == [p.name for p in pngs]
    for p in pngs:
        data = p.read_bytes()
        assert data[:8] == PNG_SIGNATURE
        width, height = struct.unpack(">II", data[16:24])  # the IHDR chunk
        assert data[12:16] == b"IHDR" and width >= 400 and height >= 200
        assert 5_000 < len(data) < 300_000  # a small file, but a real plot


def test_json_mode_keeps_stdout_clean(quick: tuple[dict[str, Any], Path, str]) -> None:
    _, out, stderr = quick
    assert "results.json" in stderr  # where it wrote, on stderr, never mixed into the JSON
    assert str(out) in stderr


def test_learning_curve_of_one_run() -> None:
    run = {"curve": [(10, 0, 1), (20, 1, 1), (30, 1, 2), (40, 2, 3)], "collisions": 4}
    assert learning_curve(run) == [1, 3, 4]  # at the 1st capture, the 2nd, the end
    assert learning_curve({"curve": [], "collisions": 0}) == [0]
    assert learning_curve({"curve": [(5, 0, 1)], "collisions": 1}) == [1]


def test_the_pareto_verdict() -> None:
    def s(caps: float, cols: float) -> dict[str, Any]:
        return {"captures": {"median": caps}, "collisions": {"median": cols}}

    assert compare(s(15, 2), s(15, 3)) == "cm better"
    assert compare(s(15, 2), s(6, 2)) == "cm better"
    assert compare(s(15, 2), s(15, 0)) == "baseline better"
    assert compare(s(15, 2), s(0, 1)) == "mixed"
    assert compare(s(15, 2), s(15, 2)) == "equal"


def test_progress_bar_is_plain_text(tmp_path: Path) -> None:
    path = tmp_path / "err.txt"
    with path.open("w") as f:
        bar = Progress("bench", stream=f)
        for i in range(0, 21):
            bar(i, 20)
    lines = path.read_text().splitlines()
    assert 2 <= len(lines) <= 12  # not a tty: one line per tenth, not one per cell
    assert lines[-1].startswith("bench [" + "#" * 30 + "] 20/20")
    with path.open("w") as f:
        quiet = Progress("bench", stream=f, quiet=True)
        quiet(1, 2)
    assert path.read_text() == ""


def _cell(cap_med: float, col_med: float, cap_sum: int, col_sum: int) -> dict[str, Any]:
    return {
        "captures": {"median": cap_med},
        "collisions": {"median": col_med},
        "captures_sum": cap_sum,
        "collisions_sum": col_sum,
    }


def test_runs_are_paired_by_seed_with_a_sign_test() -> None:
    """Run against run on the same seed: Pareto wins either way, the rest "neither", and the
    one-sided sign test of the CM's wins among the decided pairs."""
    cm = {"a": {**_cell(15, 0, 60, 1), "per_run": [[1, 15, 0], [2, 15, 0], [3, 15, 1], [4, 14, 0]]}}
    base = {
        "a": {**_cell(15, 1, 60, 5), "per_run": [[4, 15, 2], [3, 15, 0], [2, 15, 3], [1, 15, 0]]}
    }
    value, _ = beats(cm, base)
    # seed 1 tie, seed 2 CM (0 vs 3), seed 3 baseline (1 vs 0), seed 4 neither (fewer captures,
    # fewer collisions)
    assert value["runs"] == {"cm_better": 1, "baseline_better": 1, "neither": 2, "p_sign": 0.75}
    five = {"a": {**_cell(15, 0, 75, 0), "per_run": [[s, 15, 0] for s in range(5)]}}
    worse = {"a": {**_cell(15, 1, 75, 5), "per_run": [[s, 15, 1] for s in range(5)]}}
    assert beats(five, worse)[0]["runs"]["p_sign"] == 0.031  # 5 of 5: 2**-5 (2 digits)
    assert beats(worse, five)[0]["runs"]["p_sign"] == 1.0  # 0 of 5
    assert "runs" not in beats({"a": _cell(15, 0, 15, 0)}, {"a": _cell(15, 0, 15, 0)})[0]


def test_beating_a_baseline_needs_no_worse_cell_and_fewer_collisions_in_sum() -> None:
    """Both at the floor (15/0 medians) is "equal" in a cell; the sums over the seeds and the
    four configurations then decide. A cell whose medians favour the baseline loses the table
    whatever the sums say."""
    floor = _cell(15, 0, 150, 1)
    cm = {"a": floor, "b": _cell(15, 0, 150, 2)}
    value, met = beats(cm, {"a": floor, "b": _cell(15, 2, 150, 25)})
    assert met and value["cells"] == {"a": "equal", "b": "cm better"}
    assert value["sums"] == {"cm": [300, 3], "baseline": [300, 26]}
    # equal everywhere, but the baseline collided less in sum: not beaten
    value, met = beats(cm, {"a": _cell(15, 0, 150, 0), "b": _cell(15, 0, 150, 0)})
    assert not met and set(value["cells"].values()) == {"equal"}
    # fewer collisions in sum, but one configuration's medians favour the baseline
    _, met = beats(cm, {"a": _cell(15, 0, 150, 9), "b": _cell(15, 0, 150, 0)})
    assert met
    _, met = beats(
        {"a": floor, "b": _cell(15, 1, 150, 8)},
        {"a": _cell(15, 0, 150, 30), "b": _cell(15, 0, 150, 0)},
    )
    assert not met
    # fewer collisions, but fewer captures too
    _, met = beats(cm, {"a": _cell(15, 0, 151, 9), "b": _cell(15, 0, 150, 9)})
    assert not met


def test_not_worse_passes_at_the_floor_where_beating_cannot() -> None:
    """``strict=False``: no worse cell and no more collisions at equal or more captures. Both
    at the floor everywhere is level, not beaten; one collision more in sum is behind."""
    floor = {"a": _cell(15, 0, 150, 0), "b": _cell(15, 0, 150, 0)}
    assert not beats(floor, floor)[1]
    assert beats(floor, floor, strict=False)[1]
    one = {"a": _cell(15, 0, 150, 1), "b": _cell(15, 0, 150, 0)}
    assert not beats(one, floor, strict=False)[1]
    assert beats(floor, one, strict=False)[1] and beats(floor, one)[1]
    # more captures at no more collisions is not worse either; fewer captures is
    assert beats({"a": _cell(15, 0, 151, 0)}, {"a": _cell(15, 0, 150, 0)}, strict=False)[1]
    assert not beats({"a": _cell(15, 0, 149, 0)}, {"a": _cell(15, 0, 150, 0)}, strict=False)[1]


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (None, "cannot read"),
        ("{bad", "is not JSON"),
        ('{"bench": "ablate"}', "is not an 'hsoc bench paper' result file"),
        ('{"bench": "paper", "meta": {"plan": {}}, "summary": {}, "checks": []}', "decision_bench"),
    ],
)
def test_a_bad_result_file_is_refused_with_a_clear_message(
    tmp_path: Path, content: str | None, message: str
) -> None:
    """``--load`` of a missing, broken or foreign file: exit 2 and one line saying what is
    wrong, no traceback, nothing written."""
    path = tmp_path / "results.json"
    if content is not None:
        path.write_text(content)
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "hsoc", "bench", "paper", "--load", str(path), "--out", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2, proc.stderr
    assert message in proc.stderr and "Traceback" not in proc.stderr
    assert proc.stdout == "" and not out.exists()


def test_the_doc_block_is_rewritten_in_place_and_names_the_code(
    quick: tuple[dict[str, Any], Path, str], tmp_path: Path
) -> None:
    doc, _, _ = quick
    path = tmp_path / "R.md"
    path.write_text(f"head\n{bp.DOC_BEGIN}\nstale\n{bp.DOC_END}\nfoot\n")
    bp.update_doc(str(path), doc)
    text = path.read_text()
    assert text.startswith("head\n") and text.endswith("foot\n") and "stale" not in text
    assert "**Table III**" in text and "code " in text and f"{doc['meta']['runs']} runs" in text
    assert doc["meta"]["code"]["package"]
    other = tmp_path / "other.md"
    other.write_text("no block here\n")
    with pytest.raises(ValueError, match="no block"):
        bp.update_doc(str(other), doc)
    assert other.read_text() == "no block here\n"  # refused: never appended blindly
