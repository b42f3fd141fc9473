"""PGPE and PPO on ``helicopter-gust`` under several samplers (docs/pgpe/, docs/ppo/).

Each row trains RUNS runs (seed 0) for EPISODES episodes per run: EPISODES / (the learner's
episodes per iteration: 2 x pairs for PGPE, the batch for PPO) iterations, then evaluates every
run's final policy (PGPE's mean, PPO's with its learned std) with 100 episodes per stratum
(``studies.helicopter.final_strata``) and prints one JSON line per row with the fields of
docs/helicopter/levers.py; ``--table`` prints the markdown table of saved rows (the row
``start`` is the baseline controller, evaluated the same way). A row named ``...-pgust-P``
trains at a true P(gust) of P and is evaluated at the task's 0.01 (docs/helicopter/frontier.py):

    python docs/pgpe/helicopter.py [RUNS [EPISODES]] [--rows NAME ...] > docs/pgpe/helicopter.jsonl
    python docs/pgpe/helicopter.py --table docs/pgpe/helicopter.jsonl
"""

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import jax
import numpy as np

import offer
from offer.core.learner import episodes_per_iteration, trained_task
from offer.experiment.stats import mean_se
from offer.studies.helicopter import final_strata
from offer.tasks.mlp import with_residual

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
    "pgpe-offer-sigma-0.003-lr-0.0002": ("offer", {**PGPE, "adam_lr": 2e-4, "pgpe_sigma": 0.003}),
    "pgpe-offer-sigma-0.03-lr-0.0002": ("offer", {**PGPE, "adam_lr": 2e-4, "pgpe_sigma": 0.03}),
    "pgpe-pg-sigma-0.003-lr-0.0002": ("pg", {**PGPE, "adam_lr": 2e-4, "pgpe_sigma": 0.003}),
    "pgpe-offer-sigma-0.001-lr-0.0002": ("offer", {**PGPE, "adam_lr": 2e-4, "pgpe_sigma": 0.001}),
    "pgpe-pg-sigma-0.001-lr-0.0002": ("pg", {**PGPE, "adam_lr": 2e-4, "pgpe_sigma": 0.001}),
    "pgpe-offer-pairs-25-lr-0.0002": ("offer", {**PGPE, "adam_lr": 2e-4, "batch_size": 25}),
    "pgpe-offer-pairs-100-lr-0.0002": ("offer", {**PGPE, "adam_lr": 2e-4, "batch_size": 100}),
    "pgpe-offer-sigma-adapted-lr-0.0002": (
        "offer",
        {**PGPE, "adam_lr": 2e-4, "pgpe_sigma_lr": 0.01},
    ),
    "pgpe-offer-newton-alpha-0.1": ("offer", {**PGPE, "primary": "newton", "alpha": 0.1}),
    "pgpe-pg-residual-lr-0.0002": ("pg", {**PGPE, "adam_lr": 2e-4, "policy": "residual"}),
    "pgpe-offer-residual-lr-0.0002": ("offer", {**PGPE, "adam_lr": 2e-4, "policy": "residual"}),
}
SAMPLERS_OF_ROWS = {  # a row's sampler: (algo, its levers)
    "pg": ("pg", {}),
    "offer": ("offer", {}),
    "offer-defensive-trust": ("offer", {"defensive": 0.1, "trust_ratio": 3.0}),
    "fixed-is-0.5": ("fixed-is", {"fixed_q": "gust=0.5"}),
}
ROWS |= {  # the residual network's levers (issue 42): widths x sigma x sampler, Adam 2e-4
    f"pgpe-{sampler}-residual-{w}-sigma-{sigma:g}": (
        algo,
        {**PGPE, "adam_lr": 2e-4, "pgpe_sigma": sigma, "policy": f"residual-{w}", **levers},
    )
    for w in (32, 64, 128)
    for sigma in (0.0005, 0.001, 0.002, 0.004)
    for sampler, (algo, levers) in SAMPLERS_OF_ROWS.items()
}
PPO = {"learner": "ppo", "batch_size": 50}  # PureJaxRL's settings but the step (s.13)
ROWS |= {
    "ppo-pg-lr-3e-06": ("pg", {**PPO, "adam_lr": 3e-6}),
    "ppo-offer-lr-3e-06": ("offer", {**PPO, "adam_lr": 3e-6}),
    "ppo-pg-lr-0.0003": ("pg", {**PPO, "adam_lr": 3e-4}),
    "ppo-offer-lr-0.0003": ("offer", {**PPO, "adam_lr": 3e-4}),
    "ppo-pg-lr-3e-05": ("pg", {**PPO, "adam_lr": 3e-5}),
    "ppo-offer-lr-3e-05": ("offer", {**PPO, "adam_lr": 3e-5}),
    "ppo-pg-residual-lr-3e-06": ("pg", {**PPO, "adam_lr": 3e-6, "policy": "residual"}),
    "ppo-offer-residual-lr-3e-06": ("offer", {**PPO, "adam_lr": 3e-6, "policy": "residual"}),
}
ROWS |= {  # PPO with the 64x64 network (issue 42): the step x the action noise's initial std
    f"ppo-{algo}-residual-64-lr-{lr:g}-std-{std:g}": (
        algo,
        {**PPO, "adam_lr": lr, "policy": f"residual-64-std-{std:g}"},
    )
    for algo in ("pg", "offer")
    for lr in (3e-7, 3e-6)
    for std in (0.002, 0.02)
}
FRONTIER = (0.0025, 0.005, 0.02, 0.04)  # true P(gust) to train at; every row is evaluated at 0.01
ROWS |= {  # the calm-gust frontier (issue 42): OFFER trained at another gust weight
    f"{name}-pgust-{p:g}": (ROWS[name][0], {**ROWS[name][1], "p_gust": p})
    for name in ("pgpe-offer-sigma-0.001-lr-0.0002", "pgpe-offer-residual-64-sigma-0.001")
    for p in FRONTIER
}
POLICIES = {  # "residual" is 32x32, as its rows were measured; "residual-W" is W x W
    "linear": lambda t: t,
    "residual": lambda t: with_residual(t, (32, 32)),
    **{f"residual-{w}": lambda t, w=w: with_residual(t, (w, w)) for w in (32, 64, 128)},
    **{  # PPO's Gaussian starts its learned std at the task's sigma, 0.02: or at a smaller one
        f"residual-64-std-{std:g}": lambda t, std=std: with_residual(with_sigma(t, std), (64, 64))
        for std in (0.002, 0.02)
    },
}


def with_sigma(task: offer.Task, sigma: float) -> offer.Task:
    """The task with its linear Gaussian controller's sigma (PPO's initial std) set to ``sigma``."""
    return replace(task, policy=replace(task.policy, sigma=sigma))


START = 2792  # the baseline controller's expected cost (docs/helicopter/README.md)


def row(name: str, runs: int, episodes: int, episodes_per_stratum: int = 100) -> dict:
    """Train and evaluate one row."""
    algo, changes = ROWS[name]
    changes = dict(changes)
    policy = changes.pop("policy", "linear")
    p_gust = changes.pop("p_gust", None)
    task = POLICIES[policy](offer.make("helicopter-gust"))
    config = task.defaults.replace(algo=algo, **changes)
    per = episodes_per_iteration(config)
    iterations = episodes // per
    config = config.replace(episodes=iterations, eval_every=max(1, iterations // 10))
    start = time.perf_counter()
    trained_on = task if p_gust is None else task.with_p(gust=p_gust)
    curves = offer.train(trained_on, config, runs=runs, seed=0)
    trained = trained_task(task, config.learner)  # PPO's policy has its learned std
    final = final_strata(trained, curves.final_state.theta, episodes=episodes_per_stratum)
    ess = curves.ess_fraction[:, 1:]
    learned_std = {}
    if config.learner == "ppo":  # the learned std's mean over the controls, per run
        std = np.exp(np.asarray(curves.final_state.theta["log_std"]))
        learned_std = {"std_final": std.reshape(runs, -1).mean(axis=1).tolist()}
    return {
        "row": name,
        "algo": algo,
        **changes,
        **({} if p_gust is None else {"p_gust": p_gust}),
        "policy": policy,
        "runs": runs,
        "episodes": episodes,
        "expected": final.combined.tolist(),
        "calm": final.cost[:, 0].tolist(),
        "gust": final.cost[:, 1].tolist(),
        "crashed_calm": final.crashed[:, 0].tolist(),
        "crashed_gust": final.crashed[:, 1].tolist(),
        "above_2x_start": int(np.sum(final.combined > 2 * START)),
        "curve": np.asarray(curves.penalty).tolist(),
        "curve_calm": np.asarray(curves.penalty_strata[..., 0]).tolist(),
        "curve_gust": np.asarray(curves.penalty_strata[..., 1]).tolist(),
        "curve_episode": (np.asarray(curves.episode) * per).tolist(),
        "ess_final": ess[:, -1].tolist(),
        "ess_lowest": np.min(ess, axis=1).tolist(),
        "max_w": float(np.max(curves.max_w[:, 1:])),
        **learned_std,
        "seconds": round(time.perf_counter() - start),
    }


STARTS = {  # a start row: (policy, learner); PPO's evaluates the start with its initial std
    "start": ("linear", "paper"),
    **{
        f"start-ppo-residual-64-std-{s:g}": (f"residual-64-std-{s:g}", "ppo") for s in (0.002, 0.02)
    },
}


def start_row(runs: int, name: str = "start", episodes_per_stratum: int = 100) -> dict:
    """The baseline controller (the policy's initial theta), evaluated as the rows are."""
    policy, learner = STARTS[name]
    task = trained_task(POLICIES[policy](offer.make("helicopter-gust")), learner)
    theta = jax.vmap(task.policy.init)(jax.random.split(jax.random.PRNGKey(0), runs))
    final = final_strata(task, theta, episodes=episodes_per_stratum)
    return {
        "row": name,
        "runs": runs,
        "expected": final.combined.tolist(),
        "calm": final.cost[:, 0].tolist(),
        "gust": final.cost[:, 1].tolist(),
        "crashed_calm": final.crashed[:, 0].tolist(),
        "crashed_gust": final.crashed[:, 1].tolist(),
    }


SAMPLERS = ("offer-defensive-trust-", "fixed-is-0.5-", "offer-")


def pg_partner(name: str) -> str:
    """The row with the same learner and levers and z ~ p (the sampler's own levers dropped)."""
    learner, _, rest = name.partition("-")
    for prefix in SAMPLERS:
        if rest.startswith(prefix):
            return f"{learner}-pg-" + rest.removeprefix(prefix)
    return ""


def table(rows: list[dict]) -> str:
    """The markdown table: mean ± s.e. over runs, and each other sampler's row against the row
    of z ~ p with the same levers, paired by seed (negative: better than z ~ p)."""
    by_name = {r["row"]: r for r in rows}
    lines = [
        "| row | expected cost | calm | gust | crashed in gusts | in calm | ESS/n last | "
        "minus the same learner's pg row, paired: expected, gust crashes |",
        "|---|---|---|---|---|---|---|---|",
    ]

    def cell(x: list[float], digits: int = 0) -> str:
        mean, se = mean_se(np.asarray(x))
        return f"{mean:,.{digits}f} ± {se:,.{digits}f}"

    for r in rows:
        partner = by_name.get(pg_partner(r["row"]))
        paired = ""
        if partner is not None and r.get("algo") not in (None, "pg"):
            cost = np.asarray(r["expected"]) - np.asarray(partner["expected"])
            crash = np.asarray(r["crashed_gust"]) - np.asarray(partner["crashed_gust"])
            (dc, sc), (dk, sk) = mean_se(cost), mean_se(crash)
            paired = f"{dc:+,.0f} ± {sc:,.0f}, {dk:+.1%} ± {sk:.1%}"
        ess = f"{np.median(r['ess_final']):.2f}" if "ess_final" in r else ""
        lines.append(
            f"| {r['row']} | {cell(r['expected'])} | {cell(r['calm'])} | {cell(r['gust'])} | "
            f"{np.mean(r['crashed_gust']):.1%} | {np.mean(r['crashed_calm']):.1%} | {ess} | "
            f"{paired} |"
        )
    return "\n".join(lines)


def main() -> None:
    """Train and evaluate the rows asked for (all by default), one JSON line each; or print
    the table of saved rows (``--table FILE``)."""
    if sys.argv[1:2] == ["--table"]:
        lines = [line for f in sys.argv[2:] for line in Path(f).read_text().splitlines()]
        print(table([json.loads(line) for line in lines if line.strip()]))
        return
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="?", type=int, default=8)
    parser.add_argument("episodes", nargs="?", type=int, default=10_000)
    parser.add_argument("--rows", nargs="+", choices=[*STARTS, *ROWS], default=list(ROWS))
    args = parser.parse_args()
    for name in args.rows:
        if name in STARTS:
            print(json.dumps(start_row(args.runs, name)), flush=True)
            continue
        print(json.dumps(row(name, args.runs, args.episodes)), flush=True)


if __name__ == "__main__":
    main()
