"""The robust levers on ``helicopter-gust`` (docs/design.md s.11), each on and off, OFFER and PG.

Trains 16 runs x 10,000 episodes per row (seed 0), then evaluates every run's final policy with
100 episodes per stratum (``studies.helicopter.final_strata``) and prints one JSON line per row:
``python docs/helicopter/levers.py [RUNS [EPISODES]] > levers.jsonl``.
"""

import json
import sys
import time

import numpy as np

import offer
from offer.studies.helicopter import final_strata

ROWS = (
    ("offer", {}),
    ("pg", {}),
    ("offer", {"max_step": 0.001}),
    ("pg", {"max_step": 0.001}),
    ("offer", {"defensive": 0.1}),
    ("offer", {"defensive": 0.1, "max_step": 0.001}),
)
START = 2792  # the baseline controller's expected cost (docs/helicopter/README.md)


def main(runs: int = 16, episodes: int = 10_000, episodes_per_stratum: int = 100) -> None:
    """Train and evaluate every row; print each as a JSON line."""
    task = offer.make("helicopter-gust")
    base = task.defaults.replace(eval_every=min(1000, episodes), episodes=episodes)
    for algo, changes in ROWS:
        start = time.perf_counter()
        curves = offer.train(task, base.replace(algo=algo, **changes), runs=runs, seed=0)
        final = final_strata(task, curves.final_state.theta, episodes=episodes_per_stratum)
        ess = curves.ess_fraction[:, 1:]
        row = {
            "algo": algo,
            **changes,
            "expected": final.combined.tolist(),
            "calm": final.cost[:, 0].tolist(),
            "gust": final.cost[:, 1].tolist(),
            "crashed_calm": final.crashed[:, 0].tolist(),
            "crashed_gust": final.crashed[:, 1].tolist(),
            "above_2x_start": int(np.sum(final.combined > 2 * START)),
            "ess_final": ess[:, -1].tolist(),
            "ess_lowest": np.min(ess, axis=1).tolist(),
            "max_w": float(np.max(curves.max_w[:, 1:])),
            "seconds": round(time.perf_counter() - start),
        }
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main(*map(int, sys.argv[1:4]))
