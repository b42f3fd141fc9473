"""The worked example (examples/cartpole_gust.py) runs from the command line and learns."""

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("gymnax")

import offer  # noqa: E402
from offer.cli import main  # noqa: E402

pytestmark = pytest.mark.slow  # long-running: CI runs it with -m slow

EXAMPLE = Path(__file__).parent.parent / "examples" / "cartpole_gust.py"


def test_the_example_runs_from_the_command_line(tmp_path):
    out = tmp_path / "gust"
    args = ["run", f"{EXAMPLE}:make_task", "--runs", "2", "--episodes", "100"]
    assert main([*args, "--eval-every", "50", "--eval-episodes", "2", "--out", str(out)]) == 0
    results = offer.load_results(out)
    assert {"penalty_calm", "penalty_gust", "q_gust"} <= set(results["curves"])
    assert (out / "figure.png").stat().st_size > 10_000


@pytest.mark.slow
def test_offer_beats_pg_on_the_example():
    """16 runs x 5,000 episodes: OFFER's combined penalty is below PG's beyond 2 s.e., and the
    learned proposal raises P(gust) above its true 0.01."""
    task = offer.load_task(f"{EXAMPLE}:make_task")
    final = {}
    for algo in ("offer", "pg"):
        config = task.defaults.replace(algo=algo, episodes=5000, eval_every=500)
        curves = offer.train(task, config, runs=16, seed=0)
        final[algo] = curves.penalty[:, -1], curves.q[:, -1, 0]
    (j_offer, q_offer), (j_pg, _) = final["offer"], final["pg"]
    se = np.sqrt(j_offer.var(ddof=1) / 16 + j_pg.var(ddof=1) / 16)
    assert j_pg.mean() - j_offer.mean() > 2 * se, (j_offer.mean(), j_pg.mean(), se)
    assert q_offer.mean() - 0.01 > 2 * q_offer.std(ddof=1) / 4, q_offer
