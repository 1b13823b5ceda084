"""The results of ``hsoc bench navigate``: rates per controller and configuration, and per
difficulty band (BARN: its index, which orders its worlds by difficulty; other corpora: the
mean clearance along the shortest path), in the result document with every run.
"""

from __future__ import annotations

import os
import platform
import statistics
from collections.abc import Mapping, Sequence
from typing import Any

from hsoc.bench.configs import config_label
from hsoc.bench.corpus import SPLIT
from hsoc.bench.navigate_plan import CYCLE_S, Plan
from hsoc.bench.navigate_runs import TOP_SPEED
from hsoc.bench.provenance import code_version

#: BARN's difficulty bands: its index in steps of 50 (its worlds are ordered by difficulty).
BARN_BAND = 50
#: Other corpora's bands by the mean clearance (m) along the shortest path: open, moderate,
#: tight (bounds chosen once, on BARN's train worlds' spread; a reporting choice, not a setting).
CLEARANCE_BANDS = (0.9, 0.6)


def band_of(info: Mapping[str, Any]) -> tuple[int, str]:
    """A world's difficulty band: ``(order, label)``; BARN by index, others by clearance."""
    idx = info.get("barn_index")
    if idx is not None:
        lo = (int(idx) // BARN_BAND) * BARN_BAND
        return lo, f"BARN {lo}-{lo + BARN_BAND - 1}"
    c = info.get("difficulty", {}).get("clearance_mean")
    if c is None:
        return 99, "unknown"
    hi, mid = CLEARANCE_BANDS
    if c >= hi:
        return 0, f"clearance >= {hi:g} m"
    if c >= mid:
        return 1, f"clearance {mid:g}-{hi:g} m"
    return 2, f"clearance < {mid:g} m"


def rates(rs: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """What a group of runs amounts to: the share of successes, collisions and timeouts, the
    mean score and SPL, the median time (successes) and path."""
    n = len(rs)
    wins = [r for r in rs if r["success"]]
    out: dict[str, Any] = {
        "runs": n,
        "success": round(sum(r["success"] for r in rs) / n, 4),
        "collision": round(sum(r["collision"] for r in rs) / n, 4),
        "timeout": round(sum(r["timeout"] for r in rs) / n, 4),
        "score": round(statistics.fmean(r["score"] for r in rs), 4),
        "spl": round(statistics.fmean(r["spl"] for r in rs), 4),
        "time_s_median": round(statistics.median(r["time_s"] for r in wins), 1) if wins else None,
        "path_m_median": round(statistics.median(r["path_m"] for r in rs), 2),
    }
    return out


def summarise(
    worlds: Mapping[str, Mapping[str, Any]], runs: Sequence[Mapping[str, Any]]
) -> dict[str, Any]:
    """Per controller x configuration, and per controller x configuration x band."""
    by: dict[tuple[str, str], list[Mapping[str, Any]]] = {}
    bands: dict[tuple[str, str, int, str], list[Mapping[str, Any]]] = {}
    for r in runs:
        cfg = config_label(r["ranger"], r["model"])
        by.setdefault((r["controller"], cfg), []).append(r)
        order, label = band_of(worlds[r["world"]])
        bands.setdefault((r["controller"], cfg, order, label), []).append(r)
    table: dict[str, dict[str, Any]] = {}
    for (ctl, cfg), rs in by.items():
        table.setdefault(ctl, {})[cfg] = rates(rs)
    band_rows = [
        {"controller": ctl, "config": cfg, "band": label, "order": order} | rates(rs)
        for (ctl, cfg, order, label), rs in sorted(bands.items(), key=lambda kv: kv[0][2])
    ]
    return {"table": table, "bands": band_rows}


def document(
    plan: Plan,
    worlds: Mapping[str, Mapping[str, Any]],
    runs: Sequence[Mapping[str, Any]],
    wall: float,
    engine: str,
    code: Mapping[str, Any] | None = None,
    training: Sequence[Mapping[str, Any]] = (),
) -> dict[str, Any]:
    """The results document: plan, split, code version (``code``: taken at the start, see
    :func:`code_at_start_and_end`), worlds, summaries, every run; with ``--train``, what each
    training met."""
    splits = sorted({w["split"] for w in worlds.values()})
    train = None
    if plan.train is not None:
        train = {
            "corpus": plan.train,
            "worlds": [w.name for w in plan.train_worlds],
            "split": sorted({w.split for w in plan.train_worlds}),
            "arms": dict(plan.trained),
            "met": list(training),
        }
    return {
        "bench": "navigate",
        "meta": {
            "corpus": plan.corpus,
            "block": plan.block,
            "train": train,
            "controllers": list(plan.controllers),
            "configs": [config_label(*c) for c in plan.configs],
            "seeds": list(plan.seeds),
            "budget_steps": plan.budget,
            "cycle_s": CYCLE_S,
            "top_speed": TOP_SPEED,
            "quick": plan.quick,
            "engine": engine,
            "runs": len(runs),
            "wall_s": round(wall, 1),
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "code": dict(code) if code is not None else code_version(),
            "split": {"declared": SPLIT, "worlds_in": splits},
        },
        "worlds": dict(worlds),
        "impassable": sorted(n for n, w in worlds.items() if not w["passable"]),
        "summary": summarise(worlds, runs),
        "runs": [{k: v for k, v in r.items() if k != "elapsed_s"} for r in runs],
    }
