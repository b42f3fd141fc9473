"""The aliased mountain car's learned P(rare) against the implied optimum f* (docs/design.md
s.5.1), with f* estimated over evaluation intervals of 250 and 2,500 episodes. Training does not
depend on ``eval_every`` (its keys are the runs' own), so both are the same 16 runs.
``python docs/mountain-car/fstar_window.py [RUNS [EPISODES]]`` runs fewer (a quick check)."""

import sys
import time

import numpy as np

import offer


def main(runs: int = 16, episodes: int | None = None) -> None:
    """Train ``runs`` runs (the defaults' episodes unless given) per interval and print f* and q."""
    task = offer.make("mountain-car-aliased")
    p = task.envvars.members["rare"].p
    for every in (250, 2500):
        start = time.perf_counter()
        config = task.defaults.replace(eval_every=every, eval_episodes=2)
        if episodes is not None:
            config = config.replace(episodes=episodes)
        curves = offer.train(task, config, runs=runs, seed=0)
        f, q = curves.fstar[:, -1, 0], curves.q[:, -1, 0]
        ratio = f * (1 - p) / ((1 - f) * p)
        root_n = np.sqrt(runs)  # s.e. = s.d. / sqrt(runs)
        print(
            f"intervals of {every}: q {q.mean():.3f} ± {q.std(ddof=1) / root_n:.3f}, "
            f"f* {f.mean():.3f} ± {f.std(ddof=1) / root_n:.3f} (median {np.median(f):.3f}), "
            f"implied RMS ratio {np.median(ratio):.1f} ({time.perf_counter() - start:.0f} s)"
        )
        print("  f* over training:", np.nanmean(curves.fstar[:, 1:, 0], axis=0).round(3))
        print("  q over training: ", curves.q[:, 1:, 0].mean(axis=0).round(3))


if __name__ == "__main__":
    main(*map(int, sys.argv[1:3]))
