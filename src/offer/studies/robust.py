"""Faithful against robust (docs/design.md s.11), OFFER and PG, on any task: final expected
penalties per run and per stratum, the weights' ESS / n at the end, and on the arm the runs that
lose the near wall (``studies.forgetting``)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from offer.core.config import PRESETS
from offer.core.task import Task
from offer.core.train import Curves, train
from offer.experiment.stats import fmt, mean_se
from offer.studies.forgetting import safety_events
from offer.studies.reproduce import arm_safe_line
from offer.tasks.mlp import can_squash, with_squashed

ALGOS = ("offer", "pg")
MAX_STRATA = 4  # the table shows each stratum's penalty up to this many strata


def compare(task: Task, runs: int, seed: int = 0, episodes: int | None = None) -> list[dict]:
    """Train every preset x algorithm on ``task`` (its defaults, ``episodes`` if given), and
    squashing alone where the task's actions can be squashed; one row each: final values per
    run, plus the arm's lost runs."""
    rows = []
    variants = [(task, task.defaults.preset(preset)) for preset in PRESETS]
    if can_squash(task):  # squashing alone: the faithful config, the actions squashed
        variants.append((with_squashed(task), task.defaults))
    for preset, (preset_task, base) in zip((*PRESETS, "squashed"), variants, strict=False):
        if episodes is not None:
            base = base.replace(episodes=episodes, eval_every=min(base.eval_every, episodes))
        for algo in ALGOS:
            start = time.perf_counter()
            curves = train(preset_task, base.replace(algo=algo), runs=runs, seed=seed)
            rows.append(row_of(task, preset, curves, time.perf_counter() - start))
    return rows


def row_of(task: Task, preset: str, curves: Curves, seconds: float | None = None) -> dict:
    """One row of ``compare``: an algorithm's final values per run under a preset."""
    row: dict[str, Any] = {
        "task": task.name,
        "preset": preset,
        "algo": curves.algo,
        "runs": int(curves.penalty.shape[0]),
        "episodes": int(curves.episode[-1]),
        "penalty": curves.penalty[:, -1].tolist(),
        "n_strata": int(curves.penalty_strata.shape[-1]),
        "strata": curves.penalty_strata[:, -1].tolist()  # shown up to MAX_STRATA strata
        if curves.penalty_strata.shape[-1] <= MAX_STRATA
        else None,
        "strata_names": list(task.envvars.stratum_names()),
        "ess_final": curves.ess_fraction[:, -1].tolist(),
        "seconds": None if seconds is None else round(seconds, 1),
    }
    if task.name.startswith("robot-arm") and task.envvars.n_strata == 2:
        line = arm_safe_line(task)
        events = [safety_events(c, line) for c in curves.penalty_strata[:, :, 1]]
        row["lost"] = sum(e.lost is not None for e in events)
        row["safe_at_end"] = int(np.sum(curves.penalty_strata[:, -1, 1] < line))
    return row


def table(rows: list[dict]) -> str:
    """A markdown table of ``compare``'s rows (several tasks), and robust minus faithful per
    algorithm in s.e. of the difference (negative: robust is better)."""
    head = (
        "| task | algo | preset | expected penalty | median | per stratum | ESS/n at the end "
        "| minus faithful | arm: lost, safe at the end |\n|---|---|---|---|---|---|---|---|---|"
    )
    lines = [head]
    by_key = {(r["task"], r["algo"], r["preset"]): r for r in rows}
    for r in rows:
        x = np.asarray(r["penalty"], float)
        if r["strata"] is None:
            per = f"({r['n_strata']} strata)"
        else:
            strata = np.asarray(r["strata"], float)
            per = "; ".join(
                f"{n} {fmt(*map(float, mean_se(strata[:, i])))}"
                for i, n in enumerate(r["strata_names"])
            )
        diff = ""
        if r["preset"] != "faithful" and (r["task"], r["algo"], "faithful") in by_key:
            y = np.asarray(by_key[(r["task"], r["algo"], "faithful")]["penalty"], float)
            (mx, sx), (my, sy) = mean_se(x), mean_se(y)
            se = float(np.hypot(sx, sy))
            diff = f"{mx - my:,.4g} ({(mx - my) / se:+.1f} s.e.)" if se > 0 else f"{mx - my:,.4g}"
        ess = np.asarray(r["ess_final"], float)
        arm = f"{r['lost']}, {r['safe_at_end']} of {r['runs']}" if "lost" in r else ""
        lines.append(
            f"| {r['task']} | {r['algo']} | {r['preset']} | {fmt(*map(float, mean_se(x)))} | "
            f"{np.median(x):,.4g} | {per} | {np.nanmedian(ess):.3g} | {diff} | {arm} |"
        )
    return "\n".join(lines)
