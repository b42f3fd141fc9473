"""``offer compare DIR...``: one table, CSV and figure over results directories or sweeps.

Each DIR is a sweep (``sweep.json``: its finished cells, with their parameters) or any results
directory that ``offer run`` wrote. One row per cell and algorithm: the final combined and
per-stratum penalties (mean ± s.e. over runs, from ``summary.json``), the learned proposal,
environment steps per run and wall time, sorted by final penalty within each task.
"""

from __future__ import annotations

import csv
import json
import math
import re
from pathlib import Path
from typing import Any

from offer.errors import InputError
from offer.experiment.results import load_results
from offer.experiment.stats import fmt
from offer.experiment.sweep.local import INDEX

CSV_NAME, TABLE_NAME, FIGURE_NAME = "compare.csv", "compare.md", "compare.png"
BEST_CURVES = 3  # curves of the best cells per task in the figure


class CompareError(InputError):
    """A directory that holds neither results nor a sweep."""


def _cells(directory: Path) -> list[tuple[Path, dict[str, Any]]]:
    """(results directory, its parameters) for a sweep's finished cells or one results dir."""
    if (directory / INDEX).is_file():
        try:
            index = json.loads((directory / INDEX).read_text())
        except ValueError as err:
            raise CompareError(f"{directory / INDEX} is not valid JSON: {err}") from None
        return [
            (directory / name, dict(record.get("params", {}), seed=record.get("seed")))
            for name, record in index["cells"].items()
            if record.get("status") == "done"
        ]
    if (directory / "summary.json").is_file() and (directory / "config.json").is_file():
        config = json.loads((directory / "config.json").read_text())
        return [(directory, {"seed": config.get("seed")})]
    raise CompareError(f"{directory} holds neither results (summary.json) nor a sweep ({INDEX})")


def rows_of(directories: list[str | Path]) -> list[dict[str, Any]]:
    """Every (cell, algorithm) row, sorted by task then final combined penalty."""
    rows = []
    for directory in map(Path, directories):
        for cell, params in _cells(directory):
            config = json.loads((cell / "config.json").read_text())
            summary = json.loads((cell / "summary.json").read_text())
            for algo, s in summary.items():
                row: dict[str, Any] = {
                    "task": config["task"],
                    "cell": cell.name,
                    "path": str(cell),
                    "algo": algo,
                    "runs": s["runs"],
                    "params": {k: v for k, v in params.items() if k != "seed"},
                    "seed": params.get("seed"),
                    "episodes": s["episodes"],  # below the config's: a stopped run
                    "episodes_planned": max(c["episodes"] for c in config["configs"]),
                    "env_steps": s["env_steps"]["mean"],
                    "wall_s": config.get("wall_time_s", {}).get(algo, math.nan),
                }
                for key, value in s.items():
                    if key.startswith(("penalty", "q_")):
                        row[f"{key}_mean"], row[f"{key}_se"] = value["mean"], value["se"]
                    if key.startswith("penalty"):  # results from before medians have none
                        row[f"{key}_median"] = value.get("median", math.nan)
                rows.append(row)
    return sorted(rows, key=lambda r: (r["task"], r["penalty_mean"]))


def _short(cell: str, task: str) -> str:
    """A cell's name without its task (the figure's titles name it)."""
    prefix = re.sub(r"[^\w.-]+", "_", task) + "--"
    return cell[len(prefix) :] if cell.startswith(prefix) else cell


def _penalty(r: dict[str, Any], key: str) -> str:
    """A final penalty over runs: mean ± s.e. and, where known, the median."""
    text, median = fmt(r[f"{key}_mean"], r[f"{key}_se"]), r.get(f"{key}_median", math.nan)
    return text if math.isnan(median) else f"{text} (median {median:,.4g})"


def table(rows: list[dict[str, Any]]) -> str:
    """The rows as markdown, one table per task."""
    lines: list[str] = []
    for task in dict.fromkeys(r["task"] for r in rows):
        mine = [r for r in rows if r["task"] == task]
        strata = [
            k[8:-5]
            for k in mine[0]
            if k.startswith("penalty_") and k.endswith("_mean") and k != "penalty_mean"
        ]
        qs = [k[:-5] for k in mine[0] if k.startswith("q_") and k.endswith("_mean")]
        head = ["cell", "algo", "penalty", *strata, *qs, "episodes", "env steps / run", "wall s"]
        lines += [f"## {task}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for r in mine:
            cells = [r["cell"], r["algo"], _penalty(r, "penalty")]
            cells += [_penalty(r, f"penalty_{s}") for s in strata]
            cells += [f"{r[f'{q}_mean']:.3g}" for q in qs]
            done = f"{r['episodes']:,}"
            if r["episodes"] < r["episodes_planned"]:
                done += f" of {r['episodes_planned']:,} (stopped)"
            cells += [done, f"{r['env_steps']:,.0f}", f"{r['wall_s']:.1f}"]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def write_csv(rows: list[dict[str, Any]], path: Path) -> None:
    """The rows as CSV, each parameter a column of its own."""
    params = sorted({k for r in rows for k in r["params"]})
    keys = [k for r in rows for k in r if k not in ("params",)]
    columns = list(dict.fromkeys(["task", "cell", "algo", "seed", "runs", *params, *keys]))
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, columns, restval="")
        writer.writeheader()
        for r in rows:
            writer.writerow({**{k: v for k, v in r.items() if k != "params"}, **r["params"]})


def plot(rows: list[dict[str, Any]], path: Path) -> Path:
    """Per task: final penalty per cell with error bars, and the curves of the best cells."""
    import numpy as np
    from matplotlib.figure import Figure

    tasks = list(dict.fromkeys(r["task"] for r in rows))
    height = max(3.0, 0.28 * max(sum(r["task"] == t for r in rows) for t in tasks) + 1.5)
    fig = Figure(figsize=(14, height * len(tasks)))
    axes = fig.subplots(len(tasks), 2, squeeze=False)
    for (ax_bar, ax_curve), task in zip(axes, tasks, strict=True):
        mine = [r for r in rows if r["task"] == task]
        labels = [f"{_short(r['cell'], task)} [{r['algo']}]" for r in mine]
        y = np.arange(len(mine))
        ax_bar.errorbar(
            [r["penalty_mean"] for r in mine],
            y,
            xerr=[r["penalty_se"] for r in mine],
            fmt="o",
            color="tab:blue",
        )
        ax_bar.set_yticks(y, labels, fontsize=6)
        ax_bar.invert_yaxis()
        ax_bar.set(xlabel="final penalty, original MDP (mean ± s.e.)", title=f"{task}: cells")
        positive = True
        for r in mine[:BEST_CURVES]:
            curves = load_results(r["path"])["curves"]
            sel = curves["algo"] == r["algo"]
            runs = np.unique(curves["run"][sel]).size
            penalty = curves["penalty"][sel].reshape(runs, -1)
            steps = curves["env_steps"][sel].reshape(runs, -1).mean(axis=0)
            label = f"{_short(r['cell'], task)} [{r['algo']}]"
            ax_curve.plot(steps, penalty.mean(axis=0), label=label)
            positive &= bool(np.all(penalty > 0))
        if positive:
            ax_curve.set_yscale("log")  # labels its minor ticks when the range is < a decade
        else:
            ax_curve.set_yscale("symlog", linthresh=1.0)
        ax_curve.set(
            xlabel="environment steps (per run)",
            ylabel="penalty (mean over runs)",
            title=f"the best {min(BEST_CURVES, len(mine))}",
        )
        ax_curve.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def compare(directories: list[str | Path], out: str | Path) -> dict[str, Path]:
    """Write compare.md, compare.csv and compare.png into ``out``; return their paths."""
    rows = rows_of(directories)
    if not rows:
        raise CompareError(f"no finished cells in {', '.join(map(str, directories))}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"table": out / TABLE_NAME, "csv": out / CSV_NAME, "figure": out / FIGURE_NAME}
    paths["table"].write_text(table(rows))
    write_csv(rows, paths["csv"])
    plot(rows, paths["figure"])
    return paths
