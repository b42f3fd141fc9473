"""The built-in tasks' numbers are fixed: a refactor must not change them (same seed, same curves).

``tests/data/builtin_curves.json`` was written by this file's ``main`` (``python
tests/test_regression.py``) before the environment variables became named products; every
built-in task, both algorithms, at a small budget. Regenerate it only for a deliberate change of
the numbers, and say so in the commit.
"""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

import offer

DATA = Path(__file__).parent / "data" / "builtin_curves.json"
BUDGET = {"episodes": 100, "eval_every": 50, "eval_episodes": 3}
RUNS = 2


def curves_of(name: str, algo: str) -> dict[str, list]:
    """Small-budget curves of one built-in task and algorithm, as lists."""
    task = offer.make(name)
    config = task.defaults.replace(algo=algo, **BUDGET)
    c = offer.train(task, config, runs=RUNS, seed=3)
    return {
        "env_steps": c.env_steps.tolist(),
        "penalty": c.penalty.tolist(),
        "penalty_strata": c.penalty_strata.tolist(),
        "q": c.q.tolist(),
    }


TASKS = (
    "mountain-car-unaliased",
    "mountain-car-aliased",
    "mountain-car-4feature",
    "robot-arm",
    "robot-arm-continuous",
)
# in the default suite: offer on mountain car (unaliased) and the robot arm; pg's cases (the same
# loop with f = p fixed) and mountain car's other two feature sets (the same environment) in the
# slow suite, which CI runs, so that the default suite fits its five minutes (docs/testing.md);
# the continuous arm's offer case in the slow suite too (issue 41: the default suite's four minutes)
DEFAULT = {"mountain-car-unaliased", "robot-arm"}
CASES = [
    (name, algo)
    if algo == "offer" and name in DEFAULT
    else pytest.param(name, algo, marks=pytest.mark.slow)
    for name in TASKS
    for algo in ("offer", "pg")
]


@pytest.mark.parametrize(("name", "algo"), CASES)
def test_builtin_curves_are_unchanged(name, algo):
    expected = json.loads(DATA.read_text())[name][algo]
    got = curves_of(name, algo)
    np.testing.assert_array_equal(got["env_steps"], expected["env_steps"])
    for field in ("penalty", "penalty_strata", "q"):
        np.testing.assert_allclose(got[field], expected[field], rtol=1e-5, err_msg=field)


def main() -> None:
    """Write the reference numbers (run from the repository root)."""
    out = {n: {a: curves_of(n, a) for a in ("offer", "pg")} for n in TASKS}
    DATA.write_text(json.dumps(out))
    print(f"wrote {DATA}", file=sys.stderr)


if __name__ == "__main__":
    main()
