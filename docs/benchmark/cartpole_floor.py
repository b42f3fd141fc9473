"""A floor on OFFER's proposal (``q_min``) on cartpole-gust, beside the benchmark's best.

Under the paper's learner the benchmark's best method here is ``fixed-is`` (q(gust) fixed at
0.5), and OFFER is behind it: Alg. 5 drives the proposal's P(gust) towards 1 - q_min. Each row
trains RUNS runs (seed 0) of EPISODES episodes with the task's defaults and one sampler, then
evaluates every final policy with 100 episodes per stratum under common random numbers
(``studies.helicopter.final_strata``), so rows pair by run. One JSON line per row; ``--table``
prints the markdown table, every row minus ``fixed-is`` paired by run:

    python docs/benchmark/cartpole_floor.py 48 > docs/benchmark/cartpole-floor.jsonl
    python docs/benchmark/cartpole_floor.py --table docs/benchmark/cartpole-floor.jsonl
"""

import json
import sys
import time

import numpy as np

import offer
from offer.experiment.stats import mean_se
from offer.studies.helicopter import final_strata
from offer.tasks.loading import load_task

TASK = "examples/cartpole_gust.py:make_task"
BEST = "fixed-is"  # the benchmark's best on this task (docs/benchmark/report.md)
ROWS = {  # name: (algo, config changes)
    "fixed-is": ("fixed-is", {}),
    "oversample": ("oversample", {}),
    "pg": ("pg", {}),
    "offer": ("offer", {}),
    **{f"offer-q-min-{q:g}": ("offer", {"q_min": q}) for q in (0.05, 0.1, 0.25, 0.4)},
}


def row(name: str, runs: int, episodes: int = 10_000) -> dict:
    """Train one row's runs and evaluate their final policies per stratum."""
    algo, changes = ROWS[name]
    task = load_task(TASK)
    config = task.defaults.replace(algo=algo, episodes=episodes, **changes)
    config = config.replace(eval_every=min(episodes, config.eval_every))
    start = time.perf_counter()
    curves = offer.train(task, config, runs=runs, seed=0)
    final = final_strata(task, curves.final_state.theta, episodes=100)
    return {
        "row": name,
        "algo": algo,
        "q_min": config.q_min,
        "runs": runs,
        "episodes": episodes,
        "expected": final.combined.tolist(),
        "calm": final.cost[:, 0].tolist(),
        "gust": final.cost[:, 1].tolist(),
        "q_gust_final": np.asarray(curves.q[:, -1, 0]).tolist(),
        "seconds": round(time.perf_counter() - start),
    }


def table(rows: list[dict]) -> str:
    """Mean ± s.e. over runs, and each row minus ``BEST``'s, paired by run."""
    best = next(r for r in rows if r["row"] == BEST)
    lines = [
        f"| row | q_min | expected penalty | calm | gust | q(gust) last | minus {BEST}, paired |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        shown = [
            f"{m:,.1f} ± {s:,.1f}"
            for m, s in (mean_se(np.asarray(r[k])) for k in ("expected", "calm", "gust"))
        ]
        diff = ""
        if r is not best:
            m, s = mean_se(np.asarray(r["expected"]) - np.asarray(best["expected"]))
            diff = f"{m:+,.1f} ± {s:,.1f} ({abs(m) / s:.1f} s.e.)"
        lines.append(
            f"| {r['row']} | {r['q_min']:g} | {' | '.join(shown)} | "
            f"{np.mean(r['q_gust_final']):.2f} | {diff} |"
        )
    return "\n".join(lines)


def main() -> None:
    """``RUNS [EPISODES] [ROW ...]`` (one JSON line per row, every row by default) or
    ``--table FILE``."""
    if sys.argv[1] == "--table":
        with open(sys.argv[2]) as f:
            print(table([json.loads(line) for line in f if line.strip()]))
        return
    numbers = [int(a) for a in sys.argv[1:] if a.isdigit()]
    names = [a for a in sys.argv[1:] if not a.isdigit()] or list(ROWS)
    unknown = sorted(set(names) - set(ROWS))
    if unknown:
        sys.exit(f"unknown row(s) {', '.join(unknown)}; the rows are {', '.join(ROWS)}")
    for name in names:
        print(json.dumps(row(name, *numbers)), flush=True)


if __name__ == "__main__":
    main()
