"""``offer benchmark``: the rare-event benchmark's report, from sweeps and earlier reports."""

from __future__ import annotations

import argparse

from offer.cli.common import UsageError


def _cmd_benchmark(args: argparse.Namespace) -> None:
    from offer.studies.benchmark import report  # when asked for

    if args.eval_episodes is not None and args.eval_episodes < 1:
        raise UsageError(f"--eval-episodes must be >= 1, got {args.eval_episodes}")
    paths = report(args.dirs, args.out, args.eval_episodes)
    print(paths["report"].read_text())
    print(f"wrote {', '.join(str(p) for p in paths.values())}")


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """``offer benchmark``."""
    cmd = sub.add_parser(
        "benchmark", help="the rare-event benchmark's report (report.md) from a sweep"
    )
    cmd.add_argument(
        "dirs",
        nargs="+",
        metavar="DIR",
        help="sweep directories (offer sweep SPEC --out DIR) and directories of earlier reports "
        "(their benchmark.json and tables) of the same spec, whose cells it joins into one report",
    )
    cmd.add_argument("--out", default=None, help="where to write (default: the first DIR)")
    cmd.add_argument(
        "--eval-episodes",
        type=int,
        default=None,
        help="episodes per stratum to evaluate each final policy (default: the run's own, "
        "with its last evaluation's keys)",
    )
    cmd.set_defaults(func=_cmd_benchmark)
