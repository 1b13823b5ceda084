"""``hsoc bench navigate``: BARN's protocol on any corpus, for every controller and configuration.

Each run is one episode of the in-process harness (:func:`hsoc.bench.episode.run_episode`, the
client's sync loop without zenoh) from a fresh controller, in a world of the corpus
(:mod:`hsoc.bench.corpus`): it succeeds when the robot reaches every target (BARN: within 1 m of the
goal) with no collision within the budget (BARN: 100 s, 1000 cycles; a longer task gets a
longer one, :func:`hsoc.bench.navigate_plan.world_budget`); the first collision ends it.
Per run it records:

- ``success``, ``collision``, ``timeout`` (neither: the budget ran out);
- ``time_s``: the time to the goal (successes);
- ``path_m`` and ``spl``: the path driven, and success x shortest / max(driven, shortest), the
  shortest being the robot disc's shortest passable path to within the capture radius
  (:func:`server.sim.grid.shortest_path`);
- ``score``: BARN's, success x OT / clip(AT, 2 OT, 8 OT), OT = the reference path's length over
  the robot's top speed (:data:`hsoc.bench.navigate_runs.TOP_SPEED`, a Pioneer's; BARN uses its
  Jackal's 2 m/s). The reference path is BARN's own (``path_N.npy``) for BARN worlds and our
  planner's path to the goal point for the others. At hsoc's constant 0.3 m/s, half the top
  speed, a run along the shortest path scores 0.5, BARN's maximum too.

Before anything runs, every world is analysed once: a world the robot's disc cannot pass
through is reported as such and not run; the others get their shortest paths and difficulty
measures (:func:`server.sim.grid.difficulty`). Results are summarised per controller and
configuration, and per difficulty band (BARN: its index, which orders its worlds by difficulty;
other corpora: the mean clearance along the shortest path), with a PNG of success against
difficulty. Cells run in up to two local processes, or on a Dask cluster (``--cluster``).

The bench's parts: what runs (:mod:`~hsoc.bench.navigate_plan`), the worlds and their analysis
(:mod:`~hsoc.bench.navigate_worlds`), the runs (:mod:`~hsoc.bench.navigate_runs`), their summary
and the result document (:mod:`~hsoc.bench.navigate_summary`), the tables and the ``--doc``
block (:mod:`~hsoc.bench.navigate_text`) and the PNG (:mod:`~hsoc.bench.navigate_plot`); this
module is the command.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from collections.abc import Sequence
from typing import Any

from hsoc.bench.corpus import CorpusError
from hsoc.bench.files import write_json
from hsoc.bench.grid import MAX_WORKERS
from hsoc.bench.navigate_plan import BUDGET, Plan, make_plan
from hsoc.bench.navigate_plot import write_plot
from hsoc.bench.navigate_runs import run_cluster, run_local, train_all
from hsoc.bench.navigate_summary import document
from hsoc.bench.navigate_text import format_markdown, format_text, update_doc
from hsoc.bench.progress import Progress
from hsoc.bench.provenance import code_at_start_and_end, code_version


def main(
    corpus: str,
    controllers: Sequence[str] | None = None,
    configs: Sequence[tuple[str, str]] | None = None,
    seeds: int = 1,
    budget: int = BUDGET,
    quick: bool = False,
    as_json: bool = False,
    markdown: bool = False,
    out_dir: str | None = None,
    workers: int = MAX_WORKERS,
    cluster: str | None = None,
    cluster_timeout: float | None = None,
    barn_dir: str | None = None,
    doc_file: str | None = None,
    from_file: str | None = None,
    train: str | None = None,
) -> int:
    """``hsoc bench navigate``: plan, run (locally or on a cluster), print, write the files;
    ``from_file``: print (and ``--doc``) a saved navigate.json instead of running; ``train``:
    the learning controllers' trained arms (:func:`hsoc.bench.navigate_plan.make_plan`)."""
    if from_file is not None:
        return _show_saved(from_file, doc_file, as_json, markdown)
    try:
        if train is not None and cluster is not None:
            raise ValueError("--train runs on this machine: leave out --cluster")
        plan = make_plan(corpus, controllers, configs, seeds, budget, quick, barn_dir, train)
    except (CorpusError, ValueError) as e:
        return _failed(e)
    progress = Progress("bench navigate", quiet=as_json)
    code = code_version()
    t0 = time.monotonic()
    try:
        worlds, runs, engine, training = _run(
            plan, progress, workers, cluster, cluster_timeout, out_dir
        )
    except (ConnectionError, ImportError, OSError) as e:
        return _failed(e)
    doc = document(
        plan, worlds, runs, time.monotonic() - t0, engine, code_at_start_and_end(code), training
    )
    notes = [] if out_dir is None else [_write_files(doc, out_dir)]
    if doc_file is not None:
        png_path = os.path.join(out_dir, "navigate.png") if out_dir and doc.get("plot") else None
        try:
            update_doc(doc_file, doc, png_path)
        except (OSError, ValueError) as e:
            return _failed(e)
        notes.append(f"rewrote the {plan.block} block of {doc_file}")
    if as_json:
        print(json.dumps(doc))
    else:
        print(format_markdown(doc) if markdown else format_text(doc))
    for n in notes:
        print(f"bench navigate: {n}", file=sys.stderr)
    return 0


def _failed(e: Exception) -> int:
    """Say why the bench could not go on; its exit status."""
    print(f"hsoc bench navigate: {e}", file=sys.stderr)
    return 2


def _show_saved(from_file: str, doc_file: str | None, as_json: bool, markdown: bool) -> int:
    """Print a saved navigate.json (and rewrite ``doc_file``'s block from it, with the PNG
    beside it if there is one)."""
    try:
        with open(from_file, encoding="utf-8") as f:
            saved = json.load(f)
        if not isinstance(saved, dict) or saved.get("bench") != "navigate":
            raise ValueError(f"{from_file}: not a bench navigate result file")
    except (OSError, ValueError) as e:
        return _failed(e)
    if doc_file is not None:
        beside = os.path.join(os.path.dirname(os.path.abspath(from_file)), "navigate.png")
        try:
            update_doc(doc_file, saved, beside if os.path.exists(beside) else None)
        except (OSError, ValueError) as e:
            return _failed(e)
    fmt = format_markdown if markdown else format_text
    print(json.dumps(saved) if as_json else fmt(saved))
    return 0


def _run(
    plan: Plan,
    progress: Progress,
    workers: int,
    cluster: str | None,
    cluster_timeout: float | None,
    out_dir: str | None,
) -> tuple[dict[str, dict[str, Any]], list[dict[str, Any]], str, list[dict[str, Any]]]:
    """Run the plan on the cluster, or here after training the trained arms (their states in
    ``out_dir``, else in a temporary folder): (worlds, runs, engine, what each training met)."""
    training: list[dict[str, Any]] = []
    if cluster is not None:
        worlds, runs = run_cluster(plan, cluster, progress, cluster_timeout)
        return worlds, runs, f"dask {cluster}", training
    with tempfile.TemporaryDirectory(prefix="hsoc-train-") as folder:
        states = None
        if plan.train is not None:
            states, training = train_all(
                plan, out_dir or folder, workers, Progress("bench navigate: train")
            )
        worlds, runs = run_local(plan, workers, progress, states)
    return worlds, runs, f"{min(workers, MAX_WORKERS)} local processes", training


def _write_files(doc: dict[str, Any], out_dir: str) -> str:
    """navigate.png (if it can be drawn) and navigate.json in ``out_dir``; what was written."""
    os.makedirs(out_dir, exist_ok=True)
    png = os.path.join(out_dir, "navigate.png")
    why = write_plot(doc, png)
    doc["plot"] = None if why else os.path.basename(png)
    path = os.path.join(out_dir, "navigate.json")
    write_json(path, doc)
    return f"wrote {path}" + (f" ({why})" if why else f" and {png}")
