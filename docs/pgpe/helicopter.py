"""PGPE on ``helicopter-gust`` under several samplers (docs/pgpe/README.md).

Each row trains RUNS runs (seed 0) for EPISODES episodes per run: EPISODES / (2 x pairs)
iterations of ``pairs`` antithetic pairs, then evaluates every run's final mean policy with 100
episodes per stratum (``studies.helicopter.final_strata``) and prints one JSON line per row with
the fields of docs/helicopter/levers.py, whose ``--table`` prints the markdown table:

    python docs/pgpe/helicopter.py [RUNS [EPISODES]] [--rows NAME ...] > docs/pgpe/helicopter.jsonl
    python docs/helicopter/levers.py --table docs/pgpe/helicopter.jsonl
"""

import argparse
import json
import time

import numpy as np

import offer
from offer.studies.helicopter import final_strata

PGPE = {"learner": "pgpe", "primary": "adam", "batch_size": 50, "pgpe_sigma": 0.01}
ROWS = {  # name: (algo, config changes)
    "pgpe-pg-lr-0.001": ("pg", {**PGPE, "adam_lr": 1e-3}),
    "pgpe-offer-lr-0.001": ("offer", {**PGPE, "adam_lr": 1e-3}),
    "pgpe-pg-lr-0.0002": ("pg", {**PGPE, "adam_lr": 2e-4}),
    "pgpe-offer-lr-0.0002": ("offer", {**PGPE, "adam_lr": 2e-4}),
    "pgpe-fixed-is-0.5-lr-0.0002": ("fixed-is", {**PGPE, "adam_lr": 2e-4, "fixed_q": "gust=0.5"}),
    "pgpe-offer-defensive-trust-lr-0.0002": (
        "offer",
        {**PGPE, "adam_lr": 2e-4, "defensive": 0.1, "trust_ratio": 3.0},
    ),
}
START = 2792  # the baseline controller's expected cost (docs/helicopter/README.md)


def row(name: str, runs: int, episodes: int, episodes_per_stratum: int = 100) -> dict:
    """Train and evaluate one row."""
    algo, changes = ROWS[name]
    task = offer.make("helicopter-gust")
    iterations = episodes // (2 * changes["batch_size"])
    config = task.defaults.replace(
        algo=algo, episodes=iterations, eval_every=max(1, iterations // 10), **changes
    )
    start = time.perf_counter()
    curves = offer.train(task, config, runs=runs, seed=0)
    final = final_strata(task, curves.final_state.theta, episodes=episodes_per_stratum)
    ess = curves.ess_fraction[:, 1:]
    return {
        "row": name,
        "algo": algo,
        **changes,
        "policy": "linear",
        "runs": runs,
        "episodes": episodes,
        "expected": final.combined.tolist(),
        "calm": final.cost[:, 0].tolist(),
        "gust": final.cost[:, 1].tolist(),
        "crashed_calm": final.crashed[:, 0].tolist(),
        "crashed_gust": final.crashed[:, 1].tolist(),
        "above_2x_start": int(np.sum(final.combined > 2 * START)),
        "curve": np.asarray(curves.penalty).tolist(),
        "curve_episode": (np.asarray(curves.episode) * 2 * changes["batch_size"]).tolist(),
        "ess_final": ess[:, -1].tolist(),
        "ess_lowest": np.min(ess, axis=1).tolist(),
        "max_w": float(np.max(curves.max_w[:, 1:])),
        "seconds": round(time.perf_counter() - start),
    }


def main() -> None:
    """Train and evaluate the rows asked for (all by default), one JSON line each."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="?", type=int, default=8)
    parser.add_argument("episodes", nargs="?", type=int, default=10_000)
    parser.add_argument("--rows", nargs="+", choices=list(ROWS), default=list(ROWS))
    args = parser.parse_args()
    for name in args.rows:
        print(json.dumps(row(name, args.runs, args.episodes)), flush=True)


if __name__ == "__main__":
    main()
