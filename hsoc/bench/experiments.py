"""The documented experiments and ``hsoc bench experiments``: the paper's tables without zenoh.

Each experiment is a grid of in-process runs (:func:`hsoc.bench.episode.run_episode`, the client
daemon's sync loop without zenoh; :func:`hsoc.bench.grid.run_grid` spreads them over a few
processes) and a summary (:mod:`hsoc.bench.summary`)::

    from hsoc.bench.grid import run_grid
    from hsoc.bench.summary import format_table, summarise
    rows = run_grid(["table3"], ["cm", "blend", "priority", "vfh"], seeds=range(10))
    print(format_table(summarise(rows)))

Here: Tables III and IV (:func:`paper_tables`), other worlds, a grid of any worlds and
controllers, the transfer of a learned module to an unseen world (:func:`transfer`, through
:func:`run_chain`), the ablations of the CM's defaults (:func:`ablation`) and the decision
timing (:func:`hsoc.bench.decision.bench_cm_decision`).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import tempfile
from collections.abc import Iterable, Sequence
from typing import Any

from hsoc.bench.configs import CONFIGS
from hsoc.bench.decision import bench_cm_decision
from hsoc.bench.episode import STEP_BUDGET, STUCK_STEPS, run_episode
from hsoc.bench.grid import MAX_WORKERS, run_grid
from hsoc.bench.specs import ControllerSpec, make_controller, parse_spec, spec_label
from hsoc.bench.summary import ablation_table, format_table, paired_runs, summarise, totals

#: The controllers of the Table III/IV comparison (EXPERIMENTS.md): the learning CM, the fixed
#: baselines (all but VFH driving the same innate OA/TS) and the innate modules alone, all at
#: the same speed.
TABLE_CONTROLLERS: tuple[ControllerSpec, ...] = ("cm", "blend", "priority", "vfh", "oa", "ts")

#: Seeds of the reported tables: 10..19, held out from the seeds 0..4 the defaults were tuned on.
REPORT_SEEDS = tuple(range(10, 20))

#: Ablations (docs/notes/controller-history.md §6.5): each varies one reconstructed choice of the
#: CM's defaults.
ABLATIONS: tuple[ControllerSpec, ...] = (
    "cm",
    ("cm", {"vigilance": 0.7}),
    ("cm", {"vigilance": 0.8}),
    ("cm", {"vigilance": 0.95}),
    ("cm", {"rate": 0.05}),
    ("cm", {"rate": 0.5}),
    ("cm", {"weight_rate": 0.1}),
    ("cm", {"weight_rate": 0.6}),
    ("cm", {"credit.history": 3}),
    ("cm", {"credit.history": 5}),
    ("cm", {"credit.history": 20}),
    ("cm", {"credit.decay": 0.7}),
    ("cm", {"without": ["switch"], "weighted.form": "additive", "weighted.contrast": 1.0}),
    ("cm", {"without": ["switch"], "weighted.form": "additive"}),
    ("cm", {"without": ["switch"], "weighted.form": "gated_oa"}),
    ("cm", {"without": ["switch"]}),
    ("cm", {"without": ["switch"], "weighted.contrast": 1.0}),
    ("cm", {"without": ["switch"], "weighted.bias": 0.5}),
    ("cm", {"switch.span": 0.0}),
    ("cm", {"switch.span": 1.0}),
    ("cm", {"neurons.similarity": "l1", "neurons.od_width": 0.3}),
    ("cm", {"neurons.similarity": "gaussian", "neurons.od_width": 0.15}),
    ("cm", {"neurons.similarity": "dice", "neurons.od_width": 0.25}),
    ("cm", {"neurons.similarity": "inclusion", "neurons.od_width": 0.25}),
    ("cm", {"neurons.similarity": "or_product"}),
    ("cm", {"neurons.od_spread": 2.0}),
    ("cm", {"fields.od_sensors": 0}),
    ("cm", {"extinction": 0.0}),
    ("cm", {"extinction": 0.6}),
    ("cm", {"without": ["monotony"]}),
    ("cm", {"monotony.steps": 50}),
    ("cm", {"monotony.steps": 200}),
    ("cm", {"without": ["contact-learning"]}),
    ("cm", {"neurons.snorm": "probsum"}),
    ("cm", {"neurons.ta_spread": 1.0, "neurons.td_spread": 1.0}),
    ("cm", {"credit.capture_history": 30, "credit.capture_decay": 1.0}),
)


def paper_tables(
    seeds: Iterable[int] = REPORT_SEEDS,
    worlds: Sequence[str] = ("table3", "table4"),
    controllers: Sequence[ControllerSpec] = TABLE_CONTROLLERS,
    workers: int = MAX_WORKERS,
) -> list[dict[str, Any]]:
    """Tables III and IV: every controller, configuration and seed, learning from scratch."""
    return run_grid(worlds, controllers, list(seeds), workers=workers)


def run_chain(
    spec: ControllerSpec,
    ranger: str,
    model: str,
    seed: int,
    train: Sequence[str],
    test: str,
    steps_budget: int = STEP_BUDGET,
    test_budget: int | None = None,
    stuck_steps: int | None = None,
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """One module learns ``train`` in order (one run each, learning on), is saved to a file,
    loaded back and run frozen in ``test`` (for ``test_budget`` steps, default
    ``steps_budget``): (the training runs, the frozen run). ``stuck_steps``: as in
    :func:`run_episode`.

    The first training run is an ordinary from-scratch run; each later one starts with the
    experience of the ones before. The state goes through a file (save, then
    ``load_controller``), as a robot would carry it from one run to the next.
    """
    ctl = make_controller(spec)
    learned = [
        run_episode(w, ranger, model, ctl, seed, steps_budget, stuck_steps=stuck_steps)
        for w in train
    ]
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "cm.state")
        save = getattr(ctl, "save", None)
        if save is None:
            raise TypeError(f"{spec_label(spec)} has no learned state to transfer")
        save(path)
        budget = steps_budget if test_budget is None else test_budget
        frozen = run_episode(
            test,
            ranger,
            model,
            spec,
            seed,
            budget,
            learning=False,
            state=path,
            stuck_steps=stuck_steps,
        )
    frozen["controller"] = f"{spec_label(spec)} frozen after {'+'.join(train)}"
    return learned, frozen


def _run_transfer_cell(args: tuple[Any, ...]) -> dict[str, Any]:
    """Learn in ``train`` (one run each, one module), save, load, run frozen in ``test``."""
    spec, ranger, model, seed, train, test, budget = args
    learned, frozen = run_chain(spec, ranger, model, seed, train, test, budget)
    frozen["training"] = [
        {k: r[k] for k in ("world", "captures", "collisions", "steps")} for r in learned
    ]
    return frozen


def transfer(
    seeds: Iterable[int] = REPORT_SEEDS,
    train: Sequence[str] = ("table3", "table4"),
    test: str = "transfer",
    spec: ControllerSpec = "cm",
    configs: Sequence[tuple[str, str]] = CONFIGS,
    steps_budget: int = STEP_BUDGET,
    workers: int = MAX_WORKERS,
) -> list[dict[str, Any]]:
    """Transfer: learn in ``train`` (in order, one module), save it, run it frozen in ``test``.

    The state goes through a file (save, then ``CoordinationModule.load``), as a robot would
    carry it from one run to the next, so this also exercises persistence.
    """
    cells = [
        (spec, ranger, model, seed, tuple(train), test, steps_budget)
        for ranger, model in configs
        for seed in seeds
    ]
    n = max(1, min(workers, MAX_WORKERS, len(cells)))
    if n == 1:
        return [_run_transfer_cell(c) for c in cells]
    with multiprocessing.get_context("spawn").Pool(n) as pool:
        return pool.map(_run_transfer_cell, cells, chunksize=1)


def ablation(
    settings: Sequence[ControllerSpec] = ABLATIONS,
    seeds: Iterable[int] = range(5),
    worlds: Sequence[str] = ("table3", "table4"),
    workers: int = MAX_WORKERS,
) -> list[dict[str, Any]]:
    """Each ablation setting over ``worlds`` x the four configurations x ``seeds``."""
    return run_grid(worlds, settings, list(seeds), workers=workers)


# ---------------------------------------------------------------- the command


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hsoc bench experiments", description=main.__doc__)
    p.add_argument("what", choices=("tables", "transfer", "ablation", "other", "grid", "bench"))
    p.add_argument("--seeds", type=int, nargs=2, metavar=("FIRST", "STOP"), default=None)
    p.add_argument("--workers", type=int, default=MAX_WORKERS)
    p.add_argument("--out", default=None, help="write every run as JSON here")
    p.add_argument("--worlds", nargs="+", default=["table3", "table4"], help="grid: worlds")
    p.add_argument(
        "--spec", action="append", default=None, help='grid: NAME or NAME:{"param": value}'
    )
    return p


def _checked_specs(p: argparse.ArgumentParser, a: argparse.Namespace) -> list[ControllerSpec]:
    """The ``--spec`` controllers (default ``cm``); for ``grid`` the worlds and every spec are
    tried here, so a typo is a usage error rather than a failure in a worker."""
    specs: list[ControllerSpec] = []
    try:
        specs = [parse_spec(t) for t in (a.spec or ["cm"])]
        if a.what == "grid":
            from hsoc.server.sim import load_world

            for w in a.worlds:
                load_world(w)  # a bad name fails here, with the shipped worlds listed
            for spec in specs:
                try:  # a misspelt or invalid parameter fails here, not in a worker
                    make_controller(spec)
                except TypeError as e:
                    raise ValueError(f"{spec_label(spec)}: {e}") from e
    except ValueError as e:
        p.error(str(e))
    return specs


def _print_grid(rows: Sequence[dict[str, Any]], specs: Sequence[ControllerSpec]) -> None:
    """``grid``'s report: the table, the totals per world and controller, and the first
    controller against each other one, run against run."""
    print(format_table(summarise(rows)))
    for t in totals(rows):
        print(
            f"{t['world']} {t['controller']}: {t['captured']}/{t['offered']} captured, "
            f"{t['collisions']} collisions, {t['complete']}/{t['runs']} runs complete"
        )
    labels = list(dict.fromkeys(spec_label(spec) for spec in specs))
    for other in labels[1:]:
        for w, (wins, losses, neither, p_sign) in paired_runs(rows, labels[0], other).items():
            print(
                f"{w} {labels[0]} vs {other}, run against run: {labels[0]} better {wins}, "
                f"{other} better {losses}, neither {neither}; sign test p = {p_sign:g}"
            )


def _run(
    a: argparse.Namespace, specs: Sequence[ControllerSpec], seeds: range | None
) -> list[dict[str, Any]]:
    """Run the experiment ``a.what`` names, print its report; every run."""
    rows: list[dict[str, Any]]
    if a.what == "tables":
        rows = paper_tables(seeds or REPORT_SEEDS, workers=a.workers)
        print(format_table(summarise(rows)))
    elif a.what == "other":
        rows = run_grid(
            ["cluttered", "highrisk", "trap", "transfer"],
            TABLE_CONTROLLERS,
            list(seeds or REPORT_SEEDS),
            workers=a.workers,
            stuck_steps=STUCK_STEPS,
        )
        print(format_table(summarise(rows)))
    elif a.what == "grid":
        rows = run_grid(
            a.worlds, specs, list(seeds or REPORT_SEEDS), workers=a.workers, stuck_steps=STUCK_STEPS
        )
        _print_grid(rows, specs)
    elif a.what == "transfer":
        rows = transfer(seeds or REPORT_SEEDS, workers=a.workers)
        print(format_table(summarise(rows)))
        for r in rows:
            print(r["ranger"], r["model"], r["seed"], "trained:", r["training"])
    else:
        rows = ablation(seeds=seeds or range(5), workers=a.workers)
        for line in ablation_table(rows):
            print(json.dumps(line))
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    """``hsoc bench experiments tables|transfer|ablation|other|grid|bench [--seeds ...]``.

    ``grid`` runs ``--worlds`` x the four configurations x ``--spec`` controllers (each
    ``NAME`` or ``NAME:{json parameters}``, repeatable) x the seeds, learning from scratch, and
    prints the table and the totals per world and controller.
    """
    p = _parser()
    a = p.parse_args(argv)
    specs = _checked_specs(p, a)
    seeds = range(*a.seeds) if a.seeds else None
    if a.what == "bench":
        print(json.dumps(bench_cm_decision()))
        return 0
    rows = _run(a, specs, seeds)
    if a.out:
        with open(a.out, "w", encoding="utf-8") as f:
            json.dump(rows, f)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
