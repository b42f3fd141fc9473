"""``offer sweep`` (a grid of cells, locally or on Ray) and ``offer compare`` (one table)."""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

from offer.cli.common import StopOnSignals, UsageError
from offer.cli.progress import Progress, say
from offer.core.config import ConfigError

if TYPE_CHECKING:
    from offer.experiment.sweep.local import Spec

SWEEP_FAILED = 10  # exit status 10 + the number of failed cells (2 is bad input, 130 a stop)


def check_cells_memory(spec: Spec) -> None:
    """Refuse a sweep one of whose cells would not fit in this machine's memory (``check_memory``,
    per distinct task and parameters; a cell's seed changes no size), before any cell runs."""
    from offer.core.memory import check_memory
    from offer.experiment.sweep.local import cell_configs, cell_task

    seen = set()
    for cell in spec.cells():
        key = (cell.task, repr(sorted(cell.params.items())))
        if key not in seen:
            seen.add(key)
            try:
                check_memory(cell_task(spec, cell), cell_configs(spec, cell), spec.runs)
            except ConfigError as err:
                raise UsageError(f"cell {cell.name}: {err}") from None


def _cmd_sweep(args: argparse.Namespace) -> int:
    """Run a sweep; the exit status is 0, or 10 + the number of failed cells (at most 110)."""
    from offer.experiment.sweep.local import load_spec, prepare, run_local, select_cells

    if args.backend == "ray":
        from offer.experiment.sweep.ray import require_ray

        require_ray()
    elif args.address is not None:
        raise UsageError("--address is for --backend ray")
    checked = load_spec(args.spec)
    select_cells(checked, args.cells)  # a pattern that matches no cell, before anything is written
    if args.address is None:  # the cells run on this machine: do they fit in its memory?
        check_cells_memory(checked)
    spec, out, index = prepare(args.spec, args.out)
    cells = select_cells(spec, args.cells)
    chosen = "" if args.cells is None else f", {len(cells)} of them chosen by --cells"
    print(
        f"sweep: {len(spec.cells())} cells ({len(spec.tasks)} task(s) x {len(spec.points)} "
        f"point(s) x {len(spec.seeds)} seed(s)){chosen}, {', '.join(spec.algos)}, {spec.runs} "
        f"runs each; backend {args.backend}; in {out}/",
        file=sys.stderr,
    )

    def log(message: str) -> None:
        say(message)

    bar = Progress("sweep", len(cells), unit="cells", starting="running the first cell ...")
    if args.backend == "ray":
        from offer.experiment.sweep.ray import run_ray

        failed = run_ray(spec, out, index, log, args.address, bar, cells)
    else:

        def cell_bar(label: str, total: int) -> Progress:
            return Progress(label, total, transient=True)

        with StopOnSignals() as signals:
            failed = run_local(spec, out, index, log, signals.caught, bar, cell_bar, cells)
    print(f"sweep: {len(cells) - failed} of {len(cells)} cells done; {failed} failed ({out}/)")
    return SWEEP_FAILED + min(failed, 100) if failed else 0


def _cmd_compare(args: argparse.Namespace) -> None:
    from offer.experiment.sweep.compare import compare

    out = args.out or (args.dirs[0] if len(args.dirs) == 1 else "compare")
    paths = compare(args.dirs, out)
    print(paths["table"].read_text())
    print(f"wrote {paths['table']}, {paths['csv']}, {paths['figure']}")


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """``offer sweep`` and ``offer compare``."""
    sweep = sub.add_parser("sweep", help="run a grid of cells (tasks x parameters x seeds)")
    sweep.add_argument("spec", help="the sweep's TOML file")
    sweep.add_argument("--out", required=True, help="the sweep's directory (re-run to resume)")
    sweep.add_argument("--backend", choices=("local", "ray"), default="local")
    sweep.add_argument(
        "--cells",
        nargs="+",
        default=None,
        metavar="PATTERN",
        help="run only the cells whose names match one of these shell patterns "
        "('helicopter-gust--*'); default: every cell",
    )
    sweep.add_argument(
        "--address", default=None, help="an existing Ray cluster (e.g. auto); default: a new one"
    )
    sweep.set_defaults(func=_cmd_sweep)
    cmp = sub.add_parser("compare", help="one table, CSV and figure over sweeps or results")
    cmp.add_argument("dirs", nargs="+", help="sweep directories or results directories")
    cmp.add_argument(
        "--out", default=None, help="where to write (default: the one DIR given, else compare/)"
    )
    cmp.set_defaults(func=_cmd_compare)
