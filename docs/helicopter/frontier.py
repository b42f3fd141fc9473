"""The calm-gust frontier (issue 42): ``python docs/helicopter/frontier.py OUT.png ROWS.jsonl
...`` plots, for rows of docs/pgpe/helicopter.py, each row's calm cost (mean over runs, +-1
s.e.) against its gust crashes (the share of gust episodes that end early), evaluated at the
task's P(gust) = 0.01: the rows trained at other gust weights (``p_gust``) joined per
controller into a frontier, every other row a point."""

import json
import sys
from collections import defaultdict

import numpy as np
from matplotlib.figure import Figure

from offer.experiment.stats import mean_se

START_CALM = 679  # the baseline controller's calm cost (docs/helicopter/README.md)


def controller(row: dict) -> str:
    """The row's controller family: linear or residual."""
    return "residual network" if row["policy"].startswith("residual") else "linear"


def main(out: str, *files: str) -> None:
    """Read the rows, draw the frontier and the points, save the figure."""
    rows = [json.loads(line) for f in files for line in open(f) if line.strip()]
    rows = [r for r in rows if "algo" in r or r["row"] == "start"]
    fig = Figure(figsize=(9, 6))
    ax = fig.subplots()
    colors = {"linear": "tab:blue", "residual network": "tab:orange"}
    traces = defaultdict(list)
    for r in rows:
        calm, se = mean_se(np.asarray(r["calm"]))
        crash = float(np.mean(r["crashed_gust"]))
        if r["row"] == "start":
            ax.scatter(crash, calm, marker="*", s=160, color="black", label="the baseline")
            continue
        color = colors[controller(r)]
        if "p_gust" in r or r["algo"] == "offer":
            traces[(controller(r), r["algo"], r["row"].split("-pgust-")[0])].append(
                (r.get("p_gust", 0.01), crash, calm, se)
            )
        marker = "o" if r["algo"] == "offer" else ("s" if r["algo"] == "pg" else "^")
        ax.errorbar(crash, calm, yerr=se, fmt=marker, color=color, alpha=0.5, ms=5)
    for (name, _, base), points in traces.items():
        if len(points) < 2:
            continue
        points.sort()
        p, crash, calm, _ = map(np.asarray, zip(*points, strict=True))
        ax.plot(crash, calm, "-", color=colors[name], lw=2, label=f"{name}, OFFER ({base})")
        for pi, x, y in zip(p, crash, calm, strict=True):
            ax.annotate(f"{pi:g}", (x, y), fontsize=7, xytext=(4, 4), textcoords="offset points")
    ax.axhline(START_CALM, color="grey", ls="--", lw=1)
    ax.set(xlabel="gust crashes (share of gust episodes ended early)", ylabel="calm cost")
    ax.set_title(
        "trained at P(gust) shown (lines), evaluated at 0.01; o OFFER, s z ~ p, ^ others",
        fontsize=9,
    )
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)


if __name__ == "__main__":
    main(*sys.argv[1:])
