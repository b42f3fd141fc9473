"""Forgetting: when a run first met a safety line on a rare event, and whether it lost it.

A run's curve of one stratum's penalty (the arm's near-wall episodes) is *safe* at an evaluation
point when it is below the line. ``first_safe`` is the first safe point; the run *lost* it when it
was safe once and its curve ends above the line, and ``lost`` is where that final unsafe stretch
began (a brief relapse that recovered is counted in ``relapses``, not as a loss).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class SafetyEvents(NamedTuple):
    """Indices of evaluation points (None where the event did not happen)."""

    first_safe: int | None
    lost: int | None
    relapses: int  # safe -> unsafe transitions after which the run was safe again


def safety_events(curve: np.ndarray, line: float) -> SafetyEvents:
    """The events of one run's curve (points,) against the safety line."""
    safe = np.asarray(curve) < line
    if not safe.any():
        return SafetyEvents(None, None, 0)
    first = int(np.argmax(safe))
    drops = np.flatnonzero(safe[first:-1] & ~safe[first + 1 :]) + first + 1  # unsafe after safe
    lost = int(drops[-1]) if not safe[-1] else None
    return SafetyEvents(first, lost, len(drops) - (lost is not None))


def forgetting_table(
    episodes: np.ndarray, curves: np.ndarray, q: np.ndarray, fstar: np.ndarray, line: float
) -> list[dict]:
    """One row per run of (runs, points) curves: its events as episodes, with the learned
    proposal q and the implied optimum f* of the rare event at each (NaN where none)."""
    rows = []
    for run, curve in enumerate(curves):
        events = safety_events(curve, line)

        def at(i: int | None, x: np.ndarray, run: int = run) -> float:
            return float("nan") if i is None else float(x[run, i])

        rows.append(
            {
                "run": run,
                "first_safe": None
                if events.first_safe is None
                else int(episodes[events.first_safe]),
                "q_first_safe": at(events.first_safe, q),
                "lost": None if events.lost is None else int(episodes[events.lost]),
                "q_lost": at(events.lost, q),
                "fstar_lost": at(events.lost, fstar),
                "relapses": events.relapses,
                "final": float(curve[-1]),
                "q_final": float(q[run, -1]),
            }
        )
    return rows
