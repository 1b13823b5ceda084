"""The paper bench's summaries: its runs per table, controller and configuration, and the CM
against a baseline (medians, sums over seeds, run against run).

A summary cell holds median/min/max of each metric over seeds, sums over seeds, each run's
(seed, captures, collisions) and the learning curve; :func:`compare`, :func:`beats` and
:func:`paired` read only cells, so they work on a saved ``results.json`` too.
"""

from __future__ import annotations

import statistics
from collections.abc import Mapping, Sequence
from typing import Any

from hsoc.bench.configs import CONFIG_LABELS
from hsoc.bench.summary import learning_curve, sign_test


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


def med(s: Mapping[str, Any], metric: str) -> float:
    """The median of ``metric`` in a summary cell."""
    return float(s[metric]["median"])


def compare(cm: Mapping[str, Any], base: Mapping[str, Any]) -> str:
    """Medians of CM vs a baseline, Pareto on (captures up, collisions down): "cm better" (at
    least as many captures and fewer collisions, or more captures and no more collisions),
    "baseline better" (the reverse), "equal", or "mixed" (one has more captures, the other fewer
    collisions)."""
    dc = med(cm, "captures") - med(base, "captures")
    dk = med(cm, "collisions") - med(base, "collisions")
    if dc == 0 and dk == 0:
        return "equal"
    if dc >= 0 and dk <= 0:
        return "cm better"
    if dc <= 0 and dk >= 0:
        return "baseline better"
    return "mixed"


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
    :func:`hsoc.bench.summary.sign_test` as ``{"cm_better", "baseline_better", "neither",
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
