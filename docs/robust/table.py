"""Faithful against robust, OFFER and PG, on every built-in task and the worked example.

``python docs/robust/table.py [RUNS] [TASK ...] >> docs/robust/rows.jsonl`` trains 48 runs
(seed 0, each task's defaults; ``helicopter-gust`` is in docs/helicopter/levers.py) and prints one
JSON line per row; ``python docs/robust/table.py --table docs/robust/rows.jsonl`` prints the
markdown table of docs/robust/README.md.
"""

import json
import sys

import offer
from offer.studies.robust import compare, table

TASKS = (
    "mountain-car-unaliased",
    "mountain-car-aliased",
    "mountain-car-4feature",
    "robot-arm",
    "robot-arm-continuous",
    "helicopter-hover",
    "examples/cartpole_gust.py:make_task",
)
EPISODES = {"examples/cartpole_gust.py:make_task": 5000}  # the example's own budget


def main(argv: list[str]) -> None:
    """Train the tasks asked for (all by default), or print the table of saved rows."""
    if argv[:1] == ["--table"]:
        rows = [json.loads(line) for line in open(argv[1]) if line.strip()]
        print(table(rows))
        return
    runs = int(argv[0]) if argv else 48
    for name in argv[1:] or TASKS:
        task = offer.load_task(name)
        for row in compare(task, runs, seed=0, episodes=EPISODES.get(name)):
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
