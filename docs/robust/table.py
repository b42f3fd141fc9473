"""Faithful against robust, OFFER and PG, on every built-in task and the worked example.

``python docs/robust/table.py [RUNS] [TASK ...] [--episodes N] >> rows.jsonl`` trains RUNS runs
(default 48, seed 0, each task's defaults or N episodes) of every preset x algorithm (and
squashing alone where it applies) and prints one JSON line per row. ``--from-report DIR`` prints
the rows of an ``offer reproduce`` report instead (each panel's faithful and robust runs), and
``--table FILE ...`` the markdown table of saved rows (docs/robust/README.md).
"""

import json
import sys
from pathlib import Path

import offer
from offer.experiment.results import curves_of_results
from offer.experiment.saved import task_of
from offer.studies.robust import compare, row_of, table
from offer.tasks.builtin import BUILTIN

EXAMPLE = "examples/cartpole_gust.py:make_task"
TASKS = (*BUILTIN, EXAMPLE)  # every built-in task and the worked example
EPISODES = {EXAMPLE: 5000}  # the example's own budget


def from_report(report: Path) -> None:
    """The rows of every panel of an ``offer reproduce`` report (faithful, then robust)."""
    for panel in sorted(p for p in report.glob("panel-*") if p.is_dir()):
        for preset, folder in (("faithful", panel), ("robust", panel / "robust")):
            task = task_of(folder)
            for curves in curves_of_results(folder).values():
                print(json.dumps(row_of(task, preset, curves)), flush=True)


def main(argv: list[str]) -> None:
    """Train the tasks asked for (all by default), or read rows from a report or files."""
    if argv[:1] == ["--table"]:
        rows = [json.loads(line) for f in argv[1:] for line in open(f) if line.strip()]
        print(table(rows))
        return
    if argv[:1] == ["--from-report"]:
        from_report(Path(argv[1]))
        return
    budget = None
    if "--episodes" in argv:  # one budget for every task asked for
        at = argv.index("--episodes")
        budget, argv = int(argv[at + 1]), argv[:at] + argv[at + 2 :]
    runs = int(argv[0]) if argv else 48
    for name in argv[1:] or TASKS:
        task = offer.load_task(name)
        episodes = EPISODES.get(name) if budget is None else budget
        for row in compare(task, runs, seed=0, episodes=episodes):
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
