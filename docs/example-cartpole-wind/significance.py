"""How much of each method's expected penalty on the wind example comes from the strong winds.

Reads the benchmark's per-run table (``offer benchmark`` writes ``runs.csv``, with every run's
final penalty per stratum) and prints, per method, the expected penalty under p and the part of
it from the strata beyond 2 std (the cells of w with |midpoint| > 2, whose edges are at +-2),
p-weighted: sum over those strata of p(stratum) x J(stratum), mean over runs.

    python docs/example-cartpole-wind/significance.py docs/benchmark/runs.csv
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
TASK = "cartpole-wind"


def main(path: str) -> None:
    """Print the table for the runs of ``TASK`` in the runs.csv at ``path``."""
    sys.path.insert(0, str(ROOT / "examples"))
    from cartpole_wind import make_task

    envvars = make_task().envvars
    p, mids = envvars.stratum_p(), envvars.strata()[:, 0]
    names = envvars.stratum_names()
    tail = np.abs(mids) > 2.0
    rows: dict[str, list[np.ndarray]] = {}
    with open(path) as f:
        for r in csv.DictReader(f):
            if r["task"] == TASK:
                rows.setdefault(r["method"], []).append(
                    np.array([float(r[f"penalty_{s}"]) for s in names])
                )
    print(f"P(|w| > 2) = {p[tail].sum():.4f}\n")
    print("| method | runs | expected penalty | from |w| > 2 std | share |")
    print("|---|---:|---:|---:|---:|")
    for method, runs in rows.items():
        j = np.stack(runs)  # (runs, strata)
        total, strong = j @ p, j[:, tail] @ p[tail]
        se = total.std(ddof=1) / np.sqrt(len(total)) if len(total) > 1 else float("nan")
        print(
            f"| {method} | {len(total)} | {total.mean():.1f} ± {se:.1f} | {strong.mean():.1f} | "
            f"{strong.sum() / total.sum():.0%} |"
        )


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else str(ROOT / "docs" / "benchmark" / "runs.csv"))
