"""The issue's targets for ``hsoc bench paper``, checked against a run's summaries.

Each check is ``{"name", "target", "value", "met"}``: the innate modules alone (Tables I and
II), the learning CM in Tables III and IV and against each baseline there and in clutter, the
frozen module in an unseen world, and the time of one CM decision.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from hsoc.bench.paper_layout import CHECKED_BASELINES, CM_FROZEN, WORLDS
from hsoc.bench.paper_summary import beats, med

Check = dict[str, Any]


def checks(summary: Mapping[str, Any], decision: Mapping[str, Any]) -> list[Check]:
    """The issue's targets, each with the measured value and whether it is met."""
    out = _innate(summary)
    for table in ("III", "IV"):
        out += _learning(table, summary[table]["cm"])
        out += _versus(table, summary[table])
    if "clutter" in summary:  # result files before 2026-12-23 have no clutter table
        out += _clutter(summary["clutter"])
    fr = summary["transfer"][CM_FROZEN]
    tr = {c: [med(fr[c], "captures"), med(fr[c], "collisions")] for c in fr}
    out.append(
        _check(
            "transfer_frozen",
            "frozen in an unseen world: >= 14/15 captures, <= 2 collisions (median)",
            tr,
            all(a >= 14 and b <= 2 for a, b in tr.values()),
        )
    )
    us = decision["decision_us_median"]
    out.append(
        _check(
            "cm_decision_us",
            "one CM decision (361 beams, 200 neurons/network) <= 100 us median",
            us,
            us <= 100.0,
        )
    )
    return out


def _check(name: str, target: str, value: Any, met: bool) -> Check:
    return {"name": name, "target": target, "value": value, "met": bool(met)}


def _innate(summary: Mapping[str, Any]) -> list[Check]:
    """OA alone never collides in Table I; TS alone never captures in Table II, and collides."""
    t1 = summary["I"]["oa"]
    worst = {c: t1[c]["collisions"]["max"] for c in t1}
    t2 = summary["II"]["ts"]
    caps = {c: t2[c]["captures"]["max"] for c in t2}
    hits = {c: t2[c]["collisions"]["min"] for c in t2}
    return [
        _check(
            "table1_oa_no_collisions",
            "OA alone: 0 collisions (every run)",
            worst,
            max(worst.values()) == 0,
        ),
        _check(
            "table2_ts_no_captures",
            "TS alone: 0 captures (every run)",
            caps,
            max(caps.values()) == 0,
        ),
        _check(
            "table2_ts_collides",
            "TS alone: >= 1 collision (every run)",
            hits,
            min(hits.values()) >= 1,
        ),
    ]


def _learning(table: str, cm: Mapping[str, Any]) -> list[Check]:
    """The learning CM in Table III or IV (``cm``: its cells): every target, few collisions,
    and fewer collisions, and learning events, in the second half of the targets."""
    caps_m = {c: med(cm[c], "captures") for c in cm}
    cols_m = {c: med(cm[c], "collisions") for c in cm}
    halves = {
        c: [cm[c]["collisions_first_half_sum"], cm[c]["collisions_second_half_sum"]] for c in cm
    }
    events = {
        c: [
            cm[c]["collisions_first_half_sum"] + cm[c].get("near_misses_first_half_sum", 0),
            cm[c]["collisions_second_half_sum"] + cm[c].get("near_misses_second_half_sum", 0),
        ]
        for c in cm
    }
    return [
        _check(
            f"table{table}_cm_captures",
            "CM: 15/15 captures (median)",
            caps_m,
            min(caps_m.values()) >= 15,
        ),
        _check(
            f"table{table}_cm_collisions",
            "CM: <= 5 collisions (median)",
            cols_m,
            max(cols_m.values()) <= 5,
        ),
        _check(
            f"table{table}_cm_learns",
            "CM: fewer collisions in the 2nd half, or none in either (sum over seeds)",
            halves,
            all(b < a or a == b == 0 for a, b in halves.values()),
        ),
        _check(
            f"table{table}_cm_learning_events",
            "CM: fewer learning events (collisions + near misses) in the 2nd half (sum)",
            events,
            all(b < a for a, b in events.values()),
        ),
    ]


def _versus(table: str, rows: Mapping[str, Any]) -> list[Check]:
    """The CM against each checked baseline in Table III or IV (``rows``: the table's
    controllers): it beats it, or both sit at the floor and it is level."""
    out = []
    for base in CHECKED_BASELINES:
        if base not in rows:  # an older result file
            continue
        value, met = beats(rows["cm"], rows[base], strict=False)
        value["verdict"] = (
            "beats" if beats(rows["cm"], rows[base])[1] else "level" if met else "behind or mixed"
        )
        out.append(
            _check(
                f"table{table}_cm_vs_{base}",
                f"CM beats {base} or, both at the floor, is level: no configuration worse "
                "(medians), and over the four no more collisions at equal or more captures "
                "(sums over seeds)",
                value,
                met,
            )
        )
    return out


def _clutter(rows: Mapping[str, Any]) -> list[Check]:
    """The CM against each checked baseline in clutter, where it must beat it outright."""
    out = []
    for base in CHECKED_BASELINES:
        if base not in rows:
            continue
        value, met = beats(rows["cm"], rows[base])
        out.append(
            _check(
                f"clutter_cm_beats_{base}",
                f"CM beats {base} where collisions are not rare ({WORLDS['clutter']}): no "
                "configuration worse (medians), and over the four fewer collisions at equal "
                "or more captures (sums over seeds)",
                value,
                met,
            )
        )
    return out
