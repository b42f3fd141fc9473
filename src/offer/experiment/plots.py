"""Figure 1-style plots of a results directory: penalty on the original MDP and learned q."""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from offer.errors import InputError
from offer.experiment.results import load_results
from offer.experiment.stats import mean_se

COLOURS = {"offer": "tab:blue", "pg": "black"}
LABELS = {"offer": "OFFER", "pg": "PG baseline"}
STYLES = ("--", ":", "-.", (0, (1, 3)), (0, (5, 2, 1, 2)))
MAX_STRATA_LINES = 4  # with more strata (16 for the 4-feature task) only the combined curve


def _by_run(curves: dict[str, np.ndarray], algo: str, column: str) -> np.ndarray:
    """Column of one algorithm reshaped to (runs, points)."""
    sel = curves["algo"] == algo
    runs = np.unique(curves["run"][sel]).size
    return curves[column][sel].reshape(runs, -1)


def _plot_final_runs(
    ax: Axes, curves: dict[str, np.ndarray], algos: list[str], strata: list[str]
) -> None:
    """A strip plot of every run's final penalty, combined and per stratum (if few), per
    algorithm, with each group's median as a bar: how the mean over runs arises."""
    columns = ["penalty"] + (
        [f"penalty_{s}" for s in strata] if len(strata) <= MAX_STRATA_LINES else []
    )
    jitter = np.random.default_rng(0)
    width = 0.8 / len(algos)
    for a, algo in enumerate(algos):
        for i, column in enumerate(columns):
            final = _by_run(curves, algo, column)[:, -1]
            x = i - 0.4 + (a + 0.5) * width
            ax.scatter(
                x + jitter.uniform(-0.3, 0.3, final.size) * width,
                final,
                s=9,
                color=COLOURS.get(algo),
                alpha=0.6,
                linewidths=0,
                label=LABELS.get(algo, algo) if i == 0 else None,
            )
            median = float(np.median(final))
            ax.plot([x - 0.4 * width, x + 0.4 * width], [median] * 2, color=COLOURS.get(algo))
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_xticks(range(len(columns)), ["combined"] + [c[len("penalty_") :] for c in columns[1:]])
    ax.set(ylabel="final penalty of each run", title="every run's final penalty (bar: median)")
    ax.legend(fontsize=7)


def plot_results(out: str | Path, figure: str | Path | None = None) -> Path:
    """Write the figure of a results directory (default ``<out>/figure.png``); return its path."""
    out = Path(out)
    res = load_results(out)
    curves, task = res["curves"], res["config"]["task"]
    algos = list(dict.fromkeys(curves["algo"]))
    strata = [c[len("penalty_") :] for c in curves if c.startswith("penalty_")]
    qs = [c for c in curves if c.startswith("q_")]
    envvars = res["config"]["envvars"]  # results from before products: one family, no variables
    families = [v["family"] for v in envvars.get("variables", {"": envvars}).values()]
    probabilities = all(f in ("bernoulli", "categorical") for f in families)
    fig = Figure(figsize=(17, 4.5))
    ax_j, ax_q, ax_r = fig.subplots(1, 3, width_ratios=(2, 1, 1.2))
    for algo in algos:
        colour, label = COLOURS.get(algo), LABELS.get(algo, algo)
        steps = _by_run(curves, algo, "env_steps").mean(axis=0)
        columns = [("penalty", "-", "combined")]
        if len(strata) <= MAX_STRATA_LINES:
            columns += [(f"penalty_{s}", STYLES[i % len(STYLES)], s) for i, s in enumerate(strata)]
        for column, style, what in columns:
            mean, se = mean_se(_by_run(curves, algo, column))
            ax_j.plot(
                steps,
                mean,
                linestyle=style,
                color=colour,
                label=f"{label}: {what}",
                linewidth=2 if what == "combined" else 1.2,
            )
            ax_j.fill_between(
                steps, np.maximum(mean - se, 0.0), mean + se, color=colour, alpha=0.15, linewidth=0
            )
        for i, column in enumerate(qs):
            mean, se = mean_se(_by_run(curves, algo, column))
            ax_q.plot(
                steps,
                mean,
                linestyle=(("-",) + STYLES)[i % 6],
                color=colour,
                label=f"{label}: P({column[2:]})" if probabilities else f"{label}: {column[2:]}",
            )
            ax_q.fill_between(steps, mean - se, mean + se, color=colour, alpha=0.15, linewidth=0)
            implied = f"fstar_{column[2:]}"
            if algo == "offer" and implied in curves:
                fstar = _by_run(curves, algo, implied)[:, 1:]  # none before the first chunk
                ax_q.plot(
                    steps[1:],
                    np.nanmean(fstar, axis=0),
                    linestyle="--",
                    color=matplotlib.colormaps["Reds"](0.9 - 0.5 * i / max(len(qs) - 1, 1)),
                    linewidth=1,
                    label=f"implied optimum f*({column[2:]})",
                )
    runs = np.unique(curves["run"]).size
    ax_j.set_yscale("symlog", linthresh=1.0)  # log above 1, linear below: penalties reach 0
    ax_j.set(
        xlabel="environment steps (per run)",
        ylabel="average per-episode penalty, original MDP",
        title=f"{task}: mean ± 1 s.e. over {runs} runs (lower is better)",
    )
    ax_j.legend(fontsize=7, ncol=2)
    ax_q.set(
        xlabel="environment steps (per run)",
        ylabel="proposal probability" if probabilities else "proposal parameter",
        title="learned proposal f_psi",
    )
    if probabilities:
        ax_q.set_ylim(0, 1)
    ax_q.legend(fontsize=7)
    _plot_final_runs(ax_r, curves, algos, strata)
    fig.tight_layout()
    path = Path(figure) if figure is not None else out / "figure.png"
    try:
        fig.savefig(path, dpi=120)
    except OSError as err:
        raise InputError(f"cannot write the figure {path}: {err}") from None
    return path
