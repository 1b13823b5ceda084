"""The paper's tables as ``hsoc bench paper`` lays them out: worlds, rows, the paper's numbers.

Tables I and II are the innate modules' (OA alone, TS alone); Tables III and IV, and clutter,
are where the learning CM meets the baselines from scratch (:data:`VERSUS`); "transfer" is the
module learned in table3 + table4, frozen in a world it has never seen.
"""

from __future__ import annotations

from hsoc.bench.configs import CONFIG_LABELS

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
