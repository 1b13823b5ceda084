"""``hsoc controllers``: the controllers hsoc knows (its own and other packages'), and what one
says of itself: its options with their defaults, whether it learns, what it plots."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from hsoc.controller import registry


def cmd_controllers(args: argparse.Namespace) -> int:
    if args.name is None:
        return _list(args.json)
    try:
        d = registry.describe(args.name)
    except ValueError as e:
        print(f"hsoc controllers: {e}", file=sys.stderr)
        return 2
    except Exception as e:  # another package's controller that cannot be built alone
        print(f"hsoc controllers: {args.name} cannot describe itself: {e!r}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(d.as_dict(), indent=2))
        return 0
    print(f"{d.name}{' (learns)' if d.learns else ''}: {d.summary}")
    print("options (defaults):" if d.options else "options: none")
    width = max((len(k) for k in d.options), default=0)
    for k, v in d.options.items():
        print(f"  {k:<{width}}  {json.dumps(v)}")
    for title, names in d.plots.items():
        print(f"plot {title!r}: {', '.join(names)}")
    if d.counters:
        print(f"counters: {', '.join(d.counters)}")
    print(f"""e.g. hsoc client --controller '{d.name}:{{"{next(iter(d.options), "x")}": ...}}'""")
    return 0


def _list(as_json: bool) -> int:
    rows: list[dict[str, Any]] = []
    for name in registry.names():
        try:
            learns, summary = registry.learns(name), registry.summary(name)
        except Exception as e:  # another package's controller that does not load
            learns, summary = False, f"(cannot load: {e!r})"
        rows.append({"name": name, "learns": learns, "summary": summary})
    if as_json:
        print(json.dumps(rows, indent=2))
        return 0
    width = max(len(r["name"]) for r in rows)
    for r in rows:
        mark = "learns" if r["learns"] else "      "
        print(f"{r['name']:<{width}}  {mark}  {r['summary']}")
    print(f"planners (name+planner): {', '.join(registry.PLANNERS)}; "
          "hsoc controllers NAME: its options")  # fmt: skip
    return 0


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "controllers",
        help="the controllers, and one's options and defaults",
        description=__doc__.split("\n\n")[0].replace("``", "`") if __doc__ else None,
    )
    p.add_argument(
        "name",
        nargs="?",
        default=None,
        help="a controller (or controller+planner) to describe (default: list them all)",
    )
    p.add_argument("--json", action="store_true", help="as JSON (default: text)")
    p.set_defaults(func=cmd_controllers)
