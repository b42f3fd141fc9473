"""Train several algorithms on one task and write a results directory with its figure."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from offer.checkpoint import save_params
from offer.config import Config
from offer.plots import plot_results
from offer.results import check_writable, save_results
from offer.tasks import Task
from offer.train import Curves, train

ProgressFactory = Callable[[str, int], Callable[[int], None]]


def train_and_save(
    task: Task,
    configs: list[Config],
    runs: int,
    seed: int,
    out: Path,
    force: bool = False,
    progress: ProgressFactory | None = None,
    label: str = "",
    spec: str | None = None,
) -> tuple[dict[str, Curves], dict[str, float]]:
    """Train every config, write ``out`` (results, final parameters, figure.png); return curves
    and seconds. ``spec`` is how the task was named (e.g. ``file.py:function``), for loading."""
    check_writable(out, force)
    out.mkdir(parents=True, exist_ok=True)  # fail now, not after training, if it cannot be made
    curves, timings = {}, {}
    for config in configs:
        start = time.perf_counter()
        bar = progress(f"{label}{task.name} {config.algo}", config.episodes) if progress else None
        curves[config.algo] = train(task, config, runs=runs, seed=seed, progress=bar)
        timings[config.algo] = round(time.perf_counter() - start, 2)
    resolved = {
        "runs": runs,
        "seed": seed,
        "configs": [c.to_dict() for c in configs],
        "envvars": task.envvars.describe(),
        "wall_time_s": timings,
    }
    if spec is not None:
        resolved["task_spec"] = spec
    save_results(out, task, resolved, list(curves.values()), force=force)
    for algo, c in curves.items():
        save_params(out, algo, c.final_state)
    plot_results(out)
    return curves, timings
