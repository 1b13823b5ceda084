"""``hsoc bench paper``: the paper's Tables I-IV, ours beside theirs.

``hsoc bench paper`` runs, with the in-process harness (:mod:`hsoc.bench.experiments`, the client's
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
- the CM decision benchmark (:func:`hsoc.bench.experiments.bench_cm_decision`), after the runs.

It prints each table with the paper's numbers in the first line (median [min-max] over seeds),
the issue's targets as checks, and with ``--out DIR`` writes ``DIR/results.json`` (everything,
every run) and ``DIR/curves_<config>.png`` (cumulative collisions against captures, median and
range over seeds, per controller; needs matplotlib, the ``plots`` extra). ``--json`` prints the
same document as ``results.json`` to stdout. Runs are spread over at most two worker processes
(``hsoc.bench.experiments.MAX_WORKERS``: the machine is shared).

``hsoc bench ablate`` (:mod:`hsoc.bench.ablate`) measures what each part of the ``cm`` earns,
on worlds nobody tuned on.
"""

from __future__ import annotations

import json
import math
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from typing import IO, Any

from hsoc.bench import experiments as ex
from hsoc.bench.configs import CONFIGS
from hsoc.bench.decision import bench_cm_decision
from hsoc.bench.episode import STEP_BUDGET, STUCK_STEPS, run_episode
from hsoc.bench.grid import MAX_WORKERS, map_cells
from hsoc.bench.provenance import code_version
from hsoc.bench.summary import learning_curve, sign_test

#: The configurations as the paper names them: (ranger, model) -> label.
CONFIG_LABELS: dict[tuple[str, str], str] = {
    ("laser", "ideal"): "RS/laser",
    ("laser", "realistic"): "SS/laser",
    ("sonar", "ideal"): "RS/sonar",
    ("sonar", "realistic"): "SS/sonar",
}

#: The seed paper's numbers (../shared/seed, Tables I-IV; ../shared/design/EXPERIMENTS.md):
#: Table I collisions of OA alone, Table II captures of TS alone, Tables III/IV captures and
#: collisions of the learning CM (15 targets).
PAPER: dict[str, dict[str, dict[str, int]]] = {
    "I": {c: {"collisions": 0} for c in CONFIG_LABELS.values()},
    "II": {c: {"captures": 0} for c in CONFIG_LABELS.values()},
    "III": {
        "RS/laser": {"captures": 15, "collisions": 9},
        "SS/laser": {"captures": 15, "collisions": 11},
        "RS/sonar": {"captures": 15, "collisions": 10},
        "SS/sonar": {"captures": 15, "collisions": 12},
    },
    "IV": {
        "RS/laser": {"captures": 15, "collisions": 12},
        "SS/laser": {"captures": 15, "collisions": 12},
        "RS/sonar": {"captures": 15, "collisions": 11},
        "SS/sonar": {"captures": 15, "collisions": 12},
    },
}

#: The worlds of each table.
WORLDS = {
    "I": "table1",
    "II": "table2",
    "III": "table3",
    "IV": "table4",
    "transfer": "transfer",
    "clutter": "cluttered",
}

#: Controllers of each table (the row order of the printed tables). "cm after table3" is the
#: module of the chain (table3 -> table4 -> frozen transfer), "cm frozen" its frozen run.
#: "cm-paper" (the paper's method alone, every hsoc addition off) comes first, under the
#: paper's own line, so the reproduction stands beside the paper's numbers; it and "ramp" run
#: in the 15-target tables only (Tables I and II are the innate modules').
CM_AFTER = "cm after table3"
CM_FROZEN = "cm frozen"
CM_PAPER = "cm-paper"
TABLE_ROWS: dict[str, tuple[str, ...]] = {
    "I": ("oa", "cm", "priority", "blend", "vfh"),
    "II": ("ts", "cm", "priority", "blend", "vfh"),
    "III": (CM_PAPER, "cm", "ramp", "priority", "blend", "vfh"),
    "IV": (CM_PAPER, "cm", CM_AFTER, "ramp", "priority", "blend", "vfh"),
    "transfer": (CM_FROZEN, "priority", "vfh"),
    "clutter": (CM_PAPER, "cm", "ramp", "priority", "blend", "vfh"),
}
#: The 15-target tables where the learning CM meets the baselines from scratch.
VERSUS = ("III", "IV", "clutter")
#: The baselines the learning CM is compared with in Tables III, IV and clutter: "ramp" is
#: today's OA and TS with no learning at all (the honest baseline for learning).
BASELINES = ("blend", "priority", "ramp", "vfh")
#: The baselines of the checks (a result file from before 2026-12-24 has no "ramp").
CHECKED_BASELINES = ("blend", "priority", "ramp")
#: What the rows that are not the paper's own controllers are (printed under the tables).
ROW_NOTES = {
    CM_PAPER: "the paper's method alone: learning at collisions (OD) and captures (TA, TD) "
    "only, the additive output neuron, the innate OA without hsoc's additions "
    "(controller/cm_paper.py)",
    "ramp": "today's OA and TS with no learning: OA alone where the path closes nearer than "
    "a fixed distance, else a constant blend (controller/ramp.py)",
}
#: Controllers drawn in the learning-curve plots.
CURVE_CONTROLLERS = ("cm", CM_AFTER, CM_PAPER, "ramp", "priority", "vfh", "blend")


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
FULL = Plan(ex.REPORT_SEEDS, 5000, 3000, STEP_BUDGET, STEP_BUDGET, 2000, 5)
#: ``--quick``: two seeds and short budgets, a smoke run of the whole pipeline.
QUICK = Plan((10, 11), 600, 500, 900, 900, 300, 2)


# ---------------------------------------------------------------- progress


class Progress:
    """A plain-text progress bar on ``stream``: redrawn in place on a terminal, otherwise one
    line every 10% (or nothing with ``quiet``)."""

    def __init__(self, label: str, stream: IO[str] | None = None, quiet: bool = False) -> None:
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.quiet = quiet and not self.tty
        self.t0 = time.monotonic()
        self._last_decile = -1

    def __call__(self, done: int, total: int) -> None:
        if self.quiet or total <= 0:
            return
        elapsed = time.monotonic() - self.t0
        frac = done / total
        eta = elapsed / frac - elapsed if done else math.nan
        width = 30
        bar = "#" * round(width * frac) + "." * (width - round(width * frac))
        eta_s = f"eta {_clock(eta)}" if done and done < total else ""
        line = f"{self.label} [{bar}] {done}/{total} {_clock(elapsed)} {eta_s}".rstrip()
        if self.tty:
            self.stream.write("\r" + line + ("\n" if done == total else ""))
            self.stream.flush()
            return
        decile = int(frac * 10)
        if decile != self._last_decile:
            self._last_decile = decile
            self.stream.write(line + "\n")
            self.stream.flush()


def _clock(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "--:--"
    m, s = divmod(int(seconds + 0.5), 60)
    return f"{m}:{s:02d}"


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
    learned, frozen = ex.run_chain(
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


# ---------------------------------------------------------------- summaries


def _stat(values: Sequence[float]) -> dict[str, float]:
    return {
        "median": float(statistics.median(values)),
        "min": float(min(values)),
        "max": float(max(values)),
    }


def summarise(runs: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, dict[str, Any]]]:
    """``{table: {controller: {config: summary}}}``; a summary holds median/min/max of the
    metrics over seeds, the count of runs capturing everything, of runs with fewer collisions
    in their second half, and the learning curve's median/min/max per capture count."""
    groups: dict[tuple[str, str, str], list[Mapping[str, Any]]] = {}
    for r in runs:
        cfg = CONFIG_LABELS[(r["ranger"], r["model"])]
        groups.setdefault((r["table"], r["controller"], cfg), []).append(r)
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for (table, ctl, cfg), rs in sorted(groups.items()):
        s: dict[str, Any] = {
            "world": rs[0]["world"],
            "runs": len(rs),
            "seeds": [r["seed"] for r in rs],
            "targets_total": rs[0]["targets_total"],
            "steps_budget": rs[0]["steps_budget"],
        }
        for m in (
            "captures",
            "collisions",
            "collisions_first_half",
            "collisions_second_half",
            "steps",
            "path_length",
        ):
            s[m] = _stat([float(r[m]) for r in rs])
        s["all_captured"] = sum(r["captures"] == r["targets_total"] for r in rs)
        s["second_half_fewer"] = sum(
            r["collisions_second_half"] < r["collisions_first_half"] for r in rs
        )
        s["per_run"] = [[r["seed"], r["captures"], r["collisions"]] for r in rs]
        s["captures_sum"] = sum(r["captures"] for r in rs)
        s["collisions_sum"] = sum(r["collisions"] for r in rs)
        s["collisions_first_half_sum"] = sum(r["collisions_first_half"] for r in rs)
        s["collisions_second_half_sum"] = sum(r["collisions_second_half"] for r in rs)
        if all("near_misses" in r for r in rs):  # the learning CM's virtual-bumper events
            s["near_misses"] = _stat([float(r["near_misses"]) for r in rs])
            s["near_misses_first_half_sum"] = sum(r["near_misses_first_half"] for r in rs)
            s["near_misses_second_half_sum"] = sum(r["near_misses_second_half"] for r in rs)
        curves = [learning_curve(r) for r in rs]
        s["curve"] = _curve_stats(curves)
        neurons = [r["neurons"] for r in rs if r.get("neurons")]
        if neurons:
            s["neurons"] = {k: _stat([float(n[k]) for n in neurons]) for k in ("OD", "TA", "TD")}
        out.setdefault(table, {}).setdefault(ctl, {})[cfg] = s
    return out


def _curve_stats(curves: Sequence[Sequence[int]]) -> list[dict[str, float]]:
    """Per capture count k: the median, min and max collisions of the runs that got there."""
    top = max((len(c) for c in curves), default=0)
    out = []
    for k in range(top):
        at = [c[k] for c in curves if len(c) > k]
        out.append({"captures": k, "runs": len(at), **_stat(at)})
    return out


def _med(s: Mapping[str, Any], metric: str) -> float:
    return float(s[metric]["median"])


def checks(summary: Mapping[str, Any], decision: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The issue's targets, each with the measured value and whether it is met."""
    out: list[dict[str, Any]] = []

    def add(name: str, target: str, value: Any, met: bool) -> None:
        out.append({"name": name, "target": target, "value": value, "met": bool(met)})

    t1 = summary["I"]["oa"]
    worst = {c: t1[c]["collisions"]["max"] for c in t1}
    add(
        "table1_oa_no_collisions",
        "OA alone: 0 collisions (every run)",
        worst,
        max(worst.values()) == 0,
    )
    t2 = summary["II"]["ts"]
    caps = {c: t2[c]["captures"]["max"] for c in t2}
    hits = {c: t2[c]["collisions"]["min"] for c in t2}
    add("table2_ts_no_captures", "TS alone: 0 captures (every run)", caps, max(caps.values()) == 0)
    add("table2_ts_collides", "TS alone: >= 1 collision (every run)", hits, min(hits.values()) >= 1)
    for table in ("III", "IV"):
        cm = summary[table]["cm"]
        caps_m = {c: _med(cm[c], "captures") for c in cm}
        cols_m = {c: _med(cm[c], "collisions") for c in cm}
        add(
            f"table{table}_cm_captures",
            "CM: 15/15 captures (median)",
            caps_m,
            min(caps_m.values()) >= 15,
        )
        add(
            f"table{table}_cm_collisions",
            "CM: <= 5 collisions (median)",
            cols_m,
            max(cols_m.values()) <= 5,
        )
        halves = {
            c: [cm[c]["collisions_first_half_sum"], cm[c]["collisions_second_half_sum"]] for c in cm
        }
        add(
            f"table{table}_cm_learns",
            "CM: fewer collisions in the 2nd half, or none in either (sum over seeds)",
            halves,
            all(b < a or a == b == 0 for a, b in halves.values()),
        )
        events = {
            c: [
                cm[c]["collisions_first_half_sum"] + cm[c].get("near_misses_first_half_sum", 0),
                cm[c]["collisions_second_half_sum"] + cm[c].get("near_misses_second_half_sum", 0),
            ]
            for c in cm
        }
        add(
            f"table{table}_cm_learning_events",
            "CM: fewer learning events (collisions + near misses) in the 2nd half (sum)",
            events,
            all(b < a for a, b in events.values()),
        )
        for base in CHECKED_BASELINES:
            if base not in summary[table]:  # an older result file
                continue
            value, met = beats(cm, summary[table][base], strict=False)
            value["verdict"] = (
                "beats"
                if beats(cm, summary[table][base])[1]
                else "level"
                if met
                else "behind or mixed"
            )
            add(
                f"table{table}_cm_vs_{base}",
                f"CM beats {base} or, both at the floor, is level: no configuration worse "
                "(medians), and over the four no more collisions at equal or more captures "
                "(sums over seeds)",
                value,
                met,
            )
    if "clutter" in summary:  # result files before 2026-12-23 have no clutter table
        for base in CHECKED_BASELINES:
            if base not in summary["clutter"]:
                continue
            value, met = beats(summary["clutter"]["cm"], summary["clutter"][base])
            add(
                f"clutter_cm_beats_{base}",
                f"CM beats {base} where collisions are not rare ({WORLDS['clutter']}): no "
                "configuration worse (medians), and over the four fewer collisions at equal "
                "or more captures (sums over seeds)",
                value,
                met,
            )
    fr = summary["transfer"][CM_FROZEN]
    tr = {c: [_med(fr[c], "captures"), _med(fr[c], "collisions")] for c in fr}
    add(
        "transfer_frozen",
        "frozen in an unseen world: >= 14/15 captures, <= 2 collisions (median)",
        tr,
        all(a >= 14 and b <= 2 for a, b in tr.values()),
    )
    us = decision["decision_us_median"]
    add(
        "cm_decision_us",
        "one CM decision (361 beams, 200 neurons/network) <= 100 us median",
        us,
        us <= 100.0,
    )
    return out


def beats(
    cm: Mapping[str, Mapping[str, Any]],
    base: Mapping[str, Mapping[str, Any]],
    strict: bool = True,
) -> tuple[dict[str, Any], bool]:
    """Whether the CM beats a baseline over one table's configurations, and the evidence.

    Per configuration the medians (:func:`compare`) must not favour the baseline ("baseline
    better" or "mixed"); where both are at the floor (15 captures, 0 collisions: "equal") no
    controller can do better, so the table is decided on the sums over every seed and
    configuration: fewer collisions at equal or more captures. With ``strict=False`` the
    question is "not worse": no more collisions at equal or more captures (a table where both
    sit at the floor passes). Returns ``({"cells": verdicts, "sums": {"cm": [captures,
    collisions], "baseline": [...]}}, met)``.
    """
    verdicts = {c: compare(cm[c], base[c]) for c in cm}
    cm_sums = [sum(cm[c]["captures_sum"] for c in cm), sum(cm[c]["collisions_sum"] for c in cm)]
    b_sums = [
        sum(base[c]["captures_sum"] for c in cm),
        sum(base[c]["collisions_sum"] for c in cm),
    ]
    never_worse = all(v in ("cm better", "equal") for v in verdicts.values())
    fewer = cm_sums[1] < b_sums[1] if strict else cm_sums[1] <= b_sums[1]
    pooled = cm_sums[0] >= b_sums[0] and fewer
    value: dict[str, Any] = {"cells": verdicts, "sums": {"cm": cm_sums, "baseline": b_sums}}
    runs = paired(cm, base)
    if runs is not None:
        value["runs"] = runs
    return value, never_worse and pooled


def paired(
    cm: Mapping[str, Mapping[str, Any]], base: Mapping[str, Mapping[str, Any]]
) -> dict[str, Any] | None:
    """The CM run against the baseline's run on the same configuration and seed (the same
    world, start and targets), over a table's configurations:
    :func:`hsoc.bench.experiments.sign_test` as ``{"cm_better", "baseline_better", "neither",
    "p_sign"}``. Evidence only -- :func:`beats` decides on the medians and the sums. None when
    the summaries carry no runs (an older result file)."""
    pairs = []
    for c in cm:
        if "per_run" not in cm[c] or "per_run" not in base.get(c, {}):
            return None
        theirs = {seed: (cap, col) for seed, cap, col in base[c]["per_run"]}
        pairs += [
            ((cap, col), theirs[seed]) for seed, cap, col in cm[c]["per_run"] if seed in theirs
        ]
    better, worse, neither, p = sign_test(pairs)
    return {"cm_better": better, "baseline_better": worse, "neither": neither, "p_sign": p}


def compare(cm: Mapping[str, Any], base: Mapping[str, Any]) -> str:
    """Medians of CM vs a baseline, Pareto on (captures up, collisions down): "cm better" (at
    least as many captures and fewer collisions, or more captures and no more collisions),
    "baseline better" (the reverse), "equal", or "mixed" (one has more captures, the other fewer
    collisions)."""
    dc = _med(cm, "captures") - _med(base, "captures")
    dk = _med(cm, "collisions") - _med(base, "collisions")
    if dc == 0 and dk == 0:
        return "equal"
    if dc >= 0 and dk <= 0:
        return "cm better"
    if dc <= 0 and dk >= 0:
        return "baseline better"
    return "mixed"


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


# ---------------------------------------------------------------- text


def _halves(
    rows: Mapping[str, Mapping[str, Any]], cfgs: Sequence[str], arrow: str
) -> tuple[list[str], list[str]]:
    """Per configuration: collisions 1st -> 2nd half (runs with fewer in the 2nd), and the
    near misses (median per run; 1st -> 2nd half, summed), empty if the runs have none."""
    halves = [
        f"{rows[c]['collisions_first_half_sum']}{arrow}{rows[c]['collisions_second_half_sum']}"
        f" ({rows[c]['second_half_fewer']}/{rows[c]['runs']})"
        for c in cfgs
    ]
    if not all("near_misses" in rows[c] for c in cfgs):
        return halves, []
    near = [
        f"{rows[c]['near_misses']['median']:g}: {rows[c]['near_misses_first_half_sum']}{arrow}"
        f"{rows[c]['near_misses_second_half_sum']}"
        for c in cfgs
    ]
    return halves, near


def _cell(s: Mapping[str, Any] | None, metrics: Sequence[str]) -> str:
    if s is None:
        return "-"
    parts = []
    for m in metrics:
        st = s[m]
        if st["min"] == st["max"]:
            parts.append(f"{st['median']:g}")
        else:
            parts.append(f"{st['median']:g} [{st['min']:g}-{st['max']:g}]")
    return " / ".join(parts)


def format_tables(doc: Mapping[str, Any]) -> str:
    """The tables as text: per table a line for the paper and one per controller, the four
    configurations as columns, median [min-max] over seeds."""
    summary, plan = doc["summary"], doc["meta"]["plan"]
    cfgs = list(CONFIG_LABELS.values())
    n = len(plan["seeds"])
    lines: list[str] = []
    heads = {
        "I": (
            f"Table I - OA alone exploring ({WORLDS['I']}, {plan['table1_steps']} steps): "
            "captures / collisions",
            ("captures", "collisions"),
            "collisions",
        ),
        "II": (
            f"Table II - an obstacle between robot and target ({WORLDS['II']}, "
            f"{plan['table2_steps']} steps): captures / collisions",
            ("captures", "collisions"),
            "captures",
        ),
        "III": (
            f"Table III - environment A ({WORLDS['III']}, 15 targets, learning on from the "
            f"start, {plan['table34_steps']} steps): captures / collisions",
            ("captures", "collisions"),
            None,
        ),
        "IV": (
            f"Table IV - environment B ({WORLDS['IV']}, 15 targets, {plan['table34_steps']} "
            "steps): captures / collisions",
            ("captures", "collisions"),
            None,
        ),
        "transfer": (
            f"Transfer - learned table3 + table4, saved, loaded, run frozen in the "
            f"unseen '{WORLDS['transfer']}' ({plan['transfer_steps']} steps): "
            "captures / collisions",
            ("captures", "collisions"),
            None,
        ),
        "clutter": (
            f"Clutter - where collisions are not rare ({WORLDS['clutter']}, 15 targets, "
            f"learning from the start, {plan['table34_steps']} steps): captures / collisions",
            ("captures", "collisions"),
            None,
        ),
    }
    w0, w = 22, 26
    versus = [t for t in VERSUS if t in summary]
    for table, (title, metrics, paper_metric) in heads.items():
        if table not in summary:
            continue
        lines.append(f"{title}; median [min-max] over {n} seeds")
        lines.append(f"{'':{w0}}" + "".join(f"{c:{w}}" for c in cfgs))
        if table in PAPER:
            row = []
            for c in cfgs:
                p = PAPER[table][c]
                if paper_metric is None:
                    row.append(f"{p['captures']} / {p['collisions']}")
                else:
                    row.append(f"{paper_metric} {p[paper_metric]}")
            who = {"I": "paper (OA)", "II": "paper (TS)"}.get(table, "paper (CM)")
            lines.append((f"{who:{w0}}" + "".join(f"{x:{w}}" for x in row)).rstrip())
        for ctl in TABLE_ROWS[table]:
            rows = summary.get(table, {}).get(ctl)
            if rows is None:
                continue
            lines.append(
                f"{ctl:{w0}}" + "".join(f"{_cell(rows.get(c), metrics):{w}}" for c in cfgs)
            )
            if table in VERSUS and ctl.startswith("cm"):
                halves, near = _halves(rows, cfgs, "->")
                lines.append(f"{'  1st->2nd half':{w0}}" + "".join(f"{x:{w}}" for x in halves))
                if near:
                    lines.append(f"{'  near misses':{w0}}" + "".join(f"{x:{w}}" for x in near))
        lines.append("")
    shown = {ctl for t in summary.values() for ctl in t}
    for ctl, note in ROW_NOTES.items():
        if ctl in shown:
            lines.append(f"{ctl}: {note}")
    lines.append("")
    lines.append("CM (learning from scratch) vs baselines, medians (captures up, collisions down):")
    # a result file from before 2026-12-24 has no ramp
    against = [(t, base) for t in versus for base in BASELINES if base in summary[t]]
    for table, base in against:
        v = [compare(summary[table]["cm"][c], summary[table][base][c]) for c in cfgs]
        lines.append(f"  {table:7} vs {base:9}" + "".join(f"{x:{w - 2}}" for x in v))
    pairs = [
        (table, base, paired(summary[table]["cm"], summary[table][base])) for table, base in against
    ]
    if all(r is not None for _, _, r in pairs):
        lines.append(
            "Run against run (same seed), over the four configurations: CM better / baseline "
            "better / neither, and the one-sided sign test of the CM's lead:"
        )
        for table, base, r in pairs:
            assert r is not None
            lines.append(
                f"  {table:7} vs {base:9}  {r['cm_better']:3d} / {r['baseline_better']:3d} / "
                f"{r['neither']:3d}   p = {r['p_sign']:g}"
            )
    lines.append("")
    d = doc["decision_bench"]
    lines.append(
        f"CM decision (361 beams, {d['neurons']:g} neurons per network): median "
        f"{d['decision_us_median']} us (slowest round {d['decision_us_median_worst_round']}, "
        f"p90 {d['decision_us_p90']}); learning at a collision {d['learn_us_median']} us"
    )
    lines.append("")
    lines.append("Checks (the issue's targets):")
    for c in doc["checks"]:
        mark = "ok  " if c["met"] else "MISS"
        lines.append(f"  {mark} {c['name']}: {c['target']} -> {json.dumps(c['value'])}")
    m = doc["meta"]
    lines.append("")
    lines.append(
        f"{m['runs']} runs in {m['runs_wall_s']} s with {m['workers']} workers "
        f"({m['cpus']} CPUs); total {m['wall_s']} s"
    )
    return "\n".join(line.rstrip() for line in lines)


def format_markdown(doc: Mapping[str, Any]) -> str:
    """The tables of :func:`format_tables` as Markdown (for docs/RESULTS.md): per table, the
    paper's line first, then one line per controller; cells "captures / collisions", each
    median [min-max] over seeds; below Tables III/IV the 1st -> 2nd half collision sums and
    the runs with fewer collisions in the 2nd half."""
    summary, plan = doc["summary"], doc["meta"]["plan"]
    cfgs = list(CONFIG_LABELS.values())
    out: list[str] = []
    for table in ("I", "II", "III", "IV", "transfer", "clutter"):
        if table not in summary:
            continue
        titles = {"transfer": "Transfer (frozen, unseen world)", "clutter": "Clutter"}
        title = titles.get(table, f"Table {table}")
        budget = {
            "I": plan["table1_steps"],
            "II": plan["table2_steps"],
            "transfer": plan["transfer_steps"],
        }.get(table, plan["table34_steps"])
        out.append(f"**{title}** — `{WORLDS[table]}`, {budget} steps, captures / collisions")
        out.append("")
        out.append("| controller | " + " | ".join(cfgs) + " |")
        out.append("|---" * (len(cfgs) + 1) + "|")
        if table in PAPER:
            who = {"I": "paper: OA", "II": "paper: TS"}.get(table, "paper: CM")
            cells = []
            for c in cfgs:
                p = PAPER[table][c]
                cells.append(
                    f"{p['collisions']} collisions"
                    if table == "I"
                    else f"{p['captures']} captures"
                    if table == "II"
                    else f"{p['captures']} / {p['collisions']}"
                )
            out.append(f"| *{who}* | " + " | ".join(f"*{x}*" for x in cells) + " |")
        for ctl in TABLE_ROWS[table]:
            rows = summary.get(table, {}).get(ctl)
            if rows is None:
                continue
            cells = [_cell(rows.get(c), ("captures", "collisions")) for c in cfgs]
            name = f"**{ctl}**" if ctl == "cm" else ctl
            out.append(f"| {name} | " + " | ".join(cells) + " |")
            if table in VERSUS and ctl.startswith("cm"):
                halves, near = _halves(rows, cfgs, " → ")
                out.append(f"| ↳ {ctl}: 1st → 2nd half | " + " | ".join(halves) + " |")
                if near:
                    out.append(f"| ↳ {ctl}: near misses | " + " | ".join(near) + " |")
        out.append("")
    shown = {ctl for t in summary.values() for ctl in t}
    out += [f"- *{ctl}*: {note}" for ctl, note in ROW_NOTES.items() if ctl in shown]
    return "\n".join(out).rstrip("\n") + "\n"


# ---------------------------------------------------------------- plots


def write_plots(doc: Mapping[str, Any], out_dir: str) -> list[str] | str:
    """``curves_<config>.png`` per configuration (Tables III, IV and clutter side by side): the
    cumulative collisions against captures of each controller, median line and min-max band
    over seeds, the paper's final count as a star. Returns the files written, or the reason
    none were (matplotlib missing)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return "matplotlib is not installed (pip install 'hsoc[plots]'): no PNG written"
    summary = doc["summary"]
    colours = {
        "cm": "C3",
        CM_AFTER: "C1",
        CM_PAPER: "C4",
        "ramp": "C5",
        "priority": "C0",
        "vfh": "C2",
        "blend": "C7",
    }
    # dashed and dotted, so the baselines stay visible where they lie on top of each other
    styles = {"priority": "--", "vfh": ":", "blend": "-.", "ramp": (0, (3, 1, 1, 1))}
    written = []
    panels = [t for t in VERSUS if t in summary]
    for cfg in CONFIG_LABELS.values():
        fig, axes = plt.subplots(1, len(panels), figsize=(4.5 * len(panels), 3.4), sharey=True)
        for ax, table in zip(axes, panels, strict=True):
            for ctl in CURVE_CONTROLLERS:
                s = summary.get(table, {}).get(ctl, {}).get(cfg)
                if s is None:
                    continue
                pts = s["curve"]
                k = [p["captures"] for p in pts]
                med = [p["median"] for p in pts]
                lo = [p["min"] for p in pts]
                hi = [p["max"] for p in pts]
                col = colours.get(ctl, "k")
                # one more point half a capture on, so the last level (a lone k = 0 too) shows
                k.append(k[-1] + 0.5)
                med, lo, hi = med + med[-1:], lo + lo[-1:], hi + hi[-1:]
                ls = styles.get(ctl, "-")
                ax.step(k, med, where="post", color=col, label=ctl, lw=1.6, ls=ls)
                ax.fill_between(k, lo, hi, step="post", color=col, alpha=0.15, lw=0)
                ax.plot([k[-2]], [med[-1]], "o", color=col, ms=3)
            if table in PAPER:
                p = PAPER[table][cfg]
                ax.plot([p["captures"]], [p["collisions"]], "k*", ms=9, label="paper (end)")
            name = f"Table {table}" if table in PAPER else table.capitalize()
            ax.set_title(f"{name} ({WORLDS[table]}), {cfg}", fontsize=9)
            ax.set_xlabel("captures", fontsize=8)
            ax.set_xlim(-0.3, 15.3)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
        axes[0].set_ylabel("cumulative collisions", fontsize=8)
        axes[1].legend(fontsize=7, loc="upper left")
        fig.suptitle(
            "collisions against captures, median and range over "
            f"{len(doc['meta']['plan']['seeds'])}"
            " seeds",
            fontsize=9,
        )
        fig.tight_layout()
        path = os.path.join(out_dir, f"curves_{cfg.replace('/', '_')}.png")
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(path)
    return written


# ---------------------------------------------------------------- files

#: The generated block of a Markdown file (``--doc``).
DOC_BEGIN = "<!-- hsoc bench paper: generated, do not edit by hand -->"
DOC_END = "<!-- end of hsoc bench paper -->"


def rewrite_block(path: str, begin: str, end: str, body: str) -> None:
    """Replace what lies between the markers ``begin`` and ``end`` of the Markdown file
    ``path`` with ``body``, atomically; ValueError when the file has no such block (a bench
    never appends to a file blindly). Every bench's ``--doc`` goes through here."""
    with open(path, encoding="utf-8") as f:
        text = f.read()
    i, j = text.find(begin), text.find(end)
    if i < 0 or j < i:
        raise ValueError(f"{path}: no block '{begin}' ... '{end}' to rewrite")
    new = text[: i + len(begin)] + "\n" + body + text[j:]
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(new)
    os.replace(tmp, path)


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


def _write_json(path: str, doc: Mapping[str, Any]) -> None:
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(doc, f)
        f.write("\n")
    os.replace(tmp, path)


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
    notes: list[str] = []
    if out_dir is not None:
        os.makedirs(out_dir, exist_ok=True)
        plots = write_plots(doc, out_dir)
        if isinstance(plots, str):
            notes.append(plots)
            doc["plots"] = {"written": [], "note": plots}
        else:
            doc["plots"] = {"written": [os.path.basename(p) for p in plots]}
        path = os.path.join(out_dir, "results.json")
        _write_json(path, doc)
        notes.append(
            f"wrote {path}" + (f" and {len(plots)} PNGs" if isinstance(plots, list) else "")
        )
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
