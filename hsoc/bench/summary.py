"""What a grid of runs amounts to: summaries, their table, learning curves, run against run.

Runs are the dicts of :func:`hsoc.bench.episode.run_episode`. A summary groups them by world,
configuration and controller (median, min and max over seeds); :func:`sign_test` compares two
controllers run for run, each pair on the same world, configuration and seed.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Iterable, Mapping, Sequence
from typing import Any


def _stat(values: Sequence[float]) -> dict[str, float]:
    return {
        "median": float(statistics.median(values)),
        "min": float(min(values)),
        "max": float(max(values)),
    }


def summarise(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Group runs by (world, ranger, model, controller): median, min and max of each metric."""
    groups: dict[tuple[str, str, str, str, bool], list[Mapping[str, Any]]] = {}
    for r in rows:
        key = (r["world"], r["ranger"], r["model"], r["controller"], bool(r["learning"]))
        groups.setdefault(key, []).append(r)
    out = []
    for (world, ranger, model, ctl, learning), rs in groups.items():
        s: dict[str, Any] = {
            "world": world,
            "ranger": ranger,
            "model": model,
            "controller": ctl,
            "learning": learning,
            "runs": len(rs),
            "targets_total": rs[0]["targets_total"],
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
        s["second_half_fewer"] = sum(
            r["collisions_second_half"] < r["collisions_first_half"] for r in rs
        )
        s["all_captured"] = sum(r["captures"] == r["targets_total"] for r in rs)
        out.append(s)
    return out


def _fmt(s: Mapping[str, float]) -> str:
    """``median [min-max]``; a median between two counts keeps its half (0.5, not 0)."""

    def num(v: float) -> str:
        return f"{v:.0f}" if float(v).is_integer() else f"{v:.1f}"

    return f"{num(s['median'])} [{num(s['min'])}-{num(s['max'])}]"


def format_table(summary: Sequence[Mapping[str, Any]]) -> str:
    """A plain-text table of :func:`summarise` output: median [min-max] over seeds."""
    head = (
        f"{'world':10} {'config':17} {'controller':28} {'n':>3} {'captures':>13} "
        f"{'collisions':>13} {'1st half':>11} {'2nd half':>11} {'steps':>18}"
    )
    lines = [head, "-" * len(head)]
    for s in summary:
        cfg = f"{s['model'][:5]}/{s['ranger']}"
        lines.append(
            f"{s['world']:10} {cfg:17} {s['controller'][:28]:28} {s['runs']:>3} "
            f"{_fmt(s['captures']):>13} {_fmt(s['collisions']):>13} "
            f"{_fmt(s['collisions_first_half']):>11} {_fmt(s['collisions_second_half']):>11} "
            f"{_fmt(s['steps']):>18}"
        )
    return "\n".join(lines)


def totals(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Per (world, controller) over every configuration and seed: targets captured / offered,
    collisions, runs that captured every target."""
    groups: dict[tuple[str, str], list[Mapping[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["world"], r["controller"]), []).append(r)
    return [
        {
            "world": w,
            "controller": c,
            "runs": len(rs),
            "captured": sum(r["captures"] for r in rs),
            "offered": sum(r["targets_total"] for r in rs),
            "collisions": sum(r["collisions"] for r in rs),
            "complete": sum(r["captures"] == r["targets_total"] for r in rs),
        }
        for (w, c), rs in groups.items()
    ]


def learning_curve(run: Mapping[str, Any]) -> list[int]:
    """One run's cumulative collisions against captures: element k (k = 0..captures) is the
    number of collisions the run had suffered when it captured its (k+1)-th target -- for the
    last element, by the end of the run. So ``curve[0]`` are the collisions on the way to the
    first target and ``curve[-1] == collisions``.
    """
    out: list[int] = []
    for _, caps, cols in run["curve"]:
        while len(out) < caps:  # this event made the len(out)+1-th capture (maybe with a hit)
            out.append(int(cols))
    out.append(int(run["collisions"]))
    return out


def collisions_by_capture(rows: Sequence[Mapping[str, Any]]) -> list[tuple[int, float, float]]:
    """The learning curve pooled over runs: for k = 1..T, the median and mean number of
    collisions a run had suffered when it captured its k-th target (runs that never got there
    are left out of that k)."""
    total = max((int(r["targets_total"]) for r in rows), default=0)
    out = []
    for k in range(1, total + 1):
        at_k = []
        for r in rows:
            hits = [c for _, caps, c in r["curve"] if caps >= k]
            if hits:
                at_k.append(hits[0])
        if at_k:
            out.append((k, float(statistics.median(at_k)), round(statistics.fmean(at_k), 2)))
    return out


def ablation_table(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One line per setting, pooled over worlds, configurations and seeds."""
    by: dict[str, list[Mapping[str, Any]]] = {}
    for r in rows:
        by.setdefault(r["controller"], []).append(r)
    out = []
    for name, rs in by.items():
        out.append(
            {
                "setting": name,
                "runs": len(rs),
                "all_captured": sum(r["captures"] == r["targets_total"] for r in rs),
                "captures_fraction": round(
                    sum(r["captures"] for r in rs) / sum(r["targets_total"] for r in rs), 3
                ),
                "collisions_median": float(statistics.median(r["collisions"] for r in rs)),
                "collisions_mean": round(statistics.fmean(r["collisions"] for r in rs), 2),
                "collisions_max": max(r["collisions"] for r in rs),
                "first_half": sum(r["collisions_first_half"] for r in rs),
                "second_half": sum(r["collisions_second_half"] for r in rs),
                "near_misses_mean": round(statistics.fmean(r.get("near_misses", 0) for r in rs), 1),
            }
        )
    return out


def sign_test(
    pairs: Iterable[tuple[tuple[int, int], tuple[int, int]]],
) -> tuple[int, int, int, float]:
    """Run against run: ``pairs`` of ((captures, collisions) of A, the same of B), each pair on
    the same world, configuration and seed. A pair goes to A where its run is better by Pareto
    (as many captures and fewer collisions, or more captures and no more), to B the reverse,
    else to neither. Returns (A's, B's, neither, p): p is the one-sided sign test of "A is
    better", the chance of at least A's wins among the decided pairs if each were a fair coin
    (binomial, 1/2), to 2 significant digits: small -- A's lead is unlikely to be luck; near 1
    -- B leads."""
    better = worse = neither = 0
    for (cap, col), (b_cap, b_col) in pairs:
        if (cap >= b_cap and col < b_col) or (cap > b_cap and col <= b_col):
            better += 1
        elif (b_cap >= cap and b_col < col) or (b_cap > cap and b_col <= col):
            worse += 1
        else:
            neither += 1
    n = better + worse
    p = sum(math.comb(n, k) for k in range(better, n + 1)) / 2**n
    return better, worse, neither, float(f"{p:.2g}")


def paired_runs(
    rows: Sequence[Mapping[str, Any]], a: str, b: str
) -> dict[str, tuple[int, int, int, float]]:
    """:func:`sign_test` of controller ``a`` against ``b`` per world, over every configuration
    and seed both ran."""
    runs: dict[tuple[str, str, str, int], dict[str, tuple[int, int]]] = {}
    for r in rows:
        key = (r["world"], r["ranger"], r["model"], r["seed"])
        runs.setdefault(key, {})[r["controller"]] = (r["captures"], r["collisions"])
    worlds = sorted({k[0] for k in runs})
    return {
        w: sign_test((v[a], v[b]) for k, v in runs.items() if k[0] == w and a in v and b in v)
        for w in worlds
    }
