"""Learning curves of rows of docs/pgpe/helicopter.py (issue 42): ``python
docs/helicopter/curves.py OUT.png ROWS.jsonl [--rows NAME ...]`` plots each row's expected,
calm and gust cost (the training evaluations: mean over runs, shaded +-1 s.e.) against
episodes, one panel each."""

import argparse
import json

import numpy as np
from matplotlib.figure import Figure

from offer.experiment.stats import mean_se

START = {"curve": 2792, "curve_calm": 679}  # the baseline controller (docs/helicopter/README.md)


def main() -> None:
    """Read the rows asked for, draw the three panels, save the figure."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out")
    parser.add_argument("files", nargs="+")
    parser.add_argument("--rows", nargs="*", default=None)
    args = parser.parse_args()
    rows = [json.loads(line) for f in args.files for line in open(f) if line.strip()]
    rows = [r for r in rows if "curve_calm" in r and (args.rows is None or r["row"] in args.rows)]
    fig = Figure(figsize=(16, 5.5))
    panels = fig.subplots(1, 3)
    for key, ax, title in zip(
        ("curve", "curve_calm", "curve_gust"), panels, ("expected", "calm", "gust"), strict=True
    ):
        for r in rows:
            episodes = np.asarray(r["curve_episode"])
            mean, se = mean_se(np.asarray(r[key]))
            label = f"{r['row']} ({r['runs']} runs)"
            (line,) = ax.plot(episodes, mean, label=label)
            ax.fill_between(episodes, mean - se, mean + se, color=line.get_color(), alpha=0.15)
        if key in START:
            ax.axhline(START[key], color="grey", ls="--", lw=1)
        ax.set_yscale("log")
        ax.set(xlabel="episode", ylabel=f"{title} cost (training evaluations)", title=title)
    panels[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)


if __name__ == "__main__":
    main()
