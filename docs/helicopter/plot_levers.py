"""Learning curves of the levers' rows: ``python docs/helicopter/plot_levers.py levers.jsonl
levers.png`` plots each row's mean expected cost over runs (the training evaluations, 10
episodes per stratum; shaded: +-1 s.e.) against episodes, next to its final per-run costs."""

import json
import sys

import numpy as np
from matplotlib.figure import Figure

from offer.experiment.stats import mean_se

START = 2792  # the baseline controller's expected cost


def main(rows_file: str, out: str) -> None:
    """Read the rows, draw both panels, save the figure."""
    rows = [json.loads(line) for line in open(rows_file) if line.strip()]
    fig = Figure(figsize=(14, 7))
    curves, finals = fig.subplots(1, 2, gridspec_kw={"width_ratios": [3, 2]})
    for i, row in enumerate(rows):
        episodes = np.asarray(row["curve_episode"])
        mean, se = mean_se(np.asarray(row["curve"]))
        (line,) = curves.plot(episodes, mean, label=row["row"])
        curves.fill_between(episodes, mean - se, mean + se, color=line.get_color(), alpha=0.15)
        x = np.asarray(row["expected"])
        finals.scatter(np.full(x.size, i), x, s=10, color=line.get_color())
    for ax in (curves, finals):
        ax.axhline(START, color="grey", ls="--", lw=1)
        ax.set_yscale("log")
    curves.set(xlabel="episode", ylabel="expected cost (training evaluations)")
    curves.set_title("mean over runs (dashed: the baseline controller)")
    curves.legend(fontsize=7)
    finals.set_xticks(range(len(rows)), [r["row"] for r in rows], rotation=60, ha="right")
    finals.set(ylabel="final cost per run (100 episodes per stratum)")
    fig.tight_layout()
    fig.savefig(out, dpi=110)


if __name__ == "__main__":
    main(*sys.argv[1:3])
