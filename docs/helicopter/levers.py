"""The robust levers on ``helicopter-gust`` (docs/design.md s.11), each on and off, OFFER and PG.

Trains RUNS runs x EPISODES episodes per row (seed 0), then evaluates every run's final policy
with 100 episodes per stratum (``studies.helicopter.final_strata``) and prints one JSON line per
row: ``python docs/helicopter/levers.py [RUNS [EPISODES]] [--rows NAME ...] > levers.jsonl``;
``--table FILE ...`` prints the markdown table of saved rows (docs/helicopter/README.md), each
OFFER row paired by seed with the PG row of the same levers and step size.
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

import offer
from offer.experiment.stats import mean_se
from offer.studies.helicopter import final_strata
from offer.tasks.mlp import with_residual, with_squashed

BOUND = {"trust_ratio": 3.0}
BOTH = {"defensive": 0.1, **BOUND}
ROWS = {  # name: (algo, config changes, policy)
    "offer": ("offer", {}, "linear"),
    "pg": ("pg", {}, "linear"),
    "offer-defensive": ("offer", {"defensive": 0.1}, "linear"),
    "offer-trust": ("offer", BOUND, "linear"),
    "pg-trust": ("pg", BOUND, "linear"),
    "offer-defensive-trust": ("offer", BOTH, "linear"),
    "offer-defensive-trust-squashed": ("offer", BOTH, "squashed"),
    "pg-trust-squashed": ("pg", BOUND, "squashed"),
    "offer-defensive-trust-residual": ("offer", BOTH, "residual"),
    "pg-trust-residual": ("pg", BOUND, "residual"),
    "offer-defensive-trust-alpha-0.01": ("offer", {**BOTH, "alpha": 0.01}, "linear"),
    "pg-trust-alpha-0.01": ("pg", {**BOUND, "alpha": 0.01}, "linear"),
    "offer-defensive-trust-residual-alpha-0.01": ("offer", {**BOTH, "alpha": 0.01}, "residual"),
    "pg-trust-residual-alpha-0.01": ("pg", {**BOUND, "alpha": 0.01}, "residual"),
}
POLICIES = {  # the residual's rows were measured at 32x32 (helicopter-gust's own is 64x64)
    "linear": lambda t: t,
    "squashed": with_squashed,
    "residual": lambda t: with_residual(t, (32, 32)),
}
START = 2792  # the baseline controller's expected cost (docs/helicopter/README.md)


def row(name: str, runs: int, episodes: int, episodes_per_stratum: int = 100) -> dict:
    """Train and evaluate one row."""
    algo, changes, policy = ROWS[name]
    task = POLICIES[policy](offer.make("helicopter-gust"))
    config = task.defaults.replace(
        eval_every=min(1000, episodes), episodes=episodes, algo=algo, **changes
    )
    start = time.perf_counter()
    curves = offer.train(task, config, runs=runs, seed=0)
    final = final_strata(task, curves.final_state.theta, episodes=episodes_per_stratum)
    ess = curves.ess_fraction[:, 1:]
    return {
        "row": name,
        "algo": algo,
        **changes,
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
        "curve_episode": np.asarray(curves.episode).tolist(),
        "ess_final": ess[:, -1].tolist(),
        "ess_lowest": np.min(ess, axis=1).tolist(),
        "max_w": float(np.max(curves.max_w[:, 1:])),
        "seconds": round(time.perf_counter() - start),
    }


def pg_partner(name: str) -> str:
    """The PG row with an OFFER row's levers and policy (the defensive mixture is OFFER's)."""
    return "pg" + name.replace("offer-defensive", "offer", 1).removeprefix("offer")


def in_se(difference: float, se: float) -> str:
    """A paired difference in standard errors; in words where the s.e. is 0 or unknown."""
    if np.isnan(se):
        return "one run, no s.e."
    if se <= 1e-9 * abs(difference) or se == 0:  # no spread beyond rounding
        return "the same in every pair, no s.e." if difference == 0 else "constant, no s.e."
    return f"{difference / se:.1f} s.e."


def table(rows: list[dict]) -> str:
    """The markdown table of saved rows: mean ± s.e. over runs, medians of the weights'
    ESS / n, and PG minus OFFER paired by seed (in s.e. of the difference)."""
    by_name = {r["row"]: r for r in rows}
    lines = [
        "| row | expected cost | median | calm | gust | crashed in gusts | in calm | "
        "runs > 2x start | ESS/n last | lowest | max w | PG - OFFER: expected, crashes |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]

    def cell(x: list[float]) -> str:
        mean, se = mean_se(np.asarray(x))
        return f"{mean:,.0f} ± {se:,.0f}"

    for r in rows:
        paired = ""
        partner = by_name.get(pg_partner(r["row"])) if r["algo"] == "offer" else None
        if partner is not None:
            cost = np.asarray(partner["expected"]) - np.asarray(r["expected"])
            crash = np.asarray(partner["crashed_gust"]) - np.asarray(r["crashed_gust"])
            (dc, sc), (dk, sk) = mean_se(cost), mean_se(crash)
            paired = f"{dc:,.0f} ± {sc:,.0f} ({in_se(dc, sc)}), {dk:.1%} ({in_se(dk, sk)})"
        lines.append(
            f"| {r['row']} | {cell(r['expected'])} | {np.median(r['expected']):,.0f} | "
            f"{cell(r['calm'])} | {cell(r['gust'])} | {np.mean(r['crashed_gust']):.1%} | "
            f"{np.mean(r['crashed_calm']):.1%} | {r['above_2x_start']} | "
            f"{np.median(r['ess_final']):.3g} | {np.median(r['ess_lowest']):.3g} | "
            f"{r['max_w']:,.0f} | {paired} |"
        )
    return "\n".join(lines)


def main() -> None:
    """Train and evaluate the rows asked for (all by default), print each as a JSON line; or
    print the table of saved rows."""
    if sys.argv[1:2] == ["--table"]:
        lines = [line for f in sys.argv[2:] for line in Path(f).read_text().splitlines()]
        print(table([json.loads(line) for line in lines if line.strip()]))
        return
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="?", type=int, default=16)
    parser.add_argument("episodes", nargs="?", type=int, default=10_000)
    parser.add_argument("--rows", nargs="+", choices=list(ROWS), default=list(ROWS))
    args = parser.parse_args()
    for name in args.rows:
        print(json.dumps(row(name, args.runs, args.episodes)), flush=True)


if __name__ == "__main__":
    main()
