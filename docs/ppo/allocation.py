"""Systematic against i.i.d. allocation of each PPO batch's z on cartpole-gust (docs/ppo/).

Four rows: OFFER-PPO and PPO with z ~ p (``pg``), each with ``allocation`` iid and systematic
(docs/design.md s.14), and two OFFER rows with a floor of 0.25 on each stratum's share of the
proposal (``q_min``; ``--floor`` runs these alone); RUNS runs (seed 0) of EPISODES episodes
(the task's budget, 10,000: 200 batches of 50, by default); every final policy evaluated with
100 episodes per stratum under common random numbers (``studies.helicopter.final_strata``).
One JSON line per row; ``--table`` prints the markdown table, each systematic row paired by run
with the iid row of its sampler and floor, each floor row with its row at the default q_min:

    python docs/ppo/allocation.py 48 > docs/ppo/allocation.jsonl
    python docs/ppo/allocation.py 48 --floor >> docs/ppo/allocation.jsonl  # if run apart
    python docs/ppo/allocation.py 48 --start >> docs/ppo/allocation.jsonl  # the start
    python docs/ppo/allocation.py --table docs/ppo/allocation.jsonl
"""

import json
import sys
import time

import jax
import numpy as np

import offer
from offer.core.config import Config
from offer.core.learner import trained_task, with_learner
from offer.experiment.stats import mean_se
from offer.studies.helicopter import final_strata
from offer.tasks.loading import load_task

TASK = "examples/cartpole_gust.py:make_task"
ROWS = [
    (algo, allocation, None) for algo in ("pg", "offer") for allocation in ("iid", "systematic")
]
ROWS += [("offer", allocation, 0.25) for allocation in ("iid", "systematic")]  # a floor on q


def row(algo: str, allocation: str, q_min: float | None, runs: int, episodes: int = 10_000) -> dict:
    """Train one row's runs and evaluate their final policies per stratum."""
    task = load_task(TASK)
    config = task.defaults.replace(algo=algo, learner="ppo", allocation=allocation)
    if q_min is not None:  # every stratum's share of the proposal at least q_min
        config = config.replace(q_min=q_min)
    config = config.replace(episodes=episodes, eval_every=min(episodes, config.eval_every))
    config = with_learner(config, ("algo", "learner", "allocation"), task.learner_defaults)
    start = time.perf_counter()
    curves = offer.train(task, config, runs=runs, seed=0)
    final = final_strata(trained_task(task, "ppo"), curves.final_state.theta, episodes=100)
    return {
        "algo": algo,
        "allocation": allocation,
        "q_min": config.q_min,
        "runs": runs,
        "expected": final.combined.tolist(),
        "calm": final.cost[:, 0].tolist(),
        "gust": final.cost[:, 1].tolist(),
        "q_gust_final": np.asarray(curves.q[:, -1, 0]).tolist(),
        "q_gust_range": [float(np.min(curves.q[..., 0])), float(np.max(curves.q[..., 0]))],
        "seconds": round(time.perf_counter() - start),
    }


def start_row(runs: int) -> dict:
    """The starting policy (the task's initial theta), evaluated as the rows are."""
    task = load_task(TASK)
    theta = jax.vmap(task.policy.init)(jax.random.split(jax.random.PRNGKey(0), runs))
    final = final_strata(task, theta, episodes=100)
    return {
        "algo": "start",
        "allocation": "",
        "runs": runs,
        "expected": final.combined.tolist(),
        "calm": final.cost[:, 0].tolist(),
        "gust": final.cost[:, 1].tolist(),
    }


def paired(r: dict, other: dict | None) -> str:
    """Row ``r`` minus ``other`` on expected penalty, paired by run (mean ± s.e., in s.e.)."""
    if other is None:
        return ""
    d = np.asarray(r["expected"]) - np.asarray(other["expected"])
    if not d.any():
        return "0 (identical runs)"
    m, s = mean_se(d)
    return f"{m:+,.1f} ± {s:,.1f} ({abs(m) / s:.1f} s.e.)"


def table(rows: list[dict]) -> str:
    """Mean ± s.e. over runs; systematic minus iid (same sampler and floor) and the floor minus
    the default q_min (same sampler and allocation), each paired by run."""
    lines = [
        "| sampler | allocation | q_min | expected penalty | calm | gust | q(gust) last "
        "| q(gust) range | systematic − iid | floor − default q_min |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    default = Config().q_min
    key = {(r["algo"], r["allocation"], r.get("q_min", default)): r for r in rows}
    for r in rows:
        q_min = r.get("q_min", default)
        cells = [mean_se(np.asarray(r[k])) for k in ("expected", "calm", "gust")]
        shown = [f"{m:,.1f} ± {s:,.1f}" for m, s in cells]
        vs_iid = (
            paired(r, key.get((r["algo"], "iid", q_min))) if r["allocation"] == "systematic" else ""
        )
        floorless = key.get((r["algo"], r["allocation"], default))
        vs_floor = paired(r, floorless) if q_min != default else ""
        q_last = f"{np.mean(r['q_gust_final']):.2f}" if "q_gust_final" in r else ""
        low, high = r.get("q_gust_range", ["", ""])
        span = f"{low:.3f}-{high:.3f}" if low != "" else ""
        floor = f"{q_min:g}" if r["allocation"] else ""  # blank for the start
        lines.append(
            f"| {r['algo']} | {r['allocation']} | {floor} | {' | '.join(shown)} | "
            f"{q_last} | {span} | {vs_iid} | {vs_floor} |"
        )
    return "\n".join(lines)


def main() -> None:
    """``RUNS [EPISODES] [--floor | --start]`` (one JSON line per row; ``--floor``: the floor's
    rows alone; ``--start``: the starting policy alone) or ``--table FILE``."""
    if sys.argv[1] == "--table":
        with open(sys.argv[2]) as f:
            print(table([json.loads(line) for line in f if line.strip()]))
        return
    floor, start = "--floor" in sys.argv, "--start" in sys.argv
    budget = [int(a) for a in sys.argv[1:] if not a.startswith("--")]
    if start:
        print(json.dumps(start_row(budget[0])), flush=True)
        return
    for algo, allocation, q_min in ROWS:
        if floor and q_min is None:
            continue
        print(json.dumps(row(algo, allocation, q_min, *budget)), flush=True)


if __name__ == "__main__":
    main()
