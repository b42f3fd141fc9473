"""Systematic against i.i.d. allocation of each PPO batch's z on cartpole-gust (docs/ppo/).

Four rows: OFFER-PPO and PPO with z ~ p (``pg``), each with ``allocation`` iid and systematic
(docs/design.md s.14), RUNS runs (seed 0) of EPISODES episodes (the task's budget, 10,000: 200
batches of 50, by default); every final policy evaluated with 100 episodes per stratum under
common random numbers (``studies.helicopter.final_strata``). One JSON line per row;
``--table`` prints the markdown table, each systematic row paired by run with the iid row of
its sampler:

    python docs/ppo/allocation.py 48 > docs/ppo/allocation.jsonl
    python docs/ppo/allocation.py --table docs/ppo/allocation.jsonl
"""

import json
import sys
import time

import numpy as np

import offer
from offer.core.learner import trained_task, with_learner
from offer.experiment.stats import mean_se
from offer.studies.helicopter import final_strata
from offer.tasks.loading import load_task

TASK = "examples/cartpole_gust.py:make_task"
ROWS = [(algo, allocation) for algo in ("pg", "offer") for allocation in ("iid", "systematic")]


def row(algo: str, allocation: str, runs: int, episodes: int = 10_000) -> dict:
    """Train one row's runs and evaluate their final policies per stratum."""
    task = load_task(TASK)
    config = task.defaults.replace(algo=algo, learner="ppo", allocation=allocation)
    config = config.replace(episodes=episodes, eval_every=min(episodes, config.eval_every))
    config = with_learner(config, ("algo", "learner", "allocation"), task.learner_defaults)
    start = time.perf_counter()
    curves = offer.train(task, config, runs=runs, seed=0)
    final = final_strata(trained_task(task, "ppo"), curves.final_state.theta, episodes=100)
    return {
        "algo": algo,
        "allocation": allocation,
        "runs": runs,
        "expected": final.combined.tolist(),
        "calm": final.cost[:, 0].tolist(),
        "gust": final.cost[:, 1].tolist(),
        "q_gust_final": np.asarray(curves.q[:, -1, 0]).tolist(),
        "seconds": round(time.perf_counter() - start),
    }


def table(rows: list[dict]) -> str:
    """Mean ± s.e. over runs; systematic minus iid of the same sampler, paired by run."""
    lines = [
        "| sampler | allocation | expected penalty | calm | gust | q(gust) last "
        "| systematic − iid, paired |",
        "|---|---|---|---|---|---|---|",
    ]
    iid = {r["algo"]: np.asarray(r["expected"]) for r in rows if r["allocation"] == "iid"}
    for r in rows:
        cells = [mean_se(np.asarray(r[k])) for k in ("expected", "calm", "gust")]
        shown = [f"{m:,.1f} ± {s:,.1f}" for m, s in cells]
        paired = ""
        if r["allocation"] == "systematic" and r["algo"] in iid:
            d = np.asarray(r["expected"]) - iid[r["algo"]]
            m, s = mean_se(d)
            paired = f"{m:+,.1f} ± {s:,.1f} ({abs(m) / s:.1f} s.e.)"
        q = float(np.mean(r["q_gust_final"]))
        lines.append(
            f"| {r['algo']} | {r['allocation']} | {' | '.join(shown)} | {q:.2f} | {paired} |"
        )
    return "\n".join(lines)


def main() -> None:
    """``RUNS [EPISODES]`` (one JSON line per row) or ``--table FILE``."""
    if sys.argv[1] == "--table":
        with open(sys.argv[2]) as f:
            print(table([json.loads(line) for line in f if line.strip()]))
        return
    budget = [int(a) for a in sys.argv[1:3]]
    for algo, allocation in ROWS:
        print(json.dumps(row(algo, allocation, *budget)), flush=True)


if __name__ == "__main__":
    main()
