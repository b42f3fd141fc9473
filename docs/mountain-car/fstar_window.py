"""The aliased mountain car's learned P(rare) against the implied optimum f* (docs/design.md
s.5.1), with f* estimated over evaluation intervals of 250 and 2,500 episodes. Training does not
depend on ``eval_every`` (its keys are the runs' own), so both are the same 16 runs."""

import time

import numpy as np

import offer

task = offer.make("mountain-car-aliased")
p = task.envvars.members["rare"].p
for every in (250, 2500):
    start = time.perf_counter()
    config = task.defaults.replace(eval_every=every, eval_episodes=2)
    curves = offer.train(task, config, runs=16, seed=0)
    f, q = curves.fstar[:, -1, 0], curves.q[:, -1, 0]
    ratio = f * (1 - p) / ((1 - f) * p)
    print(
        f"intervals of {every}: q {q.mean():.3f} ± {q.std(ddof=1) / 4:.3f}, "
        f"f* {f.mean():.3f} ± {f.std(ddof=1) / 4:.3f} (median {np.median(f):.3f}), "
        f"implied RMS ratio {np.median(ratio):.1f} ({time.perf_counter() - start:.0f} s)"
    )
    print("  f* over training:", np.nanmean(curves.fstar[:, 1:, 0], axis=0).round(3))
    print("  q over training: ", curves.q[:, 1:, 0].mean(axis=0).round(3))
