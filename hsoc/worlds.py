"""``hsoc worlds``: generate procedural worlds, check any world file, list what there is.

::

    hsoc worlds generate --family barn --seed 7 --out barn-7.toml   # writes it; its difficulty
    hsoc worlds check barn-7.toml                                   # passable? exit 1 if not
    hsoc worlds check world_3.world.gz --start=-2,3,90 --goal=-2,13 # any file load_world reads
    hsoc worlds list                                                # shipped worlds, families

``--json`` makes each print one JSON object. The analysis (server.sim.grid) and the generator
are imported inside the commands: building the parser loads neither (nor numba).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

#: Exit codes: 1 = the world is impassable (a result), 2 = it could not be loaded or generated.
EXIT_IMPASSABLE = 1
EXIT_ERROR = 2

_UNITS = {
    "path_length": "m",
    "clearance_mean": "m",
    "clearance_min": "m",
    "bottleneck": "m",
    "visibility": "m",
    "characteristic_dimension": "m",
}


def comma_numbers(n: int) -> Any:
    """An argparse type: ``n`` comma-separated finite numbers (``--start 1,2,90``) as a tuple."""

    def parse(text: str) -> tuple[float, ...]:
        try:
            vals = tuple(float(v) for v in text.split(","))
        except ValueError:
            vals = ()
        if len(vals) != n or not all(map(math.isfinite, vals)):
            raise argparse.ArgumentTypeError(f"expected {n} comma-separated numbers, got {text!r}")
        return vals

    return parse


def add_worlds_parser(sub: Any) -> None:
    """Add ``worlds generate|check|list`` to the ``hsoc`` subparsers ``sub``."""
    p = sub.add_parser("worlds", help="procedural worlds; passability and difficulty of any world")
    ws = p.add_subparsers(dest="worlds", required=True)
    gen = ws.add_parser("generate", help="write a passable procedural world (TOML)")
    gen.add_argument("--family", required=True, help="barn, rooms, clutter or barrier")
    gen.add_argument("--seed", type=int, required=True, help="seeds >= 10000 are the test split")
    gen.add_argument("--out", required=True, metavar="FILE", help="the TOML file to write")
    gen.add_argument("--json", action="store_true", help="print the report as one JSON object")
    gen.set_defaults(func=cmd_worlds_generate)
    chk = ws.add_parser("check", help="is a world passable for the robot's disc? its difficulty")
    chk.add_argument("world", help="a shipped world's name or any file load_world reads")
    chk.add_argument("--radius", type=float, default=None, help="robot radius (m; the world's)")
    chk.add_argument(
        "--start", type=comma_numbers(3), default=None, metavar="X,Y,DEG",
        help="the start pose (default: the world's)",
    )  # fmt: skip
    chk.add_argument(
        "--goal", type=comma_numbers(2), default=None, metavar="X,Y",
        help="the goal (default: the world's)",
    )  # fmt: skip
    chk.add_argument("--json", action="store_true", help="print one JSON object")
    chk.set_defaults(func=cmd_worlds_check)
    lst = ws.add_parser("list", help="the shipped worlds and the generator's families")
    lst.add_argument("--json", action="store_true", help="print one JSON object")
    lst.set_defaults(func=cmd_worlds_list)


def _fmt_difficulty(d: dict[str, float]) -> list[str]:
    return [f"  {k:<26} {v:8.3f} {_UNITS.get(k, '')}".rstrip() for k, v in d.items()]


def cmd_worlds_generate(args: argparse.Namespace) -> int:
    from hsoc.server.sim.generate import generate
    from hsoc.server.sim.world import WorldError

    try:
        text, world, report = generate(args.family, args.seed)
    except WorldError as e:
        print(f"hsoc worlds generate: {e}", file=sys.stderr)
        return EXIT_ERROR
    out = Path(args.out)
    try:
        out.write_text(text, encoding="utf-8")
    except OSError as e:
        print(f"hsoc worlds generate: cannot write {out}: {e}", file=sys.stderr)
        return EXIT_ERROR
    if args.json:
        print(json.dumps(report.as_dict() | {"out": str(out), "name": world.name}))
        return 0
    print(
        f"{out}: {world.name} ({report.split}), {world.description}; "
        f"{len(world.obstacles)} obstacles, {len(world.targets)} targets, "
        f"passable (candidate {report.candidates})"
    )
    print("\n".join(_fmt_difficulty(report.difficulty)))
    return 0


def cmd_worlds_check(args: argparse.Namespace) -> int:
    from hsoc.server.sim.grid import difficulty, passable
    from hsoc.server.sim.world import WorldError, load_world

    kw: dict[str, Any] = {}
    if args.start is not None:
        kw["start"] = args.start
    if args.goal is not None:
        kw["goal"] = args.goal
    try:
        world = load_world(args.world, **kw)
    except WorldError as e:
        print(f"hsoc worlds check: {e}", file=sys.stderr)
        return EXIT_ERROR
    radius = world.robot_radius if args.radius is None else args.radius
    if not radius > 0:
        print(f"hsoc worlds check: --radius must be positive, got {radius}", file=sys.stderr)
        return EXIT_ERROR
    check = passable(world, radius=radius)
    doc: dict[str, Any] = {
        "world": args.world,
        "name": world.name,
        "radius": radius,
        "targets": len(world.targets),
        "passable": check.passable,
        "reason": check.reason,
    }
    if check:
        doc["difficulty"] = difficulty(world, check, radius=radius)
    if args.json:
        print(json.dumps(doc))
    elif check:
        print(
            f"{args.world}: passable for a disc of radius {radius:g} m "
            f"({len(world.targets)} target{'s' if len(world.targets) != 1 else ''} in sequence)"
        )
        print("\n".join(_fmt_difficulty(doc["difficulty"])))
    else:
        print(f"{args.world}: impassable: {check.reason}")
    return 0 if check else EXIT_IMPASSABLE


def cmd_worlds_list(args: argparse.Namespace) -> int:
    from hsoc.server.sim.generate import FAMILIES
    from hsoc.server.sim.world import load_world, world_names

    shipped = {n: load_world(n).description for n in world_names()}
    families = {n: (f.__doc__ or "").strip().splitlines()[0] for n, f in FAMILIES.items()}
    if args.json:
        print(json.dumps({"shipped": shipped, "families": families}))
        return 0
    width = max(map(len, [*shipped, *families]))
    print("shipped worlds (hsoc server sim --world NAME):")
    print("\n".join(f"  {n:<{width}}  {d}" for n, d in shipped.items()))
    print("generator families (hsoc worlds generate --family NAME --seed N --out FILE):")
    print("\n".join(f"  {n:<{width}}  {d}" for n, d in families.items()))
    return 0
