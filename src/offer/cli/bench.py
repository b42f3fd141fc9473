"""``offer bench``: training throughput against NumPy and Gymnasium."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from offer.cli.common import UsageError


def _cmd_bench(args: argparse.Namespace) -> None:
    from offer.studies.bench import format_table, run_benchmark, write_json  # when asked for

    try:
        runs = tuple(int(r) for r in args.runs.split(","))
    except ValueError:
        raise UsageError(f"--runs expects comma-separated integers, got {args.runs!r}") from None
    if not runs or min(runs) < 1:
        raise UsageError(f"--runs values must be >= 1, got {args.runs}")
    if args.helicopter_runs < 0:
        raise UsageError(f"--helicopter-runs must be >= 0, got {args.helicopter_runs}")
    if args.episodes < 1:
        raise UsageError(f"--episodes must be >= 1, got {args.episodes}")
    if args.out and Path(args.out).exists() and not args.force:
        raise UsageError(f"{args.out} exists; choose another --out or pass --force")
    result = run_benchmark(
        runs,
        args.episodes,
        log=lambda m: print(m, file=sys.stderr),
        helicopter_runs=args.helicopter_runs,
    )
    print(format_table(result))
    if args.out:
        write_json(result, args.out)
        print(f"wrote {args.out}")


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """``offer bench``."""
    bench = sub.add_parser("bench", help="training throughput against NumPy and Gymnasium")
    bench.add_argument("--runs", default="1,8,48,256", help="comma-separated runs values")
    bench.add_argument("--episodes", type=int, default=250, help="timed episodes per run")
    bench.add_argument(
        "--helicopter-runs",
        type=int,
        default=48,
        help="runs of the helicopter row (0: no helicopter row; default 48)",
    )
    bench.add_argument("--out", default=None, help="write the result as JSON to this file")
    bench.add_argument("--force", action="store_true", help="overwrite --out")
    bench.set_defaults(func=_cmd_bench)
