"""The calm-gust frontier (issue 42): ``python docs/helicopter/frontier.py OUT.png ROWS.jsonl
...`` plots, for rows of docs/pgpe/helicopter.py, each row's calm cost (mean over runs, +-1
s.e.) against its gust crashes (the share of gust episodes that end early), all evaluated at
the task's P(gust) = 0.01: OFFER's rows trained at other gust weights (``p_gust``) joined per
controller into a frontier, every row a point."""

import json
import sys
from collections import defaultdict

import numpy as np
from matplotlib.figure import Figure

from offer.experiment.stats import mean_se

START_CALM = 679  # the baseline controller's calm cost (docs/helicopter/README.md)
TRUE_P = 0.01  # the task's P(gust): a row without p_gust was trained at it


def controller(row: dict) -> str:
    """The row's controller: linear or residual network."""
    return "residual network" if row["policy"].startswith("residual") else "linear"


def frontiers(rows: list[dict]) -> dict[tuple[str, str], list[tuple[float, float, float]]]:
    """Per frontier, (controller, the row name without its ``-pgust-`` part), of OFFER's rows
    with two points at least: (trained P(gust), gust crashes, calm cost) sorted by P(gust)."""
    traces = defaultdict(list)
    for r in rows:
        if r.get("algo") == "offer":
            point = (r.get("p_gust", TRUE_P), float(np.mean(r["crashed_gust"])))
            key = (controller(r), r["row"].split("-pgust-")[0])
            traces[key].append((*point, float(np.mean(r["calm"]))))
    return {key: sorted(t) for key, t in traces.items() if len(t) > 1}


def main(out: str, *files: str) -> None:
    """Read the rows, draw the frontiers and the points, save the figure."""
    rows = [json.loads(line) for f in files for line in open(f) if line.strip()]
    fig = Figure(figsize=(9, 6))
    ax = fig.subplots()
    colors = {"linear": "tab:blue", "residual network": "tab:orange"}
    for r in rows:
        calm, se = mean_se(np.asarray(r["calm"]))
        crash = float(np.mean(r["crashed_gust"]))
        if "algo" not in r:  # the start
            ax.scatter(crash, calm, marker="*", s=160, color="black", label="the baseline")
            continue
        marker = {"offer": "o", "pg": "s"}.get(r["algo"], "^")
        ax.errorbar(crash, calm, yerr=se, fmt=marker, color=colors[controller(r)], alpha=0.5)
    for (kind, name), points in frontiers(rows).items():
        p, crash, calm = map(np.asarray, zip(*points, strict=True))
        ax.plot(crash, calm, "-", color=colors[kind], lw=2, label=f"OFFER, {name}")
        for pi, x, y in zip(p, crash, calm, strict=True):
            ax.annotate(f"{pi:g}", (x, y), fontsize=7, xytext=(4, 4), textcoords="offset points")
    ax.axhline(START_CALM, color="grey", ls="--", lw=1)
    ax.set(xlabel="gust crashes (share of gust episodes ended early)", ylabel="calm cost")
    ax.set_title(
        "lines: OFFER trained at the P(gust) shown, evaluated at 0.01; "
        "o OFFER, s z ~ p, ^ other samplers (blue linear, orange residual network)",
        fontsize=8,
    )
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=110)


if __name__ == "__main__":
    main(*sys.argv[1:])
