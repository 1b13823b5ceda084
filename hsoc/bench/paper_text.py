"""The paper bench's tables as text and as Markdown (for docs/RESULTS.md).

Per table the paper's line first, then a line per controller, the four configurations as
columns, each cell median [min-max] over seeds; below the learning CM's lines the collisions
(and near misses) in the first and second half of the targets.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any

from hsoc.bench.configs import CONFIG_LABELS
from hsoc.bench.paper_layout import BASELINES, PAPER, ROW_NOTES, TABLE_ROWS, VERSUS, WORLDS
from hsoc.bench.paper_summary import compare, paired

#: The width of the text tables' first column, and of every other.
_W0, _W = 22, 26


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
    """A summary cell's metrics as ``median [min-max]`` (just the median where they agree),
    joined by `` / ``; ``-`` for no cell."""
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
    lines: list[str] = []
    for table, (title, metrics, paper_metric) in _titles(plan).items():
        if table in summary:
            lines += _text_table(summary, table, title, metrics, paper_metric, len(plan["seeds"]))
    shown = {ctl for t in summary.values() for ctl in t}
    lines += [f"{ctl}: {note}" for ctl, note in ROW_NOTES.items() if ctl in shown]
    lines.append("")
    lines += _versus_text(summary)
    lines.append("")
    lines += _footer(doc)
    return "\n".join(line.rstrip() for line in lines)


def _titles(plan: Mapping[str, Any]) -> dict[str, tuple[str, tuple[str, ...], str | None]]:
    """Per table of the text: its title, the metrics of its cells, and the paper's metric in
    its first line (None: captures / collisions)."""
    both = ("captures", "collisions")
    return {
        "I": (
            f"Table I - OA alone exploring ({WORLDS['I']}, {plan['table1_steps']} steps): "
            "captures / collisions",
            both,
            "collisions",
        ),
        "II": (
            f"Table II - an obstacle between robot and target ({WORLDS['II']}, "
            f"{plan['table2_steps']} steps): captures / collisions",
            both,
            "captures",
        ),
        "III": (
            f"Table III - environment A ({WORLDS['III']}, 15 targets, learning on from the "
            f"start, {plan['table34_steps']} steps): captures / collisions",
            both,
            None,
        ),
        "IV": (
            f"Table IV - environment B ({WORLDS['IV']}, 15 targets, {plan['table34_steps']} "
            "steps): captures / collisions",
            both,
            None,
        ),
        "transfer": (
            f"Transfer - learned table3 + table4, saved, loaded, run frozen in the "
            f"unseen '{WORLDS['transfer']}' ({plan['transfer_steps']} steps): "
            "captures / collisions",
            both,
            None,
        ),
        "clutter": (
            f"Clutter - where collisions are not rare ({WORLDS['clutter']}, 15 targets, "
            f"learning from the start, {plan['table34_steps']} steps): captures / collisions",
            both,
            None,
        ),
    }


def _text_table(
    summary: Mapping[str, Any],
    table: str,
    title: str,
    metrics: Sequence[str],
    paper_metric: str | None,
    seeds: int,
) -> list[str]:
    """One table as lines of text, a blank line last."""
    cfgs = list(CONFIG_LABELS.values())
    lines = [f"{title}; median [min-max] over {seeds} seeds"]
    lines.append(f"{'':{_W0}}" + "".join(f"{c:{_W}}" for c in cfgs))
    if table in PAPER:
        row = []
        for c in cfgs:
            p = PAPER[table][c]
            if paper_metric is None:
                row.append(f"{p['captures']} / {p['collisions']}")
            else:
                row.append(f"{paper_metric} {p[paper_metric]}")
        who = {"I": "paper (OA)", "II": "paper (TS)"}.get(table, "paper (CM)")
        lines.append((f"{who:{_W0}}" + "".join(f"{x:{_W}}" for x in row)).rstrip())
    for ctl in TABLE_ROWS[table]:
        rows = summary.get(table, {}).get(ctl)
        if rows is None:
            continue
        lines.append(f"{ctl:{_W0}}" + "".join(f"{_cell(rows.get(c), metrics):{_W}}" for c in cfgs))
        if table in VERSUS and ctl.startswith("cm"):
            halves, near = _halves(rows, cfgs, "->")
            lines.append(f"{'  1st->2nd half':{_W0}}" + "".join(f"{x:{_W}}" for x in halves))
            if near:
                lines.append(f"{'  near misses':{_W0}}" + "".join(f"{x:{_W}}" for x in near))
    lines.append("")
    return lines


def _versus_text(summary: Mapping[str, Any]) -> list[str]:
    """The CM against each baseline: the medians' verdict per configuration, and run against
    run (when the summaries carry their runs)."""
    cfgs = list(CONFIG_LABELS.values())
    versus = [t for t in VERSUS if t in summary]
    lines = ["CM (learning from scratch) vs baselines, medians (captures up, collisions down):"]
    # a result file from before 2026-12-24 has no ramp
    against = [(t, base) for t in versus for base in BASELINES if base in summary[t]]
    for table, base in against:
        v = [compare(summary[table]["cm"][c], summary[table][base][c]) for c in cfgs]
        lines.append(f"  {table:7} vs {base:9}" + "".join(f"{x:{_W - 2}}" for x in v))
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
    return lines


def _footer(doc: Mapping[str, Any]) -> list[str]:
    """The decision time, the checks and the run's size and time."""
    d = doc["decision_bench"]
    lines = [
        f"CM decision (361 beams, {d['neurons']:g} neurons per network): median "
        f"{d['decision_us_median']} us (slowest round {d['decision_us_median_worst_round']}, "
        f"p90 {d['decision_us_p90']}); learning at a collision {d['learn_us_median']} us",
        "",
        "Checks (the issue's targets):",
    ]
    for c in doc["checks"]:
        mark = "ok  " if c["met"] else "MISS"
        lines.append(f"  {mark} {c['name']}: {c['target']} -> {json.dumps(c['value'])}")
    m = doc["meta"]
    lines.append("")
    lines.append(
        f"{m['runs']} runs in {m['runs_wall_s']} s with {m['workers']} workers "
        f"({m['cpus']} CPUs); total {m['wall_s']} s"
    )
    return lines


def format_markdown(doc: Mapping[str, Any]) -> str:
    """The tables of :func:`format_tables` as Markdown (for docs/RESULTS.md): per table, the
    paper's line first, then one line per controller; cells "captures / collisions", each
    median [min-max] over seeds; below Tables III/IV the 1st -> 2nd half collision sums and
    the runs with fewer collisions in the 2nd half."""
    summary, plan = doc["summary"], doc["meta"]["plan"]
    out: list[str] = []
    for table in ("I", "II", "III", "IV", "transfer", "clutter"):
        if table in summary:
            out += _md_table(summary, plan, table)
    shown = {ctl for t in summary.values() for ctl in t}
    out += [f"- *{ctl}*: {note}" for ctl, note in ROW_NOTES.items() if ctl in shown]
    return "\n".join(out).rstrip("\n") + "\n"


def _md_table(summary: Mapping[str, Any], plan: Mapping[str, Any], table: str) -> list[str]:
    """One table in Markdown, a blank line last."""
    cfgs = list(CONFIG_LABELS.values())
    titles = {"transfer": "Transfer (frozen, unseen world)", "clutter": "Clutter"}
    title = titles.get(table, f"Table {table}")
    budget = {
        "I": plan["table1_steps"],
        "II": plan["table2_steps"],
        "transfer": plan["transfer_steps"],
    }.get(table, plan["table34_steps"])
    out = [f"**{title}** — `{WORLDS[table]}`, {budget} steps, captures / collisions", ""]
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
    return out
