"""``hsoc bench paper``: the paper's Tables I-IV, ours beside theirs.

``hsoc bench paper`` runs, with the in-process harness (:mod:`hsoc.bench.episode`, the client's
sync loop without zenoh), every table of the seed paper in the four configurations (ideal = RS,
realistic = SS; laser = 361 beams, sonar = 7 Pioneer-1 sonars) over held-out seeds, with the
same target sequences (the world files') for every controller:

- **Table I** (``table1``, the exploration room): OA alone must not collide in the whole
  budget; the other controllers run in the same room for comparison (they seek its two
  targets, then explore on: every Table I run lasts the whole budget);
- **Table II** (``table2``, a wall between robot and target): TS alone must capture nothing;
- **Tables III and IV** (``table3``, ``table4``, 15 targets): ``cm-paper`` (the paper's method
  alone, every hsoc addition off: ``controller.cm_paper``) first, under the paper's own line,
  then the learning CM from scratch, ``ramp`` (today's OA and TS with no learning:
  ``controller.ramp``), the fixed blend, priority arbitration and VFH; plus the CM that learned
  ``table3`` first and goes on learning in ``table4`` (experience carried over, "cm after
  table3"). ``cm-paper`` and ``ramp`` also run in clutter;
- **transfer**: that module, saved to a file after ``table3`` + ``table4``, loaded and run
  frozen (no learning at all) in ``transfer``, a world it has never seen; priority and VFH in
  the same world for comparison;
- **clutter** (``cluttered``, 15 targets among many obstacles, learning from the start): the CM
  and the baselines where collisions are not rare. In Tables III and IV the CM and priority
  arbitration both sit at the floor (15 captures, no collision, on nearly every seed), where no
  controller can beat another; this is where "fewer collisions at equal or more captures" can
  be measured;
- the CM decision benchmark (:func:`hsoc.bench.decision.bench_cm_decision`), after the runs.

It prints each table with the paper's numbers in the first line (median [min-max] over seeds),
the issue's targets as checks, and with ``--out DIR`` writes ``DIR/results.json`` (everything,
every run) and ``DIR/curves_<config>.png`` (cumulative collisions against captures, median and
range over seeds, per controller; needs matplotlib, the ``plots`` extra). ``--json`` prints the
same document as ``results.json`` to stdout. Runs are spread over at most two worker processes
(``hsoc.bench.grid.MAX_WORKERS``: the machine is shared).

The bench's parts: the tables' worlds, rows and the paper's numbers
(:mod:`~hsoc.bench.paper_layout`), the summaries and the CM against a baseline
(:mod:`~hsoc.bench.paper_summary`), the checks (:mod:`~hsoc.bench.paper_checks`), the text and
Markdown (:mod:`~hsoc.bench.paper_text`) and the plots (:mod:`~hsoc.bench.paper_plots`); this
module runs the cells, makes the result document and is the command.

``hsoc bench ablate`` (:mod:`hsoc.bench.ablate`) measures what each part of the ``cm`` earns,
on worlds nobody tuned on.
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from typing import Any

from hsoc.bench.configs import CONFIG_LABELS, CONFIGS
from hsoc.bench.decision import bench_cm_decision
from hsoc.bench.episode import STEP_BUDGET, STUCK_STEPS, run_episode
from hsoc.bench.experiments import REPORT_SEEDS, run_chain
from hsoc.bench.files import rewrite_block, write_json
from hsoc.bench.grid import MAX_WORKERS, map_cells
from hsoc.bench.paper_checks import checks
from hsoc.bench.paper_layout import (
    BASELINES,
    CM_AFTER,
    CM_FROZEN,
    CM_PAPER,
    PAPER,
    TABLE_ROWS,
    VERSUS,
    WORLDS,
)
from hsoc.bench.paper_plots import write_plots
from hsoc.bench.paper_summary import summarise
from hsoc.bench.paper_text import format_markdown, format_tables
from hsoc.bench.progress import Progress
from hsoc.bench.provenance import code_version


@dataclass(frozen=True)
class Plan:
    """What one bench run does: seeds, step budgets per table, decision-bench size."""

    seeds: tuple[int, ...]
    table1_steps: int
    table2_steps: int
    table34_steps: int
    transfer_steps: int
    bench_decisions: int
    bench_rounds: int
    stuck_steps: int = STUCK_STEPS


#: The full run: held-out seeds 10..19 (the defaults were tuned on 0..4), Table I for 5000 steps
#: (150 m of exploring, as tests/integration), Table II for 3000, the 15-target runs for
#: ``STEP_BUDGET``.
FULL = Plan(REPORT_SEEDS, 5000, 3000, STEP_BUDGET, STEP_BUDGET, 2000, 5)


#: ``--quick``: two seeds and short budgets, a smoke run of the whole pipeline.
QUICK = Plan((10, 11), 600, 500, 900, 900, 300, 2)


# ---------------------------------------------------------------- the runs


def _episode_cell(args: tuple[Any, ...]) -> list[dict[str, Any]]:
    """One run: ``(table, world, ranger, model, controller, seed, budget, stuck)`` -> [row]."""
    table, world, ranger, model, spec, seed, budget, stuck = args
    # Table I is exploration: the whole budget, after the room's targets too (--keep-going)
    keep = table == "I"
    r = run_episode(world, ranger, model, spec, seed, budget, stuck_steps=stuck, keep_going=keep)
    r["table"] = table
    return [r]


def _chain_cell(args: tuple[Any, ...]) -> list[dict[str, Any]]:
    """The CM's chain: table3 from scratch (Table III's CM run), table4 with that experience
    (Table IV's "cm after table3"), saved, loaded, frozen in ``transfer``."""
    ranger, model, seed, budget34, budget_t, stuck = args
    train = ("table3", "table4")
    learned, frozen = run_chain(
        "cm", ranger, model, seed, train, WORLDS["transfer"], budget34, budget_t, stuck
    )
    t3, t4 = learned
    t3["table"], t4["table"], frozen["table"] = "III", "IV", "transfer"
    t3["controller"], t4["controller"] = "cm", CM_AFTER
    frozen["controller"] = CM_FROZEN
    frozen["training"] = [
        {k: r[k] for k in ("world", "captures", "collisions", "steps")} for r in learned
    ]
    return [t3, t4, frozen]


def _cells(plan: Plan) -> list[tuple[Callable[[Any], list[dict[str, Any]]], tuple[Any, ...]]]:
    """Every cell of the bench, longest first (so two workers finish together)."""
    chain: list[tuple[Callable[[Any], list[dict[str, Any]]], tuple[Any, ...]]] = []
    long: list[tuple[Callable[[Any], list[dict[str, Any]]], tuple[Any, ...]]] = []
    short: list[tuple[Callable[[Any], list[dict[str, Any]]], tuple[Any, ...]]] = []
    stuck = plan.stuck_steps
    for ranger, model in CONFIGS:
        for seed in plan.seeds:
            chain.append(
                (
                    _chain_cell,
                    (ranger, model, seed, plan.table34_steps, plan.transfer_steps, stuck),
                )
            )
            long.append(
                (
                    _episode_cell,
                    ("IV", WORLDS["IV"], ranger, model, "cm", seed, plan.table34_steps, stuck),
                )
            )
            for table in VERSUS:
                for ctl in (*BASELINES, CM_PAPER, *(("cm",) if table == "clutter" else ())):
                    budget = plan.table34_steps
                    args = (table, WORLDS[table], ranger, model, ctl, seed, budget, stuck)
                    long.append((_episode_cell, args))
            for ctl in ("priority", "vfh"):
                tr = ("transfer", WORLDS["transfer"], ranger, model, ctl, seed)
                short.append((_episode_cell, (*tr, plan.transfer_steps, stuck)))
            for table, budget in (("I", plan.table1_steps), ("II", plan.table2_steps)):
                for ctl in TABLE_ROWS[table]:
                    args = (table, WORLDS[table], ranger, model, ctl, seed, budget, stuck)
                    short.append((_episode_cell, args))
    return chain + long + short


def _run_cell(job: tuple[Callable[[Any], list[dict[str, Any]]], tuple[Any, ...]]) -> Any:
    """A worker's cell: ``(fn, args)`` -> ``fn(args)``."""
    fn, args = job
    return fn(args)


def run_paper(
    plan: Plan = FULL,
    workers: int = MAX_WORKERS,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, Any]:
    """Run the whole bench; the result document (see :func:`document`)."""
    t0 = time.perf_counter()
    cells = _cells(plan)
    results = map_cells(_run_cell, cells, workers=workers, progress=progress)
    runs = [r for rs in results for r in rs]
    runs_wall = time.perf_counter() - t0
    decision = bench_cm_decision(decisions=plan.bench_decisions, rounds=plan.bench_rounds)
    return document(runs, plan, workers, runs_wall, time.perf_counter() - t0, decision)


def document(
    runs: Sequence[Mapping[str, Any]],
    plan: Plan,
    workers: int,
    runs_wall: float,
    wall: float,
    decision: Mapping[str, Any],
) -> dict[str, Any]:
    """The result document: meta, the paper's numbers, the summaries, checks, every run."""
    summary = summarise(runs)
    return {
        "bench": "paper",
        "meta": {
            "plan": asdict(plan),
            "workers": workers,
            "configs": {v: {"ranger": k[0], "model": k[1]} for k, v in CONFIG_LABELS.items()},
            "worlds": WORLDS,
            "runs": len(runs),
            "runs_wall_s": round(runs_wall, 1),
            "wall_s": round(wall, 1),
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "code": code_version(),
        },
        "paper": PAPER,
        "summary": summary,
        "decision_bench": dict(decision),
        "checks": checks(summary, decision),
        "runs": [{k: v for k, v in r.items() if k != "elapsed_s"} for r in runs],
    }


# ---------------------------------------------------------------- files

#: The generated block of a Markdown file (``--doc``).
DOC_BEGIN = "<!-- hsoc bench paper: generated, do not edit by hand -->"
DOC_END = "<!-- end of hsoc bench paper -->"


def update_doc(path: str, doc: Mapping[str, Any]) -> None:
    """Rewrite ``path``'s paper block with :func:`format_markdown` and the run's identity
    (:func:`rewrite_block`)."""
    m = doc["meta"]
    code = m.get("code", {})
    commit = str(code.get("commit", code.get("package", "?")))[:12]
    seeds = m["plan"]["seeds"]
    head = (
        f"{m.get('runs', '?')} runs, seeds {seeds[0]}-{seeds[-1]}, in {m.get('wall_s', '?')} s; "
        f"code {commit}{' (dirty)' if code.get('dirty') else ''}\n\n"
    )
    rewrite_block(path, DOC_BEGIN, DOC_END, head + format_markdown(doc))


def load_results(path: str) -> dict[str, Any]:
    """A ``results.json`` written by ``hsoc bench paper --out``; ``ValueError`` with what is
    wrong (missing, unreadable, not JSON, not a paper bench document) otherwise."""
    try:
        with open(path, encoding="utf-8") as f:
            doc = json.load(f)
    except OSError as e:
        raise ValueError(f"cannot read {path}: {e.strerror or e}") from e
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{path} is not JSON: {e}") from e
    if not isinstance(doc, dict) or doc.get("bench") != "paper":
        raise ValueError(f'{path} is not an \'hsoc bench paper\' result file (no "bench": "paper")')
    need = {"meta": dict, "summary": dict, "checks": list, "decision_bench": dict}
    for key, kind in need.items():
        if not isinstance(doc.get(key), kind):
            raise ValueError(f"{path}: '{key}' is missing or not a {kind.__name__}")
    if not isinstance(doc["meta"].get("plan"), dict):
        raise ValueError(f"{path}: 'meta.plan' is missing")
    missing = [t for t in ("I", "II", "III", "IV", "transfer") if t not in doc["summary"]]
    if missing:
        raise ValueError(f"{path}: the summary has no table {', '.join(missing)}")
    return doc


def main_paper(
    quick: bool = False,
    as_json: bool = False,
    out_dir: str | None = None,
    workers: int = MAX_WORKERS,
    seeds: int | None = None,
    markdown: bool = False,
    from_file: str | None = None,
    doc_file: str | None = None,
) -> int:
    """``hsoc bench paper``: run (or read ``from_file``, a results.json), print (text, Markdown
    or JSON), write results.json and the PNGs; ``doc_file``: rewrite its paper block with the
    Markdown tables (:func:`update_doc`)."""
    plan = QUICK if quick else FULL
    if seeds is not None:
        plan = replace(plan, seeds=tuple(range(plan.seeds[0], plan.seeds[0] + seeds)))
    if from_file is not None:
        try:
            doc = load_results(from_file)
        except ValueError as e:
            print(f"hsoc bench paper: {e}", file=sys.stderr)
            return 2
    else:
        doc = run_paper(plan, workers=workers, progress=Progress("bench paper", quiet=as_json))
    notes = [] if out_dir is None else _write_files(doc, out_dir)
    if doc_file is not None:
        try:
            update_doc(doc_file, doc)
        except (OSError, ValueError) as e:
            print(f"hsoc bench paper: {e}", file=sys.stderr)
            return 2
        notes.append(f"rewrote the paper block of {doc_file}")
    if as_json:
        print(json.dumps(doc))
    elif markdown:
        print(format_markdown(doc))
    else:
        print(format_tables(doc))
    for note in notes:
        print(f"bench paper: {note}", file=sys.stderr)
    return 0


def _write_files(doc: dict[str, Any], out_dir: str) -> list[str]:
    """The PNGs and ``results.json`` (which lists them) in ``out_dir``; what was written."""
    notes = []
    os.makedirs(out_dir, exist_ok=True)
    plots = write_plots(doc, out_dir)
    if isinstance(plots, str):
        notes.append(plots)
        doc["plots"] = {"written": [], "note": plots}
    else:
        doc["plots"] = {"written": [os.path.basename(p) for p in plots]}
    path = os.path.join(out_dir, "results.json")
    write_json(path, doc)
    notes.append(f"wrote {path}" + (f" and {len(plots)} PNGs" if isinstance(plots, list) else ""))
    return notes
