"""``offer compare DIR...``: one table, CSV and figure over results directories or sweeps.

Each DIR is a sweep (``sweep.json``: its finished cells, with their parameters) or any results
directory that ``offer run`` wrote. One row per cell and algorithm: the final combined and
per-stratum penalties (mean ± s.e. over runs, from ``summary.json``), the learned proposal,
episodes (iterations x batch_size) and environment steps per run and wall time, sorted by final
penalty within each task. Numbers are written by ``stats.fmt``; the figure (``figure_of``) gives
each algorithm its colour (``plots.colours_of``), each cell a label made of its parameters, and
marks medians.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from offer.core.learner import get_learner
from offer.errors import InputError
from offer.experiment.results import RESULT_FILES, load_results
from offer.experiment.stats import fmt, fmt_like
from offer.experiment.sweep.local import INDEX, _text

if TYPE_CHECKING:
    from matplotlib.figure import Figure

CSV_NAME, TABLE_NAME, FIGURE_NAME = "compare.csv", "compare.md", "compare.png"
BEST_CURVES = 3  # curves of the best cells per task in the figure


class CompareError(InputError):
    """A directory that holds neither results nor a sweep."""


def _cells(directory: Path) -> list[tuple[Path, dict[str, Any], bool]]:
    """(results directory, its parameters, whether a sweep's) for a sweep's finished cells or
    one results directory."""
    if (directory / INDEX).is_file():
        try:
            index = json.loads((directory / INDEX).read_text())
        except ValueError as err:
            raise CompareError(f"{directory / INDEX} is not valid JSON: {err}") from None
        cells = index.get("cells") if isinstance(index, dict) else None
        if not isinstance(cells, dict) or not all(isinstance(r, dict) for r in cells.values()):
            raise CompareError(f"{directory / INDEX} is not a sweep's index (damaged or edited)")
        return [
            (directory / name, dict(record.get("params", {}), seed=record.get("seed")), True)
            for name, record in cells.items()
            if record.get("status") == "done"
        ]
    if any((directory / name).is_file() for name in RESULT_FILES):
        config = load_results(directory)["config"]  # names what is missing or damaged
        return [(directory, {"seed": config.get("seed")}, False)]
    raise CompareError(f"{directory} holds neither results (summary.json) nor a sweep ({INDEX})")


def rows_of(directories: list[str | Path]) -> list[dict[str, Any]]:
    """Every (cell, algorithm) row, sorted by task then final combined penalty."""
    rows = []
    for directory in map(Path, directories):
        for cell, params, from_sweep in _cells(directory):
            try:
                results = load_results(cell)  # each file verified
            except InputError as err:
                again = "; run the sweep again to recompute that cell" if from_sweep else ""
                raise CompareError(f"{err}{again}") from None
            config, summary = results["config"], results["summary"]
            configs = {c.get("algo"): c for c in config["configs"]}
            for algo, s in summary.items():
                recorded = configs.get(algo, {})
                draws = int(recorded.get("batch_size", 1))  # per iteration; PGPE's are pairs
                m = draws * get_learner(recorded.get("learner", "paper")).spread  # episodes
                planned = int(configs.get(algo, {}).get("episodes", s["episodes"]))
                row: dict[str, Any] = {
                    "task": config["task"],
                    "cell": cell.name,
                    "path": str(cell),
                    "algo": algo,
                    "runs": s["runs"],
                    "params": {k: v for k, v in params.items() if k != "seed"},
                    "seed": params.get("seed"),
                    "from_sweep": from_sweep,  # the figure's labels; not in compare.csv
                    "episodes": s["episodes"] * m,  # per run; below the config's: stopped
                    "episodes_planned": planned * m,
                    "batch_size": draws,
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


def _penalty(r: dict[str, Any], key: str) -> str:
    """A final penalty over runs: mean ± s.e. and, with 2 runs or more, the median (rounded
    to the mean's decimal place)."""
    mean, se = r[f"{key}_mean"], r[f"{key}_se"]
    median = r.get(f"{key}_median", math.nan)
    if math.isnan(median) or r["runs"] < 2:  # one run: the median is the mean
        return fmt(mean, se)
    return f"{fmt(mean, se)} (median {fmt_like(median, se)})"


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
            cells += [fmt(r[f"{q}_mean"], r[f"{q}_se"]) for q in qs]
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
    keys = [k for r in rows for k in r if k not in ("params", "from_sweep")]
    columns = list(dict.fromkeys(["task", "cell", "algo", "seed", "runs", *params, *keys]))
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, columns, restval="", extrasaction="ignore")
        writer.writeheader()
        for r in rows:
            writer.writerow({**{k: v for k, v in r.items() if k != "params"}, **r["params"]})


def labels_of(rows: list[dict[str, Any]]) -> list[str]:
    """Each row's label in the figure: a sweep cell's parameters (those that differ between
    the rows, seed included; all of them if none do), a results directory's name; then the
    algorithm. Never the cell's directory name, which may hold a hash of its task's spec."""
    from offer.experiment.plots import LABELS

    swept = [r for r in rows if r["from_sweep"]]
    keys = sorted({k for r in swept for k in r["params"]}) + ["seed"]

    def value(r: dict[str, Any], key: str) -> Any:
        return r["seed"] if key == "seed" else r["params"].get(key)

    varying = [k for k in keys if len({repr(value(r, k)) for r in swept}) > 1]
    labels = []
    for r in rows:
        if r["from_sweep"]:
            shown = [k for k in varying or keys if value(r, k) is not None]
            text = ", ".join(f"{k}={_text(value(r, k))}" for k in shown)
        else:
            text = r["cell"]
        labels.append(f"{text} ({LABELS.get(r['algo'], r['algo'])})")
    return labels


def figure_of(rows: list[dict[str, Any]]) -> Figure:
    """Per task: every cell's final penalty (mean ± 1 s.e., and its median), coloured by
    algorithm, and the curves of the best ``BEST_CURVES`` cells."""
    import numpy as np
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    from offer.experiment.plots import FONT, LABELS, colours_of, set_penalty_scale, steps_ticks

    tasks = list(dict.fromkeys(r["task"] for r in rows))
    colours = colours_of(r["algo"] for r in rows)
    sizes = [sum(r["task"] == t for r in rows) for t in tasks]
    heights = [max(3.5, 0.3 * n + 2.0) for n in sizes]
    fig = Figure(figsize=(15, sum(heights)))
    axes = fig.subplots(len(tasks), 2, squeeze=False, height_ratios=heights)
    for (ax_bar, ax_curve), task in zip(axes, tasks, strict=True):
        mine = [r for r in rows if r["task"] == task]
        labels = labels_of(mine)
        means = np.array([r["penalty_mean"] for r in mine], dtype=float)
        ses = np.nan_to_num(np.array([r["penalty_se"] for r in mine], dtype=float))
        medians = np.array([r.get("penalty_median", math.nan) for r in mine], dtype=float)
        nonnegative = bool(np.all(np.nan_to_num(means) >= 0))
        lower = np.minimum(ses, np.maximum(means, 0.0)) if nonnegative else ses  # stop at 0
        for algo in dict.fromkeys(r["algo"] for r in mine):
            idx = np.array([i for i, r in enumerate(mine) if r["algo"] == algo])
            ax_bar.errorbar(
                means[idx],
                idx,
                xerr=[lower[idx], ses[idx]],
                fmt="o",
                color=colours[algo],
                capsize=3,
                label=f"{LABELS.get(algo, algo)}: mean ± 1 s.e.",
            )
            ax_bar.plot(
                medians[idx],
                idx,
                linestyle="none",
                marker="D",
                markerfacecolor="none",
                markeredgecolor=colours[algo],
                markersize=7,
            )
        set_penalty_scale(ax_bar, np.concatenate([means - lower, means + ses, medians]), axis="x")
        ax_bar.set_yticks(np.arange(len(mine)), labels)
        ax_bar.invert_yaxis()
        ax_bar.set(
            xlabel="final penalty, original MDP (lower is better)",
            title=f"{task}: every cell",
        )
        handles, _ = ax_bar.get_legend_handles_labels()
        median = Line2D([], [], linestyle="none", marker="D", markerfacecolor="none", color="grey")
        ax_bar.legend(
            [*handles, median],
            [h.get_label() for h in handles] + ["median over runs"],
            fontsize=FONT,
        )
        shown = []
        styles = ("-", "--", ":", "-.")
        for k, (r, label) in enumerate(list(zip(mine, labels, strict=True))[:BEST_CURVES]):
            curves = load_results(r["path"])["curves"]
            sel = curves["algo"] == r["algo"]
            runs = np.unique(curves["run"][sel]).size
            penalty = curves["penalty"][sel].reshape(runs, -1).mean(axis=0)
            steps = curves["env_steps"][sel].reshape(runs, -1).mean(axis=0)
            ax_curve.plot(
                steps, penalty, color=colours[r["algo"]], linestyle=styles[k], label=label
            )
            shown.append(penalty)
        set_penalty_scale(ax_curve, np.concatenate(shown))
        ax_curve.set(
            xlabel="environment steps (per run)",
            ylabel="penalty (mean over runs)",
            title=f"{task}: the best {min(BEST_CURVES, len(mine))} by final penalty",
        )
        ax_curve.legend(fontsize=FONT)
        steps_ticks(ax_curve)
        for ax in (ax_bar, ax_curve):
            ax.tick_params(labelsize=FONT + 1)
    fig.tight_layout()
    return fig


def plot(rows: list[dict[str, Any]], path: Path) -> Path:
    """Write ``figure_of(rows)`` to ``path``."""
    figure_of(rows).savefig(path, dpi=110)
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
