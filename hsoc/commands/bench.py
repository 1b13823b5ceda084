"""``hsoc bench ...``: the benchmarks, each imported only when it runs."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any


def cmd_bench_web(args: argparse.Namespace) -> int:
    from hsoc.bench.web import main_web

    if args.viewers < 1:
        raise SystemExit("hsoc: --viewers must be at least 1")
    return main_web(args.viewers, 5.0 if args.quick else args.seconds, args.json)


def cmd_bench_soak(args: argparse.Namespace) -> int:
    from hsoc.bench.soak import main_soak

    seconds = args.seconds if args.seconds is not None else args.minutes * 60
    return main_soak(seconds, args.viewers, args.sample, args.json, router=args.router)


def cmd_bench_abuse(args: argparse.Namespace) -> int:
    from hsoc.bench.abuse import main_abuse

    return main_abuse(args.seconds, args.attacks, args.json)


def cmd_bench_perf(args: argparse.Namespace) -> int:
    from hsoc.bench.perf import run_perf

    figures = run_perf(quick=args.quick, out=None if args.json else sys.stdout)
    if args.json:
        print(json.dumps(figures))
    return 0


def cmd_bench_paper(args: argparse.Namespace) -> int:
    from hsoc.bench.paper import main_paper

    return main_paper(
        quick=args.quick,
        as_json=args.json,
        out_dir=args.out,
        workers=args.workers,
        seeds=args.seeds,
        markdown=args.markdown,
        from_file=args.load,
        doc_file=args.doc,
    )


def _configs(text: str) -> list[tuple[str, str]]:
    """``laser:ideal,sonar:realistic`` -> [("laser", "ideal"), ("sonar", "realistic")]."""
    out = []
    for part in text.split(","):
        ranger, _, model = part.strip().partition(":")
        if ranger not in ("laser", "sonar", "ideal") or model not in ("ideal", "realistic"):
            raise argparse.ArgumentTypeError(
                f"{part!r}: write RANGER:MODEL, RANGER laser|sonar|ideal, MODEL ideal|realistic"
            )
        out.append((ranger, model))
    return out


def cmd_bench_navigate(args: argparse.Namespace) -> int:
    from hsoc.bench.navigate import main as main_navigate
    from hsoc.bench.navigate_plan import planned

    chosen = (args.controllers.split(",") if args.controllers else []) + (args.controller or [])
    return main_navigate(
        args.worlds,
        controllers=planned(chosen or None, args.planner),
        configs=args.configs,
        seeds=args.seeds,
        budget=args.budget,
        quick=args.quick,
        as_json=args.json,
        markdown=args.markdown,
        out_dir=args.out,
        workers=args.workers,
        cluster=args.cluster,
        cluster_timeout=args.cluster_timeout,
        barn_dir=args.barn_dir,
        doc_file=args.doc,
        from_file=args.load,
        train=args.train,
    )


def cmd_bench_ablate(args: argparse.Namespace) -> int:
    from hsoc.bench.ablate import main as main_ablate

    def parts(text: str | None) -> list[str] | None:
        if text is None:
            return None
        return [] if text == "none" else [p for p in text.split(",") if p]

    return main_ablate(
        args.worlds,
        factors=parts(args.factors),
        others=parts(args.others),
        configs=args.configs,
        budget=args.budget,
        quick=args.quick,
        as_json=args.json,
        markdown=args.markdown,
        out_dir=args.out,
        workers=args.workers,
        barn_dir=args.barn_dir,
        doc_file=args.doc,
    )


def cmd_bench_experiments(args: argparse.Namespace) -> int:
    from hsoc.bench.experiments import main as main_experiments

    return main_experiments(args.rest)


def cmd_bench_scale(args: argparse.Namespace) -> int:
    from hsoc.bench.scale import run_scale

    figures = run_scale(quick=args.quick, out=None if args.json else sys.stdout)
    if args.json:
        print(json.dumps(figures))
    return 0


def add_parser(sub: Any) -> None:
    bench = sub.add_parser("bench", help="benchmarks")
    bench_sub = bench.add_subparsers(dest="bench", required=True)
    _add_perf(bench_sub)
    _add_experiments(bench_sub)
    _add_bweb(bench_sub)
    _add_soak(bench_sub)
    _add_abuse(bench_sub)
    _add_scale(bench_sub)
    _add_paper(bench_sub)
    _add_ablate(bench_sub)
    _add_nav(bench_sub)


def _add_perf(bench_sub: Any) -> None:
    perf = bench_sub.add_parser("perf", help="simulator, controller and zenoh loop figures")
    perf.add_argument("--json", action="store_true", help="one JSON document on stdout")
    perf.add_argument("--quick", action="store_true", help="fewer steps (a smoke run)")
    perf.set_defaults(func=cmd_bench_perf)


def _add_bweb(bench_sub: Any) -> None:
    bweb = bench_sub.add_parser("web", help="dashboard load: WebSocket viewers on a 10 Hz robot")
    bweb.add_argument("--viewers", type=int, default=20, help="concurrent viewers (default 20)")
    bweb.add_argument("--seconds", type=float, default=20.0, help="seconds per phase (default 20)")
    bweb.add_argument("--quick", action="store_true", help="5 s per phase (a smoke run)")
    bweb.add_argument("--json", action="store_true", help="one JSON document on stdout")
    bweb.set_defaults(func=cmd_bench_web)


def _add_soak(bench_sub: Any) -> None:
    soak = bench_sub.add_parser(
        "soak", help="a long real-time run: learning client, dashboard viewers, memory, losses"
    )
    soak.add_argument("--minutes", type=float, default=30.0, help="soak length (default 30)")
    soak.add_argument("--seconds", type=float, default=None, help="soak length in seconds")
    soak.add_argument("--viewers", type=int, default=5, help="WebSocket viewers (default 5)")
    soak.add_argument("--sample", type=float, default=None, metavar="S", help="sample every S s")
    soak.add_argument("--router", action="store_true", help="every process behind an hsoc router")
    soak.add_argument("--json", action="store_true", help="one JSON document on stdout")
    soak.set_defaults(func=cmd_bench_soak)


def _add_abuse(bench_sub: Any) -> None:
    abuse = bench_sub.add_parser(
        "abuse", help="fuzz and flood: the loop's lateness and memory under attack, beside quiet"
    )
    abuse.add_argument(
        "--seconds",
        type=float,
        default=30.0,
        help="seconds per phase (default 30: a p99 of 300 cycles, not their maximum)",
    )
    abuse.add_argument(
        "--attacks",
        default=None,
        metavar="NAMES",
        help="the attacks to run, comma-separated, in this order (default all: oversize, "
        "many-senders, fuzz, refused, sim-step)",
    )
    abuse.add_argument("--json", action="store_true", help="one JSON document on stdout")
    abuse.set_defaults(func=cmd_bench_abuse)


def _add_scale(bench_sub: Any) -> None:
    scale = bench_sub.add_parser(
        "scale", help="robots stepped in real time by one process; latency through a router"
    )
    scale.add_argument("--json", action="store_true", help="one JSON document on stdout")
    scale.add_argument("--quick", action="store_true", help="a smoke run")
    scale.set_defaults(func=cmd_bench_scale)


def _add_paper(bench_sub: Any) -> None:
    paper = bench_sub.add_parser(
        "paper", help="the paper's Tables I-IV and the transfer test, ours beside theirs"
    )
    paper.add_argument(
        "--seeds", type=int, default=None, metavar="N", help="seeds 10..10+N-1 (default 10)"
    )
    paper.add_argument("--markdown", action="store_true", help="print the tables as Markdown")
    paper.add_argument(
        "--load", metavar="FILE", default=None, help="print/plot a results.json instead of running"
    )
    paper.add_argument(
        "--doc", metavar="FILE", default=None, help="rewrite the paper block of a Markdown file"
    )
    _add_run_options(paper)
    paper.set_defaults(func=cmd_bench_paper)


def _add_experiments(bench_sub: Any) -> None:
    ex = bench_sub.add_parser(
        "experiments",
        help="the in-process experiments: grid, tables, chains, transfer (their own --help)",
        add_help=False,
    )
    ex.add_argument("rest", nargs=argparse.REMAINDER, help="the experiments' own arguments")
    ex.set_defaults(func=cmd_bench_experiments)


def _add_run_options(b: Any) -> None:
    """What ``bench paper`` and ``bench ablate`` share."""
    b.add_argument("--json", action="store_true", help="one JSON document on stdout")
    b.add_argument("--quick", action="store_true", help="few seeds and steps (a smoke run)")
    b.add_argument("--out", metavar="DIR", default=None, help="write the result file here")
    b.add_argument("--workers", type=int, default=2, help="worker processes (at most 2; default 2)")


def _add_ablate(bench_sub: Any) -> None:
    ablate = bench_sub.add_parser(
        "ablate",
        help="what each part of the cm earns: a factorial over its parts on the test worlds",
    )
    _add_run_options(ablate)
    ablate.add_argument(
        "--worlds", default="barn", help="a corpus, as bench navigate's (default barn: test)"
    )
    ablate.add_argument(
        "--factors",
        default=None,
        metavar="PARTS",
        help="comma-separated parts for the full factorial (default gap,limiter,switch,learning)",
    )
    ablate.add_argument(
        "--others",
        default=None,
        metavar="PARTS",
        help="parts left out one at a time (default: every other part; 'none': none)",
    )
    ablate.add_argument(
        "--configs", type=_configs, default=None, help="RANGER:MODEL,... (default the laser, both)"
    )
    ablate.add_argument("--budget", type=int, default=1000, help="steps per run (default 1000)")
    ablate.add_argument("--barn-dir", default=None, help="BARN's worlds (default $HSOC_BARN_DIR)")
    ablate.add_argument("--markdown", action="store_true", help="print the tables as Markdown")
    ablate.add_argument(
        "--doc", metavar="FILE", default=None, help="rewrite the ablate block of a Markdown file"
    )
    ablate.set_defaults(func=cmd_bench_ablate)


def _add_nav(bench_sub: Any) -> None:
    nav = bench_sub.add_parser(
        "navigate", help="BARN's protocol on any corpus: success, SPL and score per controller"
    )
    nav.add_argument(
        "--worlds",
        default="barn",
        help="barn (BARN's shipped test worlds), barn-train[:COUNT], barn-all, "
        "generated:FAMILY:COUNT[:FIRST], a folder or a world file (default barn)",
    )
    nav.add_argument("--controllers", default=None, help="comma-separated (default: all)")
    nav.add_argument(
        "--controller",
        action="append",
        default=None,
        metavar="SPEC",
        help="one more controller with parameters, NAME:{JSON}, e.g. 'dwa:{\"horizon\": 2}' "
        "(repeatable; its label is the text as given)",
    )
    nav.add_argument(
        "--planner",
        choices=["none", "gradient"],
        default="none",
        help="gradient: every controller steered along the gradient plan (NAME+gradient); "
        "mix both with NAME+gradient in --controllers (default none)",
    )
    nav.add_argument(
        "--configs", type=_configs, default=None, help="RANGER:MODEL,... (default: all four)"
    )
    nav.add_argument(
        "--seeds", type=int, default=1, help="runs per world and cell (seeds 0..N-1; default 1)"
    )
    nav.add_argument(
        "--budget", type=int, default=1000, help="steps per run (default 1000 = 100 s, BARN's)"
    )
    nav.add_argument("--barn-dir", default=None, help="BARN's worlds (default $HSOC_BARN_DIR)")
    nav.add_argument("--cluster", default=None, metavar="ADDRESS", help="a Dask scheduler")
    nav.add_argument(
        "--cluster-timeout",
        type=float,
        default=None,
        metavar="S",
        help="seconds to wait for the scheduler (default 10)",
    )
    nav.add_argument("--json", action="store_true", help="one JSON document on stdout")
    nav.add_argument("--markdown", action="store_true", help="print the tables as Markdown")
    nav.add_argument("--quick", action="store_true", help="3 worlds, 2 configurations")
    nav.add_argument("--out", metavar="DIR", default=None, help="write navigate.json and a PNG")
    nav.add_argument(
        "--workers", type=int, default=2, help="local worker processes (at most 2; default 2)"
    )
    nav.add_argument(
        "--doc", metavar="FILE", default=None, help="rewrite this corpus's block of a Markdown file"
    )
    nav.add_argument(
        "--load", metavar="FILE", default=None, help="print (and --doc) a saved navigate.json"
    )
    nav.add_argument(
        "--train",
        metavar="CORPUS",
        default=None,
        help="each learning controller first learns through this corpus (one run per world), "
        "then runs the test worlds from that state beside a fresh one (e.g. barn-train:40)",
    )
    nav.set_defaults(func=cmd_bench_navigate)
